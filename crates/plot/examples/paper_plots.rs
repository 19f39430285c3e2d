//! Figures in the style of the paper's Figures 7-15 for one preset.
//!
//! ```text
//! cargo run -p pwlctl-plot --example paper_plots -- [OUT_DIR] [PRESET]
//! ```
//!
//! `OUT_DIR` defaults to `/tmp/plots`, `PRESET` to `eq43`; the scenarios are read from
//! `examples/paper/<PRESET>-case<1|2>.toml` of the workspace.

use std::error::Error;
use std::path::{Path, PathBuf};

use pwlctl_sim::runner;
use pwlctl_sim::scenario::{ControllerKind, Scenario};
use pwlctl_sim::trace::Trace;

const LABELS: [&str; 2] = ["x1 [position]", "x2 [velocity]"];

fn main() -> Result<(), Box<dyn Error>> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(args.next().unwrap_or_else(|| "/tmp/plots".into()));
    let preset = args.next().unwrap_or_else(|| "eq43".into());
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/paper");
    let kinds = [
        ControllerKind::Pid,
        ControllerKind::Mrac,
        ControllerKind::Switch,
    ];
    for case in [1, 2] {
        let sc = Scenario::load(&root.join(format!("{preset}-case{case}.toml")))?;
        let mut traces = Vec::new();
        for kind in kinds {
            let res = runner::run(&sc, kind)?;
            println!("case {case} {}: {:?}", kind.as_str(), res.status);
            traces.push((kind.as_str(), res.trace));
        }
        let runs: Vec<(&str, &Trace)> = traces.iter().map(|(k, t)| (*k, t)).collect();
        let stem = |name: &str| out.join(format!("{preset}_case{case}_{name}"));
        let tag = format!("{preset}, Case {case}");
        for (name, tr) in &runs {
            pwlctl_plot::states(
                &stem(&format!("states_{name}")),
                &format!("{tag}: {name} controller"),
                &[(name, tr)],
                &LABELS,
                None,
            )?;
        }
        pwlctl_plot::states(
            &stem("states"),
            &format!("{tag}: states"),
            &runs,
            &LABELS,
            None,
        )?;
        let zoom = if case == 1 { (0.0, 2.0) } else { (0.0, 1.5) };
        pwlctl_plot::states(
            &stem("transient"),
            &format!("{tag}: transient phase"),
            &runs,
            &LABELS,
            Some(zoom),
        )?;
        pwlctl_plot::errors(&stem("errors"), &format!("{tag}: errors"), &runs, None)?;
        pwlctl_plot::control(&stem("control"), &format!("{tag}: control"), &runs, None)?;
        let (_, switch) = &traces[2];
        pwlctl_plot::timeline(
            &stem("timeline"),
            &format!("{tag}: switch timeline"),
            switch,
        )?;
        let markers = pwlctl_plot::markers(switch, "");
        let markers: Vec<(&str, f64)> = markers.iter().map(|(l, t)| (l.as_str(), *t)).collect();
        pwlctl_plot::overlay(
            &stem("overlay"),
            &format!("{tag}: overlay"),
            &runs,
            &markers,
        )?;
    }
    println!("plots in {}", out.display());
    Ok(())
}

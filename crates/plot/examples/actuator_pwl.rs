//! The PWL prediction against the nonlinear subsea actuator: §6.2's boundary-crossing test
//! (`examples/actuator/openloop-boundary-return.toml`: from rest at the trim of x1 = 0 to the
//! trim of x1 = 0.25 at 0.1 s and back at 2.1 s) run on the nonlinear plant and on its D2 PWA
//! model written by `pwlctl linearize --write-scenario`
//! (`examples/actuator/pwl-d2-boundary-return.toml`), under the same command in volts.
//!
//! ```text
//! cargo run --release -p pwlctl-plot --example actuator_pwl -- [OUT_DIR]
//! ```
//!
//! Writes `OUT_DIR/actuator-pwl-vs-nonlinear.{svg,png}` (default `OUT_DIR` = `out/figures`):
//! position `y`, velocity `v`, chamber pressure `p`, spool opening `xv` and the applied command
//! `u_volts`, one panel each. The D2 model has no pressure or spool state, so it adds nothing to
//! those two panels; its `y`, `v` and `u_volts` are its `x1`, `x2` and `u_c` mapped back through
//! the scaled interface N15-N16 of the nonlinear scenario (`y = y_off + L_s x1`, `v = L_s x2`,
//! `u = u_trim + u_c`). The figure of `docs/actuator.md` is this one.

use std::error::Error;
use std::path::{Path, PathBuf};

use pwlctl_sim::plant::PlantModel;
use pwlctl_sim::runner;
use pwlctl_sim::scenario::{ControllerKind, Scenario};
use pwlctl_sim::trace::Trace;

/// The signals of the PWL model's trace in the nonlinear plant's units.
const SIGNALS: [&str; 3] = ["y", "v", "u_volts"];

fn main() -> Result<(), Box<dyn Error>> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "out/figures".into()),
    );
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/actuator");
    let nl_sc = Scenario::load(&dir.join("openloop-boundary-return.toml"))?;
    let pwl_sc = Scenario::load(&dir.join("pwl-d2-boundary-return.toml"))?;
    let PlantModel::Actuator(a) = &nl_sc.plant else {
        return Err("openloop-boundary-return.toml is not a subsea_actuator scenario".into());
    };
    let ad = a.adapter;
    let nl = runner::run(&nl_sc, ControllerKind::OpenLoop)?;
    let pwl = runner::run(&pwl_sc, ControllerKind::OpenLoop)?;
    for (name, r) in [("nonlinear", &nl), ("D2", &pwl)] {
        if !matches!(r.status, pwlctl_sim::solver::RunStatus::Completed) {
            return Err(format!("the {name} run ended early: {:?}", r.status).into());
        }
    }
    let mut mapped = Trace::with_capacity(pwl.trace.n, pwl.trace.len(), &SIGNALS);
    for s in pwl.trace.iter() {
        let x1 = s.x.first().copied().unwrap_or(f64::NAN);
        let x2 = s.x.get(1).copied().unwrap_or(f64::NAN);
        let sig = [ad.y_off + ad.l_s * x1, ad.l_s * x2, ad.u_trim + s.u];
        let mut s = s;
        s.plant = &sig;
        mapped.push(&s);
    }
    let stem = out.join("actuator-pwl-vs-nonlinear");
    pwlctl_plot::plant(
        &stem,
        "Boundary crossing and return: nonlinear plant vs its D2 PWA model",
        &[
            ("nonlinear plant (F_c = 1.5 kN)", &nl.trace),
            ("D2 PWA model (pwlctl linearize)", &mapped),
        ],
        &["contact_mode"],
    )?;
    println!("wrote {}.svg and {}.png", stem.display(), stem.display());
    Ok(())
}

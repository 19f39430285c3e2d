//! `pwlctl export-fmu` until the CLI has the subcommand:
//! `cargo run --release -p pwlctl-fmu-export --example export -- SCENARIO [--controller KIND]
//! [--fmi 3|2] --out FILE.fmu` (build the binary first: `cargo build --release -p pwlctl-fmu`).

use std::path::PathBuf;
use std::process::ExitCode;

use pwlctl_fmu_export::{ExportOptions, FmiVersion, export};
use pwlctl_sim::scenario::ControllerKind;

fn parse() -> Result<(PathBuf, ExportOptions, PathBuf), String> {
    let mut args = std::env::args().skip(1);
    let (mut scenario, mut out) = (None, None);
    let mut opts = ExportOptions::default();
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().ok_or(format!("{name} needs a value"));
        match a.as_str() {
            "--controller" => {
                let k = value("--controller")?;
                opts.controller = Some(
                    ControllerKind::ALL
                        .into_iter()
                        .find(|c| c.as_str() == k)
                        .ok_or(format!("unknown controller `{k}` (pid, mrac, switch)"))?,
                );
            }
            "--fmi" => {
                opts.fmi = match value("--fmi")?.as_str() {
                    "3" => FmiVersion::V3,
                    "2" => FmiVersion::V2,
                    v => return Err(format!("--fmi must be 3 or 2, not `{v}`")),
                }
            }
            "--out" => out = Some(PathBuf::from(value("--out")?)),
            "--library" => opts.library = Some(PathBuf::from(value("--library")?)),
            s if scenario.is_none() && !s.starts_with("--") => scenario = Some(PathBuf::from(s)),
            s => return Err(format!("unexpected argument `{s}`")),
        }
    }
    Ok((
        scenario.ok_or("usage: export SCENARIO [--controller KIND] [--fmi 3|2] --out FILE.fmu")?,
        opts,
        out.ok_or("--out FILE.fmu is required")?,
    ))
}

fn main() -> ExitCode {
    let (scenario, opts, out) = match parse() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    match export(&scenario, &opts, &out) {
        Ok(r) => {
            println!(
                "wrote {} ({} controller, period {} s, {} inputs, {} outputs, {} parameters, binary {})",
                r.out.display(),
                r.controller.as_str(),
                r.dt,
                r.inputs,
                r.outputs,
                r.parameters,
                r.library.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

//! The plant, partition and reference of a scenario as pwlctl resolves them, as JSON on stdout,
//! for test benches that close the loop around an exported FMU outside Rust
//! (`examples/fmu/closed_loop.py`):
//! `cargo run -p pwlctl-fmu-export --example plant -- SCENARIO > plant.json`.
//!
//! Fields: `dt`, `steps`, `substeps` (plant RK4 steps per sample of the `sampled` solver, 1
//! otherwise), `x0`, `a` / `b` / `c` per region (row-major), `regions` (per region a list of
//! `[row, rhs]` meaning `row . x <= rhs`; a state belongs to the first region containing it) and
//! `r`, the reference at each sample instant `k dt`, `k = 0..=steps`. Numbers are shortest
//! round-trip decimals, so they parse back to the same `f64`.

use std::path::PathBuf;
use std::process::ExitCode;

use pwlctl_sim::scenario::{Scenario, SolverSettings};
use serde_json::json;

fn main() -> ExitCode {
    let Some(path) = std::env::args().nth(1).map(PathBuf::from) else {
        eprintln!("usage: plant SCENARIO");
        return ExitCode::from(2);
    };
    let sc = match Scenario::load(&path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let p = match sc.pwl("the FMU example plant") {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let rows = |m: &nalgebra::DMatrix<f64>| -> Vec<Vec<f64>> {
        (0..m.nrows())
            .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
            .collect()
    };
    let sim = &sc.simulation;
    let substeps = match sim.solver {
        SolverSettings::Sampled { substeps, .. } => substeps.max(1),
        _ => 1,
    };
    let r: Vec<f64> = (0..=sim.steps)
        .map(|k| sc.signal.value(k as f64 * sim.dt))
        .collect();
    let v = json!({
        "scenario": sc.name,
        "dt": sim.dt,
        "steps": sim.steps,
        "substeps": substeps,
        "x0": sim.x0,
        "a": p.a.iter().map(rows).collect::<Vec<_>>(),
        "b": p.b.iter().map(|v| v.iter().copied().collect::<Vec<_>>()).collect::<Vec<_>>(),
        "c": p.c.iter().map(|v| v.iter().copied().collect::<Vec<_>>()).collect::<Vec<_>>(),
        "regions": sc.regions,
        "r": r,
    });
    println!("{v}");
    ExitCode::SUCCESS
}

//! The `examples/faults/` scenarios (eq43 Case 1, switch controller, sampled solver, one fault
//! each) run to completion with the fault applied, and faults are refused where they cannot
//! run. `cargo test -p pwlctl-sim --test faults_examples -- --nocapture` prints the numbers
//! quoted in docs/faults.md.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use pwlctl_sim::runner;
use pwlctl_sim::scenario::{ControllerKind, Scenario};
use pwlctl_sim::solver::RunStatus;

const CASES: [&str; 7] = [
    "none",
    "noise",
    "bias",
    "dropout",
    "quantisation",
    "delay",
    "rate-limit",
];

fn load(name: &str) -> Scenario {
    Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../examples/faults/{name}.toml")),
    )
    .unwrap()
}

/// Mean square of `x1_true - x_m1` over the run (the true tracking error, not the measured
/// one), the largest `|u|`, and the mean square of `x1 (seen) - x1_true`.
fn numbers(name: &str) -> (RunStatus, f64, f64, f64) {
    let sc = load(name);
    let r = runner::run(&sc, ControllerKind::Switch).unwrap();
    // Without a [faults] table the trace has no true signal: what the controller saw is true.
    let x1 = r
        .trace
        .plant_signal("x1_true")
        .unwrap_or_else(|| r.trace.x(0));
    let xm = r.trace.xm(0);
    let seen = r.trace.x(0);
    let n = x1.len() as f64;
    let mse = x1
        .iter()
        .zip(&xm)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / n;
    let meas = x1
        .iter()
        .zip(&seen)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / n;
    let umax = r.trace.u().iter().fold(0.0f64, |m, u| m.max(u.abs()));
    (r.status, mse, umax, meas)
}

#[test]
fn every_fault_example_runs_and_applies_its_fault() {
    let mut rows = Vec::new();
    for name in CASES {
        let (status, mse, umax, meas) = numbers(name);
        println!(
            "{name:>13}: {status:?}  MSE(x1_true - xm1) = {mse:.3e}  max|u| = {umax:.3}  MS(seen - true x1) = {meas:.3e}"
        );
        assert!(umax.is_finite(), "{name}");
        rows.push((name, status, meas));
    }
    for (name, status, meas) in rows {
        // A 5-sample (50 ms) delay destabilises this loop (docs/faults.md): the run ends as a
        // divergence, with every recorded sample finite. Every other fault keeps it stable.
        if name == "delay" {
            assert!(matches!(status, RunStatus::Diverged { .. }), "{status:?}");
            continue;
        }
        assert_eq!(status, RunStatus::Completed, "{name}");
        // Without faults the controller sees the true state exactly; with a measurement
        // fault it does not (the rate limit acts on u only).
        match name {
            "none" | "rate-limit" => assert!(meas < 1e-30, "{name}: {meas}"),
            _ => assert!(meas > 1e-12, "{name}: {meas}"),
        }
    }
}

#[test]
fn faults_need_the_sampled_solver() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/faults/noise.toml"),
    )
    .unwrap()
    .replace(
        "solver = \"sampled\"\nmethod = \"rk4\"\nsubsteps = 10",
        "solver = \"joint_rk4\"",
    );
    let e = Scenario::from_text(&text, "x.toml", None).unwrap_err();
    assert_eq!(e.key, "faults");
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/faults/noise.toml"),
    )
    .unwrap()
    .replace("noise = [0.005, 0.05]", "noise = [0.005]");
    let e = Scenario::from_text(&text, "x.toml", None).unwrap_err();
    assert_eq!(e.key, "faults.noise");
}

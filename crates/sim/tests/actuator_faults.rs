//! `[faults]` on the nonlinear subsea actuator: the controller sees the corrupted scaled
//! measurement while the plant's own columns (`y`, `u_volts`) hold what the plant did and got.
//! `cargo test -p pwlctl-sim --test actuator_faults -- --nocapture` prints the numbers quoted in
//! docs/faults.md.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use approx::assert_abs_diff_eq;
use pwlctl_sim::runner;
use pwlctl_sim::scenario::{ControllerKind, Scenario};
use pwlctl_sim::solver::{RunResult, RunStatus};
use toml::Value;

/// `y_off` and `L_s` of Table P: `x1 = (y - y_off)/L_s` (N15).
const Y_OFF: f64 = 0.040;
const L_S: f64 = 0.10;
/// Rounding of `(y - y_off)/L_s` recomputed from the trace.
const SCALING: f64 = 1e-12;

fn load(rel: &str) -> Scenario {
    Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(rel),
    )
    .unwrap()
}

fn run(sc: &Scenario) -> RunResult {
    let r = runner::run(sc, ControllerKind::Pid).unwrap();
    assert!(matches!(r.status, RunStatus::Completed), "{:?}", r.status);
    r
}

/// The true scaled position from the plant's `y` column.
fn x1_true(r: &RunResult) -> Vec<f64> {
    let y = r.trace.plant_signal("y").unwrap();
    y.iter().map(|y| (y - Y_OFF) / L_S).collect()
}

fn mse(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / a.len() as f64
}

/// 4 s of the noise example, and the same without its `[faults]`.
fn short(faults: &[(&str, Value)]) -> Scenario {
    let mut sc = load("examples/faults/actuator-noise.toml");
    let mut edits = vec![("simulation.t_end".to_string(), Value::Float(4.0))];
    edits.extend(
        faults
            .iter()
            .map(|(k, v)| (format!("faults.{k}"), v.clone())),
    );
    sc = sc.with_overrides(&edits).unwrap();
    sc
}

#[test]
fn without_faults_the_controller_sees_the_true_position() {
    let sc = load("examples/actuator/case1-pi.toml")
        .with_overrides(&[("simulation.t_end".into(), Value::Float(2.0))])
        .unwrap();
    assert!(sc.faults.is_none());
    let r = run(&sc);
    for (seen, truth) in r.trace.x(0).iter().zip(x1_true(&r)) {
        assert_abs_diff_eq!(*seen, truth, epsilon = SCALING);
    }
}

/// The noise example: the seen-minus-true position over the 4001 samples of 40 s has mean 0
/// within 5 standard errors (`5 * 0.002 / sqrt(4001) = 1.6e-4`) and standard deviation 0.002
/// within 5 standard errors of a sample deviation (`0.002 / sqrt(2 * 4001)`, 1.1 %, so 5.6 %).
#[test]
fn the_noise_example_corrupts_what_the_pi_sees() {
    let sc = load("examples/faults/actuator-noise.toml");
    assert!(sc.faults.is_some());
    let r = run(&sc);
    let truth = x1_true(&r);
    let d: Vec<f64> = r
        .trace
        .x(0)
        .iter()
        .zip(&truth)
        .map(|(s, t)| s - t)
        .collect();
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let sd = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let se_mean = 0.002 / n.sqrt();
    let se_sd = 0.002 / (2.0 * n).sqrt();
    assert!(mean.abs() < 5.0 * se_mean, "mean {mean}");
    assert!((sd - 0.002).abs() < 5.0 * se_sd, "sd {sd}");
    // The true tracking error against the noise-free run (printed for docs/faults.md).
    let clean = run(&load("examples/actuator/case1-pi.toml"));
    let xm = r.trace.xm(0);
    let u = r.trace.plant_signal("u_volts").unwrap();
    let uc = clean.trace.plant_signal("u_volts").unwrap();
    let span = |v: &[f64]| {
        let lo = v
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .fold(f64::INFINITY, f64::min);
        let hi = v
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    };
    println!(
        "actuator-noise: MSE x1 (true) {:.4e} (without noise {:.4e}); seen - true: mean {mean:.3e}, sd {sd:.4e}; u_volts in {:?} (without noise {:?})",
        mse(&truth, &xm),
        mse(&x1_true(&clean), &clean.trace.xm(0)),
        span(&u),
        span(&uc),
    );
}

/// A delay of 3 samples: the controller sees the true position of 3 samples ago (the first
/// one before that), exactly.
#[test]
fn a_delay_shifts_the_measurement_by_whole_samples() {
    let sc = short(&[
        ("noise", Value::Array(vec![])),
        ("delay", Value::Integer(3)),
    ]);
    let r = run(&sc);
    let truth = x1_true(&r);
    let seen = r.trace.x(0);
    for k in 0..seen.len() {
        assert_abs_diff_eq!(seen[k], truth[k.saturating_sub(3)], epsilon = SCALING);
    }
}

/// A rate limit of 1 V/s: the applied command `u_volts` moves at most `1 * 0.01 = 0.01 V` per
/// sample, where the unlimited PI moves it by more in the first 4 s (0.021 V; so the check can
/// fail).
#[test]
fn a_rate_limit_bounds_the_applied_command() {
    const LIMIT: f64 = 1.0;
    const DT: f64 = 0.01;
    // Rounding of u_trim + u_c and of the difference of two such values (volts).
    const ROUND: f64 = 1e-12;
    let largest_step = |r: &RunResult| {
        let u = r.trace.plant_signal("u_volts").unwrap();
        u.windows(2)
            .filter(|w| w[0].is_finite() && w[1].is_finite())
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f64::max)
    };
    let free = run(&short(&[("noise", Value::Array(vec![]))]));
    assert!(largest_step(&free) > LIMIT * DT, "{}", largest_step(&free));
    let limited = run(&short(&[
        ("noise", Value::Array(vec![])),
        ("rate_limit", Value::Float(LIMIT)),
    ]));
    assert!(
        largest_step(&limited) <= LIMIT * DT + ROUND,
        "{}",
        largest_step(&limited)
    );
}

/// A bad fault setting on the actuator is an error naming its key.
#[test]
fn bad_fault_settings_are_named() {
    let sc = load("examples/faults/actuator-noise.toml");
    let e = sc
        .with_overrides(&[("faults.noise".into(), Value::Array(vec![Value::Float(0.1)]))])
        .unwrap_err();
    assert_eq!(e.key, "faults.noise", "{e}");
}

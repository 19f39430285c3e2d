//! The adaptive solver with every region change located (`simulation.switching = "located"`)
//! against the high-accuracy reference of the same semantics, and its budget and refusals.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;

use approx::assert_relative_eq;
use pwlctl_sim::metrics::metrics;
use pwlctl_sim::runner::run;
use pwlctl_sim::scenario::{ControllerKind, Scenario, SolverSettings};
use pwlctl_sim::solver::{RunStatus, Switching};

/// The MSE of `e = x_m - x` over the 4001 samples of the peer-benchmark scenario under the
/// "events" semantics (both region boundaries located, `r` split at `t = 20`), computed by
/// SciPy's `solve_ivp` with DOP853 at rtol 1e-12, atol 1e-14 (`bench/peers/peers_reference.py`
/// of the peers branch; the figures of its `docs/performance.md`, run of 2026-12-15): an
/// independent implementation written from the scenario, not from pwlctl.
const REF_MSE: [f64; 2] = [1.0623361952e-3, 4.5594189328e-3];
/// The reference figures carry 11 significant digits; the issue asks for 1e-6 relative.
const MSE_RTOL: f64 = 1e-6;

fn scenario(name: &str) -> Scenario {
    let file = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/peers")
        .join(name);
    Scenario::load(&file).unwrap()
}

#[test]
fn located_adaptive_reaches_the_dop853_reference() {
    let sc = scenario("peers-located.toml");
    assert!(matches!(
        sc.simulation.solver,
        SolverSettings::Adaptive {
            switching: Switching::Located,
            ..
        }
    ));
    let res = run(&sc, ControllerKind::Mrac).unwrap();
    assert_eq!(res.status, RunStatus::Completed);
    assert_eq!(res.trace.len(), 4001);
    let m = metrics(&res.trace, &sc.windows[0]).unwrap();
    assert_eq!(m.samples, 4001);
    eprintln!(
        "located MSE {:.10e} {:.10e}, rel. {:.1e} {:.1e}",
        m.mse[0],
        m.mse[1],
        (m.mse[0] / REF_MSE[0] - 1.0).abs(),
        (m.mse[1] / REF_MSE[1] - 1.0).abs()
    );
    for (got, want) in m.mse.iter().zip(REF_MSE) {
        assert_relative_eq!(*got, want, max_relative = MSE_RTOL);
    }
    // The plant crosses x1 = 0.1 (located, not at a sample).
    assert!(!res.crossings.is_empty());
    assert!(
        res.crossings
            .iter()
            .any(|c| (c.t / 0.01 - (c.t / 0.01).round()).abs() > 1e-6)
    );
}

#[test]
fn sampled_switching_stays_off_the_reference() {
    // The default adaptive semantics switches the reference model and P_i at the samples only:
    // the peers benchmark measured 5.8e-3 relative off the reference at rtol 1e-6. The located
    // run's agreement above is therefore not what any adaptive run gives.
    let mut sc = scenario("peers-located.toml");
    sc.simulation.solver = SolverSettings::Adaptive {
        rtol: 1e-10,
        atol: 1e-12,
        switching: Switching::Sampled,
        max_steps: pwlctl_sim::solver::DEFAULT_MAX_STEPS,
    };
    let res = run(&sc, ControllerKind::Mrac).unwrap();
    assert_eq!(res.status, RunStatus::Completed);
    let m = metrics(&res.trace, &sc.windows[0]).unwrap();
    let rel = (m.mse[0] - REF_MSE[0]).abs() / REF_MSE[0];
    assert!(rel > 1e-3, "sampled switching {rel:e} from the reference");
}

#[test]
fn step_budget_ends_the_run_with_its_status() {
    let mut sc = scenario("peers-located.toml");
    sc.simulation.solver = SolverSettings::Adaptive {
        rtol: 1e-10,
        atol: 1e-12,
        switching: Switching::Located,
        max_steps: 50,
    };
    let res = run(&sc, ControllerKind::Mrac).unwrap();
    match res.status {
        RunStatus::BudgetExhausted { t, steps } => {
            assert_eq!(steps, 50);
            assert!(t > 0.0 && t < 40.0, "{t}");
        }
        s => panic!("{s:?}"),
    }
    // The samples recorded before the budget ran out are in the trace, in order.
    assert!(res.trace.len() < 4001);
}

#[test]
fn located_adaptive_at_rtol_1e_7_is_at_least_as_accurate_as_scipy() {
    // SciPy's RK45 with events at rtol 1e-6, atol 1e-9 (bench/peers/peers_scipy.py of the peers
    // branch) gave MSE 1.0623359441e-3 / 4.5594193872e-3: 2.4e-7 / 1.0e-7 off the reference.
    // At the same rtol 1e-6 the located DP 5(4) is 2.3e-7 / 2.3e-7 off (its error control
    // reads the plant state only), not better in x2; at rtol 1e-7 it is, and the benchmark
    // (benches/per_simulation.rs, `adaptive_located_1e-7`) times that setting.
    const SCIPY_REL: [f64; 2] = [2.4e-7, 1.0e-7];
    let mut sc = scenario("peers-located.toml");
    sc.simulation.solver = SolverSettings::Adaptive {
        rtol: 1e-7,
        atol: 1e-10,
        switching: Switching::Located,
        max_steps: pwlctl_sim::solver::DEFAULT_MAX_STEPS,
    };
    let res = run(&sc, ControllerKind::Mrac).unwrap();
    assert_eq!(res.status, RunStatus::Completed);
    let m = metrics(&res.trace, &sc.windows[0]).unwrap();
    for j in 0..2 {
        let rel = (m.mse[j] / REF_MSE[j] - 1.0).abs();
        eprintln!(
            "rtol 1e-7: MSE x{} {:.10e}, rel. {rel:.1e}",
            j + 1,
            m.mse[j]
        );
        assert!(
            rel <= SCIPY_REL[j],
            "x{}: {rel:e} > SciPy's {:e}",
            j + 1,
            SCIPY_REL[j]
        );
    }
}

fn text_with(sim: &str) -> String {
    let file =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/peers/peers-located.toml");
    let text = std::fs::read_to_string(file).unwrap();
    let at = text.find("[simulation]").unwrap();
    format!("{}[simulation]\n{sim}\n", &text[..at])
}

#[test]
fn switching_and_budget_keys_are_refused_outside_adaptive_and_checked() {
    let bad = [
        (
            "solver = \"joint_rk4\"\ndt = 0.01\nt_end = 1.0\nswitching = \"located\"",
            "simulation.switching",
        ),
        (
            "solver = \"sampled\"\ndt = 0.01\nt_end = 1.0\nmax_steps = 10",
            "simulation.max_steps",
        ),
        (
            "solver = \"adaptive\"\ndt = 0.01\nt_end = 1.0\nmax_steps = 0",
            "simulation.max_steps",
        ),
    ];
    for (sim, key) in bad {
        let err = Scenario::from_text(&text_with(sim), "t.toml", None).unwrap_err();
        assert_eq!(err.key, key, "{err:?}");
    }
    let err = Scenario::from_text(
        &text_with("solver = \"adaptive\"\ndt = 0.01\nt_end = 1.0\nswitching = \"everywhere\""),
        "t.toml",
        None,
    )
    .unwrap_err();
    assert!(
        err.reason.contains("everywhere") || err.key.contains("switching"),
        "{err:?}"
    );
    let ok = Scenario::from_text(
        &text_with("solver = \"adaptive\"\ndt = 0.01\nt_end = 1.0"),
        "t.toml",
        None,
    )
    .unwrap();
    assert!(matches!(
        ok.simulation.solver,
        SolverSettings::Adaptive {
            switching: Switching::Sampled,
            max_steps: pwlctl_sim::solver::DEFAULT_MAX_STEPS,
            ..
        }
    ));
}

#[test]
fn located_switch_controller_runs_every_sample() {
    // The switch controller needs samples while a region is in its PID stage: the located solver
    // stops there, and reads the others from its dense output; every sample time is k dt.
    let file = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/switching/eq45-case1-identifier.toml");
    let mut sc = Scenario::load(&file).unwrap();
    sc.simulation.solver = SolverSettings::Adaptive {
        rtol: 1e-8,
        atol: 1e-11,
        switching: Switching::Located,
        max_steps: pwlctl_sim::solver::DEFAULT_MAX_STEPS,
    };
    let res = run(&sc, ControllerKind::Switch).unwrap();
    assert_eq!(res.status, RunStatus::Completed);
    assert_eq!(res.trace.len(), sc.simulation.steps + 1);
    let dt = sc.simulation.dt;
    for (k, t) in res.trace.t().iter().enumerate() {
        assert!(
            (t - k as f64 * dt).abs() <= 1e-12 * t.max(1.0),
            "sample {k} at {t}"
        );
    }
    // The identifier criterion hands over in this scenario (docs/switching.md).
    assert!(!res.trace.handovers().is_empty());
}

//! Every continuous state of the controller is watched (issue 14): a NaN or infinite adaptive
//! parameter ends the run with a status naming it, even while the plant and `x_m` stay finite.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use pwlctl_sim::runner;
use pwlctl_sim::scenario::{ControllerKind, Scenario};
use pwlctl_sim::solver::RunStatus;

fn preset_text(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../examples/paper/{name}.toml"));
    std::fs::read_to_string(p).unwrap()
}

/// The preset with `gamma_f = 1e308` in region 2 (the second `[[controller.mrac.region]]`).
fn huge_gamma_f(name: &str) -> Scenario {
    let text = preset_text(name);
    let at = text.rfind("gamma_f = 1.0").expect("region 2's gamma_f");
    let edited = format!("{}gamma_f = 1e308{}", &text[..at], &text[at + 13..]);
    Scenario::from_text(&edited, "gamma-f-1e308.toml", None).unwrap()
}

/// The case: `gamma_f = 1e308` in region 2 of `eq43-case2`, switch controller. Region
/// 2's MRAC law runs in the background during its PID stage, so the first adaptation step
/// there multiplies a finite `P b e x^T` by 1e308: it overflows and RK4 combines infinities
/// into NaN, which the projection's clamp keeps, while `u = u_PID` and the plant stay finite.
/// Before, the run "completed" with F, K NaN in most rows; now it ends with `NonFinite` naming
/// the parameters, inside the horizon, and no recorded row has a non-finite parameter.
#[test]
fn gamma_f_1e308_ends_with_non_finite_parameters() {
    let sc = huge_gamma_f("eq43-case2");
    let r = runner::run(&sc, ControllerKind::Switch).unwrap();
    let horizon = sc.simulation.steps as f64 * sc.simulation.dt;
    match r.status {
        RunStatus::NonFinite { t, what } => {
            assert_eq!(what, "adaptive parameters F, K");
            assert!((0.0..horizon).contains(&t), "t = {t}");
        }
        ref other => panic!("status {other:?}"),
    }
    assert!(r.trace.len() < sc.simulation.steps + 1);
    assert_rows_finite(&r.trace);
}

/// Where the NaN parameters reach `u` (MRAC, `eq43-case1`), the plant goes NaN in the same
/// step and the run reports the divergence; either way no recorded row is non-finite.
#[test]
fn gamma_f_1e308_never_records_non_finite() {
    for name in ["eq43-case1", "eq43-case2"] {
        let sc = huge_gamma_f(name);
        for kind in [ControllerKind::Mrac, ControllerKind::Switch] {
            let r = runner::run(&sc, kind).unwrap();
            assert!(
                matches!(
                    r.status,
                    RunStatus::Completed | RunStatus::Diverged { .. } | RunStatus::NonFinite { .. }
                ),
                "{name} {kind:?}: {:?}",
                r.status
            );
            assert_rows_finite(&r.trace);
        }
    }
}

fn assert_rows_finite(trace: &pwlctl_sim::trace::Trace) {
    for s in trace.iter() {
        if let Some((f, k)) = s.params {
            assert!(
                f.iter().all(|v| v.is_finite()) && k.is_finite(),
                "t = {}",
                s.t
            );
        }
        assert!(s.u.is_finite(), "t = {}", s.t);
    }
}

/// The unedited presets still complete (the watch does not fire on a healthy run).
#[test]
fn presets_still_complete() {
    for name in ["eq43-case1", "eq43-case2"] {
        let sc = Scenario::from_text(&preset_text(name), name, None).unwrap();
        for kind in [ControllerKind::Mrac, ControllerKind::Switch] {
            let r = runner::run(&sc, kind).unwrap();
            assert_eq!(r.status, RunStatus::Completed, "{name} {kind:?}");
            assert_eq!(r.trace.len(), sc.simulation.steps + 1);
        }
    }
}

//! The literal and SI readings of eqs. (43)-(45) run, and behave as documented: the literal
//! reading diverges under every controller, the SI reading is degenerate (the piston does not
//! move).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;

use pwlctl_sim::runner::run;
use pwlctl_sim::scenario::{ControllerKind, Scenario};
use pwlctl_sim::solver::RunStatus;

fn load(name: &str) -> Scenario {
    Scenario::load(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join(format!("../../examples/readings/{name}.toml")),
    )
    .unwrap()
}

#[test]
fn literal_reading_diverges_for_every_controller() {
    let sc = load("literal-case1");
    // a22 = -gamma_1 * 128 mu l_p/(pi d_p^4) (S - S2)(S - S1) with the numbers as printed:
    // 229 * 3.3247 * 48 = 3.6545e4 > 0, an open-loop growth rate of about 3.6e4 1/s.
    assert!(sc.pwl("test").unwrap().a[0][(1, 1)] > 3.6e4);
    for kind in [
        ControllerKind::Pid,
        ControllerKind::Mrac,
        ControllerKind::Switch,
    ] {
        let r = run(&sc, kind).unwrap();
        assert!(
            matches!(r.status, RunStatus::Diverged { t } if t < 1.0),
            "{kind:?}: {:?}",
            r.status
        );
    }
}

#[test]
fn si_reading_is_degenerate() {
    let sc = load("si-case1");
    // b2 = (S - S1) k_pv p_in / m = 8e-6 m^2: the input barely reaches the piston.
    approx::assert_relative_eq!(sc.pwl("test").unwrap().b[0][1], 8e-6);
    for kind in [ControllerKind::Pid, ControllerKind::Mrac] {
        let r = run(&sc, kind).unwrap();
        assert_eq!(r.status, RunStatus::Completed, "{kind:?}");
        let biggest = r.trace.iter().map(|s| s.x[0].abs()).fold(0.0, f64::max);
        assert!(biggest < 1e-6, "{kind:?}: |x1| reached {biggest}");
    }
}

//! The closed loop of `pwlctl-pil` against the simulator's own sampled solver: with the `f64`
//! controller it must give `pwlctl_sim::runner::run`'s trace bit for bit (it mirrors
//! `solver::run_sampled`), and it must refuse scenarios of another solver. No QEMU.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::time::Duration;

use pwlctl_core::block::Method;
use pwlctl_pil::closed_loop::run_loop;
use pwlctl_pil::run::sampled_variant;
use pwlctl_pil::target::{PilError, Sizes, Target};
use pwlctl_sim::build;
use pwlctl_sim::scenario::{ControllerKind, Scenario};

fn load(rel: &str) -> Scenario {
    Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(rel),
    )
    .unwrap()
}

fn same_as_runner(sc: &Scenario, kind: ControllerKind) {
    let mut ctl = build::sampled_controller::<f64>(sc, kind, Method::Rk4).unwrap();
    let ours = run_loop::<f64>(sc, ctl.as_mut()).unwrap();
    let theirs = pwlctl_sim::runner::run(sc, kind).unwrap();
    assert_eq!(ours.status, theirs.status);
    assert_eq!(ours.trace.n, theirs.trace.n);
    assert_eq!(ours.trace.len(), theirs.trace.len());
    for (a, b) in ours.trace.iter().zip(theirs.trace.iter()) {
        assert_eq!(a.t.to_bits(), b.t.to_bits());
        assert_eq!(a.r.to_bits(), b.r.to_bits());
        assert_eq!(
            (a.region, a.ref_region, a.stage, a.handover),
            (b.region, b.ref_region, b.stage, b.handover),
            "t={}",
            a.t
        );
        assert_eq!(a.u.to_bits(), b.u.to_bits(), "t={}", a.t);
        assert_eq!(a.u_pid.to_bits(), b.u_pid.to_bits());
        assert_eq!(a.u_mrac.to_bits(), b.u_mrac.to_bits());
        assert_eq!(a.criterion.map(f64::to_bits), b.criterion.map(f64::to_bits));
        for (p, q) in a.x.iter().zip(b.x) {
            assert_eq!(p.to_bits(), q.to_bits(), "t={}", a.t);
        }
    }
}

#[test]
fn the_f64_loop_is_the_simulators_sampled_solver_bit_for_bit() {
    let sine = load("examples/sine-eq45.toml");
    for kind in ControllerKind::ALL {
        same_as_runner(&sine, kind);
    }
    // Joint-solver scenarios run as sampled ones, with hand-overs (paper, identifier) and
    // three regions.
    for (f, kind) in [
        ("examples/paper/eq43-case1.toml", ControllerKind::Switch),
        (
            "examples/switching/eq45-case1-identifier.toml",
            ControllerKind::Switch,
        ),
        ("examples/three-region.toml", ControllerKind::Switch),
    ] {
        same_as_runner(&sampled_variant(&load(f), 10).unwrap(), kind);
    }
}

#[test]
fn a_scenario_of_another_solver_is_refused_naming_the_key() {
    let sc = load("examples/paper/eq43-case1.toml");
    let mut ctl =
        build::sampled_controller::<f32>(&sc, ControllerKind::Switch, Method::Rk4).unwrap();
    let e = run_loop::<f32>(&sc, ctl.as_mut()).unwrap_err();
    assert_eq!(e.key, "simulation.solver");
    assert!(e.reason.contains("joint_rk4"), "{}", e.reason);
    let e = pwlctl_pil::run_pil(&sc, ControllerKind::Switch, &Default::default()).unwrap_err();
    assert!(e.to_string().contains("`sampled` solver"), "{e}");
}

#[test]
fn a_missing_emulator_is_a_clear_error() {
    let e = Target::start_with(
        "/nonexistent/qemu-system-arm",
        Path::new("firmware.elf"),
        Duration::from_secs(1),
    )
    .unwrap_err();
    assert!(matches!(e, PilError::QemuMissing { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(msg.contains("/nonexistent/qemu-system-arm"), "{msg}");
    assert!(
        msg.contains("apt-get install --no-install-recommends qemu-system-arm"),
        "{msg}"
    );
}

#[test]
fn sizes_beyond_the_firmware_are_refused() {
    assert!(Sizes { n: 4, l: 4, h: 4 }.check().is_ok());
    let e = Sizes { n: 5, l: 2, h: 1 }.check().unwrap_err();
    assert!(
        e.to_string().contains("1 to 4 states, the scenario has 5"),
        "{e}"
    );
    let e = Sizes { n: 2, l: 8, h: 1 }.check().unwrap_err();
    assert!(e.to_string().contains("regions"), "{e}");
}

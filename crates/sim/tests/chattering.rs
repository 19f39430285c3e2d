//! Chattering detection in every solver, the adaptive solver's `chattering` status, and
//! `regions.hysteresis` on the eq43 MRAC preset (issue 14). The scenarios are
//! `examples/chattering/sliding.toml` (a sliding mode, derived below) and
//! `examples/faults/eq43-hysteresis.toml` against `examples/paper/eq43-case1.toml`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use approx::assert_abs_diff_eq;
use pwlctl_sim::chatter::MAX_KEPT_CROSSINGS;
use pwlctl_sim::runner;
use pwlctl_sim::scenario::{ControllerKind, Scenario, SolverSettings};
use pwlctl_sim::solver::{RunStatus, Switching};

/// Times compared with the sample period's resolution.
const T_TOL: f64 = 0.011;

fn path(rel: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../")
        .join(rel)
}

fn load(rel: &str) -> Scenario {
    Scenario::load(&path(rel)).unwrap()
}

fn text(rel: &str) -> String {
    std::fs::read_to_string(path(rel)).unwrap()
}

fn adaptive(sc: &mut Scenario, switching: Switching) {
    sc.simulation.solver = SolverSettings::Adaptive {
        rtol: 1e-10,
        atol: 1e-12,
        switching,
        max_steps: pwlctl_sim::solver::DEFAULT_MAX_STEPS,
    };
}

/// The sliding plant under the fixed-step solvers. By hand: `x1' = +1` below the boundary and
/// `-1` above, `dt = 0.01`, so `x1(k) = -0.5 + 0.01 k` reaches 0 at sample 50 (up to
/// round-off: just above or just below it); from there each step of `-/+0.01` crosses back, so
/// the region changes at every sample from 50 (or 51) to 4000: 3951 (or 3950) of 4001 samples.
/// The run is valid and completes; the report says it chatters, in one episode from
/// `t = 0.5` to the end. `x_m` stays at 0 (r = 0): the reference model's region never changes.
#[test]
fn fixed_step_sliding_completes_and_reports_chattering() {
    for solver in ["joint_rk4", "sampled"] {
        let mut sc = load("examples/chattering/sliding.toml");
        if solver == "sampled" {
            sc.simulation.solver = SolverSettings::Sampled {
                method: pwlctl_core::block::Method::Rk4,
                euler_pid_integrator: false,
                substeps: 1,
            };
        }
        let r = runner::run(&sc, ControllerKind::Pid).unwrap();
        assert_eq!(r.status, RunStatus::Completed, "{solver}");
        let c = &r.chatter;
        assert!(c.chattering, "{solver}");
        let plant = c.plant.as_ref().unwrap();
        assert!(
            (3950..=3951).contains(&plant.changes),
            "{solver}: {}",
            plant.changes
        );
        assert_eq!(c.controller.changes, plant.changes, "{solver}");
        assert_eq!(c.reference.changes, 0, "{solver}");
        assert_eq!(plant.episodes_total, 1, "{solver}");
        let e = &plant.episodes[0];
        assert_abs_diff_eq!(e.start, 0.5, epsilon = T_TOL);
        assert_abs_diff_eq!(e.end, 40.0, epsilon = T_TOL);
        assert_abs_diff_eq!(plant.time_chattering, 39.5, epsilon = 2.0 * T_TOL);
        assert_eq!(e.changes, plant.changes);
        // Where: the boundary between regions 1 and 2, at x1 = 0 (within one step).
        assert_eq!((e.from.min(e.to), e.from.max(e.to)), (1, 2));
        assert_abs_diff_eq!(e.x[0], 0.0, epsilon = 0.011);
    }
}

/// The adaptive solver on the sliding plant: each located crossing is followed by another a
/// few 1e-13 s later; it stops in the sample interval [0.5, 0.51) after `max_crossings`, with
/// the status `chattering`, the count, the region pair and the state (on the boundary).
#[test]
fn adaptive_sliding_ends_with_the_chattering_status() {
    for switching in [Switching::Sampled, Switching::Located] {
        let mut sc = load("examples/chattering/sliding.toml");
        adaptive(&mut sc, switching);
        sc.chatter.max_crossings = 50;
        let r = runner::run(&sc, ControllerKind::Pid).unwrap();
        let RunStatus::Chattering { t, events } = r.status else {
            panic!("{switching:?}: {:?}", r.status);
        };
        assert_eq!(events, 51, "{switching:?}");
        assert_abs_diff_eq!(t, 0.5, epsilon = T_TOL);
        let stop = r.chatter.stop.as_ref().unwrap();
        assert!(r.chatter.chattering);
        assert_eq!(stop.crossings, 51);
        assert_abs_diff_eq!(stop.t_sample, 0.5, epsilon = 1e-9);
        assert_eq!((stop.from.min(stop.to), stop.from.max(stop.to)), (1, 2));
        assert_abs_diff_eq!(stop.x[0], 0.0, epsilon = 1e-6);
        assert!(r.chatter.located_crossings >= 51);
        assert_eq!(r.crossings.len() as u64, r.chatter.located_crossings);
    }
}

/// The crossings kept are bounded, and all are counted.
#[test]
fn located_crossings_are_bounded() {
    let mut sc = load("examples/chattering/sliding.toml");
    adaptive(&mut sc, Switching::Sampled);
    sc.chatter.max_crossings = MAX_KEPT_CROSSINGS + 200;
    let r = runner::run(&sc, ControllerKind::Pid).unwrap();
    assert!(
        matches!(r.status, RunStatus::Chattering { .. }),
        "{:?}",
        r.status
    );
    assert_eq!(r.crossings.len(), MAX_KEPT_CROSSINGS);
    assert!(r.chatter.located_crossings > (MAX_KEPT_CROSSINGS + 200) as u64);
}

/// The eq43 Case 1 preset with the MRAC controller, joint RK4. Without a band, the state
/// oscillates around the boundary `x1 = 0.1` (between about 0.07 and 0.11 from 10 to 19.5 s): the
/// region changes at about every fifth sample, each change swapping the MRAC's parameter set
/// (one per region, adapting only there), from 8.37 s until
/// the reference steps at 20 s: 200 changes, one episode (the default detector: 10 changes in
/// 100 samples). With the band 0.05 (examples/faults/eq43-hysteresis.toml) the controller holds
/// its region while `x1` stays within 0.05 of the boundary, which the oscillation's excursions
/// (about -0.03 and +0.01) do, so the alternation that sustains it stops: the counts (measured
/// with this test and `pwlctl run`, docs/faults.md) drop from 200 to 12 for the controller and
/// to 14 for the plant's own region (which has no band), and nothing chatters.
#[test]
fn hysteresis_removes_the_chattering_of_the_eq43_mrac_preset() {
    let plain = runner::run(
        &load("examples/paper/eq43-case1.toml"),
        ControllerKind::Mrac,
    )
    .unwrap();
    assert_eq!(plain.status, RunStatus::Completed);
    let c = &plain.chatter;
    assert!(c.chattering);
    assert_eq!(c.controller.changes, 200);
    assert_eq!(c.plant.as_ref().unwrap().changes, 200);
    assert_eq!(c.controller.episodes_total, 1);
    let e = &c.controller.episodes[0];
    assert_abs_diff_eq!(e.start, 8.37, epsilon = T_TOL);
    assert_abs_diff_eq!(e.end, 20.01, epsilon = T_TOL);

    let band = load("examples/faults/eq43-hysteresis.toml");
    assert_abs_diff_eq!(band.hysteresis, 0.05);
    // A sweep or compare sets the key by its path: the same band on the preset.
    let via = load("examples/paper/eq43-case1.toml")
        .with_overrides(&[("regions.hysteresis".into(), toml::Value::Float(0.05))])
        .unwrap();
    assert_abs_diff_eq!(via.hysteresis, 0.05);
    let h = runner::run(&band, ControllerKind::Mrac).unwrap();
    assert_eq!(h.status, RunStatus::Completed);
    assert!(!h.chatter.chattering, "{:?}", h.chatter);
    assert_eq!(h.chatter.controller.changes, 12);
    assert_eq!(h.chatter.plant.as_ref().unwrap().changes, 14);
    // The plant's region differs from the controller's inside the band.
    assert!(
        h.trace.iter().any(|s| (s.x[0] > 0.1) != (s.region == 2)),
        "the controller's region never differed from the plant's"
    );

    // The located adaptive solver locates the band's edges as events: the band works there too.
    let mut located = band.clone();
    adaptive(&mut located, Switching::Located);
    let l = runner::run(&located, ControllerKind::Mrac).unwrap();
    assert_eq!(l.status, RunStatus::Completed);
    assert!(!l.chatter.chattering);
    assert!(
        l.chatter.controller.changes < 20,
        "{}",
        l.chatter.controller.changes
    );
}

/// `hysteresis = 0` is the plain classification bit for bit.
#[test]
fn a_zero_band_changes_nothing() {
    let src = text("examples/paper/eq43-case1.toml");
    let zero = src.replace("value = 0.1\n", "value = 0.1\nhysteresis = 0.0\n");
    assert_ne!(zero, src);
    let a = runner::run(
        &load("examples/paper/eq43-case1.toml"),
        ControllerKind::Switch,
    )
    .unwrap();
    let sc = Scenario::from_text(&zero, "zero.toml", None).unwrap();
    let b = runner::run(&sc, ControllerKind::Switch).unwrap();
    assert_eq!(a.trace.len(), b.trace.len());
    for j in 0..2 {
        for (p, q) in a.trace.x(j).iter().zip(b.trace.x(j)) {
            assert_eq!(p.to_bits(), q.to_bits());
        }
    }
    assert_eq!(a.chatter, b.chatter);
}

/// Bad settings name their key.
#[test]
fn bad_settings_name_the_key() {
    let src = text("examples/paper/eq43-case1.toml");
    let cases = [
        (
            "value = 0.1\n",
            "value = 0.1\nhysteresis = -0.1\n",
            "regions.hysteresis",
        ),
        (
            "value = 0.1\n",
            "value = 0.1\nhysteresis = inf\n",
            "regions.hysteresis",
        ),
        (
            "dt = 0.01\n",
            "dt = 0.01\nchatter_window = 0\n",
            "simulation.chatter_window",
        ),
        (
            "dt = 0.01\n",
            "dt = 0.01\nchatter_window = 5\nchatter_changes = 6\n",
            "simulation.chatter_changes",
        ),
        (
            "dt = 0.01\n",
            "dt = 0.01\nchatter_changes = 0\n",
            "simulation.chatter_changes",
        ),
        // max_crossings is the adaptive solver's: refused with joint_rk4.
        (
            "dt = 0.01\n",
            "dt = 0.01\nmax_crossings = 10\n",
            "simulation.max_crossings",
        ),
        (
            "solver = \"joint_rk4\"\n",
            "solver = \"adaptive\"\nmax_crossings = 0\n",
            "simulation.max_crossings",
        ),
    ];
    for (from, to, key) in cases {
        let t = src.replacen(from, to, 1);
        assert_ne!(t, src, "{to}");
        let e = Scenario::from_text(&t, "bad.toml", None).unwrap_err();
        assert_eq!(e.key, key, "{to}: {e}");
    }
}

//! A run that stops because a state lies in no region says which state, its value, the region
//! it left and the half-spaces that exclude it (issue 13: the reference model's `x_m = 0` in a
//! gap was blamed on the plant).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use approx::assert_abs_diff_eq;
use pwlctl_sim::runner;
use pwlctl_sim::scenario::Scenario;
use pwlctl_sim::solver::{OutsideState, RunStatus, Violation, violations};

/// Tolerance on values computed exactly from the file's numbers (one product and a sum).
const EXACT: f64 = 1e-12;

/// `examples/three-region.toml` with region 2 shrunk to `0.2 <= x1 <= 0.5`: a gap
/// `-0.5 < x1 < 0.2` around the origin.
fn gap(source: &str, solver: &str, x0: &str) -> Scenario {
    let text = format!(
        r#"
name = "gap"
[plant]
kind = "matrices"
[[plant.region]]
a = [[0.0, 1.0], [-2.0, -1.0]]
b = [0.0, 1.0]
[[plant.region]]
a = [[0.0, 1.0], [1.0, -0.5]]
b = [0.0, 1.5]
[[plant.region]]
a = [[0.0, 1.0], [-6.0, -2.0]]
b = [0.0, 0.8]
[regions]
kind = "polyhedra"
[[regions.region]]
halfspace = [{{ row = [1.0, 0.0], rhs = -0.5 }}]
[[regions.region]]
halfspace = [{{ row = [-1.0, 0.0], rhs = -0.2 }}, {{ row = [1.0, 0.0], rhs = 0.5 }}]
[[regions.region]]
halfspace = [{{ row = [-1.0, 0.0], rhs = -0.5 }}]
[reference_model]
source = "{source}"
[[reference_model.region]]
a = [[0.0, 1.0], [-4.0, -4.0]]
b = [0.0, 4.0]
[[reference_model.region]]
a = [[0.0, 1.0], [-4.0, -4.0]]
b = [0.0, 4.0]
[[reference_model.region]]
a = [[0.0, 1.0], [-4.0, -4.0]]
b = [0.0, 4.0]
[controller]
kind = "pid"
[[controller.pid.region]]
kp = [10.0, 3.0]
ki = [5.0, 1.0]
[[controller.pid.region]]
kp = [10.0, 3.0]
ki = [5.0, 1.0]
[[controller.pid.region]]
kp = [10.0, 3.0]
ki = [5.0, 1.0]
[reference]
kind = "square"
amplitude = 1.0
period = 10.0
[simulation]
{solver}
dt = 0.01
t_end = 10.0
x0 = {x0}
"#
    );
    Scenario::from_text(&text, "gap.toml", None).unwrap()
}

const SOLVERS: [&str; 4] = [
    "solver = \"joint_rk4\"",
    "solver = \"sampled\"",
    "solver = \"adaptive\"",
    "solver = \"adaptive\"\nswitching = \"located\"",
];

fn outside(st: &RunStatus) -> (f64, OutsideState, Vec<f64>, Option<usize>, Vec<Violation>) {
    match st {
        RunStatus::OutsidePartition {
            t,
            state,
            x,
            left,
            violated,
        } => (*t, *state, x.clone(), *left, violated.clone()),
        other => panic!("expected outside_partition, got {other:?}"),
    }
}

/// The gap's half-spaces at the origin, by hand: region 1 `x1 <= -0.5` is exceeded by
/// `0 - (-0.5) = 0.5` (half-space 1); region 2's `-x1 <= -0.2` by `0 + 0.2 = 0.2` (half-space
/// 1; its `x1 <= 0.5` holds); region 3's `-x1 <= -0.5` by `0.5`.
fn assert_origin_violations(v: &[Violation]) {
    let want = [(1, 1, 0.5), (2, 1, 0.2), (3, 1, 0.5)];
    assert_eq!(v.len(), want.len(), "{v:?}");
    for (v, (region, halfspace, excess)) in v.iter().zip(want) {
        assert_eq!((v.region, v.halfspace), (region, halfspace), "{v:?}");
        assert_abs_diff_eq!(v.excess, excess, epsilon = EXACT);
    }
}

#[test]
fn reference_model_in_a_gap_is_named_under_every_solver() {
    for solver in SOLVERS {
        // The plant starts in region 2 (x1 = 0.3); x_m starts at 0, in the gap.
        let sc = gap("reference", solver, "[0.3, 0.0]");
        let res = runner::run(&sc, sc.controller.kind).unwrap();
        let (t, state, x, left, violated) = outside(&res.status);
        assert_abs_diff_eq!(t, 0.0);
        assert_eq!(state, OutsideState::ReferenceModel, "{solver}");
        assert_eq!(x.len(), 2);
        assert_abs_diff_eq!(x[0], 0.0);
        assert_abs_diff_eq!(x[1], 0.0);
        assert_eq!(left, None, "{solver}: x_m was never in a region");
        assert_origin_violations(&violated);
    }
}

#[test]
fn plant_starting_in_a_gap_is_the_plants() {
    for solver in SOLVERS {
        let sc = gap("plant", solver, "[0.0, 0.0]");
        let res = runner::run(&sc, sc.controller.kind).unwrap();
        let (t, state, x, left, violated) = outside(&res.status);
        assert_abs_diff_eq!(t, 0.0);
        assert_eq!(state, OutsideState::Plant, "{solver}");
        assert_eq!(x.len(), 2);
        assert_eq!(left, None);
        assert_origin_violations(&violated);
    }
}

#[test]
fn plant_leaving_its_region_names_the_region_and_half_space() {
    // From x1 = 0.3 toward r = +1 the PID drives x1 up and later down (r = -1 after 5 s):
    // somewhere x1 drops below 0.2, into the gap, out of region 2 across its half-space 1.
    for solver in SOLVERS.iter().take(3) {
        let sc = gap("plant", solver, "[0.3, 0.0]");
        let res = runner::run(&sc, sc.controller.kind).unwrap();
        let (t, state, x, left, violated) = outside(&res.status);
        assert!(t > 0.0, "{solver}: t = {t}");
        assert_eq!(state, OutsideState::Plant, "{solver}");
        assert_eq!(left, Some(2), "{solver}");
        assert!(
            x[0] < 0.2 && x[0] > -0.5,
            "{solver}: x = {x:?} not in the gap"
        );
        let r2 = violated.iter().find(|v| v.region == 2).unwrap();
        assert_eq!(r2.halfspace, 1);
        // The excess is exactly how far x1 lies below 0.2.
        assert_abs_diff_eq!(r2.excess, 0.2 - x[0], epsilon = EXACT);
        // The last recorded sample was in region 2.
        assert_eq!(res.trace.last().unwrap().region, 2, "{solver}");
    }
}

#[test]
fn violations_by_hand() {
    // Region 1: x1 + x2 <= 1 and -x2 <= 0; region 2: the whole space minus nothing (no rows).
    let regions = vec![
        vec![(vec![1.0, 1.0], 1.0), (vec![0.0, -1.0], 0.0)],
        vec![(vec![1.0, 0.0], -3.0)],
    ];
    // x = (2, -1): row 1 gives 2 - 1 - 1 = 0 (holds), row 2 gives 1 - 0 = 1 (violated);
    // region 2: 2 - (-3) = 5.
    let v = violations(&regions, &[2.0, -1.0]);
    assert_eq!(v.len(), 2);
    assert_eq!((v[0].region, v[0].halfspace), (1, 2));
    assert_abs_diff_eq!(v[0].excess, 1.0, epsilon = EXACT);
    assert_eq!((v[1].region, v[1].halfspace), (2, 1));
    assert_abs_diff_eq!(v[1].excess, 5.0, epsilon = EXACT);
    // Inside region 1: nothing for it.
    let v = violations(&regions, &[0.0, 0.5]);
    assert_eq!(v.len(), 1);
    assert_eq!(v[0].region, 2);
}

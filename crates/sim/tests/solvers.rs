//! Solvers against problems with known solutions.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nalgebra::{Matrix1, Matrix2, RowVector1, RowVector2, SVector, Vector1, Vector2};
use pwlctl_core::pid::{Pid, PidGains, PidSpec};
use pwlctl_core::refmodel::{RefRegionSource, ReferenceModel};
use pwlctl_core::region::Partition;
use pwlctl_sim::plant::FixedPlant;
use pwlctl_sim::signal::Signal;
use pwlctl_sim::solver::{DEFAULT_MAX_STEPS, RunSpec, Solver, Switching, run};

/// A PID with zero gains: `u = 0`, so the plant runs open loop (its reference model is inert).
fn zero_pid1() -> Pid<f64, 1, 2, 1> {
    let part = Partition::<f64, 1, 2, 1>::threshold(0, 0.5).unwrap();
    let rm = ReferenceModel::try_new(
        part,
        [Matrix1::new(-1.0); 2],
        [Vector1::new(0.0); 2],
        RefRegionSource::default(),
    )
    .unwrap();
    Pid::try_new(
        rm,
        PidSpec::new([PidGains::pi(RowVector1::new(0.0), RowVector1::new(0.0)); 2]),
    )
    .unwrap()
}

/// Region 1 (x <= 0.5): x' = -x + 1; region 2 (x >= 0.5): x' = -2 x + 2. From x(0) = 0,
/// x(t) = 1 - e^-t reaches 0.5 at t* = ln 2; then x(t) = 1 - 0.5 e^(-2 (t - t*)).
fn crossing_spec(solver: Solver, dt: f64, steps: usize, signal: &Signal) -> RunSpec<'_, 1, 2, 1> {
    RunSpec {
        plant: FixedPlant {
            a: [Matrix1::new(-1.0), Matrix1::new(-2.0)],
            b: [Vector1::new(0.0); 2],
            c: [Vector1::new(1.0), Vector1::new(2.0)],
        },
        partition: Partition::threshold(0, 0.5).unwrap(),
        signal,
        x0: SVector::zeros(),
        dt,
        steps,
        solver,
        shared_partition: false,
    }
}

fn exact(t: f64) -> f64 {
    let ts = std::f64::consts::LN_2;
    if t <= ts {
        1.0 - (-t).exp()
    } else {
        1.0 - 0.5 * (-2.0 * (t - ts)).exp()
    }
}

#[test]
fn adaptive_solver_locates_the_analytic_crossing() {
    let sig = Signal::Constant(0.0);
    let spec = crossing_spec(
        Solver::Adaptive {
            rtol: 1e-12,
            atol: 1e-14,
            switching: Switching::Sampled,
            max_steps: DEFAULT_MAX_STEPS,
        },
        0.1,
        20,
        &sig,
    );
    let res = run(&zero_pid1(), &spec);
    assert_eq!(res.crossings.len(), 1, "{:?}", res.crossings);
    let c = res.crossings[0];
    assert_eq!((c.from, c.to), (1, 2));
    let err = (c.t - std::f64::consts::LN_2).abs();
    assert!(err < 1e-9, "crossing at {} (error {err:e})", c.t);
    for s in res.trace.iter() {
        assert!(
            (s.x[0] - exact(s.t)).abs() < 1e-9,
            "t = {}: {} vs {}",
            s.t,
            s.x[0],
            exact(s.t)
        );
    }
}

#[test]
fn joint_rk4_switches_at_samples_and_converges_to_the_exact_solution() {
    // The joint RK4 keeps the plant region of t_k over the step, so its error near the crossing is
    // first order in dt: halving dt roughly halves it.
    let sig = Signal::Constant(0.0);
    let err = |dt: f64| {
        let steps = (2.0 / dt).round() as usize;
        let res = run(
            &zero_pid1(),
            &crossing_spec(Solver::JointRk4, dt, steps, &sig),
        );
        (res.trace.last().unwrap().x[0] - exact(2.0)).abs()
    };
    let (e1, e2, e3) = (err(0.01), err(0.005), err(0.0025));
    assert!(e1 > e2 && e2 > e3, "{e1:e} {e2:e} {e3:e}");
    assert!(e3 < 1e-3);
}

/// A damped oscillator x'' + 0.2 x' + x = 0 from x = (1, 0), open loop (u = 0), one region.
fn oscillator(solver: Solver, dt: f64, t_end: f64, sig: &Signal) -> f64 {
    let part = Partition::<f64, 2, 1, 1>::single();
    let am = Matrix2::new(0.0, 1.0, -1.0, -1.0);
    let rm = ReferenceModel::try_new(part, [am], [Vector2::zeros()], RefRegionSource::default())
        .unwrap();
    let pid = Pid::try_new(
        rm,
        PidSpec::new([PidGains::pi(RowVector2::zeros(), RowVector2::zeros())]),
    )
    .unwrap();
    let spec = RunSpec {
        plant: FixedPlant {
            a: [Matrix2::new(0.0, 1.0, -1.0, -0.2)],
            b: [Vector2::zeros()],
            c: [Vector2::zeros()],
        },
        partition: part,
        signal: sig,
        x0: Vector2::new(1.0, 0.0),
        dt,
        steps: (t_end / dt).round() as usize,
        solver,
        // The PID's reference model is built on `part`.
        shared_partition: true,
    };
    let res = run(&pid, &spec);
    let s = res.trace.last().unwrap();
    // Exact: x(t) = e^(-0.1 t) (cos(w t) + 0.1/w sin(w t)), w = sqrt(0.99).
    let w = 0.99f64.sqrt();
    let t = s.t;
    let x = (-0.1 * t).exp() * ((w * t).cos() + 0.1 / w * (w * t).sin());
    (s.x[0] - x).abs()
}

#[test]
fn joint_rk4_is_fourth_order() {
    let sig = Signal::Constant(0.0);
    let e: Vec<f64> = [0.1, 0.05, 0.025]
        .iter()
        .map(|&dt| oscillator(Solver::JointRk4, dt, 5.0, &sig))
        .collect();
    for w in e.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!(
            (order - 4.0).abs() < 0.3,
            "observed order {order} from errors {e:?}"
        );
    }
}

#[test]
fn adaptive_agrees_with_small_step_rk4_without_crossings() {
    let sig = Signal::Constant(0.0);
    let a = oscillator(
        Solver::Adaptive {
            rtol: 1e-12,
            atol: 1e-14,
            switching: Switching::Sampled,
            max_steps: DEFAULT_MAX_STEPS,
        },
        0.05,
        5.0,
        &sig,
    );
    let b = oscillator(Solver::JointRk4, 0.001, 5.0, &sig);
    assert!(
        a < 1e-10 && b < 1e-10,
        "adaptive error {a:e}, RK4 (dt = 1e-3) error {b:e}"
    );
}

#[test]
fn sampled_semantics_hold_u_constant_and_converge() {
    // Open loop, u = 0: the zero-order hold changes nothing, and the plant's RK4 sub-steps are
    // fourth order as well.
    let sig = Signal::Constant(0.0);
    let solver = |m| Solver::Sampled {
        method: pwlctl_core::block::Method::Rk4,
        substeps: m,
    };
    let e1 = oscillator(solver(1), 0.1, 5.0, &sig);
    let e2 = oscillator(solver(2), 0.1, 5.0, &sig);
    let order = (e1 / e2).log2();
    assert!((order - 4.0).abs() < 0.3, "order {order}");
}

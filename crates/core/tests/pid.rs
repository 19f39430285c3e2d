//! Hand-derived unit tests of the PID law (module `pid`): the P, I and D parts, the derivative
//! filter, output limits, anti-windup, integrator policies and bumpless transfer.
//!
//! Unless said otherwise the reference is `r = 0` with `x_m(0) = 0`, so `x_m' = A_m 0 + b_m 0 = 0`
//! keeps `x_m = 0` and the error is `e = x_m - x = -x` exactly. Gains are the paper's (49).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use approx::assert_abs_diff_eq;
use common::{col, pi_gains, pid, ref_model, row};
use nalgebra::{Matrix1, Vector1};
use pwlctl_core::block::Block;
use pwlctl_core::pid::{PidCont, PidState};
use pwlctl_core::prelude::*;
use pwlctl_core::shared::RegionState;

/// Tolerance for values computed with a handful of `f64` operations.
const TOL: f64 = 1e-12;
/// Tolerance for the same values in `f32`.
const TOL32: f32 = 1e-5;
/// Sample period (s).
const DT: f64 = 0.01;

fn pid_with(spec: impl FnOnce(&mut PidSpec<f64, 2, 2>)) -> Pid<f64, 2, 2, 1> {
    let mut s = PidSpec::new(pi_gains());
    spec(&mut s);
    Pid::try_new(ref_model(), s).unwrap()
}

#[test]
fn proportional_part_per_region() {
    let mut ctl = Sampled::new(pid::<f64>(), Method::Rk4);
    // Region 1 (x1 = -0.5 <= 0.1): e = [0.5, -0.2], u_p = 20*0.5 + 1*(-0.2) = 9.8.
    let out = ctl.step(0.0, &col(-0.5, 0.2), DT).unwrap();
    assert_eq!((out.region, out.ref_region, out.stage), (0, 0, Stage::Pid));
    assert_abs_diff_eq!(out.e, col(0.5, -0.2), epsilon = TOL);
    assert_abs_diff_eq!(out.u_p, 9.8, epsilon = TOL);
    assert_abs_diff_eq!(out.u_i, 0.0, epsilon = TOL);
    assert_abs_diff_eq!(out.u_d, 0.0, epsilon = TOL);
    assert_abs_diff_eq!(out.u, 9.8, epsilon = TOL);
    assert_abs_diff_eq!(out.u_pid_unsat, 9.8, epsilon = TOL);
    assert_abs_diff_eq!(out.u_pid_sat, 9.8, epsilon = TOL);
    assert_abs_diff_eq!(out.u_mrac, 0.0, epsilon = TOL);
    assert!(!out.saturated);
    assert!(out.x_hat.is_none() && out.criterion.is_none());
    // Region 2 (x1 = 0.5): e = [-0.5, -0.2], u_p = 15*(-0.5) + 3*(-0.2) = -8.1. The shared
    // integrator holds z = dt e_1 = [0.005, -0.002]: u_i = 2*0.005 + 2*(-0.002) = 0.006.
    let out = ctl.step(0.0, &col(0.5, 0.2), DT).unwrap();
    assert_eq!(out.region, 1);
    assert_abs_diff_eq!(out.u_p, -8.1, epsilon = TOL);
    assert_abs_diff_eq!(out.u_i, 0.006, epsilon = TOL);
    assert_abs_diff_eq!(out.u, -8.094, epsilon = TOL);
}

#[test]
fn proportional_part_f32() {
    // Same arithmetic as `proportional_part_per_region`, in f32.
    let mut ctl = Sampled::new(pid::<f32>(), Method::Rk4);
    let out = ctl.step(0.0, &col(-0.5, 0.2), 0.01).unwrap();
    assert_abs_diff_eq!(out.u, 9.8f32, epsilon = TOL32);
    let out = ctl.step(0.0, &col(0.5, 0.2), 0.01).unwrap();
    assert_abs_diff_eq!(out.u_p, -8.1f32, epsilon = TOL32);
    assert_abs_diff_eq!(out.u_i, 0.006f32, epsilon = TOL32);
}

#[test]
fn integral_part_accumulates_dt_times_e() {
    // With e constant, z' = e integrates exactly by Euler and RK4 alike: after 3 samples
    // z = 3 * 0.01 * [0.5, -0.2] = [0.015, -0.006], so u_i = 10*0.015 + 1*(-0.006) = 0.144
    // and u = 9.8 + 0.144 = 9.944 at the fourth sample.
    for method in [Method::Euler, Method::Rk4] {
        let mut ctl = Sampled::new(pid::<f64>(), method);
        for _ in 0..3 {
            ctl.step(0.0, &col(-0.5, 0.2), DT).unwrap();
        }
        assert_abs_diff_eq!(ctl.cont().pid.z[0], col(0.015, -0.006), epsilon = TOL);
        let out = ctl.step(0.0, &col(-0.5, 0.2), DT).unwrap();
        assert_abs_diff_eq!(out.u_i, 0.144, epsilon = TOL);
        assert_abs_diff_eq!(out.u, 9.944, epsilon = TOL);
    }
}

#[test]
fn integral_of_a_moving_reference_matches_analytic() {
    // One state, one region: x_m' = -a x_m + b r, x_m(0) = 0, so x_m(s) = (b r / a)(1 - e^{-a s})
    // and, with x held, z(t) = int_0^t (x_m(s) - x) ds = (b r / a)(t - (1 - e^{-a t}) / a) - x t.
    let (a, b, r, x) = (2.0, 3.0, 1.0, 0.25);
    let rm = ReferenceModel::try_new(
        Partition::<f64, 1, 1, 1>::single(),
        [Matrix1::new(-a)],
        [Vector1::new(b)],
        RefRegionSource::ReferenceState,
    )
    .unwrap();
    let gains = [PidGains::pi(Matrix1::new(0.0), Matrix1::new(1.0))];
    let mut ctl = Sampled::new(Pid::try_new(rm, PidSpec::new(gains)).unwrap(), Method::Rk4);
    for _ in 0..10 {
        ctl.step(r, &Vector1::new(x), DT).unwrap();
    }
    let t = 10.0 * DT;
    let z = b * r / a * (t - (1.0 - (-a * t).exp()) / a) - x * t;
    // RK4 on a linear system is its 4th-order Taylor step: the local error is the remainder
    // h^5 |z^(5)| / 120 with |z^(5)| = |x_m''''| = a^3 |x_m'| <= a^3 b r = 24, so 10 steps
    // err by at most 10 * 1e-10 * 24 / 120 = 2e-10.
    const RK4_BOUND: f64 = 2e-10;
    assert_abs_diff_eq!(ctl.cont().pid.z[0][0], z, epsilon = RK4_BOUND);
    let out = ctl.step(r, &Vector1::new(x), DT).unwrap();
    assert_abs_diff_eq!(out.u_i, z, epsilon = RK4_BOUND); // k_i = 1
}

/// Region 1 has only a derivative gain `k_d = [0.1, 0.05]`, filter N = 50 1/s (N dt = 0.5).
fn derivative_only() -> Pid<f64, 2, 2, 1> {
    pid_with(|s| {
        s.gains[0] = PidGains::pid(row(0.0, 0.0), row(0.0, 0.0), row(0.1, 0.05));
        s.derivative_filter = 50.0;
    })
}

#[test]
fn derivative_filter_by_hand() {
    // Sample 1 at x = [-0.5, 0.2]: the filter starts at w = e_1 = [0.5, -0.2] (no kick), u_d = 0;
    // w' = N (e_1 - w) = 0 over the step.
    // Sample 2 at x = [-0.6, 0.1]: e_2 = [0.6, -0.1], e_2 - w = [0.1, 0.1],
    // u_d = N k_d (e_2 - w) = 50 (0.1*0.1 + 0.05*0.1) = 0.75.
    // Over step 2, w - e_2 decays by the factor g: Euler g = 1 - N dt = 0.5; RK4
    // g = 1 - 0.5 + 0.5^2/2 - 0.5^3/6 + 0.5^4/24 = 0.606770833...; sample 3 (same x) gives
    // u_d = 0.75 g: 0.375 (Euler), 0.455078125 (RK4).
    for (method, third) in [(Method::Euler, 0.375), (Method::Rk4, 0.455_078_125)] {
        let mut ctl = Sampled::new(derivative_only(), method);
        let out = ctl.step(0.0, &col(-0.5, 0.2), DT).unwrap();
        assert_abs_diff_eq!(out.u_d, 0.0, epsilon = TOL);
        assert_abs_diff_eq!(ctl.cont().pid.w, col(0.5, -0.2), epsilon = TOL);
        let out = ctl.step(0.0, &col(-0.6, 0.1), DT).unwrap();
        assert_abs_diff_eq!(out.u_d, 0.75, epsilon = TOL);
        assert_abs_diff_eq!(out.u, 0.75, epsilon = TOL);
        let out = ctl.step(0.0, &col(-0.6, 0.1), DT).unwrap();
        assert_abs_diff_eq!(out.u_d, third, epsilon = TOL);
    }
}

#[test]
fn block_output_and_derivative_by_hand() {
    let p = pid_with(|s| {
        s.gains[0].kd = row(0.1, 0.05);
        s.derivative_filter = 50.0;
    });
    let state = PidState {
        xm: col(0.2, -0.1),
        pid: PidCont {
            z: [col(0.1, 0.2), col(9.0, 9.0)],
            w: col(0.3, -0.2),
        },
    };
    let disc = RegionState {
        region: 0,
        ref_region: 1,
        started: true,
    };
    let (r, x) = (1.5, col(-0.3, 0.4));
    let out = p.output(&state, &disc, r, &x, &p.eval(&state, &disc, r, &x));
    // e = x_m - x = [0.5, -0.5]; u_p = 20*0.5 - 0.5 = 9.5; u_i = 10*0.1 + 1*0.2 = 1.2;
    // u_d = 50 (0.1 (0.5 - 0.3) + 0.05 (-0.5 + 0.2)) = 50 (0.02 - 0.015) = 0.25; u = 10.95.
    assert_abs_diff_eq!(out.e, col(0.5, -0.5), epsilon = TOL);
    assert_abs_diff_eq!(out.u_p, 9.5, epsilon = TOL);
    assert_abs_diff_eq!(out.u_i, 1.2, epsilon = TOL);
    assert_abs_diff_eq!(out.u_d, 0.25, epsilon = TOL);
    assert_abs_diff_eq!(out.u, 10.95, epsilon = TOL);
    assert_eq!((out.region, out.ref_region), (0, 1));
    let d = p.derivative(&state, &disc, r, &x, &p.eval(&state, &disc, r, &x));
    // x_m' = A_m2 x_m + b_m r (reference region 2) = [-0.1, -5*0.2 + 5*0.1 + 2*1.5] = [-0.1, 2.5].
    assert_abs_diff_eq!(d.xm, col(-0.1, 2.5), epsilon = TOL);
    // z_1' = e, the unused integrator of region 2 does not move; w' = N (e - w) = [10, -15].
    assert_abs_diff_eq!(d.pid.z[0], col(0.5, -0.5), epsilon = TOL);
    assert_abs_diff_eq!(d.pid.z[1], col(0.0, 0.0), epsilon = TOL);
    assert_abs_diff_eq!(d.pid.w, col(10.0, -15.0), epsilon = TOL);
}

#[test]
fn output_limits_clamp_u() {
    let p = pid_with(|s| {
        s.u_min = -5.0;
        s.u_max = 5.0;
    });
    // Region 1, u_unsat = 9.8 (as above) -> u = 5.
    let out = Sampled::new(p, Method::Rk4)
        .step(0.0, &col(-0.5, 0.2), DT)
        .unwrap();
    assert!(out.saturated);
    assert_abs_diff_eq!(out.u_pid_unsat, 9.8, epsilon = TOL);
    assert_abs_diff_eq!(out.u, 5.0, epsilon = TOL);
    // Region 2, u_unsat = -8.1 -> u = -5.
    let out = Sampled::new(p, Method::Rk4)
        .step(0.0, &col(0.5, 0.2), DT)
        .unwrap();
    assert!(out.saturated);
    assert_abs_diff_eq!(out.u, -5.0, epsilon = TOL);
    // x = [-0.1, 0.2]: u = 20*0.1 - 0.2 = 1.8, inside the limits.
    let out = Sampled::new(p, Method::Rk4)
        .step(0.0, &col(-0.1, 0.2), DT)
        .unwrap();
    assert!(!out.saturated);
    assert_abs_diff_eq!(out.u, 1.8, epsilon = TOL);
}

#[test]
fn clamping_freezes_the_integrator_only_when_pushing_outward() {
    let p = pid_with(|s| {
        s.u_min = -5.0;
        s.u_max = 5.0;
        s.anti_windup = AntiWindup::Clamping;
    });
    // Upper limit: u_unsat = 9.8 > 5 and k_i e = 10*0.5 - 0.2 = 4.8 > 0 pushes further up:
    // z' = 0, z stays 0.
    let mut ctl = Sampled::new(p, Method::Rk4);
    for _ in 0..5 {
        assert!(ctl.step(0.0, &col(-0.5, 0.2), DT).unwrap().saturated);
    }
    assert_abs_diff_eq!(ctl.cont().pid.z[0], col(0.0, 0.0), epsilon = TOL);
    // Lower limit, region 2: u_unsat = -8.1 < -5 and k_i e = 2*(-0.5) + 2*(-0.2) = -1.4 < 0.
    let mut ctl = Sampled::new(p, Method::Euler);
    for _ in 0..5 {
        ctl.step(0.0, &col(0.5, 0.2), DT).unwrap();
    }
    assert_abs_diff_eq!(ctl.cont().pid.z[0], col(0.0, 0.0), epsilon = TOL);
    // Saturated but pulling back: z = [1, 0], x = [0.1, 0] (boundary: region 1), e = [-0.1, 0],
    // u_unsat = 20*(-0.1) + 10*1 = 8 > 5 while k_i e = -1 < 0: integrate, z' = e.
    let (mut st, mut disc) = p.initial();
    let x = col(0.1, 0.0);
    p.sample(&mut st, &mut disc, 0.0, 0.0, &x).unwrap();
    st.pid.z[0] = col(1.0, 0.0);
    let out = p.output(&st, &disc, 0.0, &x, &p.eval(&st, &disc, 0.0, &x));
    assert!(out.saturated);
    assert_abs_diff_eq!(out.u_pid_unsat, 8.0, epsilon = TOL);
    let d = p.derivative(&st, &disc, 0.0, &x, &p.eval(&st, &disc, 0.0, &x));
    assert_abs_diff_eq!(d.pid.z[0], col(-0.1, 0.0), epsilon = TOL);
}

#[test]
fn no_anti_windup_integrates_through_saturation() {
    // AntiWindup::None: z' = e whatever the limits; 5 steps give z = 5*0.01*[0.5, -0.2].
    let p = pid_with(|s| {
        s.u_min = -5.0;
        s.u_max = 5.0;
        s.anti_windup = AntiWindup::None;
    });
    let mut ctl = Sampled::new(p, Method::Rk4);
    for _ in 0..5 {
        ctl.step(0.0, &col(-0.5, 0.2), DT).unwrap();
    }
    assert_abs_diff_eq!(ctl.cont().pid.z[0], col(0.025, -0.01), epsilon = TOL);
}

#[test]
fn back_calculation_by_hand_and_its_steady_state() {
    let tt = 0.5;
    let p = pid_with(|s| {
        s.u_min = -5.0;
        s.u_max = 5.0;
        s.anti_windup = AntiWindup::BackCalculation { tracking_time: tt };
    });
    let x = col(-0.5, 0.2);
    let (mut st, mut disc) = p.initial();
    p.sample(&mut st, &mut disc, 0.0, 0.0, &x).unwrap();
    let d = p.derivative(&st, &disc, 0.0, &x, &p.eval(&st, &disc, 0.0, &x));
    // z' = e + k_i^T (u_sat - u_unsat) / (|k_i|^2 T_t)
    //    = [0.5, -0.2] + [10, 1] (5 - 9.8) / (101 * 0.5)
    //    = [0.5 - 0.950495049504950, -0.2 - 0.095049504950495].
    assert_abs_diff_eq!(
        d.pid.z[0],
        col(-0.450_495_049_504_950_5, -0.295_049_504_950_495),
        epsilon = TOL
    );
    // Independently: d(k_i z)/dt = k_i e + (u_sat - u_unsat)/T_t = 4.8 - 9.6 = -4.8.
    assert_abs_diff_eq!((row(10.0, 1.0) * d.pid.z[0])[0], -4.8, epsilon = TOL);
    // Held in saturation, u_i settles where that rate is zero:
    // u_i* = u_max - u_p + T_t k_i e = 5 - 9.8 + 0.5*4.8 = -2.4 (the discrete map contracts by
    // 1 - dt/T_t = 0.98 per sample; 0.98^3000 ~ 5e-27).
    for method in [Method::Euler, Method::Rk4] {
        let mut ctl = Sampled::new(p, method);
        let mut last = 0.0;
        for _ in 0..3000 {
            let o = ctl.step(0.0, &x, DT).unwrap();
            assert!(o.saturated);
            last = o.u_i;
        }
        assert_abs_diff_eq!(last, -2.4, epsilon = 1e-9);
    }
}

/// Two samples in region 1 at x_a = [-0.5, 0.2] (e = [0.5, -0.2]), one in region 2 at
/// x_b = [0.5, 0.2] (e = [-0.5, -0.2]), two back in region 1; returns u_i at each sample and the
/// final controller.
fn visit(policy: IntegratorPolicy) -> ([f64; 5], Sampled<f64, 2, Pid<f64, 2, 2, 1>>) {
    let mut ctl = Sampled::new(pid_with(|s| s.integrator = policy), Method::Rk4);
    let xs = [
        col(-0.5, 0.2),
        col(-0.5, 0.2),
        col(0.5, 0.2),
        col(-0.5, 0.2),
        col(-0.5, 0.2),
    ];
    let mut ui = [0.0; 5];
    for (k, x) in xs.iter().enumerate() {
        ui[k] = ctl.step(0.0, x, DT).unwrap().u_i;
    }
    (ui, ctl)
}

#[test]
fn shared_integrator_carries_across_regions() {
    // z after the two region-1 samples: [0.01, -0.004]. Region 2: u_i = 2*0.01 + 2*(-0.004)
    // = 0.012, then z = [0.005, -0.006]; back in region 1: u_i = 10*0.005 - 0.006 = 0.044, then
    // z = [0.01, -0.008] and u_i = 0.1 - 0.008 = 0.092.
    let (ui, ctl) = visit(IntegratorPolicy::Shared);
    let expect = [0.0, 0.048, 0.012, 0.044, 0.092];
    for (u, e) in ui.iter().zip(expect) {
        assert_abs_diff_eq!(*u, e, epsilon = TOL);
    }
    assert_abs_diff_eq!(ctl.cont().pid.z[0], col(0.015, -0.01), epsilon = TOL);
}

#[test]
fn per_region_integrators_only_integrate_in_their_region() {
    // Region 2 starts from its own z_2 = 0 (u_i = 0) and ends with z_2 = [-0.005, -0.002];
    // z_1 = [0.01, -0.004] waits: back in region 1, u_i = 10*0.01 - 0.004 = 0.096, then
    // z_1 = [0.015, -0.006], u_i = 0.15 - 0.006 = 0.144.
    let (ui, ctl) = visit(IntegratorPolicy::PerRegion);
    let expect = [0.0, 0.048, 0.0, 0.096, 0.144];
    for (u, e) in ui.iter().zip(expect) {
        assert_abs_diff_eq!(*u, e, epsilon = TOL);
    }
    assert_abs_diff_eq!(ctl.cont().pid.z[0], col(0.02, -0.008), epsilon = TOL);
    assert_abs_diff_eq!(ctl.cont().pid.z[1], col(-0.005, -0.002), epsilon = TOL);
}

#[test]
fn reset_on_entry_zeroes_the_integrator_at_each_region_change() {
    // Not reset while the region stays (second sample: u_i = 0.048); reset on entering region 2
    // (u_i = 0) and again on re-entering region 1 (u_i = 0, then 10*0.005 - 0.002 = 0.048).
    let (ui, ctl) = visit(IntegratorPolicy::ResetOnEntry);
    let expect = [0.0, 0.048, 0.0, 0.0, 0.048];
    for (u, e) in ui.iter().zip(expect) {
        assert_abs_diff_eq!(*u, e, epsilon = TOL);
    }
    assert_abs_diff_eq!(ctl.cont().pid.z[0], col(0.01, -0.004), epsilon = TOL);
}

#[test]
fn bumpless_transfer_keeps_u_continuous() {
    let p = pid::<f64>();
    let x = col(-0.5, 0.2);
    let (mut st, mut disc) = p.initial();
    p.sample(&mut st, &mut disc, 0.0, 0.0, &x).unwrap();
    st.pid.z[0] = col(0.1, 0.2);
    // Old: u = 9.8 + 10*0.1 + 1*0.2 = 11.0.
    assert_abs_diff_eq!(
        p.output(&st, &disc, 0.0, &x, &p.eval(&st, &disc, 0.0, &x))
            .u,
        11.0,
        epsilon = TOL
    );
    let mut gains = pi_gains();
    gains[0] = PidGains::pi(row(10.0, 2.0), row(4.0, 3.0));
    let new = p.bumpless_transfer(gains, &mut st, &disc, &x).unwrap();
    // New gains before the move: 10*0.5 - 2*0.2 + 4*0.1 + 3*0.2 = 5.6; the move is
    // z += [4, 3] (11 - 5.6) / 25 = [0.864, 0.648], so z = [0.964, 0.848] and
    // u = 4.6 + 4*0.964 + 3*0.848 = 11.0.
    assert_abs_diff_eq!(st.pid.z[0], col(0.964, 0.848), epsilon = TOL);
    assert_abs_diff_eq!(
        new.output(&st, &disc, 0.0, &x, &new.eval(&st, &disc, 0.0, &x))
            .u,
        11.0,
        epsilon = TOL
    );
    assert_abs_diff_eq!(new.spec().gains[0].kp, row(10.0, 2.0), epsilon = TOL);
}

#[test]
fn bumpless_transfer_moves_the_active_per_region_integrator() {
    let p = pid_with(|s| s.integrator = IntegratorPolicy::PerRegion);
    let x = col(0.5, 0.2);
    let (mut st, mut disc) = p.initial();
    p.sample(&mut st, &mut disc, 0.0, 0.0, &x).unwrap();
    st.pid.z = [col(7.0, 7.0), col(0.1, 0.1)];
    // Region 2: u = -8.1 + 2*0.1 + 2*0.1 = -7.7; new k_i^2 = [1, 0]: -8.1 + 0.1 = -8.0 before,
    // z_2 += [1, 0] * 0.3 / 1 -> [0.4, 0.1]; z_1 untouched.
    let mut gains = pi_gains();
    gains[1].ki = row(1.0, 0.0);
    let new = p.bumpless_transfer(gains, &mut st, &disc, &x).unwrap();
    assert_abs_diff_eq!(
        new.output(&st, &disc, 0.0, &x, &new.eval(&st, &disc, 0.0, &x))
            .u,
        -7.7,
        epsilon = TOL
    );
    assert_abs_diff_eq!(st.pid.z[1], col(0.4, 0.1), epsilon = TOL);
    assert_abs_diff_eq!(st.pid.z[0], col(7.0, 7.0), epsilon = TOL);
}

#[test]
fn bumpless_transfer_onto_zero_integral_gain_is_refused() {
    let p = pid::<f64>();
    let x = col(-0.5, 0.2);
    let (mut st, mut disc) = p.initial();
    p.sample(&mut st, &mut disc, 0.0, 0.0, &x).unwrap();
    st.pid.z[0] = col(0.1, 0.2);
    let before = st;
    let mut gains = pi_gains();
    gains[0].ki = row(0.0, 0.0);
    assert_eq!(
        p.bumpless_transfer(gains, &mut st, &disc, &x),
        Err(ConfigError::BumplessImpossible)
    );
    assert_abs_diff_eq!(st.pid.z[0], before.pid.z[0], epsilon = 0.0);
    // Invalid new gains are refused as by `try_new`.
    let mut gains = pi_gains();
    gains[0].kp = row(f64::NAN, 0.0);
    assert_eq!(
        p.bumpless_transfer(gains, &mut st, &disc, &x),
        Err(ConfigError::NonFinite {
            param: Param::Kp,
            region: Some(0)
        })
    );
}

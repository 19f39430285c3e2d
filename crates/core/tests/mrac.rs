//! Hand-derived unit tests of the MRAC law (module `mrac`): `u = F_i x + K_i r`,
//! `F_i' = R_1 (s x^T - sigma F_i)`, `K_i' = R_2 (s r - sigma K_i)`, `s = b_mi^T P_mi e`,
//! projection, sigma-modification, dead zone and the parameter sets.
//!
//! With the paper's `b_m = [0, 2]`: `b_m^T P_m1 = [0, 2] [[3,1],[1,1]] = [2, 2]` and
//! `b_m^T P_m2 = [0, 2] [[3,1],[1,2]] = [2, 4]`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use approx::assert_abs_diff_eq;
use common::{col, mrac_spec, p_m, ref_model, row};
use pwlctl_core::block::Block;
use pwlctl_core::mrac::{MracCont, MracDisc, MracState};
use pwlctl_core::prelude::*;
use pwlctl_core::shared::RegionState;

/// Tolerance for values computed with a handful of `f64` operations.
const TOL: f64 = 1e-12;
/// Sample period (s).
const DT: f64 = 0.01;

fn mrac_with(edit: impl FnOnce(&mut MracSpec<f64, 2, 2>)) -> Mrac<f64, 2, 2, 1> {
    let mut s = MracSpec::new(p_m());
    edit(&mut s);
    Mrac::try_new(ref_model(), s).unwrap()
}

fn state(f: [[f64; 2]; 2], k: [f64; 2]) -> MracState<f64, 2, 2> {
    MracState {
        xm: col(0.0, 0.0),
        params: MracCont {
            f: [row(f[0][0], f[0][1]), row(f[1][0], f[1][1])],
            k,
        },
    }
}

fn disc<T: Real>(region: usize) -> MracDisc<T> {
    MracDisc::in_regions(RegionState {
        region,
        ref_region: 0,
        started: true,
    })
}

#[test]
fn output_is_f_x_plus_k_r_of_the_current_region() {
    let m = mrac_with(|s| {
        s.f0 = [row(1.0, -2.0), row(0.5, 0.25)];
        s.k0 = [0.5, -1.0];
    });
    // Region 1: u = 1*(-0.3) - 2*0.4 + 0.5*2 = -0.1.
    let out = Sampled::new(m, Method::Rk4)
        .step(2.0, &col(-0.3, 0.4), DT)
        .unwrap();
    assert_eq!((out.region, out.stage), (0, Stage::Mrac));
    assert_abs_diff_eq!(out.u, -0.1, epsilon = TOL);
    assert_abs_diff_eq!(out.u_mrac, -0.1, epsilon = TOL);
    assert_abs_diff_eq!(out.u_p, 0.0, epsilon = TOL);
    assert_abs_diff_eq!(out.e, col(0.3, -0.4), epsilon = TOL);
    // Region 2: u = 0.5*0.3 + 0.25*0.4 - 1*2 = -1.75.
    let out = Sampled::new(m, Method::Rk4)
        .step(2.0, &col(0.3, 0.4), DT)
        .unwrap();
    assert_eq!(out.region, 1);
    assert_abs_diff_eq!(out.u, -1.75, epsilon = TOL);
}

#[test]
fn laws_by_hand_region_1() {
    let m = mrac_with(|s| {
        s.gamma_f = [3.0, 1.0];
        s.gamma_k = [0.5, 1.0];
    });
    let st = state([[0.0; 2]; 2], [0.0; 2]);
    let (r, x) = (2.0, col(-0.3, 0.4));
    let d = m.derivative(&st, &disc(0), r, &x, &m.eval(&st, &disc(0), r, &x));
    // e = [0.3, -0.4], s = [2, 2] e = -0.2 (also through the public `signal`).
    assert_abs_diff_eq!(m.law().signal(0, &col(0.3, -0.4)), -0.2, epsilon = TOL);
    // F_1' = 3 (-0.2) [-0.3, 0.4] = [0.18, -0.24]; K_1' = 0.5 (-0.2) 2 = -0.2.
    assert_abs_diff_eq!(d.params.f[0], row(0.18, -0.24), epsilon = TOL);
    assert_abs_diff_eq!(d.params.k[0], -0.2, epsilon = TOL);
    // Only the current region's set adapts.
    assert_abs_diff_eq!(d.params.f[1], row(0.0, 0.0), epsilon = TOL);
    assert_abs_diff_eq!(d.params.k[1], 0.0, epsilon = TOL);
    // x_m' = A_m1 0 + b_m r = [0, 4].
    assert_abs_diff_eq!(d.xm, col(0.0, 4.0), epsilon = TOL);
}

#[test]
fn laws_by_hand_region_2_use_its_p() {
    let m = mrac_with(|_| {});
    let st = state([[0.0; 2]; 2], [0.0; 2]);
    let (r, x) = (2.0, col(0.3, 0.4));
    let d = m.derivative(&st, &disc(1), r, &x, &m.eval(&st, &disc(1), r, &x));
    // e = [-0.3, -0.4], s = [2, 4] e = -0.6 - 1.6 = -2.2;
    // F_2' = -2.2 [0.3, 0.4] = [-0.66, -0.88]; K_2' = -2.2 * 2 = -4.4.
    assert_abs_diff_eq!(d.params.f[1], row(-0.66, -0.88), epsilon = TOL);
    assert_abs_diff_eq!(d.params.k[1], -4.4, epsilon = TOL);
    assert_abs_diff_eq!(d.params.f[0], row(0.0, 0.0), epsilon = TOL);
}

#[test]
fn laws_by_hand_f32() {
    // Same as `laws_by_hand_region_2_use_its_p`, in f32.
    let m = Mrac::try_new(ref_model::<f32>(), MracSpec::new(p_m())).unwrap();
    let (st, _) = m.initial();
    let (r, x) = (2.0f32, col::<f32>(0.3, 0.4));
    let d = m.derivative(&st, &disc(1), r, &x, &m.eval(&st, &disc(1), r, &x));
    assert_abs_diff_eq!(d.params.f[1], row::<f32>(-0.66, -0.88), epsilon = 1e-6);
    assert_abs_diff_eq!(d.params.k[1], -4.4f32, epsilon = 1e-6);
}

#[test]
fn one_euler_step_applies_the_laws() {
    // F_1 = dt [0.06, -0.08] = [0.0006, -0.0008], K_1 = dt (-0.2 * 2) = -0.004,
    // x_m = dt [0, 4] = [0, 0.04] (unit gains, e = [0.3, -0.4], s = -0.2).
    let mut ctl = Sampled::new(mrac_with(|_| {}), Method::Euler);
    ctl.step(2.0, &col(-0.3, 0.4), DT).unwrap();
    assert_abs_diff_eq!(ctl.cont().params.f[0], row(0.0006, -0.0008), epsilon = TOL);
    assert_abs_diff_eq!(ctl.cont().params.k[0], -0.004, epsilon = TOL);
    assert_abs_diff_eq!(ctl.cont().xm, col(0.0, 0.04), epsilon = TOL);
}

#[test]
fn projection_freezes_only_outward_entries() {
    let m = mrac_with(|s| {
        *s = s.with_bounds(-1.0, 1.0);
        s.f0 = [row(1.0, -1.0), row(0.0, 0.0)];
        s.k0 = [1.0, 0.0];
    });
    let st = state([[1.0, -1.0], [0.0, 0.0]], [1.0, 0.0]);
    // x = [-0.3, 0.4], r = 2: raw F' = [0.06, -0.08] pushes F_11 = 1 up and F_12 = -1 down:
    // both frozen; raw K' = -0.4 pulls K = 1 inward: kept.
    let (r, x) = (2.0, col(-0.3, 0.4));
    let d = m.derivative(&st, &disc(0), r, &x, &m.eval(&st, &disc(0), r, &x));
    assert_abs_diff_eq!(d.params.f[0], row(0.0, 0.0), epsilon = TOL);
    assert_abs_diff_eq!(d.params.k[0], -0.4, epsilon = TOL);
    // r = -2: raw K' = +0.4 pushes K = 1 up: frozen.
    let d = m.derivative(&st, &disc(0), -2.0, &x, &m.eval(&st, &disc(0), -2.0, &x));
    assert_abs_diff_eq!(d.params.k[0], 0.0, epsilon = TOL);
    // x = [0.1, 0.4] (boundary, region 1): e = [-0.1, -0.4], s = -1, raw F' = [-0.1, -0.4]:
    // F_11 pulled inward (kept), F_12 pushed further down (frozen).
    let x = col(0.1, 0.4);
    let d = m.derivative(&st, &disc(0), r, &x, &m.eval(&st, &disc(0), r, &x));
    assert_abs_diff_eq!(d.params.f[0], row(-0.1, 0.0), epsilon = TOL);
}

#[test]
fn projection_clamps_a_step_that_overshoots_a_bound() {
    // K = 0.99 inside [-1, 1]; r = -2, x = [-0.3, 0.4]: K' = s r = -0.2 * -2 = 0.4; one Euler
    // step of 0.1 s would give 1.03, the constraint puts it on the bound 1.
    let m = mrac_with(|s| {
        *s = s.with_bounds(-1.0, 1.0);
        s.k0 = [0.99, 0.0];
    });
    let mut ctl = Sampled::new(m, Method::Euler);
    ctl.step(-2.0, &col(-0.3, 0.4), 0.1).unwrap();
    assert_abs_diff_eq!(ctl.cont().params.k[0], 1.0, epsilon = 0.0);
    // It never leaves the box afterwards, whatever the law does as x_m moves.
    for _ in 0..50 {
        ctl.step(-2.0, &col(-0.3, 0.4), DT).unwrap();
        assert!(ctl.cont().params.k[0] <= 1.0);
    }
}

#[test]
fn sigma_modification_by_hand() {
    let m = mrac_with(|s| {
        s.sigma = 0.5;
        s.f0 = [row(1.0, -2.0), row(0.0, 0.0)];
        s.k0 = [0.5, 0.0];
    });
    let st = state([[1.0, -2.0], [0.0, 0.0]], [0.5, 0.0]);
    let (r, x) = (2.0, col(-0.3, 0.4));
    let d = m.derivative(&st, &disc(0), r, &x, &m.eval(&st, &disc(0), r, &x));
    // F' = s x^T - sigma F = [0.06 - 0.5, -0.08 + 1.0] = [-0.44, 0.92];
    // K' = s r - sigma K = -0.4 - 0.25 = -0.65.
    assert_abs_diff_eq!(d.params.f[0], row(-0.44, 0.92), epsilon = TOL);
    assert_abs_diff_eq!(d.params.k[0], -0.65, epsilon = TOL);
}

#[test]
fn sigma_leakage_alone_decays_exponentially() {
    // x = 0, r = 0: x_m stays 0, e = 0, s = 0, so F' = -sigma F: F(t) = F(0) e^{-sigma t}.
    let sigma = 0.5;
    let m = mrac_with(|s| {
        s.sigma = sigma;
        s.f0 = [row(1.0, -2.0), row(0.0, 0.0)];
        s.k0 = [0.5, 0.0];
    });
    let mut ctl = Sampled::new(m, Method::Rk4);
    for _ in 0..200 {
        ctl.step(0.0, &col(0.0, 0.0), DT).unwrap();
    }
    let g = (-sigma * 2.0f64).exp();
    // RK4 error per unit time ~ (sigma dt)^4 / 120 ~ 5e-12.
    assert_abs_diff_eq!(ctl.cont().params.f[0], row(g, -2.0 * g), epsilon = 1e-10);
    assert_abs_diff_eq!(ctl.cont().params.k[0], 0.5 * g, epsilon = 1e-10);
}

#[test]
fn dead_zone_stops_adaptation_inside_it() {
    let st = state([[0.0; 2]; 2], [0.0; 2]);
    let (r, x) = (2.0, col(-0.3, 0.4)); // e = [0.3, -0.4], ||e|| = 0.5
    let inside = mrac_with(|s| s.dead_zone = 0.6);
    let d = inside.derivative(&st, &disc(0), r, &x, &inside.eval(&st, &disc(0), r, &x));
    assert_abs_diff_eq!(d.params.f[0], row(0.0, 0.0), epsilon = TOL);
    assert_abs_diff_eq!(d.params.k[0], 0.0, epsilon = TOL);
    // The reference model is not affected by the dead zone.
    assert_abs_diff_eq!(d.xm, col(0.0, 4.0), epsilon = TOL);
    let outside = mrac_with(|s| s.dead_zone = 0.4);
    let d = outside.derivative(&st, &disc(0), r, &x, &outside.eval(&st, &disc(0), r, &x));
    assert_abs_diff_eq!(d.params.f[0], row(0.06, -0.08), epsilon = TOL);
    assert_abs_diff_eq!(d.params.k[0], -0.4, epsilon = TOL);
}

#[test]
fn per_region_sets_adapt_separately() {
    let mut ctl = Sampled::new(mrac_with(|_| {}), Method::Euler);
    ctl.step(2.0, &col(-0.3, 0.4), DT).unwrap();
    // Step 2 in region 2 with x_m = [0, 0.04] (above): e = [-0.3, -0.36],
    // s = 2*(-0.3) + 4*(-0.36) = -2.04; its own set is still zero, so u = 0.
    let out = ctl.step(2.0, &col(0.3, 0.4), DT).unwrap();
    assert_abs_diff_eq!(out.u, 0.0, epsilon = TOL);
    let p = ctl.cont().params;
    // F_2 = dt (-2.04) [0.3, 0.4] = [-0.00612, -0.00816]; K_2 = dt (-2.04) 2 = -0.0408.
    assert_abs_diff_eq!(p.f[1], row(-0.00612, -0.00816), epsilon = TOL);
    assert_abs_diff_eq!(p.k[1], -0.0408, epsilon = TOL);
    // The set of region 1 is where step 1 left it.
    assert_abs_diff_eq!(p.f[0], row(0.0006, -0.0008), epsilon = TOL);
    assert_abs_diff_eq!(p.k[0], -0.004, epsilon = TOL);
    // The next sample (plant still in region 2) reports region 2's set as it was at the sample.
    let (f, k) = ctl.step(2.0, &col(0.3, 0.4), DT).unwrap().params.unwrap();
    assert_abs_diff_eq!(f, p.f[1], epsilon = 0.0);
    assert_abs_diff_eq!(k, p.k[1], epsilon = 0.0);
}

#[test]
fn shared_set_serves_every_region() {
    let mut ctl = Sampled::new(
        mrac_with(|s| s.sharing = ParamSharing::Shared),
        Method::Euler,
    );
    ctl.step(2.0, &col(-0.3, 0.4), DT).unwrap();
    // Region 2 uses the one set: u = 0.0006*0.3 - 0.0008*0.4 - 0.004*2 = -0.00814.
    let out = ctl.step(2.0, &col(0.3, 0.4), DT).unwrap();
    assert_abs_diff_eq!(out.u, -0.00814, epsilon = TOL);
    let p = &ctl.cont().params;
    // ... and adapts it with region 2's P_m2: F = [0.0006 - 0.00612, -0.0008 - 0.00816].
    assert_abs_diff_eq!(p.f[0], row(-0.00552, -0.00896), epsilon = TOL);
    assert_abs_diff_eq!(p.k[0], -0.0448, epsilon = TOL);
    assert_abs_diff_eq!(p.f[1], row(0.0, 0.0), epsilon = TOL);
    assert_abs_diff_eq!(p.k[1], 0.0, epsilon = TOL);
}

#[test]
fn preset_bounds_are_inactive_on_small_signals() {
    // The presets' box [-1000, 1000] changes nothing at these magnitudes: same trajectory
    // as without bounds.
    let mut a = Sampled::new(
        Mrac::try_new(ref_model(), mrac_spec()).unwrap(),
        Method::Rk4,
    );
    let mut b = Sampled::new(mrac_with(|_| {}), Method::Rk4);
    for k in 0..100 {
        let x = col(0.3 * (k as f64 * 0.1).sin(), 0.2);
        let ua = a.step(1.0, &x, DT).unwrap().u;
        let ub = b.step(1.0, &x, DT).unwrap().u;
        assert_abs_diff_eq!(ua, ub, epsilon = TOL);
    }
}

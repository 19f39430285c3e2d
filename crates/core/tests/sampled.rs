//! The sampled-data form `Sampled::step`: its Euler and RK4 discretisations checked on the
//! reference model alone (`x_m' = -a x_m + b r`, analytic solution
//! `x_m(t) = (b r / a)(1 - e^{-a t})`), their orders of convergence, sample counting, `reset`, and
//! compile-time checks of the trait impls.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use approx::assert_abs_diff_eq;
use common::{col, mrac_spec, pid_spec, ref_model};
use nalgebra::{Matrix1, Vector1};
use pwlctl_core::block::Block;
use pwlctl_core::prelude::*;

/// The 1-state, 1-region reference model `x_m' = -a x_m + b r` inside a PID with zero gains
/// (the PID does not act on `x_m`; the plant measurement is irrelevant to it).
fn scalar_model<T: Real>(a: T, b: T, method: Method) -> Sampled<T, 1, Pid<T, 1, 1, 1>> {
    let rm = ReferenceModel::try_new(
        Partition::single(),
        [Matrix1::new(-a)],
        [Vector1::new(b)],
        RefRegionSource::ReferenceState,
    )
    .unwrap();
    let gains = [PidGains::pi(Matrix1::zeros(), Matrix1::zeros())];
    Sampled::new(Pid::try_new(rm, PidSpec::new(gains)).unwrap(), method)
}

fn xm<T: Real>(ctl: &Sampled<T, 1, Pid<T, 1, 1, 1>>) -> T {
    ctl.cont().xm[0]
}

fn analytic(a: f64, b: f64, r: f64, t: f64) -> f64 {
    b * r / a * (1.0 - (-a * t).exp())
}

/// Largest |x_m(t_k) - analytic| over `t in (0, t_end]` with step `h`.
fn max_error(a: f64, b: f64, r: f64, h: f64, t_end: f64, method: Method) -> f64 {
    let mut ctl = scalar_model(a, b, method);
    let n = (t_end / h).round() as usize;
    let mut worst = 0.0f64;
    for k in 1..=n {
        ctl.step(r, &Vector1::new(0.0), h).unwrap();
        worst = worst.max((xm(&ctl) - analytic(a, b, r, k as f64 * h)).abs());
    }
    worst
}

/// Error at `t_end` only.
fn end_error(a: f64, b: f64, r: f64, h: f64, t_end: f64, method: Method) -> f64 {
    let mut ctl = scalar_model(a, b, method);
    let n = (t_end / h).round() as usize;
    for _ in 0..n {
        ctl.step(r, &Vector1::new(0.0), h).unwrap();
    }
    (xm(&ctl) - analytic(a, b, r, n as f64 * h)).abs()
}

#[test]
fn rk4_reference_model_matches_analytic() {
    // RK4 on y' = -a y + c is its 4th-order Taylor step; the global error is bounded by
    // max_t t h^4 a^4 |b r| e^{-a t} / 120 = h^4 a^3 |b r| / (120 e) = 7.4e-10 here.
    let err = max_error(2.0, 3.0, 1.0, 0.01, 3.0, Method::Rk4);
    assert!(err <= 1e-8, "max error {err:e}");
}

#[test]
fn rk4_reference_model_matches_analytic_f32() {
    // f32: the discretisation error (~1e-9) is far below rounding; 300 steps of relative rounding
    // 2^-24 on |x_m| <= 1.5 accumulate to well under 1e-5.
    const F32_TOL: f64 = 1e-5;
    let (a, b, r, h) = (2.0f32, 3.0f32, 1.0f32, 0.01f32);
    let mut ctl = scalar_model(a, b, Method::Rk4);
    for k in 1..=300 {
        ctl.step(r, &Vector1::new(0.0), h).unwrap();
        let t = f64::from(k as f32 * h);
        let err = (f64::from(xm(&ctl)) - analytic(2.0, 3.0, 1.0, t)).abs();
        assert!(err <= F32_TOL, "k = {k}: error {err:e}");
    }
}

#[test]
fn euler_and_rk4_are_the_scheme_they_claim_to_be() {
    // From x_m = 0 with constant r, one step maps x_m -> g x_m + (1 - g) b r / a with
    // g = R(-a h): Euler R(z) = 1 + z, RK4 R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24. So
    // x_k = (b r / a)(1 - g^k) exactly (up to rounding).
    let (a, b, r, h) = (2.0f64, 3.0, 1.0, 0.05);
    let z = -a * h;
    for (method, g) in [
        (Method::Euler, 1.0 + z),
        (
            Method::Rk4,
            1.0 + z + z * z / 2.0 + z.powi(3) / 6.0 + z.powi(4) / 24.0,
        ),
    ] {
        let mut ctl = scalar_model(a, b, method);
        for k in 1..=40 {
            ctl.step(r, &Vector1::new(0.0), h).unwrap();
            let expect = b * r / a * (1.0 - g.powi(k));
            assert_abs_diff_eq!(xm(&ctl), expect, epsilon = 1e-13);
        }
    }
}

#[test]
fn euler_converges_at_first_order() {
    // Halving h halves the error at t = 1: ratio -> 2 (observed order log2(ratio) -> 1).
    let errs: Vec<f64> = [0.02, 0.01, 0.005, 0.0025]
        .iter()
        .map(|&h| end_error(2.0, 3.0, 1.0, h, 1.0, Method::Euler))
        .collect();
    for w in errs.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!((order - 1.0).abs() < 0.05, "order {order} from {errs:?}");
    }
}

#[test]
fn rk4_converges_at_fourth_order() {
    // Halving h divides the error at t = 1 by 16 (order 4). At h = 0.2 (a h = 0.4) the ratio
    // is still pre-asymptotic (order 4.24); from a h = 0.1 the observed order is within 0.1 of 4,
    // and the smallest error (~1e-10 at h = 0.00625) stays far above rounding (~1e-15).
    let errs: Vec<f64> = [0.05, 0.025, 0.0125, 0.006_25]
        .iter()
        .map(|&h| end_error(2.0, 3.0, 1.0, h, 1.0, Method::Rk4))
        .collect();
    for w in errs.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!((order - 4.0).abs() < 0.1, "order {order} from {errs:?}");
    }
}

#[test]
fn samples_are_counted_and_reset_restores_the_start() {
    let mut ctl = Sampled::new(
        Mrac::try_new(ref_model(), mrac_spec()).unwrap(),
        Method::Rk4,
    );
    let first = ctl.step(1.0, &col(0.3, 0.0), 0.01).unwrap();
    for _ in 0..9 {
        ctl.step(1.0, &col(0.3, 0.0), 0.02).unwrap();
    }
    // 1 + 9 samples, whatever their periods.
    assert_eq!(ctl.samples(), 10);
    // A refused sample is not counted.
    assert!(ctl.step(f64::NAN, &col(0.3, 0.0), 0.02).is_err());
    assert!(ctl.step(1.0, &col(0.3, 0.0), 0.0).is_err());
    assert_eq!(ctl.samples(), 10);
    ctl.reset();
    assert_eq!(ctl.samples(), 0);
    assert_eq!(
        common::fingerprint(&ctl),
        common::fingerprint(&Sampled::new(*ctl.block(), Method::Rk4))
    );
    // After the reset the first output repeats.
    let again = ctl.step(1.0, &col(0.3, 0.0), 0.01).unwrap();
    assert_eq!(format!("{first:?}"), format!("{again:?}"));
}

#[test]
fn the_output_uses_the_state_at_the_sample() {
    // u(t_k) is computed before the state moves: at t_0 the reference state is x_m = 0, so
    // e = -x; the step then moves x_m (x_m' = b_m r = [0, 2] at t_0).
    let mut ctl = Sampled::new(Pid::try_new(ref_model(), pid_spec()).unwrap(), Method::Rk4);
    let out = ctl.step(1.0, &col(-0.5, 0.2), 0.01).unwrap();
    assert_abs_diff_eq!(out.e, col(0.5, -0.2), epsilon = 1e-15);
    assert!(ctl.cont().xm[1] > 0.019);
}

#[test]
fn a_borrowed_controller_is_a_block_too() {
    // The blanket impl for &B: stepping a borrowed configuration gives the same outputs.
    let pid = Pid::try_new(ref_model::<f64>(), pid_spec()).unwrap();
    let mut owned = Sampled::new(pid, Method::Rk4);
    let mut borrowed = Sampled::new(&pid, Method::Rk4);
    for k in 0..20 {
        let x = col(0.2 * (k as f64).cos(), 0.0);
        let a = owned.step(1.0, &x, 0.01).unwrap();
        let b = borrowed.step(1.0, &x, 0.01).unwrap();
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }
}

/// Compile-time checks: the controllers are blocks for f32 and f64, `Copy` configurations
/// (validated once, then shared), and `Send + Sync` (firmware may hand them to an interrupt).
#[test]
fn trait_impls() {
    fn block<T: Real, const N: usize, B: Block<T, N>>() {}
    fn config<C: Copy + Send + Sync + core::fmt::Debug + PartialEq>() {}
    fn errors<E: Copy + Eq + core::error::Error + Send + Sync + 'static>() {}
    block::<f64, 2, Pid<f64, 2, 2, 1>>();
    block::<f32, 2, Mrac<f32, 2, 2, 1>>();
    block::<f64, 2, Switch<f64, 2, 2, 1>>();
    block::<f32, 2, &Switch<f32, 2, 2, 1>>();
    config::<Pid<f32, 2, 2, 1>>();
    config::<Mrac<f64, 2, 2, 1>>();
    config::<Switch<f32, 2, 2, 1>>();
    config::<Output<f64, 2>>();
    errors::<ConfigError>();
    errors::<StepError>();
}

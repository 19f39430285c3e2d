//! End-to-end smoke test: the presets' controllers in their sampled-data form (`Sampled`, a
//! zero-order hold of `u` over each 10 ms period) on the `eq43` plant of docs/specs/presets.md, integrated
//! here by a separate RK4, over Case 1 (40 s, `r = +1` then `-1` from t = 20 s).
//!
//! This checks that the loops stay bounded, not the paper's tables: the exact reproduction uses
//! the joint semantics (u evaluated inside the RK4 stages) and lives in the simulator.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{Eq43, case1_r, mrac_spec, pid_spec, ref_model};
use nalgebra::Vector2;
use pwlctl_core::block::Block;
use pwlctl_core::prelude::*;

/// Sample period (s), docs/specs/presets.md.
const DT: f64 = 0.01;
/// Case 1: 0..=40 s, 4001 samples.
const SAMPLES: usize = 4001;
/// Divergence box. The reference model's equilibria are x_m1 = 0.4 (r = +1, region 2) and
/// -0.2 (r = -1, region 1): |x1| <= 5 * 0.4 = 2. The plant is a lightly damped oscillator at
/// sqrt(450) = 21.2 rad/s, so an oscillation of that amplitude has |x2| <= 21.2 * 2 ~ 42: 50.
const STATE_BOUND: [f64; 2] = [2.0, 50.0];

struct Run {
    max_abs_x: [f64; 2],
    mse: [f64; 2],
    /// MSE of x1 for a plant that stays at 0: the mean of x_m1^2.
    mse_at_rest: f64,
    max_abs_u: f64,
    params_ok: bool,
}

fn run<B: Block<f64, 2>>(block: B) -> Run {
    let mut ctl = Sampled::new(block, Method::Rk4);
    let mut x = Vector2::new(0.0, 0.0);
    let mut run = Run {
        max_abs_x: [0.0; 2],
        mse: [0.0; 2],
        mse_at_rest: 0.0,
        max_abs_u: 0.0,
        params_ok: true,
    };
    for k in 0..SAMPLES {
        let r = case1_r(k);
        let out = ctl.step(r, &x, DT).unwrap();
        let xm = out.xm;
        for j in 0..2 {
            run.max_abs_x[j] = run.max_abs_x[j].max(x[j].abs());
            run.mse[j] += (xm[j] - x[j]).powi(2) / SAMPLES as f64;
        }
        run.mse_at_rest += xm[0].powi(2) / SAMPLES as f64;
        run.max_abs_u = run.max_abs_u.max(out.u.abs());
        assert!(out.u.is_finite(), "u not finite at sample {k}");
        if let Some((f, kk)) = out.params {
            let inside = |v: f64| v.is_finite() && v.abs() <= 1000.0;
            run.params_ok &= f.iter().all(|v| inside(*v)) && inside(kk);
        }
        x = Eq43::rk4(&x, out.u, DT);
        assert!(
            x.iter()
                .zip(STATE_BOUND)
                .all(|(v, b)| v.is_finite() && v.abs() <= b),
            "{} diverged at t = {}: x = {x:?}",
            core::any::type_name::<B>(),
            k as f64 * DT
        );
    }
    eprintln!(
        "{}: max|x| = {:?}, MSE = {:?} (at rest {}), max|u| = {}",
        core::any::type_name::<B>(),
        run.max_abs_x,
        run.mse,
        run.mse_at_rest,
        run.max_abs_u
    );
    run
}

#[test]
fn mrac_loop_stays_bounded_on_eq43() {
    let r = run(Mrac::try_new(ref_model(), mrac_spec()).unwrap());
    assert!(r.params_ok);
    // A bounded loop that tracks at all: its MSE on x1 is below that of a plant at rest.
    assert!(r.mse[0] < r.mse_at_rest, "MSE x1 = {}", r.mse[0]);
    assert!(r.max_abs_u.is_finite());
}

#[test]
fn switch_loop_stays_bounded_on_eq43() {
    let sw = Switch::try_new(ref_model(), pid_spec(), mrac_spec(), SwitchSpec::paper()).unwrap();
    let r = run(sw);
    assert!(r.params_ok);
    assert!(r.mse[0] < r.mse_at_rest, "MSE x1 = {}", r.mse[0]);
}

#[test]
fn pid_loop_stays_bounded_on_eq43() {
    let r = run(Pid::try_new(ref_model(), pid_spec()).unwrap());
    assert!(r.mse[0] < r.mse_at_rest, "MSE x1 = {}", r.mse[0]);
}

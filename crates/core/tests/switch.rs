//! Unit tests of the PID/MRAC switch controller (module `switch`): the paper's test (16) with
//! the pseudo-inverse estimate (23) and its conventions, latching, the MRAC initialisation, the
//! timing rules `T_min`, `T_hold`, `T_blend`, `T_max`, and the residual criterion.
//!
//! Settings are the presets' (docs/specs/presets.md) unless a test says otherwise. With `r = 0` and
//! `x_m(0) = 0` the reference model stays at 0 and `e = -x`; at the first sample the integrator
//! is 0, so `u_PID = k_p^1 e = -(20 x1 + x2)` in region 1.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use approx::assert_abs_diff_eq;
use common::{c, col, mrac_spec, pid_spec, ref_model, row};
use pwlctl_core::block::Block;
use pwlctl_core::prelude::*;
use pwlctl_core::switch::{Criterion, estimated_state};

/// Tolerance for values computed with a handful of `f64` operations.
const TOL: f64 = 1e-12;
/// Sample period (s).
const DT: f64 = 0.01;

fn sw<T: Real>(
    spec: SwitchSpec<T>,
    edit: impl FnOnce(&mut MracSpec<T, 2, 2>),
) -> Switch<T, 2, 2, 1> {
    let mut m = mrac_spec();
    edit(&mut m);
    Switch::try_new(ref_model(), pid_spec(), m, spec).unwrap()
}

fn paper_with(edit: impl FnOnce(&mut SwitchSpec<f64>)) -> SwitchSpec<f64> {
    let mut s = SwitchSpec::paper();
    edit(&mut s);
    s
}

fn paper_criterion(eps: f64, pinv_zero: bool, singular_guard: f64) -> Criterion<f64> {
    Criterion::Paper {
        eps,
        pinv_zero,
        singular_guard,
    }
}

fn absolute(eps_u: f64) -> Criterion<f64> {
    Criterion::Residual {
        eps_u: Some(eps_u),
        eps_rel: 0.05,
        u_floor: 1.0,
    }
}

fn relative(eps_rel: f64, u_floor: f64) -> Criterion<f64> {
    Criterion::Residual {
        eps_u: None,
        eps_rel,
        u_floor,
    }
}

/// Steps `ctl` through `xs` with `r` and returns the stage of each sample.
fn stages<B: Block<f64, 2>>(ctl: &mut Sampled<f64, 2, B>, r: f64, xs: &[[f64; 2]]) -> Vec<Stage> {
    xs.iter()
        .map(|x| ctl.step(r, &col(x[0], x[1]), DT).unwrap().stage)
        .collect()
}

const P: Stage = Stage::Pid;
const M: Stage = Stage::Mrac;

#[test]
fn estimated_state_is_the_pseudo_inverse_solution() {
    // F = [3, 4] (F F^T = 25), u - K r = 10 - 2*2.5 = 5: x_hat = [3, 4] 5 / 25 = [0.6, 0.8],
    // which solves F x_hat = 3*0.6 + 4*0.8 = 5.
    let xh = estimated_state(&row(3.0, 4.0), 2.0, 10.0, 2.5, true, 1e-12).unwrap();
    assert_abs_diff_eq!(xh, col(0.6, 0.8), epsilon = TOL);
    // F = 0: x_hat = 0 with pinv_zero, skipped without.
    let z = estimated_state(&row(0.0, 0.0), 1.0, 3.0, 1.0, true, 1e-12).unwrap();
    assert_abs_diff_eq!(z, col(0.0, 0.0), epsilon = 0.0);
    assert!(estimated_state(&row(0.0, 0.0), 1.0, 3.0, 1.0, false, 1e-12).is_none());
    // 0 < F F^T = 1e-14 <= 1e-12: skipped, whatever pinv_zero says.
    assert!(estimated_state(&row(1e-7, 0.0), 0.0, 3.0, 1.0, true, 1e-12).is_none());
}

#[test]
fn tiny_non_zero_f_is_skipped_not_treated_as_zero() {
    // F = [1e-200, 0] is not zero, and 0 < F F^T = 1e-400 <= 1e-12 (mathematically), so the
    // convention says: skip. In floating point F F^T underflows to 0.
    assert!(estimated_state(&row(1e-200, 0.0), 0.0, 0.0, 0.0, true, 1e-12).is_none());
    assert!(estimated_state(&row::<f32>(1e-30, 0.0), 0.0, 0.0, 0.0, true, 1e-12).is_none());
}

#[test]
fn paper_test_with_f_zero_hands_region_1_over_at_t0() {
    // docs/specs/presets.md: with pinv_zero, F = 0 gives x_hat = 0; at t = 0, x = 0 so
    // ||x_hat - x|| = 0 <= 0.01 and region 1 reaches MRAC at t = 0.
    let mut ctl = Sampled::new(sw(SwitchSpec::paper(), |_| {}), Method::Rk4);
    let out = ctl.step(1.0, &col(0.0, 0.0), DT).unwrap();
    assert_eq!(out.stage, M);
    assert_abs_diff_eq!(out.x_hat.unwrap(), col(0.0, 0.0), epsilon = 0.0);
    assert_abs_diff_eq!(out.criterion.unwrap(), 0.0, epsilon = 0.0);
    // MRAC from F = K = 0: u = 0 (and the PID part is reported beside it, also 0 here).
    assert_abs_diff_eq!(out.u, 0.0, epsilon = TOL);
    assert_eq!(ctl.disc().stage, [M, P]);
    assert!(ctl.disc().handover);
    assert_abs_diff_eq!(ctl.disc().since_switch[0].get(), 0.0, epsilon = 0.0);
    // Region 2 at x = [0.5, 0]: F_2 = 0 still, x_hat = 0, ||x|| = 0.5 > 0.01: stays PID and u
    // is the PID's.
    let out = ctl.step(1.0, &col(0.5, 0.0), DT).unwrap();
    assert_eq!((out.region, out.stage), (1, P));
    assert_abs_diff_eq!(out.criterion.unwrap(), 0.5, epsilon = TOL);
    assert_abs_diff_eq!(out.u, out.u_pid_sat, epsilon = 0.0);
}

#[test]
fn paper_test_with_f_zero_compares_norm_of_x_with_eps() {
    // ||x|| = 0.005 <= 0.01: switches; ||x|| = 0.02 > 0.01: does not.
    let s = sw(SwitchSpec::paper(), |_| {});
    let out = Sampled::new(s, Method::Rk4)
        .step(1.0, &col(0.005, 0.0), DT)
        .unwrap();
    assert_eq!(out.stage, M);
    let out = Sampled::new(s, Method::Rk4)
        .step(1.0, &col(0.02, 0.0), DT)
        .unwrap();
    assert_eq!(out.stage, P);
    assert_abs_diff_eq!(out.criterion.unwrap(), 0.02, epsilon = TOL);
}

#[test]
fn paper_test_without_pinv_zero_is_skipped_while_f_is_zero() {
    // x = 0 keeps F' = s x^T = 0, so F stays 0 and the test is skipped at every sample.
    let spec = paper_with(|s| s.criterion = paper_criterion(0.01, false, 1e-12));
    let mut ctl = Sampled::new(sw(spec, |_| {}), Method::Rk4);
    for _ in 0..100 {
        let out = ctl.step(1.0, &col(0.0, 0.0), DT).unwrap();
        assert_eq!(out.stage, P);
        assert!(out.x_hat.is_none() && out.criterion.is_none());
    }
    assert_abs_diff_eq!(ctl.cont().mrac.f[0], row(0.0, 0.0), epsilon = 0.0);
    // K adapted meanwhile (K' = s r with s = b^T P x_m != 0): the laws ran in the PID stage.
    assert!(ctl.cont().mrac.k[0].abs() > 1e-6);
}

#[test]
fn near_singular_f_skips_the_test() {
    // F_1 = [1e-7, 0]: F F^T = 1e-14 in (0, 1e-12]. With x = 0, r = 0 everything is 0 and the
    // test would pass (x_hat = F^T 0 / 1e-14 = 0): it is skipped instead.
    let f_tiny = |m: &mut MracSpec<f64, 2, 2>| m.f0[0] = row(1e-7, 0.0);
    let out = Sampled::new(sw(SwitchSpec::paper(), f_tiny), Method::Rk4)
        .step(0.0, &col(0.0, 0.0), DT)
        .unwrap();
    assert_eq!(out.stage, P);
    assert!(out.x_hat.is_none());
    // Guard 0: evaluated and passes.
    let spec = paper_with(|s| s.criterion = paper_criterion(0.01, true, 0.0));
    let out = Sampled::new(sw(spec, f_tiny), Method::Rk4)
        .step(0.0, &col(0.0, 0.0), DT)
        .unwrap();
    assert_eq!(out.stage, M);
    // F F^T = 4e-12 > 1e-12 with the default guard: evaluated and passes.
    let f_above = |m: &mut MracSpec<f64, 2, 2>| m.f0[0] = row(2e-6, 0.0);
    let out = Sampled::new(sw(SwitchSpec::paper(), f_above), Method::Rk4)
        .step(0.0, &col(0.0, 0.0), DT)
        .unwrap();
    assert_eq!(out.stage, M);
}

/// `F_1 = [1, 0]`, `K_1 = 0`, `x = [-0.125, 0]`, `r = 0`: `u_PID = 20 * 0.125 = 2.5`,
/// `x_hat = [1, 0]^T 2.5 / 1 = [2.5, 0]`, `x_hat - x = [2.625, 0]`; `2.625 = 21/8` and its
/// square `6.890625` are exact in binary, so `||x_hat - x||_2 = 2.625` exactly.
fn exact_eps_stage<T: Real>(eps: T) -> (Stage, T) {
    let spec = SwitchSpec {
        criterion: Criterion::Paper {
            eps,
            pinv_zero: true,
            singular_guard: c(1e-12),
        },
        ..SwitchSpec::paper()
    };
    let s = sw(spec, |m| m.f0[0] = row(1.0, 0.0));
    let out = Sampled::new(s, Method::Rk4)
        .step(T::zero(), &col(-0.125, 0.0), c(0.01))
        .unwrap();
    (out.stage, out.criterion.unwrap())
}

#[test]
fn exactly_eps_passes() {
    let (stage, d) = exact_eps_stage(2.625f64);
    assert_eq!(stage, M);
    assert_abs_diff_eq!(d, 2.625, epsilon = 0.0);
    // One ulp below: fails.
    let below = f64::from_bits(2.625f64.to_bits() - 1);
    assert_eq!(exact_eps_stage(below).0, P);
}

#[test]
fn exactly_eps_passes_f32() {
    let (stage, d) = exact_eps_stage(2.625f32);
    assert_eq!(stage, M);
    assert_abs_diff_eq!(d, 2.625f32, epsilon = 0.0);
    let below = f32::from_bits(2.625f32.to_bits() - 1);
    assert_eq!(exact_eps_stage(below).0, P);
}

/// t = 0 at x = 0 (region 1 hands over, F_1 stays 0 since x = 0), t = 0.01 in region 2 at
/// [0.5, 0] (||x|| = 0.5 > eps: PID), t = 0.02 back in region 1 at [-0.5, 0].
fn reentry(latch: Latch) -> Vec<Stage> {
    let spec = paper_with(|s| s.latch = latch);
    let mut ctl = Sampled::new(sw(spec, |_| {}), Method::Rk4);
    stages(&mut ctl, 1.0, &[[0.0, 0.0], [0.5, 0.0], [-0.5, 0.0]])
}

#[test]
fn latched_region_stays_mrac_on_reentry() {
    assert_eq!(reentry(Latch::Latched), [M, P, M]);
}

#[test]
fn restart_on_entry_starts_in_pid_again() {
    // On re-entry the stage restarts as PID; F_1 = 0 so x_hat = 0 and ||x|| = 0.5 > eps.
    assert_eq!(reentry(Latch::RestartOnEntry), [M, P, P]);
}

/// A switch whose criterion never passes (absolute residual below 1e-12 on large signals) and
/// times out after `T_max = 0.5 s`, with `F_1 = [0.5, 0.5]`, `K_1 = 0.3` learnt beforehand.
fn timed_out(init: MracInit) -> pwlctl_core::switch::SwitchCont<f64, 2, 2> {
    let spec = paper_with(|s| {
        s.criterion = absolute(1e-12);
        s.t_max = 0.5;
        s.mrac_init = init;
    });
    let s = sw(spec, |m| {
        m.f0[0] = row(0.5, 0.5);
        m.k0[0] = 0.3;
    });
    let (mut cont, mut disc) = s.initial();
    let x = col(-0.5, 0.0);
    s.sample(&mut cont, &mut disc, 0.0, 1.0, &x).unwrap();
    assert_eq!(disc.stage[0], P);
    // 1 s in the region >= T_max: hand-over at this sample.
    s.sample(&mut cont, &mut disc, 1.0, 1.0, &x).unwrap();
    assert_eq!(disc.stage[0], M);
    assert!(disc.handover);
    assert_abs_diff_eq!(disc.in_region.get(), 1.0, epsilon = 0.0);
    cont
}

#[test]
fn mrac_init_zero_restarts_the_parameters_at_the_hand_over() {
    let cont = timed_out(MracInit::Zero);
    assert_abs_diff_eq!(cont.mrac.f[0], row(0.0, 0.0), epsilon = 0.0);
    assert_abs_diff_eq!(cont.mrac.k[0], 0.0, epsilon = 0.0);
    let cont = timed_out(MracInit::Continue);
    assert_abs_diff_eq!(cont.mrac.f[0], row(0.5, 0.5), epsilon = 0.0);
    assert_abs_diff_eq!(cont.mrac.k[0], 0.3, epsilon = 0.0);
}

#[test]
fn adapt_in_pid_false_freezes_the_laws_until_the_hand_over() {
    // pinv_zero off and F = 0: the paper's test never runs, the region stays PID, and without
    // adaptation in the PID stage F and K stay exactly 0.
    let spec = paper_with(|s| {
        s.criterion = paper_criterion(0.01, false, 1e-12);
        s.adapt_in_pid = false;
        s.t_max = 0.05;
    });
    let mut ctl = Sampled::new(sw(spec, |_| {}), Method::Rk4);
    let x = col(-0.5, 0.2);
    for _ in 0..5 {
        assert_eq!(ctl.step(1.0, &x, DT).unwrap().stage, P);
    }
    assert_abs_diff_eq!(ctl.cont().mrac.f[0], row(0.0, 0.0), epsilon = 0.0);
    assert_abs_diff_eq!(ctl.cont().mrac.k[0], 0.0, epsilon = 0.0);
    // Hand-over by T_max at t = 0.05; from then on the laws run.
    assert_eq!(ctl.step(1.0, &x, DT).unwrap().stage, M);
    assert!(ctl.cont().mrac.f[0].norm() > 1e-6);
    // With adapt_in_pid the laws run from the first sample.
    let spec = paper_with(|s| s.criterion = paper_criterion(0.01, false, 1e-12));
    let mut ctl = Sampled::new(sw(spec, |_| {}), Method::Rk4);
    ctl.step(1.0, &x, DT).unwrap();
    assert!(ctl.cont().mrac.f[0].norm() > 1e-6);
}

#[test]
fn t_min_delays_the_first_passing_sample() {
    // A criterion that always passes (residual <= 1e6 with F_1 != 0) and T_min = 0.05 s: the
    // samples at t = 0..0.04 do not count, the one at t = 0.05 hands over.
    let spec = paper_with(|s| {
        s.criterion = absolute(1e6);
        s.t_min = 0.05;
    });
    let mut ctl = Sampled::new(sw(spec, |m| m.f0[0] = row(1.0, 1.0)), Method::Rk4);
    let xs = [[-0.5, 0.2]; 7];
    assert_eq!(stages(&mut ctl, 0.0, &xs), [P, P, P, P, P, M, M]);
    // The time in the region stopped counting once past T_min (the only threshold reading it):
    // 5 periods of 0.01 s, possibly a 6th if the sum of five rounded 0.01 falls short of 0.05.
    let t = ctl.disc().in_region.get();
    assert!((0.05 - 1e-12..=0.06 + 1e-12).contains(&t), "{t}");
}

#[test]
fn t_min_counts_from_region_entry() {
    // Region 1 at t = 0, 0.01; region 2 at 0.02; back in region 1 at t_entry = 0.03: with
    // T_min = 0.02 the first sample that may pass in the new visit is t = 0.05. Region 2 has
    // F_2 = K_2 = 0, so the residual criterion never passes there.
    let spec = paper_with(|s| {
        s.criterion = absolute(1e6);
        s.t_min = 0.02;
    });
    let mut ctl = Sampled::new(sw(spec, |m| m.f0[0] = row(1.0, 1.0)), Method::Rk4);
    let xs = [
        [-0.5, 0.2],
        [-0.5, 0.2],
        [0.5, 0.2],
        [-0.5, 0.2],
        [-0.5, 0.2],
        [-0.5, 0.2],
    ];
    assert_eq!(stages(&mut ctl, 0.0, &xs), [P, P, P, P, P, M]);
    // Re-entered at the 4th sample: two periods in the region since (T_min = 0.02 reached).
    assert_abs_diff_eq!(ctl.disc().in_region.get(), 0.02, epsilon = 1e-12);
}

#[test]
fn t_min_f32_matches_f64() {
    // The same rule in f32 (times accumulate as f32 sums of dt = 0.01): the sample times are
    // 0.01 * k up to rounding, and the doc promises a time tolerance, so the hand-over must come
    // at the same sample t = 0.05 as in f64. In f32, sum_5 0.01f32 = 0.049999997 while
    // 0.05f32 = 0.050000001: 3.7e-9 apart, more than the 1e-9 s tolerance.
    let spec = SwitchSpec::<f32> {
        criterion: Criterion::Residual {
            eps_u: Some(1e6),
            eps_rel: 0.05,
            u_floor: 1.0,
        },
        t_min: 0.05,
        ..SwitchSpec::paper()
    };
    let mut ctl = Sampled::new(sw(spec, |m| m.f0[0] = row(1.0, 1.0)), Method::Rk4);
    let got: Vec<Stage> = (0..7)
        .map(|_| ctl.step(0.0, &col(-0.5, 0.2), 0.01).unwrap().stage)
        .collect();
    assert_eq!(got, [P, P, P, P, P, M, M]);
}

/// `F_1 = 0`, `K_1 = 1` (non-zero), `r = 0`: the residual is `|u_PID|`, below 0.5 at `x = 0`
/// (`u_PID = k_i z`, small) and 1.0 at `x = [-0.05, 0]` (`u_PID = 20 * 0.05`).
fn hold_run(xs: &[[f64; 2]]) -> Vec<Stage> {
    let spec = paper_with(|s| {
        s.criterion = absolute(0.5);
        s.t_hold = 0.03;
    });
    let mut ctl = Sampled::new(sw(spec, |m| m.k0[0] = 1.0), Method::Rk4);
    stages(&mut ctl, 0.0, xs)
}

#[test]
fn t_hold_needs_a_run_of_passing_samples() {
    // Passing from t = 0: the run has lasted 0.03 s at t = 0.03 (the 4th sample).
    assert_eq!(hold_run(&[[0.0, 0.0]; 5]), [P, P, P, M, M]);
    // A failure at t = 0.02 restarts the run at t = 0.03; hand-over at t = 0.06.
    let mut xs = [[0.0, 0.0]; 8];
    xs[2] = [-0.05, 0.0];
    assert_eq!(hold_run(&xs), [P, P, P, P, P, P, M, M]);
}

#[test]
fn t_hold_does_not_carry_across_visits() {
    // Region 2 at t = 0.02 (its F_2 = K_2 = 0: fails) resets the run; region 1 again from
    // t = 0.03 (passes: u_PID = k_i z = 10 * (-0.002) in magnitude 0.02 < 0.5), hand-over at 0.06.
    let mut xs = [[0.0, 0.0]; 8];
    xs[2] = [0.2, 0.0];
    assert_eq!(hold_run(&xs), [P, P, P, P, P, P, M, M]);
}

#[test]
fn t_blend_ramps_from_pid_to_mrac() {
    // Hand-over at t = 0 (F = 0, x = 0 as above), T_blend = 0.04: the weights at the samples
    // t = 0, 0.01, ... are l = min(1, t / 0.04) = 0, 0.25, 0.5, 0.75, 1, 1, and
    // u = (1 - l) u_PID + l u_MRAC.
    let spec = paper_with(|s| s.t_blend = 0.04);
    let mut ctl = Sampled::new(sw(spec, |_| {}), Method::Rk4);
    let expect = [0.0, 0.25, 0.5, 0.75, 1.0, 1.0];
    let mut gap = 0.0f64;
    for l in expect {
        let out = ctl.step(1.0, &col(0.0, 0.0), DT).unwrap();
        assert_eq!(out.stage, M);
        assert_abs_diff_eq!(ctl.disc().blend, l, epsilon = 1e-12);
        let blended = (1.0 - l) * out.u_pid_sat + l * out.u_mrac;
        assert_abs_diff_eq!(out.u, blended, epsilon = TOL);
        gap = gap.max((out.u_pid_sat - out.u_mrac).abs());
    }
    // The two laws do differ here, so the test is not vacuous.
    assert!(gap > 1e-3, "gap {gap}");
}

#[test]
fn t_max_hands_over_whatever_the_criterion() {
    let spec = paper_with(|s| {
        s.criterion = paper_criterion(0.01, false, 1e-12);
        s.t_max = 0.05;
    });
    let mut ctl = Sampled::new(sw(spec, |_| {}), Method::Rk4);
    let xs = [[-0.5, 0.2]; 7];
    assert_eq!(stages(&mut ctl, 1.0, &xs), [P, P, P, P, P, M, M]);
}

/// `F_1 = [1, 2]`, `K_1 = 0.5`, `x = [-0.125, 0.25]`, `r = 0`: `u_MRAC = -0.125 + 0.5 = 0.375`,
/// `u_PID = 20 * 0.125 - 0.25 = 2.25`, `rho = |0.375 - 2.25| = 1.875` (all exact in binary).
fn residual_first(criterion: Criterion<f64>) -> (Stage, f64) {
    let spec = paper_with(|s| s.criterion = criterion);
    let s = sw(spec, |m| {
        m.f0[0] = row(1.0, 2.0);
        m.k0[0] = 0.5;
    });
    let out = Sampled::new(s, Method::Rk4)
        .step(0.0, &col(-0.125, 0.25), DT)
        .unwrap();
    assert_abs_diff_eq!(out.u_mrac, 0.375, epsilon = 0.0);
    assert_abs_diff_eq!(out.u_pid_sat, 2.25, epsilon = 0.0);
    assert!(out.x_hat.is_none());
    (out.stage, out.criterion.unwrap())
}

#[test]
fn residual_absolute_form() {
    let (stage, rho) = residual_first(absolute(1.875));
    assert_abs_diff_eq!(rho, 1.875, epsilon = 0.0);
    assert_eq!(stage, M); // rho <= eps_u, equality included
    assert_eq!(residual_first(absolute(1.8)).0, P);
}

#[test]
fn residual_relative_form() {
    // Threshold eps_rel * max(|u_PID|, u_floor) = eps_rel * 2.25:
    // 0.05 -> 0.1125 < 1.875 (fails), 0.8 -> 1.8 (fails), 0.84 -> 1.89 (passes).
    assert_eq!(residual_first(relative(0.05, 1.0)).0, P);
    assert_eq!(residual_first(relative(0.8, 1.0)).0, P);
    assert_eq!(residual_first(relative(0.84, 1.0)).0, M);
}

#[test]
fn residual_relative_form_uses_the_floor_for_small_u() {
    // F_1 = 0, K_1 = 1, r = 0: rho = |u_PID| = 20 * 0.01 = 0.2 at x = [-0.01, 0].
    // eps_rel = 0.5: floor 1 -> threshold 0.5 (passes); floor 0.1 -> 0.5 * 0.2 = 0.1 (fails).
    let run = |floor: f64| {
        let spec = paper_with(|s| s.criterion = relative(0.5, floor));
        let out = Sampled::new(sw(spec, |m| m.k0[0] = 1.0), Method::Rk4)
            .step(0.0, &col(-0.01, 0.0), DT)
            .unwrap();
        assert_abs_diff_eq!(out.criterion.unwrap(), 0.2, epsilon = TOL);
        out.stage
    };
    assert_eq!(run(1.0), M);
    assert_eq!(run(0.1), P);
}

#[test]
fn residual_needs_non_zero_parameters() {
    // F = K = 0, x = 0, r = 0: rho = 0 <= any threshold, but (F, K) = 0 fails the criterion.
    let spec = paper_with(|s| s.criterion = absolute(1.0));
    let mut ctl = Sampled::new(sw(spec, |_| {}), Method::Rk4);
    let out = ctl.step(0.0, &col(0.0, 0.0), DT).unwrap();
    assert_eq!(out.stage, P);
    assert_abs_diff_eq!(out.criterion.unwrap(), 0.0, epsilon = 0.0);
}

#[test]
fn residual_preset_waits_t_min() {
    // SwitchSpec::residual(): relative form, T_min = 0.05 s. With F_1 = [0, 0], K_1 = 1 and
    // x = 0, r = 0 the residual is |u_PID| = 0 <= 0.05 * 1 at every sample.
    let mut ctl = Sampled::new(sw(SwitchSpec::residual(), |m| m.k0[0] = 1.0), Method::Rk4);
    assert_eq!(
        stages(&mut ctl, 0.0, &[[0.0, 0.0]; 7]),
        [P, P, P, P, P, M, M]
    );
}

#[test]
fn switch_output_in_mrac_stage_is_f_x_plus_k_r() {
    // Region 1 hands over at t = 0 (above); at the next sample u is the MRAC law of the
    // learnt set, reported beside the PID part.
    let mut ctl = Sampled::new(sw(SwitchSpec::paper(), |_| {}), Method::Rk4);
    ctl.step(1.0, &col(0.0, 0.0), DT).unwrap();
    let x = col(-0.2, 0.1);
    let out = ctl.step(1.0, &x, DT).unwrap();
    // The parameters the output reports are those of the sample.
    let (f, k) = out.params.unwrap();
    assert_abs_diff_eq!(out.u, (f * x)[0] + k, epsilon = TOL);
    assert_abs_diff_eq!(out.u_mrac, out.u, epsilon = 0.0);
}

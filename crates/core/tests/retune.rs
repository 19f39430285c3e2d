//! Bumpless retuning through the sampled-data form (`Sampled::retune`), what firmware calls
//! between two samples: the output at the next sample is the one the old gains would have given,
//! and a plain swap of the gains would have made it jump.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use approx::assert_abs_diff_eq;
use common::{col, mrac_spec, pid, pid_spec, ref_model, row};
use pwlctl_core::prelude::*;

const DT: f64 = 0.01;
/// A few rounding units of outputs of size 10 (the transfer is a handful of operations).
const TOL: f64 = 1e-12;

/// New region-1 gains far from the presets' (k_p^1 = [20, 1], k_i^1 = [10, 1]).
fn new_gains() -> [PidGains<f64, 2>; 2] {
    let mut g = common::pi_gains();
    g[0] = PidGains::pi(row(5.0, 2.0), row(4.0, 3.0));
    g
}

/// Runs `ctl` for 30 samples on a fixed input in region 1, so that the integrator holds a
/// non-zero state, and returns that input.
fn warm_up<B: Block<f64, 2>>(ctl: &mut Sampled<f64, 2, B>) -> (f64, nalgebra::Vector2<f64>) {
    let (r, x) = (1.0, col(-0.3, 0.1));
    for _ in 0..30 {
        ctl.step(r, &x, DT).unwrap();
    }
    (r, x)
}

#[test]
fn pid_retune_does_not_jump() {
    let mut ctl = Sampled::new(pid::<f64>(), Method::Rk4);
    let (r, x) = warm_up(&mut ctl);
    let mut old = ctl.clone();
    ctl.retune(new_gains()).unwrap();
    assert_abs_diff_eq!(ctl.block().spec().gains[0].kp, row(5.0, 2.0), epsilon = 0.0);
    // A plain swap: the new gains evaluated at the state before the retune.
    let swap = Pid::try_new(ref_model(), PidSpec::new(new_gains())).unwrap();
    let u_swap = swap.u(&swap.eval(old.cont(), old.disc(), r, &x));
    let u_old = old.step(r, &x, DT).unwrap().u;
    let u_new = ctl.step(r, &x, DT).unwrap().u;
    assert_abs_diff_eq!(u_new, u_old, epsilon = TOL);
    // Without the transfer u would have jumped by (k_p_old - k_p_new) e + (k_i_old - k_i_new) z,
    // far above TOL after 30 samples.
    assert!((u_swap - u_old).abs() > 0.1, "{u_swap} vs {u_old}");
    // The retuned controller runs on its new gains: the next samples differ from the old one's.
    let a = ctl.step(r, &x, DT).unwrap().u;
    let b = old.step(r, &x, DT).unwrap().u;
    assert!((a - b).abs() > 1e-9, "{a} vs {b}");
}

/// A transfer that would move the integrator to a non-finite value is refused, as for the
/// switch (`tests/advance.rs`): taken, it would leave `z` infinite and every later sample
/// refused with `NonFiniteOutput`. By hand: k_i^1 = (1e-160, 0) gives |k_i|^2 = 1e-320 (a
/// positive subnormal, so not the zero-gain refusal), and `z_1` moves by
/// 1e-160 (u_old - u_new) / 1e-320, which overflows for any |u_old - u_new| above ~2e-148;
/// here k_p^1 changes from (20, 1) to (5, 2) at e = x_m - x with x = (-0.3, 0.1), a difference
/// of order 1.
#[test]
fn pid_retune_to_a_non_finite_integrator_is_refused() {
    let mut ctl = Sampled::new(pid::<f64>(), Method::Rk4);
    let (r, x) = warm_up(&mut ctl);
    let before = common::fingerprint(&ctl);
    let mut g = new_gains();
    g[0].ki = row(1e-160, 0.0);
    assert_eq!(ctl.retune(g), Err(ConfigError::BumplessImpossible));
    assert_eq!(common::fingerprint(&ctl), before);
    // The controller still runs, and finite new gains are still taken.
    assert!(ctl.step(r, &x, DT).is_ok());
    assert_eq!(ctl.retune(new_gains()), Ok(()));
    assert!(ctl.step(r, &x, DT).is_ok());
}

#[test]
fn pid_retune_refuses_bad_gains_and_changes_nothing() {
    let mut ctl = Sampled::new(pid::<f64>(), Method::Rk4);
    warm_up(&mut ctl);
    let before = common::fingerprint(&ctl);
    let mut g = new_gains();
    g[0].ki = row(0.0, 0.0);
    assert_eq!(ctl.retune(g), Err(ConfigError::BumplessImpossible));
    let mut g = new_gains();
    g[1].kp = row(f64::NAN, 0.0);
    assert_eq!(
        ctl.retune(g),
        Err(ConfigError::NonFinite {
            param: Param::Kp,
            region: Some(1)
        })
    );
    assert_eq!(common::fingerprint(&ctl), before);
    assert_abs_diff_eq!(
        ctl.block().spec().gains[0].kp,
        row(20.0, 1.0),
        epsilon = 0.0
    );
}

#[test]
fn retune_before_the_first_sample_only_swaps_the_gains() {
    let mut ctl = Sampled::new(pid::<f64>(), Method::Rk4);
    ctl.retune(new_gains()).unwrap();
    let mut fresh = Sampled::new(
        Pid::try_new(ref_model(), PidSpec::new(new_gains())).unwrap(),
        Method::Rk4,
    );
    let x = col(-0.3, 0.1);
    assert_eq!(
        format!("{:?}", ctl.step(1.0, &x, DT).unwrap()),
        format!("{:?}", fresh.step(1.0, &x, DT).unwrap())
    );
}

/// The switch's PID stage: `u = u_PID` does not jump; in the MRAC stage during a blend,
/// `u = (1 - l) u_PID + l u_MRAC` does not jump either (u_PID is kept).
#[test]
fn switch_retune_does_not_jump_in_either_stage() {
    // Identifier criterion with its defaults: region 1 stays PID for at least 0.55 s.
    let sw = Switch::try_new(
        ref_model(),
        pid_spec(),
        mrac_spec(),
        SwitchSpec::identifier(),
    )
    .unwrap();
    let mut ctl = Sampled::new(sw, Method::Rk4);
    let (r, x) = warm_up(&mut ctl);
    assert_eq!(ctl.disc().stage[0], Stage::Pid);
    let mut old = ctl.clone();
    ctl.retune(new_gains()).unwrap();
    let a = ctl.step(r, &x, DT).unwrap();
    let b = old.step(r, &x, DT).unwrap();
    assert_abs_diff_eq!(a.u, b.u, epsilon = TOL);
    assert_abs_diff_eq!(a.u_pid_unsat, b.u_pid_unsat, epsilon = TOL);
    // A switch in its MRAC stage mid-blend: T_max = 0.1 s hands region 1 over at sample 10,
    // T_blend = 1 s, so at sample 30 l = 0.2.
    let spec = SwitchSpec {
        t_max: 0.1,
        t_blend: 1.0,
        ..SwitchSpec::identifier()
    };
    let sw = Switch::try_new(ref_model(), pid_spec(), mrac_spec(), spec).unwrap();
    let mut ctl = Sampled::new(sw, Method::Rk4);
    let (r, x) = warm_up(&mut ctl);
    let mut old = ctl.clone();
    ctl.retune(new_gains()).unwrap();
    let a = ctl.step(r, &x, DT).unwrap();
    let b = old.step(r, &x, DT).unwrap();
    assert_eq!(a.stage, Stage::Mrac);
    // Sample 30 (0-based) is 20 periods after the hand-over at sample 10: l = 0.2.
    assert_abs_diff_eq!(a.blend, 0.2, epsilon = 1e-12);
    assert_abs_diff_eq!(a.u, b.u, epsilon = TOL);
    // The PID part does move with the new gains when not compensated: check the compensation
    // did something (the integrator moved).
    assert!((ctl.cont().pid.z[0] - old.cont().pid.z[0]).norm() > 1e-6);
}

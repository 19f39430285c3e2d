//! Command limits of the MRAC and switch controllers and saturation-protected adaptation
//! (issue 14, item 4), in `f64` and `f32`:
//!
//! * the validation of the limits names the parameter;
//! * the command never leaves `[u_min, u_max]` and consecutive commands differ by at most
//!   `rate * dt`, in every stage of the switch (PID, blend, MRAC);
//! * under sustained saturation (a reference the limited input cannot reach, 1e5 samples) the
//!   unprotected laws wind up at the rate derived by hand below, and the protected ones stop;
//! * limits that are never reached change nothing, bit for bit.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use approx::assert_abs_diff_eq;
use common::{Eq43, c, case1_r, mrac_spec, p_m, pid_spec, ref_model};
use nalgebra::Vector2;
use pwlctl_core::block::Block;
use pwlctl_core::limits::CommandLimits;
use pwlctl_core::prelude::*;

const DT: f64 = 0.01;

// ---------------------------------------------------------------------------------------------
// Validation

fn mrac_with<T: Real>(limits: CommandLimits<T>) -> Result<Mrac<T, 2, 2, 1>, ConfigError> {
    Mrac::try_new(
        ref_model(),
        MracSpec {
            limits,
            ..mrac_spec()
        },
    )
}

fn switch_with<T: Real>(
    spec: SwitchSpec<T>,
    limits: CommandLimits<T>,
) -> Result<Switch<T, 2, 2, 1>, ConfigError> {
    Switch::try_new(
        ref_model(),
        pid_spec(),
        mrac_spec(),
        SwitchSpec { limits, ..spec },
    )
}

#[test]
fn bad_limits_are_refused_naming_the_parameter() {
    let nf = |param| ConfigError::NonFinite {
        param,
        region: None,
    };
    let cases: [(CommandLimits<f64>, [ConfigError; 2]); 7] = [
        (
            CommandLimits::range(f64::NAN, 1.0),
            [nf(Param::MracUMin), nf(Param::SwitchUMin)],
        ),
        (
            CommandLimits::range(-1.0, f64::NAN),
            [nf(Param::MracUMax), nf(Param::SwitchUMax)],
        ),
        (
            CommandLimits::range(2.0, 1.0),
            [
                ConfigError::BoundsOrder {
                    param: Param::MracUMin,
                },
                ConfigError::BoundsOrder {
                    param: Param::SwitchUMin,
                },
            ],
        ),
        (
            CommandLimits::range(f64::INFINITY, f64::INFINITY),
            [
                ConfigError::OutOfRange {
                    param: Param::MracUMin,
                },
                ConfigError::OutOfRange {
                    param: Param::SwitchUMin,
                },
            ],
        ),
        (
            CommandLimits::none().with_rate_limit(f64::NAN),
            [nf(Param::MracRateLimit), nf(Param::SwitchRateLimit)],
        ),
        (
            CommandLimits::none().with_rate_limit(0.0),
            [
                ConfigError::NotPositive {
                    param: Param::MracRateLimit,
                },
                ConfigError::NotPositive {
                    param: Param::SwitchRateLimit,
                },
            ],
        ),
        (
            CommandLimits::range(-1.0, 1.0).with_rate_limit(-5.0),
            [
                ConfigError::NotPositive {
                    param: Param::MracRateLimit,
                },
                ConfigError::NotPositive {
                    param: Param::SwitchRateLimit,
                },
            ],
        ),
    ];
    for (limits, [for_mrac, for_switch]) in cases {
        assert_eq!(mrac_with(limits).unwrap_err(), for_mrac, "{limits:?}");
        assert_eq!(
            switch_with(SwitchSpec::paper(), limits).unwrap_err(),
            for_switch,
            "{limits:?}"
        );
    }
    // The messages name the controller's setting.
    assert_eq!(
        mrac_with(CommandLimits::range(2.0, 1.0))
            .unwrap_err()
            .to_string(),
        "MRAC command limits: lower bound above upper bound"
    );
    assert_eq!(
        switch_with(
            SwitchSpec::paper(),
            CommandLimits::none().with_rate_limit(0.0)
        )
        .unwrap_err()
        .to_string(),
        "switch rate limit must be > 0"
    );
    // Equal limits (a fixed command), a one-sided limit and an infinite rate are valid.
    assert!(mrac_with(CommandLimits::range(1.0, 1.0)).is_ok());
    assert!(mrac_with(CommandLimits::range(f64::NEG_INFINITY, 3.0)).is_ok());
    assert!(mrac_with(CommandLimits::range(-3.0, 3.0).with_rate_limit(f64::INFINITY)).is_ok());
}

// ---------------------------------------------------------------------------------------------
// The command stays inside the limits and respects the rate limit

/// What a closed-loop run against the `eq43` plant recorded.
struct Run {
    u: Vec<f64>,
    saturated: Vec<bool>,
    stage: Vec<Stage>,
    blend: Vec<f64>,
}

/// `steps` samples of `ctl` on the `eq43` plant (common::Eq43, RK4 with `u` held) from rest,
/// with the reference `r(k)`.
fn closed_loop<T: Real, B: Block<T, 2>>(
    ctl: &mut Sampled<T, 2, B>,
    steps: usize,
    r: impl Fn(usize) -> f64,
) -> Run {
    let mut x = Vector2::new(0.0, 0.0);
    let mut run = Run {
        u: Vec::with_capacity(steps),
        saturated: Vec::with_capacity(steps),
        stage: Vec::with_capacity(steps),
        blend: Vec::with_capacity(steps),
    };
    for k in 0..steps {
        let xt = Vector2::new(c::<T>(x[0]), c::<T>(x[1]));
        let out = ctl.step(c(r(k)), &xt, c(DT)).unwrap();
        let u: f64 = nalgebra::try_convert(out.u).unwrap();
        run.u.push(u);
        run.saturated.push(out.saturated);
        run.stage.push(out.stage);
        run.blend.push(nalgebra::try_convert(out.blend).unwrap());
        x = Eq43::rk4(&x, u, DT);
    }
    run
}

/// Every command inside `[lo, hi]` and every change at most `rate * DT`, up to `tol` (the
/// rounding of `T`: the window's ends are computed in `T`).
fn assert_within(run: &Run, lo: f64, hi: f64, rate: f64, tol: f64) {
    for (k, u) in run.u.iter().enumerate() {
        assert!(*u >= lo - tol && *u <= hi + tol, "u[{k}] = {u}");
        if k > 0 {
            let du = (u - run.u[k - 1]).abs();
            assert!(du <= rate * DT + tol, "|u[{k}] - u[{}]| = {du}", k - 1);
        }
    }
}

fn mrac_limits_hold<T: Real>(tol: f64) {
    // K_0 = 10 (u = 10 r at the first sample, clamped to 8) and a square reference of +-1 with
    // period 2 s: each reversal asks for a jump of about 20, far more than 20 units/s allow
    // in one sample (0.2).
    let limits = CommandLimits::range(c(-8.0), c(8.0)).with_rate_limit(c(20.0));
    let mut spec = MracSpec {
        limits,
        ..mrac_spec::<T>()
    };
    spec.k0 = [c(10.0); 2];
    let m = Mrac::try_new(ref_model(), spec).unwrap();
    let mut ctl = Sampled::new(m, Method::Rk4);
    let r = |k: usize| {
        if (k / 100).is_multiple_of(2) {
            1.0
        } else {
            -1.0
        }
    };
    let run = closed_loop(&mut ctl, 3000, r);
    assert_within(&run, -8.0, 8.0, 20.0, tol);
    // The first command is the law's 10 clamped to 8 (no previous command: no rate limit).
    assert_abs_diff_eq!(run.u[0], 8.0, epsilon = tol);
    assert!(run.saturated[0]);
    // The limits were really in force, and not always.
    let n = run.saturated.iter().filter(|s| **s).count();
    assert!(n > 100 && n < 3000, "{n} samples limited");
}

#[test]
fn mrac_command_stays_in_its_limits_and_rate_f64() {
    mrac_limits_hold::<f64>(1e-12);
}

#[test]
fn mrac_command_stays_in_its_limits_and_rate_f32() {
    // f32 rounding of the window ends (|u| <= 8: a few ulps of 8 are 1e-6).
    mrac_limits_hold::<f32>(1e-5);
}

fn switch_limits_hold<T: Real>(spec: SwitchSpec<T>, tol: f64) {
    let limits = CommandLimits::range(c(-3.0), c(3.0)).with_rate_limit(c(100.0));
    let sw = switch_with(spec, limits).unwrap();
    let mut ctl = Sampled::new(sw, Method::Rk4);
    let run = closed_loop(&mut ctl, 4000, case1_r);
    assert_within(&run, -3.0, 3.0, 100.0, tol);
    // Limited in the PID stage, during the blend (0 < l < 1) and in the MRAC stage alike.
    let limited_where = |f: &dyn Fn(usize) -> bool| {
        (0..run.u.len())
            .filter(|k| run.saturated[*k] && f(*k))
            .count()
    };
    let in_pid = limited_where(&|k| run.stage[k] == Stage::Pid);
    let in_mrac = limited_where(&|k| run.stage[k] == Stage::Mrac && run.blend[k] >= 1.0);
    assert!(in_pid > 0, "never limited in the PID stage");
    assert!(in_mrac > 0, "never limited in the MRAC stage");
    if spec.t_blend > T::zero() {
        let in_blend = limited_where(&|k| {
            run.stage[k] == Stage::Mrac && run.blend[k] > 0.0 && run.blend[k] < 1.0
        });
        assert!(in_blend > 0, "never limited during the blend");
    }
}

#[test]
fn switch_command_stays_in_its_limits_in_every_stage_f64() {
    // With T_max (1 s, 2 s) each region hands over after at most T_max whatever its criterion
    // decides under the limits; the identifier's defaults blend over 0.5 s.
    let residual = SwitchSpec {
        t_max: 1.0,
        ..SwitchSpec::residual()
    };
    switch_limits_hold::<f64>(residual, 1e-12);
    let identifier = SwitchSpec {
        t_max: 2.0,
        ..SwitchSpec::identifier()
    };
    switch_limits_hold::<f64>(identifier, 1e-12);
}

#[test]
fn switch_command_stays_in_its_limits_in_every_stage_f32() {
    let residual = SwitchSpec {
        t_max: 1.0,
        ..SwitchSpec::residual()
    };
    switch_limits_hold::<f32>(residual, 1e-5);
    let identifier = SwitchSpec {
        t_max: 2.0,
        ..SwitchSpec::identifier()
    };
    switch_limits_hold::<f32>(identifier, 1e-5);
}

// ---------------------------------------------------------------------------------------------
// Bounded parameters under sustained saturation

/// A damped plant `x1'' = -450 x1 - 30 x1' + 8 u` (the `eq43` plant's stiffness and input
/// gain with damping ratio 30 / (2 sqrt(450)) = 0.71), so that a constant command gives a
/// steady state: with `u = u_max = 5`, `x = [8 * 5 / 450, 0] = [0.08889, 0]` (overshoot 4 %,
/// so `x1 < 0.1`: the plant stays in region 1).
fn damped_rk4(x: &Vector2<f64>, u: f64, h: f64) -> Vector2<f64> {
    let f = |x: &Vector2<f64>| Vector2::new(x[1], -450.0 * x[0] - 30.0 * x[1] + 8.0 * u);
    let k1 = f(x);
    let k2 = f(&(x + k1 * (h / 2.0)));
    let k3 = f(&(x + k2 * (h / 2.0)));
    let k4 = f(&(x + k3 * h));
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

const U_MAX: f64 = 5.0;
const SAT_STEPS: usize = 100_000;

/// Runs `ctl` for 1e5 samples (1000 s) with `r = 1` on the damped plant; returns `(F, K)` of
/// region 1 at sample 5e4 and at the end, and the largest MRAC command `F x + K r` seen after
/// the first 10 s.
fn saturated_run<T: Real, B: Block<T, 2>>(ctl: &mut Sampled<T, 2, B>) -> ([f64; 3], [f64; 3], f64) {
    let mut x = Vector2::new(0.0, 0.0);
    let mut half = [0.0; 3];
    let mut u_mrac_max = f64::NEG_INFINITY;
    let mut last = [0.0; 3];
    for k in 0..SAT_STEPS {
        let xt = Vector2::new(c::<T>(x[0]), c::<T>(x[1]));
        let out = ctl.step(T::one(), &xt, c(DT)).unwrap();
        assert_eq!(out.region, 0, "the plant left region 1 at sample {k}");
        let u: f64 = nalgebra::try_convert(out.u).unwrap();
        assert!(u <= U_MAX, "u[{k}] = {u}");
        let (f, kk) = out.params.unwrap();
        let conv = |v: T| -> f64 { nalgebra::try_convert(v).unwrap() };
        last = [conv(f[0]), conv(f[1]), conv(kk)];
        if k == SAT_STEPS / 2 {
            half = last;
        }
        if k >= 1000 {
            u_mrac_max = u_mrac_max.max(conv(out.u_mrac));
        }
        x = damped_rk4(&x, u, DT);
    }
    (half, last, u_mrac_max)
}

/// The unprotected laws in steady saturation, by hand: `x = [0.08889, 0]`; the reference model
/// (`x_m1 > 0.1`: region 2, `x_m1' = x_m2`, `x_m2' = -5 x_m1 - 5 x_m2 + 2 r`) settles at
/// `x_m = [0.4, 0]`; `e = x_m - x = [0.31111, 0]`; with the plant in region 1,
/// `s = b_m^T P_m1 e = [0, 2] [[3, 1], [1, 1]] e = 2 * 0.31111 = 0.62222`; so
/// `K' = R_2 s r = 0.62222 /s` and `F_1' = R_1 s x1 = 0.05531 /s`, `F_2' = 0`: over the second
/// 500 s, `K` grows by 311.11 and `F_1` by 27.65, and keeps growing.
const K_GROWTH_500S: f64 = 0.622_222_222 * 500.0;
const F1_GROWTH_500S: f64 = 0.622_222_222 * (40.0 / 450.0) * 500.0;

/// Wide projection bounds (never reached here), so that only the gate can stop the laws.
fn wide<T: Real>() -> MracSpec<T, 2, 2> {
    MracSpec::new(p_m()).with_bounds(c(-1e6), c(1e6))
}

fn sustained_saturation<T: Real>(rel: f64) {
    let limits = CommandLimits::<T>::range(c(-U_MAX), c(U_MAX));
    for protect in [false, true] {
        let spec = MracSpec {
            limits: limits.with_protection(protect),
            ..wide::<T>()
        };
        let mut ctl = Sampled::new(Mrac::try_new(ref_model(), spec).unwrap(), Method::Rk4);
        let (half, end, u_mrac_max) = saturated_run(&mut ctl);
        if protect {
            // Frozen once the MRAC's own command reached the limit: nothing moves in the
            // second half, and the law's command stays at the limit (up to the last sample of
            // adaptation before the gate closed, well below 1 % of it).
            for j in 0..3 {
                assert_abs_diff_eq!(end[j], half[j], epsilon = 1e-9);
            }
            assert!(u_mrac_max <= U_MAX * 1.01, "F x + K r reached {u_mrac_max}");
            // F_1 x1 >= 0 (both grow from 0 with the same sign), so K r <= F x + K r.
            assert!(end[2] > 0.0 && end[2] <= U_MAX * 1.01, "K = {}", end[2]);
        } else {
            // Wind-up at the rate derived by hand, without end.
            assert_abs_diff_eq!(
                end[2] - half[2],
                K_GROWTH_500S,
                epsilon = rel * K_GROWTH_500S
            );
            assert_abs_diff_eq!(
                end[0] - half[0],
                F1_GROWTH_500S,
                epsilon = rel * F1_GROWTH_500S
            );
            assert!(end[2] > 600.0, "K = {}", end[2]);
            assert!(u_mrac_max > 100.0 * U_MAX);
        }
    }
}

#[test]
fn mrac_parameters_stay_bounded_under_sustained_saturation_f64() {
    sustained_saturation::<f64>(1e-3);
}

#[test]
fn mrac_parameters_stay_bounded_under_sustained_saturation_f32() {
    // f32: K near 600 accumulates 1e5 increments of 6e-3 with a rounding unit of 6e-5.
    sustained_saturation::<f32>(2e-2);
}

fn switch_sustained_saturation<T: Real>(rel: f64) {
    // The paper's switch adapts in its PID stage too (adapt_in_pid); its own PID has no limits,
    // so the PID stage saturates the final command as well. The gate protects the laws in
    // every stage.
    let limits = CommandLimits::<T>::range(c(-U_MAX), c(U_MAX));
    for protect in [false, true] {
        let sw = Switch::try_new(
            ref_model(),
            pid_spec(),
            wide(),
            SwitchSpec {
                limits: limits.with_protection(protect),
                ..SwitchSpec::paper()
            },
        )
        .unwrap();
        let mut ctl = Sampled::new(sw, Method::Rk4);
        let (half, end, _) = saturated_run(&mut ctl);
        if protect {
            for j in 0..3 {
                assert_abs_diff_eq!(end[j], half[j], epsilon = 1e-9);
            }
            assert!(end[2].abs() <= U_MAX * 1.01, "K = {}", end[2]);
        } else {
            assert_abs_diff_eq!(
                end[2] - half[2],
                K_GROWTH_500S,
                epsilon = rel * K_GROWTH_500S
            );
            assert!(end[2] > 600.0, "K = {}", end[2]);
        }
    }
}

#[test]
fn switch_parameters_stay_bounded_under_sustained_saturation_f64() {
    switch_sustained_saturation::<f64>(1e-3);
}

#[test]
fn switch_parameters_stay_bounded_under_sustained_saturation_f32() {
    switch_sustained_saturation::<f32>(2e-2);
}

// ---------------------------------------------------------------------------------------------
// Defaults unchanged

/// The commands and the states of 4000 samples of the eq43 Case 1 loop, printed exactly
/// (`Debug` prints every float's shortest round-trip form), with the discrete state passed
/// through `disc` first.
fn trajectory<T: Real, B: Block<T, 2>>(
    mut ctl: Sampled<T, 2, B>,
    disc: impl Fn(&B::Disc) -> String,
) -> Vec<String>
where
    B::Cont: core::fmt::Debug,
{
    let mut x = Vector2::new(0.0, 0.0);
    let mut prints = Vec::new();
    for k in 0..4000 {
        let xt = Vector2::new(c::<T>(x[0]), c::<T>(x[1]));
        let out = ctl.step(c(case1_r(k)), &xt, c(DT)).unwrap();
        let u: f64 = nalgebra::try_convert(out.u).unwrap();
        prints.push(format!("{:?} {:?} {}", out.u, ctl.cont(), disc(ctl.disc())));
        x = Eq43::rk4(&x, u, DT);
    }
    prints
}

#[test]
fn limits_never_reached_change_nothing_bit_for_bit() {
    // The eq43 Case 1 loop never needs |u| near 1e6 nor |du/dt| near 1e9: limited controllers
    // must give the same commands and continuous states, bit for bit, as unlimited ones, and
    // the same discrete state apart from the limiter's own window and memory.
    let far = CommandLimits::range(-1e6, 1e6).with_rate_limit(1e9);
    let mrac_disc = |d: &pwlctl_core::mrac::MracDisc<f64>| format!("{:?}", d.regions);
    let plain = trajectory(Sampled::new(common::mrac::<f64>(), Method::Rk4), mrac_disc);
    let limited = trajectory(
        Sampled::new(mrac_with(far).unwrap(), Method::Rk4),
        mrac_disc,
    );
    assert_eq!(plain, limited);
    let switch_disc = |d: &pwlctl_core::switch::SwitchDisc<f64, 2, 2>| {
        let mut d = *d;
        d.limiter = CommandLimits::none().initial();
        format!("{d:?}")
    };
    let plain = trajectory(
        Sampled::new(common::switch::<f64>(SwitchSpec::paper()), Method::Rk4),
        switch_disc,
    );
    let limited = trajectory(
        Sampled::new(switch_with(SwitchSpec::paper(), far).unwrap(), Method::Rk4),
        switch_disc,
    );
    assert_eq!(plain, limited);
}

#[test]
fn default_limits_are_none_and_inactive() {
    let l = CommandLimits::<f32>::default();
    assert_eq!(l, CommandLimits::none());
    assert!(!l.is_active() && l.is_none() && l.protect_adaptation);
    assert_eq!(
        MracSpec::<f64, 2, 2>::new(p_m()).limits,
        CommandLimits::none()
    );
    assert_eq!(SwitchSpec::<f64>::paper().limits, CommandLimits::none());
    assert_eq!(
        SwitchSpec::<f64>::identifier().limits,
        CommandLimits::none()
    );
}

// ---------------------------------------------------------------------------------------------
// The fault guards still hold with limits

/// One sample's input: any finite or non-finite `r`, `x`, `dt` from a mix of ordinary and
/// extreme values.
fn any_input() -> impl proptest::strategy::Strategy<Value = (f64, f64, f64, f64)> {
    use proptest::prelude::*;
    let v = prop_oneof![
        -20.0..20.0f64,
        prop::sample::select(vec![0.0, 1e300, -1e300, f64::NAN, f64::INFINITY, 1e20]),
    ];
    let dt = prop_oneof![
        0.001..0.05f64,
        prop::sample::select(vec![0.0, -0.01, 1e300, f64::NAN]),
    ];
    (v.clone(), v.clone(), v, dt)
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

    /// Whatever the inputs, every `Ok` command lies in `[u_min, u_max]` and within
    /// `rate * dt_prev` of the previous accepted command, and `F, K` stay finite and inside
    /// the projection box (`[-1000, 1000]`), for MRAC and the switch.
    #[test]
    fn limited_controllers_keep_their_guards(
        steps in proptest::collection::vec(any_input(), 1..200),
        protect: bool,
    ) {
        let limits = CommandLimits::range(-5.0, 5.0)
            .with_rate_limit(100.0)
            .with_protection(protect);
        let check = |u: f64, prev: Option<(f64, f64)>, params: Option<(nalgebra::RowVector2<f64>, f64)>| {
            proptest::prop_assert!((-5.0..=5.0).contains(&u), "u = {u}");
            if let Some((p, dt)) = prev {
                proptest::prop_assert!((u - p).abs() <= 100.0 * dt * (1.0 + 1e-12) + 1e-12);
            }
            let (f, k) = params.unwrap();
            for v in f.iter().chain(core::iter::once(&k)) {
                proptest::prop_assert!(v.is_finite() && v.abs() <= 1000.0, "{v}");
            }
            Ok(())
        };
        let mut mrac = Sampled::new(mrac_with(limits).unwrap(), Method::Rk4);
        let mut sw = Sampled::new(switch_with(SwitchSpec::paper(), limits).unwrap(), Method::Rk4);
        // The time since the previous accepted sample is the dt passed with it.
        let mut prev_m: Option<(f64, f64)> = None;
        let mut prev_s: Option<(f64, f64)> = None;
        for (r, x1, x2, dt) in steps {
            let x = Vector2::new(x1, x2);
            if let Ok(out) = mrac.step(r, &x, dt) {
                check(out.u, prev_m, out.params)?;
                prev_m = Some((out.u, dt));
            }
            if let Ok(out) = sw.step(r, &x, dt) {
                check(out.u, prev_s, out.params)?;
                prev_s = Some((out.u, dt));
            }
        }
    }
}

//! Fault handling of the sampled form (issue 14): no `Ok` output with a non-finite `u` for any
//! input, the continuous state (adaptive parameters included) finite and inside its projection
//! bounds whatever the input, refused samples leave the state unchanged, `step_or_hold` always
//! gives a finite command with the fault flagged, and degenerate configurations (`N = 0`) are
//! rejected by `try_new`. In `f64` and `f32`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use approx::assert_relative_eq;
use common::{fingerprint, mrac, pid, switch};
use nalgebra::{SMatrix, SVector, Vector2};
use proptest::prelude::*;
use pwlctl_core::block::{Block, Continuous};
use pwlctl_core::mrac::MracState;
use pwlctl_core::prelude::*;
use pwlctl_core::switch::SwitchCont;

/// Tolerance for "inside the projection box": the bounds themselves are exact, so only the
/// rounding of the clamp (none) matters; a relative slack of 1e-12 of the bound guards nothing
/// but the comparison's own representation.
const BOX_SLACK: f64 = 1e-9;

/// The presets' projection bound on every entry of `F` and on `K` (`common::mrac_spec`).
const BOUND: f64 = 1000.0;

/// Any `f64`: arbitrary bit patterns (NaN, infinities, subnormals, huge values), the extreme
/// finite values, and ordinary magnitudes.
fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<u64>().prop_map(f64::from_bits),
        prop::sample::select(vec![
            0.0,
            -0.0,
            f64::MAX,
            f64::MIN,
            1e308,
            -1e308,
            1e300,
            1e38,
            -1e38,
            3.4e38,
            1e20,
            -1e20,
            f64::MIN_POSITIVE,
            5e-324,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.1,
        ]),
        -10.0f64..10.0,
        -10.0f64..10.0,
    ]
}

/// A period: mostly ordinary (1e-4 .. 0.1 s), sometimes anything.
fn any_dt() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => 1e-4f64..0.1,
        1 => any_f64(),
        1 => prop::sample::select(vec![1e10, 1e30, 1e300, f64::MAX]),
    ]
}

fn samples() -> impl Strategy<Value = Vec<[f64; 4]>> {
    proptest::collection::vec(
        (any_f64(), any_f64(), any_f64(), any_dt()).prop_map(|(a, b, c, d)| [a, b, c, d]),
        1..60,
    )
}

fn method() -> impl Strategy<Value = Method> {
    prop_oneof![Just(Method::Euler), Just(Method::Rk4)]
}

fn in_box<T: Real>(f: &[nalgebra::RowSVector<T, 2>; 2], k: &[T; 2]) -> bool {
    let b: T = common::c(BOUND * (1.0 + BOX_SLACK));
    f.iter().all(|f| f.iter().all(|v| v.abs() <= b)) && k.iter().all(|v| v.abs() <= b)
}

/// Drives `block` through `samples`, checking after every step: an `Ok` has a finite `u`, the
/// continuous state is finite and `params` (when the block has them) inside the box, an `Err`
/// left the state unchanged; and `step_or_hold` on a copy gives a finite `u`, flagged exactly
/// when `step` failed.
fn drive<T, B>(
    block: B,
    method: Method,
    samples: &[[f64; 4]],
    params: impl Fn(&B::Cont) -> Option<([nalgebra::RowSVector<T, 2>; 2], [T; 2])>,
) -> Result<(), TestCaseError>
where
    T: Real,
    B: Block<T, 2> + Clone,
    B::Cont: std::fmt::Debug,
    B::Disc: std::fmt::Debug,
{
    let mut ctl = Sampled::new(block.clone(), method);
    let mut held = Sampled::new(block, method).with_fault_policy(FaultPolicy::Hold);
    for s in samples {
        let [r, x1, x2, dt] = s.map(common::c::<T>);
        let x = Vector2::new(x1, x2);
        let before = fingerprint(&ctl);
        match ctl.step(r, &x, dt) {
            Ok(out) => {
                prop_assert!(out.u.is_finite(), "Ok with u = {:?} at {:?}", out.u, s);
                prop_assert!(
                    out.fault.is_none() || out.fault == Some(StepError::NonFiniteUpdate),
                    "{:?}",
                    out.fault
                );
            }
            Err(e) => {
                prop_assert_ne!(e, StepError::NonFiniteUpdate);
                prop_assert_eq!(&fingerprint(&ctl), &before, "state changed on {:?}", e);
            }
        }
        prop_assert!(ctl.cont().is_finite(), "non-finite state after {:?}", s);
        if let Some((f, k)) = params(ctl.cont()) {
            prop_assert!(in_box(&f, &k), "params outside the box: {:?} {:?}", f, k);
        }
        let out = held.step_or_hold(r, &x, dt);
        prop_assert!(out.u.is_finite(), "step_or_hold gave u = {:?}", out.u);
    }
    Ok(())
}

fn mrac_params<T: Real>(
    c: &MracState<T, 2, 2>,
) -> Option<([nalgebra::RowSVector<T, 2>; 2], [T; 2])> {
    Some((c.params.f, c.params.k))
}

fn switch_params<T: Real>(
    c: &SwitchCont<T, 2, 2>,
) -> Option<([nalgebra::RowSVector<T, 2>; 2], [T; 2])> {
    Some((c.mrac.f, c.mrac.k))
}

fn all_controllers<T: Real>(m: Method, s: &[[f64; 4]]) -> Result<(), TestCaseError> {
    drive(pid::<T>(), m, s, |_| None)?;
    drive(mrac::<T>(), m, s, mrac_params)?;
    drive(switch::<T>(SwitchSpec::paper()), m, s, switch_params)?;
    drive(switch::<T>(SwitchSpec::residual()), m, s, switch_params)?;
    drive(switch::<T>(SwitchSpec::identifier()), m, s, switch_params)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn no_ok_with_non_finite_u_and_state_finite_f64(m in method(), s in samples()) {
        all_controllers::<f64>(m, &s)?;
    }

    #[test]
    fn no_ok_with_non_finite_u_and_state_finite_f32(m in method(), s in samples()) {
        all_controllers::<f32>(m, &s)?;
    }
}

/// By hand: the PID at rest in region 1 with `x = (-1e308, 0)`: `u = k_p (x_m - x) =
/// 20 * 1e308 = +inf` (past `f64::MAX = 1.8e308`). Refused, state unchanged.
#[test]
fn pid_overflow_is_refused_state_unchanged() {
    let mut ctl = Sampled::new(pid::<f64>(), Method::Rk4);
    ctl.step(0.0, &Vector2::new(0.0, 0.0), 0.01).unwrap();
    let before = fingerprint(&ctl);
    let e = ctl.step(0.0, &Vector2::new(-1e308, 0.0), 0.01).unwrap_err();
    assert_eq!(e, StepError::NonFiniteOutput);
    assert_eq!(fingerprint(&ctl), before);
}

/// The f32 case: one absurd finite measurement `x1 = 1e20` after a normal run. Before,
/// the MRAC parameters became NaN (the derivative `-gamma P b e x^T` overflows to infinity and
/// the RK4 stages combine infinities into NaN, which the clamp keeps). Now they stay finite
/// and in the box, and with an input bound the sample is refused outright.
#[test]
fn f32_absurd_measurement_keeps_mrac_parameters_finite() {
    let mut ctl = Sampled::new(mrac::<f32>(), Method::Rk4);
    for k in 0..200 {
        let x1 = 0.05 * (k as f32 * 0.01).sin();
        ctl.step(1.0, &Vector2::new(x1, 0.0), 0.01).unwrap();
    }
    let _ = ctl.step(1.0, &Vector2::new(1e20, 0.0), 0.01);
    let p = &ctl.cont().params;
    assert!(ctl.cont().is_finite(), "{p:?}");
    assert!(in_box(&p.f, &p.k), "{p:?}");
    let out = ctl.step(1.0, &Vector2::new(0.05, 0.0), 0.01).unwrap();
    assert!(out.u.is_finite());

    let mut bounded = Sampled::new(mrac::<f32>(), Method::Rk4).with_input_bound(1e3);
    bounded.step(1.0, &Vector2::new(0.0, 0.0), 0.01).unwrap();
    let before = fingerprint(&bounded);
    assert_eq!(
        bounded.step(1.0, &Vector2::new(1e20, 0.0), 0.01),
        Err(StepError::InputOutOfRange { index: Some(0) })
    );
    assert_eq!(
        bounded.step(-2e3, &Vector2::new(0.0, 0.0), 0.01),
        Err(StepError::InputOutOfRange { index: None })
    );
    assert_eq!(fingerprint(&bounded), before);
}

/// A huge period: MRAC at rest, `r = 1`, `dt = 1e300`. `x_m' = b_m r = (0, 2)`, so RK4's
/// second stage is at `x_m = (0, 1e300)` and `A_m` times it overflows: the update is not
/// finite. The step is `Ok` with the valid `u` of the sample (`F = 0, K = 0`: `u = 0`), the
/// fault flagged, and the state held (still the initial `x_m = 0`).
#[test]
fn huge_period_update_is_refused_with_flag() {
    let mut ctl = Sampled::new(mrac::<f64>(), Method::Rk4);
    let out = ctl.step(1.0, &Vector2::new(0.0, 0.0), 1e300).unwrap();
    assert_eq!(out.fault, Some(StepError::NonFiniteUpdate));
    assert_relative_eq!(out.u, 0.0, epsilon = 1e-300);
    assert!(ctl.cont().is_finite());
    assert_relative_eq!(ctl.cont().xm.norm(), 0.0, epsilon = 1e-300);
    // The next ordinary sample runs normally.
    let out = ctl.step(1.0, &Vector2::new(0.0, 0.0), 0.01).unwrap();
    assert_eq!(out.fault, None);
    assert!(ctl.cont().xm.norm() > 0.0);
}

/// `step_or_hold`: a refused sample gives the last valid command (hold) or the safe value,
/// with the error flagged; the state is unchanged.
#[test]
fn step_or_hold_holds_or_applies_safe_value() {
    let x = Vector2::new(0.02, 0.0);
    let mut ctl = Sampled::new(pid::<f64>(), Method::Rk4);
    let good = ctl.step_or_hold(1.0, &x, 0.01);
    assert_eq!(good.fault, None);
    let before = fingerprint(&ctl);
    let held = ctl.step_or_hold(f64::NAN, &x, 0.01);
    assert_eq!(held.fault, Some(StepError::NonFiniteReference));
    assert_relative_eq!(held.u, good.u, max_relative = 1e-15);
    assert_eq!(fingerprint(&ctl), before);

    let mut safe =
        Sampled::new(pid::<f64>(), Method::Rk4).with_fault_policy(FaultPolicy::Safe(-0.5));
    safe.step_or_hold(1.0, &x, 0.01);
    let out = safe.step_or_hold(1.0, &Vector2::new(f64::INFINITY, 0.0), 0.01);
    assert_eq!(out.fault, Some(StepError::NonFiniteState { index: 0 }));
    assert_relative_eq!(out.u, -0.5, max_relative = 1e-15);
    // A non-finite safe value is replaced by 0.
    let mut bad =
        Sampled::new(pid::<f64>(), Method::Rk4).with_fault_policy(FaultPolicy::Safe(f64::NAN));
    let out = bad.step_or_hold(1.0, &x, -1.0);
    assert_eq!(out.fault, Some(StepError::BadTimeStep));
    assert_relative_eq!(out.u, 0.0, epsilon = 1e-300);
}

/// A zero-state controller (`N = 0`) is rejected by `try_new` (before, it passed and
/// `Sampled::step` panicked), as is a partition claiming a region its capacity cannot hold.
#[test]
fn zero_states_rejected() {
    let part = Partition::<f64, 0, 1, 1>::single();
    let e = ReferenceModel::try_new(
        part,
        [SMatrix::<f64, 0, 0>::zeros()],
        [SVector::<f64, 0>::zeros()],
        RefRegionSource::ReferenceState,
    )
    .unwrap_err();
    assert_eq!(e, ConfigError::NoStates);
    assert_eq!(e.param(), Param::RefA);
    assert_eq!(
        e.to_string(),
        "the state dimension is 0: a controller needs at least one state"
    );
    let regions = [pwlctl_core::region::Region::<f64, 0, 1>::whole()];
    assert_eq!(
        Partition::<f64, 0, 1, 1>::try_new(regions, 1).unwrap_err(),
        ConfigError::NoStates
    );
    let e = ReferenceModel::try_new(
        Partition::<f64, 2, 0, 1>::single(),
        [],
        [],
        RefRegionSource::ReferenceState,
    )
    .unwrap_err();
    assert_eq!(
        e,
        ConfigError::RegionCount {
            requested: 1,
            capacity: 0
        }
    );
}

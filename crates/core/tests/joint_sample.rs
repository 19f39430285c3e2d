//! The joint run's per-sample methods of the MRAC against what they stand for:
//!
//! * `Block::sample_in` (the plant's region handed in) against `Block::sample` (the controller
//!   classifies `x` itself): the same result, error and discrete state, for states inside,
//!   on the boundary of and outside the regions, NaN and infinite ones, both region sources
//!   and with a hysteresis band (where the handed region is not used);
//! * `Block::constrain_joint` (only the moving parameter set clamped and tested) against the
//!   trait's default (`constrain`, then `is_finite` on the whole state), bit for bit, after
//!   `rk4_joint` steps from states inside the bounds, per-region and shared sets, with
//!   projection bounds that bind, signed zeros in the idle sets, and steps that overflow to
//!   infinities and NaN.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::XorShift;
use nalgebra::{RowSVector, SVector};
use pwlctl_core::block::{Block, Continuous};
use pwlctl_core::mrac::MracState;
use pwlctl_core::prelude::*;

/// `f64` values with the bits a comparison must agree on (every NaN counts as one value: the
/// sign and payload of a NaN an operation returns are not specified).
fn bits(c: &MracState<f64, 2, 2>) -> Vec<u64> {
    let b = |v: f64| if v.is_nan() { u64::MAX } else { v.to_bits() };
    let mut v: Vec<u64> = c.xm.iter().map(|e| b(*e)).collect();
    for m in 0..2 {
        v.extend(c.params.f[m].iter().map(|e| b(*e)));
        v.push(b(c.params.k[m]));
    }
    v
}

/// A value for a state entry: mostly moderate, sometimes on the threshold of the presets'
/// partition (`x1 = 0.1`), a signed zero, a huge value, an infinity or NaN.
fn value(g: &mut XorShift) -> f64 {
    match g.next_u64() % 12 {
        0 => 0.1,
        1 => -0.0,
        2 => 1e300,
        3 => f64::INFINITY,
        4 => -f64::INFINITY,
        5 => f64::NAN,
        _ => g.uniform(-1.0, 1.0),
    }
}

fn sample_in_case(ctl: &Mrac<f64, 2, 2, 1>, g: &mut XorShift, seen: &mut [usize; 3]) {
    let part = common::partition::<f64>();
    let (mut c1, mut d1) = ctl.initial();
    c1.xm = SVector::from_fn(|_, _| value(g));
    // Half the cases after a first sample (the hysteresis band reads the previous regions).
    if g.next_u64().is_multiple_of(2) {
        let x0 = SVector::from_fn(|_, _| g.uniform(-1.0, 1.0));
        let xm0 = c1.xm;
        c1.xm = SVector::from_fn(|_, _| g.uniform(-1.0, 1.0));
        let _ = ctl.sample(&mut c1, &mut d1, 0.01, 0.5, &x0);
        c1.xm = xm0;
    }
    let (mut c2, mut d2) = (c1, d1);
    let x = SVector::<f64, 2>::from_fn(|_, _| value(g));
    let r = if g.next_u64().is_multiple_of(10) {
        f64::NAN
    } else {
        g.uniform(-2.0, 2.0)
    };
    // A joint solver hands in the plant's classification and samples only inside a region.
    let Some(region) = part.classify(&x) else {
        seen[2] += 1;
        return;
    };
    let a = ctl.sample(&mut c1, &mut d1, 0.01, r, &x);
    let b = ctl.sample_in(&mut c2, &mut d2, 0.01, r, &x, region);
    assert_eq!(a, b, "x = {x:?}, xm = {:?}, r = {r}", c1.xm);
    assert_eq!(d1, d2, "x = {x:?}, xm = {:?}, r = {r}", c1.xm);
    assert_eq!(bits(&c1), bits(&c2));
    seen[usize::from(a.is_err())] += 1;
}

/// `sample_in` with the plant's region is `sample`, for both region sources, with and
/// without hysteresis.
#[test]
fn sample_in_is_sample() {
    let mut g = XorShift(11);
    for source in [RefRegionSource::ReferenceState, RefRegionSource::PlantState] {
        for band in [0.0, 0.05] {
            let rm =
                ReferenceModel::try_new(common::partition(), common::am(), common::bm(), source)
                    .unwrap()
                    .with_hysteresis(band)
                    .unwrap();
            let ctl = Mrac::try_new(rm, common::mrac_spec()).unwrap();
            let mut seen = [0usize; 3];
            for _ in 0..3000 {
                sample_in_case(&ctl, &mut g, &mut seen);
            }
            // Accepted, refused (a NaN r, a NaN or infinite x, x_m in no region) and outside
            // cases all occur (a property of the generator).
            assert!(seen.iter().all(|&n| n > 100), "{source:?} {band}: {seen:?}");
        }
    }
}

/// The trait's default of `constrain_joint`: what the MRAC's override must equal.
fn default_constrain_joint(ctl: &Mrac<f64, 2, 2, 1>, c: &mut MracState<f64, 2, 2>) -> bool {
    ctl.constrain(c);
    c.is_finite()
}

/// From a state inside the bounds (signed zeros and bound values in every set), `rk4_joint`
/// then `constrain_joint` gives the default's state and verdict, over closed-loop runs that
/// hit the bounds and random single steps that overflow.
#[test]
fn constrain_joint_is_the_default() {
    let mut g = XorShift(12);
    let mut seen = [0usize; 3]; // finite, not finite, clamped
    for sharing in [ParamSharing::PerRegion, ParamSharing::Shared] {
        for case in 0..400 {
            let mut spec = common::mrac_spec::<f64>();
            spec.sharing = sharing;
            let bound = [0.5, 3.0, 1000.0][case % 3];
            spec = spec.with_bounds(-bound, bound);
            spec.gamma_f = [g.uniform(1.0, 200.0); 2];
            spec.gamma_k = [g.uniform(1.0, 200.0); 2];
            let ctl = Mrac::try_new(common::ref_model(), spec).unwrap();
            let (mut c, mut d) = ctl.initial();
            // Every set inside the bounds, some entries -0 or on a bound.
            for m in 0..2 {
                let pick = |g: &mut XorShift| match g.next_u64() % 5 {
                    0 => -0.0,
                    1 => bound,
                    2 => -bound,
                    _ => g.uniform(-bound, bound),
                };
                c.params.f[m] = RowSVector::from_fn(|_, _| pick(&mut g));
                c.params.k[m] = pick(&mut g);
            }
            let mut x = SVector::<f64, 2>::from_fn(|_, _| g.uniform(-1.0, 1.0));
            // Large steps now and then: the live set overflows to infinities and NaN.
            let h = if case % 7 == 0 { 1e3 } else { 0.01 };
            for k in 0..50 {
                let r = common::case1_r(k);
                if ctl.sample(&mut c, &mut d, h, r, &x).is_err() {
                    break;
                }
                let ev = ctl.eval(&c, &d, r, &x);
                ctl.rk4_joint(&mut c, &d, &ev, r, &mut x, h, common::Eq43::f);
                // The same step with x_m gone non-finite alone (which random steps hardly
                // reach: an overflowing x_m makes the error, hence the live set, overflow in
                // the stages), as the step's final sum can leave it.
                for bad in [f64::INFINITY, f64::NAN] {
                    let (mut one, mut other) = (c, c);
                    one.xm[k % 2] = bad;
                    other.xm[k % 2] = bad;
                    let want = default_constrain_joint(&ctl, &mut other);
                    assert!(!want);
                    assert_eq!(ctl.constrain_joint(&mut one, &d), want);
                    assert_eq!(bits(&one), bits(&other));
                }
                let mut other = c;
                let want = default_constrain_joint(&ctl, &mut other);
                let before = bits(&c);
                let got = ctl.constrain_joint(&mut c, &d);
                assert_eq!(got, want, "{sharing:?} case {case} step {k}");
                assert_eq!(bits(&c), bits(&other), "{sharing:?} case {case} step {k}");
                seen[2] += usize::from(before != bits(&c));

                if !got {
                    seen[1] += 1;
                    break;
                }
                seen[0] += 1;
            }
        }
    }
    // Finite steps, overflowing ones and clamping ones all occur (a property of the
    // generator).
    assert!(seen.iter().all(|&n| n > 20), "{seen:?}");
}

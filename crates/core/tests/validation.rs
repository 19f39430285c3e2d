//! Validation: every `ConfigError` variant reached through the public API, and every
//! `StepError` with the controller state unchanged after a refused step.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{am, bm, col, fingerprint, mrac_spec, p_m, partition, pi_gains, pid_spec, ref_model};
use nalgebra::{Matrix2, RowVector2, matrix, vector};
use pwlctl_core::block::Block;
use pwlctl_core::prelude::*;
use pwlctl_core::switch::Criterion;

const NAN: f64 = f64::NAN;
const INF: f64 = f64::INFINITY;

fn pid_err(edit: impl FnOnce(&mut PidSpec<f64, 2, 2>)) -> ConfigError {
    let mut s = pid_spec();
    edit(&mut s);
    Pid::try_new(ref_model(), s).unwrap_err()
}

fn mrac_err(edit: impl FnOnce(&mut MracSpec<f64, 2, 2>)) -> ConfigError {
    let mut s = mrac_spec();
    edit(&mut s);
    Mrac::try_new(ref_model(), s).unwrap_err()
}

fn switch_err(edit: impl FnOnce(&mut SwitchSpec<f64>)) -> ConfigError {
    let mut s = SwitchSpec::paper();
    edit(&mut s);
    Switch::try_new(ref_model(), pid_spec(), mrac_spec(), s).unwrap_err()
}

fn rm_err(a: [Matrix2<f64>; 2], b: [nalgebra::Vector2<f64>; 2]) -> ConfigError {
    ReferenceModel::try_new(partition(), a, b, RefRegionSource::ReferenceState).unwrap_err()
}

#[test]
fn the_presets_are_valid() {
    assert!(Pid::try_new(ref_model::<f64>(), pid_spec()).is_ok());
    assert!(Mrac::try_new(ref_model::<f64>(), mrac_spec()).is_ok());
    assert!(
        Switch::try_new(
            ref_model::<f64>(),
            pid_spec(),
            mrac_spec(),
            SwitchSpec::paper()
        )
        .is_ok()
    );
    assert!(
        Switch::try_new(
            ref_model::<f32>(),
            pid_spec(),
            mrac_spec(),
            SwitchSpec::residual()
        )
        .is_ok()
    );
}

#[test]
fn region_count() {
    let r = Region::<f64, 2, 1>::whole();
    let e = |requested| ConfigError::RegionCount {
        requested,
        capacity: 2,
    };
    assert_eq!(Partition::try_new([r; 2], 0), Err(e(0)));
    assert_eq!(Partition::try_new([r; 2], 3), Err(e(3)));
    // A threshold split needs two regions; the type holds one.
    assert_eq!(
        Partition::<f64, 2, 1, 1>::threshold(0, 0.1),
        Err(ConfigError::RegionCount {
            requested: 2,
            capacity: 1
        })
    );
}

#[test]
fn too_many_half_spaces() {
    let r = Region::<f64, 2, 1>::whole()
        .with(RowVector2::new(1.0, 0.0), 0.0)
        .unwrap();
    assert_eq!(
        r.with(RowVector2::new(0.0, 1.0), 0.0),
        Err(ConfigError::TooManyHalfSpaces {
            region: 0,
            capacity: 1
        })
    );
}

#[test]
fn state_index() {
    assert_eq!(
        Partition::<f64, 2, 2, 1>::threshold(2, 0.1),
        Err(ConfigError::StateIndex { index: 2 })
    );
}

#[test]
fn zero_half_space() {
    let r = Region::<f64, 2, 1>::whole();
    let zero = r.with(RowVector2::new(0.0, 0.0), 1.0).unwrap();
    assert_eq!(
        Partition::try_new([r, zero], 2),
        Err(ConfigError::ZeroHalfSpace { region: 1 })
    );
    // A zero row with an infinite bound is "no constraint", not degenerate.
    let free = r.with(RowVector2::new(0.0, 0.0), INF).unwrap();
    assert!(Partition::try_new([free, r], 2).is_ok());
}

#[test]
fn non_finite_partition_and_reference_model() {
    let nf = |param, region| ConfigError::NonFinite { param, region };
    assert_eq!(
        Partition::<f64, 2, 2, 1>::threshold(0, NAN),
        Err(nf(Param::Threshold, None))
    );
    assert_eq!(
        Partition::<f64, 2, 2, 1>::threshold(0, INF),
        Err(nf(Param::Threshold, None))
    );
    let r = Region::<f64, 2, 1>::whole();
    assert_eq!(
        r.with(RowVector2::new(INF, 0.0), 0.0),
        Err(nf(Param::HalfSpace, None))
    );
    assert_eq!(
        r.with(RowVector2::new(1.0, 0.0), NAN),
        Err(nf(Param::HalfSpace, None))
    );
    let [a1, _] = am::<f64>();
    assert_eq!(
        rm_err([a1, matrix![0.0, NAN; -1.0, -1.0]], bm()),
        nf(Param::RefA, Some(1))
    );
    assert_eq!(
        rm_err(am(), [vector![0.0, INF], bm()[1]]),
        nf(Param::RefB, Some(0))
    );
}

#[test]
fn not_hurwitz() {
    let [a1, _] = am::<f64>();
    // det = -1 < 0: a real eigenvalue > 0.
    assert_eq!(
        rm_err([a1, matrix![0.0, 1.0; 1.0, -5.0]], bm()),
        ConfigError::NotHurwitz { region: 1 }
    );
    // Undamped oscillator: eigenvalues +-i on the imaginary axis.
    assert_eq!(
        rm_err([matrix![0.0, 1.0; -1.0, 0.0], a1], bm()),
        ConfigError::NotHurwitz { region: 0 }
    );
    // The eq45 plant as a reference model: roots of s^2 - 3.65e-5 s - 8, one at ~ +2.83.
    assert_eq!(
        rm_err([a1, matrix![0.0, 1.0; 8.0, 3.65e-5]], bm()),
        ConfigError::NotHurwitz { region: 1 }
    );
}

#[test]
fn non_finite_pid_gains_and_limits() {
    let nf = |param, region| ConfigError::NonFinite { param, region };
    assert_eq!(pid_err(|s| s.gains[0].kp[1] = NAN), nf(Param::Kp, Some(0)));
    assert_eq!(pid_err(|s| s.gains[1].ki[0] = INF), nf(Param::Ki, Some(1)));
    assert_eq!(
        pid_err(|s| {
            s.derivative_filter = 10.0;
            s.gains[1].kd[0] = NAN;
        }),
        nf(Param::Kd, Some(1))
    );
    assert_eq!(pid_err(|s| s.u_max = NAN), nf(Param::UMax, None));
    assert_eq!(pid_err(|s| s.u_min = NAN), nf(Param::UMin, None));
}

#[test]
fn derivative_needs_filter() {
    assert_eq!(
        pid_err(|s| s.gains[1].kd = RowVector2::new(0.0, 0.1)),
        ConfigError::DerivativeNeedsFilter { region: 1 }
    );
}

#[test]
fn not_positive_pid_settings() {
    let np = |param| ConfigError::NotPositive { param };
    for n in [0.0, -1.0, NAN, -INF] {
        assert_eq!(
            pid_err(|s| s.derivative_filter = n),
            np(Param::DerivativeFilter),
            "N = {n}"
        );
    }
    for tt in [0.0, -0.5, INF, NAN] {
        assert_eq!(
            pid_err(|s| s.anti_windup = AntiWindup::BackCalculation { tracking_time: tt }),
            np(Param::TrackingTime),
            "T_t = {tt}"
        );
    }
}

#[test]
fn bounds_order() {
    let bo = |param| ConfigError::BoundsOrder { param };
    assert_eq!(
        pid_err(|s| {
            s.u_min = 1.0;
            s.u_max = -1.0;
        }),
        bo(Param::UMin)
    );
    assert_eq!(
        mrac_err(|s| {
            s.f_min[1] = 2.0;
            s.f_max[1] = 1.0;
        }),
        bo(Param::FBounds)
    );
    assert_eq!(
        mrac_err(|s| {
            s.k_min = 2.0;
            s.k_max = 1.0;
        }),
        bo(Param::KBounds)
    );
    // Equal bounds are ordered (a fixed parameter), if the initial value sits on them.
    assert!(Mrac::try_new(ref_model(), mrac_spec::<f64>().with_bounds(0.0, 0.0)).is_ok());
}

#[test]
fn not_symmetric_p() {
    assert_eq!(
        mrac_err(|s| s.p[1] = matrix![3.0, 1.0; 1.1, 2.0]),
        ConfigError::NotSymmetric {
            param: Param::P,
            region: 1
        }
    );
}

#[test]
fn not_positive_definite_p() {
    let npd = |region| ConfigError::NotPositiveDefinite {
        param: Param::P,
        region,
    };
    // Eigenvalues 3 and -1.
    assert_eq!(mrac_err(|s| s.p[0] = matrix![1.0, 2.0; 2.0, 1.0]), npd(0));
    // Positive semidefinite only (eigenvalues 0 and 2).
    assert_eq!(mrac_err(|s| s.p[1] = matrix![1.0, 1.0; 1.0, 1.0]), npd(1));
    assert_eq!(mrac_err(|s| s.p[0] = Matrix2::zeros()), npd(0));
    assert_eq!(mrac_err(|s| s.p[0] = -p_m()[0]), npd(0));
}

#[test]
fn non_finite_mrac_settings() {
    let nf = |param, region| ConfigError::NonFinite { param, region };
    assert_eq!(mrac_err(|s| s.p[1][(0, 0)] = NAN), nf(Param::P, Some(1)));
    assert_eq!(mrac_err(|s| s.gamma_f[0] = NAN), nf(Param::GammaF, Some(0)));
    assert_eq!(mrac_err(|s| s.gamma_k[1] = INF), nf(Param::GammaK, Some(1)));
    assert_eq!(mrac_err(|s| s.f0[1][0] = NAN), nf(Param::F0, Some(1)));
    assert_eq!(mrac_err(|s| s.k0[0] = INF), nf(Param::K0, Some(0)));
    assert_eq!(mrac_err(|s| s.f_max[0] = NAN), nf(Param::FBounds, None));
    assert_eq!(mrac_err(|s| s.k_min = NAN), nf(Param::KBounds, None));
    assert_eq!(mrac_err(|s| s.sigma = INF), nf(Param::Sigma, None));
    assert_eq!(mrac_err(|s| s.dead_zone = NAN), nf(Param::DeadZone, None));
}

#[test]
fn negative_mrac_settings() {
    assert_eq!(
        mrac_err(|s| s.sigma = -0.1),
        ConfigError::Negative {
            param: Param::Sigma
        }
    );
    assert_eq!(
        mrac_err(|s| s.dead_zone = -0.1),
        ConfigError::Negative {
            param: Param::DeadZone
        }
    );
}

#[test]
fn initial_outside_bounds() {
    let io = |param, region| ConfigError::InitialOutsideBounds { param, region };
    assert_eq!(mrac_err(|s| s.f0[1][1] = 1000.5), io(Param::F0, 1));
    assert_eq!(mrac_err(|s| s.k0[0] = -2000.0), io(Param::K0, 0));
    // With a shared set only set 0 is used, and checked.
    assert_eq!(
        mrac_err(|s| {
            s.sharing = ParamSharing::Shared;
            s.k0[0] = 1e4;
        }),
        io(Param::K0, 0)
    );
}

#[test]
fn switch_settings() {
    let np = |param| ConfigError::NotPositive { param };
    let neg = |param| ConfigError::Negative { param };
    let paper = |eps, guard| Criterion::Paper {
        eps,
        pinv_zero: true,
        singular_guard: guard,
    };
    for eps in [0.0, -0.01, NAN, INF] {
        assert_eq!(
            switch_err(|s| s.criterion = paper(eps, 1e-12)),
            np(Param::Eps)
        );
    }
    assert_eq!(
        switch_err(|s| s.criterion = paper(0.01, -1e-12)),
        neg(Param::SingularGuard)
    );
    let residual = |eps_u, eps_rel, u_floor| Criterion::Residual {
        eps_u,
        eps_rel,
        u_floor,
    };
    assert_eq!(
        switch_err(|s| s.criterion = residual(Some(0.0), 0.05, 1.0)),
        np(Param::EpsU)
    );
    assert_eq!(
        switch_err(|s| s.criterion = residual(None, -0.05, 1.0)),
        np(Param::EpsRel)
    );
    assert_eq!(
        switch_err(|s| s.criterion = residual(None, 0.05, 0.0)),
        np(Param::UFloor)
    );
    assert_eq!(switch_err(|s| s.t_min = -0.01), neg(Param::TMin));
    assert_eq!(switch_err(|s| s.t_hold = NAN), neg(Param::THold));
    assert_eq!(switch_err(|s| s.t_blend = -1.0), neg(Param::TBlend));
    assert_eq!(switch_err(|s| s.t_max = 0.0), np(Param::TMax));
    assert_eq!(switch_err(|s| s.t_max = NAN), np(Param::TMax));
}

#[test]
fn identifier_settings() {
    let ident = |edit: fn(&mut f64, &mut f64, &mut f64)| {
        let mut c = Criterion::identifier();
        if let Criterion::Identifier {
            eps_id, b_min, b0, ..
        } = &mut c
        {
            edit(eps_id, b_min, b0);
        }
        switch_err(|s| {
            *s = SwitchSpec::identifier();
            s.criterion = c;
        })
    };
    assert_eq!(
        ident(|e, _, _| *e = 0.0),
        ConfigError::NotPositive {
            param: Param::EpsId
        }
    );
    // b_hat(0) must start above its projection floor b_min.
    assert_eq!(
        ident(|_, bmin, b0| *b0 = *bmin),
        ConfigError::OutOfRange { param: Param::B0 }
    );
    assert!(
        Switch::try_new(
            ref_model::<f64>(),
            pid_spec(),
            mrac_spec(),
            SwitchSpec::identifier()
        )
        .is_ok()
    );
}

#[test]
fn incompatible_settings() {
    // Certainty-equivalence gains come from the identifier; with another criterion there are
    // none.
    assert!(matches!(
        switch_err(|s| s.mrac_init = MracInit::CertaintyEquivalence),
        ConfigError::Incompatible { .. }
    ));
}

#[test]
fn switch_forwards_pid_and_mrac_errors() {
    let mut pid = pid_spec::<f64>();
    pid.gains[0].kd[0] = 1.0;
    assert_eq!(
        Switch::try_new(ref_model(), pid, mrac_spec(), SwitchSpec::paper()),
        Err(ConfigError::DerivativeNeedsFilter { region: 0 })
    );
    let mut m = mrac_spec::<f64>();
    m.p[0] = matrix![1.0, 2.0; 2.0, 1.0];
    assert_eq!(
        Switch::try_new(ref_model(), pid_spec(), m, SwitchSpec::paper()),
        Err(ConfigError::NotPositiveDefinite {
            param: Param::P,
            region: 0
        })
    );
}

#[test]
fn bumpless_impossible() {
    let p = Pid::try_new(ref_model::<f64>(), pid_spec()).unwrap();
    let (mut st, mut disc) = p.initial();
    let x = col(-0.5, 0.2);
    p.sample(&mut st, &mut disc, 0.0, 0.0, &x).unwrap();
    let mut gains = pi_gains();
    gains[0].ki = RowVector2::zeros();
    assert_eq!(
        p.bumpless_transfer(gains, &mut st, &disc, &x),
        Err(ConfigError::BumplessImpossible)
    );
}

#[test]
fn errors_display_one_based_regions() {
    // The Display texts count regions from 1 (the CLI's convention); every variant prints
    // something.
    let msg = ConfigError::NotHurwitz { region: 1 }.to_string();
    assert!(msg.contains("region 2"), "{msg}");
    let msg = ConfigError::NonFinite {
        param: Param::Kp,
        region: Some(0),
    }
    .to_string();
    assert!(msg.contains("k_p") && msg.contains("region 1"), "{msg}");
    let msg = StepError::NonFiniteState { index: 1 }.to_string();
    assert!(msg.contains("x2"), "{msg}");
    for e in [
        StepError::NonFiniteReference,
        StepError::StateOutsidePartition,
        StepError::ReferenceOutsidePartition,
        StepError::BadTimeStep,
    ] {
        assert!(!e.to_string().is_empty());
    }
}

// ---- StepError, with the state unchanged ----

/// Runs `ctl` for a few good samples, then checks that each bad call is refused with its error
/// and leaves the state bit-for-bit unchanged, and that the next good sample gives the same
/// output as on a twin controller that never saw the bad calls.
fn refuses_bad_steps<B>(mut ctl: Sampled<f64, 2, B>)
where
    B: Block<f64, 2> + Clone,
    B::Cont: core::fmt::Debug,
    B::Disc: core::fmt::Debug,
{
    for k in 0..20 {
        let x = col(0.2 * (k as f64 * 0.3).sin(), 0.1);
        ctl.step(1.0, &x, 0.01).unwrap();
    }
    let mut twin = ctl.clone();
    let good = col(0.05, -0.1);
    let bad: [(f64, [f64; 2], f64, StepError); 10] = [
        (NAN, [0.0, 0.0], 0.01, StepError::NonFiniteReference),
        (INF, [0.0, 0.0], 0.01, StepError::NonFiniteReference),
        (
            1.0,
            [NAN, 0.0],
            0.01,
            StepError::NonFiniteState { index: 0 },
        ),
        (
            1.0,
            [0.0, INF],
            0.01,
            StepError::NonFiniteState { index: 1 },
        ),
        (
            1.0,
            [-INF, NAN],
            0.01,
            StepError::NonFiniteState { index: 0 },
        ),
        (1.0, [0.0, 0.0], 0.0, StepError::BadTimeStep),
        (1.0, [0.0, 0.0], -0.01, StepError::BadTimeStep),
        (1.0, [0.0, 0.0], NAN, StepError::BadTimeStep),
        (1.0, [0.0, 0.0], INF, StepError::BadTimeStep),
        // dt is checked before the inputs.
        (NAN, [NAN, 0.0], -1.0, StepError::BadTimeStep),
    ];
    for (r, x, dt, err) in bad {
        let before = fingerprint(&ctl);
        assert_eq!(ctl.step(r, &col(x[0], x[1]), dt), Err(err));
        assert_eq!(fingerprint(&ctl), before, "state changed by a refused step");
    }
    let a = ctl.step(1.0, &good, 0.01).unwrap();
    let b = twin.step(1.0, &good, 0.01).unwrap();
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
    assert_eq!(fingerprint(&ctl), fingerprint(&twin));
}

#[test]
fn pid_refuses_bad_steps() {
    refuses_bad_steps(Sampled::new(
        Pid::try_new(ref_model(), pid_spec()).unwrap(),
        Method::Rk4,
    ));
}

#[test]
fn mrac_refuses_bad_steps() {
    refuses_bad_steps(Sampled::new(
        Mrac::try_new(ref_model(), mrac_spec()).unwrap(),
        Method::Euler,
    ));
}

#[test]
fn switch_refuses_bad_steps() {
    for spec in [SwitchSpec::paper(), SwitchSpec::residual()] {
        refuses_bad_steps(Sampled::new(
            Switch::try_new(ref_model(), pid_spec(), mrac_spec(), spec).unwrap(),
            Method::Rk4,
        ));
    }
}

/// Region 1: `x1 <= -1`, region 2: `x1 >= 1`; the strip between is in no region, and so is the
/// reference model's initial state `x_m = 0`.
fn gapped() -> ReferenceModel<f64, 2, 2, 1> {
    let a = Region::whole()
        .with(RowVector2::new(1.0, 0.0), -1.0)
        .unwrap();
    let b = Region::whole()
        .with(RowVector2::new(-1.0, 0.0), -1.0)
        .unwrap();
    let part = Partition::try_new([a, b], 2).unwrap();
    ReferenceModel::try_new(part, am(), bm(), RefRegionSource::PlantState).unwrap()
}

#[test]
fn state_outside_the_partition_is_refused() {
    let mut ctl = Sampled::new(Pid::try_new(gapped(), pid_spec()).unwrap(), Method::Rk4);
    ctl.step(1.0, &col(-2.0, 0.0), 0.01).unwrap();
    let before = fingerprint(&ctl);
    assert_eq!(
        ctl.step(1.0, &col(0.0, 0.0), 0.01),
        Err(StepError::StateOutsidePartition)
    );
    assert_eq!(fingerprint(&ctl), before);
    // Same for the switch and the MRAC.
    let mut ctl = Sampled::new(
        Switch::try_new(gapped(), pid_spec(), mrac_spec(), SwitchSpec::paper()).unwrap(),
        Method::Rk4,
    );
    let before = fingerprint(&ctl);
    assert_eq!(
        ctl.step(1.0, &col(0.5, 0.0), 0.01),
        Err(StepError::StateOutsidePartition)
    );
    assert_eq!(fingerprint(&ctl), before);
    let mut ctl = Sampled::new(Mrac::try_new(gapped(), mrac_spec()).unwrap(), Method::Rk4);
    assert_eq!(
        ctl.step(1.0, &col(-0.5, 0.0), 0.01),
        Err(StepError::StateOutsidePartition)
    );
}

#[test]
fn reference_state_outside_the_partition_is_refused() {
    // With the region picked by x_m, x_m = 0 lies in the gap although x = [2, 0] is covered.
    let by_xm = ReferenceModel::try_new(
        *gapped().partition(),
        am(),
        bm(),
        RefRegionSource::ReferenceState,
    )
    .unwrap();
    let mut ctl = Sampled::new(Mrac::try_new(by_xm, mrac_spec()).unwrap(), Method::Rk4);
    let before = fingerprint(&ctl);
    assert_eq!(
        ctl.step(1.0, &col(2.0, 0.0), 0.01),
        Err(StepError::ReferenceOutsidePartition)
    );
    assert_eq!(fingerprint(&ctl), before);
}

// The compile-time guard over every `ConfigError` variant (an exhaustive match) lives in the
// crate's own unit tests (`src/error.rs`): the enum is `#[non_exhaustive]`, so a match outside
// the crate needs a wildcard arm and could not act as the guard.

/// Every error names its parameter and region as the simulator maps them.
#[test]
fn errors_name_their_parameter_and_region() {
    let rm_err = ReferenceModel::try_new(
        partition(),
        [matrix![0.0, 1.0; 1.0, -1.0], am()[1]],
        bm(),
        RefRegionSource::ReferenceState,
    )
    .unwrap_err();
    assert_eq!((rm_err.param(), rm_err.region()), (Param::RefA, Some(0)));
    let e = SwitchSpec::<f64> {
        t_hold: -1.0,
        ..SwitchSpec::paper()
    }
    .validate()
    .unwrap_err();
    assert_eq!((e.param(), e.region()), (Param::THold, None));
    assert_eq!(e.to_string(), "T_hold must be >= 0");
    let e = Partition::<f64, 2, 2, 1>::threshold(5, 0.1).unwrap_err();
    assert_eq!((e.param(), e.region()), (Param::Threshold, None));
    let e = Partition::<f64, 2, 2, 1>::threshold(0, f64::NAN).unwrap_err();
    assert_eq!(e.to_string(), "threshold is not finite");
}

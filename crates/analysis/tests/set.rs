//! Set-level behaviour: errors for bad input, the propagation of unbounded / undefined constants,
//! the tracking bound (27), the projection constant (31), and property tests of the bound
//! constants on random stable systems.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use approx::assert_relative_eq;
use nalgebra::{DMatrix, dmatrix, dvector};
use proptest::prelude::*;
use pwlctl_analysis::{
    AnalysisError, AnalysisOptions, Constant, Convention, ProjectionBox, ProjectionWeights,
    RegionInput, SupOptions, TrackingBoundInput, Warning, analyze_regions, check_spd, expm,
    lyapunov_bound, projection_constant, solve_lyapunov, spectral_bound, spectral_norm,
    tracking_error_bound,
};

fn region(am: DMatrix<f64>) -> RegionInput {
    RegionInput {
        am,
        bm: dvector![0.0, 2.0],
        pm: dmatrix![3.0, 1.0; 1.0, 1.0],
        a: dmatrix![0.0, 1.0; -2.0, -1.0],
        b: dvector![0.0, 8.0],
        kp: dmatrix![20.0, 1.0],
        ki: dmatrix![10.0, 1.0],
    }
}

fn am1() -> DMatrix<f64> {
    dmatrix![0.0, 1.0; -10.0, -5.0]
}

#[test]
fn bad_input_is_a_named_error() {
    let opts = AnalysisOptions::default();
    assert!(matches!(
        analyze_regions(&[], &opts),
        Err(AnalysisError::NoRegions)
    ));

    let mut bad = region(am1());
    bad.am = DMatrix::zeros(2, 3);
    let e = analyze_regions(&[region(am1()), bad], &opts).unwrap_err();
    assert!(matches!(
        &e,
        AnalysisError::Region { index: 2, error } if matches!(**error, AnalysisError::NotSquare { name: "A_m", .. })
    ));
    assert_eq!(e.to_string(), "region 2: A_m must be square, got 2x3");

    let mut bad = region(am1());
    bad.b[1] = f64::NAN;
    let e = analyze_regions(&[bad], &opts).unwrap_err();
    assert!(
        e.to_string()
            .contains("region 1: b has a non-finite entry NaN at row 2")
    );

    let mut bad = region(am1());
    bad.kp = dmatrix![1.0, 2.0, 3.0];
    let e = analyze_regions(&[bad], &opts).unwrap_err();
    assert_eq!(e.to_string(), "region 1: kp has shape 1x3, expected 1x2");

    let mut bad = region(am1());
    bad.b = dvector![0.0, 0.0];
    let e = analyze_regions(&[bad], &opts).unwrap_err();
    assert!(e.to_string().contains("b is zero"));

    let three = RegionInput {
        am: -DMatrix::identity(3, 3),
        bm: dvector![0.0, 0.0, 1.0],
        pm: DMatrix::identity(3, 3),
        a: DMatrix::zeros(3, 3),
        b: dvector![0.0, 0.0, 1.0],
        kp: DMatrix::zeros(1, 3),
        ki: DMatrix::zeros(1, 3),
    };
    let e = analyze_regions(&[region(am1()), three], &opts).unwrap_err();
    assert!(matches!(
        e,
        AnalysisError::DimensionMismatch {
            index: 2,
            n: 3,
            expected: 2
        }
    ));

    let bad_opts = AnalysisOptions {
        kappas: vec![1.0, -0.5],
        ..AnalysisOptions::default()
    };
    let e = analyze_regions(&[region(am1())], &bad_opts).unwrap_err();
    assert_eq!(e.to_string(), "kappa = -0.5: must be finite and > 0");

    let bad_q = AnalysisOptions {
        q: Some(DMatrix::identity(3, 3)),
        ..AnalysisOptions::default()
    };
    let e = analyze_regions(&[region(am1())], &bad_q).unwrap_err();
    assert_eq!(e.to_string(), "region 1: Q has shape 3x3, expected 2x2");

    let bad_sup = AnalysisOptions {
        sup: SupOptions {
            rel_tol: f64::NAN,
            ..SupOptions::default()
        },
        ..AnalysisOptions::default()
    };
    assert!(analyze_regions(&[region(am1())], &bad_sup).is_err());
}

#[test]
fn single_region_has_zero_dwell_time() {
    // Delta A_m = 0 with one region: ln(1 + mu * 0) = 0.
    let an = analyze_regions(&[region(am1())], &AnalysisOptions::default()).unwrap();
    assert_relative_eq!(an.delta_am, 0.0);
    for d in &an.bounds.spectral.dwell_time {
        assert_relative_eq!(d.t_d.value().unwrap(), 0.0);
    }
}

#[test]
fn defective_reference_model_makes_mu_unbounded() {
    // A_m2 = [[-1, 1], [0, -1]] is a Jordan block: no finite spectral a; the Lyapunov
    // convention still works with a P that makes the implied Q positive definite (P = I gives
    // Q = [[2, -1], [-1, 2]] > 0).
    let mut r2 = region(dmatrix![-1.0, 1.0; 0.0, -1.0]);
    r2.pm = DMatrix::identity(2, 2);
    let an = analyze_regions(&[region(am1()), r2], &AnalysisOptions::default()).unwrap();
    assert_eq!(an.regions[1].bounds.spectral.a, Constant::Unbounded);
    assert!(
        an.regions[1]
            .warnings
            .contains(&Warning::SpectralUnbounded { region: 2 })
    );
    let s = &an.bounds.spectral;
    assert_eq!(s.a_m, Constant::Unbounded);
    assert_eq!(s.mu, Constant::Unbounded);
    assert!(s.dwell_time.iter().all(|d| d.t_d == Constant::Unbounded));
    assert!(matches!(an.bounds.lyapunov.mu, Constant::Finite(_)));
    let v = serde_json::to_value(&an).unwrap();
    assert_eq!(v["regions"][1]["bounds"]["spectral"]["a"], "unbounded");
    assert_eq!(v["bounds"]["spectral"]["dwell_time"][0]["t_d"], "unbounded");
    // tracking_input refuses an unbounded mu.
    let e = an
        .tracking_input(Convention::Spectral, 1.0, 1.0, 1.0, 1.0, 1.0)
        .unwrap_err();
    assert!(matches!(
        e,
        AnalysisError::NotAvailable {
            state: "unbounded",
            ..
        }
    ));
}

#[test]
fn unstable_reference_model_makes_lemma_inapplicable() {
    // A_m2 = diag(0.5, -1) is not Hurwitz: lambda_2 = -0.5 < 0, so mu is undefined.
    let mut r2 = region(dmatrix![0.5, 0.0; 0.0, -1.0]);
    r2.pm = DMatrix::identity(2, 2);
    let an = analyze_regions(&[region(am1()), r2], &AnalysisOptions::default()).unwrap();
    assert!(!an.regions[1].am_hurwitz);
    assert!(
        an.regions[1]
            .warnings
            .contains(&Warning::AmNotHurwitz { region: 2 })
    );
    // The implied Q = diag(-1, 2) is indefinite: no Lyapunov constants either.
    assert!(!an.regions[1].q_implied_pd);
    assert_eq!(an.regions[1].bounds.lyapunov.a, Constant::Undefined);
    assert_eq!(an.bounds.spectral.mu, Constant::Undefined);
    assert_eq!(an.bounds.lyapunov.mu, Constant::Undefined);
    assert_eq!(an.warnings.len(), 2);
    let v = serde_json::to_value(&an).unwrap();
    assert!(v["bounds"]["spectral"]["mu"].is_null());
    assert_eq!(v["warnings"][0]["kind"], "lemma_not_applicable");
}

#[test]
fn negative_k0_is_flagged() {
    // b = [0, -8], b_m = [0, 2]: K_0 = -2/8 = -0.25.
    let mut r = region(am1());
    r.b = dvector![0.0, -8.0];
    let an = analyze_regions(&[r], &AnalysisOptions::default()).unwrap();
    let m = &an.regions[0].matching;
    assert_relative_eq!(m.k0, -0.25);
    assert!(!m.k0_positive);
    assert!(
        an.regions[0]
            .warnings
            .iter()
            .any(|w| matches!(w, Warning::K0NonPositive { region: 1, .. }))
    );
}

#[test]
fn tracking_bound_by_hand() {
    // mu Delta = 2 * 0.5 = 1; g = max{1 * (1 + 1) * (1 + 1)/1, 3} = 4; f = 1 * 4 = 4;
    // bound = 4 * 10/5 + 4/0.5 + 4 = 20; T_d = 1 * 2 * ln 2 ~ 1.386 <= T_0 = 5.
    let inp = TrackingBoundInput {
        alpha: 1.0,
        beta: 0.5,
        mu: 2.0,
        delta_am: 0.5,
        c: 1.0,
        v0: 3.0,
        horizon: 10.0,
        min_dwell: 5.0,
        kappa: 1.0,
    };
    let t = tracking_error_bound(&inp).unwrap();
    assert_relative_eq!(t.g, 4.0);
    assert_relative_eq!(t.f, 4.0);
    assert_relative_eq!(t.bound, 20.0, max_relative = 1e-15);
    assert_relative_eq!(t.t_d, 2.0 * 2.0_f64.ln(), max_relative = 1e-15);
    assert!(t.dwell_condition_met);
    // V(t0) dominating: g = V0 = 10.
    let t = tracking_error_bound(&TrackingBoundInput { v0: 10.0, ..inp }).unwrap();
    assert_relative_eq!(t.g, 10.0);
    let e = tracking_error_bound(&TrackingBoundInput {
        min_dwell: 0.0,
        ..inp
    })
    .unwrap_err();
    assert_eq!(e.to_string(), "min_dwell = 0: must be finite and > 0");
}

#[test]
fn projection_constant_by_hand() {
    // Box [-1000, 1000] (the presets), F_0 = (55, -0.625), K_0 = 0.25, R = 1 (P_F = P_K = 1):
    //   max((55 + 1000)^2, (55 - 1000)^2) = 1055^2 = 1113025
    //   max((-0.625 + 1000)^2, (-0.625 - 1000)^2) = 1000.625^2 = 1001250.390625
    //   max((0.25 + 1000)^2, (0.25 - 1000)^2) = 1000.25^2 = 1000500.0625
    //   c_1 = 3114775.453125.
    let w = ProjectionWeights::from_gains(1.0, 1.0).unwrap();
    let b1 = ProjectionBox {
        f0: dmatrix![55.0, -0.625],
        k0: 0.25,
        f_lo: dmatrix![-1000.0, -1000.0],
        f_hi: dmatrix![1000.0, 1000.0],
        k_lo: -1000.0,
        k_hi: 1000.0,
        weights: w,
    };
    let mut b2 = b1.clone();
    b2.f0 = dmatrix![0.0, 0.0];
    let c = projection_constant(&[b1.clone(), b2]).unwrap();
    assert_relative_eq!(c.c, 3_114_775.453_125, max_relative = 1e-15);
    assert_relative_eq!(
        c.per_region[1],
        2e6 + 1000.25_f64.powi(2),
        max_relative = 1e-15
    );
    assert!(c.nominal_inside.iter().all(|&b| b));
    // Lyapunov-consistent weights 1/(R K_0) = 4 scale c by 4.
    let mut b4 = b1.clone();
    b4.weights = ProjectionWeights::lyapunov_consistent(1.0, 1.0, 0.25).unwrap();
    assert_relative_eq!(
        projection_constant(&[b4]).unwrap().c,
        4.0 * 3_114_775.453_125,
        max_relative = 1e-15
    );
    assert!(ProjectionWeights::lyapunov_consistent(1.0, 1.0, -0.25).is_err());
    let mut bad = b1;
    bad.k_hi = -2000.0;
    let e = projection_constant(&[bad]).unwrap_err();
    assert!(e.to_string().starts_with("region 1: K upper bound"));
}

#[test]
fn constant_serde() {
    let v = serde_json::to_value([
        Constant::Finite(1.5),
        Constant::Unbounded,
        Constant::Undefined,
    ])
    .unwrap();
    assert_eq!(v, serde_json::json!([1.5, "unbounded", null]));
    let back: Vec<Constant> = serde_json::from_value(v).unwrap();
    assert_eq!(back[1], Constant::Unbounded);
    assert_eq!(back[2], Constant::Undefined);
    assert!(serde_json::from_str::<Constant>("\"infinite\"").is_err());
}

/// A random `n x n` matrix shifted so that its spectral abscissa is `-margin`.
fn stable_matrix() -> impl Strategy<Value = DMatrix<f64>> {
    (1usize..=4, 0.1f64..2.0).prop_flat_map(|(n, margin)| {
        proptest::collection::vec(-3.0f64..3.0, n * n).prop_map(move |v| {
            let m = DMatrix::from_vec(n, n, v);
            let ev = pwlctl_analysis::eigenvalues(&m).unwrap();
            let abscissa = ev.iter().map(|z| z[0]).fold(f64::NEG_INFINITY, f64::max);
            m - DMatrix::identity(n, n) * (abscissa + margin)
        })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Both conventions give valid bounds `||exp(A t)|| <= a e^{-lambda t}` on a grid, the
    /// spectral rate is the best one, and the spectral bracket is ordered.
    #[test]
    fn bounds_hold_on_random_stable_systems(a in stable_matrix()) {
        let n = a.nrows();
        let s = spectral_bound(&a, &SupOptions::default()).unwrap();
        let sol = solve_lyapunov(&a, &DMatrix::identity(n, n)).unwrap();
        let p = check_spd(&sol.p, 1e-9, 1e-12).unwrap();
        let q = check_spd(&DMatrix::identity(n, n), 1e-9, 1e-12).unwrap();
        let l = lyapunov_bound(&p, &q);
        let (Constant::Finite(al), Constant::Finite(ll)) = (l.a, l.lambda) else {
            return Err(TestCaseError::fail("lyapunov constants undefined"));
        };
        prop_assert!(s.lambda >= ll * (1.0 - 1e-9));
        if let Constant::Finite(asp) = s.a {
            prop_assert!(s.converged);
            prop_assert!(s.a_lower.unwrap() <= asp);
            for k in 0..300 {
                let t = k as f64 * 0.05;
                let phi = spectral_norm(&expm(&(&a * t)).unwrap()).unwrap();
                prop_assert!(phi <= asp * (-s.lambda * t).exp() * (1.0 + 1e-9));
                prop_assert!(phi <= al * (-ll * t).exp() * (1.0 + 1e-9));
            }
        }
    }
}

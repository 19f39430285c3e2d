//! The paper's own numbers (eqs. (47), (49), (50) and the `eq43` plant reading of
//! `docs/specs/presets.md`), checked against closed forms derived by hand in the comments.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use approx::assert_relative_eq;
use nalgebra::{DMatrix, dmatrix, dvector};
use pwlctl_analysis::{
    AnalysisOptions, Constant, DominantKind, RegionInput, analyze_regions, dwell_time,
};

/// Hand-derivable quantities (eigenvalues, implied Q, Lyapunov constants) are compared at this
/// relative tolerance.
const EXACT: f64 = 1e-12;
/// The spectral `a` is a supremum computed to `rel_tol = 1e-9`; compared at this tolerance.
const SUP: f64 = 1e-8;

fn paper_regions() -> [RegionInput; 2] {
    // Eq. (47) reference models, eq. (50) P matrices, eq. (49) PI gains, eq43 plant reading.
    [
        RegionInput {
            am: dmatrix![0.0, 1.0; -10.0, -5.0],
            bm: dvector![0.0, 2.0],
            pm: dmatrix![3.0, 1.0; 1.0, 1.0],
            a: dmatrix![0.0, 1.0; -450.0, -3.654491662654333e-5],
            b: dvector![0.0, 8.0],
            kp: dmatrix![20.0, 1.0],
            ki: dmatrix![10.0, 1.0],
        },
        RegionInput {
            am: dmatrix![0.0, 1.0; -5.0, -5.0],
            bm: dvector![0.0, 2.0],
            pm: dmatrix![3.0, 1.0; 1.0, 2.0],
            a: dmatrix![0.0, 1.0; -444.0, -3.558740789397014e-5],
            b: dvector![0.0, 8.0],
            kp: dmatrix![15.0, 3.0],
            ki: dmatrix![2.0, 2.0],
        },
    ]
}

#[test]
fn reference_model_spectra() {
    let an = analyze_regions(&paper_regions(), &AnalysisOptions::default()).unwrap();
    // A_m1: s^2 + 5 s + 10 = 0, s = -5/2 -+ i sqrt(15)/2.
    let e1 = &an.regions[0].am_eigenvalues;
    assert_relative_eq!(e1[0][0], -2.5, max_relative = EXACT);
    assert_relative_eq!(e1[0][1], -(15.0_f64.sqrt()) / 2.0, max_relative = EXACT);
    assert_relative_eq!(e1[1][1], 15.0_f64.sqrt() / 2.0, max_relative = EXACT);
    // A_m2: s^2 + 5 s + 5 = 0, s = (-5 -+ sqrt(5))/2.
    let e2 = &an.regions[1].am_eigenvalues;
    assert_relative_eq!(
        e2[0][0],
        (-5.0 - 5.0_f64.sqrt()) / 2.0,
        max_relative = EXACT
    );
    assert_relative_eq!(
        e2[1][0],
        (-5.0 + 5.0_f64.sqrt()) / 2.0,
        max_relative = EXACT
    );
    assert!(an.regions.iter().all(|r| r.am_hurwitz));
    // Plant eq43 region 1: s^2 + 3.65e-5 s + 450, lightly damped: real part -a22/2.
    let p1 = &an.regions[0].plant_eigenvalues;
    assert_relative_eq!(p1[0][0], -3.654491662654333e-5 / 2.0, max_relative = 1e-9);
    // The PI stage (49) with the region frozen is stable on its minimal state (x, ki z, x_m);
    // the 3n x 3n matrix has n - 1 = 1 structural zero from the component of z in ker ki.
    assert!(an.regions.iter().all(|r| r.pi_closed_loop_hurwitz));
    // PI closed loop: block triangular, so it contains the spectrum of A_m.
    let pi = &an.regions[0].pi_closed_loop_eigenvalues;
    assert_eq!(pi.len(), 6);
    assert!(
        pi.iter()
            .any(|z| (z[0] + 2.5).abs() < 1e-9 && (z[1] - 15.0_f64.sqrt() / 2.0).abs() < 1e-9)
    );
}

#[test]
fn paper_p_do_not_solve_eq3_with_identity_but_imply_pd_q() {
    let an = analyze_regions(&paper_regions(), &AnalysisOptions::default()).unwrap();
    // Region 1: A^T = [[0, -10], [1, -5]], P = [[3, 1], [1, 1]]:
    //   A^T P = [[-10, -10], [3 - 5, 1 - 5]] = [[-10, -10], [-2, -4]], P A = (A^T P)^T,
    //   A^T P + P A = [[-20, -12], [-12, -8]]  =>  Q1 = [[20, 12], [12, 8]] != I.
    //   det Q1 = 160 - 144 = 16 > 0, trace 28 > 0: positive definite, eigenvalues 14 -+ 6 sqrt(5).
    // Region 2: A^T = [[0, -5], [1, -5]], P = [[3, 1], [1, 2]]:
    //   A^T P = [[-5, -10], [-2, -9]], A^T P + P A = [[-10, -12], [-12, -18]]
    //   =>  Q2 = [[10, 12], [12, 18]], det 180 - 144 = 36 > 0: PD, eigenvalues 14 -+ 4 sqrt(10).
    let r1 = &an.regions[0];
    let r2 = &an.regions[1];
    assert_relative_eq!(
        r1.q_implied,
        dmatrix![20.0, 12.0; 12.0, 8.0],
        epsilon = EXACT
    );
    assert_relative_eq!(
        r2.q_implied,
        dmatrix![10.0, 12.0; 12.0, 18.0],
        epsilon = EXACT
    );
    assert!(r1.q_implied_pd && r2.q_implied_pd);
    assert!(r1.p_positive_definite && r2.p_positive_definite);
    let s5 = 5.0_f64.sqrt();
    let s10 = 10.0_f64.sqrt();
    assert_relative_eq!(
        r1.q_implied_eigenvalues[0],
        14.0 - 6.0 * s5,
        max_relative = 1e-10
    );
    assert_relative_eq!(
        r2.q_implied_eigenvalues[0],
        14.0 - 4.0 * s10,
        max_relative = 1e-10
    );
    // ... so the given P_m are not the solution of (3) with Q = I: residual of order 1.
    assert!(r1.p_residual_for_q > 0.1 && r2.p_residual_for_q > 0.1);
    // The solution with Q = I, for A = [[0, 1], [-a0, -a1]], P = [[p1, p2], [p2, p3]]:
    //   (1,1): -2 a0 p2 = -1, (2,2): 2 p2 - 2 a1 p3 = -1, (1,2): p1 - a1 p2 - a0 p3 = 0.
    //   a0 = 10, a1 = 5: p2 = 1/20, p3 = 1.1/10 = 0.11, p1 = 0.25 + 1.1 = 1.35.
    //   a0 = 5,  a1 = 5: p2 = 1/10, p3 = 1.2/10 = 0.12, p1 = 0.5 + 0.6 = 1.1.
    let p1 = r1.p_for_q.as_ref().unwrap();
    let p2 = r2.p_for_q.as_ref().unwrap();
    assert_relative_eq!(*p1, dmatrix![1.35, 0.05; 0.05, 0.11], epsilon = 1e-14);
    assert_relative_eq!(*p2, dmatrix![1.1, 0.1; 0.1, 0.12], epsilon = 1e-14);
    assert!(r1.lyapunov_residual.unwrap() < 1e-14 && r2.lyapunov_residual.unwrap() < 1e-14);
}

#[test]
fn matching_conditions_eq43() {
    // Companion form: F_0 = ((Am21 - a21)/b2, (Am22 - a22)/b2), K_0 = bm2 / b2.
    //   Region 1: ((-10 + 450)/8, (-5 + 3.654e-5)/8) = (55, ...), K_0 = 2/8.
    //   Region 2: ((-5 + 444)/8, (-5 + 3.559e-5)/8) = (54.875, ...), K_0 = 2/8.
    let an = analyze_regions(&paper_regions(), &AnalysisOptions::default()).unwrap();
    let m1 = &an.regions[0].matching;
    let m2 = &an.regions[1].matching;
    assert_relative_eq!(m1.f0[(0, 0)], 55.0, max_relative = EXACT);
    assert_relative_eq!(
        m1.f0[(0, 1)],
        (-5.0 + 3.654491662654333e-5) / 8.0,
        max_relative = EXACT
    );
    assert_relative_eq!(m2.f0[(0, 0)], 439.0 / 8.0, max_relative = EXACT);
    assert_relative_eq!(m1.k0, 0.25, max_relative = EXACT);
    assert!(m1.exact && m2.exact && m1.k0_positive && m2.k0_positive);
}

#[test]
fn bound_constants_both_conventions() {
    let an = analyze_regions(&paper_regions(), &AnalysisOptions::default()).unwrap();
    let s2 = 2.0_f64.sqrt();
    let s5 = 5.0_f64.sqrt();
    let s10 = 10.0_f64.sqrt();

    // lyapunov: eig P1 = 2 -+ sqrt 2, eig P2 = (5 -+ sqrt 5)/2.
    //   a1 = sqrt((2 + s2)/(2 - s2)) = (2 + s2)/s2 = 1 + s2,
    //   a2 = sqrt((5 + s5)/(5 - s5)) = (5 + s5)/(2 s5) = (1 + s5)/2,
    //   lambda1 = (14 - 6 s5) / (2 (2 + s2)), lambda2 = (14 - 4 s10) / (5 + s5).
    let l1 = &an.regions[0].bounds.lyapunov;
    let l2 = &an.regions[1].bounds.lyapunov;
    let lam1 = (14.0 - 6.0 * s5) / (2.0 * (2.0 + s2));
    let lam2 = (14.0 - 4.0 * s10) / (5.0 + s5);
    assert_relative_eq!(l1.a.value().unwrap(), 1.0 + s2, max_relative = 1e-10);
    assert_relative_eq!(
        l2.a.value().unwrap(),
        (1.0 + s5) / 2.0,
        max_relative = 1e-10
    );
    assert_relative_eq!(l1.lambda.value().unwrap(), lam1, max_relative = 1e-9);
    assert_relative_eq!(l2.lambda.value().unwrap(), lam2, max_relative = 1e-9);

    // spectral, region 1: B = A_m1 + 2.5 I satisfies B^2 = -w^2 I with w^2 = 15/4, so
    //   exp(B t) = cos(w t) I + sin(w t) M, M = B / w, M^2 = -I, det M = 1.
    //   ||cos I + sin M||_F^2 = 2 cos^2 + sin^2 ||M||_F^2 (tr M = 0) and sigma_max sigma_min = 1,
    //   so sigma_max grows with the Frobenius norm and peaks at sin^2 = 1: a1 = ||B||_2 / w.
    //   B^T B = [[106.25, 27.5], [27.5, 7.25]] (trace 113.5, det 14.0625 = det(B)^2), so
    //   lambda_max = (113.5 + sqrt(113.5^2 - 4 * 14.0625)) / 2 = (113.5 + sqrt(12826)) / 2 and
    //   a1^2 = lambda_max / 3.75 = (113.5 + sqrt(12826)) / 7.5 (a1 ~ 5.4985).
    let sp1 = &an.regions[0].bounds.spectral;
    assert_relative_eq!(sp1.lambda, 2.5, max_relative = EXACT);
    let a1_sq = (113.5 + 12826.0_f64.sqrt()) / 7.5;
    assert_relative_eq!(sp1.a.value().unwrap(), a1_sq.sqrt(), max_relative = SUP);
    assert_eq!(sp1.dominant, DominantKind::Periodic);
    // spectral, region 2: two real eigenvalues, exp(B t) = Pi + s (I - Pi), s = e^{-sqrt5 t};
    //   an affine function of s has its largest norm at an end of [0, 1]: a2 = ||Pi|| (the limit
    //   t -> oo; ||I|| = 1 <= ||Pi||). Pi = v w^T / (w^T v) with v = (1, mu), w = (mu + 5, 1),
    //   mu = (-5 + s5)/2: ||v||^2 ||w||^2 = ((17 - 5 s5)/2) ((17 + 5 s5)/2) = 41, w^T v = s5,
    //   so a2 = sqrt(41 / 5).
    let sp2 = &an.regions[1].bounds.spectral;
    assert_relative_eq!(sp2.lambda, (5.0 - s5) / 2.0, max_relative = EXACT);
    assert_relative_eq!(
        sp2.a.value().unwrap(),
        (41.0_f64 / 5.0).sqrt(),
        max_relative = SUP
    );
    assert!(sp1.converged && sp2.converged);
    // The bracket is ordered and the constant is an upper bound.
    assert!(sp2.a_lower.unwrap() <= sp2.a.value().unwrap());

    // Set: alpha = (5 + s5)/2, beta = 2 - s2, Delta A_m = ||[[0, 0], [-5, 0]]||_2 = 5,
    // max ||P||_2 = alpha.
    let alpha = (5.0 + s5) / 2.0;
    let beta = 2.0 - s2;
    assert_relative_eq!(an.alpha, alpha, max_relative = EXACT);
    assert_relative_eq!(an.beta, beta, max_relative = EXACT);
    assert_relative_eq!(an.delta_am, 5.0, max_relative = EXACT);
    assert_relative_eq!(an.p_norm_max, alpha, max_relative = EXACT);

    // mu = a_m^2 / (lambda_m beta) max ||P||, T_d = alpha (1 + kappa) ln(1 + 5 mu).
    let mu_l = (1.0 + s2).powi(2) / (lam1 * beta) * alpha;
    let mu_s = a1_sq / ((5.0 - s5) / 2.0 * beta) * alpha;
    let lb = &an.bounds.lyapunov;
    let sb = &an.bounds.spectral;
    assert_relative_eq!(lb.mu.value().unwrap(), mu_l, max_relative = 1e-9);
    assert_relative_eq!(sb.mu.value().unwrap(), mu_s, max_relative = SUP);
    let kappas: Vec<f64> = lb.dwell_time.iter().map(|d| d.kappa).collect();
    assert_eq!(kappas.len(), 5);
    for (d, &k) in lb.dwell_time.iter().zip(&[0.1, 0.5, 1.0, 2.0, 5.0]) {
        let td = alpha * (1.0 + k) * (5.0 * mu_l).ln_1p();
        assert_relative_eq!(d.t_d.value().unwrap(), td, max_relative = 1e-9);
    }
    // kappa = 1: ~55.4 s (lyapunov) and ~47.2 s (spectral): longer than the 20 s between the
    // reference steps of Case 1, as docs/specs/presets.md's "known problems" says.
    let td_l = lb.dwell_time[2].t_d.value().unwrap();
    let td_s = sb.dwell_time[2].t_d.value().unwrap();
    assert!(td_l > 50.0 && td_l < 60.0, "{td_l}");
    assert!(td_s > 40.0 && td_s < 50.0, "{td_s}");
    assert_relative_eq!(
        dwell_time(alpha, Constant::Finite(mu_s), 5.0, 1.0)
            .value()
            .unwrap(),
        td_s,
        max_relative = SUP
    );
}

#[test]
fn json_field_names() {
    let an = analyze_regions(&paper_regions(), &AnalysisOptions::default()).unwrap();
    let v = serde_json::to_value(&an).unwrap();
    let r = &v["regions"][0];
    for key in [
        "index",
        "am_eigenvalues",
        "am_hurwitz",
        "plant_eigenvalues",
        "pi_closed_loop_eigenvalues",
        "p_eigenvalues",
        "p_positive_definite",
        "q_implied",
        "q_implied_pd",
        "p_for_q",
        "lyapunov_residual",
        "matching",
        "bounds",
    ] {
        assert!(r.get(key).is_some(), "region key {key}");
    }
    assert_eq!(r["index"], 1);
    for key in ["f0", "k0", "residual"] {
        assert!(r["matching"].get(key).is_some(), "matching key {key}");
    }
    for conv in ["spectral", "lyapunov"] {
        for key in ["a", "lambda"] {
            assert!(r["bounds"][conv][key].is_number(), "{conv}.{key}");
        }
        for key in ["a_m", "lambda_m", "mu"] {
            assert!(v["bounds"][conv][key].is_number(), "set {conv}.{key}");
        }
        let d = &v["bounds"][conv]["dwell_time"][2];
        assert_eq!(d["kappa"], 1.0);
        assert!(d["t_d"].is_number());
    }
    for key in ["alpha", "beta", "delta_am"] {
        assert!(v[key].is_number(), "set key {key}");
    }
    // Matrices are arrays of rows; eigenvalues are [re, im] pairs.
    assert_eq!(
        r["q_implied"],
        serde_json::json!([[20.0, 12.0], [12.0, 8.0]])
    );
    assert_eq!(r["am_eigenvalues"][0].as_array().unwrap().len(), 2);
    // Round trip.
    let back: pwlctl_analysis::Analysis = serde_json::from_value(v).unwrap();
    // (serde_json writes shortest round-trip decimals, so the values come back exactly.)
    assert_relative_eq!(
        back.regions[1].q_implied,
        an.regions[1].q_implied,
        epsilon = 0.0
    );
    let input: RegionInput =
        serde_json::from_value(serde_json::to_value(&paper_regions()[0]).unwrap()).unwrap();
    let expected = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -10.0, -5.0]);
    assert_relative_eq!(input.am, expected, epsilon = 0.0);
}

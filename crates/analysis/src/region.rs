//! Analysis of one region: spectra, the Lyapunov pair (3), the matching conditions (8) and the
//! exponential bound constants of Lemma 4.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::constant::{rows, vector};
use crate::expbound::{LyapunovBound, SpectralBound, SupOptions, lyapunov_bound, spectral_bound};
use crate::linalg::{
    check_shape, check_square, check_vector, eig_complex, hurwitz_from, sorted_pairs,
};
use crate::lyapunov::{check_spd, implied_q, lyapunov_residual, solve_lyapunov};
use crate::matching::{
    Matching, matching_conditions, pi_closed_loop_matrix, pi_closed_loop_reduced_matrix,
};
use crate::{AnalysisError, Warning};

/// The data of one region `i` (all matrices finite; `n` is the state dimension).
///
/// Units: with time in seconds, `A_mi` and `A_i` are in 1/s; `b_i`, `b_mi` and the gains carry
/// whatever units `u`, `r` and `x` have in the scenario (the analysis is unit-agnostic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegionInput {
    /// Reference model `A_mi` (`n x n`), eq. (2).
    #[serde(with = "rows")]
    pub am: DMatrix<f64>,
    /// Reference input vector `b_mi` (`n`), eq. (2).
    #[serde(with = "vector")]
    pub bm: DVector<f64>,
    /// Lyapunov matrix `P_mi` (`n x n`) used by the adaptive laws (11), eq. (3).
    #[serde(with = "rows")]
    pub pm: DMatrix<f64>,
    /// Plant matrix `A_i` (`n x n`), eq. (1).
    #[serde(with = "rows")]
    pub a: DMatrix<f64>,
    /// Plant input vector `b_i` (`n`), eq. (1).
    #[serde(with = "vector")]
    pub b: DVector<f64>,
    /// Proportional gain row `k_p^i` (`1 x n`), eq. (48).
    #[serde(with = "rows")]
    pub kp: DMatrix<f64>,
    /// Integral gain row `k_i^i` (`1 x n`), eq. (48).
    #[serde(with = "rows")]
    pub ki: DMatrix<f64>,
}

/// Settings of the analysis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AnalysisOptions {
    /// The `Q` for which the Lyapunov equation (3) is solved (`p_for_q`); `None` means the
    /// identity, as in the paper's proof of Theorem 10 ("we consider the case `Q_mi = I_n`").
    #[serde(with = "rows::option")]
    pub q: Option<DMatrix<f64>>,
    /// The values of `kappa > 0` at which the dwell time (26) is tabulated.
    pub kappas: Vec<f64>,
    /// `P` counts as symmetric when `||P - P^T||_F <= symmetry_tol ||P||_F` (default `1e-9`, the
    /// tolerance `pwlctl-core` uses).
    pub symmetry_tol: f64,
    /// A symmetric matrix counts as positive definite when
    /// `lambda_min > pd_margin * lambda_max > 0` (default `1e-12`).
    pub pd_margin: f64,
    /// The matching conditions count as exact when both residuals are below `matching_tol`
    /// times the norm of their right-hand side (at least 1); default `1e-9`.
    pub matching_tol: f64,
    /// Settings of the supremum behind the `spectral` constant `a`.
    pub sup: SupOptions,
}

impl Default for AnalysisOptions {
    fn default() -> Self {
        Self {
            q: None,
            kappas: vec![0.1, 0.5, 1.0, 2.0, 5.0],
            symmetry_tol: 1e-9,
            pd_margin: 1e-12,
            matching_tol: 1e-9,
            sup: SupOptions::default(),
        }
    }
}

impl AnalysisOptions {
    /// Checks that every `kappa` is finite and `> 0` and every tolerance in `[0, 1)`.
    ///
    /// # Errors
    ///
    /// [`AnalysisError::InvalidParameter`] naming the setting.
    pub fn validate(&self) -> Result<(), AnalysisError> {
        for &k in &self.kappas {
            if !(k.is_finite() && k > 0.0) {
                return Err(AnalysisError::InvalidParameter {
                    name: "kappa",
                    value: k,
                    reason: "must be finite and > 0",
                });
            }
        }
        for (name, v) in [
            ("symmetry_tol", self.symmetry_tol),
            ("pd_margin", self.pd_margin),
            ("matching_tol", self.matching_tol),
        ] {
            if !(0.0..1.0).contains(&v) {
                return Err(AnalysisError::InvalidParameter {
                    name,
                    value: v,
                    reason: "must lie in [0, 1)",
                });
            }
        }
        if let Some(q) = &self.q {
            check_square("Q", q)?;
        }
        self.sup.validate()
    }
}

/// The exponential bound constants of one region under both conventions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegionBounds {
    /// `lambda = -max Re eig(A_mi)`, `a` the supremum.
    pub spectral: SpectralBound,
    /// From `P_mi` and the `Q` it implies.
    pub lyapunov: LyapunovBound,
}

/// The analysis of one region.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegionAnalysis {
    /// Region index, from 1.
    pub index: usize,
    /// Eigenvalues of `A_mi` as `[re, im]`, sorted by real then imaginary part.
    pub am_eigenvalues: Vec<[f64; 2]>,
    /// Whether `A_mi` is Hurwitz (the paper assumes it is, below eq. (2)).
    pub am_hurwitz: bool,
    /// Eigenvalues of the plant `A_i`.
    pub plant_eigenvalues: Vec<[f64; 2]>,
    /// Eigenvalues of the `3n x 3n` PI-stage closed loop with the region frozen, on the state
    /// `(x, z, x_m)`; they include `n - 1` structural zeros when `ki != 0` (see [`crate::matching`]).
    pub pi_closed_loop_eigenvalues: Vec<[f64; 2]>,
    /// Whether the PI loop is asymptotically stable on its minimal state `(x, ki z, x_m)`, that
    /// is, whether all eigenvalues other than the structural zeros have negative real part.
    pub pi_closed_loop_hurwitz: bool,
    /// Whether `P_mi` is symmetric (see [`AnalysisOptions::symmetry_tol`]).
    pub p_symmetric: bool,
    /// Eigenvalues of (the symmetric part of) `P_mi`, ascending.
    pub p_eigenvalues: Vec<f64>,
    /// Whether `P_mi` is symmetric positive definite.
    pub p_positive_definite: bool,
    /// `Q = -(A_mi^T P_mi + P_mi A_mi)`, the `Q` for which `P_mi` solves (3).
    #[serde(with = "rows")]
    pub q_implied: DMatrix<f64>,
    /// Eigenvalues of `q_implied`, ascending.
    pub q_implied_eigenvalues: Vec<f64>,
    /// Whether `q_implied` is positive definite (so `P_mi` is a valid Lyapunov matrix).
    pub q_implied_pd: bool,
    /// Relative residual of the *given* `P_mi` in (3) with the requested `Q` (large when the
    /// paper's `P_mi` do not solve (3) with `Q = I`).
    pub p_residual_for_q: f64,
    /// The solution of `A_mi^T P + P A_mi = -Q` for the requested `Q` (`None` when singular).
    #[serde(with = "rows::option")]
    pub p_for_q: Option<DMatrix<f64>>,
    /// Relative residual of `p_for_q`.
    pub lyapunov_residual: Option<f64>,
    /// The matching conditions (8).
    pub matching: Matching,
    /// The exponential bound constants of Lemma 4.
    pub bounds: RegionBounds,
    /// What deserves attention in this region.
    pub warnings: Vec<Warning>,
}

/// Analyses one region; `index` (from 1) labels the result and any error.
///
/// # Errors
///
/// [`AnalysisError::Region`] wrapping the validation error (wrong shape, non-finite entry, `b =
/// 0`, ...) or a non-converging decomposition.
pub fn analyze_region(
    index: usize,
    input: &RegionInput,
    opts: &AnalysisOptions,
) -> Result<RegionAnalysis, AnalysisError> {
    analyze_region_inner(index, input, opts).map_err(|e| e.in_region(index))
}

fn analyze_region_inner(
    index: usize,
    r: &RegionInput,
    opts: &AnalysisOptions,
) -> Result<RegionAnalysis, AnalysisError> {
    opts.validate()?;
    let n = check_square("A_m", &r.am)?;
    check_vector("b_m", &r.bm, n)?;
    check_shape("P_m", &r.pm, n, n)?;
    check_shape("A", &r.a, n, n)?;
    check_vector("b", &r.b, n)?;
    check_shape("kp", &r.kp, 1, n)?;
    check_shape("ki", &r.ki, 1, n)?;
    let q = match &opts.q {
        Some(q) => {
            check_shape("Q", q, n, n)?;
            q.clone()
        }
        None => DMatrix::identity(n, n),
    };
    let mut warnings = Vec::new();

    let am_eig = eig_complex("A_m", &r.am)?;
    let am_hurwitz = hurwitz_from(&am_eig, r.am.norm());
    if !am_hurwitz {
        warnings.push(Warning::AmNotHurwitz { region: index });
    }
    let plant_eig = eig_complex("A", &r.a)?;
    let pi = pi_closed_loop_matrix(&r.a, &r.b, &r.kp, &r.ki, &r.am)?;
    let pi_eig = eig_complex("PI closed loop", &pi)?;
    let pi_red = pi_closed_loop_reduced_matrix(&r.a, &r.b, &r.kp, &r.ki, &r.am)?;
    let pi_hurwitz = hurwitz_from(&eig_complex("PI closed loop", &pi_red)?, pi_red.norm());
    if !pi_hurwitz {
        warnings.push(Warning::PiClosedLoopNotHurwitz { region: index });
    }

    let p_check = check_spd(&r.pm, opts.symmetry_tol, opts.pd_margin)?;
    if !p_check.symmetric {
        warnings.push(Warning::PNotSymmetric {
            region: index,
            asymmetry: p_check.asymmetry,
        });
    }
    if !p_check.positive_definite {
        warnings.push(Warning::PNotPositiveDefinite {
            region: index,
            min_eigenvalue: p_check.min_eigenvalue(),
        });
    }
    let q_implied = implied_q(&r.am, &r.pm)?;
    let q_check = check_spd(&q_implied, opts.symmetry_tol, opts.pd_margin)?;
    if !q_check.positive_definite {
        warnings.push(Warning::QImpliedNotPositiveDefinite {
            region: index,
            min_eigenvalue: q_check.min_eigenvalue(),
        });
    }
    let p_residual_for_q = lyapunov_residual(&r.am, &r.pm, &q);
    let (p_for_q, lyap_residual) = match solve_lyapunov(&r.am, &q) {
        Ok(s) => (Some(s.p), Some(s.relative_residual)),
        Err(AnalysisError::LyapunovSingular { .. }) => {
            warnings.push(Warning::LyapunovSingular { region: index });
            (None, None)
        }
        Err(e) => return Err(e),
    };

    let matching = matching_conditions(&r.a, &r.b, &r.am, &r.bm, opts.matching_tol)?;
    if !matching.k0_positive {
        warnings.push(Warning::K0NonPositive {
            region: index,
            k0: matching.k0,
        });
    }
    if !matching.exact {
        warnings.push(Warning::MatchingInexact {
            region: index,
            residual_a: matching.residual.a,
            residual_b: matching.residual.b,
        });
    }

    let spectral = spectral_bound(&r.am, &opts.sup)?;
    match spectral.a {
        crate::Constant::Unbounded => warnings.push(Warning::SpectralUnbounded { region: index }),
        _ if !spectral.converged => {
            warnings.push(Warning::SpectralNotConverged {
                region: index,
                a_lower: spectral.a_lower,
                a_upper: spectral.a.value(),
            });
        }
        _ => {}
    }
    let lyapunov = lyapunov_bound(&p_check, &q_check);

    Ok(RegionAnalysis {
        index,
        am_eigenvalues: sorted_pairs(&am_eig),
        am_hurwitz,
        plant_eigenvalues: sorted_pairs(&plant_eig),
        pi_closed_loop_eigenvalues: sorted_pairs(&pi_eig),
        pi_closed_loop_hurwitz: pi_hurwitz,
        p_symmetric: p_check.symmetric,
        p_eigenvalues: p_check.eigenvalues,
        p_positive_definite: p_check.positive_definite,
        q_implied,
        q_implied_eigenvalues: q_check.eigenvalues,
        q_implied_pd: q_check.positive_definite,
        p_residual_for_q,
        p_for_q,
        lyapunov_residual: lyap_residual,
        matching,
        bounds: RegionBounds { spectral, lyapunov },
        warnings,
    })
}

//! # pwlctl-analysis
//!
//! Stability and design analysis for the PID / MRAC switch controller of Zuo, Liu, Wang and Liang,
//! *Adaptive PID and Model Reference Adaptive Control Switch Controller for Nonlinear Hydraulic
//! Actuator* (2017), "the paper", on piecewise-linear plants `x' = A_i x + b_i u` (eq. (1)) with
//! reference models `x_m' = A_mi x_m + b_mi r` (eq. (2)). Everything is plain functions over
//! `nalgebra::DMatrix<f64>` / `DVector<f64>` returning serde-serialisable results; bad input is an
//! [`AnalysisError`], never a panic.
//!
//! ## Per region ([`analyze_region`])
//!
//! * Spectra of `A_mi` (Hurwitz check), of the plant `A_i`, and of the PI stage with the region
//!   frozen (states `(x, z, x_m)`, `u = kp (x_m - x) + ki z`, `z' = x_m - x`; see [`matching`]).
//! * The Lyapunov pair of eq. (3), `A_mi^T P_mi + P_mi A_mi = -Q_mi`: whether the given `P_mi` is
//!   symmetric positive definite, the `Q_mi = -(A_mi^T P_mi + P_mi A_mi)` it implies and whether
//!   that is positive definite, and the solution `P` for a requested `Q` (default `I`) with its
//!   residual ([`lyapunov`]).
//! * The matching conditions (8), `A_mi = A_i + b_i F_0i`, `b_mi = b_i K_0i`, in the
//!   least-squares sense with residuals and a flag for `K_0i <= 0` ([`matching`]).
//! * The constants `a_mi, lambda_mi` with `||exp(A_mi t)||_2 <= a_mi exp(-lambda_mi t)` of Lemma
//!   4 under two conventions ([`expbound`]): `spectral` (`lambda` the spectral abscissa, `a` the
//!   smallest admissible constant, computed with a certified bracket, "unbounded" for a defective
//!   dominant eigenvalue) and `lyapunov` (`lambda = lambda_min(Q)/(2 lambda_max(P))`, `a =
//!   sqrt(lambda_max(P)/lambda_min(P))`).
//!
//! ## For the set ([`analyze_regions`])
//!
//! With `alpha = max_i lambda_max(P_mi)`, `beta = min_i lambda_min(P_mi)`,
//! `Delta A_m = max_{i,j} ||A_mi - A_mj||_2`, `a_m = max_i a_mi`, `lambda_m = min_i lambda_mi`,
//!
//! ```text
//! mu  = a_m^2 / (lambda_m beta) max_i ||P_mi||_2                    (Lemma 4, eq. (4))
//! T_d = alpha (1 + kappa) ln(1 + mu Delta A_m),   kappa > 0         (Theorem 10, eq. (26))
//! ```
//!
//! per convention and for a list of `kappa`; the tracking-error bound (27) is
//! [`tracking_error_bound`], and the projection constant `c` of (31) that it needs is
//! [`projection_constant`]. Theorem 10 requires the minimum time between mode switches `T_0` to
//! be at least `T_d`.
//!
//! ## Example: the paper's reference models and `P_mi` (eqs. (47), (50))
//!
//! ```
//! use nalgebra::{dmatrix, dvector};
//! use pwlctl_analysis::{AnalysisOptions, Constant, RegionInput, analyze_regions};
//!
//! # fn main() -> Result<(), pwlctl_analysis::AnalysisError> {
//! let plant = |a21: f64, a22: f64| dmatrix![0.0, 1.0; a21, a22];
//! let regions = [
//!     RegionInput {
//!         am: dmatrix![0.0, 1.0; -10.0, -5.0],
//!         bm: dvector![0.0, 2.0],
//!         pm: dmatrix![3.0, 1.0; 1.0, 1.0],
//!         a: plant(-450.0, -3.654491662654333e-5),
//!         b: dvector![0.0, 8.0],
//!         kp: dmatrix![20.0, 1.0],
//!         ki: dmatrix![10.0, 1.0],
//!     },
//!     RegionInput {
//!         am: dmatrix![0.0, 1.0; -5.0, -5.0],
//!         bm: dvector![0.0, 2.0],
//!         pm: dmatrix![3.0, 1.0; 1.0, 2.0],
//!         a: plant(-444.0, -3.558740789397014e-5),
//!         b: dvector![0.0, 8.0],
//!         kp: dmatrix![15.0, 3.0],
//!         ki: dmatrix![2.0, 2.0],
//!     },
//! ];
//! let analysis = analyze_regions(&regions, &AnalysisOptions::default())?;
//! // The P_mi of (50) do not solve (3) with Q = I, but the Q they imply is positive definite.
//! assert!(analysis.regions.iter().all(|r| r.p_residual_for_q > 0.1 && r.q_implied_pd));
//! // Delta A_m = ||[[0, 0], [-5, 0]]||_2 = 5.
//! assert!((analysis.delta_am - 5.0).abs() < 1e-12);
//! // Theorem 10 asks for tens of seconds between switches.
//! let td = analysis.bounds.lyapunov.dwell_time[2].t_d; // kappa = 1
//! assert!(matches!(td, Constant::Finite(t) if t > 10.0));
//! println!("{}", serde_json::to_string_pretty(&analysis).unwrap_or_default());
//! # Ok(())
//! # }
//! ```

#![forbid(unsafe_code)]

mod constant;
mod error;
pub mod expbound;
pub mod linalg;
pub mod lyapunov;
pub mod matching;
mod region;
mod set;

use serde::{Deserialize, Serialize};

pub use constant::Constant;
pub use error::AnalysisError;
pub use expbound::{
    DominantKind, LyapunovBound, SpectralBound, SupOptions, lyapunov_bound, spectral_bound,
};
pub use linalg::{eigenvalues, expm, is_hurwitz, spectral_norm, symmetric_eigenvalues};
pub use lyapunov::{
    LyapunovSolution, SpdCheck, check_spd, implied_q, lyapunov_residual, solve_lyapunov,
};
pub use matching::{
    Matching, MatchingResidual, matching_conditions, pi_closed_loop_matrix,
    pi_closed_loop_reduced_matrix,
};
pub use region::{AnalysisOptions, RegionAnalysis, RegionBounds, RegionInput, analyze_region};
pub use set::{
    Analysis, Convention, DwellTime, ProjectionBox, ProjectionConstant, ProjectionWeights,
    SetBounds, SetBoundsPair, TrackingBound, TrackingBoundInput, analyze_regions, dwell_time,
    lemma4_mu, projection_constant, tracking_error_bound,
};

/// Something in the data that deserves attention (not an error: the analysis still completes).
/// Region indices count from 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Warning {
    /// `A_mi` is not Hurwitz (the paper assumes it is).
    AmNotHurwitz {
        /// Region index.
        region: usize,
    },
    /// The PI stage with this region frozen is not asymptotically stable.
    PiClosedLoopNotHurwitz {
        /// Region index.
        region: usize,
    },
    /// `P_mi` is not symmetric within the tolerance.
    PNotSymmetric {
        /// Region index.
        region: usize,
        /// `||P - P^T||_F / ||P||_F`.
        asymmetry: f64,
    },
    /// `P_mi` is not positive definite.
    PNotPositiveDefinite {
        /// Region index.
        region: usize,
        /// Smallest eigenvalue of its symmetric part.
        min_eigenvalue: f64,
    },
    /// The `Q` implied by `P_mi` is not positive definite: `P_mi` is no Lyapunov matrix for
    /// `A_mi`.
    QImpliedNotPositiveDefinite {
        /// Region index.
        region: usize,
        /// Smallest eigenvalue of the implied `Q`.
        min_eigenvalue: f64,
    },
    /// The Lyapunov equation for the requested `Q` has no unique solution.
    LyapunovSingular {
        /// Region index.
        region: usize,
    },
    /// `K_0i <= 0`: the adaptive laws (11) with positive `R` adapt in the wrong direction.
    K0NonPositive {
        /// Region index.
        region: usize,
        /// The least-squares `K_0i`.
        k0: f64,
    },
    /// The matching conditions (8) are not exactly solvable.
    MatchingInexact {
        /// Region index.
        region: usize,
        /// `||A_i + b_i F_0i - A_mi||_F`.
        residual_a: f64,
        /// `||b_i K_0i - b_mi||_2`.
        residual_b: f64,
    },
    /// The dominant eigenvalue of `A_mi` is defective: no finite `spectral` constant `a`.
    SpectralUnbounded {
        /// Region index.
        region: usize,
    },
    /// The `spectral` bracket on `a` is wider than the tolerance.
    SpectralNotConverged {
        /// Region index.
        region: usize,
        /// Lower end of the bracket.
        a_lower: Option<f64>,
        /// Upper end of the bracket, if one was certified.
        a_upper: Option<f64>,
    },
    /// Lemma 4 / Theorem 10 cannot be applied under this convention.
    LemmaNotApplicable {
        /// The convention.
        convention: Convention,
        /// Why.
        reason: String,
    },
}

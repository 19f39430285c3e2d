//! The Lyapunov equation (3) `A^T P + P A = -Q`, the `Q` a given `P` implies, and symmetric
//! positive-definiteness checks.
//!
//! # Method
//!
//! [`solve_lyapunov`] solves the Kronecker form
//!
//! ```text
//! (I (x) A^T + A^T (x) I) vec(P) = -vec(Q)          (vec stacks columns)
//! ```
//!
//! an `n^2 x n^2` linear system, by LU with full pivoting followed by one step of iterative
//! refinement, and symmetrises `P` when `Q` is symmetric. For the `n <= 8` of this project the
//! system has at most 64 unknowns (about 10^5 flops), so the `O(n^6)` cost is irrelevant, while the
//! method needs no reordered real Schur form or quasi-triangular back substitution (which
//! Bartels-Stewart needs and nalgebra does not provide), and full-pivoting LU is backward stable
//! in practice. The relative residual reported is
//!
//! ```text
//! ||A^T P + P A + Q||_F / (2 ||A||_F ||P||_F + ||Q||_F)
//! ```
//!
//! which is `O(machine epsilon)` for a backward-stable solve. The equation has a unique solution
//! iff no two eigenvalues of `A` satisfy `lambda_i + lambda_j = 0`; the solver refuses when
//! `min |lambda_i + lambda_j| <= 1e-12 max(1, ||A||_F)`.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::AnalysisError;
use crate::constant::rows;
use crate::linalg::{check_shape, check_square, eig_complex, symmetric_eigenvalues};

/// Relative eigenvalue separation below which the Lyapunov operator counts as singular.
pub const LYAPUNOV_SINGULAR_TOL: f64 = 1e-12;

/// A solution of `A^T P + P A = -Q`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LyapunovSolution {
    /// The solution `P` (`n x n`, symmetric when `Q` is).
    #[serde(with = "rows")]
    pub p: DMatrix<f64>,
    /// `||A^T P + P A + Q||_F / (2 ||A||_F ||P||_F + ||Q||_F)`.
    pub relative_residual: f64,
}

/// Solves the Lyapunov equation `A^T P + P A = -Q` (paper eq. (3)); see the module docs for the
/// method.
///
/// # Errors
///
/// Validation errors for non-square, mismatched or non-finite input;
/// [`AnalysisError::LyapunovSingular`] when `A` has eigenvalues with `lambda_i + lambda_j ~ 0`;
/// [`AnalysisError::NoConvergence`] if the eigenvalue computation fails.
pub fn solve_lyapunov(
    a: &DMatrix<f64>,
    q: &DMatrix<f64>,
) -> Result<LyapunovSolution, AnalysisError> {
    let n = check_square("A", a)?;
    check_shape("Q", q, n, n)?;
    let eig = eig_complex("A", a)?;
    let scale = a.norm().max(1.0);
    let mut separation = f64::INFINITY;
    for li in &eig {
        for lj in &eig {
            separation = separation.min((li + lj).norm() / scale);
        }
    }
    if separation <= LYAPUNOV_SINGULAR_TOL {
        return Err(AnalysisError::LyapunovSingular { separation });
    }

    let nn = n * n;
    let mut k = DMatrix::<f64>::zeros(nn, nn);
    // Row r = i + j n holds the (i, j) entry of A^T P + P A
    //   = sum_k A[k, i] P[k, j] + sum_l P[i, l] A[l, j].
    for j in 0..n {
        for i in 0..n {
            let r = i + j * n;
            for l in 0..n {
                k[(r, l + j * n)] += a[(l, i)];
                k[(r, i + l * n)] += a[(l, j)];
            }
        }
    }
    let rhs = DVector::from_iterator(nn, q.iter().map(|&x| -x));
    let lu = k.clone().full_piv_lu();
    let singular = AnalysisError::LyapunovSingular { separation };
    let mut x = lu.solve(&rhs).ok_or_else(|| singular.clone())?;
    // One step of iterative refinement.
    let r = &rhs - &k * &x;
    if let Some(dx) = lu.solve(&r) {
        x += dx;
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(singular);
    }
    let mut p = DMatrix::from_column_slice(n, n, x.as_slice());
    if (q - q.transpose()).norm() <= f64::EPSILON * q.norm() {
        p = (&p + p.transpose()) * 0.5;
    }
    let relative_residual = lyapunov_residual(a, &p, q);
    Ok(LyapunovSolution {
        p,
        relative_residual,
    })
}

/// Relative residual `||A^T P + P A + Q||_F / (2 ||A||_F ||P||_F + ||Q||_F)` (0 when the
/// denominator is 0). Shapes are the caller's responsibility (debug-asserted).
#[must_use]
pub fn lyapunov_residual(a: &DMatrix<f64>, p: &DMatrix<f64>, q: &DMatrix<f64>) -> f64 {
    debug_assert_eq!(a.shape(), p.shape());
    debug_assert_eq!(a.shape(), q.shape());
    let r = a.transpose() * p + p * a + q;
    let den = 2.0 * a.norm() * p.norm() + q.norm();
    if den > 0.0 { r.norm() / den } else { 0.0 }
}

/// The `Q` implied by a given `P`: `Q = -(A^T P + P A)` (so that (3) holds with this `Q`).
///
/// # Errors
///
/// Validation errors for non-square, mismatched or non-finite input.
pub fn implied_q(a: &DMatrix<f64>, p: &DMatrix<f64>) -> Result<DMatrix<f64>, AnalysisError> {
    let n = check_square("A", a)?;
    check_shape("P", p, n, n)?;
    Ok(-(a.transpose() * p + p * a))
}

/// The outcome of a symmetric positive-definiteness check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpdCheck {
    /// `||M - M^T||_F <= symmetry_tol * ||M||_F`.
    pub symmetric: bool,
    /// `||M - M^T||_F / ||M||_F` (0 for `M = 0`).
    pub asymmetry: f64,
    /// Eigenvalues of the symmetric part `(M + M^T) / 2`, ascending (the eigenvalues of `M` when
    /// it is symmetric).
    pub eigenvalues: Vec<f64>,
    /// `symmetric` and `lambda_min > pd_margin * lambda_max > 0`.
    pub positive_definite: bool,
}

impl SpdCheck {
    /// Smallest eigenvalue of the symmetric part.
    #[must_use]
    pub fn min_eigenvalue(&self) -> f64 {
        self.eigenvalues.first().copied().unwrap_or(f64::NAN)
    }

    /// Largest eigenvalue of the symmetric part.
    #[must_use]
    pub fn max_eigenvalue(&self) -> f64 {
        self.eigenvalues.last().copied().unwrap_or(f64::NAN)
    }
}

/// Checks whether `M` is symmetric (relative tolerance `symmetry_tol` on `||M - M^T||_F`) and
/// positive definite (`lambda_min > pd_margin * lambda_max > 0` for the symmetric part).
///
/// # Errors
///
/// Validation errors for non-square or non-finite input; [`AnalysisError::NoConvergence`] if the
/// eigen-solver fails.
pub fn check_spd(
    m: &DMatrix<f64>,
    symmetry_tol: f64,
    pd_margin: f64,
) -> Result<SpdCheck, AnalysisError> {
    check_square("matrix", m)?;
    let norm = m.norm();
    let asymmetry = if norm > 0.0 {
        (m - m.transpose()).norm() / norm
    } else {
        0.0
    };
    let symmetric = asymmetry <= symmetry_tol;
    let eigenvalues = symmetric_eigenvalues(m)?;
    let lmin = eigenvalues.first().copied().unwrap_or(0.0);
    let lmax = eigenvalues.last().copied().unwrap_or(0.0);
    let positive_definite = symmetric && lmax > 0.0 && lmin > pd_margin * lmax;
    Ok(SpdCheck {
        symmetric,
        asymmetry,
        eigenvalues,
        positive_definite,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::dmatrix;
    use proptest::prelude::*;

    /// Relative residual every solve must reach (the brief's acceptance threshold).
    const RESIDUAL_TOL: f64 = 1e-10;

    #[test]
    fn scalar_case() {
        // n = 1: 2 a p = -q, so a = -3, q = 1 gives p = 1/6.
        let s = solve_lyapunov(&dmatrix![-3.0], &dmatrix![1.0]).unwrap();
        assert_relative_eq!(s.p[(0, 0)], 1.0 / 6.0, max_relative = 1e-15);
    }

    #[test]
    fn diagonal_case() {
        // A = diag(-1, -2), Q = I: p_ii = 1 / (2 |a_ii|), off-diagonal 0, so P = diag(1/2, 1/4).
        let s = solve_lyapunov(&dmatrix![-1.0, 0.0; 0.0, -2.0], &DMatrix::identity(2, 2)).unwrap();
        assert_relative_eq!(s.p, dmatrix![0.5, 0.0; 0.0, 0.25], epsilon = 1e-15);
        assert!(s.relative_residual < RESIDUAL_TOL);
    }

    #[test]
    fn companion_case_by_hand() {
        // A = [[0, 1], [-2, -3]], Q = I, P = [[p1, p2], [p2, p3]]. Entry-wise A^T P + P A = -I:
        //   (1,1): -4 p2 = -1                -> p2 = 1/4
        //   (1,2): p1 - 3 p2 - 2 p3 = 0
        //   (2,2): 2 p2 - 6 p3 = -1          -> p3 = (1 + 1/2)/6 = 1/4
        //   then p1 = 3/4 + 1/2 = 5/4.
        let a = dmatrix![0.0, 1.0; -2.0, -3.0];
        let s = solve_lyapunov(&a, &DMatrix::identity(2, 2)).unwrap();
        assert_relative_eq!(s.p, dmatrix![1.25, 0.25; 0.25, 0.25], epsilon = 1e-14);
        assert!(s.relative_residual < RESIDUAL_TOL);
    }

    #[test]
    fn singular_operator_is_an_error() {
        // Eigenvalues +1 and -1 sum to 0: the Lyapunov operator is singular.
        let e = solve_lyapunov(&dmatrix![1.0, 0.0; 0.0, -1.0], &DMatrix::identity(2, 2));
        assert!(matches!(e, Err(AnalysisError::LyapunovSingular { .. })));
        // Mismatched Q.
        let e = solve_lyapunov(&dmatrix![-1.0, 0.0; 0.0, -1.0], &DMatrix::identity(3, 3));
        assert!(matches!(e, Err(AnalysisError::Shape { .. })));
    }

    #[test]
    fn spd_check() {
        let c = check_spd(&dmatrix![3.0, 1.0; 1.0, 1.0], 1e-9, 1e-12).unwrap();
        // Eigenvalues 2 -+ sqrt(2) (trace 4, determinant 2).
        assert!(c.symmetric && c.positive_definite);
        assert_relative_eq!(c.min_eigenvalue(), 2.0 - 2.0_f64.sqrt(), epsilon = 1e-14);
        let c = check_spd(&dmatrix![1.0, 2.0; 0.0, 1.0], 1e-9, 1e-12).unwrap();
        assert!(!c.symmetric && !c.positive_definite);
        let c = check_spd(&dmatrix![1.0, 2.0; 2.0, 1.0], 1e-9, 1e-12).unwrap();
        assert!(c.symmetric && !c.positive_definite); // eigenvalues -1, 3
    }

    /// A seeded-by-proptest random stable matrix: a random `n x n` matrix shifted left so its
    /// spectral abscissa is `-margin`.
    fn stable_matrix() -> impl Strategy<Value = DMatrix<f64>> {
        (1usize..=8, 0.05f64..3.0).prop_flat_map(|(n, margin)| {
            proptest::collection::vec(-5.0f64..5.0, n * n).prop_map(move |v| {
                let m = DMatrix::from_vec(n, n, v);
                let eig = eig_complex("M", &m).unwrap();
                let abscissa = eig.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
                m - DMatrix::identity(n, n) * (abscissa + margin)
            })
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        #[test]
        fn random_stable_systems_solve_to_tolerance(a in stable_matrix()) {
            let n = a.nrows();
            let q = DMatrix::identity(n, n);
            let s = solve_lyapunov(&a, &q).unwrap();
            prop_assert!(s.relative_residual < RESIDUAL_TOL, "residual {}", s.relative_residual);
            // For Hurwitz A and Q = I > 0 the solution is symmetric positive definite.
            let c = check_spd(&s.p, 1e-12, 0.0).unwrap();
            prop_assert!(c.symmetric && c.positive_definite);
        }
    }
}

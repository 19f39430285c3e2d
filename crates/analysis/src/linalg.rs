//! Dense linear-algebra helpers over `nalgebra::DMatrix<f64>`: input validation, eigenvalues,
//! norms and the matrix exponential, all returning [`AnalysisError`] instead of panicking.
//!
//! * Eigenvalues come from nalgebra's real Schur decomposition (with an iteration cap) of the
//!   matrix after diagonal balancing by powers of two (Parlett and Reinsch; exact in floating
//!   point and similarity-preserving, so the spectrum is unchanged while its conditioning
//!   improves for badly scaled plants).
//! * [`expm`] is nalgebra's `Matrix::exp`, the scaling-and-squaring Padé algorithm of Al-Mohy and
//!   Higham (2009, the algorithm behind SciPy's `expm`), behind a guard that rejects non-finite
//!   input and norms so large that the squaring phase would overflow.

use nalgebra::{Complex, DMatrix, DVector, SVD, Schur, SymmetricEigen};

use crate::AnalysisError;

/// Largest state dimension accepted by the analysis (the Kronecker Lyapunov solver costs
/// `O(n^6)`; the project uses `n <= 8`).
pub const MAX_DIM: usize = 32;

/// Largest entry magnitude accepted (so that products of a few matrices stay finite).
pub const MAX_ENTRY: f64 = 1e100;

/// Largest 1-norm for which [`expm`] runs (beyond it the squaring phase would overflow).
pub const MAX_EXPM_NORM: f64 = 1e12;

/// Checks that every entry is finite and not absurdly large.
pub(crate) fn check_finite(name: &'static str, m: &DMatrix<f64>) -> Result<(), AnalysisError> {
    for (j, col) in m.column_iter().enumerate() {
        for (i, &v) in col.iter().enumerate() {
            if !v.is_finite() {
                return Err(AnalysisError::NonFinite {
                    name,
                    row: i + 1,
                    col: j + 1,
                    value: v,
                });
            }
            if v.abs() > MAX_ENTRY {
                return Err(AnalysisError::OutOfRange {
                    name,
                    value: v.abs(),
                    limit: MAX_ENTRY,
                });
            }
        }
    }
    Ok(())
}

/// Checks that `m` is a non-empty, finite, square matrix of at most [`MAX_DIM`] rows; returns `n`.
pub(crate) fn check_square(name: &'static str, m: &DMatrix<f64>) -> Result<usize, AnalysisError> {
    let (rows, cols) = m.shape();
    if rows == 0 || cols == 0 {
        return Err(AnalysisError::Empty { name });
    }
    if rows != cols {
        return Err(AnalysisError::NotSquare { name, rows, cols });
    }
    if rows > MAX_DIM {
        return Err(AnalysisError::TooLarge {
            name,
            n: rows,
            max: MAX_DIM,
        });
    }
    check_finite(name, m)?;
    Ok(rows)
}

/// Checks that `m` is a finite `rows x cols` matrix.
pub(crate) fn check_shape(
    name: &'static str,
    m: &DMatrix<f64>,
    rows: usize,
    cols: usize,
) -> Result<(), AnalysisError> {
    if m.shape() != (rows, cols) {
        return Err(AnalysisError::Shape {
            name,
            rows: m.nrows(),
            cols: m.ncols(),
            expected_rows: rows,
            expected_cols: cols,
        });
    }
    check_finite(name, m)
}

/// Checks that `v` is a finite vector of length `n`.
pub(crate) fn check_vector(
    name: &'static str,
    v: &DVector<f64>,
    n: usize,
) -> Result<(), AnalysisError> {
    if v.len() != n {
        return Err(AnalysisError::Shape {
            name,
            rows: v.len(),
            cols: 1,
            expected_rows: n,
            expected_cols: 1,
        });
    }
    for (i, &x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(AnalysisError::NonFinite {
                name,
                row: i + 1,
                col: 1,
                value: x,
            });
        }
        if x.abs() > MAX_ENTRY {
            return Err(AnalysisError::OutOfRange {
                name,
                value: x.abs(),
                limit: MAX_ENTRY,
            });
        }
    }
    Ok(())
}

/// Diagonal balancing `D^-1 A D` with `D` a power-of-two diagonal (LAPACK `dgebal`, scaling
/// only). The spectrum is exactly preserved.
fn balance(a: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let mut m = a.clone();
    for _sweep in 0..100 {
        let mut converged = true;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for j in 0..n {
                if j != i {
                    c += m[(j, i)].abs();
                    r += m[(i, j)].abs();
                }
            }
            if c <= 0.0 || r <= 0.0 {
                continue;
            }
            let s = c + r;
            let mut f = 1.0;
            let (mut cc, mut rr) = (c, r);
            for _ in 0..2100 {
                if cc >= rr / 2.0 {
                    break;
                }
                cc *= 2.0;
                rr /= 2.0;
                f *= 2.0;
            }
            for _ in 0..2100 {
                if cc < rr * 2.0 {
                    break;
                }
                cc /= 2.0;
                rr *= 2.0;
                f /= 2.0;
            }
            if cc + rr < 0.95 * s {
                converged = false;
                for j in 0..n {
                    m[(i, j)] /= f;
                    m[(j, i)] *= f;
                }
            }
        }
        if converged {
            break;
        }
    }
    m
}

/// Eigenvalues of a square matrix (complex, in no particular order).
///
/// # Errors
///
/// [`AnalysisError::NoConvergence`] if the Schur iteration does not converge; validation errors
/// for non-square or non-finite input.
pub(crate) fn eig_complex(
    name: &'static str,
    a: &DMatrix<f64>,
) -> Result<Vec<Complex<f64>>, AnalysisError> {
    let n = check_square(name, a)?;
    if n == 1 {
        return Ok(vec![Complex::new(a[(0, 0)], 0.0)]);
    }
    let b = balance(a);
    let schur = Schur::try_new(b, f64::EPSILON, 10_000 + 1_000 * n).ok_or(
        AnalysisError::NoConvergence {
            what: "real Schur decomposition",
        },
    )?;
    Ok(schur.complex_eigenvalues().iter().copied().collect())
}

/// Sorts complex eigenvalues by real part, then imaginary part (ascending), as `[re, im]` pairs.
pub(crate) fn sorted_pairs(eig: &[Complex<f64>]) -> Vec<[f64; 2]> {
    let mut v: Vec<[f64; 2]> = eig.iter().map(|z| [z.re, z.im]).collect();
    v.sort_by(|x, y| x[0].total_cmp(&y[0]).then(x[1].total_cmp(&y[1])));
    v
}

/// The eigenvalues of a real square matrix as `[re, im]` pairs, sorted by real part and then by
/// imaginary part, ascending.
///
/// # Errors
///
/// [`AnalysisError::Empty`], [`AnalysisError::NotSquare`], [`AnalysisError::NonFinite`],
/// [`AnalysisError::OutOfRange`] or [`AnalysisError::TooLarge`] for bad input;
/// [`AnalysisError::NoConvergence`] if the Schur iteration fails.
pub fn eigenvalues(a: &DMatrix<f64>) -> Result<Vec<[f64; 2]>, AnalysisError> {
    Ok(sorted_pairs(&eig_complex("A", a)?))
}

/// The relative tolerance of [`is_hurwitz`]: an eigenvalue counts as stable when its real part is
/// below `-HURWITZ_TOL * max(1, ||A||_F)`.
pub const HURWITZ_TOL: f64 = 1e-12;

/// Whether all eigenvalues have real part `< -HURWITZ_TOL * max(1, ||A||_F)` (so that marginally
/// stable matrices, whose computed eigenvalues carry rounding noise, are not called Hurwitz).
///
/// # Errors
///
/// As [`eigenvalues`].
pub fn is_hurwitz(a: &DMatrix<f64>) -> Result<bool, AnalysisError> {
    let eig = eig_complex("A", a)?;
    Ok(hurwitz_from(&eig, a.norm()))
}

pub(crate) fn hurwitz_from(eig: &[Complex<f64>], frobenius: f64) -> bool {
    let tol = HURWITZ_TOL * frobenius.max(1.0);
    eig.iter().all(|z| z.re < -tol)
}

/// Spectral norm `||M||_2` (largest singular value).
///
/// # Errors
///
/// [`AnalysisError::NoConvergence`] if the SVD does not converge.
pub fn spectral_norm(m: &DMatrix<f64>) -> Result<f64, AnalysisError> {
    if m.is_empty() {
        return Ok(0.0);
    }
    let svd = SVD::try_new(m.clone(), false, false, f64::EPSILON, 10_000).ok_or(
        AnalysisError::NoConvergence {
            what: "singular value decomposition",
        },
    )?;
    Ok(svd.singular_values.iter().copied().fold(0.0, f64::max))
}

/// Eigenvalues of the symmetric part `(M + M^T) / 2`, ascending.
///
/// # Errors
///
/// [`AnalysisError::NoConvergence`] if the symmetric eigen-solver does not converge.
pub fn symmetric_eigenvalues(m: &DMatrix<f64>) -> Result<Vec<f64>, AnalysisError> {
    let s = (m + m.transpose()) * 0.5;
    let n = s.nrows();
    let eig = SymmetricEigen::try_new(s, f64::EPSILON, 10_000 + 1_000 * n).ok_or(
        AnalysisError::NoConvergence {
            what: "symmetric eigen-decomposition",
        },
    )?;
    let mut v: Vec<f64> = eig.eigenvalues.iter().copied().collect();
    v.sort_by(f64::total_cmp);
    Ok(v)
}

/// The matrix exponential `exp(A)`.
///
/// This is nalgebra's `Matrix::exp` (scaling and squaring with a degree-3 to 13 Padé approximant
/// chosen by Al-Mohy and Higham's backward-error bounds; accurate to a few ulps times the
/// condition of the problem), reached only for finite input with `||A||_1 <= MAX_EXPM_NORM`.
///
/// # Errors
///
/// Validation errors for non-square or non-finite input; [`AnalysisError::OutOfRange`] when
/// `||A||_1 > MAX_EXPM_NORM`.
pub fn expm(a: &DMatrix<f64>) -> Result<DMatrix<f64>, AnalysisError> {
    check_square("A", a)?;
    let norm1 = one_norm(a);
    if norm1 > MAX_EXPM_NORM {
        return Err(AnalysisError::OutOfRange {
            name: "A (1-norm, for exp)",
            value: norm1,
            limit: MAX_EXPM_NORM,
        });
    }
    Ok(a.exp())
}

/// Maximum absolute column sum.
pub(crate) fn one_norm(a: &DMatrix<f64>) -> f64 {
    a.column_iter()
        .map(|c| c.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::dmatrix;

    /// Relative tolerance for closed-form comparisons of `exp`.
    const EXP_TOL: f64 = 1e-13;

    #[test]
    fn expm_matches_closed_forms() {
        // exp([[0, w], [-w, 0]] t) = [[cos wt, sin wt], [-sin wt, cos wt]] (rotation).
        let w = 3.0_f64;
        let t = 0.7_f64;
        let e = expm(&dmatrix![0.0, w * t; -w * t, 0.0]).unwrap();
        let (s, c) = (w * t).sin_cos();
        assert_relative_eq!(e, dmatrix![c, s; -s, c], epsilon = EXP_TOL);
        // exp([[-1, c], [0, -2]] t) = [[e^-t, c (e^-t - e^-2t)], [0, e^-2t]] (triangular: the
        // (1,2) entry solves x' = -2 x + c e^-t ... integrated by hand).
        let cc = 5.0;
        let t = 1.3_f64;
        let e = expm(&dmatrix![-t, cc * t; 0.0, -2.0 * t]).unwrap();
        let e1 = (-t).exp();
        let e2 = (-2.0 * t).exp();
        assert_relative_eq!(
            e,
            dmatrix![e1, cc * (e1 - e2); 0.0, e2],
            max_relative = EXP_TOL
        );
    }

    #[test]
    fn eigenvalues_sorted_and_balanced() {
        // Companion matrix of s^2 + 5 s + 10: s = (-5 +- i sqrt(15)) / 2.
        let ev = eigenvalues(&dmatrix![0.0, 1.0; -10.0, -5.0]).unwrap();
        assert_relative_eq!(ev[0][0], -2.5, epsilon = 1e-12);
        assert_relative_eq!(ev[0][1], -(15.0_f64.sqrt()) / 2.0, epsilon = 1e-12);
        assert_relative_eq!(ev[1][1], 15.0_f64.sqrt() / 2.0, epsilon = 1e-12);
        // Badly scaled 3x3 with eigenvalues -1, -2, -3: D^-1 diag-similar to a triangular one.
        let t = dmatrix![-1.0, 1e6, 0.0; 0.0, -2.0, 1e-6; 0.0, 0.0, -3.0];
        let ev = eigenvalues(&t).unwrap();
        for (k, z) in ev.iter().enumerate() {
            assert_relative_eq!(z[0], -3.0 + k as f64, epsilon = 1e-10);
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(matches!(
            eigenvalues(&DMatrix::zeros(2, 3)),
            Err(AnalysisError::NotSquare {
                rows: 2,
                cols: 3,
                ..
            })
        ));
        assert!(matches!(
            eigenvalues(&dmatrix![0.0, f64::NAN; 1.0, 0.0]),
            Err(AnalysisError::NonFinite { row: 1, col: 2, .. })
        ));
        assert!(matches!(
            eigenvalues(&DMatrix::zeros(0, 0)),
            Err(AnalysisError::Empty { .. })
        ));
        assert!(matches!(
            expm(&dmatrix![1e13, 0.0; 0.0, 0.0]),
            Err(AnalysisError::OutOfRange { .. })
        ));
    }
}

//! Dense linear-algebra helpers over `nalgebra::DMatrix<f64>`: input validation, eigenvalues,
//! norms and the matrix exponential, all returning [`AnalysisError`] instead of panicking.
//!
//! * Eigenvalues come from nalgebra's real Schur decomposition (with an iteration cap) of the
//!   matrix after diagonal balancing by powers of two (Parlett and Reinsch; exact in floating
//!   point and similarity-preserving, so the spectrum is unchanged while its conditioning
//!   improves for badly scaled plants).
//! * Singular values and symmetric eigenvalues come from Jacobi methods written here (one-sided
//!   Hestenes-Jacobi for the SVD, cyclic Jacobi for symmetric matrices): they converge for every
//!   input, are accurate also for tiny singular values, and avoid nalgebra 0.35's bidiagonal SVD,
//!   which can return wrong singular values and vectors when one of them is near zero
//!   (dimforge/nalgebra#1072, #1172; reproduced here on a 2x2 rank-one matrix).
//! * [`expm`] is nalgebra's `Matrix::exp`, the scaling-and-squaring Padé algorithm of Al-Mohy and
//!   Higham (2009, the algorithm behind SciPy's `expm`), behind a guard that rejects non-finite
//!   input and norms so large that the squaring phase would overflow.

use nalgebra::{Complex, DMatrix, DVector, Schur};

use crate::AnalysisError;

/// Largest state dimension accepted by the analysis (the Kronecker Lyapunov solver costs
/// `O(n^6)`; the project uses `n <= 8`).
pub const MAX_DIM: usize = 32;

/// Largest entry magnitude accepted (so that products of a few matrices stay finite).
pub const MAX_ENTRY: f64 = 1e50;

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
    let eig: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    // Sanity check of the decomposition: the eigenvalues must sum to the trace.
    let sum: Complex<f64> = eig.iter().sum();
    let trace = a.trace();
    if (sum.re - trace).abs() > 1e-8 * (n as f64) * a.norm().max(1.0) || !sum.re.is_finite() {
        return Err(AnalysisError::NoConvergence {
            what: "real Schur decomposition (eigenvalues do not sum to the trace)",
        });
    }
    Ok(eig)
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

/// Sweeps allowed to the Jacobi methods before reporting non-convergence (they converge
/// quadratically; 5-10 sweeps are typical).
const MAX_SWEEPS: usize = 100;

/// One-sided (Hestenes) Jacobi SVD of an `m x n` matrix: the singular values in descending order
/// and the matrix `V` whose columns are the corresponding right singular vectors.
pub(crate) fn jacobi_svd(a: &DMatrix<f64>) -> Result<(Vec<f64>, DMatrix<f64>), AnalysisError> {
    let (m, n) = a.shape();
    let mut u = a.clone();
    let mut v = DMatrix::<f64>::identity(n, n);
    let tol = (m.max(1) as f64) * f64::EPSILON;
    let mut converged = n <= 1;
    for _ in 0..MAX_SWEEPS {
        if converged {
            break;
        }
        let mut rotated = false;
        for p in 0..n {
            for q in (p + 1)..n {
                let alpha = u.column(p).norm_squared();
                let beta = u.column(q).norm_squared();
                let gamma = u.column(p).dot(&u.column(q));
                if alpha <= 0.0 || beta <= 0.0 || gamma.abs() <= tol * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (2.0 * gamma);
                let sign = if zeta >= 0.0 { 1.0 } else { -1.0 };
                let t = sign / (zeta.abs() + zeta.hypot(1.0));
                let c = 1.0 / t.hypot(1.0);
                let s = c * t;
                for mat in [&mut u, &mut v] {
                    for i in 0..mat.nrows() {
                        let (xp, xq) = (mat[(i, p)], mat[(i, q)]);
                        mat[(i, p)] = c * xp - s * xq;
                        mat[(i, q)] = s * xp + c * xq;
                    }
                }
            }
        }
        converged = !rotated;
    }
    if !converged {
        return Err(AnalysisError::NoConvergence {
            what: "Jacobi singular value decomposition",
        });
    }
    let mut order: Vec<(f64, usize)> = (0..n).map(|j| (u.column(j).norm(), j)).collect();
    order.sort_by(|x, y| y.0.total_cmp(&x.0));
    let sv = order.iter().map(|&(s, _)| s).collect();
    let vs = DMatrix::from_fn(n, n, |i, k| v[(i, order[k].1)]);
    Ok((sv, vs))
}

/// Spectral norm `||M||_2` (largest singular value, by one-sided Jacobi).
///
/// # Errors
///
/// [`AnalysisError::NoConvergence`] if the Jacobi iteration does not converge (not observed in
/// practice), [`AnalysisError::NonFinite`] for non-finite input.
pub fn spectral_norm(m: &DMatrix<f64>) -> Result<f64, AnalysisError> {
    if m.is_empty() {
        return Ok(0.0);
    }
    check_finite("matrix", m)?;
    // Orthogonalise the columns of the thinner orientation.
    let (sv, _) = if m.nrows() < m.ncols() {
        jacobi_svd(&m.transpose())?
    } else {
        jacobi_svd(m)?
    };
    Ok(sv.first().copied().unwrap_or(0.0))
}

/// Eigenvalues (ascending) of the symmetric part `(M + M^T) / 2`, by cyclic Jacobi.
///
/// # Errors
///
/// [`AnalysisError::NoConvergence`] if the Jacobi iteration does not converge (not observed in
/// practice), validation errors for non-square or non-finite input.
pub fn symmetric_eigenvalues(m: &DMatrix<f64>) -> Result<Vec<f64>, AnalysisError> {
    let n = check_square("matrix", m)?;
    let mut a = (m + m.transpose()) * 0.5;
    let scale = a.norm();
    let mut converged = n <= 1 || scale <= 0.0;
    for _ in 0..MAX_SWEEPS {
        if converged {
            break;
        }
        let mut off = 0.0;
        for p in 0..n {
            for q in (p + 1)..n {
                off += a[(p, q)] * a[(p, q)];
            }
        }
        if off.sqrt() <= f64::EPSILON * scale {
            converged = true;
            break;
        }
        for p in 0..n {
            for q in (p + 1)..n {
                let apq = a[(p, q)];
                if apq.abs() <= f64::MIN_POSITIVE {
                    continue;
                }
                let theta = (a[(q, q)] - a[(p, p)]) / (2.0 * apq);
                let sign = if theta >= 0.0 { 1.0 } else { -1.0 };
                let t = sign / (theta.abs() + theta.hypot(1.0));
                let c = 1.0 / t.hypot(1.0);
                let s = c * t;
                for k in 0..n {
                    let (xp, xq) = (a[(k, p)], a[(k, q)]);
                    a[(k, p)] = c * xp - s * xq;
                    a[(k, q)] = s * xp + c * xq;
                }
                for k in 0..n {
                    let (xp, xq) = (a[(p, k)], a[(q, k)]);
                    a[(p, k)] = c * xp - s * xq;
                    a[(q, k)] = s * xp + c * xq;
                }
            }
        }
    }
    if !converged {
        return Err(AnalysisError::NoConvergence {
            what: "Jacobi symmetric eigen-decomposition",
        });
    }
    let mut v: Vec<f64> = (0..n).map(|i| a[(i, i)]).collect();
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
    fn jacobi_svd_on_nalgebra_failure_case() {
        // N = A - mu I for the 2x2 that nalgebra 0.35's SVD gets wrong (recomposition error ~1):
        // rank one, so sigma_1 = ||N||_F and sigma_2 = 0 up to rounding.
        let a = DMatrix::from_vec(
            2,
            2,
            vec![
                -2.9447359631212113,
                1.2149174449110514,
                1.5038809760774103,
                -3.8383546744284454,
            ],
        );
        let mu = eigenvalues(&a).unwrap()[1][0];
        let n = &a - DMatrix::identity(2, 2) * mu;
        let (sv, v) = jacobi_svd(&n).unwrap();
        assert_relative_eq!(sv[0], n.norm(), max_relative = 1e-14);
        assert!(sv[1] < 1e-14);
        // The last right singular vector spans the null space.
        assert!((&n * v.column(1)).norm() < 1e-14);
        // ||[[1, 2], [3, 4]]||_2 = sqrt(15 + sqrt(221)) (eigenvalues of M^T M: 15 +- sqrt(221)).
        let m = dmatrix![1.0, 2.0; 3.0, 4.0];
        assert_relative_eq!(
            spectral_norm(&m).unwrap(),
            (15.0 + 221.0_f64.sqrt()).sqrt(),
            max_relative = 1e-15
        );
        // Symmetric eigenvalues of [[2, 1], [1, 2]]: 1 and 3.
        let e = symmetric_eigenvalues(&dmatrix![2.0, 1.0; 1.0, 2.0]).unwrap();
        assert_relative_eq!(e[0], 1.0, max_relative = 1e-15);
        assert_relative_eq!(e[1], 3.0, max_relative = 1e-15);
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
        // Marginally stable: eigenvalues +-i are not Hurwitz.
        assert!(!is_hurwitz(&dmatrix![0.0, 1.0; -1.0, 0.0]).unwrap());
        assert!(is_hurwitz(&dmatrix![-1e-3, 1.0; -1.0, -1e-3]).unwrap());
        assert!(matches!(
            expm(&dmatrix![1e13, 0.0; 0.0, 0.0]),
            Err(AnalysisError::OutOfRange { .. })
        ));
    }
}

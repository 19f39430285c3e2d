//! The matching conditions (8) and the closed loop of the PI stage.
//!
//! # Matching conditions
//!
//! Eq. (8) asks for `F_0i` (`1 x n`) and `K_0i` (scalar) with
//!
//! ```text
//! A_mi = A_i + b_i F_0i,      b_mi = b_i K_0i.
//! ```
//!
//! Column `j` of the first equation reads `b_i F_0i[j] = (A_mi - A_i)[:, j]`, a one-unknown least
//! squares problem, so the minimisers of `||A_i + b_i F - A_mi||_F` and `||b_i K - b_mi||_2` are
//!
//! ```text
//! F_0i = b_i^T (A_mi - A_i) / (b_i^T b_i),      K_0i = b_i^T b_mi / (b_i^T b_i),
//! ```
//!
//! exact whenever (8) is solvable. The adaptive laws (11) with positive `R_i1, R_i2` (eq. (12),
//! and the paper's `R = 1`) drive `F, K` towards `F_0, K_0` only when `K_0 > 0`: the error equation
//! (10) carries `b_mi K_0i^-1`, whose sign the Lyapunov argument (29)-(30) needs to be positive.
//! [`Matching::k0_positive`] flags the other case.
//!
//! # PI stage with the region frozen
//!
//! With `u = kp (x_m - x) + ki z`, `z' = x_m - x` and `x_m' = A_m x_m + b_m r` (eqs. (13), (48)
//! without the derivative term, as the paper's example uses), the state `(x, z, x_m)` obeys
//!
//! ```text
//!        [ A - b kp   b ki   b kp ]
//! d/dt = [   -I        0      I   ] (x, z, x_m)  + (0, 0, b_m) r,
//!        [    0        0     A_m  ]
//! ```
//!
//! a block-triangular `3n x 3n` matrix whose spectrum is that of `A_m` together with that of the
//! `2n x 2n` loop `[[A - b kp, b ki], [-I, 0]]`. Because the integral gain is a single row, the
//! `n - 1` components of `z` in the kernel of `ki` never reach `u`: they are pure integrators of
//! the error and give `n - 1` structural zero eigenvalues. Stability of the loop is therefore
//! judged on the minimal state `(x, w = ki z, x_m)`, `w' = ki (x_m - x)`,
//!
//! ```text
//!        [ A - b kp   b   b kp ]
//! d/dt = [   -ki      0    ki  ] (x, w, x_m)          (2n + 1 states; 2n when ki = 0)
//!        [    0       0   A_m  ]
//! ```
//!
//! ([`pi_closed_loop_reduced_matrix`]), whose spectrum is that of the `3n x 3n` matrix without
//! the structural zeros.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::AnalysisError;
use crate::constant::rows;
use crate::linalg::{check_shape, check_square, check_vector};

/// Residual norms of the matching conditions (8) at the least-squares solution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MatchingResidual {
    /// `||A_i + b_i F_0i - A_mi||_F`.
    pub a: f64,
    /// `||b_i K_0i - b_mi||_2`.
    pub b: f64,
}

/// The nominal parameters of eq. (8).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Matching {
    /// `F_0i`, `1 x n` (least squares).
    #[serde(with = "rows")]
    pub f0: DMatrix<f64>,
    /// `K_0i` (least squares).
    pub k0: f64,
    /// Residual norms.
    pub residual: MatchingResidual,
    /// Both residuals are below `tol * max(1, ||.||)` of their right-hand sides: (8) is solvable.
    pub exact: bool,
    /// `K_0i > 0`, which the adaptive laws (11) with positive `R` rely on.
    pub k0_positive: bool,
}

/// Least-squares solution of the matching conditions (8); see the module docs.
///
/// `tol` is the relative residual below which the conditions count as exactly solvable.
///
/// # Errors
///
/// Validation errors for mismatched or non-finite input; [`AnalysisError::ZeroInput`] when
/// `b = 0`.
pub fn matching_conditions(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    am: &DMatrix<f64>,
    bm: &DVector<f64>,
    tol: f64,
) -> Result<Matching, AnalysisError> {
    let n = check_square("A", a)?;
    check_vector("b", b, n)?;
    check_shape("A_m", am, n, n)?;
    check_vector("b_m", bm, n)?;
    let bb = b.dot(b);
    if bb <= 0.0 {
        return Err(AnalysisError::ZeroInput);
    }
    let f0 = DMatrix::from_row_slice(1, n, (b.transpose() * (am - a) / bb).as_slice());
    let k0 = b.dot(bm) / bb;
    let ra = (a + b * &f0 - am).norm();
    let rb = (b * k0 - bm).norm();
    let exact = ra <= tol * am.norm().max(1.0) && rb <= tol * bm.norm().max(1.0);
    Ok(Matching {
        f0,
        k0,
        residual: MatchingResidual { a: ra, b: rb },
        exact,
        k0_positive: k0 > 0.0,
    })
}

/// The `3n x 3n` matrix of the PI stage with the region frozen, on the state `(x, z, x_m)`; see
/// the module docs.
///
/// # Errors
///
/// Validation errors: `a`, `am` must be `n x n`, `b` of length `n`, `kp` and `ki` `1 x n`, all
/// finite.
pub fn pi_closed_loop_matrix(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    kp: &DMatrix<f64>,
    ki: &DMatrix<f64>,
    am: &DMatrix<f64>,
) -> Result<DMatrix<f64>, AnalysisError> {
    let n = check_pi_inputs(a, b, kp, ki, am)?;
    let bkp = b * kp;
    let bki = b * ki;
    let id = DMatrix::<f64>::identity(n, n);
    let mut m = DMatrix::<f64>::zeros(3 * n, 3 * n);
    m.view_mut((0, 0), (n, n)).copy_from(&(a - &bkp));
    m.view_mut((0, n), (n, n)).copy_from(&bki);
    m.view_mut((0, 2 * n), (n, n)).copy_from(&bkp);
    m.view_mut((n, 0), (n, n)).copy_from(&(-&id));
    m.view_mut((n, 2 * n), (n, n)).copy_from(&id);
    m.view_mut((2 * n, 2 * n), (n, n)).copy_from(am);
    Ok(m)
}

/// The shapes both PI-stage matrices need; returns `n`.
fn check_pi_inputs(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    kp: &DMatrix<f64>,
    ki: &DMatrix<f64>,
    am: &DMatrix<f64>,
) -> Result<usize, AnalysisError> {
    let n = check_square("A", a)?;
    check_vector("b", b, n)?;
    check_shape("kp", kp, 1, n)?;
    check_shape("ki", ki, 1, n)?;
    check_shape("A_m", am, n, n)?;
    Ok(n)
}

/// The PI-stage matrix on the minimal state `(x, w = ki z, x_m)` (`2n + 1` states, or `2n` when
/// `ki = 0`); see the module docs.
///
/// # Errors
///
/// As [`pi_closed_loop_matrix`].
pub fn pi_closed_loop_reduced_matrix(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    kp: &DMatrix<f64>,
    ki: &DMatrix<f64>,
    am: &DMatrix<f64>,
) -> Result<DMatrix<f64>, AnalysisError> {
    let n = check_pi_inputs(a, b, kp, ki, am)?;
    let bkp = b * kp;
    let w = usize::from(ki.iter().any(|&k| k.abs() > 0.0));
    let mut m = DMatrix::<f64>::zeros(2 * n + w, 2 * n + w);
    m.view_mut((0, 0), (n, n)).copy_from(&(a - &bkp));
    m.view_mut((0, n + w), (n, n)).copy_from(&bkp);
    m.view_mut((n + w, n + w), (n, n)).copy_from(am);
    if w == 1 {
        m.view_mut((0, n), (n, 1)).copy_from(b);
        m.view_mut((n, 0), (1, n)).copy_from(&(-ki));
        m.view_mut((n, n + 1), (1, n)).copy_from(ki);
    }
    Ok(m)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::linalg::eigenvalues;
    use approx::assert_relative_eq;
    use nalgebra::{dmatrix, dvector};

    #[test]
    fn companion_form_by_hand() {
        // A = [[0, 1], [a21, a22]], b = [0, b2]: b^T (A_m - A) / b2^2 = (A_m - A)[2, :] / b2, so
        // F_0 = ((Am21 - a21)/b2, (Am22 - a22)/b2) and K_0 = bm2 / b2.
        // Preset eq43, region 1 (`docs/specs/presets.md`): a21 = -450, a22 = -3.654e-5, b2 = 8,
        // A_m1 = [[0, 1], [-10, -5]], b_m = [0, 2]:
        //   F_0 = ((-10 + 450)/8, (-5 + 3.654e-5)/8) = (55, -0.62499543...), K_0 = 2/8 = 0.25.
        let a22 = -3.654_491_662_654_333e-5;
        let a = dmatrix![0.0, 1.0; -450.0, a22];
        let b = dvector![0.0, 8.0];
        let am = dmatrix![0.0, 1.0; -10.0, -5.0];
        let bm = dvector![0.0, 2.0];
        let m = matching_conditions(&a, &b, &am, &bm, 1e-9).unwrap();
        assert_relative_eq!(m.f0[(0, 0)], 55.0, max_relative = 1e-15);
        assert_relative_eq!(m.f0[(0, 1)], (-5.0 - a22) / 8.0, max_relative = 1e-15);
        assert_relative_eq!(m.k0, 0.25, max_relative = 1e-15);
        assert!(m.exact && m.k0_positive);
        assert!(m.residual.a < 1e-14 && m.residual.b < 1e-15);
    }

    #[test]
    fn unmatched_and_negative_gain() {
        // b = [1, 0] cannot change row 2 of A: residual = |(A_m - A)[2, :]| = |(-10, -5)| = sqrt(125).
        let a = DMatrix::<f64>::zeros(2, 2);
        let am = dmatrix![0.0, 0.0; -10.0, -5.0];
        let m =
            matching_conditions(&a, &dvector![1.0, 0.0], &am, &dvector![-2.0, 0.0], 1e-9).unwrap();
        assert!(!m.exact);
        assert_relative_eq!(m.residual.a, 125.0_f64.sqrt(), max_relative = 1e-15);
        assert_relative_eq!(m.k0, -2.0);
        assert!(!m.k0_positive);
        assert!(matches!(
            matching_conditions(&a, &dvector![0.0, 0.0], &am, &dvector![0.0, 2.0], 1e-9),
            Err(AnalysisError::ZeroInput)
        ));
    }

    #[test]
    fn pi_loop_spectrum_contains_reference_model() {
        // n = 1: A = -1, b = 1, kp = 2, ki = 3, A_m = -4. The loop block
        // [[-1 - 2, 3], [-1, 0]] has characteristic polynomial s^2 + 3 s + 3, roots
        // (-3 +- i sqrt(3))/2; the reference model adds -4.
        let m = pi_closed_loop_matrix(
            &dmatrix![-1.0],
            &dvector![1.0],
            &dmatrix![2.0],
            &dmatrix![3.0],
            &dmatrix![-4.0],
        )
        .unwrap();
        let ev = eigenvalues(&m).unwrap();
        assert_relative_eq!(ev[0][0], -4.0, epsilon = 1e-12);
        assert_relative_eq!(ev[1][0], -1.5, epsilon = 1e-12);
        assert_relative_eq!(ev[2][1], 3.0_f64.sqrt() / 2.0, epsilon = 1e-12);
        // n = 2 with a row ki: one structural zero in the 3n x 3n matrix, none in the reduced
        // one. A = [[0, 1], [0, 0]], b = (0, 1), kp = (2, 3), ki = (1, 0), A_m = -I: the loop
        // x1' = x2, x2' = -2 x1 - 3 x2 + w, w' = -x1 has characteristic polynomial
        // s^3 + 3 s^2 + 2 s + 1 (Routh: 3 * 2 > 1, stable).
        let (a2, b2) = (dmatrix![0.0, 1.0; 0.0, 0.0], dvector![0.0, 1.0]);
        let (kp2, ki2, am2) = (
            dmatrix![2.0, 3.0],
            dmatrix![1.0, 0.0],
            -DMatrix::identity(2, 2),
        );
        let full =
            eigenvalues(&pi_closed_loop_matrix(&a2, &b2, &kp2, &ki2, &am2).unwrap()).unwrap();
        assert_eq!(
            full.iter()
                .filter(|z| z[0].abs() < 1e-12 && z[1].abs() < 1e-12)
                .count(),
            1
        );
        let red = pi_closed_loop_reduced_matrix(&a2, &b2, &kp2, &ki2, &am2).unwrap();
        assert_eq!(red.nrows(), 5);
        let ev = eigenvalues(&red).unwrap();
        assert!(ev.iter().all(|z| z[0] < -1e-3));
        assert!(matches!(
            pi_closed_loop_matrix(
                &dmatrix![-1.0],
                &dvector![1.0],
                &dmatrix![2.0, 1.0],
                &dmatrix![3.0],
                &dmatrix![-4.0]
            ),
            Err(AnalysisError::Shape { name: "kp", .. })
        ));
    }
}

//! Small, allocation-free matrix checks used when configurations are validated.
//!
//! These run once, in `try_new`, never in a step function. The stability analysis with
//! eigenvalues, Lyapunov solutions and bounds lives in the `pwlctl-analysis` crate (std).

use nalgebra::{SMatrix, SVector};

use crate::{Real, c};

/// Coefficients `a_1..a_N` of the monic characteristic polynomial
/// `det(s I - A) = s^N + a_1 s^(N-1) + ... + a_N`, by the Faddeev-LeVerrier recursion
/// (`M_k = A M_(k-1) + a_(k-1) I`, `a_k = -tr(A M_k) / k`; Gantmacher, *Matrix Theory*, IV.4).
/// Accurate enough for the small, well-scaled `N` this crate is used with (`N <= 8`).
pub fn char_poly<T: Real, const N: usize>(a: &SMatrix<T, N, N>) -> SVector<T, N> {
    let mut coeffs = SVector::<T, N>::zeros();
    let mut m = SMatrix::<T, N, N>::zeros();
    let mut prev = T::one();
    for k in 1..=N {
        m = a * m + SMatrix::<T, N, N>::identity() * prev;
        let am = a * m;
        let ak = -am.trace() / c::<T>(k as f64);
        coeffs[k - 1] = ak;
        prev = ak;
    }
    coeffs
}

/// Whether every eigenvalue of `a` has a strictly negative real part, by the Routh-Hurwitz
/// criterion on [`char_poly`] (all first-column entries of the Routh array positive). A
/// non-finite matrix is not Hurwitz.
pub fn is_hurwitz<T: Real, const N: usize>(a: &SMatrix<T, N, N>) -> bool {
    if a.iter().any(|v| !v.is_finite()) {
        return false;
    }
    let p = char_poly(a);
    // Full coefficient list a_0 = 1, a_1..a_N.
    let coef = |k: usize| -> T {
        if k == 0 {
            T::one()
        } else if k <= N {
            p[k - 1]
        } else {
            T::zero()
        }
    };
    // Routh rows have floor(N/2) + 1 <= N entries; entries past the end read as zero.
    let mut r0 = [T::zero(); N];
    let mut r1 = [T::zero(); N];
    for j in 0..N {
        r0[j] = coef(2 * j);
        r1[j] = coef(2 * j + 1);
    }
    let at = |row: &[T; N], j: usize| if j < N { row[j] } else { T::zero() };
    // Rows 0..=N; row 0 leads with a_0 = 1 > 0.
    for _ in 1..=N {
        let lead = r1[0];
        if !crate::positive_finite(lead) {
            return false;
        }
        let mut next = [T::zero(); N];
        for (j, v) in next.iter_mut().enumerate() {
            *v = (lead * at(&r0, j + 1) - r0[0] * at(&r1, j + 1)) / lead;
        }
        r0 = r1;
        r1 = next;
    }
    true
}

/// Whether `p` is symmetric to a relative tolerance of 1e-9 of its largest entry.
pub fn is_symmetric<T: Real, const N: usize>(p: &SMatrix<T, N, N>) -> bool {
    let scale = p.iter().fold(T::zero(), |m, v| m.max(v.abs()));
    let tol = c::<T>(1e-9) * scale;
    (0..N).all(|i| (0..i).all(|j| (p[(i, j)] - p[(j, i)]).abs() <= tol))
}

/// Whether the symmetric matrix `p` is positive definite: an in-place Cholesky factorisation
/// (lower triangle read) succeeds with positive pivots.
pub fn is_positive_definite<T: Real, const N: usize>(p: &SMatrix<T, N, N>) -> bool {
    let mut l = SMatrix::<T, N, N>::zeros();
    for j in 0..N {
        let mut d = p[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !crate::positive_finite(d) {
            return false;
        }
        let dj = d.sqrt();
        l[(j, j)] = dj;
        for i in (j + 1)..N {
            let mut s = p[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / dj;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use nalgebra::{Matrix2, Matrix3, matrix};

    #[test]
    fn char_poly_by_hand() {
        // det(sI - [[0,1],[-10,-5]]) = s^2 + 5 s + 10 (companion form, paper A_m1).
        let p = char_poly(&matrix![0.0, 1.0; -10.0, -5.0]);
        assert_abs_diff_eq!(p[0], 5.0, epsilon = 1e-12);
        assert_abs_diff_eq!(p[1], 10.0, epsilon = 1e-12);
        // diag(1, 2, 3): (s-1)(s-2)(s-3) = s^3 - 6 s^2 + 11 s - 6.
        let p = char_poly(&Matrix3::from_diagonal(&nalgebra::vector![1.0, 2.0, 3.0]));
        assert_abs_diff_eq!(p, nalgebra::vector![-6.0, 11.0, -6.0], epsilon = 1e-12);
    }

    #[test]
    fn hurwitz_cases() {
        // Paper eq. (47): both reference models are stable (roots of s^2+5s+10, s^2+5s+5).
        assert!(is_hurwitz(&matrix![0.0, 1.0; -10.0, -5.0]));
        assert!(is_hurwitz(&matrix![0.0, 1.0; -5.0, -5.0]));
        // The eq45 plant [[0,1],[8,3.65e-5]] has a root at s ~ +2.83.
        assert!(!is_hurwitz(&matrix![0.0, 1.0; 8.0, 3.65e-5]));
        // Undamped oscillator: roots +-i, on the axis, not Hurwitz.
        assert!(!is_hurwitz(&matrix![0.0, 1.0; -1.0, 0.0]));
        // A 3x3 with roots -1, -2, -3 in companion form: s^3 + 6 s^2 + 11 s + 6.
        assert!(is_hurwitz(
            &matrix![0.0, 1.0, 0.0; 0.0, 0.0, 1.0; -6.0, -11.0, -6.0]
        ));
        // s^3 + s^2 + s + 2 has a right-half-plane pair (Routh: 1*1 - 2 < 0).
        assert!(!is_hurwitz(
            &matrix![0.0, 1.0, 0.0; 0.0, 0.0, 1.0; -2.0, -1.0, -1.0]
        ));
        // 1x1 cases.
        assert!(is_hurwitz(&nalgebra::Matrix1::new(-0.5)));
        assert!(!is_hurwitz(&nalgebra::Matrix1::new(0.0)));
        assert!(!is_hurwitz(&Matrix2::new(f64::NAN, 0.0, 0.0, -1.0)));
        // f32 as well.
        assert!(is_hurwitz(&matrix![0.0f32, 1.0; -10.0, -5.0]));
    }

    #[test]
    fn spd_cases() {
        // Paper eq. (50): P_m1 = [[3,1],[1,1]] (det 2 > 0), P_m2 = [[3,1],[1,2]] (det 5 > 0).
        assert!(is_positive_definite(&matrix![3.0, 1.0; 1.0, 1.0]));
        assert!(is_positive_definite(&matrix![3.0, 1.0; 1.0, 2.0]));
        // [[1,2],[2,1]] has eigenvalues 3 and -1.
        assert!(!is_positive_definite(&matrix![1.0, 2.0; 2.0, 1.0]));
        assert!(is_symmetric(&matrix![3.0, 1.0; 1.0, 2.0]));
        assert!(!is_symmetric(&matrix![3.0, 1.0; 1.1, 2.0]));
    }
}

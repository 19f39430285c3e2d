//! nalgebra's small products written out on arrays, in nalgebra's own operation order.
//!
//! A joint RK4 step of the MRAC (`Block::rk4_joint`) forms the same few products of
//! `N`-vectors in each of its four stages. Written on nalgebra's statically sized types the
//! compiler keeps every 2-vector in one SSE2 register and spends about a third of the stage on
//! moves and shuffles between its lanes (issue 9); the same operations on `[T; N]` arrays, one
//! scalar at a time, give the same bits (the same multiplications and additions in the same
//! order: Rust never contracts `a * b + c` into a fused multiply-add) in fewer instructions.
//!
//! The order is nalgebra 0.35's (`gemv` as `gemm` calls it for `A * x`: `y = A_0 x_0`, then
//! `y = A_j x_j + y` column by column; its multiplications by the `alpha = 1` and `beta = 1`
//! it passes are exact for every value, NaN aside, which stays NaN). The tests compare every
//! function with the nalgebra expression it replaces, bit for bit.

use nalgebra::SMatrix;

use crate::Real;

/// `(A x)_i` in nalgebra's order: `A_i0 x_0`, then `A_ij x_j + y_i` for `j = 1..N` (zero for
/// `N = 0`, as nalgebra's empty product).
#[inline(always)]
pub fn mat_vec<T: Real, const N: usize>(a: &SMatrix<T, N, N>, x: &[T; N]) -> [T; N] {
    let mut y = [T::zero(); N];
    for (j, (col, &xj)) in a.data.0.iter().zip(x).enumerate() {
        for (yi, &aij) in y.iter_mut().zip(col) {
            let p = aij * xj;
            *yi = if j == 0 { p } else { p + *yi };
        }
    }
    y
}

/// The row `f` times the column `x` (`(f * x)[0]` of a `RowSVector` and an `SVector`) in
/// nalgebra's order: `f_0 x_0`, then `f_j x_j + y` (zero for `N = 0`).
#[inline(always)]
pub fn dot<T: Real, const N: usize>(f: &[T; N], x: &[T; N]) -> T {
    let mut y = T::zero();
    for (j, (&fj, &xj)) in f.iter().zip(x).enumerate() {
        let p = fj * xj;
        y = if j == 0 { p } else { p + y };
    }
    y
}

/// `[op(a_0, b_0), ..., op(a_(N-1), b_(N-1))]`: a componentwise operation of two arrays (what
/// nalgebra's `a + b`, `a - b` do with `+`, `-`).
#[inline(always)]
pub fn zip_with<T: Copy, const N: usize>(a: &[T; N], b: &[T; N], op: impl Fn(T, T) -> T) -> [T; N] {
    let mut out = *a;
    for (o, &bi) in out.iter_mut().zip(b) {
        *o = op(*o, bi);
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use nalgebra::{RowSVector, SVector};
    use proptest::prelude::*;

    /// Bits, with every NaN as one (x86 and nalgebra may pick either operand's NaN).
    fn bits(v: f64) -> u64 {
        if v.is_nan() { u64::MAX } else { v.to_bits() }
    }

    /// Values with signed zeros, infinities, NaN, subnormals and the overflow range.
    fn special() -> impl Strategy<Value = f64> {
        prop_oneof![
            4 => -10.0f64..10.0,
            1 => Just(0.0),
            1 => Just(-0.0),
            1 => Just(f64::INFINITY),
            1 => Just(f64::NEG_INFINITY),
            1 => Just(f64::NAN),
            1 => Just(5e-324),
            1 => prop_oneof![Just(1.7e308), Just(-1.7e308)],
        ]
    }

    fn arr3() -> impl Strategy<Value = [f64; 3]> {
        [special(), special(), special()]
    }

    proptest! {
        /// `mat_vec` against nalgebra's `A * x` (the independent implementation), N = 3 and 2.
        #[test]
        fn mat_vec_is_nalgebras(a in [arr3(), arr3(), arr3()], x in arr3()) {
            let m = SMatrix::<f64, 3, 3>::from_fn(|i, j| a[i][j]);
            let want = m * SVector::from(x);
            let got = mat_vec(&m, &x);
            for i in 0..3 {
                prop_assert_eq!(bits(got[i]), bits(want[i]));
            }
            let m2 = SMatrix::<f64, 2, 2>::from_fn(|i, j| a[i][j]);
            let x2 = [x[0], x[1]];
            let want2 = m2 * SVector::from(x2);
            let got2 = mat_vec(&m2, &x2);
            for i in 0..2 {
                prop_assert_eq!(bits(got2[i]), bits(want2[i]));
            }
        }

        /// `dot` against nalgebra's row times column.
        #[test]
        fn dot_is_nalgebras(f in arr3(), x in arr3()) {
            let want = (RowSVector::<f64, 3>::from_fn(|_, j| f[j]) * SVector::from(x))[0];
            prop_assert_eq!(bits(dot(&f, &x)), bits(want));
        }

        /// `zip_with` with `+` and `-` against nalgebra's `a + b`, `a - b`.
        #[test]
        fn zip_with_is_nalgebras(a in arr3(), b in arr3()) {
            let (va, vb) = (SVector::from(a), SVector::from(b));
            let (sum, diff) = (va + vb, va - vb);
            let (s, d) = (zip_with(&a, &b, |p, q| p + q), zip_with(&a, &b, |p, q| p - q));
            for i in 0..3 {
                prop_assert_eq!(bits(s[i]), bits(sum[i]));
                prop_assert_eq!(bits(d[i]), bits(diff[i]));
            }
        }
    }

    /// By hand: `[[1, 2], [3, 4]] [5, 6] = [1*5 + 2*6, 3*5 + 4*6] = [17, 39]`; `[1, 2] . [5, 6]
    /// = 17`; the empty product is `+0` as nalgebra's.
    #[test]
    fn by_hand() {
        let a = nalgebra::matrix![1.0, 2.0; 3.0, 4.0];
        let y = mat_vec(&a, &[5.0, 6.0]);
        approx::assert_abs_diff_eq!(y[0], 17.0);
        approx::assert_abs_diff_eq!(y[1], 39.0);
        approx::assert_abs_diff_eq!(dot(&[1.0, 2.0], &[5.0, 6.0]), 17.0);
        let empty: [f64; 0] = [];
        assert_eq!(dot(&empty, &empty).to_bits(), 0.0f64.to_bits());
        let want = (RowSVector::<f64, 0>::zeros() * SVector::<f64, 0>::zeros())[0];
        assert_eq!(want.to_bits(), 0.0f64.to_bits());
    }
}

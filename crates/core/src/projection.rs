//! Box parameter projection (paper eq. (11)).
//!
//! The laws (11) set an entry's derivative to zero when the parameter leaves its known bound
//! region `Xi`. For a box `lo <= theta <= hi` the standard, Lipschitz-continuous reading
//! (Ioannou & Sun, *Robust Adaptive Control*, 8.5.3) is: **freeze an entry's derivative when the
//! entry sits on (or beyond) a bound and the derivative points outward**; otherwise leave it.
//! [`clamp`] puts a parameter back inside the box after a numerical step overshot a bound by
//! the integration error, so the bounds hold exactly at every sample.
//!
//! Bounds default to `-inf..+inf`, which turns projection off.

use crate::Real;

/// The projected derivative of one entry `theta` with bounds `lo <= hi`.
#[inline]
pub fn project<T: Real>(theta: T, d: T, lo: T, hi: T) -> T {
    // On a hosted target all four comparisons, not short-circuited (they have no side
    // effects): a joint RK4 step projects every moving entry in each of its four stages, and
    // without branches the compiler tests the entries of `F` together (46 instructions a
    // sample less, issue 9). On bare metal the short-circuit form, 28 bytes smaller.
    #[cfg(not(target_os = "none"))]
    let outward = (theta >= hi) & (d > T::zero()) | (theta <= lo) & (d < T::zero());
    #[cfg(target_os = "none")]
    let outward = (theta >= hi && d > T::zero()) || (theta <= lo && d < T::zero());
    if outward { T::zero() } else { d }
}

/// `theta` clamped into `[lo, hi]`.
#[inline]
pub fn clamp<T: Real>(theta: T, lo: T, hi: T) -> T {
    if theta > hi {
        hi
    } else if theta < lo {
        lo
    } else {
        theta
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;

    #[test]
    fn freezes_only_outward() {
        assert_abs_diff_eq!(project(1.0, 2.0, -1.0, 1.0), 0.0); // on upper, pushing up
        assert_abs_diff_eq!(project(1.0, -2.0, -1.0, 1.0), -2.0); // on upper, pulling in
        assert_abs_diff_eq!(project(-1.0, -2.0, -1.0, 1.0), 0.0); // on lower, pushing down
        assert_abs_diff_eq!(project(0.0, 5.0, -1.0, 1.0), 5.0); // inside
        assert_abs_diff_eq!(clamp(1.5, -1.0, 1.0), 1.0);
        assert_abs_diff_eq!(clamp(-1.5, -1.0, 1.0), -1.0);
    }

    proptest! {
        /// Euler steps of the projected law followed by `clamp` never leave the box, whatever
        /// the derivative sequence.
        #[test]
        fn euler_with_projection_stays_in_box(
            lo in -10.0f64..0.0, width in 0.0f64..10.0, theta0 in 0.0f64..1.0,
            ds in proptest::collection::vec(-1e3f64..1e3, 1..50), h in 1e-4f64..0.5,
        ) {
            let hi = lo + width;
            let mut theta = lo + theta0 * width;
            for d in ds {
                theta = clamp(theta + h * project(theta, d, lo, hi), lo, hi);
                prop_assert!(theta >= lo && theta <= hi);
            }
        }

        #[test]
        fn f32_projection_stays_in_box(
            theta in -20.0f32..20.0, d in -1e3f32..1e3, h in 1e-4f32..0.5,
        ) {
            let (lo, hi) = (-1.0f32, 1.0f32);
            let t = clamp(clamp(theta, lo, hi) + h * project(clamp(theta, lo, hi), d, lo, hi), lo, hi);
            prop_assert!((lo..=hi).contains(&t));
        }
    }
}

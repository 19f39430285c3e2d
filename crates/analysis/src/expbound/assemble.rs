//! The assembly of a [`SpectralBound`] from the bracket found.

use super::{DominantKind, SpectralBound};
use crate::constant::Constant;

/// What the result needs besides the bracket.
pub(super) struct Assembly {
    /// `-max Re eig(A)`.
    pub(super) lambda: f64,
    /// Structure of the dominant eigenvalues.
    pub(super) dominant: DominantKind,
    /// Relative accuracy asked for.
    pub(super) rel_tol: f64,
}

impl Assembly {
    /// The result for the bracket `[lower, upper]`: `a = upper` when finite (else
    /// [`Constant::Undefined`]), converged when the ends agree to `4 rel_tol` relative.
    pub(super) fn finish(&self, lower: f64, upper: f64, evaluations: usize) -> SpectralBound {
        let converged = upper.is_finite() && upper - lower <= 4.0 * self.rel_tol * lower;
        SpectralBound {
            a: if upper.is_finite() {
                Constant::from_f64(upper)
            } else {
                Constant::Undefined
            },
            lambda: self.lambda,
            a_lower: Some(lower),
            dominant: self.dominant,
            converged,
            evaluations,
        }
    }
}

/// The result for a defective dominant eigenvalue: no finite `a`.
pub(super) fn defective(lambda: f64) -> SpectralBound {
    SpectralBound {
        a: Constant::Unbounded,
        lambda,
        a_lower: None,
        dominant: DominantKind::Defective,
        converged: true,
        evaluations: 0,
    }
}

//! The `lyapunov` convention: the constants of a Lyapunov pair `(P, Q)`.

use serde::{Deserialize, Serialize};

use crate::constant::Constant;
use crate::lyapunov::SpdCheck;

/// The `lyapunov` convention: `lambda = lambda_min(Q) / (2 lambda_max(P))`,
/// `a = sqrt(lambda_max(P) / lambda_min(P))`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LyapunovBound {
    /// `sqrt(lambda_max(P) / lambda_min(P))`, [`Constant::Undefined`] unless `P, Q > 0`.
    pub a: Constant,
    /// `lambda_min(Q) / (2 lambda_max(P))` (1/s), [`Constant::Undefined`] unless `P, Q > 0`.
    pub lambda: Constant,
}

/// The `lyapunov`-convention constants from the checks of `P` and of `Q = -(A^T P + P A)`.
#[must_use]
pub fn lyapunov_bound(p: &SpdCheck, q: &SpdCheck) -> LyapunovBound {
    if !(p.positive_definite && q.positive_definite) {
        return LyapunovBound {
            a: Constant::Undefined,
            lambda: Constant::Undefined,
        };
    }
    let (pmin, pmax) = (p.min_eigenvalue(), p.max_eigenvalue());
    LyapunovBound {
        a: Constant::from_f64((pmax / pmin).sqrt()),
        lambda: Constant::from_f64(q.min_eigenvalue() / (2.0 * pmax)),
    }
}

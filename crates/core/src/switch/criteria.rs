//! The hand-over criteria: the paper's test (16) with the pseudo-inverse estimate (23), the
//! residual of the MRAC law against the PID output, and the identifier's prediction error.

use nalgebra::{RowSVector, SVector};

use super::identifier::{EstimatorKind, Rls};
use crate::{Real, c};

/// The hand-over test evaluated while a region is in its PID stage.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(
        rename_all = "snake_case",
        bound(
            serialize = "T: serde::Serialize",
            deserialize = "T: serde::Deserialize<'de>"
        )
    )
)]
pub enum Criterion<T: Real> {
    /// Eq. (16) with the pseudo-inverse estimate of eq. (23).
    Paper {
        /// Threshold `eps` on `||x_hat - x||_2` (state units, > 0).
        eps: T,
        /// `x_hat = 0` when `F = 0` exactly (otherwise the test is skipped).
        pinv_zero: bool,
        /// The test is skipped when `0 < F F^T <= singular_guard` (`>= 0`).
        singular_guard: T,
    },
    /// Learn the plant's last row with a series-parallel identifier, then hand over with the
    /// certainty-equivalence gains of the matching conditions (8).
    Identifier {
        /// Threshold on the normalised prediction error `nu` (> 0).
        eps_id: T,
        /// Predictor pole `lambda` (1/s, > 0).
        lambda: T,
        /// Adaptation gain `gamma` (> 0).
        gamma: T,
        /// Lower bound `b_min` on the input gain estimate (> 0, in the plant's input-gain unit).
        b_min: T,
        /// Initial value of every entry of the row estimate `a_hat` (default 0).
        a0: T,
        /// Initial input-gain estimate `b_hat` (> `b_min`, default 4).
        b0: T,
        /// Recursive least squares instead of the gradient law (`gamma` is then unused).
        rls: Option<Rls<T>>,
    },
    /// The residual of the MRAC law against the PID output.
    Residual {
        /// Absolute threshold `eps_u` (input units, > 0), or
        /// `None` for the relative form.
        eps_u: Option<T>,
        /// Relative threshold (> 0) of the relative form.
        eps_rel: T,
        /// Floor of the relative form's scale (input units, > 0).
        u_floor: T,
    },
}

/// The kind of a [`Criterion`], without its parameters (the scenario file's word).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum CriterionKind {
    /// [`Criterion::Paper`].
    #[default]
    Paper,
    /// [`Criterion::Residual`].
    Residual,
    /// [`Criterion::Identifier`].
    Identifier,
}

impl CriterionKind {
    /// The name used in scenario files and by serde.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Residual => "residual",
            Self::Identifier => "identifier",
        }
    }
}

impl CriterionKind {
    /// Every kind, in declaration order.
    pub const ALL: [Self; 3] = [Self::Paper, Self::Residual, Self::Identifier];
}

impl<T: Real> Criterion<T> {
    /// The criterion's kind.
    pub fn kind(&self) -> CriterionKind {
        match self {
            Self::Paper { .. } => CriterionKind::Paper,
            Self::Residual { .. } => CriterionKind::Residual,
            Self::Identifier { .. } => CriterionKind::Identifier,
        }
    }

    /// The identifier's estimation law (`None` for the other criteria).
    pub fn estimator(&self) -> Option<EstimatorKind> {
        match self {
            Self::Identifier { rls: None, .. } => Some(EstimatorKind::Gradient),
            Self::Identifier { rls: Some(_), .. } => Some(EstimatorKind::Rls),
            Self::Paper { .. } | Self::Residual { .. } => None,
        }
    }

    /// The paper's test with its presets' conventions: `eps = 0.01`, `pinv_zero`, guard 1e-12.
    pub fn paper() -> Self {
        Self::Paper {
            eps: c(0.01),
            pinv_zero: true,
            singular_guard: c(1e-12),
        }
    }

    /// The identifier test with its defaults: `eps_id = 0.01`, `lambda = 20 1/s`,
    /// `gamma = 200`, `b_min = 0.5`, `a_hat(0) = 0`, `b_hat(0) = 4`.
    pub fn identifier() -> Self {
        Self::Identifier {
            eps_id: c(0.01),
            lambda: c(20.0),
            gamma: c(200.0),
            b_min: c(0.5),
            a0: T::zero(),
            b0: c(4.0),
            rls: None,
        }
    }

    /// Evaluates the criterion for a region whose MRAC parameters are `(f, k)` and whose
    /// identifier holds the predictor `xn_hat` and input-gain estimate `b_hat`, at `(r, x)`
    /// with PID output `u_pid`: `(passes, x_hat, value)`.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub(crate) fn evaluate<const N: usize>(
        &self,
        f: &RowSVector<T, N>,
        k: T,
        xn_hat: T,
        b_hat: T,
        r: T,
        x: &SVector<T, N>,
        u_pid: T,
    ) -> (bool, Option<SVector<T, N>>, Option<T>) {
        match *self {
            Criterion::Paper {
                eps,
                pinv_zero,
                singular_guard,
            } => match estimated_state(f, k, u_pid, r, pinv_zero, singular_guard) {
                Some(xh) => {
                    let d = (xh - x).norm();
                    (d <= eps, Some(xh), Some(d))
                }
                None => (false, None, None),
            },
            Criterion::Residual {
                eps_u,
                eps_rel,
                u_floor,
            } => {
                let rho = ((f * x)[0] + k * r - u_pid).abs();
                let nonzero = f.iter().any(|v| *v != T::zero()) || k != T::zero();
                let thr = match eps_u {
                    Some(e) => e,
                    None => eps_rel * u_pid.abs().max(u_floor),
                };
                (nonzero && rho <= thr, None, Some(rho))
            }
            Criterion::Identifier { eps_id, b_min, .. } => {
                let xn = x[N - 1];
                let m = (T::one() + x.norm_squared() + u_pid * u_pid).sqrt();
                let nu = (xn_hat - xn).abs() / m;
                (nu <= eps_id && b_hat > b_min, None, Some(nu))
            }
        }
    }

    /// The relative residual test with its defaults `eps_rel = 0.05`, `u_floor = 1`.
    pub fn residual() -> Self {
        Self::Residual {
            eps_u: None,
            eps_rel: c(0.05),
            u_floor: T::one(),
        }
    }
}

/// The estimated state of eq. (23) with the pseudo-inverse of the row `F`:
/// `x_hat = F^T (u_pid - K r) / (F F^T)`. Returns `None` when the test is to be skipped:
/// `F = 0` without `pinv_zero`, or `0 < F F^T <= singular_guard`.
#[inline]
pub fn estimated_state<T: Real, const N: usize>(
    f: &RowSVector<T, N>,
    k: T,
    u_pid: T,
    r: T,
    pinv_zero: bool,
    singular_guard: T,
) -> Option<SVector<T, N>> {
    if f.iter().all(|v| *v == T::zero()) {
        return pinv_zero.then(SVector::zeros);
    }
    // A non-zero F whose square underflows to 0 is singular, not zero: skipped.
    let ff = f.norm_squared();
    if ff <= singular_guard || !crate::positive(ff) {
        None
    } else {
        Some(f.transpose() * ((u_pid - k * r) / ff))
    }
}

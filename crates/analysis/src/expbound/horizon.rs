//! Step 3 of the spectral method: the stopping horizon `T` beyond which
//! `phi(t) <= L + eps`, proved through the semigroup property of `R(t) = exp(B t)(I - Pi)`.

use nalgebra::DMatrix;

use super::branch::{Gen, exp_bt};
use crate::AnalysisError;
use crate::linalg::{MAX_EXPM_NORM, one_norm, spectral_norm};

/// Relative tolerance of the auxiliary bound `M_h >= sup_{[0, h]} ||R||` (only an upper bound is
/// needed, so a coarse one suffices).
const AUX_TOL: f64 = 1e-3;

/// The horizon of the main branch and bound.
pub(super) struct Horizon {
    /// End of the interval `[0, T]` to search.
    pub(super) t_end: f64,
    /// `sup_{t >= T} ||R(t)|| <= eps` (infinite when not certified).
    pub(super) eps: f64,
    /// Whether the tail bound `eps` is proved; if not, no finite upper bound is claimed.
    pub(super) certified: bool,
}

/// The horizon for `B = gen_.b()`, `c = I - Pi`, spectral `gap` between the dominant and the
/// other eigenvalues, lower bound `l_low` of `L` and relative accuracy `tol`.
pub(super) fn stopping_horizon(
    gen_: &Gen<'_>,
    c: &DMatrix<f64>,
    gap: f64,
    l_low: f64,
    tol: f64,
    evaluations: &mut usize,
) -> Result<Horizon, AnalysisError> {
    let b = gen_.b();
    let bnorm1 = one_norm(b);
    let fits = |t: f64| bnorm1 * t <= MAX_EXPM_NORM;
    // h doubled until rho = ||R(h)|| <= 1/2.
    let mut h = 1.0 / gap;
    let mut certified = false;
    for _ in 0..64 {
        if !fits(h) {
            break;
        }
        if spectral_norm(&(exp_bt(b, h)? * c))? <= 0.5 {
            certified = true;
            break;
        }
        h *= 2.0;
    }
    let mut t_end = h.min(MAX_EXPM_NORM / bnorm1.max(1e-300));
    let mut eps = f64::INFINITY;
    if certified {
        let m_h = gen_.sup(c, h, None, 0.0, AUX_TOL, evaluations)?.upper;
        let target = 0.5 * tol * l_low.max(1.0);
        (t_end, eps) = tail_bound(b, c, m_h, t_end, target, fits)?;
        certified = eps.is_finite();
    }
    if !certified {
        t_end = t_end.min(64.0 * h);
    }
    Ok(Horizon {
        t_end,
        eps,
        certified,
    })
}

/// `T` doubled from `t0` until `eps = m_h ||R(T)|| <= target`, or until it stops decreasing;
/// returns `(T, eps)` for the smallest `eps` found (infinite if none).
fn tail_bound(
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    m_h: f64,
    t0: f64,
    target: f64,
    fits: impl Fn(f64) -> bool,
) -> Result<(f64, f64), AnalysisError> {
    // In exact arithmetic ||R(2t)|| <= ||R(t)||^2 < 1 for t >= h, so each doubling squares
    // the bound; when the computed value stops decreasing, rounding in Pi has been reached
    // and the smallest value found is used (a looser but still valid tail bound).
    let (mut t_end, mut eps) = (t0, f64::INFINITY);
    let mut t = t0;
    for _ in 0..64 {
        if !fits(t) {
            break;
        }
        let e = m_h * spectral_norm(&(exp_bt(b, t)? * c))?;
        if e < eps {
            eps = e;
            t_end = t;
        } else {
            break;
        }
        if e <= target {
            break;
        }
        t *= 2.0;
    }
    Ok((t_end, eps))
}

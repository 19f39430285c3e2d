//! Step 2 of the spectral method: the bracket `[l_low, l_up]` on the limit
//! `L = sup_t ||D(t)|| = limsup_{t -> oo} ||exp(B t)||`, `D(t) = exp(B t) Pi`.

use std::f64::consts::TAU;

use super::DominantKind;
use super::branch::Gen;
use super::structure::Dominant;
use crate::AnalysisError;
use crate::linalg::spectral_norm;

/// `[l_low, l_up]` with `l_low <= L <= l_up`, to `tol` relative except in the quasi-periodic
/// case, where the upper end is the triangle inequality over the dominant groups.
pub(super) fn limit_bracket(
    gen_: &Gen<'_>,
    dom: &Dominant,
    tol: f64,
    evaluations: &mut usize,
) -> Result<(f64, f64), AnalysisError> {
    match dom.kind {
        DominantKind::Real | DominantKind::Defective => {
            let v = spectral_norm(&dom.pi)?;
            Ok((v, v))
        }
        DominantKind::Periodic => {
            // D(t) is periodic: its supremum over one period of the (single) frequency.
            let w = dom.freqs.iter().map(|z| z.re).fold(0.0, f64::max);
            let s = gen_.sup(&dom.pi, TAU / w, None, 0.0, tol, evaluations)?;
            Ok((s.best, s.upper))
        }
        DominantKind::QuasiPeriodic => quasi_periodic(gen_, dom, tol, evaluations),
    }
}

/// Several frequencies: the lower end sampled over 20 of the longest periods, the upper end
/// `sum_k sup ||D_k||` over the dominant groups.
fn quasi_periodic(
    gen_: &Gen<'_>,
    dom: &Dominant,
    tol: f64,
    evaluations: &mut usize,
) -> Result<(f64, f64), AnalysisError> {
    let mut up = 0.0;
    let mut longest: f64 = 0.0;
    for (w, p) in &dom.parts {
        if *w > 0.0 {
            let period = TAU / w;
            longest = longest.max(period);
            up += gen_.sup(p, period, None, 0.0, tol, evaluations)?.upper;
        } else {
            up += spectral_norm(p)?;
        }
    }
    let low = gen_
        .sup(&dom.pi, 20.0 * longest, None, 0.0, tol, evaluations)?
        .best;
    Ok((low, up.max(low)))
}

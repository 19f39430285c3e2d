//! Step 1 of the spectral method, for the whole matrix: the dominant projector `Pi`, its sanity
//! check, and the classification of the dominant eigenvalues ([`DominantKind`]).

use nalgebra::{Complex, DMatrix};

use super::DominantKind;
use super::jordan::{cluster, dominant_groups, spectral_projector};
use crate::AnalysisError;
use crate::linalg::spectral_norm;

/// Relative accuracy demanded of the computed spectral projector (idempotency, commutation).
const PROJECTOR_TOL: f64 = 1e-6;

/// The semisimple dominant structure of `A`.
pub(super) struct Dominant {
    /// Per dominant group: the imaginary part of its centre (0 for a real group, the frequency
    /// for a complex pair) and its real spectral projector.
    pub(super) parts: Vec<(f64, DMatrix<f64>)>,
    /// The projector onto the whole dominant invariant subspace (the identity when every
    /// eigenvalue is dominant).
    pub(super) pi: DMatrix<f64>,
    /// The dominant frequencies (as real parts of complex numbers, for [`cluster`]).
    pub(super) freqs: Vec<Complex<f64>>,
    /// How the dominant eigenvalues are arranged (never [`DominantKind::Defective`] here).
    pub(super) kind: DominantKind,
    /// The largest real part among the other eigenvalues, `-inf` when there are none.
    pub(super) rest_max: f64,
}

impl Dominant {
    /// Whether some eigenvalues are not dominant (so that `R(t) = exp(B t)(I - Pi)` is not 0).
    pub(super) fn has_rest(&self) -> bool {
        self.rest_max > f64::NEG_INFINITY
    }
}

/// The dominant structure of `A` with eigenvalues `eig`, `max_re = max Re eig` and cluster
/// distance `delta`; `None` when a dominant eigenvalue is defective.
///
/// # Errors
///
/// [`AnalysisError::NoConvergence`] if an SVD fails or the projector fails its sanity check.
pub(super) fn dominant_structure(
    a: &DMatrix<f64>,
    eig: &[Complex<f64>],
    max_re: f64,
    delta: f64,
) -> Result<Option<Dominant>, AnalysisError> {
    let n = a.nrows();
    let mut parts: Vec<(f64, DMatrix<f64>)> = Vec::new();
    for g in &dominant_groups(eig, max_re, delta) {
        let Some(p) = spectral_projector(a, g.center, g.count, delta)? else {
            return Ok(None);
        };
        parts.push((g.center.im, p));
    }
    let rest_max = eig
        .iter()
        .map(|z| z.re)
        .filter(|&re| re < max_re - delta)
        .fold(f64::NEG_INFINITY, f64::max);
    let pi = if rest_max > f64::NEG_INFINITY {
        parts
            .iter()
            .fold(DMatrix::<f64>::zeros(n, n), |acc, (_, p)| acc + p)
    } else {
        DMatrix::<f64>::identity(n, n)
    };
    check_projector(a, &pi)?;
    let freqs: Vec<Complex<f64>> = parts
        .iter()
        .filter(|(w, _)| *w > 0.0)
        .map(|(w, _)| Complex::new(*w, 0.0))
        .collect();
    let kind = match cluster(&freqs, delta).len() {
        0 => DominantKind::Real,
        1 => DominantKind::Periodic,
        _ => DominantKind::QuasiPeriodic,
    };
    Ok(Some(Dominant {
        parts,
        pi,
        freqs,
        kind,
        rest_max,
    }))
}

/// Sanity check of the projector (idempotent, commuting with `A`) before relying on it.
fn check_projector(a: &DMatrix<f64>, pi: &DMatrix<f64>) -> Result<(), AnalysisError> {
    let pin = spectral_norm(pi)?.max(1.0);
    let idem = spectral_norm(&(pi * pi - pi))?;
    let comm = spectral_norm(&(a * pi - pi * a))?;
    if idem > PROJECTOR_TOL * pin * pin || comm > PROJECTOR_TOL * pin * a.norm().max(1.0) {
        return Err(AnalysisError::NoConvergence {
            what: "spectral projector (not idempotent or not commuting with A)",
        });
    }
    Ok(())
}

//! Exponential bound constants `||exp(A t)||_2 <= a exp(-lambda t)` for all `t >= 0` (the
//! `a_mi, lambda_mi` of Lemma 4), under two conventions.
//!
//! # `lyapunov` convention
//!
//! From a pair `(P, Q)` with `A^T P + P A = -Q`, `P, Q > 0`, the function `V = x^T P x` obeys
//! `V' = -x^T Q x <= -(lambda_min(Q) / lambda_max(P)) V`, hence
//!
//! ```text
//! lambda = lambda_min(Q) / (2 lambda_max(P)),      a = sqrt(lambda_max(P) / lambda_min(P)).
//! ```
//!
//! [`lyapunov_bound`] returns [`Constant::Undefined`] for both when `P` or `Q` is not positive
//! definite.
//!
//! # `spectral` convention
//!
//! `lambda = -max Re eig(A)` (the best possible rate) and `a = sup_{t >= 0} phi(t)` with
//! `phi(t) = ||exp(B t)||_2`, `B = A + lambda I` (the smallest admissible `a` for that rate).
//! [`spectral_bound`] computes this supremum with a certified bracket `[a_lower, a]`:
//!
//! 1. **Dominant structure.** The eigenvalues with `Re >= max Re - delta` (`delta = cluster_tol *
//!    max(1, ||A||_F)`) are grouped (single linkage at distance `delta`; conjugate pairs are
//!    handled through the upper half-plane). For each group with centre `mu` and size `m`, the
//!    real matrix `N = A - mu I` (or `N = (A - mu I)(A - conj(mu) I)` for a complex pair, whose
//!    kernel is the real invariant subspace of the pair) has a kernel of dimension `k = m` (or
//!    `2m`) exactly when the eigenvalue is semisimple; the dimension is read off a Jacobi SVD of
//!    `N` (singular values `<= delta`, scaled by `||A|| + |mu|` for pairs). If it is below `k`,
//!    the dominant eigenvalue has a Jordan block of size > 1: `phi(t)` grows like a polynomial
//!    and no finite `a` exists, which is reported as [`Constant::Unbounded`]
//!    ([`DominantKind::Defective`]). Eigenvalues closer than `delta` count as one, so a matrix
//!    within about `delta` of a defective one is reported as defective (its true `a` is then
//!    huge, of the order of `1 / delta`).
//! 2. **Asymptotic part.** Otherwise the spectral projector `Pi` onto the dominant invariant
//!    subspace is `sum_k V_k (W_k^T V_k)^-1 W_k^T` with `V_k`, `W_k` orthonormal bases of
//!    `ker N_k` and `ker N_k^T` (checked to be idempotent and to commute with `A`),
//!    and `exp(B t) = D(t) + R(t)` with `D(t) = exp(B t) Pi` almost periodic and `R(t) =
//!    exp(B t)(I - Pi) -> 0`. `L = sup_t ||D(t)||` equals `limsup_{t -> oo} phi(t)` and is a
//!    lower bound of `a`: `||Pi||` when the dominant eigenvalues are real
//!    ([`DominantKind::Real`]); the maximum over one period, by the branch and bound below, when
//!    they are one complex pair, possibly with a real one ([`DominantKind::Periodic`]); with
//!    several distinct frequencies ([`DominantKind::QuasiPeriodic`]) a sampled lower bound and the
//!    triangle-inequality upper bound `sum_k sup ||D_k||`.
//! 3. **Stopping horizon with proof.** With `h` doubled until `rho = ||R(h)|| <= 1/2` and `M_h >=
//!    sup_{[0, h]} ||R||` (branch and bound), the semigroup property `R(k h + s) = R(h)^k R(s)`
//!    gives `sup_{s >= 0} ||R(s)|| <= M_h` and `sup_{s >= T} ||R(s)|| <= M_h ||R(T)||`. `T` is
//!    doubled until `eps = M_h ||R(T)|| <= rel_tol L / 2` (or, for nearly defective matrices
//!    whose projector carries visible rounding, until `eps` stops decreasing); then
//!    `phi(t) <= L + eps` for all `t >= T`.
//! 4. **Branch and bound on `[0, T]`.** On an interval `[t, t + d]` with `E = exp(B t)`:
//!    `exp(B (t + s)) = E + s B E + sum_{k >= 2} s^k B^{k-2} (B^2 E) / k!`, the norm of the
//!    linear part is convex in `s`, so
//!    `phi <= max(||E||, ||E + d B E||) + ||B^2 E|| (e^{d b} - 1 - d b) / b^2` with `b = ||B||_2`
//!    (second-order tight, and the remainder vanishes with `R(t)` when the dominant eigenvalues
//!    are real, since then `B Pi = 0`); also `phi <= e^{w d} ||E||` with `w` the logarithmic norm
//!    `lambda_max((B + B^T)/2)`, and `phi <= L + e^{w d} ||E (I - Pi)||`. Intervals whose bound
//!    exceeds `(1 + rel_tol)` times the best value found are bisected best-first (children reuse
//!    `exp(B d / 2)` from a per-depth cache), the rest are discarded.
//!
//! The result `a` is the certified upper end of the bracket (the admissible constant), `a_lower`
//! the largest value of `phi` actually found (or `L`); `converged` says that they agree to
//! `4 rel_tol` relative. "Certified" is modulo floating-point rounding in `exp`, the SVDs and the
//! computed projector.
//!
//! # Code layout
//!
//! One private file per stage: `jordan` (dominant groups, the defectiveness check and each
//! group's projector), `structure` (`Pi`, its check, the [`DominantKind`]), `limit` (step 2),
//! `horizon` (step 3), `branch` (the branch and bound of step 4, also used by steps 2 and 3),
//! `assemble` (the [`SpectralBound`]) and `lyapunov` (the other convention).

mod assemble;
mod branch;
mod horizon;
mod jordan;
mod limit;
mod lyapunov;
mod structure;
#[cfg(test)]
mod tests;

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

pub use self::lyapunov::{LyapunovBound, lyapunov_bound};
use crate::AnalysisError;
use crate::constant::Constant;
use crate::linalg::{check_square, eig_complex};
use assemble::{Assembly, defective};
use branch::{Gen, Tail};
use horizon::stopping_horizon;
use limit::limit_bracket;
use structure::dominant_structure;

/// Settings of [`spectral_bound`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SupOptions {
    /// Relative accuracy of the supremum: the bracket `[a_lower, a]` has relative width about
    /// this (default `1e-9`).
    pub rel_tol: f64,
    /// Eigenvalues closer than `cluster_tol * max(1, ||A||_F)` count as one (dominance, Jordan
    /// structure, frequencies); default `1e-6`, about `sqrt` of the perturbation that splits a
    /// Jordan block computed in double precision.
    pub cluster_tol: f64,
    /// Budget of matrix evaluations per branch-and-bound run (default `500_000`); when exhausted
    /// the bracket is returned as it stands, with `converged = false`.
    pub max_evaluations: usize,
}

impl Default for SupOptions {
    fn default() -> Self {
        Self {
            rel_tol: 1e-9,
            cluster_tol: 1e-6,
            max_evaluations: 500_000,
        }
    }
}

impl SupOptions {
    /// Checks the ranges: `rel_tol` in `[1e-14, 0.1]`, `cluster_tol` in `[1e-14, 1e-2]`,
    /// `max_evaluations >= 1`.
    ///
    /// # Errors
    ///
    /// [`AnalysisError::InvalidParameter`] naming the setting.
    pub fn validate(&self) -> Result<(), AnalysisError> {
        if !(1e-14..=0.1).contains(&self.rel_tol) {
            return Err(AnalysisError::InvalidParameter {
                name: "rel_tol",
                value: self.rel_tol,
                reason: "must lie in [1e-14, 0.1]",
            });
        }
        if !(1e-14..=1e-2).contains(&self.cluster_tol) {
            return Err(AnalysisError::InvalidParameter {
                name: "cluster_tol",
                value: self.cluster_tol,
                reason: "must lie in [1e-14, 1e-2]",
            });
        }
        if self.max_evaluations == 0 {
            return Err(AnalysisError::InvalidParameter {
                name: "max_evaluations",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        Ok(())
    }
}

/// How the dominant eigenvalues (those with the largest real part) are arranged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DominantKind {
    /// All dominant eigenvalues are real and semisimple: `exp(B t) -> Pi`.
    Real,
    /// One semisimple complex pair (possibly with a real dominant eigenvalue): `exp(B t)`
    /// approaches a periodic function.
    Periodic,
    /// Several distinct dominant frequencies: the limit is quasi-periodic and the bracket may be
    /// wider than the tolerance.
    QuasiPeriodic,
    /// A dominant eigenvalue is defective (nontrivial Jordan block): no finite `a` exists.
    Defective,
}

/// The `spectral` convention: `lambda = -max Re eig(A)`, `a = sup_t ||exp(A t)|| e^{lambda t}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpectralBound {
    /// Certified upper end of the bracket on the supremum (the constant to use);
    /// [`Constant::Unbounded`] for a defective dominant eigenvalue, [`Constant::Undefined`] if no
    /// finite upper bound could be certified.
    pub a: Constant,
    /// `-max Re eig(A)` (1/s for a time in s). Negative when `A` is not Hurwitz.
    pub lambda: f64,
    /// Largest value of `||exp(A t)|| e^{lambda t}` found, or its limit (absent when unbounded).
    pub a_lower: Option<f64>,
    /// Structure of the dominant eigenvalues.
    pub dominant: DominantKind,
    /// `a` and `a_lower` agree to `4 rel_tol` relative.
    pub converged: bool,
    /// Matrix evaluations spent.
    pub evaluations: usize,
}

/// The `spectral` convention for `A`: `lambda = -max Re eig(A)` and a certified bracket on
/// `a = sup_{t >= 0} ||exp(A t)||_2 e^{lambda t}`; see the module docs for the method.
///
/// # Errors
///
/// Validation errors for bad input or options; [`AnalysisError::NoConvergence`] if a
/// decomposition fails.
pub fn spectral_bound(a: &DMatrix<f64>, opts: &SupOptions) -> Result<SpectralBound, AnalysisError> {
    opts.validate()?;
    let n = check_square("A", a)?;
    let eig = eig_complex("A", a)?;
    let max_re = eig.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
    let lambda = -max_re;
    let delta = opts.cluster_tol * a.norm().max(1.0);
    let id = DMatrix::<f64>::identity(n, n);
    let b = a + &id * lambda;

    // 1. Dominant structure and projectors.
    let Some(dom) = dominant_structure(a, &eig, max_re, delta)? else {
        return Ok(defective(lambda));
    };
    let gen_ = Gen::new(&b, opts.max_evaluations)?;
    let mut evaluations = 0usize;
    let tol = opts.rel_tol;

    // 2. L = sup_t ||D(t)||, bracketed.
    let (l_low, l_up) = limit_bracket(&gen_, &dom, tol, &mut evaluations)?;
    let result = Assembly {
        lambda,
        dominant: dom.kind,
        rel_tol: tol,
    };
    if !dom.has_rest() {
        // exp(B t) = D(t): a = L.
        return Ok(result.finish(l_low.max(1.0), l_up.max(1.0), evaluations));
    }

    // 3. Stopping horizon.
    let c = &id - &dom.pi;
    let gap = max_re - dom.rest_max;
    let horizon = stopping_horizon(&gen_, &c, gap, l_low, tol, &mut evaluations)?;

    // 4. Branch and bound on [0, T].
    let tail = Tail { c: &c, l_up };
    let main = gen_.sup(
        &id,
        horizon.t_end,
        Some(&tail),
        l_low,
        tol,
        &mut evaluations,
    )?;
    let lower = main.best.max(l_low);
    let upper = if horizon.certified {
        main.upper.max(l_up + horizon.eps)
    } else {
        f64::INFINITY
    };
    Ok(result.finish(lower, upper, evaluations))
}

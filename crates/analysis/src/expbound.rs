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

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use nalgebra::{Complex, DMatrix};
use serde::{Deserialize, Serialize};

use crate::AnalysisError;
use crate::constant::Constant;
use crate::linalg::{
    MAX_EXPM_NORM, check_square, eig_complex, expm, jacobi_svd, one_norm, spectral_norm,
    symmetric_eigenvalues,
};
use crate::lyapunov::SpdCheck;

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

/// A dominant eigenvalue group.
struct Group {
    center: Complex<f64>,
    count: usize,
}

/// Single-linkage clusters of `points` at distance `delta`.
fn cluster(points: &[Complex<f64>], delta: f64) -> Vec<Vec<Complex<f64>>> {
    let k = points.len();
    let mut label: Vec<usize> = (0..k).collect();
    fn root(label: &mut [usize], mut i: usize) -> usize {
        while label[i] != i {
            label[i] = label[label[i]];
            i = label[i];
        }
        i
    }
    for i in 0..k {
        for j in (i + 1)..k {
            if (points[i] - points[j]).norm() <= delta {
                let (ri, rj) = (root(&mut label, i), root(&mut label, j));
                label[ri] = rj;
            }
        }
    }
    let mut groups: Vec<(usize, Vec<Complex<f64>>)> = Vec::new();
    for (i, &p) in points.iter().enumerate() {
        let r = root(&mut label, i);
        match groups.iter_mut().find(|(g, _)| *g == r) {
            Some((_, v)) => v.push(p),
            None => groups.push((r, vec![p])),
        }
    }
    groups.into_iter().map(|(_, v)| v).collect()
}

fn dominant_groups(eig: &[Complex<f64>], max_re: f64, delta: f64) -> Vec<Group> {
    let dom = eig.iter().filter(|z| z.re >= max_re - delta);
    let real: Vec<Complex<f64>> = dom
        .clone()
        .filter(|z| z.im.abs() <= delta)
        .copied()
        .collect();
    let upper: Vec<Complex<f64>> = dom.filter(|z| z.im > delta).copied().collect();
    let mut out = Vec::new();
    for g in cluster(&real, delta) {
        let re = g.iter().map(|z| z.re).sum::<f64>() / g.len() as f64;
        out.push(Group {
            center: Complex::new(re, 0.0),
            count: g.len(),
        });
    }
    for g in cluster(&upper, delta) {
        let c = g.iter().sum::<Complex<f64>>() / g.len() as f64;
        out.push(Group {
            center: c,
            count: g.len(),
        });
    }
    out
}

/// The real spectral projector onto the invariant subspace of `mu` (and of `conj(mu)` when
/// `Im mu > 0`), each of algebraic multiplicity `m`, along the other eigenvalues; `None` when
/// the eigenvalue is (numerically) defective.
///
/// Works in real arithmetic: with `N = A - mu I` for real `mu` and `N = (A - mu I)(A - conj(mu)
/// I) = A^2 - 2 Re(mu) A + |mu|^2 I` for a complex one, the eigenvalue is semisimple iff
/// `dim ker N` equals the algebraic multiplicity `k` (`m`, or `2m` for a pair). Then with
/// orthonormal bases `V` of `ker N` and `W` of `ker N^T` (the last singular vectors of `N`),
/// `Pi = V (W^T V)^-1 W^T`.
fn spectral_projector(
    a: &DMatrix<f64>,
    mu: Complex<f64>,
    m: usize,
    delta: f64,
) -> Result<Option<DMatrix<f64>>, AnalysisError> {
    let n = a.nrows();
    let id = DMatrix::<f64>::identity(n, n);
    let (nmat, k, tol) = if mu.im > 0.0 {
        let q = a * a - a * (2.0 * mu.re) + &id * mu.norm_sqr();
        (q, 2 * m, delta * (spectral_norm(a)? + mu.norm()).max(1.0))
    } else {
        (a - &id * mu.re, m, delta)
    };
    if k == 0 || k > n {
        return Ok(None);
    }
    // Right singular vectors of N (Jacobi SVD, ascending from the end) and of N^T (the left
    // singular vectors of N).
    let (sv, vr) = jacobi_svd(&nmat)?;
    let geometric = sv.iter().filter(|&&s| s <= tol).count();
    if geometric < k {
        return Ok(None);
    }
    let (_, vl) = jacobi_svd(&nmat.transpose())?;
    let v: DMatrix<f64> = vr.columns(n - k, k).into_owned();
    let w: DMatrix<f64> = vl.columns(n - k, k).into_owned();
    let g = w.transpose() * &v;
    // V and W have orthonormal columns, so the singular values of G lie in [0, 1]; a tiny one
    // means an eigenvalue condition number near 1/sqrt(eps): numerically defective.
    let (gsv, _) = jacobi_svd(&g)?;
    let gmin = gsv.last().copied().unwrap_or(0.0);
    if gmin <= f64::EPSILON.sqrt() {
        return Ok(None);
    }
    let Some(x) = g.lu().solve(&w.transpose()) else {
        return Ok(None);
    };
    Ok(Some(v * x))
}

/// `(e^x - 1 - x) / x^2` for `x >= 0` (`1/2` at 0): the Taylor tail factor.
fn taylor2(x: f64) -> f64 {
    if x < 1e-4 {
        0.5 + x / 6.0
    } else {
        (x.exp_m1() - x) / (x * x)
    }
}

/// `exp(B t)`, refusing arguments whose norm is beyond [`MAX_EXPM_NORM`].
fn exp_bt(b: &DMatrix<f64>, t: f64) -> Result<DMatrix<f64>, AnalysisError> {
    expm(&(b * t))
}

/// A branch-and-bound interval `[t, t + delta]` with `m = M(t)`.
struct Seg {
    ub: f64,
    t: f64,
    delta: f64,
    depth: usize,
    phi: f64,
    m: DMatrix<f64>,
}

impl PartialEq for Seg {
    fn eq(&self, other: &Self) -> bool {
        self.ub.total_cmp(&other.ub) == Ordering::Equal
    }
}
impl Eq for Seg {}
impl PartialOrd for Seg {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Seg {
    fn cmp(&self, other: &Self) -> Ordering {
        self.ub.total_cmp(&other.ub)
    }
}

/// The tail bound `||exp(B t)|| <= l_up + ||exp(B t) c||` used in the main run.
struct Tail<'a> {
    c: &'a DMatrix<f64>,
    l_up: f64,
}

/// The generator `B` and its norms.
struct Gen<'a> {
    b: &'a DMatrix<f64>,
    /// `||B||_2`.
    norm: f64,
    /// Logarithmic norm `lambda_max((B + B^T) / 2)`.
    log_norm: f64,
    max_evaluations: usize,
}

struct Sup {
    /// Largest `||M(t)||` found.
    best: f64,
    /// Certified upper bound of `sup_{[0, t_end]} ||M(t)||`.
    upper: f64,
}

impl Gen<'_> {
    fn seg(
        &self,
        t: f64,
        delta: f64,
        depth: usize,
        m: DMatrix<f64>,
        phi: f64,
        tail: Option<&Tail<'_>>,
    ) -> Result<Seg, AnalysisError> {
        let bm = self.b * &m;
        let lin_end = spectral_norm(&(&m + &bm * delta))?;
        let b2m = spectral_norm(&(self.b * &bm))?;
        let rem = if b2m > 0.0 {
            b2m * delta * delta * taylor2(delta * self.norm)
        } else {
            0.0
        };
        let growth = (self.log_norm * delta).exp();
        let mut ub = phi.max(lin_end) + rem;
        if phi > 0.0 {
            ub = ub.min(growth * phi);
        }
        if let Some(tail) = tail {
            let r = spectral_norm(&(&m * tail.c))?;
            let tb = if r > 0.0 {
                tail.l_up + growth * r
            } else {
                tail.l_up
            };
            ub = ub.min(tb);
        }
        let ub = if ub.is_nan() {
            f64::INFINITY
        } else {
            ub.max(phi)
        };
        Ok(Seg {
            ub,
            t,
            delta,
            depth,
            phi,
            m,
        })
    }

    /// Branch and bound for `sup_{t in [0, t_end]} ||exp(B t) m0||`.
    fn sup(
        &self,
        m0: &DMatrix<f64>,
        t_end: f64,
        tail: Option<&Tail<'_>>,
        floor: f64,
        rel_tol: f64,
        evaluations: &mut usize,
    ) -> Result<Sup, AnalysisError> {
        let phi0 = spectral_norm(m0)?;
        let mut best = phi0;
        if t_end.partial_cmp(&0.0) != Some(Ordering::Greater) {
            return Ok(Sup { best, upper: phi0 });
        }
        let n0 = (t_end * self.norm).ceil().clamp(1.0, 4096.0) as usize;
        let delta0 = t_end / n0 as f64;
        let mut heap = BinaryHeap::new();
        let mut discarded = f64::NEG_INFINITY;
        let mut threshold = best.max(floor) * (1.0 + rel_tol);
        for j in 0..=n0 {
            let t = if j == n0 { t_end } else { j as f64 * delta0 };
            let m = exp_bt(self.b, t)? * m0;
            *evaluations += 1;
            let phi = spectral_norm(&m)?;
            best = best.max(phi);
            threshold = best.max(floor) * (1.0 + rel_tol);
            if j < n0 {
                let s = self.seg(t, delta0, 0, m, phi, tail)?;
                if s.ub <= threshold {
                    discarded = discarded.max(s.ub);
                } else {
                    heap.push(s);
                }
            }
        }
        // steps[d] = exp(B delta0 / 2^(d + 1)): the half step of an interval at depth d.
        let mut steps: Vec<DMatrix<f64>> = Vec::new();
        let mut stuck = f64::NEG_INFINITY;
        let mut budget = self.max_evaluations.saturating_sub(*evaluations);
        while let Some(top) = heap.pop() {
            if top.ub <= threshold {
                discarded = discarded.max(top.ub);
                heap.clear();
                break;
            }
            if budget == 0 {
                stuck = stuck.max(top.ub);
                break;
            }
            let half = top.delta / 2.0;
            if half <= 4.0 * f64::EPSILON * top.t.abs().max(1.0) || top.depth >= 200 {
                stuck = stuck.max(top.ub);
                continue;
            }
            while steps.len() <= top.depth {
                let k = steps.len() as i32;
                steps.push(exp_bt(self.b, delta0 * 0.5_f64.powi(k + 1))?);
            }
            let mid = &steps[top.depth] * &top.m;
            *evaluations += 1;
            budget -= 1;
            let phi_mid = spectral_norm(&mid)?;
            best = best.max(phi_mid);
            threshold = best.max(floor) * (1.0 + rel_tol);
            let left = self.seg(top.t, half, top.depth + 1, top.m, top.phi, tail)?;
            let right = self.seg(top.t + half, half, top.depth + 1, mid, phi_mid, tail)?;
            for s in [left, right] {
                if s.ub <= threshold {
                    discarded = discarded.max(s.ub);
                } else {
                    heap.push(s);
                }
            }
        }
        let remaining = heap.peek().map_or(f64::NEG_INFINITY, |s| s.ub);
        let upper = discarded.max(stuck).max(remaining).max(best);
        Ok(Sup { best, upper })
    }
}

fn defective(lambda: f64) -> SpectralBound {
    SpectralBound {
        a: Constant::Unbounded,
        lambda,
        a_lower: None,
        dominant: DominantKind::Defective,
        converged: true,
        evaluations: 0,
    }
}

/// Relative accuracy demanded of the computed spectral projector (idempotency, commutation).
const PROJECTOR_TOL: f64 = 1e-6;

/// Relative tolerance of the auxiliary bound `M_h >= sup_{[0, h]} ||R||` (only an upper bound is
/// needed, so a coarse one suffices).
const AUX_TOL: f64 = 1e-3;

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
    let groups = dominant_groups(&eig, max_re, delta);
    let mut parts: Vec<(f64, DMatrix<f64>)> = Vec::new();
    for g in &groups {
        let Some(p) = spectral_projector(a, g.center, g.count, delta)? else {
            return Ok(defective(lambda));
        };
        parts.push((g.center.im, p));
    }
    let rest_max = eig
        .iter()
        .map(|z| z.re)
        .filter(|&re| re < max_re - delta)
        .fold(f64::NEG_INFINITY, f64::max);
    let has_rest = rest_max > f64::NEG_INFINITY;
    let pi = if has_rest {
        parts
            .iter()
            .fold(DMatrix::<f64>::zeros(n, n), |acc, (_, p)| acc + p)
    } else {
        id.clone()
    };
    // Sanity check of the projector (idempotent, commuting with A) before relying on it.
    let pin = spectral_norm(&pi)?.max(1.0);
    let idem = spectral_norm(&(&pi * &pi - &pi))?;
    let comm = spectral_norm(&(a * &pi - &pi * a))?;
    if idem > PROJECTOR_TOL * pin * pin || comm > PROJECTOR_TOL * pin * a.norm().max(1.0) {
        return Err(AnalysisError::NoConvergence {
            what: "spectral projector (not idempotent or not commuting with A)",
        });
    }
    let freqs: Vec<Complex<f64>> = parts
        .iter()
        .filter(|(w, _)| *w > 0.0)
        .map(|(w, _)| Complex::new(*w, 0.0))
        .collect();
    let distinct = cluster(&freqs, delta).len();
    let dominant = match distinct {
        0 => DominantKind::Real,
        1 => DominantKind::Periodic,
        _ => DominantKind::QuasiPeriodic,
    };

    let sym = symmetric_eigenvalues(&b)?;
    let gen_ = Gen {
        b: &b,
        norm: spectral_norm(&b)?,
        log_norm: sym.last().copied().unwrap_or(0.0),
        max_evaluations: opts.max_evaluations,
    };
    let mut evaluations = 0usize;
    let tol = opts.rel_tol;

    // 2. L = sup_t ||D(t)||, bracketed.
    let (l_low, l_up) = match dominant {
        DominantKind::Real | DominantKind::Defective => {
            let v = spectral_norm(&pi)?;
            (v, v)
        }
        DominantKind::Periodic => {
            let w = freqs.iter().map(|z| z.re).fold(0.0, f64::max);
            let s = gen_.sup(
                &pi,
                std::f64::consts::TAU / w,
                None,
                0.0,
                tol,
                &mut evaluations,
            )?;
            (s.best, s.upper)
        }
        DominantKind::QuasiPeriodic => {
            let mut up = 0.0;
            let mut longest: f64 = 0.0;
            for (w, p) in &parts {
                if *w > 0.0 {
                    let period = std::f64::consts::TAU / w;
                    longest = longest.max(period);
                    up += gen_.sup(p, period, None, 0.0, tol, &mut evaluations)?.upper;
                } else {
                    up += spectral_norm(p)?;
                }
            }
            let low = gen_
                .sup(&pi, 20.0 * longest, None, 0.0, tol, &mut evaluations)?
                .best;
            (low, up.max(low))
        }
    };

    let finish = |lower: f64, upper: f64, evaluations: usize| {
        let a = Constant::from_f64(upper);
        let converged = upper.is_finite() && upper - lower <= 4.0 * tol * lower;
        SpectralBound {
            a: if upper.is_finite() {
                a
            } else {
                Constant::Undefined
            },
            lambda,
            a_lower: Some(lower),
            dominant,
            converged,
            evaluations,
        }
    };

    if !has_rest {
        // exp(B t) = D(t): a = L.
        return Ok(finish(l_low.max(1.0), l_up.max(1.0), evaluations));
    }

    // 3. Stopping horizon.
    let c = &id - &pi;
    let gap = max_re - rest_max;
    let bnorm1 = one_norm(&b);
    let fits = |t: f64| bnorm1 * t <= MAX_EXPM_NORM;
    let mut h = 1.0 / gap;
    let mut certified = false;
    for _ in 0..64 {
        if !fits(h) {
            break;
        }
        if spectral_norm(&(exp_bt(&b, h)? * &c))? <= 0.5 {
            certified = true;
            break;
        }
        h *= 2.0;
    }
    let mut t_end = h.min(MAX_EXPM_NORM / bnorm1.max(1e-300));
    let mut eps = f64::INFINITY;
    if certified {
        let m_h = gen_.sup(&c, h, None, 0.0, AUX_TOL, &mut evaluations)?.upper;
        // In exact arithmetic ||R(2t)|| <= ||R(t)||^2 < 1 for t >= h, so each doubling squares
        // the bound; when the computed value stops decreasing, rounding in Pi has been reached
        // and the smallest value found is used (a looser but still valid tail bound).
        let target = 0.5 * tol * l_low.max(1.0);
        let mut t = t_end;
        for _ in 0..64 {
            if !fits(t) {
                break;
            }
            let e = m_h * spectral_norm(&(exp_bt(&b, t)? * &c))?;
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
        certified = eps.is_finite();
    }

    // 4. Branch and bound on [0, T].
    if !certified {
        t_end = t_end.min(64.0 * h);
    }
    let tail = Tail { c: &c, l_up };
    let main = gen_.sup(&id, t_end, Some(&tail), l_low, tol, &mut evaluations)?;
    let lower = main.best.max(l_low);
    let upper = if certified {
        main.upper.max(l_up + eps)
    } else {
        f64::INFINITY
    };
    Ok(finish(lower, upper, evaluations))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::dmatrix;

    /// Accuracy demanded of `a` against closed forms (the default `rel_tol` is 1e-9).
    const A_TOL: f64 = 1e-8;

    fn bound(a: &DMatrix<f64>) -> SpectralBound {
        spectral_bound(a, &SupOptions::default()).unwrap()
    }

    #[test]
    fn diagonal_matrices_have_a_one() {
        // Normal matrices: ||exp(A t)|| = e^{max Re eig t}, so a = 1 exactly.
        for a in [
            dmatrix![-1.0, 0.0; 0.0, -2.0],
            dmatrix![-3.0],
            dmatrix![-1.0, 0.0, 0.0; 0.0, -1.0, 0.0; 0.0, 0.0, -7.0],
            dmatrix![0.5, 0.0; 0.0, -2.0],
        ] {
            let s = bound(&a);
            assert_relative_eq!(s.a.value().unwrap(), 1.0, max_relative = A_TOL);
            assert!(s.converged && s.dominant == DominantKind::Real);
        }
        assert_relative_eq!(bound(&dmatrix![0.5, 0.0; 0.0, -2.0]).lambda, -0.5);
    }

    #[test]
    fn non_normal_triangular_sup_at_infinity() {
        // A = [[-1, c], [0, -2]], lambda = 1: exp(A t) e^t = [[1, c (1 - s)], [0, s]], s = e^-t.
        // (1 + c^2) I - M^T M has (1,1) entry c^2 >= 0 and determinant
        // c^2 s ((1 + c^2)(2 - s) - s) >= 0 on s in [0, 1], so ||M|| <= sqrt(1 + c^2), with
        // equality in the limit s -> 0: a = sqrt(1 + c^2), approached but never attained.
        for c in [0.5, 3.0, 20.0] {
            let s = bound(&dmatrix![-1.0, c; 0.0, -2.0]);
            let exact = (1.0_f64 + c * c).sqrt();
            assert_relative_eq!(s.a.value().unwrap(), exact, max_relative = A_TOL);
            assert!(s.a.value().unwrap() >= exact * (1.0 - 1e-12));
            assert!(s.a_lower.unwrap() <= exact * (1.0 + 1e-12));
            assert_relative_eq!(s.lambda, 1.0, epsilon = 1e-14);
            assert!(s.converged);
        }
    }

    #[test]
    fn rotation_like_periodic_case() {
        // A = [[-1, 4], [-1, -1]]: eigenvalues -1 +- 2i, B = A + I = S [[0, 2], [-2, 0]] S^-1
        // with S = diag(2, 1), so exp(B t) = S Rot(2t) S^-1 and sup ||.|| = cond(S) = 2, attained
        // at 2t = pi/2 (exp(B pi/4) = [[0, 2], [-1/2, 0]]).
        let s = bound(&dmatrix![-1.0, 4.0; -1.0, -1.0]);
        assert_relative_eq!(s.a.value().unwrap(), 2.0, max_relative = A_TOL);
        assert_relative_eq!(s.lambda, 1.0, epsilon = 1e-14);
        assert_eq!(s.dominant, DominantKind::Periodic);
        assert!(s.converged);
    }

    #[test]
    fn quasi_periodic_gives_a_valid_bracket() {
        // blockdiag([[-1, 4], [-1, -1]], [[-1, 9], [-1, -1]]): eigenvalues -1 +- 2i and -1 +- 3i.
        // Each block is S_k Rot S_k^-1 + (-1) I with S_k = diag(2, 1), diag(3, 1) (see the
        // periodic test), and the norm of a block-diagonal matrix is the largest block norm, so
        // a = max(cond S_1, cond S_2) = 3. With two distinct dominant frequencies the method only
        // brackets the limit: a_lower <= 3 <= a, the upper end from the triangle inequality.
        let a = dmatrix![
            -1.0, 4.0, 0.0, 0.0;
            -1.0, -1.0, 0.0, 0.0;
            0.0, 0.0, -1.0, 9.0;
            0.0, 0.0, -1.0, -1.0
        ];
        let s = bound(&a);
        assert_eq!(s.dominant, DominantKind::QuasiPeriodic);
        let upper = s.a.value().unwrap();
        let lower = s.a_lower.unwrap();
        assert!(lower <= 3.0 * (1.0 + 1e-12) && upper >= 3.0 * (1.0 - 1e-12));
        assert_relative_eq!(lower, 3.0, max_relative = A_TOL);
        assert!(upper <= 5.0 * (1.0 + 1e-8));
    }

    #[test]
    fn interior_maximum_against_brute_force() {
        // A = diag(-1, [[-2, c], [0, -3]]), lambda = 1: the 2x2 block contributes
        // e^t [[e^-2t, c (e^-2t - e^-3t)], [0, e^-3t]] whose norm peaks at finite t and then
        // decays; for c = 50 the peak (~ 12.5) dominates the limit 1. Reference: an independent
        // dense grid (step 2.5e-4 on [0, 5]) refined by golden-section search.
        let c = 50.0;
        let a = dmatrix![-1.0, 0.0, 0.0; 0.0, -2.0, c; 0.0, 0.0, -3.0];
        let phi = |t: f64| {
            let e = (a.clone() * t).exp() * t.exp();
            spectral_norm(&e).unwrap()
        };
        let (mut best_t, mut best) = (0.0, 0.0);
        for k in 0..=20_000 {
            let t = k as f64 * 2.5e-4;
            let v = phi(t);
            if v > best {
                best = v;
                best_t = t;
            }
        }
        let (mut lo, mut hi) = (best_t - 2.5e-4, best_t + 2.5e-4);
        let g = (5.0_f64.sqrt() - 1.0) / 2.0;
        for _ in 0..100 {
            let x1 = hi - g * (hi - lo);
            let x2 = lo + g * (hi - lo);
            if phi(x1) > phi(x2) {
                hi = x2;
            } else {
                lo = x1;
            }
        }
        let reference = phi(0.5 * (lo + hi)).max(best);
        let s = bound(&a);
        assert_relative_eq!(s.a.value().unwrap(), reference, max_relative = A_TOL);
        assert!(s.a_lower.unwrap() <= reference * (1.0 + 1e-12));
        assert!(s.converged);
    }

    #[test]
    fn defective_dominant_eigenvalue_is_unbounded() {
        // Jordan block: exp(J t) e^t = [[1, t], [0, 1]], unbounded in t.
        let s = bound(&dmatrix![-1.0, 1.0; 0.0, -1.0]);
        assert_eq!(s.a, Constant::Unbounded);
        assert_eq!(s.dominant, DominantKind::Defective);
        // The same block hidden by a similarity (the computed eigenvalues split by ~1e-8).
        let t = dmatrix![1.0, 2.0, 0.5; -0.3, 1.0, 0.7; 0.2, -0.4, 1.5];
        let j = dmatrix![-1.0, 1.0, 0.0; 0.0, -1.0, 0.0; 0.0, 0.0, -3.0];
        let a = &t * j * t.clone().try_inverse().unwrap();
        assert_eq!(bound(&a).a, Constant::Unbounded);
        // A Jordan block that is not dominant does not matter: a is finite.
        let a = dmatrix![-1.0, 0.0, 0.0; 0.0, -2.0, 1.0; 0.0, 0.0, -2.0];
        let s = bound(&a);
        assert!(matches!(s.a, Constant::Finite(_)) && s.converged);
        // Complex defective pair: blockdiag of [[-1, 2], [-2, -1]] repeated with coupling I.
        let a = dmatrix![
            -1.0, 2.0, 1.0, 0.0;
            -2.0, -1.0, 0.0, 1.0;
            0.0, 0.0, -1.0, 2.0;
            0.0, 0.0, -2.0, -1.0
        ];
        assert_eq!(bound(&a).a, Constant::Unbounded);
    }

    #[test]
    fn bound_holds_on_a_grid() {
        // Validity: ||exp(A t)|| <= a e^{-lambda t} at every grid point, for a mixed matrix.
        let a = dmatrix![-0.5, 3.0, 0.0; -1.0, -0.5, 2.0; 0.0, 0.0, -4.0];
        let s = bound(&a);
        let aa = s.a.value().unwrap();
        for k in 0..2000 {
            let t = k as f64 * 0.01;
            let v = spectral_norm(&(a.clone() * t).exp()).unwrap();
            assert!(v <= aa * (-s.lambda * t).exp() * (1.0 + 1e-12));
        }
        assert!(s.converged);
    }
}

//! The set of regions: the constants of Lemma 4, the dwell time (26) of Theorem 10, the
//! tracking-error bound (27) and the projection constant `c` of (31).

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::constant::{Constant, rows};
use crate::linalg::{check_shape, spectral_norm};
use crate::matching::Matching;
use crate::region::{AnalysisOptions, RegionAnalysis, RegionInput, analyze_region};
use crate::{AnalysisError, Warning};

/// Which convention for the bound constants `a_mi, lambda_mi`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Convention {
    /// `lambda = -max Re eig(A_mi)`, `a` the supremum ([`crate::expbound::spectral_bound`]).
    Spectral,
    /// `lambda = lambda_min(Q)/(2 lambda_max(P))`, `a = sqrt(cond(P))`
    /// ([`crate::expbound::lyapunov_bound`]).
    Lyapunov,
}

/// The dwell time (26) at one `kappa`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DwellTime {
    /// `kappa > 0`.
    pub kappa: f64,
    /// `T_d = alpha (1 + kappa) ln(1 + mu Delta A_m)`, in the time unit of `A_m` (s).
    pub t_d: Constant,
}

/// The set-level constants of Lemma 4 / Theorem 10 under one convention.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetBounds {
    /// `a_m = max_i a_mi`.
    pub a_m: Constant,
    /// `lambda_m = min_i lambda_mi` (1/s).
    pub lambda_m: Constant,
    /// `mu = a_m^2 / (lambda_m beta) max_i ||P_mi||_2` (eq. (4)); [`Constant::Undefined`] unless
    /// `lambda_m > 0` and `beta > 0`.
    pub mu: Constant,
    /// `T_d` for each requested `kappa`.
    pub dwell_time: Vec<DwellTime>,
}

/// The set-level constants under both conventions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetBoundsPair {
    /// From the `spectral` region constants.
    pub spectral: SetBounds,
    /// From the `lyapunov` region constants.
    pub lyapunov: SetBounds,
}

/// The analysis of a set of regions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Analysis {
    /// Per-region results, in input order (index from 1).
    pub regions: Vec<RegionAnalysis>,
    /// `alpha = max_i lambda_max(P_mi)`.
    pub alpha: f64,
    /// `beta = min_i lambda_min(P_mi)`.
    pub beta: f64,
    /// `Delta A_m = max_{i,j} ||A_mi - A_mj||_2` (1/s).
    pub delta_am: f64,
    /// `max_i ||P_mi||_2`.
    pub p_norm_max: f64,
    /// The constants of Lemma 4 and the dwell times under both conventions.
    pub bounds: SetBoundsPair,
    /// Set-level warnings (region warnings are in each region).
    pub warnings: Vec<Warning>,
}

impl Analysis {
    /// The set constants under `convention`.
    #[must_use]
    pub fn set_bounds(&self, convention: Convention) -> &SetBounds {
        match convention {
            Convention::Spectral => &self.bounds.spectral,
            Convention::Lyapunov => &self.bounds.lyapunov,
        }
    }

    /// The input of [`tracking_error_bound`] from this analysis under `convention`.
    ///
    /// # Errors
    ///
    /// [`AnalysisError::NotAvailable`] when `mu` is not finite under `convention`.
    pub fn tracking_input(
        &self,
        convention: Convention,
        c: f64,
        v0: f64,
        horizon: f64,
        min_dwell: f64,
        kappa: f64,
    ) -> Result<TrackingBoundInput, AnalysisError> {
        let mu = self.set_bounds(convention).mu;
        let Some(mu) = mu.value() else {
            return Err(AnalysisError::NotAvailable {
                what: "mu",
                state: mu.state(),
            });
        };
        Ok(TrackingBoundInput {
            alpha: self.alpha,
            beta: self.beta,
            mu,
            delta_am: self.delta_am,
            c,
            v0,
            horizon,
            min_dwell,
            kappa,
        })
    }
}

/// `max` over constants: undefined if any is, else unbounded if any is, else the largest.
fn max_constant(v: impl IntoIterator<Item = Constant>) -> Constant {
    let mut out = Constant::Finite(f64::NEG_INFINITY);
    for c in v {
        out = match (out, c) {
            (Constant::Undefined, _) | (_, Constant::Undefined) => Constant::Undefined,
            (Constant::Unbounded, _) | (_, Constant::Unbounded) => Constant::Unbounded,
            (Constant::Finite(a), Constant::Finite(b)) => Constant::Finite(a.max(b)),
        };
    }
    match out {
        Constant::Finite(v) if !v.is_finite() => Constant::Undefined,
        c => c,
    }
}

/// `min` over constants: undefined if any is; unbounded entries are ignored unless all are.
fn min_constant(v: impl IntoIterator<Item = Constant>) -> Constant {
    let mut out = Constant::Unbounded;
    for c in v {
        out = match (out, c) {
            (Constant::Undefined, _) | (_, Constant::Undefined) => Constant::Undefined,
            (Constant::Unbounded, x) | (x, Constant::Unbounded) => x,
            (Constant::Finite(a), Constant::Finite(b)) => Constant::Finite(a.min(b)),
        };
    }
    out
}

/// `mu = a_m^2 / (lambda_m beta) max_i ||P_mi||_2` (Lemma 4, eq. (4)); [`Constant::Undefined`]
/// unless `lambda_m > 0` and `beta > 0` (the lemma needs exponentially stable modes and
/// positive definite `P_mi`), [`Constant::Unbounded`] when `a_m` is.
#[must_use]
pub fn lemma4_mu(a_m: Constant, lambda_m: Constant, beta: f64, p_norm_max: f64) -> Constant {
    let Some(lm) = lambda_m.value() else {
        return Constant::Undefined;
    };
    if !(lm > 0.0 && beta > 0.0 && p_norm_max.is_finite()) {
        return Constant::Undefined;
    }
    match a_m {
        Constant::Finite(a) => Constant::from_f64(a * a / (lm * beta) * p_norm_max),
        other => other,
    }
}

/// The dwell time of Theorem 10, eq. (26): `T_d = alpha (1 + kappa) ln(1 + mu Delta A_m)`.
///
/// (Lemma 4 writes `alpha / (1 - 2 sigma alpha)` for a decay rate `sigma`; `1 + kappa = 1 / (1 -
/// 2 sigma alpha)` maps one onto the other.) `T_d = 0` when `Delta A_m = 0` (no distinct modes);
/// [`Constant::Undefined`] when `mu` is, or when `kappa <= 0` or `alpha <= 0`.
#[must_use]
pub fn dwell_time(alpha: f64, mu: Constant, delta_am: f64, kappa: f64) -> Constant {
    if !(kappa > 0.0 && kappa.is_finite() && alpha > 0.0 && alpha.is_finite()) {
        return Constant::Undefined;
    }
    match mu {
        Constant::Undefined => Constant::Undefined,
        _ if delta_am <= 0.0 => Constant::Finite(0.0),
        Constant::Unbounded => Constant::Unbounded,
        Constant::Finite(m) => Constant::from_f64(alpha * (1.0 + kappa) * (m * delta_am).ln_1p()),
    }
}

/// Analyses every region and the constants of Lemma 4 and Theorem 10 for the set.
///
/// # Errors
///
/// [`AnalysisError::NoRegions`] for an empty list; [`AnalysisError::InvalidParameter`] for bad
/// options; [`AnalysisError::Region`] for bad region data; [`AnalysisError::DimensionMismatch`]
/// when regions have different state dimensions.
pub fn analyze_regions(
    regions: &[RegionInput],
    opts: &AnalysisOptions,
) -> Result<Analysis, AnalysisError> {
    opts.validate()?;
    let Some(first) = regions.first() else {
        return Err(AnalysisError::NoRegions);
    };
    let n = first.am.nrows();
    let mut out = Vec::with_capacity(regions.len());
    for (k, r) in regions.iter().enumerate() {
        let res = analyze_region(k + 1, r, opts)?;
        if r.am.nrows() != n {
            return Err(AnalysisError::DimensionMismatch {
                index: k + 1,
                n: r.am.nrows(),
                expected: n,
            });
        }
        out.push(res);
    }

    let alpha = out
        .iter()
        .filter_map(|r| r.p_eigenvalues.last().copied())
        .fold(f64::NEG_INFINITY, f64::max);
    let beta = out
        .iter()
        .filter_map(|r| r.p_eigenvalues.first().copied())
        .fold(f64::INFINITY, f64::min);
    let mut p_norm_max: f64 = 0.0;
    for r in regions {
        p_norm_max = p_norm_max.max(spectral_norm(&r.pm)?);
    }
    let mut delta_am: f64 = 0.0;
    for (i, ri) in regions.iter().enumerate() {
        for rj in &regions[i + 1..] {
            delta_am = delta_am.max(spectral_norm(&(&ri.am - &rj.am))?);
        }
    }

    let mut warnings = Vec::new();
    let mut set = |convention: Convention| {
        let (a, l): (Vec<Constant>, Vec<Constant>) = out
            .iter()
            .map(|r| match convention {
                Convention::Spectral => (
                    r.bounds.spectral.a,
                    Constant::Finite(r.bounds.spectral.lambda),
                ),
                Convention::Lyapunov => (r.bounds.lyapunov.a, r.bounds.lyapunov.lambda),
            })
            .unzip();
        let a_m = max_constant(a);
        let lambda_m = min_constant(l);
        let mu = lemma4_mu(a_m, lambda_m, beta, p_norm_max);
        if mu == Constant::Undefined {
            let reason = if matches!(lambda_m, Constant::Finite(v) if v <= 0.0) {
                "lambda_m <= 0: some A_mi is not Hurwitz"
            } else if beta <= 0.0 {
                "beta <= 0: some P_mi is not positive definite"
            } else {
                "a region constant is undefined (P_mi or its implied Q not positive definite)"
            };
            warnings.push(Warning::LemmaNotApplicable {
                convention,
                reason: reason.to_owned(),
            });
        }
        let dwell_time = opts
            .kappas
            .iter()
            .map(|&kappa| DwellTime {
                kappa,
                t_d: dwell_time(alpha, mu, delta_am, kappa),
            })
            .collect();
        SetBounds {
            a_m,
            lambda_m,
            mu,
            dwell_time,
        }
    };
    let spectral = set(Convention::Spectral);
    let lyapunov = set(Convention::Lyapunov);

    Ok(Analysis {
        regions: out,
        alpha,
        beta,
        delta_am,
        p_norm_max,
        bounds: SetBoundsPair { spectral, lyapunov },
        warnings,
    })
}

/// The data of the tracking-error bound (27).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackingBoundInput {
    /// `alpha = max lambda_max(P_mi)` (> 0).
    pub alpha: f64,
    /// `beta = min lambda_min(P_mi)` (> 0).
    pub beta: f64,
    /// `mu` of Lemma 4 (>= 0).
    pub mu: f64,
    /// `Delta A_m` (>= 0, 1/s).
    pub delta_am: f64,
    /// The projection constant `c` of (31) (>= 0); see [`projection_constant`].
    pub c: f64,
    /// `V(t_0)`, the Lyapunov function (28) at the start (>= 0).
    pub v0: f64,
    /// `T`, the length of the integration window `[t, t + T]` (>= 0, s).
    pub horizon: f64,
    /// `T_0`, the minimum time between mode switches (> 0, s).
    pub min_dwell: f64,
    /// `kappa > 0`.
    pub kappa: f64,
}

/// The value of the tracking-error bound (27).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackingBound {
    /// `g = max{c (1 + mu Delta A_m)(1 + kappa)/kappa, V(t_0)}`, the bound on `V` from (34).
    pub g: f64,
    /// `f = mu Delta A_m g`.
    pub f: f64,
    /// `f T / T_0 + g / beta + f`, the bound (27) on `int_t^{t+T} |e|^2`.
    pub bound: f64,
    /// `T_d` of (26) at this `kappa`.
    pub t_d: f64,
    /// `T_0 >= T_d`: the hypothesis of Theorem 10 under which (27) is claimed.
    pub dwell_condition_met: bool,
}

fn require(
    name: &'static str,
    v: f64,
    ok: bool,
    reason: &'static str,
) -> Result<(), AnalysisError> {
    if v.is_finite() && ok {
        Ok(())
    } else {
        Err(AnalysisError::InvalidParameter {
            name,
            value: v,
            reason,
        })
    }
}

/// The tracking-error bound (27) of Theorem 10:
///
/// ```text
/// ||e||_2^2 <= f T / T_0 + g / beta + f,   f = mu Delta A_m g,
/// g = max{ c (1 + mu Delta A_m)(1 + kappa)/kappa, V(t_0) },
/// ```
///
/// where `||e||_2^2` is the integral of `|e|^2` over a window of length `T` (cases (35)-(38)).
/// Implemented as printed. Two caveats of the paper's derivation: it assumes `T_0 >= T_d`
/// (reported as `dwell_condition_met`), and it takes `Q_mi = I` (30); with another `Q_mi` the
/// integral bound of (35)-(38) scales with `1 / lambda_min(Q_mi)`.
///
/// # Errors
///
/// [`AnalysisError::InvalidParameter`] for a non-finite input, `alpha`, `beta`, `T_0` or `kappa`
/// not `> 0`, or `mu`, `Delta A_m`, `c`, `V(t_0)`, `T` negative.
pub fn tracking_error_bound(inp: &TrackingBoundInput) -> Result<TrackingBound, AnalysisError> {
    require(
        "alpha",
        inp.alpha,
        inp.alpha > 0.0,
        "must be finite and > 0",
    )?;
    require("beta", inp.beta, inp.beta > 0.0, "must be finite and > 0")?;
    require("mu", inp.mu, inp.mu >= 0.0, "must be finite and >= 0")?;
    require(
        "delta_am",
        inp.delta_am,
        inp.delta_am >= 0.0,
        "must be finite and >= 0",
    )?;
    require("c", inp.c, inp.c >= 0.0, "must be finite and >= 0")?;
    require("v0", inp.v0, inp.v0 >= 0.0, "must be finite and >= 0")?;
    require(
        "horizon",
        inp.horizon,
        inp.horizon >= 0.0,
        "must be finite and >= 0",
    )?;
    require(
        "min_dwell",
        inp.min_dwell,
        inp.min_dwell > 0.0,
        "must be finite and > 0",
    )?;
    require(
        "kappa",
        inp.kappa,
        inp.kappa > 0.0,
        "must be finite and > 0",
    )?;
    let md = inp.mu * inp.delta_am;
    let g = (inp.c * (1.0 + md) * (1.0 + inp.kappa) / inp.kappa).max(inp.v0);
    let f = md * g;
    let bound = f * inp.horizon / inp.min_dwell + g / inp.beta + f;
    let t_d = inp.alpha * (1.0 + inp.kappa) * md.ln_1p();
    Ok(TrackingBound {
        g,
        f,
        bound,
        t_d,
        dwell_condition_met: inp.min_dwell >= t_d,
    })
}

/// The weights of the parameter errors in the Lyapunov function (28):
/// `V = e^T P_m e + Ftilde P_F Ftilde^T + P_K Ktilde^2` with scalar `P_F`, `P_K`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProjectionWeights {
    /// `P_F > 0` (scalar multiple of the identity).
    pub p_f: f64,
    /// `P_K > 0`.
    pub p_k: f64,
}

impl ProjectionWeights {
    /// `P_F = 1/R_1`, `P_K = 1/R_2`: the convention of this crate's default, which reads the
    /// adaptation gains `R` of (11) as inverse weights and normalises `|K_0| = 1`. (Eq. (12)
    /// prints `R_1 = P_F K_0^-T`, that is `P_F = R_1 K_0`; the cancellation in (29)-(30) instead
    /// needs `R_1 P_F = K_0^-1`, see [`ProjectionWeights::lyapunov_consistent`].)
    ///
    /// # Errors
    ///
    /// [`AnalysisError::InvalidParameter`] unless `r1, r2` are finite and `> 0`.
    pub fn from_gains(r1: f64, r2: f64) -> Result<Self, AnalysisError> {
        require("R1", r1, r1 > 0.0, "must be finite and > 0")?;
        require("R2", r2, r2 > 0.0, "must be finite and > 0")?;
        Ok(Self {
            p_f: 1.0 / r1,
            p_k: 1.0 / r2,
        })
    }

    /// `P_F = 1/(R_1 K_0)`, `P_K = 1/(R_2 K_0)`: the weights for which the cross terms of (29)
    /// cancel under the laws (11) (error equation (10) carries `b_m K_0^-1`); needs `K_0 > 0`.
    ///
    /// # Errors
    ///
    /// [`AnalysisError::InvalidParameter`] unless `r1, r2, k0` are finite and `> 0`.
    pub fn lyapunov_consistent(r1: f64, r2: f64, k0: f64) -> Result<Self, AnalysisError> {
        require(
            "K0",
            k0,
            k0 > 0.0,
            "must be finite and > 0 for these weights",
        )?;
        let w = Self::from_gains(r1, r2)?;
        Ok(Self {
            p_f: w.p_f / k0,
            p_k: w.p_k / k0,
        })
    }
}

/// The projection box of one region and its nominal parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProjectionBox {
    /// Nominal `F_0i` (`1 x n`), e.g. [`Matching::f0`].
    #[serde(with = "rows")]
    pub f0: DMatrix<f64>,
    /// Nominal `K_0i`.
    pub k0: f64,
    /// Lower bounds of the entries of `F_i` (`1 x n`).
    #[serde(with = "rows")]
    pub f_lo: DMatrix<f64>,
    /// Upper bounds of the entries of `F_i` (`1 x n`).
    #[serde(with = "rows")]
    pub f_hi: DMatrix<f64>,
    /// Lower bound of `K_i`.
    pub k_lo: f64,
    /// Upper bound of `K_i`.
    pub k_hi: f64,
    /// Weights `P_F`, `P_K`.
    pub weights: ProjectionWeights,
}

impl ProjectionBox {
    /// The box `[lo, hi]` for every entry of `F_i` and for `K_i` (the paper's presets use
    /// `[-1000, 1000]`), around the nominal parameters of `matching`.
    #[must_use]
    pub fn uniform(matching: &Matching, lo: f64, hi: f64, weights: ProjectionWeights) -> Self {
        let n = matching.f0.ncols();
        Self {
            f0: matching.f0.clone(),
            k0: matching.k0,
            f_lo: DMatrix::from_element(1, n, lo),
            f_hi: DMatrix::from_element(1, n, hi),
            k_lo: lo,
            k_hi: hi,
            weights,
        }
    }
}

/// The projection constant `c` of (31).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProjectionConstant {
    /// `c = max_i c_i`.
    pub c: f64,
    /// `c_i = max over the box of P_F |F_0i - F|^2 + P_K (K_0i - K)^2`.
    pub per_region: Vec<f64>,
    /// Whether `F_0i, K_0i` lie inside their box (projection theory assumes they do).
    pub nominal_inside: Vec<bool>,
}

/// The constant `c` of (31): the largest value the parameter part of the Lyapunov function (28),
/// `Ftilde P_F Ftilde^T + P_K Ktilde^2` with `Ftilde = F_0 - F`, `Ktilde = K_0 - K`, can take
/// while the projection (11) keeps `F, K` in their boxes. The function is convex and separable,
/// so its maximum over a box is at a vertex, entry by entry:
/// `c_i = P_F sum_j max((F_0j - lo_j)^2, (F_0j - hi_j)^2) + P_K max((K_0 - lo)^2, (K_0 - hi)^2)`.
///
/// # Errors
///
/// [`AnalysisError::NoRegions`] for an empty list; [`AnalysisError::Region`] wrapping a shape
/// error, a non-finite value, a bound with `lo > hi` or a weight not `> 0`.
pub fn projection_constant(boxes: &[ProjectionBox]) -> Result<ProjectionConstant, AnalysisError> {
    if boxes.is_empty() {
        return Err(AnalysisError::NoRegions);
    }
    let mut per_region = Vec::with_capacity(boxes.len());
    let mut nominal_inside = Vec::with_capacity(boxes.len());
    for (k, bx) in boxes.iter().enumerate() {
        let (ci, inside) = box_constant(bx).map_err(|e| e.in_region(k + 1))?;
        per_region.push(ci);
        nominal_inside.push(inside);
    }
    let c = per_region.iter().copied().fold(0.0, f64::max);
    Ok(ProjectionConstant {
        c,
        per_region,
        nominal_inside,
    })
}

fn box_constant(bx: &ProjectionBox) -> Result<(f64, bool), AnalysisError> {
    let n = bx.f0.ncols();
    check_shape("F0", &bx.f0, 1, n)?;
    check_shape("F lower bound", &bx.f_lo, 1, n)?;
    check_shape("F upper bound", &bx.f_hi, 1, n)?;
    require("K0", bx.k0, true, "must be finite")?;
    require("K lower bound", bx.k_lo, true, "must be finite")?;
    require(
        "K upper bound",
        bx.k_hi,
        bx.k_hi >= bx.k_lo,
        "must be finite and >= the lower bound",
    )?;
    require(
        "P_F",
        bx.weights.p_f,
        bx.weights.p_f > 0.0,
        "must be finite and > 0",
    )?;
    require(
        "P_K",
        bx.weights.p_k,
        bx.weights.p_k > 0.0,
        "must be finite and > 0",
    )?;
    let mut sf = 0.0;
    let mut inside = bx.k_lo <= bx.k0 && bx.k0 <= bx.k_hi;
    for j in 0..n {
        let (f0, lo, hi) = (bx.f0[(0, j)], bx.f_lo[(0, j)], bx.f_hi[(0, j)]);
        require("F upper bound", hi, hi >= lo, "must be >= the lower bound")?;
        sf += (f0 - lo).powi(2).max((f0 - hi).powi(2));
        inside &= lo <= f0 && f0 <= hi;
    }
    let sk = (bx.k0 - bx.k_lo).powi(2).max((bx.k0 - bx.k_hi).powi(2));
    Ok((bx.weights.p_f * sf + bx.weights.p_k * sk, inside))
}

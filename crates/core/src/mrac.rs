//! Model reference adaptive control `u = F_i x + K_i r` (paper eqs. (5)-(12)).
//!
//! With the matching conditions (8) `A_mi = A_i + b_i F_0i`, `b_mi = b_i K_0i`, the error
//! `e = x_m - x` obeys (10) `e' = A_mi e + b_mi K_0i^-1 (F~ x + K~ r)`, and the laws (11)
//!
//! ```text
//! s    = b_mi^T P_mi e                    (P_mi from the Lyapunov pair (3))
//! F_i' = R_i1 (s x^T - sigma F_i)         (sigma = 0 in the paper)
//! K_i' = R_i2 (s r   - sigma K_i)
//! ```
//!
//! make `V = e^T P e + ...` (28) non-increasing when `R / K_0 > 0` (eq. (12)): with positive
//! `R` the sign of `K_0` must be positive (Ioannou & Sun, *Robust Adaptive Control*, 9.5; the
//! paper's Remark 5 claims otherwise). Here `i` is the plant's current region; only that
//! region's parameter set adapts ([`ParamSharing::PerRegion`], default) or one set serves all
//! regions ([`ParamSharing::Shared`]).
//!
//! Robustness modifications, off by default: sigma-modification (leakage `sigma >= 0`, 1/s) and
//! a dead zone (no adaptation while `||e||_2 <= e_0`, state units). Box projection onto
//! `[f_min, f_max]`, `[k_min, k_max]` ([`crate::projection`]).
//!
//! Command limits and a rate limit on the output, with the laws protected while the command is
//! limited: [`MracSpec::limits`] ([`crate::limits`], off by default).
//!
//! Units: with `u` in input units, `F` is u per state unit, `K` u per unit of `r`; `R_i1`,
//! `R_i2` make the laws' units consistent (they are adaptation gains).

use nalgebra::{RowSVector, SMatrix, SVector};

use crate::block::{Block, Continuous};
use crate::limits::{CommandLimits, LimitParams, Limited, LimiterState};
use crate::projection::{clamp, project};
use crate::refmodel::ReferenceModel;
use crate::shared::RegionState;
use crate::{ConfigError, Output, Param, Real, Stage, StepError, exact, inf, linalg};

/// Whether each region has its own `(F, K)` or one set serves all.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum ParamSharing {
    /// One set per region; only the plant's current region's set adapts (the paper).
    #[default]
    PerRegion,
    /// One set shared by the regions (the laws use the current region's `P_mi`, `b_mi`).
    Shared,
}

impl ParamSharing {
    /// The name used in scenario files and by serde.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::PerRegion => "per_region",
            Self::Shared => "shared",
        }
    }
}

/// Everything that configures the MRAC law; validated against a reference model.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(bound(
        serialize = "T: serde::Serialize",
        deserialize = "T: serde::Deserialize<'de>"
    ))
)]
pub struct MracSpec<T: Real, const N: usize, const L: usize> {
    /// `P_mi`, symmetric positive definite (eq. (3), (50)).
    #[cfg_attr(feature = "serde", serde(with = "crate::serde_arrays"))]
    pub p: [SMatrix<T, N, N>; L],
    /// `R_i1`, the adaptation gain of `F_i`.
    #[cfg_attr(feature = "serde", serde(with = "crate::serde_arrays"))]
    pub gamma_f: [T; L],
    /// `R_i2`, the adaptation gain of `K_i`.
    #[cfg_attr(feature = "serde", serde(with = "crate::serde_arrays"))]
    pub gamma_k: [T; L],
    /// Initial `F_i` (default 0).
    #[cfg_attr(feature = "serde", serde(with = "crate::serde_arrays"))]
    pub f0: [RowSVector<T, N>; L],
    /// Initial `K_i` (default 0).
    #[cfg_attr(feature = "serde", serde(with = "crate::serde_arrays"))]
    pub k0: [T; L],
    /// Lower projection bound of each entry of `F` (default `-inf`).
    pub f_min: RowSVector<T, N>,
    /// Upper projection bound of each entry of `F` (default `+inf`).
    pub f_max: RowSVector<T, N>,
    /// Lower projection bound of `K` (default `-inf`).
    pub k_min: T,
    /// Upper projection bound of `K` (default `+inf`).
    pub k_max: T,
    /// Sigma-modification leakage (1/s, `>= 0`, default 0 = off).
    pub sigma: T,
    /// Dead zone on `||e||_2` (state units, `>= 0`, default 0 = off).
    pub dead_zone: T,
    /// Parameter sets per region or shared.
    pub sharing: ParamSharing,
    /// Limits on the [`Mrac`] controller's command, and the laws' protection while it is
    /// limited (default none). The switch controller limits its final command with its own
    /// [`crate::switch::SwitchSpec::limits`] and does not read these.
    #[cfg_attr(
        feature = "serde",
        serde(default, skip_serializing_if = "CommandLimits::is_none")
    )]
    pub limits: CommandLimits<T>,
}

impl<T: Real, const N: usize, const L: usize> MracSpec<T, N, L> {
    /// A spec with these `P_mi`, unit gains, zero initial parameters, no projection bounds and
    /// no robustness modification.
    pub fn new(p: [SMatrix<T, N, N>; L]) -> Self {
        Self {
            p,
            gamma_f: [T::one(); L],
            gamma_k: [T::one(); L],
            f0: [RowSVector::zeros(); L],
            k0: [T::zero(); L],
            f_min: RowSVector::from_element(-inf::<T>()),
            f_max: RowSVector::from_element(inf()),
            k_min: -inf::<T>(),
            k_max: inf(),
            sigma: T::zero(),
            dead_zone: T::zero(),
            sharing: ParamSharing::PerRegion,
            limits: CommandLimits::none(),
        }
    }

    /// Validates the spec against `rm` and builds the controller: `Mrac::try_new(rm, self)`.
    ///
    /// # Errors
    /// See [`MracLaw::try_new`].
    pub fn try_build<const H: usize>(
        self,
        rm: ReferenceModel<T, N, L, H>,
    ) -> Result<Mrac<T, N, L, H>, ConfigError> {
        Mrac::try_new(rm, self)
    }

    /// Projection box: every entry of `F` and `K` in `[lo, hi]`.
    pub fn with_bounds(mut self, lo: T, hi: T) -> Self {
        self.f_min = RowSVector::from_element(lo);
        self.f_max = RowSVector::from_element(hi);
        self.k_min = lo;
        self.k_max = hi;
        self
    }
}

/// The validated MRAC law with `b_mi^T P_mi` precomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MracLaw<T: Real, const N: usize, const L: usize> {
    spec: MracSpec<T, N, L>,
    bp: [RowSVector<T, N>; L],
}

/// Adaptive parameters `(F_i, K_i)` per region (only entry 0 with [`ParamSharing::Shared`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MracCont<T: Real, const N: usize, const L: usize> {
    /// `F_i` (1 x N).
    pub f: [RowSVector<T, N>; L],
    /// `K_i`.
    pub k: [T; L],
}

impl<T: Real, const N: usize, const L: usize> MracCont<T, N, L> {
    /// All zero.
    pub fn zero() -> Self {
        Self {
            f: [RowSVector::zeros(); L],
            k: [T::zero(); L],
        }
    }
}

impl<T: Real, const N: usize, const L: usize> Continuous<T> for MracCont<T, N, L> {
    #[inline]
    fn axpy(&mut self, a: T, d: &Self) {
        for (f, df) in self.f.iter_mut().zip(d.f.iter()) {
            *f += df * a;
        }
        for (k, dk) in self.k.iter_mut().zip(d.k.iter()) {
            *k += a * *dk;
        }
    }
    #[inline]
    fn is_finite(&self) -> bool {
        crate::all_finite(self.f.iter().flat_map(|f| f.iter())) & crate::all_finite(&self.k)
    }
}

impl<T: Real, const N: usize, const L: usize> MracLaw<T, N, L> {
    /// Validates `spec` for the reference model `rm`.
    ///
    /// # Errors
    /// [`ConfigError::NonFinite`] (P, gains, initial values, sigma, dead zone),
    /// [`ConfigError::NotSymmetric`], [`ConfigError::NotPositiveDefinite`] for a `P_mi`,
    /// [`ConfigError::BoundsOrder`], [`ConfigError::InitialOutsideBounds`],
    /// [`ConfigError::Negative`] for sigma or the dead zone; for the command limits
    /// [`ConfigError::NonFinite`] (NaN), [`ConfigError::BoundsOrder`] (`u_min > u_max`),
    /// [`ConfigError::OutOfRange`] (`u_min = +inf`, `u_max = -inf`) and
    /// [`ConfigError::NotPositive`] (rate limit `<= 0`), naming [`Param::MracUMin`],
    /// [`Param::MracUMax`] or [`Param::MracRateLimit`].
    pub fn try_new<const H: usize>(
        spec: MracSpec<T, N, L>,
        rm: &ReferenceModel<T, N, L, H>,
    ) -> Result<Self, ConfigError> {
        let nf = |param, region| Err(ConfigError::NonFinite { param, region });
        let mut bp = [RowSVector::zeros(); L];
        for (i, bpi) in bp.iter_mut().enumerate().take(rm.regions()) {
            let p = &spec.p[i];
            if p.iter().any(|v| !v.is_finite()) {
                return nf(Param::P, Some(i));
            }
            if !linalg::is_symmetric(p) {
                return Err(ConfigError::NotSymmetric {
                    param: Param::P,
                    region: i,
                });
            }
            if !linalg::is_positive_definite(p) {
                return Err(ConfigError::NotPositiveDefinite {
                    param: Param::P,
                    region: i,
                });
            }
            if !spec.gamma_f[i].is_finite() {
                return nf(Param::GammaF, Some(i));
            }
            if !spec.gamma_k[i].is_finite() {
                return nf(Param::GammaK, Some(i));
            }
            if spec.f0[i].iter().any(|v| !v.is_finite()) {
                return nf(Param::F0, Some(i));
            }
            if !spec.k0[i].is_finite() {
                return nf(Param::K0, Some(i));
            }
            *bpi = rm.b(i).transpose() * p;
        }
        if spec
            .f_min
            .iter()
            .chain(spec.f_max.iter())
            .any(|v| crate::is_nan(*v))
        {
            return nf(Param::FBounds, None);
        }
        if crate::is_nan(spec.k_min) || crate::is_nan(spec.k_max) {
            return nf(Param::KBounds, None);
        }
        if spec
            .f_min
            .iter()
            .zip(spec.f_max.iter())
            .any(|(lo, hi)| lo > hi)
        {
            return Err(ConfigError::BoundsOrder {
                param: Param::FBounds,
            });
        }
        if spec.k_min > spec.k_max {
            return Err(ConfigError::BoundsOrder {
                param: Param::KBounds,
            });
        }
        let sets = match spec.sharing {
            ParamSharing::PerRegion => rm.regions(),
            ParamSharing::Shared => 1,
        };
        for i in 0..sets {
            let inside = spec.f0[i]
                .iter()
                .zip(spec.f_min.iter().zip(spec.f_max.iter()))
                .all(|(v, (lo, hi))| v >= lo && v <= hi);
            if !inside {
                return Err(ConfigError::InitialOutsideBounds {
                    param: Param::F0,
                    region: i,
                });
            }
            if spec.k0[i] < spec.k_min || spec.k0[i] > spec.k_max {
                return Err(ConfigError::InitialOutsideBounds {
                    param: Param::K0,
                    region: i,
                });
            }
        }
        if !spec.sigma.is_finite() {
            return nf(Param::Sigma, None);
        }
        if !spec.dead_zone.is_finite() {
            return nf(Param::DeadZone, None);
        }
        if spec.sigma < T::zero() {
            return Err(ConfigError::Negative {
                param: Param::Sigma,
            });
        }
        if spec.dead_zone < T::zero() {
            return Err(ConfigError::Negative {
                param: Param::DeadZone,
            });
        }
        spec.limits.validate(LimitParams::MRAC)?;
        Ok(Self { spec, bp })
    }

    /// The validated spec.
    pub fn spec(&self) -> &MracSpec<T, N, L> {
        &self.spec
    }

    /// The initial parameters.
    pub fn initial(&self) -> MracCont<T, N, L> {
        MracCont {
            f: self.spec.f0,
            k: self.spec.k0,
        }
    }

    /// Index of the parameter set used in plant region `region`.
    #[inline]
    pub fn set(&self, region: usize) -> usize {
        match self.spec.sharing {
            ParamSharing::PerRegion => region,
            ParamSharing::Shared => 0,
        }
    }

    /// `u = F_i x + K_i r`.
    #[inline]
    pub fn output(&self, st: &MracCont<T, N, L>, region: usize, r: T, x: &SVector<T, N>) -> T {
        let s = self.set(region);
        set_output(&st.f[s], st.k[s], r, x)
    }

    /// `s = b_mi^T P_mi e`, the scalar that drives the laws.
    #[inline]
    pub fn signal(&self, region: usize, e: &SVector<T, N>) -> T {
        (self.bp[region] * e)[0]
    }

    /// The derivative of the parameters: laws (11) with projection, sigma-modification and dead
    /// zone, for plant region `region`.
    #[inline]
    pub fn derivative(
        &self,
        st: &MracCont<T, N, L>,
        region: usize,
        e: &SVector<T, N>,
        x: &SVector<T, N>,
        r: T,
    ) -> MracCont<T, N, L> {
        self.derivative_gated(st, region, e, x, r, Limited::No)
    }

    /// [`Self::derivative`] with the saturation gate of [`crate::limits`]: with `gate` the side
    /// at which the applied command is limited, the gradient part `s` of the laws is dropped
    /// when it would push `F x + K r` further past that side (`push = s (R_1 |x|^2 + R_2 r^2)`
    /// positive at [`Limited::Upper`], negative at [`Limited::Lower`]). Leakage, dead zone
    /// and projection act as in [`Self::derivative`]; [`Limited::No`] is exactly it.
    // Always inlined: a joint RK4 step calls it four times, and out of line its result (every
    // parameter set) goes through memory (issue 9).
    #[inline(always)]
    pub fn derivative_gated(
        &self,
        st: &MracCont<T, N, L>,
        region: usize,
        e: &SVector<T, N>,
        x: &SVector<T, N>,
        r: T,
        gate: Limited,
    ) -> MracCont<T, N, L> {
        let mut d = MracCont::zero();
        let k = self.set(region);
        let (df, dk) = self.derivative_set(&st.f[k], st.k[k], region, e, x, r, gate);
        d.f[k] = df;
        d.k[k] = dk;
        d
    }

    /// The derivative of the one parameter set [`Self::derivative_gated`] moves, `(f, k)` being
    /// the set `self.set(region)`: what a caller that integrates only that set needs (the
    /// switch's sampled advance), without building the whole [`MracCont`].
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub fn derivative_set(
        &self,
        f: &RowSVector<T, N>,
        k: T,
        region: usize,
        e: &SVector<T, N>,
        x: &SVector<T, N>,
        r: T,
        gate: Limited,
    ) -> (RowSVector<T, N>, T) {
        // On nalgebra's types (the sampled step's, and firmware's, form; the joint RK4 step's
        // `RegionLaw::derivative` has the same operations on arrays, and
        // `tests/joint_step.rs` compares the two bit for bit).
        let spec = &self.spec;
        let (gf, gk, sigma) = (spec.gamma_f[region], spec.gamma_k[region], spec.sigma);
        // The dead zone first: without one (the usual case) no norm is computed.
        if spec.dead_zone > T::zero() && e.norm() <= spec.dead_zone {
            return (RowSVector::zeros(), T::zero());
        }
        let mut s = (self.bp[region] * e)[0];
        if gate != Limited::No {
            let push = s * (gf * x.norm_squared() + gk * r * r);
            if (gate == Limited::Upper && push > T::zero())
                || (gate == Limited::Lower && push < T::zero())
            {
                s = T::zero();
            }
        }
        let mut df = RowSVector::zeros();
        for j in 0..N {
            let raw = gf * (s * x[j] - sigma * f[j]);
            df[j] = project(f[j], raw, spec.f_min[j], spec.f_max[j]);
        }
        let raw = gk * (s * r - sigma * k);
        (df, project(k, raw, spec.k_min, spec.k_max))
    }

    /// The constants of the laws in plant region `region`, looked up once.
    #[inline(always)]
    fn region_law(&self, region: usize) -> RegionLaw<T, N> {
        RegionLaw {
            bp: row(&self.bp[region]),
            gf: self.spec.gamma_f[region],
            gk: self.spec.gamma_k[region],
            sigma: self.spec.sigma,
            dead_zone: self.spec.dead_zone,
            f_min: row(&self.spec.f_min),
            f_max: row(&self.spec.f_max),
            k_min: self.spec.k_min,
            k_max: self.spec.k_max,
        }
    }

    /// Clamps every parameter into its projection box.
    #[inline]
    pub fn constrain(&self, st: &mut MracCont<T, N, L>) {
        for f in st.f.iter_mut() {
            for j in 0..N {
                f[j] = clamp(f[j], self.spec.f_min[j], self.spec.f_max[j]);
            }
        }
        for k in st.k.iter_mut() {
            *k = clamp(*k, self.spec.k_min, self.spec.k_max);
        }
    }

    /// Clamps one parameter set `(f, k)` into its projection box (the clamps of
    /// [`Self::constrain`] on that set).
    #[inline]
    pub fn constrain_set(&self, f: &mut RowSVector<T, N>, k: &mut T) {
        for j in 0..N {
            f[j] = clamp(f[j], self.spec.f_min[j], self.spec.f_max[j]);
        }
        *k = clamp(*k, self.spec.k_min, self.spec.k_max);
    }
}

/// `F x + K r` for one parameter set `(f, k)`: the law's command.
#[inline(always)]
fn set_output<T: Real, const N: usize>(f: &RowSVector<T, N>, k: T, r: T, x: &SVector<T, N>) -> T {
    (f * x)[0] + k * r
}

/// The constants of the laws (11) in one plant region: `b_mi^T P_mi`, the gains `R_i1`,
/// `R_i2`, the leakage, the dead zone and the projection box (what a joint RK4 step reads in
/// each of its four stages, looked up once for the step), the vectors as arrays for the
/// scalar stage arithmetic of [`crate::exact`].
#[derive(Debug, Clone, Copy)]
struct RegionLaw<T: Real, const N: usize> {
    bp: [T; N],
    gf: T,
    gk: T,
    sigma: T,
    dead_zone: T,
    f_min: [T; N],
    f_max: [T; N],
    k_min: T,
    k_max: T,
}

impl<T: Real, const N: usize> RegionLaw<T, N> {
    /// The derivative of the parameter set `(f, k)` (see [`MracLaw::derivative_set`]); with
    /// `DEAD` false the dead zone is not tested, which is the same when it is 0 (off); with
    /// `PROJECT` false the entries are not projected, which is the same when every entry of
    /// `(f, k)` lies strictly inside its bounds ([`Span::inside`]). The
    /// products are nalgebra's in its order ([`crate::exact`]): `s = (b^T P e)[0]`,
    /// `R_1 (s x_j - sigma f_j)`, `R_2 (s r - sigma k)`, each entry projected.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn derivative<const DEAD: bool, const PROJECT: bool>(
        &self,
        f: &[T; N],
        k: T,
        e: &[T; N],
        x: &[T; N],
        r: T,
        gate: Limited,
    ) -> ([T; N], T) {
        // The dead zone first: without one (the usual case) no norm is computed.
        if DEAD && self.dead_zone > T::zero() && SVector::from(*e).norm() <= self.dead_zone {
            return ([T::zero(); N], T::zero());
        }
        let mut s = exact::dot(&self.bp, e);
        let (sigma, gf, gk) = (self.sigma, self.gf, self.gk);
        if gate != Limited::No {
            let push = s * (gf * SVector::from(*x).norm_squared() + gk * r * r);
            if (gate == Limited::Upper && push > T::zero())
                || (gate == Limited::Lower && push < T::zero())
            {
                s = T::zero();
            }
        }
        let mut df = [T::zero(); N];
        for (j, d) in df.iter_mut().enumerate() {
            let (fj, (lo, hi)) = (f[j], (self.f_min[j], self.f_max[j]));
            let raw = gf * (s * x[j] - sigma * fj);
            *d = if PROJECT {
                project(fj, raw, lo, hi)
            } else {
                raw
            };
        }
        let raw = gk * (s * r - sigma * k);
        let dk = if PROJECT {
            project(k, raw, self.k_min, self.k_max)
        } else {
            raw
        };
        (df, dk)
    }
}

/// The entries of a row vector as an array.
#[inline(always)]
fn row<T: Real, const N: usize>(v: &RowSVector<T, N>) -> [T; N] {
    let mut a = [T::zero(); N];
    for (o, &vi) in a.iter_mut().zip(v.iter()) {
        *o = vi;
    }
    a
}

/// An array as a row vector.
#[inline(always)]
fn to_row<T: Real, const N: usize>(a: &[T; N]) -> RowSVector<T, N> {
    let mut v = RowSVector::<T, N>::zeros();
    for (o, &ai) in v.iter_mut().zip(a) {
        *o = ai;
    }
    v
}

/// The derivative of a parameter set: `(dF, dK)`.
type SetDerivative<T, const N: usize> = ([T; N], T);

/// What moves in a joint RK4 step of an [`Mrac`]: the plant state, `x_m` and the parameter
/// set of the plant's region, as arrays.
#[derive(Debug, Clone, Copy)]
struct Moving<T: Real, const N: usize> {
    x: [T; N],
    xm: [T; N],
    f: [T; N],
    k: T,
}

impl<T: Real, const N: usize> Moving<T, N> {
    /// The stage state `self + a d` as the default's `axpy_joint` forms it: `x + dx a`,
    /// `x_m`'s `axpy`, `f += df a`, `k += a dk`.
    #[inline(always)]
    fn at(&self, a: T, dx: &[T; N], dm: &[T; N], dp: &SetDerivative<T, N>) -> Self {
        Self {
            x: exact::zip_with(&self.x, dx, |x, d| x + d * a),
            ..self.add(a, dm, dp)
        }
    }

    /// The controller's part of [`Self::at`] (`x` unchanged): one of the default's
    /// [`Continuous::axpy`] on the moving entries, in nalgebra's order (`axpy(a, d, 1)` is
    /// `a d_i + x_m,i`; `f += df * a` is `f_j + df_j a`).
    #[inline(always)]
    fn add(&self, a: T, dm: &[T; N], (df, dk): &SetDerivative<T, N>) -> Self {
        Self {
            x: self.x,
            xm: exact::zip_with(&self.xm, dm, |xm, d| a * d + xm),
            f: exact::zip_with(&self.f, df, |f, d| f + d * a),
            k: self.k + a * *dk,
        }
    }
}

/// The smallest and largest value each moving parameter took in the stage states of a joint
/// RK4 step (NaN ignored).
#[derive(Debug, Clone, Copy)]
struct Span<T: Real, const N: usize> {
    f_lo: [T; N],
    f_hi: [T; N],
    k_lo: T,
    k_hi: T,
}

impl<T: Real, const N: usize> Span<T, N> {
    /// The span of the one state `s`.
    #[inline(always)]
    fn of(s: &Moving<T, N>) -> Self {
        Self {
            f_lo: s.f,
            f_hi: s.f,
            k_lo: s.k,
            k_hi: s.k,
        }
    }

    /// Widened to `s` (a comparison each way, which a NaN fails).
    #[inline(always)]
    fn widen(&mut self, s: &Moving<T, N>) {
        let lo = |a: T, v: T| if v < a { v } else { a };
        let hi = |a: T, v: T| if v > a { v } else { a };
        self.f_lo = exact::zip_with(&self.f_lo, &s.f, lo);
        self.f_hi = exact::zip_with(&self.f_hi, &s.f, hi);
        self.k_lo = lo(self.k_lo, s.k);
        self.k_hi = hi(self.k_hi, s.k);
    }

    /// Whether every value of the span lies strictly inside its projection bounds: then
    /// [`project`] returned its derivative unchanged in every stage (it zeroes one only for an
    /// entry `>= hi` or `<= lo`; a NaN entry is neither), so the step without projection has
    /// the same bits.
    #[inline(always)]
    fn inside(&self, law: &RegionLaw<T, N>) -> bool {
        let mut ok = (self.k_hi < law.k_max) & (self.k_lo > law.k_min);
        for j in 0..N {
            ok &= (self.f_hi[j] < law.f_max[j]) & (self.f_lo[j] > law.f_min[j]);
        }
        ok
    }
}

/// An MRAC controller with its own reference model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mrac<T: Real, const N: usize, const L: usize, const H: usize> {
    rm: ReferenceModel<T, N, L, H>,
    law: MracLaw<T, N, L>,
}

/// Continuous state of an [`Mrac`] controller.
#[derive(Debug, Copy, PartialEq)]
pub struct MracState<T: Real, const N: usize, const L: usize> {
    /// Reference-model state `x_m`.
    pub xm: SVector<T, N>,
    /// Adaptive parameters.
    pub params: MracCont<T, N, L>,
}

// A plain copy: the derived `Clone` of a generic struct clones field by field, which the
// sampled step (a few clones per sample) pays for.
impl<T: Real, const N: usize, const L: usize> Clone for MracState<T, N, L> {
    #[inline]
    fn clone(&self) -> Self {
        *self
    }
}

impl<T: Real, const N: usize, const L: usize> Continuous<T> for MracState<T, N, L> {
    #[inline]
    fn axpy(&mut self, a: T, d: &Self) {
        self.xm.axpy(a, &d.xm, T::one());
        self.params.axpy(a, &d.params);
    }
    #[inline]
    fn is_finite(&self) -> bool {
        crate::all_finite(self.xm.iter()) & self.params.is_finite()
    }
}

impl<T: Real, const N: usize, const L: usize, const H: usize> Mrac<T, N, L, H> {
    /// Validates `spec` against the reference model.
    ///
    /// # Errors
    /// See [`MracLaw::try_new`].
    pub fn try_new(
        rm: ReferenceModel<T, N, L, H>,
        spec: MracSpec<T, N, L>,
    ) -> Result<Self, ConfigError> {
        let law = MracLaw::try_new(spec, &rm)?;
        Ok(Self { rm, law })
    }

    /// The reference model.
    pub fn reference_model(&self) -> &ReferenceModel<T, N, L, H> {
        &self.rm
    }

    /// The validated law.
    pub fn law(&self) -> &MracLaw<T, N, L> {
        &self.law
    }

    /// One stage of [`Block::rk4_joint`]'s default for the moving parts `s`: the evaluation
    /// (`cmd`, or the command of `s` in the limiter's window) and the derivative of the plant
    /// (`plant`), of `x_m` under the reference region's `(A_m, b_m)` (`rm`) and of the moving
    /// parameter set (`law`), each in nalgebra's operation order ([`crate::exact`]).
    ///
    /// With `FULL` false the limits and the dead zone are not looked at: the same when there
    /// are no active limits (the command is the law's, never limited, so the gate is open)
    /// and no dead zone. With `PROJECT` false the derivative is not projected (see
    /// [`Span::inside`]).
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    #[inline(always)]
    fn joint_stage<const FULL: bool, const PROJECT: bool>(
        &self,
        law: &RegionLaw<T, N>,
        (am, bm): (&SMatrix<T, N, N>, &[T; N]),
        disc: &MracDisc<T>,
        r: T,
        s: &Moving<T, N>,
        cmd: Option<(T, Limited)>,
        plant: &impl Fn(&SVector<T, N>, T) -> SVector<T, N>,
    ) -> ([T; N], [T; N], SetDerivative<T, N>) {
        // `set_output`: `(f * x)[0] + k r`.
        let u_law = || exact::dot(&s.f, &s.x) + s.k * r;
        let (u, gate) = match (cmd, FULL) {
            (Some((u, limited)), true) => (u, self.law.spec.limits.gate(limited)),
            (Some((u, _)), false) => (u, Limited::No),
            (None, true) => {
                let (u, limited) = self.limit(&disc.limiter, u_law());
                (u, self.law.spec.limits.gate(limited))
            }
            (None, false) => (u_law(), Limited::No),
        };
        let e = exact::zip_with(&s.xm, &s.x, |xm, x| xm - x);
        // `ReferenceModel::derivative`: `A_m x_m + b_m r`.
        let dm = exact::zip_with(&exact::mat_vec(am, &s.xm), bm, |y, b| y + b * r);
        (
            plant(&SVector::from(s.x), u).data.0[0],
            dm,
            law.derivative::<FULL, PROJECT>(&s.f, s.k, &e, &s.x, r, gate),
        )
    }

    /// The four stages and the sums of a joint RK4 step from `s0` (`FULL`, `PROJECT` as in
    /// [`Self::joint_stage`]): the plant state and the moving parts at the end of the step,
    /// and the span of the parameters over the stage states.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn rk4_stages<const FULL: bool, const PROJECT: bool>(
        &self,
        (law, rm): (&RegionLaw<T, N>, (&SMatrix<T, N, N>, &[T; N])),
        disc: &MracDisc<T>,
        ev: &MracEval<T, N>,
        r: T,
        s0: &Moving<T, N>,
        h: T,
        plant: &impl Fn(&SVector<T, N>, T) -> SVector<T, N>,
    ) -> ([T; N], Moving<T, N>, Span<T, N>) {
        let two = crate::c::<T>(2.0);
        let mut span = Span::of(s0);
        let cmd = Some((ev.u, ev.limited));
        let (k1x, k1m, k1p) = self.joint_stage::<FULL, PROJECT>(law, rm, disc, r, s0, cmd, plant);
        let s2 = s0.at(h / two, &k1x, &k1m, &k1p);
        span.widen(&s2);
        let (k2x, k2m, k2p) = self.joint_stage::<FULL, PROJECT>(law, rm, disc, r, &s2, None, plant);
        let s3 = s0.at(h / two, &k2x, &k2m, &k2p);
        span.widen(&s3);
        let (k3x, k3m, k3p) = self.joint_stage::<FULL, PROJECT>(law, rm, disc, r, &s3, None, plant);
        let s4 = s0.at(h, &k3x, &k3m, &k3p);
        span.widen(&s4);
        let (k4x, k4m, k4p) = self.joint_stage::<FULL, PROJECT>(law, rm, disc, r, &s4, None, plant);
        let (sixth, third) = (h / crate::c::<T>(6.0), h / crate::c::<T>(3.0));
        // `x += (k1 + k2 2 + k3 2 + k4) h/6`, entry by entry in that order.
        let mut x = s0.x;
        for (m, xm) in x.iter_mut().enumerate() {
            *xm += (k1x[m] + k2x[m] * two + k3x[m] * two + k4x[m]) * sixth;
        }
        let s1 = s0
            .add(sixth, &k1m, &k1p)
            .add(third, &k2m, &k2p)
            .add(third, &k3m, &k3p)
            .add(sixth, &k4m, &k4p);
        (x, s1, span)
    }

    /// [`Block::rk4_joint`] for an MRAC (see there); `FULL` as in [`Self::joint_stage`].
    ///
    /// The step is first taken without projection, which has the same bits when every stage
    /// state's parameters lie strictly inside their bounds ([`Span::inside`], checked for the
    /// first state before and for all after); otherwise (a parameter on or beyond a bound, in
    /// at least one stage) it is taken again with projection, the default's computation.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn rk4_fused<const FULL: bool>(
        &self,
        cont: &mut MracState<T, N, L>,
        disc: &MracDisc<T>,
        ev: &MracEval<T, N>,
        r: T,
        x: &mut SVector<T, N>,
        h: T,
        plant: impl Fn(&SVector<T, N>, T) -> SVector<T, N>,
    ) {
        let (i, j) = (disc.regions.region, disc.regions.ref_region);
        let set = self.law.set(i);
        let law = self.law.region_law(i);
        let bm = self.rm.b(j).data.0[0];
        let consts = (&law, (self.rm.a(j), &bm));
        let s0 = Moving {
            x: x.data.0[0],
            xm: cont.xm.data.0[0],
            f: row(&cont.params.f[set]),
            k: cont.params.k[set],
        };
        let fast = if Span::of(&s0).inside(&law) {
            let step = self.rk4_stages::<FULL, false>(consts, disc, ev, r, &s0, h, &plant);
            step.2.inside(&law).then_some(step)
        } else {
            None
        };
        let (x1, s1, _) = match fast {
            Some(step) => step,
            None => self.rk4_stages::<FULL, true>(consts, disc, ev, r, &s0, h, &plant),
        };
        *x = SVector::from(x1);
        let (sixth, third) = (h / crate::c::<T>(6.0), h / crate::c::<T>(3.0));
        // The idle sets: the default's `v + 0 a` of each of the four sums.
        let (z6, z3) = (T::zero() * sixth, T::zero() * third);
        let plus_zero = |z: T| z == T::zero() && z.is_sign_positive();
        let once = plus_zero(z6) && plus_zero(z3);
        let idle = |v: &mut T| {
            if once {
                *v += T::zero();
            } else {
                *v += z6;
                *v += z3;
                *v += z3;
                *v += z6;
            }
        };
        let params = &mut cont.params;
        for (m, (fm, km)) in params.f.iter_mut().zip(params.k.iter_mut()).enumerate() {
            if m != set {
                fm.iter_mut().for_each(idle);
                idle(km);
            }
        }
        cont.xm = SVector::from(s1.xm);
        params.f[set] = to_row(&s1.f);
        params.k[set] = s1.k;
    }

    /// The command applied for the law's command `u_law` in the limiter's window `st`, and
    /// on which side it was limited (`u_law` itself without active limits).
    #[inline(always)]
    fn limit(&self, st: &LimiterState<T>, u_law: T) -> (T, Limited) {
        let limits = &self.law.spec.limits;
        if limits.is_active() {
            limits.apply(st, u_law)
        } else {
            (u_law, Limited::No)
        }
    }

    /// [`Block::sample`], with the plant region `known` from the caller
    /// ([`Block::sample_in`]) or classified here (`None`).
    #[inline(always)]
    fn sample_known(
        &self,
        cont: &MracState<T, N, L>,
        disc: &mut MracDisc<T>,
        dt: T,
        r: T,
        x: &SVector<T, N>,
        known: Option<usize>,
    ) -> Result<(), StepError> {
        crate::block::check_inputs(r, x)?;
        let prev = disc
            .regions
            .started
            .then_some((disc.regions.region, disc.regions.ref_region));
        let (i, j) = match known {
            Some(i) => self.rm.classify_from_region(i, x, &cont.xm, prev)?,
            None => self.rm.classify_from(x, &cont.xm, prev)?,
        };
        disc.regions = RegionState {
            region: i,
            ref_region: j,
            started: true,
        };
        if self.law.spec.limits.open_period(&mut disc.limiter, dt) {
            disc.limiter.last = Some(self.eval(cont, disc, r, x).u);
        }
        Ok(())
    }
}

/// One evaluation of an MRAC controller (its [`Block::Eval`]): the error and `u`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MracEval<T: Real, const N: usize> {
    /// Tracking error `e = x_m - x`.
    pub e: SVector<T, N>,
    /// The law's command `F_i x + K_i r`.
    pub u_law: T,
    /// The command applied: `u_law` inside the limits' window of this period.
    pub u: T,
    /// Whether (and at which side) the limits changed `u_law`.
    pub limited: Limited,
}

/// Discrete state of an [`Mrac`] controller: its regions and its rate limiter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MracDisc<T: Real> {
    /// The regions decided at the last sample.
    pub regions: RegionState,
    /// The command limits' window of this period and the last command.
    pub limiter: LimiterState<T>,
}

impl<T: Real> MracDisc<T> {
    /// In `regions`, with the window `[-inf, inf]` and no previous command (what a test that
    /// builds a discrete state by hand for an unlimited MRAC needs).
    pub fn in_regions(regions: RegionState) -> Self {
        Self {
            regions,
            limiter: CommandLimits::none().initial(),
        }
    }
}

impl<T: Real, const N: usize, const L: usize, const H: usize> Block<T, N> for Mrac<T, N, L, H> {
    type Cont = MracState<T, N, L>;
    type Disc = MracDisc<T>;
    type Eval = MracEval<T, N>;

    fn initial(&self) -> (Self::Cont, Self::Disc) {
        (
            MracState {
                xm: SVector::zeros(),
                params: self.law.initial(),
            },
            MracDisc {
                regions: RegionState::default(),
                limiter: self.law.spec.limits.initial(),
            },
        )
    }

    #[inline]
    fn sample(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        dt: T,
        r: T,
        x: &SVector<T, N>,
    ) -> Result<(), StepError> {
        self.sample_known(cont, disc, dt, r, x, None)
    }

    /// [`Block::sample`] with the plant region taken from the caller: the reference model's
    /// [`ReferenceModel::classify_from_region`] in place of `classify_from` (the same result).
    #[inline]
    fn sample_in(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        dt: T,
        r: T,
        x: &SVector<T, N>,
        region: usize,
    ) -> Result<(), StepError> {
        self.sample_known(cont, disc, dt, r, x, Some(region))
    }

    #[inline(always)]
    fn eval(&self, cont: &Self::Cont, disc: &Self::Disc, r: T, x: &SVector<T, N>) -> Self::Eval {
        let u_law = self.law.output(&cont.params, disc.regions.region, r, x);
        let (u, limited) = self.limit(&disc.limiter, u_law);
        MracEval {
            e: cont.xm - x,
            u_law,
            u,
            limited,
        }
    }

    #[inline]
    fn u(&self, eval: &Self::Eval) -> T {
        eval.u
    }

    #[inline(always)]
    fn derivative(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
    ) -> Self::Cont {
        // The error of this state (in sampled semantics `eval` is held from the sample).
        let e = cont.xm - x;
        let gate = self.law.spec.limits.gate(eval.limited);
        MracState {
            xm: self.rm.derivative(disc.regions.ref_region, &cont.xm, r),
            params: self
                .law
                .derivative_gated(&cont.params, disc.regions.region, &e, x, r, gate),
        }
    }

    fn output(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        _r: T,
        _x: &SVector<T, N>,
        eval: &Self::Eval,
    ) -> Output<T, N> {
        let s = self.law.set(disc.regions.region);
        Output {
            u: eval.u,
            u_mrac: eval.u_law,
            saturated: eval.limited.is_limited(),
            region: disc.regions.region,
            ref_region: disc.regions.ref_region,
            stage: Stage::Mrac,
            e: eval.e,
            blend: T::one(),
            xm: cont.xm,
            params: Some((cont.params.f[s], cont.params.k[s])),
            ..Output::zero()
        }
    }

    fn constrain(&self, cont: &mut Self::Cont) {
        self.law.constrain(&mut cont.params);
    }

    /// The default's result on the moving parts only: [`Block::rk4_joint`] gives every idle
    /// parameter set (not `self.law.set(region)`) `v + 0` per entry (see there), and from a
    /// finite `v` inside its bounds with a finite `h` that is `v` or `+0` for `v = -0`: finite,
    /// and inside the bounds (which compare `-0` and `+0` equal), where [`clamp`] returns it
    /// unchanged. So clamping and testing the idle sets changes nothing and finds them finite;
    /// `x_m` and the moving set are tested, the moving set clamped, as the default does.
    #[inline]
    fn constrain_joint(&self, cont: &mut Self::Cont, disc: &Self::Disc) -> bool {
        let set = self.law.set(disc.regions.region);
        let (f, k) = (&mut cont.params.f[set], &mut cont.params.k[set]);
        self.law.constrain_set(f, k);
        crate::all_finite(cont.xm.iter()) & crate::all_finite(f.iter()) & k.is_finite()
    }

    /// The default's step with the same bits, fused: the regions, the parameter set, the
    /// laws' constants and the limits are looked up once, and the stage states are the plant
    /// state, `x_m` and the one parameter set that moves, in locals (the default builds and
    /// combines every set in every stage). The other sets have a zero derivative, so the
    /// default adds `0 h/6`, `0 h/3`, `0 h/3`, `0 h/6` to each of their entries; for a
    /// positive (or zero) finite `h` those are `+0`, and `(v + 0) + 0 = v + 0` for every `v`
    /// (`v` itself but `-0` made `+0`; NaN and infinities stay), so one `+ 0` per entry is
    /// the same bits; any other `h` gets the four sums.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn rk4_joint(
        &self,
        cont: &mut Self::Cont,
        disc: &Self::Disc,
        ev: &Self::Eval,
        r: T,
        x: &mut SVector<T, N>,
        h: T,
        plant: impl Fn(&SVector<T, N>, T) -> SVector<T, N>,
    ) {
        let spec = &self.law.spec;
        if spec.limits.is_active() || spec.dead_zone > T::zero() {
            self.rk4_fused::<true>(cont, disc, ev, r, x, h, plant);
        } else {
            self.rk4_fused::<false>(cont, disc, ev, r, x, h, plant);
        }
    }

    fn event_margin(&self, cont: &Self::Cont, disc: &Self::Disc, x: &SVector<T, N>) -> T {
        crate::shared::region_margin(&self.rm, &disc.regions, x, &cont.xm)
    }

    /// An MRAC's discrete state is its regions and, with a rate limit, the window of each
    /// period: events suffice without a rate limit; with one, every sample moves the window.
    fn needs_samples(&self, _disc: &Self::Disc) -> bool {
        self.law.spec.limits.has_rate_limit()
    }

    /// An MRAC's sample decides its regions and the limiter's window; `x_m`, `F` and `K` are
    /// left as they are.
    #[inline]
    fn sample_changes_cont(&self) -> bool {
        false
    }
}

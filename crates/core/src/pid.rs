//! PID on the state error `e = x_m - x` (paper eqs. (13), (48), (49)).
//!
//! ```text
//! u_unsat = k_p^i e + k_i^i z_i + k_d^i N (e - w)        (row gains per region i)
//! z_i'    = e                    (+ anti-windup, below)
//! w'      = N (e - w)            (first-order derivative filter, Astrom & Hagglund 3.3)
//! u       = clamp(u_unsat, u_min, u_max)
//! ```
//!
//! `k_d N (e - w)` is `k_d e` seen through `N / (s + N)`: a realisable derivative. With
//! `N = +inf` (the default) there is no derivative term and every `k_d` must be zero.
//!
//! What a real PID needs beyond the paper:
//! * **output limits** `u_min <= u <= u_max` (default: none, `+-inf`);
//! * **anti-windup** ([`AntiWindup`]): conditional integration (clamping: `z' = 0` while the
//!   output is saturated and `k_i e` pushes further into saturation) or back-calculation
//!   (`z' = e + k_i^T (u - u_unsat) / (|k_i|^2 T_t)`, so `k_i z` tracks the limit with time
//!   constant `T_t`; Astrom & Hagglund, *Advanced PID Control*, 3.5);
//! * **integrator policy on region change** ([`IntegratorPolicy`]): one integrator shared by the
//!   regions (the paper, never reset), one per region, or one reset on each region entry;
//! * **bumpless retuning** ([`Pid::bumpless_transfer`]).
//!
//! Units: `e` in state units; `k_p` in u per state unit; `k_i` in u per (state unit * s); `k_d`
//! in u * s per state unit; `N` in 1/s; `T_t` in s.

use nalgebra::{RowSVector, SVector};

use crate::block::{Block, Continuous};
use crate::refmodel::ReferenceModel;
use crate::shared::RegionState;
use crate::shared::{pid_output, sample_regions};
use crate::{ConfigError, Output, Param, Real, StepError, inf};

/// Row gains of one region: `u = k_p e + k_i z + k_d (filtered e')`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(bound(
        serialize = "T: serde::Serialize",
        deserialize = "T: serde::Deserialize<'de>"
    ))
)]
pub struct PidGains<T: Real, const N: usize> {
    /// Proportional gain (u per state unit).
    pub kp: RowSVector<T, N>,
    /// Integral gain (u per state unit per second).
    pub ki: RowSVector<T, N>,
    /// Derivative gain (u * s per state unit).
    pub kd: RowSVector<T, N>,
}

impl<T: Real, const N: usize> PidGains<T, N> {
    /// PI gains (no derivative), as in the paper's eq. (49).
    pub fn pi(kp: RowSVector<T, N>, ki: RowSVector<T, N>) -> Self {
        Self {
            kp,
            ki,
            kd: RowSVector::zeros(),
        }
    }

    /// PID gains.
    pub fn pid(kp: RowSVector<T, N>, ki: RowSVector<T, N>, kd: RowSVector<T, N>) -> Self {
        Self { kp, ki, kd }
    }
}

/// Integrator anti-windup under output limits.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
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
pub enum AntiWindup<T: Real> {
    /// None: the integrator integrates `e` whatever the limits.
    None,
    /// Conditional integration (clamping).
    #[default]
    Clamping,
    /// Back-calculation with tracking time `T_t` (s, > 0).
    BackCalculation {
        /// Tracking time constant (s).
        tracking_time: T,
    },
}

/// The kind of an [`AntiWindup`] scheme, without its parameters (the scenario file's word).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum AntiWindupKind {
    /// [`AntiWindup::None`].
    None,
    /// [`AntiWindup::Clamping`].
    #[default]
    Clamping,
    /// [`AntiWindup::BackCalculation`].
    BackCalculation,
}

impl AntiWindupKind {
    /// The name used in scenario files and by serde.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Clamping => "clamping",
            Self::BackCalculation => "back_calculation",
        }
    }
}

impl<T: Real> AntiWindup<T> {
    /// The scheme's kind.
    pub fn kind(&self) -> AntiWindupKind {
        match self {
            Self::None => AntiWindupKind::None,
            Self::Clamping => AntiWindupKind::Clamping,
            Self::BackCalculation { .. } => AntiWindupKind::BackCalculation,
        }
    }
}

/// What the integrator does when the plant changes region.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum IntegratorPolicy {
    /// One integrator for all regions, never reset (the paper's and the presets' reading).
    #[default]
    Shared,
    /// One integrator per region, each integrating only while its region is active.
    PerRegion,
    /// One integrator, reset to zero on each region entry.
    #[cfg_attr(feature = "serde", serde(rename = "reset"))]
    ResetOnEntry,
}

impl IntegratorPolicy {
    /// The name used in scenario files and by serde.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Shared => "shared",
            Self::PerRegion => "per_region",
            Self::ResetOnEntry => "reset",
        }
    }
}

/// Everything that configures the PID law; validated by [`Pid::try_new`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(bound(
        serialize = "T: serde::Serialize",
        deserialize = "T: serde::Deserialize<'de>"
    ))
)]
pub struct PidSpec<T: Real, const N: usize, const L: usize> {
    /// Gains per region.
    #[cfg_attr(feature = "serde", serde(with = "crate::serde_arrays"))]
    pub gains: [PidGains<T, N>; L],
    /// Derivative filter coefficient `N` (1/s, > 0); `+inf` means no derivative term.
    pub derivative_filter: T,
    /// Lower output limit (u); `-inf` for none.
    pub u_min: T,
    /// Upper output limit (u); `+inf` for none.
    pub u_max: T,
    /// Anti-windup scheme (acts only when a limit is finite).
    pub anti_windup: AntiWindup<T>,
    /// Integrator policy on region change.
    pub integrator: IntegratorPolicy,
}

impl<T: Real, const N: usize, const L: usize> PidSpec<T, N, L> {
    /// A spec with these gains, no derivative filter, no limits, clamping anti-windup and a
    /// shared integrator.
    pub fn new(gains: [PidGains<T, N>; L]) -> Self {
        Self {
            gains,
            derivative_filter: inf(),
            u_min: -inf::<T>(),
            u_max: inf(),
            anti_windup: AntiWindup::default(),
            integrator: IntegratorPolicy::default(),
        }
    }

    /// Validates the spec against `rm` and builds the controller: `Pid::try_new(rm, self)`.
    ///
    /// # Errors
    /// See [`Pid::try_new`].
    pub fn try_build<const H: usize>(
        self,
        rm: ReferenceModel<T, N, L, H>,
    ) -> Result<Pid<T, N, L, H>, ConfigError> {
        Pid::try_new(rm, self)
    }

    /// Validates the spec for `regions` regions in use.
    pub(crate) fn validate(&self, regions: usize) -> Result<(), ConfigError> {
        let finite = |r: &RowSVector<T, N>| r.iter().all(|v| v.is_finite());
        for (i, g) in self.gains.iter().take(regions).enumerate() {
            for (param, row) in [(Param::Kp, &g.kp), (Param::Ki, &g.ki), (Param::Kd, &g.kd)] {
                if !finite(row) {
                    return Err(ConfigError::NonFinite {
                        param,
                        region: Some(i),
                    });
                }
            }
            if !self.derivative_filter.is_finite() && g.kd.iter().any(|v| *v != T::zero()) {
                return Err(ConfigError::DerivativeNeedsFilter { region: i });
            }
        }
        if !crate::positive(self.derivative_filter) {
            return Err(ConfigError::NotPositive {
                param: Param::DerivativeFilter,
            });
        }
        if crate::is_nan(self.u_min) {
            return Err(ConfigError::NonFinite {
                param: Param::UMin,
                region: None,
            });
        }
        if crate::is_nan(self.u_max) {
            return Err(ConfigError::NonFinite {
                param: Param::UMax,
                region: None,
            });
        }
        if self.u_min > self.u_max {
            return Err(ConfigError::BoundsOrder { param: Param::UMin });
        }
        if let AntiWindup::BackCalculation { tracking_time } = self.anti_windup
            && !crate::positive_finite(tracking_time)
        {
            return Err(ConfigError::NotPositive {
                param: Param::TrackingTime,
            });
        }
        Ok(())
    }
}

/// Continuous state of the PID law: the integrators and the derivative filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidCont<T: Real, const N: usize, const L: usize> {
    /// Integrator states `z` (state units * s); only entry 0 is used unless the policy is
    /// [`IntegratorPolicy::PerRegion`].
    pub z: [SVector<T, N>; L],
    /// Derivative filter state `w` (state units).
    pub w: SVector<T, N>,
}

impl<T: Real, const N: usize, const L: usize> PidCont<T, N, L> {
    /// All zero.
    pub fn zero() -> Self {
        Self {
            z: [SVector::zeros(); L],
            w: SVector::zeros(),
        }
    }
}

impl<T: Real, const N: usize, const L: usize> Continuous<T> for PidCont<T, N, L> {
    fn axpy(&mut self, a: T, d: &Self) {
        for (z, dz) in self.z.iter_mut().zip(d.z.iter()) {
            z.axpy(a, dz, T::one());
        }
        self.w.axpy(a, &d.w, T::one());
    }
    fn is_finite(&self) -> bool {
        crate::all_finite(self.z.iter().flat_map(|z| z.iter())) & crate::all_finite(self.w.iter())
    }
}

/// The parts of a PID output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidParts<T: Real> {
    /// `k_p e`.
    pub p: T,
    /// `k_i z`.
    pub i: T,
    /// Filtered derivative part.
    pub d: T,
    /// `p + i + d`.
    pub unsat: T,
    /// After the limits.
    pub sat: T,
    /// Whether a limit is active.
    pub saturated: bool,
}

impl<T: Real, const N: usize, const L: usize> PidSpec<T, N, L> {
    /// The integrator that region `region` uses.
    #[inline]
    pub(crate) fn z_index(&self, region: usize) -> usize {
        match self.integrator {
            IntegratorPolicy::PerRegion => region,
            IntegratorPolicy::Shared | IntegratorPolicy::ResetOnEntry => 0,
        }
    }

    /// Whether the law has a derivative term (a finite filter coefficient).
    #[inline]
    pub(crate) fn has_derivative(&self) -> bool {
        self.derivative_filter.is_finite()
    }

    /// The PID output parts for plant region `region` and error `e`.
    #[inline]
    pub fn parts(&self, st: &PidCont<T, N, L>, region: usize, e: &SVector<T, N>) -> PidParts<T> {
        self.parts_inlined(st, region, e)
    }

    /// [`Self::parts`], always inlined (the switch's sampled step, where the parts of the
    /// hand-over test are reused by the evaluation; the PID's own step is faster with the call).
    #[inline(always)]
    pub(crate) fn parts_inlined(
        &self,
        st: &PidCont<T, N, L>,
        region: usize,
        e: &SVector<T, N>,
    ) -> PidParts<T> {
        let g = &self.gains[region];
        let p = (g.kp * e)[0];
        let i = (g.ki * st.z[self.z_index(region)])[0];
        let d = if self.has_derivative() {
            (g.kd * (e - st.w))[0] * self.derivative_filter
        } else {
            T::zero()
        };
        let unsat = p + i + d;
        let sat = crate::projection::clamp(unsat, self.u_min, self.u_max);
        PidParts {
            p,
            i,
            d,
            unsat,
            sat,
            saturated: unsat > self.u_max || unsat < self.u_min,
        }
    }

    /// The derivative of the PID state (with anti-windup) for region `region`.
    #[inline]
    pub fn derivative(
        &self,
        st: &PidCont<T, N, L>,
        region: usize,
        e: &SVector<T, N>,
        parts: &PidParts<T>,
    ) -> PidCont<T, N, L> {
        let mut d = PidCont::zero();
        let (dz, dw) = self.derivative_active(&st.w, region, e, parts);
        d.z[self.z_index(region)] = dz;
        d.w = dw;
        d
    }

    /// The parts of [`Self::derivative`] that can be non-zero: the derivative of the
    /// integrator `z[self.z_index(region)]` and that of the filter state `w` (zero without a
    /// derivative term); every other integrator's derivative is zero.
    #[inline(always)]
    pub(crate) fn derivative_active(
        &self,
        w: &SVector<T, N>,
        region: usize,
        e: &SVector<T, N>,
        parts: &PidParts<T>,
    ) -> (SVector<T, N>, SVector<T, N>) {
        let dz = self.integrator_derivative(region, e, parts);
        let dw = if self.has_derivative() {
            self.filter_derivative(w, e)
        } else {
            SVector::zeros()
        };
        (dz, dw)
    }

    /// The derivative of the integrator `z[self.z_index(region)]` (the first part of
    /// [`Self::derivative_active`]): `e`, with anti-windup while `parts` is saturated.
    #[inline(always)]
    pub(crate) fn integrator_derivative(
        &self,
        region: usize,
        e: &SVector<T, N>,
        parts: &PidParts<T>,
    ) -> SVector<T, N> {
        let ki = &self.gains[region].ki;
        let mut dz = *e;
        if parts.saturated {
            match self.anti_windup {
                AntiWindup::None => {}
                AntiWindup::Clamping => {
                    let push = (ki * e)[0];
                    if (parts.unsat > self.u_max && push > T::zero())
                        || (parts.unsat < self.u_min && push < T::zero())
                    {
                        dz = SVector::zeros();
                    }
                }
                AntiWindup::BackCalculation { tracking_time } => {
                    let n2 = ki.norm_squared();
                    if n2 > T::zero() {
                        dz += ki.transpose() * ((parts.sat - parts.unsat) / (n2 * tracking_time));
                    }
                }
            }
        }
        dz
    }

    /// The derivative of the filter state `w` with a derivative term: `N (e - w)` (the second
    /// part of [`Self::derivative_active`]).
    #[inline(always)]
    pub(crate) fn filter_derivative(&self, w: &SVector<T, N>, e: &SVector<T, N>) -> SVector<T, N> {
        (e - w) * self.derivative_filter
    }

    /// Bumpless transfer onto `new` (the same spec with other gains): moves the integrator of
    /// plant region `region` so that the new unsaturated output at `(st, e)` equals this one's,
    /// `z += k_i_new^T (u_old - u_new) / |k_i_new|^2` (Astrom & Hagglund 3.6). `st` is unchanged
    /// on error.
    ///
    /// # Errors
    /// [`ConfigError::BumplessImpossible`] when the new integral gain of `region` is zero, or
    /// when the moved integrator would not be finite (a new integral gain so small that the
    /// division by `|k_i_new|^2` overflows): a sampled controller keeps its state finite, and
    /// one given a non-finite integrator would refuse every later sample.
    pub fn transfer_to(
        &self,
        new: &Self,
        st: &mut PidCont<T, N, L>,
        region: usize,
        e: &SVector<T, N>,
    ) -> Result<(), ConfigError> {
        let old_u = self.parts(st, region, e).unsat;
        let new_u = new.parts(st, region, e).unsat;
        let ki = new.gains[region].ki;
        let n2 = ki.norm_squared();
        if !crate::positive(n2) {
            return Err(ConfigError::BumplessImpossible);
        }
        let zi = new.z_index(region);
        let z = st.z[zi] + ki.transpose() * ((old_u - new_u) / n2);
        if !crate::all_finite(z.iter()) {
            return Err(ConfigError::BumplessImpossible);
        }
        st.z[zi] = z;
        Ok(())
    }

    /// Whether [`Self::on_region_entry`] writes the state (the integrator reset on entry).
    #[inline]
    pub(crate) fn resets_on_entry(&self) -> bool {
        self.integrator == IntegratorPolicy::ResetOnEntry
    }

    /// Applies the integrator policy when the plant enters `region`.
    #[inline]
    pub fn on_region_entry(&self, st: &mut PidCont<T, N, L>, _region: usize) {
        if self.integrator == IntegratorPolicy::ResetOnEntry {
            st.z[0] = SVector::zeros();
        }
    }
}

/// A PID controller tracking its own piecewise-linear reference model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pid<T: Real, const N: usize, const L: usize, const H: usize> {
    rm: ReferenceModel<T, N, L, H>,
    spec: PidSpec<T, N, L>,
}

/// Continuous state of a [`Pid`] controller.
#[derive(Debug, Copy, PartialEq)]
pub struct PidState<T: Real, const N: usize, const L: usize> {
    /// Reference-model state `x_m`.
    pub xm: SVector<T, N>,
    /// PID law state.
    pub pid: PidCont<T, N, L>,
}

// A plain copy: the derived `Clone` of a generic struct clones field by field, which the
// sampled step (a few clones per sample) pays for.
impl<T: Real, const N: usize, const L: usize> Clone for PidState<T, N, L> {
    #[inline]
    fn clone(&self) -> Self {
        *self
    }
}

impl<T: Real, const N: usize, const L: usize> Continuous<T> for PidState<T, N, L> {
    fn axpy(&mut self, a: T, d: &Self) {
        self.xm.axpy(a, &d.xm, T::one());
        self.pid.axpy(a, &d.pid);
    }
    fn is_finite(&self) -> bool {
        crate::all_finite(self.xm.iter()) & self.pid.is_finite()
    }
}

impl<T: Real, const N: usize, const L: usize, const H: usize> Pid<T, N, L, H> {
    /// Validates `spec` against the reference model.
    ///
    /// # Errors
    /// The spec's [`ConfigError`]s: non-finite gains, a derivative gain without filter, a
    /// non-positive filter or tracking time, disordered or NaN limits.
    pub fn try_new(
        rm: ReferenceModel<T, N, L, H>,
        spec: PidSpec<T, N, L>,
    ) -> Result<Self, ConfigError> {
        spec.validate(rm.regions())?;
        Ok(Self { rm, spec })
    }

    /// The reference model.
    pub fn reference_model(&self) -> &ReferenceModel<T, N, L, H> {
        &self.rm
    }

    /// The validated spec.
    pub fn spec(&self) -> &PidSpec<T, N, L> {
        &self.spec
    }

    /// A copy of this controller with new gains, and the integrator of the active region moved
    /// so that the output does not jump at `(r, x)` (bumpless transfer, Astrom & Hagglund 3.6):
    /// `z += k_i_new^T (u_old - u_new) / |k_i_new|^2`.
    ///
    /// # Errors
    /// [`ConfigError::BumplessImpossible`] when the new integral gain of the active region is
    /// zero or the moved integrator would not be finite ([`PidSpec::transfer_to`]); the new
    /// gains' validation errors.
    pub fn bumpless_transfer(
        &self,
        gains: [PidGains<T, N>; L],
        state: &mut PidState<T, N, L>,
        disc: &RegionState,
        x: &SVector<T, N>,
    ) -> Result<Self, ConfigError> {
        let new = Self::try_new(self.rm, PidSpec { gains, ..self.spec })?;
        let e = state.xm - x;
        self.spec
            .transfer_to(&new.spec, &mut state.pid, disc.region, &e)?;
        Ok(new)
    }
}

/// One evaluation of a PID law: the error and the output parts (the [`Block::Eval`] of [`Pid`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidEval<T: Real, const N: usize> {
    /// Tracking error `e = x_m - x`.
    pub e: SVector<T, N>,
    /// The PID output parts with their saturation.
    pub parts: PidParts<T>,
}

impl<T: Real, const N: usize, const L: usize, const H: usize> Block<T, N> for Pid<T, N, L, H> {
    type Cont = PidState<T, N, L>;
    type Disc = RegionState;
    type Eval = PidEval<T, N>;

    fn initial(&self) -> (Self::Cont, Self::Disc) {
        (
            PidState {
                xm: SVector::zeros(),
                pid: PidCont::zero(),
            },
            RegionState::default(),
        )
    }

    fn sample(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        _dt: T,
        r: T,
        x: &SVector<T, N>,
    ) -> Result<(), StepError> {
        sample_regions(&self.rm, &self.spec, &cont.xm, &mut cont.pid, disc, r, x).map(|_| ())
    }

    #[inline]
    fn eval(&self, cont: &Self::Cont, disc: &Self::Disc, _r: T, x: &SVector<T, N>) -> Self::Eval {
        let e = cont.xm - x;
        PidEval {
            e,
            parts: self.spec.parts(&cont.pid, disc.region, &e),
        }
    }

    #[inline]
    fn u(&self, eval: &Self::Eval) -> T {
        eval.parts.sat
    }

    #[inline]
    fn derivative(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
    ) -> Self::Cont {
        // The error of this state (in sampled semantics `eval` is held from the sample while
        // the reference model moves); the parts and their saturation come from `eval`.
        let e = cont.xm - x;
        PidState {
            xm: self.rm.derivative(disc.ref_region, &cont.xm, r),
            pid: self
                .spec
                .derivative(&cont.pid, disc.region, &e, &eval.parts),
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
        pid_output(&eval.parts, disc, eval.e, cont.xm)
    }

    fn event_margin(&self, cont: &Self::Cont, disc: &Self::Disc, x: &SVector<T, N>) -> T {
        crate::shared::region_margin(&self.rm, disc, x, &cont.xm)
    }

    /// A PID's discrete state is its regions only: events suffice.
    fn needs_samples(&self, _disc: &Self::Disc) -> bool {
        false
    }
}

//! The switch controller itself: its settings, its continuous state, and its [`Block`] impl,
//! which ties the PID and MRAC laws, the criteria, the hand-over rules and the identifier
//! together.
//!
//! The final command `(1 - l) u_PID + l u_MRAC` is limited in every stage by
//! [`SwitchSpec::limits`] (position and rate, [`crate::limits`]; none by default), and the MRAC
//! laws are protected while it is limited. The PID stage's integrator keeps the PID's own limits
//! and anti-windup ([`PidSpec::u_min`], [`PidSpec::u_max`]): give the PID the same (or tighter)
//! limits for a PID stage without integrator windup.

use nalgebra::{RowSVector, SVector};

use super::criteria::Criterion;
use super::handover::{Latch, MracInit, SwitchDisc};
use super::identifier::IdentCont;
use crate::block::{Block, Continuous, Method, integrate};
use crate::limits::{CommandLimits, LimitParams, Limited};
use crate::mrac::{MracCont, MracLaw, MracSpec};
use crate::output::IdentEstimate;
use crate::pid::{PidCont, PidGains, PidParts, PidSpec};
use crate::refmodel::ReferenceModel;
use crate::shared::{apply_regions, classify_regions};
use crate::{ConfigError, Output, Param, Real, Stage, StepError, c, inf};

/// Settings of the switch controller; validated by [`Switch::try_new`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(bound(
        serialize = "T: serde::Serialize",
        deserialize = "T: serde::Deserialize<'de>"
    ))
)]
pub struct SwitchSpec<T: Real> {
    /// The hand-over test.
    pub criterion: Criterion<T>,
    /// Stage latching.
    pub latch: Latch,
    /// MRAC parameters at the hand-over.
    pub mrac_init: MracInit,
    /// Whether the laws (11) run during a region's PID stage (the paper: yes).
    pub adapt_in_pid: bool,
    /// Minimum time in the region before a sample can pass (s, `>= 0`).
    pub t_min: T,
    /// Time the criterion must keep passing before the hand-over (s, `>= 0`).
    pub t_hold: T,
    /// Blend time from PID to MRAC after the hand-over (s, `>= 0`; 0 = at once).
    pub t_blend: T,
    /// Time-out: hand over after this long in the region whatever the criterion (s, > 0;
    /// `+inf` = off).
    pub t_max: T,
    /// Limits on the final command in every stage (after the blend), and the MRAC laws'
    /// protection while it is limited (default none; [`crate::limits`]).
    #[cfg_attr(
        feature = "serde",
        serde(default, skip_serializing_if = "CommandLimits::is_none")
    )]
    pub limits: CommandLimits<T>,
}

impl<T: Real> SwitchSpec<T> {
    /// The paper's switch (eq. (16)) with the presets' conventions: `T_min = T_hold = T_blend =
    /// 0`, no time-out, latched stages, parameters continue, adaptation in the PID stage.
    pub fn paper() -> Self {
        Self {
            criterion: Criterion::paper(),
            latch: Latch::Latched,
            mrac_init: MracInit::Continue,
            adapt_in_pid: true,
            t_min: T::zero(),
            t_hold: T::zero(),
            t_blend: T::zero(),
            t_max: inf(),
            limits: CommandLimits::none(),
        }
    }

    /// The residual criterion with its defaults (relative form, `T_min = 0.05 s`).
    pub fn residual() -> Self {
        Self {
            criterion: Criterion::residual(),
            t_min: c(0.05),
            ..Self::paper()
        }
    }

    /// The identifier criterion with its defaults: `T_min = 0.05 s`, `T_hold = 0.5 s`,
    /// `T_blend = 0.5 s`, no adaptation in the PID stage, certainty-equivalence gains at the
    /// hand-over.
    pub fn identifier() -> Self {
        Self {
            criterion: Criterion::identifier(),
            mrac_init: MracInit::CertaintyEquivalence,
            adapt_in_pid: false,
            t_min: c(0.05),
            t_hold: c(0.5),
            t_blend: c(0.5),
            ..Self::paper()
        }
    }

    /// Validates everything and builds the controller:
    /// `Switch::try_new(rm, pid, mrac, self)`.
    ///
    /// # Errors
    /// See [`Switch::try_new`].
    pub fn try_build<const N: usize, const L: usize, const H: usize>(
        self,
        rm: ReferenceModel<T, N, L, H>,
        pid: PidSpec<T, N, L>,
        mrac: MracSpec<T, N, L>,
    ) -> Result<Switch<T, N, L, H>, ConfigError> {
        Switch::try_new(rm, pid, mrac, self)
    }

    /// Validates the settings on their own (what [`Switch::try_new`] checks of them).
    ///
    /// # Errors
    /// [`ConfigError::NotPositive`], [`ConfigError::Negative`], [`ConfigError::OutOfRange`],
    /// [`ConfigError::NonFinite`], [`ConfigError::Incompatible`] naming the setting; the command
    /// limits' errors naming [`Param::SwitchUMin`], [`Param::SwitchUMax`] or
    /// [`Param::SwitchRateLimit`] (see [`crate::mrac::MracLaw::try_new`]).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let pos = |v: T, param| {
            if v > T::zero() && v.is_finite() {
                Ok(())
            } else {
                Err(ConfigError::NotPositive { param })
            }
        };
        let nonneg = |v: T, param| {
            if v >= T::zero() && v.is_finite() {
                Ok(())
            } else {
                Err(ConfigError::Negative { param })
            }
        };
        match self.criterion {
            Criterion::Paper {
                eps,
                singular_guard,
                ..
            } => {
                pos(eps, Param::Eps)?;
                nonneg(singular_guard, Param::SingularGuard)?;
            }
            Criterion::Residual {
                eps_u,
                eps_rel,
                u_floor,
            } => {
                if let Some(e) = eps_u {
                    pos(e, Param::EpsU)?;
                }
                pos(eps_rel, Param::EpsRel)?;
                pos(u_floor, Param::UFloor)?;
            }
            Criterion::Identifier {
                eps_id,
                lambda,
                gamma,
                b_min,
                a0,
                b0,
                rls,
            } => {
                if let Some(r) = rls {
                    nonneg(r.forgetting, Param::Forgetting)?;
                    pos(r.p0, Param::P0)?;
                    if r.p_max < r.p0 || !r.p_max.is_finite() {
                        return Err(ConfigError::OutOfRange { param: Param::PMax });
                    }
                }
                pos(eps_id, Param::EpsId)?;
                pos(lambda, Param::Lambda)?;
                if rls.is_none() {
                    pos(gamma, Param::Gamma)?;
                }
                pos(b_min, Param::BMin)?;
                if !a0.is_finite() {
                    return Err(ConfigError::NonFinite {
                        param: Param::A0,
                        region: None,
                    });
                }
                if b0 <= b_min || !b0.is_finite() {
                    return Err(ConfigError::OutOfRange { param: Param::B0 });
                }
            }
        }
        if self.mrac_init == MracInit::CertaintyEquivalence
            && !matches!(self.criterion, Criterion::Identifier { .. })
        {
            return Err(ConfigError::Incompatible {
                param: Param::MracInit,
            });
        }
        nonneg(self.t_min, Param::TMin)?;
        nonneg(self.t_hold, Param::THold)?;
        nonneg(self.t_blend, Param::TBlend)?;
        if !crate::positive(self.t_max) {
            return Err(ConfigError::NotPositive { param: Param::TMax });
        }
        self.limits.validate(LimitParams::SWITCH)?;
        Ok(())
    }
}

/// The PID/MRAC switch controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Switch<T: Real, const N: usize, const L: usize, const H: usize> {
    rm: ReferenceModel<T, N, L, H>,
    pid: PidSpec<T, N, L>,
    mrac: MracLaw<T, N, L>,
    spec: SwitchSpec<T>,
    /// Where the time in region stops counting: past `T_min` and (if finite) `T_max`.
    region_cap: T,
    /// Whether the command limits are active (`spec.limits.is_active()`, tested once here
    /// rather than with three comparisons at every sample).
    limits_active: bool,
}

/// Continuous state of a [`Switch`] controller.
#[derive(Debug, Copy, PartialEq)]
pub struct SwitchCont<T: Real, const N: usize, const L: usize> {
    /// Reference-model state `x_m`.
    pub xm: SVector<T, N>,
    /// PID law state.
    pub pid: PidCont<T, N, L>,
    /// Adaptive parameters.
    pub mrac: MracCont<T, N, L>,
    /// Identifier state (integrated only with [`Criterion::Identifier`]).
    pub ident: IdentCont<T, N, L>,
}

// A plain copy: the derived `Clone` of a generic struct clones field by field, which the
// sampled step (a few clones per sample) pays for.
impl<T: Real, const N: usize, const L: usize> Clone for SwitchCont<T, N, L> {
    #[inline]
    fn clone(&self) -> Self {
        *self
    }
}

impl<T: Real, const N: usize, const L: usize> Continuous<T> for SwitchCont<T, N, L> {
    fn axpy(&mut self, a: T, d: &Self) {
        self.xm.axpy(a, &d.xm, T::one());
        self.pid.axpy(a, &d.pid);
        self.mrac.axpy(a, &d.mrac);
        self.ident.axpy(a, &d.ident);
    }
    fn is_finite(&self) -> bool {
        crate::all_finite(self.xm.iter())
            & self.pid.is_finite()
            & self.mrac.is_finite()
            & self.ident.is_finite()
    }
}

/// One evaluation of a [`Switch`] (its [`Block::Eval`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwitchEval<T: Real, const N: usize> {
    /// Tracking error `e = x_m - x`.
    pub e: SVector<T, N>,
    /// The PID parts with their saturation.
    pub parts: PidParts<T>,
    /// `u_MRAC = F_i x + K_i r` in the MRAC stage (0 in the PID stage, where it is not applied).
    pub u_mrac: T,
    /// The applied control: `(1 - l) u_PID + l u_MRAC` inside the limits' window.
    pub u: T,
    /// Whether (and at which side) the limits changed the blended command.
    pub limited: Limited,
}

/// The parts of a [`SwitchCont`] that a sampled step moves with the discrete state frozen in
/// plant region `i`: the reference model, the integrator of region `i`, the derivative filter
/// (with a derivative term) and the MRAC parameter set of region `i` (while the laws run).
/// Every other entry's derivative is zero over the step (the identifier is advanced apart, its
/// derivative reading only itself).
#[derive(Clone, Copy)]
struct Moving<T: Real, const N: usize> {
    xm: SVector<T, N>,
    z: SVector<T, N>,
    w: SVector<T, N>,
    f: RowSVector<T, N>,
    k: T,
    /// Whether `w` moves (a derivative term).
    has_w: bool,
    /// Whether `f`, `k` move (the laws run).
    adapt: bool,
}

impl<T: Real, const N: usize> Continuous<T> for Moving<T, N> {
    /// The same sums as [`SwitchCont`]'s `axpy` for the entries that move. Out of line: eight
    /// inlined copies (Euler and RK4) cost about 1 KB of firmware flash for a few instructions.
    #[inline(never)]
    fn axpy(&mut self, a: T, d: &Self) {
        self.add_scaled(a, d);
    }
    fn is_finite(&self) -> bool {
        crate::all_finite(self.xm.iter())
            && crate::all_finite(self.z.iter())
            && (!self.has_w || crate::all_finite(self.w.iter()))
            && (!self.adapt || (crate::all_finite(self.f.iter()) && self.k.is_finite()))
    }
}

impl<T: Real, const N: usize> Moving<T, N> {
    /// What [`Continuous::axpy`] does, inlined.
    #[inline(always)]
    fn add_scaled(&mut self, a: T, d: &Self) {
        self.xm.axpy(a, &d.xm, T::one());
        self.z.axpy(a, &d.z, T::one());
        if d.has_w {
            self.w.axpy(a, &d.w, T::one());
        }
        if d.adapt {
            self.f += d.f * a;
            self.k += a * d.k;
        }
    }

    /// [`Self::add_scaled`] for `has_w = W`, `adapt = A` (the flags of `d`).
    #[cfg(not(target_os = "none"))]
    #[inline(always)]
    fn add_scaled_c<const W: bool, const A: bool>(&mut self, a: T, d: &Self) {
        self.xm.axpy(a, &d.xm, T::one());
        self.z.axpy(a, &d.z, T::one());
        if W {
            self.w.axpy(a, &d.w, T::one());
        }
        if A {
            self.f += d.f * a;
            self.k += a * d.k;
        }
    }

    /// `self + a d` on the moving entries (`has_w = W`, `adapt = A`): what
    /// [`Continuous::axpy`] makes of a copy of `self`.
    #[cfg(not(target_os = "none"))]
    #[inline(always)]
    fn plus_c<const W: bool, const A: bool>(&self, a: T, d: &Self) -> Self {
        let mut m = *self;
        m.add_scaled_c::<W, A>(a, d);
        m
    }
}

/// [`integrate`] of the moving entries: the same sums in the same order. On a hosted target
/// they are inlined, without the copies of the state between the stages, in one body per
/// combination of the flags that are fixed over the step ([`Moving::has_w`],
/// [`Moving::adapt`] and the PID parts' saturation, [`hosted_step`]); on a bare-metal one
/// (`target_os = "none"`, the firmware) this is [`integrate`] with the out-of-line `axpy`,
/// which costs the same there (Cortex-M4F, PIL) and about 900 B less flash.
#[cfg_attr(not(target_os = "none"), inline(always))]
#[cfg_attr(target_os = "none", inline)]
fn integrate_moving<T: Real, const N: usize, const L: usize, const H: usize>(
    start: &Moving<T, N>,
    moved: &mut Moving<T, N>,
    dt: T,
    method: Method,
    f: &MovingField<'_, T, N, L, H>,
) {
    #[cfg(target_os = "none")]
    integrate(start, moved, dt, method, |m| f.at(m));
    #[cfg(not(target_os = "none"))]
    {
        *moved = match (start.has_w, start.adapt, f.eval.parts.saturated) {
            (false, false, false) => {
                hosted_step::<T, N, L, H, false, false, false>(start, dt, method, f)
            }
            (false, false, true) => {
                hosted_step::<T, N, L, H, false, false, true>(start, dt, method, f)
            }
            (false, true, false) => {
                hosted_step::<T, N, L, H, false, true, false>(start, dt, method, f)
            }
            (false, true, true) => {
                hosted_step::<T, N, L, H, false, true, true>(start, dt, method, f)
            }
            (true, false, false) => {
                hosted_step::<T, N, L, H, true, false, false>(start, dt, method, f)
            }
            (true, false, true) => {
                hosted_step::<T, N, L, H, true, false, true>(start, dt, method, f)
            }
            (true, true, false) => {
                hosted_step::<T, N, L, H, true, true, false>(start, dt, method, f)
            }
            (true, true, true) => hosted_step::<T, N, L, H, true, true, true>(start, dt, method, f),
        };
    }
}

/// The hosted body of [`integrate_moving`] for `has_w = W`, `adapt = A` and the PID parts'
/// saturation `S` (all three fixed over the step): Euler `c + dt k1`, or RK4 with the stages
/// `c + dt/2 k1`, `c + dt/2 k2`, `c + dt k3` and the result
/// `c + dt/6 k1 + 2 dt/6 k2 + 2 dt/6 k3 + dt/6 k4`, each sum entry by entry in this order
/// (what [`integrate`] with [`Moving`]'s `axpy` computes). With the flags known the stages
/// carry no test of them, `w` is neither summed nor derived without a derivative term, and
/// without saturation the integrator's derivative is the error itself.
#[cfg(not(target_os = "none"))]
#[inline(always)]
fn hosted_step<
    T: Real,
    const N: usize,
    const L: usize,
    const H: usize,
    const W: bool,
    const A: bool,
    const S: bool,
>(
    start: &Moving<T, N>,
    dt: T,
    method: Method,
    f: &MovingField<'_, T, N, L, H>,
) -> Moving<T, N> {
    match method {
        Method::Euler => start.plus_c::<W, A>(dt, &f.at_c::<W, A, S>(start)),
        Method::Rk4 => {
            let half = dt * c::<T>(0.5);
            let k1 = f.at_c::<W, A, S>(start);
            let k2 = f.at_c::<W, A, S>(&start.plus_c::<W, A>(half, &k1));
            let k3 = f.at_c::<W, A, S>(&start.plus_c::<W, A>(half, &k2));
            let k4 = f.at_c::<W, A, S>(&start.plus_c::<W, A>(dt, &k3));
            let sixth = dt / c::<T>(6.0);
            let third = sixth * c::<T>(2.0);
            let mut m = *start;
            m.add_scaled_c::<W, A>(sixth, &k1);
            m.add_scaled_c::<W, A>(third, &k2);
            m.add_scaled_c::<W, A>(third, &k3);
            m.add_scaled_c::<W, A>(sixth, &k4);
            m
        }
    }
}

/// What the hand-over test computed at a sample and the evaluation reuses: the error
/// `x_m - x` and the PID parts.
type Tested<T, const N: usize> = (SVector<T, N>, PidParts<T>);

/// The derivative of the moving entries with the sample's frozen arguments: what the sampled
/// advance integrates (a struct, not a closure, so that the hosted RK4 inlines it).
struct MovingField<'a, T: Real, const N: usize, const L: usize, const H: usize> {
    switch: &'a Switch<T, N, L, H>,
    i: usize,
    j: usize,
    r: T,
    x: &'a SVector<T, N>,
    eval: &'a SwitchEval<T, N>,
    gate: Limited,
}

impl<T: Real, const N: usize, const L: usize, const H: usize> MovingField<'_, T, N, L, H> {
    /// [`Switch::moving_derivative`] at `m` (the bare-metal advance's field, and the tests'
    /// reference for the hosted one).
    #[cfg(any(target_os = "none", test))]
    #[inline(always)]
    fn at(&self, m: &Moving<T, N>) -> Moving<T, N> {
        self.switch
            .moving_derivative(m, self.i, self.j, self.r, self.x, self.eval, self.gate)
    }

    /// [`Self::at`] for `has_w = W`, `adapt = A` and the PID parts' saturation `S` (the
    /// flags of `m` and of the evaluation): [`Switch::moving_derivative_c`].
    #[cfg(not(target_os = "none"))]
    #[inline(always)]
    fn at_c<const W: bool, const A: bool, const S: bool>(&self, m: &Moving<T, N>) -> Moving<T, N> {
        self.switch
            .moving_derivative_c::<W, A, S>(m, self.i, self.j, self.r, self.x, self.eval, self.gate)
    }
}

/// The identifier's part of the sampled advance (its derivative reads only itself), out of
/// line: the step without the identifier criterion does not carry its code inline (about 1 KB
/// of firmware flash).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn integrate_ident<T: Real, const N: usize, const L: usize>(
    ident: &IdentCont<T, N, L>,
    next: &mut IdentCont<T, N, L>,
    criterion: &Criterion<T>,
    i: usize,
    x: &SVector<T, N>,
    u: T,
    dt: T,
    method: Method,
) {
    integrate(ident, next, dt, method, |id| {
        id.derivative(criterion, i, x, u)
    });
}

/// `v + 0` for every entry: what adding a zero derivative `a * 0 = +0` (with `a >= 0`) any
/// number of times gives (`v` itself, except `-0` which becomes `+0`).
#[inline]
fn plus_zero<T: Real, const R: usize, const C: usize>(m: &mut nalgebra::SMatrix<T, R, C>) {
    for v in m.iter_mut() {
        *v += T::zero();
    }
}

impl<T: Real, const N: usize, const L: usize, const H: usize> Switch<T, N, L, H> {
    /// Validates the PID, MRAC and switch settings against the reference model.
    ///
    /// # Errors
    /// The [`ConfigError`]s of [`PidSpec`], [`MracLaw::try_new`] and the switch settings
    /// (`eps`, thresholds and `T_max` > 0; guard, `T_min`, `T_hold`, `T_blend` >= 0).
    pub fn try_new(
        rm: ReferenceModel<T, N, L, H>,
        pid: PidSpec<T, N, L>,
        mrac: MracSpec<T, N, L>,
        spec: SwitchSpec<T>,
    ) -> Result<Self, ConfigError> {
        pid.validate(rm.regions())?;
        let mrac = MracLaw::try_new(mrac, &rm)?;
        spec.validate()?;
        let region_cap = if spec.t_max.is_finite() {
            spec.t_min.max(spec.t_max)
        } else {
            spec.t_min
        };
        Ok(Self {
            rm,
            pid,
            mrac,
            spec,
            region_cap,
            limits_active: spec.limits.is_active(),
        })
    }

    /// The reference model.
    pub fn reference_model(&self) -> &ReferenceModel<T, N, L, H> {
        &self.rm
    }

    /// The switch settings.
    pub fn spec(&self) -> &SwitchSpec<T> {
        &self.spec
    }

    /// The MRAC law.
    pub fn mrac(&self) -> &MracLaw<T, N, L> {
        &self.mrac
    }

    /// The PID law.
    pub fn pid(&self) -> &PidSpec<T, N, L> {
        &self.pid
    }

    /// A copy of this controller with new PID gains (for its PID stage and the PID part of
    /// the blend), and the integrator of the active region moved so that `u_PID` does not jump
    /// at `x` (the maths of [`crate::pid::Pid::bumpless_transfer`]); `cont` is unchanged on
    /// error.
    ///
    /// # Errors
    /// [`ConfigError::BumplessImpossible`] when the new integral gain of the active region is
    /// zero or the moved integrator would not be finite ([`PidSpec::transfer_to`]); the new
    /// gains' validation errors.
    pub fn bumpless_transfer(
        &self,
        gains: [PidGains<T, N>; L],
        cont: &mut SwitchCont<T, N, L>,
        disc: &SwitchDisc<T, N, L>,
        x: &SVector<T, N>,
    ) -> Result<Self, ConfigError> {
        let new = self.with_pid_gains(gains)?;
        let e = cont.xm - x;
        self.pid
            .transfer_to(&new.pid, &mut cont.pid, disc.regions.region, &e)?;
        Ok(new)
    }

    /// A copy of this controller with new PID gains, validated, the state left alone (not
    /// bumpless: see [`Self::bumpless_transfer`]).
    ///
    /// # Errors
    /// The new gains' validation errors.
    pub fn with_pid_gains(&self, gains: [PidGains<T, N>; L]) -> Result<Self, ConfigError> {
        let pid = PidSpec { gains, ..self.pid };
        pid.validate(self.rm.regions())?;
        Ok(Self { pid, ..*self })
    }

    /// [`Block::eval`] given the error `e = x_m - x` and the PID parts at `(cont, e)` (which
    /// [`Self::sample_with`] has computed for the hand-over test in the PID stage).
    // Inlined into the sampled step on hosted targets (about 50 instructions less on x86-64);
    // on bare metal inlining it too gives -65 instructions on the Cortex-M4F for 152 B more
    // flash, left out to keep the size example's margin.
    #[cfg_attr(not(target_os = "none"), inline(always))]
    #[cfg_attr(target_os = "none", inline)]
    fn eval_from(
        &self,
        cont: &SwitchCont<T, N, L>,
        disc: &SwitchDisc<T, N, L>,
        r: T,
        x: &SVector<T, N>,
        e: SVector<T, N>,
        parts: PidParts<T>,
    ) -> SwitchEval<T, N> {
        let i = disc.regions.region;
        let (u_mrac, u) = if disc.stage[i] == Stage::Mrac {
            let u_mrac = self.mrac.output(&cont.mrac, i, r, x);
            let l = disc.blend;
            (u_mrac, (T::one() - l) * parts.sat + l * u_mrac)
        } else {
            (T::zero(), parts.sat)
        };
        let limits = &self.spec.limits;
        let (u, limited) = if self.limits_active {
            limits.apply(&disc.limiter, u)
        } else {
            (u, Limited::No)
        };
        SwitchEval {
            e,
            parts,
            u_mrac,
            u,
            limited,
        }
    }

    /// One parameter set clamped into the projection bounds, entry by entry as
    /// [`MracLaw::constrain`] clamps every set (the hosted sampled advance's).
    #[cfg(not(target_os = "none"))]
    #[inline(always)]
    fn clamp_set(&self, f: &mut RowSVector<T, N>, k: &mut T) {
        let b = self.mrac.spec();
        for j in 0..N {
            f[j] = crate::projection::clamp(f[j], b.f_min[j], b.f_max[j]);
        }
        *k = crate::projection::clamp(*k, b.k_min, b.k_max);
    }

    /// The derivative of the moving entries ([`Moving`]) in plant region `i`, reference-model
    /// region `j`: the entries [`Block::derivative`] computes for them (the bare-metal
    /// advance's; the hosted one uses [`Self::moving_derivative_c`]).
    #[cfg(any(target_os = "none", test))]
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn moving_derivative(
        &self,
        m: &Moving<T, N>,
        i: usize,
        j: usize,
        r: T,
        x: &SVector<T, N>,
        eval: &SwitchEval<T, N>,
        gate: Limited,
    ) -> Moving<T, N> {
        let e = m.xm - x;
        let (dz, dw) = self.pid.derivative_active(&m.w, i, &e, &eval.parts);
        let (df, dk) = if m.adapt {
            self.mrac.derivative_set(&m.f, m.k, i, &e, x, r, gate)
        } else {
            (RowSVector::zeros(), T::zero())
        };
        Moving {
            xm: self.rm.derivative(j, &m.xm, r),
            z: dz,
            w: dw,
            f: df,
            k: dk,
            has_w: m.has_w,
            adapt: m.adapt,
        }
    }

    /// [`Self::moving_derivative`] for `has_w = W`, `adapt = A` (the flags of `m`) and the
    /// PID parts' saturation `S` (`eval.parts.saturated`): the same operations, without the
    /// tests of the flags; without a derivative term `w`'s derivative is left zero (never
    /// summed), and without saturation the integrator's derivative is `e`.
    #[cfg(not(target_os = "none"))]
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn moving_derivative_c<const W: bool, const A: bool, const S: bool>(
        &self,
        m: &Moving<T, N>,
        i: usize,
        j: usize,
        r: T,
        x: &SVector<T, N>,
        eval: &SwitchEval<T, N>,
        gate: Limited,
    ) -> Moving<T, N> {
        let e = m.xm - x;
        let dz = if S {
            self.pid.integrator_derivative(i, &e, &eval.parts)
        } else {
            e
        };
        let dw = if W {
            self.pid.filter_derivative(&m.w, &e)
        } else {
            SVector::zeros()
        };
        let (df, dk) = if A {
            self.mrac.derivative_set(&m.f, m.k, i, &e, x, r, gate)
        } else {
            (RowSVector::zeros(), T::zero())
        };
        Moving {
            xm: self.rm.derivative(j, &m.xm, r),
            z: dz,
            w: dw,
            f: df,
            k: dk,
            has_w: W,
            adapt: A,
        }
    }

    /// [`Block::sample`], calling `save` with the continuous state before anything writes it
    /// (after the errors, which come first). Returns the error `x_m - x` and the PID parts of
    /// the hand-over test when it ran (the plant's region in its PID stage): those of the
    /// state it leaves, since the hand-over writes only the parameters.
    #[inline]
    fn sample_with(
        &self,
        cont: &mut SwitchCont<T, N, L>,
        disc: &mut SwitchDisc<T, N, L>,
        dt: T,
        r: T,
        x: &SVector<T, N>,
        save: &mut impl FnMut(&SwitchCont<T, N, L>),
    ) -> Result<Option<Tested<T, N>>, StepError> {
        let first = !disc.regions.started;
        if !first && !crate::positive_finite(dt) {
            return Err(StepError::BadTimeStep);
        }
        let regions = classify_regions(&self.rm, &disc.regions, &cont.xm, r, x)?;
        if regions.writes_pid(&self.pid) {
            save(cont);
        }
        let entered = apply_regions(
            &self.pid,
            &cont.xm,
            &mut cont.pid,
            &mut disc.regions,
            regions,
            x,
        );
        if !first {
            disc.advance(dt, &self.spec, self.region_cap);
        }
        let i = disc.regions.region;
        if entered {
            disc.enter(i, self.spec.latch);
        }
        disc.x_hat = None;
        disc.criterion = None;
        disc.handover = false;
        let mut tested = None;
        if disc.stage[i] == Stage::Pid {
            let e = cont.xm - x;
            // Inlined on a hosted target, where `eval` reuses the parts (about 40 instructions
            // less on x86-64); a call on bare metal (flash).
            #[cfg(not(target_os = "none"))]
            let parts = self.pid.parts_inlined(&cont.pid, i, &e);
            #[cfg(target_os = "none")]
            let parts = self.pid.parts(&cont.pid, i, &e);
            tested = Some((e, parts));
            let u_pid = parts.sat;
            let s = self.mrac.set(i);
            let (ok, xh, val) = self.spec.criterion.evaluate(
                &cont.mrac.f[s],
                cont.mrac.k[s],
                cont.ident.xn_hat,
                cont.ident.b[i],
                r,
                x,
                u_pid,
            );
            disc.x_hat = xh;
            disc.criterion = val;
            if disc.decide(i, ok, &self.spec) {
                save(cont);
                match self.spec.mrac_init {
                    MracInit::Continue => {}
                    MracInit::Zero => {
                        cont.mrac.f[s] = RowSVector::zeros();
                        cont.mrac.k[s] = T::zero();
                    }
                    MracInit::CertaintyEquivalence => {
                        let (f, k) = self.certainty_equivalence(&cont.ident, i);
                        cont.mrac.f[s] = f;
                        cont.mrac.k[s] = k;
                    }
                }
                self.mrac.constrain(&mut cont.mrac);
            }
        }
        disc.update_blend(i, self.spec.t_blend);
        // A rate limit makes the limits active: without them nothing to open.
        if self.limits_active && self.spec.limits.open_period(&mut disc.limiter, dt) {
            disc.limiter.last = Some(self.eval(cont, disc, r, x).u);
        }
        Ok(tested)
    }

    /// The certainty-equivalence gains of region `i` from the identifier's estimate: the
    /// least-squares solution of (8) with the known shift rows, `F_i = (a_m,n - a_hat) / b_hat`,
    /// `K_i = b_m,n / b_hat` (`a_m,n`, `b_m,n`: the last rows of `A_mi`, `b_mi`).
    pub fn certainty_equivalence(
        &self,
        ident: &IdentCont<T, N, L>,
        i: usize,
    ) -> (RowSVector<T, N>, T) {
        ident.certainty_equivalence(self.rm.a(i), self.rm.b(i), i)
    }
}

impl<T: Real, const N: usize, const L: usize, const H: usize> Block<T, N> for Switch<T, N, L, H> {
    type Cont = SwitchCont<T, N, L>;
    type Disc = SwitchDisc<T, N, L>;
    type Eval = SwitchEval<T, N>;

    fn initial(&self) -> (Self::Cont, Self::Disc) {
        (
            SwitchCont {
                xm: SVector::zeros(),
                pid: PidCont::zero(),
                mrac: self.mrac.initial(),
                ident: IdentCont::initial(&self.spec.criterion),
            },
            SwitchDisc {
                limiter: self.spec.limits.initial(),
                ..SwitchDisc::initial()
            },
        )
    }

    fn sample(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        dt: T,
        r: T,
        x: &SVector<T, N>,
    ) -> Result<(), StepError> {
        self.sample_with(cont, disc, dt, r, x, &mut |_| {})
            .map(|_| ())
    }

    /// The discrete logic on the state in place, keeping a copy of the continuous state (the
    /// first time only) before the rare writes to it: the derivative filter's start, the
    /// integrator's reset on entry, the parameters at a hand-over. When no copy was taken
    /// nothing wrote `cont`, which is then as finite as it was: finite, as `Sampled` keeps it
    /// (the trait's default would test it again), so only a written state is tested.
    #[inline]
    fn sample_checked(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        dt: T,
        r: T,
        x: &SVector<T, N>,
    ) -> Result<Self::Eval, StepError> {
        let saved_disc = *disc;
        let mut saved: Option<SwitchCont<T, N, L>> = None;
        // Its errors come before anything is written.
        let tested = self.sample_with(cont, disc, dt, r, x, &mut |c| {
            if saved.is_none() {
                saved = Some(*c);
            }
        })?;
        // On a hosted target the evaluation reuses the hand-over test's error and PID parts
        // (the same values: nothing after the test writes `x_m` or the PID state).
        #[cfg(not(target_os = "none"))]
        let ev = match tested {
            Some((e, parts)) => self.eval_from(cont, disc, r, x, e, parts),
            None => self.eval(cont, disc, r, x),
        };
        #[cfg(target_os = "none")]
        let ev = {
            let _ = tested;
            self.eval(cont, disc, r, x)
        };
        if !ev.u.is_finite() || (saved.is_some() && !cont.is_finite()) {
            *disc = saved_disc;
            if let Some(c) = saved {
                *cont = c;
            }
            return Err(StepError::NonFiniteOutput);
        }
        Ok(ev)
    }

    // Inlined into the sampled step on hosted targets (about 50 instructions less on x86-64);
    // on bare metal inlining it too gives -65 instructions on the Cortex-M4F for 152 B more
    // flash, left out to keep the size example's margin.
    #[cfg_attr(not(target_os = "none"), inline(always))]
    #[cfg_attr(target_os = "none", inline)]
    fn eval(&self, cont: &Self::Cont, disc: &Self::Disc, r: T, x: &SVector<T, N>) -> Self::Eval {
        let e = cont.xm - x;
        let parts = self.pid.parts(&cont.pid, disc.regions.region, &e);
        self.eval_from(cont, disc, r, x, e, parts)
    }

    #[inline]
    fn u(&self, eval: &Self::Eval) -> T {
        eval.u
    }

    fn output(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
    ) -> Output<T, N> {
        let mut out = Output::zero();
        self.output_into(cont, disc, r, x, eval, &mut out);
        out
    }

    /// Every field written in place.
    #[inline]
    fn output_into(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
        out: &mut Output<T, N>,
    ) {
        let i = disc.regions.region;
        let stage = disc.stage[i];
        let s = self.mrac.set(i);
        let parts = &eval.parts;
        *out = Output {
            u: eval.u,
            u_p: parts.p,
            u_i: parts.i,
            u_d: parts.d,
            u_pid_unsat: parts.unsat,
            u_pid_sat: parts.sat,
            saturated: parts.saturated | eval.limited.is_limited(),
            u_mrac: if stage == Stage::Mrac {
                eval.u_mrac
            } else {
                self.mrac.output(&cont.mrac, i, r, x)
            },
            region: i,
            ref_region: disc.regions.ref_region,
            stage,
            handover: disc.handover,
            e: eval.e,
            x_hat: disc.x_hat,
            criterion: disc.criterion,
            blend: disc.blend,
            xm: cont.xm,
            params: Some((cont.mrac.f[s], cont.mrac.k[s])),
            ident: if let Criterion::Identifier { .. } = self.spec.criterion {
                Some(IdentEstimate {
                    a: cont.ident.a[i],
                    b: cont.ident.b[i],
                    xn_hat: cont.ident.xn_hat,
                })
            } else {
                None
            },
            fault: None,
        };
    }

    fn derivative(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
    ) -> Self::Cont {
        let i = disc.regions.region;
        // The error of this state (in sampled semantics `eval` is held from the sample while
        // the reference model moves); the PID parts and the applied `u` come from `eval`.
        let e = &(cont.xm - x);
        let adapt = disc.stage[i] == Stage::Mrac || self.spec.adapt_in_pid;
        let ident = if let Criterion::Identifier { .. } = self.spec.criterion {
            cont.ident.derivative(&self.spec.criterion, i, x, eval.u)
        } else {
            IdentCont::zero()
        };
        SwitchCont {
            ident,
            xm: self.rm.derivative(disc.regions.ref_region, &cont.xm, r),
            pid: self.pid.derivative(&cont.pid, i, e, &eval.parts),
            mrac: if adapt {
                let gate = self.spec.limits.gate(eval.limited);
                self.mrac.derivative_gated(&cont.mrac, i, e, x, r, gate)
            } else {
                MracCont::zero()
            },
        }
    }

    fn constrain(&self, cont: &mut Self::Cont) {
        self.mrac.constrain(&mut cont.mrac);
        cont.ident.constrain(&self.spec.criterion);
    }

    /// The sampled advance on the entries that move (`Moving`, and the identifier when it
    /// runs), with the same operations in the same order as the default whole-state
    /// [`crate::block::integrate`]: each entry of the result is `c + a1 d1 + ...` over its own
    /// derivatives, and an entry whose derivative is zero at every stage (another region's
    /// integrator or parameter set, `w` without a derivative term) comes out as `c + 0`, which
    /// is what the whole-state sums of `+0` give. The moving entries are advanced (and the
    /// parameters and the identifier constrained) in locals and written into `cont` only when
    /// they are finite: the others are `c + 0` of a finite `c`, then clamped to their bounds.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn advance_sampled(
        &self,
        cont: &mut Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
        dt: T,
        method: Method,
    ) -> bool {
        let i = disc.regions.region;
        let j = disc.regions.ref_region;
        let zi = self.pid.z_index(i);
        let s = self.mrac.set(i);
        let has_w = self.pid.has_derivative();
        let adapt = disc.stage[i] == Stage::Mrac || self.spec.adapt_in_pid;
        let gate = self.spec.limits.gate(eval.limited);
        let start = Moving {
            xm: cont.xm,
            z: cont.pid.z[zi],
            w: cont.pid.w,
            f: cont.mrac.f[s],
            k: cont.mrac.k[s],
            has_w,
            adapt,
        };
        let field = MovingField {
            switch: self,
            i,
            j,
            r,
            x,
            eval,
            gate,
        };
        let mut moved = start;
        integrate_moving(&start, &mut moved, dt, method, &field);
        // The moving set as `constrain` leaves it: on a hosted target clamped alone (the
        // others are below); on bare metal every set as `constrain` leaves it, in a copy (the
        // sets that did not move are `c + 0`), which costs less there than the two paths.
        #[cfg(not(target_os = "none"))]
        if adapt {
            self.clamp_set(&mut moved.f, &mut moved.k);
        }
        #[cfg(target_os = "none")]
        let mrac = {
            let mut mrac = cont.mrac;
            for f in mrac.f.iter_mut() {
                plus_zero(f);
            }
            for k in mrac.k.iter_mut() {
                *k += T::zero();
            }
            if adapt {
                mrac.f[s] = moved.f;
                mrac.k[s] = moved.k;
            }
            self.mrac.constrain(&mut mrac);
            moved.f = mrac.f[s];
            moved.k = mrac.k[s];
            mrac
        };
        let finite = crate::all_finite(moved.xm.iter())
            && crate::all_finite(moved.z.iter())
            && (!has_w || crate::all_finite(moved.w.iter()))
            && (!adapt || (crate::all_finite(moved.f.iter()) && moved.k.is_finite()));
        if !finite {
            return false;
        }
        // As in `derivative`: the identifier moves with its criterion (and is otherwise left
        // alone: inactive, its `constrain` does nothing).
        if let Criterion::Identifier { .. } = self.spec.criterion {
            let crit = &self.spec.criterion;
            let mut ident = cont.ident;
            integrate_ident(&cont.ident, &mut ident, crit, i, x, eval.u, dt, method);
            ident.constrain(crit);
            if !ident.is_finite() {
                return false;
            }
            cont.ident = ident;
        }
        // Committed: the entries that did not move are `c + 0`.
        cont.xm = moved.xm;
        for z in cont.pid.z.iter_mut() {
            plus_zero(z);
        }
        cont.pid.z[zi] = moved.z;
        if has_w {
            cont.pid.w = moved.w;
        } else {
            plus_zero(&mut cont.pid.w);
        }
        // Hosted: in place, the sets that did not move are `c + 0`, clamped as by `constrain`
        // (a caller's state may hold a set outside the bounds: the fields are public); the
        // moving set is the one clamped above.
        #[cfg(not(target_os = "none"))]
        for (t, (f, k)) in cont
            .mrac
            .f
            .iter_mut()
            .zip(cont.mrac.k.iter_mut())
            .enumerate()
        {
            if adapt && t == s {
                *f = moved.f;
                *k = moved.k;
            } else {
                plus_zero(f);
                *k += T::zero();
                self.clamp_set(f, k);
            }
        }
        #[cfg(target_os = "none")]
        {
            cont.mrac = mrac;
        }
        true
    }

    fn event_margin(&self, cont: &Self::Cont, disc: &Self::Disc, x: &SVector<T, N>) -> T {
        crate::shared::region_margin(&self.rm, &disc.regions, x, &cont.xm)
    }

    /// The hand-over test runs at samples while the plant's region is in its PID stage, and the
    /// blend weight advances at samples until it reaches 1; in the MRAC stage with the blend
    /// done, only region changes (events) touch the discrete state.
    fn needs_samples(&self, disc: &Self::Disc) -> bool {
        let i = disc.regions.region;
        disc.stage.get(i).is_none_or(|s| *s == Stage::Pid)
            || disc.blend < T::one()
            || self.spec.limits.has_rate_limit()
    }
}

#[cfg(test)]
mod tests {
    //! The two builds of the sampled advance's RK4 against each other: the hosted
    //! `integrate_moving` (inlined, one body per `(has_w, adapt, saturated)`) and the
    //! bare-metal one (`integrate` with `Moving`'s out-of-line `axpy`), which only the
    //! firmware compiles. `tests/advance.rs` compares the
    //! hosted advance with the whole-state default; this ties the bare-metal body to it, since
    //! the host's test runs never compile that body.
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;
    use crate::prelude::*;
    use nalgebra::{matrix, vector};
    use std::format;
    use std::string::String;

    /// The paper's settings (as in the integration tests' `common`): reference model (47), PI
    /// gains (49) or those with a filtered derivative term, `P_m` (50); with `limited` the
    /// PID's output limited to `[-2, 2]` with back-calculation (so that its parts saturate).
    fn switch<T: Real>(derivative: bool, adapt_in_pid: bool, limited: bool) -> Switch<T, 2, 2, 1> {
        let c = |v: f64| nalgebra::convert::<f64, T>(v);
        let rm = ReferenceModel::try_new(
            Partition::threshold(0, c(0.1)).unwrap(),
            [
                matrix![c(0.0), c(1.0); c(-10.0), c(-5.0)],
                matrix![c(0.0), c(1.0); c(-5.0), c(-5.0)],
            ],
            [vector![c(0.0), c(2.0)], vector![c(0.0), c(2.0)]],
            RefRegionSource::ReferenceState,
        )
        .unwrap();
        let kd = if derivative { [0.5, 0.2] } else { [0.0, 0.0] };
        let gains = [
            PidGains::pid(
                matrix![c(20.0), c(1.0)],
                matrix![c(10.0), c(1.0)],
                matrix![c(kd[0]), c(0.1)],
            ),
            PidGains::pid(
                matrix![c(15.0), c(3.0)],
                matrix![c(2.0), c(2.0)],
                matrix![c(kd[1]), c(0.3)],
            ),
        ];
        let gains = if derivative {
            gains
        } else {
            [0, 1].map(|i| PidGains::pi(gains[i].kp, gains[i].ki))
        };
        let pid = PidSpec {
            derivative_filter: if derivative { c(50.0) } else { inf() },
            ..PidSpec::new(gains)
        };
        let pid = if limited {
            PidSpec {
                u_min: c(-2.0),
                u_max: c(2.0),
                anti_windup: AntiWindup::BackCalculation {
                    tracking_time: c(0.5),
                },
                ..pid
            }
        } else {
            pid
        };
        let p_m = [
            matrix![c(3.0), c(1.0); c(1.0), c(1.0)],
            matrix![c(3.0), c(1.0); c(1.0), c(2.0)],
        ];
        let mrac = MracSpec::new(p_m).with_bounds(c(-1000.0), c(1000.0));
        let spec = SwitchSpec {
            adapt_in_pid,
            ..SwitchSpec::paper()
        };
        Switch::try_new(rm, pid, mrac, spec).unwrap()
    }

    fn entries<T: Real>(m: &Moving<T, 2>) -> String {
        format!("{:?} {:?} {:?} {:?} {:?}", m.xm, m.z, m.w, m.f, m.k)
    }

    /// Drives the block's own sampled step on deterministic inputs (both regions, and now and
    /// then a period long enough to overflow the advance); at every sample both builds advance
    /// the moving entries from the same start, and must agree entry for entry (`Debug` prints
    /// every float exactly, signed zeros included).
    fn compare<T: Real>() {
        let c = |v: f64| nalgebra::convert::<f64, T>(v);
        let mut seen = [[[false; 2]; 2]; 2];
        for (derivative, adapt_in_pid, limited) in [
            (false, false, false),
            (false, true, false),
            (true, false, false),
            (true, true, false),
            (false, false, true),
            (false, true, true),
            (true, false, true),
            (true, true, true),
        ] {
            let sw = switch::<T>(derivative, adapt_in_pid, limited);
            for method in [Method::Euler, Method::Rk4] {
                let (mut cont, mut disc) = sw.initial();
                let mut dt = c(0.01);
                for k in 0..600_u32 {
                    let kf = f64::from(k);
                    let r = c(if (k / 100) % 2 == 0 { 1.0 } else { -0.5 });
                    let x = vector![c(0.3 * (0.05 * kf).sin() - 0.05), c((0.07 * kf).cos())];
                    let Ok(ev) = sw.sample_checked(&mut cont, &mut disc, dt, r, &x) else {
                        continue;
                    };
                    dt = c(if k % 97 == 96 { 1e30 } else { 0.01 });
                    let i = disc.regions.region;
                    let s = sw.mrac.set(i);
                    let has_w = sw.pid.has_derivative();
                    let adapt = disc.stage[i] == Stage::Mrac || sw.spec.adapt_in_pid;
                    seen[usize::from(has_w)][usize::from(adapt)][usize::from(ev.parts.saturated)] =
                        true;
                    let start = Moving {
                        xm: cont.xm,
                        z: cont.pid.z[sw.pid.z_index(i)],
                        w: cont.pid.w,
                        f: cont.mrac.f[s],
                        k: cont.mrac.k[s],
                        has_w,
                        adapt,
                    };
                    let field = MovingField {
                        switch: &sw,
                        i,
                        j: disc.regions.ref_region,
                        r,
                        x: &x,
                        eval: &ev,
                        gate: sw.spec.limits.gate(ev.limited),
                    };
                    let mut hosted = start;
                    integrate_moving(&start, &mut hosted, dt, method, &field);
                    // The bare-metal body of `integrate_moving`.
                    let mut bare = start;
                    integrate(&start, &mut bare, dt, method, |m| field.at(m));
                    assert_eq!(
                        entries(&hosted),
                        entries(&bare),
                        "{derivative} {adapt_in_pid} {limited} {method:?}: sample {k}"
                    );
                    sw.advance_sampled(&mut cont, &disc, r, &x, &ev, dt, method);
                }
            }
        }
        // Every body of the hosted advance: (has_w, adapt, saturated).
        assert_eq!(
            seen, [[[true; 2]; 2]; 2],
            "(has_w, adapt, saturated) covered"
        );
    }

    /// The switch's advance (the moving parameter set clamped before the finiteness test,
    /// every set clamped in place at the commit) against the whole-state one (`integrate` with
    /// `derivative`, then `constrain` of every set), bit for bit after every sample: with a
    /// third parameter set for a region not in use (`L = 3`, two regions), inside the bounds
    /// and outside them (which validation allows for a region not in use).
    fn clamp_of_the_parameter_sets<T: Real>() {
        let c = |v: f64| nalgebra::convert::<f64, T>(v);
        for f_unused in [5.0, 5000.0] {
            let rm = ReferenceModel::<T, 2, 3, 1>::try_new(
                Partition::threshold(0, c(0.1)).unwrap(),
                [
                    matrix![c(0.0), c(1.0); c(-10.0), c(-5.0)],
                    matrix![c(0.0), c(1.0); c(-5.0), c(-5.0)],
                    matrix![c(0.0), c(1.0); c(-5.0), c(-5.0)],
                ],
                [vector![c(0.0), c(2.0)]; 3],
                RefRegionSource::ReferenceState,
            )
            .unwrap();
            let gains = PidGains::pi(matrix![c(20.0), c(1.0)], matrix![c(10.0), c(1.0)]);
            let p = matrix![c(3.0), c(1.0); c(1.0), c(1.0)];
            let mut mrac = MracSpec::new([p; 3]).with_bounds(c(-1000.0), c(1000.0));
            mrac.f0[2] = matrix![c(f_unused), c(-0.0)];
            mrac.k0[1] = c(-0.0);
            let sw =
                Switch::try_new(rm, PidSpec::new([gains; 3]), mrac, SwitchSpec::paper()).unwrap();
            for method in [Method::Euler, Method::Rk4] {
                let (mut cont, mut disc) = sw.initial();
                for k in 0..400_u32 {
                    let kf = f64::from(k);
                    let r = c(if (k / 100) % 2 == 0 { 1.0 } else { -0.5 });
                    let x = vector![c(0.3 * (0.05 * kf).sin() - 0.05), c((0.07 * kf).cos())];
                    let Ok(ev) = sw.sample_checked(&mut cont, &mut disc, c(0.01), r, &x) else {
                        continue;
                    };
                    let mut whole = cont;
                    integrate(&cont, &mut whole, c(0.01), method, |s| {
                        sw.derivative(s, &disc, r, &x, &ev)
                    });
                    sw.constrain(&mut whole);
                    assert!(sw.advance_sampled(&mut cont, &disc, r, &x, &ev, c(0.01), method));
                    assert_eq!(
                        format!("{cont:?}"),
                        format!("{whole:?}"),
                        "{f_unused} {method:?}: sample {k}"
                    );
                }
            }
        }
    }

    /// A state written by hand (`SwitchCont`'s fields are public) with parameter sets outside
    /// the bounds, of the region in use and of the others, on a switch whose initial sets are
    /// all inside them: the advance must still give the whole-state one's bits (`integrate`,
    /// then `constrain` of every set), since the trait's contract is any finite state after
    /// `sample`. (It failed when the advance clamped only the moving set for such a switch.)
    fn hand_written_sets_outside<T: Real>() {
        let c = |v: f64| nalgebra::convert::<f64, T>(v);
        let rm = ReferenceModel::<T, 2, 3, 1>::try_new(
            Partition::threshold(0, c(0.1)).unwrap(),
            [
                matrix![c(0.0), c(1.0); c(-10.0), c(-5.0)],
                matrix![c(0.0), c(1.0); c(-5.0), c(-5.0)],
                matrix![c(0.0), c(1.0); c(-5.0), c(-5.0)],
            ],
            [vector![c(0.0), c(2.0)]; 3],
            RefRegionSource::ReferenceState,
        )
        .unwrap();
        let gains = PidGains::pi(matrix![c(20.0), c(1.0)], matrix![c(10.0), c(1.0)]);
        let p = matrix![c(3.0), c(1.0); c(1.0), c(1.0)];
        let mrac = MracSpec::new([p; 3]).with_bounds(c(-1000.0), c(1000.0));
        // The paper's spec adapts in the PID stage too: the moving set is clamped at once.
        let sw = Switch::try_new(rm, PidSpec::new([gains; 3]), mrac, SwitchSpec::paper()).unwrap();
        for method in [Method::Euler, Method::Rk4] {
            let (mut cont, mut disc) = sw.initial();
            // Every set outside (one entry above, one below, `K` above): whichever region
            // the samples are in, the moving set and the others are clamped.
            for s in 0..3 {
                cont.mrac.f[s] = matrix![c(5000.0), c(-2500.0)];
                cont.mrac.k[s] = c(3000.0);
            }
            for k in 0..50_u32 {
                let kf = f64::from(k);
                let x = vector![c(0.3 * (0.05 * kf).sin() - 0.05), c((0.07 * kf).cos())];
                let ev = sw
                    .sample_checked(&mut cont, &mut disc, c(0.01), c(1.0), &x)
                    .unwrap();
                let mut whole = cont;
                integrate(&cont, &mut whole, c(0.01), method, |s| {
                    sw.derivative(s, &disc, c(1.0), &x, &ev)
                });
                sw.constrain(&mut whole);
                assert!(sw.advance_sampled(&mut cont, &disc, c(1.0), &x, &ev, c(0.01), method));
                assert_eq!(
                    format!("{cont:?}"),
                    format!("{whole:?}"),
                    "{method:?}: sample {k}"
                );
            }
        }
    }

    #[test]
    fn hand_written_sets_outside_f64() {
        hand_written_sets_outside::<f64>();
    }

    #[test]
    fn hand_written_sets_outside_f32() {
        hand_written_sets_outside::<f32>();
    }

    #[test]
    fn clamp_of_the_parameter_sets_f64() {
        clamp_of_the_parameter_sets::<f64>();
    }

    #[test]
    fn clamp_of_the_parameter_sets_f32() {
        clamp_of_the_parameter_sets::<f32>();
    }

    #[test]
    fn hosted_rk4_is_the_bare_metal_integrate_f64() {
        compare::<f64>();
    }

    #[test]
    fn hosted_rk4_is_the_bare_metal_integrate_f32() {
        compare::<f32>();
    }
}

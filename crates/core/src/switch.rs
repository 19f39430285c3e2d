//! The PID/MRAC switch controller (paper Section 3.4, eqs. (15)-(25)).
//!
//! Each region `i` has a stage, PID or MRAC, starting in PID. While the plant's region is in its
//! PID stage, `u = u_PID` and (with `adapt_in_pid`) the laws (11) run on the PID-driven data. At
//! each sample a hand-over *criterion* is evaluated; the region hands over to MRAC
//! (`u = F_i x + K_i r`) when it passes under the common rules below.
//!
//! **Criterion [`Criterion::Paper`]** (eq. (16)): `||x_hat - x||_2 <= eps` with the estimated
//! state of eq. (23). Eq. (23) as printed, `(F^T F)^-1 F^T (u - K r)`, is singular for `n > 1`
//! (`F^T F` is an `n x n` matrix of rank 1); we use the Moore-Penrose pseudo-inverse of the row
//! `F`, `x_hat = F^T (u_PID - K r) / (F F^T)`, with two conventions (settings of
//! [`SwitchSpec`]): `x_hat = 0` when `F = 0` exactly (`pinv_zero`, the pseudo-inverse of a zero
//! matrix), and the test skipped when `0 < F F^T <= singular_guard` (default `1e-12`).
//!
//! **Criterion [`Criterion::Residual`]**: `rho = |F_i x + K_i r - u_PID|` below an absolute
//! threshold `eps_u` or a relative one `eps_rel * max(|u_PID|, u_floor)`, with `(F_i, K_i) != 0`:
//! the well-posed n-dimensional form of (16); the jump of `u` at the hand-over is at most the
//! threshold.
//!
//! **Common rules**: a sample passes when the criterion holds and `t_k - t_entry >= T_min`
//! (`t_entry`: the sample at which the plant entered the current region); the region hands over
//! when the samples of the current visit have passed for `T_hold` (a run of consecutive passes,
//! reset on a failure and on a region change); after the hand-over
//! `u = (1 - l) u_PID + l u_MRAC`, `l = min(1, (t_k - t_sw) / T_blend)` frozen over each sample;
//! an optional time-out `T_max` hands over after `T_max` in the region whatever the criterion.
//! Stages latch per region ([`Latch::Latched`]: once MRAC, always MRAC, also on re-entry) or
//! restart on each region entry ([`Latch::RestartOnEntry`]). The PI integrator keeps integrating
//! in both stages. Times are compared with a tolerance of `1e-9` s plus 16 rounding units of `T`
//! at the time compared (`f32` sample times accumulate rounding).
//!
//! Units: `eps` in state units; `eps_u`, `u_floor` in input units; times in s.

use nalgebra::{RowSVector, SMatrix, SVector};

use crate::block::{Block, Continuous};
use crate::mrac::{MracCont, MracLaw, MracSpec};
use crate::output::IdentEstimate;
use crate::pid::{PidCont, PidParts, PidSpec, RegionState, pid_output, sample_regions};
use crate::refmodel::ReferenceModel;
use crate::{ConfigError, Output, Param, Real, Stage, StepError, c, inf};

/// Stage latching across region visits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum Latch {
    /// Once a region reaches MRAC it stays MRAC, also on re-entry (the presets).
    #[default]
    Latched,
    /// Each entry into a region starts it in PID again.
    RestartOnEntry,
}

impl Latch {
    /// The name used in scenario files and by serde.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Latched => "latched",
            Self::RestartOnEntry => "restart_on_entry",
        }
    }
}

/// The MRAC parameters a region starts from at its hand-over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum MracInit {
    /// Continue from the `F_i, K_i` learnt during the PID stage (the presets).
    #[default]
    Continue,
    /// Restart from `F_i = 0`, `K_i = 0`.
    Zero,
    /// The certainty-equivalence gains of the matching conditions (8) from the identifier's
    /// estimate (needs [`Criterion::Identifier`]).
    CertaintyEquivalence,
}

impl MracInit {
    /// The name used in scenario files and by serde.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Continue => "continue",
            Self::Zero => "zero",
            Self::CertaintyEquivalence => "certainty_equivalence",
        }
    }
}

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

/// The identifier's estimation law (the scenario file's word).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum EstimatorKind {
    /// The normalised gradient law.
    #[default]
    Gradient,
    /// Recursive least squares ([`Rls`]).
    Rls,
}

impl EstimatorKind {
    /// The name used in scenario files and by serde.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Gradient => "gradient",
            Self::Rls => "rls",
        }
    }
}

/// Settings of the continuous-time recursive-least-squares identifier (Ioannou & Sun,
/// *Robust Adaptive Control*, 4.3.6, least squares with forgetting and a covariance bound):
///
/// ```text
/// theta_i' = -P_i phi (xn_hat - x_n) / m^2,    m^2 = 1 + |x|^2 + u^2
/// P_i'     = beta P_i - P_i phi phi^T P_i / m^2   (beta = 0 while tr P_i >= p_max)
/// ```
///
/// with `P_i(0) = p0 I` per region and the same `b >= b_min` projection as the gradient law.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(bound(
        serialize = "T: serde::Serialize",
        deserialize = "T: serde::Deserialize<'de>"
    ))
)]
pub struct Rls<T: Real> {
    /// Forgetting rate `beta` (1/s, `>= 0`).
    pub forgetting: T,
    /// Initial covariance `p0` (> 0).
    pub p0: T,
    /// Covariance bound on `tr P` (`>= p0`; forgetting stops while `tr P >= p_max`, so a bound
    /// below `(n + 1) p0` turns forgetting off from the start).
    pub p_max: T,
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

    /// The relative residual test with its defaults `eps_rel = 0.05`, `u_floor = 1`.
    pub fn residual() -> Self {
        Self::Residual {
            eps_u: None,
            eps_rel: c(0.05),
            u_floor: T::one(),
        }
    }
}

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
    /// [`ConfigError::NonFinite`], [`ConfigError::Incompatible`] naming the setting.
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
        Ok(())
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

/// The PID/MRAC switch controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Switch<T: Real, const N: usize, const L: usize, const H: usize> {
    rm: ReferenceModel<T, N, L, H>,
    pid: PidSpec<T, N, L>,
    mrac: MracLaw<T, N, L>,
    spec: SwitchSpec<T>,
    /// Where the time in region stops counting: past `T_min` and (if finite) `T_max`.
    region_cap: T,
}

/// Continuous state of a [`Switch`] controller.
#[derive(Debug, Clone, Copy, PartialEq)]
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

impl<T: Real, const N: usize, const L: usize> Continuous<T> for SwitchCont<T, N, L> {
    fn axpy(&mut self, a: T, d: &Self) {
        self.xm.axpy(a, &d.xm, T::one());
        self.pid.axpy(a, &d.pid);
        self.mrac.axpy(a, &d.mrac);
        self.ident.axpy(a, &d.ident);
    }
}

/// State of the series-parallel identifier of the companion-form plant's last row
/// `x_n' = a_i x + b_i u` (the other rows are the known shift structure):
///
/// ```text
/// xn_hat' = -lambda (xn_hat - x_n) + a_i x + b_i u          (one predictor, shared)
/// a_i'    = -gamma (xn_hat - x_n) x^T / (1 + |x|^2 + u^2)   (region i only, both stages)
/// b_i'    = -gamma (xn_hat - x_n) u   / (1 + |x|^2 + u^2)   (0 when b_i <= b_min and falling)
/// ```
///
/// (Ioannou & Sun, *Robust Adaptive Control*, 5.2.2: series-parallel model, normalised
/// gradient law, projection.)
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentCont<T: Real, const N: usize, const L: usize> {
    /// Predictor state `xn_hat` (unit of `x_n`).
    pub xn_hat: T,
    /// Row estimates `a_i` per region.
    pub a: [RowSVector<T, N>; L],
    /// Input-gain estimates `b_i` per region.
    pub b: [T; L],
    /// RLS covariance per region, block `P_aa` (N x N) of `P = [[P_aa, p_ab], [p_ab^T, p_bb]]`.
    pub paa: [SMatrix<T, N, N>; L],
    /// RLS covariance block `p_ab`.
    pub pab: [SVector<T, N>; L],
    /// RLS covariance block `p_bb`.
    pub pbb: [T; L],
    /// Whether the identifier runs (its derivative is non-zero); `axpy` skips it otherwise.
    pub active: bool,
    /// Whether the RLS covariance runs; `axpy` skips it otherwise.
    pub rls: bool,
}

impl<T: Real, const N: usize, const L: usize> Continuous<T> for IdentCont<T, N, L> {
    fn axpy(&mut self, a: T, d: &Self) {
        // The derivative says which parts move: an unused identifier costs nothing in a step.
        if !d.active {
            return;
        }
        self.xn_hat += a * d.xn_hat;
        for (x, dx) in self.a.iter_mut().zip(d.a.iter()) {
            *x += dx * a;
        }
        for (x, dx) in self.b.iter_mut().zip(d.b.iter()) {
            *x += a * *dx;
        }
        if !d.rls {
            return;
        }
        for (x, dx) in self.paa.iter_mut().zip(d.paa.iter()) {
            *x += dx * a;
        }
        for (x, dx) in self.pab.iter_mut().zip(d.pab.iter()) {
            *x += dx * a;
        }
        for (x, dx) in self.pbb.iter_mut().zip(d.pbb.iter()) {
            *x += a * *dx;
        }
    }
}

impl<T: Real, const N: usize, const L: usize> IdentCont<T, N, L> {
    fn zero() -> Self {
        Self {
            xn_hat: T::zero(),
            a: [RowSVector::zeros(); L],
            b: [T::zero(); L],
            paa: [SMatrix::zeros(); L],
            pab: [SVector::zeros(); L],
            pbb: [T::zero(); L],
            active: false,
            rls: false,
        }
    }
}

/// An elapsed time (s) accumulated sample by sample with compensated (Kahan) summation, so that
/// it stays accurate to a few rounding units whatever the number of samples, and that stops
/// growing once it has reached a cap (the largest threshold that reads it): it never becomes
/// large, so `f32` keeps the same resolution at hour 100 as at second 10.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Elapsed<T: Real> {
    t: T,
    comp: T,
}

impl<T: Real> Elapsed<T> {
    /// Zero elapsed time.
    pub fn zero() -> Self {
        Self {
            t: T::zero(),
            comp: T::zero(),
        }
    }

    /// The elapsed time (s).
    #[inline]
    pub fn get(&self) -> T {
        self.t
    }

    /// Adds `dt` unless the elapsed time has already reached `cap`.
    #[inline]
    pub fn advance(&mut self, dt: T, cap: T) {
        if self.t >= cap {
            return;
        }
        let y = dt - self.comp;
        let t = self.t + y;
        self.comp = (t - self.t) - y;
        self.t = t;
    }

    /// Whether the elapsed time has reached `threshold`, with the tolerance of [`time_tol`].
    #[inline]
    pub fn reached(&self, threshold: T) -> bool {
        self.t + time_tol(self.t) >= threshold
    }
}

/// Discrete state of a [`Switch`] controller. No absolute time: elapsed times only, each
/// saturating once past every threshold that reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwitchDisc<T: Real, const N: usize, const L: usize> {
    /// Regions at the last sample.
    pub regions: RegionState,
    /// Stage of each region.
    pub stage: [Stage; L],
    /// Time since each region's hand-over (s), counted while the region is in its MRAC stage
    /// (also while the plant is elsewhere); stops at `T_blend`.
    pub since_switch: [Elapsed<T>; L],
    /// Time since the plant entered its current region (s); stops past `T_min` and `T_max`.
    pub in_region: Elapsed<T>,
    /// Length of the current run of passing samples (s), if the last sample passed; stops at
    /// `T_hold`.
    pub pass_run: Option<Elapsed<T>>,
    /// Blend weight `l` of MRAC for the current sample.
    pub blend: T,
    /// Estimated state of the last test, where evaluated at the last sample.
    pub x_hat: Option<SVector<T, N>>,
    /// Value of the last test (`||x_hat - x||`, `rho` or `nu`), where evaluated at the last
    /// sample.
    pub criterion: Option<T>,
    /// Whether the plant's region handed over at the last sample.
    pub handover: bool,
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
    /// The applied control `(1 - l) u_PID + l u_MRAC`.
    pub u: T,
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

    /// Evaluates the criterion for region `i`: `(passes, x_hat, value)`.
    fn test(
        &self,
        cont: &SwitchCont<T, N, L>,
        i: usize,
        r: T,
        x: &SVector<T, N>,
        u_pid: T,
    ) -> (bool, Option<SVector<T, N>>, Option<T>) {
        let s = self.mrac.set(i);
        let (f, k) = (&cont.mrac.f[s], cont.mrac.k[s]);
        match self.spec.criterion {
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
                let nu = (cont.ident.xn_hat - xn).abs() / m;
                (nu <= eps_id && cont.ident.b[i] > b_min, None, Some(nu))
            }
        }
    }

    /// The certainty-equivalence gains of region `i` from the identifier's estimate: the
    /// least-squares solution of (8) with the known shift rows, `F_i = (a_m,n - a_hat) / b_hat`,
    /// `K_i = b_m,n / b_hat` (`a_m,n`, `b_m,n`: the last rows of `A_mi`, `b_mi`).
    pub fn certainty_equivalence(
        &self,
        ident: &IdentCont<T, N, L>,
        i: usize,
    ) -> (RowSVector<T, N>, T) {
        let b = ident.b[i];
        let am = self.rm.a(i).row(N - 1).into_owned();
        let bm = self.rm.b(i)[N - 1];
        ((am - ident.a[i]) / b, bm / b)
    }
}

/// The tolerance of time comparisons at elapsed time `t`: 1e-9 s plus a few rounding units of `T`
/// at `t` (so that `f32` elapsed times, accumulated with rounding, still meet `T_min` on time).
#[inline]
pub fn time_tol<T: Real>(t: T) -> T {
    c::<T>(1e-9) + T::default_epsilon() * c::<T>(16.0) * (t.abs() + T::one())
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
                ident: match self.spec.criterion {
                    Criterion::Identifier { a0, b0, rls, .. } => {
                        let p0 = rls.map_or(T::zero(), |r| r.p0);
                        IdentCont {
                            xn_hat: T::zero(),
                            a: [RowSVector::from_element(a0); L],
                            b: [b0; L],
                            paa: [SMatrix::identity() * p0; L],
                            pab: [SVector::zeros(); L],
                            pbb: [p0; L],
                            active: true,
                            rls: rls.is_some(),
                        }
                    }
                    _ => IdentCont::zero(),
                },
            },
            SwitchDisc {
                regions: RegionState::default(),
                stage: [Stage::Pid; L],
                since_switch: [Elapsed::zero(); L],
                in_region: Elapsed::zero(),
                pass_run: None,
                blend: T::zero(),
                x_hat: None,
                criterion: None,
                handover: false,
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
        let first = !disc.regions.started;
        if !first && !crate::positive_finite(dt) {
            return Err(StepError::BadTimeStep);
        }
        let entered = sample_regions(
            &self.rm,
            &self.pid,
            &cont.xm,
            &mut cont.pid,
            &mut disc.regions,
            r,
            x,
        )?;
        let sp = &self.spec;
        if !first {
            disc.in_region.advance(dt, self.region_cap);
            if let Some(run) = disc.pass_run.as_mut() {
                run.advance(dt, sp.t_hold);
            }
            for (st, since) in disc.stage.iter().zip(disc.since_switch.iter_mut()) {
                if *st == Stage::Mrac {
                    since.advance(dt, sp.t_blend);
                }
            }
        }
        let i = disc.regions.region;
        if entered {
            disc.in_region = Elapsed::zero();
            disc.pass_run = None;
            if sp.latch == Latch::RestartOnEntry {
                disc.stage[i] = Stage::Pid;
            }
        }
        disc.x_hat = None;
        disc.criterion = None;
        disc.handover = false;
        if disc.stage[i] == Stage::Pid {
            let e = cont.xm - x;
            let u_pid = self.pid.parts(&cont.pid, i, &e).sat;
            let (ok, xh, val) = self.test(cont, i, r, x, u_pid);
            disc.x_hat = xh;
            disc.criterion = val;
            let pass = ok && disc.in_region.reached(sp.t_min);
            disc.pass_run = if pass {
                Some(disc.pass_run.unwrap_or_else(Elapsed::zero))
            } else {
                None
            };
            let held = disc.pass_run.is_some_and(|run| run.reached(sp.t_hold));
            let timed_out = disc.in_region.reached(sp.t_max);
            if held || timed_out {
                disc.stage[i] = Stage::Mrac;
                disc.since_switch[i] = Elapsed::zero();
                disc.handover = true;
                disc.pass_run = None;
                let s = self.mrac.set(i);
                match sp.mrac_init {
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
        disc.blend = if disc.stage[i] == Stage::Mrac {
            if sp.t_blend > T::zero() {
                (disc.since_switch[i].get() / sp.t_blend).min(T::one())
            } else {
                T::one()
            }
        } else {
            T::zero()
        };
        Ok(())
    }

    #[inline]
    fn eval(&self, cont: &Self::Cont, disc: &Self::Disc, r: T, x: &SVector<T, N>) -> Self::Eval {
        let i = disc.regions.region;
        let e = cont.xm - x;
        let parts = self.pid.parts(&cont.pid, i, &e);
        if disc.stage[i] == Stage::Mrac {
            let u_mrac = self.mrac.output(&cont.mrac, i, r, x);
            let l = disc.blend;
            SwitchEval {
                e,
                parts,
                u_mrac,
                u: (T::one() - l) * parts.sat + l * u_mrac,
            }
        } else {
            SwitchEval {
                e,
                parts,
                u_mrac: T::zero(),
                u: parts.sat,
            }
        }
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
        let i = disc.regions.region;
        let mut out = pid_output(&eval.parts, &disc.regions, eval.e, cont.xm);
        out.stage = disc.stage[i];
        out.u = eval.u;
        out.u_mrac = if out.stage == Stage::Mrac {
            eval.u_mrac
        } else {
            self.mrac.output(&cont.mrac, i, r, x)
        };
        out.blend = disc.blend;
        out.x_hat = disc.x_hat;
        out.criterion = disc.criterion;
        out.handover = disc.handover;
        let s = self.mrac.set(i);
        out.params = Some((cont.mrac.f[s], cont.mrac.k[s]));
        if let Criterion::Identifier { .. } = self.spec.criterion {
            out.ident = Some(IdentEstimate {
                a: cont.ident.a[i],
                b: cont.ident.b[i],
                xn_hat: cont.ident.xn_hat,
            });
        }
        out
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
        let i = disc.regions.region;
        // The error of this state (in sampled semantics `eval` is held from the sample while
        // the reference model moves); the PID parts and the applied `u` come from `eval`.
        let e = &(cont.xm - x);
        let adapt = disc.stage[i] == Stage::Mrac || self.spec.adapt_in_pid;
        let mut ident = IdentCont::zero();
        if let Criterion::Identifier {
            lambda,
            gamma,
            b_min,
            rls,
            ..
        } = self.spec.criterion
        {
            let id = &cont.ident;
            ident.active = true;
            ident.rls = rls.is_some();
            let u = eval.u;
            let err = id.xn_hat - x[N - 1];
            let m2 = T::one() + x.norm_squared() + u * u;
            ident.xn_hat = -lambda * err + (id.a[i] * x)[0] + id.b[i] * u;
            let db = match rls {
                None => {
                    let g = -gamma * err / m2;
                    ident.a[i] = x.transpose() * g;
                    g * u
                }
                Some(r) => {
                    // g = P phi with phi = (x, u), in blocks.
                    let ga = id.paa[i] * x + id.pab[i] * u;
                    let gb = id.pab[i].dot(x) + id.pbb[i] * u;
                    let k = -err / m2;
                    ident.a[i] = ga.transpose() * k;
                    let beta = if id.paa[i].trace() + id.pbb[i] >= r.p_max {
                        T::zero()
                    } else {
                        r.forgetting
                    };
                    ident.paa[i] = id.paa[i] * beta - ga * ga.transpose() / m2;
                    ident.pab[i] = id.pab[i] * beta - ga * (gb / m2);
                    ident.pbb[i] = id.pbb[i] * beta - gb * gb / m2;
                    gb * k
                }
            };
            ident.b[i] = if id.b[i] <= b_min && db < T::zero() {
                T::zero()
            } else {
                db
            };
        }
        SwitchCont {
            ident,
            xm: self.rm.derivative(disc.regions.ref_region, &cont.xm, r),
            pid: self.pid.derivative(&cont.pid, i, e, &eval.parts),
            mrac: if adapt {
                self.mrac.derivative(&cont.mrac, i, e, x, r)
            } else {
                MracCont::zero()
            },
        }
    }

    fn constrain(&self, cont: &mut Self::Cont) {
        self.mrac.constrain(&mut cont.mrac);
        // The identifier's projection b_hat >= b_min: a step that overshot the floor is put back.
        if let Criterion::Identifier { b_min, .. } = self.spec.criterion {
            for b in cont.ident.b.iter_mut() {
                if *b < b_min {
                    *b = b_min;
                }
            }
        }
    }
}

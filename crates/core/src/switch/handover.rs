//! The hand-over rules shared by every criterion: stages per region, the timing rules `T_min`,
//! `T_hold`, `T_max`, latching, and the blend `T_blend`, kept as elapsed times (no absolute
//! time) in the switch's discrete state.

use nalgebra::SVector;

use super::controller::SwitchSpec;
use crate::limits::{CommandLimits, LimiterState};
use crate::shared::RegionState;
use crate::{Real, Stage, c};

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
    /// estimate (needs [`Criterion::Identifier`](super::Criterion::Identifier)).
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

/// Discrete state of a [`Switch`](super::Switch) controller. No absolute time: elapsed times only, each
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
    /// The command limits' window of this period and the last command (see
    /// [`crate::limits`]; `[-inf, inf]` until [`super::Switch`] sets its limits' window).
    pub limiter: LimiterState<T>,
}

/// The tolerance of time comparisons at elapsed time `t`: 1e-9 s plus a few rounding units of `T`
/// at `t` (so that `f32` elapsed times, accumulated with rounding, still meet `T_min` on time).
#[inline]
pub fn time_tol<T: Real>(t: T) -> T {
    c::<T>(1e-9) + T::default_epsilon() * c::<T>(16.0) * (t.abs() + T::one())
}

impl<T: Real, const N: usize, const L: usize> SwitchDisc<T, N, L> {
    /// Before the first sample: every region in PID, no elapsed time.
    pub fn initial() -> Self {
        Self {
            regions: RegionState::default(),
            stage: [Stage::Pid; L],
            since_switch: [Elapsed::zero(); L],
            in_region: Elapsed::zero(),
            pass_run: None,
            blend: T::zero(),
            x_hat: None,
            criterion: None,
            handover: false,
            limiter: CommandLimits::none().initial(),
        }
    }

    /// Advances every elapsed time by `dt`, the time since the previous sample: the time in the
    /// region (up to `region_cap`), the current run of passing samples (up to `T_hold`) and the
    /// time since the hand-over of each region in its MRAC stage (up to `T_blend`).
    #[inline]
    pub(crate) fn advance(&mut self, dt: T, spec: &SwitchSpec<T>, region_cap: T) {
        self.in_region.advance(dt, region_cap);
        if let Some(run) = self.pass_run.as_mut() {
            run.advance(dt, spec.t_hold);
        }
        for (st, since) in self.stage.iter().zip(self.since_switch.iter_mut()) {
            if *st == Stage::Mrac {
                since.advance(dt, spec.t_blend);
            }
        }
    }

    /// The plant entered region `i` at this sample: the visit's clocks restart, and with
    /// [`Latch::RestartOnEntry`] so does the region's PID stage.
    #[inline]
    pub(crate) fn enter(&mut self, i: usize, latch: Latch) {
        self.in_region = Elapsed::zero();
        self.pass_run = None;
        if latch == Latch::RestartOnEntry {
            self.stage[i] = Stage::Pid;
        }
    }

    /// The timing rules for region `i` in its PID stage whose criterion gave `ok` at this
    /// sample: the sample passes when `ok` and `T_min` has elapsed in the region; the region
    /// hands over when the run of passing samples has lasted `T_hold`, or after `T_max` in the
    /// region. Returns whether it hands over now (its stage is then MRAC).
    #[inline]
    pub(crate) fn decide(&mut self, i: usize, ok: bool, spec: &SwitchSpec<T>) -> bool {
        let t_in = self.in_region.get();
        let tol = time_tol(t_in);
        let pass = ok && t_in + tol >= spec.t_min;
        self.pass_run = if pass {
            Some(self.pass_run.unwrap_or_else(Elapsed::zero))
        } else {
            None
        };
        let held = self.pass_run.is_some_and(|run| run.reached(spec.t_hold));
        let timed_out = t_in + tol >= spec.t_max;
        if held || timed_out {
            self.stage[i] = Stage::Mrac;
            self.since_switch[i] = Elapsed::zero();
            self.handover = true;
            self.pass_run = None;
            true
        } else {
            false
        }
    }

    /// The MRAC weight of region `i` for this sample: `l = min(1, (time since the hand-over) /
    /// T_blend)` in the MRAC stage (1 at once for `T_blend = 0`), 0 in the PID stage.
    #[inline]
    pub(crate) fn update_blend(&mut self, i: usize, t_blend: T) {
        self.blend = if self.stage[i] == Stage::Mrac {
            if t_blend > T::zero() {
                (self.since_switch[i].get() / t_blend).min(T::one())
            } else {
                T::one()
            }
        } else {
            T::zero()
        };
    }
}

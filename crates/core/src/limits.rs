//! Command limits of the MRAC and switch controllers, and saturation-protected adaptation.
//!
//! A real actuator (a valve, a motor drive) cannot apply every command: its stroke bounds the
//! command to `[u_min, u_max]` and its slew rate bounds how fast the command can move. The PID
//! law has its own output limits with anti-windup ([`crate::pid`]); [`CommandLimits`] gives
//! the MRAC controller's output and the switch controller's *final* command (after the blend,
//! in every stage) the same limits, plus an optional rate limit:
//!
//! ```text
//! lo_k = max(u_min, u_{k-1} - rho dt_k),   hi_k = min(u_max, u_{k-1} + rho dt_k)
//! u    = clamp(u_law, lo_k, hi_k)
//! ```
//!
//! with `u_{k-1}` the command applied at the previous sample, `dt_k` the time since it and `rho`
//! the rate limit (input units per second). At the first sample (no previous command) only
//! `[u_min, u_max]` applies. In sampled semantics ([`crate::block::Sampled::step`]) `u` is
//! held over the period, so consecutive commands differ by at most `rho dt`. In joint
//! (continuous) semantics the controller is evaluated at every solver stage with the window of
//! the period's sample: the command stays inside `[lo_k, hi_k]` over the whole period, so the
//! sampled commands obey the rate limit and the command inside a period never leaves its
//! window (it is not a slope limit on the continuous signal between stages).
//!
//! # Saturation-protected adaptation
//!
//! While the command is limited, the tracking error `e = x_m - x` is no longer caused by a
//! parameter mismatch but by the limit, and the laws (11) keep integrating it: on a reference
//! the limited input cannot reach, `F` and `K` grow without bound (parameter windup; the
//! `eq43` Case 2 finding of issue 14). With [`CommandLimits::protect_adaptation`] (the default)
//! the gradient part of the laws stops while the command is limited on the side towards which
//! the laws push the MRAC command:
//!
//! ```text
//! push = s (R_1 |x|^2 + R_2 r^2)      (the rate of change of F x + K r due to F' = R_1 s x^T,
//!                                      K' = R_2 s r, with s = b_m^T P_m e)
//! s := 0   if (u_law > hi_k and push > 0) or (u_law < lo_k and push < 0)
//! ```
//!
//! This is conditional integration, the anti-windup the PID already uses (Astrom & Hagglund,
//! *Advanced PID Control*, 2006, 3.5), applied to the adaptive laws. Sigma leakage, the dead
//! zone and the projection act as before. The parameters then stop where the MRAC command
//! reaches the limit instead of winding up; when the limit is left, adaptation resumes at
//! once. It was chosen over the two modifications with a stability proof for saturated MRAC,
//! the augmented-error method of Karason & Annaswamy ("Adaptive control in the presence of
//! input constraints", IEEE Trans. Automatic Control 39(11), 1994) and the reference-model
//! modification of Lavretsky & Wise (*Robust and Adaptive Control*, Springer 2013, ch. 12),
//! because both add states (a filtered saturation error, an adapted gain on it) and need the
//! sign or size of the plant's input gain, while the gate needs nothing beyond what the laws
//! already compute, costs a few multiplications, and cannot make the parameters leave their
//! projection box or become non-finite. Its limit: it guarantees bounded parameters under
//! sustained saturation (they cannot move in the direction that winds up), not the tracking
//! of references the limited input cannot reach, which no law can provide.
//!
//! Everything here is `no_std`, allocation-free and panic-free.

use crate::{ConfigError, Param, Real, inf};

/// Limits on the command a controller applies: `[u_min, u_max]`, an optional rate limit, and
/// whether the adaptive laws are protected while the command is limited. The default
/// ([`Self::none`]) limits nothing and changes nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(
        default,
        bound(
            serialize = "T: serde::Serialize",
            deserialize = "T: serde::Deserialize<'de>"
        )
    )
)]
pub struct CommandLimits<T: Real> {
    /// Lower command limit (input units); `-inf` for none.
    pub u_min: T,
    /// Upper command limit (input units); `+inf` for none.
    pub u_max: T,
    /// Largest rate of change of the command (input units per second, `> 0`); `+inf` for
    /// none.
    pub rate_limit: T,
    /// Stop the adaptive laws' gradient part while the command is limited in the direction
    /// they push (see the module docs); default `true`. Without limits it never acts.
    pub protect_adaptation: bool,
}

impl<T: Real> Default for CommandLimits<T> {
    fn default() -> Self {
        Self::none()
    }
}

/// Which side of its window a command was limited at, if any.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Limited {
    /// Inside the window: the command is the law's.
    #[default]
    No,
    /// Above the window: the command is its upper end.
    Upper,
    /// Below the window: the command is its lower end.
    Lower,
}

impl Limited {
    /// Whether the command was limited.
    #[inline]
    pub fn is_limited(self) -> bool {
        self != Self::No
    }
}

/// The discrete state of a rate limiter: the window in force for the current period and the
/// command applied at the last sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimiterState<T: Real> {
    /// Lower end of the window of the current period.
    pub lo: T,
    /// Upper end of the window of the current period.
    pub hi: T,
    /// The command applied at the last sample (`None` before the first).
    pub last: Option<T>,
}

/// The parameters a [`CommandLimits`] check names (the MRAC's or the switch's).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct LimitParams {
    pub(crate) u_min: Param,
    pub(crate) u_max: Param,
    pub(crate) rate: Param,
}

impl LimitParams {
    /// The MRAC controller's.
    pub(crate) const MRAC: Self = Self {
        u_min: Param::MracUMin,
        u_max: Param::MracUMax,
        rate: Param::MracRateLimit,
    };
    /// The switch controller's.
    pub(crate) const SWITCH: Self = Self {
        u_min: Param::SwitchUMin,
        u_max: Param::SwitchUMax,
        rate: Param::SwitchRateLimit,
    };
}

impl<T: Real> CommandLimits<T> {
    /// No limits, protection on (which then never acts).
    pub fn none() -> Self {
        Self {
            u_min: -inf::<T>(),
            u_max: inf(),
            rate_limit: inf(),
            protect_adaptation: true,
        }
    }

    /// Limits `[u_min, u_max]`, no rate limit, protection on.
    pub fn range(u_min: T, u_max: T) -> Self {
        Self {
            u_min,
            u_max,
            ..Self::none()
        }
    }

    /// The same limits with rate limit `rate` (input units per second).
    pub fn with_rate_limit(mut self, rate: T) -> Self {
        self.rate_limit = rate;
        self
    }

    /// The same limits with the adaptive laws' protection on or off.
    pub fn with_protection(mut self, on: bool) -> Self {
        self.protect_adaptation = on;
        self
    }

    /// Whether any limit is finite (otherwise the command is the law's, bit for bit).
    #[inline]
    pub fn is_active(&self) -> bool {
        self.u_min > -inf::<T>() || self.u_max < inf::<T>() || self.has_rate_limit()
    }

    /// Whether these are [`Self::none`] (what serde leaves out, so that a spec without limits
    /// still passes through JSON, which has no infinity).
    pub fn is_none(&self) -> bool {
        !self.is_active() && self.protect_adaptation
    }

    /// Whether the rate limit is finite.
    #[inline]
    pub fn has_rate_limit(&self) -> bool {
        self.rate_limit < inf::<T>()
    }

    /// Checks the limits, naming `names` in the error.
    pub(crate) fn validate(&self, names: LimitParams) -> Result<(), ConfigError> {
        let nf = |param| {
            Err(ConfigError::NonFinite {
                param,
                region: None,
            })
        };
        if crate::is_nan(self.u_min) {
            return nf(names.u_min);
        }
        if crate::is_nan(self.u_max) {
            return nf(names.u_max);
        }
        if crate::is_nan(self.rate_limit) {
            return nf(names.rate);
        }
        if self.u_min > self.u_max {
            return Err(ConfigError::BoundsOrder { param: names.u_min });
        }
        // A window at +inf or -inf would make the command infinite.
        if self.u_min >= inf::<T>() {
            return Err(ConfigError::OutOfRange { param: names.u_min });
        }
        if self.u_max <= -inf::<T>() {
            return Err(ConfigError::OutOfRange { param: names.u_max });
        }
        if !crate::positive(self.rate_limit) {
            return Err(ConfigError::NotPositive { param: names.rate });
        }
        Ok(())
    }

    /// The limiter state before the first sample: the window `[u_min, u_max]`.
    pub fn initial(&self) -> LimiterState<T> {
        LimiterState {
            lo: self.u_min,
            hi: self.u_max,
            last: None,
        }
    }

    /// The window of the period that starts at a sample `dt` seconds after the one that
    /// applied `last` (no previous command: `[u_min, u_max]`).
    #[inline]
    pub fn window(&self, last: Option<T>, dt: T) -> (T, T) {
        match last {
            Some(u) if self.has_rate_limit() => {
                let d = self.rate_limit * dt;
                (max(self.u_min, u - d), min(self.u_max, u + d))
            }
            _ => (self.u_min, self.u_max),
        }
    }

    /// At a sample, with a rate limit: opens the window of the period that starts now (from
    /// `st.last` and `dt`) and returns `true`, so that the caller records the command evaluated
    /// in it as `st.last`; without a rate limit nothing changes and it returns `false`.
    #[inline]
    pub fn open_period(&self, st: &mut LimiterState<T>, dt: T) -> bool {
        if !self.has_rate_limit() {
            return false;
        }
        (st.lo, st.hi) = self.window(st.last, dt);
        true
    }

    /// The command in the window `st`, and on which side it was limited. A NaN `u` stays NaN
    /// (the caller's guard refuses it).
    #[inline]
    pub fn apply(&self, st: &LimiterState<T>, u: T) -> (T, Limited) {
        if u > st.hi {
            (st.hi, Limited::Upper)
        } else if u < st.lo {
            (st.lo, Limited::Lower)
        } else {
            (u, Limited::No)
        }
    }

    /// What the adaptive laws may do given the side `limited`: the side when the protection
    /// is on, [`Limited::No`] (adapt as without limits) when it is off.
    #[inline]
    pub fn gate(&self, limited: Limited) -> Limited {
        if self.protect_adaptation {
            limited
        } else {
            Limited::No
        }
    }
}

#[inline]
fn max<T: Real>(a: T, b: T) -> T {
    if a > b { a } else { b }
}

#[inline]
fn min<T: Real>(a: T, b: T) -> T {
    if a < b { a } else { b }
}

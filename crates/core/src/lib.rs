//! # pwlctl-core
//!
//! `no_std`, allocation-free controllers for piecewise-linear (PWL) plants
//!
//! ```text
//! x' = A_i x + b_i u,   x in S_i,   S_i = { x : H_i x <= h_i }        (paper eq. (1))
//! ```
//!
//! following Zuo, Liu, Wang and Liang, *Adaptive PID and Model Reference Adaptive Control Switch
//! Controller for Nonlinear Hydraulic Actuator* (2017), called "the paper" in these docs:
//!
//! * [`pid::Pid`]: a PID on the state error `e = x_m - x` with per-region row gains (eqs. (13),
//!   (48), (49)), a filtered derivative, output limits with anti-windup and bumpless retuning;
//! * [`mrac::Mrac`]: state-feedback MRAC `u = F_i x + K_i r` with the adaptive laws (11)-(12), box
//!   projection ([`projection`]), optional sigma-modification and dead zone;
//! * [`switch::Switch`]: the PID/MRAC switch controller of Section 3.4 (eqs. (15)-(25));
//! * [`limits`]: command limits and a rate limit on the MRAC's and the switch's command, with
//!   the adaptive laws protected while the command is limited.
//!
//! Every controller owns its piecewise-linear reference model ([`refmodel::ReferenceModel`],
//! eq. (2)) and is a *continuous-time block with discrete logic* ([`block::Block`]): it exposes a
//! sample-time update of its discrete logic, one evaluation (`u` and what the derivative needs),
//! the derivative of its continuous state, and, once per sample, its output with every
//! diagnostic as data ([`Output`]). The sampled-data form that firmware calls,
//! [`block::Sampled::step`], is built from the same code. No absolute time appears anywhere: the
//! discrete logic sees the time since the previous sample and keeps saturating elapsed times, so
//! an `f32` controller decides the same at hour 100 as at second 10.
//!
//! Errors are small `Copy` values: [`ConfigError`] (naming a [`Param`] and, where it applies, a
//! region) from validation, [`StepError`] from a refused sample.
//!
//! Feature `serde` (no_std): `Serialize`/`Deserialize` on the configuration types and enums,
//! with the scenario file's words; validated types re-validate when deserialised.
//!
//! Shapes are const generics: `N` states, `L` regions (a capacity: the partition says how many
//! are in use), `H` half-spaces per region (a capacity: unused rows are `0 x <= +inf`). Scalars
//! are `f32` or `f64` (any [`Real`]).
//!
//! ```
//! use nalgebra::{matrix, vector};
//! use pwlctl_core::prelude::*;
//!
//! // Two regions split at x1 = 0.1 (the paper's Omega_1, Omega_2).
//! let part = Partition::<f64, 2, 2, 1>::threshold(0, 0.1).unwrap();
//! let am = [matrix![0.0, 1.0; -10.0, -5.0], matrix![0.0, 1.0; -5.0, -5.0]];
//! let bm = [vector![0.0, 2.0], vector![0.0, 2.0]];
//! let rm = ReferenceModel::try_new(part, am, bm, RefRegionSource::ReferenceState).unwrap();
//! let gains = [
//!     PidGains::pi(matrix![20.0, 1.0], matrix![10.0, 1.0]),
//!     PidGains::pi(matrix![15.0, 3.0], matrix![2.0, 2.0]),
//! ];
//! let pid = Pid::try_new(rm, PidSpec::new(gains)).unwrap();
//! let mut ctl = Sampled::new(pid, Method::Rk4);
//! let out = ctl.step(1.0, &vector![0.0, 0.0], 0.01).unwrap();
//! assert!(out.u.is_finite());
//! ```
#![no_std]
#![forbid(unsafe_code)]

#[cfg(test)]
extern crate std;

pub mod block;
pub mod error;
pub mod exact;
pub mod limits;
pub mod linalg;
pub mod mrac;
pub mod output;
pub mod pid;
pub mod projection;
pub mod refmodel;
pub mod region;
pub mod shared;
pub mod switch;

#[cfg(feature = "serde")]
mod serde_arrays;

pub use error::{ConfigError, Param, StepError};
pub use output::{IdentEstimate, Output, Stage};

/// The scalar types the controllers run on: `f32` and `f64`.
pub trait Real: nalgebra::RealField + Copy {}
impl<T: nalgebra::RealField + Copy> Real for T {}

/// Converts an `f64` constant into `T` (exact for `f64`, rounded for `f32`).
#[inline]
pub(crate) fn c<T: Real>(v: f64) -> T {
    nalgebra::convert::<f64, T>(v)
}

/// Whether `v` is NaN (the only value not ordered with itself).
#[inline]
pub(crate) fn is_nan<T: Real>(v: T) -> bool {
    v.partial_cmp(&v).is_none()
}

/// `v > 0` (false for NaN).
#[inline]
pub(crate) fn positive<T: Real>(v: T) -> bool {
    v > T::zero()
}

/// `0 < v < inf` (false for NaN).
#[inline]
pub(crate) fn positive_finite<T: Real>(v: T) -> bool {
    positive(v) && v.is_finite()
}

/// Whether every value is finite (the guard of [`block::Continuous::is_finite`]). A
/// short-circuit `all`: on the Cortex-M4F it costs about 560 instructions per switch step less
/// than a branch-free `&` fold (PIL, `firmware/pil`), on x86-64 about 50 more.
#[inline]
pub(crate) fn all_finite<'a, T: Real>(values: impl IntoIterator<Item = &'a T>) -> bool {
    values.into_iter().all(|v| v.is_finite())
}

/// Positive infinity in `T`.
#[inline]
pub(crate) fn inf<T: Real>() -> T {
    c::<T>(f64::INFINITY)
}

/// Everything a user of the controllers needs, in one import.
pub mod prelude {
    pub use crate::Real;
    pub use crate::block::{Block, FaultPolicy, Method, Sampled};
    pub use crate::error::{ConfigError, Param, StepError};
    pub use crate::mrac::{Mrac, MracSpec, ParamSharing};
    pub use crate::output::{IdentEstimate, Output, Stage};
    pub use crate::pid::{AntiWindup, AntiWindupKind, IntegratorPolicy, Pid, PidGains, PidSpec};
    pub use crate::refmodel::{RefRegionSource, ReferenceModel};
    pub use crate::region::{Partition, Region};
    pub use crate::switch::{
        Criterion, CriterionKind, EstimatorKind, Latch, MracInit, Rls, Switch, SwitchSpec,
    };
}

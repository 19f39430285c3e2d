//! The output every controller returns: the control `u` and what a trace or a test needs to see
//! inside the controller.

use nalgebra::{RowSVector, SVector};

use crate::{Real, StepError};

/// The stage of a region in the switch controller (a PID or an MRAC controller is always in its
/// own stage).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum Stage {
    /// The PID stage (eq. (13)).
    #[default]
    Pid,
    /// The MRAC stage (eq. (6)).
    Mrac,
}

impl Stage {
    /// The name used in scenario files and by serde.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Pid => "pid",
            Self::Mrac => "mrac",
        }
    }
}

/// A controller's output with its diagnostics. Units: `u` in the plant's input unit; `x`-like
/// vectors in state units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output<T: Real, const N: usize> {
    /// The control applied to the plant (after the PID's output limits and the command limits
    /// where they apply).
    pub u: T,
    /// Proportional part `k_p e` of the PID (0 for MRAC).
    pub u_p: T,
    /// Integral part `k_i z` of the PID (0 for MRAC).
    pub u_i: T,
    /// Derivative part of the PID (0 for MRAC).
    pub u_d: T,
    /// The PID output before the limits (`u_p + u_i + u_d`); `u_pid_sat` after them.
    pub u_pid_unsat: T,
    /// The PID output after the limits.
    pub u_pid_sat: T,
    /// Whether the command was limited: the PID's output limits were active
    /// (`u_pid_sat != u_pid_unsat`; PID, and the switch's PID part), or the command limits of
    /// an MRAC or switch controller (position or rate, [`crate::limits`]) changed `u`.
    pub saturated: bool,
    /// The MRAC output `F_i x + K_i r` (0 for a PID).
    pub u_mrac: T,
    /// Plant region (0-based) the output was computed for.
    pub region: usize,
    /// Reference-model region (0-based) driving `x_m`.
    pub ref_region: usize,
    /// Stage of the plant region.
    pub stage: Stage,
    /// Whether the plant's region handed over from PID to MRAC at the last sample.
    pub handover: bool,
    /// Tracking error `e = x_m - x`.
    pub e: SVector<T, N>,
    /// The estimated state `x_hat` of eq. (23), where the switching test evaluated it at the last
    /// sample.
    pub x_hat: Option<SVector<T, N>>,
    /// The value of the hand-over criterion: `||x_hat - x||` (paper), `rho` (residual) or `nu`
    /// (identifier), where evaluated at the last sample.
    pub criterion: Option<T>,
    /// The MRAC weight `l` actually applied, `u = (1 - l) u_PID + l u_MRAC`: 0 in the PID stage
    /// and for a PID controller, 1 for an MRAC controller and after a finished blend.
    pub blend: T,
    /// The reference-model state `x_m` at the sample.
    pub xm: SVector<T, N>,
    /// `(F, K)` of the plant region's parameter set (`None` for a PID controller).
    pub params: Option<(RowSVector<T, N>, T)>,
    /// The identifier's estimate for the plant's region (`None` unless the identifier criterion
    /// runs).
    pub ident: Option<IdentEstimate<T, N>>,
    /// The fault of this sample, if any: `Some(StepError::NonFiniteUpdate)` when the output is
    /// valid but the controller state was not advanced (the update was not finite); from
    /// [`crate::block::Sampled::step_or_hold`], the error that made it hold (`u` is then the held or
    /// safe command, the other fields those of the last valid output). `None` otherwise.
    pub fault: Option<StepError>,
}

/// The identifier's estimate of the plant's last row `x_n' = a x + b u` in one region, with its
/// predictor state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentEstimate<T: Real, const N: usize> {
    /// Row estimate `a_hat`.
    pub a: RowSVector<T, N>,
    /// Input-gain estimate `b_hat`.
    pub b: T,
    /// Predictor state `xn_hat`.
    pub xn_hat: T,
}

impl<T: Real, const N: usize> Output<T, N> {
    /// An output with every field zero, `region = ref_region = 0`, stage PID and no optional
    /// diagnostics.
    #[inline]
    pub fn zero() -> Self {
        Self {
            u: T::zero(),
            u_p: T::zero(),
            u_i: T::zero(),
            u_d: T::zero(),
            u_pid_unsat: T::zero(),
            u_pid_sat: T::zero(),
            saturated: false,
            u_mrac: T::zero(),
            region: 0,
            ref_region: 0,
            stage: Stage::Pid,
            handover: false,
            e: SVector::zeros(),
            x_hat: None,
            criterion: None,
            blend: T::zero(),
            xm: SVector::zeros(),
            params: None,
            ident: None,
            fault: None,
        }
    }
}

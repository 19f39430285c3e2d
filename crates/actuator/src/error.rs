//! Error types. Bad input is reported as a value that names what is wrong; nothing panics.

use thiserror::Error;

/// A parameter that fails [`crate::Parameters::validate`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    /// A parameter is NaN or infinite.
    #[error("parameter `{name}` must be finite, got {value}")]
    NonFinite {
        /// The parameter's name (Table P, snake_case).
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A physical quantity that must be positive is zero or negative.
    #[error("parameter `{name}` must be positive, got {value}")]
    NotPositive {
        /// The parameter's name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A quantity that must be non-negative is negative.
    #[error("parameter `{name}` must not be negative, got {value}")]
    Negative {
        /// The parameter's name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A parameter is inconsistent with another.
    #[error("parameter `{name}`: {reason}")]
    Inconsistent {
        /// The parameter's name.
        name: &'static str,
        /// What is wrong.
        reason: &'static str,
    },
}

/// Failure of the equilibrium or linearisation (§4.1).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LinearError {
    /// The parameters are invalid.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The requested position is not finite or not inside the stroke `[0, L_s]`.
    #[error("equilibrium position y0 = {y0} m is outside the stroke [0, {l_s}] m")]
    PositionOutOfStroke {
        /// The requested position \[m\].
        y0: f64,
        /// The stroke \[m\].
        l_s: f64,
    },
    /// The holding pressure p0 (L1) is not strictly between the return and supply pressures,
    /// so no spool position holds it.
    #[error(
        "holding pressure p0 = {p0} Pa at y0 = {y0} m is not inside (p_T, p_s) = ({p_t}, {p_s}) Pa"
    )]
    PressureUnreachable {
        /// Position \[m\].
        y0: f64,
        /// Holding pressure \[Pa\].
        p0: f64,
        /// Return pressure \[Pa\].
        p_t: f64,
        /// Supply pressure \[Pa\].
        p_s: f64,
    },
    /// The flow balance L2 has no root for `xv` in \[-1, 1\].
    #[error("no spool position in [-1, 1] balances the leakage at y0 = {y0} m (L2)")]
    NoSpoolRoot {
        /// Position \[m\].
        y0: f64,
    },
    /// The equilibrium command u0 (L3) lies outside `[u_min, u_max]`.
    #[error("equilibrium command u0 = {u0} V at y0 = {y0} m is outside [{u_min}, {u_max}] V")]
    CommandOutOfRange {
        /// Position \[m\].
        y0: f64,
        /// Command \[V\].
        u0: f64,
        /// Lower limit \[V\].
        u_min: f64,
        /// Upper limit \[V\].
        u_max: f64,
    },
    /// A matrix that must be inverted is singular (the reduction or DC gain does not exist).
    #[error("singular matrix in {what}")]
    Singular {
        /// Which step failed.
        what: &'static str,
    },
    /// The two dominant eigenvalues are not a real pair or a conjugate pair.
    #[error("the two dominant eigenvalues do not form a real polynomial (D2 reduction)")]
    DominantPair,
    /// A reference model given to the matching gains is not finite.
    #[error("reference model entry `{what}` is not finite")]
    Reference {
        /// Which entry.
        what: &'static str,
    },
}

/// Bad input to the integrator (the integration itself reports its outcome as a
/// [`crate::Status`], not an error).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SolveError {
    /// The parameters are invalid.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// A state component is NaN or infinite.
    #[error("state component `{name}` is not finite: {value}")]
    NonFiniteState {
        /// `y`, `v`, `p` or `xv`.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The command is NaN (infinite commands are saturated).
    #[error("command u is NaN")]
    NanCommand,
    /// The interval is not positive and finite, or the start time is not finite.
    #[error("interval dt = {dt} s must be positive and finite (t = {t} s)")]
    BadInterval {
        /// Start time \[s\].
        t: f64,
        /// Length \[s\].
        dt: f64,
    },
    /// A solver option is out of range.
    #[error("solver option `{name}` = {value} is out of range")]
    BadOption {
        /// Option name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
}

/// Failure to set up a [`crate::plant::Plant`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlantError {
    /// No equilibrium at the requested position.
    #[error(transparent)]
    Linear(#[from] LinearError),
    /// Bad solver options or state.
    #[error(transparent)]
    Solve(#[from] SolveError),
}

//! Error values of the core: small `Copy` enums, one variant per distinct failure.

use core::fmt;

/// The parameter a [`ConfigError`] is about: what the simulator maps to a key of its scenario
/// file and what the message names (see [`Param::symbol`]).
///
/// Deliberately not `#[non_exhaustive]`: a `match` over it is exhaustive, so a new parameter that
/// a consumer does not map fails to compile there.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Param {
    /// The number of regions of the partition.
    Regions,
    /// A half-space row `H_k x <= h_k` of a region.
    HalfSpace,
    /// The threshold (state index and value) of a two-region split.
    Threshold,
    /// The reference model's `A_mi`.
    RefA,
    /// The reference model's `b_mi`.
    RefB,
    /// The PID's proportional gain.
    Kp,
    /// The PID's integral gain.
    Ki,
    /// The PID's derivative gain.
    Kd,
    /// The PID's derivative filter coefficient `N`.
    DerivativeFilter,
    /// The PID's lower output limit (also names disordered output limits).
    UMin,
    /// The PID's upper output limit.
    UMax,
    /// The back-calculation tracking time `T_t`.
    TrackingTime,
    /// The Lyapunov matrix `P_mi` of the MRAC laws.
    P,
    /// The adaptation gain `R_i1` of `F_i`.
    GammaF,
    /// The adaptation gain `R_i2` of `K_i`.
    GammaK,
    /// The initial `F_i`.
    F0,
    /// The initial `K_i`.
    K0,
    /// The projection bounds of `F`.
    FBounds,
    /// The projection bounds of `K`.
    KBounds,
    /// The sigma-modification leakage.
    Sigma,
    /// The MRAC dead zone.
    DeadZone,
    /// The paper criterion's threshold `eps`.
    Eps,
    /// The paper criterion's singular guard on `F F^T`.
    SingularGuard,
    /// The residual criterion's absolute threshold.
    EpsU,
    /// The residual criterion's relative threshold.
    EpsRel,
    /// The residual criterion's scale floor.
    UFloor,
    /// The identifier criterion's threshold on `nu`.
    EpsId,
    /// The identifier's predictor pole.
    Lambda,
    /// The identifier's gradient adaptation gain.
    Gamma,
    /// The identifier's lower bound on the input-gain estimate.
    BMin,
    /// The identifier's initial row estimate.
    A0,
    /// The identifier's initial input-gain estimate.
    B0,
    /// The RLS forgetting rate.
    Forgetting,
    /// The RLS initial covariance.
    P0,
    /// The RLS covariance bound.
    PMax,
    /// The MRAC initialisation at the hand-over.
    MracInit,
    /// The switch's minimum time in a region before a sample can pass.
    TMin,
    /// The switch's hold time of the criterion.
    THold,
    /// The switch's blend time.
    TBlend,
    /// The switch's time-out.
    TMax,
    /// The hysteresis band of the controller's region selection (`regions.hysteresis`).
    Hysteresis,
    /// The MRAC controller's lower command limit (also names disordered command limits).
    MracUMin,
    /// The MRAC controller's upper command limit.
    MracUMax,
    /// The MRAC controller's command rate limit.
    MracRateLimit,
    /// The switch's lower command limit on its final command (also names disordered limits).
    SwitchUMin,
    /// The switch's upper command limit on its final command.
    SwitchUMax,
    /// The switch's command rate limit.
    SwitchRateLimit,
}

impl Param {
    /// The name used in messages (`"R_1 (gamma_f)"`, `"A_m"`, `"T_min"`, ...).
    pub fn symbol(self) -> &'static str {
        match self {
            Self::Regions => "regions",
            Self::HalfSpace => "half-space",
            Self::Threshold => "threshold",
            Self::RefA => "A_m",
            Self::RefB => "b_m",
            Self::Kp => "k_p",
            Self::Ki => "k_i",
            Self::Kd => "k_d",
            Self::DerivativeFilter => "derivative filter N",
            Self::UMin => "u_min",
            Self::UMax => "u_max",
            Self::TrackingTime => "anti-windup tracking time",
            Self::P => "P_m",
            Self::GammaF => "R_1 (gamma_f)",
            Self::GammaK => "R_2 (gamma_k)",
            Self::F0 => "F_0",
            Self::K0 => "K_0",
            Self::FBounds => "F bounds",
            Self::KBounds => "K bounds",
            Self::Sigma => "sigma",
            Self::DeadZone => "dead zone",
            Self::Eps => "eps",
            Self::SingularGuard => "singular guard",
            Self::EpsU => "eps_u",
            Self::EpsRel => "eps_rel",
            Self::UFloor => "u_floor",
            Self::EpsId => "eps_id",
            Self::Lambda => "lambda",
            Self::Gamma => "gamma",
            Self::BMin => "b_min",
            Self::A0 => "a0",
            Self::B0 => "b0",
            Self::Forgetting => "forgetting",
            Self::P0 => "p0",
            Self::PMax => "p_max",
            Self::MracInit => "mrac_init",
            Self::TMin => "T_min",
            Self::THold => "T_hold",
            Self::TBlend => "T_blend",
            Self::TMax => "T_max",
            Self::Hysteresis => "hysteresis band",
            Self::MracUMin => "MRAC u_min",
            Self::MracUMax => "MRAC u_max",
            Self::MracRateLimit => "MRAC rate limit",
            Self::SwitchUMin => "switch u_min",
            Self::SwitchUMax => "switch u_max",
            Self::SwitchRateLimit => "switch rate limit",
        }
    }
}

impl fmt::Display for Param {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.symbol())
    }
}

/// Why a configuration was rejected by a `try_new` / `try_build`.
///
/// Region indices count from 0 here (the CLI reports them from 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ConfigError {
    /// The partition must use between 1 and `L` regions.
    RegionCount {
        /// Regions requested.
        requested: usize,
        /// Capacity `L` of the type.
        capacity: usize,
    },
    /// A region was given more half-spaces than the capacity `H` of the type.
    TooManyHalfSpaces {
        /// Region index.
        region: usize,
        /// Capacity `H` of the type.
        capacity: usize,
    },
    /// A state index is not below `N`.
    StateIndex {
        /// The index given.
        index: usize,
    },
    /// A value that must be finite is NaN or infinite.
    NonFinite {
        /// The parameter.
        param: Param,
        /// Region index, where the parameter is per region.
        region: Option<usize>,
    },
    /// A half-space row `H_k` is zero while its bound is finite (a degenerate constraint).
    ZeroHalfSpace {
        /// Region index.
        region: usize,
    },
    /// A reference model `A_mi` is not Hurwitz (an eigenvalue has a real part >= 0).
    NotHurwitz {
        /// Region index.
        region: usize,
    },
    /// A matrix that must be symmetric is not (relative asymmetry above 1e-9).
    NotSymmetric {
        /// The parameter.
        param: Param,
        /// Region index.
        region: usize,
    },
    /// A matrix that must be positive definite is not (Cholesky failed).
    NotPositiveDefinite {
        /// The parameter.
        param: Param,
        /// Region index.
        region: usize,
    },
    /// A value that must be `> 0` is not.
    NotPositive {
        /// The parameter.
        param: Param,
    },
    /// A value that must be `>= 0` is negative (or NaN).
    Negative {
        /// The parameter.
        param: Param,
    },
    /// A lower bound exceeds its upper bound.
    BoundsOrder {
        /// The parameter.
        param: Param,
    },
    /// An initial parameter lies outside its projection bounds.
    InitialOutsideBounds {
        /// The parameter.
        param: Param,
        /// Region index.
        region: usize,
    },
    /// The derivative gain is non-zero but the derivative filter is infinite (an ideal
    /// derivative needs `x'`, which depends on `u`: an algebraic loop).
    DerivativeNeedsFilter {
        /// Region index.
        region: usize,
    },
    /// A bumpless transfer onto gains whose integral gain is zero, or that would move the
    /// integrator to a non-finite value, is impossible.
    BumplessImpossible,
    /// A value outside the range its setting allows (`b0 <= b_min`, `p_max < p0`).
    OutOfRange {
        /// The parameter.
        param: Param,
    },
    /// Two settings that cannot be used together.
    Incompatible {
        /// The parameter.
        param: Param,
    },
    /// The state dimension `N` is zero: a controller needs at least one state (the reference
    /// model `A_m` would be 0 x 0, and `x_n` would not exist).
    NoStates,
}

impl ConfigError {
    /// The parameter the error is about (every variant names one).
    pub fn param(&self) -> Param {
        match *self {
            Self::RegionCount { .. } => Param::Regions,
            Self::TooManyHalfSpaces { .. } | Self::ZeroHalfSpace { .. } => Param::HalfSpace,
            Self::StateIndex { .. } => Param::Threshold,
            Self::NotHurwitz { .. } | Self::NoStates => Param::RefA,
            Self::DerivativeNeedsFilter { .. } => Param::Kd,
            Self::BumplessImpossible => Param::Ki,
            Self::NonFinite { param, .. }
            | Self::NotSymmetric { param, .. }
            | Self::NotPositiveDefinite { param, .. }
            | Self::NotPositive { param }
            | Self::Negative { param }
            | Self::BoundsOrder { param }
            | Self::InitialOutsideBounds { param, .. }
            | Self::OutOfRange { param }
            | Self::Incompatible { param } => param,
        }
    }

    /// The region (0-based) the error is about, where the parameter is per region.
    pub fn region(&self) -> Option<usize> {
        match *self {
            Self::TooManyHalfSpaces { region, .. }
            | Self::ZeroHalfSpace { region }
            | Self::NotHurwitz { region }
            | Self::NotSymmetric { region, .. }
            | Self::NotPositiveDefinite { region, .. }
            | Self::InitialOutsideBounds { region, .. }
            | Self::DerivativeNeedsFilter { region } => Some(region),
            Self::NonFinite { region, .. } => region,
            Self::RegionCount { .. }
            | Self::StateIndex { .. }
            | Self::NotPositive { .. }
            | Self::Negative { .. }
            | Self::BoundsOrder { .. }
            | Self::BumplessImpossible
            | Self::NoStates
            | Self::OutOfRange { .. }
            | Self::Incompatible { .. } => None,
        }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::RegionCount {
                requested,
                capacity,
            } => write!(
                f,
                "{requested} regions requested, the controller type holds 1 to {capacity}"
            ),
            Self::TooManyHalfSpaces { region, capacity } => write!(
                f,
                "region {} has more than {capacity} half-spaces",
                region + 1
            ),
            Self::StateIndex { index } => write!(f, "state index {index} is out of range"),
            Self::NonFinite { param, region } => {
                write!(f, "{param}{} is not finite", RegionLabel(region))
            }
            Self::ZeroHalfSpace { region } => write!(
                f,
                "region {} has a zero half-space row with a finite bound",
                region + 1
            ),
            Self::NotHurwitz { region } => write!(
                f,
                "reference model A_m of region {} is not Hurwitz",
                region + 1
            ),
            Self::NotSymmetric { param, region } => {
                write!(f, "{param} of region {} is not symmetric", region + 1)
            }
            Self::NotPositiveDefinite { param, region } => {
                write!(
                    f,
                    "{param} of region {} is not positive definite",
                    region + 1
                )
            }
            Self::NotPositive { param } => write!(f, "{param} must be > 0"),
            Self::Negative { param } => write!(f, "{param} must be >= 0"),
            Self::BoundsOrder { param } => {
                let what = match param {
                    Param::UMin | Param::UMax => "output limits",
                    Param::MracUMin | Param::MracUMax => "MRAC command limits",
                    Param::SwitchUMin | Param::SwitchUMax => "switch command limits",
                    p => p.symbol(),
                };
                write!(f, "{what}: lower bound above upper bound")
            }
            Self::InitialOutsideBounds { param, region } => {
                let what = match param {
                    Param::F0 => "F",
                    Param::K0 => "K",
                    p => p.symbol(),
                };
                write!(
                    f,
                    "initial {what} of region {} lies outside its projection bounds",
                    region + 1
                )
            }
            Self::DerivativeNeedsFilter { region } => write!(
                f,
                "region {}: a non-zero derivative gain needs a finite derivative filter N",
                region + 1
            ),
            Self::BumplessImpossible => {
                write!(
                    f,
                    "bumpless transfer impossible: the active region's new integral gain is \
                     zero, or moving its integrator onto it would overflow"
                )
            }
            Self::NoStates => write!(
                f,
                "the state dimension is 0: a controller needs at least one state"
            ),
            Self::OutOfRange { param } => match param {
                Param::B0 => write!(f, "b0 must exceed b_min"),
                Param::PMax => write!(f, "p_max must be at least p0"),
                Param::MracUMin | Param::SwitchUMin => write!(f, "{param} must be below +inf"),
                Param::MracUMax | Param::SwitchUMax => write!(f, "{param} must be above -inf"),
                p => write!(f, "{p} is out of range"),
            },
            Self::Incompatible { param } => match param {
                Param::MracInit => write!(
                    f,
                    "certainty-equivalence initialisation needs the identifier criterion"
                ),
                p => write!(f, "{p} is incompatible with the other settings"),
            },
        }
    }
}

struct RegionLabel(Option<usize>);
impl fmt::Display for RegionLabel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(i) => write!(f, " of region {}", i + 1),
            None => Ok(()),
        }
    }
}

impl core::error::Error for ConfigError {}

/// Why a sample was refused. The controller state is left unchanged when a step fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepError {
    /// The reference `r` is NaN or infinite.
    NonFiniteReference,
    /// A component of the measured state is NaN or infinite.
    NonFiniteState {
        /// Index of the offending component (from 0).
        index: usize,
    },
    /// The measured plant state lies in no region of the partition.
    StateOutsidePartition,
    /// The reference-model state lies in no region of the partition.
    ReferenceOutsidePartition,
    /// The sample period `dt` is not finite and positive.
    BadTimeStep,
    /// A finite input beyond the bound set by [`crate::block::Sampled::with_input_bound`].
    InputOutOfRange {
        /// Index of the offending state component (from 0), `None` for the reference `r`.
        index: Option<usize>,
    },
    /// The control law gave a non-finite `u` (or the discrete logic a non-finite state) for
    /// finite inputs: an overflow, e.g. `k_p e` with `|e|` near the largest float.
    NonFiniteOutput,
    /// The advance of the controller state over the period was not finite (an overflowing
    /// derivative or a huge `dt`): the update was refused and the continuous state held. Only
    /// ever in [`crate::Output::fault`] of an `Ok` output, whose `u` is valid.
    NonFiniteUpdate,
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFiniteReference => write!(f, "reference r is not finite"),
            Self::NonFiniteState { index } => {
                write!(f, "measured state x{} is not finite", index + 1)
            }
            Self::StateOutsidePartition => write!(f, "plant state lies in no region"),
            Self::ReferenceOutsidePartition => {
                write!(f, "reference-model state lies in no region")
            }
            Self::BadTimeStep => write!(f, "time step dt must be finite and > 0"),
            Self::InputOutOfRange { index: None } => {
                write!(f, "reference r is beyond the input bound")
            }
            Self::InputOutOfRange { index: Some(i) } => {
                write!(f, "measured state x{} is beyond the input bound", i + 1)
            }
            Self::NonFiniteOutput => write!(f, "control law overflowed: u is not finite"),
            Self::NonFiniteUpdate => {
                write!(f, "controller state update was not finite and was refused")
            }
        }
    }
}

impl core::error::Error for StepError {}

#[cfg(test)]
mod tests {
    use super::*;
    use std::string::ToString;

    /// Compile-time guard: a new `ConfigError` variant breaks this exhaustive match (possible
    /// only inside the crate, the enum being `#[non_exhaustive]`), a reminder to add a test in
    /// `tests/validation.rs` that reaches it through the public API.
    fn tested_by(e: ConfigError) -> &'static str {
        match e {
            ConfigError::RegionCount { .. } => "region_count",
            ConfigError::TooManyHalfSpaces { .. } => "too_many_half_spaces",
            ConfigError::StateIndex { .. } => "state_index",
            ConfigError::NonFinite { .. } => "non_finite_*",
            ConfigError::ZeroHalfSpace { .. } => "zero_half_space",
            ConfigError::NotHurwitz { .. } => "not_hurwitz",
            ConfigError::NotSymmetric { .. } => "not_symmetric_p",
            ConfigError::NotPositiveDefinite { .. } => "not_positive_definite_p",
            ConfigError::NotPositive { .. } => "not_positive_pid_settings, switch_settings",
            ConfigError::Negative { .. } => "negative_mrac_settings, switch_settings",
            ConfigError::BoundsOrder { .. } => "bounds_order",
            ConfigError::InitialOutsideBounds { .. } => "initial_outside_bounds",
            ConfigError::DerivativeNeedsFilter { .. } => "derivative_needs_filter",
            ConfigError::BumplessImpossible => "bumpless_impossible",
            ConfigError::Incompatible { .. } => "incompatible_settings",
            ConfigError::OutOfRange { .. } => "identifier_settings",
            ConfigError::NoStates => "zero_states_rejected (tests/faults.rs)",
        }
    }

    #[test]
    fn every_config_error_variant_has_a_test() {
        assert_eq!(
            tested_by(ConfigError::BumplessImpossible),
            "bumpless_impossible"
        );
    }

    /// The variants without a `param` field map to the parameters the simulator reports them
    /// under, and the texts stay those of the previous `what` strings.
    #[test]
    fn params_regions_and_texts() {
        let cases = [
            (
                ConfigError::RegionCount {
                    requested: 3,
                    capacity: 2,
                },
                Param::Regions,
                None,
                "3 regions requested, the controller type holds 1 to 2",
            ),
            (
                ConfigError::ZeroHalfSpace { region: 1 },
                Param::HalfSpace,
                Some(1),
                "region 2 has a zero half-space row with a finite bound",
            ),
            (
                ConfigError::NotHurwitz { region: 0 },
                Param::RefA,
                Some(0),
                "reference model A_m of region 1 is not Hurwitz",
            ),
            (
                ConfigError::BumplessImpossible,
                Param::Ki,
                None,
                "bumpless transfer impossible: the active region's new integral gain is zero, or moving its integrator onto it would overflow",
            ),
            (
                ConfigError::NonFinite {
                    param: Param::GammaF,
                    region: Some(1),
                },
                Param::GammaF,
                Some(1),
                "R_1 (gamma_f) of region 2 is not finite",
            ),
            (
                ConfigError::BoundsOrder { param: Param::UMin },
                Param::UMin,
                None,
                "output limits: lower bound above upper bound",
            ),
            (
                ConfigError::InitialOutsideBounds {
                    param: Param::K0,
                    region: 0,
                },
                Param::K0,
                Some(0),
                "initial K of region 1 lies outside its projection bounds",
            ),
            (
                ConfigError::OutOfRange { param: Param::B0 },
                Param::B0,
                None,
                "b0 must exceed b_min",
            ),
            (
                ConfigError::Incompatible {
                    param: Param::MracInit,
                },
                Param::MracInit,
                None,
                "certainty-equivalence initialisation needs the identifier criterion",
            ),
            (
                ConfigError::NotPositive { param: Param::TMax },
                Param::TMax,
                None,
                "T_max must be > 0",
            ),
        ];
        for (e, p, r, text) in cases {
            assert_eq!(e.param(), p, "{e:?}");
            assert_eq!(e.region(), r, "{e:?}");
            assert_eq!(e.to_string(), text);
        }
    }
}

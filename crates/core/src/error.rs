//! Error values of the core: small `Copy` enums, one variant per distinct failure.

use core::fmt;

/// Why a configuration was rejected by a `try_new` / `try_build`.
///
/// Region indices count from 0 here (the CLI reports them from 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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
        /// Which parameter.
        what: &'static str,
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
        /// Which matrix.
        what: &'static str,
        /// Region index.
        region: usize,
    },
    /// A matrix that must be positive definite is not (Cholesky failed).
    NotPositiveDefinite {
        /// Which matrix.
        what: &'static str,
        /// Region index.
        region: usize,
    },
    /// A value that must be `> 0` is not.
    NotPositive {
        /// Which parameter.
        what: &'static str,
    },
    /// A value that must be `>= 0` is negative (or NaN).
    Negative {
        /// Which parameter.
        what: &'static str,
    },
    /// A lower bound exceeds its upper bound.
    BoundsOrder {
        /// Which bounds.
        what: &'static str,
    },
    /// An initial parameter lies outside its projection bounds.
    InitialOutsideBounds {
        /// Which parameter.
        what: &'static str,
        /// Region index.
        region: usize,
    },
    /// The derivative gain is non-zero but the derivative filter is infinite (an ideal
    /// derivative needs `x'`, which depends on `u`: an algebraic loop).
    DerivativeNeedsFilter {
        /// Region index.
        region: usize,
    },
    /// A bumpless transfer onto gains whose integral gain is zero is impossible.
    BumplessImpossible,
    /// A value outside the range its setting allows (the text says which).
    OutOfRange {
        /// What is wrong.
        what: &'static str,
    },
    /// Two settings that cannot be used together.
    Incompatible {
        /// What is incompatible.
        what: &'static str,
    },
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let reg = |r: &Option<usize>| match r {
            Some(i) => RegionLabel(Some(*i)),
            None => RegionLabel(None),
        };
        match self {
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
            Self::NonFinite { what, region } => {
                write!(f, "{what}{} is not finite", reg(region))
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
            Self::NotSymmetric { what, region } => {
                write!(f, "{what} of region {} is not symmetric", region + 1)
            }
            Self::NotPositiveDefinite { what, region } => {
                write!(
                    f,
                    "{what} of region {} is not positive definite",
                    region + 1
                )
            }
            Self::NotPositive { what } => write!(f, "{what} must be > 0"),
            Self::Negative { what } => write!(f, "{what} must be >= 0"),
            Self::BoundsOrder { what } => write!(f, "{what}: lower bound above upper bound"),
            Self::InitialOutsideBounds { what, region } => write!(
                f,
                "initial {what} of region {} lies outside its projection bounds",
                region + 1
            ),
            Self::DerivativeNeedsFilter { region } => write!(
                f,
                "region {}: a non-zero derivative gain needs a finite derivative filter N",
                region + 1
            ),
            Self::BumplessImpossible => {
                write!(f, "bumpless transfer needs a non-zero integral gain")
            }
            Self::Incompatible { what } | Self::OutOfRange { what } => write!(f, "{what}"),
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
        }
    }
}

impl core::error::Error for StepError {}

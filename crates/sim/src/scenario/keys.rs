//! The keys whose meaning depends on another key, each named once: the `[controller.switch]`
//! keys (which criterion and estimator use them, and how each sets the core's
//! [`SwitchSpec`]), and the names of the PID and MRAC settings that `compare` variants may set
//! without a dotted path.
//!
//! Adding a switch setting: a field in the core's `SwitchSpec` (with its validation and a
//! `Param`), one variant here (its name in [`SwitchKey::name`], who uses it in
//! [`SwitchKey::used_by`], how it sets the spec in [`SwitchKey::apply`]), the `Param` arm in
//! `error`, and a line in `docs/scenario-format.md`.

use pwlctl_core::switch::{Criterion, CriterionKind, EstimatorKind, Rls, SwitchSpec};
use toml::Value;

/// The core's settings of criterion `c` with its defaults.
pub fn criterion_defaults(c: CriterionKind) -> SwitchSpec<f64> {
    match c {
        CriterionKind::Paper => SwitchSpec::paper(),
        CriterionKind::Residual => SwitchSpec::residual(),
        CriterionKind::Identifier => SwitchSpec::identifier(),
    }
}

/// A value of one of the core's named settings (`"shared"`, `"restart_on_entry"`, ...), read
/// with the core's own serde spellings.
///
/// # Errors
/// The value's type, or the unknown name with the names expected.
pub fn named<E: serde::de::DeserializeOwned>(v: &Value) -> Result<E, String> {
    v.clone()
        .try_into::<E>()
        .map_err(|e| e.message().split_whitespace().collect::<Vec<_>>().join(" "))
}

/// A key of `[controller.switch]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SwitchKey {
    /// Which criterion (`paper`, `residual`, `identifier`).
    Criterion,
    /// Stage latching.
    Latch,
    /// MRAC parameters at the hand-over.
    MracInit,
    /// Laws (11) during the PID stage.
    AdaptInPid,
    /// Minimum time in the region before a pass (s).
    TMin,
    /// Hold time (s).
    THold,
    /// Blend time (s).
    TBlend,
    /// Time-out (s).
    TMax,
    /// Paper: threshold on `||x_hat - x||`.
    Eps,
    /// Paper: `x_hat = 0` when `F = 0`.
    PinvZero,
    /// Paper: skip the test when `0 < F F^T <= guard`.
    SingularGuard,
    /// Residual: absolute threshold.
    EpsU,
    /// Residual: relative threshold.
    EpsRel,
    /// Residual: floor of the relative scale.
    UFloor,
    /// Identifier: threshold on the normalised prediction error.
    EpsId,
    /// Identifier: predictor pole (1/s).
    Lambda,
    /// Identifier, gradient: adaptation gain.
    Gamma,
    /// Identifier: lower bound of the input-gain estimate.
    BMin,
    /// Identifier: initial row estimate.
    A0,
    /// Identifier: initial input-gain estimate.
    B0,
    /// Identifier: `gradient` or `rls`.
    Estimator,
    /// Identifier, RLS: forgetting rate (1/s).
    Forgetting,
    /// Identifier, RLS: initial covariance.
    P0,
    /// Identifier, RLS: bound on the covariance's trace.
    PMax,
    /// Lower limit of the final command (every stage).
    UMin,
    /// Upper limit of the final command (every stage).
    UMax,
    /// Rate limit of the final command (units per second).
    RateLimit,
    /// Whether the MRAC laws are protected while the command is limited.
    ProtectAdaptation,
}

impl SwitchKey {
    /// Every key, in the order of the docs.
    pub const ALL: [Self; 28] = [
        Self::Criterion,
        Self::Latch,
        Self::MracInit,
        Self::AdaptInPid,
        Self::TMin,
        Self::THold,
        Self::TBlend,
        Self::TMax,
        Self::Eps,
        Self::PinvZero,
        Self::SingularGuard,
        Self::EpsU,
        Self::EpsRel,
        Self::UFloor,
        Self::EpsId,
        Self::Lambda,
        Self::Gamma,
        Self::BMin,
        Self::A0,
        Self::B0,
        Self::Estimator,
        Self::Forgetting,
        Self::P0,
        Self::PMax,
        Self::UMin,
        Self::UMax,
        Self::RateLimit,
        Self::ProtectAdaptation,
    ];

    /// The key as written in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Criterion => "criterion",
            Self::Latch => "latch",
            Self::MracInit => "mrac_init",
            Self::AdaptInPid => "adapt_in_pid",
            Self::TMin => "t_min",
            Self::THold => "t_hold",
            Self::TBlend => "t_blend",
            Self::TMax => "t_max",
            Self::Eps => "eps",
            Self::PinvZero => "pinv_zero",
            Self::SingularGuard => "singular_guard",
            Self::EpsU => "eps_u",
            Self::EpsRel => "eps_rel",
            Self::UFloor => "u_floor",
            Self::EpsId => "eps_id",
            Self::Lambda => "lambda",
            Self::Gamma => "gamma",
            Self::BMin => "b_min",
            Self::A0 => "a0",
            Self::B0 => "b0",
            Self::Estimator => "estimator",
            Self::Forgetting => "forgetting",
            Self::P0 => "p0",
            Self::PMax => "p_max",
            Self::UMin => "u_min",
            Self::UMax => "u_max",
            Self::RateLimit => "rate_limit",
            Self::ProtectAdaptation => "protect_adaptation",
        }
    }

    /// The key of this name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }

    /// The full key path.
    pub fn path(self) -> String {
        format!("controller.switch.{}", self.name())
    }

    /// Whether the key means something for every criterion (the stage rules).
    pub fn common(self) -> bool {
        matches!(
            self,
            Self::Criterion
                | Self::Latch
                | Self::MracInit
                | Self::AdaptInPid
                | Self::TMin
                | Self::THold
                | Self::TBlend
                | Self::TMax
                | Self::UMin
                | Self::UMax
                | Self::RateLimit
                | Self::ProtectAdaptation
        )
    }

    /// Whether the key's default depends on the criterion (so a change of criterion in a
    /// `compare` variant drops it).
    pub fn default_depends_on_criterion(self) -> bool {
        matches!(
            self,
            Self::MracInit | Self::AdaptInPid | Self::TMin | Self::THold | Self::TBlend
        )
    }

    /// Whether `criterion` with `estimator` uses the key (`None`: with either estimator).
    pub fn used_by(self, criterion: CriterionKind, estimator: Option<EstimatorKind>) -> bool {
        use CriterionKind as C;
        use EstimatorKind as E;
        if self.common() {
            return true;
        }
        match self {
            Self::Eps | Self::PinvZero | Self::SingularGuard => criterion == C::Paper,
            Self::EpsU | Self::EpsRel | Self::UFloor => criterion == C::Residual,
            Self::EpsId | Self::Lambda | Self::BMin | Self::A0 | Self::B0 | Self::Estimator => {
                criterion == C::Identifier
            }
            Self::Gamma => criterion == C::Identifier && estimator != Some(E::Rls),
            Self::Forgetting | Self::P0 | Self::PMax => {
                criterion == C::Identifier && estimator != Some(E::Gradient)
            }
            _ => false,
        }
    }

    /// Sets the key's value in `spec` (whose criterion is already the file's). `Criterion` and
    /// `Estimator` are read before the others and do nothing here.
    ///
    /// # Errors
    /// What is wrong with the value (its type or its name).
    pub fn apply(self, spec: &mut SwitchSpec<f64>, v: &Value) -> Result<(), String> {
        match self {
            Self::Criterion | Self::Estimator => {}
            Self::Latch => spec.latch = named(v)?,
            Self::MracInit => spec.mrac_init = named(v)?,
            Self::AdaptInPid => spec.adapt_in_pid = boolean(v)?,
            Self::TMin => spec.t_min = number(v)?,
            Self::THold => spec.t_hold = number(v)?,
            Self::TBlend => spec.t_blend = number(v)?,
            Self::TMax => spec.t_max = number(v)?,
            Self::UMin => spec.limits.u_min = number(v)?,
            Self::UMax => spec.limits.u_max = number(v)?,
            Self::RateLimit => spec.limits.rate_limit = number(v)?,
            Self::ProtectAdaptation => spec.limits.protect_adaptation = boolean(v)?,
            _ => self.apply_criterion(&mut spec.criterion, v)?,
        }
        Ok(())
    }

    fn apply_criterion(self, c: &mut Criterion<f64>, v: &Value) -> Result<(), String> {
        match (c, self) {
            (Criterion::Paper { eps, .. }, Self::Eps) => *eps = number(v)?,
            (Criterion::Paper { pinv_zero, .. }, Self::PinvZero) => *pinv_zero = boolean(v)?,
            (Criterion::Paper { singular_guard, .. }, Self::SingularGuard) => {
                *singular_guard = number(v)?
            }
            (Criterion::Residual { eps_u, .. }, Self::EpsU) => *eps_u = Some(number(v)?),
            (Criterion::Residual { eps_rel, .. }, Self::EpsRel) => *eps_rel = number(v)?,
            (Criterion::Residual { u_floor, .. }, Self::UFloor) => *u_floor = number(v)?,
            (Criterion::Identifier { eps_id, .. }, Self::EpsId) => *eps_id = number(v)?,
            (Criterion::Identifier { lambda, .. }, Self::Lambda) => *lambda = number(v)?,
            (Criterion::Identifier { gamma, .. }, Self::Gamma) => *gamma = number(v)?,
            (Criterion::Identifier { b_min, .. }, Self::BMin) => *b_min = number(v)?,
            (Criterion::Identifier { a0, .. }, Self::A0) => *a0 = number(v)?,
            (Criterion::Identifier { b0, .. }, Self::B0) => *b0 = number(v)?,
            (Criterion::Identifier { rls: Some(r), .. }, Self::Forgetting) => {
                r.forgetting = number(v)?
            }
            (Criterion::Identifier { rls: Some(r), .. }, Self::P0) => r.p0 = number(v)?,
            (Criterion::Identifier { rls: Some(r), .. }, Self::PMax) => r.p_max = number(v)?,
            // `used_by` is checked first, so no other pair reaches here.
            _ => return Err(format!("key `{}` does not apply here", self.name())),
        }
        Ok(())
    }
}

/// The RLS settings of a file that names `estimator = "rls"`, before its keys are applied:
/// `p0 = 100`, no forgetting, and `p_max` from [`rls_p_max`] once `p0` is known.
pub fn rls_defaults() -> Rls<f64> {
    Rls {
        forgetting: 0.0,
        p0: 100.0,
        p_max: f64::NAN,
    }
}

/// The default bound on the RLS covariance's trace for `n` states: `1e3 (n + 1) max(p0, 1)`.
pub fn rls_p_max(n: usize, p0: f64) -> f64 {
    1e3 * (n as f64 + 1.0) * p0.max(1.0)
}

/// A number (an integer is read as a float).
///
/// # Errors
/// The value's type.
pub fn number(v: &Value) -> Result<f64, String> {
    match v {
        Value::Float(f) => Ok(*f),
        Value::Integer(i) => Ok(*i as f64),
        other => Err(format!("expected a number, found {}", other.type_str())),
    }
}

/// A boolean.
///
/// # Errors
/// The value's type.
pub fn boolean(v: &Value) -> Result<bool, String> {
    v.as_bool()
        .ok_or_else(|| format!("expected a boolean, found {}", v.type_str()))
}

/// A name (a string).
///
/// # Errors
/// The value's type.
pub fn word(v: &Value) -> Result<&str, String> {
    v.as_str()
        .ok_or_else(|| format!("expected a name (a string), found {}", v.type_str()))
}

/// Keys of `[controller.mrac]` that `compare` variants may set by name.
pub const MRAC_KEYS: &[&str] = &["sharing", "bounds", "sigma", "dead_zone"];
/// Keys of each `[[controller.mrac.region]]` that `compare` variants set in every region.
pub const MRAC_REGION_KEYS: &[&str] = &["gamma_f", "gamma_k", "f0", "k0", "p"];
/// Keys of `[controller.pid]` that `compare` variants may set by name.
pub const PID_KEYS: &[&str] = &[
    "integrator",
    "anti_windup",
    "tracking_time",
    "u_min",
    "u_max",
    "derivative_filter",
];

#[cfg(test)]
mod tests {
    use super::*;

    /// The name lists above are the serde field names of the file's sections: a key renamed in
    /// one place and not the other fails here.
    #[test]
    fn key_lists_match_the_file_types() {
        use super::super::file::{MracRegion, MracSection, PidSection};
        let pid: toml::Table = toml::from_str(
            "integrator = \"shared\"\nanti_windup = \"back_calculation\"\ntracking_time = 1.0\n\
             u_min = -1.0\nu_max = 1.0\nderivative_filter = 10.0\n[[region]]\nkp = [1.0]\nki = [1.0]",
        )
        .unwrap_or_default();
        let s: PidSection = pid.clone().try_into().unwrap_or_else(|e| panic!("{e}"));
        let back = toml::Table::try_from(&s).unwrap_or_default();
        for k in PID_KEYS {
            assert!(back.contains_key(*k), "PID key {k}");
        }
        let m: MracSection = toml::from_str(
            "sharing = \"shared\"\nbounds = [-1.0, 1.0]\nsigma = 0.0\ndead_zone = 0.0\n\
             [[region]]\np = [[1.0]]\ngamma_f = 1.0\ngamma_k = 1.0\nf0 = [0.0]\nk0 = 0.0",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let back = toml::Table::try_from(&m).unwrap_or_default();
        for k in MRAC_KEYS {
            assert!(back.contains_key(*k), "MRAC key {k}");
        }
        let r: MracRegion = m.region[0].clone();
        let back = toml::Table::try_from(&r).unwrap_or_default();
        for k in MRAC_REGION_KEYS {
            assert!(back.contains_key(*k), "MRAC region key {k}");
        }
    }

    #[test]
    fn every_switch_key_has_one_name() {
        for k in SwitchKey::ALL {
            assert_eq!(SwitchKey::from_name(k.name()), Some(k));
        }
    }
}

//! Scenario errors: one line naming the file, the dotted key path and the reason, and the map
//! from the core's typed configuration errors to the key each one is about.

use nalgebra::{DMatrix, DVector};
use pwlctl_core::ConfigError;

/// A scenario error: the file, the key path (`controller.pid.region[1].kp`) and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {key}: {reason}")]
pub struct ScenarioError {
    /// The scenario file (or `<string>`).
    pub file: String,
    /// Dotted key path; `-` where the error is not about one key (a TOML syntax error).
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

/// The context every check of one file reports through: the file's name.
pub(crate) struct Ctx<'a> {
    pub(crate) file: &'a str,
}

impl Ctx<'_> {
    pub(crate) fn err(&self, key: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
        ScenarioError {
            file: self.file.to_string(),
            key: key.into(),
            reason: reason.into(),
        }
    }

    pub(crate) fn finite(&self, key: &str, v: f64) -> Result<f64, ScenarioError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(key, format!("must be a finite number, found {v}")))
        }
    }

    pub(crate) fn vector(
        &self,
        key: &str,
        v: &[f64],
        n: usize,
    ) -> Result<DVector<f64>, ScenarioError> {
        if v.len() != n {
            return Err(self.err(key, format!("expected {n} numbers, found {}", v.len())));
        }
        for (j, x) in v.iter().enumerate() {
            self.finite(&format!("{key}[{j}]"), *x)?;
        }
        Ok(DVector::from_column_slice(v))
    }

    pub(crate) fn matrix(
        &self,
        key: &str,
        m: &[Vec<f64>],
        n: usize,
    ) -> Result<DMatrix<f64>, ScenarioError> {
        if m.len() != n || m.iter().any(|r| r.len() != n) {
            let shape = m.iter().map(|r| r.len().to_string()).collect::<Vec<_>>();
            return Err(self.err(
                key,
                format!(
                    "expected a {n}x{n} matrix ({n} rows of {n} numbers), found {} rows of [{}] numbers",
                    m.len(),
                    shape.join(", ")
                ),
            ));
        }
        for (i, row) in m.iter().enumerate() {
            for (j, x) in row.iter().enumerate() {
                self.finite(&format!("{key}[{i}][{j}]"), *x)?;
            }
        }
        Ok(DMatrix::from_fn(n, n, |i, j| m[i][j]))
    }

    /// Checks the keys of a section whose meaning depends on its `kind`: every required key
    /// present, no key that the kind does not use.
    pub(crate) fn keys(
        &self,
        section: &str,
        kind: &str,
        required: &[&str],
        optional: &[&str],
        present: &[(&str, bool)],
    ) -> Result<(), ScenarioError> {
        for r in required {
            if !present.iter().any(|(k, p)| k == r && *p) {
                return Err(self.err(
                    format!("{section}.{r}"),
                    format!("missing key `{r}` (needed by kind `{kind}`)"),
                ));
            }
        }
        for (k, p) in present {
            if *p && !required.contains(k) && !optional.contains(k) {
                return Err(self.err(
                    format!("{section}.{k}"),
                    format!("key `{k}` is not used by kind `{kind}`"),
                ));
            }
        }
        Ok(())
    }

    pub(crate) fn count(&self, key: &str, found: usize, l: usize) -> Result<(), ScenarioError> {
        if found == l {
            Ok(())
        } else {
            Err(self.err(
                key,
                format!("expected one entry per region ({l}), found {found}"),
            ))
        }
    }
}

/// Parses TOML text into a [`ScenarioFile`] (syntax, types, unknown and missing keys).
///
/// # Errors
/// The key path of a core configuration error.
pub(crate) fn config_key(e: &ConfigError) -> String {
    let reg = |i: usize| format!("[{i}]");
    match *e {
        ConfigError::NotHurwitz { region } => format!("reference_model.region{}.a", reg(region)),
        ConfigError::NonFinite { what, region } => match (what, region) {
            ("A_m", Some(i)) => format!("reference_model.region{}.a", reg(i)),
            ("b_m", Some(i)) => format!("reference_model.region{}.b", reg(i)),
            ("P_m", Some(i)) => format!("controller.mrac.region{}.p", reg(i)),
            ("R_1 (gamma_f)", Some(i)) => format!("controller.mrac.region{}.gamma_f", reg(i)),
            ("R_2 (gamma_k)", Some(i)) => format!("controller.mrac.region{}.gamma_k", reg(i)),
            ("F_0", Some(i)) => format!("controller.mrac.region{}.f0", reg(i)),
            ("K_0", Some(i)) => format!("controller.mrac.region{}.k0", reg(i)),
            ("projection bound", _) => "controller.mrac.bounds".into(),
            ("sigma", _) => "controller.mrac.sigma".into(),
            ("dead zone", _) => "controller.mrac.dead_zone".into(),
            ("u_min", _) => "controller.pid.u_min".into(),
            ("a0", _) => "controller.switch.a0".into(),
            ("u_max", _) => "controller.pid.u_max".into(),
            _ => "controller".into(),
        },
        ConfigError::NotSymmetric { region, .. }
        | ConfigError::NotPositiveDefinite { region, .. } => {
            format!("controller.mrac.region{}.p", reg(region))
        }
        ConfigError::InitialOutsideBounds { what, region } => format!(
            "controller.mrac.region{}.{}",
            reg(region),
            if what == "F" { "f0" } else { "k0" }
        ),
        ConfigError::OutOfRange { what } => match what {
            "b0 must exceed b_min" => "controller.switch.b0".into(),
            "p_max must be at least p0" => "controller.switch.p_max".into(),
            _ => "controller.switch".into(),
        },
        ConfigError::BoundsOrder { what } => match what {
            "output limits" => "controller.pid.u_min".into(),
            _ => "controller.mrac.bounds".into(),
        },
        ConfigError::Negative { what } | ConfigError::NotPositive { what } => match what {
            "sigma" => "controller.mrac.sigma".into(),
            "dead zone" => "controller.mrac.dead_zone".into(),
            "derivative filter N" => "controller.pid.derivative_filter".into(),
            "anti-windup tracking time" => "controller.pid.tracking_time".into(),
            "eps" => "controller.switch.eps".into(),
            "singular guard" => "controller.switch.singular_guard".into(),
            "eps_u" => "controller.switch.eps_u".into(),
            "eps_rel" => "controller.switch.eps_rel".into(),
            "u_floor" => "controller.switch.u_floor".into(),
            "T_min" => "controller.switch.t_min".into(),
            "T_hold" => "controller.switch.t_hold".into(),
            "T_blend" => "controller.switch.t_blend".into(),
            "T_max" => "controller.switch.t_max".into(),
            "eps_id" => "controller.switch.eps_id".into(),
            "lambda" => "controller.switch.lambda".into(),
            "gamma" => "controller.switch.gamma".into(),
            "b_min" => "controller.switch.b_min".into(),
            "forgetting" => "controller.switch.forgetting".into(),
            "p0" => "controller.switch.p0".into(),
            _ => "controller".into(),
        },
        ConfigError::DerivativeNeedsFilter { region } => {
            format!("controller.pid.region{}.kd", reg(region))
        }
        ConfigError::RegionCount { .. }
        | ConfigError::TooManyHalfSpaces { .. }
        | ConfigError::ZeroHalfSpace { .. }
        | ConfigError::StateIndex { .. } => "regions".into(),
        ConfigError::BumplessImpossible => "controller.pid".into(),
        ConfigError::Incompatible { .. } => "controller.switch.mrac_init".into(),
    }
}

//! Scenario errors: one line naming the file, the dotted key path and the reason, and the map
//! from the core's typed configuration errors to the key each one is about.

use nalgebra::{DMatrix, DVector};
use pwlctl_core::{ConfigError, Param};

use super::keys::SwitchKey;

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

/// A number for a message, short at any magnitude: Rust's shortest round-trip form between
/// `1e-4` and `1e15` (`0.01`, `40`, `0.35000000000000003`), scientific outside (`1e300`,
/// `2.5e-7`), and `inf`, `-inf`, `NaN` as such; never hundreds of digits.
pub fn num(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() || (1e-4..1e15).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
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
/// The key path a core configuration error is about. The `match` on [`Param`] is exhaustive:
/// a parameter the core adds and this map does not know fails to compile.
pub(crate) fn config_key(e: &ConfigError) -> String {
    let region = |name: &str| match e.region() {
        Some(i) => format!("{name}[{i}]"),
        None => name.to_owned(),
    };
    let pid = |k: &str| format!("{}.{k}", region("controller.pid.region"));
    let mrac = |k: &str| format!("{}.{k}", region("controller.mrac.region"));
    let switch = |k: SwitchKey| k.path();
    match e.param() {
        Param::Regions | Param::HalfSpace | Param::Threshold => "regions".into(),
        Param::RefA => format!("{}.a", region("reference_model.region")),
        Param::RefB => format!("{}.b", region("reference_model.region")),
        Param::Kp | Param::Ki if e.region().is_none() => "controller.pid".into(),
        Param::Kp => pid("kp"),
        Param::Ki => pid("ki"),
        Param::Kd => pid("kd"),
        Param::DerivativeFilter => "controller.pid.derivative_filter".into(),
        Param::UMin => "controller.pid.u_min".into(),
        Param::UMax => "controller.pid.u_max".into(),
        Param::TrackingTime => "controller.pid.tracking_time".into(),
        Param::P => mrac("p"),
        Param::GammaF => mrac("gamma_f"),
        Param::GammaK => mrac("gamma_k"),
        Param::F0 => mrac("f0"),
        Param::K0 => mrac("k0"),
        Param::FBounds | Param::KBounds => "controller.mrac.bounds".into(),
        Param::Sigma => "controller.mrac.sigma".into(),
        Param::DeadZone => "controller.mrac.dead_zone".into(),
        Param::Eps => switch(SwitchKey::Eps),
        Param::SingularGuard => switch(SwitchKey::SingularGuard),
        Param::EpsU => switch(SwitchKey::EpsU),
        Param::EpsRel => switch(SwitchKey::EpsRel),
        Param::UFloor => switch(SwitchKey::UFloor),
        Param::EpsId => switch(SwitchKey::EpsId),
        Param::Lambda => switch(SwitchKey::Lambda),
        Param::Gamma => switch(SwitchKey::Gamma),
        Param::BMin => switch(SwitchKey::BMin),
        Param::A0 => switch(SwitchKey::A0),
        Param::B0 => switch(SwitchKey::B0),
        Param::Forgetting => switch(SwitchKey::Forgetting),
        Param::P0 => switch(SwitchKey::P0),
        Param::PMax => switch(SwitchKey::PMax),
        Param::MracInit => switch(SwitchKey::MracInit),
        Param::TMin => switch(SwitchKey::TMin),
        Param::THold => switch(SwitchKey::THold),
        Param::TBlend => switch(SwitchKey::TBlend),
        Param::TMax => switch(SwitchKey::TMax),
        Param::Hysteresis => "regions.hysteresis".into(),
        Param::MracUMin => "controller.mrac.u_min".into(),
        Param::MracUMax => "controller.mrac.u_max".into(),
        Param::MracRateLimit => "controller.mrac.rate_limit".into(),
        Param::SwitchUMin => switch(SwitchKey::UMin),
        Param::SwitchUMax => switch(SwitchKey::UMax),
        Param::SwitchRateLimit => switch(SwitchKey::RateLimit),
    }
}

#[cfg(test)]
mod num_tests {
    use super::num;

    #[test]
    fn short_at_every_magnitude() {
        assert_eq!(num(1e300), "1e300");
        assert_eq!(num(-2.5e-7), "-2.5e-7");
        assert_eq!(num(0.01), "0.01");
        assert_eq!(num(40.0), "40");
        assert_eq!(num(0.0), "0");
        assert_eq!(num(f64::INFINITY), "inf");
        assert_eq!(num(1e15), "1e15");
        assert!(num(f64::MAX).len() < 30);
    }
}

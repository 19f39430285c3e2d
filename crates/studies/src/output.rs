//! What the JSON outputs share, for the CLI and the Python package alike: the `provenance`
//! object every JSON output carries ([`Provenance`]) and the run summary of `summary.json`
//! ([`run_summary`]).
//!
//! Conventions (`docs/scenario-format.md`, "Outputs"): `null` means "no value" only; a
//! step-response figure without a value has a `*_status` beside it saying why (`no_step`,
//! `not_reached`, `not_settled`, `not_computed`); a run that ended early says so in its
//! `status` object (`{"status": "diverged", "t": 1.23}`), and its metrics cover the samples it
//! has. Times are on the sample grid ([`pwlctl_sim::format::on_grid`]).

use serde::Serialize;
use serde_json::{Value, json};
use sha2::{Digest, Sha256};

use pwlctl_sim::chatter::ChatterReport;
use pwlctl_sim::format::{on_grid, status_json};
use pwlctl_sim::metrics::Metrics;
use pwlctl_sim::scenario::{ControllerKind, Scenario, SolverSettings};
use pwlctl_sim::solver::{Crossing, PlantEvent, RunStatus};

/// A file an output was computed from: its path as given and the SHA-256 of its bytes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct FileHash {
    /// The path as given on the command line (or to the Python call).
    pub path: String,
    /// SHA-256 of the file's bytes (lower-case hex), read when the provenance was taken;
    /// `null` when the file cannot be read (a scenario given as text).
    pub sha256: Option<String>,
}

impl FileHash {
    /// The hash of the file at `path` (`sha256` is `None` when it cannot be read).
    pub fn of(path: &str) -> Self {
        Self {
            path: path.to_string(),
            sha256: std::fs::read(path).ok().map(|b| sha256_hex(&b)),
        }
    }
}

/// SHA-256 of `bytes`, lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// One edit of a scenario file in a [`Provenance`]: the dotted key path and the value set there.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Override {
    /// The key path (`simulation.dt`, `controller.pid.region[0].kp`).
    pub path: String,
    /// The value set at `path`.
    pub value: Value,
}

impl Override {
    /// The edit `e`, its TOML value as JSON.
    pub fn of(e: &pwlctl_sim::scenario::Edit) -> Self {
        Self {
            path: e.path(),
            value: serde_json::to_value(e.value()).unwrap_or(Value::Null),
        }
    }
}

/// The solver of a scenario with its settings, as in the scenario file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SolverInfo {
    /// `joint_rk4`, `sampled` or `adaptive`.
    pub name: &'static str,
    /// `adaptive`: relative tolerance.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rtol: Option<f64>,
    /// `adaptive`: absolute tolerance.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub atol: Option<f64>,
    /// `adaptive`: the step budget.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<u64>,
    /// `sampled`: plant RK4 steps per sample.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub substeps: Option<usize>,
}

impl SolverInfo {
    /// The solver of `s`.
    pub fn of(s: &SolverSettings) -> Self {
        let mut info = Self {
            name: s.name(),
            rtol: None,
            atol: None,
            max_steps: None,
            substeps: None,
        };
        match *s {
            SolverSettings::JointRk4 => {}
            SolverSettings::Sampled { substeps, .. } => info.substeps = Some(substeps),
            SolverSettings::Adaptive {
                rtol,
                atol,
                max_steps,
                ..
            } => {
                info.rtol = Some(rtol);
                info.atol = Some(atol);
                info.max_steps = Some(max_steps);
            }
        }
        info
    }
}

/// Where an output comes from: enough to tell which program, input and settings made it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Provenance {
    /// The pwlctl version (`CARGO_PKG_VERSION` of the build).
    pub pwlctl_version: &'static str,
    /// The git commit of the build when it was built with `PWLCTL_GIT_COMMIT` set, else `null`.
    pub git_commit: Option<&'static str>,
    /// The scenario file (`null` for outputs of no single scenario: `reproduce`).
    pub scenario: Option<FileHash>,
    /// The edits applied to the scenario file before the run, in order (Python's
    /// `with_overrides`, the PIL tool's sampled variant, a robustness study's trim): the
    /// `scenario`'s hash is the file's before them. Left out when there are none.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub overrides: Vec<Override>,
    /// The study file of a sweep (`null` otherwise).
    pub study: Option<FileHash>,
    /// Scenarios built into the program (`reproduce`'s presets), hashed as built in.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub builtin: Vec<FileHash>,
    /// The scenario's solver (`null` without a scenario).
    pub solver: Option<SolverInfo>,
    /// The scenario's sample period (s).
    pub dt: Option<f64>,
    /// The scenario's horizon (s), on the sample grid.
    pub t_end: Option<f64>,
    /// The floating-point type of the simulation: `f64` (the `f32` controllers run only in
    /// processor-in-the-loop and firmware builds).
    pub precision: &'static str,
    /// The command line; for a call from Python, the call (the function, then its arguments
    /// as Python `repr`s: docs/python.md).
    pub command: Option<Vec<String>>,
}

impl Provenance {
    /// The provenance of an output computed from `sc` (the scenario file is read again and
    /// hashed), made by `command`.
    pub fn of(sc: &Scenario, command: Option<Vec<String>>) -> Self {
        let dt = sc.simulation.dt;
        Self {
            scenario: Some(FileHash::of(&sc.file)),
            overrides: sc.edits().iter().map(Override::of).collect(),
            solver: Some(SolverInfo::of(&sc.simulation.solver)),
            dt: Some(dt),
            t_end: Some(pwlctl_sim::format::grid_time(
                sc.simulation.steps as u64,
                dt,
            )),
            ..Self::bare(command)
        }
    }

    /// The provenance of an output of no single scenario.
    pub fn bare(command: Option<Vec<String>>) -> Self {
        Self {
            pwlctl_version: env!("CARGO_PKG_VERSION"),
            git_commit: option_env!("PWLCTL_GIT_COMMIT"),
            scenario: None,
            overrides: Vec::new(),
            study: None,
            builtin: Vec::new(),
            solver: None,
            dt: None,
            t_end: None,
            precision: "f64",
            command,
        }
    }

    /// With a scenario built into the program: `text` under the name `path`.
    #[must_use]
    pub fn with_builtin(mut self, path: &str, text: &str) -> Self {
        self.builtin.push(FileHash {
            path: path.to_string(),
            sha256: Some(sha256_hex(text.as_bytes())),
        });
        self
    }

    /// With the study file `path`.
    #[must_use]
    pub fn with_study(mut self, path: &str) -> Self {
        self.study = Some(FileHash::of(path));
        self
    }

    /// This process's command line (what the CLI records).
    pub fn command_line() -> Option<Vec<String>> {
        Some(std::env::args().collect())
    }

    /// `doc` (a JSON object) with this provenance under the key `provenance`; any other JSON
    /// value is wrapped as `{"provenance": ..., "value": doc}`.
    pub fn attach(&self, doc: Value) -> Value {
        let p = serde_json::to_value(self).unwrap_or(Value::Null);
        match doc {
            Value::Object(mut m) => {
                m.insert("provenance".into(), p);
                Value::Object(m)
            }
            other => json!({ "provenance": p, "value": other }),
        }
    }
}

/// The parts of a run that `summary.json` reports besides its metrics.
#[derive(Debug, Clone, Copy)]
pub struct RunFacts<'a> {
    /// The controller.
    pub kind: ControllerKind,
    /// How the run ended.
    pub status: &'a RunStatus,
    /// Samples recorded.
    pub samples: usize,
    /// Hand-overs `(t, region)`.
    pub handovers: &'a [(f64, usize)],
    /// Located plant region crossings.
    pub crossings: &'a [Crossing],
    /// Located plant events.
    pub events: &'a [PlantEvent],
    /// Which samples the step-response figures use (`every sample`, `every 20th sample`).
    pub step_metrics_from: &'a str,
    /// Region changes and chattering episodes.
    pub chatter: &'a ChatterReport,
    /// What the scenario allows but a user almost surely did not mean (`Scenario::run_warnings`).
    pub warnings: &'a [String],
}

/// The `summary.json` of a run of `sc`: scenario, controller, status, hand-overs, crossings,
/// events, the metrics of every window, and the provenance; every time on the sample grid.
pub fn run_summary(
    sc: &Scenario,
    f: &RunFacts<'_>,
    windows: &[Metrics],
    prov: &Provenance,
) -> Value {
    let dt = sc.simulation.dt;
    let windows: Vec<Metrics> = windows.iter().map(|m| m.clone().on_grid(dt)).collect();
    let crossings: Vec<Value> = f
        .crossings
        .iter()
        .map(|c| json!({"t": on_grid(c.t, dt), "from": c.from, "to": c.to}))
        .collect();
    let events: Vec<Value> = f
        .events
        .iter()
        .map(|e| json!({"t": on_grid(e.t, dt), "kind": e.kind}))
        .collect();
    json!({
        "scenario": sc.file,
        "name": sc.name,
        "controller": f.kind.as_str(),
        "status": status_json(f.status, dt),
        "samples": f.samples,
        "handovers": f.handovers.iter()
            .map(|(t, r)| json!({"t": on_grid(*t, dt), "region": r})).collect::<Vec<_>>(),
        "crossings": crossings,
        "events": events,
        "chattering": f.chatter,
        "warnings": f.warnings,
        "step_metrics_from": f.step_metrics_from,
        "metrics": windows,
        "provenance": prov,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn sha256_of_known_inputs() {
        // FIPS 180-2, appendix B.1 (the message "abc"), and the empty message.
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_eq!(
            sha256_hex(b""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
    }

    #[test]
    fn attach_adds_the_key() {
        let p = Provenance::bare(None);
        let v = p.attach(json!({"a": 1}));
        assert_eq!(v["a"], 1);
        assert_eq!(v["provenance"]["pwlctl_version"], env!("CARGO_PKG_VERSION"));
        assert_eq!(v["provenance"]["precision"], "f64");
        assert!(v["provenance"]["command"].is_null());
        let v = p.attach(json!([1, 2]));
        assert_eq!(v["value"][1], 2);
    }
}

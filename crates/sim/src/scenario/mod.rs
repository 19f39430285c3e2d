//! Scenario files: the front end of the workbench. The format is documented in
//! `docs/scenario-format.md`.
//!
//! Three layers, each depending only on the one before it:
//!
//! * [`file`](mod@file): the file as written (serde types, unknown keys rejected) and the TOML parser;
//! * `resolve`: turns a file into a [`Scenario`]: every value validated (dimensions, finite and
//!   physical values, kind-dependent keys) and defaulted **once**, into typed settings: the
//!   plant, the partition, the reference model, the controller settings (the switch's already as
//!   the core's [`SwitchSpec`]), the signal, the solver and the windows;
//! * [`crate::build`] (outside this module) turns a `Scenario` into plants and controllers, once
//!   per run; the core's own validation (`try_new`: Hurwitz reference models, positive definite
//!   `P`, ...) happens there, and its typed errors are mapped back to key paths
//!   (`error::config_key`).
//!
//! Nothing outside this module reads the file types. Overrides (`compare` variants, studies) are
//! applied to the file and go through the same resolution ([`Scenario::with_overrides`]).
//! Every error names the file, the key path and the reason on one line ([`ScenarioError`]).

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector};
use pwlctl_core::block::Method;
use pwlctl_core::mrac::ParamSharing;
use pwlctl_core::pid::{AntiWindup, IntegratorPolicy};
use pwlctl_core::refmodel::RefRegionSource;
use pwlctl_core::switch::SwitchSpec;

use crate::metrics::Window;
use crate::plant::{PlantModel, PwlPlant};
use crate::signal::Signal;

pub(crate) mod error;
pub mod file;
pub mod keys;
mod overrides;
mod resolve;
mod warnings;

pub use error::{ScenarioError, num};
pub use file::ControllerKind;
pub use keys::SwitchKey;
pub use pwlctl_core::switch::{CriterionKind, EstimatorKind};
pub use resolve::check_name;

/// The most states the runner dispatches to (`n = 1..=MAX_STATES`).
pub const MAX_STATES: usize = 8;
/// The most regions.
pub const MAX_REGIONS: usize = 8;
/// The most half-spaces per region.
pub const MAX_HALFSPACES: usize = 8;

/// One change to a scenario's file (see [`Scenario::edited`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Edit {
    /// Set the value at a dotted key path (`controller.pid.region[0].kp`), creating tables on
    /// the way.
    Set(String, toml::Value),
    /// Change the switch's criterion: the keys of the old criterion and the stage settings whose
    /// defaults depend on the criterion are dropped (nothing changes when it already is this one).
    Criterion(CriterionKind),
    /// Set the identifier's estimator, dropping the other estimator's keys.
    Estimator(EstimatorKind),
}

impl Edit {
    /// The key path this edit sets (`controller.switch.criterion` for a criterion change).
    pub fn path(&self) -> String {
        match self {
            Self::Set(path, _) => path.clone(),
            Self::Criterion(_) => format!("controller.switch.{}", SwitchKey::Criterion.name()),
            Self::Estimator(_) => format!("controller.switch.{}", SwitchKey::Estimator.name()),
        }
    }

    /// The value this edit sets, as TOML.
    pub fn value(&self) -> toml::Value {
        match self {
            Self::Set(_, v) => v.clone(),
            Self::Criterion(c) => toml::Value::String(c.as_str().into()),
            Self::Estimator(e) => toml::Value::String(e.as_str().into()),
        }
    }
}

/// A validated, resolved scenario: typed settings, every default applied.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Where it came from (`<string>` when parsed from text).
    pub file: String,
    /// Its name.
    pub name: String,
    /// Free text from the file.
    pub description: Option<String>,
    /// The folder relative paths in the file (a CSV reference) are resolved against.
    pub dir: Option<PathBuf>,
    /// Number of states.
    pub n: usize,
    /// Number of regions.
    pub l: usize,
    /// The plant: piecewise-linear matrices, or the nonlinear subsea actuator.
    pub plant: PlantModel,
    /// Half-spaces per region: `(row, rhs)` meaning `row . x <= rhs`.
    pub regions: Vec<Vec<(Vec<f64>, f64)>>,
    /// The reference model.
    pub reference_model: RefModelSettings,
    /// The controllers.
    pub controller: ControllerSettings,
    /// The reference signal.
    pub signal: Signal,
    /// Solver, step and horizon.
    pub simulation: SimulationSettings,
    /// Metric windows (the first is always `all`).
    pub windows: Vec<Window>,
    /// Simulated faults (`[faults]`; sampled solver only).
    pub faults: Option<crate::faults::FaultSettings>,
    /// Names and units of the states and the input (`[names]`; empty when not given).
    pub names: Names,
    /// The hysteresis band of the controller's region selection (`regions.hysteresis`, 0:
    /// none); the plant's own region law has none.
    pub hysteresis: f64,
    /// Chattering detection (`simulation.chatter_window`, `chatter_changes`, `max_crossings`).
    pub chatter: crate::chatter::ChatterSettings,
    /// The file as written, kept only to apply overrides to it.
    source: file::ScenarioFile,
    /// The edits applied to the file since it was read, in order ([`Self::edits`]).
    edits: Vec<Edit>,
}

/// `[names]`: names and units of the states and the input, checked against the state
/// dimension. Empty vectors and `None` mean "not given".
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Names {
    /// Name per state: empty or `n` entries.
    pub states: Vec<String>,
    /// Unit per state: empty or `n` entries.
    pub units: Vec<String>,
    /// Name of the input.
    pub input: Option<String>,
    /// Unit of the input.
    pub input_unit: Option<String>,
}

/// The reference model `x_m' = A_mj x_m + b_mj r`.
#[derive(Debug, Clone, PartialEq)]
pub struct RefModelSettings {
    /// `A_mi` per region.
    pub a: Vec<DMatrix<f64>>,
    /// `b_mi` per region.
    pub b: Vec<DVector<f64>>,
    /// Which state picks the reference model's region.
    pub source: RefRegionSource,
}

/// The controller sections.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerSettings {
    /// The controller the file runs.
    pub kind: ControllerKind,
    /// `[controller.pid]`, if present.
    pub pid: Option<PidSettings>,
    /// `[controller.mrac]`, if present.
    pub mrac: Option<MracSettings>,
    /// `[controller.switch]` resolved to the core's settings (the paper's test when absent),
    /// already validated on its own.
    pub switch: SwitchSpec<f64>,
    /// Whether the file has a `[controller.switch]` section.
    pub switch_given: bool,
    /// `[controller.open_loop]`, if present.
    pub open_loop: Option<OpenLoopSettings>,
}

/// `[controller.open_loop]`, resolved: the plant's input is `base + command(t)` at each sample
/// (volts for the subsea actuator), held over the interval.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenLoopSettings {
    /// The constant added to the command (0, or the equilibrium command of the start position).
    pub base: f64,
    /// The command signal.
    pub command: Signal,
}

/// Row gains of one region (each of length `n`).
#[derive(Debug, Clone, PartialEq)]
pub struct PidRegionSettings {
    /// Proportional row gain.
    pub kp: Vec<f64>,
    /// Integral row gain.
    pub ki: Vec<f64>,
    /// Derivative row gain (zero when not given).
    pub kd: Vec<f64>,
}

/// `[controller.pid]`, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct PidSettings {
    /// Gains per region.
    pub region: Vec<PidRegionSettings>,
    /// Derivative filter coefficient N (1/s); `inf` = no derivative term.
    pub derivative_filter: f64,
    /// Lower output limit.
    pub u_min: f64,
    /// Upper output limit.
    pub u_max: f64,
    /// Anti-windup scheme.
    pub anti_windup: AntiWindup<f64>,
    /// Integrator policy on region change.
    pub integrator: IntegratorPolicy,
}

/// One region of `[controller.mrac]`, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct MracRegionSettings {
    /// `P_mi` (n x n).
    pub p: DMatrix<f64>,
    /// `R_i1`.
    pub gamma_f: f64,
    /// `R_i2`.
    pub gamma_k: f64,
    /// Initial `F_i` (length n).
    pub f0: Vec<f64>,
    /// Initial `K_i`.
    pub k0: f64,
}

/// `[controller.mrac]`, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct MracSettings {
    /// Per region.
    pub region: Vec<MracRegionSettings>,
    /// Box bounds `[lo, hi]` for every entry of F and K, if any.
    pub bounds: Option<[f64; 2]>,
    /// Sigma-modification leakage (1/s).
    pub sigma: f64,
    /// Dead zone on `||e||`.
    pub dead_zone: f64,
    /// Parameter sets per region or shared.
    pub sharing: ParamSharing,
    /// The MRAC controller's command limits (validated when the controller is built).
    pub limits: pwlctl_core::limits::CommandLimits<f64>,
}

/// The solver and its settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SolverSettings {
    /// Joint fixed-step RK4 (the paper).
    JointRk4,
    /// Sampled-data controller with zero-order hold.
    Sampled {
        /// The controller's discretisation.
        method: Method,
        /// `method = "rk4_euler_pid"`: the PID's integrator by forward Euler on the sampled
        /// error (its reference model by RK4, `method` is then `Rk4`).
        euler_pid_integrator: bool,
        /// Plant RK4 steps per sample.
        substeps: usize,
    },
    /// Adaptive Dormand-Prince with located plant-region crossings.
    Adaptive {
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance.
        atol: f64,
        /// Which region changes are located.
        switching: crate::solver::Switching,
        /// The step budget of a run.
        max_steps: u64,
    },
}

impl SolverSettings {
    /// The name used in files.
    pub fn name(&self) -> &'static str {
        match self {
            Self::JointRk4 => "joint_rk4",
            Self::Sampled { .. } => "sampled",
            Self::Adaptive { .. } => "adaptive",
        }
    }
}

/// `[simulation]`, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulationSettings {
    /// The solver.
    pub solver: SolverSettings,
    /// Sample period (s).
    pub dt: f64,
    /// Number of samples after `t = 0` (the trace has `steps + 1` rows).
    pub steps: usize,
    /// Initial plant state (length n).
    pub x0: Vec<f64>,
}

impl SimulationSettings {
    /// The horizon `steps dt` (s).
    pub fn t_end(&self) -> f64 {
        self.steps as f64 * self.dt
    }
}

impl Scenario {
    /// Reads, parses and resolves a scenario file.
    ///
    /// # Errors
    /// A [`ScenarioError`] for an unreadable file or any problem [`Self::from_text`] reports.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let file = path.display().to_string();
        let text =
            crate::input::read_text_bare(path, crate::input::MAX_TEXT_BYTES).map_err(|e| {
                ScenarioError {
                    file: file.clone(),
                    key: "-".into(),
                    reason: format!("cannot read the file: {e}"),
                }
            })?;
        let raw = file::parse_file(&text, &file)?;
        let stem = path
            .file_stem()
            .map_or_else(|| "scenario".into(), |s| s.to_string_lossy().into_owned());
        resolve::resolve(raw, &file, &stem, path.parent())
    }

    /// Parses and resolves scenario text (`base` resolves a CSV reference's relative path).
    ///
    /// # Errors
    /// A [`ScenarioError`] naming the key path.
    pub fn from_text(text: &str, file: &str, base: Option<&Path>) -> Result<Self, ScenarioError> {
        let raw = file::parse_file(text, file)?;
        resolve::resolve(raw, file, "scenario", base)
    }

    /// The same scenario with `edits` applied in order to its file, resolved again (once).
    ///
    /// # Errors
    /// A [`ScenarioError`] for a path that does not fit the file, and every error the resolution
    /// reports for the new values.
    pub fn edited(&self, edits: &[Edit]) -> Result<Self, ScenarioError> {
        let mut doc =
            toml::Value::try_from(&self.source).map_err(|e| self.error("-", e.to_string()))?;
        for e in edits {
            match e {
                Edit::Set(path, v) => overrides::set_path(&mut doc, path, v.clone())
                    .map_err(|e| self.error(path.clone(), e))?,
                Edit::Criterion(c) => overrides::set_criterion(&mut doc, *c),
                Edit::Estimator(est) => overrides::set_estimator(&mut doc, *est),
            }
        }
        let mut out = self.reresolve(doc)?;
        out.edits = self.edits.clone();
        out.edits.extend_from_slice(edits);
        Ok(out)
    }

    /// The edits applied to the scenario's file since it was read ([`Self::edited`],
    /// [`Self::with_overrides`]), in order: empty for a scenario as its file gives it. An
    /// output's provenance lists them beside the file's hash, which is the hash of the file
    /// before them.
    pub fn edits(&self) -> &[Edit] {
        &self.edits
    }

    /// This scenario recording `edits` as applied to its file, for a scenario rebuilt from the
    /// text [`Self::to_toml`] wrote for one with those edits (its file with them already
    /// applied): a copy sent to another process (Python's pickling) keeps naming them in its
    /// provenance. Nothing is applied.
    #[must_use]
    pub fn recording_edits(mut self, edits: Vec<Edit>) -> Self {
        self.edits = edits;
        self
    }

    /// The same scenario with `overrides` applied to its file, each `(dotted key path, TOML
    /// value)` (`controller.pid.region[0].kp`, `simulation.dt`), resolved again.
    ///
    /// # Errors
    /// As [`Self::edited`].
    pub fn with_overrides(
        &self,
        overrides: &[(String, toml::Value)],
    ) -> Result<Self, ScenarioError> {
        let edits: Vec<Edit> = overrides
            .iter()
            .map(|(p, v)| Edit::Set(p.clone(), v.clone()))
            .collect();
        self.edited(&edits)
    }

    /// The scenario's file as written, with every override applied, as TOML text (what
    /// [`Self::from_text`] reads back into the same scenario).
    ///
    /// # Errors
    /// A [`ScenarioError`] if the file cannot be written as TOML.
    pub fn to_toml(&self) -> Result<String, ScenarioError> {
        toml::to_string(&self.source).map_err(|e| self.error("-", e.to_string()))
    }

    fn reresolve(&self, doc: toml::Value) -> Result<Self, ScenarioError> {
        let raw: file::ScenarioFile = doc
            .try_into()
            .map_err(|e: toml::de::Error| self.error("-", e.message().to_string()))?;
        let stem = self.name.clone();
        resolve::resolve(raw, &self.file, &stem, self.dir.as_deref())
    }

    /// The value at a dotted key path (`plant.parameters.k`, `plant.region[0].a[1][0]`) in the
    /// file as written (after any edits), or `None` when the file does not give it.
    pub fn value_at(&self, path: &str) -> Option<toml::Value> {
        walk(toml::Value::try_from(&self.source).ok()?, path)
    }

    /// The value the scenario resolves at a dotted key path: [`Self::value_at`], or, for a
    /// physical parameter `plant.parameters.NAME` of a `hydraulic` or `subsea_actuator` plant
    /// that the file leaves out, the default the plant takes for it (Table 2 or Table P:
    /// `plant.parameters.beta` is `1e9` for the subsea actuator). `None` when neither gives one.
    pub fn resolved_value_at(&self, path: &str) -> Option<toml::Value> {
        if let Some(v) = self.value_at(path) {
            return Some(v);
        }
        let rest = path.strip_prefix("plant.parameters.")?;
        let given = toml::Value::Table(self.source.plant.parameters.clone().unwrap_or_default());
        let all = match self.source.plant.kind {
            file::PlantKind::SubseaActuator => {
                let p: pwlctl_actuator::Parameters = given.try_into().ok()?;
                toml::Value::try_from(p).ok()?
            }
            file::PlantKind::Hydraulic => {
                let p: crate::plant::Hydraulic = given.try_into().ok()?;
                toml::Value::try_from(p).ok()?
            }
            file::PlantKind::Matrices => return None,
        };
        walk(all, rest)
    }

    /// Whether the sections `kind` needs are present.
    pub fn has(&self, kind: ControllerKind) -> bool {
        let c = &self.controller;
        match kind {
            ControllerKind::Pid => c.pid.is_some(),
            ControllerKind::Mrac => c.mrac.is_some(),
            ControllerKind::Switch => c.pid.is_some() && c.mrac.is_some(),
            ControllerKind::OpenLoop => c.open_loop.is_some(),
        }
    }

    /// An error naming the missing section when `kind` cannot run on this scenario.
    ///
    /// # Errors
    /// A [`ScenarioError`] naming `controller.pid` or `controller.mrac`.
    pub fn require(&self, kind: ControllerKind) -> Result<(), ScenarioError> {
        let c = &self.controller;
        let missing = match kind {
            ControllerKind::Pid | ControllerKind::Switch if c.pid.is_none() => {
                Some("controller.pid")
            }
            ControllerKind::Mrac | ControllerKind::Switch if c.mrac.is_none() => {
                Some("controller.mrac")
            }
            ControllerKind::OpenLoop if c.open_loop.is_none() => Some("controller.open_loop"),
            _ => None,
        };
        match missing {
            Some(key) => Err(self.error(
                key,
                format!(
                    "missing section: the `{}` controller needs it",
                    kind.as_str()
                ),
            )),
            None => Ok(()),
        }
    }

    /// Builds every controller whose sections are present, as a run would (the core's checks:
    /// Hurwitz reference models, positive definite `P`, gains, ...), so that a mistake in a
    /// section the run does not use is still reported.
    ///
    /// # Errors
    /// The first [`ScenarioError`] found.
    pub fn check(&self) -> Result<(), ScenarioError> {
        for kind in ControllerKind::ALL {
            if self.has(kind) {
                crate::build::validate(self, kind)?;
            }
        }
        crate::runner::check_solver(self)
    }

    /// The piecewise-linear plant, or an error naming `plant.kind` for the subsea actuator
    /// (`what` says what needed the matrices, e.g. "analyze").
    ///
    /// # Errors
    /// A [`ScenarioError`] when the plant is not piecewise linear.
    pub fn pwl(&self, what: &str) -> Result<&PwlPlant, ScenarioError> {
        match &self.plant {
            PlantModel::Pwl(p) => Ok(p),
            PlantModel::Actuator(_) => Err(self.error(
                "plant.kind",
                format!(
                    "{what} needs a piecewise-linear plant; `subsea_actuator` is nonlinear \
                     (use `pwlctl linearize` to derive its PWL model)"
                ),
            )),
        }
    }

    /// A [`ScenarioError`] for this scenario's file.
    pub fn error(&self, key: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
        ScenarioError {
            file: self.file.clone(),
            key: key.into(),
            reason: reason.into(),
        }
    }
}

/// The value at a dotted key path with indices (`a.b[0].c`) inside `cur`.
fn walk(mut cur: toml::Value, path: &str) -> Option<toml::Value> {
    for part in path.split('.') {
        let mut it = part.split('[');
        cur = cur.get(it.next()?)?.clone();
        for idx in it {
            cur = cur
                .get(idx.strip_suffix(']')?.parse::<usize>().ok()?)?
                .clone();
        }
    }
    Some(cur)
}

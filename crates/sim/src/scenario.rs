//! TOML scenario files: plant, regions, reference model, controllers, reference signal, solver,
//! horizon and metric windows. The format is documented in `docs/scenario-format.md`.
//!
//! Loading has two layers. [`ScenarioFile`] is the file as written (serde, unknown keys
//! rejected, defaults filled in); [`Scenario::from_file`] validates it (dimensions, finite and
//! physical values, the controller settings through the core's own `try_new`) and resolves it
//! into matrices. Every error names the file, the key path and the reason on one line
//! ([`ScenarioError`]).

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::metrics::Window;
use crate::plant::{Hydraulic, PwlPlant, Reading};
use crate::signal::{AtBreak, Signal};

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

fn inf() -> f64 {
    f64::INFINITY
}
fn neg_inf() -> f64 {
    f64::NEG_INFINITY
}
fn one() -> f64 {
    1.0
}

/// The file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Short name (defaults to the file stem).
    #[serde(default)]
    pub name: Option<String>,
    /// Free text.
    #[serde(default)]
    pub description: Option<String>,
    /// The plant.
    pub plant: PlantSection,
    /// The state-space partition shared by plant and controllers.
    pub regions: RegionsSection,
    /// The piecewise-linear reference model.
    pub reference_model: RefModelSection,
    /// The controllers.
    pub controller: ControllerSection,
    /// The reference signal `r(t)`.
    pub reference: ReferenceSection,
    /// Solver and horizon.
    pub simulation: SimulationSection,
    /// Metric windows.
    #[serde(default)]
    pub metrics: MetricsSection,
}

/// Plant kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlantKind {
    /// The paper's electro-hydraulic actuator from its physical parameters (`reading`,
    /// optional `[plant.parameters]`).
    Hydraulic,
    /// Matrices per region (`[[plant.region]]`).
    Matrices,
}

/// `[plant]`. Which keys apply depends on `kind` (checked by [`Scenario::from_file`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    /// The kind of plant.
    pub kind: PlantKind,
    /// `hydraulic`: how eqs. (43)-(45) are read.
    #[serde(default)]
    pub reading: Option<Reading>,
    /// `hydraulic`: Table 2 parameters (each defaults to the paper's value).
    #[serde(default)]
    pub parameters: Option<Hydraulic>,
    /// `matrices`: `[[plant.region]]` with `a`, `b`, optional `c`.
    #[serde(default)]
    pub region: Option<Vec<PlantRegion>>,
}

/// `[[plant.region]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantRegion {
    /// `A_i`, rows.
    pub a: Vec<Vec<f64>>,
    /// `b_i`.
    pub b: Vec<f64>,
    /// Affine offset `c_i` (default zero).
    #[serde(default)]
    pub c: Option<Vec<f64>>,
}

/// Partition kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RegionsKind {
    /// One region: a linear plant.
    Single,
    /// Two regions split on one state: region 1 `x_state <= value`, region 2 above.
    Threshold,
    /// Polyhedra `H x <= h` (`[[regions.region]]`), first match wins.
    Polyhedra,
}

/// `[regions]`. Which keys apply depends on `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionsSection {
    /// The kind of partition.
    pub kind: RegionsKind,
    /// `threshold`: state index, from 1.
    #[serde(default)]
    pub state: Option<usize>,
    /// `threshold`: the threshold (state units).
    #[serde(default)]
    pub value: Option<f64>,
    /// `polyhedra`: the regions.
    #[serde(default)]
    pub region: Option<Vec<PolyRegion>>,
}

/// `[[regions.region]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolyRegion {
    /// Half-spaces `row . x <= rhs`; empty for the whole space.
    #[serde(default)]
    pub halfspace: Vec<HalfSpaceSpec>,
}

/// One half-space `row . x <= rhs`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HalfSpaceSpec {
    /// The row `H_k`.
    pub row: Vec<f64>,
    /// The bound `h_k`.
    pub rhs: f64,
}

/// Which state picks the reference model's region.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RefSource {
    /// `x_m` (the presets).
    #[default]
    Reference,
    /// The plant state `x`.
    Plant,
}

/// `[reference_model]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefModelSection {
    /// Region source.
    #[serde(default)]
    pub source: RefSource,
    /// `[[reference_model.region]]`.
    pub region: Vec<RefModelRegion>,
}

/// `[[reference_model.region]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefModelRegion {
    /// `A_mi`, rows.
    pub a: Vec<Vec<f64>>,
    /// `b_mi`.
    pub b: Vec<f64>,
}

/// Which controller runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// PID only.
    Pid,
    /// MRAC only.
    Mrac,
    /// The PID/MRAC switch controller.
    #[default]
    Switch,
}

impl ControllerKind {
    /// `pid`, `mrac` or `switch`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Pid => "pid",
            Self::Mrac => "mrac",
            Self::Switch => "switch",
        }
    }
}

impl std::str::FromStr for ControllerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "pid" => Ok(Self::Pid),
            "mrac" => Ok(Self::Mrac),
            "switch" => Ok(Self::Switch),
            _ => Err(format!("unknown controller `{s}` (pid, mrac or switch)")),
        }
    }
}

/// `[controller]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    /// The controller that runs (default `switch`).
    #[serde(default)]
    pub kind: ControllerKind,
    /// `[controller.pid]` (needed by `pid` and `switch`).
    #[serde(default)]
    pub pid: Option<PidSection>,
    /// `[controller.mrac]` (needed by `mrac` and `switch`).
    #[serde(default)]
    pub mrac: Option<MracSection>,
    /// `[controller.switch]` (used by `switch`; defaults to the paper's test).
    #[serde(default)]
    pub switch: Option<SwitchSection>,
}

/// Integrator policy names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntegratorName {
    /// One integrator, never reset (the paper).
    #[default]
    Shared,
    /// One per region.
    PerRegion,
    /// Reset on region entry.
    Reset,
}

/// Anti-windup names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AntiWindupName {
    /// None.
    None,
    /// Conditional integration.
    #[default]
    Clamping,
    /// Back-calculation (needs `tracking_time`).
    BackCalculation,
}

/// `[controller.pid]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidSection {
    /// Integrator policy on region change.
    #[serde(default)]
    pub integrator: IntegratorName,
    /// Anti-windup scheme.
    #[serde(default)]
    pub anti_windup: AntiWindupName,
    /// Back-calculation tracking time (s).
    #[serde(default)]
    pub tracking_time: Option<f64>,
    /// Lower output limit.
    #[serde(default = "neg_inf")]
    pub u_min: f64,
    /// Upper output limit.
    #[serde(default = "inf")]
    pub u_max: f64,
    /// Derivative filter coefficient N (1/s); `inf` = no derivative term.
    #[serde(default = "inf")]
    pub derivative_filter: f64,
    /// `[[controller.pid.region]]`.
    pub region: Vec<PidRegion>,
}

/// `[[controller.pid.region]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidRegion {
    /// Proportional row gain.
    pub kp: Vec<f64>,
    /// Integral row gain.
    pub ki: Vec<f64>,
    /// Derivative row gain (default zero).
    #[serde(default)]
    pub kd: Option<Vec<f64>>,
}

/// Parameter sharing names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SharingName {
    /// One set per region.
    #[default]
    PerRegion,
    /// One shared set.
    Shared,
}

/// `[controller.mrac]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MracSection {
    /// Parameter sets per region or shared.
    #[serde(default)]
    pub sharing: SharingName,
    /// Box bounds `[lo, hi]` for every entry of F and K (default none).
    #[serde(default)]
    pub bounds: Option<[f64; 2]>,
    /// Sigma-modification leakage (1/s).
    #[serde(default)]
    pub sigma: f64,
    /// Dead zone on `||e||` (state units).
    #[serde(default)]
    pub dead_zone: f64,
    /// `[[controller.mrac.region]]`.
    pub region: Vec<MracRegion>,
}

/// `[[controller.mrac.region]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MracRegion {
    /// `P_mi`, rows.
    pub p: Vec<Vec<f64>>,
    /// `R_i1` (default 1).
    #[serde(default = "one")]
    pub gamma_f: f64,
    /// `R_i2` (default 1).
    #[serde(default = "one")]
    pub gamma_k: f64,
    /// Initial `F_i` (default zero).
    #[serde(default)]
    pub f0: Option<Vec<f64>>,
    /// Initial `K_i` (default 0).
    #[serde(default)]
    pub k0: f64,
}

/// Criterion names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CriterionName {
    /// Eq. (16).
    #[default]
    Paper,
    /// Residual of the MRAC law against the PID.
    Residual,
    /// Series-parallel identifier, certainty-equivalence gains at the hand-over.
    Identifier,
}

impl CriterionName {
    /// Every criterion.
    pub const ALL: [Self; 3] = [Self::Paper, Self::Residual, Self::Identifier];

    /// The name used in files.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Residual => "residual",
            Self::Identifier => "identifier",
        }
    }

    /// The `[controller.switch]` keys that belong to this criterion (with `estimator`, for the
    /// identifier, the keys of that estimator; `None`: of either).
    pub fn keys(self, estimator: Option<EstimatorName>) -> &'static [&'static str] {
        match (self, estimator) {
            (Self::Paper, _) => &["eps", "pinv_zero", "singular_guard"],
            (Self::Residual, _) => &["eps_u", "eps_rel", "u_floor"],
            (Self::Identifier, Some(EstimatorName::Gradient)) => &[
                "eps_id",
                "lambda",
                "gamma",
                "b_min",
                "a0",
                "b0",
                "estimator",
            ],
            (Self::Identifier, Some(EstimatorName::Rls)) => &[
                "eps_id",
                "lambda",
                "b_min",
                "a0",
                "b0",
                "estimator",
                "forgetting",
                "p0",
                "p_max",
            ],
            (Self::Identifier, None) => &[
                "eps_id",
                "lambda",
                "gamma",
                "b_min",
                "a0",
                "b0",
                "estimator",
                "forgetting",
                "p0",
                "p_max",
            ],
        }
    }
}

/// The `[controller.switch]` keys common to every criterion.
pub const SWITCH_COMMON_KEYS: &[&str] = &[
    "criterion",
    "latch",
    "mrac_init",
    "adapt_in_pid",
    "t_min",
    "t_hold",
    "t_blend",
    "t_max",
];

/// Identifier estimator names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorName {
    /// Normalised gradient law (SWITCHING.md).
    #[default]
    Gradient,
    /// Recursive least squares with forgetting and a covariance bound.
    Rls,
}

/// Latch names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LatchName {
    /// Once MRAC, always MRAC.
    #[default]
    Latched,
    /// PID again on each region entry.
    RestartOnEntry,
}

/// MRAC initialisation names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MracInitName {
    /// From the PID stage's learnt parameters.
    #[default]
    Continue,
    /// From zero.
    Zero,
    /// Certainty-equivalence gains from the identifier.
    CertaintyEquivalence,
}

/// `[controller.switch]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwitchSection {
    /// The hand-over test.
    #[serde(default)]
    pub criterion: CriterionName,
    /// Paper: threshold on `||x_hat - x||` (state units).
    #[serde(default)]
    pub eps: Option<f64>,
    /// Paper: `x_hat = 0` when `F = 0`.
    #[serde(default)]
    pub pinv_zero: Option<bool>,
    /// Paper: skip the test when `0 < F F^T <= singular_guard`.
    #[serde(default)]
    pub singular_guard: Option<f64>,
    /// Residual: absolute threshold (input units); absent = relative form.
    #[serde(default)]
    pub eps_u: Option<f64>,
    /// Residual: relative threshold.
    #[serde(default)]
    pub eps_rel: Option<f64>,
    /// Residual: floor of the relative scale (input units).
    #[serde(default)]
    pub u_floor: Option<f64>,
    /// Identifier: threshold on the normalised prediction error.
    #[serde(default)]
    pub eps_id: Option<f64>,
    /// Identifier: predictor pole (1/s).
    #[serde(default)]
    pub lambda: Option<f64>,
    /// Identifier: adaptation gain.
    #[serde(default)]
    pub gamma: Option<f64>,
    /// Identifier: lower bound of the input-gain estimate.
    #[serde(default)]
    pub b_min: Option<f64>,
    /// Identifier: initial row estimate (every entry).
    #[serde(default)]
    pub a0: Option<f64>,
    /// Identifier: initial input-gain estimate.
    #[serde(default)]
    pub b0: Option<f64>,
    /// Identifier: `gradient` (default) or `rls`.
    #[serde(default)]
    pub estimator: Option<EstimatorName>,
    /// Identifier, `rls`: forgetting rate (1/s).
    #[serde(default)]
    pub forgetting: Option<f64>,
    /// Identifier, `rls`: initial covariance.
    #[serde(default)]
    pub p0: Option<f64>,
    /// Identifier, `rls`: bound on the covariance's trace.
    #[serde(default)]
    pub p_max: Option<f64>,
    /// Stage latching.
    #[serde(default)]
    pub latch: LatchName,
    /// MRAC parameters at the hand-over (default: `continue`, or `certainty_equivalence`
    /// with the identifier).
    #[serde(default)]
    pub mrac_init: Option<MracInitName>,
    /// Laws (11) during the PID stage (default: true, or false with the identifier).
    #[serde(default)]
    pub adapt_in_pid: Option<bool>,
    /// Minimum time in the region before a pass (s).
    #[serde(default)]
    pub t_min: Option<f64>,
    /// Hold time (s).
    #[serde(default)]
    pub t_hold: Option<f64>,
    /// Blend time (s).
    #[serde(default)]
    pub t_blend: Option<f64>,
    /// Time-out (s), default none.
    #[serde(default)]
    pub t_max: Option<f64>,
}

/// Reference signal kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceKind {
    /// `r = value`.
    Constant,
    /// `before` until `time`, `after` from then (`at_break` at exactly `time`).
    Step,
    /// Piecewise constant: `times`, `values` (one more), `at_break`.
    Piecewise,
    /// Square wave: `amplitude`, `period`, `offset`.
    Square,
    /// Sine: `amplitude`, `frequency` (Hz), `phase` (rad), `offset`.
    Sine,
    /// Ramp: `slope`, `start`, `offset`.
    Ramp,
    /// Samples from a CSV file (`path`, columns `t` and `r`, linear interpolation).
    Csv,
}

/// `[reference]`. Which keys apply depends on `kind` (see [`ReferenceKind`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSection {
    /// The kind of signal.
    pub kind: ReferenceKind,
    /// `constant`: the value.
    #[serde(default)]
    pub value: Option<f64>,
    /// `step`: step time (s).
    #[serde(default)]
    pub time: Option<f64>,
    /// `step`: value before.
    #[serde(default)]
    pub before: Option<f64>,
    /// `step`: value after.
    #[serde(default)]
    pub after: Option<f64>,
    /// `piecewise`: breakpoints (s).
    #[serde(default)]
    pub times: Option<Vec<f64>>,
    /// `piecewise`: values.
    #[serde(default)]
    pub values: Option<Vec<f64>>,
    /// `step`, `piecewise`: the value at exactly a breakpoint (default `left`).
    #[serde(default)]
    pub at_break: Option<AtBreak>,
    /// `square`, `sine`: amplitude.
    #[serde(default)]
    pub amplitude: Option<f64>,
    /// `square`: period (s).
    #[serde(default)]
    pub period: Option<f64>,
    /// `sine`: frequency (Hz).
    #[serde(default)]
    pub frequency: Option<f64>,
    /// `sine`: phase (rad, default 0).
    #[serde(default)]
    pub phase: Option<f64>,
    /// `square`, `sine`, `ramp`: offset (default 0).
    #[serde(default)]
    pub offset: Option<f64>,
    /// `ramp`: slope (per s).
    #[serde(default)]
    pub slope: Option<f64>,
    /// `ramp`: start time (s, default 0).
    #[serde(default)]
    pub start: Option<f64>,
    /// `csv`: the file, relative to the scenario file.
    #[serde(default)]
    pub path: Option<PathBuf>,
}

/// Solver names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolverName {
    /// Joint fixed-step RK4 (the paper).
    #[default]
    JointRk4,
    /// Sampled-data controller with zero-order hold.
    Sampled,
    /// Adaptive Dormand-Prince with located region crossings.
    Adaptive,
}

/// Discretisation names for the sampled solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MethodName {
    /// Forward Euler.
    Euler,
    /// RK4.
    #[default]
    Rk4,
}

/// `[simulation]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSection {
    /// Semantics.
    #[serde(default)]
    pub solver: SolverName,
    /// Sample period (s).
    pub dt: f64,
    /// Horizon (s).
    pub t_end: f64,
    /// Initial plant state (default zero).
    #[serde(default)]
    pub x0: Option<Vec<f64>>,
    /// `sampled`: the controller's discretisation (default `rk4`).
    #[serde(default)]
    pub method: Option<MethodName>,
    /// `sampled`: plant RK4 steps per sample (default 1).
    #[serde(default)]
    pub substeps: Option<usize>,
    /// `adaptive`: relative tolerance (default 1e-10).
    #[serde(default)]
    pub rtol: Option<f64>,
    /// `adaptive`: absolute tolerance (default 1e-12).
    #[serde(default)]
    pub atol: Option<f64>,
}

impl SimulationSection {
    /// The sampled solver's discretisation.
    pub fn method(&self) -> MethodName {
        self.method.unwrap_or_default()
    }
    /// The sampled solver's plant sub-steps per sample.
    pub fn substeps(&self) -> usize {
        self.substeps.unwrap_or(1)
    }
    /// The adaptive solver's relative tolerance.
    pub fn rtol(&self) -> f64 {
        self.rtol.unwrap_or(1e-10)
    }
    /// The adaptive solver's absolute tolerance.
    pub fn atol(&self) -> f64 {
        self.atol.unwrap_or(1e-12)
    }
}

/// `[metrics]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsSection {
    /// `[[metrics.window]]`; the whole run is always reported as `all`.
    #[serde(default)]
    pub window: Vec<Window>,
}

/// A validated, resolved scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Where it came from (`<string>` when parsed from text).
    pub file: String,
    /// Its name.
    pub name: String,
    /// The file as written, with defaults.
    pub raw: ScenarioFile,
    /// Number of states.
    pub n: usize,
    /// Number of regions.
    pub l: usize,
    /// The plant.
    pub plant: PwlPlant,
    /// Half-spaces per region: `(row, rhs)`.
    pub regions: Vec<Vec<(Vec<f64>, f64)>>,
    /// Reference model `A_mi`.
    pub am: Vec<DMatrix<f64>>,
    /// Reference model `b_mi`.
    pub bm: Vec<DVector<f64>>,
    /// The reference signal.
    pub signal: Signal,
    /// Initial plant state.
    pub x0: Vec<f64>,
    /// Number of samples after `t = 0`.
    pub steps: usize,
    /// Metric windows (the first is always `all`).
    pub windows: Vec<Window>,
    /// The folder relative paths in the file (a CSV reference) are resolved against.
    pub dir: Option<PathBuf>,
}

/// The most states the runner dispatches to (`n = 1..=MAX_STATES`).
pub const MAX_STATES: usize = 8;
/// The most regions.
pub const MAX_REGIONS: usize = 8;
/// The most half-spaces per region.
pub const MAX_HALFSPACES: usize = 8;

struct Ctx<'a> {
    file: &'a str,
}

impl Ctx<'_> {
    fn err(&self, key: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
        ScenarioError {
            file: self.file.to_string(),
            key: key.into(),
            reason: reason.into(),
        }
    }

    fn finite(&self, key: &str, v: f64) -> Result<f64, ScenarioError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(key, format!("must be a finite number, found {v}")))
        }
    }

    fn vector(&self, key: &str, v: &[f64], n: usize) -> Result<DVector<f64>, ScenarioError> {
        if v.len() != n {
            return Err(self.err(key, format!("expected {n} numbers, found {}", v.len())));
        }
        for (j, x) in v.iter().enumerate() {
            self.finite(&format!("{key}[{j}]"), *x)?;
        }
        Ok(DVector::from_column_slice(v))
    }

    fn matrix(&self, key: &str, m: &[Vec<f64>], n: usize) -> Result<DMatrix<f64>, ScenarioError> {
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
    fn keys(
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

    fn count(&self, key: &str, found: usize, l: usize) -> Result<(), ScenarioError> {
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
/// A [`ScenarioError`] naming the key path.
pub fn parse_file(text: &str, file: &str) -> Result<ScenarioFile, ScenarioError> {
    let ctx = Ctx { file };
    let de = toml::Deserializer::parse(text).map_err(|e| {
        ctx.err(
            "-",
            format!(
                "TOML syntax error{}: {}",
                line_of(text, e.span()),
                one_line(e.message())
            ),
        )
    })?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let key = if path.is_empty() || path == "." {
            "(top level)".to_string()
        } else {
            path
        };
        ctx.err(
            key,
            format!(
                "{}{}",
                one_line(inner.message()),
                line_of(text, inner.span())
            ),
        )
    })
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn line_of(text: &str, span: Option<std::ops::Range<usize>>) -> String {
    match span {
        Some(s) if s.start <= text.len() => {
            let line = text[..s.start].matches('\n').count() + 1;
            format!(" (line {line})")
        }
        _ => String::new(),
    }
}

impl Scenario {
    /// Reads, parses and validates a scenario file.
    ///
    /// # Errors
    /// A [`ScenarioError`] for an unreadable file or any problem [`Self::from_file`] reports.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        Self::load_with(path, true)
    }

    /// [`Self::load`] without the controller checks (Hurwitz reference models, positive
    /// definite `P`, gains): the structure, dimensions and values are still validated. For the
    /// analysis, which reports those checks as verdicts instead of refusing the file.
    ///
    /// # Errors
    /// As [`Self::load`], less the controller checks.
    pub fn load_unchecked(path: &Path) -> Result<Self, ScenarioError> {
        Self::load_with(path, false)
    }

    fn load_with(path: &Path, check: bool) -> Result<Self, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
            file: file.clone(),
            key: "-".into(),
            reason: format!("cannot read the file: {e}"),
        })?;
        let raw = parse_file(&text, &file)?;
        let name = raw.name.clone().unwrap_or_else(|| {
            path.file_stem()
                .map_or_else(|| "scenario".into(), |s| s.to_string_lossy().into_owned())
        });
        Self::from_file_with(raw, &file, &name, path.parent(), check)
    }

    /// Parses and validates scenario text (`base` resolves a CSV reference's relative path).
    ///
    /// # Errors
    /// See [`Self::from_file`].
    pub fn from_text(text: &str, file: &str, base: Option<&Path>) -> Result<Self, ScenarioError> {
        let raw = parse_file(text, file)?;
        let name = raw.name.clone().unwrap_or_else(|| "scenario".into());
        Self::from_file(raw, file, &name, base)
    }

    /// Validates a parsed file: dimensions, finite and physical values, and the controller
    /// settings of every section present (through the core's `try_new`).
    ///
    /// # Errors
    /// A [`ScenarioError`] naming the key path.
    pub fn from_file(
        raw: ScenarioFile,
        file: &str,
        name: &str,
        base: Option<&Path>,
    ) -> Result<Self, ScenarioError> {
        Self::from_file_with(raw, file, name, base, true)
    }

    fn from_file_with(
        raw: ScenarioFile,
        file: &str,
        name: &str,
        base: Option<&Path>,
        check: bool,
    ) -> Result<Self, ScenarioError> {
        let ctx = Ctx { file };
        // Dimensions from the reference model.
        let rm = &raw.reference_model;
        let n =
            rm.region.first().map(|r| r.a.len()).ok_or_else(|| {
                ctx.err("reference_model.region", "at least one region is needed")
            })?;
        if n == 0 || n > MAX_STATES {
            return Err(ctx.err(
                "reference_model.region[0].a",
                format!("the state dimension must be 1 to {MAX_STATES}, found {n}"),
            ));
        }
        // Regions.
        let rs = &raw.regions;
        let rpresent = [
            ("state", rs.state.is_some()),
            ("value", rs.value.is_some()),
            ("region", rs.region.is_some()),
        ];
        let regions: Vec<Vec<(Vec<f64>, f64)>> = match rs.kind {
            RegionsKind::Single => {
                ctx.keys("regions", "single", &[], &[], &rpresent)?;
                vec![vec![]]
            }
            RegionsKind::Threshold => {
                ctx.keys("regions", "threshold", &["state", "value"], &[], &rpresent)?;
                let (state, value) = (rs.state.unwrap_or(0), rs.value.unwrap_or(f64::NAN));
                if state == 0 || state > n {
                    return Err(ctx.err(
                        "regions.state",
                        format!("must be a state index from 1 to {n}, found {state}"),
                    ));
                }
                ctx.finite("regions.value", value)?;
                let mut e = vec![0.0; n];
                e[state - 1] = 1.0;
                let ne = e.iter().map(|v| -v).collect();
                vec![vec![(e, value)], vec![(ne, -value)]]
            }
            RegionsKind::Polyhedra => {
                ctx.keys("regions", "polyhedra", &["region"], &[], &rpresent)?;
                let mut out = Vec::new();
                for (i, r) in rs.region.iter().flatten().enumerate() {
                    if r.halfspace.len() > MAX_HALFSPACES {
                        return Err(ctx.err(
                            format!("regions.region[{i}].halfspace"),
                            format!("at most {MAX_HALFSPACES} half-spaces per region"),
                        ));
                    }
                    let mut hs = Vec::new();
                    for (k, h) in r.halfspace.iter().enumerate() {
                        let key = format!("regions.region[{i}].halfspace[{k}]");
                        let row = ctx.vector(&format!("{key}.row"), &h.row, n)?;
                        if h.rhs.is_nan() {
                            return Err(
                                ctx.err(format!("{key}.rhs"), "must be a number, found NaN")
                            );
                        }
                        if row.iter().all(|v| *v == 0.0) {
                            return Err(
                                ctx.err(format!("{key}.row"), "a half-space row must not be zero")
                            );
                        }
                        hs.push((h.row.clone(), h.rhs));
                    }
                    out.push(hs);
                }
                out
            }
        };
        let l = regions.len();
        if l == 0 || l > MAX_REGIONS {
            return Err(ctx.err(
                "regions",
                format!("the number of regions must be 1 to {MAX_REGIONS}, found {l}"),
            ));
        }
        ctx.count("reference_model.region", rm.region.len(), l)?;
        let mut am = Vec::new();
        let mut bm = Vec::new();
        for (i, r) in rm.region.iter().enumerate() {
            am.push(ctx.matrix(&format!("reference_model.region[{i}].a"), &r.a, n)?);
            bm.push(ctx.vector(&format!("reference_model.region[{i}].b"), &r.b, n)?);
        }
        // Plant.
        let pl = &raw.plant;
        let present = [
            ("reading", pl.reading.is_some()),
            ("parameters", pl.parameters.is_some()),
            ("region", pl.region.is_some()),
        ];
        let plant = match pl.kind {
            PlantKind::Hydraulic => {
                ctx.keys(
                    "plant",
                    "hydraulic",
                    &["reading"],
                    &["parameters"],
                    &present,
                )?;
                if n != 2 || l != 2 {
                    return Err(ctx.err(
                        "plant.kind",
                        format!(
                            "the hydraulic actuator has 2 states and 2 regions; the scenario has {n} states and {l} regions"
                        ),
                    ));
                }
                let p = pl.parameters.unwrap_or_default();
                for (k, v) in [
                    ("k", p.k),
                    ("gamma", p.gamma[0]),
                    ("gamma", p.gamma[1]),
                    ("s", p.s),
                    ("s1", p.s1),
                    ("s2", p.s2),
                    ("mu", p.mu),
                    ("l_p", p.l_p),
                    ("k_pv", p.k_pv),
                    ("p_in", p.p_in),
                ] {
                    ctx.finite(&format!("plant.parameters.{k}"), v)?;
                }
                for (k, v) in [("m", p.m), ("d_p", p.d_p), ("s", p.s)] {
                    if !(v > 0.0 && v.is_finite()) {
                        return Err(ctx.err(
                            format!("plant.parameters.{k}"),
                            format!("must be a positive physical value, found {v}"),
                        ));
                    }
                }
                for (k, v) in [("mu", p.mu), ("l_p", p.l_p)] {
                    if v < 0.0 {
                        return Err(ctx.err(
                            format!("plant.parameters.{k}"),
                            format!("must be >= 0 (a physical length or viscosity), found {v}"),
                        ));
                    }
                }
                let reading = pl.reading.unwrap_or(Reading::Eq43);
                p.plant(reading)
            }
            PlantKind::Matrices => {
                ctx.keys("plant", "matrices", &["region"], &[], &present)?;
                let region = pl.region.as_deref().unwrap_or(&[]);
                ctx.count("plant.region", region.len(), l)?;
                let mut p = PwlPlant {
                    a: vec![],
                    b: vec![],
                    c: vec![],
                };
                for (i, r) in region.iter().enumerate() {
                    p.a.push(ctx.matrix(&format!("plant.region[{i}].a"), &r.a, n)?);
                    p.b.push(ctx.vector(&format!("plant.region[{i}].b"), &r.b, n)?);
                    p.c.push(match &r.c {
                        Some(c) => ctx.vector(&format!("plant.region[{i}].c"), c, n)?,
                        None => DVector::zeros(n),
                    });
                }
                p
            }
        };
        // Signal.
        let signal = signal(&ctx, &raw.reference, base)?;
        // Simulation.
        let sim = &raw.simulation;
        if sim.dt.is_nan() || sim.dt <= 0.0 || !sim.dt.is_finite() {
            return Err(ctx.err(
                "simulation.dt",
                format!("must be a finite number > 0, found {}", sim.dt),
            ));
        }
        if sim.t_end.is_nan() || sim.t_end < 0.0 || !sim.t_end.is_finite() {
            return Err(ctx.err(
                "simulation.t_end",
                format!("must be a finite number >= 0, found {}", sim.t_end),
            ));
        }
        let steps_f = (sim.t_end / sim.dt).round();
        if (steps_f * sim.dt - sim.t_end).abs() > 1e-9 * sim.t_end.max(1.0) {
            return Err(ctx.err(
                "simulation.t_end",
                format!(
                    "must be a whole number of steps dt = {} (found t_end = {})",
                    sim.dt, sim.t_end
                ),
            ));
        }
        if steps_f > 1e8 {
            return Err(ctx.err(
                "simulation.t_end",
                "more than 1e8 steps: choose a larger dt",
            ));
        }
        let spresent = [
            ("method", sim.method.is_some()),
            ("substeps", sim.substeps.is_some()),
            ("rtol", sim.rtol.is_some()),
            ("atol", sim.atol.is_some()),
        ];
        match sim.solver {
            SolverName::JointRk4 => ctx.keys("simulation", "joint_rk4", &[], &[], &spresent)?,
            SolverName::Sampled => ctx.keys(
                "simulation",
                "sampled",
                &[],
                &["method", "substeps"],
                &spresent,
            )?,
            SolverName::Adaptive => {
                ctx.keys("simulation", "adaptive", &[], &["rtol", "atol"], &spresent)?
            }
        }
        if sim.substeps() == 0 {
            return Err(ctx.err("simulation.substeps", "must be >= 1"));
        }
        for (k, v) in [
            ("simulation.rtol", sim.rtol()),
            ("simulation.atol", sim.atol()),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(ctx.err(k, format!("must be a finite number > 0, found {v}")));
            }
        }
        let x0 = match &sim.x0 {
            Some(v) => ctx.vector("simulation.x0", v, n)?.iter().copied().collect(),
            None => vec![0.0; n],
        };
        let mut windows = vec![Window::all()];
        for (k, w) in raw.metrics.window.iter().enumerate() {
            let key = format!("metrics.window[{k}]");
            if w.start.is_nan() {
                return Err(ctx.err(format!("{key}.start"), "must be a number, found NaN"));
            }
            if w.end.is_nan() {
                return Err(ctx.err(format!("{key}.end"), "must be a number, found NaN"));
            }
            if w.start > w.end {
                return Err(ctx.err(
                    key,
                    format!("needs start <= end, found [{}, {}]", w.start, w.end),
                ));
            }
            windows.push(w.clone());
        }
        let sc = Self {
            file: file.to_string(),
            name: name.to_string(),
            raw,
            n,
            l,
            plant,
            regions,
            am,
            bm,
            signal,
            x0,
            steps: steps_f as usize,
            windows,
            dir: base.map(Path::to_path_buf),
        };
        // Controller settings, through the core's validation.
        if check {
            sc.check_controllers()?;
        }
        Ok(sc)
    }

    /// Validates every controller section present, and the sections the chosen kind needs.
    fn check_controllers(&self) -> Result<(), ScenarioError> {
        // The sections of the file's `kind` are required when that kind runs (`run`, `validate`),
        // not at load: `--controller` may choose another one.
        for kind in [
            ControllerKind::Pid,
            ControllerKind::Mrac,
            ControllerKind::Switch,
        ] {
            if self.has(kind) {
                crate::runner::validate(self, kind)?;
            }
        }
        if self.raw.controller.switch.is_some() {
            crate::runner::validate_switch_section(self)?;
        }
        Ok(())
    }

    /// Whether the sections `kind` needs are present.
    pub fn has(&self, kind: ControllerKind) -> bool {
        let c = &self.raw.controller;
        match kind {
            ControllerKind::Pid => c.pid.is_some(),
            ControllerKind::Mrac => c.mrac.is_some(),
            ControllerKind::Switch => c.pid.is_some() && c.mrac.is_some(),
        }
    }

    /// An error naming the missing section when `kind` cannot run on this scenario.
    ///
    /// # Errors
    /// A [`ScenarioError`] naming `controller.pid` or `controller.mrac`.
    pub fn require(&self, kind: ControllerKind) -> Result<(), ScenarioError> {
        let c = &self.raw.controller;
        let missing = match kind {
            ControllerKind::Pid if c.pid.is_none() => Some("controller.pid"),
            ControllerKind::Mrac if c.mrac.is_none() => Some("controller.mrac"),
            ControllerKind::Switch if c.pid.is_none() => Some("controller.pid"),
            ControllerKind::Switch if c.mrac.is_none() => Some("controller.mrac"),
            _ => None,
        };
        match missing {
            Some(key) => Err(ScenarioError {
                file: self.file.clone(),
                key: key.into(),
                reason: format!(
                    "missing section: the `{}` controller needs it",
                    kind.as_str()
                ),
            }),
            None => Ok(()),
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

fn signal(
    ctx: &Ctx<'_>,
    r: &ReferenceSection,
    base: Option<&Path>,
) -> Result<Signal, ScenarioError> {
    use ReferenceKind as K;
    let present = [
        ("value", r.value.is_some()),
        ("time", r.time.is_some()),
        ("before", r.before.is_some()),
        ("after", r.after.is_some()),
        ("times", r.times.is_some()),
        ("values", r.values.is_some()),
        ("at_break", r.at_break.is_some()),
        ("amplitude", r.amplitude.is_some()),
        ("period", r.period.is_some()),
        ("frequency", r.frequency.is_some()),
        ("phase", r.phase.is_some()),
        ("offset", r.offset.is_some()),
        ("slope", r.slope.is_some()),
        ("start", r.start.is_some()),
        ("path", r.path.is_some()),
    ];
    let (name, req, opt): (&str, &[&str], &[&str]) = match r.kind {
        K::Constant => ("constant", &["value"], &[]),
        K::Step => ("step", &["time", "before", "after"], &["at_break"]),
        K::Piecewise => ("piecewise", &["times", "values"], &["at_break"]),
        K::Square => ("square", &["amplitude", "period"], &["offset"]),
        K::Sine => ("sine", &["amplitude", "frequency"], &["phase", "offset"]),
        K::Ramp => ("ramp", &["slope"], &["start", "offset"]),
        K::Csv => ("csv", &["path"], &[]),
    };
    ctx.keys("reference", name, req, opt, &present)?;
    let num = |k: &str, v: Option<f64>| ctx.finite(&format!("reference.{k}"), v.unwrap_or(0.0));
    let at_break = r.at_break.unwrap_or_default();
    Ok(match r.kind {
        K::Constant => Signal::Constant(num("value", r.value)?),
        K::Step => Signal::Piecewise {
            times: vec![num("time", r.time)?],
            values: vec![num("before", r.before)?, num("after", r.after)?],
            at_break,
        },
        K::Piecewise => {
            let times = r.times.clone().unwrap_or_default();
            let values = r.values.clone().unwrap_or_default();
            if values.len() != times.len() + 1 {
                return Err(ctx.err(
                    "reference.values",
                    format!(
                        "needs one more value than breakpoints ({} times), found {}",
                        times.len(),
                        values.len()
                    ),
                ));
            }
            for (k, v) in times.iter().enumerate() {
                ctx.finite(&format!("reference.times[{k}]"), *v)?;
            }
            for (k, v) in values.iter().enumerate() {
                ctx.finite(&format!("reference.values[{k}]"), *v)?;
            }
            if times.windows(2).any(|w| w[1] <= w[0]) {
                return Err(ctx.err("reference.times", "breakpoints must be strictly increasing"));
            }
            Signal::Piecewise {
                times,
                values,
                at_break,
            }
        }
        K::Square => {
            let period = num("period", r.period)?;
            if period.is_nan() || period <= 0.0 {
                return Err(ctx.err("reference.period", format!("must be > 0, found {period}")));
            }
            Signal::Square {
                amplitude: num("amplitude", r.amplitude)?,
                period,
                offset: num("offset", r.offset)?,
            }
        }
        K::Sine => {
            let frequency = num("frequency", r.frequency)?;
            if frequency < 0.0 {
                return Err(ctx.err(
                    "reference.frequency",
                    format!("must be >= 0, found {frequency}"),
                ));
            }
            Signal::Sine {
                amplitude: num("amplitude", r.amplitude)?,
                frequency,
                phase: num("phase", r.phase)?,
                offset: num("offset", r.offset)?,
            }
        }
        K::Ramp => Signal::Ramp {
            slope: num("slope", r.slope)?,
            start: num("start", r.start)?,
            offset: num("offset", r.offset)?,
        },
        K::Csv => {
            let path = r.path.clone().unwrap_or_default();
            let full = match base {
                Some(b) if path.is_relative() => b.join(&path),
                _ => path,
            };
            let (t, r) = read_samples(&full).map_err(|e| ctx.err("reference.path", e))?;
            Signal::Samples { t, r }
        }
    })
}

/// Reads `t,r` samples from a CSV file with a header naming the columns `t` and `r`.
fn read_samples(path: &Path) -> Result<(Vec<f64>, Vec<f64>), String> {
    let mut rdr =
        csv::Reader::from_path(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let headers = rdr
        .headers()
        .map_err(|e| format!("{}: {e}", path.display()))?
        .clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h.trim() == name)
            .ok_or_else(|| format!("{}: no column `{name}` in the header", path.display()))
    };
    let (it, ir) = (col("t")?, col("r")?);
    let (mut t, mut r) = (Vec::new(), Vec::new());
    for (k, rec) in rdr.records().enumerate() {
        let rec = rec.map_err(|e| format!("{}: {e}", path.display()))?;
        let num = |i: usize, what: &str| -> Result<f64, String> {
            let s = rec.get(i).unwrap_or("").trim();
            let v: f64 = s.parse().map_err(|_| {
                format!(
                    "{}: row {}: `{what}` = `{s}` is not a number",
                    path.display(),
                    k + 2
                )
            })?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!(
                    "{}: row {}: `{what}` is not finite",
                    path.display(),
                    k + 2
                ))
            }
        };
        t.push(num(it, "t")?);
        r.push(num(ir, "r")?);
    }
    if t.is_empty() {
        return Err(format!("{}: no samples", path.display()));
    }
    if t.windows(2).any(|w| w[1] <= w[0]) {
        return Err(format!(
            "{}: times must be strictly increasing",
            path.display()
        ));
    }
    Ok((t, r))
}

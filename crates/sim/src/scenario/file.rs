//! The file as written: serde types of every section (unknown keys rejected, plain defaults
//! filled in) and the TOML parser. Nothing outside the scenario module reads these types; the
//! resolution step (`resolve`) turns them into the typed [`super::Scenario`].

use std::path::PathBuf;

use pwlctl_core::block::Method;
use pwlctl_core::mrac::ParamSharing;
use pwlctl_core::pid::{AntiWindupKind, IntegratorPolicy};
use pwlctl_core::refmodel::RefRegionSource;
use serde::{Deserialize, Serialize};

use super::ScenarioError;
use super::error::Ctx;
use crate::metrics::Window;
use crate::plant::Reading;
use crate::signal::AtBreak;

fn inf() -> f64 {
    f64::INFINITY
}
fn neg_inf() -> f64 {
    f64::NEG_INFINITY
}
fn one() -> f64 {
    1.0
}
fn yes() -> bool {
    true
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
    /// Simulated sensor and actuator faults (sampled solver only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub faults: Option<FaultsSection>,
    /// Names and units of the states and the input, for figures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub names: Option<NamesSection>,
}

/// `[names]`: what the states and the input are called and their units (figures' axis labels).
/// Every key is optional; `states` and `units` have one entry per state.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamesSection {
    /// Name per state (`["position", "velocity"]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub states: Option<Vec<String>>,
    /// Unit per state (`["mm", "mm/s"]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub units: Option<Vec<String>>,
    /// Name of the input `u` (`"valve command"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input: Option<String>,
    /// Unit of the input (`"V"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_unit: Option<String>,
}

/// `[faults]`: simulated sensor and actuator faults ([`crate::faults`]). Every key is optional
/// and defaults to "no fault".
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultsSection {
    /// Seed of the noise and dropout draws.
    #[serde(default)]
    pub seed: u64,
    /// Standard deviation of the measurement noise per state.
    #[serde(default)]
    pub noise: Vec<f64>,
    /// Measurement bias per state.
    #[serde(default)]
    pub bias: Vec<f64>,
    /// Quantisation step per state.
    #[serde(default)]
    pub quantum: Vec<f64>,
    /// Probability that a sample is lost (the last one held).
    #[serde(default)]
    pub dropout: f64,
    /// Measurement delay in whole samples.
    #[serde(default)]
    pub delay: usize,
    /// Largest rate of change of the command (input units per second).
    #[serde(default)]
    pub rate_limit: Option<f64>,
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
    /// The nonlinear subsea gate-valve actuator (`pwlctl-actuator`): Table P parameters in
    /// `[plant.parameters]` (SI), start in `[plant.initial]`, its stiff solver's options in
    /// `[plant.solver]`; the controllers see the scaled `x1, x2` of N15 and produce `u_c` (N16).
    SubseaActuator,
}

/// `[plant]`. Which keys apply depends on `kind` (checked when it is resolved).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    /// The kind of plant.
    pub kind: PlantKind,
    /// `hydraulic`: how eqs. (43)-(45) are read.
    #[serde(default)]
    pub reading: Option<Reading>,
    /// `hydraulic`: Table 2 parameters (each defaults to the paper's value); `subsea_actuator`:
    /// Table P parameters (SI, each defaulting to Table P). Read by kind
    /// ([`crate::plant::Hydraulic`] or [`pwlctl_actuator::Parameters`]), unknown keys rejected.
    #[serde(default)]
    pub parameters: Option<toml::Table>,
    /// `matrices`: `[[plant.region]]` with `a`, `b`, optional `c`.
    #[serde(default)]
    pub region: Option<Vec<PlantRegion>>,
    /// `subsea_actuator`: where the run starts (default: at rest at the equilibrium of x1 = 0).
    #[serde(default)]
    pub initial: Option<PlantInitial>,
    /// `subsea_actuator`: options of its Radau IIA(5) integrator (defaults of §5.2).
    #[serde(default)]
    pub solver: Option<pwlctl_actuator::SolverOptions>,
    /// `subsea_actuator`: the trim command `u_trim` of the scaled interface N16 \[V\]
    /// (default: `u0(y_off)`, the equilibrium command of the file's parameters). Set it to keep
    /// the controllers' trim at the nominal plant's when the parameters are perturbed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub u_trim: Option<f64>,
}

/// `[plant.initial]` of a `subsea_actuator`: exactly one of `x1` (at rest at the equilibrium
/// of the scaled position `x1`, the procedure L1-L3) or `state` (the physical state).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantInitial {
    /// Start at rest at the equilibrium of this scaled position `x1 = (y - y_off)/L_s`.
    #[serde(default)]
    pub x1: Option<f64>,
    /// Start at the physical state `[y (m), v (m/s), p (Pa gauge), xv (-)]`.
    #[serde(default)]
    pub state: Option<[f64; 4]>,
}

/// What an open-loop command is added to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OpenLoopBase {
    /// The command is the plant's input itself (volts for the subsea actuator).
    #[default]
    Zero,
    /// The command is added to the equilibrium command of the start position (subsea actuator
    /// started with `plant.initial.x1`): a step of +0.2 V from the trim is `after = 0.2`.
    Rest,
}

/// `[controller.open_loop]`: a command signal applied to the plant's input as it is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpenLoopSection {
    /// What the command is added to (default `zero`).
    #[serde(default)]
    pub base: OpenLoopBase,
    /// The command: the keys of `[reference]` (kind `step`, `piecewise`, ...), in the plant's
    /// input units (volts for the subsea actuator).
    pub command: ReferenceSection,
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
    /// The hysteresis band of the controller's region selection, in the units of the regions'
    /// half-space functions (`>= 0`, default 0: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hysteresis: Option<f64>,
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

/// `[reference_model]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefModelSection {
    /// Region source.
    #[serde(default)]
    pub source: RefRegionSource,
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
    /// No feedback: `[controller.open_loop]`'s command signal applied to the plant's input.
    OpenLoop,
}

impl ControllerKind {
    /// Every feedback kind (the paper's three; [`Self::OpenLoop`] is not among them).
    pub const ALL: [Self; 3] = [Self::Pid, Self::Mrac, Self::Switch];

    /// `pid`, `mrac`, `switch` or `open_loop`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Pid => "pid",
            Self::Mrac => "mrac",
            Self::Switch => "switch",
            Self::OpenLoop => "open_loop",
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
            "open_loop" => Ok(Self::OpenLoop),
            _ => Err(format!(
                "unknown controller `{s}` (pid, mrac, switch or open_loop)"
            )),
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
    /// `[controller.switch]` (used by `switch`; defaults to the paper's test). Its keys depend
    /// on the criterion, so it is read key by key ([`super::keys::SwitchKey`]).
    #[serde(default)]
    pub switch: Option<toml::Table>,
    /// `[controller.open_loop]` (needed by `open_loop`).
    #[serde(default)]
    pub open_loop: Option<OpenLoopSection>,
}

/// `[controller.pid]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidSection {
    /// Integrator policy on region change.
    #[serde(default)]
    pub integrator: IntegratorPolicy,
    /// Anti-windup scheme.
    #[serde(default)]
    pub anti_windup: AntiWindupKind,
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

/// `[controller.mrac]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MracSection {
    /// Parameter sets per region or shared.
    #[serde(default)]
    pub sharing: ParamSharing,
    /// Box bounds `[lo, hi]` for every entry of F and K (default none).
    #[serde(default)]
    pub bounds: Option<[f64; 2]>,
    /// Sigma-modification leakage (1/s).
    #[serde(default)]
    pub sigma: f64,
    /// Dead zone on `||e||` (state units).
    #[serde(default)]
    pub dead_zone: f64,
    /// Lower limit of the MRAC controller's command (default none).
    #[serde(default = "neg_inf")]
    pub u_min: f64,
    /// Upper limit of the MRAC controller's command (default none).
    #[serde(default = "inf")]
    pub u_max: f64,
    /// Rate limit of the MRAC controller's command (units per second; default none).
    #[serde(default = "inf")]
    pub rate_limit: f64,
    /// Whether the laws stop pushing further into a limit while the command is limited.
    #[serde(default = "yes")]
    pub protect_adaptation: bool,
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

/// The sampled controller's discretisation, as written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MethodName {
    /// Forward Euler on the controller's states.
    Euler,
    /// Classical RK4 on the controller's states (`x`, `r` held).
    #[default]
    Rk4,
    /// The `pid` controller only: its reference model by RK4, its integrator by forward Euler on
    /// the sampled error (`z += dt e_k`, what most firmware does).
    Rk4EulerPid,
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
    /// `adaptive`: which region changes are located (default `sampled`).
    #[serde(default)]
    pub switching: Option<crate::solver::Switching>,
    /// `adaptive`: the step budget of a run (default 1e7).
    #[serde(default)]
    pub max_steps: Option<u64>,
    /// `adaptive`: located plant region crossings in one sample interval before the run ends
    /// as chattering (default 1000).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_crossings: Option<usize>,
    /// The chattering window `W`, in samples (default 20).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chatter_window: Option<usize>,
    /// Region changes in a window of `W` samples that make it chattering (default 10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chatter_changes: Option<usize>,
}

impl SimulationSection {
    /// The sampled solver's discretisation.
    pub fn method(&self) -> Method {
        match self.method.unwrap_or_default() {
            MethodName::Euler => Method::Euler,
            MethodName::Rk4 | MethodName::Rk4EulerPid => Method::Rk4,
        }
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

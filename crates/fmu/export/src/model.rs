//! The model behind the C API: the variable table (shared with `modelDescription.xml`), the
//! controller and the rules of the FMI interface (which variable may be set when, whole periods
//! per communication step), all in safe Rust.
//!
//! The C layer (`pwlctl-fmu`) only converts pointers and statuses; everything a value means is
//! decided here, so that the XML the exporter writes and the behaviour of the binary come from one
//! table ([`variables`]).
//!
//! **Timing.** The controller is the sampled-data form of the core (`Sampled::step`): at each
//! sample instant `t_k = t_start + k dt` it reads `r` and `x`, returns `u` with its diagnostics,
//! and advances its own state over `dt` with the inputs held. The outputs at a communication
//! point are those of the sample at that instant, computed from the inputs set at that instant
//! (direct feedthrough, declared in the model structure): an importer sets `r, x`, reads `u`,
//! then calls `doStep`. `doStep(t, h)` accepts `h = m dt` for a whole `m >= 1` and takes `m`
//! samples with the inputs held.

use std::collections::HashMap;
use std::fmt::Write as _;

use pwlctl_core::block::{Method, Sampled};
use pwlctl_core::mrac::Mrac;
use pwlctl_core::pid::Pid;
use pwlctl_core::switch::Switch;
use pwlctl_core::{Output, Stage, StepError};
use pwlctl_sim::build::{self, Controller};
use pwlctl_sim::scenario::{ControllerKind, Scenario, ScenarioError};
use serde::{Deserialize, Serialize};
use toml::Value as Toml;

/// Name of the resolved scenario inside the FMU's `resources/`.
pub const SCENARIO_FILE: &str = "scenario.toml";
/// Name of the export settings inside the FMU's `resources/`.
pub const CONFIG_FILE: &str = "pwlctl.toml";
/// The model identifier: the C symbol prefix is fixed by FMI, this names the binary.
pub const MODEL_IDENTIFIER: &str = "pwlctl_fmu";
/// A communication step `h` is accepted when `|h / dt - m| <= STEP_TOLERANCE` for a whole `m`
/// (importers pass sizes such as `0.009999999999999898` for `0.01`).
pub const STEP_TOLERANCE: f64 = 1e-6;
/// `doStep`'s communication point is accepted when it is the FMU's time to this fraction of a
/// period (an importer's summed time drifts by rounding, far less than this in any run).
pub const TIME_TOLERANCE: f64 = 1e-3;

/// Value type of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    /// `Float64` (FMI 3) / `Real` (FMI 2).
    Float64,
    /// `Int32` (FMI 3) / `Integer` (FMI 2).
    Int32,
    /// `Boolean`.
    Boolean,
}

/// FMI causality.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// The independent variable `time` (FMI 3 only).
    Independent,
    /// Set by the importer.
    Input,
    /// Computed by the FMU.
    Output,
    /// A setting of the controller.
    Parameter,
}

/// FMI variability.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    /// Set before initialisation ends, then constant.
    Fixed,
    /// May also be set between steps (the PID gains: a bumpless retune of the controller).
    Tunable,
    /// Changes only at sample instants.
    Discrete,
    /// May change at any time.
    Continuous,
}

/// What a controller output is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputKind {
    /// The control `u`.
    U,
    /// The PID output after its limits.
    UPid,
    /// The MRAC output `F x + K r`.
    UMrac,
    /// Plant region (1-based).
    Region,
    /// Reference-model region (1-based).
    RefRegion,
    /// Stage of the plant's region: 0 = PID, 1 = MRAC.
    Stage,
    /// Whether the plant's region handed over at this sample.
    Handover,
    /// Value of the hand-over test (0 when it was not evaluated).
    Criterion,
    /// Whether the hand-over test was evaluated at this sample.
    CriterionValid,
    /// The MRAC weight `l` applied: `u = (1 - l) u_PID + l u_MRAC`.
    Blend,
}

/// One step of a path into the scenario file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Seg {
    /// A table key.
    Key(String),
    /// An array element.
    Index(usize),
}

/// What a variable stands for.
#[derive(Debug, Clone, PartialEq)]
pub enum Role {
    /// Simulation time.
    Time,
    /// The reference `r`.
    Reference,
    /// Measured state `x_i` (0-based index).
    State(usize),
    /// A controller output.
    Output(OutputKind),
    /// A number or flag of the scenario file, at this path.
    Parameter(Vec<Seg>),
}

/// A value of any variable type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// A float.
    Float64(f64),
    /// An integer.
    Int32(i32),
    /// A flag.
    Boolean(bool),
}

/// One FMI variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// Value reference (unique over all types, as FMI 3 requires).
    pub vr: u32,
    /// Name.
    pub name: String,
    /// Description.
    pub description: String,
    /// Type.
    pub ty: VarType,
    /// Causality.
    pub causality: Causality,
    /// Variability.
    pub variability: Variability,
    /// What it stands for.
    pub role: Role,
    /// Start value (inputs and parameters).
    pub start: Option<Value>,
}

/// The settings the exporter writes to `resources/pwlctl.toml`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FmuConfig {
    /// The controller: `pid`, `mrac` or `switch`.
    pub controller: String,
    /// The sampled-data discretisation of the controller's own states: `rk4` or `euler`.
    pub method: String,
    /// The pwlctl version that exported the FMU.
    pub pwlctl_version: String,
}

impl FmuConfig {
    /// The controller kind.
    ///
    /// # Errors
    /// A message naming the unknown kind.
    pub fn kind(&self) -> Result<ControllerKind, String> {
        ControllerKind::ALL
            .into_iter()
            .find(|k| k.as_str() == self.controller)
            .ok_or_else(|| {
                format!(
                    "{CONFIG_FILE}: controller: unknown kind `{}` (pid, mrac or switch)",
                    self.controller
                )
            })
    }

    /// The discretisation.
    ///
    /// # Errors
    /// A message naming the unknown method.
    pub fn method(&self) -> Result<Method, String> {
        match self.method.as_str() {
            "rk4" => Ok(Method::Rk4),
            "euler" => Ok(Method::Euler),
            m => Err(format!(
                "{CONFIG_FILE}: method: unknown method `{m}` (rk4 or euler)"
            )),
        }
    }
}

/// The name of a method in [`FmuConfig`].
pub fn method_name(m: Method) -> &'static str {
    match m {
        Method::Euler => "euler",
        Method::Rk4 => "rk4",
    }
}

/// The instantiation token (FMI 3) / GUID (FMI 2) of an FMU: a 128-bit FNV-1a hash of its two
/// resource files, so that a binary refuses resources it was not exported with.
pub fn token(scenario_text: &str, config_text: &str) -> String {
    fn fnv(seed: u64, parts: &[&str]) -> u64 {
        let mut h = seed;
        for p in parts {
            for b in p.bytes().chain(std::iter::once(0xff)) {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
        h
    }
    let a = fnv(0xcbf2_9ce4_8422_2325, &[scenario_text, config_text]);
    let b = fnv(0x84222325_cbf29ce4, &[config_text, scenario_text]);
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        a >> 32,
        (a >> 16) & 0xffff,
        a & 0xffff,
        b >> 48,
        b & 0xffff_ffff_ffff
    )
}

fn path_name(path: &[Seg]) -> String {
    let mut s = String::new();
    for seg in path {
        match seg {
            Seg::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Seg::Index(i) => {
                let _ = write!(s, "[{i}]");
            }
        }
    }
    s
}

fn collect_params(v: &Toml, path: &mut Vec<Seg>, out: &mut Vec<(Vec<Seg>, Value)>) {
    match v {
        Toml::Float(f) => out.push((path.clone(), Value::Float64(*f))),
        Toml::Boolean(b) => out.push((path.clone(), Value::Boolean(*b))),
        Toml::Table(t) => {
            for (k, x) in t {
                path.push(Seg::Key(k.clone()));
                collect_params(x, path, out);
                path.pop();
            }
        }
        Toml::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(Seg::Index(i));
                collect_params(x, path, out);
                path.pop();
            }
        }
        // Integers, strings (kinds, policies) and dates are structural: not parameters.
        _ => {}
    }
}

/// The parameters of a scenario file: every float and flag under `[controller]` and
/// `[reference_model]` as written in the file (integers and words are structure, not
/// parameters).
pub fn parameters(doc: &Toml) -> Vec<(Vec<Seg>, Value)> {
    let mut out = Vec::new();
    for section in ["reference_model", "controller"] {
        if let Some(v) = doc.get(section) {
            let mut path = vec![Seg::Key(section.into())];
            collect_params(v, &mut path, &mut out);
        }
    }
    out
}

const OUTPUTS: [(OutputKind, &str, VarType, &str); 10] = [
    (
        OutputKind::U,
        "u",
        VarType::Float64,
        "control to apply to the plant",
    ),
    (
        OutputKind::UPid,
        "u_pid",
        VarType::Float64,
        "PID output after its limits",
    ),
    (
        OutputKind::UMrac,
        "u_mrac",
        VarType::Float64,
        "MRAC output F x + K r (0 for a PID)",
    ),
    (
        OutputKind::Region,
        "region",
        VarType::Int32,
        "plant region (1-based)",
    ),
    (
        OutputKind::RefRegion,
        "ref_region",
        VarType::Int32,
        "reference-model region (1-based)",
    ),
    (
        OutputKind::Stage,
        "stage",
        VarType::Int32,
        "stage of the plant's region: 0 = PID, 1 = MRAC",
    ),
    (
        OutputKind::Handover,
        "handover",
        VarType::Boolean,
        "the plant's region handed over from PID to MRAC at this sample",
    ),
    (
        OutputKind::Criterion,
        "criterion",
        VarType::Float64,
        "value of the hand-over test (0 where criterion_valid is false)",
    ),
    (
        OutputKind::CriterionValid,
        "criterion_valid",
        VarType::Boolean,
        "whether the hand-over test was evaluated at this sample",
    ),
    (
        OutputKind::Blend,
        "blend",
        VarType::Float64,
        "MRAC weight l applied, u = (1 - l) u_pid + l u_mrac (0 in the PID stage, 1 in MRAC)",
    ),
];

/// Whether a parameter is one of the PID gains (`controller.pid.region[i].kp|ki|kd[j]`), which
/// the PID and switch controllers retune between steps without a bump.
pub fn is_gain(path: &[Seg]) -> bool {
    matches!(
        path,
        [Seg::Key(c), Seg::Key(p), Seg::Key(r), Seg::Index(_), Seg::Key(g), Seg::Index(_)]
            if c == "controller" && p == "pid" && r == "region"
                && matches!(g.as_str(), "kp" | "ki" | "kd")
    )
}

/// The variable table of a scenario file with `n` states: `time` (vr 0), `r` (1), `x1..xn`
/// (2..), the outputs, then the parameters in file order; the PID gains are tunable when
/// `tunable_gains` (the PID and switch controllers), the other parameters fixed.
pub fn variables(doc: &Toml, n: usize, tunable_gains: bool) -> Vec<Variable> {
    let mut v = Vec::new();
    let mut vr = 0u32;
    let mut push = |name: String, description: String, ty, causality, variability, role, start| {
        v.push(Variable {
            vr,
            name,
            description,
            ty,
            causality,
            variability,
            role,
            start,
        });
        vr += 1;
    };
    push(
        "time".into(),
        "simulation time (s)".into(),
        VarType::Float64,
        Causality::Independent,
        Variability::Continuous,
        Role::Time,
        None,
    );
    push(
        "r".into(),
        "reference".into(),
        VarType::Float64,
        Causality::Input,
        Variability::Continuous,
        Role::Reference,
        Some(Value::Float64(0.0)),
    );
    for i in 0..n {
        push(
            format!("x{}", i + 1),
            format!("measured plant state {}", i + 1),
            VarType::Float64,
            Causality::Input,
            Variability::Continuous,
            Role::State(i),
            Some(Value::Float64(0.0)),
        );
    }
    for (kind, name, ty, d) in OUTPUTS {
        push(
            name.into(),
            d.into(),
            ty,
            Causality::Output,
            Variability::Discrete,
            Role::Output(kind),
            None,
        );
    }
    for (path, start) in parameters(doc) {
        let ty = match start {
            Value::Boolean(_) => VarType::Boolean,
            _ => VarType::Float64,
        };
        let variability = if tunable_gains && is_gain(&path) {
            Variability::Tunable
        } else {
            Variability::Fixed
        };
        push(
            path_name(&path),
            format!("scenario key {}", path_name(&path)),
            ty,
            Causality::Parameter,
            variability,
            Role::Parameter(path),
            Some(start),
        );
    }
    v
}

/// The scenario text an FMU carries: the file as written with `[reference]` replaced by a
/// constant (the reference is the FMU's input `r`, and a CSV reference would name a file the FMU
/// does not have) and `controller.kind` set to the exported controller.
///
/// # Errors
/// A message when the text is not TOML (the scenario loader reports the details).
pub fn fmu_scenario_text(file_text: &str, kind: ControllerKind) -> Result<String, String> {
    let mut doc: toml::Table = toml::from_str(file_text).map_err(|e| e.message().to_string())?;
    let mut reference = toml::Table::new();
    reference.insert("kind".into(), Toml::String("constant".into()));
    reference.insert("value".into(), Toml::Float(0.0));
    doc.insert("reference".into(), Toml::Table(reference));
    if let Some(Toml::Table(c)) = doc.get_mut("controller") {
        c.insert("kind".into(), Toml::String(kind.as_str().into()));
    }
    toml::to_string(&doc).map_err(|e| e.to_string())
}

/// One sample's output as the FMU reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// The control.
    pub u: f64,
    /// The PID output after its limits.
    pub u_pid: f64,
    /// The MRAC output.
    pub u_mrac: f64,
    /// Plant region (1-based; 0 before the first sample).
    pub region: i32,
    /// Reference-model region (1-based; 0 before the first sample).
    pub ref_region: i32,
    /// 0 = PID, 1 = MRAC.
    pub stage: i32,
    /// Hand-over at this sample.
    pub handover: bool,
    /// The hand-over test's value, where evaluated.
    pub criterion: Option<f64>,
    /// The MRAC weight applied.
    pub blend: f64,
}

impl Sample {
    /// The outputs before any sample could be computed.
    pub const NONE: Self = Self {
        u: 0.0,
        u_pid: 0.0,
        u_mrac: 0.0,
        region: 0,
        ref_region: 0,
        stage: 0,
        handover: false,
        criterion: None,
        blend: 0.0,
    };

    fn of<const N: usize>(o: &Output<f64, N>) -> Self {
        let idx = |i: usize| i32::try_from(i + 1).unwrap_or(i32::MAX);
        Self {
            u: o.u,
            u_pid: o.u_pid_sat,
            u_mrac: o.u_mrac,
            region: idx(o.region),
            ref_region: idx(o.ref_region),
            stage: match o.stage {
                Stage::Pid => 0,
                Stage::Mrac => 1,
            },
            handover: o.handover,
            criterion: o.criterion,
            blend: o.blend,
        }
    }

    fn get(&self, k: OutputKind) -> Value {
        match k {
            OutputKind::U => Value::Float64(self.u),
            OutputKind::UPid => Value::Float64(self.u_pid),
            OutputKind::UMrac => Value::Float64(self.u_mrac),
            OutputKind::Region => Value::Int32(self.region),
            OutputKind::RefRegion => Value::Int32(self.ref_region),
            OutputKind::Stage => Value::Int32(self.stage),
            OutputKind::Handover => Value::Boolean(self.handover),
            OutputKind::Criterion => Value::Float64(self.criterion.unwrap_or(0.0)),
            OutputKind::CriterionValid => Value::Boolean(self.criterion.is_some()),
            OutputKind::Blend => Value::Float64(self.blend),
        }
    }
}

/// A sampled controller of any dimension and kind that can be copied (to evaluate the outputs at
/// a communication point without committing the sample).
pub trait Engine: Send {
    /// `Sampled::step` with the measurement as a slice (its length is checked by the caller).
    ///
    /// # Errors
    /// The core's [`StepError`]; the state is unchanged on error.
    fn step(&mut self, r: f64, x: &[f64], dt: f64) -> Result<Sample, StepError>;
    /// A copy with the same state.
    fn boxed_clone(&self) -> Box<dyn Engine>;
    /// Bumpless retune to the PID gains of `sc` (the core's `Sampled::retune`).
    ///
    /// # Errors
    /// A message for a controller without PID gains or gains the core refuses.
    fn retune(&mut self, sc: &Scenario) -> Result<(), String>;
}

fn gains_of<const N: usize>(
    sc: &Scenario,
) -> Result<[pwlctl_core::pid::PidGains<f64, N>; build::L], String> {
    let p = sc
        .controller
        .pid
        .as_ref()
        .ok_or("the scenario has no [controller.pid]")?;
    Ok(build::pid_spec::<f64, N, { build::L }>(p).gains)
}

macro_rules! engine_for {
    ($ty:ident, $retune:expr) => {
        impl<const N: usize> Engine for Sampled<f64, N, $ty<f64, N, { build::L }, { build::H }>> {
            fn step(&mut self, r: f64, x: &[f64], dt: f64) -> Result<Sample, StepError> {
                let xs = nalgebra::SVector::<f64, N>::from_fn(|i, _| {
                    x.get(i).copied().unwrap_or(f64::NAN)
                });
                Sampled::step(self, r, &xs, dt).map(|o| Sample::of(&o))
            }

            fn boxed_clone(&self) -> Box<dyn Engine> {
                Box::new(self.clone())
            }

            fn retune(&mut self, sc: &Scenario) -> Result<(), String> {
                let f: fn(&mut Self, &Scenario) -> Result<(), String> = $retune;
                f(self, sc)
            }
        }
    };
}

engine_for!(Pid, |s, sc| s
    .retune(gains_of::<N>(sc)?)
    .map_err(|e| e.to_string()));
engine_for!(Switch, |s, sc| s
    .retune(gains_of::<N>(sc)?)
    .map_err(|e| e.to_string()));
engine_for!(Mrac, |_, _| Err(
    "the MRAC controller has no PID gains".into()
));

/// Builds the sampled controller `kind` of the scenario with `method`.
///
/// # Errors
/// The [`ScenarioError`] of the build (missing section, a value the core refuses).
pub fn engine(
    sc: &Scenario,
    kind: ControllerKind,
    method: Method,
) -> Result<Box<dyn Engine>, ScenarioError> {
    fn go<const N: usize>(
        sc: &Scenario,
        kind: ControllerKind,
        method: Method,
    ) -> Result<Box<dyn Engine>, ScenarioError> {
        Ok(match build::controller::<f64, N>(sc, kind)? {
            Controller::Pid(c) => Box::new(Sampled::new(c, method)),
            Controller::Mrac(c) => Box::new(Sampled::new(c, method)),
            Controller::Switch(c) => Box::new(Sampled::new(c, method)),
        })
    }
    pwlctl_sim::dispatch_n!(sc.n, go(sc, kind, method))
}

/// The FMI modes the model distinguishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// After instantiation.
    Instantiated,
    /// Initialization Mode.
    Initialization,
    /// Step Mode (FMI 3) / slave initialized (FMI 2).
    Step,
    /// After `Terminate`.
    Terminated,
}

/// What `doStep` did.
#[derive(Debug, Clone, PartialEq)]
pub enum StepOutcome {
    /// Every sample of the step was taken.
    Done,
    /// The controller refused a sample (NaN input, a state in no region): the state is that of
    /// the last sample taken, at `last_time`, and the outputs are unchanged. The core's fault
    /// behaviour; the importer may set valid inputs and step again.
    Refused {
        /// Time reached.
        last_time: f64,
        /// Why.
        reason: String,
    },
}

/// One FMU instance's model: the controller, its inputs, parameters and time.
pub struct Model {
    base_doc: Toml,
    doc: Toml,
    kind: ControllerKind,
    method: Method,
    dt: f64,
    n: usize,
    vars: Vec<Variable>,
    by_vr: HashMap<u32, usize>,
    engine: Box<dyn Engine>,
    r: f64,
    x: Vec<f64>,
    samples: u64,
    start: f64,
    last: Sample,
    preview: Option<Sample>,
    params_changed: bool,
    mode: Mode,
    warning: Option<String>,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model")
            .field("kind", &self.kind)
            .field("dt", &self.dt)
            .field("n", &self.n)
            .field("samples", &self.samples)
            .field("mode", &self.mode)
            .finish_non_exhaustive()
    }
}

fn scenario_of(doc: &Toml) -> Result<Scenario, String> {
    let text = toml::to_string(doc).map_err(|e| e.to_string())?;
    Scenario::from_text(&text, SCENARIO_FILE, None).map_err(|e| e.to_string())
}

impl Model {
    /// The model of the FMU whose unpacked `resources/` folder is `dir`; `token` is what the
    /// importer read from `modelDescription.xml` (checked when given).
    ///
    /// # Errors
    /// A message naming the unreadable file, a token that does not match, or the scenario's
    /// problem.
    pub fn from_resources(
        dir: &std::path::Path,
        token_given: Option<&str>,
    ) -> Result<Self, String> {
        let read = |name: &str| {
            let p = dir.join(name);
            std::fs::read_to_string(&p)
                .map_err(|e| format!("cannot read the FMU resource {}: {e}", p.display()))
        };
        let sc_text = read(SCENARIO_FILE)?;
        let cfg_text = read(CONFIG_FILE)?;
        let expected = token(&sc_text, &cfg_text);
        if let Some(t) = token_given
            && t != expected
        {
            return Err(format!(
                "instantiation token {t} does not match this FMU's resources ({expected}): \
                 the binary and modelDescription.xml come from different exports"
            ));
        }
        let cfg: FmuConfig =
            toml::from_str(&cfg_text).map_err(|e| format!("{CONFIG_FILE}: {}", e.message()))?;
        Self::new(&sc_text, &cfg)
    }

    /// The model of a scenario text (as [`fmu_scenario_text`] writes it) and its settings.
    ///
    /// # Errors
    /// A message for a scenario that does not resolve or a controller the core refuses.
    pub fn new(scenario_text: &str, cfg: &FmuConfig) -> Result<Self, String> {
        let kind = cfg.kind()?;
        let method = cfg.method()?;
        let doc: Toml = toml::from_str::<toml::Table>(scenario_text)
            .map(Toml::Table)
            .map_err(|e| format!("{SCENARIO_FILE}: {}", e.message()))?;
        let sc = scenario_of(&doc)?;
        let engine = engine(&sc, kind, method).map_err(|e| e.to_string())?;
        let vars = variables(&doc, sc.n, kind != ControllerKind::Mrac);
        let by_vr = vars.iter().enumerate().map(|(i, v)| (v.vr, i)).collect();
        Ok(Self {
            base_doc: doc.clone(),
            doc,
            kind,
            method,
            dt: sc.simulation.dt,
            n: sc.n,
            vars,
            by_vr,
            engine,
            r: 0.0,
            x: vec![0.0; sc.n],
            samples: 0,
            start: 0.0,
            last: Sample::NONE,
            preview: None,
            params_changed: false,
            mode: Mode::Instantiated,
            warning: None,
        })
    }

    /// The variable table.
    pub fn variables(&self) -> &[Variable] {
        &self.vars
    }

    /// The controller's period (s), the FMU's fixed internal step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The time of the next sample (s).
    pub fn time(&self) -> f64 {
        self.start + self.samples as f64 * self.dt
    }

    /// A warning to report (taken once), e.g. outputs evaluated for inputs the controller
    /// refuses.
    pub fn take_warning(&mut self) -> Option<String> {
        self.warning.take()
    }

    /// `EnterInitializationMode` with the start time.
    ///
    /// # Errors
    /// A message when not in the instantiated mode or for a non-finite start time.
    pub fn enter_initialization(&mut self, start: f64) -> Result<(), String> {
        if self.mode != Mode::Instantiated {
            return Err(format!(
                "initialization mode can only be entered after instantiation (mode is {:?})",
                self.mode
            ));
        }
        if !start.is_finite() {
            return Err(format!("start time {start} is not finite"));
        }
        self.start = start;
        self.mode = Mode::Initialization;
        self.preview = None;
        Ok(())
    }

    /// `ExitInitializationMode`: the controller is rebuilt when parameters were set.
    ///
    /// # Errors
    /// A message naming the scenario key the new parameter values break (the mode is then
    /// unchanged).
    pub fn exit_initialization(&mut self) -> Result<(), String> {
        if self.mode != Mode::Initialization {
            return Err(format!(
                "initialization mode can only be left from initialization mode (mode is {:?})",
                self.mode
            ));
        }
        self.rebuild()?;
        self.mode = Mode::Step;
        Ok(())
    }

    fn rebuild(&mut self) -> Result<(), String> {
        if self.params_changed {
            let sc = scenario_of(&self.doc)
                .map_err(|e| format!("the parameters set do not form a valid controller: {e}"))?;
            self.engine = engine(&sc, self.kind, self.method)
                .map_err(|e| format!("the parameters set do not form a valid controller: {e}"))?;
            self.params_changed = false;
            self.preview = None;
        }
        Ok(())
    }

    /// `Terminate`.
    pub fn terminate(&mut self) {
        self.mode = Mode::Terminated;
    }

    /// `Reset`: back to the state after instantiation (parameters and inputs at their start
    /// values).
    ///
    /// # Errors
    /// Only if the exported scenario itself no longer builds (it did at instantiation).
    pub fn reset(&mut self) -> Result<(), String> {
        self.doc = self.base_doc.clone();
        self.params_changed = true;
        self.rebuild()?;
        self.r = 0.0;
        self.x = vec![0.0; self.n];
        self.samples = 0;
        self.start = 0.0;
        self.last = Sample::NONE;
        self.preview = None;
        self.mode = Mode::Instantiated;
        Ok(())
    }

    fn var(&self, vr: u32) -> Result<&Variable, String> {
        self.by_vr
            .get(&vr)
            .and_then(|&i| self.vars.get(i))
            .ok_or_else(|| format!("unknown value reference {vr}"))
    }

    /// The outputs at the current time: the committed sample outside initialization and step
    /// mode, else the sample the controller takes for the current inputs (computed on a copy,
    /// committed by the next `doStep`).
    fn outputs(&mut self) -> Sample {
        if !matches!(self.mode, Mode::Initialization | Mode::Step) {
            return self.last;
        }
        if self.params_changed {
            // Parameters set in initialization mode take effect when it ends; until then the
            // outputs are those of the controller as it would be built.
            if let Err(e) = self.rebuild() {
                self.warning = Some(e);
                return self.last;
            }
        }
        if let Some(p) = self.preview {
            return p;
        }
        let mut copy = self.engine.boxed_clone();
        match copy.step(self.r, &self.x, self.dt) {
            Ok(s) => {
                self.preview = Some(s);
                s
            }
            Err(e) => {
                self.warning = Some(format!(
                    "the controller refuses the inputs at t = {}: {e}; the outputs keep their last values",
                    self.time()
                ));
                self.last
            }
        }
    }

    /// The value of variable `vr`.
    ///
    /// # Errors
    /// An unknown value reference.
    pub fn get(&mut self, vr: u32) -> Result<Value, String> {
        let role = self.var(vr)?.role.clone();
        Ok(match role {
            Role::Time => Value::Float64(self.time()),
            Role::Reference => Value::Float64(self.r),
            Role::State(i) => Value::Float64(self.x.get(i).copied().unwrap_or(0.0)),
            Role::Output(k) => self.outputs().get(k),
            Role::Parameter(path) => {
                let v = lookup(&self.doc, &path);
                match v {
                    Some(Toml::Float(f)) => Value::Float64(*f),
                    Some(Toml::Boolean(b)) => Value::Boolean(*b),
                    _ => return Err(format!("parameter {} is missing", self.var(vr)?.name)),
                }
            }
        })
    }

    /// Sets variable `vr`.
    ///
    /// # Errors
    /// An unknown value reference, a value of the wrong type, a variable that cannot be set
    /// (outputs, time) or not now (parameters after initialization).
    pub fn set(&mut self, vr: u32, value: Value) -> Result<(), String> {
        let var = self.var(vr)?.clone();
        let type_ok = matches!(
            (var.ty, value),
            (VarType::Float64, Value::Float64(_))
                | (VarType::Int32, Value::Int32(_))
                | (VarType::Boolean, Value::Boolean(_))
        );
        if !type_ok {
            return Err(format!(
                "{} is of type {:?}, not the type it was set with",
                var.name, var.ty
            ));
        }
        match (&var.role, value) {
            (Role::Reference, Value::Float64(v)) => {
                self.r = v;
                self.preview = None;
                Ok(())
            }
            (Role::State(i), Value::Float64(v)) => {
                if let Some(slot) = self.x.get_mut(*i) {
                    *slot = v;
                }
                self.preview = None;
                Ok(())
            }
            (Role::Parameter(path), Value::Float64(f))
                if var.variability == Variability::Tunable && self.mode == Mode::Step =>
            {
                // A PID gain between steps: edit the file, resolve it (the scenario's checks),
                // retune the running controller bumplessly; nothing changes on error.
                let slot = lookup_mut(&mut self.doc, path)
                    .ok_or_else(|| format!("parameter {} is missing", var.name))?;
                let old = std::mem::replace(slot, Toml::Float(f));
                let res = scenario_of(&self.doc).and_then(|sc| self.engine.retune(&sc));
                if let Err(e) = res {
                    if let Some(slot) = lookup_mut(&mut self.doc, path) {
                        *slot = old;
                    }
                    return Err(format!("{} = {f} refused: {e}", var.name));
                }
                self.preview = None;
                Ok(())
            }
            (Role::Parameter(path), v) => {
                if !matches!(self.mode, Mode::Instantiated | Mode::Initialization) {
                    return Err(format!(
                        "parameter {} is fixed: it can be set only before initialization ends \
                         (only the PID gains are tunable)",
                        var.name
                    ));
                }
                let t = match v {
                    Value::Float64(f) => Toml::Float(f),
                    Value::Boolean(b) => Toml::Boolean(b),
                    Value::Int32(i) => Toml::Integer(i64::from(i)),
                };
                let slot = lookup_mut(&mut self.doc, path)
                    .ok_or_else(|| format!("parameter {} is missing", var.name))?;
                *slot = t;
                self.params_changed = true;
                self.preview = None;
                Ok(())
            }
            _ => Err(format!(
                "{} is {:?}: it cannot be set",
                var.name, var.causality
            )),
        }
    }

    /// `doStep(current, h)`: `h / dt` samples with the inputs held.
    ///
    /// # Errors
    /// A message when not in step mode, for a communication point that is not the FMU's time, or
    /// a step that is not a whole number of periods (nothing is done then).
    pub fn do_step(&mut self, current: f64, h: f64) -> Result<StepOutcome, String> {
        if self.mode != Mode::Step {
            return Err(format!(
                "doStep outside step mode (mode is {:?})",
                self.mode
            ));
        }
        let now = self.time();
        if !current.is_finite() || (current - now).abs() > TIME_TOLERANCE * self.dt {
            return Err(format!(
                "communication point {current} is not the FMU's time {now} (the controller samples every {} s from the start time)",
                self.dt
            ));
        }
        let m = h / self.dt;
        let whole = m.round();
        if !m.is_finite() || whole < 1.0 || (m - whole).abs() > STEP_TOLERANCE {
            return Err(format!(
                "communication step {h} s is not a whole number of the controller's period {} s \
                 (fixedInternalStepSize); use a multiple of it",
                self.dt
            ));
        }
        // `whole` is a finite integer >= 1; a step of more than 2^53 samples cannot be
        // represented anyway.
        let count = whole as u64;
        for _ in 0..count {
            match self.engine.step(self.r, &self.x, self.dt) {
                Ok(s) => {
                    self.last = s;
                    self.samples += 1;
                    self.preview = None;
                }
                Err(e) => {
                    return Ok(StepOutcome::Refused {
                        last_time: self.time(),
                        reason: format!(
                            "the controller refused the sample at t = {}: {e}",
                            self.time()
                        ),
                    });
                }
            }
        }
        Ok(StepOutcome::Done)
    }
}

fn lookup<'a>(doc: &'a Toml, path: &[Seg]) -> Option<&'a Toml> {
    let mut cur = doc;
    for s in path {
        cur = match s {
            Seg::Key(k) => cur.get(k.as_str())?,
            Seg::Index(i) => cur.get(*i)?,
        };
    }
    Some(cur)
}

fn lookup_mut<'a>(doc: &'a mut Toml, path: &[Seg]) -> Option<&'a mut Toml> {
    let mut cur = doc;
    for s in path {
        cur = match s {
            Seg::Key(k) => cur.get_mut(k.as_str())?,
            Seg::Index(i) => cur.get_mut(*i)?,
        };
    }
    Some(cur)
}

//! A whole PIL run: the scenario's controller encoded and sent to the target, the closed loop
//! run with the target as the controller, the host's `f32` controller stepped in lock-step on
//! the same inputs and compared bit for bit, and the run compared with the `f64` simulation.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use pwlctl_core::block::Method;
use pwlctl_sim::build::{
    self, ControlError, ControlOutput, Controller, SampledController, dispatch_n,
};
use pwlctl_sim::scenario::{ControllerKind, Scenario, ScenarioError, SolverSettings};
use pwlctl_sim::solver::RunStatus;
use pwlctl_sim::trace::Trace;
use pwlctl_studies::output::Provenance;
use serde::Serialize;

use crate::closed_loop::{LoopRun, run_loop};
use crate::elf::{Footprint, footprint};
use crate::proto::{self, Bye, ToEncode};
use crate::target::{self, Hello, PilController, PilError, Sizes, Target};

/// Options of a PIL run.
#[derive(Debug, Clone)]
pub struct PilOptions {
    /// How long to wait for any answer of the target.
    pub timeout: Duration,
    /// A firmware ELF to use instead of building one (it must have the scenario's sizes and
    /// kind).
    pub elf: Option<PathBuf>,
}

impl Default for PilOptions {
    fn default() -> Self {
        Self {
            timeout: Duration::from_secs(20),
            elf: None,
        }
    }
}

/// Minimum, mean and maximum of a per-step figure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    /// Smallest.
    pub min: f64,
    /// Mean.
    pub mean: f64,
    /// Largest.
    pub max: f64,
}

impl Stats {
    /// The statistics of `v` (`None` when empty).
    pub fn of(v: &[f64]) -> Option<Self> {
        if v.is_empty() {
            return None;
        }
        let (mut min, mut max, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
        for &x in v {
            min = min.min(x);
            max = max.max(x);
            sum += x;
        }
        Some(Self {
            min,
            mean: sum / v.len() as f64,
            max,
        })
    }
}

/// The first differences between the target's and the host's outputs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Mismatch {
    /// Sample index.
    pub k: usize,
    /// What differs, with both values.
    pub what: String,
}

/// The target against the host's `f32` controller.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HostF32Comparison {
    /// Samples compared in lock-step (same inputs to both).
    pub samples: usize,
    /// Samples whose outputs differ in any bit (u, u_pid, u_mrac, regions, stage, hand-over,
    /// criterion, or the refusal).
    pub mismatches: usize,
    /// The first few differences.
    pub first: Vec<Mismatch>,
    /// Whether an independent closed-loop run of the host's `f32` controller gives the same
    /// trace (every `u` and `x` bit for bit, the same status).
    pub closed_loop_identical: bool,
}

/// The `f32` target run against the `f64` simulation (`pwlctl_sim::runner::run`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct F64Comparison {
    /// Samples compared (the shorter of the two traces).
    pub samples: usize,
    /// Largest `|u_target - u_f64|`.
    pub max_abs_u: f64,
    /// Largest `|u_f64|` (scale of the above).
    pub max_u: f64,
    /// Largest `|x_j,target - x_j,f64|` per state.
    pub max_abs_x: Vec<f64>,
    /// Samples whose plant region or stage differ.
    pub region_or_stage_differences: usize,
    /// Hand-over times of the target run (s, region 1-based).
    pub handovers_target: Vec<(f64, usize)>,
    /// Hand-over times of the `f64` run.
    pub handovers_f64: Vec<(f64, usize)>,
    /// Status of the `f64` run.
    pub status_f64: RunStatus,
}

/// The target's stack peaks, found by painting (see `firmware/pil`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct StackReport {
    /// Peak depth while stepping (bytes below the initial stack pointer).
    pub stack_step: u32,
    /// Peak depth while receiving and building the configuration (bytes).
    pub stack_config: u32,
    /// Size of the stack region (bytes).
    pub stack_size: u32,
    /// Samples the target stepped.
    pub steps: u32,
}

impl From<Bye> for StackReport {
    fn from(b: Bye) -> Self {
        Self {
            stack_step: b.stack_step,
            stack_config: b.stack_config,
            stack_size: b.stack_size,
            steps: b.steps,
        }
    }
}

/// Everything a PIL run produced.
#[derive(Debug, Clone, Serialize)]
pub struct PilRun {
    /// The scenario's name.
    pub scenario: String,
    /// The controller run.
    pub controller: ControllerKind,
    /// The firmware's capacities.
    pub sizes: Sizes,
    /// The firmware.
    pub elf: PathBuf,
    /// Its flash and RAM.
    pub footprint: Option<Footprint>,
    /// Bytes of the encoded configuration.
    pub config_bytes: usize,
    /// Size of the sampled controller (configuration and state) on the target (bytes).
    pub controller_bytes: u32,
    /// The target run's trace (plant in `f64`, controller on the target).
    #[serde(skip)]
    pub trace: Trace,
    /// Why the run ended.
    pub status: RunStatus,
    /// The controller's refusal that ended it, if one did.
    pub refusal: Option<String>,
    /// Instructions of every step, as the target counted them.
    #[serde(skip)]
    pub instructions_per_step: Vec<u32>,
    /// The instruction counter's calibration (see `docs/firmware.md`).
    pub counter: Hello,
    /// Instructions per step.
    pub instructions: Option<Stats>,
    /// Stack peaks (painted) and samples stepped, as the target reported them.
    pub stack: StackReport,
    /// The target against the host's `f32` controller.
    pub host_f32: HostF32Comparison,
    /// The target against the `f64` simulation.
    pub vs_f64: Option<F64Comparison>,
    /// Wall-clock time of the session (s), without the firmware build.
    pub wall_s: f64,
}

impl PilRun {
    /// A few lines for a terminal.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "PIL {} / {}: {} samples on the target (Cortex-M4F, QEMU mps2-an386, N={} L={} H={}), \
             status {:?}, {:.2} s\n",
            self.scenario,
            self.controller.as_str(),
            self.trace.len(),
            self.sizes.n,
            self.sizes.l,
            self.sizes.h,
            self.status,
            self.wall_s
        );
        let h = &self.host_f32;
        s += &format!(
            "  vs host f32: {} of {} samples differ{}; closed-loop trace identical: {}\n",
            h.mismatches,
            h.samples,
            if h.mismatches == 0 {
                " (bit-identical)"
            } else {
                ""
            },
            h.closed_loop_identical
        );
        for m in &h.first {
            s += &format!("    k = {}: {}\n", m.k, m.what);
        }
        if let Some(i) = &self.instructions {
            s += &format!(
                "  instructions per step: min {:.0}, mean {:.1}, max {:.0} (counter check: {} for {})\n",
                i.min, i.mean, i.max, self.counter.check_counted, self.counter.check_true
            );
        }
        s += &format!(
            "  stack peak: {} B while stepping, {} B while configuring (of {} B); the controller is {} B, its configuration {} B on the wire\n",
            self.stack.stack_step,
            self.stack.stack_config,
            self.stack.stack_size,
            self.controller_bytes,
            self.config_bytes
        );
        if let Some(f) = &self.footprint {
            s += &format!(
                "  footprint: flash {} B (text {} + rodata {} + data {}), static RAM {} B (data {} + bss {})\n",
                f.flash(),
                f.text,
                f.rodata,
                f.data,
                f.ram(),
                f.data,
                f.bss
            );
        }
        if let Some(c) = &self.vs_f64 {
            s += &format!(
                "  vs f64 simulation: max |du| {:.3e} (max |u| {:.3e}), max |dx| {:?}, {} samples with another region or stage\n",
                c.max_abs_u,
                c.max_u,
                c.max_abs_x
                    .iter()
                    .map(|v| format!("{v:.3e}"))
                    .collect::<Vec<_>>(),
                c.region_or_stage_differences
            );
        }
        s
    }

    /// Writes `trace.csv` (the usual trace; `xm`, `e` are NaN, see
    /// [`crate::closed_loop`]), `instructions.csv` (`k,t,instructions`) and `pil.json`
    /// (everything else) into `dir`. This `pil.json` has no `provenance`: the `pwlctl-pil`
    /// tool writes with [`Self::write_with_provenance`], and `pwlctl run --pil` adds it.
    ///
    /// # Errors
    /// I/O errors.
    pub fn write(&self, dir: &Path) -> Result<(), PilError> {
        self.write_json(
            dir,
            serde_json::to_string_pretty(self).map_err(std::io::Error::other)?,
        )
    }

    /// [`Self::write`], with `provenance` in `pil.json` under the key `provenance` (as every
    /// JSON output of the `pwlctl` CLI has it: [`Provenance::attach`]).
    ///
    /// # Errors
    /// I/O errors.
    pub fn write_with_provenance(
        &self,
        dir: &Path,
        provenance: &Provenance,
    ) -> Result<(), PilError> {
        let doc = self.json_with_provenance(provenance)?;
        self.write_json(
            dir,
            serde_json::to_string_pretty(&doc).map_err(std::io::Error::other)?,
        )
    }

    /// The document of `pil.json` with `provenance` attached.
    ///
    /// # Errors
    /// A value serde cannot represent (none of `PilRun`'s), as an I/O error.
    pub fn json_with_provenance(
        &self,
        provenance: &Provenance,
    ) -> Result<serde_json::Value, PilError> {
        let doc = serde_json::to_value(self).map_err(std::io::Error::other)?;
        Ok(provenance.attach(doc))
    }

    /// Writes `trace.csv`, `instructions.csv` and `json` as `pil.json` into `dir`.
    fn write_json(&self, dir: &Path, json: String) -> Result<(), PilError> {
        std::fs::create_dir_all(dir)?;
        let f = std::io::BufWriter::new(std::fs::File::create(dir.join("trace.csv"))?);
        self.trace.write_csv(f, &[])?;
        let mut s = String::from("k,t,instructions\n");
        for (k, i) in self.instructions_per_step.iter().enumerate() {
            let time = self.trace.t().get(k).copied().unwrap_or(f64::NAN);
            s += &format!("{k},{time},{i}\n");
        }
        std::fs::write(dir.join("instructions.csv"), s)?;
        std::fs::write(dir.join("pil.json"), json + "\n")?;
        Ok(())
    }
}

/// The scenario with its solver replaced by the `sampled` one (`method = "rk4"`, `substeps`
/// plant steps per sample), for scenarios written for the joint solver (the paper's presets).
///
/// # Errors
/// As [`Scenario::with_overrides`].
pub fn sampled_variant(sc: &Scenario, substeps: usize) -> Result<Scenario, ScenarioError> {
    sc.with_overrides(&[
        ("simulation.solver".into(), toml::Value::from("sampled")),
        ("simulation.method".into(), toml::Value::from("rk4")),
        (
            "simulation.substeps".into(),
            toml::Value::from(i64::try_from(substeps).unwrap_or(1)),
        ),
    ])
}

/// The sizes the firmware needs for controller `kind` of `sc`, and the encoded configuration of
/// the host's `f32` controller (the very object the host compares with).
///
/// # Errors
/// A [`ScenarioError`] when the controller cannot be built.
pub fn encode(
    sc: &Scenario,
    kind: ControllerKind,
    method: Method,
) -> Result<(Sizes, Vec<u8>), ScenarioError> {
    fn go<const N: usize>(
        sc: &Scenario,
        kind: ControllerKind,
        method: Method,
    ) -> Result<(Sizes, Vec<u8>), ScenarioError> {
        let ctl = build::controller::<f32, N>(sc, kind)?;
        let (rm, enc) = match &ctl {
            Controller::Pid(c) => (c.reference_model(), ToEncode::Pid(c)),
            Controller::Mrac(c) => (c.reference_model(), ToEncode::Mrac(c)),
            Controller::Switch(c) => (c.reference_model(), ToEncode::Switch(c)),
        };
        let sizes = Sizes {
            n: N,
            l: rm.partition().count(),
            h: proto::halfspaces_needed(rm.partition()),
        };
        let mut buf = vec![0u8; proto::MAX_PAYLOAD];
        let len = proto::encode_config(enc, method, &mut buf).ok_or_else(|| {
            sc.error(
                "controller",
                format!(
                    "the configuration does not fit the {} bytes of a frame",
                    proto::MAX_PAYLOAD
                ),
            )
        })?;
        buf.truncate(len);
        Ok((sizes, buf))
    }
    dispatch_n!(sc.n, go(sc, kind, method))
}

fn method_of(sc: &Scenario) -> Result<Method, ScenarioError> {
    match sc.simulation.solver {
        SolverSettings::Sampled { method, .. } => Ok(method),
        s => Err(sc.error(
            "simulation.solver",
            format!(
                "processor-in-the-loop runs scenarios with the `sampled` solver, this one has \
                 `{}` (a sampled variant: `pwlctl_pil::sampled_variant`, `pwlctl-pil \
                 --as-sampled SUBSTEPS`)",
                s.name()
            ),
        )),
    }
}

fn describe(a: &Result<ControlOutput<f32>, ControlError>) -> String {
    match a {
        Ok(o) => format!(
            "u={:e} u_pid={:e} u_mrac={:e} region={} ref_region={} stage={:?} handover={} criterion={:?}",
            o.u, o.u_pid, o.u_mrac, o.region, o.ref_region, o.stage, o.handover, o.criterion
        ),
        Err(e) => format!("refused: {e}"),
    }
}

fn same(
    a: &Result<ControlOutput<f32>, ControlError>,
    b: &Result<ControlOutput<f32>, ControlError>,
) -> bool {
    match (a, b) {
        (Ok(a), Ok(b)) => {
            a.u.to_bits() == b.u.to_bits()
                && a.u_pid.to_bits() == b.u_pid.to_bits()
                && a.u_mrac.to_bits() == b.u_mrac.to_bits()
                && a.region == b.region
                && a.ref_region == b.ref_region
                && a.stage == b.stage
                && a.handover == b.handover
                && a.criterion.map(f32::to_bits) == b.criterion.map(f32::to_bits)
        }
        (Err(a), Err(b)) => a == b,
        _ => false,
    }
}

/// The target and the host's controller stepped together on the same inputs; the target's
/// output drives the loop, every output pair is compared bit for bit.
pub struct Lockstep<'a> {
    /// The controller whose outputs drive the loop (the target).
    pub target: &'a mut dyn SampledController<f32>,
    /// The reference (the host's `f32` controller).
    pub host: Box<dyn SampledController<f32>>,
    /// Samples stepped.
    pub k: usize,
    /// Samples whose outputs differ.
    pub mismatches: usize,
    /// The first five differences.
    pub first: Vec<Mismatch>,
}

impl<'a> Lockstep<'a> {
    /// `target` checked against `host`.
    pub fn new(
        target: &'a mut dyn SampledController<f32>,
        host: Box<dyn SampledController<f32>>,
    ) -> Self {
        Self {
            target,
            host,
            k: 0,
            mismatches: 0,
            first: Vec::new(),
        }
    }
}

impl SampledController<f32> for Lockstep<'_> {
    fn states(&self) -> usize {
        self.target.states()
    }

    fn step(&mut self, r: f32, x: &[f32], dt: f32) -> Result<ControlOutput<f32>, ControlError> {
        let t = self.target.step(r, x, dt);
        let h = self.host.step(r, x, dt);
        if !same(&t, &h) {
            self.mismatches += 1;
            if self.first.len() < 5 {
                self.first.push(Mismatch {
                    k: self.k,
                    what: format!("target {} / host {}", describe(&t), describe(&h)),
                });
            }
        }
        self.k += 1;
        t
    }

    fn reset(&mut self) {
        self.target.reset();
        self.host.reset();
    }
}

fn compare_f64(target: &LoopRun, f64run: &pwlctl_sim::solver::RunResult) -> F64Comparison {
    let a: Vec<_> = target.trace.iter().collect();
    let b: Vec<_> = f64run.trace.iter().collect();
    let n = target.trace.n;
    let mut c = F64Comparison {
        samples: a.len().min(b.len()),
        max_abs_u: 0.0,
        max_u: 0.0,
        max_abs_x: vec![0.0; n],
        region_or_stage_differences: 0,
        handovers_target: target.trace.handovers(),
        handovers_f64: f64run.trace.handovers(),
        status_f64: f64run.status.clone(),
    };
    for (s, r) in a.iter().zip(&b) {
        c.max_abs_u = c.max_abs_u.max((s.u - r.u).abs());
        c.max_u = c.max_u.max(r.u.abs());
        for (j, m) in c.max_abs_x.iter_mut().enumerate() {
            *m = m.max((s.x[j] - r.x[j]).abs());
        }
        if s.region != r.region || s.stage != r.stage {
            c.region_or_stage_differences += 1;
        }
    }
    c
}

fn identical(a: &LoopRun, b: &LoopRun) -> bool {
    a.status == b.status
        && a.trace.len() == b.trace.len()
        && a.trace.iter().zip(b.trace.iter()).all(|(s, r)| {
            s.u.to_bits() == r.u.to_bits()
                && s.x.iter().zip(r.x).all(|(p, q)| p.to_bits() == q.to_bits())
        })
}

/// Runs controller `kind` of the sampled scenario `sc` on the target (QEMU), the plant simulated
/// by `pwlctl-sim`: builds the firmware for the scenario's sizes (cached per size and kind),
/// sends the host's validated `f32` configuration, runs the closed loop with the host's `f32`
/// controller in lock-step, then compares with the `f64` simulation. What `pwlctl run
/// SCENARIO --pil` calls.
///
/// # Errors
/// [`PilError::Scenario`] for a scenario that is not `sampled` or whose controller cannot be
/// built, [`PilError::Unsupported`] for sizes the firmware does not take,
/// [`PilError::QemuMissing`] without QEMU, [`PilError::Build`], [`PilError::Link`],
/// [`PilError::Refused`].
pub fn run_pil(sc: &Scenario, kind: ControllerKind, opts: &PilOptions) -> Result<PilRun, PilError> {
    // The configuration protocol carries no hysteresis band: refuse rather than run the target
    // without the band the host's controller has.
    if sc.hysteresis > 0.0 {
        return Err(PilError::Unsupported(format!(
            "regions.hysteresis = {} is not sent to the target (its configuration protocol has \
             no band); run without --pil, or with hysteresis = 0",
            sc.hysteresis
        )));
    }
    let method = method_of(sc)?;
    let (sizes, config) = encode(sc, kind, method)?;
    let sizes = sizes.check()?;
    let elf = match &opts.elf {
        Some(p) => p.clone(),
        None => target::build_firmware(sizes, &[kind.as_str()])?,
    };
    let t0 = Instant::now();
    let tgt = Target::start(&elf, opts.timeout)?;
    let hello = tgt.hello;
    if hello.sizes != sizes {
        return Err(PilError::Unsupported(format!(
            "the firmware {} is built for N={} L={} H={}, the scenario needs N={} L={} H={}",
            elf.display(),
            hello.sizes.n,
            hello.sizes.l,
            hello.sizes.h,
            sizes.n,
            sizes.l,
            sizes.h
        )));
    }
    let mut pil = PilController::configure(tgt, sc.n, &config)?;
    let host = build::sampled_controller::<f32>(sc, kind, method)?;
    let mut ls = Lockstep::new(&mut pil, host);
    let run = run_loop::<f32>(sc, &mut ls)?;
    let (samples, mismatches, first) = (ls.k, ls.mismatches, ls.first);
    let counts = std::mem::take(&mut pil.instructions);
    let pil_bytes = pil.controller_bytes;
    let stack = pil.finish()?;
    let wall_s = t0.elapsed().as_secs_f64();

    let mut host2 = build::sampled_controller::<f32>(sc, kind, method)?;
    let host_run = run_loop::<f32>(sc, host2.as_mut())?;
    let f64run = pwlctl_sim::runner::run(sc, kind)?;
    let instr: Vec<f64> = counts.iter().map(|i| f64::from(*i)).collect();
    Ok(PilRun {
        scenario: sc.name.clone(),
        controller: kind,
        sizes,
        footprint: footprint(&elf).ok(),
        config_bytes: config.len(),
        controller_bytes: pil_bytes,
        elf,
        status: run.status.clone(),
        refusal: run.refusal.map(|e| e.to_string()),
        instructions: Stats::of(&instr),
        instructions_per_step: counts,
        counter: hello,
        stack: stack.into(),
        host_f32: HostF32Comparison {
            samples,
            mismatches,
            first,
            closed_loop_identical: identical(&run, &host_run),
        },
        vs_f64: Some(compare_f64(&run, &f64run)),
        trace: run.trace,
        wall_s,
    })
}

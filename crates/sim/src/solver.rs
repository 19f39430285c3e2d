//! Execution semantics: how plant and controller are stepped together.
//!
//! * [`Solver::JointRk4`] (the paper's, used by the presets): at each sample `t_k = k dt` the
//!   plant region, the controller's discrete logic and `r(t_k+)` are decided and frozen over
//!   `[t_k, t_k + dt)`; plant and controller continuous states take one classical RK4 step of
//!   `h = dt` together, with `u` evaluated inside every RK4 stage (a continuous-time
//!   controller).
//! * [`Solver::Sampled`]: the sampled-data controller of the target ([`Sampled::step`]): `u` is
//!   held over the period (zero-order hold) while the controller advances by its own
//!   discretisation and the plant by `substeps` RK4 steps.
//! * [`Solver::Adaptive`]: the joint semantics with an embedded Dormand-Prince 5(4) solver whose
//!   plant region changes at the located boundary crossing instead of at the next sample (the
//!   controller's discrete logic still runs at the samples). Crossings are located by
//!   re-stepping from the step's start to the time where the region's margin is zero
//!   (Illinois regula falsi on the step size, to `1e-13` s). With [`Switching::Located`] every
//!   region change (the plant's and the controller's, [`Block::event_margin`]) is located, steps
//!   span samples and the trace is read from the dense output (module `located`).
//!
//! The logged `u(t_k)` and `r(t_k)` use the state and `r` at `t_k`.

use nalgebra::SVector;
use pwlctl_core::block::{Block, Continuous, Method, Sampled, joint_derivative};
use pwlctl_core::region::Partition;

use crate::build::{ControlError, ControlOutput, SampledController};
use crate::chatter::{ChatterReport, ChatterSettings, CrossingStop, MAX_KEPT_CROSSINGS};
use crate::plant::{BLOWUP, FixedPlant, MAX_PLANT_SIGNALS, PlantStop, PwlSampled, SampledPlant};
use crate::signal::Signal;
use crate::trace::{Ident, Recorder, Sample, Trace};

mod located;

/// Where the adaptive solver changes the controller's regions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Switching {
    /// The plant's region changes at the located crossing; the controller's discrete logic
    /// (its regions, the reference model's region, `P_i`) runs at the samples only.
    #[default]
    Sampled,
    /// Every region change (the plant's, the controller's view of the plant, the reference
    /// model's) is located as an event and the controller's discrete logic runs there; steps
    /// span samples and stop at one only where discrete logic needs it; the trace is read from
    /// the dense output.
    Located,
}

impl Switching {
    /// The name used in scenario files.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Sampled => "sampled",
            Self::Located => "located",
        }
    }
}

/// The default step budget of the adaptive solver (`simulation.max_steps`).
pub const DEFAULT_MAX_STEPS: u64 = 10_000_000;

/// The adaptive solver (`switching = "sampled"`) ends a run with
/// [`RunStatus::StepSizeUnderflow`] after this many steps (accepted and rejected) in one sample
/// interval: a guard against a step size that shrinks without reaching its floor. A sliding
/// mode ends earlier, with [`RunStatus::Chattering`] after `simulation.max_crossings`
/// crossings.
pub const MAX_STEPS_PER_SAMPLE: usize = 1_000_000;

/// How plant and controller are integrated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solver {
    /// Fixed-step joint RK4 (the presets).
    JointRk4,
    /// Sampled-data controller with zero-order hold.
    Sampled {
        /// The controller's discretisation.
        method: Method,
        /// RK4 steps of the plant per sample (>= 1).
        substeps: usize,
    },
    /// Adaptive Dormand-Prince 5(4) with located plant-region crossings.
    Adaptive {
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance.
        atol: f64,
        /// Which region changes are located.
        switching: Switching,
        /// The most DP steps (accepted, rejected and location trials) a run may take.
        max_steps: u64,
    },
}

/// Why a run ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum RunStatus {
    /// Reached the horizon.
    Completed,
    /// A state became non-finite (or exceeded 1e150) at time `t`: the closed loop diverged.
    Diverged {
        /// Time of the last finite sample (s).
        t: f64,
    },
    /// A state lies in no region at time `t`: the plant state, the plant state as the
    /// controller classifies it, or the reference model's state `x_m` (`state` says which).
    OutsidePartition {
        /// Time (s).
        t: f64,
        /// Which state lies in no region.
        state: OutsideState,
        /// Its value at `t`.
        x: Vec<f64>,
        /// The region (1-based) it was in at the sample before, if there was one (`None` at
        /// `t = 0`: its initial value lies in no region).
        left: Option<usize>,
        /// Per region, the half-space that excludes the state most (empty where the solver did
        /// not know the partition).
        violated: Vec<Violation>,
    },
    /// The adaptive solver's step size fell below its floor (`1e-14` s, relative), or it took
    /// more than [`MAX_STEPS_PER_SAMPLE`] steps in one sample interval (a stiff system), or a
    /// plant's own solver failed (step size underflow or step budget used up).
    StepSizeUnderflow {
        /// Time (s).
        t: f64,
    },
    /// More events than allowed in one sample interval: the adaptive solver located more than
    /// `simulation.max_crossings` plant region crossings (a sliding mode along a boundary;
    /// where is in the run's chattering report), or a plant located more events than its guard
    /// allows (end-stop chattering: more than 200 for the subsea actuator, §5.3 of its
    /// specification).
    Chattering {
        /// When it stopped (s): the start of the interval for a plant's events, the last
        /// located crossing for the adaptive solver (the interval's start is in
        /// `chatter.stop.t_sample`).
        t: f64,
        /// Events (crossings) located in it.
        events: usize,
    },
    /// The adaptive solver used its step budget (`simulation.max_steps`) before the horizon.
    BudgetExhausted {
        /// Time reached (s).
        t: f64,
        /// Steps taken.
        steps: u64,
    },
    /// A continuous state of the controller other than `x_m` (adaptive parameters, PID
    /// integrator or derivative filter, identifier) or its control `u` became NaN or infinite
    /// while the plant and `x_m` stayed finite; `what` names it.
    NonFinite {
        /// Time of the last finite sample (s).
        t: f64,
        /// What became non-finite (`"adaptive parameters F, K"`, `"PID integrator"`, ...).
        what: &'static str,
    },
}

/// Which state lies in no region when a run stops with [`RunStatus::OutsidePartition`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OutsideState {
    /// The plant state `x` lies in none of the plant's regions.
    Plant,
    /// The plant state lies in a plant region but in none of the controller's regions.
    Controller,
    /// The reference model's state `x_m` lies in no region (it picks the model's region with
    /// `reference_model.source = "reference"`; it starts at 0).
    ReferenceModel,
}

impl OutsideState {
    /// The name used in `summary.json` (`plant`, `controller`, `reference_model`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Plant => "plant",
            Self::Controller => "controller",
            Self::ReferenceModel => "reference_model",
        }
    }
}

/// The half-space `H_k x <= h_k` of a region that excludes a state most.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Violation {
    /// The region (1-based).
    pub region: usize,
    /// The half-space of that region (1-based, in file order).
    pub halfspace: usize,
    /// `H_k x - h_k > 0`: how far the state lies beyond that half-space's bound.
    pub excess: f64,
}

/// Per region (each a list of half-spaces `(row, rhs)`, as [`crate::scenario::Scenario`]'s
/// `regions`), the half-space that `x` violates most; a region that contains `x` has none.
pub fn violations(regions: &[Vec<(Vec<f64>, f64)>], x: &[f64]) -> Vec<Violation> {
    let mut out = Vec::new();
    for (i, region) in regions.iter().enumerate() {
        let mut worst: Option<(usize, f64)> = None;
        for (k, (row, rhs)) in region.iter().enumerate() {
            let dot: f64 = row.iter().zip(x).map(|(a, b)| a * b).sum();
            let excess = dot - rhs;
            // A NaN state is outside every half-space.
            if (excess > 0.0 || excess.is_nan()) && worst.is_none_or(|(_, w)| excess > w) {
                worst = Some((k, excess));
            }
        }
        if let Some((k, excess)) = worst {
            out.push(Violation {
                region: i + 1,
                halfspace: k + 1,
                excess,
            });
        }
    }
    out
}

/// The half-spaces of `partition` as `(row, rhs)` lists, one per region in use.
pub fn halfspaces<const N: usize, const L: usize, const H: usize>(
    partition: &Partition<f64, N, L, H>,
) -> Vec<Vec<(Vec<f64>, f64)>> {
    partition
        .regions()
        .iter()
        .map(|r| {
            (0..r.len())
                .map(|k| (r.rows().row(k).iter().copied().collect(), r.rhs()[k]))
                .collect()
        })
        .collect()
}

/// The [`RunStatus::OutsidePartition`] of `state` with value `x` at `t`, explained against
/// `partition`; `left` is the (1-based) region of the sample before.
pub(crate) fn outside<const N: usize, const L: usize, const H: usize>(
    t: f64,
    state: OutsideState,
    x: &[f64],
    left: Option<usize>,
    partition: &Partition<f64, N, L, H>,
) -> RunStatus {
    RunStatus::OutsidePartition {
        t,
        state,
        x: x.to_vec(),
        left,
        violated: violations(&halfspaces(partition), x),
    }
}

/// The reference model's state `x_m` the controller holds (its output's `x_m`, evaluated at
/// `(r, x)` without any discrete update).
pub(crate) fn reference_state<B: Block<f64, N>, const N: usize>(
    block: &B,
    cont: &B::Cont,
    disc: &B::Disc,
    r: f64,
    x: &SVector<f64, N>,
) -> SVector<f64, N> {
    let ev = block.eval(cont, disc, r, x);
    block.output(cont, disc, r, x, &ev).xm
}

impl RunStatus {
    /// The status as named in `summary.json` and `runs.csv` (`completed`, `diverged`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Completed => "completed",
            Self::Diverged { .. } => "diverged",
            Self::OutsidePartition { .. } => "outside_partition",
            Self::StepSizeUnderflow { .. } => "step_size_underflow",
            Self::Chattering { .. } => "chattering",
            Self::BudgetExhausted { .. } => "budget_exhausted",
            Self::NonFinite { .. } => "non_finite",
        }
    }

    /// When the run ended early, the time of its last sample (s); `None` when it completed.
    pub fn t(&self) -> Option<f64> {
        match *self {
            Self::Completed => None,
            Self::Diverged { t }
            | Self::OutsidePartition { t, .. }
            | Self::StepSizeUnderflow { t }
            | Self::Chattering { t, .. }
            | Self::BudgetExhausted { t, .. }
            | Self::NonFinite { t, .. } => Some(t),
        }
    }
}

/// What in a controller's output (or its whole continuous state, `cont_finite`) is NaN or
/// infinite, first in the order the control law uses them; `None` when everything is finite.
pub fn non_finite_part<const N: usize>(
    out: &pwlctl_core::Output<f64, N>,
    cont_finite: bool,
) -> Option<&'static str> {
    let fin = |v: f64| v.is_finite();
    if let Some((f, k)) = &out.params
        && !(f.iter().all(|v| fin(*v)) && fin(*k))
    {
        return Some("adaptive parameters F, K");
    }
    if !fin(out.u_i) {
        return Some("PID integrator");
    }
    if !fin(out.u_d) {
        return Some("PID derivative filter");
    }
    if let Some(id) = &out.ident
        && !(id.a.iter().all(|v| fin(*v)) && fin(id.b) && fin(id.xn_hat))
    {
        return Some("identifier estimate");
    }
    if !fin(out.u) {
        return Some("control u");
    }
    if !cont_finite {
        return Some("controller state (a parameter or integrator of another region)");
    }
    None
}

/// An event a plant located between samples (end-stop contacts, sharp-law region changes).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PlantEvent {
    /// Time (s).
    pub t: f64,
    /// What happened (`close_impact`, `open_separation`, `region_up`, ...).
    pub kind: &'static str,
}

/// A plant region change located by the adaptive solver.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Crossing {
    /// Crossing time (s).
    pub t: f64,
    /// Region left (1-based).
    pub from: usize,
    /// Region entered (1-based).
    pub to: usize,
}

/// How a run ended, without its samples (they went to a [`Recorder`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunEnd {
    /// Why it ended.
    pub status: RunStatus,
    /// The controller's refusal that ended a sampled run, if one did (a lost link to a target,
    /// a measurement it refused).
    #[serde(skip)]
    pub refusal: Option<ControlError>,
    /// Plant region crossings located between samples (adaptive solver only; the first
    /// [`crate::chatter::MAX_KEPT_CROSSINGS`], all counted in `chatter.located_crossings`).
    pub crossings: Vec<Crossing>,
    /// Events a plant located between samples (the subsea actuator's contacts), in order.
    pub events: Vec<PlantEvent>,
    /// Region changes and chattering ([`crate::chatter`]): the solvers fill in the located
    /// crossings and where a sliding mode stopped them, the runner the per-sample counts.
    pub chatter: ChatterReport,
}

/// The result of a run recorded in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// The samples.
    pub trace: Trace,
    /// Why it ended.
    pub status: RunStatus,
    /// Plant region crossings located between samples (adaptive solver only; the first
    /// [`crate::chatter::MAX_KEPT_CROSSINGS`], all counted in `chatter.located_crossings`).
    pub crossings: Vec<Crossing>,
    /// Events a plant located between samples (the subsea actuator's contacts), in order.
    pub events: Vec<PlantEvent>,
    /// Region changes and chattering ([`crate::chatter`]): the solvers fill in the located
    /// crossings and where a sliding mode stopped them, the runner the per-sample counts.
    pub chatter: ChatterReport,
}

impl RunResult {
    /// A result from the run's end and its recorded trace.
    pub fn new(trace: Trace, end: RunEnd) -> Self {
        Self {
            trace,
            status: end.status,
            crossings: end.crossings,
            events: end.events,
            chatter: end.chatter,
        }
    }
}

/// What a run needs besides the controller.
#[derive(Debug, Clone)]
pub struct RunSpec<'a, const N: usize, const L: usize, const H: usize> {
    /// The plant.
    pub plant: FixedPlant<N, L>,
    /// The plant's regions.
    pub partition: Partition<f64, N, L, H>,
    /// The reference signal.
    pub signal: &'a Signal,
    /// Initial plant state.
    pub x0: SVector<f64, N>,
    /// Sample period (s).
    pub dt: f64,
    /// Number of samples after `t = 0` (the trace has `steps + 1` rows).
    pub steps: usize,
    /// The semantics.
    pub solver: Solver,
    /// Whether the controller's regions are `partition` itself, with the plant's
    /// classification ([`Partition::classify`]): the joint solvers then hand the plant's
    /// region to [`Block::sample_in`] instead of having the controller classify `x` again.
    pub shared_partition: bool,
}

/// Every entry finite and below [`BLOWUP`] in magnitude: `|v| < BLOWUP` alone, which is false
/// for a NaN and for an infinity.
#[inline]
pub(crate) fn finite<const N: usize>(x: &SVector<f64, N>) -> bool {
    x.iter().all(|v| v.abs() < BLOWUP)
}

/// The sample the recorders see, borrowed from the output of the core's controller.
pub(crate) fn sample<'a, const N: usize>(
    t: f64,
    r: f64,
    x: &'a SVector<f64, N>,
    out: &'a pwlctl_core::Output<f64, N>,
) -> Sample<'a> {
    Sample {
        t,
        r,
        region: out.region + 1,
        ref_region: out.ref_region + 1,
        stage: out.stage,
        handover: out.handover,
        u: out.u,
        u_pid: out.u_pid_sat,
        u_mrac: out.u_mrac,
        blend: out.blend,
        criterion: out.criterion,
        x: x.as_slice(),
        xm: out.xm.as_slice(),
        e: out.e.as_slice(),
        params: out.params.as_ref().map(|(f, k)| (f.as_slice(), *k)),
        xhat: out.x_hat.as_ref().map(|v| v.as_slice()),
        ident: out.ident.as_ref().map(|i| Ident {
            a: i.a.as_slice(),
            b: i.b,
            xn_hat: i.xn_hat,
        }),
        plant: &[],
    }
}

/// Runs `block` on the plant of `spec`, recording every sample in a [`Trace`].
pub fn run<B: Block<f64, N>, const N: usize, const L: usize, const H: usize>(
    block: &B,
    spec: &RunSpec<'_, N, L, H>,
) -> RunResult {
    let mut trace = Trace::with_capacity(N, spec.steps + 1, &[]);
    let end = run_with(block, spec, &mut trace);
    RunResult::new(trace, end)
}

/// Runs `block` on the plant of `spec`, handing every sample to `rec`.
pub fn run_with<B: Block<f64, N>, const N: usize, const L: usize, const H: usize>(
    block: &B,
    spec: &RunSpec<'_, N, L, H>,
    rec: &mut impl Recorder,
) -> RunEnd {
    run_with_chatter(block, spec, &ChatterSettings::default(), rec)
}

/// [`run_with`] with the chattering settings `chatter` (the adaptive solvers' limit of located
/// crossings per sample interval, `simulation.max_crossings`).
pub fn run_with_chatter<B: Block<f64, N>, const N: usize, const L: usize, const H: usize>(
    block: &B,
    spec: &RunSpec<'_, N, L, H>,
    chatter: &ChatterSettings,
    rec: &mut impl Recorder,
) -> RunEnd {
    let max_x = chatter.max_crossings;
    // The fixed-step and the adaptive sampled joint loops take `rec` as it is, so that a study's
    // recorder is inlined into them (the per-sample cost of `robustness` and `sweep`). The
    // located and the sampled loops, which spend far more a sample, call it through `dyn`: one
    // instantiation of each per controller and size instead of one per recorder type, which
    // keeps the binary and its build time small.
    match spec.solver {
        Solver::JointRk4 => run_joint(block, spec, None, rec),
        Solver::Adaptive {
            rtol,
            atol,
            switching: Switching::Sampled,
            max_steps,
        } => run_joint(block, spec, Some((rtol, atol, max_steps, max_x)), rec),
        Solver::Adaptive {
            rtol,
            atol,
            switching: Switching::Located,
            max_steps,
        } => located::run_located(
            block,
            spec,
            rtol,
            atol,
            (max_steps, max_x),
            &mut dyn_recorder(rec),
        ),
        Solver::Sampled { method, substeps } => {
            let mut plant = PwlSampled {
                plant: spec.plant,
                partition: spec.partition,
                x: spec.x0,
                substeps,
            };
            let mut ctl = Sampled::new(block, method);
            let mut end = run_sampled_with(
                &mut ctl,
                &mut plant,
                spec.signal,
                spec.dt,
                spec.steps,
                &mut dyn_recorder(rec),
            );
            explain_outside(&mut end.status, &halfspaces(&spec.partition), true);
            end
        }
    }
}

/// `rec` as a trait object (see [`run_with_chatter`]).
fn dyn_recorder(rec: &mut impl Recorder) -> &mut dyn Recorder {
    rec
}

fn run_joint<B: Block<f64, N>, const N: usize, const L: usize, const H: usize>(
    block: &B,
    spec: &RunSpec<'_, N, L, H>,
    adaptive: Option<(f64, f64, u64, usize)>,
    rec: &mut impl Recorder,
) -> RunEnd {
    let mut used: u64 = 0;
    let mut chatter = ChatterReport::default();
    let (mut cont, mut disc) = block.initial();
    let mut x = spec.x0;
    let mut crossings = Vec::new();
    let mut status = RunStatus::Completed;
    let mut h_next = spec.dt;
    let mut held = HeldSignal::new(spec.signal);
    // The plant's and the reference model's regions at the last recorded sample (1-based).
    let mut prev: Option<(usize, usize)> = None;
    for k in 0..=spec.steps {
        let t = k as f64 * spec.dt;
        let (r_k, r) = held.at(spec.signal, t);
        let Some(mut ip) = spec.partition.classify(&x) else {
            let left = prev.map(|p| p.0);
            status = outside(t, OutsideState::Plant, x.as_slice(), left, &spec.partition);
            break;
        };
        // With the plant's regions shared, the controller's classification of `x` is `ip`.
        let sampled = if spec.shared_partition {
            block.sample_in(&mut cont, &mut disc, spec.dt, r_k, &x, ip)
        } else {
            block.sample(&mut cont, &mut disc, spec.dt, r_k, &x)
        };
        if let Err(e) = sampled {
            status = sample_refusal(block, spec, (&cont, &disc), (t, r_k, &x), prev, e);
            break;
        }
        let ev = block.eval(&cont, &disc, r_k, &x);
        let out = block.output(&cont, &disc, r_k, &x, &ev);
        // A reference model that diverged in the last step is caught here, before it is
        // recorded (the plant state is checked right after the step).
        if k > 0 && !finite(&out.xm) {
            status = RunStatus::Diverged {
                t: (k - 1) as f64 * spec.dt,
            };
            break;
        }
        // Every other continuous state is watched too (issue 14: F, K NaN in a run that
        // "completed"): the run ends at the last sample where all of it was finite. After the
        // first sample the whole state was found finite at the end of the step (below), so it
        // is checked again only when the sample may have changed it.
        let cont_finite = (k > 0 && !block.sample_changes_cont()) || cont.is_finite();
        if let Some(what) = non_finite_part(&out, cont_finite) {
            status = RunStatus::NonFinite {
                t: k.saturating_sub(1) as f64 * spec.dt,
                what,
            };
            break;
        }
        rec.record(&sample(t, r_k, &x, &out));
        prev = Some((out.region + 1, out.ref_region + 1));
        if k == spec.steps {
            break;
        }
        match adaptive {
            None => {
                // The first stage is the evaluation of the record when r did not jump at t_k
                // (the same pure function of the same arguments: bit-identical, one less).
                let ev1 = if r.to_bits() == r_k.to_bits() {
                    ev
                } else {
                    block.eval(&cont, &disc, r, &x)
                };
                // The plant's region is frozen over the step: its matrices fetched once.
                let plant = spec.plant.region(ip);
                block.rk4_joint(&mut cont, &disc, &ev1, r, &mut x, spec.dt, |x, u| {
                    plant.derivative(x, u)
                });
            }
            Some((rtol, atol, max_steps, max_crossings)) => {
                let f = |x: &SVector<f64, N>, c: &B::Cont, ip: usize| {
                    joint_derivative(block, &disc, r, x, c, &|x: &SVector<f64, N>, u| {
                        spec.plant.derivative(ip, x, u)
                    })
                };
                let t_end = t + spec.dt;
                let mut tc = t;
                let mut guard = 0usize;
                let mut crossed = 0usize;
                while tc < t_end - 1e-15 * t_end.abs().max(1.0) {
                    guard += 1;
                    used += 1;
                    if used > max_steps {
                        status = RunStatus::BudgetExhausted {
                            t: tc,
                            steps: used - 1,
                        };
                        break;
                    }
                    if guard > MAX_STEPS_PER_SAMPLE || h_next < 1e-14 {
                        status = RunStatus::StepSizeUnderflow { t: tc };
                        break;
                    }
                    let h = h_next.min(t_end - tc);
                    let (xn, cn, err) = dp45(&f, &x, &cont, ip, h, rtol, atol);
                    if err.is_nan() || err > 1.0 {
                        h_next = h * (0.9 * err.powf(-0.2)).clamp(0.1, 0.9);
                        if !err.is_finite() {
                            h_next = h * 0.1;
                        }
                        continue;
                    }
                    let region = &spec.partition.regions()[ip];
                    if region.margin(&xn) > 0.0 {
                        // Locate the crossing: the step size where the margin is zero.
                        let (hc, xc, cc) =
                            locate(&f, &x, &cont, ip, h, rtol, atol, |x| region.margin(x));
                        let next = spec
                            .partition
                            .regions()
                            .iter()
                            .enumerate()
                            .position(|(j, r)| j != ip && r.contains(&xn))
                            .or_else(|| spec.partition.classify(&xn));
                        x = xc;
                        cont = cc;
                        tc += hc;
                        match next {
                            Some(j) => {
                                crossed += 1;
                                chatter.located_crossings += 1;
                                if crossings.len() < MAX_KEPT_CROSSINGS {
                                    crossings.push(Crossing {
                                        t: tc,
                                        from: ip + 1,
                                        to: j + 1,
                                    });
                                }
                                if crossed > max_crossings {
                                    chatter.stop = Some(CrossingStop {
                                        t_sample: t,
                                        t: tc,
                                        crossings: crossed as u64,
                                        from: ip + 1,
                                        to: j + 1,
                                        x: x.as_slice().to_vec(),
                                    });
                                    chatter.chattering = true;
                                    status = RunStatus::Chattering {
                                        t: tc,
                                        events: crossed,
                                    };
                                    break;
                                }
                                ip = j;
                            }
                            None => {
                                let xs = x.as_slice();
                                status = outside(
                                    tc,
                                    OutsideState::Plant,
                                    xs,
                                    Some(ip + 1),
                                    &spec.partition,
                                );
                                break;
                            }
                        }
                        continue;
                    }
                    x = xn;
                    cont = cn;
                    tc += h;
                    h_next = h * (0.9 * err.max(1e-10).powf(-0.2)).clamp(0.2, 5.0);
                }
                if status != RunStatus::Completed {
                    break;
                }
            }
        }
        // After the first RK4 step the state the step started from is the last one found
        // finite and constrained here (a sample that cannot change it in between), as
        // `constrain_joint` requires; the first step's and the adaptive solver's get the
        // whole `constrain` and test.
        let cont_finite = if k > 0 && adaptive.is_none() && !block.sample_changes_cont() {
            block.constrain_joint(&mut cont, &disc)
        } else {
            block.constrain(&mut cont);
            cont.is_finite()
        };
        // A controller state that went NaN or infinite in this step while the plant stayed
        // finite is named; when both went in the same step the plant's divergence is reported
        // (which dragged the other along cannot be told from the end of the step: a diverging
        // plant overflows the parameters, growing like e x^T, as a NaN parameter does x).
        if !cont_finite && finite(&x) {
            let ev = block.eval(&cont, &disc, r, &x);
            let out = block.output(&cont, &disc, r, &x, &ev);
            status = RunStatus::NonFinite {
                t,
                what: non_finite_part(&out, false).unwrap_or("controller state"),
            };
            break;
        }
        if !finite(&x) {
            status = RunStatus::Diverged { t };
            break;
        }
    }
    RunEnd {
        status,
        crossings,
        refusal: None,
        events: Vec::new(),
        chatter,
    }
}

/// Completes an [`RunStatus::OutsidePartition`] of the sampled loop with the half-spaces of
/// `regions` that exclude the state; with `shared` (the plant and the controller use these same
/// regions) a plant state the controller refused is reported as the plant's.
pub fn explain_outside(status: &mut RunStatus, regions: &[Vec<(Vec<f64>, f64)>], shared: bool) {
    if let RunStatus::OutsidePartition {
        state, x, violated, ..
    } = status
    {
        if violated.is_empty() && !x.is_empty() {
            *violated = violations(regions, x);
        }
        if shared && *state == OutsideState::Controller && !violated.is_empty() {
            // The state lies outside a region of the shared partition exactly when that region
            // has a violated half-space; outside all of them, the plant's own regions refuse it.
            if violated.len() == regions.len() {
                *state = OutsideState::Plant;
            }
        }
    }
}

/// The status for a refusal of `Block::sample` at `t` (`prev`: the plant's and the reference
/// model's regions at the sample before): which state lies in no region, or a divergence.
pub(crate) fn sample_refusal<B: Block<f64, N>, const N: usize, const L: usize, const H: usize>(
    block: &B,
    spec: &RunSpec<'_, N, L, H>,
    (cont, disc): (&B::Cont, &B::Disc),
    (t, r, x): (f64, f64, &SVector<f64, N>),
    prev: Option<(usize, usize)>,
    e: pwlctl_core::StepError,
) -> RunStatus {
    match e {
        pwlctl_core::StepError::StateOutsidePartition => outside(
            t,
            OutsideState::Controller,
            x.as_slice(),
            prev.map(|p| p.0),
            &spec.partition,
        ),
        pwlctl_core::StepError::ReferenceOutsidePartition => {
            let xm = reference_state(block, cont, disc, r, x);
            outside(
                t,
                OutsideState::ReferenceModel,
                xm.as_slice(),
                prev.map(|p| p.1),
                &spec.partition,
            )
        }
        _ => RunStatus::Diverged { t },
    }
}

/// `(r(t), r(t+))` at increasing sample times, evaluated once per piece of a constant or
/// piecewise-constant signal: for `t_prev < t < b` (`b` the first breakpoint after `t_prev`) both
/// equal `r(t_prev+)` (no breakpoint lies in `(t_prev, t]`), so the values are the signal's own,
/// bit for bit; any other signal is evaluated at every sample.
struct HeldSignal {
    /// `Some((b, r))`: `r(t) = r(t+) = r` for every `t` after the last evaluation and before `b`.
    piece: Option<(f64, f64)>,
    cacheable: bool,
}

impl HeldSignal {
    fn new(sig: &Signal) -> Self {
        Self {
            piece: None,
            cacheable: matches!(sig, Signal::Constant(_) | Signal::Piecewise { .. }),
        }
    }

    #[inline]
    fn at(&mut self, sig: &Signal, t: f64) -> (f64, f64) {
        if let Some((_, r)) = self.piece.filter(|&(b, _)| t < b) {
            return (r, r);
        }
        let (now, after) = (sig.value(t), sig.value_after(t));
        if self.cacheable {
            self.piece = Some((sig.next_break(t).unwrap_or(f64::INFINITY), after));
        }
        (now, after)
    }
}

/// The Dormand-Prince 5(4) tableau below the first stage: row `i` gives stage `i + 2`; the last
/// row is also the 5th-order solution (FSAL).
const A: [[f64; 6]; 6] = [
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
/// The error weights: 5th-order minus 4th-order solution, per stage.
const E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

/// One Dormand-Prince 5(4) step (Hairer, Norsett & Wanner, *Solving ODEs I*, II.5) of the joint
/// system; returns the 5th-order solution and the scaled error norm of the plant state (the
/// controller states are integrated with the same step, error-controlled through the plant).
#[allow(clippy::type_complexity)]
fn dp45<C: Continuous<f64>, const N: usize>(
    f: &impl Fn(&SVector<f64, N>, &C, usize) -> (SVector<f64, N>, C),
    x: &SVector<f64, N>,
    c: &C,
    ip: usize,
    h: f64,
    rtol: f64,
    atol: f64,
) -> (SVector<f64, N>, C, f64) {
    let mut kx: Vec<SVector<f64, N>> = Vec::with_capacity(7);
    let mut kc: Vec<C> = Vec::with_capacity(7);
    let (a, b) = f(x, c, ip);
    kx.push(a);
    kc.push(b);
    for row in A.iter() {
        let mut xs = *x;
        let mut cs = c.clone();
        for (j, &aij) in row.iter().enumerate().take(kx.len()) {
            if aij != 0.0 {
                xs += kx[j] * (h * aij);
                cs.axpy(h * aij, &kc[j]);
            }
        }
        let (a, b) = f(&xs, &cs, ip);
        kx.push(a);
        kc.push(b);
    }
    // The last row of A is the 5th-order solution (FSAL).
    let mut xn = *x;
    let mut cn = c.clone();
    for (j, &bj) in A[5].iter().enumerate() {
        if bj != 0.0 {
            xn += kx[j] * (h * bj);
            cn.axpy(h * bj, &kc[j]);
        }
    }
    let mut err = SVector::<f64, N>::zeros();
    for (j, &ej) in E.iter().enumerate() {
        err += kx[j] * (h * ej);
    }
    let mut s = 0.0;
    for i in 0..N {
        let sc = atol + rtol * x[i].abs().max(xn[i].abs());
        s += (err[i] / sc).powi(2);
    }
    (xn, cn, (s / N.max(1) as f64).sqrt())
}

/// Finds the step size `hc` in `(0, h]` at which `g(x(t + hc)) = 0` (Illinois regula falsi on the
/// step size, each trial one DP5 step from the start).
#[allow(clippy::too_many_arguments)]
fn locate<C: Continuous<f64>, const N: usize>(
    f: &impl Fn(&SVector<f64, N>, &C, usize) -> (SVector<f64, N>, C),
    x: &SVector<f64, N>,
    c: &C,
    ip: usize,
    h: f64,
    rtol: f64,
    atol: f64,
    g: impl Fn(&SVector<f64, N>) -> f64,
) -> (f64, SVector<f64, N>, C) {
    let (mut lo, mut hi) = (0.0, h);
    let (mut glo, mut ghi) = (g(x), {
        let (xn, _, _) = dp45(f, x, c, ip, h, rtol, atol);
        g(&xn)
    });
    let mut best = (h, None::<(SVector<f64, N>, C)>);
    let mut side = 0i32;
    for _ in 0..200 {
        if hi - lo <= 1e-13 {
            break;
        }
        let mid = if (ghi - glo).abs() > 0.0 {
            (lo - glo * (hi - lo) / (ghi - glo)).clamp(lo + 1e-3 * (hi - lo), hi - 1e-3 * (hi - lo))
        } else {
            0.5 * (lo + hi)
        };
        let (xm, cm, _) = dp45(f, x, c, ip, mid, rtol, atol);
        let gm = g(&xm);
        if gm > 0.0 {
            hi = mid;
            ghi = gm;
            best = (mid, Some((xm, cm)));
            if side == 1 {
                glo *= 0.5;
            }
            side = 1;
        } else {
            lo = mid;
            glo = gm;
            if side == -1 {
                ghi *= 0.5;
            }
            side = -1;
        }
    }
    match best {
        (hc, Some((xc, cc))) => (hc, xc, cc),
        (hc, None) => {
            let (xc, cc, _) = dp45(f, x, c, ip, hc, rtol, atol);
            (hc, xc, cc)
        }
    }
}

/// The sampled-data loop: at each `t_k` the controller reads `r(t_k)` and the plant's
/// measurement and returns `u`, which the plant holds over `[t_k, t_k + dt)`. Generic over the
/// controller's form: the core's [`Sampled`] block, or any [`SampledController`] (a controller on
/// a target under emulation, an FMU, Python) through [`LoopController`].
pub fn run_sampled_with(
    ctl: &mut (impl LoopController + ?Sized),
    plant: &mut dyn SampledPlant,
    signal: &Signal,
    dt: f64,
    steps: usize,
    rec: &mut impl Recorder,
) -> RunEnd {
    let mut status = RunStatus::Completed;
    let mut refusal = None;
    let mut events = Vec::new();
    let mut rec = LastRegions {
        inner: rec,
        last: None,
    };
    // A state in no region: which one and its value (the partition's half-spaces are filled in
    // by whoever knows the partition, `run_with` or the runner).
    let outside =
        |t: f64, state: OutsideState, x: &[f64], left: Option<usize>| RunStatus::OutsidePartition {
            t,
            state,
            x: x.to_vec(),
            left,
            violated: Vec::new(),
        };
    for k in 0..=steps {
        let t = k as f64 * dt;
        // The sampled controller reads r at the sample instant, like everything else it reads.
        let r = signal.value(t);
        let u = match ctl.step_recorded(t, r, plant, dt, &mut rec) {
            Ok(u) => u,
            Err(e) => {
                refusal = Some(e);
                let last = rec.last;
                status = match e {
                    ControlError::Step(pwlctl_core::StepError::StateOutsidePartition) => outside(
                        t,
                        OutsideState::Controller,
                        plant.measure(),
                        last.map(|l| l.0),
                    ),
                    ControlError::Step(pwlctl_core::StepError::ReferenceOutsidePartition) => {
                        match ctl.reference_state(r, plant.measure()) {
                            Some(xm) => {
                                outside(t, OutsideState::ReferenceModel, &xm, last.map(|l| l.1))
                            }
                            None => outside(t, OutsideState::ReferenceModel, &[], None),
                        }
                    }
                    ControlError::Step(pwlctl_core::StepError::NonFiniteOutput) => {
                        RunStatus::NonFinite {
                            t,
                            what: "control u",
                        }
                    }
                    ControlError::Step(pwlctl_core::StepError::NonFiniteUpdate) => {
                        RunStatus::NonFinite {
                            t,
                            what: "controller state update (refused by the controller)",
                        }
                    }
                    _ => RunStatus::Diverged { t },
                };
                break;
            }
        };
        if k == steps {
            break;
        }
        let res = plant.advance(u, dt);
        events.extend(
            plant
                .events()
                .iter()
                .map(|&(t, kind)| PlantEvent { t, kind }),
        );
        if let Err(stop) = res {
            status = match stop {
                PlantStop::Diverged => RunStatus::Diverged { t },
                PlantStop::OutsidePartition => outside(
                    t,
                    OutsideState::Plant,
                    plant.measure(),
                    rec.last.map(|l| l.0),
                ),
                PlantStop::StepSizeUnderflow | PlantStop::Budget => {
                    RunStatus::StepSizeUnderflow { t }
                }
                PlantStop::Chattering { events } => RunStatus::Chattering { t, events },
            };
            break;
        }
    }
    RunEnd {
        status,
        crossings: Vec::new(),
        refusal,
        events,
        chatter: ChatterReport::default(),
    }
}

/// A recorder that passes every sample on and remembers the regions of the last one.
struct LastRegions<'a, R: Recorder + ?Sized> {
    inner: &'a mut R,
    /// `(region, ref_region)` of the last sample (1-based).
    last: Option<(usize, usize)>,
}

impl<R: Recorder + ?Sized> Recorder for LastRegions<'_, R> {
    #[inline]
    fn record(&mut self, s: &Sample<'_>) {
        self.last = Some((s.region, s.ref_region));
        self.inner.record(s);
    }
}

/// A controller the sampled loop can step: it reads the plant's measurement, records the sample
/// (with the plant's own signals) and returns the command.
pub trait LoopController {
    /// The reference model's state `x_m` the controller holds, if it has one to show (for the
    /// diagnosis of a refusal: `x_m` in no region); `None` by default.
    fn reference_state(&self, _r: f64, _x: &[f64]) -> Option<Vec<f64>> {
        None
    }

    /// One sample at `t`: `u` for `(r, plant.measure())`, the sample handed to `rec`, the
    /// controller advanced over `dt`.
    ///
    /// # Errors
    /// The controller's refusal (state unchanged).
    fn step_recorded(
        &mut self,
        t: f64,
        r: f64,
        plant: &dyn SampledPlant,
        dt: f64,
        rec: &mut impl Recorder,
    ) -> Result<f64, ControlError>;
}

impl<const N: usize, B: Block<f64, N>> LoopController for Sampled<f64, N, B> {
    fn reference_state(&self, r: f64, x: &[f64]) -> Option<Vec<f64>> {
        if x.len() != N {
            return None;
        }
        let x = SVector::<f64, N>::from_column_slice(x);
        let xm = reference_state(self.block(), self.cont(), self.disc(), r, &x);
        Some(xm.as_slice().to_vec())
    }

    fn step_recorded(
        &mut self,
        t: f64,
        r: f64,
        plant: &dyn SampledPlant,
        dt: f64,
        rec: &mut impl Recorder,
    ) -> Result<f64, ControlError> {
        let m = plant.measure();
        if m.len() != N {
            return Err(ControlError::Dimension {
                expected: N,
                found: m.len(),
            });
        }
        let x = SVector::<f64, N>::from_column_slice(m);
        let out = self.step(r, &x, dt)?;
        let mut buf = [0.0; MAX_PLANT_SIGNALS];
        let np = plant.signals_for(out.u, &mut buf);
        let mut s = sample(t, r, &x, &out);
        s.plant = &buf[..np];
        rec.record(&s);
        // The core held its state instead of a non-finite update: the sample is valid and
        // recorded, and the run ends here with the refusal named.
        if let Some(e) = out.fault {
            return Err(ControlError::Step(e));
        }
        Ok(out.u)
    }
}

/// A controller in any scalar (`f64`, or `f32` as firmware runs it) behind the dimension-free
/// interface: the plant's `f64` measurement is rounded to `T` and `u` converted back.
impl<T: pwlctl_core::Real> LoopController for dyn SampledController<T> + '_ {
    fn step_recorded(
        &mut self,
        t: f64,
        r: f64,
        plant: &dyn SampledPlant,
        dt: f64,
        rec: &mut impl Recorder,
    ) -> Result<f64, ControlError> {
        let x = plant.measure();
        let cv = |v: f64| nalgebra::convert::<f64, T>(v);
        let back = |v: T| -> f64 { nalgebra::try_convert::<T, f64>(v).unwrap_or(f64::NAN) };
        let mut xs = [T::zero(); crate::scenario::MAX_STATES];
        for (d, s) in xs.iter_mut().zip(x) {
            *d = cv(*s);
        }
        let o: ControlOutput<T> = self.step(cv(r), &xs[..x.len().min(xs.len())], cv(dt))?;
        let n = o.n;
        let arr = |a: &[T; crate::scenario::MAX_STATES]| {
            let mut b = [0.0; crate::scenario::MAX_STATES];
            for (d, s) in b.iter_mut().zip(a) {
                *d = back(*s);
            }
            b
        };
        let (xm, e) = (arr(&o.xm), arr(&o.e));
        let params = o.params.as_ref().map(|(f, k)| (arr(f), back(*k)));
        let xhat = o.x_hat.as_ref().map(arr);
        let ident = o
            .ident
            .as_ref()
            .map(|(a, b, xn)| (arr(a), back(*b), back(*xn)));
        let u = back(o.u);
        let mut buf = [0.0; MAX_PLANT_SIGNALS];
        let np = plant.signals_for(u, &mut buf);
        rec.record(&Sample {
            t,
            r,
            region: o.region,
            ref_region: o.ref_region,
            stage: o.stage,
            handover: o.handover,
            u,
            u_pid: back(o.u_pid),
            u_mrac: back(o.u_mrac),
            blend: back(o.blend),
            criterion: o.criterion.map(back),
            x,
            xm: &xm[..n],
            e: &e[..n],
            params: params.as_ref().map(|(f, k)| (&f[..n], *k)),
            xhat: xhat.as_ref().map(|v| &v[..n]),
            ident: ident.as_ref().map(|(a, b, xn)| Ident {
                a: &a[..n],
                b: *b,
                xn_hat: *xn,
            }),
            plant: &buf[..np],
        });
        Ok(u)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::signal::AtBreak;

    /// The held values are the signal's own, bit for bit, at every sample of a grid whose
    /// samples fall on, just before and just after the breakpoints, for both breakpoint values.
    #[test]
    fn held_signal_equals_the_signal_bitwise() {
        for at_break in [AtBreak::Left, AtBreak::Right] {
            let sig = Signal::Piecewise {
                times: vec![0.2, 0.2 + 1e-15, 0.5, 0.73],
                values: vec![1.0, -1.0, 2.0, 3.0, -0.5],
                at_break,
            };
            for dt in [0.01, 0.1, 0.03] {
                let mut held = HeldSignal::new(&sig);
                for k in 0..100 {
                    let t = k as f64 * dt;
                    let (a, b) = held.at(&sig, t);
                    assert_eq!(a.to_bits(), sig.value(t).to_bits(), "{at_break:?} t = {t}");
                    assert_eq!(
                        b.to_bits(),
                        sig.value_after(t).to_bits(),
                        "{at_break:?} t = {t}"
                    );
                }
            }
        }
    }
}

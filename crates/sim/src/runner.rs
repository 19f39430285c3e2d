//! Runs a scenario: builds its plant and the chosen controller once ([`crate::build`]) and
//! integrates them with the scenario's solver ([`crate::solver`]).
//!
//! A piecewise-linear plant runs under any of the three semantics. The nonlinear subsea
//! actuator runs only in the sampled loop ([`run_sampled_with`]: zero-order hold on the
//! command, its own Radau IIA(5) integrator restarted at every sample); the paper's joint RK4
//! and the adaptive joint solver are refused with an error on `simulation.solver` that names
//! the plant's fastest eigenvalue (§5.1-5.2 of the actuator's specification). The `open_loop`
//! controller runs in the sampled loop on either plant. A scenario's `[faults]` wrap either
//! plant in [`crate::faults::Faulty`] (sampled loop only).

use nalgebra::SVector;

use crate::build::{self, Controller, OpenLoop, SampledController, dispatch_n};
use crate::chatter::{ChatterDetector, ChatterRecorder};
use crate::metrics::OnlineRun;
use crate::plant::{PlantModel, PwlSampled, SampledPlant};
use crate::scenario::{ControllerKind, Scenario, ScenarioError, SolverSettings};
use crate::solver::{RunEnd, RunResult, RunSpec, Solver, run_sampled_with, run_with_chatter};
use crate::trace::{Recorder, Trace};
use pwlctl_core::block::{Block, Sampled};

/// Runs controller `kind` on the scenario.
///
/// # Errors
/// A [`ScenarioError`] when the scenario lacks the sections `kind` needs, its settings are
/// invalid, or its solver cannot integrate its plant ([`check_solver`]). A run that diverges is
/// not an error: see [`RunResult::status`].
pub fn run(sc: &Scenario, kind: ControllerKind) -> Result<RunResult, ScenarioError> {
    let mut trace = Trace::with_capacity(sc.n, sc.simulation.steps + 1, plant_signals(sc));
    let end = run_recorded(sc, kind, &mut trace)?;
    Ok(RunResult::new(trace, end))
}

/// Runs controller `kind` on the scenario, handing every sample to `rec` (a [`Trace`], a
/// streaming CSV writer, online metrics, or several at once).
///
/// # Errors
/// As [`run`].
pub fn run_recorded(
    sc: &Scenario,
    kind: ControllerKind,
    rec: &mut dyn Recorder,
) -> Result<RunEnd, ScenarioError> {
    run_into(sc, kind, Sink::Any(rec))
}

/// Runs controller `kind` on the scenario, recording what a study keeps of a run into `rec`:
/// [`run_recorded`] with `rec`, the same samples and results, but with the recorder called
/// directly by the joint solvers (inlined into their loops, no [`Sample`](crate::trace::Sample)
/// built for a call through `dyn`).
///
/// # Errors
/// As [`run`].
pub fn run_online(
    sc: &Scenario,
    kind: ControllerKind,
    rec: &mut OnlineRun,
) -> Result<RunEnd, ScenarioError> {
    run_into(sc, kind, Sink::Online(rec))
}

/// Where a run's samples go after the chattering detector: any recorder (through `dyn`), or a
/// study's [`OnlineRun`], called directly. One type, so that the solvers are instantiated once
/// per controller and size for both.
enum Sink<'a> {
    Any(&'a mut dyn Recorder),
    Online(&'a mut OnlineRun),
}

impl Recorder for Sink<'_> {
    #[inline(always)]
    fn record(&mut self, s: &crate::trace::Sample<'_>) {
        match self {
            // A copy for the call through `dyn`, so that the solver's sample is not taken by
            // address on the other branch (its fields stay in registers there).
            Self::Any(r) => r.record(&{ *s }),
            Self::Online(r) => r.record(s),
        }
    }
}

/// The recorder the runner's solvers are given: the chattering detector in front of the run's
/// [`Sink`].
type RunRecorder<'a, 'b> = ChatterRecorder<'a, Sink<'b>>;

fn run_into(
    sc: &Scenario,
    kind: ControllerKind,
    mut sink: Sink<'_>,
) -> Result<RunEnd, ScenarioError> {
    sc.require(kind)?;
    check_solver_for(sc, kind)?;
    // Every sample also feeds the chattering detector (crate::chatter): the plant's own region
    // from the scenario's partition at its (true) state, the controller's and the reference
    // model's regions from the sample. Without a hysteresis band or faults the controller
    // classifies the plant's state with the plant's partition at every sample, so the plant's
    // region is the controller's and is not classified again.
    let pwl = matches!(sc.plant, PlantModel::Pwl(_));
    let own = sc.hysteresis > 0.0 || sc.faults.is_some();
    let mut rec = ChatterRecorder::new(
        &mut sink,
        ChatterDetector::new(sc.chatter, pwl),
        (pwl && own).then_some(sc.regions.as_slice()),
        pwl && !own,
        sc.faults.is_some(),
    );
    let mut end = run_dispatch(sc, kind, &mut rec)?;
    let located = end.chatter.located_crossings;
    let stop = end.chatter.stop.take();
    end.chatter = rec.det.finish();
    end.chatter.located_crossings = located;
    end.chatter.chattering |= stop.is_some();
    end.chatter.stop = stop;
    // A state in no region is explained against the scenario's regions (the plant's and the
    // controller's for a PWL plant, the controller's only for the actuator).
    crate::solver::explain_outside(&mut end.status, &sc.regions, pwl);
    Ok(end)
}

fn run_dispatch(
    sc: &Scenario,
    kind: ControllerKind,
    rec: &mut RunRecorder<'_, '_>,
) -> Result<RunEnd, ScenarioError> {
    match (&sc.plant, kind) {
        (PlantModel::Actuator(a), _) => {
            let mut plant = a.sampled().map_err(|e| sc.error("plant.initial", e))?;
            match &sc.faults {
                Some(faults) => {
                    let mut faulty = faulty(sc, &mut plant, faults)?;
                    run_on_recorded(sc, kind, &mut faulty, rec)
                }
                None => run_on_recorded(sc, kind, &mut plant, rec),
            }
        }
        (PlantModel::Pwl(_), ControllerKind::OpenLoop) => {
            dispatch_n!(sc.n, open_loop_pwl(sc, kind, rec))
        }
        (PlantModel::Pwl(_), ControllerKind::Pid) if euler_pid(sc) => {
            dispatch_n!(sc.n, open_loop_pwl(sc, kind, rec))
        }
        (PlantModel::Pwl(_), _) => dispatch_n!(sc.n, run_n(sc, kind, rec)),
    }
}

/// The names of the plant's own trace signals (empty for a PWL plant).
pub fn plant_signals(sc: &Scenario) -> &'static [&'static str] {
    match &sc.plant {
        PlantModel::Actuator(_) => &crate::plant::ACTUATOR_SIGNALS,
        // A PWL plant behind simulated faults records its true measurement beside the seen one.
        PlantModel::Pwl(_) if sc.faults.is_some() => crate::faults::true_names(sc.n),
        PlantModel::Pwl(_) => &[],
    }
}

/// Refuses a solver that cannot integrate the scenario's plant with the file's controller: the
/// joint semantics (`joint_rk4`, `adaptive`) for the subsea actuator, naming its fastest
/// eigenvalue, and anything but `sampled` for an `open_loop` controller.
///
/// # Errors
/// A [`ScenarioError`] on `simulation.solver` (or `simulation.method`).
pub fn check_solver(sc: &Scenario) -> Result<(), ScenarioError> {
    check_solver_for(sc, sc.controller.kind)
}

/// [`check_solver`] for controller `kind`.
///
/// # Errors
/// As [`check_solver`].
pub fn check_solver_for(sc: &Scenario, kind: ControllerKind) -> Result<(), ScenarioError> {
    if let SolverSettings::Sampled {
        euler_pid_integrator,
        ..
    } = sc.simulation.solver
    {
        if euler_pid_integrator && kind != ControllerKind::Pid {
            return Err(sc.error(
                "simulation.method",
                "`rk4_euler_pid` is a discretisation of the `pid` controller only",
            ));
        }
        return Ok(());
    }
    let name = sc.simulation.solver.name();
    match &sc.plant {
        PlantModel::Actuator(a) => {
            let why = match pwlctl_actuator::linear::fastest_eigenvalue(&a.model) {
                Ok(l) => format!(
                    "its fastest eigenvalue is {:.4} {} {:.4}j 1/s (|lambda| = {:.1} 1/s at the \
                     trim), so an explicit joint step needs h < 2.78/|lambda| = {:.2e} s",
                    l.re,
                    if l.im < 0.0 { '-' } else { '+' },
                    l.im.abs(),
                    l.norm(),
                    2.78 / l.norm()
                ),
                Err(e) => format!("(its linearisation failed: {e})"),
            };
            Err(sc.error(
                "simulation.solver",
                format!(
                    "`{name}` (the paper's joint semantics) cannot integrate plant kind \
                     `subsea_actuator`: {why}; use solver = \"sampled\" (zero-order hold, the \
                     plant's own implicit solver)"
                ),
            ))
        }
        PlantModel::Pwl(_) if kind == ControllerKind::OpenLoop => Err(sc.error(
            "simulation.solver",
            format!("`{name}`: an `open_loop` controller runs in the sampled loop only; use solver = \"sampled\""),
        )),
        PlantModel::Pwl(_) => Ok(()),
    }
}

/// The solver of the scenario's settings.
pub fn solver(s: &SolverSettings) -> Solver {
    match *s {
        SolverSettings::JointRk4 => Solver::JointRk4,
        SolverSettings::Sampled {
            method, substeps, ..
        } => Solver::Sampled { method, substeps },
        SolverSettings::Adaptive {
            rtol,
            atol,
            switching,
            max_steps,
        } => Solver::Adaptive {
            rtol,
            atol,
            switching,
            max_steps,
        },
    }
}

fn method(sc: &Scenario) -> pwlctl_core::block::Method {
    match sc.simulation.solver {
        SolverSettings::Sampled { method, .. } => method,
        _ => pwlctl_core::block::Method::default(),
    }
}

/// Runs controller `kind` of the scenario in the sampled loop on `plant` (the scenario's
/// plant, already at its start).
///
/// # Errors
/// As [`run`].
pub fn run_on(
    sc: &Scenario,
    kind: ControllerKind,
    plant: &mut dyn SampledPlant,
) -> Result<RunResult, ScenarioError> {
    let mut trace = Trace::with_capacity(sc.n, sc.simulation.steps + 1, plant.signal_names());
    let end = run_on_recorded(sc, kind, plant, &mut trace)?;
    Ok(RunResult::new(trace, end))
}

/// [`run_on`], handing every sample to `rec`.
///
/// # Errors
/// As [`run`].
pub fn run_on_recorded(
    sc: &Scenario,
    kind: ControllerKind,
    plant: &mut dyn SampledPlant,
    rec: &mut dyn Recorder,
) -> Result<RunEnd, ScenarioError> {
    sc.require(kind)?;
    let sim = &sc.simulation;
    let mut trace = &mut *rec;
    Ok(if kind == ControllerKind::OpenLoop {
        let mut ol = OpenLoop::new(sc, plant.input_offset())?;
        let ctl: &mut dyn SampledController<f64> = &mut ol;
        run_sampled_with(ctl, plant, &sc.signal, sim.dt, sim.steps, &mut trace)
    } else {
        fn go<const N: usize>(
            sc: &Scenario,
            kind: ControllerKind,
            plant: &mut dyn SampledPlant,
            trace: &mut dyn Recorder,
        ) -> Result<crate::solver::RunEnd, ScenarioError> {
            let mut trace = trace;
            let sim = &sc.simulation;
            let m = method(sc);
            let ctl = build::controller::<f64, N>(sc, kind)?;
            Ok(match ctl {
                Controller::Pid(c) if euler_pid(sc) => {
                    let mut h = build::EulerPid::new(c);
                    let ctl: &mut dyn SampledController<f64> = &mut h;
                    run_sampled_with(ctl, plant, &sc.signal, sim.dt, sim.steps, &mut trace)
                }
                Controller::Pid(c) => run_sampled_with(
                    &mut Sampled::new(c, m),
                    plant,
                    &sc.signal,
                    sim.dt,
                    sim.steps,
                    &mut trace,
                ),
                Controller::Mrac(c) => run_sampled_with(
                    &mut Sampled::new(c, m),
                    plant,
                    &sc.signal,
                    sim.dt,
                    sim.steps,
                    &mut trace,
                ),
                Controller::Switch(c) => run_sampled_with(
                    &mut Sampled::new(c, m),
                    plant,
                    &sc.signal,
                    sim.dt,
                    sim.steps,
                    &mut trace,
                ),
            })
        }
        dispatch_n!(sc.n, go(sc, kind, plant, trace))?
    })
}

fn euler_pid(sc: &Scenario) -> bool {
    matches!(
        sc.simulation.solver,
        SolverSettings::Sampled {
            euler_pid_integrator: true,
            ..
        }
    )
}

/// A PWL plant in the sampled loop with the controllers the joint solvers cannot run
/// (`open_loop`, the `rk4_euler_pid` discretisation).
fn open_loop_pwl<const N: usize>(
    sc: &Scenario,
    kind: ControllerKind,
    rec: &mut dyn Recorder,
) -> Result<RunEnd, ScenarioError> {
    let pwl = sc.pwl("the PWL plant")?;
    let substeps = match sc.simulation.solver {
        SolverSettings::Sampled { substeps, .. } => substeps,
        _ => 1,
    };
    let mut plant = PwlSampled {
        plant: pwl.to_fixed::<N, { build::L }>(),
        partition: build::partition::<f64, N>(sc)?,
        x: SVector::from_fn(|i, _| sc.simulation.x0[i]),
        substeps,
    };
    match &sc.faults {
        Some(faults) => {
            let mut faulty = faulty(sc, &mut plant, faults)?;
            run_on_recorded(sc, kind, &mut faulty, rec)
        }
        None => run_on_recorded(sc, kind, &mut plant, rec),
    }
}

/// Whether the scenario's partition fits the small shape the runner builds at its real size:
/// at most two regions of at most one half-space (a threshold split, or a single region).
fn small(sc: &Scenario) -> bool {
    sc.l <= 2 && sc.regions.iter().all(|r| r.len() <= 1)
}

fn run_n<const N: usize>(
    sc: &Scenario,
    kind: ControllerKind,
    rec: &mut RunRecorder<'_, '_>,
) -> Result<RunEnd, ScenarioError> {
    if small(sc) {
        run_sized::<N, 2, 1>(sc, kind, rec)
    } else {
        // Scenarios beyond 2 regions and 1 half-space run at the capacity, where the controller
        // costs several times more a sample than the recorders: they get the recorder through
        // `dyn`, so that the study's recorder is inlined into the small instantiations only.
        let mut any: &mut dyn Recorder = rec;
        run_sized::<N, { build::L }, { build::H }>(sc, kind, &mut any)
    }
}

fn run_sized<const N: usize, const L: usize, const H: usize>(
    sc: &Scenario,
    kind: ControllerKind,
    rec: &mut impl Recorder,
) -> Result<RunEnd, ScenarioError> {
    let ctl = build::controller_in::<f64, N, L, H>(sc, kind)?;
    let sim = &sc.simulation;
    let spec = RunSpec {
        plant: sc.pwl("the joint and sampled solvers")?.to_fixed::<N, L>(),
        partition: build::partition_in::<f64, N, L, H>(sc)?,
        signal: &sc.signal,
        x0: SVector::from_fn(|i, _| sim.x0[i]),
        dt: sim.dt,
        steps: sim.steps,
        solver: solver(&sim.solver),
        // The controller's reference model is built on this same partition
        // (`build::reference_model_in`).
        shared_partition: true,
    };
    if let (Some(faults), Solver::Sampled { method, substeps }) = (&sc.faults, spec.solver) {
        return match &ctl {
            Controller::Pid(c) => run_faulty(sc, c, &spec, method, substeps, faults, rec),
            Controller::Mrac(c) => run_faulty(sc, c, &spec, method, substeps, faults, rec),
            Controller::Switch(c) => run_faulty(sc, c, &spec, method, substeps, faults, rec),
        };
    }
    Ok(match &ctl {
        Controller::Pid(c) => run_with_chatter(c, &spec, &sc.chatter, rec),
        Controller::Mrac(c) => run_with_chatter(c, &spec, &sc.chatter, rec),
        Controller::Switch(c) => run_with_chatter(c, &spec, &sc.chatter, rec),
    })
}

/// The sampled loop with the scenario's plant behind the [`crate::faults::Faulty`] wrapper.
fn run_faulty<B: Block<f64, N>, const N: usize, const L: usize, const H: usize>(
    sc: &Scenario,
    block: &B,
    spec: &RunSpec<'_, N, L, H>,
    method: pwlctl_core::block::Method,
    substeps: usize,
    faults: &crate::faults::FaultSettings,
    rec: &mut dyn Recorder,
) -> Result<RunEnd, ScenarioError> {
    let mut plant = PwlSampled {
        plant: spec.plant,
        partition: spec.partition,
        x: spec.x0,
        substeps,
    };
    let mut faulty = faulty(sc, &mut plant, faults)?;
    let mut ctl = Sampled::new(block, method);
    Ok(run_sampled_with(
        &mut ctl,
        &mut faulty,
        spec.signal,
        spec.dt,
        spec.steps,
        &mut &mut *rec,
    ))
}

/// `plant` behind the scenario's simulated faults.
fn faulty<'a>(
    sc: &Scenario,
    plant: &'a mut dyn SampledPlant,
    faults: &crate::faults::FaultSettings,
) -> Result<crate::faults::Faulty<'a>, ScenarioError> {
    crate::faults::Faulty::new(plant, faults.clone()).map_err(|e| ScenarioError {
        file: sc.file.clone(),
        key: format!("faults.{}", e.key),
        reason: e.reason,
    })
}

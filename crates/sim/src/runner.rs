//! Runs a scenario: builds its plant and the chosen controller once ([`crate::build`]) and
//! integrates them with the scenario's solver ([`crate::solver`]).

use nalgebra::SVector;

use crate::build::{self, Controller, dispatch_n};
use crate::plant::PwlSampled;
use crate::scenario::{ControllerKind, Scenario, ScenarioError, SolverSettings};
use crate::solver::{RunEnd, RunResult, RunSpec, Solver, run_sampled_with, run_with};
use crate::trace::{Recorder, Trace};
use pwlctl_core::block::{Block, Sampled};

/// Runs controller `kind` on the scenario.
///
/// # Errors
/// A [`ScenarioError`] when the scenario lacks the sections `kind` needs or its settings are
/// invalid. A run that diverges is not an error: see [`RunResult::status`].
pub fn run(sc: &Scenario, kind: ControllerKind) -> Result<RunResult, ScenarioError> {
    // A PWL plant behind simulated faults records its true measurement beside the seen one.
    let names = if sc.faults.is_some() {
        crate::faults::true_names(sc.n)
    } else {
        &[]
    };
    let mut trace = Trace::with_capacity(sc.n, sc.simulation.steps + 1, names);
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
    sc.require(kind)?;
    dispatch_n!(sc.n, run_n(sc, kind, rec))
}

/// The solver of the scenario's settings.
pub fn solver(s: &SolverSettings) -> Solver {
    match *s {
        SolverSettings::JointRk4 => Solver::JointRk4,
        SolverSettings::Sampled { method, substeps } => Solver::Sampled { method, substeps },
        SolverSettings::Adaptive { rtol, atol } => Solver::Adaptive { rtol, atol },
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
    rec: &mut dyn Recorder,
) -> Result<RunEnd, ScenarioError> {
    if small(sc) {
        run_sized::<N, 2, 1>(sc, kind, rec)
    } else {
        run_sized::<N, { build::L }, { build::H }>(sc, kind, rec)
    }
}

fn run_sized<const N: usize, const L: usize, const H: usize>(
    sc: &Scenario,
    kind: ControllerKind,
    rec: &mut dyn Recorder,
) -> Result<RunEnd, ScenarioError> {
    let ctl = build::controller_in::<f64, N, L, H>(sc, kind)?;
    let sim = &sc.simulation;
    let spec = RunSpec {
        plant: sc.plant.to_fixed::<N, L>(),
        partition: build::partition_in::<f64, N, L, H>(sc)?,
        signal: &sc.signal,
        x0: SVector::from_fn(|i, _| sim.x0[i]),
        dt: sim.dt,
        steps: sim.steps,
        solver: solver(&sim.solver),
    };
    if let (Some(faults), Solver::Sampled { method, substeps }) = (&sc.faults, spec.solver) {
        return match &ctl {
            Controller::Pid(c) => run_faulty(sc, c, &spec, method, substeps, faults, rec),
            Controller::Mrac(c) => run_faulty(sc, c, &spec, method, substeps, faults, rec),
            Controller::Switch(c) => run_faulty(sc, c, &spec, method, substeps, faults, rec),
        };
    }
    Ok(match &ctl {
        Controller::Pid(c) => run_with(c, &spec, &mut &mut *rec),
        Controller::Mrac(c) => run_with(c, &spec, &mut &mut *rec),
        Controller::Switch(c) => run_with(c, &spec, &mut &mut *rec),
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
    let mut faulty =
        crate::faults::Faulty::new(&mut plant, faults.clone()).map_err(|e| ScenarioError {
            file: sc.file.clone(),
            key: format!("faults.{}", e.key),
            reason: e.reason,
        })?;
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

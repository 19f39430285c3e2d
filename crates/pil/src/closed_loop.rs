//! The sampled-data closed loop over any [`SampledController`]: the scenario's plant in `f64`
//! (`pwlctl-sim`'s own plant, [`pwlctl_sim::plant::FixedPlant::derivative`], no second copy),
//! the controller in `T` (`f64` or `f32`) behind the dimension-free interface, so that the host's
//! controller and the target behind the UART run through the same loop.
//!
//! It is the simulator's own sampled loop (`pwlctl_sim::solver::run_sampled_with`) with the
//! scenario's PWL plant (`PwlSampled`): at `t_k = k dt` read `r(t_k)`, step the controller with
//! `(r, x, dt)`, record the sample, then advance the plant by `substeps` RK4 steps with `u` held.
//! With `T = f64` the result equals `pwlctl_sim::runner::run` bit for bit (tested in
//! `tests/closed_loop.rs`). A controller on the target reports no reference-model state and no
//! adaptive parameters over the wire, so those columns of its trace are zeros or empty.

use nalgebra::SVector;
use pwlctl_sim::build::{self, ControlError, SampledController, dispatch_n};
use pwlctl_sim::plant::PwlSampled;
use pwlctl_sim::scenario::{Scenario, ScenarioError, SolverSettings};
use pwlctl_sim::solver::{RunStatus, run_sampled_with};
use pwlctl_sim::trace::Trace;

/// A scalar a controller can run in: `f64` (the workbench) or `f32` (the firmware).
pub trait Scalar: pwlctl_core::Real + Send + 'static {
    /// From the plant's `f64` (rounded to nearest for `f32`).
    fn from_f64(v: f64) -> Self;
    /// To the plant's `f64` (exact).
    fn to_f64(self) -> f64;
}

impl Scalar for f64 {
    fn from_f64(v: f64) -> Self {
        v
    }
    fn to_f64(self) -> f64 {
        self
    }
}

impl Scalar for f32 {
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
}

/// A run of the closed loop.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopRun {
    /// One sample per `t_k` (`xm`, `e` NaN; no `F`, `K`, `x_hat`: see the module docs).
    pub trace: Trace,
    /// Why it ended.
    pub status: RunStatus,
    /// The controller's refusal that ended the run, if one did.
    pub refusal: Option<ControlError>,
}

/// Runs `ctl` on the scenario's plant with its `sampled` solver settings (`dt`, `steps`, `x0`,
/// `substeps`; the controller's own discretisation is the controller's business).
///
/// # Errors
/// A [`ScenarioError`] naming `simulation.solver` when the scenario's solver is not `sampled`,
/// or naming the state dimension when `ctl` has another one.
pub fn run_loop<T: Scalar>(
    sc: &Scenario,
    ctl: &mut dyn SampledController<T>,
) -> Result<LoopRun, ScenarioError> {
    let SolverSettings::Sampled { substeps, .. } = sc.simulation.solver else {
        return Err(sc.error(
            "simulation.solver",
            format!(
                "the closed loop runs the `sampled` solver, the scenario has `{}`",
                sc.simulation.solver.name()
            ),
        ));
    };
    if ctl.states() != sc.n {
        return Err(sc.error(
            "reference_model.region[0].a",
            format!(
                "the controller has {} states, the scenario {}",
                ctl.states(),
                sc.n
            ),
        ));
    }
    dispatch_n!(sc.n, run_n::<T>(sc, ctl, substeps))
}

fn run_n<T: Scalar, const N: usize>(
    sc: &Scenario,
    ctl: &mut dyn SampledController<T>,
    substeps: usize,
) -> Result<LoopRun, ScenarioError> {
    let sim = &sc.simulation;
    let mut plant = PwlSampled {
        plant: sc
            .pwl("processor-in-the-loop")?
            .to_fixed::<N, { build::L }>(),
        partition: build::partition::<f64, N>(sc)?,
        x: SVector::<f64, N>::from_fn(|i, _| sim.x0[i]),
        substeps,
    };
    let mut trace = Trace::with_capacity(N, sim.steps + 1, &[]);
    let end = run_sampled_with(ctl, &mut plant, &sc.signal, sim.dt, sim.steps, &mut trace);
    Ok(LoopRun {
        trace,
        status: end.status,
        refusal: end.refusal,
    })
}

//! The sampled-data closed loop over any [`SampledController`]: the scenario's plant in `f64`
//! (`pwlctl-sim`'s own plant, [`pwlctl_sim::plant::FixedPlant::derivative`], no second copy),
//! the controller in `T` (`f64` or `f32`) behind the dimension-free interface, so that the host's
//! controller and the target behind the UART run through the same loop.
//!
//! It mirrors the sampled solver of `pwlctl-sim` (`solver::run_sampled`) statement for statement:
//! at `t_k = k dt` read `r(t_k)`, classify the plant state (stop outside the partition), step the
//! controller with `(r, x, dt)`, record the sample, then advance the plant by `substeps` RK4
//! steps with `u` held; stop when the state is not finite or exceeds 1e150. With `T = f64` the
//! result equals `pwlctl_sim::runner::run` bit for bit on the fields the interface carries
//! (tested in `tests/closed_loop.rs`).
//!
//! The interface gives no reference-model state and no adaptive parameters, so the trace's `xm`
//! and `e` are NaN and `F`, `K`, `x_hat` empty.

use nalgebra::SVector;
use pwlctl_core::StepError;
use pwlctl_sim::build::{self, ControlError, ControlOutput, SampledController, dispatch_n};
use pwlctl_sim::scenario::{Scenario, ScenarioError, SolverSettings};
use pwlctl_sim::solver::RunStatus;
use pwlctl_sim::trace::{Sample, Trace};

/// A scalar a controller can run in: `f64` (the workbench) or `f32` (the firmware).
pub trait Scalar: Copy + Send + 'static {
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

const BLOWUP: f64 = 1e150;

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
    let plant = sc.plant.to_fixed::<N, { build::L }>();
    let partition = build::partition::<f64, N>(sc)?;
    let sim = &sc.simulation;
    let dt = sim.dt;
    let mut x = SVector::<f64, N>::from_fn(|i, _| sim.x0[i]);
    let mut trace = Trace::new(N);
    let mut status = RunStatus::Completed;
    let mut refusal = None;
    let m = substeps.max(1);
    let mut xs = vec![T::from_f64(0.0); N];
    for k in 0..=sim.steps {
        let t = k as f64 * dt;
        let r = sc.signal.value(t);
        let Some(ip) = partition.classify(&x) else {
            status = RunStatus::OutsidePartition { t };
            break;
        };
        for (d, s) in xs.iter_mut().zip(x.iter()) {
            *d = T::from_f64(*s);
        }
        let out: ControlOutput<T> = match ctl.step(T::from_f64(r), &xs, T::from_f64(dt)) {
            Ok(o) => o,
            Err(e) => {
                status = match e {
                    ControlError::Step(
                        StepError::StateOutsidePartition | StepError::ReferenceOutsidePartition,
                    ) => RunStatus::OutsidePartition { t },
                    _ => RunStatus::Diverged { t },
                };
                refusal = Some(e);
                break;
            }
        };
        let u = out.u.to_f64();
        trace.samples.push(Sample {
            t,
            r,
            region: out.region,
            ref_region: out.ref_region,
            stage: out.stage.into(),
            handover: out.handover,
            u,
            u_pid: out.u_pid.to_f64(),
            u_mrac: out.u_mrac.to_f64(),
            x: x.iter().copied().collect(),
            xm: vec![f64::NAN; N],
            e: vec![f64::NAN; N],
            params: None,
            xhat: None,
            residual: out.criterion.map(Scalar::to_f64),
        });
        if k == sim.steps {
            break;
        }
        let h = dt / m as f64;
        for _ in 0..m {
            let g = |x: &SVector<f64, N>| plant.derivative(ip, x, u);
            let k1 = g(&x);
            let k2 = g(&(x + k1 * (h / 2.0)));
            let k3 = g(&(x + k2 * (h / 2.0)));
            let k4 = g(&(x + k3 * h));
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        if !x.iter().all(|v| v.is_finite() && v.abs() < BLOWUP) {
            status = RunStatus::Diverged { t };
            break;
        }
    }
    Ok(LoopRun {
        trace,
        status,
        refusal,
    })
}

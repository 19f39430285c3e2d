//! Open-loop experiment runners (§6.1): from rest at an equilibrium ("trim"), a command step
//! at `t_step`, logged on a fixed grid.

use serde::{Deserialize, Serialize};

use crate::error::{LinearError, SolveError};
use crate::linear::equilibrium;
use crate::model::{Discrete, Model, State};
use crate::solver::{Event, Integrator, SolverOptions, Stats, Status};

/// One logged sample of an open-loop run (the columns of §6's traces).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Time \[s\].
    pub t: f64,
    /// Scaled position `x1` (N15) \[-\].
    pub x1: f64,
    /// Scaled velocity `x2` (N15) \[1/s\].
    pub x2: f64,
    /// Position \[m\].
    pub y: f64,
    /// Velocity \[m/s\].
    pub v: f64,
    /// Chamber pressure \[Pa\].
    pub p: f64,
    /// Spool opening \[-\].
    pub xv: f64,
    /// Contact mode (-1, 0, +1).
    pub contact: i8,
    /// Command held over the interval that starts here, `[t, t + dt]` \[V\] (before saturation;
    /// for the last sample, the command a further interval would get).
    pub u: f64,
}

/// An open-loop step experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct StepExperiment {
    /// Start at rest at the equilibrium of this scaled position `x1`.
    pub x1_start: f64,
    /// Command after the step \[V\].
    pub u_after: f64,
    /// Step time \[s\] (0.1 in §6.1).
    pub t_step: f64,
    /// End time \[s\] (2 in §6.1).
    pub t_end: f64,
    /// Log (and sample) interval \[s\] (1 ms in §6.1).
    pub dt: f64,
}

/// Result of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// The log, starting with `t = 0`.
    pub samples: Vec<Sample>,
    /// Every event, in order.
    pub events: Vec<Event>,
    /// The command before the step (the equilibrium command) \[V\].
    pub u_before: f64,
    /// How the run ended ([`Status::Ok`] if it reached `t_end`).
    pub status: Status,
    /// Work counters summed over the run.
    pub stats: Stats,
}

/// Errors of a run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    /// The start equilibrium does not exist.
    #[error(transparent)]
    Linear(#[from] LinearError),
    /// Bad solver input.
    #[error(transparent)]
    Solve(#[from] SolveError),
    /// Bad experiment timing.
    #[error("experiment timing: {0}")]
    Timing(&'static str),
}

fn sample(model: &Model, t: f64, z: &State, d: Discrete, u: f64) -> Sample {
    let [x1, x2] = model.scaled(z);
    Sample {
        t,
        x1,
        x2,
        y: z[0],
        v: z[1],
        p: z[2],
        xv: z[3],
        contact: d.contact.code(),
        u,
    }
}

/// Runs a sampled (ZOH) open-loop experiment with command `u(t)` evaluated at each sample
/// instant, from state `z0` in mode `d0`, over `n` intervals of `dt`, restarting the
/// integrator at every sample (§5.2).
///
/// # Errors
/// Bad solver input.
pub fn run_sampled(
    integrator: &Integrator,
    z0: State,
    d0: Discrete,
    u_of_t: impl Fn(f64) -> f64,
    dt: f64,
    n: usize,
) -> Result<Run, RunError> {
    let model = integrator.model();
    let mut samples = Vec::with_capacity(n + 1);
    let u0 = u_of_t(0.0);
    samples.push(sample(model, 0.0, &z0, d0, u0));
    let (mut z, mut d) = (z0, d0);
    let mut events = Vec::new();
    let mut status = Status::Ok;
    let mut stats = Stats::default();
    for k in 0..n {
        let t = k as f64 * dt;
        let u = u_of_t(t);
        let out = integrator.integrate(&z, d, u, t, dt)?;
        stats.accepted += out.stats.accepted;
        stats.rejected += out.stats.rejected;
        stats.rhs_evals += out.stats.rhs_evals;
        stats.jac_evals += out.stats.jac_evals;
        stats.event_trials += out.stats.event_trials;
        events.extend_from_slice(&out.events);
        z = out.state;
        d = out.mode;
        if out.status != Status::Ok {
            status = out.status;
            break;
        }
        let t1 = (k + 1) as f64 * dt;
        samples.push(sample(model, t1, &z, d, u_of_t(t1)));
    }
    Ok(Run {
        samples,
        events,
        u_before: u0,
        status,
        stats,
    })
}

impl StepExperiment {
    /// §6.1: step experiment from the trim at `x1_start` to `u_after` at 0.1 s, 2 s, 1 ms.
    #[must_use]
    pub fn spec(x1_start: f64, u_after: f64) -> Self {
        Self {
            x1_start,
            u_after,
            t_step: 0.1,
            t_end: 2.0,
            dt: 1e-3,
        }
    }

    /// Runs the experiment with the given solver options.
    ///
    /// # Errors
    /// A missing equilibrium, bad timing or bad solver input.
    pub fn run(&self, model: &Model, opts: SolverOptions) -> Result<Run, RunError> {
        if !(self.dt > 0.0 && self.dt.is_finite()) {
            return Err(RunError::Timing("dt must be positive and finite"));
        }
        if !(self.t_end > 0.0 && self.t_end.is_finite() && self.t_step >= 0.0) {
            return Err(RunError::Timing(
                "t_end must be positive and t_step non-negative",
            ));
        }
        let eq = equilibrium(model, model.position_of(self.x1_start))?;
        let integrator = Integrator::new(model.clone(), opts)?;
        let n = (self.t_end / self.dt).round() as usize;
        let (u0, u1, ts) = (eq.u0, self.u_after, self.t_step);
        // the command at sample instant t (the step lands on a sample within dt/2)
        let u = move |t: f64| if t + 0.5 * self.dt > ts { u1 } else { u0 };
        run_sampled(&integrator, eq.state(), eq.mode, u, self.dt, n)
    }
}

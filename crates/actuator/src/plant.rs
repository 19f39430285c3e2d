//! A stateful wrapper for co-simulation: the plant's continuous and discrete state and time,
//! advanced one sample interval at a time with the command held (what a simulator's plant
//! interface needs).

use crate::error::{PlantError, SolveError};
use crate::linear::equilibrium;
use crate::model::{Discrete, Model, State};
use crate::solver::{Integrator, Outcome, SolverOptions};

/// The actuator as a sampled plant.
#[derive(Debug, Clone)]
pub struct Plant {
    integrator: Integrator,
    z: State,
    mode: Discrete,
    t: f64,
}

impl Plant {
    /// A plant at state `z0` at time `t0`, in the initial mode of §2.6.
    ///
    /// # Errors
    /// Bad solver options or a non-finite state.
    pub fn new(model: Model, opts: SolverOptions, z0: State, t0: f64) -> Result<Self, SolveError> {
        for (i, name) in ["y", "v", "p", "xv"].into_iter().enumerate() {
            if !z0[i].is_finite() {
                return Err(SolveError::NonFiniteState { name, value: z0[i] });
            }
        }
        let mode = model.initial_mode(z0[0]);
        Ok(Self {
            integrator: Integrator::new(model, opts)?,
            z: z0,
            mode,
            t: t0,
        })
    }

    /// A plant at rest at the equilibrium of the scaled position `x1` (N15), at `t = 0`;
    /// returns it with the equilibrium command `u0` \[V\].
    ///
    /// # Errors
    /// No equilibrium at `x1`, or bad solver options.
    pub fn at_rest(model: Model, opts: SolverOptions, x1: f64) -> Result<(Self, f64), PlantError> {
        let eq = equilibrium(&model, model.position_of(x1))?;
        let mut plant = Self::new(model, opts, eq.state(), 0.0)?;
        plant.mode = eq.mode;
        Ok((plant, eq.u0))
    }

    /// Advances over `[t, t + dt]` with `u` held. The plant moves to wherever the integration
    /// got, also when the outcome's status is not `Ok`.
    ///
    /// # Errors
    /// A NaN command or a bad `dt` (the plant is then unchanged).
    pub fn step(&mut self, u: f64, dt: f64) -> Result<Outcome, SolveError> {
        let out = self
            .integrator
            .integrate(&self.z, self.mode, u, self.t, dt)?;
        self.z = out.state;
        self.mode = out.mode;
        self.t = out.t;
        Ok(out)
    }

    /// The continuous state.
    #[must_use]
    pub fn state(&self) -> &State {
        &self.z
    }

    /// The discrete state.
    #[must_use]
    pub fn mode(&self) -> Discrete {
        self.mode
    }

    /// The time \[s\].
    #[must_use]
    pub fn time(&self) -> f64 {
        self.t
    }

    /// The scaled outputs `(x1, x2)` of N15.
    #[must_use]
    pub fn scaled(&self) -> [f64; 2] {
        self.integrator.model().scaled(&self.z)
    }

    /// The model.
    #[must_use]
    pub fn model(&self) -> &Model {
        self.integrator.model()
    }
}

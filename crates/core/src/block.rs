//! Controllers as continuous-time blocks with discrete logic, and their sampled-data form.
//!
//! A [`Block`] has a continuous state `c` (reference model, integrators, adaptive parameters)
//! with a derivative, an output, and discrete logic (regions, stages, latches) updated at sample
//! instants `t_k`. Two execution semantics come from this one definition:
//!
//! * **joint** (the paper's, used by the simulator): at each `t_k` call [`Block::sample`], then
//!   integrate `c` together with the plant over `[t_k, t_k + dt)` by an ODE solver, evaluating
//!   [`Block::output`] and [`Block::derivative`] at every solver stage with the discrete state
//!   frozen, then [`Block::constrain`];
//! * **sampled** (what firmware runs, [`Sampled::step`]): at each `t_k` sample, compute `u`, hold
//!   it and the measurement `x` over the period (zero-order hold) while `c` is advanced by a
//!   chosen discretisation ([`Method`]).
//!
//! Step functions never allocate or panic; invalid measurements are refused with a
//! [`StepError`] and leave the state unchanged.

use nalgebra::{RowSVector, SVector};

use crate::{Output, Real, StepError, c};

/// A continuous state that an integrator can combine linearly: `self += a * d`.
pub trait Continuous<T>: Clone {
    /// `self += a * d`, entry by entry.
    fn axpy(&mut self, a: T, d: &Self);
}

/// A controller as a continuous-time block with discrete logic.
pub trait Block<T: Real, const N: usize> {
    /// Continuous state; its derivative has the same type.
    type Cont: Continuous<T>;
    /// Discrete state (regions, stages, latches).
    type Disc: Clone;

    /// The initial continuous and discrete state.
    fn initial(&self) -> (Self::Cont, Self::Disc);

    /// The discrete logic at sample time `t` (s) with reference `r` and measured state `x`.
    ///
    /// # Errors
    /// A [`StepError`] for a non-finite `r` or `x`, or a state in no region; the state is then
    /// unchanged.
    fn sample(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        t: T,
        r: T,
        x: &SVector<T, N>,
    ) -> Result<(), StepError>;

    /// The output for the frozen discrete state and the given continuous state, `r` and `x`.
    fn output(&self, cont: &Self::Cont, disc: &Self::Disc, r: T, x: &SVector<T, N>)
    -> Output<T, N>;

    /// The derivative of the continuous state; `out` is the output applied to the plant
    /// (recomputed at every solver stage in joint semantics, held in sampled semantics).
    fn derivative(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        out: &Output<T, N>,
    ) -> Self::Cont;

    /// Puts the continuous state back inside its constraints (projection bounds) after a step.
    fn constrain(&self, _cont: &mut Self::Cont) {}

    /// The reference-model state `x_m`.
    fn reference_state<'a>(&self, cont: &'a Self::Cont) -> &'a SVector<T, N>;

    /// The adaptive parameters `(F_i, K_i)` used in the plant's current region, if any.
    fn adaptive_params(
        &self,
        _cont: &Self::Cont,
        _disc: &Self::Disc,
    ) -> Option<(RowSVector<T, N>, T)> {
        None
    }
}

impl<T: Real, const N: usize, B: Block<T, N>> Block<T, N> for &B {
    type Cont = B::Cont;
    type Disc = B::Disc;
    fn initial(&self) -> (Self::Cont, Self::Disc) {
        (*self).initial()
    }
    fn sample(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        t: T,
        r: T,
        x: &SVector<T, N>,
    ) -> Result<(), StepError> {
        (*self).sample(cont, disc, t, r, x)
    }
    fn output(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
    ) -> Output<T, N> {
        (*self).output(cont, disc, r, x)
    }
    fn derivative(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        out: &Output<T, N>,
    ) -> Self::Cont {
        (*self).derivative(cont, disc, r, x, out)
    }
    fn constrain(&self, cont: &mut Self::Cont) {
        (*self).constrain(cont)
    }
    fn reference_state<'a>(&self, cont: &'a Self::Cont) -> &'a SVector<T, N> {
        (*self).reference_state(cont)
    }
    fn adaptive_params(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
    ) -> Option<(RowSVector<T, N>, T)> {
        (*self).adaptive_params(cont, disc)
    }
}

/// Refuses a non-finite reference or measurement.
///
/// # Errors
/// [`StepError::NonFiniteReference`], [`StepError::NonFiniteState`].
#[inline]
pub fn check_inputs<T: Real, const N: usize>(r: T, x: &SVector<T, N>) -> Result<(), StepError> {
    if !r.is_finite() {
        return Err(StepError::NonFiniteReference);
    }
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(StepError::NonFiniteState { index }),
        None => Ok(()),
    }
}

/// How the sampled-data form advances the controller state over one period.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum Method {
    /// Forward Euler: `c += dt f(c)`.
    Euler,
    /// Classical fourth-order Runge-Kutta on the controller's own ODE (`x`, `r`, `u` held).
    #[default]
    Rk4,
}

impl Method {
    /// The name used in scenario files and by serde.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Euler => "euler",
            Self::Rk4 => "rk4",
        }
    }
}

/// The sampled-data form of a controller: what firmware calls once per period.
#[derive(Debug, Clone)]
pub struct Sampled<T: Real, const N: usize, B: Block<T, N>> {
    block: B,
    cont: B::Cont,
    disc: B::Disc,
    t: T,
    method: Method,
}

impl<T: Real, const N: usize, B: Block<T, N>> Sampled<T, N, B> {
    /// The controller `block` at its initial state, time 0.
    pub fn new(block: B, method: Method) -> Self {
        let (cont, disc) = block.initial();
        Self {
            block,
            cont,
            disc,
            t: T::zero(),
            method,
        }
    }

    /// One sample: decide the discrete logic for `(r, x)` at the current time, return `u` with
    /// diagnostics, and advance the controller state over `dt` seconds with `u`, `x` and `r`
    /// held.
    ///
    /// # Errors
    /// [`StepError::BadTimeStep`] for a non-positive or non-finite `dt`, and the errors of
    /// [`Block::sample`]. The state is unchanged on error.
    pub fn step(&mut self, r: T, x: &SVector<T, N>, dt: T) -> Result<Output<T, N>, StepError> {
        self.step_observed(r, x, dt, |_, _, _| {})
    }

    /// [`Self::step`], calling `observe` with the state and output at the sample instant, after
    /// the discrete logic and before the state is advanced (what a data logger records).
    ///
    /// # Errors
    /// As [`Self::step`].
    pub fn step_observed(
        &mut self,
        r: T,
        x: &SVector<T, N>,
        dt: T,
        observe: impl FnOnce(&B::Cont, &B::Disc, &Output<T, N>),
    ) -> Result<Output<T, N>, StepError> {
        if !crate::positive_finite(dt) {
            return Err(StepError::BadTimeStep);
        }
        self.block
            .sample(&mut self.cont, &mut self.disc, self.t, r, x)?;
        let out = self.block.output(&self.cont, &self.disc, r, x);
        observe(&self.cont, &self.disc, &out);
        let f = |c: &B::Cont| self.block.derivative(c, &self.disc, r, x, &out);
        match self.method {
            Method::Euler => {
                let k1 = f(&self.cont);
                self.cont.axpy(dt, &k1);
            }
            Method::Rk4 => {
                let half = dt * c::<T>(0.5);
                let k1 = f(&self.cont);
                let mut s = self.cont.clone();
                s.axpy(half, &k1);
                let k2 = f(&s);
                let mut s = self.cont.clone();
                s.axpy(half, &k2);
                let k3 = f(&s);
                let mut s = self.cont.clone();
                s.axpy(dt, &k3);
                let k4 = f(&s);
                let sixth = dt / c::<T>(6.0);
                self.cont.axpy(sixth, &k1);
                self.cont.axpy(sixth * c::<T>(2.0), &k2);
                self.cont.axpy(sixth * c::<T>(2.0), &k3);
                self.cont.axpy(sixth, &k4);
            }
        }
        self.block.constrain(&mut self.cont);
        self.t += dt;
        Ok(out)
    }

    /// Back to the initial state at time 0.
    pub fn reset(&mut self) {
        let (cont, disc) = self.block.initial();
        self.cont = cont;
        self.disc = disc;
        self.t = T::zero();
    }

    /// The controller configuration.
    pub fn block(&self) -> &B {
        &self.block
    }

    /// The continuous state.
    pub fn cont(&self) -> &B::Cont {
        &self.cont
    }

    /// The discrete state.
    pub fn disc(&self) -> &B::Disc {
        &self.disc
    }

    /// Time of the next sample (s).
    pub fn time(&self) -> T {
        self.t
    }
}

//! Controllers as continuous-time blocks with discrete logic, and their sampled-data form.
//!
//! A [`Block`] has a continuous state `c` (reference model, integrators, adaptive parameters)
//! with a derivative, an output, and discrete logic (regions, stages, latches) updated at sample
//! instants `t_k`. Two execution semantics come from this one definition:
//!
//! * **joint** (the paper's, used by the simulator): at each `t_k` call [`Block::sample`] and
//!   [`Block::output`] (the trace's record), then integrate `c` together with the plant over
//!   `[t_k, t_k + dt)` by an ODE solver, calling [`Block::eval`], [`Block::u`] and
//!   [`Block::derivative`] at every solver stage with the discrete state frozen, then
//!   [`Block::constrain`];
//! * **sampled** (what firmware runs, [`Sampled::step`]): at each `t_k` sample, compute `u`, hold
//!   it and the measurement `x` over the period (zero-order hold) while `c` is advanced by a
//!   chosen discretisation ([`Method`]).
//!
//! No absolute time appears anywhere: [`Block::sample`] gets the time since the previous sample
//! and the controllers keep elapsed times that stop growing once past every threshold that reads
//! them, and [`Sampled`] counts samples in a `u64`, so an `f32` controller decides the same at
//! hour 100 as at second 10.
//!
//! Step functions never allocate or panic; invalid measurements are refused with a
//! [`StepError`] and leave the state unchanged.

use nalgebra::SVector;

use crate::pid::{Pid, PidGains, PidSpec};
use crate::switch::Switch;
use crate::{ConfigError, Output, Real, StepError, c};

/// A continuous state that an integrator can combine linearly: `self += a * d`.
pub trait Continuous<T>: Clone {
    /// `self += a * d`, entry by entry.
    fn axpy(&mut self, a: T, d: &Self);
}

/// A controller as a continuous-time block with discrete logic.
///
/// A joint solver does, at every stage, `let e = b.eval(..); b.u(&e); b.derivative(.., &e)`,
/// and at a sample `b.output(.., &e)` for the trace. Nothing in the trait reads absolute time:
/// the discrete logic sees only the time since the previous sample.
pub trait Block<T: Real, const N: usize> {
    /// Continuous state; its derivative has the same type.
    type Cont: Continuous<T>;
    /// Discrete state (regions, stages, latches, elapsed times).
    type Disc: Clone;
    /// What one evaluation at (cont, disc, r, x) computes and both the input and the derivative
    /// need (u, the PID parts with their saturation, ...). Cheap to copy.
    type Eval: Copy;

    /// The initial continuous and discrete state.
    fn initial(&self) -> (Self::Cont, Self::Disc);

    /// The discrete logic at a sample; `dt` is the time since the previous sample (s; ignored at
    /// the first sample). No absolute time anywhere.
    ///
    /// # Errors
    /// A [`StepError`] for a non-finite `r` or `x`, or a state in no region; the state is then
    /// unchanged.
    fn sample(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        dt: T,
        r: T,
        x: &SVector<T, N>,
    ) -> Result<(), StepError>;

    /// One evaluation for the frozen discrete state and the given continuous state, `r` and
    /// `x`.
    fn eval(&self, cont: &Self::Cont, disc: &Self::Disc, r: T, x: &SVector<T, N>) -> Self::Eval;

    /// The control applied to the plant for this evaluation.
    fn u(&self, eval: &Self::Eval) -> T;

    /// The derivative of the continuous state for the evaluation `eval` (recomputed at every
    /// solver stage in joint semantics, held over the period in sampled semantics).
    fn derivative(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
    ) -> Self::Cont;

    /// The full output with diagnostics (called once per sample, not per solver stage).
    fn output(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
    ) -> Output<T, N>;

    /// Puts the continuous state back inside its constraints (projection bounds) after a step.
    fn constrain(&self, _cont: &mut Self::Cont) {}

    /// The event function of the discrete state between samples: `<= 0` while the regions the
    /// last [`Block::sample`] decided still hold at `(cont, x)`, `> 0` once the plant state or
    /// the reference model has left its region (the largest margin of the two). A solver that
    /// locates events finds where it crosses zero and calls [`Block::sample`] there. The default
    /// (a block without regions) never fires.
    fn event_margin(&self, _cont: &Self::Cont, _disc: &Self::Disc, _x: &SVector<T, N>) -> T {
        -T::one()
    }

    /// Whether the discrete state needs [`Block::sample`] at the next sample instant even when
    /// no region changes (a test that runs at samples, a blend that advances at samples). An
    /// event-locating solver stops its steps at samples only while this holds. The default is
    /// the safe `true`.
    fn needs_samples(&self, _disc: &Self::Disc) -> bool {
        true
    }
}

impl<T: Real, const N: usize, B: Block<T, N>> Block<T, N> for &B {
    type Cont = B::Cont;
    type Disc = B::Disc;
    type Eval = B::Eval;
    fn initial(&self) -> (Self::Cont, Self::Disc) {
        (*self).initial()
    }
    fn sample(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        dt: T,
        r: T,
        x: &SVector<T, N>,
    ) -> Result<(), StepError> {
        (*self).sample(cont, disc, dt, r, x)
    }
    fn eval(&self, cont: &Self::Cont, disc: &Self::Disc, r: T, x: &SVector<T, N>) -> Self::Eval {
        (*self).eval(cont, disc, r, x)
    }
    fn u(&self, eval: &Self::Eval) -> T {
        (*self).u(eval)
    }
    fn derivative(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
    ) -> Self::Cont {
        (*self).derivative(cont, disc, r, x, eval)
    }
    fn output(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
    ) -> Output<T, N> {
        (*self).output(cont, disc, r, x, eval)
    }
    fn constrain(&self, cont: &mut Self::Cont) {
        (*self).constrain(cont)
    }
    fn event_margin(&self, cont: &Self::Cont, disc: &Self::Disc, x: &SVector<T, N>) -> T {
        (*self).event_margin(cont, disc, x)
    }
    fn needs_samples(&self, disc: &Self::Disc) -> bool {
        (*self).needs_samples(disc)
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
    /// The period passed with the previous sample: the time since it, for the next one.
    prev_dt: T,
    /// Samples taken since the start or the last reset.
    samples: u64,
    /// The measurement of the last sample (what a bumpless retune matches the output at).
    last_x: SVector<T, N>,
    method: Method,
}

impl<T: Real, const N: usize, B: Block<T, N>> Sampled<T, N, B> {
    /// The controller `block` at its initial state, no sample taken.
    pub fn new(block: B, method: Method) -> Self {
        let (cont, disc) = block.initial();
        Self {
            block,
            cont,
            disc,
            prev_dt: T::zero(),
            samples: 0,
            last_x: SVector::zeros(),
            method,
        }
    }

    /// One sample: decide the discrete logic for `(r, x)` (the time since the previous sample
    /// being the previous call's `dt`), return `u` with diagnostics, and advance the controller
    /// state over `dt` seconds with `u`, `x` and `r` held.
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
            .sample(&mut self.cont, &mut self.disc, self.prev_dt, r, x)?;
        let ev = self.block.eval(&self.cont, &self.disc, r, x);
        let out = self.block.output(&self.cont, &self.disc, r, x, &ev);
        observe(&self.cont, &self.disc, &out);
        let f = |c: &B::Cont| self.block.derivative(c, &self.disc, r, x, &ev);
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
        self.prev_dt = dt;
        self.samples = self.samples.saturating_add(1);
        self.last_x = *x;
        Ok(out)
    }

    /// Back to the initial state, no sample taken.
    pub fn reset(&mut self) {
        let (cont, disc) = self.block.initial();
        self.cont = cont;
        self.disc = disc;
        self.prev_dt = T::zero();
        self.samples = 0;
        self.last_x = SVector::zeros();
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

    /// Number of samples taken (since the start or the last [`Self::reset`]): an integer, so
    /// it neither drifts nor stops counting in `f32`. The time of the next sample is
    /// `samples() * dt` for a fixed period.
    pub fn samples(&self) -> u64 {
        self.samples
    }
}

impl<T: Real, const N: usize, const L: usize, const H: usize> Sampled<T, N, Pid<T, N, L, H>> {
    /// Bumpless retuning between samples (firmware's form of [`Pid::bumpless_transfer`]): new
    /// gains, with the active region's integrator moved so that, at the state reached and the
    /// last measurement, the new gains give the output the old ones would have. Before the first
    /// sample there is nothing to keep continuous and the gains are only swapped.
    ///
    /// # Errors
    /// The new gains' validation errors; [`ConfigError::BumplessImpossible`] when the active
    /// region's new integral gain is zero. Nothing changes on error.
    pub fn retune(&mut self, gains: [PidGains<T, N>; L]) -> Result<(), ConfigError> {
        self.block = if self.samples == 0 {
            Pid::try_new(
                *self.block.reference_model(),
                PidSpec {
                    gains,
                    ..*self.block.spec()
                },
            )?
        } else {
            self.block
                .bumpless_transfer(gains, &mut self.cont, &self.disc, &self.last_x)?
        };
        Ok(())
    }
}

impl<T: Real, const N: usize, const L: usize, const H: usize> Sampled<T, N, Switch<T, N, L, H>> {
    /// Bumpless retuning of the switch's PID gains between samples (see
    /// [`Switch::bumpless_transfer`]): `u_PID`, hence `u` in either stage, does not jump at the
    /// state reached and the last measurement. Before the first sample the gains are only
    /// swapped.
    ///
    /// # Errors
    /// As the PID controller's `retune`. Nothing changes on error.
    pub fn retune(&mut self, gains: [PidGains<T, N>; L]) -> Result<(), ConfigError> {
        self.block = if self.samples == 0 {
            self.block.with_pid_gains(gains)?
        } else {
            self.block
                .bumpless_transfer(gains, &mut self.cont, &self.disc, &self.last_x)?
        };
        Ok(())
    }
}

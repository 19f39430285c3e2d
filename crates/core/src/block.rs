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
//!
//! # Faults
//!
//! [`Sampled::step`] never returns `Ok` with a non-finite `u`, for any input, and never leaves a
//! non-finite continuous state (so adaptive parameters stay finite and inside their projection
//! bounds):
//!
//! * a NaN or infinite `r` or `x`, an input beyond the optional bound
//!   ([`Sampled::with_input_bound`]), a state in no region or a bad `dt` is refused with `Err`
//!   and the state is unchanged (as before);
//! * a control law that overflows for finite inputs (`u` not finite) is refused with
//!   `Err(StepError::NonFiniteOutput)`, the state unchanged;
//! * an advance of the state over the period that is not finite (an overflowing derivative, a
//!   huge `dt`) is refused: the step is `Ok` with its valid `u`, the continuous state is held at
//!   its value after the discrete logic, and [`Output::fault`] is
//!   `Some(StepError::NonFiniteUpdate)`.
//!
//! Firmware that must always apply a command calls [`Sampled::step_or_hold`]: on an error it
//! returns the last valid command (or a configured safe value, [`FaultPolicy`]) with the error
//! in [`Output::fault`].

use nalgebra::SVector;

use crate::pid::{Pid, PidGains, PidSpec};
use crate::switch::Switch;
use crate::{ConfigError, Output, Real, StepError};

/// A continuous state that an integrator can combine linearly: `self += a * d`.
pub trait Continuous<T>: Clone {
    /// `self += a * d`, entry by entry.
    fn axpy(&mut self, a: T, d: &Self);

    /// Whether every entry is finite (neither NaN nor infinite): the guard [`Sampled::step`]
    /// applies to each update, refusing one that is not.
    fn is_finite(&self) -> bool;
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

    /// [`Block::output`] written into `out` (where [`Sampled::step`] keeps its last output on
    /// a hosted target): the same fields with the same values. The default assigns the output
    /// built by [`Block::output`]; a block may override it to write the fields in place.
    #[inline]
    fn output_into(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
        out: &mut Output<T, N>,
    ) {
        *out = self.output(cont, disc, r, x, eval);
    }

    /// Puts the continuous state back inside its constraints (projection bounds) after a step.
    fn constrain(&self, _cont: &mut Self::Cont) {}

    /// The discrete logic of [`Sampled::step`] and the evaluation it applies, all or nothing:
    /// [`Block::sample`] at `(dt, r, x)`, then [`Block::eval`] on the state it leaves, refused
    /// with [`StepError::NonFiniteOutput`] when the control [`Block::u`] (the `u` of
    /// [`Block::output`]) or the continuous state is not finite. On `Ok` the state is the one
    /// after the discrete logic and the evaluation is returned; on `Err` the state is
    /// unchanged. The default runs [`Block::sample`] on the state after copying it, and puts
    /// the copy back when the sample is refused; a block may override it with a computation
    /// of the same bits that needs fewer copies (the switch copies its continuous state only
    /// before its discrete logic writes it).
    ///
    /// [`Sampled`] keeps its continuous state finite (its initial state is finite, every state
    /// it commits passed this test or the advance's, and its bumpless `retune` refuses a
    /// non-finite integrator), and an override may rely on it: given a finite `cont`, it need
    /// test only what its discrete logic wrote.
    ///
    /// # Errors
    /// The errors of [`Block::sample`] and [`StepError::NonFiniteOutput`].
    #[inline]
    fn sample_checked(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        dt: T,
        r: T,
        x: &SVector<T, N>,
    ) -> Result<Self::Eval, StepError> {
        let saved = (cont.clone(), disc.clone());
        let checked = match self.sample(cont, disc, dt, r, x) {
            Ok(()) => {
                let ev = self.eval(cont, disc, r, x);
                if self.u(&ev).is_finite() && cont.is_finite() {
                    Ok(ev)
                } else {
                    Err(StepError::NonFiniteOutput)
                }
            }
            Err(e) => Err(e),
        };
        if checked.is_err() {
            (*cont, *disc) = saved;
        }
        checked
    }

    /// The advance of [`Sampled::step`], in place: the continuous state `cont` (the state
    /// after [`Block::sample`], finite) advanced over `dt` by `method` with `r`, `x` and `eval`
    /// held and the discrete state `disc` frozen, then [`Block::constrain`]ed, kept only when
    /// it is finite ([`Continuous::is_finite`]). Returns whether it was kept; on `false`
    /// `cont` is unchanged. The default integrates the whole state ([`integrate`] with
    /// [`Block::derivative`]) into a copy; a block may override it with a computation of the
    /// same bits that skips the parts of its state whose derivative is zero for `disc`.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn advance_sampled(
        &self,
        cont: &mut Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
        dt: T,
        method: Method,
    ) -> bool {
        let mut next = cont.clone();
        integrate(&*cont, &mut next, dt, method, |c| {
            self.derivative(c, disc, r, x, eval)
        });
        self.constrain(&mut next);
        let finite = next.is_finite();
        if finite {
            *cont = next;
        }
        finite
    }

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

    /// Whether [`Block::sample`] may change the continuous state (a reset, a handover). A
    /// solver that checked the continuous state after the step before need not check it again
    /// after a sample that cannot change it. The default is the safe `true`.
    fn sample_changes_cont(&self) -> bool {
        true
    }

    /// One classical RK4 step of `h` of the joint system (the joint semantics' step): the plant
    /// state `x` and the continuous state `cont` advanced together in place, with `disc` and
    /// `r` frozen over the step and the controller evaluated in every stage. `plant(x, u)` is
    /// the plant's derivative (in its region frozen for the step) at `x` under the command `u`;
    /// `ev` is the evaluation at `(cont, disc, r, x)`, the first stage's (a solver passes the
    /// one it built for the sample when `r` is the sample's). [`Block::constrain`] is not
    /// applied.
    ///
    /// The stages are [`joint_derivative`] at `(x, cont)`, `(x, cont) + h/2 k1`,
    /// `(x, cont) + h/2 k2` and `(x, cont) + h k3`, each stage state formed by
    /// `x + k h` and [`Continuous::axpy`]; the result is
    /// `x + (k1 + 2 k2 + 2 k3 + k4) h/6` for the plant and four [`Continuous::axpy`] of
    /// `h/6, h/3, h/3, h/6` for `cont` (the default). A block may override it with a
    /// computation of the same bits that takes its per-step decisions once and keeps its stage
    /// states in locals (the MRAC).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn rk4_joint(
        &self,
        cont: &mut Self::Cont,
        disc: &Self::Disc,
        ev: &Self::Eval,
        r: T,
        x: &mut SVector<T, N>,
        h: T,
        plant: impl Fn(&SVector<T, N>, T) -> SVector<T, N>,
    ) where
        Self: Sized,
    {
        let two = crate::c::<T>(2.0);
        let (k1x, k1c) = (plant(x, self.u(ev)), self.derivative(cont, disc, r, x, ev));
        let (x2, c2) = axpy_joint(x, cont, h / two, &k1x, &k1c);
        let (k2x, k2c) = joint_derivative(self, disc, r, &x2, &c2, &plant);
        let (x3, c3) = axpy_joint(x, cont, h / two, &k2x, &k2c);
        let (k3x, k3c) = joint_derivative(self, disc, r, &x3, &c3, &plant);
        let (x4, c4) = axpy_joint(x, cont, h, &k3x, &k3c);
        let (k4x, k4c) = joint_derivative(self, disc, r, &x4, &c4, &plant);
        *x += (k1x + k2x * two + k3x * two + k4x) * (h / crate::c::<T>(6.0));
        cont.axpy(h / crate::c::<T>(6.0), &k1c);
        cont.axpy(h / crate::c::<T>(3.0), &k2c);
        cont.axpy(h / crate::c::<T>(3.0), &k3c);
        cont.axpy(h / crate::c::<T>(6.0), &k4c);
    }

    /// [`Block::sample`] for a plant state `x` that the caller has already classified into
    /// `region` (0-based) with the block's own partition and [`crate::region::Partition::classify`]
    /// (the first region containing `x`), as a joint solver whose plant shares the block's
    /// regions does at every sample: the same result, errors and state, with the
    /// classification of `x` taken from the caller where the block's would be that one (no
    /// hysteresis). The default ignores `region` and runs [`Block::sample`].
    ///
    /// # Errors
    /// As [`Block::sample`].
    #[inline]
    fn sample_in(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        dt: T,
        r: T,
        x: &SVector<T, N>,
        region: usize,
    ) -> Result<(), StepError> {
        let _ = region;
        self.sample(cont, disc, dt, r, x)
    }

    /// [`Block::constrain`] after a [`Block::rk4_joint`] step, and whether the state it leaves
    /// is finite ([`Continuous::is_finite`]): what a joint solver tests after each step. The
    /// step must have started from a state that [`Block::constrain`] left finite and inside
    /// its bounds (a previous call of this method returning `true`, or `constrain` and
    /// `is_finite`), with `disc` the step's discrete state and a finite `h`. The default is
    /// `constrain` then `is_finite` on the whole state; a block may override it with the same
    /// result computed only on the parts the step moved (the MRAC's idle parameter sets).
    #[inline]
    fn constrain_joint(&self, cont: &mut Self::Cont, disc: &Self::Disc) -> bool {
        let _ = disc;
        self.constrain(cont);
        cont.is_finite()
    }
}

/// The derivative of the joint system at `(x, c)` with `disc` and `r` frozen: one evaluation
/// of `block`, its command into `plant(x, u)` (the plant's derivative), and the controller's
/// derivative for that evaluation (the stage of [`Block::rk4_joint`]'s default, and of the
/// simulator's adaptive solver).
#[inline(always)]
pub fn joint_derivative<T: Real, const N: usize, B: Block<T, N>>(
    block: &B,
    disc: &B::Disc,
    r: T,
    x: &SVector<T, N>,
    c: &B::Cont,
    plant: &impl Fn(&SVector<T, N>, T) -> SVector<T, N>,
) -> (SVector<T, N>, B::Cont) {
    let ev = block.eval(c, disc, r, x);
    (plant(x, block.u(&ev)), block.derivative(c, disc, r, x, &ev))
}

/// The stage state `(x + dx h, c + h dc)` of [`Block::rk4_joint`]'s default.
#[inline(always)]
fn axpy_joint<T: Real, C: Continuous<T>, const N: usize>(
    x: &SVector<T, N>,
    c: &C,
    h: T,
    dx: &SVector<T, N>,
    dc: &C,
) -> (SVector<T, N>, C) {
    let mut c2 = c.clone();
    c2.axpy(h, dc);
    (x + dx * h, c2)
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
    #[inline]
    fn output_into(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
        out: &mut Output<T, N>,
    ) {
        (*self).output_into(cont, disc, r, x, eval, out)
    }
    fn constrain(&self, cont: &mut Self::Cont) {
        (*self).constrain(cont)
    }
    #[inline]
    fn sample_checked(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        dt: T,
        r: T,
        x: &SVector<T, N>,
    ) -> Result<Self::Eval, StepError> {
        (*self).sample_checked(cont, disc, dt, r, x)
    }
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn advance_sampled(
        &self,
        cont: &mut Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
        dt: T,
        method: Method,
    ) -> bool {
        (*self).advance_sampled(cont, disc, r, x, eval, dt, method)
    }
    fn event_margin(&self, cont: &Self::Cont, disc: &Self::Disc, x: &SVector<T, N>) -> T {
        (*self).event_margin(cont, disc, x)
    }
    fn needs_samples(&self, disc: &Self::Disc) -> bool {
        (*self).needs_samples(disc)
    }
    fn sample_changes_cont(&self) -> bool {
        (*self).sample_changes_cont()
    }
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn rk4_joint(
        &self,
        cont: &mut Self::Cont,
        disc: &Self::Disc,
        ev: &Self::Eval,
        r: T,
        x: &mut SVector<T, N>,
        h: T,
        plant: impl Fn(&SVector<T, N>, T) -> SVector<T, N>,
    ) {
        (*self).rk4_joint(cont, disc, ev, r, x, h, plant)
    }
    #[inline]
    fn sample_in(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        dt: T,
        r: T,
        x: &SVector<T, N>,
        region: usize,
    ) -> Result<(), StepError> {
        (*self).sample_in(cont, disc, dt, r, x, region)
    }
    #[inline]
    fn constrain_joint(&self, cont: &mut Self::Cont, disc: &Self::Disc) -> bool {
        (*self).constrain_joint(cont, disc)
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

/// One step of `method` over `dt` of `c' = f(c)` from `c`, written into `next`: forward
/// Euler `c + dt f(c)`, or the classical fourth-order Runge-Kutta step with its stages
/// `c + dt/2 k1`, `c + dt/2 k2`, `c + dt k3` and the result
/// `c + dt/6 k1 + 2 dt/6 k2 + 2 dt/6 k3 + dt/6 k4`, each sum formed by [`Continuous::axpy`]
/// in this order (what [`Sampled::step`] does with a block's whole state by default).
#[inline]
pub fn integrate<T: Real, C: Continuous<T>>(
    c: &C,
    next: &mut C,
    dt: T,
    method: Method,
    f: impl Fn(&C) -> C,
) {
    match method {
        Method::Euler => {
            let k1 = f(c);
            next.clone_from(c);
            next.axpy(dt, &k1);
        }
        Method::Rk4 => {
            let half = dt * crate::c::<T>(0.5);
            let k1 = f(c);
            next.clone_from(c);
            next.axpy(half, &k1);
            let k2 = f(next);
            next.clone_from(c);
            next.axpy(half, &k2);
            let k3 = f(next);
            next.clone_from(c);
            next.axpy(dt, &k3);
            let k4 = f(next);
            let sixth = dt / crate::c::<T>(6.0);
            next.clone_from(c);
            next.axpy(sixth, &k1);
            next.axpy(sixth * crate::c::<T>(2.0), &k2);
            next.axpy(sixth * crate::c::<T>(2.0), &k3);
            next.axpy(sixth, &k4);
        }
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

/// What [`Sampled::step_or_hold`] applies when a sample is refused.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum FaultPolicy<T> {
    /// Hold the last valid command (0 before the first valid sample).
    #[default]
    Hold,
    /// Apply this safe value.
    Safe(T),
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
    /// Inputs with `|r|` or `|x_i|` above it are refused (`+inf`: no bound).
    input_bound: T,
    /// What `step_or_hold` applies on a refused sample.
    policy: FaultPolicy<T>,
    /// The last valid output (what `step_or_hold` holds).
    last_out: Output<T, N>,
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
            input_bound: crate::inf::<T>(),
            policy: FaultPolicy::Hold,
            last_out: Output::zero(),
        }
    }

    /// Refuses (with [`StepError::InputOutOfRange`]) every sample with `|r|` or a `|x_i|` above
    /// `bound`: the range a sensor can really report, so that an absurd finite reading (say
    /// `x1 = 1e20`) does not reach the adaptive laws. A NaN or non-positive `bound` is ignored
    /// (no bound), as is `+inf` (the default).
    pub fn with_input_bound(mut self, bound: T) -> Self {
        self.input_bound = if bound > T::zero() {
            bound
        } else {
            crate::inf::<T>()
        };
        self
    }

    /// What [`Self::step_or_hold`] applies on a refused sample.
    pub fn with_fault_policy(mut self, policy: FaultPolicy<T>) -> Self {
        self.policy = policy;
        self
    }

    /// [`Self::step`], always with a command: on an error the output is the last valid one
    /// (zero before the first) with `u` the last valid command ([`FaultPolicy::Hold`]) or the
    /// safe value ([`FaultPolicy::Safe`]), the error in [`Output::fault`], and every other
    /// field (`saturated` included) that of the last valid output; the controller state is
    /// unchanged. A non-finite safe value is replaced
    /// by 0, so `u` is always finite.
    pub fn step_or_hold(&mut self, r: T, x: &SVector<T, N>, dt: T) -> Output<T, N> {
        match self.step(r, x, dt) {
            Ok(out) => out,
            Err(e) => {
                let mut out = self.last_out;
                out.u = match self.policy {
                    FaultPolicy::Hold => self.last_out.u,
                    FaultPolicy::Safe(v) if v.is_finite() => v,
                    FaultPolicy::Safe(_) => T::zero(),
                };
                out.fault = Some(e);
                out
            }
        }
    }

    /// One sample: decide the discrete logic for `(r, x)` (the time since the previous sample
    /// being the previous call's `dt`), return `u` with diagnostics, and advance the controller
    /// state over `dt` seconds with `u`, `x` and `r` held.
    ///
    /// # Errors
    /// [`StepError::BadTimeStep`] for a non-positive or non-finite `dt`,
    /// [`StepError::InputOutOfRange`] beyond [`Self::with_input_bound`], the errors of
    /// [`Block::sample`], and [`StepError::NonFiniteOutput`] when the control law overflows. The
    /// state is unchanged on error. A non-finite update is refused without an error (see the
    /// module's *Faults*).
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
        check_inputs(r, x)?;
        if self.input_bound < crate::inf::<T>() {
            if r.abs() > self.input_bound {
                return Err(StepError::InputOutOfRange { index: None });
            }
            if let Some(i) = x.iter().position(|v| v.abs() > self.input_bound) {
                return Err(StepError::InputOutOfRange { index: Some(i) });
            }
        }
        // All or nothing: a sample refused here leaves the state as it was.
        let ev = self
            .block
            .sample_checked(&mut self.cont, &mut self.disc, self.prev_dt, r, x)?;
        // Nothing can refuse the sample any more: its output is the last valid one. On a hosted
        // target it is written in place (one copy of the output less, about 45 instructions on
        // x86-64); on bare metal built and copied, which costs about 135 instructions less on
        // the Cortex-M4F.
        #[cfg(not(target_os = "none"))]
        let out = {
            self.block
                .output_into(&self.cont, &self.disc, r, x, &ev, &mut self.last_out);
            &mut self.last_out
        };
        #[cfg(target_os = "none")]
        let out = &mut self.block.output(&self.cont, &self.disc, r, x, &ev);
        observe(&self.cont, &self.disc, out);
        // A refused advance keeps the state after the discrete logic.
        if !self
            .block
            .advance_sampled(&mut self.cont, &self.disc, r, x, &ev, dt, self.method)
        {
            out.fault = Some(StepError::NonFiniteUpdate);
        }
        let out = *out;
        #[cfg(target_os = "none")]
        {
            self.last_out = out;
        }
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
        self.last_out = Output::zero();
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
    /// region's new integral gain is zero or the moved integrator would not be finite (which
    /// would make every later sample refused). Nothing changes on error.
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
    /// As the PID controller's `retune`: [`ConfigError::BumplessImpossible`] also when the
    /// moved integrator would not be finite, which keeps the continuous state finite as the
    /// switch's [`Block::sample_checked`] relies on. Nothing changes on error.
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

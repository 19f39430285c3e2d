//! Stiff integrator for the 4-state model: Radau IIA of order 5 (three-stage collocation,
//! stiffly accurate, L-stable) with simplified Newton on the full 12×12 stage system, the
//! embedded error estimate of Hairer & Wanner's RADAU5 and directional event location
//! (§2.6, §5.2–5.3).
//!
//! Co-simulation with a sampled controller: [`Integrator::integrate`] advances over
//! `[t, t + dt]` with `u` held (zero-order hold), restarting with a first step of `h0`
//! (1e-5 s by default) and capping the step at the interval, as §5.2 recommends. Events are
//! located by Illinois regula falsi on the length of a Radau step from the last accepted
//! point, so the state at the event is the integrator's own solution (not an interpolant);
//! the root is taken to `1e-12 s` in time or `1e-10 m` in the event function, on the far
//! side of the surface, and the new mode's (opposite-direction) guard then starts armed but
//! not crossed, so it cannot re-trigger.

use nalgebra::{Matrix4, SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::error::SolveError;
use crate::model::{Discrete, EventKind, Model, State};

type M12 = SMatrix<f64, 12, 12>;
type V12 = SVector<f64, 12>;

const SQ6: f64 = 2.449_489_742_783_178;

/// Radau IIA(5) coefficients.
const A: [[f64; 3]; 3] = [
    [
        (88.0 - 7.0 * SQ6) / 360.0,
        (296.0 - 169.0 * SQ6) / 1800.0,
        (-2.0 + 3.0 * SQ6) / 225.0,
    ],
    [
        (296.0 + 169.0 * SQ6) / 1800.0,
        (88.0 + 7.0 * SQ6) / 360.0,
        (-2.0 - 3.0 * SQ6) / 225.0,
    ],
    [(16.0 - SQ6) / 36.0, (16.0 + SQ6) / 36.0, 1.0 / 9.0],
];
/// Error-estimate weights of RADAU5 (`DD1..DD3`).
const DD: [f64; 3] = [
    -(13.0 + 7.0 * SQ6) / 3.0,
    (-13.0 + 7.0 * SQ6) / 3.0,
    -1.0 / 3.0,
];
/// Real eigenvalue of `A⁻¹` (RADAU5's `U1`).
const U1: f64 = 3.637_834_252_744_496;
/// Newton iterations per step before the step is cut.
const NEWTON_MAX: usize = 10;

/// Solver options. Defaults are the reference implementation's (§5.2): `rtol = 1e-7`,
/// `atol = (1e-9 m, 1e-8 m/s, 1 Pa, 1e-9)`, first step 1e-5 s, at most 200 events per
/// interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverOptions {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerances per state `(y [m], v [m/s], p [Pa], xv [-])`.
    pub atol: [f64; 4],
    /// First step after every restart (sample instants and events) \[s\].
    pub h0: f64,
    /// Smallest step before [`Status::StepSizeUnderflow`] \[s\].
    pub h_min: f64,
    /// Largest number of step attempts in one call before [`Status::BudgetExhausted`].
    pub max_steps: usize,
    /// More events than this in one interval is [`Status::Chattering`] (§2.6).
    pub max_events: usize,
    /// Event location tolerance in time \[s\].
    pub event_t_tol: f64,
    /// Event location tolerance in the event function \[m\].
    pub event_g_tol: f64,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            rtol: 1e-7,
            atol: [1e-9, 1e-8, 1.0, 1e-9],
            h0: 1e-5,
            h_min: 1e-14,
            max_steps: 200_000,
            max_events: 200,
            event_t_tol: 1e-12,
            event_g_tol: 1e-10,
        }
    }
}

impl SolverOptions {
    fn validate(&self) -> Result<(), SolveError> {
        let pos = [
            ("rtol", self.rtol),
            ("h0", self.h0),
            ("h_min", self.h_min),
            ("event_t_tol", self.event_t_tol),
            ("event_g_tol", self.event_g_tol),
        ];
        for (name, value) in pos {
            if !(value.is_finite() && value > 0.0) {
                return Err(SolveError::BadOption { name, value });
            }
        }
        for value in self.atol {
            if !(value.is_finite() && value > 0.0) {
                return Err(SolveError::BadOption {
                    name: "atol",
                    value,
                });
            }
        }
        if self.max_steps == 0 {
            return Err(SolveError::BadOption {
                name: "max_steps",
                value: 0.0,
            });
        }
        Ok(())
    }
}

/// How an integration call ended. Never a panic: a failure is reported here with the state
/// reached so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Status {
    /// The end of the interval was reached.
    Ok,
    /// More than `max_events` events in one interval (§2.6).
    Chattering,
    /// The step size fell below `h_min` (repeated Newton failures or error-test failures).
    StepSizeUnderflow,
    /// `max_steps` step attempts were used up.
    BudgetExhausted,
}

/// A located event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    /// Time of the event \[s\] (the far side of the surface, within the tolerances).
    pub t: f64,
    /// What fired.
    pub kind: EventKind,
    /// The discrete state after the event.
    pub mode: Discrete,
    /// The state at the event (on the far side of the surface).
    pub state: State,
}

/// Work counters of a call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Stats {
    /// Accepted steps.
    pub accepted: usize,
    /// Rejected steps (error test or Newton failure).
    pub rejected: usize,
    /// Right-hand-side evaluations.
    pub rhs_evals: usize,
    /// Jacobian evaluations (one per step attempt from a new point).
    pub jac_evals: usize,
    /// Trial steps spent locating events.
    pub event_trials: usize,
}

/// The result of integrating one interval.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Time reached \[s\] (`t + dt` when `status` is [`Status::Ok`]).
    pub t: f64,
    /// State at `t`.
    pub state: State,
    /// Discrete state at `t`.
    pub mode: Discrete,
    /// Events located in the interval, in order.
    pub events: Vec<Event>,
    /// How the call ended.
    pub status: Status,
    /// Work counters.
    pub stats: Stats,
}

/// One logged point of [`Integrator::integrate_logged`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogPoint {
    /// Time \[s\].
    pub t: f64,
    /// State.
    pub state: State,
    /// Discrete state.
    pub mode: Discrete,
}

/// The Radau IIA(5) integrator for a [`Model`].
#[derive(Debug, Clone)]
pub struct Integrator {
    model: Model,
    opts: SolverOptions,
}

enum Trial {
    Converged { z1: State, newton: usize, z: V12 },
    Failed,
}

struct Run<'a> {
    it: &'a Integrator,
    u: f64,
    t: f64,
    z: State,
    mode: Discrete,
    h: f64,
    events: Vec<Event>,
    stats: Stats,
    attempts: usize,
}

impl Integrator {
    /// An integrator with the given options.
    ///
    /// # Errors
    /// A non-positive or non-finite option.
    pub fn new(model: Model, opts: SolverOptions) -> Result<Self, SolveError> {
        opts.validate()?;
        Ok(Self { model, opts })
    }

    /// The model.
    #[must_use]
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The options.
    #[must_use]
    pub fn options(&self) -> &SolverOptions {
        &self.opts
    }

    fn check_input(z: &State, u: f64, t: f64, dt: f64) -> Result<(), SolveError> {
        for (i, name) in ["y", "v", "p", "xv"].into_iter().enumerate() {
            if !z[i].is_finite() {
                return Err(SolveError::NonFiniteState { name, value: z[i] });
            }
        }
        if u.is_nan() {
            return Err(SolveError::NanCommand);
        }
        if !(t.is_finite() && dt.is_finite() && dt > 0.0) {
            return Err(SolveError::BadInterval { t, dt });
        }
        Ok(())
    }

    /// Integrates over `[t, t + dt]` with `u` held, from `z` in the discrete state `mode`.
    ///
    /// # Errors
    /// Non-finite state, NaN command or a bad interval. The integration's own failures are
    /// [`Outcome::status`] values.
    pub fn integrate(
        &self,
        z: &State,
        mode: Discrete,
        u: f64,
        t: f64,
        dt: f64,
    ) -> Result<Outcome, SolveError> {
        Self::check_input(z, u, t, dt)?;
        let mut run = self.start(z, mode, u, t, dt);
        let status = run.advance(t + dt);
        Ok(run.finish(status))
    }

    /// Integrates over `[t, t + dt]` with `u` held and also returns the state at the `n`
    /// equally spaced points `t + i dt/n`, `i = 1..=n`, which the steps hit exactly (one
    /// restart at `t`; the step size carries over between the log points).
    ///
    /// # Errors
    /// As [`Integrator::integrate`]; `n = 0` is a [`SolveError::BadOption`].
    pub fn integrate_logged(
        &self,
        z: &State,
        mode: Discrete,
        u: f64,
        t: f64,
        dt: f64,
        n: usize,
    ) -> Result<(Outcome, Vec<LogPoint>), SolveError> {
        Self::check_input(z, u, t, dt)?;
        if n == 0 {
            return Err(SolveError::BadOption {
                name: "n",
                value: 0.0,
            });
        }
        let mut run = self.start(z, mode, u, t, dt / n as f64);
        let mut log = Vec::with_capacity(n);
        let mut status = Status::Ok;
        for i in 1..=n {
            let target = if i == n {
                t + dt
            } else {
                t + dt * i as f64 / n as f64
            };
            status = run.advance(target);
            if status != Status::Ok {
                break;
            }
            log.push(LogPoint {
                t: run.t,
                state: run.z,
                mode: run.mode,
            });
        }
        Ok((run.finish(status), log))
    }

    fn start(&self, z: &State, mode: Discrete, u: f64, t: f64, cap: f64) -> Run<'_> {
        Run {
            it: self,
            u,
            t,
            z: *z,
            mode,
            h: self.opts.h0.min(cap),
            events: Vec::new(),
            stats: Stats::default(),
            attempts: 0,
        }
    }

    /// Weighted RMS norm with weights `atol + rtol max(|a|, |b|)`.
    fn norm(&self, e: &State, a: &State, b: &State) -> f64 {
        let mut s = 0.0;
        for i in 0..4 {
            let sc = self.opts.atol[i] + self.opts.rtol * a[i].abs().max(b[i].abs());
            let r = e[i] / sc;
            s += r * r;
        }
        (s / 4.0).sqrt()
    }

    fn norm12(&self, e: &V12, z0: &State) -> f64 {
        let mut s = 0.0;
        for k in 0..3 {
            for i in 0..4 {
                let sc = self.opts.atol[i] + self.opts.rtol * z0[i].abs();
                let r = e[4 * k + i] / sc;
                s += r * r;
            }
        }
        (s / 12.0).sqrt()
    }

    /// One Radau IIA step of length `h` from `z0` (simplified Newton with the Jacobian `j`
    /// at `z0`).
    fn trial(
        &self,
        z0: &State,
        u: f64,
        mode: Discrete,
        h: f64,
        j: &Matrix4<f64>,
        stats: &mut Stats,
    ) -> Trial {
        let mut m = M12::identity();
        for a in 0..3 {
            for b in 0..3 {
                let w = h * A[a][b];
                for r in 0..4 {
                    for c in 0..4 {
                        m[(4 * a + r, 4 * b + c)] -= w * j[(r, c)];
                    }
                }
            }
        }
        let lu = m.lu();
        let mut z = V12::zeros();
        let mut prev = f64::INFINITY;
        let mut eta = 1.0_f64;
        for iter in 1..=NEWTON_MAX {
            let mut f = [State::zeros(); 3];
            for (k, fk) in f.iter_mut().enumerate() {
                let zk = z0 + z.fixed_rows::<4>(4 * k);
                *fk = self.model.rhs(&zk, u, mode);
                stats.rhs_evals += 1;
                if !fk.iter().all(|x| x.is_finite()) {
                    return Trial::Failed;
                }
            }
            let mut g = V12::zeros();
            for (a, arow) in A.iter().enumerate() {
                let mut s = State::zeros();
                for (fb, ab) in f.iter().zip(arow) {
                    s += fb * (h * ab);
                }
                let r = -(z.fixed_rows::<4>(4 * a) - s);
                g.fixed_rows_mut::<4>(4 * a).copy_from(&r);
            }
            let Some(dz) = lu.solve(&g) else {
                return Trial::Failed;
            };
            z += dz;
            let nd = self.norm12(&dz, z0);
            if !nd.is_finite() {
                return Trial::Failed;
            }
            if iter > 1 {
                let theta = nd / prev;
                if theta >= 0.99 {
                    return Trial::Failed;
                }
                eta = theta / (1.0 - theta);
            }
            prev = nd;
            if eta * nd <= 0.03 || nd <= 1e-10 {
                let z1 = z0 + z.fixed_rows::<4>(8);
                return Trial::Converged {
                    z1,
                    newton: iter,
                    z,
                };
            }
        }
        Trial::Failed
    }

    /// RADAU5's error estimate for a converged step, as a weighted norm.
    #[allow(clippy::too_many_arguments)] // the step's context, all of it needed
    fn error(
        &self,
        z0: &State,
        z1: &State,
        u: f64,
        mode: Discrete,
        h: f64,
        j: &Matrix4<f64>,
        f0: &State,
        z: &V12,
        stats: &mut Stats,
    ) -> f64 {
        let e1 = Matrix4::identity() * (U1 / h) - j;
        let lu = e1.lu();
        let mut f2 = State::zeros();
        for (k, dd) in DD.iter().enumerate() {
            f2 += z.fixed_rows::<4>(4 * k) * (dd / h);
        }
        let Some(err) = lu.solve(&(f0 + f2)) else {
            return f64::INFINITY;
        };
        let mut n = self.norm(&err, z0, z1);
        if n >= 1.0 {
            // RADAU5's refinement for stiff components: one more solve with f at y0 + err.
            let f = self.model.rhs(&(z0 + err), u, mode);
            stats.rhs_evals += 1;
            match lu.solve(&(f + f2)) {
                Some(e) => n = self.norm(&e, z0, z1),
                None => return f64::INFINITY,
            }
        }
        if n.is_finite() { n } else { f64::INFINITY }
    }
}

impl Run<'_> {
    fn finish(self, status: Status) -> Outcome {
        Outcome {
            t: self.t,
            state: self.z,
            mode: self.mode,
            events: self.events,
            status,
            stats: self.stats,
        }
    }

    /// Advances to `t_end` exactly, handling events.
    fn advance(&mut self, t_end: f64) -> Status {
        let it = self.it;
        let opts = &it.opts;
        let model = &it.model;
        let mut rejected_last = false;
        while self.t < t_end {
            if self.attempts >= opts.max_steps {
                return Status::BudgetExhausted;
            }
            let remaining = t_end - self.t;
            let last = self.h >= remaining * (1.0 - 1e-12);
            let h = if last { remaining } else { self.h };
            if h < opts.h_min && !last {
                return Status::StepSizeUnderflow;
            }
            self.attempts += 1;
            let (f0, j, _) = model.rhs_jac(&self.z, self.u, self.mode);
            self.stats.rhs_evals += 1;
            self.stats.jac_evals += 1;
            let Trial::Converged { z1, newton, z } =
                it.trial(&self.z, self.u, self.mode, h, &j, &mut self.stats)
            else {
                self.stats.rejected += 1;
                self.h = h * 0.5;
                rejected_last = true;
                if self.h < opts.h_min {
                    return Status::StepSizeUnderflow;
                }
                continue;
            };
            let err = it.error(
                &self.z,
                &z1,
                self.u,
                self.mode,
                h,
                &j,
                &f0,
                &z,
                &mut self.stats,
            );
            let fac =
                0.9 * (1.0 + 2.0 * NEWTON_MAX as f64) / (newton as f64 + 2.0 * NEWTON_MAX as f64);
            let quot = (err.powf(0.25) / fac).clamp(0.125, 5.0);
            let h_new = h / quot;
            if err > 1.0 {
                self.stats.rejected += 1;
                self.h = h_new;
                rejected_last = true;
                if self.h < opts.h_min {
                    return Status::StepSizeUnderflow;
                }
                continue;
            }
            // Accepted: check the directional guards on [t, t + h].
            if let Some((kind, theta_z)) = self.crossing(&z1) {
                let (te, ze) = self.locate(kind, h, &j, theta_z);
                self.stats.accepted += 1;
                self.t = te;
                self.z = ze;
                self.mode = kind.apply(self.mode);
                self.events.push(Event {
                    t: te,
                    kind,
                    mode: self.mode,
                    state: ze,
                });
                if self.events.len() > opts.max_events {
                    return Status::Chattering;
                }
                self.h = opts.h0.min(t_end - self.t).max(opts.h_min);
                rejected_last = false;
                continue;
            }
            self.stats.accepted += 1;
            self.t = if last { t_end } else { self.t + h };
            self.z = z1;
            let grown = if rejected_last { h_new.min(h) } else { h_new };
            // a step cut short to hit t_end says little about the step size: keep the old one
            if !(last && h < self.h) {
                self.h = grown;
            }
            rejected_last = false;
        }
        Status::Ok
    }

    /// The earliest-firing guard between `self.z` and `z1`, with the end state of the step.
    fn crossing(&self, z1: &State) -> Option<(EventKind, State)> {
        let model = &self.it.model;
        let mut best: Option<(EventKind, f64)> = None;
        for g in model.guards(self.mode) {
            let s = f64::from(g.direction);
            let g0 = s * model.event_value(g.kind, &self.z);
            let g1 = s * model.event_value(g.kind, z1);
            if g0 <= 0.0 && g1 > 0.0 {
                // linear estimate of the crossing fraction, to order simultaneous guards
                let frac = if g1 - g0 > 0.0 { -g0 / (g1 - g0) } else { 0.0 };
                if best.is_none_or(|(_, f)| frac < f) {
                    best = Some((g.kind, frac));
                }
            }
        }
        best.map(|(k, _)| (k, *z1))
    }

    /// Locates the crossing of `kind` inside the accepted step `[t, t + h]` (Illinois on the
    /// step length), returning the time and state on the far side of the surface.
    fn locate(&mut self, kind: EventKind, h: f64, j: &Matrix4<f64>, z_end: State) -> (f64, State) {
        let it = self.it;
        let model = &it.model;
        let dir = model
            .guards(self.mode)
            .into_iter()
            .find(|g| g.kind == kind)
            .map_or(1.0, |g| f64::from(g.direction));
        let g_at = |z: &State| dir * model.event_value(kind, z);
        // bracket in step length: a (not crossed, g <= 0), b (crossed, g > 0); wa, wb are the
        // Illinois-weighted values used for the secant, ga/gb the true ones
        let (mut a, mut wa) = (0.0, g_at(&self.z));
        let (mut b, mut gb, mut zb) = (h, g_at(&z_end), z_end);
        let mut wb = gb;
        let mut side = 0i8;
        for k in 0..200 {
            if b - a <= it.opts.event_t_tol || gb <= it.opts.event_g_tol {
                break;
            }
            let mut c = a - wa * (b - a) / (wb - wa);
            if k % 5 == 4 || !(c > a && c < b) {
                c = 0.5 * (a + b);
            }
            self.stats.event_trials += 1;
            let Trial::Converged { z1: zc, .. } =
                it.trial(&self.z, self.u, self.mode, c, j, &mut self.stats)
            else {
                // cannot happen for a step shorter than an accepted one in practice; keep the
                // crossed end of the bracket, which is a valid solver state
                break;
            };
            let gc = g_at(&zc);
            if gc > 0.0 {
                b = c;
                gb = gc;
                wb = gc;
                zb = zc;
                if side == 1 {
                    wa *= 0.5;
                }
                side = 1;
            } else {
                a = c;
                wa = gc;
                if side == -1 {
                    wb *= 0.5;
                }
                side = -1;
            }
        }
        (self.t + b, zb)
    }
}

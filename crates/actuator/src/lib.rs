//! # pwlctl-actuator: the nonlinear subsea gate-valve actuator
//!
//! A physical model of a single-acting, spring-return (fail-safe-closed) subsea gate-valve
//! actuator driven by a proportional pressure-reducing/relieving valve, built from the
//! project's plant specification *"Nonlinear subsea electro-hydraulic gate-valve actuator"*
//! (equations N1–N16, L1–L3, sections §2–§6 cited below), with its own stiff integrator and its
//! linearisation to the paper's two-state form (45).
//!
//! ## The model in brief (SI units)
//!
//! * **State** `z = (y [m], v [m/s], p [Pa gauge], xv [-])`: piston position from the seated
//!   (closed) position, velocity, opening-chamber pressure, spool opening. **Input** `u` \[V\],
//!   saturated to `[u_min, u_max]` (0–10 V in pressure mode, ±10 V in flow mode).
//! * **Discrete state** ([`Discrete`]): contact mode `c ∈ {-1, 0, +1}` (closed stop, free, open
//!   stop) and, only for the sharp resistance law `w = 0`, the region `ρ ∈ {1, 2}` (§2.6).
//! * **Mechanics** (N4–N9): `m v' = F_hyd - k (L0 + y) - f(y) - F_fr(v) + F_stop` with the
//!   hydrostatic and guide-hole forces N5–N6 (`F_hyd(v = 0) = (p - p_sw) A_p` at the default
//!   `p_bore_rel = 0`), the restoring multiphase-flow resistance `f(y) = γ(y) y` with a logistic
//!   blend of width `w` between `γ1` and `γ2` at `y_b = 50 mm` (N8), tanh-regularised Coulomb
//!   plus viscous friction (N7), and one-sided penalty stops active only in their contact mode
//!   (N9).
//! * **Valve** (N10–N13): `p_ref = p_T + p_nom u_s/u_max`, `x_c = tanh(G_p (p_ref - p)/p_nom)`
//!   (or `x_c = u_s/u_max` in flow mode), a first-order spool lag with a smooth rate limit, and
//!   two sqrt-law orifices with a 1 % underlap and Simscape-style laminar regularisation.
//! * **Chamber** (N14): `p' = β/V(y) (Q_v - A_p v - C_L (p - p_sw))`, `V = V0 + A_p y`.
//! * **Parameters** ([`Parameters`]): Table P (§3.1), every field documented with unit and
//!   source; the derived constants N1–N3 in [`Derived`].
//! * **Scaled interface** (N15–N16): `x1 = (y - y_off)/L_s`, `x2 = v/L_s`, `u = u_trim + u_c`
//!   with `u_trim = u0(y_off) = 5.6577 V` ([`Adapter`]).
//!
//! ## What is here
//!
//! * [`Model`]: right-hand side N4–N14 in both valve modes, smooth blend and sharp law, command
//!   saturation, the analytic Jacobians `∂f/∂z` and `∂f/∂u` ([`Model::rhs_jac`], tested
//!   against central differences), the directional event functions of §2.6
//!   ([`Model::guards`]), the initial mode rule ([`Model::initial_mode`]), and the mechanical
//!   energy of §5.4 (1).
//! * [`linear`]: the equilibrium L1–L3 (`xv0` by a bracketed root search on `[-1, 1]`), the
//!   full 4-state Jacobian at `F_c = 0`, the scaling `z̃ = (x1, x2, p/1 MPa, xv)`, the R2 and D2
//!   reductions with PWA offsets and DC gains, the matching gains of condition (8), and
//!   [`Linearisation::fastest_eigenvalue`] (−36.2 ± 1421.7j s⁻¹ at the trim: the number a
//!   simulator cites when it refuses the paper's joint RK4 semantics for this plant, §5.2).
//! * [`solver`]: [`Integrator`], Radau IIA order 5 with error control and event location,
//!   co-simulated with a sampled controller (ZOH over each interval, restart with a 1e-5 s
//!   first step, step capped at the interval). It returns the end state and mode, the events
//!   located in the interval and a [`Status`] (`Ok`, `Chattering` after more than 200 events,
//!   `StepSizeUnderflow`, `BudgetExhausted`), never a panic; [`Integrator::integrate_logged`]
//!   samples a finer grid (e.g. 1 ms inside a 10 ms interval) by stepping onto it.
//! * [`Plant`]: the state, mode and time of a sampled plant, stepped one interval at a time
//!   (the shape a simulator's plant interface needs).
//! * [`experiment`]: the open-loop step runners of §6.1.
//!
//! ## Solver choice: a hand-written Radau IIA(5), not diffsol
//!
//! The issue asked to prefer a well-kept crate, naming diffsol's BDF/SDIRK families. diffsol
//! 0.19 was evaluated (about 20 minutes) and not taken, for these reasons:
//!
//! * **Build weight.** Even with `default-features = false, features = ["nalgebra"]`, its
//!   linear-algebra layer (`diffsol-la` 0.3) pulls in `faer` 0.24 with sparse linear algebra
//!   unconditionally, plus `petgraph` and `serde_json`: 93 crates, 3 min 42 s for a debug build
//!   of an empty binary on one core of the shared build machine. This crate's whole
//!   dependency tree is nalgebra 0.35 (already in the workspace), serde and thiserror. (Its
//!   nalgebra version, 0.35, would have matched.)
//! * **Events.** diffsol's root finding reports any sign change of the root function, located
//!   on the interpolant, with the solver's internal state left at the end of the step. §2.6
//!   needs *directional* guards that depend on the discrete mode, a mode switch and a restart
//!   at the located point; with diffsol that is a filter over roots plus a rebuild or state
//!   reset of the problem per event and per sample (the command `u` and the mode as
//!   parameters), i.e. most of the event logic would be ours anyway.
//! * **Shape of the problem.** Four states, restarted at every sample (every 1–10 ms) with a
//!   first step of 1e-5 s: the per-solver setup cost and the generic machinery (sparse
//!   Jacobian colouring, sensitivities, adjoints) buy nothing here, and a restart per sample
//!   discards BDF's order build-up, which favours a one-step method.
//!
//! So the integrator is a one-step method written for this problem: Radau IIA of order 5
//! (the reference implementation's method), simplified Newton on the full 12×12 real stage
//! system (cheaper to write correctly than the complex-transformed form and negligible at
//! this size), the analytic Jacobian at every step, RADAU5's embedded error estimate, and
//! event location by Illinois regula falsi on the step length from the last accepted point,
//! so the event state is the integrator's own solution (to `1e-12 s` or `1e-10 m`). It is
//! checked in the tests against a very-small-step explicit reference (classical RK4 at
//! `h = 1e-6 s`, stable here because `h |λ|max` is far below 2.78 outside stick) and against
//! the closed-form solution of the linearised model.
//!
//! ## Verification (measured; the tests say where each reference comes from)
//!
//! * **Linearisation** (`tests/linearisation.rs`): the §4.3 numbers (eigenvalues −8.54,
//!   −89.9, −36.2 ± 1421.7j; R2 and D2 `a21/a22/b2/c2` per region; DC gains 0.2136/0.2161;
//!   `F0`, `K0`; the flow-mode variant) within 0.5 %, and the Python reference's
//!   `linearization.json` to 1e-6 of each Jacobian row and 1e-5 in `a21/a22/b2`.
//! * **Open-loop runs of §6.1** (`tests/openloop.rs`) against the independent Python
//!   reference traces (SciPy Radau, `tests/data/reference/`): worst difference over all seven
//!   2 s runs 8.5e-10 m in `y` and 3.9 Pa in `p` (acceptance: 0.02 mm, 20 kPa); stop impacts at
//!   0.883491 s and 0.661823 s, within 1e-6 s of the reference.
//! * **Closed loop** (`tests/closed_loop.rs`): the §6.3 sampled PI over Case 1, 40 s at 10 ms
//!   (4000 restarts), against the reference traces: 2.1e-10 m and 1.1 Pa at worst, for the
//!   blend and for the sharp law with its two region events; MSE x1 3.3981e-4 / 3.3990e-4
//!   (§5.4 (7) quotes 3.3981e-4 / 3.3991e-4).
//! * **Integrator** (`tests/solver.rs`) against classical RK4 at `h = 1e-6 s` with state-based
//!   contact: 1.8e-11 m / 0.09 Pa (small step), 5.7e-9 m / 26 Pa (full open with impact)
//!   over 0.8 s.
//! * **Invariants of §5.4** (`tests/invariants.rs`): energy balance to 4.5e-6–3.1e-5
//!   (tolerance 2e-3), the F_c = 0 5 mV step against the exact ZOH response of the 4-state
//!   linearisation to 7.7e-5 of the peak (tolerance 1e-4), and the others listed there.
//! * **Cost**: a 2 s run restarted every 1 ms (2000 restarts) takes about 8400 accepted steps
//!   and 5–6e4 right-hand-side evaluations, 20–50 ms in release on the shared build machine
//!   (`cargo run --release -p pwlctl-actuator --example open_loop` prints these per run).
//!
//! ## What this crate does not do
//!
//! * It knows nothing of scenario files or controllers: `pwlctl-sim` wires it in
//!   (`plant.kind = "subsea_actuator"`, whose `[plant.parameters]` deserialize into
//!   [`Parameters`]; `pwlctl_sim::plant::ActuatorSampled` puts [`Plant`] and [`Adapter`] behind
//!   the sampled-plant interface, so the core's PID, MRAC and switch controllers, the
//!   `open_loop` command, `[faults]`, `compare`, `sweep` and `robustness` run on it), and the
//!   CLI's `pwlctl linearize` prints [`linear`]'s numbers (docs/actuator.md).
//! * No fixed-step Rosenbrock/TR-BDF2 option for firmware-like benchmarks (§5.2, last item).
//! * No pressure-dependent bulk modulus, Stribeck friction, line dynamics or flow-driven regime
//!   detector (§7 of the specification).
//! * No controllers of its own: the closed-loop test writes the §6.3 PI by hand, as an
//!   independent check of the simulator's runs of the core's controllers.

pub mod error;
pub mod experiment;
pub mod linear;
pub mod model;
pub mod params;
pub mod plant;
mod quad;
pub mod solver;

pub use error::{LinearError, ParamError, PlantError, SolveError};
pub use linear::{Adapter, Equilibrium, Linearisation, Reduced, Reduction};
pub use model::{Contact, Discrete, EventKind, Forces, Guard, Model, Region, State};
pub use params::{Derived, Parameters, ValveMode};
pub use plant::Plant;
pub use solver::{Event, Integrator, LogPoint, Outcome, SolverOptions, Stats, Status};

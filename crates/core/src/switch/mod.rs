//! The PID/MRAC switch controller (paper Section 3.4, eqs. (15)-(25)).
//!
//! Each region `i` has a stage, PID or MRAC, starting in PID. While the plant's region is in its
//! PID stage, `u = u_PID` and (with `adapt_in_pid`) the laws (11) run on the PID-driven data. At
//! each sample a hand-over *criterion* is evaluated; the region hands over to MRAC
//! (`u = F_i x + K_i r`) when it passes under the common rules below.
//!
//! **Criterion [`Criterion::Paper`]** (eq. (16)): `||x_hat - x||_2 <= eps` with the estimated
//! state of eq. (23). Eq. (23) as printed, `(F^T F)^-1 F^T (u - K r)`, is singular for `n > 1`
//! (`F^T F` is an `n x n` matrix of rank 1); we use the Moore-Penrose pseudo-inverse of the row
//! `F`, `x_hat = F^T (u_PID - K r) / (F F^T)`, with two conventions (settings of
//! [`SwitchSpec`]): `x_hat = 0` when `F = 0` exactly (`pinv_zero`, the pseudo-inverse of a zero
//! matrix), and the test skipped when `0 < F F^T <= singular_guard` (default `1e-12`).
//!
//! **Criterion [`Criterion::Residual`]**: `rho = |F_i x + K_i r - u_PID|` below an absolute
//! threshold `eps_u` or a relative one `eps_rel * max(|u_PID|, u_floor)`, with `(F_i, K_i) != 0`:
//! the well-posed n-dimensional form of (16); the jump of `u` at the hand-over is at most the
//! threshold.
//!
//! **Criterion [`Criterion::Identifier`]**: the normalised prediction error `nu` of a
//! series-parallel identifier of the plant's last row (gradient or recursive least squares,
//! [`IdentCont`]) below `eps_id`, with `b_hat > b_min`; the hand-over can install the
//! certainty-equivalence gains of the estimate ([`MracInit::CertaintyEquivalence`]).
//!
//! **Common rules** ([`SwitchDisc`]): a sample passes when the criterion holds and the plant has
//! been in its current region for `T_min`; the region hands over when the samples of the current
//! visit have passed for `T_hold` (a run of consecutive passes, reset on a failure and on a
//! region change); after the hand-over `u = (1 - l) u_PID + l u_MRAC`,
//! `l = min(1, (time since the hand-over) / T_blend)` frozen over each sample; an optional
//! time-out `T_max` hands over after `T_max` in the region whatever the criterion. Stages latch
//! per region ([`Latch::Latched`]: once MRAC, always MRAC, also on re-entry) or restart on each
//! region entry ([`Latch::RestartOnEntry`]). The PI integrator keeps integrating in both stages.
//!
//! **No absolute time.** The rules read elapsed times ([`Elapsed`]: time in the region, length of
//! the run of passing samples, time since each region's hand-over), advanced at each sample by
//! the time since the previous one with compensated summation, and each stops growing once past
//! every threshold that reads it. They stay small and accurate, so an `f32` controller makes the
//! same decisions at hour 100 as at second 10 (a running `t += dt` in `f32` at 10 ms runs 2.3 %
//! slow after 2.3 h and stops after 73 h). Times are compared with a tolerance of `1e-9` s plus
//! 16 rounding units of `T` at the elapsed time compared ([`time_tol`]).
//!
//! Files: `controller` (the [`Switch`], its settings and its `Block` impl), `handover` (stages,
//! timing, latch, blend), `criteria`, `identifier` (gradient and RLS).
//!
//! Units: `eps` in state units; `eps_u`, `u_floor` in input units; times in s.

mod controller;
mod criteria;
mod handover;
mod identifier;

pub use controller::{Switch, SwitchCont, SwitchEval, SwitchSpec};
pub use criteria::{Criterion, CriterionKind, estimated_state};
pub use handover::{Elapsed, Latch, MracInit, SwitchDisc, time_tol};
pub use identifier::{EstimatorKind, IdentCont, Rls};

//! The switch controller's own sampled advance (`Block::advance_sampled`, which integrates only
//! the entries that move) against the whole-state default of `Block` (`block::integrate` with
//! `Block::derivative` on the whole `SwitchCont`, the code every `Sampled::step` ran before):
//! bit for bit, the state and the output after every sample, for every setting that changes
//! which entries move (criteria, identifier with gradient and RLS, integrator policy,
//! derivative filter, output and command limits, adaptation in the PID stage, shared sets, dead
//! zone, leakage, projection, signed zeros in the initial parameters), RK4 and Euler, `f64`
//! and `f32`, in closed loop with the plant `eq43` and on random inputs with periods that make
//! the advance overflow and readings that make the output overflow (the discrete logic undone).
//! The switch's `sample_checked` and `output_into` are compared with the defaults the same way.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{XorShift, c, col, fingerprint, mrac_spec, pid_spec, ref_model, row};
use nalgebra::{SVector, Vector2};
use pwlctl_core::block::Block;
use pwlctl_core::limits::CommandLimits;
use pwlctl_core::prelude::*;
use pwlctl_core::switch::{Criterion, Latch, MracInit, Rls, SwitchCont, SwitchDisc, SwitchEval};

/// A switch controller whose `sample_checked`, `output_into` and `advance_sampled` are the
/// trait's defaults: every other method is the switch's own.
#[derive(Clone)]
struct Whole<T: Real>(Switch<T, 2, 2, 1>);

impl<T: Real> Block<T, 2> for Whole<T> {
    type Cont = SwitchCont<T, 2, 2>;
    type Disc = SwitchDisc<T, 2, 2>;
    type Eval = SwitchEval<T, 2>;
    fn initial(&self) -> (Self::Cont, Self::Disc) {
        self.0.initial()
    }
    fn sample(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        dt: T,
        r: T,
        x: &SVector<T, 2>,
    ) -> Result<(), StepError> {
        self.0.sample(cont, disc, dt, r, x)
    }
    fn eval(&self, cont: &Self::Cont, disc: &Self::Disc, r: T, x: &SVector<T, 2>) -> Self::Eval {
        self.0.eval(cont, disc, r, x)
    }
    fn u(&self, eval: &Self::Eval) -> T {
        self.0.u(eval)
    }
    fn derivative(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, 2>,
        eval: &Self::Eval,
    ) -> Self::Cont {
        self.0.derivative(cont, disc, r, x, eval)
    }
    fn output(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, 2>,
        eval: &Self::Eval,
    ) -> Output<T, 2> {
        self.0.output(cont, disc, r, x, eval)
    }
    fn constrain(&self, cont: &mut Self::Cont) {
        self.0.constrain(cont);
    }
}

/// The settings compared: each changes which entries of the state move in a step.
fn variants<T: Real>() -> Vec<(&'static str, Switch<T, 2, 2, 1>)> {
    let rm = ref_model::<T>;
    let build = |pid: PidSpec<T, 2, 2>, mrac: MracSpec<T, 2, 2>, spec: SwitchSpec<T>| {
        Switch::try_new(rm(), pid, mrac, spec).unwrap()
    };
    let pid_d = PidSpec {
        gains: [
            PidGains::pid(row(20.0, 1.0), row(10.0, 1.0), row(0.5, 0.1)),
            PidGains::pid(row(15.0, 3.0), row(2.0, 2.0), row(0.2, 0.3)),
        ],
        derivative_filter: c(50.0),
        u_min: c(-2.0),
        u_max: c(2.0),
        anti_windup: AntiWindup::BackCalculation {
            tracking_time: c(0.3),
        },
        integrator: IntegratorPolicy::PerRegion,
    };
    let pid_clamped = PidSpec {
        u_min: c(-1.5),
        u_max: c(1.5),
        integrator: IntegratorPolicy::ResetOnEntry,
        ..pid_spec()
    };
    // Signed zeros in the initial parameters: the entries a step does not move must still come
    // out as the whole-state sums `-0 + 0 = +0` give them.
    let mut mrac_zeros = mrac_spec::<T>();
    mrac_zeros.f0 = [row(-0.0, 0.0), row(0.0, -0.0)];
    mrac_zeros.k0 = [c(-0.0), c(-0.0)];
    let mut mrac_robust = mrac_spec::<T>().with_bounds(c(-3.0), c(3.0));
    mrac_robust.sigma = c(0.1);
    mrac_robust.dead_zone = c(0.02);
    mrac_robust.gamma_f = [c(5.0), c(2.0)];
    mrac_robust.gamma_k = [c(3.0), c(0.5)];
    let mut mrac_shared = mrac_spec::<T>();
    mrac_shared.sharing = ParamSharing::Shared;
    let limits = CommandLimits::range(c(-1.0), c(1.2)).with_rate_limit(c(20.0));
    let rls = Criterion::Identifier {
        eps_id: c(0.05),
        lambda: c(20.0),
        gamma: c(200.0),
        b_min: c(0.5),
        a0: T::zero(),
        b0: c(4.0),
        rls: Some(Rls {
            forgetting: c(0.5),
            p0: c(10.0),
            p_max: c(100.0),
        }),
    };
    vec![
        ("paper", build(pid_spec(), mrac_spec(), SwitchSpec::paper())),
        (
            "paper, signed zeros",
            build(pid_spec(), mrac_zeros, SwitchSpec::paper()),
        ),
        (
            // No command limits: an absurd reading that changes the region resets the
            // integrator, then the output overflows and the reset must be undone.
            "paper, integrator reset on entry",
            build(
                PidSpec {
                    integrator: IntegratorPolicy::ResetOnEntry,
                    ..pid_spec()
                },
                mrac_spec(),
                SwitchSpec::paper(),
            ),
        ),
        (
            "residual, no adaptation in PID, zero init",
            build(
                pid_clamped,
                mrac_spec(),
                SwitchSpec {
                    adapt_in_pid: false,
                    mrac_init: MracInit::Zero,
                    latch: Latch::RestartOnEntry,
                    // Without adaptation in the PID stage `F = 0` never passes the residual
                    // test: the time-out hands over.
                    t_max: c(0.5),
                    ..SwitchSpec::residual()
                },
            ),
        ),
        (
            "identifier (gradient)",
            build(
                pid_spec(),
                mrac_spec(),
                SwitchSpec {
                    t_max: c(8.0),
                    ..SwitchSpec::identifier()
                },
            ),
        ),
        (
            "identifier (RLS), derivative term, limits",
            build(
                pid_d,
                mrac_robust,
                SwitchSpec {
                    criterion: rls,
                    limits,
                    t_max: c(3.0),
                    ..SwitchSpec::identifier()
                },
            ),
        ),
        (
            "paper, shared set, robust laws, limits without protection",
            build(
                pid_d,
                mrac_robust,
                SwitchSpec {
                    limits: limits.with_protection(false),
                    t_blend: c(0.2),
                    ..SwitchSpec::paper()
                },
            ),
        ),
        (
            "paper, shared set, command limits",
            build(
                pid_spec(),
                mrac_shared,
                SwitchSpec {
                    limits,
                    t_max: c(1.0),
                    ..SwitchSpec::paper()
                },
            ),
        ),
    ]
}

/// `Debug` of an output and of the controller's state: every float printed exactly.
fn trace<T: Real, B>(ctl: &Sampled<T, 2, B>, out: &Result<Output<T, 2>, StepError>) -> String
where
    B: Block<T, 2, Cont = SwitchCont<T, 2, 2>, Disc = SwitchDisc<T, 2, 2>>,
{
    format!("{out:?} || {}", fingerprint(ctl))
}

/// The two forms on the same inputs, compared after every sample; and a third copy driven by
/// `step_or_hold` (whose last valid output the hosted step writes in place), against what its
/// documentation says: the output of `step` when it succeeds, else the last one that
/// succeeded (zero before the first) with the error in `fault`.
fn compare<T: Real>(name: &str, method: Method, inputs: &[(T, SVector<T, 2>, T)]) {
    for (variant, switch) in variants::<T>() {
        let mut own = Sampled::new(switch, method);
        let mut whole = Sampled::new(Whole(switch), method);
        let mut held = Sampled::new(switch, method);
        let mut last_ok = Output::zero();
        for (k, (r, x, dt)) in inputs.iter().enumerate() {
            let a = own.step(*r, x, *dt);
            let b = whole.step(*r, x, *dt);
            assert_eq!(
                trace(&own, &a),
                trace(&whole, &b),
                "{name}, {variant}, {method:?}: sample {k}"
            );
            let expected = match a {
                Ok(out) => {
                    last_ok = out;
                    out
                }
                Err(e) => Output {
                    fault: Some(e),
                    ..last_ok
                },
            };
            let h = held.step_or_hold(*r, x, *dt);
            assert_eq!(
                format!("{h:?}"),
                format!("{expected:?}"),
                "{name}, {variant}, {method:?}: step_or_hold at sample {k}"
            );
        }
    }
}

/// Closed loop with the plant `eq43` (RK4, 10 ms, 4,001 samples of Case 1 and a faster
/// reference): handovers, region changes, saturation.
#[test]
fn closed_loop_bit_identical() {
    for method in [Method::Rk4, Method::Euler] {
        for (variant, switch) in variants::<f64>() {
            let mut own = Sampled::new(switch, method);
            let mut whole = Sampled::new(Whole(switch), method);
            let mut x = Vector2::new(0.0, 0.0);
            let mut handovers = 0;
            for k in 0..4001 {
                let r = if (k / 250) % 2 == 0 {
                    common::case1_r(k)
                } else {
                    0.3 * common::case1_r(k)
                };
                let a = own.step(r, &x, 0.01);
                let b = whole.step(r, &x, 0.01);
                assert_eq!(
                    trace(&own, &a),
                    trace(&whole, &b),
                    "{variant}, {method:?}: sample {k}"
                );
                let Ok(out) = a else {
                    panic!("{variant}, {method:?}: sample {k} refused: {a:?}")
                };
                handovers += usize::from(out.handover);
                x = common::Eq43::rk4(&x, out.u, 0.01);
            }
            // The comparison covers both stages: some region handed over.
            assert!(handovers > 0, "{variant}, {method:?}: no handover");
        }
    }
}

/// Seeded random inputs as in the step benchmark, with now and then a period so long that the
/// advance overflows (refused: `NonFiniteUpdate`), now and then a non-finite input, and now and
/// then a reading `x1 = +-huge` so large that the control law overflows (refused:
/// `NonFiniteOutput`, after the discrete logic ran: a region entry, an integrator reset on
/// entry, which the switch's `sample_checked` must undo as the default does).
fn random_inputs<T: Real>(seed: u64, len: usize, huge: f64) -> Vec<(T, SVector<T, 2>, T)> {
    let mut rng = XorShift(seed);
    (0..len)
        .map(|k| {
            let r = if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 };
            let x1 = rng.uniform(-0.3, 0.5);
            let x2 = rng.uniform(-3.0, 3.0);
            let dt = match rng.next_u64() % 64 {
                0 => 1e30,
                1 => 1e200,
                2 => 1e-7,
                _ => 0.01,
            };
            let x2 = if rng.next_u64().is_multiple_of(128) {
                f64::NAN
            } else {
                x2
            };
            // The first sample too (it starts the derivative filter, which must be undone).
            let x1 = match rng.next_u64() % 64 {
                _ if k == 0 => -huge,
                0 => huge,
                1 => -huge,
                _ => x1,
            };
            (c::<T>(r), col::<T>(x1, x2), c::<T>(dt))
        })
        .collect()
}

#[test]
fn random_inputs_bit_identical_f64() {
    // 20 * 1e307 (k_p^1 x1) overflows f64 (max 1.8e308).
    let inputs = random_inputs::<f64>(0x5eed_2017_0043, 3000, 1e307);
    // The overflowing periods and outputs are refused in both forms, not skipped by the inputs.
    let mut ctl = Sampled::new(variants::<f64>()[0].1, Method::Rk4);
    let (mut faults, mut refused) = (0, 0);
    for (r, x, dt) in &inputs {
        match ctl.step(*r, x, *dt) {
            Ok(o) if o.fault == Some(StepError::NonFiniteUpdate) => faults += 1,
            Err(StepError::NonFiniteOutput) => refused += 1,
            _ => {}
        }
    }
    assert!(faults > 0, "no refused advance in the inputs");
    assert!(refused > 0, "no refused output in the inputs");
    for method in [Method::Rk4, Method::Euler] {
        compare("f64", method, &inputs);
    }
}

#[test]
fn random_inputs_bit_identical_f32() {
    // 20 * 1e38 overflows f32 (max 3.4e38).
    let inputs = random_inputs::<f32>(0x0bad_5eed_0017, 3000, 1e38);
    for method in [Method::Rk4, Method::Euler] {
        compare("f32", method, &inputs);
    }
}

/// A retune whose bumpless transfer would move the integrator to a non-finite value is refused
/// and changes nothing: `Sampled` keeps its continuous state finite, which the switch's
/// all-or-nothing discrete logic relies on (it tests only what it writes).
#[test]
fn retune_to_a_non_finite_integrator_is_refused() {
    let mut ctl = Sampled::new(variants::<f64>()[0].1, Method::Rk4);
    let x = Vector2::new(0.1, 0.2);
    ctl.step(1.0, &x, 0.01).unwrap();
    let before = fingerprint(&ctl);
    // k_i = (1e-160, 0): |k_i|^2 = 1e-320 (subnormal, still positive), so the transfer moves
    // z_1 by 1e-160 (u_old - u_new) / 1e-320, which overflows to infinity for any difference
    // of the outputs above ~2e-148 (here it is of order 1: the first entry of k_p changes by 40 or 45).
    let gains = [PidGains::pi(row(60.0, 2.0), row(1e-160, 0.0)); 2];
    assert_eq!(ctl.retune(gains), Err(ConfigError::BumplessImpossible));
    assert_eq!(fingerprint(&ctl), before);
    assert!(ctl.step(1.0, &x, 0.01).is_ok());
    // Finite new gains are still taken.
    let gains = [PidGains::pi(row(60.0, 2.0), row(5.0, 1.0)); 2];
    assert_eq!(ctl.retune(gains), Ok(()));
}

//! The specification's invariants (§5.4) on the nonlinear model and its integrator.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use approx::assert_relative_eq;
use common::{model, run, spec_runs, trim};
use nalgebra::{SMatrix, SVector};
use pwlctl_actuator::experiment::{Run, StepExperiment};
use pwlctl_actuator::linear::{equilibrium, linearise, linearise_at_x1, u_trim};
use pwlctl_actuator::{Model, Parameters, Reduction, SolverOptions, State};

fn state_of(s: &pwlctl_actuator::experiment::Sample) -> State {
    State::new(s.y, s.v, s.p, s.xv)
}

/// §5.4 (1): `ΔE = ∫ (F_hyd - F_fr + F_stop) v dt` in FREE mode, trapezoidal at 1 ms.
fn energy_residual(m: &Model, r: &Run) -> (f64, f64) {
    let mut work = 0.0;
    let power = |s: &pwlctl_actuator::experiment::Sample| {
        let z = state_of(s);
        let f = m.forces(&z, s.u, m.initial_mode(s.y));
        (f.f_hyd - f.f_fr + f.f_stop) * s.v
    };
    for w in r.samples.windows(2) {
        work += 0.5 * (power(&w[0]) + power(&w[1])) * (w[1].t - w[0].t);
    }
    let e0 = m.mechanical_energy(&state_of(&r.samples[0]));
    let e1 = m.mechanical_energy(&state_of(r.samples.last().unwrap()));
    (e1 - e0, work)
}

#[test]
fn mechanical_energy_balance() {
    // Tolerance 2e-3 relative at 1 ms trapezoidal quadrature (§5.4 (1)); the reference
    // reports 1.8e-5 to 3.1e-5 for the small steps.
    let m = model();
    for (name, x1, u) in spec_runs(&m).into_iter().take(5) {
        let r = run(&m, x1, u);
        let (de, work) = energy_residual(&m, &r);
        let rel = (de - work).abs() / de.abs();
        println!("{name}: dE = {de:.6} J, work = {work:.6} J, rel = {rel:.2e}");
        assert!(rel < 2e-3, "{name}: dE {de} vs work {work} ({rel:.2e})");
    }
}

#[test]
fn static_balance_and_pressure_regulation_at_rest() {
    let m = model();
    let par = m.parameters().clone();
    let d = *m.derived();
    for (name, x1, u) in spec_runs(&m).into_iter().take(5) {
        let r = run(&m, x1, u);
        let s = *r.samples.last().unwrap();
        let z = state_of(&s);
        let f = m.forces(&z, u, m.initial_mode(s.y));
        // §5.4 (2): |F_hyd - k(L0 + y) - f(y)| <= F_c at rest (friction holds the rest)
        let residual = f.f_hyd - f.f_spring - f.f_res;
        assert!(residual.abs() <= par.f_c, "{name}: residual {residual} N");
        // §5.4 (3): p_ref - p = p_nom atanh(x_c)/G_p and x_c = xv + τ_v dxv/dt in the
        // linear range of N13, so |p - p_ref| <= p_nom atanh(|xv| + τ_v |dxv/dt|)/G_p.
        let dxv = m.rhs(&z, u, m.initial_mode(s.y))[3];
        let bound = par.p_nom * (s.xv.abs() + par.tau_v * dxv.abs()).atanh() / par.g_p;
        assert!(
            (s.p - f.p_ref).abs() <= bound + 1.0,
            "{name}: |p - p_ref| = {} > {bound}",
            (s.p - f.p_ref).abs()
        );
        assert!((s.p - f.p_ref).abs() < 10e3, "{name}");
        assert!(d.p_t < s.p && s.p < d.p_s);
    }
}

#[test]
fn converged_rest_without_friction_is_the_l1_equilibrium() {
    // §5.4 (2): with F_c = 0 converged rest states give p = p0(y) of L1 to 1e-6 relative.
    // Slowest pole -8.5 1/s: after 2.9 s of the 3 s run the transient is e^-24 of the step.
    let m = Model::new(Parameters {
        f_c: 0.0,
        ..Parameters::default()
    })
    .unwrap();
    let u = u_trim(&m).unwrap() + 0.2;
    let exp = StepExperiment {
        x1_start: 0.0,
        u_after: u,
        t_step: 0.1,
        t_end: 3.0,
        dt: 1e-3,
    };
    let r = exp.run(&m, SolverOptions::default()).unwrap();
    let s = r.samples.last().unwrap();
    let eq = equilibrium(&m, s.y).unwrap();
    assert_relative_eq!(s.p, eq.p0, max_relative = 1e-6);
    // and the equilibrium command at that position is the applied one
    assert_relative_eq!(eq.u0, u, max_relative = 1e-6);
}

#[test]
fn pressure_bounds_in_every_run() {
    // §5.4 (4): p_T - δ <= p <= p_s + δ with δ = 3 MPa for stop impacts, and p > 0.
    let m = model();
    let d = *m.derived();
    for (name, x1, u) in spec_runs(&m) {
        let r = run(&m, x1, u);
        for s in &r.samples {
            assert!(
                s.p > 0.0 && s.p >= d.p_t - 3e6 && s.p <= d.p_s + 3e6,
                "{name}: p = {} at {}",
                s.p,
                s.t
            );
        }
    }
}

#[test]
fn fail_safe_closure_rests_on_the_closed_stop() {
    // §5.4 (5): from u = 0 the valve ends CLOSED at y ≈ -F_net/k_c (-0.072 mm) with p → p_T.
    // At rest in contact: k_c (-y) = k L0 + f(y) - F_hyd ± F_c, so
    // |y + (k L0 - (p - p_sw) A_p)/k_c| <= (F_c + |f(y)|)/k_c.
    let m = model();
    let par = m.parameters().clone();
    let d = *m.derived();
    let r = run(&m, 0.0, 0.0);
    let s = r.samples.last().unwrap();
    let y_pred = -(par.k * par.l0 - (s.p - d.p_sw) * d.a_p) / par.k_c;
    assert!(
        (s.y - y_pred).abs() <= (par.f_c + par.gamma1 * s.y.abs()) / par.k_c,
        "{} vs {y_pred}",
        s.y
    );
    assert!((s.y + 0.072e-3).abs() < 0.001e-3, "{}", s.y);
    // p still decays towards p_T: monotone over the last 0.5 s
    let tail: Vec<f64> = r.samples[1500..].iter().map(|s| s.p).collect();
    assert!(tail.windows(2).all(|w| w[1] <= w[0]));
}

#[test]
fn small_steps_are_monotone() {
    // §5.4 (6): min(sign(Δu) Δy_k) >= -1e-9 m for |Δu| <= 0.2 V without contact.
    let m = model();
    for (x1, du) in [
        (0.0, 0.2),
        (0.0, -0.2),
        (0.25, 0.2),
        (0.25, -0.2),
        (0.0, 0.05),
        (0.25, -0.1),
    ] {
        let r = run(&m, x1, trim(&m, x1) + du);
        let worst = r
            .samples
            .windows(2)
            .map(|w| du.signum() * (w[1].y - w[0].y))
            .fold(f64::INFINITY, f64::min);
        assert!(worst >= -1e-9, "x1 {x1}, du {du}: {worst}");
        assert!(r.events.is_empty());
    }
}

/// Zero-order-hold response of the 4-state linearisation to a step `du` at `t_step`, by the
/// matrix exponential of the augmented system `[[A, B], [0, 0]]` over one 1 ms interval.
fn linear_response(
    a: &SMatrix<f64, 4, 4>,
    b: &SVector<f64, 4>,
    du: f64,
    n: usize,
    k_step: usize,
) -> Vec<SVector<f64, 4>> {
    let mut aug = SMatrix::<f64, 5, 5>::zeros();
    aug.fixed_view_mut::<4, 4>(0, 0).copy_from(a);
    aug.fixed_view_mut::<4, 1>(0, 4).copy_from(b);
    let phi = (aug * 1e-3).exp();
    let mut x = SVector::<f64, 5>::zeros();
    let mut out = vec![x.fixed_rows::<4>(0).into_owned()];
    for k in 0..n {
        x[4] = if k >= k_step { du } else { 0.0 };
        x = phi * x;
        out.push(x.fixed_rows::<4>(0).into_owned());
    }
    out
}

#[test]
fn frictionless_small_step_matches_the_4_state_linearisation() {
    // §5.4 (7): F_c = 0 with Δu = 5 mV matches the 4-state linearisation to 1e-4 relative
    // (worst error over the step response relative to the peak; the spec measures 0.008 %).
    let m = Model::new(Parameters {
        f_c: 0.0,
        ..Parameters::default()
    })
    .unwrap();
    let lin = linearise_at_x1(&m, 0.0).unwrap();
    let du = 5e-3;
    let exp = StepExperiment {
        x1_start: 0.0,
        u_after: lin.eq.u0 + du,
        t_step: 0.1,
        t_end: 1.0,
        dt: 1e-3,
    };
    let r = exp.run(&m, SolverOptions::default()).unwrap();
    let lr = linear_response(&lin.a, &lin.b, du, 1000, 100);
    let peak = lr.iter().map(|x| x[0].abs()).fold(0.0, f64::max);
    let worst = r
        .samples
        .iter()
        .zip(&lr)
        .map(|(s, x)| (s.y - lin.eq.y0 - x[0]).abs())
        .fold(0.0, f64::max);
    println!(
        "F_c = 0, 5 mV: worst |dy| error {worst:.3e} m of peak {peak:.3e} m ({:.2e})",
        worst / peak
    );
    assert!(worst / peak < 1e-4, "{}", worst / peak);
    // the DC gain closes the loop: y moves by G(0) L_s du
    assert_relative_eq!(
        r.samples.last().unwrap().y - lin.eq.y0,
        lin.dc_gain().unwrap() * m.parameters().l_s * du,
        max_relative = 2e-3
    );
}

fn max_diff(a: &Run, b: &Run) -> f64 {
    a.samples
        .iter()
        .zip(&b.samples)
        .map(|(x, y)| (x.y - y.y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn blend_tends_to_the_sharp_law() {
    // §5.4 (7): the difference between the smooth blend and the sharp-event law shrinks as
    // w decreases (boundary-crossing step trim(0) -> trim(0.25)). w stays above the
    // snap-through limit of 0.17 mm (§2.3).
    let sharp = Model::new(Parameters {
        w: 0.0,
        ..Parameters::default()
    })
    .unwrap();
    let u = trim(&model(), 0.25);
    let r0 = run(&sharp, 0.0, u);
    // the sharp run crosses y_b once, upwards, as a region event
    assert_eq!(r0.events.len(), 1, "{:?}", r0.events);
    assert_eq!(r0.events[0].kind, pwlctl_actuator::EventKind::RegionUp);
    let mut prev = f64::INFINITY;
    for w in [2e-3, 1e-3, 0.5e-3] {
        let mw = Model::new(Parameters {
            w,
            ..Parameters::default()
        })
        .unwrap();
        let d = max_diff(&run(&mw, 0.0, u), &r0);
        println!("w = {w}: max |y_w - y_sharp| = {d:.3e} m");
        assert!(d < prev, "w = {w}: {d} >= {prev}");
        prev = d;
    }
}

#[test]
fn scaling_invariance() {
    // §5.4 (8): changing m leaves a21·m of R2 unchanged (and a22·m, b2·m: every entry of the
    // v row is divided by m, §4.2).
    let base = Model::new(Parameters::default()).unwrap();
    let heavy = Model::new(Parameters {
        m: 90.0,
        ..Parameters::default()
    })
    .unwrap();
    let r = |m: &Model| {
        let ut = u_trim(m).unwrap();
        linearise(m, 0.04)
            .unwrap()
            .reduce(Reduction::Residualised, ut)
            .unwrap()
    };
    let (a, b) = (r(&base), r(&heavy));
    let r = |m: &Model| {
        let ut = u_trim(m).unwrap();
        linearise(m, m.parameters().y_off)
            .unwrap()
            .reduce(Reduction::Residualised, ut)
            .unwrap()
    };
    assert_relative_eq!(a.a21 * 30.0, b.a21 * 90.0, max_relative = 1e-9);
    assert_relative_eq!(a.a22 * 30.0, b.a22 * 90.0, max_relative = 1e-9);
    assert_relative_eq!(a.b2 * 30.0, b.b2 * 90.0, max_relative = 1e-9);
    // Changing L_s with y_off, y_b and w scaled along: a21 of R2 is unchanged exactly
    // (-(k + γ + y0 γ')/m with y0/w fixed), and b2 is unchanged *per metre*: §4.2 gives
    // b2 L_s = (A_p/m)(p_nom/u_max) η with η = K_q g_x/K_ce = 1 - (K_c + C_L)/K_ce, which the
    // reference puts at 0.99935 and which moves only through p0(y0). (The scaled b2 itself
    // goes as 1/L_s: §5.4 (8) must mean the physical gain.)
    let r0 = r(&base);
    for f in [0.5, 2.0] {
        let p = Parameters {
            l_s: 0.1 * f,
            y_off: 0.04 * f,
            w: 2e-3 * f,
            ..Parameters::default()
        };
        let ms = Model::new(p.clone()).unwrap();
        let ut = u_trim(&ms).unwrap();
        let rs = linearise(&ms, 0.04 * f)
            .unwrap()
            .reduce(Reduction::Residualised, ut)
            .unwrap();
        assert_relative_eq!(rs.a21, r0.a21, max_relative = 1e-9);
        let eta = rs.b2 * p.l_s * p.m * p.u_max / (ms.derived().a_p * p.p_nom);
        assert!(eta <= 1.0 && eta > 1.0 - 2e-3, "f = {f}: eta = {eta}");
    }
    // The scaled adapter: x1 = 0 at y_off, 0.1 at y_b (N15).
    let s = base.scaled(&State::new(0.05, 0.01, 0.0, 0.0));
    assert_relative_eq!(s[0], 0.1, max_relative = 1e-12);
    assert_relative_eq!(s[1], 0.1, max_relative = 1e-12);
}

#[test]
fn flow_mode_small_step_matches_its_linearisation_and_large_step_reaches_the_stop() {
    // Flow-control valve (§2.4, N11): near-integrating plant (pole -0.0053 1/s, §4.3). With
    // F_c = 0 a 1 mV step from the trim follows the 4-state linearisation; the comparison is
    // over 0.5 s, while the displacement is still small (a 5e-5 m ramp).
    let m = Model::new(Parameters {
        f_c: 0.0,
        ..Parameters::flow_default()
    })
    .unwrap();
    let lin = linearise_at_x1(&m, 0.0).unwrap();
    let du = 1e-3;
    let exp = StepExperiment {
        x1_start: 0.0,
        u_after: lin.eq.u0 + du,
        t_step: 0.1,
        t_end: 0.6,
        dt: 1e-3,
    };
    let r = exp.run(&m, SolverOptions::default()).unwrap();
    let lr = linear_response(&lin.a, &lin.b, du, 600, 100);
    let peak = lr.iter().map(|x| x[0].abs()).fold(0.0, f64::max);
    let worst = r
        .samples
        .iter()
        .zip(&lr)
        .map(|(s, x)| (s.y - lin.eq.y0 - x[0]).abs())
        .fold(0.0, f64::max);
    println!("flow mode, 1 mV: worst {worst:.3e} m of peak {peak:.3e} m");
    assert!(worst / peak < 1e-4, "{}", worst / peak);
    // +10 V opens fully, at about K_v φ(p_s - p)/A_p = 0.11 m/s, until the open stop
    let m = Model::new(Parameters::flow_default()).unwrap();
    let r = StepExperiment::spec(0.0, 10.0)
        .run(&m, SolverOptions::default())
        .unwrap();
    assert_eq!(r.status, pwlctl_actuator::Status::Ok);
    assert_eq!(r.events.len(), 1, "{:?}", r.events);
    assert_eq!(r.events[0].kind, pwlctl_actuator::EventKind::OpenImpact);
    assert_eq!(r.samples.last().unwrap().contact, 1);
}

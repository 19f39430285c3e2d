//! The integrator: against a very-small-step explicit reference, event handling at both stops
//! (directional, no re-trigger), statuses, bad input and the logged variant.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{model, trim};
use pwlctl_actuator::linear::equilibrium;
use pwlctl_actuator::{
    Contact, Discrete, EventKind, Integrator, Model, Parameters, Region, SolveError, SolverOptions,
    State, Status,
};

/// Independent reference: classical RK4 at a fixed tiny step, with the stop contact decided
/// from the state at every stage (`y < 0` or `y > L_s`, force by the max/min of N9) instead of
/// located events and modes. Stable here: outside stick the largest |λ| is about 4.1e3 (contact)
/// and h|λ| = 4e-3; in stick -5e5 1/s gives h|λ| = 0.5 < 2.78.
fn rk4_reference(m: &Model, z0: State, u: f64, t_end: f64, h: f64, every: usize) -> Vec<State> {
    let region = Region::One; // w > 0 in these tests: the region is not used
    let mode_of = |z: &State| {
        let contact = if z[0] < 0.0 {
            Contact::Closed
        } else if z[0] > m.parameters().l_s {
            Contact::Open
        } else {
            Contact::Free
        };
        Discrete { contact, region }
    };
    let f = |z: &State| m.rhs(z, u, mode_of(z));
    let n = (t_end / h).round() as usize;
    let mut z = z0;
    let mut out = vec![z];
    for k in 1..=n {
        let k1 = f(&z);
        let k2 = f(&(z + k1 * (0.5 * h)));
        let k3 = f(&(z + k2 * (0.5 * h)));
        let k4 = f(&(z + k3 * h));
        z += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        if k % every == 0 {
            out.push(z);
        }
    }
    out
}

#[test]
fn radau_matches_small_step_rk4() {
    // From the trim, a +0.2 V step (friction stick and break-away included) and the full-open
    // step with its stop impact, 0.8 s each at 1 ms samples.
    let m = model();
    let it = Integrator::new(m.clone(), SolverOptions::default()).unwrap();
    let eq = equilibrium(&m, 0.04).unwrap();
    for u in [trim(&m, 0.0) + 0.2, 10.0] {
        let reference = rk4_reference(&m, eq.state(), u, 0.8, 1e-6, 1000);
        let (mut z, mut d) = (eq.state(), eq.mode);
        let (mut ey, mut ep) = (0.0f64, 0.0f64);
        for (k, r) in reference.iter().enumerate().skip(1) {
            let out = it.integrate(&z, d, u, (k - 1) as f64 * 1e-3, 1e-3).unwrap();
            assert_eq!(out.status, Status::Ok);
            z = out.state;
            d = out.mode;
            ey = ey.max((z[0] - r[0]).abs());
            ep = ep.max((z[2] - r[2]).abs());
        }
        println!("u = {u}: max |dy| {ey:.3e} m, max |dp| {ep:.3e} Pa");
        // 100 atol: the two solutions' global errors over 800 restarts, plus RK4's O(h)
        // error at the contact kink of the reference.
        assert!(ey < 1e-7, "u = {u}: {ey}");
        assert!(ep < 100.0, "u = {u}: {ep}");
    }
}

#[test]
fn events_at_both_stops_are_located_and_directional() {
    let m = model();
    let it = Integrator::new(m.clone(), SolverOptions::default()).unwrap();
    let eq = equilibrium(&m, 0.04).unwrap();
    // one long interval: the impact is found inside it, located to 1e-10 m on the far side
    for (u, kind, contact, g) in [
        (10.0, EventKind::OpenImpact, Contact::Open, 0.1),
        (0.0, EventKind::CloseImpact, Contact::Closed, 0.0),
    ] {
        let out = it.integrate(&eq.state(), eq.mode, u, 0.0, 1.5).unwrap();
        assert_eq!(out.status, Status::Ok);
        assert_eq!(out.events.len(), 1, "{:?}", out.events);
        let e = out.events[0];
        assert_eq!(e.kind, kind);
        assert_eq!(e.mode.contact, contact);
        assert_eq!(out.mode.contact, contact);
        let gap = e.state[0] - g;
        let dir = if kind == EventKind::OpenImpact {
            1.0
        } else {
            -1.0
        };
        assert!(dir * gap > 0.0 && gap.abs() <= 1e-10, "{kind:?}: gap {gap}");
        // restarting exactly at the event state in the new mode does not re-trigger
        let again = it.integrate(&e.state, e.mode, u, e.t, 1e-3).unwrap();
        assert!(again.events.is_empty(), "{:?}", again.events);
    }
}

/// A contact-mechanics test bed: the hydraulics made negligible (β = 1e3 Pa, so the chamber
/// pressure hardly moves) and friction removed, so the piston bounces on the closed stop under
/// the net spring/pressure force; `zeta_c` sets the restitution.
fn bouncing(zeta_c: f64) -> (Model, State, Discrete) {
    let m = Model::new(Parameters {
        zeta_c,
        beta: 1e3,
        b_v: 0.0,
        f_c: 0.0,
        ..Parameters::default()
    })
    .unwrap();
    let z = State::new(1e-3, -0.1, 17.6e6, -1.0);
    let d = m.initial_mode(z[0]);
    (m, z, d)
}

#[test]
fn bouncing_contact_alternates_impact_and_separation() {
    // Each event is the opposite of the previous one, times increase, and every impact is
    // located just below y = 0 moving down, every separation just above moving up.
    let (m, z, d) = bouncing(0.02);
    let it = Integrator::new(m, SolverOptions::default()).unwrap();
    let out = it.integrate(&z, d, 0.0, 0.0, 0.5).unwrap();
    assert_eq!(out.status, Status::Ok);
    assert!(out.events.len() >= 5, "{:?}", out.events.len());
    let mut prev_t = 0.0;
    for (i, e) in out.events.iter().enumerate() {
        let want = if i % 2 == 0 {
            EventKind::CloseImpact
        } else {
            EventKind::CloseSeparation
        };
        assert_eq!(e.kind, want, "event {i}");
        assert!(e.t > prev_t);
        prev_t = e.t;
        match e.kind {
            EventKind::CloseImpact => {
                assert!(e.state[0] <= 0.0 && e.state[0] >= -1e-10 && e.state[1] < 0.0)
            }
            _ => assert!(e.state[0] > 0.0 && e.state[0] <= 1e-10 && e.state[1] > 0.0),
        }
    }
    // the sequence ends resting in contact: CLOSED after an impact
    assert_eq!(out.events.len() % 2, 1);
    assert_eq!(out.mode.contact, Contact::Closed);
}

#[test]
fn chattering_is_reported_not_panicked() {
    // Nearly elastic stop: 165 events in 3 s with the default limit of 200 per interval (a
    // penalty contact stops separating once the rebound no longer clears y = 0); with a limit
    // of 50 the same run is reported as Status::Chattering with the state reached.
    let (m, z, d) = bouncing(1e-4);
    let it = Integrator::new(m.clone(), SolverOptions::default()).unwrap();
    let out = it.integrate(&z, d, 0.0, 0.0, 3.0).unwrap();
    assert_eq!(out.status, Status::Ok);
    assert!(
        out.events.len() > 50 && out.events.len() <= 200,
        "{}",
        out.events.len()
    );
    let it = Integrator::new(
        m,
        SolverOptions {
            max_events: 50,
            ..SolverOptions::default()
        },
    )
    .unwrap();
    let out = it.integrate(&z, d, 0.0, 0.0, 3.0).unwrap();
    assert_eq!(out.status, Status::Chattering);
    assert_eq!(out.events.len(), 51);
    assert!(out.t < 3.0 && out.state.iter().all(|x| x.is_finite()));
}

#[test]
fn budget_and_underflow_are_statuses() {
    let m = model();
    let eq = equilibrium(&m, 0.04).unwrap();
    let small = SolverOptions {
        max_steps: 5,
        ..SolverOptions::default()
    };
    let it = Integrator::new(m.clone(), small).unwrap();
    let out = it.integrate(&eq.state(), eq.mode, 10.0, 0.0, 0.5).unwrap();
    assert_eq!(out.status, Status::BudgetExhausted);
    assert!(out.t > 0.0 && out.t < 0.5);
    // an unreachable accuracy with a large smallest step
    let tight = SolverOptions {
        rtol: 1e-15,
        atol: [1e-20; 4],
        h_min: 1e-6,
        ..SolverOptions::default()
    };
    let it = Integrator::new(m, tight).unwrap();
    let out = it.integrate(&eq.state(), eq.mode, 10.0, 0.0, 0.01).unwrap();
    assert_eq!(out.status, Status::StepSizeUnderflow);
}

#[test]
fn bad_input_is_an_error() {
    let m = model();
    let it = Integrator::new(m.clone(), SolverOptions::default()).unwrap();
    let eq = equilibrium(&m, 0.04).unwrap();
    let mut z = eq.state();
    z[2] = f64::NAN;
    assert!(matches!(
        it.integrate(&z, eq.mode, 5.0, 0.0, 1e-3),
        Err(SolveError::NonFiniteState { name: "p", .. })
    ));
    assert!(matches!(
        it.integrate(&eq.state(), eq.mode, f64::NAN, 0.0, 1e-3),
        Err(SolveError::NanCommand)
    ));
    assert!(matches!(
        it.integrate(&eq.state(), eq.mode, 5.0, 0.0, 0.0),
        Err(SolveError::BadInterval { .. })
    ));
    assert!(matches!(
        it.integrate(&eq.state(), eq.mode, 5.0, f64::INFINITY, 1e-3),
        Err(SolveError::BadInterval { .. })
    ));
    let bad = SolverOptions {
        rtol: -1.0,
        ..SolverOptions::default()
    };
    assert!(matches!(
        Integrator::new(m, bad),
        Err(SolveError::BadOption { name: "rtol", .. })
    ));
    // an infinite command saturates
    let out = it
        .integrate(&eq.state(), eq.mode, f64::INFINITY, 0.0, 1e-3)
        .unwrap();
    assert_eq!(out.status, Status::Ok);
}

#[test]
fn logged_interval_hits_the_grid_and_agrees_with_short_intervals() {
    // A 10 ms interval logged at 1 ms against ten 1 ms intervals: the same ODE solution
    // (u is held in both), different step sequences, so equal to the tolerances.
    let m = model();
    let it = Integrator::new(m.clone(), SolverOptions::default()).unwrap();
    let eq = equilibrium(&m, 0.04).unwrap();
    let u = 7.0;
    let (out, log) = it
        .integrate_logged(&eq.state(), eq.mode, u, 0.2, 0.01, 10)
        .unwrap();
    assert_eq!(out.status, Status::Ok);
    assert_eq!(log.len(), 10);
    let (mut z, mut d) = (eq.state(), eq.mode);
    for (i, pt) in log.iter().enumerate() {
        let t = 0.2 + 1e-3 * i as f64;
        assert!((pt.t - (t + 1e-3)).abs() < 1e-15);
        let o = it.integrate(&z, d, u, t, 1e-3).unwrap();
        z = o.state;
        d = o.mode;
        assert!(
            (pt.state[0] - z[0]).abs() < 1e-8,
            "{i}: {} vs {}",
            pt.state[0],
            z[0]
        );
        assert!(
            (pt.state[2] - z[2]).abs() < 50.0,
            "{i}: {} vs {}",
            pt.state[2],
            z[2]
        );
    }
    assert_eq!(log[9].state, out.state);
    assert!((out.t - 0.21).abs() < 1e-15);
}

#[test]
fn initial_mode_rule() {
    // §2.6: c = -1 if y0 <= 0, +1 if y0 >= L_s, else 0; ρ = 1 if y0 <= y_b.
    let m = model();
    let cases = [
        (-1e-4, Contact::Closed, Region::One),
        (0.0, Contact::Closed, Region::One),
        (0.03, Contact::Free, Region::One),
        (0.05, Contact::Free, Region::One),
        (0.0500001, Contact::Free, Region::Two),
        (0.1, Contact::Open, Region::Two),
    ];
    for (y, c, r) in cases {
        let d = m.initial_mode(y);
        assert_eq!((d.contact, d.region), (c, r), "y0 = {y}");
    }
}

#[test]
fn sharp_law_region_events_both_ways() {
    // w = 0: trim(0.25) -> trim(0) crosses y_b = 50 mm downwards once (RegionDown, ρ := 1),
    // the way back upwards once (RegionUp); the located states sit within 1e-10 m of y_b on
    // the far side, and a restart there does not re-trigger.
    let m = Model::new(Parameters {
        w: 0.0,
        ..Parameters::default()
    })
    .unwrap();
    let it = Integrator::new(m.clone(), SolverOptions::default()).unwrap();
    let yb = m.derived().y_b;
    let e25 = equilibrium(&m, 0.065).unwrap();
    assert_eq!(e25.mode.region, Region::Two);
    let u0 = equilibrium(&m, 0.04).unwrap().u0;
    let down = it.integrate(&e25.state(), e25.mode, u0, 0.0, 2.0).unwrap();
    assert_eq!(down.events.len(), 1, "{:?}", down.events);
    let e = down.events[0];
    assert_eq!(
        (e.kind, e.mode.region),
        (EventKind::RegionDown, Region::One)
    );
    assert!(e.state[0] < yb && yb - e.state[0] <= 1e-10);
    assert!(
        it.integrate(&e.state, e.mode, u0, e.t, 1e-3)
            .unwrap()
            .events
            .is_empty()
    );
    let up = it
        .integrate(&down.state, down.mode, e25.u0, 2.0, 2.0)
        .unwrap();
    assert_eq!(up.events.len(), 1, "{:?}", up.events);
    assert_eq!(
        (up.events[0].kind, up.mode.region),
        (EventKind::RegionUp, Region::Two)
    );
    assert!(up.events[0].state[0] > yb && up.events[0].state[0] - yb <= 1e-10);
}

#[test]
fn separation_from_both_stops() {
    // From rest on each stop, a command back to the mid-stroke trim lifts the piston off:
    // one separation event (rising through 0 from CLOSED, falling through L_s from OPEN),
    // FREE afterwards, and no impact.
    let m = model();
    let it = Integrator::new(m.clone(), SolverOptions::default()).unwrap();
    let eq = equilibrium(&m, 0.04).unwrap();
    for (u_stop, kind, edge) in [
        (0.0, EventKind::CloseSeparation, 0.0),
        (10.0, EventKind::OpenSeparation, 0.1),
    ] {
        let rest = it
            .integrate(&eq.state(), eq.mode, u_stop, 0.0, 2.0)
            .unwrap();
        assert_eq!(rest.events.len(), 1);
        let back = it
            .integrate(&rest.state, rest.mode, eq.u0, 2.0, 2.0)
            .unwrap();
        assert_eq!(back.status, Status::Ok);
        assert_eq!(back.events.len(), 1, "{:?}", back.events);
        let e = back.events[0];
        assert_eq!(e.kind, kind);
        assert_eq!(back.mode.contact, Contact::Free);
        assert!((e.state[0] - edge).abs() <= 1e-10);
        // far side: inside the stroke
        assert!(e.state[0] > 0.0 && e.state[0] < 0.1);
    }
}

#[test]
fn plant_wrapper_steps_like_the_integrator() {
    use pwlctl_actuator::Plant;
    let m = model();
    let (mut plant, u0) = Plant::at_rest(m.clone(), SolverOptions::default(), 0.0).unwrap();
    assert!((u0 - trim(&m, 0.0)).abs() < 1e-12);
    let it = Integrator::new(m.clone(), SolverOptions::default()).unwrap();
    let eq = equilibrium(&m, 0.04).unwrap();
    let (mut z, mut d) = (eq.state(), eq.mode);
    for _ in 0..50 {
        let t = plant.time();
        let out = plant.step(u0 + 0.5, 0.01).unwrap();
        // the same computation: bit-identical
        let o2 = it.integrate(&z, d, u0 + 0.5, t, 0.01).unwrap();
        z = o2.state;
        d = o2.mode;
        assert_eq!(out.state, o2.state);
        assert_eq!(plant.mode(), d);
    }
    assert!((plant.time() - 0.5).abs() < 1e-12);
    let [x1, _] = plant.scaled();
    assert!(x1 > 0.0);
    // bad input leaves it unchanged
    let before = *plant.state();
    assert!(plant.step(f64::NAN, 0.01).is_err());
    assert_eq!(*plant.state(), before);
    assert!(Plant::at_rest(m, SolverOptions::default(), 2.0).is_err());
}

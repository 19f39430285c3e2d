//! The open-loop experiments of §6.1 against the independent Python reference traces
//! (`tests/data/reference/`, see its README) and against the numbers the specification quotes.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{model, read_reference, run, spec_runs};
use pwlctl_actuator::{Contact, EventKind, Status};

/// The brief's acceptance tolerances against the reference traces, at every sample.
const Y_TOL: f64 = 0.02e-3; // m
const P_TOL: f64 = 20e3; // Pa

#[test]
fn open_loop_runs_match_python_reference_traces() {
    let m = model();
    for (name, x1, u) in spec_runs(&m) {
        let r = run(&m, x1, u);
        assert_eq!(r.status, Status::Ok, "{name}");
        let reference = read_reference(name);
        assert_eq!(r.samples.len(), reference.len(), "{name}: sample count");
        let (mut ey, mut ep) = (0.0f64, 0.0f64);
        for (s, q) in r.samples.iter().zip(&reference) {
            assert!(
                (s.t - q.t).abs() < 1e-9,
                "{name}: time grid {} vs {}",
                s.t,
                q.t
            );
            assert!(
                (s.u - q.u).abs() < 1e-9,
                "{name}: command at t = {}: {} vs {}",
                s.t,
                s.u,
                q.u
            );
            ey = ey.max((s.y - q.y).abs());
            ep = ep.max((s.p - q.p).abs());
            assert!(
                (s.y - q.y).abs() <= Y_TOL,
                "{name}: y at t = {}: {} vs {}",
                s.t,
                s.y,
                q.y
            );
            assert!(
                (s.p - q.p).abs() <= P_TOL,
                "{name}: p at t = {}: {} vs {}",
                s.t,
                s.p,
                q.p
            );
            assert_eq!(s.contact, q.contact, "{name}: contact mode at t = {}", s.t);
        }
        println!("{name}: max |dy| = {ey:.3e} m, max |dp| = {ep:.3e} Pa");
    }
}

#[test]
fn open_loop_runs_reproduce_spec_quotes() {
    let m = model();
    let d = *m.derived();
    let par = m.parameters().clone();
    let runs: Vec<_> = spec_runs(&m)
        .into_iter()
        .map(|(n, x1, u)| (n, run(&m, x1, u), u))
        .collect();
    let get = |n: &str| &runs.iter().find(|r| r.0 == n).unwrap().1;
    // §6.1 small steps: a change of about 1.2 mm (the specification says "±1.2–1.3 mm";
    // the reference gets 1.17–1.20), spool peaking "at about 6 %", p settling to p_ref
    // "within a few kPa", no events.
    for n in [
        "openloop-r1-small",
        "openloop-r1-small-neg",
        "openloop-r2-small",
        "openloop-r2-small-neg",
    ] {
        let r = get(n);
        let (a, b) = (r.samples[0], *r.samples.last().unwrap());
        let dy = (b.y - a.y).abs();
        assert!((1.1e-3..=1.3e-3).contains(&dy), "{n}: |dy| = {dy}");
        let xv_max = r.samples.iter().map(|s| s.xv.abs()).fold(0.0, f64::max);
        assert!((0.04..=0.08).contains(&xv_max), "{n}: spool peak {xv_max}");
        let p_ref = d.p_t + par.p_nom * b.u / par.u_max;
        assert!(
            (b.p - p_ref).abs() < 5e3,
            "{n}: p - p_ref = {}",
            b.p - p_ref
        );
        assert!(r.events.is_empty(), "{n}: events {:?}", r.events);
    }
    // Large step to u_trim(0.25): crosses the boundary and settles inside the friction band
    // of the 65 mm target, below it: 65 mm - F_c/(k + γ2) = 65 - 3.36 mm.
    let r = get("openloop-cross-boundary");
    let y_end = r.samples.last().unwrap().y;
    assert!(
        y_end > 0.065 - par.f_c / (par.k + par.gamma2) && y_end < 0.065,
        "{y_end}"
    );
    assert!(y_end > d.y_b);
    // Fail-safe u = 0: seats at t ≈ 0.88 s (one CLOSED impact, no separation), ends CLOSED
    // with p towards p_T.
    let r = get("openloop-failsafe-close");
    assert_eq!(r.events.len(), 1, "{:?}", r.events);
    assert_eq!(r.events[0].kind, EventKind::CloseImpact);
    assert!(
        (r.events[0].t - 0.88).abs() < 0.01,
        "seat at {}",
        r.events[0].t
    );
    let last = r.samples.last().unwrap();
    assert_eq!(last.contact, Contact::Closed.code());
    assert!(
        last.p - d.p_t < 0.05e6 && last.p > d.p_t,
        "p end {}",
        last.p
    );
    // Full open u = 10 V: hits the open stop at t ≈ 0.66 s, peak pressure 28.3 MPa (§5.4 (4)
    // quotes 28.34 MPa), then p → p_T + p_nom = 25.30 MPa.
    let r = get("openloop-full-open");
    assert_eq!(r.events.len(), 1, "{:?}", r.events);
    assert_eq!(r.events[0].kind, EventKind::OpenImpact);
    assert!(
        (r.events[0].t - 0.66).abs() < 0.01,
        "impact at {}",
        r.events[0].t
    );
    let p_max = r.samples.iter().map(|s| s.p).fold(0.0, f64::max);
    assert!((p_max - 28.34e6).abs() < 0.01e6, "p_max {p_max}");
    let last = r.samples.last().unwrap();
    assert_eq!(last.contact, Contact::Open.code());
    assert!(
        (last.p - (d.p_t + par.p_nom)).abs() < 10e3,
        "p end {}",
        last.p
    );
    assert!((d.p_t + par.p_nom - 25.30e6).abs() < 0.005e6);
}

#[test]
fn event_times_match_python_reference() {
    // summary.json of the reference: seat at 0.8834913679782626 s, open stop at
    // 0.6618227082473614 s. Both codes locate the root of their own solution; the difference
    // is the solvers' global error divided by the impact speed (~1e-9 m / 0.06 m/s).
    let m = model();
    for (name, want) in [
        ("openloop-failsafe-close", 0.883_491_367_978_262_6),
        ("openloop-full-open", 0.661_822_708_247_361_4),
    ] {
        let (_, x1, u) = spec_runs(&m).into_iter().find(|r| r.0 == name).unwrap();
        let r = run(&m, x1, u);
        assert!(
            (r.events[0].t - want).abs() < 1e-6,
            "{name}: {} vs {want}",
            r.events[0].t
        );
    }
}

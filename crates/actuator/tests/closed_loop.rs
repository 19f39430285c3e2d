//! End-to-end co-simulation with a sampled controller: the §6.3 PI on position over the
//! paper's Case 1, 40 s at dt = 10 ms (4000 restarts), against the Python reference traces.
//! The reference model x_m(t_k) is read from the trace itself (column `xm1`), so this checks
//! the plant, the ZOH restarts and the events, not a reimplementation of eq. (47).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use pwlctl_actuator::linear::equilibrium;
use pwlctl_actuator::{Adapter, EventKind, Integrator, Model, Parameters, SolverOptions, Status};

/// The brief's acceptance tolerances against the reference traces, at every sample.
const Y_TOL: f64 = 0.02e-3; // m
const P_TOL: f64 = 20e3; // Pa

struct Row {
    t: f64,
    u: f64,
    y: f64,
    p: f64,
    xm1: f64,
}

fn read(name: &str) -> Vec<Row> {
    let path = format!(
        "{}/tests/data/reference/{name}.csv",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,u_volts,y,v,p,xv,contact_mode,x1,x2,xm1,xm2,u_c"
    );
    lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            Row {
                t: f[0],
                u: f[1],
                y: f[2],
                p: f[4],
                xm1: f[9],
            }
        })
        .collect()
}

/// §6.3: `u = u_trim + 6 e1 + 40 ∫e1`, `e1 = x_m1 - x1`, conditional integration (the
/// integral is frozen while u is saturated and e1 pushes further out), u held over each 10 ms.
fn run_case1(w: f64, name: &str) -> (f64, f64, Vec<pwlctl_actuator::Event>, f64) {
    let m = Model::new(Parameters {
        w,
        ..Parameters::default()
    })
    .unwrap();
    let adapter = Adapter::new(&m).unwrap();
    let it = Integrator::new(m.clone(), SolverOptions::default()).unwrap();
    let eq = equilibrium(&m, m.parameters().y_off).unwrap();
    let reference = read(name);
    let dt = 0.01;
    let (mut z, mut d) = (eq.state(), eq.mode);
    let mut integ = 0.0;
    let (mut ey, mut ep) = (0.0f64, 0.0f64);
    let mut events = Vec::new();
    let mut se = 0.0;
    for (k, r) in reference.iter().enumerate() {
        let t = k as f64 * dt;
        assert!((t - r.t).abs() < 1e-9);
        let [x1, _] = adapter.scaled(&z);
        let e1 = r.xm1 - x1;
        se += e1 * e1;
        let u = adapter.volts(6.0 * e1 + 40.0 * integ);
        // the trace logs the saturated command
        assert!(
            (m.saturate(u) - r.u).abs() < 1e-3,
            "t = {t}: u {u} vs {}",
            r.u
        );
        ey = ey.max((z[0] - r.y).abs());
        ep = ep.max((z[2] - r.p).abs());
        assert!(
            (z[0] - r.y).abs() <= Y_TOL,
            "{name}: y at t = {t}: {} vs {}",
            z[0],
            r.y
        );
        assert!(
            (z[2] - r.p).abs() <= P_TOL,
            "{name}: p at t = {t}: {} vs {}",
            z[2],
            r.p
        );
        if k + 1 == reference.len() {
            break;
        }
        let par = m.parameters();
        if !((u > par.u_max && e1 > 0.0) || (u < par.u_min && e1 < 0.0)) {
            integ += dt * e1;
        }
        let out = it.integrate(&z, d, u, t, dt).unwrap();
        assert_eq!(out.status, Status::Ok);
        events.extend(out.events);
        z = out.state;
        d = out.mode;
    }
    (ey, ep, events, se / reference.len() as f64)
}

#[test]
fn case1_pi_matches_python_reference() {
    let (ey, ep, events, mse) = run_case1(2e-3, "case1-pi");
    println!("case1-pi: max |dy| = {ey:.3e} m, max |dp| = {ep:.3e} Pa, MSE x1 {mse:.5e}");
    // §5.4 (7): MSE x1 over the 4001 samples 3.3981e-4 (quoted to 5 digits: ±1.5e-4 relative)
    assert!((mse - 3.3981e-4).abs() <= 1.5e-4 * 3.3981e-4, "{mse}");
    // §6.3: no stop contact
    assert!(events.is_empty(), "{events:?}");
}

#[test]
fn case1_pi_sharp_law_matches_python_reference() {
    // §6.3 sharp law (w = 0): two boundary events, up then down.
    let (ey, ep, events, mse) = run_case1(0.0, "case1-pi-sharp");
    println!("case1-pi-sharp: max |dy| = {ey:.3e} m, max |dp| = {ep:.3e} Pa, MSE x1 {mse:.5e}");
    // §5.4 (7) and §6.3: 3.3991e-4 (5 digits)
    assert!((mse - 3.3991e-4).abs() <= 1.5e-4 * 3.3991e-4, "{mse}");
    let kinds: Vec<EventKind> = events.iter().map(|e| e.kind).collect();
    assert_eq!(kinds, vec![EventKind::RegionUp, EventKind::RegionDown]);
}

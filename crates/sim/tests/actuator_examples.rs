//! The `examples/actuator/` scenarios on the nonlinear subsea actuator against the independent
//! Python reference (`tools/reference/actuator_ref.py`, traces committed in
//! `tests/data/reference/actuator/`, see its README): every sample of `y`, `p`, the contact
//! mode and the applied command, the located contact events, Case 1's MSE; and the scenario
//! keys of `plant.kind = "subsea_actuator"` (the joint-RK4 refusal, bad input).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use approx::assert_relative_eq;
use pwlctl_sim::plant::PlantModel;
use pwlctl_sim::runner;
use pwlctl_sim::scenario::Scenario;
use pwlctl_sim::solver::{RunResult, RunStatus};

/// Acceptance of the issue: position within 0.02 mm at every sample.
const Y_TOL: f64 = 0.02e-3;
/// Acceptance of the issue: pressure within 20 kPa at every sample.
const P_TOL: f64 = 20e3;
/// The applied command: the same law on states that agree to far below Y_TOL; the reference
/// prints Python's `repr`, ours the shortest round trip, so only rounding and the plant's own
/// difference (through the PI) separate them.
const U_TOL: f64 = 1e-6;
/// Event times: both integrators locate the stop to 1e-12 s on their own solutions, which
/// agree to about 1e-9 m; 1e-6 s is what the actuator crate's own tests accept.
const EVENT_T_TOL: f64 = 1e-6;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn reference(name: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let p = root().join(format!(
        "crates/sim/tests/data/reference/actuator/{name}.csv"
    ));
    let mut rdr = csv::Reader::from_path(&p).unwrap();
    let head: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    let rows = rdr
        .records()
        .map(|r| r.unwrap().iter().map(|s| s.parse().unwrap()).collect())
        .collect();
    (head, rows)
}

fn col(head: &[String], rows: &[Vec<f64>], name: &str) -> Vec<f64> {
    let j = head.iter().position(|h| h == name).unwrap();
    rows.iter().map(|r| r[j]).collect()
}

fn run(name: &str) -> (Scenario, RunResult) {
    let sc = Scenario::load(&root().join(format!("examples/actuator/{name}.toml"))).unwrap();
    sc.check().unwrap();
    let r = runner::run(&sc, sc.controller.kind).unwrap();
    (sc, r)
}

fn reference_events(name: &str) -> Vec<(f64, String)> {
    let p = root().join("crates/sim/tests/data/reference/actuator/summary.json");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    v["runs"][name]["events"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|e| (e[0].as_f64().unwrap(), e[1].as_str().unwrap().to_string()))
                .collect()
        })
        .unwrap_or_default()
}

/// Compares a run with its reference trace sample by sample; returns the worst `y` and `p`
/// differences.
fn compare(name: &str) -> (f64, f64) {
    let (_, r) = run(name);
    assert_eq!(r.status, RunStatus::Completed, "{name}");
    let (head, rows) = reference(name);
    assert_eq!(r.trace.len(), rows.len(), "{name}: samples");
    let t_ref = col(&head, &rows, "t");
    for (k, (a, b)) in r.trace.t().iter().zip(&t_ref).enumerate() {
        assert!((a - b).abs() < 1e-9, "{name}: t at row {k}: {a} vs {b}");
    }
    let mut worst = [0.0f64; 2];
    for (j, (ours, tol)) in [("y", Y_TOL), ("p", P_TOL)].iter().enumerate() {
        let a = r.trace.plant_signal(ours).unwrap();
        let b = col(&head, &rows, ours);
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            let d = (x - y).abs();
            worst[j] = worst[j].max(d);
            assert!(d <= *tol, "{name}: {ours} at t = {}: {x} vs {y}", t_ref[k]);
        }
    }
    let ca = r.trace.plant_signal("contact_mode").unwrap();
    let cb = col(&head, &rows, "contact_mode");
    for (k, (x, y)) in ca.iter().zip(&cb).enumerate() {
        assert!(
            (x - y).abs() < 0.5,
            "{name}: contact mode at t = {}",
            t_ref[k]
        );
    }
    let ua = r.trace.plant_signal("u_volts").unwrap();
    let ub = col(&head, &rows, "u_volts");
    for (k, (x, y)) in ua.iter().zip(&ub).enumerate() {
        assert!(
            (x - y).abs() <= U_TOL,
            "{name}: u_volts at t = {}: {x} vs {y}",
            t_ref[k]
        );
    }
    // Contact events: as many as the reference's, at its times (names differ: seat / open_stop
    // there, close_impact / open_impact here).
    let ev_ref = reference_events(name);
    let ev: Vec<_> = r
        .events
        .iter()
        .filter(|e| !e.kind.starts_with("region"))
        .collect();
    assert_eq!(ev.len(), ev_ref.len(), "{name}: events {:?}", r.events);
    for (e, (t, kind)) in ev.iter().zip(&ev_ref) {
        assert!((e.t - t).abs() < EVENT_T_TOL, "{name}: event {e:?} vs {t}");
        let expect = match kind.as_str() {
            "seat" => "close_impact",
            "open_stop" => "open_impact",
            other => other,
        };
        assert_eq!(e.kind, expect, "{name}");
    }
    (worst[0], worst[1])
}

#[test]
fn openloop_small_steps_match_the_reference() {
    for name in [
        "openloop-r1-small",
        "openloop-r1-small-neg",
        "openloop-r2-small",
        "openloop-r2-small-neg",
    ] {
        let (dy, dp) = compare(name);
        eprintln!("{name}: worst |dy| = {dy:.3e} m, |dp| = {dp:.3e} Pa");
    }
}

#[test]
fn openloop_large_steps_match_the_reference_with_their_contacts() {
    for name in [
        "openloop-cross-boundary",
        "openloop-failsafe-close",
        "openloop-full-open",
    ] {
        let (dy, dp) = compare(name);
        eprintln!("{name}: worst |dy| = {dy:.3e} m, |dp| = {dp:.3e} Pa");
    }
}

#[test]
fn a_run_that_hits_a_stop_reports_its_contact_events() {
    // §6.1: the fail-safe closure seats at t ~ 0.88 s; the full open hits the open stop at
    // t ~ 0.66 s. Both are reported in the run's events (and so in summary.json).
    let (_, r) = run("openloop-failsafe-close");
    assert!(
        r.events
            .iter()
            .any(|e| e.kind == "close_impact" && (0.85..0.92).contains(&e.t)),
        "{:?}",
        r.events
    );
    let c = r.trace.plant_signal("contact_mode").unwrap();
    assert_relative_eq!(*c.last().unwrap(), -1.0);
    let (_, r) = run("openloop-full-open");
    assert!(
        r.events
            .iter()
            .any(|e| e.kind == "open_impact" && (0.63..0.69).contains(&e.t)),
        "{:?}",
        r.events
    );
}

/// MSE of `x1` and `x2` over the whole trace.
fn mse(r: &RunResult) -> [f64; 2] {
    let m = pwlctl_sim::metrics::metrics(&r.trace, &pwlctl_sim::metrics::Window::all()).unwrap();
    [m.mse[0], m.mse[1]]
}

#[test]
fn case1_pi_matches_the_reference_and_its_mse() {
    for (name, events) in [("case1-pi", 0usize), ("case1-pi-sharp", 2)] {
        let (dy, dp) = compare(name);
        eprintln!("{name}: worst |dy| = {dy:.3e} m, |dp| = {dp:.3e} Pa");
        let (_, r) = run(name);
        let [m1, m2] = mse(&r);
        // §6.3: MSE x1 = 3.40e-4, x2 = 2.30e-3; the acceptance is 1 %.
        assert_relative_eq!(m1, 3.40e-4, max_relative = 0.01);
        assert_relative_eq!(m2, 2.30e-3, max_relative = 0.01);
        // The reference's own values (summary.json: 3.39814e-4 / 3.39898e-4), tighter.
        let (head, rows) = reference(name);
        let xr = col(&head, &rows, "x1");
        let xm = col(&head, &rows, "xm1");
        let m_ref = xr
            .iter()
            .zip(&xm)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            / xr.len() as f64;
        assert_relative_eq!(m1, m_ref, max_relative = 1e-4);
        // The sharp law's two boundary crossings are located events; no stop contact.
        assert_eq!(r.events.len(), events, "{name}: {:?}", r.events);
        assert!(r.events.iter().all(|e| e.kind.starts_with("region")));
    }
}

fn text(name: &str) -> String {
    std::fs::read_to_string(root().join(format!("examples/actuator/{name}.toml"))).unwrap()
}

fn err(src: &str) -> pwlctl_sim::scenario::ScenarioError {
    let sc = Scenario::from_text(src, "t.toml", None);
    match sc {
        Err(e) => e,
        Ok(sc) => match sc.check() {
            Err(e) => e,
            Ok(()) => runner::run(&sc, sc.controller.kind).unwrap_err(),
        },
    }
}

#[test]
fn joint_rk4_is_refused_naming_the_fastest_eigenvalue() {
    for solver in ["joint_rk4", "adaptive"] {
        let src = text("case1-pi")
            .replace("solver = \"sampled\"", &format!("solver = \"{solver}\""))
            .replace("method = \"rk4_euler_pid\"\n", "");
        let sc = Scenario::from_text(&src, "t.toml", None).unwrap();
        let e = runner::run(&sc, sc.controller.kind).unwrap_err();
        assert_eq!(e.key, "simulation.solver");
        // -36.2 +- 1421.7j 1/s at the trim (§4.3).
        assert!(e.reason.contains("-36.16"), "{}", e.reason);
        assert!(e.reason.contains("1421.7"), "{}", e.reason);
        assert_eq!(sc.check().unwrap_err().key, "simulation.solver");
    }
}

#[test]
fn actuator_scenario_keys_are_checked() {
    let base = text("case1-pi");
    let cases: [(String, &str); 9] = [
        (
            base.replace(
                "[plant.initial]",
                "[plant.parameters]\nbogus = 1.0\n\n[plant.initial]",
            ),
            "plant.parameters.bogus",
        ),
        (
            base.replace(
                "[plant.initial]",
                "[plant.parameters]\nbeta = -1.0\n\n[plant.initial]",
            ),
            "plant.parameters.beta",
        ),
        (
            base.replace(
                "[plant.initial]",
                "[plant.parameters]\nm = \"heavy\"\n\n[plant.initial]",
            ),
            "plant.parameters.m",
        ),
        (
            base.replace("x1 = 0.0\n", "x1 = 0.0\nstate = [0.04, 0.0, 2e7, 0.0]\n"),
            "plant.initial",
        ),
        (base.replace("x1 = 0.0\n", "x1 = nan\n"), "plant.initial.x1"),
        (
            base.replace("t_end = 40.0", "t_end = 40.0\nx0 = [0.0, 0.0]"),
            "simulation.x0",
        ),
        (
            base.replace(
                "[plant.initial]",
                "[plant.solver]\nrtol = 0.0\n\n[plant.initial]",
            ),
            "plant.solver.rtol",
        ),
        (
            base.replace("kind = \"pid\"", "kind = \"mrac\""),
            "simulation.method",
        ),
        (
            base.replace("kind = \"pid\"", "kind = \"mrac\"")
                .replace("method = \"rk4_euler_pid\"", "method = \"rk4\""),
            "controller.mrac",
        ),
    ];
    for (src, key) in cases {
        let e = err(&src);
        assert_eq!(e.key, key, "{e}");
    }
}

#[test]
fn a_given_start_state_and_the_settings_resolve() {
    let sc = Scenario::from_text(&text("openloop-full-open"), "t.toml", None).unwrap();
    let PlantModel::Actuator(a) = &sc.plant else {
        panic!("not the actuator");
    };
    // u_trim = u0(y_off) = 5.6577 V (§2.7, N16).
    assert_relative_eq!(a.adapter.u_trim, 5.6577, max_relative = 1e-4);
    assert_relative_eq!(a.u_rest.unwrap(), a.adapter.u_trim, max_relative = 1e-12);
    // A start from a physical state: at rest at the trim state is a rest for the plant too.
    let src = text("openloop-r1-small")
        .replace("x1 = 0.0\n", "state = [0.05, 0.0, 2.0e7, 0.0]\n")
        .replace("base = \"rest\"", "base = \"zero\"");
    let sc = Scenario::from_text(&src, "t.toml", None).unwrap();
    let r = runner::run(&sc, sc.controller.kind).unwrap();
    let y = r.trace.plant_signal("y").unwrap();
    assert_relative_eq!(y[0], 0.05);
    // `rest` needs a rest start.
    let src = src.replace("base = \"zero\"", "base = \"rest\"");
    assert_eq!(err(&src).key, "controller.open_loop.base");
}

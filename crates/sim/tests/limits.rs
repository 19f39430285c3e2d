//! Command limits through the scenario front end (issue 14, item 4): the keys of
//! `[controller.mrac]` and `[controller.switch]` are validated with errors naming the key, and
//! `examples/faults/eq43-case2-limited.toml` keeps every command of the MRAC and switch
//! controllers inside its limits and rate limit, where the preset's MRAC does not.
//! `cargo test -p pwlctl-sim --test limits -- --nocapture` prints the numbers quoted in
//! docs/faults.md.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use pwlctl_sim::runner;
use pwlctl_sim::scenario::{ControllerKind, Scenario};
use pwlctl_sim::solver::RunStatus;
use toml::Value;

/// The example's limits (its `u_min = -U_LIM`, `u_max = U_LIM`, `rate_limit = RATE`).
const U_LIM: f64 = 150.0;
const RATE: f64 = 500.0;
const DT: f64 = 0.01;
/// The window's ends are computed in f64 from the previous command: a few rounding units.
const TOL: f64 = 1e-9;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

fn text(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap()
}

const LIMITED: &str = "examples/faults/eq43-case2-limited.toml";
const PRESET: &str = "examples/paper/eq43-case2.toml";

fn scenario(doc: &Value) -> Result<Scenario, String> {
    let text = toml::to_string(doc).unwrap();
    Scenario::from_text(&text, "t.toml", None)
        .and_then(|s| s.check().map(|()| s))
        .map_err(|e| e.to_string())
}

/// The example with `path` (a dotted path into an existing table) set to `v`.
fn with(path: &str, v: Value) -> Value {
    let mut doc: Value = toml::from_str(&text(LIMITED)).unwrap();
    let (table, key) = path.rsplit_once('.').unwrap();
    let mut t = doc.as_table_mut().unwrap();
    for part in table.split('.') {
        t = t.get_mut(part).unwrap().as_table_mut().unwrap();
    }
    t.insert(key.to_owned(), v);
    doc
}

#[test]
fn bad_limits_name_their_key() {
    let f = Value::Float;
    let cases: [(&str, Value, &str); 9] = [
        (
            "controller.mrac.u_min",
            f(200.0),
            "lower bound above upper bound",
        ),
        ("controller.mrac.u_max", f(f64::NAN), "not finite"),
        ("controller.mrac.rate_limit", f(0.0), "must be > 0"),
        ("controller.mrac.rate_limit", f(f64::NAN), ""),
        (
            "controller.mrac.protect_adaptation",
            Value::String("yes".into()),
            "",
        ),
        (
            "controller.switch.u_min",
            f(200.0),
            "lower bound above upper bound",
        ),
        ("controller.switch.u_max", f(f64::NAN), "not finite"),
        ("controller.switch.rate_limit", f(-1.0), "must be > 0"),
        (
            "controller.switch.protect_adaptation",
            Value::Integer(1),
            "boolean",
        ),
    ];
    for (path, v, reason) in cases {
        let msg = scenario(&with(path, v.clone())).expect_err(path);
        assert!(msg.contains(path), "{path} = {v}: {msg}");
        assert!(msg.contains(reason), "{path} = {v}: {msg}");
        assert!(!msg.contains('\n'), "{msg}");
    }
    // The example itself is valid.
    scenario(&toml::from_str(&text(LIMITED)).unwrap()).unwrap();
}

/// Status, largest `|u|`, largest `|u_k - u_{k-1}|`, whole-run MSE of `x1 - x_m1`, and the
/// largest `|K|` of the plant's region over the run.
fn numbers(sc: &Scenario, kind: ControllerKind) -> (RunStatus, f64, f64, f64, f64) {
    let r = runner::run(sc, kind).unwrap();
    let u = r.trace.u();
    let umax = u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let dumax = u.windows(2).fold(0.0f64, |m, w| m.max((w[1] - w[0]).abs()));
    let (x, xm) = (r.trace.x(0), r.trace.xm(0));
    let mse = x.iter().zip(&xm).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / x.len() as f64;
    let kmax = (0..r.trace.len())
        .filter_map(|k| r.trace.get(k).params.map(|(_, kk)| kk.abs()))
        .fold(0.0f64, f64::max);
    (r.status, umax, dumax, mse, kmax)
}

#[test]
fn the_limited_example_keeps_every_command_inside_its_limits() {
    let limited = Scenario::load(&root().join(LIMITED)).unwrap();
    let preset = Scenario::load(&root().join(PRESET)).unwrap();
    let unprotected = {
        let mut doc = with("controller.mrac.protect_adaptation", Value::Boolean(false));
        let t = doc["controller"]["switch"].as_table_mut().unwrap();
        t.insert("protect_adaptation".into(), Value::Boolean(false));
        scenario(&doc).unwrap()
    };
    for kind in [ControllerKind::Mrac, ControllerKind::Switch] {
        let (st0, umax0, du0, mse0, k0) = numbers(&preset, kind);
        let (st, umax, du, mse, k) = numbers(&limited, kind);
        let (stu, umaxu, duu, mseu, ku) = numbers(&unprotected, kind);
        println!(
            "{}: preset {st0:?} max|u| {umax0:.2} max|du| {du0:.3} MSE {mse0:.4e} max|K| {k0:.3}",
            kind.as_str()
        );
        println!(
            "{}: limited {st:?} max|u| {umax:.2} max|du| {du:.3} MSE {mse:.4e} max|K| {k:.3}",
            kind.as_str()
        );
        println!(
            "{}: unprotected {stu:?} max|u| {umaxu:.2} max|du| {duu:.3} MSE {mseu:.4e} max|K| {ku:.3}",
            kind.as_str()
        );
        assert_eq!(st, RunStatus::Completed);
        assert!(umax <= U_LIM + TOL, "{}: max |u| = {umax}", kind.as_str());
        assert!(du <= RATE * DT + TOL, "{}: max |du| = {du}", kind.as_str());
        assert!(umaxu <= U_LIM + TOL && duu <= RATE * DT + TOL);
    }
    // Without limits the preset's MRAC goes well beyond them (the issue's |u| = 206).
    let (_, umax0, _, _, _) = numbers(&preset, ControllerKind::Mrac);
    assert!(umax0 > U_LIM * 1.2, "preset MRAC max |u| = {umax0}");
}

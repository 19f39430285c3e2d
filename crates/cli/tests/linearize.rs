//! `pwlctl linearize` and the subsea actuator through the real binary: the §4.3 numbers of the
//! actuator's specification within 0.5 %, the written PWL scenario, the refusals, the contact
//! events in `summary.json`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;
use std::process::{Command, Output};

use serde_json::Value;

/// The acceptance for the §4.3 numbers.
const REL: f64 = 5e-3;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn pwlctl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pwlctl"))
        .args(args)
        .current_dir(root())
        .output()
        .unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pwlctl-lin-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn close(got: f64, want: f64, what: &str) {
    assert!(
        ((got - want) / want).abs() <= REL,
        "{what}: {got} against the specification's {want}"
    );
}

fn num(v: &Value, path: &[&str]) -> f64 {
    let mut x = v;
    for p in path {
        x = match p.parse::<usize>() {
            Ok(i) => &x[i],
            Err(_) => &x[*p],
        };
    }
    x.as_f64()
        .unwrap_or_else(|| panic!("{path:?} is not a number: {x}"))
}

#[test]
fn linearize_prints_the_section_4_3_numbers() {
    let o = pwlctl(&["linearize", "examples/actuator/case1-pi.toml", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    // §4.3 table, rows R2 and D2 per region (region 1 at x1 = 0, region 2 at x1 = 0.25).
    let table = [
        ("r2", 0, -14972.0, -1905.8, 3197.9, None),
        ("r2", 1, -14797.0, -1878.9, 3198.1, Some(78.4)),
        ("d2", 0, -768.07, -98.487, 164.05, None),
        ("d2", 1, -768.90, -98.469, 166.19, Some(4.08)),
    ];
    for (m, i, a21, a22, b2, c2) in table {
        let i = &i.to_string();
        let w = |k: &str| format!("{m} region {i} {k}");
        close(num(&v, &["points", i, m, "a21"]), a21, &w("a21"));
        close(num(&v, &["points", i, m, "a22"]), a22, &w("a22"));
        close(num(&v, &["points", i, m, "b2"]), b2, &w("b2"));
        match c2 {
            Some(c) => close(num(&v, &["points", i, m, "c2"]), c, &w("c2")),
            // 0 by construction at the trim (§4.1 step 4): no relative test of a zero.
            None => assert!(num(&v, &["points", i, m, "c2"]).abs() < 1e-9, "{}", w("c2")),
        }
    }
    // D2 poles: -8.54, -89.95 (region 1), -8.55, -89.92 (region 2), in the order printed.
    close(
        num(&v, &["points", "0", "d2", "poles", "0", "0"]),
        -89.95,
        "d2 pole",
    );
    close(
        num(&v, &["points", "0", "d2", "poles", "1", "0"]),
        -8.54,
        "d2 pole",
    );
    close(
        num(&v, &["points", "1", "d2", "poles", "1", "0"]),
        -8.55,
        "d2 pole",
    );
    // DC gains of x1 per volt: 0.2136 and 0.2161.
    close(num(&v, &["points", "0", "dc_gain"]), 0.2136, "dc gain 1");
    close(num(&v, &["points", "1", "dc_gain"]), 0.2161, "dc gain 2");
    close(
        num(&v, &["points", "0", "d2", "dc_gain"]),
        0.2136,
        "d2 dc 1",
    );
    close(
        num(&v, &["points", "1", "d2", "dc_gain"]),
        0.2161,
        "d2 dc 2",
    );
    // Eigenvalues at x1 = 0: -8.54, -89.9, -36.2 +- 1421.7j (sorted by modulus).
    close(
        num(&v, &["points", "0", "eigenvalues", "0", "0"]),
        -8.54,
        "eig",
    );
    close(
        num(&v, &["points", "0", "eigenvalues", "1", "0"]),
        -89.9,
        "eig",
    );
    close(
        num(&v, &["points", "0", "eigenvalues", "2", "0"]),
        -36.2,
        "eig",
    );
    close(
        num(&v, &["points", "0", "eigenvalues", "2", "1"]).abs(),
        1421.7,
        "eig",
    );
    close(
        num(&v, &["fastest_eigenvalue", "1"]).abs(),
        1421.7,
        "fastest",
    );
    // Matching gains (8) with D2: F0 = [4.621, 0.5699], K0 = 0.01219 (region 1);
    // [4.597, 0.5624], 0.01203 (region 2); with R2 region 1 F0 = [4.679, 0.5944], K0 = 6.25e-4.
    let mg = [
        ("0", "d2", 4.621, 0.5699, 0.01219),
        ("1", "d2", 4.597, 0.5624, 0.01203),
        ("0", "r2", 4.679, 0.5944, 6.25e-4),
    ];
    for (i, m, f1, f2, k0) in mg {
        close(
            num(&v, &["points", i, "matching", m, "f0", "0"]),
            f1,
            "F0[0]",
        );
        close(
            num(&v, &["points", i, "matching", m, "f0", "1"]),
            f2,
            "F0[1]",
        );
        close(num(&v, &["points", i, "matching", m, "k0"]), k0, "K0");
    }
    // u_trim = 5.6577 V, u0 at x1 = 0.25 = 6.7898 V (§2.7, §4.1).
    close(num(&v, &["u_trim"]), 5.6577, "u_trim");
    close(
        num(&v, &["points", "1", "equilibrium", "u0"]),
        6.7898,
        "u0(0.25)",
    );
    // The text report carries the same rows.
    let o = pwlctl(&["linearize", "examples/actuator/case1-pi.toml"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.contains("-768.07") && s.contains("164.05") && s.contains("-1905.8"),
        "{s}"
    );
}

#[test]
fn linearize_writes_a_pwl_scenario_the_other_commands_run() {
    let d = tmp("write");
    let f = d.join("d2.toml");
    let o = pwlctl(&[
        "linearize",
        "examples/actuator/case1-pi.toml",
        "--write-scenario",
        f.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = pwlctl(&["validate", f.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = d.join("run");
    let o = pwlctl(&[
        "run",
        f.to_str().unwrap(),
        "--controller",
        "pid",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["status"]["status"], "completed");
    // The D2 plant of region 2 carries its offset c2 = 4.08 (§4.3).
    let t: toml::Table = std::fs::read_to_string(&f).unwrap().parse().unwrap();
    let c2 = t["plant"]["region"][1]["c"][1].as_float().unwrap();
    close(c2, 4.08, "written c2");
    // Wrong number of points for the regions.
    let o = pwlctl(&[
        "linearize",
        "examples/actuator/case1-pi.toml",
        "--at",
        "0",
        "--write-scenario",
        f.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("one operating point per region"));
}

#[test]
fn pwl_only_commands_refuse_the_actuator_and_pwl_plants_refuse_linearize() {
    let o = pwlctl(&["analyze", "examples/actuator/case1-pi.toml"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("plant.kind") && e.contains("pwlctl linearize"),
        "{e}"
    );
    let o = pwlctl(&["linearize", "examples/paper/eq43-case1.toml"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("plant.kind") && e.contains("subsea_actuator"),
        "{e}"
    );
}

#[test]
fn run_lists_contact_events_and_the_plant_columns() {
    let d = tmp("failsafe");
    let o = pwlctl(&[
        "run",
        "examples/actuator/openloop-failsafe-close.toml",
        "--json",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let ev = v["events"].as_array().unwrap();
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!(ev[0]["kind"], "close_impact");
    // §6.1: it seats at t ~ 0.88 s.
    let t = ev[0]["t"].as_f64().unwrap();
    assert!((0.85..0.92).contains(&t), "{t}");
    let csv = std::fs::read_to_string(d.join("trace.csv")).unwrap();
    let head = csv.lines().next().unwrap();
    assert!(head.ends_with(",y,v,p,xv,contact_mode,u_volts"), "{head}");
}

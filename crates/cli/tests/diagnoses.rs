//! Diagnoses that name the cause (issue 13): which state left which region, warnings for what a
//! scenario allows but a user did not mean, `analyze` on a run that ended early, short numbers
//! in messages, no panic on extreme values. Each test reruns one example of the issue.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use approx::assert_abs_diff_eq;
use serde_json::Value;

/// Tolerance on times printed from the sample grid (`k dt`).
const T_TOL: f64 = 1e-9;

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
    let d = std::env::temp_dir().join(format!("pwlctl-diag-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn no_panic(o: &Output) {
    let e = text(&o.stderr);
    assert!(
        !e.contains("panicked") && o.status.code() != Some(101),
        "panic: {e}"
    );
}

/// `examples/three-region.toml` with `edit` applied (pairs of text to replace), written to
/// `dir/name.toml`.
fn three_region(dir: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut s = std::fs::read_to_string(root().join("examples/three-region.toml")).unwrap();
    for (from, to) in edits {
        assert!(s.contains(from), "`{from}` not in three-region.toml");
        s = s.replacen(from, to, 1);
    }
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, s).unwrap();
    p
}

/// Region 2 shrunk to `0.2 <= x1 <= 0.5`: a gap `-0.5 < x1 < 0.2` around the origin, where
/// `x_m` starts; the plant starts at `x1 = 0.3`, in region 2.
fn gap_file(dir: &Path) -> PathBuf {
    three_region(
        dir,
        "gap",
        &[
            (
                "{ row = [-1.0, 0.0], rhs = 0.5 }, { row = [1.0, 0.0], rhs = 0.5 }",
                "{ row = [-1.0, 0.0], rhs = -0.2 }, { row = [1.0, 0.0], rhs = 0.5 }",
            ),
            ("t_end = 30.0", "t_end = 30.0\nx0 = [0.3, 0.0]"),
        ],
    )
}

#[test]
fn reference_model_in_a_gap_is_named_not_blamed_on_the_plant() {
    let d = tmp("gap");
    let f = gap_file(&d);
    let out = d.join("out");
    let o = pwlctl(&[
        "run",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--no-trace",
    ]);
    no_panic(&o);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o.stderr));
    let all = text(&o.stdout) + &text(&o.stderr);
    assert!(
        all.contains("the reference model's state x_m = [0, 0] lies in no region at t = 0 s"),
        "{all}"
    );
    assert!(!all.contains("The plant state reached"), "{all}");
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let st = &s["status"];
    assert_eq!(st["status"], "outside_partition");
    assert_eq!(st["state"], "reference_model");
    assert_eq!(st["x"], serde_json::json!([0.0, 0.0]));
    assert!(st["left"].is_null());
    // Region 2 (x1 >= 0.2) excludes x1 = 0 by its half-space 1, by 0.2 (hand arithmetic:
    // -0 - (-0.2) = 0.2).
    let r2 = st["violated"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["region"] == 2)
        .unwrap();
    assert_eq!(r2["halfspace"], 1);
    assert_abs_diff_eq!(r2["excess"].as_f64().unwrap(), 0.2, epsilon = 1e-12);
}

#[test]
fn validate_warns_on_a_gap_and_an_empty_region() {
    let d = tmp("validate-gap");
    let f = gap_file(&d);
    let o = pwlctl(&["validate", f.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let e = text(&o.stderr);
    assert!(
        e.contains("warning:") && e.contains("regions: the partition has a gap"),
        "{e}"
    );
    assert!(e.contains("x_m starts at 0"), "{e}");
    // Region 2 as x1 <= -1 and x1 >= 1: empty. The rest still covers nothing near 0 either.
    let f = three_region(
        &d,
        "empty",
        &[(
            "{ row = [-1.0, 0.0], rhs = 0.5 }, { row = [1.0, 0.0], rhs = 0.5 }",
            "{ row = [1.0, 0.0], rhs = -1.0 }, { row = [-1.0, 0.0], rhs = -1.0 }",
        )],
    );
    let o = pwlctl(&["validate", f.to_str().unwrap()]);
    let e = text(&o.stderr);
    assert!(e.contains("region 2 is empty"), "{e}");
    // The presets: no warning at all.
    let o = pwlctl(&["validate", "examples/paper/eq43-case1.toml"]);
    assert_eq!(text(&o.stderr), "", "a warning on a preset");
}

#[test]
fn a_thin_gap_between_thresholds_is_found() {
    let d = tmp("thin");
    // Region 1: x1 <= -0.5; region 2: -0.5 + 1e-6 <= x1 <= 0.5; a gap of 1e-6.
    let f = three_region(
        &d,
        "thin",
        &[(
            "{ row = [-1.0, 0.0], rhs = 0.5 }",
            "{ row = [-1.0, 0.0], rhs = 0.499999 }",
        )],
    );
    let e = text(&pwlctl(&["validate", f.to_str().unwrap()]).stderr);
    assert!(e.contains("the partition has a gap: x = [-0.4999"), "{e}");
}

#[test]
fn analyze_gives_no_ok_for_a_run_that_did_not_get_going() {
    let d = tmp("analyze-gap");
    let f = gap_file(&d);
    let o = pwlctl(&["analyze", f.to_str().unwrap()]);
    no_panic(&o);
    let s = text(&o.stdout);
    assert!(!s.contains("[ok] Theorem 10"), "{s}");
    assert!(
        s.contains("[FAIL] the switch run ended early (outside_partition at t = 0 s"),
        "{s}"
    );
    assert_eq!(o.status.code(), Some(4));
    let o = pwlctl(&["analyze", f.to_str().unwrap(), "--json"]);
    let v: Value = serde_json::from_str(&text(&o.stdout)).unwrap();
    assert_eq!(v["run_status"]["status"], "outside_partition");
    assert_eq!(v["run_status"]["state"], "reference_model");
    assert_eq!(v["theorem_condition_met"], false);
    assert!(v["dwell_check"]["spectral"]["met"].is_null());
}

#[test]
fn analyze_reports_the_divergence_of_the_literal_reading() {
    let o = pwlctl(&["analyze", "examples/readings/literal-case1.toml"]);
    no_panic(&o);
    let s = text(&o.stdout);
    assert!(!s.contains("[ok] Theorem 10"), "{s}");
    assert!(
        s.contains("[FAIL] the switch run ended early (diverged at t = 0.18 s)"),
        "{s}"
    );
    let o = pwlctl(&["analyze", "examples/readings/literal-case1.toml", "--json"]);
    let v: Value = serde_json::from_str(&text(&o.stdout)).unwrap();
    assert_eq!(v["run_status"]["status"], "diverged");
    // The time of the last finite sample, 18 samples of dt = 0.01 (the observation).
    assert_abs_diff_eq!(
        v["run_status"]["t"].as_f64().unwrap(),
        0.18,
        epsilon = T_TOL
    );
    assert!(v["min_dwell_in_run"].is_null());
}

#[test]
fn analyze_warns_that_it_ignores_an_offset() {
    let d = tmp("offset");
    let f = three_region(
        &d,
        "offset",
        &[("b = [0.0, 1.0]\n", "b = [0.0, 1.0]\nc = [0.0, 0.5]\n")],
    );
    let s = text(&pwlctl(&["analyze", f.to_str().unwrap()]).stdout);
    assert!(
        s.contains("[warn] plant.region[0].c = [0, 0.5] is not zero") && s.contains("ignores"),
        "{s}"
    );
    let o = pwlctl(&["analyze", f.to_str().unwrap(), "--json"]);
    let v: Value = serde_json::from_str(&text(&o.stdout)).unwrap();
    let ws = v["warnings"].as_array().unwrap();
    assert_eq!(ws.len(), 1, "{ws:?}");
    // Without the offset, no warning.
    let s = text(&pwlctl(&["analyze", "examples/three-region.toml"]).stdout);
    assert!(!s.contains("[warn]"), "{s}");
}

#[test]
fn identifier_on_a_plant_not_in_companion_form_is_warned() {
    let d = tmp("companion");
    // Region 1's first row x1' = -x1 + x2 is not the shift x1' = x2. (The joint RK4 over 5 s:
    // the adaptive solver takes minutes on this mismatched loop in a debug build.)
    let f = three_region(
        &d,
        "noncompanion",
        &[
            (
                "a = [[0.0, 1.0], [-2.0, -1.0]]",
                "a = [[-1.0, 1.0], [-2.0, -1.0]]",
            ),
            ("solver = \"adaptive\"", "solver = \"joint_rk4\""),
            ("t_end = 30.0", "t_end = 5.0"),
        ],
    );
    let out = d.join("cmp");
    let o = pwlctl(&[
        "compare",
        f.to_str().unwrap(),
        "--controller",
        "switch:identifier",
        "--out",
        out.to_str().unwrap(),
    ]);
    let e = text(&o.stderr);
    assert!(
        e.contains("criterion = \"identifier\"") && e.contains("plant region 1 is not"),
        "{e}"
    );
    assert!(!e.contains("plant region 2"), "{e}");
    // The file's own criterion (residual): nothing to warn about in validate.
    let e = text(&pwlctl(&["validate", f.to_str().unwrap()]).stderr);
    assert!(!e.contains("identifier"), "{e}");
    // The same plant with the file's criterion set to identifier: validate warns.
    let f = three_region(
        &d,
        "noncompanion-id",
        &[
            (
                "a = [[0.0, 1.0], [-2.0, -1.0]]",
                "a = [[-1.0, 1.0], [-2.0, -1.0]]",
            ),
            (
                "criterion = \"residual\"\neps_rel = 0.05",
                "criterion = \"identifier\"",
            ),
        ],
    );
    let o = pwlctl(&["validate", f.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("plant region 1 is not"));
}

#[test]
fn switch_limits_wider_than_the_pids_are_warned() {
    let d = tmp("windup");
    // three-region.toml: PID limits [-20, 20] with back-calculation; the switch limits at 5
    // above (the PID's 20 is wider: warned) and at -30 below (the PID's -20 is tighter: not).
    let f = three_region(
        &d,
        "windup",
        &[(
            "criterion = \"residual\"\neps_rel = 0.05",
            "criterion = \"residual\"\neps_rel = 0.05\nu_max = 5.0\nu_min = -30.0",
        )],
    );
    let o = pwlctl(&["validate", f.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let e = text(&o.stderr);
    assert!(
        e.contains("controller.switch.u_max = 5 limits the command")
            && e.contains("controller.pid.u_max = 20"),
        "{e}"
    );
    assert!(
        !e.contains("u_min"),
        "the PID's lower limit is the tighter: {e}"
    );
    assert!(
        !e.contains("  "),
        "one sentence without runs of spaces: {e}"
    );
    // The same limits on the PID: nothing to warn about.
    let f = three_region(
        &d,
        "windup-ok",
        &[
            (
                "criterion = \"residual\"\neps_rel = 0.05",
                "criterion = \"residual\"\neps_rel = 0.05\nu_max = 5.0",
            ),
            ("u_max = 20.0", "u_max = 5.0"),
        ],
    );
    let e = text(&pwlctl(&["validate", f.to_str().unwrap()]).stderr);
    assert!(!e.contains("winds up"), "{e}");
}

#[test]
fn a_window_outside_the_run_is_warned_and_listed() {
    let d = tmp("window");
    let f = three_region(
        &d,
        "window",
        &[(
            "t_end = 30.0",
            "t_end = 30.0\n\n[[metrics.window]]\nname = \"late\"\nstart = 50.0\nend = 60.0",
        )],
    );
    let e = text(&pwlctl(&["validate", f.to_str().unwrap()]).stderr);
    assert!(
        e.contains("metrics.window[0] (`late`, from 50 to 60 s) holds no sample of the run"),
        "{e}"
    );
    let out = d.join("out");
    let o = pwlctl(&[
        "run",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--no-trace",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("metrics.window[0] (`late`"));
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let ws = s["warnings"].as_array().unwrap();
    assert_eq!(ws.len(), 1, "{ws:?}");
    assert!(ws[0].as_str().unwrap().contains("`late`"));
    assert!(
        s["metrics"]
            .as_array()
            .unwrap()
            .iter()
            .all(|m| m["window"] != "late")
    );
    // A completed run with windows inside it has an empty list.
    let out = d.join("plain");
    let o = pwlctl(&[
        "run",
        "examples/paper/eq43-case1.toml",
        "--out",
        out.to_str().unwrap(),
        "--no-trace",
    ]);
    assert!(o.status.success());
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["warnings"], serde_json::json!([]));
}

#[test]
fn a_csv_reference_shorter_than_the_run_is_warned() {
    let d = tmp("csv");
    let scen = std::fs::read_to_string(root().join("examples/csv-reference-eq43.toml")).unwrap();
    // The staircase cut at t = 10.5 s; the run goes to 20 s.
    let csv = std::fs::read_to_string(root().join("examples/data/staircase.csv")).unwrap();
    let short: Vec<&str> = csv
        .lines()
        .take_while(|l| {
            l.split(',')
                .next()
                .and_then(|t| t.parse::<f64>().ok())
                .is_none_or(|t| t <= 10.5)
        })
        .collect();
    std::fs::create_dir_all(d.join("data")).unwrap();
    std::fs::write(d.join("data/staircase.csv"), short.join("\n") + "\n").unwrap();
    let f = d.join("csv.toml");
    std::fs::write(&f, scen).unwrap();
    let e = text(&pwlctl(&["validate", f.to_str().unwrap()]).stderr);
    assert!(
        e.contains("data/staircase.csv ends at t = 10.5 s, before the run's end t_end = 20 s"),
        "{e}"
    );
    // The full file: no warning.
    let e = text(&pwlctl(&["validate", "examples/csv-reference-eq43.toml"]).stderr);
    assert_eq!(e, "");
}

#[test]
fn a_huge_initial_state_is_warned_and_never_panics() {
    let d = tmp("huge");
    let base = std::fs::read_to_string(root().join("examples/paper/eq43-case1.toml")).unwrap();
    for x0 in ["[1e300, 0.0]", "[-1.7e308, 1.7e308]", "[1e149, -1e149]"] {
        let f = d.join("huge.toml");
        std::fs::write(&f, base.replace("x0 = [0.0, 0.0]", &format!("x0 = {x0}"))).unwrap();
        let o = pwlctl(&["validate", f.to_str().unwrap()]);
        assert!(o.status.success());
        if x0 != "[1e149, -1e149]" {
            assert!(text(&o.stderr).contains("beyond 1e150"), "{x0}");
        }
        for cmd in [
            vec!["run", f.to_str().unwrap(), "--no-trace"],
            vec![
                "compare",
                f.to_str().unwrap(),
                "--controller",
                "pid",
                "--controller",
                "mrac",
            ],
        ] {
            let out = d.join("out");
            let mut args = cmd.clone();
            args.extend(["--out", out.to_str().unwrap()]);
            let o = pwlctl(&args);
            no_panic(&o);
            assert_eq!(
                o.status.code(),
                Some(3),
                "{x0} {cmd:?}: {}",
                text(&o.stderr)
            );
        }
    }
}

#[test]
fn messages_print_short_numbers_and_blame_the_right_key() {
    let d = tmp("dt");
    let base = std::fs::read_to_string(root().join("examples/paper/eq43-case1.toml")).unwrap();
    let f = d.join("dt.toml");
    std::fs::write(&f, base.replace("dt = 0.01", "dt = 1e300")).unwrap();
    let e = text(&pwlctl(&["validate", f.to_str().unwrap()]).stderr);
    assert!(
        e.contains("simulation.dt: must be at most t_end = 40 s"),
        "{e}"
    );
    assert!(e.contains("1e300") && e.len() < 200, "{e}");
    std::fs::write(&f, base.replace("t_end = 40.0", "t_end = 1e300")).unwrap();
    let e = text(&pwlctl(&["validate", f.to_str().unwrap()]).stderr);
    assert!(
        e.contains("simulation.t_end:") && e.contains("shorter t_end"),
        "{e}"
    );
    assert!(e.contains("1e300") && e.len() < 250, "{e}");
    std::fs::write(&f, base.replace("t_end = 40.0", "t_end = 40.005")).unwrap();
    let e = text(&pwlctl(&["validate", f.to_str().unwrap()]).stderr);
    assert!(
        e.contains("simulation.t_end: must be a whole number of steps dt = 0.01"),
        "{e}"
    );
}

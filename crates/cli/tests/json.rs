//! The JSON outputs a user can trust (issue 13, item 5): a `provenance` object in every JSON
//! output, `null` only for "no value" (a status beside every figure that has none), times on the
//! sample grid, and every metric of `summary.json` in `compare.json` under the same names.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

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
    let d = std::env::temp_dir().join(format!("pwlctl-json-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The JSON a command printed; exit status 0 or `ok_codes`.
fn json_of(args: &[&str], ok_codes: &[i32]) -> Value {
    let o = pwlctl(args);
    let code = o.status.code().unwrap_or(-1);
    assert!(
        code == 0 || ok_codes.contains(&code),
        "{args:?}: exit {code}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "{args:?}: not JSON: {e}: {}",
            String::from_utf8_lossy(&o.stdout)
        )
    })
}

/// The provenance of `doc` names this build, the scenario file with the SHA-256 of its bytes,
/// and the command line.
fn check_provenance(doc: &Value, scenario: Option<&str>, args: &[&str]) {
    let p = &doc["provenance"];
    assert!(p.is_object(), "no provenance in {doc}");
    assert_eq!(p["pwlctl_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(p["precision"], "f64");
    let cmd: Vec<&str> = p["command"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(&cmd[1..], args, "the command line");
    match scenario {
        Some(path) => {
            assert_eq!(p["scenario"]["path"], path);
            let bytes = std::fs::read(root().join(path)).unwrap();
            assert_eq!(
                p["scenario"]["sha256"],
                pwlctl_studies::output::sha256_hex(&bytes),
                "{path}"
            );
            let dt = p["dt"].as_f64().unwrap();
            assert!(dt > 0.0);
            assert!(p["t_end"].as_f64().unwrap() > 0.0);
            assert!(p["solver"]["name"].is_string());
        }
        None => assert!(p["scenario"].is_null()),
    }
}

/// Every `null` in `v` is a value that does not exist: a key named in `allowed`, or a key `k`
/// with a `k_status` beside it saying why.
fn check_nulls(v: &Value, allowed: &[&str], path: &str) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                if x.is_null() {
                    let status = m.get(&format!("{k}_status"));
                    assert!(
                        allowed.contains(&k.as_str()) || status.is_some_and(Value::is_string),
                        "{path}.{k} is null with no status beside it"
                    );
                    if let Some(s) = status {
                        assert_ne!(s, "ok", "{path}.{k}: null with status ok");
                    }
                }
                check_nulls(x, allowed, &format!("{path}.{k}"));
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                check_nulls(x, allowed, &format!("{path}[{i}]"));
            }
        }
        _ => {}
    }
}

/// The provenance's own "no value" fields.
const PROVENANCE_NULLS: [&str; 2] = ["git_commit", "study"];

/// A run summary's own "no value" keys beside the provenance's: `chattering.stop` (the adaptive
/// solver did not stop a sliding mode; docs/faults.md).
const SUMMARY_NULLS: [&str; 3] = ["git_commit", "study", "stop"];

/// Every time of a summary's metrics, hand-overs and status.
fn times(summary_like: &Value) -> Vec<f64> {
    let mut out = Vec::new();
    let num = |v: &Value, out: &mut Vec<f64>| {
        if let Some(x) = v.as_f64() {
            out.push(x);
        }
    };
    for h in summary_like["handovers"].as_array().unwrap() {
        num(&h["t"], &mut out);
    }
    num(&summary_like["status"]["t"], &mut out);
    for m in summary_like["metrics"].as_array().unwrap() {
        for k in ["region_changes", "stage_changes"] {
            for t in m[k].as_array().unwrap() {
                num(t, &mut out);
            }
        }
        num(&m["rise_time"], &mut out);
        num(&m["settling_time"], &mut out);
        for s in m["steps"].as_array().unwrap() {
            for k in ["t", "end", "rise_time", "settling_time"] {
                num(&s[k], &mut out);
            }
        }
    }
    out
}

/// Decimals of the shortest form of `t`.
fn decimals(t: f64) -> usize {
    format!("{t}").split_once('.').map_or(0, |(_, f)| f.len())
}

#[test]
fn run_summary_has_provenance_statuses_and_grid_times() {
    let out = tmp("run");
    let file = "examples/paper/eq43-case1.toml";
    let args = [
        "run",
        file,
        "--controller",
        "mrac",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    let doc = json_of(&args, &[]);
    check_provenance(&doc, Some(file), &args);
    // The file and what --json printed are the same document.
    let written: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(written, doc);
    check_nulls(&doc, &SUMMARY_NULLS, "$");
    // dt = 0.01: every time has at most two decimals. Without the grid rounding some of them
    // would not: `k as f64 * 0.01` prints 17 digits for many k (this run's region changes
    // include such times, checked here so that the test can fail).
    let ts = times(&doc);
    assert!(ts.len() > 10, "{} times", ts.len());
    for t in &ts {
        assert!(decimals(*t) <= 2, "time {t} is not on the grid of 0.01");
    }
    assert!(
        ts.iter().any(|t| decimals((t / 0.01).round() * 0.01) > 2),
        "no time here would print with rounding noise: the check above proves nothing"
    );
    // Two reference steps in Case 1 (r = 1, then -1 at t = 20): the window `all` holds both,
    // the second from t_s = 20 (the last sample recording r = 1), each with its statuses.
    let all = &doc["metrics"][0];
    assert_eq!(all["window"], "all");
    let steps = all["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 2, "{steps:?}");
    assert_eq!(steps[0]["t"].as_f64(), Some(0.0));
    assert_eq!(steps[1]["t"].as_f64(), Some(20.0));
    for s in steps {
        for k in ["rise_time", "settling_time", "overshoot"] {
            let st = s[format!("{k}_status")].as_str().unwrap();
            assert!(
                ["ok", "no_step", "not_reached", "not_settled"].contains(&st),
                "{k}: {st}"
            );
            assert_eq!(s[k].is_null(), st != "ok", "{k}: {st}");
        }
    }
    // The window `r-1` (20 < t <= 21) holds the second step (its response starts at 20.01).
    let rm1 = doc["metrics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["window"] == "r-1")
        .unwrap();
    assert_eq!(rm1["steps"].as_array().unwrap().len(), 1);
    assert_eq!(rm1["steps"][0]["t"].as_f64(), Some(20.0));
}

#[test]
fn compare_carries_every_metric_of_the_summary() {
    let file = "examples/paper/eq45-case1.toml";
    let out = tmp("compare");
    let args = [
        "compare",
        file,
        "--controller",
        "pid",
        "--controller",
        "switch",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    let doc = json_of(&args, &[]);
    check_provenance(&doc, Some(file), &args);
    check_nulls(&doc, &PROVENANCE_NULLS, "$");
    let run_out = tmp("compare-run");
    let summary = json_of(
        &[
            "run",
            file,
            "--controller",
            "switch",
            "--out",
            run_out.to_str().unwrap(),
            "--json",
        ],
        &[],
    );
    let row = &doc["variants"][1];
    assert_eq!(row["variant"], "switch");
    assert_eq!(row["status"], summary["status"]);
    assert_eq!(row["samples"], summary["samples"]);
    // The same windows, the same keys, the same numbers: both come from every sample of the
    // same run (4001 samples, all kept by `run`), the run's online, the comparison's from its
    // trace, which give identical numbers (pwlctl_sim::metrics).
    let (a, b) = (
        row["metrics"].as_array().unwrap(),
        summary["metrics"].as_array().unwrap(),
    );
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        let (kx, ky): (Vec<&String>, Vec<&String>) = (
            x.as_object().unwrap().keys().collect(),
            y.as_object().unwrap().keys().collect(),
        );
        assert_eq!(kx, ky);
        for k in [
            "mse",
            "iae",
            "ise",
            "itae",
            "overshoot",
            "control_effort",
            "max_abs_u",
        ] {
            assert!(x.get(k).is_some(), "compare.json lacks {k}");
        }
        assert_eq!(x, y, "window {}", x["window"]);
    }
    let times_c = times(&serde_json::json!({
        "handovers": row["handovers"], "status": row["status"], "metrics": row["metrics"],
    }));
    for t in times_c {
        assert!(
            decimals(t) <= 2,
            "compare.json: time {t} off the grid of 0.01"
        );
    }
}

#[test]
fn analyze_linearize_robustness_reproduce_and_study_have_provenance() {
    let file = "examples/paper/eq45-case1.toml";
    let args = ["analyze", file, "--json"];
    let doc = json_of(&args, &[4]);
    check_provenance(&doc, Some(file), &args);
    // `run_error` is null when the run had none; every other null has its status.
    check_nulls(&doc, &["git_commit", "study", "run_error"], "$");
    assert_eq!(doc["min_dwell_in_run_status"], "ok");
    for t in doc["region_changes_in_run"].as_array().unwrap() {
        assert!(decimals(t.as_f64().unwrap()) <= 2, "{t}");
    }

    let act = "examples/actuator/case1-pi.toml";
    let args = ["linearize", act, "--json"];
    let doc = json_of(&args, &[]);
    check_provenance(&doc, Some(act), &args);
    check_nulls(&doc, &PROVENANCE_NULLS, "$");

    let args = [
        "robustness",
        file,
        "--controller",
        "pid",
        "--controller",
        "mrac",
        "--plants",
        "2",
        "--json",
    ];
    let doc = json_of(&args, &[3]);
    check_provenance(&doc, Some(file), &args);
    // A failed run's MSE is null only beside `failed: true`.
    for r in doc["results"].as_array().unwrap() {
        for (mse, failed) in r["mse"]
            .as_array()
            .unwrap()
            .iter()
            .zip(r["failed"].as_array().unwrap())
        {
            let any_null = mse.as_array().unwrap().iter().any(Value::is_null);
            assert!(!any_null || failed == true, "{r}");
        }
    }

    let out = tmp("reproduce");
    let args = [
        "reproduce",
        "--preset",
        "eq45",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    let doc = json_of(&args, &[]);
    check_provenance(&doc, None, &args);
    let builtin = doc["provenance"]["builtin"].as_array().unwrap();
    assert_eq!(builtin.len(), 2);
    for b in builtin {
        let path = b["path"].as_str().unwrap();
        let bytes = std::fs::read(root().join(path)).unwrap();
        assert_eq!(b["sha256"], pwlctl_studies::output::sha256_hex(&bytes));
    }
    let written: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("tables.json")).unwrap()).unwrap();
    assert_eq!(written, doc);

    let dir = tmp("study");
    let study = write_study(&dir);
    let out = dir.join("out");
    let args = [
        "sweep",
        study.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    let o = pwlctl(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("study.json")).unwrap()).unwrap();
    let p = &doc["provenance"];
    assert_eq!(p["pwlctl_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(
        p["study"]["sha256"],
        pwlctl_studies::output::sha256_hex(&std::fs::read(&study).unwrap())
    );
    let sc = root().join("examples/paper/eq45-case1.toml");
    assert_eq!(
        p["scenario"]["sha256"],
        pwlctl_studies::output::sha256_hex(&std::fs::read(sc).unwrap())
    );
    assert_eq!(p["command"][1], "sweep");
    // runs.csv: one format per column. `all.settling_time` positional on the grid (or `inf`,
    // or empty), counts whole, `all.mse.x1` scientific.
    let text = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (settle, changes, mse) = (
        col("all.settling_time"),
        col("all.region_changes"),
        col("all.mse.x1"),
    );
    let mut rows = 0;
    for l in lines {
        let cells: Vec<&str> = l.split(',').collect();
        let s = cells[settle];
        assert!(
            s.is_empty() || s == "inf" || (!s.contains('e') && decimals(s.parse().unwrap()) <= 2),
            "settling time `{s}`"
        );
        assert!(
            cells[changes].parse::<u64>().is_ok(),
            "count `{}`",
            cells[changes]
        );
        let m = cells[mse];
        assert!(m.contains('e') && m.parse::<f64>().is_ok(), "mse `{m}`");
        rows += 1;
    }
    assert_eq!(rows, 2);
}

/// A study of two runs of the eq45 Case 1 preset shortened to 2 s.
fn write_study(dir: &Path) -> PathBuf {
    let p = dir.join("two.toml");
    let sc = root().join("examples/paper/eq45-case1.toml");
    std::fs::write(
        &p,
        format!(
            "scenario = \"{}\"\nvariants = [\"pid\", \"mrac\"]\n[[param]]\nkey = \"simulation.t_end\"\nvalues = [2.0]\n",
            sc.display()
        ),
    )
    .unwrap();
    p
}

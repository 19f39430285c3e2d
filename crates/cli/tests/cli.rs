//! End-to-end tests of the real `pwlctl` binary.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::type_complexity
)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

include!("../../sim/tests/data/presets_expected.rs");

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
    let d = std::env::temp_dir().join(format!("pwlctl-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// An error is one line on stderr, names what it must name, exits non-zero, never panics.
fn assert_clean_error(o: &Output, must_name: &str) {
    let e = stderr(o);
    assert!(
        !o.status.success(),
        "expected failure, got success; stderr: {e}"
    );
    assert!(
        !e.contains("panicked") && !e.contains("RUST_BACKTRACE"),
        "panic: {e}"
    );
    assert_eq!(e.trim_end().lines().count(), 1, "not one line: {e}");
    assert!(e.contains(must_name), "does not name `{must_name}`: {e}");
}

const CASE1: &str = "examples/paper/eq43-case1.toml";

#[test]
fn validate_accepts_the_presets() {
    for f in ["eq43-case1", "eq43-case2", "eq45-case1", "eq45-case2"] {
        let o = pwlctl(&["validate", &format!("examples/paper/{f}.toml")]);
        assert!(o.status.success(), "{f}: {}", stderr(&o));
        assert!(String::from_utf8_lossy(&o.stdout).starts_with("ok: "));
    }
}

#[test]
fn every_example_validates_and_runs() {
    let mut files = Vec::new();
    for dir in [
        "examples",
        "examples/paper",
        "examples/switching",
        "examples/readings",
        "examples/chattering",
    ] {
        let Ok(rd) = std::fs::read_dir(root().join(dir)) else {
            continue;
        };
        for e in rd {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                files.push(p);
            }
        }
    }
    assert!(files.len() >= 6, "examples: {files:?}");
    for f in files {
        let fs = f.to_str().unwrap();
        let o = pwlctl(&["validate", fs]);
        assert!(o.status.success(), "validate {fs}: {}", stderr(&o));
        let out = tmp(&format!("ex-{}", f.file_stem().unwrap().to_string_lossy()));
        let o = pwlctl(&["run", fs, "--out", out.to_str().unwrap()]);
        for file in ["trace.csv", "summary.json"] {
            assert!(out.join(file).is_file(), "{fs}: no {file}");
        }
        // Exit 0 exactly when the run completed, 3 when it ended early (its files written).
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        let completed = summary["status"]["status"] == "completed";
        let want = if completed { 0 } else { 3 };
        assert_eq!(o.status.code(), Some(want), "run {fs}: {}", stderr(&o));
    }
}

fn write_bad(name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let d = tmp(name);
    let p = d.join("bad.toml");
    let text = std::fs::read_to_string(root().join(CASE1)).unwrap();
    let changed = edit(text.clone());
    assert_ne!(changed, text, "{name}: the edit changed nothing");
    std::fs::write(&p, changed).unwrap();
    p
}

#[test]
fn malformed_scenarios_fail_cleanly_in_validate_and_run() {
    let cases: Vec<(&str, Box<dyn Fn(String) -> String>, &str)> = vec![
        (
            "negative-step",
            Box::new(|s| s.replace("dt = 0.01", "dt = -0.01")),
            "simulation.dt",
        ),
        (
            "nan",
            Box::new(|s| s.replace("eps = 0.01", "eps = nan")),
            "controller.switch.eps",
        ),
        (
            "wrong-type",
            Box::new(|s| s.replace("t_end = 40.0", "t_end = \"forty\"")),
            "simulation.t_end",
        ),
        (
            "unknown-key",
            Box::new(|s| s.replace("dt = 0.01", "dt = 0.01\nstep_size = 0.01")),
            "step_size",
        ),
        (
            "missing-key",
            Box::new(|s| s.replace("dt = 0.01\n", "")),
            "dt",
        ),
        (
            "wrong-length-matrix",
            Box::new(|s| {
                s.replacen(
                    "a = [[0.0, 1.0], [-10.0, -5.0]]",
                    "a = [[0.0, 1.0, 2.0], [-10.0, -5.0]]",
                    1,
                )
            }),
            "reference_model.region[0].a",
        ),
        (
            "not-hurwitz",
            Box::new(|s| {
                s.replacen(
                    "a = [[0.0, 1.0], [-5.0, -5.0]]",
                    "a = [[0.0, 1.0], [5.0, -5.0]]",
                    1,
                )
            }),
            "reference_model.region[1].a",
        ),
        (
            "syntax",
            Box::new(|s| s.replace("[simulation]", "[simulation")),
            "syntax",
        ),
    ];
    for (name, edit, key) in cases {
        let p = write_bad(name, edit);
        let ps = p.to_str().unwrap();
        assert_clean_error(&pwlctl(&["validate", ps]), key);
        let out = p.parent().unwrap().join("out");
        assert_clean_error(&pwlctl(&["run", ps, "--out", out.to_str().unwrap()]), key);
        assert!(
            stderr(&pwlctl(&["validate", ps])).contains("bad.toml"),
            "{name}: file not named"
        );
    }
}

#[test]
fn missing_file_and_bad_options() {
    assert_clean_error(
        &pwlctl(&["validate", "no/such/file.toml"]),
        "no/such/file.toml",
    );
    let o = pwlctl(&["run", CASE1, "--controller", "lqr"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("lqr"), "{}", stderr(&o));
    let o = pwlctl(&["reproduce", "--frobnicate"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--frobnicate"));
}

#[test]
fn reproduce_json_gives_the_presets_tables_and_run_gives_the_same_trace() {
    let out = tmp("reproduce");
    let o = pwlctl(&["reproduce", "--json", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for &(preset, table, ctl, win, x1, x2) in EXPECTED {
        let t = &v["presets"][preset][format!("table{table}")][ctl];
        let t = if win.is_empty() { t } else { &t[win] };
        for (k, e) in [("x1", x1), ("x2", x2)] {
            let g = t[k]
                .as_f64()
                .unwrap_or_else(|| panic!("{preset} {table} {ctl} {win} {k}: {t}"));
            assert!(
                ((g - e) / e).abs() <= REL,
                "{preset} table {table} {ctl} {win} {k}: {g} vs {e}"
            );
        }
    }
    // The paper's own numbers ride along, e.g. Table 3 PID x1 = 0.616.
    assert!((v["paper"]["table3"]["pid"]["x1"].as_f64().unwrap() - 0.616).abs() < 1e-12);
    for p in ["eq43", "eq45"] {
        for c in ["1", "2"] {
            for k in ["pid", "mrac", "switch"] {
                assert!(out.join(p).join(format!("case{c}_{k}.csv")).is_file());
            }
        }
    }
    assert!(out.join("tables.json").is_file());
    // `run` on the preset file writes the same trace as `reproduce`.
    let run_out = tmp("run-mrac");
    let o = pwlctl(&[
        "run",
        CASE1,
        "--controller",
        "mrac",
        "--out",
        run_out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let a = std::fs::read(run_out.join("trace.csv")).unwrap();
    let b = std::fs::read(out.join("eq43/case1_mrac.csv")).unwrap();
    assert!(a == b, "run and reproduce traces differ");
}

#[test]
fn run_json_summary() {
    let out = tmp("run-json");
    let o = pwlctl(&["run", CASE1, "--json", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["controller"], "switch");
    assert_eq!(v["status"]["status"], "completed");
    // docs/specs/presets.md: eq43 Case 1, region 1 reaches MRAC at t = 0.
    assert_eq!(v["handovers"][0]["region"], 1);
    assert_eq!(v["handovers"][0]["t"].as_f64(), Some(0.0));
    let all = &v["metrics"][0];
    assert_eq!(all["window"], "all");
    assert!((all["mse"][0].as_f64().unwrap() - 0.0352267).abs() / 0.0352267 < 1e-5);
    assert!(Path::new(&out).join("summary.json").is_file());
}

/// docs/specs/switching.md, "What to expect": whole-run MSE x1 / x2 of Case 1 with R = 10, and the
/// hand-over times (region 1, region 2).
#[test]
fn compare_reproduces_switching_headlines() {
    let cases: &[(&str, [(&str, f64, f64); 3], [f64; 2])] = &[
        (
            "examples/switching/eq45-case1-identifier.toml",
            [
                ("pid", 3.57e-5, 2.07e-4),
                ("mrac", 2.03e-5, 1.31e-3),
                ("switch", 9.55e-6, 1.06e-4),
            ],
            [23.62, 1.02],
        ),
        (
            "examples/switching/eq43-case1-residual.toml",
            [
                ("pid", 0.0606, 0.381),
                ("mrac", 7.50e-3, 0.0251),
                ("switch", 7.37e-3, 0.0246),
            ],
            [0.50, 2.16],
        ),
    ];
    for (file, expected, handovers) in cases {
        let out = tmp("compare");
        let o = pwlctl(&[
            "compare",
            file,
            "--controller",
            "pid",
            "--controller",
            "mrac",
            "--controller",
            "switch",
            "--json",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        for (row, (label, x1, x2)) in v["variants"].as_array().unwrap().iter().zip(expected) {
            assert_eq!(row["variant"], *label);
            for (k, e) in [(0, x1), (1, x2)] {
                let g = row["metrics"][0]["mse"][k].as_f64().unwrap();
                // docs/specs/switching.md prints three significant digits: 1 % is the check's tolerance.
                assert!(
                    ((g - e) / e).abs() < 0.01,
                    "{file} {label} x{}: {g} vs {e}",
                    k + 1
                );
            }
        }
        let h = &v["variants"][2]["handovers"];
        for (region, t) in [(1, handovers[0]), (2, handovers[1])] {
            let found = h
                .as_array()
                .unwrap()
                .iter()
                .find(|j| j["region"] == region)
                .unwrap();
            assert!(
                (found["t"].as_f64().unwrap() - t).abs() < 1e-9,
                "{file}: region {region}: {found}"
            );
        }
        assert!(out.join("compare.json").is_file());
    }
}

#[test]
fn compare_rejects_bad_variants() {
    for (variant, names) in [
        ("lqr", "lqr"),
        ("mrac:bogus=1", "bogus"),
        ("switch:fuzzy", "fuzzy"),
        ("pid:identifier", "identifier"),
    ] {
        let out = tmp("compare-bad");
        let o = pwlctl(&[
            "compare",
            CASE1,
            "--controller",
            variant,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_clean_error(&o, names);
    }
}

fn close(v: &serde_json::Value, e: f64, tol: f64, what: &str) {
    let g = v
        .as_f64()
        .unwrap_or_else(|| panic!("{what}: not a number: {v}"));
    assert!(
        (g - e).abs() <= tol * e.abs().max(1.0),
        "{what}: {g} vs {e}"
    );
}

/// `pwlctl analyze` on the paper's matrices, against values derived by hand.
#[test]
fn analyze_reports_the_paper_matrices() {
    let o = pwlctl(&["analyze", CASE1, "--json"]);
    // The paper's own run does not meet Theorem 10's dwell condition: a failed check, exit 4.
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let r1 = &v["regions"][0];
    // det(sI - A_m1) = s^2 + 5 s + 10: s = -2.5 +- i sqrt(15)/2.
    let eig = r1["am_eigenvalues"].as_array().unwrap();
    close(&eig[0][0], -2.5, 1e-12, "re");
    close(
        &eig[0][1].as_f64().unwrap().abs().into(),
        15f64.sqrt() / 2.0,
        1e-12,
        "im",
    );
    assert_eq!(r1["am_hurwitz"], true);
    // Q = -(A^T P + P A) with P A = [[-10, -2], [-10, -4]]: Q = [[20, 12], [12, 8]].
    for (i, row) in [[20.0, 12.0], [12.0, 8.0]].iter().enumerate() {
        for (j, e) in row.iter().enumerate() {
            close(&r1["q_implied"][i][j], *e, 1e-12, "Q");
        }
    }
    assert_eq!(r1["q_implied_pd"], true);
    assert_eq!(r1["p_positive_definite"], true);
    // Matching (8) for A = [[0, 1], [-450, a22]], b = [0, 8]: F0 = ((-10 + 450)/8, (-5 - a22)/8),
    // K0 = 2/8, with a22 = -3.654491662654333e-05 (docs/specs/presets.md).
    close(&r1["matching"]["f0"][0][0], 55.0, 1e-12, "F0_1");
    close(
        &r1["matching"]["f0"][0][1],
        (-5.0 + 3.654491662654333e-05) / 8.0,
        1e-12,
        "F0_2",
    );
    close(&r1["matching"]["k0"], 0.25, 1e-12, "K0");
    // Lyapunov convention, region 1: a = sqrt(cond P) = sqrt((2+sqrt2)/(2-sqrt2)) = 1 + sqrt2,
    // lambda = lambda_min(Q)/(2 lambda_max(P)) = (14 - sqrt180)/(2 (2 + sqrt2)).
    close(
        &r1["bounds"]["lyapunov"]["a"],
        1.0 + 2f64.sqrt(),
        1e-9,
        "lyapunov a",
    );
    close(
        &r1["bounds"]["lyapunov"]["lambda"],
        (14.0 - 180f64.sqrt()) / (2.0 * (2.0 + 2f64.sqrt())),
        1e-9,
        "lyapunov lambda",
    );
    // Spectral convention, region 2 (eigenvalues s1 = (-5 + sqrt5)/2, s2 = (-5 - sqrt5)/2):
    // the sup of ||exp(A t)|| e^(-s1 t) is the norm of the slow spectral projector,
    // ||v|| ||w|| / |w.v| with v = (1, s1), w = (5, -s1): sqrt(41/5).
    let r2 = &v["regions"][1];
    close(
        &r2["bounds"]["spectral"]["a"],
        (41.0f64 / 5.0).sqrt(),
        1e-8,
        "spectral a",
    );
    close(
        &r2["bounds"]["spectral"]["lambda"],
        (5.0 - 5f64.sqrt()) / 2.0,
        1e-12,
        "spectral lambda",
    );
    // alpha = lambda_max([[3,1],[1,2]]) = (5 + sqrt5)/2, beta = lambda_min([[3,1],[1,1]]) = 2 - sqrt2,
    // Delta A_m = ||[[0,0],[-5,0]]||_2 = 5.
    close(&v["alpha"], (5.0 + 5f64.sqrt()) / 2.0, 1e-12, "alpha");
    close(&v["beta"], 2.0 - 2f64.sqrt(), 1e-12, "beta");
    close(&v["delta_am"], 5.0, 1e-12, "delta_am");
    // T_d = alpha (1 + kappa) ln(1 + mu Delta A_m) for each kappa, with the reported mu.
    let mu = v["bounds"]["spectral"]["mu"].as_f64().unwrap();
    for d in v["bounds"]["spectral"]["dwell_time"].as_array().unwrap() {
        let k = d["kappa"].as_f64().unwrap();
        close(
            &d["t_d"],
            (5.0 + 5f64.sqrt()) / 2.0 * (1.0 + k) * (1.0 + mu * 5.0).ln(),
            1e-12,
            "t_d",
        );
    }
    // The switch run of eq43 Case 1 changes region at t = 8.37 s and 21.00 s (the reference
    // implementation's trace): T_0 = 8.37 s, far below any T_d: the condition is not met.
    close(&v["min_dwell_in_run"], 8.37, 1e-9, "T_0");
    assert_eq!(v["theorem_condition_met"], false);
}

#[test]
fn analyze_gives_verdicts_for_an_unstable_reference_model() {
    let p = write_bad("analyze-unstable", |s| {
        s.replacen(
            "a = [[0.0, 1.0], [-5.0, -5.0]]",
            "a = [[0.0, 1.0], [5.0, -5.0]]",
            1,
        )
    });
    let o = pwlctl(&["analyze", p.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("[FAIL] reference model A_m is NOT Hurwitz"),
        "{text}"
    );
    let o = pwlctl(&["analyze", p.to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["regions"][1]["am_hurwitz"], false);
    assert!(v["run_error"].as_str().unwrap().contains("not Hurwitz"));
    // A malformed file is still an error naming the key.
    let p = write_bad("analyze-malformed", |s| s.replace("dt = 0.01", "dt = -1.0"));
    assert_clean_error(&pwlctl(&["analyze", p.to_str().unwrap()]), "simulation.dt");
}

#[test]
fn robustness_study_is_seeded_and_counts_wins() {
    let args = [
        "robustness",
        "examples/switching/eq45-case1-identifier.toml",
        "--controller",
        "pid",
        "--controller",
        "mrac",
        "--controller",
        "switch",
        "--plants",
        "6",
        "--json",
    ];
    let a = pwlctl(&args);
    assert!(a.status.success(), "{}", stderr(&a));
    let b = pwlctl(&args);
    assert_eq!(a.stdout, b.stdout, "same seed, different study");
    let v: serde_json::Value = serde_json::from_slice(&a.stdout).unwrap();
    assert_eq!(v["plants"], 6);
    assert_eq!(v["results"].as_array().unwrap().len(), 6);
    let wins: u64 = v["wins_all_states"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_u64().unwrap())
        .sum();
    assert!(wins <= 6);
    assert_clean_error(
        &pwlctl(&[
            "robustness",
            CASE1,
            "--controller",
            "pid",
            "--spread",
            "1.5",
        ]),
        "--spread",
    );
}

/// Regressions found by a review: a continuously varying reference used to make the overlay
/// plot draw a marker per sample and hang; `analyze` skips the controller checks, so it must
/// check the shapes it reads itself; `--controller` may run a kind the file's `kind` is not.
#[test]
fn review_regressions() {
    let out = tmp("compare-csv");
    let o = pwlctl(&[
        "compare",
        "examples/csv-reference-eq43.toml",
        "--controller",
        "pid",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("overlay.png").is_file());

    let p = write_bad("analyze-one-pid-region", |s| {
        let i = s.rfind("[[controller.pid.region]]").unwrap();
        let j = s[i..].find("[controller.mrac]").unwrap() + i;
        format!("{}{}", &s[..i], &s[j..])
    });
    assert_clean_error(
        &pwlctl(&["analyze", p.to_str().unwrap()]),
        "controller.pid.region",
    );

    let p = write_bad("no-mrac", |s| {
        let i = s.find("[controller.mrac]").unwrap();
        let j = s.find("[controller.switch]").unwrap();
        format!("{}{}", &s[..i], &s[j..])
    });
    let ps = p.to_str().unwrap();
    assert_clean_error(&pwlctl(&["validate", ps]), "controller.mrac");
    let out = tmp("no-mrac-run");
    let o = pwlctl(&[
        "run",
        ps,
        "--controller",
        "pid",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// A write to a full standard output is an error (exit 1), not a success.
#[test]
fn a_full_stdout_is_an_error() {
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full");
    let Ok(full) = full else {
        return; // no /dev/full on this system
    };
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_pwlctl"))
        .current_dir(root)
        .args(["validate", CASE1])
        .stdout(full)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("cannot write to standard output"),
        "{}",
        stderr(&o)
    );
}

//! The figures of `run` and `compare` on the cases of issue 13: the presets (names and units,
//! `r`, the threshold, every reference step and hand-over), a compare with a variant identical
//! to another, a diverged run and a compare of diverged variants (kept, noted, on a
//! symmetric-log axis, exit status 3), and eight states (two figures of four). Each figure is
//! written as SVG and PNG; the SVG text says what the figure explains.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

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
    let d = std::env::temp_dir().join(format!("pwlctl-figures-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Both files of `stem` exist and are not empty; returns the SVG text.
fn figure(dir: &Path, stem: &str) -> String {
    for ext in ["svg", "png"] {
        let f = dir.join(format!("{stem}.{ext}"));
        let len = std::fs::metadata(&f).map(|m| m.len()).unwrap_or(0);
        assert!(len > 0, "{} missing or empty", f.display());
    }
    std::fs::read_to_string(dir.join(format!("{stem}.svg"))).unwrap()
}

fn has(svg: &str, what: &[&str], stem: &str) {
    for w in what {
        assert!(svg.contains(w), "{stem}: `{w}` missing");
    }
}

fn run(args: &[&str], out: &Path, status: i32) {
    let mut a = args.to_vec();
    let o = out.to_str().unwrap();
    a.extend(["--out", o]);
    let r = pwlctl(&a);
    assert_eq!(
        r.status.code(),
        Some(status),
        "{args:?}: {}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(!String::from_utf8_lossy(&r.stderr).contains("panicked"));
}

#[test]
fn run_figures_of_the_presets() {
    let out = tmp("eq43");
    run(&["run", "examples/paper/eq43-case1.toml"], &out, 0);
    let s = figure(&out, "states");
    has(
        &s,
        &[
            "x1 [mm]",
            "x1: piston position [mm]",
            "x2: piston velocity [mm/s]",
            "reference r",
            "region threshold",
            "r = -1",
            "MRAC in region 1",
        ],
        "states",
    );
    has(&figure(&out, "errors"), &["e1 [mm]", "r = -1"], "errors");
    has(&figure(&out, "control"), &["u: valve command"], "control");
    has(
        &figure(&out, "params"),
        &["F1 [1/mm]", "K [1/mm]"],
        "params",
    );
    has(
        &figure(&out, "timeline"),
        &["stage, region 1", "stage, region 2"],
        "timeline",
    );
    let out = tmp("eq45");
    run(&["run", "examples/paper/eq45-case1.toml"], &out, 0);
    has(
        &figure(&out, "states"),
        &["x1: piston position [mm]"],
        "states",
    );
}

#[test]
fn compare_names_identical_variants() {
    let out = tmp("cmp45");
    run(
        &[
            "compare",
            "examples/paper/eq45-case1.toml",
            "--controller",
            "pid",
            "--controller",
            "mrac",
            "--controller",
            "switch",
        ],
        &out,
        0,
    );
    for stem in ["overlay", "states", "errors", "control"] {
        has(&figure(&out, stem), &["switch = pid (identical)"], stem);
    }
    has(
        &figure(&out, "overlay"),
        &["r = -1", "region threshold"],
        "overlay",
    );
    let p = figure(&out, "params");
    has(&p, &["mrac"], "params");
}

#[test]
fn diverged_runs_are_kept_and_noted() {
    let out = tmp("literal");
    run(&["run", "examples/readings/literal-case1.toml"], &out, 3);
    has(
        &figure(&out, "states"),
        &[
            "switch: diverged at t = 0.18 s; plotted up to its end",
            "x1: symmetric-log axis",
        ],
        "states",
    );
    let out = tmp("cmplit");
    run(
        &[
            "compare",
            "examples/readings/literal-case1.toml",
            "--controller",
            "pid",
            "--controller",
            "mrac",
            "--controller",
            "switch",
        ],
        &out,
        3,
    );
    for stem in ["overlay", "states", "errors", "control"] {
        has(
            &figure(&out, stem),
            &[
                "\npid\n",
                "\nmrac\n",
                "\nswitch\n",
                "pid: diverged at t =",
                "mrac: diverged at t =",
                "symmetric-log axis",
            ],
            stem,
        );
    }
}

#[test]
fn eight_states_make_two_figures() {
    let out = tmp("eight");
    run(&["run", "examples/eight-states.toml"], &out, 0);
    has(
        &figure(&out, "states"),
        &["(x1-x4, figure 1 of 2)"],
        "states",
    );
    has(
        &figure(&out, "states-2"),
        &["(x5-x8, figure 2 of 2)"],
        "states-2",
    );
    figure(&out, "errors");
    figure(&out, "errors-2");
    has(
        &figure(&out, "params-3"),
        &["F7-K, figure 3 of 3"],
        "params-3",
    );
}

//! End-to-end tests of `pwlctl sweep` (and `run --index`, `robustness --out`): the example
//! studies run; `--jobs 1`, `--jobs 2` and merged shards give the same runs.csv; a rerun
//! reproduces its row; a diverging point is recorded; progress only on a terminal.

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
    let d = std::env::temp_dir().join(format!("pwlctl-sweep-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A small Monte Carlo over the eq45 identifier example, shortened to 4 s: a grid of two
/// masses, two samples of a uniform damping and of the plant's last row, three variants
/// (2 x 2 x 3 = 12 runs).
fn small_study(dir: &Path) -> PathBuf {
    let p = dir.join("small.toml");
    let sc = root().join("examples/switching/eq45-case1-identifier.toml");
    std::fs::write(
        &p,
        format!(
            r#"
scenario = "{}"
variants = ["pid", "mrac", "switch"]
seed = 5
samples = 2
[[param]]
key = "simulation.t_end"
values = [4.0]
[[param]]
key = "plant.parameters.m"
values = [0.8, 1.2]
[[param]]
key = "plant.parameters.mu"
uniform = [18.0, 22.0]
[[param]]
matrix = "last_row"
percent = 10
"#,
            s(&sc).replace('\\', "/")
        ),
    )
    .unwrap();
    p
}

fn csv(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("runs.csv")).unwrap()
}

/// The CSV's rows sorted by their index (first cell), the header first.
fn sorted(text: &str) -> Vec<String> {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let header = lines.remove(0);
    lines.sort_by_key(|l| l.split(',').next().unwrap().parse::<usize>().unwrap());
    lines.insert(0, header);
    lines
}

#[test]
fn jobs_and_merged_shards_give_the_same_runs() {
    let d = tmp("shards");
    let st = small_study(&d);
    let (j1, j2) = (d.join("j1"), d.join("j2"));
    ok(&pwlctl(&["sweep", s(&st), "--jobs", "1", "--out", s(&j1)]));
    ok(&pwlctl(&["sweep", s(&st), "--jobs", "2", "--out", s(&j2)]));
    let a = csv(&j1);
    assert_eq!(a.lines().count(), 13, "{a}");
    assert_eq!(sorted(&a), sorted(&csv(&j2)));
    // Two shards and their merge.
    let (s0, s1, m) = (d.join("s0"), d.join("s1"), d.join("merged"));
    ok(&pwlctl(&[
        "sweep",
        s(&st),
        "--shard",
        "0/2",
        "--out",
        s(&s0),
    ]));
    ok(&pwlctl(&[
        "sweep",
        s(&st),
        "--shard",
        "1/2",
        "--out",
        s(&s1),
    ]));
    let shard0 = csv(&s0);
    assert_eq!(shard0.lines().count(), 7);
    assert!(
        shard0
            .lines()
            .skip(1)
            .all(|l| l.split(',').next().unwrap().parse::<usize>().unwrap() % 2 == 0)
    );
    ok(&pwlctl(&[
        "sweep",
        "--merge",
        s(&s1),
        s(&s0),
        "--out",
        s(&m),
    ]));
    assert_eq!(sorted(&a), sorted(&csv(&m)));
    // The same summary and figures as the unsharded run.
    let strip = |p: &Path| {
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(p.join("study.json")).unwrap()).unwrap();
        v["study_file"] = serde_json::Value::Null;
        // The provenance names the command line and the study file as given, which differ;
        // the files' hashes do not.
        assert_eq!(
            v["provenance"]["study"]["sha256"].as_str().map(str::len),
            Some(64)
        );
        v["provenance"]["command"] = serde_json::Value::Null;
        v["provenance"]["study"]["path"] = serde_json::Value::Null;
        v
    };
    assert_eq!(strip(&j1), strip(&m));
    for f in [
        "boxplots.png",
        "metric_vs_plant.parameters.m.svg",
        "best_worst_switch.png",
    ] {
        assert!(m.join(f).is_file(), "{f} missing from the merge");
        assert!(j1.join(f).is_file(), "{f} missing");
    }
    // A merge with a shard missing is refused, naming what is missing.
    let o = pwlctl(&["sweep", "--merge", s(&s0), "--out", s(&d.join("bad"))]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing"));
}

#[test]
fn a_rerun_reproduces_its_row() {
    let d = tmp("rerun");
    let st = small_study(&d);
    let all = d.join("all");
    ok(&pwlctl(&["sweep", s(&st), "--out", s(&all)]));
    let text = csv(&all);
    for i in [5usize, 10] {
        let r = d.join(format!("run{i}"));
        let exported = d.join(format!("run{i}.toml"));
        ok(&pwlctl(&[
            "sweep",
            s(&st),
            "--rerun",
            &i.to_string(),
            "--out",
            s(&r),
            "--export-scenario",
            s(&exported),
        ]));
        let row = std::fs::read_to_string(r.join("row.csv")).unwrap();
        let want = text.lines().nth(i + 1).unwrap();
        assert_eq!(row.lines().nth(1).unwrap(), want, "run {i}");
        assert_eq!(row.lines().next(), text.lines().next());
        for f in ["trace.csv", "summary.json", "states.png"] {
            assert!(r.join(f).is_file(), "{f}");
        }
        // `run STUDY --index I` is the same rerun.
        let r2 = d.join(format!("index{i}"));
        ok(&pwlctl(&[
            "run",
            s(&st),
            "--index",
            &i.to_string(),
            "--out",
            s(&r2),
        ]));
        assert_eq!(
            std::fs::read_to_string(r2.join("row.csv")).unwrap(),
            row,
            "run --index {i}"
        );
        // The exported scenario runs to the same whole-run MSE (summary.json of `run`).
        let r3 = d.join(format!("exported{i}"));
        ok(&pwlctl(&["run", s(&exported), "--out", s(&r3), "--json"]));
        let a: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(r.join("summary.json")).unwrap())
                .unwrap();
        let b: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(r3.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(a["metrics"], b["metrics"], "exported run {i}");
    }
    let o = pwlctl(&["sweep", s(&st), "--rerun", "12"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("runs 0 to 11"));
}

#[test]
fn a_diverging_point_is_recorded_and_the_study_completes() {
    let d = tmp("diverge");
    let p = d.join("div.toml");
    std::fs::write(
        &p,
        format!(
            r#"
scenario = "{}"
variants = ["mrac"]
[[param]]
key = "simulation.t_end"
values = [4.0]
[[param]]
name = "R"
keys = ["controller.mrac.region[0].gamma_f", "controller.mrac.region[0].gamma_k", "controller.mrac.region[1].gamma_f", "controller.mrac.region[1].gamma_k"]
values = [1.0, 1e6, 3.0]
"#,
            s(&root().join("examples/paper/eq43-case1.toml")).replace('\\', "/")
        ),
    )
    .unwrap();
    let out = d.join("out");
    let o = pwlctl(&["sweep", s(&p), "--out", s(&out), "--json"]);
    ok(&o);
    let text = csv(&out);
    let status: Vec<&str> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(8).unwrap())
        .collect();
    assert_eq!(status, ["completed", "diverged", "completed"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["variants"][0]["failures"], 1);
    assert_eq!(v["variants"][0]["completed"], 2);
}

#[test]
fn progress_on_a_terminal_only() {
    let d = tmp("progress");
    let st = small_study(&d);
    // In a pipe: no progress bar on stderr.
    let o = pwlctl(&["sweep", s(&st), "--out", s(&d.join("pipe"))]);
    ok(&o);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("ETA"));
    // On a terminal (util-linux `script` gives the command a pseudo-terminal): the bar, with its
    // rate and ETA.
    let cmd = format!(
        "{} sweep {} --out {}",
        env!("CARGO_BIN_EXE_pwlctl"),
        s(&st),
        s(&d.join("tty"))
    );
    let o = Command::new("script")
        .args(["-qec", &cmd, "/dev/null"])
        .current_dir(root())
        .output()
        .expect("`script` (util-linux) is needed for this test");
    let all = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{all}");
    assert!(all.contains("12/12 runs"), "{all}");
    assert!(all.contains("ETA"), "{all}");
}

#[test]
fn the_example_studies_run() {
    // One run in 40 of each example (shard 0/40) in this debug build; the whole examples are
    // run in release for docs/studies.md.
    for f in [
        "eq43-switch-eps-R",
        "eq45-identifier-monte-carlo",
        "hydraulic-mass",
    ] {
        let out = tmp(&format!("example-{f}"));
        let o = pwlctl(&[
            "sweep",
            &format!("examples/studies/{f}.toml"),
            "--shard",
            "0/40",
            "--out",
            s(&out),
            "--json",
        ]);
        let text = ok(&o);
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["shard"], "0/40", "{f}");
        let rows = csv(&out);
        assert!(rows.lines().count() > 1, "{f}: no rows");
        assert!(
            rows.lines().skip(1).all(|l| l.contains(",completed,")),
            "{f}: {rows}"
        );
    }
}

#[test]
fn robustness_is_a_preset_of_sweep() {
    let out = tmp("robustness");
    let o = pwlctl(&[
        "robustness",
        "examples/switching/eq45-case1-identifier.toml",
        "--controller",
        "pid",
        "--controller",
        "switch",
        "--plants",
        "3",
        "--out",
        s(&out),
    ]);
    let text = ok(&o);
    // Every state has a column of the table.
    assert!(
        text.contains("median MSE x1") && text.contains("median MSE x2"),
        "{text}"
    );
    let rows = csv(&out);
    assert_eq!(rows.lines().count(), 7);
    let header = rows.lines().next().unwrap();
    assert!(header.contains("plant.region[1].a[1][0]"), "{header}");
    assert!(out.join("study.json").is_file());
    assert!(out.join("boxplots.svg").is_file());
}

#[test]
fn sweep_errors_are_one_line() {
    let d = tmp("errors");
    let p = d.join("bad.toml");
    std::fs::write(&p, "variants = [\"pid\"]\n").unwrap();
    for (args, name) in [
        (vec!["sweep", s(&p)], "scenario"),
        (
            vec![
                "sweep",
                "examples/studies/hydraulic-mass.toml",
                "--shard",
                "3/2",
            ],
            "--shard",
        ),
        (
            vec![
                "sweep",
                "examples/studies/hydraulic-mass.toml",
                "--jobs",
                "0",
                "--out",
                s(&d),
            ],
            "--jobs",
        ),
    ] {
        let o = pwlctl(&args);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?}");
        assert!(!e.contains("panicked"), "{e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{e}");
        assert!(e.contains(name), "{e}");
    }
}

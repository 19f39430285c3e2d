//! Output folders a user can trust (the manifest: a rerun removes its own earlier files, never
//! a file pwlctl did not write), input files that cannot hang or exhaust memory, scenario names
//! that cannot name a folder elsewhere, and the command line's rough edges (variants for `run`,
//! short options, negative numbers, duplicate variants, help examples, plurals).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeSet;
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
    let d = std::env::temp_dir().join(format!("pwlctl-files-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn ok(o: &Output) {
    assert!(o.status.success(), "failed: {}", stderr(o));
}

/// An error is one line on stderr, names what it must name, exits 1, never panics.
fn assert_clean_error(o: &Output, must_name: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(1), "expected exit 1; stderr: {e}");
    assert!(!e.contains("panicked"), "panic: {e}");
    assert_eq!(e.trim_end().lines().count(), 1, "not one line: {e}");
    for m in must_name {
        assert!(e.contains(m), "does not name `{m}`: {e}");
    }
}

const CASE1: &str = "examples/paper/eq43-case1.toml";
const MANIFEST: &str = ".pwlctl-manifest.json";

/// The files of `dir` (recursively, `/`-separated), the manifest left out.
fn files(dir: &Path) -> BTreeSet<String> {
    fn walk(d: &Path, prefix: &str, out: &mut BTreeSet<String>) {
        for e in std::fs::read_dir(d).unwrap() {
            let e = e.unwrap();
            let name = e.file_name().to_string_lossy().into_owned();
            let rel = if prefix.is_empty() {
                name
            } else {
                format!("{prefix}/{name}")
            };
            if e.file_type().unwrap().is_dir() {
                walk(&e.path(), &rel, out);
            } else if rel != MANIFEST {
                out.insert(rel);
            }
        }
    }
    let mut out = BTreeSet::new();
    walk(dir, "", &mut out);
    out
}

/// The files listed in `dir`'s manifest.
fn manifest(dir: &Path) -> BTreeSet<String> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(MANIFEST)).unwrap()).unwrap();
    v["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap().to_string())
        .collect()
}

/// The case 1 scenario with its text edited, in a temporary folder.
fn edited(name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(root().join(CASE1)).unwrap();
    let d = tmp(name);
    let p = d.join(format!("{name}.toml"));
    std::fs::write(&p, edit(text)).unwrap();
    p
}

#[test]
fn compare_rerun_removes_its_earlier_variants_and_nothing_else() {
    let out = tmp("compare-rerun");
    std::fs::write(out.join("notes.txt"), "my notes").unwrap();
    let first = ["pid", "mrac", "mrac:R=10"];
    let mut args = vec!["compare", CASE1, "-o", s(&out)];
    for v in first {
        args.extend(["-c", v]);
    }
    ok(&pwlctl(&args));
    assert!(out.join("mrac_R_10.csv").is_file());
    assert_eq!(manifest(&out), {
        let mut f = files(&out);
        f.remove("notes.txt");
        f
    });
    // The staging folder of an interrupted pwlctl (a pid above Linux's largest, 2^22).
    #[cfg(target_os = "linux")]
    {
        let stale = out.join(".pwlctl-staging-4000000000");
        std::fs::create_dir_all(&stale).unwrap();
        std::fs::write(stale.join("pid.csv"), "partial").unwrap();
    }
    // The second comparison into the same folder: mrac and mrac:R=10 are not written again.
    let o = pwlctl(&["compare", CASE1, "-o", s(&out), "-c", "pid", "-c", "switch"]);
    ok(&o);
    for gone in ["mrac.csv", "mrac_R_10.csv"] {
        assert!(
            !out.join(gone).exists(),
            "{gone} of the earlier run is left"
        );
    }
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "my notes"
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    let listed: BTreeSet<String> = doc["variants"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| format!("{}.csv", v["variant"].as_str().unwrap()))
        .collect();
    let csvs: BTreeSet<String> = files(&out)
        .into_iter()
        .filter(|f| f.ends_with(".csv"))
        .collect();
    assert_eq!(listed, csvs, "the CSVs are the variants of compare.json");
    let mut theirs = files(&out);
    theirs.remove("notes.txt");
    assert_eq!(manifest(&out), theirs);
    // No staging folder or temporary file is left (on Linux, not even the stale one).
    let hidden: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.') && n != MANIFEST)
        .collect();
    assert!(hidden.is_empty(), "left behind: {hidden:?}");
    // The message names what was written.
    assert!(stdout(&o).contains("pid.csv"), "{}", stdout(&o));
}

#[test]
fn run_refuses_to_replace_a_file_it_did_not_write() {
    let out = tmp("run-foreign");
    std::fs::write(out.join("trace.csv"), "mine\n").unwrap();
    let o = pwlctl(&["run", CASE1, "-o", s(&out)]);
    assert_clean_error(&o, &["trace.csv", "--force"]);
    assert_eq!(
        std::fs::read_to_string(out.join("trace.csv")).unwrap(),
        "mine\n"
    );
    // Refused before the run: nothing else was written.
    assert_eq!(
        std::fs::read_dir(&out).unwrap().count(),
        1,
        "only the user's file"
    );
    // With --force it is replaced and from then on pwlctl's.
    ok(&pwlctl(&["run", CASE1, "-o", s(&out), "--force"]));
    assert!(
        std::fs::read_to_string(out.join("trace.csv"))
            .unwrap()
            .starts_with("t,")
    );
    assert!(manifest(&out).contains("trace.csv"));
    ok(&pwlctl(&["run", CASE1, "-o", s(&out)]));
}

#[test]
fn a_foreign_figure_is_refused_before_anything_is_replaced() {
    let out = tmp("run-foreign-figure");
    ok(&pwlctl(&["run", CASE1, "-o", s(&out)]));
    let before = std::fs::read(out.join("summary.json")).unwrap();
    // Not in the manifest: a file of the user's with a figure's name.
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join(MANIFEST)).unwrap()).unwrap();
    m["files"]
        .as_array_mut()
        .unwrap()
        .retain(|f| f != "states.png");
    std::fs::write(out.join(MANIFEST), m.to_string()).unwrap();
    std::fs::write(out.join("states.png"), "my picture").unwrap();
    let o = pwlctl(&["run", CASE1, "-o", s(&out), "-c", "pid"]);
    assert_clean_error(&o, &["states.png", "--force"]);
    assert_eq!(
        std::fs::read_to_string(out.join("states.png")).unwrap(),
        "my picture"
    );
    assert_eq!(
        std::fs::read(out.join("summary.json")).unwrap(),
        before,
        "the earlier summary is kept whole"
    );
}

#[test]
fn a_run_without_samples_or_trace_removes_what_no_longer_matches() {
    let out = tmp("run-empty");
    ok(&pwlctl(&["run", CASE1, "-o", s(&out)]));
    assert!(out.join("states.png").is_file());
    // --no-trace: the earlier trace would not match the new summary.
    ok(&pwlctl(&["run", CASE1, "-o", s(&out), "--no-trace"]));
    assert!(!out.join("trace.csv").exists());
    assert!(out.join("states.png").is_file());
    // x(0) = 0 in the gap between x1 <= -1 and x1 >= 1: the run stops with no sample.
    let gap = edited("gap", |t| {
        t.replace(
            "kind = \"threshold\"\nstate = 1\nvalue = 0.1\n",
            "kind = \"polyhedra\"\n[[regions.region]]\nhalfspace = [{ row = [1.0, 0.0], rhs = -1.0 }]\n\
             [[regions.region]]\nhalfspace = [{ row = [-1.0, 0.0], rhs = -1.0 }]\n",
        )
    });
    let o = pwlctl(&["run", s(&gap), "-o", s(&out)]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let left = files(&out);
    assert!(
        left.iter()
            .all(|f| !f.ends_with(".png") && !f.ends_with(".svg")),
        "earlier plots left: {left:?}"
    );
    assert!(!stdout(&o).contains("figure"), "{}", stdout(&o));
    assert_eq!(manifest(&out), left);
}

#[test]
fn a_manifest_cannot_make_pwlctl_remove_a_file_elsewhere() {
    let d = tmp("manifest-escape");
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(d.join("victim.txt"), "keep").unwrap();
    let abs = d.join("victim.txt");
    let doc = serde_json::json!({ "files": ["../victim.txt", s(&abs), "trace.csv"] });
    std::fs::write(out.join(MANIFEST), doc.to_string()).unwrap();
    ok(&pwlctl(&["run", CASE1, "-o", s(&out)]));
    assert_eq!(std::fs::read_to_string(&abs).unwrap(), "keep");
    // A manifest that is not one is refused unless --force.
    std::fs::write(out.join(MANIFEST), "not json").unwrap();
    assert_clean_error(
        &pwlctl(&["run", CASE1, "-o", s(&out)]),
        &[MANIFEST, "--force"],
    );
    ok(&pwlctl(&["run", CASE1, "-o", s(&out), "--force"]));
    assert_eq!(manifest(&out), files(&out));
}

#[test]
fn studies_and_reproduce_keep_a_manifest_and_refuse_foreign_files() {
    let out = tmp("robustness");
    let args = |o: &Path| {
        vec![
            "robustness".to_string(),
            CASE1.into(),
            "-c".into(),
            "pid".into(),
            "-c".into(),
            "mrac".into(),
            "-n".into(),
            "2".into(),
            "-o".into(),
            s(o).into(),
        ]
    };
    let a = args(&out);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    ok(&pwlctl(&a));
    let m = manifest(&out);
    assert!(m.contains("runs.csv") && m.contains("study.json"), "{m:?}");
    assert_eq!(m, files(&out));
    // A user's runs.csv in another folder: refused before the study runs.
    let other = tmp("robustness-foreign");
    std::fs::write(other.join("runs.csv"), "mine").unwrap();
    let a = args(&other);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    assert_clean_error(&pwlctl(&a), &["runs.csv", "--force"]);
    assert!(!other.join("study.json").exists());

    let study = tmp("sweep-foreign");
    std::fs::write(study.join("study.json"), "mine").unwrap();
    assert_clean_error(
        &pwlctl(&[
            "sweep",
            "examples/studies/eq43-switch-eps-R.toml",
            "-o",
            s(&study),
        ]),
        &["study.json", "--force"],
    );

    let rep = tmp("reproduce-foreign");
    std::fs::write(rep.join("tables.json"), "mine").unwrap();
    assert_clean_error(
        &pwlctl(&["reproduce", "--preset", "eq43", "-o", s(&rep)]),
        &["tables.json", "--force"],
    );
    assert_eq!(
        std::fs::read_to_string(rep.join("tables.json")).unwrap(),
        "mine"
    );
}

#[test]
fn a_scenario_or_study_name_cannot_leave_the_output_folder() {
    for bad in ["../../../x", "a/b", "..", "", ".hidden"] {
        let p = edited("bad-name", |t| {
            t.replace("name = \"eq43-case1\"", &format!("name = \"{bad}\""))
        });
        for cmd in ["validate", "run"] {
            assert_clean_error(&pwlctl(&[cmd, s(&p)]), &["name", "output folder"]);
        }
    }
    let d = tmp("bad-study-name");
    let study = d.join("s.toml");
    std::fs::write(
        &study,
        format!(
            "name = \"../up\"\nscenario = \"{}\"\nvariants = [\"pid\"]\n\
             [[param]]\nkey = \"controller.switch.eps\"\nvalues = [0.1]\n",
            s(&root().join(CASE1))
        ),
    )
    .unwrap();
    assert_clean_error(
        &pwlctl(&["sweep", s(&study), "-o", s(&d.join("out"))]),
        &["name", "output folder"],
    );
    assert!(!d.join("out").exists());
}

/// A CSV reference that is not a regular file of at most 256 MiB is refused by name, at once.
#[test]
fn a_csv_reference_must_be_a_bounded_regular_file() {
    let d = tmp("csv-ref");
    let big = d.join("big.csv");
    // A sparse file one byte over the limit: refused from its size, never read.
    std::fs::File::create(&big)
        .unwrap()
        .set_len((256 << 20) + 1)
        .unwrap();
    let mut cases: Vec<(PathBuf, &str)> = vec![
        (big, "more than the limit of 256 MiB"),
        (d.clone(), "a directory"),
    ];
    #[cfg(unix)]
    {
        let fifo = d.join("fifo.csv");
        let st = Command::new("mkfifo").arg(&fifo).status().unwrap();
        assert!(st.success());
        cases.push((fifo, "not a regular file"));
        cases.push((PathBuf::from("/dev/zero"), "not a regular file"));
    }
    let text = std::fs::read_to_string(root().join("examples/csv-reference-eq43.toml")).unwrap();
    for (path, why) in cases {
        let sc = d.join("sc.toml");
        std::fs::write(
            &sc,
            text.replace(
                "path = \"data/staircase.csv\"",
                &format!("path = \"{}\"", s(&path)),
            ),
        )
        .unwrap();
        let start = std::time::Instant::now();
        let o = pwlctl(&["validate", s(&sc)]);
        assert_clean_error(&o, &["reference.path", s(&path), why]);
        // Not a speed test: a FIFO blocks forever and /dev/zero never ends if they are read.
        assert!(
            start.elapsed().as_secs() < 60,
            "{}: took too long",
            s(&path)
        );
    }
    // The scenario file itself, too.
    #[cfg(unix)]
    assert_clean_error(
        &pwlctl(&["validate", "/dev/zero"]),
        &["/dev/zero", "not a regular file"],
    );
}

#[test]
fn run_takes_a_variant_like_compare() {
    let d = tmp("run-variant");
    let cmp = d.join("cmp");
    ok(&pwlctl(&[
        "compare",
        CASE1,
        "-c",
        "mrac:R=10",
        "-c",
        "switch:identifier",
        "-o",
        s(&cmp),
    ]));
    for (variant, file) in [
        ("mrac:R=10", "mrac_R_10.csv"),
        ("switch:identifier", "switch_identifier.csv"),
    ] {
        let out = d.join(file);
        let o = pwlctl(&[
            "run",
            CASE1,
            "--controller",
            variant,
            "-o",
            s(&out),
            "--json",
        ]);
        ok(&o);
        let sum: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
        assert_eq!(sum["controller"], variant.split(':').next().unwrap());
        // The same simulation as compare's variant: the same trace, byte for byte.
        assert!(
            std::fs::read(out.join("trace.csv")).unwrap() == std::fs::read(cmp.join(file)).unwrap(),
            "{variant}: run and compare traces differ"
        );
    }
    // The identifier variant differs from the file's default criterion (`paper`).
    let plain = d.join("plain");
    ok(&pwlctl(&["run", CASE1, "-o", s(&plain)]));
    assert!(
        std::fs::read(plain.join("trace.csv")).unwrap()
            != std::fs::read(cmp.join("switch_identifier.csv")).unwrap()
    );
    assert_clean_error(
        &pwlctl(&["run", CASE1, "-c", "switch:nope", "-o", s(&d.join("x"))]),
        &["switch:nope", "unknown criterion"],
    );
}

#[test]
fn compare_refuses_a_variant_given_twice() {
    let out = tmp("compare-twice");
    let o = pwlctl(&["compare", CASE1, "-c", "pid", "-c", "pid", "-o", s(&out)]);
    assert_clean_error(&o, &["pid", "twice"]);
    let o = pwlctl(&[
        "compare",
        CASE1,
        "-c",
        "mrac:R=10",
        "-c",
        "mrac:R_10",
        "-o",
        s(&out),
    ]);
    assert_clean_error(&o, &["mrac_R_10.csv"]);
    assert_eq!(
        std::fs::read_dir(&out).unwrap().count(),
        0,
        "nothing written"
    );
}

#[test]
fn negative_numbers_reach_the_check_that_names_them() {
    let o = pwlctl(&[
        "robustness",
        CASE1,
        "-c",
        "pid",
        "-c",
        "mrac",
        "--spread",
        "-0.1",
    ]);
    assert_clean_error(&o, &["--spread", "[0, 1)", "-0.1"]);
    assert!(!stderr(&o).contains("unexpected argument"));
    // A negative count is a usage error (2) naming the option and the value.
    for (opt, v) in [("--plants", "-3"), ("--seed", "-1")] {
        let o = pwlctl(&["robustness", CASE1, "-c", "pid", "-c", "mrac", opt, v]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let e = stderr(&o);
        assert!(
            e.contains(&format!("invalid value '{v}' for '{opt}")),
            "{e}"
        );
    }
}

#[test]
fn help_lists_every_command_with_examples_and_short_options() {
    let o = pwlctl(&["--help"]);
    ok(&o);
    let h = stdout(&o);
    for cmd in [
        "reproduce",
        "run",
        "compare",
        "robustness",
        "sweep",
        "analyze",
        "export-fmu",
        "linearize",
        "validate",
    ] {
        assert!(
            h.contains(&format!("  {cmd}")),
            "--help lists no {cmd}: {h}"
        );
        let sub = pwlctl(&[cmd, "--help"]);
        ok(&sub);
        assert!(
            stdout(&sub).contains(&format!("pwlctl {cmd}")) && stdout(&sub).contains("Example"),
            "{cmd} --help has no example"
        );
    }
    // The summary line (the first of --help) names robustness among the commands.
    assert!(h.lines().next().unwrap_or("").contains("robustness"), "{h}");
    assert!(h.contains("Example") && h.contains(MANIFEST), "{h}");
    let run = stdout(&pwlctl(&["run", "--help"]));
    for short in ["-o, --out", "-c, --controller", "-f, --force"] {
        assert!(run.contains(short), "run --help has no {short}: {run}");
    }
}

#[test]
fn printed_counts_agree_in_number() {
    // One state, one region: `1 state, 1 region`, never `1 states`.
    let d = tmp("one-state");
    let p = d.join("one.toml");
    std::fs::write(
        &p,
        r#"
[plant]
kind = "matrices"
[[plant.region]]
a = [[-2.0]]
b = [3.0]
[regions]
kind = "single"
[reference_model]
[[reference_model.region]]
a = [[-1.0]]
b = [1.0]
[controller]
kind = "mrac"
[[controller.mrac.region]]
# A^T P + P A = -1 with A = -1: -2 p = -1, p = 0.5.
p = [[0.5]]
[reference]
kind = "constant"
value = 1.0
[simulation]
solver = "sampled"
dt = 0.01
t_end = 1.0
"#,
    )
    .unwrap();
    for cmd in ["validate", "analyze"] {
        let o = pwlctl(&[cmd, s(&p)]);
        let text = stdout(&o);
        assert!(text.contains("1 state, 1 region"), "{cmd}: {text}");
        assert!(!text.contains("1 states") && !text.contains("1 regions"));
    }
}

/// A run killed part way (as by SIGKILL, harsher than SIGTERM) leaves the folder's earlier run
/// whole: its trace and summary byte for byte, no truncated file under a final name; the next
/// run into the folder cleans the interrupted one's staging folder up (on Linux).
#[test]
fn a_killed_run_leaves_the_earlier_run_whole() {
    let out = tmp("killed");
    ok(&pwlctl(&["run", CASE1, "-o", s(&out)]));
    let trace = std::fs::read(out.join("trace.csv")).unwrap();
    let summary = std::fs::read(out.join("summary.json")).unwrap();
    // 10^7 samples: far longer than the test waits.
    let long = edited("killed-long", |t| {
        t.replace("t_end = 40.0", "t_end = 100000.0")
    });
    let mut child = Command::new(env!("CARGO_BIN_EXE_pwlctl"))
        .args(["run", s(&long), "-o", s(&out)])
        .current_dir(root())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let stage = out.join(format!(".pwlctl-staging-{}", child.id()));
    let partial = stage.join(format!(".trace.csv.partial-{}", child.id()));
    let start = std::time::Instant::now();
    while std::fs::metadata(&partial).map_or(true, |m| m.len() < 100_000) {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the long run ended before it was killed"
        );
        assert!(start.elapsed().as_secs() < 120, "no partial trace appeared");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(std::fs::read(out.join("trace.csv")).unwrap() == trace);
    assert!(std::fs::read(out.join("summary.json")).unwrap() == summary);
    assert!(stage.exists(), "the interrupted run's staging folder");
    ok(&pwlctl(&["run", CASE1, "-o", s(&out), "-c", "pid"]));
    #[cfg(target_os = "linux")]
    {
        assert!(!stage.exists(), "the stale staging folder is removed");
        assert_eq!(manifest(&out), files(&out));
    }
}

//! `pil.json` carries the `provenance` object of every pwlctl JSON output: the scenario file as
//! given with the SHA-256 of its bytes, the solver that ran, `dt`, `t_end`, the precision and the
//! command line. No QEMU: the "target" of the run is the host's own `f32` controller (as in
//! `lockstep.rs`), which is all `PilRun::write_with_provenance` needs. The run of the real tool
//! under QEMU is the ignored test at the end (`cargo test -p pwlctl-pil -- --ignored`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use approx::assert_relative_eq;
use pwlctl_core::block::Method;
use pwlctl_pil::closed_loop::run_loop;
use pwlctl_pil::run::{HostF32Comparison, Lockstep, PilRun, StackReport};
use pwlctl_pil::target::{Hello, Sizes};
use pwlctl_sim::build;
use pwlctl_sim::scenario::{ControllerKind, Scenario};
use pwlctl_studies::output::Provenance;
use serde_json::Value;

/// `examples/sine-eq45.toml` cut to its essentials and to 0.5 s (50 steps), written byte for
/// byte into the test's folder, so that its hash is known.
const SCENARIO: &str = r#"name = "pil-provenance"

[plant]
kind = "hydraulic"
reading = "eq45"

[regions]
kind = "threshold"
state = 1
value = 0.1

[reference_model]
[[reference_model.region]]
a = [[0.0, 1.0], [-10.0, -5.0]]
b = [0.0, 2.0]
[[reference_model.region]]
a = [[0.0, 1.0], [-5.0, -5.0]]
b = [0.0, 2.0]

[controller]
kind = "mrac"

[controller.mrac]
bounds = [-100.0, 100.0]
[[controller.mrac.region]]
p = [[3.0, 1.0], [1.0, 1.0]]
gamma_f = 10.0
gamma_k = 10.0
[[controller.mrac.region]]
p = [[3.0, 1.0], [1.0, 2.0]]
gamma_f = 10.0
gamma_k = 10.0

[reference]
kind = "sine"
amplitude = 1.0
frequency = 0.1

[simulation]
solver = "sampled"
method = "rk4"
substeps = 10
dt = 0.01
t_end = 0.5
"#;

/// SHA-256 of [`SCENARIO`]'s bytes, from coreutils (`sha256sum` of the text written to a file,
/// an implementation independent of the `sha2` crate the provenance uses).
const SCENARIO_SHA256: &str = "4208ca02412e5be85e812546833776a72305e0e87347237dd5166ccde23cbb33";

/// `dt` and `t_end` of [`SCENARIO`]; 50 samples of 0.01 s, so `t_end` is on the grid.
const DT: f64 = 0.01;
const T_END: f64 = 0.5;
/// Relative tolerance of a time recomputed as `steps * dt` (one rounding).
const GRID: f64 = 1e-15;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pwlctl-pil-prov-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A `PilRun` whose "target" is the host's `f32` MRAC itself (the figures of the emulator are
/// zeros: nothing here reads them).
fn host_run(sc: &Scenario) -> PilRun {
    let host = || build::sampled_controller::<f32>(sc, ControllerKind::Mrac, Method::Rk4).unwrap();
    let mut target = host();
    let mut ls = Lockstep::new(target.as_mut(), host());
    let run = run_loop::<f32>(sc, &mut ls).unwrap();
    let sizes = Sizes { n: 2, l: 2, h: 1 };
    PilRun {
        scenario: sc.name.clone(),
        controller: ControllerKind::Mrac,
        sizes,
        elf: PathBuf::from("none.elf"),
        footprint: None,
        config_bytes: 0,
        controller_bytes: 0,
        status: run.status.clone(),
        refusal: None,
        instructions_per_step: vec![0; run.trace.len()],
        counter: Hello {
            sizes,
            instructions_per_tick: 0,
            overhead: 0,
            check_counted: 0,
            check_true: 0,
        },
        instructions: None,
        stack: StackReport {
            stack_step: 0,
            stack_config: 0,
            stack_size: 0,
            steps: 0,
        },
        host_f32: HostF32Comparison {
            samples: ls.k,
            mismatches: ls.mismatches,
            first: ls.first.clone(),
            closed_loop_identical: true,
        },
        vs_f64: None,
        trace: run.trace,
        wall_s: 0.0,
    }
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// The provenance of `pil.json` names the scenario file with its hash and the settings that ran.
fn check_provenance(prov: &Value, scenario: &str, command: &[String]) {
    assert_eq!(prov["pwlctl_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(prov["scenario"]["path"], scenario);
    assert_eq!(prov["scenario"]["sha256"], SCENARIO_SHA256);
    assert_eq!(prov["study"], Value::Null);
    assert_eq!(prov["solver"]["name"], "sampled");
    assert_eq!(prov["solver"]["substeps"], 10);
    assert_relative_eq!(prov["dt"].as_f64().unwrap(), DT, max_relative = GRID);
    assert_relative_eq!(prov["t_end"].as_f64().unwrap(), T_END, max_relative = GRID);
    assert_eq!(prov["precision"], "f64");
    let got: Vec<String> = prov["command"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    assert_eq!(got, command);
}

#[test]
fn pil_json_has_the_provenance_and_everything_else_unchanged() {
    let dir = tmp("write");
    let file = dir.join("scenario.toml");
    std::fs::write(&file, SCENARIO).unwrap();
    let path = file.to_str().unwrap().to_string();
    let sc = Scenario::load(&file).unwrap();
    let run = host_run(&sc);
    // 50 samples of 0.01 s: t_0 = 0 to t_50 = 0.5.
    assert_eq!(run.trace.len(), 51);

    let command: Vec<String> = ["pwlctl-pil", path.as_str(), "--out", "x"]
        .iter()
        .map(|s| (*s).to_string())
        .collect();
    let prov = Provenance::of(&sc, Some(command.clone()));
    let with = dir.join("with");
    let without = dir.join("without");
    run.write_with_provenance(&with, &prov).unwrap();
    run.write(&without).unwrap();

    let mut doc = read_json(&with.join("pil.json"));
    check_provenance(&doc["provenance"], &path, &command);
    // Without its provenance, pil.json is the document `write` gives, and the CSVs are the same
    // bytes.
    doc.as_object_mut().unwrap().remove("provenance");
    assert_eq!(doc, read_json(&without.join("pil.json")));
    assert!(
        read_json(&without.join("pil.json"))
            .get("provenance")
            .is_none()
    );
    for f in ["trace.csv", "instructions.csv"] {
        assert_eq!(
            std::fs::read(with.join(f)).unwrap(),
            std::fs::read(without.join(f)).unwrap(),
            "{f}"
        );
    }
    // The in-memory document is the file's.
    assert_eq!(
        run.json_with_provenance(&prov).unwrap(),
        read_json(&with.join("pil.json"))
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The real tool: builds the firmware, runs it under QEMU (`qemu-system-arm`, or
/// `PWLCTL_QEMU`), and writes `pil.json` with the provenance of its own command line. Needs the
/// emulator and the `thumbv7em-none-eabihf` target, so it is not part of a plain `cargo test`.
#[test]
#[ignore = "needs qemu-system-arm and the thumbv7em-none-eabihf target (cargo test -p pwlctl-pil -- --ignored)"]
fn the_tool_writes_pil_json_with_its_command_line() {
    let dir = tmp("tool");
    let file = dir.join("scenario.toml");
    std::fs::write(&file, SCENARIO).unwrap();
    let out = dir.join("out");
    let exe = env!("CARGO_BIN_EXE_pwlctl-pil");
    let args = [
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--check",
    ];
    let o = std::process::Command::new(exe).args(args).output().unwrap();
    assert!(
        o.status.success(),
        "pwlctl-pil failed: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let doc = read_json(&out.join("pil.json"));
    let mut command = vec![exe.to_string()];
    command.extend(args.iter().map(|s| (*s).to_string()));
    check_provenance(&doc["provenance"], file.to_str().unwrap(), &command);
    // The run's own record is there too.
    assert_eq!(doc["scenario"], "pil-provenance");
    assert_eq!(doc["host_f32"]["samples"], 51);
    assert_eq!(doc["host_f32"]["mismatches"], 0);
    let _ = std::fs::remove_dir_all(&dir);
}

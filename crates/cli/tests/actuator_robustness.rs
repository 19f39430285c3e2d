//! End to end: `pwlctl robustness` on the nonlinear subsea actuator (Case 1,
//! `examples/actuator/case1-switch.toml`, shortened to its first 3 s in the test's folder). The
//! binary exits 0, writes the files of `sweep` (`runs.csv`, `study.json`, the box plots, the
//! manifest), perturbs exactly the physical parameters the docs name (`beta`, `f_c`, `m`,
//! `gamma1`, `gamma2`, docs/studies.md and docs/actuator.md) with factors `1 + U(-0.2, 0.2)`
//! drawn from SplitMix64(seed + plant), keeps the controllers' trim nominal, and draws the same
//! plants as the study file `examples/studies/actuator-physical.toml` run by `pwlctl sweep`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use approx::assert_relative_eq;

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
    let d = std::env::temp_dir().join(format!(
        "pwlctl-actuator-robustness-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The parameters the docs name, in the order they are drawn, with their Table P values
/// (docs/actuator.md; §3.1 of docs/specs/subsea-actuator.md): beta = 1 GPa, F_c = 1.5 kN,
/// m = 30 kg, gamma1 = 229 kN/m, gamma2 = 223 kN/m.
const PARAMS: [(&str, f64); 5] = [
    ("beta", 1.0e9),
    ("f_c", 1.5e3),
    ("m", 30.0),
    ("gamma1", 229e3),
    ("gamma2", 223e3),
];

/// The first five SplitMix64 draws of seeds 0 and 1 as factors `0.8 + 0.4 u`,
/// `u = (x >> 11) / 2^53`, from an independent computation (a Python transcription of Vigna's
/// splitmix64.c; seed 0's first output 0xE220A8397B1DCDAF is the published reference value).
/// Seed 0 outputs: e220a8397b1dcdaf, 6e789e6aa1b965f4, 06c45d188009454f, f88bb8a8724c81ec,
/// 1b39896a51a8749b.
const FACTORS: [[f64; 5]; 2] = [
    [
        1.153_324_323_285_457,
        0.972_611_198_819_404,
        0.810_573_508_637_039_1,
        1.188_352_791_261_531_5,
        0.842_538_676_626_885,
    ],
    [
        1.026_624_630_068_912_4,
        1.098_312_702_905_080_5,
        1.188_401_101_434_718_7,
        0.977_743_686_822_308_8,
        0.977_705_880_330_543_3,
    ],
];

/// The nominal plant's trim command (V) the controllers keep: `u0(y_off)` of `pwlctl linearize`,
/// as written in `examples/studies/actuator-physical.toml` and the PI's limits of the scenario.
const U_TRIM: f64 = 5.657_670_365_483_047;

/// Relative tolerance of a Table P value times a factor, computed here and by the binary in
/// possibly another order, then printed in shortest round-trip form (two roundings).
const ROUNDING: f64 = 1e-14;

/// Case 1 of the actuator cut to 3 s (the first move, r = +1) in `dir`.
fn short_case1(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(root().join("examples/actuator/case1-switch.toml")).unwrap();
    assert_eq!(
        text.matches("t_end = 40.0").count(),
        1,
        "the example changed"
    );
    let p = dir.join("case1-short.toml");
    std::fs::write(&p, text.replace("t_end = 40.0", "t_end = 3.0")).unwrap();
    p
}

/// `runs.csv` as rows of column name -> cell.
fn rows(path: &Path) -> (Vec<String>, Vec<BTreeMap<String, String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert_eq!(cells.len(), header.len(), "{l}");
            header
                .iter()
                .cloned()
                .zip(cells.iter().map(|c| (*c).to_string()))
                .collect()
        })
        .collect();
    (header, rows)
}

fn num(row: &BTreeMap<String, String>, col: &str) -> f64 {
    row[col]
        .parse()
        .unwrap_or_else(|e| panic!("{col} = {:?}: {e}", row[col]))
}

#[test]
fn robustness_on_the_actuator_perturbs_the_documented_parameters() {
    let dir = tmp("preset");
    let scenario = short_case1(&dir);
    let out = dir.join("out");
    let o = pwlctl(&[
        "robustness",
        s(&scenario),
        "--controller",
        "pid",
        "--controller",
        "mrac",
        "--plants",
        "2",
        "--seed",
        "0",
        "--json",
        "--out",
        s(&out),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");

    // The files of `sweep` (docs/studies.md, "Outputs"): runs.csv, study.json, the box plots
    // (random samples) and each variant's best and worst runs, in SVG and PNG; the manifest
    // lists exactly them.
    let mut want: Vec<String> = ["runs.csv", "study.json"].map(String::from).to_vec();
    for fig in ["boxplots", "best_worst_pid", "best_worst_mrac"] {
        want.push(format!("{fig}.svg"));
        want.push(format!("{fig}.png"));
    }
    want.sort();
    let mut present: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|f| f != ".pwlctl-manifest.json")
        .collect();
    present.sort();
    assert_eq!(present, want);
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join(".pwlctl-manifest.json")).unwrap())
            .unwrap();
    let mut listed: Vec<String> = manifest["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap().to_string())
        .collect();
    listed.sort();
    assert_eq!(listed, want);

    // runs.csv: 2 plants x 2 variants, one column per perturbed parameter, its key
    // `plant.parameters.NAME` (docs/studies.md), in the documented order and nothing else.
    let (header, runs) = rows(&out.join("runs.csv"));
    assert_eq!(runs.len(), 4);
    let varied: Vec<&str> = header
        .iter()
        .map(String::as_str)
        .skip_while(|c| *c != "variant")
        .skip(1)
        .take_while(|c| *c != "status")
        .collect();
    let keys: Vec<String> = PARAMS
        .iter()
        .map(|(n, _)| format!("plant.parameters.{n}"))
        .collect();
    assert_eq!(varied, keys);
    for (i, row) in runs.iter().enumerate() {
        let (plant, variant) = (i / 2, ["pid", "mrac"][i % 2]);
        assert_eq!(row["index"], i.to_string());
        assert_eq!(row["point"], plant.to_string());
        assert_eq!(row["variant"], variant);
        assert_eq!(row["status"], "completed", "run {i}");
        // Plant k is drawn from SplitMix64(seed + k) = SplitMix64(k), one factor per parameter
        // in the documented order; both variants run on the same plant.
        for (key, ((_, nominal), f)) in keys.iter().zip(PARAMS.iter().zip(FACTORS[plant])) {
            assert_relative_eq!(num(row, key), nominal * f, max_relative = ROUNDING);
        }
        let mse = num(row, "all.mse.x1");
        assert!(mse.is_finite() && mse > 0.0, "run {i}: {mse}");
    }

    // study.json describes the same five parameters: named as the docs name them, each a
    // `percent = 100 spread` draw on its key.
    let study: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("study.json")).unwrap()).unwrap();
    let params = study["params"].as_array().unwrap();
    assert_eq!(params.len(), PARAMS.len());
    for (p, ((name, _), key)) in params.iter().zip(PARAMS.iter().zip(&keys)) {
        assert_eq!(p["name"], *name);
        assert_eq!(p["keys"], serde_json::json!([key]));
        assert_eq!(p["kind"], "random");
        assert_relative_eq!(
            p["values"]["percent"].as_f64().unwrap(),
            20.0,
            max_relative = ROUNDING
        );
    }
    assert_eq!(study["seed"], 0);
    assert_eq!(study["samples"], 2);
    assert_eq!(study["runs"], 4);

    // The JSON on stdout: the study summary with its provenance.
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(doc["variants"], serde_json::json!(["pid", "mrac"]));
    assert_eq!(doc["plants"], 2);
    assert_eq!(doc["seed"], 0);
    assert_relative_eq!(
        doc["spread"].as_f64().unwrap(),
        0.2,
        max_relative = ROUNDING
    );
    assert_eq!(doc["failures"], serde_json::json!([0, 0]));
    let results = doc["results"].as_array().unwrap();
    assert_eq!(results.len(), 2);
    for (k, r) in results.iter().enumerate() {
        assert_eq!(r["index"], k);
        assert_eq!(r["failed"], serde_json::json!([false, false]));
        // The whole-run MSE of x1 is runs.csv's `all.mse.x1` of the same run.
        for v in 0..2 {
            assert_relative_eq!(
                r["mse"][v][0].as_f64().unwrap(),
                num(&runs[2 * k + v], "all.mse.x1"),
                max_relative = ROUNDING
            );
        }
    }
    // Two plants, two results: the perturbation reaches the plant.
    let pid = |k: usize| results[k]["mse"][0][0].as_f64().unwrap();
    assert!(
        (pid(0) - pid(1)).abs() > 1e-3 * pid(0),
        "{} {}",
        pid(0),
        pid(1)
    );
    let prov = &doc["provenance"];
    assert_eq!(prov["scenario"]["path"], s(&scenario));
    assert_eq!(prov["solver"]["name"], "sampled");
    let command: Vec<&str> = prov["command"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(command[1..4], ["robustness", s(&scenario), "--controller"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The table on stdout names the perturbed parameters (one plant, one variant pair).
#[test]
fn the_table_names_the_perturbed_parameters() {
    let dir = tmp("table");
    let scenario = short_case1(&dir);
    let o = pwlctl(&[
        "robustness",
        s(&scenario),
        "-c",
        "pid",
        "-c",
        "mrac",
        "-n",
        "1",
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("uncertain parameters (beta, f_c, m, gamma1, gamma2)"),
        "{stdout}"
    );
    assert!(stdout.contains("1 plants"), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `examples/studies/actuator-physical.toml` is the preset written as a study (docs/actuator.md):
/// `pwlctl sweep` of a copy on the shortened scenario, with 2 samples from seed 0 and two
/// variants, runs the preset's plants (the same draws) with the controllers' trim pinned to the
/// nominal `u_trim`, and gives the preset's runs cell for cell. Without the pinned trim the runs
/// differ, so the preset does keep the controllers' trim nominal.
#[test]
fn the_example_study_file_runs_the_preset_with_the_nominal_trim() {
    let dir = tmp("study");
    let scenario = short_case1(&dir);
    let text =
        std::fs::read_to_string(root().join("examples/studies/actuator-physical.toml")).unwrap();
    let edits = [
        (
            "scenario = \"../actuator/case1-switch.toml\"",
            "scenario = \"case1-short.toml\"",
        ),
        (
            "variants = [\"pid\", \"mrac\", \"switch\", \"switch:identifier\"]",
            "variants = [\"pid\", \"mrac\"]",
        ),
        ("seed = 1", "seed = 0"),
        ("samples = 20", "samples = 2"),
    ];
    let mut study = text.clone();
    for (from, to) in edits {
        assert_eq!(
            study.matches(from).count(),
            1,
            "the example changed: {from}"
        );
        study = study.replace(from, to);
    }
    let pinned =
        "[[param]]\nname = \"u_trim\"\nkey = \"plant.u_trim\"\nvalues = [5.657670365483047]\n";
    assert_eq!(
        study.matches(pinned).count(),
        1,
        "the example changed: u_trim"
    );
    let unpinned = study.replace(pinned, "");
    let sweep = |name: &str, text: &str| {
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(&file, text).unwrap();
        let out = dir.join(name);
        let o = pwlctl(&["sweep", s(&file), "--out", s(&out)]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        rows(&out.join("runs.csv")).1
    };
    let swept = sweep("physical", &study);
    let free_trim = sweep("free-trim", &unpinned);

    let preset = dir.join("preset");
    let o = pwlctl(&[
        "robustness",
        s(&scenario),
        "-c",
        "pid",
        "-c",
        "mrac",
        "-n",
        "2",
        "-s",
        "0",
        "-o",
        s(&preset),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let (header, preset) = rows(&preset.join("runs.csv"));
    assert_eq!(swept.len(), preset.len());
    for (a, b) in swept.iter().zip(&preset) {
        // Both name the columns by key; the study has the pinned trim as a one-value column.
        assert_relative_eq!(num(a, "plant.u_trim"), U_TRIM, max_relative = ROUNDING);
        assert_eq!(a.len(), header.len() + 1);
        for col in &header {
            assert_eq!(a[col], b[col], "run {}: {col}", b["index"]);
        }
    }
    // The trim matters: with each plant's own trim (gamma1 moves it) the runs differ.
    let mse = |r: &BTreeMap<String, String>| num(r, "all.mse.x1");
    assert!(
        free_trim
            .iter()
            .zip(&preset)
            .any(|(a, b)| (mse(a) - mse(b)).abs() > 1e-6 * mse(b)),
        "the trim does not change any run"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

//! What the outputs promise (issue 13, item 5): provenance from the scenario file, comparison
//! rows with every metric of every window on the sample grid, runs.csv with one number format
//! per column read back exactly (an infinite settling time included).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use approx::assert_abs_diff_eq;
use pwlctl_sim::metrics::{FigureStatus, Window, metrics};
use pwlctl_sim::scenario::Scenario;
use pwlctl_studies::compare::{Variant, row, run_variant};
use pwlctl_studies::output::{Provenance, sha256_hex};
use pwlctl_studies::study::results::CellFormat;
use pwlctl_studies::study::{Study, read_csv, write_csv};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn example(p: &str) -> String {
    root().join(p).display().to_string().replace('\\', "/")
}

#[test]
fn provenance_of_a_scenario_file() {
    let path = example("examples/paper/eq43-case1.toml");
    let sc = Scenario::load(Path::new(&path)).unwrap();
    let p = Provenance::of(&sc, Some(vec!["pwlctl".into(), "run".into()]));
    let s = p.scenario.as_ref().unwrap();
    assert_eq!(s.path, path);
    assert_eq!(
        s.sha256.as_deref(),
        Some(sha256_hex(&std::fs::read(&path).unwrap()).as_str())
    );
    // The preset's [simulation]: joint RK4, dt = 0.01, 4000 steps (40 s).
    assert_eq!(p.solver.as_ref().unwrap().name, "joint_rk4");
    assert_abs_diff_eq!(p.dt.unwrap(), 0.01);
    assert_eq!(format!("{}", p.t_end.unwrap()), "40");
    // A scenario from text has no file to hash: `null`, not an error.
    let text = std::fs::read_to_string(&path).unwrap();
    let sc = Scenario::from_text(&text, "<text>", None).unwrap();
    assert_eq!(Provenance::of(&sc, None).scenario.unwrap().sha256, None);
}

#[test]
fn provenance_lists_the_overrides_applied_to_the_file() {
    let path = example("examples/paper/eq43-case1.toml");
    let sc = Scenario::load(Path::new(&path)).unwrap();
    let unedited = serde_json::to_value(Provenance::of(&sc, None)).unwrap();
    assert!(
        unedited.get("overrides").is_none(),
        "no overrides, no key: {unedited}"
    );
    let sc = sc
        .with_overrides(&[("simulation.dt".into(), toml::Value::Float(0.005))])
        .unwrap()
        .with_overrides(&[(
            "controller.pid.region[0].kp".into(),
            toml::Value::Array(vec![toml::Value::Float(20.0), toml::Value::Float(1.0)]),
        )])
        .unwrap();
    let p = serde_json::to_value(Provenance::of(&sc, None)).unwrap();
    // Both edits, in the order they were applied; the hash stays the file's (before them).
    assert_eq!(
        p["overrides"],
        serde_json::json!([
            {"path": "simulation.dt", "value": 0.005},
            {"path": "controller.pid.region[0].kp", "value": [20.0, 1.0]},
        ])
    );
    assert_eq!(
        p["scenario"]["sha256"],
        sha256_hex(&std::fs::read(&path).unwrap())
    );
    assert_abs_diff_eq!(p["dt"].as_f64().unwrap(), 0.005);
}

#[test]
fn a_comparison_row_has_every_metric_of_every_window_on_the_grid() {
    let sc = Scenario::load(Path::new(&example("examples/paper/eq45-case1.toml"))).unwrap();
    let v = Variant::parse(&sc, "mrac").unwrap();
    let r = run_variant(&v).unwrap();
    let row = row(&v, &r);
    let names: Vec<&str> = row.metrics.iter().map(|m| m.window.as_str()).collect();
    assert_eq!(names, ["all", "r+1", "r-1"]);
    for (got, w) in row.metrics.iter().zip(&sc.windows) {
        // The metrics of the trace, times moved onto the grid of dt = 0.01 and nothing else.
        let want = metrics(&r.trace, w).unwrap();
        assert_eq!(got.mse, want.mse);
        assert_eq!(got.ise, want.ise);
        assert_eq!(got.itae, want.itae);
        assert_eq!(got.control_effort.to_bits(), want.control_effort.to_bits());
        assert_eq!(got.region_changes.len(), want.region_changes.len());
        for (a, b) in got.region_changes.iter().zip(&want.region_changes) {
            assert_abs_diff_eq!(*a, *b, epsilon = 1e-9);
            let k = (a / 0.01).round();
            assert_eq!(
                format!("{a}"),
                format!("{}", k / 100.0),
                "on the grid: k / 100 is the double nearest k * 0.01"
            );
        }
    }
    let all = row.window("all").unwrap();
    // Case 1 has two reference steps, at t = 0 and t = 20 (docs/reproduction.md).
    assert_eq!(all.steps.len(), 2);
    assert_eq!(format!("{}", all.steps[1].t), "20");
    let v = serde_json::to_value(&row).unwrap();
    assert_eq!(v["status"]["status"], "completed");
    for k in ["rise_time", "settling_time", "overshoot"] {
        let st = v["metrics"][0][format!("{k}_status")].as_str().unwrap();
        assert_eq!(v["metrics"][0][k].is_null(), st != "ok", "{k}: {st}");
    }
}

#[test]
fn cell_formats() {
    let t = CellFormat::Time;
    assert_eq!(t.cell(Some(0.35)), "0.35");
    assert_eq!(t.cell(Some(f64::INFINITY)), "inf");
    assert_eq!(t.cell(None), "");
    assert_eq!(CellFormat::Count.cell(Some(3.0)), "3");
    let s = CellFormat::Scientific;
    assert_eq!(s.cell(Some(9.55e-6)), "9.55e-6");
    assert_eq!(s.cell(Some(1.5)), "1.5e0");
    assert_eq!(s.cell(Some(0.0)), "0e0");
    // Every format reads back to the same bits.
    for v in [1.0 / 3.0, 6.02e23, 1e-300, 19.990000000000002] {
        for f in [t, s] {
            let back: f64 = f.cell(Some(v)).parse().unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{f:?} {v}");
        }
    }
    assert_eq!(
        "inf".parse::<f64>().unwrap().to_bits(),
        f64::INFINITY.to_bits()
    );
}

#[test]
fn runs_csv_round_trips_with_an_infinite_settling_time() {
    // Case 1 of eq43 under MRAC: the response to r = 1 does not settle to the 2 % band in the
    // 20 s before the next step (`pwlctl run examples/paper/eq43-case1.toml --controller mrac`
    // prints `never`), so the settling time of the window `all` is infinite (`inf` in runs.csv).
    let st = Study::from_text(
        &format!(
            "scenario = \"{}\"\nvariants = [\"pid\", \"mrac\"]\n[[param]]\nkey = \"simulation.t_end\"\nvalues = [40.0]\n",
            example("examples/paper/eq43-case1.toml")
        ),
        "test.toml",
        "test",
        None,
    )
    .unwrap();
    let rows = st.run_many(&[0, 1], Some(1), &|| {}).unwrap();
    let sc = Scenario::load(Path::new(&example("examples/paper/eq43-case1.toml"))).unwrap();
    let mrac = run_variant(&Variant::parse(&sc, "mrac").unwrap()).unwrap();
    let m = metrics(&mrac.trace, &Window::all()).unwrap();
    let col = st
        .metric_columns()
        .iter()
        .position(|c| c == "all.settling_time")
        .unwrap();
    assert_eq!(m.settling_time_status, FigureStatus::NotSettled);
    assert_eq!(rows[1].variant, "mrac");
    assert_eq!(rows[1].metrics[col], Some(f64::INFINITY));
    let mut buf = Vec::new();
    write_csv(&st, &rows, &mut buf).unwrap();
    let back = read_csv(&st, buf.as_slice()).unwrap();
    assert_eq!(back.len(), rows.len());
    for (a, b) in back.iter().zip(&rows) {
        assert_eq!(a.status, b.status);
        for (x, y) in a.metrics.iter().zip(&b.metrics) {
            assert_eq!(x.map(f64::to_bits), y.map(f64::to_bits));
        }
    }
}

//! The figures that explain a run: names and units in the labels, `r`, thresholds, markers and
//! notes in the SVG text; more than four states over several figures; identical runs named in
//! the legend; absurd values (1e300, f64::MAX, NaN, infinities) on a symmetric-log axis with a
//! note, never a panic; the adaptive parameters only where a run has them.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use pwlctl_core::Stage;
use pwlctl_plot::{Decor, Labels, Threshold};
use pwlctl_sim::scenario::Names;
use pwlctl_sim::trace::{Sample, Trace};

/// `n` states over 0..=2 s: `x_j = j (1 - e^{-3t})`, the model `x_mj = j (1 - e^{-2t})`;
/// `r` steps from 1 to -1 at t = 1; from `blow_up` on, every state is `value`.
fn run(n: usize, blow_up: Option<(f64, f64)>, params: bool) -> Trace {
    let mut tr = Trace::new(n);
    let f = vec![0.5; n];
    for k in 0..=200 {
        let t = f64::from(k) * 0.01;
        let xm: Vec<f64> = (1..=n)
            .map(|j| j as f64 * (1.0 - (-2.0 * t).exp()))
            .collect();
        let mut x: Vec<f64> = (1..=n)
            .map(|j| j as f64 * (1.0 - (-3.0 * t).exp()))
            .collect();
        if let Some((at, v)) = blow_up
            && t >= at
        {
            x = vec![v; n];
        }
        let e: Vec<f64> = xm.iter().zip(&x).map(|(a, b)| a - b).collect();
        tr.push(&Sample {
            t,
            r: if t <= 1.0 { 1.0 } else { -1.0 },
            region: 1,
            ref_region: 1,
            stage: Stage::Mrac,
            handover: false,
            u: 1.0 - x[0],
            u_pid: 0.0,
            u_mrac: 0.0,
            blend: 1.0,
            criterion: None,
            x: &x,
            xm: &xm,
            e: &e,
            params: params.then_some((f.as_slice(), t)),
            xhat: None,
            ident: None,
            plant: &[],
        });
    }
    tr
}

fn svg(stem: &Path) -> String {
    std::fs::read_to_string(format!("{}.svg", stem.display())).unwrap()
}

fn names() -> Names {
    Names {
        states: vec!["position".into(), "velocity".into()],
        units: vec!["mm".into(), "mm/s".into()],
        input: Some("valve command".into()),
        input_unit: Some("V".into()),
    }
}

fn decor(n: usize, nm: &Names) -> Decor {
    Decor {
        labels: Some(Labels::from_names(nm, n)),
        markers: pwlctl_plot::markers(&run(n, None, false), ""),
        thresholds: vec![Threshold {
            state: 0,
            value: 0.1,
        }],
        reference_on: Some(0),
        notes: vec!["a note of the caller".into()],
    }
}

#[test]
fn labels_r_thresholds_markers_and_notes_are_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let tr = run(2, None, false);
    let runs = [("pid", &tr)];
    let d = decor(2, &names());
    let stem = dir.path().join("states");
    let files = pwlctl_plot::states_with(&stem, "States", &runs, None, &d).unwrap();
    assert_eq!(
        files,
        vec![
            PathBuf::from(format!("{}.svg", stem.display())),
            PathBuf::from(format!("{}.png", stem.display()))
        ]
    );
    assert!(files.iter().all(|f| f.exists()));
    let text = svg(&stem);
    for s in [
        "x1 [mm]",
        "x1: position [mm]",
        "x2: velocity [mm/s]",
        "reference r",
        "region threshold",
        "r = -1",
        "a note of the caller",
    ] {
        assert!(text.contains(s), "{s} missing");
    }
    let stem = dir.path().join("control");
    pwlctl_plot::control_with(&stem, "Control", &runs, None, &d).unwrap();
    let text = svg(&stem);
    assert!(text.contains("u: valve command [V]") && text.contains("r = -1"));
    let stem = dir.path().join("errors");
    pwlctl_plot::errors_with(&stem, "Errors", &runs, None, &d).unwrap();
    assert!(svg(&stem).contains("e2 = xm2 - x2 (velocity) [mm/s]"));
    let stem = dir.path().join("overlay");
    pwlctl_plot::overlay_with(&stem, "Overlay", &runs, &d).unwrap();
    let text = svg(&stem);
    assert!(text.contains("x1: position [mm]") && text.contains("e1, e2 (dashed)"));
}

#[test]
fn eight_states_make_two_figures() {
    let dir = tempfile::tempdir().unwrap();
    let tr = run(8, None, true);
    let runs = [("mrac", &tr)];
    let stem = dir.path().join("states");
    let files = pwlctl_plot::states_with(&stem, "Eight", &runs, None, &Decor::default()).unwrap();
    assert_eq!(files.len(), 4, "{files:?}");
    assert!(files.iter().all(|f| f.exists()));
    let first = svg(&stem);
    let second = svg(&dir.path().join("states-2"));
    assert!(
        first.contains("Eight (x1-x4, figure 1 of 2)"),
        "first title"
    );
    assert!(
        second.contains("Eight (x5-x8, figure 2 of 2)"),
        "second title"
    );
    // plotters writes each text on a line of its own.
    assert!(first.contains("\nx4\n") && !first.contains("\nx5\n"));
    assert!(second.contains("\nx5\n") && !second.contains("\nx4\n"));
    // F1..F8 and K: nine panels, three figures of three.
    let files =
        pwlctl_plot::params(&dir.path().join("params"), "F", &runs, &Decor::default()).unwrap();
    assert_eq!(files.len(), 6, "{files:?}");
    assert!(svg(&dir.path().join("params-3")).contains("F7-K, figure 3 of 3"));
    // Four states or fewer: one figure under the stem.
    let small = run(4, None, false);
    let files = pwlctl_plot::states_with(
        &dir.path().join("four"),
        "Four",
        &[("pid", &small)],
        None,
        &Decor::default(),
    )
    .unwrap();
    assert_eq!(files.len(), 2);
}

#[test]
fn identical_runs_are_named_in_the_legend() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        run(2, None, false),
        run(2, None, false),
        run(2, Some((1.5, 2.0)), false),
    );
    let runs = [("pid", &a), ("mrac", &c), ("switch", &b)];
    let stem = dir.path().join("states");
    pwlctl_plot::states_with(&stem, "S", &runs, None, &Decor::default()).unwrap();
    let text = svg(&stem);
    assert!(text.contains("switch = pid (identical)"), "legend");
    assert!(!text.contains("mrac = "), "mrac differs from pid");
}

#[test]
fn absurd_values_go_on_a_symmetric_log_axis() {
    let dir = tempfile::tempdir().unwrap();
    let ok = run(2, None, false);
    for (i, v) in [1e300, f64::MAX, -1e142, f64::NAN, f64::INFINITY]
        .into_iter()
        .enumerate()
    {
        let bad = run(2, Some((0.5, v)), true);
        let runs = [("ok", &ok), ("diverged", &bad)];
        let d = decor(2, &Names::default());
        let stem = dir.path().join(format!("d{i}"));
        pwlctl_plot::states_with(&stem, "Diverged", &runs, None, &d).unwrap();
        pwlctl_plot::errors_with(&stem, "Diverged", &runs, None, &d).unwrap();
        pwlctl_plot::control_with(&stem, "Diverged", &runs, None, &d).unwrap();
        pwlctl_plot::overlay_with(&stem, "Diverged", &runs, &d).unwrap();
        pwlctl_plot::params(&stem, "Diverged", &runs, &d).unwrap();
        pwlctl_plot::timeline(&stem, "Diverged", &bad).unwrap();
        pwlctl_plot::states_with(&stem, "Diverged", &runs, None, &d).unwrap();
        let text = svg(&stem);
        if v.is_finite() {
            assert!(text.contains("x1: symmetric-log axis"), "{v}: note");
        } else {
            // Non-finite samples break the line; nothing is left to stretch the axis.
            assert!(!text.contains("symmetric-log"), "{v}: no note");
        }
    }
    // A run within range stays linear.
    let stem = dir.path().join("fine");
    pwlctl_plot::states_with(&stem, "Fine", &[("ok", &ok)], None, &Decor::default()).unwrap();
    assert!(!svg(&stem).contains("symmetric-log"));
}

#[test]
fn params_only_for_runs_that_have_them() {
    let dir = tempfile::tempdir().unwrap();
    let (pid, mrac) = (run(2, None, false), run(2, None, true));
    let files = pwlctl_plot::params(
        &dir.path().join("none"),
        "P",
        &[("pid", &pid)],
        &Decor::default(),
    )
    .unwrap();
    assert!(files.is_empty());
    let stem = dir.path().join("some");
    let d = decor(2, &names());
    let files = pwlctl_plot::params(&stem, "P", &[("pid", &pid), ("mrac", &mrac)], &d).unwrap();
    assert_eq!(files.len(), 2);
    let text = svg(&stem);
    assert!(text.contains("F1 [V/mm]") && text.contains("K [V/mm]"));
    assert!(text.contains("\nmrac\n") && !text.contains("\npid\n"));
}

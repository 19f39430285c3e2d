//! The study figures: each writes an SVG and a PNG of the figure size holding its labels, draws
//! a log axis for values spanning decades, and refuses empty input with an error naming the stem.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use pwlctl_plot::study::{
    BoxPanel, LinePanel, WinMap, box_plots, metric_lines, wants_log, win_map,
};
use pwlctl_plot::{PlotError, SIZE};

fn with(stem: &Path, ext: &str) -> PathBuf {
    PathBuf::from(format!("{}.{ext}", stem.display()))
}

fn check(stem: &Path, texts: &[&str]) {
    let img = image::open(with(stem, "png")).unwrap();
    assert_eq!((img.width(), img.height()), SIZE);
    let svg = std::fs::read_to_string(with(stem, "svg")).unwrap();
    for t in texts {
        assert!(svg.contains(t), "{} lacks {t:?}", stem.display());
    }
}

#[test]
fn study_figures_write_svg_and_png() {
    let dir = tempfile::tempdir().unwrap();
    // MSE from 1e-4 to 1e-1 over eps from 0.001 to 1: both axes logarithmic, tick labels 10^k.
    let line = |f: f64| -> Vec<(f64, f64)> {
        [0.001, 0.01, 0.1, 1.0]
            .iter()
            .map(|&e| (e, f * e))
            .collect()
    };
    let stem = dir.path().join("lines");
    metric_lines(
        &stem,
        "grid",
        "eps",
        &[LinePanel {
            y_label: "median all.mse.x1".into(),
            lines: vec![("switch".into(), line(0.1)), ("mrac".into(), line(0.2))],
        }],
        true,
    )
    .unwrap();
    check(
        &stem,
        &[
            "grid",
            "eps",
            "median all.mse.x1",
            "switch",
            "mrac",
            "1.0e-3",
        ],
    );

    let stem = dir.path().join("boxes");
    box_plots(
        &stem,
        "monte carlo",
        &[BoxPanel {
            y_label: "all.mse.x2".into(),
            groups: vec![
                ("pid".into(), (1..=50).map(|k| k as f64).collect()),
                ("switch".into(), vec![3.0, f64::NAN, 4.0]),
            ],
        }],
    )
    .unwrap();
    check(&stem, &["monte carlo", "all.mse.x2", "pid", "switch"]);

    let stem = dir.path().join("wins");
    win_map(
        &stem,
        "wins",
        &WinMap {
            x_label: "eps".into(),
            y_label: "R".into(),
            x_ticks: vec!["0.01".into(), "0.1".into()],
            y_ticks: vec!["1".into(), "10".into(), "30".into()],
            variants: vec!["switch".into(), "mrac".into()],
            cells: vec![
                vec![Some(0), None],
                vec![Some(1), Some(0)],
                vec![None, None],
            ],
        },
    )
    .unwrap();
    check(&stem, &["wins", "eps", "R", "0.01", "30", "no winner"]);
}

#[test]
fn log_axes_only_for_positive_values_over_decades() {
    assert!(wants_log([1e-4, 1e-1].into_iter()));
    assert!(!wants_log([1.0, 20.0].into_iter()));
    assert!(!wants_log([-1.0, 100.0].into_iter()));
    assert!(!wants_log(std::iter::empty()));
}

#[test]
fn empty_input_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("none");
    assert!(matches!(
        metric_lines(&stem, "t", "x", &[], false),
        Err(PlotError::NoRuns { .. })
    ));
    assert!(matches!(
        box_plots(&stem, "t", &[]),
        Err(PlotError::NoRuns { .. })
    ));
    let m = WinMap {
        x_label: String::new(),
        y_label: String::new(),
        x_ticks: vec![],
        y_ticks: vec![],
        variants: vec![],
        cells: vec![],
    };
    assert!(matches!(
        win_map(&stem, "t", &m),
        Err(PlotError::NoRuns { .. })
    ));
}

//! # pwlctl-plot
//!
//! Figures of [`Trace`]s in the style of Figures 7-15 of Zuo et al. (2017): the plant states
//! against the reference model (Figures 7-9, and 11-13 with a time window for the transient
//! zoom; Figures 14-15 for Case 2), the tracking errors `e = x_m - x` (Figure 10), the control
//! `u(t)`, a timeline of the plant region, the reference-model region and the stage, and an
//! overlay of states, errors and control with marked hand-over times.
//!
//! Every function writes two files for one `stem`: `<stem>.svg` and `<stem>.png` (the suffix
//! is appended, so a stem `out/case1.mrac` gives `out/case1.mrac.svg`). Missing parent
//! directories are created. Runs are coloured in the order given with a fixed colour-blind-safe
//! palette ([`PALETTE`], Okabe & Ito); the reference model is dashed black; the legend sits in
//! its own strip above the panels, so it never covers data. Non-finite samples (a diverged run)
//! break a line rather than fail the plot.
//!
//! Text is set in DejaVu Sans, bundled with the crate (`assets/`, Bitstream Vera licence) and
//! rasterised by plotters' `ab_glyph` backend, so PNG output needs no system font library; the
//! SVG files name the same family ([`FONT_FAMILY`]).
//!
//! ```no_run
//! use std::path::Path;
//! use pwlctl_sim::{runner, scenario::{ControllerKind, Scenario}};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let sc = Scenario::load(Path::new("examples/paper/eq43-case1.toml"))?;
//! let mrac = runner::run(&sc, ControllerKind::Mrac)?.trace;
//! let switch = runner::run(&sc, ControllerKind::Switch)?.trace;
//! let runs = [("mrac", &mrac), ("switch", &switch)];
//! pwlctl_plot::states(Path::new("out/case1_states"), "Case 1", &runs, &[], None)?;
//! pwlctl_plot::errors(Path::new("out/case1_errors"), "Case 1: errors", &runs, None)?;
//! # Ok(())
//! # }
//! ```

mod figure;
pub mod study;

use std::path::{Path, PathBuf};

use plotters::style::RGBColor;
use pwlctl_sim::trace::Trace;

use figure::{Figure, Panel, Scene, Series, TimelineFigure};

/// The font family of every text element (registered with plotters for PNG output, named in
/// the SVG files).
pub const FONT_FAMILY: &str = "DejaVu Sans";

/// Size in pixels (width, height) of the PNG of [`states`], [`errors`], [`control`] and
/// [`overlay`] (and of the SVG canvas).
pub const SIZE: (u32, u32) = (1200, 800);

/// Size in pixels (width, height) of the PNG of [`timeline`] (and of the SVG canvas).
pub const TIMELINE_SIZE: (u32, u32) = (1200, 560);

/// Run colours in order: the colour-blind-safe palette of Okabe & Ito (2008) without its
/// yellow (too light on white) and black (kept for the reference model).
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(230, 159, 0),   // orange
    RGBColor(86, 180, 233),  // sky blue
];

/// Why a plot could not be written. Every variant names the file or the stem (`<stem>` stands
/// for both `<stem>.svg` and `<stem>.png`).
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// No runs were given.
    #[error("plot {}: no runs to plot", stem.display())]
    NoRuns {
        /// The stem.
        stem: PathBuf,
    },
    /// A run has no samples.
    #[error("plot {}: run `{run}` has an empty trace", stem.display())]
    EmptyTrace {
        /// The stem.
        stem: PathBuf,
        /// The run's name.
        run: String,
    },
    /// A run has no states, or not as many as the first run.
    #[error("plot {}: run `{run}` has {found} states, expected {expected}", stem.display())]
    Dimension {
        /// The stem.
        stem: PathBuf,
        /// The run's name.
        run: String,
        /// States of the run.
        found: usize,
        /// States expected (those of the first run, at least 1).
        expected: usize,
    },
    /// The time window is not finite, not increasing, or holds no sample of any run.
    #[error("plot {}: the time window [{from}, {to}] s holds no samples", stem.display())]
    Window {
        /// The stem.
        stem: PathBuf,
        /// Window start (s).
        from: f64,
        /// Window end (s).
        to: f64,
    },
    /// The bundled font could not be registered.
    #[error("plot {}: the bundled font {FONT_FAMILY} could not be loaded", stem.display())]
    Font {
        /// The stem.
        stem: PathBuf,
    },
    /// The output directory could not be created.
    #[error("cannot create the directory {}: {source}", dir.display())]
    Io {
        /// The directory.
        dir: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Drawing or writing a file failed.
    #[error("cannot write {}: {reason}", file.display())]
    Draw {
        /// The file being written.
        file: PathBuf,
        /// What went wrong (from plotters).
        reason: String,
    },
}

/// Plots each state `x_j` of every run against the reference-model state `x_mj` (taken from the
/// first run, drawn once, dashed black), one panel per state, as in Figures 7-9 and 14-15;
/// with a time `window` `(from, to)` in seconds, the transient zoom of Figures 11-13.
///
/// `labels` names the state axes (`"x1 [position]"`, ...); states without a label are called
/// `x1`, `x2`, ...
///
/// # Errors
/// [`PlotError`] when `runs` is empty, a trace is empty or of another dimension than the
/// first, the window holds no samples, or a file cannot be written.
pub fn states(
    stem: &Path,
    title: &str,
    runs: &[(&str, &Trace)],
    labels: &[&str],
    window: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    let n = check_runs(stem, runs)?;
    let (t0, t1) = time_range(stem, runs, window)?;
    let mut panels = Vec::with_capacity(n);
    for j in 0..n {
        let mut series = run_series(runs, (t0, t1), |s| s.x.get(j).copied());
        series.push(reference_series(runs, (t0, t1), j));
        panels.push(Panel::new(state_label(labels, j), series));
    }
    let mut legend = run_legend(runs);
    legend.push(Series::legend_only(
        "reference model x_m",
        RGBColor(0, 0, 0),
        true,
    ));
    Figure::new(title, legend, panels, (t0, t1)).render(stem)
}

/// Plots the tracking errors `e_j = x_mj - x_j` of every run, one panel per state, all runs
/// overlaid (Figure 10), optionally over a time `window` `(from, to)` in seconds.
///
/// # Errors
/// As [`states`].
pub fn errors(
    stem: &Path,
    title: &str,
    runs: &[(&str, &Trace)],
    window: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    let n = check_runs(stem, runs)?;
    let (t0, t1) = time_range(stem, runs, window)?;
    let panels = (0..n)
        .map(|j| {
            let series = run_series(runs, (t0, t1), |s| s.e.get(j).copied());
            Panel::new(format!("e{0} = xm{0} - x{0}", j + 1), series)
        })
        .collect();
    Figure::new(title, run_legend(runs), panels, (t0, t1)).render(stem)
}

/// Plots the control `u(t)` of every run in one panel, optionally over a time `window`
/// `(from, to)` in seconds.
///
/// # Errors
/// As [`states`].
pub fn control(
    stem: &Path,
    title: &str,
    runs: &[(&str, &Trace)],
    window: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    check_runs(stem, runs)?;
    let (t0, t1) = time_range(stem, runs, window)?;
    let series = run_series(runs, (t0, t1), |s| Some(s.u));
    let panel = Panel::new("u".to_string(), series);
    Figure::new(title, run_legend(runs), vec![panel], (t0, t1)).render(stem)
}

/// Plots the plant's own signals of every run (the subsea actuator's `y, v, p, xv,
/// contact_mode, u_volts`), one panel per signal the first run records, except those named in
/// `skip`; a run that does not record a signal adds nothing to its panel. Nothing is written
/// when no signal is left.
///
/// # Errors
/// As [`control`].
pub fn plant(
    stem: &Path,
    title: &str,
    runs: &[(&str, &Trace)],
    skip: &[&str],
) -> Result<(), PlotError> {
    check_runs(stem, runs)?;
    let (t0, t1) = time_range(stem, runs, None)?;
    let names: Vec<&str> = runs
        .first()
        .map(|(_, tr)| tr.plant_signals().to_vec())
        .unwrap_or_default()
        .into_iter()
        .filter(|n| !skip.contains(n))
        .collect();
    if names.is_empty() {
        return Ok(());
    }
    let panels = names
        .iter()
        .map(|name| {
            let series = runs
                .iter()
                .enumerate()
                .map(|(k, (_, tr))| {
                    let j = tr.plant_signals().iter().position(|s| s == name);
                    Series::from_trace(tr, (t0, t1), PALETTE[k % PALETTE.len()], |s| {
                        j.and_then(|j| s.plant.get(j).copied())
                    })
                })
                .collect();
            Panel::new((*name).to_string(), series)
        })
        .collect();
    Figure::new(title, run_legend(runs), panels, (t0, t1)).render(stem)
}

/// Plots the timeline of one run: the plant region and the reference-model region (1-based)
/// as step plots, and the stage (`pid` or `mrac`) of the plant's region, in three compact rows
/// ([`TIMELINE_SIZE`]).
///
/// # Errors
/// [`PlotError`] when the trace is empty or a file cannot be written.
pub fn timeline(stem: &Path, title: &str, run: &Trace) -> Result<(), PlotError> {
    if run.is_empty() {
        return Err(PlotError::EmptyTrace {
            stem: stem.to_path_buf(),
            run: title.to_string(),
        });
    }
    TimelineFigure::new(title, run).render(stem)
}

/// Plots three stacked panels over the whole run: the first state `x1` of every run with the
/// reference model's `x_m1`, the errors `e1` (solid) and `e2` (dashed, when there is a second state), and the control `u`,
/// with labelled vertical marker lines at the given times (hand-overs, reference steps).
///
/// # Errors
/// As [`states`].
pub fn overlay(
    stem: &Path,
    title: &str,
    runs: &[(&str, &Trace)],
    markers: &[(&str, f64)],
) -> Result<(), PlotError> {
    let n = check_runs(stem, runs)?;
    let (t0, t1) = time_range(stem, runs, None)?;
    let mut xs = run_series(runs, (t0, t1), |s| s.x.first().copied());
    xs.push(reference_series(runs, (t0, t1), 0));
    let mut es = run_series(runs, (t0, t1), |s| s.e.first().copied());
    let mut e_desc = "e1".to_string();
    if n > 1 {
        for (k, (_, tr)) in runs.iter().enumerate() {
            let mut s = Series::from_trace(tr, (t0, t1), PALETTE[k % PALETTE.len()], |s| {
                s.e.get(1).copied()
            });
            s.dashed = true;
            es.push(s);
        }
        e_desc = "e1, e2 (dashed)".to_string();
    }
    let us = run_series(runs, (t0, t1), |s| Some(s.u));
    let panels = vec![
        Panel::new(state_label(&[], 0), xs),
        Panel::new(e_desc, es),
        Panel::new("u".to_string(), us),
    ];
    let mut legend = run_legend(runs);
    legend.push(Series::legend_only(
        "reference model x_m1",
        RGBColor(0, 0, 0),
        true,
    ));
    let mut fig = Figure::new(title, legend, panels, (t0, t1));
    fig.markers = markers
        .iter()
        .filter(|(_, t)| t.is_finite() && *t >= t0 && *t <= t1)
        .map(|(l, t)| ((*l).to_string(), *t))
        .collect();
    fig.render(stem)
}

fn state_label(labels: &[&str], j: usize) -> String {
    labels
        .get(j)
        .map_or_else(|| format!("x{}", j + 1), |l| (*l).to_string())
}

/// One solid series per run in palette order.
fn run_series(
    runs: &[(&str, &Trace)],
    window: (f64, f64),
    value: impl Fn(&pwlctl_sim::trace::Sample) -> Option<f64> + Copy,
) -> Vec<Series> {
    runs.iter()
        .enumerate()
        .map(|(k, (_, tr))| Series::from_trace(tr, window, PALETTE[k % PALETTE.len()], value))
        .collect()
}

/// The reference model's state `j` of the first run, dashed black.
fn reference_series(runs: &[(&str, &Trace)], window: (f64, f64), j: usize) -> Series {
    let mut s = match runs.first() {
        Some((_, tr)) => {
            Series::from_trace(tr, window, RGBColor(0, 0, 0), |s| s.xm.get(j).copied())
        }
        None => Series::legend_only("", RGBColor(0, 0, 0), true),
    };
    s.dashed = true;
    s
}

fn run_legend(runs: &[(&str, &Trace)]) -> Vec<Series> {
    runs.iter()
        .enumerate()
        .map(|(k, (name, _))| Series::legend_only(name, PALETTE[k % PALETTE.len()], false))
        .collect()
}

/// Checks that there are runs, none empty, all of the first run's dimension `n >= 1`.
fn check_runs(stem: &Path, runs: &[(&str, &Trace)]) -> Result<usize, PlotError> {
    let Some((_, first)) = runs.first() else {
        return Err(PlotError::NoRuns {
            stem: stem.to_path_buf(),
        });
    };
    let n = first.n;
    for (name, tr) in runs {
        if tr.is_empty() {
            return Err(PlotError::EmptyTrace {
                stem: stem.to_path_buf(),
                run: (*name).to_string(),
            });
        }
        if tr.n != n || tr.n == 0 {
            return Err(PlotError::Dimension {
                stem: stem.to_path_buf(),
                run: (*name).to_string(),
                found: tr.n,
                expected: n.max(1),
            });
        }
    }
    Ok(n)
}

/// The plotted time range: the window if given (it must hold a sample), else the finite span
/// of all runs' times.
fn time_range(
    stem: &Path,
    runs: &[(&str, &Trace)],
    window: Option<(f64, f64)>,
) -> Result<(f64, f64), PlotError> {
    let times = || {
        runs.iter()
            .flat_map(|(_, tr)| tr.t().iter().copied())
            .filter(|t| t.is_finite())
    };
    match window {
        Some((from, to)) => {
            let ok = from.is_finite()
                && to.is_finite()
                && from < to
                && times().any(|t| t >= from && t <= to);
            if ok {
                Ok((from, to))
            } else {
                Err(PlotError::Window {
                    stem: stem.to_path_buf(),
                    from,
                    to,
                })
            }
        }
        None => {
            let (lo, hi) = times().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
                (lo.min(t), hi.max(t))
            });
            if !(lo.is_finite() && hi.is_finite()) {
                return Err(PlotError::EmptyTrace {
                    stem: stem.to_path_buf(),
                    run: runs
                        .first()
                        .map_or_else(String::new, |(n, _)| (*n).to_string()),
                });
            }
            if hi > lo {
                Ok((lo, hi))
            } else {
                Ok((lo - 0.5, hi + 0.5))
            }
        }
    }
}

/// Marker lines for [`overlay`]: the steps of a piecewise-constant reference `r` (`r = value`:
/// a change of `r` between two samples with `r` constant on both sides; a continuously varying `r`
/// has none) and the switch controller's hand-overs from PID to MRAC (`<prefix>MRAC in region i`),
/// in time order. At most [`MAX_STEP_MARKERS`] steps are marked.
pub fn markers(trace: &Trace, prefix: &str) -> Vec<(String, f64)> {
    let s = |k: usize| trace.get(k);
    let len = trace.len();
    let flat = |a: usize, b: usize| (s(a).r - s(b).r).abs() <= 1e-12;
    let mut out: Vec<(String, f64)> = (1..len)
        .filter(|&k| {
            !flat(k, k - 1) && (k < 2 || flat(k - 1, k - 2)) && (k + 1 >= len || flat(k + 1, k))
        })
        .take(MAX_STEP_MARKERS)
        .map(|k| (format!("r = {}", s(k).r), s(k).t))
        .collect();
    out.extend(
        trace
            .handovers()
            .into_iter()
            .map(|(t, region)| (format!("{prefix}MRAC in region {region}"), t)),
    );
    out.sort_by(|a, b| a.1.total_cmp(&b.1));
    out
}

/// The most reference steps [`markers`] marks.
pub const MAX_STEP_MARKERS: usize = 12;

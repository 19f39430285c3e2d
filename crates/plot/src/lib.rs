//! # pwlctl-plot
//!
//! Figures of [`Trace`]s in the style of Figures 7-15 of Zuo et al. (2017): the plant states
//! against the reference model (Figures 7-9, and 11-13 with a time window for the transient
//! zoom; Figures 14-15 for Case 2), the tracking errors `e = x_m - x` (Figure 10), the control
//! `u(t)`, the adaptive parameters `F`, `K`, a timeline of the plant region, the
//! reference-model region and one stage row per region, and an overlay of states, errors and
//! control with marked hand-over times.
//!
//! The `_with` functions take a [`Decor`]: axis labels with the scenario's names and units
//! ([`Labels`]), `r`, region thresholds ([`thresholds`]), marker lines ([`markers`]) and notes.
//! Every multi-run figure names a run identical to an earlier one (`switch = pid
//! (identical)`, [`identical_to`]); a curve far beyond its panel's reference range puts the
//! panel on a symmetric-log axis ([`symlog`]) with a note; more than [`STATES_PER_FIGURE`]
//! panels are split over several figures.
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

pub mod explain;
mod figure;
pub mod study;

use std::path::{Path, PathBuf};

use plotters::style::RGBColor;
use pwlctl_sim::trace::Trace;

pub use explain::{
    AxisLabel, Decor, Labels, SYMLOG_ABSOLUTE, SYMLOG_RATIO, Threshold, identical_to, metric_label,
    symlog, thresholds,
};
use figure::{Figure, Panel, Scene, Series, TimelineFigure};

/// The font family of every text element (registered with plotters for PNG output, named in
/// the SVG files).
pub const FONT_FAMILY: &str = "DejaVu Sans";

/// Size in pixels (width, height) of the PNG of [`states`], [`errors`], [`control`] and
/// [`overlay`] (and of the SVG canvas).
pub const SIZE: (u32, u32) = (1200, 800);

/// Size in pixels (width, height) of the PNG of [`timeline`] (and of the SVG canvas) for a
/// run in one region (three rows); every further region adds a stage row of [`TIMELINE_ROW`].
pub const TIMELINE_SIZE: (u32, u32) = (1200, 560);

/// The height in pixels each stage row beyond the first adds to a [`timeline`].
pub const TIMELINE_ROW: u32 = 150;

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

/// Most state panels in one figure: more states are split over several figures
/// (`<stem>`, `<stem>-2`, ...).
pub const STATES_PER_FIGURE: usize = 4;

/// Plots each state `x_j` of every run against the reference-model state `x_mj` (taken from the
/// first run, drawn once, dashed black), one panel per state, as in Figures 7-9 and 14-15;
/// with a time `window` `(from, to)` in seconds, the transient zoom of Figures 11-13.
///
/// `labels` names the state axes (`"x1 [position]"`, ...); states without a label are called
/// `x1`, `x2`, ... More than [`STATES_PER_FIGURE`] states are split over several figures as by
/// [`states_with`].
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
    let mut l = Labels::plain(n);
    for (j, text) in labels.iter().enumerate().take(n) {
        l.states[j] = AxisLabel::plain(*text);
    }
    let decor = Decor {
        labels: Some(l),
        ..Decor::default()
    };
    states_with(stem, title, runs, window, &decor).map(|_| ())
}

/// [`states`] with the [`Decor`]: labels with units, the reference `r` in the panel of
/// `decor.reference_on`, region thresholds on their state, marker lines and notes. A run that
/// hides an earlier identical one is named `later = earlier (identical)` in the legend and
/// drawn dashed; a curve far beyond the reference range turns its panel symmetric-log (with a
/// note). More than [`STATES_PER_FIGURE`] states go to several figures: `<stem>` holds
/// `x1..x4`, `<stem>-2` the next four, ...
///
/// Returns the files written.
///
/// # Errors
/// As [`states`].
pub fn states_with(
    stem: &Path,
    title: &str,
    runs: &[(&str, &Trace)],
    window: Option<(f64, f64)>,
    decor: &Decor,
) -> Result<Vec<PathBuf>, PlotError> {
    let n = check_runs(stem, runs)?;
    let (t0, t1) = time_range(stem, runs, window)?;
    let labels = decor.labels(n);
    let same = identical_to(runs);
    let mut panels = Vec::with_capacity(n);
    for j in 0..n {
        let mut series = run_series(runs, &same, (t0, t1), |s| s.x.get(j).copied());
        series.push(reference_series(runs, (t0, t1), j));
        if decor.reference_on == Some(j) {
            series.push(r_series(runs, (t0, t1)));
        }
        let mut p = Panel::labelled(&labels.state(j), series);
        p.scale = Some(state_scale(runs, j, decor));
        p.hlines = decor
            .thresholds
            .iter()
            .filter(|t| t.state == j)
            .map(|t| t.value)
            .collect();
        panels.push(p);
    }
    let mut legend = run_legend(runs, &same);
    legend.push(Series::legend_only(
        "reference model x_m",
        RGBColor(0, 0, 0),
        true,
    ));
    push_decor_legend(&mut legend, decor, n);
    render_pages(stem, title, legend, panels, (t0, t1), decor)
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
    errors_with(stem, title, runs, window, &Decor::default()).map(|_| ())
}

/// [`errors`] with the [`Decor`] (labels, markers, notes; thresholds and `r` are not drawn on
/// errors), split over several figures as [`states_with`]. Returns the files written.
///
/// # Errors
/// As [`states`].
pub fn errors_with(
    stem: &Path,
    title: &str,
    runs: &[(&str, &Trace)],
    window: Option<(f64, f64)>,
    decor: &Decor,
) -> Result<Vec<PathBuf>, PlotError> {
    let n = check_runs(stem, runs)?;
    let (t0, t1) = time_range(stem, runs, window)?;
    let labels = decor.labels(n);
    let same = identical_to(runs);
    let panels = (0..n)
        .map(|j| {
            let series = run_series(runs, &same, (t0, t1), |s| s.e.get(j).copied());
            let mut p = Panel::labelled(&labels.error(j), series);
            p.scale = Some(state_scale(runs, j, decor));
            p
        })
        .collect();
    let legend = run_legend(runs, &same);
    render_pages(stem, title, legend, panels, (t0, t1), decor)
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
    control_with(stem, title, runs, window, &Decor::default()).map(|_| ())
}

/// [`control`] with the [`Decor`] (the input's label and unit, markers, notes). Returns the
/// files written.
///
/// # Errors
/// As [`states`].
pub fn control_with(
    stem: &Path,
    title: &str,
    runs: &[(&str, &Trace)],
    window: Option<(f64, f64)>,
    decor: &Decor,
) -> Result<Vec<PathBuf>, PlotError> {
    let n = check_runs(stem, runs)?;
    let (t0, t1) = time_range(stem, runs, window)?;
    let labels = decor.labels(n);
    let same = identical_to(runs);
    let series = run_series(runs, &same, (t0, t1), |s| Some(s.u));
    let mut panel = Panel::labelled(&labels.input, series);
    panel.scale = input_scale(runs, decor);
    let legend = run_legend(runs, &same);
    render_pages(stem, title, legend, vec![panel], (t0, t1), decor)
}

/// Plots the adaptive parameters `F_1..F_n` and `K` over time of every run that has them (MRAC
/// and the switch controller; the parameters of the plant's current region, so a region change
/// shows as a jump), one panel each, split over several figures above [`STATES_PER_FIGURE`]
/// panels. Nothing is written when no run has parameters. Returns the files written.
///
/// # Errors
/// As [`states`].
pub fn params(
    stem: &Path,
    title: &str,
    runs: &[(&str, &Trace)],
    decor: &Decor,
) -> Result<Vec<PathBuf>, PlotError> {
    let n = check_runs(stem, runs)?;
    let with: Vec<(&str, &Trace)> = runs
        .iter()
        .filter(|(_, tr)| tr.iter().any(|s| s.params.is_some()))
        .copied()
        .collect();
    if with.is_empty() {
        return Ok(Vec::new());
    }
    let (t0, t1) = time_range(stem, &with, None)?;
    let labels = decor.labels(n);
    let same = identical_to(&with);
    let panels = (0..=n)
        .map(|j| {
            let series = run_series(&with, &same, (t0, t1), |s| {
                s.params
                    .and_then(|(f, k)| if j < n { f.get(j).copied() } else { Some(k) })
            });
            Panel::labelled(&labels.gain(j), series)
        })
        .collect();
    let mut d = decor.clone();
    d.notes
        .push("F and K of the plant's current region (a region change is a jump)".into());
    let legend = run_legend(&with, &same);
    render_pages(stem, title, legend, panels, (t0, t1), &d)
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
    let same = vec![None; runs.len()];
    Figure::new(title, run_legend(runs, &same), panels, (t0, t1)).render(stem)
}

/// Plots the timeline of one run: the plant region and the reference-model region (1-based)
/// as step plots, then one stage row per region (`pid`, `mrac`, the blend between them, and a
/// tick at its hand-over), solid while the plant is in that region and dashed (held) while it
/// is elsewhere. [`TIMELINE_SIZE`] for one region, [`TIMELINE_ROW`] taller per further region.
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
    let decor = Decor {
        markers: markers
            .iter()
            .map(|(l, t)| ((*l).to_string(), *t))
            .collect(),
        ..Decor::default()
    };
    overlay_with(stem, title, runs, &decor).map(|_| ())
}

/// [`overlay`] with the [`Decor`]: labels, `r` and the thresholds of `x1` in its panel, markers
/// and notes, identical runs named as by [`states_with`]. Returns the files written.
///
/// # Errors
/// As [`states`].
pub fn overlay_with(
    stem: &Path,
    title: &str,
    runs: &[(&str, &Trace)],
    decor: &Decor,
) -> Result<Vec<PathBuf>, PlotError> {
    let n = check_runs(stem, runs)?;
    let (t0, t1) = time_range(stem, runs, None)?;
    let labels = decor.labels(n);
    let same = identical_to(runs);
    let mut xs = run_series(runs, &same, (t0, t1), |s| s.x.first().copied());
    xs.push(reference_series(runs, (t0, t1), 0));
    if decor.reference_on == Some(0) {
        xs.push(r_series(runs, (t0, t1)));
    }
    let mut es = run_series(runs, &same, (t0, t1), |s| s.e.first().copied());
    let mut e_label = labels.error(0);
    if n > 1 {
        for (k, (_, tr)) in runs.iter().enumerate() {
            let mut s = Series::from_trace(tr, (t0, t1), PALETTE[k % PALETTE.len()], |s| {
                s.e.get(1).copied()
            });
            s.dashed = true;
            es.push(s);
        }
        let e2 = labels.error(1);
        e_label = AxisLabel {
            // The units are in the caption (the two errors may differ in unit).
            axis: "e1, e2 (dashed)".to_string(),
            caption: Some(format!(
                "{}; {} (dashed)",
                e_label.caption.unwrap_or(e_label.axis),
                e2.caption.unwrap_or(e2.axis)
            )),
        };
    }
    let us = run_series(runs, &same, (t0, t1), |s| Some(s.u));
    let mut px = Panel::labelled(&labels.state(0), xs);
    px.scale = Some(state_scale(runs, 0, decor));
    px.hlines = decor
        .thresholds
        .iter()
        .filter(|t| t.state == 0)
        .map(|t| t.value)
        .collect();
    let mut pe = Panel::labelled(&e_label, es);
    pe.scale = px.scale;
    let mut pu = Panel::labelled(&labels.input, us);
    pu.scale = input_scale(runs, decor);
    let mut legend = run_legend(runs, &same);
    legend.push(Series::legend_only(
        "reference model x_m1",
        RGBColor(0, 0, 0),
        true,
    ));
    push_decor_legend(&mut legend, decor, 1);
    render_pages(stem, title, legend, vec![px, pe, pu], (t0, t1), decor)
}

/// Legend entries for `r` and the thresholds, when drawn on one of the first `n` states.
fn push_decor_legend(legend: &mut Vec<Series>, decor: &Decor, n: usize) {
    if decor.reference_on.is_some_and(|j| j < n) {
        let mut r = Series::legend_only("reference r", R_COLOUR, false);
        r.dotted = true;
        legend.push(r);
    }
    if decor.thresholds.iter().any(|t| t.state < n) {
        legend.push(Series::legend_only(
            "region threshold",
            THRESHOLD_COLOUR,
            true,
        ));
    }
}

const R_COLOUR: RGBColor = RGBColor(110, 110, 110);
const THRESHOLD_COLOUR: RGBColor = RGBColor(170, 30, 30);

/// The reference `r` of the first run, dotted grey.
fn r_series(runs: &[(&str, &Trace)], window: (f64, f64)) -> Series {
    let mut s = match runs.first() {
        Some((_, tr)) => Series::from_trace(tr, window, R_COLOUR, |s| Some(s.r)),
        None => Series::legend_only("", R_COLOUR, false),
    };
    s.dotted = true;
    s
}

/// The reference range of state `j`: the largest magnitude of the first run's `x_mj` (and of
/// `r` when drawn there), at least 1e-12.
fn state_scale(runs: &[(&str, &Trace)], j: usize, decor: &Decor) -> f64 {
    let Some((_, tr)) = runs.first() else {
        return 1.0;
    };
    tr.iter()
        .flat_map(|s| {
            let r = if decor.reference_on == Some(j) {
                s.r
            } else {
                0.0
            };
            [s.xm.get(j).copied().unwrap_or(0.0), r]
        })
        .filter(|v| v.is_finite())
        .fold(1e-12f64, |m, v| m.max(v.abs()))
}

/// The reference range of `u`: its largest magnitude over the samples whose states are all
/// within [`SYMLOG_RATIO`] times their reference range (before a divergence); `None` when there
/// is no such sample.
fn input_scale(runs: &[(&str, &Trace)], decor: &Decor) -> Option<f64> {
    let n = runs.first().map_or(0, |(_, tr)| tr.n);
    let scales: Vec<f64> = (0..n).map(|j| state_scale(runs, j, decor)).collect();
    let m = runs
        .iter()
        .flat_map(|(_, tr)| tr.iter())
        .filter(|s| {
            s.x.iter()
                .zip(&scales)
                .all(|(x, c)| x.is_finite() && x.abs() <= SYMLOG_RATIO * c)
        })
        .map(|s| s.u.abs())
        .filter(|u| u.is_finite())
        .fold(0.0f64, f64::max);
    (m > 0.0).then_some(m)
}

/// Renders `panels` as one figure, or as several of at most [`STATES_PER_FIGURE`] panels each
/// (as even as can be: 9 panels are 3 figures of 3): `<stem>` then `<stem>-2`, ..., each title
/// naming its first and last panel (`x1-x4, figure 1 of 2`). Returns the files written.
fn render_pages(
    stem: &Path,
    title: &str,
    legend: Vec<Series>,
    panels: Vec<Panel>,
    x: (f64, f64),
    decor: &Decor,
) -> Result<Vec<PathBuf>, PlotError> {
    let pages = panels.len().div_ceil(STATES_PER_FIGURE).max(1);
    let per_page = panels.len().div_ceil(pages).max(1);
    let mut files = Vec::new();
    let markers: Vec<(String, f64)> = decor
        .markers
        .iter()
        .filter(|(_, t)| t.is_finite() && *t >= x.0 && *t <= x.1)
        .cloned()
        .collect();
    for (p, chunk) in panels.chunks(per_page).enumerate() {
        let (page_stem, page_title) = if pages == 1 {
            (stem.to_path_buf(), title.to_string())
        } else {
            let mut s = stem.as_os_str().to_owned();
            if p > 0 {
                s.push(format!("-{}", p + 1));
            }
            let first = chunk.first().map_or("", Panel::symbol);
            let last = chunk.last().map_or("", Panel::symbol);
            (
                PathBuf::from(s),
                format!("{title} ({first}-{last}, figure {} of {pages})", p + 1),
            )
        };
        let mut fig = Figure::new(&page_title, legend.clone(), chunk.to_vec(), x);
        fig.markers.clone_from(&markers);
        fig.notes.clone_from(&decor.notes);
        fig.render(&page_stem)?;
        files.push(figure::with_suffix(&page_stem, "svg"));
        files.push(figure::with_suffix(&page_stem, "png"));
    }
    Ok(files)
}

/// One solid series per run in palette order; a run identical to an earlier one (`same`) is
/// dashed so that the curve under it still shows.
fn run_series(
    runs: &[(&str, &Trace)],
    same: &[Option<usize>],
    window: (f64, f64),
    value: impl Fn(&pwlctl_sim::trace::Sample) -> Option<f64> + Copy,
) -> Vec<Series> {
    runs.iter()
        .enumerate()
        .map(|(k, (_, tr))| {
            let mut s = Series::from_trace(tr, window, PALETTE[k % PALETTE.len()], value);
            s.dashed = same.get(k).is_some_and(Option::is_some);
            s
        })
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

/// One legend entry per run; a run identical to an earlier one reads `later = earlier
/// (identical)` and is dashed like its curves.
fn run_legend(runs: &[(&str, &Trace)], same: &[Option<usize>]) -> Vec<Series> {
    runs.iter()
        .enumerate()
        .map(|(k, (name, _))| {
            let colour = PALETTE[k % PALETTE.len()];
            match same.get(k).copied().flatten() {
                Some(j) => Series::legend_only(
                    &format!("{name} = {} (identical)", runs[j].0),
                    colour,
                    true,
                ),
                None => Series::legend_only(name, colour, false),
            }
        })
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

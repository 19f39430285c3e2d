//! Figures of studies (`pwlctl sweep`): a metric against a grid parameter (one line per
//! variant), box plots per variant, and the win map of a two-parameter grid.
//!
//! Like every figure of this crate each function writes `<stem>.svg` and `<stem>.png`. A
//! logarithmic axis is drawn as the base-10 logarithm of the values with `10^k` tick labels;
//! values that cannot be drawn on it (non-finite, or not positive on a log axis) are left out.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::figure::{DrawResult, Scene, font};
use crate::{PALETTE, PlotError, SIZE};

/// One panel of [`metric_lines`]: a y label and one polyline per variant.
#[derive(Debug, Clone, PartialEq)]
pub struct LinePanel {
    /// The y axis label (`all.mse.x1`).
    pub y_label: String,
    /// Per variant: its name and its `(x, y)` points in x order.
    pub lines: Vec<(String, Vec<(f64, f64)>)>,
}

/// One panel of [`box_plots`]: a y label and the values of each variant.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxPanel {
    /// The y axis label.
    pub y_label: String,
    /// Per variant: its name and its values.
    pub groups: Vec<(String, Vec<f64>)>,
}

fn colour(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

fn to_axis(v: f64, log: bool) -> Option<f64> {
    if !v.is_finite() {
        None
    } else if log {
        (v > 0.0).then(|| v.log10())
    } else {
        // Absurd values are drawn at the edge of a finite axis (see `figure::CLIP`).
        Some(v.clamp(-crate::figure::CLIP, crate::figure::CLIP))
    }
}

fn label(v: f64, log: bool, span: f64) -> String {
    if log {
        let p = 10f64.powf(v);
        format!("{p:.1e}")
    } else if span.abs() > 0.0 && (span.abs() < 1e-3 || span.abs() >= 1e5) {
        format!("{v:.2e}")
    } else {
        let digits = (2.0 - span.abs().log10().floor()).clamp(0.0, 8.0) as usize;
        format!("{v:.digits$}")
    }
}

/// Whether values spanning `[lo, hi]` (all positive) read better on a log axis: a ratio of at
/// least 30.
pub fn wants_log(values: impl Iterator<Item = f64>) -> bool {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        if v <= 0.0 {
            return false;
        }
        lo = lo.min(v);
        hi = hi.max(v);
    }
    lo.is_finite() && hi / lo >= 30.0
}

fn range(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let pad = if hi > lo { 0.05 * (hi - lo) } else { 0.5 };
    Some((lo - pad, hi + pad))
}

struct Lines {
    title: String,
    x_label: String,
    log_x: bool,
    panels: Vec<(LinePanel, bool)>,
}

impl Scene for Lines {
    fn size(&self) -> (u32, u32) {
        SIZE
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let area = root.titled(&self.title, font(28))?;
        let rows = area.split_evenly((self.panels.len().max(1), 1));
        for ((p, log_y), a) in self.panels.iter().zip(rows.iter()) {
            let pts = |k: usize| -> Vec<(f64, f64)> {
                p.lines[k]
                    .1
                    .iter()
                    .filter_map(|&(x, y)| Some((to_axis(x, self.log_x)?, to_axis(y, *log_y)?)))
                    .collect()
            };
            let all: Vec<(f64, f64)> = (0..p.lines.len()).flat_map(pts).collect();
            let (Some(xr), Some(yr)) = (
                range(all.iter().map(|q| q.0)),
                range(all.iter().map(|q| q.1)),
            ) else {
                a.draw(&Text::new(
                    format!("{}: no completed run", p.y_label),
                    (60, 40),
                    font(20),
                ))?;
                continue;
            };
            let mut ch = ChartBuilder::on(a)
                .margin(12)
                .x_label_area_size(52)
                .y_label_area_size(100)
                .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
            let (sx, sy) = (xr.1 - xr.0, yr.1 - yr.0);
            let (lx, ly) = (self.log_x, *log_y);
            ch.configure_mesh()
                .x_desc(self.x_label.as_str())
                .y_desc(p.y_label.as_str())
                .label_style(font(16))
                .axis_desc_style(font(18))
                .x_label_formatter(&|v| label(*v, lx, sx))
                .y_label_formatter(&|v| label(*v, ly, sy))
                .draw()?;
            for (k, (name, _)) in p.lines.iter().enumerate() {
                let c = colour(k);
                let q = pts(k);
                ch.draw_series(LineSeries::new(q.clone(), c.stroke_width(2)))?
                    .label(name.as_str())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3))
                    });
                ch.draw_series(q.into_iter().map(|pt| Circle::new(pt, 4, c.filled())))?;
            }
            ch.configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(font(16))
                .position(SeriesLabelPosition::UpperRight)
                .draw()?;
        }
        Ok(())
    }
}

/// A metric against a grid parameter: one panel per entry of `panels` (one per state), one
/// line per variant. `log_x` draws the parameter on a log axis; each panel's y axis is
/// logarithmic when [`wants_log`] says so.
///
/// # Errors
/// [`PlotError`] when there is no panel or a file cannot be written.
pub fn metric_lines(
    stem: &Path,
    title: &str,
    x_label: &str,
    panels: &[LinePanel],
    log_x: bool,
) -> Result<(), PlotError> {
    if panels.is_empty() {
        return Err(PlotError::NoRuns {
            stem: stem.to_path_buf(),
        });
    }
    Lines {
        title: title.to_string(),
        x_label: x_label.to_string(),
        log_x,
        panels: panels
            .iter()
            .map(|p| {
                let log = wants_log(p.lines.iter().flat_map(|l| l.1.iter().map(|q| q.1)));
                (p.clone(), log)
            })
            .collect(),
    }
    .render(stem)
}

struct Boxes {
    title: String,
    panels: Vec<(BoxPanel, bool)>,
}

impl Scene for Boxes {
    fn size(&self) -> (u32, u32) {
        SIZE
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let area = root.titled(&self.title, font(28))?;
        let cols = area.split_evenly((1, self.panels.len().max(1)));
        for ((p, log), a) in self.panels.iter().zip(cols.iter()) {
            let groups: Vec<Vec<f64>> = p
                .groups
                .iter()
                .map(|(_, v)| {
                    let mut v: Vec<f64> = v.iter().filter_map(|&x| to_axis(x, *log)).collect();
                    v.sort_by(f64::total_cmp);
                    v
                })
                .collect();
            let Some(yr) = range(groups.iter().flatten().copied()) else {
                a.draw(&Text::new(
                    format!("{}: no completed run", p.y_label),
                    (60, 40),
                    font(20),
                ))?;
                continue;
            };
            let ng = p.groups.len();
            let names: Vec<String> = p.groups.iter().map(|g| g.0.clone()).collect();
            let mut ch = ChartBuilder::on(a)
                .margin(14)
                .x_label_area_size(52)
                .y_label_area_size(100)
                .build_cartesian_2d(0.0..ng as f64, yr.0..yr.1)?;
            let sy = yr.1 - yr.0;
            let ly = *log;
            ch.configure_mesh()
                .disable_x_mesh()
                .x_labels(ng.max(1) * 2 + 1)
                .x_label_formatter(&|v| {
                    let k = v.floor() as usize;
                    if (v - k as f64 - 0.5).abs() < 0.26 {
                        names.get(k).cloned().unwrap_or_default()
                    } else {
                        String::new()
                    }
                })
                .y_label_formatter(&|v| label(*v, ly, sy))
                .y_desc(p.y_label.as_str())
                .label_style(font(16))
                .axis_desc_style(font(18))
                .draw()?;
            for (k, v) in groups.iter().enumerate() {
                if v.is_empty() {
                    continue;
                }
                let q = |f: f64| {
                    let h = f * (v.len() - 1) as f64;
                    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
                    v[lo] + (h - lo as f64) * (v[hi] - v[lo])
                };
                let c = colour(k);
                let x = k as f64 + 0.5;
                let (q05, q25, q50, q75, q95) = (q(0.05), q(0.25), q(0.5), q(0.75), q(0.95));
                ch.draw_series([Rectangle::new(
                    [(x - 0.25, q25), (x + 0.25, q75)],
                    c.mix(0.3).filled(),
                )])?;
                ch.draw_series([Rectangle::new(
                    [(x - 0.25, q25), (x + 0.25, q75)],
                    c.stroke_width(2),
                )])?;
                ch.draw_series([
                    PathElement::new(
                        vec![(x - 0.25, q50), (x + 0.25, q50)],
                        BLACK.stroke_width(3),
                    ),
                    PathElement::new(vec![(x, q75), (x, q95)], c.stroke_width(2)),
                    PathElement::new(vec![(x, q25), (x, q05)], c.stroke_width(2)),
                    PathElement::new(vec![(x - 0.1, q95), (x + 0.1, q95)], c.stroke_width(2)),
                    PathElement::new(vec![(x - 0.1, q05), (x + 0.1, q05)], c.stroke_width(2)),
                ])?;
                ch.draw_series(
                    v.iter()
                        .filter(|&&y| y < q05 || y > q95)
                        .map(|&y| Circle::new((x, y), 3, c.stroke_width(1))),
                )?;
            }
        }
        Ok(())
    }
}

/// Box plots of each variant's values, one panel per entry of `panels` (one per state): the box
/// from the 25 % to the 75 % quantile, the median in black, whiskers to the 5 % and 95 %
/// quantiles, the values beyond them as circles. Each panel's y axis is logarithmic when
/// [`wants_log`] says so.
///
/// # Errors
/// [`PlotError`] when there is no panel or a file cannot be written.
pub fn box_plots(stem: &Path, title: &str, panels: &[BoxPanel]) -> Result<(), PlotError> {
    if panels.is_empty() {
        return Err(PlotError::NoRuns {
            stem: stem.to_path_buf(),
        });
    }
    Boxes {
        title: title.to_string(),
        panels: panels
            .iter()
            .map(|p| {
                let log = wants_log(p.groups.iter().flat_map(|g| g.1.iter().copied()));
                (p.clone(), log)
            })
            .collect(),
    }
    .render(stem)
}

/// The data of [`win_map`].
#[derive(Debug, Clone, PartialEq)]
pub struct WinMap {
    /// The x parameter's name.
    pub x_label: String,
    /// The y parameter's name.
    pub y_label: String,
    /// The x values' labels, left to right.
    pub x_ticks: Vec<String>,
    /// The y values' labels, bottom to top.
    pub y_ticks: Vec<String>,
    /// The variants' names (legend, in palette order).
    pub variants: Vec<String>,
    /// `cells[j][i]`: the variant that won at `(x_i, y_j)` (the most samples there), `None` when
    /// none did.
    pub cells: Vec<Vec<Option<usize>>>,
}

struct WinScene {
    title: String,
    map: WinMap,
}

impl Scene for WinScene {
    fn size(&self) -> (u32, u32) {
        SIZE
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let area = root.titled(&self.title, font(28))?;
        let m = &self.map;
        let (nx, ny) = (m.x_ticks.len().max(1), m.y_ticks.len().max(1));
        let mut ch = ChartBuilder::on(&area)
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(110)
            .build_cartesian_2d(0.0..nx as f64, 0.0..ny as f64)?;
        let tick = |ticks: &[String], v: f64| {
            let k = v.floor() as usize;
            if (v - k as f64 - 0.5).abs() < 0.01 {
                ticks.get(k).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        ch.configure_mesh()
            .disable_mesh()
            .x_labels(2 * nx + 1)
            .y_labels(2 * ny + 1)
            .x_label_formatter(&|v| tick(&m.x_ticks, *v))
            .y_label_formatter(&|v| tick(&m.y_ticks, *v))
            .x_desc(m.x_label.as_str())
            .y_desc(m.y_label.as_str())
            .label_style(font(16))
            .axis_desc_style(font(18))
            .draw()?;
        for (j, row) in m.cells.iter().enumerate() {
            for (i, w) in row.iter().enumerate() {
                let (x, y) = (i as f64, j as f64);
                let fill = w.map_or(RGBColor(220, 220, 220), colour);
                ch.draw_series([Rectangle::new([(x, y), (x + 1.0, y + 1.0)], fill.filled())])?;
                ch.draw_series([Rectangle::new(
                    [(x, y), (x + 1.0, y + 1.0)],
                    WHITE.stroke_width(2),
                )])?;
            }
        }
        for (k, name) in m.variants.iter().enumerate() {
            let c = colour(k);
            ch.draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                .label(name.as_str())
                .legend(move |(x, y)| Rectangle::new([(x, y - 8), (x + 20, y + 8)], c.filled()));
        }
        let grey = RGBColor(220, 220, 220);
        ch.draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label("no winner")
            .legend(move |(x, y)| Rectangle::new([(x, y - 8), (x + 20, y + 8)], grey.filled()));
        ch.configure_series_labels()
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .label_font(font(16))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
        Ok(())
    }
}

/// The win map of a two-parameter grid: one cell per grid point, coloured by the variant that
/// won there (grey: no variant beat all the others).
///
/// # Errors
/// [`PlotError`] when the map has no cell or a file cannot be written.
pub fn win_map(stem: &Path, title: &str, map: &WinMap) -> Result<(), PlotError> {
    if map.cells.is_empty() || map.x_ticks.is_empty() {
        return Err(PlotError::NoRuns {
            stem: stem.to_path_buf(),
        });
    }
    WinScene {
        title: title.to_string(),
        map: map.clone(),
    }
    .render(stem)
}

//! The figure model (panels of line series over a shared time axis) and its drawing on any
//! plotters backend; [`render`] draws a scene twice, to SVG and to PNG.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::register_font;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use pwlctl_core::Stage;
use pwlctl_sim::trace::{Sample, Trace};

use crate::explain::{AxisLabel, SYMLOG_RATIO, needs_symlog, symlog, symlog_inv};
use crate::{FONT_FAMILY, PALETTE, PlotError, SIZE, TIMELINE_ROW, TIMELINE_SIZE};

/// The bundled DejaVu Sans (assets/README.md).
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

// Font sizes (px).
const TITLE_FONT: u32 = 28;
const DESC_FONT: u32 = 22;
const TICK_FONT: u32 = 18;
const LEGEND_FONT: u32 = 20;
const MARKER_FONT: u32 = 17;

// Panel layout (px).
const MARGIN_LEFT: u32 = 12;
const MARGIN_RIGHT: u32 = 28;
const Y_LABEL_AREA: u32 = 88;
const X_LABEL_AREA: u32 = 34;
const X_DESC_EXTRA: u32 = 30;
const LEGEND_ROW: u32 = 30;
const MARKER_ROW: u32 = 22;
const NOTE_ROW: u32 = 24;
const NOTE_FONT: u32 = 18;
const CAPTION_FONT: u32 = 18;
const CAPTION_ROW: u32 = 22;
/// The least vertical distance (px) between two drawn y tick labels.
const MIN_TICK_GAP: i32 = 20;

const LINE_WIDTH: u32 = 2;
/// Columns of the min/max decimation (about one per pixel of the plotting width).
const BUCKETS: f64 = SIZE.0 as f64;

/// Registers the bundled font under [`FONT_FAMILY`] and `sans-serif` (once per process).
fn ensure_font(stem: &Path) -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        register_font(FONT_FAMILY, FontStyle::Normal, FONT_BYTES).is_ok()
            && register_font("sans-serif", FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font {
            stem: stem.to_path_buf(),
        })
    }
}

pub(crate) fn font(size: u32) -> TextStyle<'static> {
    (FONT_FAMILY, size).into_font().color(&BLACK)
}

/// `<stem>.<ext>`, the suffix appended (a stem's own dots are kept).
pub(crate) fn with_suffix(stem: &Path, ext: &str) -> PathBuf {
    let mut s: OsString = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

pub(crate) type DrawResult<DB> =
    Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Something drawable on any backend.
pub(crate) trait Scene {
    /// Canvas size (px).
    fn size(&self) -> (u32, u32);
    /// Draws on a white canvas.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;

    /// Writes `<stem>.svg` and `<stem>.png`.
    fn render(&self, stem: &Path) -> Result<(), PlotError>
    where
        Self: Sized,
    {
        ensure_font(stem)?;
        if let Some(dir) = stem.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir).map_err(|source| PlotError::Io {
                dir: dir.to_path_buf(),
                source,
            })?;
        }
        let svg = with_suffix(stem, "svg");
        let root = SVGBackend::new(&svg, self.size()).into_drawing_area();
        draw_all(self, &root).map_err(|e| PlotError::Draw {
            file: svg.clone(),
            reason: e.to_string(),
        })?;
        drop(root);
        let png = with_suffix(stem, "png");
        let root = BitMapBackend::new(&png, self.size()).into_drawing_area();
        draw_all(self, &root).map_err(|e| PlotError::Draw {
            file: png.clone(),
            reason: e.to_string(),
        })
    }
}

fn draw_all<DB: DrawingBackend, S: Scene>(
    scene: &S,
    root: &DrawingArea<DB, Shift>,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    scene.draw(root)?;
    root.present()
}

/// A line (possibly broken at non-finite samples) or a legend entry.
#[derive(Debug, Clone)]
pub(crate) struct Series {
    pub(crate) label: String,
    pub(crate) color: RGBColor,
    pub(crate) dashed: bool,
    /// Dotted (the reference `r`); wins over `dashed`.
    pub(crate) dotted: bool,
    /// Finite polylines in time order.
    pub(crate) segments: Vec<Vec<(f64, f64)>>,
}

impl Series {
    /// A legend entry without data.
    pub(crate) fn legend_only(label: &str, color: RGBColor, dashed: bool) -> Self {
        Self {
            label: label.to_string(),
            color,
            dashed,
            dotted: false,
            segments: Vec::new(),
        }
    }

    /// `value` of the samples of `tr` with `t` in `window`, broken where it is missing or not
    /// finite, min/max-decimated to [`BUCKETS`] columns over the window.
    pub(crate) fn from_trace(
        tr: &Trace,
        window: (f64, f64),
        color: RGBColor,
        value: impl Fn(&Sample) -> Option<f64>,
    ) -> Self {
        let mut segments = Vec::new();
        let mut cur: Vec<(f64, f64)> = Vec::new();
        for s in tr.iter() {
            if !(s.t >= window.0 && s.t <= window.1) {
                continue;
            }
            match value(&s) {
                Some(v) if v.is_finite() => cur.push((s.t, v)),
                _ => {
                    if !cur.is_empty() {
                        segments.push(decimate(std::mem::take(&mut cur), window));
                    }
                }
            }
        }
        if !cur.is_empty() {
            segments.push(decimate(cur, window));
        }
        Self {
            label: String::new(),
            color,
            dashed: false,
            dotted: false,
            segments,
        }
    }

    fn style(&self) -> ShapeStyle {
        ShapeStyle {
            color: self.color.to_rgba(),
            filled: false,
            stroke_width: LINE_WIDTH,
        }
    }
}

/// Keeps, per column of `window` ([`BUCKETS`] columns), the first, lowest, highest and last
/// point in time order: the drawn envelope is unchanged while long traces stay small.
fn decimate(points: Vec<(f64, f64)>, window: (f64, f64)) -> Vec<(f64, f64)> {
    if (points.len() as f64) <= 4.0 * BUCKETS {
        return points;
    }
    let width = window.1 - window.0;
    let column = |t: f64| ((t - window.0) / width * BUCKETS).floor() as i64;
    let mut out = Vec::new();
    let mut i = 0;
    while i < points.len() {
        let c = column(points[i].0);
        let mut j = i;
        let (mut lo, mut hi) = (i, i);
        while j < points.len() && column(points[j].0) == c {
            if points[j].1 < points[lo].1 {
                lo = j;
            }
            if points[j].1 > points[hi].1 {
                hi = j;
            }
            j += 1;
        }
        let mut keep = [i, lo, hi, j - 1];
        keep.sort_unstable();
        let mut last = usize::MAX;
        for k in keep {
            if k != last {
                out.push(points[k]);
                last = k;
            }
        }
        i = j;
    }
    out
}

/// One chart of a figure.
#[derive(Debug, Clone)]
pub(crate) struct Panel {
    y_desc: String,
    series: Vec<Series>,
    /// Text above the plotting area (the quantity's name and unit).
    pub(crate) caption: Option<String>,
    /// Horizontal lines (region thresholds) at these values.
    pub(crate) hlines: Vec<f64>,
    /// The size of the values the panel is about (the reference's largest magnitude): curves
    /// beyond [`SYMLOG_RATIO`] times it put the panel on a symmetric-log axis.
    pub(crate) scale: Option<f64>,
}

/// How a panel's values map to its y axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Axis {
    Linear,
    /// [`symlog`] with linear range `c`.
    SymLog(f64),
}

impl Axis {
    fn map(self, v: f64) -> f64 {
        match self {
            Self::Linear => v,
            Self::SymLog(c) => symlog(v, c),
        }
    }
}

/// The largest magnitude an axis shows: values beyond are drawn at the edge (the simulator
/// calls a state beyond 1e150 diverged), so that no span or tick computation overflows.
pub(crate) const CLIP: f64 = 1e150;

impl Panel {
    pub(crate) fn new(y_desc: String, series: Vec<Series>) -> Self {
        Self {
            y_desc,
            series,
            caption: None,
            hlines: Vec::new(),
            scale: None,
        }
    }

    /// A panel labelled by `label` (axis text and caption).
    pub(crate) fn labelled(label: &AxisLabel, series: Vec<Series>) -> Self {
        let mut p = Self::new(label.axis.clone(), series);
        p.caption.clone_from(&label.caption);
        p
    }

    /// The quantity's symbol: the axis text without its unit (`x1` of `x1 [mm]`).
    pub(crate) fn symbol(&self) -> &str {
        self.y_desc.split(" [").next().unwrap_or(&self.y_desc)
    }

    fn values(&self) -> impl Iterator<Item = f64> + '_ {
        self.series
            .iter()
            .flat_map(|s| s.segments.iter().flatten())
            .map(|p| p.1)
    }

    /// The largest finite magnitude of the data.
    pub(crate) fn max_abs(&self) -> f64 {
        self.values().fold(0.0f64, |m, v| m.max(v.abs()))
    }

    /// Linear, or symmetric-log when the data exceed [`SYMLOG_RATIO`] times the panel's scale
    /// (without one: the median magnitude of the data) or [`SYMLOG_ABSOLUTE`]; the linear
    /// range of the symmetric-log axis is that scale.
    pub(crate) fn axis(&self) -> Axis {
        let max = self.max_abs();
        let scale = self
            .scale
            .filter(|s| s.is_finite() && *s > 0.0)
            .or_else(|| {
                let mut v: Vec<f64> = self.values().map(f64::abs).filter(|v| *v > 0.0).collect();
                if v.is_empty() {
                    return None;
                }
                let mid = v.len() / 2;
                let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
                Some(*m)
            });
        match scale {
            Some(c) if needs_symlog(max, c) => Axis::SymLog(c),
            None if needs_symlog(max, f64::NAN) => Axis::SymLog(1.0),
            _ => Axis::Linear,
        }
    }

    /// The finite data range on `axis`, padded by 6 % (or by a fixed amount for constant data).
    fn y_range(&self, axis: Axis) -> (f64, f64) {
        let (lo, hi) = self
            .values()
            .map(|v| axis.map(v))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
        if !(lo.is_finite() && hi.is_finite()) {
            return (-1.0, 1.0);
        }
        // Keep the span finite for absurd (diverged) values: both ends clipped to +-CLIP (so
        // that data all beyond one end still gives lo <= hi).
        let (lo, hi) = (lo.clamp(-CLIP, CLIP), hi.clamp(-CLIP, CLIP));
        let span = hi - lo;
        if span <= 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
            let pad = (lo.abs() * 0.1).max(0.5);
            return (lo - pad, hi + pad);
        }
        (lo - 0.06 * span, hi + 0.06 * span)
    }
}

/// Stacked panels over one time axis, a title, a legend strip, and optional marker lines.
#[derive(Debug, Clone)]
pub(crate) struct Figure {
    title: String,
    legend: Vec<Series>,
    panels: Vec<Panel>,
    x: (f64, f64),
    /// Labelled vertical lines (label, time).
    pub(crate) markers: Vec<(String, f64)>,
    /// Lines of text under the legend.
    pub(crate) notes: Vec<String>,
}

impl Figure {
    pub(crate) fn new(title: &str, legend: Vec<Series>, panels: Vec<Panel>, x: (f64, f64)) -> Self {
        Self {
            title: title.to_string(),
            legend,
            panels,
            x,
            markers: Vec::new(),
            notes: Vec::new(),
        }
    }

    /// Horizontal position (px, in a full-width panel) of time `t` in the plotting area.
    fn x_pixel(&self, width: u32, t: f64) -> i32 {
        let left = f64::from(MARGIN_LEFT + Y_LABEL_AREA);
        let right = f64::from(width.saturating_sub(MARGIN_RIGHT));
        (left + (t - self.x.0) / (self.x.1 - self.x.0) * (right - left)).round() as i32
    }
}

impl Scene for Figure {
    fn size(&self) -> (u32, u32) {
        SIZE
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let area = root.titled(&self.title, font(TITLE_FONT))?;
        let (width, _) = area.dim_in_pixel();

        // Legend strip: entries left to right, wrapped into rows.
        let left = (MARGIN_LEFT + Y_LABEL_AREA) as i32;
        let right = width.saturating_sub(MARGIN_RIGHT) as i32;
        let mut placed = Vec::new();
        let (mut x, mut row) = (left, 0u32);
        for s in &self.legend {
            let (tw, _) = area.estimate_text_size(&s.label, &font(LEGEND_FONT))?;
            let w = 44 + tw as i32;
            if x + w > right && x > left {
                x = left;
                row += 1;
            }
            placed.push((s, x, row));
            x += w + 28;
        }
        let legend_h = if placed.is_empty() {
            0
        } else {
            (row + 1) * LEGEND_ROW + 8
        };
        let (legend_area, rest) = area.split_vertically(legend_h);
        for (s, x, row) in placed {
            let y = (row * LEGEND_ROW + LEGEND_ROW / 2 + 2) as i32;
            draw_sample_line(&legend_area, s, (x, y), 36)?;
            legend_area.draw(&Text::new(
                s.label.clone(),
                (x + 44, y),
                font(LEGEND_FONT).pos(Pos::new(HPos::Left, VPos::Center)),
            ))?;
        }

        // Notes: the caller's, then one per symmetric-log panel.
        let axes: Vec<Axis> = self.panels.iter().map(Panel::axis).collect();
        let mut notes = self.notes.clone();
        for (p, a) in self.panels.iter().zip(&axes) {
            if let Axis::SymLog(c) = a {
                notes.push(format!(
                    "{}: symmetric-log axis, the values reach {} (beyond {} x the reference \
                     range {}); about linear within +-{}",
                    p.y_desc,
                    short(p.max_abs()),
                    short(SYMLOG_RATIO),
                    short(*c),
                    short(*c)
                ));
            }
        }
        let (note_area, rest) = rest.split_vertically(notes.len() as u32 * NOTE_ROW);
        for (i, note) in notes.iter().enumerate() {
            note_area.draw(&Text::new(
                note.clone(),
                (left, (i as u32 * NOTE_ROW + NOTE_ROW / 2) as i32),
                font(NOTE_FONT)
                    .color(&RGBColor(120, 40, 0))
                    .pos(Pos::new(HPos::Left, VPos::Center)),
            ))?;
        }

        // Marker label strip: each label right of its line, stacked in rows where they meet.
        let mut labels = Vec::new();
        let mut row_ends: Vec<i32> = Vec::new();
        for (label, t) in &self.markers {
            let (tw, _) = area.estimate_text_size(label, &font(MARKER_FONT))?;
            let px = self.x_pixel(width, *t);
            let tw = tw as i32;
            let x0 = if px + 4 + tw > width as i32 {
                px - 4 - tw
            } else {
                px + 4
            };
            let r = row_ends
                .iter()
                .position(|&end| end + 8 < x0)
                .unwrap_or(row_ends.len());
            if r == row_ends.len() {
                row_ends.push(x0 + tw);
            } else {
                row_ends[r] = x0 + tw;
            }
            labels.push((label, px, x0, r));
        }
        let strip_h = row_ends.len() as u32 * MARKER_ROW;
        let (strip, rest) = rest.split_vertically(strip_h);
        let grey = RGBColor(90, 90, 90);
        for (label, px, x0, r) in labels {
            let y = (r as u32 * MARKER_ROW + MARKER_ROW / 2) as i32;
            strip.draw(&Text::new(
                label.clone(),
                (x0, y),
                font(MARKER_FONT)
                    .color(&grey)
                    .pos(Pos::new(HPos::Left, VPos::Center)),
            ))?;
            strip.draw(&PathElement::new(
                vec![(px, y - 6), (px, strip_h as i32)],
                ShapeStyle::from(grey).stroke_width(1),
            ))?;
        }

        // Panels: equal plotting heights, the last one taller by the axis description.
        let k = self.panels.len().max(1) as u32;
        let (_, h) = rest.dim_in_pixel();
        let base = h.saturating_sub(X_DESC_EXTRA) / k;
        let breaks: Vec<u32> = (1..k).map(|i| i * base).collect();
        let areas = rest.split_by_breakpoints(Vec::<u32>::new(), breaks);
        for (i, ((p, a), axis)) in self.panels.iter().zip(&areas).zip(&axes).enumerate() {
            self.draw_panel(a, p, *axis, i + 1 == self.panels.len())?;
        }
        Ok(())
    }
}

impl Figure {
    fn draw_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        p: &Panel,
        axis: Axis,
        last: bool,
    ) -> DrawResult<DB> {
        let (y0, y1) = p.y_range(axis);
        let top = if p.caption.is_some() { CAPTION_ROW } else { 0 };
        if let Some(c) = &p.caption {
            area.draw(&Text::new(
                c.clone(),
                ((MARGIN_LEFT + Y_LABEL_AREA) as i32, (top / 2 + 4) as i32),
                font(CAPTION_FONT)
                    .color(&RGBColor(50, 50, 50))
                    .pos(Pos::new(HPos::Left, VPos::Center)),
            ))?;
        }
        let mut chart = ChartBuilder::on(area)
            .margin_top(8 + top)
            .margin_bottom(4)
            .margin_left(MARGIN_LEFT)
            .margin_right(MARGIN_RIGHT)
            .x_label_area_size(X_LABEL_AREA + if last { X_DESC_EXTRA } else { 0 })
            .y_label_area_size(Y_LABEL_AREA)
            .build_cartesian_2d(self.x.0..self.x.1, y0..y1)?;
        let yf = |v: &f64| tick(*v, y1 - y0);
        let xf = |v: &f64| tick(*v, self.x.1 - self.x.0);
        let mut mesh = chart.configure_mesh();
        mesh.label_style(font(TICK_FONT))
            .axis_desc_style(font(DESC_FONT))
            .y_desc(p.y_desc.clone())
            .x_labels(12)
            .x_label_formatter(&xf)
            .y_label_formatter(&yf)
            .max_light_lines(2)
            .light_line_style(RGBColor(240, 240, 240))
            .bold_line_style(RGBColor(215, 215, 215))
            .axis_style(RGBColor(60, 60, 60));
        match axis {
            Axis::Linear => {
                mesh.y_labels(6);
            }
            Axis::SymLog(_) => {
                // Decade ticks are drawn below; plotters' evenly spaced ones would read wrong.
                mesh.y_labels(0);
            }
        }
        if last {
            mesh.x_desc("t [s]");
        }
        mesh.draw()?;
        if let Axis::SymLog(c) = axis {
            let ticks: Vec<((i32, i32), String)> = symlog_ticks((y0, y1), c)
                .into_iter()
                .map(|(y, label)| (chart.backend_coord(&(self.x.0, y)), label))
                .collect();
            for (y, _) in symlog_ticks((y0, y1), c) {
                chart.draw_series(LineSeries::new(
                    [(self.x.0, y), (self.x.1, y)],
                    ShapeStyle::from(RGBColor(215, 215, 215)).stroke_width(1),
                ))?;
            }
            draw_y_tick_labels(area, &ticks)?;
        }

        if y0 < 0.0 && y1 > 0.0 {
            chart.draw_series(LineSeries::new(
                [(self.x.0, 0.0), (self.x.1, 0.0)],
                ShapeStyle::from(RGBColor(150, 150, 150)).stroke_width(1),
            ))?;
        }
        let grey = RGBColor(90, 90, 90);
        for (_, t) in &self.markers {
            chart.draw_series(DashedLineSeries::new(
                [(*t, y0), (*t, y1)],
                6,
                4,
                ShapeStyle::from(grey).stroke_width(1),
            ))?;
        }
        // Region thresholds: dash-dotted dark red across the panel.
        let red = RGBColor(170, 30, 30);
        for v in p.hlines.iter().map(|v| axis.map(*v)) {
            if v.is_finite() && v > y0 && v < y1 {
                chart.draw_series(DashedLineSeries::new(
                    [(self.x.0, v), (self.x.1, v)],
                    12,
                    5,
                    ShapeStyle::from(red).stroke_width(1),
                ))?;
            }
        }
        // Keep absurd values near the plot so no backend rasterises enormous lines.
        let (lo, hi) = (y0 - (y1 - y0), y1 + (y1 - y0));
        for s in &p.series {
            for seg in &s.segments {
                let pts: Vec<(f64, f64)> = seg
                    .iter()
                    .map(|&(t, v)| (t, axis.map(v).clamp(lo, hi)))
                    .collect();
                for piece in split_sharp(&pts, |p| chart.backend_coord(p)) {
                    if s.dotted {
                        chart.draw_series(DashedLineSeries::new(piece, 3, 4, s.style()))?;
                    } else if s.dashed {
                        chart.draw_series(DashedLineSeries::new(piece, 10, 6, s.style()))?;
                    } else {
                        chart.draw_series(LineSeries::new(piece, s.style()))?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// Tick labels right-aligned left of the plotting area at absolute pixels `(x, y)` (`x` the
/// plotting area's left edge).
/// Ticks closer than [`MIN_TICK_GAP`] px to an earlier one are left out (earlier ones win).
fn draw_y_tick_labels<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    ticks: &[((i32, i32), String)],
) -> DrawResult<DB> {
    let (bx, by) = area.get_base_pixel();
    let mut kept: Vec<i32> = Vec::new();
    for ((x, y), label) in ticks {
        if kept.iter().any(|k| (k - y).abs() < MIN_TICK_GAP) {
            continue;
        }
        kept.push(*y);
        area.draw(&Text::new(
            label.clone(),
            (x - bx - 8, y - by),
            font(TICK_FONT).pos(Pos::new(HPos::Right, VPos::Center)),
        ))?;
    }
    Ok(())
}

/// The ticks of a symmetric-log axis spanning `(lo, hi)` (transformed values) with linear
/// range `c`: 0 and the powers of ten of magnitude at least `c` (every k-th decade, so about
/// five per sign), as `(transformed position, label)`.
pub(crate) fn symlog_ticks((lo, hi): (f64, f64), c: f64) -> Vec<(f64, String)> {
    let mut out = Vec::new();
    if lo <= 0.0 && hi >= 0.0 {
        out.push((0.0, "0".to_string()));
    }
    let vmax = symlog_inv(hi.max(-lo).max(0.0), c);
    if !(vmax.is_finite() && vmax > 0.0 && c > 0.0) {
        return out;
    }
    let m0 = (c.log10().ceil() as i32).clamp(-300, 308);
    let m1 = (vmax.log10().floor() as i32).clamp(-300, 308);
    if m1 < m0 {
        return out;
    }
    let step = ((m1 - m0 + 1) as f64 / 5.0).ceil().max(1.0) as usize;
    for m in (m0..=m1).step_by(step) {
        for sign in [1.0, -1.0] {
            let y = symlog(sign * 10f64.powi(m), c);
            if y >= lo && y <= hi {
                let mag = if (-2..=4).contains(&m) {
                    tick(10f64.powi(m), 10f64.powi(m))
                } else {
                    format!("1e{m}")
                };
                let label = if sign < 0.0 { format!("-{mag}") } else { mag };
                out.push((y, label));
            }
        }
    }
    out
}

/// A number in at most 3 significant digits (scientific beyond 1e5 or below 1e-3).
pub(crate) fn short(v: f64) -> String {
    let a = v.abs();
    if a <= 0.0 || !a.is_finite() {
        return format!("{v}");
    }
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.2e}");
    }
    let decimals = (2 - a.log10().floor() as i32).clamp(0, 6) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Splits a polyline into pieces at the vertices where it turns back by more than 120 degrees
/// in pixel space (`px` maps a point to its pixel), dropping points on the previous point's
/// pixel. plotters rasterises a thick line as one polygon with mitred joins, which spike far
/// out of the plot at such turns (a chattering signal); the pieces share their end points.
fn split_sharp(seg: &[(f64, f64)], px: impl Fn(&(f64, f64)) -> (i32, i32)) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let mut cur_px: Vec<(i32, i32)> = Vec::new();
    for p in seg {
        let q = px(p);
        if cur_px.last() == Some(&q) {
            continue;
        }
        if let [.., a, b] = cur_px.as_slice() {
            let u = (f64::from(b.0 - a.0), f64::from(b.1 - a.1));
            let v = (f64::from(q.0 - b.0), f64::from(q.1 - b.1));
            let dot = u.0 * v.0 + u.1 * v.1;
            if dot < -0.5 * u.0.hypot(u.1) * v.0.hypot(v.1) {
                let b = *b;
                let last = cur.last().copied();
                out.push(std::mem::take(&mut cur));
                cur_px.clear();
                if let Some(last) = last {
                    cur.push(last);
                    cur_px.push(b);
                }
            }
        }
        cur.push(*p);
        cur_px.push(q);
    }
    if cur.len() > 1 {
        out.push(cur);
    }
    out
}

/// A short line in the series' style at `(x, y)`, `len` px long (a legend key).
fn draw_sample_line<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &Series,
    (x, y): (i32, i32),
    len: i32,
) -> DrawResult<DB> {
    let style = ShapeStyle {
        stroke_width: 3,
        ..s.style()
    };
    if s.dashed || s.dotted {
        let (on, period) = if s.dotted { (3, 7) } else { (9, 14) };
        let mut a = x;
        while a < x + len {
            let b = (a + on).min(x + len);
            area.draw(&PathElement::new(vec![(a, y), (b, y)], style))?;
            a += period;
        }
        Ok(())
    } else {
        area.draw(&PathElement::new(vec![(x, y), (x + len, y)], style))
    }
}

/// A tick label: plain decimals with as many digits as the axis span needs, scientific
/// notation for very large or very small magnitudes.
fn tick(v: f64, span: f64) -> String {
    let a = v.abs();
    if a < 1e-12 * span.abs().max(1e-300) {
        return "0".to_string();
    }
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.2e}");
    }
    // Decimals to resolve a tenth of the span.
    let decimals = (-(span / 10.0).log10()).ceil().clamp(0.0, 6.0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// One row of a timeline: step lines over levels with named ticks.
#[derive(Debug, Clone)]
struct Row {
    desc: String,
    /// `(points, solid)`: solid lines where the value is observed, thin dashed where held.
    lines: Vec<(Vec<(f64, f64)>, bool)>,
    color: RGBColor,
    y: (f64, f64),
    ticks: Vec<(f64, String)>,
    /// Times of events in this row (hand-overs), drawn as short vertical ticks.
    events: Vec<f64>,
}

/// The plant region, the reference-model region and the stage of every region of one run
/// against time.
#[derive(Debug, Clone)]
pub(crate) struct TimelineFigure {
    title: String,
    rows: Vec<Row>,
    x: (f64, f64),
    notes: Vec<String>,
}

/// The step plot of `f` over the samples: a point at the start, two at every change, one at
/// the end unless a change is there (samples with non-finite time skipped).
fn steps(tr: &Trace, f: impl Fn(&Sample) -> i32) -> Vec<(f64, i32)> {
    let mut out: Vec<(f64, i32)> = Vec::new();
    let mut last: Option<(f64, i32)> = None;
    for s in tr.iter().filter(|s| s.t.is_finite()) {
        let v = f(&s);
        match last {
            None => out.push((s.t, v)),
            Some((_, prev)) if prev != v => {
                out.push((s.t, prev));
                out.push((s.t, v));
            }
            Some(_) => {}
        }
        last = Some((s.t, v));
    }
    if let Some(end) = last
        && out.last() != Some(&end)
    {
        out.push(end);
    }
    out
}

/// The MRAC weight of a sample's region: 0 in its PID stage, the blend weight in MRAC (0 at the
/// hand-over sample of a blending switch, rising to 1; 1 for MRAC alone).
fn mrac_weight(s: &Sample) -> f64 {
    match s.stage {
        Stage::Pid => 0.0,
        Stage::Mrac if s.blend.is_finite() => s.blend.clamp(0.0, 1.0),
        Stage::Mrac => 1.0,
    }
}

/// A change of the MRAC weight between two samples larger than this is drawn as a step.
const STAGE_JUMP: f64 = 0.25;

/// The stage of region `i` (1-based) over the run as `(lines, solid)`: solid where the plant
/// is in region `i` (the sample's own stage and blend), thin dashed where it is elsewhere (the
/// value of its last visit held, PID before the first visit: the stage does not change
/// outside the region, and a restart on entry shows at the entry sample).
pub(crate) fn region_stage(tr: &Trace, i: usize) -> Vec<(Vec<(f64, f64)>, bool)> {
    let mut out: Vec<(Vec<(f64, f64)>, bool)> = Vec::new();
    let mut held = 0.0;
    let mut cur: Option<(Vec<(f64, f64)>, bool)> = None;
    for s in tr.iter().filter(|s| s.t.is_finite()) {
        let inside = s.region == i;
        let v = if inside { mrac_weight(&s) } else { held };
        match cur.as_mut() {
            Some((pts, solid)) if *solid == inside => {
                // A jump (the hand-over, a restart) is a step; a blend ramps linearly.
                if let Some(&(_, last)) = pts.last()
                    && (last - v).abs() > STAGE_JUMP
                {
                    pts.push((s.t, last));
                }
                pts.push((s.t, v));
            }
            _ => {
                // The new piece starts where the last one ends (its last sample).
                let start = cur.as_ref().and_then(|(p, _)| p.last().copied());
                if let Some(done) = cur.take() {
                    out.push(done);
                }
                let mut pts = Vec::new();
                if let Some((t, last)) = start {
                    pts.push((t, last));
                    if (last - v).abs() > STAGE_JUMP {
                        pts.push((s.t, last));
                    }
                }
                pts.push((s.t, v));
                cur = Some((pts, inside));
            }
        }
        if inside {
            held = v;
        }
    }
    out.extend(cur);
    // Thin each piece to its corners: equal neighbours in the middle add nothing.
    for (pts, _) in &mut out {
        let mut thin: Vec<(f64, f64)> = Vec::with_capacity(pts.len());
        for (k, p) in pts.iter().enumerate() {
            let mid = k > 0 && k + 1 < pts.len();
            let flat =
                mid && (pts[k - 1].1 - p.1).abs() <= 1e-12 && (pts[k + 1].1 - p.1).abs() <= 1e-12;
            let repeated = thin.last().is_some_and(|q: &(f64, f64)| {
                (q.0 - p.0).abs() <= 1e-12 && (q.1 - p.1).abs() <= 1e-12
            });
            if !flat && !repeated {
                thin.push(*p);
            }
        }
        *pts = thin;
    }
    out
}

impl TimelineFigure {
    pub(crate) fn new(title: &str, tr: &Trace) -> Self {
        let region = steps(tr, |s| region_value(s.region));
        let (t0, t1) = region
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.0), hi.max(p.0))
            });
        let x = if t1 > t0 {
            (t0, t1)
        } else if t0.is_finite() {
            (t0 - 0.5, t0 + 0.5)
        } else {
            (0.0, 1.0)
        };
        let regions = tr
            .iter()
            .map(|s| s.region.max(s.ref_region))
            .max()
            .map_or(1, region_value)
            .max(1);
        let as_f = |v: Vec<(f64, i32)>| -> Vec<(Vec<(f64, f64)>, bool)> {
            vec![(
                v.into_iter().map(|(t, r)| (t, f64::from(r))).collect(),
                true,
            )]
        };
        let levels: Vec<(f64, String)> = (1..=regions)
            .map(|r| (f64::from(r), r.to_string()))
            .collect();
        let ry = (0.0, f64::from(regions) + 1.0);
        let mut rows = vec![
            Row {
                desc: "plant region".into(),
                lines: as_f(steps(tr, |s| region_value(s.region))),
                color: PALETTE[0],
                y: ry,
                ticks: levels.clone(),
                events: Vec::new(),
            },
            Row {
                desc: "model region".into(),
                lines: as_f(steps(tr, |s| region_value(s.ref_region))),
                color: PALETTE[1],
                y: ry,
                ticks: levels,
                events: Vec::new(),
            },
        ];
        let handovers = tr.handovers();
        for i in 1..=regions {
            let idx = usize::try_from(i).unwrap_or(usize::MAX);
            rows.push(Row {
                desc: format!("stage, region {i}"),
                lines: region_stage(tr, idx),
                color: PALETTE[2],
                y: (-0.3, 1.3),
                ticks: vec![(0.0, "pid".into()), (1.0, "mrac".into())],
                events: handovers
                    .iter()
                    .filter(|(_, r)| *r == idx)
                    .map(|(t, _)| *t)
                    .collect(),
            });
        }
        Self {
            title: title.to_string(),
            rows,
            x,
            notes: vec![
                "stage rows: solid while the plant is in the region (between pid and mrac: the \
                 blend),"
                    .into(),
                "dashed while it is elsewhere (the stage held); a grey line is the region's \
                 hand-over"
                    .into(),
            ],
        }
    }

    fn draw_row<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        row: &Row,
        last: bool,
    ) -> DrawResult<DB> {
        let mut chart = ChartBuilder::on(area)
            .margin_top(8)
            .margin_bottom(4)
            .margin_left(MARGIN_LEFT)
            .margin_right(MARGIN_RIGHT)
            .x_label_area_size(X_LABEL_AREA + if last { X_DESC_EXTRA } else { 0 })
            .y_label_area_size(Y_LABEL_AREA)
            .build_cartesian_2d(self.x.0..self.x.1, row.y.0..row.y.1)?;
        let xf = |v: &f64| tick(*v, self.x.1 - self.x.0);
        let mut mesh = chart.configure_mesh();
        mesh.label_style(font(TICK_FONT))
            .axis_desc_style(font(TICK_FONT))
            .y_desc(row.desc.as_str())
            .x_labels(12)
            .y_labels(0)
            .x_label_formatter(&xf)
            .max_light_lines(2)
            .light_line_style(RGBColor(240, 240, 240))
            .bold_line_style(RGBColor(215, 215, 215))
            .axis_style(RGBColor(60, 60, 60));
        if last {
            mesh.x_desc("t [s]");
        }
        mesh.draw()?;
        let ticks: Vec<((i32, i32), String)> = row
            .ticks
            .iter()
            .map(|(y, l)| (chart.backend_coord(&(self.x.0, *y)), l.clone()))
            .collect();
        for (y, _) in &row.ticks {
            chart.draw_series(LineSeries::new(
                [(self.x.0, *y), (self.x.1, *y)],
                ShapeStyle::from(RGBColor(225, 225, 225)).stroke_width(1),
            ))?;
        }
        draw_y_tick_labels(area, &ticks)?;
        for t in &row.events {
            chart.draw_series(LineSeries::new(
                [(*t, row.y.0), (*t, row.y.1)],
                ShapeStyle::from(RGBColor(90, 90, 90)).stroke_width(1),
            ))?;
        }
        for (pts, solid) in &row.lines {
            let style = ShapeStyle {
                color: row.color.to_rgba(),
                filled: false,
                stroke_width: if *solid { LINE_WIDTH + 1 } else { 1 },
            };
            // Points at least 3 px apart (a blend ramp spans few pixels), then, as in the
            // panels, pieces without sharp turns, so that the thick line's mitred joins do not
            // spike.
            let mut sparse: Vec<(f64, f64)> = Vec::with_capacity(pts.len());
            let mut last_px: Option<(i32, i32)> = None;
            let moves = |a: &(f64, f64), b: &(f64, f64)| (a.1 - b.1).abs() > 1e-12;
            for (k, p) in pts.iter().enumerate() {
                let q = chart.backend_coord(p);
                let far = last_px.is_none_or(|l| (l.0 - q.0).abs().max((l.1 - q.1).abs()) >= 3);
                // Where a ramp meets a flat stretch: always kept.
                let corner =
                    k > 0 && k + 1 < pts.len() && moves(&pts[k - 1], p) != moves(p, &pts[k + 1]);
                if far || corner || k + 1 == pts.len() {
                    sparse.push(*p);
                    last_px = Some(q);
                }
            }
            for piece in split_sharp(&sparse, |p| chart.backend_coord(p)) {
                if *solid {
                    chart.draw_series(LineSeries::new(piece, style))?;
                } else {
                    chart.draw_series(DashedLineSeries::new(piece, 6, 5, style))?;
                }
            }
        }
        Ok(())
    }
}

/// A 1-based region as a plot level (saturating; regions are few).
fn region_value(r: usize) -> i32 {
    i32::try_from(r).unwrap_or(i32::MAX - 1)
}

impl Scene for TimelineFigure {
    fn size(&self) -> (u32, u32) {
        let extra = self.rows.len().saturating_sub(3) as u32;
        (TIMELINE_SIZE.0, TIMELINE_SIZE.1 + extra * TIMELINE_ROW)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let area = root.titled(&self.title, font(TITLE_FONT))?;
        let left = (MARGIN_LEFT + Y_LABEL_AREA) as i32;
        let (note_area, rest) = area.split_vertically(self.notes.len() as u32 * NOTE_ROW);
        for (i, note) in self.notes.iter().enumerate() {
            note_area.draw(&Text::new(
                note.clone(),
                (left, (i as u32 * NOTE_ROW + NOTE_ROW / 2) as i32),
                font(NOTE_FONT)
                    .color(&RGBColor(60, 60, 60))
                    .pos(Pos::new(HPos::Left, VPos::Center)),
            ))?;
        }
        let (_, h) = rest.dim_in_pixel();
        let k = self.rows.len().max(1) as u32;
        let base = h.saturating_sub(X_DESC_EXTRA) / k;
        let areas = rest.split_by_breakpoints(
            Vec::<u32>::new(),
            (1..k).map(|i| i * base).collect::<Vec<_>>(),
        );
        for (i, (row, a)) in self.rows.iter().zip(&areas).enumerate() {
            self.draw_row(a, row, i + 1 == self.rows.len())?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;

    #[test]
    fn suffix_is_appended() {
        let p = with_suffix(Path::new("out/case1.mrac"), "svg");
        assert_eq!(p, PathBuf::from("out/case1.mrac.svg"));
    }

    #[test]
    fn ticks_read_well() {
        // Span 0.6: a tenth is 0.06, so 2 decimals, trailing zeros trimmed.
        assert_eq!(tick(0.2, 0.6), "0.2");
        assert_eq!(tick(-0.25, 0.6), "-0.25");
        // Span 40: whole numbers.
        assert_eq!(tick(35.0, 40.0), "35");
        // Round-off near zero is zero.
        assert_eq!(tick(1e-17, 0.6), "0");
        assert_eq!(tick(2.5e7, 1e8), "2.50e7");
    }

    #[test]
    fn decimation_keeps_extremes_in_order() {
        // 10 000 points of a spike train on [0, 1]: far more than 4 per column.
        let pts: Vec<(f64, f64)> = (0..10_000)
            .map(|k| {
                let t = f64::from(k) / 9_999.0;
                (t, if k == 5_000 { 7.0 } else { 0.0 })
            })
            .collect();
        let d = decimate(pts.clone(), (0.0, 1.0));
        assert!(d.len() <= (4.0 * BUCKETS) as usize + 4, "{}", d.len());
        assert!(
            d.iter().any(|p| (p.1 - 7.0).abs() < 1e-12),
            "the spike is kept"
        );
        assert!(d.windows(2).all(|w| w[0].0 <= w[1].0), "time order");
        assert_eq!(d.first(), pts.first());
        assert_eq!(d.last(), pts.last());
    }

    #[test]
    fn sharp_turns_split_the_line() {
        // Pixels = points: up, down (a reversal), right (a right angle is kept).
        let pts = [
            (0.0, 0.0),
            (0.0, 10.0),
            (1.0, 0.0),
            (11.0, 0.0),
            (11.0, 0.0),
        ];
        let pieces = split_sharp(&pts, |p| (p.0 as i32, p.1 as i32));
        assert_eq!(
            pieces,
            vec![
                vec![(0.0, 0.0), (0.0, 10.0)],
                vec![(0.0, 10.0), (1.0, 0.0), (11.0, 0.0)]
            ]
        );
    }

    #[test]
    fn steps_have_two_points_per_change() {
        let mut tr = Trace::new(1);
        for (k, region) in [1, 1, 2, 2, 1].into_iter().enumerate() {
            tr.push(&Sample {
                t: k as f64,
                r: 0.0,
                region,
                ref_region: 1,
                stage: Stage::Pid,
                handover: false,
                u: 0.0,
                u_pid: 0.0,
                u_mrac: 0.0,
                x: &[0.0],
                xm: &[0.0],
                e: &[0.0],
                params: None,
                xhat: None,
                blend: 0.0,
                criterion: None,
                ident: None,
                plant: &[],
            });
        }
        let s = steps(&tr, |s| region_value(s.region));
        assert_eq!(s, vec![(0.0, 1), (2.0, 1), (2.0, 2), (4.0, 2), (4.0, 1)]);
    }

    fn sample_at(tr: &mut Trace, t: f64, region: usize, stage: Stage, blend: f64) {
        tr.push(&Sample {
            t,
            r: 0.0,
            region,
            ref_region: 1,
            stage,
            handover: false,
            u: 0.0,
            u_pid: 0.0,
            u_mrac: 0.0,
            x: &[0.0],
            xm: &[0.0],
            e: &[0.0],
            params: None,
            xhat: None,
            blend,
            criterion: None,
            ident: None,
            plant: &[],
        });
    }

    #[test]
    fn each_region_has_its_own_stage() {
        // Region 1 in PID at t = 0, 1; hands over and blends (0.5) at t = 2, MRAC at 3; the plant
        // is in region 2 (PID) at t = 4, 5, and back in region 1 (MRAC) at t = 6.
        let mut tr = Trace::new(1);
        let samples = [
            (1, Stage::Pid, 0.0),
            (1, Stage::Pid, 0.0),
            (1, Stage::Mrac, 0.5),
            (1, Stage::Mrac, 1.0),
            (2, Stage::Pid, 0.0),
            (2, Stage::Pid, 0.0),
            (1, Stage::Mrac, 1.0),
        ];
        for (k, (region, stage, blend)) in samples.into_iter().enumerate() {
            sample_at(&mut tr, k as f64, region, stage, blend);
        }
        // Region 1: observed 0, 0, 0.5, 1 (solid, the flat middle sample at t = 1 thinned
        // out), held at 1 from its last sample t = 3 while in region 2 (dashed), then 1 again.
        let r1 = region_stage(&tr, 1);
        assert_eq!(
            r1,
            vec![
                (
                    vec![(0.0, 0.0), (2.0, 0.0), (2.0, 0.5), (3.0, 0.5), (3.0, 1.0)],
                    true
                ),
                (vec![(3.0, 1.0), (5.0, 1.0)], false),
                (vec![(5.0, 1.0), (6.0, 1.0)], true),
            ]
        );
        // Region 2: PID before its first visit (held, dashed), PID while visited, held after.
        let r2 = region_stage(&tr, 2);
        assert_eq!(
            r2,
            vec![
                (vec![(0.0, 0.0), (3.0, 0.0)], false),
                (vec![(3.0, 0.0), (5.0, 0.0)], true),
                (vec![(5.0, 0.0), (6.0, 0.0)], false),
            ]
        );
    }

    #[test]
    fn symlog_ticks_are_decades() {
        let c = 1.0;
        let span = (symlog(-1e6, c), symlog(1e6, c));
        let labels: Vec<String> = symlog_ticks(span, c).into_iter().map(|t| t.1).collect();
        // Decades 1e0..1e6 are seven, every second one kept (ceil(7 / 5) = 2): 1e0, 1e2, 1e4,
        // 1e6, plain up to 1e4.
        assert_eq!(
            labels,
            [
                "0", "1", "-1", "100", "-100", "10000", "-10000", "1e6", "-1e6"
            ]
            .map(String::from)
        );
        let big = symlog_ticks((0.0, symlog(1e300, c)), c);
        assert!(big.len() <= 7, "{big:?}");
        assert!(big.iter().all(|(y, _)| y.is_finite()));
    }
}

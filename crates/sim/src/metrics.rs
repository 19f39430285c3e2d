//! Metrics: pure functions of a [`Trace`] and a time window.
//!
//! * `mse[j]`: mean over the window's samples of `(x_mj - x_j)^2` (the paper's measure, Tables
//!   3-5);
//! * `iae[j]`, `ise[j]`, `itae[j]`: `int |e_j|`, `int e_j^2`, `int (t - t_0) |e_j|` over the window
//!   (trapezoidal rule on the samples; `t_0` the window's first sample);
//! * step-response figures of state 1, per reference step ([`StepResponse`]): the trace is cut
//!   into segments at its first sample and at every reference step (the last sample before `r`
//!   changes value after being constant and stays constant, so that a sine or a ramp makes no
//!   steps); in each segment, from its first sample `t_s` to the next step (or the run's end),
//!   against the reference model's value `target` at the segment's last sample, with
//!   `Delta = target - x_1(t_s)`: rise time (10 % to 90 % of `Delta`), settling time (after
//!   `t_s`, the time from which `|x_1 - target| <= 2 % |Delta|` to the segment's end), overshoot
//!   (% of `|Delta|` beyond the target). A window reports the steps whose response starts in it
//!   (the sample after `t_s` lies in the window: `20 < t <= 21` holds a step at `t_s = 20`);
//!   its own `rise_time`, `settling_time` and `overshoot` are the worst (largest) over them, with
//!   a status saying why one has no value ([`FigureStatus`]);
//! * the steady-state error `|e_1|` at the last sample;
//! * control effort `int u^2`, `max |u|`, and the region and stage changes (times at which the
//!   plant's region or its stage differ from the previous sample).
//!
//! Sample times are compared with the window's edges to a tolerance of `1e-9` s.

use serde::{Deserialize, Serialize};

use crate::trace::Trace;

/// A time window `[start, end]` with open or closed edges.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Window {
    /// Name shown in reports.
    pub name: String,
    /// Start (s).
    pub start: f64,
    /// End (s); `+inf` for the end of the run.
    pub end: f64,
    /// Whether a sample exactly at `start` belongs to the window.
    #[serde(default = "yes")]
    pub start_inclusive: bool,
    /// Whether a sample exactly at `end` belongs to the window.
    #[serde(default = "yes")]
    pub end_inclusive: bool,
}

fn yes() -> bool {
    true
}

const TOL: f64 = 1e-9;

impl Window {
    /// The whole run.
    pub fn all() -> Self {
        Self {
            name: "all".into(),
            start: f64::NEG_INFINITY,
            end: f64::INFINITY,
            start_inclusive: true,
            end_inclusive: true,
        }
    }

    /// Whether a sample at `t` belongs to the window.
    pub fn contains(&self, t: f64) -> bool {
        let after = if self.start_inclusive {
            t >= self.start - TOL
        } else {
            t > self.start + TOL
        };
        let before = if self.end_inclusive {
            t <= self.end + TOL
        } else {
            t < self.end - TOL
        };
        after && before
    }
}

/// Whether a step-response figure has a value, and if not, why (`null` in JSON means "no value";
/// this says which absence it is).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FigureStatus {
    /// The figure has a value.
    Ok,
    /// No step to measure: no step's response starts in the window, or `|Delta| <= 1e-12` (the
    /// state starts at its target).
    NoStep,
    /// The response never reached 10 % or 90 % of the step: the rise time is infinite.
    NotReached,
    /// The response was still outside the 2 % band at the segment's last sample: the settling
    /// time is infinite.
    NotSettled,
    /// Not computed: online metrics without a kept trace ([`OnlineMetrics::finish_with`]).
    NotComputed,
}

/// The response of state 1 to one reference step (or to the window's initial condition).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepResponse {
    /// The step's instant (s): the run's first sample, or the last sample recording the old
    /// reference value.
    pub t: f64,
    /// The segment's last sample (s): before the next step, or the run's last.
    pub end: f64,
    /// `x_1` at `t`.
    pub from: f64,
    /// The target: the reference model's `x_m1` at `end`.
    pub target: f64,
    /// Rise time (s) from 10 % to 90 % of `target - from`.
    pub rise_time: Option<f64>,
    /// Why `rise_time` has no value.
    pub rise_time_status: FigureStatus,
    /// Settling time (s) after `t` to the 2 % band around `target`.
    pub settling_time: Option<f64>,
    /// Why `settling_time` has no value.
    pub settling_time_status: FigureStatus,
    /// Overshoot (% of `|target - from|` beyond `target`; 0 when none).
    pub overshoot: Option<f64>,
    /// Why `overshoot` has no value.
    pub overshoot_status: FigureStatus,
}

/// Every metric over one window.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// The window's name.
    pub window: String,
    /// Number of samples in the window.
    pub samples: usize,
    /// Mean square error per state.
    pub mse: Vec<f64>,
    /// Integral of `|e_j|` per state.
    pub iae: Vec<f64>,
    /// Integral of `e_j^2` per state.
    pub ise: Vec<f64>,
    /// Integral of `(t - t_0) |e_j|` per state.
    pub itae: Vec<f64>,
    /// The largest rise time of state 1 over the window's steps (s).
    pub rise_time: Option<f64>,
    /// Why `rise_time` has no value (`not_reached` when any step did not reach 90 %).
    pub rise_time_status: FigureStatus,
    /// The largest settling time of state 1 to a 2 % band over the window's steps (s).
    pub settling_time: Option<f64>,
    /// Why `settling_time` has no value (`not_settled` when any step did not settle).
    pub settling_time_status: FigureStatus,
    /// The largest overshoot of state 1 over the window's steps (% of each step).
    pub overshoot: Option<f64>,
    /// Why `overshoot` has no value.
    pub overshoot_status: FigureStatus,
    /// The response to each step in the window, in time order.
    pub steps: Vec<StepResponse>,
    /// `|e_1|` at the last sample.
    pub steady_state_error: f64,
    /// Integral of `u^2`.
    pub control_effort: f64,
    /// Largest `|u|`.
    pub max_abs_u: f64,
    /// Times (s) of plant region changes in the window.
    pub region_changes: Vec<f64>,
    /// Times (s) of stage changes in the window.
    pub stage_changes: Vec<f64>,
}

impl Metrics {
    /// Every time and duration moved onto the sample grid of `dt` ([`crate::format::on_grid`]):
    /// what the outputs print.
    #[must_use]
    pub fn on_grid(self, dt: f64) -> Self {
        self.on(&crate::format::Grid::new(dt))
    }

    /// [`Self::on_grid`] with the grid given (`Grid::new(dt)`, found once for many runs).
    #[must_use]
    pub fn on(mut self, grid: &crate::format::Grid) -> Self {
        let snap = |v: &mut Option<f64>| *v = v.map(|t| grid.snap(t));
        snap(&mut self.rise_time);
        snap(&mut self.settling_time);
        for s in &mut self.steps {
            s.t = grid.snap(s.t);
            s.end = grid.snap(s.end);
            snap(&mut s.rise_time);
            snap(&mut s.settling_time);
        }
        for t in self
            .region_changes
            .iter_mut()
            .chain(&mut self.stage_changes)
        {
            *t = grid.snap(*t);
        }
        self
    }
}

/// Whether two reference values are the same (to rounding).
fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
}

/// The first samples of the step segments of a trace with reference values `r`: 0 (the
/// response to the initial condition) and, for every reference step, the last sample that
/// still records the old value, `k - 1` where `r[k] != r[k-1]` after a constant `r`
/// (`r[k-1] = r[k-2]`) and before a constant one (`r[k+1] = r[k]`), so that a sine or a ramp
/// makes no steps. (The solvers apply `r(t_k+)` over `[t_k, t_k + dt)`: with the default
/// `at_break = "left"` and a breakpoint on a sample, the new value acts from that sample on.)
fn step_starts<C: Cols + ?Sized>(c: &C) -> Vec<usize> {
    let mut out = vec![0];
    let len = c.len();
    if len < 4 {
        return out;
    }
    // `same(r[j], r[j - 1])` once per `j`, carried along: `before` of `k` is `same` of `k - 1`,
    // `changed` of `k` is not `same` of `k`, `after` of `k` is `same` of `k + 1`.
    let (mut before, mut here) = (same(c.r(1), c.r(0)), same(c.r(2), c.r(1)));
    for k in 2..len - 1 {
        let after = same(c.r(k + 1), c.r(k));
        if !here && before && after {
            out.push(k - 1);
        }
        (before, here) = (here, after);
    }
    out
}

/// The columns the step-response figures read, sample by sample: `t`, `r`, `x1` and `x_m1`.
trait Cols {
    /// Number of samples.
    fn len(&self) -> usize;
    /// `t` of sample `k`.
    fn t(&self, k: usize) -> f64;
    /// `r` of sample `k`.
    fn r(&self, k: usize) -> f64;
    /// `x1` of sample `k`.
    fn x1(&self, k: usize) -> f64;
    /// `x_m1` of sample `k`.
    fn xm1(&self, k: usize) -> f64;
}

/// Four separate columns of the same length (what [`metrics`] takes from a trace).
struct Split<'a> {
    t: &'a [f64],
    r: &'a [f64],
    x1: &'a [f64],
    xm1: &'a [f64],
}

impl Cols for Split<'_> {
    fn len(&self) -> usize {
        self.t.len()
    }
    fn t(&self, k: usize) -> f64 {
        self.t[k]
    }
    fn r(&self, k: usize) -> f64 {
        self.r[k]
    }
    fn x1(&self, k: usize) -> f64 {
        self.x1[k]
    }
    fn xm1(&self, k: usize) -> f64 {
        self.xm1[k]
    }
}

/// The response over one segment, samples `a..b` of `c` (`a < b`), against `target`.
fn step_response<C: Cols + ?Sized>(c: &C, a: usize, b: usize, target: f64) -> StepResponse {
    let (t0, start) = (c.t(a), c.x1(a));
    let end = c.t(b - 1);
    let delta = target - start;
    let none = |s| (None, s);
    let ((rise_time, rise_st), (settling_time, settle_st), (overshoot, over_st));
    if delta.abs() > 1e-12 {
        // One pass over the fractions of the step: the first samples at 10 % and 90 % and the
        // largest excess (the same values and the same `max` in the same order as three passes).
        let (mut k10, mut k90, mut over) = (None, None, 0.0f64);
        for k in a..b {
            let f = (c.x1(k) - start) / delta;
            if k10.is_none() && f >= 0.1 {
                k10 = Some(k);
            }
            if k90.is_none() && f >= 0.9 {
                k90 = Some(k);
            }
            over = over.max((f - 1.0) * 100.0);
        }
        let (t10, t90) = (k10.map(|k| c.t(k)), k90.map(|k| c.t(k)));
        (rise_time, rise_st) = match t10.zip(t90) {
            Some((a, b)) => (Some(b - a), FigureStatus::Ok),
            None => none(FigureStatus::NotReached),
        };
        let band = 0.02 * delta.abs();
        (settling_time, settle_st) = match (a..b).rev().find(|&k| (c.x1(k) - target).abs() > band) {
            None => (Some(0.0), FigureStatus::Ok),
            Some(k) if k + 1 < b => (Some(c.t(k + 1) - t0), FigureStatus::Ok),
            Some(_) => none(FigureStatus::NotSettled),
        };
        (overshoot, over_st) = (Some(over), FigureStatus::Ok);
    } else {
        (rise_time, rise_st) = none(FigureStatus::NoStep);
        (settling_time, settle_st) = none(FigureStatus::NoStep);
        (overshoot, over_st) = none(FigureStatus::NoStep);
    }
    StepResponse {
        t: t0,
        end,
        from: start,
        target,
        rise_time,
        rise_time_status: rise_st,
        settling_time,
        settling_time_status: settle_st,
        overshoot,
        overshoot_status: over_st,
    }
}

/// The worst of one figure over the steps: `failed` if any step has that status, else the
/// largest value, else `no_step`.
fn worst(
    steps: &[StepResponse],
    get: impl Fn(&StepResponse) -> (Option<f64>, FigureStatus),
) -> (Option<f64>, FigureStatus) {
    let mut best: (Option<f64>, FigureStatus) = (None, FigureStatus::NoStep);
    for s in steps {
        match get(s) {
            (_, FigureStatus::NoStep) => {}
            (Some(v), FigureStatus::Ok) => {
                if best.1 == FigureStatus::NoStep || best.0.is_some_and(|b| v > b) {
                    best = (Some(v), FigureStatus::Ok);
                }
            }
            (_, st) => return (None, st),
        }
    }
    best
}

fn trapz(t: &[f64], y: &[f64]) -> f64 {
    // From `+0.0`, as the online accumulators: over one sample (no interval) the integral is
    // `0`, where Rust's `f64` sum of nothing is `-0.0`; every term here is `+0.0` or more, so
    // the start changes nothing else.
    t.windows(2)
        .zip(y.windows(2))
        .map(|(t, y)| 0.5 * (t[1] - t[0]) * (y[0] + y[1]))
        .fold(0.0, |a, v| a + v)
}

/// The step-response figures of the window `w`, from the columns of a whole run: the step
/// segments run over the whole run (a step's response is measured until the next step, whatever
/// the window), and the window reports the steps whose response starts in it (the sample after
/// the step's instant), each against `x_m1` at its segment's last sample; the window's figures
/// are the worst over its steps ([`worst`]).
#[derive(Debug, Clone)]
struct StepFigures {
    rise_time: (Option<f64>, FigureStatus),
    settling_time: (Option<f64>, FigureStatus),
    overshoot: (Option<f64>, FigureStatus),
    steps: Vec<StepResponse>,
}

fn step_figures<C: Cols + ?Sized>(c: &C, w: &Window) -> StepFigures {
    let mut steps = Vec::new();
    let starts = step_starts(c);
    for (i, &a) in starts.iter().enumerate() {
        let b = starts.get(i + 1).map_or(c.len(), |&b| b);
        // The step's response starts at the sample after its instant.
        if b < a + 2 || !w.contains(c.t(a + 1)) {
            continue;
        }
        steps.push(step_response(c, a, b, c.xm1(b - 1)));
    }
    StepFigures {
        rise_time: worst(&steps, |s| (s.rise_time, s.rise_time_status)),
        settling_time: worst(&steps, |s| (s.settling_time, s.settling_time_status)),
        overshoot: worst(&steps, |s| (s.overshoot, s.overshoot_status)),
        steps,
    }
}

/// What the step-response figures of [`metrics`] need from a run, gathered as it goes: the
/// reference steps found one sample late (a step at `k - 1` needs `r` of `k + 1`), `t` and `x1`
/// of the open segment's samples only (16 bytes a sample, against the hundreds of a [`Trace`]),
/// and each closed segment's response, computed when the next step closes it. A run recorded
/// into [`OnlineMetrics`] and this gives, through [`OnlineMetrics::finish_with_steps`], the same
/// metrics as [`metrics`] of its whole trace, bit for bit (what a study records).
///
/// The figures of a segment are the same values as [`metrics`] computes, found with less work
/// (see `segment_response`): the 10 % and 90 % crossings are searched among the samples
/// that exceed every earlier one in the step's direction (the fraction of the step is a
/// monotone function of `x1` under rounding, so the first sample at or beyond a fraction is one
/// of them), the overshoot is the fraction's excess at the segment's extreme `x1` (the largest
/// excess, by the same monotonicity), and the settling time is searched backwards from the end.
#[derive(Debug, Clone, Default)]
pub struct StepColumns {
    /// `t` and `x1` of the open segment's samples (its first to the last sample taken).
    seg: Vec<[f64; 2]>,
    /// `x_m1` of the last four samples, sample `k`'s at `k % 4` (a ring: one store a sample).
    xm: [f64; 4],
    /// `r` of the last sample.
    r_last: f64,
    /// Whether `r` of the sample before the last (bit 1) and of the last (bit 0) is the same as
    /// its predecessor's ([`same`]); both clear before the third sample.
    same: u8,
    /// Samples taken.
    count: usize,
    /// The closed segments of two samples or more: `t` of each one's second sample (a window
    /// reports the step when it holds that sample) and its response.
    closed: Vec<(f64, StepResponse)>,
}

impl StepColumns {
    /// Empty, with room for a segment of `samples` samples (a run's samples: one reference
    /// step or none then needs no reallocation).
    pub fn with_capacity(samples: usize) -> Self {
        Self {
            seg: Vec::with_capacity(samples),
            ..Self::default()
        }
    }

    /// Every segment of two samples or more, the open one included: `t` of its second sample and
    /// its response, in time order.
    fn segments(&self) -> Vec<(f64, StepResponse)> {
        let mut all = self.closed.clone();
        if self.seg.len() >= 2 {
            // The last sample's `x_m1` (`count >= 2` here).
            let target = self.xm[self.count.wrapping_sub(1) % 4];
            all.push((self.seg[1][0], segment_response(&self.seg, target)));
        }
        all
    }
}

/// Whether `r` is the same as the previous sample's: [`same`], with the common case (the same
/// finite value) decided by one subtraction (`same(a, a)` holds for finite `a`: `0 <= ...`).
#[inline(always)]
fn same_r(a: f64, b: f64) -> bool {
    // `a - b` is zero exactly when `a == b` is finite (no difference of two distinct floats
    // rounds to zero; `inf - inf` is NaN).
    a - b == 0.0 || same(a, b)
}

impl crate::trace::Recorder for StepColumns {
    #[inline(always)]
    fn record(&mut self, s: &crate::trace::Sample<'_>) {
        let (t, r) = (s.t, s.r);
        let x1 = s.x.first().copied().unwrap_or(0.0);
        let xm1 = s.xm.first().copied().unwrap_or(0.0);
        let m = self.count;
        self.count += 1;
        if m >= 1 {
            // Sample `m` is `k + 1` of `step_starts`: with bit 1 of `same` its `before`, bit 0
            // its `here` and `after` this one, a step at `k - 1 = m - 2`. Before sample 3 bit 1
            // is clear (`same` starts at 0 and takes its first `after` at sample 1 into bit
            // 0), so no step is found before `m = 3`, as `step_starts` finds none before.
            let after = same_r(r, self.r_last);
            if after && self.same == 0b10 {
                self.close_segment(m);
            }
            self.same = ((self.same << 1) | u8::from(after)) & 0b11;
        }
        self.r_last = r;
        self.xm[m % 4] = xm1;
        self.seg.push([t, x1]);
    }
}

impl StepColumns {
    /// A step at the sample before the last, found at sample `m` (not yet taken): the open
    /// segment ends at the sample before it, `m - 3` (its target `x_m1` there), and the last
    /// two samples begin the next one.
    #[cold]
    fn close_segment(&mut self, m: usize) {
        let n = self.seg.len().saturating_sub(2);
        if n >= 2 {
            let r = segment_response(&self.seg[..n], self.xm[m.wrapping_sub(3) % 4]);
            self.closed.push((self.seg[1][0], r));
        }
        self.seg.drain(..n);
    }
}

/// The response over one segment, `(t, x1)` of its samples (at least one), against `target`:
/// the values of `step_response` on the same samples, bit for bit.
///
/// With `f(x) = (x - start) / delta` as `step_response` computes it: for a finite `start` and a
/// finite `delta`, `f` is monotone in `x` (non-decreasing for `delta > 0`, non-increasing for
/// `delta < 0`; rounding is monotone) and not NaN for a `x` that is not. So the first sample
/// with `f >= 0.1` (or `0.9`) has an `x` beyond every earlier one in the step's direction (a
/// record), and the largest `(f - 1) 100` is that at the extreme `x` (`max` is exact, and skips
/// NaN as the fold of `step_response` does). With an infinite `start` or `delta`, `f` is `+-0`
/// or NaN for every sample: no crossing, and the overshoot is the initial `0.0` both ways. The
/// crossings are tested with the same predicates on the records only, so a record that is not a
/// crossing is never taken for one. The settling time is the same backward search.
fn segment_response(seg: &[[f64; 2]], target: f64) -> StepResponse {
    let ([t0, start], end) = (seg[0], seg[seg.len() - 1][0]);
    let delta = target - start;
    let none = |s| (None, s);
    let ((rise_time, rise_st), (settling_time, settle_st), (overshoot, over_st));
    if delta.abs() > 1e-12 {
        let up = delta > 0.0;
        let (mut t10, mut t90) = (None, None);
        let mut ext = if up { f64::NEG_INFINITY } else { f64::INFINITY };
        // Until the 90 % crossing, each record's fraction; after it, the extreme only.
        let mut rest = seg.len();
        for (k, &[t, x]) in seg.iter().enumerate() {
            if (up && x > ext) || (!up && x < ext) {
                ext = x;
                let f = (x - start) / delta;
                if t10.is_none() && f >= 0.1 {
                    t10 = Some(t);
                }
                if f >= 0.9 {
                    t90 = Some(t);
                    rest = k + 1;
                    break;
                }
            }
        }
        let tail = seg[rest..].iter().map(|p| p[1]);
        ext = if up {
            tail.fold(ext, |m, x| if x > m { x } else { m })
        } else {
            tail.fold(ext, |m, x| if x < m { x } else { m })
        };
        let over = 0.0f64.max(((ext - start) / delta - 1.0) * 100.0);
        (rise_time, rise_st) = match t10.zip(t90) {
            Some((a, b)) => (Some(b - a), FigureStatus::Ok),
            None => none(FigureStatus::NotReached),
        };
        let band = 0.02 * delta.abs();
        (settling_time, settle_st) = match seg.iter().rposition(|&[_, x]| (x - target).abs() > band)
        {
            None => (Some(0.0), FigureStatus::Ok),
            Some(k) if k + 1 < seg.len() => (Some(seg[k + 1][0] - t0), FigureStatus::Ok),
            Some(_) => none(FigureStatus::NotSettled),
        };
        (overshoot, over_st) = (Some(over), FigureStatus::Ok);
    } else {
        (rise_time, rise_st) = none(FigureStatus::NoStep);
        (settling_time, settle_st) = none(FigureStatus::NoStep);
        (overshoot, over_st) = none(FigureStatus::NoStep);
    }
    StepResponse {
        t: t0,
        end,
        from: start,
        target,
        rise_time,
        rise_time_status: rise_st,
        settling_time,
        settling_time_status: settle_st,
        overshoot,
        overshoot_status: over_st,
    }
}

/// The step-response figures of the window `w` from the segments of [`StepColumns::segments`]:
/// the steps whose second sample `w` holds, and the worst of each figure over them ([`worst`]),
/// as [`step_figures`] gives them.
fn figures_of(segments: &[(f64, StepResponse)], w: &Window) -> StepFigures {
    let steps: Vec<StepResponse> = segments
        .iter()
        .filter(|(t1, _)| w.contains(*t1))
        .map(|(_, r)| r.clone())
        .collect();
    StepFigures {
        rise_time: worst(&steps, |s| (s.rise_time, s.rise_time_status)),
        settling_time: worst(&steps, |s| (s.settling_time, s.settling_time_status)),
        overshoot: worst(&steps, |s| (s.overshoot, s.overshoot_status)),
        steps,
    }
}

/// The metrics of `trace` over `w`, or `None` when no sample falls in it.
pub fn metrics(trace: &Trace, w: &Window) -> Option<Metrics> {
    let idx: Vec<usize> = (0..trace.len())
        .filter(|&k| w.contains(trace.t()[k]))
        .collect();
    let &last = idx.last()?;
    let s = |k: usize| trace.get(k);
    let n = trace.n;
    let t: Vec<f64> = idx.iter().map(|&k| s(k).t).collect();
    let t0 = t[0];
    let col = |f: &dyn Fn(usize) -> f64| -> Vec<f64> { idx.iter().map(|&k| f(k)).collect() };
    let mut mse = Vec::with_capacity(n);
    let (mut iae, mut ise, mut itae) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..n {
        let e = col(&|k| s(k).e[j]);
        mse.push(e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64);
        iae.push(trapz(&t, &e.iter().map(|v| v.abs()).collect::<Vec<_>>()));
        ise.push(trapz(&t, &e.iter().map(|v| v * v).collect::<Vec<_>>()));
        itae.push(trapz(
            &t,
            &e.iter()
                .zip(&t)
                .map(|(v, tt)| (tt - t0) * v.abs())
                .collect::<Vec<_>>(),
        ));
    }
    let figs = (n > 0).then(|| {
        let all = 0..trace.len();
        let r: Vec<f64> = all.clone().map(|k| s(k).r).collect();
        let x1: Vec<f64> = all.clone().map(|k| s(k).x[0]).collect();
        let xm1: Vec<f64> = all.map(|k| s(k).xm[0]).collect();
        let cols = Split {
            t: trace.t(),
            r: &r,
            x1: &x1,
            xm1: &xm1,
        };
        step_figures(&cols, w)
    });
    let none = (None, FigureStatus::NoStep);
    let (rise_time, rise_time_status) = figs.as_ref().map_or(none, |f| f.rise_time);
    let (settling_time, settling_time_status) = figs.as_ref().map_or(none, |f| f.settling_time);
    let (overshoot, overshoot_status) = figs.as_ref().map_or(none, |f| f.overshoot);
    let steps = figs.map(|f| f.steps).unwrap_or_default();
    let u = col(&|k| s(k).u);
    let changes = |same: &dyn Fn(usize) -> bool| -> Vec<f64> {
        idx.iter()
            .filter(|&&k| k > 0 && !same(k))
            .map(|&k| s(k).t)
            .collect()
    };
    Some(Metrics {
        window: w.name.clone(),
        samples: idx.len(),
        mse,
        iae,
        ise,
        itae,
        rise_time,
        rise_time_status,
        settling_time,
        settling_time_status,
        overshoot,
        overshoot_status,
        steps,
        steady_state_error: s(last).e.first().map_or(0.0, |v| v.abs()),
        control_effort: trapz(&t, &u.iter().map(|v| v * v).collect::<Vec<_>>()),
        max_abs_u: u.iter().fold(0.0f64, |m, v| m.max(v.abs())),
        region_changes: changes(&|k| s(k).region == s(k - 1).region),
        stage_changes: changes(&|k| s(k).stage == s(k - 1).stage),
    })
}

/// The metrics of every window computed as the run goes, in memory independent of the
/// horizon: what a run without a kept trace reports. The sums, integrals (trapezoidal rule on
/// the samples, in the same order as [`metrics`], so the values are identical), `max |u|`, the
/// steady-state error and the change times are exact; the step-response figures (rise,
/// settling, overshoot, per step) need each segment against its final value: they come from the
/// kept (possibly decimated) trace given to [`OnlineMetrics::finish_with`], and are `None` with
/// [`FigureStatus::NotComputed`] without one.
///
/// The accumulators of a run of 1 to [`MAX_FIXED`] states are fixed-length arrays (the loops over
/// the states compiled for that length), those of any other length boxed slices: the same
/// operations in the same order either way.
#[derive(Debug, Clone)]
pub struct OnlineMetrics {
    n: usize,
    windows: Vec<Window>,
    /// Each window's edges as [`Window::contains`] compares them, computed once.
    bounds: Vec<Bounds>,
    accs: Accs,
    /// The plant's region and stage of the last sample, `None` before the first.
    prev: Option<(usize, pwlctl_core::Stage)>,
}

/// The largest number of states whose accumulators [`OnlineMetrics`] keeps in fixed-length
/// arrays (the state dimensions a run supports, [`crate::scenario::MAX_STATES`]).
pub const MAX_FIXED: usize = 8;

/// A window's edges with the tolerance applied: `t` belongs to it when `t >= lo` and `t <= hi`,
/// the comparisons of [`Window::contains`] on the same values, an open edge moved to the
/// nearest float inside (`t > v` holds exactly when `t >= v.next_up()`, for every `t`, NaN
/// included, but for `v = +inf`, above which nothing lies: NaN then, which no `t` reaches).
#[derive(Debug, Clone, Copy)]
struct Bounds {
    lo: f64,
    hi: f64,
}

impl Bounds {
    fn of(w: &Window) -> Self {
        let lo = if w.start_inclusive {
            w.start - TOL
        } else {
            let v = w.start + TOL;
            if v == f64::INFINITY {
                f64::NAN
            } else {
                v.next_up()
            }
        };
        let hi = if w.end_inclusive {
            w.end + TOL
        } else {
            let v = w.end - TOL;
            if v == f64::NEG_INFINITY {
                f64::NAN
            } else {
                v.next_down()
            }
        };
        Self { lo, hi }
    }

    #[inline(always)]
    fn contains(&self, t: f64) -> bool {
        t >= self.lo && t <= self.hi
    }
}

/// Per-state storage of the accumulators: `[f64; N]` or a boxed slice.
trait Lanes: Clone + std::fmt::Debug + AsRef<[f64]> + AsMut<[f64]> {
    /// `n` zeros (`n = N` for an array).
    fn zeros(n: usize) -> Self;
}

impl<const N: usize> Lanes for [f64; N] {
    fn zeros(_: usize) -> Self {
        [0.0; N]
    }
}

impl Lanes for Box<[f64]> {
    fn zeros(n: usize) -> Self {
        vec![0.0; n].into_boxed_slice()
    }
}

/// The accumulators of one window.
#[derive(Debug, Clone)]
struct Acc<L> {
    count: usize,
    t0: f64,
    sq: L,
    iae: L,
    ise: L,
    itae: L,
    effort: f64,
    max_u: f64,
    /// Whether the window holds a sample before this one (`tp`, `up2`, `ep` are its).
    has_last: bool,
    tp: f64,
    up2: f64,
    /// `|e_j|`, `e_j^2` and `(t - t_0) |e_j|` of the first `ep_len` errors of the window's last
    /// sample: the terms of its trapezoids, computed once (only the first `n` are used).
    pa: L,
    pq: L,
    pw: L,
    ep_len: usize,
    /// `has_last` with `ep_len = n`: the next sample with `n` errors takes the common path.
    full: bool,
    region_changes: Vec<f64>,
    stage_changes: Vec<f64>,
}

impl<L: Lanes> Acc<L> {
    fn new(n: usize) -> Self {
        Self {
            count: 0,
            t0: 0.0,
            sq: L::zeros(n),
            iae: L::zeros(n),
            ise: L::zeros(n),
            itae: L::zeros(n),
            effort: 0.0,
            max_u: 0.0,
            has_last: false,
            tp: 0.0,
            up2: 0.0,
            pa: L::zeros(n),
            pq: L::zeros(n),
            pw: L::zeros(n),
            ep_len: 0,
            full: false,
            region_changes: Vec::new(),
            stage_changes: Vec::new(),
        }
    }

    /// Takes a sample of the window: `e` its errors (the region and stage changes are
    /// [`Self::changes`]).
    #[inline(always)]
    fn add(&mut self, t: f64, u: f64, e: &[f64]) {
        let n = self.sq.as_ref().len();
        if self.full && e.len() >= n {
            // The common sample: the window holds a sample before it, with all `n` errors, as
            // this one (`full`): the branch below with `count > 0`, `has_last`, `m = n` and
            // `ep_len = n`, which it leaves as they are. With `L` an array, `n` is a constant
            // and the loops have a length fixed at compile time.
            self.count += 1;
            let u2 = u * u;
            self.max_abs(u);
            self.trapezoids(t, u2, &e[..n], n);
            self.tp = t;
            self.up2 = u2;
            return;
        }
        if self.count == 0 {
            self.t0 = t;
        }
        self.count += 1;
        let u2 = u * u;
        self.max_abs(u);
        // The first `n` errors (`sq` and the integrals hold `n`).
        let m = e.len().min(n);
        if m == n && self.ep_len == n {
            self.lanes(t, u2, &e[..n], n);
        } else {
            self.lanes(t, u2, &e[..m], m.min(self.ep_len));
        }
        self.tp = t;
        self.up2 = u2;
        self.ep_len = m;
        self.has_last = true;
        self.full = m == n;
    }

    /// `max_u.max(|u|)`: `max_u` starts at `0.0` and only takes values of `|u|`, so it is
    /// never NaN nor `-0.0`, and `f64::max` keeps it for a NaN `|u|` as this does.
    #[inline(always)]
    fn max_abs(&mut self, u: f64) {
        let au = u.abs();
        if au > self.max_u {
            self.max_u = au;
        }
    }

    /// A change of the plant's region (`changes.0`) or stage (`changes.1`) at `t`, a sample of
    /// the window.
    fn changes(&mut self, t: f64, changes: (bool, bool)) {
        if changes.0 {
            self.region_changes.push(t);
        }
        if changes.1 {
            self.stage_changes.push(t);
        }
    }

    /// The sums of squares over `e` (the first `m <= n` errors) and the trapezoids from the last
    /// sample over the first `k` of them (`k <= m`, `k <= ep_len`). Per error, `|e|`, `e^2`
    /// and `(t - t_0) |e|` are computed once and kept for the next sample's trapezoid: the
    /// products [`metrics`] computes for both ends of an interval are the same values (the
    /// same operands), so the sums keep their bits.
    #[inline(always)]
    fn lanes(&mut self, t: f64, u2: f64, e: &[f64], k: usize) {
        if self.has_last {
            self.trapezoids(t, u2, e, k);
        } else {
            let dt_e = t - self.t0;
            let m = e.len();
            let (sq, pa, pq, pw) = (
                &mut self.sq.as_mut()[..m],
                &mut self.pa.as_mut()[..m],
                &mut self.pq.as_mut()[..m],
                &mut self.pw.as_mut()[..m],
            );
            for j in 0..m {
                let e = e[j];
                let (a, q) = (e.abs(), e * e);
                sq[j] += q;
                (pa[j], pq[j], pw[j]) = (a, q, dt_e * a);
            }
        }
    }

    /// [`Self::lanes`] of a window holding a sample before this one (`has_last`).
    #[inline(always)]
    fn trapezoids(&mut self, t: f64, u2: f64, e: &[f64], k: usize) {
        let dt_e = t - self.t0;
        let m = e.len();
        let (sq, pa, pq, pw) = (
            &mut self.sq.as_mut()[..m],
            &mut self.pa.as_mut()[..m],
            &mut self.pq.as_mut()[..m],
            &mut self.pw.as_mut()[..m],
        );
        let h = 0.5 * (t - self.tp);
        self.effort += h * (self.up2 + u2);
        let (iae, ise, itae) = (
            &mut self.iae.as_mut()[..k],
            &mut self.ise.as_mut()[..k],
            &mut self.itae.as_mut()[..k],
        );
        for j in 0..k {
            let e = e[j];
            let (a, q) = (e.abs(), e * e);
            let w = dt_e * a;
            sq[j] += q;
            iae[j] += h * (pa[j] + a);
            ise[j] += h * (pq[j] + q);
            itae[j] += h * (pw[j] + w);
            (pa[j], pq[j], pw[j]) = (a, q, w);
        }
        for j in k..m {
            let e = e[j];
            let (a, q) = (e.abs(), e * e);
            sq[j] += q;
            (pa[j], pq[j], pw[j]) = (a, q, dt_e * a);
        }
    }

    fn metrics(self, w: &Window, n: usize, step: Option<StepFigures>) -> Metrics {
        let count = self.count;
        Metrics {
            window: w.name.clone(),
            samples: count,
            mse: self.sq.as_ref().iter().map(|v| v / count as f64).collect(),
            iae: self.iae.as_ref().to_vec(),
            ise: self.ise.as_ref().to_vec(),
            itae: self.itae.as_ref().to_vec(),
            rise_time: step.as_ref().and_then(|m| m.rise_time.0),
            rise_time_status: step
                .as_ref()
                .map_or(FigureStatus::NotComputed, |m| m.rise_time.1),
            settling_time: step.as_ref().and_then(|m| m.settling_time.0),
            settling_time_status: step
                .as_ref()
                .map_or(FigureStatus::NotComputed, |m| m.settling_time.1),
            overshoot: step.as_ref().and_then(|m| m.overshoot.0),
            overshoot_status: step
                .as_ref()
                .map_or(FigureStatus::NotComputed, |m| m.overshoot.1),
            steps: step.map(|m| m.steps).unwrap_or_default(),
            // `|e_1|` of the window's last sample, `pa[0]` when it had an error (`ep_len >= 1`;
            // the same `abs`), 0 when it had none, as `metrics` takes it.
            steady_state_error: if n > 0 && self.ep_len >= 1 {
                self.pa.as_ref()[0]
            } else {
                0.0
            },
            control_effort: self.effort,
            max_abs_u: self.max_u,
            region_changes: self.region_changes,
            stage_changes: self.stage_changes,
        }
    }
}

/// Every window's accumulators, fixed-length for 1 to [`MAX_FIXED`] states.
#[derive(Debug, Clone)]
enum Accs {
    F1(Vec<Acc<[f64; 1]>>),
    F2(Vec<Acc<[f64; 2]>>),
    F3(Vec<Acc<[f64; 3]>>),
    F4(Vec<Acc<[f64; 4]>>),
    F5(Vec<Acc<[f64; 5]>>),
    F6(Vec<Acc<[f64; 6]>>),
    F7(Vec<Acc<[f64; 7]>>),
    F8(Vec<Acc<[f64; 8]>>),
    Any(Vec<Acc<Box<[f64]>>>),
}

/// `$body` with `$v` bound to the vector of accumulators, whatever their length.
macro_rules! each_accs {
    ($accs:expr, $v:ident => $body:expr) => {
        match $accs {
            Accs::F1($v) => $body,
            Accs::F2($v) => $body,
            Accs::F3($v) => $body,
            Accs::F4($v) => $body,
            Accs::F5($v) => $body,
            Accs::F6($v) => $body,
            Accs::F7($v) => $body,
            Accs::F8($v) => $body,
            Accs::Any($v) => $body,
        }
    };
}

impl Accs {
    fn new(n: usize, windows: usize) -> Self {
        fn v<L: Lanes>(n: usize, windows: usize) -> Vec<Acc<L>> {
            (0..windows).map(|_| Acc::new(n)).collect()
        }
        match n {
            1 => Self::F1(v(n, windows)),
            2 => Self::F2(v(n, windows)),
            3 => Self::F3(v(n, windows)),
            4 => Self::F4(v(n, windows)),
            5 => Self::F5(v(n, windows)),
            6 => Self::F6(v(n, windows)),
            7 => Self::F7(v(n, windows)),
            8 => Self::F8(v(n, windows)),
            _ => Self::Any(v(n, windows)),
        }
    }
}

/// A sample to every window of `accs` holding it (no call in the loop, so nothing is spilled
/// around one).
#[inline(always)]
fn add_all<L: Lanes>(accs: &mut [Acc<L>], bounds: &[Bounds], s: &crate::trace::Sample<'_>) {
    for (a, b) in accs.iter_mut().zip(bounds) {
        if b.contains(s.t) {
            a.add(s.t, s.u, s.e);
        }
    }
}

/// A change of the plant's region or stage at `s` to every window of `accs` holding it.
#[inline(always)]
fn changes_all<L: Lanes>(accs: &mut [Acc<L>], bounds: &[Bounds], t: f64, changes: (bool, bool)) {
    for (a, b) in accs.iter_mut().zip(bounds) {
        if b.contains(t) {
            a.changes(t, changes);
        }
    }
}

impl OnlineMetrics {
    /// Accumulators for `windows` of a run of `n` states.
    pub fn new(n: usize, windows: &[Window]) -> Self {
        Self {
            n,
            windows: windows.to_vec(),
            bounds: windows.iter().map(Bounds::of).collect(),
            accs: Accs::new(n, windows.len()),
            prev: None,
        }
    }

    /// The metrics of every window that holds a sample, in the windows' order, with the
    /// step-response figures taken from `trace` (the run's kept trace) where given.
    pub fn finish_with(self, trace: Option<&Trace>) -> Vec<Metrics> {
        self.finish_by(|w| {
            trace.and_then(|tr| metrics(tr, w)).map(|m| StepFigures {
                rise_time: (m.rise_time, m.rise_time_status),
                settling_time: (m.settling_time, m.settling_time_status),
                overshoot: (m.overshoot, m.overshoot_status),
                steps: m.steps,
            })
        })
    }

    /// [`Self::finish_with`] with the step-response figures computed from `steps`, the
    /// [`StepColumns`] of the same run: the metrics of [`metrics`] on the run's whole trace,
    /// without keeping it.
    pub fn finish_with_steps(self, steps: &StepColumns) -> Vec<Metrics> {
        let segments = steps.segments();
        self.finish_by(|w| Some(figures_of(&segments, w)))
    }

    fn finish_by(self, figures: impl Fn(&Window) -> Option<StepFigures>) -> Vec<Metrics> {
        let (n, windows) = (self.n, self.windows);
        each_accs!(self.accs, v => windows
            .iter()
            .zip(v)
            .filter(|(_, a)| a.count > 0)
            .map(|(w, a)| a.metrics(w, n, figures(w)))
            .collect())
    }
}

impl crate::trace::Recorder for OnlineMetrics {
    #[inline(always)]
    fn record(&mut self, s: &crate::trace::Sample<'_>) {
        let bounds = &self.bounds;
        each_accs!(&mut self.accs, v => add_all(v, bounds, s));
        // The region and stage of the last sample again (the common sample): nothing to note
        // (one comparison of the pair, the windows' loop only in the cold path). Else a change,
        // or the first sample.
        if self.prev != Some((s.region, s.stage)) {
            self.changed(s.t, s.region, s.stage);
        }
    }
}

impl OnlineMetrics {
    /// A sample whose region or stage is not the last sample's, or the first sample: the
    /// changes to every window holding `t` (none for the first sample), and the new region and
    /// stage kept.
    #[cold]
    #[inline(never)]
    fn changed(&mut self, t: f64, region: usize, stage: pwlctl_core::Stage) {
        if let Some((r, st)) = self.prev {
            let changes = (region != r, stage != st);
            let bounds = &self.bounds;
            each_accs!(&mut self.accs, v => changes_all(v, bounds, t, changes));
        }
        self.prev = Some((region, stage));
    }
}

/// What a study records of a run it does not keep: the metrics of every window online
/// ([`OnlineMetrics`]), the columns of the step-response figures ([`StepColumns`]) and the
/// hand-overs `(t, region)` (region 1-based, as [`Trace::handovers`] lists them). The runner
/// hands it every sample directly, without building a [`Sample`](crate::trace::Sample) for a
/// recorder behind `dyn` ([`crate::runner::run_online`]); [`Self::finish`] gives the metrics of
/// [`metrics`] on the run's whole trace, bit for bit.
#[derive(Debug, Clone)]
pub struct OnlineRun {
    /// The metrics of every window.
    pub metrics: OnlineMetrics,
    /// The step-response columns.
    pub steps: StepColumns,
    /// The hand-overs `(t, region)`, in time order.
    pub handovers: Vec<(f64, usize)>,
}

impl OnlineRun {
    /// Empty, for a run of `n` states, `samples` samples and the windows `windows`.
    pub fn new(n: usize, windows: &[Window], samples: usize) -> Self {
        Self {
            metrics: OnlineMetrics::new(n, windows),
            steps: StepColumns::with_capacity(samples),
            handovers: Vec::new(),
        }
    }

    /// The metrics of every window that holds a sample, with their step-response figures
    /// ([`OnlineMetrics::finish_with_steps`]), and the hand-overs.
    pub fn finish(self) -> (Vec<Metrics>, Vec<(f64, usize)>) {
        (self.metrics.finish_with_steps(&self.steps), self.handovers)
    }
}

impl crate::trace::Recorder for OnlineRun {
    #[inline(always)]
    fn record(&mut self, s: &crate::trace::Sample<'_>) {
        self.metrics.record(s);
        self.steps.record(s);
        if s.handover {
            self.handovers.push((s.t, s.region));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trace::Sample;
    use approx::assert_abs_diff_eq;
    use pwlctl_core::Stage;

    fn push(tr: &mut Trace, t: f64, x1: f64, xm1: f64, u: f64, region: usize) {
        push_r(tr, t, 1.0, x1, xm1, u, region);
    }

    fn push_r(tr: &mut Trace, t: f64, r: f64, x1: f64, xm1: f64, u: f64, region: usize) {
        let (x, xm, e) = ([x1], [xm1], [xm1 - x1]);
        tr.push(&Sample {
            t,
            r,
            region,
            ref_region: 1,
            stage: Stage::Pid,
            handover: false,
            u,
            u_pid: u,
            u_mrac: 0.0,
            blend: 0.0,
            criterion: None,
            x: &x,
            xm: &xm,
            e: &e,
            params: None,
            xhat: None,
            ident: None,
            plant: &[],
        });
    }

    #[test]
    fn hand_computed_metrics() {
        // Samples at t = 0, 1, 2, 3 with x1 = 0, 0.5, 1.1, 1.0, target x_m1 = 1 throughout:
        // e = 1, 0.5, -0.1, 0.
        let mut tr = Trace::new(1);
        push(&mut tr, 0.0, 0.0, 1.0, 2.0, 1);
        push(&mut tr, 1.0, 0.5, 1.0, 1.0, 1);
        push(&mut tr, 2.0, 1.1, 1.0, -1.0, 2);
        push(&mut tr, 3.0, 1.0, 1.0, 0.0, 2);
        let m = metrics(&tr, &Window::all()).unwrap();
        // MSE = (1 + 0.25 + 0.01 + 0) / 4 = 0.315.
        assert_abs_diff_eq!(m.mse[0], 0.315, epsilon = 1e-15);
        // IAE (trapezoid) = (1 + 0.5)/2 + (0.5 + 0.1)/2 + (0.1 + 0)/2 = 0.75 + 0.3 + 0.05 = 1.1.
        assert_abs_diff_eq!(m.iae[0], 1.1, epsilon = 1e-15);
        // ISE = (1 + 0.25)/2 + (0.25 + 0.01)/2 + 0.01/2 = 0.625 + 0.13 + 0.005 = 0.76.
        assert_abs_diff_eq!(m.ise[0], 0.76, epsilon = 1e-15);
        // ITAE: values (t |e|) = 0, 0.5, 0.2, 0 -> 0.25 + 0.35 + 0.1 = 0.7.
        assert_abs_diff_eq!(m.itae[0], 0.7, epsilon = 1e-15);
        // 10 % first reached at t = 1 (0.5), 90 % at t = 2 (1.1): rise time 1 s.
        assert_eq!(m.rise_time, Some(1.0));
        // |x - 1| > 0.02 last at t = 2 (0.1): settled from t = 3.
        assert_eq!(m.settling_time, Some(3.0));
        assert_abs_diff_eq!(m.overshoot.unwrap(), 10.0, epsilon = 1e-12);
        assert_eq!(m.steps.len(), 1, "a constant r makes one segment");
        assert_eq!(m.settling_time_status, FigureStatus::Ok);
        // Effort: u^2 = 4, 1, 1, 0 -> 2.5 + 1 + 0.5 = 4.
        assert_abs_diff_eq!(m.control_effort, 4.0, epsilon = 1e-15);
        assert_abs_diff_eq!(m.max_abs_u, 2.0);
        assert_eq!(m.region_changes, vec![2.0]);
        // Window (1, 3]: samples at 2 and 3 only; MSE = 0.01 / 2.
        let w = Window {
            name: "w".into(),
            start: 1.0,
            end: 3.0,
            start_inclusive: false,
            end_inclusive: true,
        };
        let m = metrics(&tr, &w).unwrap();
        assert_eq!(m.samples, 2);
        // The online accumulators give the same numbers, bit for bit.
        let mut on = OnlineMetrics::new(1, &[Window::all(), w.clone()]);
        for s in tr.iter() {
            crate::trace::Recorder::record(&mut on, &s);
        }
        let got = on.clone().finish_with(Some(&tr));
        assert_eq!(got[0], metrics(&tr, &Window::all()).unwrap());
        assert_eq!(got[1], m);
        // And with the step-response figures from the three columns instead of the trace.
        let mut cols = StepColumns::default();
        for s in tr.iter() {
            crate::trace::Recorder::record(&mut cols, &s);
        }
        assert_eq!(on.finish_with_steps(&cols), got);
        assert_abs_diff_eq!(m.mse[0], 0.005, epsilon = 1e-15);
    }

    #[test]
    fn step_figures_per_reference_step() {
        // r = 1 on t = 0..4, -1 from t = 5, x_m1 = r: the step's instant is t = 4, the last
        // sample recording r = 1 (the solvers use r(4+) = -1 from there).
        // Segment 1 (t = 0..3) is the hand-computed response above: rise 1 s, settled from
        // t = 3 (3 s), overshoot 10 %.
        // Segment 2 (t = 4..8): from x1 = 1 to target -1, Delta = -2; x1 = 1, 0.5, -0.5, -0.9,
        // -0.9 gives fractions 0, 0.25, 0.75, 0.95, 0.95: 10 % at t = 5, 90 % at t = 7, rise
        // 2 s; |x1 + 1| = 0.1 > 0.02 * 2 at the last sample: not settled; no overshoot (0 %).
        let mut tr = Trace::new(1);
        for (t, r, x1) in [
            (0.0, 1.0, 0.0),
            (1.0, 1.0, 0.5),
            (2.0, 1.0, 1.1),
            (3.0, 1.0, 1.0),
            (4.0, 1.0, 1.0),
            (5.0, -1.0, 0.5),
            (6.0, -1.0, -0.5),
            (7.0, -1.0, -0.9),
            (8.0, -1.0, -0.9),
        ] {
            push_r(&mut tr, t, r, x1, r, 0.0, 1);
        }
        let m = metrics(&tr, &Window::all()).unwrap();
        assert_eq!(m.steps.len(), 2);
        let (a, b) = (&m.steps[0], &m.steps[1]);
        assert_abs_diff_eq!(a.t, 0.0);
        assert_abs_diff_eq!(a.end, 3.0);
        assert_abs_diff_eq!(a.rise_time.unwrap(), 1.0, epsilon = 1e-15);
        assert_abs_diff_eq!(a.settling_time.unwrap(), 3.0, epsilon = 1e-15);
        assert_abs_diff_eq!(a.overshoot.unwrap(), 10.0, epsilon = 1e-12);
        assert_abs_diff_eq!(b.t, 4.0);
        assert_abs_diff_eq!(b.end, 8.0);
        assert_abs_diff_eq!(b.from, 1.0);
        assert_abs_diff_eq!(b.target, -1.0);
        assert_abs_diff_eq!(b.rise_time.unwrap(), 2.0, epsilon = 1e-15);
        assert_eq!(b.settling_time, None);
        assert_eq!(b.settling_time_status, FigureStatus::NotSettled);
        assert_abs_diff_eq!(b.overshoot.unwrap(), 0.0);
        // The window: the worst of its steps.
        assert_abs_diff_eq!(m.rise_time.unwrap(), 2.0, epsilon = 1e-15);
        assert_eq!(m.settling_time, None);
        assert_eq!(m.settling_time_status, FigureStatus::NotSettled);
        assert_abs_diff_eq!(m.overshoot.unwrap(), 10.0, epsilon = 1e-12);
        // The window t in [4, 8] holds the second step's instant only.
        let mut w = Window {
            name: "down".into(),
            start: 4.0,
            end: 8.0,
            start_inclusive: true,
            end_inclusive: true,
        };
        let m = metrics(&tr, &w).unwrap();
        assert_eq!(m.steps.len(), 1);
        assert_abs_diff_eq!(m.rise_time.unwrap(), 2.0, epsilon = 1e-15);
        // In JSON, the missing value is `null` with its reason beside it.
        let v = serde_json::to_value(&m).unwrap();
        assert!(v["settling_time"].is_null());
        assert_eq!(v["settling_time_status"], "not_settled");
        assert_eq!(v["rise_time_status"], "ok");
        // (4, 8] holds the step too: its response starts at t = 5.
        w.start_inclusive = false;
        let m = metrics(&tr, &w).unwrap();
        assert_eq!(m.steps.len(), 1);
        assert_abs_diff_eq!(m.steps[0].t, 4.0);
        // [6, 8] holds no step's start: no figure.
        w.start = 6.0;
        let m = metrics(&tr, &w).unwrap();
        assert!(m.steps.is_empty());
        assert_eq!(m.settling_time_status, FigureStatus::NoStep);
        // [0, 4] holds the first step only (the second's response starts at t = 5).
        let w4 = Window {
            name: "up".into(),
            start: 0.0,
            end: 4.0,
            start_inclusive: true,
            end_inclusive: true,
        };
        assert_eq!(metrics(&tr, &w4).unwrap().steps.len(), 1);
        // The window [0, 2] holds the first step, measured over its whole segment (to t = 3).
        let w = Window {
            name: "early".into(),
            start: 0.0,
            end: 2.0,
            start_inclusive: true,
            end_inclusive: true,
        };
        let m = metrics(&tr, &w).unwrap();
        assert_abs_diff_eq!(m.settling_time.unwrap(), 3.0, epsilon = 1e-15);
    }

    #[test]
    fn no_step_and_varying_reference() {
        // x1 = x_m1 = 1 throughout: Delta = 0 in the only segment, no figure has a value.
        let mut tr = Trace::new(1);
        for k in 0..5 {
            push(&mut tr, f64::from(k), 1.0, 1.0, 0.0, 1);
        }
        let m = metrics(&tr, &Window::all()).unwrap();
        assert_eq!(m.settling_time_status, FigureStatus::NoStep);
        assert_eq!(m.overshoot, None);
        // r changing at every sample (a ramp) makes no steps: one segment.
        let mut tr = Trace::new(1);
        for k in 0..6 {
            let t = f64::from(k);
            push_r(&mut tr, t, 0.1 * t, 0.1 * t, 0.1 * t, 0.0, 1);
        }
        assert_eq!(metrics(&tr, &Window::all()).unwrap().steps.len(), 1);
        // Online metrics without a kept trace say the figures were not computed.
        let mut on = OnlineMetrics::new(1, &[Window::all()]);
        for s in tr.iter() {
            crate::trace::Recorder::record(&mut on, &s);
        }
        let got = on.finish_with(None);
        assert_eq!(got[0].rise_time_status, FigureStatus::NotComputed);
    }

    #[test]
    fn online_metrics_of_every_state_dimension() {
        // The accumulators are arrays for 1 to 8 states and boxed slices beyond: both layouts
        // must give what the batch metrics of the same trace give, bit for bit, on two windows
        // (the second (0.2, 0.7], so that it opens after the first sample and closes before the
        // last). Errors e_j = sin(k + j) / (j + 1), u = cos(k), regions changing every 4 samples.
        let w = Window {
            name: "mid".into(),
            start: 0.2,
            end: 0.7,
            start_inclusive: false,
            end_inclusive: true,
        };
        for n in [1, 2, 3, 8, 9] {
            let mut tr = Trace::new(n);
            for k in 0..11u32 {
                let t = f64::from(k) * 0.1;
                let xm: Vec<f64> = vec![1.0; n];
                let e: Vec<f64> = (0..n)
                    .map(|j| (f64::from(k) + j as f64).sin() / (j as f64 + 1.0))
                    .collect();
                let x: Vec<f64> = xm.iter().zip(&e).map(|(m, e)| m - e).collect();
                let u = f64::from(k).cos();
                tr.push(&Sample {
                    t,
                    r: 1.0,
                    region: 1 + (k as usize / 4),
                    ref_region: 1,
                    stage: Stage::Pid,
                    handover: false,
                    u,
                    u_pid: u,
                    u_mrac: 0.0,
                    blend: 0.0,
                    criterion: None,
                    x: &x,
                    xm: &xm,
                    e: &e,
                    params: None,
                    xhat: None,
                    ident: None,
                    plant: &[],
                });
            }
            let windows = [Window::all(), w.clone()];
            let mut on = OnlineMetrics::new(n, &windows);
            for s in tr.iter() {
                crate::trace::Recorder::record(&mut on, &s);
            }
            let want: Vec<Metrics> = windows.iter().filter_map(|w| metrics(&tr, w)).collect();
            assert_eq!(want.len(), 2);
            assert_eq!(want[1].samples, 5, "samples 0.3 to 0.7");
            assert_eq!(on.finish_with(Some(&tr)), want, "n = {n}");
        }
    }

    /// The step figures gathered online ([`StepColumns`]) and the online accumulators against
    /// [`metrics`] on the kept trace (the definition), on many pseudo-random runs: references
    /// with steps at every position (at the second sample, at neighbouring samples, ramps, NaN
    /// and infinite values), states, errors and commands with ties, NaN, infinities and values
    /// whose differences overflow. Every figure must be the same (compared by `{:?}`, which
    /// tells `-0.0` from `0.0` and prints every bit of a number but a NaN's payload).
    #[test]
    fn step_columns_match_the_trace() {
        let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (seed >> 33) as u32
        };
        let specials = [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e308,
            -1e308,
            0.0,
            -0.0,
            1.0,
        ];
        let windows = [
            Window::all(),
            Window {
                name: "mid".into(),
                start: 3.0,
                end: 9.0,
                start_inclusive: false,
                end_inclusive: true,
            },
        ];
        for case in 0..4000 {
            let len = 1 + (next() % 30) as usize;
            let mut tr = Trace::new(1);
            let (mut r, mut x) = (1.0f64, 0.0f64);
            for k in 0..len {
                // r: mostly held, sometimes a new level, a ramp or a special value.
                r = match next() % 10 {
                    0..=5 => r,
                    6 | 7 => f64::from(next() % 5) - 2.0,
                    8 => r + 0.5,
                    _ if case % 7 == 0 => specials[(next() % 3) as usize],
                    _ => -r,
                };
                // x1: a walk with ties, and specials in some runs.
                x = match next() % 12 {
                    0 | 1 => x,
                    2 if case % 5 == 0 => specials[(next() % 8) as usize],
                    _ => x + (f64::from(next() % 9) - 3.0) * 0.25,
                };
                let xm = match next() % 20 {
                    0 if case % 3 == 0 => specials[(next() % 8) as usize],
                    _ => r,
                };
                let u = match next() % 10 {
                    0 if case % 4 == 0 => specials[(next() % 8) as usize],
                    _ => f64::from(next() % 7) - 3.0,
                };
                push_r(&mut tr, k as f64, r, x, xm, u, 1 + (next() % 2) as usize);
            }
            let mut on = OnlineMetrics::new(1, &windows);
            let mut cols = StepColumns::default();
            for s in tr.iter() {
                crate::trace::Recorder::record(&mut on, &s);
                crate::trace::Recorder::record(&mut cols, &s);
            }
            let want = format!("{:?}", on.clone().finish_with(Some(&tr)));
            // The online accumulators against the batch metrics too (errors with specials),
            // windows of one sample included (both integrals `+0.0` there).
            let batch: Vec<Metrics> = windows.iter().filter_map(|w| metrics(&tr, w)).collect();
            assert_eq!(format!("{batch:?}"), want, "case {case}, batch");
            let got = format!("{:?}", on.finish_with_steps(&cols));
            assert_eq!(got, want, "case {case}");
        }
    }

    /// The online metrics' window edges ([`Bounds`], open edges moved to the nearest float
    /// inside) hold the same samples as [`Window::contains`], for edges and times at and next to
    /// every kind of value (zeros, the tolerance, the largest floats, infinities, NaN).
    #[test]
    fn bounds_hold_what_the_window_holds() {
        let edges = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            TOL,
            -TOL,
            1e-300,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        let mut times: Vec<f64> = Vec::new();
        for &e in &edges {
            for v in [e, e + TOL, e - TOL] {
                times.extend([v, v.next_up(), v.next_down()]);
            }
        }
        for &start in &edges {
            for &end in &edges {
                for (si, ei) in [(true, true), (true, false), (false, true), (false, false)] {
                    let w = Window {
                        name: "w".into(),
                        start,
                        end,
                        start_inclusive: si,
                        end_inclusive: ei,
                    };
                    let b = Bounds::of(&w);
                    for &t in &times {
                        assert_eq!(b.contains(t), w.contains(t), "{w:?} at {t:e}");
                    }
                }
            }
        }
    }

    #[test]
    fn times_on_the_grid() {
        // Region change at the sample k = 35 of dt = 0.01: 35.0 * 0.01 = 0.35000000000000003.
        let mut tr = Trace::new(1);
        for k in 0..=40u32 {
            let t = f64::from(k) * 0.01;
            push(&mut tr, t, 1.0, 1.0, 0.0, if k < 35 { 1 } else { 2 });
        }
        let m = metrics(&tr, &Window::all()).unwrap();
        assert_eq!(format!("{}", m.region_changes[0]), "0.35000000000000003");
        let m = m.on_grid(0.01);
        assert_eq!(format!("{}", m.region_changes[0]), "0.35");
    }

    /// Samples whose error vector has fewer than `n` entries (or none) between full ones: the
    /// online accumulators take the first `m` errors into the sums and the trapezoids over the
    /// errors both ends have, and the common path of a full sample after a full one must give
    /// what that definition gives. The reference below is that definition written out with the
    /// same products (`(t_prev - t_0) |e_prev|` for the left end of the time-weighted
    /// trapezoid), compared by bits.
    #[test]
    fn online_metrics_with_short_error_vectors() {
        let n = 3;
        let lens = [3, 3, 2, 3, 3, 0, 3, 1, 1, 3, 3, 3, 2, 2, 3];
        let mut on = OnlineMetrics::new(n, &[Window::all()]);
        let (mut sq, mut iae, mut ise, mut itae) = ([0.0; 3], [0.0; 3], [0.0; 3], [0.0; 3]);
        let (mut effort, mut max_u, mut t0) = (0.0f64, 0.0f64, 0.0);
        let mut last: Option<(f64, f64, Vec<f64>)> = None;
        for (k, &m) in lens.iter().enumerate() {
            let t = k as f64 * 0.1;
            let u = (k as f64 * 0.7).sin() * 3.0;
            let e: Vec<f64> = (0..m).map(|j| ((k * 3 + j) as f64).cos() - 0.2).collect();
            let x = [0.0; 3];
            crate::trace::Recorder::record(
                &mut on,
                &Sample {
                    t,
                    r: 1.0,
                    region: 1,
                    ref_region: 1,
                    stage: Stage::Pid,
                    handover: false,
                    u,
                    u_pid: u,
                    u_mrac: 0.0,
                    blend: 0.0,
                    criterion: None,
                    x: &x,
                    xm: &x,
                    e: &e,
                    params: None,
                    xhat: None,
                    ident: None,
                    plant: &[],
                },
            );
            if k == 0 {
                t0 = t;
            }
            if u.abs() > max_u {
                max_u = u.abs();
            }
            for j in 0..m {
                sq[j] += e[j] * e[j];
            }
            if let Some((tp, up, ep)) = &last {
                let h = 0.5 * (t - tp);
                effort += h * (up * up + u * u);
                for j in 0..m.min(ep.len()) {
                    iae[j] += h * (ep[j].abs() + e[j].abs());
                    ise[j] += h * (ep[j] * ep[j] + e[j] * e[j]);
                    itae[j] += h * ((tp - t0) * ep[j].abs() + (t - t0) * e[j].abs());
                }
            }
            last = Some((t, u, e));
        }
        let got = on.finish_with(None).remove(0);
        let count = lens.len() as f64;
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(got.samples, lens.len());
        assert_eq!(bits(&got.mse), bits(&sq.map(|v| v / count)));
        assert_eq!(bits(&got.iae), bits(&iae));
        assert_eq!(bits(&got.ise), bits(&ise));
        assert_eq!(bits(&got.itae), bits(&itae));
        assert_eq!(got.control_effort.to_bits(), effort.to_bits());
        assert_eq!(got.max_abs_u.to_bits(), max_u.to_bits());
        let e_end = last.map_or(0.0, |(_, _, e)| e.first().copied().unwrap_or(0.0));
        assert_eq!(got.steady_state_error.to_bits(), e_end.abs().to_bits());
    }
}

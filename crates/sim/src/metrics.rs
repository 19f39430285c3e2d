//! Metrics: pure functions of a [`Trace`] and a time window.
//!
//! * `mse[j]`: mean over the window's samples of `(x_mj - x_j)^2` (the paper's measure, Tables
//!   3-5);
//! * `iae[j]`, `ise[j]`, `itae[j]`: `int |e_j|`, `int e_j^2`, `int (t - t_0) |e_j|` over the window
//!   (trapezoidal rule on the samples; `t_0` the window's first sample);
//! * step-response figures of state 1 against the reference model's value at the window's end
//!   (`target`), with `Delta = target - x_1(t_0)`: rise time (10 % to 90 % of `Delta`), settling
//!   time (after `t_0`, the time from which `|x_1 - target| <= 2 % |Delta|` to the window's end),
//!   overshoot (% of `|Delta|` beyond the target), steady-state error `|e_1|` at the last sample;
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
    /// Rise time of state 1 (s), if it reaches 90 %.
    pub rise_time: Option<f64>,
    /// Settling time of state 1 (s) to a 2 % band, if it settles.
    pub settling_time: Option<f64>,
    /// Overshoot of state 1 (% of the step).
    pub overshoot: f64,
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

fn trapz(t: &[f64], y: &[f64]) -> f64 {
    t.windows(2)
        .zip(y.windows(2))
        .map(|(t, y)| 0.5 * (t[1] - t[0]) * (y[0] + y[1]))
        .sum()
}

/// Rise time (10 % to 90 %), 2 % settling time and overshoot (%) of `x1` sampled at `t` (the
/// samples of one window) towards `target` (`x_m1` at the window's last sample); no rise or
/// settling time and 0 % overshoot for a step smaller than 1e-12.
fn step_figures(t: &[f64], x1: &[f64], target: f64) -> (Option<f64>, Option<f64>, f64) {
    let (Some(&start), Some(&t0)) = (x1.first(), t.first()) else {
        return (None, None, 0.0);
    };
    let delta = target - start;
    // Written as `> 1e-12` so that a NaN step gives no figures.
    let big = delta.abs() > 1e-12;
    if !big {
        return (None, None, 0.0);
    }
    let frac: Vec<f64> = x1.iter().map(|v| (v - start) / delta).collect();
    let t10 = frac.iter().position(|&f| f >= 0.1).map(|k| t[k]);
    let t90 = frac.iter().position(|&f| f >= 0.9).map(|k| t[k]);
    let rise_time = t10.zip(t90).map(|(a, b)| b - a);
    let band = 0.02 * delta.abs();
    let out = x1.iter().rposition(|v| (v - target).abs() > band);
    let settling_time = match out {
        None => Some(0.0),
        Some(k) if k + 1 < t.len() => Some(t[k + 1] - t0),
        Some(_) => None,
    };
    let overshoot = frac.iter().fold(0.0f64, |m, f| m.max((f - 1.0) * 100.0));
    (rise_time, settling_time, overshoot)
}

/// What the step-response figures of [`metrics`] need from a run, and nothing more: `t`, `x1`
/// and `x_m1` of every sample (24 bytes a sample, against the hundreds of a [`Trace`]). A run
/// recorded into [`OnlineMetrics`] and this gives, through [`OnlineMetrics::finish_with_steps`],
/// the same metrics as [`metrics`] of its whole trace, bit for bit (what a study records).
#[derive(Debug, Clone, Default)]
pub struct StepColumns {
    t: Vec<f64>,
    x1: Vec<f64>,
    xm1: Vec<f64>,
}

impl StepColumns {
    /// Empty columns with room for `samples` samples.
    pub fn with_capacity(samples: usize) -> Self {
        Self {
            t: Vec::with_capacity(samples),
            x1: Vec::with_capacity(samples),
            xm1: Vec::with_capacity(samples),
        }
    }

    /// The step-response figures over `w` (as [`metrics`] computes them), `None` when no
    /// sample falls in it.
    fn figures(&self, w: &Window) -> Option<(Option<f64>, Option<f64>, f64)> {
        let idx: Vec<usize> = (0..self.t.len())
            .filter(|&k| w.contains(self.t[k]))
            .collect();
        let &last = idx.last()?;
        let t: Vec<f64> = idx.iter().map(|&k| self.t[k]).collect();
        let x1: Vec<f64> = idx.iter().map(|&k| self.x1[k]).collect();
        Some(step_figures(&t, &x1, self.xm1[last]))
    }
}

impl crate::trace::Recorder for StepColumns {
    fn record(&mut self, s: &crate::trace::Sample<'_>) {
        self.t.push(s.t);
        self.x1.push(s.x.first().copied().unwrap_or(0.0));
        self.xm1.push(s.xm.first().copied().unwrap_or(0.0));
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
    let (rise_time, settling_time, overshoot) = if n > 0 {
        step_figures(&t, &col(&|k| s(k).x[0]), s(last).xm[0])
    } else {
        (None, None, 0.0)
    };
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
        settling_time,
        overshoot,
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
/// settling, overshoot) need the whole window against its final value and are left `None` /
/// 0 here: fill them with [`OnlineMetrics::finish_with`] from a kept (possibly decimated)
/// trace.
#[derive(Debug, Clone)]
pub struct OnlineMetrics {
    n: usize,
    windows: Vec<(Window, Acc)>,
    prev: Option<(usize, pwlctl_core::Stage)>,
}

#[derive(Debug, Clone)]
struct Acc {
    count: usize,
    t0: f64,
    sq: Vec<f64>,
    iae: Vec<f64>,
    ise: Vec<f64>,
    itae: Vec<f64>,
    effort: f64,
    max_u: f64,
    last: Option<(f64, f64, Vec<f64>)>,
    e1_last: f64,
    region_changes: Vec<f64>,
    stage_changes: Vec<f64>,
}

impl OnlineMetrics {
    /// Accumulators for `windows` of a run of `n` states.
    pub fn new(n: usize, windows: &[Window]) -> Self {
        let acc = Acc {
            count: 0,
            t0: 0.0,
            sq: vec![0.0; n],
            iae: vec![0.0; n],
            ise: vec![0.0; n],
            itae: vec![0.0; n],
            effort: 0.0,
            max_u: 0.0,
            last: None,
            e1_last: 0.0,
            region_changes: Vec::new(),
            stage_changes: Vec::new(),
        };
        Self {
            n,
            windows: windows.iter().map(|w| (w.clone(), acc.clone())).collect(),
            prev: None,
        }
    }

    /// The metrics of every window that holds a sample, in the windows' order, with the
    /// step-response figures taken from `trace` (the run's kept trace) where given.
    pub fn finish_with(self, trace: Option<&Trace>) -> Vec<Metrics> {
        self.finish_by(|w| {
            trace
                .and_then(|tr| metrics(tr, w))
                .map(|m| (m.rise_time, m.settling_time, m.overshoot))
        })
    }

    /// [`Self::finish_with`] with the step-response figures computed from `steps`, the
    /// [`StepColumns`] of the same run: the metrics of [`metrics`] on the run's whole trace,
    /// without keeping it.
    pub fn finish_with_steps(self, steps: &StepColumns) -> Vec<Metrics> {
        self.finish_by(|w| steps.figures(w))
    }

    fn finish_by(
        self,
        figures: impl Fn(&Window) -> Option<(Option<f64>, Option<f64>, f64)>,
    ) -> Vec<Metrics> {
        let n = self.n;
        self.windows
            .into_iter()
            .filter(|(_, a)| a.count > 0)
            .map(|(w, a)| {
                let step = figures(&w);
                Metrics {
                    window: w.name.clone(),
                    samples: a.count,
                    mse: a.sq.iter().map(|v| v / a.count as f64).collect(),
                    iae: a.iae,
                    ise: a.ise,
                    itae: a.itae,
                    rise_time: step.and_then(|m| m.0),
                    settling_time: step.and_then(|m| m.1),
                    overshoot: step.map_or(0.0, |m| m.2),
                    steady_state_error: if n > 0 { a.e1_last.abs() } else { 0.0 },
                    control_effort: a.effort,
                    max_abs_u: a.max_u,
                    region_changes: a.region_changes,
                    stage_changes: a.stage_changes,
                }
            })
            .collect()
    }
}

impl crate::trace::Recorder for OnlineMetrics {
    fn record(&mut self, s: &crate::trace::Sample<'_>) {
        let changed_region = self.prev.is_some_and(|(r, _)| r != s.region);
        let changed_stage = self.prev.is_some_and(|(_, st)| st != s.stage);
        self.prev = Some((s.region, s.stage));
        for (w, a) in &mut self.windows {
            if !w.contains(s.t) {
                continue;
            }
            if a.count == 0 {
                a.t0 = s.t;
            }
            a.count += 1;
            let u2 = s.u * s.u;
            a.max_u = a.max_u.max(s.u.abs());
            for (j, e) in s.e.iter().enumerate().take(self.n) {
                a.sq[j] += e * e;
            }
            if let Some((tp, up2, ep)) = &a.last {
                let h = 0.5 * (s.t - tp);
                a.effort += h * (up2 + u2);
                for (j, e) in s.e.iter().enumerate().take(self.n) {
                    let p = ep[j];
                    a.iae[j] += h * (p.abs() + e.abs());
                    a.ise[j] += h * (p * p + e * e);
                    a.itae[j] += h * ((tp - a.t0) * p.abs() + (s.t - a.t0) * e.abs());
                }
            }
            match &mut a.last {
                Some((tp, up2, ep)) => {
                    *tp = s.t;
                    *up2 = u2;
                    ep.clear();
                    ep.extend_from_slice(s.e);
                }
                None => a.last = Some((s.t, u2, s.e.to_vec())),
            }
            a.e1_last = s.e.first().copied().unwrap_or(0.0);
            if changed_region {
                a.region_changes.push(s.t);
            }
            if changed_stage {
                a.stage_changes.push(s.t);
            }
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
        let (x, xm, e) = ([x1], [xm1], [xm1 - x1]);
        tr.push(&Sample {
            t,
            r: 1.0,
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
        assert_abs_diff_eq!(m.overshoot, 10.0, epsilon = 1e-12);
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
}

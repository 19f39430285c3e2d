//! What a scenario file allows but a user almost surely did not mean: a partition with a gap or
//! an empty region, the identifier criterion on a plant that is not in companion form, a metric
//! window that holds no sample, a CSV reference that ends before the run. `pwlctl validate`,
//! `run` and `analyze` print these as warnings; none of them stops a run.

use pwlctl_core::switch::{Criterion, CriterionKind};

use super::{ControllerKind, Scenario, num};
use crate::plant::PlantModel;
use crate::signal::Signal;

/// Grid points sampled in the box for gaps in the partition (spread over the dimensions).
const GAP_SAMPLES: usize = 20_000;
/// Points per face sampled just outside each half-space of each region.
const FACE_SAMPLES: usize = 400;
/// How far outside a face (relative to `1 + |h|`) the face points are moved.
const FACE_STEP: f64 = 1e-7;
/// How far an entry of `A` or `b` may be from the shift structure's 0 or 1 (the files and the
/// hydraulic readings give them exactly; this only absorbs rounding of computed plants).
const SHIFT_TOL: f64 = 1e-12;
/// The largest half-width of the box searched for gaps.
const GAP_BOX_MAX: f64 = 1e100;
/// Most inequalities Fourier-Motzkin elimination may hold before it gives up (no warning).
const FM_CAP: usize = 4_096;

/// The short form of a vector for messages.
fn vec_text(x: &[f64]) -> String {
    let v: Vec<String> = x.iter().map(|v| num(*v)).collect();
    format!("[{}]", v.join(", "))
}

fn contains(region: &[(Vec<f64>, f64)], x: &[f64]) -> bool {
    region
        .iter()
        .all(|(row, h)| row.iter().zip(x).map(|(a, b)| a * b).sum::<f64>() <= *h)
}

/// Whether `{x : H x <= h}` is empty, by Fourier-Motzkin elimination (exact up to the rounding
/// of the combinations, with a relative tolerance); `None` when the elimination grows past
/// [`FM_CAP`] inequalities.
pub(crate) fn region_is_empty(region: &[(Vec<f64>, f64)], n: usize) -> Option<bool> {
    if region.iter().any(|(_, h)| *h == f64::NEG_INFINITY) {
        return Some(true);
    }
    // Rows `a x <= b` with finite b (`+inf` is no constraint).
    let mut rows: Vec<(Vec<f64>, f64)> = region
        .iter()
        .filter(|(_, h)| h.is_finite())
        .cloned()
        .collect();
    for j in 0..n {
        let (mut pos, mut neg, mut next) = (Vec::new(), Vec::new(), Vec::new());
        for (a, b) in rows {
            let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if a[j].abs() <= 1e-12 * scale || scale == 0.0 {
                next.push((a, b));
            } else if a[j] > 0.0 {
                let s = a[j];
                pos.push((a.iter().map(|v| v / s).collect::<Vec<f64>>(), b / s));
            } else {
                let s = -a[j];
                neg.push((a.iter().map(|v| v / s).collect::<Vec<f64>>(), b / s));
            }
        }
        if pos.len() * neg.len() + next.len() > FM_CAP {
            return None;
        }
        // x_j <= b_p - a_p' x' and x_j >= a_q' x' - b_q: feasible in x_j iff a_q' x' - b_q <=
        // b_p - a_p' x', i.e. (a_p + a_q) x' <= b_p + b_q (the x_j coefficients cancel).
        for (ap, bp) in &pos {
            for (aq, bq) in &neg {
                let mut a: Vec<f64> = ap.iter().zip(aq).map(|(x, y)| x + y).collect();
                a[j] = 0.0;
                next.push((a, bp + bq));
            }
        }
        rows = next;
    }
    // Every variable eliminated: rows read 0 <= b.
    Some(rows.iter().any(|(_, b)| *b < -1e-9 * (1.0 + b.abs())))
}

/// The first grid point of the box `|x_j| <= w` that lies in no region, and how many points
/// were sampled; then points just outside each region's faces (thin gaps a grid misses).
fn find_gap(regions: &[Vec<(Vec<f64>, f64)>], n: usize, w: f64) -> (Option<Vec<f64>>, usize) {
    let covered = |x: &[f64]| regions.iter().any(|r| contains(r, x));
    // An odd number of points per dimension, so that the grid holds the origin.
    let mut per = (GAP_SAMPLES as f64).powf(1.0 / n as f64).floor() as usize;
    per = per.max(3);
    if per.is_multiple_of(2) {
        per -= 1;
    }
    let total = per.pow(n as u32);
    let coord = |i: usize| -w + 2.0 * w * i as f64 / (per - 1) as f64;
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut idx = vec![0usize; n];
    let mut x = vec![0.0; n];
    for _ in 0..total {
        for (xj, &ij) in x.iter_mut().zip(&idx) {
            *xj = coord(ij);
        }
        if !covered(&x) {
            let d: f64 = x.iter().map(|v| v * v).sum();
            if best.as_ref().is_none_or(|(b, _)| d < *b) {
                best = Some((d, x.clone()));
            }
        }
        for ij in idx.iter_mut() {
            *ij += 1;
            if *ij < per {
                break;
            }
            *ij = 0;
        }
    }
    if let Some((_, x)) = best {
        return (Some(x), total);
    }
    // Faces: points of the grid projected on each hyperplane H_k x = h_k of each region, kept
    // when they lie in the region (a true face point), then moved outward by a small step.
    let mut sampled = total;
    let stride = (total / FACE_SAMPLES).max(1);
    for region in regions {
        for (row, h) in region.iter().filter(|(_, h)| h.is_finite()) {
            let norm2: f64 = row.iter().map(|v| v * v).sum();
            if norm2 == 0.0 {
                continue;
            }
            let mut k = 0usize;
            while k < total {
                let mut rest = k;
                for xj in x.iter_mut() {
                    *xj = coord(rest % per);
                    rest /= per;
                }
                k += stride;
                let d = (row.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>() - h) / norm2;
                for (xj, a) in x.iter_mut().zip(row) {
                    *xj -= d * a;
                }
                if !contains(region, &x) {
                    continue;
                }
                let step = FACE_STEP * (1.0 + h.abs()) / norm2.sqrt();
                let out: Vec<f64> = x
                    .iter()
                    .zip(row)
                    .map(|(v, a)| v + step * a / norm2.sqrt())
                    .collect();
                sampled += 1;
                if !covered(&out) {
                    return (Some(out), sampled);
                }
            }
        }
    }
    (None, sampled)
}

/// Whether `a`, `b` have the companion structure the identifier assumes: rows 1 to `n - 1` of
/// `A` are the shift (`a_(i, i+1) = 1`, every other entry 0) and `b` is zero there.
fn companion(a: &nalgebra::DMatrix<f64>, b: &nalgebra::DVector<f64>) -> bool {
    let n = a.nrows();
    let near = |v: f64, want: f64| (v - want).abs() <= SHIFT_TOL;
    (0..n.saturating_sub(1)).all(|i| {
        near(b[i], 0.0) && (0..n).all(|j| near(a[(i, j)], if j == i + 1 { 1.0 } else { 0.0 }))
    })
}

/// The first sample index `k` (of `0..=steps`) at `t = k dt` that window `w` holds, if any.
fn window_holds_a_sample(w: &crate::metrics::Window, dt: f64, steps: usize) -> bool {
    // The samples the window holds are consecutive: look near its start.
    let k0 = if w.start.is_finite() && w.start > 0.0 {
        ((w.start / dt).floor() as usize).saturating_sub(1)
    } else {
        0
    };
    (k0..=k0.saturating_add(3).min(steps)).any(|k| w.contains(k as f64 * dt))
}

impl Scenario {
    /// The `[[metrics.window]]`s (0-based, as in `metrics.window[k]`) that hold no sample of
    /// the run's grid `0, dt, ..., t_end`: their metrics would be left out silently.
    pub fn empty_windows(&self) -> Vec<usize> {
        let (dt, steps) = (self.simulation.dt, self.simulation.steps);
        self.windows
            .iter()
            .skip(1)
            .enumerate()
            .filter(|(_, w)| !window_holds_a_sample(w, dt, steps))
            .map(|(k, _)| k)
            .collect()
    }

    /// [`Scenario::warnings`], and the `[[metrics.window]]`s a run left without a sample
    /// because it ended early: `metrics` are the run's windows (those that held a sample),
    /// `last` the time of its last sample (`None` when it recorded none). The `warnings` of
    /// `summary.json`.
    pub fn run_warnings(
        &self,
        metrics: &[crate::metrics::Metrics],
        last: Option<f64>,
    ) -> Vec<String> {
        let mut out = self.warnings();
        let never = self.empty_windows();
        for (k, w) in self.windows.iter().skip(1).enumerate() {
            if never.contains(&k) || metrics.iter().any(|m| m.window == w.name) {
                continue;
            }
            out.push(format!(
                "metrics.window[{k}] (`{}`) holds no sample of this run, which {}: it has no \
                 metrics and is left out of the summary",
                w.name,
                // Rounded to the ns: `k dt` without its rounding noise.
                last.map_or("recorded no sample".into(), |t| format!(
                    "ended at t = {} s",
                    num((t * 1e9).round() / 1e9)
                ))
            ));
        }
        out
    }

    /// The warnings about this scenario (see the module docs), each a sentence naming the key.
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self
            .simulation
            .x0
            .iter()
            .any(|v| v.abs() >= crate::plant::BLOWUP)
        {
            out.push(format!(
                "simulation.x0 = {} has an entry beyond {}, where the simulator calls a state \
                 diverged: every run stops at t = 0",
                vec_text(&self.simulation.x0),
                num(crate::plant::BLOWUP)
            ));
        }
        self.partition_warnings(&mut out);
        self.identifier_warnings(&mut out);
        self.windup_warnings(&mut out);
        let t_end = self.simulation.t_end();
        for k in self.empty_windows() {
            let w = &self.windows[k + 1];
            out.push(format!(
                "metrics.window[{k}] (`{}`, from {} to {} s) holds no sample of the run (0 to {} \
                 s, dt = {} s): it has no metrics and is left out of the summary",
                w.name,
                num(w.start),
                num(w.end),
                num(t_end),
                num(self.simulation.dt)
            ));
        }
        if let Signal::Samples { t, .. } = &self.signal {
            let file = self
                .value_at("reference.path")
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_else(|| "the CSV file".into());
            if let (Some(first), Some(last)) = (t.first(), t.last()) {
                if *last < t_end {
                    out.push(format!(
                        "reference.path: {file} ends at t = {} s, before the run's end t_end = {} \
                         s: r is held at its last value from there on",
                        num(*last),
                        num(t_end)
                    ));
                }
                if *first > 0.0 {
                    out.push(format!(
                        "reference.path: {file} starts at t = {} s, after the run's start: r is \
                         held at its first value before",
                        num(*first)
                    ));
                }
            }
        }
        out
    }

    fn partition_warnings(&self, out: &mut Vec<String>) {
        let n = self.n;
        if self.regions.len() < 2 && self.regions.iter().all(|r| r.is_empty()) {
            return;
        }
        for (i, r) in self.regions.iter().enumerate() {
            if region_is_empty(r, n) == Some(true) {
                out.push(format!(
                    "regions: region {} is empty (no state satisfies all of its half-spaces): \
                     its settings are never used",
                    i + 1
                ));
            }
        }
        let covered = |x: &[f64]| self.regions.iter().any(|r| contains(r, x));
        let origin = vec![0.0; n];
        let by_ref =
            self.reference_model.source == pwlctl_core::refmodel::RefRegionSource::ReferenceState;
        if !covered(&self.simulation.x0) {
            out.push(format!(
                "regions: the initial state simulation.x0 = {} lies in no region: every run \
                 stops at t = 0",
                vec_text(&self.simulation.x0)
            ));
        }
        if by_ref && !covered(&origin) {
            out.push(format!(
                "regions: the reference model's state x_m starts at 0 = {}, which lies in no \
                 region, and picks the model's region (reference_model.source = \"reference\"): \
                 every run stops at t = 0",
                vec_text(&origin)
            ));
        }
        // The box: twice the largest of 1, |x0| and the distance of any bound from the origin.
        let mut w = 1.0f64;
        for v in &self.simulation.x0 {
            w = w.max(v.abs());
        }
        for (row, h) in self.regions.iter().flatten() {
            let norm: f64 = row.iter().map(|v| v * v).sum::<f64>().sqrt();
            if h.is_finite() && norm > 0.0 {
                w = w.max(h.abs() / norm);
            }
        }
        // Capped so that no product H_k x overflows (a gap that far out is not a user's).
        let w = (2.0 * w).min(GAP_BOX_MAX);
        if let (Some(x), sampled) = find_gap(&self.regions, n, w) {
            out.push(format!(
                "regions: the partition has a gap: x = {} lies in no region (found among {} \
                 points sampled in the box |x_j| <= {} and just outside each region's faces); a \
                 run stops with status outside_partition when the plant state{} gets there",
                vec_text(&x),
                sampled,
                num(w),
                if by_ref {
                    " or the reference model's state"
                } else {
                    ""
                }
            ));
        }
    }

    /// The switch limits its command, but the PID stage's integrator knows only the PID's own
    /// limits (`docs/scenario-format.md`, `[controller.switch]`): with wider ones it winds up
    /// while the switch holds the command at its limit.
    fn windup_warnings(&self, out: &mut Vec<String>) {
        let Some(pid) = &self.controller.pid else {
            return;
        };
        let switch = self.controller.kind == ControllerKind::Switch || self.controller.switch_given;
        if !switch
            || !pid
                .region
                .iter()
                .any(|r| r.ki.iter().any(|k| k.abs() > 0.0))
        {
            return;
        }
        let sw = &self.controller.switch.limits;
        for (side, s, p, wider) in [
            ("u_max", sw.u_max, pid.u_max, pid.u_max > sw.u_max),
            ("u_min", sw.u_min, pid.u_min, pid.u_min < sw.u_min),
        ] {
            if wider {
                out.push(format!(
                    "controller.switch.{side} = {} limits the command, but the PID stage's \
                     integrator is limited only by controller.pid.{side} = {}: it winds up while \
                     the switch holds the command at {}; set controller.pid.{side} to {} or \
                     tighter for the PID's anti-windup to act",
                    num(s),
                    num(p),
                    num(s),
                    num(s)
                ));
            }
        }
    }

    fn identifier_warnings(&self, out: &mut Vec<String>) {
        let uses = self.controller.switch.criterion.kind() == CriterionKind::Identifier
            && (self.controller.kind == ControllerKind::Switch || self.controller.switch_given);
        if !uses
            || !matches!(
                self.controller.switch.criterion,
                Criterion::Identifier { .. }
            )
        {
            return;
        }
        let PlantModel::Pwl(p) = &self.plant else {
            return;
        };
        for (i, (a, b)) in p.a.iter().zip(&p.b).enumerate() {
            if !companion(a, b) {
                out.push(format!(
                    "controller.switch.criterion = \"identifier\" estimates the last row of a \
                     plant in companion form (rows 1 to n-1 of A the shift x_i' = x_(i+1), b zero \
                     there), but plant region {} is not: the rows it does not estimate are \
                     taken as the shift, so its estimate and its hand-over gains are wrong for \
                     this plant",
                    i + 1
                ));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    /// `x1 <= 1` and `-x1 <= -2` (x1 >= 2) cannot both hold: empty; `x1 <= 2`, `x1 >= 1`:
    /// the strip [1, 2], not empty. In two dimensions `x1 + x2 <= 0`, `-x1 <= -1`, `-x2 <= -1`
    /// needs x1 + x2 >= 2 and <= 0: empty.
    #[test]
    fn fourier_motzkin_by_hand() {
        let empty = vec![(vec![1.0], 1.0), (vec![-1.0], -2.0)];
        assert_eq!(region_is_empty(&empty, 1), Some(true));
        let strip = vec![(vec![1.0], 2.0), (vec![-1.0], -1.0)];
        assert_eq!(region_is_empty(&strip, 1), Some(false));
        let tri = vec![
            (vec![1.0, 1.0], 0.0),
            (vec![-1.0, 0.0], -1.0),
            (vec![0.0, -1.0], -1.0),
        ];
        assert_eq!(region_is_empty(&tri, 2), Some(true));
        // Moving the first bound to 2 makes the single point (1, 1) feasible.
        let point = vec![
            (vec![1.0, 1.0], 2.0),
            (vec![-1.0, 0.0], -1.0),
            (vec![0.0, -1.0], -1.0),
        ];
        assert_eq!(region_is_empty(&point, 2), Some(false));
        assert_eq!(
            region_is_empty(&[(vec![1.0, 0.0], f64::NEG_INFINITY)], 2),
            Some(true)
        );
        assert_eq!(region_is_empty(&[], 2), Some(false));
    }

    #[test]
    fn a_thin_gap_is_found_at_a_face() {
        // x1 <= 0.1 and x1 >= 0.1 + 1e-6: a gap far thinner than the grid's spacing.
        let regions = vec![
            vec![(vec![1.0, 0.0], 0.1)],
            vec![(vec![-1.0, 0.0], -(0.1 + 1e-6))],
        ];
        let (x, _) = find_gap(&regions, 2, 2.0);
        let x = x.unwrap();
        assert!(x[0] > 0.1 && x[0] < 0.1 + 1e-6, "{x:?}");
        // The threshold partition (x1 <= 0.1, x1 >= 0.1) has none.
        let regions = vec![vec![(vec![1.0, 0.0], 0.1)], vec![(vec![-1.0, 0.0], -0.1)]];
        assert_eq!(find_gap(&regions, 2, 2.0).0, None);
    }

    #[test]
    fn companion_structure() {
        use nalgebra::{DMatrix, DVector};
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -3.0, -2.0]);
        assert!(companion(&a, &DVector::from_vec(vec![0.0, 1.0])));
        assert!(!companion(&a, &DVector::from_vec(vec![0.5, 1.0])));
        let a = DMatrix::from_row_slice(2, 2, &[-1.0, 1.0, -3.0, -2.0]);
        assert!(!companion(&a, &DVector::from_vec(vec![0.0, 1.0])));
    }
}

//! Chattering: region changes counted per sample, chattering episodes detected, a bounded report.
//!
//! A run *chatters* when its region changes come faster than any real switching process: the
//! state slides along a boundary and the region flips at (almost) every sample. The
//! [`ChatterDetector`] is fed, at every recorded sample, the region of each of three signals:
//!
//! * `plant`: the plant's own region, the scenario's partition at the plant's state (its true
//!   state behind simulated `[faults]`; absent for the subsea actuator, whose own events are in
//!   the run's `events`);
//! * `controller`: the controller's view of the plant's region (`region` in the trace; it
//!   differs from the plant's with `regions.hysteresis`);
//! * `reference`: the reference model's region (`ref_region`).
//!
//! **Definition.** With the window `W = simulation.chatter_window` (samples, default
//! [`DEFAULT_WINDOW`]) and the count `K = simulation.chatter_changes` (default
//! [`DEFAULT_CHANGES`]): a signal chatters at sample `k` when its region changed at `K` or more
//! of the `W` samples `k - W + 1 ..= k` (a change at sample `j` is a region at `j` other than
//! at `j - 1`). An *episode* is a maximal run of chattering samples; it is reported from the
//! first change of the window where it was detected to its last change, with its number of
//! changes, the region pair of its first change (the boundary) and the state when it was
//! detected. The time spent chattering is the sum of the episodes' lengths. The defaults (10
//! changes in 20 samples: a region change at every other sample for 0.2 s at `dt = 10 ms`) are
//! far above what a tracking run does (a few changes per reference step) and far below a
//! sliding mode (a change at nearly every sample).
//!
//! The report keeps the first [`MAX_EPISODES`] episodes of each signal and counts all of them;
//! the adaptive solver keeps the first [`MAX_KEPT_CROSSINGS`] located crossings and counts all
//! of them, and ends a run with [`RunStatus::Chattering`](crate::solver::RunStatus::Chattering)
//! when more than `simulation.max_crossings` (default [`DEFAULT_MAX_CROSSINGS`]) crossings fall
//! in one sample interval (a sliding mode, which an event-locating solver can only follow with
//! ever shorter steps). A fixed-step run that chatters still completes (its result is valid):
//! the report says so.

use std::collections::VecDeque;

/// Default `simulation.chatter_window` (samples).
pub const DEFAULT_WINDOW: usize = 100;
/// Default `simulation.chatter_changes` (region changes in a window).
pub const DEFAULT_CHANGES: usize = 10;
/// Default `simulation.max_crossings`: located crossings in one sample interval before the
/// adaptive solver ends the run as chattering.
pub const DEFAULT_MAX_CROSSINGS: usize = 1000;
/// Episodes kept per signal in the report (all are counted).
pub const MAX_EPISODES: usize = 32;
/// Located crossings kept in a run's `crossings` list (all are counted).
pub const MAX_KEPT_CROSSINGS: usize = 1000;

/// The chattering settings of a scenario (`[simulation]` keys).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct ChatterSettings {
    /// `W`: the window, in samples (>= 1).
    pub window: usize,
    /// `K`: region changes in a window that make it chattering (1 ..= `W`).
    pub changes: usize,
    /// The adaptive solvers' limit of located crossings in one sample interval (>= 1).
    pub max_crossings: usize,
}

impl Default for ChatterSettings {
    fn default() -> Self {
        Self {
            window: DEFAULT_WINDOW,
            changes: DEFAULT_CHANGES,
            max_crossings: DEFAULT_MAX_CROSSINGS,
        }
    }
}

/// One chattering episode of a signal.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Episode {
    /// Time of its first region change (s).
    pub start: f64,
    /// Time of its last region change (s).
    pub end: f64,
    /// Region changes in it.
    pub changes: u64,
    /// The region left at its first change (1-based).
    pub from: usize,
    /// The region entered at its first change (1-based).
    pub to: usize,
    /// The plant state when it was detected.
    pub x: Vec<f64>,
}

/// The region changes and chattering episodes of one signal.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct SignalReport {
    /// Region changes from one sample to the next.
    pub changes: u64,
    /// Chattering episodes.
    pub episodes_total: u64,
    /// Time spent chattering: the sum of the episodes' lengths (s).
    pub time_chattering: f64,
    /// The first [`MAX_EPISODES`] episodes.
    pub episodes: Vec<Episode>,
}

/// Where the adaptive solver stopped a sliding mode.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct CrossingStop {
    /// The start of the sample interval (s).
    pub t_sample: f64,
    /// The time of the last located crossing (s).
    pub t: f64,
    /// Crossings located in the interval.
    pub crossings: u64,
    /// The region left at the last crossing (1-based).
    pub from: usize,
    /// The region entered at the last crossing (1-based).
    pub to: usize,
    /// The plant state there.
    pub x: Vec<f64>,
}

/// The chattering report of a run (`chattering` in `summary.json`).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct ChatterReport {
    /// Whether any signal had an episode or the adaptive solver stopped a sliding mode.
    pub chattering: bool,
    /// `W` (samples).
    pub window: usize,
    /// `K` (changes).
    pub changes_in_window: usize,
    /// The plant's own region (absent for a plant with regions of its own, the actuator).
    pub plant: Option<SignalReport>,
    /// The controller's view of the plant's region.
    pub controller: SignalReport,
    /// The reference model's region.
    pub reference: SignalReport,
    /// Plant region crossings located between samples by the adaptive solver (all of them; the
    /// run's `crossings` list keeps the first [`MAX_KEPT_CROSSINGS`]).
    pub located_crossings: u64,
    /// The sliding mode that ended an adaptive run, if one did.
    pub stop: Option<CrossingStop>,
}

impl ChatterReport {
    /// The one line the CLI prints: region changes per signal, and the episodes when any.
    pub fn line(&self) -> String {
        let mut parts = Vec::new();
        let mut one = |name: &str, s: &SignalReport| {
            let mut p = format!("{name} {}", s.changes);
            if s.episodes_total > 0 {
                let first = s.episodes.first();
                p += &format!(
                    " ({} episode{}, {:.3} s chattering{})",
                    s.episodes_total,
                    if s.episodes_total == 1 { "" } else { "s" },
                    s.time_chattering,
                    first.map_or(String::new(), |e| format!(
                        ", first {:.3}-{:.3} s on {}|{}",
                        e.start, e.end, e.from, e.to
                    ))
                );
            }
            parts.push(p);
        };
        if let Some(p) = &self.plant {
            one("plant", p);
        }
        one("controller", &self.controller);
        one("reference model", &self.reference);
        let mut line = format!("Region changes: {}", parts.join(", "));
        if self.located_crossings > 0 {
            line += &format!("; {} located crossings", self.located_crossings);
        }
        if let Some(s) = &self.stop {
            line += &format!(
                "; stopped: {} crossings of {}|{} in the sample interval from {:.6} s",
                s.crossings, s.from, s.to, s.t_sample
            );
        }
        line += if self.chattering {
            " -- chattering"
        } else {
            " -- no chattering"
        };
        line
    }
}

#[derive(Debug, Clone, Copy)]
struct Change {
    k: u64,
    t: f64,
    from: usize,
    to: usize,
}

/// The detector of one signal.
#[derive(Debug, Clone, Default)]
struct Stream {
    last: Option<usize>,
    recent: VecDeque<Change>,
    open: Option<Episode>,
    report: SignalReport,
}

impl Stream {
    #[inline]
    fn feed(&mut self, k: u64, t: f64, region: usize, x: &[f64], set: &ChatterSettings) {
        let prev = self.last.replace(region);
        let changed = prev.is_some_and(|p| p != region);
        if !changed && self.recent.is_empty() {
            return;
        }
        self.push(k, t, prev, region, changed, x, set);
    }

    #[cold]
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        k: u64,
        t: f64,
        prev: Option<usize>,
        region: usize,
        changed: bool,
        x: &[f64],
        set: &ChatterSettings,
    ) {
        let w = set.window.max(1) as u64;
        while self.recent.front().is_some_and(|c| c.k + w <= k) {
            self.recent.pop_front();
        }
        if changed {
            self.report.changes += 1;
            if self.recent.len() >= set.window {
                self.recent.pop_front();
            }
            self.recent.push_back(Change {
                k,
                t,
                from: prev.unwrap_or(region),
                to: region,
            });
            if let Some(e) = &mut self.open {
                e.end = t;
                e.changes += 1;
            }
        }
        let chattering = self.recent.len() >= set.changes.max(1);
        match (&self.open, chattering) {
            (None, true) => {
                if let Some(first) = self.recent.front() {
                    self.open = Some(Episode {
                        start: first.t,
                        end: t,
                        changes: self.recent.len() as u64,
                        from: first.from + 1,
                        to: first.to + 1,
                        x: x.to_vec(),
                    });
                }
            }
            (Some(_), false) => self.close(),
            _ => {}
        }
    }

    /// The first sample at which the same region again can change this stream: when its oldest
    /// change in the window leaves it (`u64::MAX` without a change in the window, and then no
    /// episode is open: an episode is closed as soon as its window holds fewer than `K`
    /// changes). Before that, the same region again pops no change, so the chattering test and
    /// the open episode stay as they are: a no-op.
    fn wake(&self, set: &ChatterSettings) -> u64 {
        self.recent
            .front()
            .map_or(u64::MAX, |c| c.k.saturating_add(set.window.max(1) as u64))
    }

    fn close(&mut self) {
        if let Some(e) = self.open.take() {
            self.report.episodes_total += 1;
            self.report.time_chattering += e.end - e.start;
            if self.report.episodes.len() < MAX_EPISODES {
                self.report.episodes.push(e);
            }
        }
    }

    fn finish(mut self) -> SignalReport {
        self.close();
        self.report
    }
}

/// Counts region changes and detects chattering episodes, fed the regions (0-based) at every
/// sample; cheap (a comparison per signal) while no region changes and no change leaves a
/// window. See the module docs.
#[derive(Debug, Clone)]
pub struct ChatterDetector {
    set: ChatterSettings,
    k: u64,
    /// The regions fed last, and the first sample at which the same regions again can change a
    /// stream ([`Stream::wake`]): before it, they change nothing but the sample count (`wake`
    /// is 0 until the first sample, so `last` is not read before it is set).
    last: (Option<usize>, usize, usize),
    wake: u64,
    plant: Option<Stream>,
    controller: Stream,
    reference: Stream,
}

impl ChatterDetector {
    /// A detector with settings `set`; `plant` says whether the plant's own region is fed.
    pub fn new(set: ChatterSettings, plant: bool) -> Self {
        Self {
            set,
            k: 0,
            last: (None, 0, 0),
            wake: 0,
            plant: plant.then(Stream::default),
            controller: Stream::default(),
            reference: Stream::default(),
        }
    }

    /// One sample at `t`: the plant's own region (`None` when not known), the controller's
    /// view of it and the reference model's region (all 0-based), and the plant state `x`.
    #[inline]
    pub fn feed(
        &mut self,
        t: f64,
        plant: Option<usize>,
        controller: usize,
        reference: usize,
        x: &[f64],
    ) {
        let k = self.k;
        self.k += 1;
        let now = (plant, controller, reference);
        if k < self.wake && self.last == now {
            return;
        }
        self.last = now;
        if let (Some(s), Some(r)) = (&mut self.plant, plant) {
            s.feed(k, t, r, x, &self.set);
        }
        self.controller.feed(k, t, controller, x, &self.set);
        self.reference.feed(k, t, reference, x, &self.set);
        let set = &self.set;
        self.wake = self
            .plant
            .as_ref()
            .map_or(u64::MAX, |s| s.wake(set))
            .min(self.controller.wake(set))
            .min(self.reference.wake(set));
    }

    /// One sample with the same regions as the last, before any change leaves a window: then
    /// [`Self::feed`] would only count it, which this does, returning `true`; otherwise it does
    /// nothing and returns `false` (feed the sample then).
    #[inline(always)]
    pub fn repeat(&mut self, plant: Option<usize>, controller: usize, reference: usize) -> bool {
        let quiet = self.k < self.wake && self.last == (plant, controller, reference);
        self.k += u64::from(quiet);
        quiet
    }

    /// The report, closing any open episode at its last change.
    pub fn finish(self) -> ChatterReport {
        let plant = self.plant.map(Stream::finish);
        let controller = self.controller.finish();
        let reference = self.reference.finish();
        let chattering = plant.as_ref().is_some_and(|p| p.episodes_total > 0)
            || controller.episodes_total > 0
            || reference.episodes_total > 0;
        ChatterReport {
            chattering,
            window: self.set.window,
            changes_in_window: self.set.changes,
            plant,
            controller,
            reference,
            located_crossings: 0,
            stop: None,
        }
    }
}

/// A scenario's regions: per region, its half-spaces `(row, rhs)` meaning `row . x <= rhs`.
pub type HalfSpaces = [Vec<(Vec<f64>, f64)>];

/// The first region (0-based) whose half-spaces `row . x <= rhs` all hold, as
/// [`Partition::classify`](pwlctl_core::region::Partition::classify) on the scenario's regions.
pub fn classify(regions: &HalfSpaces, x: &[f64]) -> Option<usize> {
    regions.iter().position(|hs| {
        hs.iter().all(|(row, rhs)| {
            let v: f64 = row.iter().zip(x).map(|(a, b)| a * b).sum();
            v <= *rhs
        })
    })
}

/// A [`Recorder`](crate::trace::Recorder) that feeds a [`ChatterDetector`] and passes every
/// sample on to `inner`.
pub struct ChatterRecorder<'a, R: ?Sized> {
    /// The recorder the samples go on to.
    pub inner: &'a mut R,
    /// The detector.
    pub det: ChatterDetector,
    /// The scenario's partition, to classify the plant's own state (`None`: not classified).
    pub regions: Option<&'a HalfSpaces>,
    /// Whether the plant's region is the controller's (`region` of the sample): a PWL plant
    /// without a hysteresis band or faults, whose partition the controller classifies at every
    /// sample on the same state. Used when `regions` is `None`.
    pub plant_is_controller: bool,
    /// Whether the plant's true state is in the sample's plant signals (behind `[faults]`)
    /// rather than in `x` (the measurement).
    pub true_state: bool,
    /// `region` and `ref_region` of the last sample fed to the detector (when `regions` is
    /// `None`, they determine all three regions it was fed).
    seen: (usize, usize),
}

impl<'a, R: ?Sized> ChatterRecorder<'a, R> {
    /// A recorder feeding `det` before `inner`; `regions`, `plant_is_controller` and
    /// `true_state` as the fields of the same names.
    pub fn new(
        inner: &'a mut R,
        det: ChatterDetector,
        regions: Option<&'a HalfSpaces>,
        plant_is_controller: bool,
        true_state: bool,
    ) -> Self {
        Self {
            inner,
            det,
            regions,
            plant_is_controller,
            true_state,
            seen: (0, 0),
        }
    }
}

impl<R: crate::trace::Recorder + ?Sized> crate::trace::Recorder for ChatterRecorder<'_, R> {
    #[inline(always)]
    fn record(&mut self, s: &crate::trace::Sample<'_>) {
        // The common sample: the plant's region is the controller's or not fed (not
        // classified), and `region` and `ref_region` are those of the last sample fed, so the
        // detector's three regions are the same again ([`ChatterDetector::repeat`] on the
        // same values holds before a change leaves a window): counted only. Before the first
        // sample `wake` is 0, so `seen` is not read before it is set.
        if self.regions.is_none()
            && self.det.k < self.det.wake
            && (s.region, s.ref_region) == self.seen
        {
            self.det.k += 1;
            self.inner.record(s);
            return;
        }
        self.feed(s.t, s.region, s.ref_region, s.x, s.plant);
        self.inner.record(s);
    }
}

impl<R: ?Sized> ChatterRecorder<'_, R> {
    /// The sample to the detector, its plant's region classified where it has to be (its
    /// fields, not the sample, so that the sample a solver builds stays in registers).
    #[inline(never)]
    fn feed(&mut self, t: f64, region: usize, ref_region: usize, x: &[f64], plant: &[f64]) {
        let x = if self.true_state && plant.len() >= x.len() {
            &plant[..x.len()]
        } else {
            x
        };
        let controller = region.saturating_sub(1);
        let own = match self.regions {
            Some(r) => classify(r, x),
            None => self.plant_is_controller.then_some(controller),
        };
        self.seen = (region, ref_region);
        self.det
            .feed(t, own, controller, ref_region.saturating_sub(1), x);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use approx::assert_abs_diff_eq;

    const TOL: f64 = 1e-12;

    fn set(window: usize, changes: usize) -> ChatterSettings {
        ChatterSettings {
            window,
            changes,
            max_crossings: DEFAULT_MAX_CROSSINGS,
        }
    }

    /// Regions fed at t = k * 0.1 s for k = 0, 1, ...
    fn run(regions: &[usize], s: ChatterSettings) -> SignalReport {
        let mut d = ChatterDetector::new(s, false);
        for (k, &r) in regions.iter().enumerate() {
            d.feed(k as f64 * 0.1, None, r, 0, &[k as f64]);
        }
        d.finish().controller
    }

    /// Two changes far apart never chatter; every change is counted.
    #[test]
    fn isolated_changes_do_not_chatter() {
        let mut regions = vec![0; 50];
        regions[20..].fill(1);
        regions[40..].fill(0);
        let r = run(&regions, set(20, 10));
        assert_eq!(r.changes, 2);
        assert_eq!(r.episodes_total, 0);
        assert_abs_diff_eq!(r.time_chattering, 0.0, epsilon = TOL);
    }

    /// By hand, W = 4, K = 3: regions 0 0 1 0 1 0 0 0 0 0 change at samples 2, 3, 4, 5. At
    /// sample 4 the window 1..=4 holds the changes 2, 3, 4 (three): an episode opens, starting
    /// at the first of them (t = 0.2). At 5 the window 2..=5 holds four; at 6 (3..=6) three; at
    /// 7 (4..=7) two: the episode closes at its last change, t = 0.5, with 4 changes, from
    /// region 1 to 2 (1-based) at its first change, and x = 4 (the state at sample 4).
    #[test]
    fn an_episode_by_hand() {
        let r = run(&[0, 0, 1, 0, 1, 0, 0, 0, 0, 0], set(4, 3));
        assert_eq!(r.changes, 4);
        assert_eq!(r.episodes_total, 1);
        let e = &r.episodes[0];
        assert_abs_diff_eq!(e.start, 0.2, epsilon = TOL);
        assert_abs_diff_eq!(e.end, 0.5, epsilon = TOL);
        assert_eq!((e.changes, e.from, e.to), (4, 1, 2));
        assert_abs_diff_eq!(e.x[0], 4.0, epsilon = TOL);
        assert_abs_diff_eq!(r.time_chattering, 0.3, epsilon = TOL);
        // With K = 5 the same changes are not chattering.
        assert_eq!(
            run(&[0, 0, 1, 0, 1, 0, 0, 0, 0, 0], set(4, 5)).episodes_total,
            0
        );
    }

    /// A region flipping at every sample from 1 to 100 chatters for the whole time: one
    /// episode from the first change (t = 0.1) to the last (t = 10.0), still open at the end.
    #[test]
    fn sliding_is_one_long_episode() {
        let regions: Vec<usize> = (0..=100).map(|k| k % 2).collect();
        let r = run(&regions, ChatterSettings::default());
        assert_eq!(r.changes, 100);
        assert_eq!(r.episodes_total, 1);
        assert_abs_diff_eq!(r.episodes[0].start, 0.1, epsilon = TOL);
        assert_abs_diff_eq!(r.episodes[0].end, 10.0, epsilon = TOL);
        assert_eq!(r.episodes[0].changes, 100);
        assert_abs_diff_eq!(r.time_chattering, 9.9, epsilon = 1e-9);
    }

    /// Many short bursts: all counted, the first MAX_EPISODES kept.
    #[test]
    fn episodes_are_bounded() {
        let mut regions = Vec::new();
        for _ in 0..(MAX_EPISODES + 8) {
            regions.extend([0, 1, 0, 1, 0]);
            regions.extend([0; 10]);
        }
        let r = run(&regions, set(4, 3));
        assert_eq!(r.episodes_total, (MAX_EPISODES + 8) as u64);
        assert_eq!(r.episodes.len(), MAX_EPISODES);
        assert_eq!(r.changes, 4 * (MAX_EPISODES + 8) as u64);
    }

    /// The scenario's partition classifies like the core's (first match, closed regions).
    #[test]
    fn classify_threshold() {
        let regions = vec![vec![(vec![1.0, 0.0], 0.1)], vec![(vec![-1.0, 0.0], -0.1)]];
        assert_eq!(classify(&regions, &[0.1, 0.0]), Some(0));
        assert_eq!(classify(&regions, &[0.11, 0.0]), Some(1));
        assert_eq!(classify(&regions, &[f64::NAN, 0.0]), None);
    }

    /// The recorder's shortcut for a sample with the regions it last fed (two comparisons on
    /// the sample's 1-based regions) against the detector fed every sample: the same report
    /// on pseudo-random region sequences with long quiet runs, bursts that chatter, and region
    /// 0, which `saturating_sub` maps onto region 1's 0 (so a change of the sample's region
    /// may be no change for the detector).
    #[test]
    fn recorder_shortcut_matches_feeding_every_sample() {
        struct Nothing(usize);
        impl crate::trace::Recorder for Nothing {
            fn record(&mut self, _: &crate::trace::Sample<'_>) {
                self.0 += 1;
            }
        }
        let mut seed: u64 = 0x2545_F491_4F6C_DD1D;
        let mut next = move |m: u64| {
            seed = seed
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (seed >> 33) % m
        };
        for case in 0..200 {
            let (mut region, mut ref_region) = (1usize, 1usize);
            let mut samples = Vec::new();
            for _ in 0..300 {
                // Mostly the same regions; now and then a burst of changes or a jump to 0.
                match next(40) {
                    0 => region = next(3) as usize,
                    1 => ref_region = next(3) as usize,
                    2..=5 if case % 2 == 0 => region = 1 + (region % 2),
                    _ => {}
                }
                samples.push((region, ref_region));
            }
            for (plant_is_controller, window, changes) in [(true, 20, 5), (false, 6, 3)] {
                let settings = set(window, changes);
                let mut want = ChatterDetector::new(settings, plant_is_controller);
                let mut inner = Nothing(0);
                let mut rec = ChatterRecorder::new(
                    &mut inner,
                    ChatterDetector::new(settings, plant_is_controller),
                    None,
                    plant_is_controller,
                    false,
                );
                for (k, &(region, ref_region)) in samples.iter().enumerate() {
                    let t = k as f64 * 0.01;
                    let x = [t];
                    let c = region.saturating_sub(1);
                    want.feed(
                        t,
                        plant_is_controller.then_some(c),
                        c,
                        ref_region.saturating_sub(1),
                        &x,
                    );
                    let s = crate::trace::Sample {
                        t,
                        r: 0.0,
                        region,
                        ref_region,
                        stage: pwlctl_core::Stage::Pid,
                        handover: false,
                        u: 0.0,
                        u_pid: 0.0,
                        u_mrac: 0.0,
                        blend: 0.0,
                        criterion: None,
                        x: &x,
                        xm: &x,
                        e: &x,
                        params: None,
                        xhat: None,
                        ident: None,
                        plant: &[],
                    };
                    crate::trace::Recorder::record(&mut rec, &s);
                }
                let got = rec.det.finish();
                assert_eq!(inner.0, samples.len(), "every sample passed on");
                // `{:?}` shows every bit of the times (and tells -0.0 from 0.0).
                assert_eq!(
                    format!("{got:?}"),
                    format!("{:?}", want.finish()),
                    "case {case}, plant_is_controller {plant_is_controller}"
                );
            }
        }
    }
}

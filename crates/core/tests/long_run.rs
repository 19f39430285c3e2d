//! The firmware time base over a long run: an `f32` and an `f64` switch controller side by
//! side for 4e7 samples of 10 ms (111 h), every hand-over decided by timing (`T_min`, `T_hold`,
//! `T_blend`, `T_max` with `Latch::RestartOnEntry` and a measurement that alternates between the
//! regions), compared sample by sample with each other and with the schedule derived by hand;
//! and the old running-sum clock (`t += dt` in `T`, absolute times compared), which fails it.
//!
//! `long_run_f32_decides_like_f64` takes about 16 s in `cargo test` with the core at
//! `opt-level = 3` (the workspace's `[profile.dev.package.pwlctl-core]`), measured on the
//! project's 2-core machine under a load average of 12 (other builds running); the two old-clock
//! tests take 1 s together.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{c, p_m, ref_model, row};
use nalgebra::SVector;
use pwlctl_core::prelude::*;

/// Samples: 4e7 of 10 ms = 4e5 s = 111.1 h.
const SAMPLES: u64 = 40_000_000;
/// Visit lengths (samples): 120 in region 1, then 150 in region 2, repeated.
const VISIT_1: u64 = 120;
const VISIT_2: u64 = 150;
/// Blend weights agree to this between f32 and f64 and with the hand-derived schedule.
const BLEND_TOL: f64 = 1e-6;

/// The switch under test. The PID has zero gains (so `u_PID = 0` exactly) and the MRAC laws
/// zero adaptation gains (so `F`, `K` stay at `F_0`, `K_0`): nothing but timing decides.
/// Residual criterion with `eps_u = 1e3`: in region 1 `F_1 = [1, 0.5]`, `K_1 = 1` give
/// `rho = |F_1 x + K_1 r| = |-0.3 + 0.05 + 1| = 0.75 <= 1e3` (clearly passes); in region 2
/// `F_2 = 0`, `K_2 = 0` and the criterion requires `(F, K) != 0` (clearly fails).
fn switch<T: Real>() -> Switch<T, 2, 2, 1> {
    let zero = PidGains::pi(row(0.0, 0.0), row(0.0, 0.0));
    let pid = PidSpec::new([zero; 2]);
    let mut mrac = MracSpec::new(p_m());
    mrac.gamma_f = [T::zero(); 2];
    mrac.gamma_k = [T::zero(); 2];
    mrac.f0 = [row(1.0, 0.5), row(0.0, 0.0)];
    mrac.k0 = [T::one(), T::zero()];
    let spec = SwitchSpec {
        criterion: Criterion::Residual {
            eps_u: Some(c(1e3)),
            eps_rel: c(0.05),
            u_floor: T::one(),
        },
        latch: Latch::RestartOnEntry,
        mrac_init: MracInit::Continue,
        adapt_in_pid: false,
        t_min: c(0.05),
        t_hold: c(0.3),
        t_blend: c(0.5),
        t_max: c(0.8),
        limits: pwlctl_core::limits::CommandLimits::none(),
    };
    Switch::try_new(ref_model(), pid, mrac, spec).unwrap()
}

/// The measurement at sample `k`: `(-0.3, 0.1)` (region 1, `x1 <= 0.1`) for the first 120
/// samples of each cycle, `(0.5, 0.1)` (region 2) for the next 150.
fn measurement<T: Real>(k: u64) -> (usize, SVector<T, 2>) {
    if k % (VISIT_1 + VISIT_2) < VISIT_1 {
        (0, SVector::<T, 2>::new(c(-0.3), c(0.1)))
    } else {
        (1, SVector::<T, 2>::new(c(0.5), c(0.1)))
    }
}

/// The schedule by hand, at sample `j` of a visit (`j = 0` the entry; `dt = 0.01 s`):
/// region 1 passes from `j = 5` (`T_min = 0.05 s`) and hands over when the run has lasted
/// `T_hold = 0.3 s`, at `j = 5 + 30 = 35`; region 2 never passes and times out at
/// `T_max = 0.8 s`, `j = 80`. After a hand-over at `j_h`, `l = min(1, (j - j_h) / 50)`
/// (`T_blend = 0.5 s`). Each entry restarts PID (`RestartOnEntry`). Returns
/// `(stage, hand-over flag, blend)`.
fn expected(region: usize, j: u64) -> (Stage, bool, f64) {
    let jh = if region == 0 { 35 } else { 80 };
    if j < jh {
        (Stage::Pid, false, 0.0)
    } else {
        (Stage::Mrac, j == jh, ((j - jh) as f64 / 50.0).min(1.0))
    }
}

#[test]
fn long_run_f32_decides_like_f64() {
    let mut a = Sampled::new(switch::<f32>(), Method::Euler);
    let mut b = Sampled::new(switch::<f64>(), Method::Euler);
    let (r32, r64, dt32, dt64) = (1.0f32, 1.0f64, 0.01f32, 0.01f64);
    let mut handovers = 0u64;
    let mut j = 0u64;
    let mut last_region = usize::MAX;
    for k in 0..SAMPLES {
        let (region, x64) = measurement::<f64>(k);
        let (_, x32) = measurement::<f32>(k);
        j = if region == last_region { j + 1 } else { 0 };
        last_region = region;
        let o32 = a.step(r32, &x32, dt32).unwrap();
        let o64 = b.step(r64, &x64, dt64).unwrap();
        let (stage, handover, blend) = expected(region, j);
        let ok = o32.region == region
            && o64.region == region
            && o32.stage == stage
            && o64.stage == stage
            && o32.handover == handover
            && o64.handover == handover
            && (f64::from(o32.blend) - blend).abs() <= BLEND_TOL
            && (o64.blend - blend).abs() <= BLEND_TOL;
        assert!(
            ok,
            "sample {k} (t = {} h, visit sample {j}): expected {stage:?} {handover} {blend}, \
             f32 {:?} {} {}, f64 {:?} {} {}",
            k as f64 * 0.01 / 3600.0,
            o32.stage,
            o32.handover,
            o32.blend,
            o64.stage,
            o64.handover,
            o64.blend
        );
        handovers += u64::from(o64.handover);
    }
    assert_eq!(a.samples(), SAMPLES);
    // Two hand-overs per complete cycle of 270 samples (the last, partial cycle: 40e6 mod 270 =
    // 40, before region 1's hand-over at 35? no: 40 > 35, so one more).
    let cycles = SAMPLES / (VISIT_1 + VISIT_2);
    let rest = SAMPLES % (VISIT_1 + VISIT_2);
    assert_eq!(rest, 40);
    assert_eq!(handovers, 2 * cycles + 1);
}

/// The previous time base, verbatim in its rules (the switch of this crate before the elapsed
/// times): a running sum `t += dt` in `T`, the entry time `t_entry`, the start of the passing
/// run `pass_since` and the hand-over time `t_switch` kept as absolute times, compared with the
/// tolerance `1e-9 + 16 eps (|t| + 1)` at the absolute time `t`.
struct OldClock<T> {
    t: T,
    t_entry: T,
    pass_since: Option<T>,
    t_switch: T,
    stage: Stage,
    region: usize,
}

impl<T: Real> OldClock<T> {
    fn sample(&mut self, region: usize, ok: bool, dt: T) -> (Stage, bool, T) {
        let t = self.t;
        let tol = c::<T>(1e-9) + T::default_epsilon() * c::<T>(16.0) * (t.abs() + T::one());
        if region != self.region {
            self.region = region;
            self.t_entry = t;
            self.pass_since = None;
            self.stage = Stage::Pid; // RestartOnEntry
        }
        let mut handover = false;
        if self.stage == Stage::Pid {
            let in_region = t - self.t_entry;
            let pass = ok && in_region + tol >= c(0.05);
            self.pass_since = match (pass, self.pass_since) {
                (false, _) => None,
                (true, None) => Some(t),
                (true, since) => since,
            };
            let held = self.pass_since.is_some_and(|s| t - s + tol >= c(0.3));
            if held || in_region + tol >= c(0.8) {
                self.stage = Stage::Mrac;
                self.t_switch = t;
                self.pass_since = None;
                handover = true;
            }
        }
        let blend = if self.stage == Stage::Mrac {
            ((t - self.t_switch) / c(0.5)).min(T::one())
        } else {
            T::zero()
        };
        self.t += dt;
        (self.stage, handover, blend)
    }
}

/// The old clock in `f32` departs from the schedule (which `f64` and the new time base keep for
/// all 4e7 samples): its rounding at the absolute time soon decides a threshold met on a whole
/// number of periods wrongly; later its `t` advances by 0.009766 instead of 0.01 (past 2^13 s =
/// 2.3 h, 2.3 % slow) and not at all past 2^18 s = 72.8 h, so no threshold is ever met again.
#[test]
fn old_running_sum_clock_fails_in_f32() {
    let mut old = OldClock::<f32> {
        t: 0.0,
        t_entry: 0.0,
        pass_since: None,
        t_switch: f32::NAN,
        stage: Stage::Pid,
        region: usize::MAX,
    };
    let mut j = 0u64;
    let mut last_region = usize::MAX;
    let mut first_decision_miss = None;
    let mut first_blend_miss = None;
    let mut handovers_late = Vec::new();
    for k in 0..SAMPLES {
        let (region, _) = measurement::<f32>(k);
        j = if region == last_region { j + 1 } else { 0 };
        last_region = region;
        let (stage, handover, blend) = old.sample(region, region == 0, 0.01);
        let (e_stage, e_handover, e_blend) = expected(region, j);
        if (stage != e_stage || handover != e_handover) && first_decision_miss.is_none() {
            first_decision_miss = Some(k);
        }
        if (f64::from(blend) - e_blend).abs() > BLEND_TOL && first_blend_miss.is_none() {
            first_blend_miss = Some(k);
        }
        if k >= SAMPLES - 270 && handover {
            handovers_late.push((region, j));
        }
    }
    let hours = |k: u64| k as f64 * 0.01 / 3600.0;
    let kd = first_decision_miss.expect("the old f32 clock kept the hand-over decisions");
    let kb = first_blend_miss.expect("the old f32 clock kept the blend");
    eprintln!(
        "old f32 clock: first wrong hand-over decision at sample {kd} ({:.2} h), first blend \
         off by more than {BLEND_TOL} at sample {kb} ({:.4} h)",
        hours(kd),
        hours(kb)
    );
    // The blend `(t - t_switch) / T_blend` loses its 1e-6 within seconds (the rounding unit of
    // f32 at t = 4 s is 4.8e-7 s). The decisions are right for the first cycles and go wrong
    // within the first minute (measured: sample 3440, t = 34.4 s): the thresholds are whole
    // numbers of periods, and the rounding of the running sum, accumulated over a visit, soon
    // exceeds the tolerance taken at the absolute time.
    assert!(hours(kb) < 1.0 / 60.0, "{} h", hours(kb));
    assert!(kd > 2 * (VISIT_1 + VISIT_2) && kd < SAMPLES, "sample {kd}");
    // In the last cycle (t = 111 h) the clock stands still (t - t_entry = 0) and the tolerance
    // taken at the absolute time, 16 eps (t + 1) = 0.76 s, exceeds T_min and T_hold: region 1
    // hands over on entry, region 2 never (T_max = 0.8 s). The schedule is (0, 35), (1, 80).
    eprintln!(
        "old f32 clock, hand-overs in the last cycle (region, visit sample): {handovers_late:?}"
    );
    assert_eq!(handovers_late, [(0, 0)]);
}

/// The same old clock in `f64` keeps the schedule for the whole run: the failure above is the
/// `f32` running sum, not the rules.
#[test]
fn old_running_sum_clock_is_fine_in_f64() {
    let mut old = OldClock::<f64> {
        t: 0.0,
        t_entry: 0.0,
        pass_since: None,
        t_switch: f64::NAN,
        stage: Stage::Pid,
        region: usize::MAX,
    };
    let mut j = 0u64;
    let mut last_region = usize::MAX;
    for k in 0..SAMPLES {
        let (region, _) = measurement::<f64>(k);
        j = if region == last_region { j + 1 } else { 0 };
        last_region = region;
        let (stage, handover, blend) = old.sample(region, region == 0, 0.01);
        let (e_stage, e_handover, e_blend) = expected(region, j);
        assert!(
            stage == e_stage && handover == e_handover && (blend - e_blend).abs() <= BLEND_TOL,
            "sample {k}"
        );
    }
}

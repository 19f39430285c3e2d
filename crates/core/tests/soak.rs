//! Soak test (issue 14): 1e7 sampled steps (10 ms each, 27.8 h) of the `f32` switch controller
//! (the presets' eq43 gains, the paper's criterion) on the eq43 plant, with a switching
//! reference (+1 / -1 every 20 s), uniform measurement noise, and every 100 000th sample an
//! absurd one (NaN, infinite or `x1 = 1e20` in turn). Checked at every sample: `step_or_hold`
//! gives a finite `u`, the adaptive parameters stay finite and inside their projection box
//! `[-1000, 1000]`; and the resident memory does not grow over the
//! loop (constant memory, measured from `/proc/self/status` on Linux, besides the `no_std`,
//! no-allocation argument).
//!
//! Measured (this version, `--release`, 0.7 s for the 1e7 steps): parameters and `u` as
//! asserted, RSS 2612 -> 2616 kB. The *plant* does not stay bounded: the loop (the paper's
//! criterion, `sigma = 0`) leaves `|x| < 10` at sample 958 986 (2.7 h) and the measurement
//! then stays beyond the input bound, every later sample refused and the command held
//! (9.0e6 refusals). Without noise (`SOAK_NOISE=0`, a scale on the noise) it leaves at sample
//! 183 009, so the drift is the long square-wave run's, not the noise's (see docs/faults.md).
//!
//! Ignored by default (it needs `--release`: 0.8 s there); run it with
//! `cargo test -p pwlctl-core --release --test soak -- --ignored --nocapture`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{Eq43, XorShift, switch};
use nalgebra::Vector2;
use pwlctl_core::prelude::*;

/// The resident set size of this process (kB, from `/proc/self/status`; `None` elsewhere).
fn rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Memory may grow by at most this over the loop (kB): page-ins of code and stack, not data
/// growing with the number of samples (1e7 samples of even one byte each would be 10 MB).
const RSS_SLACK_KB: u64 = 1024;

const SAMPLES: u64 = 10_000_000;
const DT: f64 = 0.01;
/// The presets' projection bound on every entry of `F` and on `K`.
const BOUND: f32 = 1000.0;
/// Plant excursions beyond this are reported (not asserted: under noise and without leakage
/// the adaptive loop can drift, which the soak measures rather than hides).
const X_BOUND: f64 = 10.0;

#[test]
#[ignore = "soak test: 1e7 steps; see the module docs for the command"]
fn soak_1e7_steps_bounded_parameters_constant_memory() {
    // The sensor's range: without it an absurd finite reading (1e20) gives a finite but
    // absurd command (`k_p e ~ 2e21`), which the plant cannot survive.
    let mut ctl =
        Sampled::new(switch::<f32>(SwitchSpec::paper()), Method::Rk4).with_input_bound(100.0);
    let mut rng = XorShift(0x9E37_79B9_7F4A_7C15);
    let ns: f64 = std::env::var("SOAK_NOISE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1.0);
    let mut x = Vector2::new(0.0f64, 0.0);
    let (mut faults, mut handovers, mut x_max, mut u_max) = (0u64, 0u64, 0.0f64, 0.0f32);
    let (mut first_large, mut restarts) = (None, 0u64);
    let rss_before = rss_kb();
    for k in 0..SAMPLES {
        let r = if (k / 2000) % 2 == 0 { 1.0f32 } else { -1.0 };
        let mut m = Vector2::new(
            (x[0] + ns * rng.uniform(-0.005, 0.005)) as f32,
            (x[1] + ns * rng.uniform(-0.05, 0.05)) as f32,
        );
        let injected = k % 100_000 == 99_999;
        if injected {
            m[0] = match (k / 100_000) % 3 {
                0 => f32::NAN,
                1 => f32::INFINITY,
                _ => 1e20,
            };
        }
        let out = ctl.step_or_hold(r, &m, DT as f32);
        assert!(out.u.is_finite(), "sample {k}: u = {}", out.u);
        if out.fault.is_some() {
            faults += 1;
        }
        assert!(
            !injected || out.fault.is_some(),
            "sample {k}: absurd input accepted"
        );
        if out.handover {
            handovers += 1;
        }
        let p = &ctl.cont().mrac;
        assert!(
            p.f.iter().all(|f| f.iter().all(|v| v.abs() <= BOUND))
                && p.k.iter().all(|v| v.abs() <= BOUND),
            "sample {k}: parameters {p:?}"
        );
        x = Eq43::rk4(&x, f64::from(out.u), DT);
        if x.amax() >= X_BOUND && first_large.is_none() {
            first_large = Some(k);
        }
        if !x.iter().all(|v| v.is_finite()) {
            // The plant is not the controller's to keep finite; restart it from rest so that
            // the controller keeps being exercised (counted and reported).
            restarts += 1;
            x = Vector2::new(0.0, 0.0);
        }
        x_max = x_max.max(x.amax());
        u_max = u_max.max(out.u.abs());
    }
    let rss_after = rss_kb();
    println!(
        "{SAMPLES} samples: {faults} refused (held), {handovers} hand-overs, max |x| = {x_max:.4}, \
         max |u| = {u_max:.3}, first |x| >= {X_BOUND} at sample {first_large:?}, \
         {restarts} plant restarts, RSS {rss_before:?} -> {rss_after:?} kB"
    );
    if let (Some(a), Some(b)) = (rss_before, rss_after) {
        assert!(b <= a + RSS_SLACK_KB, "RSS grew from {a} to {b} kB");
    }
    // Every one of the 100 absurd samples was refused (asserted in the loop).
    assert!(faults >= SAMPLES / 100_000, "{faults}");
}

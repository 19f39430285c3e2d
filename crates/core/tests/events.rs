//! The event interface an event-locating solver reads: `Block::event_margin` (the largest margin
//! of the plant's region at `x` and the reference model's region at `x_m`, the paper's split
//! `x1 <= 0.1`) and `Block::needs_samples` (MRAC and PID never, the switch while its region is in
//! the PID stage).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use approx::assert_abs_diff_eq;
use common::{col, mrac, mrac_spec, pid, pid_spec, ref_model};
use pwlctl_core::block::Block;
use pwlctl_core::prelude::*;

/// Margins here are one subtraction: `x1 - 0.1`.
const TOL: f64 = 1e-15;

#[test]
fn mrac_margin_is_the_larger_of_plant_and_reference_model() {
    let m = mrac::<f64>();
    let (mut cont, mut disc) = m.initial();
    let x = col(0.0, 0.0);
    m.sample(&mut cont, &mut disc, 0.01, 1.0, &x).unwrap();
    // Both in region 1 (x1 = x_m1 = 0): margin 0 - 0.1.
    assert_abs_diff_eq!(m.event_margin(&cont, &disc, &x), -0.1, epsilon = TOL);
    // The plant at x1 = 0.05 (margin -0.05), x_m1 = 0.12 (margin 0.02, past the boundary).
    cont.xm = col(0.12, 0.0);
    let x = col(0.05, 0.0);
    assert_abs_diff_eq!(m.event_margin(&cont, &disc, &x), 0.02, epsilon = TOL);
    // After the discrete logic runs there, the reference model is in region 2 (x_m1 > 0.1:
    // margin 0.1 - 0.12) and the plant still in 1: the largest is -0.02.
    m.sample(&mut cont, &mut disc, 0.005, 1.0, &x).unwrap();
    assert_eq!(disc.regions.ref_region, 1);
    assert_abs_diff_eq!(m.event_margin(&cont, &disc, &x), -0.02, epsilon = TOL);
    assert!(!m.needs_samples(&disc));
}

#[test]
fn pid_needs_no_samples_and_switch_needs_them_in_its_pid_stage() {
    let p = pid::<f64>();
    let (mut cont, mut disc) = p.initial();
    let x = col(0.2, 0.0);
    p.sample(&mut cont, &mut disc, 0.01, 0.0, &x).unwrap();
    // Plant in region 2 (margin 0.1 - 0.2), x_m = 0 in region 1 (margin -0.1).
    assert_abs_diff_eq!(p.event_margin(&cont, &disc, &x), -0.1, epsilon = TOL);
    assert!(!p.needs_samples(&disc));

    let s = Switch::try_new(ref_model(), pid_spec(), mrac_spec(), SwitchSpec::paper()).unwrap();
    let (mut cont, mut disc) = s.initial();
    // Every region starts in the PID stage, where the hand-over test runs at samples.
    assert!(s.needs_samples(&disc));
    // At x = x_m = 0 the paper's test passes at once (its degenerate case, docs/reproduction.md)
    // and, with T_min = T_hold = T_blend = 0, region 1 is handed over at the first sample with
    // the blend done: from then on only events touch the discrete state.
    s.sample(&mut cont, &mut disc, 0.01, 0.0, &col(0.0, 0.0))
        .unwrap();
    assert_eq!(disc.stage[0], Stage::Mrac);
    assert!(!s.needs_samples(&disc));
    // Region 2 is still in its PID stage: once the plant is there, samples are needed again.
    disc.regions.region = 1;
    assert!(s.needs_samples(&disc));
}

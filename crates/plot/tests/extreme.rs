//! Extreme finite values (a run started at `x0 = 1e300`, issue 13: exit 101 in the plotting
//! code) are drawn at the edge of a finite axis: every plot is written, none panics.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use pwlctl_core::Stage;
use pwlctl_sim::trace::{Sample, Trace};

/// `samples` samples (dt = 0.01 s) whose states, errors and command are all `v` or `-v`.
fn extreme(v: f64, samples: usize) -> Trace {
    let mut tr = Trace::new(2);
    for k in 0..samples {
        let x = [v, -v];
        let xm = [0.0, 0.0];
        let e = [-v, v];
        tr.push(&Sample {
            t: k as f64 * 0.01,
            r: 1.0,
            region: 1,
            ref_region: 1,
            stage: Stage::Pid,
            handover: false,
            u: -v,
            u_pid: -v,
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
    tr
}

#[test]
fn extreme_finite_values_are_plotted_without_panic() {
    let dir = tempfile::tempdir().unwrap();
    // 1e300 and f64::MAX: all data beyond the axis limit on one side (one sample: a constant
    // series; two: a span that overflows when subtracted).
    for v in [1e300, -2.87e301, f64::MAX, 1e149] {
        for n in [1, 2] {
            let tr = extreme(v, n);
            let runs = [("big", &tr)];
            let stem = dir.path().join(format!("x{n}"));
            pwlctl_plot::states(&stem, "Extreme", &runs, &[], None).unwrap();
            pwlctl_plot::errors(&stem, "Extreme", &runs, None).unwrap();
            pwlctl_plot::control(&stem, "Extreme", &runs, None).unwrap();
            pwlctl_plot::overlay(&stem, "Extreme", &runs, &[]).unwrap();
            assert!(std::fs::metadata(stem.with_extension("png")).unwrap().len() > 0);
        }
    }
}

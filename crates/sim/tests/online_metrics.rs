//! Metrics computed as the run goes equal the metrics of the kept trace, for every window and
//! controller of the paper's Case 1, and a decimated trace keeps every k-th sample.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;

use pwlctl_sim::metrics::{OnlineMetrics, metrics};
use pwlctl_sim::runner::run_recorded;
use pwlctl_sim::scenario::{ControllerKind, Scenario};
use pwlctl_sim::trace::{Decimated, Trace};

#[test]
fn online_metrics_equal_the_trace_metrics() {
    let file =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/paper/eq43-case1.toml");
    let sc = Scenario::load(&file).unwrap();
    for kind in ControllerKind::ALL {
        let mut trace = Trace::with_capacity(sc.n, sc.simulation.steps + 1, &[]);
        let mut online = OnlineMetrics::new(sc.n, &sc.windows);
        let mut dec = Decimated::new(sc.n, 10, sc.simulation.steps + 1, &[]);
        run_recorded(&sc, kind, &mut (&mut trace, &mut online, &mut dec)).unwrap();
        let got = online.finish_with(Some(&trace));
        let want: Vec<_> = sc
            .windows
            .iter()
            .filter_map(|w| metrics(&trace, w))
            .collect();
        assert_eq!(got, want, "{kind:?}");
        let dec = dec.finish();
        // 4001 samples: 0, 10, ..., 4000 kept (401 of them).
        assert_eq!(dec.len(), 401);
        assert_eq!(dec.get(7).t.to_bits(), trace.get(70).t.to_bits());
    }
}

//! A fixed number of joint-RK4 simulations of the peer-benchmark scenario
//! (`bench/peers/peers.toml`: MRAC, 2 regions, 40 s, 4,001 samples) with the metrics computed
//! online and no trace kept, as a study runs them: for counting instructions with valgrind,
//! which a loaded machine does not disturb (CPU time: `benches/per_simulation.rs`).
//!
//! ```sh
//! cargo build --release -p pwlctl-sim --example joint_count
//! for n in 10 20; do
//!   valgrind --tool=cachegrind --cache-sim=no --cachegrind-out-file=/dev/null \
//!     target/release/examples/joint_count $n 2>&1 | grep 'I *refs'
//! done
//! ```
//!
//! The instructions of one simulation are the difference of the two counts over 10 (divide by
//! 4,001 for one sample: one RK4 step with its sample). It prints the MSEs of the last run
//! (`[0.0010560378592199974, 0.004544843250393604]`), which a change that keeps the bits keeps.
#![allow(clippy::panic)]

use std::hint::black_box;
use std::path::PathBuf;

use pwlctl_sim::metrics::OnlineMetrics;
use pwlctl_sim::runner::run_recorded;
use pwlctl_sim::scenario::{ControllerKind, Scenario};

fn main() {
    let runs: usize = match std::env::args().nth(1).map(|a| a.parse()) {
        None => 1,
        Some(Ok(n)) => n,
        Some(Err(e)) => panic!("the number of runs: {e}"),
    };
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../bench/peers/peers.toml");
    let sc = match Scenario::load(&path) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let mut last = Vec::new();
    for _ in 0..runs {
        let mut m = OnlineMetrics::new(sc.n, &sc.windows);
        if let Err(e) = run_recorded(black_box(&sc), ControllerKind::Mrac, &mut m) {
            panic!("{e}");
        }
        last = m.finish_with(None);
    }
    for m in &last {
        println!("{:?}", m.mse);
    }
}

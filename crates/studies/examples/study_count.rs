//! The robustness study of the peer-benchmark scenario (`bench/peers/peers.toml`, variants
//! `mrac` and `mrac:R=1.0`, spread 0.2, seed 1, one thread) as `pwlctl robustness` runs it, for
//! counting instructions with valgrind without the CLI's start-up and figures:
//!
//! ```sh
//! cargo build --release -p pwlctl-studies --example study_count
//! for n in 20 40; do
//!   valgrind --tool=cachegrind --cache-sim=no --cachegrind-out-file=/dev/null \
//!     target/release/examples/study_count $n 2>&1 | grep 'I *refs'
//! done
//! ```
//!
//! The instructions of one simulation, as a study pays them (the run, its recorders, the
//! per-run scenario and row), are the difference of the two counts over 40 (20 plants times 2
//! variants). It prints a digest of every row's status, hand-overs and metrics (their bits), which
//! a change that keeps the results keeps.
#![allow(clippy::panic)]

use std::path::PathBuf;

use pwlctl_sim::scenario::Scenario;
use pwlctl_studies::robustness::preset;

fn main() {
    let plants: usize = match std::env::args().nth(1).map(|a| a.parse()) {
        None => 10,
        Some(Ok(n)) => n,
        Some(Err(e)) => panic!("the number of plants: {e}"),
    };
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../bench/peers/peers.toml");
    let sc = match Scenario::load(&path) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let variants = ["mrac".to_string(), "mrac:R=1.0".to_string()];
    let st = match preset(&sc, &path, "", &variants, plants, 0.2, 1) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let indices: Vec<usize> = (0..st.runs()).collect();
    let rows = match st.run_many(&indices, Some(1), &|| {}) {
        Ok(r) => r,
        Err(e) => panic!("{e}"),
    };
    // FNV-1a over the rows' outputs: status, hand-overs and the bits of every metric.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for r in &rows {
        eat(r.status.as_bytes());
        for (t, reg) in &r.handovers {
            eat(&t.to_bits().to_le_bytes());
            eat(&reg.to_le_bytes());
        }
        for m in &r.metrics {
            eat(&m.map_or(u64::MAX, f64::to_bits).to_le_bytes());
        }
    }
    let completed = rows.iter().filter(|r| r.completed()).count();
    println!(
        "{} runs, {completed} completed, {} metrics a row, digest {h:016x}",
        rows.len(),
        rows.first().map_or(0, |r| r.metrics.len())
    );
}

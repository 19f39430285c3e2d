//! The cost of writing `trace.csv`: the peer-benchmark scenario's joint RK4 run
//! (`examples/peers/peers-located.toml`, MRAC, 40 s, 4,001 samples) recorded once into a
//! `Trace`, then written with `Trace::write_csv` (the default columns: 20 fields a row for
//! `n = 2`) to `std::io::sink()`, in CPU time of the benchmark thread
//! (`/proc/thread-self/schedstat`, so that the load of other processes does not inflate it; wall
//! time where that file is missing).
//!
//! Run: `cargo bench -p pwlctl-sim --bench trace_csv -- --quick` (per trace of 4,001 rows; divide
//! by 4,001 for a row).
#![allow(clippy::panic)]

use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use pwlctl_sim::runner::run;
use pwlctl_sim::scenario::{ControllerKind, Scenario, SolverSettings};

fn load(rel: &str) -> Scenario {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples")
        .join(rel);
    match Scenario::load(&p) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    }
}

/// CPU time of this thread (ns), from the first field of `/proc/thread-self/schedstat`.
fn cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// `iters` runs of `f`, timed in CPU time where available.
fn cpu_time(iters: u64, mut f: impl FnMut()) -> Duration {
    let (c0, w0) = (cpu_ns(), Instant::now());
    for _ in 0..iters {
        f();
    }
    match (c0, cpu_ns()) {
        (Some(a), Some(b)) => Duration::from_nanos(b.saturating_sub(a)),
        _ => w0.elapsed(),
    }
}

fn trace_csv(c: &mut Criterion) {
    let mut sc = load("peers/peers-located.toml");
    sc.simulation.solver = SolverSettings::JointRk4;
    let Ok(r) = run(&sc, ControllerKind::Mrac) else {
        panic!("run")
    };
    let mut g = c.benchmark_group("trace_csv_cpu");
    g.bench_function("write_4001_rows", |b| {
        b.iter_custom(|n| {
            cpu_time(n, || {
                if black_box(&r.trace).write_csv(std::io::sink(), &[]).is_err() {
                    panic!("write")
                }
            })
        })
    });
    g.finish();
}

criterion_group!(benches, trace_csv);
criterion_main!(benches);

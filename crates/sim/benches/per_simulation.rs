//! The cost of one simulation of the peer-benchmark scenario (`examples/peers/peers-located.toml`,
//! a copy of the peers branch's `bench/peers/peers.toml`; MRAC, 40 s, 4001 samples) as a study
//! pays it, in CPU time of the benchmark thread (`/proc/thread-self/schedstat`, so that the load
//! of other processes on the machine does not inflate it; wall time where that file is missing):
//!
//! * `joint_rk4_trace`: the joint RK4 run recording a full `Trace`, then the whole-run metrics;
//! * `joint_rk4_online`: the same run with the metrics computed as it goes (`OnlineMetrics`, no
//!   trace kept), what a study needing only the metrics can do;
//! * `adaptive_sampled_1e-6`: the adaptive solver, reference model and `P_i` switched at samples;
//! * `adaptive_located_1e-6` / `_1e-7` / `_1e-10` (atol = rtol / 1000): every region change
//!   located, steps spanning samples (`_1e-7` is at least as accurate as SciPy RK45 at 1e-6).
//!
//! Run: `cargo bench -p pwlctl-sim --bench per_simulation -- --quick` (criterion's report is in
//! CPU seconds per run).
#![allow(clippy::panic)]

use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use pwlctl_sim::metrics::{OnlineMetrics, metrics};
use pwlctl_sim::runner::{run, run_recorded};
use pwlctl_sim::scenario::{ControllerKind, Scenario, SolverSettings};
use pwlctl_sim::solver::{DEFAULT_MAX_STEPS, Switching};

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

fn with_solver(sc: &Scenario, solver: SolverSettings) -> Scenario {
    let mut s = sc.clone();
    s.simulation.solver = solver;
    s
}

fn per_simulation(c: &mut Criterion) {
    let base = load("peers/peers-located.toml");
    let joint = with_solver(&base, SolverSettings::JointRk4);
    let adaptive = |rtol: f64, switching| {
        with_solver(
            &base,
            SolverSettings::Adaptive {
                rtol,
                atol: rtol * 1e-3,
                switching,
                max_steps: DEFAULT_MAX_STEPS,
            },
        )
    };
    let kind = ControllerKind::Mrac;
    let mut g = c.benchmark_group("per_simulation_cpu");
    g.bench_function("joint_rk4_trace", |b| {
        b.iter_custom(|n| {
            cpu_time(n, || {
                let Ok(r) = run(black_box(&joint), kind) else {
                    panic!("run")
                };
                black_box(metrics(&r.trace, &joint.windows[0]));
            })
        })
    });
    g.bench_function("joint_rk4_online", |b| {
        b.iter_custom(|n| {
            cpu_time(n, || {
                let mut m = OnlineMetrics::new(joint.n, &joint.windows);
                if run_recorded(black_box(&joint), kind, &mut m).is_err() {
                    panic!("run")
                }
                black_box(m.finish_with(None));
            })
        })
    });
    for (name, sc) in [
        ("adaptive_sampled_1e-6", adaptive(1e-6, Switching::Sampled)),
        ("adaptive_located_1e-6", adaptive(1e-6, Switching::Located)),
        ("adaptive_located_1e-7", adaptive(1e-7, Switching::Located)),
        (
            "adaptive_located_1e-10",
            adaptive(1e-10, Switching::Located),
        ),
    ] {
        g.bench_function(name, |b| {
            b.iter_custom(|n| {
                cpu_time(n, || {
                    let mut m = OnlineMetrics::new(sc.n, &sc.windows);
                    if run_recorded(black_box(&sc), kind, &mut m).is_err() {
                        panic!("run")
                    }
                    black_box(m.finish_with(None));
                })
            })
        });
    }
    g.finish();
}

criterion_group!(benches, per_simulation);
criterion_main!(benches);

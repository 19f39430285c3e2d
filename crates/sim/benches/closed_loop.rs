//! Closed-loop simulation throughput: whole runs of the paper's presets and of the three-region
//! example, through the same runner the CLI uses.
#![allow(clippy::panic)]

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use pwlctl_sim::runner::run;
use pwlctl_sim::scenario::{ControllerKind, Scenario};

fn load(rel: &str) -> Scenario {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples")
        .join(rel);
    match Scenario::load(&p) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    }
}

fn closed_loop(c: &mut Criterion) {
    let case1 = load("paper/eq43-case1.toml");
    let mut g = c.benchmark_group("closed_loop");
    for kind in [
        ControllerKind::Pid,
        ControllerKind::Mrac,
        ControllerKind::Switch,
    ] {
        g.bench_function(format!("eq43_case1_{}_4001_samples", kind.as_str()), |b| {
            b.iter(|| black_box(run(black_box(&case1), kind)))
        });
    }
    let ident = load("switching/eq45-case1-identifier.toml");
    g.bench_function("eq45_case1_identifier_switch_4001_samples", |b| {
        b.iter(|| black_box(run(black_box(&ident), ControllerKind::Switch)))
    });
    let three = load("three-region.toml");
    g.bench_function("three_region_adaptive_solver_3001_samples", |b| {
        b.iter(|| black_box(run(black_box(&three), ControllerKind::Switch)))
    });
    g.finish();
}

criterion_group!(benches, closed_loop);
criterion_main!(benches);

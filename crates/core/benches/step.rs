//! The cost of one controller sample: `Sampled::step` (RK4 and Euler) of the presets' PID, MRAC
//! and switch for `n = 2` states and two regions (`<f64, 2, 2, 1>` and `<f32, 2, 2, 1>`), on
//! seeded inputs.
//!
//! Run with `cargo bench -p pwlctl-core --bench step`. Each iteration is one sample with the
//! next of 4096 pre-drawn inputs (`r = +-1`, `x1` in [-0.3, 0.5] across the region boundary
//! at 0.1, `x2` in [-3, 3]); the controller is reset every 4096 samples (41 s at dt = 0.01 s,
//! the length of the paper's Case 1) so its state stays in the range a real run sees.
// Benchmark set-up code, like test code, unwraps configurations known to be valid.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use common::{XorShift, c, mrac_spec, pid_spec, ref_model};
use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::SVector;
use pwlctl_core::block::Block;
use pwlctl_core::prelude::*;

/// Number of pre-drawn inputs (a power of two) and reset period.
const INPUTS: usize = 4096;
/// Seed of the input sequence.
const SEED: u64 = 0x5eed_2017_0043;

fn inputs<T: Real>() -> Vec<(T, SVector<T, 2>)> {
    let mut rng = XorShift(SEED);
    (0..INPUTS)
        .map(|_| {
            let r = if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 };
            let x1 = rng.uniform(-0.3, 0.5);
            let x2 = rng.uniform(-3.0, 3.0);
            (c(r), SVector::<T, 2>::new(c(x1), c(x2)))
        })
        .collect()
}

fn bench_block<T: Real, B: Block<T, 2> + Clone>(
    g: &mut BenchmarkGroup<'_, WallTime>,
    name: &str,
    block: &B,
    inputs: &[(T, SVector<T, 2>)],
) {
    for (label, method) in [("rk4", Method::Rk4), ("euler", Method::Euler)] {
        g.bench_function(BenchmarkId::new(name, label), |b| {
            let mut ctl = Sampled::new(block.clone(), method);
            let dt = c::<T>(0.01);
            let mut k = 0usize;
            b.iter(|| {
                let (r, x) = &inputs[k];
                k = (k + 1) % INPUTS;
                if k == 0 {
                    ctl.reset();
                }
                black_box(ctl.step(black_box(*r), black_box(x), dt))
            });
        });
    }
}

fn bench_scalar<T: Real>(cr: &mut Criterion, scalar: &str) {
    let inputs = inputs::<T>();
    let mut g = cr.benchmark_group(format!("step/{scalar}"));
    let pid = Pid::try_new(ref_model::<T>(), pid_spec()).unwrap();
    let mrac = Mrac::try_new(ref_model::<T>(), mrac_spec()).unwrap();
    let switch = Switch::try_new(
        ref_model::<T>(),
        pid_spec(),
        mrac_spec(),
        SwitchSpec::paper(),
    )
    .unwrap();
    bench_block(&mut g, "pid", &pid, &inputs);
    bench_block(&mut g, "mrac", &mrac, &inputs);
    bench_block(&mut g, "switch", &switch, &inputs);
    g.finish();
}

fn steps(cr: &mut Criterion) {
    bench_scalar::<f64>(cr, "f64");
    bench_scalar::<f32>(cr, "f32");
}

criterion_group!(benches, steps);
criterion_main!(benches);

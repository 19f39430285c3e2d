//! The cost the chattering detector adds to every sample of a run, over the 4001 samples of a
//! preset run, for a run without region changes (`steady`) and for a sliding one (a change at
//! every sample): `ChatterDetector::feed` of the three regions alone (what a run without
//! `regions.hysteresis` or `[faults]` does), and with the plant's region classified from the
//! scenario's partition (`chatter::classify`, with a band or faults).
//! `cargo bench -p pwlctl-sim --bench chatter`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use pwlctl_sim::chatter::{ChatterDetector, ChatterSettings, classify};

fn chatter(c: &mut Criterion) {
    // The paper's split x1 <= 0.1 | x1 >= 0.1 on two states.
    let regions = vec![vec![(vec![1.0, 0.0], 0.1)], vec![(vec![-1.0, 0.0], -0.1)]];
    let mut g = c.benchmark_group("chatter");
    for (name, amplitude) in [("steady", 0.0), ("sliding", 0.05)] {
        // x1 = 0.05 throughout, or alternating 0.05 / 0.15 (a region change at every sample).
        let xs: Vec<[f64; 2]> = (0..4001)
            .map(|k| [0.05 + amplitude * f64::from(k % 2) * 2.0, 0.0])
            .collect();
        let rs: Vec<usize> = xs.iter().map(|x| usize::from(x[0] > 0.1)).collect();
        g.bench_function(format!("feed_{name}_4001_samples"), |b| {
            b.iter(|| {
                let mut d = ChatterDetector::new(ChatterSettings::default(), true);
                for (k, (x, &r)) in xs.iter().zip(&rs).enumerate() {
                    d.feed(k as f64 * 0.01, Some(r), black_box(r), 0, x);
                }
                black_box(d.finish())
            });
        });
        g.bench_function(format!("classify_feed_{name}_4001_samples"), |b| {
            b.iter(|| {
                let mut d = ChatterDetector::new(ChatterSettings::default(), true);
                for (k, (x, &r)) in xs.iter().zip(&rs).enumerate() {
                    let p = classify(&regions, black_box(x));
                    d.feed(k as f64 * 0.01, p, r, 0, x);
                }
                black_box(d.finish())
            });
        });
    }
    g.finish();
}

criterion_group!(benches, chatter);
criterion_main!(benches);

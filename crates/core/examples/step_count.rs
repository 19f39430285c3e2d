//! A fixed number of `Sampled::step` calls (RK4, `f64`, `n = 2`, two regions) of one of the
//! presets' controllers on the step benchmark's seeded inputs, for counting instructions with
//! valgrind, which a loaded machine does not disturb (wall-clock benchmarks: `benches/step.rs`).
//!
//! ```sh
//! cargo build --release -p pwlctl-core --example step_count
//! for n in 10000 20000; do
//!   valgrind --tool=cachegrind --cache-sim=no --cachegrind-out-file=/dev/null \
//!     target/release/examples/step_count switch $n 2>&1 | grep 'I *refs'
//! done
//! ```
//!
//! The instructions of one step are the difference of the two counts over 10,000. A third
//! argument `euler` steps by forward Euler instead of RK4 (the difference of the two is what
//! three more derivative evaluations and the RK4 sums cost).
// Like the benchmark, this set-up code unwraps configurations known to be valid.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use common::{XorShift, mrac_spec, pid_spec, ref_model};
use nalgebra::SVector;
use pwlctl_core::block::Block;
use pwlctl_core::prelude::*;

/// Number of pre-drawn inputs and reset period (as in the step benchmark).
const INPUTS: usize = 4096;
/// Seed of the input sequence (as in the step benchmark).
const SEED: u64 = 0x5eed_2017_0043;

fn run<B: Block<f64, 2>>(block: B, steps: usize, method: Method) -> f64 {
    let mut rng = XorShift(SEED);
    let inputs: Vec<(f64, SVector<f64, 2>)> = (0..INPUTS)
        .map(|_| {
            let r = if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 };
            let x1 = rng.uniform(-0.3, 0.5);
            let x2 = rng.uniform(-3.0, 3.0);
            (r, SVector::<f64, 2>::new(x1, x2))
        })
        .collect();
    let mut ctl = Sampled::new(block, method);
    let mut sum = 0.0;
    for k in 0..steps {
        let (r, x) = &inputs[k % INPUTS];
        if k % INPUTS == 0 {
            ctl.reset();
        }
        if let Ok(out) = ctl.step(black_box(*r), black_box(x), 0.01) {
            sum += out.u;
        }
    }
    sum
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map_or("switch", String::as_str);
    let steps: usize = args.get(2).map_or(10_000, |s| s.parse().unwrap());
    let method = match args.get(3).map(String::as_str) {
        None | Some("rk4") => Method::Rk4,
        Some("euler") => Method::Euler,
        Some(other) => panic!("unknown method {other} (rk4, euler)"),
    };
    let sum = match which {
        "pid" => run(
            Pid::try_new(ref_model::<f64>(), pid_spec()).unwrap(),
            steps,
            method,
        ),
        "mrac" => run(
            Mrac::try_new(ref_model::<f64>(), mrac_spec()).unwrap(),
            steps,
            method,
        ),
        "switch" => run(
            Switch::try_new(
                ref_model::<f64>(),
                pid_spec(),
                mrac_spec(),
                SwitchSpec::paper(),
            )
            .unwrap(),
            steps,
            method,
        ),
        other => panic!("unknown controller {other} (pid, mrac, switch)"),
    };
    println!("{which} {steps} steps ({method:?}), sum of u {sum:e}");
}

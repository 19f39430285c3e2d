//! Runs the open-loop experiments of §6.1 and prints what the specification quotes.
//!
//! `cargo run --release -p pwlctl-actuator --example open_loop [out_dir]`
//! With `out_dir`, each run's 1 ms trace is written there as CSV.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::io::Write;
use std::time::Instant;

use pwlctl_actuator::experiment::StepExperiment;
use pwlctl_actuator::linear::{equilibrium, u_trim};
use pwlctl_actuator::{Model, Parameters, SolverOptions};

fn main() {
    let out = std::env::args().nth(1);
    let m = Model::new(Parameters::default()).unwrap();
    let ut0 = u_trim(&m).unwrap();
    let ut25 = equilibrium(&m, m.position_of(0.25)).unwrap().u0;
    let runs = [
        ("small_r1_up", 0.0, ut0 + 0.2),
        ("small_r1_down", 0.0, ut0 - 0.2),
        ("small_r2_up", 0.25, ut25 + 0.2),
        ("small_r2_down", 0.25, ut25 - 0.2),
        ("large_to_trim025", 0.0, ut25),
        ("failsafe", 0.0, 0.0),
        ("full_open", 0.0, 10.0),
    ];
    for (name, x1, u) in runs {
        let start = Instant::now();
        let run = StepExperiment::spec(x1, u)
            .run(&m, SolverOptions::default())
            .unwrap();
        let el = start.elapsed();
        let s = &run.samples;
        let last = s.last().unwrap();
        let first = &s[0];
        let pmax = s.iter().map(|k| k.p).fold(f64::MIN, f64::max);
        let pmin = s.iter().map(|k| k.p).fold(f64::MAX, f64::min);
        let xvmax = s.iter().map(|k| k.xv.abs()).fold(0.0, f64::max);
        let vmax = s.iter().map(|k| k.v).fold(f64::MIN, f64::max);
        let vmin = s.iter().map(|k| k.v).fold(f64::MAX, f64::min);
        println!(
            "{name}: status {:?}, {} steps ({} rejected, {} RHS), {:.2?}; y {:.4} -> {:.4} mm, p {:.4} -> {:.4} MPa [{:.3}, {:.3}], |xv|max {:.4}, v [{:.4}, {:.4}] m/s, p_ref-p end {:.1} kPa",
            run.status,
            run.stats.accepted,
            run.stats.rejected,
            run.stats.rhs_evals,
            el,
            first.y * 1e3,
            last.y * 1e3,
            first.p * 1e-6,
            last.p * 1e-6,
            pmin * 1e-6,
            pmax * 1e-6,
            xvmax,
            vmin,
            vmax,
            (m.forces(
                &pwlctl_actuator::State::new(last.y, last.v, last.p, last.xv),
                u,
                m.initial_mode(last.y)
            )
            .p_ref
                - last.p)
                * 1e-3
        );
        for e in &run.events {
            println!(
                "   event {:?} at t = {:.6} s -> {:?}",
                e.kind, e.t, e.mode.contact
            );
        }
        if let Some(dir) = &out {
            std::fs::create_dir_all(dir).unwrap();
            let mut f = std::fs::File::create(format!("{dir}/{name}.csv")).unwrap();
            writeln!(f, "t,x1,x2,y,v,p,xv,contact,u").unwrap();
            for k in s {
                writeln!(
                    f,
                    "{},{},{},{},{},{},{},{},{}",
                    k.t, k.x1, k.x2, k.y, k.v, k.p, k.xv, k.contact, k.u
                )
                .unwrap();
            }
        }
    }
}

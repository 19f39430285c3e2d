//! Shared helpers for the integration tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use pwlctl_actuator::experiment::{Run, StepExperiment};
use pwlctl_actuator::linear::{equilibrium, u_trim};
use pwlctl_actuator::{Model, Parameters, SolverOptions};

/// A row of a reference trace (`t,u_volts,y,v,p,xv,contact_mode,x1,x2`).
#[derive(Debug, Clone, Copy)]
pub struct RefRow {
    pub t: f64,
    pub u: f64,
    pub y: f64,
    pub v: f64,
    pub p: f64,
    pub xv: f64,
    pub contact: i8,
}

pub fn read_reference(name: &str) -> Vec<RefRow> {
    let path = format!(
        "{}/tests/data/reference/{name}.csv",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,u_volts,y,v,p,xv,contact_mode,x1,x2"
    );
    lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            RefRow {
                t: f[0],
                u: f[1],
                y: f[2],
                v: f[3],
                p: f[4],
                xv: f[5],
                contact: f[6] as i8,
            }
        })
        .collect()
}

pub fn model() -> Model {
    Model::new(Parameters::default()).unwrap()
}

pub fn trim(m: &Model, x1: f64) -> f64 {
    equilibrium(m, m.position_of(x1)).unwrap().u0
}

/// The §6.1 runs by the reference's names: (name, x1 start, u after).
pub fn spec_runs(m: &Model) -> Vec<(&'static str, f64, f64)> {
    let u0 = u_trim(m).unwrap();
    let u25 = trim(m, 0.25);
    vec![
        ("openloop-r1-small", 0.0, u0 + 0.2),
        ("openloop-r1-small-neg", 0.0, u0 - 0.2),
        ("openloop-r2-small", 0.25, u25 + 0.2),
        ("openloop-r2-small-neg", 0.25, u25 - 0.2),
        ("openloop-cross-boundary", 0.0, u25),
        ("openloop-failsafe-close", 0.0, 0.0),
        ("openloop-full-open", 0.0, 10.0),
    ]
}

pub fn run(m: &Model, x1: f64, u: f64) -> Run {
    StepExperiment::spec(x1, u)
        .run(m, SolverOptions::default())
        .unwrap()
}

//! Replays the committed fuzz corpus (`fuzz/corpus/scenario/*`, `fuzz/corpus/step/*`, see
//! `fuzz/README.md`) as ordinary tests, without libFuzzer.
//!
//! The two properties are copies of `scenario_property` and `step_property` (with the byte
//! format of `StepInput`) in `fuzz/src/lib.rs`: this test cannot depend on the fuzz crate, which
//! links libFuzzer, nor on the `arbitrary` crate, which pwlctl-sim does not use. The byte format
//! is plain (`Unstructured::bytes` only), so both decode a file alike. Keep the copies in step.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use nalgebra::{Matrix2, RowVector2, Vector2};
use pwlctl_core::Real;
use pwlctl_core::prelude::*;
use pwlctl_core::switch::Criterion;
use pwlctl_sim::runner;
use pwlctl_sim::scenario::file::{ReferenceKind, parse_file};
use pwlctl_sim::scenario::{ControllerKind, Scenario, SolverSettings};

// ---- copy of fuzz/src/lib.rs: scenario_property -----------------------------------------------

const MAX_STEPS: usize = 2000;
const MAX_WORK: usize = 200_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ScenarioOutcome {
    NotUtf8,
    Rejected,
    SkippedCsv,
    SkippedWork,
    Ran(usize),
}

fn scenario_property(data: &[u8]) -> ScenarioOutcome {
    let Ok(text) = std::str::from_utf8(data) else {
        return ScenarioOutcome::NotUtf8;
    };
    if let Ok(raw) = parse_file(text, "<fuzz>")
        && raw.reference.kind == ReferenceKind::Csv
    {
        return ScenarioOutcome::SkippedCsv;
    }
    let Ok(mut sc) = Scenario::from_text(text, "<fuzz>", None) else {
        return ScenarioOutcome::Rejected;
    };
    let substeps = match sc.simulation.solver {
        SolverSettings::Sampled { substeps, .. } => substeps,
        SolverSettings::JointRk4 | SolverSettings::Adaptive { .. } => 1,
    };
    if substeps > MAX_WORK {
        return ScenarioOutcome::SkippedWork;
    }
    sc.simulation.steps = sc.simulation.steps.min(MAX_STEPS).min(MAX_WORK / substeps);
    let mut runs = 0;
    for kind in [
        ControllerKind::Pid,
        ControllerKind::Mrac,
        ControllerKind::Switch,
    ] {
        if sc.has(kind) {
            let _ = runner::run(&sc, kind);
            runs += 1;
        }
    }
    ScenarioOutcome::Ran(runs)
}

// ---- copy of fuzz/src/lib.rs: StepInput and step_property -------------------------------------

const MAX_SAMPLES: usize = 256;
const VALUE_BYTES: usize = 9;
const SAMPLE_BYTES: usize = 4 * VALUE_BYTES;
const SPECIALS: [f64; 24] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.1,
    0.01,
    1e-3,
    10.0,
    1e6,
    1e38,
    -1e38,
    3.4028235e38,
    1e300,
    f64::MAX,
    1.1754944e-38,
    1e-45,
    f64::MIN_POSITIVE,
    5e-324,
    1e-300,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    0.1 + 1e-12,
    0.1 - 1e-12,
];

#[derive(Debug, Clone, Copy)]
struct Value {
    tag: u8,
    payload: u64,
}

impl Value {
    fn f64(self) -> f64 {
        match self.tag % 4 {
            0 => f64::from_bits(self.payload),
            1 => SPECIALS[(self.payload % SPECIALS.len() as u64) as usize],
            _ => f64::from(self.payload as u32 as i32) * 1e-4,
        }
    }

    fn f32(self) -> f32 {
        match self.tag % 4 {
            0 => f32::from_bits(self.payload as u32),
            _ => self.f64() as f32,
        }
    }
}

/// `(rk4, samples)`; `None` for an empty file (the fuzz target rejects it too).
fn decode(data: &[u8]) -> Option<(bool, Vec<[Value; 4]>)> {
    let (&head, rest) = data.split_first()?;
    let samples = rest
        .chunks_exact(SAMPLE_BYTES)
        .take(MAX_SAMPLES)
        .map(|b| {
            std::array::from_fn(|k| {
                let v = &b[k * VALUE_BYTES..(k + 1) * VALUE_BYTES];
                Value {
                    tag: v[0],
                    payload: u64::from_le_bytes(v[1..].try_into().unwrap()),
                }
            })
        })
        .collect();
    Some((head % 2 == 1, samples))
}

struct Presets<T: Real> {
    pid: Pid<T, 2, 2, 1>,
    mrac: Mrac<T, 2, 2, 1>,
    switch_eq43: Switch<T, 2, 2, 1>,
    switch_eq45: Switch<T, 2, 2, 1>,
}

fn k<T: Real>(v: f64) -> T {
    nalgebra::convert::<f64, T>(v)
}

fn presets<T: Real>() -> Presets<T> {
    let part = Partition::threshold(0, k(0.1)).unwrap();
    let am = [
        Matrix2::new(k(0.0), k(1.0), k(-10.0), k(-5.0)),
        Matrix2::new(k(0.0), k(1.0), k(-5.0), k(-5.0)),
    ];
    let bm = [Vector2::new(k(0.0), k(2.0)); 2];
    let rm = ReferenceModel::try_new(part, am, bm, RefRegionSource::ReferenceState).unwrap();
    let pid = PidSpec::new([
        PidGains::pi(
            RowVector2::new(k(20.0), k(1.0)),
            RowVector2::new(k(10.0), k(1.0)),
        ),
        PidGains::pi(
            RowVector2::new(k(15.0), k(3.0)),
            RowVector2::new(k(2.0), k(2.0)),
        ),
    ]);
    let p = [
        Matrix2::new(k(3.0), k(1.0), k(1.0), k(1.0)),
        Matrix2::new(k(3.0), k(1.0), k(1.0), k(2.0)),
    ];
    let mrac = MracSpec::new(p).with_bounds(k(-1000.0), k(1000.0));
    let mut eq45 = SwitchSpec::paper();
    eq45.criterion = Criterion::Paper {
        eps: k(0.01),
        pinv_zero: false,
        singular_guard: k(1e-12),
    };
    Presets {
        pid: Pid::try_new(rm, pid).unwrap(),
        mrac: Mrac::try_new(rm, mrac).unwrap(),
        switch_eq43: Switch::try_new(rm, pid, mrac, SwitchSpec::paper()).unwrap(),
        switch_eq45: Switch::try_new(rm, pid, mrac, eq45).unwrap(),
    }
}

fn drive<T: Real, B: Block<T, 2>>(
    block: B,
    method: Method,
    samples: &[[T; 4]],
) -> Option<(usize, [T; 4], T)> {
    let mut ctl = Sampled::new(block, method);
    for (i, s) in samples.iter().enumerate() {
        if let Ok(out) = ctl.step(s[0], &Vector2::new(s[1], s[2]), s[3])
            && !out.u.is_finite()
        {
            return Some((i, *s, out.u));
        }
    }
    None
}

fn check<T: Real>(name: &str, method: Method, samples: &[[T; 4]]) -> Result<(), String> {
    let c = presets::<T>();
    let runs = [
        ("pid", drive(c.pid, method, samples)),
        ("mrac", drive(c.mrac, method, samples)),
        ("switch eq43", drive(c.switch_eq43, method, samples)),
        ("switch eq45", drive(c.switch_eq45, method, samples)),
    ];
    for (ctl, found) in runs {
        if let Some((i, s, u)) = found {
            return Err(format!(
                "{ctl} ({name}, {method:?}): sample {i} (r, x1, x2, dt) = {s:?} gave Ok with u = {u:?}"
            ));
        }
    }
    Ok(())
}

fn step_property(rk4: bool, samples: &[[Value; 4]]) -> Result<(), String> {
    let method = if rk4 { Method::Rk4 } else { Method::Euler };
    let s64: Vec<[f64; 4]> = samples.iter().map(|s| s.map(Value::f64)).collect();
    let s32: Vec<[f32; 4]> = samples.iter().map(|s| s.map(Value::f32)).collect();
    check("f64", method, &s64)?;
    check("f32", method, &s32)
}

// ---- the replays -------------------------------------------------------------------------------

fn fuzz_dir(sub: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz")
        .join(sub)
}

/// The files of a corpus folder, sorted (an empty list if the folder is missing).
fn files(sub: &str) -> Vec<(String, Vec<u8>)> {
    let Ok(dir) = std::fs::read_dir(fuzz_dir(sub)) else {
        return Vec::new();
    };
    let mut out: Vec<(String, Vec<u8>)> = dir
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect();
    out.sort();
    out
}

#[test]
fn scenario_corpus_loads_or_refuses_without_panic() {
    let corpus = files("corpus/scenario");
    assert!(
        corpus.len() >= 10,
        "fuzz/corpus/scenario has {} files",
        corpus.len()
    );
    let mut ran = 0;
    for (name, data) in &corpus {
        // A panic fails the test; catching it names the file.
        let outcome = std::panic::catch_unwind(|| scenario_property(data))
            .unwrap_or_else(|_| panic!("fuzz/corpus/scenario/{name} panicked"));
        if matches!(outcome, ScenarioOutcome::Ran(n) if n > 0) {
            ran += 1;
        }
    }
    // The corpus must reach the runner, not only the parser (the seeds are runnable presets).
    assert!(ran >= 5, "only {ran} corpus entries loaded and ran");
}

#[test]
fn step_corpus_gives_no_panic_and_no_non_finite_u() {
    let corpus = files("corpus/step");
    assert!(
        corpus.len() >= 10,
        "fuzz/corpus/step has {} files",
        corpus.len()
    );
    for (name, data) in &corpus {
        let Some((rk4, samples)) = decode(data) else {
            continue;
        };
        if let Err(e) = step_property(rk4, &samples) {
            panic!("fuzz/corpus/step/{name}: {e}");
        }
    }
}

/// issue 14: the core returns `Ok` with an infinite or NaN `u` when finite inputs are large
/// enough that the control law overflows (e.g. `x2 = -1.7e38` in `f32`, `r = f64::MAX` in
/// MRAC), or when a huge `dt` drives the controller state to infinity. The minimised inputs the
/// fuzzer found are in `fuzz/known-failures/step/`; un-ignore once the core refuses such
/// samples (or saturates) instead of returning a non-finite `u`. Fixed: the core refuses such
/// samples with `StepError::NonFiniteOutput` and refuses non-finite updates.
#[test]
fn issue14_known_step_failures() {
    let known = files("known-failures/step");
    assert!(!known.is_empty());
    let failing: Vec<String> = known
        .iter()
        .filter_map(|(name, data)| {
            let (rk4, samples) = decode(data)?;
            step_property(rk4, &samples)
                .err()
                .map(|e| format!("{name}: {e}"))
        })
        .collect();
    assert!(failing.is_empty(), "{}", failing.join("\n"));
}

/// issue 14, by hand: the presets' PID in `f64` at rest (`x_m = 0`, `z = 0`) in region 1
/// (`x1 <= 0.1`) with `x = (-1e308, 0)`: `u = kp (x_m - x) = 20 * 1e308 = +inf` (overflow past
/// `f64::MAX = 1.8e308`), all inputs finite and `dt = 0.01` valid. The step must not be `Ok`
/// with that `u`.
#[test]
fn issue14_pid_overflow_by_hand() {
    let mut ctl = Sampled::new(presets::<f64>().pid, Method::Rk4);
    if let Ok(out) = ctl.step(0.0, &Vector2::new(-1e308, 0.0), 0.01) {
        assert!(out.u.is_finite(), "Ok with u = {}", out.u);
    }
}

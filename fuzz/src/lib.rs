//! The properties the fuzz targets check, as plain functions (the targets in `fuzz_targets/` are
//! one line each around them).
//!
//! * [`scenario_property`]: arbitrary bytes as a scenario file are either refused with an error
//!   value or load and run (each controller the file has, horizon capped) without a panic and
//!   within bounded work.
//! * [`step_property`]: a [`StepInput`] (a sequence of `(r, x1, x2, dt)`) fed to
//!   `Sampled::step` of the presets' PID, MRAC and switch controllers, in `f32` and `f64`,
//!   never panics and never returns `Ok` with a non-finite `u`.
//!
//! `crates/sim/tests/fuzz_corpus.rs` replays the committed corpus through copies of these
//! functions (it cannot depend on this crate, which links libFuzzer); keep the two in step.

use arbitrary::{Arbitrary, Unstructured};
use nalgebra::{Matrix2, RowVector2, Vector2};
use pwlctl_core::Real;
use pwlctl_core::prelude::*;
use pwlctl_core::switch::Criterion;
use pwlctl_sim::runner;
use pwlctl_sim::scenario::file::{ReferenceKind, parse_file};
use pwlctl_sim::scenario::{ControllerKind, Scenario, SolverSettings};

/// Samples run per controller at most (longer horizons are shortened).
pub const MAX_STEPS: usize = 2000;

/// Plant sub-steps per run at most (`steps * substeps` of the sampled solver).
pub const MAX_WORK: usize = 200_000;

/// What [`scenario_property`] did with an input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScenarioOutcome {
    /// Not UTF-8.
    NotUtf8,
    /// Refused by `Scenario::from_text` (an error value, as it should be).
    Rejected,
    /// A `csv` reference: not loaded, so that the fuzzer never reads files of its choosing.
    SkippedCsv,
    /// More than [`MAX_WORK`] plant sub-steps per sample: not run.
    SkippedWork,
    /// Loaded, and this many controllers ran.
    Ran(usize),
}

/// Loads `data` as a scenario and, if it loads, runs every controller kind it has with the
/// horizon capped at [`MAX_STEPS`] samples (and [`MAX_WORK`] plant sub-steps). A panic is the
/// failure; every error must be a value.
#[must_use]
pub fn scenario_property(data: &[u8]) -> ScenarioOutcome {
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
            // Err is a valid outcome (settings the controller refuses); only a panic fails.
            let _ = runner::run(&sc, kind);
            runs += 1;
        }
    }
    ScenarioOutcome::Ran(runs)
}

/// Most samples of a [`StepInput`].
pub const MAX_SAMPLES: usize = 256;

/// Bytes of one encoded value: a tag byte and 8 payload bytes (little-endian).
pub const VALUE_BYTES: usize = 9;

/// Bytes of one encoded sample `(r, x1, x2, dt)`.
pub const SAMPLE_BYTES: usize = 4 * VALUE_BYTES;

/// Values worth hitting on purpose (a random bit pattern rarely lands on them).
pub const SPECIALS: [f64; 24] = [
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
    3.4028235e38, // f32::MAX
    1e300,
    f64::MAX,
    1.1754944e-38, // f32::MIN_POSITIVE
    1e-45,         // an f32 subnormal
    f64::MIN_POSITIVE,
    5e-324, // the smallest f64 subnormal
    1e-300,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    0.1 + 1e-12, // just across the presets' threshold x1 = 0.1
    0.1 - 1e-12,
];

/// One encoded value: the tag selects raw bits, a special value, or a small decimal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Value {
    /// `tag % 4`: 0 raw bit pattern (the low 32 bits for `f32`), 1 [`SPECIALS`]`[payload %
    /// 24]`, 2 and 3 `(payload as i32) * 1e-4`.
    pub tag: u8,
    /// The payload.
    pub payload: u64,
}

impl Value {
    /// The value in `f64`.
    #[must_use]
    pub fn f64(self) -> f64 {
        match self.tag % 4 {
            0 => f64::from_bits(self.payload),
            1 => SPECIALS[(self.payload % SPECIALS.len() as u64) as usize],
            _ => f64::from(self.payload as u32 as i32) * 1e-4,
        }
    }

    /// The value in `f32` (raw bits use the low 32 bits of the payload).
    #[must_use]
    pub fn f32(self) -> f32 {
        match self.tag % 4 {
            0 => f32::from_bits(self.payload as u32),
            _ => self.f64() as f32,
        }
    }
}

/// The input of [`step_property`]: the discretisation and the samples.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StepInput {
    /// RK4 when true (header byte odd), forward Euler otherwise.
    pub rk4: bool,
    /// `(r, x1, x2, dt)` per sample.
    pub samples: Vec<[Value; 4]>,
}

impl StepInput {
    /// Reads a header byte and then whole samples of [`SAMPLE_BYTES`] bytes (at most
    /// [`MAX_SAMPLES`]; a short remainder is ignored).
    ///
    /// # Errors
    ///
    /// [`arbitrary::Error::NotEnoughData`] for an empty input.
    pub fn decode(u: &mut Unstructured<'_>) -> arbitrary::Result<Self> {
        let rk4 = u.bytes(1)?[0] % 2 == 1;
        let mut samples = Vec::new();
        while samples.len() < MAX_SAMPLES && u.len() >= SAMPLE_BYTES {
            let b = u.bytes(SAMPLE_BYTES)?;
            samples.push(std::array::from_fn(|k| {
                let v = &b[k * VALUE_BYTES..(k + 1) * VALUE_BYTES];
                let mut p = [0u8; 8];
                p.copy_from_slice(&v[1..]);
                Value {
                    tag: v[0],
                    payload: u64::from_le_bytes(p),
                }
            }));
        }
        Ok(Self { rk4, samples })
    }
}

impl<'a> Arbitrary<'a> for StepInput {
    fn arbitrary(u: &mut Unstructured<'a>) -> arbitrary::Result<Self> {
        Self::decode(u)
    }

    fn arbitrary_take_rest(mut u: Unstructured<'a>) -> arbitrary::Result<Self> {
        Self::decode(&mut u)
    }
}

/// The presets' controllers (`examples/paper/`, as `firmware/size-example/` builds them): the
/// reference models (47), PI gains (49), `P_m` (50), bounds `[-1000, 1000]`, criterion (16) with
/// `eps = 0.01` and `pinv_zero` on (`eq43`) or off (`eq45`).
struct Presets<T: Real> {
    pid: Pid<T, 2, 2, 1>,
    mrac: Mrac<T, 2, 2, 1>,
    switch_eq43: Switch<T, 2, 2, 1>,
    switch_eq45: Switch<T, 2, 2, 1>,
}

fn k<T: Real>(v: f64) -> T {
    nalgebra::convert::<f64, T>(v)
}

fn presets<T: Real>() -> Result<Presets<T>, ConfigError> {
    let part = Partition::threshold(0, k(0.1))?;
    let am = [
        Matrix2::new(k(0.0), k(1.0), k(-10.0), k(-5.0)),
        Matrix2::new(k(0.0), k(1.0), k(-5.0), k(-5.0)),
    ];
    let bm = [Vector2::new(k(0.0), k(2.0)); 2];
    let rm = ReferenceModel::try_new(part, am, bm, RefRegionSource::ReferenceState)?;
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
    Ok(Presets {
        pid: Pid::try_new(rm, pid)?,
        mrac: Mrac::try_new(rm, mrac)?,
        switch_eq43: Switch::try_new(rm, pid, mrac, SwitchSpec::paper())?,
        switch_eq45: Switch::try_new(rm, pid, mrac, eq45)?,
    })
}

/// Runs `samples` through `Sampled::step` of `block`; the first `Ok` with a non-finite `u`.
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
    let c = presets::<T>().map_err(|e| format!("{name}: presets refused: {e:?}"))?;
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

/// Feeds `input` to the presets' PID, MRAC and both switch controllers in `f64` and `f32`.
///
/// # Errors
///
/// A description of the first `Ok` output whose `u` is NaN or infinite.
pub fn step_property(input: &StepInput) -> Result<(), String> {
    let method = if input.rk4 {
        Method::Rk4
    } else {
        Method::Euler
    };
    let s64: Vec<[f64; 4]> = input.samples.iter().map(|s| s.map(Value::f64)).collect();
    let s32: Vec<[f32; 4]> = input.samples.iter().map(|s| s.map(Value::f32)).collect();
    check("f64", method, &s64)?;
    check("f32", method, &s32)
}

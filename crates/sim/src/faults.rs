//! Simulated sensor and actuator faults: a [`SampledPlant`] wrapper ([`Faulty`]) that corrupts
//! the measurement the controller sees and limits the command the plant gets, seeded so that a
//! run is reproducible.
//!
//! The measurement of a sample is built from the plant's true measurement in this order:
//!
//! 1. **delay**: the true measurement of `delay` samples ago (the first one repeated before
//!    that many samples exist);
//! 2. **bias**: `+ bias_j` per state;
//! 3. **noise**: `+ noise_j * n`, `n` standard normal (Box-Muller on a SplitMix64 stream);
//! 4. **quantisation**: rounded to the nearest multiple of `quantum_j` (`0`: none);
//! 5. **dropout**: with probability `dropout` the sample is lost and the controller sees the
//!    last delivered one again (hold the last sample; the true first sample is always
//!    delivered).
//!
//! The command is rate-limited before the plant applies it: `|u_k - u_{k-1}| <= rate_limit *
//! dt` (`+inf`: none; the first command is applied as given). Memory is constant: the delay
//! line holds `delay + 1` measurements.

use std::collections::VecDeque;

use crate::plant::{PlantStop, SampledPlant};

/// The fault settings (every field defaults to "no fault").
#[derive(Debug, Clone, PartialEq)]
pub struct FaultSettings {
    /// Seed of the noise and dropout draws.
    pub seed: u64,
    /// Standard deviation of the additive Gaussian noise per state (empty: none).
    pub noise: Vec<f64>,
    /// Constant bias per state (empty: none).
    pub bias: Vec<f64>,
    /// Quantisation step per state (empty or 0: none).
    pub quantum: Vec<f64>,
    /// Probability in `[0, 1)` that a sample is lost (the last one held).
    pub dropout: f64,
    /// Measurement delay in whole samples.
    pub delay: usize,
    /// Largest rate of change of the command (input units per second; `+inf`: none).
    pub rate_limit: f64,
}

impl Default for FaultSettings {
    fn default() -> Self {
        Self {
            seed: 0,
            noise: Vec::new(),
            bias: Vec::new(),
            quantum: Vec::new(),
            dropout: 0.0,
            delay: 0,
            rate_limit: f64::INFINITY,
        }
    }
}

/// Why fault settings were rejected: the setting's key and the reason.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FaultError {
    /// The key (`noise`, `bias`, `quantum`, `dropout`, `rate_limit`).
    pub key: &'static str,
    /// What is wrong.
    pub reason: String,
}

impl FaultSettings {
    /// Checks the settings for a plant with `states` measured states.
    ///
    /// # Errors
    /// A [`FaultError`] for a per-state list of the wrong length, a non-finite or negative
    /// noise or quantum, a non-finite bias, a dropout outside `[0, 1)`, a rate limit that is
    /// not `> 0`.
    pub fn validate(&self, states: usize) -> Result<(), FaultError> {
        let err = |key, reason: String| Err(FaultError { key, reason });
        for (key, v, nonneg) in [
            ("noise", &self.noise, true),
            ("bias", &self.bias, false),
            ("quantum", &self.quantum, true),
        ] {
            if !v.is_empty() && v.len() != states {
                return err(
                    key,
                    format!("has {} entries, the plant has {states} states", v.len()),
                );
            }
            if let Some(x) = v.iter().find(|x| !x.is_finite() || (nonneg && **x < 0.0)) {
                let what = if nonneg { "finite and >= 0" } else { "finite" };
                return err(key, format!("{x} must be {what}"));
            }
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return err("dropout", format!("{} must be in [0, 1)", self.dropout));
        }
        if self.rate_limit.is_nan() || self.rate_limit <= 0.0 {
            return err("rate_limit", format!("{} must be > 0", self.rate_limit));
        }
        Ok(())
    }
}

/// The trace signal names of the true measurement of an `n`-state plant without signals of its
/// own, as [`Faulty`] reports them (`x1_true`, ...; at most 8).
pub fn true_names(n: usize) -> &'static [&'static str] {
    &TRUE_NAMES[..n.min(TRUE_NAMES.len())]
}

/// Names of the true measurement in the trace of a plant without signals of its own.
const TRUE_NAMES: [&str; 8] = [
    "x1_true", "x2_true", "x3_true", "x4_true", "x5_true", "x6_true", "x7_true", "x8_true",
];

/// SplitMix64 (Steele, Lea and Flood 2014): a small, well-mixed, seedable stream.
#[derive(Debug, Clone)]
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `(0, 1)` (53 bits, never 0).
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Standard normal (Box-Muller, one of the pair).
    fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// A plant with simulated sensor and actuator faults (see the module).
pub struct Faulty<'a> {
    inner: &'a mut dyn SampledPlant,
    settings: FaultSettings,
    rng: SplitMix64,
    /// The true measurements of the last `delay + 1` samples, newest last.
    line: VecDeque<Vec<f64>>,
    /// What the controller sees now.
    seen: Vec<f64>,
    /// The command the plant applied last.
    last_u: Option<f64>,
    /// Samples lost so far.
    dropped: u64,
    /// The sample period of the last advance (the loop's `dt`, constant over a run).
    dt_last: Option<f64>,
}

impl<'a> Faulty<'a> {
    /// Wraps `inner` with `settings`.
    ///
    /// # Errors
    /// [`FaultSettings::validate`] for the plant's number of states.
    pub fn new(
        inner: &'a mut dyn SampledPlant,
        settings: FaultSettings,
    ) -> Result<Self, FaultError> {
        settings.validate(inner.states())?;
        let mut line = VecDeque::with_capacity(settings.delay + 1);
        line.push_back(inner.measure().to_vec());
        let mut f = Self {
            rng: SplitMix64(settings.seed),
            inner,
            settings,
            line,
            seen: Vec::new(),
            last_u: None,
            dropped: 0,
            dt_last: None,
        };
        f.seen = f.corrupt();
        Ok(f)
    }

    /// The command the plant applies for the controller's `u`: `u` moved at most
    /// `rate_limit * dt` from the last applied command (the first command as given). `dt` is
    /// the sample period of the last advance, which is the next one's in the sampled loop.
    fn limited(&self, u: f64) -> f64 {
        match (self.last_u, self.dt_last) {
            (Some(prev), Some(dt)) if self.settings.rate_limit.is_finite() => {
                let d = self.settings.rate_limit * dt;
                u.clamp(prev - d, prev + d)
            }
            _ => u,
        }
    }

    /// Samples lost to dropouts so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// The measurement of the current sample from the delay line, with bias, noise and
    /// quantisation.
    fn corrupt(&mut self) -> Vec<f64> {
        let Some(src) = self.line.front() else {
            return Vec::new();
        };
        let s = &self.settings;
        let mut m = src.clone();
        for (j, v) in m.iter_mut().enumerate() {
            if let Some(b) = s.bias.get(j) {
                *v += b;
            }
            if let Some(&sd) = s.noise.get(j)
                && sd > 0.0
            {
                *v += sd * self.rng.normal();
            }
            if let Some(&q) = s.quantum.get(j)
                && q > 0.0
            {
                *v = (*v / q).round() * q;
            }
        }
        m
    }
}

impl SampledPlant for Faulty<'_> {
    fn states(&self) -> usize {
        self.inner.states()
    }

    fn measure(&self) -> &[f64] {
        &self.seen
    }

    /// The wrapped plant's own signals; a plant without any (a PWL plant) reports its true
    /// measurement as `x1_true`, `x2_true`, ... so that the trace shows both what the
    /// controller saw (`x`) and what the plant did.
    fn signal_names(&self) -> &'static [&'static str] {
        let own = self.inner.signal_names();
        if own.is_empty() {
            &TRUE_NAMES[..self.inner.states().min(TRUE_NAMES.len())]
        } else {
            own
        }
    }

    fn signals(&self) -> &[f64] {
        if self.inner.signal_names().is_empty() {
            let m = self.inner.measure();
            &m[..m.len().min(TRUE_NAMES.len())]
        } else {
            self.inner.signals()
        }
    }

    /// The wrapped plant's signals for the command it will apply: `u` after the rate limit
    /// (so a plant that records its applied input, the subsea actuator's `u_volts`, records
    /// the limited command).
    fn signals_for(&self, u: f64, out: &mut [f64]) -> usize {
        if self.inner.signal_names().is_empty() {
            let s = self.signals();
            let k = s.len().min(out.len());
            out[..k].copy_from_slice(&s[..k]);
            k
        } else {
            self.inner.signals_for(self.limited(u), out)
        }
    }

    fn input_offset(&self) -> f64 {
        self.inner.input_offset()
    }

    fn advance(&mut self, u: f64, dt: f64) -> Result<(), PlantStop> {
        self.dt_last = Some(dt);
        let u = self.limited(u);
        self.last_u = Some(u);
        self.inner.advance(u, dt)?;
        if self.line.len() > self.settings.delay {
            self.line.pop_front();
        }
        self.line.push_back(self.inner.measure().to_vec());
        // The line starts with the first sample repeated: before `delay` samples exist the
        // oldest is the first one.
        let fresh = self.corrupt();
        if self.settings.dropout > 0.0 && self.rng.uniform() < self.settings.dropout {
            self.dropped += 1;
        } else {
            self.seen = fresh;
        }
        Ok(())
    }

    fn events(&self) -> &[(f64, &'static str)] {
        self.inner.events()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use approx::assert_relative_eq;

    /// `x' = u` (one state), exact under a held `u`: `x_{k+1} = x_k + u dt`.
    struct Integrator {
        x: [f64; 1],
    }

    impl SampledPlant for Integrator {
        fn states(&self) -> usize {
            1
        }
        fn measure(&self) -> &[f64] {
            &self.x
        }
        fn advance(&mut self, u: f64, dt: f64) -> Result<(), PlantStop> {
            self.x[0] += u * dt;
            Ok(())
        }
    }

    const EXACT: f64 = 1e-12;

    #[test]
    fn delay_bias_quantum_by_hand() {
        let mut p = Integrator { x: [0.0] };
        let s = FaultSettings {
            delay: 2,
            bias: vec![0.5],
            quantum: vec![0.25],
            ..FaultSettings::default()
        };
        let mut f = Faulty::new(&mut p, s).unwrap();
        // u = 1, dt = 0.1: true x_k = 0.1 k. Seen: x_{k-2} (x_0 before), + 0.5, to 0.25.
        // k=0: 0 + .5 = .5; k=1: x_0 -> .5; k=2: x_0 -> .5; k=3: x_1 = .1 + .5 = .6 -> .5;
        // k=4: x_2 = .7 -> .75; k=5: x_3 = .8 -> .75; k=6: x_4 = .9 -> 1.0.
        let want = [0.5, 0.5, 0.5, 0.5, 0.75, 0.75, 1.0];
        for (k, w) in want.iter().enumerate() {
            assert_relative_eq!(f.measure()[0], *w, epsilon = EXACT);
            if k + 1 < want.len() {
                f.advance(1.0, 0.1).unwrap();
            }
        }
    }

    #[test]
    fn rate_limit_by_hand() {
        let mut p = Integrator { x: [0.0] };
        let s = FaultSettings {
            rate_limit: 2.0,
            ..FaultSettings::default()
        };
        let mut f = Faulty::new(&mut p, s).unwrap();
        // dt = 0.1: the command moves at most 0.2 per sample. Commands 1, 5, 5, -5:
        // applied 1, 1.2, 1.4, 1.2; x = 0.1 (1 + 1.2 + 1.4 + 1.2) = 0.48.
        for u in [1.0, 5.0, 5.0, -5.0] {
            f.advance(u, 0.1).unwrap();
        }
        assert_relative_eq!(f.measure()[0], 0.48, epsilon = EXACT);
    }

    /// Noise: over 20 000 seeded draws the sample mean of `seen - x` is within 5 standard
    /// errors (`5 * 0.1 / sqrt(20000) = 3.5e-3`) of 0 and the sample deviation within 5 % of
    /// 0.1 (its standard error is `0.1 / sqrt(2 * 20000) = 5e-4`, 0.5 %). Same seed, same draws.
    #[test]
    fn noise_statistics_and_reproducibility() {
        let draws = |seed| {
            let mut p = Integrator { x: [0.0] };
            let s = FaultSettings {
                seed,
                noise: vec![0.1],
                ..FaultSettings::default()
            };
            let mut f = Faulty::new(&mut p, s).unwrap();
            let mut v = Vec::new();
            for _ in 0..20_000 {
                f.advance(0.0, 0.01).unwrap();
                v.push(f.measure()[0]);
            }
            v
        };
        let v = draws(7);
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        assert!(mean.abs() < 3.5e-3, "mean {mean}");
        assert_relative_eq!(sd, 0.1, max_relative = 0.05);
        assert_eq!(draws(7), v);
        assert_ne!(draws(8), v);
    }

    /// Dropout: a lost sample holds the last delivered one; the fraction lost over 20 000
    /// samples is within 5 standard errors (`5 sqrt(0.3 * 0.7 / 20000) = 0.016`) of 0.3.
    #[test]
    fn dropout_holds_last_sample() {
        let mut p = Integrator { x: [0.0] };
        let s = FaultSettings {
            seed: 3,
            dropout: 0.3,
            ..FaultSettings::default()
        };
        let mut f = Faulty::new(&mut p, s).unwrap();
        let mut prev = f.measure()[0];
        let mut held = 0u64;
        for k in 1..=20_000u32 {
            f.advance(1.0, 0.001).unwrap();
            let seen = f.measure()[0];
            let truth = f64::from(k) * 0.001;
            if (seen - truth).abs() > 1e-9 {
                // Not the true value: it must be the previous one, held.
                assert_relative_eq!(seen, prev, epsilon = EXACT);
                held += 1;
            }
            prev = seen;
        }
        assert_eq!(held, f.dropped());
        let frac = held as f64 / 20_000.0;
        assert!((frac - 0.3).abs() < 0.016, "dropped {frac}");
    }

    #[test]
    fn bad_settings_are_named() {
        let mut p = Integrator { x: [0.0] };
        let cases = [
            (
                FaultSettings {
                    noise: vec![0.1, 0.1],
                    ..FaultSettings::default()
                },
                "noise",
            ),
            (
                FaultSettings {
                    quantum: vec![-1.0],
                    ..FaultSettings::default()
                },
                "quantum",
            ),
            (
                FaultSettings {
                    bias: vec![f64::NAN],
                    ..FaultSettings::default()
                },
                "bias",
            ),
            (
                FaultSettings {
                    dropout: 1.0,
                    ..FaultSettings::default()
                },
                "dropout",
            ),
            (
                FaultSettings {
                    rate_limit: 0.0,
                    ..FaultSettings::default()
                },
                "rate_limit",
            ),
        ];
        for (s, key) in cases {
            let e = Faulty::new(&mut p, s).err().unwrap();
            assert_eq!(e.key, key);
        }
    }
}

//! Robustness over perturbed plants: run controller variants on plants whose uncertain
//! parameters are drawn around the nominal ones, and count where each wins or diverges.
//!
//! The uncertain parameters are the rows of `(A_i, b_i)` that a companion-form plant does not fix
//! by structure: every entry of the last row of each `A_i` and the last entry of each `b_i`
//! (for the hydraulic actuator: `a21`, `a22`, `b2` of both regions). Each is multiplied by its own
//! factor `1 + U(-spread, spread)`, drawn from a SplitMix64 stream seeded with `seed + k` for
//! plant `k` (Steele, Lea & Flood, *Fast splittable pseudorandom number generators*, 2014), so a
//! study is reproducible from its seed.
//!
//! For the nonlinear subsea actuator (`plant.kind = "subsea_actuator"`) the uncertain
//! parameters are physical ones, [`ACTUATOR_PARAMETERS`] (`beta`, `f_c`, `m`, `gamma1`,
//! `gamma2`), each scaled the same way and set in `[plant.parameters]` (the scenario resolved
//! again). The controllers keep the nominal trim `u_trim` of N16: they do not know the
//! perturbed plant's equilibrium; each perturbed plant starts at rest at its own.

use serde::Serialize;

use crate::compare::Variant;
use pwlctl_sim::plant::{PlantModel, PwlPlant};
use pwlctl_sim::runner;
use pwlctl_sim::scenario::ScenarioError;
use pwlctl_sim::scenario::{Edit, Scenario};
use pwlctl_sim::solver::RunStatus;

/// SplitMix64: a small, well-studied 64-bit generator (enough for drawing perturbations).
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform draw from `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let u = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }
}

/// `plant` with its uncertain parameters scaled by `1 + U(-spread, spread)`.
pub fn perturb(plant: &PwlPlant, spread: f64, rng: &mut SplitMix64) -> PwlPlant {
    let mut p = plant.clone();
    for (a, b) in p.a.iter_mut().zip(p.b.iter_mut()) {
        let n = a.nrows();
        if n == 0 {
            continue;
        }
        for j in 0..n {
            a[(n - 1, j)] *= 1.0 + rng.uniform(-spread, spread);
        }
        b[n - 1] *= 1.0 + rng.uniform(-spread, spread);
    }
    p
}

/// The physical parameters of the subsea actuator a study perturbs (Table P names).
pub const ACTUATOR_PARAMETERS: [&str; 5] = ["beta", "f_c", "m", "gamma1", "gamma2"];

/// The subsea-actuator scenario `sc` with [`ACTUATOR_PARAMETERS`] scaled by the `factors`
/// (one per parameter), keeping the nominal adapter (trim) of `sc`.
///
/// # Errors
/// A [`ScenarioError`] when `sc`'s plant is not the subsea actuator or a perturbed value is
/// refused.
pub fn perturb_actuator(sc: &Scenario, factors: &[f64]) -> Result<Scenario, ScenarioError> {
    let PlantModel::Actuator(a) = &sc.plant else {
        return Err(sc.error("plant.kind", "not a subsea_actuator plant"));
    };
    let par = toml::Value::try_from(a.model.parameters())
        .map_err(|e| sc.error("plant.parameters", e.to_string()))?;
    let mut edits = Vec::new();
    for (name, f) in ACTUATOR_PARAMETERS.iter().zip(factors) {
        let v = par
            .get(name)
            .and_then(toml::Value::as_float)
            .ok_or_else(|| sc.error(format!("plant.parameters.{name}"), "not a number"))?;
        edits.push(Edit::Set(
            format!("plant.parameters.{name}"),
            toml::Value::Float(v * f),
        ));
    }
    let mut out = sc.edited(&edits)?;
    if let PlantModel::Actuator(b) = &mut out.plant {
        b.adapter = a.adapter;
    }
    Ok(out)
}

/// One plant of a study: each variant's whole-run MSE (per state) and status.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlantResult {
    /// Plant index `k` (seed `seed + k`).
    pub index: usize,
    /// Per variant: MSE per state (NaN entries when the run ended early).
    pub mse: Vec<Vec<f64>>,
    /// Per variant: whether the run diverged or left the partition.
    pub failed: Vec<bool>,
}

/// The summary of a study.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Study {
    /// The variants, in order.
    pub variants: Vec<String>,
    /// Number of plants.
    pub plants: usize,
    /// Relative spread of the perturbation.
    pub spread: f64,
    /// The seed.
    pub seed: u64,
    /// Per variant: plants on which it beat every other variant on every state's MSE.
    pub wins_all_states: Vec<usize>,
    /// Per variant: runs that diverged or left the partition.
    pub failures: Vec<usize>,
    /// Per variant: median MSE per state over the plants where it completed.
    pub median_mse: Vec<Vec<f64>>,
    /// Every plant's results.
    pub results: Vec<PlantResult>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// Runs every variant on `plants` perturbed plants.
///
/// # Errors
/// A [`ScenarioError`] when a variant cannot be built.
pub fn study(
    variants: &[Variant],
    plants: usize,
    spread: f64,
    seed: u64,
) -> Result<Study, ScenarioError> {
    use rayon::prelude::*;
    let results: Vec<PlantResult> = (0..plants)
        .into_par_iter()
        .map(|k| -> Result<PlantResult, ScenarioError> {
            let mut rng = SplitMix64::new(seed.wrapping_add(k as u64));
            let base = variants.first().map(|v| &v.scenario.plant);
            let factors: Vec<f64> = ACTUATOR_PARAMETERS
                .iter()
                .map(|_| 1.0 + rng.uniform(-spread, spread))
                .collect();
            let plant = match base {
                Some(PlantModel::Pwl(p)) => Some(perturb(p, spread, &mut rng)),
                Some(PlantModel::Actuator(_)) => None,
                None => Some(PwlPlant {
                    a: vec![],
                    b: vec![],
                    c: vec![],
                }),
            };
            let mut mse = Vec::new();
            let mut failed = Vec::new();
            for v in variants {
                let sc = match (&plant, &v.scenario.plant) {
                    (Some(p), PlantModel::Pwl(_)) => {
                        let mut sc = v.scenario.clone();
                        sc.plant = PlantModel::Pwl(p.clone());
                        sc
                    }
                    (None, PlantModel::Actuator(_)) => perturb_actuator(&v.scenario, &factors)?,
                    _ => {
                        return Err(v.scenario.error(
                            "plant.kind",
                            "the variants of a study must share one plant kind",
                        ));
                    }
                };
                let r = runner::run(&sc, v.kind)?;
                let ok = r.status == RunStatus::Completed;
                let m = pwlctl_sim::metrics::metrics(&r.trace, &pwlctl_sim::metrics::Window::all())
                    .map(|m| m.mse)
                    .unwrap_or_default();
                mse.push(if ok { m } else { vec![f64::NAN; sc.n] });
                failed.push(!ok);
            }
            Ok(PlantResult {
                index: k,
                mse,
                failed,
            })
        })
        .collect::<Result<_, _>>()?;
    let nv = variants.len();
    let n = variants.first().map_or(0, |v| v.scenario.n);
    let mut wins = vec![0; nv];
    let mut failures = vec![0; nv];
    for r in &results {
        for (i, f) in r.failed.iter().enumerate() {
            failures[i] += usize::from(*f);
        }
        for (i, w) in wins.iter_mut().enumerate() {
            let beats = (0..nv).filter(|&o| o != i).all(|o| {
                (0..n).all(|j| {
                    let (a, b) = (r.mse[i][j], r.mse[o][j]);
                    a.is_finite() && (!b.is_finite() || a < b)
                })
            });
            if beats && nv > 1 {
                *w += 1;
            }
        }
    }
    let median_mse = (0..nv)
        .map(|i| {
            (0..n)
                .map(|j| median(results.iter().map(|r| r.mse[i][j]).collect()))
                .collect()
        })
        .collect();
    Ok(Study {
        variants: variants.iter().map(|v| v.label.clone()).collect(),
        plants,
        spread,
        seed,
        wins_all_states: wins,
        failures,
        median_mse,
        results,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_reference_values() {
        // The first outputs of SplitMix64 seeded with 0 (reference values of the algorithm as
        // published with Java's SplittableRandom / Vigna's splitmix64.c).
        let mut r = SplitMix64::new(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        let mut r = SplitMix64::new(7);
        for _ in 0..1000 {
            let u = r.uniform(-0.2, 0.2);
            assert!((-0.2..0.2).contains(&u));
        }
    }
}

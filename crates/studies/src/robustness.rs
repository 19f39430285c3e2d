//! Robustness over perturbed plants: run controller variants on plants whose uncertain
//! parameters are drawn around the nominal ones, and count where each wins or diverges. It is a
//! preset of a study ([`crate::study`]): no grid, `plants` samples, and one parameter, the
//! plant's last row ([`Target::PlantLastRow`]).
//!
//! The uncertain parameters are the rows of `(A_i, b_i)` that a companion-form plant does not fix
//! by structure: every entry of the last row of each `A_i` and the last entry of each `b_i` of
//! the *resolved* plant (for the hydraulic actuator: `a21`, `a22`, `b2` of both regions, computed
//! from its physical parameters). Each is multiplied by its own factor `1 + U(-spread, spread)`,
//! drawn region by region (the row, then `b`) from a SplitMix64 stream seeded with `seed + k`
//! for plant `k` (Steele, Lea & Flood, *Fast splittable pseudorandom number generators*, 2014),
//! so a study is reproducible from its seed, and plant `k` is run `k V + v` of the study.
//!
//! The nonlinear subsea actuator (`plant.kind = "subsea_actuator"`) has no matrices to perturb;
//! its uncertain parameters are the physical ones of [`ACTUATOR_UNCERTAIN`] (issue 10: the bulk
//! modulus, Coulomb friction, moving mass and the two resistance stiffnesses), each a key
//! parameter `plant.parameters.NAME` with a `percent` draw of `100 spread` around its resolved
//! value (the file's, or the Table P default), drawn in that order. The controllers keep the
//! nominal plant's trim command: the preset writes `plant.u_trim` (N16) of the base scenario into
//! its file unless the file sets it, so a perturbed plant does not hand its own equilibrium
//! command to the controllers.
use std::path::Path;

use serde::Serialize;

use crate::compare::Variant;
use crate::study::{Dist, Param, RunRow, Source, Study as StudySpec, Target, summarize};
use pwlctl_sim::plant::PlantModel;
use pwlctl_sim::scenario::{Scenario, ScenarioError};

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

/// The physical parameters the robustness preset perturbs on a `subsea_actuator` plant (keys
/// of `[plant.parameters]`, in draw order): `beta` (effective bulk modulus), `f_c` (Coulomb
/// friction), `m` (moving mass), `gamma1`, `gamma2` (resistance stiffness of each region).
pub const ACTUATOR_UNCERTAIN: [&str; 5] = ["beta", "f_c", "m", "gamma1", "gamma2"];

/// The study of `pwlctl robustness`: `variants` (labels in the `compare` syntax, at least two,
/// distinct) on `plants` plants perturbed by `spread` around `base`'s, seeded with `seed`.
/// `scenario_path` and `scenario_text` name and fingerprint the base scenario's file.
///
/// On a `subsea_actuator` plant the perturbed parameters are [`ACTUATOR_UNCERTAIN`] and the
/// controllers keep the nominal trim (see the module).
///
/// # Errors
/// A [`ScenarioError`] for a spread outside `[0, 1)`, no plants, fewer than two or repeated
/// variants, or a variant that cannot be parsed.
pub fn preset(
    base: &Scenario,
    scenario_path: &Path,
    scenario_text: &str,
    variants: &[String],
    plants: usize,
    spread: f64,
    seed: u64,
) -> Result<StudySpec, ScenarioError> {
    if !(0.0..1.0).contains(&spread) {
        return Err(base.error("--spread", format!("must be in [0, 1), found {spread}")));
    }
    if plants == 0 {
        return Err(base.error("--plants", "must be at least 1"));
    }
    if variants.len() < 2 {
        return Err(base.error(
            "--controller",
            format!(
                "a robustness study compares at least two variants, {} given",
                variants.len()
            ),
        ));
    }
    if let Some(d) = variants
        .iter()
        .enumerate()
        .find(|(i, l)| variants[..*i].contains(l))
    {
        return Err(base.error("--controller", format!("variant `{}` is given twice", d.1)));
    }
    let (base, params) = match &base.plant {
        PlantModel::Actuator(a) => physical(base, a.adapter.u_trim, spread)?,
        PlantModel::Pwl(_) => (
            base.clone(),
            vec![Param {
                name: "plant last row".into(),
                target: Target::PlantLastRow,
                source: Source::Random(Dist::Percent { frac: spread }),
                nominal: vec![],
            }],
        ),
    };
    let parsed = variants
        .iter()
        .map(|l| Variant::parse(&base, l))
        .collect::<Result<Vec<_>, _>>()?;
    let what = format!(
        "robustness preset: variants {variants:?}, plants {plants}, spread {spread}, seed {seed}"
    );
    Ok(StudySpec {
        file: format!("robustness of {}", base.file),
        name: format!("{}-robustness", base.name),
        scenario_path: scenario_path.to_path_buf(),
        variants: parsed,
        seed,
        samples: plants,
        params,
        metric: "mse".into(),
        window: "all".into(),
        fingerprint: crate::study::spec::fingerprint(&[&what, scenario_text]),
        base,
    })
}

/// The actuator's base scenario with the controllers' trim pinned at `u_trim` (unless the file
/// sets `plant.u_trim`) and one `percent` parameter per entry of [`ACTUATOR_UNCERTAIN`].
fn physical(
    base: &Scenario,
    u_trim: f64,
    spread: f64,
) -> Result<(Scenario, Vec<Param>), ScenarioError> {
    let base = if base.value_at("plant.u_trim").is_some() {
        base.clone()
    } else {
        base.with_overrides(&[("plant.u_trim".into(), toml::Value::Float(u_trim))])?
    };
    let params = ACTUATOR_UNCERTAIN
        .iter()
        .map(|name| {
            let key = format!("plant.parameters.{name}");
            let nominal = base
                .resolved_value_at(&key)
                .and_then(|v| v.as_float())
                .ok_or_else(|| base.error(key.clone(), "has no numeric value to perturb"))?;
            Ok(Param {
                name: (*name).into(),
                target: Target::Keys(vec![key]),
                source: Source::Random(Dist::Percent { frac: spread }),
                nominal: vec![nominal],
            })
        })
        .collect::<Result<Vec<_>, ScenarioError>>()?;
    Ok((base, params))
}

/// One plant of a study: each variant's whole-run MSE (per state) and status.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlantResult {
    /// Plant index `k` (seed `seed + k`).
    pub index: usize,
    /// Per variant: MSE per state (`null` in JSON when the run ended early: see `failed`).
    pub mse: Vec<Vec<f64>>,
    /// Per variant: whether the run diverged or left the partition.
    pub failed: Vec<bool>,
}

/// The summary of a robustness study (the JSON of `pwlctl robustness --json`).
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
    /// Where it comes from (the command line is filled in by the CLI).
    pub provenance: crate::output::Provenance,
}

/// Runs the [`preset`] study on every core and summarises it ([`from_rows`]): what the Python
/// package's `robustness()` returns (the CLI also writes the rows).
///
/// # Errors
/// As [`preset`], and a run that cannot be built.
#[allow(clippy::too_many_arguments)]
pub fn run(
    base: &Scenario,
    scenario_path: &Path,
    scenario_text: &str,
    variants: &[String],
    plants: usize,
    spread: f64,
    seed: u64,
    jobs: Option<usize>,
) -> Result<Study, ScenarioError> {
    let st = preset(
        base,
        scenario_path,
        scenario_text,
        variants,
        plants,
        spread,
        seed,
    )?;
    let indices: Vec<usize> = (0..st.runs()).collect();
    let rows = st.run_many(&indices, jobs, &|| {})?;
    Ok(from_rows(&st, &rows, spread))
}

/// The robustness summary of a preset's rows (all of them, sorted by index).
pub fn from_rows(spec: &StudySpec, rows: &[RunRow], spread: f64) -> Study {
    let sum = summarize(spec, rows, None);
    let nv = spec.variants.len();
    let n = spec.base.n;
    let cols = spec.rank_columns();
    let results = rows
        .chunks(nv)
        .map(|c| PlantResult {
            index: c.first().map_or(0, |r| r.point),
            mse: c
                .iter()
                .map(|r| {
                    cols.iter()
                        .map(|&k| {
                            if r.completed() {
                                r.metrics[k].unwrap_or(f64::NAN)
                            } else {
                                f64::NAN
                            }
                        })
                        .collect()
                })
                .collect(),
            failed: c.iter().map(|r| !r.completed()).collect(),
        })
        .collect();
    let median = |v: &crate::study::results::VariantSummary, j: usize| {
        let c = format!("all.mse.x{}", j + 1);
        v.metrics
            .iter()
            .find(|s| s.column == c)
            .map_or(f64::NAN, |s| s.median)
    };
    Study {
        variants: sum.variants.iter().map(|v| v.variant.clone()).collect(),
        plants: spec.samples,
        spread,
        seed: spec.seed,
        wins_all_states: sum.variants.iter().map(|v| v.wins).collect(),
        failures: sum.variants.iter().map(|v| v.failures).collect(),
        median_mse: sum
            .variants
            .iter()
            .map(|v| (0..n).map(|j| median(v, j)).collect())
            .collect(),
        results,
        provenance: sum.provenance,
    }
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

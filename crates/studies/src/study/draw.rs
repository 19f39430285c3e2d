//! The values of one point: grid coordinates from the point index, random draws from the seed
//! and the sample number, never from the order of execution.
//!
//! Point `p` is grid point `g = p / samples` and sample `s = p % samples`. The grid point's
//! coordinates are its mixed-radix digits over the grid axes (the first axis varies slowest).
//! The draws of sample `s` come from one SplitMix64 stream seeded with `seed + s`, consumed
//! parameter by parameter in file order (uniform and percent: one draw; normal and log-normal:
//! two, by Box-Muller), then by the plant's last row if it is varied (one draw per entry). Every grid point sees the same
//! draws for the same `s` (common random numbers), so a metric-against-parameter curve is not
//! blurred by different plants at different grid values.

use toml::Value;

use super::spec::{Dist, Source, Study, Target};
use crate::robustness::SplitMix64;
use pwlctl_sim::plant::PwlPlant;

/// A draw from `dist` (`nominal` for [`Dist::Percent`]).
pub fn draw(dist: &Dist, nominal: &[f64], rng: &mut SplitMix64) -> Vec<f64> {
    match *dist {
        Dist::Uniform { lo, hi } => vec![rng.uniform(lo, hi)],
        Dist::Normal { mean, sd } => vec![mean + sd * std_normal(rng)],
        Dist::LogNormal { mu, sigma } => vec![(mu + sigma * std_normal(rng)).exp()],
        Dist::Percent { frac } => {
            let f = 1.0 + rng.uniform(-frac, frac);
            nominal.iter().map(|n| n * f).collect()
        }
    }
}

/// A standard normal draw by Box-Muller from two uniform draws (`u1` in `(0, 1]`).
pub fn std_normal(rng: &mut SplitMix64) -> f64 {
    let u1 = 1.0 - rng.uniform(0.0, 1.0);
    let u2 = rng.uniform(0.0, 1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// `plant` with its last-row entries scaled by `1 + U(-frac, frac)` each, region by region (`A`
/// row, then `b`): the rule of `pwlctl robustness`. Returns the plant and the new values with
/// their key paths in a matrices plant (`plant.region[0].a[1][0]`).
pub fn perturb_last_row(
    plant: &PwlPlant,
    frac: f64,
    rng: &mut SplitMix64,
) -> (PwlPlant, Vec<(String, f64)>) {
    let mut p = plant.clone();
    let mut vals = Vec::new();
    perturb_last_row_into(&mut p, plant, frac, rng, |i, at, x| {
        let key = match at {
            Entry::A(row, col) => format!("plant.region[{i}].a[{row}][{col}]"),
            Entry::B(row) => format!("plant.region[{i}].b[{row}]"),
        };
        vals.push((key, x));
    });
    (p, vals)
}

/// Where a perturbed entry of region's matrices lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Entry {
    /// `a[row][col]`.
    A(usize, usize),
    /// `b[row]`.
    B(usize),
}

/// [`perturb_last_row`] written into `out` without allocating where `out` has `plant`'s
/// shape (a copy of `plant` perturbed before, say): `out` takes `plant`'s values, then every
/// last-row entry is `plant`'s times `1 + U(-frac, frac)` (the same product, so the same bits
/// as [`perturb_last_row`]), and `each(region, entry, value)` is called for each in the same
/// order. An `out` of another shape is replaced by a copy of `plant` first.
pub fn perturb_last_row_into(
    out: &mut PwlPlant,
    plant: &PwlPlant,
    frac: f64,
    rng: &mut SplitMix64,
    mut each: impl FnMut(usize, Entry, f64),
) {
    let same_shape = out.a.len() == plant.a.len()
        && out.b.len() == plant.b.len()
        && out.c.len() == plant.c.len()
        && out
            .a
            .iter()
            .zip(&plant.a)
            .all(|(x, y)| x.shape() == y.shape())
        && out.b.iter().zip(&plant.b).all(|(x, y)| x.len() == y.len())
        && out.c.iter().zip(&plant.c).all(|(x, y)| x.len() == y.len());
    if same_shape {
        for (x, y) in out.a.iter_mut().zip(&plant.a) {
            x.copy_from(y);
        }
        for (x, y) in out.b.iter_mut().zip(&plant.b) {
            x.copy_from(y);
        }
        for (x, y) in out.c.iter_mut().zip(&plant.c) {
            x.copy_from(y);
        }
    } else {
        *out = plant.clone();
    }
    let regions = out
        .a
        .iter_mut()
        .zip(out.b.iter_mut())
        .zip(&plant.a)
        .zip(&plant.b);
    for (i, (((a, b), a0), b0)) in regions.enumerate() {
        let n = a.nrows();
        if n == 0 {
            continue;
        }
        for j in 0..n {
            let mut x = a0[(n - 1, j)];
            x *= 1.0 + rng.uniform(-frac, frac);
            a[(n - 1, j)] = x;
            each(i, Entry::A(n - 1, j), x);
        }
        let mut x = b0[n - 1];
        x *= 1.0 + rng.uniform(-frac, frac);
        b[n - 1] = x;
        each(i, Entry::B(n - 1), x);
    }
}

/// The key paths a study's runs.csv has a column for, in order (one per key of each key
/// parameter, one per entry of the plant's last rows).
pub fn columns(st: &Study) -> Vec<String> {
    let mut out = Vec::new();
    for p in &st.params {
        match &p.target {
            Target::Keys(k) => out.extend(k.iter().cloned()),
            Target::PlantLastRow => {
                if let Ok(pwl) = st.base.pwl("the plant's last row") {
                    let (_, vals) = perturb_last_row(pwl, 0.0, &mut SplitMix64::new(0));
                    out.extend(vals.into_iter().map(|(k, _)| k));
                }
            }
        }
    }
    out
}

/// What one point changes.
#[derive(Debug, Clone, PartialEq)]
pub struct PointValues {
    /// The grid point.
    pub grid: usize,
    /// The sample.
    pub sample: usize,
    /// Edits of the scenario file by key path, in order.
    pub edits: Vec<(String, Value)>,
    /// For a plant-last-row parameter: its relative half-width (the draws are made on the
    /// resolved plant, see [`perturb_last_row`]).
    pub last_row: Option<f64>,
    /// The grid coordinate per grid axis (indices into its values).
    pub coords: Vec<usize>,
}

impl Study {
    /// The values of point `p` (`p < self.points()`), and the random stream positioned after the
    /// key parameters' draws (the plant's last row, if varied, draws from it next).
    pub fn point(&self, p: usize) -> (PointValues, SplitMix64) {
        let samples = self.samples.max(1);
        let (grid, sample) = (p / samples, p % samples);
        let shape = self.grid_shape();
        let mut coords = vec![0; shape.len()];
        let mut rest = grid;
        for (c, len) in coords.iter_mut().zip(&shape).rev() {
            *c = rest % len.max(&1);
            rest /= len.max(&1);
        }
        let mut rng = SplitMix64::new(self.seed.wrapping_add(sample as u64));
        let mut edits = Vec::new();
        let mut last_row = None;
        let mut axis = 0;
        for prm in &self.params {
            let vals: Vec<Value> = match &prm.source {
                Source::Grid(v) => {
                    let c = coords.get(axis).copied().unwrap_or(0);
                    axis += 1;
                    v.get(c).cloned().into_iter().collect()
                }
                Source::Random(d) => match (&prm.target, d) {
                    (Target::PlantLastRow, Dist::Percent { frac }) => {
                        last_row = Some(*frac);
                        vec![]
                    }
                    _ => draw(d, &prm.nominal, &mut rng)
                        .into_iter()
                        .map(Value::Float)
                        .collect(),
                },
            };
            if let Target::Keys(keys) = &prm.target {
                for (k, key) in keys.iter().enumerate() {
                    // Percent draws one value per key; the others give one value for all keys.
                    let v = vals.get(k).or_else(|| vals.first()).cloned();
                    if let Some(v) = v {
                        edits.push((key.clone(), v));
                    }
                }
            }
        }
        (
            PointValues {
                grid,
                sample,
                edits,
                last_row,
                coords,
            },
            rng,
        )
    }
}

//! The study file: which scenario, which controller variants, which keys vary and how.

use std::path::{Path, PathBuf};

use toml::Value;

use crate::compare::Variant;
use pwlctl_sim::scenario::{Scenario, ScenarioError};

/// Per-state metrics a study can rank by.
pub const RANK_METRICS: [&str; 4] = ["mse", "iae", "ise", "itae"];

/// A random distribution of one varied value.
#[derive(Debug, Clone, PartialEq)]
pub enum Dist {
    /// `U(lo, hi)`: one draw `lo + (hi - lo) u`.
    Uniform {
        /// Lower end.
        lo: f64,
        /// Upper end.
        hi: f64,
    },
    /// `N(mean, sd^2)` by Box-Muller (two draws).
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation.
        sd: f64,
    },
    /// `exp(N(mu, sigma^2))` (two draws).
    LogNormal {
        /// Mean of `ln x`.
        mu: f64,
        /// Standard deviation of `ln x`.
        sigma: f64,
    },
    /// The nominal value times `1 + U(-frac, frac)` (one draw; `percent = 20` is `frac = 0.2`).
    Percent {
        /// The relative half-width.
        frac: f64,
    },
}

/// How a parameter's values are produced.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// A grid axis: these values in order (from `values`, `linspace` or `logspace`).
    Grid(Vec<Value>),
    /// A seeded random draw per sample.
    Random(Dist),
}

/// What a parameter changes.
#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    /// These key paths of the scenario file, all set to the same value (each scaled from its
    /// own nominal value for [`Dist::Percent`]).
    Keys(Vec<String>),
    /// The resolved plant's uncertain entries, the rule of `pwlctl robustness`: every entry of
    /// the last row of each `A_i` and the last entry of each `b_i`, region by region (`A` row
    /// first, then `b`), each scaled by its own factor `1 + U(-frac, frac)`. It applies to the
    /// matrices the plant resolves to (also for the hydraulic plant, whose matrices come from its
    /// physical parameters), so its source is always [`Dist::Percent`].
    PlantLastRow,
}

/// One varied quantity of a study (`[[param]]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// Its name in figures (default: its first key path, or `plant last row`).
    pub name: String,
    /// What it changes.
    pub target: Target,
    /// Where its values come from.
    pub source: Source,
    /// For [`Dist::Percent`] on keys: the nominal value of each key, read from the base
    /// scenario's file, or the plant's default for a physical parameter the file leaves out
    /// ([`Scenario::resolved_value_at`]).
    pub nominal: Vec<f64>,
}

impl Param {
    /// Whether it is a grid axis.
    pub fn is_grid(&self) -> bool {
        matches!(self.source, Source::Grid(_))
    }
}

/// A loaded, validated study.
#[derive(Debug, Clone)]
pub struct Study {
    /// The study file.
    pub file: String,
    /// Its name (the file stem unless `name` is given).
    pub name: String,
    /// The base scenario's path (relative paths in the study file are resolved against the
    /// study file's folder).
    pub scenario_path: PathBuf,
    /// The base scenario.
    pub base: Scenario,
    /// The controller variants (`compare` syntax), in order.
    pub variants: Vec<Variant>,
    /// The seed of the random draws.
    pub seed: u64,
    /// Random samples per grid point (1 without random parameters).
    pub samples: usize,
    /// The varied quantities, in order.
    pub params: Vec<Param>,
    /// The metric wins, best and worst runs are ranked by (`mse`, `iae`, `ise` or `itae`).
    pub metric: String,
    /// The window of that metric (a window name of the base scenario).
    pub window: String,
    /// A fingerprint of the study and scenario files (FNV-1a, hex), checked by merges.
    pub fingerprint: String,
}

fn num(v: &Value) -> Option<f64> {
    match v {
        Value::Float(f) => Some(*f),
        Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// FNV-1a (64 bits) of the texts, with a separator between them.
pub(crate) fn fingerprint(texts: &[&str]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for t in texts {
        for b in t.bytes().chain(std::iter::once(0u8)) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}

struct Ctx<'a> {
    file: &'a str,
}

impl Ctx<'_> {
    fn err(&self, key: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
        ScenarioError {
            file: self.file.to_string(),
            key: key.into(),
            reason: reason.into(),
        }
    }

    fn finite(&self, key: &str, v: &Value) -> Result<f64, ScenarioError> {
        match num(v) {
            Some(f) if f.is_finite() => Ok(f),
            _ => Err(self.err(key, format!("must be a finite number, found `{v}`"))),
        }
    }

    fn numbers<const K: usize>(&self, key: &str, v: &Value) -> Result<[f64; K], ScenarioError> {
        let a = v
            .as_array()
            .filter(|a| a.len() == K)
            .ok_or_else(|| self.err(key, format!("must be an array of {K} numbers")))?;
        let mut out = [0.0; K];
        for (o, x) in out.iter_mut().zip(a) {
            *o = self.finite(key, x)?;
        }
        Ok(out)
    }

    /// `[from, to, n]` of `linspace` / `logspace`.
    fn range(&self, key: &str, v: &Value) -> Result<(f64, f64, usize), ScenarioError> {
        let [from, to, n] = self.numbers::<3>(key, v)?;
        if n < 1.0 || n.fract().abs() > 0.0 || n > 1e6 {
            return Err(self.err(
                key,
                format!(
                    "the third entry (the number of values) must be a whole number >= 1, found {n}"
                ),
            ));
        }
        Ok((from, to, n as usize))
    }
}

/// `n` values from `from` to `to` (both included exactly) at `from + (to - from) k / (n - 1)`.
pub fn linspace(from: f64, to: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| {
            if k + 1 == n && n > 1 {
                to
            } else if n > 1 {
                from + (to - from) * k as f64 / (n - 1) as f64
            } else {
                from
            }
        })
        .collect()
}

/// `n` values from `from` to `to` (both positive, both included exactly) spaced evenly on a
/// logarithmic scale: `exp(ln from + (ln to - ln from) k / (n - 1))`.
pub fn logspace(from: f64, to: f64, n: usize) -> Vec<f64> {
    let (a, b) = (from.ln(), to.ln());
    linspace(a, b, n)
        .into_iter()
        .enumerate()
        .map(|(k, v)| {
            if k == 0 {
                from
            } else if k + 1 == n {
                to
            } else {
                v.exp()
            }
        })
        .collect()
}

const SOURCES: [&str; 7] = [
    "values",
    "linspace",
    "logspace",
    "uniform",
    "normal",
    "lognormal",
    "percent",
];

fn param(
    ctx: &Ctx<'_>,
    i: usize,
    t: &toml::Table,
    base: &Scenario,
) -> Result<Param, ScenarioError> {
    let at = |k: &str| format!("param[{i}].{k}");
    for k in t.keys() {
        if !["key", "keys", "name", "matrix"].contains(&k.as_str())
            && !SOURCES.contains(&k.as_str())
        {
            return Err(ctx.err(
                at(k),
                "unknown key (key, keys, name, matrix, values, linspace, logspace, uniform, normal, lognormal or percent)",
            ));
        }
    }
    let given: Vec<&str> = SOURCES
        .iter()
        .copied()
        .filter(|s| t.contains_key(*s))
        .collect();
    let src_key = match given.as_slice() {
        [one] => *one,
        [] => {
            return Err(ctx.err(
                format!("param[{i}]"),
                "needs one of values, linspace, logspace, uniform, normal, lognormal, percent",
            ));
        }
        more => {
            return Err(ctx.err(
                format!("param[{i}]"),
                format!("gives {} value sources; give exactly one", more.join(", ")),
            ));
        }
    };
    let v = &t[src_key];
    let key = at(src_key);
    let source = match src_key {
        "values" => {
            let a = v
                .as_array()
                .filter(|a| !a.is_empty())
                .ok_or_else(|| ctx.err(&key, "must be a non-empty array of values"))?;
            Source::Grid(a.clone())
        }
        "linspace" => {
            let (from, to, n) = ctx.range(&key, v)?;
            Source::Grid(
                linspace(from, to, n)
                    .into_iter()
                    .map(Value::Float)
                    .collect(),
            )
        }
        "logspace" => {
            let (from, to, n) = ctx.range(&key, v)?;
            if from <= 0.0 || to <= 0.0 {
                return Err(ctx.err(&key, "both ends of a logspace must be positive"));
            }
            Source::Grid(
                logspace(from, to, n)
                    .into_iter()
                    .map(Value::Float)
                    .collect(),
            )
        }
        "uniform" => {
            let [lo, hi] = ctx.numbers::<2>(&key, v)?;
            if lo > hi {
                return Err(ctx.err(&key, format!("[lo, hi] with lo <= hi, found [{lo}, {hi}]")));
            }
            Source::Random(Dist::Uniform { lo, hi })
        }
        "normal" | "lognormal" => {
            let [m, s] = ctx.numbers::<2>(&key, v)?;
            if s < 0.0 {
                return Err(ctx.err(
                    &key,
                    format!("[mean, standard deviation] with a standard deviation >= 0, found {s}"),
                ));
            }
            Source::Random(if src_key == "normal" {
                Dist::Normal { mean: m, sd: s }
            } else {
                Dist::LogNormal { mu: m, sigma: s }
            })
        }
        _ => {
            let p = ctx.finite(&key, v)?;
            if !(0.0..100.0).contains(&p) {
                return Err(ctx.err(&key, format!("must be in [0, 100), found {p}")));
            }
            Source::Random(Dist::Percent { frac: p / 100.0 })
        }
    };
    let name = t.get("name").map(|n| n.as_str().map(str::to_string));
    let name = match name {
        Some(None) => return Err(ctx.err(at("name"), "must be a string")),
        Some(Some(n)) => Some(n),
        None => None,
    };
    let (target, nominal) = match (t.get("key"), t.get("keys"), t.get("matrix")) {
        (None, None, Some(m)) => {
            if m.as_str() != Some("last_row") {
                return Err(ctx.err(at("matrix"), format!("must be \"last_row\", found `{m}`")));
            }
            if !matches!(source, Source::Random(Dist::Percent { .. })) {
                return Err(ctx.err(
                    at(src_key),
                    "the plant's last row is varied by `percent` only",
                ));
            }
            (Target::PlantLastRow, vec![])
        }
        (k, ks, None) if k.is_some() != ks.is_some() => {
            let keys: Vec<String> = match (k, ks) {
                (Some(k), _) => vec![
                    k.as_str()
                        .ok_or_else(|| ctx.err(at("key"), "must be a dotted key path"))?
                        .to_string(),
                ],
                (_, Some(ks)) => ks
                    .as_array()
                    .filter(|a| !a.is_empty())
                    .and_then(|a| a.iter().map(|k| k.as_str().map(str::to_string)).collect())
                    .ok_or_else(|| ctx.err(at("keys"), "must be a non-empty array of key paths"))?,
                _ => vec![],
            };
            let mut nominal = Vec::new();
            if matches!(source, Source::Random(Dist::Percent { .. })) {
                for k in &keys {
                    // The file's value, or the default the plant resolves for it.
                    let v = base
                        .resolved_value_at(k)
                        .and_then(|v| num(&v))
                        .ok_or_else(|| {
                            ctx.err(
                            at("percent"),
                            format!(
                                "needs the nominal value of `{k}`, but {} gives no number there \
                                 and it has no default",
                                base.file
                            ),
                        )
                        })?;
                    nominal.push(v);
                }
            }
            (Target::Keys(keys), nominal)
        }
        _ => {
            return Err(ctx.err(
                format!("param[{i}]"),
                "needs exactly one of key, keys or matrix",
            ));
        }
    };
    let name = name.unwrap_or_else(|| match &target {
        Target::Keys(k) => k.first().cloned().unwrap_or_default(),
        Target::PlantLastRow => "plant last row".into(),
    });
    Ok(Param {
        name,
        target,
        source,
        nominal,
    })
}

impl Study {
    /// Reads and validates a study file (see `docs/studies.md`): the base scenario is loaded
    /// and checked, every variant parsed, every parameter's values produced.
    ///
    /// # Errors
    /// A [`ScenarioError`] naming the study file (or the scenario file) and the key.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let file = path.display().to_string();
        let text = pwlctl_sim::input::read_text_bare(path, pwlctl_sim::input::MAX_TEXT_BYTES)
            .map_err(|e| ScenarioError {
                file: file.clone(),
                key: "-".into(),
                reason: format!("cannot read the file: {e}"),
            })?;
        let stem = path
            .file_stem()
            .map_or_else(|| "study".into(), |s| s.to_string_lossy().into_owned());
        Self::from_text(&text, &file, &stem, path.parent())
    }

    /// Parses a study from text; `dir` resolves the scenario's relative path.
    ///
    /// # Errors
    /// As [`Self::load`].
    pub fn from_text(
        text: &str,
        file: &str,
        stem: &str,
        dir: Option<&Path>,
    ) -> Result<Self, ScenarioError> {
        let ctx = Ctx { file };
        let t: toml::Table = toml::from_str(text).map_err(|e| ctx.err("-", e.message()))?;
        const TOP: [&str; 8] = [
            "name", "scenario", "variants", "seed", "samples", "metric", "window", "param",
        ];
        if let Some(k) = t.keys().find(|k| !TOP.contains(&k.as_str())) {
            return Err(ctx.err(
                k.clone(),
                format!("unknown key (one of {})", TOP.join(", ")),
            ));
        }
        let name = match t.get("name") {
            Some(v) => pwlctl_sim::scenario::check_name(
                v.as_str()
                    .ok_or_else(|| ctx.err("name", "must be a string"))?,
            )
            .map_err(|e| ctx.err("name", e))?,
            None => stem.to_string(),
        };
        let sc_rel = t
            .get("scenario")
            .ok_or_else(|| ctx.err("scenario", "missing: the base scenario file"))?
            .as_str()
            .ok_or_else(|| ctx.err("scenario", "must be a path (a string)"))?;
        let scenario_path = match dir {
            Some(d) if Path::new(sc_rel).is_relative() => d.join(sc_rel),
            _ => PathBuf::from(sc_rel),
        };
        let base = Scenario::load(&scenario_path)?;
        base.check()?;
        let sc_text =
            pwlctl_sim::input::read_text_bare(&scenario_path, pwlctl_sim::input::MAX_TEXT_BYTES)
                .unwrap_or_default();
        let labels: Vec<String> = t
            .get("variants")
            .ok_or_else(|| ctx.err("variants", "missing: the controller variants (compare syntax)"))?
            .as_array()
            .filter(|a| !a.is_empty())
            .and_then(|a| a.iter().map(|v| v.as_str().map(str::to_string)).collect())
            .ok_or_else(|| ctx.err("variants", "must be a non-empty array of strings (`pid`, `mrac:R=10`, `switch:identifier`)"))?;
        if let Some((i, l)) = labels
            .iter()
            .enumerate()
            .find(|(i, l)| labels[..*i].contains(l))
        {
            return Err(ctx.err(format!("variants[{i}]"), format!("`{l}` is given twice")));
        }
        let variants = labels
            .iter()
            .map(|l| Variant::parse(&base, l))
            .collect::<Result<Vec<_>, _>>()?;
        let seed = match t.get("seed") {
            None => 1,
            Some(Value::Integer(s)) if *s >= 0 => *s as u64,
            Some(v) => return Err(ctx.err("seed", format!("must be an integer >= 0, found `{v}`"))),
        };
        let metric = match t.get("metric") {
            None => "mse".to_string(),
            Some(v) => match v.as_str() {
                Some(m) if RANK_METRICS.contains(&m) => m.to_string(),
                _ => {
                    return Err(ctx.err(
                        "metric",
                        format!("must be one of {}, found `{v}`", RANK_METRICS.join(", ")),
                    ));
                }
            },
        };
        let window = match t.get("window") {
            None => "all".to_string(),
            Some(v) => v
                .as_str()
                .ok_or_else(|| ctx.err("window", "must be a window name"))?
                .to_string(),
        };
        if !base.windows.iter().any(|w| w.name == window) {
            let names: Vec<&str> = base.windows.iter().map(|w| w.name.as_str()).collect();
            return Err(ctx.err(
                "window",
                format!(
                    "`{window}` is not a window of the scenario ({})",
                    names.join(", ")
                ),
            ));
        }
        let params = match t.get("param") {
            None => vec![],
            Some(Value::Array(a)) => a
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    p.as_table()
                        .ok_or_else(|| {
                            ctx.err(format!("param[{i}]"), "must be a table ([[param]])")
                        })
                        .and_then(|t| param(&ctx, i, t, &base))
                })
                .collect::<Result<Vec<_>, _>>()?,
            Some(_) => return Err(ctx.err("param", "must be an array of tables ([[param]])")),
        };
        let random = params.iter().any(|p| !p.is_grid());
        let samples = match t.get("samples") {
            None if random => {
                return Err(ctx.err(
                    "samples",
                    "missing: the number of random samples (per grid point)",
                ));
            }
            None => 1,
            Some(Value::Integer(s)) if *s >= 1 => {
                if !random && *s > 1 {
                    return Err(ctx.err(
                        "samples",
                        "more than one sample needs a random parameter (uniform, normal, lognormal or percent)",
                    ));
                }
                *s as usize
            }
            Some(v) => {
                return Err(ctx.err("samples", format!("must be an integer >= 1, found `{v}`")));
            }
        };
        let st = Self {
            file: file.to_string(),
            name,
            scenario_path,
            base,
            variants,
            seed,
            samples,
            params,
            metric,
            window,
            fingerprint: fingerprint(&[text, &sc_text]),
        };
        if st.runs() > 100_000_000 {
            return Err(ctx.err("param", format!("{} runs is too many", st.runs())));
        }
        Ok(st)
    }

    /// The grid axes' lengths, in order of the parameters.
    pub fn grid_shape(&self) -> Vec<usize> {
        self.params
            .iter()
            .filter_map(|p| match &p.source {
                Source::Grid(v) => Some(v.len()),
                Source::Random(_) => None,
            })
            .collect()
    }

    /// Number of grid points (1 without grid axes).
    pub fn grid_points(&self) -> usize {
        self.grid_shape().iter().product()
    }

    /// Number of points: grid points times samples.
    pub fn points(&self) -> usize {
        self.grid_points().saturating_mul(self.samples)
    }

    /// Number of runs: points times variants. Run `i` is variant `i % variants` at point
    /// `i / variants`.
    pub fn runs(&self) -> usize {
        self.points().saturating_mul(self.variants.len())
    }
}

//! Comparisons, robustness studies, the analysis, the paper's tables, and the rows of sweeps.

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;

use pwlctl_sim::format::on_grid;
use pwlctl_sim::metrics::{Metrics, metrics};
use pwlctl_sim::scenario::{Scenario, ScenarioError};
use pwlctl_sim::solver::RunStatus;
use pwlctl_sim::trace::Num;
use pwlctl_studies::compare::{Variant, row, run_variant};
use pwlctl_studies::output::Provenance;
use pwlctl_studies::robustness::SplitMix64;

use crate::convert::{py_to_toml, to_py, toml_to_py};
use crate::scenario::PyScenario;
use crate::{RunError, key_error, py_repr, python_call, scenario_error};

fn parse_variants(py: Python<'_>, sc: &Scenario, labels: &[String]) -> PyResult<Vec<Variant>> {
    labels
        .iter()
        .map(|l| Variant::parse(sc, l).map_err(|e| scenario_error(py, &e)))
        .collect()
}

/// Runs each controller variant (`"pid"`, `"switch:identifier"`, `"mrac:R=10"`, as for
/// `pwlctl compare --controller`) on the scenario, in parallel, and returns the comparison
/// rows of `compare.json` (a list of dicts).
#[pyfunction]
pub fn compare<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    variants: Vec<String>,
) -> PyResult<Bound<'py, PyAny>> {
    let vs = parse_variants(py, &scenario.inner, &variants)?;
    let rows = py
        .detach(|| {
            vs.par_iter()
                .map(|v| run_variant(v).map(|r| row(v, &r)))
                .collect::<Result<Vec<_>, _>>()
        })
        .map_err(|e| scenario_error(py, &e))?;
    to_py(py, &rows)
}

/// Runs controller variants on `plants` plants perturbed around the scenario's (each uncertain
/// parameter scaled by `1 + U(-spread, spread)`, plant `k` seeded with `seed + k`), in
/// parallel, and returns the study of `pwlctl robustness --json` as a dict.
#[pyfunction]
#[pyo3(signature = (scenario, variants, plants=100, spread=0.2, seed=1))]
pub fn robustness<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    variants: Vec<String>,
    plants: usize,
    spread: f64,
    seed: u64,
) -> PyResult<Bound<'py, PyAny>> {
    let file = &scenario.inner.file;
    if !(0.0..1.0).contains(&spread) {
        return Err(key_error(
            py,
            file,
            "spread",
            &format!("must be in [0, 1), found {spread}"),
        ));
    }
    if plants == 0 {
        return Err(key_error(py, file, "plants", "must be at least 1"));
    }
    if variants.len() < 2 {
        return Err(key_error(
            py,
            file,
            "variants",
            &format!(
                "a robustness study compares at least two variants, {} given",
                variants.len()
            ),
        ));
    }
    let command = python_call(
        "pwlctl.robustness",
        [
            ("scenario", scenario.__repr__()),
            ("variants", py_repr(py, &variants)?),
            ("plants", py_repr(py, plants)?),
            ("spread", py_repr(py, spread)?),
            ("seed", py_repr(py, seed)?),
        ],
    );
    let sc = &scenario.inner;
    let text = sc.to_toml().map_err(|e| scenario_error(py, &e))?;
    let mut st = py
        .detach(|| {
            pwlctl_studies::robustness::run(
                sc,
                std::path::Path::new(&sc.file),
                &text,
                &variants,
                plants,
                spread,
                seed,
                None,
            )
        })
        .map_err(|e| scenario_error(py, &e))?;
    st.provenance.command = command;
    to_py(py, &st)
}

/// The stability and design analysis of `pwlctl analyze --json` as a dict, with its
/// `provenance` (`command`: this call, see [`python_call`]).
#[pyfunction]
pub fn analyze<'py>(py: Python<'py>, scenario: &PyScenario) -> PyResult<Bound<'py, PyAny>> {
    let sc = &scenario.inner;
    let command = python_call("pwlctl.analyze", [("scenario", scenario.__repr__())]);
    let r = py.detach(|| pwlctl_studies::analyze::analyze(sc));
    match r {
        Ok((_, v)) => {
            let v = Provenance::of(sc, command).attach(v);
            crate::convert::json_to_py(py, &v)
        }
        Err(pwlctl_studies::analyze::AnalyzeError::Scenario(e)) => Err(scenario_error(py, &e)),
        Err(e) => Err(RunError::new_err(e.to_string())),
    }
}

/// The paper's Tables 3-5 for a preset (`"eq43"`, `"eq45"` or `"all"`), as `tables.json` of
/// `pwlctl reproduce`: `{"presets": {name: {"table3": ..., "table4": ..., "table5": ...}},
/// "paper": ..., "provenance": ...}` (the presets' scenario files hashed as built in, as the
/// CLI does; `command`: this call, see [`python_call`]). The presets run in parallel.
#[pyfunction]
#[pyo3(signature = (preset="all"))]
pub fn reproduce<'py>(py: Python<'py>, preset: &str) -> PyResult<Bound<'py, PyAny>> {
    use pwlctl_studies::reproduce::{PRESETS, paper_tables, run_preset, tables};
    let chosen: Vec<_> = PRESETS
        .iter()
        .filter(|p| preset == "all" || p.name == preset)
        .collect();
    if chosen.is_empty() {
        return Err(key_error(
            py,
            "-",
            "preset",
            &format!("unknown preset `{preset}` (eq43, eq45 or all)"),
        ));
    }
    let res = py
        .detach(|| {
            chosen
                .par_iter()
                .map(|p| run_preset(p).map(|runs| (p.name, tables(&runs))))
                .collect::<Result<Vec<_>, _>>()
        })
        .map_err(|e| scenario_error(py, &e))?;
    let mut all = serde_json::Map::new();
    for (name, t) in res {
        all.insert(
            name.to_string(),
            serde_json::to_value(&t).map_err(|e| RunError::new_err(e.to_string()))?,
        );
    }
    // The built-in scenarios in the order and under the names of `pwlctl reproduce`'s
    // provenance (crates/cli/src/main.rs).
    let mut prov = Provenance::bare(python_call(
        "pwlctl.reproduce",
        [("preset", py_repr(py, preset)?)],
    ));
    for p in PRESETS.iter().filter(|p| all.contains_key(p.name)) {
        let dir = "examples/paper";
        prov = prov
            .with_builtin(&format!("{dir}/{}-case1.toml", p.name), p.case1)
            .with_builtin(&format!("{dir}/{}-case2.toml", p.name), p.case2);
    }
    let doc = prov.attach(serde_json::json!({ "presets": all, "paper": paper_tables() }));
    crate::convert::json_to_py(py, &doc)
}

// ---------------------------------------------------------------------------------------------
// Sweeps.

/// The per-state metrics of a window, in column order (as `runs.csv` of `pwlctl sweep`).
const STATE_METRICS: [&str; 4] = ["mse", "iae", "ise", "itae"];
/// The scalar metrics of a window, in column order.
const SCALAR_METRICS: [&str; 8] = [
    "rise_time",
    "settling_time",
    "overshoot",
    "steady_state_error",
    "control_effort",
    "max_abs_u",
    "region_changes",
    "stage_changes",
];

/// A random distribution of one varied value.
#[derive(Debug, Clone, Copy)]
enum Dist {
    /// `U(lo, hi)` (one draw).
    Uniform(f64, f64),
    /// `N(mean, sd^2)` by Box-Muller (two draws).
    Normal(f64, f64),
    /// `exp(N(mu, sigma^2))` (two draws).
    LogNormal(f64, f64),
    /// The nominal value times `1 + U(-frac, frac)` (one draw).
    Percent { nominal: f64, frac: f64 },
}

impl Dist {
    fn draw(&self, rng: &mut SplitMix64) -> f64 {
        let normal = |rng: &mut SplitMix64| {
            // u1 in (0, 1] so that ln(u1) is finite.
            let u1 = 1.0 - rng.uniform(0.0, 1.0);
            let u2 = rng.uniform(0.0, 1.0);
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        };
        match *self {
            Self::Uniform(lo, hi) => rng.uniform(lo, hi),
            Self::Normal(m, s) => m + s * normal(rng),
            Self::LogNormal(m, s) => (m + s * normal(rng)).exp(),
            Self::Percent { nominal, frac } => nominal * (1.0 + rng.uniform(-frac, frac)),
        }
    }
}

/// The points of a study.
enum Points {
    /// An explicit list of override sets.
    List(Vec<Vec<(String, toml::Value)>>),
    /// A grid (cartesian product, the last key fastest) times `samples` seeded random draws
    /// (point `p` draws from a SplitMix64 stream seeded with `seed + p`, keys in order).
    Product {
        grid: Vec<(String, Vec<toml::Value>)>,
        random: Vec<(String, Dist)>,
        samples: usize,
        seed: u64,
    },
}

/// A study: a base scenario, controller variants, and points (sets of overrides). Run `i` is
/// point `i / variants` with variant `i % variants`.
struct Plan {
    base: Scenario,
    variants: Vec<String>,
    columns: Vec<String>,
    points: Points,
}

const STUDY: &str = "<study>";

fn dget<'py>(d: &Bound<'py, PyDict>, k: &str) -> PyResult<Option<Bound<'py, PyAny>>> {
    Ok(d.get_item(k)?.filter(|v| !v.is_none()))
}

/// The value at a dotted key path (`a.b[0].c`) of a TOML document.
fn get_path<'a>(doc: &'a toml::Value, path: &str) -> Option<&'a toml::Value> {
    let mut cur = doc;
    for part in path.split('.') {
        let (name, idx) = match part.split_once('[') {
            Some((n, rest)) => (n, Some(rest)),
            None => (part, None),
        };
        cur = cur.get(name)?;
        if let Some(rest) = idx {
            for i in rest.split('[') {
                let i: usize = i.trim_end_matches(']').parse().ok()?;
                cur = cur.get(i)?;
            }
        }
    }
    Some(cur)
}

fn pair(py: Python<'_>, key: &str, v: &Bound<'_, PyAny>) -> PyResult<(f64, f64)> {
    match v.extract::<Vec<f64>>() {
        Ok(p) if p.len() == 2 => Ok((p[0], p[1])),
        _ => Err(key_error(py, STUDY, key, "expected two numbers [a, b]")),
    }
}

fn dist(
    py: Python<'_>,
    base_doc: &toml::Value,
    key: &str,
    spec: &Bound<'_, PyAny>,
) -> PyResult<Dist> {
    let d = spec.cast::<PyDict>().map_err(|_| {
        key_error(
            py,
            STUDY,
            &format!("random.{key}"),
            "expected {\"uniform\": [lo, hi]}, {\"normal\": [mean, sd]}, {\"lognormal\": [mu, sigma]} or {\"percent\": p}",
        )
    })?;
    if d.len() != 1 {
        return Err(key_error(
            py,
            STUDY,
            &format!("random.{key}"),
            "expected exactly one distribution (uniform, normal, lognormal or percent)",
        ));
    }
    let Some((name, v)) = d.iter().next() else {
        return Err(key_error(py, STUDY, &format!("random.{key}"), "empty"));
    };
    let name: String = name.extract()?;
    let k = format!("random.{key}.{name}");
    let finite = |x: f64, what: &str| -> PyResult<f64> {
        if x.is_finite() {
            Ok(x)
        } else {
            Err(key_error(
                py,
                STUDY,
                &k,
                &format!("{what} must be finite, found {x}"),
            ))
        }
    };
    Ok(match name.as_str() {
        "uniform" => {
            let (lo, hi) = pair(py, &k, &v)?;
            if finite(lo, "lo")? > finite(hi, "hi")? {
                return Err(key_error(
                    py,
                    STUDY,
                    &k,
                    &format!("needs lo <= hi, found [{lo}, {hi}]"),
                ));
            }
            Dist::Uniform(lo, hi)
        }
        "normal" | "lognormal" => {
            let (m, s) = pair(py, &k, &v)?;
            if finite(s, "the spread")? < 0.0 {
                return Err(key_error(
                    py,
                    STUDY,
                    &k,
                    &format!("the spread must be >= 0, found {s}"),
                ));
            }
            let m = finite(m, "the mean")?;
            if name == "normal" {
                Dist::Normal(m, s)
            } else {
                Dist::LogNormal(m, s)
            }
        }
        "percent" => {
            let p: f64 = v
                .extract()
                .map_err(|_| key_error(py, STUDY, &k, "expected a number (percent)"))?;
            if !(0.0..100.0).contains(&p) {
                return Err(key_error(
                    py,
                    STUDY,
                    &k,
                    &format!("must be in [0, 100), found {p}"),
                ));
            }
            let nominal = match get_path(base_doc, key) {
                Some(toml::Value::Float(f)) => *f,
                Some(toml::Value::Integer(i)) => *i as f64,
                Some(_) => {
                    return Err(key_error(
                        py,
                        STUDY,
                        &k,
                        &format!("`{key}` is not a number in the scenario file"),
                    ));
                }
                None => {
                    return Err(key_error(
                        py,
                        STUDY,
                        &k,
                        &format!(
                            "`{key}` is not written in the scenario file, so it has no nominal value to scale"
                        ),
                    ));
                }
            };
            Dist::Percent {
                nominal,
                frac: p / 100.0,
            }
        }
        other => {
            return Err(key_error(
                py,
                STUDY,
                &format!("random.{key}"),
                &format!("unknown distribution `{other}` (uniform, normal, lognormal or percent)"),
            ));
        }
    })
}

fn overrides(
    py: Python<'_>,
    d: &Bound<'_, PyAny>,
    at: &str,
) -> PyResult<Vec<(String, toml::Value)>> {
    let d = d
        .cast::<PyDict>()
        .map_err(|_| key_error(py, STUDY, at, "expected a dict of {key path: value}"))?;
    let mut out = Vec::new();
    for (k, v) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| key_error(py, STUDY, at, "keys must be dotted key paths (str)"))?;
        let val = py_to_toml(&v, &key)
            .map_err(|(k, r)| key_error(py, STUDY, &format!("{at}.{k}"), &r))?;
        out.push((key, val));
    }
    Ok(out)
}

impl Plan {
    /// Reads a study description (see `pwlctl.sweep`; `scenario` already as
    /// `{"toml": text, "file": name, "dir": folder or None}`).
    fn parse(py: Python<'_>, d: &Bound<'_, PyDict>) -> PyResult<Self> {
        const KEYS: [&str; 7] = [
            "scenario", "variants", "points", "grid", "random", "samples", "seed",
        ];
        for (k, _) in d.iter() {
            let k: String = k.extract()?;
            if !KEYS.contains(&k.as_str()) {
                return Err(key_error(
                    py,
                    STUDY,
                    &k,
                    &format!("unknown key (expected one of {})", KEYS.join(", ")),
                ));
            }
        }
        let s = dget(d, "scenario")?.ok_or_else(|| key_error(py, STUDY, "scenario", "missing"))?;
        let s = s.cast::<PyDict>().map_err(|_| {
            key_error(
                py,
                STUDY,
                "scenario",
                "expected the normalised scenario dict",
            )
        })?;
        let text: String = dget(s, "toml")?
            .ok_or_else(|| key_error(py, STUDY, "scenario.toml", "missing"))?
            .extract()?;
        let file: String = match dget(s, "file")? {
            Some(f) => f.extract()?,
            None => "<string>".into(),
        };
        let dir: Option<std::path::PathBuf> = match dget(s, "dir")? {
            Some(p) => Some(p.extract()?),
            None => None,
        };
        let base = Scenario::from_text(&text, &file, dir.as_deref())
            .map_err(|e| scenario_error(py, &e))?;
        base.check().map_err(|e| scenario_error(py, &e))?;
        let variants: Vec<String> = match dget(d, "variants")? {
            Some(v) => v.extract().map_err(|_| {
                key_error(
                    py,
                    STUDY,
                    "variants",
                    "expected a list of variant labels (str)",
                )
            })?,
            None => vec![base.controller.kind.as_str().to_string()],
        };
        if variants.is_empty() {
            return Err(key_error(py, STUDY, "variants", "at least one variant"));
        }
        for v in &variants {
            Variant::parse(&base, v).map_err(|e| scenario_error(py, &e))?;
        }
        let base_doc: toml::Value =
            toml::from_str(&text).map_err(|e| key_error(py, &file, "-", &e.to_string()))?;
        let mut columns: Vec<String> = Vec::new();
        let points = if let Some(list) = dget(d, "points")? {
            for k in ["grid", "random", "samples", "seed"] {
                if dget(d, k)?.is_some() {
                    return Err(key_error(
                        py,
                        STUDY,
                        k,
                        "give either `points` (an explicit list) or `grid` / `random`, not both",
                    ));
                }
            }
            let list = list
                .cast::<PyList>()
                .map_err(|_| key_error(py, STUDY, "points", "expected a list of dicts"))?;
            let mut pts = Vec::new();
            for (i, p) in list.iter().enumerate() {
                let ov = overrides(py, &p, &format!("points[{i}]"))?;
                for (k, _) in &ov {
                    if !columns.contains(k) {
                        columns.push(k.clone());
                    }
                }
                pts.push(ov);
            }
            if pts.is_empty() {
                return Err(key_error(py, STUDY, "points", "at least one point"));
            }
            Points::List(pts)
        } else {
            let mut grid = Vec::new();
            if let Some(g) = dget(d, "grid")? {
                let g = g.cast::<PyDict>().map_err(|_| {
                    key_error(py, STUDY, "grid", "expected a dict of {key path: [values]}")
                })?;
                for (k, v) in g.iter() {
                    let key: String = k.extract()?;
                    let at = format!("grid.{key}");
                    let vals = match py_to_toml(&v, &key) {
                        Ok(toml::Value::Array(a)) if !a.is_empty() => a,
                        Ok(_) => {
                            return Err(key_error(
                                py,
                                STUDY,
                                &at,
                                "expected a non-empty list of values",
                            ));
                        }
                        Err((_, r)) => return Err(key_error(py, STUDY, &at, &r)),
                    };
                    columns.push(key.clone());
                    grid.push((key, vals));
                }
            }
            let mut random = Vec::new();
            if let Some(r) = dget(d, "random")? {
                let r = r.cast::<PyDict>().map_err(|_| {
                    key_error(
                        py,
                        STUDY,
                        "random",
                        "expected a dict of {key path: distribution}",
                    )
                })?;
                for (k, v) in r.iter() {
                    let key: String = k.extract()?;
                    if columns.contains(&key) {
                        return Err(key_error(
                            py,
                            STUDY,
                            &format!("random.{key}"),
                            "also varied by the grid",
                        ));
                    }
                    let ds = dist(py, &base_doc, &key, &v)?;
                    columns.push(key.clone());
                    random.push((key, ds));
                }
            }
            let samples: usize = match dget(d, "samples")? {
                Some(s) => s
                    .extract()
                    .map_err(|_| key_error(py, STUDY, "samples", "expected a whole number >= 1"))?,
                None => 1,
            };
            if samples == 0 {
                return Err(key_error(py, STUDY, "samples", "must be at least 1"));
            }
            if samples > 1 && random.is_empty() {
                return Err(key_error(
                    py,
                    STUDY,
                    "samples",
                    "more than one sample needs `random` values to draw",
                ));
            }
            let seed: u64 = match dget(d, "seed")? {
                Some(s) => s
                    .extract()
                    .map_err(|_| key_error(py, STUDY, "seed", "expected a whole number >= 0"))?,
                None => 1,
            };
            Points::Product {
                grid,
                random,
                samples,
                seed,
            }
        };
        Ok(Self {
            base,
            variants,
            columns,
            points,
        })
    }

    fn n_points(&self) -> usize {
        match &self.points {
            Points::List(l) => l.len(),
            Points::Product { grid, samples, .. } => {
                grid.iter().map(|(_, v)| v.len()).product::<usize>() * samples
            }
        }
    }

    fn runs(&self) -> usize {
        self.n_points() * self.variants.len()
    }

    /// The overrides of point `p` (computed from `p` alone, so any worker gets the same).
    fn point(&self, p: usize) -> Vec<(String, toml::Value)> {
        match &self.points {
            Points::List(l) => l[p].clone(),
            Points::Product {
                grid,
                random,
                samples,
                seed,
            } => {
                let mut out = Vec::new();
                let mut g = p / samples;
                let mut idx = vec![0; grid.len()];
                for (i, (_, vals)) in grid.iter().enumerate().rev() {
                    idx[i] = g % vals.len();
                    g /= vals.len();
                }
                for ((k, vals), i) in grid.iter().zip(idx) {
                    out.push((k.clone(), vals[i].clone()));
                }
                let mut rng = SplitMix64::new(seed.wrapping_add(p as u64));
                for (k, d) in random {
                    out.push((k.clone(), toml::Value::Float(d.draw(&mut rng))));
                }
                out
            }
        }
    }

    fn header(&self) -> Vec<String> {
        let mut h: Vec<String> = ["index", "point", "variant"].map(String::from).to_vec();
        h.extend(self.columns.iter().cloned());
        h.extend(["status", "status_t", "handovers", "handover_times"].map(String::from));
        for w in &self.base.windows {
            for m in STATE_METRICS {
                h.extend((1..=self.base.n).map(|j| format!("{}.{m}.x{j}", w.name)));
            }
            h.extend(SCALAR_METRICS.iter().map(|m| format!("{}.{m}", w.name)));
        }
        h.push("error".into());
        h
    }

    /// The row of run `i`.
    fn row(&self, i: usize) -> Row {
        let nv = self.variants.len();
        let (p, v) = (i / nv, i % nv);
        let ov = self.point(p);
        let values = self
            .columns
            .iter()
            .map(|c| ov.iter().find(|(k, _)| k == c).map(|(_, v)| v.clone()))
            .collect();
        let mut r = Row {
            index: i,
            point: p,
            variant: self.variants[v].clone(),
            values,
            status: "error".into(),
            status_t: None,
            handovers: Vec::new(),
            metrics: Vec::new(),
            error: String::new(),
        };
        let run = || -> Result<_, ScenarioError> {
            let sc = self.base.with_overrides(&ov)?;
            let var = Variant::parse(&sc, &self.variants[v])?;
            let res = run_variant(&var)?;
            Ok((var, res))
        };
        match run() {
            Err(e) => r.error = e.to_string(),
            Ok((var, res)) => {
                let (status, t) = (res.status.name(), res.status.t());
                // Times on the run's sample grid, as in runs.csv.
                let dt = var.scenario.simulation.dt;
                r.status = status.into();
                r.status_t = t.map(|t| on_grid(t, dt));
                r.handovers = res
                    .trace
                    .handovers()
                    .into_iter()
                    .map(|(t, reg)| (on_grid(t, dt), reg))
                    .collect();
                if res.status == RunStatus::Completed {
                    for w in &var.scenario.windows {
                        match metrics(&res.trace, w) {
                            Some(m) => r.metrics.extend(metric_values(&m.on_grid(dt), self.base.n)),
                            None => r
                                .metrics
                                .extend(std::iter::repeat_n(None, self.metrics_per_window())),
                        }
                    }
                }
            }
        }
        r
    }

    fn metrics_per_window(&self) -> usize {
        STATE_METRICS.len() * self.base.n + SCALAR_METRICS.len()
    }
}

/// The metric values of `m` in column order for `n` states (those of runs.csv: `+inf` for a
/// figure that is infinite, `None` for one without a value).
fn metric_values(m: &Metrics, n: usize) -> Vec<Option<f64>> {
    pwlctl_studies::study::results::metric_values(m, n)
}

/// One run of a study.
struct Row {
    index: usize,
    point: usize,
    variant: String,
    values: Vec<Option<toml::Value>>,
    status: String,
    status_t: Option<f64>,
    handovers: Vec<(f64, usize)>,
    metrics: Vec<Option<f64>>,
    error: String,
}

impl Row {
    fn to_py<'py>(&self, py: Python<'py>, metric_columns: usize) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        l.append(self.index)?;
        l.append(self.point)?;
        l.append(&self.variant)?;
        for v in &self.values {
            match v {
                Some(v) => l.append(toml_to_py(py, v)?)?,
                None => l.append(py.None())?,
            }
        }
        l.append(&self.status)?;
        l.append(self.status_t)?;
        l.append(self.handovers.len())?;
        let times: Vec<String> = self
            .handovers
            .iter()
            .map(|(t, reg)| format!("{}@{reg}", Num(*t)))
            .collect();
        l.append(times.join(";"))?;
        for k in 0..metric_columns {
            // NaN for a metric that does not exist (pandas' missing value for floats).
            let v = self.metrics.get(k).copied().flatten().unwrap_or(f64::NAN);
            l.append(v)?;
        }
        l.append(&self.error)?;
        Ok(l)
    }
}

/// The header and the number of runs of a study description (see `pwlctl.sweep`).
#[pyfunction]
pub fn sweep_plan<'py>(
    py: Python<'py>,
    study: &Bound<'py, PyDict>,
) -> PyResult<(Vec<String>, usize)> {
    let plan = Plan::parse(py, study)?;
    Ok((plan.header(), plan.runs()))
}

/// The rows of runs `indices` of a study description, computed in parallel with the GIL
/// released: a list of lists in the order of `sweep_plan`'s header.
#[pyfunction]
pub fn sweep_rows<'py>(
    py: Python<'py>,
    study: &Bound<'py, PyDict>,
    indices: Vec<usize>,
) -> PyResult<Bound<'py, PyList>> {
    let plan = Plan::parse(py, study)?;
    let runs = plan.runs();
    if let Some(bad) = indices.iter().find(|&&i| i >= runs) {
        return Err(pyo3::exceptions::PyIndexError::new_err(format!(
            "run {bad} is not a run of this study ({runs} runs)"
        )));
    }
    let rows: Vec<Row> = py.detach(|| indices.par_iter().map(|&i| plan.row(i)).collect());
    let mc = plan.base.windows.len() * plan.metrics_per_window();
    let out = PyList::empty(py);
    for r in &rows {
        out.append(r.to_py(py, mc)?)?;
    }
    Ok(out)
}

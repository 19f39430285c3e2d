//! The results of a study: the rows of `runs.csv` (written and read back exactly: shortest
//! round-trip numbers), and the summary of `study.json`.

use std::collections::BTreeMap;
use std::io::{Read, Write};

use serde::Serialize;

use super::draw::columns;
use super::spec::{Dist, Source, Study, Target};
use pwlctl_sim::metrics::{FigureStatus, Metrics};

/// The per-state metrics of a window, in column order.
pub const STATE_METRICS: [&str; 4] = ["mse", "iae", "ise", "itae"];
/// The scalar metrics of a window, in column order (after the per-state ones).
pub const SCALAR_METRICS: [&str; 8] = [
    "rise_time",
    "settling_time",
    "overshoot",
    "steady_state_error",
    "control_effort",
    "max_abs_u",
    "region_changes",
    "stage_changes",
];

/// One row of runs.csv: one run (a point and a variant).
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    /// Run index (`point * variants + variant`).
    pub index: usize,
    /// Point index.
    pub point: usize,
    /// The variant's label.
    pub variant: String,
    /// The varied values, one cell per column of [`Study::columns`] (as applied).
    pub values: Vec<String>,
    /// `completed`, `diverged`, `outside_partition`, `step_size_underflow`, or `error` (the
    /// scenario rejected the point's values or the run could not start).
    pub status: String,
    /// When the run ended early, the time (s).
    pub status_t: Option<f64>,
    /// Hand-overs `(t, region)`.
    pub handovers: Vec<(f64, usize)>,
    /// Every metric of every window ([`Study::metric_columns`]); empty unless completed.
    pub metrics: Vec<Option<f64>>,
    /// The error message of an `error` row.
    pub error: String,
}

impl RunRow {
    /// Whether the run reached the horizon.
    pub fn completed(&self) -> bool {
        self.status == "completed"
    }
}

/// A step-response figure as a cell value: its value, `+inf` when it is infinite (not reached,
/// not settled: `inf` in runs.csv), `None` when there is no value (no step, not computed: an
/// empty cell).
pub fn figure_value(v: Option<f64>, st: FigureStatus) -> Option<f64> {
    match (v, st) {
        (Some(v), _) => Some(v),
        (None, FigureStatus::NotReached | FigureStatus::NotSettled) => Some(f64::INFINITY),
        (None, _) => None,
    }
}

/// The metric values of `m` in column order for `n` states.
pub fn metric_values(m: &Metrics, n: usize) -> Vec<Option<f64>> {
    let mut out = Vec::new();
    for v in [&m.mse, &m.iae, &m.ise, &m.itae] {
        out.extend((0..n).map(|j| v.get(j).copied()));
    }
    out.extend([
        figure_value(m.rise_time, m.rise_time_status),
        figure_value(m.settling_time, m.settling_time_status),
        m.overshoot,
        Some(m.steady_state_error),
        Some(m.control_effort),
        Some(m.max_abs_u),
        Some(m.region_changes.len() as f64),
        Some(m.stage_changes.len() as f64),
    ]);
    out
}

/// How a column of runs.csv prints its numbers: one format per column, every one read back
/// exactly.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellFormat {
    /// A time or duration (s) on the sample grid, positional (`0.35`, `20.01`); `inf` for a
    /// step-response figure that is infinite.
    Time,
    /// A count, as a whole number (`3`).
    Count,
    /// Any other value, shortest round-trip scientific notation (`9.55e-6`, `1.5e0`, `0e0`).
    Scientific,
}

impl CellFormat {
    /// The format of the metric `m` (a name of [`STATE_METRICS`] or [`SCALAR_METRICS`]).
    pub fn of_metric(m: &str) -> Self {
        match m {
            "rise_time" | "settling_time" => Self::Time,
            "region_changes" | "stage_changes" => Self::Count,
            _ => Self::Scientific,
        }
    }

    /// `v` in this format, an empty cell for `None`.
    pub fn cell(self, v: Option<f64>) -> String {
        match v {
            None => String::new(),
            Some(x) if !x.is_finite() => format!("{x}"),
            Some(x) => match self {
                // Rust's `Display` of an f64 is positional and shortest round-trip.
                Self::Time => format!("{x}"),
                Self::Count if x.fract().abs() < f64::EPSILON && x.abs() < 9.0e15 => {
                    format!("{}", x as i64)
                }
                Self::Count | Self::Scientific => format!("{x:e}"),
            },
        }
    }
}

impl Study {
    /// The key paths of the varied values (runs.csv columns after `variant`).
    pub fn columns(&self) -> Vec<String> {
        columns(self)
    }

    /// The base scenario's window names (`all` first).
    pub fn window_names(&self) -> Vec<String> {
        self.base.windows.iter().map(|w| w.name.clone()).collect()
    }

    /// Metric columns per window.
    pub fn metrics_per_window(&self) -> usize {
        STATE_METRICS.len() * self.base.n + SCALAR_METRICS.len()
    }

    /// The metric columns: `WINDOW.METRIC.xJ` for the per-state metrics, `WINDOW.METRIC` for the
    /// others, window by window.
    pub fn metric_columns(&self) -> Vec<String> {
        let mut out = Vec::new();
        for w in self.window_names() {
            for m in STATE_METRICS {
                out.extend((1..=self.base.n).map(|j| format!("{w}.{m}.x{j}")));
            }
            out.extend(SCALAR_METRICS.iter().map(|m| format!("{w}.{m}")));
        }
        out
    }

    /// The number format of each metric column ([`Self::metric_columns`]).
    pub fn metric_formats(&self) -> Vec<CellFormat> {
        let mut out = Vec::new();
        for _ in self.window_names() {
            for m in STATE_METRICS {
                out.extend((0..self.base.n).map(|_| CellFormat::of_metric(m)));
            }
            out.extend(SCALAR_METRICS.iter().map(|m| CellFormat::of_metric(m)));
        }
        out
    }

    /// The header of runs.csv.
    pub fn header(&self) -> Vec<String> {
        let mut h: Vec<String> = ["index", "point", "variant"].map(String::from).to_vec();
        h.extend(self.columns());
        h.extend(["status", "status_t", "handovers", "handover_times"].map(String::from));
        h.extend(self.metric_columns());
        h.push("error".into());
        h
    }

    /// The columns of the ranking metric (`WINDOW.METRIC.xJ` for every state).
    pub fn rank_columns(&self) -> Vec<usize> {
        let names = self.metric_columns();
        (1..=self.base.n)
            .filter_map(|j| {
                let c = format!("{}.{}.x{j}", self.window, self.metric);
                names.iter().position(|n| *n == c)
            })
            .collect()
    }
}

/// Writes runs.csv (header and rows, in the order given).
///
/// # Errors
/// An I/O or CSV error.
pub fn write_csv<W: Write>(st: &Study, rows: &[RunRow], w: W) -> Result<(), csv::Error> {
    let mut wr = csv::Writer::from_writer(w);
    wr.write_record(st.header())?;
    let formats = st.metric_formats();
    for r in rows {
        let mut rec = vec![r.index.to_string(), r.point.to_string(), r.variant.clone()];
        rec.extend(r.values.iter().cloned());
        rec.push(r.status.clone());
        rec.push(CellFormat::Time.cell(r.status_t));
        rec.push(r.handovers.len().to_string());
        rec.push(
            r.handovers
                .iter()
                .map(|(t, reg)| format!("{t}@{reg}"))
                .collect::<Vec<_>>()
                .join(";"),
        );
        rec.extend(r.metrics.iter().zip(&formats).map(|(m, f)| f.cell(*m)));
        rec.push(r.error.clone());
        wr.write_record(&rec)?;
    }
    wr.flush()?;
    Ok(())
}

/// Reads runs.csv written for `st`.
///
/// # Errors
/// A message naming the line and column when the header is not this study's or a cell does not
/// parse.
pub fn read_csv<R: Read>(st: &Study, r: R) -> Result<Vec<RunRow>, String> {
    let mut rd = csv::Reader::from_reader(r);
    let header: Vec<String> = rd
        .headers()
        .map_err(|e| e.to_string())?
        .iter()
        .map(str::to_string)
        .collect();
    let want = st.header();
    if header != want {
        return Err(
            "its header is not the one of this study (another study, or another version of it)"
                .into(),
        );
    }
    let nc = st.columns().len();
    let nm = st.metric_columns().len();
    let mut rows = Vec::new();
    for (line, rec) in rd.records().enumerate() {
        let rec = rec.map_err(|e| e.to_string())?;
        let line = line + 2;
        let cell = |k: usize| rec.get(k).unwrap_or("");
        let bad = |k: usize, what: &str| {
            format!(
                "line {line}, column `{}`: {what}, found `{}`",
                want.get(k).map_or("?", String::as_str),
                cell(k)
            )
        };
        let uint = |k: usize| {
            cell(k)
                .parse::<usize>()
                .map_err(|_| bad(k, "not a whole number"))
        };
        let float = |k: usize| -> Result<Option<f64>, String> {
            let c = cell(k);
            if c.is_empty() {
                Ok(None)
            } else {
                c.parse::<f64>()
                    .map(Some)
                    .map_err(|_| bad(k, "not a number"))
            }
        };
        let s = 3 + nc;
        let mut handovers = Vec::new();
        for h in cell(s + 3).split(';').filter(|h| !h.is_empty()) {
            let (t, reg) = h
                .split_once('@')
                .ok_or_else(|| bad(s + 3, "not TIME@REGION;..."))?;
            let t = t
                .parse::<f64>()
                .map_err(|_| bad(s + 3, "not TIME@REGION;..."))?;
            let reg = reg
                .parse::<usize>()
                .map_err(|_| bad(s + 3, "not TIME@REGION;..."))?;
            handovers.push((t, reg));
        }
        let metrics = (0..nm)
            .map(|k| float(s + 4 + k))
            .collect::<Result<Vec<_>, _>>()?;
        rows.push(RunRow {
            index: uint(0)?,
            point: uint(1)?,
            variant: cell(2).to_string(),
            values: (3..3 + nc).map(|k| cell(k).to_string()).collect(),
            status: cell(s).to_string(),
            status_t: float(s + 1)?,
            handovers,
            metrics,
            error: cell(s + 4 + nm).to_string(),
        });
    }
    Ok(rows)
}

/// Order statistics of one metric over a variant's completed runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stats {
    /// The column.
    pub column: String,
    /// Number of finite values.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Smallest.
    pub min: f64,
    /// 5 % quantile.
    pub q05: f64,
    /// 25 % quantile.
    pub q25: f64,
    /// Median.
    pub median: f64,
    /// 75 % quantile.
    pub q75: f64,
    /// 95 % quantile.
    pub q95: f64,
    /// Largest.
    pub max: f64,
}

/// The `q` quantile of sorted finite values by linear interpolation between order statistics
/// (Hyndman & Fan type 7, the default of R and NumPy): position `q (n - 1)`. NaN when empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = q * (sorted.len() - 1) as f64;
    let lo = h.floor() as usize;
    let hi = h.ceil() as usize;
    let (a, b) = (sorted[lo], sorted[hi.min(sorted.len() - 1)]);
    let f = h - lo as f64;
    // `(1 - f) a + f b`: exact at the order statistics, and `(a + b) / 2` at the median of an
    // even count (scaling by 1/2 is exact).
    if lo == hi { a } else { (1.0 - f) * a + f * b }
}

/// The statistics of `values` (non-finite ones ignored).
pub fn stats(column: &str, values: impl Iterator<Item = f64>) -> Stats {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Stats {
        column: column.to_string(),
        n,
        mean: if n == 0 {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / n as f64
        },
        min: v.first().copied().unwrap_or(f64::NAN),
        q05: quantile(&v, 0.05),
        q25: quantile(&v, 0.25),
        median: quantile(&v, 0.5),
        q75: quantile(&v, 0.75),
        q95: quantile(&v, 0.95),
        max: v.last().copied().unwrap_or(f64::NAN),
    }
}

/// One run picked out by the ranking metric.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pick {
    /// Run index.
    pub index: usize,
    /// Its score: the ranking metric summed over the states.
    pub score: f64,
}

/// A variant's summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VariantSummary {
    /// Its label.
    pub variant: String,
    /// Runs present.
    pub runs: usize,
    /// Runs that completed.
    pub completed: usize,
    /// Runs that diverged, left the partition, stalled, or could not be built (`error`).
    pub failures: usize,
    /// Of which `error` (the scenario rejected the point's values).
    pub errors: usize,
    /// Points at which it beat every other variant on the ranking metric of every state
    /// (a smaller value than each other variant's, or the other did not complete).
    pub wins: usize,
    /// The completed run with the smallest score.
    pub best: Option<Pick>,
    /// The completed run with the largest score.
    pub worst: Option<Pick>,
    /// Statistics of every metric column over its completed runs.
    pub metrics: Vec<Stats>,
}

/// The summary of study.json.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The study's name.
    pub name: String,
    /// The study file.
    pub study_file: String,
    /// The base scenario file.
    pub scenario: String,
    /// Fingerprint of the study and scenario files.
    pub fingerprint: String,
    /// The seed.
    pub seed: u64,
    /// The shard (`K/N`) these rows are, when not the whole study.
    pub shard: Option<String>,
    /// Grid axis lengths.
    pub grid: Vec<usize>,
    /// Samples per grid point.
    pub samples: usize,
    /// Points.
    pub points: usize,
    /// Runs of the whole study.
    pub runs_total: usize,
    /// Runs present here.
    pub runs: usize,
    /// The ranking metric and window (`all.mse`).
    pub rank: String,
    /// The parameters: name, kind, key paths, and the grid values or the distribution.
    pub params: Vec<serde_json::Value>,
    /// Per variant.
    pub variants: Vec<VariantSummary>,
    /// Where it comes from: the base scenario and the study file with their SHA-256, the
    /// solver, `dt`, ... (the command line is filled in by the CLI).
    pub provenance: crate::output::Provenance,
}

fn param_json(p: &super::spec::Param) -> serde_json::Value {
    let keys: Vec<String> = match &p.target {
        Target::Keys(k) => k.clone(),
        Target::PlantLastRow => vec!["plant last row (resolved matrices)".into()],
    };
    let (kind, detail) = match &p.source {
        Source::Grid(v) => (
            "grid",
            serde_json::Value::from(v.iter().map(super::exec::value_cell).collect::<Vec<_>>()),
        ),
        Source::Random(d) => (
            "random",
            match *d {
                Dist::Uniform { lo, hi } => serde_json::json!({ "uniform": [lo, hi] }),
                Dist::Normal { mean, sd } => serde_json::json!({ "normal": [mean, sd] }),
                Dist::LogNormal { mu, sigma } => serde_json::json!({ "lognormal": [mu, sigma] }),
                Dist::Percent { frac } => serde_json::json!({ "percent": 100.0 * frac }),
            },
        ),
    };
    serde_json::json!({ "name": p.name, "kind": kind, "keys": keys, "values": detail })
}

/// The variant that beat every other variant at one point (`rows`: that point's rows, one per
/// variant) on the ranking metric of every state: a smaller value than each other variant's, or
/// the other did not complete. `None` with fewer than two variants, a point not complete, or no
/// such variant.
pub fn winner(st: &Study, rows: &[&RunRow]) -> Option<usize> {
    let nv = st.variants.len();
    if nv < 2 || rows.len() != nv {
        return None;
    }
    let mut rs = rows.to_vec();
    rs.sort_by_key(|r| r.index);
    let rank = st.rank_columns();
    (0..nv).find(|&i| {
        (0..nv).filter(|&o| o != i).all(|o| {
            rank.iter().all(|&k| {
                let a = if rs[i].completed() {
                    rs[i].metrics[k]
                } else {
                    None
                };
                let b = if rs[o].completed() {
                    rs[o].metrics[k]
                } else {
                    None
                };
                match (a, b) {
                    (Some(a), Some(b)) if a.is_finite() && b.is_finite() => a < b,
                    (Some(a), _) => a.is_finite(),
                    (None, _) => false,
                }
            })
        })
    })
}

/// The summary of `rows` (any subset of the study's runs, in any order).
pub fn summarize(st: &Study, rows: &[RunRow], shard: Option<String>) -> Summary {
    let nv = st.variants.len();
    let rank = st.rank_columns();
    let score = |r: &RunRow| -> Option<f64> {
        let s: f64 = rank.iter().map(|&k| r.metrics[k].unwrap_or(f64::NAN)).sum();
        (r.completed() && s.is_finite()).then_some(s)
    };
    let mut by_point: BTreeMap<usize, Vec<&RunRow>> = BTreeMap::new();
    for r in rows {
        by_point.entry(r.point).or_default().push(r);
    }
    let mut wins = vec![0usize; nv];
    for rs in by_point.values() {
        if let Some(w) = winner(st, rs) {
            wins[w] += 1;
        }
    }
    let names = st.metric_columns();
    let variants = st
        .variants
        .iter()
        .enumerate()
        .map(|(v, var)| {
            let mine: Vec<&RunRow> = rows.iter().filter(|r| r.index % nv == v).collect();
            let done: Vec<&RunRow> = mine.iter().copied().filter(|r| r.completed()).collect();
            let scored: Vec<Pick> = done
                .iter()
                .filter_map(|r| {
                    score(r).map(|s| Pick {
                        index: r.index,
                        score: s,
                    })
                })
                .collect();
            let best = scored
                .iter()
                .copied()
                .min_by(|a, b| a.score.total_cmp(&b.score).then(a.index.cmp(&b.index)));
            let worst = scored
                .iter()
                .copied()
                .max_by(|a, b| a.score.total_cmp(&b.score).then(b.index.cmp(&a.index)));
            VariantSummary {
                variant: var.label.clone(),
                runs: mine.len(),
                completed: done.len(),
                failures: mine.len() - done.len(),
                errors: mine.iter().filter(|r| r.status == "error").count(),
                wins: wins[v],
                best,
                worst,
                metrics: names
                    .iter()
                    .enumerate()
                    .map(|(k, c)| stats(c, done.iter().filter_map(|r| r.metrics[k])))
                    .collect(),
            }
        })
        .collect();
    Summary {
        name: st.name.clone(),
        study_file: st.file.clone(),
        scenario: st.scenario_path.display().to_string(),
        fingerprint: st.fingerprint.clone(),
        seed: st.seed,
        shard,
        grid: st.grid_shape(),
        samples: st.samples,
        points: st.points(),
        runs_total: st.runs(),
        runs: rows.len(),
        rank: format!("{}.{}", st.window, st.metric),
        params: st.params.iter().map(param_json).collect(),
        variants,
        provenance: {
            // A robustness preset's "study file" is a description, not a file.
            let p = crate::output::Provenance::of(&st.base, None);
            if std::path::Path::new(&st.file).is_file() {
                p.with_study(&st.file)
            } else {
                p
            }
        },
    }
}

/// Joins the rows of several shards: sorted by index, each index once.
///
/// # Errors
/// A message naming an index given twice, or the runs missing when `complete` is required.
pub fn join(st: &Study, parts: Vec<Vec<RunRow>>, complete: bool) -> Result<Vec<RunRow>, String> {
    let mut rows: Vec<RunRow> = parts.into_iter().flatten().collect();
    rows.sort_by_key(|r| r.index);
    if let Some(w) = rows.windows(2).find(|w| w[0].index == w[1].index) {
        return Err(format!("run {} is in two shards", w[0].index));
    }
    if let Some(r) = rows.iter().find(|r| r.index >= st.runs()) {
        return Err(format!(
            "run {} is not a run of this study ({} runs)",
            r.index,
            st.runs()
        ));
    }
    if complete && rows.len() != st.runs() {
        let first = (0..st.runs())
            .find(|i| rows.get(*i).is_none_or(|r| r.index != *i))
            .unwrap_or(0);
        return Err(format!(
            "{} of {} runs are missing (the first is run {first}, shard {first} mod N): merge every shard",
            st.runs() - rows.len(),
            st.runs()
        ));
    }
    Ok(rows)
}

//! Running the runs of a study: one by index (reproducible from the index alone), or many in
//! parallel on a rayon pool.

use std::borrow::Cow;

use toml::Value;

use super::draw::{perturb_last_row, perturb_last_row_into};
use super::results::{RunRow, metric_values};
use super::spec::Study;
use pwlctl_sim::format::Grid;
use pwlctl_sim::metrics::{Metrics, OnlineRun, metrics};
use pwlctl_sim::runner;
use pwlctl_sim::scenario::{ControllerKind, Edit, Scenario, ScenarioError};
use pwlctl_sim::solver::{RunResult, RunStatus};
use pwlctl_sim::trace::Num;

/// One run of a study, with its scenario and result when they could be built.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Its row of runs.csv.
    pub row: RunRow,
    /// The scenario it ran (the variant's, with the point's values).
    pub scenario: Option<Scenario>,
    /// The controller kind.
    pub kind: ControllerKind,
    /// The run (`None` when the scenario could not be built or the run failed to start).
    pub result: Option<RunResult>,
}

/// A cell of runs.csv for a varied value.
pub fn value_cell(v: &Value) -> String {
    match v {
        Value::Float(f) => Num(*f).to_string(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// What every row of a study has the same: the number of value cells and of metric cells, and
/// the windows in column order.
#[derive(Debug)]
struct Layout {
    ncols: usize,
    nmet: usize,
    windows: Vec<String>,
}

/// The variants' scenarios of the runs one thread runs (by variant index, copied once each),
/// which a run whose point edits no key takes as they are ([`Study::scenario_in`]).
#[derive(Debug, Default)]
struct RunCache {
    scenarios: Vec<Option<Scenario>>,
    /// The sample grid of the last run's `dt` (its bits) for the row's times.
    grid: Option<(u64, Grid)>,
}

/// `Grid::new(dt)`, found again only when `dt` is not that of `last` (its bits and grid).
fn grid_of(last: &mut Option<(u64, Grid)>, dt: f64) -> Grid {
    match *last {
        Some((bits, g)) if bits == dt.to_bits() => g,
        _ => {
            let g = Grid::new(dt);
            *last = Some((dt.to_bits(), g));
            g
        }
    }
}

fn status_of(s: &RunStatus) -> (&'static str, Option<f64>) {
    (s.name(), s.t())
}

impl Study {
    /// An error about this study's file.
    pub fn error(&self, key: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
        ScenarioError {
            file: self.file.clone(),
            key: key.into(),
            reason: reason.into(),
        }
    }

    fn check_index(&self, i: usize) -> Result<(), ScenarioError> {
        if i < self.runs() {
            Ok(())
        } else {
            Err(self.error(
                "index",
                format!(
                    "run {i} does not exist: the study has runs 0 to {}",
                    self.runs().saturating_sub(1)
                ),
            ))
        }
    }

    /// The scenario of run `i` and the cells of its varied values (by [`Study::columns`]).
    /// The point's key edits are applied to the variant's file (so they override the variant's
    /// own settings); a plant-last-row perturbation is then applied to the resolved plant.
    ///
    /// # Errors
    /// A [`ScenarioError`] for an index out of range or a value the scenario rejects.
    pub fn scenario_of(
        &self,
        i: usize,
    ) -> Result<(Scenario, ControllerKind, Vec<String>), ScenarioError> {
        self.check_index(i)?;
        let nv = self.variants.len();
        let (pv, mut rng) = self.point(i / nv);
        let v = &self.variants[i % nv];
        let mut cells: Vec<String> = pv.edits.iter().map(|(_, v)| value_cell(v)).collect();
        // Without edits the variant's scenario is taken as it is: resolving its file again
        // gives the same scenario (tests/study.rs checks it), at the cost of a TOML round trip
        // and a resolution per run.
        let mut sc = if pv.edits.is_empty() {
            v.scenario.clone()
        } else {
            v.scenario.with_overrides(&pv.edits)?
        };
        if let Some(frac) = pv.last_row {
            let pwl = sc.pwl("a perturbation of the plant matrices (`matrix = \"last_row\"`)")?;
            let (plant, vals) = perturb_last_row(pwl, frac, &mut rng);
            sc.plant = pwlctl_sim::plant::PlantModel::Pwl(plant);
            cells.extend(vals.iter().map(|(_, x)| Num(*x).to_string()));
        }
        Ok((sc, v.kind, cells))
    }

    /// [`Self::scenario_of`] without a copy of the scenario where the point edits no key: the
    /// variant's scenario kept in `cache` (by variant index, copied there once each), its plant's last
    /// rows written in place for a perturbed plant ([`perturb_last_row_into`]: the same values,
    /// bit for bit, as [`perturb_last_row`] gives). A point that edits keys gets its own
    /// scenario, as from [`Self::scenario_of`].
    ///
    /// # Errors
    /// As [`Self::scenario_of`].
    fn scenario_in<'c>(
        &self,
        i: usize,
        cache: &'c mut Vec<Option<Scenario>>,
    ) -> Result<(Cow<'c, Scenario>, ControllerKind, Vec<String>), ScenarioError> {
        self.check_index(i)?;
        let nv = self.variants.len();
        let (pv, mut rng) = self.point(i / nv);
        if !pv.edits.is_empty() {
            let (sc, kind, cells) = self.scenario_of(i)?;
            return Ok((Cow::Owned(sc), kind, cells));
        }
        let v = &self.variants[i % nv];
        if cache.len() < nv {
            cache.resize_with(nv, || None);
        }
        let sc = cache[i % nv].get_or_insert_with(|| v.scenario.clone());
        let mut cells = Vec::new();
        if let Some(frac) = pv.last_row {
            let what = "a perturbation of the plant matrices (`matrix = \"last_row\"`)";
            let base = v.scenario.pwl(what)?;
            if let pwlctl_sim::plant::PlantModel::Pwl(out) = &mut sc.plant {
                perturb_last_row_into(out, base, frac, &mut rng, |_, _, x| {
                    cells.push(Num(x).to_string());
                });
            } else {
                // Not reached: the cached scenario is a copy of the variant's, whose plant is
                // piecewise-linear (`base`); its own error all the same.
                sc.pwl(what)?;
            }
        }
        Ok((Cow::Borrowed(sc), v.kind, cells))
    }

    /// Run `i` as a scenario file of its own (TOML text): the variant's file with the point's
    /// values and `controller.kind` set to the variant's kind; a perturbed plant is written as a
    /// `matrices` plant holding the perturbed matrices.
    ///
    /// # Errors
    /// As [`Self::scenario_of`].
    pub fn export_scenario(&self, i: usize) -> Result<String, ScenarioError> {
        let (sc, kind, _) = self.scenario_of(i)?;
        let nv = self.variants.len();
        let (pv, _) = self.point(i / nv);
        let mut edits: Vec<Edit> = pv
            .edits
            .iter()
            .map(|(k, v)| Edit::Set(k.clone(), v.clone()))
            .collect();
        edits.push(Edit::Set(
            "controller.kind".into(),
            Value::String(kind.as_str().into()),
        ));
        if pv.last_row.is_some() {
            let row = |v: &[f64]| Value::Array(v.iter().copied().map(Value::Float).collect());
            let pwl = sc.pwl("the export of a perturbed plant")?;
            let regions = (0..pwl.a.len())
                .map(|r| {
                    let a = &pwl.a[r];
                    let mut t = toml::Table::new();
                    t.insert(
                        "a".into(),
                        Value::Array(
                            (0..a.nrows())
                                .map(|k| row(&a.row(k).iter().copied().collect::<Vec<_>>()))
                                .collect(),
                        ),
                    );
                    t.insert("b".into(), row(pwl.b[r].as_slice()));
                    t.insert("c".into(), row(pwl.c[r].as_slice()));
                    Value::Table(t)
                })
                .collect();
            let mut plant = toml::Table::new();
            plant.insert("kind".into(), Value::String("matrices".into()));
            plant.insert("region".into(), Value::Array(regions));
            edits.push(Edit::Set("plant".into(), Value::Table(plant)));
        }
        let base = &self.variants[i % nv].scenario;
        let out = base.edited(&edits)?;
        let text = out.to_toml()?;
        Ok(format!(
            "# Run {i} of study {} (variant `{}`), exported by pwlctl sweep.\n{text}",
            self.file,
            self.variants[i % nv].label
        ))
    }

    /// Runs run `i`; `keep` keeps the scenario and the trace. A scenario the point's values
    /// make invalid, or a run that cannot start, is recorded in the row (status `error`), not
    /// returned as an error.
    ///
    /// # Errors
    /// A [`ScenarioError`] for an index out of range only.
    pub fn run_index(&self, i: usize, keep: bool) -> Result<Outcome, ScenarioError> {
        self.run_index_in(i, keep, &self.layout(), None)
    }

    /// The shape of a row, the same for every run: computed once per [`Self::run_many`].
    fn layout(&self) -> Layout {
        Layout {
            ncols: self.columns().len(),
            nmet: self.metric_columns().len(),
            windows: self.window_names(),
        }
    }

    /// [`Self::run_index`] with the row's shape given, and the variants' scenarios taken from
    /// `cache` where given and `keep` is not ([`Self::scenario_in`]).
    fn run_index_in(
        &self,
        i: usize,
        keep: bool,
        lay: &Layout,
        cache: Option<&mut RunCache>,
    ) -> Result<Outcome, ScenarioError> {
        self.check_index(i)?;
        let nv = self.variants.len();
        let v = &self.variants[i % nv];
        let mut row = RunRow {
            index: i,
            point: i / nv,
            variant: v.label.clone(),
            values: vec![String::new(); lay.ncols],
            status: "error".into(),
            status_t: None,
            handovers: vec![],
            metrics: vec![None; lay.nmet],
            error: String::new(),
        };
        // The scenarios and the grid borrowed apart: the run's scenario may be the cache's.
        let (scenarios, grids) = match cache {
            Some(RunCache { scenarios, grid }) => (Some(scenarios), Some(grid)),
            None => (None, None),
        };
        let got = match scenarios {
            Some(cache) if !keep => self.scenario_in(i, cache),
            _ => self
                .scenario_of(i)
                .map(|(sc, kind, cells)| (Cow::Owned(sc), kind, cells)),
        };
        let (sc, kind, cells) = match got {
            Ok(x) => x,
            Err(e) => {
                // Record the values the point asked for even though they were rejected.
                let (pv, _) = self.point(i / nv);
                for (c, (_, val)) in row.values.iter_mut().zip(&pv.edits) {
                    *c = value_cell(val);
                }
                row.error = e.to_string();
                return Ok(Outcome {
                    row,
                    scenario: None,
                    kind: v.kind,
                    result: None,
                });
            }
        };
        for (c, x) in row.values.iter_mut().zip(cells) {
            *c = x;
        }
        // Without `keep`, the run records only what the row needs (the metrics online, the
        // columns of the step-response figures, the hand-overs), not a whole trace: the same
        // numbers, bit for bit (tests/study.rs compares the two).
        let (status, handovers, window_metrics, result) = if keep {
            let result = match runner::run(&sc, kind) {
                Ok(r) => r,
                Err(e) => {
                    row.error = e.to_string();
                    return Ok(Outcome {
                        row,
                        scenario: Some(sc.into_owned()),
                        kind,
                        result: None,
                    });
                }
            };
            let m: Vec<Metrics> = sc
                .windows
                .iter()
                .filter_map(|w| metrics(&result.trace, w))
                .collect();
            (
                result.status.clone(),
                result.trace.handovers(),
                m,
                Some(result),
            )
        } else {
            let mut rec = OnlineRun::new(sc.n, &sc.windows, sc.simulation.steps + 1);
            let end = match runner::run_online(&sc, kind, &mut rec) {
                Ok(end) => end,
                Err(e) => {
                    row.error = e.to_string();
                    return Ok(Outcome {
                        row,
                        scenario: None,
                        kind,
                        result: None,
                    });
                }
            };
            let (window_metrics, handovers) = rec.finish();
            (end.status, handovers, window_metrics, None)
        };
        let (name, t) = status_of(&status);
        // Times on this run's sample grid (a point may change `simulation.dt`).
        let dt = sc.simulation.dt;
        row.status = name.into();
        let grid = match grids {
            Some(g) => grid_of(g, dt),
            None => Grid::new(dt),
        };
        row.status_t = t.map(|t| grid.snap(t));
        row.handovers = handovers
            .into_iter()
            .map(|(t, r)| (grid.snap(t), r))
            .collect();
        if status == RunStatus::Completed {
            let mut k = 0;
            for name in &lay.windows {
                let m = window_metrics.iter().find(|m| m.window == *name);
                let vals = match m {
                    Some(m) => metric_values(&m.clone().on(&grid), self.base.n),
                    None => vec![None; self.metrics_per_window()],
                };
                for x in vals {
                    if let Some(c) = row.metrics.get_mut(k) {
                        *c = x;
                    }
                    k += 1;
                }
            }
        }
        Ok(Outcome {
            row,
            scenario: keep.then(|| sc.into_owned()),
            kind,
            result,
        })
    }

    /// Runs the runs `indices` on `jobs` threads (all cores when `None`), calling `tick` after
    /// each; the rows come back in the order of `indices`, whatever the order of execution.
    ///
    /// # Errors
    /// A [`ScenarioError`] for an index out of range or a thread pool that cannot start.
    pub fn run_many(
        &self,
        indices: &[usize],
        jobs: Option<usize>,
        tick: &(dyn Fn() + Sync),
    ) -> Result<Vec<RunRow>, ScenarioError> {
        use rayon::prelude::*;
        if let Some(&i) = indices.iter().find(|&&i| i >= self.runs()) {
            self.check_index(i)?;
        }
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(j) = jobs {
            if j == 0 {
                return Err(self.error("--jobs", "must be at least 1"));
            }
            b = b.num_threads(j);
        }
        let pool = b
            .build()
            .map_err(|e| self.error("--jobs", format!("cannot start the threads: {e}")))?;
        let lay = self.layout();
        pool.install(|| {
            indices
                .par_iter()
                .map_init(RunCache::default, |cache, &i| {
                    let r = self
                        .run_index_in(i, false, &lay, Some(cache))
                        .map(|o| o.row);
                    tick();
                    r
                })
                .collect()
        })
    }
}

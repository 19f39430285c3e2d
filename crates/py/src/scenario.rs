//! `pwlctl.Scenario` and `pwlctl.RunResult`.

use std::path::{Path, PathBuf};

use numpy::{PyArray1, PyArray2};
use pyo3::IntoPyObjectExt;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use pwlctl_sim::metrics::{Window, metrics};
use pwlctl_sim::runner;
use pwlctl_sim::scenario::{ControllerKind, Edit, Scenario};
use pwlctl_sim::solver::RunResult;
use pwlctl_sim::trace::{Signal, Trace};

use crate::convert::{json_to_py, py_to_toml, toml_to_py};
use crate::{RunError, key_error, py_repr, python_call, scenario_error};

/// The controller kind named `name` (`pid`, `mrac`, `switch`), or the scenario's own.
pub(crate) fn kind_of(
    py: Python<'_>,
    sc: &Scenario,
    name: Option<&str>,
) -> PyResult<ControllerKind> {
    match name {
        None => Ok(sc.controller.kind),
        Some(s) => s
            .parse::<ControllerKind>()
            .map_err(|e| key_error(py, &sc.file, "controller", &e)),
    }
}

/// The optional trace signals named in `signals` (`"all"` for every one).
pub(crate) fn signals_of(
    py: Python<'_>,
    sc: &Scenario,
    signals: Option<&Bound<'_, PyAny>>,
) -> PyResult<Vec<Signal>> {
    let Some(obj) = signals else {
        return Ok(Vec::new());
    };
    if let Ok(s) = obj.extract::<String>() {
        if s == "all" {
            return Ok(Signal::ALL.to_vec());
        }
        return Signal::from_name(&s)
            .map(|x| vec![x])
            .ok_or_else(|| key_error(py, &sc.file, "signals", &unknown_signal(&s)));
    }
    let names: Vec<String> = obj.extract().map_err(|_| {
        key_error(
            py,
            &sc.file,
            "signals",
            "expected a list of signal names or \"all\"",
        )
    })?;
    names
        .iter()
        .map(|s| {
            Signal::from_name(s)
                .ok_or_else(|| key_error(py, &sc.file, "signals", &unknown_signal(s)))
        })
        .collect()
}

fn unknown_signal(s: &str) -> String {
    let known: Vec<&str> = Signal::ALL.iter().map(|x| x.name()).collect();
    format!("unknown signal `{s}` (one of {})", known.join(", "))
}

/// A validated scenario: the TOML file of `docs/scenario-format.md`, every default applied.
///
/// Build one with `Scenario.from_file(path)`, `Scenario.from_toml(text)` or
/// `Scenario.from_dict(d)`; derive variants with `with_overrides({"simulation.dt": 0.005})`.
#[pyclass(module = "pwlctl._pwlctl", name = "Scenario", frozen)]
#[derive(Clone)]
pub struct PyScenario {
    pub(crate) inner: Scenario,
}

#[pymethods]
impl PyScenario {
    /// Reads and validates a scenario file (relative CSV paths resolve against its folder).
    /// `check=False` skips building the controllers (as `pwlctl analyze` does, so that an
    /// unstable reference model gets an analysis instead of an error).
    #[staticmethod]
    #[pyo3(signature = (path, check=true))]
    fn from_file(py: Python<'_>, path: PathBuf, check: bool) -> PyResult<Self> {
        let sc = Scenario::load(&path).map_err(|e| scenario_error(py, &e))?;
        if check {
            sc.check().map_err(|e| scenario_error(py, &e))?;
        }
        Ok(Self { inner: sc })
    }

    /// Parses and validates scenario text; `base` is the folder relative CSV paths resolve
    /// against, `file` the name errors give; `check` as for `from_file`.
    #[staticmethod]
    #[pyo3(signature = (text, base=None, file="<string>", check=true))]
    fn from_toml(
        py: Python<'_>,
        text: &str,
        base: Option<PathBuf>,
        file: &str,
        check: bool,
    ) -> PyResult<Self> {
        let sc =
            Scenario::from_text(text, file, base.as_deref()).map_err(|e| scenario_error(py, &e))?;
        if check {
            sc.check().map_err(|e| scenario_error(py, &e))?;
        }
        Ok(Self { inner: sc })
    }

    /// A scenario from a dict with the schema of the TOML file (nested dicts for tables, lists
    /// of dicts for arrays of tables; `None` values are left out); `check` as for `from_file`.
    #[staticmethod]
    #[pyo3(signature = (d, base=None, check=true))]
    fn from_dict(
        py: Python<'_>,
        d: &Bound<'_, PyDict>,
        base: Option<PathBuf>,
        check: bool,
    ) -> PyResult<Self> {
        let v = py_to_toml(d.as_any(), "").map_err(|(k, r)| key_error(py, "<dict>", &k, &r))?;
        let text = toml::to_string(&v).map_err(|e| key_error(py, "<dict>", "-", &e.to_string()))?;
        Self::from_toml(py, &text, base, "<dict>", check)
    }

    /// The same scenario with values set at dotted key paths
    /// (`{"controller.pid.region[0].kp": [20, 1], "simulation.dt": 0.005}`), validated again.
    fn with_overrides(&self, py: Python<'_>, overrides: &Bound<'_, PyDict>) -> PyResult<Self> {
        let mut ov = Vec::new();
        for (k, v) in overrides.iter() {
            let key: String = k.extract().map_err(|_| {
                key_error(
                    py,
                    &self.inner.file,
                    "-",
                    "override keys must be dotted key paths (str)",
                )
            })?;
            let val =
                py_to_toml(&v, &key).map_err(|(k, r)| key_error(py, &self.inner.file, &k, &r))?;
            ov.push((key, val));
        }
        let sc = self
            .inner
            .with_overrides(&ov)
            .map_err(|e| scenario_error(py, &e))?;
        sc.check().map_err(|e| scenario_error(py, &e))?;
        Ok(Self { inner: sc })
    }

    /// The scenario's file, with every override applied, as TOML text.
    fn to_toml(&self, py: Python<'_>) -> PyResult<String> {
        self.inner.to_toml().map_err(|e| scenario_error(py, &e))
    }

    /// The scenario's file as a dict (the schema of `from_dict`).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = self.to_toml(py)?;
        let v: toml::Value = toml::from_str(&text)
            .map_err(|e| key_error(py, &self.inner.file, "-", &e.to_string()))?;
        toml_to_py(py, &v)
    }

    /// Runs a controller (`"pid"`, `"mrac"`, `"switch"`; the scenario's own by default) with the
    /// scenario's solver. `signals` adds optional trace columns (`"u_pid"`, `"u_mrac"`,
    /// `"blend"`, `"criterion"`, `"handover"`, `"ident"`, or `"all"`). Releases the GIL.
    #[pyo3(signature = (controller=None, signals=None))]
    fn run(
        &self,
        py: Python<'_>,
        controller: Option<&str>,
        signals: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyRunResult> {
        let kind = kind_of(py, &self.inner, controller)?;
        let extra = signals_of(py, &self.inner, signals)?;
        let command = python_call(
            "pwlctl.Scenario.run",
            [
                ("", self.__repr__()),
                ("controller", py_repr(py, controller)?),
                ("signals", py_repr(py, signals)?),
            ],
        );
        let sc = &self.inner;
        let r = py
            .detach(|| runner::run(sc, kind))
            .map_err(|e| scenario_error(py, &e))?;
        Ok(PyRunResult::new(sc, kind, r, extra, command))
    }

    /// Controller `kind` of the scenario in its sampled-data form, to step one sample at a time
    /// (`method`: `"rk4"` or `"euler"`, the scenario's sampled method by default, else RK4).
    #[pyo3(signature = (kind=None, method=None))]
    fn controller(
        &self,
        py: Python<'_>,
        kind: Option<&str>,
        method: Option<&str>,
    ) -> PyResult<crate::control::PyController> {
        crate::control::PyController::build(py, &self.inner, kind, method)
    }

    /// Simulates a plant written in Python against controller `controller` of this scenario in
    /// the sampled-data loop (zero-order hold) over the scenario's reference, `dt` and horizon.
    ///
    /// `plant` is either a callable `f(t, x, u) -> dx/dt` (integrated by `substeps` RK4 steps per
    /// sample, `x0` the scenario's by default), or an object with `measure() -> x` and
    /// `advance(u, dt)` that integrates itself. Returns a `RunResult`; raises `RunError` when
    /// the plant raises or returns a wrong shape.
    #[pyo3(signature = (plant, controller=None, x0=None, method=None, substeps=None, signals=None))]
    #[allow(clippy::too_many_arguments)]
    fn simulate(
        &self,
        py: Python<'_>,
        plant: &Bound<'_, PyAny>,
        controller: Option<&str>,
        x0: Option<Vec<f64>>,
        method: Option<&str>,
        substeps: Option<usize>,
        signals: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyRunResult> {
        let command = python_call(
            "pwlctl.Scenario.simulate",
            [
                ("", self.__repr__()),
                ("plant", py_repr(py, plant)?),
                ("controller", py_repr(py, controller)?),
                ("x0", py_repr(py, x0.clone())?),
                ("method", py_repr(py, method)?),
                ("substeps", py_repr(py, substeps)?),
                ("signals", py_repr(py, signals)?),
            ],
        );
        crate::control::simulate(
            py,
            command,
            &self.inner,
            plant,
            controller,
            x0,
            method,
            substeps,
            signals,
        )
    }

    /// Builds every controller whose sections are present (the checks of `pwlctl validate`).
    fn check(&self, py: Python<'_>) -> PyResult<()> {
        self.inner.check().map_err(|e| scenario_error(py, &e))
    }

    /// The reference `r(t)` (a float, or an array for an array of times).
    fn reference<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        if let Ok(x) = t.extract::<f64>() {
            return self.inner.signal.value(x).into_bound_py_any(py);
        }
        let ts: Vec<f64> = t.extract()?;
        let v: Vec<f64> = ts.iter().map(|&x| self.inner.signal.value(x)).collect();
        Ok(PyArray1::from_vec(py, v).into_any())
    }

    /// The region (1-based) of a plant state, or `None` outside the partition (the first
    /// region whose half-spaces `row . x <= rhs` all hold).
    fn region_of(&self, x: Vec<f64>) -> Option<usize> {
        self.inner
            .regions
            .iter()
            .position(|hs| {
                hs.iter()
                    .all(|(row, rhs)| row.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>() <= *rhs)
            })
            .map(|i| i + 1)
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }

    /// Where it came from (`<string>`, `<dict>` when not from a file).
    #[getter]
    fn file(&self) -> &str {
        &self.inner.file
    }

    /// The folder relative paths of the file (a CSV reference) resolve against, if any.
    #[getter]
    fn base_dir(&self) -> Option<PathBuf> {
        self.inner.dir.clone()
    }

    /// The file's description, if any.
    #[getter]
    fn description(&self) -> Option<&str> {
        self.inner.description.as_deref()
    }

    /// Number of states.
    #[getter]
    fn n(&self) -> usize {
        self.inner.n
    }

    /// Number of regions.
    #[getter]
    fn n_regions(&self) -> usize {
        self.inner.l
    }

    /// Sample period (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.simulation.dt
    }

    /// Samples after `t = 0` (a trace has `steps + 1` rows).
    #[getter]
    fn steps(&self) -> usize {
        self.inner.simulation.steps
    }

    /// Horizon (s).
    #[getter]
    fn t_end(&self) -> f64 {
        self.inner.simulation.t_end()
    }

    /// Initial plant state.
    #[getter]
    fn x0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.inner.simulation.x0)
    }

    /// The controller the file runs (`pid`, `mrac` or `switch`).
    #[getter]
    fn controller_kind(&self) -> &'static str {
        self.inner.controller.kind.as_str()
    }

    /// The solver (`joint_rk4`, `sampled` or `adaptive`).
    #[getter]
    fn solver(&self) -> &'static str {
        self.inner.simulation.solver.name()
    }

    /// The metric windows' names (`all` first).
    #[getter]
    fn windows(&self) -> Vec<String> {
        self.inner.windows.iter().map(|w| w.name.clone()).collect()
    }

    /// The resolved plant: `{"a": [A_i], "b": [b_i], "c": [c_i]}` per region as numpy arrays
    /// (`x' = A_i x + b_i u + c_i` in region `i`).
    #[getter]
    fn plant<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let p = self
            .inner
            .pwl("the `plant` property")
            .map_err(|e| crate::scenario_error(py, &e))?;
        let d = PyDict::new(py);
        let a = PyList::empty(py);
        for m in &p.a {
            let rows: Vec<Vec<f64>> = (0..m.nrows())
                .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
                .collect();
            a.append(PyArray2::from_vec2(py, &rows)?)?;
        }
        d.set_item("a", a)?;
        for (name, vs) in [("b", &p.b), ("c", &p.c)] {
            let l = PyList::empty(py);
            for v in vs {
                l.append(PyArray1::from_slice(py, v.as_slice()))?;
            }
            d.set_item(name, l)?;
        }
        Ok(d)
    }

    /// The partition: per region, a list of half-spaces `(row, rhs)` meaning `row . x <= rhs`.
    #[getter]
    fn halfspaces(&self) -> Vec<Vec<(Vec<f64>, f64)>> {
        self.inner.regions.clone()
    }

    /// Pickling (for `multiprocessing`, Dask tasks): the file's text with every override
    /// applied, its folder and name, and the overrides (which the copy's provenance names).
    #[allow(clippy::type_complexity)]
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, (String, Option<PathBuf>, String, String))> {
        let unpickle = py.get_type::<Self>().getattr("_from_pickle")?;
        let edits: Vec<toml::Value> = self
            .inner
            .edits()
            .iter()
            .map(|e| {
                let mut t = toml::Table::new();
                t.insert("path".into(), toml::Value::String(e.path()));
                t.insert("value".into(), e.value());
                toml::Value::Table(t)
            })
            .collect();
        let mut doc = toml::Table::new();
        doc.insert("edits".into(), toml::Value::Array(edits));
        let edits = toml::to_string(&doc)
            .map_err(|e| key_error(py, &self.inner.file, "-", &e.to_string()))?;
        Ok((
            unpickle,
            (
                self.to_toml(py)?,
                self.inner.dir.clone(),
                self.inner.file.clone(),
                edits,
            ),
        ))
    }

    /// The other half of `__reduce__`: the scenario of `text` (its overrides applied) recording
    /// the overrides `edits` (TOML: `edits = [{path = ..., value = ...}, ...]`).
    #[staticmethod]
    fn _from_pickle(
        py: Python<'_>,
        text: &str,
        base: Option<PathBuf>,
        file: &str,
        edits: &str,
    ) -> PyResult<Self> {
        let sc =
            Scenario::from_text(text, file, base.as_deref()).map_err(|e| scenario_error(py, &e))?;
        let bad = |r: &str| key_error(py, file, "-", &format!("a pickled scenario's edits: {r}"));
        let doc: toml::Table = toml::from_str(edits).map_err(|e| bad(e.message()))?;
        let list = doc
            .get("edits")
            .and_then(toml::Value::as_array)
            .ok_or_else(|| bad("no `edits` array"))?;
        let mut out = Vec::with_capacity(list.len());
        for e in list {
            let path = e.get("path").and_then(toml::Value::as_str);
            match (path, e.get("value")) {
                (Some(p), Some(v)) => out.push(Edit::Set(p.to_string(), v.clone())),
                _ => return Err(bad("an entry without `path` and `value`")),
            }
        }
        Ok(Self {
            inner: sc.recording_edits(out),
        })
    }

    pub(crate) fn __repr__(&self) -> String {
        format!(
            "Scenario(name={:?}, file={:?}, n={}, regions={}, controller={:?}, solver={:?})",
            self.inner.name,
            self.inner.file,
            self.inner.n,
            self.inner.l,
            self.inner.controller.kind.as_str(),
            self.inner.simulation.solver.name()
        )
    }
}

/// The summary of a run as the CLI's `summary.json` (the same function builds both; the
/// provenance's `command` is the Python call, see [`crate::python_call`]).
pub(crate) fn summary(
    sc: &Scenario,
    kind: ControllerKind,
    r: &RunResult,
    command: Option<Vec<String>>,
) -> serde_json::Value {
    use pwlctl_studies::output::{Provenance, RunFacts, run_summary};
    let windows: Vec<_> = sc
        .windows
        .iter()
        .filter_map(|w| metrics(&r.trace, w))
        .collect();
    let facts = RunFacts {
        kind,
        status: &r.status,
        samples: r.trace.len(),
        handovers: &r.trace.handovers(),
        crossings: &r.crossings,
        events: &r.events,
        // Python keeps every sample of a run, so every metric uses every sample.
        step_metrics_from: "every sample",
        chatter: &r.chatter,
        warnings: &sc.run_warnings(&windows, r.trace.last().map(|s| s.t)),
    };
    run_summary(sc, &facts, &windows, &Provenance::of(sc, command))
}

/// The result of a run: its status, metrics, hand-overs and trace.
#[pyclass(module = "pwlctl._pwlctl", name = "RunResult", frozen)]
pub struct PyRunResult {
    result: RunResult,
    summary: serde_json::Value,
    extra: Vec<Signal>,
    windows: Vec<Window>,
    kind: ControllerKind,
}

impl PyRunResult {
    /// Wraps a run of `kind` on `sc`; `extra` are the optional trace columns asked for,
    /// `command` the Python call that made it (the provenance's `command`).
    pub(crate) fn new(
        sc: &Scenario,
        kind: ControllerKind,
        r: RunResult,
        extra: Vec<Signal>,
        command: Option<Vec<String>>,
    ) -> Self {
        Self {
            summary: summary(sc, kind, &r, command),
            result: r,
            extra,
            windows: sc.windows.clone(),
            kind,
        }
    }
}

fn column<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyAny> {
    PyArray1::from_vec(py, v).into_any()
}

/// The trace as columns named as in `trace.csv` (plus the optional `extra` ones), as numpy
/// arrays; values that do not exist at a sample (no adaptive parameters, test not evaluated) are
/// NaN.
pub(crate) fn trace_dict<'py>(
    py: Python<'py>,
    tr: &Trace,
    extra: &[Signal],
) -> PyResult<Bound<'py, PyDict>> {
    let n = tr.n;
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&pwlctl_sim::trace::Sample<'_>) -> f64| -> Vec<f64> {
        tr.iter().map(|s| f(&s)).collect()
    };
    d.set_item("t", PyArray1::from_slice(py, tr.t()))?;
    d.set_item("r", column(py, col(&|s| s.r)))?;
    let ints = |f: &dyn Fn(&pwlctl_sim::trace::Sample<'_>) -> i64| -> Vec<i64> {
        tr.iter().map(|s| f(&s)).collect()
    };
    d.set_item("region", PyArray1::from_vec(py, ints(&|s| s.region as i64)))?;
    d.set_item(
        "ref_region",
        PyArray1::from_vec(py, ints(&|s| s.ref_region as i64)),
    )?;
    let np = py.import("numpy")?;
    let stages: Vec<&str> = tr.iter().map(|s| s.stage.as_str()).collect();
    d.set_item("stage", np.call_method1("array", (stages,))?)?;
    d.set_item("u", PyArray1::from_slice(py, tr.u()))?;
    for j in 0..n {
        d.set_item(format!("x{}", j + 1), column(py, tr.x(j)))?;
    }
    for j in 0..n {
        d.set_item(format!("xm{}", j + 1), column(py, tr.xm(j)))?;
    }
    for j in 0..n {
        d.set_item(format!("e{}", j + 1), column(py, tr.e(j)))?;
    }
    for j in 0..n {
        let v = col(&|s| s.params.map_or(f64::NAN, |(f, _)| f[j]));
        d.set_item(format!("F{}", j + 1), column(py, v))?;
    }
    d.set_item(
        "K",
        column(py, col(&|s| s.params.map_or(f64::NAN, |(_, k)| k))),
    )?;
    for j in 0..n {
        let v = col(&|s| s.xhat.map_or(f64::NAN, |x| x[j]));
        d.set_item(format!("xhat{}", j + 1), column(py, v))?;
    }
    for s in extra {
        match s {
            Signal::UPid => d.set_item("u_pid", column(py, col(&|s| s.u_pid)))?,
            Signal::UMrac => d.set_item("u_mrac", column(py, col(&|s| s.u_mrac)))?,
            Signal::Blend => d.set_item("blend", column(py, col(&|s| s.blend)))?,
            Signal::Criterion => d.set_item(
                "criterion",
                column(py, col(&|s| s.criterion.unwrap_or(f64::NAN))),
            )?,
            Signal::Handover => {
                let h: Vec<bool> = tr.iter().map(|s| s.handover).collect();
                d.set_item("handover", PyArray1::from_vec(py, h))?;
            }
            Signal::Ident => {
                for j in 0..n {
                    let v = col(&|s| s.ident.as_ref().map_or(f64::NAN, |i| i.a[j]));
                    d.set_item(format!("a_hat{}", j + 1), column(py, v))?;
                }
                d.set_item(
                    "b_hat",
                    column(py, col(&|s| s.ident.as_ref().map_or(f64::NAN, |i| i.b))),
                )?;
                d.set_item(
                    "xn_hat",
                    column(
                        py,
                        col(&|s| s.ident.as_ref().map_or(f64::NAN, |i| i.xn_hat)),
                    ),
                )?;
            }
        }
    }
    for name in tr.plant_signals() {
        if let Some(v) = tr.plant_signal(name) {
            d.set_item(*name, column(py, v))?;
        }
    }
    Ok(d)
}

#[pymethods]
impl PyRunResult {
    /// Why the run ended: `completed`, `diverged`, `outside_partition` or
    /// `step_size_underflow`.
    #[getter]
    fn status(&self) -> String {
        self.summary["status"]["status"]
            .as_str()
            .unwrap_or("?")
            .to_string()
    }

    /// When the run ended early, the time of its last sample (s); `None` when completed.
    #[getter]
    fn status_t(&self) -> Option<f64> {
        self.result.status.t()
    }

    /// The controller that ran.
    #[getter]
    fn controller(&self) -> &'static str {
        self.kind.as_str()
    }

    /// The metrics per window, by window name, each the object of `summary.json` (`mse`,
    /// `iae`, ... per state, `rise_time`, `settling_time`, ..., `steps`; `None` for a value that
    /// does not exist, as JSON's `null`, with a `*_status` beside each step-response figure).
    #[getter]
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        if let Some(ms) = self.summary["metrics"].as_array() {
            for m in ms {
                let name = m["window"].as_str().unwrap_or("?");
                d.set_item(name, json_to_py(py, m)?)?;
            }
        }
        Ok(d)
    }

    /// The whole `summary.json` of `pwlctl run` as a dict.
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(py, &self.summary)
    }

    /// The hand-overs from PID to MRAC: a list of `{"t": s, "region": i}` (region 1-based).
    #[getter]
    fn handovers<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(py, &self.summary["handovers"])
    }

    /// Plant region crossings located between samples (adaptive solver): `{"t", "from", "to"}`.
    #[getter]
    fn crossings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(py, &self.summary["crossings"])
    }

    /// The trace as a dict of numpy arrays, one per column of `trace.csv` (`t`, `r`, `region`,
    /// `ref_region`, `stage`, `u`, `x1..`, `xm1..`, `e1..`, `F1..`, `K`, `xhat1..`) and the
    /// optional signals the run asked for; NaN where a value does not exist.
    #[getter]
    fn trace<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        trace_dict(py, &self.result.trace, &self.extra)
    }

    /// The trace as a pandas DataFrame (the columns of `trace`).
    fn to_pandas<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let pd = py.import("pandas")?;
        pd.call_method1("DataFrame", (self.trace(py)?,))
    }

    /// Writes the trace as `trace.csv` of `pwlctl run` (with the optional columns asked for).
    fn to_csv(&self, path: PathBuf) -> PyResult<()> {
        write_csv(&path, &self.result.trace, &self.extra)
    }

    /// The metrics of a time window `[start, end]` (both ends included by default), as a dict.
    #[pyo3(signature = (start, end, start_inclusive=true, end_inclusive=true))]
    fn window_metrics<'py>(
        &self,
        py: Python<'py>,
        start: f64,
        end: f64,
        start_inclusive: bool,
        end_inclusive: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let w = Window {
            name: format!("{start}-{end}"),
            start,
            end,
            start_inclusive,
            end_inclusive,
        };
        match metrics(&self.result.trace, &w) {
            Some(m) => crate::convert::to_py(py, &m),
            None => Ok(py.None().into_bound(py)),
        }
    }

    /// The names of the scenario's metric windows.
    #[getter]
    fn windows(&self) -> Vec<String> {
        self.windows.iter().map(|w| w.name.clone()).collect()
    }

    /// Number of samples.
    fn __len__(&self) -> usize {
        self.result.trace.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "RunResult(controller={:?}, status={:?}, samples={})",
            self.kind.as_str(),
            self.status(),
            self.result.trace.len()
        )
    }
}

fn write_csv(path: &Path, tr: &Trace, extra: &[Signal]) -> PyResult<()> {
    let f = std::fs::File::create(path)
        .map_err(|e| RunError::new_err(format!("cannot write {}: {e}", path.display())))?;
    tr.write_csv(f, extra)
        .map_err(|e| RunError::new_err(format!("cannot write {}: {e}", path.display())))
}

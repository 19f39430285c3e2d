//! The controllers stepped from Python (`pwlctl.Controller`), and closed loops with plants
//! written in Python.

use std::sync::Mutex;

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use pwlctl_core::StepError;
use pwlctl_core::block::Method;
use pwlctl_sim::build::{ControlError, ControlOutput, SampledController, sampled_controller};
use pwlctl_sim::plant::{BLOWUP, PlantStop, SampledPlant};
use pwlctl_sim::scenario::{ControllerKind, Scenario, SolverSettings};
use pwlctl_sim::solver::{LoopController, RunResult, run_sampled_with};
use pwlctl_sim::trace::{Recorder, Trace};

use crate::scenario::{PyRunResult, kind_of, signals_of};
use crate::{RunError, key_error, scenario_error};

/// The method named `name`, or the scenario's (its sampled solver's, else RK4).
fn method_of(py: Python<'_>, sc: &Scenario, name: Option<&str>) -> PyResult<Method> {
    match name {
        Some("rk4") => Ok(Method::Rk4),
        Some("euler") => Ok(Method::Euler),
        Some(other) => Err(key_error(
            py,
            &sc.file,
            "method",
            &format!("unknown method `{other}` (rk4 or euler)"),
        )),
        None => Ok(match sc.simulation.solver {
            SolverSettings::Sampled { method, .. } => method,
            _ => Method::Rk4,
        }),
    }
}

/// A controller of a scenario in its sampled-data form (the firmware's `step`): one call per
/// sample, `out = ctl.step(r, x, dt)`.
#[pyclass(module = "pwlctl._pwlctl", name = "Controller")]
pub struct PyController {
    inner: Mutex<Box<dyn SampledController<f64>>>,
    kind: ControllerKind,
    n: usize,
}

impl PyController {
    /// Controller `kind` of `sc` with `method`.
    pub(crate) fn build(
        py: Python<'_>,
        sc: &Scenario,
        kind: Option<&str>,
        method: Option<&str>,
    ) -> PyResult<Self> {
        let kind = kind_of(py, sc, kind)?;
        let method = method_of(py, sc, method)?;
        let c = sampled_controller::<f64>(sc, kind, method).map_err(|e| scenario_error(py, &e))?;
        Ok(Self {
            inner: Mutex::new(c),
            kind,
            n: sc.n,
        })
    }
}

/// A refused step as a Python error: bad input is a `ValueError`, a state outside the partition
/// a `RunError`.
fn control_error(e: &ControlError) -> PyErr {
    match e {
        ControlError::Step(
            StepError::StateOutsidePartition | StepError::ReferenceOutsidePartition,
        ) => RunError::new_err(e.to_string()),
        _ => pyo3::exceptions::PyValueError::new_err(e.to_string()),
    }
}

#[pymethods]
impl PyController {
    /// One sample: the control `out.u` for reference `r` and measured state `x` now, with the
    /// controller's diagnostics; then the controller's state advanced over `dt` seconds.
    /// Raises `ValueError` for a wrong length, a non-finite value or `dt <= 0`, `RunError` for
    /// a state outside every region; the state is unchanged after an error.
    fn step(&mut self, r: f64, x: Vec<f64>, dt: f64) -> PyResult<PyControlOutput> {
        let c = self
            .inner
            .get_mut()
            .map_err(|_| RunError::new_err("the controller was poisoned by an earlier panic"))?;
        let o = c.step(r, &x, dt).map_err(|e| control_error(&e))?;
        Ok(PyControlOutput::from(&o))
    }

    /// Back to the initial state.
    fn reset(&mut self) -> PyResult<()> {
        let c = self
            .inner
            .get_mut()
            .map_err(|_| RunError::new_err("the controller was poisoned by an earlier panic"))?;
        c.reset();
        Ok(())
    }

    /// Number of measured states.
    #[getter]
    fn n(&self) -> usize {
        self.n
    }

    /// The controller kind (`pid`, `mrac`, `switch`).
    #[getter]
    fn kind(&self) -> &'static str {
        self.kind.as_str()
    }

    fn __repr__(&self) -> String {
        format!("Controller(kind={:?}, n={})", self.kind.as_str(), self.n)
    }
}

/// What one controller step returns: the control and the controller's diagnostics.
#[pyclass(module = "pwlctl._pwlctl", name = "ControlOutput", frozen)]
pub struct PyControlOutput {
    /// The control to apply.
    #[pyo3(get)]
    u: f64,
    /// The PID output after its limits.
    #[pyo3(get)]
    u_pid: f64,
    /// The MRAC output `F x + K r` (0 for a PID).
    #[pyo3(get)]
    u_mrac: f64,
    /// Plant region (1-based).
    #[pyo3(get)]
    region: usize,
    /// Reference-model region (1-based).
    #[pyo3(get)]
    ref_region: usize,
    /// Stage of the plant's region (`pid` or `mrac`).
    #[pyo3(get)]
    stage: &'static str,
    /// Whether the region handed over from PID to MRAC at this sample.
    #[pyo3(get)]
    handover: bool,
    /// The hand-over test's value, where evaluated.
    #[pyo3(get)]
    criterion: Option<f64>,
    /// The MRAC weight of the blend applied.
    #[pyo3(get)]
    blend: f64,
    xm: Vec<f64>,
    e: Vec<f64>,
    f: Option<Vec<f64>>,
    /// The MRAC gain `K` of the plant region's parameter set, if any.
    #[pyo3(get)]
    k: Option<f64>,
    x_hat: Option<Vec<f64>>,
    ident: Option<(Vec<f64>, f64, f64)>,
}

impl From<&ControlOutput<f64>> for PyControlOutput {
    fn from(o: &ControlOutput<f64>) -> Self {
        let n = o.n;
        Self {
            u: o.u,
            u_pid: o.u_pid,
            u_mrac: o.u_mrac,
            region: o.region,
            ref_region: o.ref_region,
            stage: o.stage.as_str(),
            handover: o.handover,
            criterion: o.criterion,
            blend: o.blend,
            xm: o.xm[..n].to_vec(),
            e: o.e[..n].to_vec(),
            f: o.params.map(|(f, _)| f[..n].to_vec()),
            k: o.params.map(|(_, k)| k),
            x_hat: o.x_hat.map(|x| x[..n].to_vec()),
            ident: o.ident.map(|(a, b, xn)| (a[..n].to_vec(), b, xn)),
        }
    }
}

#[pymethods]
impl PyControlOutput {
    /// Reference-model state at the sample.
    #[getter]
    fn xm<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.xm)
    }

    /// Tracking error `x_m - x`.
    #[getter]
    fn e<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.e)
    }

    /// The MRAC row `F` of the plant region's parameter set, if any.
    #[getter]
    #[allow(non_snake_case)]
    #[pyo3(name = "F")]
    fn f_row<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.f.as_ref().map(|f| PyArray1::from_slice(py, f))
    }

    /// The paper test's estimated state, where evaluated.
    #[getter]
    fn x_hat<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.x_hat.as_ref().map(|x| PyArray1::from_slice(py, x))
    }

    /// The identifier's `(a_hat, b_hat, xn_hat)` for the plant's region, where it runs.
    #[getter]
    fn ident<'py>(&self, py: Python<'py>) -> Option<(Bound<'py, PyArray1<f64>>, f64, f64)> {
        self.ident
            .as_ref()
            .map(|(a, b, xn)| (PyArray1::from_slice(py, a), *b, *xn))
    }

    /// Everything as a dict.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("u", self.u)?;
        d.set_item("u_pid", self.u_pid)?;
        d.set_item("u_mrac", self.u_mrac)?;
        d.set_item("region", self.region)?;
        d.set_item("ref_region", self.ref_region)?;
        d.set_item("stage", self.stage)?;
        d.set_item("handover", self.handover)?;
        d.set_item("criterion", self.criterion)?;
        d.set_item("blend", self.blend)?;
        d.set_item("xm", self.xm(py))?;
        d.set_item("e", self.e(py))?;
        d.set_item("F", self.f_row(py))?;
        d.set_item("K", self.k)?;
        d.set_item("x_hat", self.x_hat(py))?;
        d.set_item("ident", self.ident(py))?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "ControlOutput(u={:?}, region={}, stage={:?}, handover={})",
            self.u,
            self.region,
            self.stage,
            if self.handover { "True" } else { "False" }
        )
    }
}

/// A plant given as a Python callable `f(t, x, u) -> dx/dt`, integrated over each sample
/// interval by `substeps` classical RK4 steps with `u` held (as [`pwlctl_sim::plant::PwlSampled`]
/// does, except that `f` is evaluated at every stage, so a piecewise plant in Python may change
/// its region inside an interval).
struct FnPlant<'py> {
    f: Bound<'py, PyAny>,
    x: Vec<f64>,
    t: f64,
    substeps: usize,
    err: Option<PyErr>,
}

impl FnPlant<'_> {
    fn eval(&self, t: f64, x: &[f64], u: f64) -> PyResult<Vec<f64>> {
        let py = self.f.py();
        let xa = PyArray1::from_slice(py, x);
        let d = self.f.call1((t, xa, u))?;
        let v: Vec<f64> = d.extract().map_err(|_| {
            RunError::new_err(format!(
                "the plant returned {} instead of a sequence of {} numbers",
                d.repr().map_or_else(|_| "?".into(), |r| r.to_string()),
                x.len()
            ))
        })?;
        if v.len() != x.len() {
            return Err(RunError::new_err(format!(
                "the plant returned {} derivatives for {} states",
                v.len(),
                x.len()
            )));
        }
        Ok(v)
    }

    fn rk4(&self, u: f64, dt: f64) -> PyResult<(Vec<f64>, f64)> {
        let m = self.substeps.max(1);
        let h = dt / m as f64;
        let mut x = self.x.clone();
        let mut t = self.t;
        let add = |x: &[f64], k: &[f64], s: f64| -> Vec<f64> {
            x.iter().zip(k).map(|(a, b)| a + s * b).collect()
        };
        for _ in 0..m {
            let k1 = self.eval(t, &x, u)?;
            let k2 = self.eval(t + h / 2.0, &add(&x, &k1, h / 2.0), u)?;
            let k3 = self.eval(t + h / 2.0, &add(&x, &k2, h / 2.0), u)?;
            let k4 = self.eval(t + h, &add(&x, &k3, h), u)?;
            for j in 0..x.len() {
                x[j] += (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]) * (h / 6.0);
            }
            t += h;
        }
        Ok((x, t))
    }
}

impl SampledPlant for FnPlant<'_> {
    fn states(&self) -> usize {
        self.x.len()
    }

    fn measure(&self) -> &[f64] {
        &self.x
    }

    fn advance(&mut self, u: f64, dt: f64) -> Result<(), PlantStop> {
        match self.rk4(u, dt) {
            Ok((x, t)) => {
                self.x = x;
                self.t = t;
                if self.x.iter().all(|v| v.is_finite() && v.abs() < BLOWUP) {
                    Ok(())
                } else {
                    Err(PlantStop::Diverged)
                }
            }
            Err(e) => {
                self.err = Some(e);
                Err(PlantStop::Diverged)
            }
        }
    }
}

/// A plant given as a Python object with `measure() -> x` and `advance(u, dt)`.
struct ObjPlant<'py> {
    obj: Bound<'py, PyAny>,
    x: Vec<f64>,
    err: Option<PyErr>,
}

impl ObjPlant<'_> {
    fn read(&self, n: usize) -> PyResult<Vec<f64>> {
        let m = self.obj.call_method0("measure")?;
        let v: Vec<f64> = m
            .extract()
            .map_err(|_| RunError::new_err("plant.measure() must return a sequence of numbers"))?;
        if v.len() != n {
            return Err(RunError::new_err(format!(
                "plant.measure() returned {} values for {n} states",
                v.len()
            )));
        }
        Ok(v)
    }
}

impl SampledPlant for ObjPlant<'_> {
    fn states(&self) -> usize {
        self.x.len()
    }

    fn measure(&self) -> &[f64] {
        &self.x
    }

    fn advance(&mut self, u: f64, dt: f64) -> Result<(), PlantStop> {
        let n = self.x.len();
        let r = self
            .obj
            .call_method1("advance", (u, dt))
            .and_then(|_| self.read(n));
        match r {
            Ok(x) => {
                self.x = x;
                if self.x.iter().all(|v| v.is_finite() && v.abs() < BLOWUP) {
                    Ok(())
                } else {
                    Err(PlantStop::Diverged)
                }
            }
            Err(e) => {
                self.err = Some(e);
                Err(PlantStop::Diverged)
            }
        }
    }
}

/// A boxed controller as the sampled loop's [`LoopController`].
struct Boxed<'a>(&'a mut dyn SampledController<f64>);

impl LoopController for Boxed<'_> {
    fn step_recorded(
        &mut self,
        t: f64,
        r: f64,
        plant: &dyn SampledPlant,
        dt: f64,
        rec: &mut impl Recorder,
    ) -> Result<f64, ControlError> {
        self.0.step_recorded(t, r, plant, dt, rec)
    }
}

/// See `Scenario.simulate`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn simulate(
    py: Python<'_>,
    command: Option<Vec<String>>,
    sc: &Scenario,
    plant: &Bound<'_, PyAny>,
    controller: Option<&str>,
    x0: Option<Vec<f64>>,
    method: Option<&str>,
    substeps: Option<usize>,
    signals: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyRunResult> {
    let kind = kind_of(py, sc, controller)?;
    let extra = signals_of(py, sc, signals)?;
    let method = method_of(py, sc, method)?;
    let mut ctl =
        sampled_controller::<f64>(sc, kind, method).map_err(|e| scenario_error(py, &e))?;
    let sim = &sc.simulation;
    let substeps = substeps.unwrap_or(match sim.solver {
        SolverSettings::Sampled { substeps, .. } => substeps,
        _ => 1,
    });
    if substeps == 0 {
        return Err(key_error(py, &sc.file, "substeps", "must be at least 1"));
    }
    let mut trace = Trace::with_capacity(sc.n, sim.steps + 1, &[]);
    let is_object = plant.hasattr("advance")? && plant.hasattr("measure")?;
    let (end, err) = if is_object {
        if x0.is_some() {
            return Err(key_error(
                py,
                &sc.file,
                "x0",
                "a plant object with measure() and advance() has its own state; give no x0",
            ));
        }
        let mut p = ObjPlant {
            obj: plant.clone(),
            x: vec![0.0; sc.n],
            err: None,
        };
        p.x = p.read(sc.n)?;
        let end = run_sampled_with(
            &mut Boxed(ctl.as_mut()),
            &mut p,
            &sc.signal,
            sim.dt,
            sim.steps,
            &mut trace,
        );
        (end, p.err)
    } else if plant.is_callable() {
        let x = x0.unwrap_or_else(|| sim.x0.clone());
        if x.len() != sc.n {
            return Err(key_error(
                py,
                &sc.file,
                "x0",
                &format!("expected {} numbers, found {}", sc.n, x.len()),
            ));
        }
        let mut p = FnPlant {
            f: plant.clone(),
            x,
            t: 0.0,
            substeps,
            err: None,
        };
        let end = run_sampled_with(
            &mut Boxed(ctl.as_mut()),
            &mut p,
            &sc.signal,
            sim.dt,
            sim.steps,
            &mut trace,
        );
        (end, p.err)
    } else {
        return Err(pyo3::exceptions::PyTypeError::new_err(
            "plant must be a callable f(t, x, u) -> dx/dt or an object with measure() and advance(u, dt)",
        ));
    };
    if let Some(e) = err {
        let t = trace.t().last().copied().unwrap_or(0.0);
        let wrapped = RunError::new_err(format!("the Python plant failed after t = {t} s: {e}"));
        wrapped.set_cause(py, Some(e));
        return Err(wrapped);
    }
    Ok(PyRunResult::new(
        sc,
        kind,
        RunResult::new(trace, end),
        extra,
        command,
    ))
}

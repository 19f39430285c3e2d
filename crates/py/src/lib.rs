//! # pwlctl-py
//!
//! The Python package `pwlctl` (module `pwlctl._pwlctl`, wrapped by `python/pwlctl/`): scenarios,
//! runs with their traces as numpy arrays, the controllers stepped one sample at a time,
//! closed loops with plants written in Python, comparisons, robustness studies, the analysis,
//! the paper's tables and the rows of parameter sweeps, all computed by the Rust crates
//! `pwlctl-sim` and `pwlctl-studies`. Long calls release the GIL and run in parallel (rayon).
//!
//! Errors: a bad scenario raises `pwlctl.ScenarioError` (a `ValueError`) whose message is the
//! CLI's `FILE: KEY: REASON`; a run that cannot go on (a controller refusing a sample, a Python
//! plant raising) raises `pwlctl.RunError`. A diverging run is not an error: its `status` says so.

mod control;
mod convert;
mod scenario;
mod studies;

use pyo3::prelude::*;

pyo3::create_exception!(
    pwlctl,
    RunError,
    pyo3::exceptions::PyRuntimeError,
    "A run or a controller step that cannot go on (the controller refused a sample, a Python plant raised)."
);

pyo3::create_exception!(
    pwlctl,
    ScenarioError,
    pyo3::exceptions::PyValueError,
    "A scenario (or a study, or an override) that is not valid: the message is `FILE: KEY: REASON` as printed by the CLI; the attributes `file`, `key` and `reason` hold the parts."
);

/// The error of a scenario as a Python `ScenarioError` (a `ValueError`) with `file`, `key` and
/// `reason` attributes.
pub(crate) fn scenario_error(py: Python<'_>, e: &pwlctl_sim::scenario::ScenarioError) -> PyErr {
    let err = ScenarioError::new_err(e.to_string());
    let v = err.value(py);
    // Setting attributes on a fresh exception instance does not fail; if it ever did, the
    // message still carries everything.
    let _ = v.setattr("file", &e.file);
    let _ = v.setattr("key", &e.key);
    let _ = v.setattr("reason", &e.reason);
    err
}

/// A `ScenarioError` for a key of a Python description (a study, an override dict).
pub(crate) fn key_error(py: Python<'_>, file: &str, key: &str, reason: &str) -> PyErr {
    scenario_error(
        py,
        &pwlctl_sim::scenario::ScenarioError {
            file: file.to_string(),
            key: key.to_string(),
            reason: reason.to_string(),
        },
    )
}

/// Python's `repr` of `v` (what the provenance of a Python call records of an argument).
pub(crate) fn py_repr<'py, T>(py: Python<'py>, v: T) -> PyResult<String>
where
    T: pyo3::IntoPyObject<'py>,
{
    use pyo3::IntoPyObjectExt;
    Ok(v.into_bound_py_any(py)?.repr()?.to_string())
}

/// The `command` of the provenance of an output computed by a call from Python (the CLI puts
/// its command line there): the function's qualified name (`pwlctl.analyze`,
/// `pwlctl.Scenario.run`), then every argument as Python's `repr` of it, in the order of the
/// signature, defaults included, keyword arguments as `name=repr` (a method's scenario first,
/// positional). So `f"{c[0]}({', '.join(c[1:])})"` is the call as Python code.
pub(crate) fn python_call(
    function: &str,
    args: impl IntoIterator<Item = (&'static str, String)>,
) -> Option<Vec<String>> {
    let mut c = vec![function.to_string()];
    c.extend(args.into_iter().map(|(name, repr)| {
        if name.is_empty() {
            repr
        } else {
            format!("{name}={repr}")
        }
    }));
    Some(c)
}

/// The native module.
#[pymodule]
fn _pwlctl(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("RunError", py.get_type::<RunError>())?;
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add_class::<scenario::PyScenario>()?;
    m.add_class::<scenario::PyRunResult>()?;
    m.add_class::<control::PyController>()?;
    m.add_class::<control::PyControlOutput>()?;
    m.add_function(wrap_pyfunction!(studies::compare, m)?)?;
    m.add_function(wrap_pyfunction!(studies::robustness, m)?)?;
    m.add_function(wrap_pyfunction!(studies::analyze, m)?)?;
    m.add_function(wrap_pyfunction!(studies::reproduce, m)?)?;
    m.add_function(wrap_pyfunction!(studies::sweep_plan, m)?)?;
    m.add_function(wrap_pyfunction!(studies::sweep_rows, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}

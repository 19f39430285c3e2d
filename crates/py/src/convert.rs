//! Conversions between Python objects and the TOML / JSON values of the Rust crates.

use pyo3::IntoPyObjectExt;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

/// A Python value as TOML (the schema of scenario files): `bool`, `int`, `float`, `str`, lists
/// and tuples, dicts with string keys, numpy arrays and scalars (through `tolist()`). `key` is
/// the dotted path of the value, for the error.
///
/// # Errors
/// `(key path, reason)` for a value TOML cannot hold.
pub fn py_to_toml(obj: &Bound<'_, PyAny>, key: &str) -> Result<toml::Value, (String, String)> {
    if obj.is_instance_of::<PyBool>() {
        let b: bool = obj
            .extract()
            .map_err(|e: PyErr| (key.to_string(), e.to_string()))?;
        return Ok(toml::Value::Boolean(b));
    }
    if obj.is_instance_of::<PyInt>() {
        return match obj.extract::<i64>() {
            Ok(i) => Ok(toml::Value::Integer(i)),
            Err(_) => Err((key.to_string(), "integer out of the 64-bit range".into())),
        };
    }
    if obj.is_instance_of::<PyFloat>() {
        let f: f64 = obj
            .extract()
            .map_err(|e: PyErr| (key.to_string(), e.to_string()))?;
        return Ok(toml::Value::Float(f));
    }
    if obj.is_instance_of::<PyString>() {
        let s: String = obj
            .extract()
            .map_err(|e: PyErr| (key.to_string(), e.to_string()))?;
        return Ok(toml::Value::String(s));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, v) in d.iter() {
            let Ok(name) = k.extract::<String>() else {
                return Err((
                    key.to_string(),
                    format!("a key must be a string, found {k}"),
                ));
            };
            let path = if key.is_empty() {
                name.clone()
            } else {
                format!("{key}.{name}")
            };
            if v.is_none() {
                // None means "not given": the key keeps its default.
                continue;
            }
            t.insert(name, py_to_toml(&v, &path)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut a = Vec::new();
        for (i, v) in obj
            .try_iter()
            .map_err(|e: PyErr| (key.to_string(), e.to_string()))?
            .enumerate()
        {
            let v = v.map_err(|e: PyErr| (key.to_string(), e.to_string()))?;
            a.push(py_to_toml(&v, &format!("{key}[{i}]"))?);
        }
        return Ok(toml::Value::Array(a));
    }
    // numpy arrays and scalars.
    if obj.hasattr("tolist").unwrap_or(false)
        && let Ok(l) = obj.call_method0("tolist")
        && !l.is(obj)
    {
        return py_to_toml(&l, key);
    }
    let ty = obj
        .get_type()
        .name()
        .map_or_else(|_| "?".to_string(), |n| n.to_string());
    Err((
        key.to_string(),
        format!("cannot be written in a scenario file: a value of type `{ty}`"),
    ))
}

/// A TOML value as Python data (tables as dicts, arrays as lists).
pub fn toml_to_py<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::String(s) => s.into_bound_py_any(py)?,
        toml::Value::Integer(i) => i.into_bound_py_any(py)?,
        toml::Value::Float(f) => f.into_bound_py_any(py)?,
        toml::Value::Boolean(b) => b.into_bound_py_any(py)?,
        toml::Value::Datetime(d) => d.to_string().into_bound_py_any(py)?,
        toml::Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(toml_to_py(py, x)?)?;
            }
            l.into_any()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, toml_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A JSON value as Python data (`null` as `None`: the JSON of the CLI writes NaN and infinities
/// as `null` too).
pub fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        serde_json::Value::Null => py.None().into_bound(py),
        serde_json::Value::Bool(b) => b.into_bound_py_any(py)?,
        serde_json::Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                i.into_bound_py_any(py)?
            } else if let Some(u) = n.as_u64() {
                u.into_bound_py_any(py)?
            } else {
                n.as_f64().unwrap_or(f64::NAN).into_bound_py_any(py)?
            }
        }
        serde_json::Value::String(s) => s.into_bound_py_any(py)?,
        serde_json::Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(json_to_py(py, x)?)?;
            }
            l.into_any()
        }
        serde_json::Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// Any serialisable value as Python data, through JSON.
pub fn to_py<'py, T: serde::Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    let j = serde_json::to_value(v).map_err(|e| crate::RunError::new_err(e.to_string()))?;
    json_to_py(py, &j)
}

//! Python values to labc's (vectors, gains, parameters, TOML tables) and labc's errors to Python
//! exceptions.

use crate::{DeclarationError, DesignError};
use labc::codegen::standalone::EmitError;
use labc::interpreted::{ModelError, SourceModel};
use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyOSError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use std::collections::BTreeMap;
use std::fmt;

/// An item of an argument in messages (`ahead[2]`, `params["a1"]`; a whole argument is a
/// `&str`), formatted only when a message is made: a step reads its arguments without
/// allocating.
#[derive(Clone, Copy)]
pub(crate) enum Name<'a> {
    /// Item `k` of an argument.
    Index(&'a str, usize),
    /// The item of an argument by key.
    Key(&'a str, &'a str),
}

impl fmt::Display for Name<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Name::Index(what, k) => write!(f, "{what}[{k}]"),
            Name::Key(what, key) => write!(f, "{what}[{key:?}]"),
        }
    }
}

/// Fills `out` with the `n` finite numbers of `obj` (a float64 NumPy array, or any sequence of
/// numbers); `what` names the argument in messages.
pub(crate) fn fill(
    obj: &Bound<'_, PyAny>,
    what: impl fmt::Display + Copy,
    n: usize,
    out: &mut [f64],
) -> PyResult<()> {
    debug_assert_eq!(out.len(), n);
    if let Ok(a) = obj.cast::<PyArray1<f64>>() {
        // Element by element under the GIL, any strides: no borrow of the array outlives this
        // call, so neither the borrow registry (`try_readonly`, which costs more than the step
        // itself) nor a copy into a new vector is needed.
        let len = a.len();
        if len != n {
            return Err(length_error(what, n, len));
        }
        for (i, o) in out.iter_mut().enumerate() {
            *o = a.get_owned([i]).expect("an index below the length");
        }
    } else if let Ok(l) = obj.cast::<PyList>() {
        fill_items(l.iter(), l.len(), what, n, out)?;
    } else if let Ok(t) = obj.cast::<PyTuple>() {
        fill_items(t.iter(), t.len(), what, n, out)?;
    } else {
        if obj.is_instance_of::<PyString>() {
            return Err(PyTypeError::new_err(format!(
                "`{what}`: expected a sequence of {n} numbers, got a string"
            )));
        }
        let v: Vec<f64> = obj.extract().map_err(|_| {
            let shape = obj
                .getattr("shape")
                .map(|s| format!(" of shape {s}"))
                .unwrap_or_default();
            PyTypeError::new_err(format!(
                "`{what}`: expected a sequence of {n} numbers, got {}{shape}",
                type_name(obj)
            ))
        })?;
        if v.len() != n {
            return Err(length_error(what, n, v.len()));
        }
        out.copy_from_slice(&v);
    }
    finite(what, out)
}

/// [`fill`] from the `len` items of a list or a tuple.
fn fill_items<'py>(
    items: impl Iterator<Item = Bound<'py, PyAny>>,
    len: usize,
    what: impl fmt::Display + Copy,
    n: usize,
    out: &mut [f64],
) -> PyResult<()> {
    if len != n {
        return Err(length_error(what, n, len));
    }
    for (o, item) in out.iter_mut().zip(items) {
        *o = element(&item, what)?;
    }
    Ok(())
}

/// One element of a list or tuple as a number (a float fast, else anything `float()` takes but
/// a bool or a string).
fn element(item: &Bound<'_, PyAny>, what: impl fmt::Display) -> PyResult<f64> {
    if let Ok(f) = item.cast::<PyFloat>() {
        return Ok(f.value());
    }
    if item.is_instance_of::<PyBool>() || item.is_instance_of::<PyString>() {
        return Err(PyTypeError::new_err(format!(
            "`{what}`: expected numbers, got {}",
            type_name(item)
        )));
    }
    item.extract::<f64>().map_err(|_| {
        PyTypeError::new_err(format!(
            "`{what}`: expected numbers, got {}",
            type_name(item)
        ))
    })
}

/// [`fill`] into a new vector.
pub(crate) fn vector(
    obj: &Bound<'_, PyAny>,
    what: impl fmt::Display + Copy,
    n: usize,
) -> PyResult<Vec<f64>> {
    let mut v = vec![0.0; n];
    fill(obj, what, n, &mut v)?;
    Ok(v)
}

fn length_error(what: impl fmt::Display, n: usize, got: usize) -> PyErr {
    PyValueError::new_err(format!("`{what}`: expected {n} values, got {got}"))
}

/// Every value finite, else a `ValueError` naming the first that is not.
pub(crate) fn finite(what: impl fmt::Display, v: &[f64]) -> PyResult<()> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(PyValueError::new_err(format!(
            "`{what}[{i}]` is {}: every value must be finite",
            v[i]
        ))),
    }
}

/// One finite number.
pub(crate) fn number(obj: &Bound<'_, PyAny>, what: impl fmt::Display + Copy) -> PyResult<f64> {
    if obj.is_instance_of::<PyBool>() {
        return Err(PyTypeError::new_err(format!(
            "`{what}`: expected a number, got a bool"
        )));
    }
    let v: f64 = obj.extract().map_err(|_| {
        PyTypeError::new_err(format!(
            "`{what}`: expected a number, got {}",
            type_name(obj)
        ))
    })?;
    if !v.is_finite() {
        return Err(PyValueError::new_err(format!(
            "`{what}` is {v}: it must be finite"
        )));
    }
    Ok(v)
}

pub(crate) fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "an object".to_string())
}

/// Gains by name (`None`: every gain not named), as the user gave them.
pub(crate) type GainItems = Vec<(Option<String>, f64)>;

/// The gains as items for [`labc::check::resolve_gains`] (`labc check --gains`'s rules): a
/// number (every gain), or a dict by state name or group (`tracked`, `sacrificed`). `None`:
/// the default.
pub(crate) fn gain_items(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<GainItems>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(None);
    };
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut items = Vec::new();
        for (k, v) in d.iter() {
            let name: String = k.extract().map_err(|_| {
                PyTypeError::new_err(format!(
                    "`gains`: keys are state names (or `tracked`, `sacrificed`), got {}",
                    type_name(&k)
                ))
            })?;
            let value = number(&v, Name::Key("gains", &name))?;
            items.push((Some(name), value));
        }
        return Ok(Some(items));
    }
    if obj.is_instance_of::<PyFloat>() || obj.is_instance_of::<PyInt>() {
        return Ok(Some(vec![(None, number(obj, "gains")?)]));
    }
    Err(PyTypeError::new_err(format!(
        "`gains`: expected a number or a dict by state name (or `tracked`, `sacrificed`), got {}",
        type_name(obj)
    )))
}

/// The parameter values in declaration order: `None` (a model without parameters), a dict by
/// name (every one), or a sequence in declaration order.
pub(crate) fn params(m: &SourceModel, obj: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<f64>> {
    let names = m.param_names();
    let map: BTreeMap<String, f64> = match obj.filter(|o| !o.is_none()) {
        None => BTreeMap::new(),
        Some(o) => {
            if let Ok(d) = o.cast::<PyDict>() {
                let mut map = BTreeMap::new();
                for (k, v) in d.iter() {
                    let name: String = k.extract().map_err(|_| {
                        PyTypeError::new_err(format!(
                            "`params`: keys are parameter names, got {}",
                            type_name(&k)
                        ))
                    })?;
                    let value = number(&v, Name::Key("params", &name))?;
                    map.insert(name, value);
                }
                map
            } else {
                let v = vector(o, "params", names.len())?;
                names.iter().cloned().zip(v).collect()
            }
        }
    };
    m.params_by_name(&map).map_err(model_error)
}

/// The integral action: a number (`K` for every integrator) or a dict `{"ki": K or [K…],
/// "window": W, "limit": L, "back_calculation": β}` (window and limit default to none, β to 1).
pub(crate) fn integral(
    obj: Option<&Bound<'_, PyAny>>,
    n: usize,
) -> PyResult<Option<labc::codegen::interpret::IntegralSettings>> {
    use labc::codegen::interpret::IntegralSettings;
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(None);
    };
    if n == 0 {
        return Err(DesignError::new_err(
            "`integral`: the design declares no integral action",
        ));
    }
    let ki = |v: &Bound<'_, PyAny>| -> PyResult<Vec<f64>> {
        if v.is_instance_of::<PyFloat>() || v.is_instance_of::<PyInt>() {
            Ok(vec![number(v, "integral.ki")?; n])
        } else {
            vector(v, "integral.ki", n)
        }
    };
    let Ok(d) = obj.cast::<PyDict>() else {
        return Ok(Some(IntegralSettings::new(ki(obj)?)));
    };
    let mut s = IntegralSettings::new(Vec::new());
    let mut have_ki = false;
    for (k, v) in d.iter() {
        let key: String = k.extract()?;
        // A window or a limit may be infinite (none).
        let wide = |what: &str| -> PyResult<f64> {
            let x: f64 = v
                .extract()
                .map_err(|_| PyTypeError::new_err(format!("`integral.{what}`: a number")))?;
            if x.is_nan() {
                return Err(PyValueError::new_err(format!("`integral.{what}` is NaN")));
            }
            Ok(x)
        };
        match key.as_str() {
            "ki" => {
                s.ki = ki(&v)?;
                have_ki = true;
            }
            "window" => s.window = wide("window")?,
            "limit" => s.limit = wide("limit")?,
            "back_calculation" => s.back_calculation = number(&v, "integral.back_calculation")?,
            other => {
                return Err(PyValueError::new_err(format!(
                    "`integral`: unknown key `{other}`; the keys are ki, window, limit, back_calculation"
                )))
            }
        }
    }
    if !have_ki {
        return Err(PyValueError::new_err("`integral`: `ki` is missing"));
    }
    Ok(Some(s))
}

/// A Python value as TOML (dicts, lists and tuples, strings, bools, ints and floats).
pub(crate) fn to_toml(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<toml::Value> {
    if obj.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(obj.extract()?));
    }
    if obj.is_instance_of::<PyInt>() {
        return match obj.extract::<i64>() {
            Ok(i) => Ok(toml::Value::Integer(i)),
            Err(_) => Ok(toml::Value::Float(obj.extract()?)),
        };
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(obj.extract()?));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(obj.extract()?));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        return Ok(toml::Value::Table(table(d, what)?));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() || obj.hasattr("shape")? {
        let items: Vec<Bound<'_, PyAny>> = obj.try_iter()?.collect::<PyResult<_>>()?;
        return Ok(toml::Value::Array(
            items
                .iter()
                .enumerate()
                .map(|(k, v)| to_toml(v, &format!("{what}[{k}]")))
                .collect::<PyResult<_>>()?,
        ));
    }
    // NumPy scalars and other numbers.
    if let Ok(x) = obj.extract::<f64>() {
        return Ok(toml::Value::Float(x));
    }
    Err(PyTypeError::new_err(format!(
        "`{what}`: {} cannot be given here (numbers, strings, bools, lists and dicts can)",
        type_name(obj)
    )))
}

/// A dict as a TOML table.
pub(crate) fn table(d: &Bound<'_, PyDict>, what: &str) -> PyResult<toml::Table> {
    let mut t = toml::Table::new();
    for (k, v) in d.iter() {
        let key: String = k.extract().map_err(|_| {
            PyTypeError::new_err(format!("`{what}`: keys are strings, got {}", type_name(&k)))
        })?;
        if v.is_none() {
            continue;
        }
        let value = to_toml(&v, &format!("{what}.{key}"))?;
        t.insert(key, value);
    }
    Ok(t)
}

/// A declaration error as `labc.DeclarationError` with `line`, `column` and `messages`.
pub(crate) fn declaration_error(e: &EmitError) -> PyErr {
    let err = DeclarationError::new_err(e.to_string());
    Python::attach(|py| {
        let value = err.value(py);
        let first = e.diagnostics.iter().find_map(|d| d.at);
        let messages: Vec<String> = e.diagnostics.iter().map(|d| d.to_string()).collect();
        let _ = value.setattr("line", first.map(|(l, _)| l));
        let _ = value.setattr("column", first.map(|(_, c)| c));
        let _ = value.setattr("messages", messages);
    });
    err
}

/// A [`ModelError`] as the exception a Python caller expects.
pub(crate) fn model_error(e: ModelError) -> PyErr {
    match &e {
        ModelError::Read { .. } => PyOSError::new_err(e.to_string()),
        ModelError::Declaration(d) => declaration_error(d),
        ModelError::UnknownParameter { .. } | ModelError::MissingParameter { .. } => {
            PyValueError::new_err(e.to_string())
        }
        ModelError::NoDesign { .. } | ModelError::Setup(_) => DesignError::new_err(e.to_string()),
    }
}

//! `labc.simulate` and `labc.run_scenario`: the shared harness, the whole loop in Rust.

use crate::controller::Controller;
use crate::convert::{self, model_error, type_name, Name};
use crate::model::Model;
use crate::{guard, SimulationError};
use labc::core::harness::{SimConfig, Trace};
use labc::core::metrics::Metrics;
use labc::Model as _;
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString, PyTuple};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One controller's run: the samples as arrays (one row per sample) and its metrics.
#[pyclass(module = "labc", frozen)]
pub struct Run {
    /// The controller's name.
    #[pyo3(get)]
    name: String,
    /// Sample times `t_n` (s).
    #[pyo3(get)]
    t: Py<PyArray1<f64>>,
    /// Plant states `x_n`, columns as `state_names`.
    #[pyo3(get)]
    states: Py<PyArray2<f64>>,
    /// The references `z_ref,n`, columns as `tracked_names`.
    #[pyo3(get)]
    reference: Py<PyArray2<f64>>,
    /// The controller's commands `u_n`, columns as `command_names`.
    #[pyo3(get)]
    commands: Py<PyArray2<f64>>,
    /// The inputs the plant received (after disturbances and limits), columns as
    /// `input_names`.
    #[pyo3(get)]
    applied: Py<PyArray2<f64>>,
    /// Per sample, whether a limit clipped an applied input.
    #[pyo3(get)]
    saturated: Py<PyArray1<bool>>,
    /// The plant's states.
    #[pyo3(get)]
    state_names: Vec<String>,
    /// The tracked states.
    #[pyo3(get)]
    tracked_names: Vec<String>,
    /// The controller's commands.
    #[pyo3(get)]
    command_names: Vec<String>,
    /// The plant's inputs.
    #[pyo3(get)]
    input_names: Vec<String>,
    /// `cost` (paper eq. (45), `Σ ½ Σ e²` over all samples), `cost_after_settle`, `iae` and
    /// `ise` (per tracked state), `max_error`, `effort` (`Σ ‖u_n − u_n−1‖²`),
    /// `saturated_fraction`, `saturated_after_settle`, `clamped_fraction`, `chatter`,
    /// `max_violation` (the largest violation of the controller's constraints, or of the
    /// plant's limits, by its commands).
    #[pyo3(get)]
    metrics: Py<PyDict>,
}

#[pymethods]
impl Run {
    fn __repr__(&self) -> String {
        Python::attach(|py| {
            let cost = self
                .metrics
                .bind(py)
                .get_item("cost")
                .ok()
                .flatten()
                .map(|c| c.to_string())
                .unwrap_or_default();
            format!("labc.Run({:?}, cost={cost})", self.name)
        })
    }
}

fn matrix<'py>(py: Python<'py>, rows: &[Vec<f64>], cols: usize) -> Py<PyArray2<f64>> {
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    let a = PyArray1::from_vec(py, flat);
    a.reshape([rows.len(), cols])
        .expect("rows of equal length")
        .unbind()
}

fn run_of(
    py: Python<'_>,
    name: String,
    trace: &Trace,
    m: &Metrics,
    violation: f64,
) -> PyResult<Run> {
    let metrics = PyDict::new(py);
    metrics.set_item("cost", m.cost)?;
    metrics.set_item("cost_after_settle", m.cost_after_settle)?;
    metrics.set_item("iae", m.iae.clone())?;
    metrics.set_item("ise", m.ise.clone())?;
    metrics.set_item("max_error", m.max_error)?;
    metrics.set_item("effort", m.effort)?;
    metrics.set_item("saturated_fraction", m.saturated_fraction)?;
    metrics.set_item("saturated_after_settle", m.saturated_after_settle)?;
    metrics.set_item("clamped_fraction", m.clamped_fraction)?;
    metrics.set_item("chatter", m.chatter)?;
    metrics.set_item("max_violation", violation)?;
    Ok(Run {
        name,
        t: PyArray1::from_slice(py, &trace.time).unbind(),
        states: matrix(py, &trace.states, trace.state_names.len()),
        reference: matrix(py, &trace.reference, trace.tracked_names.len()),
        commands: matrix(py, &trace.commands, trace.command_names.len()),
        applied: matrix(py, &trace.applied, trace.plant_input_names.len()),
        saturated: PyArray1::from_slice(py, &trace.saturated).unbind(),
        state_names: trace.state_names.clone(),
        tracked_names: trace.tracked_names.clone(),
        command_names: trace.command_names.clone(),
        input_names: trace.plant_input_names.clone(),
        metrics: metrics.unbind(),
    })
}

fn sim_error(e: impl std::fmt::Display) -> PyErr {
    SimulationError::new_err(e.to_string())
}

/// The plant: a `Model` with `params`, a built-in plant's name, or a scenario `[plant]` table.
fn plant_of(
    plant: &Bound<'_, PyAny>,
    params: Option<&Bound<'_, PyAny>>,
    initial: Option<&Bound<'_, PyAny>>,
    limits: Option<&Bound<'_, PyAny>>,
) -> PyResult<labc::scenario::parts::Plant> {
    if let Ok(m) = plant.cast::<Model>() {
        let m = m.get().m()?;
        let p = convert::params(&m, params)?;
        let model = m.plant(&p).map_err(model_error)?;
        let initial = match initial.filter(|o| !o.is_none()) {
            None => BTreeMap::new(),
            Some(o) => by_name(o, "initial", model.state_names())?,
        };
        let limits = match limits.filter(|o| !o.is_none()) {
            None => None,
            Some(o) => Some(by_name(o, "limits", model.input_names())?),
        };
        return labc::scenario::parts::model_plant(
            Box::new(model),
            m.input_limits(),
            &initial,
            limits.as_ref(),
            Path::new("<plant>"),
        )
        .map_err(sim_error);
    }
    if params.is_some_and(|p| !p.is_none()) {
        return Err(PyValueError::new_err(
            "`params` is for a Model plant; a built-in plant takes `preset` or `scale` in its table",
        ));
    }
    let mut table = if let Ok(s) = plant.cast::<PyString>() {
        let mut t = toml::Table::new();
        t.insert("model".into(), toml::Value::String(s.to_string()));
        t
    } else if let Ok(d) = plant.cast::<PyDict>() {
        convert::table(d, "plant")?
    } else {
        return Err(PyTypeError::new_err(format!(
            "`plant`: expected a labc.Model, a built-in plant's name or a scenario [plant] dict, got {}",
            type_name(plant)
        )));
    };
    for (key, v) in [("initial", initial), ("limits", limits)] {
        if let Some(v) = v.filter(|o| !o.is_none()) {
            table.insert(key.into(), convert::to_toml(v, key)?);
        }
    }
    labc::scenario::parts::plant(table, Path::new("<plant>")).map_err(sim_error)
}

/// Values by name (a dict; the names are checked with the values) or in order (a sequence of
/// numbers or None, `names` long; None leaves a name out).
fn by_name(obj: &Bound<'_, PyAny>, what: &str, names: &[&str]) -> PyResult<BTreeMap<String, f64>> {
    let mut out = BTreeMap::new();
    if let Ok(d) = obj.cast::<PyDict>() {
        for (k, v) in d.iter() {
            let k: String = k.extract()?;
            let value = convert::number(&v, Name::Key(what, &k))?;
            out.insert(k, value);
        }
        return Ok(out);
    }
    let items: Vec<Bound<'_, PyAny>> = obj.try_iter()?.collect::<PyResult<_>>()?;
    if items.len() != names.len() {
        return Err(PyValueError::new_err(format!(
            "`{what}`: expected {} values ({}), got {}",
            names.len(),
            names.join(", "),
            items.len()
        )));
    }
    for (i, v) in items.iter().enumerate() {
        if !v.is_none() {
            out.insert(
                names[i].to_string(),
                convert::number(v, Name::Index(what, i))?,
            );
        }
    }
    Ok(out)
}

/// The controllers, by name: one, a list (named by their names), or a dict by name.
fn controllers_of<'py>(obj: &Bound<'py, PyAny>) -> PyResult<Vec<(String, Bound<'py, Controller>)>> {
    let one = |v: &Bound<'py, PyAny>| -> PyResult<Bound<'py, Controller>> {
        v.cast::<Controller>().cloned().map_err(|_| {
            PyTypeError::new_err(format!(
                "`controllers`: expected labc.Controller objects, got {}",
                type_name(v)
            ))
        })
    };
    if let Ok(d) = obj.cast::<PyDict>() {
        return d
            .iter()
            .map(|(k, v)| Ok((k.extract::<String>()?, one(&v)?)))
            .collect();
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut out: Vec<(String, Bound<'py, Controller>)> = Vec::new();
        for v in obj.try_iter()? {
            let c = one(&v?)?;
            let mut name = c.get().name.clone();
            let mut k = 2;
            while out.iter().any(|(n, _)| *n == name) {
                name = format!("{}-{k}", c.get().name);
                k += 1;
            }
            out.push((name, c));
        }
        return Ok(out);
    }
    let c = one(obj)?;
    let name = c.get().name.clone();
    Ok(vec![(name, c)])
}

/// Runs each controller against the plant on the reference, the whole loop in Rust (RK4 with
/// `substeps` per period, the command held; limits and disturbances applied), and returns a
/// dict of `labc.Run` by controller name.
///
/// `plant`: a `labc.Model` (with `params`; `initial` and `limits` as dicts by name or
/// sequences; limits default to the declared ones), a built-in plant's name
/// (`"pioneer-dynamic"`, `"pioneer-kinematic"`, `"vessel"`), or a scenario file's `[plant]`
/// table as a dict (`{"model": "pioneer-dynamic", "preset": "p3dx-laser", …}`).
/// `controllers`: a `labc.Controller`, a list of them, or a dict by name. `reference`: a
/// scenario file's `[reference]` table (`{"kind": "eight"}`, `{"kind": "circle", "center": [0,
/// 0], "radius": 1, "speed": 0.2}`, …). `disturbances`: a list of `[[disturbance]]` tables.
/// `duration`, `substeps` and `settle_time` are checked as a scenario file's; `settle_time`
/// defaults to 10 s, or half the duration when it is under 20 s.
#[pyfunction]
#[pyo3(signature = (plant, controllers, reference, duration, *, params = None, initial = None,
    limits = None, substeps = 10, settle_time = None, disturbances = None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    plant: &Bound<'py, PyAny>,
    controllers: &Bound<'py, PyAny>,
    reference: &Bound<'py, PyDict>,
    duration: f64,
    params: Option<&Bound<'py, PyAny>>,
    initial: Option<&Bound<'py, PyAny>>,
    limits: Option<&Bound<'py, PyAny>>,
    substeps: usize,
    settle_time: Option<f64>,
    disturbances: Option<&Bound<'py, PyAny>>,
) -> PyResult<BTreeMap<String, Run>> {
    guard(|| {
        let controllers = controllers_of(controllers)?;
        // Each run's timing as a scenario file's, at its controller's period, before any work.
        let settles = controllers
            .iter()
            .map(|(_, c)| {
                let period = c.get().lock().inner.as_dyn().period();
                labc::scenario::parts::timing(
                    period,
                    duration,
                    substeps,
                    settle_time,
                    Path::new("<simulate>"),
                )
                .map_err(|e| PyValueError::new_err(e.to_string()))
            })
            .collect::<PyResult<Vec<f64>>>()?;
        let p = plant_of(plant, params, initial, limits)?;
        let reference = labc::scenario::parts::reference(
            convert::table(reference, "reference")?,
            duration,
            Path::new("<reference>"),
        )
        .map_err(sim_error)?;
        let mut dist = Vec::new();
        if let Some(ds) = disturbances.filter(|o| !o.is_none()) {
            for (n, d) in ds.try_iter()?.enumerate() {
                let d = d?;
                let d = d.cast::<PyDict>().map_err(|_| {
                    PyTypeError::new_err(format!("`disturbances[{n}]`: expected a dict"))
                })?;
                dist.push(
                    labc::scenario::parts::disturbance(
                        p.model.as_ref(),
                        n,
                        convert::table(d, "disturbance")?,
                        Path::new("<disturbances>"),
                    )
                    .map_err(sim_error)?,
                );
            }
        }
        let config = SimConfig {
            duration,
            substeps,
            limits: p.limits.clone(),
            disturbances: dist,
        };
        let mut out = BTreeMap::new();
        for ((name, c), settle) in controllers.into_iter().zip(settles) {
            let c_ref = c.get();
            let mut c = c_ref.lock();
            let period = c.inner.as_dyn().period();
            let trace = labc::core::harness::simulate(
                p.model.as_ref(),
                &p.initial,
                c.inner.as_dyn_mut(),
                reference.as_ref(),
                &config,
            )
            .map_err(|e| sim_error(format!("controller `{name}`: {e}")))?;
            let m = labc::core::metrics::compute(&trace, period, settle);
            let violation = labc::scenario::parts::max_violation(
                c_ref.constraints.as_ref(),
                c.inner.as_dyn().input_names(),
                &p.limits,
                &trace.commands,
            );
            out.insert(name.clone(), run_of(py, name, &trace, &m, violation)?);
        }
        Ok(out)
    })
}

/// Runs a scenario file as `labc run` does (without writing its report) and returns a dict of
/// `labc.Run` by controller name; `controller` keeps one.
#[pyfunction]
#[pyo3(signature = (path, controller = None))]
pub fn run_scenario(
    py: Python<'_>,
    path: PathBuf,
    controller: Option<&str>,
) -> PyResult<BTreeMap<String, Run>> {
    guard(|| {
        let mut s = labc::scenario::Scenario::load(&path).map_err(sim_error)?;
        if let Some(name) = controller {
            if s.controller_names(name).is_none() {
                return Err(PyValueError::new_err(format!(
                    "{}: no controller `{name}`; the controllers are: {}",
                    path.display(),
                    s.controller_names_all().join(", ")
                )));
            }
            s.retain(name);
        }
        let mut out = BTreeMap::new();
        for r in s.run().map_err(sim_error)? {
            out.insert(
                r.name.clone(),
                run_of(py, r.name.clone(), &r.trace, &r.metrics, r.max_violation)?,
            );
        }
        Ok(out)
    })
}

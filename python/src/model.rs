//! `labc.Model`: a `labc_model!` declaration read at run time, and `labc.CheckResult`.

use crate::controller::Controller;
use crate::convert::{self, model_error};
use crate::{guard, DesignError};
use labc::check::{CheckError, CheckOptions};
use labc::codegen::stability::Settings;
use labc::interpreted::SourceModel;
use labc::Extrapolation;
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::PathBuf;

/// A plant declared with `labc_model!`, read from text at run time and derived as the macro
/// derives it.
///
/// `Model(source, name=None)` reads the declaration (the text of a Rust file, or the
/// `labc_model! { … }` item alone); `name` picks one model when the text declares several.
/// `Model.from_file(path, name=None)` reads a file and `Model.builtin(name)` one of the models
/// labc ships (`labc.builtin_models()`). A declaration that does not parse or derive raises
/// `labc.DeclarationError` with the line and column of its first message.
#[pyclass(module = "labc", frozen)]
pub struct Model {
    /// The declaration's text.
    source: String,
    /// Where it came from, for messages (`<string>`, the file's path, `<builtin …>`).
    label: String,
    /// The model asked for.
    name: Option<String>,
}

#[pymethods]
impl Model {
    #[new]
    #[pyo3(signature = (source, name = None))]
    fn new(source: &str, name: Option<&str>) -> PyResult<Self> {
        guard(|| Model::read(source.to_string(), "<string>".into(), name))
    }

    /// Reads the model `name` (optional when the file declares one) from the Rust file at
    /// `path`.
    #[staticmethod]
    #[pyo3(signature = (path, name = None))]
    fn from_file(path: PathBuf, name: Option<&str>) -> PyResult<Self> {
        guard(|| {
            let text = std::fs::read_to_string(&path).map_err(|e| {
                model_error(labc::interpreted::ModelError::Read {
                    path: path.clone(),
                    error: e.to_string(),
                })
            })?;
            let text = text
                .strip_prefix('\u{feff}')
                .map(str::to_string)
                .unwrap_or(text);
            Model::read(text, path.display().to_string(), name)
        })
    }

    /// One of the models labc ships, by name (`labc.builtin_models()` lists them).
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        guard(|| {
            let Some((_, source)) = labc::models::DECLARATIONS.iter().find(|(n, _)| *n == name)
            else {
                let known: Vec<&str> = labc::models::DECLARATIONS.iter().map(|(n, _)| *n).collect();
                return Err(PyValueError::new_err(format!(
                    "labc ships no model `{name}`; it ships: {}",
                    known.join(", ")
                )));
            };
            Model::read(source.to_string(), format!("<builtin {name}>"), None)
        })
    }

    /// The model's name.
    #[getter]
    fn name(&self) -> PyResult<String> {
        Ok(self.m()?.name())
    }

    /// The states' names, in declaration order.
    #[getter]
    fn states(&self) -> PyResult<Vec<String>> {
        Ok(self.m()?.state_names())
    }

    /// The inputs' names.
    #[getter]
    fn inputs(&self) -> PyResult<Vec<String>> {
        Ok(input_names(&self.m()?))
    }

    /// The parameters' names.
    #[getter]
    fn params(&self) -> PyResult<Vec<String>> {
        Ok(self.m()?.param_names())
    }

    /// The tracked states (the references' order); empty without a design.
    #[getter]
    fn tracked(&self) -> PyResult<Vec<String>> {
        Ok(design_states(&self.m()?, |d| &d.tracked))
    }

    /// The sacrificed states; empty without a design.
    #[getter]
    fn sacrificed(&self) -> PyResult<Vec<String>> {
        Ok(design_states(&self.m()?, |d| &d.sacrificed))
    }

    /// The gains' names, in the order a controller takes them (the tracked states, then the
    /// decided sacrificed states); empty without a design.
    #[getter]
    fn gains(&self) -> PyResult<Vec<String>> {
        Ok(self.m()?.gain_names().unwrap_or_default())
    }

    /// Whether the model declares a design (tracked, sacrificed, discretisation), so that it has a
    /// controller.
    #[getter]
    fn has_design(&self) -> PyResult<bool> {
        Ok(self.m()?.code().is_some())
    }

    /// Whether the design is in continuous time (its step reads the reference's rate instead of
    /// the next sample).
    #[getter]
    fn continuous(&self) -> PyResult<bool> {
        Ok(self.m()?.code().is_some_and(|c| c.program().continuous()))
    }

    /// The declared symmetric input limits per input (`None`: none declared).
    #[getter]
    fn input_limits(&self) -> PyResult<Vec<Option<f64>>> {
        Ok(self.m()?.input_limits())
    }

    /// The derivation step by step (as `labc explain` prints it), or the model's rows when it
    /// declares no design.
    fn derive(&self) -> PyResult<String> {
        Ok(labc::codegen::explain_derived(self.m()?.derived()))
    }

    /// `ẋ = f(x) + g(x) u` at state `x`, input `u` and the parameters (a dict by name or a
    /// sequence in declaration order; None for a model without parameters), as a float64 array.
    #[pyo3(signature = (x, u, params = None))]
    fn derivative<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        params: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        guard(|| {
            use labc::Model as _;
            let m = self.m()?;
            let p = convert::params(&m, params)?;
            let plant = m.plant(&p).map_err(model_error)?;
            let x = convert::vector(x, "x", plant.state_names().len())?;
            let u = convert::vector(u, "u", plant.input_names().len())?;
            let mut dx = vec![0.0; x.len()];
            plant.derivative(&x, &u, &mut dx);
            Ok(PyArray1::from_vec(py, dx))
        })
    }

    /// The model's LABC controller, interpreted (bit for bit what the compiled controller
    /// computes).
    ///
    /// `params`: a dict by name or a sequence in declaration order (None without parameters);
    /// `gains`: a number (every gain), a dict by state (an unnamed gain takes its group's
    /// value), or `{"tracked": k, "sacrificed": k}`; `period` in seconds; `extrapolation`:
    /// `"zero"`, `"first"`, `"second"` or `"quadratic"` (the design's default when None);
    /// `integral`: `K` or `{"ki": K or [K…], "window": W, "limit": L, "back_calculation": β}`
    /// for a design with integral action.
    #[pyo3(signature = (params, gains, period, extrapolation = None, integral = None))]
    fn controller(
        &self,
        params: Option<&Bound<'_, PyAny>>,
        gains: &Bound<'_, PyAny>,
        period: &Bound<'_, PyAny>,
        extrapolation: Option<&str>,
        integral: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Controller> {
        guard(|| {
            let m = self.m()?;
            let period = convert::number(period, "period")?;
            let p = convert::params(&m, params)?;
            // A model without a design is refused here (`NoDesign`, a DesignError).
            let g = gain_values(&m, Some(gains))?;
            let e = extrapolation_of(extrapolation)?;
            let integral = convert::integral(integral, integrators(&m))?;
            let mut c = m.controller(&p, &g, period, e).map_err(model_error)?;
            if let Some(s) = &integral {
                c.set_integral(s)
                    .map_err(|e| DesignError::new_err(e.to_string()))?;
            }
            Ok(Controller::interpreted(c, m.name()))
        })
    }

    /// `labc check`: the design's closed loop on its own model, linearised about a straight
    /// line at `speed` and `heading` (or a circle of `radius`), with the same settings as
    /// `controller` (gains default to 0.5, 1 in continuous time). `flow=True` closes the loop
    /// on the model's flow (RK4) for an Euler design; `cascades=True` also analyses the other
    /// cascade design of the declaration.
    #[pyo3(signature = (params = None, gains = None, period = 0.1, *, extrapolation = None,
        integral = None, speed = 0.3, heading = 0.0, radius = None, flow = false, cascades = false))]
    #[allow(clippy::too_many_arguments)]
    fn check(
        &self,
        params: Option<&Bound<'_, PyAny>>,
        gains: Option<&Bound<'_, PyAny>>,
        period: f64,
        extrapolation: Option<String>,
        integral: Option<&Bound<'_, PyAny>>,
        speed: f64,
        heading: f64,
        radius: Option<f64>,
        flow: bool,
        cascades: bool,
    ) -> PyResult<CheckResult> {
        guard(|| {
            let m = self.m()?;
            let p = convert::params(&m, params)?;
            // A model without a design is refused here (`NoDesign`, a DesignError).
            let gains = gain_values(&m, gains)?;
            let settings = Settings {
                params: p,
                gains,
                period,
                extrapolation: extrapolation_of(extrapolation.as_deref())?,
                integral: convert::integral(integral, integrators(&m))?,
                on_flow: flow,
            };
            // The nominal motion and the cascades; the design's settings are in `settings`.
            let o = CheckOptions {
                file: PathBuf::new(),
                model: None,
                gains: None,
                params: None,
                integral: None,
                period,
                extrapolation: None,
                speed,
                heading,
                radius,
                flow,
                map: false,
                map_gains: None,
                grid: 50,
                range: None,
                out: None,
                cascades,
            };
            let r = labc::check::check_settings(&m, &o, settings).map_err(check_error)?;
            Ok(CheckResult::from(r))
        })
    }

    fn __repr__(&self) -> PyResult<String> {
        let m = self.m()?;
        Ok(format!(
            "labc.Model({:?}: states {:?}, inputs {:?}, params {:?})",
            m.name(),
            m.state_names(),
            input_names(&m),
            m.param_names()
        ))
    }
}

impl Model {
    /// Derives `source`'s model `name` (checking it), kept as text.
    fn read(source: String, label: String, name: Option<&str>) -> PyResult<Self> {
        SourceModel::parse(&source, &label, name).map_err(model_error)?;
        Ok(Model {
            source,
            label,
            name: name.map(str::to_string),
        })
    }

    /// The derived model: derived once per thread (a derivation holds the parser's tokens,
    /// which stay on their thread), then taken from the thread's cache.
    pub(crate) fn m(&self) -> PyResult<SourceModel> {
        SourceModel::parse(&self.source, &self.label, self.name.as_deref()).map_err(model_error)
    }
}

fn input_names(m: &SourceModel) -> Vec<String> {
    m.derived()
        .model
        .inputs
        .iter()
        .map(|i| i.to_string())
        .collect()
}

fn design_states(
    m: &SourceModel,
    pick: impl Fn(&labc::codegen::model::DesignSpec) -> &Vec<usize>,
) -> Vec<String> {
    let model = &m.derived().model;
    model
        .design
        .as_ref()
        .map(|d| {
            pick(d)
                .iter()
                .map(|&i| model.states[i].to_string())
                .collect()
        })
        .unwrap_or_default()
}

/// The gain values in the controller's order (the default, 0.5 or 1 in continuous time, when
/// `None`).
fn gain_values(m: &SourceModel, gains: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<f64>> {
    let names = m.gain_names().map_err(model_error)?;
    let code = m.code().expect("gain_names checked the design");
    let Some(items) = convert::gain_items(gains)? else {
        let default = if code.program().continuous() {
            1.0
        } else {
            0.5
        };
        return Ok(vec![default; names.len()]);
    };
    let items: Vec<(Option<&str>, f64)> = items.iter().map(|(n, v)| (n.as_deref(), *v)).collect();
    let tracked: Vec<String> = code.tracked_names().iter().map(|s| s.to_string()).collect();
    labc::check::resolve_gains(&items, &names, &tracked)
        .map_err(|e| PyValueError::new_err(format!("`gains`: {e}")))
}

/// The number of integrators of the model's design (0 without a design).
fn integrators(m: &SourceModel) -> usize {
    m.code().map_or(0, |c| c.program().integrators.len())
}

pub(crate) fn extrapolation_of(name: Option<&str>) -> PyResult<Option<Extrapolation>> {
    match name {
        None => Ok(None),
        Some(e) => Extrapolation::from_name(e).map(Some).ok_or_else(|| {
            PyValueError::new_err(format!(
                "`extrapolation`: `{e}` is not zero, first, second or quadratic"
            ))
        }),
    }
}

fn check_error(e: CheckError) -> PyErr {
    match &e {
        CheckError::Model(m) => model_error(m.clone()),
        // The option's name as the keyword argument (`--gains` is `gains`).
        CheckError::Option { option, message } => PyValueError::new_err(format!(
            "`{}`: {message}",
            option.trim_start_matches("--").replace('-', "_")
        )),
        _ => DesignError::new_err(e.to_string()),
    }
}

/// What `Model.check` found: the linearised closed loop of the design on its own model.
#[pyclass(module = "labc", frozen)]
pub struct CheckResult {
    /// The spectral radius ρ of the linearised loop (stable below 1).
    #[pyo3(get)]
    rho: f64,
    /// `"stable"`, `"marginal"` or `"unstable"`.
    #[pyo3(get)]
    verdict: String,
    /// The gains used, by name.
    #[pyo3(get)]
    gains: Vec<(String, f64)>,
    /// Every mode, slowest first: dicts with `eigenvalue` (complex), `modulus`,
    /// `multiplicity` and `lives_in` (the states and memories it lives in, with weights).
    #[pyo3(get)]
    modes: Vec<Py<PyAny>>,
    /// The design's levels: dicts with `level`, `rows`, `decides` and `lag`.
    #[pyo3(get)]
    levels: Vec<Py<PyAny>>,
    /// The states and memories the slowest mode lives in, largest first.
    #[pyo3(get)]
    slowest_in: Vec<String>,
    /// The nominal motion's speed (a circle's, adjusted to whole laps).
    #[pyo3(get)]
    speed: f64,
    /// `"Euler map"` or the flow the loop was closed on.
    #[pyo3(get)]
    design_map: String,
    /// Where the design's first step fails from rest with these parameters.
    #[pyo3(get)]
    warnings: Vec<String>,
    /// With `cascades=True`: `[(name, rho or the reason it was not analysed)]`, the declared
    /// design first.
    #[pyo3(get)]
    cascades: Option<Vec<(String, Py<PyAny>)>>,
    /// The text `labc check` prints.
    #[pyo3(get)]
    text: String,
}

impl From<labc::check::CheckResult> for CheckResult {
    fn from(r: labc::check::CheckResult) -> Self {
        use pyo3::types::{PyComplex, PyDict};
        let text = r.text();
        let rep = &r.report;
        Python::attach(|py| {
            let dict = |f: &dyn Fn(&Bound<'_, PyDict>) -> PyResult<()>| -> Py<PyAny> {
                let d = PyDict::new(py);
                f(&d).expect("a dict takes string keys");
                d.into_any().unbind()
            };
            let modes = rep
                .modes
                .iter()
                .map(|m| {
                    dict(&|d| {
                        d.set_item(
                            "eigenvalue",
                            PyComplex::from_doubles(py, m.eigenvalue.re, m.eigenvalue.im),
                        )?;
                        d.set_item("modulus", m.modulus)?;
                        d.set_item("multiplicity", m.multiplicity)?;
                        d.set_item("lives_in", m.lives_in.clone())
                    })
                })
                .collect();
            let levels = rep
                .levels
                .iter()
                .map(|l| {
                    dict(&|d| {
                        d.set_item("level", l.level)?;
                        d.set_item("rows", l.rows.clone())?;
                        d.set_item("decides", l.decides.clone())?;
                        d.set_item("lag", l.lag)
                    })
                })
                .collect();
            let cascades = r.cascades.as_ref().map(|both| {
                both.iter()
                    .map(|(name, res)| {
                        let v: Py<PyAny> = match res {
                            Ok(rep) => rep
                                .spectral_radius
                                .into_pyobject(py)
                                .expect("a float")
                                .into_any()
                                .unbind(),
                            Err(e) => e
                                .clone()
                                .into_pyobject(py)
                                .expect("a str")
                                .into_any()
                                .unbind(),
                        };
                        (name.clone(), v)
                    })
                    .collect()
            });
            CheckResult {
                rho: rep.spectral_radius,
                verdict: rep.verdict().name().to_string(),
                gains: r.gains.clone(),
                modes,
                levels,
                slowest_in: rep
                    .modes
                    .first()
                    .map(|m| m.lives_in.iter().map(|(l, _)| l.clone()).collect())
                    .unwrap_or_default(),
                speed: rep.speed,
                design_map: rep.design_map.to_string(),
                warnings: r.warnings.clone(),
                cascades,
                text,
            }
        })
    }
}

#[pymethods]
impl CheckResult {
    /// Whether ρ is below 1 by more than the analysis's margin.
    #[getter]
    fn stable(&self) -> bool {
        self.verdict == "stable"
    }

    fn __repr__(&self) -> String {
        format!(
            "labc.CheckResult(rho={}, verdict={:?})",
            self.rho, self.verdict
        )
    }

    fn __str__(&self) -> String {
        self.text.clone()
    }
}

//! `labc.Controller`: a LABC controller interpreted from a declaration, or a controller labc
//! ships (compiled: the paper's C1–C8 and the vessel's) built from a scenario table.

use crate::convert::{self, Name};
use crate::{guard, SimulationError, StepError};
use labc::core::constrain::InputConstraints;
use labc::interpreted::InterpretedController;
use labc::{Reference, StepInput};
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::Path;
use std::sync::{Mutex, MutexGuard, PoisonError};

pub(crate) enum Inner {
    /// A declaration's controller program, run by the interpreter.
    Interpreted(Box<InterpretedController>),
    /// A controller labc ships, compiled.
    Compiled(Box<dyn labc::Controller + Send>),
}

impl Inner {
    pub(crate) fn as_dyn(&self) -> &dyn labc::Controller {
        match self {
            Inner::Interpreted(c) => c.as_ref(),
            Inner::Compiled(c) => c.as_ref(),
        }
    }

    pub(crate) fn as_dyn_mut(&mut self) -> &mut dyn labc::Controller {
        match self {
            Inner::Interpreted(c) => c.as_mut(),
            Inner::Compiled(c) => c.as_mut(),
        }
    }
}

/// A tracking controller: `step` gives the command for a measured state and the reference.
///
/// Made by `Model.controller(…)` (the declaration's LABC controller, interpreted: bit for bit
/// what the compiled controller computes) or `Controller.from_spec(table, period)` (a
/// controller labc ships, compiled, from a scenario file's `[[controller]]` table: the paper's
/// LABC kinds `labc-c1` … `labc-c5`, `labc-dynamic`, `labc-vessel`, … and the literature's
/// `point-ahead`, `vfo`, `kanayama`, `los-pid`).
#[pyclass(module = "labc", frozen)]
pub struct Controller {
    /// The controller and its argument buffers; a lock, so that the object may move between
    /// threads (one step at a time).
    core: Mutex<Core>,
    pub(crate) name: String,
    /// Its own constraints (a scenario table's `constraints`, already applied to its commands),
    /// for a run's largest violation.
    pub(crate) constraints: Option<InputConstraints>,
    /// What a step needs besides the state and `z_ref,n`, and why.
    needs: Needs,
}

/// Why a step needs `ref_next`, `rates` and `accels` (`None`: it does not).
struct Needs {
    next: Option<&'static str>,
    rates: Option<&'static str>,
    accels: Option<&'static str>,
}

/// What a step changes: the controller, and the buffers its arguments are read into (sized
/// once, so that a step allocates nothing but its result).
pub(crate) struct Core {
    pub(crate) inner: Inner,
    state: Vec<f64>,
    now: Vec<f64>,
    next: Vec<f64>,
    rate: Vec<f64>,
    acc: Vec<f64>,
    preview: Vec<f64>,
    measured: Vec<Option<f64>>,
    applied: Vec<f64>,
    u: Vec<f64>,
}

impl Controller {
    pub(crate) fn interpreted(mut c: InterpretedController, name: String) -> Self {
        let p = c.interpreter().code().program();
        let needs = Needs {
            next: (!p.continuous()).then_some("a discrete-time design aims at z_ref,n+1"),
            rates: p
                .continuous()
                .then_some("a continuous-time design reads ż_ref,n"),
            accels: p
                .reads_accelerations()
                .then_some("the design reads the reference's accelerations"),
        };
        Controller::with(Inner::Interpreted(Box::new(c)), name, None, needs)
    }

    fn compiled(
        c: Box<dyn labc::Controller + Send>,
        name: String,
        constraints: Option<InputConstraints>,
    ) -> Self {
        // As the harness drives it: every reference argument.
        let needs = Needs {
            next: Some("a controller from `from_spec` reads it"),
            rates: Some("a controller from `from_spec` reads them"),
            accels: Some("a controller from `from_spec` reads them"),
        };
        Controller::with(Inner::Compiled(c), name, constraints, needs)
    }

    fn with(
        inner: Inner,
        name: String,
        constraints: Option<InputConstraints>,
        needs: Needs,
    ) -> Self {
        let c = inner.as_dyn();
        let (ns, nu, nt) = (
            c.state_names().len(),
            c.input_names().len(),
            c.tracked_names().len(),
        );
        let core = Core {
            inner,
            state: vec![0.0; ns],
            now: vec![0.0; nt],
            next: vec![0.0; nt],
            rate: vec![0.0; nt],
            acc: vec![0.0; nt],
            preview: Vec::new(),
            measured: vec![None; nu],
            applied: vec![0.0; nu],
            u: vec![0.0; nu],
        };
        Controller {
            core: Mutex::new(core),
            name,
            constraints,
            needs,
        }
    }

    /// The controller, locked for this thread.
    pub(crate) fn lock(&self) -> MutexGuard<'_, Core> {
        self.core.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Reads the optional reference argument `obj` into `buf`: whether it was given; `needed` says
/// why the step cannot go without it.
fn optional(
    obj: Option<&Bound<'_, PyAny>>,
    what: &str,
    buf: &mut [f64],
    needed: Option<&str>,
) -> PyResult<bool> {
    match (obj.filter(|o| !o.is_none()), needed) {
        (Some(o), _) => {
            convert::fill(o, what, buf.len(), buf)?;
            Ok(true)
        }
        (None, Some(why)) => Err(PyValueError::new_err(format!("`{what}` is needed: {why}"))),
        (None, None) => Ok(false),
    }
}

#[pymethods]
impl Controller {
    /// A controller labc ships, from a scenario file's `[[controller]]` table as a dict
    /// (`{"kind": "labc-c2", "gains": {"x": 0.85, …}}`, `{"kind": "kanayama", "kx": 10, …}`;
    /// `name` defaults to the kind), at `period` seconds. A relative model file is read from the
    /// working folder.
    #[staticmethod]
    fn from_spec(spec: &Bound<'_, PyDict>, period: f64) -> PyResult<Controller> {
        guard(|| {
            let mut t = convert::table(spec, "spec")?;
            let name = t
                .get("name")
                .or_else(|| t.get("kind"))
                .and_then(|v| v.as_str())
                .unwrap_or("controller")
                .to_string();
            t.entry("name")
                .or_insert_with(|| toml::Value::String(name.clone()));
            // A table's `constraints` are already in the controller (its commands are the
            // constrained optimum); they are kept for a run's largest violation.
            let (c, constraints) =
                labc::scenario::parts::controller(t, period, Path::new("<spec>"))
                    .map_err(|e| SimulationError::new_err(e.to_string()))?;
            Ok(Controller::compiled(c, name, constraints))
        })
    }

    /// The command for the measured `state` (the design model's states) and the reference.
    ///
    /// `ref_now` is `z_ref,n`, `ref_next` `z_ref,n+1` (tracked states, in the model's
    /// `tracked` order). Keywords: `rates` (`ż_ref,n`; a continuous-time design reads it instead
    /// of `ref_next`), `accels` (`z̈_ref,n`, for a design that reads them), `ahead` (rows
    /// `z_ref,n+2 …` for a predictive design; else extrapolated from the rates, or along
    /// `ref_now → ref_next`), `measured` (per input, the plant's measured input or None: a
    /// trapezoidal design's present inputs), `time` (`t_n`, for a controller that reads it). A
    /// controller from `from_spec` takes `ref_next`, `rates` and `accels` as the harness gives
    /// them. Returns the command as a float64 array; raises `labc.StepError` when the step
    /// cannot be taken (the memory is then left as it was).
    #[pyo3(signature = (state, ref_now, ref_next = None, *, rates = None, accels = None,
        ahead = None, measured = None, time = 0.0))]
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
        ref_now: &Bound<'py, PyAny>,
        ref_next: Option<&Bound<'py, PyAny>>,
        rates: Option<&Bound<'py, PyAny>>,
        accels: Option<&Bound<'py, PyAny>>,
        ahead: Option<&Bound<'py, PyAny>>,
        measured: Option<&Bound<'py, PyAny>>,
        time: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        guard(|| {
            let mut core = self.lock();
            let core = &mut *core;
            let (ns, nt) = (core.state.len(), core.now.len());
            convert::fill(state, "state", ns, &mut core.state)?;
            convert::fill(ref_now, "ref_now", nt, &mut core.now)?;
            let have_next = optional(ref_next, "ref_next", &mut core.next, self.needs.next)?;
            let have_rate = optional(rates, "rates", &mut core.rate, self.needs.rates)?;
            let have_acc = optional(accels, "accels", &mut core.acc, self.needs.accels)?;
            core.preview.clear();
            if let Some(a) = ahead.filter(|o| !o.is_none()) {
                if !have_next {
                    return Err(PyValueError::new_err(
                        "`ref_next` is needed: `ahead` continues from it",
                    ));
                }
                core.preview.extend_from_slice(&core.now);
                core.preview.extend_from_slice(&core.next);
                for (k, row) in a.try_iter()?.enumerate() {
                    let start = core.preview.len();
                    core.preview.resize(start + nt, 0.0);
                    convert::fill(
                        &row?,
                        Name::Index("ahead", k),
                        nt,
                        &mut core.preview[start..],
                    )?;
                }
            }
            core.measured.fill(None);
            if let Some(ms) = measured.filter(|o| !o.is_none()) {
                let nu = core.measured.len();
                let mut given = 0;
                for (j, it) in ms.try_iter()?.enumerate() {
                    let it = it?;
                    if j < nu && !it.is_none() {
                        core.measured[j] = Some(convert::number(&it, Name::Index("measured", j))?);
                    }
                    given = j + 1;
                }
                if given != nu {
                    return Err(PyValueError::new_err(format!(
                        "`measured`: expected {nu} values (one per input, None where not measured), got {given}"
                    )));
                }
            }
            if !time.is_finite() {
                return Err(PyValueError::new_err(format!(
                    "`time` is {time}: it must be finite"
                )));
            }
            let reference = Reference {
                now: &core.now,
                next: if have_next { &core.next } else { &[] },
                rate: if have_rate { &core.rate } else { &[] },
                accel: if have_acc { &core.acc } else { &[] },
                preview: &core.preview,
            };
            let input = StepInput {
                time,
                state: &core.state,
                measured_inputs: &core.measured,
                reference,
            };
            core.inner
                .as_dyn_mut()
                .step(&input, &mut core.u)
                .map_err(|e| StepError::new_err(e.to_string()))?;
            Ok(PyArray1::from_slice(py, &core.u))
        })
    }

    /// Tells the controller the input the plant actually received (after limits): a design
    /// with integral back-calculation or a held command reads it at the next step.
    fn applied(&self, u: &Bound<'_, PyAny>) -> PyResult<()> {
        guard(|| {
            let mut core = self.lock();
            let core = &mut *core;
            let n = core.applied.len();
            convert::fill(u, "u", n, &mut core.applied)?;
            core.inner.as_dyn_mut().applied(&core.applied);
            Ok(())
        })
    }

    /// Clears the memory (past decided references, integrals): the next step is a first step.
    fn reset(&self) {
        self.lock().inner.as_dyn_mut().reset();
    }

    /// The memory by label (past decided references `theta_ez[n-1]`, integrals, the last
    /// command), as a dict; None for a compiled controller from `from_spec`.
    #[getter]
    fn memory<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let mut core = self.lock();
        let Inner::Interpreted(c) = &mut core.inner else {
            return Ok(None);
        };
        let interp = c.interpreter();
        let d = PyDict::new(py);
        for (label, value) in interp.memory_labels().into_iter().zip(interp.memory()) {
            d.set_item(label, value)?;
        }
        Ok(Some(d))
    }

    /// The decided sacrificed references of the last step (`z̄_ez,n+1`, in `sacrificed` order);
    /// None for a compiled controller.
    #[getter]
    fn sacrificed_reference(&self) -> Option<Vec<f64>> {
        match &mut self.lock().inner {
            Inner::Interpreted(c) => Some(c.interpreter().sacrificed_reference().to_vec()),
            Inner::Compiled(_) => None,
        }
    }

    /// Whether the last step took a closed form's least-squares best instead of an exact
    /// solution.
    #[getter]
    fn clamped(&self) -> bool {
        self.lock().inner.as_dyn().clamped()
    }

    /// The controller's name (its model's, or the spec's `name`).
    #[getter]
    fn name(&self) -> String {
        self.name.clone()
    }

    /// The states it reads, in order.
    #[getter]
    fn states(&self) -> Vec<&'static str> {
        self.lock().inner.as_dyn().state_names().to_vec()
    }

    /// The commands it outputs, in order.
    #[getter]
    fn inputs(&self) -> Vec<&'static str> {
        self.lock().inner.as_dyn().input_names().to_vec()
    }

    /// The tracked states (the references' order).
    #[getter]
    fn tracked(&self) -> Vec<&'static str> {
        self.lock().inner.as_dyn().tracked_names().to_vec()
    }

    /// The sacrificed states whose references it decides.
    #[getter]
    fn sacrificed(&self) -> Vec<&'static str> {
        self.lock().inner.as_dyn().decided_names().to_vec()
    }

    /// The sampling period (s).
    #[getter]
    fn period(&self) -> f64 {
        self.lock().inner.as_dyn().period()
    }

    /// Whether it is a continuous-time design (its step reads `rates` instead of `ref_next`).
    #[getter]
    fn continuous(&self) -> bool {
        self.needs.rates.is_some() && self.needs.next.is_none()
    }

    fn __repr__(&self) -> String {
        format!(
            "labc.Controller({:?}: states {:?} -> inputs {:?}, T = {})",
            self.name,
            self.states(),
            self.inputs(),
            self.period()
        )
    }
}

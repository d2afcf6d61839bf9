//! labc from Python: a declaration read at run time ([`labc::interpreted`]), its controller run
//! by the interpreter (bit for bit what the compiled controller computes), `labc check`, the
//! simulation harness and `labc emit`, as the Python module `labc`.
//!
//! Every entry point runs inside [`guard`]: a panic (a bug) becomes `labc.LabcError`, never an
//! abort, and every error a user's input can cause is a Python exception with the runtime's
//! message.

use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use std::collections::BTreeMap;

mod controller;
mod convert;
mod emit;
mod model;
mod sim;

pyo3::create_exception!(
    labc,
    LabcError,
    PyException,
    "Every error labc raises (besides ValueError for malformed arguments) derives from it."
);
pyo3::create_exception!(
    labc,
    DeclarationError,
    LabcError,
    "A `labc_model!` declaration that does not parse or derive. `line` and `column` give the \
     first message's place in the declaration (None when it has none); `messages` all of them."
);
pyo3::create_exception!(
    labc,
    DesignError,
    LabcError,
    "A setting the design refuses: a gain out of its range, a bad period, parameters, integral \
     action for a design without it, a model without a design."
);
pyo3::create_exception!(
    labc,
    StepError,
    LabcError,
    "A controller step that cannot be taken (a singular block, no solution): the runtime's \
     message. The controller's memory is left as it was before the step."
);
pyo3::create_exception!(
    labc,
    SimulationError,
    LabcError,
    "A scenario or simulation that cannot be set up or run (a bad scenario table or file, a \
     controller failing on the way, divergence)."
);

/// Runs `f`, turning a panic into `labc.LabcError` (a bug in labc, never the user's input): a
/// panic must not cross into Python as an abort or as a `BaseException` that `except Exception`
/// misses.
pub(crate) fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(no message)".to_string());
            Err(LabcError::new_err(format!(
                "internal error (a bug in labc, please report it): {what}"
            )))
        }
    }
}

/// Panics inside [`guard`]: the test that a panic reaches Python as `labc.LabcError`.
#[pyfunction]
fn _panic_for_test() -> PyResult<()> {
    guard(|| panic!("a panic raised on purpose"))
}

/// The names of the models labc ships (`Model.builtin` reads them).
#[pyfunction]
fn builtin_models() -> Vec<&'static str> {
    labc::models::DECLARATIONS.iter().map(|(n, _)| *n).collect()
}

/// The parameter sets of labc's built-in plants, by plant and preset:
/// `{"pioneer-dynamic": {"p3dx-laser": {"a1": …, …}, …}, "vessel": {"nominal": {…}}}` (the
/// values `simulate` uses for a built-in plant, and a declaration's `params` for the same
/// model).
#[pyfunction]
fn plant_presets() -> BTreeMap<&'static str, BTreeMap<&'static str, BTreeMap<&'static str, f64>>> {
    use labc::models::{DynamicPreset, PioneerDynamic, Vessel};
    let named = |names: &'static [&'static str], values: &[f64]| {
        names.iter().copied().zip(values.iter().copied()).collect()
    };
    let mut out = BTreeMap::new();
    out.insert(
        "pioneer-dynamic",
        DynamicPreset::ALL
            .iter()
            .map(|p| {
                (
                    p.name(),
                    named(PioneerDynamic::PARAM_NAMES, &p.model().param_values()),
                )
            })
            .collect(),
    );
    out.insert(
        "vessel",
        [(
            "nominal",
            named(Vessel::PARAM_NAMES, &Vessel::NOMINAL.param_values()),
        )]
        .into_iter()
        .collect(),
    );
    out
}

#[pymodule]
#[pyo3(name = "labc")]
fn labc_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("LabcError", py.get_type::<LabcError>())?;
    m.add("DeclarationError", py.get_type::<DeclarationError>())?;
    m.add("DesignError", py.get_type::<DesignError>())?;
    m.add("StepError", py.get_type::<StepError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add_class::<model::Model>()?;
    m.add_class::<model::CheckResult>()?;
    m.add_class::<controller::Controller>()?;
    m.add_class::<sim::Run>()?;
    m.add_function(wrap_pyfunction!(sim::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(sim::run_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(emit::emit, m)?)?;
    m.add_function(wrap_pyfunction!(emit::emit_files, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_models, m)?)?;
    m.add_function(wrap_pyfunction!(plant_presets, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_test, m)?)?;
    Ok(())
}

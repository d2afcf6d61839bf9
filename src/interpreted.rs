//! Plants and controllers declared in a Rust source file and read at run time: the
//! `labc_model!` declaration is derived as the macro derives it, and the controller program and
//! the dynamics are run by the interpreter ([`labc_codegen::interpret`]), which computes what the
//! compiled controller computes. A scenario file names such a model with
//! `model = { file = "plants/rover.rs", name = "Rover", params = { c = 1.3 } }`.
//!
//! ```
//! use labc::interpreted::SourceModel;
//! let source = r#"
//!     labc::labc_model! {
//!         /// A rover whose speed command is scaled by `c`.
//!         pub struct Rover;
//!         params { c }
//!         states { x, y, theta }
//!         inputs { v, w }
//!         dynamics {
//!             der(x) = c * v * cos(theta);
//!             der(y) = c * v * sin(theta);
//!             der(theta) = w;
//!         }
//!         tracked { x, y }
//!         sacrificed { theta }
//!         discretization = euler;
//!     }
//! "#;
//! let m = SourceModel::parse(source, "rover.rs", None).unwrap();
//! let params = m.params_by_name(&[("c".to_string(), 1.3)].into()).unwrap();
//! let mut c = m.controller(&params, &[0.8, 0.8, 0.8], 0.1, None).unwrap();
//! let plant = m.plant(&params).unwrap();
//! # use labc::{Controller, Model, Reference, StepInput};
//! let input = StepInput {
//!     time: 0.0,
//!     state: &[0.0, 0.0, 0.0],
//!     measured_inputs: &[],
//!     reference: Reference { now: &[0.0, 0.0], next: &[0.13, 0.0], rate: &[0.0; 2], accel: &[0.0; 2], preview: &[] },
//! };
//! let mut u = [0.0; 2];
//! c.step(&input, &mut u).unwrap();
//! assert!((u[0] - 1.0).abs() < 1e-12 && u[1].abs() < 1e-12);
//! assert_eq!(plant.state_names(), ["x", "y", "theta"]);
//! ```

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::Path;
use std::rc::Rc;
use std::sync::Arc;

use labc_codegen::interpret::{Code, IntegralSettings, InterpretedModel, Interpreter, SetupError};
use labc_codegen::Derived;
use labc_core::{ControlError, Controller, DesignError, Extrapolation, Model, StepInput};

/// One model of a source file, derived and ready to be interpreted.
pub struct SourceModel {
    derived: Rc<Derived>,
    code: Option<Arc<Code>>,
    label: String,
}

impl std::fmt::Debug for SourceModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SourceModel")
            .field("name", &self.name())
            .field("file", &self.label)
            .finish()
    }
}

impl SourceModel {
    /// Reads `path` and derives its model `name` (which may be left out when the file declares
    /// one).
    ///
    /// # Errors
    /// [`ModelError::Read`] when the file cannot be read; [`ModelError::Declaration`] when it
    /// does not parse, declares no model, several without `name`, none of that name, or the
    /// model is rejected (each message at its `file:line:column`).
    pub fn load(path: &Path, name: Option<&str>) -> Result<Self, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|e| ModelError::Read {
            path: path.to_path_buf(),
            error: e.to_string(),
        })?;
        Self::parse(&text, &path.display().to_string(), name)
    }

    /// [`SourceModel::load`] from source text; `label` names the file in messages.
    ///
    /// # Errors
    /// As [`SourceModel::load`].
    pub fn parse(source: &str, label: &str, name: Option<&str>) -> Result<Self, ModelError> {
        let (derived, code) =
            derive_cached(source, name).map_err(|e| ModelError::Declaration(e.in_file(label)))?;
        Ok(SourceModel {
            derived,
            code,
            label: label.to_string(),
        })
    }

    /// The model's name.
    pub fn name(&self) -> String {
        self.derived.model.name.to_string()
    }

    /// The derived model and controller.
    pub fn derived(&self) -> &Derived {
        &self.derived
    }

    /// The compiled controller program, when the model declares a design.
    pub fn code(&self) -> Option<&Arc<Code>> {
        self.code.as_ref()
    }

    /// The parameters' names, in declaration order.
    pub fn param_names(&self) -> Vec<String> {
        self.derived
            .model
            .params
            .iter()
            .map(|p| p.to_string())
            .collect()
    }

    /// The states' names.
    pub fn state_names(&self) -> Vec<String> {
        self.derived
            .model
            .states
            .iter()
            .map(|p| p.to_string())
            .collect()
    }

    /// The names of the gains, in the order [`SourceModel::controller`] takes them (the tracked
    /// states, then the decided sacrificed states).
    ///
    /// # Errors
    /// [`ModelError::NoDesign`] when the model declares no design.
    pub fn gain_names(&self) -> Result<Vec<String>, ModelError> {
        let code = self.need_code()?;
        Ok(code
            .program()
            .gain_states
            .iter()
            .map(|&i| code.state_names()[i].to_string())
            .collect())
    }

    /// The parameter values in declaration order from a map by name.
    ///
    /// # Errors
    /// [`ModelError::UnknownParameter`] or [`ModelError::MissingParameter`] by name, and a
    /// non-finite value as [`DesignError::NonFiniteParameter`] (in [`ModelError::Setup`]).
    pub fn params_by_name(&self, map: &BTreeMap<String, f64>) -> Result<Vec<f64>, ModelError> {
        let names = self.param_names();
        if let Some(bad) = map.keys().find(|k| !names.contains(k)) {
            return Err(ModelError::UnknownParameter {
                model: self.name(),
                name: bad.clone(),
                known: names,
            });
        }
        let values = names
            .iter()
            .map(|n| {
                map.get(n)
                    .copied()
                    .ok_or_else(|| ModelError::MissingParameter {
                        model: self.name(),
                        name: n.clone(),
                        known: names.clone(),
                    })
            })
            .collect::<Result<Vec<f64>, ModelError>>()?;
        for (n, &v) in names.iter().zip(&values) {
            labc_core::model::check_parameter(labc_codegen::interpret::intern(n), v)
                .map_err(|e| ModelError::Setup(SetupError::Design(e)))?;
        }
        Ok(values)
    }

    /// The declared symmetric input limits (`limits { … }`), per input.
    pub fn input_limits(&self) -> Vec<Option<f64>> {
        let m = &self.derived.model;
        (0..m.inputs.len())
            .map(|j| {
                m.input_limits
                    .get(j)
                    .copied()
                    .filter(|l| l.is_finite() && *l > 0.0)
            })
            .collect()
    }

    /// The model's dynamics as a simulation plant with `params`.
    ///
    /// # Errors
    /// [`ModelError::Setup`] for a wrong number of parameters or a non-finite one.
    pub fn plant(&self, params: &[f64]) -> Result<InterpretedPlant, ModelError> {
        let model = InterpretedModel::new(&self.derived.model, params)?;
        Ok(InterpretedPlant {
            states: intern_list(model.state_names()),
            inputs: intern_list(model.input_names()),
            model,
        })
    }

    /// The model's controller with `params`, `gains` (in [`SourceModel::gain_names`] order), the
    /// period and the extrapolation (the design's default when `None`).
    ///
    /// # Errors
    /// [`ModelError::NoDesign`], or what the generated `new` would reject (a gain out of range,
    /// a bad period) as [`ModelError::Setup`].
    pub fn controller(
        &self,
        params: &[f64],
        gains: &[f64],
        period: f64,
        extrapolation: Option<Extrapolation>,
    ) -> Result<InterpretedController, ModelError> {
        let code = Arc::clone(self.need_code()?);
        let interp =
            Interpreter::with_code(Arc::clone(&code), params, gains, period, extrapolation)?;
        Ok(InterpretedController {
            states: intern_list(code.state_names()),
            inputs: intern_list(code.input_names()),
            tracked: intern_list(code.tracked_names()),
            decided: intern_list(code.decided_names()),
            continuous: code.program().continuous(),
            accel: code.program().reads_accelerations(),
            integral: !code.program().integrators.is_empty(),
            interp: RefCell::new(interp),
            measured: vec![None; code.input_names().len()],
            ahead: vec![0.0; code.program().ahead() * code.tracked_names().len()],
            preview: code.program().preview(),
        })
    }

    fn need_code(&self) -> Result<&Arc<Code>, ModelError> {
        self.code.as_ref().ok_or_else(|| ModelError::NoDesign {
            file: self.label.clone(),
            model: self.name(),
        })
    }
}

/// Why a model read at run time cannot be used as asked.
#[derive(Clone, Debug, PartialEq)]
pub enum ModelError {
    /// The file cannot be read.
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// The system's message.
        error: String,
    },
    /// The declaration does not parse or derive: every message at its `file:line:column`.
    Declaration(labc_codegen::EmitError),
    /// The model declares no design, so it has no controller.
    NoDesign {
        /// The file (as it was named).
        file: String,
        /// The model.
        model: String,
    },
    /// A parameter map names a parameter the model does not have.
    UnknownParameter {
        /// The model.
        model: String,
        /// The name given.
        name: String,
        /// The model's parameters.
        known: Vec<String>,
    },
    /// A parameter map lacks one of the model's parameters.
    MissingParameter {
        /// The model.
        model: String,
        /// The missing parameter.
        name: String,
        /// The model's parameters.
        known: Vec<String>,
    },
    /// The controller or the plant refuses a setting (as the generated code would).
    Setup(SetupError),
}

impl From<SetupError> for ModelError {
    fn from(e: SetupError) -> Self {
        ModelError::Setup(e)
    }
}

impl std::fmt::Display for ModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let list = |names: &[String]| {
            if names.is_empty() {
                "(none)".to_string()
            } else {
                names.join(", ")
            }
        };
        match self {
            ModelError::Read { path, error } => write!(f, "{}: {error}", path.display()),
            ModelError::Declaration(e) => e.fmt(f),
            ModelError::NoDesign { file, model } => write!(
                f,
                "{file}: model `{model}` declares no design (`tracked`, `sacrificed`, `discretization`): it can be a plant, not a controller"
            ),
            ModelError::UnknownParameter { model, name, known } => write!(
                f,
                "`{model}` has no parameter `{name}`; its parameters are: {}",
                list(known)
            ),
            ModelError::MissingParameter { model, name, known } => write!(
                f,
                "missing parameter `{name}` of `{model}`; its parameters are: {}",
                list(known)
            ),
            ModelError::Setup(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for ModelError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ModelError::Declaration(e) => Some(e),
            ModelError::Setup(e) => Some(e),
            _ => None,
        }
    }
}

/// A derived model and its compiled controller program.
type Cached = (Rc<Derived>, Option<Arc<Code>>);

/// The most distinct declarations [`derive_cached`] keeps.
const CACHED_DECLARATIONS: usize = 64;

/// `source`'s model `name` derived and its controller compiled, once per distinct source text
/// and name on each thread (a derived model holds the parser's tokens, which stay on their
/// thread; at most [`CACHED_DECLARATIONS`] are kept, and the cache starts afresh when full). A
/// sweep or a tuner loads a scenario's file model once per run: derivation is done once per
/// thread, and the parser's source map (which keeps every text it has parsed on the thread, for
/// line and column numbers) does not grow with the runs. Errors are not kept.
fn derive_cached(
    source: &str,
    name: Option<&str>,
) -> Result<Cached, labc_codegen::standalone::EmitError> {
    use std::cell::RefCell;
    use std::collections::HashMap;
    type Key = (String, Option<String>);
    thread_local! {
        static CACHE: RefCell<HashMap<Key, Cached>> = RefCell::new(HashMap::new());
    }
    let key = (source.to_string(), name.map(str::to_string));
    if let Some(hit) = CACHE.with(|c| c.borrow().get(&key).cloned()) {
        return Ok(hit);
    }
    let derived = labc_codegen::derive_source(source, name)?;
    let code = derived
        .controller
        .as_ref()
        .map(|c| Code::new(&derived.model, &c.program));
    let entry = (Rc::new(derived), code);
    CACHE.with(|c| {
        let mut map = c.borrow_mut();
        if map.len() >= CACHED_DECLARATIONS {
            map.clear();
        }
        map.insert(key, entry.clone());
    });
    Ok(entry)
}

/// A `'static` list of interned names, leaked once per distinct list.
fn intern_list(names: &[&'static str]) -> &'static [&'static str] {
    use std::collections::HashSet;
    use std::sync::{Mutex, OnceLock};
    static LISTS: OnceLock<Mutex<HashSet<&'static [&'static str]>>> = OnceLock::new();
    let mut lists = LISTS
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(&l) = lists.get(names) {
        return l;
    }
    let l: &'static [&'static str] = Box::leak(names.to_vec().into_boxed_slice());
    lists.insert(l);
    l
}

/// A declared model's dynamics as a simulation plant ([`Model`]).
#[derive(Debug)]
pub struct InterpretedPlant {
    states: &'static [&'static str],
    inputs: &'static [&'static str],
    model: InterpretedModel<f64>,
}

impl Model for InterpretedPlant {
    fn state_names(&self) -> &'static [&'static str] {
        self.states
    }
    fn input_names(&self) -> &'static [&'static str] {
        self.inputs
    }
    fn drift(&self, x: &[f64], f: &mut [f64]) {
        self.model.drift(x, f);
    }
    fn input_matrix(&self, x: &[f64], g: &mut [f64]) {
        self.model.input_matrix(x, g);
    }
    fn derivative(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
        self.model.derivative(x, u, dx);
    }
}

/// A declared model's controller, interpreted, as the harness drives it ([`Controller`]).
#[derive(Debug)]
pub struct InterpretedController {
    states: &'static [&'static str],
    inputs: &'static [&'static str],
    tracked: &'static [&'static str],
    decided: &'static [&'static str],
    continuous: bool,
    accel: bool,
    integral: bool,
    interp: RefCell<Interpreter<f64>>,
    measured: Vec<Option<f64>>,
    /// `z_ref,n+2 …` of a predictive design (empty otherwise).
    ahead: Vec<f64>,
    preview: usize,
}

impl InterpretedController {
    /// Sets the integral action, as the generated `set_integral`.
    ///
    /// # Errors
    /// [`SetupError`] when the design has no integral action or a value is refused.
    pub fn set_integral(&mut self, settings: &IntegralSettings) -> Result<(), SetupError> {
        self.interp.get_mut().set_integral(settings)
    }

    /// Whether the design has integral action.
    pub fn has_integral(&self) -> bool {
        self.integral
    }

    /// The interpreter.
    pub fn interpreter(&mut self) -> &mut Interpreter<f64> {
        self.interp.get_mut()
    }
}

impl Controller for InterpretedController {
    fn state_names(&self) -> &'static [&'static str] {
        self.states
    }
    fn input_names(&self) -> &'static [&'static str] {
        self.inputs
    }
    fn tracked_names(&self) -> &'static [&'static str] {
        self.tracked
    }
    fn period(&self) -> f64 {
        self.interp.borrow().period()
    }
    fn reset(&mut self) {
        self.interp.get_mut().reset();
    }
    fn step(&mut self, input: &StepInput<'_>, command: &mut [f64]) -> Result<(), ControlError> {
        let second = if self.continuous {
            input.reference.rate
        } else {
            input.reference.next
        };
        let accel: &[f64] = if self.accel {
            input.reference.accel
        } else {
            &[]
        };
        for (j, m) in self.measured.iter_mut().enumerate() {
            *m = input.measured_inputs.get(j).copied().flatten();
        }
        labc_core::fill_reference_ahead(&input.reference, self.period(), &mut self.ahead);
        self.interp.get_mut().step_ahead_into(
            input.state,
            input.reference.now,
            second,
            accel,
            &self.ahead,
            &self.measured,
            command,
        )?;
        Ok(())
    }
    fn preview(&self) -> usize {
        self.preview
    }
    fn applied(&mut self, applied: &[f64]) {
        self.interp.get_mut().applied(applied);
    }
    fn design_matrix(&self, state: &[f64], a: &mut [f64]) -> bool {
        self.interp.borrow_mut().design_matrix(state, a);
        true
    }
    fn decided_names(&self) -> &'static [&'static str] {
        self.decided
    }
    fn clamped(&self) -> bool {
        self.interp.borrow().clamped()
    }
    fn set_reference_bounds(&mut self, lower: &[f64], upper: &[f64]) -> Result<(), DesignError> {
        let (l, u) = (lower.first().copied(), upper.first().copied());
        self.interp
            .get_mut()
            .set_reference_bounds(lower, upper)
            .map_err(|_| DesignError::InvalidReferenceBounds {
                state: "(a decided reference)",
                lower: l.unwrap_or(f64::NAN),
                upper: u.unwrap_or(f64::NAN),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A declaration parsed again on the same thread is the same derivation (one compiled
    /// program, not a second one), another name or text is derived afresh, and an error is
    /// reported each time.
    #[test]
    fn a_declaration_is_derived_once_per_thread() {
        let source = labc_models::PioneerKinematic::LABC_DECLARATION;
        let a = SourceModel::parse(source, "a.rs", None).unwrap();
        let b = SourceModel::parse(source, "b.rs", None).unwrap();
        assert!(Rc::ptr_eq(&a.derived, &b.derived));
        assert!(Arc::ptr_eq(a.code().unwrap(), b.code().unwrap()));
        assert_eq!(b.label, "b.rs");
        let other = format!("{source}\n");
        let c = SourceModel::parse(&other, "c.rs", None).unwrap();
        assert!(!Rc::ptr_eq(&a.derived, &c.derived));
        for label in ["x.rs", "y.rs"] {
            let e = SourceModel::parse("labc_model! { oops }", label, None).unwrap_err();
            let ModelError::Declaration(d) = &e else {
                panic!("{e}");
            };
            assert!(d
                .diagnostics
                .iter()
                .all(|d| d.file.as_deref() == Some(label)));
            assert!(e.to_string().starts_with(label), "{e}");
        }
    }
}

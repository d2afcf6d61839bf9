//! A scenario's parts built one at a time from TOML tables, each as the scenario file writes its
//! section: for a program that assembles a run itself (the Python module's `simulate`), with the
//! same checks and messages as [`Scenario::parse`](super::Scenario::parse).
//!
//! ```
//! use labc::scenario::parts;
//! use std::path::Path;
//! let table = |text: &str| text.parse::<toml::Table>().unwrap();
//! let at = Path::new("<python>");
//! let plant = parts::plant(table("model = \"pioneer-kinematic\"\ninitial = { x = 0.5 }"), at)
//!     .unwrap();
//! assert_eq!(plant.initial, [0.5, 0.0, 0.0]);
//! let reference = parts::reference(table("kind = \"eight\""), 60.0, at).unwrap();
//! assert_eq!(reference.dim(), 2);
//! let (c, _) = parts::controller(table("name = \"C2\"\nkind = \"labc-c2\"\ngain = 0.8"), 0.1, at)
//!     .unwrap();
//! assert_eq!(c.input_names(), ["v", "w"]);
//! let Err(e) = parts::reference(table("kind = \"spiral\""), 60.0, at) else {
//!     panic!("a spiral is no reference kind");
//! };
//! assert!(e.to_string().starts_with("<python>: "), "{e}");
//! ```

use super::*;

/// A plant built from a `[plant]` table.
pub struct Plant {
    /// The dynamics.
    pub model: Box<dyn Model>,
    /// The initial state (`initial`; unnamed states 0).
    pub initial: Vec<f64>,
    /// The symmetric input limits (`limits`, else the plant's nominal ones), by plant input.
    pub limits: Vec<Option<f64>>,
}

/// `table` as the section `T` of a scenario file (`what` names it in messages).
fn section<T: serde::de::DeserializeOwned>(
    table: toml::Table,
    what: &str,
    at: &Path,
) -> Result<T, ScenarioError> {
    toml::Value::Table(table)
        .try_into()
        .map_err(|e| ScenarioError(format!("{}: `{what}`: {}", at.display(), e.message())))
}

/// The plant of a `[plant]` table (`model`, `preset`, `initial`, `limits`, `scale`); `at` names
/// the source in messages and is the folder a file model's path is relative to.
///
/// # Errors
/// As the scenario file's `[plant]`: an unknown key, model or preset, a bad value, a model file
/// that cannot be read or derived.
pub fn plant(table: toml::Table, at: &Path) -> Result<Plant, ScenarioError> {
    let spec: PlantSpec = section(table, "plant", at)?;
    let (model, nominal) = Ctx { path: at }.plant(&spec)?;
    model_plant(model, nominal, &spec.initial, spec.limits.as_ref(), at)
}

/// A plant of the caller's `model` (a declaration read at run time, say) with its `nominal`
/// limits, its initial state by state name (unnamed states 0) and its limits by input name
/// (the nominal ones when `None`), checked as a `[plant]` table's `initial` and `limits`.
///
/// # Errors
/// An unknown state or input, a value out of range.
pub fn model_plant(
    model: Box<dyn Model>,
    nominal: Vec<Option<f64>>,
    initial: &BTreeMap<String, f64>,
    limits: Option<&BTreeMap<String, f64>>,
    at: &Path,
) -> Result<Plant, ScenarioError> {
    let cx = Ctx { path: at };
    let initial = cx.initial_state(model.as_ref(), initial)?;
    let limits = match limits {
        None => nominal,
        Some(map) => cx.limits(model.as_ref(), map)?,
    };
    Ok(Plant {
        model,
        initial,
        limits,
    })
}

/// The settling time of a run of `duration` seconds at `period` with `substeps` RK4 substeps,
/// checked as a scenario file's `period`, `duration`, `substeps` and `settle_time`: `settle_time`,
/// or its default (10 s, or half a shorter run).
///
/// # Errors
/// A period or duration not finite and positive, no sample or more than a run records, no or
/// too many substeps, a settling time outside `[0, duration)`.
pub fn timing(
    period: f64,
    duration: f64,
    substeps: usize,
    settle_time: Option<f64>,
    at: &Path,
) -> Result<f64, ScenarioError> {
    Ctx { path: at }.timing(period, duration, substeps, settle_time)
}

/// The reference of a `[reference]` table over a run of `duration` seconds.
///
/// # Errors
/// As the scenario file's `[reference]`.
pub fn reference(
    table: toml::Table,
    duration: f64,
    at: &Path,
) -> Result<Box<dyn Trajectory>, ScenarioError> {
    let spec: ReferenceSpec = section(table, "reference", at)?;
    Ctx { path: at }.reference(&spec, duration, &mut Vec::new())
}

/// Disturbance `n` (for messages) of a `[[disturbance]]` table, on `plant`.
///
/// # Errors
/// As the scenario file's `[[disturbance]]`.
pub fn disturbance(
    plant: &dyn Model,
    n: usize,
    table: toml::Table,
    at: &Path,
) -> Result<Disturbance, ScenarioError> {
    let spec: DisturbanceSpec = section(table, &format!("disturbance[{n}]"), at)?;
    Ctx { path: at }.disturbance(plant, n, &spec)
}

/// The controller of a `[[controller]]` table at period `t`, with its own constraints when it
/// declares any (`constraints`).
///
/// # Errors
/// As the scenario file's `[[controller]]`.
pub fn controller(
    table: toml::Table,
    t: f64,
    at: &Path,
) -> Result<(Box<dyn Controller + Send>, Option<InputConstraints>), ScenarioError> {
    let spec: ControllerSpec = section(table, "controller", at)?;
    positive(&t).map_err(|m| ScenarioError(format!("{}: `period`: {m}", at.display())))?;
    build_controller(&spec, 0, t, at)
}

/// The largest violation of a controller's constraints by its `commands` (its own, as
/// [`controller`] returns them, else the plant's `limits` on the commands by position), as the
/// summary's `max_violation`: 0 when every command meets them.
pub fn max_violation(
    own: Option<&InputConstraints>,
    command_names: &[&str],
    limits: &[Option<f64>],
    commands: &[Vec<f64>],
) -> f64 {
    match own {
        Some(c) => build::max_violation(c, commands),
        None => build::max_violation(&plant_limits(command_names, limits), commands),
    }
}

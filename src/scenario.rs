//! Scenario files: the true plant, the reference, disturbances, limits, duration and the
//! controllers to compare, as TOML. The format is documented in docs/scenarios.md
//! and exemplified under `scenarios/`.
//!
//! Everything is validated and every simulation run in memory before any file is written, so a
//! bad file or a failing run leaves the output folder as it was.

use labc_core::constrain::{Constrained, Fallback, InputConstraints};
use labc_core::harness::{
    simulate, Disturbance, DisturbanceShape, DisturbanceTarget, SimConfig, Trace,
};
use labc_core::metrics::{compute, Metrics};
use labc_core::trajectory::{paper, Planar, Sampled, Trajectory};
use labc_core::{Controller, Extrapolation, Model};
use labc_models::{
    DynamicPreset, Kanayama, KanayamaGains, LosPid, LosPidGains, PioneerContinuous,
    PioneerContinuousController, PioneerContinuousGains, PioneerDynamicContinuous,
    PioneerDynamicContinuousController, PioneerDynamicContinuousGains, PioneerDynamicController,
    PioneerDynamicGains, PioneerDynamicPredictiveController, PioneerDynamicPredictiveGains,
    PioneerExact, PioneerExactController, PioneerExactGains, PioneerExactIntegralGains,
    PioneerKinematic, PioneerKinematicController, PioneerKinematicGains, PioneerKinematicIntegral,
    PioneerKinematicIntegralController, PioneerKinematicIntegralGains,
    PioneerKinematicIntegralIntegralGains, PioneerTrapezoidal, PioneerTrapezoidalController,
    PioneerTrapezoidalGains, PointAhead, PointAheadGains, Vessel, VesselController, VesselGains,
    Vfo, VfoGains, COMMAND_LIMITS, VESSEL_LIMITS,
};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// A scenario could not be loaded or run. The message names the file, the key and the problem.
#[derive(Debug)]
pub struct ScenarioError(pub String);

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ScenarioError {}

/// The file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Name (defaults to the file stem).
    pub name: Option<String>,
    /// Sampling period T (s).
    pub period: f64,
    /// Simulated time (s).
    pub duration: f64,
    /// RK4 substeps per period (default 10).
    #[serde(default = "default_substeps")]
    pub substeps: usize,
    /// Start of the "after settling" cost window (s, default 10, or half the duration when the
    /// run is shorter than 20 s); in `[0, duration)`.
    #[serde(default = "default_settle")]
    pub settle_time: f64,
    /// The true plant.
    pub plant: PlantSpec,
    /// The reference trajectory.
    pub reference: ReferenceSpec,
    /// Command disturbances.
    #[serde(default)]
    pub disturbance: Vec<DisturbanceSpec>,
    /// Controllers to run.
    pub controller: Vec<ControllerSpec>,
}

fn default_substeps() -> usize {
    10
}

/// Not given in the file: resolved against the duration by [`Ctx::check_timing`].
fn default_settle() -> f64 {
    f64::NAN
}

/// The default start of the "after settling" window of a run of `duration` seconds.
fn default_settle_for(duration: f64) -> f64 {
    10.0f64.min(0.5 * duration)
}

/// `[plant]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSpec {
    /// The plant model: a built-in name, or a model declared in a source file.
    pub model: PlantModelSpec,
    /// Parameter preset of `pioneer-dynamic` (default `p3dx-laser`).
    pub preset: Option<PresetName>,
    /// Initial state by name; unnamed states start at 0.
    #[serde(default)]
    pub initial: BTreeMap<String, f64>,
    /// Symmetric input limits by plant-input name; when absent, the plant's nominal limits.
    pub limits: Option<BTreeMap<String, f64>>,
    /// Factors on the plant's parameters by name (`{ a1 = 1.1 }`: 10 % more than the preset's);
    /// parameters not named keep their value. `labc sweep` draws them.
    pub scale: Option<BTreeMap<String, f64>>,
}

/// `plant.model`: a built-in plant by name (`"pioneer-dynamic"`), or a `labc_model!` declared
/// in a Rust source file, interpreted (`{ file = "plants/rover.rs", name = "Rover", params = {
/// c = 1.3 } }`).
#[derive(Clone, Debug, Deserialize)]
#[serde(try_from = "toml::Value")]
pub enum PlantModelSpec {
    /// A built-in plant.
    Builtin(PlantModel),
    /// A model from a file.
    File(FileModelSpec),
}

impl TryFrom<toml::Value> for PlantModelSpec {
    type Error = String;
    fn try_from(v: toml::Value) -> Result<Self, String> {
        match v {
            toml::Value::Table(_) => FileModelSpec::deserialize(v)
                .map(PlantModelSpec::File)
                .map_err(|e| e.to_string().trim_end().to_string()),
            other => PlantModel::deserialize(other)
                .map(PlantModelSpec::Builtin)
                .map_err(|e| e.to_string().trim_end().to_string()),
        }
    }
}

impl PlantModelSpec {
    /// Its name in reports: the built-in name, or `file:Model`.
    pub fn name(&self) -> String {
        match self {
            PlantModelSpec::Builtin(m) => m.name().to_string(),
            PlantModelSpec::File(f) => f.describe(),
        }
    }
}

/// A model declared with `labc_model!` in a Rust source file: `{ file = "plants/rover.rs", name
/// = "Rover", params = { c = 1.3 } }`. The path is relative to the scenario file; `name` may be
/// left out when the file declares one model; every parameter must be given.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileModelSpec {
    /// The source file, relative to the scenario file.
    pub file: PathBuf,
    /// The model's name (its `struct`), when the file declares several.
    pub name: Option<String>,
    /// Every parameter of the model by name.
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
}

impl FileModelSpec {
    fn describe(&self) -> String {
        format!(
            "{}{}",
            self.file.display(),
            self.name
                .as_ref()
                .map(|n| format!(":{n}"))
                .unwrap_or_default()
        )
    }

    /// Loads the model, its path taken relative to the scenario file `scenario`.
    fn load(&self, scenario: &Path) -> Result<crate::interpreted::SourceModel, String> {
        let path = scenario
            .parent()
            .map_or_else(|| self.file.clone(), |d| d.join(&self.file));
        crate::interpreted::SourceModel::load(&path, self.name.as_deref())
    }
}

/// A built-in plant.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum PlantModel {
    /// The Pioneer dynamic model (14): the realistic plant for kinematic controllers.
    PioneerDynamic,
    /// The Pioneer kinematic unicycle (7).
    PioneerKinematic,
    /// The surface vessel with its nominal parameters and actuator limits.
    Vessel,
}

impl PlantModel {
    /// Its name in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            PlantModel::PioneerDynamic => "pioneer-dynamic",
            PlantModel::PioneerKinematic => "pioneer-kinematic",
            PlantModel::Vessel => "vessel",
        }
    }
}

/// `plant.preset`: an identified parameter set of the dynamic model (no 3-AT set is public).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum PresetName {
    /// Pioneer 3-DX with laser.
    P3dxLaser,
    /// Pioneer 3-DX without laser.
    P3dx,
    /// Pioneer 2 with onboard PC.
    Pioneer2Pc,
}

impl PresetName {
    /// The parameter set.
    pub fn preset(self) -> DynamicPreset {
        match self {
            PresetName::P3dxLaser => DynamicPreset::P3dxLaser,
            PresetName::P3dx => DynamicPreset::P3dx,
            PresetName::Pioneer2Pc => DynamicPreset::Pioneer2Pc,
        }
    }
}

/// `extrapolation` of a LABC controller, paper eq. (30).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ExtrapolationName {
    /// Order 0.
    Zero,
    /// Order 1.
    First,
    /// Order 2, the paper's (30).
    Second,
    /// The exact quadratic extrapolation.
    Quadratic,
}

impl ExtrapolationName {
    fn order(self) -> Extrapolation {
        match self {
            ExtrapolationName::Zero => Extrapolation::Zero,
            ExtrapolationName::First => Extrapolation::First,
            ExtrapolationName::Second => Extrapolation::Second,
            ExtrapolationName::Quadratic => Extrapolation::Quadratic,
        }
    }

    fn name(self) -> &'static str {
        match self {
            ExtrapolationName::Zero => "zero",
            ExtrapolationName::First => "first",
            ExtrapolationName::Second => "second",
            ExtrapolationName::Quadratic => "quadratic",
        }
    }
}

/// `[reference]`.
#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ReferenceSpec {
    /// `x = cx + ax sin(ωt)`, `y = cy + ay sin(2ωt)`.
    Eight {
        /// Default `[1, -1]`.
        center: Option<[f64; 2]>,
        /// Default `[2, 1]`.
        amplitude: Option<[f64; 2]>,
        /// Default 2π/60.
        omega: Option<f64>,
    },
    /// `x = x0 + v t`, `y = y0 + a sin(ωt)`.
    Sine {
        /// Default `[1, 1]`.
        start: Option<[f64; 2]>,
        /// Default 0.5.
        speed: Option<f64>,
        /// Default 1.
        amplitude: Option<f64>,
        /// Default 0.3.
        omega: Option<f64>,
    },
    /// A circle.
    Circle {
        /// Centre.
        center: [f64; 2],
        /// Radius.
        radius: f64,
        /// Angular rate (rad/s).
        omega: f64,
        /// Phase (default 0).
        phase: Option<f64>,
    },
    /// A straight line.
    Line {
        /// Start point.
        start: [f64; 2],
        /// Velocity.
        velocity: [f64; 2],
    },
    /// Lemniscate of Bernoulli.
    Lemniscate {
        /// Centre.
        center: [f64; 2],
        /// Half-width.
        size: f64,
        /// Rate (rad/s).
        omega: f64,
    },
    /// Samples from a CSV file (`t,x,y`), relative to the scenario file.
    Csv {
        /// The file.
        path: PathBuf,
    },
}

/// `[[disturbance]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceSpec {
    /// Plant input name (added to the command before the limits).
    pub input: Option<String>,
    /// Plant state name (added to its derivative: a force per unit mass, a current's velocity).
    pub state: Option<String>,
    /// The shape (default `pulse`).
    #[serde(default)]
    pub kind: DisturbanceKind,
    /// Pulse value.
    pub value: Option<f64>,
    /// Sine amplitude.
    pub amplitude: Option<f64>,
    /// Sine rate.
    pub omega: Option<f64>,
    /// Sine phase.
    pub phase: Option<f64>,
    /// Start time (default 0).
    pub start: Option<f64>,
    /// End time (default: forever).
    pub end: Option<f64>,
}

/// `disturbance.kind`.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum DisturbanceKind {
    /// `value` on `[start, end)`.
    #[default]
    Pulse,
    /// `amplitude · sin(omega · t + phase)` on `[start, end)`.
    Sine,
}

impl DisturbanceKind {
    fn name(self) -> &'static str {
        match self {
            DisturbanceKind::Pulse => "pulse",
            DisturbanceKind::Sine => "sine",
        }
    }
}

/// `[[controller]]`.
#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ControllerSpec {
    /// The LABC controller of a model declared in a source file (`model = { file = …, name =
    /// …, params = { … } }`), interpreted: any design the macro derives.
    Labc(LabcSpec),
    /// C1: the continuous-time LABC controller generated from `PioneerContinuous` (gains any
    /// `k > 0`; no extrapolation in continuous time).
    LabcC1(LabcSpec),
    /// C2: the Euler LABC controller generated from `PioneerKinematic`.
    LabcC2(LabcSpec),
    /// C3: the trapezoidal LABC controller generated from `PioneerTrapezoidal`.
    LabcC3(LabcSpec),
    /// C4: the continuous-time LABC controller generated from the dynamic Pioneer model (14)
    /// (`PioneerDynamicContinuous`, eqs. (15)–(18); gains any `k > 0`).
    LabcC4(LabcSpec),
    /// C5: the exact-map LABC controller with integral action generated from `PioneerExact`
    /// (eqs. (40)–(44)).
    LabcC5(LabcSpec),
    /// The Euler LABC controller generated from the dynamic Pioneer model (14).
    LabcDynamic(LabcSpec),
    /// The predictive (lead-shifted) Euler LABC controller generated from the dynamic Pioneer
    /// model (14) (`PioneerDynamicPredictive`; it reads the references three samples ahead).
    LabcDynamicPredictive(LabcSpec),
    /// The Euler LABC controller generated from the surface vessel.
    LabcVessel(LabcSpec),
    /// The predictive (lead-shifted) Euler LABC controller of the surface vessel
    /// (`VesselPredictive`; it reads the references three samples ahead).
    LabcVesselPredictive(LabcSpec),
    /// C8: Kanayama et al. 1990.
    Kanayama {
        /// Output name.
        name: String,
        /// `kx` (default 3).
        kx: Option<f64>,
        /// `ky` (default 9).
        ky: Option<f64>,
        /// `ktheta` (default 6).
        ktheta: Option<f64>,
    },
    /// C6: the point-ahead controller with saturated gains.
    PointAhead {
        /// Output name.
        name: String,
        /// `k` (1/s, default 1).
        k: Option<f64>,
        /// `l` (m/s, default 0.5).
        l: Option<f64>,
        /// The point-ahead distance `a` (m, default 0.2).
        a: Option<f64>,
    },
    /// C7: the VFO-type controller.
    Vfo {
        /// Output name.
        name: String,
        /// `kp` (1/s, default 1).
        kp: Option<f64>,
        /// `kpsi` (1/s, default 2).
        kpsi: Option<f64>,
    },
    /// Line-of-sight guidance with PID surge and heading control, for the vessel.
    LosPid {
        /// Output name.
        name: String,
        /// Look-ahead distance (m, default 5).
        lookahead: Option<f64>,
        /// Along-track gain (default 0.1).
        ks: Option<f64>,
        /// Surge proportional gain (default 1).
        kpu: Option<f64>,
        /// Surge integral gain (default 0.1).
        kiu: Option<f64>,
        /// Heading proportional gain (default 2).
        kppsi: Option<f64>,
        /// Heading integral gain (default 0.02).
        kipsi: Option<f64>,
        /// Yaw-rate gain (default 3).
        kdpsi: Option<f64>,
    },
}

/// The settings of a generated LABC controller, as written in its `[[controller]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LabcSpec {
    /// Output name (file `<name>.csv`).
    pub name: String,
    /// One gain for every state.
    pub gain: Option<f64>,
    /// Per-state gains by state name (`{ x = 0.9, y = 0.9, theta = 0.8 }`).
    pub gains: Option<BTreeMap<String, f64>>,
    /// `zero` (default), `first`, `second` or `quadratic`.
    pub extrapolation: Option<ExtrapolationName>,
    /// Integral action on the tracked states, for the kinds whose design has it (`labc-c2`, which
    /// then runs `PioneerKinematicIntegral`, and `labc-c5`).
    pub integral: Option<IntegralSpec>,
    /// Constraints on the command, solved in the least-squares step.
    pub constraints: Option<ConstraintSpec>,
    /// For `kind = "labc"`: the model declared in a source file whose controller runs.
    pub model: Option<FileModelSpec>,
    /// Symmetric bounds `|z̄_ez| ≤ b` on decided sacrificed references by state name
    /// (`{ v = 0.75, w = 1.745 }` for the dynamic robot's `V_ez`, `W_ez`).
    pub reference_bounds: Option<BTreeMap<String, f64>>,
}

/// `constraints = { limits = { v = 0.3, w = 0.8 }, rate = { v = 0.05 }, wheel = { track = 0.33,
/// speed = 0.32 }, fallback = "hold" }`: symmetric bounds and rate limits per step by command
/// name, the differential drive's wheel limits `|V ± track W / 2| ≤ speed` (controllers whose
/// commands are `V, W`), and what to do when the constrained solve fails (`hold` the last
/// feasible command, the default, or `error`). The command is the constrained least-squares
/// optimum of the controller's `A u = b` (box bounds by the exact small-box solver, wheel limits
/// by clarabel).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    /// `|u_i| ≤ limit` by command name.
    pub limits: Option<BTreeMap<String, f64>>,
    /// `|u_i,n − u_i,n−1| ≤ rate` by command name.
    pub rate: Option<BTreeMap<String, f64>>,
    /// Wheel limits.
    pub wheel: Option<WheelSpec>,
    /// `hold` (default) or `error`.
    pub fallback: Option<FallbackName>,
}

/// `wheel = { track = 0.33, speed = 0.32 }`.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WheelSpec {
    /// Distance between the wheels (m).
    pub track: f64,
    /// Wheel speed limit (m/s).
    pub speed: f64,
}

/// `constraints.fallback`.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum FallbackName {
    /// Hold the last feasible command.
    Hold,
    /// Fail the run.
    Error,
}

impl ConstraintSpec {
    /// The constraints on commands named `names`.
    fn constraints(&self, names: &[&str]) -> Result<InputConstraints, String> {
        let m = names.len();
        let mut c = InputConstraints::none(m);
        let index = |n: &str| {
            names.iter().position(|x| *x == n).ok_or_else(|| {
                format!(
                    "unknown command `{n}`; the commands are: {}",
                    names.join(", ")
                )
            })
        };
        for (n, &l) in self.limits.iter().flatten() {
            let i = index(n)?;
            if l.is_nan() || l <= 0.0 {
                return Err(format!("limit of `{n}` is {l}; it must be positive"));
            }
            c.lower[i] = -l;
            c.upper[i] = l;
        }
        for (n, &r) in self.rate.iter().flatten() {
            c.rate[index(n)?] = r;
        }
        if let Some(w) = self.wheel {
            if m != 2 {
                return Err(format!(
                    "wheel limits are for controllers commanding (V, W); this one commands {}",
                    names.join(", ")
                ));
            }
            if !(w.track > 0.0 && w.speed > 0.0 && w.track.is_finite()) {
                return Err("wheel `track` and `speed` must be positive".into());
            }
            c = c.wheel_limits(w.track, w.speed);
        }
        c.check(m).map_err(|e| e.to_string())?;
        Ok(c)
    }

    fn fallback(&self) -> Fallback {
        match self.fallback {
            Some(FallbackName::Error) => Fallback::Error,
            _ => Fallback::HoldLast,
        }
    }

    fn describe(&self) -> String {
        let list = |m: &Option<BTreeMap<String, f64>>| {
            m.iter()
                .flatten()
                .map(|(k, v)| format!("{k} {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut parts = Vec::new();
        if self.limits.is_some() {
            parts.push(format!("|u| ≤ ({})", list(&self.limits)));
        }
        if self.rate.is_some() {
            parts.push(format!("rate ≤ ({})", list(&self.rate)));
        }
        if let Some(w) = self.wheel {
            parts.push(format!("wheels |V ± {} W / 2| ≤ {}", w.track, w.speed));
        }
        format!("; constrained: {}", parts.join(", "))
    }
}

/// `integral = { ki = 0.5, window = 0.3, limit = 1.0, back_calculation = 1.0 }`: the
/// first-order integral gain `K_I` of every tracked state (paper eq. (37)) and its anti-windup.
/// `window` (integrate only while `|e| ≤ window`) and `limit` (`|U| ≤ limit`) are in the tracked
/// states' units and default to no window and no clamp; `back_calculation` (`β ∈ [0, 1]`, from
/// the command the actuators really applied) defaults to 1.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntegralSpec {
    /// `K_I`.
    pub ki: f64,
    /// Conditional-integration window.
    pub window: Option<f64>,
    /// Clamp.
    pub limit: Option<f64>,
    /// Back-calculation gain.
    pub back_calculation: Option<f64>,
}

impl IntegralSpec {
    /// `(K_I, window, limit, β)` with the defaults.
    fn values(&self) -> (f64, f64, f64, f64) {
        (
            self.ki,
            self.window.unwrap_or(f64::INFINITY),
            self.limit.unwrap_or(f64::INFINITY),
            self.back_calculation.unwrap_or(1.0),
        )
    }

    fn describe(&self) -> String {
        let (ki, w, l, b) = self.values();
        format!("; integral K_I = {ki}, window {w}, limit {l}, back-calculation {b}")
    }
}

impl LabcSpec {
    /// The gains in `names` order.
    fn gains<const N: usize>(&self, names: [&str; N]) -> Result<[f64; N], String> {
        let v = self.gains_vec(&names)?;
        Ok(std::array::from_fn(|i| v[i]))
    }

    /// [`LabcSpec::gains`] for any number of gains.
    fn gains_vec(&self, names: &[&str]) -> Result<Vec<f64>, String> {
        match (self.gain, &self.gains) {
            (Some(k), None) => Ok(vec![k; names.len()]),
            (None, Some(map)) => {
                if let Some(bad) = map.keys().find(|k| !names.contains(&k.as_str())) {
                    return Err(format!(
                        "unknown gain `{bad}`; the gains are: {}",
                        names.join(", ")
                    ));
                }
                let mut out = vec![0.0; names.len()];
                for (o, n) in out.iter_mut().zip(names) {
                    *o = *map.get(*n).ok_or_else(|| {
                        format!("missing gain `{n}`; the gains are: {}", names.join(", "))
                    })?;
                }
                Ok(out)
            }
            (Some(_), Some(_)) => Err("give either `gain` or `gains`, not both".into()),
            (None, None) => Err(format!(
                "missing: give `gain = k` or `gains = {{ {} }}`",
                names.join(", ")
            )),
        }
    }

    fn describe(&self, what: &str) -> String {
        let g = match (self.gain, &self.gains) {
            (Some(k), _) => format!("k = {k} for every state"),
            (None, Some(g)) => g
                .iter()
                .map(|(n, k)| format!("k_{n} = {k}"))
                .collect::<Vec<_>>()
                .join(", "),
            (None, None) => "no gains".into(),
        };
        format!(
            "{what}: {g}; extrapolation {}{}",
            self.extrapolation
                .map_or("zero (default)", ExtrapolationName::name),
            self.integral.map(|i| i.describe()).unwrap_or_default()
        ) + &self
            .constraints
            .as_ref()
            .map(ConstraintSpec::describe)
            .unwrap_or_default()
            + &self
                .reference_bounds
                .as_ref()
                .map(|b| {
                    let list: Vec<String> =
                        b.iter().map(|(k, v)| format!("|{k}_ez| ≤ {v}")).collect();
                    format!("; reference bounds {}", list.join(", "))
                })
                .unwrap_or_default()
    }

    /// Fails for a kind whose decided references are not extrapolated (continuous time, the
    /// trapezoidal rule, the exact map) when the file sets `extrapolation`.
    fn no_extrapolation(&self, extrapolates: bool) -> Result<(), String> {
        match self.extrapolation {
            Some(_) if !extrapolates => Err("this controller does not extrapolate its decided references (only the Euler designs do, eq. (30)); remove `extrapolation`".into()),
            _ => Ok(()),
        }
    }

    /// Fails for a kind whose design has no integral action when the file asks for it.
    fn no_integral(&self) -> Result<(), String> {
        match self.integral {
            Some(_) => Err(
                "this controller has no integral action; `integral` is for labc-c2 and labc-c5"
                    .into(),
            ),
            None => Ok(()),
        }
    }

    /// The controller: gains by name (`names`, built by `from`), the extrapolation (the design's
    /// `default` unless given), then `new`.
    fn build<G, C: Controller + 'static, const N: usize>(
        &self,
        names: [&str; N],
        from: fn([f64; N]) -> G,
        default: Extrapolation,
        new: impl FnOnce(G, Extrapolation) -> Result<C, labc_core::DesignError>,
    ) -> Result<Box<dyn Controller>, String> {
        Ok(Box::new(self.build_with_integral(
            names,
            from,
            default,
            new,
            |_, _| Ok(()),
        )?))
    }

    /// [`LabcSpec::build`] for a design with integral action: `set` applies the file's
    /// `integral` settings `(K_I, window, limit, β)` when there are any.
    fn build_with_integral<G, C: Controller + 'static, const N: usize>(
        &self,
        names: [&str; N],
        from: fn([f64; N]) -> G,
        default: Extrapolation,
        new: impl FnOnce(G, Extrapolation) -> Result<C, labc_core::DesignError>,
        set: impl FnOnce(&mut C, (f64, f64, f64, f64)) -> Result<(), labc_core::DesignError>,
    ) -> Result<C, String> {
        let g = from(self.gains(names)?);
        let order = self.extrapolation.map_or(default, ExtrapolationName::order);
        let mut c = new(g, order).map_err(|e| e.to_string())?;
        if let Some(i) = &self.integral {
            set(&mut c, i.values()).map_err(|e| format!("integral: {e}"))?;
        }
        Ok(c)
    }
}

impl ControllerSpec {
    /// Whether the kind's design extrapolates its decided references (the Euler designs).
    fn extrapolates(&self) -> bool {
        matches!(
            self,
            ControllerSpec::LabcC2(_)
                | ControllerSpec::Labc(_)
                | ControllerSpec::LabcDynamic(_)
                | ControllerSpec::LabcDynamicPredictive(_)
                | ControllerSpec::LabcVessel(_)
                | ControllerSpec::LabcVesselPredictive(_)
        )
    }

    /// The LABC settings and what the controller is, for the generated kinds.
    fn labc(&self) -> Option<(&LabcSpec, &'static str)> {
        match self {
            ControllerSpec::Labc(l) => Some((l, "LABC, interpreted from a source file")),
            ControllerSpec::LabcC1(l) => Some((l, "LABC continuous-time C1, eqs. (9)–(13)")),
            ControllerSpec::LabcC2(l) => Some((l, "LABC Euler C2, eqs. (24)–(28)")),
            ControllerSpec::LabcC3(l) => Some((l, "LABC trapezoidal C3, eqs. (33)–(35)")),
            ControllerSpec::LabcC4(l) => Some((
                l,
                "LABC continuous-time C4, dynamic Pioneer (14), eqs. (15)–(18)",
            )),
            ControllerSpec::LabcC5(l) => {
                Some((l, "LABC exact-map C5 with integral action, eqs. (40)–(44)"))
            }
            ControllerSpec::LabcDynamic(l) => Some((l, "LABC Euler, dynamic Pioneer (14)")),
            ControllerSpec::LabcDynamicPredictive(l) => {
                Some((l, "LABC Euler, predictive cascade, dynamic Pioneer (14)"))
            }
            ControllerSpec::LabcVessel(l) => Some((l, "LABC Euler, surface vessel")),
            ControllerSpec::LabcVesselPredictive(l) => {
                Some((l, "LABC Euler, predictive cascade, surface vessel"))
            }
            ControllerSpec::Kanayama { .. }
            | ControllerSpec::PointAhead { .. }
            | ControllerSpec::Vfo { .. }
            | ControllerSpec::LosPid { .. } => None,
        }
    }

    /// The controller's kind and the settings it runs with, for reports.
    fn describe(&self) -> String {
        let opt = |v: &Option<f64>, d: f64| v.map_or(format!("{d} (default)"), |v| v.to_string());
        match (self, self.labc()) {
            (_, Some((labc, what))) => labc.describe(what),
            (ControllerSpec::Kanayama { kx, ky, ktheta, .. }, None) => {
                let d = KanayamaGains::default();
                format!(
                    "Kanayama et al. 1990 (C8): kx = {}, ky = {}, ktheta = {}",
                    opt(kx, d.kx),
                    opt(ky, d.ky),
                    opt(ktheta, d.ktheta)
                )
            }
            (ControllerSpec::PointAhead { k, l, a, .. }, None) => {
                let d = PointAheadGains::default();
                format!(
                    "point-ahead with saturated gains (C6): k = {}, l = {}, a = {}",
                    opt(k, d.k),
                    opt(l, d.l),
                    opt(a, d.a)
                )
            }
            (ControllerSpec::Vfo { kp, kpsi, .. }, None) => {
                let d = VfoGains::default();
                format!(
                    "VFO-type (C7): kp = {}, kpsi = {}",
                    opt(kp, d.kp),
                    opt(kpsi, d.kpsi)
                )
            }
            (ControllerSpec::LosPid { .. }, None) => {
                let g = self.los_gains();
                format!(
                    "line-of-sight guidance with PID surge and heading: lookahead = {} m, ks = {}, kpu = {}, kiu = {}, kppsi = {}, kipsi = {}, kdpsi = {}",
                    g.lookahead, g.ks, g.kpu, g.kiu, g.kppsi, g.kipsi, g.kdpsi
                )
            }
            (_, None) => unreachable!("every generated kind has LABC settings"),
        }
    }

    /// The gains of a `los-pid` controller, defaults where the file gives none.
    fn los_gains(&self) -> LosPidGains {
        let d = LosPidGains::default();
        match self {
            ControllerSpec::LosPid {
                lookahead,
                ks,
                kpu,
                kiu,
                kppsi,
                kipsi,
                kdpsi,
                ..
            } => LosPidGains {
                lookahead: lookahead.unwrap_or(d.lookahead),
                ks: ks.unwrap_or(d.ks),
                kpu: kpu.unwrap_or(d.kpu),
                kiu: kiu.unwrap_or(d.kiu),
                kppsi: kppsi.unwrap_or(d.kppsi),
                kipsi: kipsi.unwrap_or(d.kipsi),
                kdpsi: kdpsi.unwrap_or(d.kdpsi),
            },
            _ => d,
        }
    }

    fn name(&self) -> &str {
        match (self, self.labc()) {
            (_, Some((l, _))) => &l.name,
            (ControllerSpec::Kanayama { name, .. }, None)
            | (ControllerSpec::PointAhead { name, .. }, None)
            | (ControllerSpec::Vfo { name, .. }, None)
            | (ControllerSpec::LosPid { name, .. }, None) => name,
            (_, None) => unreachable!("every generated kind has LABC settings"),
        }
    }
}

/// A plant and its nominal symmetric input limits (`None`: unlimited).
type PlantAndLimits = (Box<dyn Model>, Vec<Option<f64>>);

/// The steps of [`Scenario::parse`], each reporting errors as `file: `key`: problem`.
struct Ctx<'a> {
    path: &'a Path,
}

impl Ctx<'_> {
    fn err(&self, key: &str, msg: String) -> ScenarioError {
        ScenarioError(format!("{}: `{key}`: {msg}", self.path.display()))
    }

    /// The period, duration, substeps and settling time, before any work: the sample count
    /// is checked here, not when the run starts (a stability analysis comes first).
    fn check_timing(&self, file: &mut ScenarioFile) -> Result<(), ScenarioError> {
        positive(&file.period).map_err(|m| self.err("period", m))?;
        positive(&file.duration).map_err(|m| self.err("duration", m))?;
        if file.substeps == 0 {
            return Err(self.err("substeps", "must be at least 1".into()));
        }
        let samples = (file.duration / file.period).round();
        if samples < 1.0 {
            return Err(self.err(
                "period",
                format!(
                    "{} s is longer than the run ({} s): the run would have no sample",
                    file.period, file.duration
                ),
            ));
        }
        let max = labc_core::harness::MAX_SAMPLES;
        if samples > max as f64 {
            return Err(self.err(
                "duration",
                format!(
                    "{} s at a period of {} s is {samples:e} samples, more than one run records ({max})",
                    file.duration, file.period
                ),
            ));
        }
        let most = labc_core::harness::MAX_SUBSTEPS;
        if file.substeps > most {
            return Err(self.err(
                "substeps",
                format!("{} is more than {most} per period", file.substeps),
            ));
        }
        if file.settle_time.is_nan() {
            file.settle_time = default_settle_for(file.duration);
        } else if !(0.0..file.duration).contains(&file.settle_time) {
            return Err(self.err(
                "settle_time",
                format!(
                    "{} must lie in [0, duration) = [0, {}): the cost after settling would cover no sample",
                    file.settle_time, file.duration
                ),
            ));
        }
        Ok(())
    }

    /// The scenario's name: `name` when given (letters, digits, `-` and `_`: it names the
    /// output folder, so it cannot reach outside it), else the file's stem with any other
    /// character replaced by `_`.
    fn scenario_name(&self, given: Option<&str>) -> Result<String, ScenarioError> {
        if let Some(nm) = given {
            if !plain_name(nm) {
                return Err(self.err(
                    "name",
                    format!("`{nm}` must be non-empty and use only letters, digits, `-` and `_` (it names the output folder)"),
                ));
            }
            return Ok(nm.to_string());
        }
        let stem = self
            .path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let clean: String = stem
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        Ok(if clean.chars().all(|c| c == '_') {
            "scenario".into()
        } else {
            clean
        })
    }

    /// The plant and its nominal input limits.
    /// `values` (named `names`) times the file's `plant.scale` factors.
    fn scaled<const N: usize>(
        &self,
        spec: &PlantSpec,
        names: &[&str],
        values: [f64; N],
    ) -> Result<[f64; N], ScenarioError> {
        let v = self.scaled_vec(spec, names, values.to_vec())?;
        Ok(std::array::from_fn(|i| v[i]))
    }

    /// [`Ctx::scaled`] for any number of parameters.
    fn scaled_vec(
        &self,
        spec: &PlantSpec,
        names: &[&str],
        mut values: Vec<f64>,
    ) -> Result<Vec<f64>, ScenarioError> {
        for (k, &f) in spec.scale.iter().flatten() {
            let key = format!("plant.scale.{k}");
            let i = names.iter().position(|n| n == k).ok_or_else(|| {
                self.err(
                    &key,
                    format!(
                        "the plant has no parameter `{k}`; its parameters are: {}",
                        if names.is_empty() {
                            "(none)".to_string()
                        } else {
                            names.join(", ")
                        }
                    ),
                )
            })?;
            if !(f.is_finite() && f > 0.0) {
                return Err(self.err(&key, format!("{f} must be finite and positive")));
            }
            values[i] *= f;
        }
        Ok(values)
    }

    fn plant(&self, spec: &PlantSpec) -> Result<PlantAndLimits, ScenarioError> {
        let nominal = COMMAND_LIMITS.iter().map(|&l| Some(l)).collect();
        let model = match &spec.model {
            PlantModelSpec::Builtin(m) => *m,
            PlantModelSpec::File(f) => {
                if spec.preset.is_some() {
                    return Err(self.err(
                        "plant.preset",
                        "a plant from a file has no parameter presets; give `params`".into(),
                    ));
                }
                let m = f.load(self.path).map_err(|e| self.err("plant.model", e))?;
                let names = m.param_names();
                let values = m
                    .params_by_name(&f.params)
                    .map_err(|e| self.err("plant.model.params", e))?;
                let names: Vec<&str> = names.iter().map(String::as_str).collect();
                let values = self.scaled_vec(spec, &names, values)?;
                let plant = m.plant(&values).map_err(|e| self.err("plant.model", e))?;
                return Ok((Box::new(plant), m.input_limits()));
            }
        };
        match model {
            PlantModel::PioneerDynamic => {
                let preset = spec
                    .preset
                    .map_or(DynamicPreset::default(), PresetName::preset);
                let m = preset.model();
                let [a1, a2, a3, a4, a5, a6] = self.scaled(
                    spec,
                    labc_models::PioneerDynamic::PARAM_NAMES,
                    m.param_values(),
                )?;
                let m = labc_models::PioneerDynamic {
                    a1,
                    a2,
                    a3,
                    a4,
                    a5,
                    a6,
                };
                Ok((Box::new(m), nominal))
            }
            PlantModel::PioneerKinematic | PlantModel::Vessel => {
                if spec.preset.is_some() {
                    return Err(self.err(
                        "plant.preset",
                        format!("`{}` has no parameter presets", model.name()),
                    ));
                }
                Ok(match model {
                    PlantModel::Vessel => {
                        let v = Vessel::NOMINAL;
                        let [m11, m22, m33, d11, d22, d33] =
                            self.scaled(spec, Vessel::PARAM_NAMES, v.param_values())?;
                        let v = Vessel {
                            m11,
                            m22,
                            m33,
                            d11,
                            d22,
                            d33,
                        };
                        (
                            Box::new(v),
                            VESSEL_LIMITS.iter().map(|&l| Some(l)).collect(),
                        )
                    }
                    _ => {
                        self.scaled(spec, PioneerKinematic::PARAM_NAMES, [])?;
                        (Box::new(PioneerKinematic {}), nominal)
                    }
                })
            }
        }
    }

    fn initial_state(
        &self,
        plant: &dyn Model,
        initial: &BTreeMap<String, f64>,
    ) -> Result<Vec<f64>, ScenarioError> {
        let states = plant.state_names();
        let mut x0 = vec![0.0; states.len()];
        for (k, v) in initial {
            let key = format!("plant.initial.{k}");
            let i = states.iter().position(|s| s == k).ok_or_else(|| {
                self.err(
                    &key,
                    format!(
                        "the plant has no state `{k}`; its states are: {}",
                        states.join(", ")
                    ),
                )
            })?;
            if !v.is_finite() || v.abs() > MAX_INITIAL {
                return Err(self.err(
                    &key,
                    format!("{v} must be finite and at most {MAX_INITIAL:e} in size"),
                ));
            }
            x0[i] = *v;
        }
        Ok(x0)
    }

    fn input_index(
        &self,
        plant: &dyn Model,
        key: &str,
        name: &str,
    ) -> Result<usize, ScenarioError> {
        let inputs = plant.input_names();
        inputs.iter().position(|s| *s == name).ok_or_else(|| {
            self.err(
                key,
                format!(
                    "the plant has no input `{name}`; its inputs are: {}",
                    inputs.join(", ")
                ),
            )
        })
    }

    fn limits(
        &self,
        plant: &dyn Model,
        map: &BTreeMap<String, f64>,
    ) -> Result<Vec<Option<f64>>, ScenarioError> {
        let mut l = vec![None; plant.input_names().len()];
        for (k, v) in map {
            let key = format!("plant.limits.{k}");
            let j = self.input_index(plant, &key, k)?;
            if !(v.is_finite() && *v >= 0.0) {
                return Err(self.err(&key, format!("{v} must be finite and non-negative")));
            }
            l[j] = Some(*v);
        }
        Ok(l)
    }

    fn disturbance(
        &self,
        plant: &dyn Model,
        n: usize,
        d: &DisturbanceSpec,
    ) -> Result<Disturbance, ScenarioError> {
        let key = |f: &str| format!("disturbance[{n}].{f}");
        let target =
            match (&d.input, &d.state) {
                (Some(name), None) => {
                    DisturbanceTarget::Input(self.input_index(plant, &key("input"), name)?)
                }
                (None, Some(name)) => {
                    let states = plant.state_names();
                    let i = states.iter().position(|s| s == name).ok_or_else(|| {
                        self.err(
                            &key("state"),
                            format!(
                                "the plant has no state `{name}`; its states are: {}",
                                states.join(", ")
                            ),
                        )
                    })?;
                    DisturbanceTarget::State(i)
                }
                _ => return Err(self.err(
                    &key("input"),
                    "give exactly one of `input` (a plant input) or `state` (a state's derivative)"
                        .into(),
                )),
            };
        let start = d.start.unwrap_or(0.0);
        let end = d.end.unwrap_or(f64::INFINITY);
        if !start.is_finite() {
            return Err(self.err(&key("start"), format!("{start} must be finite")));
        }
        if end.is_nan() || end <= start {
            return Err(self.err(
                &key("end"),
                format!("{end} must come after `start` ({start}): the disturbance would never act"),
            ));
        }
        if let Some(p) = d.phase.filter(|p| !p.is_finite()) {
            return Err(self.err(&key("phase"), format!("{p} must be finite")));
        }
        let need = |v: Option<f64>, f: &str| {
            v.filter(|v| v.is_finite()).ok_or_else(|| {
                self.err(
                    &key(f),
                    format!("a `{}` disturbance needs a finite `{f}`", d.kind.name()),
                )
            })
        };
        let shape = match d.kind {
            DisturbanceKind::Pulse => DisturbanceShape::Pulse {
                value: need(d.value, "value")?,
                start,
                end,
            },
            DisturbanceKind::Sine => DisturbanceShape::Sine {
                amplitude: need(d.amplitude, "amplitude")?,
                omega: need(d.omega, "omega")?,
                phase: d.phase.unwrap_or(0.0),
                start,
                end,
            },
        };
        Ok(Disturbance { target, shape })
    }

    /// Every number of an analytic reference finite, and its sizes not negative.
    fn check_reference(&self, spec: &ReferenceSpec) -> Result<(), ScenarioError> {
        let mut numbers: Vec<(&str, f64)> = Vec::new();
        let mut sizes: Vec<(&str, f64)> = Vec::new();
        let pair = |v: &Option<[f64; 2]>| v.map_or([0.0; 2], |v| v);
        match spec {
            ReferenceSpec::Eight {
                center,
                amplitude,
                omega,
            } => {
                numbers.extend(pair(center).map(|v| ("center", v)));
                numbers.extend(pair(amplitude).map(|v| ("amplitude", v)));
                numbers.push(("omega", omega.unwrap_or(0.0)));
            }
            ReferenceSpec::Sine {
                start,
                speed,
                amplitude,
                omega,
            } => {
                numbers.extend(pair(start).map(|v| ("start", v)));
                numbers.push(("speed", speed.unwrap_or(0.0)));
                numbers.push(("amplitude", amplitude.unwrap_or(0.0)));
                numbers.push(("omega", omega.unwrap_or(0.0)));
            }
            ReferenceSpec::Circle {
                center,
                radius,
                omega,
                phase,
            } => {
                numbers.extend(center.map(|v| ("center", v)));
                numbers.push(("omega", *omega));
                numbers.push(("phase", phase.unwrap_or(0.0)));
                sizes.push(("radius", *radius));
            }
            ReferenceSpec::Line { start, velocity } => {
                numbers.extend(start.map(|v| ("start", v)));
                numbers.extend(velocity.map(|v| ("velocity", v)));
            }
            ReferenceSpec::Lemniscate {
                center,
                size,
                omega,
            } => {
                numbers.extend(center.map(|v| ("center", v)));
                numbers.push(("omega", *omega));
                sizes.push(("size", *size));
            }
            ReferenceSpec::Csv { .. } => {}
        }
        for (k, v) in numbers.iter().chain(&sizes) {
            if !v.is_finite() {
                return Err(self.err(&format!("reference.{k}"), format!("{v} must be finite")));
            }
        }
        for (k, v) in sizes {
            if v < 0.0 {
                return Err(self.err(
                    &format!("reference.{k}"),
                    format!("{v} must not be negative"),
                ));
            }
        }
        Ok(())
    }

    /// The reference; a CSV reference that does not cover the run adds a note to `notes`.
    fn reference(
        &self,
        spec: &ReferenceSpec,
        duration: f64,
        notes: &mut Vec<String>,
    ) -> Result<Box<dyn Trajectory>, ScenarioError> {
        self.check_reference(spec)?;
        Ok(match spec {
            ReferenceSpec::Eight {
                center,
                amplitude,
                omega,
            } => Box::new(Planar::Eight {
                center: center.unwrap_or(paper::EIGHT_CENTER),
                amplitude: amplitude.unwrap_or(paper::EIGHT_AMPLITUDE),
                omega: omega.unwrap_or(paper::EIGHT_OMEGA),
            }),
            ReferenceSpec::Sine {
                start,
                speed,
                amplitude,
                omega,
            } => Box::new(Planar::Sine {
                start: start.unwrap_or(paper::SINE_START),
                speed: speed.unwrap_or(paper::SINE_SPEED),
                amplitude: amplitude.unwrap_or(paper::SINE_AMPLITUDE),
                omega: omega.unwrap_or(paper::SINE_OMEGA),
            }),
            ReferenceSpec::Circle {
                center,
                radius,
                omega,
                phase,
            } => Box::new(Planar::Circle {
                center: *center,
                radius: *radius,
                omega: *omega,
                phase: phase.unwrap_or(0.0),
            }),
            ReferenceSpec::Line { start, velocity } => Box::new(Planar::Line {
                start: *start,
                velocity: *velocity,
            }),
            ReferenceSpec::Lemniscate {
                center,
                size,
                omega,
            } => Box::new(Planar::Lemniscate {
                center: *center,
                size: *size,
                omega: *omega,
            }),
            ReferenceSpec::Csv { path: rel } => {
                let full = self.path.parent().unwrap_or(Path::new(".")).join(rel);
                let sampled =
                    Sampled::from_csv(&full).map_err(|e| self.err("reference.path", e.0))?;
                let (first, last) = sampled.span();
                if first > 0.0 || last < duration {
                    notes.push(format!(
                        "{}: `reference.path`: {} covers t = {first} to {last} s of a run of {duration} s: outside that the reference is held at its end values",
                        self.path.display(),
                        rel.display()
                    ));
                }
                Box::new(sampled)
            }
        })
    }

    fn check_controller_names(&self, controllers: &[ControllerSpec]) -> Result<(), ScenarioError> {
        if controllers.is_empty() {
            return Err(self.err(
                "controller",
                "at least one `[[controller]]` is needed".into(),
            ));
        }
        let mut seen = std::collections::HashSet::new();
        for (n, c) in controllers.iter().enumerate() {
            let key = format!("controller[{n}].name");
            let nm = c.name();
            if !plain_name(nm) {
                return Err(self.err(
                    &key,
                    format!("`{nm}` must be non-empty and use only letters, digits, `-` and `_`"),
                ));
            }
            if nm == "summary" || !seen.insert(nm.to_string()) {
                return Err(self.err(
                    &key,
                    format!("`{nm}` is used twice or reserved (`summary`)"),
                ));
            }
        }
        Ok(())
    }
}

/// The outcome of one controller.
pub struct RunResult {
    /// The largest violation of the controller's constraints by its commands (or of the plant's
    /// limits, for a controller without constraints): 0 when all are met.
    pub max_violation: f64,
    /// Controller name.
    pub name: String,
    /// The recorded trace.
    pub trace: Trace,
    /// Its metrics.
    pub metrics: Metrics,
}

/// A loaded, validated scenario.
pub struct Scenario {
    /// Scenario name.
    pub name: String,
    file: ScenarioFile,
    path: PathBuf,
    plant: Box<dyn Model>,
    x0: Vec<f64>,
    reference: Box<dyn Trajectory>,
    config: SimConfig,
    /// One built controller per `[[controller]]`, in file order.
    controllers: Vec<Box<dyn Controller>>,
    /// Per controller, its constraints (the plant's limits when it has none of its own).
    constraints: Vec<InputConstraints>,
    /// What the file asks that works but may not be what was meant (a CSV reference shorter
    /// than the run).
    notes: Vec<String>,
}

impl Scenario {
    /// Reads and validates a scenario file.
    ///
    /// # Errors
    /// Syntax errors, unknown keys, missing fields, wrong types, unknown models, presets, inputs
    /// or controller kinds, invalid values; each message starts with the file's path.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ScenarioError(format!("{}: {e}", path.display())))?;
        // A byte-order mark (as some editors write) is not part of the TOML.
        Self::parse(text.strip_prefix('\u{feff}').unwrap_or(&text), path)
    }

    /// Parses and validates scenario text; `path` is used for messages and relative paths.
    ///
    /// # Errors
    /// As [`Scenario::load`].
    pub fn parse(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let mut file: ScenarioFile = toml::from_str(text).map_err(|e| {
            ScenarioError(match locate_error(text) {
                Some(found) => format!("{}: {found}", path.display()),
                None => format!("{}: {}", path.display(), e.to_string().trim_end()),
            })
        })?;
        let cx = Ctx { path };
        let name = cx.scenario_name(file.name.as_deref())?;
        cx.check_timing(&mut file)?;
        let (plant, default_limits) = cx.plant(&file.plant)?;
        let x0 = cx.initial_state(plant.as_ref(), &file.plant.initial)?;
        let limits = match &file.plant.limits {
            None => default_limits,
            Some(map) => cx.limits(plant.as_ref(), map)?,
        };
        let disturbances = file
            .disturbance
            .iter()
            .enumerate()
            .map(|(n, d)| cx.disturbance(plant.as_ref(), n, d))
            .collect::<Result<_, _>>()?;
        let mut notes = Vec::new();
        let reference = cx.reference(&file.reference, file.duration, &mut notes)?;
        cx.check_controller_names(&file.controller)?;
        // Build every controller now so that bad gains are reported before anything runs.
        let built: Vec<_> = file
            .controller
            .iter()
            .enumerate()
            .map(|(n, spec)| build_controller(spec, n, file.period, path))
            .collect::<Result<_, _>>()?;
        let (controllers, own): (Vec<Box<dyn Controller>>, Vec<_>) = built.into_iter().unzip();
        let constraints = controllers
            .iter()
            .zip(own)
            .map(|(c, own)| own.unwrap_or_else(|| plant_limits(c.input_names(), &limits)))
            .collect();
        Ok(Scenario {
            name,
            path: path.to_path_buf(),
            plant,
            x0,
            reference,
            config: SimConfig {
                duration: file.duration,
                substeps: file.substeps,
                limits,
                disturbances,
            },
            file,
            controllers,
            constraints,
            notes,
        })
    }

    /// Runs every controller.
    ///
    /// # Errors
    /// The first controller whose simulation fails, by name.
    pub fn run(&mut self) -> Result<Vec<RunResult>, ScenarioError> {
        self.run_each(|_| {})
    }

    /// [`Scenario::run`], calling `done` with each controller's name after its run.
    ///
    /// # Errors
    /// As [`Scenario::run`].
    pub fn run_each(
        &mut self,
        mut done: impl FnMut(&str),
    ) -> Result<Vec<RunResult>, ScenarioError> {
        let mut out = Vec::new();
        for i in 0..self.controllers.len() {
            let r = self.run_one(i)?;
            done(&r.name);
            out.push(r);
        }
        Ok(out)
    }

    /// The run of controller `i` with its samples streamed to `out` as CSV (as
    /// [`Trace::write_csv`] writes them) and its metrics accumulated as it goes: memory
    /// independent of the duration. The result's trace holds no samples; the CSV's own error is
    /// the second value.
    fn run_streamed(
        &mut self,
        i: usize,
        out: &mut dyn std::io::Write,
    ) -> Result<(RunResult, std::io::Result<()>), ScenarioError> {
        let name = self.file.controller[i].name().to_string();
        let (period, settle) = (self.file.period, self.file.settle_time);
        let constraints = &self.constraints[i];
        // The samples come before the trace that describes them: the header is made from the
        // same wiring first (an empty run of no samples), then each sample is written.
        let head = labc_core::harness::describe(
            self.plant.as_ref(),
            self.controllers[i].as_ref(),
            self.reference.as_ref(),
            &self.config,
        )
        .map_err(|e| ScenarioError(format!("{}: controller `{name}`: {e}", self.path.display())))?;
        let mut csv = head.csv_stream(out);
        let mut acc = labc_core::metrics::Accumulator::new(&head, period, settle);
        let (mut violation, mut previous) = (0.0f64, None::<Vec<f64>>);
        let trace = labc_core::harness::simulate_each(
            self.plant.as_ref(),
            &self.x0,
            self.controllers[i].as_mut(),
            self.reference.as_ref(),
            &self.config,
            &mut |s| {
                csv.row(s);
                acc.push(s);
                violation = violation.max(constraints.violation(s.command, previous.as_deref()));
                match &mut previous {
                    Some(p) => p.copy_from_slice(s.command),
                    None => previous = Some(s.command.to_vec()),
                }
            },
        )
        .map_err(|e| ScenarioError(format!("{}: controller `{name}`: {e}", self.path.display())))?;
        let written = csv.finish();
        Ok((
            RunResult {
                name,
                trace,
                metrics: acc.finish(),
                max_violation: violation,
            },
            written,
        ))
    }

    /// The run of controller `i`.
    fn run_one(&mut self, i: usize) -> Result<RunResult, ScenarioError> {
        let name = self.file.controller[i].name().to_string();
        let trace = simulate(
            self.plant.as_ref(),
            &self.x0,
            self.controllers[i].as_mut(),
            self.reference.as_ref(),
            &self.config,
        )
        .map_err(|e| ScenarioError(format!("{}: controller `{name}`: {e}", self.path.display())))?;
        let metrics = compute(&trace, self.file.period, self.file.settle_time);
        let violation = max_violation(&self.constraints[i], &trace.commands);
        Ok(RunResult {
            name,
            trace,
            metrics,
            max_violation: violation,
        })
    }

    /// The tracked and the decided sacrificed state names of controller `name` (the keys of a
    /// LABC controller's `gains`), or `None` when there is no such controller.
    pub fn controller_names(&self, name: &str) -> Option<(Vec<String>, Vec<String>)> {
        let i = self.file.controller.iter().position(|c| c.name() == name)?;
        let c = &self.controllers[i];
        let own = |v: &[&str]| v.iter().map(|s| s.to_string()).collect();
        Some((own(c.tracked_names()), own(c.decided_names())))
    }

    /// Keeps only controller `name` (all of them when there is none of that name).
    pub fn retain(&mut self, name: &str) {
        let Some(i) = self.file.controller.iter().position(|c| c.name() == name) else {
            return;
        };
        let spec = self.file.controller.swap_remove(i);
        let c = self.controllers.swap_remove(i);
        let k = self.constraints.swap_remove(i);
        self.file.controller = vec![spec];
        self.controllers = vec![c];
        self.constraints = vec![k];
    }

    /// Every controller's run on its own: a failing one does not stop the others.
    pub fn run_all(&mut self) -> Vec<(String, Result<RunResult, ScenarioError>)> {
        (0..self.controllers.len())
            .map(|i| (self.file.controller[i].name().to_string(), self.run_one(i)))
            .collect()
    }

    /// The closed-loop stability of every LABC controller on its own design model, linearised
    /// about a straight line at the reference's initial speed and direction (without limits or
    /// constraints): one line per controller, `(name, ρ or the reason it could not be
    /// analysed)`. See [`crate::stability`].
    pub fn stability(&self) -> Vec<(String, DesignReport)> {
        self.stability_on(false)
    }

    /// [`Scenario::stability`], with `on_flow` on the design model's flow (RK4, the command
    /// held) rather than its Euler map for Euler designs.
    pub fn stability_on(&self, on_flow: bool) -> Vec<(String, DesignReport)> {
        let line = self.nominal_motions()[0];
        self.file
            .controller
            .iter()
            .filter(|c| c.labc().is_some())
            .map(|c| {
                (
                    c.name().to_string(),
                    design_stability(c, self.file.period, &self.path, &line, on_flow),
                )
            })
            .collect()
    }

    /// The reference's mean speed over the run: the mean of `|(ż_1, ż_2)|` of its first two
    /// tracked components at the samples.
    pub fn mean_reference_speed(&self) -> f64 {
        let dim = self.reference.dim();
        let (mut pos, mut vel, mut acc) = (vec![0.0; dim], vec![0.0; dim], vec![0.0; dim]);
        let n = ((self.config.duration / self.file.period).round() as usize).max(1);
        let mut sum = 0.0;
        for k in 0..n {
            self.reference
                .sample(k as f64 * self.file.period, &mut pos, &mut vel, &mut acc);
            sum += vel.iter().take(2).map(|v| v * v).sum::<f64>().sqrt();
        }
        sum / n as f64
    }

    /// The steady motions a design of this scenario is judged about: first a straight line at
    /// the reference's initial speed and direction (0.3 m/s along the first axis when the
    /// reference starts at rest), then, when the reference is a circle, that circle (its radius,
    /// at its speed, turning left).
    pub fn nominal_motions(&self) -> Vec<labc_codegen::stability::Nominal> {
        use labc_codegen::stability::Nominal;
        let dim = self.reference.dim();
        let (mut pos, mut vel, mut acc) = (vec![0.0; dim], vec![0.0; dim], vec![0.0; dim]);
        self.reference.sample(0.0, &mut pos, &mut vel, &mut acc);
        let speed = vel.iter().take(2).map(|v| v * v).sum::<f64>().sqrt();
        let mut out = vec![if speed > 1e-9 {
            Nominal::Line {
                speed,
                heading: if dim >= 2 { vel[1].atan2(vel[0]) } else { 0.0 },
            }
        } else {
            Nominal::default()
        }];
        if let ReferenceSpec::Circle { radius, omega, .. } = self.file.reference {
            if radius > 0.0 && omega != 0.0 {
                out.push(Nominal::Circle {
                    radius,
                    speed: radius * omega.abs(),
                });
            }
        }
        out
    }

    /// The closed-loop spectral radii of controller `name`'s design on its own model about
    /// each of `motions`: on the design model (the Euler map of an Euler design, the flow
    /// otherwise) and, for an Euler design, also on the model's flow. `Ok(None)` for a
    /// controller that is not a LABC design; an error when one of the analyses fails (no
    /// steady motion, a loop that is not finite), with the motion it was about.
    pub fn design_radii(
        &self,
        name: &str,
        motions: &[labc_codegen::stability::Nominal],
    ) -> Result<Option<Vec<DesignRadius>>, String> {
        let Some(spec) = self.file.controller.iter().find(|c| c.name() == name) else {
            return Err(format!("no controller `{name}`"));
        };
        let Some((l, _)) = spec.labc() else {
            return Ok(None);
        };
        let d = Design::of(spec, &self.path).map_err(|(key, e)| format!("`{key}`: {e}"))?;
        let euler = d
            .model
            .code()
            .is_some_and(|c| c.program().discretization() == "euler");
        let mut out = Vec::new();
        for on_flow in [false, true] {
            if on_flow && !euler {
                continue;
            }
            let settings = labc_codegen::stability::Settings {
                params: d.params.clone(),
                gains: d.gains.clone(),
                period: self.file.period,
                extrapolation: l.extrapolation.map(ExtrapolationName::order),
                integral: d
                    .integral
                    .clone()
                    .map(|(ki, window, limit, _)| (ki, window, limit)),
                on_flow,
            };
            let mut cl = labc_codegen::stability::ClosedLoop::new(d.model.derived(), &settings)?;
            for m in motions {
                let r = cl.report(&d.model.name(), m).map_err(|e| {
                    format!(
                        "{}{}: {e}",
                        describe_motion(m),
                        if on_flow { " on the flow" } else { "" }
                    )
                })?;
                out.push(DesignRadius {
                    motion: *m,
                    on_flow,
                    spectral_radius: r.spectral_radius,
                    slowest_in: r.slowest_in(),
                });
            }
        }
        Ok(Some(out))
    }

    /// What `labc run` prints before it runs: the file's notes (a CSV reference shorter than
    /// the run) and [`Scenario::stability_warnings`].
    pub fn warnings(&self) -> Vec<String> {
        self.notes
            .iter()
            .cloned()
            .chain(self.stability_warnings())
            .collect()
    }

    /// A warning per LABC controller whose design is not stable on its own model at its gains
    /// ([`Scenario::stability`]), for `labc run` to print. An Euler design is judged on its
    /// Euler map and on the model's flow (what the plant runs), and the warning gives both.
    pub fn stability_warnings(&self) -> Vec<String> {
        let line = self.nominal_motions()[0];
        self.stability()
            .into_iter()
            .filter_map(|(name, r)| {
                let euler = r.as_ref().is_ok_and(|r| r.design_map == "Euler map");
                let f = self
                    .file
                    .controller
                    .iter()
                    .find(|c| euler && c.name() == name)
                    .and_then(|c| {
                        design_stability(c, self.file.period, &self.path, &line, true).ok()
                    });
                match r {
                    Ok(r) if r.stable() && f.as_ref().is_none_or(|f| f.stable()) => None,
                    Ok(r) => {
                        let radius = match &f {
                            Some(f) => format!(
                                "ρ = {:.4} on its Euler map and {:.4} on the model's flow, which the plant runs",
                                r.spectral_radius, f.spectral_radius
                            ),
                            None => format!("ρ = {:.4}", r.spectral_radius),
                        };
                        Some(format!(
                            "controller `{name}`: its design is not stable on its own model at these gains ({radius}, about a line at {:.3} m/s, slowest mode in {}); `labc check` explains",
                            r.speed,
                            r.slowest_in()
                        ))
                    }
                    Err(e) => Some(format!("controller `{name}`: stability not analysed: {e}")),
                }
            })
            .chain(self.rest_warnings())
            .collect()
    }

    /// For each LABC controller whose first step from rest, or from the plant's initial state
    /// (where that is not rest), meets a vanishing pivot or fails on its own design
    /// ([`labc_codegen::rest::rest_warnings`], [`labc_codegen::rest::start_warnings`], with the
    /// entry's parameters), a warning naming the controller and the row.
    pub fn rest_warnings(&self) -> Vec<String> {
        let dim = self.reference.dim();
        let (mut pos, mut vel, mut acc) = (vec![0.0; dim], vec![0.0; dim], vec![0.0; dim]);
        self.reference.sample(0.0, &mut pos, &mut vel, &mut acc);
        let plant_states = self.plant.state_names();
        self.file
            .controller
            .iter()
            .filter(|c| c.labc().is_some())
            .filter_map(|c| Design::of(c, &self.path).ok().map(|d| (c.name(), d)))
            .flat_map(|(name, d)| {
                let derived = d.model.derived();
                let mut out = labc_codegen::rest::rest_warnings(derived, Some(&d.params));
                // From the plant's initial state too, where it is not at rest: the design's
                // states found in the plant's by name (none missing), the references where the
                // run's start.
                let start: Option<Vec<f64>> = derived
                    .model
                    .states
                    .iter()
                    .map(|s| {
                        let s = s.to_string();
                        plant_states
                            .iter()
                            .position(|p| *p == s)
                            .map(|i| self.x0[i])
                    })
                    .collect();
                let tracked = derived.model.design.as_ref().map_or(0, |g| g.tracked.len());
                if let Some(start) = start {
                    if start.iter().any(|v| *v != 0.0) && tracked <= dim {
                        out.extend(labc_codegen::rest::start_warnings(
                            derived,
                            Some(&d.params),
                            &start,
                            &pos[..tracked],
                        ));
                    }
                }
                out.into_iter()
                    .map(move |w| format!("controller `{name}`: {w}"))
            })
            .collect()
    }

    /// The names of the true plant's parameters (the keys of `plant.scale`).
    pub fn plant_parameter_names(&self) -> Vec<String> {
        let own = |v: &[&str]| v.iter().map(|s| s.to_string()).collect();
        match &self.file.plant.model {
            PlantModelSpec::Builtin(PlantModel::PioneerDynamic) => {
                own(labc_models::PioneerDynamic::PARAM_NAMES)
            }
            PlantModelSpec::Builtin(PlantModel::Vessel) => own(Vessel::PARAM_NAMES),
            PlantModelSpec::Builtin(PlantModel::PioneerKinematic) => {
                own(PioneerKinematic::PARAM_NAMES)
            }
            // Every parameter is given by name (`params_by_name` checked it).
            PlantModelSpec::File(f) => f.params.keys().cloned().collect(),
        }
    }

    /// Every controller's name, in file order.
    pub fn controller_names_all(&self) -> Vec<String> {
        self.file
            .controller
            .iter()
            .map(|c| c.name().to_string())
            .collect()
    }

    /// The number of controllers.
    pub fn controller_count(&self) -> usize {
        self.controllers.len()
    }

    /// The sampling period `T` (s).
    pub fn period(&self) -> f64 {
        self.file.period
    }

    /// The time after which the cost "after settling" counts (s).
    pub fn settle_time(&self) -> f64 {
        self.file.settle_time
    }

    /// The simulated time span (s).
    pub fn duration(&self) -> f64 {
        self.config.duration
    }

    /// Shortens (or lengthens) the simulated time span.
    ///
    /// # Errors
    /// When `duration` is not finite and positive.
    pub fn set_duration(&mut self, duration: f64) -> Result<(), ScenarioError> {
        positive(&duration).map_err(|m| ScenarioError(format!("duration: {m}")))?;
        self.config.duration = duration;
        Ok(())
    }

    /// The plant's disturbances.
    pub fn disturbances(&self) -> &[labc_core::harness::Disturbance] {
        &self.config.disturbances
    }

    /// Writes `<controller>.csv`, `summary.csv` and `summary.md` of `results` to `out`.
    ///
    /// # Errors
    /// An I/O error, with its path.
    pub fn write(&self, results: &[RunResult], out: &Path) -> Result<(), ScenarioError> {
        let summary = summary_csv(results);
        let md = self.summary_md(results);
        let mut files: Vec<FileWriter<'_>> = results
            .iter()
            .map(|r| -> FileWriter<'_> {
                (
                    format!("{}.csv", r.name),
                    Box::new(move |w: &mut dyn std::io::Write| r.trace.write_csv(w)),
                )
            })
            .collect();
        files.push((
            "summary.csv".into(),
            Box::new(|w: &mut dyn std::io::Write| w.write_all(summary.as_bytes())),
        ));
        files.push((
            "summary.md".into(),
            Box::new(|w: &mut dyn std::io::Write| w.write_all(md.as_bytes())),
        ));
        write_folder(out, &files).map_err(ScenarioError)
    }

    /// Runs the scenario and writes `<controller>.csv`, `summary.csv` and `summary.md` to `out`.
    /// Each controller's trace is written as soon as its run ends and then dropped (the results'
    /// traces keep their names, not their samples), so a long run holds one trace at a time.
    ///
    /// # Errors
    /// A failing run (nothing is written then) or an I/O error.
    pub fn run_and_write(&mut self, out: &Path) -> Result<Vec<RunResult>, ScenarioError> {
        let mut stage = Staging::new(out).map_err(ScenarioError)?;
        let mut results = Vec::new();
        for i in 0..self.controllers.len() {
            let name = self.file.controller[i].name().to_string();
            let mut run = None;
            stage
                .add(&format!("{name}.csv"), |w| {
                    let r = self.run_streamed(i, w);
                    let io = match &r {
                        Ok((_, Err(e))) => Some(std::io::Error::new(e.kind(), e.to_string())),
                        _ => None,
                    };
                    run = Some(r);
                    io.map_or(Ok(()), Err)
                })
                .map_err(ScenarioError)?;
            match run {
                Some(Ok((r, _))) => results.push(r),
                Some(Err(e)) => return Err(e),
                None => unreachable!("the stage writes every file it is given"),
            }
        }
        let summary = summary_csv(&results);
        stage
            .add("summary.csv", |w| w.write_all(summary.as_bytes()))
            .map_err(ScenarioError)?;
        let md = self.summary_md(&results);
        stage
            .add("summary.md", |w| w.write_all(md.as_bytes()))
            .map_err(ScenarioError)?;
        stage.commit().map_err(ScenarioError)?;
        Ok(results)
    }

    fn summary_md(&self, results: &[RunResult]) -> String {
        let f = &self.file;
        let mut s = format!(
            "# Scenario `{}`\n\nFile `{}`; plant `{}`{}; T = {} s, {} s, {} RK4 substeps per period.\n\n",
            self.name,
            self.path.display(),
            f.plant.model.name(),
            f.plant
                .preset
                .map(|p| format!(" (preset `{}`)", p.preset().name()))
                .unwrap_or_default(),
            f.period,
            f.duration,
            f.substeps
        );
        s.push_str(&format!(
            "| controller | cost (45) | cost t ≥ {} s | max error (m) | effort | saturated | max violation | mean step (µs) |\n|---|---:|---:|---:|---:|---:|---:|---:|\n",
            f.settle_time
        ));
        for r in results {
            let m = &r.metrics;
            s.push_str(&format!(
                "| {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.1} % | {:.3e} | {:.2} |\n",
                r.name,
                m.cost,
                m.cost_after_settle,
                m.max_error,
                m.effort,
                100.0 * m.saturated_fraction,
                r.max_violation,
                m.mean_step_seconds * 1e6
            ));
        }
        s.push_str("\nControllers (gains as the scenario file gives them; its comments say how they were tuned):\n\n");
        for c in &f.controller {
            s.push_str(&format!("- `{}`: {}\n", c.name(), c.describe()));
        }
        s.push_str("\nCost (45) is Σ ½ (e_x² + e_y²) over all samples. The largest violation is of the controller's constraints (`constraints` in the file), or of the plant's limits for a controller without: the plant clips such commands. Step times are wall-clock and vary between runs.\n");
        s
    }
}

/// Builds the `n`-th controller of a scenario file, constrained when it says so (with its
/// constraints).
fn build_controller(
    spec: &ControllerSpec,
    n: usize,
    t: f64,
    path: &Path,
) -> Result<(Box<dyn Controller>, Option<InputConstraints>), ScenarioError> {
    let mut c = build_unconstrained(spec, n, t, path)?;
    if let Some(bounds) = spec.labc().and_then(|(l, _)| l.reference_bounds.as_ref()) {
        let names = c.decided_names();
        let err = |msg: String| {
            ScenarioError(format!(
                "{}: `controller[{n}].reference_bounds`: {msg}",
                path.display()
            ))
        };
        let (mut lower, mut upper) = (
            vec![f64::NEG_INFINITY; names.len()],
            vec![f64::INFINITY; names.len()],
        );
        for (name, &b) in bounds {
            let i = names.iter().position(|x| x == name).ok_or_else(|| {
                err(format!(
                    "`{name}` is not a decided reference; they are: {}",
                    if names.is_empty() {
                        "(none)".to_string()
                    } else {
                        names.join(", ")
                    }
                ))
            })?;
            if b.is_nan() || b <= 0.0 {
                return Err(err(format!(
                    "bound of `{name}` is {b}; it must be positive"
                )));
            }
            lower[i] = -b;
            upper[i] = b;
        }
        c.set_reference_bounds(&lower, &upper)
            .map_err(|e| err(e.to_string()))?;
    }
    let Some(cs) = spec.labc().and_then(|(l, _)| l.constraints.as_ref()) else {
        return Ok((c, None));
    };
    let err = |msg: String| {
        ScenarioError(format!(
            "{}: `controller[{n}].constraints`: {msg}",
            path.display()
        ))
    };
    let ic = cs.constraints(c.input_names()).map_err(err)?;
    let constrained =
        Constrained::new(c, ic.clone(), cs.fallback()).map_err(|e| err(e.to_string()))?;
    Ok((Box::new(constrained), Some(ic)))
}

/// The plant's limits as constraints on commands named `names` (by position), for the summary's
/// largest violation of controllers that have no constraints of their own.
fn plant_limits(names: &[&str], limits: &[Option<f64>]) -> InputConstraints {
    let mut c = InputConstraints::none(names.len());
    for (i, l) in limits.iter().enumerate().take(names.len()) {
        if let Some(l) = l {
            c.lower[i] = -l;
            c.upper[i] = *l;
        }
    }
    c
}

/// The largest violation of `c` by the commands (0 when every command meets it; rate limits
/// against the previous command).
fn max_violation(c: &InputConstraints, commands: &[Vec<f64>]) -> f64 {
    let mut worst = 0.0f64;
    let mut prev: Option<&[f64]> = None;
    for u in commands {
        worst = worst.max(c.violation(u, prev));
        prev = Some(u);
    }
    worst
}

/// Builds the `n`-th controller of a scenario file, before its constraints.
fn build_unconstrained(
    spec: &ControllerSpec,
    n: usize,
    t: f64,
    path: &Path,
) -> Result<Box<dyn Controller>, ScenarioError> {
    let err = |key: &str, msg: String| {
        ScenarioError(format!(
            "{}: `controller[{n}].{key}`: {msg}",
            path.display()
        ))
    };
    let gains = |m: String| err("gains", m);
    if let Some((l, _)) = spec.labc() {
        l.no_extrapolation(spec.extrapolates())
            .map_err(|m| err("extrapolation", m))?;
        let integral = matches!(
            spec,
            ControllerSpec::LabcC2(_) | ControllerSpec::LabcC5(_) | ControllerSpec::Labc(_)
        );
        if !integral {
            l.no_integral().map_err(|m| err("integral", m))?;
        }
        match (&l.model, spec) {
            (None, ControllerSpec::Labc(_)) => {
                return Err(err(
                    "model",
                    "missing: a `labc` controller names its model, `model = { file = \"plants/rover.rs\", name = \"Rover\", params = { … } }`".into(),
                ))
            }
            (Some(_), ControllerSpec::Labc(_)) | (None, _) => {}
            (Some(_), _) => {
                return Err(err(
                    "model",
                    "only `kind = \"labc\"` controllers take a model from a file; the built-in kinds have their own".into(),
                ))
            }
        }
    }
    Ok(match spec {
        ControllerSpec::Labc(l) => {
            Box::new(file_controller(spec, l, t, path).map_err(|(k, m)| err(k, m))?)
        }
        ControllerSpec::LabcC1(l) => l
            .build(
                PioneerContinuousGains::NAMES,
                PioneerContinuousGains::from_array,
                PioneerContinuousController::DEFAULT_EXTRAPOLATION,
                |g, e| PioneerContinuousController::new(PioneerContinuous {}, g, t, e),
            )
            .map_err(gains)?,
        ControllerSpec::LabcC2(l) if l.integral.is_some() => Box::new(
            l.build_with_integral(
                PioneerKinematicIntegralGains::NAMES,
                PioneerKinematicIntegralGains::from_array,
                PioneerKinematicIntegralController::DEFAULT_EXTRAPOLATION,
                |g, e| {
                    PioneerKinematicIntegralController::new(PioneerKinematicIntegral {}, g, t, e)
                },
                |c, (ki, window, limit, back_calculation)| {
                    c.set_integral(PioneerKinematicIntegralIntegralGains {
                        ki: [ki; 2],
                        window,
                        limit,
                        back_calculation,
                    })
                },
            )
            .map_err(gains)?,
        ),
        ControllerSpec::LabcC2(l) => l
            .build(
                PioneerKinematicGains::NAMES,
                PioneerKinematicGains::from_array,
                PioneerKinematicController::DEFAULT_EXTRAPOLATION,
                |g, e| PioneerKinematicController::new(PioneerKinematic {}, g, t, e),
            )
            .map_err(gains)?,
        ControllerSpec::LabcC5(l) => Box::new(
            l.build_with_integral(
                PioneerExactGains::NAMES,
                PioneerExactGains::from_array,
                PioneerExactController::DEFAULT_EXTRAPOLATION,
                |g, e| PioneerExactController::new(PioneerExact {}, g, t, e),
                |c, (ki, window, limit, back_calculation)| {
                    c.set_integral(PioneerExactIntegralGains {
                        ki: [ki; 2],
                        window,
                        limit,
                        back_calculation,
                    })
                },
            )
            .map_err(gains)?,
        ),
        ControllerSpec::LabcC3(l) => l
            .build(
                PioneerTrapezoidalGains::NAMES,
                PioneerTrapezoidalGains::from_array,
                PioneerTrapezoidalController::DEFAULT_EXTRAPOLATION,
                |g, e| PioneerTrapezoidalController::new(PioneerTrapezoidal {}, g, t, e),
            )
            .map_err(gains)?,
        ControllerSpec::LabcC4(l) => l
            .build(
                PioneerDynamicContinuousGains::NAMES,
                PioneerDynamicContinuousGains::from_array,
                PioneerDynamicContinuousController::DEFAULT_EXTRAPOLATION,
                |g, e| {
                    let p: PioneerDynamicContinuous = DynamicPreset::default().model().into();
                    PioneerDynamicContinuousController::new(p, g, t, e)
                },
            )
            .map_err(gains)?,
        ControllerSpec::LabcDynamic(l) => l
            .build(
                PioneerDynamicGains::NAMES,
                PioneerDynamicGains::from_array,
                PioneerDynamicController::DEFAULT_EXTRAPOLATION,
                |g, e| PioneerDynamicController::new(DynamicPreset::default().model(), g, t, e),
            )
            .map_err(gains)?,
        ControllerSpec::LabcDynamicPredictive(l) => l
            .build(
                PioneerDynamicPredictiveGains::NAMES,
                PioneerDynamicPredictiveGains::from_array,
                PioneerDynamicPredictiveController::DEFAULT_EXTRAPOLATION,
                |g, e| {
                    let p = DynamicPreset::default().predictive_model();
                    PioneerDynamicPredictiveController::new(p, g, t, e)
                },
            )
            .map_err(gains)?,
        ControllerSpec::LabcVessel(l) => l
            .build(
                VesselGains::NAMES,
                VesselGains::from_array,
                VesselController::DEFAULT_EXTRAPOLATION,
                |g, e| VesselController::new(Vessel::NOMINAL, g, t, e),
            )
            .map_err(gains)?,
        ControllerSpec::LabcVesselPredictive(l) => l
            .build(
                labc_models::VesselPredictiveGains::NAMES,
                labc_models::VesselPredictiveGains::from_array,
                labc_models::VesselPredictiveController::DEFAULT_EXTRAPOLATION,
                |g, e| {
                    labc_models::VesselPredictiveController::new(
                        Vessel::NOMINAL.predictive(),
                        g,
                        t,
                        e,
                    )
                },
            )
            .map_err(gains)?,
        ControllerSpec::Kanayama { kx, ky, ktheta, .. } => {
            let d = KanayamaGains::default();
            let g = KanayamaGains {
                kx: kx.unwrap_or(d.kx),
                ky: ky.unwrap_or(d.ky),
                ktheta: ktheta.unwrap_or(d.ktheta),
            };
            Box::new(Kanayama::new(g, t).map_err(|e| err("gains", e.to_string()))?)
        }
        ControllerSpec::PointAhead { k, l, a, .. } => {
            let d = PointAheadGains::default();
            let g = PointAheadGains {
                k: k.unwrap_or(d.k),
                l: l.unwrap_or(d.l),
                a: a.unwrap_or(d.a),
            };
            Box::new(PointAhead::new(g, t).map_err(|e| err("gains", e.to_string()))?)
        }
        ControllerSpec::Vfo { kp, kpsi, .. } => {
            let d = VfoGains::default();
            let g = VfoGains {
                kp: kp.unwrap_or(d.kp),
                kpsi: kpsi.unwrap_or(d.kpsi),
            };
            Box::new(Vfo::new(g, t).map_err(|e| err("gains", e.to_string()))?)
        }
        ControllerSpec::LosPid { .. } => Box::new(
            LosPid::new(Vessel::NOMINAL, spec.los_gains(), t)
                .map_err(|e| err("gains", e.to_string()))?,
        ),
    })
}

/// A LABC controller's design as a declaration: its model, the parameters in declaration
/// order, the gains in the design's order and the integral gains (`K_I` per integrator, window,
/// limit, β) when the entry sets integral action.
struct Design {
    model: crate::interpreted::SourceModel,
    params: Vec<f64>,
    gains: Vec<f64>,
    integral: Option<(Vec<f64>, f64, f64, f64)>,
}

impl Design {
    /// The design of a LABC entry: a built-in kind's declaration (`LABC_DECLARATION`) with the
    /// parameters it is built with, or a `kind = "labc"` entry's model read from its file.
    /// Errors name the key.
    fn of(spec: &ControllerSpec, path: &Path) -> Result<Self, (&'static str, String)> {
        use labc_models::{PioneerDynamic, PioneerExact};
        let (l, _) = spec
            .labc()
            .ok_or(("kind", "not a LABC controller".to_string()))?;
        let dynamic = || DynamicPreset::default().model().param_values().to_vec();
        let builtin = |decl: &str, params: Vec<f64>| {
            crate::interpreted::SourceModel::parse(decl, "(declaration)", None)
                .map(|m| (m, params))
                .map_err(|e| ("kind", e))
        };
        let (model, params) = match spec {
            ControllerSpec::LabcC1(_) => builtin(PioneerContinuous::LABC_DECLARATION, vec![])?,
            ControllerSpec::LabcC2(_) if l.integral.is_some() => {
                builtin(PioneerKinematicIntegral::LABC_DECLARATION, vec![])?
            }
            ControllerSpec::LabcC2(_) => builtin(PioneerKinematic::LABC_DECLARATION, vec![])?,
            ControllerSpec::LabcC3(_) => builtin(PioneerTrapezoidal::LABC_DECLARATION, vec![])?,
            ControllerSpec::LabcC4(_) => {
                builtin(PioneerDynamicContinuous::LABC_DECLARATION, dynamic())?
            }
            ControllerSpec::LabcC5(_) => builtin(PioneerExact::LABC_DECLARATION, vec![])?,
            ControllerSpec::LabcDynamic(_) => builtin(PioneerDynamic::LABC_DECLARATION, dynamic())?,
            ControllerSpec::LabcDynamicPredictive(_) => builtin(
                labc_models::PioneerDynamicPredictive::LABC_DECLARATION,
                dynamic(),
            )?,
            ControllerSpec::LabcVessel(_) => builtin(
                Vessel::LABC_DECLARATION,
                Vessel::NOMINAL.param_values().to_vec(),
            )?,
            ControllerSpec::LabcVesselPredictive(_) => builtin(
                labc_models::VesselPredictive::LABC_DECLARATION,
                Vessel::NOMINAL.param_values().to_vec(),
            )?,
            _ => {
                let f = l.model.as_ref().ok_or(("model", "missing".to_string()))?;
                let m = f.load(path).map_err(|e| ("model", e))?;
                let p = m
                    .params_by_name(&f.params)
                    .map_err(|e| ("model.params", e))?;
                (m, p)
            }
        };
        let names = model.gain_names().map_err(|e| ("model", e))?;
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        let gains = l.gains_vec(&names).map_err(|e| ("gains", e))?;
        let integral = match &l.integral {
            None => None,
            Some(i) => {
                let program = model
                    .code()
                    .expect("gain_names checked the design")
                    .program();
                if program.integrators.is_empty() {
                    return Err((
                        "integral",
                        format!(
                            "model `{}` declares no integral action (`integral = …` in its declaration)",
                            model.name()
                        ),
                    ));
                }
                if program.integral_order != 1 {
                    return Err((
                        "integral",
                        format!(
                            "the design has integral action of order {}; scenario files set first-order integral gains only",
                            program.integral_order
                        ),
                    ));
                }
                let (ki, window, limit, beta) = i.values();
                Some((vec![ki; program.integrators.len()], window, limit, beta))
            }
        };
        Ok(Design {
            model,
            params,
            gains,
            integral,
        })
    }
}

/// The controller of a `kind = "labc"` entry: its model read from the file, its gains by the
/// design's state names, the extrapolation where the design extrapolates, and integral action
/// where it has it. Errors name the key.
fn file_controller(
    spec: &ControllerSpec,
    l: &LabcSpec,
    t: f64,
    path: &Path,
) -> Result<crate::interpreted::InterpretedController, (&'static str, String)> {
    let d = Design::of(spec, path)?;
    let program = d.model.code().expect("a design").program();
    let extrapolates = program
        .stmts
        .iter()
        .any(|s| matches!(s.kind, labc_codegen::lower::StmtKind::Extrapolate { .. }));
    l.no_extrapolation(extrapolates)
        .map_err(|e| ("extrapolation", e))?;
    let order = l.extrapolation.map(ExtrapolationName::order);
    let mut c = d
        .model
        .controller(&d.params, &d.gains, t, order)
        .map_err(|e| ("gains", e))?;
    if let Some((ki, window, limit, beta)) = &d.integral {
        c.set_integral(ki, *window, *limit, *beta)
            .map_err(|e| ("integral", e))?;
    }
    Ok(c)
}

/// The stability report of a LABC controller's design on its own model.
fn design_stability(
    spec: &ControllerSpec,
    period: f64,
    path: &Path,
    nominal: &labc_codegen::stability::Nominal,
    on_flow: bool,
) -> DesignReport {
    let (l, _) = spec.labc().ok_or("not a LABC controller")?;
    let d = Design::of(spec, path).map_err(|(key, e)| format!("`{key}`: {e}"))?;
    let settings = labc_codegen::stability::Settings {
        params: d.params,
        gains: d.gains,
        period,
        extrapolation: l.extrapolation.map(ExtrapolationName::order),
        integral: d.integral.map(|(ki, window, limit, _)| (ki, window, limit)),
        on_flow,
    };
    let mut cl = labc_codegen::stability::ClosedLoop::new(d.model.derived(), &settings)?;
    cl.report(&d.model.name(), nominal)
}

/// One spectral radius of a design ([`Scenario::design_radii`]).
#[derive(Clone, Debug, PartialEq)]
pub struct DesignRadius {
    /// The steady motion.
    pub motion: labc_codegen::stability::Nominal,
    /// On the model's flow (an Euler design), rather than the design model.
    pub on_flow: bool,
    /// ρ.
    pub spectral_radius: f64,
    /// Where the slowest mode lives ([`labc_codegen::stability::StabilityReport::slowest_in`]).
    pub slowest_in: String,
}

/// `a line at 0.3 m/s` or `a circle of radius 1 at 0.15 m/s`.
pub fn describe_motion(m: &labc_codegen::stability::Nominal) -> String {
    match *m {
        labc_codegen::stability::Nominal::Line { speed, .. } => {
            format!("a line at {}", round_sig(speed))
        }
        labc_codegen::stability::Nominal::Circle { radius, speed } => {
            format!(
                "a circle of radius {} at {}",
                round_sig(radius),
                round_sig(speed)
            )
        }
    }
}

/// `v` rounded to four significant digits, as text.
fn round_sig(v: f64) -> String {
    format!("{}", round4(v))
}

/// `v` rounded to four significant digits (0 and non-finite values as they are).
pub(crate) fn round4(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let scale = 10f64.powi(3 - v.abs().log10().floor() as i32);
    (v * scale).round() / scale
}

/// A LABC controller's stability report, or why it could not be analysed.
pub type DesignReport = Result<labc_codegen::stability::StabilityReport, String>;

/// Which table of a file that is valid TOML but not a valid scenario is wrong, and why: a
/// `[[controller]]` (by index and name), a `[[disturbance]]` or the `[reference]`, each read on
/// its own (the whole file's error, with its line, is kept for the rest). The whole file's error cannot say: a table whose `kind` chooses its fields
/// is read as a whole, and its error points at the first one of its kind.
fn locate_error(text: &str) -> Option<String> {
    let doc: toml::Table = toml::from_str(text).ok()?;
    let clean = |e: toml::de::Error| e.message().trim_end().to_string();
    if let Some(list) = doc.get("controller").and_then(toml::Value::as_array) {
        for (n, c) in list.iter().enumerate() {
            if let Err(e) = c.clone().try_into::<ControllerSpec>() {
                let name = c
                    .get("name")
                    .and_then(toml::Value::as_str)
                    .map(|s| format!(" ({s})"))
                    .unwrap_or_default();
                return Some(format!("`controller[{n}]`{name}: {}", clean(e)));
            }
        }
    }
    if let Some(list) = doc.get("disturbance").and_then(toml::Value::as_array) {
        for (n, d) in list.iter().enumerate() {
            if let Err(e) = d.clone().try_into::<DisturbanceSpec>() {
                return Some(format!("`disturbance[{n}]`: {}", clean(e)));
            }
        }
    }
    if let Some(r) = doc.get("reference") {
        if let Err(e) = r.clone().try_into::<ReferenceSpec>() {
            return Some(format!("`reference`: {}", clean(e)));
        }
    }
    None
}

/// One file of [`write_folder`]: its name, and what writes its content (a trace is streamed,
/// not copied into memory).
pub type FileWriter<'a> = (
    String,
    Box<dyn Fn(&mut dyn std::io::Write) -> std::io::Result<()> + 'a>,
);

/// Writes `files` (name, what writes the content) into the folder `out`, all or nothing
/// ([`Staging`]).
///
/// # Errors
/// `out` exists and is not a folder, or an I/O error.
pub fn write_folder(out: &Path, files: &[FileWriter<'_>]) -> Result<(), String> {
    let mut stage = Staging::new(out)?;
    for (name, write) in files {
        stage.add(name, |w| write(w))?;
    }
    stage.commit()
}

/// Files on their way into the folder `out`, all or nothing: they are written into a staging
/// folder beside `out`, then moved into place by [`Staging::commit`] (the staging folder becomes
/// `out` when there is none); dropped without a commit, nothing of them is left. An error names
/// `out` or the file, never the staging folder.
pub struct Staging {
    out: PathBuf,
    stage: PathBuf,
    names: Vec<String>,
}

impl Staging {
    /// An empty staging folder for `out`.
    ///
    /// # Errors
    /// `out` exists and is not a folder, or an I/O error.
    pub fn new(out: &Path) -> Result<Self, String> {
        let shown = out.display();
        if out.exists() && !out.is_dir() {
            return Err(format!("{shown}: exists and is not a folder"));
        }
        let parent = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent)
            .map_err(|e| format!("{}: cannot create the folder: {e}", parent.display()))?;
        let leaf = out
            .file_name()
            .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
        let stage = parent.join(format!(".{leaf}.labc-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&stage);
        std::fs::create_dir(&stage).map_err(|e| format!("{shown}: cannot write: {e}"))?;
        Ok(Staging {
            out: out.to_path_buf(),
            stage,
            names: Vec::new(),
        })
    }

    /// Writes file `name` of the folder through `write`.
    ///
    /// # Errors
    /// An I/O error, naming the file in `out`.
    pub fn add(
        &mut self,
        name: &str,
        write: impl FnOnce(&mut dyn std::io::Write) -> std::io::Result<()>,
    ) -> Result<(), String> {
        let fail =
            |e: std::io::Error| format!("{}: cannot write: {e}", self.out.join(name).display());
        let mut file = std::fs::File::create(self.stage.join(name)).map_err(fail)?;
        write(&mut file).map_err(fail)?;
        self.names.push(name.to_string());
        Ok(())
    }

    /// Moves every file into `out`: checked first that each can go there, so that a blocked
    /// path replaces nothing.
    ///
    /// # Errors
    /// A target that is a folder, or an I/O error.
    pub fn commit(self) -> Result<(), String> {
        let out = &self.out;
        if !out.exists() && std::fs::rename(&self.stage, out).is_ok() {
            return Ok(());
        }
        std::fs::create_dir_all(out)
            .map_err(|e| format!("{}: cannot create: {e}", out.display()))?;
        for name in &self.names {
            let target = out.join(name);
            if target.is_dir() {
                return Err(format!(
                    "{}: is a folder, where a file is to be written",
                    target.display()
                ));
            }
        }
        for name in &self.names {
            std::fs::rename(self.stage.join(name), out.join(name))
                .map_err(|e| format!("{}: cannot write: {e}", out.join(name).display()))?;
        }
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.stage);
    }
}

/// The largest initial state a file may give: beyond it a run's squared errors overflow, and
/// no plant in metres, radians or their rates starts there.
const MAX_INITIAL: f64 = 1e9;

/// A name that can be a file or folder name anywhere: non-empty, letters, digits, `-`, `_`.
fn plain_name(nm: &str) -> bool {
    !nm.is_empty()
        && nm
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_')
}

fn positive(v: &f64) -> Result<(), String> {
    if v.is_finite() && *v > 0.0 {
        Ok(())
    } else {
        Err(format!("{v} must be finite and positive"))
    }
}

/// `summary.csv`: one row per controller.
pub fn summary_csv(results: &[RunResult]) -> String {
    let mut header = vec![
        "controller".to_string(),
        "cost".into(),
        "cost_after_settle".into(),
    ];
    if let Some(r) = results.first() {
        for n in &r.trace.tracked_names {
            header.push(format!("iae_{n}"));
        }
        for n in &r.trace.tracked_names {
            header.push(format!("ise_{n}"));
        }
    }
    header.extend(
        [
            "max_error",
            "effort",
            "saturated_fraction",
            "saturated_after_settle",
            "chatter",
            "clamped_fraction",
            "max_violation",
            "mean_step_us",
        ]
        .map(String::from),
    );
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(&header).expect("memory");
    for r in results {
        let m = &r.metrics;
        let mut row = vec![
            r.name.clone(),
            format!("{:?}", m.cost),
            format!("{:?}", m.cost_after_settle),
        ];
        row.extend(m.iae.iter().chain(&m.ise).map(|v| format!("{v:?}")));
        row.extend(
            [
                m.max_error,
                m.effort,
                m.saturated_fraction,
                m.saturated_after_settle,
                m.chatter,
                m.clamped_fraction,
                r.max_violation,
                m.mean_step_seconds * 1e6,
            ]
            .map(|v| format!("{v:?}")),
        );
        w.write_record(&row).expect("memory");
    }
    String::from_utf8(w.into_inner().expect("memory")).expect("utf-8")
}

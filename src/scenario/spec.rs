//! The scenario file as written: the TOML tables and their checks.

use super::*;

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

pub(super) fn default_substeps() -> usize {
    10
}

/// Not given in the file: resolved against the duration by [`Ctx::check_timing`].
pub(super) fn default_settle() -> f64 {
    f64::NAN
}

/// The default start of the "after settling" window of a run of `duration` seconds.
pub(super) fn default_settle_for(duration: f64) -> f64 {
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
    pub(super) fn describe(&self) -> String {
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
    pub(super) fn load(&self, scenario: &Path) -> Result<crate::interpreted::SourceModel, String> {
        let path = scenario
            .parent()
            .map_or_else(|| self.file.clone(), |d| d.join(&self.file));
        crate::interpreted::SourceModel::load(&path, self.name.as_deref())
            .map_err(|e| e.to_string())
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
    pub(super) fn order(self) -> Extrapolation {
        match self {
            ExtrapolationName::Zero => Extrapolation::Zero,
            ExtrapolationName::First => Extrapolation::First,
            ExtrapolationName::Second => Extrapolation::Second,
            ExtrapolationName::Quadratic => Extrapolation::Quadratic,
        }
    }

    pub(super) fn name(self) -> &'static str {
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
    pub(super) fn name(self) -> &'static str {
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
    pub(super) fn constraints(&self, names: &[&str]) -> Result<InputConstraints, String> {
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

    pub(super) fn fallback(&self) -> Fallback {
        match self.fallback {
            Some(FallbackName::Error) => Fallback::Error,
            _ => Fallback::HoldLast,
        }
    }

    pub(super) fn describe(&self) -> String {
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
    pub(super) fn values(&self) -> (f64, f64, f64, f64) {
        (
            self.ki,
            self.window.unwrap_or(f64::INFINITY),
            self.limit.unwrap_or(f64::INFINITY),
            self.back_calculation.unwrap_or(1.0),
        )
    }

    pub(super) fn describe(&self) -> String {
        let (ki, w, l, b) = self.values();
        format!("; integral K_I = {ki}, window {w}, limit {l}, back-calculation {b}")
    }
}

impl LabcSpec {
    /// The gains in `names` order.
    pub(super) fn gains<const N: usize>(&self, names: [&str; N]) -> Result<[f64; N], String> {
        let v = self.gains_vec(&names)?;
        Ok(std::array::from_fn(|i| v[i]))
    }

    /// [`LabcSpec::gains`] for any number of gains.
    pub(super) fn gains_vec(&self, names: &[&str]) -> Result<Vec<f64>, String> {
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

    pub(super) fn describe(&self, what: &str) -> String {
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
    pub(super) fn no_extrapolation(&self, extrapolates: bool) -> Result<(), String> {
        match self.extrapolation {
            Some(_) if !extrapolates => Err("this controller does not extrapolate its decided references (only the Euler designs do, eq. (30)); remove `extrapolation`".into()),
            _ => Ok(()),
        }
    }

    /// Fails for a kind whose design has no integral action when the file asks for it.
    pub(super) fn no_integral(&self) -> Result<(), String> {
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
    pub(super) fn build<G, C: Controller + Send + 'static, const N: usize>(
        &self,
        names: [&str; N],
        from: fn([f64; N]) -> G,
        default: Extrapolation,
        new: impl FnOnce(G, Extrapolation) -> Result<C, labc_core::DesignError>,
    ) -> Result<Box<dyn Controller + Send>, String> {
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
    pub(super) fn build_with_integral<G, C: Controller + 'static, const N: usize>(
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
    pub(super) fn extrapolates(&self) -> bool {
        matches!(self, ControllerSpec::Labc(_))
            || self.builtin().is_some_and(|(_, k)| k.extrapolates)
    }

    /// The LABC settings and what the controller is, for the generated kinds.
    pub(super) fn labc(&self) -> Option<(&LabcSpec, &'static str)> {
        match self {
            ControllerSpec::Labc(l) => Some((l, "LABC, interpreted from a source file")),
            _ => self.builtin().map(|(l, k)| (l, k.description)),
        }
    }

    /// The controller's kind and the settings it runs with, for reports.
    pub(super) fn describe(&self) -> String {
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
    pub(super) fn los_gains(&self) -> LosPidGains {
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

    pub(super) fn name(&self) -> &str {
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

/// The largest initial state a file may give: beyond it a run's squared errors overflow, and
/// no plant in metres, radians or their rates starts there.
pub(super) const MAX_INITIAL: f64 = 1e9;

/// A name that can be a file or folder name anywhere: non-empty, letters, digits, `-`, `_`.
pub(super) fn plain_name(nm: &str) -> bool {
    !nm.is_empty()
        && nm
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_')
}

pub(super) fn positive(v: &f64) -> Result<(), String> {
    if v.is_finite() && *v > 0.0 {
        Ok(())
    } else {
        Err(format!("{v} must be finite and positive"))
    }
}

//! The steps of [`Scenario::parse`](super::Scenario::parse): the plant, the reference, the
//! disturbances and the controllers built from the file, each error naming its key.

use super::*;

/// A plant and its nominal symmetric input limits (`None`: unlimited).
pub(super) type PlantAndLimits = (Box<dyn Model>, Vec<Option<f64>>);

/// The steps of [`Scenario::parse`], each reporting errors as `file: `key`: problem`.
pub(super) struct Ctx<'a> {
    pub(super) path: &'a Path,
}

impl Ctx<'_> {
    pub(super) fn err(&self, key: &str, msg: String) -> ScenarioError {
        ScenarioError(format!("{}: `{key}`: {msg}", self.path.display()))
    }

    /// The period, duration, substeps and settling time, before any work: the sample count
    /// is checked here, not when the run starts (a stability analysis comes first).
    pub(super) fn check_timing(&self, file: &mut ScenarioFile) -> Result<(), ScenarioError> {
        file.settle_time = self.timing(
            file.period,
            file.duration,
            file.substeps,
            Some(file.settle_time).filter(|s| !s.is_nan()),
        )?;
        Ok(())
    }

    /// [`Ctx::check_timing`] of a period, a duration, substeps and a settling time (its default
    /// when `None`), which it returns.
    pub(super) fn timing(
        &self,
        period: f64,
        duration: f64,
        substeps: usize,
        settle_time: Option<f64>,
    ) -> Result<f64, ScenarioError> {
        positive(&period).map_err(|m| self.err("period", m))?;
        positive(&duration).map_err(|m| self.err("duration", m))?;
        if substeps == 0 {
            return Err(self.err("substeps", "must be at least 1".into()));
        }
        let samples = (duration / period).round();
        if samples < 1.0 {
            return Err(self.err(
                "period",
                format!(
                    "{period} s is longer than the run ({duration} s): the run would have no sample"
                ),
            ));
        }
        let max = labc_core::harness::MAX_SAMPLES;
        if samples > max as f64 {
            return Err(self.err(
                "duration",
                format!(
                    "{duration} s at a period of {period} s is {samples:e} samples, more than one run records ({max})"
                ),
            ));
        }
        let most = labc_core::harness::MAX_SUBSTEPS;
        if substeps > most {
            return Err(self.err(
                "substeps",
                format!("{substeps} is more than {most} per period"),
            ));
        }
        match settle_time {
            None => Ok(default_settle_for(duration)),
            Some(settle) if (0.0..duration).contains(&settle) => Ok(settle),
            Some(settle) => Err(self.err(
                "settle_time",
                format!(
                    "{settle} must lie in [0, duration) = [0, {duration}): the cost after settling would cover no sample"
                ),
            )),
        }
    }

    /// The scenario's name: `name` when given (letters, digits, `-` and `_`: it names the
    /// output folder, so it cannot reach outside it), else the file's stem with any other
    /// character replaced by `_`.
    pub(super) fn scenario_name(&self, given: Option<&str>) -> Result<String, ScenarioError> {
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
    pub(super) fn scaled<const N: usize>(
        &self,
        spec: &PlantSpec,
        names: &[&str],
        values: [f64; N],
    ) -> Result<[f64; N], ScenarioError> {
        let v = self.scaled_vec(spec, names, values.to_vec())?;
        Ok(std::array::from_fn(|i| v[i]))
    }

    /// [`Ctx::scaled`] for any number of parameters.
    pub(super) fn scaled_vec(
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

    pub(super) fn plant(&self, spec: &PlantSpec) -> Result<PlantAndLimits, ScenarioError> {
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
                    .map_err(|e| self.err("plant.model.params", e.to_string()))?;
                let names: Vec<&str> = names.iter().map(String::as_str).collect();
                let values = self.scaled_vec(spec, &names, values)?;
                let plant = m
                    .plant(&values)
                    .map_err(|e| self.err("plant.model", e.to_string()))?;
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

    pub(super) fn initial_state(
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

    pub(super) fn input_index(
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

    pub(super) fn limits(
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

    pub(super) fn disturbance(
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
    pub(super) fn check_reference(&self, spec: &ReferenceSpec) -> Result<(), ScenarioError> {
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
    pub(super) fn reference(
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

    pub(super) fn check_controller_names(
        &self,
        controllers: &[ControllerSpec],
    ) -> Result<(), ScenarioError> {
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

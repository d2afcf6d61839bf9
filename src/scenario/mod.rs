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

mod build;
mod kinds;
mod parse;
pub mod parts;
mod report;
mod spec;

use build::*;
pub use kinds::{BuiltinKind, BUILTIN_KINDS};
use parse::*;
pub use report::*;
pub use spec::*;

/// A scenario could not be loaded or run. The message names the file, the key and the problem.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ScenarioError(pub String);

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ScenarioError {}

impl From<report::WriteError> for ScenarioError {
    fn from(e: report::WriteError) -> Self {
        ScenarioError(e.to_string())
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
    controllers: Vec<Box<dyn Controller + Send>>,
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
        let (controllers, own): (Vec<Box<dyn Controller + Send>>, Vec<_>) =
            built.into_iter().unzip();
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
    ) -> Result<Option<Vec<DesignRadius>>, RadiiError> {
        let Some(spec) = self.file.controller.iter().find(|c| c.name() == name) else {
            return Err(RadiiError::NoController(name.to_string()));
        };
        let Some((l, _)) = spec.labc() else {
            return Ok(None);
        };
        let d = Design::of(spec, &self.path)
            .map_err(|(key, message)| RadiiError::Design { key, message })?;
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
                integral: d.integral.clone(),
                on_flow,
            };
            let mut cl = labc_codegen::stability::ClosedLoop::new(d.model.derived(), &settings)
                .map_err(|error| RadiiError::Stability { about: None, error })?;
            for m in motions {
                let r = cl
                    .report(&d.model.name(), m)
                    .map_err(|error| RadiiError::Stability {
                        about: Some(format!(
                            "{}{}",
                            describe_motion(m),
                            if on_flow { " on the flow" } else { "" }
                        )),
                        error,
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
        write_folder(out, &files).map_err(ScenarioError::from)
    }

    /// Runs the scenario and writes `<controller>.csv`, `summary.csv` and `summary.md` to `out`.
    /// Each controller's trace is written as soon as its run ends and then dropped (the results'
    /// traces keep their names, not their samples), so a long run holds one trace at a time.
    ///
    /// # Errors
    /// A failing run (nothing is written then) or an I/O error.
    pub fn run_and_write(&mut self, out: &Path) -> Result<Vec<RunResult>, ScenarioError> {
        let mut stage = Staging::new(out).map_err(ScenarioError::from)?;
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
                .map_err(ScenarioError::from)?;
            match run {
                Some(Ok((r, _))) => results.push(r),
                Some(Err(e)) => return Err(e),
                None => unreachable!("the stage writes every file it is given"),
            }
        }
        let summary = summary_csv(&results);
        stage
            .add("summary.csv", |w| w.write_all(summary.as_bytes()))
            .map_err(ScenarioError::from)?;
        let md = self.summary_md(&results);
        stage
            .add("summary.md", |w| w.write_all(md.as_bytes()))
            .map_err(ScenarioError::from)?;
        stage.commit().map_err(ScenarioError::from)?;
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

/// Why [`Scenario::design_radii`] has no radii.
#[derive(Clone, Debug, PartialEq)]
pub enum RadiiError {
    /// The scenario has no controller of that name.
    NoController(String),
    /// The controller's design is refused: the key at fault and why.
    Design {
        /// The controller's key (`gains`, `integral`, …).
        key: &'static str,
        /// Why.
        message: String,
    },
    /// The closed loop cannot be analysed: about which motion (and whether on the flow), when
    /// the analysis got that far, and why.
    Stability {
        /// `a line at 0.3 m/s on the flow`, or `None` when the loop could not be set up.
        about: Option<String>,
        /// The analysis's error.
        error: labc_codegen::stability::StabilityError,
    },
}

impl fmt::Display for RadiiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RadiiError::NoController(name) => write!(f, "no controller `{name}`"),
            RadiiError::Design { key, message } => write!(f, "`{key}`: {message}"),
            RadiiError::Stability { about: None, error } => error.fmt(f),
            RadiiError::Stability {
                about: Some(about),
                error,
            } => write!(f, "{about}: {error}"),
        }
    }
}

impl std::error::Error for RadiiError {}

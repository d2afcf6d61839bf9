//! The simulation harness: a true plant integrated by classical RK4 with commands held over each
//! sampling period, a controller fed by name-matched measurements, command disturbances and
//! saturation, and a recorded trace.

use crate::csv_io::Table;
use crate::model::{Controller, Model, Reference, StepInput};
use crate::trajectory::Trajectory;
use std::fmt;
use std::time::Instant;

/// An additive disturbance on one plant input (applied before saturation) or on one state's
/// derivative (a force per unit mass, a current's velocity).
#[derive(Clone, Debug, PartialEq)]
pub struct Disturbance {
    /// What it acts on.
    pub target: DisturbanceTarget,
    /// Its shape in time.
    pub shape: DisturbanceShape,
}

/// What a [`Disturbance`] is added to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DisturbanceTarget {
    /// Plant input `j`, added to the command before the limits; held over the period.
    Input(usize),
    /// The derivative of plant state `i`: `ẋ_i = f_i(x) + g_i(x) u + d(t)`, evaluated at the start
    /// of each RK4 substep and held over it.
    State(usize),
}

/// A disturbance as a function of time.
#[derive(Clone, Debug, PartialEq)]
pub enum DisturbanceShape {
    /// `value` for `start ≤ t < end`, 0 otherwise.
    Pulse {
        /// Size.
        value: f64,
        /// Start time.
        start: f64,
        /// End time (exclusive).
        end: f64,
    },
    /// `amplitude · sin(ω t + φ)` for `start ≤ t < end`.
    Sine {
        /// Amplitude.
        amplitude: f64,
        /// ω in rad/s.
        omega: f64,
        /// Phase φ.
        phase: f64,
        /// Start time.
        start: f64,
        /// End time (exclusive).
        end: f64,
    },
}

impl DisturbanceShape {
    /// The disturbance at time `t`.
    pub fn value(&self, t: f64) -> f64 {
        match *self {
            DisturbanceShape::Pulse { value, start, end } => {
                if (start..end).contains(&t) {
                    value
                } else {
                    0.0
                }
            }
            DisturbanceShape::Sine {
                amplitude,
                omega,
                phase,
                start,
                end,
            } => {
                if (start..end).contains(&t) {
                    amplitude * (omega * t + phase).sin()
                } else {
                    0.0
                }
            }
        }
    }
}

/// Settings of one simulation.
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfig {
    /// Simulated time span (s); `round(duration / T)` samples are taken.
    pub duration: f64,
    /// RK4 substeps per sampling period.
    pub substeps: usize,
    /// Symmetric limit `|u_j| ≤ L_j` per plant input (`None`: unlimited).
    pub limits: Vec<Option<f64>>,
    /// Command disturbances.
    pub disturbances: Vec<Disturbance>,
}

/// A simulation could not be set up or was stopped.
#[derive(Clone, Debug, PartialEq)]
pub enum SimError {
    /// The plant does not measure a state the controller needs.
    MissingMeasurement {
        /// The controller's state name.
        name: String,
        /// What the plant has.
        plant_states: Vec<String>,
    },
    /// Controller and plant disagree on the number of inputs.
    InputCount {
        /// Controller commands.
        controller: usize,
        /// Plant inputs.
        plant: usize,
    },
    /// Reference and controller disagree on the number of tracked states.
    ReferenceDim {
        /// Tracked states.
        tracked: usize,
        /// Reference components.
        reference: usize,
    },
    /// A setting is invalid.
    Config(String),
    /// The controller returned an error.
    Controller {
        /// Sample time.
        time: f64,
        /// The error.
        error: crate::ControlError,
    },
    /// The plant state became non-finite (the simulation diverged).
    Diverged {
        /// Sample time.
        time: f64,
    },
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimError::MissingMeasurement { name, plant_states } => write!(
                f,
                "the controller needs the measured state `{name}`, but the plant has only: {}",
                plant_states.join(", ")
            ),
            SimError::InputCount { controller, plant } => {
                write!(f, "the controller outputs {controller} command(s) but the plant has {plant} input(s)")
            }
            SimError::ReferenceDim { tracked, reference } => write!(
                f,
                "the controller tracks {tracked} state(s) but the reference has {reference} component(s)"
            ),
            SimError::Config(m) => f.write_str(m),
            SimError::Controller { time, error } => write!(f, "controller failed at t = {time}: {error}"),
            SimError::Diverged { time } => write!(f, "the plant state became non-finite at t = {time}"),
        }
    }
}

impl std::error::Error for SimError {}

/// Everything recorded at each sample `t_n`.
#[derive(Clone, Debug, PartialEq)]
pub struct Trace {
    /// Plant state names.
    pub state_names: Vec<String>,
    /// Tracked state names.
    pub tracked_names: Vec<String>,
    /// Controller command names.
    pub command_names: Vec<String>,
    /// Plant input names.
    pub plant_input_names: Vec<String>,
    /// Sample times.
    pub time: Vec<f64>,
    /// Plant states `x_n`.
    pub states: Vec<Vec<f64>>,
    /// Tracked references `z_ref,n`.
    pub reference: Vec<Vec<f64>>,
    /// Index in the plant state of each tracked state (`states[n][tracked_index[i]]` is `z_i,n`).
    pub tracked_index: Vec<usize>,
    /// Controller commands `u_n`.
    pub commands: Vec<Vec<f64>>,
    /// Inputs applied to the plant (after disturbance and saturation).
    pub applied: Vec<Vec<f64>>,
    /// Whether any applied input was clipped.
    pub saturated: Vec<bool>,
    /// Whether the controller's step took a closed form's least-squares best
    /// ([`Controller::clamped`]).
    pub clamped: Vec<bool>,
    /// The plant's symmetric input limits `|u_j| ≤ L_j` the run had (`None`: unlimited), by
    /// plant input.
    pub limits: Vec<Option<f64>>,
    /// Wall-clock seconds of each controller step (not written to CSV: not reproducible).
    pub step_seconds: Vec<f64>,
}

impl Trace {
    /// An empty trace with room for `samples` samples.
    fn empty(
        plant: &dyn Model,
        controller: &dyn Controller,
        tracked_index: Vec<usize>,
        limits: Vec<Option<f64>>,
        samples: usize,
    ) -> Self {
        let owned = |names: &[&str]| names.iter().map(|s| s.to_string()).collect();
        Trace {
            state_names: owned(plant.state_names()),
            tracked_names: owned(controller.tracked_names()),
            command_names: owned(controller.input_names()),
            plant_input_names: owned(plant.input_names()),
            tracked_index,
            time: Vec::with_capacity(samples),
            states: Vec::with_capacity(samples),
            reference: Vec::with_capacity(samples),
            commands: Vec::with_capacity(samples),
            applied: Vec::with_capacity(samples),
            saturated: Vec::with_capacity(samples),
            clamped: Vec::with_capacity(samples),
            limits,
            step_seconds: Vec::with_capacity(samples),
        }
    }

    /// The trace as a table: `t`, plant states, `<tracked>_ref`, `<command>_cmd`, plant inputs.
    pub fn to_table(&self) -> Table {
        let columns = self.columns();
        let rows = (0..self.time.len()).map(|n| self.row(n)).collect();
        Table { columns, rows }
    }

    /// Sample `n` as a row of [`Trace::to_table`].
    fn row(&self, n: usize) -> Vec<f64> {
        let mut r = vec![self.time[n]];
        r.extend(&self.states[n]);
        r.extend(&self.reference[n]);
        r.extend(&self.commands[n]);
        r.extend(&self.applied[n]);
        r
    }

    /// [`Trace::to_table`]'s CSV text (as [`Table::to_csv_string`] writes it), written to `out`
    /// a row at a time: no copy of the trace is made.
    ///
    /// # Errors
    /// An I/O error of `out`.
    #[cfg(feature = "csv")]
    pub fn write_csv(&self, out: &mut dyn std::io::Write) -> std::io::Result<()> {
        let mut w = self.csv_stream(out);
        for n in 0..self.time.len() {
            w.row(&self.sample(n));
        }
        w.finish()
    }

    /// A writer of [`Trace::write_csv`]'s text that takes the samples one at a time (from
    /// [`simulate_each`]), its header (this trace's columns) written first.
    #[cfg(feature = "csv")]
    pub fn csv_stream<'w>(&self, out: &'w mut dyn std::io::Write) -> CsvStream<'w> {
        let mut w = csv::Writer::from_writer(std::io::BufWriter::new(out));
        let error = w.write_record(self.columns()).err();
        CsvStream {
            w,
            error,
            row: Vec::new(),
        }
    }

    /// The column names of [`Trace::to_table`].
    fn columns(&self) -> Vec<String> {
        // The plain names first; a derived name (`x_ref`, `v_cmd`) that one of them already
        // takes gets one more `_` before its suffix until it is free (`speed__cmd` beside an
        // input named `speed_cmd`).
        let mut taken: std::collections::HashSet<String> = std::iter::once("t".to_string())
            .chain(self.state_names.iter().cloned())
            .chain(self.plant_input_names.iter().cloned())
            .collect();
        let mut derived = |n: &str, suffix: &str| {
            let mut sep = "_".to_string();
            loop {
                let name = format!("{n}{sep}{suffix}");
                if taken.insert(name.clone()) {
                    return name;
                }
                sep.push('_');
            }
        };
        let refs: Vec<String> = self
            .tracked_names
            .iter()
            .map(|n| derived(n, "ref"))
            .collect();
        let cmds: Vec<String> = self
            .command_names
            .iter()
            .map(|n| derived(n, "cmd"))
            .collect();
        let mut columns = vec!["t".to_string()];
        columns.extend(self.state_names.iter().cloned());
        columns.extend(refs);
        columns.extend(cmds);
        columns.extend(self.plant_input_names.iter().cloned());
        columns
    }
}

/// [`Trace::csv_stream`]: CSV rows written as the samples come; the first error is kept and
/// reported by [`CsvStream::finish`] (rows after it are not written).
#[cfg(feature = "csv")]
pub struct CsvStream<'w> {
    w: csv::Writer<std::io::BufWriter<&'w mut dyn std::io::Write>>,
    error: Option<csv::Error>,
    row: Vec<String>,
}

#[cfg(feature = "csv")]
impl CsvStream<'_> {
    /// Writes one sample as a row: `t`, the state, the references, the command, the applied
    /// inputs, each as Rust's shortest round-trip form.
    pub fn row(&mut self, s: &Sample<'_>) {
        if self.error.is_some() {
            return;
        }
        self.row.clear();
        let values = std::iter::once(&s.time)
            .chain(s.state)
            .chain(s.reference)
            .chain(s.command)
            .chain(s.applied);
        self.row.extend(values.map(|v| format!("{v:?}")));
        if let Err(e) = self.w.write_record(&self.row) {
            self.error = Some(e);
        }
    }

    /// Flushes the rows; the first error of any write.
    ///
    /// # Errors
    /// An I/O error of the output.
    pub fn finish(mut self) -> std::io::Result<()> {
        if let Some(e) = self.error {
            return Err(std::io::Error::other(e.to_string()));
        }
        self.w.flush()
    }
}

/// Most samples one simulation runs ([`simulate`] keeps them all in memory; [`simulate_each`] streams
/// them, and `labc run` writes them to its CSV files as they come, in memory that does not grow).
pub const MAX_SAMPLES: usize = 10_000_000;
/// Most RK4 substeps per sampling period.
pub const MAX_SUBSTEPS: usize = 100_000;

/// One classical RK4 step of length `h` with the input held.
pub fn rk4_step(model: &dyn Model, x: &mut [f64], u: &[f64], h: f64, scratch: &mut Rk4Scratch) {
    let n = x.len();
    let Rk4Scratch {
        k1,
        k2,
        k3,
        k4,
        tmp,
    } = scratch;
    model.derivative(x, u, k1);
    for i in 0..n {
        tmp[i] = x[i] + 0.5 * h * k1[i];
    }
    model.derivative(tmp, u, k2);
    for i in 0..n {
        tmp[i] = x[i] + 0.5 * h * k2[i];
    }
    model.derivative(tmp, u, k3);
    for i in 0..n {
        tmp[i] = x[i] + h * k3[i];
    }
    model.derivative(tmp, u, k4);
    for i in 0..n {
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

/// Work buffers of [`rk4_step`].
#[derive(Clone, Debug)]
pub struct Rk4Scratch {
    k1: Vec<f64>,
    k2: Vec<f64>,
    k3: Vec<f64>,
    k4: Vec<f64>,
    tmp: Vec<f64>,
}

impl Rk4Scratch {
    /// Buffers for a state of dimension `n`.
    pub fn new(n: usize) -> Self {
        Rk4Scratch {
            k1: vec![0.0; n],
            k2: vec![0.0; n],
            k3: vec![0.0; n],
            k4: vec![0.0; n],
            tmp: vec![0.0; n],
        }
    }
}

/// Integrates the plant over one period `t` with `substeps` RK4 steps and the input held.
pub fn integrate_period(
    model: &dyn Model,
    x: &mut [f64],
    u: &[f64],
    t: f64,
    substeps: usize,
    scratch: &mut Rk4Scratch,
) {
    let h = t / substeps as f64;
    for _ in 0..substeps {
        rk4_step(model, x, u, h, scratch);
    }
}

/// A plant with constant additive terms on its state derivatives.
struct Disturbed<'a> {
    plant: &'a dyn Model,
    extra: &'a [f64],
}

impl Model for Disturbed<'_> {
    fn state_names(&self) -> &'static [&'static str] {
        self.plant.state_names()
    }
    fn input_names(&self) -> &'static [&'static str] {
        self.plant.input_names()
    }
    fn drift(&self, x: &[f64], f: &mut [f64]) {
        self.plant.drift(x, f);
        for (f, e) in f.iter_mut().zip(self.extra) {
            *f += e;
        }
    }
    fn input_matrix(&self, x: &[f64], g: &mut [f64]) {
        self.plant.input_matrix(x, g);
    }
    fn derivative(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
        self.plant.derivative(x, u, dx);
        for (d, e) in dx.iter_mut().zip(self.extra) {
            *d += e;
        }
    }
}

/// One sampling period from `t`, with the state disturbances of `config` (if any) held over each
/// substep.
fn integrate_disturbed(
    plant: &dyn Model,
    x: &mut [f64],
    u: &[f64],
    t: f64,
    period: f64,
    config: &SimConfig,
    rk: &mut Rk4Scratch,
) {
    let on_states = config
        .disturbances
        .iter()
        .any(|d| matches!(d.target, DisturbanceTarget::State(_)));
    if !on_states {
        integrate_period(plant, x, u, period, config.substeps, rk);
        return;
    }
    let h = period / config.substeps as f64;
    let mut extra = vec![0.0; x.len()];
    for s in 0..config.substeps {
        let ts = t + s as f64 * h;
        extra.iter_mut().for_each(|e| *e = 0.0);
        for d in &config.disturbances {
            if let DisturbanceTarget::State(i) = d.target {
                extra[i] += d.shape.value(ts);
            }
        }
        let model = Disturbed {
            plant,
            extra: &extra,
        };
        rk4_step(&model, x, u, h, rk);
    }
}

/// One sample of a run as [`simulate_each`] hands it over: what a [`Trace`] records of it.
#[derive(Clone, Copy, Debug)]
pub struct Sample<'a> {
    /// The sample time `t_n`.
    pub time: f64,
    /// The plant state `x_n`.
    pub state: &'a [f64],
    /// The tracked references `z_ref,n`.
    pub reference: &'a [f64],
    /// The controller's command `u_n`.
    pub command: &'a [f64],
    /// The inputs applied to the plant (after disturbance and saturation).
    pub applied: &'a [f64],
    /// Whether any applied input was clipped.
    pub saturated: bool,
    /// Whether the step took a least-squares best ([`Controller::clamped`]).
    pub clamped: bool,
    /// Wall-clock seconds of the controller's step.
    pub step_seconds: f64,
}

impl Trace {
    /// Sample `n` of the trace.
    pub fn sample(&self, n: usize) -> Sample<'_> {
        Sample {
            time: self.time[n],
            state: &self.states[n],
            reference: &self.reference[n],
            command: &self.commands[n],
            applied: &self.applied[n],
            saturated: self.saturated[n],
            clamped: self.clamped[n],
            step_seconds: self.step_seconds[n],
        }
    }

    /// The number of samples held.
    pub fn len(&self) -> usize {
        self.time.len()
    }

    /// Whether no sample is held.
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }
}

/// Runs `controller` against the true plant `plant` from `x0`, tracking `reference`.
///
/// The controller's states are read from the plant's states of the same names; its input names,
/// when the plant has states of those names (the dynamic robot's `v, w`), are handed over as
/// measured inputs. Commands map to plant inputs by position.
///
/// # Errors
/// [`SimError`] for mismatched names or sizes, bad settings, a controller error or divergence.
pub fn simulate(
    plant: &dyn Model,
    x0: &[f64],
    controller: &mut dyn Controller,
    reference: &dyn Trajectory,
    config: &SimConfig,
) -> Result<Trace, SimError> {
    let mut samples = Vec::new();
    let mut trace = simulate_each(plant, x0, controller, reference, config, &mut |s| {
        samples.push((
            s.time,
            s.state.to_vec(),
            s.reference.to_vec(),
            s.command.to_vec(),
            s.applied.to_vec(),
            s.saturated,
            s.clamped,
            s.step_seconds,
        ));
    })?;
    let n = samples.len();
    trace.time.reserve_exact(n);
    for (time, state, r, c, a, saturated, clamped, step_seconds) in samples {
        trace.time.push(time);
        trace.states.push(state);
        trace.reference.push(r);
        trace.commands.push(c);
        trace.applied.push(a);
        trace.saturated.push(saturated);
        trace.clamped.push(clamped);
        trace.step_seconds.push(step_seconds);
    }
    Ok(trace)
}

/// The trace a run of `controller` on `plant` would return, without its samples: its names,
/// the tracked states' places in the plant's state and the limits (a header for samples that
/// [`simulate_each`] streams).
///
/// # Errors
/// [`SimError`] for mismatched names or sizes, as [`simulate`].
pub fn describe(
    plant: &dyn Model,
    controller: &dyn Controller,
    reference: &dyn Trajectory,
    config: &SimConfig,
) -> Result<Trace, SimError> {
    let wiring = Wiring::new(plant, controller, reference)?;
    Ok(Trace::empty(
        plant,
        controller,
        wiring.tracked,
        config.limits.clone(),
        0,
    ))
}

/// [`simulate`] without keeping the samples: each is handed to `on_sample` as it is made, and
/// the trace returned holds the run's names, wiring and limits but no samples, so that a run's
/// memory does not grow with its duration (stream the samples to a file, accumulate metrics
/// with [`crate::metrics::Accumulator`]).
///
/// # Errors
/// As [`simulate`]; the samples before a controller error or a divergence have been handed
/// over.
pub fn simulate_each(
    plant: &dyn Model,
    x0: &[f64],
    controller: &mut dyn Controller,
    reference: &dyn Trajectory,
    config: &SimConfig,
    on_sample: &mut dyn FnMut(&Sample<'_>),
) -> Result<Trace, SimError> {
    let period = controller.period();
    let samples = check_config(plant, x0, config, period)?;
    let wiring = Wiring::new(plant, controller, reference)?;
    let (nc, nt) = (wiring.inputs.len(), wiring.tracked.len());
    let trace = Trace::empty(
        plant,
        controller,
        wiring.tracked.clone(),
        config.limits.clone(),
        0,
    );
    let mut x = x0.to_vec();
    let mut meas = vec![0.0; wiring.states.len()];
    let mut meas_u: Vec<Option<f64>> = vec![None; nc];
    let (mut r_now, mut r_next, mut r_rate, mut r_acc) =
        (vec![0.0; nt], vec![0.0; nt], vec![0.0; nt], vec![0.0; nt]);
    let (mut scratch_v, mut scratch_a) = (vec![0.0; nt], vec![0.0; nt]);
    // A controller that reads further ahead gets `z_ref,n … z_ref,n+P` from the trajectory
    // (exact for analytic references, interpolated for sampled ones).
    let ahead = controller.preview();
    let mut r_preview = vec![0.0; if ahead > 1 { (ahead + 1) * nt } else { 0 }];
    let mut command = vec![0.0; nc];
    let mut applied = vec![0.0; nc];
    let mut saturated_command = vec![0.0; nc];
    let mut rk = Rk4Scratch::new(x.len());
    controller.reset();
    for n in 0..samples {
        let t = n as f64 * period;
        for (m, &i) in meas.iter_mut().zip(&wiring.states) {
            *m = x[i];
        }
        for (m, i) in meas_u.iter_mut().zip(&wiring.inputs) {
            *m = i.map(|i| x[i]);
        }
        reference.sample(t, &mut r_now, &mut r_rate, &mut r_acc);
        reference.sample(t + period, &mut r_next, &mut scratch_v, &mut scratch_a);
        if !r_preview.is_empty() {
            r_preview[..nt].copy_from_slice(&r_now);
            r_preview[nt..2 * nt].copy_from_slice(&r_next);
            for (k, chunk) in r_preview.chunks_mut(nt).enumerate().skip(2) {
                reference.sample(t + k as f64 * period, chunk, &mut scratch_v, &mut scratch_a);
            }
        }
        let input = StepInput {
            time: t,
            state: &meas,
            measured_inputs: &meas_u,
            reference: Reference {
                now: &r_now,
                next: &r_next,
                rate: &r_rate,
                accel: &r_acc,
                preview: &r_preview,
            },
        };
        let started = Instant::now();
        controller
            .step(&input, &mut command)
            .map_err(|error| SimError::Controller { time: t, error })?;
        let elapsed = started.elapsed().as_secs_f64();
        let clipped = apply_command(config, t, &command, &mut applied);
        // What the actuators made of the command: the limits alone (the disturbances are the
        // plant's, not the controller's), for back-calculation anti-windup.
        for (j, (s, &c)) in saturated_command.iter_mut().zip(&command).enumerate() {
            *s = config.limits[j].map_or(c, |l| c.clamp(-l, l));
        }
        controller.applied(&saturated_command);
        on_sample(&Sample {
            time: t,
            state: &x,
            reference: &r_now,
            command: &command,
            applied: &applied,
            saturated: clipped,
            clamped: controller.clamped(),
            step_seconds: elapsed,
        });
        integrate_disturbed(plant, &mut x, &applied, t, period, config, &mut rk);
        if x.iter().any(|v| !v.is_finite()) {
            return Err(SimError::Diverged { time: t + period });
        }
    }
    Ok(trace)
}

/// Checks the initial state and the configuration against the plant; the number of samples.
fn check_config(
    plant: &dyn Model,
    x0: &[f64],
    config: &SimConfig,
    period: f64,
) -> Result<usize, SimError> {
    let plant_states = plant.state_names();
    let plant_inputs = plant.input_names();
    let bad = |m: String| Err(SimError::Config(m));
    if x0.len() != plant_states.len() {
        return bad(format!(
            "initial state has {} values but the plant has {} states",
            x0.len(),
            plant_states.len()
        ));
    }
    if let Some(i) = x0.iter().position(|v| !v.is_finite()) {
        return bad(format!("initial `{}` is not finite", plant_states[i]));
    }
    if !(config.duration.is_finite() && config.duration > 0.0) {
        return bad(format!(
            "duration {} must be finite and positive",
            config.duration
        ));
    }
    if config.substeps == 0 {
        return bad("substeps must be at least 1".into());
    }
    if config.limits.len() != plant_inputs.len() {
        return bad(format!(
            "{} limits given for {} plant inputs",
            config.limits.len(),
            plant_inputs.len()
        ));
    }
    if let Some(l) = config
        .limits
        .iter()
        .flatten()
        .find(|l| !(l.is_finite() && **l >= 0.0))
    {
        return bad(format!("limit {l} must be finite and non-negative"));
    }
    for d in &config.disturbances {
        match d.target {
            DisturbanceTarget::Input(j) if j >= plant_inputs.len() => {
                return bad(format!(
                    "disturbance on input {j} but the plant has {}",
                    plant_inputs.len()
                ));
            }
            DisturbanceTarget::State(i) if i >= plant_states.len() => {
                return bad(format!(
                    "disturbance on state {i} but the plant has {}",
                    plant_states.len()
                ));
            }
            _ => {}
        }
    }
    let samples = (config.duration / period).round();
    if samples > MAX_SAMPLES as f64 || config.substeps > MAX_SUBSTEPS {
        return bad(format!(
            "{samples} samples of {} substeps is beyond what one run records (at most {MAX_SAMPLES} samples and {MAX_SUBSTEPS} substeps)",
            config.substeps
        ));
    }
    Ok(samples as usize)
}

/// Where the controller's quantities are in the plant's state, matched by name.
struct Wiring {
    /// Plant state index of each controller state.
    states: Vec<usize>,
    /// Plant state index of each tracked state.
    tracked: Vec<usize>,
    /// For each controller input, the plant state that measures it, if any (the robot's v, w).
    inputs: Vec<Option<usize>>,
}

impl Wiring {
    fn new(
        plant: &dyn Model,
        controller: &dyn Controller,
        reference: &dyn Trajectory,
    ) -> Result<Self, SimError> {
        let plant_states = plant.state_names();
        let find = |name: &str| plant_states.iter().position(|s| *s == name);
        let required = |names: &[&str]| -> Result<Vec<usize>, SimError> {
            names
                .iter()
                .map(|n| {
                    find(n).ok_or_else(|| SimError::MissingMeasurement {
                        name: n.to_string(),
                        plant_states: plant_states.iter().map(|s| s.to_string()).collect(),
                    })
                })
                .collect()
        };
        let states = required(controller.state_names())?;
        let tracked = required(controller.tracked_names())?;
        let inputs: Vec<Option<usize>> = controller.input_names().iter().map(|n| find(n)).collect();
        if inputs.len() != plant.input_names().len() {
            return Err(SimError::InputCount {
                controller: inputs.len(),
                plant: plant.input_names().len(),
            });
        }
        if reference.dim() != tracked.len() {
            return Err(SimError::ReferenceDim {
                tracked: tracked.len(),
                reference: reference.dim(),
            });
        }
        Ok(Wiring {
            states,
            tracked,
            inputs,
        })
    }
}

/// The plant inputs for a command: disturbances added, then the limits applied. True when a
/// limit clipped an input.
fn apply_command(config: &SimConfig, t: f64, command: &[f64], applied: &mut [f64]) -> bool {
    let mut clipped = false;
    for (j, (&c, out)) in command.iter().zip(applied.iter_mut()).enumerate() {
        let mut u = c;
        for d in config
            .disturbances
            .iter()
            .filter(|d| d.target == DisturbanceTarget::Input(j))
        {
            u += d.shape.value(t);
        }
        if let Some(l) = config.limits[j] {
            if u.abs() > l {
                clipped = true;
                u = u.clamp(-l, l);
            }
        }
        *out = u;
    }
    clipped
}

//! Will these gains work? The closed loop of a derived controller on its own design model,
//! linearised about a steady motion, and its eigenvalues.
//!
//! Gains in `[0, 1)` per state do not make a discrete-time LABC design stable: the sacrificed
//! references of a cascade act one sample later per level, and the loop they close can have
//! modes outside the unit circle (a unicycle with a tracked gain 0 and a heading gain 0.3; a
//! unicycle with a lag on its speed at uniform gains 0.7). This module says so before anything
//! runs.
//!
//! The closed loop is the map `z_n = (x_n, m_n) → z_n+1 = (x_n+1, m_n+1)`: the controller's step
//! from the state `x_n` and its memory `m_n` (the history of its decided references, its
//! integrators, its previous command where the rule uses it), then the design model under the
//! command. The design model is the Euler map `x + T (f + g u)` for an Euler design (what the
//! design assumes, so on it the tracked error contracts exactly at the gains) and the model's
//! flow over the period otherwise (RK4, 20 substeps; the command held). The nominal motion is a
//! straight line at a given speed and heading in the first two tracked states (the others held
//! at 0), found as the fixed point of the map shifted by the line's displacement per sample, by
//! Newton's method from a short simulation. The Jacobian is exact: the interpreter evaluates the
//! controller program and the dynamics over [dual numbers](crate::scalar::Dual), one column per
//! direction (numeric and least-squares blocks differentiated by the implicit-function theorem).
//! Its eigenvalues come from nalgebra's real Schur form; each mode's eigenvector (by inverse
//! iteration) says which states and memories it lives in.

use std::fmt;
use std::sync::Arc;

use nalgebra::{Complex, DMatrix, DVector};

use crate::analysis::Unknown;
use crate::interpret::{Code, InterpretedModel, Interpreter, SetupError};
use crate::scalar::{Dual, Scalar};
use crate::Derived;
use labc_core::{Extrapolation, StepError};

/// How close to 1 a spectral radius counts as on the unit circle (marginal, not stable): a
/// repeated eigenvalue at 1 (a drag-free plant coasting at zero command) is computed only to
/// about the cube root of the rounding error.
pub const MARGIN: f64 = 1e-6;

/// What a spectral radius says of a loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// `ρ < 1 − MARGIN`: a small error decays.
    Stable,
    /// `|ρ − 1| ≤ MARGIN`: on the unit circle.
    Marginal,
    /// `ρ > 1 + MARGIN`: a small error grows.
    Unstable,
}

impl Verdict {
    /// The verdict on `rho` (with [`MARGIN`]).
    pub fn of(rho: f64) -> Self {
        if rho < 1.0 - MARGIN {
            Verdict::Stable
        } else if (rho - 1.0).abs() <= MARGIN {
            Verdict::Marginal
        } else {
            Verdict::Unstable
        }
    }

    /// `stable`, `marginal` or `unstable`.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Stable => "stable",
            Verdict::Marginal => "marginal",
            Verdict::Unstable => "unstable",
        }
    }
}

/// RK4 substeps per period for the flow of a non-Euler design model.
pub const FLOW_SUBSTEPS: usize = 20;

/// The motion the loop is linearised about.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Nominal {
    /// The first two tracked states move along a straight line at `speed` (units per second)
    /// in the direction `heading` (rad from the first tracked axis); one tracked state moves at
    /// `speed`; further tracked states stay at 0.
    Line {
        /// The speed.
        speed: f64,
        /// The direction.
        heading: f64,
    },
    /// The first two tracked states go round a circle of `radius` at about `speed`, starting at
    /// the origin in the direction of the first axis and turning left (further tracked states
    /// stay at 0). The speed is adjusted so that a lap takes a whole number `N` of samples; the
    /// steady motion is then periodic (angles gain 2π a lap) and the loop is linearised over a
    /// lap: ρ is the `N`-th root of the largest eigenvalue modulus of the lap's Jacobian.
    Circle {
        /// The radius.
        radius: f64,
        /// The speed (before the adjustment).
        speed: f64,
    },
}

impl Default for Nominal {
    fn default() -> Self {
        Nominal::Line {
            speed: 0.3,
            heading: 0.0,
        }
    }
}

impl Nominal {
    /// Samples per period of the steady motion: 1 for a line, a lap for a circle.
    pub fn samples(&self, period: f64) -> usize {
        match *self {
            Nominal::Line { .. } => 1,
            Nominal::Circle { radius, speed } => {
                ((std::f64::consts::TAU * radius / (speed * period)).round() as usize).max(8)
            }
        }
    }

    /// The speed along the nominal motion (for a circle, after the adjustment to whole laps).
    pub fn speed(&self, period: f64) -> f64 {
        match *self {
            Nominal::Line { speed, .. } => speed,
            Nominal::Circle { radius, .. } => {
                std::f64::consts::TAU * radius / (self.samples(period) as f64 * period)
            }
        }
    }

    /// The reference and its rate per tracked state at time `t`.
    fn at(&self, nt: usize, t: f64, period: f64) -> (Vec<f64>, Vec<f64>) {
        let pick = |a: f64, b: f64, i: usize| match (i, nt) {
            (0, 1) => a.hypot(b),
            (0, _) => a,
            (1, _) => b,
            _ => 0.0,
        };
        let (p, v) = match *self {
            Nominal::Line { speed, heading } => {
                let (s, c) = heading.sin_cos();
                ((c * speed * t, s * speed * t), (c * speed, s * speed))
            }
            Nominal::Circle { radius, .. } => {
                let w = self.speed(period) / radius;
                let (s, c) = (w * t).sin_cos();
                (
                    (radius * s, radius * (1.0 - c)),
                    (radius * w * c, radius * w * s),
                )
            }
        };
        if nt == 1 {
            let d = |x: f64, y: f64| x.hypot(y);
            return (vec![d(p.0, p.1)], vec![d(v.0, v.1)]);
        }
        (
            (0..nt).map(|i| pick(p.0, p.1, i)).collect(),
            (0..nt).map(|i| pick(v.0, v.1, i)).collect(),
        )
    }

    /// Checks the motion's numbers.
    fn check(&self, nt: usize) -> Result<(), StabilityError> {
        let ok = |v: f64| v.is_finite();
        match *self {
            Nominal::Line { speed, heading } if ok(speed) && ok(heading) => Ok(()),
            Nominal::Circle { radius, speed } if nt < 2 => Err(StabilityError::Nominal(format!(
                "a circle (radius {radius}, speed {speed}) needs two tracked states"
            ))),
            Nominal::Circle { radius, speed }
                if ok(radius) && ok(speed) && radius > 0.0 && speed > 0.0 =>
            {
                Ok(())
            }
            Nominal::Line { speed, heading } => Err(StabilityError::Nominal(format!(
                "a line at speed {speed} and heading {heading}: both must be finite"
            ))),
            Nominal::Circle { radius, speed } => Err(StabilityError::Nominal(format!(
                "a circle of radius {radius} at speed {speed}: both must be finite and positive"
            ))),
        }
    }
}

/// The construction arguments of the analysed controller.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// The model's parameters, in declaration order.
    pub params: Vec<f64>,
    /// The gains, in [`crate::lower::Program::gain_states`] order.
    pub gains: Vec<f64>,
    /// The sampling period.
    pub period: f64,
    /// The extrapolation (the design's default when `None`).
    pub extrapolation: Option<Extrapolation>,
    /// Integral action, for a design that has it (as the generated `set_integral`).
    pub integral: Option<crate::interpret::IntegralSettings>,
    /// Close the loop on the model's flow (RK4, the command held over the period) even for an
    /// Euler design, whose own model is otherwise its Euler map: how the design fares on the
    /// continuous plant it approximates.
    pub on_flow: bool,
}

/// The closed loop of a derived controller on its design model.
pub struct ClosedLoop {
    plain: Interpreter<f64>,
    dual: Interpreter<Dual>,
    model: InterpretedModel<f64>,
    model_dual: InterpretedModel<Dual>,
    nx: usize,
    nt: usize,
    tracked: Vec<usize>,
    euler: bool,
    /// An Euler design (analysed on its Euler map, or on the flow with `on_flow`).
    euler_design: bool,
    continuous: bool,
    accel: bool,
    /// The reference samples beyond `z_ref,n+1` the step reads (a predictive design's `λ₁`).
    ahead: usize,
    period: f64,
    labels: Vec<String>,
    levels: Vec<LevelLag>,
    /// The components of the closed-loop state that are angles: the plant states whose decided
    /// references are angles, and those references' history.
    angles: Vec<usize>,
}

impl fmt::Debug for ClosedLoop {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ClosedLoop")
            .field("labels", &self.labels)
            .field("euler", &self.euler)
            .finish()
    }
}

/// The references of one sample: `z_ref,n`, `z_ref,n+1` (or the rate), `z_ref,n+2 …`.
type Refs = (Vec<f64>, Vec<f64>, Vec<f64>);

/// What the closed-loop map needs to know of the design: the Euler map or the flow, the
/// period, the state's size, and how many reference accelerations the step reads.
#[derive(Clone, Copy)]
struct Shape {
    euler: bool,
    period: f64,
    nx: usize,
    accel: usize,
}

/// One level of the design and how many samples its rows lag the tracked states.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelLag {
    /// The level, 1-based (1: the tracked rows).
    pub level: usize,
    /// Its rows' states.
    pub rows: Vec<String>,
    /// What it decides (sacrificed references and inputs).
    pub decides: Vec<String>,
    /// Samples between a decision of this level and its effect on the tracked states: `level −
    /// 1` for the per-step design, 0 for the predictive one (each row aims at the sample it
    /// reaches).
    pub lag: usize,
}

/// One eigenvalue of the linearised loop and where it lives.
#[derive(Clone, Debug, PartialEq)]
pub struct Mode {
    /// The eigenvalue.
    pub eigenvalue: Complex<f64>,
    /// Its modulus.
    pub modulus: f64,
    /// How many times it occurs (a complex pair counts once).
    pub multiplicity: usize,
    /// The components of its eigenvector (states and memories) with at least a third of the
    /// largest weight, largest first, with their weights (largest 1).
    pub lives_in: Vec<(String, f64)>,
}

/// What [`ClosedLoop::report`] finds.
#[derive(Clone, Debug)]
pub struct StabilityReport {
    /// The model's name.
    pub model: String,
    /// The largest eigenvalue modulus: the loop is stable when it is below 1.
    pub spectral_radius: f64,
    /// Every mode, slowest first.
    pub modes: Vec<Mode>,
    /// The design's levels with their lags.
    pub levels: Vec<LevelLag>,
    /// The Jacobian of the closed-loop map (rows and columns as [`StabilityReport::labels`]).
    pub jacobian: DMatrix<f64>,
    /// The closed-loop state: the plant's states, then the controller's memory.
    pub labels: Vec<String>,
    /// The nominal closed-loop state (at sample 0 of the line).
    pub nominal_state: Vec<f64>,
    /// The nominal motion.
    pub nominal: Nominal,
    /// Its speed (a circle's, adjusted to whole laps).
    pub speed: f64,
    /// Samples per period of the nominal motion (1 for a line, a lap for a circle): the
    /// Jacobian is over that many samples, and the eigenvalues are given per sample.
    pub samples: usize,
    /// `"Euler map"` or `"flow (RK4, 20 substeps)"`.
    pub design_map: &'static str,
}

impl StabilityReport {
    /// `ρ < 1` (by more than [`MARGIN`]: a loop on the unit circle is not stable).
    pub fn stable(&self) -> bool {
        self.verdict() == Verdict::Stable
    }

    /// What ρ says of the loop.
    pub fn verdict(&self) -> Verdict {
        Verdict::of(self.spectral_radius)
    }

    /// The states and memories the slowest mode lives in, largest first, as `a, b, c`.
    pub fn slowest_in(&self) -> String {
        self.modes.first().map_or(String::new(), |m| {
            m.lives_in
                .iter()
                .map(|(l, _)| l.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        })
    }
}

/// A modulus with 6 decimals, or 9 within 1e-4 of the unit circle (where the verdict turns).
fn modulus(v: f64) -> String {
    if (v - 1.0).abs() < 1e-4 {
        format!("{v:.9}")
    } else {
        format!("{v:.6}")
    }
}

impl fmt::Display for StabilityReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let motion = match self.nominal {
            Nominal::Line { speed, heading } => {
                format!("a straight line at speed {speed} and heading {heading} rad")
            }
            Nominal::Circle { radius, .. } => format!(
                "a circle of radius {radius} at speed {:.6} ({} samples a lap; eigenvalues per sample, from the lap's Jacobian)",
                self.speed, self.samples
            ),
        };
        writeln!(
            f,
            "{}: closed loop on its design model ({}), linearised about {motion}",
            self.model, self.design_map
        )?;
        writeln!(
            f,
            "spectral radius ρ = {}: {}",
            modulus(self.spectral_radius),
            match self.verdict() {
                Verdict::Stable => "stable",
                Verdict::Marginal => "MARGINAL (ρ = 1: a small error neither decays nor grows)",
                Verdict::Unstable => "UNSTABLE (ρ > 1: a small error grows)",
            }
        )?;
        writeln!(f, "slowest modes:")?;
        for m in self.modes.iter().take(4) {
            let at = m
                .lives_in
                .iter()
                .map(|(l, w)| format!("{l} {w:.2}"))
                .collect::<Vec<_>>()
                .join(", ");
            let e = m.eigenvalue;
            let value = if e.im.abs() < 1e-9 * (1.0 + m.modulus) {
                format!("{:.6}", e.re)
            } else {
                format!("{:.6} ± {:.6}i", e.re, e.im.abs())
            };
            let times = if m.multiplicity > 1 {
                format!(" (×{})", m.multiplicity)
            } else {
                String::new()
            };
            writeln!(
                f,
                "  |λ| = {}  λ = {value}{times}  in: {at}",
                modulus(m.modulus)
            )?;
        }
        writeln!(f, "levels:")?;
        for l in &self.levels {
            writeln!(
                f,
                "  level {} (rows {}; decides {}): {} sample{} behind the tracked states",
                l.level,
                l.rows.join(", "),
                l.decides.join(", "),
                l.lag,
                if l.lag == 1 { "" } else { "s" }
            )?;
        }
        Ok(())
    }
}

/// The shortest sampling period analysed (s): below it the sampled design's steps lose every
/// digit to round-off.
pub const MIN_PERIOD: f64 = 1e-9;
/// The longest sampling period analysed (s).
pub const MAX_PERIOD: f64 = 1e6;
/// The most samples of one lap of a circle that the analysis steps through (its period map
/// composes that many steps, and Newton's method evaluates it many times).
pub const MAX_LAP: usize = 100_000;

impl ClosedLoop {
    /// The closed loop of `derived`'s controller with `settings`.
    ///
    /// # Errors
    /// No design, or settings the controller's `new` refuses (by name).
    pub fn new(derived: &Derived, settings: &Settings) -> Result<Self, StabilityError> {
        let c = derived
            .controller
            .as_ref()
            .ok_or_else(|| StabilityError::NoDesign {
                model: derived.model.name.to_string(),
            })?;
        let code = Code::new(&derived.model, &c.program);
        Self::with_code(derived, code, settings)
    }

    fn with_code(derived: &Derived, code: Arc<Code>, s: &Settings) -> Result<Self, StabilityError> {
        if !(s.period.is_finite() && (MIN_PERIOD..=MAX_PERIOD).contains(&s.period)) {
            return Err(StabilityError::Period { period: s.period });
        }
        fn build<S: Scalar>(
            code: &Arc<Code>,
            s: &Settings,
        ) -> Result<Interpreter<S>, StabilityError> {
            let mut i = Interpreter::with_code(
                Arc::clone(code),
                &s.params,
                &s.gains,
                s.period,
                s.extrapolation,
            )?;
            if let Some(integral) = &s.integral {
                i.set_integral(integral)?;
            }
            Ok(i)
        }
        let plain = build::<f64>(&code, s)?;
        let dual = build::<Dual>(&code, s)?;
        let m = &derived.model;
        let program = code.program();
        let mut labels: Vec<String> = m.states.iter().map(|s| s.to_string()).collect();
        labels.extend(plain.memory_labels());
        let plan = &derived.controller.as_ref().expect("a design").plan;
        let states: Vec<String> = m.states.iter().map(|s| s.to_string()).collect();
        let levels = plan
            .levels
            .iter()
            .enumerate()
            .map(|(i, l)| LevelLag {
                level: i + 1,
                rows: l
                    .blocks
                    .iter()
                    .flat_map(|b| b.rows.iter().map(|&r| states[r].clone()))
                    .collect(),
                decides: l
                    .blocks
                    .iter()
                    .flat_map(|b| {
                        b.unknowns.iter().map(|u| match *u {
                            Unknown::Input(j) => plan.design_model(m).inputs[j].to_string(),
                            Unknown::Sacrificed(i) => format!("{}_ez", m.states[i]),
                        })
                    })
                    .collect(),
                lag: if program.lead.is_some() { 0 } else { i },
            })
            .collect();
        let nx = m.states.len();
        let mut angles = Vec::new();
        for (i, slot) in program.memory.iter().enumerate() {
            if slot.angle {
                angles.extend([slot.state, nx + 2 * i, nx + 2 * i + 1]);
            }
        }
        let past = nx + 2 * program.memory.len();
        for (k, e) in program.fifo.iter().enumerate() {
            if e.angle {
                angles.push(past + k);
            }
        }
        angles.sort_unstable();
        angles.dedup();
        Ok(ClosedLoop {
            angles,
            model: InterpretedModel::new(m, &s.params)?,
            model_dual: InterpretedModel::new(m, &s.params)?,
            nx: m.states.len(),
            nt: code.tracked().len(),
            tracked: code.tracked().to_vec(),
            euler: program.discretization() == "euler" && !s.on_flow,
            euler_design: program.discretization() == "euler",
            continuous: program.continuous(),
            accel: program.reads_accelerations(),
            ahead: program.ahead(),
            period: s.period,
            labels,
            levels,
            plain,
            dual,
        })
    }

    /// The closed-loop state's dimension: the plant's states and the controller's memory.
    pub fn dim(&self) -> usize {
        self.nx + self.plain.memory_len()
    }

    /// What each component of the closed-loop state is.
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// The references at sample `n` of the line `nominal` (`z_ref,n`, and `z_ref,n+1` or the
    /// rate for a continuous-time design).
    fn references(&self, nominal: &Nominal, n: usize) -> Refs {
        let t = n as f64 * self.period;
        let (now, rate) = nominal.at(self.nt, t, self.period);
        let second = if self.continuous {
            rate
        } else {
            nominal.at(self.nt, t + self.period, self.period).0
        };
        // A predictive design reads the references further ahead.
        let ahead = (2..self.ahead + 2)
            .flat_map(|k| {
                nominal
                    .at(self.nt, t + k as f64 * self.period, self.period)
                    .0
            })
            .collect();
        (now, second, ahead)
    }

    /// The map over one period of the steady motion (`N` samples from sample 0).
    fn period_map(&mut self, z: &[f64], nominal: &Nominal) -> Result<Vec<f64>, StabilityError> {
        let mut z = z.to_vec();
        for n in 0..nominal.samples(self.period) {
            z = self.map(&z, nominal, n)?;
        }
        Ok(z)
    }

    /// The Jacobian of [`ClosedLoop::period_map`]: the product of the samples' Jacobians along
    /// the orbit from `z`, as `(M, ln s)` with the Jacobian `s M` (rescaled at every sample so
    /// that a long lap neither underflows nor overflows).
    fn scaled_period_jacobian(
        &mut self,
        z: &[f64],
        nominal: &Nominal,
    ) -> Result<(DMatrix<f64>, f64), StabilityError> {
        let d = self.dim();
        let mut m = DMatrix::identity(d, d);
        let mut log_scale = 0.0;
        let mut z = z.to_vec();
        let n = nominal.samples(self.period);
        for k in 0..n {
            let j = self.jacobian(&z, nominal, k)?;
            m = j * m;
            if n > 1 {
                let top = m.amax();
                if top > 0.0 && top.is_finite() {
                    m /= top;
                    log_scale += top.ln();
                }
            }
            if k + 1 < n {
                z = self.map(&z, nominal, k)?;
            }
        }
        Ok((m, log_scale))
    }

    /// The Jacobian of [`ClosedLoop::period_map`] (for Newton's method, where only its
    /// direction matters far from 1 and it is exact near 1).
    fn period_jacobian(
        &mut self,
        z: &[f64],
        nominal: &Nominal,
    ) -> Result<DMatrix<f64>, StabilityError> {
        let (m, log_scale) = self.scaled_period_jacobian(z, nominal)?;
        let s = log_scale.exp();
        if s.is_finite() && s > 0.0 {
            Ok(m * s)
        } else {
            Err(StabilityError::NotFinite(
                "the lap's Jacobian (it over- or underflows: linearise about a smaller circle)",
            ))
        }
    }

    /// One sample of the closed loop over `S`: the controller's step from `z = (x, memory)` at
    /// sample `n`, then the design model.
    fn map_in<S: Scalar>(
        interp: &mut Interpreter<S>,
        model: &InterpretedModel<S>,
        shape: Shape,
        z: &[S],
        refs: &Refs,
    ) -> Result<Vec<S>, StabilityError> {
        let Shape {
            euler,
            period,
            nx,
            accel,
        } = shape;
        debug_assert_eq!(z.len(), nx + interp.memory_len());
        let lift = |v: &[f64]| v.iter().map(|&x| S::from_f64(x)).collect::<Vec<S>>();
        let (x, m) = z.split_at(nx);
        interp.set_memory(m);
        let accel = vec![S::from_f64(0.0); accel];
        let mut u = vec![S::from_f64(0.0); model.input_names().len()];
        interp
            .step_ahead_into(
                x,
                &lift(&refs.0),
                &lift(&refs.1),
                &accel,
                &lift(&refs.2),
                &[],
                &mut u,
            )
            .map_err(StabilityError::Step)?;
        let mut next = plant_step(model, euler, period, x, &u);
        next.extend(interp.memory());
        Ok(next)
    }

    /// What [`ClosedLoop::map_in`] needs of the design.
    fn shape(&self) -> Shape {
        Shape {
            euler: self.euler,
            period: self.period,
            nx: self.nx,
            accel: if self.accel { self.nt } else { 0 },
        }
    }

    /// The closed-loop map at sample `n` of `nominal`.
    ///
    /// # Errors
    /// The controller's step error, as a message.
    pub fn map(
        &mut self,
        z: &[f64],
        nominal: &Nominal,
        n: usize,
    ) -> Result<Vec<f64>, StabilityError> {
        let refs = self.references(nominal, n);
        let shape = self.shape();
        Self::map_in(&mut self.plain, &self.model, shape, z, &refs)
    }

    /// The Jacobian of [`ClosedLoop::map`] at `z`, exactly (dual numbers, one column per
    /// component).
    ///
    /// # Errors
    /// As [`ClosedLoop::map`].
    pub fn jacobian(
        &mut self,
        z: &[f64],
        nominal: &Nominal,
        n: usize,
    ) -> Result<DMatrix<f64>, StabilityError> {
        let d = self.dim();
        let refs = self.references(nominal, n);
        let mut j = DMatrix::zeros(d, d);
        for c in 0..d {
            let seeded: Vec<Dual> = z
                .iter()
                .enumerate()
                .map(|(i, &v)| Dual::new(v, f64::from(u8::from(i == c))))
                .collect();
            let shape = self.shape();
            let out = Self::map_in(&mut self.dual, &self.model_dual, shape, &seeded, &refs)?;
            for (r, v) in out.iter().enumerate() {
                j[(r, c)] = v.eps;
            }
        }
        Ok(j)
    }

    /// The displacement of the nominal closed-loop state per sample (the tracked states move
    /// along the line; nothing else does).
    fn shift(&self, nominal: &Nominal) -> Vec<f64> {
        let mut s = vec![0.0; self.dim()];
        match nominal {
            Nominal::Line { .. } => {
                let (p, _) = nominal.at(self.nt, self.period, self.period);
                for (k, &i) in self.tracked.iter().enumerate() {
                    s[i] = p[k];
                }
            }
            // A lap: positions come back, angles gain a turn.
            Nominal::Circle { .. } => {
                for &i in &self.angles {
                    s[i] = std::f64::consts::TAU;
                }
            }
        }
        s
    }

    /// The steady motion along `nominal` at sample 0: `z*` with `map(z*) = z* + shift`, found by
    /// Newton's method (least-squares steps, so that an uncontrolled marginal mode does not stop
    /// it) from a simulation of the loop (40 samples, or two laps of a circle) started at rest on
    /// the line with its decided angles along it (an Euler design on its Euler map even when it
    /// is analysed on the flow).
    ///
    /// # Errors
    /// When the controller fails along the way or the iteration finds no steady motion (a
    /// design model that is not invariant along the line has none).
    pub fn steady(&mut self, nominal: &Nominal) -> Result<Vec<f64>, StabilityError> {
        // Started with the decided angles (a heading) along the line, else at 0: an unstable
        // loop's simulation diverges, and which start leaves it nearest a steady motion varies.
        let along = match *nominal {
            Nominal::Line { heading, .. } => heading,
            Nominal::Circle { .. } => 0.0,
        };
        match self.steady_from(nominal, along) {
            Err(_) if along != 0.0 => self.steady_from(nominal, 0.0),
            found => found,
        }
    }

    /// [`ClosedLoop::steady`] from the line's start at rest, the decided angles at `angle`.
    fn steady_from(&mut self, nominal: &Nominal, angle: f64) -> Result<Vec<f64>, StabilityError> {
        let shift = self.shift(nominal);
        // Start: the plant on the line at rest, the controller's memory filled by stepping it;
        // the sample closest to a steady motion (the smallest residual) starts Newton's method.
        let mut sim = self.plain.clone();
        sim.reset();
        let mut x = vec![0.0; self.nx];
        for &i in self.angles.iter().filter(|&&i| i < self.nx) {
            x[i] = angle;
        }
        let accel = vec![0.0; self.shape().accel];
        let mut z: Vec<f64> = Vec::new();
        let mut best = f64::INFINITY;
        nominal.check(self.nt)?;
        let lap = nominal.samples(self.period);
        if lap > MAX_LAP {
            return Err(StabilityError::LapTooLong { samples: lap });
        }
        let warmup = 40.max(2 * lap);
        // An Euler design warms up on its Euler map even when it is analysed on the flow: the
        // two steady motions differ by little, and the start from rest, far from steady, is what
        // the design is made for (on the flow it can blow up before it settles).
        for n in 0..warmup {
            let refs = self.references(nominal, n);
            let mut u = vec![0.0; self.model.input_names().len()];
            sim.step_ahead_into(&x, &refs.0, &refs.1, &accel, &refs.2, &[], &mut u)
                .map_err(StabilityError::Step)?;
            let x_next = plant_step(
                &self.model,
                self.euler || self.euler_design,
                self.period,
                &x,
                &u,
            );
            if x_next.iter().any(|v| !v.is_finite() || v.abs() > 1e6) {
                break;
            }
            if sim.memory_is_full() && (n + 1) % lap == 0 {
                let mut c = x_next.clone();
                c.extend(sim.memory());
                // Back to sample 0 of the motion.
                for (ci, si) in c.iter_mut().zip(&shift) {
                    *ci -= ((n + 1) / lap) as f64 * si;
                }
                let r = self.residual(&c, nominal).unwrap_or(f64::INFINITY);
                if r < best {
                    best = r;
                    z = c;
                }
            }
            x = x_next;
        }
        if z.is_empty() {
            z = x.clone();
            z.extend(sim.memory());
        }
        self.newton_from(z, nominal)
    }

    /// The largest component of `map(z) − z − shift`.
    fn residual(&mut self, z: &[f64], nominal: &Nominal) -> Result<f64, StabilityError> {
        let shift = self.shift(nominal);
        let f = self.period_map(z, nominal)?;
        Ok((0..z.len()).fold(0.0f64, |m, i| m.max((f[i] - z[i] - shift[i]).abs())))
    }

    /// Newton's method for the steady motion from `z`.
    fn newton_from(
        &mut self,
        mut z: Vec<f64>,
        nominal: &Nominal,
    ) -> Result<Vec<f64>, StabilityError> {
        let d = self.dim();
        let shift = self.shift(nominal);
        let scale = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        // Round-off grows with the samples of a lap.
        let tol = 1e-13 * nominal.samples(self.period) as f64;
        for _ in 0..50 {
            let f = self.period_map(&z, nominal)?;
            let g: Vec<f64> = (0..d).map(|i| f[i] - z[i] - shift[i]).collect();
            if scale(&g) <= tol * (1.0 + scale(&z)) {
                return Ok(z);
            }
            let j = self.period_jacobian(&z, nominal)? - DMatrix::identity(d, d);
            // nalgebra's SVD does not return on a matrix with NaN or ∞ in it.
            if j.iter().chain(&g).any(|v| !v.is_finite()) {
                return Err(StabilityError::NoSteadyMotion(
                    "the loop is not finite on the way to it",
                ));
            }
            let step = j
                .svd(true, true)
                .solve(&DVector::from_vec(g.clone()), 1e-12)
                .map_err(|_| StabilityError::NoSteadyMotion("Newton's step has no solution"))?;
            // Damped: the step is halved until the residual falls.
            let now = scale(&g);
            let mut t = 1.0;
            loop {
                let trial: Vec<f64> = z.iter().zip(step.iter()).map(|(z, s)| z - t * s).collect();
                match self.residual(&trial, nominal) {
                    Ok(r) if r < now || t < 1e-3 => {
                        z = trial;
                        break;
                    }
                    _ if t < 1e-3 => {
                        z = trial;
                        break;
                    }
                    _ => t *= 0.5,
                }
            }
        }
        Err(StabilityError::NoSteadyMotion(
            "the design model may not be invariant along it, or the speed may be out of reach",
        ))
    }

    /// The stability report about the steady motion along `nominal`.
    ///
    /// # Errors
    /// As [`ClosedLoop::steady`], and when the Jacobian is not finite.
    pub fn report(
        &mut self,
        model: &str,
        nominal: &Nominal,
    ) -> Result<StabilityReport, StabilityError> {
        let z = self.steady(nominal)?;
        let (j, log_scale) = self.scaled_period_jacobian(&z, nominal)?;
        if j.iter().any(|v| !v.is_finite()) {
            return Err(StabilityError::NotFinite(
                "the linearised loop at the steady motion",
            ));
        }
        let modes = modes(&j, log_scale, &self.labels, nominal.samples(self.period))?;
        Ok(StabilityReport {
            model: model.to_string(),
            spectral_radius: modes.first().map_or(0.0, |m| m.modulus),
            modes,
            levels: self.levels.clone(),
            jacobian: j,
            labels: self.labels.clone(),
            nominal_state: z,
            nominal: *nominal,
            speed: nominal.speed(self.period),
            samples: nominal.samples(self.period),
            design_map: if self.euler {
                "Euler map"
            } else {
                "flow, RK4 with 20 substeps"
            },
        })
    }

    /// Replaces the gains of the analysed controller.
    ///
    /// # Errors
    /// A gain the controller's `new` refuses.
    pub fn set_gains(&mut self, gains: &[f64]) -> Result<(), StabilityError> {
        self.plain.set_gains(gains)?;
        self.dual.set_gains(gains)?;
        Ok(())
    }

    /// The spectral radius over a grid of gains: `axes.0` (indices into the gains) all at
    /// `xs[i]` and `axes.1` all at `ys[j]` give `out[j][i]`, the others as set; `None` where
    /// the gains are refused or the loop has no steady motion. The steady motion along a line
    /// does not depend on the gains (the error is zero there), so it is found once and only
    /// checked (and polished by Newton's method where needed) per cell. The gains are restored
    /// afterwards.
    ///
    /// # Errors
    /// When there is no steady motion at the current gains.
    pub fn gain_map(
        &mut self,
        nominal: &Nominal,
        base: &[f64],
        axes: (&[usize], &[usize]),
        xs: &[f64],
        ys: &[f64],
    ) -> Result<Vec<Vec<Option<f64>>>, StabilityError> {
        self.set_gains(base)?;
        let z0 = self.steady(nominal)?;
        let mut out = Vec::with_capacity(ys.len());
        for &y in ys {
            let mut row = Vec::with_capacity(xs.len());
            for &x in xs {
                let mut g = base.to_vec();
                axes.0.iter().for_each(|&i| g[i] = x);
                axes.1.iter().for_each(|&i| g[i] = y);
                let cell = self.set_gains(&g).ok().and_then(|()| {
                    let z = self.newton_from(z0.clone(), nominal).ok()?;
                    let (j, ls) = self.scaled_period_jacobian(&z, nominal).ok()?;
                    per_sample(spectral_radius(&j).ok()?, ls, nominal.samples(self.period))
                });
                row.push(cell);
            }
            out.push(row);
        }
        self.set_gains(base)?;
        Ok(out)
    }

    /// The spectral radius alone (for gain maps).
    ///
    /// # Errors
    /// As [`ClosedLoop::report`].
    pub fn spectral_radius(&mut self, nominal: &Nominal) -> Result<f64, StabilityError> {
        let z = self.steady(nominal)?;
        let (j, ls) = self.scaled_period_jacobian(&z, nominal)?;
        per_sample(spectral_radius(&j)?, ls, nominal.samples(self.period))
            .ok_or(StabilityError::NotFinite("the spectral radius"))
    }
}

/// Why a closed loop cannot be analysed.
#[derive(Clone, Debug, PartialEq)]
pub enum StabilityError {
    /// The model declares no design: there is no closed loop.
    NoDesign {
        /// The model's name.
        model: String,
    },
    /// The period is outside [`MIN_PERIOD`, `MAX_PERIOD`].
    Period {
        /// The period given.
        period: f64,
    },
    /// The controller refuses the settings (parameters, gains, integral action).
    Setup(SetupError),
    /// The nominal motion is not one the analysis can follow (the reason).
    Nominal(String),
    /// One lap of the circle takes more samples than the analysis steps through.
    LapTooLong {
        /// The samples of one lap.
        samples: usize,
    },
    /// The controller's step fails on its design model.
    Step(StepError),
    /// No steady motion along the nominal one was found (the likely reason).
    NoSteadyMotion(&'static str),
    /// A value the analysis needs is not finite (which).
    NotFinite(&'static str),
    /// The eigenvalue iteration did not converge.
    NoConvergence,
}

impl From<SetupError> for StabilityError {
    fn from(e: SetupError) -> Self {
        StabilityError::Setup(e)
    }
}

impl fmt::Display for StabilityError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StabilityError::NoDesign { model } => write!(
                f,
                "model `{model}` declares no design: there is no closed loop to analyse"
            ),
            StabilityError::Period { period } => write!(
                f,
                "period {period:e} s: the analysis takes periods from {MIN_PERIOD:e} to {MAX_PERIOD:e} s"
            ),
            StabilityError::Setup(e) => e.fmt(f),
            StabilityError::Nominal(why) => f.write_str(why),
            StabilityError::LapTooLong { samples } => write!(
                f,
                "one lap of the circle takes {samples} samples, more than the {MAX_LAP} the analysis steps through: give a smaller radius, a higher speed or a longer period"
            ),
            StabilityError::Step(e) => write!(f, "the controller fails on its design model: {e}"),
            StabilityError::NoSteadyMotion(why) => write!(
                f,
                "no steady motion along the nominal motion (speed and heading as given) was found: {why}"
            ),
            StabilityError::NotFinite(what) => write!(f, "{what} is not finite"),
            StabilityError::NoConvergence => {
                write!(f, "the eigenvalue iteration did not converge")
            }
        }
    }
}

impl std::error::Error for StabilityError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            StabilityError::Setup(e) => Some(e),
            StabilityError::Step(e) => Some(e),
            _ => None,
        }
    }
}

/// A modulus `m · e^log_scale` over `n` samples, per sample: its `n`-th root.
fn per_sample(m: f64, log_scale: f64, n: usize) -> Option<f64> {
    let r = if n == 1 {
        m
    } else if m > 0.0 {
        ((m.ln() + log_scale) / n as f64).exp()
    } else {
        0.0
    };
    r.is_finite().then_some(r)
}

/// The largest eigenvalue modulus of `j`.
///
/// # Errors
/// When the matrix is not finite or the Schur iteration does not converge.
pub fn spectral_radius(j: &DMatrix<f64>) -> Result<f64, StabilityError> {
    Ok(eigenvalues(j)?.iter().fold(0.0f64, |m, e| m.max(e.norm())))
}

fn eigenvalues(j: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, StabilityError> {
    if j.nrows() == 0 {
        return Ok(Vec::new());
    }
    if j.iter().any(|v| !v.is_finite()) {
        return Err(StabilityError::NotFinite("the linearised loop"));
    }
    let schur =
        nalgebra::Schur::try_new(j.clone(), 1e-14, 10_000).ok_or(StabilityError::NoConvergence)?;
    Ok(schur.complex_eigenvalues().iter().copied().collect())
}

/// The modes of `j`, slowest first, each with the components its eigenvector lives in.
fn modes(
    j: &DMatrix<f64>,
    log_scale: f64,
    labels: &[String],
    lap: usize,
) -> Result<Vec<Mode>, StabilityError> {
    let mut raw = eigenvalues(j)?;
    // Over a lap, eigenvalues far below the largest are lost in its round-off: only those
    // within 1e-10 of it are kept.
    if lap > 1 {
        let top = raw.iter().fold(0.0f64, |m, e| m.max(e.norm()));
        raw.retain(|e| e.norm() >= 1e-10 * top);
    }
    // Per sample: the principal `lap`-th root of each eigenvalue of the lap's Jacobian.
    let root = |e: Complex<f64>| {
        if lap == 1 {
            e
        } else {
            let m = per_sample(e.norm(), log_scale, lap).unwrap_or(0.0);
            Complex::from_polar(m, e.arg() / lap as f64)
        }
    };
    let mut ev: Vec<(Complex<f64>, Complex<f64>)> = raw.into_iter().map(|e| (e, root(e))).collect();
    ev.sort_by(|a, b| b.0.norm().total_cmp(&a.0.norm()));
    let n = j.nrows();
    let jc: DMatrix<Complex<f64>> = j.map(|v| Complex::new(v, 0.0));
    let mut out: Vec<Mode> = Vec::new();
    for (raw, e) in ev {
        // Of a complex pair, the one with the positive imaginary part stands for both; a repeated
        // eigenvalue counts in the multiplicity of its first occurrence.
        let tol = 1e-8 * (1.0 + e.norm());
        let e_up = if e.im < 0.0 { e.conj() } else { e };
        if let Some(m) = out.iter_mut().find(|m| (m.eigenvalue - e_up).norm() < tol) {
            // Raw occurrences for now; halved for complex pairs below.
            m.multiplicity += 1;
            continue;
        }
        // Inverse iteration with a shift just off the eigenvalue (of the lap's Jacobian).
        let shift = raw + Complex::new(1e-10 * (1.0 + raw.norm()), 1e-10);
        let a = &jc - DMatrix::<Complex<f64>>::identity(n, n) * shift;
        let lu = a.lu();
        let mut v = DVector::<Complex<f64>>::from_element(n, Complex::new(1.0, 0.3));
        for _ in 0..3 {
            if let Some(w) = lu.solve(&v) {
                let norm = w.iter().fold(0.0f64, |m, c| m.max(c.norm()));
                if norm.is_finite() && norm > 0.0 {
                    v = w / Complex::new(norm, 0.0);
                }
            }
        }
        let weights: Vec<f64> = v.iter().map(|c| c.norm()).collect();
        let top = weights.iter().fold(0.0f64, |m, &w| m.max(w));
        let mut lives_in: Vec<(String, f64)> = weights
            .iter()
            .enumerate()
            .filter(|(_, &w)| top > 0.0 && w >= top / 3.0)
            .map(|(i, &w)| (labels[i].clone(), w / top))
            .collect();
        lives_in.sort_by(|a, b| b.1.total_cmp(&a.1));
        out.push(Mode {
            eigenvalue: e_up,
            modulus: e.norm(),
            multiplicity: 1,
            lives_in,
        });
    }
    for m in &mut out {
        if m.eigenvalue.im.abs() >= 1e-8 * (1.0 + m.modulus) {
            m.multiplicity = m.multiplicity.div_ceil(2);
        }
    }
    Ok(out)
}

/// The design model over one period from `x` under the held command `u`: the Euler map, or the
/// flow ([`rk4`] with [`FLOW_SUBSTEPS`]).
fn plant_step<S: Scalar>(
    model: &InterpretedModel<S>,
    euler: bool,
    period: f64,
    x: &[S],
    u: &[S],
) -> Vec<S> {
    if euler {
        let t = S::from_f64(period);
        let mut dx = vec![S::from_f64(0.0); x.len()];
        model.derivative(x, u, &mut dx);
        x.iter().zip(&dx).map(|(&x, &d)| x + t * d).collect()
    } else {
        rk4(model, x, u, period, FLOW_SUBSTEPS)
    }
}

/// The model's flow over `period` under the held command `u`, by RK4 with `substeps` steps.
fn rk4<S: Scalar>(
    model: &InterpretedModel<S>,
    x: &[S],
    u: &[S],
    period: f64,
    substeps: usize,
) -> Vec<S> {
    let n = x.len();
    let h = S::from_f64(period / substeps as f64);
    let half = S::from_f64(0.5) * h;
    let sixth = h / S::from_f64(6.0);
    let two = S::from_f64(2.0);
    let mut x = x.to_vec();
    let zero = S::from_f64(0.0);
    let (mut k1, mut k2, mut k3, mut k4) =
        (vec![zero; n], vec![zero; n], vec![zero; n], vec![zero; n]);
    let mut tmp = vec![zero; n];
    for _ in 0..substeps {
        model.derivative(&x, u, &mut k1);
        for i in 0..n {
            tmp[i] = x[i] + half * k1[i];
        }
        model.derivative(&tmp, u, &mut k2);
        for i in 0..n {
            tmp[i] = x[i] + half * k2[i];
        }
        model.derivative(&tmp, u, &mut k3);
        for i in 0..n {
            tmp[i] = x[i] + h * k3[i];
        }
        model.derivative(&tmp, u, &mut k4);
        for i in 0..n {
            x[i] += sixth * (k1[i] + two * k2[i] + two * k3[i] + k4[i]);
        }
    }
    x
}

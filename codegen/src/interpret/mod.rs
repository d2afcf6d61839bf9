//! An interpreter of the controller [`Program`]: the same statements the token and source
//! renderers emit, executed on a flat instruction tape compiled once from the program's arena.
//! It runs a derived controller without compiling it (plants read from files at run time, the
//! property tests over generated plants), with the runtime's own angle, inverse, extrapolation
//! and solve functions, so over `f64` it computes what the generated code computes, to the bit.
//!
//! The interpreter is generic over the [`Scalar`] it computes in: `f64`, `f32`, or
//! `Dual` (with the `stability` feature), whose derivative part carries the directional derivative of
//! the whole step (for the linearisation of a closed loop). Numeric and least-squares blocks are
//! solved on the value parts by the runtime's solvers and then differentiated by the
//! implicit-function theorem (one Newton step, or the normal equations, in dual arithmetic).
//!
//! After construction a step allocates nothing (over `f64` and `f32`) unless it fails (the
//! error message). [`InterpretedModel`] evaluates the declared dynamics `f(x) + g(x) u` from the
//! same tape, so a declared plant can be the true plant of a simulation.

use std::cell::RefCell;
use std::collections::HashMap;
use std::ops::Range;
use std::sync::Arc;

use crate::analysis::ScalarFunc;
use crate::expr::{Arena, Func, Node, NodeId};
use crate::lower::{Local, Program, StmtKind};
use crate::model::{ExtrapolationOrder, Model};
use crate::scalar::Scalar;
use labc_core::angle::Inverse;
use labc_core::portable::{self as rt, History};
use labc_core::solve::{least_squares_slices, levenberg_marquardt_best, SolveOptions};
use labc_core::{DesignError, Extrapolation, StepError};

mod code;
mod error;
mod model;
mod run;
pub use code::Code;
use code::*;
pub use error::SetupError;
pub use model::InterpretedModel;
use model::{dynamics, Residuals};

/// `s` as a `&'static str`, leaked once per distinct name: the harness's traits and
/// [`StepError`] name states, inputs and rows by `'static` strings, which a model read at run
/// time has to provide.
pub fn intern(s: &str) -> &'static str {
    use std::collections::HashSet;
    use std::sync::{Mutex, OnceLock};
    static NAMES: OnceLock<Mutex<HashSet<&'static str>>> = OnceLock::new();
    let mut names = NAMES
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(&n) = names.get(s) {
        return n;
    }
    let n: &'static str = Box::leak(s.to_owned().into_boxed_str());
    names.insert(n);
    n
}

/// A design's integral action (paper eq. (37)), as the generated `…IntegralGains`: the gains, the
/// anti-windup window and limit, and the back-calculation gain.
#[derive(Clone, Debug, PartialEq)]
pub struct IntegralSettings {
    /// The gains per tracked state (for order `q`, its `K_1 … K_q`, tracked state after tracked
    /// state).
    pub ki: Vec<f64>,
    /// The integrals are frozen while `|e| > window`.
    pub window: f64,
    /// The integrals are clamped to `±limit`.
    pub limit: f64,
    /// The back-calculation gain `β ∈ [0, 1]` (0: off).
    pub back_calculation: f64,
}

impl IntegralSettings {
    /// `ki` with no window or limit and full back-calculation (`β = 1`).
    pub fn new(ki: Vec<f64>) -> Self {
        IntegralSettings {
            ki,
            window: f64::INFINITY,
            limit: f64::INFINITY,
            back_calculation: 1.0,
        }
    }
}

/// A derived controller executed by interpretation, computing in `S`.
#[derive(Clone, Debug)]
pub struct Interpreter<S: Scalar = f64> {
    code: Arc<Code>,
    params: Vec<S>,
    gains: Vec<S>,
    period: S,
    extrapolation: Extrapolation,
    history: Vec<History<S>>,
    last_now: Vec<S>,
    last_next: Vec<S>,
    vals: Vec<S>,
    regs: Vec<S>,
    warm: Vec<f64>,
    warm_valid: bool,
    /// A predictive design's past decisions ([`Program::fifo`]) and whether they are set.
    fifo: Vec<S>,
    fifo_valid: bool,
    /// `K_I` per tracked state and order.
    integral_gains: Vec<S>,
    /// The anti-windup window and limit.
    window: f64,
    limit: f64,
    integrator: Vec<S>,
    prev_command: Vec<S>,
    /// The back-calculation gain β (0: off).
    back_calculation: f64,
    /// Bounds on the decided references, per memory slot.
    reference_bounds: (Vec<f64>, Vec<f64>),
    /// The state and command of the last successful step, and whether [`Interpreter::applied`]
    /// may still act on them.
    last_state: Vec<S>,
    last_command: Vec<S>,
    applied_pending: bool,
    command: Vec<S>,
    /// Whether the step under way, and the last successful one, took a range-limited inverse's
    /// least-squares best ([`labc_core::Controller::clamped`]).
    clamping: bool,
    clamped: bool,
    /// Whether a vanishing pivot fails the step whatever the design's `no_solution` (what the
    /// structure screening and the warnings before a run look for).
    strict_pivots: bool,
    /// Scratch of the block statements (values of `A`, `b`, `z` and the bounds, as `f64`).
    scratch: Scratch,
    /// Scratch of the dynamics (variables, registers).
    dyn_vals: Vec<S>,
    dyn_regs: Vec<S>,
}

#[derive(Clone, Debug, Default)]
struct Scratch {
    a: Vec<f64>,
    b: Vec<f64>,
    z: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Interpreter<f64> {
    /// A controller for `program` (derived from `model`) with the model's parameters (in
    /// declaration order), the gains (in [`Program::gain_states`] order), the period and the
    /// extrapolation order (the program's default when `None`), computing in `f64`.
    ///
    /// # Errors
    /// [`SetupError::Design`] for the gain, parameter or period that the generated `new` would
    /// reject, [`SetupError::Count`] for a slice whose length is wrong, and
    /// [`SetupError::BlockTooLarge`] for a block the runtime cannot solve.
    pub fn new(
        model: &Model,
        program: &Program,
        params: &[f64],
        gains: &[f64],
        period: f64,
        extrapolation: Option<Extrapolation>,
    ) -> Result<Self, SetupError> {
        Self::with_code(
            Code::new(model, program),
            params,
            gains,
            period,
            extrapolation,
        )
    }
}

impl<S: Scalar> Interpreter<S> {
    /// As [`Interpreter::new`], from compiled code, computing in `S`.
    ///
    /// # Errors
    /// As [`Interpreter::new`].
    pub fn with_code(
        code: Arc<Code>,
        params: &[f64],
        gains: &[f64],
        period: f64,
        extrapolation: Option<Extrapolation>,
    ) -> Result<Self, SetupError> {
        let program = &code.program;
        count("parameters", code.params.len(), params.len())?;
        count("gains", program.gain_states.len(), gains.len())?;
        check_gains(&code, gains)?;
        check_params(&code.params, params)?;
        labc_core::model::check_period(period)?;
        if let Some(n) = program.stmts.iter().find_map(|s| match &s.kind {
            StmtKind::Newton { unknowns, .. } | StmtKind::BoundBlock { unknowns, .. }
                if unknowns.len() > labc_core::constrain::MAX_BLOCK_UNKNOWNS =>
            {
                Some(unknowns.len())
            }
            _ => None,
        }) {
            return Err(SetupError::BlockTooLarge {
                unknowns: n,
                limit: labc_core::constrain::MAX_BLOCK_UNKNOWNS,
            });
        }
        let default = match program.extrapolation {
            ExtrapolationOrder::Zero => Extrapolation::Zero,
            ExtrapolationOrder::First => Extrapolation::First,
            ExtrapolationOrder::Second => Extrapolation::Second,
            ExtrapolationOrder::Quadratic => Extrapolation::Quadratic,
        };
        let nd = program.memory.len();
        let ni = program.integrators.len();
        let (nx, nu) = (code.states.len(), code.inputs.len());
        let zero = S::from_f64(0.0);
        let lift = |v: &[f64]| v.iter().map(|&x| S::from_f64(x)).collect::<Vec<S>>();
        let (rows, cols) = code.block;
        Ok(Interpreter {
            params: lift(params),
            gains: lift(gains),
            period: S::from_f64(period),
            extrapolation: extrapolation.unwrap_or(default),
            history: vec![History::new(); nd],
            last_now: vec![zero; nd],
            last_next: vec![zero; nd],
            vals: vec![zero; program.arena.var_count()],
            regs: vec![zero; code.tape.ins.len()],
            warm: vec![0.0; program.warm],
            warm_valid: false,
            fifo: vec![zero; program.fifo.len()],
            fifo_valid: false,
            integral_gains: vec![zero; ni],
            window: f64::INFINITY,
            limit: f64::INFINITY,
            integrator: vec![zero; ni],
            prev_command: vec![zero; nu],
            back_calculation: 0.0,
            reference_bounds: (vec![f64::NEG_INFINITY; nd], vec![f64::INFINITY; nd]),
            last_state: vec![zero; nx],
            last_command: vec![zero; nu],
            applied_pending: false,
            command: vec![zero; nu],
            clamping: false,
            clamped: false,
            strict_pivots: false,
            scratch: Scratch {
                a: vec![0.0; rows * cols],
                b: vec![0.0; rows],
                z: vec![0.0; cols],
                lo: vec![0.0; cols],
                hi: vec![0.0; cols],
            },
            dyn_vals: vec![zero; code.dynamics.vars],
            dyn_regs: vec![zero; code.dynamics.tape.ins.len()],
            code,
        })
    }

    /// Replaces the gains (in [`Program::gain_states`] order), as a new controller with them
    /// would have; the memory is kept.
    ///
    /// # Errors
    /// As [`Interpreter::new`] for the gains.
    pub fn set_gains(&mut self, gains: &[f64]) -> Result<(), SetupError> {
        count("gains", self.gains.len(), gains.len())?;
        check_gains(&self.code, gains)?;
        for (g, &k) in self.gains.iter_mut().zip(gains) {
            *g = S::from_f64(k);
        }
        Ok(())
    }

    /// The compiled code.
    pub fn code(&self) -> &Arc<Code> {
        &self.code
    }

    /// The sampling period.
    pub fn period(&self) -> f64 {
        self.period.re()
    }

    /// The decided references `z̄_ez,n` of the last successful step, in memory-slot order.
    pub fn sacrificed_reference(&self) -> &[S] {
        &self.last_now
    }

    /// The extrapolated `z̄_ez,n+1` of the last successful step.
    pub fn sacrificed_reference_next(&self) -> &[S] {
        &self.last_next
    }

    /// The number of values of the controller's dynamic memory ([`Interpreter::memory`]).
    pub fn memory_len(&self) -> usize {
        let p = &self.code.program;
        2 * p.memory.len()
            + p.fifo.len()
            + p.integrators.len()
            + if p.remembers_command() {
                self.prev_command.len()
            } else {
                0
            }
    }

    /// What each value of [`Interpreter::memory`] is, e.g. `theta_ez[n-1]`, `integral x`,
    /// `vc[n-1]`.
    pub fn memory_labels(&self) -> Vec<String> {
        let code = &self.code;
        let p = &code.program;
        let mut out = Vec::new();
        for m in &p.memory {
            let s = &code.states[m.state];
            out.push(format!("{s}_ez[n-1]"));
            out.push(format!("{s}_ez[n-2]"));
        }
        for e in &p.fifo {
            out.push(format!(
                "{}_ez,n+{} (decided)",
                code.states[e.state], e.ahead
            ));
        }
        let q = p.integral_order.max(1);
        for k in 0..p.integrators.len() {
            let t = code.tracked.get(k / q).map_or("?", |&i| code.states[i]);
            out.push(match q {
                1 => format!("integral {t}"),
                _ => format!("integral {t} (order {})", k % q + 1),
            });
        }
        if p.remembers_command() {
            out.extend(code.inputs.iter().map(|u| format!("{u}[n-1]")));
        }
        out
    }

    /// The controller's dynamic memory, the part of its state a step reads and writes: per
    /// decided reference its last two values `z̄_ez,n−1`, `z̄_ez,n−2` (the history), a predictive
    /// design's past decisions, the integrators, and the previous command where the rule uses it.
    pub fn memory(&self) -> Vec<S> {
        let mut out = Vec::with_capacity(self.memory_len());
        for h in &self.history {
            out.extend_from_slice(&h.values());
        }
        out.extend_from_slice(&self.fifo);
        out.extend_from_slice(&self.integrator);
        if self.code.program.remembers_command() {
            out.extend_from_slice(&self.prev_command);
        }
        out
    }

    /// Sets the dynamic memory ([`Interpreter::memory`]); the history then counts as full.
    ///
    /// # Panics
    /// When `m` does not have [`Interpreter::memory_len`] values.
    pub fn set_memory(&mut self, m: &[S]) {
        assert_eq!(m.len(), self.memory_len(), "memory has the wrong length");
        let mut it = m.iter().copied();
        let mut next = || it.next().expect("length checked");
        for h in &mut self.history {
            *h = History::full([next(), next()]);
        }
        for f in &mut self.fifo {
            *f = next();
        }
        self.fifo_valid = true;
        for u in &mut self.integrator {
            *u = next();
        }
        if self.code.program.remembers_command() {
            for u in &mut self.prev_command {
                *u = next();
            }
        }
    }

    /// Whether the history of every decided reference is full (two values).
    pub fn memory_is_full(&self) -> bool {
        self.history.iter().all(|h| h.known() == 2) && (self.fifo.is_empty() || self.fifo_valid)
    }

    /// Forgets the memory.
    pub fn reset(&mut self) {
        let zero = S::from_f64(0.0);
        self.history.iter_mut().for_each(History::clear);
        self.warm_valid = false;
        self.fifo_valid = false;
        self.integrator.iter_mut().for_each(|u| *u = zero);
        self.prev_command.iter_mut().for_each(|u| *u = zero);
        self.clamped = false;
    }

    /// Whether the last successful step moved a range-limited inverse's argument into its
    /// function's range (its least-squares best; [`labc_core::Controller::clamped`]).
    pub fn clamped(&self) -> bool {
        self.clamped
    }

    /// Sets the integral action (as the generated `set_integral`) and clears the integrators.
    ///
    /// # Errors
    /// [`SetupError::NoIntegralAction`] when the design has none, [`SetupError::Count`] for the
    /// wrong number of gains, and [`SetupError::Design`] when a `K_I` puts an error pole outside
    /// the unit circle, `window` or `limit` is not positive, or β is outside [0, 1].
    pub fn set_integral(&mut self, settings: &IntegralSettings) -> Result<(), SetupError> {
        let IntegralSettings {
            ki,
            window,
            limit,
            back_calculation,
        } = settings;
        let (window, limit) = (*window, *limit);
        if self.integrator.is_empty() {
            return Err(SetupError::NoIntegralAction);
        }
        count("integral gains", self.integrator.len(), ki.len())?;
        let program = &self.code.program;
        let q = program.integral_order;
        for (pos, k_i) in ki.chunks(q).enumerate() {
            let state = self.code.tracked[pos];
            let g = program.gain_states.iter().position(|&s| s == state);
            let k = g.map_or(0.0, |g| self.gains[g].re());
            labc_core::model::check_integral_orders(
                self.code.states[state],
                k,
                k_i,
                self.period.re(),
            )?;
        }
        labc_core::model::check_anti_windup("window", window)?;
        labc_core::model::check_anti_windup("limit", limit)?;
        labc_core::model::check_back_calculation(*back_calculation)?;
        self.integral_gains = ki.iter().map(|&k| S::from_f64(k)).collect();
        self.window = window;
        self.limit = limit;
        self.back_calculation = *back_calculation;
        self.applied_pending = false;
        self.integrator
            .iter_mut()
            .for_each(|u| *u = S::from_f64(0.0));
        Ok(())
    }

    /// Bounds on the decided references, in memory-slot order, as the generated
    /// `set_reference_bounds`.
    ///
    /// # Errors
    /// [`SetupError::Count`] for a wrong length, [`DesignError::InvalidReferenceBounds`] (as
    /// [`SetupError::Design`]) for NaN or `lower > upper`.
    pub fn set_reference_bounds(&mut self, lower: &[f64], upper: &[f64]) -> Result<(), SetupError> {
        let nd = self.code.program.memory.len();
        count("lower bounds", nd, lower.len())?;
        count("upper bounds", nd, upper.len())?;
        if let Some(i) =
            (0..nd).find(|&i| lower[i].is_nan() || upper[i].is_nan() || lower[i] > upper[i])
        {
            return Err(SetupError::Design(DesignError::InvalidReferenceBounds {
                state: self.code.decided_names[i],
                lower: lower[i],
                upper: upper[i],
            }));
        }
        self.reference_bounds = (lower.to_vec(), upper.to_vec());
        Ok(())
    }

    /// The command the actuators really applied, as the generated `applied`: the trapezoidal
    /// rule's next present input where it is the previous command, and back-calculation
    /// anti-windup, which moves each first-order integral by
    /// `β T g_z(x_n) (u_applied − u_n) / K_I`, toward zero and never past it.
    ///
    /// # Panics
    /// When `applied` does not have one value per input.
    pub fn applied(&mut self, applied: &[S]) {
        assert_eq!(
            applied.len(),
            self.last_command.len(),
            "applied command has the wrong length"
        );
        let code = Arc::clone(&self.code);
        let program = &code.program;
        if program.remembers_command() && applied.iter().all(|v| v.is_finite()) {
            self.prev_command.copy_from_slice(applied);
        }
        if !std::mem::take(&mut self.applied_pending) || self.back_calculation == 0.0 {
            return;
        }
        if !applied.iter().all(|v| v.is_finite()) {
            return;
        }
        let d = &code.dynamics;
        d.bind(&self.last_state, &self.params, &mut self.dyn_vals);
        d.tape.eval(&d.g, &self.dyn_vals, &mut self.dyn_regs);
        let q = program.integral_order;
        let nu = d.nu;
        for (pos, &t) in code.tracked.iter().enumerate() {
            let mut dz = S::from_f64(0.0);
            for (j, (&a, &c)) in applied.iter().zip(&self.last_command).enumerate() {
                dz += d.tape.root(&d.g, t * nu + j, &self.dyn_regs) * (a - c);
            }
            let dz = self.period * dz;
            let ki = self.integral_gains[pos * q];
            if ki.re() != 0.0 && dz.is_finite() {
                self.integrator[pos * q] = rt::back_calculate(
                    self.integrator[pos * q],
                    S::from_f64(self.back_calculation) * dz / ki,
                );
            }
        }
    }

    /// One step: the command from the measured state and the tracked references.
    ///
    /// # Errors
    /// A message for a non-finite input, a vanishing pivot, a value outside a function's range
    /// or a non-finite command (the cases where the generated step returns a `StepError`); the
    /// memory is then unchanged.
    ///
    /// # Panics
    /// When a slice's length does not match the model.
    pub fn step(&mut self, state: &[S], now: &[S], next: &[S]) -> Result<Vec<S>, StepError> {
        self.step_measured(state, now, next, &[])
    }

    /// [`Self::step`] with the inputs the plant measures (`None`, or missing, where it does not).
    ///
    /// # Errors
    /// As [`Self::step`], and for a non-finite measured input.
    pub fn step_measured(
        &mut self,
        state: &[S],
        now: &[S],
        next: &[S],
        measured: &[Option<S>],
    ) -> Result<Vec<S>, StepError> {
        self.step_with_accel(state, now, next, &[], measured)
    }

    /// [`Self::step_measured`] with the references' accelerations, which a continuous-time
    /// design with `reference_rates = analytic` reads (as the generated step's fourth argument).
    ///
    /// # Errors
    /// As [`Self::step_measured`], and for a non-finite acceleration.
    ///
    /// # Panics
    /// When the design reads accelerations and `accel` does not have one per tracked state.
    pub fn step_with_accel(
        &mut self,
        state: &[S],
        now: &[S],
        next: &[S],
        accel: &[S],
        measured: &[Option<S>],
    ) -> Result<Vec<S>, StepError> {
        let mut out = vec![S::from_f64(0.0); self.command.len()];
        self.step_into(state, now, next, accel, measured, &mut out)?;
        Ok(out)
    }

    /// The step into `command` (one value per input), allocating nothing unless it fails.
    ///
    /// # Errors
    /// As [`Self::step_with_accel`]; `command` is then unchanged.
    ///
    /// # Panics
    /// As [`Self::step_with_accel`], and when `command` does not have one value per input.
    pub fn step_into(
        &mut self,
        state: &[S],
        now: &[S],
        next: &[S],
        accel: &[S],
        measured: &[Option<S>],
        command: &mut [S],
    ) -> Result<(), StepError> {
        self.step_ahead_into(state, now, next, accel, &[], measured, command)
    }

    /// [`Self::step_into`] for a predictive design, with `ahead` = `z_ref,n+2 … z_ref,n+P`,
    /// sample after sample ([`Program::ahead`] samples of one value per tracked state; empty
    /// for the per-step design).
    ///
    /// # Errors
    /// As [`Self::step_into`], and for a non-finite reference ahead.
    ///
    /// # Panics
    /// As [`Self::step_into`], and when `ahead` has the wrong length.
    #[allow(clippy::too_many_arguments)]
    pub fn step_ahead_into(
        &mut self,
        state: &[S],
        now: &[S],
        next: &[S],
        accel: &[S],
        ahead: &[S],
        measured: &[Option<S>],
        command: &mut [S],
    ) -> Result<(), StepError> {
        assert_eq!(command.len(), self.command.len(), "one command per input");
        let code = Arc::clone(&self.code);
        self.run(&code, state, (now, next, accel, ahead), measured)?;
        command.copy_from_slice(&self.command);
        Ok(())
    }

    /// `ẋ = f(x) + g(x) u` of the declared model with this controller's parameters.
    ///
    /// # Panics
    /// When a slice's length does not match the model.
    pub fn derivative(&mut self, x: &[S], u: &[S], dx: &mut [S]) {
        let code = Arc::clone(&self.code);
        dynamics(
            &code.dynamics,
            &self.params,
            x,
            u,
            dx,
            &mut self.dyn_vals,
            &mut self.dyn_regs,
        );
    }

    /// The design matrix `A = g(x̃)` of the step's problem `A u = b` at `state` (row-major
    /// `NX × NU`): the input matrix with the decided sacrificed states at their last references,
    /// as the generated `design_matrix`.
    ///
    /// # Panics
    /// When a slice's length does not match the model.
    pub fn design_matrix(&mut self, state: &[S], a: &mut [S]) {
        let code = Arc::clone(&self.code);
        let d = &code.dynamics;
        assert!(
            state.len() == d.nx && a.len() == d.nx * d.nu,
            "state or design-matrix slice has the wrong length"
        );
        d.bind(state, &self.params, &mut self.dyn_vals);
        for (slot, &z) in code
            .program
            .design_matrix_slots()
            .iter()
            .zip(&self.last_now)
        {
            self.dyn_vals[d.state_vars[slot.state] as usize] = z;
        }
        d.eval_into(&d.g, &self.dyn_vals, &mut self.dyn_regs, a);
    }

    /// Makes a vanishing pivot fail the step (a singular-row error) even where the design takes
    /// the least-squares best: how the structure screening and the warnings before a run find
    /// the pivots that vanish where a plant starts.
    pub(crate) fn set_strict_pivots(&mut self, on: bool) {
        self.strict_pivots = on;
    }
}

/// `given` values where the design needs `expected`.
pub(crate) fn count(what: &'static str, expected: usize, given: usize) -> Result<(), SetupError> {
    if expected == given {
        Ok(())
    } else {
        Err(SetupError::Count {
            what,
            expected,
            given,
        })
    }
}

/// The generated `new`'s check of the parameters: finite (by name).
pub(crate) fn check_params(names: &[&'static str], params: &[f64]) -> Result<(), SetupError> {
    for (&name, &value) in names.iter().zip(params) {
        labc_core::model::check_parameter(name, value)?;
    }
    Ok(())
}

/// The generated `new`'s checks of the gains (by the states they belong to).
fn check_gains(code: &Code, gains: &[f64]) -> Result<(), SetupError> {
    let program = &code.program;
    for (&i, &k) in program.gain_states.iter().zip(gains) {
        if program.continuous() {
            labc_core::model::check_continuous_gain(code.states[i], k)?;
        } else {
            labc_core::model::check_gain(code.states[i], k)?;
        }
    }
    Ok(())
}

/// The runtime's fixed-size solve for a block of runtime size (up to 6 unknowns).
/// The numeric block's solve: the point reached and whether it is an exact solution; `None`
/// when a value at the start is not finite.
fn solve_dyn(z0: &[f64], f: Residuals<'_>) -> Option<([f64; 6], bool)> {
    fn fixed<const N: usize>(z0: &[f64], f: Residuals<'_>) -> Option<([f64; 6], bool)> {
        let start: [f64; N] = z0.try_into().ok()?;
        let g = |z: &[f64; N]| {
            let mut r = [0.0; N];
            let mut j = [[0.0; N]; N];
            f(z, &mut r, j.as_flattened_mut());
            (r, j)
        };
        let s = levenberg_marquardt_best(start, g, SolveOptions::DEFAULT).ok()?;
        let mut out = [0.0; 6];
        out[..N].copy_from_slice(&s.z);
        Some((out, s.converged))
    }
    // Sizes above 6 are refused at construction.
    match z0.len() {
        1 => fixed::<1>(z0, f),
        2 => fixed::<2>(z0, f),
        3 => fixed::<3>(z0, f),
        4 => fixed::<4>(z0, f),
        5 => fixed::<5>(z0, f),
        6 => fixed::<6>(z0, f),
        _ => None,
    }
}

fn inverse(f: ScalarFunc) -> Inverse {
    match f {
        ScalarFunc::Tan => Inverse::Tan,
        ScalarFunc::Atan => Inverse::Atan,
        ScalarFunc::Sin => Inverse::Sin,
        ScalarFunc::Asin => Inverse::Asin,
        ScalarFunc::Exp => Inverse::Exp,
        ScalarFunc::Ln => Inverse::Ln,
        ScalarFunc::Sinh => Inverse::Sinh,
        ScalarFunc::Tanh => Inverse::Tanh,
        ScalarFunc::OddPower(n) => Inverse::OddPower(n),
    }
}

//! An interpreter of the controller [`Program`]: the same statements the token and source
//! renderers emit, executed directly on the program's arena. It runs a derived controller
//! without compiling it (property tests over generated plants use it; plants read at run time
//! will too), with the runtime's own angle, inverse and extrapolation functions, so it computes
//! what the generated code computes.

use crate::analysis::ScalarFunc;
use crate::lower::{Program, StmtKind};
use crate::model::{ExtrapolationOrder, Model};
use labc_core::angle::{chord_angle, chord_speed, invert, polar_angle, rotation_offset, Inverse};
use labc_core::solve::{least_squares_slices, levenberg_marquardt, SolveOptions};
use labc_core::{Extrapolation, History};

/// A derived controller executed by interpretation.
#[derive(Clone, Debug)]
pub struct Interpreter<'a> {
    model: &'a Model,
    program: &'a Program,
    params: Vec<f64>,
    gains: Vec<f64>,
    period: f64,
    extrapolation: Extrapolation,
    history: Vec<History>,
    last_now: Vec<f64>,
    last_next: Vec<f64>,
    values: Vec<f64>,
    aliases: Vec<Vec<crate::expr::VarId>>,
    warm: Vec<f64>,
    warm_valid: bool,
    integral: (Vec<f64>, f64, f64),
    integrator: Vec<f64>,
    prev_command: Vec<f64>,
    /// The back-calculation gain β (0: off).
    back_calculation: f64,
    /// Bounds on the decided references, per memory slot.
    reference_bounds: (Vec<f64>, Vec<f64>),
    /// The state and command of the last successful step, and whether [`Interpreter::applied`]
    /// may still act on them.
    last_state: Vec<f64>,
    last_command: Vec<f64>,
    applied_pending: bool,
}

impl<'a> Interpreter<'a> {
    /// A controller for `program` (derived from `model`) with the model's parameters (in
    /// declaration order), the gains (in [`Program::gain_states`] order), the period and the
    /// extrapolation order (the model's default when `None`).
    ///
    /// # Errors
    /// A message naming the gain, parameter or period that the generated `new` would reject, or
    /// the slice whose length is wrong.
    pub fn new(
        model: &'a Model,
        program: &'a Program,
        params: &[f64],
        gains: &[f64],
        period: f64,
        extrapolation: Option<Extrapolation>,
    ) -> Result<Self, String> {
        if params.len() != model.params.len() || gains.len() != program.gain_states.len() {
            return Err(format!(
                "{} parameters and {} gains expected, {} and {} given",
                model.params.len(),
                program.gain_states.len(),
                params.len(),
                gains.len()
            ));
        }
        for (&i, &k) in program.gain_states.iter().zip(gains) {
            // The generated `new`'s checks (the names are only for the message here).
            let checked = if program.continuous() {
                labc_core::model::check_continuous_gain("", k)
            } else {
                labc_core::model::check_gain("", k)
            };
            if checked.is_err() {
                return Err(format!(
                    "gain of `{}` is {k}; LABC gains must lie in [0, 1) (discrete time) or be positive (continuous time)",
                    model.states[i]
                ));
            }
        }
        if let Some((p, v)) = model
            .params
            .iter()
            .zip(params)
            .find(|(_, v)| !v.is_finite())
        {
            return Err(format!(
                "model parameter `{p}` is {v}; parameters must be finite"
            ));
        }
        if !(period.is_finite() && period > 0.0) {
            return Err(format!(
                "sampling period {period} must be finite and positive"
            ));
        }
        let default = match program.extrapolation {
            ExtrapolationOrder::Zero => Extrapolation::Zero,
            ExtrapolationOrder::First => Extrapolation::First,
            ExtrapolationOrder::Second => Extrapolation::Second,
            ExtrapolationOrder::Quadratic => Extrapolation::Quadratic,
        };
        let nd = program.memory.len();
        Ok(Interpreter {
            model,
            program,
            params: params.to_vec(),
            gains: gains.to_vec(),
            period,
            extrapolation: extrapolation.unwrap_or(default),
            history: vec![History::new(); nd],
            last_now: vec![0.0; nd],
            last_next: vec![0.0; nd],
            values: vec![0.0; program.arena.var_count()],
            aliases: program.aliases(),
            warm: vec![0.0; program.warm],
            warm_valid: false,
            integral: (
                vec![0.0; program.integrators.len()],
                f64::INFINITY,
                f64::INFINITY,
            ),
            integrator: vec![0.0; program.integrators.len()],
            prev_command: vec![0.0; model.inputs.len()],
            back_calculation: 0.0,
            reference_bounds: (vec![f64::NEG_INFINITY; nd], vec![f64::INFINITY; nd]),
            last_state: vec![0.0; model.states.len()],
            last_command: vec![0.0; model.inputs.len()],
            applied_pending: false,
        })
    }

    /// The decided references `z̄_ez,n` of the last successful step, in memory-slot order.
    pub fn sacrificed_reference(&self) -> &[f64] {
        &self.last_now
    }

    /// The extrapolated `z̄_ez,n+1` of the last successful step.
    pub fn sacrificed_reference_next(&self) -> &[f64] {
        &self.last_next
    }

    /// Forgets the memory.
    pub fn reset(&mut self) {
        self.history.iter_mut().for_each(History::clear);
        self.warm_valid = false;
        self.integrator.iter_mut().for_each(|u| *u = 0.0);
        self.prev_command.iter_mut().for_each(|u| *u = 0.0);
    }

    /// Sets the integral action: the gains per tracked state (for order `q`, its `K_1 … K_q`,
    /// tracked state after tracked state), the window and the limit of the anti-windup (as the
    /// generated `set_integral`), and clears the integrators.
    ///
    /// # Errors
    /// A message when the design has no integral action, a `K_I` puts an error pole outside the
    /// unit circle, or `window` or `limit` is not positive.
    pub fn set_integral(&mut self, ki: &[f64], window: f64, limit: f64) -> Result<(), String> {
        let design = self
            .model
            .design
            .as_ref()
            .expect("a program implies a design");
        if ki.len() != self.integrator.len() || self.integrator.is_empty() {
            return Err(format!(
                "{} integral gains given; the design has {}",
                ki.len(),
                self.integrator.len()
            ));
        }
        let q = self.program.integral_order;
        for (pos, k_i) in ki.chunks(q).enumerate() {
            let state = design.tracked[pos];
            let g = self.program.gain_states.iter().position(|&s| s == state);
            let k = g.map_or(0.0, |g| self.gains[g]);
            if labc_core::model::check_integral_orders("", k, k_i, self.period).is_err() {
                return Err(format!(
                    "integral gains {k_i:?} of `{}` put an error pole outside the unit circle",
                    self.model.states[state]
                ));
            }
        }
        if !(window > 0.0 && limit > 0.0) {
            return Err("anti-windup window and limit must be positive".into());
        }
        self.integral = (ki.to_vec(), window, limit);
        self.back_calculation = 1.0;
        self.applied_pending = false;
        self.integrator.iter_mut().for_each(|u| *u = 0.0);
        Ok(())
    }

    /// Bounds on the decided references, in memory-slot order, as the generated
    /// `set_reference_bounds`.
    ///
    /// # Errors
    /// A message for a wrong length, NaN or `lower > upper`.
    pub fn set_reference_bounds(&mut self, lower: &[f64], upper: &[f64]) -> Result<(), String> {
        let nd = self.program.memory.len();
        if lower.len() != nd || upper.len() != nd {
            return Err(format!("{nd} bounds expected"));
        }
        if let Some(i) =
            (0..nd).find(|&i| lower[i].is_nan() || upper[i].is_nan() || lower[i] > upper[i])
        {
            return Err(format!(
                "bounds [{}, {}] are not an interval",
                lower[i], upper[i]
            ));
        }
        self.reference_bounds = (lower.to_vec(), upper.to_vec());
        Ok(())
    }

    /// Sets the back-calculation gain `β ∈ [0, 1]` (0: off; [`Interpreter::set_integral`] sets
    /// 1), as the generated gains' `back_calculation`.
    ///
    /// # Errors
    /// A message for a value outside [0, 1].
    pub fn set_back_calculation(&mut self, beta: f64) -> Result<(), String> {
        labc_core::model::check_back_calculation(beta).map_err(|e| e.to_string())?;
        self.back_calculation = beta;
        Ok(())
    }

    /// The command the actuators really applied, as the generated `applied`: the trapezoidal
    /// rule's next present input where it is the previous command, and back-calculation
    /// anti-windup, which moves each first-order integral by
    /// `β T g_z(x_n) (u_applied − u_n) / K_I`, toward zero and never past it.
    ///
    /// # Panics
    /// When `applied` does not have one value per input.
    pub fn applied(&mut self, applied: &[f64]) {
        assert_eq!(
            applied.len(),
            self.last_command.len(),
            "applied command has the wrong length"
        );
        // The rule's present input u_n, where it is the previous command.
        if self.program.remembers_command() && applied.iter().all(|v| v.is_finite()) {
            self.prev_command.copy_from_slice(applied);
        }
        if !std::mem::take(&mut self.applied_pending) || self.back_calculation == 0.0 {
            return;
        }
        if !applied.iter().all(|v| v.is_finite()) {
            return;
        }
        let m = self.model;
        let mut vals = vec![0.0; m.arena.var_count()];
        for (v, &x) in m.state_vars.iter().zip(&self.last_state) {
            vals[v.0 as usize] = x;
        }
        for (v, &x) in m.param_vars.iter().zip(&self.params) {
            vals[v.0 as usize] = x;
        }
        let design = m.design.as_ref().expect("a program implies a design");
        let q = self.program.integral_order;
        for (pos, &t) in design.tracked.iter().enumerate() {
            let mut dz = 0.0;
            for (j, (&a, &c)) in applied.iter().zip(&self.last_command).enumerate() {
                dz += m.arena.eval(m.g[t][j], &vals) * (a - c);
            }
            let dz = self.period * dz;
            let ki = self.integral.0[pos * q];
            if ki != 0.0 && dz.is_finite() {
                self.integrator[pos * q] = labc_core::model::back_calculate(
                    self.integrator[pos * q],
                    self.back_calculation * dz / ki,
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
    pub fn step(&mut self, state: &[f64], now: &[f64], next: &[f64]) -> Result<Vec<f64>, String> {
        self.step_measured(state, now, next, &[])
    }

    /// [`Self::step`] with the inputs the plant measures (`None`, or missing, where it does not).
    ///
    /// # Errors
    /// As [`Self::step`], and for a non-finite measured input.
    pub fn step_measured(
        &mut self,
        state: &[f64],
        now: &[f64],
        next: &[f64],
        measured: &[Option<f64>],
    ) -> Result<Vec<f64>, String> {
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
        state: &[f64],
        now: &[f64],
        next: &[f64],
        accel: &[f64],
        measured: &[Option<f64>],
    ) -> Result<Vec<f64>, String> {
        let aliases = std::mem::take(&mut self.aliases);
        let out = self.run(&aliases, state, now, next, accel, measured);
        self.aliases = aliases;
        out
    }

    fn run(
        &mut self,
        aliases: &[Vec<crate::expr::VarId>],
        state: &[f64],
        now: &[f64],
        next: &[f64],
        accel: &[f64],
        measured_inputs: &[Option<f64>],
    ) -> Result<Vec<f64>, String> {
        let p = self.program;
        let m = self.model;
        let mut command = Vec::new();
        let set = |values: &mut Vec<f64>, l: crate::lower::Local, v: f64| {
            for var in &aliases[l.0 as usize] {
                values[var.0 as usize] = v;
            }
        };
        for s in &p.stmts {
            match &s.kind {
                StmtKind::ReadState(ls) => {
                    assert_eq!(state.len(), ls.len(), "state slice has the wrong length");
                    for ((&l, &v), name) in ls.iter().zip(state).zip(&m.states) {
                        if !v.is_finite() {
                            return Err(format!("state `{name}` is {v}"));
                        }
                        set(&mut self.values, l, v);
                    }
                }
                StmtKind::ReadReferences {
                    now: ln,
                    next: lx,
                    accel: la,
                    ..
                } => {
                    assert_eq!(now.len(), ln.len(), "reference slice has the wrong length");
                    assert_eq!(next.len(), lx.len(), "reference slice has the wrong length");
                    assert_eq!(
                        accel.len(),
                        la.len(),
                        "this design reads {} reference accelerations (step_with_accel)",
                        la.len()
                    );
                    for (ls, vs) in [(la, accel)] {
                        for (&l, &v) in ls.iter().zip(vs) {
                            if !v.is_finite() {
                                return Err(format!("a reference acceleration is {v}"));
                            }
                            set(&mut self.values, l, v);
                        }
                    }
                    for (ls, vs) in [(ln, now), (lx, next)] {
                        for (&l, &v) in ls.iter().zip(vs) {
                            if !v.is_finite() {
                                return Err(format!("a reference is {v}"));
                            }
                            set(&mut self.values, l, v);
                        }
                    }
                }
                StmtKind::Period(l) => set(&mut self.values, *l, self.period),
                StmtKind::Param { local, param } => {
                    set(&mut self.values, *local, self.params[*param])
                }
                StmtKind::PresentInputs { locals, measured } => {
                    for (j, &l) in locals.iter().enumerate() {
                        let v = match measured_inputs.get(j).copied().flatten() {
                            Some(v) if *measured => {
                                if !v.is_finite() {
                                    return Err(format!("measured input `{}` is {v}", m.inputs[j]));
                                }
                                v
                            }
                            _ => self.prev_command[j],
                        };
                        set(&mut self.values, l, v);
                    }
                }
                StmtKind::ReferenceRate { local, now, slot } => {
                    let z = self.value(*now);
                    let angle = p.memory[*slot].angle;
                    let r = labc_core::model::backward_rate(
                        z,
                        self.history[*slot].last(),
                        self.period,
                        angle,
                    );
                    set(&mut self.values, *local, r);
                }
                StmtKind::PreviousReference {
                    local,
                    measured,
                    slot,
                    angle,
                } => {
                    let m = self.value(*measured);
                    let v = match self.history[*slot].last() {
                        Some(v) if *angle => labc_core::angle::unwrap_near(v, m),
                        Some(v) => v,
                        None => m,
                    };
                    set(&mut self.values, *local, v);
                }
                StmtKind::BoundBlock {
                    unknowns,
                    slots,
                    matrix,
                    rhs,
                } => {
                    let a: Vec<f64> = self.eval_all(p, matrix.iter().flatten());
                    let b: Vec<f64> = self.eval_all(p, rhs);
                    let mut z: Vec<f64> = unknowns.iter().map(|&u| self.value(u)).collect();
                    let side = |bounds: &[f64], inf: f64| -> Vec<f64> {
                        slots.iter().map(|s| s.map_or(inf, |s| bounds[s])).collect()
                    };
                    let lower = side(&self.reference_bounds.0, f64::NEG_INFINITY);
                    let upper = side(&self.reference_bounds.1, f64::INFINITY);
                    if !labc_core::constrain::bounded_block_slices(&a, &b, &mut z, &lower, &upper) {
                        return Err(format!(
                            "a bounded block of {} unknowns (at most {})",
                            z.len(),
                            labc_core::constrain::MAX_BLOCK_UNKNOWNS
                        ));
                    }
                    for (&u, v) in unknowns.iter().zip(z) {
                        set(&mut self.values, u, v);
                    }
                }
                StmtKind::Bound { local, slot } => {
                    // As the generated code: two comparisons (the value itself when within).
                    let (v, lo, hi) = (
                        self.value(*local),
                        self.reference_bounds.0[*slot],
                        self.reference_bounds.1[*slot],
                    );
                    let v = if v < lo {
                        lo
                    } else if v > hi {
                        hi
                    } else {
                        v
                    };
                    set(&mut self.values, *local, v);
                }
                StmtKind::IntegralGain { local, pos, order } => {
                    let q = p.integral_order;
                    set(
                        &mut self.values,
                        *local,
                        self.integral.0[pos * q + order - 1],
                    )
                }
                StmtKind::Integrate {
                    local,
                    error,
                    slot,
                    lower,
                } => {
                    let e = p.arena.eval(*error, &self.values);
                    let (_, window, limit) = self.integral;
                    let u = match lower {
                        None => labc_core::model::integrate(
                            self.integrator[*slot],
                            e,
                            self.period,
                            window,
                            limit,
                        ),
                        Some(lower) => labc_core::model::integrate_higher(
                            self.integrator[*slot],
                            self.integrator[*lower],
                            e,
                            self.period,
                            window,
                            limit,
                        ),
                    };
                    set(&mut self.values, *local, u);
                }
                StmtKind::Gain { local, state } => {
                    let k = p
                        .gain_states
                        .iter()
                        .position(|g| g == state)
                        .map(|i| self.gains[i])
                        .expect("a gain of the program");
                    set(&mut self.values, *local, k);
                }
                StmtKind::Let { local, expr } => {
                    let v = p.arena.eval(*expr, &self.values);
                    set(&mut self.values, *local, v);
                }
                StmtKind::Guard { pivot, row } => {
                    let v = p.arena.eval(*pivot, &self.values);
                    // NaN fails the test too.
                    if v.abs().partial_cmp(&labc_core::__private_v0::PIVOT_EPS)
                        != Some(std::cmp::Ordering::Greater)
                    {
                        return Err(format!("row `der({})` is singular", m.states[*row]));
                    }
                }
                StmtKind::PolarAngle {
                    local,
                    p1,
                    p2,
                    measured,
                    slot,
                    chord,
                } => {
                    let get = |l: &crate::lower::Local| self.value(*l);
                    let angle = if *chord { chord_angle } else { polar_angle };
                    let q = angle(get(p1), get(p2), get(measured), self.history[*slot].last());
                    set(&mut self.values, *local, q);
                }
                StmtKind::ChordSpeed {
                    local,
                    p1,
                    p2,
                    measured,
                    half_turn,
                    row,
                } => {
                    let get = |l: &crate::lower::Local| self.value(*l);
                    let v = chord_speed(get(p1), get(p2), get(measured), get(half_turn))
                        .ok_or_else(|| {
                            format!("row `der({})` has no exact solution", m.states[*row])
                        })?;
                    set(&mut self.values, *local, v);
                }
                StmtKind::RotationOffset {
                    angle,
                    magnitude,
                    p1,
                    p2,
                    lateral,
                    measured,
                    slot,
                } => {
                    let get = |l: &crate::lower::Local| self.value(*l);
                    let (q, s) = rotation_offset(
                        get(p1),
                        get(p2),
                        get(lateral),
                        get(measured),
                        self.history[*slot].last(),
                    );
                    set(&mut self.values, *angle, q);
                    set(&mut self.values, *magnitude, s);
                }
                StmtKind::Invert {
                    local,
                    func,
                    arg,
                    measured,
                    row,
                } => {
                    let y = self.value(*arg);
                    let at = measured.map(|l| self.value(l));
                    let v = invert(inverse(*func), y, at).ok_or_else(|| {
                        format!("row `der({})` has no exact solution", m.states[*row])
                    })?;
                    set(&mut self.values, *local, v);
                }
                StmtKind::Newton {
                    unknowns,
                    residuals,
                    jacobian,
                    start,
                    offset,
                    row,
                } => {
                    let z0: Vec<f64> = start
                        .iter()
                        .enumerate()
                        .map(|(k, s)| match s {
                            Some(l) => self.value(*l),
                            None if self.warm_valid => self.warm[offset + k],
                            None => 0.0,
                        })
                        .collect();
                    let base = self.values.clone();
                    let eval = |z: &[f64]| {
                        let mut vals = base.clone();
                        for (&u, &v) in unknowns.iter().zip(z) {
                            for var in &aliases[u.0 as usize] {
                                vals[var.0 as usize] = v;
                            }
                        }
                        let r: Vec<f64> =
                            residuals.iter().map(|&e| p.arena.eval(e, &vals)).collect();
                        let j: Vec<Vec<f64>> = jacobian
                            .iter()
                            .map(|row| row.iter().map(|&e| p.arena.eval(e, &vals)).collect())
                            .collect();
                        (r, j)
                    };
                    let solved = solve_dyn(&z0, &eval)?.ok_or_else(|| {
                        format!(
                            "the numeric solve of the block of row `der({})` did not converge",
                            m.states[*row]
                        )
                    })?;
                    for (&u, v) in unknowns.iter().zip(solved) {
                        set(&mut self.values, u, v);
                    }
                }
                StmtKind::LeastSquares {
                    unknowns,
                    matrix,
                    rhs,
                    row,
                } => {
                    let a: Vec<f64> = self.eval_all(p, matrix.iter().flatten());
                    let b: Vec<f64> = self.eval_all(p, rhs);
                    let mut out = vec![0.0; unknowns.len()];
                    if !least_squares_slices(&a, b.len(), out.len(), &b, &mut out) {
                        return Err(format!("row `der({})` is singular", m.states[*row]));
                    }
                    for (&u, v) in unknowns.iter().zip(out) {
                        set(&mut self.values, u, v);
                    }
                }
                StmtKind::Extrapolate { local, now, slot } => {
                    let z = self.value(*now);
                    let angle = p.memory[*slot].angle;
                    let v = self.history[*slot].extrapolate(z, self.extrapolation, angle);
                    set(&mut self.values, *local, v);
                }
                StmtKind::Command(us) => {
                    command = us.iter().map(|&l| self.value(l)).collect();
                    if let Some(j) = command.iter().position(|v| !v.is_finite()) {
                        return Err(format!("the command for `{}` is not finite", m.inputs[j]));
                    }
                }
                StmtKind::Remember => {
                    for (i, slot) in p.memory.iter().enumerate() {
                        let (now, next) = (self.value(slot.now), self.value(slot.next));
                        self.history[i].push(now);
                        self.last_now[i] = now;
                        self.last_next[i] = next;
                    }
                    for (pos, &u) in p.integrators.iter().enumerate() {
                        self.integrator[pos] = self.value(u);
                    }
                    if !p.integrators.is_empty() {
                        self.last_state.copy_from_slice(state);
                        self.last_command.clone_from(&command);
                        self.applied_pending = true;
                    }
                    if p.remembers_command() {
                        self.prev_command.clone_from(&command);
                    }
                    let warm = p.warm_slots();
                    for &(i, u) in &warm {
                        self.warm[i] = self.value(u);
                    }
                    self.warm_valid |= !warm.is_empty();
                }
            }
        }
        Ok(command)
    }

    /// The values of expressions of the program, with the locals as they stand.
    fn eval_all<'e>(
        &self,
        p: &Program,
        exprs: impl IntoIterator<Item = &'e crate::expr::NodeId>,
    ) -> Vec<f64> {
        exprs
            .into_iter()
            .map(|&e| p.arena.eval(e, &self.values))
            .collect()
    }

    fn value(&self, l: crate::lower::Local) -> f64 {
        self.values[self.program.locals[l.0 as usize].var.0 as usize]
    }
}

/// Residuals and Jacobian of a numeric block at a point.
type Residuals<'f> = &'f dyn Fn(&[f64]) -> (Vec<f64>, Vec<Vec<f64>>);

/// The runtime's fixed-size solve for a block of runtime size (up to 6 unknowns).
fn solve_dyn(z0: &[f64], f: Residuals<'_>) -> Result<Option<Vec<f64>>, String> {
    fn fixed<const N: usize>(z0: &[f64], f: Residuals<'_>) -> Option<Vec<f64>>
    where
        nalgebra::Const<N>:
            nalgebra::ToTypenum + nalgebra::DimMin<nalgebra::Const<N>, Output = nalgebra::Const<N>>,
    {
        let start: [f64; N] = z0.try_into().ok()?;
        let g = |z: &[f64; N]| {
            let (r, j) = f(z);
            let r: [f64; N] = std::array::from_fn(|i| r[i]);
            let j: [[f64; N]; N] = std::array::from_fn(|i| std::array::from_fn(|k| j[i][k]));
            (r, j)
        };
        levenberg_marquardt(start, g, SolveOptions::DEFAULT)
            .ok()
            .map(|z| z.to_vec())
    }
    Ok(match z0.len() {
        1 => fixed::<1>(z0, f),
        2 => fixed::<2>(z0, f),
        3 => fixed::<3>(z0, f),
        4 => fixed::<4>(z0, f),
        5 => fixed::<5>(z0, f),
        6 => fixed::<6>(z0, f),
        n => {
            return Err(format!(
                "the interpreter solves numeric blocks of at most 6 unknowns, not {n}"
            ))
        }
    })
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

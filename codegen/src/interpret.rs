//! An interpreter of the controller [`Program`]: the same statements the token and source
//! renderers emit, executed on a flat instruction tape compiled once from the program's arena.
//! It runs a derived controller without compiling it (plants read from files at run time, the
//! property tests over generated plants), with the runtime's own angle, inverse, extrapolation
//! and solve functions, so over `f64` it computes what the generated code computes, to the bit.
//!
//! The interpreter is generic over the [`Scalar`] it computes in: `f64`, `f32`, or
//! [`Dual`](crate::scalar::Dual), whose derivative part carries the directional derivative of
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
use labc_core::{Extrapolation, StepError};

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

/// One instruction of a tape: its result is the register of its own index.
#[derive(Clone, Copy, Debug)]
enum Ins {
    Const(f64),
    Var(u32),
    Add(u32, u32),
    Sub(u32, u32),
    Mul(u32, u32),
    Div(u32, u32),
    Neg(u32),
    Powi(u32, i32),
    Call(Func, u32),
    Atan2(u32, u32),
}

/// A flat list of instructions compiled from arena expressions, in segments: each segment is
/// evaluated as a whole (its roots' registers then hold the expressions' values).
#[derive(Clone, Debug, Default)]
struct Tape {
    ins: Vec<Ins>,
    roots: Vec<u32>,
}

/// A compiled group of expressions: its instructions and the registers of its roots.
#[derive(Clone, Debug, Default)]
struct Seg {
    ins: Range<usize>,
    roots: Range<usize>,
}

impl Tape {
    /// Compiles `exprs` into one segment (common sub-expressions computed once).
    fn segment<'e>(&mut self, arena: &Arena, exprs: impl IntoIterator<Item = &'e NodeId>) -> Seg {
        let start = self.ins.len();
        let root_start = self.roots.len();
        let mut memo = HashMap::new();
        for &e in exprs {
            let r = self.compile(arena, e, &mut memo);
            self.roots.push(r);
        }
        Seg {
            ins: start..self.ins.len(),
            roots: root_start..self.roots.len(),
        }
    }

    fn compile(&mut self, arena: &Arena, id: NodeId, memo: &mut HashMap<NodeId, u32>) -> u32 {
        if let Some(&r) = memo.get(&id) {
            return r;
        }
        let mut c = |e: NodeId| self.compile(arena, e, memo);
        let ins = match arena.node(id) {
            Node::Const(bits) => Ins::Const(f64::from_bits(bits)),
            Node::Var(v) => Ins::Var(v.0),
            // `a + (−b)` is `a − b`: the renderers write the subtraction, the same IEEE operation.
            Node::Add(a, b) => match arena.node(b) {
                Node::Neg(nb) => Ins::Sub(c(a), c(nb)),
                _ => Ins::Add(c(a), c(b)),
            },
            Node::Mul(a, b) => Ins::Mul(c(a), c(b)),
            Node::Div(a, b) => Ins::Div(c(a), c(b)),
            Node::Neg(a) => Ins::Neg(c(a)),
            Node::Powi(a, n) => Ins::Powi(c(a), n),
            Node::Call(f, a) => Ins::Call(f, c(a)),
            Node::Atan2(y, x) => Ins::Atan2(c(y), c(x)),
        };
        self.ins.push(ins);
        let r = self.ins.len() as u32 - 1;
        memo.insert(id, r);
        r
    }

    /// Evaluates a segment with the variables `vars` into `regs`.
    #[inline]
    fn eval<S: Scalar>(&self, seg: &Seg, vars: &[S], regs: &mut [S]) {
        for i in seg.ins.clone() {
            let r = |k: u32| regs[k as usize];
            let v = match self.ins[i] {
                Ins::Const(c) => S::from_f64(c),
                Ins::Var(v) => vars[v as usize],
                Ins::Add(a, b) => r(a) + r(b),
                Ins::Sub(a, b) => r(a) - r(b),
                Ins::Mul(a, b) => r(a) * r(b),
                Ins::Div(a, b) => r(a) / r(b),
                Ins::Neg(a) => -r(a),
                Ins::Powi(a, n) => r(a).powi(n),
                Ins::Atan2(y, x) => r(y).atan2(r(x)),
                Ins::Call(f, a) => f.apply(r(a)),
            };
            regs[i] = v;
        }
    }

    /// The value of root `k` of a segment after [`Tape::eval`].
    #[inline]
    fn root<S: Scalar>(&self, seg: &Seg, k: usize, regs: &[S]) -> S {
        regs[self.roots[seg.roots.start + k] as usize]
    }
}

/// The declared dynamics compiled to a tape: `f(x)` and `g(x)` (by row) over the model's arena.
#[derive(Clone, Debug)]
struct Dynamics {
    tape: Tape,
    f: Seg,
    g: Seg,
    /// The right-hand sides as declared (`f + g u` in the declaration's own form).
    rhs: Seg,
    vars: usize,
    state_vars: Vec<u32>,
    input_vars: Vec<u32>,
    param_vars: Vec<u32>,
    nx: usize,
    nu: usize,
}

impl Dynamics {
    fn new(model: &Model) -> Self {
        let mut tape = Tape::default();
        let f = tape.segment(&model.arena, &model.f);
        let g = tape.segment(&model.arena, model.g.iter().flatten());
        let rhs = tape.segment(&model.arena, &model.rhs);
        Dynamics {
            tape,
            f,
            g,
            rhs,
            vars: model.arena.var_count(),
            state_vars: model.state_vars.iter().map(|v| v.0).collect(),
            input_vars: model.input_vars.iter().map(|v| v.0).collect(),
            param_vars: model.param_vars.iter().map(|v| v.0).collect(),
            nx: model.states.len(),
            nu: model.inputs.len(),
        }
    }

    /// Evaluates `seg` (`f`, `g` or the right-hand sides) with the variables as bound, its roots
    /// into `out`.
    fn eval_into<S: Scalar>(&self, seg: &Seg, vals: &[S], regs: &mut [S], out: &mut [S]) {
        self.tape.eval(seg, vals, regs);
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.tape.root(seg, k, regs);
        }
    }

    /// Sets the state and parameter variables.
    fn bind<S: Scalar>(&self, x: &[S], params: &[S], vars: &mut [S]) {
        for (&v, &x) in self.state_vars.iter().zip(x) {
            vars[v as usize] = x;
        }
        for (&v, &p) in self.param_vars.iter().zip(params) {
            vars[v as usize] = p;
        }
    }
}

/// Everything an interpreter needs of a derived controller, compiled once and shared (by
/// [`Arc`]) between interpreters of any scalar type.
#[derive(Debug)]
pub struct Code {
    /// The names, interned as `'static` strings (the harness's traits and [`StepError`] need
    /// them so): states, inputs, parameters, tracked and decided states, rows `der(x)`.
    states: Vec<&'static str>,
    inputs: Vec<&'static str>,
    params: Vec<&'static str>,
    tracked_names: Vec<&'static str>,
    decided_names: Vec<&'static str>,
    row_names: Vec<&'static str>,
    tracked: Vec<usize>,
    program: Program,
    tape: Tape,
    /// Per statement, its compiled expressions (empty for statements without).
    segs: Vec<Seg>,
    /// Per local, the arena variables that stand for it.
    aliases: Vec<Vec<u32>>,
    /// Per local, its own variable.
    local_var: Vec<u32>,
    warm_slots: Vec<(usize, Local)>,
    dynamics: Dynamics,
    /// The largest block (rows, columns) of a least-squares, bounded or numeric statement.
    block: (usize, usize),
}

impl Code {
    /// Compiles `program` (derived from `model`).
    pub fn new(model: &Model, program: &Program) -> Arc<Self> {
        let mut tape = Tape::default();
        let arena = &program.arena;
        let mut block = (0, 0);
        let segs = program
            .stmts
            .iter()
            .map(|s| match &s.kind {
                StmtKind::Let { expr, .. } => tape.segment(arena, [expr]),
                StmtKind::Divide { num, .. } => tape.segment(arena, [num]),
                StmtKind::Integrate { error, .. } => tape.segment(arena, [error]),
                StmtKind::LeastSquares { matrix, rhs, .. }
                | StmtKind::BoundBlock { matrix, rhs, .. }
                | StmtKind::SingularBlock { matrix, rhs, .. } => {
                    block.0 = block.0.max(rhs.len());
                    block.1 = block.1.max(matrix.first().map_or(0, Vec::len));
                    tape.segment(arena, matrix.iter().flatten().chain(rhs))
                }
                StmtKind::Newton {
                    residuals,
                    jacobian,
                    ..
                } => {
                    block.0 = block.0.max(residuals.len());
                    block.1 = block.1.max(residuals.len());
                    tape.segment(arena, residuals.iter().chain(jacobian.iter().flatten()))
                }
                _ => Seg::default(),
            })
            .collect();
        let names = |v: &[syn::Ident]| -> Vec<&'static str> {
            v.iter().map(|i| intern(&i.to_string())).collect()
        };
        let design = model.design.as_ref();
        let states = names(&model.states);
        let tracked: Vec<usize> = design.map_or_else(Vec::new, |d| d.tracked.clone());
        Arc::new(Code {
            tracked_names: tracked.iter().map(|&i| states[i]).collect(),
            decided_names: program.memory.iter().map(|m| states[m.state]).collect(),
            row_names: states
                .iter()
                .map(|s| intern(&format!("der({s})")))
                .collect(),
            inputs: names(&model.inputs),
            params: names(&model.params),
            states,
            tracked,
            program: program.clone(),
            tape,
            segs,
            aliases: program
                .aliases()
                .into_iter()
                .map(|a| a.into_iter().map(|v| v.0).collect())
                .collect(),
            local_var: program.locals.iter().map(|l| l.var.0).collect(),
            warm_slots: program.warm_slots(),
            dynamics: Dynamics::new(model),
            block,
        })
    }

    /// The program interpreted.
    pub fn program(&self) -> &Program {
        &self.program
    }

    /// The model's state names.
    pub fn state_names(&self) -> &[&'static str] {
        &self.states
    }

    /// The model's input names.
    pub fn input_names(&self) -> &[&'static str] {
        &self.inputs
    }

    /// The model's parameter names.
    pub fn param_names(&self) -> &[&'static str] {
        &self.params
    }

    /// The tracked states (indices into the states).
    pub fn tracked(&self) -> &[usize] {
        &self.tracked
    }

    /// The tracked states' names, in reference order.
    pub fn tracked_names(&self) -> &[&'static str] {
        &self.tracked_names
    }

    /// The decided sacrificed states' names, in memory-slot order.
    pub fn decided_names(&self) -> &[&'static str] {
        &self.decided_names
    }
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
    /// A message naming the gain, parameter or period that the generated `new` would reject, or
    /// the slice whose length is wrong.
    pub fn new(
        model: &Model,
        program: &Program,
        params: &[f64],
        gains: &[f64],
        period: f64,
        extrapolation: Option<Extrapolation>,
    ) -> Result<Self, String> {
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
    ) -> Result<Self, String> {
        let program = &code.program;
        if params.len() != code.params.len() || gains.len() != program.gain_states.len() {
            return Err(format!(
                "{} parameters and {} gains expected, {} and {} given",
                code.params.len(),
                program.gain_states.len(),
                params.len(),
                gains.len()
            ));
        }
        check_gains(&code, gains)?;
        check_params(&code.params, params)?;
        if !(period.is_finite() && period > 0.0) {
            return Err(format!(
                "sampling period {period} must be finite and positive"
            ));
        }
        if let Some(n) = program.stmts.iter().find_map(|s| match &s.kind {
            StmtKind::Newton { unknowns, .. } | StmtKind::BoundBlock { unknowns, .. }
                if unknowns.len() > labc_core::constrain::MAX_BLOCK_UNKNOWNS =>
            {
                Some(unknowns.len())
            }
            _ => None,
        }) {
            return Err(format!(
                "a numeric or bounded block of {n} unknowns; the interpreter solves at most {}",
                labc_core::constrain::MAX_BLOCK_UNKNOWNS
            ));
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
    pub fn set_gains(&mut self, gains: &[f64]) -> Result<(), String> {
        if gains.len() != self.gains.len() {
            return Err(format!(
                "{} gains expected, {} given",
                self.gains.len(),
                gains.len()
            ));
        }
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
    /// A message when the design has no integral action, a `K_I` puts an error pole outside the
    /// unit circle, `window` or `limit` is not positive, or β is outside [0, 1].
    pub fn set_integral(&mut self, settings: &IntegralSettings) -> Result<(), String> {
        let IntegralSettings {
            ki,
            window,
            limit,
            back_calculation,
        } = settings;
        let (window, limit) = (*window, *limit);
        if ki.len() != self.integrator.len() || self.integrator.is_empty() {
            return Err(format!(
                "{} integral gains given; the design has {}",
                ki.len(),
                self.integrator.len()
            ));
        }
        let program = &self.code.program;
        let q = program.integral_order;
        for (pos, k_i) in ki.chunks(q).enumerate() {
            let state = self.code.tracked[pos];
            let g = program.gain_states.iter().position(|&s| s == state);
            let k = g.map_or(0.0, |g| self.gains[g].re());
            if labc_core::model::check_integral_orders("", k, k_i, self.period.re()).is_err() {
                return Err(format!(
                    "integral gains {k_i:?} of `{}` put an error pole outside the unit circle",
                    self.code.states[state]
                ));
            }
        }
        if !(window > 0.0 && limit > 0.0) {
            return Err("anti-windup window and limit must be positive".into());
        }
        labc_core::model::check_back_calculation(*back_calculation).map_err(|e| e.to_string())?;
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
    /// A message for a wrong length, NaN or `lower > upper`.
    pub fn set_reference_bounds(&mut self, lower: &[f64], upper: &[f64]) -> Result<(), String> {
        let nd = self.code.program.memory.len();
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

    /// Sets the back-calculation gain `β ∈ [0, 1]` (0: off), as the generated gains'
    /// `back_calculation`.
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

    fn set(&mut self, code: &Code, l: Local, v: S) {
        for &var in &code.aliases[l.0 as usize] {
            self.vals[var as usize] = v;
        }
    }

    fn value(&self, code: &Code, l: Local) -> S {
        self.vals[code.local_var[l.0 as usize] as usize]
    }

    #[allow(clippy::too_many_lines)]
    fn run(
        &mut self,
        code: &Code,
        state: &[S],
        (now, next, accel, ahead): (&[S], &[S], &[S], &[S]),
        measured_inputs: &[Option<S>],
    ) -> Result<(), StepError> {
        let p = &code.program;
        let tape = &code.tape;
        self.clamping = false;
        for (s, seg) in p.stmts.iter().zip(&code.segs) {
            match &s.kind {
                StmtKind::ReadState(ls) => {
                    assert_eq!(state.len(), ls.len(), "state slice has the wrong length");
                    for ((&l, &v), &name) in ls.iter().zip(state).zip(&code.states) {
                        if !v.is_finite() {
                            return Err(StepError::NonFinite {
                                what: "state",
                                name,
                                value: v.re(),
                            });
                        }
                        self.set(code, l, v);
                    }
                }
                StmtKind::ReadReferences {
                    now: ln,
                    next: lx,
                    accel: la,
                    rates,
                } => {
                    assert_eq!(now.len(), ln.len(), "reference slice has the wrong length");
                    assert_eq!(next.len(), lx.len(), "reference slice has the wrong length");
                    assert_eq!(
                        accel.len(),
                        la.len(),
                        "this design reads {} reference accelerations (step_with_accel)",
                        la.len()
                    );
                    let names = &code.tracked_names;
                    for ((&l, &v), &name) in la.iter().zip(accel).zip(names) {
                        if !v.is_finite() {
                            return Err(StepError::NonFinite {
                                what: "reference acceleration",
                                name,
                                value: v.re(),
                            });
                        }
                        self.set(code, l, v);
                    }
                    let second = if *rates {
                        "reference rate"
                    } else {
                        "reference (next)"
                    };
                    for (ls, vs, what) in [(ln, now, "reference"), (lx, next, second)] {
                        for ((&l, &v), &name) in ls.iter().zip(vs).zip(names) {
                            if !v.is_finite() {
                                return Err(StepError::NonFinite {
                                    what,
                                    name,
                                    value: v.re(),
                                });
                            }
                            self.set(code, l, v);
                        }
                    }
                }
                StmtKind::ReadAhead(samples) => {
                    let nt = code.tracked_names.len();
                    assert_eq!(
                        ahead.len(),
                        samples.len() * nt,
                        "this design reads {} reference samples ahead (step_ahead_into)",
                        samples.len()
                    );
                    for (k, row) in samples.iter().enumerate() {
                        for (i, &l) in row.iter().enumerate() {
                            let v = ahead[k * nt + i];
                            if !v.is_finite() {
                                return Err(StepError::NonFinite {
                                    what: "reference (ahead)",
                                    name: code.tracked_names[i],
                                    value: v.re(),
                                });
                            }
                            self.set(code, l, v);
                        }
                    }
                }
                StmtKind::Recall {
                    local,
                    measured,
                    entry,
                    angle,
                } => {
                    let m = self.value(code, *measured);
                    let v = if self.fifo_valid {
                        let v = self.fifo[*entry];
                        if *angle {
                            rt::unwrap_near(v, m)
                        } else {
                            v
                        }
                    } else {
                        m
                    };
                    self.set(code, *local, v);
                }
                StmtKind::Period(l) => self.set(code, *l, self.period),
                StmtKind::Param { local, param } => self.set(code, *local, self.params[*param]),
                StmtKind::PresentInputs { locals, measured } => {
                    for (j, &l) in locals.iter().enumerate() {
                        let v = match measured_inputs.get(j).copied().flatten() {
                            Some(v) if *measured => {
                                if !v.is_finite() {
                                    return Err(StepError::NonFinite {
                                        what: "measured input",
                                        name: code.inputs[j],
                                        value: v.re(),
                                    });
                                }
                                v
                            }
                            _ => self.prev_command[j],
                        };
                        self.set(code, l, v);
                    }
                }
                StmtKind::ReferenceRate { local, now, slot } => {
                    let z = self.value(code, *now);
                    let angle = p.memory[*slot].angle;
                    let r = rt::backward_rate(z, self.history[*slot].last(), self.period, angle);
                    self.set(code, *local, r);
                }
                StmtKind::PreviousReference {
                    local,
                    measured,
                    slot,
                    angle,
                } => {
                    let m = self.value(code, *measured);
                    let v = match self.history[*slot].last() {
                        Some(v) if *angle => rt::unwrap_near(v, m),
                        Some(v) => v,
                        None => m,
                    };
                    self.set(code, *local, v);
                }
                StmtKind::BoundBlock {
                    unknowns, slots, ..
                } => self.bound_block(code, seg, unknowns, slots)?,
                StmtKind::Bound { local, slot } => {
                    let v = self.value(code, *local).clamp(
                        S::from_f64(self.reference_bounds.0[*slot]),
                        S::from_f64(self.reference_bounds.1[*slot]),
                    );
                    self.set(code, *local, v);
                }
                StmtKind::IntegralGain { local, pos, order } => {
                    let q = p.integral_order;
                    self.set(code, *local, self.integral_gains[pos * q + order - 1]);
                }
                StmtKind::Integrate {
                    local, slot, lower, ..
                } => {
                    tape.eval(seg, &self.vals, &mut self.regs);
                    let e = tape.root(seg, 0, &self.regs);
                    let (window, limit) = (self.window, self.limit);
                    let below = lower.map_or(e, |l| self.integrator[l]);
                    let u = rt::integrate_higher(
                        self.integrator[*slot],
                        below,
                        e,
                        self.period,
                        S::from_f64(window),
                        S::from_f64(limit),
                    );
                    self.set(code, *local, u);
                }
                StmtKind::Gain { local, state } => {
                    let k = p
                        .gain_states
                        .iter()
                        .position(|g| g == state)
                        .map(|i| self.gains[i])
                        .expect("a gain of the program");
                    self.set(code, *local, k);
                }
                StmtKind::Let { local, .. } => {
                    tape.eval(seg, &self.vals, &mut self.regs);
                    let v = tape.root(seg, 0, &self.regs);
                    self.set(code, *local, v);
                }
                StmtKind::Divide {
                    local,
                    den,
                    fallback,
                    row,
                    ..
                } => {
                    let d = self.value(code, *den);
                    // NaN fails the test too.
                    let v = if d
                        .re()
                        .abs()
                        .partial_cmp(&labc_core::__private_v0::PIVOT_EPS)
                        == Some(std::cmp::Ordering::Greater)
                    {
                        tape.eval(seg, &self.vals, &mut self.regs);
                        tape.root(seg, 0, &self.regs) / d
                    } else if code.program.no_solution == crate::model::NoSolution::Error
                        || self.strict_pivots
                    {
                        return Err(StepError::Singular {
                            row: code.row_names[*row],
                        });
                    } else {
                        self.clamping = true;
                        fallback.map_or(S::from_f64(0.0), |f| self.value(code, f))
                    };
                    self.set(code, *local, v);
                }
                StmtKind::PolarAngle {
                    local,
                    p1,
                    p2,
                    measured,
                    slot,
                } => {
                    let get = |l: &Local| self.value(code, *l);
                    let prev = self.history[*slot].last();
                    let q = rt::polar_angle(get(p1), get(p2), get(measured), prev);
                    self.set(code, *local, q);
                }
                StmtKind::ChordAngle {
                    local,
                    p1,
                    p2,
                    measured,
                    slot,
                } => {
                    let get = |l: &Local| self.value(code, *l);
                    let prev = self.history[*slot].last();
                    let q = rt::chord_angle(get(p1), get(p2), get(measured), prev);
                    self.set(code, *local, q);
                }
                StmtKind::ChordSpeed {
                    local,
                    p1,
                    p2,
                    measured,
                    half_turn,
                    row,
                } => {
                    let get = |l: &Local| self.value(code, *l);
                    let v = rt::chord_speed(get(p1), get(p2), get(measured), get(half_turn))
                        .ok_or(StepError::OutOfRange {
                            row: code.row_names[*row],
                        })?;
                    self.set(code, *local, v);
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
                    let get = |l: &Local| self.value(code, *l);
                    let (q, s) = rt::rotation_offset(
                        get(p1),
                        get(p2),
                        get(lateral),
                        get(measured),
                        self.history[*slot].last(),
                    );
                    self.set(code, *angle, q);
                    self.set(code, *magnitude, s);
                }
                StmtKind::Invert {
                    local,
                    func,
                    arg,
                    measured,
                    row,
                } => {
                    let y = self.value(code, *arg);
                    let at = measured.map(|l| self.value(code, l));
                    let (v, moved) = rt::invert_saturating(inverse(*func), y, at).ok_or(
                        StepError::OutOfRange {
                            row: code.row_names[*row],
                        },
                    )?;
                    self.clamping |= moved;
                    self.set(code, *local, v);
                }
                StmtKind::Newton {
                    unknowns,
                    start,
                    offset,
                    row,
                    ..
                } => self.newton(code, seg, unknowns, start, *offset, *row)?,
                StmtKind::SingularBlock {
                    det, unknowns, row, ..
                } => {
                    let d = self.value(code, *det).re();
                    // NaN fails the test too.
                    if d.abs().partial_cmp(&labc_core::__private_v0::PIVOT_EPS)
                        != Some(std::cmp::Ordering::Greater)
                    {
                        if code.program.no_solution == crate::model::NoSolution::Error
                            || self.strict_pivots
                        {
                            return Err(StepError::Singular {
                                row: code.row_names[*row],
                            });
                        }
                        self.clamping = true;
                        self.least_squares(code, seg, unknowns, *row)?;
                    }
                }
                StmtKind::LeastSquares { unknowns, row, .. } => {
                    self.least_squares(code, seg, unknowns, *row)?;
                }
                StmtKind::Extrapolate { local, now, slot } => {
                    let z = self.value(code, *now);
                    let angle = p.memory[*slot].angle;
                    let v = self.history[*slot].extrapolate(z, self.extrapolation, angle);
                    self.set(code, *local, v);
                }
                StmtKind::Command(us) => {
                    for (j, &l) in us.iter().enumerate() {
                        let v = self.value(code, l);
                        if !v.is_finite() {
                            return Err(StepError::NonFiniteCommand {
                                input: code.inputs[j],
                            });
                        }
                        self.command[j] = v;
                    }
                }
                StmtKind::Remember => {
                    for (i, slot) in p.memory.iter().enumerate() {
                        let (now, next) = (self.value(code, slot.now), self.value(code, slot.next));
                        self.history[i].push(now);
                        self.last_now[i] = now;
                        self.last_next[i] = next;
                    }
                    for (pos, &u) in p.integrators.iter().enumerate() {
                        self.integrator[pos] = self.value(code, u);
                    }
                    if !p.integrators.is_empty() {
                        self.last_state.copy_from_slice(state);
                        self.last_command.copy_from_slice(&self.command);
                        self.applied_pending = true;
                    }
                    if p.remembers_command() {
                        self.prev_command.copy_from_slice(&self.command);
                    }
                    for &(i, u) in &code.warm_slots {
                        self.warm[i] = self.value(code, u).re();
                    }
                    for (k, e) in p.fifo.iter().enumerate() {
                        self.fifo[k] = self.value(code, e.source);
                    }
                    self.fifo_valid |= !p.fifo.is_empty();
                    self.warm_valid |= !code.warm_slots.is_empty();
                    self.clamped = self.clamping;
                }
            }
        }
        Ok(())
    }

    /// The values of `A` (row-major) and `b` of a block segment, evaluated, as `f64`.
    fn block_values(&mut self, code: &Code, seg: &Seg, rows: usize, cols: usize) {
        code.tape.eval(seg, &self.vals, &mut self.regs);
        for k in 0..rows * cols {
            self.scratch.a[k] = code.tape.root(seg, k, &self.regs).re();
        }
        for i in 0..rows {
            self.scratch.b[i] = code.tape.root(seg, rows * cols + i, &self.regs).re();
        }
    }

    fn least_squares(
        &mut self,
        code: &Code,
        seg: &Seg,
        unknowns: &[Local],
        row: usize,
    ) -> Result<(), StepError> {
        let cols = unknowns.len();
        let rows = seg.roots.len() / (cols + 1);
        self.block_values(code, seg, rows, cols);
        let sc = &mut self.scratch;
        if !least_squares_slices(
            &sc.a[..rows * cols],
            rows,
            cols,
            &sc.b[..rows],
            &mut sc.z[..cols],
        ) {
            return Err(StepError::Singular {
                row: code.row_names[row],
            });
        }
        let all: Vec<usize> = if S::DIFFERENTIATES {
            (0..cols).collect()
        } else {
            Vec::new()
        };
        self.set_block_solution(code, seg, unknowns, rows, &all);
        Ok(())
    }

    /// Sets a block's unknowns to the solution in `scratch.z`; for a differentiating scalar,
    /// with the derivative of the least-squares solution over the columns `free` (the others
    /// held at their bounds).
    fn set_block_solution(
        &mut self,
        code: &Code,
        seg: &Seg,
        unknowns: &[Local],
        rows: usize,
        free: &[usize],
    ) {
        let cols = unknowns.len();
        if S::DIFFERENTIATES {
            let z = self.scratch.z[..cols].to_vec();
            let d = self.differentiate_ls(code, seg, rows, cols, free, &z);
            for (k, &u) in unknowns.iter().enumerate() {
                self.set(code, u, d[k]);
            }
        } else {
            for (k, &u) in unknowns.iter().enumerate() {
                let v = S::from_f64(self.scratch.z[k]);
                self.set(code, u, v);
            }
        }
    }

    /// The least-squares solution of a block over its columns `free` (the others fixed at
    /// `z`), in `S` by the normal equations, with the value parts `z`: the derivative of the
    /// solution (a constant where the normal equations are singular).
    fn differentiate_ls(
        &self,
        code: &Code,
        seg: &Seg,
        rows: usize,
        cols: usize,
        free: &[usize],
        z: &[f64],
    ) -> Vec<S> {
        let tape = &code.tape;
        let a = |i: usize, j: usize| tape.root(seg, i * cols + j, &self.regs);
        let zero = S::from_f64(0.0);
        // The right-hand side with the fixed columns moved over.
        let rhs: Vec<S> = (0..rows)
            .map(|i| {
                let mut r = tape.root(seg, rows * cols + i, &self.regs);
                for j in (0..cols).filter(|j| !free.contains(j)) {
                    r -= a(i, j) * S::from_f64(z[j]);
                }
                r
            })
            .collect();
        let n = free.len();
        let mut out: Vec<S> = z.iter().map(|&v| S::from_f64(v)).collect();
        if n == 0 {
            return out;
        }
        let solved: Option<Vec<S>> = if rows >= n {
            let mut m = vec![zero; n * n];
            let mut r = vec![zero; n];
            for (p, &jp) in free.iter().enumerate() {
                for (q, &jq) in free.iter().enumerate() {
                    m[p * n + q] = (0..rows).fold(zero, |s, i| s + a(i, jp) * a(i, jq));
                }
                r[p] = (0..rows).fold(zero, |s, i| s + a(i, jp) * rhs[i]);
            }
            crate::scalar::solve_square(&mut m, &mut r, n).then_some(r)
        } else {
            let mut m = vec![zero; rows * rows];
            let mut y = rhs.clone();
            for i in 0..rows {
                for k in 0..rows {
                    m[i * rows + k] = free.iter().fold(zero, |s, &j| s + a(i, j) * a(k, j));
                }
            }
            crate::scalar::solve_square(&mut m, &mut y, rows).then(|| {
                free.iter()
                    .map(|&j| (0..rows).fold(zero, |s, i| s + a(i, j) * y[i]))
                    .collect()
            })
        };
        if let Some(s) = solved {
            for (p, &j) in free.iter().enumerate() {
                out[j] = s[p].with_re(z[j]);
            }
        }
        out
    }

    fn bound_block(
        &mut self,
        code: &Code,
        seg: &Seg,
        unknowns: &[Local],
        slots: &[Option<usize>],
    ) -> Result<(), StepError> {
        let cols = unknowns.len();
        let rows = seg.roots.len() / (cols + 1);
        self.block_values(code, seg, rows, cols);
        for (k, (&u, s)) in unknowns.iter().zip(slots).enumerate() {
            self.scratch.z[k] = self.value(code, u).re();
            self.scratch.lo[k] = s.map_or(f64::NEG_INFINITY, |s| self.reference_bounds.0[s]);
            self.scratch.hi[k] = s.map_or(f64::INFINITY, |s| self.reference_bounds.1[s]);
        }
        let sc = &mut self.scratch;
        let unbounded = S::DIFFERENTIATES.then(|| sc.z[..cols].to_vec());
        // The block sizes were checked at construction.
        let sized = labc_core::constrain::bounded_block_slices(
            &sc.a[..rows * cols],
            &sc.b[..rows],
            &mut sc.z[..cols],
            &sc.lo[..cols],
            &sc.hi[..cols],
        );
        debug_assert!(sized, "a bounded block of {cols} unknowns");
        let sc = &self.scratch;
        if unbounded.as_deref() == Some(&sc.z[..cols]) {
            // Within the box: the block's own solution (and derivative) stands.
            return Ok(());
        }
        let free: Vec<usize> = if S::DIFFERENTIATES {
            (0..cols)
                .filter(|&k| sc.z[k] > sc.lo[k] && sc.z[k] < sc.hi[k])
                .collect()
        } else {
            Vec::new()
        };
        self.set_block_solution(code, seg, unknowns, rows, &free);
        Ok(())
    }

    fn newton(
        &mut self,
        code: &Code,
        seg: &Seg,
        unknowns: &[Local],
        start: &[Option<Local>],
        offset: usize,
        row: usize,
    ) -> Result<(), StepError> {
        let n = unknowns.len();
        for (k, s) in start.iter().enumerate() {
            self.scratch.z[k] = match s {
                Some(l) => self.value(code, *l).re(),
                None if self.warm_valid => self.warm[offset + k],
                None => 0.0,
            };
        }
        let cell = RefCell::new((
            std::mem::take(&mut self.vals),
            std::mem::take(&mut self.regs),
        ));
        let solved = {
            let eval = |z: &[f64], r: &mut [f64], j: &mut [f64]| {
                let mut guard = cell.borrow_mut();
                let (vals, regs) = &mut *guard;
                for (&u, &v) in unknowns.iter().zip(z) {
                    for &var in &code.aliases[u.0 as usize] {
                        vals[var as usize] = S::from_f64(v);
                    }
                }
                code.tape.eval(seg, vals, regs);
                for (i, r) in r.iter_mut().enumerate() {
                    *r = code.tape.root(seg, i, regs).re();
                }
                for (k, j) in j.iter_mut().enumerate() {
                    *j = code.tape.root(seg, n + k, regs).re();
                }
            };
            solve_dyn(&self.scratch.z[..n], &eval)
        };
        let (vals, regs) = cell.into_inner();
        self.vals = vals;
        self.regs = regs;
        let no_convergence = StepError::NoConvergence {
            row: code.row_names[row],
        };
        let (z, converged) = solved.ok_or(no_convergence.clone())?;
        if !converged {
            if code.program.no_solution == crate::model::NoSolution::Error {
                return Err(no_convergence);
            }
            // The least-squares best it reached, flagged.
            self.clamping = true;
        }
        let z = &z[..n];
        for (&u, &v) in unknowns.iter().zip(z) {
            let v = S::from_f64(v);
            self.set(code, u, v);
        }
        if S::DIFFERENTIATES {
            // The implicit-function theorem as one Newton step in dual arithmetic at the
            // solution: z' = −J⁻¹ ∂r/∂(everything else), the values kept.
            code.tape.eval(seg, &self.vals, &mut self.regs);
            let mut m: Vec<S> = (0..n * n)
                .map(|k| code.tape.root(seg, n + k, &self.regs))
                .collect();
            let mut r: Vec<S> = (0..n).map(|i| code.tape.root(seg, i, &self.regs)).collect();
            if crate::scalar::solve_square(&mut m, &mut r, n) {
                for (k, &u) in unknowns.iter().enumerate() {
                    let v = (S::from_f64(z[k]) - r[k]).with_re(z[k]);
                    self.set(code, u, v);
                }
            }
        }
        Ok(())
    }
}

/// The generated `new`'s check of the parameters: finite (by name).
fn check_params<N: std::fmt::Display>(names: &[N], params: &[f64]) -> Result<(), String> {
    match names.iter().zip(params).find(|(_, v)| !v.is_finite()) {
        Some((p, v)) => Err(format!(
            "model parameter `{p}` is {v}; parameters must be finite"
        )),
        None => Ok(()),
    }
}

/// The generated `new`'s checks of the gains (the names are only for the message here).
fn check_gains(code: &Code, gains: &[f64]) -> Result<(), String> {
    let program = &code.program;
    for (&i, &k) in program.gain_states.iter().zip(gains) {
        let checked = if program.continuous() {
            labc_core::model::check_continuous_gain("", k)
        } else {
            labc_core::model::check_gain("", k)
        };
        if checked.is_err() {
            return Err(format!(
                "gain of `{}` is {k}; LABC gains must lie in [0, 1) (discrete time) or be positive (continuous time)",
                code.states[i]
            ));
        }
    }
    Ok(())
}

/// `ẋ = f(x) + g(x) u`.
fn dynamics<S: Scalar>(
    d: &Dynamics,
    params: &[S],
    x: &[S],
    u: &[S],
    dx: &mut [S],
    vals: &mut [S],
    regs: &mut [S],
) {
    assert!(
        x.len() == d.nx && u.len() == d.nu && dx.len() == d.nx,
        "state, input or derivative slice has the wrong length"
    );
    d.bind(x, params, vals);
    for (&v, &u) in d.input_vars.iter().zip(u) {
        vals[v as usize] = u;
    }
    d.eval_into(&d.rhs, vals, regs, dx);
}

/// A declared model's dynamics `ẋ = f(x) + g(x) u`, interpreted (the true plant of a
/// simulation, or the design model of a closed-loop analysis).
#[derive(Clone, Debug)]
pub struct InterpretedModel<S: Scalar = f64> {
    dynamics: Arc<Dynamics>,
    states: Vec<&'static str>,
    inputs: Vec<&'static str>,
    params: Vec<&'static str>,
    values: Vec<S>,
    vals: RefCell<(Vec<S>, Vec<S>)>,
}

impl<S: Scalar> InterpretedModel<S> {
    /// The dynamics of `model` with its parameters `params` (in declaration order).
    ///
    /// # Errors
    /// A message for the wrong number of parameters or a non-finite one.
    pub fn new(model: &Model, params: &[f64]) -> Result<Self, String> {
        if params.len() != model.params.len() {
            return Err(format!(
                "{} parameters expected, {} given",
                model.params.len(),
                params.len()
            ));
        }
        check_params(&model.params, params)?;
        let d = Dynamics::new(model);
        let zero = S::from_f64(0.0);
        let vals = RefCell::new((vec![zero; d.vars], vec![zero; d.tape.ins.len()]));
        let names = |v: &[syn::Ident]| v.iter().map(|i| intern(&i.to_string())).collect();
        Ok(InterpretedModel {
            dynamics: Arc::new(d),
            states: names(&model.states),
            inputs: names(&model.inputs),
            params: names(&model.params),
            values: params.iter().map(|&p| S::from_f64(p)).collect(),
            vals,
        })
    }

    /// The state names.
    pub fn state_names(&self) -> &[&'static str] {
        &self.states
    }

    /// The input names.
    pub fn input_names(&self) -> &[&'static str] {
        &self.inputs
    }

    /// The parameter names.
    pub fn param_names(&self) -> &[&'static str] {
        &self.params
    }

    /// `ẋ = f(x) + g(x) u`.
    ///
    /// # Panics
    /// When a slice's length does not match the model.
    pub fn derivative(&self, x: &[S], u: &[S], dx: &mut [S]) {
        let mut guard = self.vals.borrow_mut();
        let (vals, regs) = &mut *guard;
        dynamics(&self.dynamics, &self.values, x, u, dx, vals, regs);
    }

    /// `f(x)`.
    ///
    /// # Panics
    /// When a slice's length does not match the model.
    pub fn drift(&self, x: &[S], f: &mut [S]) {
        let d = &self.dynamics;
        let mut guard = self.vals.borrow_mut();
        let (vals, regs) = &mut *guard;
        d.bind(x, &self.values, vals);
        d.eval_into(&d.f, vals, regs, f);
    }

    /// `g(x)`, row-major (`n × m`).
    pub fn input_matrix(&self, x: &[S], g: &mut [S]) {
        let d = &self.dynamics;
        let mut guard = self.vals.borrow_mut();
        let (vals, regs) = &mut *guard;
        d.bind(x, &self.values, vals);
        d.eval_into(&d.g, vals, regs, g);
    }
}

/// Residuals and Jacobian (row-major) of a numeric block at a point, into the slices.
type Residuals<'f> = &'f dyn Fn(&[f64], &mut [f64], &mut [f64]);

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

//! The compiled form of a program the interpreter runs: its expressions as register tapes, the
//! model's dynamics, and the locals' variables.

use super::*;

/// One instruction of a tape: its result is the register of its own index.
#[derive(Clone, Copy, Debug)]
pub(super) enum Ins {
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
pub(super) struct Tape {
    pub(super) ins: Vec<Ins>,
    pub(super) roots: Vec<u32>,
}

/// A compiled group of expressions: its instructions and the registers of its roots.
#[derive(Clone, Debug, Default)]
pub(super) struct Seg {
    pub(super) ins: Range<usize>,
    pub(super) roots: Range<usize>,
}

impl Tape {
    /// Compiles `exprs` into one segment (common sub-expressions computed once).
    pub(super) fn segment<'e>(
        &mut self,
        arena: &Arena,
        exprs: impl IntoIterator<Item = &'e NodeId>,
    ) -> Seg {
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

    pub(super) fn compile(
        &mut self,
        arena: &Arena,
        id: NodeId,
        memo: &mut HashMap<NodeId, u32>,
    ) -> u32 {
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
    pub(super) fn eval<S: Scalar>(&self, seg: &Seg, vars: &[S], regs: &mut [S]) {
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
    pub(super) fn root<S: Scalar>(&self, seg: &Seg, k: usize, regs: &[S]) -> S {
        regs[self.roots[seg.roots.start + k] as usize]
    }
}

/// The declared dynamics compiled to a tape: `f(x)` and `g(x)` (by row) over the model's arena.
#[derive(Clone, Debug)]
pub(super) struct Dynamics {
    pub(super) tape: Tape,
    pub(super) f: Seg,
    pub(super) g: Seg,
    /// The right-hand sides as declared (`f + g u` in the declaration's own form).
    pub(super) rhs: Seg,
    pub(super) vars: usize,
    pub(super) state_vars: Vec<u32>,
    pub(super) input_vars: Vec<u32>,
    pub(super) param_vars: Vec<u32>,
    pub(super) nx: usize,
    pub(super) nu: usize,
}

impl Dynamics {
    pub(super) fn new(model: &Model) -> Self {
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
    pub(super) fn eval_into<S: Scalar>(
        &self,
        seg: &Seg,
        vals: &[S],
        regs: &mut [S],
        out: &mut [S],
    ) {
        self.tape.eval(seg, vals, regs);
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.tape.root(seg, k, regs);
        }
    }

    /// Sets the state and parameter variables.
    pub(super) fn bind<S: Scalar>(&self, x: &[S], params: &[S], vars: &mut [S]) {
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
    pub(super) states: Vec<&'static str>,
    pub(super) inputs: Vec<&'static str>,
    pub(super) params: Vec<&'static str>,
    pub(super) tracked_names: Vec<&'static str>,
    pub(super) decided_names: Vec<&'static str>,
    pub(super) row_names: Vec<&'static str>,
    pub(super) tracked: Vec<usize>,
    pub(super) program: Program,
    pub(super) tape: Tape,
    /// Per statement, its compiled expressions (empty for statements without).
    pub(super) segs: Vec<Seg>,
    /// Per local, the arena variables that stand for it.
    pub(super) aliases: Vec<Vec<u32>>,
    /// Per local, its own variable.
    pub(super) local_var: Vec<u32>,
    pub(super) warm_slots: Vec<(usize, Local)>,
    pub(super) dynamics: Dynamics,
    /// The largest block (rows, columns) of a least-squares, bounded or numeric statement.
    pub(super) block: (usize, usize),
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

//! The predictive (lead-shifted) lowering of an Euler design (`cascade = predictive`).
//!
//! With the Euler rule `x_n+1` depends only on `x_n`, so a block whose unknowns this step's command
//! can only place `λ` samples ahead (its *lead*, [`crate::cascade::structure`]) is solved at the
//! sample its rows really reach: its rows aim at `n + λ + 1`, evaluated at the Euler model's
//! prediction `x̂_n+λ`. Each sacrificed reference is decided once, by its decider at the decider's
//! lead, and kept in a memory of past decisions until the rows that need it are reached; nothing
//! is extrapolated. The tracked rows read the references `z_ref,n … z_ref,n+λ₁+1`.
//!
//! Everything is derived on demand from the levels and blocks, for any plant:
//!
//! - a **prediction** `x̂_i,n+k` is the Euler model rolled out from `x_n` with the inputs the step
//!   plans: the command `u_n` it emits, and for later samples the same input laws at the predicted
//!   state with the remembered decisions;
//! - an **input law** at sample `n + k` is the block that holds the input, solved at `x̂_n+k` (a
//!   block whose unknowns are inputs alone) or, for a block that also decides slower sacrificed
//!   states, the least-squares solution over its inputs with those states at their predicted
//!   values;
//! - a **decision** `z̄_ez,n+k` is made this step when `k` is its decider's lead, recalled from the
//!   memory when `k` is earlier (the measured value while the memory is empty: the first steps
//!   hold), and planned when later (the decider solved at `n + k` with the predicted state: what
//!   a later step will decide, which an input law of a later sample needs).
//!
//! Statements are emitted in the order these demands resolve, so each value is computed before its
//! first use; the preview grows to the furthest reference a demand reads. An input that depends on
//! itself (a **circular prediction**: a state this step's command moves, read where no decision
//! places it, like a ship's sway two samples ahead) is taken from a guess, and the whole step is
//! computed in [`NEWTON_PASSES`] passes (`passes = N`): the first from the previous command, each
//! later one from a Newton step on the circular inputs, with the derivative of the pass by
//! forward-mode tangents of its statements (plain fixed-point passes, [`FIXED_POINT_PASSES`] of
//! them, where a statement on the chain has no tangent rule). Any other demand that depends on
//! itself is refused with [`AnalysisError::NoPredictive`], the chain in the message.

use super::{at, note, Lowering, MemorySlot, Provenance, Role, StmtKind};
use crate::analysis::{AnalysisError, Block, Solution, Unknown};
use crate::cascade::{Prediction, Structure};
use crate::discretize::RowVars;
use crate::expr::{NodeId, VarId};
use crate::lower::{FifoEntry, Local};
use std::collections::{HashMap, HashSet};

/// The section of the predictions and the recalled decisions in explanations.
const PREDICTIONS: &str = "predictions and past decisions";

/// A value the schedule computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Key {
    State(usize, usize),
    /// A block at a sample; `true`: solved for all its unknowns, `false`: its input law.
    Block(usize, usize, usize, bool),
}

struct Schedule {
    leads: Vec<Vec<usize>>,
    /// Per state: the block that decides it and that block's lead.
    decider: Vec<Option<(usize, usize, usize)>>,
    /// Per input: the block whose unknowns hold it.
    input_block: Vec<Option<(usize, usize)>>,
    /// `z_ref,n+k` for `k ≥ 2`, per sample then tracked position.
    ahead: Vec<Vec<Local>>,
    states: HashMap<(usize, usize), Local>,
    inputs: HashMap<(usize, usize), Local>,
    decisions: HashMap<(usize, usize), Local>,
    /// Memory entries: state, sample, and the local stored into it at the end of the step
    /// (known once the step is lowered).
    fifo: Vec<(usize, usize, Option<Local>)>,
    busy: Vec<Key>,
    done: HashSet<Key>,
    stages: u32,
    /// Recalled decisions (shared by every pass).
    recalled: HashMap<(usize, usize), Local>,
    /// The passes over the step ([`NEWTON_PASSES`] or [`FIXED_POINT_PASSES`] for a plant with a
    /// circular prediction, else 1), the one being lowered, and the inputs of the pass before it.
    passes: usize,
    pass: usize,
    previous: HashMap<(usize, usize), Local>,
    /// The circular inputs `(j, k)` (input `j` at `n + k`, read before the step computes it), in
    /// the order the first pass reads them.
    circular: Vec<(usize, usize)>,
    /// This pass's guess of each circular input (by position in `circular`).
    guesses: Vec<Option<Local>>,
    /// The guesses the last Newton step computed for the next pass.
    newton: HashMap<(usize, usize), Local>,
    /// Tangents so far.
    tangents: usize,
}

/// The default number of plain fixed-point passes over the step of a design with a circular
/// prediction (a state this step's command moves, which a block needs at a sample where no
/// decision places it, like a ship's sway) when a statement on the circular chain has no tangent
/// rule, so that no Newton step can be taken (`passes = N` in the declaration): the first pass
/// takes the previous command for the inputs the prediction needs, each later pass the inputs of
/// the pass before; the command and the decisions are the last pass's. The passes are a
/// fixed-point iteration whose error the loop feeds back: on the ship of the tests (linearised
/// about a line, T = 0.1 s) plain passes give ρ 1.13, 0.975, 0.834 and 0.800 with 4, 6, 8 and 10
/// passes at uniform gains 0.5 (0.800 is the floor of its sway dynamics,
/// `1 − T d22 / (m22 − m11)`), where the Newton passes give 0.800 with 2 or 3.
pub const FIXED_POINT_PASSES: usize = 10;

/// The default number of passes over the step of a design with a circular prediction when every
/// statement on the circular chain has a tangent: each pass but the last is followed by a Newton
/// step on the circular inputs (see `Lowering::newton_step`), which converges quadratically,
/// so the loop linearised about a steady motion is the fixed point's already after one step.
pub const NEWTON_PASSES: usize = 3;

/// The locals a statement reads other than through its expressions.
fn stmt_locals(kind: &StmtKind) -> Vec<Local> {
    match kind {
        StmtKind::PolarAngle {
            p1, p2, measured, ..
        }
        | StmtKind::ChordAngle {
            p1, p2, measured, ..
        } => vec![*p1, *p2, *measured],
        StmtKind::RotationOffset {
            p1,
            p2,
            lateral,
            measured,
            ..
        } => vec![*p1, *p2, *lateral, *measured],
        StmtKind::ChordSpeed {
            p1,
            p2,
            measured,
            half_turn,
            ..
        } => vec![*p1, *p2, *measured, *half_turn],
        StmtKind::Invert { arg, measured, .. } => {
            let mut v = vec![*arg];
            v.extend(*measured);
            v
        }
        StmtKind::Bound { local, .. } | StmtKind::Extrapolate { now: local, .. } => vec![*local],
        StmtKind::ReferenceRate { now, .. } => vec![*now],
        StmtKind::PreviousReference { measured, .. } | StmtKind::Recall { measured, .. } => {
            vec![*measured]
        }
        StmtKind::BoundBlock { unknowns, .. } | StmtKind::Command(unknowns) => unknowns.clone(),
        StmtKind::Newton { start, .. } => start.iter().flatten().copied().collect(),
        StmtKind::SingularBlock { det, unknowns, .. } => {
            let mut v = vec![*det];
            v.extend(unknowns);
            v
        }
        StmtKind::Divide { den, fallback, .. } => {
            let mut v = vec![*den];
            v.extend(*fallback);
            v
        }
        _ => Vec::new(),
    }
}

/// A block's sacrificed unknowns and its inputs.
fn split(block: &Block) -> (Vec<usize>, Vec<usize>) {
    let (mut sac, mut inp) = (Vec::new(), Vec::new());
    for u in &block.unknowns {
        match *u {
            Unknown::Sacrificed(s) => sac.push(s),
            Unknown::Input(j) => inp.push(j),
        }
    }
    (sac, inp)
}

impl Lowering<'_> {
    /// The predictive design's statements (after the entry and the gains): the preview, then
    /// every value the command and this step's decisions need, on demand; returns the memory of
    /// past decisions.
    pub(super) fn predictive(
        &mut self,
        st: &Structure,
    ) -> Result<(Vec<FifoEntry>, usize, bool, usize), AnalysisError> {
        let model = self.model;
        let plan = self.plan;
        let design = model.design.as_ref().expect("lowering needs a design");
        if design.integral > 0 {
            return Err(AnalysisError::NoPredictive {
                row: design.tracked[0],
                reason: "integral action is not derived for the predictive design".into(),
            });
        }
        let nx = model.states.len();
        let mut sc = Schedule {
            leads: st.leads.clone(),
            decider: vec![None; nx],
            input_block: vec![None; model.inputs.len()],
            ahead: Vec::new(),
            states: HashMap::new(),
            inputs: HashMap::new(),
            decisions: HashMap::new(),
            fifo: Vec::new(),
            busy: Vec::new(),
            done: HashSet::new(),
            stages: 0,
            recalled: HashMap::new(),
            passes: 1,
            pass: 0,
            previous: HashMap::new(),
            circular: Vec::new(),
            guesses: Vec::new(),
            newton: HashMap::new(),
            tangents: 0,
        };
        if st
            .predictions
            .iter()
            .flatten()
            .flatten()
            .any(|p| p.1 == Prediction::Circular)
        {
            sc.passes = design.passes.unwrap_or(NEWTON_PASSES);
        }
        for (l, level) in plan.levels.iter().enumerate() {
            for (b, block) in level.blocks.iter().enumerate() {
                for u in &block.unknowns {
                    match *u {
                        Unknown::Input(j) => sc.input_block[j] = Some((l, b)),
                        Unknown::Sacrificed(s) => sc.decider[s] = Some((l, b, st.leads[l][b])),
                    }
                }
                if let Solution::PolarPair { angle, .. } | Solution::RotationOffset { angle, .. } =
                    block.solution
                {
                    self.is_angle[angle] = true;
                }
            }
        }
        // The preview: at least z_ref,n+λ₁+1; further where a later step's plan needs it. Its
        // statement is written once the step is (see below).
        for k in 2..=st.lambda1 + 1 {
            self.reference_at(&mut sc, 0, k);
        }
        let read_at = self.stmts.len();
        // With a circular prediction every pass but the last is followed by a Newton step on
        // the circular inputs; where a statement on the circular chain has no tangent rule, the
        // passes are a plain fixed-point iteration (more of them by default).
        let mut newton = sc.passes > 1;
        let mut pass = 0;
        while pass < sc.passes {
            // Every pass but the last computes into fresh locals; the last one's are the
            // command and the decisions.
            sc.pass = pass;
            sc.previous = std::mem::take(&mut sc.inputs);
            sc.states.clear();
            sc.decisions.clear();
            sc.done.clear();
            sc.guesses = vec![None; sc.circular.len()];
            let start = self.stmts.len();
            for j in 0..model.inputs.len() {
                self.input_at(&mut sc, j, 0)?;
            }
            for &s in &plan.decided {
                let lead = sc.decider[s].map_or(0, |d| d.2);
                self.decision_at(&mut sc, s, lead)?;
            }
            if newton && pass + 1 < sc.passes && !self.newton_step(&mut sc, start) {
                // No tangent for some statement of the chain: start again without Newton.
                newton = false;
                self.stmts.truncate(read_at);
                sc.passes = design.passes.unwrap_or(FIXED_POINT_PASSES);
                sc.inputs.clear();
                sc.newton.clear();
                sc.circular.clear();
                pass = 0;
                continue;
            }
            pass += 1;
        }
        // Each memory entry takes the decision one sample later at the end of the step; those
        // may be recalled values whose entries are new.
        let mut i = 0;
        while i < sc.fifo.len() {
            let (s, a, _) = sc.fifo[i];
            let src = self.decision_at(&mut sc, s, a + 1)?;
            sc.fifo[i].2 = Some(src);
            i += 1;
        }
        let last = sc.ahead.len() + 1;
        self.stmts.insert(
            read_at,
            super::Stmt {
                kind: StmtKind::ReadAhead(sc.ahead.clone()),
                provenance: note(
                    format!(
                        "read the preview z_ref,n+2 … z_ref,n+{last} of the tracked references (λ₁ = {})",
                        st.lambda1
                    ),
                    None,
                ),
            },
        );
        for &s in &plan.decided {
            let now = self.now_local(s);
            self.memory.push(MemorySlot {
                state: s,
                angle: self.is_angle[s],
                now,
                next: now,
            });
        }
        let fifo = sc
            .fifo
            .iter()
            .map(|&(state, ahead, source)| FifoEntry {
                state,
                ahead,
                angle: self.is_angle[state],
                source: source.expect("every entry has a source"),
            })
            .collect();
        Ok((fifo, sc.passes, newton, last))
    }

    /// After a pass whose statements start at `start`: the Newton step on the circular inputs.
    /// With `g` the pass's guesses and `P(g)` the inputs it computed, the tangents `J = ∂P/∂g`
    /// come by forward-mode differentiation of the pass's statements (a `Let` by the symbolic
    /// derivative of its expression, a polar angle and a rotation with offset by their own
    /// rules, a reference bound as the identity: where a bound is active the step is then only
    /// approximate, its fixed point the same); then `(I − J) δ = P(g) − g` is solved by least
    /// squares (in closed form for up to three circular inputs, no step where `I − J` is
    /// singular; minimum norm beyond) and the next pass starts from `g + δ`.
    /// `false` (nothing emitted) when a statement on the chain has no tangent rule.
    fn newton_step(&mut self, sc: &mut Schedule, start: usize) -> bool {
        let n = sc.circular.len();
        let guesses: Vec<Local> = match sc.guesses.iter().copied().collect::<Option<Vec<_>>>() {
            Some(g) if n > 0 => g,
            _ => return false,
        };
        let end = self.stmts.len();
        let zero = self.arena.constant(0.0);
        let one = self.arena.constant(1.0);
        // Per variable, its derivative along each guess.
        let mut tangent: HashMap<VarId, Vec<NodeId>> = HashMap::new();
        for (c, g) in guesses.iter().enumerate() {
            let v = self.locals[g.0 as usize].var;
            tangent.insert(v, (0..n).map(|d| if d == c { one } else { zero }).collect());
        }
        let pass: Vec<super::Stmt> = self.stmts[start..end].to_vec();
        for s in &pass {
            if !self.tangent_of(sc, &s.kind, &mut tangent) {
                self.stmts.truncate(end);
                return false;
            }
        }
        // (I − J) δ = P(g) − g.
        let mut matrix = Vec::with_capacity(n);
        let mut rhs = Vec::with_capacity(n);
        for (a, &(j, k)) in sc.circular.iter().enumerate() {
            let value = sc.inputs[&(j, k)];
            let var = self.locals[value.0 as usize].var;
            let row: Vec<NodeId> = (0..n)
                .map(|b| {
                    let jab = tangent.get(&var).map_or(zero, |t| t[b]);
                    let id = if a == b { one } else { zero };
                    self.arena.sub(id, jab)
                })
                .collect();
            matrix.push(row);
            let (p, g) = (self.node(value), self.node(guesses[a]));
            rhs.push(self.arena.sub(p, g));
        }
        let steps: Vec<Local> = (0..n)
            .map(|c| {
                let (j, k) = sc.circular[c];
                let name = self.model.inputs[j].to_string();
                self.fresh(
                    Role::NewtonStep(c, sc.pass),
                    format!("δ{name}_n+{k} (Newton {})", sc.pass + 1),
                )
            })
            .collect();
        let row = self.model.design.as_ref().map_or(0, |d| d.tracked[0]);
        let prov = |note_text: String| Provenance {
            section: Some(PREDICTIONS),
            ..note(note_text, None)
        };
        let what = format!(
            "Newton step {} on the circular inputs: (I − J) δ = P(g) − g, J the derivative of the pass by its tangents",
            sc.pass + 1
        );
        if n <= 3 {
            // Small systems in closed form, by the same arithmetic in every rendering: δ =
            // adj(A) r · det / (det² + tiny), A⁻¹ r where A is regular and no step (0) where it
            // is singular.
            let (det, adj) = self.adjugate(&matrix);
            let tiny = self.arena.constant(1e-30);
            let d2 = self.arena.mul(det, det);
            let d2 = self.arena.add(d2, tiny);
            let scale = self.arena.div(det, d2);
            let scale = self.tangent_local(sc, scale, steps[0], 0);
            for (c, &step) in steps.iter().enumerate() {
                let mut sum = self.arena.constant(0.0);
                for (k, &r) in rhs.iter().enumerate() {
                    let t = self.arena.mul(adj[c][k], r);
                    sum = self.arena.add(sum, t);
                }
                let expr = self.arena.mul(sum, scale);
                self.push(StmtKind::Let { local: step, expr }, prov(what.clone()));
            }
        } else {
            self.push(
                StmtKind::LeastSquares {
                    unknowns: steps.clone(),
                    matrix,
                    rhs,
                    row,
                },
                prov(what),
            );
        }
        sc.newton.clear();
        for (c, &(j, k)) in sc.circular.clone().iter().enumerate() {
            let name = self.model.inputs[j].to_string();
            let next = self.fresh(
                Role::Guess(j, k, sc.pass + 1),
                format!("{name}_n+{k} (guess {}, Newton)", sc.pass + 2),
            );
            let (g, d) = (self.node(guesses[c]), self.node(steps[c]));
            let expr = self.arena.add(g, d);
            self.push(
                StmtKind::Let { local: next, expr },
                prov(format!(
                    "the guess of `{name}` at n+{k} after the Newton step"
                )),
            );
            sc.newton.insert((j, k), next);
        }
        true
    }

    /// The determinant and the adjugate of a square matrix of at most 3 × 3 expressions.
    fn adjugate(&mut self, m: &[Vec<NodeId>]) -> (NodeId, Vec<Vec<NodeId>>) {
        let n = m.len();
        let one = self.arena.constant(1.0);
        match n {
            1 => (m[0][0], vec![vec![one]]),
            2 => {
                let (a, b, c, d) = (m[0][0], m[0][1], m[1][0], m[1][1]);
                let ad = self.arena.mul(a, d);
                let bc = self.arena.mul(b, c);
                let det = self.arena.sub(ad, bc);
                let (nb, nc) = (self.arena.neg(b), self.arena.neg(c));
                (det, vec![vec![d, nb], vec![nc, a]])
            }
            _ => {
                // Cofactor C_ij = (−1)^(i+j) M_ij; adj = Cᵀ.
                let mut cof = vec![vec![one; 3]; 3];
                for (i, row) in cof.iter_mut().enumerate() {
                    for (j, c) in row.iter_mut().enumerate() {
                        let r: Vec<usize> = (0..3).filter(|&x| x != i).collect();
                        let s: Vec<usize> = (0..3).filter(|&x| x != j).collect();
                        let p = self.arena.mul(m[r[0]][s[0]], m[r[1]][s[1]]);
                        let q = self.arena.mul(m[r[0]][s[1]], m[r[1]][s[0]]);
                        let minor = self.arena.sub(p, q);
                        *c = if (i + j) % 2 == 0 {
                            minor
                        } else {
                            self.arena.neg(minor)
                        };
                    }
                }
                let mut det = self.arena.constant(0.0);
                for j in 0..3 {
                    let t = self.arena.mul(m[0][j], cof[0][j]);
                    det = self.arena.add(det, t);
                }
                let adj = (0..3)
                    .map(|i| (0..3).map(|j| cof[j][i]).collect())
                    .collect();
                (det, adj)
            }
        }
    }

    /// Adds the tangents of the locals `kind` defines to `tangent` (and emits their `Let`s);
    /// `false` when it reads a variable with a tangent and has no tangent rule.
    fn tangent_of(
        &mut self,
        sc: &mut Schedule,
        kind: &StmtKind,
        tangent: &mut HashMap<VarId, Vec<NodeId>>,
    ) -> bool {
        let n = sc.circular.len();
        let var = |lw: &Self, l: Local| lw.locals[l.0 as usize].var;
        let moving = |lw: &Self, e: NodeId, t: &HashMap<VarId, Vec<NodeId>>| {
            lw.arena.vars_of(e).into_iter().any(|v| t.contains_key(&v))
        };
        match kind {
            StmtKind::Let { local, expr } => {
                if !moving(self, *expr, tangent) {
                    return true;
                }
                // Each moving variable's partial derivative, with its tangents.
                let partials: Vec<(NodeId, Vec<NodeId>)> = self
                    .arena
                    .vars_of(*expr)
                    .into_iter()
                    .filter_map(|v| {
                        let t = tangent.get(&v)?.clone();
                        Some((self.arena.derivative(*expr, v), t))
                    })
                    .collect();
                let mut out = Vec::with_capacity(n);
                for c in 0..n {
                    let mut sum = self.arena.constant(0.0);
                    for (de, t) in &partials {
                        if self.arena.as_const(t[c]) == Some(0.0) {
                            continue;
                        }
                        let term = self.arena.mul(*de, t[c]);
                        sum = self.arena.add(sum, term);
                    }
                    out.push(self.tangent_local(sc, sum, *local, c));
                }
                tangent.insert(var(self, *local), out);
                true
            }
            StmtKind::RotationOffset {
                angle,
                magnitude,
                p1,
                p2,
                lateral,
                ..
            } => {
                let ins = [*p1, *p2, *lateral].map(|l| tangent.get(&var(self, l)).cloned());
                if ins.iter().all(Option::is_none) {
                    return true;
                }
                let zero = self.arena.constant(0.0);
                let d = |i: usize, c: usize| ins[i].as_ref().map_or(zero, |t| t[c]);
                let (a, b, w, m) = (
                    self.node(*p1),
                    self.node(*p2),
                    self.node(*lateral),
                    self.node(*magnitude),
                );
                // |p|² (+ a tiny, so that p = 0 gives 0 and not NaN), and m / (m² + tiny),
                // which is 1/m on the exact branch and 0 on the least-squares one (m = 0).
                let tiny = self.arena.constant(1e-30);
                let (a2, b2) = (self.arena.mul(a, a), self.arena.mul(b, b));
                let r2 = self.arena.add(a2, b2);
                let r2 = self.arena.add(r2, tiny);
                let m2 = self.arena.mul(m, m);
                let m2 = self.arena.add(m2, tiny);
                let inv_m = self.arena.div(m, m2);
                let (mut dm, mut da) = (Vec::new(), Vec::new());
                for c in 0..n {
                    let (da1, db1, dw1) = (d(0, c), d(1, c), d(2, c));
                    // dm = (p1 dp1 + p2 dp2 − w dw) / m
                    let t1 = self.arena.mul(a, da1);
                    let t2 = self.arena.mul(b, db1);
                    let t3 = self.arena.mul(w, dw1);
                    let s12 = self.arena.add(t1, t2);
                    let num = self.arena.sub(s12, t3);
                    let dmc = self.arena.mul(num, inv_m);
                    let dmc = self.tangent_local(sc, dmc, *magnitude, c);
                    // dangle = (p1 dp2 − p2 dp1)/|p|² − (m dw − w dm)/|p|²  (w² + m² = |p|²)
                    let u1 = self.arena.mul(a, db1);
                    let u2 = self.arena.mul(b, da1);
                    let turn = self.arena.sub(u1, u2);
                    let v1 = self.arena.mul(m, dw1);
                    let v2 = self.arena.mul(w, dmc);
                    let off = self.arena.sub(v1, v2);
                    let diff = self.arena.sub(turn, off);
                    let dac = self.arena.div(diff, r2);
                    da.push(self.tangent_local(sc, dac, *angle, c));
                    dm.push(dmc);
                }
                tangent.insert(var(self, *magnitude), dm);
                tangent.insert(var(self, *angle), da);
                true
            }
            StmtKind::PolarAngle { local, p1, p2, .. } => {
                let ins = [*p1, *p2].map(|l| tangent.get(&var(self, l)).cloned());
                if ins.iter().all(Option::is_none) {
                    return true;
                }
                let zero = self.arena.constant(0.0);
                let (a, b) = (self.node(*p1), self.node(*p2));
                let tiny = self.arena.constant(1e-30);
                let (a2, b2) = (self.arena.mul(a, a), self.arena.mul(b, b));
                let r2 = self.arena.add(a2, b2);
                let r2 = self.arena.add(r2, tiny);
                let mut out = Vec::new();
                for c in 0..n {
                    let da1 = ins[0].as_ref().map_or(zero, |t| t[c]);
                    let db1 = ins[1].as_ref().map_or(zero, |t| t[c]);
                    let u1 = self.arena.mul(a, db1);
                    let u2 = self.arena.mul(b, da1);
                    let turn = self.arena.sub(u1, u2);
                    let e = self.arena.div(turn, r2);
                    out.push(self.tangent_local(sc, e, *local, c));
                }
                tangent.insert(var(self, *local), out);
                true
            }
            // A bound is taken as the identity (exact while it is not active).
            // A quotient is the division while its pivot is usable; its fallback is held.
            StmtKind::Divide {
                local, num, den, ..
            } => {
                let d = self.node(*den);
                let expr = self.arena.div(*num, d);
                let as_let = StmtKind::Let {
                    local: *local,
                    expr,
                };
                self.tangent_of(sc, &as_let, tangent)
            }
            // So is a singular block's fallback (exact while the determinant is usable).
            StmtKind::Bound { .. } | StmtKind::SingularBlock { .. } => true,
            other => {
                let mut read: Vec<VarId> = super::read_exprs(other)
                    .into_iter()
                    .flat_map(|e| self.arena.vars_of(e))
                    .collect();
                read.extend(
                    stmt_locals(other)
                        .into_iter()
                        .map(|l| self.locals[l.0 as usize].var),
                );
                !read.iter().any(|v| tangent.contains_key(v))
            }
        }
    }

    /// A tangent as a node: a constant or a variable as it is, anything else bound to a new
    /// local `d<of>/dg_c`.
    fn tangent_local(&mut self, sc: &mut Schedule, e: NodeId, of: Local, c: usize) -> NodeId {
        if matches!(
            self.arena.node(e),
            crate::expr::Node::Const(_) | crate::expr::Node::Var(_)
        ) {
            return e;
        }
        let (j, k) = sc.circular[c];
        let name = format!(
            "d[{}]/d[{}_n+{k} (guess {})]",
            self.arena.var_name(self.locals[of.0 as usize].var),
            self.model.inputs[j],
            sc.pass + 1
        );
        let l = self.fresh(Role::Tangent(sc.tangents), name);
        sc.tangents += 1;
        self.push(
            StmtKind::Let { local: l, expr: e },
            Provenance {
                section: Some(PREDICTIONS),
                ..note(
                    "tangent of the pass (forward-mode derivative along a guess)",
                    None,
                )
            },
        );
        self.node(l)
    }

    /// Marks `key` as being computed; `Ok(false)` when it already is computed, an error when it
    /// depends on itself.
    fn enter(&self, sc: &mut Schedule, key: Key) -> Result<bool, AnalysisError> {
        if sc.done.contains(&key) {
            return Ok(false);
        }
        if let Some(pos) = sc.busy.iter().position(|k| *k == key) {
            let chain: Vec<String> = sc.busy[pos..]
                .iter()
                .chain(std::iter::once(&key))
                .map(|k| self.describe(*k))
                .collect();
            let row = sc.busy[pos..]
                .iter()
                .find_map(|k| match *k {
                    Key::State(i, _) => Some(i),
                    Key::Block(l, b, ..) => self.plan.levels[l].blocks[b].rows.first().copied(),
                })
                .unwrap_or(0);
            return Err(AnalysisError::NoPredictive {
                row,
                reason: format!("a circular prediction: {}", chain.join(" needs ")),
            });
        }
        sc.busy.push(key);
        Ok(true)
    }

    fn leave(sc: &mut Schedule, key: Key) {
        sc.busy.retain(|k| *k != key);
        sc.done.insert(key);
    }

    fn describe(&self, key: Key) -> String {
        match key {
            Key::State(i, k) => format!("the prediction of `{}` at n+{k}", self.state_name(i)),
            Key::Block(l, b, k, all) => {
                let rows: Vec<String> = self.plan.levels[l].blocks[b]
                    .rows
                    .iter()
                    .map(|&r| format!("der({})", self.state_name(r)))
                    .collect();
                format!(
                    "the {} of the block of {} at n+{k}",
                    if all { "solution" } else { "input law" },
                    rows.join(", ")
                )
            }
        }
    }

    /// `x̂_i,n+k`: the measured state for `k = 0`, else one Euler step of the model from the
    /// predictions at `n + k − 1` with the inputs planned for that sample.
    fn state_at(&mut self, sc: &mut Schedule, i: usize, k: usize) -> Result<Local, AnalysisError> {
        if k == 0 {
            return Ok(self.get(Role::State(i)));
        }
        if let Some(&l) = sc.states.get(&(i, k)) {
            return Ok(l);
        }
        let key = Key::State(i, k);
        self.enter(sc, key)?;
        let rhs = self.model.rhs[i];
        let map = self.bind_vars(sc, &self.arena.vars_of(rhs), k - 1, &[], &[])?;
        let e = self.arena.substitute(rhs, &|v| map.get(&v).copied());
        let prev = self.state_at(sc, i, k - 1)?;
        let t = self.node(self.get(Role::Period));
        let step = self.arena.mul(t, e);
        let prev = self.node(prev);
        let expr = self.arena.add(prev, step);
        let name = self.state_name(i);
        let l = self.local(Role::Predicted(i, k), format!("{name}^_n+{k}"));
        self.push(
            StmtKind::Let { local: l, expr },
            Provenance {
                section: Some(PREDICTIONS),
                ..note(
                    format!(
                        "prediction of `{name}` at n+{k}: one Euler step of the model with the inputs the design plans"
                    ),
                    None,
                )
            },
        );
        sc.states.insert((i, k), l);
        Self::leave(sc, key);
        Ok(l)
    }

    /// The expressions standing for `vars` at sample `n + k`: states by their predictions, inputs
    /// by their laws (except `free_inputs`, left as they are), decided references by the
    /// decisions for `n + k`; `keep` states are left as they are (a block's own unknowns).
    fn bind_vars(
        &mut self,
        sc: &mut Schedule,
        vars: &[VarId],
        k: usize,
        keep: &[usize],
        free_inputs: &[usize],
    ) -> Result<HashMap<VarId, NodeId>, AnalysisError> {
        let m = self.model;
        let mut map = HashMap::new();
        for &v in vars {
            if let Some(q) = m.state_vars.iter().position(|&w| w == v) {
                if !keep.contains(&q) {
                    let l = self.state_at(sc, q, k)?;
                    map.insert(v, self.node(l));
                }
            } else if let Some(j) = m.input_vars.iter().position(|&w| w == v) {
                if !free_inputs.contains(&j) {
                    let l = self.input_at(sc, j, k)?;
                    map.insert(v, self.node(l));
                }
            } else if let Some(&(i, _)) = self.plan.reference_vars.iter().find(|r| r.1 == v) {
                let l = self.decision_at(sc, i, k)?;
                map.insert(v, self.node(l));
            }
        }
        Ok(map)
    }

    /// `u_j,n+k`: the command for `k = 0`, else the input law the step plans for that sample.
    fn input_at(&mut self, sc: &mut Schedule, j: usize, k: usize) -> Result<Local, AnalysisError> {
        if let Some(&l) = sc.inputs.get(&(j, k)) {
            return Ok(l);
        }
        let (l, b) = sc.input_block[j].expect("every input is an unknown of a block");
        let mixed = self.plan.levels[l].blocks[b]
            .unknowns
            .iter()
            .any(|u| matches!(u, Unknown::Sacrificed(_)));
        // An input that depends on itself (a circular prediction): this pass's guess, the last
        // Newton step's, else the previous pass's value, or for the first pass the previous
        // command.
        if sc.passes > 1 && sc.busy.contains(&Key::Block(l, b, k, !mixed)) {
            let c = match sc.circular.iter().position(|&x| x == (j, k)) {
                Some(c) => c,
                None => {
                    sc.circular.push((j, k));
                    sc.guesses.push(None);
                    sc.circular.len() - 1
                }
            };
            if let Some(g) = sc.guesses[c] {
                return Ok(g);
            }
            // After a Newton step its result is the guess (a local of its own already).
            if let Some(&u) = sc.newton.get(&(j, k)) {
                sc.guesses[c] = Some(u);
                return Ok(u);
            }
            let source = if let Some(&u) = sc.previous.get(&(j, k)) {
                u
            } else {
                if !self.by_role.contains_key(&Role::PresentInput(j)) {
                    self.present_inputs(false);
                }
                self.get(Role::PresentInput(j))
            };
            // A local of its own per circular input and pass: the seed of the pass's tangents.
            let name = self.model.inputs[j].to_string();
            let g = self.fresh(
                Role::Guess(j, k, sc.pass),
                format!("{name}_n+{k} (guess {})", sc.pass + 1),
            );
            let expr = self.node(source);
            self.push(
                StmtKind::Let { local: g, expr },
                Provenance {
                    section: Some(PREDICTIONS),
                    ..note(
                        format!(
                            "pass {} of {} starts from this guess of `{name}` at n+{k} ({})",
                            sc.pass + 1,
                            sc.passes,
                            if sc.pass == 0 {
                                "the previous command"
                            } else {
                                "the previous pass"
                            }
                        ),
                        None,
                    )
                },
            );
            sc.guesses[c] = Some(g);
            return Ok(g);
        }
        if mixed {
            self.input_law(sc, l, b, k)?;
        } else {
            self.instance(sc, l, b, k)?;
        }
        Ok(sc.inputs[&(j, k)])
    }

    /// `z̄_ez,i,n+k`: decided this step when `k` is its decider's lead, else recalled.
    fn decision_at(
        &mut self,
        sc: &mut Schedule,
        i: usize,
        k: usize,
    ) -> Result<Local, AnalysisError> {
        if let Some(&l) = sc
            .decisions
            .get(&(i, k))
            .or_else(|| sc.recalled.get(&(i, k)))
        {
            return Ok(l);
        }
        let (l, b, lead) = sc.decider[i].expect("a decided state has a decider");
        if k >= lead {
            // This step's decision, or a later step's planned now: the decider solved at that
            // sample.
            self.instance(sc, l, b, k)?;
            return Ok(sc.decisions[&(i, k)]);
        }
        // A past decision depends on nothing this step computes.
        let name = self.state_name(i);
        let local = self.local(Role::Recalled(i, k), format!("{name}_ez,n+{k}"));
        let measured = self.get(Role::State(i));
        let entry = sc.fifo.len();
        sc.fifo.push((i, k, None));
        self.push(
            StmtKind::Recall {
                local,
                measured,
                entry,
                angle: self.is_angle[i],
            },
            Provenance {
                section: Some(PREDICTIONS),
                ..note(
                    format!(
                        "`{name}_ez` for n+{k}, decided {} step{} ago (the measured `{name}` until then)",
                        lead - k,
                        if lead - k == 1 { "" } else { "s" }
                    ),
                    None,
                )
            },
        );
        sc.recalled.insert((i, k), local);
        Ok(local)
    }

    /// `z_ref,n+k` of tracked position `pos` (the preview extended to `k` if need be).
    fn reference_at(&mut self, sc: &mut Schedule, pos: usize, k: usize) -> NodeId {
        let design = self.model.design.as_ref().expect("lowering needs a design");
        while sc.ahead.len() + 1 < k {
            let j = sc.ahead.len() + 2;
            let row: Vec<Local> = design
                .tracked
                .iter()
                .enumerate()
                .map(|(pos, &t)| {
                    let name = format!("{}_ref,n+{j}", self.state_name(t));
                    self.local(Role::Ahead(pos, j), name)
                })
                .collect();
            sc.ahead.push(row);
        }
        let l = match k {
            0 => self.get(Role::RefNow(pos)),
            1 => self.get(Role::RefNext(pos)),
            _ => sc.ahead[k - 2][pos],
        };
        self.node(l)
    }

    /// The target `b` of the row of state `p` solved at `n + m`: the Euler rule's, aiming at
    /// `n + m + 1` from the prediction at `n + m`.
    fn target_at(
        &mut self,
        sc: &mut Schedule,
        lv: usize,
        p: usize,
        m: usize,
    ) -> Result<NodeId, AnalysisError> {
        let design = self.model.design.as_ref().expect("lowering needs a design");
        let (now, next) = match design.tracked.iter().position(|&t| t == p) {
            Some(pos) => (
                self.reference_at(sc, pos, m),
                self.reference_at(sc, pos, m + 1),
            ),
            None => {
                let now = self.decision_at(sc, p, m)?;
                let next = self.decision_at(sc, p, m + 1)?;
                (self.node(now), self.node(next))
            }
        };
        let measured = self.state_at(sc, p, m)?;
        let vars = RowVars {
            measured: self.node(measured),
            now,
            next,
            rate: None,
            reference_rate: None,
            gain: self.node(self.get(Role::Gain(p))),
            period: self.node(self.get(Role::Period)),
        };
        let expr = (self.rule.target)(&mut self.arena, &vars);
        let name = self.state_name(p);
        let b = self.local(Role::Target(p), format!("b_{name},n+{m}"));
        let node = self.node(b);
        self.push(
            StmtKind::Let { local: b, expr },
            at(
                lv,
                None,
                format!(
                    "target of row der({name}) at n+{m} (aims at n+{}), {}",
                    m + 1,
                    self.rule.name
                ),
                Some(self.rule.equation),
            ),
        );
        Ok(node)
    }

    /// Puts back the locals of roles an instance took over (or forgets those it created).
    fn restore(&mut self, saved: impl IntoIterator<Item = (Role, Option<Local>)>) {
        for (role, prev) in saved {
            match prev {
                Some(p) => self.by_role.insert(role, p),
                None => self.by_role.remove(&role),
            };
        }
    }

    /// A fresh instance number for the locals of one block solved at one sample.
    fn next_stage(sc: &mut Schedule) -> u32 {
        sc.stages += 1;
        sc.stages
    }

    /// Block `(l, b)` solved for all its unknowns at `n + m` by its own pattern, at the predicted
    /// state: its decisions (when `m` is its lead) or, for a block of inputs alone, the input law
    /// for that sample (the command for `m = 0`).
    fn instance(
        &mut self,
        sc: &mut Schedule,
        l: usize,
        b: usize,
        m: usize,
    ) -> Result<(), AnalysisError> {
        let key = Key::Block(l, b, m, true);
        if !self.enter(sc, key)? {
            return Ok(());
        }
        let block: Block = self.plan.levels[l].blocks[b].clone();
        let lead = sc.leads[l][b];
        let (sac, inp) = split(&block);
        debug_assert!(
            sac.is_empty() || m >= lead,
            "decisions are made at the lead"
        );
        // Solved later than its lead: the decisions a later step will make, planned now; or an
        // earlier pass than the last: into fresh locals too.
        let last = sc.pass + 1 == sc.passes;
        let future = !sac.is_empty() && (m > lead || !last);
        let mut b_node = HashMap::new();
        for &r in &block.rows {
            let t = self.target_at(sc, l + 1, r, m)?;
            b_node.insert(r, t);
        }
        let mut vars: Vec<VarId> = Vec::new();
        for e in block.solution.exprs() {
            vars.extend(self.arena.vars_of(e));
        }
        vars.sort();
        vars.dedup();
        let mut map = self.bind_vars(sc, &vars, m, &sac, &inp)?;
        // Branches and numeric starts nearest the previous decision.
        let mut near = Vec::new();
        for &s in &sac {
            let prev = if m > 0 {
                self.decision_at(sc, s, m - 1)?
            } else {
                self.get(Role::State(s))
            };
            near.push((s, prev));
        }
        let stage = Self::next_stage(sc);
        let saved: Vec<(Role, Option<Local>)> = sac
            .iter()
            .map(|&s| Role::State(s))
            .chain(inp.iter().map(|&j| Role::Input(j)))
            .chain(
                sac.iter()
                    .filter(|_| future)
                    .map(|&s| Role::SacrificedNow(s)),
            )
            .map(|r| (r, self.by_role.get(&r).copied()))
            .collect();
        for &(s, prev) in &near {
            self.by_role.insert(Role::State(s), prev);
        }
        self.stage = stage;
        if future {
            for &s in &sac {
                let name = format!("{}_ez,n+{m}", self.state_name(s));
                self.local(Role::SacrificedNow(s), name);
            }
        }
        for &j in &inp {
            let u = if m == 0 && sac.is_empty() && last {
                self.unknown_local(Unknown::Input(j))
            } else {
                let name = format!("{}_n+{m}", self.model.inputs[j]);
                self.local(Role::Input(j), name)
            };
            map.insert(self.model.input_vars[j], self.node(u));
            if sac.is_empty() {
                sc.inputs.insert((j, m), u);
            }
        }
        let mapped = Block {
            solution: block
                .solution
                .map_exprs(&mut |e| self.arena.substitute(e, &|v| map.get(&v).copied())),
            ..block.clone()
        };
        let before = self.stmts.len();
        self.block(l + 1, b, &mapped, &b_node);
        if !sac.is_empty() {
            self.bound_references(l + 1, b, &mapped, &b_node);
        }
        for s in &mut self.stmts[before..] {
            s.provenance.note = format!(
                "{} (solved at n+{m}, aiming at n+{})",
                s.provenance.note,
                m + 1
            );
        }
        self.stage = 0;
        for &s in &sac {
            sc.decisions.insert((s, m), self.now_local(s));
        }
        // The command's locals stay (the program's exit reads them).
        let keep_command = m == 0 && sac.is_empty() && last;
        self.restore(
            saved
                .into_iter()
                .filter(|(role, _)| !(keep_command && matches!(role, Role::Input(_)))),
        );
        Self::leave(sc, key);
        Ok(())
    }

    /// The input law at `n + k` of block `(l, b)`, which decides inputs and slower sacrificed
    /// states: the least-squares solution of its rows over its inputs alone, at the predicted
    /// state (its sacrificed unknowns at their predicted values).
    fn input_law(
        &mut self,
        sc: &mut Schedule,
        l: usize,
        b: usize,
        k: usize,
    ) -> Result<(), AnalysisError> {
        let key = Key::Block(l, b, k, false);
        if !self.enter(sc, key)? {
            return Ok(());
        }
        let block: Block = self.plan.levels[l].blocks[b].clone();
        let (_, inp) = split(&block);
        let mut b_node = HashMap::new();
        for &r in &block.rows {
            let t = self.target_at(sc, l + 1, r, k)?;
            b_node.insert(r, t);
        }
        let m = self.model;
        let mut matrix = Vec::with_capacity(block.rows.len());
        let mut rhs = Vec::with_capacity(block.rows.len());
        for &r in &block.rows {
            let e = m.rhs[r];
            let map = self.bind_vars(sc, &self.arena.vars_of(e), k, &[], &inp)?;
            let zero = self.arena.constant(0.0);
            let sub = |lw: &mut Self, x: NodeId| {
                lw.arena.substitute(x, &|v| {
                    map.get(&v)
                        .copied()
                        .or_else(|| inp.iter().any(|&j| m.input_vars[j] == v).then_some(zero))
                })
            };
            let mut row = Vec::with_capacity(inp.len());
            for &j in &inp {
                let d = self.arena.derivative(e, m.input_vars[j]);
                row.push(sub(self, d));
            }
            let d = sub(self, e);
            rhs.push(self.arena.sub(b_node[&r], d));
            matrix.push(row);
        }
        self.stage = Self::next_stage(sc);
        let last = sc.pass + 1 == sc.passes;
        let unknowns: Vec<Local> = inp
            .iter()
            .map(|&j| {
                // The command itself, or a planned input no later statement looks up by role.
                let u = if k == 0 && last {
                    self.unknown_local(Unknown::Input(j))
                } else {
                    let name = format!("{}_n+{k}", m.inputs[j]);
                    self.fresh(Role::Input(j), name)
                };
                sc.inputs.insert((j, k), u);
                u
            })
            .collect();
        self.push(
            StmtKind::LeastSquares {
                unknowns,
                matrix,
                rhs,
                row: block.rows[0],
            },
            at(
                l + 1,
                Some(b + 1),
                format!(
                    "input law at n+{k}: least squares over the block's inputs, its slower unknowns at their predicted values (aiming at n+{})",
                    k + 1
                ),
                None,
            ),
        );
        self.stage = 0;
        Self::leave(sc, key);
        Ok(())
    }
}

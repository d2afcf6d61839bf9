//! Lowering: a derived [`Plan`] plus the declared discretisation become one [`Program`], the
//! ordered list of typed statements that one controller step executes.
//!
//! Every output renders this one program: tokens for the macro ([`crate::emit`](mod@crate::emit)), text for
//! `labc derive` ([`crate::explain`]) and formatted source ([`crate::generate_source`]). A statement knows
//! where it comes from ([`Provenance`]: level, block, pattern, the paper's equation), and the
//! controller's memory is declared by the program ([`Program::memory`]), not by the renderers.
//!
//! Generated locals are [`Local`]s: numbered, with a role. Renderers name them from the role and
//! the index alone (`x0`, `b2`, `t5`, …), never from a user's name, so no user name can collide
//! with them.
//!
//! Shared sub-expressions are found once, here: any non-trivial node used by more than one
//! statement (or twice in one) becomes a [`StmtKind::Let`] of a temporary, placed before its first
//! use, and later expressions refer to the temporary.

use crate::analysis::{AnalysisError, Block, Level, Plan, ScalarFunc, Solution, Unknown};
use crate::discretize::{self, RowVars, Rule, Timing};
use crate::expr::{Arena, Func, Node, NodeId, VarId};
use crate::model::{LeastSquaresAt, Model};
use std::collections::{HashMap, HashSet};

mod blocks;
mod passes;
mod predictive;
mod program;
use passes::share_subexpressions;
pub(crate) use passes::use_counts;
pub use passes::SPLIT_HEIGHT;
pub use predictive::{FIXED_POINT_PASSES, NEWTON_PASSES};
pub use program::{
    FifoEntry, Local, LocalInfo, MemorySlot, Program, Provenance, Role, Stmt, StmtKind,
};

/// The angle's state, the rows, `d`, `Mᵀ` and `c` of a polar pair or rotation with offset.
type PairParts = (usize, [usize; 2], [NodeId; 2], [[f64; 2]; 2], NodeId);

struct Lowering<'a> {
    model: &'a Model,
    plan: &'a Plan,
    arena: Arena,
    locals: Vec<LocalInfo>,
    operands: HashMap<VarId, Local>,
    stmts: Vec<Stmt>,
    /// Every local but the temporaries, by role.
    by_role: HashMap<Role, Local>,
    memory: Vec<MemorySlot>,
    /// The size of the warm-start memory so far.
    warm: usize,
    /// `U_n+1` per tracked state, when the design has integral action.
    integrators: Vec<Local>,
    /// Which sacrificed states are decided as the angle of a polar pair.
    is_angle: Vec<bool>,
    /// The discretisation rule.
    rule: &'static Rule,
    /// Chord-of-an-arc pairs whose speed waits for their angle's row.
    pending_chords: Vec<PendingChord>,
    /// Whether decided references' rates come by the chain rule (continuous time).
    analytic: bool,
    /// The first reason the program cannot be lowered (an analytic rate with no derivative).
    error: Option<AnalysisError>,
    /// The block instance being lowered (see [`LocalInfo::stage`]).
    stage: u32,
}

/// A divisor of a block's closed form ([`Lowering::pivot`]).
#[derive(Clone, Copy)]
enum Pivot {
    /// A constant (the analysis chose it nonzero): a plain division.
    Const(NodeId),
    /// The local holding the pivot of the row, guarded at every division.
    Guarded(Local, usize),
}

/// `h(s)` in the arena: the function a scalar block inverts, applied forward.
fn forward(arena: &mut Arena, func: ScalarFunc, s: NodeId) -> NodeId {
    let f = match func {
        ScalarFunc::Tan => Func::Tan,
        ScalarFunc::Atan => Func::Atan,
        ScalarFunc::Sin => Func::Sin,
        ScalarFunc::Asin => Func::Asin,
        ScalarFunc::Exp => Func::Exp,
        ScalarFunc::Ln => Func::Ln,
        ScalarFunc::Sinh => Func::Sinh,
        ScalarFunc::Tanh => Func::Tanh,
        ScalarFunc::OddPower(n) => return arena.powi(s, n),
    };
    arena.call(f, s)
}

/// The name of the polar-pair pattern under the exact map.
pub const CHORD: &str = "chord of an arc";

/// A chord-of-an-arc pair whose angle is decided and whose speed is not yet: the speed needs the
/// turn, which the angle's own row (in the next level) decides.
struct PendingChord {
    angle: usize,
    speed: Unknown,
    p: [Local; 2],
}

impl Lowering<'_> {
    /// A new local of `role`, the one later statements find by that role.
    fn local(&mut self, role: Role, display: String) -> Local {
        let l = self.fresh(role, display);
        self.by_role.insert(role, l);
        l
    }

    /// A new local of `role` that does not replace the one found by that role (a predictive
    /// design's planned values).
    fn fresh(&mut self, role: Role, display: String) -> Local {
        let var = self.arena.new_var(display);
        let l = Local(self.locals.len() as u32);
        self.locals.push(LocalInfo {
            role,
            var,
            stage: self.stage,
        });
        self.operands.insert(var, l);
        l
    }

    fn node(&mut self, l: Local) -> NodeId {
        let v = self.locals[l.0 as usize].var;
        self.arena.var(v)
    }

    fn push(&mut self, kind: StmtKind, provenance: Provenance) {
        self.stmts.push(Stmt { kind, provenance });
    }

    /// The local of a role created earlier (a lowering bug otherwise).
    fn get(&self, role: Role) -> Local {
        match self.by_role.get(&role) {
            Some(&l) => l,
            None => panic!("no local for {role:?} yet"),
        }
    }

    fn state_name(&self, i: usize) -> String {
        self.model.states[i].to_string()
    }

    /// The memory slot of a decided sacrificed state (its position in decision order).
    fn slot(&self, i: usize) -> usize {
        match self.plan.decided.iter().position(|&d| d == i) {
            Some(s) => s,
            None => panic!("state {i} is not decided"),
        }
    }

    /// The local an unknown is solved into (created on first use).
    fn unknown_local(&mut self, u: Unknown) -> Local {
        match u {
            Unknown::Input(j) => {
                let role = if self.plan.inputs.is_some() {
                    Role::Combination(j)
                } else {
                    Role::Input(j)
                };
                if let Some(&l) = self.by_role.get(&role) {
                    return l;
                }
                let l = self.local(role, self.model.inputs[j].to_string());
                // Rows of later levels refer to the solved input through its model variable.
                self.operands.insert(self.model.input_vars[j], l);
                l
            }
            Unknown::Sacrificed(i) => self.now_local(i),
        }
    }

    fn now_local(&mut self, i: usize) -> Local {
        if let Some(&l) = self.by_role.get(&Role::SacrificedNow(i)) {
            return l;
        }
        self.local(Role::SacrificedNow(i), format!("{}_ez", self.state_name(i)))
    }

    /// Reads the measured state, the tracked references (and their accelerations when `accel`)
    /// and the period.
    fn entry(&mut self, rates: bool, accel: bool) {
        let m = self.model;
        let design = m.design.as_ref().expect("lowering needs a design");
        let states: Vec<Local> = (0..m.states.len())
            .map(|i| {
                let l = self.local(Role::State(i), self.state_name(i));
                self.operands.insert(m.state_vars[i], l);
                l
            })
            .collect();
        self.push(
            StmtKind::ReadState(states),
            note("read the measured state x_n", None),
        );
        let mut now = Vec::new();
        let mut next = Vec::new();
        for (pos, &t) in design.tracked.iter().enumerate() {
            let s = self.state_name(t);
            now.push(self.local(Role::RefNow(pos), format!("{s}_ref,n")));
            let second = if rates {
                format!("d{s}_ref,n")
            } else {
                format!("{s}_ref,n+1")
            };
            next.push(self.local(Role::RefNext(pos), second));
        }
        let what = if rates {
            "read the tracked references z_ref,n and their rates"
        } else {
            "read the tracked references z_ref,n and z_ref,n+1"
        };
        let accel: Vec<Local> = if accel {
            design
                .tracked
                .iter()
                .enumerate()
                .map(|(pos, &t)| {
                    let s = self.state_name(t);
                    self.local(Role::RefAccel(pos), format!("dd{s}_ref,n"))
                })
                .collect()
        } else {
            Vec::new()
        };
        self.push(
            StmtKind::ReadReferences {
                now,
                next,
                rates,
                accel,
            },
            note(what, None),
        );
        let period = self.local(Role::Period, "T".into());
        self.push(StmtKind::Period(period), note("the sampling period", None));
        // The references decided inside a level are arena variables of the analysis.
        for &(i, v) in &self.plan.reference_vars {
            let l = self.now_local(i);
            self.operands.insert(v, l);
        }
    }

    /// Binds the gains: the tracked states, then the decided sacrificed states.
    fn gains(&mut self, gain_states: &[usize]) {
        for &i in gain_states {
            let l = self.local(Role::Gain(i), format!("k_{}", self.state_name(i)));
            self.push(
                StmtKind::Gain { local: l, state: i },
                note(format!("gain of `{}`", self.state_name(i)), Some("(21)")),
            );
        }
    }

    /// The present inputs `u_n` the rule's targets need.
    fn present_inputs(&mut self, measured: bool) {
        let plan = self.plan;
        let declared = plan
            .inputs
            .as_ref()
            .map_or(&self.model.inputs, |c| &c.declared);
        let locals: Vec<Local> = (0..declared.len())
            .map(|j| {
                let name = format!("{}_n", declared[j]);
                self.local(Role::PresentInput(j), name)
            })
            .collect();
        self.push(
            StmtKind::PresentInputs {
                locals: locals.clone(),
                measured,
            },
            note("the present inputs u_n", Some("(31)")),
        );
        if let Some(change) = &plan.inputs {
            for (k, coefs) in change.forward.iter().enumerate() {
                let terms: Vec<(NodeId, NodeId)> = coefs
                    .iter()
                    .zip(&locals)
                    .map(|(&c, &l)| (c, self.node(l)))
                    .collect();
                let expr = self.linear_combination(&terms);
                let name = format!("{}_n", self.model.inputs[k]);
                let local = self.local(Role::PresentCombination(k), name);
                self.push(
                    StmtKind::Let { local, expr },
                    note(
                        format!("the combined input `{}` at present", self.model.inputs[k]),
                        None,
                    ),
                );
            }
        }
    }

    /// `Σ c_k x_k`, the terms with a zero coefficient left out.
    fn linear_combination(&mut self, terms: &[(NodeId, NodeId)]) -> NodeId {
        let mut sum = self.arena.constant(0.0);
        for &(c, x) in terms {
            match self.arena.as_const(c) {
                Some(v) if v < 0.0 => {
                    let m = self.arena.constant(-v);
                    let t = self.arena.mul(m, x);
                    sum = self.arena.sub(sum, t);
                }
                _ => {
                    let t = self.arena.mul(c, x);
                    sum = self.arena.add(sum, t);
                }
            }
        }
        sum
    }

    /// Integral action, paper eq. (37): per tracked state and order `j` its gain `K_j` and the
    /// updated sum `U^(j)_n+1`; the row's target then aims at `z_ref,n+1 + Σ_j K_j U^(j)_n+1`.
    fn integral_action(&mut self, order: usize) {
        let design = self.model.design.as_ref().expect("lowering needs a design");
        for (pos, &t) in design.tracked.iter().enumerate() {
            let name = self.state_name(t);
            let r = self.node(self.get(Role::RefNow(pos)));
            let x = self.node(self.get(Role::State(t)));
            let error = self.arena.sub(r, x);
            for j in 1..=order {
                let suffix = if j == 1 { String::new() } else { j.to_string() };
                let ki = self.local(Role::IntegralGain(pos, j), format!("ki{suffix}_{name}"));
                self.push(
                    StmtKind::IntegralGain {
                        local: ki,
                        pos,
                        order: j,
                    },
                    note(
                        format!("integral gain of order {j} of `{name}`"),
                        Some("(37)"),
                    ),
                );
                let u = self.local(Role::Integral(pos, j), format!("U{suffix}_{name}"));
                let slot = pos * order + j - 1;
                self.push(
                    StmtKind::Integrate {
                        local: u,
                        error,
                        slot,
                        lower: (j > 1).then(|| slot - 1),
                    },
                    note(
                        format!("integral of order {j} of the error of `{name}`"),
                        Some("(37)"),
                    ),
                );
                self.integrators.push(u);
            }
        }
    }

    /// The target `b` of every row of a level, for the discretisation rule.
    fn row_targets(&mut self, lv: usize, level: &Level, rule: &Rule) -> HashMap<usize, NodeId> {
        let design = self.model.design.as_ref().expect("lowering needs a design");
        let mut b_node = HashMap::new();
        for &r in level.blocks.iter().flat_map(|b| &b.rows) {
            let (now, next) = match design.tracked.iter().position(|&t| t == r) {
                Some(pos) => {
                    let next = self.node(self.get(Role::RefNext(pos)));
                    // With integral action the row aims at z_ref,n+1 + Σ_j K_j U^(j)_n+1 (37).
                    let mut next = next;
                    for j in 1..=design.integral as usize {
                        let u = self.node(self.get(Role::Integral(pos, j)));
                        let ki = self.node(self.get(Role::IntegralGain(pos, j)));
                        let push = self.arena.mul(ki, u);
                        next = self.arena.add(next, push);
                    }
                    (self.node(self.get(Role::RefNow(pos))), next)
                }
                None if rule.reference_rate => {
                    let now = self.node(self.get(Role::SacrificedNow(r)));
                    (now, now)
                }
                None => match rule.timing {
                    Timing::Now => (
                        self.node(self.get(Role::SacrificedNow(r))),
                        self.node(self.get(Role::SacrificedNext(r))),
                    ),
                    Timing::Next => (
                        self.node(self.get(Role::SacrificedPrev(r))),
                        self.node(self.get(Role::SacrificedNow(r))),
                    ),
                },
            };
            let rate = rule.present_rate.then(|| {
                // f_r(x_n) + g_r(x_n) u_n with the present inputs.
                let m = self.model;
                let combined = self.plan.inputs.is_some();
                let present: Vec<(VarId, NodeId)> = (0..m.inputs.len())
                    .map(|j| {
                        let role = if combined {
                            Role::PresentCombination(j)
                        } else {
                            Role::PresentInput(j)
                        };
                        (m.input_vars[j], self.node(self.get(role)))
                    })
                    .collect();
                self.arena.substitute(m.rhs[r], &|v| {
                    present.iter().find(|p| p.0 == v).map(|p| p.1)
                })
            });
            // A continuous-time rule aims at the reference's rate: ż_ref (read in place of the next
            // value) or the backward difference of a decided reference.
            let (next, reference_rate) = if rule.reference_rate {
                let rate = match design.tracked.iter().position(|&t| t == r) {
                    Some(_) => next,
                    None => self.node(self.get(Role::SacrificedRate(r))),
                };
                (now, Some(rate))
            } else {
                (next, None)
            };
            let vars = RowVars {
                measured: self.node(self.get(Role::State(r))),
                now,
                next,
                rate,
                reference_rate,
                gain: self.node(self.get(Role::Gain(r))),
                period: self.node(self.get(Role::Period)),
            };
            let expr = (rule.target)(&mut self.arena, &vars);
            let b = self.local(Role::Target(r), format!("b_{}", self.state_name(r)));
            let node = self.node(b);
            b_node.insert(r, node);
            self.push(
                StmtKind::Let { local: b, expr },
                at(
                    lv,
                    None,
                    format!("target of row der({}), {}", self.state_name(r), rule.name),
                    Some(rule.equation),
                ),
            );
        }
        b_node
    }

    /// The pivot `den` of row `row` as a divisor: a constant as it is, anything else bound to a
    /// local (a variable's own) that [`Self::quotient`] guards.
    fn pivot(&mut self, den: NodeId, row: usize, prov: Provenance) -> Pivot {
        if self.arena.as_const(den).is_some() {
            return Pivot::Const(den);
        }
        if let Node::Var(v) = self.arena.node(den) {
            if let Some(&l) = self.operands.get(&v) {
                return Pivot::Guarded(l, row);
            }
        }
        let l = self.local(Role::Pivot(row), format!("c_{}", self.state_name(row)));
        self.push(
            StmtKind::Let {
                local: l,
                expr: den,
            },
            prov,
        );
        Pivot::Guarded(l, row)
    }

    /// `local = num / pivot`: a `Let` for a constant pivot, else a [`StmtKind::Divide`] that
    /// takes `fallback` (0 when `None`) where the pivot vanishes.
    fn quotient(
        &mut self,
        local: Local,
        num: NodeId,
        pivot: Pivot,
        fallback: Option<Local>,
        prov: Provenance,
    ) {
        let kind = match pivot {
            Pivot::Const(c) => StmtKind::Let {
                local,
                expr: self.arena.div(num, c),
            },
            Pivot::Guarded(den, row) => StmtKind::Divide {
                local,
                num,
                den,
                fallback,
                row,
            },
        };
        self.push(kind, prov);
    }

    /// What an unknown takes where its pivot vanishes: a sacrificed state its measured value
    /// (the reference holds the state where it is), an input 0 (the minimum-norm command).
    fn fallback(&self, u: Unknown) -> Option<Local> {
        match u {
            Unknown::Sacrificed(i) => Some(self.get(Role::State(i))),
            Unknown::Input(_) => None,
        }
    }

    /// The guard on `c` and `p = Mᵀ (b − d) / c` of a polar pair or a rotation with offset, as two
    /// lets.
    fn rotated_targets(
        &mut self,
        (angle, rows, offsets, rotation, coef): PairParts,
        b_node: &HashMap<usize, NodeId>,
        prov: &dyn Fn(Option<&'static str>) -> Provenance,
    ) -> [Local; 2] {
        let pivot = self.pivot(coef, rows[0], prov(None));
        let diffs = [
            self.arena.sub(b_node[&rows[0]], offsets[0]),
            self.arena.sub(b_node[&rows[1]], offsets[1]),
        ];
        let mut out = [Local(0); 2];
        for (i, slot) in out.iter_mut().enumerate() {
            let mut acc = self.arena.constant(0.0);
            for (j, &d) in diffs.iter().enumerate() {
                let w = self.arena.constant(rotation[i][j]);
                let t = self.arena.mul(w, d);
                acc = self.arena.add(acc, t);
            }
            let which = i as u8 + 1;
            let name = format!("p{which}_{}", self.state_name(angle));
            let l = self.local(Role::Polar { angle, which }, name);
            // Where the pivot vanishes, p = 0: the angle is held and the magnitude is 0.
            self.quotient(l, acc, pivot, None, prov(Some("(27)")));
            *slot = l;
        }
        out
    }

    /// `unknowns = A⁺ (b − d)` as one statement.
    fn least_squares(
        &mut self,
        rows: &[usize],
        unknowns: &[Unknown],
        matrix: &[Vec<NodeId>],
        offsets: &[NodeId],
        b_node: &HashMap<usize, NodeId>,
        prov: Provenance,
    ) {
        let rhs: Vec<NodeId> = rows
            .iter()
            .zip(offsets)
            .map(|(r, &d)| self.arena.sub(b_node[r], d))
            .collect();
        let locals: Vec<Local> = unknowns.iter().map(|&u| self.unknown_local(u)).collect();
        self.push(
            StmtKind::LeastSquares {
                unknowns: locals,
                matrix: matrix.to_vec(),
                rhs,
                row: rows[0],
            },
            prov,
        );
    }

    /// Each reference a block decided, within its bounds: one at a time (the clamp, which is the
    /// bounded optimum for one unknown and for a polar pair's magnitude), or, for a block of
    /// several unknowns linear in them (or numeric, linearised at its solution), the bounded
    /// least-squares solution of the whole block.
    fn bound_references(
        &mut self,
        lv: usize,
        bi: usize,
        block: &Block,
        b_node: &HashMap<usize, NodeId>,
    ) {
        if !block
            .unknowns
            .iter()
            .any(|u| matches!(u, Unknown::Sacrificed(_)))
        {
            return;
        }
        let coupled = match &block.solution {
            Solution::LinearSystem {
                rows,
                unknowns,
                matrix,
                offsets,
            }
            | Solution::LeastSquares {
                rows,
                unknowns,
                matrix,
                offsets,
            } if unknowns.len() > 1 => {
                let rhs: Vec<NodeId> = rows
                    .iter()
                    .zip(offsets)
                    .map(|(r, &d)| self.arena.sub(b_node[r], d))
                    .collect();
                let locals: Vec<Local> = unknowns.iter().map(|&u| self.unknown_local(u)).collect();
                Some((unknowns.clone(), locals, matrix.clone(), rhs))
            }
            Solution::Numeric { unknowns, rows, .. } if unknowns.len() > 1 => {
                let found = self.stmts.iter().rev().find_map(|s| match &s.kind {
                    StmtKind::Newton {
                        unknowns: locals,
                        jacobian,
                        row,
                        ..
                    } if *row == rows[0] => Some((locals.clone(), jacobian.clone())),
                    _ => None,
                });
                found.map(|(locals, jacobian)| {
                    let rhs: Vec<NodeId> = jacobian
                        .iter()
                        .map(|row| {
                            let mut acc = self.arena.constant(0.0);
                            for (&j, &l) in row.iter().zip(&locals) {
                                let z = self.node(l);
                                let t = self.arena.mul(j, z);
                                acc = self.arena.add(acc, t);
                            }
                            acc
                        })
                        .collect();
                    (unknowns.clone(), locals, jacobian, rhs)
                })
            }
            _ => None,
        };
        if let Some((unknowns, locals, matrix, rhs)) = coupled {
            let slots: Vec<Option<usize>> = unknowns
                .iter()
                .map(|u| match *u {
                    Unknown::Sacrificed(i) => Some(self.slot(i)),
                    Unknown::Input(_) => None,
                })
                .collect();
            let names: Vec<String> = unknowns
                .iter()
                .filter_map(|u| match *u {
                    Unknown::Sacrificed(i) => Some(format!("`{}_ez`", self.state_name(i))),
                    Unknown::Input(_) => None,
                })
                .collect();
            self.push(
                StmtKind::BoundBlock {
                    unknowns: locals,
                    slots,
                    matrix,
                    rhs,
                },
                at(
                    lv,
                    Some(bi + 1),
                    format!(
                        "bounds on {}: the block's bounded least squares",
                        names.join(", ")
                    ),
                    None,
                ),
            );
            return;
        }
        for u in &block.unknowns {
            if let Unknown::Sacrificed(i) = *u {
                let local = self.now_local(i);
                let slot = self.slot(i);
                let name = self.state_name(i);
                self.push(
                    StmtKind::Bound { local, slot },
                    at(lv, Some(bi + 1), format!("bounds on `{name}_ez`"), None),
                );
            }
        }
    }

    /// The speeds of the chord-of-an-arc pairs whose angle's row this level solved (paper (44)):
    /// `φ = T b_q / 2`, half the turn the row decided, then the speed along the chord.
    fn chord_speeds(&mut self, lv: usize, level: &Level) {
        let rows: Vec<usize> = level.blocks.iter().flat_map(|b| b.rows.clone()).collect();
        let (ready, waiting): (Vec<_>, Vec<_>) = std::mem::take(&mut self.pending_chords)
            .into_iter()
            .partition(|c| rows.contains(&c.angle));
        self.pending_chords = waiting;
        for c in ready {
            let name = self.state_name(c.angle);
            let (t, b) = (
                self.node(self.get(Role::Period)),
                self.node(self.get(Role::Target(c.angle))),
            );
            let turn = self.arena.raw(Node::Mul(t, b));
            let half = self.arena.constant(0.5);
            let expr = self.arena.raw(Node::Mul(half, turn));
            let half_turn = self.local(Role::HalfTurn(c.angle), format!("phi_{name}"));
            let prov = || Provenance {
                section: Some("the speed along the chord, once the turn is known"),
                ..at(
                    lv,
                    None,
                    format!("speed along the chord of `{name}`'s arc"),
                    Some("(44)"),
                )
            };
            self.push(
                StmtKind::Let {
                    local: half_turn,
                    expr,
                },
                prov(),
            );
            let local = self.unknown_local(c.speed);
            let measured = self.get(Role::State(c.angle));
            self.push(
                StmtKind::ChordSpeed {
                    local,
                    p1: c.p[0],
                    p2: c.p[1],
                    measured,
                    half_turn,
                    row: c.angle,
                },
                prov(),
            );
        }
    }

    /// The time derivative of a local by the chain rule through the statements so far: the
    /// references' values move at their rates and their rates at their accelerations (whose own
    /// rates are taken as zero), every state at the rate its row is designed to have (its target
    /// `b`, which the blocks meet), periods, parameters and gains not at all; a `Let` by the
    /// symbolic derivative of its expression (a quotient by its division's), a polar angle by
    /// `(p1 ṗ2 − p2 ṗ1) / (p1² + p2²)`. Other statements (least squares, numeric solves,
    /// inverses, rotations, chords) have no derivative here: the error says which.
    fn tangent(&mut self, l: Local, memo: &mut HashMap<Local, NodeId>) -> Result<NodeId, String> {
        if let Some(&t) = memo.get(&l) {
            return Ok(t);
        }
        let t = match self.locals[l.0 as usize].role {
            Role::State(i) => match self.by_role.get(&Role::Target(i)).copied() {
                Some(b) => self.node(b),
                None => {
                    return Err(format!(
                        "it depends on the measured `{}`, whose rate a later level decides",
                        self.state_name(i)
                    ))
                }
            },
            Role::RefNow(pos) => self.node(self.get(Role::RefNext(pos))),
            Role::RefNext(pos) => self.node(self.get(Role::RefAccel(pos))),
            Role::RefAccel(_)
            | Role::Period
            | Role::Param(_)
            | Role::Gain(_)
            | Role::IntegralGain(..) => self.arena.constant(0.0),
            _ => {
                // A quotient's rate is its division's (its fallback is held, at rate 0 where
                // the pivot vanishes: the step is flagged then).
                let quotient = self.stmts.iter().rev().find_map(|s| match &s.kind {
                    StmtKind::Divide {
                        local, num, den, ..
                    } if *local == l => Some((*num, *den)),
                    _ => None,
                });
                let quotient = quotient.map(|(num, den)| {
                    let d = self.node(den);
                    self.arena.div(num, d)
                });
                let def = quotient.map(Ok).or_else(|| {
                    self.stmts.iter().rev().find_map(|s| match &s.kind {
                        StmtKind::Let { local, expr } if *local == l => Some(Ok(*expr)),
                        StmtKind::PolarAngle { local, p1, p2, .. } if *local == l => {
                            Some(Err((*p1, *p2)))
                        }
                        StmtKind::LeastSquares { unknowns, .. }
                        | StmtKind::Newton { unknowns, .. }
                            if unknowns.contains(&l) =>
                        {
                            Some(Err((l, l)))
                        }
                        _ => None,
                    })
                });
                match def {
                    Some(Ok(expr)) => self.expr_tangent(expr, memo)?,
                    Some(Err((p1, p2))) if p1 != l => {
                        let (t1, t2) = (self.tangent(p1, memo)?, self.tangent(p2, memo)?);
                        let (a, b) = (self.node(p1), self.node(p2));
                        let num1 = self.arena.mul(a, t2);
                        let num2 = self.arena.mul(b, t1);
                        let num = self.arena.sub(num1, num2);
                        let (a2, b2) = (self.arena.mul(a, a), self.arena.mul(b, b));
                        let den = self.arena.add(a2, b2);
                        // Harmless where the angle is defined (|p|² > 1e-24), and 0/tiny = 0 at
                        // p = 0 instead of NaN.
                        let tiny = self.arena.constant(1e-300);
                        let den = self.arena.add(den, tiny);
                        self.arena.div(num, den)
                    }
                    _ => {
                        return Err(format!(
                            "`{}` comes from a step the chain rule does not differentiate (least squares, a numeric solve, an inverse function, a rotation with offset)",
                            self.arena.var_name(self.locals[l.0 as usize].var)
                        ))
                    }
                }
            }
        };
        memo.insert(l, t);
        Ok(t)
    }

    /// `Σ_v ∂e/∂v · v̇` over the variables of `e` (locals, and the model's parameters, which do
    /// not move).
    fn expr_tangent(
        &mut self,
        e: NodeId,
        memo: &mut HashMap<Local, NodeId>,
    ) -> Result<NodeId, String> {
        let mut sum = self.arena.constant(0.0);
        for v in self.arena.vars_of(e) {
            let Some(&l) = self.operands.get(&v) else {
                if self.model.param_vars.contains(&v) {
                    continue;
                }
                return Err(format!(
                    "it uses `{}`, which is not a value of the step",
                    self.arena.var_name(v)
                ));
            };
            let dv = self.tangent(l, memo)?;
            let de = self.arena.derivative(e, v);
            let term = self.arena.mul(de, dv);
            sum = self.arena.add(sum, term);
        }
        Ok(sum)
    }

    /// Extrapolates each reference a level decided to `n + 1` (or, when the decided value is
    /// `z̄_ez,n+1` itself, reads the previous decision), and declares its memory slot.
    fn extrapolations(&mut self, lv: usize, level: &Level, timing: Timing, continuous: bool) {
        for block in &level.blocks {
            for u in &block.unknowns {
                let Unknown::Sacrificed(i) = *u else {
                    continue;
                };
                let now = self.now_local(i);
                let slot = self.slot(i);
                let name = self.state_name(i);
                let angle = self.is_angle[i];
                // What the next level reads of the reference (its rate, its previous decision or
                // its extrapolation), and the statement that defines it.
                let (next, stmt) = if continuous {
                    let rate = self.local(Role::SacrificedRate(i), format!("d{name}_ez"));
                    let stmt = if self.analytic {
                        let mut memo = HashMap::new();
                        match self.tangent(now, &mut memo) {
                            Ok(expr) => Some((
                                StmtKind::Let { local: rate, expr },
                                format!("rate of `{name}_ez` by the chain rule"),
                                "(16)",
                            )),
                            Err(reason) => {
                                self.error.get_or_insert(AnalysisError::NoAnalyticRate {
                                    row: i,
                                    reason,
                                });
                                None
                            }
                        }
                    } else {
                        Some((
                            StmtKind::ReferenceRate {
                                local: rate,
                                now,
                                slot,
                            },
                            format!("rate of `{name}_ez` by backward difference"),
                            "Remark 1",
                        ))
                    };
                    (now, stmt)
                } else if timing == Timing::Next {
                    let prev = self.local(Role::SacrificedPrev(i), format!("{name}_ez,n"));
                    let measured = self.get(Role::State(i));
                    let stmt = StmtKind::PreviousReference {
                        local: prev,
                        measured,
                        slot,
                        angle,
                    };
                    let what = format!("previous decision of `{name}_ez`");
                    (now, Some((stmt, what, self.rule.equation)))
                } else {
                    let next = self.local(Role::SacrificedNext(i), format!("{name}_ez,n+1"));
                    let stmt = StmtKind::Extrapolate {
                        local: next,
                        now,
                        slot,
                    };
                    (
                        next,
                        Some((stmt, format!("extrapolation of `{name}_ez`"), "(30)")),
                    )
                };
                self.memory.push(MemorySlot {
                    state: i,
                    angle,
                    now,
                    next,
                });
                if let Some((kind, what, eq)) = stmt {
                    self.push(kind, at(lv, None, what, Some(eq)));
                }
            }
        }
    }

    /// Binds each parameter that a statement's expression uses, right after the period. The
    /// local keeps the parameter's own arena variable, so no expression changes.
    fn bind_parameters(&mut self) {
        let mut used = HashSet::new();
        for s in &self.stmts {
            for e in read_exprs(&s.kind) {
                used.extend(self.arena.vars_of(e));
            }
        }
        let at = self
            .stmts
            .iter()
            .position(|s| matches!(s.kind, StmtKind::Period(_)))
            .map_or(0, |i| i + 1);
        let mut bound = Vec::new();
        for (p, &var) in self.model.param_vars.iter().enumerate() {
            if !used.contains(&var) {
                continue;
            }
            let local = Local(self.locals.len() as u32);
            self.locals.push(LocalInfo {
                role: Role::Param(p),
                var,
                stage: 0,
            });
            self.operands.insert(var, local);
            bound.push(Stmt {
                kind: StmtKind::Param { local, param: p },
                provenance: note(format!("model parameter `{}`", self.model.params[p]), None),
            });
        }
        self.stmts.splice(at..at, bound);
    }

    /// The command, then the memory update.
    fn exit(&mut self) {
        let plan = self.plan;
        if let Some(change) = &plan.inputs {
            let combined: Vec<Local> = (0..self.model.inputs.len())
                .map(|k| self.get(Role::Combination(k)))
                .collect();
            for (j, coefs) in change.back.iter().enumerate() {
                let terms: Vec<(NodeId, NodeId)> = coefs
                    .iter()
                    .zip(&combined)
                    .map(|(&c, &l)| (c, self.node(l)))
                    .collect();
                let expr = self.linear_combination(&terms);
                let local = self.local(Role::Input(j), change.declared[j].to_string());
                self.push(
                    StmtKind::Let { local, expr },
                    note(
                        format!(
                            "the declared input `{}` from the combined ones",
                            change.declared[j]
                        ),
                        None,
                    ),
                );
            }
        }
        let count = plan
            .inputs
            .as_ref()
            .map_or(self.model.inputs.len(), |c| c.declared.len());
        let command: Vec<Local> = (0..count).map(|j| self.get(Role::Input(j))).collect();
        self.push(StmtKind::Command(command), note("the command u_n", None));
        self.push(
            StmtKind::Remember,
            note("remember the decided references", Some("(30)")),
        );
    }
}

fn at(
    level: usize,
    block: Option<usize>,
    note: impl Into<String>,
    eq: Option<&'static str>,
) -> Provenance {
    Provenance {
        level: Some(level),
        block,
        note: note.into(),
        equation: eq,
        section: None,
    }
}

fn note(note: impl Into<String>, eq: Option<&'static str>) -> Provenance {
    Provenance {
        level: None,
        block: None,
        note: note.into(),
        equation: eq,
        section: None,
    }
}

/// Lowers a derived plan of `model` (whose coefficient expressions live in `plan_arena`) into the
/// controller program: entry (measurements, references, period, gains), then per level the row
/// targets of the discretisation, each block by its pattern and the extrapolation of the
/// references it decided, then the command and the memory update; finally shared
/// sub-expressions become temporaries.
///
/// # Errors
/// [`AnalysisError::NoAnalyticRate`] when `reference_rates = analytic` and a decided reference
/// comes from a step the chain rule does not differentiate.
pub fn lower(model: &Model, plan: &Plan, plan_arena: &Arena) -> Result<Program, AnalysisError> {
    let design = model.design.as_ref().expect("lowering needs a design");
    let rule = discretize::rule(design.discretization);
    let mut lw = Lowering {
        model,
        plan,
        arena: plan_arena.clone(),
        locals: Vec::new(),
        operands: HashMap::new(),
        stmts: Vec::new(),
        by_role: HashMap::new(),
        memory: Vec::new(),
        warm: 0,
        integrators: Vec::new(),
        is_angle: vec![false; model.states.len()],
        rule,
        pending_chords: Vec::new(),
        analytic: design.reference_rates == crate::model::ReferenceRates::Analytic,
        error: None,
        stage: 0,
    };
    lw.entry(rule.reference_rate, lw.analytic);
    let gain_states: Vec<usize> = design
        .tracked
        .iter()
        .chain(
            design
                .sacrificed
                .iter()
                .filter(|i| plan.decided.contains(i)),
        )
        .copied()
        .collect();
    lw.gains(&gain_states);
    if rule.present_rate {
        lw.present_inputs(design.present_input == crate::model::PresentInput::Measured);
    }
    if design.integral > 0 {
        lw.integral_action(design.integral as usize);
    }
    // The predictive design where asked for and the tracked rows have a lead (with none it is the
    // per-step design).
    let structure = design
        .predictive
        .map(|_| crate::cascade::structure(model, plan))
        .filter(|s| s.lambda1 > 0);
    let (mut fifo, mut passes, mut newton, mut preview) = (Vec::new(), 1, false, 1);
    if let Some(structure) = &structure {
        (fifo, passes, newton, preview) = lw.predictive(structure)?;
    } else {
        for (li, level) in plan.levels.iter().enumerate() {
            let b_node = lw.row_targets(li + 1, level, rule);
            for (bi, block) in level.blocks.iter().enumerate() {
                lw.block(li + 1, bi, block, &b_node);
                lw.bound_references(li + 1, bi, block, &b_node);
            }
            lw.chord_speeds(li + 1, level);
            lw.extrapolations(li + 1, level, rule.timing, rule.reference_rate);
        }
    }
    if let Some(e) = lw.error.take() {
        return Err(e);
    }
    lw.exit();
    lw.bind_parameters();
    let mut memory = lw.memory;
    memory.sort_by_key(|m| {
        plan.decided
            .iter()
            .position(|&d| d == m.state)
            .unwrap_or(usize::MAX)
    });
    let mut program = Program {
        arena: lw.arena,
        locals: lw.locals,
        stmts: lw.stmts,
        memory,
        warm: lw.warm,
        integrators: lw.integrators,
        integral_order: design.integral as usize,
        gain_states,
        internal: plan.internal.clone(),
        extrapolation: design.extrapolation,
        rule,
        operands: lw.operands,
        fifo,
        lead: structure.map(|s| s.lambda1),
        passes,
        newton,
        preview,
        keeps_command: false,
        no_solution: design.no_solution,
    };
    program.keeps_command = rule.present_rate
        || program
            .stmts
            .iter()
            .any(|s| matches!(s.kind, StmtKind::PresentInputs { .. }));
    share_subexpressions(&mut program);
    Ok(program)
}

/// Every expression a statement reads.
pub(crate) fn read_exprs(kind: &StmtKind) -> Vec<NodeId> {
    match kind {
        StmtKind::Let { expr, .. } | StmtKind::Integrate { error: expr, .. } => vec![*expr],
        StmtKind::Divide { num, .. } => vec![*num],
        StmtKind::Newton {
            residuals,
            jacobian,
            ..
        } => residuals
            .iter()
            .chain(jacobian.iter().flatten())
            .copied()
            .collect(),
        StmtKind::LeastSquares { matrix, rhs, .. }
        | StmtKind::BoundBlock { matrix, rhs, .. }
        | StmtKind::SingularBlock { matrix, rhs, .. } => {
            matrix.iter().flatten().chain(rhs).copied().collect()
        }
        _ => Vec::new(),
    }
}

//! The controller program: the typed statements a derivation is lowered to, their locals and
//! memory, which every renderer (tokens, explanation, source, interpreter) reads.

use crate::analysis::ScalarFunc;
use crate::discretize::Rule;
use crate::expr::{Arena, NodeId, VarId};
use crate::model::ExtrapolationOrder;
use std::collections::HashMap;

/// A local value of the controller step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Local(pub u32);

/// What a local holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Role {
    /// The measured state `x_n`, component `i`.
    State(usize),
    /// The tracked reference `z_ref,n` at position `pos` of the reference vector.
    RefNow(usize),
    /// The tracked reference `z_ref,n+1` (or, for a continuous-time rule, its rate `ż_ref,n`).
    RefNext(usize),
    /// The acceleration `z̈_ref,n` of the tracked reference at position `pos` (continuous time
    /// with analytic reference rates).
    RefAccel(usize),
    /// The backward-difference rate of the sacrificed reference of state `i` (continuous time,
    /// the paper's Remark 1).
    SacrificedRate(usize),
    /// The sampling period `T`.
    Period,
    /// Model parameter `p` (an index into the model's parameters).
    Param(usize),
    /// The gain of state `i`.
    Gain(usize),
    /// The right-hand side `b` of the row of state `i`.
    Target(usize),
    /// The sacrificed reference `z̄_ez,n` of state `i`.
    SacrificedNow(usize),
    /// The extrapolated sacrificed reference `z̄_ez,n+1` of state `i`.
    SacrificedNext(usize),
    /// Input `j` of the command.
    Input(usize),
    /// `(b1 − d1)/c` (`which = 1`) or `(b2 − d2)/c` (`which = 2`) of the polar pair whose angle
    /// is state `angle`.
    Polar {
        /// The angle's state.
        angle: usize,
        /// 1 or 2.
        which: u8,
    },
    /// The known lateral component `w` of the rotation with offset whose angle is state `i`.
    Lateral(usize),
    /// Half the turn `φ = T q̇ / 2` over the sample of the chord-of-an-arc pair whose angle is
    /// state `i` (exact map, paper (44)).
    HalfTurn(usize),
    /// `s + a` of the rotation with offset whose angle is state `i`.
    Shifted(usize),
    /// The determinant of the linear block whose first row is state `i`'s.
    Det(usize),
    /// The pivot (the unknown's coefficient) of the row of state `i`.
    Pivot(usize),
    /// `h` of the fallback of the unknown inverted in the row of state `i`: the argument taken
    /// where the row's pivot vanishes.
    HeldArg(usize),
    /// The argument `(b − d)/a` of the inverted function in the row of state `i`.
    ScalarArg(usize),
    /// The input `u_n` at the present sample (measured, or the previous command).
    PresentInput(usize),
    /// The previous decision of the sacrificed reference of state `i` (its `z̄_ez,n` when the
    /// decided value is `z̄_ez,n+1`).
    SacrificedPrev(usize),
    /// The integral gain `K_j` of order `j` (1 to 3) of the tracked state at position `pos`.
    IntegralGain(usize, usize),
    /// `U^(j)_n+1`, the integral of order `j` of the tracked error at position `pos`
    /// (paper eq. (37) for `j = 1`).
    Integral(usize, usize),
    /// A shared sub-expression, numbered in order of definition.
    Temp(usize),
    /// The tracked reference `z_ref,n+k` at position `pos`, `k ≥ 2` (the preview of a
    /// predictive design).
    Ahead(usize, usize),
    /// The Euler model's prediction `x̂_n+k` of state `i` (predictive design).
    Predicted(usize, usize),
    /// The decision `z̄_ez,n+k` of state `i` made at an earlier step and recalled (predictive
    /// design).
    Recalled(usize, usize),
    /// The guess of input `j` at `n + k` a pass over a predictive step with a circular
    /// prediction starts from (the previous command, or the last Newton step), pass `p`.
    Guess(usize, usize, usize),
    /// The Newton step of circular input `c` after pass `p`.
    NewtonStep(usize, usize),
    /// A forward-mode tangent (a derivative of a pass along one of its guesses), numbered in
    /// order of definition.
    Tangent(usize),
    /// Combined input `k` of a design derived in combined input coordinates
    /// ([`crate::combine`]); the command's inputs are then computed from these.
    Combination(usize),
    /// Combined input `k` at the present sample, from the present inputs.
    PresentCombination(usize),
}

/// A local's role and the arena variable that stands for it in expressions.
#[derive(Clone, Copy, Debug)]
pub struct LocalInfo {
    /// What it holds.
    pub role: Role,
    /// Its variable in [`Program::arena`].
    pub var: VarId,
    /// The instance of a block it belongs to (0: the design's only one). A predictive design
    /// solves a block at several samples; each instance's locals get their own number so that
    /// names stay unique.
    pub stage: u32,
}

/// One value of a predictive design's memory of past decisions: the decision `z̄_ez,n+ahead` of
/// `state`, made at an earlier step.
#[derive(Clone, Copy, Debug)]
pub struct FifoEntry {
    /// The decided state.
    pub state: usize,
    /// The sample it is for, counted from the present one.
    pub ahead: usize,
    /// Whether it is an angle (recalled on the branch nearest the measured one).
    pub angle: bool,
    /// The local whose value the entry takes at the end of a successful step (the decision for
    /// `n+1+ahead`, which the next step reads as its `n+ahead`).
    pub source: Local,
}

/// Where a statement comes from.
#[derive(Clone, Debug, Default)]
pub struct Provenance {
    /// The level (1-based), when the statement belongs to one.
    pub level: Option<usize>,
    /// The block within the level (1-based).
    pub block: Option<usize>,
    /// What the statement does, in words (the pattern's name for a block's statements).
    pub note: String,
    /// The paper's equation, when there is one.
    pub equation: Option<&'static str>,
    /// For a statement of a level outside its blocks, what the group of such statements does
    /// (`None`: the references for the next level).
    pub section: Option<&'static str>,
}

/// A slot of the controller's memory: the history of one decided sacrificed reference.
#[derive(Clone, Copy, Debug)]
pub struct MemorySlot {
    /// The sacrificed state.
    pub state: usize,
    /// Whether the reference is an angle (differences are wrapped when extrapolating).
    pub angle: bool,
    /// The local holding `z̄_ez,n` at the end of the step.
    pub now: Local,
    /// The local holding `z̄_ez,n+1`.
    pub next: Local,
}

/// One statement of the step.
#[derive(Clone, Debug)]
pub enum StmtKind {
    /// Read the measured state into locals (rejecting non-finite values).
    ReadState(Vec<Local>),
    /// Read the tracked references `z_ref,n` and `z_ref,n+1` (rejecting non-finite values); for a
    /// continuous-time rule the second vector is the references' rate `ż_ref,n`.
    ReadReferences {
        /// `z_ref,n`, per tracked state.
        now: Vec<Local>,
        /// `z_ref,n+1` (or `ż_ref,n`), per tracked state.
        next: Vec<Local>,
        /// Whether `next` holds rates.
        rates: bool,
        /// `z̈_ref,n`, per tracked state, when the design needs it (analytic reference rates);
        /// else empty.
        accel: Vec<Local>,
    },
    /// `local = (z̄_ez,n − z̄_ez,n−1) / T`, the backward-difference rate of a decided reference
    /// (wrapped for angles; 0 at the first step), paper Remark 1.
    ReferenceRate {
        /// The rate defined.
        local: Local,
        /// `z̄_ez,n`.
        now: Local,
        /// The memory slot.
        slot: usize,
    },
    /// Bind the sampling period.
    Period(Local),
    /// Bind model parameter `param` (only parameters the step uses are bound).
    Param {
        /// The local.
        local: Local,
        /// The parameter's index.
        param: usize,
    },
    /// Bind the gain of state `state`.
    Gain {
        /// The local.
        local: Local,
        /// The state whose gain it is.
        state: usize,
    },
    /// `local = expr`.
    Let {
        /// The local defined.
        local: Local,
        /// Its value.
        expr: NodeId,
    },
    /// `local = num / den` where the pivot is usable, `|den| > PIVOT_TOLERANCE` (the scalar type's). Where it vanishes (or
    /// is not finite) every value of the unknown is a least-squares best of its row, and the
    /// step takes `fallback` (the measured value of a sacrificed state, 0 for an input), flagged
    /// as clamped (`no_solution = best`), or fails with a singular-row error on `row`
    /// (`no_solution = error`).
    Divide {
        /// The quotient defined.
        local: Local,
        /// The numerator.
        num: NodeId,
        /// The pivot.
        den: Local,
        /// The value taken where the pivot vanishes (`None`: 0).
        fallback: Option<Local>,
        /// The row whose pivot it is.
        row: usize,
    },
    /// `local = atan2(p2, p1)` on the branch nearest the measured angle; when `(p1, p2)` is
    /// numerically zero the previous reference (memory slot `slot`) is held (paper eq. (27)).
    PolarAngle {
        /// The angle reference defined.
        local: Local,
        /// `p1`.
        p1: Local,
        /// `p2`.
        p2: Local,
        /// The measured angle.
        measured: Local,
        /// The memory slot of the angle's history.
        slot: usize,
    },
    /// The chord of an arc (exact map, paper (41), (43)): `local = measured + 2α`, the heading at
    /// the end of the arc from the robot to the chord `(p1, p2)`, `α` the angle between the
    /// measured heading and the chord in `(−π/2, π/2]`; when the chord is numerically zero the
    /// previous reference (memory slot `slot`) is held.
    ChordAngle {
        /// The angle reference defined.
        local: Local,
        /// `p1`.
        p1: Local,
        /// `p2`.
        p2: Local,
        /// The measured angle.
        measured: Local,
        /// The memory slot of the angle's history.
        slot: usize,
    },
    /// `(angle, magnitude) = rotation_offset(p1, p2, w, measured, previous)`: the angle and the
    /// forward magnitude `√(|p|² − w²)` of a rotation with a known offset (0 when `|p| < |w|`,
    /// the least-squares best), the angle on the branch nearest the measured one.
    RotationOffset {
        /// The angle reference defined.
        angle: Local,
        /// The magnitude defined.
        magnitude: Local,
        /// `p1`.
        p1: Local,
        /// `p2`.
        p2: Local,
        /// `w`.
        lateral: Local,
        /// The measured angle.
        measured: Local,
        /// The memory slot of the angle's history.
        slot: usize,
    },
    /// `local` = the speed along the chord `(p1, p2)` of an arc that turns by `2 φ`
    /// (`φ = half_turn`) from the measured angle: paper eq. (44) where its denominator is
    /// well-conditioned, else the arc-consistent form; a step error on `row` when the turn leaves
    /// no chord (a half turn per sample).
    ChordSpeed {
        /// The speed defined.
        local: Local,
        /// `p1`.
        p1: Local,
        /// `p2`.
        p2: Local,
        /// The measured angle.
        measured: Local,
        /// `φ`.
        half_turn: Local,
        /// The angle's row, for the error.
        row: usize,
    },
    /// After Cramer's rule for a square block: where its determinant vanishes (or is not
    /// finite), `unknowns = A⁺ rhs`, the minimum-norm least-squares best, flagged as clamped
    /// (`no_solution = best`), or a singular-row error on `row` (`no_solution = error`); where
    /// it does not, the unknowns are kept as they are.
    SingularBlock {
        /// The determinant of `A`.
        det: Local,
        /// The block's unknowns, in the order of `A`'s columns.
        unknowns: Vec<Local>,
        /// `A`, by row.
        matrix: Vec<Vec<NodeId>>,
        /// `b − d`, per row.
        rhs: Vec<NodeId>,
        /// The first row, for the error.
        row: usize,
    },
    /// `local = h⁻¹(arg)`, or a step error when `arg` is outside the range of `h`.
    Invert {
        /// The unknown defined.
        local: Local,
        /// `h`.
        func: ScalarFunc,
        /// The argument.
        arg: Local,
        /// The unknown's measured value, for the branch of periodic inverses.
        measured: Option<Local>,
        /// The row, for the error.
        row: usize,
    },
    /// The numeric fallback: `unknowns` solved from `residuals = 0` by Levenberg–Marquardt with
    /// the symbolic `jacobian`, sacrificed unknowns started at their measured values (`start`, so
    /// the solution is the one nearest them) and inputs at the block's previous solution (memory
    /// `warm[offset..]`, 0 at the first step); non-convergence fails the step.
    Newton {
        /// The unknowns defined, in the order of the Jacobian's columns.
        unknowns: Vec<Local>,
        /// `e_i − b_i`, in terms of the unknowns' locals.
        residuals: Vec<NodeId>,
        /// `∂r_i/∂z_j`.
        jacobian: Vec<Vec<NodeId>>,
        /// Per unknown, the measured value it starts from, or `None` for an input (warm start).
        start: Vec<Option<Local>>,
        /// Where the block's solution is kept in the warm-start memory.
        offset: usize,
        /// The block's first row, for the error.
        row: usize,
    },
    /// `unknowns = A⁺ rhs`, the minimum-norm least-squares solution (a step error when `A` is zero
    /// or not finite).
    LeastSquares {
        /// The unknowns defined, in the order of `A`'s columns.
        unknowns: Vec<Local>,
        /// `A`, by row.
        matrix: Vec<Vec<NodeId>>,
        /// `b − d`, per row.
        rhs: Vec<NodeId>,
        /// The first row, for the error.
        row: usize,
    },
    /// Bind the present inputs `u_n`: the measured input where the plant measures it (when
    /// `measured` is true), else the previous command (0 at the first step).
    PresentInputs {
        /// One local per input.
        locals: Vec<Local>,
        /// Whether measured inputs are used when given.
        measured: bool,
    },
    /// `local = z̄_ez,n`, the previous decision of memory slot `slot` (the measured value at the
    /// first step), for rules whose decided value is `z̄_ez,n+1`; an angle is taken on the branch
    /// nearest the measured one, so a plant that wraps its angles causes no 2π jump.
    PreviousReference {
        /// The local.
        local: Local,
        /// The measured state, used at the first step.
        measured: Local,
        /// The memory slot.
        slot: usize,
        /// Whether the reference is an angle.
        angle: bool,
    },
    /// `local = local` within the bounds of memory slot `slot` (the controller's reference
    /// bounds, `±∞` until set): a decided reference kept where it matters (the dynamic robot's
    /// `V_ez`), before any later block uses it.
    Bound {
        /// The decided reference.
        local: Local,
        /// Its memory slot (the bounds' index).
        slot: usize,
    },
    /// A coupled block's unknowns kept within the reference bounds of their memory slots
    /// (`±∞` for an input, or until set): where the block's solution leaves the box, the exact
    /// solution of `min ‖A z − rhs‖²` over it (`labc_core::constrain::bounded_block`), which
    /// clamping each unknown would not be when `A`'s columns are coupled. For a numeric block
    /// `A` is the Jacobian at its solution `z*` and `rhs = A z*` (the linearised problem).
    BoundBlock {
        /// The unknowns, in the order of `A`'s columns.
        unknowns: Vec<Local>,
        /// Per unknown, its memory slot (a decided reference) or `None` (an input).
        slots: Vec<Option<usize>>,
        /// `A`, by row.
        matrix: Vec<Vec<NodeId>>,
        /// The right-hand side, per row.
        rhs: Vec<NodeId>,
    },
    /// Bind the integral gain `K_j` of order `order` of the tracked state at position `pos`.
    IntegralGain {
        /// The local.
        local: Local,
        /// The tracked position.
        pos: usize,
        /// The order `j`, 1 to 3.
        order: usize,
    },
    /// `local = U^(1)_n+1 = U^(1)_n + T e_n` (paper eq. (37)), or for a higher order
    /// `U^(j)_n+1 = U^(j)_n + T U^(j−1)_n` (the integrator of memory slot `lower`), with
    /// anti-windup: every order is frozen while `|e_n|` exceeds the window, and clamped to the
    /// limit.
    Integrate {
        /// `U^(j)_n+1`.
        local: Local,
        /// `e_n = z_ref,n − z_n`.
        error: NodeId,
        /// The integrator's memory slot (tracked position × order + order − 1).
        slot: usize,
        /// The memory slot of the order below, for orders 2 and 3.
        lower: Option<usize>,
    },
    /// `local = z̄_ez,n+1` extrapolated from `now` and memory slot `slot` (paper eq. (30)).
    Extrapolate {
        /// The next reference defined.
        local: Local,
        /// `z̄_ez,n`.
        now: Local,
        /// The memory slot.
        slot: usize,
    },
    /// Read the preview of the tracked references `z_ref,n+2 … z_ref,n+P` of a predictive
    /// design (rejecting non-finite values; `P` is [`Program::preview`]): per sample, one local
    /// per tracked state.
    ReadAhead(Vec<Vec<Local>>),
    /// `local = z̄_ez,n+ahead`, a decision made at an earlier step (memory entry `entry`), or the
    /// measured value while the memory is empty (the first step holds); an angle is taken on the
    /// branch nearest the measured one.
    Recall {
        /// The local.
        local: Local,
        /// The measured state, used at the first step.
        measured: Local,
        /// The memory entry ([`Program::fifo`]).
        entry: usize,
        /// Whether the reference is an angle.
        angle: bool,
    },
    /// The command `u_n` (rejected when not finite).
    Command(Vec<Local>),
    /// Store the decided references in the memory (only once the step has succeeded).
    Remember,
}

/// A statement with its provenance.
#[derive(Clone, Debug)]
pub struct Stmt {
    /// What it does.
    pub kind: StmtKind,
    /// Where it comes from.
    pub provenance: Provenance,
}

/// One controller step as an ordered list of statements, with the arena its expressions live in.
#[derive(Clone, Debug)]
pub struct Program {
    /// The arena of every expression of the statements. Each of its variables stands for a local
    /// ([`Program::local_of`]).
    pub arena: Arena,
    /// Every local, indexed by [`Local`].
    pub locals: Vec<LocalInfo>,
    /// The statements, in execution order.
    pub stmts: Vec<Stmt>,
    /// The controller's memory: one slot per decided sacrificed reference, in decision order.
    pub memory: Vec<MemorySlot>,
    /// The size of the warm-start memory of the numeric blocks (their last solutions).
    pub warm: usize,
    /// The integrators of integral action, `order` per tracked state (tracked position first,
    /// then order), or none.
    pub integrators: Vec<Local>,
    /// The order of integral action (0: none).
    pub integral_order: usize,
    /// The states that have a gain: the tracked states, then the decided sacrificed states, in the
    /// design's order.
    pub gain_states: Vec<usize>,
    /// Sacrificed states left as internal dynamics (their measured values are used).
    pub internal: Vec<usize>,
    /// The default extrapolation order.
    pub extrapolation: ExtrapolationOrder,
    /// The discretisation rule.
    pub(super) rule: &'static Rule,
    /// The local each operand variable of the design's expressions is read into.
    pub(super) operands: HashMap<VarId, Local>,
    /// A predictive design's memory of past decisions (empty for the per-step design).
    pub fifo: Vec<FifoEntry>,
    /// A predictive design's `λ₁`: it reads the references up to `z_ref,n+λ₁+1` (`None`: the
    /// per-step design, which reads `z_ref,n` and `z_ref,n+1`).
    pub lead: Option<usize>,
    /// The passes over the step: more than 1 for a predictive design with a circular
    /// prediction (its fixed-point passes, `passes = N`), else 1.
    pub passes: usize,
    /// Whether each pass but the last is followed by a Newton step on the circular inputs (the
    /// derivative of the pass by forward-mode tangents), not a plain fixed-point update.
    pub newton: bool,
    /// How many samples ahead of `z_ref,n` the step reads: 1 for the per-step design, at least
    /// `λ₁ + 1` for a predictive one (more where a later step's plan needs them).
    pub(super) preview: usize,
    /// Whether a statement reads the present inputs ([`Program::remembers_command`]).
    pub(super) keeps_command: bool,
    /// What a numeric block ([`StmtKind::Newton`]) does where it finds no exact solution.
    pub no_solution: crate::model::NoSolution,
}

impl Program {
    /// How many samples ahead of `z_ref,n` the step reads: 1 (`z_ref,n+1`) for the per-step
    /// design, at least `λ₁ + 1` for a predictive one.
    pub fn preview(&self) -> usize {
        self.preview
    }

    /// The number of reference samples the step reads beyond `z_ref,n+1` (its `reference_ahead`
    /// argument): `preview() − 1`.
    pub fn ahead(&self) -> usize {
        self.preview - 1
    }

    /// The local an expression variable stands for. Panics for a variable that is not a local
    /// (a lowering bug).
    pub fn local_of(&self, v: VarId) -> Local {
        match self.operands.get(&v) {
            Some(o) => *o,
            None => panic!(
                "variable `{}` has no binding in the controller program",
                self.arena.var_name(v)
            ),
        }
    }

    /// For each local, every arena variable that stands for it in expressions (its own, and the
    /// model's variable of the state, input or parameter it holds).
    pub fn aliases(&self) -> Vec<Vec<VarId>> {
        let mut out = vec![Vec::new(); self.locals.len()];
        for (&v, l) in &self.operands {
            out[l.0 as usize].push(v);
        }
        for a in &mut out {
            a.sort();
        }
        out
    }

    /// The role of a local.
    pub fn role(&self, l: Local) -> Role {
        self.locals[l.0 as usize].role
    }

    /// The discretisation rule's name.
    pub fn discretization(&self) -> &'static str {
        self.rule.name
    }

    /// Whether the previous command is remembered (rules that need the present inputs, and a
    /// predictive design's first guess of an input that depends on itself).
    pub fn remembers_command(&self) -> bool {
        self.keeps_command
    }

    /// Whether a decided reference is extrapolated to `n + 1` (paper eq. (30)), so that the
    /// extrapolation order is a setting of the design.
    pub fn extrapolates(&self) -> bool {
        self.stmts
            .iter()
            .any(|s| matches!(s.kind, StmtKind::Extrapolate { .. }))
    }

    /// Whether a step can take a least-squares best and flag it
    /// ([`labc_core::Controller::clamped`]): the program inverts a range-limited function
    /// ([`StmtKind::Invert`]), whose argument is then moved into the range, or has a numeric
    /// block ([`StmtKind::Newton`]) that takes the best it reached where it finds no exact
    /// solution or a quotient ([`StmtKind::Divide`]) that takes its fallback where its pivot
    /// vanishes (`no_solution = best`, the default).
    pub fn saturates(&self) -> bool {
        self.stmts.iter().any(|s| match s.kind {
            StmtKind::Invert { .. } => true,
            StmtKind::Newton { .. } | StmtKind::Divide { .. } | StmtKind::SingularBlock { .. } => {
                self.no_solution == crate::model::NoSolution::Best
            }
            _ => false,
        })
    }

    /// The memory slots whose decided states take their last references in the design matrix
    /// `g(x̃)` (paper (26)): every slot for the per-step design, none for a predictive one, which
    /// solves its command at the measured state.
    pub fn design_matrix_slots(&self) -> &[MemorySlot] {
        if self.lead.is_some() {
            &[]
        } else {
            &self.memory
        }
    }

    /// Whether the step reads the references' accelerations `z̈_ref,n` (continuous time with
    /// analytic reference rates): its fourth argument.
    pub fn reads_accelerations(&self) -> bool {
        self.stmts
            .iter()
            .any(|s| matches!(&s.kind, StmtKind::ReadReferences { accel, .. } if !accel.is_empty()))
    }

    /// Whether the design is in continuous time (references' rates read, gains any `k > 0`).
    pub fn continuous(&self) -> bool {
        self.rule.reference_rate
    }

    /// Every numeric block's unknowns with their places in the warm-start memory.
    pub fn warm_slots(&self) -> Vec<(usize, Local)> {
        self.stmts
            .iter()
            .filter_map(|s| match &s.kind {
                StmtKind::Newton {
                    unknowns, offset, ..
                } => Some(
                    unknowns
                        .iter()
                        .enumerate()
                        .map(move |(k, &u)| (offset + k, u)),
                ),
                _ => None,
            })
            .flatten()
            .collect()
    }
}

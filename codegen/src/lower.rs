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
use crate::model::{ExtrapolationOrder, LeastSquaresAt, Model};
use std::collections::{HashMap, HashSet};

mod predictive;
pub use predictive::{FIXED_POINT_PASSES, NEWTON_PASSES};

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
    /// `local = num / den` where the pivot is usable, `|den| > PIVOT_EPS`. Where it vanishes (or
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
    rule: &'static Rule,
    operands: HashMap<VarId, Local>,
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
    preview: usize,
    /// Whether a statement reads the present inputs ([`Program::remembers_command`]).
    keeps_command: bool,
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

    /// The statements of one block, by its pattern.
    fn block(&mut self, lv: usize, bi: usize, block: &Block, b_node: &HashMap<usize, NodeId>) {
        let pattern = if self.rule.exact_map && matches!(block.solution, Solution::PolarPair { .. })
        {
            CHORD
        } else {
            block.solution.pattern_name()
        };
        let prov = |eq| at(lv, Some(bi + 1), pattern, eq);
        match &block.solution {
            Solution::PolarPair {
                rows,
                magnitude,
                angle,
                coef,
                offsets,
                rotation,
            } => {
                let [p1, p2] = self.rotated_targets(
                    (*angle, *rows, *offsets, *rotation, *coef),
                    b_node,
                    &prov,
                );
                self.is_angle[*angle] = true;
                let q = self.now_local(*angle);
                let measured = self.get(Role::State(*angle));
                let slot = self.slot(*angle);
                if self.rule.exact_map {
                    // The chord of an arc (41)–(44): the turn now, the speed once the angle's row
                    // has decided the turn rate.
                    self.push(
                        StmtKind::ChordAngle {
                            local: q,
                            p1,
                            p2,
                            measured,
                            slot,
                        },
                        prov(Some("(43)")),
                    );
                    self.pending_chords.push(PendingChord {
                        angle: *angle,
                        speed: *magnitude,
                        p: [p1, p2],
                    });
                    return;
                }
                self.push(
                    StmtKind::PolarAngle {
                        local: q,
                        p1,
                        p2,
                        measured,
                        slot,
                    },
                    prov(Some("(27)")),
                );
                // s = p1 cos q + p2 sin q, in this order of operations, with q the reference (28)
                // or the measured angle (13).
                let design = self.model.design.as_ref().expect("lowering needs a design");
                let (at, eq) = match design.least_squares {
                    LeastSquaresAt::Reference => (q, "(28)"),
                    LeastSquaresAt::Measured => (measured, "(13)"),
                };
                let qn = self.node(at);
                let cos_q = self.arena.call(Func::Cos, qn);
                let sin_q = self.arena.call(Func::Sin, qn);
                let (p1n, p2n) = (self.node(p1), self.node(p2));
                let a = self.arena.raw(Node::Mul(p1n, cos_q));
                let b = self.arena.raw(Node::Mul(p2n, sin_q));
                let expr = self.arena.raw(Node::Add(a, b));
                let local = self.unknown_local(*magnitude);
                self.push(StmtKind::Let { local, expr }, prov(Some(eq)));
            }
            Solution::RotationOffset {
                rows,
                magnitude,
                angle,
                coef,
                offsets,
                rotation,
                shift,
                lateral,
            } => {
                let [p1, p2] = self.rotated_targets(
                    (*angle, *rows, *offsets, *rotation, *coef),
                    b_node,
                    &prov,
                );
                let w = self.local(
                    Role::Lateral(*angle),
                    format!("w_{}", self.state_name(*angle)),
                );
                self.push(
                    StmtKind::Let {
                        local: w,
                        expr: *lateral,
                    },
                    prov(None),
                );
                self.is_angle[*angle] = true;
                let q = self.now_local(*angle);
                let measured = self.get(Role::State(*angle));
                let slot = self.slot(*angle);
                let unshifted = self.arena.as_const(*shift) == Some(0.0);
                let raw = if unshifted {
                    self.unknown_local(*magnitude)
                } else {
                    self.local(
                        Role::Shifted(*angle),
                        format!("s_{}", self.state_name(*angle)),
                    )
                };
                self.push(
                    StmtKind::RotationOffset {
                        angle: q,
                        magnitude: raw,
                        p1,
                        p2,
                        lateral: w,
                        measured,
                        slot,
                    },
                    prov(None),
                );
                if !unshifted {
                    let rn = self.node(raw);
                    let expr = self.arena.sub(rn, *shift);
                    let local = self.unknown_local(*magnitude);
                    self.push(StmtKind::Let { local, expr }, prov(None));
                }
            }
            Solution::Linear {
                row,
                unknown,
                coef,
                offset,
            } => {
                let pivot = self.pivot(*coef, *row, prov(None));
                let n = self.arena.sub(b_node[row], *offset);
                let local = self.unknown_local(*unknown);
                let fallback = self.fallback(*unknown);
                self.quotient(local, n, pivot, fallback, prov(None));
            }
            Solution::LinearSystem {
                rows,
                unknowns,
                matrix,
                offsets,
            } if rows.len() > 3 => {
                self.least_squares(rows, unknowns, matrix, offsets, b_node, prov(None));
            }
            Solution::LinearSystem {
                rows,
                unknowns,
                matrix,
                offsets,
            } => {
                let det = crate::patterns::determinant(&mut self.arena, matrix);
                let det_local = self.local(
                    Role::Det(rows[0]),
                    format!("det_{}", self.state_name(rows[0])),
                );
                self.push(
                    StmtKind::Let {
                        local: det_local,
                        expr: det,
                    },
                    prov(None),
                );
                let det_node = self.node(det_local);
                let rhs: Vec<NodeId> = rows
                    .iter()
                    .zip(offsets)
                    .map(|(r, &d)| self.arena.sub(b_node[r], d))
                    .collect();
                // Cramer's rule: column j replaced by the right-hand side.
                for (j, &u) in unknowns.iter().enumerate() {
                    let replaced: Vec<Vec<NodeId>> = matrix
                        .iter()
                        .zip(&rhs)
                        .map(|(row, &r)| {
                            let mut row = row.clone();
                            row[j] = r;
                            row
                        })
                        .collect();
                    let num = crate::patterns::determinant(&mut self.arena, &replaced);
                    let expr = self.arena.div(num, det_node);
                    let local = self.unknown_local(u);
                    self.push(StmtKind::Let { local, expr }, prov(None));
                }
                if self.arena.as_const(det).is_none() {
                    let unknowns = unknowns.iter().map(|&u| self.unknown_local(u)).collect();
                    self.push(
                        StmtKind::SingularBlock {
                            det: det_local,
                            unknowns,
                            matrix: matrix.clone(),
                            rhs,
                            row: rows[0],
                        },
                        prov(None),
                    );
                }
            }
            Solution::LeastSquares {
                rows,
                unknowns,
                matrix,
                offsets,
            } => {
                self.least_squares(rows, unknowns, matrix, offsets, b_node, prov(None));
            }
            Solution::Numeric {
                rows,
                unknowns,
                exprs,
                jacobian,
            } => {
                // The unknowns' locals; a sacrificed unknown's state variable in the block's
                // expressions stands for its reference.
                let locals: Vec<Local> = unknowns.iter().map(|&u| self.unknown_local(u)).collect();
                let subst: Vec<(VarId, NodeId)> = unknowns
                    .iter()
                    .zip(&locals)
                    .filter_map(|(u, &l)| match u {
                        Unknown::Sacrificed(i) => Some((self.model.state_vars[*i], l)),
                        Unknown::Input(_) => None,
                    })
                    .map(|(v, l)| (v, self.node(l)))
                    .collect();
                let sub = |lw: &mut Self, e: NodeId| {
                    lw.arena
                        .substitute(e, &|v| subst.iter().find(|s| s.0 == v).map(|s| s.1))
                };
                let residuals: Vec<NodeId> = exprs
                    .iter()
                    .zip(rows)
                    .map(|(&e, r)| {
                        let e = sub(self, e);
                        self.arena.sub(e, b_node[r])
                    })
                    .collect();
                let jacobian: Vec<Vec<NodeId>> = jacobian
                    .iter()
                    .map(|row| row.iter().map(|&e| sub(self, e)).collect())
                    .collect();
                let start: Vec<Option<Local>> = unknowns
                    .iter()
                    .map(|u| match u {
                        Unknown::Sacrificed(i) => Some(self.get(Role::State(*i))),
                        Unknown::Input(_) => None,
                    })
                    .collect();
                let offset = self.warm;
                self.warm += locals.len();
                self.push(
                    StmtKind::Newton {
                        unknowns: locals,
                        residuals,
                        jacobian,
                        start,
                        offset,
                        row: rows[0],
                    },
                    prov(None),
                );
            }
            Solution::Scalar {
                row,
                unknown,
                func,
                coef,
                offset,
            } => {
                let pivot = self.pivot(*coef, *row, prov(None));
                let n = self.arena.sub(b_node[row], *offset);
                let measured = match unknown {
                    Unknown::Sacrificed(i) => Some(self.get(Role::State(*i))),
                    Unknown::Input(_) => None,
                };
                // Where the pivot vanishes the argument is h of the unknown's fallback, so that
                // the inverse returns it: a sacrificed state's measured value; for an input, 0
                // (h(0) = 0 but exp(0) = 1), or 1 under ln (whose argument is then 0).
                let fallback = match (pivot, measured) {
                    (Pivot::Const(_), _) => None,
                    (Pivot::Guarded(..), m) => {
                        let expr = match (m, func) {
                            (Some(m), _) => {
                                let m = self.node(m);
                                Some(forward(&mut self.arena, *func, m))
                            }
                            (None, ScalarFunc::Exp) => Some(self.arena.constant(1.0)),
                            (None, _) => None,
                        };
                        expr.map(|expr| {
                            let l = self.local(
                                Role::HeldArg(*row),
                                format!("hm_{}", self.state_name(*row)),
                            );
                            self.push(StmtKind::Let { local: l, expr }, prov(None));
                            l
                        })
                    }
                };
                let arg = self.local(
                    Role::ScalarArg(*row),
                    format!("h_{}", self.state_name(*row)),
                );
                self.quotient(arg, n, pivot, fallback, prov(None));
                let local = self.unknown_local(*unknown);
                self.push(
                    StmtKind::Invert {
                        local,
                        func: *func,
                        arg,
                        measured,
                        row: *row,
                    },
                    prov(None),
                );
            }
        }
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

/// The expressions of a statement that take part in sharing (a numeric block's are evaluated
/// inside its iteration and stay as they are).
fn exprs_mut(kind: &mut StmtKind) -> Option<&mut NodeId> {
    match kind {
        StmtKind::Let { expr, .. } => Some(expr),
        StmtKind::Divide { num, .. } => Some(num),
        _ => None,
    }
}

/// Common sub-expressions over the whole program: every non-leaf node reached more than once
/// from the statements' expressions becomes a `Let` of a temporary before its first use.
fn share_subexpressions(p: &mut Program) {
    let roots: Vec<NodeId> = p
        .stmts
        .iter_mut()
        .filter_map(|s| exprs_mut(&mut s.kind).map(|e| *e))
        .collect();
    let uses = use_counts(&p.arena, &roots);
    let mut bound: HashMap<NodeId, NodeId> = HashMap::new();
    let mut out = Vec::with_capacity(p.stmts.len());
    let mut temps = 0;
    for mut s in std::mem::take(&mut p.stmts) {
        // A bound gives its local a new value: what was computed from the old one is stale.
        let changed: &[Local] = match &s.kind {
            StmtKind::Bound { local, .. } => std::slice::from_ref(local),
            StmtKind::BoundBlock { unknowns, .. } | StmtKind::SingularBlock { unknowns, .. } => {
                unknowns
            }
            _ => &[],
        };
        for local in changed {
            let var = p.locals[local.0 as usize].var;
            bound.retain(|k, _| !p.arena.depends_on(*k, var));
        }
        if exprs_mut(&mut s.kind).is_some() {
            let mut lets = Vec::new();
            let root = *exprs_mut(&mut s.kind).expect("has an expression");
            // A `Let`'s own value is its local; a quotient's numerator is shared like any node.
            let defines = match &s.kind {
                StmtKind::Let { local, .. } => Some(*local),
                _ => None,
            };
            let e = exprs_mut(&mut s.kind).expect("has an expression");
            *e = rewrite_tall(
                p,
                root,
                defines.is_some(),
                &uses,
                &mut bound,
                &mut lets,
                &mut temps,
            )
            .0;
            // Later uses of a `Let`'s value read its local, unless the value is a bare variable or
            // constant (then the original reads better and costs the same).
            let leaf = matches!(p.arena.node(root), Node::Var(_) | Node::Const(_));
            if let (Some(l), false) = (defines, leaf) {
                let var = p.locals[l.0 as usize].var;
                let node = p.arena.var(var);
                bound.entry(root).or_insert(node);
            }
            for (local, expr) in lets {
                out.push(Stmt {
                    kind: StmtKind::Let { local, expr },
                    provenance: Provenance {
                        note: "shared sub-expression".into(),
                        equation: None,
                        ..s.provenance.clone()
                    },
                });
            }
        }
        out.push(s);
    }
    p.stmts = out;
}

/// How often each node is reached from `roots`, counting a node's children once per node.
pub(crate) fn use_counts(arena: &Arena, roots: &[NodeId]) -> HashMap<NodeId, usize> {
    let mut uses: HashMap<NodeId, usize> = HashMap::new();
    let mut visited = HashSet::new();
    let mut stack: Vec<NodeId> = roots.to_vec();
    for &r in roots {
        *uses.entry(r).or_default() += 1;
    }
    while let Some(n) = stack.pop() {
        if !visited.insert(n) {
            continue;
        }
        for c in arena.children(n) {
            *uses.entry(c).or_default() += 1;
            stack.push(c);
        }
    }
    uses
}

/// The tallest expression a statement keeps inline: a taller one is cut into temporaries, so
/// that emitted code nests no deeper than this (a compiler, like every pass here, recurses
/// along an expression), whatever the length of a row.
pub const SPLIT_HEIGHT: usize = 24;

/// `id` with every shared node replaced by its temporary, and every node whose inline tree would
/// be [`SPLIT_HEIGHT`] tall bound to one too, and the height of the tree it leaves inline; new
/// temporaries are appended to `lets` in dependency order.
fn rewrite_tall(
    p: &mut Program,
    id: NodeId,
    is_root: bool,
    uses: &HashMap<NodeId, usize>,
    bound: &mut HashMap<NodeId, NodeId>,
    lets: &mut Vec<(Local, NodeId)>,
    temps: &mut usize,
) -> (NodeId, usize) {
    if let Some(&t) = bound.get(&id) {
        return (t, 1);
    }
    let node = p.arena.node(id);
    let mut one = |p: &mut Program, a: NodeId| rewrite_tall(p, a, false, uses, bound, lets, temps);
    let (rebuilt, height) = match node {
        Node::Const(_) | Node::Var(_) => return (id, 1),
        Node::Add(a, b) | Node::Mul(a, b) | Node::Div(a, b) | Node::Atan2(a, b) => {
            let (a2, ha) = one(p, a);
            let (b2, hb) = one(p, b);
            let n = p.arena.raw(match node {
                Node::Add(..) => Node::Add(a2, b2),
                Node::Mul(..) => Node::Mul(a2, b2),
                Node::Div(..) => Node::Div(a2, b2),
                _ => Node::Atan2(a2, b2),
            });
            (n, 1 + ha.max(hb))
        }
        Node::Neg(a) => {
            let (a2, h) = one(p, a);
            (p.arena.raw(Node::Neg(a2)), 1 + h)
        }
        Node::Powi(a, n) => {
            let (a2, h) = one(p, a);
            (p.arena.raw(Node::Powi(a2, n)), 1 + h)
        }
        Node::Call(f, a) => {
            let (a2, h) = one(p, a);
            (p.arena.raw(Node::Call(f, a2)), 1 + h)
        }
    };
    // A negated leaf costs nothing to repeat and reads better inline.
    let trivial =
        matches!(node, Node::Neg(a) if matches!(p.arena.node(a), Node::Var(_) | Node::Const(_)));
    let shared = uses.get(&id).copied().unwrap_or(0) > 1;
    if !is_root && !trivial && (shared || height >= SPLIT_HEIGHT) {
        let var = p.arena.new_var(format!("t{}", *temps));
        let l = Local(p.locals.len() as u32);
        p.locals.push(LocalInfo {
            role: Role::Temp(*temps),
            var,
            stage: 0,
        });
        p.operands.insert(var, l);
        *temps += 1;
        lets.push((l, rebuilt));
        let t = p.arena.var(var);
        // Only a shared node is looked up again; a cut is where the tree was.
        bound.insert(id, t);
        return (t, 1);
    }
    (rebuilt, height)
}

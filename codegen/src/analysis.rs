//! Structural analysis of a design: which rows decide which unknowns, level by level
//! and the closed-form pattern that solves each block.
//!
//! Level 1 is the tracked rows: their unknowns are the inputs they contain and the sacrificed
//! states appearing in them (which take their references, paper step (v)). Each next level is the
//! rows of the sacrificed states just decided; a row that contains an undetermined input has those
//! inputs as unknowns and uses measured values for every state, a row without one would decide
//! further sacrificed references. Within a level, rows and unknowns form an incidence graph; its
//! block-triangular decomposition (a perfect matching, then strongly connected
//! components) gives the blocks in solution order. A block that decides an input uses measured
//! values for every other state (as the paper's (18) does); a block that decides only sacrificed
//! references takes the references already decided in this level. Each block is then matched
//! against the pattern library; a block no pattern matches is where the numeric fallback goes.

use crate::blt::{block_triangular, BltError};
use crate::expr::{Arena, NodeId, VarId};
use crate::model::Model;
use crate::patterns::solve_block;

/// An unknown of the `A u = b` system.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Unknown {
    /// Input `j`.
    Input(usize),
    /// The reference of sacrificed state `i` (`z̄_ez`).
    Sacrificed(usize),
}

/// How one block is solved: each variant is one pattern of the library, or the numeric fallback.
#[derive(Clone, Debug)]
pub enum Solution {
    /// Polar pair: `c·s·M·[cos q; sin q] + d = b` for the block's two rows, with `M` a constant
    /// orthogonal matrix (any arrangement of signs, a swap of the rows or a fixed rotation) and `c`,
    /// `d` free of `s` and `q`. Then `p = Mᵀ (b − d) / c`, `q = atan2(p2, p1)` on the branch
    /// nearest the measured `q`, and `s = p1 cos q + p2 sin q` (paper eqs. (27)–(28)).
    PolarPair {
        /// The two rows, in the order of `M`'s rows.
        rows: [usize; 2],
        /// The magnitude unknown `s`.
        magnitude: Unknown,
        /// The sacrificed state whose reference is the angle `q`.
        angle: usize,
        /// `c`.
        coef: NodeId,
        /// `d`, per row.
        offsets: [NodeId; 2],
        /// `Mᵀ`.
        rotation: [[f64; 2]; 2],
    },
    /// Rotation with a known offset: `c·M·R(q)·[s + a; w] + d = b`, with `R(q)` the rotation by
    /// `q` and `w`, `a` known (the vessel: sway velocity `w = v` measured). Then
    /// `p = Mᵀ (b − d) / c`, `s + a = √(|p|² − w²)` (forward), `q = atan2(p2, p1) − atan2(w, s + a)`;
    /// when `|p| < |w|` there is no exact solution and the least-squares best `s + a = 0` is used.
    RotationOffset {
        /// The two rows, in the order of `M`'s rows.
        rows: [usize; 2],
        /// The unknown `s`.
        magnitude: Unknown,
        /// The sacrificed state whose reference is `q`.
        angle: usize,
        /// `c`.
        coef: NodeId,
        /// `d`, per row.
        offsets: [NodeId; 2],
        /// `Mᵀ`.
        rotation: [[f64; 2]; 2],
        /// `a`, free of `s` and `q`.
        shift: NodeId,
        /// `w`, free of `s` and `q`.
        lateral: NodeId,
    },
    /// Linear in one unknown: `a·s + d = b` → `s = (b − d)/a`, guarded for `a ≈ 0`.
    Linear {
        /// The row.
        row: usize,
        /// The unknown.
        unknown: Unknown,
        /// `a`, free of the unknown.
        coef: NodeId,
        /// `d`, free of the unknown.
        offset: NodeId,
    },
    /// A square block linear in its unknowns: `A(x) s + d = b`, solved by the closed-form inverse
    /// (2×2 or 3×3, Cramer's rule) with the determinant guarded, or (4×4 to 6×6) by the
    /// fixed-size SVD of the least-squares solve.
    LinearSystem {
        /// The rows.
        rows: Vec<usize>,
        /// The unknowns, in the order of `A`'s columns.
        unknowns: Vec<Unknown>,
        /// `A`, by row.
        matrix: Vec<Vec<NodeId>>,
        /// `d`, per row.
        offsets: Vec<NodeId>,
    },
    /// A non-square level linear in its unknowns (more inputs than rows, or more rows than
    /// unknowns): `A(x) s + d = b` by the minimum-norm least-squares solution `s = A⁺ (b − d)`
    /// (a fixed-size SVD, singular values below 1e-10 times the largest treated as zero).
    LeastSquares {
        /// The rows.
        rows: Vec<usize>,
        /// The unknowns, in the order of `A`'s columns.
        unknowns: Vec<Unknown>,
        /// `A`, by row.
        matrix: Vec<Vec<NodeId>>,
        /// `d`, per row.
        offsets: Vec<NodeId>,
    },
    /// The numeric fallback: `e(s) = b` solved by Levenberg–Marquardt with the symbolic Jacobian,
    /// sacrificed unknowns started at their measured values (the solution nearest them), inputs
    /// warm-started from the previous step's solution; non-convergence is a step error.
    Numeric {
        /// The rows.
        rows: Vec<usize>,
        /// The unknowns.
        unknowns: Vec<Unknown>,
        /// `e_i`, per row, in terms of the unknowns' variables.
        exprs: Vec<NodeId>,
        /// `∂e_i/∂s_j`.
        jacobian: Vec<Vec<NodeId>>,
    },
    /// An invertible scalar function of one unknown: `a·h(s) + d = b` → `s = h⁻¹((b − d)/a)`, its
    /// domain checked at run time.
    Scalar {
        /// The row.
        row: usize,
        /// The unknown.
        unknown: Unknown,
        /// `h`.
        func: ScalarFunc,
        /// `a`.
        coef: NodeId,
        /// `d`.
        offset: NodeId,
    },
}

impl Solution {
    /// The solution with `f` applied to each of its expressions (coefficients, offsets,
    /// matrices, a numeric block's residuals and Jacobian), in a fixed order.
    pub fn map_exprs(&self, f: &mut dyn FnMut(NodeId) -> NodeId) -> Solution {
        let mut s = self.clone();
        match &mut s {
            Solution::PolarPair { coef, offsets, .. } => {
                *coef = f(*coef);
                offsets.iter_mut().for_each(|o| *o = f(*o));
            }
            Solution::RotationOffset {
                coef,
                offsets,
                shift,
                lateral,
                ..
            } => {
                *coef = f(*coef);
                offsets.iter_mut().for_each(|o| *o = f(*o));
                *shift = f(*shift);
                *lateral = f(*lateral);
            }
            Solution::Linear { coef, offset, .. } | Solution::Scalar { coef, offset, .. } => {
                *coef = f(*coef);
                *offset = f(*offset);
            }
            Solution::LinearSystem {
                matrix, offsets, ..
            }
            | Solution::LeastSquares {
                matrix, offsets, ..
            } => {
                matrix.iter_mut().flatten().for_each(|e| *e = f(*e));
                offsets.iter_mut().for_each(|e| *e = f(*e));
            }
            Solution::Numeric {
                exprs, jacobian, ..
            } => {
                exprs.iter_mut().for_each(|e| *e = f(*e));
                jacobian.iter_mut().flatten().for_each(|e| *e = f(*e));
            }
        }
        s
    }

    /// Every expression of the solution ([`Solution::map_exprs`]'s order).
    pub fn exprs(&self) -> Vec<NodeId> {
        let mut out = Vec::new();
        self.map_exprs(&mut |e| {
            out.push(e);
            e
        });
        out
    }

    /// The pattern's name, as used in explanations and generated comments.
    pub fn pattern_name(&self) -> &'static str {
        match self {
            Solution::PolarPair { .. } => "polar pair",
            Solution::RotationOffset { .. } => "rotation with a known offset",
            Solution::Linear { .. } => "linear in one unknown",
            Solution::LinearSystem { .. } => "linear system",
            Solution::Scalar { .. } => "invertible scalar function",
            Solution::Numeric { .. } => "numeric (Levenberg–Marquardt)",
            Solution::LeastSquares { .. } => "least squares (A⁺ b)",
        }
    }
}

/// The functions the scalar pattern inverts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScalarFunc {
    /// `tan s`, inverted by `atan` on the branch nearest the measured `s` (a period of π).
    Tan,
    /// `atan s`, inverted by `tan` on (−π/2, π/2).
    Atan,
    /// `sin s`, inverted by `asin` on [−1, 1].
    Sin,
    /// `asin s`, inverted by `sin` on [−π/2, π/2].
    Asin,
    /// `exp s`, inverted by `ln` on (0, ∞).
    Exp,
    /// `ln s`, inverted by `exp`.
    Ln,
    /// `sinh s`, inverted by `asinh`.
    Sinh,
    /// `tanh s`, inverted by `atanh` on (−1, 1).
    Tanh,
    /// `s^n` with `n` odd, inverted by the real `n`-th root.
    OddPower(i32),
}
/// One block of a level.
#[derive(Clone, Debug)]
pub struct Block {
    /// Rows (state indices) of the block.
    pub rows: Vec<usize>,
    /// Unknowns decided by the block.
    pub unknowns: Vec<Unknown>,
    /// How the block is solved.
    pub solution: Solution,
}

/// One level of the derivation.
#[derive(Clone, Debug)]
pub struct Level {
    /// The blocks, solvable in order.
    pub blocks: Vec<Block>,
}

/// The derived structure of a controller.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Levels in solution order.
    pub levels: Vec<Level>,
    /// Sacrificed states whose reference is decided, in the order they are decided.
    pub decided: Vec<usize>,
    /// States no level decides (internal dynamics: measured values are used): sacrificed states
    /// no level needed, and the states declared `internal`.
    pub internal: Vec<usize>,
    /// Arena variables standing for `z̄_ez,n` of a sacrificed state in the blocks of the level that
    /// decides it, after the block deciding it (there the reference, not the measurement, holds).
    pub reference_vars: Vec<(usize, VarId)>,
    /// The structure choice's notes: each declared-sacrificed state made internal dynamics
    /// because deciding it needs a pivot that vanishes at rest, or kept decided despite that
    /// (see [`crate::derive`]); empty when the declared structure was kept as it is.
    pub structure: Vec<String>,
    /// The change of input coordinates the plan was derived in, when the declared inputs reach
    /// the tracked rows only in combination ([`crate::combine`]); its unknowns `Input(k)` are
    /// then the combinations.
    pub inputs: Option<Box<crate::combine::InputChange>>,
}

impl Plan {
    /// The model the plan was derived in: the declared one, or the one in combined input
    /// coordinates ([`Plan::inputs`]).
    pub fn design_model<'a>(&'a self, declared: &'a Model) -> &'a Model {
        self.inputs.as_ref().map_or(declared, |c| &c.model)
    }
}

/// Why a plan cannot be derived. Each variant names the rows (state indices) and unknowns
/// involved, so that the error can be shown on the `der(…)` rows it is about
/// ([`AnalysisError::rows`]) with a message naming the real obstacle ([`AnalysisError::message`]).
#[derive(Clone, Debug, PartialEq)]
pub enum AnalysisError {
    /// No row reachable from the tracked states contains these inputs.
    UndeterminedInputs {
        /// The inputs.
        inputs: Vec<usize>,
        /// The rows of the last level examined.
        rows: Vec<usize>,
    },
    /// A level's inputs and undecided sacrificed states are fewer than its rows.
    TooFewUnknowns {
        /// The level.
        level: usize,
        /// Its rows.
        rows: Vec<usize>,
        /// Every unknown it could have.
        unknowns: Vec<Unknown>,
        /// States declared `internal` that appear in its rows.
        internal: Vec<usize>,
    },
    /// A row of level ≥ 2 holds neither an undetermined input nor an undecided sacrificed state.
    NothingToSteer {
        /// The level.
        level: usize,
        /// The row.
        row: usize,
    },
    /// A tracked row holds no input and no sacrificed state.
    TrackedUnsteerable {
        /// The row.
        row: usize,
    },
    /// A level has more or fewer unknowns than rows.
    NotSquare {
        /// The level.
        level: usize,
        /// Its rows.
        rows: Vec<usize>,
        /// Its unknowns.
        unknowns: Vec<Unknown>,
    },
    /// A level's rows cannot each decide a different unknown.
    Singular {
        /// The level.
        level: usize,
        /// Its rows.
        rows: Vec<usize>,
        /// Its unknowns.
        unknowns: Vec<Unknown>,
        /// The rows left without an unknown.
        unmatched: Vec<usize>,
    },
    /// A block is matched structurally (each row to its own unknown) but its Jacobian is
    /// singular at every generic point: its unknowns reach its rows only in combination.
    RankDeficient {
        /// The block's rows.
        rows: Vec<usize>,
        /// The block's unknowns.
        unknowns: Vec<Unknown>,
        /// The Jacobian's generic rank.
        rank: usize,
    },
    /// No closed-form pattern solves a block.
    NoPattern {
        /// The block's rows.
        rows: Vec<usize>,
        /// The block's unknowns.
        unknowns: Vec<Unknown>,
    },
    /// Sacrificed references are decided but no input is left to steer them.
    Unsteered {
        /// The sacrificed states.
        states: Vec<usize>,
    },
    /// `reference_rates = analytic`: the reference a row decides has no derivative the chain rule
    /// can take.
    NoAnalyticRate {
        /// The row of the decided state.
        row: usize,
        /// Why, with the model's names.
        reason: String,
    },
    /// `cascade = predictive`: the lead-shifted design of a row needs something this step decides
    /// in order to decide it (a circular prediction), or a decision later than its decider makes.
    NoPredictive {
        /// The row.
        row: usize,
        /// Why, with the model's names.
        reason: String,
    },
    /// `discretization = exact`: a row has no exact zero-order-hold map the derivation knows.
    NoExactMap {
        /// The row.
        row: usize,
        /// Why, with the model's names.
        reason: String,
    },
}

impl AnalysisError {
    /// The rows the error is about, where it is shown.
    pub fn rows(&self) -> Vec<usize> {
        match self {
            AnalysisError::UndeterminedInputs { rows, .. }
            | AnalysisError::NotSquare { rows, .. }
            | AnalysisError::TooFewUnknowns { rows, .. }
            | AnalysisError::NoPattern { rows, .. }
            | AnalysisError::RankDeficient { rows, .. } => rows.clone(),
            AnalysisError::Singular { unmatched, .. } => unmatched.clone(),
            AnalysisError::NothingToSteer { row, .. }
            | AnalysisError::TrackedUnsteerable { row }
            | AnalysisError::NoExactMap { row, .. }
            | AnalysisError::NoPredictive { row, .. }
            | AnalysisError::NoAnalyticRate { row, .. } => vec![*row],
            AnalysisError::Unsteered { states } => states.clone(),
        }
    }

    /// The message, with the model's names.
    pub fn message(&self, model: &Model) -> String {
        let row = |r: &usize| format!("`der({})`", model.states[*r]);
        let rows = |rs: &[usize]| rs.iter().map(row).collect::<Vec<_>>().join(", ");
        let unk = |us: &[Unknown]| {
            us.iter()
                .map(|&u| match u {
                    Unknown::Input(j) => format!("input `{}`", model.inputs[j]),
                    Unknown::Sacrificed(i) => format!("sacrificed `{}`", model.states[i]),
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        match self {
            AnalysisError::UndeterminedInputs { inputs, .. } => {
                let names: Vec<String> = inputs
                    .iter()
                    .map(|&j| format!("`{}`", model.inputs[j]))
                    .collect();
                format!(
                    "input(s) {} are not determined: no row reachable from the tracked states contains them",
                    names.join(", ")
                )
            }
            AnalysisError::TooFewUnknowns {
                level,
                rows: rs,
                unknowns,
                internal,
            } => {
                let because = if internal.is_empty() {
                    String::new()
                } else {
                    let names: Vec<String> = internal
                        .iter()
                        .map(|&i| format!("`{}`", model.states[i]))
                        .collect();
                    format!(
                        "; {} appear(s) in these rows but {} declared `internal`",
                        names.join(", "),
                        if internal.len() == 1 { "is" } else { "are" }
                    )
                };
                format!(
                    "level {level} has {} row(s) ({}) but only {} unknown(s) ({}), so it has no exact \
                     solution (nor a least-squares one: it is not linear in them){because}",
                    rs.len(),
                    rows(rs),
                    unknowns.len(),
                    unk(unknowns)
                )
            }
            AnalysisError::NothingToSteer { level, row: r } => format!(
                "the row {} (level {level}) contains neither an undetermined input nor an undecided \
                 sacrificed state, so its sacrificed reference cannot be honoured",
                row(r)
            ),
            AnalysisError::TrackedUnsteerable { row: r } => format!(
                "the tracked row {} contains no input and no sacrificed state: it cannot be steered",
                row(r)
            ),
            AnalysisError::NotSquare {
                level,
                rows: rs,
                unknowns,
            } => format!(
                "level {level} has {} row(s) ({}) but {} unknown(s) ({}); a non-square level is solved \
                 by least squares only when it is linear in its unknowns and has at most {} of each",
                rs.len(),
                rows(rs),
                unknowns.len(),
                unk(unknowns),
                labc_core::portable::MAX_BLOCK_UNKNOWNS
            ),
            AnalysisError::Singular {
                level,
                rows: rs,
                unknowns,
                unmatched,
            } => format!(
                "level {level} is structurally singular: the rows {} cannot each decide a different one of \
                 the unknowns ({}); left without an unknown: {}",
                rows(rs),
                unk(unknowns),
                rows(unmatched)
            ),
            AnalysisError::RankDeficient {
                rows: rs,
                unknowns,
                rank,
            } => format!(
                "the block of rows {} in unknowns {} is matched row for row, but its Jacobian has rank {rank} of {} at every generic point (random states and parameters): the unknowns reach these rows only in combination (dependent columns, such as two inputs that enter only through their sum), so no step can solve it. Declare the combinations that reach them as the inputs (for a drive commanded by its wheel speeds, their mean and their difference), so that a sacrificed state can supply the missing rank",
                rows(rs),
                unk(unknowns),
                unknowns.len()
            ),
            AnalysisError::NoPattern { rows: rs, unknowns } => format!(
                "no closed-form pattern (linear in one unknown, linear system, invertible scalar function, polar pair, rotation with a known offset) matches the block of rows {} in \
                 unknowns {}, and the numeric fallback cannot solve it (an unknown has no effect on the rows)",
                rows(rs),
                unk(unknowns)
            ),
            AnalysisError::NoPredictive { row: r, reason } => format!(
                "the predictive (lead-shifted) design of the row {} cannot be derived: {reason}. \
                 It plans each step from the present state, the past decisions and the model's \
                 predictions. Use `cascade = per_step` (the paper's design) for this plant",
                row(r)
            ),
            AnalysisError::NoExactMap { row: r, reason } => format!(
                "the row {} has no exact zero-order-hold map: {reason}. `discretization = exact` \
                 derives rows driven by inputs and parameters alone (where the Euler step is exact) \
                 and the unicycle pair `s cos q`, `s sin q` with `s` an input and `q` turned by \
                 inputs alone (the chord of an arc, paper (38)–(44)); use `euler`, `trapezoidal` \
                 or `continuous` for this plant",
                row(r)
            ),
            AnalysisError::NoAnalyticRate { row: r, reason } => format!(
                "the rate of the reference of `{}` (decided for the row {}) has no analytic form: \
                 {reason}; use `reference_rates = backward;` (paper Remark 1)",
                model.states[*r],
                row(r)
            ),
            AnalysisError::Unsteered { states } => {
                let names: Vec<String> = states
                    .iter()
                    .map(|&r| format!("`{}`", model.states[r]))
                    .collect();
                format!(
                    "the references of sacrificed state(s) {} are decided but no input is left to steer them; \
                     such structures are not supported yet",
                    names.join(", ")
                )
            }
        }
    }
}

/// What the patterns see of a derivation: the model and the arena they extend.
pub(crate) struct Ctx<'a> {
    pub(crate) model: &'a Model,
    pub(crate) arena: &'a mut Arena,
    reference_vars: Vec<(usize, VarId)>,
}

impl Ctx<'_> {
    /// The arena variable of an unknown.
    pub(crate) fn var_of(&self, u: Unknown) -> VarId {
        match u {
            Unknown::Input(j) => self.model.input_vars[j],
            Unknown::Sacrificed(i) => self.model.state_vars[i],
        }
    }
}

/// Derives the level/block plan of a model with a design. The arena is extended with the
/// coefficient expressions of the solutions.
///
/// Level by level: the unknowns of each row (inputs first, sacrificed states as needed), then the level's
/// blocks in block-triangular order, each solved by a pattern (block-triangular order, a pattern per block); the
/// sacrificed states a level decides give the rows of the next, until every input is determined.
pub fn derive_plan(model: &Model, arena: &mut Arena) -> Result<Plan, AnalysisError> {
    let design = model.design.as_ref().expect("derive_plan needs a design");
    let mut d = Derivation {
        ctx: Ctx {
            model,
            arena,
            reference_vars: Vec::new(),
        },
        known_inputs: vec![false; model.inputs.len()],
        decided: vec![false; model.states.len()],
        sacrificed: &design.sacrificed,
        internal: &design.internal,
        reach: input_reach(model, &design.sacrificed),
        numeric_only: design.solve == crate::model::SolveWith::Numeric,
    };
    let mut levels = Vec::new();
    let mut decided_order = Vec::new();
    let mut rows: Vec<usize> = design.tracked.clone();
    let mut last_rows: Vec<usize> = Vec::new();
    while d.known_inputs.iter().any(|k| !k) {
        if rows.is_empty() {
            return Err(AnalysisError::UndeterminedInputs {
                inputs: (0..model.inputs.len())
                    .filter(|&j| !d.known_inputs[j])
                    .collect(),
                rows: last_rows,
            });
        }
        let level_no = levels.len() + 1;
        let (level, mut newly_decided) = match d.choose_unknowns(level_no, &rows) {
            Ok(row_unknowns) => d.solve_level(level_no, &rows, &row_unknowns)?,
            Err(e @ (AnalysisError::NotSquare { .. } | AnalysisError::TooFewUnknowns { .. })) => {
                d.least_squares_level(&rows, &e).ok_or(e)?
            }
            Err(e) => return Err(e),
        };
        levels.push(level);
        newly_decided.sort();
        decided_order.extend(newly_decided.iter().copied());
        last_rows = std::mem::replace(&mut rows, newly_decided);
    }
    if !rows.is_empty() {
        // The last level decided sacrificed references whose rows were never used: those rows
        // contain no undetermined input, so the references could not be honoured.
        return Err(AnalysisError::Unsteered { states: rows });
    }
    let mut internal: Vec<usize> = design
        .sacrificed
        .iter()
        .chain(&design.internal)
        .copied()
        .filter(|&i| !d.decided[i])
        .collect();
    internal.sort();
    let plan = Plan {
        levels,
        decided: decided_order,
        internal,
        reference_vars: d.ctx.reference_vars,
        structure: Vec::new(),
        inputs: None,
    };
    if design.discretization == crate::model::Discretization::Exact {
        check_exact_map(model, &plan, d.ctx.arena)?;
    }
    Ok(plan)
}

/// Checks that every row of the plan has an exact zero-order-hold map (`discretization = exact`):
/// the rows of a polar pair must be the unicycle's chord of an arc — `c s cos q`, `c s sin q` with
/// `s` an input, `c` free of states, no other terms, and `q`'s own row driven by inputs and
/// parameters alone, without `s` (the speed is decided after the turn) — and every other row must be
/// driven by inputs and parameters alone.
fn check_exact_map(model: &Model, plan: &Plan, arena: &Arena) -> Result<(), AnalysisError> {
    let names_of = |e: NodeId| -> Vec<String> {
        let vars = arena.vars_of(e);
        model
            .state_vars
            .iter()
            .zip(&model.states)
            .filter(|(v, _)| vars.contains(v))
            .map(|(_, n)| format!("`{n}`"))
            .collect()
    };
    let fail = |row: usize, reason: String| Err(AnalysisError::NoExactMap { row, reason });
    for (li, level) in plan.levels.iter().enumerate() {
        for block in &level.blocks {
            match &block.solution {
                Solution::PolarPair {
                    rows,
                    magnitude,
                    angle,
                    coef,
                    offsets,
                    ..
                } => {
                    let Unknown::Input(j) = *magnitude else {
                        return fail(
                            rows[0],
                            "the magnitude of its polar pair is a sacrificed state, not an input held over the sample".into(),
                        );
                    };
                    if let Some(&d) = offsets.iter().find(|&&d| arena.as_const(d) != Some(0.0)) {
                        return fail(
                            rows[0],
                            format!(
                                "besides `s cos q`, `s sin q` its polar pair has the term `{}`",
                                arena.display(d)
                            ),
                        );
                    }
                    let in_coef = names_of(*coef);
                    if !in_coef.is_empty() {
                        return fail(
                            rows[0],
                            format!(
                                "the factor `{}` of its polar pair depends on the state ({})",
                                arena.display(*coef),
                                in_coef.join(", ")
                            ),
                        );
                    }
                    let turn = model.rhs[*angle];
                    let in_turn = names_of(turn);
                    if !in_turn.is_empty() {
                        return fail(
                            *angle,
                            format!(
                                "the turn rate of the angle `{}` depends on the state ({})",
                                model.states[*angle],
                                in_turn.join(", ")
                            ),
                        );
                    }
                    // The speed is decided after the next level's rows: none of them may use it.
                    if let Some(&r) = plan
                        .levels
                        .get(li + 1)
                        .into_iter()
                        .flat_map(|l| l.blocks.iter().flat_map(|b| &b.rows))
                        .find(|&&r| arena.vars_of(model.rhs[r]).contains(&model.input_vars[j]))
                    {
                        return fail(
                            r,
                            format!(
                                "it contains the speed `{}`, which the chord of an arc decides only after this row's turn",
                                model.inputs[j]
                            ),
                        );
                    }
                }
                _ => {
                    for &r in &block.rows {
                        let in_row = names_of(model.rhs[r]);
                        if !in_row.is_empty() {
                            return fail(
                                r,
                                format!(
                                    "its right side depends on the state ({})",
                                    in_row.join(", ")
                                ),
                            );
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

/// The state of a derivation between levels.
struct Derivation<'a> {
    ctx: Ctx<'a>,
    /// Inputs decided by an earlier block.
    known_inputs: Vec<bool>,
    /// Sacrificed states whose reference an earlier block decided.
    decided: Vec<bool>,
    /// The design's sacrificed states.
    sacrificed: &'a [usize],
    /// The design's internal states.
    internal: &'a [usize],
    /// Per state, in how many levels its own row reaches an input ([`input_reach`]).
    reach: Vec<usize>,
    /// Every block by the numeric fallback (`solve = numeric;`).
    numeric_only: bool,
}

/// At most this many choices of sacrificed unknowns are tried for one level.
const MAX_CHOICES: usize = 10_000;

/// The row × unknown incidence as indices into `unknowns`.
fn incidence(per_row: &[Vec<Unknown>], unknowns: &[Unknown]) -> Vec<Vec<usize>> {
    per_row
        .iter()
        .map(|us| {
            us.iter()
                .map(|u| match unknowns.iter().position(|v| v == u) {
                    Some(k) => k,
                    None => panic!("unknown {u:?} is not listed"),
                })
                .collect()
        })
        .collect()
}

/// For each state, in how many levels its own row reaches an input: 1 when the row contains an
/// input, else one more than the best sacrificed state in it; `usize::MAX` when it never does.
fn input_reach(model: &Model, sacrificed: &[usize]) -> Vec<usize> {
    let n = model.states.len();
    let mut reach = vec![usize::MAX; n];
    for (i, r) in reach.iter_mut().enumerate() {
        if model.g[i]
            .iter()
            .any(|&g| model.arena.as_const(g) != Some(0.0))
        {
            *r = 1;
        }
    }
    // Bellman–Ford style relaxation; at most n rounds.
    for _ in 0..n {
        let mut changed = false;
        for i in 0..n {
            let vars = model.arena.vars_of(model.rhs[i]);
            let best = sacrificed
                .iter()
                .filter(|&&s| s != i && vars.contains(&model.state_vars[s]))
                .map(|&s| reach[s])
                .min()
                .unwrap_or(usize::MAX);
            if best != usize::MAX && best + 1 < reach[i] {
                reach[i] = best + 1;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    reach
}

/// The `k`-subsets of `0..n` in lexicographic order (so the most preferred candidates first).
struct Combinations {
    n: usize,
    current: Option<Vec<usize>>,
}

impl Combinations {
    fn new(n: usize, k: usize) -> Self {
        Combinations {
            n,
            current: (k <= n).then(|| (0..k).collect()),
        }
    }
}

impl Iterator for Combinations {
    type Item = Vec<usize>;

    fn next(&mut self) -> Option<Vec<usize>> {
        let out = self.current.clone()?;
        let k = out.len();
        let mut c = out.clone();
        // Advance: the rightmost index that can move, then reset the ones after it.
        let mut i = k;
        loop {
            if i == 0 {
                self.current = None;
                break;
            }
            i -= 1;
            if c[i] < self.n - k + i {
                c[i] += 1;
                for j in i + 1..k {
                    c[j] = c[j - 1] + 1;
                }
                self.current = Some(c);
                break;
            }
        }
        Some(out)
    }
}

impl Derivation<'_> {
    /// The unknowns of a level and, per row, those it contains. Every undetermined input of the
    /// level's rows is an unknown; sacrificed states are added only as far as the inputs alone
    /// cannot give a square, structurally nonsingular system, preferring states that appear only
    /// outside functions of bounded range (so that any target has a solution), then those whose
    /// own row reaches an input in the fewest levels, then declaration order. A sacrificed state
    /// of the rows that is not chosen takes its measured value here.
    fn choose_unknowns(
        &self,
        level: usize,
        rows: &[usize],
    ) -> Result<Vec<Vec<Unknown>>, AnalysisError> {
        let model = self.ctx.model;
        let mut inputs: Vec<usize> = Vec::new();
        let mut candidates: Vec<usize> = Vec::new();
        let mut internal_seen: Vec<usize> = Vec::new();
        for &r in rows {
            let row_inputs: Vec<usize> = (0..model.inputs.len())
                .filter(|&j| {
                    !self.known_inputs[j] && self.ctx.arena.as_const(model.g[r][j]) != Some(0.0)
                })
                .collect();
            let row_sacrificed = self.undecided_in(r);
            if row_inputs.is_empty() && row_sacrificed.is_empty() {
                return Err(if level == 1 {
                    AnalysisError::TrackedUnsteerable { row: r }
                } else {
                    AnalysisError::NothingToSteer { level, row: r }
                });
            }
            inputs.extend(row_inputs);
            candidates.extend(row_sacrificed);
            let vars = self.ctx.arena.vars_of(model.rhs[r]);
            internal_seen.extend(
                self.internal
                    .iter()
                    .copied()
                    .filter(|&i| vars.contains(&model.state_vars[i])),
            );
        }
        for list in [&mut inputs, &mut candidates, &mut internal_seen] {
            list.sort();
            list.dedup();
        }
        // Preference: a state that appears only outside bounded functions (solvable for any
        // target), then the fewest levels to an input, then declaration order.
        let bounded: Vec<bool> = (0..model.states.len())
            .map(|i| rows.iter().any(|&r| self.inside_bounded(model.rhs[r], i)))
            .collect();
        candidates.sort_by_key(|&i| (bounded[i], self.reach[i], i));
        let all_unknowns = |chosen: &[usize]| -> Vec<Unknown> {
            inputs
                .iter()
                .map(|&j| Unknown::Input(j))
                .chain(chosen.iter().map(|&i| Unknown::Sacrificed(i)))
                .collect()
        };
        if inputs.len() > rows.len() {
            return Err(AnalysisError::NotSquare {
                level,
                rows: rows.to_vec(),
                unknowns: all_unknowns(&[]),
            });
        }
        let need = rows.len() - inputs.len();
        if need > candidates.len() {
            return Err(AnalysisError::TooFewUnknowns {
                level,
                rows: rows.to_vec(),
                unknowns: all_unknowns(&candidates),
                internal: internal_seen,
            });
        }
        let mut first_failure = None;
        for chosen in Combinations::new(candidates.len(), need).take(MAX_CHOICES) {
            let chosen: Vec<usize> = chosen.iter().map(|&k| candidates[k]).collect();
            let unknowns = all_unknowns(&chosen);
            let per_row: Vec<Vec<Unknown>> = rows
                .iter()
                .map(|&r| {
                    unknowns
                        .iter()
                        .copied()
                        .filter(|&u| self.appears(r, u))
                        .collect()
                })
                .collect();
            let adj = incidence(&per_row, &unknowns);
            match block_triangular(&adj, unknowns.len()) {
                Ok(_) => return Ok(per_row),
                Err(e) => {
                    first_failure
                        .get_or_insert_with(|| level_structure_error(level, rows, &unknowns, &e));
                }
            }
        }
        Err(first_failure.expect("at least one choice was tried"))
    }

    /// A non-square level as one least-squares block, when its rows are linear in all its
    /// unknowns (those listed by the error) and it has at most six rows and unknowns.
    fn least_squares_level(
        &mut self,
        rows: &[usize],
        e: &AnalysisError,
    ) -> Option<(Level, Vec<usize>)> {
        let unknowns = match e {
            AnalysisError::NotSquare { unknowns, .. }
            | AnalysisError::TooFewUnknowns { unknowns, .. } => unknowns.clone(),
            _ => return None,
        };
        let max = labc_core::portable::MAX_BLOCK_UNKNOWNS;
        if unknowns.is_empty() || rows.len() > max || unknowns.len() > max {
            return None;
        }
        let model = self.ctx.model;
        let vars: Vec<VarId> = unknowns.iter().map(|&u| self.ctx.var_of(u)).collect();
        let zero = self.ctx.arena.constant(0.0);
        let mut matrix = Vec::new();
        let mut offsets = Vec::new();
        for &r in rows {
            let e = model.rhs[r];
            let mut row = Vec::new();
            for &v in &vars {
                let a = self.ctx.arena.derivative(e, v);
                if vars.iter().any(|&w| self.ctx.arena.depends_on(a, w)) {
                    return None;
                }
                row.push(a);
            }
            offsets.push(
                self.ctx
                    .arena
                    .substitute(e, &|w| vars.contains(&w).then_some(zero)),
            );
            matrix.push(row);
        }
        let mut newly_decided = Vec::new();
        for &u in &unknowns {
            match u {
                Unknown::Input(j) => self.known_inputs[j] = true,
                Unknown::Sacrificed(i) => {
                    self.decided[i] = true;
                    newly_decided.push(i);
                }
            }
        }
        let solution = Solution::LeastSquares {
            rows: rows.to_vec(),
            unknowns: unknowns.clone(),
            matrix,
            offsets,
        };
        let block = Block {
            rows: rows.to_vec(),
            unknowns,
            solution,
        };
        Some((
            Level {
                blocks: vec![block],
            },
            newly_decided,
        ))
    }

    /// Whether state `i` appears in `e` inside a function of bounded range (sin, cos, tanh, atan,
    /// …), where solving for it needs a range-restricted inverse.
    fn inside_bounded(&self, e: NodeId, i: usize) -> bool {
        use crate::expr::{Func, Node};
        let arena = &*self.ctx.arena;
        let v = self.ctx.model.state_vars[i];
        let mut stack = vec![e];
        let mut seen = std::collections::HashSet::new();
        while let Some(n) = stack.pop() {
            if !seen.insert(n) {
                continue;
            }
            match arena.node(n) {
                Node::Call(
                    Func::Sin | Func::Cos | Func::Tanh | Func::Atan | Func::Asin | Func::Acos,
                    a,
                ) if arena.depends_on(a, v) => return true,
                Node::Atan2(a, b) if arena.depends_on(a, v) || arena.depends_on(b, v) => {
                    return true
                }
                _ => stack.extend(arena.children(n)),
            }
        }
        false
    }

    /// Undecided sacrificed states (not internal) in the row of state `r`.
    fn undecided_in(&self, r: usize) -> Vec<usize> {
        let model = self.ctx.model;
        let vars = self.ctx.arena.vars_of(model.rhs[r]);
        self.sacrificed
            .iter()
            .copied()
            .filter(|&i| !self.decided[i] && vars.contains(&model.state_vars[i]))
            .collect()
    }

    /// Whether unknown `u` appears in the row of state `r`.
    fn appears(&self, r: usize, u: Unknown) -> bool {
        let model = self.ctx.model;
        match u {
            Unknown::Input(j) => self.ctx.arena.as_const(model.g[r][j]) != Some(0.0),
            Unknown::Sacrificed(i) => self.ctx.arena.depends_on(model.rhs[r], model.state_vars[i]),
        }
    }

    /// The blocks of a level in block-triangular order (rows × unknowns, a perfect matching,
    /// strongly connected components), each solved by a pattern; and the sacrificed states the
    /// level decided.
    fn solve_level(
        &mut self,
        level: usize,
        rows: &[usize],
        row_unknowns: &[Vec<Unknown>],
    ) -> Result<(Level, Vec<usize>), AnalysisError> {
        let model = self.ctx.model;
        let mut level_unknowns: Vec<Unknown> = row_unknowns.iter().flatten().copied().collect();
        level_unknowns.sort();
        level_unknowns.dedup();
        let adj = incidence(row_unknowns, &level_unknowns);
        let blt = block_triangular(&adj, level_unknowns.len())
            .map_err(|e| level_structure_error(level, rows, &level_unknowns, &e))?;
        let mut blocks = Vec::new();
        let mut newly_decided = Vec::new();
        // References decided by earlier blocks of this level, by state.
        let mut in_level: Vec<(usize, NodeId)> = Vec::new();
        for comp in &blt.blocks {
            let block_rows: Vec<usize> = comp.iter().map(|&k| rows[k]).collect();
            let mut unknowns: Vec<Unknown> = comp
                .iter()
                .map(|&k| level_unknowns[blt.matched[k]])
                .collect();
            unknowns.sort();
            // A block that decides an input uses measured values for everything else (paper
            // (18)); a block that only decides sacrificed references relates references, so a
            // sacrificed state decided by an earlier block of this level takes its reference.
            let decides_input = unknowns.iter().any(|u| matches!(u, Unknown::Input(_)));
            let map: Vec<(VarId, NodeId)> = if decides_input {
                Vec::new()
            } else {
                in_level
                    .iter()
                    .map(|&(i, n)| (model.state_vars[i], n))
                    .collect()
            };
            let exprs: Vec<NodeId> = block_rows
                .iter()
                .map(|&r| {
                    self.ctx.arena.substitute(model.rhs[r], &|v| {
                        map.iter().find(|m| m.0 == v).map(|m| m.1)
                    })
                })
                .collect();
            let solution = solve_block(
                &mut self.ctx,
                &block_rows,
                &exprs,
                &unknowns,
                self.numeric_only,
            )?;
            for &u in &unknowns {
                match u {
                    Unknown::Input(j) => self.known_inputs[j] = true,
                    Unknown::Sacrificed(i) => {
                        self.decided[i] = true;
                        newly_decided.push(i);
                        let v = self.ctx.arena.new_var(format!("{}_ez", model.states[i]));
                        self.ctx.reference_vars.push((i, v));
                        let node = self.ctx.arena.var(v);
                        in_level.push((i, node));
                    }
                }
            }
            blocks.push(Block {
                rows: block_rows,
                unknowns,
                solution,
            });
        }
        Ok((Level { blocks }, newly_decided))
    }
}

/// The error for a level without a block-triangular form.
fn level_structure_error(
    level: usize,
    rows: &[usize],
    unknowns: &[Unknown],
    e: &BltError,
) -> AnalysisError {
    match e {
        BltError::NotSquare { .. } => AnalysisError::NotSquare {
            level,
            rows: rows.to_vec(),
            unknowns: unknowns.to_vec(),
        },
        BltError::Singular { unmatched_rows } => AnalysisError::Singular {
            level,
            rows: rows.to_vec(),
            unknowns: unknowns.to_vec(),
            unmatched: unmatched_rows.iter().map(|&k| rows[k]).collect(),
        },
    }
}

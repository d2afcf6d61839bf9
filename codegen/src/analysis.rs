//! Structural analysis of a design: which rows decide which unknowns, level by level
//! and the closed-form pattern that solves each block.
//!
//! Level 1 is the tracked rows: their unknowns are the inputs they contain and the sacrificed
//! states appearing in them (which take their references, paper step (v)). Each next level is the
//! rows of the sacrificed states just decided; a row that contains an undetermined input has those
//! inputs as unknowns and uses measured values for every state, a row without one would decide
//! further sacrificed references. Within a level, rows and unknowns form an incidence graph; its
//! block-triangular decomposition ([`crate::blt`]: a perfect matching, then strongly connected
//! components) gives the blocks in solution order. A block that decides an input uses measured
//! values for every other state (as the paper's (18) does); a block that decides only sacrificed
//! references takes the references already decided in this level. Each block is then matched
//! against the pattern library; a block no pattern matches is where the numeric fallback goes.

use crate::blt::{block_triangular, BltError};
use crate::expr::{Arena, Func, Node, NodeId, VarId};
use crate::model::Model;

/// An unknown of the `A u = b` system.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Unknown {
    /// Input `j`.
    Input(usize),
    /// The reference of sacrificed state `i` (`z̄_ez`).
    Sacrificed(usize),
}

/// A closed-form solution of one block.
#[derive(Clone, Debug)]
pub enum Solution {
    /// Polar pair: `c·s·cos q + d1 = b1`, `c·s·sin q + d2 = b2` →
    /// `q = atan2(b2 − d2, b1 − d1)` (sign of `c` applied, branch nearest the measured `q`),
    /// `s = ((b1 − d1) cos q + (b2 − d2) sin q) / c` (paper eqs. (27)–(28)).
    PolarPair {
        /// Row with `cos q`.
        cos_row: usize,
        /// Row with `sin q`.
        sin_row: usize,
        /// The magnitude unknown `s`.
        magnitude: Unknown,
        /// The sacrificed state whose reference is the angle `q`.
        angle: usize,
        /// `c`, free of `s` and `q`.
        coef: NodeId,
        /// `d1`, free of `s` and `q`.
        cos_offset: NodeId,
        /// `d2`, free of `s` and `q`.
        sin_offset: NodeId,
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
}

impl Solution {
    /// The pattern's name, as used in explanations and generated comments.
    pub fn pattern_name(&self) -> &'static str {
        match self {
            Solution::PolarPair { .. } => "polar pair",
            Solution::Linear { .. } => "linear in one unknown",
        }
    }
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
    /// Sacrificed states no level decides (internal dynamics: measured values are used).
    pub internal: Vec<usize>,
    /// Arena variables standing for `z̄_ez,n` of a sacrificed state in the blocks of the level that
    /// decides it, after the block deciding it (there the reference, not the measurement, holds).
    pub reference_vars: Vec<(usize, VarId)>,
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
    /// A row of level ≥ 2 holds no input, only further sacrificed states (a cascade).
    Cascade {
        /// The level.
        level: usize,
        /// The row.
        row: usize,
        /// The sacrificed state it would decide.
        sacrificed: usize,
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
}

impl AnalysisError {
    /// The rows the error is about, where it is shown.
    pub fn rows(&self) -> Vec<usize> {
        match self {
            AnalysisError::UndeterminedInputs { rows, .. }
            | AnalysisError::NotSquare { rows, .. }
            | AnalysisError::NoPattern { rows, .. } => rows.clone(),
            AnalysisError::Singular { unmatched, .. } => unmatched.clone(),
            AnalysisError::Cascade { row, .. }
            | AnalysisError::NothingToSteer { row, .. }
            | AnalysisError::TrackedUnsteerable { row } => vec![*row],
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
            AnalysisError::Cascade {
                level,
                row: r,
                sacrificed,
            } => format!(
                "cascaded levels are not supported yet: the row {} (level {level}) contains no input, \
                 so it would decide the reference of another sacrificed state (`{}`)",
                row(r),
                model.states[*sacrificed]
            ),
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
                "level {level} has {} row(s) ({}) but {} unknown(s) ({}); non-square systems need the \
                 least-squares fallback, which is not supported yet",
                rs.len(),
                rows(rs),
                unknowns.len(),
                unk(unknowns)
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
            AnalysisError::NoPattern { rows: rs, unknowns } => format!(
                "no closed-form pattern (linear in one unknown, polar pair) matches the block of rows {} in \
                 unknowns {}; the numeric fallback is not supported yet",
                rows(rs),
                unk(unknowns)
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

struct Ctx<'a> {
    model: &'a Model,
    arena: &'a mut Arena,
    reference_vars: Vec<(usize, VarId)>,
}

impl Ctx<'_> {
    fn var_of(&self, u: Unknown) -> VarId {
        match u {
            Unknown::Input(j) => self.model.input_vars[j],
            Unknown::Sacrificed(i) => self.model.state_vars[i],
        }
    }
}

/// Derives the level/block plan of a model with a design. The arena is extended with the
/// coefficient expressions of the solutions.
///
/// Level by level: the unknowns of each row ([`Derivation::row_unknowns`]), then the level's
/// blocks in block-triangular order, each solved by a pattern ([`Derivation::solve_level`]); the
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
        let row_unknowns = d.row_unknowns(level_no, &rows)?;
        let (level, mut newly_decided) = d.solve_level(level_no, &rows, &row_unknowns)?;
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
    let internal = design
        .sacrificed
        .iter()
        .copied()
        .filter(|&i| !d.decided[i])
        .collect();
    Ok(Plan {
        levels,
        decided: decided_order,
        internal,
        reference_vars: d.ctx.reference_vars,
    })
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
}

impl Derivation<'_> {
    /// The unknowns of each row of a level: its undetermined inputs, and at level 1 also the
    /// undecided sacrificed states it contains. A row of a later level must contain an input.
    fn row_unknowns(
        &self,
        level: usize,
        rows: &[usize],
    ) -> Result<Vec<Vec<Unknown>>, AnalysisError> {
        let model = self.ctx.model;
        let mut out = Vec::new();
        for &r in rows {
            let inputs: Vec<Unknown> = (0..model.inputs.len())
                .filter(|&j| {
                    !self.known_inputs[j] && self.ctx.arena.as_const(model.g[r][j]) != Some(0.0)
                })
                .map(Unknown::Input)
                .collect();
            let vars = self.ctx.arena.vars_of(model.rhs[r]);
            let sacrificed: Vec<Unknown> = (0..model.states.len())
                .filter(|&i| {
                    self.sacrificed.contains(&i)
                        && !self.decided[i]
                        && vars.contains(&model.state_vars[i])
                })
                .map(Unknown::Sacrificed)
                .collect();
            let mut u = inputs.clone();
            if level == 1 {
                u.extend(sacrificed);
            } else if inputs.is_empty() {
                if let Some(Unknown::Sacrificed(s)) = sacrificed.first() {
                    return Err(AnalysisError::Cascade {
                        level,
                        row: r,
                        sacrificed: *s,
                    });
                }
                return Err(AnalysisError::NothingToSteer { level, row: r });
            }
            if u.is_empty() {
                return Err(AnalysisError::TrackedUnsteerable { row: r });
            }
            out.push(u);
        }
        Ok(out)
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
        let adj: Vec<Vec<usize>> = row_unknowns
            .iter()
            .map(|us| {
                us.iter()
                    .map(|u| level_unknowns.binary_search(u).expect("listed"))
                    .collect()
            })
            .collect();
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
            let solution = solve_block(&mut self.ctx, &block_rows, &exprs, &unknowns)?;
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

/// A closed-form pattern: returns a solution when it matches the block.
type Pattern = fn(&mut Ctx<'_>, &[usize], &[NodeId], &[Unknown]) -> Option<Solution>;

/// The pattern library, tried in order.
const PATTERNS: &[Pattern] = &[linear_in_one_unknown, polar_pair];

fn solve_block(
    ctx: &mut Ctx<'_>,
    rows: &[usize],
    exprs: &[NodeId],
    unknowns: &[Unknown],
) -> Result<Solution, AnalysisError> {
    debug_assert_eq!(rows.len(), unknowns.len(), "BLT blocks are square");
    for pattern in PATTERNS {
        if let Some(sol) = pattern(ctx, rows, exprs, unknowns) {
            return Ok(sol);
        }
    }
    // The numeric fallback (damped Gauss–Newton on the block) belongs here.
    Err(AnalysisError::NoPattern {
        rows: rows.to_vec(),
        unknowns: unknowns.to_vec(),
    })
}

/// `a·s + d = b` with `a`, `d` free of `s`.
fn linear_in_one_unknown(
    ctx: &mut Ctx<'_>,
    rows: &[usize],
    exprs: &[NodeId],
    unknowns: &[Unknown],
) -> Option<Solution> {
    let (&[row], &[e], &[unknown]) = (rows, exprs, unknowns) else {
        return None;
    };
    let v = ctx.var_of(unknown);
    let (coef, offset) = linear_split(ctx.arena, e, v)?;
    if ctx.arena.as_const(coef) == Some(0.0) {
        return None;
    }
    Some(Solution::Linear {
        row,
        unknown,
        coef,
        offset,
    })
}

/// Splits `e = a·v + d`; `None` when `e` is not linear in `v`.
fn linear_split(arena: &mut Arena, e: NodeId, v: VarId) -> Option<(NodeId, NodeId)> {
    let a = arena.derivative(e, v);
    if arena.depends_on(a, v) {
        return None;
    }
    let zero = arena.constant(0.0);
    let d = arena.substitute(e, &|w| (w == v).then_some(zero));
    Some((a, d))
}

/// `c·s·cos q + d1 = b1`, `c·s·sin q + d2 = b2`.
fn polar_pair(
    ctx: &mut Ctx<'_>,
    rows: &[usize],
    exprs: &[NodeId],
    unknowns: &[Unknown],
) -> Option<Solution> {
    let (&[r1, r2], &[e1, e2], &[u1, u2]) = (rows, exprs, unknowns) else {
        return None;
    };
    for (magnitude, angle) in [(u1, u2), (u2, u1)] {
        let Unknown::Sacrificed(q_state) = angle else {
            continue;
        };
        let s = ctx.var_of(magnitude);
        let q = ctx.var_of(angle);
        for ((cos_row, cos_e), (sin_row, sin_e)) in [((r1, e1), (r2, e2)), ((r2, e2), (r1, e1))] {
            let Some((a1, d1)) = linear_split(ctx.arena, cos_e, s) else {
                continue;
            };
            let Some((a2, d2)) = linear_split(ctx.arena, sin_e, s) else {
                continue;
            };
            if ctx.arena.depends_on(d1, q) || ctx.arena.depends_on(d2, q) {
                continue;
            }
            let qn = ctx.arena.var(q);
            let cos_q = ctx.arena.call(Func::Cos, qn);
            let sin_q = ctx.arena.call(Func::Sin, qn);
            let Some(c1) = remove_factor(ctx.arena, a1, cos_q) else {
                continue;
            };
            let Some(c2) = remove_factor(ctx.arena, a2, sin_q) else {
                continue;
            };
            if c1 != c2 || ctx.arena.depends_on(c1, q) || ctx.arena.depends_on(c1, s) {
                continue;
            }
            return Some(Solution::PolarPair {
                cos_row,
                sin_row,
                magnitude,
                angle: q_state,
                coef: c1,
                cos_offset: d1,
                sin_offset: d2,
            });
        }
    }
    None
}

/// Writes a product as a constant times a list of non-constant factors.
fn factors(arena: &Arena, e: NodeId, coeff: &mut f64, out: &mut Vec<NodeId>) {
    match arena.node(e) {
        Node::Mul(a, b) => {
            factors(arena, a, coeff, out);
            factors(arena, b, coeff, out);
        }
        Node::Neg(a) => {
            *coeff = -*coeff;
            factors(arena, a, coeff, out);
        }
        Node::Const(bits) => *coeff *= f64::from_bits(bits),
        _ => out.push(e),
    }
}

/// `e / target` when `target` is exactly one factor of the product `e`, rebuilt canonically
/// (factors sorted by id) so that equal cofactors are the same node.
fn remove_factor(arena: &mut Arena, e: NodeId, target: NodeId) -> Option<NodeId> {
    let mut coeff = 1.0;
    let mut list = Vec::new();
    factors(arena, e, &mut coeff, &mut list);
    let pos = list.iter().position(|&f| f == target)?;
    list.remove(pos);
    if list.contains(&target) {
        return None;
    }
    list.sort();
    let mut acc = arena.constant(coeff);
    for f in list {
        acc = arena.mul(acc, f);
    }
    Some(acc)
}

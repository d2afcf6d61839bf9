//! The closed-form pattern library: each pattern is one function that either recognises a block
//! (its rows' expressions and unknowns) and returns its [`Solution`], or declines.
//!
//! Patterns decompose expressions symbolically (derivatives, substitution of `q = 0`) and confirm
//! each decomposition by evaluating both sides at sample points (a probabilistic identity test:
//! two different analytic expressions agree at a few random points with probability zero), so that
//! a pattern never accepts a block it would solve wrongly. The formulas emitted are the symbolic
//! ones.

use crate::analysis::{AnalysisError, Ctx, ScalarFunc, Solution, Unknown};
use crate::expr::{Arena, Func, Node, NodeId, VarId};
use std::collections::HashMap;

/// A closed-form pattern: returns a solution when it matches the block.
type Pattern = fn(&mut Ctx<'_>, &[usize], &[NodeId], &[Unknown]) -> Option<Solution>;

/// The pattern library, tried in order.
const PATTERNS: &[Pattern] = &[
    linear_in_one_unknown,
    linear_system,
    scalar_function,
    polar_pair,
    rotation_offset,
];

/// Solves a square block by the first pattern that matches.
pub(crate) fn solve_block(
    ctx: &mut Ctx<'_>,
    rows: &[usize],
    exprs: &[NodeId],
    unknowns: &[Unknown],
    numeric_only: bool,
) -> Result<Solution, AnalysisError> {
    debug_assert_eq!(rows.len(), unknowns.len(), "BLT blocks are square");
    if !numeric_only {
        for pattern in PATTERNS {
            if let Some(sol) = pattern(ctx, rows, exprs, unknowns) {
                return Ok(sol);
            }
        }
    }
    if let Some(sol) = numeric(ctx, rows, exprs, unknowns) {
        if let Solution::Numeric { jacobian, .. } = &sol {
            if let Some(rank) = generic_rank(ctx.arena, jacobian) {
                if rank < unknowns.len() {
                    return Err(AnalysisError::RankDeficient {
                        rows: rows.to_vec(),
                        unknowns: unknowns.to_vec(),
                        rank,
                    });
                }
            }
        }
        return Ok(sol);
    }
    Err(AnalysisError::NoPattern {
        rows: rows.to_vec(),
        unknowns: unknowns.to_vec(),
    })
}

/// Sample points of the generic-rank test.
const RANK_POINTS: usize = 6;

/// Singular values below this fraction of the largest count as zero in the generic-rank test.
const RANK_TOLERANCE: f64 = 1e-9;

/// The generic numeric rank of a block's Jacobian (`jacobian[row][unknown]`): the largest rank
/// of its values at [`RANK_POINTS`] seeded random points of every variable (states, references,
/// parameters and earlier decisions, each `±[0.3, 1.7]`), by SVD with the relative threshold
/// [`RANK_TOLERANCE`]. A structurally perfect matching can still be generically singular (two
/// inputs that reach the rows only through their sum); this finds it. `None` when the Jacobian
/// is not finite at any point.
pub(crate) fn generic_rank(arena: &Arena, jacobian: &[Vec<NodeId>]) -> Option<usize> {
    let (rows, cols) = (jacobian.len(), jacobian.first().map_or(0, Vec::len));
    let mut unit = unit_stream(0x9e37_79b9_7f4a_7c15);
    let mut best: Option<usize> = None;
    for _ in 0..RANK_POINTS {
        let values: Vec<f64> = (0..arena.var_count())
            .map(|_| {
                let m = 0.3 + 1.4 * unit();
                if unit() < 0.5 {
                    -m
                } else {
                    m
                }
            })
            .collect();
        let m: Vec<Vec<f64>> = (0..rows)
            .map(|i| {
                (0..cols)
                    .map(|j| arena.eval(jacobian[i][j], &values))
                    .collect()
            })
            .collect();
        let Some(rank) = numeric_rank(&m) else {
            continue;
        };
        best = Some(best.map_or(rank, |b: usize| b.max(rank)));
        if rank == rows.min(cols) {
            break;
        }
    }
    best
}

/// The numeric fallback: any block whose every unknown affects some row (a Jacobian column not
/// identically zero).
fn numeric(
    ctx: &mut Ctx<'_>,
    rows: &[usize],
    exprs: &[NodeId],
    unknowns: &[Unknown],
) -> Option<Solution> {
    let vars: Vec<VarId> = unknowns.iter().map(|&u| ctx.var_of(u)).collect();
    let jacobian: Vec<Vec<NodeId>> = exprs
        .iter()
        .map(|&e| vars.iter().map(|&v| ctx.arena.derivative(e, v)).collect())
        .collect();
    for j in 0..vars.len() {
        if jacobian
            .iter()
            .all(|row| identically_zero(ctx.arena, row[j]))
        {
            return None;
        }
    }
    Some(Solution::Numeric {
        rows: rows.to_vec(),
        unknowns: unknowns.to_vec(),
        exprs: exprs.to_vec(),
        jacobian,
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

/// `A(x) s + d = b` for a block of 2 to 6 rows, `A` and `d` free of the unknowns and (up to 3×3,
/// where the determinant is expanded) `A` not identically singular.
fn linear_system(
    ctx: &mut Ctx<'_>,
    rows: &[usize],
    exprs: &[NodeId],
    unknowns: &[Unknown],
) -> Option<Solution> {
    let n = rows.len();
    if !(2..=labc_core::portable::MAX_BLOCK_UNKNOWNS).contains(&n) {
        return None;
    }
    let vars: Vec<VarId> = unknowns.iter().map(|&u| ctx.var_of(u)).collect();
    let zero = ctx.arena.constant(0.0);
    let mut matrix = Vec::new();
    let mut offsets = Vec::new();
    for &e in exprs {
        let mut row = Vec::new();
        for &v in &vars {
            let a = ctx.arena.derivative(e, v);
            if vars.iter().any(|&w| ctx.arena.depends_on(a, w)) {
                return None;
            }
            row.push(a);
        }
        let d = ctx
            .arena
            .substitute(e, &|w| vars.contains(&w).then_some(zero));
        matrix.push(row);
        offsets.push(d);
    }
    if n <= 3 {
        let det = determinant(ctx.arena, &matrix);
        if ctx.arena.as_const(det) == Some(0.0) || identically_zero(ctx.arena, det) {
            return None;
        }
    }
    Some(Solution::LinearSystem {
        rows: rows.to_vec(),
        unknowns: unknowns.to_vec(),
        matrix,
        offsets,
    })
}

/// The determinant of a 1×1, 2×2 or 3×3 matrix of expressions (Laplace expansion).
pub(crate) fn determinant(arena: &mut Arena, m: &[Vec<NodeId>]) -> NodeId {
    match m.len() {
        1 => m[0][0],
        2 => {
            let a = arena.mul(m[0][0], m[1][1]);
            let b = arena.mul(m[0][1], m[1][0]);
            arena.sub(a, b)
        }
        3 => {
            let mut acc = arena.constant(0.0);
            for j in 0..3 {
                let minor: Vec<Vec<NodeId>> = (1..3)
                    .map(|i| (0..3).filter(|&k| k != j).map(|k| m[i][k]).collect())
                    .collect();
                let d = determinant(arena, &minor);
                let t = arena.mul(m[0][j], d);
                acc = if j % 2 == 0 {
                    arena.add(acc, t)
                } else {
                    arena.sub(acc, t)
                };
            }
            acc
        }
        n => panic!("determinant of a {n}×{n} matrix is not expanded symbolically"),
    }
}

/// `a·h(s) + d = b` with `h` one of the invertible functions of [`ScalarFunc`] applied to the
/// unknown itself, and `a`, `d` free of `s`.
fn scalar_function(
    ctx: &mut Ctx<'_>,
    rows: &[usize],
    exprs: &[NodeId],
    unknowns: &[Unknown],
) -> Option<Solution> {
    let (&[row], &[e], &[unknown]) = (rows, exprs, unknowns) else {
        return None;
    };
    let s = ctx.var_of(unknown);
    let s_node = ctx.arena.var(s);
    let mut found: Option<(NodeId, ScalarFunc)> = None;
    for id in reachable(ctx.arena, e) {
        let func = match ctx.arena.node(id) {
            Node::Call(f, a) if a == s_node => match f {
                Func::Tan => ScalarFunc::Tan,
                Func::Atan => ScalarFunc::Atan,
                Func::Sin => ScalarFunc::Sin,
                Func::Asin => ScalarFunc::Asin,
                Func::Exp => ScalarFunc::Exp,
                Func::Ln => ScalarFunc::Ln,
                Func::Sinh => ScalarFunc::Sinh,
                Func::Tanh => ScalarFunc::Tanh,
                _ => return None,
            },
            Node::Powi(a, n) if a == s_node && n % 2 != 0 && n != 1 && n != -1 => {
                ScalarFunc::OddPower(n)
            }
            _ => continue,
        };
        if found.is_some_and(|(other, _)| other != id) {
            return None; // two different functions of the unknown
        }
        found = Some((id, func));
    }
    let (h, func) = found?;
    let t = ctx.arena.new_var("h(s)");
    let t_node = ctx.arena.var(t);
    let replaced = replace_node(ctx.arena, e, h, t_node);
    if ctx.arena.depends_on(replaced, s) {
        return None; // `s` also appears outside `h(s)`
    }
    let (coef, offset) = linear_split(ctx.arena, replaced, t)?;
    if ctx.arena.as_const(coef) == Some(0.0) || ctx.arena.depends_on(offset, t) {
        return None;
    }
    Some(Solution::Scalar {
        row,
        unknown,
        func,
        coef,
        offset,
    })
}

/// What the two pair patterns share: for each way of reading the block's two unknowns as a
/// magnitude `s` and a sacrificed angle `q`, the rows split as `a_i s + d_i` with
/// `a = c·M·[cos q; sin q]`.
struct PairSplit {
    rows: [usize; 2],
    magnitude: Unknown,
    angle: usize,
    s: VarId,
    q: VarId,
    offsets: [NodeId; 2],
    coef: NodeId,
    rotation: [[f64; 2]; 2],
}

fn pair_splits(
    ctx: &mut Ctx<'_>,
    rows: &[usize],
    exprs: &[NodeId],
    unknowns: &[Unknown],
) -> Vec<PairSplit> {
    let (&[r1, r2], &[e1, e2], &[u1, u2]) = (rows, exprs, unknowns) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for (magnitude, angle) in [(u1, u2), (u2, u1)] {
        let Unknown::Sacrificed(q_state) = angle else {
            continue;
        };
        let (s, q) = (ctx.var_of(magnitude), ctx.var_of(angle));
        let Some(((a1, d1), (a2, d2))) =
            linear_split(ctx.arena, e1, s).zip(linear_split(ctx.arena, e2, s))
        else {
            continue;
        };
        let Some((coef, rotation)) = trig_matrix(ctx.arena, [a1, a2], q) else {
            continue;
        };
        out.push(PairSplit {
            rows: [r1, r2],
            magnitude,
            angle: q_state,
            s,
            q,
            offsets: [d1, d2],
            coef,
            rotation,
        });
    }
    out
}

/// `c·s·M·[cos q; sin q] + d = b` (see [`Solution::PolarPair`]).
fn polar_pair(
    ctx: &mut Ctx<'_>,
    rows: &[usize],
    exprs: &[NodeId],
    unknowns: &[Unknown],
) -> Option<Solution> {
    pair_splits(ctx, rows, exprs, unknowns)
        .into_iter()
        .find(|p| {
            !p.offsets.iter().any(|&d| ctx.arena.depends_on(d, p.q))
                && !ctx.arena.depends_on(p.coef, p.s)
        })
        .map(|p| Solution::PolarPair {
            rows: p.rows,
            magnitude: p.magnitude,
            angle: p.angle,
            coef: p.coef,
            offsets: p.offsets,
            rotation: p.rotation,
        })
}

/// `c·M·R(q)·[s + a; w] + d = b` (see [`Solution::RotationOffset`]).
fn rotation_offset(
    ctx: &mut Ctx<'_>,
    rows: &[usize],
    exprs: &[NodeId],
    unknowns: &[Unknown],
) -> Option<Solution> {
    for split in pair_splits(ctx, rows, exprs, unknowns) {
        let PairSplit {
            rows: [r1, r2],
            magnitude,
            angle: q_state,
            s,
            q,
            offsets: [d1, d2],
            coef,
            rotation,
        } = split;
        // d_i = P_i cos q + Q_i sin q + f_i.
        let Some(((p1, q1, f1), (p2, q2, f2))) =
            trig_affine(ctx.arena, d1, q).zip(trig_affine(ctx.arena, d2, q))
        else {
            continue;
        };
        // K̃ = Mᵀ K / c must be a·I + w·J (J the quarter turn).
        let k = [[p1, q1], [p2, q2]];
        let mut kt = [[coef; 2]; 2];
        for (i, row) in kt.iter_mut().enumerate() {
            for (j, out) in row.iter_mut().enumerate() {
                let mut acc = ctx.arena.constant(0.0);
                for (l, k_row) in k.iter().enumerate() {
                    let w = ctx.arena.constant(rotation[i][l]);
                    let t = ctx.arena.mul(w, k_row[j]);
                    acc = ctx.arena.add(acc, t);
                }
                *out = ctx.arena.div(acc, coef);
            }
        }
        let minus = ctx.arena.neg(kt[1][0]);
        if !same_function(ctx.arena, kt[0][0], kt[1][1])
            || !same_function(ctx.arena, kt[0][1], minus)
        {
            continue;
        }
        let (shift, lateral) = (kt[0][0], kt[1][0]);
        if identically_zero(ctx.arena, lateral)
            || [coef, shift, lateral, f1, f2]
                .iter()
                .any(|&n| ctx.arena.depends_on(n, s) || ctx.arena.depends_on(n, q))
        {
            continue;
        }
        return Some(Solution::RotationOffset {
            rows: [r1, r2],
            magnitude,
            angle: q_state,
            coef,
            offsets: [f1, f2],
            rotation,
            shift,
            lateral,
        });
    }
    None
}

/// Splits `e = a·v + d`; `None` when `e` is not linear in `v`.
pub(crate) fn linear_split(arena: &mut Arena, e: NodeId, v: VarId) -> Option<(NodeId, NodeId)> {
    let a = arena.derivative(e, v);
    if arena.depends_on(a, v) {
        return None;
    }
    let zero = arena.constant(0.0);
    let d = arena.substitute(e, &|w| (w == v).then_some(zero));
    Some((a, d))
}

/// `e|_{q = 0}`.
fn at_zero(arena: &mut Arena, e: NodeId, q: VarId) -> NodeId {
    let zero = arena.constant(0.0);
    arena.substitute(e, &|w| (w == q).then_some(zero))
}

/// `e = α cos q + β sin q` with `α`, `β` free of `q`: `(α, β) = (e(0), e'(0))`, confirmed.
fn trig_linear(arena: &mut Arena, e: NodeId, q: VarId) -> Option<(NodeId, NodeId)> {
    let alpha = at_zero(arena, e, q);
    let de = arena.derivative(e, q);
    let beta = at_zero(arena, de, q);
    let qn = arena.var(q);
    let (c, s) = (arena.call(Func::Cos, qn), arena.call(Func::Sin, qn));
    let (t1, t2) = (arena.mul(alpha, c), arena.mul(beta, s));
    let rebuilt = arena.add(t1, t2);
    same_function(arena, e, rebuilt).then_some((alpha, beta))
}

/// `e = P cos q + Q sin q + f` with `P`, `Q`, `f` free of `q`: `P = −e''(0)`, `Q = e'(0)`,
/// `f = e(0) + e''(0)`, confirmed.
fn trig_affine(arena: &mut Arena, e: NodeId, q: VarId) -> Option<(NodeId, NodeId, NodeId)> {
    let e0 = at_zero(arena, e, q);
    let d1 = arena.derivative(e, q);
    let d2 = arena.derivative(d1, q);
    let q1 = at_zero(arena, d1, q);
    let dd0 = at_zero(arena, d2, q);
    let p = arena.neg(dd0);
    let f = arena.add(e0, dd0);
    let qn = arena.var(q);
    let (c, s) = (arena.call(Func::Cos, qn), arena.call(Func::Sin, qn));
    let (t1, t2) = (arena.mul(p, c), arena.mul(q1, s));
    let sum = arena.add(t1, t2);
    let rebuilt = arena.add(sum, f);
    same_function(arena, e, rebuilt).then_some((p, q1, f))
}

/// For `a_i = N_i · [cos q; sin q]`, the factorisation `N = c·M` with `M` a constant orthogonal
/// matrix: `(c, Mᵀ)`.
fn trig_matrix(arena: &mut Arena, a: [NodeId; 2], q: VarId) -> Option<(NodeId, [[f64; 2]; 2])> {
    let (a1, b1) = trig_linear(arena, a[0], q)?;
    let (a2, b2) = trig_linear(arena, a[1], q)?;
    let n = [[a1, b1], [a2, b2]];
    let pivot = n
        .iter()
        .flatten()
        .copied()
        .find(|&e| !identically_zero(arena, e))?;
    let mut m = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            if !identically_zero(arena, n[i][j]) {
                let r = arena.div(n[i][j], pivot);
                m[i][j] = constant_value(arena, r)?;
            }
        }
    }
    let lambda = m[0][0] * m[0][0] + m[0][1] * m[0][1];
    let other = m[1][0] * m[1][0] + m[1][1] * m[1][1];
    let cross = m[0][0] * m[1][0] + m[0][1] * m[1][1];
    if !(lambda > 1e-12 && (other - lambda).abs() <= 1e-9 * lambda && cross.abs() <= 1e-9 * lambda)
    {
        return None;
    }
    let scale = lambda.sqrt();
    let snap = |v: f64| {
        let r = v.round();
        if (v - r).abs() < 1e-12 {
            r
        } else {
            v
        }
    };
    let coef = if snap(scale) == 1.0 {
        pivot
    } else {
        let k = arena.constant(scale);
        arena.mul(k, pivot)
    };
    let mt = [
        [snap(m[0][0] / scale), snap(m[1][0] / scale)],
        [snap(m[0][1] / scale), snap(m[1][1] / scale)],
    ];
    Some((coef, mt))
}

/// Every node reachable from `e` (each once).
fn reachable(arena: &Arena, e: NodeId) -> Vec<NodeId> {
    let mut seen = std::collections::HashSet::new();
    let mut stack = vec![e];
    let mut out = Vec::new();
    while let Some(n) = stack.pop() {
        if seen.insert(n) {
            out.push(n);
            stack.extend(arena.children(n));
        }
    }
    out
}

/// `e` with every occurrence of the node `target` replaced by `with`, simplified.
fn replace_node(arena: &mut Arena, e: NodeId, target: NodeId, with: NodeId) -> NodeId {
    fn go(
        arena: &mut Arena,
        e: NodeId,
        target: NodeId,
        with: NodeId,
        memo: &mut HashMap<NodeId, NodeId>,
    ) -> NodeId {
        if e == target {
            return with;
        }
        if let Some(&r) = memo.get(&e) {
            return r;
        }
        let node = arena.node(e);
        let mut children = arena.children(e);
        for c in &mut children {
            *c = go(arena, *c, target, with, memo);
        }
        let out = match (node, children.as_slice()) {
            (Node::Add(..), &[a, b]) => arena.add(a, b),
            (Node::Mul(..), &[a, b]) => arena.mul(a, b),
            (Node::Div(..), &[a, b]) => arena.div(a, b),
            (Node::Atan2(..), &[a, b]) => arena.atan2(a, b),
            (Node::Neg(_), &[a]) => arena.neg(a),
            (Node::Powi(_, n), &[a]) => arena.powi(a, n),
            (Node::Call(f, _), &[a]) => arena.call(f, a),
            _ => e,
        };
        memo.insert(e, out);
        out
    }
    go(arena, e, target, with, &mut HashMap::new())
}

/// A deterministic stream of numbers in [0, 1) (a 64-bit linear congruential generator, its top
/// 53 bits) from `seed`: sample points that are the same on every build.
pub(crate) fn unit_stream(mut seed: u64) -> impl FnMut() -> f64 {
    move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Sample points for the identity tests: every variable in ±[0.35, 1.85], the first half of the
/// points positive only (so that `sqrt`, `ln` of variables have values), deterministic.
pub(crate) fn samples(n_vars: usize) -> Vec<Vec<f64>> {
    let mut next = unit_stream(0x9e37_79b9_7f4a_7c15);
    (0..16)
        .map(|k| {
            (0..n_vars)
                .map(|_| {
                    let v = 0.35 + 1.5 * next();
                    if k >= 8 && next() < 0.5 {
                        -v
                    } else {
                        v
                    }
                })
                .collect()
        })
        .collect()
}

/// Whether `a` and `b` are the same function: equal at every sample point where both are finite,
/// and there are at least four such points.
pub(crate) fn same_function(arena: &Arena, a: NodeId, b: NodeId) -> bool {
    if a == b {
        return true;
    }
    let mut agree = 0;
    for vals in samples(arena.var_count()) {
        let (x, y) = (arena.eval(a, &vals), arena.eval(b, &vals));
        if !(x.is_finite() && y.is_finite()) {
            continue;
        }
        if (x - y).abs() > 1e-9 * (1.0 + x.abs().max(y.abs())) {
            return false;
        }
        agree += 1;
    }
    agree >= 4
}

fn identically_zero(arena: &mut Arena, e: NodeId) -> bool {
    let zero = arena.constant(0.0);
    same_function(arena, e, zero)
}

/// The value of an expression that is constant (at every sample point), if it is.
pub(crate) fn constant_value(arena: &Arena, e: NodeId) -> Option<f64> {
    if let Some(c) = arena.as_const(e) {
        return Some(c);
    }
    let mut value: Option<f64> = None;
    let mut count = 0;
    for vals in samples(arena.var_count()) {
        let x = arena.eval(e, &vals);
        if !x.is_finite() {
            continue;
        }
        match value {
            None => value = Some(x),
            Some(v) if (x - v).abs() <= 1e-9 * (1.0 + v.abs()) => {}
            Some(_) => return None,
        }
        count += 1;
    }
    (count >= 4).then_some(value?)
}

/// The numeric rank of the matrix `m` (rows of equal length): its singular values above
/// [`RANK_TOLERANCE`] times the largest, by a one-sided Jacobi SVD (columns rotated until
/// orthogonal; their norms are then the singular values). `None` when an entry is not finite.
pub(crate) fn numeric_rank(m: &[Vec<f64>]) -> Option<usize> {
    if !m.iter().flatten().all(|v| v.is_finite()) {
        return None;
    }
    let cols = m.first().map_or(0, Vec::len);
    let mut w: Vec<Vec<f64>> = m.to_vec();
    for _sweep in 0..60 {
        let mut rotated = false;
        for p in 0..cols {
            for q in p + 1..cols {
                let (mut alpha, mut beta, mut gamma) = (0.0f64, 0.0f64, 0.0f64);
                for row in &w {
                    alpha += row[p] * row[p];
                    beta += row[q] * row[q];
                    gamma += row[p] * row[q];
                }
                if gamma == 0.0 || gamma.abs() <= f64::EPSILON * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = if zeta == 0.0 {
                    1.0
                } else {
                    zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt())
                };
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                for row in w.iter_mut() {
                    let (x, y) = (row[p], row[q]);
                    row[p] = c * x - s * y;
                    row[q] = s * x + c * y;
                }
            }
        }
        if !rotated {
            break;
        }
    }
    let sv: Vec<f64> = (0..cols)
        .map(|j| w.iter().map(|row| row[j] * row[j]).sum::<f64>().sqrt())
        .collect();
    let top = sv.iter().fold(0.0f64, |a, &b| a.max(b));
    Some(if top > 0.0 {
        sv.iter().filter(|&&s| s > RANK_TOLERANCE * top).count()
    } else {
        0
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vars(a: &mut Arena, names: &[&str]) -> Vec<(VarId, NodeId)> {
        names
            .iter()
            .map(|n| {
                let v = a.new_var(*n);
                (v, a.var(v))
            })
            .collect()
    }

    #[test]
    fn trig_linear_recognises_scaled_and_signed_forms() {
        let mut a = Arena::new();
        let v = vars(&mut a, &["q", "m"]);
        let (q, qn, m) = (v[0].0, v[0].1, v[1].1);
        // −sin(q)/m
        let s = a.call(Func::Sin, qn);
        let ns = a.neg(s);
        let e = a.div(ns, m);
        let (alpha, beta) = trig_linear(&mut a, e, q).unwrap();
        assert!(identically_zero(&mut a, alpha));
        let minus_inv = {
            let one = a.constant(-1.0);
            a.div(one, m)
        };
        assert!(same_function(&a, beta, minus_inv));
        // cos(q)² is not of the form.
        let c = a.call(Func::Cos, qn);
        let c2 = a.mul(c, c);
        assert!(trig_linear(&mut a, c2, q).is_none());
    }

    #[test]
    fn trig_matrix_finds_a_quarter_turn() {
        let mut a = Arena::new();
        let v = vars(&mut a, &["q", "m"]);
        let (q, qn, m) = (v[0].0, v[0].1, v[1].1);
        let (s, c) = (a.call(Func::Sin, qn), a.call(Func::Cos, qn));
        let ns = a.neg(s);
        let e1 = a.div(ns, m);
        let e2 = a.div(c, m);
        let (coef, mt) = trig_matrix(&mut a, [e1, e2], q).unwrap();
        // N = (1/m)·[[0, −1], [1, 0]]: c = ±1/m and Mᵀ the matching quarter turn.
        let vals = [0.3, 2.0];
        let cv = a.eval(coef, &vals);
        assert!((cv.abs() - 0.5).abs() < 1e-15);
        let sign = cv.signum();
        assert_eq!(mt, [[0.0, sign], [-sign, 0.0]]);
    }

    #[test]
    fn trig_affine_splits_the_offset() {
        let mut a = Arena::new();
        let v = vars(&mut a, &["q", "w", "k"]);
        let (q, qn, w, k) = (v[0].0, v[0].1, v[1].1, v[2].1);
        let s = a.call(Func::Sin, qn);
        let t = a.mul(w, s);
        let e = a.sub(k, t); // k − w sin q
        let (p, qq, f) = trig_affine(&mut a, e, q).unwrap();
        assert!(identically_zero(&mut a, p));
        let nw = a.neg(w);
        assert!(same_function(&a, qq, nw));
        assert!(same_function(&a, f, k));
    }

    #[test]
    fn determinants_expand() {
        let mut a = Arena::new();
        let v = vars(&mut a, &["a", "b", "c", "d"]);
        let m = vec![vec![v[0].1, v[1].1], vec![v[2].1, v[3].1]];
        let d = determinant(&mut a, &m);
        assert_eq!(a.eval(d, &[1.0, 2.0, 3.0, 4.0]), -2.0);
        let one = a.constant(1.0);
        let zero = a.constant(0.0);
        let m3 = vec![
            vec![v[0].1, zero, zero],
            vec![zero, v[1].1, one],
            vec![zero, v[2].1, v[3].1],
        ];
        let d3 = determinant(&mut a, &m3);
        assert_eq!(a.eval(d3, &[2.0, 3.0, 5.0, 7.0]), 2.0 * (3.0 * 7.0 - 5.0));
    }

    #[test]
    fn replacing_a_node_rebuilds_the_expression() {
        let mut a = Arena::new();
        let v = vars(&mut a, &["s", "x", "t"]);
        let tan = a.call(Func::Tan, v[0].1);
        let p = a.mul(v[1].1, tan);
        let e = a.add(p, v[1].1);
        let r = replace_node(&mut a, e, tan, v[2].1);
        assert!(!a.depends_on(r, v[0].0));
        assert_eq!(a.eval(r, &[9.0, 2.0, 3.0]), 8.0);
    }

    /// The numeric rank of full, deficient, wide, tall, zero and non-finite matrices.
    #[test]
    fn numeric_rank_counts_the_singular_values_that_matter() {
        let r = |m: &[&[f64]]| numeric_rank(&m.iter().map(|r| r.to_vec()).collect::<Vec<_>>());
        assert_eq!(r(&[&[1.0, 2.0], &[3.0, 4.0]]), Some(2));
        assert_eq!(r(&[&[1.0, 2.0], &[2.0, 4.0]]), Some(1));
        assert_eq!(r(&[&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.0 + 1e-6]]), Some(2));
        assert_eq!(r(&[&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.0 + 1e-13]]), Some(1));
        assert_eq!(r(&[&[1.0], &[2.0], &[3.0]]), Some(1));
        assert_eq!(r(&[&[0.0, 0.0], &[0.0, 0.0]]), Some(0));
        assert_eq!(r(&[&[f64::NAN, 0.0]]), None);
        // Columns in a plane, scaled far apart: rank 2 while the smaller singular value is
        // above 1e-9 of the larger (here about 1e-6 of it), 1 below.
        assert_eq!(
            r(&[&[1e3, 0.0, 1e3], &[0.0, 1e-3, 1e-3], &[0.0, 0.0, 0.0]]),
            Some(2)
        );
        assert_eq!(
            r(&[&[1e6, 0.0, 1e6], &[0.0, 1e-4, 1e-4], &[0.0, 0.0, 0.0]]),
            Some(1)
        );
    }
}

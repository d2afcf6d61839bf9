//! A change of input coordinates for inputs that reach the tracked rows only in combination.
//!
//! A drive commanded by its wheel speeds has `der(px) = r (wl + wr)/2 cos(yaw)`: both inputs'
//! columns in the tracked rows are the same vector, so the tracked rows have generic rank 1 in the
//! inputs although a structural matching pairs them with both. In the coordinates
//! `w0 = wl + wr` (the combination that reaches the tracked rows) and `w1 = wr − wl` (the one that
//! does not) the design is the unicycle's: a sacrificed state (the heading) supplies the missing
//! rank with `w0` at level 1, and `w1` is decided at the next level.
//!
//! The change is found where the tracked rows' input columns have rank 1: one input's column `gᵢ`
//! and every other column that appears there a multiple `gⱼ = cⱼ gᵢ` with `cⱼ` free of the states
//! (a constant or a parameter expression, found by cancelling common factors and confirmed at
//! sample points). With `c = (cⱼ)` and `s = 1 + |c|²`:
//!
//! - `wᵢ = uᵢ + Σⱼ cⱼ uⱼ` and `wⱼ = uⱼ − cⱼ uᵢ` (each `wⱼ` orthogonal to `wᵢ`'s direction);
//! - back: `uᵢ = (wᵢ − Σⱼ cⱼ wⱼ)/s`, `uⱼ = cⱼ wᵢ / s + wⱼ − cⱼ Σₘ cₘ wₘ / s`.
//!
//! A combination that then reaches no row at all is set to zero, the minimum-norm choice.

use crate::expr::{Arena, Node, NodeId, VarId};
use crate::model::Model;
use crate::patterns::{constant_value, same_function, samples};

/// Singular values below this fraction of the largest count as zero.
const RANK_TOLERANCE: f64 = 1e-9;

/// How a design's inputs were changed before its derivation.
#[derive(Clone, Debug)]
pub struct InputChange {
    /// The model the plan was derived in: its inputs are the combinations, in the declared
    /// inputs' positions (a combination set to zero is left out).
    pub model: Model,
    /// `w_k = Σ_j forward[k][j] u_j`, per combination of [`InputChange::model`], in its arena.
    pub forward: Vec<Vec<NodeId>>,
    /// `u_j = Σ_k back[j][k] w_k`, per declared input, in the same arena.
    pub back: Vec<Vec<NodeId>>,
    /// The declared inputs' names.
    pub declared: Vec<proc_macro2::Ident>,
    /// Why the change was made, then each combination's definition and each declared input's
    /// value, one line each, for `labc derive`.
    pub lines: Vec<String>,
}

/// The change of input coordinates of a design whose tracked rows reach its inputs only in
/// combination, or `None` when there is none to make (independent columns, rank as large as the
/// tracked rows, a rank above 1, a predictive design, or multiples that depend on the states).
pub(crate) fn separate(model: &Model) -> Option<InputChange> {
    let design = model.design.as_ref()?;
    if design.predictive.is_some() {
        return None;
    }
    let tracked = &design.tracked;
    let mut arena = model.arena.clone();
    let appearing: Vec<usize> = (0..model.inputs.len())
        .filter(|&j| {
            tracked
                .iter()
                .any(|&t| arena.as_const(model.g[t][j]) != Some(0.0))
        })
        .collect();
    if appearing.len() < 2 {
        return None;
    }
    let rank = column_rank(&arena, model, tracked, &appearing);
    if rank != 1 || rank >= tracked.len() {
        return None;
    }
    let i = *appearing
        .iter()
        .find(|&&j| column_rank(&arena, model, tracked, &[j]) == 1)?;
    let deps: Vec<usize> = appearing.iter().copied().filter(|&j| j != i).collect();
    let mut cs = Vec::new();
    for &j in &deps {
        cs.push(multiple(&mut arena, model, tracked, i, j)?);
    }
    let one = arena.constant(1.0);
    let zero = arena.constant(0.0);
    let mut s = one;
    for &c in &cs {
        let c2 = arena.mul(c, c);
        s = arena.add(s, c2);
    }
    if let Some(v) = constant_value(&arena, s) {
        s = arena.constant(v);
    }
    let nu = model.inputs.len();
    let pos = |j: usize| deps.iter().position(|&d| d == j);
    // forward[k][j] and back[j][k] over all declared positions first.
    let mut forward = vec![vec![zero; nu]; nu];
    let mut back = vec![vec![zero; nu]; nu];
    for (k, row) in forward.iter_mut().enumerate() {
        if k == i {
            row[i] = one;
            for (l, &j) in deps.iter().enumerate() {
                row[j] = cs[l];
            }
        } else if let Some(l) = pos(k) {
            row[i] = arena.neg(cs[l]);
            row[k] = one;
        } else {
            row[k] = one;
        }
    }
    for (j, row) in back.iter_mut().enumerate() {
        if j == i {
            row[i] = arena.div(one, s);
            for (m, &d) in deps.iter().enumerate() {
                let q = arena.div(cs[m], s);
                row[d] = arena.neg(q);
            }
        } else if let Some(l) = pos(j) {
            row[i] = arena.div(cs[l], s);
            for (m, &d) in deps.iter().enumerate() {
                let cc = arena.mul(cs[l], cs[m]);
                let q = arena.div(cc, s);
                row[d] = if m == l && deps.len() == 1 {
                    // 1 − c²/(1 + c²)
                    arena.div(one, s)
                } else if m == l {
                    arena.sub(one, q)
                } else {
                    arena.neg(q)
                };
            }
        } else {
            row[j] = one;
        }
        for e in row.iter_mut() {
            if let Some(v) = constant_value(&arena, *e) {
                *e = arena.constant(v);
            }
        }
    }
    // The input matrix in the new coordinates, row by row.
    let n = model.states.len();
    let mut g2 = vec![vec![zero; nu]; n];
    for (r, g2_row) in g2.iter_mut().enumerate() {
        let related = deps.iter().enumerate().all(|(l, &j)| {
            let scaled = arena.mul(cs[l], model.g[r][i]);
            same_function(&arena, model.g[r][j], scaled)
        });
        for (k, entry) in g2_row.iter_mut().enumerate() {
            *entry = if related && (k == i || pos(k).is_some()) {
                if k == i {
                    model.g[r][i]
                } else {
                    zero
                }
            } else {
                let terms: Vec<(NodeId, NodeId)> =
                    (0..nu).map(|j| (model.g[r][j], back[j][k])).collect();
                let e = collect(&mut arena, &terms);
                if same_function(&arena, e, zero) {
                    zero
                } else {
                    e
                }
            };
        }
    }
    let kept: Vec<usize> = (0..nu)
        .filter(|&k| (0..n).any(|r| arena.as_const(g2[r][k]) != Some(0.0)))
        .collect();
    let names: Vec<String> = model
        .states
        .iter()
        .chain(&model.inputs)
        .chain(&model.params)
        .map(|x| x.to_string())
        .collect();
    let fresh = |base: String| {
        let mut name = base;
        while names.contains(&name) {
            name.push('_');
        }
        name
    };
    let all_one = cs.iter().all(|&c| arena.as_const(c) == Some(1.0));
    let combo_name = |k: usize| -> String {
        if k == i {
            let parts: Vec<String> = std::iter::once(i)
                .chain(deps.iter().copied())
                .map(|j| model.inputs[j].to_string())
                .collect();
            let kind = if all_one { "sum" } else { "comb" };
            fresh(format!("{kind}_{}", parts.join("_")))
        } else if pos(k).is_some() {
            fresh(format!("diff_{}_{}", model.inputs[k], model.inputs[i]))
        } else {
            model.inputs[k].to_string()
        }
    };
    let mut m2 = model.clone();
    let mut input_vars: Vec<VarId> = Vec::new();
    let mut inputs = Vec::new();
    let mut limits = Vec::new();
    for &k in &kept {
        let name = combo_name(k);
        input_vars.push(arena.new_var(name.clone()));
        inputs.push(proc_macro2::Ident::new(&name, model.inputs[k].span()));
        let changed = k == i || pos(k).is_some();
        limits.push(if changed {
            f64::INFINITY
        } else {
            model.input_limits[k]
        });
    }
    let mut rhs = Vec::new();
    let mut g = Vec::new();
    for (&f, g2_row) in model.f.iter().zip(&g2) {
        let mut e = f;
        let row: Vec<NodeId> = kept.iter().map(|&k| g2_row[k]).collect();
        for (c, &v) in row.iter().zip(&input_vars) {
            let w = arena.var(v);
            let t = arena.mul(*c, w);
            e = arena.add(e, t);
        }
        rhs.push(e);
        g.push(row);
    }
    let forward: Vec<Vec<NodeId>> = kept.iter().map(|&k| forward[k].clone()).collect();
    let back: Vec<Vec<NodeId>> = back
        .iter()
        .map(|row| kept.iter().map(|&k| row[k]).collect())
        .collect();
    // The explanation.
    let rows: Vec<String> = tracked
        .iter()
        .map(|&t| format!("`der({})`", model.states[t]))
        .collect();
    let cols: Vec<String> = appearing
        .iter()
        .map(|&j| format!("`{}`", model.inputs[j]))
        .collect();
    let mut lines = vec![format!(
        "the tracked rows {} have rank 1 in the inputs {}: {}",
        rows.join(", "),
        cols.join(", "),
        deps.iter()
            .enumerate()
            .map(|(l, &j)| match arena.as_const(cs[l]) {
                Some(1.0) => format!(
                    "the column of `{}` equals that of `{}`",
                    model.inputs[j], model.inputs[i]
                ),
                _ => format!(
                    "the column of `{}` is {} times that of `{}`",
                    model.inputs[j],
                    arena.display(cs[l]),
                    model.inputs[i]
                ),
            })
            .collect::<Vec<_>>()
            .join("; ")
    )];
    lines.push(
        "derived in combined inputs, so that the sacrificed states supply the missing rank:".into(),
    );
    // `Σ c_k n_k` as text, the term at `first` written first.
    let combination = |arena: &Arena, coefs: &[NodeId], names: &[String], first: usize| {
        let mut order: Vec<usize> = (0..coefs.len()).collect();
        if first < order.len() {
            order.retain(|&k| k != first);
            order.insert(0, first);
        }
        let mut text = String::new();
        for k in order {
            let (c, n) = (coefs[k], &names[k]);
            let (negative, c) = match arena.node(c) {
                Node::Neg(inner) => (true, inner),
                _ => (false, c),
            };
            let (negative, term) = match arena.as_const(c) {
                Some(0.0) => continue,
                Some(v) if v.abs() == 1.0 => (negative != (v < 0.0), n.clone()),
                Some(v) => (negative != (v < 0.0), format!("{} * {n}", v.abs())),
                None => {
                    let shown = arena.display(c).to_string();
                    if shown.contains(' ') {
                        (negative, format!("({shown}) * {n}"))
                    } else {
                        (negative, format!("{shown} * {n}"))
                    }
                }
            };
            text = match (text.is_empty(), negative) {
                (true, false) => term,
                (true, true) => format!("-{term}"),
                (false, false) => format!("{text} + {term}"),
                (false, true) => format!("{text} - {term}"),
            };
        }
        if text.is_empty() {
            "0".into()
        } else {
            text
        }
    };
    let declared: Vec<String> = model.inputs.iter().map(|x| x.to_string()).collect();
    let combined: Vec<String> = inputs.iter().map(|x| x.to_string()).collect();
    for (k, &d) in kept.iter().enumerate() {
        if d == i || pos(d).is_some() {
            let reach = if d == i {
                "reaches the tracked rows"
            } else {
                "does not reach them"
            };
            lines.push(format!(
                "  {} = {} ({reach})",
                combined[k],
                combination(&arena, &forward[k], &declared, d)
            ));
        }
    }
    for &k in deps.iter().chain(std::iter::once(&i)) {
        if !kept.contains(&k) {
            lines.push(format!(
                "  {} = 0 (reaches no row: the minimum-norm choice)",
                combo_name(k)
            ));
        }
    }
    for (j, row) in back.iter().enumerate() {
        if j == i || pos(j).is_some() {
            lines.push(format!(
                "  {} = {} (the command)",
                declared[j],
                combination(&arena, row, &combined, usize::MAX)
            ));
        }
    }
    m2.arena = arena;
    m2.inputs = inputs;
    m2.input_vars = input_vars;
    m2.input_limits = limits;
    m2.rhs = rhs;
    m2.g = g;
    Some(InputChange {
        model: m2,
        forward,
        back,
        declared: model.inputs.clone(),
        lines,
    })
}

/// The generic rank of the tracked rows' columns `cols` of the input matrix: the largest rank
/// of their values at the sample points, by SVD with a relative threshold.
fn column_rank(arena: &Arena, model: &Model, tracked: &[usize], cols: &[usize]) -> usize {
    let mut best = 0;
    for vals in samples(arena.var_count()) {
        let m = nalgebra::DMatrix::from_fn(tracked.len(), cols.len(), |r, c| {
            arena.eval(model.g[tracked[r]][cols[c]], &vals)
        });
        if !m.iter().all(|v| v.is_finite()) {
            continue;
        }
        let sv = m.singular_values();
        let top = sv.max();
        if top > 0.0 {
            best = best.max(sv.iter().filter(|&&s| s > RANK_TOLERANCE * top).count());
        }
    }
    best
}

/// `c` with `g_j = c g_i` in every tracked row, free of states and inputs: the ratio of the two
/// columns in some tracked row with its common factors cancelled, confirmed in every tracked row
/// at the sample points. A constant when it is one.
fn multiple(
    arena: &mut Arena,
    model: &Model,
    tracked: &[usize],
    i: usize,
    j: usize,
) -> Option<NodeId> {
    let moving: Vec<VarId> = model
        .state_vars
        .iter()
        .chain(&model.input_vars)
        .copied()
        .collect();
    for &t in tracked {
        if arena.as_const(model.g[t][i]) == Some(0.0) {
            continue;
        }
        let c = ratio(arena, model.g[t][j], model.g[t][i]);
        if arena.depends_on_any(c, &|v| moving.contains(&v)) {
            continue;
        }
        let confirmed = tracked.iter().all(|&r| {
            let scaled = arena.mul(c, model.g[r][i]);
            same_function(arena, model.g[r][j], scaled)
        });
        if confirmed {
            return Some(match constant_value(arena, c) {
                Some(v) => arena.constant(v),
                None => c,
            });
        }
    }
    None
}

/// `num / den` with the factors the two products share cancelled (constants folded).
fn ratio(arena: &mut Arena, num: NodeId, den: NodeId) -> NodeId {
    let (mut top, mut bottom, mut coef) = (Vec::new(), Vec::new(), 1.0);
    factors(arena, num, false, &mut top, &mut bottom, &mut coef);
    factors(arena, den, true, &mut top, &mut bottom, &mut coef);
    let mut k = 0;
    while k < top.len() {
        if let Some(p) = bottom.iter().position(|&b| b == top[k]) {
            bottom.remove(p);
            top.remove(k);
        } else {
            k += 1;
        }
    }
    let mut e = arena.constant(coef);
    for f in top {
        e = arena.mul(e, f);
    }
    for f in bottom {
        e = arena.div(e, f);
    }
    e
}

/// The factors of a product (numerator and denominator lists) and its constant coefficient.
fn factors(
    arena: &Arena,
    e: NodeId,
    inverted: bool,
    top: &mut Vec<NodeId>,
    bottom: &mut Vec<NodeId>,
    coef: &mut f64,
) {
    match arena.node(e) {
        Node::Const(bits) if f64::from_bits(bits) != 0.0 => {
            let v = f64::from_bits(bits);
            if inverted {
                *coef /= v;
            } else {
                *coef *= v;
            }
        }
        Node::Neg(a) => {
            *coef = -*coef;
            factors(arena, a, inverted, top, bottom, coef);
        }
        Node::Mul(a, b) => {
            factors(arena, a, inverted, top, bottom, coef);
            factors(arena, b, inverted, top, bottom, coef);
        }
        Node::Div(a, b) => {
            factors(arena, a, inverted, top, bottom, coef);
            factors(arena, b, !inverted, top, bottom, coef);
        }
        _ => {
            if inverted {
                bottom.push(e);
            } else {
                top.push(e);
            }
        }
    }
}

/// `Σ gⱼ bⱼ` with terms that differ only by a constant factor gathered: each `gⱼ bⱼ` is split
/// into a constant and the rest, and equal rests are summed once.
fn collect(arena: &mut Arena, terms: &[(NodeId, NodeId)]) -> NodeId {
    let mut gathered: Vec<(Vec<NodeId>, Vec<NodeId>, f64)> = Vec::new();
    for &(g, b) in terms {
        let (mut top, mut bottom, mut coef) = (Vec::new(), Vec::new(), 1.0);
        if arena.as_const(g) == Some(0.0) || arena.as_const(b) == Some(0.0) {
            continue;
        }
        factors(arena, g, false, &mut top, &mut bottom, &mut coef);
        factors(arena, b, false, &mut top, &mut bottom, &mut coef);
        top.sort();
        bottom.sort();
        match gathered
            .iter_mut()
            .find(|(t, d, _)| *t == top && *d == bottom)
        {
            Some(entry) => entry.2 += coef,
            None => gathered.push((top, bottom, coef)),
        }
    }
    let mut sum = arena.constant(0.0);
    for (top, bottom, coef) in gathered {
        if coef == 0.0 {
            continue;
        }
        let mut e = arena.constant(coef);
        for f in top {
            e = arena.mul(e, f);
        }
        for f in bottom {
            e = arena.div(e, f);
        }
        sum = arena.add(sum, e);
    }
    sum
}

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
//!
//! The other change (`by_directions`) is for inputs that enter every row through one fixed
//! combination, as after a constant rotation of a plant's inputs: the rows' input vectors are
//! state-dependent multiples of as many constant (or parameter) directions as there are inputs,
//! and in the coordinates of those directions each row reaches one combination, so the levels
//! see the plant as if it had been declared in them.

use crate::expr::{Arena, Node, NodeId, VarId};
use crate::model::Model;
use crate::patterns::{constant_value, same_function, samples};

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
    let (forward, back) = separating_matrices(&mut arena, (i, &deps), &cs, s, nu, (one, zero));
    // Rows where every dependent column is its multiple reach only `w_i`, by `g_i`.
    let n = model.states.len();
    let shortcut: Vec<Option<Vec<NodeId>>> = (0..n)
        .map(|r| {
            let related = deps.iter().enumerate().all(|(l, &j)| {
                let scaled = arena.mul(cs[l], model.g[r][i]);
                same_function(&arena, model.g[r][j], scaled)
            });
            related.then(|| {
                (0..nu)
                    .map(|k| {
                        if k == i {
                            model.g[r][i]
                        } else if pos(k).is_some() {
                            zero
                        } else {
                            model.g[r][k]
                        }
                    })
                    .collect()
            })
        })
        .collect();
    let (names, notes, lines) =
        separating_text(model, &arena, (i, &deps), &cs, tracked, &appearing);
    Some(assemble(
        model,
        arena,
        Spec {
            forward,
            back,
            names,
            notes,
            shortcut,
            lines,
        },
    ))
}

/// The change of inputs that separates the column `i` from its multiples `deps` (`c_l` times
/// it): `forward[k][j]` (w = forward · u) and `back[j][k]` (u = back · w), `s = 1 + Σ c_l²`.
fn separating_matrices(
    arena: &mut Arena,
    (i, deps): (usize, &[usize]),
    cs: &[NodeId],
    s: NodeId,
    nu: usize,
    (one, zero): (NodeId, NodeId),
) -> (Vec<Vec<NodeId>>, Vec<Vec<NodeId>>) {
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
            if let Some(v) = constant_value(arena, *e) {
                *e = arena.constant(v);
            }
        }
    }
    (forward, back)
}

/// The combined inputs' names and notes, and the lines that explain the change.
fn separating_text(
    model: &Model,
    arena: &Arena,
    (i, deps): (usize, &[usize]),
    cs: &[NodeId],
    tracked: &[usize],
    appearing: &[usize],
) -> (Vec<String>, Vec<Option<String>>, Vec<String>) {
    let nu = model.inputs.len();
    let pos = |j: usize| deps.iter().position(|&d| d == j);
    let all_one = cs.iter().all(|&c| arena.as_const(c) == Some(1.0));
    let names: Vec<String> = (0..nu)
        .map(|k| {
            if k == i {
                let parts: Vec<String> = std::iter::once(i)
                    .chain(deps.iter().copied())
                    .map(|j| model.inputs[j].to_string())
                    .collect();
                let kind = if all_one { "sum" } else { "comb" };
                format!("{kind}_{}", parts.join("_"))
            } else if pos(k).is_some() {
                format!("diff_{}_{}", model.inputs[k], model.inputs[i])
            } else {
                model.inputs[k].to_string()
            }
        })
        .collect();
    let notes: Vec<Option<String>> = (0..nu)
        .map(|k| {
            if k == i {
                Some("reaches the tracked rows".into())
            } else if pos(k).is_some() {
                Some("does not reach them".into())
            } else {
                None
            }
        })
        .collect();
    let rows: Vec<String> = tracked
        .iter()
        .map(|&t| format!("`der({})`", model.states[t]))
        .collect();
    let cols: Vec<String> = appearing
        .iter()
        .map(|&j| format!("`{}`", model.inputs[j]))
        .collect();
    let lines = vec![
        format!(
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
        ),
        "derived in combined inputs, so that the sacrificed states supply the missing rank:".into(),
    ];
    (names, notes, lines)
}

/// A change of input coordinates, before it is applied to the model.
struct Spec {
    /// `w_k = Σ_j forward[k][j] u_j`, per position `k` (all declared positions).
    forward: Vec<Vec<NodeId>>,
    /// `u_j = Σ_k back[j][k] w_k`.
    back: Vec<Vec<NodeId>>,
    /// The combination's name at each position (made unique against the model's names).
    names: Vec<String>,
    /// Per position, what the combination does, or `None` where it is the declared input.
    notes: Vec<Option<String>>,
    /// Per row, the row's input matrix in the new coordinates where it is known in closed form.
    shortcut: Vec<Option<Vec<NodeId>>>,
    /// Why the change was made.
    lines: Vec<String>,
}

/// Applies a change of input coordinates: the input matrix `g B` row by row (terms gathered,
/// entries zero at every sample point dropped), a combination that reaches no row set to zero,
/// and the explanation.
fn assemble(model: &Model, mut arena: Arena, spec: Spec) -> InputChange {
    let Spec {
        forward,
        back,
        names,
        notes,
        shortcut,
        mut lines,
    } = spec;
    let nu = model.inputs.len();
    let n = model.states.len();
    let (zero, one) = (arena.constant(0.0), arena.constant(1.0));
    let mut g2 = vec![vec![zero; nu]; n];
    for (r, g2_row) in g2.iter_mut().enumerate() {
        if let Some(known) = &shortcut[r] {
            g2_row.clone_from(known);
            continue;
        }
        for (k, entry) in g2_row.iter_mut().enumerate() {
            let terms: Vec<(NodeId, NodeId)> =
                (0..nu).map(|j| (model.g[r][j], back[j][k])).collect();
            let e = collect(&mut arena, &terms);
            *entry = if same_function(&arena, e, zero) {
                zero
            } else {
                e
            };
        }
    }
    let kept: Vec<usize> = (0..nu)
        .filter(|&k| (0..n).any(|r| arena.as_const(g2[r][k]) != Some(0.0)))
        .collect();
    let taken: Vec<String> = model
        .states
        .iter()
        .chain(&model.inputs)
        .chain(&model.params)
        .map(|x| x.to_string())
        .collect();
    let names: Vec<String> = names
        .into_iter()
        .enumerate()
        .map(|(k, base)| {
            let mut name = base;
            if notes[k].is_some() {
                while taken.contains(&name) {
                    name.push('_');
                }
            }
            name
        })
        .collect();
    let mut m2 = model.clone();
    let mut input_vars: Vec<VarId> = Vec::new();
    let mut inputs = Vec::new();
    let mut limits = Vec::new();
    for &k in &kept {
        input_vars.push(arena.new_var(names[k].clone()));
        inputs.push(proc_macro2::Ident::new(&names[k], model.inputs[k].span()));
        limits.push(if notes[k].is_some() {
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
    let declared: Vec<String> = model.inputs.iter().map(|x| x.to_string()).collect();
    let combined: Vec<String> = kept.iter().map(|&k| names[k].clone()).collect();
    let forward: Vec<Vec<NodeId>> = kept.iter().map(|&k| forward[k].clone()).collect();
    let back: Vec<Vec<NodeId>> = back
        .iter()
        .map(|row| kept.iter().map(|&k| row[k]).collect())
        .collect();
    for (k, &d) in kept.iter().enumerate() {
        if let Some(note) = &notes[d] {
            lines.push(format!(
                "  {} = {} ({note})",
                combined[k],
                combination(
                    &arena,
                    &forward[k],
                    &declared,
                    if forward[k][d] == one { d } else { usize::MAX }
                )
            ));
        }
    }
    for k in 0..nu {
        if notes[k].is_some() && !kept.contains(&k) {
            lines.push(format!(
                "  {} = 0 (reaches no row: the minimum-norm choice)",
                names[k]
            ));
        }
    }
    for (j, row) in back.iter().enumerate() {
        if notes[j].is_some()
            || row
                .iter()
                .filter(|&&c| arena.as_const(c) != Some(0.0))
                .count()
                > 1
        {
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
    InputChange {
        model: m2,
        forward,
        back,
        declared: model.inputs.clone(),
        lines,
    }
}

/// `Σ c_k n_k` as text, the term at `first` written first.
fn combination(arena: &Arena, coefs: &[NodeId], names: &[String], first: usize) -> String {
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
}

/// The change of input coordinates of a design whose every row reaches the inputs through one
/// fixed combination (its input vector a state-dependent multiple of a constant or parameter
/// direction), with as many distinct directions as inputs and not all of them single inputs:
/// inputs that enter through a constant rotation, or a sum of two of them. In the coordinates
/// of those directions each row reaches one combination, as if the plant had been declared in
/// them. `None` when some row mixes the inputs in a state-dependent way, or the directions are
/// fewer or more than the inputs, or dependent (at most 3 inputs).
pub(crate) fn by_directions(model: &Model) -> Option<InputChange> {
    let design = model.design.as_ref()?;
    let nu = model.inputs.len();
    if design.predictive.is_some() || !(2..=3).contains(&nu) {
        return None;
    }
    let mut arena = model.arena.clone();
    let (zero, one) = (arena.constant(0.0), arena.constant(1.0));
    let RowDirections {
        dirs,
        first_row,
        row_dir,
    } = row_directions(&mut arena, model, (zero, one))?;
    let n = model.states.len();
    if dirs.len() != nu {
        return None;
    }
    let unit = |d: &[NodeId]| -> Option<usize> {
        let nz: Vec<usize> = (0..nu).filter(|&j| d[j] != zero).collect();
        (nz.len() == 1 && d[nz[0]] == one).then(|| nz[0])
    };
    // Each direction at a position: a single input at its own, the others in order.
    let mut position: Vec<Option<usize>> = vec![None; nu];
    for (k, d) in dirs.iter().enumerate() {
        if let Some(j) = unit(d) {
            position[j] = Some(k);
        }
    }
    if position.iter().all(Option::is_some) {
        return None;
    }
    let mut rest = (0..nu).filter(|&k| unit(&dirs[k]).is_none());
    for p in position.iter_mut().filter(|p| p.is_none()) {
        *p = rest.next();
    }
    let order: Vec<usize> = position.iter().map(|p| p.expect("one each")).collect();
    let forward: Vec<Vec<NodeId>> = order.iter().map(|&k| dirs[k].clone()).collect();
    let back = inverse(&mut arena, &forward)?;
    let place = |k: usize| order.iter().position(|&o| o == k).expect("placed");
    let shortcut: Vec<Option<Vec<NodeId>>> = (0..n)
        .map(|r| {
            row_dir[r].map(|(k, a)| {
                let mut row = vec![zero; nu];
                row[place(k)] = a;
                row
            })
        })
        .collect();
    let mut names = Vec::new();
    let mut notes = Vec::new();
    let mut reached = Vec::new();
    for (p, &k) in order.iter().enumerate() {
        let rows: Vec<String> = (0..n)
            .filter(|&r| row_dir[r].is_some_and(|(d, _)| d == k))
            .map(|r| format!("`der({})`", model.states[r]))
            .collect();
        if unit(&dirs[k]).is_some() {
            names.push(model.inputs[p].to_string());
            notes.push(None);
        } else {
            names.push(format!("w_{}", model.states[first_row[k]]));
            notes.push(Some(format!("reaches {}", rows.join(", "))));
        }
        reached.push(rows);
    }
    let declared: Vec<String> = model.inputs.iter().map(|x| x.to_string()).collect();
    let through: Vec<String> = order
        .iter()
        .zip(&reached)
        .map(|(&k, rows)| {
            format!(
                "{} through {}",
                rows.join(", "),
                combination(&arena, &dirs[k], &declared, usize::MAX)
            )
        })
        .collect();
    let lines = vec![
        format!(
            "every row reaches the inputs through one fixed combination ({}), and the declared inputs mix them",
            through.join("; ")
        ),
        "derived in those combinations:".into(),
    ];
    Some(assemble(
        model,
        arena,
        Spec {
            forward,
            back,
            names,
            notes,
            shortcut,
            lines,
        },
    ))
}

/// The distinct directions the rows of `g` reach the inputs through.
struct RowDirections {
    /// Each direction's representative, as the first row with it writes it.
    dirs: Vec<Vec<NodeId>>,
    /// The first row of each direction.
    first_row: Vec<usize>,
    /// Per row: its direction and the multiplier `a_r(x)` with `g_r = a_r d` (`None` for a row
    /// no input reaches).
    row_dir: Vec<Option<(usize, NodeId)>>,
}

/// Each row's direction in input space, `None` when a row's entries are not one fixed
/// combination times a common factor.
fn row_directions(
    arena: &mut Arena,
    model: &Model,
    (zero, one): (NodeId, NodeId),
) -> Option<RowDirections> {
    let nu = model.inputs.len();
    let moving: Vec<VarId> = model
        .state_vars
        .iter()
        .chain(&model.input_vars)
        .copied()
        .collect();
    let n = model.states.len();
    // Per distinct direction: its representative (as the first row with it writes it) and that
    // representative normalised to 1 at its first nonzero entry (for comparisons).
    let mut dirs: Vec<Vec<NodeId>> = Vec::new();
    let mut normalised: Vec<Vec<NodeId>> = Vec::new();
    let mut first_row: Vec<usize> = Vec::new();
    // Per row: its direction and the multiplier `a_r(x)` with `g_r = a_r d`.
    let mut row_dir: Vec<Option<(usize, NodeId)>> = Vec::new();
    for r in 0..n {
        let nz: Vec<usize> = (0..nu)
            .filter(|&j| arena.as_const(model.g[r][j]) != Some(0.0))
            .collect();
        let Some(&j0) = nz.first() else {
            row_dir.push(None);
            continue;
        };
        let mut unit = vec![zero; nu];
        unit[j0] = one;
        for &j in &nz[1..] {
            let c = ratio(arena, model.g[r][j], model.g[r][j0]);
            if arena.depends_on_any(c, &|v| moving.contains(&v)) {
                return None;
            }
            let scaled = arena.mul(c, model.g[r][j0]);
            if !same_function(arena, model.g[r][j], scaled) {
                return None;
            }
            unit[j] = match constant_value(arena, c) {
                Some(v) => arena.constant(v),
                None => c,
            };
        }
        // The row as written: constant coefficients times one common factor, when it is so.
        let split: Vec<(f64, NodeId)> = nz
            .iter()
            .map(|&j| split_constant(arena, model.g[r][j]))
            .collect();
        let written = split.iter().all(|(_, rest)| *rest == split[0].1).then(|| {
            let mut d = vec![zero; nu];
            for (&j, &(c, _)) in nz.iter().zip(&split) {
                d[j] = arena.constant(c);
            }
            (d, split[0].1)
        });
        match normalised
            .iter()
            .position(|e| (0..nu).all(|j| same_function(arena, e[j], unit[j])))
        {
            Some(i) => {
                // g_r = (g_r[j0] / d_i[j0]) d_i.
                let a = arena.div(model.g[r][j0], dirs[i][j0]);
                row_dir.push(Some((i, a)));
            }
            None => {
                // A single input stays itself; a mix is kept as the row writes it.
                let (d, a) = match written {
                    Some(w) if nz.len() > 1 => w,
                    _ => (unit.clone(), model.g[r][j0]),
                };
                dirs.push(d);
                normalised.push(unit);
                first_row.push(r);
                row_dir.push(Some((dirs.len() - 1, a)));
            }
        }
    }
    Some(RowDirections {
        dirs,
        first_row,
        row_dir,
    })
}

/// The inverse of a 2×2 or 3×3 matrix of expressions by its adjugate, each entry a constant
/// where it is one; `None` when its determinant is zero at every sample point.
fn inverse(arena: &mut Arena, m: &[Vec<NodeId>]) -> Option<Vec<Vec<NodeId>>> {
    let n = m.len();
    let minor = |arena: &mut Arena, skip_r: usize, skip_c: usize| -> NodeId {
        let rows: Vec<usize> = (0..n).filter(|&r| r != skip_r).collect();
        let cols: Vec<usize> = (0..n).filter(|&c| c != skip_c).collect();
        match rows.len() {
            1 => m[rows[0]][cols[0]],
            _ => {
                let a = arena.mul(m[rows[0]][cols[0]], m[rows[1]][cols[1]]);
                let b = arena.mul(m[rows[0]][cols[1]], m[rows[1]][cols[0]]);
                arena.sub(a, b)
            }
        }
    };
    let mut det = arena.constant(0.0);
    let mut cof = vec![vec![det; n]; n];
    for (r, row) in cof.iter_mut().enumerate() {
        for (c, entry) in row.iter_mut().enumerate() {
            let mi = minor(arena, r, c);
            *entry = if (r + c) % 2 == 0 { mi } else { arena.neg(mi) };
        }
    }
    for c in 0..n {
        let t = arena.mul(m[0][c], cof[0][c]);
        det = arena.add(det, t);
    }
    let zero = arena.constant(0.0);
    if same_function(arena, det, zero) {
        return None;
    }
    // inverse[j][k] = cof[k][j] / det
    let mut inv = vec![vec![zero; n]; n];
    for (j, row) in inv.iter_mut().enumerate() {
        for (k, entry) in row.iter_mut().enumerate() {
            let e = arena.div(cof[k][j], det);
            *entry = match constant_value(arena, e) {
                Some(v) => arena.constant(v),
                None => e,
            };
        }
    }
    Some(inv)
}

/// The generic rank of the tracked rows' columns `cols` of the input matrix: the largest rank
/// of their values at the sample points, by SVD with a relative threshold.
fn column_rank(arena: &Arena, model: &Model, tracked: &[usize], cols: &[usize]) -> usize {
    let mut best = 0;
    for vals in samples(arena.var_count()) {
        let m: Vec<Vec<f64>> = tracked
            .iter()
            .map(|&r| {
                cols.iter()
                    .map(|&c| arena.eval(model.g[r][c], &vals))
                    .collect()
            })
            .collect();
        if let Some(rank) = crate::patterns::numeric_rank(&m) {
            best = best.max(rank);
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

/// `e` as a constant times the rest of its product (`1` when it is a constant).
fn split_constant(arena: &mut Arena, e: NodeId) -> (f64, NodeId) {
    let (mut top, mut bottom, mut coef) = (Vec::new(), Vec::new(), 1.0);
    factors(arena, e, false, &mut top, &mut bottom, &mut coef);
    top.sort();
    bottom.sort();
    let mut rest = arena.constant(1.0);
    for f in top {
        rest = arena.mul(rest, f);
    }
    for f in bottom {
        rest = arena.div(rest, f);
    }
    (coef, rest)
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

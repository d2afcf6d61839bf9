//! The passes over a lowered program: common sub-expressions bound once, and expressions taller
//! than [`SPLIT_HEIGHT`] cut into temporaries.

use super::*;

/// The expressions of a statement that take part in sharing (a numeric block's are evaluated
/// inside its iteration and stay as they are).
pub(super) fn exprs_mut(kind: &mut StmtKind) -> Option<&mut NodeId> {
    match kind {
        StmtKind::Let { expr, .. } => Some(expr),
        StmtKind::Divide { num, .. } => Some(num),
        _ => None,
    }
}

/// Common sub-expressions over the whole program: every non-leaf node reached more than once
/// from the statements' expressions becomes a `Let` of a temporary before its first use.
pub(super) fn share_subexpressions(p: &mut Program) {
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
pub(super) fn rewrite_tall(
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

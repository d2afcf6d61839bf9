//! Block-triangular decomposition of a square incidence structure (the Pantelides / Tarjan BLT
//! idea used by Modelica compilers): a perfect matching assigns each row the unknown it solves
//! for, and the strongly connected components of the resulting row dependency graph are the
//! blocks, returned so that every block only needs unknowns of itself or of earlier blocks.

use std::fmt;

/// Why a structure has no block-triangular form.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BltError {
    /// Rows and unknowns differ in number.
    NotSquare {
        /// Number of rows.
        rows: usize,
        /// Number of unknowns.
        unknowns: usize,
    },
    /// No perfect matching: these rows cannot each be given an unknown of their own.
    Singular {
        /// Rows left without an unknown.
        unmatched_rows: Vec<usize>,
    },
}

impl fmt::Display for BltError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BltError::NotSquare { rows, unknowns } => {
                write!(f, "{rows} rows for {unknowns} unknowns")
            }
            BltError::Singular { unmatched_rows } => {
                write!(
                    f,
                    "structurally singular: rows {unmatched_rows:?} share their unknowns"
                )
            }
        }
    }
}

/// The decomposition: blocks of row indices in solution order, and the unknown each row solves.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Blt {
    /// Blocks (row indices, ascending within a block), dependencies first.
    pub blocks: Vec<Vec<usize>>,
    /// `matched[row]` = the unknown assigned to `row`.
    pub matched: Vec<usize>,
}

/// Decomposes rows `0..adj.len()` over unknowns `0..n_unknowns`, `adj[row]` listing the unknowns
/// the row contains.
///
/// # Errors
/// [`BltError`] when the structure is not square or has no perfect matching.
///
/// # Panics
/// When `adj` names an unknown `≥ n_unknowns`.
pub fn block_triangular(adj: &[Vec<usize>], n_unknowns: usize) -> Result<Blt, BltError> {
    let n = adj.len();
    if n != n_unknowns {
        return Err(BltError::NotSquare {
            rows: n,
            unknowns: n_unknowns,
        });
    }
    let matched = perfect_matching(adj, n_unknowns)?;
    // Row r depends on the row that solves each other unknown r contains.
    let mut row_of = vec![0; n_unknowns];
    for (r, &u) in matched.iter().enumerate() {
        row_of[u] = r;
    }
    let deps: Vec<Vec<usize>> = adj
        .iter()
        .enumerate()
        .map(|(r, us)| us.iter().map(|&u| row_of[u]).filter(|&d| d != r).collect())
        .collect();
    Ok(Blt {
        blocks: tarjan(&deps),
        matched,
    })
}

/// Kuhn's augmenting-path matching; rows are tried in order, each against its unknowns in order.
fn perfect_matching(adj: &[Vec<usize>], n_unknowns: usize) -> Result<Vec<usize>, BltError> {
    fn augment(
        r: usize,
        adj: &[Vec<usize>],
        seen: &mut [bool],
        owner: &mut [Option<usize>],
    ) -> bool {
        for &u in &adj[r] {
            if std::mem::replace(&mut seen[u], true) {
                continue;
            }
            if owner[u].is_none_or(|o| augment(o, adj, seen, owner)) {
                owner[u] = Some(r);
                return true;
            }
        }
        false
    }
    let mut owner: Vec<Option<usize>> = vec![None; n_unknowns];
    let mut unmatched_rows = Vec::new();
    for r in 0..adj.len() {
        let mut seen = vec![false; n_unknowns];
        if !augment(r, adj, &mut seen, &mut owner) {
            unmatched_rows.push(r);
        }
    }
    if !unmatched_rows.is_empty() {
        return Err(BltError::Singular { unmatched_rows });
    }
    let mut matched = vec![0; adj.len()];
    for (u, o) in owner.iter().enumerate() {
        matched[o.expect("perfect matching")] = u;
    }
    Ok(matched)
}

/// Tarjan's strongly connected components; with edges pointing at dependencies, components come
/// out dependencies first.
fn tarjan(deps: &[Vec<usize>]) -> Vec<Vec<usize>> {
    struct State<'a> {
        deps: &'a [Vec<usize>],
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on_stack: Vec<bool>,
        stack: Vec<usize>,
        next: usize,
        out: Vec<Vec<usize>>,
    }
    fn visit(s: &mut State<'_>, v: usize) {
        s.index[v] = Some(s.next);
        s.low[v] = s.next;
        s.next += 1;
        s.stack.push(v);
        s.on_stack[v] = true;
        for k in 0..s.deps[v].len() {
            let w = s.deps[v][k];
            match s.index[w] {
                None => {
                    visit(s, w);
                    s.low[v] = s.low[v].min(s.low[w]);
                }
                Some(iw) if s.on_stack[w] => s.low[v] = s.low[v].min(iw),
                Some(_) => {}
            }
        }
        if Some(s.low[v]) == s.index[v] {
            let mut comp = Vec::new();
            loop {
                let w = s.stack.pop().expect("non-empty stack");
                s.on_stack[w] = false;
                comp.push(w);
                if w == v {
                    break;
                }
            }
            comp.sort();
            s.out.push(comp);
        }
    }
    let n = deps.len();
    let mut s = State {
        deps,
        index: vec![None; n],
        low: vec![0; n],
        on_stack: vec![false; n],
        stack: Vec::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in 0..n {
        if s.index[v].is_none() {
            visit(&mut s, v);
        }
    }
    s.out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every block uses only unknowns solved by itself or by earlier blocks.
    fn is_triangular(adj: &[Vec<usize>], blt: &Blt) -> bool {
        let mut solved = vec![false; blt.matched.len()];
        for block in &blt.blocks {
            for &r in block {
                solved[blt.matched[r]] = true;
            }
            if block.iter().any(|&r| adj[r].iter().any(|&u| !solved[u])) {
                return false;
            }
        }
        true
    }

    #[test]
    fn triangular_rows_become_single_blocks_in_dependency_order() {
        // r0: u0 + u1, r1: u1, r2: u1 + u2 → r1 first, then r0 and r2.
        let adj = vec![vec![0, 1], vec![1], vec![1, 2]];
        let blt = block_triangular(&adj, 3).unwrap();
        assert_eq!(blt.matched, vec![0, 1, 2]);
        assert_eq!(blt.blocks[0], vec![1]);
        assert_eq!(blt.blocks.len(), 3);
        assert!(is_triangular(&adj, &blt));
    }

    #[test]
    fn coupled_rows_form_one_block() {
        // The unicycle's tracked rows: both contain v and θ.
        let adj = vec![vec![0, 1], vec![0, 1], vec![2, 0]];
        let blt = block_triangular(&adj, 3).unwrap();
        assert_eq!(blt.blocks, vec![vec![0, 1], vec![2]]);
        assert!(is_triangular(&adj, &blt));
    }

    #[test]
    fn matching_reassigns_to_find_a_perfect_one() {
        // r0 could take u0 or u1, r1 only u0: augmenting moves r0 to u1.
        let adj = vec![vec![0, 1], vec![0]];
        let blt = block_triangular(&adj, 2).unwrap();
        assert_eq!(blt.matched, vec![1, 0]);
        assert!(is_triangular(&adj, &blt));
    }

    #[test]
    fn non_square_and_singular_structures_are_rejected() {
        assert_eq!(
            block_triangular(&[vec![0, 1]], 2),
            Err(BltError::NotSquare {
                rows: 1,
                unknowns: 2
            })
        );
        let e = block_triangular(&[vec![0], vec![0]], 2).unwrap_err();
        assert_eq!(
            e,
            BltError::Singular {
                unmatched_rows: vec![1]
            }
        );
    }
}

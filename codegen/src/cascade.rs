//! The timing structure of a derived cascade: when each decision can act.
//!
//! With the Euler rule `x_n+1` depends only on the measured `x_n`, so a sacrificed reference
//! decided at level `L ≥ 2` reaches the tracked states `L − 1` samples late, which the per-step
//! design ignores. This pass measures, from the levels and blocks alone (no plant is special):
//!
//! - the **controllability index** `C(q)` of every unknown: 0 for an input; for a decided
//!   sacrificed state `s`, `C(s) = 1 + max C(q)` over the unknowns `q` of the block that solves
//!   `s`'s row: the first sample at which this step's command can still place `s`;
//! - the **lead** of each block, `λ_B = max C(q)` over its unknowns (the tracked block's lead is
//!   `λ₁`): the sample its rows really reach, counted from the present one;
//! - the **memory of past decisions** a lead-shifted (predictive) design needs: per decided state,
//!   `λ(decider) − λ(its row's block)` past decisions (the decision for the sample a slower
//!   level aims at is made earlier than the one a faster level needs), which replaces the
//!   extrapolation of the per-step design;
//! - the **reference preview** it needs, `r_n … r_n+λ₁+1`;
//! - for the internal states (never decided), the first sample this step's command reaches them
//!   (through the dynamics' dependencies), which says whether a prediction of them over a lead is
//!   fixed by the present state or depends on this step's decisions (circular).
//!
//! The point-ahead unicycle (inputs in the tracked rows) has `λ₁ = 0`, the kinematic unicycle 1,
//! a unicycle with a lag on both velocities 2, a drag-free hovercraft thrusting along its heading
//! 3. `labc derive` prints this structure for every design.

use std::collections::BTreeMap;
use std::fmt;

use crate::analysis::{Plan, Unknown};
use crate::model::Model;

/// The timing structure of a derived design ([`structure`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Structure {
    /// `C(s)` per state: `Some` for decided sacrificed states; `None` for tracked and internal
    /// states.
    pub index: Vec<Option<usize>>,
    /// Per level, per block: its lead.
    pub leads: Vec<Vec<usize>>,
    /// The tracked block's lead `λ₁` (the largest of the first level's).
    pub lambda1: usize,
    /// Per decided state (in decision order): how many past decisions a lead-shifted design
    /// keeps.
    pub memory: Vec<(usize, usize)>,
    /// Per internal state: the first sample at which this step's command reaches it (`None`:
    /// never).
    pub internal_reach: Vec<(usize, Option<usize>)>,
    /// Per level, per block: the predictions of the states its rows read at `n + λ` (its row
    /// states and the states in their right-hand sides, not its own unknowns), each classified
    /// (empty for a lead of 0: everything is measured).
    pub predictions: Vec<Vec<Vec<(usize, Prediction)>>>,
    names: Vec<String>,
}

/// How a lead-shifted design gets a state's value at `n + λ`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Prediction {
    /// This step's command cannot reach the state by then: the Euler model rolled out from the
    /// measured state (and past decisions) fixes it.
    Fixed,
    /// This step's command reaches it through states whose laws the design decides: rolled out
    /// with the input laws the step emits.
    Planned,
    /// It depends on this step's decisions but no decision places it (an internal state): it
    /// needs passes over the step (with Newton steps between them).
    Circular,
}

/// The timing structure of `plan` (derived from `model`).
pub fn structure(model: &Model, plan: &Plan) -> Structure {
    let nx = model.states.len();
    // The block (level, block) that solves each state's row.
    let mut row_block: BTreeMap<usize, (usize, usize)> = BTreeMap::new();
    for (l, level) in plan.levels.iter().enumerate() {
        for (b, block) in level.blocks.iter().enumerate() {
            for &r in &block.rows {
                row_block.insert(r, (l, b));
            }
        }
    }
    // C(s), deepest levels first: a block's unknowns' rows are solved at later levels.
    let mut index: Vec<Option<usize>> = vec![None; nx];
    let mut leads: Vec<Vec<usize>> = plan
        .levels
        .iter()
        .map(|l| vec![0; l.blocks.len()])
        .collect();
    for (l, level) in plan.levels.iter().enumerate().rev() {
        for (b, block) in level.blocks.iter().enumerate() {
            let lead = block
                .unknowns
                .iter()
                .map(|u| match *u {
                    Unknown::Input(_) => 0,
                    // A decided state whose row no later block solves cannot occur in a plan;
                    // it would count as placed at once.
                    Unknown::Sacrificed(s) => index[s].unwrap_or(0),
                })
                .max()
                .unwrap_or(0);
            leads[l][b] = lead;
            for &r in &block.rows {
                if plan.decided.contains(&r) {
                    index[r] = Some(lead + 1);
                }
            }
        }
    }
    // The decider of each decided state: the block whose unknowns hold it.
    let mut memory = Vec::new();
    for &s in &plan.decided {
        let decider = plan.levels.iter().enumerate().find_map(|(l, level)| {
            level.blocks.iter().enumerate().find_map(|(b, block)| {
                block
                    .unknowns
                    .contains(&Unknown::Sacrificed(s))
                    .then_some(leads[l][b])
            })
        });
        let row = row_block.get(&s).map(|&(l, b)| leads[l][b]);
        if let (Some(d), Some(r)) = (decider, row) {
            memory.push((s, d.saturating_sub(r)));
        }
    }
    // The internal states: the first sample this step's command reaches them, through the
    // dependencies of the rows (an input in a row reaches its state at sample 1).
    let mut reach: Vec<Option<usize>> = vec![None; nx];
    let state_of: BTreeMap<u32, usize> = model
        .state_vars
        .iter()
        .enumerate()
        .map(|(i, v)| (v.0, i))
        .collect();
    let input_vars: Vec<u32> = model.input_vars.iter().map(|v| v.0).collect();
    let deps: Vec<(bool, Vec<usize>)> = (0..nx)
        .map(|i| {
            let vars = model.arena.vars_of(model.rhs[i]);
            let direct = vars.iter().any(|v| input_vars.contains(&v.0));
            let states = vars
                .iter()
                .filter_map(|v| state_of.get(&v.0).copied())
                .collect();
            (direct, states)
        })
        .collect();
    for (i, (direct, _)) in deps.iter().enumerate() {
        if *direct {
            reach[i] = Some(1);
        }
    }
    for _ in 0..nx {
        for i in 0..nx {
            let via = deps[i]
                .1
                .iter()
                .filter_map(|&q| reach[q])
                .min()
                .map(|r| r + 1);
            reach[i] = match (reach[i], via) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            };
        }
    }
    // The predictions each block needs at its lead.
    let mut predictions = Vec::with_capacity(plan.levels.len());
    for (l, level) in plan.levels.iter().enumerate() {
        let mut per_block = Vec::with_capacity(level.blocks.len());
        for (b, block) in level.blocks.iter().enumerate() {
            let lead = leads[l][b];
            let mut needed: Vec<usize> = Vec::new();
            if lead > 0 {
                for &r in &block.rows {
                    needed.push(r);
                    needed.extend(deps[r].1.iter().copied());
                }
                needed.retain(|q| !block.unknowns.contains(&Unknown::Sacrificed(*q)));
                needed.sort_unstable();
                needed.dedup();
            }
            let tracked = model.design.as_ref().map_or(&[][..], |d| &d.tracked[..]);
            per_block.push(
                needed
                    .into_iter()
                    .map(|q| {
                        let class = match reach[q] {
                            Some(r) if r <= lead => {
                                if plan.decided.contains(&q) || tracked.contains(&q) {
                                    Prediction::Planned
                                } else {
                                    Prediction::Circular
                                }
                            }
                            _ => Prediction::Fixed,
                        };
                        (q, class)
                    })
                    .collect(),
            );
        }
        predictions.push(per_block);
    }
    Structure {
        predictions,
        lambda1: leads
            .first()
            .and_then(|l| l.iter().max().copied())
            .unwrap_or(0),
        internal_reach: plan.internal.iter().map(|&i| (i, reach[i])).collect(),
        index,
        leads,
        memory,
        names: model.states.iter().map(|s| s.to_string()).collect(),
    }
}

impl fmt::Display for Structure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let idx: Vec<String> = self
            .index
            .iter()
            .enumerate()
            .filter_map(|(i, c)| c.map(|c| format!("C({}) = {c}", self.names[i])))
            .collect();
        writeln!(
            f,
            "timing: λ₁ = {} (the tracked rows can only be placed {} sample{} ahead); controllability indices: {}",
            self.lambda1,
            self.lambda1 + 1,
            if self.lambda1 == 0 { "" } else { "s" },
            if idx.is_empty() { "none".into() } else { idx.join(", ") }
        )?;
        for (l, leads) in self.leads.iter().enumerate() {
            let b: Vec<String> = leads
                .iter()
                .enumerate()
                .map(|(b, lead)| {
                    let preds = &self.predictions[l][b];
                    let of = |c: Prediction| {
                        preds
                            .iter()
                            .filter(|p| p.1 == c)
                            .map(|p| self.names[p.0].clone())
                            .collect::<Vec<_>>()
                    };
                    let mut parts = Vec::new();
                    for (c, word) in [
                        (Prediction::Fixed, "fixed"),
                        (Prediction::Planned, "planned"),
                        (Prediction::Circular, "circular"),
                    ] {
                        let names = of(c);
                        if !names.is_empty() {
                            parts.push(format!("{word} {}", names.join(", ")));
                        }
                    }
                    if parts.is_empty() {
                        format!("block {} lead {lead}", b + 1)
                    } else {
                        format!(
                            "block {} lead {lead} (predictions at n+{lead}: {})",
                            b + 1,
                            parts.join("; ")
                        )
                    }
                })
                .collect();
            writeln!(
                f,
                "  level {}: {}; in the per-step design its decisions reach the tracked states {} sample{} late",
                l + 1,
                b.join(", "),
                l,
                if l == 1 { "" } else { "s" }
            )?;
        }
        let mem: Vec<String> = self
            .memory
            .iter()
            .map(|&(s, n)| format!("{}_ez {n}", self.names[s]))
            .collect();
        writeln!(
            f,
            "  a lead-shifted design would keep past decisions ({}) and preview r_n … r_n+{}",
            if mem.is_empty() {
                "none".into()
            } else {
                mem.join(", ")
            },
            self.lambda1 + 1
        )?;
        for &(s, r) in &self.internal_reach {
            writeln!(
                f,
                "  internal {}: {}",
                self.names[s],
                match r {
                    Some(r) => format!("this step's command reaches it at sample n+{r}"),
                    None => "no command reaches it".into(),
                }
            )?;
        }
        Ok(())
    }
}

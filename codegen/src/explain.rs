//! A human-readable account of a derivation, in the style of the paper's worked examples.

use crate::analysis::{Plan, Solution, Unknown};
use crate::expr::Arena;
use crate::model::Model;
use std::fmt::Write;

/// Describes a model declared without a controller design: its rows, split into `f + g u`.
pub fn explain_model(model: &Model) -> String {
    let arena = &model.arena;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "model {}: ẋ = f(x) + g(x) u (no controller declared)",
        model.name
    );
    for (i, s) in model.states.iter().enumerate() {
        let _ = write!(out, "  der({s}) = {}", arena.display(model.rhs[i]));
        let _ = write!(out, "    f = {}", arena.display(model.f[i]));
        for (j, u) in model.inputs.iter().enumerate() {
            if arena.as_const(model.g[i][j]) != Some(0.0) {
                let _ = write!(out, ", g[{u}] = {}", arena.display(model.g[i][j]));
            }
        }
        let _ = writeln!(out);
    }
    out
}

/// Describes the derivation step by step: the model rows, the levels, the blocks and the pattern
/// that solves each.
pub fn explain(model: &Model, plan: &Plan, arena: &Arena) -> String {
    let design = model.design.as_ref().expect("explain needs a design");
    let mut out = String::new();
    let names = |list: &[usize]| {
        list.iter()
            .map(|&i| model.states[i].to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let _ = writeln!(out, "model {}: ẋ = f(x) + g(x) u", model.name);
    for (i, s) in model.states.iter().enumerate() {
        let _ = writeln!(out, "  der({s}) = {}", arena.display(model.rhs[i]));
    }
    let _ = writeln!(
        out,
        "tracked: {}; sacrificed: {}",
        names(&design.tracked),
        names(&design.sacrificed)
    );
    let _ = writeln!(
        out,
        "discretisation: Euler, x_(n+1) = x_n + T (f(x_n) + g(x_n) u_n)  (19); each row: rhs = (x_des,n+1 - x_n) / T  (21)"
    );
    let unk = |u: Unknown| match u {
        Unknown::Input(j) => format!("{}", model.inputs[j]),
        Unknown::Sacrificed(i) => format!("{}_ez", model.states[i]),
    };
    for (l, level) in plan.levels.iter().enumerate() {
        let _ = writeln!(out, "level {}:", l + 1);
        for &r in level.blocks.iter().flat_map(|b| &b.rows) {
            let z = &model.states[r];
            if design.tracked.contains(&r) {
                let _ = writeln!(
                    out,
                    "  b_{z} = ({z}_ref,n+1 - k_{z} ({z}_ref,n - {z}_n) - {z}_n) / T  (26)"
                );
            } else {
                let _ = writeln!(
                    out,
                    "  b_{z} = ({z}_ez,n+1 - k_{z} ({z}_ez,n - {z}_n) - {z}_n) / T  (26)"
                );
            }
        }
        for block in &level.blocks {
            let rows: Vec<String> = block
                .rows
                .iter()
                .map(|&r| format!("der({})", model.states[r]))
                .collect();
            let unknowns: Vec<String> = block.unknowns.iter().map(|&u| unk(u)).collect();
            let _ = writeln!(
                out,
                "  block rows [{}], unknowns [{}]: {}",
                rows.join(", "),
                unknowns.join(", "),
                block.solution.pattern_name()
            );
            match &block.solution {
                Solution::PolarPair {
                    cos_row,
                    sin_row,
                    magnitude,
                    angle,
                    coef,
                    cos_offset,
                    sin_offset,
                } => {
                    let (s, q) = (unk(*magnitude), model.states[*angle].to_string());
                    let _ = writeln!(
                        out,
                        "    c = {}, d1 = {}, d2 = {}",
                        arena.display(*coef),
                        arena.display(*cos_offset),
                        arena.display(*sin_offset)
                    );
                    let _ = writeln!(
                        out,
                        "    {q}_ez = atan2((b_{} - d2)/c, (b_{} - d1)/c), branch nearest measured {q}  (27)",
                        model.states[*sin_row], model.states[*cos_row]
                    );
                    let _ = writeln!(
                        out,
                        "    {s} = ((b_{} - d1) cos {q}_ez + (b_{} - d2) sin {q}_ez) / c  (28)",
                        model.states[*cos_row], model.states[*sin_row]
                    );
                }
                Solution::Linear {
                    row,
                    unknown,
                    coef,
                    offset,
                } => {
                    let _ = writeln!(
                        out,
                        "    {} = (b_{} - ({})) / ({})",
                        unk(*unknown),
                        model.states[*row],
                        arena.display(*offset),
                        arena.display(*coef)
                    );
                }
            }
        }
        for block in &level.blocks {
            for u in &block.unknowns {
                if let Unknown::Sacrificed(i) = u {
                    let _ = writeln!(
                        out,
                        "    {0}_ez,n+1 extrapolated from past {0}_ez  (30)",
                        model.states[*i]
                    );
                }
            }
        }
    }
    if !plan.internal.is_empty() {
        let _ = writeln!(
            out,
            "internal dynamics (measured): {}",
            names(&plan.internal)
        );
    }
    out
}

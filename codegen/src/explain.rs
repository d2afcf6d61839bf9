//! The text renderer: a human-readable account of a derivation, in the style of the paper's worked
//! examples, written from the same controller [`Program`] that the token and source renderers
//! emit. Each statement of the program is one line, with its simplified formula.

use crate::analysis::{Plan, ScalarFunc, Solution, Unknown};
use crate::expr::NodeId;
use crate::lower::{Local, Program, Provenance, StmtKind};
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

/// A statement's provenance in one line: `level 1 · block 1 · polar pair · (27)`.
pub fn provenance_text(p: &Provenance) -> String {
    let mut parts = Vec::new();
    if let Some(l) = p.level {
        parts.push(format!("level {l}"));
    }
    if let Some(b) = p.block {
        parts.push(format!("block {b}"));
    }
    if !p.note.is_empty() {
        parts.push(p.note.clone());
    }
    if let Some(e) = p.equation {
        parts.push(e.to_string());
    }
    parts.join(" · ")
}

/// The display name of a local (as in the paper: `theta_ez`, `b_x`, `k_x`, `x_ref,n+1`).
pub fn local_name(p: &Program, l: Local) -> String {
    p.arena.var_name(p.locals[l.0 as usize].var).to_string()
}

/// `A` by rows and `b`, as text.
fn system_text(p: &Program, matrix: &[Vec<NodeId>], rhs: &[NodeId]) -> (Vec<String>, Vec<String>) {
    let a = matrix
        .iter()
        .map(|row| {
            let r: Vec<String> = row
                .iter()
                .map(|&e| p.arena.display(e).to_string())
                .collect();
            format!("[{}]", r.join(", "))
        })
        .collect();
    let b = rhs
        .iter()
        .map(|&e| p.arena.display(e).to_string())
        .collect();
    (a, b)
}

/// One line per statement of the program: `lhs = formula`, or what the statement checks.
pub fn statement_lines<'p>(model: &Model, p: &'p Program) -> Vec<(String, &'p Provenance)> {
    let lines = Lines { model, p };
    p.stmts
        .iter()
        .map(|s| {
            let text = lines.statement(&s.kind);
            (text, &s.provenance)
        })
        .collect()
}

/// `h⁻¹(arg)` with its domain.
/// A remembered decision `local`, on the branch nearest `measured` for an angle, which is
/// `measured` itself while there is nothing to remember.
fn remembered(local: &str, measured: &str, angle: bool, what: &str, until: &str) -> String {
    let branch = if angle {
        format!(" on the branch nearest {measured}")
    } else {
        String::new()
    };
    format!("{local} = {what}{branch} ({measured} {until})")
}

fn inverse_text(f: ScalarFunc, arg: &str) -> String {
    match f {
        ScalarFunc::Tan => format!("atan({arg}) + k π nearest the measured value"),
        ScalarFunc::Atan => format!("tan({arg}) for |{arg}| < π/2"),
        ScalarFunc::Sin => format!("asin({arg}) for |{arg}| ≤ 1"),
        ScalarFunc::Asin => format!("sin({arg}) for |{arg}| ≤ π/2"),
        ScalarFunc::Exp => format!("ln({arg}) for {arg} > 0"),
        ScalarFunc::Ln => format!("exp({arg})"),
        ScalarFunc::Sinh => format!("asinh({arg})"),
        ScalarFunc::Tanh => format!("atanh({arg}) for |{arg}| < 1"),
        ScalarFunc::OddPower(n) => format!("{arg}^(1/{n})"),
    }
}

/// Describes the derivation step by step: the model rows, the levels and blocks of the plan, and
/// every statement of the lowered program with its simplified formula and provenance.
pub fn explain(model: &Model, plan: &Plan, p: &Program) -> String {
    let design = model.design.as_ref().expect("explain needs a design");
    let rule = crate::discretize::rule(design.discretization);
    let mut out = String::new();
    explain_model_header(&mut out, model, plan, rule);
    let model = plan.design_model(model);
    explain_statements(&mut out, model, plan, p, rule);
    let names = |list: &[usize]| {
        list.iter()
            .map(|&i| model.states[i].to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    if !p.internal.is_empty() {
        let _ = writeln!(out, "internal dynamics (measured): {}", names(&p.internal));
    }
    for note in &plan.structure {
        let _ = writeln!(out, "structure: {note}");
    }
    if rule.name == "euler" {
        let st = crate::cascade::structure(model, plan);
        out.push_str(&st.to_string());
        if p.lead.is_some() {
            explain_predictive(&mut out, model, plan, p, &st);
        }
    }
    out
}

/// The plant, its roles and limits, the discretisation and any change of input coordinates.
fn explain_model_header(
    out: &mut String,
    model: &Model,
    plan: &Plan,
    rule: &crate::discretize::Rule,
) {
    let design = model.design.as_ref().expect("explain needs a design");
    let arena = &model.arena;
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
    let limits: Vec<String> = model
        .inputs
        .iter()
        .zip(&model.input_limits)
        .filter(|(_, l)| l.is_finite())
        .map(|(n, l)| format!("|{n}| ≤ {l}"))
        .collect();
    if !limits.is_empty() {
        let _ = writeln!(
            out,
            "actuator limits: {} ({}::INPUT_LIMITS; `constrained` keeps the command within them)",
            limits.join(", "),
            model.name
        );
    }
    let _ = writeln!(
        out,
        "discretisation: {}, {}; each row: {}  {}",
        rule.name, rule.plant, rule.target_text, rule.equation
    );
    if let Some(change) = &plan.inputs {
        let _ = writeln!(
            out,
            "change of input coordinates: {}",
            change.lines.join("\n")
        );
        let _ = writeln!(out, "  the rows in the combined inputs:");
        let m = &change.model;
        for (i, s) in m.states.iter().enumerate() {
            let _ = writeln!(out, "    der({s}) = {}", m.arena.display(m.rhs[i]));
        }
    }
}

/// The statements of the step, grouped under their levels, blocks and sections.
fn explain_statements(
    out: &mut String,
    model: &Model,
    plan: &Plan,
    p: &Program,
    rule: &crate::discretize::Rule,
) {
    let unk = |u: Unknown| match u {
        Unknown::Input(j) => format!("{}", model.inputs[j]),
        Unknown::Sacrificed(i) => format!("{}_ez", model.states[i]),
    };
    // `None` until the first statement; then the level of the group being written.
    let mut group: Option<Option<usize>> = None;
    let mut level = None;
    let mut block = None;
    let mut section = None;
    let mut seen_level = false;
    for (text, prov) in statement_lines(model, p) {
        if group != Some(prov.level) {
            group = Some(prov.level);
            level = prov.level;
            block = None;
            section = None;
            match level {
                Some(l) => {
                    seen_level = true;
                    let _ = writeln!(out, "level {l}:");
                }
                None => {
                    let head = match prov.section {
                        Some(s) => s,
                        None if seen_level => "finish",
                        None => "start",
                    };
                    let _ = writeln!(out, "{head}:");
                    section = prov.section;
                }
            }
        }
        if prov.block.is_none() && (block.is_some() || prov.section != section) {
            let head = prov.section.unwrap_or("references for the next level");
            let _ = writeln!(out, "  {head}:");
        }
        section = prov.section;
        if prov.block != block {
            block = prov.block;
            if let (Some(l), Some(b)) = (level, block) {
                let blk = &plan.levels[l - 1].blocks[b - 1];
                let rows: Vec<String> = blk
                    .rows
                    .iter()
                    .map(|&r| format!("der({})", model.states[r]))
                    .collect();
                let unknowns: Vec<String> = blk.unknowns.iter().map(|&u| unk(u)).collect();
                let _ = writeln!(
                    out,
                    "  block {b}: rows [{}], unknowns [{}]: {}",
                    rows.join(", "),
                    unknowns.join(", "),
                    if rule.exact_map && matches!(blk.solution, Solution::PolarPair { .. }) {
                        crate::lower::CHORD
                    } else {
                        blk.solution.pattern_name()
                    }
                );
            }
        }
        let eq = prov.equation.map(|e| format!("  {e}")).unwrap_or_default();
        let _ = writeln!(out, "    {text}{eq}");
    }
}

/// What a predictive design reads and keeps, level by level.
fn explain_predictive(
    out: &mut String,
    model: &Model,
    plan: &Plan,
    p: &Program,
    st: &crate::cascade::Structure,
) {
    let _ = writeln!(
        out,
        "predictive design (cascade = predictive): it reads r_n … r_n+{}; each block aims at the sample it reaches, from the model's predictions, and its decisions are kept, not extrapolated:",
        p.preview()
    );
    if p.passes > 1 && p.newton {
        let _ = writeln!(
            out,
            "  a circular prediction (a state this step's command moves where no decision places it): {} passes over the step, the first from the previous command, each but the last followed by a Newton step on the circular inputs (the pass's derivative by forward-mode tangents; `passes = N`)",
            p.passes
        );
    } else if p.passes > 1 {
        let _ = writeln!(
            out,
            "  a circular prediction (a state this step's command moves where no decision places it): {} fixed-point passes over the step, the first from the previous command (a statement on the circular chain has no tangent, so no Newton step; `passes = N`)",
            p.passes
        );
    }
    for (l, level) in plan.levels.iter().enumerate() {
        let aims: Vec<String> = st.leads[l]
            .iter()
            .enumerate()
            .map(|(b, lead)| format!("block {} at n+{lead} (aims at n+{})", b + 1, lead + 1))
            .collect();
        // The past decisions of the states this level decides.
        let mut kept: Vec<String> = Vec::new();
        for blk in &level.blocks {
            for u in &blk.unknowns {
                if let Unknown::Sacrificed(s) = *u {
                    let samples: Vec<String> = p
                        .fifo
                        .iter()
                        .filter(|e| e.state == s)
                        .map(|e| format!("n+{}", e.ahead))
                        .collect();
                    if !samples.is_empty() {
                        kept.push(format!("{}_ez for {}", model.states[s], samples.join(", ")));
                    }
                }
            }
        }
        let _ = writeln!(
            out,
            "  level {}: {}; keeps {}",
            l + 1,
            aims.join(", "),
            if kept.is_empty() {
                "nothing".to_string()
            } else {
                kept.join("; ")
            }
        );
    }
}

/// What each statement is described against.
struct Lines<'a> {
    model: &'a Model,
    p: &'a Program,
}

impl Lines<'_> {
    /// One statement's line.
    fn statement(&self, kind: &StmtKind) -> String {
        match kind {
            StmtKind::ReadState(ls) => self.read_state(ls),
            StmtKind::ReadReferences {
                now,
                next,
                rates,
                accel,
            } => self.read_references(now, next, *rates, accel),
            StmtKind::ReferenceRate { local, now, .. } => self.reference_rate(*local, *now),
            StmtKind::ReadAhead(samples) => self.read_ahead(samples),
            StmtKind::Period(l) => self.period(*l),
            StmtKind::Param { local, param } => self.param(*local, *param),
            StmtKind::PresentInputs { locals, measured } => self.present_inputs(locals, *measured),
            StmtKind::PreviousReference {
                local,
                measured,
                angle,
                ..
            } => self.previous_reference(*local, *measured, *angle),
            StmtKind::Recall {
                local,
                measured,
                angle,
                ..
            } => self.recall(*local, *measured, *angle),
            StmtKind::Bound { local, slot } => self.bound(*local, *slot),
            StmtKind::BoundBlock {
                unknowns,
                slots,
                matrix,
                rhs,
            } => self.bound_block(unknowns, slots, matrix, rhs),
            StmtKind::IntegralGain { local, pos, order } => {
                self.integral_gain(*local, *pos, *order)
            }
            StmtKind::Integrate {
                local,
                error,
                lower,
                ..
            } => self.integrate(*local, *error, *lower),
            StmtKind::Gain { local, state } => self.gain(*local, *state),
            StmtKind::Let { local, expr } => self.let_(*local, *expr),
            StmtKind::Divide {
                local,
                num,
                den,
                fallback,
                row,
            } => self.divide(*local, *num, *den, *fallback, *row),
            StmtKind::PolarAngle {
                local,
                p1,
                p2,
                measured,
                ..
            } => self.polar_angle(*local, *p1, *p2, *measured),
            StmtKind::ChordAngle {
                local,
                p1,
                p2,
                measured,
                ..
            } => self.chord_angle(*local, *p1, *p2, *measured),
            StmtKind::ChordSpeed {
                local,
                p1,
                p2,
                measured,
                half_turn,
                ..
            } => self.chord_speed(*local, *p1, *p2, *measured, *half_turn),
            StmtKind::RotationOffset {
                angle,
                magnitude,
                p1,
                p2,
                lateral,
                measured,
                ..
            } => self.rotation_offset(*angle, *magnitude, *p1, *p2, *lateral, *measured),
            StmtKind::Invert {
                local,
                func,
                arg,
                row,
                ..
            } => self.invert(*local, *func, *arg, *row),
            StmtKind::Newton {
                unknowns,
                residuals,
                start,
                ..
            } => self.newton(unknowns, residuals, start),
            StmtKind::LeastSquares {
                unknowns,
                matrix,
                rhs,
                ..
            } => self.least_squares(unknowns, matrix, rhs),
            StmtKind::SingularBlock {
                det,
                unknowns,
                matrix,
                rhs,
                row,
            } => self.singular_block(*det, unknowns, matrix, rhs, *row),
            StmtKind::Extrapolate { local, now, slot } => self.extrapolate(*local, *now, *slot),
            StmtKind::Command(us) => self.command(us),
            StmtKind::Remember => self.remember(),
        }
    }

    /// [`StmtKind::ReadState`].
    fn read_state(&self, ls: &[Local]) -> String {
        let list = |ls: &[Local]| {
            ls.iter()
                .map(|l| local_name(self.p, *l))
                .collect::<Vec<_>>()
                .join(", ")
        };
        format!("[{}] = x_n (each finite)", list(ls))
    }

    /// [`StmtKind::ReadReferences`].
    fn read_references(
        &self,
        now: &[Local],
        next: &[Local],
        rates: bool,
        accel: &[Local],
    ) -> String {
        let list = |ls: &[Local]| {
            ls.iter()
                .map(|l| local_name(self.p, *l))
                .collect::<Vec<_>>()
                .join(", ")
        };
        format!(
            "[{}] = z_ref,n; [{}] = {}{} (each finite)",
            list(now),
            list(next),
            if rates { "dz_ref/dt at n" } else { "z_ref,n+1" },
            if accel.is_empty() {
                String::new()
            } else {
                format!("; [{}] = d²z_ref/dt² at n", list(accel))
            }
        )
    }

    /// [`StmtKind::ReferenceRate`].
    fn reference_rate(&self, local: Local, now: Local) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        format!(
            "{} = ({} - its previous value) / T (0 at the first step)",
            name(&local),
            name(&now)
        )
    }

    /// [`StmtKind::ReadAhead`].
    fn read_ahead(&self, samples: &[Vec<Local>]) -> String {
        let list = |ls: &[Local]| {
            ls.iter()
                .map(|l| local_name(self.p, *l))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let rows: Vec<String> = samples
            .iter()
            .enumerate()
            .map(|(k, row)| format!("[{}] = z_ref,n+{}", list(row), k + 2))
            .collect();
        format!("{} (each finite)", rows.join("; "))
    }

    /// [`StmtKind::Period`].
    fn period(&self, l: Local) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        format!("{} = period", name(&l))
    }

    /// [`StmtKind::Param`].
    fn param(&self, local: Local, param: usize) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        let model = self.model;
        format!("{} = model.{}", name(&local), model.params[param])
    }

    /// [`StmtKind::PresentInputs`].
    fn present_inputs(&self, locals: &[Local], measured: bool) -> String {
        let list = |ls: &[Local]| {
            ls.iter()
                .map(|l| local_name(self.p, *l))
                .collect::<Vec<_>>()
                .join(", ")
        };
        format!(
            "[{}] = {}the previous command (0 at the first step)",
            list(locals),
            if measured {
                "the measured inputs where the plant measures them, else "
            } else {
                ""
            }
        )
    }

    /// [`StmtKind::PreviousReference`].
    fn previous_reference(&self, local: Local, measured: Local, angle: bool) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        remembered(
            &name(&local),
            &name(&measured),
            angle,
            "the previous decision",
            "at the first step",
        )
    }

    /// [`StmtKind::Recall`].
    fn recall(&self, local: Local, measured: Local, angle: bool) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        remembered(
            &name(&local),
            &name(&measured),
            angle,
            "the decision remembered for it",
            "until the memory is filled",
        )
    }

    /// [`StmtKind::Bound`].
    fn bound(&self, local: Local, slot: usize) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        format!(
            "{} = {} within the reference bounds [{slot}]",
            name(&local),
            name(&local)
        )
    }

    /// [`StmtKind::BoundBlock`].
    fn bound_block(
        &self,
        unknowns: &[Local],
        slots: &[Option<usize>],
        matrix: &[Vec<NodeId>],
        rhs: &[NodeId],
    ) -> String {
        let list = |ls: &[Local]| {
            ls.iter()
                .map(|l| local_name(self.p, *l))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let p = self.p;
        let (a, b) = system_text(p, matrix, rhs);
        let bounds: Vec<String> = slots
            .iter()
            .map(|s| match s {
                Some(s) => format!("bounds [{s}]"),
                None => "free".to_string(),
            })
            .collect();
        format!(
                "[{}] = argmin ‖A z − b‖² within [{}] where the block's solution leaves them (else as it is), A = [{}], b = [{}]",
                list(unknowns),
                bounds.join(", "),
                a.join(", "),
                b.join(", ")
            )
    }

    /// [`StmtKind::IntegralGain`].
    fn integral_gain(&self, local: Local, pos: usize, order: usize) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        let field = if order == 1 {
            "ki".to_string()
        } else {
            format!("ki{order}")
        };
        format!("{} = integral.{field}[{pos}]", name(&local))
    }

    /// [`StmtKind::Integrate`].
    fn integrate(&self, local: Local, error: NodeId, lower: Option<usize>) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        let p = self.p;
        let what = match lower {
            None => format!("({})", p.arena.display(error)),
            Some(_) => "(the order below, at n)".to_string(),
        };
        format!(
            "{} = U_n + T {what} while |{}| ≤ window (else U_n), clamped to ±limit",
            name(&local),
            p.arena.display(error)
        )
    }

    /// [`StmtKind::Gain`].
    fn gain(&self, local: Local, state: usize) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        let model = self.model;
        format!("{} = gains.{}", name(&local), model.states[state])
    }

    /// [`StmtKind::Let`].
    fn let_(&self, local: Local, expr: NodeId) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        let p = self.p;
        format!("{} = {}", name(&local), p.arena.display(expr))
    }

    /// [`StmtKind::Divide`].
    fn divide(
        &self,
        local: Local,
        num: NodeId,
        den: Local,
        fallback: Option<Local>,
        row: usize,
    ) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        let p = self.p;
        let model = self.model;
        let otherwise = match p.no_solution {
            crate::model::NoSolution::Best => format!(
                "else {} (the pivot of row der({}) vanishes: flagged as clamped)",
                fallback.map_or_else(|| "0".to_string(), |f| name(&f)),
                model.states[row]
            ),
            crate::model::NoSolution::Error => {
                format!("else the row der({}) is singular", model.states[row])
            }
        };
        let num = match p.arena.node(num) {
            crate::expr::Node::Var(_) | crate::expr::Node::Const(_) => {
                p.arena.display(num).to_string()
            }
            _ => format!("({})", p.arena.display(num)),
        };
        format!(
            "{} = {num} / {} while |{}| > 1e-12, {otherwise}",
            name(&local),
            name(&den),
            name(&den),
        )
    }

    /// [`StmtKind::PolarAngle`].
    fn polar_angle(&self, local: Local, p1: Local, p2: Local, measured: Local) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        format!(
            "{} = atan2({}, {}) on the branch nearest {} (held while ({}, {}) ≈ 0)",
            name(&local),
            name(&p2),
            name(&p1),
            name(&measured),
            name(&p1),
            name(&p2)
        )
    }

    /// [`StmtKind::ChordAngle`].
    fn chord_angle(&self, local: Local, p1: Local, p2: Local, measured: Local) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        format!(
            "{q} = {m} + 2 alpha, alpha = atan2({p2}, {p1}) - {m} in (-pi/2, pi/2]: the heading at the end of the arc with chord ({p1}, {p2}) (held while ({p1}, {p2}) ≈ 0)",
            q = name(&local),
            m = name(&measured),
            p1 = name(&p1),
            p2 = name(&p2)
        )
    }

    /// [`StmtKind::ChordSpeed`].
    fn chord_speed(
        &self,
        local: Local,
        p1: Local,
        p2: Local,
        measured: Local,
        half_turn: Local,
    ) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        format!(
            "{v} = {h} ({p1}^2 + {p2}^2) / ({p2} cos {m} - {p1} sin {m}) where |sin alpha| >= 1e-2, else the arc-consistent ({p1} cos({m} + {h}) + {p2} sin({m} + {h})) {h} / sin {h}",
            v = name(&local),
            h = name(&half_turn),
            m = name(&measured),
            p1 = name(&p1),
            p2 = name(&p2)
        )
    }

    /// [`StmtKind::RotationOffset`].
    fn rotation_offset(
        &self,
        angle: Local,
        magnitude: Local,
        p1: Local,
        p2: Local,
        lateral: Local,
        measured: Local,
    ) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        format!(
            "[{q}, {s}] = [atan2({p2}, {p1}) - atan2({w}, {s}), sqrt({p1}^2 + {p2}^2 - {w}^2)] on the branch nearest {m} ({s} = 0 when |p| < |{w}|: least squares)",
            q = name(&angle),
            s = name(&magnitude),
            p1 = name(&p1),
            p2 = name(&p2),
            w = name(&lateral),
            m = name(&measured)
        )
    }

    /// [`StmtKind::Invert`].
    fn invert(&self, local: Local, func: ScalarFunc, arg: Local, row: usize) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        let model = self.model;
        format!(
            "{} = {} (outside it, der({}) has no exact solution: the argument's nearest value inside, its least-squares best, and the step is flagged as clamped)",
            name(&local),
            inverse_text(func, &name(&arg)),
            model.states[row]
        )
    }

    /// [`StmtKind::Newton`].
    fn newton(&self, unknowns: &[Local], residuals: &[NodeId], start: &[Option<Local>]) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        let list = |ls: &[Local]| {
            ls.iter()
                .map(|l| local_name(self.p, *l))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let p = self.p;
        let first: Vec<String> = start
            .iter()
            .map(|s| s.as_ref().map_or("previous".to_string(), name))
            .collect();
        let r: Vec<String> = residuals
            .iter()
            .map(|&e| p.arena.display(e).to_string())
            .collect();
        let otherwise = match p.no_solution {
                crate::model::NoSolution::Best => "where it finds no exact solution, the least-squares best it reached, and the step is flagged as clamped (`no_solution = best`)",
                crate::model::NoSolution::Error => "where it finds no exact solution, a step error (`no_solution = error`)",
            };
        format!(
                "[{}] solve [{}] = 0 by Levenberg–Marquardt with the symbolic Jacobian, from [{}] (inputs from the previous solution, 0 at first); {otherwise}",
                list(unknowns),
                r.join(", "),
                first.join(", ")
            )
    }

    /// [`StmtKind::LeastSquares`].
    fn least_squares(&self, unknowns: &[Local], matrix: &[Vec<NodeId>], rhs: &[NodeId]) -> String {
        let list = |ls: &[Local]| {
            ls.iter()
                .map(|l| local_name(self.p, *l))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let p = self.p;
        let (a, b) = system_text(p, matrix, rhs);
        format!(
            "[{}] = A⁺ b (minimum-norm least squares), A = [{}], b = [{}]",
            list(unknowns),
            a.join(", "),
            b.join(", ")
        )
    }

    /// [`StmtKind::SingularBlock`].
    fn singular_block(
        &self,
        det: Local,
        unknowns: &[Local],
        matrix: &[Vec<NodeId>],
        rhs: &[NodeId],
        row: usize,
    ) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        let list = |ls: &[Local]| {
            ls.iter()
                .map(|l| local_name(self.p, *l))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let p = self.p;
        let model = self.model;
        match p.no_solution {
            crate::model::NoSolution::Best => {
                let (a, b) = system_text(p, matrix, rhs);
                format!(
                    "[{}] = A⁺ b where |{}| ≤ 1e-12 (the block of row der({}) is singular: minimum-norm least squares, flagged as clamped), else as they are, A = [{}], b = [{}]",
                    list(unknowns),
                    name(&det),
                    model.states[row],
                    a.join(", "),
                    b.join(", ")
                )
            }
            crate::model::NoSolution::Error => format!(
                "check |{}| > 1e-12, else the block of row der({}) is singular",
                name(&det),
                model.states[row]
            ),
        }
    }

    /// [`StmtKind::Extrapolate`].
    fn extrapolate(&self, local: Local, now: Local, slot: usize) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        let p = self.p;
        let angle = p.memory[slot].angle;
        format!(
            "{} = extrapolate({}) from its past values{}",
            name(&local),
            name(&now),
            if angle { ", differences wrapped" } else { "" }
        )
    }

    /// [`StmtKind::Command`].
    fn command(&self, us: &[Local]) -> String {
        let list = |ls: &[Local]| {
            ls.iter()
                .map(|l| local_name(self.p, *l))
                .collect::<Vec<_>>()
                .join(", ")
        };
        format!("u_n = [{}] (each finite)", list(us))
    }

    /// [`StmtKind::Remember`].
    fn remember(&self) -> String {
        let name = |l: &Local| local_name(self.p, *l);
        let p = self.p;
        let ms: Vec<String> = p.memory.iter().map(|m| name(&m.now)).collect();
        let warm = if p.warm > 0 {
            " and the numeric blocks' solutions"
        } else {
            ""
        };
        let fifo = if p.fifo.is_empty() {
            String::new()
        } else {
            let f: Vec<String> = p.fifo.iter().map(|e| name(&e.source)).collect();
            format!("; the past decisions become [{}]", f.join(", "))
        };
        format!("remember [{}]{warm}{fifo}", ms.join(", "))
    }
}

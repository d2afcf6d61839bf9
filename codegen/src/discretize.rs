//! Discretisation rules: each turns one row of `ẋ = f(x) + g(x) u` into the right-hand side `b`
//! that the row's `A u = b` equation must meet at sample `n`.
//!
//! A rule is one [`Rule`] value: adding a discretisation means adding one target function and one
//! entry in [`rule`]; the lowering stage and every renderer stay as they are.

use crate::expr::{Arena, Node, NodeId};
use crate::model::Discretization;

/// The quantities a row target is built from, as arena nodes.
#[derive(Clone, Copy, Debug)]
pub struct RowVars {
    /// The measured value `z_n` of the row's state.
    pub measured: NodeId,
    /// The row's reference at sample `n` (`z_ref,n`, or `z̄_ez,n` for a sacrificed state).
    pub now: NodeId,
    /// The row's reference at sample `n + 1` (`z_ref,n+1`, or the extrapolated `z̄_ez,n+1`).
    pub next: NodeId,
    /// The row's gain `k`.
    pub gain: NodeId,
    /// The sampling period `T`.
    pub period: NodeId,
    /// The row's present rate `f(x_n) + g(x_n) u_n`, for rules that need it
    /// ([`Rule::present_rate`]).
    pub rate: Option<NodeId>,
    /// The rate of the row's reference (`ż_ref`, or the backward difference of `z̄_ez`), for
    /// continuous-time rules ([`Rule::reference_rate`]).
    pub reference_rate: Option<NodeId>,
}

/// What a decided sacrificed reference stands for under a rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Timing {
    /// The decided value is `z̄_ez,n`; its row aims at the extrapolated `z̄_ez,n+1` (Euler, (30)).
    Now,
    /// The decided value is `z̄_ez,n+1` itself; its row starts from the previous decision
    /// (`z̄_ez,n`, the measured value at the first step): the trapezoidal rule, (33)–(34).
    Next,
}

/// One discretisation rule.
#[derive(Debug)]
pub struct Rule {
    /// Its name in `labc_model!` (`discretization = …;`).
    pub name: &'static str,
    /// How the plant is discretised, for explanations.
    pub plant: &'static str,
    /// How each row's target is formed, for explanations.
    pub target_text: &'static str,
    /// The paper's equation for the row target.
    pub equation: &'static str,
    /// Builds the row's `b`.
    pub target: fn(&mut Arena, &RowVars) -> NodeId,
    /// Whether the target needs the row's present rate [`RowVars::rate`].
    pub present_rate: bool,
    /// What a decided sacrificed reference stands for.
    pub timing: Timing,
    /// Whether the rule is in continuous time: its targets use the references' rates instead of
    /// their next values, and its gains are any `k > 0`.
    pub reference_rate: bool,
    /// Whether the rule is the exact zero-order-hold map: its polar pairs are solved as the chord
    /// of an arc (paper (41)–(44)), and every other row must be driven by inputs and parameters
    /// alone (where Euler is exact).
    pub exact_map: bool,
}

/// Forward Euler (paper eq. (19)) with the desired next value of eq. (21):
/// `z_des,n+1 = z_ref,n+1 − k (z_ref,n − z_n)`, so `b = (z_des,n+1 − z_n) / T`.
///
/// Built in the equation's own order of operations (no reordering by the simplifier), so that the
/// generated code computes exactly `(z_ref,n+1 − k (z_ref,n − z_n) − z_n) / T`.
fn euler_target(arena: &mut Arena, v: &RowVars) -> NodeId {
    let step = desired_step(arena, v);
    arena.raw(Node::Div(step, v.period))
}

/// `a − b` as written (`a + (−b)`, no reordering by the simplifier).
fn raw_sub(arena: &mut Arena, a: NodeId, b: NodeId) -> NodeId {
    let nb = arena.raw(Node::Neg(b));
    arena.raw(Node::Add(a, nb))
}

/// `z_des,n+1 − z_n = z_ref,n+1 − k (z_ref,n − z_n) − z_n` (eq. (21)) in the equation's order.
fn desired_step(arena: &mut Arena, v: &RowVars) -> NodeId {
    let error = raw_sub(arena, v.now, v.measured);
    let damped = arena.raw(Node::Mul(v.gain, error));
    let desired = raw_sub(arena, v.next, damped);
    raw_sub(arena, desired, v.measured)
}

const EULER: Rule = Rule {
    name: "euler",
    plant: "x_(n+1) = x_n + T (f(x_n) + g(x_n) u_n)  (19)",
    target_text: "b = (z_ref,n+1 - k (z_ref,n - z_n) - z_n) / T",
    equation: "(21)",
    target: euler_target,
    present_rate: false,
    timing: Timing::Now,
    reference_rate: false,
    exact_map: false,
};

/// Continuous time (paper eqs. (9), (15)): each row's rate must be
/// `ż_des = ż_ref + k (z_ref − z)` (`k > 0`), evaluated at every sample.
fn continuous_target(arena: &mut Arena, v: &RowVars) -> NodeId {
    let error = raw_sub(arena, v.now, v.measured);
    let damped = arena.raw(Node::Mul(v.gain, error));
    let rate = v
        .reference_rate
        .expect("a continuous-time rule needs the reference rate");
    arena.raw(Node::Add(rate, damped))
}

const CONTINUOUS: Rule = Rule {
    name: "continuous",
    plant: "ẋ = f(x) + g(x) u, evaluated at each sample",
    target_text: "b = ż_ref + k (z_ref - z), k > 0",
    equation: "(9)",
    target: continuous_target,
    present_rate: false,
    timing: Timing::Now,
    reference_rate: true,
    exact_map: false,
};

/// The trapezoidal rule (paper eq. (31)): `x_n+1 = x_n + T/2 (ẋ_n + ẋ_n+1)`, so the row's rate at
/// `n + 1` must be `2 (z_des,n+1 − z_n) / T − ẋ_n` (33), with `ẋ_n = f(x_n) + g(x_n) u_n`.
fn trapezoidal_target(arena: &mut Arena, v: &RowVars) -> NodeId {
    let step = desired_step(arena, v);
    let two = arena.constant(2.0);
    let doubled = arena.raw(Node::Mul(two, step));
    let rate = arena.raw(Node::Div(doubled, v.period));
    let present = v.rate.expect("the trapezoidal rule needs the present rate");
    raw_sub(arena, rate, present)
}

const TRAPEZOIDAL: Rule = Rule {
    name: "trapezoidal",
    plant: "x_(n+1) = x_n + T/2 (f(x_n) + g(x_n) u_n + f(x_n+1) + g(x_n+1) u_n+1)  (31)",
    target_text: "b = 2 (z_ref,n+1 - k (z_ref,n - z_n) - z_n) / T - (f(x_n) + g(x_n) u_n)",
    equation: "(33)",
    target: trapezoidal_target,
    present_rate: true,
    timing: Timing::Next,
    reference_rate: false,
    exact_map: false,
};

/// The exact zero-order-hold map (paper eq. (38)): with the inputs held over the sample, a row
/// driven by inputs and parameters alone moves by exactly `T (f + g u)`, so its target is Euler's
/// `b = (z_des,n+1 − z_n) / T` (42); the unicycle pair `s cos q, s sin q` moves along the chord of
/// an arc, which the lowering solves by its own pattern from the same targets. A decided reference
/// is `z̄_ez,n+1` itself, as in (41)–(43).
const EXACT: Rule = Rule {
    name: "exact",
    plant: "x_(n+1) = the zero-order-hold map of ẋ = f(x) + g(x) u over T  (38)",
    target_text: "b = (z_ref,n+1 - k (z_ref,n - z_n) - z_n) / T, the displacement (42) per T",
    equation: "(42)",
    target: euler_target,
    present_rate: false,
    timing: Timing::Next,
    reference_rate: false,
    exact_map: true,
};

/// The rule of a declared discretisation.
pub fn rule(d: Discretization) -> &'static Rule {
    match d {
        Discretization::Euler => &EULER,
        Discretization::Trapezoidal => &TRAPEZOIDAL,
        Discretization::Continuous => &CONTINUOUS,
        Discretization::Exact => &EXACT,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_target_is_eq_21() {
        let mut a = Arena::new();
        let names = ["z", "r", "rn", "k", "T"];
        let vars: Vec<NodeId> = names
            .iter()
            .map(|n| {
                let v = a.new_var(*n);
                a.var(v)
            })
            .collect();
        let rv = RowVars {
            measured: vars[0],
            now: vars[1],
            next: vars[2],
            gain: vars[3],
            period: vars[4],
            rate: None,
            reference_rate: None,
        };
        let b = (rule(Discretization::Euler).target)(&mut a, &rv);
        let vals = [0.3, 1.1, 1.25, 0.7, 0.1];
        let want = (1.25 - 0.7 * (1.1 - 0.3) - 0.3) / 0.1;
        assert!((a.eval(b, &vals) - want).abs() < 1e-12);
    }
}

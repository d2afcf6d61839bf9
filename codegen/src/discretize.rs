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
}

/// Forward Euler (paper eq. (19)) with the desired next value of eq. (21):
/// `z_des,n+1 = z_ref,n+1 − k (z_ref,n − z_n)`, so `b = (z_des,n+1 − z_n) / T`.
///
/// Built in the equation's own order of operations (no reordering by the simplifier), so that the
/// generated code computes exactly `(z_ref,n+1 − k (z_ref,n − z_n) − z_n) / T`.
fn euler_target(arena: &mut Arena, v: &RowVars) -> NodeId {
    let sub = |arena: &mut Arena, a, b| {
        let nb = arena.raw(Node::Neg(b));
        arena.raw(Node::Add(a, nb))
    };
    let error = sub(arena, v.now, v.measured);
    let damped = arena.raw(Node::Mul(v.gain, error));
    let desired = sub(arena, v.next, damped);
    let step = sub(arena, desired, v.measured);
    arena.raw(Node::Div(step, v.period))
}

const EULER: Rule = Rule {
    name: "euler",
    plant: "x_(n+1) = x_n + T (f(x_n) + g(x_n) u_n)  (19)",
    target_text: "b = (z_ref,n+1 - k (z_ref,n - z_n) - z_n) / T",
    equation: "(21)",
    target: euler_target,
};

/// The rule of a declared discretisation.
pub fn rule(d: Discretization) -> &'static Rule {
    match d {
        Discretization::Euler => &EULER,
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
        };
        let b = (rule(Discretization::Euler).target)(&mut a, &rv);
        let vals = [0.3, 1.1, 1.25, 0.7, 0.1];
        let want = (1.25 - 0.7 * (1.1 - 0.3) - 0.3) / 0.1;
        assert!((a.eval(b, &vals) - want).abs() < 1e-12);
    }
}

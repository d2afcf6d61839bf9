//! Symbolic differentiation on the expression arena, one rule per node kind.

use crate::expr::{Arena, Func, Node, NodeId, VarId};
use std::collections::HashMap;

/// One derivative's memory: the derivative of each sub-expression done, and whether each
/// refers to the variable.
#[derive(Default)]
struct Memo {
    done: HashMap<NodeId, NodeId>,
    depends: HashMap<NodeId, bool>,
}

impl Arena {
    /// `∂e/∂v`, simplified. Results are memoised per call, so shared sub-expressions are
    /// differentiated once.
    pub fn derivative(&mut self, e: NodeId, v: VarId) -> NodeId {
        let mut memo = Memo::default();
        self.derivative_memo(e, v, &mut memo)
    }

    /// Whether `e` refers to `v`, every node visited once per derivative (the answers of its
    /// sub-expressions are kept in `memo`): linear in the expression's size, not quadratic.
    fn depends_memo(&self, e: NodeId, v: VarId, memo: &mut Memo) -> bool {
        if let Some(&d) = memo.depends.get(&e) {
            return d;
        }
        // Post-order without recursion: a node is decided once its children are.
        let mut stack = vec![(e, false)];
        while let Some((n, expanded)) = stack.pop() {
            if memo.depends.contains_key(&n) {
                continue;
            }
            let children = self.children(n);
            if expanded || children.is_empty() {
                let d = match self.node(n) {
                    Node::Var(w) => w == v,
                    _ => children.iter().any(|c| memo.depends[c]),
                };
                memo.depends.insert(n, d);
            } else {
                stack.push((n, true));
                stack.extend(
                    children
                        .into_iter()
                        .filter(|c| !memo.depends.contains_key(c))
                        .map(|c| (c, false)),
                );
            }
        }
        memo.depends[&e]
    }

    fn derivative_memo(&mut self, e: NodeId, v: VarId, memo: &mut Memo) -> NodeId {
        if let Some(&d) = memo.done.get(&e) {
            return d;
        }
        let d = if !self.depends_memo(e, v, memo) {
            self.constant(0.0)
        } else {
            match self.node(e) {
                Node::Const(_) => self.constant(0.0),
                Node::Var(w) => self.constant(if w == v { 1.0 } else { 0.0 }),
                Node::Add(a, b) => {
                    let (da, db) = (
                        self.derivative_memo(a, v, memo),
                        self.derivative_memo(b, v, memo),
                    );
                    self.add(da, db)
                }
                Node::Neg(a) => {
                    let da = self.derivative_memo(a, v, memo);
                    self.neg(da)
                }
                Node::Mul(a, b) => self.d_mul(a, b, v, memo),
                Node::Div(a, b) => self.d_div(a, b, v, memo),
                Node::Powi(a, n) => self.d_powi(a, n, v, memo),
                Node::Call(f, a) => {
                    let outer = self.d_call_outer(f, a);
                    let da = self.derivative_memo(a, v, memo);
                    self.mul(outer, da)
                }
                Node::Atan2(y, x) => self.d_atan2(y, x, v, memo),
            }
        };
        memo.done.insert(e, d);
        d
    }

    /// Product rule: `(a b)' = a' b + a b'`.
    fn d_mul(&mut self, a: NodeId, b: NodeId, v: VarId, memo: &mut Memo) -> NodeId {
        let da = self.derivative_memo(a, v, memo);
        let db = self.derivative_memo(b, v, memo);
        let l = self.mul(da, b);
        let r = self.mul(a, db);
        self.add(l, r)
    }

    /// Quotient rule: `(a / b)' = a' / b − a b' / b²`.
    fn d_div(&mut self, a: NodeId, b: NodeId, v: VarId, memo: &mut Memo) -> NodeId {
        let da = self.derivative_memo(a, v, memo);
        let db = self.derivative_memo(b, v, memo);
        let l = self.div(da, b);
        let num = self.mul(a, db);
        let b2 = self.powi(b, 2);
        let r = self.div(num, b2);
        self.sub(l, r)
    }

    /// Power rule: `(a^n)' = n a^(n−1) a'`.
    fn d_powi(&mut self, a: NodeId, n: i32, v: VarId, memo: &mut Memo) -> NodeId {
        let da = self.derivative_memo(a, v, memo);
        let c = self.constant(n as f64);
        let p = self.powi(a, n - 1);
        let cp = self.mul(c, p);
        self.mul(cp, da)
    }

    /// `f'(a)` for the unary functions (the chain rule factor `a'` is applied by the caller).
    fn d_call_outer(&mut self, f: Func, a: NodeId) -> NodeId {
        let one = self.constant(1.0);
        match f {
            Func::Sin => self.call(Func::Cos, a),
            Func::Cos => {
                let s = self.call(Func::Sin, a);
                self.neg(s)
            }
            Func::Tan => {
                let c = self.call(Func::Cos, a);
                let c2 = self.powi(c, 2);
                self.div(one, c2)
            }
            Func::Asin | Func::Acos => {
                let a2 = self.powi(a, 2);
                let d = self.sub(one, a2);
                let s = self.call(Func::Sqrt, d);
                let r = self.div(one, s);
                if f == Func::Asin {
                    r
                } else {
                    self.neg(r)
                }
            }
            Func::Atan => {
                let a2 = self.powi(a, 2);
                let d = self.add(one, a2);
                self.div(one, d)
            }
            Func::Sqrt => {
                let two = self.constant(2.0);
                let s = self.call(Func::Sqrt, a);
                let d = self.mul(two, s);
                self.div(one, d)
            }
            Func::Exp => self.call(Func::Exp, a),
            Func::Ln => self.div(one, a),
            Func::Abs => {
                // sign(a) = a / |a|, undefined at 0 like the derivative itself.
                let m = self.call(Func::Abs, a);
                self.div(a, m)
            }
            Func::Tanh => {
                let t = self.call(Func::Tanh, a);
                let t2 = self.powi(t, 2);
                self.sub(one, t2)
            }
            Func::Sinh => self.call(Func::Cosh, a),
            Func::Cosh => self.call(Func::Sinh, a),
        }
    }

    /// `atan2(y, x)' = (x y' − y x') / (x² + y²)`.
    fn d_atan2(&mut self, y: NodeId, x: NodeId, v: VarId, memo: &mut Memo) -> NodeId {
        let dy = self.derivative_memo(y, v, memo);
        let dx = self.derivative_memo(x, v, memo);
        let l = self.mul(x, dy);
        let r = self.mul(y, dx);
        let num = self.sub(l, r);
        let x2 = self.powi(x, 2);
        let y2 = self.powi(y, 2);
        let den = self.add(x2, y2);
        self.div(num, den)
    }
}

#[cfg(test)]
mod tests {
    use crate::expr::{Arena, Func};

    /// Compares the symbolic derivative with a central difference at a few points.
    fn check(build: impl Fn(&mut Arena, crate::expr::NodeId) -> crate::expr::NodeId) {
        let mut a = Arena::new();
        let xv = a.new_var("x");
        let x = a.var(xv);
        let e = build(&mut a, x);
        let d = a.derivative(e, xv);
        for &p in &[0.3, 0.55, 0.8] {
            let h = 1e-6;
            let fd = (a.eval(e, &[p + h]) - a.eval(e, &[p - h])) / (2.0 * h);
            let sym = a.eval(d, &[p]);
            assert!(
                (fd - sym).abs() < 1e-6 * (1.0 + sym.abs()),
                "at {p}: {fd} vs {sym} for {}",
                a.display(d)
            );
        }
    }

    #[test]
    fn every_rule_matches_finite_differences() {
        for f in Func::ALL {
            check(|a, x| a.call(f, x));
        }
        check(|a, x| a.powi(x, 3));
        check(|a, x| a.powi(x, -2));
        check(|a, x| {
            let s = a.call(Func::Sin, x);
            a.mul(x, s)
        });
        check(|a, x| {
            let c = a.call(Func::Cos, x);
            a.div(x, c)
        });
        check(|a, x| {
            let two = a.constant(2.0);
            let p = a.mul(two, x);
            let one = a.constant(1.0);
            let q = a.sub(one, x);
            a.atan2(p, q)
        });
    }

    #[test]
    fn derivative_of_independent_expression_is_zero() {
        let mut a = Arena::new();
        let xv = a.new_var("x");
        let yv = a.new_var("y");
        let y = a.var(yv);
        let e = a.call(Func::Sin, y);
        let d = a.derivative(e, xv);
        assert_eq!(a.as_const(d), Some(0.0));
    }
}

//! The expression IR: a hash-consed arena of scalar expressions.
//!
//! Children are always created before their parents, so a node's id is larger than the ids of
//! everything it refers to, and identical sub-expressions are stored once. The smart constructors
//! ([`Arena::add`], [`Arena::mul`], …) fold constants and apply the algebraic identities
//! (`0 + a = a`, `1 · a = a`, `0 · a = 0`, `a − a = 0`, `a / 1 = a`, `a^1 = a`, …), and order the
//! operands of commutative operators by id so that `a · b` and `b · a` are the same node.

use std::collections::HashMap;
use std::fmt;

/// Index of a node in an [`Arena`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(u32);

impl NodeId {
    /// The position of the node in its arena.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// Index of a variable declared in an [`Arena`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct VarId(pub u32);

/// A unary function of the expression language.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[allow(missing_docs)]
pub enum Func {
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Sqrt,
    Exp,
    Ln,
    Abs,
    Tanh,
    Sinh,
    Cosh,
}

impl Func {
    /// Every function, for lookup by name.
    pub const ALL: [Func; 13] = [
        Func::Sin,
        Func::Cos,
        Func::Tan,
        Func::Asin,
        Func::Acos,
        Func::Atan,
        Func::Sqrt,
        Func::Exp,
        Func::Ln,
        Func::Abs,
        Func::Tanh,
        Func::Sinh,
        Func::Cosh,
    ];

    /// The name used in `labc_model!` source.
    pub fn name(self) -> &'static str {
        match self {
            Func::Sin => "sin",
            Func::Cos => "cos",
            Func::Tan => "tan",
            Func::Asin => "asin",
            Func::Acos => "acos",
            Func::Atan => "atan",
            Func::Sqrt => "sqrt",
            Func::Exp => "exp",
            Func::Ln => "ln",
            Func::Abs => "abs",
            Func::Tanh => "tanh",
            Func::Sinh => "sinh",
            Func::Cosh => "cosh",
        }
    }

    /// Looks a function up by its source name.
    pub fn from_name(name: &str) -> Option<Func> {
        Func::ALL.into_iter().find(|f| f.name() == name)
    }

    /// Evaluates the function on an `f64`.
    pub fn eval(self, a: f64) -> f64 {
        self.apply(a)
    }

    /// The function over any [`Real`](labc_core::Real) (`f64`: the standard library's).
    pub fn apply<S: labc_core::Real>(self, a: S) -> S {
        match self {
            Func::Sin => a.sin(),
            Func::Cos => a.cos(),
            Func::Tan => a.tan(),
            Func::Asin => a.asin(),
            Func::Acos => a.acos(),
            Func::Atan => a.atan(),
            Func::Sqrt => a.sqrt(),
            Func::Exp => a.exp(),
            Func::Ln => a.ln(),
            Func::Abs => a.abs(),
            Func::Tanh => a.tanh(),
            Func::Sinh => a.sinh(),
            Func::Cosh => a.cosh(),
        }
    }
}

/// One node of the arena. Constants are stored by their bit pattern so that nodes hash.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Node {
    /// A finite `f64` constant (its bits).
    Const(u64),
    /// A variable (state, input, parameter, or a runtime quantity of a derived controller).
    Var(VarId),
    /// `a + b`.
    Add(NodeId, NodeId),
    /// `a · b`.
    Mul(NodeId, NodeId),
    /// `a / b`.
    Div(NodeId, NodeId),
    /// `−a`.
    Neg(NodeId),
    /// `a ^ n` with an integer exponent.
    Powi(NodeId, i32),
    /// `f(a)`.
    Call(Func, NodeId),
    /// `atan2(y, x)`.
    Atan2(NodeId, NodeId),
}

/// A hash-consed arena of expressions over named variables.
#[derive(Clone, Debug, Default)]
pub struct Arena {
    nodes: Vec<Node>,
    index: HashMap<Node, NodeId>,
    var_names: Vec<String>,
}

impl Arena {
    /// An empty arena.
    pub fn new() -> Self {
        Self::default()
    }

    /// Declares a new variable and returns its id (names need not be unique; they are for display).
    pub fn new_var(&mut self, name: impl Into<String>) -> VarId {
        self.var_names.push(name.into());
        VarId(self.var_names.len() as u32 - 1)
    }

    /// How many variables have been declared.
    pub fn var_count(&self) -> usize {
        self.var_names.len()
    }

    /// The display name of a variable.
    pub fn var_name(&self, v: VarId) -> &str {
        &self.var_names[v.0 as usize]
    }

    /// The node stored at `id`.
    pub fn node(&self, id: NodeId) -> Node {
        self.nodes[id.index()]
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// True when the arena holds no node.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Interns `node` as it is, without simplification (used to rewrite expressions in terms of
    /// named sub-expressions without changing their shape).
    pub(crate) fn raw(&mut self, node: Node) -> NodeId {
        self.intern(node)
    }

    fn intern(&mut self, node: Node) -> NodeId {
        if let Some(&id) = self.index.get(&node) {
            return id;
        }
        let id = NodeId(self.nodes.len() as u32);
        self.nodes.push(node);
        self.index.insert(node, id);
        id
    }

    /// A constant. Non-finite values are a programming error (the parser rejects them).
    pub fn constant(&mut self, value: f64) -> NodeId {
        assert!(value.is_finite(), "non-finite constant in expression IR");
        // Normalise −0 to +0 so that both are one node.
        let value = if value == 0.0 { 0.0 } else { value };
        self.intern(Node::Const(value.to_bits()))
    }

    /// The value of a constant node, if it is one.
    pub fn as_const(&self, id: NodeId) -> Option<f64> {
        match self.node(id) {
            Node::Const(bits) => Some(f64::from_bits(bits)),
            _ => None,
        }
    }

    /// Whether node `id` is the constant `value` (`-0.0` equals `0.0`).
    pub fn is_const(&self, id: NodeId, value: f64) -> bool {
        self.as_const(id) == Some(value)
    }

    /// A variable reference.
    pub fn var(&mut self, v: VarId) -> NodeId {
        self.intern(Node::Var(v))
    }

    /// `a + b`, simplified.
    pub fn add(&mut self, a: NodeId, b: NodeId) -> NodeId {
        if let (Some(x), Some(y)) = (self.as_const(a), self.as_const(b)) {
            return self.fold(x + y, Node::Add(a, b));
        }
        if self.is_const(a, 0.0) {
            return b;
        }
        if self.is_const(b, 0.0) {
            return a;
        }
        // a + (−a) = 0
        if self.node(b) == Node::Neg(a) || self.node(a) == Node::Neg(b) {
            return self.constant(0.0);
        }
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        self.intern(Node::Add(a, b))
    }

    /// `a − b`, simplified.
    pub fn sub(&mut self, a: NodeId, b: NodeId) -> NodeId {
        if a == b {
            return self.constant(0.0);
        }
        let nb = self.neg(b);
        self.add(a, nb)
    }

    /// `−a`, simplified.
    pub fn neg(&mut self, a: NodeId) -> NodeId {
        match self.node(a) {
            Node::Const(bits) => self.constant(-f64::from_bits(bits)),
            Node::Neg(inner) => inner,
            _ => self.intern(Node::Neg(a)),
        }
    }

    /// `a · b`, simplified.
    pub fn mul(&mut self, a: NodeId, b: NodeId) -> NodeId {
        if let (Some(x), Some(y)) = (self.as_const(a), self.as_const(b)) {
            return self.fold(x * y, Node::Mul(a, b));
        }
        if self.is_const(a, 0.0) || self.is_const(b, 0.0) {
            return self.constant(0.0);
        }
        if self.is_const(a, 1.0) {
            return b;
        }
        if self.is_const(b, 1.0) {
            return a;
        }
        if self.is_const(a, -1.0) {
            return self.neg(b);
        }
        if self.is_const(b, -1.0) {
            return self.neg(a);
        }
        // Pull negations out so that sign does not hide identical products.
        if let Node::Neg(x) = self.node(a) {
            let p = self.mul(x, b);
            return self.neg(p);
        }
        if let Node::Neg(y) = self.node(b) {
            let p = self.mul(a, y);
            return self.neg(p);
        }
        if a == b {
            return self.powi(a, 2);
        }
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        self.intern(Node::Mul(a, b))
    }

    /// `a / b`, simplified. Division by the constant zero is kept as a node (it is reported by
    /// the analysis, never folded into an infinity).
    pub fn div(&mut self, a: NodeId, b: NodeId) -> NodeId {
        if let (Some(x), Some(y)) = (self.as_const(a), self.as_const(b)) {
            if y != 0.0 {
                return self.fold(x / y, Node::Div(a, b));
            }
        }
        if self.is_const(a, 0.0) && !self.is_const(b, 0.0) {
            return a;
        }
        if self.is_const(b, 1.0) {
            return a;
        }
        if self.is_const(b, -1.0) {
            return self.neg(a);
        }
        if let Node::Neg(x) = self.node(a) {
            let q = self.div(x, b);
            return self.neg(q);
        }
        self.intern(Node::Div(a, b))
    }

    /// `a ^ n`, simplified.
    pub fn powi(&mut self, a: NodeId, n: i32) -> NodeId {
        if n == 0 {
            return self.constant(1.0);
        }
        if n == 1 {
            return a;
        }
        if let Some(x) = self.as_const(a) {
            return self.fold(x.powi(n), Node::Powi(a, n));
        }
        if let Node::Powi(inner, m) = self.node(a) {
            if let Some(k) = m.checked_mul(n) {
                return self.powi(inner, k);
            }
        }
        self.intern(Node::Powi(a, n))
    }

    /// `f(a)`, folded when `a` is a constant and the result is finite.
    pub fn call(&mut self, f: Func, a: NodeId) -> NodeId {
        if let Some(x) = self.as_const(a) {
            return self.fold(f.eval(x), Node::Call(f, a));
        }
        self.intern(Node::Call(f, a))
    }

    /// `atan2(y, x)`.
    pub fn atan2(&mut self, y: NodeId, x: NodeId) -> NodeId {
        if let (Some(a), Some(b)) = (self.as_const(y), self.as_const(x)) {
            return self.fold(a.atan2(b), Node::Atan2(y, x));
        }
        self.intern(Node::Atan2(y, x))
    }

    /// A folded constant when finite, the unfolded node otherwise (e.g. `ln(0)`: kept so that the
    /// generated code, not the macro, meets it).
    fn fold(&mut self, value: f64, unfolded: Node) -> NodeId {
        if value.is_finite() {
            self.constant(value)
        } else {
            self.intern(unfolded)
        }
    }

    /// The direct children of a node.
    pub fn children(&self, id: NodeId) -> Vec<NodeId> {
        match self.node(id) {
            Node::Const(_) | Node::Var(_) => vec![],
            Node::Neg(a) | Node::Powi(a, _) | Node::Call(_, a) => vec![a],
            Node::Add(a, b) | Node::Mul(a, b) | Node::Div(a, b) | Node::Atan2(a, b) => vec![a, b],
        }
    }

    /// Whether the expression `id` refers to variable `v`.
    pub fn depends_on(&self, id: NodeId, v: VarId) -> bool {
        self.depends_on_any(id, &|w| w == v)
    }

    /// Whether the expression refers to any variable satisfying `pred`.
    pub fn depends_on_any(&self, id: NodeId, pred: &dyn Fn(VarId) -> bool) -> bool {
        let mut seen = vec![false; id.index() + 1];
        let mut stack = vec![id];
        while let Some(n) = stack.pop() {
            if std::mem::replace(&mut seen[n.index()], true) {
                continue;
            }
            match self.node(n) {
                Node::Var(w) if pred(w) => return true,
                _ => stack.extend(self.children(n)),
            }
        }
        false
    }

    /// The variables an expression refers to, each once, in increasing id order.
    pub fn vars_of(&self, id: NodeId) -> Vec<VarId> {
        let mut out = Vec::new();
        let mut seen = vec![false; id.index() + 1];
        let mut stack = vec![id];
        while let Some(n) = stack.pop() {
            if std::mem::replace(&mut seen[n.index()], true) {
                continue;
            }
            match self.node(n) {
                Node::Var(w) => out.push(w),
                _ => stack.extend(self.children(n)),
            }
        }
        out.sort();
        out.dedup();
        out
    }

    /// Rebuilds `id` with every variable for which `map` returns a node replaced by that node,
    /// simplifying on the way.
    pub fn substitute(&mut self, id: NodeId, map: &dyn Fn(VarId) -> Option<NodeId>) -> NodeId {
        let mut memo: HashMap<NodeId, NodeId> = HashMap::new();
        self.substitute_memo(id, map, &mut memo)
    }

    fn substitute_memo(
        &mut self,
        id: NodeId,
        map: &dyn Fn(VarId) -> Option<NodeId>,
        memo: &mut HashMap<NodeId, NodeId>,
    ) -> NodeId {
        if let Some(&done) = memo.get(&id) {
            return done;
        }
        let out = match self.node(id) {
            Node::Const(_) => id,
            Node::Var(v) => map(v).unwrap_or(id),
            Node::Add(a, b) => {
                let (a, b) = (
                    self.substitute_memo(a, map, memo),
                    self.substitute_memo(b, map, memo),
                );
                self.add(a, b)
            }
            Node::Mul(a, b) => {
                let (a, b) = (
                    self.substitute_memo(a, map, memo),
                    self.substitute_memo(b, map, memo),
                );
                self.mul(a, b)
            }
            Node::Div(a, b) => {
                let (a, b) = (
                    self.substitute_memo(a, map, memo),
                    self.substitute_memo(b, map, memo),
                );
                self.div(a, b)
            }
            Node::Atan2(a, b) => {
                let (a, b) = (
                    self.substitute_memo(a, map, memo),
                    self.substitute_memo(b, map, memo),
                );
                self.atan2(a, b)
            }
            Node::Neg(a) => {
                let a = self.substitute_memo(a, map, memo);
                self.neg(a)
            }
            Node::Powi(a, n) => {
                let a = self.substitute_memo(a, map, memo);
                self.powi(a, n)
            }
            Node::Call(f, a) => {
                let a = self.substitute_memo(a, map, memo);
                self.call(f, a)
            }
        };
        memo.insert(id, out);
        out
    }

    /// Evaluates an expression with the given variable values (indexed by [`VarId`]).
    ///
    /// # Panics
    /// If `values` is shorter than the largest variable id referred to.
    pub fn eval(&self, id: NodeId, values: &[f64]) -> f64 {
        let mut memo: HashMap<NodeId, f64> = HashMap::new();
        self.eval_memo(id, values, &mut memo)
    }

    fn eval_memo(&self, id: NodeId, values: &[f64], memo: &mut HashMap<NodeId, f64>) -> f64 {
        if let Some(&v) = memo.get(&id) {
            return v;
        }
        let out = match self.node(id) {
            Node::Const(bits) => f64::from_bits(bits),
            Node::Var(v) => values[v.0 as usize],
            Node::Add(a, b) => self.eval_memo(a, values, memo) + self.eval_memo(b, values, memo),
            Node::Mul(a, b) => self.eval_memo(a, values, memo) * self.eval_memo(b, values, memo),
            Node::Div(a, b) => self.eval_memo(a, values, memo) / self.eval_memo(b, values, memo),
            Node::Atan2(a, b) => self
                .eval_memo(a, values, memo)
                .atan2(self.eval_memo(b, values, memo)),
            Node::Neg(a) => -self.eval_memo(a, values, memo),
            Node::Powi(a, n) => self.eval_memo(a, values, memo).powi(n),
            Node::Call(f, a) => f.eval(self.eval_memo(a, values, memo)),
        };
        memo.insert(id, out);
        out
    }

    /// A displayable view of an expression, e.g. `v * cos(theta)`.
    pub fn display(&self, id: NodeId) -> Display<'_> {
        Display { arena: self, id }
    }
}

/// Formats an expression of an [`Arena`] in the `labc_model!` syntax.
pub struct Display<'a> {
    arena: &'a Arena,
    id: NodeId,
}

impl Display<'_> {
    fn write(&self, f: &mut fmt::Formatter<'_>, id: NodeId, parent_prec: u8) -> fmt::Result {
        let a = self.arena;
        let prec = match a.node(id) {
            Node::Add(..) => 1,
            Node::Mul(..) | Node::Div(..) => 2,
            Node::Neg(_) => 3,
            Node::Powi(..) => 4,
            _ => 5,
        };
        let paren = prec < parent_prec;
        if paren {
            write!(f, "(")?;
        }
        match a.node(id) {
            Node::Const(bits) => {
                let v = f64::from_bits(bits);
                // Very small or large magnitudes in exponent form (1e-300, not 300 zeros).
                let text = if v != 0.0 && !(1e-6..1e15).contains(&v.abs()) {
                    format!("{v:e}")
                } else {
                    format!("{v}")
                };
                if v < 0.0 && parent_prec > 1 {
                    write!(f, "({text})")?
                } else {
                    write!(f, "{text}")?
                }
            }
            Node::Var(v) => write!(f, "{}", a.var_name(v))?,
            Node::Add(x, y) => {
                self.write(f, x, 1)?;
                match a.node(y) {
                    Node::Neg(inner) => {
                        write!(f, " - ")?;
                        self.write(f, inner, 2)?;
                    }
                    _ => {
                        write!(f, " + ")?;
                        self.write(f, y, 1)?;
                    }
                }
            }
            Node::Mul(x, y) => {
                self.write(f, x, 2)?;
                write!(f, " * ")?;
                self.write(f, y, 3)?;
            }
            Node::Div(x, y) => {
                self.write(f, x, 2)?;
                write!(f, " / ")?;
                self.write(f, y, 3)?;
            }
            Node::Neg(x) => {
                write!(f, "-")?;
                self.write(f, x, 3)?;
            }
            Node::Powi(x, n) => {
                self.write(f, x, 5)?;
                write!(f, "^{n}")?;
            }
            Node::Call(func, x) => {
                write!(f, "{}(", func.name())?;
                self.write(f, x, 0)?;
                write!(f, ")")?;
            }
            Node::Atan2(y, x) => {
                write!(f, "atan2(")?;
                self.write(f, y, 0)?;
                write!(f, ", ")?;
                self.write(f, x, 0)?;
                write!(f, ")")?;
            }
        }
        if paren {
            write!(f, ")")?;
        }
        Ok(())
    }
}

impl fmt::Display for Display<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.write(f, self.id, 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_subexpressions_are_one_node() {
        let mut a = Arena::new();
        let x = a.new_var("x");
        let y = a.new_var("y");
        let (x, y) = (a.var(x), a.var(y));
        let p = a.mul(x, y);
        let q = a.mul(y, x);
        assert_eq!(p, q);
        let s1 = a.call(Func::Sin, p);
        let s2 = a.call(Func::Sin, q);
        assert_eq!(s1, s2);
    }

    #[test]
    fn identities_and_folding() {
        let mut a = Arena::new();
        let x = a.new_var("x");
        let x = a.var(x);
        let zero = a.constant(0.0);
        let one = a.constant(1.0);
        let two = a.constant(2.0);
        let three = a.constant(3.0);
        assert_eq!(a.add(x, zero), x);
        assert_eq!(a.mul(one, x), x);
        assert_eq!(a.mul(x, zero), zero);
        assert_eq!(a.sub(x, x), zero);
        assert_eq!(a.div(x, one), x);
        assert_eq!(a.powi(x, 1), x);
        assert_eq!(a.powi(x, 0), one);
        let five = a.add(two, three);
        assert_eq!(a.as_const(five), Some(5.0));
        let n = a.neg(x);
        assert_eq!(a.neg(n), x);
        let c = a.call(Func::Cos, zero);
        assert_eq!(a.as_const(c), Some(1.0));
        // ln(0) is not folded into −∞.
        let l = a.call(Func::Ln, zero);
        assert!(a.as_const(l).is_none());
    }

    #[test]
    fn substitute_and_eval() {
        let mut a = Arena::new();
        let xv = a.new_var("x");
        let yv = a.new_var("y");
        let (x, y) = (a.var(xv), a.var(yv));
        let c = a.call(Func::Cos, y);
        let e = a.mul(x, c);
        let zero = a.constant(0.0);
        let e0 = a.substitute(e, &|v| (v == xv).then_some(zero));
        assert_eq!(e0, zero);
        assert!((a.eval(e, &[2.0, 0.5]) - 2.0 * 0.5f64.cos()).abs() < 1e-15);
        assert_eq!(a.display(e).to_string(), "x * cos(y)");
    }
}

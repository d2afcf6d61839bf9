//! The token renderer: the model type, and the controller rendered from its lowered
//! [`Program`].
//!
//! The model's own functions (drift, input matrix, derivative) are emitted from the arena; a node
//! used more than once among the roots of one function becomes a single `let` (common
//! sub-expression elimination falls out of hash-consing). The controller's `step` is the program's
//! statements, one after the other. Generated code names only the runtime's `__private_v0`
//! module (under `::labc` unless the model says `crate = path;`).

use crate::analysis::{Plan, ScalarFunc};
use crate::expr::{Arena, Func, Node, NodeId, VarId};
use crate::lower::{use_counts, Local, Program, Role, StmtKind};
use crate::model::{ExtrapolationOrder, Model};
use crate::standalone::Float;
use proc_macro2::{Ident, Literal, Span, TokenStream};
use quote::{format_ident, quote};
use std::collections::HashMap;

mod controller;
mod integral;
mod model;
mod step;
use controller::emit_controller;
use integral::integral_parts;
pub(crate) use model::emit_model;
use step::{integral_field, second_reference, step_body};

/// Emits expressions of one arena into `let` statements and inline expressions.
pub(crate) struct ExprEmitter<'a> {
    arena: &'a Arena,
    names: HashMap<VarId, TokenStream>,
    uses: HashMap<NodeId, usize>,
    bound: HashMap<NodeId, Ident>,
    lets: Vec<TokenStream>,
    /// The height of the tree [`Self::expr`] last returned inline.
    last_height: usize,
    /// The number type of the `let`s and constants.
    float: Float,
}

impl<'a> ExprEmitter<'a> {
    /// An emitter whose variables are written as `names[var]`. `roots` are every expression the
    /// function will emit, used to find shared sub-expressions.
    pub(crate) fn new(
        arena: &'a Arena,
        names: HashMap<VarId, TokenStream>,
        roots: &[NodeId],
        float: Float,
    ) -> Self {
        ExprEmitter {
            arena,
            float,
            names,
            uses: use_counts(arena, roots),
            bound: HashMap::new(),
            lets: Vec::new(),
            last_height: 0,
        }
    }

    /// The `let` statements emitted since the last call.
    pub(crate) fn take_lets(&mut self) -> Vec<TokenStream> {
        std::mem::take(&mut self.lets)
    }

    fn is_leaf(&self, id: NodeId) -> bool {
        matches!(self.arena.node(id), Node::Const(_) | Node::Var(_))
    }

    /// The expression for `id`; shared sub-expressions are bound to `let`s (see [`Self::take_lets`]).
    /// A sub-expression whose inline tree would reach [`crate::lower::SPLIT_HEIGHT`] is bound
    /// to a `let` too, so that the emitted code stays shallow whatever the length of a row.
    pub(crate) fn expr(&mut self, id: NodeId) -> TokenStream {
        if let Some(name) = self.bound.get(&id) {
            self.last_height = 1;
            return quote!(#name);
        }
        let (tokens, height) = self.expr_inline(id);
        let shared = self.uses.get(&id).copied().unwrap_or(0) > 1;
        if !self.is_leaf(id) && (shared || height >= crate::lower::SPLIT_HEIGHT) {
            let name = format_ident!("t{}", self.bound.len());
            let fl = float_ident(self.float);
            self.lets.push(quote!(let #name: #fl = #tokens;));
            self.bound.insert(id, name.clone());
            self.last_height = 1;
            return quote!(#name);
        }
        self.last_height = height;
        tokens
    }

    /// The tokens of `id` and the height of their tree.
    fn expr_inline(&mut self, id: NodeId) -> (TokenStream, usize) {
        let arena = self.arena;
        let names = self.names.clone();
        let mut tallest = 0;
        let tokens = node_tokens(
            arena,
            id,
            self.float,
            &mut |c| {
                let t = self.expr(c);
                tallest = tallest.max(self.last_height);
                t
            },
            &mut |v| match names.get(&v) {
                Some(t) => t.clone(),
                None => panic!(
                    "variable `{}` has no binding in generated code",
                    arena.var_name(v)
                ),
            },
        );
        (tokens, tallest + 1)
    }
}

/// The tokens of one node; its children are rendered by `child`, its variables by `var`.
fn node_tokens(
    arena: &Arena,
    id: NodeId,
    float: Float,
    child: &mut dyn FnMut(NodeId) -> TokenStream,
    var: &mut dyn FnMut(VarId) -> TokenStream,
) -> TokenStream {
    match arena.node(id) {
        Node::Const(bits) => {
            let v = f64::from_bits(bits);
            let lit = float_literal(v.abs(), float);
            if v < 0.0 {
                quote!((-#lit))
            } else {
                quote!(#lit)
            }
        }
        Node::Var(v) => var(v),
        // `a + (−b)` is written `a − b`: the same IEEE operation, to the bit.
        Node::Add(a, b) => match arena.node(b) {
            Node::Neg(nb) => {
                let (a, b) = (child(a), child(nb));
                quote!((#a - #b))
            }
            _ => {
                let (a, b) = (child(a), child(b));
                quote!((#a + #b))
            }
        },
        Node::Mul(a, b) => {
            let (a, b) = (child(a), child(b));
            quote!((#a * #b))
        }
        Node::Div(a, b) => {
            let (a, b) = (child(a), child(b));
            quote!((#a / #b))
        }
        Node::Neg(a) => {
            let a = child(a);
            quote!((-#a))
        }
        Node::Powi(a, n) => {
            let a = child(a);
            quote!(#a.powi(#n))
        }
        Node::Atan2(y, x) => {
            let (y, x) = (child(y), child(x));
            quote!(#y.atan2(#x))
        }
        Node::Call(f, a) => {
            let a = child(a);
            let m = Ident::new(method(f), Span::call_site());
            quote!(#a.#m())
        }
    }
}

fn method(f: Func) -> &'static str {
    match f {
        Func::Ln => "ln",
        other => other.name(),
    }
}

fn lit_str(s: &str) -> Literal {
    Literal::string(s)
}

/// String literals of a list of names.
fn name_lits<'a>(names: impl IntoIterator<Item = &'a Ident>) -> Vec<Literal> {
    names.into_iter().map(|n| lit_str(&n.to_string())).collect()
}

/// How a program is rendered to tokens.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct RenderOptions {
    /// Put each statement group's provenance before it as a `__labc_note!("…");` marker, which
    /// the source renderer turns into a `//` comment (the macro leaves this off).
    pub(crate) notes: bool,
    /// Standalone source (`labc emit`): the runtime is the file's own `labc_rt` module, and the
    /// labc traits (`Model`, `Controller`) are not implemented; the controller gets inherent
    /// `design_matrix` and, with declared limits, `step_within_limits`.
    pub(crate) standalone: bool,
    /// The number type of every computation, constant and field (`f64`, or `f32` for an
    /// emitted single-precision controller).
    pub(crate) float: Float,
}

/// The number type's name, `f64` or `f32`.
fn float_ident(float: Float) -> Ident {
    Ident::new(float.name(), Span::call_site())
}

/// A constant as a literal of the number type: `f32` rounds, and a nonzero value below its
/// smallest normal becomes that (as the runtime's `Real::lit` does).
fn float_literal(v: f64, float: Float) -> Literal {
    match float {
        Float::F64 => Literal::f64_suffixed(v),
        Float::F32 if v != 0.0 && v.abs() < f64::from(f32::MIN_POSITIVE) => {
            Literal::f32_suffixed(f32::MIN_POSITIVE.copysign(v as f32))
        }
        Float::F32 => Literal::f32_suffixed(v as f32),
    }
}

/// The path generated code names the runtime by.
fn runtime(model: &Model, opts: RenderOptions) -> TokenStream {
    if opts.standalone {
        quote!(labc_rt)
    } else {
        model.runtime()
    }
}

/// The identifier of a local: built from its role and index only, never from a user's name, so
/// generated locals cannot collide with each other or with any name in the model. Every prefix
/// is followed by digits alone (`rn0` cannot be read as `r` followed by anything), and the
/// identifiers carry mixed-site hygiene in the macro's expansion.
pub fn local_ident(p: &Program, l: Local) -> Ident {
    let name = match p.role(l) {
        Role::State(i) => format!("x{i}"),
        Role::RefNow(i) => format!("r{i}"),
        Role::RefNext(i) => format!("rn{i}"),
        Role::RefAccel(i) => format!("ra{i}"),
        Role::Period => "dt".to_string(),
        Role::Param(i) => format!("m{i}"),
        Role::Gain(i) => format!("k{i}"),
        Role::Target(i) => format!("b{i}"),
        Role::SacrificedNow(i) => format!("ez{i}"),
        Role::SacrificedNext(i) => format!("ezn{i}"),
        Role::Input(j) => format!("u{j}"),
        Role::Polar { angle, which } => format!("p{which}q{angle}"),
        Role::Lateral(i) => format!("lat{i}"),
        Role::Shifted(i) => format!("sh{i}"),
        Role::HalfTurn(i) => format!("phi{i}"),
        Role::Det(i) => format!("det{i}"),
        Role::Pivot(i) => format!("piv{i}"),
        Role::HeldArg(i) => format!("hy{i}"),
        Role::ScalarArg(i) => format!("y{i}"),
        Role::PresentInput(j) => format!("un{j}"),
        Role::SacrificedPrev(i) => format!("ezp{i}"),
        Role::SacrificedRate(i) => format!("ezr{i}"),
        Role::IntegralGain(i, 1) => format!("ki{i}"),
        Role::IntegralGain(i, j) => format!("ki{j}_{i}"),
        Role::Integral(i, 1) => format!("int{i}"),
        Role::Integral(i, j) => format!("int{j}_{i}"),
        Role::Temp(n) => format!("t{n}"),
        Role::Ahead(i, k) => format!("rh{i}_{k}"),
        Role::Predicted(i, k) => format!("xp{i}_{k}"),
        Role::Recalled(i, k) => format!("ezm{i}_{k}"),
        Role::Guess(j, k, p) => format!("gs{j}_{k}_{p}"),
        Role::NewtonStep(c, p) => format!("nst{c}_{p}"),
        Role::Tangent(n) => format!("tan{n}"),
        Role::Combination(k) => format!("w{k}"),
        Role::PresentCombination(k) => format!("wn{k}"),
    };
    // A predictive design solves a block at several samples: each instance's locals carry its
    // number (no other name contains `_s`).
    let name = match p.locals[l.0 as usize].stage {
        0 => name,
        s => format!("{name}_s{s}"),
    };
    Ident::new(&name, Span::mixed_site())
}

/// An expression of the program, its variables written as the locals' identifiers.
fn program_expr(p: &Program, id: NodeId, float: Float) -> TokenStream {
    node_tokens(
        &p.arena,
        id,
        float,
        &mut |c| program_expr(p, c, float),
        &mut |v| {
            let id = local_ident(p, p.local_of(v));
            quote!(#id)
        },
    )
}

/// `A` by rows (each `[a, b, …]`) and `b`, as expressions of the program.
fn system_tokens(
    p: &Program,
    matrix: &[Vec<NodeId>],
    rhs: &[NodeId],
    float: Float,
) -> (Vec<TokenStream>, Vec<TokenStream>) {
    let a = matrix
        .iter()
        .map(|row| {
            let row: Vec<TokenStream> = row.iter().map(|&e| program_expr(p, e, float)).collect();
            quote!([#(#row),*])
        })
        .collect();
    let b = rhs.iter().map(|&e| program_expr(p, e, float)).collect();
    (a, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A constant becomes a literal of the number type; in `f32` a nonzero value below its
    /// smallest normal becomes that normal, so a guard against division by zero stays one.
    #[test]
    fn constants_are_literals_of_the_number_type() {
        assert_eq!(float_literal(0.5, Float::F64).to_string(), "0.5f64");
        assert_eq!(float_literal(0.5, Float::F32).to_string(), "0.5f32");
        assert_eq!(float_literal(0.0, Float::F32).to_string(), "0f32");
        let tiny = float_literal(1e-300, Float::F32).to_string();
        let v: f32 = tiny.trim_end_matches("f32").parse().unwrap();
        assert_eq!(v, f32::MIN_POSITIVE, "{tiny}");
        let tiny = float_literal(-1e-300, Float::F32).to_string();
        let v: f32 = tiny.trim_end_matches("f32").parse().unwrap();
        assert_eq!(v, -f32::MIN_POSITIVE, "{tiny}");
        let tiny = float_literal(1e-300, Float::F64).to_string();
        let v: f64 = tiny.trim_end_matches("f64").parse().unwrap();
        assert_eq!(v, 1e-300, "{tiny}");
    }
    use crate::expr::{Arena, Func};

    #[test]
    fn shared_subexpressions_become_one_let() {
        let mut a = Arena::new();
        let xv = a.new_var("x");
        let yv = a.new_var("y");
        let (x, y) = (a.var(xv), a.var(yv));
        let s = a.call(Func::Sin, x);
        let p = a.mul(s, y);
        let e1 = a.add(p, s);
        let e2 = a.div(s, y);
        let names = HashMap::from([(xv, quote!(x)), (yv, quote!(y))]);
        let mut em = ExprEmitter::new(&a, names, &[e1, e2], Float::F64);
        let t1 = em.expr(e1).to_string();
        let t2 = em.expr(e2).to_string();
        let lets: Vec<String> = em.take_lets().iter().map(|t| t.to_string()).collect();
        assert_eq!(lets.len(), 1, "{lets:?}");
        assert!(lets[0].contains("sin"));
        assert!(!t1.contains("sin") && !t2.contains("sin"), "{t1} / {t2}");
    }
}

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
use proc_macro2::{Ident, Literal, Span, TokenStream};
use quote::{format_ident, quote};
use std::collections::HashMap;

/// Emits expressions of one arena into `let` statements and inline expressions.
pub(crate) struct ExprEmitter<'a> {
    arena: &'a Arena,
    names: HashMap<VarId, TokenStream>,
    uses: HashMap<NodeId, usize>,
    bound: HashMap<NodeId, Ident>,
    lets: Vec<TokenStream>,
    /// The height of the tree [`Self::expr`] last returned inline.
    last_height: usize,
}

impl<'a> ExprEmitter<'a> {
    /// An emitter whose variables are written as `names[var]`. `roots` are every expression the
    /// function will emit, used to find shared sub-expressions.
    pub(crate) fn new(
        arena: &'a Arena,
        names: HashMap<VarId, TokenStream>,
        roots: &[NodeId],
    ) -> Self {
        ExprEmitter {
            arena,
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
            self.lets.push(quote!(let #name: f64 = #tokens;));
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
    child: &mut dyn FnMut(NodeId) -> TokenStream,
    var: &mut dyn FnMut(VarId) -> TokenStream,
) -> TokenStream {
    match arena.node(id) {
        Node::Const(bits) => {
            let v = f64::from_bits(bits);
            let lit = Literal::f64_suffixed(v.abs());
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

/// The complete expansion of a checked model, and its controller when a design was lowered.
pub(crate) fn emit_model(
    model: &Model,
    controller: Option<(&Plan, &Program)>,
    opts: RenderOptions,
) -> TokenStream {
    let rt = runtime(model, opts);
    let name = &model.name;
    let vis = &model.vis;
    let attrs = &model.attrs;
    let nx = model.states.len();
    let nu = model.inputs.len();
    let state_strs = name_lits(&model.states);
    let input_strs = name_lits(&model.inputs);
    let input_limits: Vec<TokenStream> = model
        .input_limits
        .iter()
        .map(|&l| {
            if l.is_finite() {
                let lit = proc_macro2::Literal::f64_suffixed(l);
                quote!(#lit)
            } else {
                quote!(f64::INFINITY)
            }
        })
        .collect();
    let param_strs = name_lits(&model.params);
    let params = &model.params;
    let np = params.len();
    let param_docs: Vec<String> = model
        .params
        .iter()
        .map(|p| format!("Parameter `{p}`."))
        .collect();

    let mut names = HashMap::new();
    for (i, &v) in model.state_vars.iter().enumerate() {
        names.insert(v, quote!(x[#i]));
    }
    for (j, &v) in model.input_vars.iter().enumerate() {
        names.insert(v, quote!(u[#j]));
    }
    for (p, &v) in model.params.iter().zip(&model.param_vars) {
        names.insert(v, quote!(self.#p));
    }
    let arena = &model.arena;
    let body = |roots: &[NodeId], names: &HashMap<VarId, TokenStream>| {
        let mut e = ExprEmitter::new(arena, names.clone(), roots);
        let exprs: Vec<TokenStream> = roots.iter().map(|&r| e.expr(r)).collect();
        (e.take_lets(), exprs)
    };
    let (f_lets, f_exprs) = body(&model.f, &names);
    let g_flat: Vec<NodeId> = model.g.iter().flatten().copied().collect();
    let (g_lets, g_exprs) = body(&g_flat, &names);
    let g_rows: Vec<TokenStream> = g_exprs
        .chunks(nu.max(1))
        .map(|row| quote!([#(#row),*]))
        .collect();
    let (d_lets, d_exprs) = body(&model.rhs, &names);

    let doc_equations: Vec<String> = model
        .states
        .iter()
        .zip(&model.rhs)
        .map(|(s, &r)| format!("- `der({s}) = {}`", arena.display(r)))
        .collect();
    let model_doc = format!("Plant model generated by `labc_model!` (states: {nx}, inputs: {nu}).");

    let controller = controller.map(|(plan, p)| emit_controller(model, plan, p, opts));

    // The labc trait, through which the harness drives any model (not in standalone source).
    let model_trait = if opts.standalone {
        TokenStream::new()
    } else {
        quote! {
            impl #rt::Model for #name {
                fn state_names(&self) -> &'static [&'static str] {
                    &Self::STATE_NAMES
                }
                fn input_names(&self) -> &'static [&'static str] {
                    &Self::INPUT_NAMES
                }
                fn drift(&self, x: &[f64], f: &mut [f64]) {
                    let x = #rt::as_array::<#nx>(x, "state");
                    f.copy_from_slice(&#name::drift(self, x));
                }
                fn input_matrix(&self, x: &[f64], g: &mut [f64]) {
                    let x = #rt::as_array::<#nx>(x, "state");
                    assert_eq!(g.len(), #nx * #nu, "input-matrix slice has the wrong length");
                    for (row, out) in #name::input_matrix(self, x).iter().zip(g.chunks_mut(#nu)) {
                        out.copy_from_slice(row);
                    }
                }
                fn derivative(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
                    let x = #rt::as_array::<#nx>(x, "state");
                    let u = #rt::as_array::<#nu>(u, "input");
                    dx.copy_from_slice(&#name::derivative(self, x, u));
                }
            }
        }
    };

    quote! {
        #(#attrs)*
        #[doc = ""]
        #[doc = #model_doc]
        #(#[doc = #doc_equations])*
        #[derive(Clone, Copy, Debug, Default, PartialEq)]
        #[allow(non_snake_case)]
        #vis struct #name {
            #( #[doc = #param_docs] pub #params: f64, )*
        }

        #[allow(unused_variables, unused_parens, clippy::all)]
        impl #name {
            /// Number of states.
            pub const NX: usize = #nx;
            /// Number of inputs.
            pub const NU: usize = #nu;
            /// State names, in state-vector order.
            pub const STATE_NAMES: [&'static str; #nx] = [#(#state_strs),*];
            /// Input names, in input-vector order.
            pub const INPUT_NAMES: [&'static str; #nu] = [#(#input_strs),*];
            /// The actuator limits `|u_j| ≤ INPUT_LIMITS[j]` declared in `limits { … }`
            /// (`f64::INFINITY` where none is).
            pub const INPUT_LIMITS: [f64; #nu] = [#(#input_limits),*];
            /// Parameter names (the struct's fields).
            pub const PARAM_NAMES: &'static [&'static str] = &[#(#param_strs),*];

            /// The parameters' values, in [`Self::PARAM_NAMES`] order.
            pub const fn param_values(&self) -> [f64; #np] {
                [#(self.#params),*]
            }

            /// Drift `f(x)` of `ẋ = f(x) + g(x) u`.
            pub fn drift(&self, x: &[f64; #nx]) -> [f64; #nx] {
                #(#f_lets)*
                [#(#f_exprs),*]
            }

            /// Input matrix `g(x)` of `ẋ = f(x) + g(x) u`, `g[state][input]`.
            pub fn input_matrix(&self, x: &[f64; #nx]) -> [[f64; #nu]; #nx] {
                #(#g_lets)*
                [#(#g_rows),*]
            }

            /// `ẋ = f(x) + g(x) u`.
            pub fn derivative(&self, x: &[f64; #nx], u: &[f64; #nu]) -> [f64; #nx] {
                #(#d_lets)*
                [#(#d_exprs),*]
            }
        }

        #model_trait

        #controller
    }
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
fn program_expr(p: &Program, id: NodeId) -> TokenStream {
    node_tokens(&p.arena, id, &mut |c| program_expr(p, c), &mut |v| {
        let id = local_ident(p, p.local_of(v));
        quote!(#id)
    })
}

/// `A` by rows (each `[a, b, …]`) and `b`, as expressions of the program.
fn system_tokens(
    p: &Program,
    matrix: &[Vec<NodeId>],
    rhs: &[NodeId],
) -> (Vec<TokenStream>, Vec<TokenStream>) {
    let a = matrix
        .iter()
        .map(|row| {
            let row: Vec<TokenStream> = row.iter().map(|&e| program_expr(p, e)).collect();
            quote!([#(#row),*])
        })
        .collect();
    let b = rhs.iter().map(|&e| program_expr(p, e)).collect();
    (a, b)
}

/// The body of `step`: one group of tokens per statement of the program.
fn step_body(model: &Model, p: &Program, opts: RenderOptions) -> Vec<TokenStream> {
    let rt = runtime(model, opts);
    let design = model.design.as_ref().expect("a program implies a design");
    let nt = design.tracked.len();
    let mut out = Vec::new();
    if p.saturates() {
        // Set by a range-limited inverse that took its least-squares best.
        out.push(quote!(let mut clamped = false;));
    }
    let mut last_note = String::new();
    for s in &p.stmts {
        if opts.notes {
            let text = crate::explain::provenance_text(&s.provenance);
            if text != last_note {
                let lit = lit_str(&text);
                out.push(quote!(__labc_note!(#lit);));
                last_note = text;
            }
        }
        let l = |l: &Local| local_ident(p, *l);
        out.push(match &s.kind {
            StmtKind::ReadState(ls) => {
                let ls: Vec<Ident> = ls.iter().map(l).collect();
                quote! {
                    for (i, v) in state.iter().enumerate() {
                        if !v.is_finite() {
                            return #rt::Result::Err(#rt::StepError::NonFinite { what: "state", name: Self::STATE_NAMES[i], value: *v });
                        }
                    }
                    let [#(#ls),*] = *state;
                }
            }
            StmtKind::ReadReferences {
                now,
                next,
                rates,
                accel,
            } => {
                let second = second_reference(*rates);
                let what = if *rates { "reference rate" } else { "reference (next)" };
                let now: Vec<Ident> = now.iter().map(l).collect();
                let next: Vec<Ident> = next.iter().map(l).collect();
                let accel = (!accel.is_empty()).then(|| {
                    let a: Vec<Ident> = accel.iter().map(l).collect();
                    quote! {
                        for i in 0..#nt {
                            if !reference_accel[i].is_finite() {
                                return #rt::Result::Err(#rt::StepError::NonFinite { what: "reference acceleration", name: Self::TRACKED_NAMES[i], value: reference_accel[i] });
                            }
                        }
                        let [#(#a),*] = *reference_accel;
                    }
                });
                quote! {
                    #accel
                    for i in 0..#nt {
                        if !reference_now[i].is_finite() {
                            return #rt::Result::Err(#rt::StepError::NonFinite { what: "reference", name: Self::TRACKED_NAMES[i], value: reference_now[i] });
                        }
                        if !#second[i].is_finite() {
                            return #rt::Result::Err(#rt::StepError::NonFinite { what: #what, name: Self::TRACKED_NAMES[i], value: #second[i] });
                        }
                    }
                    let [#(#now),*] = *reference_now;
                    let [#(#next),*] = *#second;
                }
            }
            StmtKind::ReadAhead(samples) => {
                let na = samples.len();
                let rows: Vec<TokenStream> = samples
                    .iter()
                    .enumerate()
                    .map(|(k, row)| {
                        let ls: Vec<Ident> = row.iter().map(l).collect();
                        quote!(let [#(#ls),*] = reference_ahead[#k];)
                    })
                    .collect();
                quote! {
                    for k in 0..#na {
                        for i in 0..#nt {
                            if !reference_ahead[k][i].is_finite() {
                                return #rt::Result::Err(#rt::StepError::NonFinite { what: "reference (ahead)", name: Self::TRACKED_NAMES[i], value: reference_ahead[k][i] });
                            }
                        }
                    }
                    #(#rows)*
                }
            }
            StmtKind::Recall {
                local,
                measured,
                entry,
                angle,
            } => {
                let (z, m) = (l(local), l(measured));
                let v = if *angle {
                    quote!(#rt::unwrap_near(self.fifo[#entry], #m))
                } else {
                    quote!(self.fifo[#entry])
                };
                quote!(let #z: f64 = if self.fifo_valid { #v } else { #m };)
            }
            StmtKind::Period(t) => {
                let t = l(t);
                quote!(let #t: f64 = self.period;)
            }
            StmtKind::Param { local, param } => {
                let m = l(local);
                let f = &model.params[*param];
                quote!(let #m: f64 = self.model.#f;)
            }
            StmtKind::PresentInputs { locals, measured } => {
                let lets: Vec<TokenStream> = locals
                    .iter()
                    .enumerate()
                    .map(|(j, u)| {
                        let u = l(u);
                        quote! {
                            let #u: f64 = match measured_inputs[#j] {
                                #rt::Option::Some(v) if #measured => {
                                    if !v.is_finite() {
                                        return #rt::Result::Err(#rt::StepError::NonFinite { what: "measured input", name: Self::INPUT_NAMES[#j], value: v });
                                    }
                                    v
                                }
                                _ => self.prev_command[#j],
                            };
                        }
                    })
                    .collect();
                quote!(#(#lets)*)
            }
            StmtKind::ReferenceRate { local, now, slot } => {
                let (r, z) = (l(local), l(now));
                let angle = p.memory[*slot].angle;
                quote!(let #r: f64 = #rt::backward_rate(#z, self.history[#slot].last(), self.period, #angle);)
            }
            StmtKind::PreviousReference {
                local,
                measured,
                slot,
                angle,
            } => {
                let (z, m) = (l(local), l(measured));
                let v = if *angle {
                    quote!(#rt::unwrap_near(v, #m))
                } else {
                    quote!(v)
                };
                quote! {
                    let #z: f64 = match self.history[#slot].last() {
                        #rt::Option::Some(v) => #v,
                        #rt::Option::None => #m,
                    };
                }
            }
            StmtKind::Bound { local, slot } => {
                let z = l(local);
                quote! {
                    let #z: f64 = if #z < self.reference_lower[#slot] {
                        self.reference_lower[#slot]
                    } else if #z > self.reference_upper[#slot] {
                        self.reference_upper[#slot]
                    } else {
                        #z
                    };
                }
            }
            StmtKind::BoundBlock {
                unknowns,
                slots,
                matrix,
                rhs,
            } => {
                let (nr, nc) = (rhs.len(), unknowns.len());
                let us: Vec<Ident> = unknowns.iter().map(l).collect();
                let side = |field: &str, inf: TokenStream| -> Vec<TokenStream> {
                    let field = Ident::new(field, Span::call_site());
                    slots
                        .iter()
                        .map(|s| match s {
                            Some(s) => quote!(self.#field[#s]),
                            None => inf.clone(),
                        })
                        .collect()
                };
                let lower = side("reference_lower", quote!(f64::NEG_INFINITY));
                let upper = side("reference_upper", quote!(f64::INFINITY));
                let (a, b) = system_tokens(p, matrix, rhs);
                quote! {
                    let [#(#us),*]: [f64; #nc] = {
                        let z: [f64; #nc] = [#(#us),*];
                        let lower: [f64; #nc] = [#(#lower),*];
                        let upper: [f64; #nc] = [#(#upper),*];
                        if z.iter().zip(&lower).zip(&upper).all(|((v, lo), hi)| v >= lo && v <= hi) {
                            z
                        } else {
                            #rt::bounded_block::<_, #nr, #nc>(&[#(#a),*], &[#(#b),*], z, &lower, &upper)
                        }
                    };
                }
            }
            StmtKind::IntegralGain { local, pos, order } => {
                let k = l(local);
                let field = integral_field(*order);
                quote!(let #k: f64 = self.integral.#field[#pos];)
            }
            StmtKind::Integrate {
                local,
                error,
                slot,
                lower,
            } => {
                let u = l(local);
                let e = program_expr(p, *error);
                match lower {
                    None => quote! {
                        let #u: f64 = #rt::integrate(
                            self.integrator[#slot],
                            #e,
                            self.period,
                            self.integral.window,
                            self.integral.limit,
                        );
                    },
                    Some(lower) => quote! {
                        let #u: f64 = #rt::integrate_higher(
                            self.integrator[#slot],
                            self.integrator[#lower],
                            #e,
                            self.period,
                            self.integral.window,
                            self.integral.limit,
                        );
                    },
                }
            }
            StmtKind::Gain { local, state } => {
                let k = l(local);
                let f = &model.states[*state];
                quote!(let #k: f64 = self.gains.#f;)
            }
            StmtKind::Let { local, expr } => {
                let v = l(local);
                let e = program_expr(p, *expr);
                quote!(let #v: f64 = #e;)
            }
            StmtKind::Divide {
                local,
                num,
                den,
                fallback,
                row,
            } => {
                let (v, d) = (l(local), l(den));
                let n = program_expr(p, *num);
                if p.no_solution == crate::model::NoSolution::Best {
                    let f = match fallback {
                        Some(f) => {
                            let f = l(f);
                            quote!(#f)
                        }
                        None => quote!(0.0),
                    };
                    quote! {
                        let #v: f64 = if #d.abs() > #rt::PIVOT_EPS {
                            (#n) / #d
                        } else {
                            clamped = true;
                            #f
                        };
                    }
                } else {
                    let row = lit_str(&format!("der({})", model.states[*row]));
                    quote! {
                        if !(#d.abs() > #rt::PIVOT_EPS) {
                            return #rt::Result::Err(#rt::StepError::Singular { row: #row });
                        }
                        let #v: f64 = (#n) / #d;
                    }
                }
            }
            StmtKind::PolarAngle {
                local,
                p1,
                p2,
                measured,
                slot,
            } => {
                let (q, p1, p2, m) = (l(local), l(p1), l(p2), l(measured));
                quote!(let #q: f64 = #rt::polar_angle(#p1, #p2, #m, self.history[#slot].last());)
            }
            StmtKind::ChordAngle {
                local,
                p1,
                p2,
                measured,
                slot,
            } => {
                let (q, p1, p2, m) = (l(local), l(p1), l(p2), l(measured));
                quote!(let #q: f64 = #rt::chord_angle(#p1, #p2, #m, self.history[#slot].last());)
            }
            StmtKind::ChordSpeed {
                local,
                p1,
                p2,
                measured,
                half_turn,
                row,
            } => {
                let (v, p1, p2, m, h) = (l(local), l(p1), l(p2), l(measured), l(half_turn));
                let row = lit_str(&format!("der({})", model.states[*row]));
                quote! {
                    let #v: f64 = match #rt::chord_speed(#p1, #p2, #m, #h) {
                        #rt::Option::Some(v) => v,
                        #rt::Option::None => return #rt::Result::Err(#rt::StepError::OutOfRange { row: #row }),
                    };
                }
            }
            StmtKind::RotationOffset {
                angle,
                magnitude,
                p1,
                p2,
                lateral,
                measured,
                slot,
            } => {
                let (q, m, p1, p2, w, x) =
                    (l(angle), l(magnitude), l(p1), l(p2), l(lateral), l(measured));
                quote!(let (#q, #m): (f64, f64) = #rt::rotation_offset(#p1, #p2, #w, #x, self.history[#slot].last());)
            }
            StmtKind::Invert {
                local,
                func,
                arg,
                measured,
                row,
            } => {
                let (v, a) = (l(local), l(arg));
                let h = inverse_tokens(&rt, *func);
                let m = match measured {
                    Some(m) => {
                        let m = l(m);
                        quote!(#rt::Option::Some(#m))
                    }
                    None => quote!(#rt::Option::None),
                };
                let row = lit_str(&format!("der({})", model.states[*row]));
                quote! {
                    let #v: f64 = match #rt::invert_saturating(#h, #a, #m) {
                        #rt::Option::Some((v, moved)) => {
                            clamped |= moved;
                            v
                        }
                        #rt::Option::None => return #rt::Result::Err(#rt::StepError::OutOfRange { row: #row }),
                    };
                }
            }
            StmtKind::Newton {
                unknowns,
                residuals,
                jacobian,
                start,
                offset,
                row,
            } => {
                let n = unknowns.len();
                let us: Vec<Ident> = unknowns.iter().map(l).collect();
                let idx: Vec<usize> = (0..n).collect();
                let warm: Vec<usize> = (0..n).map(|k| offset + k).collect();
                // Sacrificed unknowns start at their measured values (the branch nearest them),
                // inputs at the previous solution (0 at the first step).
                let first: Vec<TokenStream> = start
                    .iter()
                    .zip(&warm)
                    .map(|(s, w)| match s {
                        Some(m) => {
                            let m = l(m);
                            quote!(#m)
                        }
                        None => quote!(if self.warm_valid { self.warm[#w] } else { 0.0 }),
                    })
                    .collect();
                let r: Vec<TokenStream> = residuals.iter().map(|&e| program_expr(p, e)).collect();
                let j: Vec<TokenStream> = jacobian
                    .iter()
                    .map(|row| {
                        let row: Vec<TokenStream> = row.iter().map(|&e| program_expr(p, e)).collect();
                        quote!([#(#row),*])
                    })
                    .collect();
                let row = lit_str(&format!("der({})", model.states[*row]));
                let solve = if p.no_solution == crate::model::NoSolution::Best {
                    // Where there is no exact solution, the least-squares best it reached,
                    // flagged.
                    quote! {
                        match #rt::levenberg_marquardt_best::<_, #n>(
                            start,
                            |z: &[f64; #n]| {
                                #( let #us: f64 = z[#idx]; )*
                                ([#(#r),*], [#(#j),*])
                            },
                            #rt::SolveOptions::DEFAULT,
                        ) {
                            #rt::Result::Ok(s) => {
                                clamped |= !s.converged;
                                s.z
                            }
                            #rt::Result::Err(_) => return #rt::Result::Err(#rt::StepError::NoConvergence { row: #row }),
                        }
                    }
                } else {
                    quote! {
                        match #rt::levenberg_marquardt::<_, #n>(
                            start,
                            |z: &[f64; #n]| {
                                #( let #us: f64 = z[#idx]; )*
                                ([#(#r),*], [#(#j),*])
                            },
                            #rt::SolveOptions::DEFAULT,
                        ) {
                            #rt::Result::Ok(z) => z,
                            #rt::Result::Err(_) => return #rt::Result::Err(#rt::StepError::NoConvergence { row: #row }),
                        }
                    }
                };
                quote! {
                    let start: [f64; #n] = [#(#first),*];
                    let solved: [f64; #n] = #solve;
                    #( let #us: f64 = solved[#idx]; )*
                }
            }
            StmtKind::LeastSquares {
                unknowns,
                matrix,
                rhs,
                row,
            } => {
                let (nr, nc) = (rhs.len(), unknowns.len());
                let us: Vec<Ident> = unknowns.iter().map(l).collect();
                let idx: Vec<usize> = (0..nc).collect();
                let (a, b) = system_tokens(p, matrix, rhs);
                let row = lit_str(&format!("der({})", model.states[*row]));
                quote! {
                    let solved: [f64; #nc] = match #rt::least_squares::<_, #nr, #nc>([#(#a),*], [#(#b),*]) {
                        #rt::Option::Some(z) => z,
                        #rt::Option::None => return #rt::Result::Err(#rt::StepError::Singular { row: #row }),
                    };
                    #( let #us: f64 = solved[#idx]; )*
                }
            }
            StmtKind::SingularBlock {
                det,
                unknowns,
                matrix,
                rhs,
                row,
            } => {
                let (nr, nc) = (rhs.len(), unknowns.len());
                let us: Vec<Ident> = unknowns.iter().map(l).collect();
                let d = l(det);
                let (a, b) = system_tokens(p, matrix, rhs);
                let row = lit_str(&format!("der({})", model.states[*row]));
                let singular = quote!(#rt::StepError::Singular { row: #row });
                if p.no_solution == crate::model::NoSolution::Best {
                    quote! {
                        let [#(#us),*]: [f64; #nc] = if #d.abs() > #rt::PIVOT_EPS {
                            [#(#us),*]
                        } else {
                            clamped = true;
                            match #rt::least_squares::<_, #nr, #nc>([#(#a),*], [#(#b),*]) {
                                #rt::Option::Some(z) => z,
                                #rt::Option::None => return #rt::Result::Err(#singular),
                            }
                        };
                    }
                } else {
                    quote! {
                        if !(#d.abs() > #rt::PIVOT_EPS) {
                            return #rt::Result::Err(#singular);
                        }
                    }
                }
            }
            StmtKind::Extrapolate { local, now, slot } => {
                let (n, z) = (l(local), l(now));
                let angle = p.memory[*slot].angle;
                quote!(let #n: f64 = self.history[#slot].extrapolate(#z, self.extrapolation, #angle);)
            }
            StmtKind::Command(us) => {
                let us: Vec<Ident> = us.iter().map(l).collect();
                quote! {
                    let command: [f64; Self::NU] = [#(#us),*];
                    for (j, v) in command.iter().enumerate() {
                        if !v.is_finite() {
                            return #rt::Result::Err(#rt::StepError::NonFiniteCommand { input: Self::INPUT_NAMES[j] });
                        }
                    }
                }
            }
            StmtKind::Remember => {
                let now: Vec<Ident> = p.memory.iter().map(|m| l(&m.now)).collect();
                let next: Vec<Ident> = p.memory.iter().map(|m| l(&m.next)).collect();
                let slots = 0..p.memory.len();
                let (wi, wv): (Vec<usize>, Vec<Ident>) =
                    p.warm_slots().iter().map(|(i, u)| (*i, l(u))).unzip();
                let valid = (!wi.is_empty()).then(|| quote!(self.warm_valid = true;));
                let ints: Vec<Ident> = p.integrators.iter().map(l).collect();
                let integrators = (!ints.is_empty()).then(|| {
                    quote! {
                        self.integrator = [#(#ints),*];
                        self.last_state = *state;
                        self.last_command = command;
                        self.applied_pending = true;
                    }
                });
                let command = p.remembers_command().then(|| quote!(self.prev_command = command;));
                let fifo = (!p.fifo.is_empty()).then(|| {
                    let src: Vec<Ident> = p.fifo.iter().map(|e| l(&e.source)).collect();
                    quote! {
                        self.fifo = [#(#src),*];
                        self.fifo_valid = true;
                    }
                });
                let clamped = if p.saturates() {
                    quote!(self.clamped = clamped;)
                } else {
                    quote!(self.clamped = false;)
                };
                quote! {
                    #fifo
                    #clamped
                    #( self.history[#slots].push(#now); )*
                    self.last_now = [#(#now),*];
                    self.last_next = [#(#next),*];
                    #( self.warm[#wi] = #wv; )*
                    #valid
                    #integrators
                    #command
                }
            }
        });
    }
    out
}

/// The integral-action pieces of a controller (empty without integral action): the gains type,
/// the fields, their initial values, the reset and the setter that validates the poles.
fn integral_parts(
    model: &Model,
    p: &Program,
    ctrl: &Ident,
    opts: RenderOptions,
) -> (
    TokenStream,
    TokenStream,
    TokenStream,
    TokenStream,
    TokenStream,
) {
    if p.integrators.is_empty() {
        return Default::default();
    }
    let rt = runtime(model, opts);
    let design = model.design.as_ref().expect("a program implies a design");
    let nt = design.tracked.len();
    let vis = &model.vis;
    let ty = format_ident!("{}IntegralGains", model.name);
    let tracked_fields: Vec<&Ident> = design.tracked.iter().map(|&i| &model.states[i]).collect();
    let idx = 0..nt;
    let q = p.integral_order;
    let ni = nt * q;
    let doc = if q == 1 {
        format!(
            "Integral action of [`{ctrl}`], paper eq. (37): `K_I` per tracked state (in \
             `TRACKED_NAMES` order) and the anti-windup: the integral is frozen while the tracked \
             error exceeds `window` and clamped to `±limit`."
        )
    } else {
        format!(
            "Integral action of order {q} of [`{ctrl}`] (paper eq. (37) and its repeated sums \
             `U^(j)_n+1 = U^(j)_n + T U^(j−1)_n`): the gains `K_1 … K_{q}` per tracked state (in \
             `TRACKED_NAMES` order) and the anti-windup: every integral is frozen while the \
             tracked error exceeds `window` and clamped to `±limit`."
        )
    };
    let orders: Vec<Ident> = (1..=q).map(integral_field).collect();
    let higher: Vec<&Ident> = orders[1..].iter().collect();
    let order_docs: Vec<String> = (1..=q)
        .map(|j| format!("`K_{j}` (order {j}) per tracked state."))
        .collect();
    let items = quote! {
        #[doc = #doc]
        #[derive(Clone, Copy, Debug, PartialEq)]
        #vis struct #ty {
            #( #[doc = #order_docs] pub #orders: [f64; #nt], )*
            /// The integrals only accumulate while `|e| ≤ window`.
            pub window: f64,
            /// `|U| ≤ limit`.
            pub limit: f64,
            /// Back-calculation gain `β ∈ [0, 1]` (0: off): when the controller is told the
            /// command the actuators really applied, the first-order integral moves by `β` times
            /// the tracked displacement the difference cost, over `K_I`.
            pub back_calculation: f64,
        }

        impl #ty {
            /// The same first-order `K_I` for every tracked state (higher orders 0), integrating
            /// while `|e| ≤ window`, no clamp, full back-calculation (`β = 1`).
            pub const fn uniform(ki: f64, window: f64) -> Self {
                Self { ki: [ki; #nt], #( #higher: [0.0; #nt], )* window, limit: f64::INFINITY, back_calculation: 1.0 }
            }
        }
    };
    let nx = model.states.len();
    let nu = model.inputs.len();
    let fields = quote! {
        integral: #ty,
        integrator: [f64; #ni],
        last_state: [f64; #nx],
        last_command: [f64; #nu],
        applied_pending: bool,
    };
    let init = quote! {
        integral: #ty { #( #orders: [0.0; #nt], )* window: f64::INFINITY, limit: f64::INFINITY, back_calculation: 0.0 },
        integrator: [0.0; #ni],
        last_state: [0.0; #nx],
        last_command: [0.0; #nu],
        applied_pending: false,
    };
    let reset = quote! {
        self.integrator = [0.0; #ni];
        self.applied_pending = false;
    };
    let tracked_idx: Vec<usize> = design.tracked.clone();
    let first_slots: Vec<usize> = (0..nt).map(|pos| pos * q).collect();
    let pos_idx = 0..nt;
    let checks = if q == 1 {
        quote! {
            #( #rt::check_integral(Self::TRACKED_NAMES[#idx], self.gains.#tracked_fields, integral.ki[#idx], self.period)?; )*
        }
    } else {
        let per_state = tracked_fields.iter().enumerate().map(|(i, f)| {
            quote! {
                #rt::check_integral_orders(Self::TRACKED_NAMES[#i], self.gains.#f, &[#(integral.#orders[#i]),*], self.period)?;
            }
        });
        quote!(#(#per_state)*)
    };
    let (poles, layout) = if q == 1 {
        (
            "a `K_I` puts an error pole of `z² − (1 + k − K_I T) z + k` outside the unit circle",
            "one per tracked state",
        )
    } else {
        (
            "the gains of a tracked state put a root of `z (z − 1)^q − k (z − 1)^q + z Σ_j K_j T^j (z − 1)^(q − j)` outside the unit circle",
            "per tracked state its orders 1 … q",
        )
    };
    let set_doc = format!(
        "Sets the integral action (off until set: every gain 0) and clears the integrators.\n\n\
         # Errors\n`DesignError` when {poles}, or `window` or `limit` is not positive."
    );
    let get_doc = format!("The integrators `U_n`, {layout}.");
    let setter = quote! {
        #[doc = #set_doc]
        pub fn set_integral(&mut self, integral: #ty) -> #rt::Result<(), #rt::DesignError> {
            #checks
            #rt::check_anti_windup("window", integral.window)?;
            #rt::check_anti_windup("limit", integral.limit)?;
            #rt::check_back_calculation(integral.back_calculation)?;
            self.integral = integral;
            self.integrator = [0.0; #ni];
            self.applied_pending = false;
            #rt::Result::Ok(())
        }

        /// Back-calculation anti-windup, from the command the actuators really applied at the
        /// last successful step (see `applied`).
        fn back_calculate(&mut self, applied: &[f64; #nu]) {
            if !::core::mem::take(&mut self.applied_pending) || self.integral.back_calculation == 0.0 {
                return;
            }
            if !applied.iter().all(|v| v.is_finite()) {
                return;
            }
            let g = self.model.input_matrix(&self.last_state);
            let mut du = [0.0; #nu];
            for j in 0..#nu {
                du[j] = applied[j] - self.last_command[j];
            }
            #(
                {
                    let mut dz = 0.0;
                    for j in 0..#nu {
                        dz += g[#tracked_idx][j] * du[j];
                    }
                    let dz = self.period * dz;
                    let ki = self.integral.ki[#pos_idx];
                    if ki != 0.0 && dz.is_finite() {
                        self.integrator[#first_slots] = #rt::back_calculate(
                            self.integrator[#first_slots],
                            self.integral.back_calculation * dz / ki,
                        );
                    }
                }
            )*
        }

        #[doc = #get_doc]
        pub fn integrator(&self) -> [f64; #ni] {
            self.integrator
        }

        /// The integral action in use (every gain 0 until [`Self::set_integral`]).
        pub fn integral_gains(&self) -> #ty {
            self.integral
        }
    };
    (fields, items, init, reset, setter)
}

/// The field of the integral gains of order `j`: `ki`, `ki2`, `ki3`.
fn integral_field(j: usize) -> Ident {
    if j == 1 {
        Ident::new("ki", Span::call_site())
    } else {
        format_ident!("ki{}", j)
    }
}

/// The name of `step`'s third argument: the next references, or their rates in continuous time.
fn second_reference(rates: bool) -> Ident {
    Ident::new(
        if rates {
            "reference_rate"
        } else {
            "reference_next"
        },
        Span::call_site(),
    )
}

/// The runtime's name of an inverted function.
fn inverse_tokens(rt: &TokenStream, f: ScalarFunc) -> TokenStream {
    match f {
        ScalarFunc::Tan => quote!(#rt::Inverse::Tan),
        ScalarFunc::Atan => quote!(#rt::Inverse::Atan),
        ScalarFunc::Sin => quote!(#rt::Inverse::Sin),
        ScalarFunc::Asin => quote!(#rt::Inverse::Asin),
        ScalarFunc::Exp => quote!(#rt::Inverse::Exp),
        ScalarFunc::Ln => quote!(#rt::Inverse::Ln),
        ScalarFunc::Sinh => quote!(#rt::Inverse::Sinh),
        ScalarFunc::Tanh => quote!(#rt::Inverse::Tanh),
        ScalarFunc::OddPower(n) => quote!(#rt::Inverse::OddPower(#n)),
    }
}

/// Emits the gains struct and the controller type rendered from the program.
fn emit_controller(model: &Model, plan: &Plan, p: &Program, opts: RenderOptions) -> TokenStream {
    let rt = runtime(model, opts);
    let design = model.design.as_ref().expect("a program implies a design");
    let name = &model.name;
    let vis = &model.vis;
    let ctrl = format_ident!("{}Controller", name);
    let gains_ty = format_ident!("{}Gains", name);
    let nx = model.states.len();
    let nu = model.inputs.len();
    let nt = design.tracked.len();
    let nd = p.memory.len();
    let nw = p.warm;
    let nf = p.fifo.len();
    let na = p.ahead();
    let preview = p.preview();

    let gain_fields: Vec<&Ident> = p.gain_states.iter().map(|&i| &model.states[i]).collect();
    let gain_strs = name_lits(gain_fields.iter().copied());
    let ng = gain_fields.len();
    let gain_idx = 0..ng;
    let gain_docs: Vec<String> = p
        .gain_states
        .iter()
        .map(|&i| {
            let role = if design.tracked.contains(&i) {
                "tracked"
            } else {
                "sacrificed"
            };
            format!("Gain `k` of {role} state `{}`, in [0, 1).", model.states[i])
        })
        .collect();
    let tracked_strs = name_lits(design.tracked.iter().map(|&i| &model.states[i]));
    let decided_strs = name_lits(p.memory.iter().map(|m| &model.states[m.state]));
    let param_strs = name_lits(&model.params);
    let params = &model.params;
    let body = step_body(model, p, opts);
    let second = second_reference(p.continuous());
    let second_input = if p.continuous() {
        quote!(input.reference.rate)
    } else {
        quote!(input.reference.next)
    };
    let (accel_param, accel_arg, accel_input) = if p.reads_accelerations() {
        (
            quote!(reference_accel: &[f64; #nt],),
            quote!(reference_accel,),
            quote! {
                let reference_accel = #rt::as_array::<#nt>(input.reference.accel, "reference acceleration");
            },
        )
    } else if na > 0 {
        (
            quote!(reference_ahead: &[[f64; #nt]; #na],),
            quote!(reference_ahead,),
            quote! {
                let reference_ahead: [[f64; #nt]; #na] = #rt::reference_ahead::<#nt, #na>(&input.reference, self.period);
                let reference_ahead = &reference_ahead;
            },
        )
    } else {
        Default::default()
    };
    let step_doc = if na > 0 {
        format!("One control step of the predictive (lead-shifted) design: the command `u_n` from the measured state `x_n` and the tracked references `z_ref,n`, `z_ref,n+1` and `reference_ahead` = `z_ref,n+2 … z_ref,n+{preview}` (the preview the design reads, [`Self::PREVIEW`] samples ahead). Allocation-free.")
    } else if p.reads_accelerations() {
        "One control step: the command `u_n` from the measured state `x_n`, the tracked references `z_ref,n`, their rates and their accelerations (the decided references' rates come from these by the chain rule). Allocation-free.".to_string()
    } else {
        "One control step: the command `u_n` from the measured state `x_n` and the tracked references `z_ref,n`, `z_ref,n+1` (their rates in continuous time). Allocation-free.".to_string()
    };
    let check_gain = if p.continuous() {
        quote!(#rt::check_continuous_gain)
    } else {
        quote!(#rt::check_gain)
    };
    let (integral_fields, integral_items, integral_init, integral_reset, integral_setter) =
        integral_parts(model, p, &ctrl, opts);
    let at_references = p.design_matrix_slots();
    let decided_idx: Vec<usize> = at_references.iter().map(|m| m.state).collect();
    let decided_slot = 0..at_references.len();
    // `x̃`: the state with the decided sacrificed states at their last references, where the
    // design matrix `g(x̃)` is taken (paper (26) for the unicycle; `x` for a predictive design).
    let decided_into_x = quote!(#( x[#decided_idx] = self.last_now[#decided_slot]; )*);
    let x_binding = if at_references.is_empty() {
        quote!(let x = *#rt::as_array::<#nx>(state, "state");)
    } else {
        quote!(let mut x = *#rt::as_array::<#nx>(state, "state");)
    };
    // `applied`: the command the actuators really applied, for back-calculation and, where the
    // rule uses the previous command as u_n, as that command.
    let remembers = p.remembers_command();
    let has_integral = !p.integrators.is_empty();
    let (trait_applied, inherent_applied) = if remembers || has_integral {
        let prev = remembers.then(|| {
            quote! {
                if applied.iter().all(|v| v.is_finite()) {
                    self.prev_command = *applied;
                }
            }
        });
        let back = has_integral.then(|| quote!(self.back_calculate(applied);));
        let mut doc = String::from(
            "Tells the controller the command the actuators really applied at its last \
             successful step (after their limits; the harness calls it through \
             `labc::Controller::applied`).",
        );
        if remembers {
            doc.push_str(
                " The trapezoidal rule then takes it as the present input `u_n` of the next \
                 step where the plant does not measure the input (instead of the command it \
                 computed).",
            );
        }
        if has_integral {
            doc.push_str(
                " Back-calculation anti-windup: the tracked displacement the difference cost on \
                 the design model, `Δz = T g_z(x_n) (u_applied − u_n)`, unwinds each first-order \
                 integral by `β Δz / K_I`, toward zero and never past it (the integral gives back \
                 its own share of the push the actuators could not deliver; it does not absorb \
                 the proportional part's). Tracked rows the inputs do not reach directly \
                 (cascades) are left alone; ignored before a step, twice for one step, or for a \
                 non-finite value.",
            );
        }
        (
            Some(quote! {
                fn applied(&mut self, applied: &[f64]) {
                    #ctrl::applied(self, #rt::as_array::<#nu>(applied, "applied command"))
                }
            }),
            Some(quote! {
                #[doc = #doc]
                pub fn applied(&mut self, applied: &[f64; #nu]) {
                    #prev
                    #back
                }
            }),
        )
    } else {
        (None, None)
    };

    let default_extrapolation = match p.extrapolation {
        ExtrapolationOrder::Zero => quote!(#rt::Extrapolation::Zero),
        ExtrapolationOrder::First => quote!(#rt::Extrapolation::First),
        ExtrapolationOrder::Second => quote!(#rt::Extrapolation::Second),
        ExtrapolationOrder::Quadratic => quote!(#rt::Extrapolation::Quadratic),
    };
    let internal_doc = if p.internal.is_empty() {
        String::new()
    } else {
        let n: Vec<String> = p
            .internal
            .iter()
            .map(|&i| format!("`{}`", model.states[i]))
            .collect();
        format!(
            "Internal dynamics (measured values used): {}.",
            n.join(", ")
        )
    };
    let explain = crate::explain::explain(model, plan, p);
    let explain_lines: Vec<&str> = explain.lines().collect();
    let ctrl_doc = if p.continuous() {
        format!("Continuous-time LABC tracking controller for [`{name}`] (paper eq. (9)), evaluated at each sample, derived by `labc_model!`.")
    } else {
        format!(
            "Discrete-time ({}) LABC tracking controller for [`{name}`], derived by `labc_model!`.",
            p.discretization()
        )
    };
    let gains_doc = if p.continuous() {
        format!("Gains of [`{ctrl}`]: one per tracked and decided sacrificed state, each a rate `k > 0` in 1/s (paper eq. (9)).")
    } else {
        format!("Gains of [`{ctrl}`]: one per tracked and decided sacrificed state, each in [0, 1) (paper eq. (21)).")
    };

    let has_limits = model.input_limits.iter().any(|l| l.is_finite());
    let x_binding_array = if at_references.is_empty() {
        quote!(let x = *state;)
    } else {
        quote!(let mut x = *state;)
    };
    let within = has_limits.then(|| {
        quote! {
            /// [`Self::step`] with the command kept within the model's declared actuator
            /// limits (`|u_j| ≤ INPUT_LIMITS[j]`): where the step's command `u*` is outside
            /// them, the exact solution of `min ‖A (u − u*)‖²` over the limits, `A` the
            /// design matrix of the step (the least-squares problem the design solved, with
            /// the limits), by the exact bounded active-set search (`bounded_block`), with no
            /// allocation. For orthogonal columns of `A` this is the clipped command.
            ///
            /// # Errors
            /// As [`Self::step`].
            pub fn step_within_limits(
                &mut self,
                state: &[f64; #nx],
                reference_now: &[f64; #nt],
                #second: &[f64; #nt],
                #accel_param
            ) -> #rt::Result<[f64; #nu], #rt::StepError> {
                let u = self.step(state, reference_now, #second, #accel_arg)?;
                let upper = #name::INPUT_LIMITS;
                if u.iter().zip(&upper).all(|(v, hi)| v.abs() <= *hi) {
                    return #rt::Result::Ok(u);
                }
                let lower = upper.map(|l| -l);
                #x_binding_array
                #decided_into_x
                let a = self.model.input_matrix(&x);
                let b = a.map(|row| row.iter().zip(&u).map(|(g, v)| g * v).sum::<f64>());
                #rt::Result::Ok(#rt::bounded_block::<_, #nx, #nu>(&a, &b, u, &lower, &upper))
            }
        }
    });
    let limits_methods = if !opts.standalone {
        quote! {
            #within

                /// This controller with its command kept within the model's declared actuator limits
                /// (`limits { … }`, the model's `INPUT_LIMITS`) by the constrained least-squares step:
                /// `labc::core::constrain::Constrained` with the exact small-box solver. Add rate
                /// limits or linear rows with `Constrained::new` directly.
                ///
                /// # Errors
                /// `ConstraintError` when the limits are inconsistent (they are checked at compile
                /// time, so only for inputs beyond the exact solver's reach).
                pub fn constrained(self, fallback: #rt::Fallback) -> #rt::Result<#rt::Constrained<Self>, #rt::ConstraintError> {
                    #rt::Constrained::new(self, #rt::InputConstraints::symmetric(&#name::INPUT_LIMITS), fallback)
                }
        }
    } else {
        let doc = if p.lead.is_some() {
            "The design matrix `A = g(x)` of the step's problem `A u = b` at `state`: the input matrix at the measured state, where the predictive design solves its command."
        } else {
            "The design matrix `A = g(x̃)` of the step's problem `A u = b` at `state`: the input matrix with the decided sacrificed states at their last references (for the unicycle, paper eq. (26))."
        };
        quote! {
            #[doc = #doc]
            pub fn design_matrix(&self, state: &[f64; #nx]) -> [[f64; #nu]; #nx] {
                #x_binding_array
                #decided_into_x
                self.model.input_matrix(&x)
            }

            #within
        }
    };
    let controller_trait = if opts.standalone {
        TokenStream::new()
    } else {
        quote! {
            impl #rt::Controller for #ctrl {
                fn state_names(&self) -> &'static [&'static str] {
                    &#name::STATE_NAMES
                }
                fn input_names(&self) -> &'static [&'static str] {
                    &#name::INPUT_NAMES
                }
                fn tracked_names(&self) -> &'static [&'static str] {
                    &Self::TRACKED_NAMES
                }
                fn period(&self) -> f64 {
                    self.period
                }
                fn reset(&mut self) {
                    #ctrl::reset(self)
                }
                #trait_applied
                fn decided_names(&self) -> &'static [&'static str] {
                    &Self::SACRIFICED_NAMES
                }
                fn preview(&self) -> usize {
                    Self::PREVIEW
                }
                fn clamped(&self) -> bool {
                    #ctrl::clamped(self)
                }
                fn set_reference_bounds(&mut self, lower: &[f64], upper: &[f64]) -> #rt::Result<(), #rt::DesignError> {
                    #ctrl::set_reference_bounds(
                        self,
                        *#rt::as_array::<#nd>(lower, "lower bounds"),
                        *#rt::as_array::<#nd>(upper, "upper bounds"),
                    )
                }
                fn design_matrix(&self, state: &[f64], a: &mut [f64]) -> bool {
                    #x_binding
                    #decided_into_x
                    ::core::assert_eq!(a.len(), #nx * #nu, "design-matrix slice has the wrong length");
                    for (row, out) in #name::input_matrix(&self.model, &x).iter().zip(a.chunks_mut(#nu)) {
                        out.copy_from_slice(row);
                    }
                    true
                }
                fn step(&mut self, input: &#rt::StepInput<'_>, command: &mut [f64]) -> #rt::Result<(), #rt::StepError> {
                    let state = #rt::as_array::<#nx>(input.state, "state");
                    let now = #rt::as_array::<#nt>(input.reference.now, "reference");
                    let next = #rt::as_array::<#nt>(#second_input, "reference (next or rate)");
                    #accel_input
                    let measured: [#rt::Option<f64>; #nu] = ::core::array::from_fn(|j| input.measured_inputs.get(j).copied().flatten());
                    let u = #ctrl::step_measured(self, state, now, next, #accel_arg &measured)?;
                    command.copy_from_slice(&u);
                    #rt::Result::Ok(())
                }
            }
        }
    };

    quote! {
        #[doc = #gains_doc]
        #[derive(Clone, Copy, Debug, PartialEq)]
        #[allow(non_snake_case)]
        #vis struct #gains_ty {
            #( #[doc = #gain_docs] pub #gain_fields: f64, )*
        }

        impl #gains_ty {
            /// The gains' names (their states), in field order.
            pub const NAMES: [&'static str; #ng] = [#(#gain_strs),*];

            /// The same gain `k` for every state.
            pub const fn uniform(k: f64) -> Self {
                Self { #(#gain_fields: k),* }
            }

            /// The gains in [`Self::NAMES`] order.
            pub const fn from_array(k: [f64; #ng]) -> Self {
                Self { #(#gain_fields: k[#gain_idx]),* }
            }

            /// The gains in [`Self::NAMES`] order.
            pub const fn to_array(&self) -> [f64; #ng] {
                [#(self.#gain_fields),*]
            }
        }

        #[doc = #ctrl_doc]
        #[doc = ""]
        #[doc = #internal_doc]
        #[doc = ""]
        #[doc = "Derivation:"]
        #[doc = "```text"]
        #(#[doc = #explain_lines])*
        #[doc = "```"]
        #[derive(Clone, Debug)]
        #vis struct #ctrl {
            model: #name,
            gains: #gains_ty,
            period: f64,
            extrapolation: #rt::Extrapolation,
            history: [#rt::History<f64>; #nd],
            last_now: [f64; #nd],
            last_next: [f64; #nd],
            warm: [f64; #nw],
            warm_valid: bool,
            fifo: [f64; #nf],
            fifo_valid: bool,
            prev_command: [f64; #nu],
            clamped: bool,
            reference_lower: [f64; #nd],
            reference_upper: [f64; #nd],
            #integral_fields
        }

        #integral_items

        #[allow(unused_variables, unused_parens, non_snake_case, clippy::all)]
        impl #ctrl {
            /// Number of states of the design model.
            pub const NX: usize = #nx;
            /// Number of inputs (the command's length).
            pub const NU: usize = #nu;
            /// State names, in state-vector order.
            pub const STATE_NAMES: [&'static str; #nx] = #name::STATE_NAMES;
            /// Input names, in command order.
            pub const INPUT_NAMES: [&'static str; #nu] = #name::INPUT_NAMES;
            /// Tracked state names, in the order of the references.
            pub const TRACKED_NAMES: [&'static str; #nt] = [#(#tracked_strs),*];
            /// Sacrificed states whose references the controller decides, in decision order.
            pub const SACRIFICED_NAMES: [&'static str; #nd] = [#(#decided_strs),*];
            /// The extrapolation order declared in the model.
            pub const DEFAULT_EXTRAPOLATION: #rt::Extrapolation = #default_extrapolation;
            /// How many samples ahead of `z_ref,n` the step reads the tracked references: 1
            /// (`z_ref,n+1`) for the per-step design, `λ₁ + 1` for a predictive one.
            pub const PREVIEW: usize = #preview;

            /// Builds the controller.
            ///
            /// # Errors
            /// `DesignError` when a gain is outside `[0, 1)` (or NaN), a model parameter is not
            /// finite, or the period is not finite and positive.
            pub fn new(
                model: #name,
                gains: #gains_ty,
                period: f64,
                extrapolation: #rt::Extrapolation,
            ) -> #rt::Result<Self, #rt::DesignError> {
                #( #check_gain(#gain_strs, gains.#gain_fields)?; )*
                #( #rt::check_parameter(#param_strs, model.#params)?; )*
                #rt::check_period(period)?;
                #rt::Result::Ok(Self {
                    model,
                    gains,
                    period,
                    extrapolation,
                    history: [#rt::History::new(); #nd],
                    last_now: [0.0; #nd],
                    last_next: [0.0; #nd],
                    warm: [0.0; #nw],
                    warm_valid: false,
                    fifo: [0.0; #nf],
                    fifo_valid: false,
                    prev_command: [0.0; #nu],
                    clamped: false,
                    reference_lower: [f64::NEG_INFINITY; #nd],
                    reference_upper: [f64::INFINITY; #nd],
                    #integral_init
                })
            }

            /// The design model.
            pub fn model(&self) -> &#name {
                &self.model
            }

            /// The gains.
            pub fn gains(&self) -> &#gains_ty {
                &self.gains
            }

            /// The sampling period `T`.
            pub fn period(&self) -> f64 {
                self.period
            }

            /// `z̄_ez,n` of the last successful step, in [`Self::SACRIFICED_NAMES`] order.
            pub fn sacrificed_reference(&self) -> [f64; #nd] {
                self.last_now
            }

            /// The extrapolated `z̄_ez,n+1` of the last successful step (paper eq. (30)).
            pub fn sacrificed_reference_next(&self) -> [f64; #nd] {
                self.last_next
            }

            #limits_methods

            /// Bounds on the decided sacrificed references, in [`Self::SACRIFICED_NAMES`] order
            /// (`±∞` for none; all unbounded until set): each decided reference is kept within
            /// its bounds before any later level uses it (the dynamic robot's `V_ez` within the
            /// speed the robot can reach). A reference that is the only unknown of its block
            /// (or a polar pair's magnitude) is clamped, which is the bounded optimum there; a
            /// block of several unknowns linear in them takes the exact bounded least-squares
            /// solution of the whole block (`labc::core::constrain::bounded_block`), a numeric
            /// block that of its problem linearised at the unbounded solution.
            ///
            /// # Errors
            /// `DesignError::InvalidReferenceBounds` for NaN or `lower > upper`.
            pub fn set_reference_bounds(&mut self, lower: [f64; #nd], upper: [f64; #nd]) -> #rt::Result<(), #rt::DesignError> {
                for i in 0..#nd {
                    if lower[i].is_nan() || upper[i].is_nan() || lower[i] > upper[i] {
                        return #rt::Result::Err(#rt::DesignError::InvalidReferenceBounds {
                            state: Self::SACRIFICED_NAMES[i],
                            lower: #rt::Real::to_f64(lower[i]),
                            upper: #rt::Real::to_f64(upper[i]),
                        });
                    }
                }
                self.reference_lower = lower;
                self.reference_upper = upper;
                #rt::Result::Ok(())
            }

            /// Forgets the sacrificed-reference history (and the numeric blocks' last solutions).
            pub fn reset(&mut self) {
                for h in &mut self.history {
                    h.clear();
                }
                self.warm_valid = false;
                self.fifo_valid = false;
                self.prev_command = [0.0; #nu];
                self.clamped = false;
                #integral_reset
            }

            /// Whether the last successful step took a closed form's least-squares best: a
            /// range-limited inverse (`asin`, `atanh`, `ln`, …) whose argument was outside its
            /// function's range was moved to the nearest value inside it.
            pub fn clamped(&self) -> bool {
                self.clamped
            }

            #integral_setter

            #inherent_applied

            #[doc = #step_doc]
            ///
            /// # Errors
            /// `StepError` when an input is not finite or a pivot vanishes; the
            /// controller's memory is then unchanged.
            pub fn step(
                &mut self,
                state: &[f64; #nx],
                reference_now: &[f64; #nt],
                #second: &[f64; #nt],
                #accel_param
            ) -> #rt::Result<[f64; #nu], #rt::StepError> {
                self.step_measured(state, reference_now, #second, #accel_arg &[#rt::Option::None; #nu])
            }

            /// [`Self::step`] with the inputs the plant measures (the dynamic robot's actual
            /// velocities), `None` where it does not: a rule that needs the present inputs
            /// (trapezoidal) uses them instead of the previous command.
            ///
            /// # Errors
            /// As [`Self::step`], and for a non-finite measured input.
            pub fn step_measured(
                &mut self,
                state: &[f64; #nx],
                reference_now: &[f64; #nt],
                #second: &[f64; #nt],
                #accel_param
                measured_inputs: &[#rt::Option<f64>; #nu],
            ) -> #rt::Result<[f64; #nu], #rt::StepError> {
                #(#body)*
                #rt::Result::Ok(command)
            }
        }

        #controller_trait
    }
}

#[cfg(test)]
mod tests {
    use super::*;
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
        let mut em = ExprEmitter::new(&a, names, &[e1, e2]);
        let t1 = em.expr(e1).to_string();
        let t2 = em.expr(e2).to_string();
        let lets: Vec<String> = em.take_lets().iter().map(|t| t.to_string()).collect();
        assert_eq!(lets.len(), 1, "{lets:?}");
        assert!(lets[0].contains("sin"));
        assert!(!t1.contains("sin") && !t2.contains("sin"), "{t1} / {t2}");
    }
}

//! Emission of Rust tokens: the model type, and the controller derived from a [`Plan`].
//!
//! Expressions are emitted from the arena; a node used more than once among the roots of one
//! function becomes a single `let` (common sub-expression elimination falls out of hash-consing).
//! Generated code names only `::labc::__private_v0`.

use crate::analysis::{Plan, Solution, Unknown};
use crate::expr::{Arena, Func, Node, NodeId, VarId};
use crate::model::{ExtrapolationOrder, Model};
use proc_macro2::{Ident, Literal, Span, TokenStream};
use quote::{format_ident, quote};
use std::collections::HashMap;

/// The runtime path generated code refers to.
fn rt() -> TokenStream {
    quote!(::labc::__private_v0)
}

/// Emits expressions of one arena into `let` statements and inline expressions.
pub struct ExprEmitter<'a> {
    arena: &'a Arena,
    names: HashMap<VarId, TokenStream>,
    uses: HashMap<NodeId, usize>,
    bound: HashMap<NodeId, Ident>,
    lets: Vec<TokenStream>,
}

impl<'a> ExprEmitter<'a> {
    /// An emitter whose variables are written as `names[var]`. `roots` are every expression the
    /// function will emit, used to find shared sub-expressions.
    pub fn new(arena: &'a Arena, names: HashMap<VarId, TokenStream>, roots: &[NodeId]) -> Self {
        let mut uses: HashMap<NodeId, usize> = HashMap::new();
        let mut visited = std::collections::HashSet::new();
        let mut stack: Vec<NodeId> = roots.to_vec();
        for &r in roots {
            *uses.entry(r).or_default() += 1;
        }
        while let Some(n) = stack.pop() {
            if !visited.insert(n) {
                continue;
            }
            for c in arena.children(n) {
                *uses.entry(c).or_default() += 1;
                stack.push(c);
            }
        }
        ExprEmitter {
            arena,
            names,
            uses,
            bound: HashMap::new(),
            lets: Vec::new(),
        }
    }

    /// Binds a variable's tokens (e.g. an input once it is solved).
    pub fn name_var(&mut self, v: VarId, tokens: TokenStream) {
        self.names.insert(v, tokens);
    }

    /// The `let` statements emitted since the last call.
    pub fn take_lets(&mut self) -> Vec<TokenStream> {
        std::mem::take(&mut self.lets)
    }

    fn is_leaf(&self, id: NodeId) -> bool {
        matches!(self.arena.node(id), Node::Const(_) | Node::Var(_))
    }

    /// The expression for `id`; shared sub-expressions are bound to `let`s (see [`Self::take_lets`]).
    pub fn expr(&mut self, id: NodeId) -> TokenStream {
        if let Some(name) = self.bound.get(&id) {
            return quote!(#name);
        }
        let tokens = self.expr_inline(id);
        if !self.is_leaf(id) && self.uses.get(&id).copied().unwrap_or(0) > 1 {
            let name = format_ident!("t{}", self.bound.len());
            self.lets.push(quote!(let #name: f64 = #tokens;));
            self.bound.insert(id, name.clone());
            return quote!(#name);
        }
        tokens
    }

    fn expr_inline(&mut self, id: NodeId) -> TokenStream {
        match self.arena.node(id) {
            Node::Const(bits) => {
                let v = f64::from_bits(bits);
                let lit = Literal::f64_suffixed(v.abs());
                if v < 0.0 {
                    quote!((-#lit))
                } else {
                    quote!(#lit)
                }
            }
            Node::Var(v) => match self.names.get(&v) {
                Some(t) => t.clone(),
                None => panic!(
                    "variable `{}` has no binding in generated code",
                    self.arena.var_name(v)
                ),
            },
            Node::Add(a, b) => {
                let (a, b) = (self.expr(a), self.expr(b));
                quote!((#a + #b))
            }
            Node::Mul(a, b) => {
                let (a, b) = (self.expr(a), self.expr(b));
                quote!((#a * #b))
            }
            Node::Div(a, b) => {
                let (a, b) = (self.expr(a), self.expr(b));
                quote!((#a / #b))
            }
            Node::Neg(a) => {
                let a = self.expr(a);
                quote!((-#a))
            }
            Node::Powi(a, n) => {
                let a = self.expr(a);
                quote!(#a.powi(#n))
            }
            Node::Atan2(y, x) => {
                let (y, x) = (self.expr(y), self.expr(x));
                quote!(#y.atan2(#x))
            }
            Node::Call(f, a) => {
                let a = self.expr(a);
                let m = Ident::new(method(f), Span::call_site());
                quote!(#a.#m())
            }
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

/// The complete expansion of a checked model (and its controller, when a design is given).
pub fn emit_model(model: &Model, plan: Option<(&Plan, &Arena)>) -> TokenStream {
    let rt = rt();
    let name = &model.name;
    let vis = &model.vis;
    let attrs = &model.attrs;
    let nx = model.states.len();
    let nu = model.inputs.len();
    let state_strs = name_lits(&model.states);
    let input_strs = name_lits(&model.inputs);
    let param_strs = name_lits(&model.params);
    let params = &model.params;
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

    let controller = plan.map(|(plan, parena)| emit_controller(model, plan, parena));

    quote! {
        #(#attrs)*
        #[doc = ""]
        #[doc = #model_doc]
        #(#[doc = #doc_equations])*
        #[derive(Clone, Copy, Debug, Default, PartialEq)]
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
            /// Parameter names (the struct's fields).
            pub const PARAM_NAMES: &'static [&'static str] = &[#(#param_strs),*];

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

        impl #rt::Model for #name {
            fn state_names(&self) -> &'static [&'static str] {
                &Self::STATE_NAMES
            }
            fn input_names(&self) -> &'static [&'static str] {
                &Self::INPUT_NAMES
            }
            fn drift(&self, x: &[f64], f: &mut [f64]) {
                let x: &[f64; #nx] = x.try_into().expect("state slice has the wrong length");
                f.copy_from_slice(&#name::drift(self, x));
            }
            fn input_matrix(&self, x: &[f64], g: &mut [f64]) {
                let x: &[f64; #nx] = x.try_into().expect("state slice has the wrong length");
                assert_eq!(g.len(), #nx * #nu, "input-matrix slice has the wrong length");
                for (row, out) in #name::input_matrix(self, x).iter().zip(g.chunks_mut(#nu)) {
                    out.copy_from_slice(row);
                }
            }
            fn derivative(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
                let x: &[f64; #nx] = x.try_into().expect("state slice has the wrong length");
                let u: &[f64; #nu] = u.try_into().expect("input slice has the wrong length");
                dx.copy_from_slice(&#name::derivative(self, x, u));
            }
        }

        #controller
    }
}

/// Emits the gains struct and the controller type for a derived Euler plan.
fn emit_controller(model: &Model, plan: &Plan, arena: &Arena) -> TokenStream {
    let rt = rt();
    let design = model.design.as_ref().expect("plan implies design");
    let name = &model.name;
    let vis = &model.vis;
    let ctrl = format_ident!("{}Controller", name);
    let gains_ty = format_ident!("{}Gains", name);
    let nx = model.states.len();
    let nu = model.inputs.len();
    let nt = design.tracked.len();
    let nd = plan.decided.len();

    // Gains: one per tracked state and per sacrificed state whose reference is decided (internal
    // dynamics have no reference to approach), in the design lists' order.
    let gain_states: Vec<usize> = design
        .tracked
        .iter()
        .chain(
            design
                .sacrificed
                .iter()
                .filter(|i| plan.decided.contains(i)),
        )
        .copied()
        .collect();
    let gain_fields: Vec<&Ident> = gain_states.iter().map(|&i| &model.states[i]).collect();
    let gain_strs = name_lits(gain_fields.iter().copied());
    let gain_docs: Vec<String> = gain_states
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
    let decided_strs = name_lits(plan.decided.iter().map(|&i| &model.states[i]));
    let param_strs = name_lits(&model.params);
    let params = &model.params;

    // Local names in `step`.
    let s_ident = |i: usize| format_ident!("s_{}", model.states[i]);
    let u_ident = |j: usize| format_ident!("u_{}", model.inputs[j]);
    let ez_ident = |i: usize| format_ident!("ez_{}", model.states[i]);
    let ez_next_ident = |i: usize| format_ident!("ez_next_{}", model.states[i]);
    let b_ident = |i: usize| format_ident!("b_{}", model.states[i]);
    let k_ident = |i: usize| format_ident!("k_{}", model.states[i]);
    let decided_pos = |i: usize| plan.decided.iter().position(|&d| d == i).expect("decided");

    // The solution formulas are built in a copy of the arena, with each row's right-hand side
    // `b_row` as a variable, so that simplification removes `− 0`, `/ 1` and constant guards.
    let mut arena = arena.clone();
    let mut names = HashMap::new();
    for (i, &v) in model.state_vars.iter().enumerate() {
        let id = s_ident(i);
        names.insert(v, quote!(#id));
    }
    for (p, &v) in model.params.iter().zip(&model.param_vars) {
        let id = format_ident!("p_{}", p);
        names.insert(v, quote!(#id));
    }
    for &(i, v) in &plan.reference_vars {
        let id = ez_ident(i);
        names.insert(v, quote!(#id));
    }
    let mut b_nodes: HashMap<usize, NodeId> = HashMap::new();
    for level in &plan.levels {
        for block in &level.blocks {
            for &r in &block.rows {
                let v = arena.new_var(format!("b_{}", model.states[r]));
                let id = b_ident(r);
                names.insert(v, quote!(#id));
                b_nodes.insert(r, arena.var(v));
            }
        }
    }
    /// What one block computes, as arena nodes, with what `step` needs to bind the results.
    enum Formula {
        /// `p1 = (b1 − d1)/c`, `p2 = (b2 − d2)/c`; the angle and magnitude follow at run time.
        Polar {
            p1: NodeId,
            p2: NodeId,
            magnitude: Unknown,
            angle: usize,
        },
        /// `s = (b − d)/a`.
        Linear { value: NodeId, unknown: Unknown },
    }
    // Per block: the pivot to guard (when it is not a constant) with its row, and the formula.
    let mut formulas: Vec<(Option<(NodeId, usize)>, Formula)> = Vec::new();
    let mut roots = Vec::new();
    for block in plan.levels.iter().flat_map(|l| &l.blocks) {
        let (pivot, row, formula) = match &block.solution {
            Solution::PolarPair {
                cos_row,
                sin_row,
                magnitude,
                angle,
                coef,
                cos_offset,
                sin_offset,
            } => {
                let n1 = arena.sub(b_nodes[cos_row], *cos_offset);
                let n2 = arena.sub(b_nodes[sin_row], *sin_offset);
                let p1 = arena.div(n1, *coef);
                let p2 = arena.div(n2, *coef);
                roots.extend([p1, p2]);
                let f = Formula::Polar {
                    p1,
                    p2,
                    magnitude: *magnitude,
                    angle: *angle,
                };
                (*coef, *cos_row, f)
            }
            Solution::Linear {
                row,
                unknown,
                coef,
                offset,
            } => {
                let n = arena.sub(b_nodes[row], *offset);
                let value = arena.div(n, *coef);
                roots.push(value);
                (
                    *coef,
                    *row,
                    Formula::Linear {
                        value,
                        unknown: *unknown,
                    },
                )
            }
        };
        let guard = arena.as_const(pivot).is_none().then_some((pivot, row));
        roots.extend(guard.map(|g| g.0));
        formulas.push((guard, formula));
    }
    let mut em = ExprEmitter::new(&arena, names, &roots);
    let guard_tokens = |em: &mut ExprEmitter<'_>, guard: Option<(NodeId, usize)>| -> TokenStream {
        let Some((g, row)) = guard else {
            return TokenStream::new();
        };
        let g = em.expr(g);
        let row_str = lit_str(&format!("der({})", model.states[row]));
        quote! {
            if !((#g).abs() > #rt::PIVOT_EPS) {
                return #rt::Result::Err(#rt::StepError::Singular { row: #row_str });
            }
        }
    };

    let mut body = Vec::new();
    let mut formulas = formulas.into_iter();
    // Which sacrificed states are angles (decided as the angle of a polar pair).
    let mut is_angle = vec![false; nx];
    for level in &plan.levels {
        // Right-hand sides b of this level's rows (Euler, paper eq. (21)).
        for block in &level.blocks {
            for &r in &block.rows {
                let b = b_ident(r);
                let s = s_ident(r);
                let k = k_ident(r);
                if let Some(pos) = design.tracked.iter().position(|&t| t == r) {
                    body.push(quote! {
                        let #b = (reference_next[#pos] - #k * (reference_now[#pos] - #s) - #s) / period;
                    });
                } else {
                    let ez = ez_ident(r);
                    let ezn = ez_next_ident(r);
                    body.push(quote! {
                        let #b = (#ezn - #k * (#ez - #s) - #s) / period;
                    });
                }
            }
        }
        for (guard, formula) in formulas.by_ref().take(level.blocks.len()) {
            let guard = guard_tokens(&mut em, guard);
            let pre = em.take_lets();
            match formula {
                Formula::Polar {
                    p1,
                    p2,
                    magnitude,
                    angle,
                } => {
                    is_angle[angle] = true;
                    let (p1, p2) = (em.expr(p1), em.expr(p2));
                    let lets = em.take_lets();
                    let q = ez_ident(angle);
                    let qs = s_ident(angle);
                    let hist = decided_pos(angle);
                    let (mag_ident, bind) = solved_ident(magnitude, &u_ident, &ez_ident);
                    if let Some(j) = bind {
                        em.name_var(model.input_vars[j], quote!(#mag_ident));
                    }
                    body.push(quote! {
                        #(#pre)*
                        #guard
                        #(#lets)*
                        let p1: f64 = #p1;
                        let p2: f64 = #p2;
                        let #q = #rt::polar_angle(p1, p2, #qs, self.history[#hist].last());
                        let #mag_ident = p1 * #q.cos() + p2 * #q.sin();
                    });
                }
                Formula::Linear { value, unknown } => {
                    let value = em.expr(value);
                    let lets = em.take_lets();
                    let (out, bind) = solved_ident(unknown, &u_ident, &ez_ident);
                    if let Some(j) = bind {
                        em.name_var(model.input_vars[j], quote!(#out));
                    }
                    body.push(quote! {
                        #(#pre)*
                        #guard
                        #(#lets)*
                        let #out: f64 = #value;
                    });
                }
            }
        }
        // Extrapolate the sacrificed references decided at this level, paper eq. (30).
        for block in &level.blocks {
            for u in &block.unknowns {
                if let Unknown::Sacrificed(i) = *u {
                    let (ez, ezn) = (ez_ident(i), ez_next_ident(i));
                    let hist = decided_pos(i);
                    let angle = is_angle[i];
                    body.push(quote! {
                        let #ezn = self.history[#hist].extrapolate(#ez, self.extrapolation, #angle);
                    });
                }
            }
        }
    }
    let decided_ez: Vec<Ident> = plan.decided.iter().map(|&i| ez_ident(i)).collect();
    let decided_ezn: Vec<Ident> = plan.decided.iter().map(|&i| ez_next_ident(i)).collect();
    let u_idents: Vec<Ident> = (0..nu).map(u_ident).collect();
    let s_idents: Vec<Ident> = (0..nx).map(s_ident).collect();
    let k_bind: Vec<TokenStream> = gain_states
        .iter()
        .map(|&i| {
            let k = k_ident(i);
            let f = &model.states[i];
            quote!(let #k = self.gains.#f;)
        })
        .collect();
    let p_bind: Vec<TokenStream> = model
        .params
        .iter()
        .map(|p| {
            let id = format_ident!("p_{}", p);
            quote!(let #id = self.model.#p;)
        })
        .collect();
    let default_extrapolation = match design.extrapolation {
        ExtrapolationOrder::Zero => quote!(#rt::Extrapolation::Zero),
        ExtrapolationOrder::First => quote!(#rt::Extrapolation::First),
        ExtrapolationOrder::Second => quote!(#rt::Extrapolation::Second),
    };
    let internal_doc = if plan.internal.is_empty() {
        String::new()
    } else {
        let n: Vec<String> = plan
            .internal
            .iter()
            .map(|&i| format!("`{}`", model.states[i]))
            .collect();
        format!(
            "Internal dynamics (measured values used): {}.",
            n.join(", ")
        )
    };
    let explain = crate::explain::explain(model, plan, &arena);
    let explain_lines: Vec<&str> = explain.lines().collect();
    let ctrl_doc = format!(
        "Discrete-time (Euler) LABC tracking controller for [`{name}`], derived by `labc_model!`."
    );
    let gains_doc = format!("Gains of [`{ctrl}`]: one per tracked and sacrificed state, each in [0, 1) (paper eq. (21)).");

    quote! {
        #[doc = #gains_doc]
        #[derive(Clone, Copy, Debug, PartialEq)]
        #vis struct #gains_ty {
            #( #[doc = #gain_docs] pub #gain_fields: f64, )*
        }

        impl #gains_ty {
            /// The same gain `k` for every state.
            pub const fn uniform(k: f64) -> Self {
                Self { #(#gain_fields: k),* }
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
            history: [#rt::History; #nd],
            last_now: [f64; #nd],
            last_next: [f64; #nd],
        }

        #[allow(unused_variables, unused_parens, non_snake_case, clippy::all)]
        impl #ctrl {
            /// Tracked state names, in the order of the references.
            pub const TRACKED_NAMES: [&'static str; #nt] = [#(#tracked_strs),*];
            /// Sacrificed states whose references the controller decides, in decision order.
            pub const SACRIFICED_NAMES: [&'static str; #nd] = [#(#decided_strs),*];
            /// The extrapolation order declared in the model.
            pub const DEFAULT_EXTRAPOLATION: #rt::Extrapolation = #default_extrapolation;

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
                #( #rt::check_gain(#gain_strs, gains.#gain_fields)?; )*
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

            /// Forgets the sacrificed-reference history.
            pub fn reset(&mut self) {
                for h in &mut self.history {
                    h.clear();
                }
            }

            /// One control step: the command `u_n` from the measured state `x_n` and the tracked
            /// references `z_ref,n`, `z_ref,n+1`. Allocation-free.
            ///
            /// # Errors
            /// `StepError` when an input is not finite or a pivot vanishes; the
            /// controller's memory is then unchanged.
            pub fn step(
                &mut self,
                state: &[f64; #nx],
                reference_now: &[f64; #nt],
                reference_next: &[f64; #nt],
            ) -> #rt::Result<[f64; #nu], #rt::StepError> {
                for (i, v) in state.iter().enumerate() {
                    if !v.is_finite() {
                        return #rt::Result::Err(#rt::StepError::NonFinite { what: "state", name: #name::STATE_NAMES[i], value: *v });
                    }
                }
                for i in 0..#nt {
                    if !reference_now[i].is_finite() {
                        return #rt::Result::Err(#rt::StepError::NonFinite { what: "reference", name: Self::TRACKED_NAMES[i], value: reference_now[i] });
                    }
                    if !reference_next[i].is_finite() {
                        return #rt::Result::Err(#rt::StepError::NonFinite { what: "reference (next)", name: Self::TRACKED_NAMES[i], value: reference_next[i] });
                    }
                }
                let period = self.period;
                let [#(#s_idents),*] = *state;
                #(#k_bind)*
                #(#p_bind)*
                #(#body)*
                let command = [#(#u_idents),*];
                for (j, v) in command.iter().enumerate() {
                    if !v.is_finite() {
                        return #rt::Result::Err(#rt::StepError::NonFiniteCommand { input: #name::INPUT_NAMES[j] });
                    }
                }
                let now = [#(#decided_ez),*];
                let next = [#(#decided_ezn),*];
                for i in 0..#nd {
                    self.history[i].push(now[i]);
                }
                self.last_now = now;
                self.last_next = next;
                #rt::Result::Ok(command)
            }
        }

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
            fn step(&mut self, input: &#rt::StepInput<'_>, command: &mut [f64]) -> #rt::Result<(), #rt::StepError> {
                let state: &[f64; #nx] = input.state.try_into().expect("state slice has the wrong length");
                let now: &[f64; #nt] = input.reference.now.try_into().expect("reference slice has the wrong length");
                let next: &[f64; #nt] = input.reference.next.try_into().expect("reference slice has the wrong length");
                let u = #ctrl::step(self, state, now, next)?;
                command.copy_from_slice(&u);
                #rt::Result::Ok(())
            }
        }
    }
}

/// The local a solved unknown is bound to, and the input index when it is an input.
fn solved_ident(
    u: Unknown,
    u_ident: &dyn Fn(usize) -> Ident,
    ez_ident: &dyn Fn(usize) -> Ident,
) -> (Ident, Option<usize>) {
    match u {
        Unknown::Input(j) => (u_ident(j), Some(j)),
        Unknown::Sacrificed(i) => (ez_ident(i), None),
    }
}

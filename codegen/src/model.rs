//! The checked model: names resolved, right-hand sides lowered into the arena and split into
//! `f(x) + g(x) u` (paper eq. (1)). Built once from the syntax tree; later stages only read it.

use crate::expr::{Arena, Func, NodeId, VarId};
use crate::parse::{Ast, BinOp, Errors, ModelSyntax, SpanRange};
use proc_macro2::Span;
use std::collections::HashMap;
use syn::{Attribute, Ident, Visibility};

/// How the continuous plant is discretised for the controller design.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Discretization {
    /// Forward Euler, paper eq. (19).
    Euler,
    /// The trapezoidal rule, paper eq. (31).
    Trapezoidal,
    /// Continuous time, paper eqs. (9)–(13): `ż_des = ż_ref + k (z_ref − z)`, `k > 0`.
    Continuous,
    /// The exact zero-order-hold map, paper eq. (38): rows driven by inputs and parameters alone,
    /// and the unicycle pair by the chord of an arc (41)–(44).
    Exact,
}

/// Default order of the sacrificed-reference extrapolation, paper eq. (30).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExtrapolationOrder {
    /// `z̄_ez,n+1 = z̄_ez,n`.
    Zero,
    /// `z̄_ez,n+1 = 2 z̄_ez,n − z̄_ez,n−1`.
    First,
    /// The second-order formula of (30).
    Second,
    /// The exact quadratic extrapolation `3 z_n − 3 z_{n−1} + z_{n−2}`.
    Quadratic,
}

/// What the controller is designed for: which states are tracked and which sacrificed.
#[derive(Clone, Debug)]
pub struct DesignSpec {
    /// Indices of tracked states, in the order the user listed them (the reference's order).
    pub tracked: Vec<usize>,
    /// Indices of sacrificed states (their references may be decided by the derivation).
    pub sacrificed: Vec<usize>,
    /// Indices of states declared `internal`: never decided, their measured values are used.
    pub internal: Vec<usize>,
    /// Indices of sacrificed states declared `decided`: the structure choice keeps them decided
    /// even where deciding them needs a pivot that vanishes at rest (each is also in
    /// `sacrificed`).
    pub decided: Vec<usize>,
    /// The discretisation rule.
    pub discretization: Discretization,
    /// The default extrapolation order.
    pub extrapolation: ExtrapolationOrder,
    /// Where the least-squares step of a polar pair evaluates `A`.
    pub least_squares: LeastSquaresAt,
    /// How blocks are solved.
    pub solve: SolveWith,
    /// What a numeric block does where it finds no exact solution.
    pub no_solution: NoSolution,
    /// The order of integral action on the tracked states (0 to 3), paper eq. (37).
    pub integral: u32,
    /// Where a rule that needs the present inputs `u_n` (trapezoidal) takes them from.
    pub present_input: PresentInput,
    /// How a continuous-time design gets its decided references' rates.
    pub reference_rates: ReferenceRates,
    /// Where `cascade = predictive` was asked for: the lead-shifted design of the cascade
    /// (`per_step`, the paper's design, is the default).
    pub predictive: Option<proc_macro2::Span>,
    /// `passes = N`: the passes of a predictive design with a circular prediction (default
    /// [`crate::lower::NEWTON_PASSES`], or [`crate::lower::FIXED_POINT_PASSES`] where no Newton
    /// step is taken).
    pub passes: Option<usize>,
}

/// The rates `dz̄_ez/dt` of the decided references in continuous time
/// (`reference_rates = backward | analytic;`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceRates {
    /// By backward difference of the decided values (paper Remark 1), 0 at the first step.
    Backward,
    /// By the chain rule through the step, from the references' rates and accelerations: every
    /// state's rate is the one its row is designed to have (its `b`), the references' third
    /// derivatives are taken as zero.
    Analytic,
}

/// The present inputs `u_n` of the trapezoidal rule (`present_input = measured | command;`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PresentInput {
    /// The measured input where the plant measures it (the dynamic robot's v, w), else the
    /// previous command (the default).
    Measured,
    /// Always the previous command (the law then has an undamped `(−1)^n` mode).
    Command,
}

/// How the blocks of a design are solved (`solve = closed_form | numeric;`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolveWith {
    /// By a closed-form pattern where one matches, else numerically (the default).
    ClosedForm,
    /// Every block by the numeric fallback (to compare it with the closed forms).
    Numeric,
}

/// What a numeric block does at a state where Levenberg–Marquardt finds no exact solution
/// (`no_solution = best | error;`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NoSolution {
    /// The least-squares best it reached (the smallest residual), with the step flagged
    /// ([`labc_core::Controller::clamped`]); the default.
    Best,
    /// A step error (`StepError::NoConvergence`).
    Error,
}

/// Where the least-squares step evaluates `A` once a sacrificed angle is decided
/// (`least_squares = reference | measured;`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LeastSquaresAt {
    /// At the sacrificed reference, as in paper eq. (28): `s = p1 cos q_ez + p2 sin q_ez = |p|`
    /// (the default).
    Reference,
    /// At the measured angle, as in paper eq. (13): `s = p1 cos q + p2 sin q`, the projection of
    /// the desired step on the direction the plant has now.
    Measured,
}

/// A checked `labc_model!` declaration.
#[derive(Clone, Debug)]
pub struct Model {
    /// Attributes (doc comments) given on the struct.
    pub attrs: Vec<Attribute>,
    /// Visibility of the generated items.
    pub vis: Visibility,
    /// The model type's name.
    pub name: Ident,
    /// The expression arena holding every expression of the model.
    pub arena: Arena,
    /// State names, in declaration order.
    pub states: Vec<Ident>,
    /// Input names.
    pub inputs: Vec<Ident>,
    /// Parameter names.
    pub params: Vec<Ident>,
    /// Arena variable of each state.
    pub state_vars: Vec<VarId>,
    /// Arena variable of each input.
    pub input_vars: Vec<VarId>,
    /// Arena variable of each parameter.
    pub param_vars: Vec<VarId>,
    /// `ẋ_i` as written, per state.
    pub rhs: Vec<NodeId>,
    /// Drift `f_i(x)`, per state.
    pub f: Vec<NodeId>,
    /// Input matrix `g_ij(x)`, `g[state][input]`.
    pub g: Vec<Vec<NodeId>>,
    /// The controller design, when `tracked` is given.
    pub design: Option<DesignSpec>,
    /// The span of each state's `der(…) = …;` row, for errors about it.
    pub row_spans: Vec<SpanRange>,
    /// The path of the labc runtime crate (`crate = path;`), `::labc` when not given.
    pub krate: Option<syn::Path>,
    /// Symmetric actuator limits `|u_j| ≤ limit` per input (`limits { … }`), `∞` where none.
    pub input_limits: Vec<f64>,
}

impl Model {
    /// The runtime module generated code refers to: `<crate>::__private_v0`.
    pub fn runtime(&self) -> proc_macro2::TokenStream {
        match &self.krate {
            Some(path) => quote::quote!(#path::__private_v0),
            None => quote::quote!(::labc::__private_v0),
        }
    }
}

/// What a name refers to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum NameKind {
    State(usize),
    Input(usize),
    Param(usize),
}

impl NameKind {
    fn describe(self) -> &'static str {
        match self {
            NameKind::State(_) => "a state",
            NameKind::Input(_) => "an input",
            NameKind::Param(_) => "a parameter",
        }
    }
}

/// Why a name cannot be used: every word that Rust reserves in some edition (strict and reserved
/// keywords), `_`, and raw identifiers (`r#type`), which would name a different field than the
/// name a user reads in messages and tables.
fn unusable_name(name: &str) -> Option<&'static str> {
    const KEYWORDS: &[&str] = &[
        "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn",
        "for", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref",
        "return", "self", "Self", "static", "struct", "super", "trait", "true", "type", "unsafe",
        "use", "where", "while", "async", "await", "dyn", "abstract", "become", "box", "do",
        "final", "macro", "override", "priv", "typeof", "unsized", "virtual", "yield", "try",
        "gen", "_",
    ];
    if name.starts_with("r#") {
        Some("is a raw identifier")
    } else if KEYWORDS.contains(&name) {
        Some("is a Rust keyword")
    } else {
        None
    }
}

/// Why a model's name cannot be used: a keyword ([`unusable_name`]), a Rust primitive type, a
/// crate root, a name of the prelude that the generated code relies on, or the emitted
/// runtime's module (`labc_rt`): the struct would shadow it in the file it is emitted into.
fn unusable_model_name(name: &str) -> Option<&'static str> {
    const PRIMITIVES: &[&str] = &[
        "f32", "f64", "bool", "char", "str", "u8", "u16", "u32", "u64", "u128", "usize", "i8",
        "i16", "i32", "i64", "i128", "isize",
    ];
    const TAKEN: &[&str] = &[
        "labc_rt",
        "labc",
        "core",
        "std",
        "alloc",
        "libm",
        "Option",
        "Some",
        "None",
        "Result",
        "Ok",
        "Err",
        "Vec",
        "String",
        "Box",
        "Default",
        "Clone",
        "Copy",
        "Send",
        "Sync",
        "Sized",
        "Drop",
        "Fn",
        "FnMut",
        "FnOnce",
        "Iterator",
        "IntoIterator",
        "From",
        "Into",
        "AsRef",
        "PartialEq",
        "Eq",
        "PartialOrd",
        "Ord",
        "ToString",
    ];
    if let Some(why) = unusable_name(name) {
        Some(why)
    } else if PRIMITIVES.contains(&name) {
        Some("is a Rust primitive type")
    } else if TAKEN.contains(&name) {
        Some("is a name the generated code uses")
    } else {
        None
    }
}

/// Checks a parsed declaration and builds the model, reporting every problem found: the
/// sections and names, then the dynamics (lowered into the arena), then the design.
pub fn check(syntax: ModelSyntax) -> syn::Result<Model> {
    let mut errors = Errors::default();
    let mut arena = Arena::new();
    let mut names: HashMap<String, (NameKind, Span)> = HashMap::new();

    let ModelSyntax {
        attrs,
        vis,
        name,
        params,
        states,
        inputs,
        dynamics,
        tracked,
        sacrificed,
        internal,
        decided,
        discretization,
        integral,
        extrapolation,
        least_squares,
        solve,
        no_solution,
        present_input,
        reference_rates,
        cascade,
        passes,
        limits,
        krate,
    } = syntax;
    let call_site = name.span();
    if let Some(why) = unusable_model_name(&name.to_string()) {
        errors.push(syn::Error::new(
            call_site,
            format!(
                "`{name}` {why} and cannot name a model (it becomes the name of a struct beside \
                 the code that uses it); choose another name"
            ),
        ));
    }
    let (states, inputs) = states_and_inputs(states, inputs, call_site, &mut errors);
    let params = params.unwrap_or_default();

    let mut declare =
        |list: &[Ident], kind: fn(usize) -> NameKind, arena: &mut Arena, errors: &mut Errors| {
            let mut vars = Vec::new();
            for (i, id) in list.iter().enumerate() {
                let key = id.to_string();
                let k = kind(i);
                if let Some(why) = unusable_name(&key) {
                    errors.push(syn::Error::new(
                        id.span(),
                        format!(
                            "`{key}` {why} and cannot name {} (names become fields and identifiers \
                             of the generated code); choose another name",
                            k.describe()
                        ),
                    ));
                }
                if let Some((prev, _)) = names.get(&key) {
                    errors.push(syn::Error::new(
                        id.span(),
                        format!("`{key}` is declared twice (already {})", prev.describe()),
                    ));
                } else {
                    names.insert(key.clone(), (k, id.span()));
                }
                vars.push(arena.new_var(key));
            }
            vars
        };
    let state_vars = declare(&states, NameKind::State, &mut arena, &mut errors);
    let input_vars = declare(&inputs, NameKind::Input, &mut arena, &mut errors);
    let param_vars = declare(&params, NameKind::Param, &mut arena, &mut errors);
    let lookup: HashMap<String, NameKind> =
        names.iter().map(|(k, (v, _))| (k.clone(), *v)).collect();

    let vars = Vars {
        lookup: &lookup,
        state_vars: &state_vars,
        input_vars: &input_vars,
        param_vars: &param_vars,
    };
    let (rhs, row_spans) =
        check_dynamics(dynamics, &states, &vars, call_site, &mut arena, &mut errors);
    let settings = Settings {
        discretization,
        integral,
        extrapolation,
        least_squares,
        solve,
        no_solution,
        present_input,
        reference_rates,
        cascade,
        passes,
    };
    let design = check_design(
        tracked,
        [sacrificed, internal, decided],
        &settings,
        (&states, inputs.len()),
        &lookup,
        &mut errors,
    );

    let input_limits = check_limits(
        limits.map(|(_, l)| l).unwrap_or_default(),
        &inputs,
        &mut errors,
    );
    errors.finish(())?;
    let rhs: Vec<NodeId> = rhs.into_iter().map(|r| r.expect("checked above")).collect();
    let (f, g) = split_affine(&mut arena, &rhs, &input_vars);
    Ok(Model {
        attrs,
        vis,
        name,
        arena,
        states,
        inputs,
        params,
        state_vars,
        input_vars,
        param_vars,
        rhs,
        f,
        g,
        design,
        row_spans,
        krate,
        input_limits,
    })
}

/// The `states` and `inputs` lists, each required and nonempty.
fn states_and_inputs(
    states: Option<(Span, Vec<Ident>)>,
    inputs: Option<(Span, Vec<Ident>)>,
    call_site: Span,
    errors: &mut Errors,
) -> (Vec<Ident>, Vec<Ident>) {
    match (states, inputs) {
        (Some((sspan, states)), Some((ispan, inputs))) => {
            if states.is_empty() {
                errors.push(syn::Error::new(sspan, "a model needs at least one state"));
            }
            if inputs.is_empty() {
                errors.push(syn::Error::new(ispan, "a model needs at least one input"));
            }
            (states, inputs)
        }
        (states, inputs) => {
            if states.is_none() {
                errors.push(syn::Error::new(call_site, "missing section `states { … }`"));
            }
            if inputs.is_none() {
                errors.push(syn::Error::new(call_site, "missing section `inputs { … }`"));
            }
            (
                states.map(|s| s.1).unwrap_or_default(),
                inputs.map(|s| s.1).unwrap_or_default(),
            )
        }
    }
}

/// The controller design: the roles of the states and the settings, checked; `None` (with an
/// error on every design-only section or setting given) for a model without `tracked`.
fn check_design(
    tracked: Option<(Span, Vec<Ident>)>,
    sections: [Section; 3],
    settings: &Settings,
    (states, n_inputs): (&[Ident], usize),
    lookup: &HashMap<String, NameKind>,
    errors: &mut Errors,
) -> Option<DesignSpec> {
    match tracked {
        None => {
            for setting in settings.all() {
                errors.push(syn::Error::new(
                    setting.key.span(),
                    format!("`{}` needs a controller design: add `tracked {{ … }}` and `sacrificed {{ … }}`", setting.key),
                ));
            }
            for (section, what) in sections.iter().zip(["sacrificed", "internal", "decided"]) {
                if let Some((span, _)) = section {
                    errors.push(syn::Error::new(
                        *span,
                        format!("`{what}` needs `tracked {{ … }}` too"),
                    ));
                }
            }
            None
        }
        Some(tracked) => {
            let roles = check_roles(tracked, sections, states, n_inputs, lookup, errors);
            let (discretization, extrapolation, least_squares) = settings.check(errors);
            let solve = settings.solve(errors);
            let no_solution = settings.no_solution(errors);
            if discretization == Discretization::Continuous {
                if let Some(s) = settings.integral.as_ref().filter(|s| s.value != "0") {
                    errors.push(syn::Error::new(
                        s.value_span,
                        "integral action is not supported yet with `discretization = continuous`",
                    ));
                }
            }
            let integral = settings
                .integral
                .as_ref()
                .and_then(|s| s.value.parse::<u32>().ok())
                .unwrap_or(0);
            let present_input = settings.present_input(errors);
            let reference_rates = settings.reference_rates(discretization, errors);
            let predictive = settings.cascade(discretization, errors);
            let passes = settings.passes(predictive.is_some(), errors);
            Some(DesignSpec {
                predictive,
                passes,
                present_input,
                reference_rates,
                integral,
                least_squares,
                solve,
                no_solution,
                tracked: roles.tracked,
                sacrificed: roles.sacrificed,
                internal: roles.internal,
                decided: roles.decided,
                discretization,
                extrapolation,
            })
        }
    }
}

/// `limits { input = value, … }`: declared inputs, each once, positive and finite; infinite
/// where none is given.
fn check_limits(
    limits: Vec<(Ident, f64, Span)>,
    inputs: &[Ident],
    errors: &mut Errors,
) -> Vec<f64> {
    let mut input_limits = vec![f64::INFINITY; inputs.len()];
    for (n, v, span) in limits {
        match inputs.iter().position(|i| *i == n) {
            None => errors.push(syn::Error::new(
                n.span(),
                format!(
                    "`{n}` in `limits` is not an input; the inputs are: {}",
                    inputs
                        .iter()
                        .map(|i| i.to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )),
            Some(j) if input_limits[j].is_finite() => errors.push(syn::Error::new(
                n.span(),
                format!("the limit of `{n}` is given twice"),
            )),
            Some(_) if !(v.is_finite() && v > 0.0) => errors.push(syn::Error::new(
                span,
                format!("the limit of `{n}` must be positive and finite, found {v}"),
            )),
            Some(j) => input_limits[j] = v,
        }
    }
    input_limits
}

/// Lowers one `der(state) = …;` row per state into the arena: the right-hand sides and the rows'
/// spans (every state has both once the errors are empty).
fn check_dynamics(
    dynamics: Option<(Span, Vec<crate::parse::Equation>)>,
    states: &[Ident],
    vars: &Vars<'_>,
    call_site: Span,
    arena: &mut Arena,
    errors: &mut Errors,
) -> (Vec<Option<NodeId>>, Vec<SpanRange>) {
    let lookup = vars.lookup;
    let mut rhs: Vec<Option<NodeId>> = vec![None; states.len()];
    let mut row_spans: Vec<SpanRange> = vec![SpanRange::single(call_site); states.len()];
    let (dyn_span, equations) = dynamics.unwrap_or_else(|| {
        errors.push(syn::Error::new(
            call_site,
            "missing section `dynamics { der(state) = …; }`",
        ));
        (call_site, Vec::new())
    });
    for eq in &equations {
        let key = eq.state.to_string();
        let idx = match lookup.get(&key) {
            Some(NameKind::State(i)) => *i,
            Some(other) => {
                errors.push(syn::Error::new(
                    eq.state.span(),
                    format!("`der({key})`: `{key}` is {}, not a state", other.describe()),
                ));
                continue;
            }
            None => {
                errors.push(syn::Error::new(
                    eq.state.span(),
                    format!("`der({key})`: `{key}` is not a declared state"),
                ));
                continue;
            }
        };
        if rhs[idx].is_some() {
            errors.push(eq.span.error(format!("`der({key})` is given twice")));
            continue;
        }
        let mut culprit: Option<(SpanRange, String)> = None;
        match lower(arena, &eq.rhs, vars, &mut culprit) {
            Ok(node) => {
                if let Some((span, input)) = culprit {
                    errors.push(span.error(format!(
                        "the dynamics must be affine in the inputs (ẋ = f(x) + g(x) u): this term of `der({key})` is not affine in input `{input}`"
                    )));
                } else {
                    rhs[idx] = Some(node);
                    row_spans[idx] = eq.span;
                }
            }
            Err(e) => errors.push(e),
        }
    }
    for (i, s) in states.iter().enumerate() {
        if rhs[i].is_none() && !equations.iter().any(|e| e.state == *s) {
            errors.push(syn::Error::new(
                dyn_span,
                format!("missing equation `der({s}) = …;` for state `{s}`"),
            ));
        }
    }

    (rhs, row_spans)
}

/// A role section as parsed: where it was and the states it lists.
type Section = Option<(Span, Vec<Ident>)>;

/// The tracked, sacrificed, internal and decided states: each a declared state, listed once, in
/// one role; every state assigned; at most one tracked state per input.
fn check_roles(
    (tracked_span, tracked_list): (Span, Vec<Ident>),
    [sacrificed, internal, decided]: [Section; 3],
    states: &[Ident],
    n_inputs: usize,
    lookup: &HashMap<String, NameKind>,
    errors: &mut Errors,
) -> Roles {
    let state_index = |id: &Ident, what: &str, errors: &mut Errors| -> Option<usize> {
        match lookup.get(&id.to_string()) {
            Some(NameKind::State(i)) => Some(*i),
            Some(other) => {
                errors.push(syn::Error::new(
                    id.span(),
                    format!("`{id}` is {}; only states can be {what}", other.describe()),
                ));
                None
            }
            None => {
                errors.push(syn::Error::new(
                    id.span(),
                    format!("`{id}` is not a declared state"),
                ));
                None
            }
        }
    };
    let mut role: Vec<Option<&'static str>> = vec![None; states.len()];
    let mut tracked = Vec::new();
    for id in &tracked_list {
        if let Some(i) = state_index(id, "tracked", errors) {
            if role[i].is_some() {
                errors.push(syn::Error::new(
                    id.span(),
                    format!("`{id}` is listed twice in `tracked`"),
                ));
            }
            role[i] = Some("tracked");
            tracked.push(i);
        }
    }
    let mut other_role = |list: &Option<(Span, Vec<Ident>)>, what: &'static str| {
        let mut out = Vec::new();
        for id in list.as_ref().map(|(_, l)| l.as_slice()).unwrap_or(&[]) {
            if let Some(i) = state_index(id, what, errors) {
                match role[i] {
                    Some(r) if r == what => errors.push(syn::Error::new(
                        id.span(),
                        format!("`{id}` is listed twice in `{what}`"),
                    )),
                    Some(r) => errors.push(syn::Error::new(
                        id.span(),
                        format!("`{id}` is both {r} and {what}; a state has one role"),
                    )),
                    None => {}
                }
                role[i] = Some(what);
                out.push(i);
            }
        }
        out
    };
    let mut sacrificed_idx = other_role(&sacrificed, "sacrificed");
    let internal_idx = other_role(&internal, "internal");
    // `decided` states are sacrificed states the structure choice may not make internal.
    let decided_idx = other_role(&decided, "decided");
    sacrificed_idx.extend(&decided_idx);
    if tracked_list.is_empty() {
        errors.push(syn::Error::new(
            tracked_span,
            "`tracked` must name at least one state",
        ));
    }
    if tracked.len() > n_inputs && n_inputs > 0 {
        errors.push(syn::Error::new(
            tracked_span,
            format!(
                "{} states are tracked but the model has only {} input(s); at most one tracked state per input",
                tracked.len(),
                n_inputs
            ),
        ));
    }
    if errors.is_empty() {
        let unassigned: Vec<String> = (0..states.len())
            .filter(|&i| role[i].is_none())
            .map(|i| format!("`{}`", states[i]))
            .collect();
        if !unassigned.is_empty() {
            let span = sacrificed.as_ref().map_or(tracked_span, |(s, _)| *s);
            errors.push(syn::Error::new(
                span,
                format!(
                    "every state must be tracked, sacrificed or internal; not assigned: {}",
                    unassigned.join(", ")
                ),
            ));
        }
    }
    Roles {
        tracked,
        sacrificed: sacrificed_idx,
        internal: internal_idx,
        decided: decided_idx,
    }
}

/// The states' roles in a design.
struct Roles {
    tracked: Vec<usize>,
    sacrificed: Vec<usize>,
    internal: Vec<usize>,
    decided: Vec<usize>,
}

/// The design's `key = value;` settings.
struct Settings {
    discretization: Option<crate::parse::Setting>,
    integral: Option<crate::parse::Setting>,
    extrapolation: Option<crate::parse::Setting>,
    least_squares: Option<crate::parse::Setting>,
    solve: Option<crate::parse::Setting>,
    no_solution: Option<crate::parse::Setting>,
    present_input: Option<crate::parse::Setting>,
    reference_rates: Option<crate::parse::Setting>,
    cascade: Option<crate::parse::Setting>,
    passes: Option<crate::parse::Setting>,
}

impl Settings {
    /// `passes = N;` (1 to 50): the fixed-point passes of a predictive design with a circular
    /// prediction; only with `cascade = predictive`.
    fn passes(&self, predictive: bool, errors: &mut Errors) -> Option<usize> {
        let s = self.passes.as_ref()?;
        if !predictive {
            errors.push(syn::Error::new(
                s.value_span,
                "`passes` is the fixed-point passes of `cascade = predictive`",
            ));
            return None;
        }
        match s.value.parse::<usize>() {
            Ok(n) if (1..=50).contains(&n) => Some(n),
            _ => {
                errors.push(syn::Error::new(
                    s.value_span,
                    format!("`passes = {}`: a whole number from 1 to 50", s.value),
                ));
                None
            }
        }
    }

    /// `cascade = per_step | predictive;`: where `predictive` was asked for (Euler only).
    fn cascade(&self, d: Discretization, errors: &mut Errors) -> Option<proc_macro2::Span> {
        let s = self.cascade.as_ref()?;
        match s.value.as_str() {
            "per_step" => None,
            "predictive" if d != Discretization::Euler => {
                errors.push(syn::Error::new(
                    s.value_span,
                    "`cascade = predictive` is for `discretization = euler` designs",
                ));
                None
            }
            "predictive" => Some(s.value_span),
            other => {
                errors.push(syn::Error::new(
                    s.value_span,
                    format!("unknown cascade `{other}`; expected per_step (the paper's design, the default) or predictive"),
                ));
                None
            }
        }
    }

    /// `reference_rates = backward | analytic;`, continuous time only.
    fn reference_rates(&self, d: Discretization, errors: &mut Errors) -> ReferenceRates {
        let Some(s) = &self.reference_rates else {
            return ReferenceRates::Backward;
        };
        if d != Discretization::Continuous {
            errors.push(syn::Error::new(
                s.key.span(),
                "`reference_rates` has no effect in discrete time: only `discretization = continuous` uses the decided references' rates",
            ));
        }
        match s.value.as_str() {
            "backward" => ReferenceRates::Backward,
            "analytic" => ReferenceRates::Analytic,
            other => {
                errors.push(syn::Error::new(
                    s.value_span,
                    format!("unknown reference_rates `{other}`; expected backward (paper Remark 1) or analytic (the chain rule)"),
                ));
                ReferenceRates::Backward
            }
        }
    }

    fn all(&self) -> impl Iterator<Item = &crate::parse::Setting> {
        [
            &self.discretization,
            &self.integral,
            &self.extrapolation,
            &self.least_squares,
            &self.solve,
            &self.no_solution,
            &self.present_input,
            &self.reference_rates,
            &self.cascade,
            &self.passes,
        ]
        .into_iter()
        .flatten()
    }

    /// `present_input = measured | command;`.
    fn present_input(&self, errors: &mut Errors) -> PresentInput {
        match &self.present_input {
            None => PresentInput::Measured,
            Some(s) => match s.value.as_str() {
                "measured" => PresentInput::Measured,
                "command" => PresentInput::Command,
                other => {
                    errors.push(syn::Error::new(
                        s.value_span,
                        format!("unknown present_input `{other}`; expected measured or command"),
                    ));
                    PresentInput::Measured
                }
            },
        }
    }

    /// `no_solution = best | error;`.
    fn no_solution(&self, errors: &mut Errors) -> NoSolution {
        match &self.no_solution {
            None => NoSolution::Best,
            Some(s) => match s.value.as_str() {
                "best" => NoSolution::Best,
                "error" => NoSolution::Error,
                other => {
                    errors.push(syn::Error::new(
                        s.value_span,
                        format!("unknown no_solution `{other}`; expected best or error"),
                    ));
                    NoSolution::Best
                }
            },
        }
    }

    /// `solve = closed_form | numeric;`.
    fn solve(&self, errors: &mut Errors) -> SolveWith {
        match &self.solve {
            None => SolveWith::ClosedForm,
            Some(s) => match s.value.as_str() {
                "closed_form" => SolveWith::ClosedForm,
                "numeric" => SolveWith::Numeric,
                other => {
                    errors.push(syn::Error::new(
                        s.value_span,
                        format!("unknown solve `{other}`; expected closed_form or numeric"),
                    ));
                    SolveWith::ClosedForm
                }
            },
        }
    }

    /// The discretisation, the extrapolation order and where the least-squares step evaluates
    /// `A`; integral action must be of order 0 to 3.
    fn check(&self, errors: &mut Errors) -> (Discretization, ExtrapolationOrder, LeastSquaresAt) {
        let discretization = match &self.discretization {
            None => Discretization::Euler,
            Some(s) => match s.value.as_str() {
                "euler" => Discretization::Euler,
                "trapezoidal" => Discretization::Trapezoidal,
                "continuous" => Discretization::Continuous,
                "exact" => Discretization::Exact,
                other => {
                    errors.push(syn::Error::new(
                        s.value_span,
                        format!("unknown discretization `{other}`; expected one of: euler, trapezoidal, exact, continuous"),
                    ));
                    Discretization::Euler
                }
            },
        };
        let name = match discretization {
            Discretization::Euler => "euler",
            Discretization::Trapezoidal => "trapezoidal",
            Discretization::Continuous => "continuous",
            Discretization::Exact => "exact",
        };
        if let Some(s) = self
            .extrapolation
            .as_ref()
            .filter(|_| discretization != Discretization::Euler)
        {
            errors.push(syn::Error::new(
                s.key.span(),
                format!(
                    "`extrapolation` has no effect with `discretization = {name}`: {}",
                    if discretization == Discretization::Continuous {
                        "a continuous-time design uses the references' rates, not their next values"
                    } else {
                        "its decided references stand for n + 1 themselves; only `euler` extrapolates them (30)"
                    }
                ),
            ));
        }
        if let Some(s) = self
            .present_input
            .as_ref()
            .filter(|_| discretization != Discretization::Trapezoidal)
        {
            errors.push(syn::Error::new(
                s.key.span(),
                format!(
                    "`present_input` has no effect with `discretization = {name}`: only the trapezoidal rule (31) uses the present inputs"
                ),
            ));
        }
        if let Some(s) = &self.integral {
            match s.value.parse::<u32>() {
                Ok(0..=3) => {}
                Ok(n) => errors.push(syn::Error::new(
                    s.value_span,
                    format!(
                        "integral action of order {n} is not derived; orders 0 to 3 are (`integral = 0;` … `integral = 3;`)"
                    ),
                )),
                Err(_) => errors.push(syn::Error::new(
                    s.value_span,
                    format!(
                        "`integral` takes a non-negative integer order, found `{}`",
                        s.value
                    ),
                )),
            }
        }
        let extrapolation = match &self.extrapolation {
            None => ExtrapolationOrder::Zero,
            Some(s) => match s.value.as_str() {
                "zero" | "0" => ExtrapolationOrder::Zero,
                "first" | "1" => ExtrapolationOrder::First,
                "second" | "2" => ExtrapolationOrder::Second,
                "quadratic" => ExtrapolationOrder::Quadratic,
                other => {
                    errors.push(syn::Error::new(
                        s.value_span,
                        format!("unknown extrapolation `{other}`; expected one of: zero, first, second, quadratic"),
                    ));
                    ExtrapolationOrder::Zero
                }
            },
        };
        let least_squares = match &self.least_squares {
            None => LeastSquaresAt::Reference,
            Some(s) => match s.value.as_str() {
                "reference" => LeastSquaresAt::Reference,
                "measured" => LeastSquaresAt::Measured,
                other => {
                    errors.push(syn::Error::new(
                        s.value_span,
                        format!(
                            "unknown least_squares `{other}`; expected reference (paper (28)) or measured (paper (13))"
                        ),
                    ));
                    LeastSquaresAt::Reference
                }
            },
        };
        (discretization, extrapolation, least_squares)
    }
}

/// Splits each right-hand side into drift `f = rhs|_{u=0}` and columns `g_j = ∂rhs/∂u_j`.
/// The caller has checked that every `∂rhs/∂u_j` is free of inputs (affinity).
fn split_affine(
    arena: &mut Arena,
    rhs: &[NodeId],
    input_vars: &[VarId],
) -> (Vec<NodeId>, Vec<Vec<NodeId>>) {
    let zero = arena.constant(0.0);
    let is_input = |v: VarId| input_vars.contains(&v);
    let mut f = Vec::new();
    let mut g = Vec::new();
    for &e in rhs {
        f.push(arena.substitute(e, &|v| is_input(v).then_some(zero)));
        g.push(input_vars.iter().map(|&u| arena.derivative(e, u)).collect());
    }
    (f, g)
}

struct Vars<'a> {
    lookup: &'a HashMap<String, NameKind>,
    state_vars: &'a [VarId],
    input_vars: &'a [VarId],
    param_vars: &'a [VarId],
}

/// Whether `e` is affine in every input: each `∂e/∂u_j` is free of inputs. Returns the first
/// input it is not affine in.
fn non_affine_input(arena: &mut Arena, e: NodeId, input_vars: &[VarId]) -> Option<VarId> {
    let is_input = |v: VarId| input_vars.contains(&v);
    if !arena.depends_on_any(e, &is_input) {
        return None;
    }
    input_vars.iter().copied().find(|&u| {
        let d = arena.derivative(e, u);
        arena.depends_on_any(d, &is_input)
    })
}

/// Lowers a user expression into the arena. The innermost sub-expression that is not affine in
/// the inputs (while its operands are) is recorded in `culprit`, so errors point at it.
fn lower(
    arena: &mut Arena,
    ast: &Ast,
    vars: &Vars<'_>,
    culprit: &mut Option<(SpanRange, String)>,
) -> syn::Result<NodeId> {
    let node = match ast {
        Ast::Num(v, _) => return Ok(arena.constant(*v)),
        Ast::Name(id) => {
            return match vars.lookup.get(&id.to_string()) {
                Some(NameKind::State(i)) => Ok(arena.var(vars.state_vars[*i])),
                Some(NameKind::Input(i)) => Ok(arena.var(vars.input_vars[*i])),
                Some(NameKind::Param(i)) => Ok(arena.var(vars.param_vars[*i])),
                None => Err(syn::Error::new(
                    id.span(),
                    format!("unknown name `{id}`: not a declared state, input or parameter"),
                )),
            };
        }
        Ast::Neg(e, _) => {
            let a = lower(arena, e, vars, culprit)?;
            arena.neg(a)
        }
        Ast::Binary(op, l, r, _) => {
            let a = lower(arena, l, vars, culprit)?;
            let b = lower(arena, r, vars, culprit)?;
            match op {
                BinOp::Add => arena.add(a, b),
                BinOp::Sub => arena.sub(a, b),
                BinOp::Mul => arena.mul(a, b),
                BinOp::Div if arena.is_const(b, 0.0) => {
                    return Err(r.span().error(
                        "division by zero: this divisor is 0 wherever the row is evaluated",
                    ));
                }
                BinOp::Div => arena.div(a, b),
            }
        }
        Ast::Pow(b, n, _) => {
            let a = lower(arena, b, vars, culprit)?;
            arena.powi(a, *n)
        }
        Ast::Call(fname, args, span) => {
            let name = fname.to_string();
            let mut lowered = Vec::new();
            for a in args {
                lowered.push(lower(arena, a, vars, culprit)?);
            }
            if name == "atan2" {
                if lowered.len() != 2 {
                    return Err(span.error(format!(
                        "`atan2` takes 2 arguments (y, x), found {}",
                        lowered.len()
                    )));
                }
                arena.atan2(lowered[0], lowered[1])
            } else if let Some(f) = Func::from_name(&name) {
                if lowered.len() != 1 {
                    return Err(span.error(format!(
                        "`{name}` takes 1 argument, found {}",
                        lowered.len()
                    )));
                }
                arena.call(f, lowered[0])
            } else {
                let known: Vec<&str> = Func::ALL
                    .iter()
                    .map(|f| f.name())
                    .chain(["atan2"])
                    .collect();
                return Err(syn::Error::new(
                    fname.span(),
                    format!(
                        "unknown function `{name}`; expected one of: {}",
                        known.join(", ")
                    ),
                ));
            }
        }
    };
    if culprit.is_none() {
        if let Some(u) = non_affine_input(arena, node, vars.input_vars) {
            *culprit = Some((ast.span(), arena.var_name(u).to_string()));
        }
    }
    Ok(node)
}

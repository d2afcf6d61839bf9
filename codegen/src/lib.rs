//! The labc derivation engine, a plain library: it parses a `labc_model!` body, checks it,
//! builds the expression IR, derives the controller's level/block plan, lowers it into one
//! controller program and renders that program. The proc macro, the CLI and build scripts all
//! call it.
//!
//! Data flows one way: tokens → parse → [`model::check`] (arena, affine split) →
//! [`analysis::derive_plan`] (levels, blocks, patterns) → [`lower::lower`] (each row's target for
//! the discretisation, then the typed statements of one step) → three renderers
//! of the same program: tokens for the macro ([`expand`], [`emit`](mod@emit)), text for `labc derive`
//! ([`explain_source`], [`explain`]) and formatted Rust source ([`generate_source`]).
//!
//! The public surface is what the macro, the CLI and build scripts use: [`expand`], [`derive()`],
//! [`find_models`], [`explain_source`], [`generate_source`], and the data they hand out (the
//! checked [`model::Model`], the [`analysis::Plan`], the [`lower::Program`] and its arena).

#![forbid(unsafe_code)]

pub mod analysis;
mod blt;
pub mod c;
pub mod cascade;
pub mod combine;
mod diff;
mod discretize;
pub mod emit;
pub mod explain;
pub mod expr;
mod files;
pub mod interpret;
pub mod lower;
pub mod model;
mod parse;
mod patterns;
pub mod rest;
pub mod scalar;
mod source;
#[cfg(feature = "stability")]
pub mod stability;
pub mod standalone;

pub use files::{derive_source, emit, emit_file, generate_source, write_if_changed};
pub use parse::SpanRange;
pub use source::{render_source, SourceError};
pub use standalone::{render_standalone, Diagnostic, EmitError, EmitOptions, Emitted, Float};

use proc_macro2::TokenStream;
use quote::quote;

/// A derived controller: the plan of levels and blocks, and the program lowered from it.
pub struct Controller {
    /// The levels and blocks.
    pub plan: analysis::Plan,
    /// The controller program every output renders.
    pub program: lower::Program,
}

/// Everything derived from one declaration.
pub struct Derived {
    /// The checked model.
    pub model: model::Model,
    /// The controller, when the model declares a design.
    pub controller: Option<Controller>,
}

/// Parses, checks, analyses and lowers a `labc_model!` body.
///
/// # Errors
/// Every problem found, each on the user's span, combined into one `syn::Error`. A derivation
/// that fails is reported on the `der(…)` rows involved (or the inputs no row reaches).
pub fn derive(tokens: TokenStream) -> syn::Result<Derived> {
    let syntax = parse::parse_model(tokens)?;
    let model = model::check(syntax)?;
    let controller = match &model.design {
        None => None,
        Some(_) => Some(derive_controller(&model).map_err(|e| analysis_error(&model, &e))?),
    };
    Ok(choose_structure(Derived { model, controller }))
}

/// The pivot-aware structure choice. The declared structure is derived first and screened
/// ([`rest::screen`]): its first step from the zero state, from rest away from the origin and
/// from random states. While the first step from the zero state stops on a row whose pivot
/// vanishes there, and that row's state is a declared-sacrificed state, the design is derived
/// again with that state as internal dynamics (measured, as if declared `internal`), and
/// screened. Of the structures considered, the one with the fewest failures from the zero state
/// and from rest, then at random states, is chosen; a tie keeps the structure closest to the
/// declared one. A state declared `decided { … }` is kept decided; a structure that does not
/// derive is not taken. The plan's [`analysis::Plan::structure`] lists every structure
/// considered, how it fared and which was chosen.
fn choose_structure(d: Derived) -> Derived {
    let Some(screening) = rest::screen(&d, None) else {
        return d;
    };
    // (the design, its screening, the states made internal, the note on the last of them)
    let mut considered = vec![(d, screening, Vec::<String>::new(), None::<String>)];
    let mut notes = Vec::new();
    for _ in 0..considered[0].0.model.states.len() {
        let (last, screening, internal, _) = considered.last().expect("the declared structure");
        let Some(labc_core::StepError::Singular { row }) = &screening.zero else {
            break;
        };
        let state = rest::row_state(row);
        let Some(i) = last.model.states.iter().position(|s| s == state) else {
            break;
        };
        let design = last
            .model
            .design
            .as_ref()
            .expect("a derived controller has a design");
        if design.decided.contains(&i) {
            notes.push(format!(
                "{state}: decided, as declared (`decided`), although deciding it needs the pivot of row {row}, which vanishes at rest"
            ));
            break;
        }
        if !design.sacrificed.contains(&i) {
            break;
        }
        let mut model = last.model.clone();
        let g = model.design.as_mut().expect("cloned with its design");
        g.sacrificed.retain(|&s| s != i);
        g.internal.push(i);
        match derive_controller(&model) {
            Ok(c) => {
                let note = format!(
                    "{state}: internal (deciding it needs the pivot of row {row}, which vanishes at rest; `decided {{ {state} }}` keeps it decided)"
                );
                let mut internal = internal.clone();
                internal.push(state.to_string());
                let d = Derived {
                    model,
                    controller: Some(c),
                };
                let screening = rest::screen(&d, None).expect("a derived controller");
                considered.push((d, screening, internal, Some(note)));
            }
            Err(e) => {
                notes.push(format!(
                    "{state}: decided, as declared, although the pivot of row {row} vanishes at rest: with {state} internal the design does not derive ({})",
                    e.message(&model)
                ));
                break;
            }
        }
    }
    // The first of the best scores: the fewest changes among equals.
    let best = (0..considered.len())
        .min_by_key(|&k| considered[k].1.score())
        .expect("the declared structure");
    let mut lines = Vec::new();
    for (k, (_, screening, internal, note)) in considered.iter().enumerate() {
        if k <= best {
            if let Some(note) = note {
                notes.push(note.clone());
            }
        }
        let which = if internal.is_empty() {
            "the declared structure".to_string()
        } else {
            format!("with {} internal", internal.join(", "))
        };
        if considered.len() == 1 {
            lines.push(format!(
                "{which}: {screening}; no other was considered (others are, when a pivot of the declared one vanishes at the zero state)"
            ));
        } else {
            let chosen = if k == best { " (chosen)" } else { "" };
            lines.push(format!("considered {which}: {screening}{chosen}"));
        }
    }
    if considered.len() > 1 && best == 0 {
        notes.push(
            "the declared structure is kept: no other considered fares better from rest and at random states"
                .to_string(),
        );
    }
    notes.extend(lines);
    let (mut d, ..) = considered.swap_remove(best);
    if let Some(c) = d.controller.as_mut() {
        c.plan.structure = notes;
    }
    d
}

/// The controller of a checked model that declares a design: its plan, then its program.
///
/// When the declared inputs reach the tracked rows only in combination and the declared
/// structure does not derive, the design is derived again in combined input coordinates
/// ([`combine`]); the declared structure's error stands when that does not derive either, or
/// meets some rows only in least squares.
fn derive_controller(model: &model::Model) -> Result<Controller, analysis::AnalysisError> {
    let mut arena = model.arena.clone();
    let declared = analysis::derive_plan(model, &mut arena)
        .and_then(|plan| Ok((lower::lower(model, &plan, &arena)?, plan)));
    match declared {
        Ok((program, plan)) => Ok(Controller { plan, program }),
        Err(e) => {
            let changes = [combine::separate(model), combine::by_directions(model)];
            changes
                .into_iter()
                .flatten()
                .find_map(derive_combined)
                .ok_or(e)
        }
    }
}

/// The controller derived in the combined input coordinates of `change`, unless its plan does
/// not derive, meets some rows only in least squares (it would track no better than the
/// declared structure's refusal says) or does not lower.
fn derive_combined(change: combine::InputChange) -> Option<Controller> {
    let combined = change.model.clone();
    let mut arena = combined.arena.clone();
    let mut plan = analysis::derive_plan(&combined, &mut arena).ok()?;
    let overdetermined = plan.levels.iter().flat_map(|l| &l.blocks).any(|b| {
        matches!(&b.solution, analysis::Solution::LeastSquares { rows, unknowns, .. } if rows.len() > unknowns.len())
    });
    if overdetermined {
        return None;
    }
    plan.inputs = Some(Box::new(change));
    let program = lower::lower(&combined, &plan, &arena).ok()?;
    Some(Controller { plan, program })
}

/// The same declaration with the other cascade design: the predictive one for a per-step
/// design and the per-step one for a predictive design (Euler designs only), derived again.
///
/// # Errors
/// [`CascadeError::NoDesign`] or [`CascadeError::NotEuler`] when the model declares no Euler
/// design, [`CascadeError::Derivation`] when the other design cannot be derived.
pub fn with_other_cascade(d: &Derived) -> Result<Derived, CascadeError> {
    let mut model = d.model.clone();
    let design = model.design.as_mut().ok_or(CascadeError::NoDesign)?;
    if design.discretization != model::Discretization::Euler {
        return Err(CascadeError::NotEuler);
    }
    design.predictive = match design.predictive {
        Some(_) => None,
        None => Some(proc_macro2::Span::call_site()),
    };
    let controller =
        derive_controller(&model).map_err(|e| CascadeError::Derivation(e.message(&model)))?;
    Ok(Derived {
        model,
        controller: Some(controller),
    })
}

/// Why [`with_other_cascade`] has no other design.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CascadeError {
    /// The model declares no design.
    NoDesign,
    /// The design is not an Euler one: the cascade designs are Euler designs.
    NotEuler,
    /// The other design does not derive (the analysis's message, with the model's names).
    Derivation(String),
}

impl std::fmt::Display for CascadeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CascadeError::NoDesign => f.write_str("the model declares no design"),
            CascadeError::NotEuler => {
                f.write_str("the cascade designs are for `discretization = euler` designs")
            }
            CascadeError::Derivation(message) => f.write_str(message),
        }
    }
}

impl std::error::Error for CascadeError {}

/// A derivation error on the rows (or input names) it is about: the full message on the first,
/// a pointer to it on the others.
fn analysis_error(model: &model::Model, e: &analysis::AnalysisError) -> syn::Error {
    let message = format!("cannot derive the controller: {}", e.message(model));
    let mut spans: Vec<parse::SpanRange> = match e {
        analysis::AnalysisError::UndeterminedInputs { inputs, .. } => inputs
            .iter()
            .map(|&j| parse::SpanRange::single(model.inputs[j].span()))
            .collect(),
        _ => e.rows().iter().map(|&r| model.row_spans[r]).collect(),
    };
    if spans.is_empty() {
        spans.push(parse::SpanRange::single(model.name.span()));
    }
    let mut err = spans[0].error(&message);
    for s in &spans[1..] {
        err.combine(s.error("... and this row is part of the same problem"));
    }
    err
}

/// The macro expansion: the generated items, or the errors plus a minimal stub of the model type
/// so that the user sees the real errors, not a cascade of "type not found".
pub fn expand(tokens: TokenStream) -> TokenStream {
    let stub = stub_for(&tokens);
    let text = tokens.to_string();
    match derive(tokens) {
        Ok(d) => {
            let mut out = emit::emit_model(
                &d.model,
                d.controller.as_ref().map(|c| (&c.plan, &c.program)),
                emit::RenderOptions::default(),
            );
            let name = &d.model.name;
            let decl = format!("labc_model! {{ {text} }}");
            out.extend(quote! {
                impl #name {
                    /// The `labc_model!` declaration this type was generated from, as source
                    /// text: the run-time tools (the interpreter, the stability analysis
                    /// `labc::stability`) derive it again from this.
                    pub const LABC_DECLARATION: &'static str = #decl;
                }
            });
            out
        }
        Err(e) => {
            let err = e.to_compile_error();
            quote!(#err #stub)
        }
    }
}

/// `struct Name;` of the input, if it can be found.
fn stub_for(tokens: &TokenStream) -> TokenStream {
    let mut it = tokens.clone().into_iter().peekable();
    while let Some(t) = it.next() {
        if let proc_macro2::TokenTree::Ident(id) = &t {
            if id == "struct" {
                if let Some(proc_macro2::TokenTree::Ident(name)) = it.next() {
                    return quote!(#[allow(dead_code)] struct #name;);
                }
            }
        }
    }
    TokenStream::new()
}

/// One `labc_model!` found in a source file, explained.
pub struct Explained {
    /// The model's name.
    pub name: String,
    /// The derivation, or the model rows when no controller is declared.
    pub text: String,
}

/// Finds every `labc_model! { … }` item in Rust source (also inside inline modules) and explains
/// its derivation.
///
/// # Errors
/// [`EmitError`] with `line:column` messages when the file does not parse or a model is
/// rejected.
pub fn explain_source(source: &str) -> Result<Vec<Explained>, EmitError> {
    let mut out = Vec::new();
    for tokens in find_models(source)? {
        let d = derive(tokens).map_err(|e| EmitError::from_syn(&e))?;
        out.push(Explained {
            name: d.model.name.to_string(),
            text: explain_derived(&d),
        });
    }
    Ok(out)
}

/// The derivation of a derived model step by step (the model's rows when it declares no
/// design), then where its first step fails from rest, as `labc derive` prints it.
pub fn explain_derived(d: &Derived) -> String {
    let mut text = match &d.controller {
        Some(c) => explain::explain(&d.model, &c.plan, &c.program),
        None => explain::explain_model(&d.model),
    };
    for w in rest::rest_warnings(d, None) {
        text.push_str(&format!("warning: {w}\n"));
    }
    text
}

/// The bodies of every `labc_model!` item of a Rust source file (also inside inline modules), in
/// order, each ready for [`derive()`].
///
/// # Errors
/// [`EmitError`] with `line:column` messages when the file does not parse.
pub fn find_models(source: &str) -> Result<Vec<TokenStream>, EmitError> {
    let file = syn::parse_file(source).map_err(|e| EmitError::from_syn(&e))?;
    let mut macros = Vec::new();
    collect_models(&file.items, &mut macros);
    Ok(macros)
}

fn collect_models(items: &[syn::Item], out: &mut Vec<TokenStream>) {
    for item in items {
        match item {
            syn::Item::Macro(m)
                if m.mac
                    .path
                    .segments
                    .last()
                    .is_some_and(|s| s.ident == "labc_model") =>
            {
                out.push(m.mac.tokens.clone());
            }
            syn::Item::Mod(m) => {
                if let Some((_, items)) = &m.content {
                    collect_models(items, out);
                }
            }
            _ => {}
        }
    }
}

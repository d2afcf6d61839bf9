//! The labc derivation engine, a plain library: it parses a `labc_model!` body, checks it,
//! builds the expression IR, derives the controller's level/block plan and emits Rust tokens.
//! The proc macro, the CLI and build scripts all call it.
//!
//! Data flows one way: tokens → [`parse`] → [`model::check`] (arena, affine split) →
//! [`analysis::derive_plan`] → [`emit`].

#![forbid(unsafe_code)]

pub mod analysis;
pub mod blt;
mod diff;
pub mod emit;
pub mod explain;
pub mod expr;
pub mod model;
pub mod parse;

use proc_macro2::TokenStream;
use quote::quote;

/// Everything derived from one declaration.
pub struct Derived {
    /// The checked model.
    pub model: model::Model,
    /// The plan and the arena its expressions live in, when the model declares a design.
    pub plan: Option<(analysis::Plan, expr::Arena)>,
}

/// Parses, checks and analyses a `labc_model!` body.
///
/// # Errors
/// Every problem found, each on the user's span, combined into one `syn::Error`.
pub fn derive(tokens: TokenStream) -> syn::Result<Derived> {
    let syntax = parse::parse_model(tokens)?;
    let span = syntax.tracked.as_ref().map(|(s, _)| *s);
    let model = model::check(syntax)?;
    let plan = match &model.design {
        None => None,
        Some(_) => {
            let mut arena = model.arena.clone();
            match analysis::derive_plan(&model, &mut arena) {
                Ok(plan) => Some((plan, arena)),
                Err(e) => {
                    let span = span.unwrap_or_else(|| model.name.span());
                    return Err(syn::Error::new(
                        span,
                        format!("cannot derive the controller: {e}"),
                    ));
                }
            }
        }
    };
    Ok(Derived { model, plan })
}

/// The macro expansion: the generated items, or the errors plus a minimal stub of the model type
/// so that the user sees the real errors, not a cascade of "type not found".
pub fn expand(tokens: TokenStream) -> TokenStream {
    let stub = stub_for(&tokens);
    match derive(tokens) {
        Ok(d) => emit::emit_model(&d.model, d.plan.as_ref().map(|(p, a)| (p, a))),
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
/// A message with `line:column` when the file does not parse or a model is rejected.
pub fn explain_source(source: &str) -> Result<Vec<Explained>, String> {
    let file = syn::parse_file(source).map_err(|e| located(&e))?;
    let mut macros = Vec::new();
    collect_models(&file.items, &mut macros);
    let mut out = Vec::new();
    for tokens in macros {
        let d = derive(tokens).map_err(|e| located(&e))?;
        let text = match &d.plan {
            Some((plan, arena)) => explain::explain(&d.model, plan, arena),
            None => explain::explain_model(&d.model),
        };
        out.push(Explained {
            name: d.model.name.to_string(),
            text,
        });
    }
    Ok(out)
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

/// Every message of a (combined) error with its `line:column`.
fn located(e: &syn::Error) -> String {
    e.into_iter()
        .map(|e| {
            let start = e.span().start();
            format!("{}:{}: {e}", start.line, start.column + 1)
        })
        .collect::<Vec<_>>()
        .join("\n")
}

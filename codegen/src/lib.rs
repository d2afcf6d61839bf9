//! The labc derivation engine, a plain library: it parses a `labc_model!` body, checks it,
//! builds the expression IR, derives the controller's level/block plan and emits Rust tokens.
//! The proc macro, the CLI and build scripts all call it.
//!
//! Data flows one way: tokens → [`parse`] → [`model::check`] (arena, affine split) →
//! [`analysis::derive_plan`] → [`emit`].

#![forbid(unsafe_code)]

pub mod analysis;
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

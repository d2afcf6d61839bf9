//! The `labc_model!` procedural macro: a thin shim over `labc-codegen`.

#![forbid(unsafe_code)]

use proc_macro::TokenStream;

/// Declares an affine-in-control plant `ẋ = f(x) + g(x) u` and, when `tracked`/`sacrificed` are
/// given, derives its LABC tracking controller at compile time. See the `labc` crate docs and
/// DESIGN.md §7 for the syntax.
#[proc_macro]
pub fn labc_model(input: TokenStream) -> TokenStream {
    labc_codegen::expand(proc_macro2::TokenStream::from(input)).into()
}

//! Standalone controller source (`labc emit`): one model's types and controller rendered from the
//! same controller program as the macro's, with the runtime they call copied into the file's own
//! `labc_rt` module, so the file needs no labc crate. With `no_std` it uses `core` and the
//! `libm` crate alone; with `f32` every computation is in `f32`.
//!
//! The runtime's functions, its least-squares and numeric solves included, are the labc runtime
//! crate's own (`labc_core::portable`, whose text is copied), the step and design errors
//! included. The runtime is generic over its number type ([`labc_core::Real`], whose
//! tolerances are the type's own), so the same text serves both precisions; the controller's
//! own items are rendered in the chosen type (its errors keep their values as `f64`).

use crate::emit::{emit_model, RenderOptions};
use crate::Derived;
use proc_macro2::{Ident, TokenStream};
use quote::quote;
use std::fmt;
use std::str::FromStr;
use std::sync::OnceLock;

/// The floating-point type of the emitted controller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Float {
    /// Double precision (the macro's controllers).
    #[default]
    F64,
    /// Single precision: every computation, constant and field in `f32`.
    F32,
}

impl Float {
    /// `f64` or `f32`.
    pub fn name(self) -> &'static str {
        match self {
            Float::F64 => "f64",
            Float::F32 => "f32",
        }
    }
}

impl FromStr for Float {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "f64" => Ok(Float::F64),
            "f32" => Ok(Float::F32),
            other => Err(format!("unknown float type `{other}`; use f64 or f32")),
        }
    }
}

/// How a controller is emitted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EmitOptions {
    /// The floating-point type.
    pub float: Float,
    /// Only `core` and the `libm` crate (for firmware): the maths `core` lacks comes from `libm`
    /// through the methods of the file's `labc_rt::Real` trait.
    pub no_std: bool,
}

impl EmitOptions {
    /// The options as `labc emit` flags, for the file's header.
    pub fn flags(&self) -> String {
        let mut s = format!("--float {}", self.float.name());
        if self.no_std {
            s.push_str(" --no-std");
        }
        s
    }
}

/// One message about a declaration: the file and the place (line, 1-based column) it is
/// about, where it is about one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Diagnostic {
    /// The file, once the caller has named it ([`EmitError::in_file`]).
    pub file: Option<String>,
    /// The line and (1-based) column, for a message about a place in the declaration.
    pub at: Option<(usize, usize)>,
    /// The message.
    pub message: String,
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.file, self.at) {
            (Some(file), Some((line, column))) => write!(f, "{file}:{line}:{column}: ")?,
            (Some(file), None) => write!(f, "{file}: ")?,
            (None, Some((line, column))) => write!(f, "{line}:{column}: ")?,
            (None, None) => {}
        }
        f.write_str(&self.message)
    }
}

/// Why a declaration could not be read, derived, emitted or written: every message, each
/// where it is (displayed one per line, as a compiler writes them: `file:line:column: message`,
/// or `file: message` for a message about the whole file).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EmitError {
    /// The messages, in source order.
    pub diagnostics: Vec<Diagnostic>,
}

impl EmitError {
    /// One message about the whole file (or about no file).
    pub fn message(message: impl Into<String>) -> Self {
        EmitError {
            diagnostics: vec![Diagnostic {
                file: None,
                at: None,
                message: message.into(),
            }],
        }
    }

    /// Every message of a (combined) `syn` error, at its span's start.
    pub(crate) fn from_syn(e: &syn::Error) -> Self {
        EmitError {
            diagnostics: e
                .into_iter()
                .map(|e| {
                    let start = e.span().start();
                    Diagnostic {
                        file: None,
                        at: Some((start.line, start.column + 1)),
                        message: e.to_string(),
                    }
                })
                .collect(),
        }
    }

    /// The same messages, each in `file` (unless it already names one).
    #[must_use]
    pub fn in_file(mut self, file: &str) -> Self {
        for d in &mut self.diagnostics {
            d.file.get_or_insert_with(|| file.to_string());
        }
        self
    }
}

impl fmt::Display for EmitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, d) in self.diagnostics.iter().enumerate() {
            if i > 0 {
                f.write_str("\n")?;
            }
            d.fmt(f)?;
        }
        Ok(())
    }
}

impl std::error::Error for EmitError {}

/// One emitted controller.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Emitted {
    /// The model's name.
    pub model: String,
    /// The formatted file.
    pub source: String,
}

/// Renders a derived model as a standalone file: the model, its controller and the runtime it
/// calls, with no labc dependency (`labc emit`).
///
/// # Errors
/// [`EmitError`] when the model declares no controller.
pub fn render_standalone(d: &Derived, opts: EmitOptions) -> Result<Emitted, EmitError> {
    let name = d.model.name.to_string();
    let items = emit_model(
        &d.model,
        d.controller.as_ref().map(|c| (&c.plan, &c.program)),
        RenderOptions {
            notes: true,
            standalone: true,
            float: opts.float,
        },
    );
    // Without the standard library the maths `core` lacks is the runtime's `Real` methods.
    let prelude = if opts.no_std {
        quote! {
            #[allow(unused_imports)]
            use labc_rt::Real as _;
        }
    } else {
        TokenStream::new()
    };
    let mut body = crate::source::print_items(quote!(#prelude #items));
    // The runtime is the same text in every file of one platform: rendered once per process.
    body.push_str(runtime_text(opts.no_std));
    let target = if opts.no_std {
        "`core` and the `libm` crate only"
    } else {
        "the standard library only"
    };
    let source = format!(
        "// @generated by labc {} with `labc emit --model {name} {}`.\n\
         // The `{name}` model and its LABC controller in {}, standalone: it uses {target}.\n\
         // Use it as a module (`mod {};`). Do not edit: change the `labc_model!` declaration\n\
         // and emit again.\n\
         #![allow(dead_code, non_snake_case, clippy::all)]\n\n{}",
        env!("CARGO_PKG_VERSION"),
        opts.flags(),
        opts.float.name(),
        module_name(&name),
        spaced_docs(&body),
    );
    Ok(Emitted {
        model: name,
        source,
    })
}

/// `///text` as `/// text` (the macro's doc strings carry no leading space).
fn spaced_docs(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + text.len() / 20);
    for line in text.lines() {
        let trimmed = line.trim_start();
        match trimmed.strip_prefix("///") {
            Some(rest) if !rest.is_empty() && !rest.starts_with(' ') && !rest.starts_with('/') => {
                out.push_str(&line[..line.len() - trimmed.len()]);
                out.push_str("/// ");
                out.push_str(rest);
            }
            _ => out.push_str(line),
        }
        out.push('\n');
    }
    out
}

/// The module name of an emitted model's file: `PioneerKinematic` → `pioneer_kinematic`.
pub fn module_name(name: &str) -> String {
    let mut out = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_uppercase() {
            if i > 0 {
                out.push('_');
            }
            out.extend(c.to_lowercase());
        } else {
            out.push(c);
        }
    }
    out
}

/// The items of a source file, its inner attributes (`//!` docs) left out; a module declared
/// without a body (`mod math;`) is replaced by the items `replace` gives for its name, in a body.
fn file_items(text: &str, replace: &[(&str, TokenStream)]) -> TokenStream {
    let file: syn::File = match syn::parse_file(text) {
        Ok(f) => f,
        Err(e) => panic!("the runtime source does not parse: {e}"),
    };
    let items = file.items.into_iter().map(|item| {
        if let syn::Item::Mod(m) = &item {
            if let (None, Some((_, body))) =
                (&m.content, replace.iter().find(|(name, _)| m.ident == name))
            {
                let ident = &m.ident;
                return quote!(mod #ident { #body });
            }
        }
        quote!(#item)
    });
    quote!(#(#items)*)
}

/// [`runtime_module`] as the file prints it (the text after the model and its controller), for
/// the standard library or for `core` and `libm`: rendered the first time it is asked for.
fn runtime_text(no_std: bool) -> &'static str {
    static TEXT: [OnceLock<String>; 2] = [OnceLock::new(), OnceLock::new()];
    TEXT[usize::from(no_std)].get_or_init(|| crate::source::print_items(runtime_module(no_std)))
}

/// `mod labc_rt { … }`: the runtime functions and solvers (generic over their number type, so
/// the same text serves `f64` and `f32`), the elementary functions they take from the platform
/// (the standard library's, or `libm`'s for `no_std`) and the step error.
fn runtime_module(no_std: bool) -> TokenStream {
    let math = if no_std {
        libm_math()
    } else {
        file_items(labc_core::PORTABLE_MATH_SOURCE, &[])
    };
    let portable = file_items(
        labc_core::PORTABLE_SOURCE,
        &[
            ("math", math),
            (
                "bounded",
                file_items(labc_core::PORTABLE_BOUNDED_SOURCE, &[]),
            ),
            ("solve", file_items(labc_core::PORTABLE_SOLVE_SOURCE, &[])),
        ],
    );
    quote! {
        /// The runtime the controller calls: angle helpers, the extrapolation of decided
        /// references (paper eq. (30)), the checks of gains and parameters, the integrators
        /// (paper eq. (37)), the exact bounded least-squares search, the least-squares and
        /// numeric solves, and the errors.
        #[allow(unused_imports, clippy::all)]
        pub mod labc_rt {
            #portable
            pub use core::option::Option;
            pub use core::result::Result;
        }
    }
}

/// The platform functions of the runtime's number types (`labc_core`'s `portable/math.rs`, for
/// `core` alone): each from `libm` (whose `f32` functions end in `f`), `powi` by repeated
/// squaring.
pub(crate) const LIBM_FUNCTIONS: [(&str, &str); 18] = [
    ("sin", "sin"),
    ("cos", "cos"),
    ("tan", "tan"),
    ("asin", "asin"),
    ("acos", "acos"),
    ("atan", "atan"),
    ("sqrt", "sqrt"),
    ("exp", "exp"),
    ("ln", "log"),
    ("sinh", "sinh"),
    ("cosh", "cosh"),
    ("tanh", "tanh"),
    ("asinh", "asinh"),
    ("atanh", "atanh"),
    ("floor", "floor"),
    ("round", "round"),
    ("atan2", "atan2"),
    ("powf", "pow"),
];

/// The `no_std` module `math` of the portable runtime: [`LIBM_FUNCTIONS`] on `f64` (`m64`) and
/// `f32` (`m32`).
fn libm_math() -> TokenStream {
    let span = proc_macro2::Span::call_site();
    let module = |m: &str, t: &str, suffix: &str| {
        let (m, t) = (Ident::new(m, span), Ident::new(t, span));
        let fns = LIBM_FUNCTIONS.iter().map(|(name, lib)| {
            let (name, lib) = (
                Ident::new(name, span),
                Ident::new(&format!("{lib}{suffix}"), span),
            );
            if matches!(name.to_string().as_str(), "atan2" | "powf") {
                quote!(#[inline] pub fn #name(x: #t, y: #t) -> #t { libm::#lib(x, y) })
            } else {
                quote!(#[inline] pub fn #name(x: #t) -> #t { libm::#lib(x) })
            }
        });
        quote! {
            /// The functions on one floating-point type, from `libm`.
            pub mod #m {
                #(#fns)*
                /// `xⁿ` by repeated squaring.
                #[inline]
                pub fn powi(x: #t, n: i32) -> #t {
                    let mut base = if n < 0 { 1.0 / x } else { x };
                    let mut e = n.unsigned_abs();
                    let mut r = 1.0;
                    while e > 0 {
                        if e & 1 == 1 {
                            r *= base;
                        }
                        base *= base;
                        e >>= 1;
                    }
                    r
                }
            }
        }
    };
    let (m64, m32) = (module("m64", "f64", ""), module("m32", "f32", "f"));
    quote!(#m64 #m32)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The emitted runtime carries the runtime crate's functions and solvers themselves (the
    /// portable text, untouched for either number type), not a copy of its own.
    #[test]
    fn the_standalone_runtime_is_the_portable_text() {
        for no_std in [false, true] {
            let rt = runtime_module(no_std).to_string();
            let portable = file_items(labc_core::PORTABLE_SOURCE, &[]).to_string();
            let marked = ["mod bounded ;", "mod math ;", "mod solve ;"]
                .iter()
                .fold(portable, |t, m| t.replace(m, "\u{0}"));
            for part in marked.split('\u{0}') {
                assert!(rt.contains(part.trim()), "{part}");
            }
            for text in [
                labc_core::PORTABLE_BOUNDED_SOURCE,
                labc_core::PORTABLE_SOLVE_SOURCE,
            ] {
                assert!(rt.contains(&file_items(text, &[]).to_string()));
            }
            for item in [
                "fn least_squares",
                "fn levenberg_marquardt_best",
                "enum SolveFailure",
                "trait Real",
            ] {
                assert_eq!(rt.matches(item).count(), 1, "{item}");
            }
        }
    }

    /// The `no_std` platform module has every function the standard library's has, and no other.
    #[test]
    fn the_libm_module_mirrors_the_standard_one() {
        let names = |text: &str| {
            let mut v: Vec<String> = text
                .split("pub fn ")
                .skip(1)
                .map(|t| t.split('(').next().unwrap_or("").trim().to_string())
                .collect();
            v.sort();
            v.dedup();
            v
        };
        let std_names = names(labc_core::PORTABLE_MATH_SOURCE);
        let libm = names(&libm_math().to_string());
        assert_eq!(std_names, libm);
        assert_eq!(
            std_names.len(),
            LIBM_FUNCTIONS.len() + 1,
            "powi besides the table"
        );
    }

    #[test]
    fn errors_name_the_file() {
        let mut e = EmitError::message("no model");
        e.diagnostics.insert(
            0,
            Diagnostic {
                file: None,
                at: Some((3, 5)),
                message: "bad row".into(),
            },
        );
        assert_eq!(e.to_string(), "3:5: bad row\nno model");
        let e = e.in_file("a.rs");
        assert_eq!(e.to_string(), "a.rs:3:5: bad row\na.rs: no model");
        // A file already named is kept.
        assert_eq!(
            e.in_file("b.rs").to_string(),
            "a.rs:3:5: bad row\na.rs: no model"
        );
    }
}

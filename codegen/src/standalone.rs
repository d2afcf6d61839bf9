//! Standalone controller source (`labc emit`): one model's types and controller rendered from the
//! same controller program as the macro's, with the runtime they call copied into the file's own
//! `labc_rt` module, so the file needs no labc crate. With `no_std` it uses `core` and the
//! `libm` crate alone; with `f32` every computation is in `f32`.
//!
//! The runtime's functions, its least-squares and numeric solves included, are the labc runtime
//! crate's own (`labc_core::portable`, whose text is copied), with the step error and the pivot
//! tolerance (`standalone_rt.rs`). The runtime is generic over its number type
//! ([`labc_core::Real`], whose tolerances are the type's own); `f32` is a rewrite of the
//! controller's rendered tokens and the step error: every `f64` type and literal suffix becomes
//! `f32`.

use crate::emit::{emit_model, RenderOptions};
use crate::{derive, find_models, located, Derived};
use proc_macro2::{Ident, TokenStream, TokenTree};
use quote::quote;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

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

/// Why nothing was emitted: every message, each on a line, with its `line:column` in the model
/// file where there is one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EmitError(pub String);

impl EmitError {
    /// The messages with `file:` before each, as a compiler writes them (`file:line:column:
    /// message`, or `file: message` for a message about the whole file).
    pub fn in_file(&self, file: &str) -> String {
        self.0
            .lines()
            .map(|l| {
                let located = l
                    .split_once(':')
                    .is_some_and(|(a, _)| !a.is_empty() && a.bytes().all(|b| b.is_ascii_digit()));
                if located {
                    format!("{file}:{l}")
                } else {
                    format!("{file}: {l}")
                }
            })
            .collect::<Vec<_>>()
            .join("\n")
    }
}

impl fmt::Display for EmitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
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

/// The model name of a `labc_model!` body (`struct Name;`), before it is checked.
fn declared_name(tokens: &TokenStream) -> Option<String> {
    let mut it = tokens.clone().into_iter();
    while let Some(t) = it.next() {
        if let TokenTree::Ident(id) = &t {
            if id == "struct" {
                if let Some(TokenTree::Ident(name)) = it.next() {
                    return Some(name.to_string());
                }
            }
        }
    }
    None
}

/// Emits one model of a Rust source file as a standalone file: `model` names it, and may be left
/// out when the file declares exactly one.
///
/// # Errors
/// [`EmitError`] when the file does not parse, declares no model, several and `model` is not
/// given, none of that name, or the model is rejected (its messages with `line:column`).
pub fn emit(source: &str, model: Option<&str>, opts: EmitOptions) -> Result<Emitted, EmitError> {
    let d = derive_source(source, model)?;
    emit_derived(&d, opts)
}

/// Parses a Rust source file and derives one of its models: `model` names it, and may be left
/// out when the file declares exactly one.
///
/// # Errors
/// [`EmitError`] when the file does not parse, declares no model, several and `model` is not
/// given, none of that name, or the model is rejected (its messages with `line:column`).
pub fn derive_source(source: &str, model: Option<&str>) -> Result<Derived, EmitError> {
    let bodies = find_models(source).map_err(EmitError)?;
    if bodies.is_empty() {
        return Err(EmitError("no `labc_model!` invocation found".into()));
    }
    let names: Vec<String> = bodies
        .iter()
        .map(|b| declared_name(b).unwrap_or_else(|| "?".into()))
        .collect();
    if let Some((k, n)) = names
        .iter()
        .enumerate()
        .find(|(k, n)| *n != "?" && names[..*k].contains(n))
    {
        return Err(EmitError(format!(
            "the file declares two models named `{n}` (the {} and the {} `labc_model!`): give each its own name",
            ordinal(names.iter().position(|m| m == n).unwrap_or(0) + 1),
            ordinal(k + 1)
        )));
    }
    let index = match model {
        Some(m) => names.iter().position(|n| n == m).ok_or_else(|| {
            EmitError(format!(
                "no model named `{m}`; the file declares {}",
                quoted(&names)
            ))
        })?,
        None if bodies.len() == 1 => 0,
        None => {
            return Err(EmitError(format!(
                "the file declares several models ({}); choose one with --model",
                quoted(&names)
            )))
        }
    };
    derive(bodies[index].clone()).map_err(|e| EmitError(located(&e)))
}

/// `1st`, `2nd`, `3rd`, `4th`, …
fn ordinal(n: usize) -> String {
    let suffix = match (n % 10, n % 100) {
        (1, r) if r != 11 => "st",
        (2, r) if r != 12 => "nd",
        (3, r) if r != 13 => "rd",
        _ => "th",
    };
    format!("{n}{suffix}")
}

fn emit_derived(d: &Derived, opts: EmitOptions) -> Result<Emitted, EmitError> {
    let name = d.model.name.to_string();
    let mut items = emit_model(
        &d.model,
        d.controller.as_ref().map(|c| (&c.plan, &c.program)),
        RenderOptions {
            notes: true,
            standalone: true,
            float: opts.float,
        },
    );
    items.extend(runtime_module(opts));
    // Without the standard library the maths `core` lacks is the runtime's `Real` methods.
    let prelude = if opts.no_std {
        quote! {
            #[allow(unused_imports)]
            use labc_rt::Real as _;
        }
    } else {
        TokenStream::new()
    };
    let file: syn::File = match syn::parse2(quote!(#prelude #items)) {
        Ok(f) => f,
        Err(e) => panic!("labc generated tokens that are not a Rust file: {e}"),
    };
    let body = crate::source::notes_to_comments(&prettyplease::unparse(&file));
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

/// [`emit`] for build scripts: reads `input`, emits, and writes `output` only when its content
/// changes (so a build that depends on it is not redone for nothing). Returns whether it wrote.
/// The file is written whole (to a temporary file beside it, then renamed) or not at all.
///
/// # Errors
/// [`EmitError`] with `input:line:column` messages, or the I/O error with its path.
pub fn emit_file(
    input: &Path,
    output: &Path,
    model: Option<&str>,
    opts: EmitOptions,
) -> Result<bool, EmitError> {
    let shown = input.display().to_string();
    let text = std::fs::read_to_string(input)
        .map_err(|e| EmitError(format!("{shown}: cannot read: {e}")))?;
    let emitted = emit(&text, model, opts).map_err(|e| EmitError(e.in_file(&shown)))?;
    write_if_changed(output, &emitted.source)
}

/// Writes `text` to `path` unless it already holds exactly that, through a temporary file in the
/// same folder renamed over it (nothing half-written). Returns whether it wrote.
///
/// # Errors
/// [`EmitError`] naming the path when it cannot be written.
pub fn write_if_changed(path: &Path, text: &str) -> Result<bool, EmitError> {
    if std::fs::read_to_string(path).is_ok_and(|old| old == text) {
        return Ok(false);
    }
    labc_core::csv_io::write_atomic(path, text.as_bytes()).map_err(|e| EmitError(e.0))?;
    Ok(true)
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

fn quoted(names: &[String]) -> String {
    names
        .iter()
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ")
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

/// `mod labc_rt { … }`: the runtime functions and solvers (generic over their number type, so
/// the same text serves `f64` and `f32`), the elementary functions they take from the platform
/// (the standard library's, or `libm`'s for `no_std`), the step error and the pivot tolerance.
fn runtime_module(opts: EmitOptions) -> TokenStream {
    let math = if opts.no_std {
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
    let solvers = file_items(include_str!("standalone_rt.rs"), &[]);
    quote! {
        /// The runtime the controller calls: angle helpers, the extrapolation of decided
        /// references (paper eq. (30)), the checks of gains and parameters, the integrators
        /// (paper eq. (37)), the exact bounded least-squares search, the least-squares and
        /// numeric solves, and the errors.
        #[allow(unused_imports, clippy::all)]
        pub mod labc_rt {
            #portable
            #solvers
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
        for float in [Float::F64, Float::F32] {
            for no_std in [false, true] {
                let rt = runtime_module(EmitOptions { float, no_std }).to_string();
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
        let e = EmitError("3:5: bad row\nno model".into());
        assert_eq!(e.in_file("a.rs"), "a.rs:3:5: bad row\na.rs: no model");
    }
}

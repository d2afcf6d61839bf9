//! The entry points over source text and files: find the `labc_model!` declarations, derive
//! them, and hand the result to a renderer ([`crate::source`], [`crate::standalone`]). The
//! renderers themselves take what was derived and never derive.

use crate::source::{render_source, SourceError};
use crate::standalone::{render_standalone, EmitError, EmitOptions, Emitted};
use crate::{derive, find_models, Derived};
use proc_macro2::{TokenStream, TokenTree};
use std::path::Path;

/// Renders every `labc_model!` of a Rust source file (also inside inline modules) as one formatted
/// Rust file: the model types and their controllers, exactly as the macro generates them, with
/// the derivation as comments next to the statements it produced.
///
/// # Errors
/// [`SourceError`] with `line:column` messages when the file does not parse, holds no model, or
/// a model is rejected.
pub fn generate_source(source: &str) -> Result<String, SourceError> {
    let models = find_models(source)?;
    if models.is_empty() {
        return Err(SourceError::message("no `labc_model!` invocation found"));
    }
    let derived = models
        .into_iter()
        .map(|tokens| derive(tokens).map_err(|e| SourceError::from_syn(&e)))
        .collect::<Result<Vec<Derived>, SourceError>>()?;
    Ok(render_source(&derived))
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
    render_standalone(&d, opts)
}

/// Parses a Rust source file and derives one of its models: `model` names it, and may be left
/// out when the file declares exactly one.
///
/// # Errors
/// [`EmitError`] when the file does not parse, declares no model, several and `model` is not
/// given, none of that name, or the model is rejected (its messages with `line:column`).
pub fn derive_source(source: &str, model: Option<&str>) -> Result<Derived, EmitError> {
    let bodies = find_models(source)?;
    if bodies.is_empty() {
        return Err(EmitError::message("no `labc_model!` invocation found"));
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
        return Err(EmitError::message(format!(
            "the file declares two models named `{n}` (the {} and the {} `labc_model!`): give each its own name",
            ordinal(names.iter().position(|m| m == n).unwrap_or(0) + 1),
            ordinal(k + 1)
        )));
    }
    let index = match model {
        Some(m) => names.iter().position(|n| n == m).ok_or_else(|| {
            EmitError::message(format!(
                "no model named `{m}`; the file declares {}",
                quoted(&names)
            ))
        })?,
        None if bodies.len() == 1 => 0,
        None => {
            return Err(EmitError::message(format!(
                "the file declares several models ({}); choose one with --model",
                quoted(&names)
            )))
        }
    };
    derive(bodies[index].clone()).map_err(|e| EmitError::from_syn(&e))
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

/// Names in backticks, comma-separated.
fn quoted(names: &[String]) -> String {
    names
        .iter()
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ")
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
        .map_err(|e| EmitError::message(format!("cannot read: {e}")).in_file(&shown))?;
    let emitted = emit(&text, model, opts).map_err(|e| e.in_file(&shown))?;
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
    labc_core::csv_io::write_atomic(path, text.as_bytes()).map_err(|e| EmitError::message(e.0))?;
    Ok(true)
}

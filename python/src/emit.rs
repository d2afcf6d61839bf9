//! `labc.emit` and `labc.emit_files`: a declaration as standalone Rust or C99 source.

use crate::convert::declaration_error;
use crate::guard;
use labc::codegen::{Derived, EmitError, EmitOptions, Float};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::collections::BTreeMap;

/// The files of one emission, by name.
type Files = BTreeMap<String, String>;

/// Derives `source`'s model once and renders it: `{"<stem>.rs": …}` for Rust, `{"<stem>.c": …,
/// "<stem>.h": …}` for C, where `stem` defaults to the C prefix (the model's name in snake case)
/// and `header` (C) names the header the `.c` file includes (default `<stem>.h`).
#[allow(clippy::too_many_arguments)]
fn render(
    source: &str,
    model: Option<&str>,
    lang: &str,
    float: &str,
    no_std: bool,
    prefix: Option<&str>,
    stem: Option<&str>,
    header: Option<&str>,
) -> PyResult<Files> {
    let float = float
        .parse::<Float>()
        .map_err(|e| PyValueError::new_err(format!("`float`: {e}")))?;
    let rust = match lang {
        "rust" => true,
        "c" => false,
        other => {
            return Err(PyValueError::new_err(format!(
                "`lang`: `{other}` is not \"rust\" or \"c\""
            )))
        }
    };
    if rust && (prefix.is_some() || header.is_some()) {
        return Err(PyValueError::new_err(
            "`prefix` and `header` are C options (lang=\"c\")",
        ));
    }
    if !rust && no_std {
        return Err(PyValueError::new_err(
            "`no_std` is a Rust option: C output uses only <math.h>, <stdint.h>, <stdbool.h> and <stddef.h>",
        ));
    }
    let shown = |e: EmitError| declaration_error(&e.in_file("<string>"));
    let d: Derived = labc::codegen::derive_source(source, model).map_err(shown)?;
    let stem = stem.map_or_else(
        || {
            prefix.map_or_else(
                || labc::codegen::c::snake(&d.model.name.to_string()),
                str::to_string,
            )
        },
        str::to_string,
    );
    let mut out = Files::new();
    if rust {
        let e =
            labc::codegen::render_standalone(&d, EmitOptions { float, no_std }).map_err(shown)?;
        out.insert(format!("{stem}.rs"), e.source);
    } else {
        let header = header.map_or_else(|| format!("{stem}.h"), str::to_string);
        let f = labc::codegen::c::render_c(&d, float, &header, prefix).map_err(shown)?;
        out.insert(format!("{stem}.c"), f.source);
        out.insert(header, f.header);
    }
    Ok(out)
}

/// The declaration `source` (a Rust file's text) as one standalone source file, as `labc emit`
/// writes it: `lang="rust"` (std, or `no_std=True` with `libm`; `float="f64"` or `"f32"`) or
/// `lang="c"` (the `.c` file, which includes its header by `header`, default
/// `<prefix>.h`; `emit_files` gives both). `model` picks one model when the text declares
/// several; `prefix` names the C functions (default the model's name in snake case).
#[pyfunction]
#[pyo3(signature = (source, model = None, lang = "rust", float = "f64", no_std = false,
    prefix = None, header = None))]
pub fn emit(
    source: &str,
    model: Option<&str>,
    lang: &str,
    float: &str,
    no_std: bool,
    prefix: Option<&str>,
    header: Option<&str>,
) -> PyResult<String> {
    guard(|| {
        let files = render(source, model, lang, float, no_std, prefix, None, header)?;
        let ext = if lang == "c" { ".c" } else { ".rs" };
        Ok(files
            .into_iter()
            .find_map(|(name, text)| name.ends_with(ext).then_some(text))
            .expect("a rendering has its source file"))
    })
}

/// Every file `labc emit` writes for `source`, by file name: `{"<stem>.rs": …}` for Rust,
/// `{"<stem>.c": …, "<stem>.h": …}` for C (the `.c` file includes `<stem>.h`). `stem` defaults
/// to the prefix (the model's name in snake case).
#[pyfunction]
#[pyo3(signature = (source, model = None, lang = "rust", float = "f64", no_std = false,
    prefix = None, stem = None))]
pub fn emit_files(
    source: &str,
    model: Option<&str>,
    lang: &str,
    float: &str,
    no_std: bool,
    prefix: Option<&str>,
    stem: Option<&str>,
) -> PyResult<Files> {
    guard(|| render(source, model, lang, float, no_std, prefix, stem, None))
}

//! `labc.emit` and `labc.emit_files`: a declaration as standalone Rust or C99 source.

use crate::convert::declaration_error;
use crate::guard;
use labc::codegen::{EmitOptions, Float};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::collections::BTreeMap;

fn float_of(name: &str) -> PyResult<Float> {
    name.parse::<Float>()
        .map_err(|e| PyValueError::new_err(format!("`float`: {e}")))
}

/// The C files of `source`'s model with the header named `header`.
fn c_files(
    source: &str,
    model: Option<&str>,
    float: &str,
    no_std: bool,
    prefix: Option<&str>,
    header: &str,
) -> PyResult<labc::codegen::c::CFiles> {
    if no_std {
        return Err(PyValueError::new_err(
            "`no_std` is a Rust option: C output uses only <math.h>, <stdint.h>, <stdbool.h> and <stddef.h>",
        ));
    }
    labc::codegen::c::emit_c(source, model, float_of(float)?, header, prefix)
        .map_err(|e| declaration_error(&e.in_file("<string>")))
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
    guard(|| match lang {
        "rust" => {
            if prefix.is_some() || header.is_some() {
                return Err(PyValueError::new_err(
                    "`prefix` and `header` are C options (lang=\"c\")",
                ));
            }
            let opts = EmitOptions {
                float: float_of(float)?,
                no_std,
            };
            labc::codegen::emit(source, model, opts)
                .map(|e| e.source)
                .map_err(|e| declaration_error(&e.in_file("<string>")))
        }
        "c" => {
            let name = header_name(source, model, prefix, header)?;
            Ok(c_files(source, model, float, no_std, prefix, &name)?.source)
        }
        other => Err(PyValueError::new_err(format!(
            "`lang`: `{other}` is not \"rust\" or \"c\""
        ))),
    })
}

/// The header's name: given, or the prefix's (the model's snake-case name by default).
fn header_name(
    source: &str,
    model: Option<&str>,
    prefix: Option<&str>,
    header: Option<&str>,
) -> PyResult<String> {
    if let Some(h) = header {
        return Ok(h.to_string());
    }
    if let Some(p) = prefix {
        return Ok(format!("{p}.h"));
    }
    let d = labc::codegen::derive_source(source, model)
        .map_err(|e| declaration_error(&e.in_file("<string>")))?;
    Ok(format!(
        "{}.h",
        labc::codegen::standalone::module_name(&d.model.name.to_string())
    ))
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
) -> PyResult<BTreeMap<String, String>> {
    guard(|| {
        let stem = match stem {
            Some(s) => s.to_string(),
            None => header_name(source, model, prefix, None)?
                .trim_end_matches(".h")
                .to_string(),
        };
        let mut out = BTreeMap::new();
        match lang {
            "c" => {
                let f = c_files(source, model, float, no_std, prefix, &format!("{stem}.h"))?;
                out.insert(format!("{stem}.c"), f.source);
                out.insert(format!("{stem}.h"), f.header);
            }
            _ => {
                out.insert(
                    format!("{stem}.rs"),
                    emit(source, model, lang, float, no_std, prefix, None)?,
                );
            }
        }
        Ok(out)
    })
}

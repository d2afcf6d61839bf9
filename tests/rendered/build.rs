//! Renders every `labc_model!` of labc-models, the root tests and the examples twice: as the macro
//! invocation itself and as `labc_codegen::generate_source` output, each in a module of its own,
//! plus one test per model that compares the two on random inputs.

use quote::{format_ident, quote};
use std::fmt::Write;
use std::path::{Path, PathBuf};

fn sources(root: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for dir in ["labc-models/src", "tests/it", "examples"] {
        let Ok(entries) = std::fs::read_dir(root.join(dir)) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "rs") {
                files.push(p);
            }
        }
    }
    files.sort();
    files
}

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let root = manifest.join("../..");
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    let mut models = String::new();
    let mut checks = String::new();
    for (f, path) in sources(&root).iter().enumerate() {
        println!("cargo:rerun-if-changed={}", path.display());
        let text = std::fs::read_to_string(path).unwrap();
        let bodies = labc_codegen::find_models(&text).unwrap();
        if bodies.is_empty() {
            continue;
        }
        let module = format_ident!("m{f}");
        let source = labc_codegen::generate_source(&text)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let macros: Vec<_> = bodies
            .iter()
            .map(|b| quote!(labc::labc_model! { #b }))
            .collect();
        let file_doc = format!(
            "Models of `{}`.",
            path.strip_prefix(&root).unwrap().display()
        );
        writeln!(
            models,
            "#[doc = {file_doc:?}]\npub mod {module} {{\n/// As the macro expands them.\npub mod by_macro {{\n{}\n}}\n/// As `generate_source` renders them.\npub mod by_source {{\n{source}\n}}\n}}",
            quote!(#(#macros)*)
        )
        .unwrap();
        for (k, body) in bodies.into_iter().enumerate() {
            let d = labc_codegen::derive(body).unwrap();
            let m = &d.model;
            let name = &m.name;
            let params = &m.params;
            let np = params.len();
            let (nx, nu) = (m.states.len(), m.inputs.len());
            let test = format_ident!("{module}_{k}_{}", name.to_string().to_lowercase());
            let seed = (f * 100 + k) as u64 + 1;
            let controller = d.controller.as_ref().map(|_| {
                let nt = m.design.as_ref().unwrap().tracked.len();
                let ctrl = format_ident!("{name}Controller");
                let gains = format_ident!("{name}Gains");
                quote! {
                    for (k, order) in [(0.6, labc::Extrapolation::Second), (0.3, labc::Extrapolation::First)] {
                        let mut a = crate::#module::by_macro::#ctrl::new(ma, crate::#module::by_macro::#gains::uniform(k), 0.1, order).unwrap();
                        let mut b = crate::#module::by_source::#ctrl::new(mb, crate::#module::by_source::#gains::uniform(k), 0.1, order).unwrap();
                        crate::same_controller(&mut a, &mut b, #nx, #nt, #nu, &mut rng);
                    }
                    let mut a = crate::#module::by_macro::#ctrl::new(ma, crate::#module::by_macro::#gains::uniform(0.5), 0.1, labc::Extrapolation::Second).unwrap();
                    crate::robust(&mut a, #nx, #nt, #nu, &mut rng);
                }
            });
            let idx: Vec<usize> = (0..np).collect();
            writeln!(
                checks,
                "{}",
                quote! {
                    #[test]
                    #[allow(unused_variables)]
                    fn #test() {
                        let mut rng = crate::Lcg(#seed);
                        let p: [f64; #np] = ::core::array::from_fn(|_| 0.5 + rng.unit().abs());
                        let ma = crate::#module::by_macro::#name { #(#params: p[#idx]),* };
                        let mb = crate::#module::by_source::#name { #(#params: p[#idx]),* };
                        crate::same_model(&ma, &mb, #nx, #nu, &mut rng);
                        #controller
                    }
                }
            )
            .unwrap();
        }
    }
    std::fs::write(out.join("models.rs"), models).unwrap();
    std::fs::write(out.join("checks.rs"), checks).unwrap();
}

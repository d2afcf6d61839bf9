//! Emits every controller of labc-models with `--no-std`, in f64 and f32, into `OUT_DIR`, and a
//! `modules.rs` that declares them (`double::pioneer_kinematic` (f64), `single::pioneer_kinematic` (f32), …).

use labc_codegen::standalone::module_name;
use labc_codegen::{emit, EmitOptions, Float};
use std::fmt::Write;
use std::path::PathBuf;

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let models = manifest.join("../../labc-models/src");
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    let mut files: Vec<PathBuf> = std::fs::read_dir(&models)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "rs"))
        .collect();
    files.sort();
    let mut decls = String::new();
    for (float, module) in [(Float::F64, "double"), (Float::F32, "single")] {
        writeln!(
            decls,
            "/// The controllers in {}.\npub mod {module} {{",
            float.name()
        )
        .unwrap();
        for path in &files {
            println!("cargo:rerun-if-changed={}", path.display());
            let text = std::fs::read_to_string(path).unwrap();
            for body in labc_codegen::find_models(&text).unwrap() {
                let d = labc_codegen::derive(body).unwrap();
                if d.controller.is_none() {
                    continue;
                }
                let name = d.model.name.to_string();
                let opts = EmitOptions {
                    float,
                    no_std: true,
                };
                let e = emit(&text, Some(&name), opts).unwrap();
                let file = out.join(format!("{}_{module}.rs", module_name(&name)));
                std::fs::write(&file, e.source).unwrap();
                writeln!(
                    decls,
                    "    #[path = {:?}]\n    pub mod {};",
                    file.display().to_string(),
                    module_name(&name)
                )
                .unwrap();
            }
        }
        decls.push_str("}\n");
    }
    std::fs::write(out.join("modules.rs"), decls).unwrap();
}

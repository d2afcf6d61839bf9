//! Emits every controller of labc-models, the root tests and the examples with `--no-std`, in f64
//! and f32, into `OUT_DIR`, and a `modules.rs` that declares them (`double::pioneer_kinematic`
//! (f64), `single::pioneer_kinematic` (f32), `double::tests_first_sample_trailer`, …).

// The runtime each emitted file carries is compiled once (see the module).
#[path = "../emitted/shared_runtime.rs"]
mod shared_runtime;

use labc_codegen::standalone::module_name;
use labc_codegen::{render_standalone, EmitOptions, Float};
use shared_runtime::Runtimes;
use std::fmt::Write;
use std::path::PathBuf;

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let root = manifest.join("../..");
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    // (file, prefix of its modules): labc-models by model name alone, the plants of the root
    // tests (`tests/it`) and the examples by `<dir>_<file>_<model>` (as `labc-emitted-check` names them).
    let mut files: Vec<(PathBuf, String)> = Vec::new();
    for dir in ["labc-models/src", "tests/it", "examples"] {
        let mut here: Vec<PathBuf> = std::fs::read_dir(root.join(dir))
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "rs"))
            .collect();
        here.sort();
        for path in here {
            let prefix = if dir == "labc-models/src" {
                String::new()
            } else {
                let stem = path.file_stem().unwrap().to_string_lossy();
                let dir = dir.split('/').next().unwrap_or(dir);
                format!("{dir}_{stem}_")
            };
            files.push((path, prefix));
        }
    }
    // Each model is derived once and rendered in both floats.
    let mut derived = Vec::new();
    for (path, prefix) in &files {
        println!("cargo:rerun-if-changed={}", path.display());
        let text = std::fs::read_to_string(path).unwrap();
        for body in labc_codegen::find_models(&text).unwrap() {
            let d = labc_codegen::derive(body).unwrap();
            if d.controller.is_some() {
                let snake = format!("{prefix}{}", module_name(&d.model.name.to_string()));
                derived.push((snake, d));
            }
        }
    }
    let mut decls = String::new();
    let mut runtimes = Runtimes::default();
    for (float, module) in [(Float::F64, "double"), (Float::F32, "single")] {
        writeln!(
            decls,
            "/// The controllers in {}.\npub mod {module} {{",
            float.name()
        )
        .unwrap();
        for (snake, d) in &derived {
            let opts = EmitOptions {
                float,
                no_std: true,
            };
            let e = render_standalone(d, opts).unwrap();
            let file = out.join(format!("{snake}_{module}.rs"));
            runtimes.split(&e.source, &file, "crate");
            writeln!(
                decls,
                "    #[path = {:?}]\n    pub mod {};",
                file.display().to_string(),
                snake
            )
            .unwrap();
        }
        decls.push_str("}\n");
    }
    decls.push_str(&runtimes.declarations(&out));
    std::fs::write(out.join("modules.rs"), decls).unwrap();
}

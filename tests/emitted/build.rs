//! Declares every emitted controller and the macro's expansion of the same declaration, and
//! writes for each pair an adapter to `labc::Controller` and an entry of `CONTROLLERS`:
//!
//! - labc-models: the golden files (`tests/golden`, std f64), std f32 emitted here, and the
//!   `no_std` f64 and f32 builds of `labc-emitted-nostd`;
//! - every model with a controller in the root tests and the examples: std f64 emitted here and
//!   the `no_std` f64 build of `labc-emitted-nostd` (plants declared outside labc-models,
//!   round-tripped).

mod build_c;
mod shared_runtime;

use labc_codegen::standalone::module_name;
use labc_codegen::{render_standalone, Derived, EmitOptions, Float};
use proc_macro2::TokenStream;
use quote::{format_ident, quote};
use shared_runtime::Runtimes;
use std::fmt::Write;
use std::path::{Path, PathBuf};

fn sources(root: &Path, dir: &str) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root.join(dir))
        .map(|d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "rs"))
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    files
}

/// Renders the derived model `d` as `labc emit` does into `out/<module>.rs` (its runtime shared
/// through `runtimes`), declares it in `decls`, and returns its path.
fn declare(
    decls: &mut String,
    runtimes: &mut Runtimes,
    out: &Path,
    d: &Derived,
    opts: EmitOptions,
    module: &str,
) -> TokenStream {
    let e = render_standalone(d, opts).unwrap();
    let file = out.join(format!("{module}.rs"));
    runtimes.split(&e.source, &file, "crate::emitted");
    writeln!(
        decls,
        "#[path = {:?}]\npub mod {module};",
        file.display().to_string()
    )
    .unwrap();
    let m = format_ident!("{module}");
    quote!(crate::emitted::#m)
}

struct Pair {
    /// The emitted module's path and its float type.
    path: TokenStream,
    float: Float,
    variant: &'static str,
}

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let root = manifest.join("../..");
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    let mut decls = String::new();
    let mut runtimes = Runtimes::default();
    let mut items = TokenStream::new();
    let mut entries = Vec::new();
    let c_dir = out.join("c");
    std::fs::create_dir_all(&c_dir).unwrap();
    let mut c_models = Vec::new();
    let mut c_refused = Vec::new();
    let mut c_double = Vec::new();
    let mut files: Vec<(PathBuf, bool)> = sources(&root, "labc-models/src")
        .into_iter()
        .map(|p| (p, true))
        .collect();
    files.extend(sources(&root, "tests/it").into_iter().map(|p| (p, false)));
    files.extend(sources(&root, "examples").into_iter().map(|p| (p, false)));
    for (f, (file, from_models)) in files.iter().enumerate() {
        println!("cargo:rerun-if-changed={}", file.display());
        let text = std::fs::read_to_string(file).unwrap();
        let bodies = labc_codegen::find_models(&text).unwrap();
        if bodies.is_empty() {
            continue;
        }
        let shown = file.strip_prefix(&root).unwrap().display().to_string();
        let by_macro = format_ident!("m{f}");
        let macros: Vec<_> = bodies
            .iter()
            .map(|b| quote!(labc::labc_model! { #b }))
            .collect();
        items.extend(quote! {
            #[doc = #shown]
            pub mod #by_macro { #(#macros)* }
        });
        for body in bodies {
            let d = labc_codegen::derive(body).unwrap();
            let Some(c) = &d.controller else { continue };
            let name = d.model.name.to_string();
            let snake = module_name(&name);
            let mut pairs = Vec::new();
            if *from_models {
                let golden = root.join("tests/golden").join(format!("{snake}.rs"));
                println!("cargo:rerun-if-changed={}", golden.display());
                let module = format!("golden_{snake}");
                let file = out.join(format!("{module}.rs"));
                let text = std::fs::read_to_string(&golden).unwrap();
                runtimes.split(&text, &file, "crate::emitted");
                writeln!(
                    decls,
                    "#[path = {:?}]\npub mod {module};",
                    file.display().to_string()
                )
                .unwrap();
                let m = format_ident!("{module}");
                pairs.push(Pair {
                    path: quote!(crate::emitted::#m),
                    float: Float::F64,
                    variant: "std f64 (golden)",
                });
                let opts = EmitOptions {
                    float: Float::F32,
                    no_std: false,
                };
                let path = declare(
                    &mut decls,
                    &mut runtimes,
                    &out,
                    &d,
                    opts,
                    &format!("f32_{snake}"),
                );
                pairs.push(Pair {
                    path,
                    float: Float::F32,
                    variant: "std f32",
                });
                let s = format_ident!("{snake}");
                pairs.push(Pair {
                    path: quote!(labc_emitted_nostd::double::#s),
                    float: Float::F64,
                    variant: "no_std f64",
                });
                pairs.push(Pair {
                    path: quote!(labc_emitted_nostd::single::#s),
                    float: Float::F32,
                    variant: "no_std f32",
                });
            } else {
                // `labc-emitted-nostd` names the plants of the tests and the examples
                // `<dir>_<file>_<model>`.
                let dir = if shown.starts_with("tests") {
                    "tests"
                } else {
                    "examples"
                };
                let stem = file.file_stem().unwrap().to_string_lossy();
                let nostd = format!("{dir}_{stem}_{snake}");
                let module = format!("m{f}_{snake}");
                let path = declare(
                    &mut decls,
                    &mut runtimes,
                    &out,
                    &d,
                    EmitOptions::default(),
                    &module,
                );
                pairs.push(Pair {
                    path,
                    float: Float::F64,
                    variant: "std f64",
                });
                let s = format_ident!("{nostd}");
                pairs.push(Pair {
                    path: quote!(labc_emitted_nostd::double::#s),
                    float: Float::F64,
                    variant: "no_std f64",
                });
            }
            let m = &d.model;
            let ident = &m.name;
            let ctrl = format_ident!("{name}Controller");
            let gains = format_ident!("{name}Gains");
            let integral_gains = format_ident!("{name}IntegralGains");
            let params = &m.params;
            let idx: Vec<usize> = (0..params.len()).collect();
            let (nx, nu) = (m.states.len(), m.inputs.len());
            let nt = m.design.as_ref().unwrap().tracked.len();
            let nd = c.program.memory.len();
            let p = &c.program;
            let (continuous, accel) = (p.continuous(), p.reads_accelerations());
            let applied = p.remembers_command() || !p.integrators.is_empty();
            let integral = !p.integrators.is_empty();
            let set_integral = |f: &TokenStream, path: &TokenStream| {
                integral.then(|| {
                    quote! {
                        if ki != 0.0 {
                            c.set_integral(#path::#integral_gains::uniform(ki as #f, 0.5 as #f)).unwrap();
                        }
                    }
                })
            };
            let mpath = quote!(crate::by_macro::#by_macro);
            let f64t = quote!(f64);
            let macro_integral = set_integral(&f64t, &mpath);
            let model_doc = format!("{shown}: {name}");
            let plant_fn = format_ident!("plant_{f}_{snake}");
            let macro_fn = format_ident!("by_macro_{f}_{snake}");
            items.extend(quote! {
                #[doc = #model_doc]
                #[allow(unused_variables)]
                pub fn #plant_fn(p: &[f64]) -> Box<dyn labc::Model> {
                    Box::new(#mpath::#ident { #(#params: p[#idx]),* })
                }
                #[doc = #model_doc]
                #[allow(unused_variables, unused_mut)]
                pub fn #macro_fn(p: &[f64], k: &[f64], period: f64, ki: f64) -> Box<dyn labc::Controller> {
                    let model = #mpath::#ident { #(#params: p[#idx]),* };
                    let gains = if k.len() == 1 {
                        #mpath::#gains::uniform(k[0])
                    } else {
                        #mpath::#gains::from_array(::core::array::from_fn(|i| k[i]))
                    };
                    let mut c = #mpath::#ctrl::new(model, gains, period, #mpath::#ctrl::DEFAULT_EXTRAPOLATION).unwrap();
                    #macro_integral
                    Box::new(c)
                }
            });
            // One entry of `CONTROLLERS`: this model's macro controller beside `emitted`.
            let entry = |variant: &str,
                         single: bool,
                         emitted: &proc_macro2::Ident,
                         bounded: TokenStream,
                         within: TokenStream| {
                quote! {
                    crate::Entry {
                        source: #shown,
                        model: #name,
                        variant: #variant,
                        single: #single,
                        from_models: #from_models,
                        dims: (#nx, #nt, #nu),
                        continuous: #continuous,
                        plant: crate::by_macro::#plant_fn,
                        by_macro: crate::by_macro::#macro_fn,
                        emitted: crate::by_macro::#emitted,
                        bounded: #bounded,
                        within: #within,
                        decided: #nd,
                    }
                }
            };
            for (v, pair) in pairs.iter().enumerate() {
                let (path, ft) = (
                    &pair.path,
                    match pair.float {
                        Float::F64 => quote!(f64),
                        Float::F32 => quote!(f32),
                    },
                );
                let emitted_fn = format_ident!("emitted_{f}_{snake}_{v}");
                let emitted_integral = set_integral(&ft, path);
                let second_field = if continuous {
                    quote!(rate)
                } else {
                    quote!(next)
                };
                let (accel_let, accel_arg) = if accel {
                    (
                        quote!(let accel: [#ft; #nt] = ::core::array::from_fn(|i| input.reference.accel[i] as #ft);),
                        quote!(&accel,),
                    )
                } else if p.ahead() > 0 {
                    let na = p.ahead();
                    (
                        quote! {
                            let ahead64: [[f64; #nt]; #na] = labc::core::model::reference_ahead::<#nt, #na>(&input.reference, self.0.period() as f64);
                            let ahead: [[#ft; #nt]; #na] = ::core::array::from_fn(|k| ::core::array::from_fn(|i| ahead64[k][i] as #ft));
                        },
                        quote!(&ahead,),
                    )
                } else {
                    (TokenStream::new(), TokenStream::new())
                };
                let preview = p.preview();
                let applied_fn = applied.then(|| {
                    quote! {
                        fn applied(&mut self, u: &[f64]) {
                            let a: [#ft; #nu] = ::core::array::from_fn(|j| u[j] as #ft);
                            self.0.applied(&a);
                        }
                    }
                });
                items.extend(quote! {
                    impl labc::Controller for crate::Adapter<#path::#ctrl> {
                        fn state_names(&self) -> &'static [&'static str] { &#path::#ctrl::STATE_NAMES }
                        fn input_names(&self) -> &'static [&'static str] { &#path::#ctrl::INPUT_NAMES }
                        fn tracked_names(&self) -> &'static [&'static str] { &#path::#ctrl::TRACKED_NAMES }
                        fn period(&self) -> f64 { self.0.period() as f64 }
                        fn reset(&mut self) { self.0.reset() }
                        fn preview(&self) -> usize { #preview }
                        #applied_fn
                        fn step(&mut self, input: &labc::StepInput<'_>, command: &mut [f64]) -> Result<(), labc::ControlError> {
                            let x: [#ft; #nx] = ::core::array::from_fn(|i| input.state[i] as #ft);
                            let now: [#ft; #nt] = ::core::array::from_fn(|i| input.reference.now[i] as #ft);
                            let second: [#ft; #nt] = ::core::array::from_fn(|i| input.reference.#second_field[i] as #ft);
                            #accel_let
                            let measured: [Option<#ft>; #nu] = ::core::array::from_fn(|j| input.measured_inputs.get(j).copied().flatten().map(|v| v as #ft));
                            match self.0.step_measured(&x, &now, &second, #accel_arg &measured) {
                                Ok(u) => {
                                    for (c, v) in command.iter_mut().zip(u) {
                                        *c = v as f64;
                                    }
                                    Ok(())
                                }
                                Err(e) => Err(crate::step_error(&format!("{e}")).into()),
                            }
                        }
                    }
                    #[doc = #model_doc]
                    #[allow(unused_variables, unused_mut)]
                    pub fn #emitted_fn(p: &[f64], k: &[f64], period: f64, ki: f64) -> Box<dyn labc::Controller> {
                        let model = #path::#ident { #(#params: p[#idx] as #ft),* };
                        let gains = if k.len() == 1 {
                            #path::#gains::uniform(k[0] as #ft)
                        } else {
                            #path::#gains::from_array(::core::array::from_fn(|i| k[i] as #ft))
                        };
                        let mut c = #path::#ctrl::new(model, gains, period as #ft, #path::#ctrl::DEFAULT_EXTRAPOLATION).unwrap();
                        #emitted_integral
                        Box::new(crate::Adapter(c))
                    }
                });
                let variant = pair.variant;
                let single = pair.float == Float::F32;
                entries.push(entry(
                    variant,
                    single,
                    &emitted_fn,
                    quote!(None),
                    quote!(None),
                ));
            }
            // The C99 renderings, double and float, of the same controller.
            for (float, tag, variant) in [(Float::F64, "d", "C f64"), (Float::F32, "s", "C f32")] {
                let prefix = format!("c{f}_{snake}_{tag}");
                let cm = build_c::render(&d, float, &prefix, &c_dir);
                match &cm.rendered {
                    Ok(()) => {
                        let fns = format_ident!("{}", prefix.to_ascii_uppercase());
                        let c_fn = format_ident!("c_{prefix}");
                        let c_new = format_ident!("c_new_{prefix}");
                        if *from_models && float == Float::F64 {
                            c_double.push(
                                quote!(#name => Some(crate::by_macro::#c_new(p, k, period, ki)),),
                            );
                        }
                        let states: Vec<String> =
                            m.states.iter().map(ToString::to_string).collect();
                        let inputs: Vec<String> =
                            m.inputs.iter().map(ToString::to_string).collect();
                        let tracked: Vec<String> = m
                            .design
                            .as_ref()
                            .unwrap()
                            .tracked
                            .iter()
                            .map(|&i| m.states[i].to_string())
                            .collect();
                        let ng = p.gain_states.len();
                        let single = float == Float::F32;
                        let ahead = p.ahead();
                        let preview = p.preview();
                        items.extend(quote! {
                            #[doc = #model_doc]
                            pub fn #c_fn(p: &[f64], k: &[f64], period: f64, ki: f64) -> Box<dyn labc::Controller> {
                                Box::new(#c_new(p, k, period, ki))
                            }
                            #[doc = #model_doc]
                            pub fn #c_new(p: &[f64], k: &[f64], period: f64, ki: f64) -> crate::CController {
                                crate::CController::new(&crate::c::#fns, crate::CMeta {
                                    states: &[#(#states),*],
                                    inputs: &[#(#inputs),*],
                                    tracked: &[#(#tracked),*],
                                    gains: #ng,
                                    preview: #preview,
                                    ahead: #ahead,
                                    accel: #accel,
                                    continuous: #continuous,
                                    single: #single,
                                }, p, k, period, ki)
                            }
                        });
                        let bounded = if cm.bounds {
                            let mb = format_ident!("bounded_macro_{prefix}");
                            let cb = format_ident!("bounded_c_{prefix}");
                            items.extend(quote! {
                                #[doc = #model_doc]
                                #[allow(unused_variables)]
                                pub fn #mb(p: &[f64], k: &[f64], period: f64, lower: &[f64], upper: &[f64]) -> Box<dyn labc::Controller> {
                                    let model = #mpath::#ident { #(#params: p[#idx]),* };
                                    let gains = #mpath::#gains::uniform(k[0]);
                                    let mut c = #mpath::#ctrl::new(model, gains, period, #mpath::#ctrl::DEFAULT_EXTRAPOLATION).unwrap();
                                    c.set_reference_bounds(::core::array::from_fn(|i| lower[i]), ::core::array::from_fn(|i| upper[i])).unwrap();
                                    Box::new(c)
                                }
                                #[doc = #model_doc]
                                pub fn #cb(p: &[f64], k: &[f64], period: f64, lower: &[f64], upper: &[f64]) -> Box<dyn labc::Controller> {
                                    let mut c = #c_new(p, k, period, 0.0);
                                    c.set_reference_bounds(lower, upper);
                                    Box::new(c)
                                }
                            });
                            quote!(Some((crate::by_macro::#mb, crate::by_macro::#cb)))
                        } else {
                            quote!(None)
                        };
                        let within = if cm.within {
                            let mw = format_ident!("within_macro_{prefix}");
                            let cw = format_ident!("within_c_{prefix}");
                            items.extend(quote! {
                                #[doc = #model_doc]
                                #[allow(unused_variables)]
                                pub fn #mw(p: &[f64], k: &[f64], period: f64) -> Box<dyn labc::Controller> {
                                    let model = #mpath::#ident { #(#params: p[#idx]),* };
                                    let gains = #mpath::#gains::uniform(k[0]);
                                    let c = #mpath::#ctrl::new(model, gains, period, #mpath::#ctrl::DEFAULT_EXTRAPOLATION).unwrap();
                                    Box::new(c.constrained(labc::core::constrain::Fallback::HoldLast).unwrap())
                                }
                                #[doc = #model_doc]
                                pub fn #cw(p: &[f64], k: &[f64], period: f64) -> Box<dyn labc::Controller> {
                                    Box::new(#c_new(p, k, period, 0.0).within_limits())
                                }
                            });
                            quote!(Some((crate::by_macro::#mw, crate::by_macro::#cw)))
                        } else {
                            quote!(None)
                        };
                        entries.push(entry(variant, single, &c_fn, bounded, within));
                    }
                    Err(why) => {
                        if float == Float::F64 {
                            c_refused.push(quote!((#shown, #name, #why)));
                        }
                    }
                }
                c_models.push(cm);
            }
        }
    }
    let c_dir_shown = c_dir.display().to_string();
    let generated = quote! {
        /// The emitted modules.
        pub mod emitted {
            include!(concat!(env!("OUT_DIR"), "/modules.rs"));
        }
        /// The macro's expansions of the same declarations, one module per file.
        pub mod by_macro {
            #items
        }
        /// Every emitted controller beside its macro twin.
        pub const CONTROLLERS: &[crate::Entry] = &[#(#entries),*];
        /// The C shims.
        pub mod c {
            include!(concat!(env!("OUT_DIR"), "/c_decls.rs"));
        }
        /// The controllers the C renderer refuses: declaring file, model, message.
        pub const C_REFUSED: &[(&str, &str, &str)] = &[#(#c_refused),*];
        /// A labc-models controller's C double build, by the model's name, as the `emitted`
        /// functions build it.
        pub fn c_double(model: &str, p: &[f64], k: &[f64], period: f64, ki: f64) -> Option<crate::CController> {
            match model {
                #(#c_double)*
                _ => None,
            }
        }
        /// The folder of the emitted C files.
        pub const C_DIR: &str = #c_dir_shown;
    };
    build_c::compile(&c_models, &c_dir);
    build_c::runtime_check(&c_dir);
    let decls_c: String = c_models
        .iter()
        .filter(|m| m.rendered.is_ok())
        .map(build_c::declarations)
        .collect();
    std::fs::write(out.join("c_decls.rs"), decls_c).unwrap();
    decls.push_str(&runtimes.declarations(&out));
    std::fs::write(out.join("modules.rs"), decls).unwrap();
    std::fs::write(out.join("generated.rs"), generated.to_string()).unwrap();
}

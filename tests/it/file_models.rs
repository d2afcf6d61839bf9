//! Plants and controllers read from source files at run time: every LABC controller of the
//! paper's scenarios, declared in labc-models and run by the interpreter from its source file
//! (`kind = "labc"`), gives the commands the compiled controller gives over the eight, the
//! disturbed sine and the vessel's scenario; the dynamic robot read from its declaration is the
//! same plant as the compiled one; the file errors are clear and leave nothing written.

use labc::models::{DynamicPreset, Vessel, COMMAND_LIMITS};
use labc::scenario::Scenario;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `params = { name = value, … }` of a model's parameter values.
fn params_toml(names: &[&str], values: &[f64]) -> String {
    let items: Vec<String> = names
        .iter()
        .zip(values)
        .map(|(n, v)| format!("{n} = {v:?}"))
        .collect();
    format!("params = {{ {} }}", items.join(", "))
}

fn dynamic_params() -> String {
    let m = DynamicPreset::default().model();
    params_toml(labc::models::PioneerDynamic::PARAM_NAMES, &m.param_values())
}

fn vessel_params() -> String {
    params_toml(Vessel::PARAM_NAMES, &Vessel::NOMINAL.param_values())
}

/// The declaration (file, model, parameters) of a built-in LABC kind's controller.
fn declaration(kind: &str, integral: bool) -> Option<String> {
    let pioneer = "../labc-models/src/pioneer.rs";
    let (file, name, params) = match kind {
        "labc-c1" => (pioneer, "PioneerContinuous", String::new()),
        "labc-c2" if integral => (pioneer, "PioneerKinematicIntegral", String::new()),
        "labc-c2" => (pioneer, "PioneerKinematic", String::new()),
        "labc-c3" => (pioneer, "PioneerTrapezoidal", String::new()),
        "labc-c4" => (pioneer, "PioneerDynamicContinuous", dynamic_params()),
        "labc-c5" => (pioneer, "PioneerExact", String::new()),
        "labc-dynamic" => (pioneer, "PioneerDynamic", dynamic_params()),
        "labc-dynamic-predictive" => (pioneer, "PioneerDynamicPredictive", dynamic_params()),
        "labc-vessel" => ("../labc-models/src/vessel.rs", "Vessel", vessel_params()),
        "labc-vessel-predictive" => (
            "../labc-models/src/vessel.rs",
            "VesselPredictive",
            vessel_params(),
        ),
        _ => return None,
    };
    let sep = if params.is_empty() { "" } else { ", " };
    Some(format!(
        "model = {{ file = \"{file}\", name = \"{name}\"{sep}{params} }}"
    ))
}

/// The scenario `name` with only its LABC controllers (the predictive designs among them), each
/// followed by its twin read from the declaration in labc-models (named `<name>-file`).
fn with_twins(name: &str) -> (String, usize) {
    let text = std::fs::read_to_string(root().join(format!("scenarios/{name}.toml"))).unwrap();
    let mut parts = text.split("[[controller]]");
    let mut out = parts.next().unwrap().to_string();
    let mut pairs = 0;
    for block in parts {
        let kind = block
            .lines()
            .find_map(|l| l.trim().strip_prefix("kind = \""))
            .map(|k| k.trim_end_matches('"').to_string())
            .unwrap();
        let Some(decl) = declaration(&kind, block.contains("integral")) else {
            continue;
        };
        out.push_str("[[controller]]");
        out.push_str(block);
        let twin = block
            .replace(
                &format!("kind = \"{kind}\""),
                &format!("kind = \"labc\"\n{decl}"),
            )
            .replacen("name = \"", "name = \"file-", 1);
        out.push_str("\n[[controller]]");
        out.push_str(&twin);
        pairs += 1;
    }
    (out, pairs)
}

/// The largest difference between two command traces relative to the command's size, and
/// whether they are the same bits.
fn compare(a: &[Vec<f64>], b: &[Vec<f64>]) -> (f64, bool) {
    assert_eq!(a.len(), b.len(), "the runs have different lengths");
    let mut worst = 0.0f64;
    let mut same = true;
    for (u, v) in a.iter().zip(b) {
        for (x, y) in u.iter().zip(v) {
            worst = worst.max((x - y).abs() / x.abs().max(1.0));
            same &= x.to_bits() == y.to_bits();
        }
    }
    (worst, same)
}

#[test]
fn controllers_read_from_their_declarations_are_the_compiled_controllers() {
    for scenario in ["eight", "sine-disturbed", "vessel"] {
        let (text, pairs) = with_twins(scenario);
        assert!(pairs >= 1, "{scenario}: no LABC controller");
        let path = root().join(format!("scenarios/{scenario}.toml"));
        let mut s = Scenario::parse(&text, &path).unwrap_or_else(|e| panic!("{e}"));
        let runs = s.run_all();
        assert_eq!(runs.len(), 2 * pairs);
        for pair in runs.chunks(2) {
            let (name, compiled) = (&pair[0].0, pair[0].1.as_ref().unwrap());
            let interpreted = pair[1].1.as_ref().unwrap();
            assert_eq!(pair[1].0, format!("file-{name}"));
            let (worst, same) = compare(&compiled.trace.commands, &interpreted.trace.commands);
            assert!(
                worst <= 1e-12,
                "{scenario}/{name}: the interpreted controller differs by {worst:e}"
            );
            // Same operations in the same order: the same bits.
            assert!(same, "{scenario}/{name}: not bit-identical ({worst:e})");
            let (ws, _) = compare(&compiled.trace.states, &interpreted.trace.states);
            assert!(
                ws <= 1e-12,
                "{scenario}/{name}: trajectories differ by {ws:e}"
            );
        }
    }
}

#[test]
fn a_plant_read_from_its_declaration_is_the_compiled_plant() {
    let text = std::fs::read_to_string(root().join("scenarios/sine-disturbed.toml")).unwrap();
    let file = text
        .replace(
            "model = \"pioneer-dynamic\"",
            &format!(
                "model = {{ file = \"../labc-models/src/pioneer.rs\", name = \"PioneerDynamic\", {} }}",
                dynamic_params()
            ),
        )
        .replace(
            "preset = \"p3dx-laser\"\n",
            // The built-in plant's nominal limits; a declaration without `limits` has none.
            &format!(
                "limits = {{ vc = {:?}, wc = {:?} }}\n",
                COMMAND_LIMITS[0], COMMAND_LIMITS[1]
            ),
        );
    assert_ne!(file, text);
    let path = root().join("scenarios/sine-disturbed.toml");
    let mut builtin = Scenario::parse(&text, &path).unwrap();
    let mut interpreted = Scenario::parse(&file, &path).unwrap();
    let a = builtin.run_all();
    let b = interpreted.run_all();
    assert_eq!(a.len(), b.len());
    for ((name, a), (_, b)) in a.iter().zip(&b) {
        let (a, b) = (a.as_ref().unwrap(), b.as_ref().unwrap());
        let (ws, same) = compare(&a.trace.states, &b.trace.states);
        assert!(ws <= 1e-12, "{name}: the trajectories differ by {ws:e}");
        assert!(
            same,
            "{name}: the trajectories are not bit-identical ({ws:e})"
        );
    }
}

/// A scenario in a temporary folder with a plant file beside it; returns the scenario's path.
fn setup(dir: &Path, plant: &str, scenario: &str) -> PathBuf {
    std::fs::create_dir_all(dir.join("plants")).unwrap();
    std::fs::write(dir.join("plants/p.rs"), plant).unwrap();
    let path = dir.join("s.toml");
    std::fs::write(&path, scenario).unwrap();
    path
}

const ROVER: &str = include_str!("../../scenarios/plants/rover.rs");

fn scenario(plant_params: &str, controller: &str) -> String {
    format!(
        "period = 0.1\nduration = 5.0\n[plant]\nmodel = {{ file = \"plants/p.rs\", name = \"LagRover\", {plant_params} }}\n\
         [reference]\nkind = \"circle\"\ncenter = [0.0, 1.0]\nradius = 1.0\nomega = 0.2\n\
         [[controller]]\nname = \"c\"\nkind = \"labc\"\n{controller}\n"
    )
}

#[test]
fn file_errors_are_clear_and_name_the_key() {
    let dir = std::env::temp_dir().join(format!("labc-file-models-{}", std::process::id()));
    let ok_model =
        "model = { file = \"plants/p.rs\", name = \"LagRover\", params = { tau = 0.3 } }";
    let cases: Vec<(String, String, &str)> = vec![
        // A file that does not parse.
        (
            "fn (".into(),
            scenario("params = { tau = 0.3 }", &format!("{ok_model}\ngain = 0.8")),
            "p.rs:1:",
        ),
        // A model with an error, located.
        (
            ROVER.replace("der(theta) = w;", "der(theta) = w + q;"),
            scenario("params = { tau = 0.3 }", &format!("{ok_model}\ngain = 0.8")),
            "p.rs:16:26: unknown name `q`",
        ),
        // An unknown model name.
        (
            ROVER.into(),
            scenario(
                "params = { tau = 0.3 }",
                "model = { file = \"plants/p.rs\", name = \"Rover\" }\ngain = 0.8",
            ),
            "no model named `Rover`",
        ),
        // A missing and an extra parameter.
        (
            ROVER.into(),
            scenario("params = { }", &format!("{ok_model}\ngain = 0.8")),
            "missing parameter `tau`",
        ),
        (
            ROVER.into(),
            scenario(
                "params = { tau = 0.3, c = 1.0 }",
                &format!("{ok_model}\ngain = 0.8"),
            ),
            "has no parameter `c`",
        ),
        // A missing gain, a gain out of range, an unknown gain.
        (
            ROVER.into(),
            scenario(
                "params = { tau = 0.3 }",
                &format!("{ok_model}\ngains = {{ x = 0.8, y = 0.8, theta = 0.8 }}"),
            ),
            "missing gain `v`",
        ),
        (
            ROVER.into(),
            scenario("params = { tau = 0.3 }", &format!("{ok_model}\ngain = 1.2")),
            "[0, 1)",
        ),
        (
            ROVER.into(),
            scenario(
                "params = { tau = 0.3 }",
                &format!(
                    "{ok_model}\ngains = {{ x = 0.8, y = 0.8, theta = 0.8, v = 0.8, q = 0.1 }}"
                ),
            ),
            "unknown gain `q`",
        ),
        // A file that is not there; a labc controller without a model.
        (
            ROVER.into(),
            scenario(
                "params = { tau = 0.3 }",
                "model = { file = \"plants/none.rs\" }\ngain = 0.8",
            ),
            "none.rs",
        ),
        (
            ROVER.into(),
            scenario("params = { tau = 0.3 }", "gain = 0.8"),
            "`controller[0].model`: missing",
        ),
        // Integral action the design does not have.
        (
            ROVER.into(),
            scenario(
                "params = { tau = 0.3 }",
                &format!("{ok_model}\ngain = 0.8\nintegral = {{ ki = 0.1 }}"),
            ),
            "declares no integral action",
        ),
    ];
    for (plant, text, expected) in cases {
        let path = setup(&dir, &plant, &text);
        let e = match Scenario::load(&path) {
            Ok(_) => panic!("loaded despite: {expected}"),
            Err(e) => e.to_string(),
        };
        assert!(e.contains(expected), "expected `{expected}` in: {e}");
        assert!(e.starts_with(&path.display().to_string()), "{e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_rover_scenario_tracks_its_circle() {
    let path = root().join("scenarios/rover.toml");
    let mut s = Scenario::load(&path).unwrap();
    for r in s.run().unwrap() {
        // Both controllers settle on the circle despite the slower true motor.
        assert!(
            r.metrics.cost_after_settle < 0.05,
            "{}: {:?}",
            r.name,
            r.metrics
        );
        assert!(r.trace.commands.iter().flatten().all(|u| u.is_finite()));
    }
}

#[test]
fn the_interpreter_in_f32_follows_f64() {
    // C2 and the dynamic Pioneer read from their declarations, stepped in f32 and in f64 along
    // the same closed loop (the f64 commands drive a unicycle): the commands agree to single
    // precision.
    use labc::codegen::interpret::Interpreter;
    let pioneer = std::fs::read_to_string(root().join("labc-models/src/pioneer.rs")).unwrap();
    let p = DynamicPreset::default().model();
    for (name, params, nx) in [
        ("PioneerKinematic", vec![], 3),
        ("PioneerDynamic", p.param_values().to_vec(), 5),
    ] {
        let m = labc::interpreted::SourceModel::parse(&pioneer, "pioneer.rs", Some(name)).unwrap();
        let code = m.code().unwrap().clone();
        let ng = m.gain_names().unwrap().len();
        let gains = vec![0.8; ng];
        let mut d =
            Interpreter::<f64>::with_code(code.clone(), &params, &gains, 0.1, None).unwrap();
        let mut s = Interpreter::<f32>::with_code(code, &params, &gains, 0.1, None).unwrap();
        let mut x = vec![0.0f64; nx];
        let mut worst = 0.0f64;
        for n in 0..300 {
            let t = n as f64 * 0.1;
            let r = |t: f64| [2.0 * (0.2 * t).sin(), 1.0 - (0.2 * t).cos()];
            let (now, next) = (r(t), r(t + 0.1));
            let u = d.step(&x, &now, &next).unwrap();
            let f = |v: &[f64]| v.iter().map(|&v| v as f32).collect::<Vec<f32>>();
            let us = s.step(&f(&x), &f(&now), &f(&next)).unwrap();
            for (a, b) in u.iter().zip(&us) {
                worst = worst.max((a - f64::from(*b)).abs() / a.abs().max(1.0));
            }
            let mut dx = vec![0.0; nx];
            d.derivative(&x, &u, &mut dx);
            for (x, dx) in x.iter_mut().zip(&dx) {
                *x += 0.1 * dx;
            }
        }
        assert!(
            worst < 1e-4 && worst > 0.0,
            "{name}: f32 differs by {worst:e}"
        );
    }
}

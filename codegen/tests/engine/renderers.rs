//! The three renderers show one program: the standalone source defines exactly the locals the
//! explanation lists, in the same order, and guards exactly the pivots it checks.

use labc_codegen::emit::local_ident;
use labc_codegen::explain::{explain, local_name};
use labc_codegen::{derive, find_models, generate_source};
use std::collections::HashMap;

const FILES: &[(&str, &str)] = &[
    (
        "pioneer",
        include_str!("../../../labc-models/src/pioneer.rs"),
    ),
    ("vessel", include_str!("../../../labc-models/src/vessel.rs")),
    ("cascades", include_str!("../../../tests/it/cascades.rs")),
    (
        "structures",
        include_str!("../../../tests/it/structures.rs"),
    ),
    ("hygiene", include_str!("../../../tests/it/hygiene.rs")),
    ("custom", include_str!("../../../tests/it/custom_plant.rs")),
];

/// The `step_measured` function (the body of `step`) of `name`'s controller in a rendered file.
fn step_body<'a>(source: &'a str, name: &str) -> &'a str {
    let imp = source
        .find(&format!("impl {name}Controller {{"))
        .unwrap_or_else(|| panic!("no impl of {name}Controller"));
    let rest = &source[imp..];
    let start = rest.find("pub fn step_measured(").expect("a step function");
    let end = rest[start..].find("\n    }\n").expect("end of step");
    &rest[start..start + end]
}

/// Names bound by `let` in rendered source, in order (`let [a, b] = …` gives both).
fn source_lets(body: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in body.lines() {
        let Some(rest) = line.trim_start().strip_prefix("let ") else {
            continue;
        };
        if let Some(list) = rest.strip_prefix('[').or_else(|| rest.strip_prefix('(')) {
            let list = &list[..list.find([']', ')']).unwrap()];
            out.extend(list.split(',').map(|s| s.trim().to_string()));
        } else {
            let end = rest.find([':', ' ']).unwrap();
            out.push(rest[..end].to_string());
        }
    }
    out
}

/// Names the explanation's statement lines define, in order.
fn explained_defs(text: &str) -> (Vec<String>, usize) {
    let mut defs = Vec::new();
    let mut checks = 0;
    for line in text.lines().filter(|l| l.starts_with("    ")) {
        let line = line.trim();
        // A guarded quotient defines its local too.
        checks += line.matches("1e-12").count();
        for part in line.split("; ") {
            let Some((lhs, _)) = part.split_once(" = ") else {
                continue;
            };
            if lhs.starts_with("u_n") {
                continue; // the command, not a definition
            }
            match lhs.strip_prefix('[') {
                Some(list) => {
                    defs.extend(list.trim_end_matches(']').split(", ").map(str::to_string))
                }
                None => defs.push(lhs.to_string()),
            }
        }
    }
    (defs, checks)
}

#[test]
fn source_and_explanation_show_the_same_statements() {
    let mut controllers = 0;
    for (file, text) in FILES {
        let source = generate_source(text).unwrap();
        for body in find_models(text).unwrap() {
            let d = derive(body).unwrap();
            let Some(c) = &d.controller else { continue };
            controllers += 1;
            let p = &c.program;
            let names: HashMap<String, String> = (0..p.locals.len() as u32)
                .map(|i| {
                    let l = labc_codegen::lower::Local(i);
                    (local_ident(p, l).to_string(), local_name(p, l))
                })
                .collect();
            let step = step_body(&source, &d.model.name.to_string());
            // Loop variables, the command array, a solver's result array and the step's clamped
            // flag (`let mut clamped`) are not program locals.
            let from_source: Vec<String> = source_lets(step)
                .into_iter()
                .filter(|n| !["command", "solved", "start", "mut"].contains(&n.as_str()))
                .map(|n| {
                    names
                        .get(&n)
                        .cloned()
                        .unwrap_or_else(|| panic!("{file}: `{n}` is not a local"))
                })
                .collect();
            let text = explain(&d.model, &c.plan, p);
            let (from_text, checks) = explained_defs(&text);
            assert_eq!(
                from_source, from_text,
                "{file}: {}\n{text}\n{step}",
                d.model.name
            );
            assert_eq!(
                step.matches("PIVOT_TOLERANCE").count(),
                checks,
                "{file}: {}",
                d.model.name
            );
            // Every statement of the program is on exactly one line of the explanation.
            let lines = text.lines().filter(|l| l.starts_with("    ")).count();
            assert_eq!(lines, p.stmts.len(), "{file}: {}", d.model.name);
        }
    }
    assert!(controllers >= 8, "{controllers}");
}

#[test]
fn a_parameter_pivot_is_guarded_in_every_rendering() {
    let text = "labc_model! {
        pub struct Scaled;
        params { g }
        states { x, y, theta }
        inputs { v, w }
        dynamics {
            der(x) = g * v * cos(theta);
            der(y) = g * v * sin(theta);
            der(theta) = w;
        }
        tracked { x, y }
        sacrificed { theta }
    }";
    let d = derive(find_models(text).unwrap().remove(0)).unwrap();
    let c = d.controller.as_ref().unwrap();
    let explanation = explain(&d.model, &c.plan, &c.program);
    for i in [1, 2] {
        let line = format!("p{i}_theta = b_{} / c_x while |c_x| > 1e-12, else 0 (the pivot of row der(x) vanishes: flagged as clamped)", ["x", "y"][i - 1]);
        assert!(explanation.contains(&line), "{line}\n{explanation}");
    }
    let source = generate_source(text).unwrap();
    let step = step_body(&source, "Scaled");
    assert!(step.contains("let m0: f64 = self.model.g;"), "{step}");
    assert!(step.contains("let piv0: f64 = m0;"), "{step}");
    // The formatter may break the guard over lines.
    let flat = |s: &str| s.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(
        flat(step).contains("let p1q2: f64 = if piv0.abs() > <f64 as ::labc::__private_v0::Real>::PIVOT_TOLERANCE {"),
        "{step}"
    );
    assert!(step.contains("clamped = true;"), "{step}");
    // Declared `no_solution = error`, a vanishing pivot fails the step instead.
    let strict = text.replace(
        "sacrificed { theta }",
        "sacrificed { theta }\n        no_solution = error;",
    );
    let d = derive(find_models(&strict).unwrap().remove(0)).unwrap();
    let c = d.controller.as_ref().unwrap();
    let explanation = explain(&d.model, &c.plan, &c.program);
    assert!(
        explanation
            .contains("p1_theta = b_x / c_x while |c_x| > 1e-12, else the row der(x) is singular"),
        "{explanation}"
    );
    let step = step_body(&generate_source(&strict).unwrap(), "Scaled").to_string();
    assert!(
        flat(&step)
            .contains("if !(piv0.abs() > <f64 as ::labc::__private_v0::Real>::PIVOT_TOLERANCE) {"),
        "{step}"
    );
    assert!(step.contains("// level 1 · block 1 · polar pair"), "{step}");
    assert!(source.starts_with("// @generated by labc"));
}

#[test]
fn source_errors_are_located() {
    let e = generate_source(
        "labc_model! { pub struct A; states { x } inputs { u } dynamics { der(x) = u * q; } }",
    )
    .unwrap_err();
    // The message is at the unknown name: line 1, the column of `q` (1-based).
    let d = &e.diagnostics[0];
    assert_eq!(d.at, Some((1, 79)), "{e}");
    assert!(d.message.contains("unknown name `q`"), "{e}");
    assert_eq!(e.to_string(), format!("1:79: {}", d.message));
    let e = generate_source("fn main() {}").unwrap_err();
    assert_eq!(e.diagnostics[0].at, None);
    assert!(e.to_string().contains("no `labc_model!`"), "{e}");
    let e = generate_source("fn main( {}").unwrap_err();
    assert!(e.to_string().starts_with("1:"), "{e}");
}

//! The C99 controllers `labc emit --lang c` writes (compiled by `build.rs` with
//! `-std=c99 -Wall -Wextra -Werror -pedantic -Wshadow`, and `-Wdouble-promotion` for float):
//!
//! - in double, on 300 random states and references per plant (every labc-models controller
//!   and every plant of the root tests and examples the C renderer renders), the same commands
//!   as the macro's controller to 1e-12 relative and the same failures at the same steps (the
//!   closed-loop runs on the eight, the sine and the ship's paths are in `commands.rs`);
//! - in float, on the same states, the same commands as the Rust float emission, bit for bit
//!   (the loop costs against double are in `commands.rs`);
//! - `step_within_limits` gives the macro's constrained step, and reference bounds the macro's
//!   bounded decisions (the exact bounded search of coupled blocks included);
//! - it renders every controller, and the files use no allocation, no headers beyond the four
//!   freestanding-friendly ones and no mutable globals.

use labc::{Controller, Reference, StepInput};
use labc_emitted_check::{nominal_params, Entry, Lcg, CONTROLLERS, C_DIR, C_REFUSED};

/// A labc-models model's nominal parameters, or random ones for the other plants.
fn params(e: &Entry, rng: &mut Lcg) -> Vec<f64> {
    if e.from_models {
        nominal_params(e.model)
    } else {
        (0..12).map(|_| 0.5 + rng.unit().abs()).collect()
    }
}

/// Steps `a` and `b` on 300 random states and references (measured inputs on every third
/// step, where the plant has any); calls `compare` on each pair of commands and asserts the
/// same failures. Returns the number of successful steps.
fn random_lockstep(
    e: &Entry,
    a: &mut dyn Controller,
    b: &mut dyn Controller,
    rng: &mut Lcg,
    mut compare: impl FnMut(usize, &[f64], &[f64]),
) -> usize {
    let (nx, nt, nu) = e.dims;
    let mut ok = 0;
    for n in 0..300 {
        let state: Vec<f64> = (0..nx).map(|_| 2.0 * rng.unit()).collect();
        let now: Vec<f64> = (0..nt).map(|_| 2.0 * rng.unit()).collect();
        let next: Vec<f64> = now.iter().map(|r| r + 0.1 * rng.unit()).collect();
        let accel: Vec<f64> = (0..nt).map(|_| 0.5 * rng.unit()).collect();
        let measured: Vec<Option<f64>> =
            (0..nu).map(|_| (n % 3 == 2).then(|| rng.unit())).collect();
        let input = StepInput {
            time: n as f64 * 0.1,
            state: &state,
            measured_inputs: &measured,
            reference: Reference {
                now: &now,
                next: &next,
                rate: &next,
                accel: &accel,
                preview: &[],
            },
        };
        let (mut ua, mut ub) = (vec![0.0; nu], vec![0.0; nu]);
        let (ra, rb) = (a.step(&input, &mut ua), b.step(&input, &mut ub));
        let what = format!("{} ({}, {}) step {n}", e.model, e.source, e.variant);
        assert_eq!(ra.is_ok(), rb.is_ok(), "{what}: {ra:?} vs {rb:?}");
        if ra.is_ok() {
            compare(n, &ua, &ub);
            ok += 1;
            if n % 5 == 0 {
                // The actuators deliver less than asked (back-calculation, the trapezoidal
                // rule's present input).
                let applied: Vec<f64> = ua.iter().map(|u| 0.8 * u).collect();
                a.applied(&applied);
                b.applied(&applied);
            }
        }
    }
    ok
}

#[test]
fn c_double_commands_as_the_macro_on_random_states() {
    let mut rng = Lcg(29);
    let mut plants = 0;
    let mut worst: f64 = 0.0;
    for e in CONTROLLERS.iter().filter(|e| e.variant == "C f64") {
        let p = params(e, &mut rng);
        let (k, ki) = if e.continuous { (2.0, 0.0) } else { (0.6, 0.2) };
        let mut a = (e.by_macro)(&p, &[k], 0.1, ki);
        let mut b = (e.emitted)(&p, &[k], 0.1, ki);
        let what = format!("{} ({})", e.model, e.source);
        let ok = random_lockstep(e, a.as_mut(), b.as_mut(), &mut rng, |n, ua, ub| {
            for (x, y) in ua.iter().zip(ub) {
                let d = (x - y).abs() / x.abs().max(1.0);
                worst = worst.max(d);
                assert!(d <= 1e-12, "{what} step {n}: {ua:?} vs {ub:?}");
            }
        });
        assert!(ok >= 100, "{what}: only {ok} of 300 steps succeeded");
        plants += 1;
    }
    eprintln!("{plants} C controllers in double: largest relative difference {worst:e}");
    assert!(plants >= 40, "{plants}");
}

#[test]
fn c_float_commands_as_the_rust_float_emission() {
    let mut rng = Lcg(31);
    let mut checked = 0;
    for c in CONTROLLERS.iter().filter(|e| e.variant == "C f32") {
        let Some(r) = CONTROLLERS
            .iter()
            .find(|e| e.source == c.source && e.model == c.model && e.variant == "std f32")
        else {
            continue;
        };
        let p = params(c, &mut rng);
        let k = if c.continuous { 2.0 } else { 0.6 };
        let mut a = (r.emitted)(&p, &[k], 0.1, 0.2);
        let mut b = (c.emitted)(&p, &[k], 0.1, 0.2);
        let mut worst: f64 = 0.0;
        random_lockstep(c, a.as_mut(), b.as_mut(), &mut rng, |_, ua, ub| {
            for (x, y) in ua.iter().zip(ub) {
                worst = worst.max((x - y).abs() / x.abs().max(1.0));
            }
        });
        eprintln!(
            "{}: C float against Rust f32, largest relative difference {worst:e}",
            c.model
        );
        assert!(worst == 0.0, "{}: {worst:e}", c.model);
        checked += 1;
    }
    assert!(checked >= 10, "{checked}");
}

#[test]
fn c_renders_every_controller() {
    assert!(C_REFUSED.is_empty(), "{C_REFUSED:?}");
    let models = CONTROLLERS
        .iter()
        .filter(|e| e.from_models && e.variant == "C f64")
        .count();
    assert_eq!(models, 10);
}

#[test]
fn emitted_c_allocates_nothing_and_has_no_mutable_globals() {
    let mut files = 0;
    for entry in std::fs::read_dir(C_DIR).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if name.ends_with("_shim.c")
            || name.starts_with("runtime_check")
            || !(name.ends_with(".c") || name.ends_with(".h"))
        {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        for banned in [
            "malloc",
            "calloc",
            "realloc",
            "free(",
            "alloca(",
            "<stdio.h>",
            "<stdlib.h>",
        ] {
            assert!(!text.contains(banned), "{name}: `{banned}`");
        }
        let own = name
            .trim_end_matches(".c")
            .trim_end_matches(".h")
            .to_string()
            + ".h";
        for line in text.lines().filter(|l| l.starts_with("#include")) {
            let ok = ["<math.h>", "<stdint.h>", "<stdbool.h>", "<stddef.h>"]
                .iter()
                .any(|h| line.contains(h))
                || line.contains(&own);
            assert!(ok, "{name}: {line}");
        }
        // File-scope objects (outside any brace) are `const`.
        let mut depth = 0i32;
        for line in text.lines() {
            let t = line.trim_start();
            let is_comment = t.starts_with("/*") || t.starts_with('*') || t.starts_with("//");
            let declaration = t.starts_with("enum ") || t.starts_with("typedef ");
            if depth == 0
                && !is_comment
                && !declaration
                && !t.starts_with('#')
                && line.contains(" = ")
            {
                assert!(line.contains("const"), "{name}: a mutable global: {line}");
            }
            if !is_comment {
                depth += line.matches('{').count() as i32 - line.matches('}').count() as i32;
            }
        }
        files += 1;
    }
    assert!(files >= 80, "{files}");
}

/// Random states far enough from the references that the limits and bounds are met.
fn wide_lockstep(
    e: &Entry,
    a: &mut dyn Controller,
    b: &mut dyn Controller,
    free: &mut dyn Controller,
    rng: &mut Lcg,
) -> (usize, usize) {
    let (nx, nt, nu) = e.dims;
    let (mut ok, mut active) = (0, 0);
    for n in 0..300 {
        let state: Vec<f64> = (0..nx).map(|_| 3.0 * rng.unit()).collect();
        let now: Vec<f64> = (0..nt)
            .map(|i| state[i.min(nx - 1)] + 2.0 * rng.unit())
            .collect();
        let next: Vec<f64> = now.iter().map(|r| r + 0.2 * rng.unit()).collect();
        let accel: Vec<f64> = (0..nt).map(|_| rng.unit()).collect();
        let input = StepInput {
            time: n as f64 * 0.1,
            state: &state,
            measured_inputs: &[],
            reference: Reference {
                now: &now,
                next: &next,
                rate: &next,
                accel: &accel,
                preview: &[],
            },
        };
        let (mut ua, mut ub, mut uf) = (vec![0.0; nu], vec![0.0; nu], vec![0.0; nu]);
        let (ra, rb) = (a.step(&input, &mut ua), b.step(&input, &mut ub));
        let rf = free.step(&input, &mut uf);
        let what = format!("{} ({}) step {n}", e.model, e.source);
        assert_eq!(ra.is_ok(), rb.is_ok(), "{what}: {ra:?} vs {rb:?}");
        if ra.is_ok() {
            for (x, y) in ua.iter().zip(&ub) {
                assert!(
                    (x - y).abs() <= 1e-12 * x.abs().max(1.0),
                    "{what}: {ua:?} vs {ub:?}"
                );
            }
            ok += 1;
            active += usize::from(rf.is_ok() && uf != ua);
        }
    }
    (ok, active)
}

#[test]
fn c_step_within_limits_is_the_macros_constrained_step() {
    let mut rng = Lcg(37);
    let mut checked = 0;
    for e in CONTROLLERS.iter().filter(|e| e.variant == "C f64") {
        let Some((by_macro, c)) = e.within else {
            continue;
        };
        let p = params(e, &mut rng);
        let k = if e.continuous { 2.0 } else { 0.6 };
        let (mut a, mut b) = (by_macro(&p, &[k], 0.1), c(&p, &[k], 0.1));
        let mut free = (e.by_macro)(&p, &[k], 0.1, 0.0);
        let (ok, active) = wide_lockstep(e, a.as_mut(), b.as_mut(), free.as_mut(), &mut rng);
        eprintln!("{}: {ok} steps, {active} with a limit active", e.model);
        assert!(
            ok >= 100 && active >= 20,
            "{}: {ok} steps, {active} limited",
            e.model
        );
        checked += 1;
    }
    // The models that declare limits: PioneerKinematic and the test plants that do.
    eprintln!("{checked} C controllers with limits");
    assert!(checked >= 1, "{checked}");
}

#[test]
fn c_reference_bounds_keep_the_decided_references_as_the_macro_does() {
    let mut rng = Lcg(41);
    let mut checked = 0;
    let mut coupled = 0;
    for e in CONTROLLERS.iter().filter(|e| e.variant == "C f64") {
        let Some((by_macro, c)) = e.bounded else {
            continue;
        };
        let p = params(e, &mut rng);
        let k = if e.continuous { 2.0 } else { 0.6 };
        let lower = vec![-0.4; e.decided];
        let upper = vec![0.5; e.decided];
        let (mut a, mut b) = (
            by_macro(&p, &[k], 0.1, &lower, &upper),
            c(&p, &[k], 0.1, &lower, &upper),
        );
        let mut free = (e.by_macro)(&p, &[k], 0.1, 0.0);
        let (ok, active) = wide_lockstep(e, a.as_mut(), b.as_mut(), free.as_mut(), &mut rng);
        assert!(ok >= 50, "{}: {ok} steps", e.model);
        checked += 1;
        coupled += usize::from(e.source.contains("bounded_blocks") && active > 0);
    }
    eprintln!("{checked} C controllers with reference bounds, {coupled} coupled blocks active");
    assert!(checked >= 20, "{checked}");
    // The models whose decided references are coupled in a bounded block (the exact bounded
    // search, not a clamp) had the bounds active.
    assert!(coupled >= 1, "{coupled}");
}

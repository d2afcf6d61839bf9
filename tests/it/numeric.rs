//! The numeric fallback: a block no closed form solves, tracked on its perfect model; the same
//! solutions as the closed forms where both apply (`solve = numeric;`); where a block has no
//! exact solution, its least-squares best with the step flagged (the default), or a step error
//! (`no_solution = error;`).

use labc::prelude::*;

use crate::common;
use common::Lcg;

labc::labc_model! {
    /// `a` driven by `s + 0.3 sin s`, monotonic in `s` but with no closed-form inverse.
    pub struct Kinked;
    params { c }
    states { a, s }
    inputs { u }
    dynamics {
        der(a) = s + c * sin(s);
        der(s) = u;
    }
    tracked { a }
    sacrificed { s }
    extrapolation = first;
}

labc::labc_model! {
    /// C2's unicycle, every block solved numerically.
    pub struct NumericUnicycle;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
    }
    tracked { x, y }
    sacrificed { theta }
    solve = numeric;
}

labc::labc_model! {
    /// The same unicycle in closed form.
    pub struct ClosedUnicycle;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
    }
    tracked { x, y }
    sacrificed { theta }
}

labc::labc_model! {
    /// `s² + 1` cannot go below 1: targets under it have no solution.
    pub struct Square;
    params { }
    states { a, s }
    inputs { u }
    dynamics {
        der(a) = s^2 + 1.0;
        der(s) = u;
    }
    tracked { a }
    sacrificed { s }
}

labc::labc_model! {
    /// [`Square`] with `no_solution = error;`.
    pub struct SquareStrict;
    params { }
    states { a, s }
    inputs { u }
    dynamics {
        der(a) = s^2 + 1.0;
        der(s) = u;
    }
    tracked { a }
    sacrificed { s }
    no_solution = error;
}

const T: f64 = 0.1;

#[test]
fn a_block_only_the_numeric_fallback_solves_is_exact_and_tracks() {
    let model = Kinked { c: 0.3 };
    let k = [0.6, 0.5];
    let gains = KinkedGains { a: k[0], s: k[1] };
    let mut c = KinkedController::new(model, gains, T, Extrapolation::First).unwrap();
    let mut x = [2.0, 0.0];
    for n in 0..600 {
        let t = n as f64 * T;
        let (r, rn) = ([1.0 + 0.4 * t], [1.0 + 0.4 * (t + T)]);
        let u = c.step(&x, &r, &rn).unwrap();
        // The a row holds at the decided reference s_ez: a + T (s_ez + c sin s_ez) = target.
        let s_ez = c.sacrificed_reference()[0];
        let want = rn[0] - k[0] * (r[0] - x[0]);
        assert!(
            (x[0] + T * (s_ez + 0.3 * s_ez.sin()) - want).abs() < 1e-12,
            "step {n}"
        );
        // The s row contracts exactly against its extrapolated reference.
        let next = [x[0] + T * (x[1] + 0.3 * x[1].sin()), x[1] + T * u[0]];
        let s_next = c.sacrificed_reference_next()[0];
        assert!(((s_next - next[1]) - k[1] * (s_ez - x[1])).abs() < 1e-12);
        x = next;
    }
    let t = 600.0 * T;
    assert!((x[0] - (1.0 + 0.4 * t)).abs() < 1e-6, "{x:?}");
}

#[test]
fn the_numeric_fallback_equals_the_closed_form() {
    let k = 0.7;
    let mut rng = Lcg(21);
    let mut numeric = NumericUnicycleController::new(
        NumericUnicycle {},
        NumericUnicycleGains::uniform(k),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    let mut closed = ClosedUnicycleController::new(
        ClosedUnicycle {},
        ClosedUnicycleGains::uniform(k),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    for n in 0..300 {
        // The desired step points within 0.8 rad of the heading, so both solve on the branch
        // with v > 0.
        let theta = 3.0 * rng.unit();
        let phi = theta + 0.8 * rng.unit();
        let speed = 0.2 + rng.unit().abs();
        let x = [rng.unit(), rng.unit(), theta];
        let r = [rng.unit(), rng.unit()];
        let rn = [
            x[0] + T * speed * phi.cos() + k * (r[0] - x[0]),
            x[1] + T * speed * phi.sin() + k * (r[1] - x[1]),
        ];
        let a = numeric.step(&x, &r, &rn).unwrap();
        let b = closed.step(&x, &r, &rn).unwrap();
        assert!(
            (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9,
            "step {n}: {a:?} vs {b:?}"
        );
    }
}

#[test]
fn with_no_solution_error_an_unsolvable_block_is_a_step_error_and_leaves_the_memory_alone() {
    let mut c = SquareStrictController::new(
        SquareStrict {},
        SquareStrictGains::uniform(0.5),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    // Target rate b = 3: s² + 1 = 3, s = ±√2, the branch nearest the measured s = 1.
    let u = c.step(&[0.0, 1.0], &[0.0], &[0.3]).unwrap();
    assert!(
        (c.sacrificed_reference()[0] - 2f64.sqrt()).abs() < 1e-9,
        "{u:?}"
    );
    // Target rate b = 0.5 < 1: no exact solution.
    let before = c.sacrificed_reference();
    assert_eq!(
        c.step(&[0.0, 1.0], &[0.0], &[0.05]),
        Err(StepError::NoConvergence { row: "der(a)" })
    );
    assert_eq!(c.sacrificed_reference(), before);
}

#[test]
fn an_unsolvable_block_takes_its_least_squares_best_and_flags_the_step() {
    let d = labc::codegen::derive(
        labc::codegen::find_models(include_str!("numeric.rs"))
            .unwrap()
            .remove(3),
    )
    .unwrap();
    assert_eq!(d.model.name, "Square");
    let program = &d.controller.as_ref().unwrap().program;
    assert!(program.saturates());
    let mut interp = labc::codegen::interpret::Interpreter::new(
        &d.model,
        program,
        &[],
        &[0.5, 0.5],
        T,
        Some(Extrapolation::Zero),
    )
    .unwrap();
    let mut c = SquareController::new(Square {}, SquareGains::uniform(0.5), T, Extrapolation::Zero)
        .unwrap();
    let mut v = [0.0];
    // Solvable (b = 3): exact, not flagged.
    let u = c.step(&[0.0, 1.0], &[0.0], &[0.3]).unwrap();
    interp
        .step_into(&[0.0, 1.0], &[0.0], &[0.3], &[], &[None], &mut v)
        .unwrap();
    assert_eq!(u[0].to_bits(), v[0].to_bits());
    assert!(!c.clamped() && !interp.clamped());
    // b = 0.5 < 1 = min (s² + 1): the least-squares best is s = 0, where the residual is 0.5;
    // the iteration ends near it, the command is finite, and the step is flagged.
    let u = c.step(&[0.0, 1.0], &[0.0], &[0.05]).unwrap();
    interp
        .step_into(&[0.0, 1.0], &[0.0], &[0.05], &[], &[None], &mut v)
        .unwrap();
    assert_eq!(u[0].to_bits(), v[0].to_bits());
    assert!(c.clamped() && interp.clamped());
    let s = c.sacrificed_reference()[0];
    assert!(s.abs() < 1e-3, "{s}");
    assert!(u[0].is_finite());
}

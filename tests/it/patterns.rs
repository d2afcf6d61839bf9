//! Each closed-form pattern of the analysis recognises its block and declines a near miss (which
//! then takes the general solve it falls back to): the polar pair (27), the rotation with a known
//! offset, one linear unknown, a square linear system (Cramer), the least squares of a
//! non-square linear block, a scalar row inverted through its function, and the numeric
//! fallback.

use labc::codegen::analysis::Solution;
use labc::codegen::derive_source;

/// The solution kind of every block of the declaration's plan, level by level.
fn kinds(decl: &str) -> Vec<&'static str> {
    let d = derive_source(&format!("labc::labc_model! {{ {decl} }}"), None)
        .unwrap_or_else(|e| panic!("{decl}: {e}"));
    let c = d.controller.expect("a design");
    c.plan
        .levels
        .iter()
        .flat_map(|l| &l.blocks)
        .map(|b| match b.solution {
            Solution::PolarPair { .. } => "polar",
            Solution::RotationOffset { .. } => "rotation",
            Solution::Linear { .. } => "linear",
            Solution::LinearSystem { .. } => "system",
            Solution::LeastSquares { .. } => "least squares",
            Solution::Numeric { .. } => "numeric",
            Solution::Scalar { .. } => "scalar",
        })
        .collect()
}

fn unicycle(x: &str, y: &str) -> String {
    format!(
        "pub struct P; params {{ }} states {{ x, y, theta }} inputs {{ v, w }}
         dynamics {{ der(x) = {x}; der(y) = {y}; der(theta) = w; }}
         tracked {{ x, y }} sacrificed {{ theta }}"
    )
}

#[test]
fn the_polar_pair_takes_a_rotation_and_declines_an_ellipse() {
    assert_eq!(
        kinds(&unicycle("v * cos(theta)", "v * sin(theta)")),
        ["polar", "linear"]
    );
    // Scaled and signed forms are still a rotation of (v, 0).
    assert_eq!(
        kinds(&unicycle("-2 * v * sin(theta)", "2 * v * cos(theta)")),
        ["polar", "linear"]
    );
    // An ellipse is not: (v cos θ, 2 v sin θ) has no closed form here.
    let miss = kinds(&unicycle("v * cos(theta)", "2 * v * sin(theta)"));
    assert_ne!(miss[0], "polar", "{miss:?}");
    assert_eq!(miss[0], "numeric", "{miss:?}");
}

#[test]
fn the_rotation_with_an_offset_takes_a_known_lateral_speed_and_declines_a_scaled_one() {
    let ship = |y: &str| {
        format!(
            "pub struct S; params {{ }} states {{ x, y, psi, s }} inputs {{ u, r }}
             dynamics {{ der(x) = u * cos(psi) - s * sin(psi); der(y) = {y};
                        der(psi) = r; der(s) = -s; }}
             tracked {{ x, y }} sacrificed {{ psi }} internal {{ s }}"
        )
    };
    assert_eq!(kinds(&ship("u * sin(psi) + s * cos(psi)"))[0], "rotation");
    // The lateral term scaled differently in the two rows is not a rotation of (u, s).
    let miss = kinds(&ship("u * sin(psi) + 2 * s * cos(psi)"));
    assert_eq!(miss[0], "numeric", "{miss:?}");
}

#[test]
fn one_linear_unknown_and_a_square_system_and_their_near_misses() {
    // One row, one input: linear.
    assert_eq!(
        kinds(
            "pub struct L; params { } states { x } inputs { u }
             dynamics { der(x) = 2 * u + x; } tracked { x } sacrificed { }"
        ),
        ["linear"]
    );
    // A sacrificed reference linear in its row: linear; also inside a sine: no closed form
    // (the inputs are affine by declaration, so a near miss needs a sacrificed unknown).
    let cascade = |x: &str| {
        format!(
            "pub struct N; params {{ }} states {{ x, p }} inputs {{ a }}
             dynamics {{ der(x) = {x}; der(p) = a; }} tracked {{ x }} sacrificed {{ p }}"
        )
    };
    assert_eq!(kinds(&cascade("2 * p + x")), ["linear", "linear"]);
    assert_eq!(
        kinds(&cascade("2 * p + 0.5 * sin(p) + x")),
        ["numeric", "linear"]
    );
    // Two rows, two inputs, coupled: a 2×2 system by Cramer's rule.
    assert_eq!(
        kinds(
            "pub struct Q; params { } states { x, y } inputs { a, b }
             dynamics { der(x) = a + b; der(y) = a - 2 * b; } tracked { x, y } sacrificed { }"
        ),
        ["system"]
    );
    // Sacrificed references coupled linearly: a 2×2 system (then one linear input each); with
    // one of them also inside a sine, no linear system: the numeric solve.
    let coupled = |y: &str| {
        format!(
            "pub struct C; params {{ }} states {{ x, y, p, q }} inputs {{ a, b }}
             dynamics {{ der(x) = p + q; der(y) = {y}; der(p) = a; der(q) = b; }}
             tracked {{ x, y }} sacrificed {{ p, q }}"
        )
    };
    assert_eq!(kinds(&coupled("p - 2 * q")), ["system", "linear", "linear"]);
    assert_eq!(
        kinds(&coupled("p - 2 * q + 0.3 * sin(q)")),
        ["numeric", "linear", "linear"]
    );
}

#[test]
fn a_scalar_row_is_inverted_through_its_function_unless_the_unknown_appears_twice() {
    let row = |x: &str| {
        format!(
            "pub struct E; params {{ }} states {{ x, s }} inputs {{ w }}
             dynamics {{ der(x) = {x}; der(s) = w; }} tracked {{ x }} sacrificed {{ s }}"
        )
    };
    assert_eq!(kinds(&row("2 * exp(s)")), ["scalar", "linear"]);
    // s outside the function too: no inverse of one function gives it.
    assert_eq!(kinds(&row("exp(s) + s")), ["numeric", "linear"]);
    // An even power has no single inverse: declined.
    assert_eq!(kinds(&row("2 * s^3")), ["scalar", "linear"]);
    assert_eq!(kinds(&row("2 * s^2")), ["numeric", "linear"]);
}

#[test]
fn a_wide_linear_block_takes_the_minimum_norm_least_squares() {
    // Two tracked rows in three inputs: no square system, the minimum-norm solution.
    let d = kinds(
        "pub struct W; params { } states { x, y } inputs { a, b, c }
         dynamics { der(x) = a + b; der(y) = b + c; } tracked { x, y } sacrificed { }",
    );
    assert_eq!(d, ["least squares"]);
}

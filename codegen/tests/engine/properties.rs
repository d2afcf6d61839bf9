//! Property tests of the derivation engine on random expressions.

use labc_codegen::expr::Arena;
use proptest::prelude::*;

/// Random expressions over states `x, y` and parameter `p`, as source text.
fn state_expr() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        Just("x".to_string()),
        Just("y".to_string()),
        Just("p".to_string()),
        (-3.0f64..3.0).prop_map(|c| format!("({c:.3})")),
    ];
    leaf.prop_recursive(4, 24, 2, |inner| {
        prop_oneof![
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} + {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} - {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} * {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} / (2.5 + cos({b})))")),
            (inner.clone(), -3i32..4).prop_map(|(a, n)| format!("({a})^({n})")),
            (
                inner.clone(),
                prop::sample::select(vec!["sin", "cos", "tanh", "atan", "exp"])
            )
                .prop_map(|(a, f)| format!("{f}(0.3 * {a})")),
            (inner.clone(), inner).prop_map(|(a, b)| format!("atan2({a}, 1.5 + ({b})^2)")),
        ]
    })
}

/// Evaluates source text with the same lowering the macro uses, through a model-only declaration.
fn model_rows(rhs: &[String]) -> Option<labc_codegen::Derived> {
    let src = format!(
        "pub struct M; params {{ p }} states {{ x, y }} inputs {{ u, w }} dynamics {{ der(x) = {}; der(y) = {}; }}",
        rhs[0], rhs[1]
    );
    labc_codegen::derive(src.parse().ok()?).ok()
}

fn eval(
    arena: &Arena,
    node: labc_codegen::expr::NodeId,
    x: f64,
    y: f64,
    u: f64,
    w: f64,
    p: f64,
) -> f64 {
    // Variables are declared states, inputs, parameters: x, y, u, w, p.
    arena.eval(node, &[x, y, u, w, p])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// `f(x) + g(x) u` reproduces the right-hand side for dynamics affine in the inputs.
    #[test]
    fn affine_split_reproduces_the_dynamics(
        a in state_expr(), b in state_expr(), c in state_expr(),
        pt in (-1.0f64..1.0, -1.0f64..1.0, -2.0f64..2.0, -2.0f64..2.0, 0.5f64..2.0),
    ) {
        let rhs = [format!("{a} + ({b}) * u"), format!("({c}) * w - u / (3.0 + sin(x))")];
        let d = model_rows(&rhs).expect("affine dynamics are accepted");
        let m = &d.model;
        let (x, y, u, w, p) = pt;
        for i in 0..2 {
            let direct = eval(&m.arena, m.rhs[i], x, y, u, w, p);
            let split = eval(&m.arena, m.f[i], x, y, u, w, p)
                + eval(&m.arena, m.g[i][0], x, y, u, w, p) * u
                + eval(&m.arena, m.g[i][1], x, y, u, w, p) * w;
            prop_assume!(direct.is_finite() && direct.abs() < 1e6);
            prop_assert!((direct - split).abs() <= 1e-9 * (1.0 + direct.abs()), "row {i}: {direct} vs {split}");
            // Drift and input columns do not depend on the inputs.
            for node in [m.f[i], m.g[i][0], m.g[i][1]] {
                let v1 = eval(&m.arena, node, x, y, 0.3, -0.7, p);
                let v2 = eval(&m.arena, node, x, y, -1.1, 2.0, p);
                prop_assert!(v1 == v2 || (v1.is_nan() && v2.is_nan()));
            }
        }
    }

    /// Arbitrary (possibly non-affine) right-hand sides are accepted or rejected, never a panic.
    #[test]
    fn derivation_never_panics(a in state_expr(), b in state_expr(), k in 0usize..4) {
        let inputs_in = ["u", "u * w", "sin(u)", "u^2"][k];
        let rhs = [format!("{a} * {inputs_in}"), format!("{b} + w")];
        let src = format!(
            "pub struct M; params {{ p }} states {{ x, y }} inputs {{ u, w }} \
             dynamics {{ der(x) = {}; der(y) = {}; }} tracked {{ x, y }} sacrificed {{ }}",
            rhs[0], rhs[1]
        );
        let result = labc_codegen::derive(src.parse().unwrap());
        if k > 0 {
            prop_assert!(result.is_err(), "non-affine dynamics accepted: {}", rhs[0]);
        }
    }
}

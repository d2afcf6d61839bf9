//! The derivation engine on its own: plan structure, affine split, CSE in emission.

use labc_codegen::analysis::{Solution, Unknown};
use quote::quote;

fn unicycle_like(extra: proc_macro2::TokenStream) -> proc_macro2::TokenStream {
    quote! {
        pub struct U;
        params { }
        states { x, y, theta }
        inputs { v, w }
        dynamics {
            der(x) = v * cos(theta);
            der(y) = v * sin(theta);
            der(theta) = w;
        }
        #extra
    }
}

#[test]
fn unicycle_plan_is_polar_pair_then_linear() {
    let d =
        labc_codegen::derive(unicycle_like(quote!(tracked { x, y } sacrificed { theta }))).unwrap();
    let plan = d.controller.unwrap().plan;
    assert_eq!(plan.levels.len(), 2);
    assert_eq!(plan.decided, vec![2]);
    assert!(plan.internal.is_empty());
    let b1 = &plan.levels[0].blocks[0];
    assert_eq!(b1.rows, vec![0, 1]);
    match &b1.solution {
        Solution::PolarPair {
            rows,
            magnitude,
            angle,
            rotation,
            ..
        } => {
            assert_eq!((*rows, *magnitude, *angle), ([0, 1], Unknown::Input(0), 2));
            assert_eq!(*rotation, [[1.0, 0.0], [0.0, 1.0]]);
        }
        other => panic!("expected a polar pair, got {other:?}"),
    }
    let b2 = &plan.levels[1].blocks[0];
    assert!(matches!(
        b2.solution,
        Solution::Linear {
            row: 2,
            unknown: Unknown::Input(1),
            ..
        }
    ));
}

#[test]
fn rows_given_in_the_other_order_and_scaled_still_match_the_polar_pair() {
    let src = quote! {
        pub struct U;
        params { r }
        states { heading, east, north }
        inputs { turn, speed }
        dynamics {
            der(heading) = turn / r;
            der(east) = -(r * speed) * cos(heading) * 2.0;
            der(north) = sin(heading) * speed * r * (-2.0) + 0.5;
        }
        tracked { north, east }
        sacrificed { heading }
    };
    let d = labc_codegen::derive(src).unwrap();
    let c = d.controller.unwrap();
    let (plan, arena) = (c.plan, c.program.arena);
    match &plan.levels[0].blocks[0].solution {
        Solution::PolarPair {
            rows,
            coef,
            offsets,
            rotation,
            ..
        } => {
            // p = Mᵀ (b − d) / c must be ((b_east − 0)/(−2r), (b_north − 0.5)/(−2r)) at r = 3.
            let c = arena.eval(*coef, &[0.0, 0.0, 0.0, 0.0, 0.0, 3.0]);
            let b = |row: usize| if row == 1 { 1.5 } else { -0.7 };
            let d: Vec<f64> = offsets.iter().map(|&o| arena.eval(o, &[0.0; 8])).collect();
            let p: Vec<f64> = (0..2)
                .map(|i| {
                    (0..2)
                        .map(|j| rotation[i][j] * (b(rows[j]) - d[j]))
                        .sum::<f64>()
                        / c
                })
                .collect();
            assert!((p[0] - 1.5 / -6.0).abs() < 1e-15, "{p:?}");
            assert!((p[1] - (-0.7 - 0.5) / -6.0).abs() < 1e-15, "{p:?}");
        }
        other => panic!("expected a polar pair, got {other:?}"),
    }
}

#[test]
fn affine_split_separates_drift_and_input_columns() {
    let src = quote! {
        pub struct P;
        params { a }
        states { s, q }
        inputs { u1, u2 }
        dynamics {
            der(s) = -a * s + (1.0 + q^2) * u1 - u2 / a;
            der(q) = sin(s) * u2;
        }
    };
    let d = labc_codegen::derive(src).unwrap();
    let m = &d.model;
    let vals = [0.7, -0.4, 0.0, 0.0, 2.0]; // s, q, u1, u2, a
    let ar = &m.arena;
    assert!((ar.eval(m.f[0], &vals) - (-2.0 * 0.7)).abs() < 1e-15);
    assert!((ar.eval(m.g[0][0], &vals) - (1.0 + 0.16)).abs() < 1e-15);
    assert!((ar.eval(m.g[0][1], &vals) + 0.5).abs() < 1e-15);
    assert_eq!(ar.as_const(m.f[1]), Some(0.0));
    assert_eq!(ar.as_const(m.g[1][0]), Some(0.0));
    assert!((ar.eval(m.g[1][1], &vals) - 0.7f64.sin()).abs() < 1e-15);
    assert!(d.controller.is_none(), "no tracked states: model only");
}

//! Plants beyond the unicycle: block-triangular levels, checked against the Euler identities
//! derived by hand for each structure (perfect plant = the design model stepped by Euler).

use labc::Extrapolation;

labc::labc_model! {
    /// Input-triangular: `der(b)` alone decides `u2`, then `der(a)` decides `u1`.
    pub struct Triangular;
    params { p }
    states { a, b }
    inputs { u1, u2 }
    dynamics {
        der(a) = u1 + u2 - a;
        der(b) = p * u2;
    }
    tracked { a, b }
    sacrificed { }
}

labc::labc_model! {
    /// `der(a)` (no input) decides `s_ez`; `der(b)` decides `u1` with the *measured* `s`;
    /// level 2: `der(s)` decides `u2`.
    pub struct InputRowMeasured;
    params { }
    states { a, b, s }
    inputs { u1, u2 }
    dynamics {
        der(a) = 2.0 * s;
        der(b) = u1 + s;
        der(s) = u2;
    }
    tracked { a, b }
    sacrificed { s }
}

labc::labc_model! {
    /// Both tracked rows are input-free: `der(a)` decides `s_ez`, then `der(b)` decides `r_ez`
    /// with `s` at its reference; level 2 decides the inputs.
    pub struct ReferenceChain;
    params { }
    states { a, b, s, r }
    inputs { u1, u2 }
    dynamics {
        der(a) = s;
        der(b) = r + s;
        der(s) = u1;
        der(r) = u2;
    }
    tracked { a, b }
    sacrificed { s, r }
}

fn reference(n: usize, t: f64) -> [f64; 2] {
    let t = n as f64 * t;
    [1.0 + 0.5 * t.sin(), -0.3 * t + 0.2 * (2.0 * t).cos()]
}

#[test]
fn triangular_inputs_contract_every_error_by_exactly_k() {
    let (t, k) = (0.1, [0.6, 0.3]);
    let model = Triangular { p: -2.0 };
    let mut c = TriangularController::new(
        model,
        TriangularGains { a: k[0], b: k[1] },
        t,
        Extrapolation::Zero,
    )
    .unwrap();
    let mut x = [3.0, -1.0];
    for n in 0..100 {
        let (r, rn) = (reference(n, t), reference(n + 1, t));
        let u = c.step(&x, &r, &rn).unwrap();
        let d = model.derivative(&x, &u);
        let next = [x[0] + t * d[0], x[1] + t * d[1]];
        for i in 0..2 {
            let (e, en) = (r[i] - x[i], rn[i] - next[i]);
            assert!(
                (en - k[i] * e).abs() < 1e-12,
                "step {n}, state {i}: {en} vs {}",
                k[i] * e
            );
        }
        x = next;
    }
}

#[test]
fn an_input_row_uses_the_measured_sacrificed_state() {
    let (t, k) = (0.1, [0.5, 0.4, 0.3]);
    let gains = InputRowMeasuredGains {
        a: k[0],
        b: k[1],
        s: k[2],
    };
    let mut c =
        InputRowMeasuredController::new(InputRowMeasured {}, gains, t, Extrapolation::First)
            .unwrap();
    let mut x = [0.5, 2.0, -1.0];
    for n in 0..100 {
        let (r, rn) = (reference(n, t), reference(n + 1, t));
        let u = c.step(&x, &r, &rn).unwrap();
        let (s_ez, s_ez_next) = (
            c.sacrificed_reference()[0],
            c.sacrificed_reference_next()[0],
        );
        // Euler: a' = a + 2 T s, b' = b + T (u1 + s), s' = s + T u2.
        let next = [
            x[0] + 2.0 * t * x[2],
            x[1] + t * (u[0] + x[2]),
            x[2] + t * u[1],
        ];
        let e_a = (rn[0] - next[0]) - (k[0] * (r[0] - x[0]) + 2.0 * t * (s_ez - x[2]));
        let e_b = (rn[1] - next[1]) - k[1] * (r[1] - x[1]);
        let e_s = (s_ez_next - next[2]) - k[2] * (s_ez - x[2]);
        assert!(
            e_a.abs() < 1e-12 && e_b.abs() < 1e-12 && e_s.abs() < 1e-12,
            "step {n}: {e_a} {e_b} {e_s}"
        );
        x = next;
    }
}

#[test]
fn an_input_free_row_relates_references_decided_in_its_level() {
    let (t, k) = (0.1, [0.5, 0.4, 0.3, 0.2]);
    let gains = ReferenceChainGains {
        a: k[0],
        b: k[1],
        s: k[2],
        r: k[3],
    };
    let mut c =
        ReferenceChainController::new(ReferenceChain {}, gains, t, Extrapolation::Zero).unwrap();
    assert_eq!(ReferenceChainController::SACRIFICED_NAMES, ["s", "r"]);
    let mut x = [0.5, 2.0, -1.0, 0.7];
    for n in 0..100 {
        let (r, rn) = (reference(n, t), reference(n + 1, t));
        let u = c.step(&x, &r, &rn).unwrap();
        let [s_ez, r_ez] = c.sacrificed_reference();
        let [s_next, r_next] = c.sacrificed_reference_next();
        let next = [
            x[0] + t * x[2],
            x[1] + t * (x[3] + x[2]),
            x[2] + t * u[0],
            x[3] + t * u[1],
        ];
        // The b row's intended step is T (r_ez + s_ez): both sacrificed mismatches remain.
        let e_a = (rn[0] - next[0]) - (k[0] * (r[0] - x[0]) + t * (s_ez - x[2]));
        let e_b = (rn[1] - next[1]) - (k[1] * (r[1] - x[1]) + t * ((r_ez - x[3]) + (s_ez - x[2])));
        let e_s = (s_next - next[2]) - k[2] * (s_ez - x[2]);
        let e_r = (r_next - next[3]) - k[3] * (r_ez - x[3]);
        for (name, e) in [("a", e_a), ("b", e_b), ("s", e_s), ("r", e_r)] {
            assert!(e.abs() < 1e-12, "step {n}, {name}: {e}");
        }
        x = next;
    }
}

labc::labc_model! {
    /// `z` is sacrificed but no tracked row contains it, so no level decides it: internal dynamics.
    pub struct WithInternal;
    params { }
    states { a, b, z }
    inputs { u1, u2 }
    dynamics {
        der(a) = u1 - a;
        der(b) = u2 + a;
        der(z) = -z + a * b;
    }
    tracked { a, b }
    sacrificed { z }
}

#[test]
fn internal_dynamics_are_measured_and_have_no_gain() {
    // `WithInternalGains` has exactly the tracked states' fields (a `z` field would not compile here).
    let gains = WithInternalGains { a: 0.5, b: 0.2 };
    let mut c =
        WithInternalController::new(WithInternal {}, gains, 0.1, Extrapolation::Zero).unwrap();
    assert!(WithInternalController::SACRIFICED_NAMES.is_empty());
    let mut x = [1.0, -1.0, 3.0];
    for n in 0..50 {
        let (r, rn) = (reference(n, 0.1), reference(n + 1, 0.1));
        let u = c.step(&x, &r, &rn).unwrap();
        let d = WithInternal {}.derivative(&x, &u);
        let next = [x[0] + 0.1 * d[0], x[1] + 0.1 * d[1], x[2] + 0.1 * d[2]];
        assert!(((rn[0] - next[0]) - 0.5 * (r[0] - x[0])).abs() < 1e-12);
        assert!(((rn[1] - next[1]) - 0.2 * (r[1] - x[1])).abs() < 1e-12);
        x = next;
    }
}

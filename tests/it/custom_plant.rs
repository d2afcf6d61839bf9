//! A plant declared with names the shipped models do not use compiles and tracks.

use labc::core::harness::{simulate, SimConfig};
use labc::core::trajectory::Planar;
use labc::Extrapolation;

labc::labc_model! {
    /// A cart with a drift on its heading rate and a parameter.
    pub struct Cart;
    params { gain }
    states { px, py, heading }
    inputs { speed, turn }
    dynamics {
        der(px) = gain * speed * cos(heading);
        der(py) = gain * speed * sin(heading);
        der(heading) = 2.0 * turn - 0.1 * heading;
    }
    tracked { px, py }
    sacrificed { heading }
    discretization = euler;
    integral = 0;
    extrapolation = first;
}

/// Final tracking error of `controller` on a circle, simulated on its own model by RK4.
fn final_error_on_circle(model: Cart, controller: &mut CartController) -> f64 {
    let config = SimConfig {
        duration: 40.0,
        substeps: 20,
        limits: vec![None, None],
        disturbances: vec![],
    };
    let circle = Planar::Circle {
        center: [0.0, 0.0],
        radius: 1.5,
        omega: 0.3,
        phase: 0.0,
    };
    let trace = simulate(&model, &[0.5, -0.5, 0.0], controller, &circle, &config).unwrap();
    assert_eq!(trace.state_names, ["px", "py", "heading"]);
    let last = trace.time.len() - 1;
    (trace.reference[last][0] - trace.states[last][0])
        .hypot(trace.reference[last][1] - trace.states[last][1])
}

#[test]
fn custom_plant_tracks_a_circle_on_its_own_model() {
    let model = Cart { gain: 1.5 };
    assert_eq!(Cart::STATE_NAMES, ["px", "py", "heading"]);
    assert_eq!(Cart::INPUT_NAMES, ["speed", "turn"]);
    assert_eq!(CartController::DEFAULT_EXTRAPOLATION, Extrapolation::First);
    let mut c = CartController::new(
        model,
        CartGains {
            px: 0.7,
            py: 0.7,
            heading: 0.5,
        },
        0.05,
        CartController::DEFAULT_EXTRAPOLATION,
    )
    .unwrap();
    let e = final_error_on_circle(model, &mut c);
    // RK4 plant vs Euler design: a small residual, far below the 1 m initial error.
    assert!(e < 0.01, "final error {e}");
}

#[test]
fn model_split_into_f_and_g() {
    let m = Cart { gain: 2.0 };
    let x = [0.1, 0.2, 0.3];
    assert_eq!(m.drift(&x), [0.0, 0.0, -0.1 * 0.3]);
    let g = m.input_matrix(&x);
    assert_eq!(
        g,
        [
            [2.0 * 0.3f64.cos(), 0.0],
            [2.0 * 0.3f64.sin(), 0.0],
            [0.0, 2.0]
        ]
    );
    let u = [0.4, -0.5];
    let dx = m.derivative(&x, &u);
    for i in 0..3 {
        let affine = m.drift(&x)[i] + g[i][0] * u[0] + g[i][1] * u[1];
        assert!((dx[i] - affine).abs() < 1e-15);
    }
}

#[test]
fn a_negative_pivot_still_tracks_and_a_zero_pivot_holds_the_cart_flagged() {
    // c = gain < 0: the cart drives "backwards" along its heading; the polar pair divides by c.
    let model = Cart { gain: -1.5 };
    let mut c = CartController::new(
        model,
        CartGains::uniform(0.6),
        0.05,
        labc::Extrapolation::First,
    )
    .unwrap();
    let e = final_error_on_circle(model, &mut c);
    assert!(e < 0.01, "final error {e}");
    // Where the pivot vanishes every speed is a least-squares best of the position rows: the
    // cart is held (speed 0, the heading reference held, at first where the heading is
    // measured, its drift 0.1·heading cancelled by turn = 0.05·heading), and the step is
    // flagged, not failed.
    for heading in [0.0, 0.3] {
        let mut c = CartController::new(
            Cart { gain: 0.0 },
            CartGains::uniform(0.6),
            0.05,
            labc::Extrapolation::Zero,
        )
        .unwrap();
        let u = c
            .step(&[0.0, 0.0, heading], &[1.0, 0.0], &[1.0, 0.1])
            .unwrap();
        assert_eq!(u[0], 0.0);
        assert!((u[1] - 0.05 * heading).abs() < 1e-15, "{u:?}");
        assert!(labc::Controller::clamped(&c));
    }
    // A usable pivot again: exact, unflagged.
    let mut c = CartController::new(
        Cart { gain: 1.0 },
        CartGains::uniform(0.6),
        0.05,
        labc::Extrapolation::Zero,
    )
    .unwrap();
    c.step(&[0.0; 3], &[1.0, 0.0], &[1.0, 0.1]).unwrap();
    assert!(!labc::Controller::clamped(&c));
}

#[test]
fn a_non_finite_parameter_is_rejected_at_construction() {
    let e = CartController::new(
        Cart { gain: f64::NAN },
        CartGains::uniform(0.5),
        0.1,
        Extrapolation::Zero,
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            labc::DesignError::NonFiniteParameter { name: "gain", .. }
        ),
        "{e:?}"
    );
    let m: &dyn labc::Model = &Cart { gain: 1.0 };
    assert_eq!((m.state_dim(), m.input_dim()), (3, 2));
}

/// Generated code must not pick up a user's own `Ok`, `Err` or `Result` in scope.
mod hygiene {
    #[allow(dead_code)]
    enum Shadow {
        Ok,
        Err,
    }
    #[allow(unused_imports)]
    use Shadow::{Err, Ok};
    #[allow(dead_code)]
    type Result = ();

    labc::labc_model! {
        /// A line follower.
        pub struct Shadowed;
        params { }
        states { x }
        inputs { u }
        dynamics { der(x) = u; }
        tracked { x }
        sacrificed { }
    }
}

#[test]
fn generated_code_is_hygienic() {
    let mut c = hygiene::ShadowedController::new(
        hygiene::Shadowed {},
        hygiene::ShadowedGains { x: 0.5 },
        0.1,
        Extrapolation::Zero,
    )
    .unwrap();
    // x_{n+1} = x_n + T u = z_ref,n+1 − k (z_ref,n − x_n): u = (1 − 0.5·1 − 0)/0.1.
    assert_eq!(c.step(&[0.0], &[1.0], &[1.0]).unwrap(), [5.0]);
}

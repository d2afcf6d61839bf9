//! Integral action of order 1 (paper eq. (37)): on the design model the error obeys
//! `e_{n+1} = (1 + k − K_I T) e_n − k e_{n−1}`; a constant model mismatch is rejected; the gain
//! is checked against the error poles; the anti-windup freezes and clamps the integral. Orders 2
//! and 3 follow their repeated-sum recursions and reject ramp and quadratic mismatches.

use labc::codegen::interpret::Interpreter;
use labc::codegen::{derive, find_models};
use labc::prelude::*;

labc::labc_model! {
    /// `ẋ = u` with integral action on x.
    pub struct Integrator;
    params { }
    states { x }
    inputs { u }
    dynamics {
        der(x) = u;
    }
    tracked { x }
    sacrificed { }
    integral = 1;
}

labc::labc_model! {
    /// The unicycle with integral action on x and y.
    pub struct IntegralUnicycle;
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
    integral = 1;
}

labc::labc_model! {
    /// `ẋ = u` with integral action of order 2 on x.
    pub struct Integrator2;
    params { }
    states { x }
    inputs { u }
    dynamics {
        der(x) = u;
    }
    tracked { x }
    sacrificed { }
    integral = 2;
}

labc::labc_model! {
    /// `ẋ = u` with integral action of order 3 on x.
    pub struct Integrator3;
    params { }
    states { x }
    inputs { u }
    dynamics {
        der(x) = u;
    }
    tracked { x }
    sacrificed { }
    integral = 3;
}

const T: f64 = 0.1;

fn reference(t: f64) -> f64 {
    1.0 + 0.5 * (0.4 * t).sin()
}

#[test]
fn on_the_design_model_the_error_follows_the_second_order_recursion() {
    let (k, ki) = (0.6, 2.0);
    let mut c = IntegratorController::new(
        Integrator {},
        IntegratorGains::uniform(k),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    c.set_integral(IntegratorIntegralGains::uniform(ki, 10.0))
        .unwrap();
    let mut x = 3.0;
    let mut errors = Vec::new();
    for n in 0..100 {
        let t = n as f64 * T;
        let u = c.step(&[x], &[reference(t)], &[reference(t + T)]).unwrap();
        errors.push(reference(t) - x);
        x += T * u[0];
    }
    for n in 1..errors.len() - 1 {
        let want = (1.0 + k - ki * T) * errors[n] - k * errors[n - 1];
        assert!((errors[n + 1] - want).abs() < 1e-12, "step {n}");
    }
}

#[test]
fn a_constant_mismatch_is_rejected_with_integral_action_only() {
    let (k, ki, bias) = (0.6, 2.0, 0.5);
    let run = |integral: bool| {
        let mut c = IntegratorController::new(
            Integrator {},
            IntegratorGains::uniform(k),
            T,
            Extrapolation::Zero,
        )
        .unwrap();
        if integral {
            c.set_integral(IntegratorIntegralGains::uniform(ki, 10.0))
                .unwrap();
        }
        let mut x = 0.0;
        for _ in 0..600 {
            let u = c.step(&[x], &[2.0], &[2.0]).unwrap();
            // The true plant has a bias the design model does not know.
            x += T * (u[0] + bias);
        }
        2.0 - x
    };
    // Without: e = k e − T b, so e → −T b / (1 − k).
    assert!((run(false) + T * bias / (1.0 - k)).abs() < 1e-9);
    assert!(run(true).abs() < 1e-9, "{}", run(true));
}

#[test]
fn integral_gains_are_checked_against_the_error_poles() {
    let k = 0.5;
    let mut c = IntegralUnicycleController::new(
        IntegralUnicycle {},
        IntegralUnicycleGains::uniform(k),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    // 0 ≤ K_I T < 2 (1 + k) = 3.
    assert!(c
        .set_integral(IntegralUnicycleIntegralGains::uniform(29.9, 1.0))
        .is_ok());
    for bad in [30.0, -1.0, f64::NAN] {
        let e = c
            .set_integral(IntegralUnicycleIntegralGains::uniform(bad, 1.0))
            .unwrap_err();
        assert!(
            matches!(e, DesignError::UnstableIntegral { state: "x", .. }),
            "{e}"
        );
    }
    let e = c
        .set_integral(IntegralUnicycleIntegralGains::uniform(1.0, 0.0))
        .unwrap_err();
    assert!(matches!(
        e,
        DesignError::InvalidAntiWindup { name: "window", .. }
    ));
}

#[test]
fn anti_windup_freezes_and_clamps_the_integral() {
    let mut c = IntegratorController::new(
        Integrator {},
        IntegratorGains::uniform(0.5),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    c.set_integral(IntegratorIntegralGains {
        ki: [1.0],
        window: 0.5,
        limit: 0.02,
        back_calculation: 1.0,
    })
    .unwrap();
    // |e| = 2 > window: frozen.
    c.step(&[0.0], &[2.0], &[2.0]).unwrap();
    assert_eq!(c.integrator(), [0.0]);
    // |e| = 0.4: integrates T e = 0.04, clamped to 0.02.
    c.step(&[1.6], &[2.0], &[2.0]).unwrap();
    assert_eq!(c.integrator(), [0.02]);
    // A failed step leaves the integrator alone; reset clears it.
    assert!(c.step(&[f64::NAN], &[2.0], &[2.0]).is_err());
    assert_eq!(c.integrator(), [0.02]);
    c.reset();
    assert_eq!(c.integrator(), [0.0]);
}

#[test]
fn the_interpreter_runs_integral_action_as_compiled() {
    let d = find_models(include_str!("integral.rs"))
        .unwrap()
        .into_iter()
        .map(|b| derive(b).unwrap())
        .find(|d| d.model.name == "IntegralUnicycle")
        .unwrap();
    let p = &d.controller.as_ref().unwrap().program;
    let k = [0.7, 0.6, 0.8];
    let mut interp = Interpreter::new(&d.model, p, &[], &k, T, Some(Extrapolation::First)).unwrap();
    interp
        .set_integral(&labc::codegen::interpret::IntegralSettings {
            ki: vec![1.5, 2.5],
            window: 0.8,
            limit: 3.0,
            back_calculation: 1.0,
        })
        .unwrap();
    let mut c = IntegralUnicycleController::new(
        IntegralUnicycle {},
        IntegralUnicycleGains::from_array(k),
        T,
        Extrapolation::First,
    )
    .unwrap();
    c.set_integral(IntegralUnicycleIntegralGains {
        ki: [1.5, 2.5],
        window: 0.8,
        limit: 3.0,
        back_calculation: 1.0,
    })
    .unwrap();
    let mut x = [0.3, -0.2, 0.4];
    for n in 0..300 {
        let t = n as f64 * T;
        let (r, rn) = ([reference(t), 0.2 * t], [reference(t + T), 0.2 * (t + T)]);
        let a = c.step(&x, &r, &rn).unwrap();
        let b = interp.step(&x, &r, &rn).unwrap();
        assert_eq!(
            a.map(f64::to_bits).to_vec(),
            b.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            "step {n}"
        );
        let d = IntegralUnicycle {}.derivative(&x, &a);
        for i in 0..3 {
            x[i] += T * (d[i] + 0.05);
        }
    }
}

/// Runs `step` on `ẋ = u + d(t)` tracking the constant 2 from 0 and returns the errors.
fn errors_with_drift(
    step: &mut dyn FnMut(f64) -> f64,
    drift: impl Fn(f64) -> f64,
    steps: usize,
) -> Vec<f64> {
    let mut x = 0.0;
    let mut out = Vec::new();
    for n in 0..steps {
        out.push(2.0 - x);
        let u = step(x);
        x += T * (u + drift(n as f64 * T));
    }
    out
}

#[test]
fn higher_orders_follow_their_repeated_sums() {
    // On the design model e_n+1 = k e_n − Σ_j K_j U^(j)_n+1 with U^(1)_n+1 = U^(1)_n + T e_n
    // and U^(j)_n+1 = U^(j)_n + T U^(j−1)_n.
    let (k, ki) = (0.6, [1.5, 0.8, 0.3]);
    let mut c2 = Integrator2Controller::new(
        Integrator2 {},
        Integrator2Gains::uniform(k),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    c2.set_integral(Integrator2IntegralGains {
        ki: [ki[0]],
        ki2: [ki[1]],
        window: f64::INFINITY,
        limit: f64::INFINITY,
        back_calculation: 1.0,
    })
    .unwrap();
    let mut c3 = Integrator3Controller::new(
        Integrator3 {},
        Integrator3Gains::uniform(k),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    c3.set_integral(Integrator3IntegralGains {
        ki: [ki[0]],
        ki2: [ki[1]],
        ki3: [ki[2]],
        window: f64::INFINITY,
        limit: f64::INFINITY,
        back_calculation: 1.0,
    })
    .unwrap();
    for (q, errors) in [
        (
            2,
            errors_with_drift(
                &mut |x| c2.step(&[x], &[2.0], &[2.0]).unwrap()[0],
                |_| 0.0,
                200,
            ),
        ),
        (
            3,
            errors_with_drift(
                &mut |x| c3.step(&[x], &[2.0], &[2.0]).unwrap()[0],
                |_| 0.0,
                200,
            ),
        ),
    ] {
        let mut u = [0.0; 3];
        for n in 0..errors.len() - 1 {
            let mut next = u;
            next[0] = u[0] + T * errors[n];
            for j in 1..q {
                next[j] = u[j] + T * u[j - 1];
            }
            u = next;
            let want = k * errors[n] - (0..q).map(|j| ki[j] * u[j]).sum::<f64>();
            assert!((errors[n + 1] - want).abs() < 1e-12, "order {q}, step {n}");
        }
    }
}

#[test]
fn each_order_rejects_one_more_degree_of_drift() {
    // A drift d(t) = c t (a ramp mismatch): order 1 leaves an error, order 2 removes it; a
    // quadratic drift needs order 3.
    let k = 0.5;
    let mut c1 = IntegratorController::new(
        Integrator {},
        IntegratorGains::uniform(k),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    c1.set_integral(IntegratorIntegralGains::uniform(1.0, f64::INFINITY))
        .unwrap();
    let mut c2 = Integrator2Controller::new(
        Integrator2 {},
        Integrator2Gains::uniform(k),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    c2.set_integral(Integrator2IntegralGains {
        ki: [1.0],
        ki2: [0.3],
        ..Integrator2IntegralGains::uniform(0.0, f64::INFINITY)
    })
    .unwrap();
    let mut c3 = Integrator3Controller::new(
        Integrator3 {},
        Integrator3Gains::uniform(k),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    c3.set_integral(Integrator3IntegralGains {
        ki: [1.0],
        ki2: [0.3],
        ki3: [0.03],
        ..Integrator3IntegralGains::uniform(0.0, f64::INFINITY)
    })
    .unwrap();
    // The error after 150 s under the drift, through the `Controller` trait (reset first).
    let last = |c: &mut dyn Controller, drift: &dyn Fn(f64) -> f64| {
        c.reset();
        let mut step = |x: f64| {
            let input = StepInput {
                time: 0.0,
                state: &[x],
                measured_inputs: &[],
                reference: Reference {
                    now: &[2.0],
                    next: &[2.0],
                    rate: &[0.0],
                    accel: &[0.0],
                    preview: &[],
                },
            };
            let mut u = [0.0];
            c.step(&input, &mut u).unwrap();
            u[0]
        };
        *errors_with_drift(&mut step, drift, 1500).last().unwrap()
    };
    let ramp = |t: f64| 0.01 * t;
    let quadratic = |t: f64| 0.001 * t * t;
    let (e1, e2) = (last(&mut c1, &ramp), last(&mut c2, &ramp));
    let (e2q, e3q) = (last(&mut c2, &quadratic), last(&mut c3, &quadratic));
    assert!(
        e1.abs() > 5e-4 && e2.abs() < 1e-8,
        "ramp: order 1 {e1}, order 2 {e2}"
    );
    assert!(
        e2q.abs() > 3e-4 && e3q.abs() < 1e-8,
        "quadratic: order 2 {e2q}, order 3 {e3q}"
    );
}

#[test]
fn higher_order_gains_are_checked_against_their_polynomial() {
    let mut c = Integrator2Controller::new(
        Integrator2 {},
        Integrator2Gains::uniform(0.5),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    let gains = |ki, ki2| Integrator2IntegralGains {
        ki: [ki],
        ki2: [ki2],
        window: 1.0,
        limit: 1.0,
        back_calculation: 1.0,
    };
    assert!(c.set_integral(gains(1.0, 0.3)).is_ok());
    // Only a second-order gain: z (z − 1)² − k (z − 1)² + K_2 T² z has a root at z ≥ 1.
    let e = c.set_integral(gains(0.0, 0.3)).unwrap_err();
    assert!(
        matches!(
            e,
            DesignError::UnstableIntegrals {
                state: "x",
                order: 2,
                ..
            }
        ),
        "{e}"
    );
    assert!(c.set_integral(gains(40.0, 0.1)).is_err());
    assert!(c.set_integral(gains(f64::NAN, 0.1)).is_err());
}

#[test]
fn the_interpreter_runs_third_order_integral_action_as_compiled() {
    let d = find_models(include_str!("integral.rs"))
        .unwrap()
        .into_iter()
        .map(|b| derive(b).unwrap())
        .find(|d| d.model.name == "Integrator3")
        .unwrap();
    let p = &d.controller.as_ref().unwrap().program;
    let mut interp = Interpreter::new(&d.model, p, &[], &[0.6], T, None).unwrap();
    interp
        .set_integral(&labc::codegen::interpret::IntegralSettings {
            ki: vec![1.5, 0.8, 0.3],
            window: 0.5,
            limit: 0.4,
            back_calculation: 1.0,
        })
        .unwrap();
    let mut c = Integrator3Controller::new(
        Integrator3 {},
        Integrator3Gains::uniform(0.6),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    c.set_integral(Integrator3IntegralGains {
        ki: [1.5],
        ki2: [0.8],
        ki3: [0.3],
        window: 0.5,
        limit: 0.4,
        back_calculation: 1.0,
    })
    .unwrap();
    let mut x = 1.7;
    for n in 0..300 {
        let t = n as f64 * T;
        let a = c.step(&[x], &[reference(t)], &[reference(t + T)]).unwrap();
        let b = interp
            .step(&[x], &[reference(t)], &[reference(t + T)])
            .unwrap();
        assert_eq!(a[0].to_bits(), b[0].to_bits(), "step {n}");
        x += T * (a[0] + 0.1 * t);
    }
    assert!(c.integrator().iter().all(|u| u.abs() <= 0.4));
}

#[test]
fn back_calculation_unwinds_the_integral_by_the_undelivered_push() {
    // T g_z(x) (u_applied − u_n) on the unicycle's x, y rows is T (cos θ, sin θ) ΔV; each
    // integral moves by β Δz / K_I toward zero, never past it. The interpreter agrees.
    let d = find_models(include_str!("integral.rs"))
        .unwrap()
        .into_iter()
        .map(|b| derive(b).unwrap())
        .find(|d| d.model.name == "IntegralUnicycle")
        .unwrap();
    let p = &d.controller.as_ref().unwrap().program;
    let k = [0.5, 0.5, 0.5];
    let (ki, beta) = (2.0, 0.5);
    let mut interp = Interpreter::new(&d.model, p, &[], &k, T, None).unwrap();
    interp
        .set_integral(&labc::codegen::interpret::IntegralSettings {
            ki: vec![ki, ki],
            window: 1.0,
            limit: 10.0,
            back_calculation: beta,
        })
        .unwrap();
    let mut c = IntegralUnicycleController::new(
        IntegralUnicycle {},
        IntegralUnicycleGains::from_array(k),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    c.set_integral(IntegralUnicycleIntegralGains {
        ki: [ki, ki],
        window: 1.0,
        limit: 10.0,
        back_calculation: beta,
    })
    .unwrap();
    let theta = 0.4f64;
    let x = [0.0, 0.0, theta];
    // Two steps with the robot behind its reference (e > 0 on both axes): U grows positive.
    for _ in 0..2 {
        let a = c.step(&x, &[0.5, 0.3], &[0.52, 0.31]).unwrap();
        let b = interp.step(&x, &[0.5, 0.3], &[0.52, 0.31]).unwrap();
        assert_eq!(a.to_vec(), b);
    }
    let before = c.integrator();
    assert!(before[0] > 0.0 && before[1] > 0.0, "{before:?}");
    let u = c.step(&x, &[0.5, 0.3], &[0.52, 0.31]).unwrap();
    let _ = interp.step(&x, &[0.5, 0.3], &[0.52, 0.31]).unwrap();
    let before = c.integrator();
    // The actuator delivers 1 % less speed than commanded: Δz = T (cos θ, sin θ) (−0.01 V).
    let applied = [0.99 * u[0], u[1]];
    c.applied(&applied);
    interp.applied(&applied);
    let dv = applied[0] - u[0];
    let want = [
        (before[0] + beta * T * theta.cos() * dv / ki).max(0.0),
        (before[1] + beta * T * theta.sin() * dv / ki).max(0.0),
    ];
    let got = c.integrator();
    for i in 0..2 {
        assert!((got[i] - want[i]).abs() < 1e-15, "{got:?} vs {want:?}");
        assert!(got[i] < before[i]);
    }
    // Told twice, or a push in the integral's own direction: nothing changes.
    c.applied(&[0.5 * u[0], u[1]]);
    assert_eq!(c.integrator(), got);
    let _ = c.step(&x, &[0.5, 0.3], &[0.52, 0.31]).unwrap();
    let held = c.integrator();
    c.applied(&[2.0 * u[0], u[1]]);
    assert_eq!(c.integrator(), held);
    // A gain outside [0, 1] is rejected.
    let mut bad = c.integral_gains();
    bad.back_calculation = 1.5;
    assert!(matches!(
        c.set_integral(bad),
        Err(DesignError::InvalidAntiWindup {
            name: "back_calculation",
            ..
        })
    ));
}

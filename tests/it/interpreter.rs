//! The interpreter of the controller program computes, to the bit, what the macro's compiled
//! controller computes: the paper's models in every discretisation (with integral action and
//! back-calculation where they have it), the vessel and the cascade plants of the tests, on
//! random states and references, over many steps (so the memory is exercised too).

use labc::codegen::interpret::{Interpreter, SetupError};
use labc::codegen::{derive, find_models, Derived};
use labc::models::{
    DynamicPreset, PioneerContinuous, PioneerContinuousController, PioneerContinuousGains,
    PioneerDynamicContinuousController, PioneerDynamicContinuousGains, PioneerDynamicController,
    PioneerDynamicGains, PioneerDynamicPredictiveController, PioneerDynamicPredictiveGains,
    PioneerExact, PioneerExactController, PioneerExactGains, PioneerExactIntegralGains,
    PioneerKinematic, PioneerKinematicController, PioneerKinematicGains, PioneerKinematicIntegral,
    PioneerKinematicIntegralController, PioneerKinematicIntegralGains,
    PioneerKinematicIntegralIntegralGains, PioneerTrapezoidal, PioneerTrapezoidalController,
    PioneerTrapezoidalGains, Vessel, VesselController, VesselGains,
};
use labc::{Controller, Extrapolation, Reference, StepInput};

use crate::common;
use common::Lcg;

labc::labc_model! {
    /// The dynamic robot in continuous time with analytic reference rates (chain rule through
    /// three levels).
    pub struct DynamicAnalytic;
    params { a1, a2, a3, a4, a5, a6 }
    states { x, y, theta, v, w }
    inputs { vc, wc }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
        der(v) = a3 / a1 * w^2 - a4 / a1 * v + vc / a1;
        der(w) = -a5 / a2 * v * w - a6 / a2 * w + wc / a2;
    }
    tracked { x, y }
    sacrificed { theta, v, w }
    discretization = continuous;
    reference_rates = analytic;
}

labc::labc_model! {
    /// A unicycle whose speed is scaled by `g`: the pivot of its polar pair.
    pub struct ScaledDrive;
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
}

labc::labc_model! {
    /// A row reached through `sinh` of a sacrificed state scaled by `g` (a scalar block), and a
    /// row coupling two inputs through `c` (a square block whose determinant is `1 − c²`).
    pub struct Vanishing;
    params { g, c }
    states { x, s, p, q }
    inputs { u, a, b }
    dynamics {
        der(x) = g * sinh(s) + 0.1 * x;
        der(s) = u;
        der(p) = a + c * b;
        der(q) = c * a + b + p;
    }
    tracked { x, p, q }
    sacrificed { s }
}

fn model(source: &str, name: &str) -> Derived {
    find_models(source)
        .unwrap()
        .into_iter()
        .map(|b| derive(b).unwrap())
        .find(|d| d.model.name == name)
        .unwrap_or_else(|| panic!("no model {name}"))
}

fn compare(
    d: &Derived,
    compiled: &mut dyn Controller,
    params: &[f64],
    gains: &[f64],
    order: Extrapolation,
) {
    compare_with(d, compiled, params, gains, order, None);
}

/// As [`compare`], with integral action `(K per tracked state and order, window, limit)` set on
/// the interpreter (the compiled controller has it already), and the commands told back as
/// applied after a ±0.5 clamp.
fn compare_with(
    d: &Derived,
    compiled: &mut dyn Controller,
    params: &[f64],
    gains: &[f64],
    order: Extrapolation,
    integral: Option<(&[f64], f64, f64)>,
) {
    let c = d.controller.as_ref().unwrap();
    let mut interp = Interpreter::new(
        &d.model,
        &c.program,
        params,
        gains,
        compiled.period(),
        Some(order),
    )
    .unwrap();
    if let Some((ki, window, limit)) = integral {
        interp
            .set_integral(&labc::codegen::interpret::IntegralSettings {
                ki: ki.to_vec(),
                window,
                limit,
                back_calculation: 1.0,
            })
            .unwrap();
    }
    let continuous = c.program.continuous();
    let accelerations = c.program.reads_accelerations();
    let (nx, nt, nu) = (
        d.model.states.len(),
        d.model.design.as_ref().unwrap().tracked.len(),
        d.model.inputs.len(),
    );
    let mut rng = Lcg(17);
    let zeros = vec![0.0; nt];
    let mut ok = 0;
    for n in 0..400 {
        let mut state: Vec<f64> = (0..nx).map(|_| 2.0 * rng.unit()).collect();
        if n % 41 == 7 {
            state[0] = f64::INFINITY;
        }
        let now: Vec<f64> = (0..nt).map(|_| 2.0 * rng.unit()).collect();
        let next: Vec<f64> = now.iter().map(|r| r + 0.1 * rng.unit()).collect();
        let accel: Vec<f64> = (0..nt).map(|_| 0.3 * rng.unit()).collect();
        let measured: Vec<Option<f64>> = (0..nu)
            .map(|j| (n % 3 == 0 && j == 0).then(|| 0.4 * rng.unit()))
            .collect();
        // A continuous-time design reads the rates where a discrete one reads the next values.
        let input = StepInput {
            time: 0.0,
            state: &state,
            measured_inputs: &measured,
            reference: Reference {
                now: &now,
                next: &next,
                rate: if continuous { &next } else { &zeros },
                accel: &accel,
                preview: &[],
            },
        };
        let mut u = vec![0.0; nu];
        let a = compiled.step(&input, &mut u);
        // A predictive design reads the references further ahead: here extrapolated from the
        // value, rate and acceleration, as the compiled step does without a preview.
        let mut ahead = vec![0.0; c.program.ahead() * nt];
        labc::core::fill_reference_ahead(&input.reference, compiled.period(), &mut ahead);
        let mut v = vec![0.0; nu];
        let b = interp
            .step_ahead_into(
                &state,
                &now,
                &next,
                if accelerations { &accel } else { &[] },
                &ahead,
                &measured,
                &mut v,
            )
            .map(|()| v);
        if a.is_ok() {
            let applied: Vec<f64> = u.iter().map(|v| v.clamp(-0.5, 0.5)).collect();
            compiled.applied(&applied);
            interp.applied(&applied);
        }
        match (a, b) {
            (Ok(()), Ok(v)) => {
                let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(&u),
                    bits(&v),
                    "{} step {n}: {u:?} vs {v:?}",
                    d.model.name
                );
                assert_eq!(
                    compiled.clamped(),
                    interp.clamped(),
                    "{} step {n}: the flag",
                    d.model.name
                );
                ok += 1;
            }
            (Err(_), Err(_)) => {}
            (a, b) => panic!("{} step {n}: {a:?} vs {b:?}", d.model.name),
        }
    }
    assert!(ok > 350, "{ok}");
}

#[test]
fn the_interpreter_is_the_compiled_controller() {
    let pioneer = include_str!("../../labc-models/src/pioneer.rs");
    let vessel = include_str!("../../labc-models/src/vessel.rs");
    for order in [
        Extrapolation::Zero,
        Extrapolation::First,
        Extrapolation::Second,
    ] {
        let k = [0.9, 0.8, 0.7];
        let mut c = PioneerKinematicController::new(
            PioneerKinematic {},
            PioneerKinematicGains::from_array(k),
            0.1,
            order,
        )
        .unwrap();
        compare(&model(pioneer, "PioneerKinematic"), &mut c, &[], &k, order);

        let p = DynamicPreset::P3dx.model();
        let k = [0.5, 0.6, 0.7, 0.8, 0.3];
        let mut c =
            PioneerDynamicController::new(p, PioneerDynamicGains::from_array(k), 0.1, order)
                .unwrap();
        let params = p.param_values();
        compare(
            &model(pioneer, "PioneerDynamic"),
            &mut c,
            &params,
            &k,
            order,
        );

        // Its predictive design: predictions, input laws and the memory of past decisions.
        let p = DynamicPreset::P3dx.predictive_model();
        let mut c = PioneerDynamicPredictiveController::new(
            p,
            PioneerDynamicPredictiveGains::from_array(k),
            0.1,
            order,
        )
        .unwrap();
        compare(
            &model(pioneer, "PioneerDynamicPredictive"),
            &mut c,
            &params,
            &k,
            order,
        );

        let v = Vessel::NOMINAL;
        let k = [0.95, 0.9, 0.85, 0.8, 0.75];
        let mut c = VesselController::new(v, VesselGains::from_array(k), 0.1, order).unwrap();
        let params = v.param_values();
        compare(&model(vessel, "Vessel"), &mut c, &params, &k, order);
    }
}

#[test]
fn the_interpreter_is_the_compiled_controller_in_every_discretisation() {
    // C1 (continuous), C3 (trapezoidal, measured inputs), C4 (the dynamic robot in continuous
    // time), C5 (the exact map with integral action and back-calculation) and C2 with integral
    // action.
    let pioneer = include_str!("../../labc-models/src/pioneer.rs");
    let order = Extrapolation::Zero;
    let k = [2.0, 1.5, 3.0];
    let mut c = PioneerContinuousController::new(
        PioneerContinuous {},
        PioneerContinuousGains::from_array(k),
        0.1,
        order,
    )
    .unwrap();
    compare(&model(pioneer, "PioneerContinuous"), &mut c, &[], &k, order);
    let k = [0.8, 0.7, 0.6];
    let mut c = PioneerTrapezoidalController::new(
        PioneerTrapezoidal {},
        PioneerTrapezoidalGains::from_array(k),
        0.1,
        order,
    )
    .unwrap();
    compare(
        &model(pioneer, "PioneerTrapezoidal"),
        &mut c,
        &[],
        &k,
        order,
    );
    let p = DynamicPreset::P3dx.model();
    let k = [3.0, 3.0, 6.0, 10.0, 10.0];
    let mut c = PioneerDynamicContinuousController::new(
        p.into(),
        PioneerDynamicContinuousGains::from_array(k),
        0.1,
        order,
    )
    .unwrap();
    let params = p.param_values();
    compare(
        &model(pioneer, "PioneerDynamicContinuous"),
        &mut c,
        &params,
        &k,
        order,
    );
    let mut c = DynamicAnalyticController::new(
        DynamicAnalytic {
            a1: p.a1,
            a2: p.a2,
            a3: p.a3,
            a4: p.a4,
            a5: p.a5,
            a6: p.a6,
        },
        DynamicAnalyticGains::from_array(k),
        0.1,
        order,
    )
    .unwrap();
    let own = include_str!("interpreter.rs");
    compare(&model(own, "DynamicAnalytic"), &mut c, &params, &k, order);
    let k = [0.6, 0.5, 0.4];
    let mut c = PioneerExactController::new(
        PioneerExact {},
        PioneerExactGains::from_array(k),
        0.1,
        order,
    )
    .unwrap();
    c.set_integral(PioneerExactIntegralGains {
        ki: [0.8, 1.2],
        window: 0.7,
        limit: 0.3,
        back_calculation: 1.0,
    })
    .unwrap();
    compare_with(
        &model(pioneer, "PioneerExact"),
        &mut c,
        &[],
        &k,
        order,
        Some((&[0.8, 1.2], 0.7, 0.3)),
    );
    let k = [0.9, 0.8, 0.7];
    let mut c = PioneerKinematicIntegralController::new(
        PioneerKinematicIntegral {},
        PioneerKinematicIntegralGains::from_array(k),
        0.1,
        order,
    )
    .unwrap();
    c.set_integral(PioneerKinematicIntegralIntegralGains {
        ki: [0.5, 0.5],
        window: 0.5,
        limit: 0.2,
        back_calculation: 1.0,
    })
    .unwrap();
    compare_with(
        &model(pioneer, "PioneerKinematicIntegral"),
        &mut c,
        &[],
        &k,
        order,
        Some((&[0.5, 0.5], 0.5, 0.2)),
    );
}

/// Where a pivot vanishes both take the same least-squares best and flag it, to the bit: a polar
/// pair's pivot (`g = 0`: the heading held, the speed 0), a scalar block's (`g = 0`: the
/// sacrificed state held where it is measured) and a square block's determinant (`c = ±1`:
/// `A⁺ b`); and with usable pivots the same exact commands, unflagged.
#[test]
fn a_vanishing_pivot_takes_the_same_fallback_in_the_interpreter() {
    let own = include_str!("interpreter.rs");
    for order in [Extrapolation::Zero, Extrapolation::First] {
        for g in [0.0, 1.3] {
            let k = [0.6, 0.5, 0.4];
            let mut c = ScaledDriveController::new(
                ScaledDrive { g },
                ScaledDriveGains::from_array(k),
                0.1,
                order,
            )
            .unwrap();
            compare(&model(own, "ScaledDrive"), &mut c, &[g], &k, order);
        }
        for (g, cc) in [(0.0, 0.4), (1.2, 1.0), (0.7, -1.0), (0.9, 0.3)] {
            let k = [0.6, 0.5, 0.4, 0.7];
            let mut c = VanishingController::new(
                Vanishing { g, c: cc },
                VanishingGains::from_array(k),
                0.1,
                order,
            )
            .unwrap();
            compare(&model(own, "Vanishing"), &mut c, &[g, cc], &k, order);
        }
    }
    // The fallbacks are what they say: a fresh drive with g = 0 holds the measured heading and
    // commands speed 0, flagged.
    let mut c = ScaledDriveController::new(
        ScaledDrive { g: 0.0 },
        ScaledDriveGains::uniform(0.5),
        0.1,
        Extrapolation::Zero,
    )
    .unwrap();
    let u = c.step(&[0.2, -0.1, 0.4], &[1.0, 1.0], &[1.1, 1.0]).unwrap();
    assert_eq!(u, [0.0, 0.0]);
    assert!(c.clamped());
    assert_eq!(c.sacrificed_reference(), [0.4]);
}

#[test]
fn the_interpreter_rejects_what_new_rejects() {
    let d = model(
        include_str!("../../labc-models/src/pioneer.rs"),
        "PioneerKinematic",
    );
    let p = &d.controller.as_ref().unwrap().program;
    // The same error as the generated constructor's, variant, name and value (NaN compared by
    // its text).
    for (gains, period) in [
        ([0.5, 1.0, 0.5], 0.1),
        ([0.5, 0.5, f64::NAN], 0.1),
        ([0.5, 0.5, 0.5], 0.0),
        ([-0.1, 0.5, 0.5], 0.1),
    ] {
        let e = Interpreter::new(&d.model, p, &[], &gains, period, None).unwrap_err();
        let generated = labc::models::PioneerKinematicController::new(
            labc::models::PioneerKinematic {},
            labc::models::PioneerKinematicGains {
                x: gains[0],
                y: gains[1],
                theta: gains[2],
            },
            period,
            Extrapolation::First,
        )
        .expect_err("the generated constructor refuses it too");
        let SetupError::Design(e) = e else {
            panic!("not a design error: {e}");
        };
        assert_eq!(format!("{e:?}"), format!("{generated:?}"));
    }
    assert_eq!(
        Interpreter::new(&d.model, p, &[], &[0.5], 0.1, None).unwrap_err(),
        SetupError::Count {
            what: "gains",
            expected: 3,
            given: 1
        }
    );
}

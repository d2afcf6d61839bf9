//! The interpreter of the controller program computes, to the bit, what the macro's compiled
//! controller computes: the paper's models, the vessel and the cascade plants of the tests, on
//! random states and references, over many steps (so the memory is exercised too).

use labc::codegen::interpret::Interpreter;
use labc::codegen::{derive, find_models, Derived};
use labc::models::{
    DynamicPreset, PioneerDynamicController, PioneerDynamicGains, PioneerKinematic,
    PioneerKinematicController, PioneerKinematicGains, Vessel, VesselController, VesselGains,
};
use labc::{Controller, Extrapolation, Reference, StepInput};

mod common;
use common::Lcg;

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
        let input = StepInput {
            time: 0.0,
            state: &state,
            measured_inputs: &[],
            reference: Reference {
                now: &now,
                next: &next,
                rate: &zeros,
                accel: &zeros,
            },
        };
        let mut u = vec![0.0; nu];
        let a = compiled.step(&input, &mut u);
        let b = interp.step(&state, &now, &next);
        match (a, b) {
            (Ok(()), Ok(v)) => {
                let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(&u),
                    bits(&v),
                    "{} step {n}: {u:?} vs {v:?}",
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
    let pioneer = include_str!("../labc-models/src/pioneer.rs");
    let vessel = include_str!("../labc-models/src/vessel.rs");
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
        let params = [p.a1, p.a2, p.a3, p.a4, p.a5, p.a6];
        compare(
            &model(pioneer, "PioneerDynamic"),
            &mut c,
            &params,
            &k,
            order,
        );

        let v = Vessel::NOMINAL;
        let k = [0.95, 0.9, 0.85, 0.8, 0.75];
        let mut c = VesselController::new(v, VesselGains::from_array(k), 0.1, order).unwrap();
        let params = [v.m11, v.m22, v.m33, v.d11, v.d22, v.d33];
        compare(&model(vessel, "Vessel"), &mut c, &params, &k, order);
    }
}

#[test]
fn the_interpreter_rejects_what_new_rejects() {
    let d = model(
        include_str!("../labc-models/src/pioneer.rs"),
        "PioneerKinematic",
    );
    let p = &d.controller.as_ref().unwrap().program;
    for (gains, period, what) in [
        ([0.5, 1.0, 0.5], 0.1, "gain of `y`"),
        ([0.5, 0.5, f64::NAN], 0.1, "gain of `theta`"),
        ([0.5, 0.5, 0.5], 0.0, "sampling period"),
    ] {
        let e = Interpreter::new(&d.model, p, &[], &gains, period, None).unwrap_err();
        assert!(e.contains(what), "{e}");
    }
    assert!(Interpreter::new(&d.model, p, &[], &[0.5], 0.1, None).is_err());
}

//! Generated code cannot be confused by the names a user picks: locals are named from their role
//! and index only, so renaming a state never changes the controller, and names that are prefixes
//! of generated names, Rust prelude items or crate names compile and behave like any other.

use labc::prelude::*;

use crate::common;
use common::Lcg;

labc::labc_model! {
    /// The plant whose `next_x` once collided with the extrapolated reference of `x`.
    pub struct Prefixed;
    params { }
    states { a, b, x, next_x }
    inputs { u1, u2 }
    dynamics {
        der(a) = x;
        der(b) = next_x + x;
        der(x) = u1;
        der(next_x) = u2;
    }
    tracked { a, b }
    sacrificed { x, next_x }
}

labc::labc_model! {
    /// The same plant with `next_x` renamed `nx`.
    pub struct Renamed;
    params { }
    states { a, b, x, nx }
    inputs { u1, u2 }
    dynamics {
        der(a) = x;
        der(b) = nx + x;
        der(x) = u1;
        der(nx) = u2;
    }
    tracked { a, b }
    sacrificed { x, nx }
}

labc::labc_model! {
    /// The kinematic unicycle with conventional names, the baseline.
    pub struct Plain;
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
    /// The unicycle named with every prefix the emitter uses, and with the locals it once used.
    pub struct Generated;
    params { period, state, command, history, i, v, dt }
    states { x0, ezn0, ez0 }
    inputs { u1, rn0 }
    dynamics {
        der(x0) = u1 * cos(ez0) * period;
        der(ezn0) = u1 * sin(ez0) * period;
        der(ez0) = rn0 * state * command * history * i * v * dt;
    }
    tracked { x0, ezn0 }
    sacrificed { ez0 }
}

labc::labc_model! {
    /// The unicycle named after prelude items, primitive types and crates.
    pub struct Prelude;
    params { labc, model, gains, k0, b0, t0, p1q0 }
    states { Ok, Result, f64 }
    inputs { core, std }
    dynamics {
        der(Ok) = core * cos(f64) * labc;
        der(Result) = core * sin(f64) * labc;
        der(f64) = std * model * gains * k0 * b0 * t0 * p1q0;
    }
    tracked { Ok, Result }
    sacrificed { f64 }
}

/// Steps two controllers of the same structure on the same random inputs and asserts that
/// their commands (or errors) are identical to the bit.
fn same_commands(a: &mut dyn Controller, b: &mut dyn Controller, nx: usize, nt: usize) {
    let mut rng = Lcg(7);
    let zeros = vec![0.0; nt];
    for n in 0..200 {
        let state: Vec<f64> = (0..nx).map(|_| 3.0 * rng.unit()).collect();
        let now: Vec<f64> = (0..nt).map(|_| 3.0 * rng.unit()).collect();
        let next: Vec<f64> = now.iter().map(|r| r + 0.1 * rng.unit()).collect();
        let input = StepInput {
            time: n as f64 * 0.1,
            state: &state,
            measured_inputs: &[],
            reference: Reference {
                now: &now,
                next: &next,
                rate: &zeros,
                accel: &zeros,
                preview: &[],
            },
        };
        let (mut ua, mut ub) = (vec![0.0; 2], vec![0.0; 2]);
        let (ra, rb) = (a.step(&input, &mut ua), b.step(&input, &mut ub));
        assert_eq!(ra, rb, "step {n}");
        let bits = |u: &[f64]| u.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&ua), bits(&ub), "step {n}: {ua:?} vs {ub:?}");
    }
}

#[test]
fn renaming_a_state_does_not_change_the_command() {
    let (t, k) = (0.1, 0.5);
    let mut p = PrefixedController::new(
        Prefixed {},
        PrefixedGains::uniform(k),
        t,
        Extrapolation::First,
    )
    .unwrap();
    let mut r = RenamedController::new(
        Renamed {},
        RenamedGains::uniform(k),
        t,
        Extrapolation::First,
    )
    .unwrap();
    same_commands(&mut p, &mut r, 4, 2);
}

#[test]
fn prefixed_plant_matches_its_hand_derived_law() {
    // Level 1: der(a) = x decides x_ez = b_a; der(b) = next_x + x decides next_x_ez = b_b − x_ez.
    // Level 2: u1 = b_x, u2 = b_next_x, each with order-0 extrapolation (z_ez,n+1 = z_ez,n).
    let (t, k) = (0.1, 0.5);
    let mut c = PrefixedController::new(
        Prefixed {},
        PrefixedGains::uniform(k),
        t,
        Extrapolation::Zero,
    )
    .unwrap();
    let state = [0.0, 0.0, 1.0, 2.0];
    let (now, next) = ([1.0, 1.0], [2.0, 3.0]);
    let u = c.step(&state, &now, &next).unwrap();
    let target = |zn: f64, z: f64, m: f64| (zn - k * (z - m) - m) / t;
    let x_ez = target(next[0], now[0], state[0]);
    let nx_ez = target(next[1], now[1], state[1]) - x_ez;
    let want = [target(x_ez, x_ez, state[2]), target(nx_ez, nx_ez, state[3])];
    assert_eq!(u, want);
}

#[test]
fn adversarial_names_give_the_plain_controller() {
    let (t, k) = (0.1, 0.7);
    let mut plain =
        PlainController::new(Plain {}, PlainGains::uniform(k), t, Extrapolation::Second).unwrap();
    // Every parameter is 1, so each model is the unicycle.
    let generated = Generated {
        period: 1.0,
        state: 1.0,
        command: 1.0,
        history: 1.0,
        i: 1.0,
        v: 1.0,
        dt: 1.0,
    };
    let mut g = GeneratedController::new(
        generated,
        GeneratedGains::uniform(k),
        t,
        Extrapolation::Second,
    )
    .unwrap();
    same_commands(&mut plain, &mut g, 3, 2);
    let prelude = Prelude {
        labc: 1.0,
        model: 1.0,
        gains: 1.0,
        k0: 1.0,
        b0: 1.0,
        t0: 1.0,
        p1q0: 1.0,
    };
    let mut p = PreludeController::new(prelude, PreludeGains::uniform(k), t, Extrapolation::Second)
        .unwrap();
    let mut plain =
        PlainController::new(Plain {}, PlainGains::uniform(k), t, Extrapolation::Second).unwrap();
    same_commands(&mut plain, &mut p, 3, 2);
    assert_eq!(PreludeController::STATE_NAMES, ["Ok", "Result", "f64"]);
}

/// The runtime reached through a path of the user's own (`crate = path;`, the test crate's
/// `crate::reexport::runtime`), as a crate that re-exports labc would do.
mod reexport {
    labc::labc_model! {
        /// The unicycle, its generated code naming `crate::reexport::runtime`.
        pub struct Elsewhere;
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
        crate = crate::reexport::runtime;
    }
}

#[test]
fn the_runtime_path_can_be_chosen() {
    use reexport::{Elsewhere, ElsewhereController, ElsewhereGains};
    let (t, k) = (0.1, 0.8);
    let mut a = ElsewhereController::new(
        Elsewhere {},
        ElsewhereGains::uniform(k),
        t,
        Extrapolation::First,
    )
    .unwrap();
    let mut b =
        PlainController::new(Plain {}, PlainGains::uniform(k), t, Extrapolation::First).unwrap();
    same_commands(&mut a, &mut b, 3, 2);
}

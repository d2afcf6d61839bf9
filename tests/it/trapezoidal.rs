//! The trapezoidal rule (paper eqs. (31)–(35)): the generated C3 equals its hand-written law, with
//! the present inputs measured (the dynamic robot's v, w) or the previous command.

use labc::core::angle::unwrap_near;
use labc::prelude::*;

use crate::common;
use common::{close, Lcg};

labc::labc_model! {
    /// C3: the kinematic unicycle by the trapezoidal rule, present inputs measured when given.
    pub struct C3;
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
    discretization = trapezoidal;
}

labc::labc_model! {
    /// C3 with the previous command as `u_n`, always.
    pub struct C3Command;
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
    discretization = trapezoidal;
    present_input = command;
}

/// The hand-written C3, eqs. (33)–(35), from the present inputs `(v_n, w_n)` and the previous
/// heading decision.
fn c3(
    s: [f64; 3],
    r: [f64; 2],
    rn: [f64; 2],
    k: [f64; 3],
    t: f64,
    (vn, wn): (f64, f64),
    prev: Option<f64>,
) -> ([f64; 2], f64) {
    let bx = 2.0 / t * (rn[0] - k[0] * (r[0] - s[0]) - s[0]) - vn * s[2].cos();
    let by = 2.0 / t * (rn[1] - k[1] * (r[1] - s[1]) - s[1]) - vn * s[2].sin();
    // (34): θ_ez,n+1 from the exact-solution condition; (35): V by least squares.
    let th = unwrap_near(by.atan2(bx), s[2]);
    let v = bx * th.cos() + by * th.sin();
    // The previous decision on the branch nearest the measured heading (no 2π jump).
    let th_prev = prev.map_or(s[2], |p| unwrap_near(p, s[2]));
    let w = 2.0 / t * (th - k[2] * (th_prev - s[2]) - s[2]) - wn;
    ([v, w], th)
}

#[test]
fn c3_with_measured_inputs_is_eqs_33_to_35() {
    let (t, k) = (0.1, [0.8, 0.7, 0.6]);
    let mut c = C3Controller::new(C3 {}, C3Gains::from_array(k), t, Extrapolation::Zero).unwrap();
    let mut rng = Lcg(9);
    let mut prev = None;
    for n in 0..300 {
        let s = [2.0 * rng.unit(), 2.0 * rng.unit(), 6.0 * rng.unit()];
        let r = [s[0] + 0.2 * rng.unit(), s[1] + 0.2 * rng.unit()];
        let rn = [r[0] + 0.05 * rng.unit(), r[1] + 0.05 * rng.unit()];
        let measured = [0.5 * rng.unit(), rng.unit()];
        let u = c
            .step_measured(&s, &r, &rn, &[Some(measured[0]), Some(measured[1])])
            .unwrap();
        let (want, th) = c3(s, r, rn, k, t, (measured[0], measured[1]), prev);
        assert!(
            close(u[0], want[0]) && close(u[1], want[1]),
            "step {n}: {u:?} vs {want:?}"
        );
        assert!(close(c.sacrificed_reference()[0], th));
        prev = Some(th);
    }
}

#[test]
fn c3_with_the_previous_command_is_eqs_33_to_35_and_oscillates() {
    let (t, k) = (0.1, [0.8, 0.7, 0.6]);
    let mut c = C3CommandController::new(
        C3Command {},
        C3CommandGains::from_array(k),
        t,
        Extrapolation::Zero,
    )
    .unwrap();
    let mut rng = Lcg(4);
    let (mut prev, mut last) = (None, (0.0, 0.0));
    for n in 0..300 {
        let s = [2.0 * rng.unit(), 2.0 * rng.unit(), 6.0 * rng.unit()];
        let r = [s[0] + 0.2 * rng.unit(), s[1] + 0.2 * rng.unit()];
        let rn = [r[0] + 0.05 * rng.unit(), r[1] + 0.05 * rng.unit()];
        // Measured inputs are ignored with `present_input = command`.
        let u = c
            .step_measured(&s, &r, &rn, &[Some(9.0), Some(9.0)])
            .unwrap();
        let (want, th) = c3(s, r, rn, k, t, last, prev);
        assert!(
            close(u[0], want[0]) && close(u[1], want[1]),
            "step {n}: {u:?} vs {want:?}"
        );
        prev = Some(th);
        last = (u[0], u[1]);
    }
    // The undamped (−1)^n mode, W_n+1 = 2 Δθ/T − W_n: with the robot held still and a reference
    // to its side, W swings between about 0 and 27 rad/s and does not die out.
    let mut c = C3CommandController::new(
        C3Command {},
        C3CommandGains::uniform(0.5),
        t,
        Extrapolation::Zero,
    )
    .unwrap();
    let ws: Vec<f64> = (0..8)
        .map(|_| c.step(&[0.0, 0.0, 0.0], &[0.0, 0.0], &[0.0, 0.1]).unwrap()[1])
        .collect();
    for pair in ws.windows(2) {
        assert!((pair[1] - pair[0]).abs() > 20.0, "{ws:?}");
    }
    for triple in ws.windows(3) {
        assert!(
            (triple[1] - triple[0]) * (triple[2] - triple[1]) < 0.0,
            "{ws:?}"
        );
    }
}

#[test]
fn on_its_own_trapezoidal_map_c3_contracts_by_exactly_k() {
    // The plant is the trapezoidal map (31) itself, driven by the previous and the new command:
    // θ_n+1 = θ_n + T/2 (W_n + W_n+1), x_n+1 = x_n + T/2 (V_n cos θ_n + V_n+1 cos θ_n+1). The
    // heading decision starts consistent (θ_ez,n = θ_n at the first step) and stays so, so every
    // tracked error shrinks by exactly k per step, also while the (−1)^n mode rings in W.
    let (t, k) = (0.1, 0.7);
    let mut c = C3CommandController::new(
        C3Command {},
        C3CommandGains::from_array([k, k, 0.5]),
        t,
        Extrapolation::Zero,
    )
    .unwrap();
    let eight = |s: f64| {
        let w = std::f64::consts::TAU / 60.0;
        [1.0 + 2.0 * (w * s).sin(), -1.0 + (2.0 * w * s).sin()]
    };
    let mut x = [1.2, -0.7, 0.3];
    let mut u_prev = [0.0, 0.0];
    for n in 0..400 {
        let s = n as f64 * t;
        let (r, rn) = (eight(s), eight(s + t));
        let u = c.step(&x, &r, &rn).unwrap();
        let theta_next = x[2] + t / 2.0 * (u_prev[1] + u[1]);
        let next = [
            x[0] + t / 2.0 * (u_prev[0] * x[2].cos() + u[0] * theta_next.cos()),
            x[1] + t / 2.0 * (u_prev[0] * x[2].sin() + u[0] * theta_next.sin()),
            theta_next,
        ];
        for i in 0..2 {
            let (e, e_next) = (r[i] - x[i], rn[i] - next[i]);
            assert!(
                (e_next - k * e).abs() < 1e-11,
                "step {n}, axis {i}: {e_next} vs {}",
                k * e
            );
        }
        x = next;
        u_prev = u;
    }
}

#[test]
fn with_the_previous_command_the_applied_one_is_u_n() {
    // Told what the actuators applied (clipped), the rule takes that as u_n, not the command it
    // computed: (33)–(35) with u_n = the applied command.
    let (t, k) = (0.1, [0.8, 0.7, 0.6]);
    let mut c = C3CommandController::new(
        C3Command {},
        C3CommandGains::from_array(k),
        t,
        Extrapolation::Zero,
    )
    .unwrap();
    let mut rng = Lcg(15);
    let (mut prev, mut last) = (None, (0.0, 0.0));
    for n in 0..200 {
        let s = [2.0 * rng.unit(), 2.0 * rng.unit(), 6.0 * rng.unit()];
        let r = [s[0] + 0.2 * rng.unit(), s[1] + 0.2 * rng.unit()];
        let rn = [r[0] + 0.05 * rng.unit(), r[1] + 0.05 * rng.unit()];
        let u = c.step(&s, &r, &rn).unwrap();
        let (want, th) = c3(s, r, rn, k, t, last, prev);
        assert!(
            close(u[0], want[0]) && close(u[1], want[1]),
            "step {n}: {u:?} vs {want:?}"
        );
        let applied = [u[0].clamp(-0.75, 0.75), u[1].clamp(-1.745, 1.745)];
        c.applied(&applied);
        (prev, last) = (Some(th), (applied[0], applied[1]));
    }
}

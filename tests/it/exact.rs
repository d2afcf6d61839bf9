//! The exact zero-order-hold map (paper eqs. (38)–(44)): the generated C5 equals its hand-written
//! law on both sides of the switch between (44) and the arc-consistent form; on the exact unicycle
//! every tracked error shrinks by exactly `k` per step (also on straight lines, where (44) is
//! `0/0`); with a 10 % speed mismatch its integral action removes the steady-state error that
//! C2's design leaves.

use labc::core::angle::{unwrap_near, wrap_pi, CHORD_SIN_MIN};
use labc::core::model::integrate;
use labc::models::{
    PioneerExact, PioneerExactController, PioneerExactGains, PioneerExactIntegralGains,
    PioneerKinematic, PioneerKinematicController, PioneerKinematicGains,
};
use labc::prelude::*;

use crate::common;
use common::Lcg;

const T: f64 = 0.1;

/// Equal to 1e-12 relative to the larger magnitude.
fn near(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

/// The exact unicycle over one sample with the inputs held: `speed` times the commanded V
/// (a model mismatch when not 1).
fn exact_step(x: &mut [f64; 3], u: [f64; 2], speed: f64) {
    let (v, w) = (speed * u[0], u[1]);
    let half = w * T / 2.0;
    let len = if w == 0.0 {
        v * T
    } else {
        2.0 * v * half.sin() / w
    };
    x[0] += len * (x[2] + half).cos();
    x[1] += len * (x[2] + half).sin();
    x[2] += w * T;
}

/// The hand-written C5: (42), the heading at the end of the arc (41)/(43), then (44) or, where
/// its denominator is below `CHORD_SIN_MIN |Δ|`, `V = (Δ · e(θ + φ)) / T · φ / sin φ`,
/// `φ = W T / 2`.
fn hand_c5(
    s: [f64; 3],
    delta: [f64; 2],
    previous: Option<f64>,
    k_theta: f64,
) -> ([f64; 2], f64, bool) {
    let (dx, dy, th) = (delta[0], delta[1], s[2]);
    let mut alpha = wrap_pi(dy.atan2(dx) - th);
    if alpha > std::f64::consts::FRAC_PI_2 {
        alpha -= std::f64::consts::PI;
    } else if alpha <= -std::f64::consts::FRAC_PI_2 {
        alpha += std::f64::consts::PI;
    }
    let th_next = th + 2.0 * alpha;
    let th_now = previous.map_or(th, |p| unwrap_near(p, th));
    let d_theta = th_next - th - k_theta * (th_now - th);
    let w = d_theta / T;
    let den = dy * th.cos() - dx * th.sin();
    let norm = (dx * dx + dy * dy).sqrt();
    let well = den.abs() >= CHORD_SIN_MIN * norm && den != 0.0;
    let v = if well {
        (dx * dx + dy * dy) / (2.0 * den) * w
    } else {
        let phi = w * T / 2.0;
        let ratio = if phi.abs() < 1e-4 {
            1.0 + phi * phi / 6.0
        } else {
            phi / phi.sin()
        };
        (dx * (th + phi).cos() + dy * (th + phi).sin()) / T * ratio
    };
    ([v, w], th_next, well)
}

#[test]
fn c5_is_eqs_42_to_44_on_both_sides_of_the_switch() {
    let k = [0.7, 0.5, 0.6];
    let (ki, window, limit) = ([0.8, 0.5], 0.4, 0.3);
    let mut c = PioneerExactController::new(
        PioneerExact {},
        PioneerExactGains::from_array(k),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    c.set_integral(PioneerExactIntegralGains {
        ki,
        window,
        limit,
        back_calculation: 1.0,
    })
    .unwrap();
    let mut rng = Lcg(5);
    let mut integral = [0.0; 2];
    let mut previous: Option<f64> = None;
    let mut regions = [0; 2];
    for n in 0..400 {
        let s = [2.0 * rng.unit(), 2.0 * rng.unit(), 6.0 * rng.unit()];
        let r = [s[0] + 0.5 * rng.unit(), s[1] + 0.5 * rng.unit()];
        for i in 0..2 {
            integral[i] = integrate(integral[i], r[i] - s[i], T, window, limit);
        }
        // The desired displacement (42): every other step along the heading, within a hair.
        let delta = if n % 2 == 0 {
            [0.1 * rng.unit(), 0.1 * rng.unit()]
        } else {
            let (len, off) = (0.1 * rng.unit(), 1e-4 * rng.unit());
            [len * (s[2] + off).cos(), len * (s[2] + off).sin()]
        };
        // The next reference that asks for it.
        let rn: [f64; 2] =
            std::array::from_fn(|i| delta[i] + s[i] + k[i] * (r[i] - s[i]) - ki[i] * integral[i]);
        let u = c.step(&s, &r, &rn).unwrap();
        let (want, th_next, well) = hand_c5(s, delta, previous, k[2]);
        regions[well as usize] += 1;
        assert!(
            near(u[0], want[0]) && near(u[1], want[1]),
            "step {n} ({}): {u:?} vs {want:?}",
            if well { "(44)" } else { "arc form" }
        );
        if previous.is_none() {
            // At the first step the heading is consistent (θ_ez,n = θ_n), and the command solves
            // the exact map (39) as (43) says: sin θ_n+1 = (W/V) Δx + sin θ_n, etc.
            let ratio = u[1] / u[0];
            assert!((th_next.sin() - (ratio * delta[0] + s[2].sin())).abs() < 1e-9);
            assert!((th_next.cos() - (-ratio * delta[1] + s[2].cos())).abs() < 1e-9);
        }
        previous = Some(th_next);
    }
    assert!(regions[0] > 100 && regions[1] > 100, "{regions:?}");
}

/// Runs C5 (integral off) on the exact unicycle and checks `e_n+1 = k e_n` at every step.
fn contracts_by_k(x0: [f64; 3], reference: impl Fn(f64) -> [f64; 2], k: f64, k_theta: f64) {
    let mut c = PioneerExactController::new(
        PioneerExact {},
        PioneerExactGains::from_array([k, k, k_theta]),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    let mut x = x0;
    for n in 0..300 {
        let t = n as f64 * T;
        let (r, rn) = (reference(t), reference(t + T));
        let u = c.step(&x, &r, &rn).unwrap();
        assert!(u.iter().all(|v| v.is_finite()));
        let e = [r[0] - x[0], r[1] - x[1]];
        exact_step(&mut x, u, 1.0);
        for i in 0..2 {
            let e_next = rn[i] - x[i];
            assert!(
                (e_next - k * e[i]).abs() < 1e-11,
                "step {n}, axis {i}: {e_next} vs {}",
                k * e[i]
            );
        }
    }
}

#[test]
fn on_the_exact_unicycle_every_error_shrinks_by_k() {
    // The eight, from 0.4 m off, for several heading gains: the heading stays consistent with the
    // arcs (θ_ez,n = θ_n from the first step on), so each step lands where (42) asks.
    let eight = |t: f64| {
        let w = 2.0 * std::f64::consts::PI / 60.0;
        [1.0 + 2.0 * (w * t).sin(), -1.0 + (2.0 * w * t).sin()]
    };
    for k_theta in [0.0, 0.5, 0.9] {
        contracts_by_k([1.3, -0.8, 0.4], eight, 0.8, k_theta);
    }
    // A straight line, the robot on it and heading along it: the chord is along the heading at
    // every step, (44) is 0/0, and the arc-consistent form carries the robot.
    let line = |t: f64| [0.2 * t, 0.0];
    contracts_by_k([-0.3, 0.0, 0.0], line, 0.6, 0.5);
    // The same line from a lateral offset: (44) while the chord is off the heading.
    contracts_by_k([0.0, 0.3, 0.2], line, 0.6, 0.5);
}

/// A control law: state, reference now and next → command.
type Law<'a> = dyn FnMut(&[f64; 3], [f64; 2], [f64; 2]) -> [f64; 2] + 'a;

#[test]
fn integral_action_removes_the_error_of_a_faster_plant() {
    // The plant drives 10 % faster than the model. On a straight line at 0.2 m/s, C2 settles
    // with a constant lag, as does C5 without integral action; with it, C5's error vanishes.
    let line = |t: f64| [0.2 * t, 0.5];
    let run = |step: &mut Law| {
        let mut x = [0.0, 0.0, 0.0];
        let mut e = 0.0;
        for n in 0..800 {
            let t = n as f64 * T;
            let u = step(&x, line(t), line(t + T));
            exact_step(&mut x, u, 1.1);
            let r = line(t + T);
            e = ((r[0] - x[0]).powi(2) + (r[1] - x[1]).powi(2)).sqrt();
        }
        e
    };
    let c5 = |integral: bool| {
        let mut c = PioneerExactController::new(
            PioneerExact {},
            PioneerExactGains::uniform(0.7),
            T,
            Extrapolation::Zero,
        )
        .unwrap();
        if integral {
            c.set_integral(PioneerExactIntegralGains::uniform(1.0, 1.0))
                .unwrap();
        }
        run(&mut |x, r, rn| c.step(x, &r, &rn).unwrap())
    };
    let mut c2 = PioneerKinematicController::new(
        PioneerKinematic {},
        PioneerKinematicGains::uniform(0.7),
        T,
        Extrapolation::Zero,
    )
    .unwrap();
    let e_c2 = run(&mut |x, r, rn| c2.step(x, &r, &rn).unwrap());
    let (e_plain, e_integral) = (c5(false), c5(true));
    // The lag of a proportional design: 0.2 T (1 − 1/1.1) / (1 − k) ≈ 6.1 mm.
    assert!(e_c2 > 3e-3 && e_plain > 3e-3, "{e_c2} {e_plain}");
    assert!(e_integral < 1e-8, "{e_integral}");
}

//! Continuous time (paper eqs. (9)–(13)): the generated C1 equals its hand-written law, with the
//! heading reference's rate by backward difference (Remark 1); gains are any `k > 0`.

use labc::core::angle::{unwrap_near, wrap_pi};
use labc::prelude::*;

use crate::common;
use common::{close, Lcg};

labc::labc_model! {
    /// C1: the kinematic unicycle in continuous time, `V` by least squares at the measured
    /// heading as in (13).
    pub struct C1;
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
    discretization = continuous;
    least_squares = measured;
}

labc::labc_model! {
    /// C1 with the heading reference's rate by the chain rule instead of the backward difference.
    pub struct C1Analytic;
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
    discretization = continuous;
    least_squares = measured;
    reference_rates = analytic;
}

#[test]
fn c1_is_eqs_12_and_13() {
    let (t, k) = (0.1, [2.0, 1.5, 3.0]);
    let mut c = C1Controller::new(C1 {}, C1Gains::from_array(k), t, Extrapolation::Zero).unwrap();
    let mut rng = Lcg(12);
    let mut prev: Option<f64> = None;
    for n in 0..300 {
        let s = [2.0 * rng.unit(), 2.0 * rng.unit(), 6.0 * rng.unit()];
        let r = [s[0] + 0.3 * rng.unit(), s[1] + 0.3 * rng.unit()];
        let rate = [0.5 * rng.unit(), 0.5 * rng.unit()];
        let u = c.step(&s, &r, &rate).unwrap();
        // (12): θ_ez = atan((ẏ_ref + k_y e_y) / (ẋ_ref + k_x e_x)); (13) at the measured θ.
        let dx = rate[0] + k[0] * (r[0] - s[0]);
        let dy = rate[1] + k[1] * (r[1] - s[1]);
        let th = unwrap_near(dy.atan2(dx), s[2]);
        let v = dx * s[2].cos() + dy * s[2].sin();
        let th_rate = prev.map_or(0.0, |p| wrap_pi(th - p) / t);
        let w = th_rate + k[2] * (th - s[2]);
        assert!(
            close(u[0], v) && close(u[1], w),
            "step {n}: {u:?} vs {:?}",
            [v, w]
        );
        prev = Some(th);
    }
}

#[test]
fn continuous_gains_are_positive_and_may_exceed_one() {
    assert!(C1Controller::new(C1 {}, C1Gains::uniform(5.0), 0.1, Extrapolation::Zero).is_ok());
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            C1Controller::new(C1 {}, C1Gains::uniform(bad), 0.1, Extrapolation::Zero),
            Err(DesignError::GainOutOfRange { .. })
        ));
    }
}

#[test]
fn c1_tracks_a_circle_at_the_rate_its_gains_set() {
    // On the kinematic model integrated finely, the position error decays like e^(−k t) down to
    // the sampling floor.
    let model = C1 {};
    let mut c = C1Controller::new(model, C1Gains::uniform(2.0), 0.02, Extrapolation::Zero).unwrap();
    let circle = |t: f64| {
        (
            [2.0 * (0.3 * t).cos(), 2.0 * (0.3 * t).sin()],
            [-0.6 * (0.3 * t).sin(), 0.6 * (0.3 * t).cos()],
        )
    };
    let mut x = [2.5, 0.0, 1.6];
    let mut last = 0.0;
    for n in 0..3000 {
        let t = n as f64 * 0.02;
        let (r, rate) = circle(t);
        let u = c.step(&x, &r, &rate).unwrap();
        for _ in 0..10 {
            let d = model.derivative(&x, &u);
            for i in 0..3 {
                x[i] += 0.002 * d[i];
            }
        }
        let (rn, _) = circle(t + 0.02);
        last = ((x[0] - rn[0]).powi(2) + (x[1] - rn[1]).powi(2)).sqrt();
    }
    assert!(last < 2e-2, "{last}");
}

/// A smooth curve (two sinusoids) and its rate.
fn curve(t: f64) -> ([f64; 2], [f64; 2]) {
    (
        [1.5 * (0.2 * t).sin(), 1.0 * (0.1 * t).sin()],
        [0.3 * (0.2 * t).cos(), 0.1 * (0.1 * t).cos()],
    )
}

#[test]
fn c4_is_eqs_17_and_18() {
    use labc::models::{
        DynamicPreset, PioneerDynamicContinuousController as C4, PioneerDynamicContinuousGains as G,
    };
    let p: labc::models::PioneerDynamicContinuous = DynamicPreset::P3dxLaser.model().into();
    let k = [1.2, 0.8, 4.0, 6.0, 7.0];
    let t = 0.1;
    let mut c = C4::new(p, G::from_array(k), t, Extrapolation::Zero).unwrap();
    let mut rng = Lcg(44);
    let mut prev: Option<[f64; 3]> = None;
    for n in 0..300 {
        let s = [
            2.0 * rng.unit(),
            2.0 * rng.unit(),
            6.0 * rng.unit(),
            0.5 * rng.unit(),
            rng.unit(),
        ];
        let r = [s[0] + 0.3 * rng.unit(), s[1] + 0.3 * rng.unit()];
        let rate = [0.5 * rng.unit(), 0.5 * rng.unit()];
        let u = c.step(&s, &r, &rate).unwrap();
        // (17): θ_ez, V_ez from the x, y rows; W_ez from the θ row.
        let (ex, ey) = (
            rate[0] + k[0] * (r[0] - s[0]),
            rate[1] + k[1] * (r[1] - s[1]),
        );
        let th = unwrap_near(ey.atan2(ex), s[2]);
        let v_ez = ex * th.cos() + ey * th.sin();
        let dth = prev.map_or(0.0, |p| wrap_pi(th - p[0]) / t);
        let w_ez = dth + k[2] * (th - s[2]);
        let dv = prev.map_or(0.0, |p| (v_ez - p[1]) / t);
        let dw = prev.map_or(0.0, |p| (w_ez - p[2]) / t);
        // (18), with the measured V, W.
        let (v, w) = (s[3], s[4]);
        let uc = p.a1 * (dv + k[3] * (v_ez - v)) - p.a3 * w * w + p.a4 * v;
        let wc = p.a2 * (dw + k[4] * (w_ez - w)) + p.a5 * v * w + p.a6 * w;
        assert!(
            close(u[0], uc) && close(u[1], wc),
            "step {n}: {u:?} vs {:?}",
            [uc, wc]
        );
        prev = Some([th, v_ez, w_ez]);
    }
}

#[test]
fn c4_tracks_a_smooth_curve_on_its_own_model() {
    // The dynamic model (14) integrated finely between samples: the continuous design converges
    // at the rate of its tracked gains, down to the floor its sampling and backward differences
    // leave.
    use labc::models::{
        DynamicPreset, PioneerDynamicContinuousController as C4, PioneerDynamicContinuousGains as G,
    };
    let p: labc::models::PioneerDynamicContinuous = DynamicPreset::P3dxLaser.model().into();
    let t = 0.01;
    let mut c = C4::new(
        p,
        G::from_array([1.0, 1.0, 4.0, 12.0, 12.0]),
        t,
        Extrapolation::Zero,
    )
    .unwrap();
    let mut x = [0.4, -0.3, 0.5, 0.0, 0.0];
    let (mut early, mut late) = (0.0, 0.0);
    for n in 0..6000 {
        let tn = n as f64 * t;
        let (r, rate) = curve(tn);
        let u = c.step(&x, &r, &rate).unwrap();
        for _ in 0..10 {
            let d = p.derivative(&x, &u);
            for i in 0..5 {
                x[i] += 0.1 * t * d[i];
            }
        }
        let (rn, _) = curve(tn + t);
        let e = ((x[0] - rn[0]).powi(2) + (x[1] - rn[1]).powi(2)).sqrt();
        if n == 100 {
            early = e;
        }
        late = e;
    }
    assert!(early > 0.05, "{early}");
    assert!(late < 5e-3, "{late}");
}

#[test]
fn analytic_rates_are_the_chain_rule_of_eq_12() {
    // θ_ez = atan2(b_y, b_x), b = ż_ref + k (z_ref − z); with every state moving at its row's
    // design rate (ż = b), ḃ = z̈_ref + k (ż_ref − b) and θ̇_ez = (b_x ḃ_y − b_y ḃ_x) / |b|².
    let (t, k) = (0.1, [2.0, 1.5, 3.0]);
    let mut c = C1AnalyticController::new(
        C1Analytic {},
        C1AnalyticGains::from_array(k),
        t,
        Extrapolation::Zero,
    )
    .unwrap();
    let mut rng = Lcg(31);
    for n in 0..300 {
        let s = [2.0 * rng.unit(), 2.0 * rng.unit(), 6.0 * rng.unit()];
        let r = [s[0] + 0.3 * rng.unit(), s[1] + 0.3 * rng.unit()];
        let rate = [0.5 * rng.unit(), 0.5 * rng.unit()];
        let accel = [0.2 * rng.unit(), 0.2 * rng.unit()];
        let u = c.step(&s, &r, &rate, &accel).unwrap();
        let b = [
            rate[0] + k[0] * (r[0] - s[0]),
            rate[1] + k[1] * (r[1] - s[1]),
        ];
        let db = [
            accel[0] + k[0] * (rate[0] - b[0]),
            accel[1] + k[1] * (rate[1] - b[1]),
        ];
        let th = unwrap_near(b[1].atan2(b[0]), s[2]);
        let th_rate = (b[0] * db[1] - b[1] * db[0]) / (b[0] * b[0] + b[1] * b[1]);
        let v = b[0] * s[2].cos() + b[1] * s[2].sin();
        let w = th_rate + k[2] * (th - s[2]);
        assert!(
            close(u[0], v) && close(u[1], w),
            "step {n}: {u:?} vs {:?}",
            [v, w]
        );
    }
    // A non-finite acceleration is an error like any other input.
    assert!(matches!(
        c.step(&[0.0; 3], &[1.0, 1.0], &[0.1, 0.1], &[f64::NAN, 0.0]),
        Err(StepError::NonFinite {
            what: "reference acceleration",
            ..
        })
    ));
}

#[test]
fn on_the_reference_the_analytic_turn_rate_is_the_reference_heading_rate() {
    // The robot exactly on the eight, heading along it: e = 0, so b = ż_ref, ḃ = z̈_ref and the
    // commanded turn rate is the reference heading's rate (ẋ ÿ − ẏ ẍ) / (ẋ² + ẏ²) at t_n, to
    // round-off; the backward difference gives the heading's mean rate over the previous sample,
    // off by about T/2 times its acceleration.
    let w0 = std::f64::consts::TAU / 60.0;
    let eight = |t: f64| {
        (
            [1.0 + 2.0 * (w0 * t).sin(), -1.0 + (2.0 * w0 * t).sin()],
            [2.0 * w0 * (w0 * t).cos(), 2.0 * w0 * (2.0 * w0 * t).cos()],
            [
                -2.0 * w0 * w0 * (w0 * t).sin(),
                -4.0 * w0 * w0 * (2.0 * w0 * t).sin(),
            ],
        )
    };
    let g = C1Gains::uniform(2.0);
    let mut a = C1AnalyticController::new(
        C1Analytic {},
        C1AnalyticGains::uniform(2.0),
        0.1,
        Extrapolation::Zero,
    )
    .unwrap();
    let mut b = C1Controller::new(C1 {}, g, 0.1, Extrapolation::Zero).unwrap();
    let (mut worst_a, mut worst_b) = (0.0f64, 0.0f64);
    for n in 0..600 {
        let t = n as f64 * 0.1;
        let (r, rate, accel) = eight(t);
        let heading = rate[1].atan2(rate[0]);
        let x = [r[0], r[1], unwrap_near(heading, 0.0)];
        let want = (rate[0] * accel[1] - rate[1] * accel[0]) / (rate[0].powi(2) + rate[1].powi(2));
        let ua = a.step(&x, &r, &rate, &accel).unwrap();
        let ub = b.step(&x, &r, &rate).unwrap();
        if n > 0 {
            worst_a = worst_a.max((ua[1] - want).abs());
            worst_b = worst_b.max((ub[1] - want).abs());
        }
    }
    assert!(worst_a < 1e-12, "{worst_a}");
    assert!(worst_b > 1e-4, "{worst_b}");
}

#[test]
fn c1_converges_at_the_rate_its_gain_sets() {
    // Displaced along a straight reference, heading along it: θ_ez = θ throughout, and the
    // position error obeys ė = −k e: sampled with the command held, exactly
    // e_n+1 = (1 − k T) e_n, which is e(0) e^(−k t) to within n (k T)² / 2 (T = 1 ms).
    let (t, k) = (0.001, 1.5);
    let mut c = C1Controller::new(
        C1 {},
        C1Gains::from_array([k, k, 2.0]),
        t,
        Extrapolation::Zero,
    )
    .unwrap();
    let line = |s: f64| ([0.3 * s, 0.0], [0.3, 0.0]);
    let mut x = [-0.5, 0.0, 0.0];
    for n in 0..2000 {
        let s = n as f64 * t;
        let (r, rate) = line(s);
        let u = c.step(&x, &r, &rate).unwrap();
        assert!(u[1].abs() < 1e-12, "no turn needed: {u:?}");
        let e = r[0] - x[0];
        x[0] += t * u[0];
        let (rn, _) = line(s + t);
        let e_next = rn[0] - x[0];
        assert!((e_next - (1.0 - k * t) * e).abs() < 1e-13, "step {n}");
        if n % 500 == 499 {
            let want = 0.5 * (-k * (s + t)).exp();
            assert!(
                (e_next - want).abs() < 5e-3 * want,
                "t = {}: {e_next} vs {want}",
                s + t
            );
        }
    }
}

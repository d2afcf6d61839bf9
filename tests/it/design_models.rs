//! The dynamic Pioneer's and the vessel's generated controllers equal their hand-derived Euler
//! LABC laws, written out here level by level, on random states and references (with history:
//! first-order extrapolation over many steps).

use labc::core::angle::{unwrap_near, wrap_pi};
use labc::models::{
    DynamicPreset, PioneerDynamicController, PioneerDynamicGains, Vessel, VesselController,
    VesselGains,
};
use labc::Extrapolation;

use crate::common;
use common::{close, Lcg};

/// First-order extrapolation (30), wrapped for angles, order 0 at the first step.
fn extrapolate(now: f64, prev: Option<f64>, angle: bool) -> f64 {
    match prev {
        None => now,
        Some(p) => now + if angle { wrap_pi(now - p) } else { now - p },
    }
}

/// `(z_next − k (z_now − z) − z) / T`, paper eq. (21).
fn target(next: f64, now: f64, z: f64, k: f64, t: f64) -> f64 {
    (next - k * (now - z) - z) / t
}

#[test]
fn dynamic_pioneer_is_its_hand_derived_law() {
    let p = DynamicPreset::P3dxLaser.model();
    let (t, k) = (0.1, [0.8, 0.7, 0.6, 0.5, 0.4]);
    let gains = PioneerDynamicGains {
        x: k[0],
        y: k[1],
        theta: k[2],
        v: k[3],
        w: k[4],
    };
    let mut c = PioneerDynamicController::new(p, gains, t, Extrapolation::First).unwrap();
    assert_eq!(
        PioneerDynamicController::SACRIFICED_NAMES,
        ["theta", "v", "w"]
    );
    let mut rng = Lcg(11);
    let mut prev: Option<[f64; 3]> = None;
    for n in 0..500 {
        let s = [
            3.0 * rng.unit(),
            3.0 * rng.unit(),
            10.0 * rng.unit(),
            rng.unit(),
            rng.unit(),
        ];
        let r = [3.0 * rng.unit(), 3.0 * rng.unit()];
        let rn = [r[0] + 0.1 * rng.unit(), r[1] + 0.1 * rng.unit()];
        let u = c.step(&s, &r, &rn).unwrap();
        // Level 1: V_ez cos θ_ez = b_x, V_ez sin θ_ez = b_y (17).
        let bx = target(rn[0], r[0], s[0], k[0], t);
        let by = target(rn[1], r[1], s[1], k[1], t);
        let th = unwrap_near(by.atan2(bx), s[2]);
        let v_ez = bx * th.cos() + by * th.sin();
        let (th_n, v_n) = (
            extrapolate(th, prev.map(|p| p[0]), true),
            extrapolate(v_ez, prev.map(|p| p[1]), false),
        );
        // Level 2: W_ez from the θ row; vc from the v row with the measured w (18).
        let w_ez = target(th_n, th, s[2], k[2], t);
        let bv = target(v_n, v_ez, s[3], k[3], t);
        let vc = p.a1 * bv - p.a3 * s[4] * s[4] + p.a4 * s[3];
        // Level 3: wc from the w row.
        let w_n = extrapolate(w_ez, prev.map(|p| p[2]), false);
        let bw = target(w_n, w_ez, s[4], k[4], t);
        let wc = p.a2 * bw + p.a5 * s[3] * s[4] + p.a6 * s[4];
        assert!(
            close(u[0], vc) && close(u[1], wc),
            "step {n}: {u:?} vs {:?}",
            [vc, wc]
        );
        let z = c.sacrificed_reference();
        assert!(
            close(z[0], th) && close(z[1], v_ez) && close(z[2], w_ez),
            "step {n}"
        );
        prev = Some([th, v_ez, w_ez]);
    }
}

#[test]
fn vessel_is_its_hand_derived_law() {
    let m = Vessel::NOMINAL;
    let (t, k) = (0.1, [0.9, 0.85, 0.8, 0.7, 0.6]);
    let gains = VesselGains {
        x: k[0],
        y: k[1],
        psi: k[2],
        u: k[3],
        r: k[4],
    };
    let mut c = VesselController::new(m, gains, t, Extrapolation::First).unwrap();
    assert_eq!(VesselController::SACRIFICED_NAMES, ["psi", "u", "r"]);
    let mut rng = Lcg(5);
    let mut prev: Option<[f64; 3]> = None;
    let mut no_exact = 0;
    for n in 0..500 {
        // Sway up to 3 m/s, so that |b| < |v| happens now and then.
        let s = [
            5.0 * rng.unit(),
            5.0 * rng.unit(),
            10.0 * rng.unit(),
            2.0 * rng.unit(),
            3.0 * rng.unit(),
            rng.unit(),
        ];
        let r = [s[0] + 0.3 * rng.unit(), s[1] + 0.3 * rng.unit()];
        let rn = [r[0] + 0.2 * rng.unit(), r[1] + 0.2 * rng.unit()];
        let u = c.step(&s, &r, &rn).unwrap();
        // Level 1: R(ψ_ez) [u_ez; v] = b with the measured sway v.
        let bx = target(rn[0], r[0], s[0], k[0], t);
        let by = target(rn[1], r[1], s[1], k[1], t);
        let (b2, v2) = (bx * bx + by * by, s[4] * s[4]);
        let u_ez = if b2 > v2 { (b2 - v2).sqrt() } else { 0.0 };
        no_exact += usize::from(b2 <= v2);
        let psi = unwrap_near(by.atan2(bx) - s[4].atan2(u_ez), s[2]);
        if b2 > v2 {
            // The exact solution reproduces b.
            let ex = u_ez * psi.cos() - s[4] * psi.sin();
            let ey = u_ez * psi.sin() + s[4] * psi.cos();
            assert!(close(ex, bx) && close(ey, by), "step {n}");
        }
        let (psi_n, u_n) = (
            extrapolate(psi, prev.map(|p| p[0]), true),
            extrapolate(u_ez, prev.map(|p| p[1]), false),
        );
        // Level 2: r_ez from the ψ row; τu from the u row (measured v, r).
        let r_ez = target(psi_n, psi, s[2], k[2], t);
        let bu = target(u_n, u_ez, s[3], k[3], t);
        let tau_u = m.m11 * bu - m.m22 * s[4] * s[5] + m.d11 * s[3];
        // Level 3: τr from the r row (measured u, v).
        let r_n = extrapolate(r_ez, prev.map(|p| p[2]), false);
        let br = target(r_n, r_ez, s[5], k[4], t);
        let tau_r = m.m33 * br - (m.m11 - m.m22) * s[3] * s[4] + m.d33 * s[5];
        assert!(
            close(u[0], tau_u) && close(u[1], tau_r),
            "step {n}: {u:?} vs {:?}",
            [tau_u, tau_r]
        );
        prev = Some([psi, u_ez, r_ez]);
    }
    assert!(no_exact > 0, "the test never met |b| < |v|");
}

labc::labc_model! {
    /// The unicycle with `A` of the least-squares step at the measured heading, eq. (13).
    pub struct Measured;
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
    least_squares = measured;
}

#[test]
fn least_squares_at_the_measured_angle_projects_on_the_heading() {
    let (t, k) = (0.1, 0.6);
    let mut c = MeasuredController::new(
        Measured {},
        MeasuredGains::uniform(k),
        t,
        Extrapolation::Zero,
    )
    .unwrap();
    let mut rng = Lcg(3);
    for n in 0..200 {
        let s = [2.0 * rng.unit(), 2.0 * rng.unit(), 8.0 * rng.unit()];
        let r = [2.0 * rng.unit(), 2.0 * rng.unit()];
        let rn = [r[0] + 0.1, r[1] - 0.05];
        c.reset();
        let u = c.step(&s, &r, &rn).unwrap();
        let bx = target(rn[0], r[0], s[0], k, t);
        let by = target(rn[1], r[1], s[1], k, t);
        let th = unwrap_near(by.atan2(bx), s[2]);
        // (13): V = b_x cos θ + b_y sin θ at the measured θ; W from the θ row as in C2.
        let v = bx * s[2].cos() + by * s[2].sin();
        let w = target(th, th, s[2], k, t);
        assert!(
            close(u[0], v) && close(u[1], w),
            "step {n}: {u:?} vs {:?}",
            [v, w]
        );
    }
}

#[test]
fn special_situations_give_finite_commands() {
    // On the reference and at rest; a reference at rest ahead; a reversal (reference behind).
    let p = DynamicPreset::P3dxLaser.model();
    let mut d = PioneerDynamicController::new(
        p,
        PioneerDynamicGains::uniform(0.5),
        0.1,
        Extrapolation::First,
    )
    .unwrap();
    let mut v = VesselController::new(
        Vessel::NOMINAL,
        VesselGains::uniform(0.9),
        0.1,
        Extrapolation::First,
    )
    .unwrap();
    let cases: [([f64; 2], [f64; 2]); 3] = [
        ([0.0, 0.0], [0.0, 0.0]),
        ([1.0, 0.0], [1.0, 0.0]),
        ([-0.5, 0.0], [-0.6, 0.0]),
    ];
    for (r, rn) in cases {
        for _ in 0..3 {
            let u = d.step(&[0.0; 5], &r, &rn).unwrap();
            assert!(u.iter().all(|v| v.is_finite()), "{u:?}");
            let z = d.sacrificed_reference();
            assert!(z.iter().all(|v| v.is_finite()) && z[0].abs() <= std::f64::consts::PI + 1e-12);
            let u = v.step(&[0.0, 0.0, 0.0, 0.0, 0.3, 0.0], &r, &rn).unwrap();
            assert!(u.iter().all(|v| v.is_finite()), "{u:?}");
        }
    }
    // At rest on the reference the heading reference holds the measured heading.
    d.reset();
    d.step(&[0.0, 0.0, 0.7, 0.0, 0.0], &[0.0, 0.0], &[0.0, 0.0])
        .unwrap();
    assert_eq!(d.sacrificed_reference()[0], 0.7);
}

/// On the kinematic robot's perfect Euler model, the steady-state error on the eight shrinks with
/// the extrapolation order, the exact quadratic one lowest.
#[test]
fn exact_quadratic_extrapolation_has_the_lowest_floor_on_the_eight() {
    use labc::core::trajectory::{Planar, Trajectory};
    use labc::models::{PioneerKinematic, PioneerKinematicController, PioneerKinematicGains};
    let eight = Planar::paper_eight();
    let floor = |order: Extrapolation| {
        let model = PioneerKinematic {};
        let mut c =
            PioneerKinematicController::new(model, PioneerKinematicGains::uniform(0.8), 0.1, order)
                .unwrap();
        let (mut p, mut v, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        let mut x = [1.0, -1.0, 0.4];
        let mut worst: f64 = 0.0;
        for n in 0..1200 {
            let t = n as f64 * 0.1;
            eight.sample(t, &mut p, &mut v, &mut a);
            let r = p;
            eight.sample(t + 0.1, &mut p, &mut v, &mut a);
            let u = c.step(&x, &r, &p).unwrap();
            let d = model.derivative(&x, &u);
            for i in 0..3 {
                x[i] += 0.1 * d[i];
            }
            if n >= 600 {
                worst = worst.max(((x[0] - p[0]).powi(2) + (x[1] - p[1]).powi(2)).sqrt());
            }
        }
        worst
    };
    let (z, f, s, q) = (
        floor(Extrapolation::Zero),
        floor(Extrapolation::First),
        floor(Extrapolation::Second),
        floor(Extrapolation::Quadratic),
    );
    assert!(
        q < s && s < f && f < z,
        "zero {z:.2e}, first {f:.2e}, second {s:.2e}, quadratic {q:.2e}"
    );
    // Measured: zero 1.2e-2, first 3.0e-4, second 1.5e-4 (the paper's Taylor step halves the
    // first-order error), quadratic 2.1e-5.
    assert!(
        s < 0.6 * f && 4.0 * q < s,
        "zero {z:.2e}, first {f:.2e}, second {s:.2e}, quadratic {q:.2e}"
    );
}

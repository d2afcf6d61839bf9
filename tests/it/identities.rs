//! The LABC identities of the Euler design on a perfect plant (the design model stepped exactly
//! by its own Euler map, eq. (24)).

use labc::core::angle::wrap_pi;
use labc::core::trajectory::{Planar, Trajectory};
use labc::models::{PioneerKinematic, PioneerKinematicController, PioneerKinematicGains};
use labc::Extrapolation;

/// Euler step of the unicycle, eq. (24).
fn euler(s: [f64; 3], u: [f64; 2], t: f64) -> [f64; 3] {
    [
        s[0] + t * u[0] * s[2].cos(),
        s[1] + t * u[0] * s[2].sin(),
        s[2] + t * u[1],
    ]
}

fn position(traj: &Planar, t: f64) -> [f64; 2] {
    let (mut p, mut v, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
    traj.sample(t, &mut p, &mut v, &mut a);
    p
}

/// Runs C2 on the perfect plant, checking at every step:
/// - sacrificed: `θ_ez,n+1 − θ_{n+1} = k_θ (θ_ez,n − θ_n)`, with θ_ez,n+1 the extrapolated value;
/// - tracked: `e_{n+1} = k e_n + r_n`, `r_n = T V_n (cos θ_ez,n − cos θ_n, sin θ_ez,n − sin θ_n)`,
///   the part of the intended step `T V_n (cos θ_ez, sin θ_ez)` the heading mismatch prevents.
///
/// Returns the tracking-error norms.
fn run(
    traj: &Planar,
    s0: [f64; 3],
    k: [f64; 3],
    t: f64,
    steps: usize,
    ext: Extrapolation,
) -> Vec<f64> {
    let gains = PioneerKinematicGains {
        x: k[0],
        y: k[1],
        theta: k[2],
    };
    let mut c = PioneerKinematicController::new(PioneerKinematic {}, gains, t, ext).unwrap();
    let mut s = s0;
    let mut norms = Vec::new();
    for n in 0..steps {
        let (r, rn) = (
            position(traj, n as f64 * t),
            position(traj, (n + 1) as f64 * t),
        );
        let u = c.step(&s, &r, &rn).unwrap();
        let th_ez = c.sacrificed_reference()[0];
        let th_ez_next = c.sacrificed_reference_next()[0];
        let next = euler(s, u, t);
        // Sacrificed error contracts by k_θ against the extrapolated reference.
        let lhs = th_ez_next - next[2];
        let rhs = k[2] * (th_ez - s[2]);
        assert!(
            (lhs - rhs).abs() < 1e-10,
            "step {n}: sacrificed {lhs} vs {rhs}"
        );
        // Tracked errors.
        let e = [r[0] - s[0], r[1] - s[1]];
        let e_next = [rn[0] - next[0], rn[1] - next[1]];
        let r_n = [
            t * u[0] * (th_ez.cos() - s[2].cos()),
            t * u[0] * (th_ez.sin() - s[2].sin()),
        ];
        for i in 0..2 {
            let expected = k[i] * e[i] + r_n[i];
            assert!(
                (e_next[i] - expected).abs() < 1e-10,
                "step {n}, axis {i}: {} vs {expected}",
                e_next[i]
            );
        }
        norms.push(e_next[0].hypot(e_next[1]));
        s = next;
    }
    norms
}

#[test]
fn identities_hold_at_every_step_from_a_large_initial_error() {
    for ext in [
        Extrapolation::Zero,
        Extrapolation::First,
        Extrapolation::Second,
    ] {
        run(
            &Planar::paper_eight(),
            [0.0, 0.0, 0.0],
            [0.9, 0.8, 0.7],
            0.1,
            600,
            ext,
        );
        run(
            &Planar::paper_sine(),
            [0.3, -0.4, 2.5],
            [0.5, 0.6, 0.3],
            0.1,
            300,
            ext,
        );
    }
}

#[test]
fn on_a_straight_line_with_heading_on_its_reference_error_shrinks_by_exactly_k() {
    // Line along direction φ; the robot starts off the line with the heading already on θ_ez,0.
    let phi: f64 = 0.4;
    let line = Planar::Line {
        start: [1.0, 2.0],
        velocity: [0.5 * phi.cos(), 0.5 * phi.sin()],
    };
    let k = 0.8;
    let t = 0.1;
    // With equal gains, Δ_n = r_{n+1} − r_n + (1 − k) e_n: choose e_0 along the line so that every
    // Δ_n points along φ, and θ_0 = φ = θ_ez,0.
    let e0 = [0.3 * phi.cos(), 0.3 * phi.sin()];
    let s0 = [1.0 - e0[0], 2.0 - e0[1], phi];
    let gains = PioneerKinematicGains::uniform(k);
    let mut c = PioneerKinematicController::new(PioneerKinematic {}, gains, t, Extrapolation::Zero)
        .unwrap();
    let mut s = s0;
    for n in 0..200 {
        let (r, rn) = (
            position(&line, n as f64 * t),
            position(&line, (n + 1) as f64 * t),
        );
        let u = c.step(&s, &r, &rn).unwrap();
        assert!(wrap_pi(c.sacrificed_reference()[0] - phi).abs() < 1e-12);
        let next = euler(s, u, t);
        for i in 0..2 {
            let (e, en) = (r[i] - s[i], rn[i] - next[i]);
            assert!(
                (en - k * e).abs() < 1e-10,
                "step {n}: e_(n+1) = {en}, k e_n = {}",
                k * e
            );
        }
        s = next;
    }
}

/// Largest tracking error over the second half of a 60 s run of the eight.
fn eight_floor(t: f64, ext: Extrapolation) -> f64 {
    let steps = (60.0 / t).round() as usize;
    let norms = run(
        &Planar::paper_eight(),
        [0.0, 0.0, 0.0],
        [0.5, 0.5, 0.5],
        t,
        steps,
        ext,
    );
    norms[steps / 2..].iter().copied().fold(0.0, f64::max)
}

#[test]
fn tracking_error_converges_on_a_circle_and_the_eight() {
    // On a circle θ_ez grows linearly, so first-order extrapolation (30) is exact and the error
    // converges to zero.
    let circle = Planar::Circle {
        center: [0.0, 0.0],
        radius: 2.0,
        omega: 0.2,
        phase: 0.0,
    };
    let norms = run(
        &circle,
        [0.5, -0.5, 0.0],
        [0.8, 0.8, 0.8],
        0.1,
        600,
        Extrapolation::First,
    );
    assert!(norms[599] < 1e-9, "circle: final error {}", norms[599]);
    // On the eight θ_ez is not polynomial: the only residual is the extrapolation error of (30),
    // O(T^2) for order 0 and O(T^3) for order 1, so halving T divides the floor by 4 and by 8.
    let r0 = eight_floor(0.1, Extrapolation::Zero) / eight_floor(0.05, Extrapolation::Zero);
    let r1 = eight_floor(0.1, Extrapolation::First) / eight_floor(0.05, Extrapolation::First);
    assert!((3.5..4.5).contains(&r0), "order-0 floor ratio {r0}");
    assert!((7.0..9.0).contains(&r1), "order-1 floor ratio {r1}");
    // ... and with a small period the error on the eight converges below 1e-9.
    let floor = eight_floor(0.002, Extrapolation::First);
    assert!(floor < 1e-9, "eight at T = 2 ms: {floor}");
}

//! Plants unlike the paper's kinematic unicycle, each derived by the structural analysis and
//! checked on its perfect Euler model (`x_{n+1} = x_n + T f(x_n, u_n)`): exact per-row identities
//! where the design gives them, and convergence to 1e-6 on a straight line (and a circle where the
//! sacrificed references are then linear in time, so first-order extrapolation is exact).

use labc::prelude::*;

labc::labc_model! {
    /// A unicycle whose velocities follow their commands with a first-order lag: an uneven
    /// cascade (level 2 holds the θ row, input-free, and the v row, with an input).
    pub struct LagUnicycle;
    params { tau }
    states { x, y, theta, v, w }
    inputs { vc, wc }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
        der(v) = (vc - v) / tau;
        der(w) = (wc - w) / tau;
    }
    tracked { x, y }
    sacrificed { theta, v, w }
    extrapolation = first;
}

labc::labc_model! {
    /// A drag-free hovercraft with thrust along its heading: four levels.
    pub struct Hovercraft;
    params { m, j }
    states { x, y, vx, vy, theta, omega }
    inputs { f, torque }
    dynamics {
        der(x) = vx;
        der(y) = vy;
        der(vx) = f * cos(theta) / m;
        der(vy) = f * sin(theta) / m;
        der(theta) = omega;
        der(omega) = torque / j;
    }
    tracked { x, y }
    sacrificed { vx, vy, theta, omega }
    extrapolation = first;
}

labc::labc_model! {
    /// The unicycle's point a distance `a` ahead of the axle: the tracked rows are square and
    /// nonsingular in both inputs, so θ is internal (the classic point-ahead controller).
    pub struct PointAhead;
    params { a }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta) - a * w * sin(theta);
        der(y) = v * sin(theta) + a * w * cos(theta);
        der(theta) = w;
    }
    tracked { x, y }
    sacrificed { theta }
}

labc::labc_model! {
    /// A planar quadrotor: thrust along the body axis tilted by φ (`−sin φ`, `cos φ`) against
    /// gravity, a rotated polar pair with a constant offset.
    pub struct PlanarQuad;
    params { m, j, g }
    states { x, z, vx, vz, phi, omega }
    inputs { thrust, torque }
    dynamics {
        der(x) = vx;
        der(z) = vz;
        der(vx) = -(thrust / m) * sin(phi);
        der(vz) = thrust / m * cos(phi) - g;
        der(phi) = omega;
        der(omega) = torque / j;
    }
    tracked { x, z }
    sacrificed { vx, vz, phi, omega }
    extrapolation = first;
}

labc::labc_model! {
    /// A car-like robot (wheelbase `l`, steering angle δ driven by its rate): the θ row is
    /// `v tan(δ) / l`, inverted for δ.
    pub struct Car;
    params { l }
    states { x, y, theta, delta }
    inputs { v, steer }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = v * tan(delta) / l;
        der(delta) = steer;
    }
    tracked { x, y }
    sacrificed { theta, delta }
    extrapolation = first;
}

labc::labc_model! {
    /// A fully actuated omnidirectional base, body-frame velocity commands: nothing sacrificed.
    pub struct Omni;
    params { }
    states { x, y, theta }
    inputs { vx, vy, w }
    dynamics {
        der(x) = vx * cos(theta) - vy * sin(theta);
        der(y) = vx * sin(theta) + vy * cos(theta);
        der(theta) = w;
    }
    tracked { x, y, theta }
    sacrificed { }
}

labc::labc_model! {
    /// Three rows coupled in a cycle: one 3×3 linear block.
    pub struct Cyclic;
    params { c }
    states { a, b, e }
    inputs { u1, u2, u3 }
    dynamics {
        der(a) = u1 + c * u2;
        der(b) = u2 + c * u3;
        der(e) = u3 + c * u1 + a;
    }
    tracked { a, b, e }
    sacrificed { }
}

const T: f64 = 0.1;

/// Runs a controller on its perfect Euler model; `check` sees every step's state, references,
/// command and next state. Returns the last tracked error.
fn run<C: Controller, M: Model>(
    c: &mut C,
    model: &M,
    x0: &[f64],
    tracked: &[usize],
    reference: impl Fn(f64) -> Vec<f64>,
    steps: usize,
    mut check: impl FnMut(&mut C, &[f64], &[f64], &[f64], &[f64], &[f64]),
) -> f64 {
    let nu = model.input_names().len();
    let mut x = x0.to_vec();
    let mut err = f64::INFINITY;
    for n in 0..steps {
        let t = n as f64 * T;
        let (r, rn) = (reference(t), reference(t + T));
        let zeros = vec![0.0; r.len()];
        let input = StepInput {
            time: t,
            state: &x,
            measured_inputs: &[],
            reference: Reference {
                now: &r,
                next: &rn,
                rate: &zeros,
                accel: &zeros,
                preview: &[],
            },
        };
        let mut u = vec![0.0; nu];
        c.step(&input, &mut u)
            .unwrap_or_else(|e| panic!("step {n}: {e}"));
        let mut dx = vec![0.0; x.len()];
        model.derivative(&x, &u, &mut dx);
        let next: Vec<f64> = x.iter().zip(&dx).map(|(a, d)| a + T * d).collect();
        check(c, &x, &r, &rn, &u, &next);
        err = tracked
            .iter()
            .zip(&rn)
            .map(|(&i, r)| (next[i] - r).abs())
            .fold(0.0, f64::max);
        x = next;
    }
    err
}

fn line(t: f64) -> Vec<f64> {
    vec![1.0 + 0.4 * t, -0.5 + 0.3 * t]
}

fn circle(t: f64) -> Vec<f64> {
    let w = 0.2;
    vec![2.0 * (w * t).cos(), 2.0 * (w * t).sin()]
}

fn no_check<C>(_: &mut C, _: &[f64], _: &[f64], _: &[f64], _: &[f64], _: &[f64]) {}

#[test]
fn lag_unicycle_identities_hold_and_it_tracks() {
    let model = LagUnicycle { tau: 0.3 };
    let k = 0.9;
    let mut c =
        LagUnicycleController::new(model, LagUnicycleGains::uniform(k), T, Extrapolation::First)
            .unwrap();
    assert_eq!(LagUnicycleController::SACRIFICED_NAMES, ["theta", "v", "w"]);
    let x0 = [0.0, 0.0, 0.3, 0.0, 0.0];
    let err = run(
        &mut c,
        &model,
        &x0,
        &[0, 1],
        line,
        600,
        |c, x, r, rn, u, next| {
            let [th, v, w] = c.sacrificed_reference();
            let [th_n, v_n, w_n] = c.sacrificed_reference_next();
            // Level 1 is exact at the references: x + T v_ez cos θ_ez = x_ref,n+1 − k (x_ref,n − x).
            for (i, trig) in [(0, th.cos()), (1, th.sin())] {
                let want = rn[i] - k * (r[i] - x[i]);
                assert!((x[i] + T * v * trig - want).abs() < 1e-12);
            }
            // Rows with an input contract exactly against their extrapolated references.
            assert!(((v_n - next[3]) - k * (v - x[3])).abs() < 1e-12);
            assert!(((w_n - next[4]) - k * (w - x[4])).abs() < 1e-12);
            // The input-free θ row: exact up to the w mismatch, e_θ,n+1 = k e_θ,n + T (w_ez − w).
            assert!(((th_n - next[2]) - (k * (th - x[2]) + T * (w - x[4]))).abs() < 1e-12);
            assert!(u.iter().all(|u| u.is_finite()));
        },
    );
    assert!(err < 1e-6, "line: {err}");
    let mut c =
        LagUnicycleController::new(model, LagUnicycleGains::uniform(k), T, Extrapolation::First)
            .unwrap();
    let err = run(
        &mut c,
        &model,
        &[2.3, 0.2, 1.5, 0.0, 0.0],
        &[0, 1],
        circle,
        1500,
        no_check,
    );
    assert!(err < 1e-6, "circle: {err}");
}

#[test]
fn hovercraft_tracks_through_four_levels() {
    let model = Hovercraft { m: 2.0, j: 0.5 };
    let mut c = HovercraftController::new(
        model,
        HovercraftGains::uniform(0.95),
        T,
        Extrapolation::First,
    )
    .unwrap();
    let x0 = [0.0, 0.0, 0.0, 0.0, 0.4, 0.0];
    let k = 0.95;
    let err = run(
        &mut c,
        &model,
        &x0,
        &[0, 1],
        line,
        3000,
        |c, x, _, _, u, next| {
            // The velocity rows decide the thrust with θ at its reference: each contracts against
            // its reference up to the heading mismatch, T f (cos θ_ez − cos θ) / m (and sin).
            let (z, zn) = (c.sacrificed_reference(), c.sacrificed_reference_next());
            assert_eq!(
                HovercraftController::SACRIFICED_NAMES,
                ["vx", "vy", "theta", "omega"]
            );
            let th = z[2];
            let mismatch = [th.cos() - x[4].cos(), th.sin() - x[4].sin()];
            for (slot, i) in [(0, 2), (1, 3)] {
                let lhs = (zn[slot] - next[i]) - k * (z[slot] - x[i]);
                assert!(
                    (lhs - T * u[0] * mismatch[slot] / 2.0).abs() < 1e-12,
                    "{lhs}"
                );
            }
        },
    );
    assert!(err < 1e-6, "line: {err}");
}

#[test]
fn point_ahead_errors_shrink_by_exactly_k() {
    let model = PointAhead { a: 0.2 };
    let k = [0.6, 0.3];
    let gains = PointAheadGains { x: k[0], y: k[1] };
    let mut c = PointAheadController::new(model, gains, T, Extrapolation::Zero).unwrap();
    assert!(PointAheadController::SACRIFICED_NAMES.is_empty());
    let err = run(
        &mut c,
        &model,
        &[0.0, 0.0, 0.5],
        &[0, 1],
        circle,
        300,
        |_, x, r, rn, _, next| {
            for i in 0..2 {
                let (e, en) = (r[i] - x[i], rn[i] - next[i]);
                assert!((en - k[i] * e).abs() < 1e-12, "{en} vs {}", k[i] * e);
            }
        },
    );
    assert!(err < 1e-6, "{err}");
}

#[test]
fn planar_quadrotor_tracks_with_a_rotated_offset_polar_pair() {
    let model = PlanarQuad {
        m: 1.5,
        j: 0.02,
        g: 9.81,
    };
    let mut c = PlanarQuadController::new(
        model,
        PlanarQuadGains::uniform(0.95),
        T,
        Extrapolation::First,
    )
    .unwrap();
    let x0 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let k = 0.95;
    let err = run(
        &mut c,
        &model,
        &x0,
        &[0, 1],
        line,
        3000,
        |c, x, _, _, u, next| {
            // Up to the tilt mismatch: −T F/m (sin φ_ez − sin φ) and T F/m (cos φ_ez − cos φ).
            assert_eq!(
                PlanarQuadController::SACRIFICED_NAMES,
                ["vx", "vz", "phi", "omega"]
            );
            let (z, zn) = (c.sacrificed_reference(), c.sacrificed_reference_next());
            let phi = z[2];
            let mismatch = [-(phi.sin() - x[4].sin()), phi.cos() - x[4].cos()];
            for (slot, i) in [(0, 2), (1, 3)] {
                let lhs = (zn[slot] - next[i]) - k * (z[slot] - x[i]);
                assert!(
                    (lhs - T * u[0] / 1.5 * mismatch[slot]).abs() < 1e-12,
                    "{lhs}"
                );
            }
        },
    );
    assert!(err < 1e-6, "line: {err}");
}

#[test]
fn car_tracks_by_inverting_the_steering_tangent() {
    let model = Car { l: 0.5 };
    let mut c = CarController::new(model, CarGains::uniform(0.9), T, Extrapolation::First).unwrap();
    let x0 = [0.5, -0.8, 0.3, 0.0];
    let err = run(&mut c, &model, &x0, &[0, 1], line, 1500, no_check);
    assert!(err < 1e-6, "line: {err}");
    let mut c = CarController::new(model, CarGains::uniform(0.9), T, Extrapolation::First).unwrap();
    let err = run(
        &mut c,
        &model,
        &[2.2, 0.1, 1.6, 0.0],
        &[0, 1],
        circle,
        3000,
        no_check,
    );
    assert!(err < 1e-6, "circle: {err}");
}

#[test]
fn fully_actuated_plants_shrink_every_error_by_exactly_k() {
    let k = [0.5, 0.2, 0.7];
    let model = Omni {};
    let gains = OmniGains {
        x: k[0],
        y: k[1],
        theta: k[2],
    };
    let mut c = OmniController::new(model, gains, T, Extrapolation::Zero).unwrap();
    let reference = |t: f64| vec![(0.3 * t).sin(), (0.2 * t).cos(), 0.1 * t];
    let err = run(
        &mut c,
        &model,
        &[1.0, -1.0, 3.0],
        &[0, 1, 2],
        reference,
        200,
        |_, x, r, rn, _, next| {
            for i in 0..3 {
                assert!(((rn[i] - next[i]) - k[i] * (r[i] - x[i])).abs() < 1e-12);
            }
        },
    );
    assert!(err < 1e-6, "{err}");
    let model = Cyclic { c: 0.7 };
    let gains = CyclicGains {
        a: k[0],
        b: k[1],
        e: k[2],
    };
    let mut c = CyclicController::new(model, gains, T, Extrapolation::Zero).unwrap();
    let err = run(
        &mut c,
        &model,
        &[1.0, 2.0, 3.0],
        &[0, 1, 2],
        reference,
        200,
        |_, x, r, rn, _, next| {
            for i in 0..3 {
                assert!(((rn[i] - next[i]) - k[i] * (r[i] - x[i])).abs() < 1e-12);
            }
        },
    );
    assert!(err < 1e-6, "{err}");
    // c = −1 makes the cyclic block singular (det = 1 + c³ = 0, rank 2): the step takes the
    // minimum-norm least-squares best, flagged. On the references every target is 0, so
    // b − d = (0, 0, −a) = (0, 0, −1) and A = [[1, −1, 0], [0, 1, −1], [−1, 0, 1]], whose range
    // is the plane ⟂ (1, 1, 1) and whose null space is (1, 1, 1): A⁺ (b − d) solves
    // A u = (1/3, 1/3, −2/3) (the projection) with u ⟂ (1, 1, 1), u = (1/3, 0, −1/3).
    let mut c = CyclicController::new(Cyclic { c: -1.0 }, gains, T, Extrapolation::Zero).unwrap();
    let x = [1.0, 0.0, 0.0];
    let u = c.step(&x, &[1.0, 0.0, 0.0], &[1.0, 0.0, 0.0]).unwrap();
    let want = [1.0 / 3.0, 0.0, -1.0 / 3.0];
    for (g, w) in u.iter().zip(want) {
        assert!((g - w).abs() < 1e-12, "{u:?}");
    }
    assert!(labc::Controller::clamped(&c));
}

/// Where the tracked rows are square and nonsingular in the inputs, the generated controller is
/// the generic runtime LABC step (`u = A⁺ b` from the model at run time).
#[test]
#[cfg(feature = "generic")]
fn square_input_plants_equal_the_generic_runtime_path() {
    use labc::core::generic::GenericLabc;
    fn compare<C: Controller>(c: &mut C, model: &dyn Model, tracked: &[usize], gains: &[f64]) {
        let mut g = GenericLabc::new(model, tracked, gains, T).unwrap();
        let mut seed = 99u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 4.0 - 2.0
        };
        let nu = model.input_names().len();
        for n in 0..200 {
            let x: Vec<f64> = (0..model.state_names().len()).map(|_| rnd()).collect();
            let r: Vec<f64> = tracked.iter().map(|_| rnd()).collect();
            let rn: Vec<f64> = r.iter().map(|v| v + 0.1 * rnd()).collect();
            let zeros = vec![0.0; r.len()];
            let input = StepInput {
                time: 0.0,
                state: &x,
                measured_inputs: &[],
                reference: Reference {
                    now: &r,
                    next: &rn,
                    rate: &zeros,
                    accel: &zeros,
                    preview: &[],
                },
            };
            let mut u = vec![0.0; nu];
            c.step(&input, &mut u).unwrap();
            let v = g.step(&x, &r, &rn).unwrap();
            for (a, b) in u.iter().zip(&v) {
                assert!(
                    (a - b).abs() <= 1e-10 * (1.0 + a.abs()),
                    "step {n}: {u:?} vs {v:?}"
                );
            }
        }
    }
    let k = [0.6, 0.3];
    let m = PointAhead { a: 0.2 };
    let mut c =
        PointAheadController::new(m, PointAheadGains::from_array(k), T, Extrapolation::Zero)
            .unwrap();
    compare(&mut c, &m, &[0, 1], &k);
    let k = [0.5, 0.2, 0.7];
    let m = Omni {};
    let mut c = OmniController::new(m, OmniGains::from_array(k), T, Extrapolation::Zero).unwrap();
    compare(&mut c, &m, &[0, 1, 2], &k);
    let m = Cyclic { c: 0.7 };
    let mut c =
        CyclicController::new(m, CyclicGains::from_array(k), T, Extrapolation::Zero).unwrap();
    compare(&mut c, &m, &[0, 1, 2], &k);
}

labc::labc_model! {
    /// A mecanum base: four wheel speeds for three body velocities, an over-actuated level
    /// solved by the minimum-norm least squares.
    pub struct Mecanum;
    params { r, l }
    states { x, y, theta }
    inputs { w1, w2, w3, w4 }
    dynamics {
        der(x) = r / 4.0 * ((w1 + w2 + w3 + w4) * cos(theta) - (-w1 + w2 + w3 - w4) * sin(theta));
        der(y) = r / 4.0 * ((w1 + w2 + w3 + w4) * sin(theta) + (-w1 + w2 + w3 - w4) * cos(theta));
        der(theta) = r / (4.0 * l) * (-w1 + w2 - w3 + w4);
    }
    tracked { x, y, theta }
    sacrificed { }
}

#[test]
fn an_over_actuated_level_takes_the_minimum_norm_command() {
    let model = Mecanum { r: 0.05, l: 0.3 };
    let k = [0.5, 0.6, 0.7];
    let mut c =
        MecanumController::new(model, MecanumGains::from_array(k), T, Extrapolation::Zero).unwrap();
    let reference = |t: f64| vec![0.5 * t, 0.2 * (0.5 * t).sin(), 0.1 * t];
    let err = run(
        &mut c,
        &model,
        &[0.3, -0.2, 0.1],
        &[0, 1, 2],
        reference,
        200,
        |_, x, r, rn, u, next| {
            for i in 0..3 {
                assert!(((rn[i] - next[i]) - k[i] * (r[i] - x[i])).abs() < 1e-10);
            }
            // Minimum norm: the command has no component in the null space of the wheel map,
            // which is (1, 1, −1, −1) for this geometry.
            let null = (u[0] + u[1] - u[2] - u[3]) / 2.0;
            assert!(
                null.abs() < 1e-9 * (1.0 + u.iter().map(|v| v.abs()).sum::<f64>()),
                "{u:?}"
            );
        },
    );
    assert!(err < 1e-6, "{err}");
}

/// The dynamic Pioneer and the vessel on their own perfect Euler models: the rows with an input
/// contract exactly against their extrapolated references, and both track a line to 1e-6. (On
/// this unconstrained model the dynamic robot's per-step cascade needs uniform gains of about 0.8
/// or more with first-order extrapolation; 0.5 diverges, 0.7 leaves a residual.)
#[test]
fn dynamic_pioneer_and_vessel_track_on_their_perfect_models() {
    use labc::models::{
        DynamicPreset, PioneerDynamicController, PioneerDynamicGains, Vessel, VesselController,
        VesselGains,
    };
    let p = DynamicPreset::P3dxLaser.model();
    let k = 0.85;
    let mut c =
        PioneerDynamicController::new(p, PioneerDynamicGains::uniform(k), T, Extrapolation::First)
            .unwrap();
    let x0 = [0.0, 0.0, 0.0, 0.0, 0.0];
    let err = run(
        &mut c,
        &p,
        &x0,
        &[0, 1],
        line,
        1500,
        |c, x, r, rn, _, next| {
            let (z, zn) = (c.sacrificed_reference(), c.sacrificed_reference_next());
            // Level 1 at the references: x + T V_ez cos θ_ez = x_ref,n+1 − k (x_ref,n − x).
            for (i, trig) in [(0, z[0].cos()), (1, z[0].sin())] {
                let d = x[i] + T * z[1] * trig - (rn[i] - k * (r[i] - x[i]));
                assert!(d.abs() < 1e-12, "{d} {z:?} {x:?} {r:?} {rn:?}");
            }
            // The v and w rows hold the inputs: exact contraction.
            let lhs = (zn[1] - next[3]) - k * (z[1] - x[3]);
            assert!(
                lhs.abs() < 1e-12 * (1.0 + z[1].abs() / T),
                "{lhs} {z:?} {zn:?} {x:?}"
            );
            assert!(((zn[2] - next[4]) - k * (z[2] - x[4])).abs() < 1e-12);
        },
    );
    assert!(err < 1e-6, "dynamic Pioneer: {err}");

    let v = Vessel::NOMINAL;
    let k = 0.95;
    let mut c = VesselController::new(v, VesselGains::uniform(k), T, Extrapolation::First).unwrap();
    let x0 = [-1.0, -2.0, 0.0, 0.0, 0.0, 0.0];
    let err = run(
        &mut c,
        &v,
        &x0,
        &[0, 1],
        line,
        10000,
        |c, x, _, _, _, next| {
            let (z, zn) = (c.sacrificed_reference(), c.sacrificed_reference_next());
            assert!(((zn[1] - next[3]) - k * (z[1] - x[3])).abs() < 1e-9);
            assert!(((zn[2] - next[5]) - k * (z[2] - x[5])).abs() < 1e-9);
        },
    );
    assert!(err < 1e-6, "vessel: {err}");
}

labc::labc_model! {
    /// Four rows coupled in a cycle: one 4×4 linear block (solved by the fixed-size SVD).
    pub struct Cyclic4;
    params { c }
    states { a, b, e, f }
    inputs { u1, u2, u3, u4 }
    dynamics {
        der(a) = u1 + c * u2;
        der(b) = u2 + c * u3;
        der(e) = u3 + c * u4;
        der(f) = u4 + c * u1 + sin(a);
    }
    tracked { a, b, e, f }
    sacrificed { }
}

#[test]
fn a_four_by_four_linear_block_shrinks_every_error_by_exactly_k() {
    let k = [0.5, 0.2, 0.7, 0.4];
    let model = Cyclic4 { c: 0.6 };
    let mut c =
        Cyclic4Controller::new(model, Cyclic4Gains::from_array(k), T, Extrapolation::Zero).unwrap();
    let reference = |t: f64| vec![(0.3 * t).sin(), (0.2 * t).cos(), 0.1 * t, 1.0];
    let err = run(
        &mut c,
        &model,
        &[1.0, 2.0, 3.0, -1.0],
        &[0, 1, 2, 3],
        reference,
        200,
        |_, x, r, rn, _, next| {
            for i in 0..4 {
                assert!(((rn[i] - next[i]) - k[i] * (r[i] - x[i])).abs() < 1e-10);
            }
        },
    );
    assert!(err < 1e-6, "{err}");
}

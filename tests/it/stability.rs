//! The linearised closed loop of a design on its own model: the Jacobian the dual numbers give
//! equals a central finite difference of the simulated map; the spectral radius equals the decay
//! rate of an error measured by simulating the compiled controller on a hand-written Euler model
//! (C2 and a lag rover, several gains); the known cases (C2 with a tracked gain 0 and a heading
//! gain 0.3 unstable, uniform 0.7 stable; a fully actuated plant has exactly its largest gain).

use labc::codegen::stability::{ClosedLoop, Nominal, Settings};
use labc::interpreted::SourceModel;
use labc::models::{PioneerKinematic, PioneerKinematicController, PioneerKinematicGains};
use labc::Extrapolation;

include!("../../scenarios/plants/rover.rs");

const T: f64 = 0.1;
const LINE: Nominal = Nominal::Line {
    speed: 0.3,
    heading: 0.4,
};

fn pioneer(name: &str) -> SourceModel {
    let src = std::fs::read_to_string("labc-models/src/pioneer.rs").unwrap();
    SourceModel::parse(&src, "pioneer.rs", Some(name)).unwrap()
}

fn rover() -> SourceModel {
    SourceModel::parse(
        include_str!("../../scenarios/plants/rover.rs"),
        "rover.rs",
        Some("LagRover"),
    )
    .unwrap()
}

fn closed_loop(m: &SourceModel, params: &[f64], gains: &[f64], e: Extrapolation) -> ClosedLoop {
    ClosedLoop::new(
        m.derived(),
        &Settings {
            params: params.to_vec(),
            gains: gains.to_vec(),
            period: T,
            extrapolation: Some(e),
            integral: None,
            on_flow: false,
        },
    )
    .unwrap()
}

/// The largest difference between the exact Jacobian and a central difference of the map, at
/// the steady motion and at a point off it.
fn jacobian_error(cl: &mut ClosedLoop) -> f64 {
    let z0 = cl.steady(&LINE).unwrap_or_else(|e| panic!("{cl:?}: {e}"));
    let mut worst = 0.0f64;
    for off in [0.0, 0.02] {
        let z: Vec<f64> = z0
            .iter()
            .enumerate()
            .map(|(i, v)| v + off * ((i as f64 * 1.7).sin()))
            .collect();
        let j = cl.jacobian(&z, &LINE, 0).unwrap();
        let h = 1e-6;
        for c in 0..z.len() {
            let (mut zp, mut zm) = (z.clone(), z.clone());
            zp[c] += h;
            zm[c] -= h;
            let (fp, fm) = (
                cl.map(&zp, &LINE, 0).unwrap(),
                cl.map(&zm, &LINE, 0).unwrap(),
            );
            for r in 0..z.len() {
                let fd = (fp[r] - fm[r]) / (2.0 * h);
                worst = worst.max((j[(r, c)] - fd).abs() / (1.0 + fd.abs()));
            }
        }
    }
    worst
}

fn source(decl: &str, name: &str) -> SourceModel {
    SourceModel::parse(
        &format!("labc::labc_model! {{ {decl} }}"),
        "test.rs",
        Some(name),
    )
    .unwrap()
}

#[test]
fn the_dual_jacobian_is_a_central_difference_of_the_map() {
    let p = labc::models::DynamicPreset::default().model();
    let dynamic = p.param_values();
    let v = labc::models::Vessel::NOMINAL;
    let vessel = v.param_values();
    let vessel_src = std::fs::read_to_string("labc-models/src/vessel.rs").unwrap();
    let vessel_model = SourceModel::parse(&vessel_src, "vessel.rs", Some("Vessel")).unwrap();
    let kinked = source(
        "pub struct Kinked; params { c } states { a, s } inputs { u }
         dynamics { der(a) = s + c * sin(s); der(s) = u; } tracked { a } sacrificed { s }",
        "Kinked",
    );
    let over = source(
        "pub struct Redundant; params { } states { a, b } inputs { u, v, w }
         dynamics { der(a) = u + 0.5 * sin(b) * v; der(b) = w + cos(a) * v; }
         tracked { a, b } sacrificed { }",
        "Redundant",
    );
    let cases: Vec<(&str, ClosedLoop)> = vec![
        (
            "C2",
            closed_loop(
                &pioneer("PioneerKinematic"),
                &[],
                &[0.7; 3],
                Extrapolation::First,
            ),
        ),
        (
            "C1 (continuous, flow)",
            closed_loop(
                &pioneer("PioneerContinuous"),
                &[],
                &[2.0; 3],
                Extrapolation::Zero,
            ),
        ),
        (
            "C3 (trapezoidal, flow)",
            closed_loop(
                &pioneer("PioneerTrapezoidal"),
                &[],
                &[0.7; 3],
                Extrapolation::Zero,
            ),
        ),
        (
            "C5 (exact map)",
            closed_loop(
                &pioneer("PioneerExact"),
                &[],
                &[0.6; 3],
                Extrapolation::Zero,
            ),
        ),
        (
            "dynamic Pioneer",
            closed_loop(
                &pioneer("PioneerDynamic"),
                &dynamic,
                &[0.8; 5],
                Extrapolation::Second,
            ),
        ),
        (
            "vessel",
            closed_loop(
                &vessel_model,
                &vessel,
                &vec![0.95; vessel_model.gain_names().unwrap().len()],
                Extrapolation::First,
            ),
        ),
        (
            "lag rover",
            closed_loop(&rover(), &[0.3], &[0.8; 4], Extrapolation::First),
        ),
        (
            "numeric block",
            closed_loop(&kinked, &[0.3], &[0.6, 0.5], Extrapolation::First),
        ),
        (
            "least-squares block",
            closed_loop(&over, &[], &[0.6, 0.5], Extrapolation::Zero),
        ),
    ];
    for (name, mut cl) in cases {
        let e = jacobian_error(&mut cl);
        assert!(e <= 1e-6, "{name}: the Jacobian differs by {e:e}");
    }
}

/// The tracked error's decay rate per sample, measured on a simulation: `step` runs the
/// controller and the plant from the state and returns the next state and the tracked error.
fn measured_decay(mut step: impl FnMut(usize) -> f64, rho: f64) -> f64 {
    // Measured over 20 samples once the faster modes have died out, while the error is still
    // far above round-off (it starts at 1e-4).
    let end = ((1e-9f64 / 1e-4).ln() / rho.ln())
        .floor()
        .clamp(40.0, 250.0) as usize;
    let start = end - 20;
    // Two samples on the steady motion first (the history fills); the error is made at the
    // third.
    let e: Vec<f64> = (0..=end + 2).map(&mut step).collect();
    (e[end + 2] / e[start + 2]).powf(1.0 / (end - start) as f64)
}

/// One sample of the Euler unicycle under the command `u = (V, W)`, written by hand.
fn unicycle(x: [f64; 3], u: [f64; 2]) -> [f64; 3] {
    [
        x[0] + T * u[0] * x[2].cos(),
        x[1] + T * u[0] * x[2].sin(),
        x[2] + T * u[1],
    ]
}

/// The reference of the line at sample `n` (`z_ref,n`).
fn line(n: usize) -> [f64; 2] {
    let (speed, heading): (f64, f64) = (0.3, 0.4); // LINE
    let t = n as f64 * T;
    [speed * heading.cos() * t, speed * heading.sin() * t]
}

#[test]
fn the_spectral_radius_is_the_decay_rate_of_the_simulated_error() {
    // C2 on the Euler unicycle.
    for gains in [
        [0.7, 0.7, 0.7],
        [0.8, 0.8, 0.5],
        [0.6, 0.6, 0.9],
        [0.9, 0.9, 0.7],
    ] {
        let mut cl = closed_loop(
            &pioneer("PioneerKinematic"),
            &[],
            &gains,
            Extrapolation::First,
        );
        let r = cl.report("C2", &LINE).unwrap();
        let dominant = &r.modes[0];
        assert!(
            dominant.eigenvalue.im.abs() < 1e-9,
            "{gains:?}: the slowest mode is oscillatory"
        );
        let mut c = PioneerKinematicController::new(
            PioneerKinematic {},
            PioneerKinematicGains::from_array(gains),
            T,
            Extrapolation::First,
        )
        .unwrap();
        let z = &r.nominal_state;
        // Two samples on the steady motion (the history fills), then an error of 1e-4.
        let mut x = [z[0], z[1], z[2]];
        let sim = |k: usize| {
            if k == 2 {
                x[1] += 1e-4;
                x[2] += 1e-4;
            }
            let (r, rn) = (line(k), line(k + 1));
            let u = c.step(&x, &r, &rn).unwrap();
            x = unicycle(x, u);
            let rn = line(k + 1);
            (x[0] - rn[0]).hypot(x[1] - rn[1])
        };
        let decay = measured_decay(sim, r.spectral_radius);
        assert!(
            (decay - r.spectral_radius).abs() < 1e-3,
            "C2 {gains:?}: ρ = {} but the error decays by {decay}",
            r.spectral_radius
        );
    }
    // A two-level cascade: the rover with a lag on its speed.
    let tau = 0.3;
    for gains in [
        [0.8, 0.8, 0.8, 0.8],
        [0.6, 0.6, 0.9, 0.3],
        [0.9, 0.9, 0.5, 0.5],
    ] {
        let mut cl = closed_loop(&rover(), &[tau], &gains, Extrapolation::First);
        let r = cl.report("rover", &LINE).unwrap();
        assert!(r.modes[0].eigenvalue.im.abs() < 1e-9, "{gains:?}");
        let mut c = LagRoverController::new(
            LagRover { tau },
            LagRoverGains::from_array(gains),
            T,
            Extrapolation::First,
        )
        .unwrap();
        let z = &r.nominal_state;
        let mut x = [z[0], z[1], z[2], z[3]];
        let sim = |k: usize| {
            if k == 2 {
                x[0] += 1e-4;
                x[1] -= 1e-4;
                x[3] += 1e-4;
            }
            let (r, rn) = (line(k), line(k + 1));
            let u = c.step(&x, &r, &rn).unwrap();
            x = [
                x[0] + T * x[3] * x[2].cos(),
                x[1] + T * x[3] * x[2].sin(),
                x[2] + T * u[1],
                x[3] + T * (u[0] - x[3]) / tau,
            ];
            let rn = line(k + 1);
            (x[0] - rn[0]).hypot(x[1] - rn[1])
        };
        let decay = measured_decay(sim, r.spectral_radius);
        assert!(
            (decay - r.spectral_radius).abs() < 1e-3,
            "rover {gains:?}: ρ = {} but the error decays by {decay}",
            r.spectral_radius
        );
    }
}

#[test]
fn known_cases() {
    // C2 with a tracked gain 0 and a heading gain 0.3 is unstable; uniform 0.7 is stable.
    let c2 = pioneer("PioneerKinematic");
    let mut cl = closed_loop(&c2, &[], &[0.0, 0.0, 0.3], Extrapolation::First);
    let r = cl.report("C2", &LINE).unwrap();
    assert!(!r.stable(), "{r}");
    let mut cl = closed_loop(&c2, &[], &[0.7; 3], Extrapolation::First);
    let r = cl.report("C2", &LINE).unwrap();
    assert!(r.stable() && r.spectral_radius >= 0.7, "{r}");
    // The unstable case does not settle in simulation either: from 2.2 m off a line it reaches
    // the line and then swings about it (a bounded oscillation on this model: centimetres of
    // position error and a heading that swings by more than 0.5 rad, 300 samples on).
    let mut c = PioneerKinematicController::new(
        PioneerKinematic {},
        PioneerKinematicGains::from_array([0.0, 0.0, 0.3]),
        T,
        Extrapolation::First,
    )
    .unwrap();
    let mut x = [0.0, -2.2, 0.0];
    let (mut error, mut heading) = (0.0f64, 0.0f64);
    for n in 0..300 {
        let (r, rn) = ([0.3 * n as f64 * T, 0.0], [0.3 * (n + 1) as f64 * T, 0.0]);
        let Ok(u) = c.step(&x, &r, &rn) else { break };
        x = unicycle(x, u);
        assert!(x.iter().all(|v| v.is_finite()));
        if n >= 200 {
            error = error.max((x[0] - rn[0]).hypot(x[1] - rn[1]));
            heading = heading.max(x[2].abs());
        }
    }
    assert!(
        error > 0.01 && heading > 0.5,
        "the unstable design settled (error {error} m, heading {heading} rad over the last 100 samples)"
    );
    // A fully actuated plant with nothing sacrificed: ρ is its largest gain, exactly.
    let full = source(
        "pub struct FullyActuated; params { } states { a, b } inputs { u1, u2 }
         dynamics { der(a) = sin(b) + u1 + 0.5 * u2; der(b) = a * b + u2; }
         tracked { a, b } sacrificed { }",
        "FullyActuated",
    );
    for gains in [[0.3, 0.6], [0.9, 0.2], [0.0, 0.0]] {
        let mut cl = closed_loop(&full, &[], &gains, Extrapolation::Zero);
        let r = cl.report("FullyActuated", &LINE).unwrap();
        let largest = gains[0].max(gains[1]);
        assert!(
            (r.spectral_radius - largest).abs() < 1e-12,
            "{gains:?}: ρ = {}",
            r.spectral_radius
        );
    }
}

#[test]
fn levels_and_lags_are_reported() {
    let mut cl = closed_loop(&rover(), &[0.3], &[0.8; 4], Extrapolation::First);
    let r = cl.report("LagRover", &LINE).unwrap();
    assert_eq!(r.levels.len(), 2);
    assert_eq!((r.levels[0].lag, r.levels[1].lag), (0, 1));
    assert_eq!(r.levels[1].rows, ["theta", "v"]);
    let text = r.to_string();
    assert!(
        text.contains("spectral radius") && text.contains("1 sample behind"),
        "{text}"
    );
    // The slowest mode of this cascade lives in its sacrificed states and their memory.
    assert!(r.modes[0]
        .lives_in
        .iter()
        .all(|(l, _)| l.starts_with("theta") || l.starts_with('v')));
}

#[test]
fn on_a_circle_the_spectral_radius_is_the_simulated_decay_and_a_wide_circle_is_a_line() {
    let c2 = pioneer("PioneerKinematic");
    // On a circle the loop is periodic, not constant: the error decays by ρ per sample on
    // average over a lap (a short lap, 63 samples, so that the error stays well above
    // round-off over one).
    let radius = 0.3;
    for gains in [[0.7, 0.7, 0.7], [0.8, 0.8, 0.5]] {
        let circle = Nominal::Circle { radius, speed: 0.3 };
        let mut cl = closed_loop(&c2, &[], &gains, Extrapolation::First);
        let r = cl.report("C2", &circle).unwrap();
        let lap = r.samples;
        assert_eq!(lap, 63);
        let w = r.speed / radius;
        let at = |k: usize| {
            let t = k as f64 * T;
            [radius * (w * t).sin(), radius * (1.0 - (w * t).cos())]
        };
        let mut c = PioneerKinematicController::new(
            PioneerKinematic {},
            PioneerKinematicGains::from_array(gains),
            T,
            Extrapolation::First,
        )
        .unwrap();
        let z = &r.nominal_state;
        let mut x = [z[0], z[1], z[2]];
        let mut sim = |k: usize| {
            if k == 2 {
                x[0] += 1e-2;
                x[2] -= 1e-2;
            }
            let u = c.step(&x, &at(k), &at(k + 1)).unwrap();
            x = unicycle(x, u);
            let rn = at(k + 1);
            (x[0] - rn[0]).hypot(x[1] - rn[1])
        };
        let start = 52;
        let e: Vec<f64> = (0..=start + lap).map(&mut sim).collect();
        let decay = (e[start + lap] / e[start]).powf(1.0 / lap as f64);
        assert!(
            (decay - r.spectral_radius).abs() < 1e-3,
            "circle {gains:?}: ρ = {} but the error decays by {decay}",
            r.spectral_radius
        );
        // A wide circle is nearly a line (ρ differs by 5e-5 at a radius of 20 m).
        let wide = Nominal::Circle {
            radius: 20.0,
            speed: 0.3,
        };
        let line = cl.spectral_radius(&LINE).unwrap();
        let far = cl.spectral_radius(&wide).unwrap();
        assert!(
            (far - line).abs() < 1e-4,
            "{gains:?}: {far} vs the line's {line}"
        );
    }
}

#[test]
fn the_spectral_radii_of_independently_derived_loops() {
    // The same loops derived and linearised by hand (Euler model, T = 0.1 s, first-order
    // extrapolation, uniform gains, steady tracking): the kinematic unicycle and a unicycle
    // with a first-order lag on both velocities (three levels; the lag's time constant cancels
    // on the design's own model).
    let c2 = pioneer("PioneerKinematic");
    let lag = source(
        "pub struct Lag; params { tau } states { x, y, theta, v, w } inputs { vc, wc }
         dynamics { der(x) = v * cos(theta); der(y) = v * sin(theta); der(theta) = w;
                    der(v) = (vc - v) / tau; der(w) = (wc - w) / tau; }
         tracked { x, y } sacrificed { theta, v, w }",
        "Lag",
    );
    let by_hand = [
        (0.3, 1.033, 1.514),
        (0.5, 0.829, 1.279),
        (0.7, 0.813, 1.016),
        (0.9, 0.925, 0.928),
    ];
    for (k, unicycle, lagged) in by_hand {
        let rho = |m: &SourceModel, p: &[f64], n: usize| {
            closed_loop(m, p, &vec![k; n], Extrapolation::First)
                .spectral_radius(&LINE)
                .unwrap()
        };
        let (a, b) = (rho(&c2, &[], 3), rho(&lag, &[0.3], 5));
        assert!((a - unicycle).abs() < 6e-4, "unicycle at {k}: {a}");
        assert!((b - lagged).abs() < 6e-4, "lag unicycle at {k}: {b}");
    }
}

/// `labc check`'s errors are typed: the model's own (a file that cannot be read), an option
/// named with why it is refused, and the analysis's error with the design's warnings.
#[test]
fn check_errors_say_which_option_or_model_and_why() {
    use labc::check::{check, CheckError, CheckOptions};
    use labc::interpreted::ModelError;
    let options = |file: &str, gains: Option<&str>| CheckOptions {
        file: file.into(),
        model: Some("PioneerKinematic".into()),
        gains: gains.map(str::to_string),
        params: None,
        integral: None,
        period: 0.1,
        extrapolation: None,
        speed: 0.3,
        heading: 0.0,
        radius: None,
        flow: false,
        map: false,
        map_gains: None,
        grid: 50,
        range: None,
        out: None,
        cascades: false,
    };
    let missing = check(&options("no/such/file.rs", None)).unwrap_err();
    assert!(
        matches!(&missing, CheckError::Model(ModelError::Read { path, .. }) if path.ends_with("file.rs")),
        "{missing}"
    );
    let pioneer = "labc-models/src/pioneer.rs";
    let bad = check(&options(pioneer, Some("x=2"))).unwrap_err();
    let CheckError::Option { option, message } = &bad else {
        panic!("{bad}");
    };
    assert_eq!(*option, "--gains");
    assert_eq!(bad.to_string(), format!("--gains: {message}"));
    assert!(check(&options(pioneer, Some("0.5"))).is_ok());
}

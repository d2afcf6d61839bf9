//! Every emitted controller commands as the macro's controller of the same declaration.
//!
//! - labc-models, std, `no_std` and C99 in f64: on the paper's eight and sine, in closed loop on the
//!   design model (the macro's command drives the plant, the emitted controller is stepped on the
//!   same inputs), every command equal to 1e-12 (relative to the command's size, or its actuator
//!   limit where that is larger, at least 1: a ship's yaw moment is a small difference of large
//!   terms).
//! - labc-models in f32: driving the plant itself, the tracking cost (45) within 1 % of the f64
//!   controller's (0.2 % for the C99 float builds).
//! - The plants declared in the root tests and the examples (round trip: declare, emit, compile),
//!   std and `no_std` in f64: on random states and references, the same commands to 1e-9 and the
//!   same failures.

use labc::core::harness::{simulate, SimConfig};
use labc::core::metrics;
use labc::core::trajectory::Planar;
use labc::{ControlError, Controller, Reference, StepInput};
use labc_emitted_check::{nominal_params, Entry, Lcg, CONTROLLERS};

/// The plant's actuator limits (the paper's Pioneer; the model ship's, an assumption).
fn limits(model: &str) -> Vec<Option<f64>> {
    if model.starts_with("Vessel") {
        labc::models::VESSEL_LIMITS.map(Some).to_vec()
    } else {
        labc::models::COMMAND_LIMITS.map(Some).to_vec()
    }
}

/// The gains the lockstep runs use: one for every state, 2 1/s in continuous time and 0.7 in
/// discrete time, except the predictive vessel, whose uniform gains are all unstable on the
/// model's flow (the plant here), where ulp differences would grow into different runs: a set
/// stable on it (ρ 0.82 about a line at 1 m/s, `labc check --flow`), in `x, y, psi, u, r` order.
fn gain(e: &Entry) -> &'static [f64] {
    if e.model == "VesselPredictive" {
        &[0.55, 0.55, 0.14, 0.5, 0.06]
    } else if e.continuous {
        &[2.0]
    } else {
        &[0.7]
    }
}

/// The references a model's controllers run on: the paper's eight and sine, except the
/// predictive vessel, which runs on ship-sized paths (the vessel scenario's sine, 10 m across at
/// 1 m/s, and a line at 1 m/s): on the robot's 2 m eight its rotation with offset works next
/// to the edge of its domain (`|b| ≈ |v|`, where the magnitude's slope is unbounded) and an
/// ulp's difference grows.
fn references(e: &Entry) -> [(&'static str, Planar); 2] {
    if e.model == "VesselPredictive" {
        [
            (
                "ship's sine",
                Planar::Sine {
                    start: [0.0, 0.0],
                    speed: 1.0,
                    amplitude: 10.0,
                    omega: 0.05,
                },
            ),
            (
                "ship's line",
                Planar::Line {
                    start: [0.0, 0.0],
                    velocity: [0.8, 0.6],
                },
            ),
        ]
    } else {
        [
            ("eight", Planar::paper_eight()),
            ("sine", Planar::paper_sine()),
        ]
    }
}

/// Where a run starts: at rest at the origin, except the predictive vessel, which starts half a
/// metre off the reference at its speed and heading. From rest 1.4 m off it commands many times its limits and
/// the saturated loop is chaotic: differences of an ulp (the `no_std` build's `libm`) grow.
fn start(e: &Entry, reference: &Planar) -> Vec<f64> {
    let mut x0 = vec![0.0; e.dims.0];
    if e.model == "VesselPredictive" {
        use labc::core::trajectory::Trajectory;
        let (mut p, mut v, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        reference.sample(0.0, &mut p, &mut v, &mut a);
        x0[..4].copy_from_slice(&[p[0], p[1] - 0.5, v[1].atan2(v[0]), v[0].hypot(v[1])]);
    }
    x0
}

/// The integral gain of the controllers with integral action (window 0.5, full back-calculation).
const KI: f64 = 0.2;

/// Steps the macro's controller and the emitted one on the same inputs; the macro's command is
/// the output. Each is told the command the actuators applied of its own command (its clip to
/// the plant's limits): back-calculation doubles a difference in the integral at each saturated
/// step when a controller is told another's.
struct Lockstep {
    by_macro: Box<dyn Controller>,
    emitted: Box<dyn Controller>,
    limits: Vec<Option<f64>>,
    last: Vec<f64>,
    worst: f64,
    steps: usize,
    mismatch: Option<String>,
}

impl Controller for Lockstep {
    fn state_names(&self) -> &'static [&'static str] {
        self.by_macro.state_names()
    }
    fn input_names(&self) -> &'static [&'static str] {
        self.by_macro.input_names()
    }
    fn tracked_names(&self) -> &'static [&'static str] {
        self.by_macro.tracked_names()
    }
    fn period(&self) -> f64 {
        self.by_macro.period()
    }
    fn reset(&mut self) {
        self.by_macro.reset();
        self.emitted.reset();
    }
    fn applied(&mut self, applied: &[f64]) {
        self.by_macro.applied(applied);
        let own: Vec<f64> = self
            .last
            .iter()
            .zip(&self.limits)
            .map(|(u, l)| l.map_or(*u, |l| u.clamp(-l, l)))
            .collect();
        self.emitted.applied(&own);
    }
    fn step(&mut self, input: &StepInput<'_>, command: &mut [f64]) -> Result<(), ControlError> {
        let mut other = vec![0.0; command.len()];
        let a = self.by_macro.step(input, command);
        let b = self.emitted.step(input, &mut other);
        self.last.clone_from(&other);
        if a.is_ok() != b.is_ok() && self.mismatch.is_none() {
            self.mismatch = Some(format!("t = {}: {a:?} vs {b:?}", input.time));
        }
        if a.is_ok() && b.is_ok() {
            self.steps += 1;
            for ((x, y), l) in command.iter().zip(&other).zip(&self.limits) {
                let scale = x.abs().max(1.0).max(l.unwrap_or(0.0));
                self.worst = self.worst.max((x - y).abs() / scale);
            }
        }
        a
    }
}

fn config(duration: f64, model: &str) -> SimConfig {
    SimConfig {
        duration,
        substeps: 10,
        limits: limits(model),
        disturbances: Vec::new(),
    }
}

#[test]
fn labc_models_controllers_command_as_the_macros_on_the_eight_and_the_sine() {
    let mut checked = 0;
    for e in CONTROLLERS.iter().filter(|e| e.from_models && !e.single) {
        let p = nominal_params(e.model);
        let plant = (e.plant)(&p);
        for (name, reference) in references(e) {
            let x0 = start(e, &reference);
            let mut c = Lockstep {
                by_macro: (e.by_macro)(&p, gain(e), 0.1, KI),
                emitted: (e.emitted)(&p, gain(e), 0.1, KI),
                limits: limits(e.model),
                last: vec![0.0; e.dims.2],
                worst: 0.0,
                steps: 0,
                mismatch: None,
            };
            simulate(
                plant.as_ref(),
                &x0,
                &mut c,
                &reference,
                &config(40.0, e.model),
            )
            .unwrap();
            let what = format!("{} {} on the {name}", e.model, e.variant);
            assert_eq!(c.mismatch, None, "{what}");
            assert!(c.steps >= 390, "{what}: {} steps", c.steps);
            eprintln!("{what}: largest relative difference {:e}", c.worst);
            assert!(c.worst <= 1e-12, "{what}: commands differ by {:e}", c.worst);
            checked += 1;
        }
    }
    // Ten controllers; std, no_std and C; two trajectories.
    assert!(checked >= 60, "{checked}");
}

#[test]
fn labc_models_controllers_in_f32_track_within_one_percent_of_f64() {
    let mut checked = 0;
    for e in CONTROLLERS.iter().filter(|e| e.from_models && e.single) {
        let p = nominal_params(e.model);
        let plant = (e.plant)(&p);
        for (name, reference) in references(e) {
            let x0 = start(e, &reference);
            let cost = |mut c: Box<dyn Controller>| {
                let trace = simulate(
                    plant.as_ref(),
                    &x0,
                    c.as_mut(),
                    &reference,
                    &config(40.0, e.model),
                )
                .unwrap();
                metrics::compute(&trace, 0.1, 10.0).cost
            };
            let double = cost((e.by_macro)(&p, gain(e), 0.1, KI));
            let single = cost((e.emitted)(&p, gain(e), 0.1, KI));
            let what = format!("{} {} on the {name}", e.model, e.variant);
            eprintln!(
                "{what}: cost {single:.6} against {double:.6} in f64 ({:+.4} %)",
                100.0 * (single - double) / double
            );
            assert!(double.is_finite() && double > 0.0, "{what}: {double}");
            // The C float builds are held to 0.2 % (the Rust ones are the same commands bit for
            // bit, `c.rs`; the `no_std` builds' `libm` differs by ulps).
            let tolerance = if e.variant.starts_with("C ") {
                0.002
            } else {
                0.01
            };
            assert!(
                (single - double).abs() <= tolerance * double,
                "{what}: cost {single} against {double} in f64"
            );
            checked += 1;
        }
    }
    assert!(checked >= 60, "{checked}");
}

#[test]
fn plants_of_the_tests_and_examples_round_trip() {
    let mut rng = Lcg(17);
    let mut models = 0;
    for e in CONTROLLERS.iter().filter(|e| !e.from_models && !e.single) {
        let (nx, nt, nu) = e.dims;
        let n_params = 12;
        let p: Vec<f64> = (0..n_params).map(|_| 0.5 + rng.unit().abs()).collect();
        let mut a = (e.by_macro)(&p, &[0.5], 0.1, 0.0);
        let mut b = (e.emitted)(&p, &[0.5], 0.1, 0.0);
        let mut ok = 0;
        for n in 0..300 {
            let state: Vec<f64> = (0..nx).map(|_| 2.0 * rng.unit()).collect();
            let now: Vec<f64> = (0..nt).map(|_| 2.0 * rng.unit()).collect();
            let next: Vec<f64> = now.iter().map(|r| r + 0.1 * rng.unit()).collect();
            let zeros = vec![0.0; nt];
            let input = StepInput {
                time: n as f64 * 0.1,
                state: &state,
                measured_inputs: &[],
                reference: Reference {
                    now: &now,
                    next: &next,
                    rate: &next,
                    accel: &zeros,
                    preview: &[],
                },
            };
            let (mut ua, mut ub) = (vec![0.0; nu], vec![0.0; nu]);
            let (ra, rb) = (a.step(&input, &mut ua), b.step(&input, &mut ub));
            let what = format!("{} ({}) step {n}", e.model, e.source);
            assert_eq!(ra.is_ok(), rb.is_ok(), "{what}: {ra:?} vs {rb:?}");
            if ra.is_ok() {
                for (x, y) in ua.iter().zip(&ub) {
                    assert!(
                        (x - y).abs() <= 1e-9 * x.abs().max(1.0),
                        "{what}: {ua:?} vs {ub:?}"
                    );
                }
                ok += 1;
            }
        }
        assert!(ok >= 100, "{}: only {ok} of 300 steps succeeded", e.model);
        models += 1;
    }
    assert!(models >= 10, "{models}");
}

//! The predictive (lead-shifted) cascade, `cascade = predictive`: on the perfect Euler model the
//! tracked error shrinks by exactly the tracked gain per sample once the start-up is over
//! (`e_{n+λ+1} = k e_{n+λ}`), for plants of every lead (the lag rover λ₁ = 2, the hovercraft 3,
//! the dynamic Pioneer 2, random cascades); the per-step design of the lag rover, at the same
//! gains, diverges at 0.7. A design of lead 0 is the per-step design. The harness's preview and the
//! controller's own quadratic extrapolation give the same commands on a quadratic reference.

use labc::core::harness::{simulate, SimConfig};
use labc::core::trajectory::Trajectory;
use labc::prelude::*;
use labc_models::{
    DynamicPreset, PioneerDynamicPredictiveController, PioneerDynamicPredictiveGains,
};

labc::labc_model! {
    /// A unicycle whose velocities follow their commands with a first-order lag (λ₁ = 2).
    pub struct LagRover;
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
    cascade = predictive;
}

labc::labc_model! {
    /// The same rover, the paper's per-step design.
    pub struct LagRoverPerStep;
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
    /// A drag-free hovercraft thrusting along its heading (λ₁ = 3): the thrust shares its block
    /// with the heading, which the command reaches two samples later.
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
    cascade = predictive;
}

labc::labc_model! {
    /// The unicycle's point ahead of the axle: the tracked rows are square in the inputs (λ₁ = 0).
    pub struct PointAheadPredictive;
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
    cascade = predictive;
}

labc::labc_model! {
    /// The same, per step.
    pub struct PointAheadPerStep;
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
    /// A ship with unactuated sway (internal): the sway two samples ahead depends on this step's
    /// decisions, a circular prediction, solved by passes with a Newton step.
    pub struct Ship;
    params { m11, m22, m33, d11, d22, d33 }
    states { x, y, psi, u, v, r }
    inputs { tau_u, tau_r }
    dynamics {
        der(x) = u * cos(psi) - v * sin(psi);
        der(y) = u * sin(psi) + v * cos(psi);
        der(psi) = r;
        der(u) = (m22 * v * r - d11 * u + tau_u) / m11;
        der(v) = (-m11 * u * r - d22 * v) / m22;
        der(r) = ((m11 - m22) * u * v - d33 * r + tau_r) / m33;
    }
    tracked { x, y }
    sacrificed { psi, u, r }
    internal { v }
    cascade = predictive;
}

const T: f64 = 0.1;

/// The ship's parameters (those of `labc_models::Vessel::NOMINAL`): its sway decays by
/// `1 − T d22 / (m22 − m11) = 0.8` per sample along a line, the floor of any design's ρ.
const SHIP: Ship = Ship {
    m11: 200.0,
    m22: 250.0,
    m33: 80.0,
    d11: 70.0,
    d22: 100.0,
    d33: 50.0,
};

type Reference1 = dyn Fn(f64) -> Vec<f64>;

/// The tracked errors `r_n − z_n` of up to `steps` samples of `c` on its perfect Euler model from
/// `x0` (fewer when the step fails or the state leaves ±1e6), and the commands; the references
/// come from `reference`, with the preview the controller asks for.
fn run<C: Controller + ?Sized, M: Model>(
    c: &mut C,
    model: &M,
    x0: &[f64],
    tracked: &[usize],
    reference: &Reference1,
    steps: usize,
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let nu = model.input_names().len();
    let p = c.preview();
    let mut x = x0.to_vec();
    let (mut errors, mut commands) = (Vec::new(), Vec::new());
    for n in 0..steps {
        let t = n as f64 * T;
        let (r, rn) = (reference(t), reference(t + T));
        let zeros = vec![0.0; r.len()];
        let preview: Vec<f64> = (0..=p).flat_map(|k| reference(t + k as f64 * T)).collect();
        errors.push(tracked.iter().zip(&r).map(|(&i, r)| r - x[i]).collect());
        let input = StepInput {
            time: t,
            state: &x,
            measured_inputs: &[],
            reference: Reference {
                now: &r,
                next: &rn,
                rate: &zeros,
                accel: &zeros,
                preview: &preview,
            },
        };
        let mut u = vec![0.0; nu];
        if c.step(&input, &mut u).is_err() {
            break;
        }
        let mut dx = vec![0.0; x.len()];
        model.derivative(&x, &u, &mut dx);
        x = x.iter().zip(&dx).map(|(a, d)| a + T * d).collect();
        commands.push(u);
        if x.iter().any(|v| !v.is_finite() || v.abs() > 1e6) {
            break;
        }
    }
    (errors, commands)
}

fn line(t: f64) -> Vec<f64> {
    vec![1.0 + 0.4 * t, -0.5 + 0.3 * t]
}

fn circle(t: f64) -> Vec<f64> {
    let w = 0.2;
    vec![2.0 * (w * t).cos(), 2.0 * (w * t).sin()]
}

/// The largest `|e_{n+1} − k e_n|` over samples `from..to` (the errors start at about 1 m).
fn contraction_defect(e: &[Vec<f64>], k: f64, from: usize, to: usize) -> f64 {
    assert!(e.len() > to, "the run stopped at sample {}", e.len());
    (from..to)
        .flat_map(|n| (0..e[n].len()).map(move |i| (e[n + 1][i] - k * e[n][i]).abs()))
        .fold(0.0, f64::max)
}

fn references() -> [(&'static str, &'static Reference1); 2] {
    [("line", &line), ("circle", &circle)]
}

#[test]
fn lag_rover_contracts_at_exactly_its_gain_where_the_per_step_design_diverges() {
    assert_eq!(LagRoverController::PREVIEW, 3);
    let model = LagRover { tau: 0.3 };
    for k in [0.3, 0.5, 0.7, 0.9] {
        for (name, r) in references() {
            let gains = LagRoverGains::uniform(k);
            let mut c = LagRoverController::new(model, gains, T, Extrapolation::First).unwrap();
            // At rest with a heading: the inner states start where their held decisions are.
            let (e, _) = run(&mut c, &model, &[0.0, 0.0, 0.3, 0.2, 0.0], &[0, 1], r, 300);
            // Start-up: the first λ₁ + 1 samples act on held decisions.
            let defect = contraction_defect(&e, k, 3, 120);
            assert!(defect < 1e-12, "{name}, k = {k}: defect {defect:e}");
            let last = e[299].iter().fold(0.0_f64, |a, v| a.max(v.abs()));
            assert!(
                last < 1e-9 || k == 0.9 && last < 1e-6,
                "{name}, k = {k}: {last:e}"
            );
            // From any inner state the inner errors die at their gains, and then the tracked
            // error contracts at exactly k again.
            let mut c = LagRoverController::new(model, gains, T, Extrapolation::First).unwrap();
            // By the sample where k^n is 1e-13 the inner errors are round-off.
            let from = (-13.0 * 10f64.ln() / k.ln()) as usize;
            let (e, _) = run(
                &mut c,
                &model,
                &[0.3, -0.2, 1.0, 0.5, -0.4],
                &[0, 1],
                r,
                from + 30,
            );
            let defect = contraction_defect(&e, k, from, from + 20);
            assert!(defect < 1e-12, "{name}, k = {k}, general start: {defect:e}");
            let early = contraction_defect(&e, k, 3, 10);
            assert!(
                early > 1e-6,
                "{name}, k = {k}: the inner errors should show at first"
            );
        }
    }
    // The per-step design (ρ = 1.514, 1.279, 1.016 at 0.3, 0.5, 0.7 on this model): from 1 cm off
    // the line a small error grows; at 0.9 (ρ = 0.928) it converges.
    let per_step = LagRoverPerStep { tau: 0.3 };
    let size = |v: &[f64]| v.iter().fold(0.0_f64, |a, x| a.max(x.abs()));
    for k in [0.3, 0.5, 0.7, 0.9] {
        let gains = LagRoverPerStepGains::uniform(k);
        let mut c =
            LagRoverPerStepController::new(per_step, gains, T, Extrapolation::First).unwrap();
        let x0 = [1.01, -0.5, 0.6435, 0.5, 0.0];
        let (e, _) = run(&mut c, &per_step, &x0, &[0, 1], &line, 1500);
        let late = e.iter().skip(800).map(|v| size(v)).fold(0.0, f64::max);
        if k < 0.8 {
            assert!(
                e.len() < 1500 || late > 10.0 * size(&e[50]),
                "k = {k}: the per-step design should diverge: {late:e} after {:e}",
                size(&e[50])
            );
        } else {
            assert!(e.len() == 1500 && late < 1e-10, "k = {k}: {late:e}");
        }
    }
}

#[test]
fn hovercraft_contracts_at_exactly_its_gain() {
    assert_eq!(HovercraftController::PREVIEW, 4);
    let model = Hovercraft { m: 2.0, j: 0.5 };
    for k in [0.3, 0.5, 0.7, 0.9] {
        for (name, r) in references() {
            let mut c = HovercraftController::new(
                model,
                HovercraftGains::uniform(k),
                T,
                Extrapolation::First,
            )
            .unwrap();
            // Moving along its heading, not turning.
            let x0 = [0.0, 0.0, 0.2, 0.1, 0.1f64.atan2(0.2), 0.0];
            let (e, _) = run(&mut c, &model, &x0, &[0, 1], r, 300);
            let defect = contraction_defect(&e, k, 6, 100);
            assert!(defect < 1e-11, "{name}, k = {k}: defect {defect:e}");
            let last = e[299].iter().fold(0.0_f64, |a, v| a.max(v.abs()));
            assert!(last < 1e-6, "{name}, k = {k}: {last:e}");
        }
    }
}

#[test]
fn dynamic_pioneer_contracts_at_exactly_its_gain() {
    assert_eq!(PioneerDynamicPredictiveController::PREVIEW, 3);
    let model = DynamicPreset::P3dx.predictive_model();
    for k in [0.3, 0.5, 0.7, 0.9] {
        for (name, r) in references() {
            let mut c = PioneerDynamicPredictiveController::new(
                model,
                PioneerDynamicPredictiveGains::uniform(k),
                T,
                Extrapolation::First,
            )
            .unwrap();
            let (e, _) = run(&mut c, &model, &[0.0, 0.0, 0.3, 0.2, 0.0], &[0, 1], r, 300);
            let defect = contraction_defect(&e, k, 3, 100);
            assert!(defect < 1e-12, "{name}, k = {k}: defect {defect:e}");
        }
    }
}

#[test]
fn a_design_of_lead_zero_is_the_per_step_design() {
    assert_eq!(PointAheadPredictiveController::PREVIEW, 1);
    let (pa, ps) = (
        PointAheadPredictive { a: 0.2 },
        PointAheadPerStep { a: 0.2 },
    );
    for (_, r) in references() {
        let mut a = PointAheadPredictiveController::new(
            pa,
            PointAheadPredictiveGains::uniform(0.6),
            T,
            Extrapolation::First,
        )
        .unwrap();
        let mut b = PointAheadPerStepController::new(
            ps,
            PointAheadPerStepGains::uniform(0.6),
            T,
            Extrapolation::First,
        )
        .unwrap();
        let (_, ua) = run(&mut a, &pa, &[0.3, -0.2, 1.0], &[0, 1], r, 200);
        let (_, ub) = run(&mut b, &ps, &[0.3, -0.2, 1.0], &[0, 1], r, 200);
        assert_eq!(ua.len(), 200);
        assert_eq!(ua, ub);
    }
}

/// `z(t) = c0 + c1 t + c2 t²` per component.
struct Quadratic([[f64; 3]; 2]);

impl Trajectory for Quadratic {
    fn dim(&self) -> usize {
        2
    }
    fn sample(&self, t: f64, pos: &mut [f64], vel: &mut [f64], acc: &mut [f64]) {
        for (i, [c0, c1, c2]) in self.0.iter().enumerate() {
            pos[i] = c0 + c1 * t + c2 * t * t;
            vel[i] = c1 + 2.0 * c2 * t;
            acc[i] = 2.0 * c2;
        }
    }
}

#[test]
fn the_preview_equals_the_quadratic_extrapolation_on_a_quadratic_reference() {
    let q = Quadratic([[0.5, 0.3, 0.01], [-0.2, 0.1, -0.004]]);
    let model = LagRover { tau: 0.3 };
    let make = || {
        LagRoverController::new(model, LagRoverGains::uniform(0.6), T, Extrapolation::First)
            .unwrap()
    };
    // The harness hands the controller z_ref,n … z_ref,n+3.
    let x0 = [0.0, 0.0, 0.3, 0.2, 0.0];
    let config = SimConfig {
        duration: 20.0,
        substeps: 4,
        limits: vec![None, None],
        disturbances: Vec::new(),
    };
    let mut c = make();
    let trace = simulate(&model, &x0, &mut c, &q, &config).unwrap();
    // The same states, the controller given z_ref,n, z_ref,n+1 and the rate and acceleration.
    let mut c = make();
    let (mut worst, mut scale) = (0.0_f64, 0.0_f64);
    for (n, x) in trace.states.iter().enumerate().take(trace.commands.len()) {
        let t = n as f64 * T;
        let (mut r, mut rn, mut v, mut a, mut s1, mut s2) =
            ([0.0; 2], [0.0; 2], [0.0; 2], [0.0; 2], [0.0; 2], [0.0; 2]);
        q.sample(t, &mut r, &mut v, &mut a);
        q.sample(t + T, &mut rn, &mut s1, &mut s2);
        let input = StepInput {
            time: t,
            state: x,
            measured_inputs: &[],
            reference: Reference {
                now: &r,
                next: &rn,
                rate: &v,
                accel: &a,
                preview: &[],
            },
        };
        let mut u = [0.0; 2];
        Controller::step(&mut c, &input, &mut u).unwrap();
        for (a, b) in u.iter().zip(&trace.commands[n]) {
            worst = worst.max((a - b).abs());
            scale = scale.max(b.abs());
        }
    }
    assert!(trace.commands.len() == 200);
    assert!(
        worst <= 1e-12 * scale.max(1.0),
        "worst difference {worst:e} of {scale}"
    );
}

/// The interpreter of the controller program, over this file's declarations, is the compiled
/// predictive controller to the bit (the hovercraft's input law at n+1, the memory, the preview).
#[test]
fn the_interpreter_is_the_compiled_predictive_controller() {
    use labc::codegen::interpret::Interpreter;
    let source = include_str!("predictive.rs");
    let derived = |name: &str| {
        labc::codegen::find_models(source)
            .unwrap()
            .into_iter()
            .map(|b| labc::codegen::derive(b).unwrap())
            .find(|d| d.model.name == name)
            .unwrap()
    };
    let check = |name: &str,
                 compiled: &mut dyn Controller,
                 model: &dyn Model,
                 params: &[f64],
                 x0: &[f64]| {
        let d = derived(name);
        let p = &d.controller.as_ref().unwrap().program;
        let gains = vec![0.6; p.gain_states.len()];
        let mut interp = Interpreter::new(&d.model, p, params, &gains, T, None).unwrap();
        let nt = 2;
        let mut x = x0.to_vec();
        for n in 0..150 {
            let t = n as f64 * T;
            let preview: Vec<f64> = (0..=compiled.preview())
                .flat_map(|k| circle(t + k as f64 * T))
                .collect();
            let (r, rn) = (circle(t), circle(t + T));
            let zeros = [0.0; 2];
            let input = StepInput {
                time: t,
                state: &x,
                measured_inputs: &[],
                reference: Reference {
                    now: &r,
                    next: &rn,
                    rate: &zeros,
                    accel: &zeros,
                    preview: &preview,
                },
            };
            let mut a = vec![0.0; 2];
            compiled.step(&input, &mut a).unwrap();
            let mut b = vec![0.0; 2];
            interp
                .step_ahead_into(&x, &r, &rn, &[], &preview[2 * nt..], &[], &mut b)
                .unwrap();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b), "{name} step {n}");
            let mut dx = vec![0.0; x.len()];
            model.derivative(&x, &a, &mut dx);
            x = x.iter().zip(&dx).map(|(a, d)| a + T * d).collect();
        }
    };
    let rover = LagRover { tau: 0.3 };
    let mut c =
        LagRoverController::new(rover, LagRoverGains::uniform(0.6), T, Extrapolation::First)
            .unwrap();
    check(
        "LagRover",
        &mut c,
        &rover,
        &[0.3],
        &[0.3, -0.2, 1.0, 0.5, -0.4],
    );
    let hover = Hovercraft { m: 2.0, j: 0.5 };
    let mut c = HovercraftController::new(
        hover,
        HovercraftGains::uniform(0.6),
        T,
        Extrapolation::First,
    )
    .unwrap();
    check(
        "Hovercraft",
        &mut c,
        &hover,
        &[2.0, 0.5],
        &[0.3, -0.2, 0.1, 0.0, 0.4, 0.2],
    );
}

/// The ship's circular prediction by passes with a Newton step between them: three (the
/// default), the first from the previous command. Linearised about a line its loop's ρ is the
/// fixed point's already (the same with 2, 3 and 30 passes, where plain fixed-point passes need
/// ten): the floor of its sway dynamics, 0.8, at gains 0.5 and 0.7 (k at 0.9), where the per-step
/// design of the same ship is unstable; on its perfect Euler model it tracks a line; from the same
/// memory its command is the converged fixed point's (30 passes) to 1e-11 once it tracks (to 1e-3
/// in the start-up transient from 0.5 m off); the interpreter is the compiled step to the bit.
#[test]
fn the_ships_circular_prediction_takes_newton_steps() {
    use labc::stability::{ClosedLoop, Nominal, Settings};
    let source = include_str!("predictive.rs");
    let d = labc::codegen::derive_source(source, Some("Ship")).unwrap();
    let program = &d.controller.as_ref().unwrap().program;
    assert_eq!(program.passes, labc::codegen::lower::NEWTON_PASSES);
    assert!(program.newton);
    let with_passes = |n: usize| {
        let text = source.replacen(
            "    cascade = predictive;\n}\n\nconst T",
            &format!("    cascade = predictive;\n    passes = {n};\n}}\n\nconst T"),
            1,
        );
        assert_ne!(text, source);
        labc::codegen::derive_source(&text, Some("Ship")).unwrap()
    };
    let (two, thirty) = (with_passes(2), with_passes(30));
    let per_step = labc::codegen::with_other_cascade(&d).unwrap();
    let params = SHIP.param_values().to_vec();
    for (k, floor) in [(0.5, 0.8), (0.7, 0.8), (0.9, 0.9)] {
        let settings = Settings {
            params: params.clone(),
            gains: vec![k; 5],
            period: T,
            extrapolation: Some(Extrapolation::First),
            integral: None,
            on_flow: false,
        };
        let rho = |d| {
            let mut cl = ClosedLoop::new(d, &settings).unwrap();
            cl.report("Ship", &Nominal::default())
                .unwrap()
                .spectral_radius
        };
        let (a, b) = (rho(&d), rho(&per_step));
        // A repeated eigenvalue at k = 0.9 is split by about 1e-5 in the computation.
        assert!((a - floor).abs() < 1e-4, "k = {k}: predictive ρ = {a}");
        let (a2, a30) = (rho(&two), rho(&thirty));
        assert!(
            (a - a30).abs() < 1e-4 && (a2 - a30).abs() < 1e-4,
            "{a2} {a} {a30}"
        );
        assert!(b > 1.0, "k = {k}: per-step ρ = {b}");
    }
    // Tracking a line on its perfect Euler model, from 0.5 m off it.
    let mut c =
        ShipController::new(SHIP, ShipGains::uniform(0.7), T, Extrapolation::First).unwrap();
    let ship_line = |t: f64| vec![0.5 + 0.8 * t, 0.3 * t];
    let (e, commands) = run(
        &mut c,
        &SHIP,
        &[0.0, 0.0, 0.3, 0.8, 0.0, 0.0],
        &[0, 1],
        &ship_line,
        600,
    );
    assert_eq!(commands.len(), 600);
    let last = e[599].iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    assert!(last < 1e-9, "{last:e}");
    // The interpreter runs the same passes, to the bit; thirty passes (the converged fixed point)
    // give the same command.
    let mut interp =
        labc::codegen::interpret::Interpreter::new(&d.model, program, &params, &[0.7; 5], T, None)
            .unwrap();
    let p30 = &thirty.controller.as_ref().unwrap().program;
    let mut converged =
        labc::codegen::interpret::Interpreter::new(&thirty.model, p30, &params, &[0.7; 5], T, None)
            .unwrap();
    let mut c =
        ShipController::new(SHIP, ShipGains::uniform(0.7), T, Extrapolation::First).unwrap();
    let mut x = vec![0.0, 0.0, 0.3, 0.8, 0.0, 0.0];
    for n in 0..100 {
        let t = n as f64 * T;
        let (r, rn) = (ship_line(t), ship_line(t + T));
        let ahead = [ship_line(t + 2.0 * T), ship_line(t + 3.0 * T)];
        let a = c
            .step(
                &x.clone().try_into().unwrap(),
                &[r[0], r[1]],
                &[rn[0], rn[1]],
                &[[ahead[0][0], ahead[0][1]], [ahead[1][0], ahead[1][1]]],
            )
            .unwrap();
        let mut b = vec![0.0; 2];
        let memory = interp.memory();
        interp
            .step_ahead_into(&x, &r, &rn, &[], &ahead.concat(), &[], &mut b)
            .unwrap();
        assert_eq!(
            a.map(f64::to_bits).to_vec(),
            b.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            "step {n}"
        );
        let mut f = vec![0.0; 2];
        converged.set_memory(&memory);
        converged
            .step_ahead_into(&x, &r, &rn, &[], &ahead.concat(), &[], &mut f)
            .unwrap();
        // From the same memory (the first step's holds aside): close during the start-up, where
        // three passes stop short of a far fixed point, the same once it tracks.
        let bound = if n < 50 { 1e-3 } else { 1e-11 };
        for (a, f) in a.iter().zip(&f).filter(|_| n > 0) {
            let d = (a - f).abs() / a.abs().max(1.0);
            assert!(d <= bound, "step {n}: {a} against {f} from thirty passes");
        }
        let mut dx = vec![0.0; 6];
        Model::derivative(&SHIP, &x, &a, &mut dx);
        x = x.iter().zip(&dx).map(|(a, d)| a + T * d).collect();
    }
}

/// Linearised about steady tracking (`labc check`'s closed loop), the predictive design's spectral
/// radius is its gain (a repeated eigenvalue, so to the 1e-3 that splitting leaves), where the
/// per-step design of the lag rover has 1.514, 1.279, 1.016 and 0.928. The drag-free hovercraft is
/// linearised on a circle: on a line it coasts with no thrust, which leaves its heading free
/// (a mode at 1 for either design).
#[test]
fn the_predictive_closed_loop_has_the_spectral_radius_of_its_gain() {
    use labc::stability::{ClosedLoop, Nominal, Settings};
    let source = include_str!("predictive.rs");
    let line = Nominal::default();
    let circle = Nominal::Circle {
        radius: 3.0,
        speed: 0.3,
    };
    let rho = |name: &str, params: Vec<f64>, k: f64, nominal: &Nominal| {
        let d = labc::codegen::derive_source(source, Some(name)).unwrap();
        let n = d.controller.as_ref().unwrap().program.gain_states.len();
        let settings = Settings {
            params,
            gains: vec![k; n],
            period: T,
            extrapolation: Some(Extrapolation::First),
            integral: None,
            on_flow: false,
        };
        let mut cl = ClosedLoop::new(&d, &settings).unwrap();
        cl.report(name, nominal).unwrap().spectral_radius
    };
    for (k, per_step) in [(0.3, 1.514), (0.5, 1.279), (0.7, 1.016), (0.9, 0.928)] {
        let r = rho("LagRover", vec![0.3], k, &line);
        assert!((r - k).abs() < 1e-3, "lag rover, k = {k}: ρ = {r}");
        let r = rho("Hovercraft", vec![2.0, 0.5], k, &circle);
        assert!((r - k).abs() < 2e-3, "hovercraft, k = {k}: ρ = {r}");
        let r = rho("LagRoverPerStep", vec![0.3], k, &line);
        assert!((r - per_step).abs() < 1e-3, "per-step, k = {k}: ρ = {r}");
    }
}

/// On the realistic robot (the paper's eight: the dynamic-model plant with the velocity limits,
/// from 1.41 m off the path), the predictive design of the dynamic Pioneer beside the per-step
/// one and C4 at the gains the unconstrained search (`labc tune --objective paper`) gives them:
/// it settles onto the eight as closely, saturating its commands far less often. Prints the cost,
/// peak commands and saturated fraction of each.
#[test]
fn on_the_realistic_robot_the_predictive_design_saturates_less() {
    use labc::scenario::Scenario;
    let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/eight.toml"));
    let mut text = std::fs::read_to_string(path).unwrap();
    text.push_str(
        "\n[[controller]]\nname = \"predictive\"\nkind = \"labc-dynamic-predictive\"\ngains = { x = 0.7, y = 0.7, theta = 0.0, v = 0.0, w = 0.0 }\n\
         \n[[controller]]\nname = \"per-step\"\nkind = \"labc-dynamic\"\nextrapolation = \"first\"\ngains = { x = 0.5336, y = 0.5336, theta = 0.0, v = 0.0, w = 0.0 }\n\
         \n[[controller]]\nname = \"C4-unconstrained\"\nkind = \"labc-c4\"\ngains = { x = 4.661, y = 4.661, theta = 10.45, v = 10.45, w = 10.45 }\n",
    );
    let mut s = Scenario::parse(&text, path).unwrap();
    s.retain("predictive");
    let mut s2 = Scenario::parse(&text, path).unwrap();
    s2.retain("per-step");
    let mut s3 = Scenario::parse(&text, path).unwrap();
    s3.retain("C4-unconstrained");
    let run = |s: &mut Scenario| s.run().unwrap().remove(0);
    let (p, d, c4) = (run(&mut s), run(&mut s2), run(&mut s3));
    for r in [&p, &d, &c4] {
        let peak = |j: usize| {
            r.trace
                .commands
                .iter()
                .map(|u| u[j].abs())
                .fold(0.0, f64::max)
        };
        println!(
            "{}: cost {:.4} (after settling {:.5}), peak commands {:.2}, {:.2}, saturated {:.1} %",
            r.name,
            r.metrics.cost,
            r.metrics.cost_after_settle,
            peak(0),
            peak(1),
            100.0 * r.metrics.saturated_fraction
        );
    }
    assert!(p.metrics.cost_after_settle < 1e-3, "{:?}", p.metrics);
    assert!(p.metrics.saturated_fraction * 4.0 < d.metrics.saturated_fraction);
    assert!(p.metrics.saturated_fraction * 4.0 < c4.metrics.saturated_fraction);
}

/// Started at rest on the eight itself (the realistic robot, its limits), the predictive design
/// stays within 0.1 m of the reference, while the per-step design with the gains of the
/// unconstrained search (ρ = 1.53 on its model) falls into a metre-wide cycle it never leaves, and
/// C4 with its unconstrained gains swings 1.4 m out before it settles.
#[test]
fn started_on_the_eight_the_predictive_design_stays_on_it() {
    use labc::scenario::Scenario;
    let text = r#"
name = "on-the-eight"
period = 0.1
duration = 30.0
substeps = 10
settle_time = 10.0

[plant]
model = "pioneer-dynamic"
preset = "p3dx-laser"
initial = { x = 1.0, y = -1.0, theta = 0.0, v = 0.0, w = 0.0 }
limits = { vc = 0.75, wc = 1.745 }

[reference]
kind = "eight"
center = [1.0, -1.0]
amplitude = [2.0, 1.0]
omega = 0.1

[[controller]]
name = "predictive"
kind = "labc-dynamic-predictive"
gains = { x = 0.7, y = 0.7, theta = 0.0, v = 0.0, w = 0.0 }

[[controller]]
name = "per-step"
kind = "labc-dynamic"
extrapolation = "first"
gains = { x = 0.5336, y = 0.5336, theta = 0.0, v = 0.0, w = 0.0 }

[[controller]]
name = "C4"
kind = "labc-c4"
gains = { x = 4.661, y = 4.661, theta = 10.45, v = 10.45, w = 10.45 }
"#;
    let path = std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/on-the-eight.toml"
    ));
    let mut s = Scenario::parse(text, path).unwrap();
    let runs = s.run().unwrap();
    for r in &runs {
        println!(
            "{}: cost {:.4}, after settling {:.4}, max error {:.4} m",
            r.name, r.metrics.cost, r.metrics.cost_after_settle, r.metrics.max_error
        );
    }
    let (p, d, c4) = (&runs[0].metrics, &runs[1].metrics, &runs[2].metrics);
    assert!(p.max_error < 0.1 && p.cost_after_settle < 1e-3, "{p:?}");
    assert!(
        d.cost_after_settle > 1.0,
        "the per-step design settled: {d:?}"
    );
    assert!(c4.max_error > 1.0 && c4.cost_after_settle < 1e-3, "{c4:?}");
}

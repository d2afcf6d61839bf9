//! Constrained least squares: the exact small-box solver and clarabel agree on random box
//! problems (m = 1…4, degenerate `A` with a zero column, boxes containing or excluding the
//! unconstrained optimum) and both satisfy the KKT conditions, checked here independently; a
//! reused clarabel solver answers as a fresh one; bad data gives an error, never a command.

use labc::core::constrain::{box_rows, solve_box, ClarabelLsq, ConstraintError};

use crate::common;
use common::Lcg;

/// One random problem: `A` (by rows), `b`, the box.
struct Problem {
    m: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    degenerate: bool,
}

fn problem(r: &mut Lcg, n: usize) -> Problem {
    let m = 1 + n % 4;
    let rows = m + r.below(8 - m + 1);
    let mut a: Vec<f64> = (0..rows * m).map(|_| r.unit()).collect();
    let degenerate = n.is_multiple_of(5);
    if degenerate {
        let j = r.below(m);
        for row in 0..rows {
            a[row * m + j] = 0.0;
        }
    }
    let b: Vec<f64> = (0..rows).map(|_| 2.0 * r.unit()).collect();
    // Half the boxes are wide (they often contain the unconstrained optimum), half tight.
    let width = if n.is_multiple_of(2) { 3.0 } else { 0.3 };
    let (mut lower, mut upper) = (vec![0.0; m], vec![0.0; m]);
    for i in 0..m {
        let centre = r.unit();
        let half = width * (0.1 + r.unit().abs());
        lower[i] = centre - half;
        upper[i] = centre + half;
        if n % 7 == 3 {
            upper[i] = f64::INFINITY;
        }
    }
    Problem {
        m,
        a,
        b,
        lower,
        upper,
        degenerate,
    }
}

fn objective(p: &Problem, u: &[f64]) -> f64 {
    let rows = p.b.len();
    (0..rows)
        .map(|r| {
            let e: f64 = (0..p.m).map(|j| p.a[r * p.m + j] * u[j]).sum::<f64>() - p.b[r];
            e * e
        })
        .sum()
}

/// The KKT conditions of the box problem at `u`, to `tol`: feasible, the gradient
/// `g = 2 Aᵀ(A u − b)` zero on free inputs, `≥ 0` at a lower bound, `≤ 0` at an upper one.
fn kkt(p: &Problem, u: &[f64], tol: f64) -> Result<(), String> {
    let rows = p.b.len();
    for i in 0..p.m {
        if u[i] < p.lower[i] - tol || u[i] > p.upper[i] + tol {
            return Err(format!(
                "u[{i}] = {} outside [{}, {}]",
                u[i], p.lower[i], p.upper[i]
            ));
        }
        let g: f64 = (0..rows)
            .map(|r| {
                let e: f64 = (0..p.m).map(|j| p.a[r * p.m + j] * u[j]).sum::<f64>() - p.b[r];
                2.0 * p.a[r * p.m + i] * e
            })
            .sum();
        let at_lower = (u[i] - p.lower[i]).abs() <= tol;
        let at_upper = (u[i] - p.upper[i]).abs() <= tol;
        let ok = (at_lower && g >= -tol) || (at_upper && g <= tol) || g.abs() <= tol;
        if !ok {
            return Err(format!("gradient {g} at u[{i}] = {}", u[i]));
        }
    }
    Ok(())
}

#[test]
fn the_box_solver_and_clarabel_agree_on_ten_thousand_problems() {
    let mut r = Lcg(2024);
    let (mut inside, mut outside, mut degenerate) = (0, 0, 0);
    for n in 0..10_000 {
        let p = problem(&mut r, n);
        let exact = solve_box(&p.a, &p.b, &p.lower, &p.upper).unwrap();
        let exact = &exact[..p.m];
        kkt(&p, exact, 1e-9).unwrap_or_else(|e| panic!("problem {n} (box solver): {e}"));
        let (g, h) = box_rows(&p.lower, &p.upper);
        let mut c = ClarabelLsq::new(p.m, &g).unwrap();
        let (u, _) = c.solve(&p.a, &p.b, &[], &h).unwrap();
        kkt(&p, u, 1e-5).unwrap_or_else(|e| panic!("problem {n} (clarabel): {e}"));
        let (fe, fc) = (objective(&p, exact), objective(&p, u));
        assert!(
            (fe - fc).abs() <= 1e-6 * (1.0 + fe.abs()),
            "problem {n}: objective {fe} vs {fc}"
        );
        if p.degenerate {
            degenerate += 1;
        } else {
            for i in 0..p.m {
                assert!(
                    (exact[i] - u[i]).abs() <= 1e-6,
                    "problem {n}: {exact:?} vs {u:?}"
                );
            }
        }
        // Whether the unconstrained optimum is inside the box: the box bound is inactive.
        let free = solve_box(
            &p.a,
            &p.b,
            &vec![f64::NEG_INFINITY; p.m],
            &vec![f64::INFINITY; p.m],
        )
        .unwrap();
        if (0..p.m).all(|i| free[i] > p.lower[i] && free[i] < p.upper[i]) {
            inside += 1;
        } else {
            outside += 1;
        }
    }
    assert!(
        inside > 1000 && outside > 1000 && degenerate >= 2000,
        "{inside} {outside} {degenerate}"
    );
}

#[test]
fn a_reused_clarabel_solver_answers_as_a_fresh_one() {
    // Two inputs, box and one coupled row (a wheel limit |V + L W / 2| ≤ 0.5), 2000 updates.
    let g = [
        1.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, -1.0, 1.0, 0.2, -1.0, -0.2,
    ];
    let mut reused = ClarabelLsq::new(2, &g).unwrap();
    let mut r = Lcg(99);
    for n in 0..2000 {
        let a: Vec<f64> = (0..6).map(|_| r.unit()).collect();
        let b: Vec<f64> = (0..3).map(|_| 2.0 * r.unit()).collect();
        let w = [1.0, 1.0, 0.5 + r.unit().abs()];
        let h = [0.75, 1.7, 0.75, 1.7, 0.5, 0.5];
        let (u1, _) = reused.solve(&a, &b, &w, &h).unwrap();
        let u1 = u1.to_vec();
        let mut fresh = ClarabelLsq::new(2, &g).unwrap();
        let (u2, _) = fresh.solve(&a, &b, &w, &h).unwrap();
        for i in 0..2 {
            assert!((u1[i] - u2[i]).abs() < 1e-6, "update {n}: {u1:?} vs {u2:?}");
        }
    }
}

#[test]
fn bad_data_is_an_error_not_a_command() {
    let (g, h) = box_rows(&[-1.0], &[1.0]);
    let mut c = ClarabelLsq::new(1, &g).unwrap();
    assert!(matches!(
        c.solve(&[f64::NAN], &[1.0], &[], &h),
        Err(ConstraintError::NotANumber { .. })
    ));
    assert!(matches!(
        c.solve(&[1.0], &[1.0], &[], &[f64::NAN, 1.0]),
        Err(ConstraintError::NotANumber { what: "h", .. })
    ));
    // Infeasible: u ≤ −1 and u ≥ 1.
    assert_eq!(
        c.solve(&[1.0], &[0.0], &[], &[-1.0, -1.0]).unwrap_err(),
        ConstraintError::Infeasible
    );
    // After an infeasible solve the same solver still solves a good problem.
    let (u, _) = c.solve(&[1.0], &[0.5], &[], &h).unwrap();
    assert!((u[0] - 0.5).abs() < 1e-6);
    // No constraint rows at all: the unconstrained least squares.
    let mut free = ClarabelLsq::new(2, &[]).unwrap();
    let (u, _) = free
        .solve(&[1.0, 0.0, 0.0, 2.0], &[3.0, 1.0], &[], &[])
        .unwrap();
    assert!(
        (u[0] - 3.0).abs() < 1e-6 && (u[1] - 0.5).abs() < 1e-6,
        "{u:?}"
    );
    assert!(matches!(
        solve_box(&[1.0], &[f64::INFINITY], &[0.0], &[1.0]),
        Err(ConstraintError::NotANumber { what: "b", .. })
    ));
    assert!(matches!(
        solve_box(&[1.0], &[1.0], &[f64::NAN], &[1.0]),
        Err(ConstraintError::NotANumber { what: "lower", .. })
    ));
}

mod controllers {
    use super::Lcg;
    use labc::core::constrain::{
        Constrained, ConstrainedStatus, ConstraintError, Fallback, InputConstraints,
    };
    use labc::core::harness::{simulate, SimConfig};
    use labc::core::metrics;
    use labc::core::trajectory::Planar;
    use labc::models::{
        DynamicPreset, PioneerKinematic, PioneerKinematicController, PioneerKinematicGains,
    };
    use labc::prelude::*;

    const T: f64 = 0.1;
    /// Half the Pioneer 3-DX's wheel track (m) and a wheel speed limit (m/s).
    const TRACK: f64 = 0.33;
    const WHEEL: f64 = 0.5;
    /// The wheel speed limit of the eight runs (below 0.3 + 0.165 · 0.8, so that it binds).
    const EIGHT_WHEEL: f64 = 0.32;

    fn c2() -> PioneerKinematicController {
        PioneerKinematicController::new(
            PioneerKinematic {},
            PioneerKinematicGains::uniform(0.8),
            T,
            Extrapolation::Zero,
        )
        .unwrap()
    }

    fn input<'a>(x: &'a [f64], now: &'a [f64], next: &'a [f64]) -> StepInput<'a> {
        StepInput {
            time: 0.0,
            state: x,
            measured_inputs: &[],
            reference: Reference {
                now,
                next,
                rate: &[0.0, 0.0],
                accel: &[0.0, 0.0],
                preview: &[],
            },
        }
    }

    /// `‖A (u − u*)‖²` with the unicycle's design matrix at heading θ_ez (paper (26)).
    fn misfit(theta: f64, u: &[f64], star: &[f64]) -> f64 {
        let (dv, dw) = (u[0] - star[0], u[1] - star[1]);
        (theta.cos() * dv).powi(2) + (theta.sin() * dv).powi(2) + dw * dw
    }

    #[test]
    fn on_the_unicycle_box_bounds_give_the_clipped_command() {
        // The unicycle's columns are orthogonal (‖A e_V‖ = ‖A e_W‖ = 1 per unit): the box
        // optimum is the clip, at every state.
        let limits = [0.3, 0.8];
        let mut free = c2();
        let mut boxed =
            Constrained::new(c2(), InputConstraints::symmetric(&limits), Fallback::Error).unwrap();
        let mut r = Lcg(8);
        let mut clipped = 0;
        for n in 0..500 {
            let x = [2.0 * r.unit(), 2.0 * r.unit(), 3.0 * r.unit()];
            let now = [x[0] + 0.5 * r.unit(), x[1] + 0.5 * r.unit()];
            let next = [now[0] + 0.1 * r.unit(), now[1] + 0.1 * r.unit()];
            let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
            Controller::step(&mut free, &input(&x, &now, &next), &mut a).unwrap();
            boxed.step(&input(&x, &now, &next), &mut b).unwrap();
            for i in 0..2 {
                let want = a[i].clamp(-limits[i], limits[i]);
                assert!(
                    (b[i] - want).abs() < 1e-12,
                    "step {n}: {b:?} vs clip of {a:?}"
                );
            }
            clipped += usize::from(boxed.status() == ConstrainedStatus::Constrained);
        }
        assert!(clipped > 100, "{clipped}");
    }

    #[test]
    fn with_wheel_limits_the_optimum_beats_clipping_then_scaling() {
        // Coupled columns: |V ± L W / 2| ≤ v_wheel. Clipping each input and then scaling both
        // into the wheel limits keeps the ratio V/W; the constrained optimum fits A u = b better.
        let spec = InputConstraints::none(2).wheel_limits(TRACK, WHEEL);
        let mut free = c2();
        let mut wheels = Constrained::new(c2(), spec.clone(), Fallback::Error).unwrap();
        let mut r = Lcg(21);
        let (mut better, mut active) = (0, 0);
        for n in 0..300 {
            let x = [2.0 * r.unit(), 2.0 * r.unit(), 3.0 * r.unit()];
            let now = [x[0] + 0.5 * r.unit(), x[1] + 0.5 * r.unit()];
            let next = [now[0] + 0.1 * r.unit(), now[1] + 0.1 * r.unit()];
            let (mut star, mut u) = ([0.0; 2], [0.0; 2]);
            Controller::step(&mut free, &input(&x, &now, &next), &mut star).unwrap();
            wheels.step(&input(&x, &now, &next), &mut u).unwrap();
            let worst = |v: &[f64]| (v[0].abs() + TRACK / 2.0 * v[1].abs()) - WHEEL;
            assert!(worst(&u) <= 1e-7, "step {n}: {u:?} breaks the wheel limits");
            if worst(&star) > 1e-9 {
                active += 1;
                let s = WHEEL / (star[0].abs() + TRACK / 2.0 * star[1].abs());
                let scaled = [s * star[0], s * star[1]];
                let theta = free.sacrificed_reference()[0];
                let (mc, ms) = (misfit(theta, &u, &star), misfit(theta, &scaled, &star));
                assert!(mc <= ms + 1e-9, "step {n}: {mc} vs {ms}");
                better += usize::from(mc < ms - 1e-9);
            }
        }
        assert!(
            active > 100 && better * 10 > active * 9,
            "{better} of {active}"
        );
    }

    #[test]
    fn inconsistent_specifications_are_refused_when_built() {
        let mut bad = InputConstraints::symmetric(&[0.3, 0.8]);
        bad.lower[1] = 1.0;
        assert!(matches!(
            Constrained::new(c2(), bad, Fallback::Error).unwrap_err(),
            ConstraintError::EmptyBox { input: 1, .. }
        ));
        let mut bad = InputConstraints::symmetric(&[0.3, 0.8]);
        bad.rate[0] = 0.0;
        assert!(matches!(
            Constrained::new(c2(), bad, Fallback::Error).unwrap_err(),
            ConstraintError::BadRate { input: 0, .. }
        ));
        let mut bad = InputConstraints::symmetric(&[0.3, f64::NAN]);
        bad.lower[1] = -1.0;
        assert!(matches!(
            Constrained::new(c2(), bad, Fallback::Error).unwrap_err(),
            ConstraintError::NotANumber {
                what: "upper",
                index: 1
            }
        ));
        // V ≥ 0.2 within |V| ≤ 0.1: empty.
        let mut bad = InputConstraints::symmetric(&[0.1, 0.8]);
        bad.rows.push((vec![-1.0, 0.0], -0.2));
        assert_eq!(
            Constrained::new(c2(), bad, Fallback::Error).unwrap_err(),
            ConstraintError::Infeasible
        );
        assert!(matches!(
            Constrained::new(c2(), InputConstraints::symmetric(&[0.3]), Fallback::Error)
                .unwrap_err(),
            ConstraintError::Dimension { what: "lower", .. }
        ));
    }

    #[test]
    fn rate_limits_bound_the_step_and_nan_is_an_error_not_a_command() {
        let mut spec = InputConstraints::symmetric(&[0.75, 1.745]);
        spec.rate = vec![0.05, 0.2];
        let mut c = Constrained::new(c2(), spec, Fallback::HoldLast).unwrap();
        let mut last = [0.0; 2];
        for n in 0..50 {
            let s = n as f64 * T;
            let x = [0.0, 0.0, 0.0];
            let now = [1.0 + 0.1 * s, 1.0];
            let next = [1.0 + 0.1 * (s + T), 1.0];
            let mut u = [0.0; 2];
            c.step(&input(&x, &now, &next), &mut u).unwrap();
            if n > 0 {
                assert!(
                    (u[0] - last[0]).abs() <= 0.05 + 1e-12 && (u[1] - last[1]).abs() <= 0.2 + 1e-12
                );
            }
            last = u;
        }
        // A NaN state is the wrapped controller's error; nothing is output.
        let mut u = [7.0; 2];
        assert!(matches!(
            c.step(
                &input(&[f64::NAN, 0.0, 0.0], &[1.0, 1.0], &[1.0, 1.0]),
                &mut u
            ),
            Err(ControlError::Step(StepError::NonFinite { .. }))
        ));
        assert_eq!(u, [7.0; 2]);
    }

    /// C2 whose design matrix turns to NaN after `good` steps (a broken model).
    struct BrokenMatrix {
        inner: PioneerKinematicController,
        steps: usize,
        good: usize,
    }

    impl Controller for BrokenMatrix {
        fn state_names(&self) -> &'static [&'static str] {
            self.inner.state_names()
        }
        fn input_names(&self) -> &'static [&'static str] {
            Controller::input_names(&self.inner)
        }
        fn tracked_names(&self) -> &'static [&'static str] {
            self.inner.tracked_names()
        }
        fn period(&self) -> f64 {
            T
        }
        fn reset(&mut self) {
            Controller::reset(&mut self.inner)
        }
        fn step(&mut self, input: &StepInput<'_>, command: &mut [f64]) -> Result<(), ControlError> {
            self.steps += 1;
            Controller::step(&mut self.inner, input, command)
        }
        fn design_matrix(&self, state: &[f64], a: &mut [f64]) -> bool {
            self.inner.design_matrix(state, a);
            if self.steps > self.good {
                a[0] = f64::NAN;
            }
            true
        }
    }

    #[test]
    fn a_failed_constrained_solve_holds_the_last_feasible_command_or_fails() {
        let spec = InputConstraints::symmetric(&[0.3, 0.8]);
        let far = input(&[0.0, 0.0, 0.0], &[2.0, 1.0], &[2.1, 1.0]);
        let broken = |good| BrokenMatrix {
            inner: c2(),
            steps: 0,
            good,
        };
        // One good (saturated) step, then NaN data: the last feasible command is held.
        let mut c = Constrained::new(broken(1), spec.clone(), Fallback::HoldLast).unwrap();
        let mut first = [0.0; 2];
        c.step(&far, &mut first).unwrap();
        assert_eq!(c.status(), ConstrainedStatus::Constrained);
        let mut u = [9.0; 2];
        c.step(&far, &mut u).unwrap();
        assert_eq!(c.status(), ConstrainedStatus::Held);
        assert_eq!(u, first);
        // No feasible command yet, or the fallback is to fail: an error, the output untouched.
        for (good, fallback) in [(0, Fallback::HoldLast), (1, Fallback::Error)] {
            let mut c = Constrained::new(broken(good), spec.clone(), fallback).unwrap();
            let mut u = [0.0; 2];
            if good == 1 {
                c.step(&far, &mut u).unwrap();
            }
            let mut out = [9.0; 2];
            assert!(matches!(
                c.step(&far, &mut out),
                Err(ControlError::Constraint(ConstraintError::NotANumber { .. }))
            ));
            assert_eq!(out, [9.0; 2]);
        }
    }

    /// C2 with its command constrained (or clipped by the plant) on the realistic eight.
    fn eight_cost(c: &mut dyn Controller, limits: [f64; 2]) -> (f64, f64, Vec<Vec<f64>>) {
        let plant = DynamicPreset::P3dxLaser.model();
        let config = SimConfig {
            duration: 60.0,
            substeps: 10,
            limits: limits.iter().map(|&l| Some(l)).collect(),
            disturbances: vec![],
        };
        let trace = simulate(&plant, &[0.0; 5], c, &Planar::paper_eight(), &config).unwrap();
        let m = metrics::compute(&trace, T, 10.0);
        (m.cost, m.cost_after_settle, trace.commands)
    }

    #[test]
    fn on_the_eight_with_tight_limits_no_command_leaves_them() {
        let limits = [0.3, 0.8];
        let (clip_total, clip_after, _) = eight_cost(&mut c2(), limits);
        let mut boxed =
            Constrained::new(c2(), InputConstraints::symmetric(&limits), Fallback::Error).unwrap();
        let (box_total, box_after, commands) = eight_cost(&mut boxed, limits);
        for u in &commands {
            assert!(
                u[0].abs() <= 0.3 + 1e-12 && u[1].abs() <= 0.8 + 1e-12,
                "{u:?}"
            );
        }
        // With orthogonal columns the box optimum is the clip: the same run.
        assert!(
            (box_total - clip_total).abs() < 1e-9,
            "{box_total} vs {clip_total}"
        );
        // Wheel limits on top (|V ± L W / 2| ≤ 0.32 m/s, active in the turns): the optimum
        // against clip-then-scale.
        let spec = InputConstraints::symmetric(&limits).wheel_limits(TRACK, EIGHT_WHEEL);
        let mut wheels = Constrained::new(c2(), spec, Fallback::Error).unwrap();
        let (wheel_total, wheel_after, commands) = eight_cost(&mut wheels, limits);
        for u in &commands {
            assert!(
                u[0].abs() + TRACK / 2.0 * u[1].abs() <= WHEEL + 1e-7,
                "{u:?}"
            );
        }
        let mut scaled = ScaleIntoWheels(c2());
        let (scale_total, scale_after, _) = eight_cost(&mut scaled, limits);
        eprintln!(
            "eight, |V| ≤ 0.3, |W| ≤ 0.8 (total / after 10 s): clipped {clip_total:.4} / {clip_after:.4}, \
             box-constrained {box_total:.4} / {box_after:.4}; with wheel limits 0.32 m/s: \
             constrained {wheel_total:.4} / {wheel_after:.4}, clipped then scaled {scale_total:.4} / {scale_after:.4}"
        );
        assert!(wheel_total.is_finite() && scale_total.is_finite());
    }

    /// C2 whose command is clipped to the wheel limits by scaling (V, W) together.
    struct ScaleIntoWheels(PioneerKinematicController);

    impl Controller for ScaleIntoWheels {
        fn state_names(&self) -> &'static [&'static str] {
            self.0.state_names()
        }
        fn input_names(&self) -> &'static [&'static str] {
            Controller::input_names(&self.0)
        }
        fn tracked_names(&self) -> &'static [&'static str] {
            self.0.tracked_names()
        }
        fn period(&self) -> f64 {
            T
        }
        fn reset(&mut self) {
            Controller::reset(&mut self.0)
        }
        fn step(&mut self, input: &StepInput<'_>, command: &mut [f64]) -> Result<(), ControlError> {
            Controller::step(&mut self.0, input, command)?;
            command[0] = command[0].clamp(-0.3, 0.3);
            command[1] = command[1].clamp(-0.8, 0.8);
            let need = command[0].abs() + TRACK / 2.0 * command[1].abs();
            if need > EIGHT_WHEEL {
                let s = EIGHT_WHEEL / need;
                command[0] *= s;
                command[1] *= s;
            }
            Ok(())
        }
    }
}

#[test]
fn the_limits_scenario_reports_no_violation_for_constrained_controllers() {
    use labc::scenario::Scenario;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/eight-limits.toml");
    let r = Scenario::load(&path).unwrap().run().unwrap();
    let by = |n: &str| r.iter().find(|r| r.name == n).unwrap();
    let (plain, boxed, wheels) = (by("C2"), by("C2-box"), by("C2-wheels"));
    // The plant clips C2's commands; the constrained ones stay inside.
    assert!(plain.max_violation > 0.1 && plain.metrics.saturated_fraction > 0.05);
    assert_eq!(boxed.max_violation, 0.0);
    assert_eq!(boxed.metrics.saturated_fraction, 0.0);
    assert!(wheels.max_violation < 1e-9, "{}", wheels.max_violation);
    // With orthogonal columns the box optimum is the clip: the same run as the plant's clipping.
    assert!((boxed.metrics.cost - plain.metrics.cost).abs() < 1e-9);
    // Bounded references keep the dynamic controller's commands within the actuators' reach.
    let (free, bounded) = (by("LABC-dynamic"), by("LABC-dynamic-bounded"));
    assert!(bounded.metrics.saturated_fraction < free.metrics.saturated_fraction);
}

#[test]
fn bounds_on_decided_references_hold_and_the_interpreter_agrees() {
    use labc::codegen::interpret::Interpreter;
    use labc::codegen::{derive, find_models};
    use labc::models::{DynamicPreset, PioneerDynamicController, PioneerDynamicGains};
    use labc::prelude::*;
    let p = DynamicPreset::P3dxLaser.model();
    let k = [0.8; 5];
    let mut c = PioneerDynamicController::new(
        p,
        PioneerDynamicGains::from_array(k),
        0.1,
        Extrapolation::First,
    )
    .unwrap();
    assert_eq!(
        PioneerDynamicController::SACRIFICED_NAMES,
        ["theta", "v", "w"]
    );
    let (lower, upper) = ([f64::NEG_INFINITY, -0.3, -0.8], [f64::INFINITY, 0.3, 0.8]);
    c.set_reference_bounds(lower, upper).unwrap();
    let d = find_models(include_str!("../../labc-models/src/pioneer.rs"))
        .unwrap()
        .into_iter()
        .map(|b| derive(b).unwrap())
        .find(|d| d.model.name == "PioneerDynamic")
        .unwrap();
    let program = &d.controller.as_ref().unwrap().program;
    let params = p.param_values();
    let mut interp = Interpreter::new(
        &d.model,
        program,
        &params,
        &k,
        0.1,
        Some(Extrapolation::First),
    )
    .unwrap();
    interp.set_reference_bounds(&lower, &upper).unwrap();
    let mut r = Lcg(3);
    let mut bounded = 0;
    for n in 0..500 {
        let x = [
            2.0 * r.unit(),
            2.0 * r.unit(),
            3.0 * r.unit(),
            0.5 * r.unit(),
            r.unit(),
        ];
        let now = [x[0] + r.unit(), x[1] + r.unit()];
        let next = [now[0] + 0.1 * r.unit(), now[1] + 0.1 * r.unit()];
        let a = c.step(&x, &now, &next);
        let b = interp.step(&x, &now, &next);
        match (a, b) {
            (Ok(a), Ok(b)) => {
                assert_eq!(
                    a.map(f64::to_bits).to_vec(),
                    b.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    "step {n}"
                );
                let z = c.sacrificed_reference();
                assert!(z[1].abs() <= 0.3 && z[2].abs() <= 0.8, "step {n}: {z:?}");
                bounded += usize::from(z[1].abs() == 0.3);
            }
            (Err(_), Err(_)) => {}
            (a, b) => panic!("step {n}: {a:?} vs {b:?}"),
        }
    }
    assert!(bounded > 50, "{bounded}");
    assert!(matches!(
        c.set_reference_bounds([0.0, 1.0, 0.0], [1.0, 0.5, 1.0]),
        Err(DesignError::InvalidReferenceBounds { state: "v", .. })
    ));
}

#[test]
fn reference_bounds_on_the_dynamic_robot_with_tight_limits() {
    // The Euler design of the dynamic robot (three levels) on the eight with |vc| ≤ 0.3,
    // |wc| ≤ 0.8: with V_ez, W_ez bounded to what the actuators allow, the inner levels stop
    // asking for speeds the robot cannot reach.
    use labc::core::harness::{simulate, SimConfig};
    use labc::core::metrics;
    use labc::core::trajectory::Planar;
    use labc::models::{DynamicPreset, PioneerDynamicController, PioneerDynamicGains};
    use labc::prelude::*;
    let p = DynamicPreset::P3dxLaser.model();
    let run = |bounds: bool| {
        let mut c = PioneerDynamicController::new(
            p,
            PioneerDynamicGains::uniform(0.8),
            0.1,
            Extrapolation::First,
        )
        .unwrap();
        if bounds {
            c.set_reference_bounds([f64::NEG_INFINITY, -0.3, -0.8], [f64::INFINITY, 0.3, 0.8])
                .unwrap();
        }
        let config = SimConfig {
            duration: 60.0,
            substeps: 10,
            limits: vec![Some(0.3), Some(0.8)],
            disturbances: vec![],
        };
        let trace = simulate(&p, &[0.0; 5], &mut c, &Planar::paper_eight(), &config).unwrap();
        let m = metrics::compute(&trace, 0.1, 10.0);
        (m.cost, m.cost_after_settle, m.saturated_fraction)
    };
    let (free, bounded) = (run(false), run(true));
    eprintln!(
        "dynamic-robot Euler LABC, |vc| ≤ 0.3, |wc| ≤ 0.8 (total / after 10 s / saturated): \
         unbounded references {:.4} / {:.4} / {:.1} %, V_ez and W_ez bounded {:.4} / {:.4} / {:.1} %",
        free.0,
        free.1,
        100.0 * free.2,
        bounded.0,
        bounded.1,
        100.0 * bounded.2
    );
    assert!(free.0.is_finite() && bounded.0.is_finite());
    assert!(
        bounded.2 < free.2,
        "bounded references saturate less: {bounded:?} vs {free:?}"
    );
}

#[test]
fn limits_declared_in_the_model_constrain_its_controller() {
    use labc::core::constrain::Fallback;
    use labc::models::{
        PioneerKinematic, PioneerKinematicController, PioneerKinematicGains, COMMAND_LIMITS,
    };
    use labc::prelude::*;
    assert_eq!(PioneerKinematic::INPUT_LIMITS, [0.75, 1.745]);
    assert_eq!(COMMAND_LIMITS, PioneerKinematic::INPUT_LIMITS);
    let mut c = PioneerKinematicController::new(
        PioneerKinematic {},
        PioneerKinematicGains::uniform(0.5),
        0.1,
        Extrapolation::Zero,
    )
    .unwrap()
    .constrained(Fallback::Error)
    .unwrap();
    let mut r = Lcg(77);
    for _ in 0..200 {
        let x = [2.0 * r.unit(), 2.0 * r.unit(), 3.0 * r.unit()];
        let now = [x[0] + 3.0 * r.unit(), x[1] + 3.0 * r.unit()];
        let input = StepInput {
            time: 0.0,
            state: &x,
            measured_inputs: &[],
            reference: Reference {
                now: &now,
                next: &now,
                rate: &[0.0, 0.0],
                accel: &[0.0, 0.0],
                preview: &[],
            },
        };
        let mut u = [0.0; 2];
        c.step(&input, &mut u).unwrap();
        assert!(u[0].abs() <= 0.75 && u[1].abs() <= 1.745, "{u:?}");
    }
}

/// The box optimum by brute force (index loops, as the formulas read): every assignment of the inputs to free / lower / upper, the
/// free ones by least squares (normal equations, Gaussian elimination; skipped when singular),
/// the best feasible objective.
#[allow(clippy::needless_range_loop)]
fn brute_force(p: &Problem) -> f64 {
    let m = p.m;
    let rows = p.b.len();
    let mut best = f64::INFINITY;
    for code in 0..3usize.pow(m as u32) {
        let mut u = vec![0.0; m];
        let mut free = Vec::new();
        let mut k = code;
        let mut ok = true;
        for i in 0..m {
            match k % 3 {
                0 => free.push(i),
                1 => u[i] = p.lower[i],
                _ => u[i] = p.upper[i],
            }
            ok &= u[i].is_finite();
            k /= 3;
        }
        if !ok {
            continue;
        }
        // Normal equations of the free inputs.
        let nf = free.len();
        let mut h = vec![vec![0.0; nf + 1]; nf];
        for (a, &i) in free.iter().enumerate() {
            for r in 0..rows {
                let fixed: f64 = (0..m)
                    .filter(|j| !free.contains(j))
                    .map(|j| p.a[r * m + j] * u[j])
                    .sum();
                h[a][nf] += p.a[r * m + i] * (p.b[r] - fixed);
                for (c, &j) in free.iter().enumerate() {
                    h[a][c] += p.a[r * m + i] * p.a[r * m + j];
                }
            }
        }
        let mut singular = false;
        for col in 0..nf {
            let piv = (col..nf)
                .max_by(|&x, &y| h[x][col].abs().total_cmp(&h[y][col].abs()))
                .unwrap();
            if h[piv][col].abs() < 1e-12 {
                singular = true;
                break;
            }
            h.swap(col, piv);
            for row in 0..nf {
                if row != col {
                    let f = h[row][col] / h[col][col];
                    for c in col..=nf {
                        h[row][c] -= f * h[col][c];
                    }
                }
            }
        }
        if singular {
            continue;
        }
        for (a, &i) in free.iter().enumerate() {
            u[i] = h[a][nf] / h[a][a];
        }
        if (0..m).all(|i| u[i] >= p.lower[i] - 1e-12 && u[i] <= p.upper[i] + 1e-12) {
            best = best.min(objective(p, &u));
        }
    }
    best
}

#[test]
fn the_box_solver_reaches_the_brute_force_optimum() {
    // On full-rank problems (no zero column) the brute-force search over all active sets finds
    // the optimum independently of both solvers.
    let mut r = Lcg(4242);
    let mut checked = 0;
    for n in 0..3000 {
        let p = problem(&mut r, n);
        if p.degenerate {
            continue;
        }
        let exact = solve_box(&p.a, &p.b, &p.lower, &p.upper).unwrap();
        let (fe, fb) = (objective(&p, &exact[..p.m]), brute_force(&p));
        assert!(
            (fe - fb).abs() <= 1e-9 * (1.0 + fb.abs()),
            "problem {n}: {fe} vs brute force {fb}"
        );
        checked += 1;
    }
    assert!(checked > 2000, "{checked}");
}

#[test]
fn a_rate_limit_on_an_unbounded_input_works_with_general_rows() {
    // V unbounded but rate-limited, W bounded, and a wheel row: the clarabel path carries a row
    // for V's rate box although V has no bound of its own.
    use labc::core::constrain::{Constrained, ConstrainedStatus, Fallback, InputConstraints};
    use labc::models::{PioneerKinematic, PioneerKinematicController, PioneerKinematicGains};
    use labc::prelude::*;
    let mut spec = InputConstraints::none(2).wheel_limits(0.33, 0.6);
    spec.lower[1] = -0.8;
    spec.upper[1] = 0.8;
    spec.rate[0] = 0.05;
    let inner = PioneerKinematicController::new(
        PioneerKinematic {},
        PioneerKinematicGains::uniform(0.8),
        0.1,
        Extrapolation::Zero,
    )
    .unwrap();
    let mut c = Constrained::new(inner, spec, Fallback::Error).unwrap();
    let mut last: Option<[f64; 2]> = None;
    for n in 0..40 {
        let s = n as f64 * 0.1;
        let (now, next) = ([1.0 + 0.1 * s, 0.5], [1.0 + 0.1 * (s + 0.1), 0.5]);
        let input = StepInput {
            time: s,
            state: &[0.0, 0.0, 0.0],
            measured_inputs: &[],
            reference: Reference {
                now: &now,
                next: &next,
                rate: &[0.0, 0.0],
                accel: &[0.0, 0.0],
                preview: &[],
            },
        };
        let mut u = [0.0; 2];
        c.step(&input, &mut u).unwrap();
        assert_ne!(c.status(), ConstrainedStatus::Held);
        if let Some(p) = last {
            assert!(
                (u[0] - p[0]).abs() <= 0.05 + 1e-7,
                "step {n}: {u:?} after {p:?}"
            );
        }
        assert!(u[0].abs() + 0.165 * u[1].abs() <= 0.6 + 1e-7 && u[1].abs() <= 0.8 + 1e-12);
        last = Some(u);
    }
}

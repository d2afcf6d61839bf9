//! Bad inputs give errors, never NaN commands; angles never jump by 2π.

use labc::models::{PioneerKinematic, PioneerKinematicController, PioneerKinematicGains};
use labc::{DesignError, Extrapolation, StepError};
use std::f64::consts::PI;

fn controller(k: f64) -> Result<PioneerKinematicController, DesignError> {
    PioneerKinematicController::new(
        PioneerKinematic {},
        PioneerKinematicGains::uniform(k),
        0.1,
        Extrapolation::First,
    )
}

#[test]
fn gains_outside_zero_one_are_rejected_and_zero_is_accepted() {
    for bad in [1.0, 1.5, -0.2, f64::NAN] {
        let e = controller(bad).unwrap_err();
        assert!(
            matches!(e, DesignError::GainOutOfRange { .. }),
            "{bad}: {e:?}"
        );
    }
    assert!(controller(0.0).is_ok());
    let mut g = PioneerKinematicGains::uniform(0.5);
    g.theta = 1.0;
    let e = PioneerKinematicController::new(PioneerKinematic {}, g, 0.1, Extrapolation::Zero)
        .unwrap_err();
    assert_eq!(
        e,
        DesignError::GainOutOfRange {
            state: "theta",
            value: 1.0
        }
    );
    for t in [0.0, -0.1, f64::NAN, f64::INFINITY] {
        assert!(PioneerKinematicController::new(
            PioneerKinematic {},
            PioneerKinematicGains::uniform(0.5),
            t,
            Extrapolation::Zero
        )
        .is_err());
    }
}

#[test]
fn non_finite_state_or_reference_is_an_error_and_leaves_memory_unchanged() {
    let mut c = controller(0.5).unwrap();
    c.step(&[0.0, 0.0, 0.0], &[1.0, 0.0], &[1.1, 0.05]).unwrap();
    let before = c.sacrificed_reference();
    for s in [
        [f64::NAN, 0.0, 0.0],
        [0.0, f64::INFINITY, 0.0],
        [0.0, 0.0, f64::NEG_INFINITY],
    ] {
        assert!(matches!(
            c.step(&s, &[1.0, 0.0], &[1.1, 0.0]),
            Err(StepError::NonFinite { what: "state", .. })
        ));
    }
    assert!(matches!(
        c.step(&[0.0; 3], &[f64::NAN, 0.0], &[1.1, 0.0]),
        Err(StepError::NonFinite {
            what: "reference",
            ..
        })
    ));
    assert!(matches!(
        c.step(&[0.0; 3], &[1.0, 0.0], &[1.1, f64::INFINITY]),
        Err(StepError::NonFinite { .. })
    ));
    assert_eq!(c.sacrificed_reference(), before);
    // The next good step continues from the same memory as a fresh controller with one step.
    let mut fresh = controller(0.5).unwrap();
    fresh
        .step(&[0.0, 0.0, 0.0], &[1.0, 0.0], &[1.1, 0.05])
        .unwrap();
    assert_eq!(
        c.step(&[0.1, 0.0, 0.2], &[1.1, 0.05], &[1.2, 0.1]),
        fresh.step(&[0.1, 0.0, 0.2], &[1.1, 0.05], &[1.2, 0.1])
    );
}

#[test]
fn heading_wound_many_turns_gives_a_bounded_turn_rate() {
    for turns in [1000.0 * PI, -1000.0 * PI + 0.3, 1e6 * PI] {
        let mut c = controller(0.5).unwrap();
        let mut theta: f64 = turns;
        let (mut x, mut y) = (0.0, 0.0);
        let mut prev_ez: Option<f64> = None;
        for n in 0..50 {
            let t = n as f64 * 0.1;
            let r = [0.5 * t, 0.3 * (0.5 * t).sin()];
            let rn = [0.5 * (t + 0.1), 0.3 * (0.5 * (t + 0.1)).sin()];
            let u = c.step(&[x, y, theta], &r, &rn).unwrap();
            // |θ_ez − θ| ≤ π and the extrapolation adds at most a few π: W stays bounded.
            assert!(u[1].abs() <= 4.0 * PI / 0.1, "W = {} at n = {n}", u[1]);
            let ez = c.sacrificed_reference()[0];
            assert!((ez - theta).abs() <= PI + 1e-9);
            // θ_ez moves smoothly: no 2π jumps between steps.
            if let Some(p) = prev_ez {
                assert!((ez - p).abs() < 1.0, "θ_ez jumped from {p} to {ez}");
            }
            prev_ez = Some(ez);
            x += 0.1 * u[0] * theta.cos();
            y += 0.1 * u[0] * theta.sin();
            theta += 0.1 * u[1];
        }
    }
}

#[test]
fn robot_exactly_on_a_stationary_reference_gets_a_finite_command() {
    let mut c = controller(0.5).unwrap();
    // atan2(0, 0): the heading reference holds the measured heading; no motion is commanded.
    let u = c.step(&[1.0, 2.0, 0.7], &[1.0, 2.0], &[1.0, 2.0]).unwrap();
    assert!(u.iter().all(|v| v.is_finite()));
    assert_eq!(u, [0.0, 0.0]);
    assert_eq!(c.sacrificed_reference()[0], 0.7);
    // With a previous reference, that one is held (on the branch nearest the measured heading).
    let mut c = controller(0.5).unwrap();
    c.step(&[0.0, 0.0, 0.0], &[0.0, 0.0], &[0.1, 0.1]).unwrap();
    let held = c.sacrificed_reference()[0];
    let u = c
        .step(&[0.05, 0.05, 0.2 + 2.0 * PI], &[0.05, 0.05], &[0.05, 0.05])
        .unwrap();
    assert!(u.iter().all(|v| v.is_finite()));
    assert!((c.sacrificed_reference()[0] - (held + 2.0 * PI)).abs() < 1e-12);
}

#[path = "../common/fuzz.rs"]
mod fuzz;

proptest::proptest! {
    // A fixed stream of cases (the same gate on every run); `examples/fuzz.rs` explores more.
    #![proptest_config(proptest::prelude::ProptestConfig {
        rng_seed: proptest::test_runner::RngSeed::Fixed(0xf022),
        ..proptest::prelude::ProptestConfig::with_cases(256)
    })]
    /// Random expressions up to 400 deep (past the parser's limit of 256) and random tokens:
    /// a clear error or a controller with finite commands, on the stack a compiler has.
    #[test]
    fn hostile_model_sources_give_an_error_or_a_finite_controller(
        seed in proptest::prelude::any::<u64>(),
        depth in 1usize..400,
    ) {
        let broken = fuzz::with_compiler_stack(move || fuzz::derivation_case(seed, depth));
        proptest::prop_assert!(broken.is_ok(), "{}", broken.unwrap_err());
    }

    /// Random edits of every shipped scenario parse or give an error.
    #[test]
    fn edited_scenarios_parse_or_give_an_error(seed in proptest::prelude::any::<u64>()) {
        for name in ["eight", "eight-limits", "rover", "sine-disturbed", "vessel"] {
            let path = std::path::PathBuf::from(format!("scenarios/{name}.toml"));
            let text = std::fs::read_to_string(&path).unwrap();
            fuzz::scenario_case(seed, &text, &path);
        }
    }
}

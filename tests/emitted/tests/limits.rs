//! The emitted controller's `step_within_limits` (the embedded exact bounded least-squares solve)
//! gives the macro's controller's constrained command (`constrained(Fallback::HoldLast)`, the
//! runtime's box solver) on random states, and never leaves the declared limits.

use labc::core::constrain::Fallback;
use labc::models::{PioneerKinematic, PioneerKinematicController, PioneerKinematicGains};
use labc::{Controller, Extrapolation, Reference, StepInput};
use labc_emitted_check::emitted::golden_pioneer_kinematic as emitted;

#[test]
fn step_within_limits_is_the_runtimes_constrained_step() {
    let mut by_macro = PioneerKinematicController::new(
        PioneerKinematic {},
        PioneerKinematicGains::uniform(0.6),
        0.1,
        Extrapolation::First,
    )
    .unwrap()
    .constrained(Fallback::HoldLast)
    .unwrap();
    let mut c = emitted::PioneerKinematicController::new(
        emitted::PioneerKinematic {},
        emitted::PioneerKinematicGains::uniform(0.6),
        0.1,
        emitted::labc_rt::Extrapolation::First,
    )
    .unwrap();
    let limits = emitted::PioneerKinematic::INPUT_LIMITS;
    let mut seed = 3u64;
    let mut r = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let mut limited = 0;
    for n in 0..2000 {
        let x = [2.0 * r(), 2.0 * r(), 4.0 * r()];
        let now = [x[0] + r(), x[1] + r()];
        let next = [now[0] + 0.1 * r(), now[1] + 0.1 * r()];
        let zeros = [0.0; 2];
        let input = StepInput {
            time: 0.0,
            state: &x,
            measured_inputs: &[],
            reference: Reference {
                now: &now,
                next: &next,
                rate: &zeros,
                accel: &zeros,
                preview: &[],
            },
        };
        let mut a = [0.0; 2];
        by_macro.step(&input, &mut a).unwrap();
        let b = c.step_within_limits(&x, &now, &next).unwrap();
        for j in 0..2 {
            assert!(b[j].abs() <= limits[j], "step {n}: {b:?}");
            assert!((a[j] - b[j]).abs() <= 1e-12, "step {n}: {a:?} vs {b:?}");
        }
        limited += usize::from(b[0].abs() == limits[0] || b[1].abs() == limits[1]);
    }
    assert!(limited > 500, "{limited}");
}

//! Use an emitted controller: `tests/golden/pioneer_kinematic.rs` is what `labc emit` writes for
//! the paper's kinematic Pioneer (C2). It is a plain Rust module with no labc dependency, so this
//! example uses nothing from labc: it simulates the unicycle by hand and tracks a circle with the
//! emitted controller, its commands kept within the robot's limits by the embedded exact
//! bounded least-squares solve (`step_within_limits`).
//!
//! Run with `cargo run --example standalone_controller`.

// Generated (`labc emit`): compared as written, not reformatted.
#[rustfmt::skip]
#[path = "../tests/golden/pioneer_kinematic.rs"]
mod pioneer_kinematic;

use pioneer_kinematic::{
    labc_rt::Extrapolation, PioneerKinematic, PioneerKinematicController, PioneerKinematicGains,
};

fn main() {
    let t = 0.1;
    let mut c = PioneerKinematicController::new(
        PioneerKinematic {},
        PioneerKinematicGains::uniform(0.8),
        t,
        Extrapolation::First,
    )
    .expect("valid gains");
    // A circle of radius 1 m at 0.2 rad/s, the robot starting 0.5 m off it.
    let circle = |s: f64| [(0.2 * s).cos(), (0.2 * s).sin()];
    let mut x = [1.5, 0.0, std::f64::consts::FRAC_PI_2];
    let mut worst_late = 0.0f64;
    for n in 0..600 {
        let time = n as f64 * t;
        let (now, next) = (circle(time), circle(time + t));
        let u = match c.step_within_limits(&x, &now, &next) {
            Ok(u) => u,
            Err(e) => {
                eprintln!("step {n}: {e}");
                return;
            }
        };
        assert!(u[0].abs() <= 0.75 && u[1].abs() <= 1.745);
        // The unicycle over one period, in ten Euler substeps.
        for _ in 0..10 {
            let h = t / 10.0;
            x = [
                x[0] + h * u[0] * x[2].cos(),
                x[1] + h * u[0] * x[2].sin(),
                x[2] + h * u[1],
            ];
        }
        let r = circle(time + t);
        let error = ((x[0] - r[0]).powi(2) + (x[1] - r[1]).powi(2)).sqrt();
        if time > 30.0 {
            worst_late = worst_late.max(error);
        }
    }
    println!("largest position error after 30 s: {worst_late:.2e} m");
}

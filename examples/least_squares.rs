//! Where the least-squares step evaluates `A` (`least_squares = reference | measured;`): the
//! kinematic C2 design with `A` at the sacrificed heading reference (paper eq. (28), the default)
//! and at the measured heading (paper eq. (13)), on the paper's eight with the realistic dynamic
//! robot (3-DX with laser, command limits, RK4 with 10 substeps, T = 0.1 s, 60 s), for several
//! gains.
//!
//! `cargo run --release --example least_squares`

use labc::core::harness::{simulate, SimConfig};
use labc::core::metrics;
use labc::core::trajectory::Planar;
use labc::models::{DynamicPreset, COMMAND_LIMITS};
use labc::{Controller, Extrapolation};

labc::labc_model! {
    /// C2 with `A` at the heading reference, eq. (28).
    pub struct AtReference;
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
    least_squares = reference;
}

labc::labc_model! {
    /// C2 with `A` at the measured heading, eq. (13).
    pub struct AtMeasured;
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

fn run(c: &mut dyn Controller) -> Result<metrics::Metrics, Box<dyn std::error::Error>> {
    let plant = DynamicPreset::P3dxLaser.model();
    let config = SimConfig {
        duration: 60.0,
        substeps: 10,
        limits: COMMAND_LIMITS.iter().map(|&l| Some(l)).collect(),
        disturbances: vec![],
    };
    let trace = simulate(&plant, &[0.0; 5], c, &Planar::paper_eight(), &config)?;
    Ok(metrics::compute(&trace, 0.1, 10.0))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("| k | A at | cost (45) | cost t ≥ 10 s | saturated |");
    println!("|---|---|---:|---:|---:|");
    for k in [0.5, 0.7, 0.9] {
        let mut a = AtReferenceController::new(
            AtReference {},
            AtReferenceGains::uniform(k),
            0.1,
            Extrapolation::Zero,
        )?;
        let mut b = AtMeasuredController::new(
            AtMeasured {},
            AtMeasuredGains::uniform(k),
            0.1,
            Extrapolation::Zero,
        )?;
        for (name, c) in [
            ("reference (28)", &mut a as &mut dyn Controller),
            ("measured (13)", &mut b),
        ] {
            let m = run(c)?;
            println!(
                "| {k} | {name} | {:.4} | {:.4} | {:.1} % |",
                m.cost,
                m.cost_after_settle,
                100.0 * m.saturated_fraction
            );
        }
    }
    Ok(())
}

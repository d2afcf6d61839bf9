//! How a continuous-time design gets its decided references' rates
//! (`reference_rates = backward | analytic;`): C1 (the kinematic unicycle, paper (9)–(13)) and
//! C4 (the dynamic robot, paper (15)–(18)) with the rates by backward difference (Remark 1) and
//! by the chain rule from the references' rates and accelerations, on the paper's eight with the
//! realistic dynamic robot (3-DX with laser, command limits, RK4 with 10 substeps, T = 0.1 s,
//! 60 s).
//!
//! `cargo run --release --example reference_rates`

use labc::core::harness::{simulate, SimConfig};
use labc::core::metrics;
use labc::core::trajectory::Planar;
use labc::models::{
    DynamicPreset, PioneerContinuous, PioneerContinuousController, PioneerContinuousGains,
    PioneerDynamicContinuous, PioneerDynamicContinuousController, PioneerDynamicContinuousGains,
    COMMAND_LIMITS,
};
use labc::{Controller, Extrapolation};

labc::labc_model! {
    /// C1 with the heading reference's rate by the chain rule.
    pub struct C1Analytic;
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
    discretization = continuous;
    least_squares = measured;
    reference_rates = analytic;
}

labc::labc_model! {
    /// C4 with the rates of `θ_ez, V_ez, W_ez` by the chain rule.
    pub struct C4Analytic;
    params { a1, a2, a3, a4, a5, a6 }
    states { x, y, theta, v, w }
    inputs { vc, wc }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
        der(v) = a3 / a1 * w^2 - a4 / a1 * v + vc / a1;
        der(w) = -a5 / a2 * v * w - a6 / a2 * w + wc / a2;
    }
    tracked { x, y }
    sacrificed { theta, v, w }
    discretization = continuous;
    reference_rates = analytic;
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
    let t = 0.1;
    let p = DynamicPreset::P3dxLaser.model();
    let k4 = [3.0, 3.0, 6.0, 10.0, 10.0];
    let mut c1b = PioneerContinuousController::new(
        PioneerContinuous {},
        PioneerContinuousGains::uniform(3.0),
        t,
        Extrapolation::Zero,
    )?;
    let mut c1a = C1AnalyticController::new(
        C1Analytic {},
        C1AnalyticGains::uniform(3.0),
        t,
        Extrapolation::Zero,
    )?;
    let mut c4b = PioneerDynamicContinuousController::new(
        PioneerDynamicContinuous::from(p),
        PioneerDynamicContinuousGains::from_array(k4),
        t,
        Extrapolation::Zero,
    )?;
    let mut c4a = C4AnalyticController::new(
        C4Analytic {
            a1: p.a1,
            a2: p.a2,
            a3: p.a3,
            a4: p.a4,
            a5: p.a5,
            a6: p.a6,
        },
        C4AnalyticGains::from_array(k4),
        t,
        Extrapolation::Zero,
    )?;
    println!("| controller | rates | cost (45) | cost t ≥ 10 s | saturated |");
    println!("|---|---|---:|---:|---:|");
    for (name, rates, c) in [
        ("C1", "backward (Remark 1)", &mut c1b as &mut dyn Controller),
        ("C1", "analytic", &mut c1a),
        ("C4", "backward (Remark 1)", &mut c4b),
        ("C4", "analytic", &mut c4a),
    ] {
        let m = run(c)?;
        println!(
            "| {name} | {rates} | {:.4} | {:.4} | {:.1} % |",
            m.cost,
            m.cost_after_settle,
            100.0 * m.saturated_fraction
        );
    }
    Ok(())
}

//! Declare a plant with `labc_model!`, derive its controller and track a circle in the harness.

use labc::core::harness::{simulate, SimConfig};
use labc::core::metrics;
use labc::core::trajectory::Planar;

labc::labc_model! {
    /// A cart: any names will do.
    pub struct Cart;
    params { gain }
    states { px, py, heading }
    inputs { speed, turn }
    dynamics {
        der(px) = gain * speed * cos(heading);
        der(py) = gain * speed * sin(heading);
        der(heading) = turn;
    }
    tracked { px, py }
    sacrificed { heading }
    discretization = euler;
    integral = 0;
    extrapolation = first;
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let model = Cart { gain: 1.0 };
    let gains = CartGains {
        px: 0.9,
        py: 0.9,
        heading: 0.8,
    };
    let mut controller =
        CartController::new(model, gains, 0.1, CartController::DEFAULT_EXTRAPOLATION)?;
    let reference = Planar::Circle {
        center: [0.0, 0.0],
        radius: 2.0,
        omega: 0.2,
        phase: 0.0,
    };
    let config = SimConfig {
        duration: 30.0,
        substeps: 10,
        limits: vec![Some(1.0), Some(2.0)],
        disturbances: vec![],
    };
    let trace = simulate(
        &model,
        &[0.0, 0.0, 0.0],
        &mut controller,
        &reference,
        &config,
    )?;
    let m = metrics::compute(&trace, 0.1, 10.0);
    println!(
        "cost (45) = {:.4}, after 10 s = {:.6}, max error = {:.3} m",
        m.cost, m.cost_after_settle, m.max_error
    );
    Ok(())
}

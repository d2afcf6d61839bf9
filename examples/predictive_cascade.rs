//! The predictive (lead-shifted) cascade of the dynamic Pioneer on the realistic robot: the
//! paper's eight and the disturbed sine (`scenarios/eight.toml`, `scenarios/sine-disturbed.toml`,
//! dynamic-model plant with the robot's velocity limits), the predictive design
//! (`LABC-dynamic-predictive`, the scenario's constrained tuning) beside the per-step one
//! (`LABC-dynamic`, likewise) and C4. The predictive design is also run at several uniform
//! tracked gains, with deadbeat inner levels and with slower ones, to see whether they help off
//! the perfect model.
//!
//! Run with `cargo run --release --example predictive_cascade`. Prints, per scenario and
//! controller: the cost (45), its part after the scenario's settle time, the largest error, the
//! peak commands and the saturated fraction.

use labc::scenario::Scenario;
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    for file in ["scenarios/eight.toml", "scenarios/sine-disturbed.toml"] {
        let path = Path::new(file);
        let mut text = std::fs::read_to_string(path)?;
        for k in [0.5, 0.7, 0.85] {
            for inner in [0.0, 0.5, 0.8] {
                text.push_str(&format!(
                    "\n[[controller]]\nname = \"predictive-k{}-inner{}\"\nkind = \"labc-dynamic-predictive\"\ngains = {{ x = {k}, y = {k}, theta = {inner}, v = {inner}, w = {inner} }}\n",
                    (k * 100.0) as u32,
                    (inner * 100.0) as u32,
                ));
            }
        }
        let mut scenario = Scenario::parse(&text, path)?;
        println!("{file}");
        println!(
            "{:<32} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
            "controller", "cost", "settled", "max err", "peak vc", "peak wc", "saturated"
        );
        for (name, result) in scenario.run_all() {
            if !(name.starts_with("predictive") || name.starts_with("LABC-dynamic") || name == "C4")
            {
                continue;
            }
            match result {
                Ok(r) => {
                    let peak = |j: usize| {
                        r.trace
                            .commands
                            .iter()
                            .map(|u| u[j].abs())
                            .fold(0.0, f64::max)
                    };
                    println!(
                        "{:<32} {:>9.4} {:>9.4} {:>9.4} {:>9.3} {:>9.3} {:>8.1}%",
                        name,
                        r.metrics.cost,
                        r.metrics.cost_after_settle,
                        r.metrics.max_error,
                        peak(0),
                        peak(1),
                        100.0 * r.metrics.saturated_fraction
                    );
                }
                Err(e) => println!("{name:<32} failed: {e}"),
            }
        }
        println!();
    }
    Ok(())
}

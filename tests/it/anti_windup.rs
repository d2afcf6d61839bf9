//! Integral action on the realistic plant: C2 with a small integral gain and the anti-windup
//! (conditional integration, clamping, back-calculation) is no worse after the initial
//! convergence than C2 without integral action; with the anti-windup off the integral winds up
//! during the 1.4 m initial transient and the robot overshoots into a long limit cycle.

use labc::scenario::Scenario;
use std::path::Path;

#[test]
fn c2_with_integral_action_on_the_realistic_eight() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/eight.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let header = text.split("[[controller]]").next().unwrap();
    let controllers = r#"
[[controller]]
name = "C2"
kind = "labc-c2"
gain = 0.9

[[controller]]
name = "C2-I"
kind = "labc-c2"
gain = 0.9
integral = { ki = 0.05, window = 0.1, limit = 0.05 }

[[controller]]
name = "C2-I-no-anti-windup"
kind = "labc-c2"
gain = 0.9
integral = { ki = 0.05, back_calculation = 0.0 }
"#;
    let mut s = Scenario::parse(&format!("{header}{controllers}"), &path).unwrap();
    let r = s.run().unwrap();
    let after: Vec<f64> = r.iter().map(|r| r.metrics.cost_after_settle).collect();
    let total: Vec<f64> = r.iter().map(|r| r.metrics.cost).collect();
    eprintln!("cost (45) total / after 10 s: C2 {:.4} / {:.4}, with integral and anti-windup {:.4} / {:.4}, anti-windup off {:.4} / {:.4}", total[0], after[0], total[1], after[1], total[2], after[2]);
    assert!(after[1] <= after[0], "{after:?}");
    // Without anti-windup the integral winds up over the transient: many times worse.
    assert!(after[2] > 10.0 * after[0], "{after:?}");
    assert!(total[2] > 2.0 * total[0], "{total:?}");
}

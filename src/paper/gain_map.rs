//! The gain-stability map of C2: simulated from 2.2 m off a line over a grid of gains, on the
//! perfect model and on the realistic plant.

use super::*;

/// One run of the gain map: its cost (45) and whether it converged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GainRun {
    /// Cost (45) of the run.
    pub cost: f64,
    /// Whether it ended within 5 cm of the reference.
    pub converged: bool,
}

/// The gain-stability map of C2: per (tracked gain, sacrificed gain) the run, or `None` where it
/// failed or diverged (a state that is not finite).
pub struct GainMap {
    /// The gains of each axis.
    pub gains: Vec<f64>,
    /// On the perfect model: `run[sacrificed][tracked]`.
    pub perfect: Vec<Vec<Option<GainRun>>>,
    /// On the realistic plant.
    pub realistic: Vec<Vec<Option<GainRun>>>,
}

/// Whether a run of the map converged: the last position error below 5 cm, every state finite.
pub(super) const CONVERGED: f64 = 0.05;

/// C2 with tracked gain `kt` (x, y) and heading gain `ks` (θ) from 2.2 m off a straight line
/// (`y = 0` at 0.2 m/s) for `duration` seconds (30 by default): on its **perfect model**, the
/// Euler map `x_n+1 = x_n + T f(x_n, u_n)` its design assumes (not the continuous unicycle: on
/// that, integrated exactly, the loop differs), unlimited; or on the **realistic plant**, the
/// dynamic Pioneer with its command limits in the harness. The cost (45) and whether it ended
/// within 5 cm of the line, or `None` if it failed or diverged.
pub fn gain_run(kt: f64, ks: f64, realistic: bool, duration: f64) -> Option<GainRun> {
    let gains = PioneerKinematicGains {
        x: kt,
        y: kt,
        theta: ks,
    };
    let mut c =
        PioneerKinematicController::new(PioneerKinematic {}, gains, 0.1, labc::Extrapolation::Zero)
            .ok()?;
    let t = 0.1;
    let line = |time: f64| [0.2 * time, 0.0];
    let run = |cost: f64, error: f64| {
        (cost.is_finite() && error.is_finite()).then_some(GainRun {
            cost,
            converged: error < CONVERGED,
        })
    };
    if !realistic {
        let model = PioneerKinematic {};
        let mut x = [0.0, -2.2, 0.0];
        let mut cost = 0.0;
        let mut error = f64::NAN;
        let steps = (duration / t).round() as usize;
        for n in 0..steps {
            let time = n as f64 * t;
            let (now, next) = (line(time), line(time + t));
            error = (now[0] - x[0]).hypot(now[1] - x[1]);
            cost += 0.5 * error * error;
            let u = c.step(&x, &now, &next).ok()?;
            let d = model.derivative(&x, &u);
            x = [x[0] + t * d[0], x[1] + t * d[1], x[2] + t * d[2]];
            if !x.iter().all(|v| v.is_finite()) {
                return None;
            }
        }
        return run(cost, error);
    }
    let reference = Planar::Line {
        start: [0.0, 0.0],
        velocity: [0.2, 0.0],
    };
    let plant = DynamicPreset::P3dxLaser.model();
    let config = SimConfig {
        duration,
        substeps: 10,
        limits: COMMAND_LIMITS.map(Some).to_vec(),
        disturbances: Vec::new(),
    };
    let x0 = [0.0, -2.2, 0.0, 0.0, 0.0];
    let trace = simulate(
        &plant,
        &x0,
        &mut c as &mut dyn Controller,
        &reference,
        &config,
    )
    .ok()?;
    let last = trace.states.last()?;
    let z = trace.reference.last()?;
    let e = (z[0] - last[0]).hypot(z[1] - last[1]);
    run(metrics::compute(&trace, 0.1, 0.0).cost, e)
}

/// The map over `size × size` gains in `[0, 0.95]`, in parallel; `tick` after each run.
pub fn gain_map(size: usize, duration: Option<f64>, tick: &(dyn Fn() + Sync)) -> GainMap {
    let gains: Vec<f64> = (0..size)
        .map(|i| {
            if size > 1 {
                0.95 * i as f64 / (size - 1) as f64
            } else {
                0.5
            }
        })
        .collect();
    let duration = duration.unwrap_or(30.0).min(30.0);
    let grid = |realistic: bool| -> Vec<Vec<Option<GainRun>>> {
        gains
            .par_iter()
            .map(|&ks| {
                gains
                    .iter()
                    .map(|&kt| {
                        let c = gain_run(kt, ks, realistic, duration);
                        tick();
                        c
                    })
                    .collect()
            })
            .collect()
    };
    GainMap {
        perfect: grid(false),
        realistic: grid(true),
        gains,
    }
}

pub(super) fn write_gain_map(map: &GainMap, dir: &Path) -> Result<(), PaperError> {
    std::fs::create_dir_all(dir).map_err(|e| WriteError::new(dir, e.to_string()))?;
    let mut csv = String::from("plant,tracked_gain,heading_gain,converged,cost\n");
    for (plant, grid) in [("perfect", &map.perfect), ("realistic", &map.realistic)] {
        for (j, row) in grid.iter().enumerate() {
            for (i, c) in row.iter().enumerate() {
                let (kt, ks) = (map.gains[i], map.gains[j]);
                match c {
                    Some(c) => writeln!(csv, "{plant},{kt},{ks},{},{:?}", c.converged, c.cost),
                    None => writeln!(csv, "{plant},{kt},{ks},false,"),
                }
                .expect("a String");
            }
        }
        let converged: Vec<Vec<Option<f64>>> = grid
            .iter()
            .map(|row| {
                row.iter()
                    .map(|c| c.filter(|c| c.converged).map(|c| c.cost))
                    .collect()
            })
            .collect();
        figures::heat_map(
            &dir.join(plant),
            &format!(
                "C2 2.2 m off a line, {}: cost (45)",
                if plant == "perfect" {
                    "perfect Euler model"
                } else {
                    "realistic plant (dynamic, limited)"
                }
            ),
            ("tracked gain k (x, y)", "heading gain k (θ)"),
            &map.gains,
            &map.gains,
            &converged,
            "black: ended more than 5 cm off, or failed",
        )?;
    }
    Ok(write_file(&dir.join("gain-map.csv"), csv.as_bytes())?)
}

/// The largest position error for `t ≥ settle` (s).
pub fn settled_max_error(r: &RunResult, settle: f64) -> f64 {
    let t = &r.trace;
    t.time
        .iter()
        .zip(&t.states)
        .zip(&t.reference)
        .filter(|((&time, _), _)| time >= settle)
        .map(|((_, x), z)| (z[0] - x[t.tracked_index[0]]).hypot(z[1] - x[t.tracked_index[1]]))
        .fold(0.0, f64::max)
}

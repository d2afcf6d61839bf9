//! The figures of one scenario of the report: paths, errors, costs, disturbances, and the
//! vessel's heading and thrusts.

use super::*;
use crate::figures::FigureError;

/// The tracking error `z_ref − z` of tracked state `i` over the run.
pub(super) fn errors(r: &RunResult, i: usize) -> Vec<(f64, f64)> {
    let t = &r.trace;
    t.time
        .iter()
        .zip(&t.states)
        .zip(&t.reference)
        .map(|((&time, x), z)| (time, z[i] - x[t.tracked_index[i]]))
        .collect()
}

/// The series of plant state `name` against time.
pub(super) fn state_series(r: &RunResult, name: &str) -> Option<Vec<(f64, f64)>> {
    let t = &r.trace;
    let i = t.state_names.iter().position(|n| n == name)?;
    Some(
        t.time
            .iter()
            .zip(&t.states)
            .map(|(&time, x)| (time, x[i]))
            .collect(),
    )
}

/// The unit of a built-in plant's state or input, for axis labels (`None` for a name the report
/// does not know).
pub(super) fn unit(name: &str) -> Option<&'static str> {
    Some(match name {
        "x" | "y" => "m",
        "theta" | "psi" => "rad",
        "v" | "u" | "vc" => "m/s",
        "w" | "r" | "wc" => "rad/s",
        "tau_u" => "N",
        "tau_r" => "N·m",
        _ => return None,
    })
}

/// The unit of the derivative of state `name` (`m/s` for a position, `m/s²` for a speed …).
pub(super) fn rate_unit(name: &str) -> Option<&'static str> {
    Some(match unit(name)? {
        "m" => "m/s",
        "rad" => "rad/s",
        "m/s" => "m/s²",
        "rad/s" => "rad/s²",
        _ => return None,
    })
}

/// `name (unit)`, or the name alone.
pub(super) fn with_unit(name: &str, unit: Option<&str>) -> String {
    match unit {
        Some(u) => format!("{name} ({u})"),
        None => name.to_string(),
    }
}

/// The points of a disturbance profile from `t0` to `t1`: the pulses as steps (a vertical jump at
/// each edge), the sines sampled finely.
pub(super) fn profile(shapes: &[&DisturbanceShape], t0: f64, t1: f64) -> Vec<(f64, f64)> {
    let value = |t: f64| shapes.iter().map(|d| d.value(t)).sum::<f64>();
    let mut times: Vec<f64> = Vec::new();
    let n = 2000;
    for k in 0..=n {
        times.push(t0 + (t1 - t0) * k as f64 / n as f64);
    }
    let mut edges = Vec::new();
    for d in shapes {
        let (start, end) = match **d {
            DisturbanceShape::Pulse { start, end, .. }
            | DisturbanceShape::Sine { start, end, .. } => (start, end),
        };
        for e in [start, end] {
            if e.is_finite() && e > t0 && e < t1 {
                edges.push(e);
            }
        }
    }
    times.extend(edges.iter().copied());
    times.sort_by(f64::total_cmp);
    times.dedup();
    let mut out = Vec::with_capacity(times.len() + edges.len());
    for t in times {
        if edges.contains(&t) {
            // The value just before the edge, then at it.
            let before = shapes
                .iter()
                .map(|d| match **d {
                    DisturbanceShape::Pulse { value, start, end } => {
                        if start < t && t <= end {
                            value
                        } else {
                            0.0
                        }
                    }
                    _ => d.value(t),
                })
                .sum::<f64>();
            out.push((t, before));
        }
        out.push((t, value(t)));
    }
    out
}

/// A zoom window over the paths after the settling time, where the paths and the reference are
/// apart the most: `[x range, y range]` around that point, or `None` when they never are apart
/// by more than a millimetre.
pub(super) fn zoom_window(results: &[RunResult], settle: f64) -> Option<[(f64, f64); 2]> {
    let mut worst: Option<(f64, f64, f64)> = None;
    for r in results {
        let t = &r.trace;
        for ((&time, x), z) in t.time.iter().zip(&t.states).zip(&t.reference) {
            if time < settle {
                continue;
            }
            let e = (z[0] - x[t.tracked_index[0]]).hypot(z[1] - x[t.tracked_index[1]]);
            if e.is_finite() && worst.is_none_or(|w| e > w.0) {
                worst = Some((e, z[0], z[1]));
            }
        }
    }
    let (e, cx, cy) = worst?;
    if e < 1e-3 {
        return None;
    }
    let half = (3.0 * e).max(0.05);
    Some([(cx - half, cx + half), (cy - half, cy + half)])
}

/// One line per controller, in its colour (by its place in the file): the points `points` gives
/// of its run (a controller it gives none for is left out).
pub(super) fn per_controller(
    results: &[RunResult],
    points: impl Fn(&RunResult) -> Option<Vec<(f64, f64)>>,
) -> Vec<Series> {
    results
        .iter()
        .enumerate()
        .filter_map(|(k, r)| {
            Some(Series {
                name: r.name.clone(),
                color: color(k),
                points: points(r)?,
                dashed: false,
            })
        })
        .collect()
}

pub(super) fn scenario_figures(
    s: &Scenario,
    results: &[RunResult],
    dir: &Path,
) -> Result<(), FigureError> {
    let Some(first) = results.first() else {
        return Ok(());
    };
    let t = &first.trace;
    let name = &s.name;
    let reference = Series {
        name: "reference".into(),
        color: figures::REFERENCE,
        points: t.reference.iter().map(|z| (z[0], z[1])).collect(),
        dashed: true,
    };
    let mut paths = per_controller(results, |r| {
        let t = &r.trace;
        Some(
            t.states
                .iter()
                .map(|x| (x[t.tracked_index[0]], x[t.tracked_index[1]]))
                .collect(),
        )
    });
    paths.push(reference);
    let stem = if name == "vessel" {
        "path"
    } else {
        "trajectories"
    };
    // Where the lag matters (a disturbance, or a long run), a zoomed second panel after settling.
    let zoom = if !s.disturbances().is_empty() {
        zoom_window(results, s.settle_time())
    } else {
        None
    };
    figures::paths(
        &dir.join(stem),
        &format!("{name}: paths over the reference"),
        ("x (m)", "y (m)"),
        &paths,
        zoom,
    )?;
    for (i, axis) in t.tracked_names.iter().enumerate().take(2) {
        let series = per_controller(results, |r| Some(errors(r, i)));
        figures::lines(
            &dir.join(format!("error_{axis}")),
            &format!("{name}: e_{axis} = {axis}_ref − {axis}"),
            "t (s)",
            &with_unit(&format!("e_{axis}"), unit(axis)),
            &series,
        )?;
    }
    let groups: Vec<(String, plotters::style::RGBColor)> = results
        .iter()
        .enumerate()
        .map(|(k, r)| (r.name.clone(), color(k)))
        .collect();
    let total: Vec<f64> = results.iter().map(|r| r.metrics.cost).collect();
    let settled: Vec<f64> = results
        .iter()
        .map(|r| r.metrics.cost_after_settle)
        .collect();
    figures::cost_bars(
        &dir.join("cost"),
        &format!("{name}: tracking cost (45), Σ ½ (e_x² + e_y²)"),
        &groups,
        ("total (m²)", &total),
        (
            &format!("for t ≥ {} s (m², log scale)", s.settle_time()),
            &settled,
        ),
    )?;
    if !s.disturbances().is_empty() {
        disturbance_figure(s, t, dir)?;
    }
    if name == "vessel" {
        vessel_figures(results, t, dir)?;
    }
    Ok(())
}

/// The disturbance profile: one panel per target, the sum of its disturbances in its unit.
fn disturbance_figure(
    s: &Scenario,
    t: &labc_core::harness::Trace,
    dir: &Path,
) -> Result<(), FigureError> {
    let name = &s.name;
    // One panel per target: the sum of its disturbances, in its own unit.
    let mut targets: Vec<DisturbanceTarget> = Vec::new();
    for d in s.disturbances() {
        if !targets.contains(&d.target) {
            targets.push(d.target);
        }
    }
    let end = t.time.last().copied().unwrap_or(0.0) + s.period();
    let panels: Vec<Panel> = targets
        .iter()
        .enumerate()
        .map(|(k, &target)| {
            let label = match target {
                DisturbanceTarget::Input(j) => {
                    let n = t.plant_input_names.get(j).map_or("?", String::as_str);
                    with_unit(&format!("δ{n}"), unit(n))
                }
                DisturbanceTarget::State(i) => {
                    let n = t.state_names.get(i).map_or("?", String::as_str);
                    with_unit(&format!("δ d{n}/dt"), rate_unit(n))
                }
            };
            let shapes: Vec<&DisturbanceShape> = s
                .disturbances()
                .iter()
                .filter(|d| d.target == target)
                .map(|d| &d.shape)
                .collect();
            Panel {
                y_label: label.clone(),
                series: vec![Series {
                    name: label,
                    color: color(k),
                    points: profile(&shapes, 0.0, end),
                    dashed: false,
                }],
            }
        })
        .collect();
    figures::panels(
        &dir.join("disturbance"),
        &format!("{name}: disturbance profile"),
        "t (s)",
        &panels,
    )?;
    Ok(())
}

/// The vessel's heading and applied forces.
fn vessel_figures(
    results: &[RunResult],
    t: &labc_core::harness::Trace,
    dir: &Path,
) -> Result<(), FigureError> {
    let heading = per_controller(results, |r| state_series(r, "psi"));
    figures::lines(
        &dir.join("heading"),
        "vessel: heading ψ",
        "t (s)",
        "ψ (rad)",
        &heading,
    )?;
    let panels: Vec<Panel> = t
        .plant_input_names
        .iter()
        .enumerate()
        .map(|(j, input)| Panel {
            y_label: with_unit(&format!("applied {input}"), unit(input)),
            series: per_controller(results, |r| {
                let t = &r.trace;
                Some(
                    t.time
                        .iter()
                        .zip(&t.applied)
                        .map(|(&time, u)| (time, u[j]))
                        .collect(),
                )
            }),
        })
        .collect();
    figures::panels(
        &dir.join("thrust"),
        "vessel: applied surge force and yaw moment",
        "t (s)",
        &panels,
    )?;
    Ok(())
}

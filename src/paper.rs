//! `labc paper`: the paper's experiments on the realistic plants, into one report folder.
//!
//! Runs the scenarios **eight** and **sine-disturbed** (C1–C8 and the dynamic-model LABC on the
//! dynamic Pioneer with its command limits) and **vessel** (the generated vessel controller and
//! line-of-sight PID guidance), the files as in `scenarios/` (built into the binary), and a
//! gain-stability map of C2. It writes, under the output folder:
//!
//! - `summary.md`: per scenario the metrics table (cost (45), the cost for `t ≥` the settling
//!   time, IAE x/y, max error, effort, saturated fraction, mean and max step time), C5's cost
//!   relative to C6–C8, and which of the paper's claims hold here, stated from the numbers;
//! - `summary.csv`: the same metrics, one row per scenario and controller;
//! - `<scenario>/<controller>.csv` (the time series) and `<scenario>/summary.{md,csv}`;
//! - figures as SVG and PNG: `<scenario>/trajectories`, `<scenario>/error_x`, `error_y`,
//!   `<scenario>/cost`, `sine-disturbed/disturbance`, `vessel/path`, `vessel/heading`,
//!   `vessel/thrust`, and `gain-map/perfect`, `gain-map/realistic` (with `gain-map.csv`).

use crate::figures::{self, color, Series};
use crate::scenario::{RunResult, Scenario};
use labc_core::harness::{simulate, DisturbanceTarget, SimConfig};
use labc_core::metrics;
use labc_core::trajectory::Planar;
use labc_core::Controller;
use labc_models::{
    DynamicPreset, PioneerKinematic, PioneerKinematicController, PioneerKinematicGains,
    COMMAND_LIMITS,
};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The paper's scenarios, as in `scenarios/`.
pub const SCENARIOS: [(&str, &str); 3] = [
    ("eight", include_str!("../scenarios/eight.toml")),
    (
        "sine-disturbed",
        include_str!("../scenarios/sine-disturbed.toml"),
    ),
    ("vessel", include_str!("../scenarios/vessel.toml")),
];

/// What `labc paper` runs.
#[derive(Clone, Debug)]
pub struct PaperOptions {
    /// The report folder.
    pub out: PathBuf,
    /// Every scenario shortened to this many seconds (for quick checks), or as in its file.
    pub duration: Option<f64>,
    /// The gain map's grid: this many gains per axis in `[0, 0.95]`.
    pub map_size: usize,
    /// A progress bar on standard error.
    pub progress: bool,
}

impl PaperOptions {
    /// The report in `out`, full length, a 20 × 20 gain map, with a progress bar.
    pub fn new(out: PathBuf) -> Self {
        PaperOptions {
            out,
            duration: None,
            map_size: 20,
            progress: true,
        }
    }
}

/// One scenario's runs.
pub struct ScenarioRuns {
    /// The scenario's name.
    pub name: String,
    /// The settling time of its "after settling" cost (s).
    pub settle_time: f64,
    /// Every controller's run, in file order.
    pub results: Vec<RunResult>,
    /// Each LABC controller's design on its own model, linearised about a line at the
    /// reference's initial speed: `(name, Ok((ρ, where the slowest mode lives, ρ on the model's
    /// flow)) or why not)`.
    pub stability: Vec<(String, DesignStability)>,
}

/// A design's spectral radius, where its slowest mode lives and its spectral radius on the
/// model's flow (the same for designs that are not Euler), or why it was not analysed.
pub type DesignStability = Result<(f64, String, Option<f64>), String>;

/// What `labc paper` found.
pub struct PaperReport {
    /// Every scenario's runs.
    pub scenarios: Vec<ScenarioRuns>,
    /// The claims, as in `summary.md`.
    pub claims: Vec<Claim>,
    /// The table printed at the end.
    pub table: String,
}

/// One of the paper's claims and whether the numbers here support it.
#[derive(Clone, Debug)]
pub struct Claim {
    /// The claim.
    pub claim: String,
    /// Whether it holds on the total cost (45).
    pub total: bool,
    /// Whether it holds on the cost after settling.
    pub settled: bool,
    /// The numbers behind it.
    pub evidence: String,
}

/// Runs everything and writes the report.
///
/// # Errors
/// A scenario that does not parse or fails, or an I/O or drawing error, with its path.
pub fn run(opts: &PaperOptions) -> Result<PaperReport, String> {
    if opts.map_size < 2 {
        return Err(format!(
            "the gain map needs at least 2 gains per axis, not {}",
            opts.map_size
        ));
    }
    let mut scenarios = Vec::new();
    let mut parsed = Vec::new();
    for (name, text) in SCENARIOS {
        let path = PathBuf::from(format!("scenarios/{name}.toml"));
        let mut s = Scenario::parse(text, &path).map_err(|e| e.to_string())?;
        if let Some(d) = opts.duration {
            s.set_duration(d).map_err(|e| e.to_string())?;
        }
        parsed.push(s);
    }
    // Every scenario is valid before anything is written.
    std::fs::create_dir_all(&opts.out).map_err(|e| format!("{}: {e}", opts.out.display()))?;
    let runs: u64 = parsed.iter().map(|s| s.controller_count() as u64).sum();
    let cells = (opts.map_size * opts.map_size * 2) as u64;
    let bar = progress(opts.progress, runs + cells);
    for mut s in parsed {
        let on_flow = s.stability_on(true);
        let stability = s
            .stability()
            .into_iter()
            .zip(on_flow)
            .map(|((name, r), (_, flow))| {
                let flow = flow.ok().map(|f| f.spectral_radius);
                let r = r.map(|r| (r.spectral_radius, r.slowest_in(), flow));
                (name, r)
            })
            .collect();
        let results = s
            .run_each(|name| {
                bar.set_message(name.to_string());
                bar.inc(1);
            })
            .map_err(|e| e.to_string())?;
        let dir = opts.out.join(&s.name);
        s.write(&results, &dir).map_err(|e| e.to_string())?;
        scenario_figures(&s, &results, &dir)?;
        scenarios.push(ScenarioRuns {
            name: s.name.clone(),
            settle_time: s.settle_time(),
            results,
            stability,
        });
    }
    bar.set_message("gain map");
    let map = gain_map(opts.map_size, opts.duration, &|| bar.inc(1));
    write_gain_map(&map, &opts.out.join("gain-map"))?;
    bar.finish_and_clear();
    let claims = claims(&scenarios);
    let md = summary_md(&scenarios, &claims, &map);
    labc_core::csv_io::write_atomic(&opts.out.join("summary.md"), md.as_bytes())
        .map_err(|e| e.0)?;
    labc_core::csv_io::write_atomic(
        &opts.out.join("summary.csv"),
        summary_csv(&scenarios).as_bytes(),
    )
    .map_err(|e| e.0)?;
    let table = console_table(&scenarios, &claims);
    Ok(PaperReport {
        scenarios,
        claims,
        table,
    })
}

fn progress(on: bool, total: u64) -> indicatif::ProgressBar {
    if !on {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total);
    if let Ok(style) = indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs · {msg}")
    {
        bar.set_style(style);
    }
    bar
}

/// The tracking error `z_ref − z` of tracked state `i` over the run.
fn errors(r: &RunResult, i: usize) -> Vec<(f64, f64)> {
    let t = &r.trace;
    t.time
        .iter()
        .zip(&t.states)
        .zip(&t.reference)
        .map(|((&time, x), z)| (time, z[i] - x[t.tracked_index[i]]))
        .collect()
}

/// The series of plant state `name` against time.
fn state_series(r: &RunResult, name: &str) -> Option<Vec<(f64, f64)>> {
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

fn scenario_figures(s: &Scenario, results: &[RunResult], dir: &Path) -> Result<(), String> {
    let Some(first) = results.first() else {
        return Ok(());
    };
    let t = &first.trace;
    let name = &s.name;
    let reference = Series {
        name: "reference".into(),
        color: plotters::style::BLACK,
        points: t.reference.iter().map(|z| (z[0], z[1])).collect(),
        dashed: true,
    };
    let paths: Vec<Series> = results
        .iter()
        .enumerate()
        .map(|(k, r)| Series {
            name: r.name.clone(),
            color: color(k),
            points: r
                .trace
                .states
                .iter()
                .map(|x| (x[r.trace.tracked_index[0]], x[r.trace.tracked_index[1]]))
                .collect(),
            dashed: false,
        })
        .chain(std::iter::once(reference))
        .collect();
    let stem = if name == "vessel" {
        "path"
    } else {
        "trajectories"
    };
    figures::lines(
        &dir.join(stem),
        &format!("{name}: paths over the reference"),
        "x (m)",
        "y (m)",
        &paths,
        true,
    )?;
    for (i, axis) in ["x", "y"].iter().enumerate() {
        let series: Vec<Series> = results
            .iter()
            .enumerate()
            .map(|(k, r)| Series {
                name: r.name.clone(),
                color: color(k),
                points: errors(r, i),
                dashed: false,
            })
            .collect();
        figures::lines(
            &dir.join(format!("error_{axis}")),
            &format!("{name}: e_{axis} = {axis}_ref − {axis}"),
            "t (s)",
            &format!("e_{axis} (m)"),
            &series,
            false,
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
    let settle_label = format!("cost for t ≥ {} s", s.settle_time());
    figures::bars(
        &dir.join("cost"),
        &format!("{name}: tracking cost (45), Σ ½ (e_x² + e_y²)"),
        "cost (m²)",
        &groups,
        &[("total cost (45)", total), (settle_label.as_str(), settled)],
    )?;
    if !s.disturbances().is_empty() {
        // One series per target: the sum of its disturbances.
        let mut targets: Vec<DisturbanceTarget> = Vec::new();
        for d in s.disturbances() {
            if !targets.contains(&d.target) {
                targets.push(d.target);
            }
        }
        let series: Vec<Series> = targets
            .iter()
            .enumerate()
            .map(|(k, &target)| {
                let name = match target {
                    DisturbanceTarget::Input(j) => format!(
                        "on the command {}",
                        t.plant_input_names.get(j).map_or("?", String::as_str)
                    ),
                    DisturbanceTarget::State(i) => format!(
                        "on d{}/dt",
                        t.state_names.get(i).map_or("?", String::as_str)
                    ),
                };
                let points = t
                    .time
                    .iter()
                    .map(|&time| {
                        let v: f64 = s
                            .disturbances()
                            .iter()
                            .filter(|d| d.target == target)
                            .map(|d| d.shape.value(time))
                            .sum();
                        (time, v)
                    })
                    .collect();
                Series {
                    name,
                    color: color(k),
                    points,
                    dashed: false,
                }
            })
            .collect();
        figures::lines(
            &dir.join("disturbance"),
            &format!("{name}: disturbance profile"),
            "t (s)",
            "disturbance (input or state-rate units)",
            &series,
            false,
        )?;
    }
    if name == "vessel" {
        let heading: Vec<Series> = results
            .iter()
            .enumerate()
            .filter_map(|(k, r)| {
                Some(Series {
                    name: r.name.clone(),
                    color: color(k),
                    points: state_series(r, "psi")?,
                    dashed: false,
                })
            })
            .collect();
        figures::lines(
            &dir.join("heading"),
            "vessel: heading ψ",
            "t (s)",
            "ψ (rad)",
            &heading,
            false,
        )?;
        let mut thrust = Vec::new();
        for (k, r) in results.iter().enumerate() {
            for (j, input) in r.trace.plant_input_names.iter().enumerate() {
                thrust.push(Series {
                    name: format!("{} {input}", r.name),
                    color: color(2 * k + j),
                    points: r
                        .trace
                        .time
                        .iter()
                        .zip(&r.trace.applied)
                        .map(|(&time, u)| (time, u[j]))
                        .collect(),
                    dashed: j == 1,
                });
            }
        }
        figures::lines(
            &dir.join("thrust"),
            "vessel: applied surge force τ_u (N) and yaw moment τ_r (N·m)",
            "t (s)",
            "τ_u (N), τ_r (N·m)",
            &thrust,
            false,
        )?;
    }
    Ok(())
}

/// The gain-stability map of C2: per (tracked gain, sacrificed gain) the cost of a run, or
/// `None` where it diverged or failed.
pub struct GainMap {
    /// The gains of each axis.
    pub gains: Vec<f64>,
    /// On the perfect model: `cost[sacrificed][tracked]`.
    pub perfect: Vec<Vec<Option<f64>>>,
    /// On the realistic plant.
    pub realistic: Vec<Vec<Option<f64>>>,
}

/// Whether a run of the map converged: the last position error below 5 cm, every state finite.
const CONVERGED: f64 = 0.05;

/// C2 with tracked gain `kt` (x, y) and heading gain `ks` (θ) from 2.2 m off a straight line
/// (`y = 0` at 0.2 m/s) for `duration` seconds (30 by default): on its **perfect model**, the
/// Euler map `x_n+1 = x_n + T f(x_n, u_n)` its design assumes (not the continuous unicycle: on
/// that, integrated exactly, the loop differs), unlimited; or on the **realistic plant**, the
/// dynamic Pioneer with its command limits in the harness. The cost (45), or `None` if it
/// diverged, failed or ended more than 5 cm off.
pub fn gain_run(kt: f64, ks: f64, realistic: bool, duration: f64) -> Option<f64> {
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
        return (error < CONVERGED).then_some(cost);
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
    if e.is_nan() || e >= CONVERGED {
        return None;
    }
    Some(metrics::compute(&trace, 0.1, 0.0).cost)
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
    let grid = |realistic: bool| -> Vec<Vec<Option<f64>>> {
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

fn write_gain_map(map: &GainMap, dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut csv = String::from("plant,tracked_gain,heading_gain,converged,cost\n");
    for (plant, grid) in [("perfect", &map.perfect), ("realistic", &map.realistic)] {
        for (j, row) in grid.iter().enumerate() {
            for (i, c) in row.iter().enumerate() {
                let (kt, ks) = (map.gains[i], map.gains[j]);
                match c {
                    Some(c) => writeln!(csv, "{plant},{kt},{ks},true,{c:?}"),
                    None => writeln!(csv, "{plant},{kt},{ks},false,"),
                }
                .expect("a String");
            }
        }
        figures::heat_map(
            &dir.join(plant),
            &format!(
                "C2 2.2 m off a line, {}: log cost (45), black = diverged",
                if plant == "perfect" {
                    "perfect Euler model"
                } else {
                    "realistic plant (dynamic, limited)"
                }
            ),
            ("tracked gain k (x, y)", "heading gain k (θ)"),
            &map.gains,
            &map.gains,
            grid,
        )?;
    }
    labc_core::csv_io::write_atomic(&dir.join("gain-map.csv"), csv.as_bytes()).map_err(|e| e.0)
}

fn find<'a>(s: &'a ScenarioRuns, name: &str) -> Option<&'a RunResult> {
    s.results.iter().find(|r| r.name == name)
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

/// The paper's claims, checked against the runs.
pub fn claims(scenarios: &[ScenarioRuns]) -> Vec<Claim> {
    let mut out = Vec::new();
    let by_name = |n: &str| scenarios.iter().find(|s| s.name == n);
    // 1. Every controller reaches and follows the references.
    let mut worst = Vec::new();
    let mut all = true;
    for s in scenarios.iter().filter(|s| s.name != "vessel") {
        for r in &s.results {
            let e = settled_max_error(r, s.settle_time);
            all &= e < 0.1;
            worst.push(format!("{} {}: {:.3} m", s.name, r.name, e));
        }
    }
    out.push(Claim {
        claim: "every controller reaches and follows the references (position error below 0.1 m after the settling time)".into(),
        total: all,
        settled: all,
        evidence: format!("largest error after settling: {}", worst.join("; ")),
    });
    let rank = |s: &ScenarioRuns, key: fn(&RunResult) -> f64| -> Vec<(String, f64)> {
        let mut v: Vec<(String, f64)> = s
            .results
            .iter()
            .filter(|r| r.name.starts_with('C'))
            .map(|r| (r.name.clone(), key(r)))
            .collect();
        v.sort_by(|a, b| a.1.total_cmp(&b.1));
        v
    };
    // The ranking as text, `C4 9.801 < C3 9.807 < …`.
    let list = |s: &ScenarioRuns, key: fn(&RunResult) -> f64| {
        rank(s, key)
            .iter()
            .map(|(n, v)| format!("{n} {v:.3}"))
            .collect::<Vec<_>>()
            .join(" < ")
    };
    let total = |r: &RunResult| r.metrics.cost;
    let settled = |r: &RunResult| r.metrics.cost_after_settle;
    if let Some(eight) = by_name("eight") {
        let best = |key| {
            rank(eight, key)
                .first()
                .map(|b| b.0 == "C5")
                .unwrap_or(false)
        };
        let rel = |key: fn(&RunResult) -> f64| -> String {
            let c5 = find(eight, "C5").map(key);
            ["C6", "C7", "C8"]
                .iter()
                .filter_map(|n| Some((n, find(eight, n).map(key)?)))
                .map(|(n, v)| match c5 {
                    Some(c5) => format!("{n} {:+.1} %", 100.0 * (c5 - v) / v),
                    None => format!("{n} (no C5)"),
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        out.push(Claim {
            claim: "on the eight, C5 has the lowest tracking cost, up to 25 % below C6–C8".into(),
            total: best(total),
            settled: best(settled),
            evidence: format!(
                "total: {}; C5 against C6–C8: {}. After settling: {}; C5 against C6–C8: {}",
                list(eight, total),
                rel(total),
                list(eight, settled),
                rel(settled)
            ),
        });
    }
    if let Some(sine) = by_name("sine-disturbed") {
        let top2 = |key| {
            let r = rank(sine, key);
            let top: Vec<&str> = r.iter().take(2).map(|x| x.0.as_str()).collect();
            top.contains(&"C4") && top.contains(&"C5")
        };
        let beat = |key: fn(&RunResult) -> f64| {
            let labc = ["C1", "C2", "C3", "C4", "C5"]
                .iter()
                .filter_map(|n| find(sine, n).map(key))
                .fold(f64::NEG_INFINITY, f64::max);
            let lit = ["C6", "C7", "C8"]
                .iter()
                .filter_map(|n| find(sine, n).map(key))
                .fold(f64::INFINITY, f64::min);
            labc < lit
        };
        out.push(Claim {
            claim: "under disturbances (sine-disturbed), C4 and C5 track best".into(),
            total: top2(total),
            settled: top2(settled),
            evidence: format!(
                "total: {}; after settling: {}",
                list(sine, total),
                list(sine, settled)
            ),
        });
        out.push(Claim {
            claim: "under disturbances, every one of C1–C5 beats every one of C6–C8".into(),
            total: beat(total),
            settled: beat(settled),
            evidence:
                "the largest cost of C1–C5 against the smallest of C6–C8, in the ranking above"
                    .into(),
        });
    }
    out
}

fn yes(b: bool) -> &'static str {
    if b {
        "holds"
    } else {
        "does not hold"
    }
}

fn summary_md(scenarios: &[ScenarioRuns], claims: &[Claim], map: &GainMap) -> String {
    let mut s = String::from(
        "# labc paper: the paper's experiments on the realistic plants\n\n\
         Robot scenarios: the true plant is the dynamic Pioneer 3-DX (with laser) with its command \
         limits |V| ≤ 0.75 m/s, |W| ≤ 1.745 rad/s, integrated by RK4 with 10 substeps per period, \
         T = 0.1 s, starting at rest at the origin. The cost (45) is Σ ½ (e_x² + e_y²) over the \
         samples; the total is dominated by the first seconds from the 1.4 m initial error, where \
         every controller is limited by the speed saturation, so the cost after settling is shown \
         beside it. Each scenario's folder holds its time series, its own summary and its figures.\n\n",
    );
    s.push_str("## The paper's claims here\n\n| claim | on the total cost | after settling |\n|---|---|---|\n");
    for c in claims {
        writeln!(s, "| {} | {} | {} |", c.claim, yes(c.total), yes(c.settled)).expect("a String");
    }
    s.push('\n');
    for c in claims {
        writeln!(s, "- {}: {}", c.claim, c.evidence).expect("a String");
    }
    for sc in scenarios {
        writeln!(s, "\n## {}\n", sc.name).expect("a String");
        let names = sc
            .results
            .first()
            .map(|r| r.trace.tracked_names.clone())
            .unwrap_or_default();
        write!(
            s,
            "| controller | cost (45) | cost t ≥ {} s |",
            sc.settle_time
        )
        .expect("a String");
        for n in &names {
            write!(s, " IAE {n} (m·s) |").expect("a String");
        }
        s.push_str(" max error (m) | effort | saturated | mean step (µs) | max step (µs) |\n|---|");
        for _ in 0..(names.len() + 7) {
            s.push_str("---:|");
        }
        s.push('\n');
        for r in &sc.results {
            let m = &r.metrics;
            write!(
                s,
                "| {} | {:.4} | {:.4} |",
                r.name, m.cost, m.cost_after_settle
            )
            .expect("a String");
            for v in &m.iae {
                write!(s, " {v:.3} |").expect("a String");
            }
            writeln!(
                s,
                " {:.3} | {:.4} | {:.1} % | {:.2} | {:.2} |",
                m.max_error,
                m.effort,
                100.0 * m.saturated_fraction,
                m.mean_step_seconds * 1e6,
                m.max_step_seconds * 1e6
            )
            .expect("a String");
        }
        if let Some(c5) = find(sc, "C5") {
            let rel: Vec<String> = ["C6", "C7", "C8"]
                .iter()
                .filter_map(|n| find(sc, n).map(|r| (n, r)))
                .map(|(n, r)| {
                    format!(
                        "{n}: {:+.1} % total, {:+.1} % after settling",
                        100.0 * (c5.metrics.cost - r.metrics.cost) / r.metrics.cost,
                        100.0 * (c5.metrics.cost_after_settle - r.metrics.cost_after_settle)
                            / r.metrics.cost_after_settle
                    )
                })
                .collect();
            if !rel.is_empty() {
                writeln!(s, "\nC5's cost relative to {}.", rel.join("; ")).expect("a String");
            }
        }
        let figs = if sc.name == "vessel" {
            "path, error_x, error_y, cost, disturbance, heading, thrust"
        } else if sc.name == "sine-disturbed" {
            "trajectories, error_x, error_y, cost, disturbance"
        } else {
            "trajectories, error_x, error_y, cost"
        };
        writeln!(s, "\nFigures (`{}/`, SVG and PNG): {figs}.", sc.name).expect("a String");
        let stem = if sc.name == "vessel" {
            "path"
        } else {
            "trajectories"
        };
        writeln!(s, "\n![{}]({}/{stem}.png)", sc.name, sc.name).expect("a String");
    }
    s.push_str("\n## Gain-stability map of C2\n\n");
    let count = |g: &Vec<Vec<Option<f64>>>| g.iter().flatten().filter(|c| c.is_some()).count();
    let total = map.gains.len() * map.gains.len();
    let below = |g: &Vec<Vec<Option<f64>>>| {
        let (mut ok, mut n) = (0, 0);
        for (j, row) in g.iter().enumerate() {
            for (i, c) in row.iter().enumerate() {
                if map.gains[j] <= map.gains[i] + 1e-12 {
                    n += 1;
                    ok += usize::from(c.is_some());
                }
            }
        }
        (ok, n)
    };
    let (pb, pn) = below(&map.perfect);
    let (rb, rn) = below(&map.realistic);
    writeln!(
        s,
        "C2 from 2.2 m off a straight line at 0.2 m/s, 30 s, gains in [0, 0.95] (x = y = tracked, θ = heading); a run converges when its last position error is below 5 cm. The perfect model is the Euler map the design assumes; the realistic plant the dynamic robot with its limits in the harness. Perfect model: {} of {total} converge, {pb} of the {pn} with heading gain ≤ tracked gain. Realistic plant: {} of {total}, {rb} of {rn}. `labc tune` searches inside heading gain ≤ tracked gain.\n\n![perfect](gain-map/perfect.png)\n![realistic](gain-map/realistic.png)",
        count(&map.perfect),
        count(&map.realistic)
    )
    .expect("a String");
    s.push_str("\n\n## Stability of the LABC designs on their own models\n\nEach LABC controller's closed loop on its own design model (the Euler map for an Euler design, the model's flow with the command held otherwise), at the scenario's gains, linearised about a straight line at the reference's initial speed (`labc check` gives the details). ρ is the spectral radius: below 1 a small error decays by about ρ per sample, above 1 it grows. For the Euler designs, ρ on the model's flow (`labc check --flow`) says how the design fares on the continuous plant its Euler map approximates. The realistic plants' limits bound an unstable loop; its commands then saturate.\n\n| scenario | controller | ρ | verdict | slowest mode in | ρ on the flow |\n|---|---|---:|---|---|---:|\n");
    for sc in scenarios {
        for (name, r) in &sc.stability {
            match r {
                Ok((rho, at, flow)) => writeln!(
                    s,
                    "| {} | {name} | {rho:.4} | {} | {at} | {} |",
                    sc.name,
                    labc_codegen::stability::Verdict::of(*rho).name(),
                    flow.map_or("–".to_string(), |f| format!("{f:.4}"))
                ),
                Err(e) => writeln!(s, "| {} | {name} | – | not analysed: {e} | | |", sc.name),
            }
            .expect("a String");
        }
    }
    s
}

fn summary_csv(scenarios: &[ScenarioRuns]) -> String {
    let mut s = String::from(
        "scenario,controller,cost,cost_after_settle,iae_x,iae_y,max_error,effort,saturated_fraction,mean_step_us,max_step_us\n",
    );
    for sc in scenarios {
        for r in &sc.results {
            let m = &r.metrics;
            writeln!(
                s,
                "{},{},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
                sc.name,
                r.name,
                m.cost,
                m.cost_after_settle,
                m.iae.first().copied().unwrap_or(f64::NAN),
                m.iae.get(1).copied().unwrap_or(f64::NAN),
                m.max_error,
                m.effort,
                m.saturated_fraction,
                m.mean_step_seconds * 1e6,
                m.max_step_seconds * 1e6
            )
            .expect("a String");
        }
    }
    s
}

fn console_table(scenarios: &[ScenarioRuns], claims: &[Claim]) -> String {
    let mut s = String::new();
    for sc in scenarios {
        writeln!(s, "{}", sc.name).expect("a String");
        for r in &sc.results {
            writeln!(
                s,
                "  {:<13} cost (45) {:>12.4}   t ≥ {:>3} s {:>10.4}   max error {:.3} m",
                r.name,
                r.metrics.cost,
                sc.settle_time,
                r.metrics.cost_after_settle,
                r.metrics.max_error
            )
            .expect("a String");
        }
    }
    s.push_str("claims (total / after settling):\n");
    for c in claims {
        writeln!(s, "  {} / {}: {}", yes(c.total), yes(c.settled), c.claim).expect("a String");
    }
    s
}

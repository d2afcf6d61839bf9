//! `labc paper`: the paper's experiments on the realistic plants, into one report folder.
//!
//! Runs the scenarios **eight** and **sine-disturbed** (C1–C8, the dynamic-model LABC and its
//! predictive cascade on the dynamic Pioneer with its command limits) and **vessel** (the
//! generated vessel controller, its predictive cascade and line-of-sight PID guidance), the
//! files as in `scenarios/` (built into the binary), and a gain-stability map of C2.
//!
//! Every scenario is run once as it is (the **nominal** run: the figures and the time series)
//! and [`PaperOptions::runs`] times more with the seeded perturbations of `labc sweep`
//! ([`crate::sweep::draw`], spread [`PaperOptions::spread`]: the true plant's parameters ×[1 ±
//! 5 %], the initial position ±5 cm and heading ±0.05 rad, each disturbance's size ×[1 ± 5 %]
//! and its phase). The tables give each measure's median over the perturbed runs with its 5–95 %
//! range, printed to the digits that range supports ([`Spread::show`]); the paper's claims are
//! judged on them, and a ranking whose ranges overlap is a tie ([`Outcome::Tie`]).
//!
//! It writes, under the output folder:
//!
//! - `summary.md`: the claims, then per scenario the table of cost (45), cost after the
//!   settling time, largest error after settling, ρ of a LABC design on its own model,
//!   saturated fraction (whole run and after settling), effort and chatter index
//!   ([`labc_core::metrics`]), C5's cost relative to C6–C8, and the stability of every LABC
//!   design;
//! - `summary.csv`: the same measures, one row per scenario and controller: the nominal run's
//!   value, the median and the 5th and 95th percentiles of each;
//! - `<scenario>/<controller>.csv` (the nominal time series) and `<scenario>/summary.{md,csv}`;
//! - figures as SVG and PNG: `<scenario>/trajectories` (`vessel/path`), `<scenario>/error_x`,
//!   `error_y`, `<scenario>/cost`, `<scenario>/disturbance`, `vessel/heading`, `vessel/thrust`,
//!   and `gain-map/perfect`, `gain-map/realistic` (with `gain-map.csv`).

use crate::figures::{self, color, Panel, Series};
use crate::scenario::{RunResult, Scenario};
use crate::sweep::{run_draws, SweepOptions};
use labc_core::harness::{simulate, DisturbanceShape, DisturbanceTarget, SimConfig};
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
    /// Perturbed runs of each scenario (at least 1).
    pub runs: usize,
    /// Half-width of the perturbations (`labc sweep`'s spread).
    pub spread: f64,
    /// The perturbations' seed.
    pub seed: u64,
}

impl PaperOptions {
    /// The report in `out`, full length, a 20 × 20 gain map, with a progress bar, 32 perturbed
    /// runs of spread 0.05 and seed 1.
    pub fn new(out: PathBuf) -> Self {
        PaperOptions {
            out,
            duration: None,
            map_size: 20,
            progress: true,
            runs: 32,
            spread: 0.05,
            seed: 1,
        }
    }
}

/// One perturbed run's measures of one controller.
#[derive(Clone, Debug, PartialEq)]
pub struct Measures {
    /// Cost (45).
    pub cost: f64,
    /// Cost (45) for `t ≥` the settling time.
    pub settled_cost: f64,
    /// The largest position error for `t ≥` the settling time (m).
    pub settled_error: f64,
    /// Fraction of the samples saturated.
    pub saturated: f64,
    /// The same after settling.
    pub saturated_after: f64,
    /// Control effort `Σ ‖u_n − u_n−1‖²`.
    pub effort: f64,
    /// Chatter index after settling.
    pub chatter: f64,
    /// Per plant input, the fraction of the samples after settling at which it sits at its
    /// limit.
    pub saturated_inputs: Vec<f64>,
    /// Whether the run is lost ([`crate::sweep::lost`]: it ended more than 1 m off).
    pub lost: bool,
}

impl Measures {
    /// The measures of a run.
    pub fn of(r: &RunResult, settle: f64) -> Self {
        let m = &r.metrics;
        Measures {
            cost: m.cost,
            settled_cost: m.cost_after_settle,
            settled_error: settled_max_error(r, settle),
            saturated: m.saturated_fraction,
            saturated_after: m.saturated_after_settle,
            effort: m.effort,
            chatter: m.chatter,
            saturated_inputs: m.saturated_inputs_after_settle.clone(),
            lost: crate::sweep::lost(r),
        }
    }

    /// Every measure `+∞`: a run that failed counts as the worst.
    fn failed(inputs: usize) -> Measures {
        Measures {
            cost: f64::INFINITY,
            settled_cost: f64::INFINITY,
            settled_error: f64::INFINITY,
            saturated: f64::INFINITY,
            saturated_after: f64::INFINITY,
            effort: f64::INFINITY,
            chatter: f64::INFINITY,
            saturated_inputs: vec![f64::INFINITY; inputs],
            lost: true,
        }
    }
}

/// A measure's median over the perturbed runs and its 5–95 % range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    /// The median.
    pub median: f64,
    /// The 5th percentile.
    pub low: f64,
    /// The 95th percentile.
    pub high: f64,
}

impl Spread {
    /// The spread of `values` (nearest-rank percentiles; `+∞` for failed runs sorts last). All
    /// `NaN` for no values.
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Spread {
                median: f64::NAN,
                low: f64::NAN,
                high: f64::NAN,
            };
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
        Spread {
            median: q(0.5),
            low: q(0.05),
            high: q(0.95),
        }
    }

    /// Whether this is clearly below `other`: its 95th percentile under the other's 5th.
    pub fn beats(&self, other: &Spread) -> bool {
        self.high < other.low
    }

    /// Decimals the range supports: the last digit printed is that of the leading digit of the
    /// range's half width; four significant digits when there is no spread.
    fn decimals(&self) -> usize {
        let half = 0.5 * (self.high - self.low);
        let lead = |v: f64| -(v.abs() * (1.0 + 1e-9)).log10().floor();
        let d = if half > 0.0 && half.is_finite() {
            lead(half)
        } else if self.median != 0.0 && self.median.is_finite() {
            lead(self.median) + 3.0
        } else {
            0.0
        };
        d.clamp(0.0, 12.0) as usize
    }

    /// `median (low–high)` with the digits the range supports (the range left out when there is
    /// none), `scale` times each value (100 for percentages).
    pub fn show(&self, scale: f64) -> String {
        let s = Spread {
            median: scale * self.median,
            low: scale * self.low,
            high: scale * self.high,
        };
        if !s.median.is_finite() {
            return "failed".into();
        }
        let d = s.decimals();
        let f = |v: f64| {
            if v.is_finite() {
                let t = format!("{v:.d$}");
                // No "-0.0".
                if t.trim_start_matches('-')
                    .chars()
                    .all(|c| c == '0' || c == '.')
                {
                    t.trim_start_matches('-').to_string()
                } else {
                    t
                }
            } else {
                "∞".into()
            }
        };
        if s.high > s.low {
            format!("{} ({}–{})", f(s.median), f(s.low), f(s.high))
        } else {
            f(s.median)
        }
    }
}

/// One controller's perturbed runs.
#[derive(Clone, Debug)]
pub struct Perturbed {
    /// The controller.
    pub name: String,
    /// Each run's measures (every one `+∞` for a run that failed).
    pub runs: Vec<Measures>,
    /// Runs that failed (the controller erred or the plant diverged).
    pub failed: usize,
}

impl Perturbed {
    /// Runs lost: failed, or ended more than [`crate::sweep::LOST_DISTANCE`] off the reference
    /// (what `labc sweep` counts as failed).
    pub fn lost(&self) -> usize {
        self.runs.iter().filter(|m| m.lost).count()
    }
}

impl Perturbed {
    /// The spread of one measure.
    pub fn spread(&self, measure: impl Fn(&Measures) -> f64) -> Spread {
        Spread::of(&self.runs.iter().map(measure).collect::<Vec<_>>())
    }
}

/// One scenario's runs.
pub struct ScenarioRuns {
    /// The scenario's name.
    pub name: String,
    /// The settling time of its "after settling" measures (s).
    pub settle_time: f64,
    /// Every controller's nominal run, in file order.
    pub results: Vec<RunResult>,
    /// Every controller's perturbed runs, in file order.
    pub perturbed: Vec<Perturbed>,
    /// Each LABC controller's design on its own model, linearised about a line at the
    /// reference's initial speed: `(name, Ok((ρ, where the slowest mode lives, ρ on the model's
    /// flow)) or why not)`.
    pub stability: Vec<(String, DesignStability)>,
}

impl ScenarioRuns {
    fn perturbed(&self, name: &str) -> Option<&Perturbed> {
        self.perturbed.iter().find(|p| p.name == name)
    }

    /// ρ of controller `name`'s design on its own model, when it is a LABC design analysed.
    pub fn rho(&self, name: &str) -> Option<f64> {
        self.stability
            .iter()
            .find(|(n, _)| n == name)
            .and_then(|(_, r)| r.as_ref().ok())
            .map(|r| r.0)
    }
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

/// Whether the numbers support a claim.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// It holds beyond the spread of the perturbed runs.
    Holds,
    /// It fails beyond the spread.
    DoesNotHold,
    /// The ranges of what it compares overlap: the runs do not decide it.
    Tie,
}

impl Outcome {
    /// `holds`, `does not hold` or `tie (ranges overlap)`.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Holds => "holds",
            Outcome::DoesNotHold => "does not hold",
            Outcome::Tie => "tie (ranges overlap)",
        }
    }
}

/// One of the paper's claims and whether the numbers here support it.
#[derive(Clone, Debug)]
pub struct Claim {
    /// The claim.
    pub claim: String,
    /// On the total cost (45).
    pub total: Outcome,
    /// On the cost after settling.
    pub settled: Outcome,
    /// The numbers behind it.
    pub evidence: String,
}

/// Most perturbed runs of each scenario the report makes: it keeps every run's measures (a few
/// hundred bytes per controller) for their spreads.
pub const MAX_RUNS: usize = 1_000_000;

/// Runs everything and writes the report.
///
/// # Errors
/// A scenario that does not parse or fails, bad options, or an I/O or drawing error, with its
/// path.
pub fn run(opts: &PaperOptions) -> Result<PaperReport, String> {
    if opts.map_size < 2 {
        return Err(format!(
            "the gain map needs at least 2 gains per axis, not {}",
            opts.map_size
        ));
    }
    if !(1..=MAX_RUNS).contains(&opts.runs) {
        return Err(format!(
            "--runs {}: the report needs from 1 to {MAX_RUNS} perturbed runs of each scenario",
            opts.runs
        ));
    }
    if !(0.0..1.0).contains(&opts.spread) {
        return Err(format!("spread {} must lie in [0, 1)", opts.spread));
    }
    let mut scenarios = Vec::new();
    let mut parsed = Vec::new();
    for (name, text) in SCENARIOS {
        let path = PathBuf::from(format!("scenarios/{name}.toml"));
        let mut s = Scenario::parse(text, &path).map_err(|e| e.to_string())?;
        if let Some(d) = opts.duration {
            s.set_duration(d).map_err(|e| e.to_string())?;
        }
        parsed.push((s, text, path));
    }
    // Every scenario is valid before anything is written.
    std::fs::create_dir_all(&opts.out).map_err(|e| format!("{}: {e}", opts.out.display()))?;
    let runs: u64 = parsed
        .iter()
        .map(|s| s.0.controller_count() as u64 + opts.runs as u64)
        .sum();
    let cells = (opts.map_size * opts.map_size * 2) as u64;
    let bar = progress(opts.progress, runs + cells);
    for (mut s, text, path) in parsed {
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
        bar.set_message(format!("{}: perturbed runs", s.name));
        let settle = s.settle_time();
        let draws = SweepOptions {
            runs: opts.runs,
            spread: opts.spread,
            seed: opts.seed,
            duration: opts.duration,
        };
        let (names, per_draw) =
            run_draws(text, &path, &draws, &|r| Measures::of(r, settle), &|| {
                bar.inc(1)
            })?;
        let inputs = results.first().map_or(0, |r| r.trace.limits.len());
        let perturbed = names
            .into_iter()
            .enumerate()
            .map(|(i, name)| {
                let runs: Vec<Measures> = per_draw
                    .iter()
                    .map(|d| d[i].clone().unwrap_or_else(|| Measures::failed(inputs)))
                    .collect();
                let failed = per_draw.iter().filter(|d| d[i].is_none()).count();
                Perturbed { name, runs, failed }
            })
            .collect();
        let dir = opts.out.join(&s.name);
        s.write(&results, &dir).map_err(|e| e.to_string())?;
        scenario_figures(&s, &results, &dir)?;
        scenarios.push(ScenarioRuns {
            name: s.name.clone(),
            settle_time: settle,
            results,
            perturbed,
            stability,
        });
    }
    bar.set_message("gain map");
    let map = gain_map(opts.map_size, opts.duration, &|| bar.inc(1));
    write_gain_map(&map, &opts.out.join("gain-map"))?;
    bar.finish_and_clear();
    let claims = claims(&scenarios);
    let md = summary_md(&scenarios, &claims, &map, opts);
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

/// The unit of a built-in plant's state or input, for axis labels (`None` for a name the report
/// does not know).
fn unit(name: &str) -> Option<&'static str> {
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
fn rate_unit(name: &str) -> Option<&'static str> {
    Some(match unit(name)? {
        "m" => "m/s",
        "rad" => "rad/s",
        "m/s" => "m/s²",
        "rad/s" => "rad/s²",
        _ => return None,
    })
}

/// `name (unit)`, or the name alone.
fn with_unit(name: &str, unit: Option<&str>) -> String {
    match unit {
        Some(u) => format!("{name} ({u})"),
        None => name.to_string(),
    }
}

/// The points of a disturbance profile from `t0` to `t1`: the pulses as steps (a vertical jump at
/// each edge), the sines sampled finely.
fn profile(shapes: &[&DisturbanceShape], t0: f64, t1: f64) -> Vec<(f64, f64)> {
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
fn zoom_window(results: &[RunResult], settle: f64) -> Option<[(f64, f64); 2]> {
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
fn per_controller(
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

fn scenario_figures(s: &Scenario, results: &[RunResult], dir: &Path) -> Result<(), String> {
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
    }
    if name == "vessel" {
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
    }
    Ok(())
}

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
const CONVERGED: f64 = 0.05;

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

fn write_gain_map(map: &GainMap, dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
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
    labc_core::csv_io::write_atomic(&dir.join("gain-map.csv"), csv.as_bytes()).map_err(|e| e.0)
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

/// The paper's controllers C1–C8 of a scenario, with one measure's spread each.
fn paper_controllers(s: &ScenarioRuns, key: fn(&Measures) -> f64) -> Vec<(String, Spread)> {
    s.perturbed
        .iter()
        .filter(|p| is_paper_controller(&p.name))
        .map(|p| (p.name.clone(), p.spread(key)))
        .collect()
}

/// C1 … C8.
fn is_paper_controller(name: &str) -> bool {
    let b = name.as_bytes();
    b.len() == 2 && b[0] == b'C' && (b'1'..=b'8').contains(&b[1])
}

/// The ranking by median, as text: `C4 9.80 (9.79–9.81) < C3 … ≈ C7 …`, `<` where the one
/// before is clearly below (its range under the next one's), `≈` where the ranges overlap.
/// `mark` gives what to say after a name (a design not stable on its own model).
fn ranking(mut v: Vec<(String, Spread)>, mark: impl Fn(&str) -> Option<String>) -> String {
    v.sort_by(|a, b| a.1.median.total_cmp(&b.1.median));
    let mut s = String::new();
    for (i, (n, sp)) in v.iter().enumerate() {
        if i > 0 {
            s.push_str(if v[i - 1].1.beats(sp) { " < " } else { " ≈ " });
        }
        match mark(n) {
            Some(m) => write!(s, "{n} ({m}) {}", sp.show(1.0)),
            None => write!(s, "{n} {}", sp.show(1.0)),
        }
        .expect("a String");
    }
    s
}

/// What a ranking says of a LABC design of `s` that is not stable on its own model: `unstable
/// on its own model, ρ 3.63` (a cost it wins is no reason to ship it); `None` for a stable
/// design and for controllers that are not LABC designs.
fn stability_mark(s: &ScenarioRuns, name: &str) -> Option<String> {
    let rho = s.rho(name)?;
    match labc_codegen::stability::Verdict::of(rho) {
        labc_codegen::stability::Verdict::Stable => None,
        v => Some(format!("{} on its own model, ρ {rho:.2}", v.name())),
    }
}

/// Whether every one of `better` beats every one of `worse`: holds when each clearly does, fails
/// when one of `worse` clearly beats one of `better`, a tie otherwise.
fn all_beat(better: &[&Spread], worse: &[&Spread]) -> Outcome {
    if better.is_empty() || worse.is_empty() {
        return Outcome::Tie;
    }
    if better.iter().all(|b| worse.iter().all(|w| b.beats(w))) {
        Outcome::Holds
    } else if worse.iter().any(|w| better.iter().any(|b| w.beats(b))) {
        Outcome::DoesNotHold
    } else {
        Outcome::Tie
    }
}

/// The paper's claims, judged on the perturbed runs' spreads.
pub fn claims(scenarios: &[ScenarioRuns]) -> Vec<Claim> {
    let mut out = Vec::new();
    let by_name = |n: &str| scenarios.iter().find(|s| s.name == n);
    // 1. Every controller reaches and follows the references.
    let mut worst = Vec::new();
    let mut above = 0usize;
    let mut unsure = 0usize;
    for s in scenarios.iter().filter(|s| s.name != "vessel") {
        for p in s.perturbed.iter().filter(|p| is_paper_controller(&p.name)) {
            let e = p.spread(|m| m.settled_error);
            if e.low >= 0.1 {
                above += 1;
            } else if e.high >= 0.1 {
                unsure += 1;
            }
            worst.push(format!("{} {}: {} m", s.name, p.name, e.show(1.0)));
        }
    }
    let follow = if above > 0 {
        Outcome::DoesNotHold
    } else if unsure > 0 {
        Outcome::Tie
    } else {
        Outcome::Holds
    };
    out.push(Claim {
        claim: "every controller reaches and follows the references (position error below 0.1 m after the settling time)".into(),
        total: follow,
        settled: follow,
        evidence: format!("largest error after settling: {}", worst.join("; ")),
    });
    let total = |m: &Measures| m.cost;
    let settled = |m: &Measures| m.settled_cost;
    if let Some(eight) = by_name("eight") {
        let best = |key: fn(&Measures) -> f64| {
            let v = paper_controllers(eight, key);
            let c5: Vec<&Spread> = v.iter().filter(|x| x.0 == "C5").map(|x| &x.1).collect();
            let others: Vec<&Spread> = v.iter().filter(|x| x.0 != "C5").map(|x| &x.1).collect();
            all_beat(&c5, &others)
        };
        let rel = |key: fn(&Measures) -> f64| -> String {
            let c5 = eight.perturbed("C5").map(|p| p.spread(key).median);
            ["C6", "C7", "C8"]
                .iter()
                .filter_map(|n| Some((n, eight.perturbed(n)?.spread(key).median)))
                .map(|(n, v)| match c5 {
                    Some(c5) => format!("{n} {:+.0} %", 100.0 * (c5 - v) / v),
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
                "total: {}; C5's median against C6–C8: {}. After settling: {}; C5's median against C6–C8: {}",
                ranking(paper_controllers(eight, total), |n| stability_mark(eight, n)),
                rel(total),
                ranking(paper_controllers(eight, settled), |n| stability_mark(eight, n)),
                rel(settled)
            ),
        });
    }
    if let Some(sine) = by_name("sine-disturbed") {
        let top2 = |key: fn(&Measures) -> f64| {
            let v = paper_controllers(sine, key);
            let best: Vec<&Spread> = v
                .iter()
                .filter(|x| x.0 == "C4" || x.0 == "C5")
                .map(|x| &x.1)
                .collect();
            let others: Vec<&Spread> = v
                .iter()
                .filter(|x| x.0 != "C4" && x.0 != "C5")
                .map(|x| &x.1)
                .collect();
            all_beat(&best, &others)
        };
        let beat = |key: fn(&Measures) -> f64| {
            let v = paper_controllers(sine, key);
            let pick = |names: &[&str]| -> Vec<Spread> {
                v.iter()
                    .filter(|x| names.contains(&x.0.as_str()))
                    .map(|x| x.1)
                    .collect()
            };
            let (labc, lit) = (
                pick(&["C1", "C2", "C3", "C4", "C5"]),
                pick(&["C6", "C7", "C8"]),
            );
            all_beat(
                &labc.iter().collect::<Vec<_>>(),
                &lit.iter().collect::<Vec<_>>(),
            )
        };
        out.push(Claim {
            claim: "under disturbances (sine-disturbed), C4 and C5 track best".into(),
            total: top2(total),
            settled: top2(settled),
            evidence: format!(
                "total: {}; after settling: {}",
                ranking(paper_controllers(sine, total), |n| stability_mark(sine, n)),
                ranking(paper_controllers(sine, settled), |n| stability_mark(
                    sine, n
                ))
            ),
        });
        out.push(Claim {
            claim: "under disturbances, every one of C1–C5 beats every one of C6–C8".into(),
            total: beat(total),
            settled: beat(settled),
            evidence: "every range of C1–C5 against every range of C6–C8, in the ranking above"
                .into(),
        });
    }
    out
}

/// The table of one scenario's measures (medians with their 5–95 % ranges).
fn scenario_table(sc: &ScenarioRuns) -> String {
    let mut s = format!(
        "| controller | cost (45) | cost t ≥ {0} s | max error t ≥ {0} s (m) | ρ (model / flow) | saturated (%) | saturated t ≥ {0} s (%) | effort | chatter | runs lost |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
        sc.settle_time
    );
    for p in &sc.perturbed {
        // An Euler design's ρ on its Euler map, then on the model's flow.
        let rho = match sc.stability.iter().find(|(n, _)| *n == p.name) {
            Some((_, Ok((r, _, Some(f))))) if (r - f).abs() >= 5e-4 => {
                format!("{r:.3} / {f:.3}")
            }
            Some((_, Ok((r, _, _)))) => format!("{r:.3}"),
            _ => "–".to_string(),
        };
        writeln!(
            s,
            "| {} | {} | {} | {} | {rho} | {} | {} | {} | {} | {} |",
            p.name,
            p.spread(|m| m.cost).show(1.0),
            p.spread(|m| m.settled_cost).show(1.0),
            p.spread(|m| m.settled_error).show(1.0),
            p.spread(|m| m.saturated).show(100.0),
            p.spread(|m| m.saturated_after).show(100.0),
            p.spread(|m| m.effort).show(1.0),
            p.spread(|m| m.chatter).show(1.0),
            p.lost()
        )
        .expect("a String");
    }
    s
}

fn summary_md(
    scenarios: &[ScenarioRuns],
    claims: &[Claim],
    map: &GainMap,
    opts: &PaperOptions,
) -> String {
    let mut s = String::from(
        "# labc paper: the paper's experiments on the realistic plants\n\n\
         Robot scenarios: the true plant is the dynamic Pioneer 3-DX (with laser) with its command \
         limits |V| ≤ 0.75 m/s, |W| ≤ 1.745 rad/s, integrated by RK4 with 10 substeps per period, \
         T = 0.1 s, starting at rest at the origin. The cost (45) is Σ ½ (e_x² + e_y²) over the \
         samples; the total is dominated by the first seconds from the 1.4 m initial error, where \
         every controller is limited by the speed saturation, so the cost after settling is shown \
         beside it. Each scenario's folder holds its nominal run's time series, its own summary \
         and its figures.\n\n",
    );
    writeln!(
        s,
        "Every number below is the median over {} perturbed runs of the scenario (seed {}), with its 5–95 % range in parentheses, printed to the digits that range supports: the true plant's parameters ×[1 ± {p} %], the initial position ± {} m and heading ± {} rad, each disturbance's size ×[1 ± {p} %] and its phase (a pulse shifted by up to {p} % of its length, a sine by up to {} rad). A ranking whose ranges overlap is a tie. ρ is the spectral radius of a LABC design's closed loop on its own model (for an Euler design on its Euler map, then on the model's flow; see the last section); saturated is the share of the samples at which a command was clipped, and chatter the mean jump of the clipped command per sample after settling, relative to its limit. A run is lost when the controller erred, the plant diverged or the run ended more than {} m off the reference (a loop caught in a cycle at its limits); the last column counts them.\n",
        opts.runs,
        opts.seed,
        opts.spread,
        opts.spread,
        round3(opts.spread * std::f64::consts::PI),
        crate::sweep::LOST_DISTANCE,
        p = round3(100.0 * opts.spread),
    )
    .expect("a String");
    s.push_str("## The paper's claims here\n\n| claim | on the total cost | after settling |\n|---|---|---|\n");
    for c in claims {
        writeln!(
            s,
            "| {} | {} | {} |",
            c.claim,
            c.total.name(),
            c.settled.name()
        )
        .expect("a String");
    }
    s.push('\n');
    for c in claims {
        writeln!(s, "- {}: {}", c.claim, c.evidence).expect("a String");
    }
    for sc in scenarios {
        writeln!(s, "\n## {}\n", sc.name).expect("a String");
        s.push_str(&scenario_table(sc));
        let inputs = sc
            .results
            .first()
            .map(|r| r.trace.plant_input_names.clone())
            .unwrap_or_default();
        let per_input: Vec<String> = sc
            .perturbed
            .iter()
            .map(|p| {
                let each: Vec<String> = inputs
                    .iter()
                    .enumerate()
                    .map(|(j, n)| {
                        let sp = p.spread(|m| m.saturated_inputs.get(j).copied().unwrap_or(0.0));
                        format!("{n} {}", sp.show(100.0))
                    })
                    .collect();
                format!("{} {}", p.name, each.join(", "))
            })
            .collect();
        writeln!(
            s,
            "\nSaturated after settling, per input (%): {}.",
            per_input.join("; ")
        )
        .expect("a String");
        if let Some(c5) = sc.perturbed("C5") {
            let key = |m: &Measures| m.cost;
            let rel: Vec<String> = ["C6", "C7", "C8"]
                .iter()
                .filter_map(|n| sc.perturbed(n).map(|r| (n, r)))
                .map(|(n, r)| {
                    let (a, b) = (c5.spread(key), r.spread(key));
                    let (sa, sb) = (c5.spread(|m| m.settled_cost), r.spread(|m| m.settled_cost));
                    format!(
                        "{n}: {:+.0} % total{}, {:+.0} % after settling{}",
                        100.0 * (a.median - b.median) / b.median,
                        tie_note(&a, &b),
                        100.0 * (sa.median - sb.median) / sb.median,
                        tie_note(&sa, &sb)
                    )
                })
                .collect();
            if !rel.is_empty() {
                writeln!(s, "\nC5's median cost relative to {}.", rel.join("; "))
                    .expect("a String");
            }
        }
        let figs = if sc.name == "vessel" {
            "path, error_x, error_y, cost, disturbance, heading, thrust"
        } else if sc.name == "sine-disturbed" {
            "trajectories, error_x, error_y, cost, disturbance"
        } else {
            "trajectories, error_x, error_y, cost"
        };
        writeln!(
            s,
            "\nFigures of the nominal run (`{}/`, SVG and PNG): {figs}.",
            sc.name
        )
        .expect("a String");
        let stem = if sc.name == "vessel" {
            "path"
        } else {
            "trajectories"
        };
        writeln!(s, "\n![{}]({}/{stem}.png)", sc.name, sc.name).expect("a String");
    }
    s.push_str("\n## Gain-stability map of C2\n\n");
    let count = |g: &Vec<Vec<Option<GainRun>>>| {
        g.iter()
            .flatten()
            .filter(|c| c.is_some_and(|c| c.converged))
            .count()
    };
    let total = map.gains.len() * map.gains.len();
    let below = |g: &Vec<Vec<Option<GainRun>>>| {
        let (mut ok, mut n) = (0, 0);
        for (j, row) in g.iter().enumerate() {
            for (i, c) in row.iter().enumerate() {
                if map.gains[j] <= map.gains[i] + 1e-12 {
                    n += 1;
                    ok += usize::from(c.is_some_and(|c| c.converged));
                }
            }
        }
        (ok, n)
    };
    let (pb, pn) = below(&map.perfect);
    let (rb, rn) = below(&map.realistic);
    writeln!(
        s,
        "C2 from 2.2 m off a straight line at 0.2 m/s, 30 s, gains in [0, 0.95] (x = y = tracked, θ = heading); a run converges when its last position error is below 5 cm (black cells: it did not). The perfect model is the Euler map the design assumes; the realistic plant the dynamic robot with its limits in the harness. Perfect model: {} of {total} converge, {pb} of the {pn} with heading gain ≤ tracked gain. Realistic plant: {} of {total}, {rb} of {rn}. `gain-map.csv` holds every cell's cost.\n\n![perfect](gain-map/perfect.png)\n![realistic](gain-map/realistic.png)",
        count(&map.perfect),
        count(&map.realistic)
    )
    .expect("a String");
    s.push_str("\n\n## Stability of the LABC designs on their own models\n\nEach LABC controller's closed loop on its own design model (the Euler map for an Euler design, the model's flow with the command held otherwise), at the scenario's gains, linearised about a straight line at the reference's initial speed (`labc check` gives the details). ρ is the spectral radius: below 1 a small error decays by about ρ per sample, above 1 it grows. For the Euler designs, ρ on the model's flow (`labc check --flow`) says how the design fares on the continuous plant its Euler map approximates. `labc tune` keeps both at or below 0.97; a design that no gain of its range brings there is reported infeasible in its scenario file and keeps documented gains.\n\n| scenario | controller | ρ | verdict | slowest mode in | ρ on the flow |\n|---|---|---:|---|---|---:|\n");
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

/// `v` to three significant digits.
fn round3(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let scale = 10f64.powi(2 - v.abs().log10().floor() as i32);
    (v * scale).round() / scale
}

/// ` (a tie)` when the two ranges overlap.
fn tie_note(a: &Spread, b: &Spread) -> &'static str {
    if a.beats(b) || b.beats(a) {
        ""
    } else {
        " (a tie)"
    }
}

fn summary_csv(scenarios: &[ScenarioRuns]) -> String {
    type Measure = (&'static str, fn(&Measures) -> f64);
    let measures: [Measure; 7] = [
        ("cost", |m| m.cost),
        ("cost_after_settle", |m| m.settled_cost),
        ("max_error_after_settle", |m| m.settled_error),
        ("saturated_fraction", |m| m.saturated),
        ("saturated_after_settle", |m| m.saturated_after),
        ("effort", |m| m.effort),
        ("chatter", |m| m.chatter),
    ];
    let mut s = String::from("scenario,controller,rho,rho_flow");
    for (m, _) in &measures {
        write!(s, ",{m},{m}_median,{m}_p5,{m}_p95").expect("a String");
    }
    s.push_str(",iae_x,iae_y,max_error,mean_step_us,failed_runs,lost_runs\n");
    for sc in scenarios {
        for (r, p) in sc.results.iter().zip(&sc.perturbed) {
            let stab = sc
                .stability
                .iter()
                .find(|(n, _)| *n == r.name)
                .and_then(|(_, s)| s.as_ref().ok());
            let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:?}"));
            write!(
                s,
                "{},{},{},{}",
                sc.name,
                r.name,
                opt(stab.map(|s| s.0)),
                opt(stab.and_then(|s| s.2))
            )
            .expect("a String");
            let nominal = Measures::of(r, sc.settle_time);
            for (_, f) in &measures {
                let sp = p.spread(*f);
                write!(
                    s,
                    ",{:?},{:?},{:?},{:?}",
                    f(&nominal),
                    sp.median,
                    sp.low,
                    sp.high
                )
                .expect("a String");
            }
            let m = &r.metrics;
            writeln!(
                s,
                ",{:?},{:?},{:?},{:?},{},{}",
                m.iae.first().copied().unwrap_or(f64::NAN),
                m.iae.get(1).copied().unwrap_or(f64::NAN),
                m.max_error,
                m.mean_step_seconds * 1e6,
                p.failed,
                p.lost()
            )
            .expect("a String");
        }
    }
    s
}

fn console_table(scenarios: &[ScenarioRuns], claims: &[Claim]) -> String {
    let mut s = String::new();
    for sc in scenarios {
        writeln!(
            s,
            "{} (medians over the perturbed runs, 5–95 % range)",
            sc.name
        )
        .expect("a String");
        for p in &sc.perturbed {
            writeln!(
                s,
                "  {:<24} cost (45) {:<24} t ≥ {:>3} s {}",
                p.name,
                p.spread(|m| m.cost).show(1.0),
                sc.settle_time,
                p.spread(|m| m.settled_cost).show(1.0),
            )
            .expect("a String");
        }
    }
    s.push_str("claims (total / after settling):\n");
    for c in claims {
        writeln!(
            s,
            "  {} / {}: {}",
            c.total.name(),
            c.settled.name(),
            c.claim
        )
        .expect("a String");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spread_prints_the_digits_its_range_supports() {
        let s = Spread {
            median: 9.8012,
            low: 9.71,
            high: 9.93,
        };
        assert_eq!(s.show(1.0), "9.8 (9.7–9.9)");
        let s = Spread {
            median: 0.012345,
            low: 0.0118,
            high: 0.0129,
        };
        assert_eq!(s.show(1.0), "0.0123 (0.0118–0.0129)");
        // No spread: four significant digits.
        let s = Spread::of(&[9.80153; 5]);
        assert_eq!(s.show(1.0), "9.802");
        // Percentages.
        let s = Spread {
            median: 0.035,
            low: 0.03,
            high: 0.04,
        };
        assert_eq!(s.show(100.0), "3.5 (3.0–4.0)");
        // No "-0".
        let s = Spread {
            median: -0.0001,
            low: -0.3,
            high: 0.3,
        };
        assert_eq!(s.show(1.0), "0.0 (-0.3–0.3)");
    }

    #[test]
    fn overlapping_ranges_are_ties() {
        let a = Spread {
            median: 1.0,
            low: 0.9,
            high: 1.1,
        };
        let b = Spread {
            median: 1.05,
            low: 1.0,
            high: 1.2,
        };
        let c = Spread {
            median: 2.0,
            low: 1.9,
            high: 2.1,
        };
        assert_eq!(all_beat(&[&a], &[&b]), Outcome::Tie);
        assert_eq!(all_beat(&[&a, &b], &[&c]), Outcome::Holds);
        assert_eq!(all_beat(&[&c], &[&a]), Outcome::DoesNotHold);
        assert_eq!(
            ranking(
                vec![("B".into(), b), ("C".into(), c), ("A".into(), a)],
                |_| None
            ),
            "A 1.0 (0.9–1.1) ≈ B 1.1 (1.0–1.2) < C 2.0 (1.9–2.1)"
        );
        assert_eq!(
            ranking(vec![("B".into(), b), ("A".into(), a)], |n| {
                (n == "B").then(|| "unstable on its own model, ρ 3.63".to_string())
            }),
            "A 1.0 (0.9–1.1) ≈ B (unstable on its own model, ρ 3.63) 1.1 (1.0–1.2)"
        );
    }
}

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

use crate::figures::{self, color, FigureError, Panel, Series};
use crate::scenario::{write_file, RunResult, Scenario, ScenarioError, WriteError};
use crate::sweep::{run_draws, SweepError, SweepOptions};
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

mod gain_map;
mod plots;
mod regions;
mod summary;

use gain_map::write_gain_map;
pub use gain_map::{gain_map, gain_run, settled_max_error, GainMap, GainRun};
use plots::scenario_figures;
pub use regions::{
    regions_table, stable_gain_regions, GainRegion, RegionError, REGION_PERIOD, REGION_SPEED,
};
#[cfg(test)]
use summary::{all_beat, ranking};
pub use summary::{claims, results_md, RESULTS_COMMAND};
use summary::{console_table, summary_csv, summary_md};

/// The paper's scenarios, as in `scenarios/`.
pub const SCENARIOS: [(&str, &str); 3] = [
    ("eight", include_str!("../../scenarios/eight.toml")),
    (
        "sine-disturbed",
        include_str!("../../scenarios/sine-disturbed.toml"),
    ),
    ("vessel", include_str!("../../scenarios/vessel.toml")),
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
    /// A file to write [`results_md`] to besides the report folder (the repository's
    /// `docs/results.md`).
    pub results: Option<PathBuf>,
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
            results: None,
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
/// An option out of range, a scenario that does not parse or fails, its perturbed runs, a
/// design of the stability table that does not derive, or a file or figure that cannot be
/// written, with its path.
pub fn run(opts: &PaperOptions) -> Result<PaperReport, PaperError> {
    if opts.map_size < 2 {
        return Err(PaperError::option(
            "--map-size",
            format!(
                "{}: the gain map needs at least 2 gains per axis",
                opts.map_size
            ),
        ));
    }
    if !(1..=MAX_RUNS).contains(&opts.runs) {
        return Err(PaperError::option(
            "--runs",
            format!(
                "{}: the report needs from 1 to {MAX_RUNS} perturbed runs of each scenario",
                opts.runs
            ),
        ));
    }
    if !(0.0..1.0).contains(&opts.spread) {
        return Err(PaperError::option(
            "--spread",
            format!("{} must lie in [0, 1)", opts.spread),
        ));
    }
    let mut scenarios = Vec::new();
    let mut parsed = Vec::new();
    for (name, text) in SCENARIOS {
        let path = PathBuf::from(format!("scenarios/{name}.toml"));
        let mut s = Scenario::parse(text, &path)?;
        if let Some(d) = opts.duration {
            s.set_duration(d)?;
        }
        parsed.push((s, text, path));
    }
    // Every scenario is valid before anything is written.
    std::fs::create_dir_all(&opts.out).map_err(|e| WriteError::new(&opts.out, e.to_string()))?;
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
        let results = s.run_each(|name| {
            bar.set_message(name.to_string());
            bar.inc(1);
        })?;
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
        s.write(&results, &dir)?;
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
    bar.set_message("stable gains of the designs");
    let regions = stable_gain_regions()?;
    bar.finish_and_clear();
    let claims = claims(&scenarios);
    let md = summary_md(&scenarios, &claims, &map, &regions, opts);
    write_file(&opts.out.join("summary.md"), md.as_bytes())?;
    let results = results_md(&md);
    write_file(&opts.out.join("results.md"), results.as_bytes())?;
    if let Some(path) = &opts.results {
        write_file(path, results.as_bytes())?;
    }
    write_file(
        &opts.out.join("summary.csv"),
        summary_csv(&scenarios).as_bytes(),
    )?;
    let table = console_table(&scenarios, &claims);
    Ok(PaperReport {
        scenarios,
        claims,
        table,
    })
}

/// Why `labc paper` wrote no complete report.
#[derive(Clone, Debug, PartialEq)]
pub enum PaperError {
    /// An option is out of range: which, and why.
    Option {
        /// The option (`--runs`, `--spread`, `--map-size`).
        option: &'static str,
        /// Why its value is refused.
        message: String,
    },
    /// A scenario does not parse, its nominal runs fail, or its files cannot be written.
    Scenario(ScenarioError),
    /// A scenario's perturbed runs failed.
    Sweep(SweepError),
    /// A design of the stability table does not derive.
    Region(RegionError),
    /// A report file or folder cannot be written.
    Write(WriteError),
    /// A figure cannot be drawn or written.
    Figure(FigureError),
}

impl PaperError {
    fn option(option: &'static str, message: String) -> Self {
        PaperError::Option { option, message }
    }
}

impl std::fmt::Display for PaperError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PaperError::Option { option, message } => write!(f, "{option} {message}"),
            PaperError::Scenario(e) => e.fmt(f),
            PaperError::Sweep(e) => e.fmt(f),
            PaperError::Region(e) => e.fmt(f),
            PaperError::Write(e) => e.fmt(f),
            PaperError::Figure(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for PaperError {}

macro_rules! paper_error_from {
    ($($variant:ident($ty:ty)),*) => {$(
        impl From<$ty> for PaperError {
            fn from(e: $ty) -> Self {
                PaperError::$variant(e)
            }
        }
    )*};
}
paper_error_from!(
    Scenario(ScenarioError),
    Sweep(SweepError),
    Region(RegionError),
    Write(WriteError),
    Figure(FigureError)
);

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

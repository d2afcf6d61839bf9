//! `labc sweep`: Monte Carlo robustness of every controller of a scenario file.
//!
//! Each run draws, from its own seeded stream (run `r` of seed `S` is the same on any machine
//! and in any order):
//!
//! - every parameter of the true plant scaled by a factor in `[1 − spread, 1 + spread]`
//!   (`plant.scale`);
//! - the initial position moved by up to `spread` metres in x and y and the initial heading
//!   (`theta` or `psi`) by up to `spread` radians;
//! - every disturbance's size (`value` or `amplitude`) scaled by a factor in
//!   `[1 − spread, 1 + spread]`, and its phase moved: a sine's by up to `spread · π` rad, a
//!   pulse with a start and an end shifted in time by up to `spread` times its length,
//!
//! all uniform. Every controller of the file runs on each draw; a run fails when the controller
//! errs or the plant diverges, or when it ends more than 1 m off the reference. The runs go in
//! parallel (rayon). With `spread = 0` every run is the nominal scenario.

use crate::scenario::Scenario;
use rayon::prelude::*;
use std::path::Path;
use toml_edit::{value, DocumentMut, InlineTable, Item};

/// What `labc sweep` runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepOptions {
    /// Number of draws.
    pub runs: usize,
    /// Half-width of every uniform draw.
    pub spread: f64,
    /// The seed.
    pub seed: u64,
    /// Shorten the scenario to this many seconds.
    pub duration: Option<f64>,
}

/// One controller's costs over the draws.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerSweep {
    /// The controller's name.
    pub name: String,
    /// The cost (45) of every run that did not fail, in draw order.
    pub costs: Vec<f64>,
    /// Runs that failed (an error, divergence, or more than 1 m off at the end).
    pub failed: usize,
}

impl ControllerSweep {
    /// Mean, median, 95th percentile and worst cost (NaN when every run failed).
    pub fn stats(&self) -> [f64; 4] {
        let mut v = self.costs.clone();
        if v.is_empty() {
            return [f64::NAN; 4];
        }
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        [mean, q(0.5), q(0.95), v[v.len() - 1]]
    }
}

/// SplitMix64: a small, well-mixed stream; run `r` starts from `seed ⊕ r`.
pub(crate) struct Stream(pub(crate) u64);

impl Stream {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in `[−1, 1]`.
    pub(crate) fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// The scenario text of draw `r` of `doc`, whose true plant has the parameters `names`.
pub fn draw(doc: &DocumentMut, names: &[&str], r: usize, opts: &SweepOptions) -> String {
    let mut d = doc.clone();
    let mut rng = Stream(opts.seed ^ (r as u64).wrapping_mul(0x2545_f491_4f6c_dd1d));
    let s = opts.spread;
    let mut scale = InlineTable::new();
    for n in names {
        scale.insert(*n, (1.0 + s * rng.unit()).into());
    }
    let plant = d["plant"].or_insert(Item::Table(Default::default()));
    if !names.is_empty() {
        plant["scale"] = value(scale);
    }
    let mut initial = plant
        .get("initial")
        .and_then(|i| i.as_inline_table())
        .cloned()
        .unwrap_or_default();
    let model = plant.get("model").and_then(|m| m.as_str()).unwrap_or("");
    let heading = if model == "vessel" { "psi" } else { "theta" };
    for (k, size) in [("x", s), ("y", s), (heading, s)] {
        let now = initial
            .get(k)
            .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
            .unwrap_or(0.0);
        initial.insert(k, (now + size * rng.unit()).into());
    }
    plant["initial"] = value(initial);
    if let Some(ds) = d
        .get_mut("disturbance")
        .and_then(|d| d.as_array_of_tables_mut())
    {
        for t in ds.iter_mut() {
            let f = 1.0 + s * rng.unit();
            for key in ["value", "amplitude"] {
                let v = t
                    .get(key)
                    .and_then(|v| v.as_value())
                    .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)));
                if let Some(v) = v {
                    t[key] = value(v * f);
                }
            }
            let num = |t: &toml_edit::Table, key: &str| {
                t.get(key)
                    .and_then(|v| v.as_value())
                    .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
            };
            let shift = rng.unit();
            if t.get("kind").and_then(|k| k.as_str()) == Some("sine") {
                let phase = num(t, "phase").unwrap_or(0.0);
                t["phase"] = value(phase + s * std::f64::consts::PI * shift);
            } else if let (Some(a), Some(b)) = (num(t, "start"), num(t, "end")) {
                let dt = s * (b - a) * shift;
                t["start"] = value(a + dt);
                t["end"] = value(b + dt);
            }
        }
    }
    d.to_string()
}

/// The controllers' names and, per draw, per controller, a run's summary (`None`: it failed).
pub type Draws<T> = (Vec<String>, Vec<Vec<Option<T>>>);

/// Every controller's run on each of the `opts.runs` draws of the scenario `text` (read from
/// `path`), in parallel: per draw, per controller in file order, `summarise` of its run, or
/// `None` when it failed (the controller erred or the plant diverged); `tick` after each draw.
/// Returns the controllers' names and the draws.
///
/// # Errors
/// A text that does not parse, a spread outside `[0, 1)` or a count of runs outside `[1,
/// MAX_RUNS]`.
pub fn run_draws<T: Send>(
    text: &str,
    path: &Path,
    opts: &SweepOptions,
    summarise: &(dyn Fn(&crate::scenario::RunResult) -> T + Sync),
    tick: &(dyn Fn() + Sync),
) -> Result<Draws<T>, String> {
    check_options(opts)?;
    let nominal = Scenario::parse(text, path).map_err(|e| e.to_string())?;
    let names = nominal.plant_parameter_names();
    let params: Vec<&str> = names.iter().map(String::as_str).collect();
    let doc: DocumentMut = text
        .parse()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let controllers = nominal.controller_names_all();
    let runs = (0..opts.runs)
        .into_par_iter()
        .map(|r| {
            let text = draw(&doc, &params, r, opts);
            let out = match Scenario::parse(&text, path) {
                Ok(mut s) => {
                    if let Some(d) = opts.duration {
                        let _ = s.set_duration(d);
                    }
                    s.run_all()
                        .into_iter()
                        .map(|(_, r)| r.ok().map(|r| summarise(&r)))
                        .collect()
                }
                Err(_) => controllers.iter().map(|_| None).collect(),
            };
            tick();
            out
        })
        .collect();
    Ok((controllers, runs))
}

/// Most draws one sweep runs: its costs are kept for the percentiles and `sweep.csv` (a few
/// bytes per controller and draw).
pub const MAX_RUNS: usize = 1_000_000;

/// `runs` in `[1, MAX_RUNS]` and `spread` in `[0, 1)`.
fn check_options(opts: &SweepOptions) -> Result<(), String> {
    if !(1..=MAX_RUNS).contains(&opts.runs) {
        return Err(format!("--runs {} must lie in [1, {MAX_RUNS}]", opts.runs));
    }
    if !(0.0..1.0).contains(&opts.spread) {
        return Err(format!("spread {} must lie in [0, 1)", opts.spread));
    }
    Ok(())
}

/// A run ending farther than this from its reference (m) is lost: it did not reach the
/// reference, or it fell into a cycle (a ship spinning at its thrust limits) instead of following
/// it.
pub const LOST_DISTANCE: f64 = 1.0;

/// The position error at a run's last sample (m; `+∞` for a run without samples).
pub fn final_error(r: &crate::scenario::RunResult) -> f64 {
    let t = &r.trace;
    match (t.states.last(), t.reference.last()) {
        (Some(x), Some(z)) => (z[0] - x[t.tracked_index[0]]).hypot(z[1] - x[t.tracked_index[1]]),
        _ => f64::INFINITY,
    }
}

/// Whether a run is lost: it ended more than [`LOST_DISTANCE`] off its reference, or its cost
/// is not finite.
pub fn lost(r: &crate::scenario::RunResult) -> bool {
    !(final_error(r) <= LOST_DISTANCE && r.metrics.cost.is_finite())
}

/// Runs the sweep of the scenario file at `path`; `tick` after each draw.
///
/// # Errors
/// A file that does not read or parse, a spread outside `[0, 1)` or a count of runs outside
/// `[1, MAX_RUNS]`.
pub fn sweep(
    path: &Path,
    opts: &SweepOptions,
    tick: &(dyn Fn() + Sync),
) -> Result<Vec<ControllerSweep>, String> {
    check_options(opts)?;
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let (names, runs) = run_draws(
        &text,
        path,
        opts,
        &|r| (!lost(r)).then_some(r.metrics.cost),
        tick,
    )?;
    let mut out: Vec<ControllerSweep> = names
        .into_iter()
        .map(|name| ControllerSweep {
            name,
            costs: Vec::new(),
            failed: 0,
        })
        .collect();
    for run in &runs {
        for (c, cost) in out.iter_mut().zip(run) {
            match cost.flatten() {
                Some(v) => c.costs.push(v),
                None => c.failed += 1,
            }
        }
    }
    Ok(out)
}

/// The sweep as a Markdown table.
pub fn table(results: &[ControllerSweep], opts: &SweepOptions) -> String {
    let mut s = format!(
        "{} runs, spread {}, seed {}\n\n| controller | mean | median | p95 | worst | failed |\n|---|---:|---:|---:|---:|---:|\n",
        opts.runs, opts.spread, opts.seed
    );
    for c in results {
        let [mean, median, p95, worst] = c.stats();
        s.push_str(&format!(
            "| {} | {mean:.4} | {median:.4} | {p95:.4} | {worst:.4} | {} |\n",
            c.name, c.failed
        ));
    }
    s
}

/// Writes `sweep.md`, `sweep.csv` (one row per controller and run, empty cost for a failed
/// run) and the box plot `sweep.{svg,png}` into `out`; returns the table.
///
/// # Errors
/// An I/O or drawing error, with its path.
pub fn write(
    results: &[ControllerSweep],
    opts: &SweepOptions,
    out: &Path,
    name: &str,
) -> Result<String, String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let table = table(results, opts);
    let md = format!("# Sweep of `{name}`\n\n{table}");
    labc_core::csv_io::write_atomic(&out.join("sweep.md"), md.as_bytes()).map_err(|e| e.0)?;
    let mut csv = String::from("controller,cost\n");
    for c in results {
        for v in &c.costs {
            csv.push_str(&format!("{},{v:?}\n", c.name));
        }
        for _ in 0..c.failed {
            csv.push_str(&format!("{},\n", c.name));
        }
    }
    labc_core::csv_io::write_atomic(&out.join("sweep.csv"), csv.as_bytes()).map_err(|e| e.0)?;
    let groups: Vec<_> = results
        .iter()
        .enumerate()
        .map(|(k, c)| (c.name.clone(), crate::figures::color(k), c.costs.clone()))
        .collect();
    crate::figures::boxes(
        &out.join("sweep"),
        &format!(
            "{name}: cost (45) over {} draws, spread {}",
            opts.runs, opts.spread
        ),
        "cost (m²)",
        &groups,
    )?;
    Ok(table)
}

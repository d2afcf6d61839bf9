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

use crate::scenario::{Scenario, ScenarioError};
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

/// One controller's costs over the draws, summarised exactly without holding them (see
/// [`Sweep`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerSweep {
    /// The controller's name.
    pub name: String,
    /// The costs (45) of the runs that did not fail.
    pub costs: CostSummary,
    /// Runs that failed (an error, divergence, or more than 1 m off at the end).
    pub failed: usize,
}

/// The distribution of a controller's costs over the runs that did not fail: its count, mean and
/// order statistics, each an exact value of the runs (the `p`-quantile is the value of rank
/// `round(p (n − 1))` among the `n` costs in increasing order); NaN for a controller every run
/// of which failed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CostSummary {
    /// The runs that did not fail.
    pub runs: usize,
    /// Mean.
    pub mean: f64,
    /// 5th percentile.
    pub p05: f64,
    /// First quartile.
    pub p25: f64,
    /// Median.
    pub median: f64,
    /// Third quartile.
    pub p75: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest.
    pub worst: f64,
}

impl ControllerSweep {
    /// Mean, median, 95th percentile and worst cost (NaN when every run failed).
    pub fn stats(&self) -> [f64; 4] {
        let c = &self.costs;
        [c.mean, c.median, c.p95, c.worst]
    }
}

/// A sweep's result: each controller's summary, and the runs' costs spilled to temporary files
/// as they came (the memory a sweep needs does not grow with its runs).
#[derive(Debug)]
pub struct Sweep {
    /// Per controller, in file order.
    pub controllers: Vec<ControllerSweep>,
    /// `sweep.csv`'s rows (`run,controller,cost`), in draw order.
    rows: std::fs::File,
    /// Per controller, its successful costs in draw order, 8 bytes each.
    spills: Vec<std::fs::File>,
}

impl Sweep {
    /// Controller `k`'s costs of the runs that did not fail, in draw order, read back from the
    /// sweep's spill file (this is the one place that holds them all).
    ///
    /// # Errors
    /// [`SweepError::Spill`] for an I/O error reading the spill file.
    pub fn costs(&self, k: usize) -> Result<Vec<f64>, SweepError> {
        let mut out = Vec::new();
        each_cost(&self.spills[k], |v| out.push(v)).map_err(SweepError::spill)?;
        Ok(out)
    }
}

/// The order-preserving key of `x`'s bit pattern: `a < b ⇔ key(a) < key(b)` for non-NaN values.
fn order_key(x: f64) -> u64 {
    let b = x.to_bits();
    if b >> 63 == 1 {
        !b
    } else {
        b | (1 << 63)
    }
}

/// The value of an [`order_key`].
fn from_order_key(k: u64) -> f64 {
    if k >> 63 == 1 {
        f64::from_bits(k & !(1 << 63))
    } else {
        f64::from_bits(!k)
    }
}

/// Calls `f` on every value of a spill file, from its start.
fn each_cost(file: &std::fs::File, mut f: impl FnMut(f64)) -> std::io::Result<()> {
    use std::io::{Read, Seek};
    let mut file = file;
    file.seek(std::io::SeekFrom::Start(0))?;
    let mut r = std::io::BufReader::with_capacity(1 << 16, file);
    let mut buf = [0u8; 8];
    loop {
        match r.read_exact(&mut buf) {
            Ok(()) => f(f64::from_le_bytes(buf)),
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(()),
            Err(e) => return Err(e),
        }
    }
}

/// The value of rank `rank` (0-based, increasing) among the values of a spill file, exactly, by
/// a radix selection on their [`order_key`]s: four passes over the file, each fixing 16 more
/// bits of the key, with 65,536 counters.
fn select(file: &std::fs::File, rank: usize) -> std::io::Result<f64> {
    let (mut prefix, mut rank) = (0u64, rank as u64);
    let mut hist = vec![0u64; 1 << 16];
    for level in 0..4u32 {
        let shift = 48 - 16 * level;
        hist.iter_mut().for_each(|h| *h = 0);
        each_cost(file, |v| {
            let k = order_key(v);
            if level == 0 || k >> (shift + 16) == prefix {
                hist[((k >> shift) & 0xffff) as usize] += 1;
            }
        })?;
        let mut b = 0;
        while b + 1 < hist.len() && rank >= hist[b] {
            rank -= hist[b];
            b += 1;
        }
        prefix = (prefix << 16) | b as u64;
    }
    Ok(from_order_key(prefix))
}

/// A controller's costs as they come: appended to its spill file, with their running mean and
/// largest value.
struct Spill {
    file: std::io::BufWriter<std::fs::File>,
    runs: usize,
    mean: f64,
    worst: f64,
    failed: usize,
}

impl Spill {
    fn new() -> std::io::Result<Self> {
        Ok(Spill {
            file: std::io::BufWriter::new(tempfile::tempfile()?),
            runs: 0,
            mean: 0.0,
            worst: f64::NEG_INFINITY,
            failed: 0,
        })
    }

    fn push(&mut self, v: f64) -> std::io::Result<()> {
        use std::io::Write;
        self.file.write_all(&v.to_le_bytes())?;
        self.runs += 1;
        // A running mean: exact when every cost is the same.
        self.mean += (v - self.mean) / self.runs as f64;
        self.worst = self.worst.max(v);
        Ok(())
    }

    /// The summary, by [`select`] on the spill file, and the file.
    fn finish(self) -> std::io::Result<(CostSummary, usize, std::fs::File)> {
        let file = self.file.into_inner().map_err(|e| e.into_error())?;
        let n = self.runs;
        let q = |p: f64| -> std::io::Result<f64> {
            if n == 0 {
                return Ok(f64::NAN);
            }
            select(&file, ((p * (n - 1) as f64).round() as usize).min(n - 1))
        };
        let summary = CostSummary {
            runs: n,
            mean: if n == 0 { f64::NAN } else { self.mean },
            p05: q(0.05)?,
            p25: q(0.25)?,
            median: q(0.5)?,
            p75: q(0.75)?,
            p95: q(0.95)?,
            worst: if n == 0 { f64::NAN } else { self.worst },
        };
        Ok((summary, self.failed, file))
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

/// Draws run at once: a chunk's runs go in parallel and are handed over in draw order, so a
/// sweep holds one chunk's results, not all of them.
const CHUNK: usize = 256;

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
) -> Result<Draws<T>, SweepError> {
    let mut runs = Vec::new();
    let names = for_each_draw(
        text,
        path,
        opts,
        summarise,
        &mut |_, _, run| {
            runs.push(run);
            Ok(())
        },
        tick,
    )?;
    Ok((names, runs))
}

/// What [`for_each_draw`] hands each draw to: the controllers' names, the draw's index and its
/// summaries per controller (`None`: the run failed); an error stops the sweep.
pub type DrawSink<'a, T> =
    dyn FnMut(&[String], usize, Vec<Option<T>>) -> Result<(), SweepError> + 'a;

/// As [`run_draws`], but each draw's summaries go to `sink` (with the controllers' names and
/// the draw's index, in draw order) as the draws complete, 256 at a time in parallel; returns
/// the controllers' names.
///
/// # Errors
/// As [`run_draws`], and the first error `sink` returns (the sweep stops there).
pub fn for_each_draw<T: Send>(
    text: &str,
    path: &Path,
    opts: &SweepOptions,
    summarise: &(dyn Fn(&crate::scenario::RunResult) -> T + Sync),
    sink: &mut DrawSink<'_, T>,
    tick: &(dyn Fn() + Sync),
) -> Result<Vec<String>, SweepError> {
    check_options(opts)?;
    let nominal = Scenario::parse(text, path).map_err(SweepError::Scenario)?;
    let names = nominal.plant_parameter_names();
    let params: Vec<&str> = names.iter().map(String::as_str).collect();
    let doc: DocumentMut = text
        .parse()
        .map_err(|e| SweepError::Scenario(ScenarioError(format!("{}: {e}", path.display()))))?;
    let controllers = nominal.controller_names_all();
    for start in (0..opts.runs).step_by(CHUNK) {
        let chunk: Vec<Vec<Option<T>>> = (start..(start + CHUNK).min(opts.runs))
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
        for (k, run) in chunk.into_iter().enumerate() {
            sink(&controllers, start + k, run)?;
        }
    }
    Ok(controllers)
}

/// Most draws one sweep runs (its costs are spilled to temporary files, 8 bytes per controller
/// and draw, and `sweep.csv` holds a row for each).
pub const MAX_RUNS: usize = 100_000_000;

/// `runs` in `[1, MAX_RUNS]` and `spread` in `[0, 1)`.
fn check_options(opts: &SweepOptions) -> Result<(), SweepError> {
    if !(1..=MAX_RUNS).contains(&opts.runs) {
        return Err(SweepError::Option {
            option: "--runs",
            message: format!("{} must lie in [1, {MAX_RUNS}]", opts.runs),
        });
    }
    if !(0.0..1.0).contains(&opts.spread) {
        return Err(SweepError::Option {
            option: "spread",
            message: format!("{} must lie in [0, 1)", opts.spread),
        });
    }
    Ok(())
}

/// Why a sweep has no result.
#[derive(Clone, Debug, PartialEq)]
pub enum SweepError {
    /// An option is out of range: which, and why.
    Option {
        /// The option (`--runs`, `spread`).
        option: &'static str,
        /// Why its value is refused.
        message: String,
    },
    /// The scenario file cannot be read.
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// The system's message.
        error: String,
    },
    /// The scenario does not parse or is refused.
    Scenario(ScenarioError),
    /// The sweep's temporary files failed (the system's message).
    Spill(String),
    /// A result file could not be written.
    Write(crate::scenario::WriteError),
    /// The box plot could not be drawn or written.
    Figure(crate::figures::FigureError),
}

impl SweepError {
    fn spill(e: std::io::Error) -> Self {
        SweepError::Spill(e.to_string())
    }
}

impl std::fmt::Display for SweepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SweepError::Option { option, message } => write!(f, "{option} {message}"),
            SweepError::Read { path, error } => write!(f, "{}: {error}", path.display()),
            SweepError::Scenario(e) => e.fmt(f),
            SweepError::Spill(e) => write!(f, "sweep's temporary files: {e}"),
            SweepError::Write(e) => e.fmt(f),
            SweepError::Figure(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for SweepError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SweepError::Scenario(e) => Some(e),
            SweepError::Write(e) => Some(e),
            SweepError::Figure(e) => Some(e),
            _ => None,
        }
    }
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

/// Runs the sweep of the scenario file at `path`; `tick` after each draw. Memory stays that of
/// one chunk of draws whatever the count of runs: each run's cost goes to its controller's spill
/// file and to `sweep.csv`'s rows as it comes, and the percentiles are selected exactly from the
/// spill files at the end.
///
/// # Errors
/// A file that does not read or parse, a spread outside `[0, 1)`, a count of runs outside
/// `[1, MAX_RUNS]`, or an I/O error on the temporary files.
pub fn sweep(
    path: &Path,
    opts: &SweepOptions,
    tick: &(dyn Fn() + Sync),
) -> Result<Sweep, SweepError> {
    use std::io::Write;
    check_options(opts)?;
    let text = std::fs::read_to_string(path).map_err(|e| SweepError::Read {
        path: path.to_path_buf(),
        error: e.to_string(),
    })?;
    let io = SweepError::spill;
    // One spill file per controller, made with the first draw (there is at least one).
    let mut spills: Vec<Spill> = Vec::new();
    let mut rows = std::io::BufWriter::new(tempfile::tempfile().map_err(io)?);
    let names = for_each_draw(
        &text,
        path,
        opts,
        &|r| (!lost(r)).then_some(r.metrics.cost),
        &mut |names, r, run| {
            if spills.is_empty() {
                spills = names
                    .iter()
                    .map(|_| Spill::new())
                    .collect::<Result<_, _>>()
                    .map_err(io)?;
            }
            for ((spill, name), cost) in spills.iter_mut().zip(names).zip(run) {
                match cost.flatten() {
                    Some(v) => {
                        spill.push(v).map_err(io)?;
                        writeln!(rows, "{r},{name},{v:?}").map_err(io)?;
                    }
                    None => {
                        spill.failed += 1;
                        writeln!(rows, "{r},{name},").map_err(io)?;
                    }
                }
            }
            Ok(())
        },
        tick,
    )?;
    let mut controllers = Vec::new();
    let mut files = Vec::new();
    for (name, spill) in names.into_iter().zip(spills) {
        let (costs, failed, file) = spill.finish().map_err(io)?;
        controllers.push(ControllerSweep {
            name,
            costs,
            failed,
        });
        files.push(file);
    }
    Ok(Sweep {
        controllers,
        rows: rows.into_inner().map_err(|e| io(e.into_error()))?,
        spills: files,
    })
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

/// Writes `sweep.md`, `sweep.csv` (a header and one row per run and controller, in draw order:
/// `run,controller,cost`, the cost empty for a failed run) and the box plot `sweep.{svg,png}`
/// into `out`; returns the table. `sweep.csv` is copied from the sweep's spilled rows into a
/// temporary sibling and renamed into place.
///
/// # Errors
/// [`SweepError::Write`] or [`SweepError::Figure`], with its path.
pub fn write(
    sweep: &Sweep,
    opts: &SweepOptions,
    out: &Path,
    name: &str,
) -> Result<String, SweepError> {
    use crate::scenario::WriteError;
    use std::io::{Seek, Write};
    let results = &sweep.controllers;
    std::fs::create_dir_all(out)
        .map_err(|e| SweepError::Write(WriteError::new(out, format!("cannot create: {e}"))))?;
    let table = table(results, opts);
    let md = format!("# Sweep of `{name}`\n\n{table}");
    let summary = out.join("sweep.md");
    crate::scenario::write_file(&summary, md.as_bytes()).map_err(SweepError::Write)?;
    let target = out.join("sweep.csv");
    let err = |e: std::io::Error| {
        SweepError::Write(WriteError::new(&target, format!("cannot write: {e}")))
    };
    let mut csv = tempfile::NamedTempFile::new_in(out).map_err(err)?;
    csv.write_all(b"run,controller,cost\n").map_err(err)?;
    let mut rows = &sweep.rows;
    rows.seek(std::io::SeekFrom::Start(0)).map_err(err)?;
    std::io::copy(&mut rows, &mut csv).map_err(err)?;
    csv.persist(&target).map_err(|e| err(e.error))?;
    let groups: Vec<_> = results
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let s = &c.costs;
            (
                c.name.clone(),
                crate::figures::color(k),
                [s.p05, s.p25, s.median, s.p75, s.p95, s.worst],
            )
        })
        .collect();
    crate::figures::boxes(
        &out.join("sweep"),
        &format!(
            "{name}: cost (45) over {} draws, spread {}",
            opts.runs, opts.spread
        ),
        "cost (m²)",
        &groups,
    )
    .map_err(SweepError::Figure)?;
    Ok(table)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The radix selection returns, for every rank, the value a sort puts there: duplicates,
    /// negatives, zeros of both signs, subnormals and values a few ulps apart included.
    #[test]
    fn selection_from_a_spill_file_equals_sorting() {
        let mut rng = Stream(7);
        let mut values: Vec<f64> = (0..3000)
            .map(|k| match k % 5 {
                0 => rng.unit() * 1e6,
                1 => (rng.unit() * 4.0).round(),
                2 => 1.0 + f64::EPSILON * (rng.unit() * 8.0).round(),
                3 => f64::MIN_POSITIVE * rng.unit(),
                _ => -0.0,
            })
            .collect();
        values.push(0.0);
        let mut spill = Spill::new().unwrap();
        for &v in &values {
            spill.push(v).unwrap();
        }
        let file = spill.file.into_inner().unwrap();
        let mut sorted = values.clone();
        sorted.sort_by(f64::total_cmp);
        for rank in (0..sorted.len()).step_by(37).chain([sorted.len() - 1]) {
            let got = select(&file, rank).unwrap();
            assert_eq!(got.to_bits(), sorted[rank].to_bits(), "rank {rank}");
        }
    }

    /// The summary's order statistics are the sorted costs' at `round(p (n − 1))`.
    #[test]
    fn a_summary_takes_the_documented_ranks() {
        let mut spill = Spill::new().unwrap();
        for v in [5.0, 1.0, 4.0, 2.0, 3.0] {
            spill.push(v).unwrap();
        }
        let (s, failed, _) = spill.finish().unwrap();
        assert_eq!(failed, 0);
        assert_eq!(
            [
                s.runs as f64,
                s.mean,
                s.p05,
                s.p25,
                s.median,
                s.p75,
                s.p95,
                s.worst
            ],
            [5.0, 3.0, 1.0, 2.0, 3.0, 4.0, 5.0, 5.0]
        );
        let (empty, _, _) = Spill::new().unwrap().finish().unwrap();
        assert!(empty.median.is_nan() && empty.mean.is_nan() && empty.runs == 0);
    }
}

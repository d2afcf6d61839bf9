//! `labc tune`: the same derivative-free search for every controller, under the constraints a
//! control engineer ships a design by.
//!
//! One controller of a scenario file is run on a **training** trajectory that is not an
//! evaluation scenario: a circle at the scenario reference's mean speed
//! ([`Scenario::mean_reference_speed`], rounded to four digits in the angular rate), starting
//! near where the plant starts (the robot: centre (0, 2), radius 1 m; the vessel: centre (0, 30),
//! radius 30 m; phase −π/2), with the file's plant, limits, disturbances, period, duration and
//! settling time. Its gains are searched by
//! Nelder–Mead ([`nelder_mead`]) within the documented ranges of its kind ([`parameters`]) for
//! the smallest cost (45). The tuned gains are written back into the scenario file (its other
//! text, comments included, unchanged) with a comment giving their provenance and the
//! constraints that held.
//!
//! # Objectives
//!
//! - [`Objective::Constrained`] (the default): the cost (45) over the gains that meet every
//!   constraint; any other candidate is **rejected** (it counts as `+∞`, so the search never
//!   moves to it), not penalised:
//!   - for a LABC design, its closed loop's spectral radius on its own model ρ ≤ [`RHO_BOUND`]
//!     (0.97), about each of the scenario's nominal motions ([`Scenario::nominal_motions`]: a
//!     line at the reference's initial speed, and the reference's circle when it is one) and
//!     about the training circle; for an Euler design both on its Euler map and on the model's
//!     flow (`labc check` and `labc check --flow`);
//!   - for every controller, on the training run after the settling time: at most
//!     [`SATURATED_BOUND`] (5 %) of the samples saturated, and the chatter index
//!     ([`labc_core::metrics`]) at most [`CHATTER_BOUND`] (0.05);
//!   - and the same on [`TuneOptions::robust`] perturbed copies of the training run (the true
//!     plant's parameters ×[1 ± 5 %], the start ± 5 cm and ± 0.05 rad, the disturbances' size
//!     and phase: `labc sweep`'s draws at [`ROBUST_SPREAD`], or the wider
//!     [`TuneOptions::robust_spread`]), none of which may fail or end more than
//!     [`crate::sweep::LOST_DISTANCE`] off its reference; the cost is the mean over the nominal
//!     and the perturbed runs. A design that only works from the one start it was tuned on is
//!     not shipped.
//!
//!   The search starts from the file's gains. When they do not meet the constraints, it first
//!   looks for a point that does: a fifth of the budget in seeded uniform draws over the ranges,
//!   the best of those that meet them (more draws, up to half the budget, until one does), else
//!   Nelder–Mead on how far a candidate is from the constraints (the sum of what ρ, the
//!   saturated fraction and the chatter index exceed their bounds by,
//!   [`Evaluation::shortfall`]) from the nearest point so far; the cost is minimised from the
//!   first point that meets them.
//!   When no candidate of the whole budget meets them, the design is reported infeasible with
//!   the reason (the smallest ρ found and where its slowest mode lives, or the least
//!   saturation, or the least chatter), and its gains are left as the file has them.
//! - [`Objective::Paper`]: the cost (45) alone, as the paper's comparison implies; every run
//!   that does not fail counts. On a plant with command limits this can prefer designs that are
//!   unstable on their own model and held up only by the limits.
//!
//! # Ranges
//!
//! With the constrained objective:
//!
//! - discrete-time LABC (`labc-c2`, `labc-c3`, `labc-c5`, `labc-dynamic`,
//!   `labc-dynamic-predictive`, `labc-vessel`, `labc-vessel-predictive`, `labc`): one tracked
//!   gain `k_t ∈ [0, 0.95]` for every tracked state, and each decided sacrificed state's gain in
//!   `[0, 0.95]` of its own (the spectral-radius constraint, not a rule of thumb, keeps the
//!   search where the loop is stable); for `labc-c5` also its integral gain `K_I ∈ [0, 2]` (the
//!   window, limit and back-calculation as in the file);
//! - continuous-time LABC (`labc-c1`, `labc-c4`): `k_t ∈ [0.2, 10]` and each sacrificed gain in
//!   `[0.2, 30]` (1/s).
//!
//! With the paper's objective, the discrete-time LABC kinds search `k_t ∈ [0, 0.95]` and one
//! sacrificed gain `k_s = r k_t`, `r ∈ [0, 1]`, for every sacrificed state: at or below the
//! tracked gain, the region where every run of C2's gain-stability map on its perfect model
//! converged, deadbeat on both aside (see the report's gain map); the continuous-time kinds one
//! sacrificed gain in `[0.2, 30]`. Either way:
//!
//! - `kanayama`: `kx ∈ [0.1, 10]`, `ky ∈ [0.1, 50]`, `ktheta ∈ [0.1, 20]`;
//! - `point-ahead`: `k ∈ [0.1, 5]`, `l ∈ [0.05, 1]`, `a ∈ [0.05, 0.5]`;
//! - `vfo`: `kp ∈ [0.1, 5]`, `kpsi ∈ [0.1, 10]`;
//! - `los-pid`: `lookahead ∈ [1, 30]`, `ks ∈ [0, 1]`, `kppsi ∈ [0.2, 5]`, `kdpsi ∈ [0.2, 8]`
//!   (the surge loop and the heading integral as in the file).
//!
//! Every value is rounded to four significant digits before it is evaluated, so the written
//! gains are exactly the ones that met the constraints.
//!
//! # The scenario's own runs
//!
//! The search never runs the scenario's own reference. After it, the written gains run alone on
//! the scenario's [`VALIDATION_RUNS`] perturbed runs (the report's draws), and the note says how
//! many broke a bound or failed and the worst saturation and chatter ([`Validation`]): reported,
//! not searched on.

mod search;
mod validate;
use search::search;
pub use search::{nelder_mead, nelder_mead_until};
use validate::validate;
pub use validate::{scenario_runs, Validation, VALIDATION_RUNS};

use crate::scenario::{
    describe_motion, round4, write_file, DesignRadius, Scenario, ScenarioError, WriteError,
};
use labc_codegen::stability::Nominal;
pub use labc_core::metrics::CHATTER_BOUND;
use std::path::Path;
use toml_edit::{value, DocumentMut, InlineTable, Item, Table};

/// Perturbed copies of the training run by default ([`TuneOptions::robust`]). Four copies let
/// the search settle next to gains that chatter at their limits under a slightly different plant:
/// the dynamic robot's predictive design, tuned on four, swung its commands across their whole
/// range after settling in 11 of the report's 32 perturbed runs of the eight; tuned on sixteen,
/// in none.
pub const DEFAULT_ROBUST: usize = 16;

/// The largest spectral radius on its own model a tuned LABC design may have.
pub const RHO_BOUND: f64 = 0.97;

/// The largest fraction of the samples after the settling time a tuned controller may spend
/// saturated.
pub const SATURATED_BOUND: f64 = 0.05;

/// What the tuner minimises.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Objective {
    /// The cost (45) over the gains that meet the constraints (see the module's documentation).
    #[default]
    Constrained,
    /// The cost (45) alone.
    Paper,
}

impl Objective {
    fn flag(self) -> &'static str {
        match self {
            Objective::Constrained => "",
            Objective::Paper => " --objective paper",
        }
    }
}

/// How to tune.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TuneOptions<'a> {
    /// At most this many training runs (the file's own gains count as one).
    pub budget: usize,
    /// What to minimise.
    pub objective: Objective,
    /// The seed of the draws tried when the file's gains do not meet the constraints.
    pub seed: u64,
    /// Perturbed copies of the training run each candidate also runs on ([`ROBUST_SPREAD`]):
    /// its cost is the mean over all the runs, and the saturation and chatter constraints hold on
    /// each.
    pub robust: usize,
    /// Half-width of the perturbed copies' draws ([`ROBUST_SPREAD`] by default): the plant's
    /// parameters ×[1 ± spread], the start ± spread m and rad, the disturbances' size and phase.
    /// A wider envelope than the report's asks the design to recover from starts it was not
    /// tuned at.
    pub robust_spread: f64,
    /// Write the file with the tuned gains here (the scenario file itself when `None`).
    pub write: Option<&'a Path>,
}

impl TuneOptions<'_> {
    /// `budget` runs, the constrained objective, seed 1, [`DEFAULT_ROBUST`] perturbed copies of
    /// the training run, the scenario file rewritten.
    pub fn new(budget: usize) -> Self {
        TuneOptions {
            budget,
            objective: Objective::Constrained,
            seed: 1,
            robust: DEFAULT_ROBUST,
            robust_spread: ROBUST_SPREAD,
            write: None,
        }
    }

    /// Refuses options that cannot tune anything: a zero budget, a spread outside [0, 1).
    fn check(&self) -> Result<(), TuneError> {
        if self.budget == 0 {
            return Err(TuneError::Option {
                option: "--budget",
                message: "0 tunes nothing: give at least 1 run".into(),
            });
        }
        if !(0.0..1.0).contains(&self.robust_spread) {
            return Err(TuneError::Option {
                option: "--robust-spread",
                message: format!("{} must lie in [0, 1)", self.robust_spread),
            });
        }
        Ok(())
    }
}

/// The scenario file's text without its byte-order mark, the mark (`""` when none) and whether
/// its lines end in CRLF, so that both are put back on the tuned file. When `rewrite`, a
/// read-only file is refused here, before the work rather than after it.
fn read_scenario_file(
    path: &Path,
    rewrite: bool,
) -> Result<(String, &'static str, bool), TuneError> {
    let raw = std::fs::read_to_string(path).map_err(|e| TuneError::file(path, &e))?;
    let (bom, text) = match raw.strip_prefix('\u{feff}') {
        Some(rest) => ("\u{feff}", rest.to_string()),
        None => ("", raw),
    };
    let crlf = text.contains("\r\n");
    if rewrite {
        let meta = std::fs::metadata(path).map_err(|e| TuneError::file(path, &e))?;
        if meta.permissions().readonly() {
            let why = "the file is read-only, so its gains cannot be written back; give --write OUT, or make it writable";
            return Err(TuneError::file(path, &why));
        }
    }
    Ok((text, bom, crlf))
}

/// One searched parameter: its name and range.
#[derive(Clone, Debug, PartialEq)]
pub struct Parameter {
    /// The key: `tracked` (every tracked gain), a sacrificed state's name, `ratio` (the
    /// paper objective's sacrificed gains over the tracked one), `sacrificed` (every sacrificed
    /// gain), `ki`, or a non-LABC kind's key.
    pub name: String,
    /// Smallest value.
    pub lower: f64,
    /// Largest value.
    pub upper: f64,
}

fn p(name: &str, lower: f64, upper: f64) -> Parameter {
    Parameter {
        name: name.to_string(),
        lower,
        upper,
    }
}

/// The searched parameters of a controller kind with `objective`, whose decided sacrificed
/// states (for a LABC kind) are `sacrificed`; `None` for a kind the tuner does not know.
pub fn parameters(
    kind: &str,
    objective: Objective,
    sacrificed: &[String],
) -> Option<Vec<Parameter>> {
    let discrete = matches!(
        kind,
        "labc-c2"
            | "labc-c3"
            | "labc-c5"
            | "labc-dynamic"
            | "labc-dynamic-predictive"
            | "labc-vessel"
            | "labc-vessel-predictive"
            | "labc"
    );
    let continuous = matches!(kind, "labc-c1" | "labc-c4");
    let mut out = if discrete || continuous {
        let (tracked, inner) = if discrete {
            ((0.0, 0.95), (0.0, 0.95))
        } else {
            ((0.2, 10.0), (0.2, 30.0))
        };
        let mut v = vec![p("tracked", tracked.0, tracked.1)];
        match objective {
            Objective::Constrained => {
                v.extend(sacrificed.iter().map(|n| p(n, inner.0, inner.1)));
            }
            Objective::Paper if discrete => v.push(p("ratio", 0.0, 1.0)),
            Objective::Paper => v.push(p("sacrificed", inner.0, inner.1)),
        }
        v
    } else {
        match kind {
            "kanayama" => vec![
                p("kx", 0.1, 10.0),
                p("ky", 0.1, 50.0),
                p("ktheta", 0.1, 20.0),
            ],
            "point-ahead" => vec![p("k", 0.1, 5.0), p("l", 0.05, 1.0), p("a", 0.05, 0.5)],
            "vfo" => vec![p("kp", 0.1, 5.0), p("kpsi", 0.1, 10.0)],
            "los-pid" => vec![
                p("lookahead", 1.0, 30.0),
                p("ks", 0.0, 1.0),
                p("kppsi", 0.2, 5.0),
                p("kdpsi", 0.2, 8.0),
            ],
            _ => return None,
        }
    };
    if kind == "labc-c5" {
        out.push(p("ki", 0.0, 2.0));
    }
    Some(out)
}

/// What one candidate's training run and design analysis found.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// The training cost (45); `+∞` when the run failed.
    pub cost: f64,
    /// The largest spectral radius of a LABC design on its own model over the motions and maps
    /// analysed, with where: the motion, the map and the slowest mode's states (`None` for
    /// other controllers, or when it was not reached).
    pub rho: Option<(f64, String)>,
    /// The fraction of the training run's samples after settling that were saturated.
    pub saturated: f64,
    /// The training run's chatter index after settling.
    pub chatter: f64,
    /// Why the candidate does not meet the constraints (`None`: it does, or they were not
    /// asked for).
    pub violation: Option<String>,
    /// It could not be judged: its gains were refused, a run failed, or its design could not be
    /// analysed (`violation` says which).
    pub broken: bool,
}

impl Evaluation {
    fn failed(why: String) -> Self {
        Evaluation {
            cost: f64::INFINITY,
            rho: None,
            saturated: f64::NAN,
            chatter: f64::NAN,
            violation: Some(why),
            broken: true,
        }
    }

    /// How far it is from meeting the constraints: the sum of what ρ, the saturated fraction and
    /// the chatter index exceed their bounds by (0 when it meets them), `+∞` when it could not
    /// be analysed or run.
    pub fn shortfall(&self) -> f64 {
        if self.feasible() {
            return 0.0;
        }
        let over = |v: f64, bound: f64| {
            if v.is_finite() {
                (v - bound).max(0.0)
            } else {
                0.0
            }
        };
        let rho = self.rho.as_ref().map_or(0.0, |r| over(r.0, RHO_BOUND));
        let total = rho + over(self.saturated, SATURATED_BOUND) + over(self.chatter, CHATTER_BOUND);
        if self.broken || total == 0.0 {
            f64::INFINITY
        } else {
            total
        }
    }

    /// Whether it meets the constraints.
    pub fn feasible(&self) -> bool {
        self.violation.is_none() && self.cost.is_finite()
    }

    /// `ρ 0.851 (a line at 0.3, Euler map), saturated 0.0 %, chatter 0.004` for notes.
    pub fn describe(&self) -> String {
        let rho = self
            .rho
            .as_ref()
            .map(|(r, at)| format!("ρ {r:.3} ({at}), "))
            .unwrap_or_default();
        format!(
            "{rho}saturated {:.1} % and chatter {:.4} after settling",
            100.0 * self.saturated,
            self.chatter
        )
    }
}

/// What a tuning run found.
#[derive(Clone, Debug)]
pub struct Tuned {
    /// The controller's name.
    pub controller: String,
    /// Its kind.
    pub kind: String,
    /// What was minimised.
    pub objective: Objective,
    /// The keys and values written into the file (the file's own when the design is
    /// infeasible).
    pub values: Vec<(String, f64)>,
    /// The training cost (45) with the file's gains, and with the tuned ones.
    pub cost: (f64, f64),
    /// The file's gains evaluated.
    pub before: Evaluation,
    /// The written gains evaluated.
    pub after: Evaluation,
    /// Training runs made.
    pub evaluations: usize,
    /// Why no gain in the ranges met the constraints (the file's gains are then kept).
    pub infeasible: Option<String>,
    /// The written gains on the scenario's own perturbed runs (`None` for an infeasible
    /// design).
    pub validation: Option<Validation>,
}

/// The training circle of a scenario (by its plant, at the scenario's mean reference speed
/// `speed`), as a `[reference]` table.
fn training_reference(doc: &DocumentMut, speed: f64) -> Table {
    let vessel = doc
        .get("plant")
        .and_then(|p| p.get("model"))
        .and_then(|m| m.as_str())
        == Some("vessel");
    let mut t = Table::new();
    t.insert("kind", value("circle"));
    let (center, radius) = if vessel {
        ([0.0, 30.0], 30.0)
    } else {
        ([0.0, 2.0], 1.0)
    };
    // A reference at rest: the robot's 0.15 m/s, the vessel's 1 m/s.
    let speed = if speed > 1e-6 {
        speed
    } else if vessel {
        1.0
    } else {
        0.15
    };
    let omega = crate::scenario::round4(speed / radius);
    let mut c = toml_edit::Array::new();
    c.push(center[0]);
    c.push(center[1]);
    t.insert("center", value(c));
    t.insert("radius", value(radius));
    t.insert("omega", value(omega));
    t.insert("phase", value(-std::f64::consts::FRAC_PI_2));
    t
}

/// The `[[controller]]` table named `name`.
fn controller_table<'a>(doc: &'a mut DocumentMut, name: &str) -> Option<&'a mut Table> {
    doc.get_mut("controller")?
        .as_array_of_tables_mut()?
        .iter_mut()
        .find(|t| t.get("name").and_then(|n| n.as_str()) == Some(name))
}

fn number(item: Option<&Item>) -> Option<f64> {
    let v = item?.as_value()?;
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// The tracked and the decided sacrificed gains' keys of a LABC controller.
type Groups = (Vec<String>, Vec<String>);

/// A searched point `x` (in `[0, 1]`) as the values it sets, each rounded to four
/// significant digits: `(key, value)` with the keys of the file (`integral.ki` for `K_I`).
fn values_of(params: &[Parameter], x: &[f64], labc: bool, groups: &Groups) -> Vec<(String, f64)> {
    let real: Vec<f64> = params
        .iter()
        .zip(x)
        .map(|(p, &u)| round4(p.lower + u.clamp(0.0, 1.0) * (p.upper - p.lower)))
        .collect();
    let get = |name: &str| params.iter().position(|p| p.name == name).map(|i| real[i]);
    if !labc {
        return params.iter().map(|p| p.name.clone()).zip(real).collect();
    }
    let kt = get("tracked").unwrap_or(0.0);
    let mut out: Vec<(String, f64)> = groups.0.iter().map(|n| (n.clone(), kt)).collect();
    for n in &groups.1 {
        let k = get(n)
            .or_else(|| get("ratio").map(|r| round4(kt * r)))
            .or_else(|| get("sacrificed"))
            .unwrap_or(kt);
        out.push((n.clone(), k));
    }
    if let Some(ki) = get("ki") {
        out.push(("integral.ki".into(), ki));
    }
    out
}

/// Sets `values` ([`values_of`]) on the controller table.
fn apply(table: &mut Table, values: &[(String, f64)], labc: bool) {
    if !labc {
        for (k, v) in values {
            set_number(table, k, *v);
        }
        return;
    }
    let gains: Vec<&(String, f64)> = values.iter().filter(|(k, _)| k != "integral.ki").collect();
    match table.get_mut("gains").and_then(Item::as_table_like_mut) {
        // The file's own `gains` (inline, dotted or a sub-table): values replaced in place, so
        // that its layout and comments stay.
        Some(existing) => {
            for (k, v) in gains {
                set_number(existing, k, *v);
            }
            table.remove("gain");
        }
        None => {
            let mut inline = InlineTable::new();
            for (k, v) in gains {
                inline.insert(k, (*v).into());
            }
            // One `gain` for all becomes the table, keeping the line's comments.
            let decor = table
                .get("gain")
                .and_then(Item::as_value)
                .map(|v| v.decor().clone());
            table.remove("gain");
            let mut item = toml_edit::Value::InlineTable(inline);
            if let Some(d) = decor {
                *item.decor_mut() = d;
            }
            table.insert("gains", Item::Value(item));
        }
    }
    if let Some((_, ki)) = values.iter().find(|(k, _)| k == "integral.ki") {
        match table.get_mut("integral").and_then(Item::as_table_like_mut) {
            Some(integral) => set_number(integral, "ki", *ki),
            None => {
                let mut integral = InlineTable::new();
                integral.insert("ki", (*ki).into());
                table.insert("integral", value(integral));
            }
        }
    }
}

/// Sets `key` of `table` to `v`, keeping the old value's comments and spacing where there is
/// one.
fn set_number(table: &mut dyn toml_edit::TableLike, key: &str, v: f64) {
    match table.get_mut(key).and_then(Item::as_value_mut) {
        Some(old) => {
            let decor = old.decor().clone();
            *old = v.into();
            *old.decor_mut() = decor;
        }
        None => {
            table.insert(key, value(v));
        }
    }
}

/// The file's value of each key of a LABC controller's gains (a `gains` table, inline, dotted
/// or a sub-table, or one `gain` for all), or of a non-LABC kind's key.
fn file_value(table: &Table, key: &str, labc: bool) -> Option<f64> {
    if !labc {
        return number(table.get(key));
    }
    if key == "integral.ki" {
        return number(table.get("integral")?.as_table_like()?.get("ki"));
    }
    table
        .get("gains")
        .and_then(|g| g.as_table_like())
        .and_then(|g| number(g.get(key)))
        .or_else(|| number(table.get("gain")))
}

/// The file's values as a point of the search box.
fn current(table: &Table, params: &[Parameter], labc: bool, groups: &Groups) -> Vec<f64> {
    let unit = |p: &Parameter, v: Option<f64>| {
        v.map_or(0.5, |v| {
            ((v - p.lower) / (p.upper - p.lower)).clamp(0.0, 1.0)
        })
    };
    let tracked = groups.0.first().and_then(|n| file_value(table, n, labc));
    let first_sacrificed = groups.1.first().and_then(|n| file_value(table, n, labc));
    params
        .iter()
        .map(|p| {
            let v = match p.name.as_str() {
                "tracked" if labc => tracked,
                "ratio" => match (tracked, first_sacrificed) {
                    (Some(t), Some(s)) if t > 0.0 => Some(s / t),
                    _ => None,
                },
                "sacrificed" if labc => first_sacrificed,
                "ki" if labc => file_value(table, "integral.ki", labc),
                other => file_value(table, other, labc),
            };
            unit(p, v)
        })
        .collect()
}

/// The constraint checks of one controller: its training scenario text is built per candidate.
struct Judge<'a> {
    path: &'a Path,
    name: &'a str,
    objective: Objective,
    /// The motions ρ is judged about: the scenario's own lines and circles, then the training
    /// circle.
    lines: Vec<Nominal>,
    circles: Vec<Nominal>,
    /// Perturbed copies of the training run each candidate also runs on, and the true plant's
    /// parameters they scale.
    robust: usize,
    robust_spread: f64,
    plant_params: Vec<String>,
}

/// The default spread of the perturbed training runs (the plant's parameters ×[1 ± 5 %], the
/// start ± 5 cm and ± 0.05 rad, the disturbances' size and phase), as `labc paper`'s.
pub const ROBUST_SPREAD: f64 = 0.05;

impl Judge<'_> {
    /// Evaluates the training scenario `text`. Unless `whole`, a candidate that is unstable
    /// about the lines is not run (the cheap analyses first).
    fn evaluate(&self, text: &str, whole: bool) -> Evaluation {
        let mut s = match Scenario::parse(text, self.path) {
            Ok(s) => s,
            Err(e) => return Evaluation::failed(format!("refused: {e}")),
        };
        s.retain(self.name);
        let constrained = self.objective == Objective::Constrained;
        let mut rho: Option<(f64, String)> = None;
        let mut broken = false;
        let mut judge = |r: Result<Option<String>, String>| match r {
            Ok(v) => v,
            Err(e) => {
                broken = true;
                Some(e)
            }
        };
        let mut violation = judge(self.radii(&s, &self.lines, &mut rho));
        if let (Some(why), true, false) = (&violation, constrained, whole) {
            return Evaluation {
                rho,
                broken,
                ..Evaluation::failed(why.clone())
            };
        }
        let run = match s.run() {
            Ok(mut r) if !r.is_empty() => r.swap_remove(0),
            Ok(_) => return Evaluation::failed("no run".into()),
            Err(e) => {
                return Evaluation {
                    rho,
                    ..Evaluation::failed(format!("the training run failed: {e}"))
                }
            }
        };
        let mut m = run.metrics.clone();
        // The perturbed copies (for the constrained objective): the mean cost, the worst
        // saturation and chatter.
        if self.robust > 0 && constrained {
            let doc: Result<DocumentMut, _> = text.parse();
            let names: Vec<&str> = self.plant_params.iter().map(String::as_str).collect();
            let draws = crate::sweep::SweepOptions {
                runs: self.robust,
                spread: self.robust_spread,
                seed: 0x7e57,
                duration: None,
            };
            let mut total = m.cost;
            for r in 0..self.robust {
                let run = doc
                    .as_ref()
                    .map_err(|e| e.to_string())
                    .map(|d| crate::sweep::draw(d, &names, r, &draws))
                    .and_then(|t| Scenario::parse(&t, self.path).map_err(|e| e.to_string()))
                    .and_then(|mut p| {
                        p.retain(self.name);
                        p.run().map_err(|e| e.to_string())
                    });
                match run {
                    Ok(mut runs) if !runs.is_empty() => {
                        let copy = runs.swap_remove(0);
                        if crate::sweep::lost(&copy) {
                            return Evaluation {
                                rho,
                                ..Evaluation::failed(format!(
                                    "the training run failed: perturbed copy {} ended {:.2} m off",
                                    r + 1,
                                    crate::sweep::final_error(&copy)
                                ))
                            };
                        }
                        let q = copy.metrics;
                        total += q.cost;
                        m.saturated_after_settle =
                            m.saturated_after_settle.max(q.saturated_after_settle);
                        m.chatter = m.chatter.max(q.chatter);
                    }
                    other => {
                        let why = other.err().unwrap_or_else(|| "no run".into());
                        return Evaluation {
                            rho,
                            ..Evaluation::failed(format!(
                                "the training run failed: perturbed copy {}: {why}",
                                r + 1
                            ))
                        };
                    }
                }
            }
            m.cost = total / (self.robust + 1) as f64;
        }
        if violation.is_none() && m.saturated_after_settle > SATURATED_BOUND {
            violation = Some(format!(
                "saturated on {:.1} % of the samples after settling (> {:.0} %)",
                100.0 * m.saturated_after_settle,
                100.0 * SATURATED_BOUND
            ));
        }
        if violation.is_none() && m.chatter > CHATTER_BOUND {
            violation = Some(format!(
                "chatter index {:.4} after settling (> {CHATTER_BOUND})",
                m.chatter
            ));
        }
        if violation.is_none() || whole {
            let circles = judge(self.radii(&s, &self.circles, &mut rho));
            violation = violation.or(circles);
        }
        Evaluation {
            cost: if m.cost.is_finite() {
                m.cost
            } else {
                f64::INFINITY
            },
            rho,
            saturated: m.saturated_after_settle,
            chatter: m.chatter,
            violation: if constrained { violation } else { None },
            broken: constrained && broken,
        }
    }

    /// Updates `rho` with the design's spectral radii about `motions`; why they break the
    /// bound, if they do, or why they could not be analysed.
    fn radii(
        &self,
        s: &Scenario,
        motions: &[Nominal],
        rho: &mut Option<(f64, String)>,
    ) -> Result<Option<String>, String> {
        if motions.is_empty() {
            return Ok(None);
        }
        Ok(match s.design_radii(self.name, motions) {
            Ok(None) => None,
            Ok(Some(list)) => {
                for r in list {
                    if rho.as_ref().is_none_or(|(v, _)| r.spectral_radius > *v) {
                        *rho = Some((r.spectral_radius, where_(&r)));
                    }
                }
                match rho {
                    Some((v, at)) if *v > RHO_BOUND => {
                        Some(format!("ρ {v:.4} > {RHO_BOUND} ({at})"))
                    }
                    _ => None,
                }
            }
            Err(e) => return Err(format!("not analysed: {e}")),
        })
    }
}

/// `a line at 0.3, Euler map; slowest mode in x, y`.
fn where_(r: &DesignRadius) -> String {
    format!(
        "{}{}; slowest mode in {}",
        describe_motion(&r.motion),
        if r.on_flow { ", on the flow" } else { "" },
        r.slowest_in
    )
}

/// Why no candidate met the constraints: the constraint the best candidates still missed.
fn infeasibility(log: &[Evaluation], labc: bool) -> String {
    let n = log.len();
    // Stable on its own model (a controller that is not a LABC design always is).
    let rho_ok = |e: &&Evaluation| !labc || e.rho.as_ref().is_some_and(|(r, _)| *r <= RHO_BOUND);
    let analysed: Vec<&Evaluation> = log.iter().filter(|e| e.rho.is_some()).collect();
    if !analysed.is_empty() && !log.iter().any(|e| rho_ok(&e)) {
        let best = analysed
            .iter()
            .min_by(|a, b| {
                let r = |e: &Evaluation| e.rho.as_ref().map_or(f64::INFINITY, |r| r.0);
                r(a).total_cmp(&r(b))
            })
            .expect("not empty");
        let (r, at) = best.rho.as_ref().expect("analysed");
        let unanalysed = n - analysed.len();
        return format!(
            "its spectral radius on its own model is above {RHO_BOUND} at every one of the {n} gains tried: at least {r:.4} (about {at}){}",
            if unanalysed > 0 {
                format!("; {unanalysed} could not be analysed")
            } else {
                String::new()
            }
        );
    }
    let ran: Vec<&Evaluation> = log
        .iter()
        .filter(rho_ok)
        .filter(|e| !e.broken && e.saturated.is_finite())
        .collect();
    if ran.is_empty() {
        let first = log.iter().find(rho_ok).or(log.first());
        return format!(
            "at every one of the {n} gains tried{} a training run failed, ended off its reference or could not be judged (the first: {})",
            if labc {
                " whose spectral radius on its own model met the bound"
            } else {
                ""
            },
            first.and_then(|e| e.violation.clone()).unwrap_or_default()
        );
    }
    let least = |f: fn(&Evaluation) -> f64| ran.iter().map(|e| f(e)).fold(f64::INFINITY, f64::min);
    let sat = least(|e| e.saturated);
    if sat > SATURATED_BOUND {
        return format!(
            "at every one of the {n} gains tried it is saturated on more than {:.0} % of the samples after settling (at least {:.1} %)",
            100.0 * SATURATED_BOUND,
            100.0 * sat
        );
    }
    let calm: Vec<&&Evaluation> = ran
        .iter()
        .filter(|e| e.saturated <= SATURATED_BOUND)
        .collect();
    let chatter = calm.iter().map(|e| e.chatter).fold(f64::INFINITY, f64::min);
    if chatter > CHATTER_BOUND {
        return format!(
            "at every one of the {n} gains tried that saturates little its chatter index is above {CHATTER_BOUND} (at least {chatter:.4})"
        );
    }
    format!(
        "every one of the {n} gains tried misses a constraint: {}",
        log.iter()
            .find_map(|e| e.violation.clone())
            .unwrap_or_default()
    )
}

/// Tunes controller `name` of the scenario file `path` with `budget` training runs, the
/// constrained objective, and writes the tuned gains into `write` (the scenario file itself
/// when `None`); `tick` after each run.
///
/// # Errors
/// As [`tune_with`].
pub fn tune(
    path: &Path,
    name: &str,
    budget: usize,
    write: Option<&Path>,
    tick: &dyn Fn(),
) -> Result<Tuned, TuneError> {
    tune_with(
        path,
        name,
        &TuneOptions {
            write,
            ..TuneOptions::new(budget)
        },
        tick,
    )
}

/// Tunes controller `name` of the scenario file `path` as `opts` say; `tick` after each run.
/// An infeasible design (no candidate met the constraints) is `Ok` with
/// [`Tuned::infeasible`] set: its gains are left, and the note says why.
///
/// # Errors
/// A file that does not read or parse, an unknown controller or a kind the tuner does not know,
/// a budget of 0, or an I/O error writing the result (the file is then unchanged).
pub fn tune_with(
    path: &Path,
    name: &str,
    opts: &TuneOptions,
    tick: &dyn Fn(),
) -> Result<Tuned, TuneError> {
    opts.check()?;
    let (text, bom, crlf) = read_scenario_file(path, opts.write.is_none())?;
    // The file must be a valid scenario as it stands.
    let scenario = Scenario::parse(&text, path)?;
    let mut doc: DocumentMut = text.parse().map_err(|e| TuneError::file(path, &e))?;
    let mut training = doc.clone();
    training.insert(
        "reference",
        Item::Table(training_reference(&doc, scenario.mean_reference_speed())),
    );
    let table = controller_table(&mut doc, name).ok_or_else(|| {
        TuneError::file(path, &format_args!("no `[[controller]]` named `{name}`"))
    })?;
    let kind = table
        .get("kind")
        .and_then(|k| k.as_str())
        .unwrap_or_default()
        .to_string();
    let labc = kind == "labc" || kind.starts_with("labc-");
    // A LABC controller's gains are keyed by its tracked and decided sacrificed states.
    let groups: Groups = if labc {
        scenario
            .controller_names(name)
            .ok_or_else(|| TuneError::file(path, &format_args!("no controller `{name}`")))?
    } else {
        (Vec::new(), Vec::new())
    };
    let params =
        parameters(&kind, opts.objective, &groups.1).ok_or_else(|| TuneError::UnknownKind {
            controller: name.to_string(),
            kind: kind.clone(),
        })?;
    let start = current(table, &params, labc, &groups);
    // The values the file gives (a key it leaves out takes the kind's default).
    let file_values: Vec<(String, f64)> = values_of(&params, &start, labc, &groups)
        .into_iter()
        .filter_map(|(k, _)| Some((k.clone(), file_value(table, &k, labc)?)))
        .collect();
    let training_scenario = Scenario::parse(&training.to_string(), path)?;
    let circles: Vec<Nominal> = scenario
        .nominal_motions()
        .into_iter()
        .chain(training_scenario.nominal_motions())
        .filter(|m| matches!(m, Nominal::Circle { .. }))
        .collect();
    let judge = Judge {
        path,
        name,
        objective: opts.objective,
        lines: vec![scenario.nominal_motions()[0]],
        circles,
        robust: opts.robust,
        robust_spread: opts.robust_spread,
        plant_params: scenario.plant_parameter_names(),
    };
    let mut log: Vec<Evaluation> = Vec::new();
    // `None`: the file's gains as they are (keys it leaves out at their defaults).
    let evaluate = |values: Option<&[(String, f64)]>, log: &mut Vec<Evaluation>| -> f64 {
        tick();
        let mut d = training.clone();
        if let Some(values) = values {
            apply(
                controller_table(&mut d, name).expect("found above"),
                values,
                labc,
            );
        }
        let e = judge.evaluate(&d.to_string(), log.is_empty());
        let v = if e.feasible() || (opts.objective == Objective::Paper && e.cost.is_finite()) {
            e.cost
        } else {
            f64::INFINITY
        };
        log.push(e);
        v
    };
    // The file's gains as they are.
    let before_cost = evaluate(None, &mut log);
    let before = log[0].clone();
    let (best, best_cost) = search(
        &mut |x, log| evaluate(Some(&values_of(&params, x, labc, &groups)), log),
        &mut log,
        (start.clone(), before_cost),
        opts,
    );
    let evaluations = log.len();
    let feasible = best_cost.is_finite();
    // The file's gains stay (as its text has them) unless the search found better ones.
    let keep = !feasible || before_cost <= best_cost;
    let (values, after) = if keep {
        (file_values.clone(), before.clone())
    } else {
        let v = values_of(&params, &best, labc, &groups);
        let e = log
            .iter()
            .rev()
            .find(|e| e.cost == best_cost)
            .cloned()
            .unwrap_or_else(|| before.clone());
        (v, e)
    };
    let infeasible = (!feasible).then(|| infeasibility(&log, labc));
    if !keep {
        apply(
            controller_table(&mut doc, name).expect("found above"),
            &values,
            labc,
        );
    }
    let validation = infeasible
        .is_none()
        .then(|| validate(&doc, name, path))
        .flatten();
    let note = tune_note(
        name,
        opts,
        labc,
        infeasible.as_deref(),
        (&before, &after),
        validation.as_ref(),
    );
    set_note(
        controller_table(&mut doc, name).expect("found above"),
        &note,
    );
    write_back(&doc, path, opts.write, (bom, crlf))?;
    Ok(Tuned {
        controller: name.to_string(),
        kind,
        objective: opts.objective,
        values,
        cost: (before.cost, after.cost),
        before,
        after,
        evaluations,
        infeasible,
        validation,
    })
}

/// Why `labc tune` tuned nothing (the scenario file is then unchanged).
#[derive(Clone, Debug, PartialEq)]
pub enum TuneError {
    /// An option is out of range: which, and why.
    Option {
        /// The option (`--budget`, `--robust-spread`).
        option: &'static str,
        /// Why its value is refused.
        message: String,
    },
    /// The scenario file cannot be read, is not TOML, may not be rewritten or has no such
    /// controller.
    File {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// The scenario (or its training copy) does not parse or is refused.
    Scenario(ScenarioError),
    /// The controller's kind has no tunable parameters.
    UnknownKind {
        /// The controller's name.
        controller: String,
        /// Its kind.
        kind: String,
    },
    /// The tuned file cannot be written.
    Write(WriteError),
}

impl TuneError {
    /// The scenario file `path` cannot be read, parsed as TOML, or rewritten, or lacks the
    /// controller: why.
    fn file(path: &Path, e: &dyn std::fmt::Display) -> Self {
        TuneError::File {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }
}

impl std::fmt::Display for TuneError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TuneError::Option { option, message } => write!(f, "{option} {message}"),
            TuneError::File { path, message } => write!(f, "{}: {message}", path.display()),
            TuneError::Scenario(e) => e.fmt(f),
            TuneError::UnknownKind { controller, kind } => write!(
                f,
                "controller `{controller}`: the tuner does not know kind `{kind}`"
            ),
            TuneError::Write(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for TuneError {}

impl From<ScenarioError> for TuneError {
    fn from(e: ScenarioError) -> Self {
        TuneError::Scenario(e)
    }
}

impl From<WriteError> for TuneError {
    fn from(e: WriteError) -> Self {
        TuneError::Write(e)
    }
}

/// Puts `note` above the controller's `name` key, in place of an earlier tuner's note.
fn set_note(table: &mut Table, note: &str) {
    if let Some(mut key) = table.key_mut("name") {
        let decor = key.leaf_decor_mut();
        let prefix = decor
            .prefix()
            .and_then(|p| p.as_str())
            .unwrap_or("")
            .lines()
            .filter(|l| {
                let l = l.trim_start();
                !l.starts_with("# Gains tuned by") && !l.starts_with("# Not tuned:")
            })
            .map(|l| format!("{l}\n"))
            .collect::<String>();
        decor.set_prefix(format!("{prefix}{note}"));
    }
}

/// Writes the tuned document into the scenario file (its links, mode and owner stay) or into
/// `write`, with the file's byte-order mark and line ends.
fn write_back(
    doc: &DocumentMut,
    path: &Path,
    write: Option<&Path>,
    (bom, crlf): (&str, bool),
) -> Result<(), TuneError> {
    let mut out = doc.to_string();
    if crlf {
        out = out.replace("\r\n", "\n").replace('\n', "\r\n");
    }
    let out = format!("{bom}{out}");
    match write {
        // Into the scenario file itself: its links, mode and owner stay.
        None => labc_core::csv_io::rewrite(path, out.as_bytes()).map_err(|e| {
            let shown = format!("{}: ", path.display());
            TuneError::Write(WriteError::new(
                path,
                e.0.strip_prefix(&shown).unwrap_or(&e.0),
            ))
        }),
        Some(target) => Ok(write_file(target, out.as_bytes())?),
    }
}

/// The comment the tuner writes above the controller: the command, the training, the cost
/// before and after and the constraints held, or why it found nothing.
fn tune_note(
    name: &str,
    opts: &TuneOptions,
    labc: bool,
    infeasible: Option<&str>,
    (before, after): (&Evaluation, &Evaluation),
    validation: Option<&Validation>,
) -> String {
    let mut flags = opts.objective.flag().to_string();
    // The copies are written out even at the default, so that the command stays the one that
    // tuned the gains when the default changes.
    if opts.objective == Objective::Constrained {
        flags += &format!(" --robust {}", opts.robust);
    }
    if opts.objective == Objective::Constrained
        && opts.robust > 0
        && opts.robust_spread != ROBUST_SPREAD
    {
        flags += &format!(" --robust-spread {}", opts.robust_spread);
    }
    let command = format!(
        "`labc tune --controller {name} --budget {}{flags}`",
        opts.budget,
    );
    // The constraints that apply to this controller, and where the runs were.
    let rho_part = if labc {
        format!("ρ ≤ {RHO_BOUND} on its own model, ")
    } else {
        String::new()
    };
    let constraints = format!(
        "{rho_part}saturated at most {:.0} % and chatter at most {CHATTER_BOUND} after settling",
        100.0 * SATURATED_BOUND
    );
    let training = match opts.robust {
        0 => "training circle".to_string(),
        1 => "training circle and 1 perturbed copy".to_string(),
        n => format!("training circle and {n} perturbed copies"),
    };
    let training = if opts.robust > 0 && opts.robust_spread != ROBUST_SPREAD {
        format!("{training} (spread {})", opts.robust_spread)
    } else {
        training
    };
    match (infeasible, opts.objective) {
        (Some(why), _) => format!(
            "# Not tuned: {command} found no gain in its range that meets the constraints ({constraints}, on the {training}): {why}. Its gains are the documented ones above.\n"
        ),
        (None, Objective::Constrained) => {
            // A file's gains that broke a constraint are why a dearer cost was taken.
            let broke = match &before.violation {
                Some(why) => format!(" (the file's gains broke a constraint: {why})"),
                None => String::new(),
            };
            format!(
                "# Gains tuned by {command}: {training}, cost (45) {:.4}{broke} -> {:.4}; held: {constraints} ({}){}.\n",
                before.cost,
                after.cost,
                after.describe(),
                scenario_runs(validation)
            )
        }
        (None, Objective::Paper) => format!(
            "# Gains tuned by {command}: training circle, cost (45) {:.4} -> {:.4}; unconstrained ({}){}.\n",
            before.cost,
            after.cost,
            after.describe(),
            scenario_runs(validation)
        ),
    }
}

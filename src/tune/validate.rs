//! How tuned gains fare on the scenario's own perturbed runs, beyond the training circle the
//! search ran on: reported in the tune's note, not a constraint of the search.

use super::{CHATTER_BOUND, ROBUST_SPREAD, SATURATED_BOUND};
use std::path::Path;
use toml_edit::DocumentMut;

/// The perturbed runs of the scenario itself that tuned gains are checked on: the draws
/// `labc paper` makes by default (spread [`ROBUST_SPREAD`], seed 1; `labc sweep --runs 32
/// --spread 0.05` makes the same).
pub const VALIDATION_RUNS: usize = 32;

/// How written gains fare on the scenario's own reference, beyond the training circle the
/// search ran on: its [`VALIDATION_RUNS`] perturbed runs, the controller alone. It is reported,
/// not a constraint of the search.
#[derive(Clone, Debug, PartialEq)]
pub struct Validation {
    /// Runs made.
    pub runs: usize,
    /// Runs that failed (the controller erred, the plant diverged, or the run ended more than
    /// 1 m off).
    pub failed: usize,
    /// Runs over a bound after settling: saturated more than [`SATURATED_BOUND`] or a chatter
    /// index above [`CHATTER_BOUND`].
    pub over: usize,
    /// The largest saturated fraction after settling over the runs that did not fail.
    pub worst_saturated: f64,
    /// The largest chatter index after settling over the runs that did not fail.
    pub worst_chatter: f64,
}

impl Validation {
    /// `in all 32 within the bounds (worst: saturated 0.0 %, chatter 0.0023)` for notes.
    pub fn describe(&self) -> String {
        let worst = format!(
            "worst: saturated {:.1} %, chatter {:.4}",
            100.0 * self.worst_saturated,
            self.worst_chatter
        );
        if self.over == 0 && self.failed == 0 {
            format!("in all {} within the bounds ({worst})", self.runs)
        } else {
            format!(
                "{} of {} over a bound and {} failed ({worst})",
                self.over, self.runs, self.failed
            )
        }
    }
}

/// The written gains (in `doc`) of controller `name` on [`VALIDATION_RUNS`] perturbed runs of
/// the scenario; `None` when the runs cannot be made (the scenario was checked before, so only
/// an internal refusal).
pub(super) fn validate(doc: &DocumentMut, name: &str, path: &Path) -> Option<Validation> {
    let mut alone = doc.clone();
    alone
        .get_mut("controller")?
        .as_array_of_tables_mut()?
        .retain(|t| t.get("name").and_then(|n| n.as_str()) == Some(name));
    let draws = crate::sweep::SweepOptions {
        runs: VALIDATION_RUNS,
        spread: ROBUST_SPREAD,
        seed: 1,
        duration: None,
    };
    let summarise = |r: &crate::scenario::RunResult| {
        (!crate::sweep::lost(r)).then_some((r.metrics.saturated_after_settle, r.metrics.chatter))
    };
    let (_, runs) =
        crate::sweep::run_draws(&alone.to_string(), path, &draws, &summarise, &|| {}).ok()?;
    let done: Vec<(f64, f64)> = runs.iter().filter_map(|d| d.first()?.flatten()).collect();
    Some(Validation {
        runs: runs.len(),
        failed: runs.len() - done.len(),
        over: done
            .iter()
            .filter(|(s, c)| *s > SATURATED_BOUND || *c > CHATTER_BOUND)
            .count(),
        worst_saturated: done.iter().map(|d| d.0).fold(0.0, f64::max),
        worst_chatter: done.iter().map(|d| d.1).fold(0.0, f64::max),
    })
}

/// `; on the scenario's own 32 perturbed runs: …`, as a tune's note and `labc tune` end their
/// line (nothing without runs).
pub fn scenario_runs(validation: Option<&Validation>) -> String {
    validation.map_or_else(String::new, |v| {
        format!(
            "; on the scenario's own {} perturbed runs: {}",
            v.runs,
            v.describe()
        )
    })
}

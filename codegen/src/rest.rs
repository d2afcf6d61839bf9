//! Warnings before a run: where a derived design's very first step meets a vanishing pivot or
//! fails from rest.
//!
//! A design can derive and still be unable to decide what it is meant to, because a pivot it
//! divides by (the coefficient of a row's unknown) vanishes where the plant starts: a ship whose
//! sway is decided through its surge, `−m11 u / m22`, cannot decide its sway from rest (the step
//! holds it, flagged, or fails with `no_solution = error`). The check here steps the design
//! once, by interpretation, from every state at 0 (at rest) onto a reference leaving the origin in
//! a generic direction, and reports the row whose pivot vanishes or whose numeric block does not
//! converge there. [`screen`] steps it from rest away from the origin and from random states too:
//! what the structure choice compares.

use crate::interpret::Interpreter;
use crate::Derived;
use labc_core::StepError;

/// Generic values for the parameters when none are given: distinct, positive, away from
/// coincidences (`a − b` vanishing at `a = b = 1`).
fn generic_params(n: usize) -> Vec<f64> {
    (0..n).map(|i| 0.83 + 0.137 * i as f64).collect()
}

/// The warnings of a design's first step from rest (every state 0, the tracked references
/// leaving 0 at generic, small rates): one line per failure, empty when it commands there or has
/// no controller. `params` are the model's parameters in declaration order (generic values
/// when `None`).
pub fn rest_warnings(d: &Derived, params: Option<&[f64]>) -> Vec<String> {
    let from = "from rest (every state 0) onto a moving reference";
    first_step_failure(d, params)
        .map(|e| {
            failure_line(&e, from, |row, state| {
                let there = match d.controller.as_ref().map(|c| c.program.no_solution) {
                    Some(crate::model::NoSolution::Error) => {
                        "the design cannot command a plant that starts at rest".to_string()
                    }
                    _ => "there the row's unknown takes its least-squares best (a sacrificed state is held where it is measured, an input is 0) and the step is flagged as clamped".to_string(),
                };
                format!(
                    "the pivot of row `{row}` vanishes {from}: {there} (declared `internal {{ {state} }}`, {state} is measured instead of decided there)"
                )
            })
        })
        .into_iter()
        .collect()
}

/// The warnings of a design's first step from a given start (a scenario's initial state, in the
/// design model's state order) onto tracked references that leave `from` (their values at the
/// start) at generic, small rates: one line when a pivot vanishes or the numeric block does not
/// converge there, empty when it commands (or there is no controller). `params` as for
/// [`rest_warnings`].
pub fn start_warnings(
    d: &Derived,
    params: Option<&[f64]>,
    state: &[f64],
    from: &[f64],
) -> Vec<String> {
    let at = "at the initial state";
    first_step(d, params, state, Some(from))
        .err()
        .map(|e| {
            failure_line(&e, at, |row, state| {
                format!(
                    "the pivot of row `{row}` vanishes {at}: {state} cannot be decided there (the step holds it where it is measured, flagged, or fails with `no_solution = error`)"
                )
            })
        })
        .into_iter()
        .collect()
}

/// One warning line for a first step that failed `at` somewhere: `vanishes(row, state)` words a
/// vanishing pivot, the other failures are worded alike for every start.
fn failure_line(e: &StepError, at: &str, vanishes: impl FnOnce(&str, &str) -> String) -> String {
    match e {
        StepError::Singular { row } => vanishes(row, row_state(row)),
        StepError::NoConvergence { row } => {
            format!("the numeric solve of the block of row `{row}` does not converge {at}")
        }
        e => format!("its first step {at} fails: {e}"),
    }
}

/// The state of a row's name: `v` of `der(v)`.
pub fn row_state(row: &str) -> &str {
    row.strip_prefix("der(")
        .and_then(|r| r.strip_suffix(')'))
        .unwrap_or(row)
}

/// Why the design's first step from rest fails ([`rest_warnings`]), or `None` when it commands
/// there (or there is no controller to step).
pub fn first_step_failure(d: &Derived, params: Option<&[f64]>) -> Option<StepError> {
    let nx = d.model.states.len();
    first_step(d, params, &vec![0.0; nx], None).err()
}

/// The design's first step (a fresh controller, gains 0.5, or 1/s in continuous time) from
/// `state`, onto tracked references that leave `from` (the origin when `None`) in a generic
/// direction at small rates. `Ok` when it commands, and when there is no controller to step.
fn first_step(
    d: &Derived,
    params: Option<&[f64]>,
    state: &[f64],
    from: Option<&[f64]>,
) -> Result<(), StepError> {
    let Some(c) = d.controller.as_ref() else {
        return Ok(());
    };
    let p = &c.program;
    let params = params.map_or_else(|| generic_params(d.model.params.len()), <[f64]>::to_vec);
    let gain = if p.continuous() { 1.0 } else { 0.5 };
    let gains = vec![gain; p.gain_states.len()];
    let Ok(mut interp) = Interpreter::new(&d.model, p, &params, &gains, 0.1, None) else {
        return Ok(());
    };
    // A vanishing pivot is what is looked for, even where the design would take its fallback.
    interp.set_strict_pivots(true);
    let nu = d.model.inputs.len();
    let nt = d.model.design.as_ref().map_or(0, |g| g.tracked.len());
    let now = from.map_or_else(|| vec![0.0; nt], <[f64]>::to_vec);
    // The next references (a continuous design reads them as rates): a generic direction.
    let rate: Vec<f64> = (0..nt).map(|i| 0.031 - 0.013 * i as f64).collect();
    let next: Vec<f64> = if p.continuous() {
        rate.clone()
    } else {
        now.iter().zip(&rate).map(|(z, r)| z + 0.1 * r).collect()
    };
    let accel = if p.reads_accelerations() {
        vec![0.0; nt]
    } else {
        Vec::new()
    };
    let ahead: Vec<f64> = (0..p.ahead())
        .flat_map(|k| {
            let now = &now;
            rate.iter()
                .enumerate()
                .map(move |(i, r)| now[i] + 0.1 * r * (k + 2) as f64)
        })
        .collect();
    let mut command = vec![0.0; nu];
    interp.step_ahead_into(
        state,
        &now,
        &next,
        &accel,
        &ahead,
        &vec![None; nu],
        &mut command,
    )
}

/// How many random states [`screen`] steps a design from.
pub const RANDOM_STATES: usize = 20;

/// How a design's first step fares where a plant may start: what the structure choice compares.
#[derive(Clone, Debug)]
pub struct Screening {
    /// Why the first step from the zero state (every state 0) fails, if it does.
    pub zero: Option<StepError>,
    /// Why the first step from rest away from the origin fails, if it does: the tracked states
    /// at generic positions, every other state 0.
    pub rest: Option<StepError>,
    /// Of [`RANDOM_STATES`] random states (each state in ±1.5, the references leaving the
    /// tracked states' values), how many the first step fails at.
    pub random_failures: usize,
}

impl Screening {
    /// Lower is better: failures from the zero state and from rest, then at random states.
    pub fn score(&self) -> (usize, usize) {
        (
            usize::from(self.zero.is_some()) + usize::from(self.rest.is_some()),
            self.random_failures,
        )
    }
}

impl std::fmt::Display for Screening {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let at = |e: &Option<StepError>| match e {
            None => "commands".to_string(),
            Some(StepError::Singular { row }) => format!("stops: the pivot of row {row} vanishes"),
            Some(StepError::NoConvergence { row }) => {
                format!("stops: the block of row {row} does not converge")
            }
            Some(e) => format!("stops: {e}"),
        };
        write!(
            f,
            "from the zero state it {}; from rest away from the origin it {}; it commands at {} of {RANDOM_STATES} random states",
            at(&self.zero),
            at(&self.rest),
            RANDOM_STATES - self.random_failures
        )
    }
}

/// Steps a design's first step from the zero state, from rest away from the origin and from
/// [`RANDOM_STATES`] random states (a fixed stream, so that the choice is the same on every
/// build); `None` when there is no controller. `params` as for [`rest_warnings`].
pub fn screen(d: &Derived, params: Option<&[f64]>) -> Option<Screening> {
    d.controller.as_ref()?;
    let nx = d.model.states.len();
    let tracked = d.model.design.as_ref().map_or(&[][..], |g| &g.tracked[..]);
    let zero = first_step(d, params, &vec![0.0; nx], None).err();
    let mut state = vec![0.0; nx];
    let from: Vec<f64> = (0..tracked.len()).map(|k| 0.71 - 0.43 * k as f64).collect();
    for (k, &i) in tracked.iter().enumerate() {
        state[i] = from[k];
    }
    let rest = first_step(d, params, &state, Some(&from)).err();
    let mut stream = crate::patterns::unit_stream(0x1abc);
    let mut unit = move || stream() * 2.0 - 1.0;
    let mut random_failures = 0;
    for _ in 0..RANDOM_STATES {
        let state: Vec<f64> = (0..nx).map(|_| 1.5 * unit()).collect();
        let from: Vec<f64> = tracked.iter().map(|&i| state[i] + 0.2 * unit()).collect();
        if first_step(d, params, &state, Some(&from)).is_err() {
            random_failures += 1;
        }
    }
    Some(Screening {
        zero,
        rest,
        random_failures,
    })
}

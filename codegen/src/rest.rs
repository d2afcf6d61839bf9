//! Warnings before a run: where a derived design's very first step fails from rest.
//!
//! A design can derive and still be unable to command the plant it is meant for, because a
//! pivot it divides by (the coefficient of a row's unknown) vanishes where the plant starts: a
//! ship whose sway is decided through its surge, `−m11 u / m22`, cannot command from rest. The
//! check here steps the design once, by interpretation, from every state at 0 (at rest) onto a
//! reference leaving the origin in a generic direction, and reports the row whose pivot
//! vanishes or whose numeric block does not converge there.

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
    match first_step_failure(d, params) {
        None => Vec::new(),
        Some(StepError::Singular { row }) => {
            let state = row_state(row);
            vec![format!(
                "the pivot of row `{row}` vanishes {from}: the design cannot command a plant that starts at rest (declared `internal {{ {state} }}`, {state} is measured instead of decided there)"
            )]
        }
        Some(StepError::NoConvergence { row }) => vec![format!(
            "the numeric solve of the block of row `{row}` does not converge {from}"
        )],
        Some(e) => vec![format!("its first step {from} fails: {e}")],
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
    let c = d.controller.as_ref()?;
    let p = &c.program;
    let params = params.map_or_else(|| generic_params(d.model.params.len()), <[f64]>::to_vec);
    let gain = if p.continuous() { 1.0 } else { 0.5 };
    let gains = vec![gain; p.gain_states.len()];
    let mut interp = Interpreter::new(&d.model, p, &params, &gains, 0.1, None).ok()?;
    let (nx, nu) = (d.model.states.len(), d.model.inputs.len());
    let nt = d.model.design.as_ref().map_or(0, |g| g.tracked.len());
    let state = vec![0.0; nx];
    let now = vec![0.0; nt];
    // The next references (a continuous design reads them as rates): a generic direction.
    let rate: Vec<f64> = (0..nt).map(|i| 0.031 - 0.013 * i as f64).collect();
    let next: Vec<f64> = if p.continuous() {
        rate.clone()
    } else {
        rate.iter().map(|r| 0.1 * r).collect()
    };
    let accel = if p.reads_accelerations() {
        vec![0.0; nt]
    } else {
        Vec::new()
    };
    let ahead: Vec<f64> = (0..p.ahead())
        .flat_map(|k| rate.iter().map(move |r| 0.1 * r * (k + 2) as f64))
        .collect();
    let mut command = vec![0.0; nu];
    interp
        .step_ahead_into(
            &state,
            &now,
            &next,
            &accel,
            &ahead,
            &vec![None; nu],
            &mut command,
        )
        .err()
}

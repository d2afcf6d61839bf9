//! Errors of controller construction and of a controller step.

use core::fmt;

pub use crate::portable::DesignError;

impl std::error::Error for DesignError {}

/// A controller step could not produce a command; the controller's memory is left unchanged.
#[derive(Clone, Debug, PartialEq)]
pub enum StepError {
    /// A measured value or a reference is NaN or infinite.
    NonFinite {
        /// What was non-finite: `"state"`, `"reference"`, `"reference (next)"`, ….
        what: &'static str,
        /// The name of the quantity.
        name: &'static str,
        /// The value.
        value: f64,
    },
    /// The pivot of a row (the coefficient of its unknown) vanished at this state.
    Singular {
        /// The row, e.g. `der(theta)`.
        row: &'static str,
    },
    /// A row has no exact solution at this state: the value its function must take is outside
    /// the function's range (e.g. `sin s = 1.5`).
    OutOfRange {
        /// The row, e.g. `der(theta)`.
        row: &'static str,
    },
    /// The numeric solve of a block did not converge: the block has no exact solution near the
    /// previous one (or a value was not finite).
    NoConvergence {
        /// The block's first row, e.g. `der(a)`.
        row: &'static str,
    },
    /// The computed command was not finite (an overflow); nothing is output.
    NonFiniteCommand {
        /// The input whose command overflowed.
        input: &'static str,
    },
    /// A constrained solve failed and there is no feasible command to fall back on (or the
    /// fallback is to fail): [`crate::constrain::Constrained`].
    Constraint(crate::constrain::ConstraintError),
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::NonFinite { what, name, value } => write!(f, "{what} `{name}` is {value}"),
            StepError::Singular { row } => write!(
                f,
                "row `{row}` is singular at this state (its pivot is zero)"
            ),
            StepError::OutOfRange { row } => write!(
                f,
                "row `{row}` has no exact solution at this state (outside its function's range)"
            ),
            StepError::NoConvergence { row } => write!(
                f,
                "the numeric solve of the block of row `{row}` did not converge"
            ),
            StepError::NonFiniteCommand { input } => {
                write!(f, "the command for `{input}` is not finite")
            }
            StepError::Constraint(e) => write!(f, "constrained command: {e}"),
        }
    }
}

impl std::error::Error for StepError {}

//! The part of a standalone controller's runtime that the labc runtime crate defines with its
//! own error types: the step error and `Option`/`Result` under the names
//! generated code uses. Written against `core` alone; `labc emit` copies it after the portable
//! runtime (whose solvers the controller calls), with `f32` for `f64` where asked.

pub use core::option::Option;
pub use core::result::Result;

/// Why a control step produced no command. The controller's memory is unchanged.
#[derive(Clone, Debug, PartialEq)]
pub enum StepError {
    /// An input to the step is not finite.
    NonFinite {
        /// What kind of input (`"state"`, `"reference"`, …).
        what: &'static str,
        /// Its name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A pivot of the row's closed form vanished at this state.
    Singular {
        /// The row, as `der(state)`.
        row: &'static str,
    },
    /// The row's function has no inverse at this value.
    OutOfRange {
        /// The row, as `der(state)`.
        row: &'static str,
    },
    /// The numeric solve of the row's block did not converge.
    NoConvergence {
        /// The block's first row, as `der(state)`.
        row: &'static str,
    },
    /// The command came out not finite.
    NonFiniteCommand {
        /// The input.
        input: &'static str,
    },
}

impl core::fmt::Display for StepError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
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
        }
    }
}


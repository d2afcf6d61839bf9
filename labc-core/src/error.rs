//! Errors of controller construction and of a controller step.

use core::fmt;

pub use crate::portable::{DesignError, StepError};

use crate::constrain::ConstraintError;

impl std::error::Error for DesignError {}

impl std::error::Error for StepError {}

/// Why a [`crate::Controller`] produced no command at a sample: its own step failed, or a
/// wrapper's constrained solve did ([`crate::constrain::Constrained`]). In both cases `command`
/// is left untouched and the controller's memory unchanged.
///
/// A generated controller's own `step` returns the narrower [`StepError`] (the one its
/// standalone source carries too); the trait widens it with `?` or [`From`].
#[derive(Clone, Debug, PartialEq)]
pub enum ControlError {
    /// The controller's step failed.
    Step(StepError),
    /// A constrained solve failed and there is no feasible command to fall back on (or the
    /// fallback is to fail).
    Constraint(ConstraintError),
}

impl From<StepError> for ControlError {
    fn from(e: StepError) -> Self {
        ControlError::Step(e)
    }
}

impl From<ConstraintError> for ControlError {
    fn from(e: ConstraintError) -> Self {
        ControlError::Constraint(e)
    }
}

impl fmt::Display for ControlError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ControlError::Step(e) => e.fmt(f),
            ControlError::Constraint(e) => write!(f, "constrained command: {e}"),
        }
    }
}

impl std::error::Error for ControlError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ControlError::Step(e) => Some(e),
            ControlError::Constraint(e) => Some(e),
        }
    }
}

//! Why an interpreter (or an interpreted model) cannot be built or set as asked.

use labc_core::DesignError;
use std::fmt;

/// A setting the interpreter refuses: what the generated controller's constructor or setter
/// would reject ([`SetupError::Design`]), or a slice of the wrong length, a setting the design
/// has no place for, or a block larger than the runtime solves.
#[derive(Clone, Debug, PartialEq)]
pub enum SetupError {
    /// A slice has the wrong number of values.
    Count {
        /// What the slice holds: `"parameters"`, `"gains"`, `"integral gains"`, ….
        what: &'static str,
        /// How many the design needs.
        expected: usize,
        /// How many were given.
        given: usize,
    },
    /// A value the generated constructor or setter rejects (a gain outside its range, a
    /// non-finite parameter, a period that is not positive, an unstable integral gain, …).
    Design(DesignError),
    /// Integral gains were given to a design without integral action.
    NoIntegralAction,
    /// A numeric or bounded block larger than the runtime's fixed-size solvers take.
    BlockTooLarge {
        /// The block's unknowns.
        unknowns: usize,
        /// The most the runtime solves.
        limit: usize,
    },
}

impl From<DesignError> for SetupError {
    fn from(e: DesignError) -> Self {
        SetupError::Design(e)
    }
}

impl fmt::Display for SetupError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SetupError::Count {
                what,
                expected,
                given,
            } => write!(f, "{expected} {what} expected, {given} given"),
            SetupError::Design(e) => e.fmt(f),
            SetupError::NoIntegralAction => write!(f, "the design has no integral action"),
            SetupError::BlockTooLarge { unknowns, limit } => write!(
                f,
                "a numeric or bounded block of {unknowns} unknowns; the runtime solves at most {limit}"
            ),
        }
    }
}

impl std::error::Error for SetupError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SetupError::Design(e) => Some(e),
            _ => None,
        }
    }
}

//! Errors of controller construction and of a controller step.

use core::fmt;

/// A controller cannot be built with the given settings.
#[derive(Clone, Debug, PartialEq)]
pub enum DesignError {
    /// A discrete-time gain outside `[0, 1)` (or NaN); paper step (4) of §4.
    GainOutOfRange {
        /// The state the gain belongs to.
        state: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A gain of a hand-written controller that must be finite and positive.
    InvalidGain {
        /// The gain's name.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// An integral gain that makes the error poles of `z² − (1 + k − K_I T) z + k` leave the unit
    /// circle (paper eq. (37)): it must satisfy `0 ≤ K_I T < 2 (1 + k)`.
    UnstableIntegral {
        /// The tracked state.
        state: &'static str,
        /// Its gain `k`.
        gain: f64,
        /// The rejected `K_I`.
        integral: f64,
    },
    /// Integral gains of order 2 or 3 that put an error pole outside the unit circle: a root of
    /// `z (z − 1)^q − k (z − 1)^q + z Σ_j K_j T^j (z − 1)^(q − j)`.
    UnstableIntegrals {
        /// The tracked state.
        state: &'static str,
        /// Its gain `k`.
        gain: f64,
        /// The rejected gains `K_1 … K_q`, then zeros.
        ki: [f64; 3],
        /// The order `q`.
        order: usize,
    },
    /// An anti-windup setting that is not positive, or a back-calculation gain outside [0, 1]
    /// (NaN included).
    InvalidAntiWindup {
        /// `window` or `limit`.
        name: &'static str,
        /// The value.
        value: f64,
    },
    /// The sampling period is not a finite positive number.
    InvalidPeriod(f64),
    /// Bounds on a decided sacrificed reference with NaN or `lower > upper`.
    InvalidReferenceBounds {
        /// The sacrificed state.
        state: &'static str,
        /// The lower bound.
        lower: f64,
        /// The upper bound.
        upper: f64,
    },
    /// A parameter of the design model is NaN or infinite.
    NonFiniteParameter {
        /// The parameter's name.
        name: &'static str,
        /// The value.
        value: f64,
    },
}

impl fmt::Display for DesignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DesignError::GainOutOfRange { state, value } => write!(
                f,
                "gain of `{state}` is {value}; discrete-time LABC gains must lie in [0, 1) (0 is deadbeat)"
            ),
            DesignError::InvalidGain { name, value } => {
                write!(f, "gain `{name}` is {value}; it must be finite and positive")
            }
            DesignError::InvalidPeriod(t) => write!(f, "sampling period {t} must be finite and positive"),
            DesignError::InvalidReferenceBounds { state, lower, upper } => write!(
                f,
                "bounds [{lower}, {upper}] on the reference of `{state}` are not an interval"
            ),
            DesignError::UnstableIntegral { state, gain, integral } => write!(
                f,
                "integral gain {integral} of `{state}` (with k = {gain}) puts an error pole of \
                 z² − (1 + k − K_I T) z + k outside the unit circle; it needs 0 ≤ K_I T < 2 (1 + k)"
            ),
            DesignError::UnstableIntegrals {
                state,
                gain,
                ki,
                order,
            } => write!(
                f,
                "integral gains {:?} of `{state}` (order {order}, k = {gain}) put an error pole of \
                 z (z − 1)^q − k (z − 1)^q + z Σ_j K_j T^j (z − 1)^(q − j) outside the unit circle",
                &ki[..*order]
            ),
            DesignError::InvalidAntiWindup { name, value } if *name == "back_calculation" => {
                write!(f, "anti-windup `{name}` is {value}; it must lie in [0, 1] (0 is off)")
            }
            DesignError::InvalidAntiWindup { name, value } => {
                write!(f, "anti-windup `{name}` is {value}; it must be positive")
            }
            DesignError::NonFiniteParameter { name, value } => {
                write!(f, "model parameter `{name}` is {value}; parameters must be finite")
            }
        }
    }
}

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

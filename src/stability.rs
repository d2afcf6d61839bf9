//! Will these gains work? The closed loop of a controller the macro generated, on its own design
//! model, linearised about a straight line: its spectral radius, slowest modes and levels (see
//! [`labc_codegen::stability`] for the method). Every generated model type carries its
//! declaration (`LABC_DECLARATION`), which is derived again here and run by the interpreter over
//! dual numbers.
//!
//! ```
//! use labc::models::PioneerKinematic;
//! use labc::stability::{of_declaration, Nominal, Settings};
//! let settings = Settings {
//!     params: vec![],
//!     gains: vec![0.0, 0.0, 0.3], // x, y, theta
//!     period: 0.1,
//!     extrapolation: Some(labc::Extrapolation::First),
//!     integral: None,
//!     on_flow: false,
//! };
//! let r = of_declaration(PioneerKinematic::LABC_DECLARATION, &settings, &Nominal::default())
//!     .unwrap();
//! assert!(!r.stable()); // deadbeat tracking with a slow heading: unstable
//! ```

pub use labc_codegen::stability::{
    ClosedLoop, LevelLag, Mode, Nominal, Settings, StabilityError, StabilityReport, Verdict, MARGIN,
};

use std::fmt;

/// Why [`of_declaration`] has no report: the declaration does not derive, or its closed loop
/// cannot be analysed.
#[derive(Debug)]
pub enum OfDeclarationError {
    /// The declaration does not derive (its message names the span).
    Declaration(labc_codegen::EmitError),
    /// The analysis failed.
    Stability(StabilityError),
}

impl fmt::Display for OfDeclarationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OfDeclarationError::Declaration(e) => e.fmt(f),
            OfDeclarationError::Stability(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for OfDeclarationError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            OfDeclarationError::Declaration(_) => None,
            OfDeclarationError::Stability(e) => Some(e),
        }
    }
}

/// The stability report of the design declared by `declaration` (a generated type's
/// `LABC_DECLARATION`, or any source text with one `labc_model!`) with `settings`.
///
/// # Errors
/// [`OfDeclarationError::Declaration`] when the declaration does not derive;
/// [`OfDeclarationError::Stability`] when the settings are refused or there is no steady
/// motion along the line.
pub fn of_declaration(
    declaration: &str,
    settings: &Settings,
    nominal: &Nominal,
) -> Result<StabilityReport, OfDeclarationError> {
    let d =
        labc_codegen::derive_source(declaration, None).map_err(OfDeclarationError::Declaration)?;
    ClosedLoop::new(&d, settings)
        .and_then(|mut cl| cl.report(&d.model.name.to_string(), nominal))
        .map_err(OfDeclarationError::Stability)
}

//! labc: trajectory-tracking controllers by the linear-algebra-based controller (LABC) method.
//!
//! Declare an affine-in-control plant with [`labc_model!`]; the macro derives the discrete-time
//! LABC controller at compile time. Run it against a simulated true plant with the harness in
//! [`core::harness`], or from the command line (`labc run scenario.toml`).
//!
//! ```
//! labc::labc_model! {
//!     /// A unicycle with unusual names.
//!     pub struct Cart;
//!     params { }
//!     states { px, py, heading }
//!     inputs { speed, turn }
//!     dynamics {
//!         der(px) = speed * cos(heading);
//!         der(py) = speed * sin(heading);
//!         der(heading) = turn;
//!     }
//!     tracked { px, py }
//!     sacrificed { heading }
//!     discretization = euler;
//! }
//!
//! let mut c = CartController::new(Cart::default(), CartGains::uniform(0.8), 0.1,
//!     labc::Extrapolation::Zero).unwrap();
//! let u = c.step(&[0.0, 0.0, 0.0], &[0.0, 0.0], &[0.1, 0.0]).unwrap();
//! assert!((u[0] - 1.0).abs() < 1e-12 && u[1].abs() < 1e-12);
//! ```

#![forbid(unsafe_code)]

extern crate self as labc;

#[cfg(feature = "cli")]
pub mod check;
#[cfg(feature = "cli")]
pub mod figures;
pub mod interpreted;
#[cfg(feature = "cli")]
pub mod paper;
#[cfg(feature = "cli")]
pub mod scenario;
#[cfg(feature = "stability")]
pub mod stability;
#[cfg(feature = "cli")]
pub mod sweep;
#[cfg(feature = "cli")]
pub mod tune;

pub use labc_codegen as codegen;
pub use labc_core as core;
pub use labc_core::{
    ControlError, Controller, DesignError, Extrapolation, Model, Reference, StepError, StepInput,
};
pub use labc_macros::labc_model;
pub use labc_models as models;

/// What a user of generated controllers writes: `use labc::prelude::*;`.
pub mod prelude {
    pub use crate::{
        labc_model, ControlError, Controller, DesignError, Extrapolation, Model, Reference,
        StepError, StepInput,
    };
}

#[doc(hidden)]
pub use labc_core::__private_v0;

/// The README's examples are compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;

/// The guide's examples too.
#[cfg(doctest)]
#[doc = include_str!("../docs/guide.md")]
struct GuideDoctests;

/// And the scenario reference's.
#[cfg(doctest)]
#[doc = include_str!("../docs/scenarios.md")]
struct ScenarioDoctests;

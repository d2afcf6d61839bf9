//! Every controller `labc emit` writes is compiled here and run against the macro's controller of
//! the same declaration (see `build.rs`): the golden files of labc-models (std, f64), their f32
//! and `no_std` builds, and every plant declared in the root tests and the examples.

#![deny(warnings)]
#![allow(missing_docs, clippy::all, rustdoc::broken_intra_doc_links)]

include!(concat!(env!("OUT_DIR"), "/generated.rs"));

/// The runtime path that `tests/it/hygiene.rs` gives its `Elsewhere` model (`crate = path;`).
pub mod reexport {
    /// The labc facade under another name.
    pub mod runtime {
        pub use labc::*;
    }
}

/// An emitted controller seen through `labc::Controller` (its inputs and outputs converted to
/// and from its float type).
pub struct Adapter<C>(pub C);

/// An emitted controller's error as a labc one (only whether a step failed is compared).
pub fn step_error(_message: &str) -> labc::StepError {
    labc::StepError::Singular { row: "(emitted)" }
}

/// One emitted controller and its macro twin.
pub struct Entry {
    /// The declaring file.
    pub source: &'static str,
    /// The model's name.
    pub model: &'static str,
    /// How it was emitted.
    pub variant: &'static str,
    /// Emitted in f32.
    pub single: bool,
    /// Declared in labc-models.
    pub from_models: bool,
    /// States, tracked states, inputs.
    pub dims: (usize, usize, usize),
    /// A continuous-time design (gains are rates).
    pub continuous: bool,
    /// The model as a plant, from its parameters.
    pub plant: fn(&[f64]) -> Box<dyn labc::Model>,
    /// The macro's controller from parameters, gains (one: the same for every state; else in
    /// the gains' order), period and integral gain.
    pub by_macro: fn(&[f64], &[f64], f64, f64) -> Box<dyn labc::Controller>,
    /// The emitted controller, the same way.
    pub emitted: fn(&[f64], &[f64], f64, f64) -> Box<dyn labc::Controller>,
}

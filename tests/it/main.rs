//! The integration tests, one module per feature, built into one test binary (they link once).
//! `no_alloc` stays a crate of its own: its counting allocator must see only its own thread.

#[path = "../common/mod.rs"]
mod common;

/// The runtime path that `hygiene`'s `Elsewhere` model names (`crate = path;`): the labc facade
/// under another name, as a crate that re-exports labc would give it.
pub mod reexport {
    /// Everything labc exports.
    pub mod runtime {
        pub use labc::*;
    }
}

mod anti_windup;
mod bounded_blocks;
mod c2_oracle;
mod cascade_structure;
mod cascades;
#[cfg(feature = "cli")]
mod cli;
mod constraints;
mod continuous;
mod custom_plant;
mod design_models;
mod emit;
mod exact;
mod features;
mod file_models;
mod first_sample;
#[cfg(feature = "cli")]
mod harness;
mod hygiene;
mod identities;
mod integral;
mod interpreter;
mod layout;
mod numeric;
mod paper;
mod patterns;
mod predictive;
mod random_plants;
mod robustness;
mod stability;
mod structures;
mod trapezoidal;
mod tune_sweep;

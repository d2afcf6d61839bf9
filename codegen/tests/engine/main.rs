//! The derivation engine's integration tests, in one crate (one build and one link for all).

mod analysis;
mod properties;
mod renderers;

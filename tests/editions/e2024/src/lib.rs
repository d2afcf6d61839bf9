//! A user crate on edition 2024 that only declares a model (see `../common.rs`).

include!("../../common.rs");

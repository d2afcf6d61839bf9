//! Every controller of labc-models, of the root tests and of the examples as
//! `labc emit --no-std` writes it, in f64 and in f32: this
//! crate is `#![no_std]` with warnings denied, so each emitted file is shown to need only `core`
//! and `libm` and to compile cleanly. `labc-emitted-check` runs them against the macro's
//! controllers.

#![no_std]
#![deny(warnings)]

include!(concat!(env!("OUT_DIR"), "/modules.rs"));

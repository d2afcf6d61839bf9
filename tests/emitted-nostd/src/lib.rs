//! Every controller of labc-models, of the root tests and of the examples as
//! `labc emit --no-std` writes it, in f64 and in f32: this
//! crate is `#![no_std]` with warnings denied, so each emitted file is shown to need only `core`
//! and `libm` and to compile cleanly. `labc-emitted-check` runs them against the macro's
//! controllers. The runtime each file ends with is the same text in all of them: it is compiled
//! once, and each file's own part against it (`tests/emitted/shared_runtime.rs`).

#![no_std]
#![deny(warnings)]

include!(concat!(env!("OUT_DIR"), "/modules.rs"));

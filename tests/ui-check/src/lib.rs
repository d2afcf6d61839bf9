//! Holds the compile-fail cases of `labc_model!` (`tests/ui/`); see `tests/compile_fail.rs`.

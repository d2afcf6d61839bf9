//! Every rejection of `labc_model!` gives a clear compile error on the user's span.

#[test]
fn ui() {
    let t = trybuild::TestCases::new();
    t.compile_fail("tests/ui/*.rs");
}

//! Every rejection of `labc_model!` gives a clear compile error on the user's span.

use std::path::Path;

/// trybuild builds the cases in a project of its own under `<target>/tests/trybuild`, with the
/// workspace's profiles, so it compiles labc and the macro's pipeline once more. The
/// workspace optimises some crates for the tests that run them; the cases only expand small
/// declarations, so a cargo configuration in trybuild's folder (cargo reads it from the
/// folder trybuild runs in and above) gives every package the workspace's profile names
/// the dev profile's defaults back (opt-level 0, 256 codegen units): a user's debug build, in
/// about half the time. That is also how a project's debug build compiles a proc macro
/// (build-override opt-level 0), so the cases hold for the macro as users get it:
/// unoptimised, deep recursion needs far more stack (see `deep_within_limit.rs` and
/// `too_deep.rs`).
fn unoptimised_trybuild_builds() {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../Cargo.toml");
    let text = std::fs::read_to_string(&manifest).unwrap();
    let workspace: toml::Table = text.parse().unwrap();
    let named = workspace
        .get("profile")
        .and_then(|p| p.get("dev"))
        .and_then(|d| d.get("package"))
        .and_then(toml::Value::as_table)
        .expect("the workspace's dev profile names packages");
    let target = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .expect("the target folder holds `tmp`");
    let dir = target.join("tests").join("trybuild").join(".cargo");
    let mut config = String::from("# Written by tests/ui-check/tests/compile_fail.rs.\n");
    for package in named.keys().filter(|k| *k != "*") {
        config.push_str(&format!(
            "[profile.dev.package.{package}]\nopt-level = 0\ncodegen-units = 256\n"
        ));
    }
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("config.toml"), config).unwrap();
}

/// `.ci/run` builds the workspace through clippy's driver (`RUSTC_WORKSPACE_WRAPPER` and
/// `CLIPPY_ARGS`), so that the tests' build is also the lint. trybuild's project is a
/// workspace of its own, and its cases compile as a user's crate does: with rustc's
/// diagnostics only, which the `.stderr` files hold.
fn as_a_users_build() {
    for var in ["RUSTC_WORKSPACE_WRAPPER", "CLIPPY_ARGS"] {
        std::env::remove_var(var);
    }
}

#[test]
fn ui() {
    as_a_users_build();
    unoptimised_trybuild_builds();
    let t = trybuild::TestCases::new();
    t.compile_fail("tests/ui/*.rs");
}

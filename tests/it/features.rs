//! A crate that only declares models does not compile the command-line tool's dependencies, nor
//! the solvers only the runtime paths use.

/// The distinct crates of `cargo tree -p <package> <args> --edges normal`: offline first, and
/// when a package of the lock file was never downloaded on this machine (faer's, which no build
/// here needs), again with cargo fetching it.
fn crates_of(package: &str, args: &[&str]) -> Vec<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let tree = |network: &[&str]| {
        std::process::Command::new(&cargo)
            .args(["tree", "-p", package])
            .args(args)
            .args(["--edges", "normal", "--prefix", "none", "--locked"])
            .args(network)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .expect("cargo runs")
    };
    let mut out = tree(&["--offline"]);
    if !out.status.success() {
        out = tree(&[]);
    }
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut crates: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_string)
        .collect();
    crates.sort();
    crates.dedup();
    crates
}

#[test]
fn without_default_features_labc_pulls_in_no_cli_dependency() {
    let crates = crates_of("labc", &["--no-default-features"]);
    assert!(crates.iter().any(|c| c == "labc-macros"), "{crates:?}");
    for heavy in [
        "clap", "toml", "serde", "csv", "faer", "gemm", "clarabel", "rayon",
    ] {
        assert!(
            !crates.iter().any(|c| c == heavy),
            "`{heavy}` is compiled without the default features: {crates:?}"
        );
    }
    assert!(crates.len() <= 30, "{} crates: {crates:?}", crates.len());
}

#[test]
fn the_macro_compiles_no_linear_algebra_and_no_runtime_solver() {
    let crates = crates_of("labc-macros", &[]);
    for heavy in [
        "nalgebra", "faer", "gemm", "clarabel", "rayon", "clap", "toml", "serde",
    ] {
        assert!(
            !crates.iter().any(|c| c == heavy),
            "the macro compiles `{heavy}`: {crates:?}"
        );
    }
    assert!(crates.len() <= 20, "{} crates: {crates:?}", crates.len());
}

#[test]
fn faer_is_compiled_only_when_asked_for() {
    let default = crates_of("labc", &[]);
    for heavy in ["faer", "gemm"] {
        assert!(
            !default.iter().any(|c| c == heavy),
            "the default features compile `{heavy}`"
        );
    }
    let asked = crates_of("labc", &["--features", "faer"]);
    assert!(asked.iter().any(|c| c == "faer"), "{asked:?}");
}

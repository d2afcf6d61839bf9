//! A crate that only declares models does not compile the command-line tool's dependencies.

#[test]
fn without_default_features_labc_pulls_in_no_cli_dependency() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args([
            "tree",
            "-p",
            "labc",
            "--no-default-features",
            "--edges",
            "normal",
            "--prefix",
            "none",
            "--offline",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tree = String::from_utf8_lossy(&out.stdout);
    let crates: Vec<&str> = tree
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert!(crates.contains(&"labc-macros"), "{tree}");
    for cli_only in ["clap", "toml", "serde", "csv"] {
        assert!(
            !crates.contains(&cli_only),
            "`{cli_only}` is compiled without the `cli` feature:\n{tree}"
        );
    }
}

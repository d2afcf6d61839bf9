//! A crate that only declares models does not compile the command-line tool's dependencies, nor
//! the solvers only the runtime paths use.

/// The standard output of `cargo <args> --locked`, run in the workspace: offline first, and when
/// a package of the lock file was never downloaded on this machine (faer's, which no build here
/// needs), again with cargo fetching it.
fn cargo_locked(args: &[&str]) -> Vec<u8> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let run = |network: &[&str]| {
        std::process::Command::new(&cargo)
            .args(args)
            .arg("--locked")
            .args(network)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .expect("cargo runs")
    };
    let mut out = run(&["--offline"]);
    if !out.status.success() {
        out = run(&[]);
    }
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// The distinct crates of `cargo tree -p <package> <args> --edges normal`.
fn crates_of(package: &str, args: &[&str]) -> Vec<String> {
    let tree = [
        &["tree", "-p", package],
        args,
        &["--edges", "normal", "--prefix", "none"],
    ]
    .concat();
    let mut crates: Vec<String> = String::from_utf8_lossy(&cargo_locked(&tree))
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

/// `1.87`, `1.87.0` → (1, 87, 0).
fn version_triple(v: &str) -> (u64, u64, u64) {
    let mut parts = v
        .split('.')
        .map(|p| p.parse::<u64>().expect("a numeric rust-version"));
    let mut next = || parts.next().unwrap_or(0);
    (next(), next(), next())
}

/// The workspace declares the Rust it needs: every crate that a user's build of the published
/// packages compiles, with every feature on (normal and build dependencies, not dev ones), asks
/// for no newer Rust than the workspace's `rust-version`.
#[test]
fn no_dependency_needs_a_newer_rust_than_the_workspace_declares() {
    let out = cargo_locked(&["metadata", "--format-version", "1", "--all-features"]);
    let m: serde_json::Value = serde_json::from_slice(&out).expect("cargo's JSON");
    let packages = m["packages"].as_array().expect("packages");
    let package = |id: &str| {
        packages
            .iter()
            .find(|p| p["id"] == id)
            .unwrap_or_else(|| panic!("no package {id}"))
    };
    let nodes = m["resolve"]["nodes"].as_array().expect("a resolve graph");
    let published = [
        "labc",
        "labc-core",
        "labc-macros",
        "labc-models",
        "labc-codegen",
    ];
    let mut stack: Vec<String> = packages
        .iter()
        .filter(|p| published.contains(&p["name"].as_str().unwrap_or_default()))
        .map(|p| p["id"].as_str().expect("an id").to_string())
        .collect();
    assert_eq!(stack.len(), published.len(), "{stack:?}");
    let declared = package(&stack[0])["rust_version"]
        .as_str()
        .expect("the workspace declares a rust-version")
        .to_string();
    let mut seen = std::collections::BTreeSet::new();
    let mut newer = Vec::new();
    while let Some(id) = stack.pop() {
        if !seen.insert(id.clone()) {
            continue;
        }
        let p = package(&id);
        if let Some(v) = p["rust_version"].as_str() {
            if version_triple(v) > version_triple(&declared) {
                newer.push(format!(
                    "{} {} needs Rust {v}",
                    p["name"].as_str().unwrap_or("?"),
                    p["version"].as_str().unwrap_or("?")
                ));
            }
        }
        let node = nodes
            .iter()
            .find(|n| n["id"] == id.as_str())
            .expect("a node");
        for dep in node["deps"].as_array().expect("deps") {
            let used = dep["dep_kinds"]
                .as_array()
                .expect("dep kinds")
                .iter()
                .any(|k| k["kind"].is_null() || k["kind"] == "build");
            if used {
                stack.push(dep["pkg"].as_str().expect("an id").to_string());
            }
        }
    }
    assert!(
        seen.len() > 50,
        "the walk reached only {} crates",
        seen.len()
    );
    assert!(
        newer.is_empty(),
        "the workspace declares Rust {declared}, but:\n{}",
        newer.join("\n")
    );
}

//! The `labc run` command: outputs of a good scenario, and clear failures for bad files.

use labc::core::csv_io::Table;
use std::path::{Path, PathBuf};
use std::process::Command;

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("labc-cli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn labc(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_labc"))
        .args(args)
        .output()
        .unwrap()
}

/// Writes `text` to `dir/file_name` and runs `labc run` on it with `--out dir/out`.
fn run_scenario(dir: &Path, file_name: &str, text: &str) -> (std::process::Output, PathBuf) {
    let file = dir.join(file_name);
    std::fs::write(&file, text).unwrap();
    let out = dir.join("out");
    let o = labc(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    (o, out)
}

const GOOD: &str = r#"
period = 0.1
duration = 12.0
[plant]
model = "pioneer-dynamic"
preset = "p3dx"
[reference]
kind = "eight"
[[controller]]
name = "C2"
kind = "labc-c2"
gains = { x = 0.9, y = 0.8, theta = 0.7 }
[[controller]]
name = "C8"
kind = "kanayama"
"#;

#[test]
fn a_good_scenario_writes_traces_and_a_summary_whose_cost_matches_the_traces() {
    let dir = temp_dir("good");
    let (o, out) = run_scenario(&dir, "s.toml", GOOD);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let mut rdr = csv::Reader::from_reader(summary.as_bytes());
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(header[..3], ["controller", "cost", "cost_after_settle"]);
    for rec in rdr.records() {
        let rec = rec.unwrap();
        let name = &rec[0];
        let cost: f64 = rec[1].parse().unwrap();
        let trace =
            Table::from_csv_str(&std::fs::read_to_string(out.join(format!("{name}.csv"))).unwrap())
                .unwrap();
        assert_eq!(trace.rows.len(), 120);
        let col = |n: &str| trace.columns.iter().position(|c| c == n).unwrap();
        let (x, y, xr, yr) = (col("x"), col("y"), col("x_ref"), col("y_ref"));
        // Paper eq. (45), recomputed from the written trace.
        let c45: f64 = trace
            .rows
            .iter()
            .map(|r| 0.5 * ((r[xr] - r[x]).powi(2) + (r[yr] - r[y]).powi(2)))
            .sum();
        assert!((c45 - cost).abs() < 1e-9 * c45, "{name}: {c45} vs {cost}");
    }
    assert!(std::fs::read_to_string(out.join("summary.md"))
        .unwrap()
        .contains("| C2 |"));
    std::fs::remove_dir_all(&dir).unwrap();
}

fn expect_failure(tag: &str, text: &str, needles: &[&str]) {
    let dir = temp_dir(tag);
    let (o, out) = run_scenario(&dir, "bad.toml", text);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{tag}: expected failure");
    assert!(err.contains("bad.toml"), "{tag}: no file name in: {err}");
    for n in needles {
        assert!(err.contains(n), "{tag}: `{n}` not in: {err}");
    }
    assert!(
        !Path::new(&out).exists(),
        "{tag}: output written despite the error"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// (tag, text replaced in GOOD, replacement, what the message must contain).
const BAD: &[(&str, &str, &str, &[&str])] = &[
    (
        "unknown-key",
        "duration = 12.0",
        "duration = 12.0\nspeed = 3",
        &["unknown field `speed`"],
    ),
    ("missing", "period = 0.1", "", &["missing field `period`"]),
    (
        "type",
        "duration = 12.0",
        "duration = \"long\"",
        &["duration", "invalid type"],
    ),
    (
        "controller",
        "kind = \"kanayama\"",
        "kind = \"pid\"",
        &["unknown variant `pid`"],
    ),
    (
        "preset",
        "preset = \"p3dx\"",
        "preset = \"p3at\"",
        &["unknown variant `p3at`", "p3dx-laser", "preset = \"p3at\""],
    ),
    (
        "gain",
        "x = 0.9",
        "x = 1.5",
        &["controller[0].gains", "[0, 1)"],
    ),
    (
        "limit",
        "preset = \"p3dx\"",
        "limits = { thrust = 1.0 }",
        &["plant.limits.thrust", "vc, wc"],
    ),
    (
        "period",
        "period = 0.1",
        "period = -0.1",
        &["`period`", "positive"],
    ),
    (
        "dup",
        "name = \"C8\"",
        "name = \"C2\"",
        &["controller[1].name"],
    ),
    (
        "csv",
        "kind = \"eight\"",
        "kind = \"csv\"\npath = \"nope.csv\"",
        &["reference.path", "nope.csv"],
    ),
    (
        "plant",
        "model = \"pioneer-dynamic\"",
        "model = \"rover\"",
        &["unknown variant `rover`", "pioneer-kinematic"],
    ),
    (
        "kinematic-preset",
        "model = \"pioneer-dynamic\"",
        "model = \"pioneer-kinematic\"",
        &["plant.preset", "no parameter presets"],
    ),
    (
        "disturbance",
        "[reference]",
        "[[disturbance]]\ninput = \"vc\"\nkind = \"step\"\n[reference]",
        &["unknown variant `step`", "pulse"],
    ),
    (
        "disturbance-value",
        "[reference]",
        "[[disturbance]]\ninput = \"vc\"\n[reference]",
        &["disturbance[0].value", "`pulse` disturbance"],
    ),
    (
        "disturbance-target",
        "[reference]",
        "[[disturbance]]\ninput = \"vc\"\nstate = \"v\"\nvalue = 1.0\n[reference]",
        &["disturbance[0].input", "exactly one"],
    ),
    (
        "disturbance-state",
        "[reference]",
        "[[disturbance]]\nstate = \"sway\"\nvalue = 1.0\n[reference]",
        &["disturbance[0].state", "x, y, theta, v, w"],
    ),
    (
        "controller-key",
        "gains = { x = 0.9, y = 0.8, theta = 0.7 }",
        "gains = { x = 0.9, y = 0.8, theta = 0.7 }\ngian = 0.5",
        &["unknown field `gian`"],
    ),
    (
        "gain-name",
        "gains = { x = 0.9, y = 0.8, theta = 0.7 }",
        "gains = { x = 0.9, y = 0.8, heading = 0.7 }",
        &[
            "controller[0].gains",
            "unknown gain `heading`",
            "x, y, theta",
        ],
    ),
    (
        "gain-missing",
        "gains = { x = 0.9, y = 0.8, theta = 0.7 }",
        "gains = { x = 0.9, y = 0.8 }",
        &["controller[0].gains", "missing gain `theta`"],
    ),
    (
        "extrapolation",
        "kind = \"labc-c2\"",
        "kind = \"labc-c2\"\nextrapolation = \"third\"",
        &["unknown variant `third`", "second"],
    ),
    (
        "extrapolation-unused",
        "kind = \"labc-c2\"",
        "kind = \"labc-c3\"\nextrapolation = \"first\"",
        &["controller[0].extrapolation", "does not extrapolate"],
    ),
    (
        "integral-unsupported",
        "kind = \"labc-c2\"",
        "kind = \"labc-c3\"\nintegral = { ki = 0.1 }",
        &["controller[0].integral", "no integral action"],
    ),
    (
        "integral-unstable",
        "kind = \"labc-c2\"",
        "kind = \"labc-c2\"\nintegral = { ki = 90.0 }",
        &["controller[0].gains", "integral", "unit circle"],
    ),
    (
        "integral-key",
        "kind = \"labc-c2\"",
        "kind = \"labc-c2\"\nintegral = { ki = 0.1, windw = 0.2 }",
        &["unknown field `windw`"],
    ),
    (
        "constraint-name",
        "kind = \"labc-c2\"",
        "kind = \"labc-c2\"\nconstraints = { limits = { speed = 0.3 } }",
        &[
            "controller[0].constraints",
            "unknown command `speed`",
            "v, w",
        ],
    ),
    (
        "constraint-empty",
        "kind = \"labc-c2\"",
        "kind = \"labc-c2\"\nconstraints = { limits = { v = -0.3 } }",
        &["controller[0].constraints", "must be positive"],
    ),
    (
        "constraint-rate",
        "kind = \"labc-c2\"",
        "kind = \"labc-c2\"\nconstraints = { rate = { w = 0.0 } }",
        &["controller[0].constraints", "rate limit 0"],
    ),
    (
        "reference-bounds",
        "kind = \"labc-c2\"",
        "kind = \"labc-c2\"\nreference_bounds = { v = 0.3 }",
        &[
            "controller[0].reference_bounds",
            "`v` is not a decided reference",
            "theta",
        ],
    ),
    (
        "constraint-key",
        "kind = \"labc-c2\"",
        "kind = \"labc-c2\"\nconstraints = { wheel = { track = 0.3, sped = 0.2 } }",
        &["unknown field `sped`"],
    ),
    (
        "samples",
        "duration = 12.0",
        "duration = 1e15",
        &["samples"],
    ),
];

#[test]
fn bad_files_fail_with_the_file_the_key_and_the_problem_and_write_nothing() {
    expect_failure("syntax", "period = = 0.1", &["line 1"]);
    for (tag, from, to, needles) in BAD {
        assert!(GOOD.contains(from), "{tag}: the test's template changed");
        expect_failure(tag, &GOOD.replacen(from, to, 1), needles);
    }
    let o = labc(&["run", "/nonexistent/file.toml"]);
    assert!(
        !o.status.success()
            && String::from_utf8_lossy(&o.stderr).contains("/nonexistent/file.toml")
    );
}

#[test]
fn a_csv_reference_relative_to_the_scenario_is_tracked() {
    let dir = temp_dir("csvref");
    let mut text = String::from("t,x,y\n");
    for k in 0..=200 {
        let t = k as f64 * 0.1;
        text.push_str(&format!("{t},{},{}\n", 0.2 * t, 0.5 * (0.2 * t).sin()));
    }
    std::fs::write(dir.join("ref.csv"), text).unwrap();
    let scenario = GOOD.replace("kind = \"eight\"", "kind = \"csv\"\npath = \"ref.csv\"");
    let (o, out) = run_scenario(&dir, "s.toml", &scenario);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let trace = Table::from_csv_str(&std::fs::read_to_string(out.join("C2.csv")).unwrap()).unwrap();
    let last = trace.rows.last().unwrap();
    let x_ref = trace.columns.iter().position(|c| c == "x_ref").unwrap();
    let t = last[0];
    assert!(
        (last[x_ref] - 0.2 * t).abs() < 1e-9,
        "x_ref column is the spline of the samples"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn derive_explains_the_shipped_models_and_locates_errors() {
    let o = labc(&[
        "derive",
        "labc-models/src/pioneer.rs",
        "--model",
        "PioneerKinematic",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "level 1:",
        "polar pair",
        "(27)",
        "level 2:",
        "linear in one unknown",
        "w = b_theta",
        "theta_ez = atan2(p2_theta, p1_theta)",
    ] {
        assert!(text.contains(needle), "`{needle}` not in:\n{text}");
    }
    assert!(!text.contains("PioneerDynamic"));
    let o = labc(&["derive", "labc-models/src/pioneer.rs", "--model", "Nope"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains(
        "found: PioneerKinematic, PioneerKinematicIntegral, PioneerContinuous, PioneerTrapezoidal, \
         PioneerExact, PioneerDynamic, PioneerDynamicPredictive, PioneerDynamicContinuous"
    ));
    let o = labc(&["derive", "tests/ui/unknown_name.rs"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("tests/ui/unknown_name.rs:8:18: unknown name `speed`"),
        "{err}"
    );
}

#[test]
fn paper_tune_and_sweep_from_the_command_line() {
    let dir = temp_dir("paper");
    let out = dir.join("report");
    let o = labc(&[
        "paper",
        "--out",
        out.to_str().unwrap(),
        "--duration",
        "6",
        "--map-size",
        "2",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("claims (total / after settling)"),
        "{stdout}"
    );
    assert!(out.join("summary.md").is_file() && out.join("eight/C5.csv").is_file());
    let o = labc(&["paper", "--duration=0", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("duration"));

    // Tune one controller of a short copy of the eight into another file.
    let text = std::fs::read_to_string("scenarios/eight.toml")
        .unwrap()
        .replace("duration = 60.0", "duration = 10.0");
    let file = dir.join("eight.toml");
    std::fs::write(&file, &text).unwrap();
    let tuned = dir.join("tuned.toml");
    let (f, t) = (file.to_str().unwrap(), tuned.to_str().unwrap());
    let o = labc(&[
        "tune",
        f,
        "--controller",
        "C7",
        "--budget",
        "12",
        "--write",
        t,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("C7 (vfo): kp = "));
    assert_eq!(
        std::fs::read_to_string(&file).unwrap(),
        text,
        "the input is left"
    );
    assert!(std::fs::read_to_string(&tuned)
        .unwrap()
        .contains("# Gains tuned by"));
    for (args, expected) in [
        (
            vec!["tune", f, "--controller", "C9"],
            "no `[[controller]]` named `C9`",
        ),
        (
            vec!["tune", "missing.toml", "--controller", "C2"],
            "missing.toml",
        ),
        (
            vec!["sweep", f, "--runs", "2", "--spread", "2"],
            "spread 2 must lie in [0, 1)",
        ),
    ] {
        let o = labc(&args);
        assert!(!o.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(expected), "{args:?}: {err}");
    }
    let sweep_out = dir.join("sweep");
    let o = labc(&[
        "sweep",
        f,
        "--runs",
        "4",
        "--seed",
        "3",
        "--out",
        sweep_out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("| C5 |"));
    for name in ["sweep.md", "sweep.csv", "sweep.svg", "sweep.png"] {
        assert!(sweep_out.join(name).is_file(), "{name}");
    }
}

#[test]
fn a_plant_and_its_controller_read_from_a_source_file_run_from_the_command_line() {
    // The README's walk-through: a declaration in a file, a scenario naming it, `labc run`.
    let dir = temp_dir("file-model");
    std::fs::create_dir_all(dir.join("plants")).unwrap();
    std::fs::copy("scenarios/plants/rover.rs", dir.join("plants/rover.rs")).unwrap();
    let text = std::fs::read_to_string("scenarios/rover.toml").unwrap();
    let (o, out) = run_scenario(&dir, "rover.toml", &text);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for name in ["LABC-rover.csv", "C8.csv", "summary.md", "summary.csv"] {
        assert!(out.join(name).is_file(), "{name} missing");
    }
    let t =
        Table::from_csv_str(&std::fs::read_to_string(out.join("LABC-rover.csv")).unwrap()).unwrap();
    let col = |n: &str| t.columns.iter().position(|c| c == n).unwrap();
    let last = t.rows.last().unwrap();
    assert_eq!(t.rows.len(), 400);
    assert!((last[col("x")] - last[col("x_ref")]).abs() < 0.05);
    assert!((last[col("y")] - last[col("y_ref")]).abs() < 0.05);
    // The tuner knows a controller from a file: its gains by the design's state names.
    let tuned = dir.join("tuned.toml");
    let (scenario, out) = (dir.join("rover.toml"), tuned.to_str().unwrap().to_string());
    let tune = |budget: &str, extra: &[&str]| {
        let mut args = vec![
            "tune",
            scenario.to_str().unwrap(),
            "--controller",
            "LABC-rover",
            "--budget",
            budget,
            "--write",
            &out,
        ];
        args.extend_from_slice(extra);
        labc(&args)
    };
    let o = tune("4", &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&tuned).unwrap();
    assert!(text.contains("gains = { x = "), "{text}");
    assert!(labc::scenario::Scenario::load(&tuned).is_ok());
    // Tuned under the default constraints, the gains are stable on the design's own model.
    let o = tune("8", &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = labc::scenario::Scenario::load(&tuned).unwrap();
    let st = s.stability();
    let (_, r) = st.iter().find(|(n, _)| n == "LABC-rover").unwrap();
    assert!(
        r.as_ref().unwrap().stable(),
        "{:?}",
        r.as_ref().map(|r| r.spectral_radius)
    );
    assert!(std::fs::read_to_string(&tuned)
        .unwrap()
        .contains("; held: ρ ≤ 0.97 on its own model"));
    // A model error in the file: located, exit 1, nothing written.
    let bad = std::fs::read_to_string("scenarios/plants/rover.rs")
        .unwrap()
        .replace("der(theta) = w;", "der(theta) = w * q;");
    std::fs::write(dir.join("plants/rover.rs"), bad).unwrap();
    let out2 = dir.join("out2");
    let o = labc(&[
        "run",
        dir.join("rover.toml").to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("rover.rs:16:") && err.contains("unknown name `q`"),
        "{err}"
    );
    assert!(!out2.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn check_gates_on_stability_and_maps_the_spectral_radius() {
    let file = "labc-models/src/pioneer.rs";
    let check = |args: &[&str]| {
        let mut a = vec!["check", file, "--model", "PioneerKinematic"];
        a.extend_from_slice(args);
        labc(&a)
    };
    // Uniform 0.7 is stable (exit 0); deadbeat tracking with a heading gain 0.3 is not (exit 1).
    let o = check(&["--gains", "0.7", "--extrapolation", "first"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{text}");
    assert!(
        text.contains("stable") && text.contains("level 2"),
        "{text}"
    );
    let o = check(&["--gains", "x=0,theta=0.3", "--extrapolation", "first"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(
        text.contains("UNSTABLE") && text.contains("gains: x 0, y 0, theta 0.3"),
        "{text}"
    );
    // Both cascade designs of the lag rover at uniform 0.6: the predictive one contracts at
    // exactly its gain.
    let o = labc(&[
        "check",
        "scenarios/plants/rover.rs",
        "--params",
        "tau=0.3",
        "--gains",
        "0.6",
        "--cascades",
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{text}");
    let line = |name: &str| {
        let l = text
            .lines()
            .find(|l| l.trim_start().starts_with(name))
            .unwrap();
        l.split("ρ = ").nth(1).unwrap()[..8].parse::<f64>().unwrap()
    };
    assert!((line("predictive") - 0.6).abs() < 1e-3, "{text}");
    assert!(line("per-step") > 0.65, "{text}");
    // A continuous-time design has no cascade designs.
    let o = labc(&["check", file, "--model", "PioneerContinuous", "--cascades"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("euler"));
    // Bad input: exit 2 and a message naming the problem.
    for (args, needle) in [
        (&["--gains", "x=abc"][..], "not a number"),
        (&["--gains", "q=0.5"][..], "unknown gain `q`"),
        (&["--gains", "1.5"][..], "[0, 1)"),
        (&["--gains", "x=0.5,y=0.6"][..], "no value for gain `theta`"),
        (&["--extrapolation", "third"][..], "--extrapolation"),
        (&["--params", "c=1"][..], "no parameter `c`"),
        (&["--map", "--map-gains", "x,q"][..], "`q` names no gain"),
    ] {
        let o = check(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    let o = labc(&["check", "no-such-file.rs"]);
    assert_eq!(o.status.code(), Some(2));
    // A parameterised model without its parameters.
    let o = labc(&["check", file, "--model", "PioneerDynamic"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing parameter `a1`"));
    // The map: CSV, SVG and PNG, with stable and unstable cells.
    let dir = temp_dir("check-map");
    let o = check(&[
        "--gains",
        "0.7",
        "--extrapolation",
        "first",
        "--map",
        "--grid",
        "12",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for f in ["rho.csv", "rho.svg", "rho.png"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(dir.join("rho.csv")).unwrap();
    let rho: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(rho.len(), 144);
    assert!(rho.iter().any(|&r| r > 1.0) && rho.iter().any(|&r| r < 1.0));
    let _ = std::fs::remove_dir_all(&dir);
}

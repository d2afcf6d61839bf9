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
        &["`duration`", "samples", "more than one run records"],
    ),
    (
        "typo-in-a-later-controller",
        "name = \"C8\"\nkind = \"kanayama\"",
        "name = \"C8\"\nkind = \"kanayama\"\nkyy = 1.0",
        &["`controller[1]` (C8)", "unknown field `kyy`"],
    ),
    (
        "reference-key",
        "kind = \"eight\"",
        "kind = \"eight\"\nomgea = 0.1",
        &["`reference`", "unknown field `omgea`"],
    ),
    (
        "no-sample",
        "period = 0.1",
        "period = 1e300",
        &["`period`", "no sample"],
    ),
    (
        "name-escape",
        "period = 0.1",
        "name = \"../../escape\"\nperiod = 0.1",
        &["`name`", "only letters, digits"],
    ),
    (
        "name-absolute",
        "period = 0.1",
        "name = \"/tmp/x\"\nperiod = 0.1",
        &["`name`", "only letters, digits"],
    ),
    (
        "name-empty",
        "period = 0.1",
        "name = \"\"\nperiod = 0.1",
        &["`name`", "non-empty"],
    ),
    (
        "settle-late",
        "duration = 12.0",
        "duration = 12.0\nsettle_time = 12.0",
        &["`settle_time`", "[0, duration)"],
    ),
    (
        "settle-negative",
        "duration = 12.0",
        "duration = 12.0\nsettle_time = -1.0",
        &["`settle_time`", "[0, duration)"],
    ),
    (
        "disturbance-start",
        "[reference]",
        "[[disturbance]]\ninput = \"vc\"\nvalue = 0.1\nstart = nan\n[reference]",
        &["disturbance[0].start", "finite"],
    ),
    (
        "disturbance-end",
        "[reference]",
        "[[disturbance]]\ninput = \"vc\"\nvalue = 0.1\nstart = 5.0\nend = 2.0\n[reference]",
        &["disturbance[0].end", "never act"],
    ),
    (
        "initial-huge",
        "preset = \"p3dx\"",
        "preset = \"p3dx\"\ninitial = { x = 1e300 }",
        &["plant.initial.x", "at most"],
    ),
    (
        "radius",
        "kind = \"eight\"",
        "kind = \"circle\"\ncenter = [0.0, 0.0]\nradius = -1.0\nomega = 0.1",
        &["reference.radius", "negative"],
    ),
    (
        "reference-nan",
        "kind = \"eight\"",
        "kind = \"line\"\nstart = [0.0, nan]\nvelocity = [0.1, 0.0]",
        &["reference.start", "finite"],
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
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("held at its end values"), "{err}");
    // Samples that end before the run does: it runs, and says the reference is held.
    let short: String = std::fs::read_to_string(dir.join("ref.csv"))
        .unwrap()
        .lines()
        .take(52)
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(dir.join("ref.csv"), short).unwrap();
    let (o, _) = run_scenario(&dir, "s.toml", &scenario);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("warning:")
            && err.contains("reference.path")
            && err.contains("t = 0 to 5 s of a run of 12 s")
            && err.contains("held at its end values"),
        "{err}"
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
    let o = labc(&["derive", "tests/ui-check/tests/ui/unknown_name.rs"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("tests/ui-check/tests/ui/unknown_name.rs:8:18: unknown name `speed`"),
        "{err}"
    );
}

/// The README's main job, `labc paper` with its defaults (every scenario, 32 perturbed runs, the
/// full gain map), writes the whole report, and the repository's `docs/results.md` is what it
/// writes: the committed results are never typed by hand or left stale.
#[test]
fn the_full_report_writes_every_figure_and_the_committed_results() {
    let dir = temp_dir("full-paper");
    let out = dir.join("report");
    let o = labc(&["paper", "--quiet", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for file in [
        "summary.md",
        "summary.csv",
        "eight/trajectories.png",
        "vessel/thrust.png",
    ] {
        let len = std::fs::metadata(out.join(file)).map_or(0, |m| m.len());
        assert!(len > 0, "{file} is missing or empty");
    }
    let written = std::fs::read_to_string(out.join("results.md")).unwrap();
    let committed = std::fs::read_to_string("docs/results.md").unwrap();
    assert!(
        written == committed,
        "docs/results.md is not what `labc paper` writes: run `{}`",
        labc::paper::RESULTS_COMMAND
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn paper_tune_and_sweep_from_the_command_line() {
    let dir = temp_dir("paper");
    let out = dir.join("report");
    let results = dir.join("docs/results.md");
    std::fs::create_dir_all(dir.join("docs")).unwrap();
    let o = labc(&[
        "paper",
        "--out",
        out.to_str().unwrap(),
        "--duration",
        "6",
        "--map-size",
        "2",
        "--quiet",
        "--results",
        results.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // `--results` writes the report's results document there too.
    assert_eq!(
        std::fs::read_to_string(&results).unwrap(),
        std::fs::read_to_string(out.join("results.md")).unwrap()
    );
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
        .replace("duration = 60.0", "duration = 12.0");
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
    // The guide's walk-through (docs/guide.md): a declaration in a file, a scenario naming it, `labc run`.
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
    // A continuous-time design has no other cascade design: its own ρ is printed, and why the
    // other is not.
    let o = labc(&["check", file, "--model", "PioneerContinuous", "--cascades"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert_ne!(o.status.code(), Some(2), "{text}");
    let declared = text
        .lines()
        .find(|l| l.trim_start().starts_with("per-step"))
        .unwrap_or_default();
    assert!(
        declared.contains("ρ = ") && declared.contains("(declared)"),
        "{text}"
    );
    let other = text
        .lines()
        .find(|l| l.trim_start().starts_with("predictive"))
        .unwrap_or_default();
    assert!(
        other.contains("not analysed") && other.contains("euler"),
        "{text}"
    );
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

/// `labc args…`, killed (and the test failed) when it has not ended after `secs` seconds.
fn labc_within(args: &[&str], secs: u64) -> std::process::Output {
    let child = Command::new(env!("CARGO_BIN_EXE_labc"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    // The output is read while it runs (a full pipe would stall it).
    let (send, receive) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = send.send(child.wait_with_output());
    });
    match receive.recv_timeout(std::time::Duration::from_secs(secs)) {
        Ok(out) => out.unwrap(),
        Err(_) => {
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
            panic!("`labc {}` did not end within {secs} s", args.join(" "));
        }
    }
}

/// A rover whose heading row adds `extra` (an expression in `theta`).
fn rover(name: &str, extra: &str) -> String {
    format!(
        "labc::labc_model! {{\n    pub struct {name};\n    states {{ x, y, theta }}\n    inputs {{ v, w }}\n    dynamics {{\n        der(x) = v * cos(theta);\n        der(y) = v * sin(theta);\n        der(theta) = w + {extra};\n    }}\n    tracked {{ x, y }}\n    sacrificed {{ theta }}\n}}\n"
    )
}

/// The deepest nesting of parentheses in the code of `text` (comments left out).
fn paren_depth(text: &str) -> usize {
    let (mut d, mut most) = (0usize, 0usize);
    let code: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect();
    for c in code.chars() {
        match c {
            '(' => {
                d += 1;
                most = most.max(d);
            }
            ')' => d = d.saturating_sub(1),
            _ => {}
        }
    }
    most
}

#[test]
fn non_finite_loops_and_extreme_periods_end_with_an_error_not_a_hang() {
    let dir = temp_dir("hang");
    for (tag, extra) in [("sqrt", "sqrt(theta)"), ("cube", "theta^-3")] {
        let file = dir.join(format!("{tag}.rs"));
        std::fs::write(&file, rover("Odd", extra)).unwrap();
        let f = file.to_str().unwrap();
        let o = labc_within(&["check", f, "--gains", "0.85"], 120);
        assert_eq!(o.status.code(), Some(2), "{tag}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("not finite"), "{tag}: {err}");
    }
    let f = dir.join("sqrt.rs");
    let f = f.to_str().unwrap();
    let o = labc_within(&["check", f, "--period", "1e-300"], 60);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("period 1e-300 s") && err.contains("from 1e-9"),
        "{err}"
    );
    // A circle of radius 0 is refused in words, not in Rust's debug form.
    let o = labc_within(&["check", f, "--radius", "0"], 60);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("a circle of radius 0") && !err.contains("Circle {"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn deep_expressions_are_refused_at_their_token_and_long_rows_derive_into_shallow_code() {
    // Refused: nesting and operator chains past 256 levels (a sum is balanced, not a chain).
    let dir = temp_dir("deep");
    let deep = [
        (
            "parens",
            format!("{}theta{}", "(".repeat(8000), ")".repeat(8000)),
        ),
        (
            "calls",
            format!("{}theta{}", "sin(".repeat(5000), ")".repeat(5000)),
        ),
        ("product", vec!["cos(theta)"; 2000].join(" * ")),
        // One past the limit.
        (
            "past",
            format!("{}theta{}", "(".repeat(257), ")".repeat(257)),
        ),
    ];
    for (tag, extra) in &deep {
        let file = dir.join(format!("{tag}.rs"));
        std::fs::write(&file, rover("Deep", extra)).unwrap();
        let f = file.to_str().unwrap();
        for cmd in ["derive", "check", "emit"] {
            let o = labc_within(&[cmd, f], 120);
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(
                o.status.code().is_some_and(|c| c == 1 || c == 2),
                "{tag} {cmd}: {:?} {err}",
                o.status
            );
            assert!(
                err.contains(&format!("{tag}.rs:8:")) && err.contains("deep"),
                "{tag} {cmd}: {err}"
            );
        }
    }
    // Just inside the limit: they derive, and the emitted file nests no deeper than the cut.
    let within = [
        (
            "parens",
            format!("{}theta{}", "(".repeat(250), ")".repeat(250)),
        ),
        (
            "calls",
            format!("{}theta{}", "sin(".repeat(250), ")".repeat(250)),
        ),
        ("product", vec!["cos(theta)"; 250].join(" * ")),
        // A sum of any length is built balanced: 10,000 distinct terms.
        (
            "sum",
            (0..10_000)
                .map(|k| format!("{:.3} * sin({}.0 * theta)", (k + 1) as f64 * 1e-3, k + 1))
                .collect::<Vec<_>>()
                .join(" - "),
        ),
    ];
    for (tag, extra) in &within {
        let file = dir.join(format!("ok-{tag}.rs"));
        std::fs::write(&file, rover("Long", extra)).unwrap();
        let f = file.to_str().unwrap();
        let o = labc_within(&["derive", f], 120);
        assert!(
            o.status.success(),
            "{tag}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let o = labc_within(&["emit", f], 120);
        assert!(
            o.status.success(),
            "{tag}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            paren_depth(&text) < 40,
            "{tag}: nested {}",
            paren_depth(&text)
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn model_names_that_would_not_compile_and_duplicate_models_are_refused() {
    let dir = temp_dir("names");
    for name in ["f64", "bool", "str", "usize", "labc_rt", "Option"] {
        let file = dir.join("m.rs");
        std::fs::write(&file, rover(name, "0.0")).unwrap();
        let o = labc(&["emit", file.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && o.stdout.is_empty(), "{name}: {err}");
        assert!(
            err.contains(&format!("`{name}`")) && err.contains("cannot name a model"),
            "{name}: {err}"
        );
        assert!(err.contains("m.rs:2:16"), "{name}: not at its span: {err}");
    }
    // A divisor that is the constant 0 is refused where it is written, not at run time.
    let file = dir.join("zero.rs");
    std::fs::write(&file, rover("Zero", "theta / (2.0 - 2.0)")).unwrap();
    let o = labc(&["derive", file.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("zero.rs:8:") && err.contains("division by zero"),
        "{err}"
    );
    let file = dir.join("two.rs");
    std::fs::write(
        &file,
        format!("{}{}", rover("Twin", "0.0"), rover("Twin", "theta")),
    )
    .unwrap();
    for cmd in ["emit", "check"] {
        let o = labc(&[cmd, file.to_str().unwrap(), "--model", "Twin"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{cmd}: {err}");
        assert!(err.contains("two models named `Twin`"), "{cmd}: {err}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn emit_keeps_hand_written_files_and_creates_missing_folders() {
    let dir = temp_dir("emit-out");
    let model = dir.join("m.rs");
    std::fs::write(&model, rover("Plain", "0.0")).unwrap();
    let m = model.to_str().unwrap();
    let mine = dir.join("mine.rs");
    std::fs::write(&mine, "// my own code\nfn main() {}\n").unwrap();
    let o = labc(&["emit", m, "--out", mine.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--force"), "{err}");
    assert_eq!(
        std::fs::read_to_string(&mine).unwrap(),
        "// my own code\nfn main() {}\n"
    );
    let o = labc(&["emit", m, "--out", mine.to_str().unwrap(), "--force"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read_to_string(&mine)
        .unwrap()
        .starts_with("// @generated by labc"));
    // Emitted once, it is labc's: emitting again needs no --force.
    let o = labc(&["emit", m, "--out", mine.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let nested = dir.join("a/b/c.rs");
    let o = labc(&["emit", m, "--out", nested.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(nested.is_file());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn run_output_is_written_all_or_nothing_and_names_its_target() {
    let dir = temp_dir("out-safety");
    let file = dir.join("s.toml");
    std::fs::write(&file, GOOD).unwrap();
    let f = file.to_str().unwrap();
    // `--out` naming a file.
    let plain = dir.join("plain");
    std::fs::write(&plain, "x").unwrap();
    let o = labc(&["run", f, "--out", plain.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("is not a folder"),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&plain).unwrap(), "x");
    // One output path blocked (a folder where `C8.csv` goes): nothing is written.
    let out = dir.join("out");
    std::fs::create_dir_all(out.join("C8.csv")).unwrap();
    let o = labc(&["run", f, "--out", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("C8.csv") && !err.contains(".labc-"), "{err}");
    let left: Vec<_> = std::fs::read_dir(&out).unwrap().collect();
    assert_eq!(left.len(), 1, "files written despite the error");
    let staged = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .contains(".labc-")
        })
        .count();
    assert_eq!(staged, 0, "a staging folder was left behind");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sweep_refuses_a_count_of_runs_it_cannot_honour() {
    let dir = temp_dir("sweep-runs");
    let file = dir.join("s.toml");
    std::fs::write(&file, GOOD).unwrap();
    for runs in ["0", "100000001"] {
        let o = labc(&["sweep", file.to_str().unwrap(), "--runs", runs]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{runs}: {err}");
        assert!(
            err.contains(&format!("--runs {runs} must lie in [1, ")),
            "{err}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// GOOD with a comment on C2's gains, dotted gain keys, a BOM and CRLF line ends as asked.
fn tunable(bom: bool, crlf: bool) -> String {
    let text = GOOD
        .replace(
            "gains = { x = 0.9, y = 0.8, theta = 0.7 }",
            "gains.x = 0.9 # my x gain\ngains.y = 0.8\ngains.theta = 0.7",
        )
        .replace("duration = 12.0", "duration = 4.0");
    let text = if crlf {
        text.replace('\n', "\r\n")
    } else {
        text
    };
    if bom {
        format!("\u{feff}{text}")
    } else {
        text
    }
}

fn tune(file: &Path) -> std::process::Output {
    labc(&[
        "tune",
        file.to_str().unwrap(),
        "--controller",
        "C2",
        "--budget",
        "3",
        "--robust",
        "0",
        "--objective",
        "paper",
    ])
}

#[cfg(unix)]
#[test]
fn tune_rewrites_a_scenario_in_place_keeping_its_links_mode_comments_and_line_ends() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let dir = temp_dir("tune-safety");
    // Comments, dotted keys, CRLF and a byte-order mark survive; the dotted gains are read.
    let file = dir.join("s.toml");
    std::fs::write(&file, tunable(true, true)).unwrap();
    std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o600)).unwrap();
    let o = tune(&file);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let after = std::fs::read_to_string(&file).unwrap();
    assert!(after.starts_with('\u{feff}'), "the BOM was dropped");
    assert!(
        !after.replace("\r\n", "").contains('\n'),
        "a line lost its CR"
    );
    assert!(after.contains("# my x gain"), "{after}");
    assert!(after.contains("gains.x = "), "{after}");
    assert!(after.contains("# Gains tuned by"), "{after}");
    assert_eq!(
        std::fs::metadata(&file).unwrap().permissions().mode() & 0o777,
        0o600
    );
    // A read-only file is refused and left as it was.
    let ro = dir.join("ro.toml");
    std::fs::write(&ro, GOOD).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o444)).unwrap();
    let o = tune(&ro);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("read-only"), "{err}");
    assert_eq!(std::fs::read_to_string(&ro).unwrap(), GOOD);
    // A symbolic link stays a link, and its target gets the gains.
    let target = dir.join("target.toml");
    std::fs::write(&target, tunable(false, false)).unwrap();
    let link = dir.join("link.toml");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let o = tune(&link);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert!(std::fs::read_to_string(&target)
        .unwrap()
        .contains("# Gains tuned by"));
    // Hard links stay one file.
    let hard = dir.join("hard.toml");
    std::fs::hard_link(&target, &hard).unwrap();
    let o = tune(&hard);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::metadata(&hard).unwrap().ino(),
        std::fs::metadata(&target).unwrap().ino()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

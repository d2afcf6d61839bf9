//! `labc tune` and `labc sweep`: the search reaches a known minimiser, tuning writes gains that
//! lower the training cost back into the file (the rest of it unchanged), the tuner never returns
//! gains that break its constraints (checked here from the written file, by the stability
//! analysis and a training run of our own), an infeasible design is reported and keeps its gains,
//! and a sweep is reproducible and, with spread 0, the nominal run.

use labc::scenario::Scenario;
use labc::stability::{of_declaration, Nominal, Settings};
use labc::sweep::{sweep, SweepOptions};
use labc::tune::{nelder_mead, tune, tune_with, Objective, TuneOptions, RHO_BOUND};
use proptest::prelude::*;
use std::path::{Path, PathBuf};

fn scratch(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("labc-tune-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// The paper's eight, shortened to 20 s.
fn eight(name: &str) -> PathBuf {
    let text = labc::paper::SCENARIOS[0]
        .1
        .replace("duration = 60.0", "duration = 20.0");
    assert!(text.contains("duration = 20.0"));
    scratch(name, &text)
}

#[test]
fn nelder_mead_reaches_the_minimiser_of_a_quadratic() {
    let target = [0.3, 0.72, 0.55];
    let mut calls = 0;
    let (x, v) = nelder_mead(
        &mut |x| {
            calls += 1;
            x.iter()
                .zip(&target)
                .enumerate()
                .map(|(i, (a, b))| (i + 1) as f64 * (a - b).powi(2))
                .sum()
        },
        &[0.5, 0.5, 0.5],
        200,
    );
    assert!(calls <= 200, "{calls}");
    for (a, b) in x.iter().zip(&target) {
        assert!((a - b).abs() < 1e-3, "{x:?}");
    }
    assert!(v < 1e-6, "{v}");
    // A minimiser on the boundary of the box is reached there.
    let (x, _) = nelder_mead(
        &mut |x| (x[0] - 1.5).powi(2) + x[1] * x[1],
        &[0.2, 0.8],
        200,
    );
    assert!((x[0] - 1.0).abs() < 1e-6 && x[1].abs() < 1e-3, "{x:?}");
}

#[test]
fn tuning_lowers_the_training_cost_and_writes_the_gains_back() {
    let path = eight("c2");
    let before = std::fs::read_to_string(&path).unwrap();
    let t = tune(&path, "C2", 30, None, &|| {}).unwrap();
    assert!(t.cost.1 <= t.cost.0, "{:?}", t.cost);
    assert!(t.evaluations <= 30);
    let after = std::fs::read_to_string(&path).unwrap();
    // Still a scenario, with the tuned gains and their provenance.
    let s = Scenario::parse(&after, &path).unwrap();
    assert_eq!(
        s.controller_count(),
        Scenario::parse(&before, &path).unwrap().controller_count()
    );
    assert!(after.contains("# Gains tuned by `labc tune --controller C2 --budget 30 --robust 16`"));
    let gains: Vec<&str> = after
        .lines()
        .skip_while(|l| !l.contains("name = \"C2\""))
        .take_while(|l| !l.starts_with("[[controller]]"))
        .filter(|l| l.starts_with("gains"))
        .collect();
    assert_eq!(gains.len(), 1, "{after}");
    for (k, _) in &t.values {
        assert!(gains[0].contains(&format!("{k} = ")), "{gains:?}");
    }
    assert!(t.infeasible.is_none() && t.after.feasible(), "{t:?}");
    assert!(
        after.contains("; held: ρ ≤ 0.97 on its own model"),
        "{after}"
    );
    // Every other controller's lines as they were.
    let other = |text: &str| -> String {
        text.lines()
            .skip_while(|l| !l.contains("name = \"C3\""))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(other(&before), other(&after));
    // Tuning again from the tuned gains does not make them worse.
    let again = tune(&path, "C2", 10, None, &|| {}).unwrap();
    assert!(again.cost.1 <= t.cost.1 + 1e-12);
    // Unknown controllers are refused, the file untouched.
    let kept = std::fs::read_to_string(&path).unwrap();
    let e = tune(&path, "C9", 10, None, &|| {}).unwrap_err();
    assert!(
        e.to_string().contains("no `[[controller]]` named `C9`"),
        "{e}"
    );
    assert_eq!(std::fs::read_to_string(&path).unwrap(), kept);
}

#[test]
fn a_sweep_is_reproducible_and_with_spread_zero_the_nominal_run() {
    let path = eight("sweep");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut nominal = Scenario::parse(&text, &path).unwrap();
    let costs: Vec<f64> = nominal
        .run()
        .unwrap()
        .iter()
        .map(|r| r.metrics.cost)
        .collect();
    let zero = SweepOptions {
        runs: 3,
        spread: 0.0,
        seed: 5,
        duration: None,
    };
    let r = sweep(&path, &zero, &|| {}).unwrap();
    assert_eq!(r.controllers.len(), costs.len());
    for (k, (c, nominal)) in r.controllers.iter().zip(&costs).enumerate() {
        assert_eq!(c.failed, 0);
        assert_eq!(r.costs(k).unwrap(), vec![*nominal; 3], "{}", c.name);
        let s = c.costs;
        assert_eq!(
            [s.mean, s.p05, s.p25, s.median, s.p75, s.p95, s.worst],
            [*nominal; 7],
            "{}",
            c.name
        );
    }
    let opts = SweepOptions {
        runs: 6,
        spread: 0.2,
        seed: 11,
        duration: None,
    };
    let a = sweep(&path, &opts, &|| {}).unwrap();
    let b = sweep(&path, &opts, &|| {}).unwrap();
    assert_eq!(a.controllers, b.controllers);
    for k in 0..a.controllers.len() {
        assert_eq!(a.costs(k).unwrap(), b.costs(k).unwrap());
    }
    let c = sweep(&path, &SweepOptions { seed: 12, ..opts }, &|| {}).unwrap();
    assert_ne!(a.controllers, c.controllers);
    // The draws do change the runs.
    assert!(a
        .costs(0)
        .unwrap()
        .iter()
        .any(|v| (v - costs[0]).abs() > 1e-6));
    assert!(sweep(
        &path,
        &SweepOptions {
            spread: 1.5,
            ..opts
        },
        &|| {}
    )
    .is_err());
}

/// The gains of controller `name` in the scenario file's text, by key.
fn gains_in(text: &str, name: &str) -> Vec<(String, f64)> {
    let doc: toml::Table = text.parse().unwrap();
    let c = doc["controller"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"].as_str() == Some(name))
        .unwrap();
    c["gains"]
        .as_table()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v.as_float().unwrap()))
        .collect()
}

/// `v` to four significant digits.
fn round4(v: f64) -> f64 {
    let scale = 10f64.powi(3 - v.abs().log10().floor() as i32);
    (v * scale).round() / scale
}

/// The tuner's documented training circle of the scenario at `path`: its centre, radius and
/// angular rate (the robot: centre (0, 2), radius 1 m; the vessel: centre (0, 30), radius 30 m;
/// at the scenario reference's mean speed).
fn training_circle(path: &Path) -> ([f64; 2], f64, f64) {
    let text = std::fs::read_to_string(path).unwrap();
    let s = Scenario::parse(&text, path).unwrap();
    let (center, radius) = if text.contains("model = \"vessel\"") {
        ([0.0, 30.0], 30.0)
    } else {
        ([0.0, 2.0], 1.0)
    };
    (center, radius, round4(s.mean_reference_speed() / radius))
}

/// The tuner's training run of controller `name` of the scenario at `path`, built here from its
/// documented circle ([`training_circle`], from phase −π/2): the fraction of the samples after
/// the settling time at which an applied input sits at its limit, and the largest mean
/// `|ū_n − ū_n−1| / L` (the commands clipped to the limits) after settling.
fn training_measures(path: &Path, name: &str) -> (f64, f64) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut doc: toml::Table = text.parse().unwrap();
    let (center, radius, omega) = training_circle(path);
    let circle: toml::Table = format!(
        "kind = \"circle\"\ncenter = [{:?}, {:?}]\nradius = {radius:?}\nomega = {omega:?}\nphase = -1.5707963267948966",
        center[0], center[1]
    )
    .parse()
    .unwrap();
    let settle = doc
        .get("settle_time")
        .and_then(|v| v.as_float())
        .unwrap_or(10.0);
    doc.insert("reference".into(), toml::Value::Table(circle));
    let mut s = Scenario::parse(&toml::to_string(&doc).unwrap(), path).unwrap();
    s.retain(name);
    let r = s.run().unwrap().swap_remove(0);
    let t = &r.trace;
    let after: Vec<usize> = (1..t.time.len()).filter(|&k| t.time[k] >= settle).collect();
    let saturated = after
        .iter()
        .filter(|&&k| {
            t.applied[k]
                .iter()
                .zip(&t.limits)
                .any(|(u, l)| l.is_some_and(|l| u.abs() >= l))
        })
        .count() as f64
        / after.len() as f64;
    let chatter = (0..t.commands[0].len())
        .filter_map(|j| {
            let l = t.limits[j]?;
            let c = |k: usize| t.commands[k][j].clamp(-l, l);
            Some(
                after.iter().map(|&k| (c(k) - c(k - 1)).abs()).sum::<f64>()
                    / after.len() as f64
                    / l,
            )
        })
        .fold(0.0, f64::max);
    (saturated, chatter)
}

/// ρ of C2's or the dynamic Pioneer's design with `gains` (by key) about the eight's initial
/// line and the training circle of the scenario at `path`, on the design model and on the flow:
/// the largest.
fn largest_rho(path: &Path, name: &str, gains: &[(String, f64)]) -> f64 {
    let (_, radius, omega) = training_circle(path);
    let g = |k: &str| gains.iter().find(|(n, _)| n == k).unwrap().1;
    let (declaration, params, keys, extrapolation) = if name == "C2" {
        (
            labc::models::PioneerKinematic::LABC_DECLARATION,
            vec![],
            vec!["x", "y", "theta"],
            labc::Extrapolation::Zero,
        )
    } else {
        (
            labc::models::PioneerDynamic::LABC_DECLARATION,
            labc::models::DynamicPreset::default()
                .model()
                .param_values()
                .to_vec(),
            vec!["x", "y", "theta", "v", "w"],
            labc::Extrapolation::First,
        )
    };
    // The eight starts at (2ω, 2ω) m/s, ω = 2π/60.
    let w = std::f64::consts::TAU / 60.0;
    let motions = [
        Nominal::Line {
            speed: (2.0 * w) * std::f64::consts::SQRT_2,
            heading: std::f64::consts::FRAC_PI_4,
        },
        Nominal::Circle {
            radius,
            speed: radius * omega,
        },
    ];
    let mut worst = 0.0f64;
    for on_flow in [false, true] {
        let settings = Settings {
            params: params.clone(),
            gains: keys.iter().map(|k| g(k)).collect(),
            period: 0.1,
            extrapolation: Some(extrapolation),
            integral: None,
            on_flow,
        };
        for m in &motions {
            let r = of_declaration(declaration, &settings, m).unwrap();
            worst = worst.max(r.spectral_radius);
        }
    }
    worst
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 8, failure_persistence: None, ..ProptestConfig::default() })]

    /// Whatever its budget and seed, the tuner writes only gains that meet its constraints,
    /// or reports the design infeasible and leaves its gains (one perturbed copy of the training
    /// run, for time).
    #[test]
    fn the_tuner_never_returns_gains_that_break_its_constraints(
        budget in 2usize..12,
        seed in 0u64..10_000,
        dynamic in any::<bool>(),
    ) {
        let name = if dynamic { "LABC-dynamic" } else { "C2" };
        let path = eight(&format!("prop-{name}-{budget}-{seed}"));
        let before = std::fs::read_to_string(&path).unwrap();
        let opts = TuneOptions { seed, robust: 1, ..TuneOptions::new(budget) };
        let t = tune_with(&path, name, &opts, &|| {}).unwrap();
        prop_assert!(t.evaluations <= budget, "{} runs for a budget of {budget}", t.evaluations);
        let after = std::fs::read_to_string(&path).unwrap();
        if let Some(why) = &t.infeasible {
            prop_assert_eq!(gains_in(&after, name), gains_in(&before, name));
            prop_assert!(after.contains("# Not tuned:"), "{}", why);
        } else {
            let gains = gains_in(&after, name);
            let rho = largest_rho(&path, name, &gains);
            prop_assert!(rho <= RHO_BOUND, "{name} {gains:?}: ρ {rho}");
            let (saturated, chatter) = training_measures(&path, name);
            prop_assert!(saturated <= labc::tune::SATURATED_BOUND, "{name} {gains:?}: saturated {saturated}");
            prop_assert!(chatter <= labc::tune::CHATTER_BOUND, "{name} {gains:?}: chatter {chatter}");
        }
    }
}

#[test]
fn a_design_unstable_at_every_gain_is_reported_infeasible_and_keeps_its_gains() {
    // C3 on its own model: the trapezoidal rule with its previous command held rings.
    let path = eight("c3");
    let before = std::fs::read_to_string(&path).unwrap();
    let t = tune(&path, "C3", 12, None, &|| {}).unwrap();
    let why = t.infeasible.as_deref().expect("infeasible");
    assert!(
        why.contains("spectral radius on its own model is above 0.97"),
        "{why}"
    );
    assert!(why.contains("w[n-1]"), "{why}");
    let after = std::fs::read_to_string(&path).unwrap();
    assert_eq!(gains_in(&after, "C3"), gains_in(&before, "C3"));
    assert!(after.contains("# Not tuned: `labc tune --controller C3 --budget 12 --robust 16`"));
    // The unconstrained search tunes it.
    let t = tune_with(
        &path,
        "C3",
        &TuneOptions {
            objective: Objective::Paper,
            ..TuneOptions::new(12)
        },
        &|| {},
    )
    .unwrap();
    assert!(t.infeasible.is_none());
    assert!(std::fs::read_to_string(&path)
        .unwrap()
        .contains("--objective paper`: training circle"));
}

/// Every controller of the scenario files meets the tuner's constraints at its gains, but those
/// the file reports infeasible (`# Not tuned:`, with the reason): its design's ρ on its own model
/// (the Euler map and the flow) about the scenario's motions and the training circle at most
/// 0.97, and on the training run, built here, at most 5 % saturated and a chatter index of at most
/// 0.05 after settling.
#[test]
fn the_scenario_files_gains_meet_the_constraints() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut infeasible = Vec::new();
    let mut checked = 0;
    for file in ["eight", "sine-disturbed", "vessel", "eight-limits", "rover"] {
        let path = root.join(format!("{file}.toml"));
        let text = std::fs::read_to_string(&path).unwrap();
        let s = Scenario::parse(&text, &path).unwrap();
        let mut motions = s.nominal_motions();
        let (_, radius, omega) = training_circle(&path);
        motions.push(Nominal::Circle {
            radius,
            speed: radius * omega,
        });
        for block in text.split("[[controller]]").skip(1) {
            let name = block
                .lines()
                .find_map(|l| l.strip_prefix("name = \""))
                .and_then(|l| l.strip_suffix('"'))
                .unwrap();
            if block.contains("# Not tuned:") {
                infeasible.push(format!("{file}/{name}"));
                continue;
            }
            if let Some(radii) = s.design_radii(name, &motions).unwrap() {
                for r in radii {
                    assert!(
                        r.spectral_radius <= RHO_BOUND,
                        "{file} {name}: ρ {} about {:?} (flow: {})",
                        r.spectral_radius,
                        r.motion,
                        r.on_flow
                    );
                }
            }
            let (saturated, chatter) = training_measures(&path, name);
            assert!(
                saturated <= labc::tune::SATURATED_BOUND,
                "{file} {name}: saturated {saturated}"
            );
            assert!(
                chatter <= labc::tune::CHATTER_BOUND,
                "{file} {name}: chatter {chatter}"
            );
            checked += 1;
        }
    }
    assert!(checked >= 25, "{checked}");
    // The designs no gain brings there: the trapezoidal C3 (its held command rings) and C5 (the
    // chord heading's mode at −1), on both robot scenarios.
    assert_eq!(
        infeasible,
        [
            "eight/C3",
            "eight/C5",
            "sine-disturbed/C3",
            "sine-disturbed/C5"
        ]
    );
}

/// A sweep's errors are typed: an option out of range names the option, a missing file its
/// path; nothing runs.
#[test]
fn sweep_errors_name_the_option_or_the_file() {
    use labc::sweep::SweepError;
    let path = eight("sweep-errors");
    let opts = |runs, spread| SweepOptions {
        runs,
        spread,
        seed: 1,
        duration: None,
    };
    let e = sweep(&path, &opts(0, 0.0), &|| {}).unwrap_err();
    assert!(
        matches!(
            &e,
            SweepError::Option {
                option: "--runs",
                ..
            }
        ),
        "{e}"
    );
    let e = sweep(&path, &opts(2, 1.5), &|| {}).unwrap_err();
    assert_eq!(e.to_string(), "spread 1.5 must lie in [0, 1)");
    let missing = path.with_file_name("missing.toml");
    let e = sweep(&missing, &opts(2, 0.0), &|| {}).unwrap_err();
    assert!(
        matches!(&e, SweepError::Read { path, .. } if path == &missing),
        "{e}"
    );
}

#[test]
fn tune_and_radii_errors_name_the_option_the_file_or_the_controller() {
    use labc::scenario::RadiiError;
    use labc::tune::TuneError;
    let path = eight("tune-errors");
    let e = tune(&path, "C2", 0, None, &|| {}).unwrap_err();
    assert!(
        matches!(
            &e,
            TuneError::Option {
                option: "--budget",
                ..
            }
        ),
        "{e}"
    );
    let e = tune(&path, "C9", 1, None, &|| {}).unwrap_err();
    assert!(
        matches!(&e, TuneError::File { path: p, message } if p == &path && message.contains("`C9`")),
        "{e}"
    );
    let missing = path.with_file_name("missing.toml");
    let e = tune(&missing, "C2", 1, None, &|| {}).unwrap_err();
    assert!(
        matches!(&e, TuneError::File { path: p, .. } if p == &missing),
        "{e}"
    );
    // Nothing was written by a refused tuning.
    assert_eq!(
        std::fs::read_to_string(&path).unwrap(),
        labc::paper::SCENARIOS[0]
            .1
            .replace("duration = 60.0", "duration = 20.0")
    );
    let s = Scenario::load(&path).unwrap();
    let line = [Nominal::Line {
        speed: 0.3,
        heading: 0.0,
    }];
    assert_eq!(
        s.design_radii("C9", &line).unwrap_err(),
        RadiiError::NoController("C9".into())
    );
    assert_eq!(s.design_radii("C6", &line).unwrap(), None);
}

#[test]
fn the_report_refuses_its_options_before_it_writes() {
    use labc::paper::{PaperError, PaperOptions};
    let out = std::env::temp_dir().join(format!("labc-paper-refused-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    for (opts, option) in [
        (
            PaperOptions {
                map_size: 1,
                ..PaperOptions::new(out.clone())
            },
            "--map-size",
        ),
        (
            PaperOptions {
                runs: 0,
                ..PaperOptions::new(out.clone())
            },
            "--runs",
        ),
        (
            PaperOptions {
                spread: 1.0,
                ..PaperOptions::new(out.clone())
            },
            "--spread",
        ),
    ] {
        let e = labc::paper::run(&opts).err().expect("refused");
        assert!(
            matches!(&e, PaperError::Option { option: o, .. } if *o == option),
            "{e}"
        );
        assert!(!out.exists(), "{option}: nothing is written");
    }
}

/// The tune's note says how the written gains fare on the scenario's own perturbed runs, beyond
/// its training circle: the dynamic robot's predictive design at gains with an almost deadbeat
/// inner loop (v = 0.003312, w = 0.000234) holds every bound on its training run, yet on the
/// eight's 32 perturbed runs some swing the turn command across its range after settling. The
/// note's count is the count of the same draws run with every controller of the file (`labc
/// sweep`'s and the report's), and the shipped gains are within the bounds in all 32.
#[test]
fn the_note_reports_the_gains_on_the_scenarios_own_perturbed_runs() {
    let shipped = labc::paper::SCENARIOS[0].1;
    let line = shipped
        .lines()
        .skip_while(|l| !l.contains("name = \"LABC-dynamic-predictive\""))
        .find(|l| l.starts_with("gains = "))
        .unwrap();
    let old = "gains = { x = 0.4737, y = 0.4737, theta = 0.2341, v = 0.003312, w = 0.000234 }";
    let path = scratch("validation", &shipped.replacen(line, old, 1));
    let only_the_file = |robust| TuneOptions {
        robust,
        ..TuneOptions::new(1)
    };
    let t = tune_with(&path, "LABC-dynamic-predictive", &only_the_file(0), &|| {}).unwrap();
    assert!(t.infeasible.is_none(), "{:?}", t.infeasible);
    assert!(t.after.feasible(), "{:?}", t.after);
    let v = t.validation.clone().expect("validated");
    // The same draws with every controller of the file, counted here.
    let text = std::fs::read_to_string(&path).unwrap();
    let draws = SweepOptions {
        runs: labc::tune::VALIDATION_RUNS,
        spread: labc::tune::ROBUST_SPREAD,
        seed: 1,
        duration: None,
    };
    let summarise = |r: &labc::scenario::RunResult| {
        (
            r.metrics.saturated_after_settle,
            r.metrics.chatter,
            labc::sweep::lost(r),
        )
    };
    let (names, runs) = labc::sweep::run_draws(&text, &path, &draws, &summarise, &|| {}).unwrap();
    let i = names
        .iter()
        .position(|n| n == "LABC-dynamic-predictive")
        .unwrap();
    let over = runs
        .iter()
        .filter_map(|d| d[i])
        .filter(|&(s, c, lost)| {
            !lost && (s > labc::tune::SATURATED_BOUND || c > labc::tune::CHATTER_BOUND)
        })
        .count();
    assert!(over > 0 && v.worst_chatter > 1.0, "{v:?}");
    assert_eq!((v.runs, v.over, v.failed), (32, over, 0), "{v:?}");
    assert!(std::fs::read_to_string(&path).unwrap().contains(&format!(
        "on the scenario's own 32 perturbed runs: {over} of 32 over a bound and 0 failed"
    )));
    // The shipped gains, checked on the default copies and then on the scenario's runs.
    let path = scratch("validation-shipped", shipped);
    let t = tune_with(
        &path,
        "LABC-dynamic-predictive",
        &only_the_file(labc::tune::DEFAULT_ROBUST),
        &|| {},
    )
    .unwrap();
    let v = t.validation.expect("validated");
    assert_eq!((v.over, v.failed), (0, 0), "{v:?}");
    assert!(v.worst_chatter < labc::tune::CHATTER_BOUND, "{v:?}");
}

//! `labc tune` and `labc sweep`: the search reaches a known minimiser, tuning writes gains that
//! lower the training cost back into the file (the rest of it unchanged), and a sweep is
//! reproducible and, with spread 0, the nominal run.

use labc::scenario::Scenario;
use labc::sweep::{sweep, SweepOptions};
use labc::tune::{nelder_mead, tune};
use std::path::PathBuf;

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
    assert_eq!(s.controller_count(), 9);
    assert!(after.contains("# Gains tuned by `labc tune --controller C2 --budget 30`"));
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
    // The sacrificed gain at or below the tracked one (the search's region).
    let v: std::collections::HashMap<_, _> = t.values.iter().cloned().collect();
    assert!(v["theta"] <= v["x"], "{v:?}");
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
    assert!(e.contains("no `[[controller]]` named `C9`"), "{e}");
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
    assert_eq!(r.len(), costs.len());
    for (c, nominal) in r.iter().zip(&costs) {
        assert_eq!(c.failed, 0);
        assert_eq!(c.costs, vec![*nominal; 3], "{}", c.name);
    }
    let opts = SweepOptions {
        runs: 6,
        spread: 0.2,
        seed: 11,
        duration: None,
    };
    let a = sweep(&path, &opts, &|| {}).unwrap();
    let b = sweep(&path, &opts, &|| {}).unwrap();
    assert_eq!(a, b);
    let c = sweep(&path, &SweepOptions { seed: 12, ..opts }, &|| {}).unwrap();
    assert_ne!(a, c);
    // The draws do change the runs.
    assert!(a[0].costs.iter().any(|v| (v - costs[0]).abs() > 1e-6));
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

//! The report's text: the claims judged on the perturbed runs, the tables, `summary.md`,
//! `summary.csv`, the results document and the console table.

use super::*;

/// The paper's controllers C1–C8 of a scenario, with one measure's spread each.
pub(super) fn paper_controllers(
    s: &ScenarioRuns,
    key: fn(&Measures) -> f64,
) -> Vec<(String, Spread)> {
    s.perturbed
        .iter()
        .filter(|p| is_paper_controller(&p.name))
        .map(|p| (p.name.clone(), p.spread(key)))
        .collect()
}

/// C1 … C8.
pub(super) fn is_paper_controller(name: &str) -> bool {
    let b = name.as_bytes();
    b.len() == 2 && b[0] == b'C' && (b'1'..=b'8').contains(&b[1])
}

/// The ranking by median, as text: `C4 9.80 (9.79–9.81) < C3 … ≈ C7 …`, `<` where the one
/// before is clearly below (its range under the next one's), `≈` where the ranges overlap.
/// `mark` gives what to say after a name (a design not stable on its own model).
pub(super) fn ranking(
    mut v: Vec<(String, Spread)>,
    mark: impl Fn(&str) -> Option<String>,
) -> String {
    v.sort_by(|a, b| a.1.median.total_cmp(&b.1.median));
    let mut s = String::new();
    for (i, (n, sp)) in v.iter().enumerate() {
        if i > 0 {
            s.push_str(if v[i - 1].1.beats(sp) { " < " } else { " ≈ " });
        }
        match mark(n) {
            Some(m) => write!(s, "{n} ({m}) {}", sp.show(1.0)),
            None => write!(s, "{n} {}", sp.show(1.0)),
        }
        .expect("a String");
    }
    s
}

/// What a ranking says of a LABC design of `s` that is not stable on its own model: `unstable
/// on its own model, ρ 3.63` (a cost it wins is no reason to ship it); `None` for a stable
/// design and for controllers that are not LABC designs.
pub(super) fn stability_mark(s: &ScenarioRuns, name: &str) -> Option<String> {
    let rho = s.rho(name)?;
    match labc_codegen::stability::Verdict::of(rho) {
        labc_codegen::stability::Verdict::Stable => None,
        v => Some(format!("{} on its own model, ρ {rho:.2}", v.name())),
    }
}

/// Whether every one of `better` beats every one of `worse`: holds when each clearly does, fails
/// when one of `worse` clearly beats one of `better`, a tie otherwise.
pub(super) fn all_beat(better: &[&Spread], worse: &[&Spread]) -> Outcome {
    if better.is_empty() || worse.is_empty() {
        return Outcome::Tie;
    }
    if better.iter().all(|b| worse.iter().all(|w| b.beats(w))) {
        Outcome::Holds
    } else if worse.iter().any(|w| better.iter().any(|b| w.beats(b))) {
        Outcome::DoesNotHold
    } else {
        Outcome::Tie
    }
}

/// The paper's claims, judged on the perturbed runs' spreads.
pub fn claims(scenarios: &[ScenarioRuns]) -> Vec<Claim> {
    let mut out = Vec::new();
    let by_name = |n: &str| scenarios.iter().find(|s| s.name == n);
    // 1. Every controller reaches and follows the references.
    let mut worst = Vec::new();
    let mut above = 0usize;
    let mut unsure = 0usize;
    for s in scenarios.iter().filter(|s| s.name != "vessel") {
        for p in s.perturbed.iter().filter(|p| is_paper_controller(&p.name)) {
            let e = p.spread(|m| m.settled_error);
            if e.low >= 0.1 {
                above += 1;
            } else if e.high >= 0.1 {
                unsure += 1;
            }
            worst.push(format!("{} {}: {} m", s.name, p.name, e.show(1.0)));
        }
    }
    let follow = if above > 0 {
        Outcome::DoesNotHold
    } else if unsure > 0 {
        Outcome::Tie
    } else {
        Outcome::Holds
    };
    out.push(Claim {
        claim: "every controller reaches and follows the references (position error below 0.1 m after the settling time)".into(),
        total: follow,
        settled: follow,
        evidence: format!("largest error after settling: {}", worst.join("; ")),
    });
    let total = |m: &Measures| m.cost;
    let settled = |m: &Measures| m.settled_cost;
    if let Some(eight) = by_name("eight") {
        let best = |key: fn(&Measures) -> f64| {
            let v = paper_controllers(eight, key);
            let c5: Vec<&Spread> = v.iter().filter(|x| x.0 == "C5").map(|x| &x.1).collect();
            let others: Vec<&Spread> = v.iter().filter(|x| x.0 != "C5").map(|x| &x.1).collect();
            all_beat(&c5, &others)
        };
        let rel = |key: fn(&Measures) -> f64| -> String {
            let c5 = eight.perturbed("C5").map(|p| p.spread(key).median);
            ["C6", "C7", "C8"]
                .iter()
                .filter_map(|n| Some((n, eight.perturbed(n)?.spread(key).median)))
                .map(|(n, v)| match c5 {
                    Some(c5) => format!("{n} {:+.0} %", 100.0 * (c5 - v) / v),
                    None => format!("{n} (no C5)"),
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        out.push(Claim {
            claim: "on the eight, C5 has the lowest tracking cost, up to 25 % below C6–C8".into(),
            total: best(total),
            settled: best(settled),
            evidence: format!(
                "total: {}; C5's median against C6–C8: {}. After settling: {}; C5's median against C6–C8: {}",
                ranking(paper_controllers(eight, total), |n| stability_mark(eight, n)),
                rel(total),
                ranking(paper_controllers(eight, settled), |n| stability_mark(eight, n)),
                rel(settled)
            ),
        });
    }
    if let Some(sine) = by_name("sine-disturbed") {
        let top2 = |key: fn(&Measures) -> f64| {
            let v = paper_controllers(sine, key);
            let best: Vec<&Spread> = v
                .iter()
                .filter(|x| x.0 == "C4" || x.0 == "C5")
                .map(|x| &x.1)
                .collect();
            let others: Vec<&Spread> = v
                .iter()
                .filter(|x| x.0 != "C4" && x.0 != "C5")
                .map(|x| &x.1)
                .collect();
            all_beat(&best, &others)
        };
        let beat = |key: fn(&Measures) -> f64| {
            let v = paper_controllers(sine, key);
            let pick = |names: &[&str]| -> Vec<Spread> {
                v.iter()
                    .filter(|x| names.contains(&x.0.as_str()))
                    .map(|x| x.1)
                    .collect()
            };
            let (labc, lit) = (
                pick(&["C1", "C2", "C3", "C4", "C5"]),
                pick(&["C6", "C7", "C8"]),
            );
            all_beat(
                &labc.iter().collect::<Vec<_>>(),
                &lit.iter().collect::<Vec<_>>(),
            )
        };
        out.push(Claim {
            claim: "under disturbances (sine-disturbed), C4 and C5 track best".into(),
            total: top2(total),
            settled: top2(settled),
            evidence: format!(
                "total: {}; after settling: {}",
                ranking(paper_controllers(sine, total), |n| stability_mark(sine, n)),
                ranking(paper_controllers(sine, settled), |n| stability_mark(
                    sine, n
                ))
            ),
        });
        out.push(Claim {
            claim: "under disturbances, every one of C1–C5 beats every one of C6–C8".into(),
            total: beat(total),
            settled: beat(settled),
            evidence: "every range of C1–C5 against every range of C6–C8, in the ranking above"
                .into(),
        });
    }
    out
}

/// The table of one scenario's measures (medians with their 5–95 % ranges).
pub(super) fn scenario_table(sc: &ScenarioRuns) -> String {
    let mut s = format!(
        "| controller | cost (45) | cost t ≥ {0} s | max error t ≥ {0} s (m) | ρ (model / flow) | saturated (%) | saturated t ≥ {0} s (%) | effort | chatter | runs lost |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
        sc.settle_time
    );
    for p in &sc.perturbed {
        // An Euler design's ρ on its Euler map, then on the model's flow.
        let rho = match sc.stability.iter().find(|(n, _)| *n == p.name) {
            Some((_, Ok((r, _, Some(f))))) if (r - f).abs() >= 5e-4 => {
                format!("{r:.3} / {f:.3}")
            }
            Some((_, Ok((r, _, _)))) => format!("{r:.3}"),
            _ => "–".to_string(),
        };
        writeln!(
            s,
            "| {} | {} | {} | {} | {rho} | {} | {} | {} | {} | {} |",
            p.name,
            p.spread(|m| m.cost).show(1.0),
            p.spread(|m| m.settled_cost).show(1.0),
            p.spread(|m| m.settled_error).show(1.0),
            p.spread(|m| m.saturated).show(100.0),
            p.spread(|m| m.saturated_after).show(100.0),
            p.spread(|m| m.effort).show(1.0),
            p.spread(|m| m.chatter).show(1.0),
            p.lost()
        )
        .expect("a String");
    }
    s
}

pub(super) fn summary_md(
    scenarios: &[ScenarioRuns],
    claims: &[Claim],
    map: &GainMap,
    regions: &[GainRegion],
    opts: &PaperOptions,
) -> String {
    let mut s = String::from(
        "# labc paper: the paper's experiments on the realistic plants\n\n\
         Robot scenarios: the true plant is the dynamic Pioneer 3-DX (with laser) with its command \
         limits |V| ≤ 0.75 m/s, |W| ≤ 1.745 rad/s, integrated by RK4 with 10 substeps per period, \
         T = 0.1 s, starting at rest at the origin. The cost (45) is Σ ½ (e_x² + e_y²) over the \
         samples; the total is dominated by the first seconds from the 1.4 m initial error, where \
         every controller is limited by the speed saturation, so the cost after settling is shown \
         beside it. Each scenario's folder holds its nominal run's time series, its own summary \
         and its figures.\n\n",
    );
    writeln!(
        s,
        "Every number below is the median over {} perturbed runs of the scenario (seed {}), with its 5–95 % range in parentheses, printed to the digits that range supports: the true plant's parameters ×[1 ± {p} %], the initial position ± {} m and heading ± {} rad, each disturbance's size ×[1 ± {p} %] and its phase (a pulse shifted by up to {p} % of its length, a sine by up to {} rad). A ranking whose ranges overlap is a tie. ρ is the spectral radius of a LABC design's closed loop on its own model (for an Euler design on its Euler map, then on the model's flow; see the last section); saturated is the share of the samples at which a command was clipped, and chatter the mean jump of the clipped command per sample after settling, relative to its limit. A run is lost when the controller erred, the plant diverged or the run ended more than {} m off the reference (a loop caught in a cycle at its limits); the last column counts them.\n",
        opts.runs,
        opts.seed,
        opts.spread,
        opts.spread,
        round3(opts.spread * std::f64::consts::PI),
        crate::sweep::LOST_DISTANCE,
        p = round3(100.0 * opts.spread),
    )
    .expect("a String");
    s.push_str("## The paper's claims here\n\n| claim | on the total cost | after settling |\n|---|---|---|\n");
    for c in claims {
        writeln!(
            s,
            "| {} | {} | {} |",
            c.claim,
            c.total.name(),
            c.settled.name()
        )
        .expect("a String");
    }
    s.push('\n');
    for c in claims {
        writeln!(s, "- {}: {}", c.claim, c.evidence).expect("a String");
    }
    for sc in scenarios {
        s.push_str(&scenario_section(sc));
    }
    s.push_str(&gain_map_section(map));
    s.push_str(&stability_section(scenarios));
    write!(
        s,
        "\n## Stable uniform gains of the designs\n\nEvery gain of a design set to the same `k` (T = {REGION_PERIOD} s), the closed loop on the design's own model linearised about a straight line at {REGION_SPEED} m/s as above; the gains tried are 0, 0.01, …, 0.99 (0.2, 0.4, …, 20 1/s in continuous time). A design with no stable gain cannot be made stable by tuning its gains alone.\n\n{}",
        regions_table(regions)
    )
    .expect("a String");
    s
}

/// One scenario's section: its table, the saturation per input, C5 against the literature
/// controllers and its figures.
fn scenario_section(sc: &ScenarioRuns) -> String {
    let mut s = String::new();
    writeln!(s, "\n## {}\n", sc.name).expect("a String");
    s.push_str(&scenario_table(sc));
    let inputs = sc
        .results
        .first()
        .map(|r| r.trace.plant_input_names.clone())
        .unwrap_or_default();
    let per_input: Vec<String> = sc
        .perturbed
        .iter()
        .map(|p| {
            let each: Vec<String> = inputs
                .iter()
                .enumerate()
                .map(|(j, n)| {
                    let sp = p.spread(|m| m.saturated_inputs.get(j).copied().unwrap_or(0.0));
                    format!("{n} {}", sp.show(100.0))
                })
                .collect();
            format!("{} {}", p.name, each.join(", "))
        })
        .collect();
    writeln!(
        s,
        "\nSaturated after settling, per input (%): {}.",
        per_input.join("; ")
    )
    .expect("a String");
    if let Some(c5) = sc.perturbed("C5") {
        let key = |m: &Measures| m.cost;
        let rel: Vec<String> = ["C6", "C7", "C8"]
            .iter()
            .filter_map(|n| sc.perturbed(n).map(|r| (n, r)))
            .map(|(n, r)| {
                let (a, b) = (c5.spread(key), r.spread(key));
                let (sa, sb) = (c5.spread(|m| m.settled_cost), r.spread(|m| m.settled_cost));
                format!(
                    "{n}: {:+.0} % total{}, {:+.0} % after settling{}",
                    100.0 * (a.median - b.median) / b.median,
                    tie_note(&a, &b),
                    100.0 * (sa.median - sb.median) / sb.median,
                    tie_note(&sa, &sb)
                )
            })
            .collect();
        if !rel.is_empty() {
            writeln!(s, "\nC5's median cost relative to {}.", rel.join("; ")).expect("a String");
        }
    }
    let figs = if sc.name == "vessel" {
        "path, error_x, error_y, cost, disturbance, heading, thrust"
    } else if sc.name == "sine-disturbed" {
        "trajectories, error_x, error_y, cost, disturbance"
    } else {
        "trajectories, error_x, error_y, cost"
    };
    writeln!(
        s,
        "\nFigures of the nominal run (`{}/`, SVG and PNG): {figs}.",
        sc.name
    )
    .expect("a String");
    let stem = if sc.name == "vessel" {
        "path"
    } else {
        "trajectories"
    };
    writeln!(s, "\n![{}]({}/{stem}.png)", sc.name, sc.name).expect("a String");
    s
}

/// The gain-stability map's section.
fn gain_map_section(map: &GainMap) -> String {
    let mut s = String::new();
    s.push_str("\n## Gain-stability map of C2\n\n");
    let count = |g: &Vec<Vec<Option<GainRun>>>| {
        g.iter()
            .flatten()
            .filter(|c| c.is_some_and(|c| c.converged))
            .count()
    };
    let total = map.gains.len() * map.gains.len();
    let below = |g: &Vec<Vec<Option<GainRun>>>| {
        let (mut ok, mut n) = (0, 0);
        for (j, row) in g.iter().enumerate() {
            for (i, c) in row.iter().enumerate() {
                if map.gains[j] <= map.gains[i] + 1e-12 {
                    n += 1;
                    ok += usize::from(c.is_some_and(|c| c.converged));
                }
            }
        }
        (ok, n)
    };
    let (pb, pn) = below(&map.perfect);
    let (rb, rn) = below(&map.realistic);
    writeln!(
        s,
        "C2 from 2.2 m off a straight line at 0.2 m/s, 30 s, gains in [0, 0.95] (x = y = tracked, θ = heading); a run converges when its last position error is below 5 cm (black cells: it did not). The perfect model is the Euler map the design assumes; the realistic plant the dynamic robot with its limits in the harness. Perfect model: {} of {total} converge, {pb} of the {pn} with heading gain ≤ tracked gain. Realistic plant: {} of {total}, {rb} of {rn}. `gain-map.csv` holds every cell's cost.\n\n![perfect](gain-map/perfect.png)\n![realistic](gain-map/realistic.png)",
        count(&map.perfect),
        count(&map.realistic)
    )
    .expect("a String");
    s
}

/// The stability of every LABC design on its own model.
fn stability_section(scenarios: &[ScenarioRuns]) -> String {
    let mut s = String::new();
    s.push_str("\n\n## Stability of the LABC designs on their own models\n\nEach LABC controller's closed loop on its own design model (the Euler map for an Euler design, the model's flow with the command held otherwise), at the scenario's gains, linearised about a straight line at the reference's initial speed (`labc check` gives the details). ρ is the spectral radius: below 1 a small error decays by about ρ per sample, above 1 it grows. For the Euler designs, ρ on the model's flow (`labc check --flow`) says how the design fares on the continuous plant its Euler map approximates. `labc tune` keeps both at or below 0.97; a design that no gain of its range brings there is reported infeasible in its scenario file and keeps documented gains.\n\n| scenario | controller | ρ | verdict | slowest mode in | ρ on the flow |\n|---|---|---:|---|---|---:|\n");
    for sc in scenarios {
        for (name, r) in &sc.stability {
            match r {
                Ok((rho, at, flow)) => writeln!(
                    s,
                    "| {} | {name} | {rho:.4} | {} | {at} | {} |",
                    sc.name,
                    labc_codegen::stability::Verdict::of(*rho).name(),
                    flow.map_or("–".to_string(), |f| format!("{f:.4}"))
                ),
                Err(e) => writeln!(s, "| {} | {name} | – | not analysed: {e} | | |", sc.name),
            }
            .expect("a String");
        }
    }
    s
}

/// `v` to three significant digits.
pub(super) fn round3(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let scale = 10f64.powi(2 - v.abs().log10().floor() as i32);
    (v * scale).round() / scale
}

/// ` (a tie)` when the two ranges overlap.
pub(super) fn tie_note(a: &Spread, b: &Spread) -> &'static str {
    if a.beats(b) || b.beats(a) {
        ""
    } else {
        " (a tie)"
    }
}

pub(super) fn summary_csv(scenarios: &[ScenarioRuns]) -> String {
    type Measure = (&'static str, fn(&Measures) -> f64);
    let measures: [Measure; 7] = [
        ("cost", |m| m.cost),
        ("cost_after_settle", |m| m.settled_cost),
        ("max_error_after_settle", |m| m.settled_error),
        ("saturated_fraction", |m| m.saturated),
        ("saturated_after_settle", |m| m.saturated_after),
        ("effort", |m| m.effort),
        ("chatter", |m| m.chatter),
    ];
    let mut s = String::from("scenario,controller,rho,rho_flow");
    for (m, _) in &measures {
        write!(s, ",{m},{m}_median,{m}_p5,{m}_p95").expect("a String");
    }
    s.push_str(",iae_x,iae_y,max_error,mean_step_us,failed_runs,lost_runs\n");
    for sc in scenarios {
        for (r, p) in sc.results.iter().zip(&sc.perturbed) {
            let stab = sc
                .stability
                .iter()
                .find(|(n, _)| *n == r.name)
                .and_then(|(_, s)| s.as_ref().ok());
            let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:?}"));
            write!(
                s,
                "{},{},{},{}",
                sc.name,
                r.name,
                opt(stab.map(|s| s.0)),
                opt(stab.and_then(|s| s.2))
            )
            .expect("a String");
            let nominal = Measures::of(r, sc.settle_time);
            for (_, f) in &measures {
                let sp = p.spread(*f);
                write!(
                    s,
                    ",{:?},{:?},{:?},{:?}",
                    f(&nominal),
                    sp.median,
                    sp.low,
                    sp.high
                )
                .expect("a String");
            }
            let m = &r.metrics;
            writeln!(
                s,
                ",{:?},{:?},{:?},{:?},{},{}",
                m.iae.first().copied().unwrap_or(f64::NAN),
                m.iae.get(1).copied().unwrap_or(f64::NAN),
                m.max_error,
                m.mean_step_seconds * 1e6,
                p.failed,
                p.lost()
            )
            .expect("a String");
        }
    }
    s
}

pub(super) fn console_table(scenarios: &[ScenarioRuns], claims: &[Claim]) -> String {
    let mut s = String::new();
    for sc in scenarios {
        writeln!(
            s,
            "{} (medians over the perturbed runs, 5–95 % range)",
            sc.name
        )
        .expect("a String");
        for p in &sc.perturbed {
            writeln!(
                s,
                "  {:<24} cost (45) {:<24} t ≥ {:>3} s {}",
                p.name,
                p.spread(|m| m.cost).show(1.0),
                sc.settle_time,
                p.spread(|m| m.settled_cost).show(1.0),
            )
            .expect("a String");
        }
    }
    s.push_str("claims (total / after settling):\n");
    for c in claims {
        writeln!(
            s,
            "  {} / {}: {}",
            c.total.name(),
            c.settled.name(),
            c.claim
        )
        .expect("a String");
    }
    s
}

/// The command that writes the repository's copy of the results.
pub const RESULTS_COMMAND: &str = "cargo run --release -- paper --results docs/results.md";

/// `summary.md` as a document that stands outside the report folder (the repository's
/// `docs/results.md`, which a test holds to what `labc paper` writes): headed by the command
/// that writes it, each figure named by its path in the report folder instead of shown.
pub fn results_md(summary: &str) -> String {
    let mut out = format!(
        "<!-- Written by `labc paper` (`{RESULTS_COMMAND}`), which also writes it into its \
         report folder as results.md beside summary.md. Do not edit: run the command again. -->\n\n"
    );
    for line in summary.lines() {
        let figure = line
            .strip_prefix("![")
            .and_then(|rest| rest.split_once("]("))
            .and_then(|(alt, rest)| Some((alt, rest.strip_suffix(')')?)));
        match figure {
            Some((alt, path)) => {
                out.push_str(&format!("Figure ({alt}): `{path}` in the report folder.\n"))
            }
            None => {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    out
}

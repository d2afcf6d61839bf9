//! `labc paper` on shortened scenarios writes every promised file (PNG figures decode and are not
//! blank, SVG figures parse, CSVs have their documented columns), its cost (45) is what the
//! written time series give, its perturbed runs are reproducible by seed and with a spread of 0
//! are the nominal run, every LABC row prints its ρ, the figures' legends show the series'
//! colours outside the data, the costs after settling are on a log axis, no axis prints its value
//! labels over each other, and the harness's RK4
//! integration of the true plant agrees with an adaptive eighth-order solver (ode_solvers'
//! DOP853 at tolerances 1e-10 relative, 1e-12 absolute) on the paper's scenarios.

use labc::paper::{run, PaperOptions, SCENARIOS};
use labc::scenario::Scenario;
use ode_solvers::{Dop853, OutputType, SVector, System};
use std::path::{Path, PathBuf};

fn options(dir: &str) -> PaperOptions {
    let out = std::env::temp_dir().join(format!("labc-paper-{}-{dir}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    PaperOptions {
        duration: Some(12.0),
        map_size: 3,
        progress: false,
        runs: 4,
        ..PaperOptions::new(out)
    }
}

fn report(dir: &str) -> (PathBuf, labc::paper::PaperReport) {
    let opts = options(dir);
    let r = run(&opts).unwrap();
    (opts.out, r)
}

/// The controllers of every paper scenario.
fn controllers() -> usize {
    SCENARIOS
        .iter()
        .map(|(n, t)| Scenario::parse(t, Path::new(n)).unwrap().controller_count())
        .sum()
}

fn check_png(path: &Path) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(file)
        .read_info()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (900, 600), "{}", path.display());
    // Not blank: more than one colour.
    assert!(buf.iter().any(|&b| b != buf[0]), "{}", path.display());
}

fn check_svg(path: &Path) {
    let text = std::fs::read_to_string(path).unwrap();
    let doc =
        roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    assert!(doc.descendants().count() > 50, "{}", path.display());
}

#[test]
fn the_report_has_every_file_and_its_costs_are_the_series() {
    let (out, report) = report("files");
    for name in ["summary.md", "summary.csv"] {
        assert!(out.join(name).is_file(), "{name}");
    }
    let mut figures = vec![
        "eight/trajectories",
        "eight/error_x",
        "eight/error_y",
        "eight/cost",
        "sine-disturbed/trajectories",
        "sine-disturbed/error_x",
        "sine-disturbed/error_y",
        "sine-disturbed/cost",
        "sine-disturbed/disturbance",
        "vessel/path",
        "vessel/heading",
        "vessel/thrust",
        "vessel/disturbance",
        "gain-map/perfect",
        "gain-map/realistic",
    ];
    figures.sort();
    for f in &figures {
        check_png(&out.join(format!("{f}.png")));
        check_svg(&out.join(format!("{f}.svg")));
    }
    // The time series: documented columns, and the reported cost (45) recomputed from them.
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let mut rows = summary.lines();
    let mut header = "scenario,controller,rho,rho_flow".to_string();
    for m in [
        "cost",
        "cost_after_settle",
        "max_error_after_settle",
        "saturated_fraction",
        "saturated_after_settle",
        "effort",
        "chatter",
    ] {
        header += &format!(",{m},{m}_median,{m}_p5,{m}_p95");
    }
    header += ",iae_x,iae_y,max_error,mean_step_us,failed_runs,lost_runs";
    assert_eq!(rows.next().unwrap(), header);
    let mut checked = 0;
    for row in rows {
        let f: Vec<&str> = row.split(',').collect();
        let (scenario, controller, cost) = (f[0], f[1], f[4].parse::<f64>().unwrap());
        let csv =
            std::fs::read_to_string(out.join(scenario).join(format!("{controller}.csv"))).unwrap();
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |n: &str| {
            header
                .iter()
                .position(|h| *h == n)
                .unwrap_or_else(|| panic!("{scenario}/{controller}: no column {n} in {header:?}"))
        };
        let (t, x, y, xr, yr) = (col("t"), col("x"), col("y"), col("x_ref"), col("y_ref"));
        assert_eq!(t, 0);
        assert!(header.iter().any(|h| h.ends_with("_cmd")), "{header:?}");
        let mut sum = 0.0;
        let mut n = 0;
        for line in lines {
            let v: Vec<f64> = line.split(',').map(|s| s.parse().unwrap()).collect();
            sum += 0.5 * ((v[xr] - v[x]).powi(2) + (v[yr] - v[y]).powi(2));
            n += 1;
        }
        assert_eq!(n, 120, "{scenario}/{controller}: 12 s at T = 0.1 s");
        assert!(
            (sum - cost).abs() <= 1e-9 * cost.max(1.0),
            "{scenario}/{controller}: {sum} from the CSV, {cost} reported"
        );
        checked += 1;
    }
    assert_eq!(checked, controllers());
    assert_eq!(report.scenarios.len(), 3);
    // The claims are stated in the summary from the numbers.
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    for c in &report.claims {
        assert!(md.contains(&c.claim), "{}", c.claim);
    }
    assert!(md.contains("C5's median cost relative to C6"));
    assert!(md.contains("![eight](eight/trajectories.png)"));
    // The table of stable gains.
    let regions = labc::paper::stable_gain_regions().unwrap();
    assert!(md.contains("## Stable uniform gains of the designs"));
    assert!(md.contains(&labc::paper::regions_table(&regions)));
    // The results document is the summary with each figure named instead of shown, and every
    // other line as it is.
    let results = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert_eq!(results, labc::paper::results_md(&md));
    assert!(results.starts_with("<!-- Written by `labc paper`"));
    assert!(!results.contains("!["));
    assert!(results.contains("Figure (eight): `eight/trajectories.png` in the report folder."));
    let figures = md.lines().filter(|l| l.starts_with("![")).count();
    assert!(figures >= 4);
    assert_eq!(results.matches("Figure (").count(), figures);
    for line in md.lines().filter(|l| !l.starts_with("![")) {
        assert!(results.lines().any(|r| r == line), "{line}");
    }
    // Every LABC row of the scenario tables prints its ρ, the others a dash.
    for sc in &report.scenarios {
        let section = md
            .split(&format!("\n## {}\n", sc.name))
            .nth(1)
            .unwrap()
            .split("\n## ")
            .next()
            .unwrap();
        for p in &sc.perturbed {
            let row = section
                .lines()
                .find(|l| l.starts_with(&format!("| {} |", p.name)))
                .unwrap_or_else(|| panic!("{}: no row for {}", sc.name, p.name));
            let rho = row.split('|').nth(5).unwrap().trim();
            if sc.stability.iter().any(|(n, _)| *n == p.name) {
                // ρ on the design model (then, for an Euler design, on the flow).
                let v: f64 = rho
                    .split(" / ")
                    .next()
                    .unwrap()
                    .parse()
                    .unwrap_or_else(|_| panic!("{} {}: ρ `{rho}`", sc.name, p.name));
                assert_eq!(
                    Some(v),
                    sc.rho(&p.name).map(|r| (r * 1000.0).round() / 1000.0)
                );
            } else {
                assert_eq!(rho, "–", "{row}");
            }
        }
    }
    // A ranking never offers a design that is not stable on its own model without saying so:
    // every paper controller ranked in a claim's evidence carries its verdict when ρ ≥ 1
    // (which scenario's ρ a claim ranks is in the report; here only that the mark is there).
    for c in &report.claims {
        for sc in &report.scenarios {
            for (name, _) in &sc.stability {
                let Some(rho) = sc.rho(name) else { continue };
                let ranked = format!(" {name} ");
                if rho < 1.0 - labc::codegen::stability::MARGIN || !c.evidence.contains(&ranked) {
                    continue;
                }
                assert!(
                    c.evidence
                        .contains(&format!("{name} (unstable on its own model, ρ "))
                        || c.evidence
                            .contains(&format!("{name} (marginal on its own model, ρ ")),
                    "{}: {name} (ρ {rho}) unmarked in {}",
                    sc.name,
                    c.evidence
                );
            }
        }
    }
}

/// The polylines of an SVG figure: `(stroke, stroke width, first point)`.
fn polylines(path: &Path) -> Vec<(String, String, (f64, f64))> {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    doc.descendants()
        .filter(|n| n.has_tag_name("polyline"))
        .map(|n| {
            let points = n.attribute("points").unwrap_or("");
            let first = points.split_whitespace().next().unwrap_or("0,0");
            let (x, y) = first.split_once(',').unwrap();
            (
                n.attribute("stroke").unwrap_or("").to_string(),
                n.attribute("stroke-width").unwrap_or("").to_string(),
                (x.parse().unwrap(), y.parse().unwrap()),
            )
        })
        .collect()
}

/// Every text of an SVG figure.
fn texts(path: &Path) -> Vec<(String, (f64, f64))> {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| {
            let at = |a: &str| n.attribute(a).and_then(|v| v.parse().ok()).unwrap_or(0.0);
            (
                n.text().unwrap_or("").trim().to_string(),
                (at("x"), at("y")),
            )
        })
        .collect()
}

#[test]
fn the_figures_read_legends_outside_the_data_log_costs_and_clean_labels() {
    let (out, report) = report("figures");
    let hex = |c: plotters::style::RGBColor| format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2);
    for sc in &report.scenarios {
        let path_stem = if sc.name == "vessel" {
            "path"
        } else {
            "trajectories"
        };
        let mut line_figures = vec![path_stem, "error_x", "error_y"];
        if sc.name == "vessel" {
            line_figures.extend(["heading", "thrust"]);
        }
        // The controllers' colours in file order, then the reference's on the path figure.
        let expected: Vec<String> = (0..sc.results.len())
            .map(|k| hex(labc::figures::color(k)))
            .collect();
        for f in line_figures {
            let svg = out.join(&sc.name).join(format!("{f}.svg"));
            let lines = polylines(&svg);
            // Data lines (width 2) lie left of the legend column (its last 215 px), the swatches
            // (width 3) in it.
            let legend: Vec<&(String, String, (f64, f64))> =
                lines.iter().filter(|l| l.1 == "3").collect();
            let data: Vec<&(String, String, (f64, f64))> =
                lines.iter().filter(|l| l.1 == "2").collect();
            assert!(legend.iter().all(|l| l.2 .0 >= 680.0), "{}", svg.display());
            assert!(data.iter().all(|l| l.2 .0 < 680.0), "{}", svg.display());
            let mut swatches: Vec<String> = Vec::new();
            for l in &legend {
                if !swatches.contains(&l.0) {
                    swatches.push(l.0.clone());
                }
            }
            let mut want = expected.clone();
            if f == path_stem {
                want.push(hex(labc::figures::REFERENCE));
            }
            assert_eq!(swatches, want, "{}: legend colours", svg.display());
            let mut drawn: Vec<String> = data.iter().map(|l| l.0.clone()).collect();
            drawn.sort();
            drawn.dedup();
            let mut sorted = want.clone();
            sorted.sort();
            assert_eq!(drawn, sorted, "{}: series colours", svg.display());
        }
        // The costs after settling on a log axis: its labels are successive powers of ten.
        let cost = texts(&out.join(&sc.name).join("cost.svg"));
        let powers: Vec<i32> = cost
            .iter()
            .filter_map(|(t, _)| t.strip_prefix("1e").and_then(|k| k.parse().ok()))
            .collect();
        assert!(powers.len() >= 2, "{}: {cost:?}", sc.name);
        assert!(powers.windows(2).all(|w| w[1] == w[0] + 1), "{powers:?}");
    }
    // The disturbance's pulses are steps: somewhere a line jumps at one time.
    let svg = out.join("sine-disturbed/disturbance.svg");
    let text = std::fs::read_to_string(&svg).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let jumps = doc
        .descendants()
        .filter(|n| n.has_tag_name("polyline") && n.attribute("stroke-width") == Some("2"))
        .any(|n| {
            let pts: Vec<(f64, f64)> = n
                .attribute("points")
                .unwrap()
                .split_whitespace()
                .map(|p| {
                    let (x, y) = p.split_once(',').unwrap();
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect();
            pts.windows(2)
                .any(|w| w[0].0 == w[1].0 && (w[0].1 - w[1].1).abs() > 20.0)
        });
    assert!(
        jumps,
        "{}: the pulses are not drawn as steps",
        svg.display()
    );
    // The gain map's CSV has every cell's cost, converged or not.
    let csv = std::fs::read_to_string(out.join("gain-map/gain-map.csv")).unwrap();
    let unconverged_with_cost = csv
        .lines()
        .skip(1)
        .filter(|l| l.contains(",false,"))
        .filter(|l| {
            l.split(',')
                .nth(4)
                .is_some_and(|c| c.parse::<f64>().is_ok())
        })
        .count();
    assert!(unconverged_with_cost > 0, "{csv}");
    // Every figure: no "-0.0" label, no double space, one-line axis labels.
    let mut svgs = Vec::new();
    for entry in walk(&out) {
        if entry.extension().is_some_and(|e| e == "svg") {
            svgs.push(entry);
        }
    }
    assert!(svgs.len() >= 18, "{svgs:?}");
    for svg in &svgs {
        check_png(&svg.with_extension("png"));
        for (t, _) in texts(svg) {
            let negative_zero = t.starts_with("-0")
                && t.trim_start_matches('-')
                    .chars()
                    .all(|c| c == '0' || c == '.');
            assert!(!negative_zero, "{}: tick `{t}`", svg.display());
            assert!(!t.contains("  "), "{}: `{t}`", svg.display());
            assert!(!t.contains('\n'), "{}: `{t}`", svg.display());
        }
        // The value labels of each vertical axis (right-aligned numbers in one column) are at
        // least their font's size apart: a short panel prints fewer, not overlapping ones.
        for (x, mut ys) in value_label_columns(svg) {
            ys.sort_by(|a, b| a.0.total_cmp(&b.0));
            for w in ys.windows(2) {
                assert!(
                    w[1].0 - w[0].0 >= w[0].1,
                    "{}: value labels at x = {x} overlap: {ys:?}",
                    svg.display()
                );
            }
        }
    }
}

/// The right-aligned numeric labels of an SVG figure by column (x): each label's y and font size.
fn value_label_columns(path: &Path) -> Vec<(String, Vec<(f64, f64)>)> {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let mut columns: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for n in doc.descendants().filter(|n| n.has_tag_name("text")) {
        let number = n.text().is_some_and(|t| t.trim().parse::<f64>().is_ok());
        if !number || n.attribute("text-anchor") != Some("end") {
            continue;
        }
        let at = |a: &str| n.attribute(a).and_then(|v| v.parse().ok()).unwrap_or(0.0);
        let x = n.attribute("x").unwrap_or_default().to_string();
        let label = (at("y"), at("font-size"));
        match columns.iter_mut().find(|c| c.0 == x) {
            Some(c) => c.1.push(label),
            None => columns.push((x, vec![label])),
        }
    }
    columns
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

#[test]
fn perturbed_runs_are_reproducible_by_seed_and_with_no_spread_the_nominal_run() {
    // The table without its wall-clock column (step times are not reproducible).
    let csv = |opts: &PaperOptions| {
        run(opts).unwrap();
        let text = std::fs::read_to_string(opts.out.join("summary.csv")).unwrap();
        let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        let clock = header.iter().position(|h| *h == "mean_step_us").unwrap();
        text.lines()
            .map(|l| {
                let mut f: Vec<&str> = l.split(',').collect();
                f.remove(clock);
                f.join(",")
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    let a = csv(&options("seed-a"));
    let b = csv(&options("seed-b"));
    assert_eq!(a, b);
    let c = csv(&PaperOptions {
        seed: 2,
        ..options("seed-c")
    });
    assert_ne!(a, c);
    // Spread 0: every perturbed run is the nominal one, so each median and percentile is it.
    let zero = csv(&PaperOptions {
        spread: 0.0,
        ..options("spread-zero")
    });
    let mut lines = zero.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let mut rows = 0;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        for (i, h) in header.iter().enumerate() {
            for suffix in ["_median", "_p5", "_p95"] {
                if let Some(m) = h.strip_suffix(suffix) {
                    let nominal = header.iter().position(|x| *x == m).unwrap();
                    assert_eq!(f[i], f[nominal], "{} {}: {h}", f[0], f[1]);
                }
            }
        }
        rows += 1;
    }
    assert_eq!(rows, controllers());
}

/// The dynamic Pioneer (14) with a command held over each period.
struct Held {
    plant: labc::models::PioneerDynamic,
    u: [f64; 2],
}

impl System<f64, SVector<f64, 5>> for Held {
    fn system(&self, _t: f64, y: &SVector<f64, 5>, dy: &mut SVector<f64, 5>) {
        let x: [f64; 5] = std::array::from_fn(|i| y[i]);
        let d = self.plant.derivative(&x, &self.u);
        for i in 0..5 {
            dy[i] = d[i];
        }
    }
}

#[test]
fn the_harness_integrates_the_plant_as_an_adaptive_solver_does() {
    let plant = labc::models::DynamicPreset::P3dxLaser.model();
    for (name, text) in SCENARIOS.iter().take(2) {
        let mut s = Scenario::parse(text, Path::new(name)).unwrap();
        let results = s.run().unwrap();
        for r in results
            .iter()
            .filter(|r| ["C2", "C5", "C8"].contains(&r.name.as_str()))
        {
            let tr = &r.trace;
            let mut y = SVector::<f64, 5>::from_iterator(tr.states[0].iter().copied());
            let mut worst = 0.0f64;
            for n in 0..tr.time.len() - 1 {
                let u = [tr.applied[n][0], tr.applied[n][1]];
                // The plant is autonomous: each period on its own clock.
                // Sparse output (the state at each accepted step), steps of at most 10 ms, the
                // solver's default controller settings otherwise.
                let mut solver = Dop853::from_param(
                    Held { plant, u },
                    0.0,
                    0.1,
                    0.1,
                    y,
                    1e-12,
                    1e-12,
                    0.9,
                    0.0,
                    0.333,
                    6.0,
                    0.01,
                    0.0,
                    100_000,
                    1000,
                    OutputType::Sparse,
                );
                if let Err(e) = solver.integrate() {
                    panic!("{name} {} n = {n}: {e:?} from {y:?} with {u:?}", r.name);
                }
                y = *solver.y_out().last().unwrap();
                for i in 0..5 {
                    worst = worst.max((y[i] - tr.states[n + 1][i]).abs());
                }
            }
            eprintln!(
                "{name} {}: largest state difference, RK4 against DOP853: {worst:e}",
                r.name
            );
            assert!(
                worst < 1e-6,
                "{name} {}: RK4 against DOP853 {worst:e}",
                r.name
            );
        }
    }
}

#[test]
fn the_documented_gain_region_of_c2_converges_on_its_perfect_model() {
    // The region the docs state and `labc tune` searches: heading gain at or below the tracked
    // gain. Outside it the perfect model's (the Euler map's) loop diverges.
    let map = labc::paper::gain_map(6, None, &|| {});
    for (j, row) in map.perfect.iter().enumerate() {
        for (i, run) in row.iter().enumerate() {
            let cost = run.filter(|r| r.converged);
            let (kt, ks) = (map.gains[i], map.gains[j]);
            // Inside the region, deadbeat on both aside.
            if ks <= kt + 1e-12 && kt > 0.0 {
                assert!(
                    cost.is_some(),
                    "tracked {kt}, heading {ks} did not converge"
                );
            }
        }
    }
    // The known case: deadbeat tracking with heading gain 0.3 diverges on the Euler map.
    let converged =
        |kt, ks| labc::paper::gain_run(kt, ks, false, 30.0).is_some_and(|r| r.converged);
    assert!(!converged(0.0, 0.3));
    assert!(!converged(0.0, 0.95));
    assert!(converged(0.2, 0.1));
}

#[test]
fn the_reports_lost_runs_are_the_runs_labc_sweep_counts_as_failed() {
    let opts = options("lost");
    let report = run(&opts).unwrap();
    let dir = opts.out.join("scenario-files");
    std::fs::create_dir_all(&dir).unwrap();
    let mut lost_somewhere = 0;
    for ((name, text), sc) in SCENARIOS.iter().zip(&report.scenarios) {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        let sweep = labc::sweep::sweep(
            &path,
            &labc::sweep::SweepOptions {
                runs: opts.runs,
                spread: opts.spread,
                seed: opts.seed,
                duration: opts.duration,
            },
            &|| {},
        )
        .unwrap();
        assert_eq!(sweep.controllers.len(), sc.perturbed.len());
        for (s, p) in sweep.controllers.iter().zip(&sc.perturbed) {
            assert_eq!(s.name, p.name);
            assert_eq!(s.failed, p.lost(), "{name} {}", p.name);
            assert!(p.lost() >= p.failed, "{name} {}", p.name);
            lost_somewhere += p.lost();
        }
    }
    // Shortened to 12 s, the vessel (7 m off at the start) has not reached its path yet: the
    // count is not vacuous.
    assert!(lost_somewhere > 0);
}

/// The stable-gain table holds what the designs' structure implies: the trapezoidal rule's
/// held command rings (ρ > 1 at every gain), the exact map's chord heading has a mode on the
/// unit circle at every gain, and C2 with zero-order extrapolation is stable over the open
/// interval of gains (its error shrinks by k per sample on the design model, its heading loop
/// too).
#[test]
fn the_stable_gain_table_holds_what_the_structures_imply() {
    let regions = labc::paper::stable_gain_regions().unwrap();
    let get = |name: &str| {
        regions
            .iter()
            .find(|r| r.design.starts_with(name))
            .unwrap_or_else(|| panic!("{name}"))
    };
    let c3 = get("C3");
    assert!(c3.rho.iter().all(|&r| r > 1.5), "{:?}", c3.rho);
    assert_eq!(c3.intervals(), "none");
    let c5 = get("C5");
    assert!(
        c5.rho.iter().all(|&r| (r - 1.0).abs() < 1e-6),
        "{:?}",
        c5.rho
    );
    let c2 = get("C2, zero");
    assert_eq!(c2.intervals(), "[0.01, 0.99]");
    // Continuous-time designs are read as rates.
    assert!(get("C1").intervals().ends_with(" 1/s"));
}

/// The clipped-command jump per sample after settling, relative to the limit, above which a
/// command is swinging across its range (a bang-bang cycle at the limits): a quarter of the
/// full swing from −limit to +limit.
const BANG_BANG_CHATTER: f64 = 0.5;

/// No controller the report ranks chatters at its limits in any of the report's perturbed runs
/// (its default 32 draws, full length): the chatter index after settling stays below
/// [`BANG_BANG_CHATTER`] in every run that did not fail. A design tuned on too few perturbed
/// copies of its training run can settle next to a region where a slightly different plant
/// swings the command between its limits on every sample (index about 1.8) while the tracking
/// error stays small, which the medians of the report would hide.
#[test]
fn no_ranked_controller_chatters_at_its_limits_in_a_perturbed_run() {
    let opts = PaperOptions::new(PathBuf::new());
    let draws = labc::sweep::SweepOptions {
        runs: opts.runs,
        spread: opts.spread,
        seed: opts.seed,
        duration: None,
    };
    let mut checked = 0;
    let mut chattering = Vec::new();
    for (name, text) in SCENARIOS {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("scenarios/{name}.toml"));
        let (names, runs) =
            labc::sweep::run_draws(text, &path, &draws, &|r| r.metrics.chatter, &|| {}).unwrap();
        assert_eq!(runs.len(), opts.runs);
        for (i, controller) in names.iter().enumerate() {
            let worst = runs.iter().filter_map(|d| d[i]).fold(0.0, f64::max);
            let over = runs
                .iter()
                .filter(|d| d[i].is_some_and(|c| c >= BANG_BANG_CHATTER))
                .count();
            if over > 0 {
                chattering.push(format!(
                    "{name} {controller}: {over} of {} runs, worst chatter {worst:.3}",
                    opts.runs
                ));
            }
            checked += 1;
        }
    }
    assert!(checked >= 20, "{checked} controllers");
    assert!(chattering.is_empty(), "{}", chattering.join("\n"));
}

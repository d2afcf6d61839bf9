//! `labc paper` on shortened scenarios writes every promised file (PNG figures decode, SVG
//! figures parse, CSVs have their documented columns), its cost (45) is what the written time
//! series give, and the harness's RK4 integration of the true plant agrees with an adaptive
//! eighth-order solver (ode_solvers' DOP853 at tolerances 1e-10 relative, 1e-12 absolute) on the paper's scenarios.

use labc::paper::{run, PaperOptions, SCENARIOS};
use labc::scenario::Scenario;
use ode_solvers::{Dop853, OutputType, SVector, System};
use std::path::{Path, PathBuf};

fn report(dir: &str) -> (PathBuf, labc::paper::PaperReport) {
    let out = std::env::temp_dir().join(format!("labc-paper-{}-{dir}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let opts = PaperOptions {
        out: out.clone(),
        duration: Some(12.0),
        map_size: 3,
        progress: false,
    };
    let r = run(&opts).unwrap();
    (out, r)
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
    assert_eq!(
        rows.next().unwrap(),
        "scenario,controller,cost,cost_after_settle,iae_x,iae_y,max_error,effort,saturated_fraction,mean_step_us,max_step_us"
    );
    let mut checked = 0;
    for row in rows {
        let f: Vec<&str> = row.split(',').collect();
        let (scenario, controller, cost) = (f[0], f[1], f[2].parse::<f64>().unwrap());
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
    assert_eq!(checked, 9 + 9 + 2);
    assert_eq!(report.scenarios.len(), 3);
    // The claims are stated in the summary from the numbers.
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    for c in &report.claims {
        assert!(md.contains(&c.claim), "{}", c.claim);
    }
    assert!(md.contains("C5's cost relative to C6"));
    assert!(md.contains("![eight](eight/trajectories.png)"));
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
        for (i, cost) in row.iter().enumerate() {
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
    assert!(labc::paper::gain_run(0.0, 0.3, false, 30.0).is_none());
    assert!(labc::paper::gain_run(0.0, 0.95, false, 30.0).is_none());
    assert!(labc::paper::gain_run(0.2, 0.1, false, 30.0).is_some());
}

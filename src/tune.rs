//! `labc tune`: the same derivative-free search for every controller.
//!
//! One controller of a scenario file is run on a **training** trajectory that is not an
//! evaluation scenario: a circle that starts where the plant starts (the robot: centre (0, 1),
//! radius 1 m, 0.15 rad/s; the vessel: centre (0, 30), radius 30 m, 1/30 rad/s), with the file's
//! plant, limits, disturbances, period and duration. Its gains are searched by Nelder–Mead
//! ([`nelder_mead`]) within the documented ranges of its kind ([`parameters`]) for the smallest
//! cost (45); a run that fails or diverges costs `+∞`. The search is deterministic: it starts
//! from the file's gains (clamped into the ranges), with a simplex of a fifth of each range.
//! The tuned gains are written back into the scenario file (its other text, comments included,
//! unchanged) with a comment giving their provenance.
//!
//! Ranges, per kind:
//!
//! - discrete-time LABC (`labc-c2`, `labc-c3`, `labc-c5`, `labc-dynamic`, `labc-vessel`): the
//!   tracked gain `k_t ∈ [0, 0.95]` and the sacrificed gains `k_s = ρ k_t`, `ρ ∈ [0, 1]`: the
//!   search stays where the sacrificed gains are at or below the tracked one, the region where
//!   every run of C2's gain-stability map on its perfect model converged, deadbeat on both
//!   aside (see the report's gain map); for `labc-c5`
//!   also its integral gain `K_I ∈ [0, 2]` (the window, limit and back-calculation as in the
//!   file);
//! - continuous-time LABC (`labc-c1`, `labc-c4`): `k_t ∈ [0.2, 10]`, `k_s ∈ [0.2, 30]` (1/s);
//! - `kanayama`: `kx ∈ [0.1, 10]`, `ky ∈ [0.1, 50]`, `ktheta ∈ [0.1, 20]`;
//! - `point-ahead`: `k ∈ [0.1, 5]`, `l ∈ [0.05, 1]`, `a ∈ [0.05, 0.5]`;
//! - `vfo`: `kp ∈ [0.1, 5]`, `kpsi ∈ [0.1, 10]`;
//! - `los-pid`: `lookahead ∈ [1, 30]`, `ks ∈ [0, 1]`, `kppsi ∈ [0.2, 5]`, `kdpsi ∈ [0.2, 8]`
//!   (the surge loop and the heading integral as in the file).

use crate::scenario::Scenario;
use std::path::Path;
use toml_edit::{value, DocumentMut, InlineTable, Item, Table};

/// One searched parameter: its name and range.
#[derive(Clone, Debug, PartialEq)]
pub struct Parameter {
    /// The key (or `tracked`, `ratio` for the LABC kinds).
    pub name: &'static str,
    /// Smallest value.
    pub lower: f64,
    /// Largest value.
    pub upper: f64,
}

const fn p(name: &'static str, lower: f64, upper: f64) -> Parameter {
    Parameter { name, lower, upper }
}

/// The searched parameters of a controller kind, or `None` for a kind the tuner does not know.
pub fn parameters(kind: &str) -> Option<Vec<Parameter>> {
    Some(match kind {
        "labc-c2"
        | "labc-c3"
        | "labc-dynamic"
        | "labc-dynamic-predictive"
        | "labc-vessel"
        | "labc" => {
            vec![p("tracked", 0.0, 0.95), p("ratio", 0.0, 1.0)]
        }
        "labc-c5" => vec![
            p("tracked", 0.0, 0.95),
            p("ratio", 0.0, 1.0),
            p("ki", 0.0, 2.0),
        ],
        "labc-c1" | "labc-c4" => vec![p("tracked", 0.2, 10.0), p("sacrificed", 0.2, 30.0)],
        "kanayama" => vec![
            p("kx", 0.1, 10.0),
            p("ky", 0.1, 50.0),
            p("ktheta", 0.1, 20.0),
        ],
        "point-ahead" => vec![p("k", 0.1, 5.0), p("l", 0.05, 1.0), p("a", 0.05, 0.5)],
        "vfo" => vec![p("kp", 0.1, 5.0), p("kpsi", 0.1, 10.0)],
        "los-pid" => vec![
            p("lookahead", 1.0, 30.0),
            p("ks", 0.0, 1.0),
            p("kppsi", 0.2, 5.0),
            p("kdpsi", 0.2, 8.0),
        ],
        _ => return None,
    })
}

/// Nelder–Mead minimisation of `f` over the box `[0, 1]^d` (points outside are clamped onto
/// it), from `x0`, with an initial simplex of step `0.2` along each axis, for at most `budget`
/// evaluations of `f` (counting the simplex's first `d + 1`). Returns the best point and its value. Reflection 1, expansion 2, contraction ½,
/// shrink ½ (the standard coefficients).
pub fn nelder_mead(f: &mut dyn FnMut(&[f64]) -> f64, x0: &[f64], budget: usize) -> (Vec<f64>, f64) {
    let d = x0.len();
    let clamp = |x: Vec<f64>| -> Vec<f64> { x.into_iter().map(|v| v.clamp(0.0, 1.0)).collect() };
    let mut evals = 0;
    // Never more than `budget` calls: past it every point costs +∞ and the search stops.
    let mut eval = |x: &[f64], evals: &mut usize| -> f64 {
        if *evals >= budget {
            return f64::INFINITY;
        }
        *evals += 1;
        let v = f(x);
        if v.is_nan() {
            f64::INFINITY
        } else {
            v
        }
    };
    let mut simplex: Vec<(Vec<f64>, f64)> = Vec::with_capacity(d + 1);
    let start = clamp(x0.to_vec());
    let v = eval(&start, &mut evals);
    simplex.push((start.clone(), v));
    for i in 0..d {
        let mut x = start.clone();
        x[i] = if x[i] + 0.2 <= 1.0 {
            x[i] + 0.2
        } else {
            x[i] - 0.2
        };
        let v = eval(&x, &mut evals);
        simplex.push((x, v));
    }
    while evals < budget {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let worst = simplex[d].clone();
        let centroid: Vec<f64> = (0..d)
            .map(|k| simplex[..d].iter().map(|s| s.0[k]).sum::<f64>() / d as f64)
            .collect();
        let along = |t: f64| -> Vec<f64> {
            clamp(
                centroid
                    .iter()
                    .zip(&worst.0)
                    .map(|(c, w)| c + t * (c - w))
                    .collect(),
            )
        };
        let reflected = along(1.0);
        let fr = eval(&reflected, &mut evals);
        if fr < simplex[0].1 {
            let expanded = along(2.0);
            let fe = eval(&expanded, &mut evals);
            simplex[d] = if fe < fr {
                (expanded, fe)
            } else {
                (reflected, fr)
            };
        } else if fr < simplex[d - 1].1 {
            simplex[d] = (reflected, fr);
        } else {
            let contracted = if fr < worst.1 {
                along(0.5)
            } else {
                along(-0.5)
            };
            let fc = eval(&contracted, &mut evals);
            if fc < worst.1.min(fr) {
                simplex[d] = (contracted, fc);
            } else {
                // Shrink toward the best.
                let best = simplex[0].0.clone();
                for s in simplex.iter_mut().skip(1) {
                    let x: Vec<f64> = best
                        .iter()
                        .zip(&s.0)
                        .map(|(b, v)| b + 0.5 * (v - b))
                        .collect();
                    let v = eval(&x, &mut evals);
                    *s = (x, v);
                }
            }
        }
        // Collapsed: nothing left to gain.
        let spread = simplex
            .iter()
            .flat_map(|s| s.0.iter().zip(&simplex[0].0).map(|(a, b)| (a - b).abs()))
            .fold(0.0f64, f64::max);
        if spread < 1e-9 {
            break;
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    let (x, v) = simplex.swap_remove(0);
    (x, v)
}

/// What a tuning run found.
#[derive(Clone, Debug)]
pub struct Tuned {
    /// The controller's name.
    pub controller: String,
    /// Its kind.
    pub kind: String,
    /// The keys and values written into the file.
    pub values: Vec<(String, f64)>,
    /// The training cost (45) with the file's gains, and with the tuned ones.
    pub cost: (f64, f64),
    /// Evaluations made.
    pub evaluations: usize,
}

/// The training circle of a scenario (by its plant), as a `[reference]` table.
fn training_reference(doc: &DocumentMut) -> Table {
    let vessel = doc
        .get("plant")
        .and_then(|p| p.get("model"))
        .and_then(|m| m.as_str())
        == Some("vessel");
    let mut t = Table::new();
    t.insert("kind", value("circle"));
    let (center, radius, omega) = if vessel {
        ([0.0, 30.0], 30.0, 1.0 / 30.0)
    } else {
        ([0.0, 2.0], 1.0, 0.15)
    };
    let mut c = toml_edit::Array::new();
    c.push(center[0]);
    c.push(center[1]);
    t.insert("center", value(c));
    t.insert("radius", value(radius));
    t.insert("omega", value(omega));
    t.insert("phase", value(-std::f64::consts::FRAC_PI_2));
    t
}

/// The `[[controller]]` table named `name`.
fn controller_table<'a>(doc: &'a mut DocumentMut, name: &str) -> Option<&'a mut Table> {
    doc.get_mut("controller")?
        .as_array_of_tables_mut()?
        .iter_mut()
        .find(|t| t.get("name").and_then(|n| n.as_str()) == Some(name))
}

fn number(item: Option<&Item>) -> Option<f64> {
    let v = item?.as_value()?;
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// Sets the searched values `x` (in `[0, 1]`, mapped onto the ranges) on the controller table.
fn apply(
    table: &mut Table,
    kind: &str,
    params: &[Parameter],
    x: &[f64],
    groups: &(Vec<String>, Vec<String>),
) -> Vec<(String, f64)> {
    let real: Vec<f64> = params
        .iter()
        .zip(x)
        .map(|(p, &u)| p.lower + u.clamp(0.0, 1.0) * (p.upper - p.lower))
        .collect();
    let mut out = Vec::new();
    if is_labc(kind) {
        let (kt, ks) = if params[1].name == "ratio" {
            (real[0], real[0] * real[1])
        } else {
            (real[0], real[1])
        };
        let mut gains = InlineTable::new();
        for n in &groups.0 {
            gains.insert(n, round(kt).into());
            out.push((n.clone(), round(kt)));
        }
        for n in &groups.1 {
            gains.insert(n, round(ks).into());
            out.push((n.clone(), round(ks)));
        }
        table.remove("gain");
        table.insert("gains", value(gains));
        if let Some(i) = params.iter().position(|p| p.name == "ki") {
            let ki = round(real[i]);
            let mut integral = table
                .get("integral")
                .and_then(|t| t.as_inline_table())
                .cloned()
                .unwrap_or_default();
            integral.insert("ki", ki.into());
            table.insert("integral", value(integral));
            out.push(("integral.ki".into(), ki));
        }
    } else {
        for (p, v) in params.iter().zip(&real) {
            table.insert(p.name, value(round(*v)));
            out.push((p.name.to_string(), round(*v)));
        }
    }
    out
}

/// Four significant digits: the file stays readable, and the search's resolution is coarser.
fn round(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let scale = 10f64.powi(3 - v.abs().log10().floor() as i32);
    (v * scale).round() / scale
}

/// The file's current values of the searched parameters, in `[0, 1]`.
fn current(
    table: &Table,
    kind: &str,
    params: &[Parameter],
    groups: &(Vec<String>, Vec<String>),
) -> Vec<f64> {
    let unit = |p: &Parameter, v: Option<f64>| {
        v.map_or(0.5, |v| {
            ((v - p.lower) / (p.upper - p.lower)).clamp(0.0, 1.0)
        })
    };
    if is_labc(kind) {
        let gain = number(table.get("gain"));
        let named = |n: &String| {
            table
                .get("gains")
                .and_then(|g| g.as_inline_table())
                .and_then(|g| g.get(n))
                .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
                .or(gain)
        };
        let kt = groups.0.first().and_then(named);
        let ks = groups.1.first().and_then(named);
        let mut x = if params[1].name == "ratio" {
            let ratio = match (kt, ks) {
                (Some(t), Some(s)) if t > 0.0 => Some(s / t),
                _ => None,
            };
            vec![unit(&params[0], kt), unit(&params[1], ratio)]
        } else {
            vec![unit(&params[0], kt), unit(&params[1], ks)]
        };
        if let Some(p) = params.iter().find(|p| p.name == "ki") {
            let ki = table
                .get("integral")
                .and_then(|t| t.as_inline_table())
                .and_then(|t| t.get("ki"))
                .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)));
            x.push(unit(p, ki));
        }
        x
    } else {
        params
            .iter()
            .map(|p| unit(p, number(table.get(p.name))))
            .collect()
    }
}

/// Tunes controller `name` of the scenario file `path` with at most `budget` runs, and writes
/// the tuned gains into `write` (the scenario file itself when `None`); `tick` after each run.
///
/// # Errors
/// A file that does not read or parse, an unknown controller or a kind the tuner does not know,
/// or an I/O error writing the result (the file is then unchanged).
pub fn tune(
    path: &Path,
    name: &str,
    budget: usize,
    write: Option<&Path>,
    tick: &dyn Fn(),
) -> Result<Tuned, String> {
    tune_with(path, name, budget, write, false, tick)
}

/// [`tune`], with `stable`: a LABC controller's gains count only where its design is stable on
/// its own model (`labc check`'s spectral radius below 1, linearised about a line at the
/// training circle's speed); others cost +∞, so the search stays in the stable region.
///
/// # Errors
/// As [`tune`].
pub fn tune_with(
    path: &Path,
    name: &str,
    budget: usize,
    write: Option<&Path>,
    stable: bool,
    tick: &dyn Fn(),
) -> Result<Tuned, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    // The file must be a valid scenario as it stands.
    let scenario = Scenario::parse(&text, path).map_err(|e| e.to_string())?;
    let mut doc: DocumentMut = text
        .parse()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut training = doc.clone();
    training.insert("reference", Item::Table(training_reference(&doc)));
    let table = controller_table(&mut doc, name)
        .ok_or_else(|| format!("{}: no `[[controller]]` named `{name}`", path.display()))?;
    let kind = table
        .get("kind")
        .and_then(|k| k.as_str())
        .unwrap_or_default()
        .to_string();
    let params = parameters(&kind)
        .ok_or_else(|| format!("controller `{name}`: the tuner does not know kind `{kind}`"))?;
    // A LABC controller's gains are keyed by its tracked and decided sacrificed states.
    let groups = if is_labc(&kind) {
        scenario
            .controller_names(name)
            .ok_or_else(|| format!("{}: no controller `{name}`", path.display()))?
    } else {
        (Vec::new(), Vec::new())
    };
    let start = current(table, &kind, &params, &groups);
    let cost_of = |x: &[f64]| -> f64 {
        let mut d = training.clone();
        let t = controller_table(&mut d, name).expect("found above");
        apply(t, &kind, &params, x, &groups);
        let Ok(mut s) = Scenario::parse(&d.to_string(), path) else {
            return f64::INFINITY;
        };
        s.retain(name);
        if stable && is_labc(&kind) {
            let ok = s
                .stability()
                .first()
                .is_some_and(|(_, r)| r.as_ref().is_ok_and(|r| r.stable()));
            if !ok {
                return f64::INFINITY;
            }
        }
        match s.run() {
            Ok(r) => r.first().map_or(f64::INFINITY, |r| r.metrics.cost),
            Err(_) => f64::INFINITY,
        }
    };
    let before = cost_of(&start);
    let mut evaluations = 0;
    let (best, after) = nelder_mead(
        &mut |x| {
            evaluations += 1;
            tick();
            cost_of(x)
        },
        &start,
        budget.max(params.len() + 2),
    );
    let (best, after) = if after <= before {
        (best, after)
    } else {
        (start, before)
    };
    let table = controller_table(&mut doc, name).expect("found above");
    let values = apply(table, &kind, &params, &best, &groups);
    let note = format!(
        "# Gains tuned by `labc tune --controller {name} --budget {budget}{}`: training circle, cost (45) {before:.4} -> {after:.4}.\n",
        if stable { " --stable" } else { "" }
    );
    if let Some(mut key) = table.key_mut("name") {
        let decor = key.leaf_decor_mut();
        let prefix = decor
            .prefix()
            .and_then(|p| p.as_str())
            .unwrap_or("")
            .lines()
            .filter(|l| !l.trim_start().starts_with("# Gains tuned by"))
            .map(|l| format!("{l}\n"))
            .collect::<String>();
        decor.set_prefix(format!("{prefix}{note}"));
    }
    let target = write.unwrap_or(path);
    labc_core::csv_io::write_atomic(target, doc.to_string().as_bytes()).map_err(|e| e.0)?;
    Ok(Tuned {
        controller: name.to_string(),
        kind,
        values,
        cost: (before, after),
        evaluations,
    })
}

/// Whether a controller kind is a generated LABC controller (built in, or `labc` from a file).
fn is_labc(kind: &str) -> bool {
    kind == "labc" || kind.starts_with("labc-")
}

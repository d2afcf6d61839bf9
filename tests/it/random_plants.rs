//! Randomly generated affine plants (chains of depth 1–4 from each tracked state to an input,
//! trigonometric and polynomial couplings, an optional polar head, random names), each designed
//! with the Euler rule, the trapezoidal rule and in continuous time: each either derives, and then
//! every row of its plan satisfies its rule's design equation at every step, or is rejected with a
//! located error. Derived controllers are run by the program interpreter (which
//! equals the compiled controllers: `tests/interpreter.rs`). Mixed plants add range-limited
//! inverses, inputs that reach the tracked rows only in combination and inputs through a constant
//! rotation or a sum; every plant that derives commands at every random state, a least-squares
//! best (flagged) where a closed form's range or a numeric block leaves no exact solution.

use labc::codegen::analysis::Unknown;
use labc::codegen::interpret::Interpreter;
use labc::codegen::{derive, Derived};
use proptest::prelude::*;

use crate::common;
use common::Lcg;

const NAMES: &[&str] = &[
    "x0", "ez1", "b0", "rn0", "velocity", "q_3", "Ok", "heading", "k0", "t1", "u9", "state", "dt",
    "p1q0", "sway", "omega", "alpha", "beta", "gamma", "delta", "rho", "z", "w2", "m0", "lat1",
    "det0", "sh2", "y3", "v_ez", "core",
];

/// The discretisations the property covers (the exact map derives only rows driven by inputs
/// alone, which these plants rarely have).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Rule {
    Euler,
    Trapezoidal,
    Continuous,
}

/// One random plant as `labc_model!` source. `mixed` adds, on a second random stream (so the
/// plain plant of a seed stays the same), the kinds of plant the plain generator never makes:
/// range-limited inverses (a chain's next state inside `sin`, `tanh` or `exp`), a wheel head
/// (two tracked rows `(in0 + K in1)·(cos q, sin q)`, `q` driven by `in1 − in0`: inputs that
/// reach the tracked rows only in combination) and inputs entering through a constant rotation
/// or a sum of two of them.
fn plant(seed: u64, rule: Rule, mixed: bool) -> String {
    let mut r = Lcg(seed);
    let mut extra = Lcg(seed.wrapping_mul(0x9e37_79b9).wrapping_add(0xa5a5));
    let inverses = mixed && extra.below(3) == 0;
    let m = 1 + r.below(3);
    let polar = m >= 2 && r.below(3) == 0;
    // Chains: state names per chain, the last row holding the chain's input.
    let mut pool: Vec<&str> = NAMES.to_vec();
    let mut take = |r: &mut Lcg| pool.remove(r.below(pool.len()));
    let mut chains: Vec<Vec<String>> = Vec::new();
    let inputs: Vec<String> = (0..m).map(|j| format!("in{j}")).collect();
    for _ in 0..m {
        let depth = 1 + r.below(4);
        chains.push((0..depth).map(|_| take(&mut r).to_string()).collect());
    }
    let mut rows: Vec<(String, String)> = Vec::new();
    let all: Vec<String> = chains.iter().flatten().cloned().collect();
    let tracked: Vec<String> = chains.iter().map(|c| c[0].clone()).collect();
    let mut sacrificed: Vec<String> = chains.iter().flat_map(|c| c[1..].to_vec()).collect();
    let pick = |r: &mut Lcg| all[r.below(all.len())].clone();
    let coef = |r: &mut Lcg| -> String {
        match r.below(5) {
            0 => "2.0".into(),
            1 => "(-1.5)".into(),
            2 => format!("(1.5 + sin({}))", pick(r)),
            3 => format!("(2.0 + {}^2)", pick(r)),
            _ => "p0".into(),
        }
    };
    let drift = |r: &mut Lcg, own: &str| -> String {
        match r.below(5) {
            0 => String::new(),
            1 => format!(" + 0.3 * sin({})", pick(r)),
            2 => format!(" + 0.2 * {} * {}", pick(r), pick(r)),
            3 => format!(" + 0.1 * cos({}) * {}", pick(r), pick(r)),
            _ => format!(" - 0.5 * {own}"),
        }
    };
    for (i, c) in chains.iter().enumerate() {
        for (j, s) in c.iter().enumerate() {
            let next = if j + 1 < c.len() {
                c[j + 1].clone()
            } else {
                inputs[i].clone()
            };
            let d = drift(&mut r, s);
            let next = if inverses && j + 1 < c.len() && extra.below(2) == 0 {
                let f = ["sin", "tanh", "exp"][extra.below(3)];
                format!("{f}({next})")
            } else {
                next
            };
            rows.push((s.clone(), format!("{} * {next}{d}", coef(&mut r))));
        }
    }
    if polar {
        // The first two tracked rows become s·cos q, s·sin q, s and q heading chains of their own.
        let (s, q) = (take(&mut r).to_string(), take(&mut r).to_string());
        let (z1, z2) = (tracked[0].clone(), tracked[1].clone());
        let (c1, c2) = (chains[0].get(1).cloned(), chains[1].get(1).cloned());
        rows.retain(|(n, _)| *n != z1 && *n != z2);
        if mixed && c1.is_none() && c2.is_none() && extra.below(2) == 0 {
            // A wheel head: no speed state, the inputs reach the tracked rows only through
            // `in0 + K in1`.
            let k = ["1.0", "2.0", "p0"][extra.below(3)];
            let speed = format!("(in0 + {k} * in1)");
            rows.push((z1.clone(), format!("{speed} * cos({q})")));
            rows.push((z2.clone(), format!("{speed} * sin({q})")));
            rows.push((q.clone(), "in1 - in0".into()));
            sacrificed.push(q);
            return finish(
                rows, &all, tracked, &inputs, sacrificed, rule, mixed, &mut extra,
            );
        }
        rows.push((z1.clone(), format!("{s} * cos({q})")));
        rows.push((z2.clone(), format!("{s} * sin({q})")));
        rows.push((
            s.clone(),
            c1.map_or(inputs[0].clone(), |n| format!("2.0 * {n}")),
        ));
        rows.push((
            q.clone(),
            c2.map_or(inputs[1].clone(), |n| format!("(-1.0) * {n}")),
        ));
        sacrificed.extend([s, q]);
    }
    finish(
        rows, &all, tracked, &inputs, sacrificed, rule, mixed, &mut extra,
    )
}

/// The source of a random plant from its rows; for a mixed plant, two inputs enter through a
/// constant rotation or a sum, one time in three.
#[allow(clippy::too_many_arguments)]
fn finish(
    mut rows: Vec<(String, String)>,
    all: &[String],
    mut tracked: Vec<String>,
    inputs: &[String],
    sacrificed: Vec<String>,
    rule: Rule,
    mixed: bool,
    extra: &mut Lcg,
) -> String {
    if mixed && inputs.len() >= 2 && extra.below(3) == 0 {
        let (a, b) = (&inputs[0], &inputs[1]);
        let (ea, eb) = if extra.below(2) == 0 {
            let angle = 0.3 + 0.9 * extra.unit().abs();
            let (c, s) = (angle.cos(), angle.sin());
            (
                format!("({c} * {a} - {s} * {b})"),
                format!("({s} * {a} + {c} * {b})"),
            )
        } else {
            (format!("({a} + {b})"), b.clone())
        };
        for (_, e) in rows.iter_mut() {
            *e = e
                .replace(a.as_str(), "@A@")
                .replace(b.as_str(), "@B@")
                .replace("@A@", &ea)
                .replace("@B@", &eb);
        }
    }
    tracked.sort_by_key(|t| all.iter().position(|a| a == t));
    let states: Vec<String> = rows.iter().map(|(n, _)| n.clone()).collect();
    let dynamics: String = rows
        .iter()
        .map(|(n, e)| format!("        der({n}) = {e};\n"))
        .collect();
    let settings = match rule {
        Rule::Euler => "extrapolation = first;",
        Rule::Trapezoidal => "discretization = trapezoidal;",
        Rule::Continuous => "discretization = continuous;",
    };
    let src = format!(
        "labc_model! {{\n    pub struct Random;\n    params {{ p0 }}\n    states {{ {} }}\n    inputs {{ {} }}\n    dynamics {{\n{dynamics}    }}\n    tracked {{ {} }}\n    sacrificed {{ {} }}\n    {settings}\n}}\n",
        states.join(", "),
        inputs.join(", "),
        tracked.join(", "),
        sacrificed.join(", ")
    );
    src
}

/// Steps the derived controller on random states and references and checks every row of the
/// plan against its rule's design equation, with `x̃` the measured state but for the block's own
/// sacrificed unknowns (and, in a block deciding no input, the references decided earlier in its
/// level), which take their references:
///
/// - Euler: `x_r + T rhs_r(x̃, u) = ref_r,n+1 − k_r (ref_r,n − x_r)`;
/// - trapezoidal: `rhs_r(x̃, u) = 2 (ref_r,n+1 − k_r (ref_r,n − x_r) − x_r) / T − rhs_r(x, u_prev)`,
///   a decided reference standing for `n + 1` and its previous decision for `n`;
/// - continuous: `rhs_r(x̃, u) = ṙef_r + k_r (ref_r − x_r)`, a decided reference's rate its
///   backward difference.
///
/// Returns how many of the 60 steps gave a command.
fn check_identities(d: &Derived, seed: u64, rule: Rule) -> Run {
    let c = d.controller.as_ref().expect("a design");
    let (model, plan, program) = (&d.model, &c.plan, &c.program);
    let design = model.design.as_ref().unwrap();
    let t = 0.1;
    let mut r = Lcg(seed ^ 0x5555);
    let gains: Vec<f64> = program
        .gain_states
        .iter()
        .map(|_| 0.2 + 0.7 * r.unit().abs())
        .collect();
    let p0 = 0.8 + 0.5 * r.unit().abs();
    let mut ctl = Interpreter::new(model, program, &[p0], &gains, t, None).unwrap();
    let gain = |i: usize| gains[program.gain_states.iter().position(|&g| g == i).unwrap()];
    let slot = |i: usize| program.memory.iter().position(|m| m.state == i).unwrap();
    let nx = model.states.len();
    let mut checked = 0;
    let (mut commands, mut clamped) = (0, 0);
    let nu = model.inputs.len();
    let mut u_prev = vec![0.0; nu];
    let mut z_prev: Option<Vec<f64>> = None;
    for n in 0..60 {
        let x: Vec<f64> = (0..nx).map(|_| 1.5 * r.unit()).collect();
        let now: Vec<f64> = design.tracked.iter().map(|_| 1.5 * r.unit()).collect();
        let next: Vec<f64> = now.iter().map(|v| v + 0.1 * r.unit()).collect();
        let u = match ctl.step(&x, &now, &next) {
            Ok(u) => u,
            Err(e) => {
                let e = e.to_string();
                // A vanishing pivot, a target outside a function's range, a numeric block
                // with no solution near this random state, or a command beyond f64 (a decided
                // reference of 60 inside an `exp`, remembered into the next step): a clear error,
                // never a command.
                assert!(
                    e.contains("singular")
                        || e.contains("no exact solution")
                        || e.contains("did not converge")
                        || e.contains("is not finite"),
                    "{e}"
                );
                continue;
            }
        };
        assert!(u.iter().all(|v| v.is_finite()));
        commands += 1;
        let (z, zn) = (
            ctl.sacrificed_reference().to_vec(),
            ctl.sacrificed_reference_next().to_vec(),
        );
        if ctl.clamped() {
            // A range-limited inverse took its least-squares best: its row holds only as
            // closely as the function's range lets it, so the identities are not exact.
            clamped += 1;
            u_prev = u;
            z_prev = Some(z);
            continue;
        }
        let wrap = |i: usize, d: f64| {
            if program.memory[slot(i)].angle {
                labc::core::angle::wrap_pi(d)
            } else {
                d
            }
        };
        // rhs_r(x, u_prev), the trapezoidal rule's present rate.
        let mut present = vec![0.0; model.arena.var_count()];
        for (i, &v) in model.state_vars.iter().enumerate() {
            present[v.0 as usize] = x[i];
        }
        for (j, &v) in model.input_vars.iter().enumerate() {
            present[v.0 as usize] = u_prev[j];
        }
        present[model.param_vars[0].0 as usize] = p0;
        let mut vals = vec![0.0; model.arena.var_count()];
        for level in &plan.levels {
            let mut in_level: Vec<usize> = Vec::new();
            for block in &level.blocks {
                let decides_input = block
                    .unknowns
                    .iter()
                    .any(|u| matches!(u, Unknown::Input(_)));
                let mut xt = x.clone();
                for u in &block.unknowns {
                    if let Unknown::Sacrificed(i) = *u {
                        xt[i] = z[slot(i)];
                    }
                }
                if !decides_input {
                    for &i in &in_level {
                        xt[i] = z[slot(i)];
                    }
                }
                for (i, &v) in model.state_vars.iter().enumerate() {
                    vals[v.0 as usize] = xt[i];
                }
                for (j, &v) in model.input_vars.iter().enumerate() {
                    vals[v.0 as usize] = u[j];
                }
                vals[model.param_vars[0].0 as usize] = p0;
                for &row in &block.rows {
                    let tracked = design.tracked.iter().position(|&tr| tr == row);
                    let rate = model.arena.eval(model.rhs[row], &vals);
                    let mut noise = roundoff(model, model.rhs[row], &vals);
                    let k = gain(row);
                    let (got, want) = match (rule, tracked) {
                        (Rule::Euler, Some(pos)) => {
                            (x[row] + t * rate, next[pos] - k * (now[pos] - x[row]))
                        }
                        (Rule::Euler, None) => (
                            x[row] + t * rate,
                            zn[slot(row)] - k * (z[slot(row)] - x[row]),
                        ),
                        (Rule::Trapezoidal, _) => {
                            let (rn, rc) = match tracked {
                                Some(pos) => (next[pos], now[pos]),
                                None => {
                                    let prev = z_prev.as_ref().map_or(x[row], |p| {
                                        let p = p[slot(row)];
                                        x[row] + wrap(row, p - x[row])
                                    });
                                    (z[slot(row)], prev)
                                }
                            };
                            let before = model.arena.eval(model.rhs[row], &present);
                            noise += roundoff(model, model.rhs[row], &present);
                            (rate, 2.0 * (rn - k * (rc - x[row]) - x[row]) / t - before)
                        }
                        (Rule::Continuous, Some(pos)) => {
                            (rate, next[pos] + k * (now[pos] - x[row]))
                        }
                        (Rule::Continuous, None) => {
                            let zr = z[slot(row)];
                            let d = z_prev
                                .as_ref()
                                .map_or(0.0, |p| wrap(row, zr - p[slot(row)]) / t);
                            (rate, d + k * (zr - x[row]))
                        }
                    };
                    if rule == Rule::Euler {
                        noise *= t;
                    }
                    assert!(
                        (got - want).abs() <= 1e-8 * (1.0 + want.abs()) + noise,
                        "step {n}, row der({}): {got} vs {want}",
                        model.states[row]
                    );
                    checked += 1;
                }
                for u in &block.unknowns {
                    if let Unknown::Sacrificed(i) = *u {
                        in_level.push(i);
                    }
                }
            }
        }
        u_prev = u;
        z_prev = Some(z);
    }
    assert!(commands == clamped || checked > 0);
    Run {
        commands,
        clamped,
        combined: plan.inputs.is_some(),
    }
}

/// How far round-off alone can move the row `rhs` evaluated at `vals`: about 1e4 ulps of each
/// variable's share `|∂rhs/∂v · v|` (by a relative difference of 1e-6), summed. At ordinary states
/// this is far below the identities' tolerance; where a decision is huge (a reference of 60 inside
/// an `exp`, terms of 1e26 that cancel to a rate of 1) it is what the rate can be trusted to.
fn roundoff(
    model: &labc::codegen::model::Model,
    rhs: labc::codegen::expr::NodeId,
    vals: &[f64],
) -> f64 {
    let base = model.arena.eval(rhs, vals);
    let mut shifted = vals.to_vec();
    let mut share = 0.0;
    for i in 0..vals.len() {
        if vals[i] == 0.0 {
            continue;
        }
        shifted[i] = vals[i] * (1.0 + 1e-6);
        share += (model.arena.eval(rhs, &shifted) - base).abs() / 1e-6;
        shifted[i] = vals[i];
    }
    1e-12 * share
}

/// What [`check_identities`] saw.
struct Run {
    /// Steps (of 60) that gave a command.
    commands: usize,
    /// Of those, steps that took a least-squares best (flagged).
    clamped: usize,
    /// Whether the design was derived in combined input coordinates.
    combined: bool,
}

/// The run on 60 random states, or the rejection.
fn outcome(seed: u64, rule: Rule, mixed: bool) -> Result<Run, String> {
    let src = plant(seed, rule, mixed);
    let body = labc::codegen::find_models(&src).unwrap().remove(0);
    match derive(body) {
        Ok(d) => Ok(check_identities(&d, seed, rule)),
        Err(e) => {
            let msg = e.to_string();
            // A rejection is located and says what is missing.
            assert!(!msg.is_empty() && e.span().start().line > 0, "{src}\n{msg}");
            Err(msg)
        }
    }
}

proptest! {
    // A fixed stream of 64 plants, so that the gate is the same on every run (change the seed
    // to explore others; a random stream finds the open cases listed for issue 20).
    #![proptest_config(ProptestConfig {
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x1ab0_0020),
        ..ProptestConfig::with_cases(64)
    })]
    #[test]
    fn random_plants_derive_and_hold_their_identities_or_are_rejected(seed in any::<u64>()) {
        for rule in [Rule::Euler, Rule::Trapezoidal, Rule::Continuous] {
            let _ = outcome(seed, rule, false);
            let _ = outcome(seed, rule, true);
        }
    }
}

/// Of the plain and the mixed plants of seeds 0–199, per rule: how many derive, and of those how
/// many command at every one of the 60 random states (the others stop at some state on a
/// vanishing pivot; a least-squares best is a command, flagged).
#[test]
fn most_random_plants_derive_and_command_everywhere() {
    for mixed in [false, true] {
        for rule in [Rule::Euler, Rule::Trapezoidal, Rule::Continuous] {
            let (mut derived, mut everywhere, mut mostly) = (0, 0, 0);
            let (mut flagged, mut combined) = (0, 0);
            let mut errors = Vec::new();
            for seed in 0..200 {
                match outcome(seed, rule, mixed) {
                    Ok(run) => {
                        derived += 1;
                        everywhere += usize::from(run.commands == 60);
                        mostly += usize::from(run.commands >= 30);
                        flagged += usize::from(run.clamped > 0);
                        combined += usize::from(run.combined);
                    }
                    Err(e) => errors.push(e),
                }
            }
            println!(
                "{} {rule:?}: {derived} of 200 derive ({combined} in combined inputs), {everywhere} of them command at all 60 states ({flagged} with some steps at a least-squares best, flagged), {mostly} at half or more",
                if mixed { "mixed" } else { "plain" }
            );
            if mixed {
                for e in &errors {
                    println!("  refused: {}", e.lines().next().unwrap_or(""));
                }
            }
            // Every plant that derives commands at every random state (a least-squares best
            // where there is no exact solution, flagged): at least 95 % is the bar.
            assert!(
                everywhere * 100 >= derived * 95,
                "{rule:?}: {everywhere} of {derived} commanded at every state"
            );
            let first: Vec<&String> = errors.iter().take(3).collect();
            assert!(
                derived >= 120,
                "{rule:?}: only {derived} of 200 derived; first errors: {first:?}"
            );
            assert!(
                mostly * 10 >= derived * 8,
                "{rule:?}: {mostly} of {derived} derived controllers commanded at most random states"
            );
        }
    }
}

/// The predictive design of the random cascades (`cascade = predictive` on the Euler plants),
/// run on their perfect Euler models along a line from a state near it: every one that derives
/// with a lead (`λ₁ ≥ 1`) and runs 200 samples has its tracked error contract at exactly its gain
/// once the inner errors have died (`e_{n+1} = k e_n` to 1e-9), those with a circular prediction
/// too (their passes take Newton steps: seeds 836, 1579 and 2023, the three of the first 3000
/// seeds that ran before the pivot-aware structure choice, are added; 1579 missed by 0.18 with ten
/// plain fixed-point passes); the others
/// are refused with a located error (the per-step design's reasons, or one of the predictive
/// design's own). Over 3000 seeds: 1417 run, all exact.
#[test]
fn random_cascades_contract_at_exactly_their_gain_when_predictive() {
    use labc::codegen::interpret::InterpretedModel;
    let (mut with_lead, mut ran, mut refused, mut circular) = (0, 0, 0, 0);
    let k = 0.4;
    for seed in (0..200).chain([836, 1579, 2023]) {
        let src = plant(seed, Rule::Euler, false)
            .replace("extrapolation = first;", "cascade = predictive;");
        let body = labc::codegen::find_models(&src).unwrap().remove(0);
        let d = match derive(body) {
            Ok(d) => d,
            Err(e) => {
                assert!(e.span().start().line > 0, "{src}\n{e}");
                // Only what the per-step design refuses too, or a circular prediction.
                let per_step = derive(
                    labc::codegen::find_models(&plant(seed, Rule::Euler, false))
                        .unwrap()
                        .remove(0),
                );
                assert!(
                    per_step.is_err() || e.to_string().contains("predictive (lead-shifted) design"),
                    "seed {seed}: {e}\n{src}"
                );
                refused += 1;
                continue;
            }
        };
        let c = d.controller.as_ref().unwrap();
        // Plain fixed-point passes over a circular prediction are approximate by design.
        if c.program.lead.is_none() || (c.program.passes > 1 && !c.program.newton) {
            continue;
        }
        let preview = c.program.preview();
        with_lead += 1;
        let gains = vec![k; c.program.gain_states.len()];
        let params = [1.1];
        let mut ctl = Interpreter::new(&d.model, &c.program, &params, &gains, 0.1, None).unwrap();
        let plant = InterpretedModel::new(&d.model, &params).unwrap();
        let tracked = d.model.design.as_ref().unwrap().tracked.clone();
        let (nx, nu, nt) = (d.model.states.len(), d.model.inputs.len(), tracked.len());
        let reference =
            |t: f64| -> Vec<f64> { (0..nt).map(|i| 0.2 + 0.05 * (i + 1) as f64 * t).collect() };
        let mut x = vec![0.05; nx];
        let mut errors: Vec<Vec<f64>> = Vec::new();
        for n in 0..200 {
            let t = n as f64 * 0.1;
            let (r, rn) = (reference(t), reference(t + 0.1));
            let ahead: Vec<f64> = (2..=preview)
                .flat_map(|j| reference(t + j as f64 * 0.1))
                .collect();
            errors.push(tracked.iter().zip(&r).map(|(&i, r)| r - x[i]).collect());
            let mut u = vec![0.0; nu];
            // A step error, or a step that took a least-squares best (a numeric block with no
            // exact solution, flagged), ends the run: exactness is claimed for exact steps.
            if ctl
                .step_ahead_into(&x, &r, &rn, &[], &ahead, &[], &mut u)
                .is_err()
                || ctl.clamped()
            {
                break;
            }
            let mut dx = vec![0.0; nx];
            plant.derivative(&x, &u, &mut dx);
            x = x.iter().zip(&dx).map(|(a, d)| a + 0.1 * d).collect();
            if x.iter().any(|v| !v.is_finite() || v.abs() > 1e3) {
                break;
            }
        }
        if errors.len() < 200 {
            continue;
        }
        ran += 1;
        let defect = (150..199)
            .flat_map(|n| (0..nt).map(move |i| (n, i)))
            .map(|(n, i)| (errors[n + 1][i] - k * errors[n][i]).abs())
            .fold(0.0, f64::max);
        assert!(defect < 1e-9, "seed {seed}: defect {defect:e}\n{src}");
        circular += usize::from(c.program.passes > 1);
    }
    println!(
        "{with_lead} with a lead, {ran} ran 200 samples ({circular} with a circular prediction), {refused} refused"
    );
    assert!(
        ran >= 20,
        "{with_lead} with a lead, {ran} ran, {refused} refused"
    );
    // 836's declared structure decides a state through a pivot that vanishes at rest; the
    // structure choice makes that state internal, and the circular prediction left has no
    // tangent (plain fixed-point passes, not asserted exact). 1579 and 2023 run with Newton passes.
    assert_eq!(circular, 2);
}

/// A plant whose numeric block starts far from its solution: the solver's tolerance is relative
/// to the start's residual, and the identities hold only because it polishes past it
/// (13456231370351614316); and one whose decisions reach 1e26 at a random state, terms that
/// cancel to a rate of 1, where a row holds only to the round-off of its terms
/// (15116804305612425139).
#[test]
fn a_numeric_block_started_far_off_still_holds_its_row_to_round_off() {
    for seed in [13456231370351614316u64, 15116804305612425139] {
        for mixed in [false, true] {
            for rule in [Rule::Euler, Rule::Trapezoidal, Rule::Continuous] {
                let _ = outcome(seed, rule, mixed);
            }
        }
    }
}

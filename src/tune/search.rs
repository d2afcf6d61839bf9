//! The tuner's search: Nelder–Mead on the unit box, and the start it is run from (the file's
//! gains, seeded draws, or the first feasible point a shortfall minimisation finds).

use super::{Evaluation, TuneOptions};
use crate::sweep::Stream;

/// Nelder–Mead minimisation of `f` over the box `[0, 1]^d` (points outside are clamped onto
/// it), from `x0`, with an initial simplex of step `0.2` along each axis, for at most `budget`
/// evaluations of `f` (counting the simplex's first `d + 1`). Returns the best point and its
/// value. Reflection 1, expansion 2, contraction ½, shrink ½ (the standard coefficients). A
/// point where `f` is `+∞` (or NaN) is never moved to: that is how the constrained objective
/// rejects a candidate.
pub fn nelder_mead(f: &mut dyn FnMut(&[f64]) -> f64, x0: &[f64], budget: usize) -> (Vec<f64>, f64) {
    nelder_mead_until(f, x0, budget, f64::NEG_INFINITY)
}

/// [`nelder_mead`], stopping as soon as a value at or below `enough` is found.
pub fn nelder_mead_until(
    f: &mut dyn FnMut(&[f64]) -> f64,
    x0: &[f64],
    budget: usize,
    enough: f64,
) -> (Vec<f64>, f64) {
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
        if simplex[0].1 <= enough {
            break;
        }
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

/// The search: from the file's gains (`start`, with its cost) when they meet the constraints,
/// else from draws or the first feasible point a shortfall minimisation finds, then
/// Nelder–Mead with what is left of the budget. `cost_at` runs one evaluation and logs it.
pub(super) fn search(
    cost_at: &mut dyn FnMut(&[f64], &mut Vec<Evaluation>) -> f64,
    log: &mut Vec<Evaluation>,
    start: (Vec<f64>, f64),
    opts: &TuneOptions,
) -> (Vec<f64>, f64) {
    // Where the search starts: the file's gains when they meet the constraints, else the best of
    // a fifth of the budget in seeded draws (more, up to half the budget, until one meets them),
    // else the first point Nelder–Mead finds by minimising how far a candidate is from them,
    // from the nearest of the file's gains and the draws.
    let (mut from, mut from_cost) = (start.0.clone(), start.1);
    let mut rng = Stream(opts.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0x5eed);
    let mut nearest = (start.0, log[0].shortfall());
    if !from_cost.is_finite() {
        let (few, most) = (opts.budget / 5, opts.budget.div_ceil(2));
        while log.len() < most && (log.len() < few || !from_cost.is_finite()) {
            let x: Vec<f64> = (0..nearest.0.len())
                .map(|_| 0.5 * (rng.unit() + 1.0))
                .collect();
            let cost = cost_at(&x, log);
            let short = log.last().map_or(f64::INFINITY, Evaluation::shortfall);
            if short < nearest.1 {
                nearest = (x.clone(), short);
            }
            if cost < from_cost {
                from = x;
                from_cost = cost;
            }
        }
    }
    if !from_cost.is_finite() && log.len() < opts.budget {
        let mut found: Option<(Vec<f64>, f64)> = None;
        let left = opts.budget - log.len();
        nelder_mead_until(
            &mut |x| {
                let cost = cost_at(x, log);
                if cost.is_finite() && found.is_none() {
                    found = Some((x.to_vec(), cost));
                }
                log.last().map_or(f64::INFINITY, Evaluation::shortfall)
            },
            &nearest.0,
            left,
            0.0,
        );
        if let Some((x, cost)) = found {
            from = x;
            from_cost = cost;
        }
    }
    if from_cost.is_finite() && log.len() < opts.budget {
        let left = opts.budget - log.len();
        let (x, v) = nelder_mead(&mut |x| cost_at(x, log), &from, left);
        if v < from_cost {
            (x, v)
        } else {
            (from, from_cost)
        }
    } else {
        (from, from_cost)
    }
}

//! Constrained least squares: the exact small-box solver and clarabel agree on random box
//! problems (m = 1…4, degenerate `A` with a zero column, boxes containing or excluding the
//! unconstrained optimum) and both satisfy the KKT conditions, checked here independently; a
//! reused clarabel solver answers as a fresh one; bad data gives an error, never a command.

use labc::core::constrain::{box_rows, solve_box, ClarabelLsq, ConstraintError};

mod common;
use common::Lcg;

/// One random problem: `A` (by rows), `b`, the box.
struct Problem {
    m: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    degenerate: bool,
}

fn problem(r: &mut Lcg, n: usize) -> Problem {
    let m = 1 + n % 4;
    let rows = m + r.below(8 - m + 1);
    let mut a: Vec<f64> = (0..rows * m).map(|_| r.unit()).collect();
    let degenerate = n % 5 == 0;
    if degenerate {
        let j = r.below(m);
        for row in 0..rows {
            a[row * m + j] = 0.0;
        }
    }
    let b: Vec<f64> = (0..rows).map(|_| 2.0 * r.unit()).collect();
    // Half the boxes are wide (they often contain the unconstrained optimum), half tight.
    let width = if n % 2 == 0 { 3.0 } else { 0.3 };
    let (mut lower, mut upper) = (vec![0.0; m], vec![0.0; m]);
    for i in 0..m {
        let centre = r.unit();
        let half = width * (0.1 + r.unit().abs());
        lower[i] = centre - half;
        upper[i] = centre + half;
        if n % 7 == 3 {
            upper[i] = f64::INFINITY;
        }
    }
    Problem {
        m,
        a,
        b,
        lower,
        upper,
        degenerate,
    }
}

fn objective(p: &Problem, u: &[f64]) -> f64 {
    let rows = p.b.len();
    (0..rows)
        .map(|r| {
            let e: f64 = (0..p.m).map(|j| p.a[r * p.m + j] * u[j]).sum::<f64>() - p.b[r];
            e * e
        })
        .sum()
}

/// The KKT conditions of the box problem at `u`, to `tol`: feasible, the gradient
/// `g = 2 Aᵀ(A u − b)` zero on free inputs, `≥ 0` at a lower bound, `≤ 0` at an upper one.
fn kkt(p: &Problem, u: &[f64], tol: f64) -> Result<(), String> {
    let rows = p.b.len();
    for i in 0..p.m {
        if u[i] < p.lower[i] - tol || u[i] > p.upper[i] + tol {
            return Err(format!(
                "u[{i}] = {} outside [{}, {}]",
                u[i], p.lower[i], p.upper[i]
            ));
        }
        let g: f64 = (0..rows)
            .map(|r| {
                let e: f64 = (0..p.m).map(|j| p.a[r * p.m + j] * u[j]).sum::<f64>() - p.b[r];
                2.0 * p.a[r * p.m + i] * e
            })
            .sum();
        let at_lower = (u[i] - p.lower[i]).abs() <= tol;
        let at_upper = (u[i] - p.upper[i]).abs() <= tol;
        let ok = (at_lower && g >= -tol) || (at_upper && g <= tol) || g.abs() <= tol;
        if !ok {
            return Err(format!("gradient {g} at u[{i}] = {}", u[i]));
        }
    }
    Ok(())
}

#[test]
fn the_box_solver_and_clarabel_agree_on_ten_thousand_problems() {
    let mut r = Lcg(2024);
    let (mut inside, mut outside, mut degenerate) = (0, 0, 0);
    for n in 0..10_000 {
        let p = problem(&mut r, n);
        let exact = solve_box(&p.a, &p.b, &p.lower, &p.upper).unwrap();
        let exact = &exact[..p.m];
        kkt(&p, exact, 1e-9).unwrap_or_else(|e| panic!("problem {n} (box solver): {e}"));
        let (g, h) = box_rows(&p.lower, &p.upper);
        let mut c = ClarabelLsq::new(p.m, &g).unwrap();
        let (u, _) = c.solve(&p.a, &p.b, &[], &h).unwrap();
        kkt(&p, u, 1e-5).unwrap_or_else(|e| panic!("problem {n} (clarabel): {e}"));
        let (fe, fc) = (objective(&p, exact), objective(&p, u));
        assert!(
            (fe - fc).abs() <= 1e-6 * (1.0 + fe.abs()),
            "problem {n}: objective {fe} vs {fc}"
        );
        if p.degenerate {
            degenerate += 1;
        } else {
            for i in 0..p.m {
                assert!(
                    (exact[i] - u[i]).abs() <= 1e-6,
                    "problem {n}: {exact:?} vs {u:?}"
                );
            }
        }
        // Whether the unconstrained optimum is inside the box: the box bound is inactive.
        let free = solve_box(
            &p.a,
            &p.b,
            &vec![f64::NEG_INFINITY; p.m],
            &vec![f64::INFINITY; p.m],
        )
        .unwrap();
        if (0..p.m).all(|i| free[i] > p.lower[i] && free[i] < p.upper[i]) {
            inside += 1;
        } else {
            outside += 1;
        }
    }
    assert!(
        inside > 1000 && outside > 1000 && degenerate >= 2000,
        "{inside} {outside} {degenerate}"
    );
}

#[test]
fn a_reused_clarabel_solver_answers_as_a_fresh_one() {
    // Two inputs, box and one coupled row (a wheel limit |V + L W / 2| ≤ 0.5), 2000 updates.
    let g = [
        1.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, -1.0, 1.0, 0.2, -1.0, -0.2,
    ];
    let mut reused = ClarabelLsq::new(2, &g).unwrap();
    let mut r = Lcg(99);
    for n in 0..2000 {
        let a: Vec<f64> = (0..6).map(|_| r.unit()).collect();
        let b: Vec<f64> = (0..3).map(|_| 2.0 * r.unit()).collect();
        let w = [1.0, 1.0, 0.5 + r.unit().abs()];
        let h = [0.75, 1.7, 0.75, 1.7, 0.5, 0.5];
        let (u1, _) = reused.solve(&a, &b, &w, &h).unwrap();
        let u1 = u1.to_vec();
        let mut fresh = ClarabelLsq::new(2, &g).unwrap();
        let (u2, _) = fresh.solve(&a, &b, &w, &h).unwrap();
        for i in 0..2 {
            assert!((u1[i] - u2[i]).abs() < 1e-6, "update {n}: {u1:?} vs {u2:?}");
        }
    }
}

#[test]
fn bad_data_is_an_error_not_a_command() {
    let (g, h) = box_rows(&[-1.0], &[1.0]);
    let mut c = ClarabelLsq::new(1, &g).unwrap();
    assert!(matches!(
        c.solve(&[f64::NAN], &[1.0], &[], &h),
        Err(ConstraintError::NotANumber { .. })
    ));
    assert!(matches!(
        c.solve(&[1.0], &[1.0], &[], &[f64::NAN, 1.0]),
        Err(ConstraintError::NotANumber { what: "h", .. })
    ));
    // Infeasible: u ≤ −1 and u ≥ 1.
    assert_eq!(
        c.solve(&[1.0], &[0.0], &[], &[-1.0, -1.0]).unwrap_err(),
        ConstraintError::Infeasible
    );
    // After an infeasible solve the same solver still solves a good problem.
    let (u, _) = c.solve(&[1.0], &[0.5], &[], &h).unwrap();
    assert!((u[0] - 0.5).abs() < 1e-6);
    // No constraint rows at all: the unconstrained least squares.
    let mut free = ClarabelLsq::new(2, &[]).unwrap();
    let (u, _) = free
        .solve(&[1.0, 0.0, 0.0, 2.0], &[3.0, 1.0], &[], &[])
        .unwrap();
    assert!(
        (u[0] - 3.0).abs() < 1e-6 && (u[1] - 0.5).abs() < 1e-6,
        "{u:?}"
    );
    assert!(matches!(
        solve_box(&[1.0], &[f64::INFINITY], &[0.0], &[1.0]),
        Err(ConstraintError::NotANumber { what: "b", .. })
    ));
    assert!(matches!(
        solve_box(&[1.0], &[1.0], &[f64::NAN], &[1.0]),
        Err(ConstraintError::NotANumber { what: "lower", .. })
    ));
}

//! Constrained least squares for the LABC command: `min ‖A u − b‖²` over the commands `u` that
//! satisfy box bounds, rate limits and linear inequalities `G u ≤ h`.
//!
//! Two solvers:
//! - [`solve_box`]: box bounds on up to [`MAX_BOX_INPUTS`] inputs (rate limits are boxes too),
//!   exact, by an active-set search over the bounds, allocation-free. Emitted code can carry it.
//! - [`ClarabelLsq`]: any linear inequalities, through the clarabel interior-point solver, built
//!   once and updated in place each step.

// Index loops over small fixed-size matrices read as the formulas they implement.
#![allow(clippy::needless_range_loop)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use core::fmt;

/// The most inputs [`solve_box`] takes.
pub const MAX_BOX_INPUTS: usize = 4;

/// The most rows of `A` [`solve_box`] takes.
pub const MAX_BOX_ROWS: usize = 8;

/// Why a constraint specification or a constrained solve was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum ConstraintError {
    /// A bound, rate limit, row of `G` or entry of `h` is NaN (or a rate limit or `h` is
    /// not a number at all).
    NotANumber {
        /// What: `"lower"`, `"upper"`, `"rate"`, `"G"`, `"h"`.
        what: &'static str,
        /// Its index (input, or constraint row).
        index: usize,
    },
    /// `lower > upper` for an input.
    EmptyBox {
        /// The input.
        input: usize,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// A rate limit that is not positive.
    BadRate {
        /// The input.
        input: usize,
        /// The limit.
        rate: f64,
    },
    /// A slice has the wrong length.
    Dimension {
        /// What.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The length expected.
        expected: usize,
    },
    /// More inputs or rows than [`solve_box`] takes.
    TooLarge {
        /// Inputs.
        inputs: usize,
        /// Rows.
        rows: usize,
    },
    /// The constraints admit no command (found by the solver: infeasibility certificate).
    Infeasible,
    /// The solver stopped without a solution (iteration or time limit, numerical trouble).
    NotSolved(&'static str),
}

impl fmt::Display for ConstraintError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConstraintError::NotANumber { what, index } => {
                write!(f, "constraint `{what}` [{index}] is not a number")
            }
            ConstraintError::EmptyBox {
                input,
                lower,
                upper,
            } => write!(
                f,
                "input {input}: lower bound {lower} is above upper bound {upper}"
            ),
            ConstraintError::BadRate { input, rate } => {
                write!(f, "input {input}: rate limit {rate} must be positive")
            }
            ConstraintError::Dimension {
                what,
                len,
                expected,
            } => write!(f, "`{what}` has {len} values, expected {expected}"),
            ConstraintError::TooLarge { inputs, rows } => write!(
                f,
                "{inputs} inputs and {rows} rows: the exact box solver takes at most \
                 {MAX_BOX_INPUTS} inputs and {MAX_BOX_ROWS} rows"
            ),
            ConstraintError::Infeasible => write!(f, "the constraints admit no command"),
            ConstraintError::NotSolved(why) => write!(f, "the constrained solve stopped: {why}"),
        }
    }
}

impl std::error::Error for ConstraintError {}

/// The exact solution of `min ‖A u − b‖²` subject to `lower ≤ u ≤ upper` (componentwise,
/// infinite bounds allowed) for `m ≤ 4` inputs and at most 8 rows; `a` is `A` by rows
/// (`rows × m`). Allocation-free.
///
/// The problem is convex, so any point satisfying its KKT conditions is optimal: with
/// `H = AᵀA`, `c = Aᵀb` and the gradient `g = H u − c`, every free input has `g_i = 0` and lies
/// within its bounds, every input at its lower bound has `g_i ≥ 0`, at its upper bound `g_i ≤ 0`.
/// The search tries first the bounds that clipping the unconstrained solution would make active,
/// then every other assignment of the inputs to free / lower / upper (at most 3⁴ = 81), solving the
/// free inputs' normal equations each time (a pivoted Cholesky factorisation that leaves out
/// directions `A` does not see, so a zero column gives a valid solution with that input at 0, or
/// at its bound nearest 0). Where `A` has a zero column the optimum is not unique in that input;
/// this returns the one nearest 0.
///
/// # Errors
/// [`ConstraintError`] for NaN data, `lower > upper`, wrong lengths or a problem too large.
pub fn solve_box(
    a: &[f64],
    b: &[f64],
    lower: &[f64],
    upper: &[f64],
) -> Result<[f64; MAX_BOX_INPUTS], ConstraintError> {
    let m = lower.len();
    let rows = b.len();
    if m == 0 || m > MAX_BOX_INPUTS || rows > MAX_BOX_ROWS {
        return Err(ConstraintError::TooLarge { inputs: m, rows });
    }
    for (what, len, expected) in [("A", a.len(), rows * m), ("upper", upper.len(), m)] {
        if len != expected {
            return Err(ConstraintError::Dimension {
                what,
                len,
                expected,
            });
        }
    }
    check_box(lower, upper)?;
    if let Some(i) = a.iter().chain(b).position(|v| !v.is_finite()) {
        return Err(ConstraintError::NotANumber {
            what: if i < a.len() { "A" } else { "b" },
            index: if i < a.len() { i } else { i - a.len() },
        });
    }
    // H = AᵀA and c = Aᵀb.
    let mut h = [[0.0; MAX_BOX_INPUTS]; MAX_BOX_INPUTS];
    let mut c = [0.0; MAX_BOX_INPUTS];
    for r in 0..rows {
        let row = &a[r * m..(r + 1) * m];
        for i in 0..m {
            c[i] += row[i] * b[r];
            for j in 0..m {
                h[i][j] += row[i] * row[j];
            }
        }
    }
    let scale = h
        .iter()
        .flatten()
        .chain(&c)
        .fold(0.0f64, |s, v| s.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    // The unconstrained solution, clipped: its active bounds are the first guess.
    let free_all = [Bound::Free; MAX_BOX_INPUTS];
    let u0 = reduced_solve(&h, &c, m, &free_all, lower, upper, scale);
    let mut first = [Bound::Free; MAX_BOX_INPUTS];
    for i in 0..m {
        first[i] = if u0[i] < lower[i] {
            Bound::Lower
        } else if u0[i] > upper[i] {
            Bound::Upper
        } else {
            Bound::Free
        };
    }
    if let Some(u) = kkt_point(&h, &c, m, &first, lower, upper, scale) {
        return Ok(u);
    }
    // Every other assignment, fewest active bounds first.
    let total = 3usize.pow(m as u32);
    for active in 0..=m {
        for code in 0..total {
            let mut set = [Bound::Free; MAX_BOX_INPUTS];
            let mut k = code;
            let mut n_active = 0;
            for s in set.iter_mut().take(m) {
                *s = match k % 3 {
                    0 => Bound::Free,
                    1 => Bound::Lower,
                    _ => Bound::Upper,
                };
                n_active += usize::from(*s != Bound::Free);
                k /= 3;
            }
            if n_active != active || set == first {
                continue;
            }
            if let Some(u) = kkt_point(&h, &c, m, &set, lower, upper, scale) {
                return Ok(u);
            }
        }
    }
    // Unreachable for a convex problem with finite data (some assignment is the optimum's);
    // rounding at the tolerances could still miss it: the best feasible candidate is the clip.
    let mut u = [0.0; MAX_BOX_INPUTS];
    for i in 0..m {
        u[i] = u0[i].clamp(lower[i], upper[i]);
    }
    Ok(u)
}

/// Checks box bounds: no NaN, `lower ≤ upper`.
///
/// # Errors
/// [`ConstraintError::NotANumber`] or [`ConstraintError::EmptyBox`].
pub fn check_box(lower: &[f64], upper: &[f64]) -> Result<(), ConstraintError> {
    for (i, (&lo, &hi)) in lower.iter().zip(upper).enumerate() {
        if lo.is_nan() {
            return Err(ConstraintError::NotANumber {
                what: "lower",
                index: i,
            });
        }
        if hi.is_nan() {
            return Err(ConstraintError::NotANumber {
                what: "upper",
                index: i,
            });
        }
        if lo > hi {
            return Err(ConstraintError::EmptyBox {
                input: i,
                lower: lo,
                upper: hi,
            });
        }
    }
    Ok(())
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Bound {
    Free,
    Lower,
    Upper,
}

/// The inputs fixed at their bounds by `set`, the free ones solving their normal equations
/// `H_FF u_F = c_F − H_FB u_B`.
fn reduced_solve(
    h: &[[f64; MAX_BOX_INPUTS]; MAX_BOX_INPUTS],
    c: &[f64; MAX_BOX_INPUTS],
    m: usize,
    set: &[Bound; MAX_BOX_INPUTS],
    lower: &[f64],
    upper: &[f64],
    scale: f64,
) -> [f64; MAX_BOX_INPUTS] {
    let mut u = [0.0; MAX_BOX_INPUTS];
    for i in 0..m {
        u[i] = match set[i] {
            Bound::Lower => lower[i],
            Bound::Upper => upper[i],
            Bound::Free => 0.0,
        };
    }
    // The free block and its right-hand side.
    let mut idx = [0usize; MAX_BOX_INPUTS];
    let mut nf = 0;
    for i in 0..m {
        if set[i] == Bound::Free {
            idx[nf] = i;
            nf += 1;
        }
    }
    let mut k = [[0.0; MAX_BOX_INPUTS]; MAX_BOX_INPUTS];
    let mut r = [0.0; MAX_BOX_INPUTS];
    for p in 0..nf {
        let i = idx[p];
        let mut rhs = c[i];
        for j in 0..m {
            if set[j] != Bound::Free {
                rhs -= h[i][j] * u[j];
            }
        }
        r[p] = rhs;
        for q in 0..nf {
            k[p][q] = h[i][idx[q]];
        }
    }
    // Cholesky K = L Lᵀ, leaving out pivots A does not see (they keep their input at 0).
    let tol = 1e-12 * scale;
    let mut l = [[0.0; MAX_BOX_INPUTS]; MAX_BOX_INPUTS];
    let mut kept = [false; MAX_BOX_INPUTS];
    for p in 0..nf {
        let mut d = k[p][p];
        for s in 0..p {
            d -= l[p][s] * l[p][s];
        }
        if d > tol {
            kept[p] = true;
            let root = d.sqrt();
            l[p][p] = root;
            for q in p + 1..nf {
                let mut v = k[q][p];
                for s in 0..p {
                    v -= l[q][s] * l[p][s];
                }
                l[q][p] = v / root;
            }
        }
    }
    // L y = r, Lᵀ x = y over the kept pivots.
    let mut y = [0.0; MAX_BOX_INPUTS];
    for p in 0..nf {
        if kept[p] {
            let mut v = r[p];
            for s in 0..p {
                v -= l[p][s] * y[s];
            }
            y[p] = v / l[p][p];
        }
    }
    let mut x = [0.0; MAX_BOX_INPUTS];
    for p in (0..nf).rev() {
        if kept[p] {
            let mut v = y[p];
            for s in p + 1..nf {
                v -= l[s][p] * x[s];
            }
            x[p] = v / l[p][p];
        }
    }
    for p in 0..nf {
        u[idx[p]] = x[p];
    }
    u
}

/// The candidate of an active set when it satisfies the KKT conditions (to a tolerance relative
/// to the data's scale).
fn kkt_point(
    h: &[[f64; MAX_BOX_INPUTS]; MAX_BOX_INPUTS],
    c: &[f64; MAX_BOX_INPUTS],
    m: usize,
    set: &[Bound; MAX_BOX_INPUTS],
    lower: &[f64],
    upper: &[f64],
    scale: f64,
) -> Option<[f64; MAX_BOX_INPUTS]> {
    for i in 0..m {
        if (set[i] == Bound::Lower && !lower[i].is_finite())
            || (set[i] == Bound::Upper && !upper[i].is_finite())
        {
            return None;
        }
    }
    let u = reduced_solve(h, c, m, set, lower, upper, scale);
    let size = u[..m].iter().fold(1.0f64, |s, v| s.max(v.abs()));
    let tol = 1e-9 * scale * size;
    for i in 0..m {
        let mut g = -c[i];
        for j in 0..m {
            g += h[i][j] * u[j];
        }
        let ok = match set[i] {
            Bound::Free => {
                u[i] >= lower[i] - 1e-12 * size && u[i] <= upper[i] + 1e-12 * size && g.abs() <= tol
            }
            Bound::Lower => g >= -tol,
            Bound::Upper => g <= tol,
        };
        if !ok {
            return None;
        }
    }
    let mut out = u;
    for i in 0..m {
        out[i] = out[i].clamp(lower[i], upper[i]);
    }
    Some(out)
}

/// What a [`ClarabelLsq`] solve returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LsqStatus {
    /// Solved to the requested accuracy.
    Solved,
    /// Solved to the reduced accuracy.
    AlmostSolved,
}

/// `min ‖W (A u − b)‖²` subject to `G u ≤ h` through clarabel, for a fixed number of inputs,
/// rows and constraints and a fixed `G` (the command's bounds, wheel limits, …); `A`, `b`, `W`
/// and `h` change at each solve. The solver is built at the first solve and then updated in
/// place through clarabel's data-update API (`update_P`, `update_q`, `update_b`), which needs
/// presolve off and structural zeros kept.
///
/// Settings: verbose off, presolve off, `input_sparse_dropzeros` off, equilibration off (an
/// updated solver would otherwise keep the first problem's scaling, and answer differently from a
/// fresh one by up to the tolerance times the conditioning), gap and feasibility tolerances 1e-10,
/// at most 200 iterations (the default) and a time limit of 10 ms per solve. A row with
/// `h = +∞` is no constraint (it is solved as `h = 1e9`); `h = −∞` is infeasible.
pub struct ClarabelLsq {
    m: usize,
    /// The caller's constraint rows (0 when there are none, `g` then holds a dummy row).
    rows: usize,
    g: CscMatrix<f64>,
    p_values: Vec<f64>,
    q: Vec<f64>,
    solver: Option<DefaultSolver<f64>>,
    u: Vec<f64>,
}

impl fmt::Debug for ClarabelLsq {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ClarabelLsq")
            .field("inputs", &self.m)
            .field("constraints", &self.rows)
            .field("built", &self.solver.is_some())
            .finish()
    }
}

impl ClarabelLsq {
    /// A solver for `m` inputs and the constraint matrix `g` (`p × m`, by rows).
    ///
    /// # Errors
    /// [`ConstraintError`] for a non-finite `G` or a wrong length.
    pub fn new(m: usize, g: &[f64]) -> Result<Self, ConstraintError> {
        if m == 0 || g.len() % m != 0 {
            return Err(ConstraintError::Dimension {
                what: "G",
                len: g.len(),
                expected: m * (g.len() / m.max(1)).max(1),
            });
        }
        if let Some(i) = g.iter().position(|v| !v.is_finite()) {
            return Err(ConstraintError::NotANumber {
                what: "G",
                index: i / m,
            });
        }
        let p = g.len() / m;
        // No constraint at all: one row 0 u ≤ 1 (clarabel wants a cone).
        let (g, p, rows) = if p == 0 {
            (vec![0.0; m], 1, 0)
        } else {
            (g.to_vec(), p, p)
        };
        // G by columns, every entry kept (a fixed pattern).
        let mut colptr = Vec::with_capacity(m + 1);
        let mut rowval = Vec::with_capacity(p * m);
        let mut nzval = Vec::with_capacity(p * m);
        colptr.push(0);
        for j in 0..m {
            for i in 0..p {
                rowval.push(i);
                nzval.push(g[i * m + j]);
            }
            colptr.push(rowval.len());
        }
        Ok(ClarabelLsq {
            m,
            rows,
            g: CscMatrix::new(p, m, colptr, rowval, nzval),
            p_values: vec![0.0; m * (m + 1) / 2],
            q: vec![0.0; m],
            solver: None,
            u: vec![0.0; m],
        })
    }

    /// The solver settings (documented on the type).
    fn settings() -> DefaultSettings<f64> {
        DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .equilibrate_enable(false)
            .tol_gap_abs(1e-10)
            .tol_gap_rel(1e-10)
            .tol_feas(1e-10)
            .time_limit(0.01)
            .build()
            .expect("valid clarabel settings")
    }

    /// Solves `min ‖W (A u − b)‖²` (`A` by rows, `rows × m`; `w` the row weights, all 1 when
    /// empty) subject to `G u ≤ h`.
    ///
    /// # Errors
    /// [`ConstraintError::Infeasible`] when the constraints admit no command,
    /// [`ConstraintError::NotSolved`] when the solver stops without a solution, and the data
    /// errors for NaN or wrong lengths. No command is returned in those cases.
    pub fn solve(
        &mut self,
        a: &[f64],
        b: &[f64],
        w: &[f64],
        h: &[f64],
    ) -> Result<(&[f64], LsqStatus), ConstraintError> {
        let m = self.m;
        let rows = b.len();
        for (what, len, expected) in [
            ("A", a.len(), rows * m),
            ("h", h.len(), self.rows),
            ("W", if w.is_empty() { rows } else { w.len() }, rows),
        ] {
            if len != expected {
                return Err(ConstraintError::Dimension {
                    what,
                    len,
                    expected,
                });
            }
        }
        if let Some(i) = a.iter().chain(b).chain(w).position(|v| !v.is_finite()) {
            return Err(ConstraintError::NotANumber {
                what: "A, b or W",
                index: i,
            });
        }
        if let Some(i) = h.iter().position(|v| v.is_nan()) {
            return Err(ConstraintError::NotANumber {
                what: "h",
                index: i,
            });
        }
        if h.contains(&f64::NEG_INFINITY) {
            return Err(ConstraintError::Infeasible);
        }
        // P = 2 AᵀW²A (upper triangle, by columns), q = −2 AᵀW²b.
        let weight = |r: usize| if w.is_empty() { 1.0 } else { w[r] * w[r] };
        let mut k = 0;
        for j in 0..m {
            for i in 0..=j {
                let mut v = 0.0;
                for r in 0..rows {
                    v += weight(r) * a[r * m + i] * a[r * m + j];
                }
                self.p_values[k] = 2.0 * v;
                k += 1;
            }
            let mut v = 0.0;
            for r in 0..rows {
                v += weight(r) * a[r * m + j] * b[r];
            }
            self.q[j] = -2.0 * v;
        }
        // Clarabel wants finite data: a row with h = +∞ is no constraint.
        let h_finite: Vec<f64> = if self.rows == 0 {
            vec![1.0]
        } else {
            h.iter().map(|v| v.min(1e9)).collect()
        };
        let solver = match &mut self.solver {
            Some(s) => {
                s.update_P(&self.p_values)
                    .and_then(|()| s.update_q(&self.q))
                    .and_then(|()| s.update_b(&h_finite))
                    .map_err(|_| ConstraintError::NotSolved("clarabel refused the data update"))?;
                s
            }
            None => {
                let mut colptr = Vec::with_capacity(m + 1);
                let mut rowval = Vec::new();
                colptr.push(0);
                for j in 0..m {
                    for i in 0..=j {
                        rowval.push(i);
                    }
                    colptr.push(rowval.len());
                }
                let p = CscMatrix::new(m, m, colptr, rowval, self.p_values.clone());
                let cones = [SupportedConeT::NonnegativeConeT(self.g.m)];
                let s =
                    DefaultSolver::new(&p, &self.q, &self.g, &h_finite, &cones, Self::settings())
                        .map_err(|_| ConstraintError::NotSolved("clarabel rejected the problem"))?;
                self.solver.insert(s)
            }
        };
        solver.solve();
        let status = match solver.solution.status {
            SolverStatus::Solved => LsqStatus::Solved,
            SolverStatus::AlmostSolved => LsqStatus::AlmostSolved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Err(ConstraintError::Infeasible)
            }
            SolverStatus::MaxIterations => {
                return Err(ConstraintError::NotSolved("iteration limit"))
            }
            SolverStatus::MaxTime => return Err(ConstraintError::NotSolved("time limit")),
            SolverStatus::NumericalError => {
                return Err(ConstraintError::NotSolved("numerical error"))
            }
            SolverStatus::InsufficientProgress => {
                return Err(ConstraintError::NotSolved("insufficient progress"))
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                return Err(ConstraintError::NotSolved("unbounded (dual infeasible)"))
            }
            SolverStatus::Unsolved | SolverStatus::CallbackTerminated => {
                return Err(ConstraintError::NotSolved("not run"))
            }
        };
        if !solver.solution.x.iter().all(|v| v.is_finite()) {
            return Err(ConstraintError::NotSolved("non-finite solution"));
        }
        self.u.copy_from_slice(&solver.solution.x);
        Ok((&self.u, status))
    }
}

/// `G` (by rows) and `h` of box bounds `lower ≤ u ≤ upper`: a row `u_i ≤ upper_i` per finite
/// upper bound, then `−u_i ≤ −lower_i` per finite lower bound, for [`ClarabelLsq`].
pub fn box_rows(lower: &[f64], upper: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let m = lower.len();
    let (mut g, mut h) = (Vec::new(), Vec::new());
    for (sign, bounds) in [(1.0, upper), (-1.0, lower)] {
        for (i, &v) in bounds.iter().enumerate() {
            if v.is_finite() {
                let mut row = vec![0.0; m];
                row[i] = sign;
                g.extend(row);
                h.push(sign * v);
            }
        }
    }
    (g, h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orthogonal_columns_clip() {
        // The kinematic unicycle's A: the constrained optimum is the clipped command.
        let th = 0.4f64;
        let a = [th.cos(), 0.0, th.sin(), 0.0, 0.0, 1.0];
        let b = [2.0 * th.cos(), 2.0 * th.sin(), -3.0];
        let u = solve_box(&a, &b, &[-0.75, -1.745], &[0.75, 1.745]).unwrap();
        assert!(
            (u[0] - 0.75).abs() < 1e-12 && (u[1] + 1.745).abs() < 1e-12,
            "{u:?}"
        );
    }

    #[test]
    fn bad_data_is_refused() {
        assert!(matches!(
            solve_box(&[1.0], &[1.0], &[1.0], &[0.0]),
            Err(ConstraintError::EmptyBox { input: 0, .. })
        ));
        assert!(matches!(
            solve_box(&[f64::NAN], &[1.0], &[0.0], &[1.0]),
            Err(ConstraintError::NotANumber { what: "A", .. })
        ));
        assert!(matches!(
            solve_box(&[1.0; 5], &[1.0], &[0.0; 5], &[1.0; 5]),
            Err(ConstraintError::TooLarge { .. })
        ));
    }

    #[test]
    fn clarabel_solves_a_box_and_reports_infeasibility() {
        let (g, h) = box_rows(&[-1.0, -1.0], &[1.0, 1.0]);
        let mut s = ClarabelLsq::new(2, &g).unwrap();
        let (u, status) = s
            .solve(&[1.0, 0.0, 0.0, 1.0], &[3.0, 0.5], &[], &h)
            .unwrap();
        assert_eq!(status, LsqStatus::Solved);
        assert!(
            (u[0] - 1.0).abs() < 1e-6 && (u[1] - 0.5).abs() < 1e-6,
            "{u:?}"
        );
        // u1 ≤ −1 and u1 ≥ 1 at once.
        let mut s = ClarabelLsq::new(1, &[1.0, -1.0]).unwrap();
        assert_eq!(
            s.solve(&[1.0], &[0.0], &[], &[-1.0, -1.0]).unwrap_err(),
            ConstraintError::Infeasible
        );
    }
}

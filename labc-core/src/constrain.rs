//! Constrained least squares for the LABC command: `min ‖A u − b‖²` over the commands `u` that
//! satisfy box bounds, rate limits and linear inequalities `G u ≤ h`.
//!
//! Two solvers:
//! - [`solve_box`]: box bounds on up to [`MAX_BOX_INPUTS`] inputs (rate limits are boxes too),
//!   exact, by an active-set search over the bounds, allocation-free. Emitted code can carry it.
//! - `ClarabelLsq` (feature `clarabel`): any linear inequalities, through the clarabel
//!   interior-point solver, built once and updated in place each step.

// Index loops over small fixed-size matrices read as the formulas they implement.
#![allow(clippy::needless_range_loop)]

#[cfg(feature = "clarabel")]
use clarabel::algebra::CscMatrix;
#[cfg(feature = "clarabel")]
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use core::fmt;

pub use crate::portable::{bounded_block, MAX_BLOCK_UNKNOWNS};
use crate::portable::{bounded_block_n, normal_equations, solve_box_normal};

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
    solve_box_from(a, b, lower, upper, None)
}

/// [`solve_box`] given the unconstrained least-squares solution when the caller knows it (a
/// LABC command `u*` with `b = A u*`), which saves the first solve; the result is the same.
///
/// # Errors
/// As [`solve_box`], and a `guess` of the wrong length.
pub fn solve_box_from(
    a: &[f64],
    b: &[f64],
    lower: &[f64],
    upper: &[f64],
    guess: Option<&[f64]>,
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
    let guess = match guess {
        Some(g) if g.len() != m => {
            return Err(ConstraintError::Dimension {
                what: "guess",
                len: g.len(),
                expected: m,
            })
        }
        g => g,
    };
    Ok(solve_box_checked(a, b, lower, upper, guess))
}

/// [`solve_box_from`] on data the caller has checked (lengths, finite `A` and `b`, a box).
fn solve_box_checked(
    a: &[f64],
    b: &[f64],
    lower: &[f64],
    upper: &[f64],
    guess: Option<&[f64]>,
) -> [f64; MAX_BOX_INPUTS] {
    // One monomorphised search per input count: the loops unroll.
    let mut out = [0.0; MAX_BOX_INPUTS];
    match lower.len() {
        1 => out[..1].copy_from_slice(&solve_box_n::<1>(a, b, lower, upper, guess)),
        2 => out[..2].copy_from_slice(&solve_box_n::<2>(a, b, lower, upper, guess)),
        3 => out[..3].copy_from_slice(&solve_box_n::<3>(a, b, lower, upper, guess)),
        _ => out.copy_from_slice(&solve_box_n::<4>(a, b, lower, upper, guess)),
    }
    out
}

/// The search of [`solve_box_from`] for `N` inputs, on checked data.
fn solve_box_n<const N: usize>(
    a: &[f64],
    b: &[f64],
    lower: &[f64],
    upper: &[f64],
    guess: Option<&[f64]>,
) -> [f64; N] {
    let (h, c) = normal_equations::<f64, N>(a, b);
    solve_box_normal(&h, &c, lower, upper, guess)
}

/// [`bounded_block`] on slices (the interpreter's form; the same search, so the same bits):
/// `z` is replaced by the bounded solution. Returns `false`, with `z` untouched, for lengths
/// that do not match or more than [`MAX_BLOCK_UNKNOWNS`] unknowns.
pub fn bounded_block_slices(
    a: &[f64],
    b: &[f64],
    z: &mut [f64],
    lower: &[f64],
    upper: &[f64],
) -> bool {
    let n = z.len();
    if a.len() != b.len() * n || lower.len() != n || upper.len() != n {
        return false;
    }
    fn go<const N: usize>(a: &[f64], b: &[f64], z: &mut [f64], lower: &[f64], upper: &[f64]) {
        let mut v = [0.0; N];
        v.copy_from_slice(z);
        z.copy_from_slice(&bounded_block_n(a, b, v, lower, upper));
    }
    match n {
        1 => go::<1>(a, b, z, lower, upper),
        2 => go::<2>(a, b, z, lower, upper),
        3 => go::<3>(a, b, z, lower, upper),
        4 => go::<4>(a, b, z, lower, upper),
        5 => go::<5>(a, b, z, lower, upper),
        6 => go::<6>(a, b, z, lower, upper),
        _ => return false,
    }
    true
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

/// What a `ClarabelLsq` solve returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LsqStatus {
    /// Solved to the requested accuracy.
    Solved,
    /// Solved to the reduced accuracy.
    AlmostSolved,
}

/// `min ‖W (A u − b)‖²` subject to `G u ≤ h` through clarabel (feature `clarabel`), for a fixed number of inputs,
/// rows and constraints and a fixed `G` (the command's bounds, wheel limits, …); `A`, `b`, `W`
/// and `h` change at each solve. The solver is built at the first solve and then updated in
/// place through clarabel's data-update API (`update_P`, `update_q`, `update_b`), which needs
/// presolve off and structural zeros kept.
///
/// Settings: verbose off, presolve off, `input_sparse_dropzeros` off, equilibration off (an
/// updated solver would otherwise keep the first problem's scaling, and answer differently from a
/// fresh one by up to the tolerance times the conditioning), gap and feasibility tolerances 1e-10,
/// at most 200 iterations (the default) and no time limit: a wall-clock limit would make the
/// same problem answer differently on a loaded machine, so the iteration limit bounds it. A row with
/// `h = +∞` is no constraint (it is solved as `h = 1e6`: commands are far smaller); `h = −∞` is infeasible.
#[cfg(feature = "clarabel")]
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

#[cfg(feature = "clarabel")]
impl fmt::Debug for ClarabelLsq {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ClarabelLsq")
            .field("inputs", &self.m)
            .field("constraints", &self.rows)
            .field("built", &self.solver.is_some())
            .finish()
    }
}

#[cfg(feature = "clarabel")]
impl ClarabelLsq {
    /// A solver for `m` inputs and the constraint matrix `g` (`p × m`, by rows).
    ///
    /// # Errors
    /// [`ConstraintError`] for a non-finite `G` or a wrong length.
    pub fn new(m: usize, g: &[f64]) -> Result<Self, ConstraintError> {
        if m == 0 || !g.len().is_multiple_of(m) {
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
            .max_iter(200)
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
            h.iter().map(|v| v.min(1e6)).collect()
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

    #[cfg(feature = "clarabel")]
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

/// The constraints on a controller's command `u ∈ R^m`.
#[derive(Clone, Debug, PartialEq)]
pub struct InputConstraints {
    /// Lower bounds (`−∞` for none).
    pub lower: Vec<f64>,
    /// Upper bounds (`+∞` for none).
    pub upper: Vec<f64>,
    /// Rate limits `|u_n − u_n−1| ≤ rate` (`+∞` for none), against the previous command.
    pub rate: Vec<f64>,
    /// General inequalities `g · u ≤ h`, one `(g, h)` per row.
    pub rows: Vec<(Vec<f64>, f64)>,
}

impl InputConstraints {
    /// No constraint on `m` inputs.
    pub fn none(m: usize) -> Self {
        InputConstraints {
            lower: vec![f64::NEG_INFINITY; m],
            upper: vec![f64::INFINITY; m],
            rate: vec![f64::INFINITY; m],
            rows: Vec::new(),
        }
    }

    /// Symmetric bounds `|u_i| ≤ limit_i`.
    pub fn symmetric(limits: &[f64]) -> Self {
        InputConstraints {
            lower: limits.iter().map(|l| -l).collect(),
            upper: limits.to_vec(),
            ..Self::none(limits.len())
        }
    }

    /// The differential drive's wheel limits on `(V, W)`: `|V ± track W / 2| ≤ wheel`, four rows.
    pub fn wheel_limits(mut self, track: f64, wheel: f64) -> Self {
        let c = track / 2.0;
        for (a, b) in [(1.0, c), (1.0, -c), (-1.0, c), (-1.0, -c)] {
            self.rows.push((vec![a, b], wheel));
        }
        self
    }

    /// Checks the specification for `m` inputs: lengths, no NaN, `lower ≤ upper`, positive rate
    /// limits, finite rows, and a set that is not empty.
    ///
    /// # Errors
    /// The first problem found, as a [`ConstraintError`].
    pub fn check(&self, m: usize) -> Result<(), ConstraintError> {
        for (what, len) in [
            ("lower", self.lower.len()),
            ("upper", self.upper.len()),
            ("rate", self.rate.len()),
        ] {
            if len != m {
                return Err(ConstraintError::Dimension {
                    what,
                    len,
                    expected: m,
                });
            }
        }
        check_box(&self.lower, &self.upper)?;
        for (i, &r) in self.rate.iter().enumerate() {
            if r.is_nan() {
                return Err(ConstraintError::NotANumber {
                    what: "rate",
                    index: i,
                });
            }
            if r <= 0.0 {
                return Err(ConstraintError::BadRate { input: i, rate: r });
            }
        }
        for (k, (g, h)) in self.rows.iter().enumerate() {
            if g.len() != m {
                return Err(ConstraintError::Dimension {
                    what: "G row",
                    len: g.len(),
                    expected: m,
                });
            }
            if !g.iter().all(|v| v.is_finite()) {
                return Err(ConstraintError::NotANumber {
                    what: "G",
                    index: k,
                });
            }
            if h.is_nan() {
                return Err(ConstraintError::NotANumber {
                    what: "h",
                    index: k,
                });
            }
        }
        if !self.rows.is_empty() {
            #[cfg(feature = "clarabel")]
            {
                // Empty set? Solve a problem with no objective on the bounds and the rows.
                let mut h = Vec::new();
                self.fill_h(&self.lower, &self.upper, &mut h);
                let mut s = ClarabelLsq::new(m, &self.g_matrix())?;
                s.solve(&vec![0.0; m], &[0.0], &[], &h)?;
            }
            #[cfg(not(feature = "clarabel"))]
            return Err(ConstraintError::NotSolved(
                "general constraint rows need labc's `clarabel` feature",
            ));
        }
        Ok(())
    }

    /// The largest amount by which the command `u` breaks the constraints, 0 when it meets them:
    /// its bounds, the rows, and the rate limits against `previous` (the last command) when
    /// given.
    pub fn violation(&self, u: &[f64], previous: Option<&[f64]>) -> f64 {
        let mut worst = 0.0f64;
        for i in 0..u.len().min(self.lower.len()) {
            worst = worst.max(self.lower[i] - u[i]).max(u[i] - self.upper[i]);
            if let Some(p) = previous {
                worst = worst.max((u[i] - p[i]).abs() - self.rate[i]);
            }
        }
        for (g, h) in &self.rows {
            worst = worst.max(g.iter().zip(u).map(|(a, b)| a * b).sum::<f64>() - h);
        }
        worst
    }

    /// Whether the exact box solver handles these constraints (no general rows, `m ≤ 4`).
    pub fn is_box(&self) -> bool {
        self.rows.is_empty() && self.lower.len() <= MAX_BOX_INPUTS
    }

    /// Whether input `i`'s side (`upper` or not) can bound a step: a finite bound, or a finite
    /// rate limit (which bounds every step after the first).
    fn bounds_side(&self, i: usize, upper: bool) -> bool {
        let b = if upper { self.upper[i] } else { self.lower[i] };
        b.is_finite() || self.rate[i].is_finite()
    }

    /// `G` (by rows) of the clarabel path: `u_i ≤ ·` for each input whose upper side can bound a
    /// step, `−u_i ≤ ·` likewise for the lower side, then the general rows. Fixed for the
    /// controller; [`InputConstraints::fill_h`] gives each step's `h`.
    #[cfg_attr(not(feature = "clarabel"), allow(dead_code))]
    fn g_matrix(&self) -> Vec<f64> {
        let m = self.lower.len();
        let mut g = Vec::new();
        for (sign, upper) in [(1.0, true), (-1.0, false)] {
            for i in (0..m).filter(|&i| self.bounds_side(i, upper)) {
                let mut row = vec![0.0; m];
                row[i] = sign;
                g.extend(row);
            }
        }
        for (row, _) in &self.rows {
            g.extend_from_slice(row);
        }
        g
    }

    /// `h` of [`InputConstraints::g_matrix`] for a step's box `lower ≤ u ≤ upper` (an infinite
    /// side is a row of `h = +∞`, which the solver treats as no constraint), into `h`.
    #[cfg_attr(not(feature = "clarabel"), allow(dead_code))]
    fn fill_h(&self, lower: &[f64], upper: &[f64], h: &mut Vec<f64>) {
        h.clear();
        for (sign, up) in [(1.0, true), (-1.0, false)] {
            for i in (0..lower.len()).filter(|&i| self.bounds_side(i, up)) {
                h.push(sign * if up { upper[i] } else { lower[i] });
            }
        }
        h.extend(self.rows.iter().map(|(_, v)| *v));
    }
}

/// What [`Constrained`] does when the constrained solve fails (infeasible data, a solver that
/// stops without a solution).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Fallback {
    /// Output the last command that met the constraints (the error when there is none yet).
    #[default]
    HoldLast,
    /// Fail the step with the error.
    Error,
}

/// How the last step of a [`Constrained`] controller went.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ConstrainedStatus {
    /// No step yet.
    Idle,
    /// The unconstrained command met the constraints.
    Inside,
    /// The constrained optimum replaced it.
    Constrained,
    /// The solve failed and the last feasible command was held.
    Held,
}

/// A controller whose command is the constrained least-squares optimum
/// `min ‖W A (u − u*)‖²` over the constraints, where `u*` is the wrapped controller's command and
/// `A` its design matrix ([`crate::Controller::design_matrix`]): since `u*` solves `A u = b` in
/// the least-squares sense, this is `min ‖W (A u − b)‖²`, the problem the LABC design poses, with
/// the constraints. `W` weighs the rows (one weight per state, 1 by default). Box bounds and rate
/// limits on up to 4 inputs use the exact [`solve_box`]; general rows use one [`ClarabelLsq`],
/// built once. A failed solve follows the [`Fallback`]; the caller sees [`Constrained::status`].
/// A controller with no design matrix has its command clipped to the bounds instead (and general
/// rows are refused).
pub struct Constrained<C> {
    inner: C,
    constraints: InputConstraints,
    weights: Vec<f64>,
    fallback: Fallback,
    #[cfg(feature = "clarabel")]
    clarabel: Option<ClarabelLsq>,
    /// The last command output, when `has_last`.
    last: Vec<f64>,
    has_last: bool,
    status: ConstrainedStatus,
    // Buffers, sized when built so that a box-constrained step allocates nothing.
    a: Vec<f64>,
    /// The weighted rows and `b` of the clarabel path.
    #[cfg_attr(not(feature = "clarabel"), allow(dead_code))]
    rows_a: Vec<f64>,
    #[cfg_attr(not(feature = "clarabel"), allow(dead_code))]
    scratch: Vec<f64>,
    u: Vec<f64>,
    out: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// `h` of the clarabel path.
    #[cfg_attr(not(feature = "clarabel"), allow(dead_code))]
    h: Vec<f64>,
}

impl<C: fmt::Debug> fmt::Debug for Constrained<C> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Constrained")
            .field("inner", &self.inner)
            .field("constraints", &self.constraints)
            .field("status", &self.status)
            .finish()
    }
}

impl<C: crate::Controller> Constrained<C> {
    /// Wraps `inner` with `constraints` (checked for its inputs) and the fallback.
    ///
    /// # Errors
    /// [`ConstraintError`] for an inconsistent specification (wrong lengths, NaN, `lower > upper`,
    /// a rate limit that is not positive, an empty set).
    pub fn new(
        inner: C,
        constraints: InputConstraints,
        fallback: Fallback,
    ) -> Result<Self, ConstraintError> {
        let m = inner.input_names().len();
        let nx = inner.state_names().len();
        constraints.check(m)?;
        #[cfg(feature = "clarabel")]
        let clarabel = if constraints.is_box() {
            None
        } else {
            Some(ClarabelLsq::new(m, &constraints.g_matrix())?)
        };
        Ok(Constrained {
            inner,
            constraints,
            weights: vec![1.0; nx],
            fallback,
            #[cfg(feature = "clarabel")]
            clarabel,
            last: vec![0.0; m],
            has_last: false,
            status: ConstrainedStatus::Idle,
            a: vec![0.0; nx * m],
            rows_a: Vec::with_capacity(nx * m),
            scratch: Vec::with_capacity(nx),
            u: vec![0.0; m],
            out: vec![0.0; m],
            lo: vec![0.0; m],
            hi: vec![0.0; m],
            h: Vec::new(),
        })
    }

    /// Weighs the design rows (one weight per state of the controller's model, each ≥ 0).
    ///
    /// # Errors
    /// [`ConstraintError`] for a wrong length or a negative or NaN weight.
    pub fn with_weights(mut self, weights: &[f64]) -> Result<Self, ConstraintError> {
        if weights.len() != self.weights.len() {
            return Err(ConstraintError::Dimension {
                what: "weights",
                len: weights.len(),
                expected: self.weights.len(),
            });
        }
        if let Some(i) = weights.iter().position(|w| !(*w >= 0.0 && w.is_finite())) {
            return Err(ConstraintError::NotANumber {
                what: "weights",
                index: i,
            });
        }
        self.weights = weights.to_vec();
        Ok(self)
    }

    /// How the last step went.
    pub fn status(&self) -> ConstrainedStatus {
        self.status
    }

    /// The wrapped controller.
    pub fn inner(&self) -> &C {
        &self.inner
    }

    /// The constraints.
    pub fn constraints(&self) -> &InputConstraints {
        &self.constraints
    }

    /// The bounds of this step into `lo`, `hi`: the box, narrowed by the rate limits around the
    /// last command.
    fn step_box(&mut self) {
        let c = &self.constraints;
        self.lo.copy_from_slice(&c.lower);
        self.hi.copy_from_slice(&c.upper);
        if self.has_last {
            for i in 0..c.lower.len() {
                if c.rate[i].is_finite() {
                    self.lo[i] = self.lo[i].max(self.last[i] - c.rate[i]);
                    self.hi[i] = self.hi[i].min(self.last[i] + c.rate[i]);
                }
            }
        }
    }

    /// The constrained command for the unconstrained `self.u` at `state`, into `self.out`.
    /// Allocation-free on the box path.
    fn constrain(&mut self, state: &[f64]) -> Result<(), ConstraintError> {
        let m = self.u.len();
        self.step_box();
        // The bounds were checked when built; only the rate limits can empty the box.
        if (0..m).any(|i| self.lo[i] > self.hi[i]) {
            return Err(ConstraintError::Infeasible);
        }
        // Within the bounds of this step (rate limits included) and every row.
        let inside = (0..m).all(|i| self.u[i] >= self.lo[i] && self.u[i] <= self.hi[i])
            && (self.constraints.rows.is_empty() || {
                let last = self.has_last.then_some(&self.last[..]);
                self.constraints.violation(&self.u, last) <= 0.0
            });
        if inside {
            self.status = ConstrainedStatus::Inside;
            self.out.copy_from_slice(&self.u);
            return Ok(());
        }
        self.status = ConstrainedStatus::Constrained;
        let clip = |out: &mut [f64], u: &[f64], lo: &[f64], hi: &[f64]| {
            for i in 0..out.len() {
                out[i] = u[i].clamp(lo[i], hi[i]);
            }
        };
        if !self.inner.design_matrix(state, &mut self.a) {
            if !self.constraints.rows.is_empty() {
                return Err(ConstraintError::NotSolved(
                    "the controller has no design matrix for general constraints",
                ));
            }
            clip(&mut self.out, &self.u, &self.lo, &self.hi);
            return Ok(());
        }
        let nx = self.weights.len();
        #[cfg(feature = "clarabel")]
        let box_path = self.clarabel.is_none();
        #[cfg(not(feature = "clarabel"))]
        let box_path = true;
        if box_path && m <= MAX_BOX_INPUTS {
            // The normal equations straight from A: H = Aᵀ W² A and c = H u* (b = A u*), any
            // number of rows, on the stack.
            fn go<const N: usize>(
                a: &[f64],
                w: &[f64],
                u: &[f64],
                lo: &[f64],
                hi: &[f64],
                out: &mut [f64],
            ) -> bool {
                let mut h = [[0.0; N]; N];
                let mut finite = true;
                for (row, &w) in a.chunks_exact(N).zip(w) {
                    let w2 = w * w;
                    for i in 0..N {
                        finite &= row[i].is_finite();
                        let wi = w2 * row[i];
                        for j in 0..N {
                            h[i][j] += wi * row[j];
                        }
                    }
                }
                if !finite {
                    return false;
                }
                let mut c = [0.0; N];
                for i in 0..N {
                    for j in 0..N {
                        c[i] += h[i][j] * u[j];
                    }
                }
                out.copy_from_slice(&solve_box_normal(&h, &c, lo, hi, Some(u)));
                true
            }
            let a = &self.a[..nx * m];
            let (w, u, lo, hi) = (&self.weights[..], &self.u[..], &self.lo[..], &self.hi[..]);
            let ok = match m {
                1 => go::<1>(a, w, u, lo, hi, &mut self.out),
                2 => go::<2>(a, w, u, lo, hi, &mut self.out),
                3 => go::<3>(a, w, u, lo, hi, &mut self.out),
                _ => go::<4>(a, w, u, lo, hi, &mut self.out),
            };
            if !ok {
                return Err(ConstraintError::NotANumber {
                    what: "A",
                    index: 0,
                });
            }
            return Ok(());
        }
        #[cfg(feature = "clarabel")]
        if let Some(solver) = &mut self.clarabel {
            // The weighted rows that the inputs reach, and b = A u*.
            self.rows_a.clear();
            self.scratch.clear();
            for r in 0..nx {
                let row = &self.a[r * m..(r + 1) * m];
                let w = self.weights[r];
                if w == 0.0 || row.iter().all(|v| *v == 0.0) {
                    continue;
                }
                self.rows_a.extend(row.iter().map(|v| w * v));
                self.scratch
                    .push(row.iter().zip(&self.u).map(|(a, b)| w * a * b).sum::<f64>());
            }
            if self.scratch.is_empty() {
                clip(&mut self.out, &self.u, &self.lo, &self.hi);
                return Ok(());
            }
            self.constraints.fill_h(&self.lo, &self.hi, &mut self.h);
            let (v, _) = solver.solve(&self.rows_a, &self.scratch, &[], &self.h)?;
            // Within the solver's tolerance of the bounds: onto them.
            clip(&mut self.out, v, &self.lo, &self.hi);
            return Ok(());
        }
        // More inputs than the exact solver takes, and no clarabel: the clip.
        clip(&mut self.out, &self.u, &self.lo, &self.hi);
        Ok(())
    }
}

impl<C: crate::Controller> crate::Controller for Constrained<C> {
    fn state_names(&self) -> &'static [&'static str] {
        self.inner.state_names()
    }
    fn input_names(&self) -> &'static [&'static str] {
        self.inner.input_names()
    }
    fn tracked_names(&self) -> &'static [&'static str] {
        self.inner.tracked_names()
    }
    fn period(&self) -> f64 {
        self.inner.period()
    }
    fn reset(&mut self) {
        self.inner.reset();
        self.has_last = false;
        self.status = ConstrainedStatus::Idle;
    }
    fn applied(&mut self, applied: &[f64]) {
        self.inner.applied(applied);
    }
    fn design_matrix(&self, state: &[f64], a: &mut [f64]) -> bool {
        self.inner.design_matrix(state, a)
    }
    fn decided_names(&self) -> &'static [&'static str] {
        self.inner.decided_names()
    }
    fn clamped(&self) -> bool {
        self.inner.clamped()
    }
    fn preview(&self) -> usize {
        self.inner.preview()
    }
    fn set_reference_bounds(
        &mut self,
        lower: &[f64],
        upper: &[f64],
    ) -> Result<(), crate::DesignError> {
        self.inner.set_reference_bounds(lower, upper)
    }
    /// The wrapped controller's step, then the constrained optimum.
    ///
    /// # Errors
    /// The wrapped controller's errors; with [`Fallback::Error`] (or no feasible command yet), a
    /// failed constrained solve as [`crate::ControlError::Constraint`].
    fn step(
        &mut self,
        input: &crate::StepInput<'_>,
        command: &mut [f64],
    ) -> Result<(), crate::ControlError> {
        self.inner.step(input, &mut self.u)?;
        match self.constrain(input.state) {
            Ok(()) => {
                command.copy_from_slice(&self.out);
                self.last.copy_from_slice(&self.out);
                self.has_last = true;
                Ok(())
            }
            Err(e) => match self.fallback {
                Fallback::HoldLast if self.has_last => {
                    command.copy_from_slice(&self.last);
                    self.status = ConstrainedStatus::Held;
                    Ok(())
                }
                _ => Err(crate::ControlError::Constraint(e)),
            },
        }
    }
}

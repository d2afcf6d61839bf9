//! The part of a standalone controller's runtime that the labc runtime crate does with its
//! dependencies (nalgebra's SVD and LU): the minimum-norm least-squares solve, the numeric
//! fallback, the step error, and `Option`/`Result` under the names generated code uses. Written
//! against `core` alone; `labc emit` copies it after the portable runtime functions, with `f32`
//! for `f64` where asked. Every index is into a fixed-size array within its constant bounds.

// Index loops over small fixed-size arrays read as the algebra they implement.
#![allow(clippy::needless_range_loop)]

pub use core::option::Option;
pub use core::result::Result;

/// Smallest magnitude a pivot (`a` of `a·s = b`, a determinant, `c` of a polar pair) may have.
pub const PIVOT_EPS: f64 = 1e-12;

/// Relative rank tolerance of [`least_squares`]: singular values below it times the largest
/// are treated as zero.
pub const LEAST_SQUARES_RANK_TOLERANCE: f64 = 1e-10;

/// Relative residual tolerance of [`levenberg_marquardt`].
pub const SOLVE_TOLERANCE: f64 = 1e-12;

/// Why a control step produced no command. The controller's memory is unchanged.
#[derive(Clone, Debug, PartialEq)]
pub enum StepError {
    /// An input to the step is not finite.
    NonFinite {
        /// What kind of input (`"state"`, `"reference"`, …).
        what: &'static str,
        /// Its name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A pivot of the row's closed form vanished at this state.
    Singular {
        /// The row, as `der(state)`.
        row: &'static str,
    },
    /// The row's function has no inverse at this value.
    OutOfRange {
        /// The row, as `der(state)`.
        row: &'static str,
    },
    /// The numeric solve of the row's block did not converge.
    NoConvergence {
        /// The block's first row, as `der(state)`.
        row: &'static str,
    },
    /// The command came out not finite.
    NonFiniteCommand {
        /// The input.
        input: &'static str,
    },
}

impl core::fmt::Display for StepError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            StepError::NonFinite { what, name, value } => write!(f, "{what} `{name}` is {value}"),
            StepError::Singular { row } => write!(
                f,
                "row `{row}` is singular at this state (its pivot is zero)"
            ),
            StepError::OutOfRange { row } => write!(
                f,
                "row `{row}` has no exact solution at this state (outside its function's range)"
            ),
            StepError::NoConvergence { row } => write!(
                f,
                "the numeric solve of the block of row `{row}` did not converge"
            ),
            StepError::NonFiniteCommand { input } => {
                write!(f, "the command for `{input}` is not finite")
            }
        }
    }
}

/// The minimum-norm least-squares solution `z = A⁺ b` by a one-sided Jacobi SVD of `A`
/// (columns rotated until orthogonal, `A V = U Σ`), singular values below
/// [`LEAST_SQUARES_RANK_TOLERANCE`] times the largest treated as zero. `None` when an entry is
/// not finite or `A` is zero.
pub fn least_squares<const R: usize, const C: usize>(
    a: [[f64; C]; R],
    b: [f64; R],
) -> Option<[f64; C]> {
    if a.iter().flatten().chain(b.iter()).any(|v| !v.is_finite()) {
        return None;
    }
    let mut w = a;
    let mut v = [[0.0; C]; C];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _sweep in 0..60 {
        let mut rotated = false;
        for p in 0..C {
            for q in p + 1..C {
                let (mut alpha, mut beta, mut gamma) = (0.0, 0.0, 0.0);
                for row in &w {
                    alpha += row[p] * row[p];
                    beta += row[q] * row[q];
                    gamma += row[p] * row[q];
                }
                if gamma == 0.0 || gamma.abs() <= f64::EPSILON * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                let t = if zeta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                for row in w.iter_mut() {
                    let (x, y) = (row[p], row[q]);
                    row[p] = c * x - s * y;
                    row[q] = s * x + c * y;
                }
                for row in v.iter_mut() {
                    let (x, y) = (row[p], row[q]);
                    row[p] = c * x - s * y;
                    row[q] = s * x + c * y;
                }
            }
        }
        if !rotated {
            break;
        }
    }
    // Column j of W is σ_j u_j: z = Σ_j v_j (w_jᵀ b) / σ_j² over the kept σ_j.
    let mut sigma2 = [0.0; C];
    for (j, s) in sigma2.iter_mut().enumerate() {
        *s = w.iter().map(|row| row[j] * row[j]).sum();
    }
    let largest = sigma2.iter().fold(0.0f64, |m, s| m.max(*s));
    if largest <= 0.0 {
        return None;
    }
    let cut = LEAST_SQUARES_RANK_TOLERANCE * LEAST_SQUARES_RANK_TOLERANCE * largest;
    let mut z = [0.0; C];
    for j in 0..C {
        if sigma2[j] <= cut {
            continue;
        }
        let mut wb = 0.0;
        for (row, bi) in w.iter().zip(b.iter()) {
            wb += row[j] * bi;
        }
        let scale = wb / sigma2[j];
        for (zi, vrow) in z.iter_mut().zip(v.iter()) {
            *zi += vrow[j] * scale;
        }
    }
    z.iter().all(|x| x.is_finite()).then_some(z)
}

/// Iteration limits and tolerances of [`levenberg_marquardt`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveOptions {
    /// At most this many Jacobian evaluations.
    pub max_iterations: usize,
    /// Converged when `max |r_i| ≤ tolerance · (1 + max |r_i(z0)|)`.
    pub tolerance: f64,
}

impl SolveOptions {
    /// 60 iterations, relative tolerance [`SOLVE_TOLERANCE`].
    pub const DEFAULT: SolveOptions = SolveOptions {
        max_iterations: 60,
        tolerance: SOLVE_TOLERANCE,
    };
}

/// Why the iteration stopped without a solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SolveFailure {
    /// The iteration limit was reached.
    NoConvergence,
    /// A residual or Jacobian entry was not finite.
    NonFinite,
}

fn max_abs<const N: usize>(r: &[f64; N]) -> f64 {
    r.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

/// `x` solving `a x = b` by Gaussian elimination with partial pivoting; `None` when singular.
fn solve_linear<const N: usize>(mut a: [[f64; N]; N], mut b: [f64; N]) -> Option<[f64; N]> {
    for k in 0..N {
        let mut p = k;
        for i in k + 1..N {
            if a[i][k].abs() > a[p][k].abs() {
                p = i;
            }
        }
        if a[p][k] == 0.0 || !a[p][k].is_finite() {
            return None;
        }
        a.swap(k, p);
        b.swap(k, p);
        for i in k + 1..N {
            let f = a[i][k] / a[k][k];
            for j in k..N {
                a[i][j] -= f * a[k][j];
            }
            b[i] -= f * b[k];
        }
    }
    let mut x = [0.0; N];
    for k in (0..N).rev() {
        let mut s = b[k];
        for j in k + 1..N {
            s -= a[k][j] * x[j];
        }
        x[k] = s / a[k][k];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The point a [`levenberg_marquardt_best`] iteration ended at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solved<const N: usize> {
    /// The point with the smallest residual found.
    pub z: [f64; N],
    /// Whether `z` meets the tolerance; otherwise it is the least-squares best reached.
    pub converged: bool,
    /// `max |r_i|` at `z`.
    pub residual: f64,
}

/// Solves `r(z) = 0` for `N` unknowns from `z0`; `f` returns the residuals and the Jacobian
/// `J[i][j] = ∂r_i/∂z_j`. See [`levenberg_marquardt_best`].
///
/// # Errors
/// [`SolveFailure`] when the tolerance is not met within the iteration limit or a value is not
/// finite.
pub fn levenberg_marquardt<const N: usize>(
    z0: [f64; N],
    f: impl Fn(&[f64; N]) -> ([f64; N], [[f64; N]; N]),
    opts: SolveOptions,
) -> Result<[f64; N], SolveFailure> {
    let s = levenberg_marquardt_best(z0, f, opts)?;
    if s.converged {
        Ok(s.z)
    } else {
        Err(SolveFailure::NoConvergence)
    }
}

/// Newton steps [`levenberg_marquardt_best`] takes past its tolerance while they still reduce
/// the residual: the tolerance is relative to the residual at the start, and a far start would
/// otherwise leave an answer accurate only to that.
pub const POLISH: usize = 2;

/// The relative size of the nudge [`levenberg_marquardt_best`] takes off a point where the
/// residuals' gradient vanishes although they do not.
pub const NUDGE: f64 = 0.1;

/// Each iteration solves `(JᵀJ + λ s I) δ = −Jᵀ r` (`s` the largest diagonal entry of `JᵀJ`,
/// floored), accepts the step when the residual shrinks (then `λ /= 3`) and otherwise raises `λ`
/// fourfold; a square nonsingular `J` makes it Newton's method near the solution, a
/// rank-deficient one takes the minimum-norm step. Where the tolerance is not
/// met, the point of smallest residual reached is returned with `converged` false (the
/// least-squares best). A point no damped step leaves short of the tolerance (where the
/// gradient `Jᵀ r` vanishes although `r` does not) is left by nudging one unknown at a time by
/// `±NUDGE (1 + |z_k|)` to the first point of smaller residual.
///
/// # Errors
/// [`SolveFailure::NonFinite`] when a value at `z0` is not finite.
pub fn levenberg_marquardt_best<const N: usize>(
    z0: [f64; N],
    f: impl Fn(&[f64; N]) -> ([f64; N], [[f64; N]; N]),
    opts: SolveOptions,
) -> Result<Solved<N>, SolveFailure> {
    let finite = |r: &[f64; N], j: &[[f64; N]; N]| {
        r.iter().all(|v| v.is_finite()) && j.iter().flatten().all(|v| v.is_finite())
    };
    let mut z = z0;
    let (mut r, mut j) = f(&z);
    if !finite(&r, &j) {
        return Err(SolveFailure::NonFinite);
    }
    let tol = opts.tolerance * (1.0 + max_abs(&r));
    let mut lambda = 1e-3;
    // Past the tolerance (which is relative to the start's residual, so loose after a far
    // start), up to POLISH more steps, one trial each, while they still reduce the residual.
    let mut polished = 0;
    for _ in 0..opts.max_iterations {
        let met = max_abs(&r) <= tol;
        if met {
            if polished == POLISH || max_abs(&r) == 0.0 {
                break;
            }
            polished += 1;
        }
        let mut jtj = [[0.0; N]; N];
        let mut g = [0.0; N];
        for (row, ri) in j.iter().zip(r.iter()) {
            for a in 0..N {
                g[a] += row[a] * ri;
                for b in 0..N {
                    jtj[a][b] += row[a] * row[b];
                }
            }
        }
        // One damping for every unknown, relative to the largest curvature: the step is the
        // smallest one in the Euclidean norm.
        let mut scale = 1e-12;
        for (k, row) in jtj.iter().enumerate() {
            if row[k] > scale {
                scale = row[k];
            }
        }
        let mut accepted = false;
        for _ in 0..if met { 1 } else { 8 } {
            let mut a = jtj;
            for k in 0..N {
                a[k][k] += lambda * scale;
            }
            let mut rhs = g;
            for v in rhs.iter_mut() {
                *v = -*v;
            }
            let Some(delta) = solve_linear(a, rhs) else {
                lambda *= 4.0;
                continue;
            };
            let mut trial = z;
            for (t, d) in trial.iter_mut().zip(delta.iter()) {
                *t += d;
            }
            let (rt, jt) = f(&trial);
            if finite(&rt, &jt) && max_abs(&rt) < max_abs(&r) {
                z = trial;
                r = rt;
                j = jt;
                lambda = (lambda / 3.0).max(1e-12);
                accepted = true;
                break;
            }
            lambda *= 4.0;
        }
        // No damped step reduces the residual short of the tolerance (the residuals' gradient
        // vanishes although they do not, or the largest residual's does): each unknown in turn
        // is nudged by ±NUDGE (1 + |z_k|), and the iteration goes on from the first point with
        // a smaller residual.
        if !accepted && !met {
            'nudge: for k in 0..N {
                for sign in [1.0, -1.0] {
                    let mut trial = z;
                    trial[k] += sign * NUDGE * (1.0 + z[k].abs());
                    let (rt, jt) = f(&trial);
                    if finite(&rt, &jt) && max_abs(&rt) < max_abs(&r) {
                        z = trial;
                        r = rt;
                        j = jt;
                        lambda = 1e-3;
                        accepted = true;
                        break 'nudge;
                    }
                }
            }
        }
        if !accepted {
            break;
        }
    }
    Ok(Solved {
        z,
        converged: max_abs(&r) <= tol,
        residual: max_abs(&r),
    })
}

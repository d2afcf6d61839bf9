//! The numeric solves of blocks no closed form covers: the minimum-norm least squares `A⁺ b` by a
//! one-sided Jacobi SVD, and Levenberg–Marquardt on a block's residuals and Jacobian.

// Index loops over small fixed-size arrays read as the algebra they implement.
#![allow(clippy::needless_range_loop)]

use super::Real;

/// The minimum-norm least-squares solution `z = A⁺ b` by a one-sided Jacobi SVD of `A`
/// (columns rotated until orthogonal, `A V = U Σ`), singular values below
/// [`Real::LEAST_SQUARES_RANK_TOLERANCE`] times the largest treated as zero. `None` when an entry is
/// not finite or `A` is zero.
pub fn least_squares<T: Real, const R: usize, const C: usize>(
    a: [[T; C]; R],
    b: [T; R],
) -> Option<[T; C]> {
    if a.iter().flatten().chain(b.iter()).any(|v| !v.is_finite()) {
        return None;
    }
    let mut w = a;
    let mut v = [[T::ZERO; C]; C];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = T::ONE;
    }
    for _sweep in 0..60 {
        let mut rotated = false;
        for p in 0..C {
            for q in p + 1..C {
                let (mut alpha, mut beta, mut gamma) = (T::ZERO, T::ZERO, T::ZERO);
                for row in &w {
                    alpha += row[p] * row[p];
                    beta += row[q] * row[q];
                    gamma += row[p] * row[q];
                }
                if gamma == T::ZERO || gamma.abs() <= T::EPSILON * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (T::lit(2.0) * gamma);
                let t = zeta.signum() / (zeta.abs() + (T::ONE + zeta * zeta).sqrt());
                let t = if zeta == T::ZERO { T::ONE } else { t };
                let c = T::ONE / (T::ONE + t * t).sqrt();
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
    let mut sigma2 = [T::ZERO; C];
    for (j, s) in sigma2.iter_mut().enumerate() {
        let mut sum = T::ZERO;
        for row in &w {
            sum += row[j] * row[j];
        }
        *s = sum;
    }
    let largest = sigma2.iter().fold(T::ZERO, |m, s| m.max(*s));
    if largest <= T::ZERO {
        return None;
    }
    let cut = T::LEAST_SQUARES_RANK_TOLERANCE * T::LEAST_SQUARES_RANK_TOLERANCE * largest;
    let mut z = [T::ZERO; C];
    for j in 0..C {
        if sigma2[j] <= cut {
            continue;
        }
        let mut wb = T::ZERO;
        for (row, bi) in w.iter().zip(b.iter()) {
            wb += row[j] * *bi;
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
pub struct SolveOptions<R = f64> {
    /// At most this many Jacobian evaluations.
    pub max_iterations: usize,
    /// Converged when `max |r_i| ≤ tolerance · (1 + max |r_i(z0)|)`.
    pub tolerance: R,
}

impl<R: Real> SolveOptions<R> {
    /// 60 iterations, relative tolerance [`Real::SOLVE_TOLERANCE`].
    pub const DEFAULT: SolveOptions<R> = SolveOptions {
        max_iterations: 60,
        tolerance: R::SOLVE_TOLERANCE,
    };
}

/// Why the iteration stopped without a solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SolveFailure {
    /// The iteration limit was reached; the smallest residual found.
    NoConvergence {
        /// `max |r_i|` at the best point found.
        residual: f64,
    },
    /// A residual or Jacobian entry was not finite.
    NonFinite,
}

fn max_abs<R: Real, const N: usize>(r: &[R; N]) -> R {
    r.iter().fold(R::ZERO, |m, v| m.max(v.abs()))
}

/// `x` solving `a x = b` by Gaussian elimination with partial pivoting; `None` when singular.
fn solve_linear<R: Real, const N: usize>(mut a: [[R; N]; N], mut b: [R; N]) -> Option<[R; N]> {
    for k in 0..N {
        let mut p = k;
        for i in k + 1..N {
            if a[i][k].abs() > a[p][k].abs() {
                p = i;
            }
        }
        if a[p][k] == R::ZERO || !a[p][k].is_finite() {
            return None;
        }
        a.swap(k, p);
        b.swap(k, p);
        for i in k + 1..N {
            let f = a[i][k] / a[k][k];
            for j in k..N {
                let akj = a[k][j];
                a[i][j] -= f * akj;
            }
            let bk = b[k];
            b[i] -= f * bk;
        }
    }
    let mut x = [R::ZERO; N];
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
pub struct Solved<R, const N: usize> {
    /// The point with the smallest residual found.
    pub z: [R; N],
    /// Whether `z` meets the tolerance; otherwise it is the least-squares best reached.
    pub converged: bool,
    /// `max |r_i|` at `z`.
    pub residual: R,
}

/// Solves `r(z) = 0` for `N` unknowns from `z0`; `f` returns the residuals and the Jacobian
/// `J[i][j] = ∂r_i/∂z_j`. See [`levenberg_marquardt_best`].
///
/// # Errors
/// [`SolveFailure`] when the tolerance is not met within the iteration limit or a value is not
/// finite.
pub fn levenberg_marquardt<R: Real, const N: usize>(
    z0: [R; N],
    f: impl Fn(&[R; N]) -> ([R; N], [[R; N]; N]),
    opts: SolveOptions<R>,
) -> Result<[R; N], SolveFailure> {
    let s = levenberg_marquardt_best(z0, f, opts)?;
    if s.converged {
        Ok(s.z)
    } else {
        Err(SolveFailure::NoConvergence {
            residual: s.residual.to_f64(),
        })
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
pub fn levenberg_marquardt_best<R: Real, const N: usize>(
    z0: [R; N],
    f: impl Fn(&[R; N]) -> ([R; N], [[R; N]; N]),
    opts: SolveOptions<R>,
) -> Result<Solved<R, N>, SolveFailure> {
    let finite = |r: &[R; N], j: &[[R; N]; N]| {
        r.iter().all(|v| v.is_finite()) && j.iter().flatten().all(|v| v.is_finite())
    };
    let mut z = z0;
    let (mut r, mut j) = f(&z);
    if !finite(&r, &j) {
        return Err(SolveFailure::NonFinite);
    }
    let tol = opts.tolerance * (R::ONE + max_abs(&r));
    let mut lambda = R::lit(1e-3);
    // Past the tolerance (which is relative to the start's residual, so loose after a far
    // start), up to POLISH more steps, one trial each, while they still reduce the residual.
    let mut polished = 0;
    for _ in 0..opts.max_iterations {
        let met = max_abs(&r) <= tol;
        if met {
            if polished == POLISH || max_abs(&r) == R::ZERO {
                break;
            }
            polished += 1;
        }
        let mut jtj = [[R::ZERO; N]; N];
        let mut g = [R::ZERO; N];
        for (row, &ri) in j.iter().zip(r.iter()) {
            for a in 0..N {
                g[a] += row[a] * ri;
                for b in 0..N {
                    jtj[a][b] += row[a] * row[b];
                }
            }
        }
        // One damping for every unknown, relative to the largest curvature: the step is the
        // smallest one in the Euclidean norm.
        let mut scale = R::lit(1e-12);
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
                lambda *= R::lit(4.0);
                continue;
            };
            let mut trial = z;
            for (t, &d) in trial.iter_mut().zip(delta.iter()) {
                *t += d;
            }
            let (rt, jt) = f(&trial);
            if finite(&rt, &jt) && max_abs(&rt) < max_abs(&r) {
                z = trial;
                r = rt;
                j = jt;
                lambda = (lambda / R::lit(3.0)).max(R::lit(1e-12));
                accepted = true;
                break;
            }
            lambda *= R::lit(4.0);
        }
        // No damped step reduces the residual short of the tolerance (the residuals' gradient
        // vanishes although they do not, or the largest residual's does): each unknown in turn
        // is nudged by ±NUDGE (1 + |z_k|), and the iteration goes on from the first point with
        // a smaller residual.
        if !accepted && !met {
            'nudge: for k in 0..N {
                for sign in [R::ONE, -R::ONE] {
                    let mut trial = z;
                    trial[k] += sign * R::lit(NUDGE) * (R::ONE + z[k].abs());
                    let (rt, jt) = f(&trial);
                    if finite(&rt, &jt) && max_abs(&rt) < max_abs(&r) {
                        z = trial;
                        r = rt;
                        j = jt;
                        lambda = R::lit(1e-3);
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

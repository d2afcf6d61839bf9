//! The numeric fallback for a block no closed-form pattern solves: a damped Gauss–Newton
//! (Levenberg–Marquardt) iteration on the block's residuals with their symbolic Jacobian, in
//! fixed sizes (no allocation).

use nalgebra::{Const, DimMin, SMatrix, SVector, ToTypenum};

/// Iteration limits and tolerances of [`levenberg_marquardt`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveOptions {
    /// At most this many Jacobian evaluations.
    pub max_iterations: usize,
    /// Converged when `max |r_i| ≤ tolerance · (1 + max |r_i(z0)|)`.
    pub tolerance: f64,
}

impl SolveOptions {
    /// 60 iterations, relative tolerance 1e-12.
    pub const DEFAULT: SolveOptions = SolveOptions {
        max_iterations: 60,
        tolerance: 1e-12,
    };
}

/// Why the iteration stopped without a solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SolveFailure {
    /// The iteration limit was reached; the smallest residual norm found.
    NoConvergence {
        /// `max |r_i|` at the best point found.
        residual: f64,
    },
    /// A residual or Jacobian entry was not finite.
    NonFinite,
}

/// The largest system [`least_squares`] solves: rows and unknowns each at most this.
pub const MAX_LEAST_SQUARES: usize = 6;
const _: () = assert!(MAX_LEAST_SQUARES == crate::portable::MAX_BLOCK_UNKNOWNS);

/// Relative rank tolerance of [`least_squares`]: singular values below it times the largest are
/// treated as zero.
pub const LEAST_SQUARES_RANK_TOLERANCE: f64 = 1e-10;

/// The minimum-norm least-squares solution `u = A⁺ b` of a non-square (or square) system with at
/// most [`MAX_LEAST_SQUARES`] rows and unknowns, by an SVD of fixed size (the system padded with
/// zeros), singular values below [`LEAST_SQUARES_RANK_TOLERANCE`] times the largest treated as
/// zero. `None` when an entry is not finite or `A` is zero.
///
/// # Panics
/// When `R` or `C` exceeds [`MAX_LEAST_SQUARES`] (generated code never asks for more).
pub fn least_squares<const R: usize, const C: usize>(
    a: [[f64; C]; R],
    b: [f64; R],
) -> Option<[f64; C]> {
    let mut out = [0.0; C];
    least_squares_slices(a.as_flattened(), R, C, &b, &mut out).then_some(out)
}

/// [`least_squares`] on slices: `a` row-major `rows × cols`, the solution written to `out`;
/// false when there is none. No allocation.
///
/// # Panics
/// When a size exceeds [`MAX_LEAST_SQUARES`] or a slice's length does not match.
pub fn least_squares_slices(
    a: &[f64],
    rows: usize,
    cols: usize,
    b: &[f64],
    out: &mut [f64],
) -> bool {
    const M: usize = MAX_LEAST_SQUARES;
    assert!(rows <= M && cols <= M, "least squares of at most {M}×{M}");
    assert!(a.len() == rows * cols && b.len() == rows && out.len() == cols);
    if a.iter().chain(b).any(|v| !v.is_finite()) {
        return false;
    }
    let am = SMatrix::<f64, M, M>::from_fn(|i, j| {
        if i < rows && j < cols {
            a[i * cols + j]
        } else {
            0.0
        }
    });
    let bm = SVector::<f64, M>::from_fn(|i, _| if i < rows { b[i] } else { 0.0 });
    let svd = am.svd(true, true);
    let smax = svd.singular_values.max();
    if smax <= 0.0 {
        return false;
    }
    let Ok(x) = svd.solve(&bm, LEAST_SQUARES_RANK_TOLERANCE * smax) else {
        return false;
    };
    for (o, v) in out.iter_mut().zip(x.iter()) {
        *o = *v;
    }
    out.iter().all(|v| v.is_finite())
}

fn norm<const N: usize>(r: &[f64; N]) -> f64 {
    r.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
}

/// The point a [`levenberg_marquardt_best`] iteration ended at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solved<const N: usize> {
    /// The point with the smallest residual found (every accepted step shrinks it).
    pub z: [f64; N],
    /// Whether `z` meets the tolerance (an exact solution); otherwise it is the least-squares
    /// best the iteration reached.
    pub converged: bool,
    /// `max |r_i|` at `z`.
    pub residual: f64,
}

/// Solves `r(z) = 0` for `N` unknowns from `z0`. `f` returns the residuals and the Jacobian
/// `J[i][j] = ∂r_i/∂z_j` at a point. Each iteration solves `(JᵀJ + λ s I) δ = −Jᵀ r`
/// (`s` the largest diagonal entry of `JᵀJ`, floored at 1e-12), accepts the step when the
/// residual shrinks (then `λ /= 3`, down to 1e-12) and otherwise raises `λ` fourfold; a square
/// nonsingular `J` makes it Newton's method near the solution, and a rank-deficient one takes
/// the minimum-norm (Euclidean) step, with no part along the directions no residual sees.
///
/// # Errors
/// [`SolveFailure`] when the tolerance is not met within the iteration limit (the block has no
/// exact solution near `z0`) or a value is not finite.
pub fn levenberg_marquardt<const N: usize>(
    z0: [f64; N],
    f: impl Fn(&[f64; N]) -> ([f64; N], [[f64; N]; N]),
    opts: SolveOptions,
) -> Result<[f64; N], SolveFailure>
where
    Const<N>: ToTypenum + DimMin<Const<N>, Output = Const<N>>,
{
    let s = levenberg_marquardt_best(z0, f, opts)?;
    if s.converged {
        Ok(s.z)
    } else {
        Err(SolveFailure::NoConvergence {
            residual: s.residual,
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

/// [`levenberg_marquardt`] that also returns where it stopped when it finds no exact solution:
/// the point of smallest residual it reached, its least-squares best, with `converged` false.
/// The damping keeps each step the smallest one (in the Euclidean norm) that reduces the
/// linearised residual, so on a Jacobian singular at the state the step moves only along the
/// directions that change the residuals. A point no damped step leaves short of the tolerance
/// (where the residuals' gradient vanishes although they do not: a maximum or saddle of `|r|²`)
/// is left by nudging one unknown at a time by `±NUDGE (1 + |z_k|)` to the first point of
/// smaller residual; where none is smaller, the point is the least-squares best.
///
/// # Errors
/// [`SolveFailure::NonFinite`] when a residual or Jacobian entry at `z0` is not finite.
pub fn levenberg_marquardt_best<const N: usize>(
    z0: [f64; N],
    f: impl Fn(&[f64; N]) -> ([f64; N], [[f64; N]; N]),
    opts: SolveOptions,
) -> Result<Solved<N>, SolveFailure>
where
    Const<N>: ToTypenum + DimMin<Const<N>, Output = Const<N>>,
{
    let finite = |r: &[f64; N], j: &[[f64; N]; N]| {
        r.iter().all(|v| v.is_finite()) && j.iter().flatten().all(|v| v.is_finite())
    };
    let mut z = z0;
    let (mut r, mut j) = f(&z);
    if !finite(&r, &j) {
        return Err(SolveFailure::NonFinite);
    }
    let tol = opts.tolerance * (1.0 + norm(&r));
    let mut lambda = 1e-3;
    // Past the tolerance (which is relative to the start's residual, so loose after a far
    // start), up to POLISH more steps, one trial each, while they still reduce the residual.
    let mut polished = 0;
    for _ in 0..opts.max_iterations {
        let met = norm(&r) <= tol;
        if met {
            if polished == POLISH || norm(&r) == 0.0 {
                break;
            }
            polished += 1;
        }
        let jm = SMatrix::<f64, N, N>::from_fn(|a, b| j[a][b]);
        let rv = SVector::<f64, N>::from_fn(|a, _| r[a]);
        let jtj = jm.transpose() * jm;
        let g = jm.transpose() * rv;
        // One damping for every unknown, relative to the largest curvature: the step is the
        // smallest one in the Euclidean norm, so on a rank-deficient Jacobian it has no part
        // along the directions that change no residual.
        let scale = (0..N).fold(1e-12_f64, |m, k| m.max(jtj[(k, k)]));
        let mut accepted = false;
        for _ in 0..if met { 1 } else { 8 } {
            let mut a = jtj;
            for k in 0..N {
                a[(k, k)] += lambda * scale;
            }
            let Some(delta) = a.lu().solve(&(-g)) else {
                lambda *= 4.0;
                continue;
            };
            let mut trial = z;
            for (t, d) in trial.iter_mut().zip(delta.iter()) {
                *t += d;
            }
            let (rt, jt) = f(&trial);
            if finite(&rt, &jt) && norm(&rt) < norm(&r) {
                z = trial;
                r = rt;
                j = jt;
                lambda = (lambda / 3.0).max(1e-12);
                accepted = true;
                break;
            }
            lambda *= 4.0;
        }
        // No damped step reduces the residual short of the tolerance: where the residuals'
        // gradient vanishes although they do not (a maximum or a saddle of |r|², as z² = 1
        // from z = 0), or along an unknown whose residual dominates the largest one while its
        // own gradient is zero. Each unknown in turn is nudged by ±NUDGE (1 + |z_k|) and the
        // iteration goes on from the first point with a smaller residual; at a true minimum
        // none is, and the point stays the least-squares best.
        if !accepted && !met {
            'nudge: for k in 0..N {
                for sign in [1.0, -1.0] {
                    let mut trial = z;
                    trial[k] += sign * NUDGE * (1.0 + z[k].abs());
                    let (rt, jt) = f(&trial);
                    if finite(&rt, &jt) && norm(&rt) < norm(&r) {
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
        converged: norm(&r) <= tol,
        residual: norm(&r),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn least_squares_is_the_pseudo_inverse() {
        // Over-actuated: u1 + u2 = 2 → the minimum-norm (1, 1).
        let u = least_squares::<1, 2>([[1.0, 1.0]], [2.0]).unwrap();
        assert!((u[0] - 1.0).abs() < 1e-12 && (u[1] - 1.0).abs() < 1e-12);
        // Over-determined: u = 1, u = 3 → 2.
        let u = least_squares::<2, 1>([[1.0], [1.0]], [1.0, 3.0]).unwrap();
        assert!((u[0] - 2.0).abs() < 1e-12);
        // Rank-deficient 2×2: the minimum-norm solution of u1 + u2 = 4, 2u1 + 2u2 = 8.
        let u = least_squares::<2, 2>([[1.0, 1.0], [2.0, 2.0]], [4.0, 8.0]).unwrap();
        assert!((u[0] - 2.0).abs() < 1e-12 && (u[1] - 2.0).abs() < 1e-12);
        assert_eq!(least_squares::<1, 1>([[0.0]], [1.0]), None);
        assert_eq!(least_squares::<1, 1>([[f64::NAN]], [1.0]), None);
    }

    #[test]
    fn solves_a_nonlinear_pair_and_reports_an_unsolvable_one() {
        // z0 + 0.3 sin z0 = 1.2, z0 z1 = 0.5.
        let f = |z: &[f64; 2]| {
            (
                [z[0] + 0.3 * z[0].sin() - 1.2, z[0] * z[1] - 0.5],
                [[1.0 + 0.3 * z[0].cos(), 0.0], [z[1], z[0]]],
            )
        };
        let z = levenberg_marquardt([0.0, 0.0], f, SolveOptions::DEFAULT).unwrap();
        assert!((z[0] + 0.3 * z[0].sin() - 1.2).abs() < 1e-12);
        assert!((z[0] * z[1] - 0.5).abs() < 1e-12);
        // s² + 1 = 0.5 has no real solution.
        let g = |z: &[f64; 1]| ([z[0] * z[0] + 1.0 - 0.5], [[2.0 * z[0]]]);
        assert!(matches!(
            levenberg_marquardt([0.7], g, SolveOptions::DEFAULT),
            Err(SolveFailure::NoConvergence { .. })
        ));
        let h = |_: &[f64; 1]| ([f64::NAN], [[1.0]]);
        assert_eq!(
            levenberg_marquardt([0.0], h, SolveOptions::DEFAULT),
            Err(SolveFailure::NonFinite)
        );
    }

    #[test]
    fn a_start_where_the_gradient_vanishes_is_left_for_a_solution() {
        // z² = 1 from z = 0: J = 0 there, so no damped step moves; the nudge does, to z = 1.
        let f = |z: &[f64; 1]| ([z[0] * z[0] - 1.0], [[2.0 * z[0]]]);
        let s = levenberg_marquardt_best([0.0], f, SolveOptions::DEFAULT).unwrap();
        assert!(s.converged && (s.z[0] - 1.0).abs() < 1e-12, "{s:?}");
        // cos s = 0.5 and t = 2 from (0, 0): the gradient of the first residual vanishes at
        // s = 0, the second is linear; both are met.
        let g = |z: &[f64; 2]| {
            (
                [z[0].cos() - 0.5, z[1] - 2.0],
                [[-z[0].sin(), 0.0], [0.0, 1.0]],
            )
        };
        let s = levenberg_marquardt_best([0.0, 0.0], g, SolveOptions::DEFAULT).unwrap();
        assert!(s.converged, "{s:?}");
        assert!((s.z[0].cos() - 0.5).abs() < 1e-12, "{s:?}");
        assert!((s.z[1] - 2.0).abs() < 1e-12, "{s:?}");
        // A minimum with no solution (z² + 1 = 0.5 at z = 0) stays the least-squares best.
        let h = |z: &[f64; 1]| ([z[0] * z[0] + 0.5], [[2.0 * z[0]]]);
        let s = levenberg_marquardt_best([0.0], h, SolveOptions::DEFAULT).unwrap();
        assert!(!s.converged && s.z[0] == 0.0, "{s:?}");
    }

    #[test]
    fn a_rank_deficient_block_takes_the_minimum_norm_step_to_a_solution() {
        // Rank 1 everywhere, consistent: z0 + 2 z1 = 3 (twice). From (10, 10) the nearest
        // solution is (10, 10) − 27/5 (1, 2) = (4.6, −0.8), the minimum-norm step.
        let f = |z: &[f64; 2]| {
            let a = z[0] + 2.0 * z[1] - 3.0;
            ([a, 2.0 * a], [[1.0, 2.0], [2.0, 4.0]])
        };
        let s = levenberg_marquardt_best([10.0, 10.0], f, SolveOptions::DEFAULT).unwrap();
        assert!(s.converged, "{s:?}");
        assert!(
            (s.z[0] - 4.6).abs() < 1e-9 && (s.z[1] + 0.8).abs() < 1e-9,
            "{s:?}"
        );
        // Nonlinear, rank 1 everywhere: z0² + z1 = 1 (twice). From (100, −3) the solutions
        // nearest are about 98 away (z0 ≈ 2); the iteration ends within 2 % of that, not
        // thousands away along z1.
        let g = |z: &[f64; 2]| {
            let a = z[0] * z[0] + z[1] - 1.0;
            ([a, 2.0 * a], [[2.0 * z[0], 1.0], [4.0 * z[0], 2.0]])
        };
        let z0 = [100.0, -3.0];
        let s = levenberg_marquardt_best(z0, g, SolveOptions::DEFAULT).unwrap();
        assert!(s.converged, "{s:?}");
        let nearest = (0..=20_000)
            .map(|k| {
                let x = -100.0 + 0.01 * k as f64;
                (x - z0[0]).hypot(1.0 - x * x - z0[1])
            })
            .fold(f64::INFINITY, f64::min);
        let moved = (s.z[0] - z0[0]).hypot(s.z[1] - z0[1]);
        assert!(
            moved <= 1.02 * nearest,
            "moved {moved}, nearest {nearest}: {s:?}"
        );
    }
}

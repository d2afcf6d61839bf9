//! The numeric fallback for a block no closed-form pattern solves: the minimum-norm least
//! squares `A⁺ b` and a damped Gauss–Newton (Levenberg–Marquardt) iteration on the block's
//! residuals with their symbolic Jacobian, in fixed sizes (no allocation). Both are the portable
//! runtime's ([`crate::portable`], written against `core` alone), so the macro's controllers, the
//! interpreter and the standalone files (which copy that text) solve alike, to the bit.

use crate::portable::Real;
pub use crate::portable::{
    least_squares, levenberg_marquardt, levenberg_marquardt_best, SolveFailure, SolveOptions,
    Solved, NUDGE, POLISH,
};

/// The largest system [`least_squares`] solves in generated code and [`least_squares_slices`]
/// solves at all: rows and unknowns each at most this.
pub const MAX_LEAST_SQUARES: usize = 6;
const _: () = assert!(MAX_LEAST_SQUARES == crate::portable::MAX_BLOCK_UNKNOWNS);

/// [`least_squares`] on slices: `a` row-major `rows × cols`, the solution written to `out`;
/// false when there is none. No allocation. The system is padded with zeros to
/// [`MAX_LEAST_SQUARES`] square, which changes no bit of the solution (zero rows add exact zeros
/// to every sum, zero columns are never rotated and their singular values are cut), so it equals
/// `least_squares::<R, rows, cols>`.
///
/// # Panics
/// When a size exceeds [`MAX_LEAST_SQUARES`] or a slice's length does not match.
pub fn least_squares_slices<R: Real>(
    a: &[R],
    rows: usize,
    cols: usize,
    b: &[R],
    out: &mut [R],
) -> bool {
    const M: usize = MAX_LEAST_SQUARES;
    assert!(rows <= M && cols <= M, "least squares of at most {M}×{M}");
    assert!(a.len() == rows * cols && b.len() == rows && out.len() == cols);
    let mut am = [[R::ZERO; M]; M];
    let mut bm = [R::ZERO; M];
    for i in 0..rows {
        am[i][..cols].copy_from_slice(&a[i * cols..(i + 1) * cols]);
        bm[i] = b[i];
    }
    match least_squares::<R, M, M>(am, bm) {
        Some(x) => {
            out.copy_from_slice(&x[..cols]);
            true
        }
        None => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn least_squares_is_the_pseudo_inverse() {
        // Over-actuated: u1 + u2 = 2 → the minimum-norm (1, 1).
        let u = least_squares::<f64, 1, 2>([[1.0, 1.0]], [2.0]).unwrap();
        assert!((u[0] - 1.0).abs() < 1e-12 && (u[1] - 1.0).abs() < 1e-12);
        // Over-determined: u = 1, u = 3 → 2.
        let u = least_squares::<f64, 2, 1>([[1.0], [1.0]], [1.0, 3.0]).unwrap();
        assert!((u[0] - 2.0).abs() < 1e-12);
        // Rank-deficient 2×2: the minimum-norm solution of u1 + u2 = 4, 2u1 + 2u2 = 8.
        let u = least_squares::<f64, 2, 2>([[1.0, 1.0], [2.0, 2.0]], [4.0, 8.0]).unwrap();
        assert!((u[0] - 2.0).abs() < 1e-12 && (u[1] - 2.0).abs() < 1e-12);
        assert_eq!(least_squares::<f64, 1, 1>([[0.0]], [1.0]), None);
        assert_eq!(least_squares::<f64, 1, 1>([[f64::NAN]], [1.0]), None);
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

    /// Padding to the largest size changes no bit: random systems of every size, full rank and
    /// rank-deficient, solved both ways.
    #[test]
    fn the_padded_solve_equals_the_fixed_size_one() {
        let mut seed = 11u64;
        let mut r = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..200 {
            let a23 = [[r(), r(), r()], [r(), r(), r()]];
            let b2 = [r(), r()];
            let mut out = [0.0; 3];
            assert!(least_squares_slices(
                a23.as_flattened(),
                2,
                3,
                &b2,
                &mut out
            ));
            let x = least_squares(a23, b2).unwrap();
            assert_eq!(x.map(f64::to_bits), out.map(f64::to_bits));
            let c = r();
            let a42 = [[1.0, c], [2.0, 2.0 * c], [r(), r() * 0.0], [0.5, 0.5 * c]];
            let b4 = [r(), r(), r(), r()];
            let mut out = [0.0; 2];
            assert!(least_squares_slices(
                a42.as_flattened(),
                4,
                2,
                &b4,
                &mut out
            ));
            let x = least_squares(a42, b4).unwrap();
            assert_eq!(x.map(f64::to_bits), out.map(f64::to_bits));
        }
    }

    /// The Jacobi SVD's least squares is the pseudo-inverse: on random tall systems it meets
    /// the normal equations `Aᵀ (A x − b) = 0`.
    #[test]
    fn least_squares_meets_the_normal_equations() {
        let mut seed = 5u64;
        let mut r = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..200 {
            let a: [[f64; 3]; 5] = core::array::from_fn(|_| [r(), r(), r()]);
            let b: [f64; 5] = core::array::from_fn(|_| r());
            let x = least_squares(a, b).unwrap();
            for j in 0..3 {
                let g: f64 = (0..5)
                    .map(|i| {
                        a[i][j] * (a[i].iter().zip(&x).map(|(p, q)| p * q).sum::<f64>() - b[i])
                    })
                    .sum();
                assert!(g.abs() < 1e-12, "{g}");
            }
        }
    }
}

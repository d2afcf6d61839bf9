//! The exact bounded least-squares search of a block: `min ‖A z − b‖²` over a box on the
//! unknowns, by an active-set search on the normal equations (allocation-free, fixed sizes).

// Index loops over small fixed-size arrays read as the algebra they implement.
#![allow(clippy::needless_range_loop)]

use super::Real;

/// `H = AᵀA` and `c = Aᵀb` of `a` (`b.len() × N`, by rows).
#[inline]
pub fn normal_equations<R: Real, const N: usize>(a: &[R], b: &[R]) -> ([[R; N]; N], [R; N]) {
    let m = N;
    let mut h = [[R::ZERO; N]; N];
    let mut c = [R::ZERO; N];
    for r in 0..b.len() {
        let row = &a[r * m..(r + 1) * m];
        for i in 0..m {
            c[i] += row[i] * b[r];
            for j in 0..m {
                h[i][j] += row[i] * row[j];
            }
        }
    }
    (h, c)
}

/// The active-set search of `solve_box_from` on the normal equations `H u = c`.
pub fn solve_box_normal<R: Real, const N: usize>(
    h: &[[R; N]; N],
    c: &[R; N],
    lower: &[R],
    upper: &[R],
    guess: Option<&[R]>,
) -> [R; N] {
    let m = N;
    // |H_ij| ≤ max H_ii (H is positive semidefinite): the diagonal and c give the scale.
    let mut scale = R::MIN_POSITIVE;
    for i in 0..m {
        scale = scale.max(h[i][i]).max(c[i].abs());
    }
    // The unconstrained solution, clipped: its active bounds are the first guess.
    let u0 = match guess {
        Some(g) => {
            let mut u = [R::ZERO; N];
            u.copy_from_slice(g);
            u
        }
        None => reduced_solve(h, c, &[Bound::Free; N], lower, upper, scale),
    };
    let mut first = [Bound::Free; N];
    for i in 0..m {
        first[i] = if u0[i] < lower[i] {
            Bound::Lower
        } else if u0[i] > upper[i] {
            Bound::Upper
        } else {
            Bound::Free
        };
    }
    if let Some(u) = kkt_point(h, c, &first, lower, upper, scale) {
        return u;
    }
    // Every other assignment, fewest active bounds first.
    let total = 3usize.pow(m as u32);
    for active in 0..=m {
        for code in 0..total {
            let mut set = [Bound::Free; N];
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
            if let Some(u) = kkt_point(h, c, &set, lower, upper, scale) {
                return u;
            }
        }
    }
    // Unreachable for a convex problem with finite data (some assignment is the optimum's);
    // rounding at the tolerances could still miss it: the best feasible candidate is the clip.
    let mut u = [R::ZERO; N];
    for i in 0..m {
        u[i] = u0[i].clamp(lower[i], upper[i]);
    }
    u
}

/// The most unknowns `bounded_block_slices` takes (the generated blocks' limit).
pub const MAX_BLOCK_UNKNOWNS: usize = 6;

/// A decided block's solution kept within bounds on its unknowns (the controller's reference
/// bounds on the sacrificed references it decides, `±∞` for inputs): `z` is the block's
/// unconstrained least-squares solution of `A z = b` (`a` by rows). Where `z` is within
/// `[lower, upper]` it is returned as it is; else the result is the exact solution of
/// `min ‖A z − b‖²` over the box, by the active-set search of `solve_box` (at most `3^C`
/// sets). Clamping each unknown gives the same for one unknown or orthogonal columns, and a
/// worse fit where the columns are coupled. Data that is not finite gives the clamp (the
/// step's finiteness check then reports it). Allocation-free; for generated code.
///
/// # Panics
/// When `C` exceeds [`MAX_BLOCK_UNKNOWNS`] (generated code never asks for more).
pub fn bounded_block<T: Real, const R: usize, const C: usize>(
    a: &[[T; C]; R],
    b: &[T; R],
    z: [T; C],
    lower: &[T; C],
    upper: &[T; C],
) -> [T; C] {
    const {
        assert!(
            C <= MAX_BLOCK_UNKNOWNS,
            "a block of more unknowns than generated code has"
        )
    };
    bounded_block_n(a.as_flattened(), b, z, lower, upper)
}

/// [`bounded_block`] on `a` by rows as one slice (`b.len() × C`).
pub fn bounded_block_n<R: Real, const C: usize>(
    a: &[R],
    b: &[R],
    z: [R; C],
    lower: &[R],
    upper: &[R],
) -> [R; C] {
    if (0..C).all(|i| z[i] >= lower[i] && z[i] <= upper[i]) {
        return z;
    }
    let finite = a.iter().chain(b).chain(&z).all(|v| v.is_finite());
    if C == 1 || !finite {
        let mut out = z;
        for i in 0..C {
            out[i] = if z[i] < lower[i] {
                lower[i]
            } else if z[i] > upper[i] {
                upper[i]
            } else {
                z[i]
            };
        }
        return out;
    }
    let (h, c) = normal_equations::<R, C>(a, b);
    solve_box_normal(&h, &c, lower, upper, Some(&z))
}

/// Where the bounded search puts an unknown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bound {
    /// Between its bounds.
    Free,
    /// At its lower bound.
    Lower,
    /// At its upper bound.
    Upper,
}

/// The inputs fixed at their bounds by `set`, the free ones solving their normal equations
/// `H_FF u_F = c_F − H_FB u_B`.
#[inline]
pub fn reduced_solve<R: Real, const N: usize>(
    h: &[[R; N]; N],
    c: &[R; N],
    set: &[Bound; N],
    lower: &[R],
    upper: &[R],
    scale: R,
) -> [R; N] {
    let m = N;
    let mut u = [R::ZERO; N];
    for i in 0..m {
        u[i] = match set[i] {
            Bound::Lower => lower[i],
            Bound::Upper => upper[i],
            Bound::Free => R::ZERO,
        };
    }
    // The free block and its right-hand side.
    let mut idx = [0usize; N];
    let mut nf = 0;
    for i in 0..m {
        if set[i] == Bound::Free {
            idx[nf] = i;
            nf += 1;
        }
    }
    let mut k = [[R::ZERO; N]; N];
    let mut r = [R::ZERO; N];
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
    let tol = R::PIVOT_TOLERANCE * scale;
    let mut l = [[R::ZERO; N]; N];
    let mut kept = [false; N];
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
    let mut y = [R::ZERO; N];
    for p in 0..nf {
        if kept[p] {
            let mut v = r[p];
            for s in 0..p {
                v -= l[p][s] * y[s];
            }
            y[p] = v / l[p][p];
        }
    }
    let mut x = [R::ZERO; N];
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
#[inline]
pub fn kkt_point<R: Real, const N: usize>(
    h: &[[R; N]; N],
    c: &[R; N],
    set: &[Bound; N],
    lower: &[R],
    upper: &[R],
    scale: R,
) -> Option<[R; N]> {
    let m = N;
    for i in 0..m {
        if (set[i] == Bound::Lower && !lower[i].is_finite())
            || (set[i] == Bound::Upper && !upper[i].is_finite())
        {
            return None;
        }
    }
    let u = reduced_solve(h, c, set, lower, upper, scale);
    let size = u[..m].iter().fold(R::ONE, |s, v| s.max(v.abs()));
    let tol = R::KKT_TOLERANCE * scale * size;
    for i in 0..m {
        let mut g = -c[i];
        for j in 0..m {
            g += h[i][j] * u[j];
        }
        let ok = match set[i] {
            Bound::Free => {
                u[i] >= lower[i] - R::BOUND_SLACK * size
                    && u[i] <= upper[i] + R::BOUND_SLACK * size
                    && g.abs() <= tol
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

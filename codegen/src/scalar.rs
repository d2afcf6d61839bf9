//! The number types the [interpreter](crate::interpret) runs on: `f64` (what the generated code
//! computes, to the bit), `f32`, and (with the `stability` feature, which the proc macro does
//! not enable) `Dual`, a forward-mode dual number that carries one directional derivative
//! through a whole controller step (the linearisation of a closed loop).
//!
//! Their arithmetic, elementary functions and the runtime functions of a step (angle branches,
//! extrapolation, anti-windup, the solvers) are the runtime's own, written once over
//! [`Real`] in `labc_core::portable`: the interpreter calls the very functions
//! the generated code calls. [`Scalar`] adds what only the interpreter needs: the value part,
//! on which every decision is taken (a dual number follows the same branch as the plain value,
//! and its derivative is that branch's), and whether solutions must be differentiated.

use std::fmt::Debug;

use labc_core::Real;

#[cfg(feature = "stability")]
mod dual;
#[cfg(feature = "stability")]
pub use dual::Dual;

/// A number the controller program can be evaluated over.
pub trait Scalar: Real + Debug + Send + Sync + 'static {
    /// Whether solutions computed on the value part (a numeric block's, a least-squares block's)
    /// must be differentiated afterwards (by the implicit-function theorem): true for dual
    /// numbers.
    const DIFFERENTIATES: bool = false;

    /// The constant `v`.
    fn from_f64(v: f64) -> Self;
    /// The value part, on which every branch is decided.
    fn re(self) -> f64 {
        self.to_f64()
    }
    /// The same derivative part with the value `v` (the value of a solve done on the value
    /// parts); `from_f64(v)` for a plain number.
    fn with_re(self, v: f64) -> Self {
        Self::from_f64(v)
    }
    /// The real odd root `sign(y) |y|^(1/n)`.
    fn odd_root(self, n: i32) -> Self {
        labc_core::portable::odd_root(self, n)
    }
}

impl Scalar for f64 {
    fn from_f64(v: f64) -> Self {
        v
    }
}

impl Scalar for f32 {
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}

/// Solves the square system `M x = r` (row-major `n × n`, overwritten) by Gaussian elimination
/// with partial pivoting on the values; `false` when a pivot vanishes.
pub fn solve_square<S: Scalar>(m: &mut [S], r: &mut [S], n: usize) -> bool {
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| m[i * n + c].re().abs().total_cmp(&m[j * n + c].re().abs()))
            .unwrap_or(c);
        if m[p * n + c].re().abs().partial_cmp(&1e-300) != Some(core::cmp::Ordering::Greater) {
            return false;
        }
        if p != c {
            for k in 0..n {
                m.swap(p * n + k, c * n + k);
            }
            r.swap(p, c);
        }
        for i in c + 1..n {
            let f = m[i * n + c] / m[c * n + c];
            for k in c..n {
                m[i * n + k] -= f * m[c * n + k];
            }
            r[i] -= f * r[c];
        }
    }
    for c in (0..n).rev() {
        let mut s = r[c];
        for k in c + 1..n {
            s -= m[c * n + k] * r[k];
        }
        r[c] = s / m[c * n + c];
    }
    true
}

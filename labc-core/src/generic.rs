//! A runtime-sized, generic LABC step for any [`Model`]: Euler targets for the tracked rows
//! (paper eq. (21)), `A = g(x)` restricted to those rows, `b = target − f(x)`, and `u = A⁺ b`
//! by a thin SVD (nalgebra's, or faer's with the `faer` feature) with singular values below
//! `RANK_TOLERANCE · σ_max` treated as zero.
//!
//! It knows nothing of sacrificed references: for plants whose tracked rows are square and
//! nonsingular in the inputs it is the LABC controller itself (a reference for the generated
//! ones), and for every plant it is the baseline a generated step's speed is measured against
//! (dynamic dispatch, runtime sizes, a general solver; it allocates).

use crate::error::{DesignError, StepError};
use crate::model::{check_gain, check_period, Model};

/// Relative rank tolerance of the pseudo-inverse.
pub const RANK_TOLERANCE: f64 = 1e-10;

/// The generic step's settings and scratch.
pub struct GenericLabc<'m> {
    model: &'m dyn Model,
    tracked: Vec<usize>,
    gains: Vec<f64>,
    period: f64,
    f: Vec<f64>,
    g: Vec<f64>,
}

impl<'m> GenericLabc<'m> {
    /// A generic controller of `model` tracking the states `tracked` (indices) with `gains`.
    ///
    /// # Errors
    /// A gain outside `[0, 1)` or a bad period.
    ///
    /// # Panics
    /// When `tracked` and `gains` differ in length or name a state the model does not have.
    pub fn new(
        model: &'m dyn Model,
        tracked: &[usize],
        gains: &[f64],
        period: f64,
    ) -> Result<Self, DesignError> {
        assert_eq!(tracked.len(), gains.len(), "one gain per tracked state");
        let names = model.state_names();
        for (&i, &k) in tracked.iter().zip(gains) {
            check_gain(names[i], k)?;
        }
        check_period(period)?;
        let (nx, nu) = (model.state_dim(), model.input_dim());
        Ok(GenericLabc {
            model,
            tracked: tracked.to_vec(),
            gains: gains.to_vec(),
            period,
            f: vec![0.0; nx],
            g: vec![0.0; nx * nu],
        })
    }

    /// The command for the measured state `x` and the tracked references.
    ///
    /// # Errors
    /// A non-finite state, reference or command, or a failed decomposition.
    pub fn step(&mut self, x: &[f64], now: &[f64], next: &[f64]) -> Result<Vec<f64>, StepError> {
        let names = self.model.state_names();
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(StepError::NonFinite {
                what: "state",
                name: names[i],
                value: x[i],
            });
        }
        if let Some(i) = now.iter().chain(next).position(|v| !v.is_finite()) {
            let nt = self.tracked.len();
            return Err(StepError::NonFinite {
                what: "reference",
                name: names[self.tracked[i % nt]],
                value: now.iter().chain(next).nth(i).copied().unwrap_or(f64::NAN),
            });
        }
        let nu = self.model.input_dim();
        self.model.drift(x, &mut self.f);
        self.model.input_matrix(x, &mut self.g);
        let nt = self.tracked.len();
        let b: Vec<f64> = (0..nt)
            .map(|r| {
                let i = self.tracked[r];
                let target = next[r] - self.gains[r] * (now[r] - x[i]);
                (target - x[i]) / self.period - self.f[i]
            })
            .collect();
        let a = |r: usize, c: usize| self.g[self.tracked[r] * nu + c];
        let out = pseudo_inverse_solve(nt, nu, a, &b).ok_or(StepError::Singular {
            row: "tracked rows",
        })?;
        if let Some(j) = out.iter().position(|v| !v.is_finite()) {
            return Err(StepError::NonFiniteCommand {
                input: self.model.input_names()[j],
            });
        }
        Ok(out)
    }
}

/// `x = A⁺ b` for the `rows × cols` matrix `a(r, c)`; `None` when the decomposition fails.
#[cfg(not(feature = "faer"))]
fn pseudo_inverse_solve(
    rows: usize,
    cols: usize,
    a: impl Fn(usize, usize) -> f64,
    b: &[f64],
) -> Option<Vec<f64>> {
    let m = nalgebra::DMatrix::from_fn(rows, cols, a);
    if m.iter().any(|v| !v.is_finite()) {
        return None; // nalgebra's SVD does not return on a matrix with NaN or ∞ in it
    }
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u.as_ref()?, svd.v_t.as_ref()?);
    let s: Vec<f64> = svd.singular_values.iter().copied().collect();
    Some(from_svd(&s, |r, k| u[(r, k)], |j, k| v_t[(k, j)], b, cols))
}

/// `x = A⁺ b` for the `rows × cols` matrix `a(r, c)`, by faer's thin SVD; `None` when the
/// decomposition fails.
#[cfg(feature = "faer")]
fn pseudo_inverse_solve(
    rows: usize,
    cols: usize,
    a: impl Fn(usize, usize) -> f64,
    b: &[f64],
) -> Option<Vec<f64>> {
    let m = faer::Mat::from_fn(rows, cols, a);
    let svd = m.thin_svd().ok()?;
    let (u, v, sv) = (svd.U(), svd.V(), svd.S().column_vector());
    let s: Vec<f64> = (0..sv.nrows()).map(|k| sv[k]).collect();
    Some(from_svd(&s, |r, k| u[(r, k)], |j, k| v[(j, k)], b, cols))
}

/// `Σ_k v_k (u_kᵀ b) / σ_k` over the singular values `s` above `RANK_TOLERANCE · σ_max`, from
/// the left and right singular vectors `u(r, k)` and `v(j, k)`.
fn from_svd(
    s: &[f64],
    u: impl Fn(usize, usize) -> f64,
    v: impl Fn(usize, usize) -> f64,
    b: &[f64],
    cols: usize,
) -> Vec<f64> {
    let smax = s.iter().copied().fold(0.0_f64, f64::max);
    let mut out = vec![0.0; cols];
    for (k, &sk) in s.iter().enumerate() {
        if sk > RANK_TOLERANCE * smax && sk > 0.0 {
            let coef: f64 = b
                .iter()
                .enumerate()
                .map(|(r, &br)| u(r, k) * br)
                .sum::<f64>()
                / sk;
            for (j, o) in out.iter_mut().enumerate() {
                *o += v(j, k) * coef;
            }
        }
    }
    out
}

//! The number types the [interpreter](crate::interpret) runs on: `f64` (what the generated code
//! computes, to the bit), `f32`, and [`Dual`], a forward-mode dual number that carries one
//! directional derivative through a whole controller step (the linearisation of a closed loop).
//!
//! [`Scalar`] is the arithmetic and the elementary functions of the expression language, plus
//! the runtime functions of a step (angle branches, extrapolation, anti-windup), written once
//! over any scalar. Every decision those functions take (a branch, a wrap by 2π, a clamp) is
//! taken on the value part [`Scalar::re`], so a dual number follows the same branch as the plain
//! value and its derivative is the derivative of that branch. For `f64` the functions perform
//! the runtime's own operations in the same order, so the interpreter computes what the
//! compiled controller computes.

use core::f64::consts::{FRAC_PI_2, PI, TAU};
use core::fmt::Debug;
use core::ops::{Add, Div, Mul, Neg, Sub};

use labc_core::Extrapolation;

/// A number the controller program can be evaluated over.
pub trait Scalar:
    Copy
    + Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Send
    + Sync
    + 'static
{
    /// Whether solutions computed on the value part (a numeric block's, a least-squares block's)
    /// must be differentiated afterwards (by the implicit-function theorem): true for [`Dual`].
    const DIFFERENTIATES: bool = false;

    /// The constant `v`.
    fn from_f64(v: f64) -> Self;
    /// The value part, on which every branch is decided.
    fn re(self) -> f64;
    /// The same derivative part with the value `v` (the value of a solve done on the value
    /// parts); `from_f64(v)` for a plain number.
    fn with_re(self, v: f64) -> Self;

    /// `sin`.
    fn sin(self) -> Self;
    /// `cos`.
    fn cos(self) -> Self;
    /// `tan`.
    fn tan(self) -> Self;
    /// `asin`.
    fn asin(self) -> Self;
    /// `acos`.
    fn acos(self) -> Self;
    /// `atan`.
    fn atan(self) -> Self;
    /// `sqrt`.
    fn sqrt(self) -> Self;
    /// `exp`.
    fn exp(self) -> Self;
    /// The natural logarithm.
    fn ln(self) -> Self;
    /// `|x|`.
    fn abs(self) -> Self;
    /// `tanh`.
    fn tanh(self) -> Self;
    /// `sinh`.
    fn sinh(self) -> Self;
    /// `cosh`.
    fn cosh(self) -> Self;
    /// `asinh`.
    fn asinh(self) -> Self;
    /// `atanh`.
    fn atanh(self) -> Self;
    /// `atan2(self, x)`.
    fn atan2(self, x: Self) -> Self;
    /// `self^n`.
    fn powi(self, n: i32) -> Self;
    /// The real odd root `sign(y) |y|^(1/n)`.
    fn odd_root(self, n: i32) -> Self;

    /// Whether the value is finite.
    fn is_finite(self) -> bool {
        self.re().is_finite()
    }

    /// `self + c` for a constant.
    fn add_f64(self, c: f64) -> Self {
        self + Self::from_f64(c)
    }
}

impl Scalar for f64 {
    fn from_f64(v: f64) -> Self {
        v
    }
    fn re(self) -> f64 {
        self
    }
    fn with_re(self, v: f64) -> Self {
        v
    }
    fn sin(self) -> Self {
        f64::sin(self)
    }
    fn cos(self) -> Self {
        f64::cos(self)
    }
    fn tan(self) -> Self {
        f64::tan(self)
    }
    fn asin(self) -> Self {
        f64::asin(self)
    }
    fn acos(self) -> Self {
        f64::acos(self)
    }
    fn atan(self) -> Self {
        f64::atan(self)
    }
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    fn exp(self) -> Self {
        f64::exp(self)
    }
    fn ln(self) -> Self {
        f64::ln(self)
    }
    fn abs(self) -> Self {
        f64::abs(self)
    }
    fn tanh(self) -> Self {
        f64::tanh(self)
    }
    fn sinh(self) -> Self {
        f64::sinh(self)
    }
    fn cosh(self) -> Self {
        f64::cosh(self)
    }
    fn asinh(self) -> Self {
        f64::asinh(self)
    }
    fn atanh(self) -> Self {
        f64::atanh(self)
    }
    fn atan2(self, x: Self) -> Self {
        f64::atan2(self, x)
    }
    fn powi(self, n: i32) -> Self {
        f64::powi(self, n)
    }
    fn odd_root(self, n: i32) -> Self {
        self.signum() * self.abs().powf(1.0 / n as f64)
    }
    fn add_f64(self, c: f64) -> Self {
        self + c
    }
}

impl Scalar for f32 {
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    fn re(self) -> f64 {
        f64::from(self)
    }
    fn with_re(self, v: f64) -> Self {
        v as f32
    }
    fn sin(self) -> Self {
        f32::sin(self)
    }
    fn cos(self) -> Self {
        f32::cos(self)
    }
    fn tan(self) -> Self {
        f32::tan(self)
    }
    fn asin(self) -> Self {
        f32::asin(self)
    }
    fn acos(self) -> Self {
        f32::acos(self)
    }
    fn atan(self) -> Self {
        f32::atan(self)
    }
    fn sqrt(self) -> Self {
        f32::sqrt(self)
    }
    fn exp(self) -> Self {
        f32::exp(self)
    }
    fn ln(self) -> Self {
        f32::ln(self)
    }
    fn abs(self) -> Self {
        f32::abs(self)
    }
    fn tanh(self) -> Self {
        f32::tanh(self)
    }
    fn sinh(self) -> Self {
        f32::sinh(self)
    }
    fn cosh(self) -> Self {
        f32::cosh(self)
    }
    fn asinh(self) -> Self {
        f32::asinh(self)
    }
    fn atanh(self) -> Self {
        f32::atanh(self)
    }
    fn atan2(self, x: Self) -> Self {
        f32::atan2(self, x)
    }
    fn powi(self, n: i32) -> Self {
        f32::powi(self, n)
    }
    fn odd_root(self, n: i32) -> Self {
        self.signum() * self.abs().powf(1.0 / n as f32)
    }
}

/// A dual number `re + eps·ε` with `ε² = 0`: evaluating a function on `x + ε·dx` gives
/// `f(x) + ε·f'(x)·dx`, the directional derivative exactly (no step size, no truncation).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Dual {
    /// The value.
    pub re: f64,
    /// The derivative along the seeded direction.
    pub eps: f64,
}

impl Dual {
    /// `re + eps·ε`.
    pub const fn new(re: f64, eps: f64) -> Self {
        Dual { re, eps }
    }

    /// `f(re)` with derivative `df · eps`.
    fn chain(self, f: f64, df: f64) -> Self {
        Dual {
            re: f,
            eps: df * self.eps,
        }
    }
}

impl Add for Dual {
    type Output = Dual;
    fn add(self, o: Dual) -> Dual {
        Dual::new(self.re + o.re, self.eps + o.eps)
    }
}

impl Sub for Dual {
    type Output = Dual;
    fn sub(self, o: Dual) -> Dual {
        Dual::new(self.re - o.re, self.eps - o.eps)
    }
}

impl Mul for Dual {
    type Output = Dual;
    fn mul(self, o: Dual) -> Dual {
        Dual::new(self.re * o.re, self.eps * o.re + self.re * o.eps)
    }
}

impl Div for Dual {
    type Output = Dual;
    fn div(self, o: Dual) -> Dual {
        let q = self.re / o.re;
        Dual::new(q, (self.eps - q * o.eps) / o.re)
    }
}

impl Neg for Dual {
    type Output = Dual;
    fn neg(self) -> Dual {
        Dual::new(-self.re, -self.eps)
    }
}

impl Scalar for Dual {
    const DIFFERENTIATES: bool = true;

    fn from_f64(v: f64) -> Self {
        Dual::new(v, 0.0)
    }
    fn re(self) -> f64 {
        self.re
    }
    fn with_re(self, v: f64) -> Self {
        Dual::new(v, self.eps)
    }
    fn sin(self) -> Self {
        self.chain(self.re.sin(), self.re.cos())
    }
    fn cos(self) -> Self {
        self.chain(self.re.cos(), -self.re.sin())
    }
    fn tan(self) -> Self {
        let t = self.re.tan();
        self.chain(t, 1.0 + t * t)
    }
    fn asin(self) -> Self {
        self.chain(self.re.asin(), 1.0 / (1.0 - self.re * self.re).sqrt())
    }
    fn acos(self) -> Self {
        self.chain(self.re.acos(), -1.0 / (1.0 - self.re * self.re).sqrt())
    }
    fn atan(self) -> Self {
        self.chain(self.re.atan(), 1.0 / (1.0 + self.re * self.re))
    }
    fn sqrt(self) -> Self {
        let s = self.re.sqrt();
        self.chain(s, 0.5 / s)
    }
    fn exp(self) -> Self {
        let e = self.re.exp();
        self.chain(e, e)
    }
    fn ln(self) -> Self {
        self.chain(self.re.ln(), 1.0 / self.re)
    }
    fn abs(self) -> Self {
        // The derivative of the branch taken (+1 at 0, as `signum` of +0).
        self.chain(self.re.abs(), self.re.signum())
    }
    fn tanh(self) -> Self {
        let t = self.re.tanh();
        self.chain(t, 1.0 - t * t)
    }
    fn sinh(self) -> Self {
        self.chain(self.re.sinh(), self.re.cosh())
    }
    fn cosh(self) -> Self {
        self.chain(self.re.cosh(), self.re.sinh())
    }
    fn asinh(self) -> Self {
        self.chain(self.re.asinh(), 1.0 / (1.0 + self.re * self.re).sqrt())
    }
    fn atanh(self) -> Self {
        self.chain(self.re.atanh(), 1.0 / (1.0 - self.re * self.re))
    }
    fn atan2(self, x: Self) -> Self {
        let r2 = self.re * self.re + x.re * x.re;
        Dual::new(
            self.re.atan2(x.re),
            (x.re * self.eps - self.re * x.eps) / r2,
        )
    }
    fn powi(self, n: i32) -> Self {
        let d = if n == 0 {
            0.0
        } else {
            n as f64 * self.re.powi(n - 1)
        };
        self.chain(self.re.powi(n), d)
    }
    fn odd_root(self, n: i32) -> Self {
        let r = self.re.odd_root(n);
        // d/dy y^(1/n) = r / (n y); at 0 the root is not differentiable (infinite slope).
        self.chain(r, r / (n as f64 * self.re))
    }
}

/// `x` within `[lo, hi]` by two comparisons on the value (the value itself when within, NaN
/// passing through), as `f64::clamp` and the generated code.
pub fn clamp<S: Scalar>(x: S, lo: S, hi: S) -> S {
    if x.re() < lo.re() {
        lo
    } else if x.re() > hi.re() {
        hi
    } else {
        x
    }
}

/// [`labc_core::angle::wrap_pi`] over any scalar: the shift by whole turns is decided on the
/// value (a constant, so the derivative is the angle's).
pub fn wrap_pi<S: Scalar>(a: S) -> S {
    let v = a.re();
    if (-PI..PI).contains(&v) {
        a
    } else {
        let w = a - S::from_f64(TAU * ((v + PI) / TAU).floor());
        if w.re() >= PI {
            w - S::from_f64(TAU)
        } else if w.re() < -PI {
            w + S::from_f64(TAU)
        } else {
            w
        }
    }
}

/// [`labc_core::angle::unwrap_near`] over any scalar.
pub fn unwrap_near<S: Scalar>(angle: S, near: S) -> S {
    let d = angle - near;
    if (-PI..PI).contains(&d.re()) {
        angle
    } else {
        near + wrap_pi(d)
    }
}

/// [`labc_core::angle::polar_angle`] over any scalar.
pub fn polar_angle<S: Scalar>(p1: S, p2: S, measured: S, previous: Option<S>) -> S {
    const TINY: f64 = 1e-12;
    if (p1 * p1 + p2 * p2).re() > TINY * TINY {
        unwrap_near(p2.atan2(p1), measured)
    } else {
        previous.map_or(measured, |p| unwrap_near(p, measured))
    }
}

/// [`labc_core::angle::rotation_offset`] over any scalar.
pub fn rotation_offset<S: Scalar>(p1: S, p2: S, w: S, measured: S, previous: Option<S>) -> (S, S) {
    const TINY: f64 = 1e-12;
    let r2 = p1 * p1 + p2 * p2;
    let w2 = w * w;
    if r2.re() <= TINY * TINY && w2.re() <= TINY * TINY {
        let q = previous.map_or(measured, |p| unwrap_near(p, measured));
        return (q, S::from_f64(0.0));
    }
    let s = if r2.re() > w2.re() {
        (r2 - w2).sqrt()
    } else {
        S::from_f64(0.0)
    };
    let q = p2.atan2(p1) - w.atan2(s);
    (unwrap_near(q, measured), s)
}

/// [`labc_core::angle::chord_angle`] over any scalar.
pub fn chord_angle<S: Scalar>(p1: S, p2: S, measured: S, previous: Option<S>) -> S {
    const TINY: f64 = 1e-12;
    if (p1 * p1 + p2 * p2).re() <= TINY * TINY {
        return previous.map_or(measured, |p| unwrap_near(p, measured));
    }
    let mut alpha = wrap_pi(p2.atan2(p1) - measured);
    if alpha.re() > FRAC_PI_2 {
        alpha = alpha - S::from_f64(PI);
    } else if alpha.re() <= -FRAC_PI_2 {
        alpha = alpha + S::from_f64(PI);
    }
    measured + S::from_f64(2.0) * alpha
}

/// [`labc_core::angle::chord_speed`] over any scalar.
pub fn chord_speed<S: Scalar>(p1: S, p2: S, theta: S, phi: S) -> Option<S> {
    let min = labc_core::angle::CHORD_SIN_MIN;
    let (sin_t, cos_t) = (theta.sin(), theta.cos());
    let den = p2 * cos_t - p1 * sin_t;
    let n2 = p1 * p1 + p2 * p2;
    if (den * den).re() >= min * min * n2.re() && den.re() != 0.0 {
        return Some(phi * n2 / den);
    }
    let ratio = if phi.re().abs() < 1e-4 {
        let p2 = phi * phi;
        S::from_f64(1.0) + p2 / S::from_f64(6.0) + S::from_f64(7.0) * p2 * p2 / S::from_f64(360.0)
    } else {
        let s = phi.sin();
        if s.re().abs() < 1e-9 {
            return None;
        }
        phi / s
    };
    let a = theta + phi;
    let (sin_a, cos_a) = (a.sin(), a.cos());
    Some((p1 * cos_a + p2 * sin_a) * ratio)
}

/// [`labc_core::angle::invert`] over any scalar.
pub fn invert<S: Scalar>(h: labc_core::angle::Inverse, y: S, measured: Option<S>) -> Option<S> {
    use labc_core::angle::Inverse;
    let yr = y.re();
    let v = match h {
        Inverse::Tan => {
            let a = y.atan();
            match measured {
                Some(m) => a + S::from_f64(PI * ((m.re() - a.re()) / PI).round()),
                None => a,
            }
        }
        Inverse::Atan if yr.abs() < FRAC_PI_2 => y.tan(),
        Inverse::Sin if yr.abs() <= 1.0 => y.asin(),
        Inverse::Asin if yr.abs() <= FRAC_PI_2 => y.sin(),
        Inverse::Exp if yr > 0.0 => y.ln(),
        Inverse::Ln => y.exp(),
        Inverse::Sinh => y.asinh(),
        Inverse::Tanh if yr.abs() < 1.0 => y.atanh(),
        Inverse::OddPower(n) => y.odd_root(n),
        _ => return None,
    };
    v.is_finite().then_some(v)
}

/// [`labc_core::angle::invert_saturating`] over any scalar: where `y` is moved into the range
/// of `h`, the result is that edge's inverse, a constant (its derivative is zero, as the
/// saturated map's is).
pub fn invert_saturating<S: Scalar>(
    h: labc_core::angle::Inverse,
    y: S,
    measured: Option<S>,
) -> Option<(S, bool)> {
    let (edge, moved) = labc_core::portable::saturate_argument(h, y.re())?;
    if moved {
        // The inverse at the edge, a constant.
        let (v, _) = labc_core::angle::invert_saturating(h, edge, measured.map(|m| m.re()))?;
        return Some((S::from_f64(v), true));
    }
    match invert(h, y, measured) {
        Some(v) => Some((v, false)),
        // Rounded out of the range at its edge: as the f64 inverse does.
        None => Some((
            S::from_f64(if edge < 0.0 { f64::MIN } else { f64::MAX }),
            true,
        )),
    }
}

/// [`labc_core::model::backward_rate`] over any scalar.
pub fn backward_rate<S: Scalar>(now: S, previous: Option<S>, period: S, angle: bool) -> S {
    match previous {
        None => S::from_f64(0.0),
        Some(p) if angle => wrap_pi(now - p) / period,
        Some(p) => (now - p) / period,
    }
}

/// [`labc_core::model::integrate_higher`] over any scalar.
pub fn integrate_higher<S: Scalar>(
    previous: S,
    lower: S,
    error: S,
    period: S,
    window: f64,
    limit: f64,
) -> S {
    let next = if error.re().abs() <= window {
        previous + period * lower
    } else {
        previous
    };
    clamp(next, S::from_f64(-limit), S::from_f64(limit))
}

/// [`labc_core::model::back_calculate`] over any scalar.
pub fn back_calculate<S: Scalar>(u: S, c: S) -> S {
    let (ur, cr) = (u.re(), c.re());
    let s = u + c;
    if ur > 0.0 && cr < 0.0 {
        if s.re() > 0.0 {
            s
        } else {
            S::from_f64(0.0)
        }
    } else if ur < 0.0 && cr > 0.0 {
        if s.re() < 0.0 {
            s
        } else {
            S::from_f64(0.0)
        }
    } else {
        u
    }
}

/// [`labc_core::History`] over any scalar: the last two values of one decided reference.
#[derive(Clone, Copy, Debug)]
pub struct History<S> {
    /// `z̄_ez,n−1`, `z̄_ez,n−2`.
    pub values: [S; 2],
    /// How many are known (0 to 2).
    pub len: u8,
}

impl<S: Scalar> History<S> {
    /// An empty history.
    pub fn new() -> Self {
        History {
            values: [S::from_f64(0.0); 2],
            len: 0,
        }
    }

    /// The most recent value, if any.
    pub fn last(&self) -> Option<S> {
        (self.len > 0).then_some(self.values[0])
    }

    /// Records a value.
    pub fn push(&mut self, value: S) {
        self.values[1] = self.values[0];
        self.values[0] = value;
        self.len = (self.len + 1).min(2);
    }

    /// `z̄_ez,n+1` from `now` and the stored values, paper eq. (30), as
    /// [`labc_core::History::extrapolate`].
    pub fn extrapolate(&self, now: S, order: Extrapolation, angle: bool) -> S {
        let diff = |a: S, b: S| if angle { wrap_pi(a - b) } else { a - b };
        let available = match order {
            Extrapolation::Zero => 0,
            Extrapolation::First => 1,
            Extrapolation::Second | Extrapolation::Quadratic => 2,
        }
        .min(self.len);
        match available {
            0 => now,
            1 => now + diff(now, self.values[0]),
            _ => {
                let d1 = diff(now, self.values[0]);
                let d0 = diff(self.values[0], self.values[1]);
                if order == Extrapolation::Quadratic {
                    now + d1 + (d1 - d0)
                } else {
                    now + d1 + (d1 - d0) / S::from_f64(2.0)
                }
            }
        }
    }
}

impl<S: Scalar> Default for History<S> {
    fn default() -> Self {
        Self::new()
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
                m[i * n + k] = m[i * n + k] - f * m[c * n + k];
            }
            r[i] = r[i] - f * r[c];
        }
    }
    for c in (0..n).rev() {
        let mut s = r[c];
        for k in c + 1..n {
            s = s - m[c * n + k] * r[k];
        }
        r[c] = s / m[c * n + c];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn d(f: impl Fn(Dual) -> Dual, x: f64) -> f64 {
        f(Dual::new(x, 1.0)).eps
    }

    fn fd(f: impl Fn(f64) -> f64, x: f64) -> f64 {
        let h = 1e-6;
        (f(x + h) - f(x - h)) / (2.0 * h)
    }

    #[test]
    fn dual_derivatives_match_finite_differences() {
        let x = 0.37;
        type Pair = (fn(Dual) -> Dual, fn(f64) -> f64);
        let cases: [Pair; 16] = [
            (Scalar::sin, f64::sin),
            (Scalar::cos, f64::cos),
            (Scalar::tan, f64::tan),
            (Scalar::asin, f64::asin),
            (Scalar::acos, f64::acos),
            (Scalar::atan, f64::atan),
            (Scalar::sqrt, f64::sqrt),
            (Scalar::exp, f64::exp),
            (Scalar::ln, f64::ln),
            (Scalar::abs, f64::abs),
            (Scalar::tanh, f64::tanh),
            (Scalar::sinh, f64::sinh),
            (Scalar::cosh, f64::cosh),
            (Scalar::asinh, f64::asinh),
            (Scalar::atanh, f64::atanh),
            (
                |v| v.powi(3) / (v + Dual::from_f64(2.0)),
                |v| v.powi(3) / (v + 2.0),
            ),
        ];
        for (i, (f, g)) in cases.iter().enumerate() {
            assert!((d(f, x) - fd(g, x)).abs() < 1e-8, "function {i}");
            assert_eq!(f(Dual::from_f64(x)).re, g(x), "value of function {i}");
        }
        let y = Dual::new(0.4, 1.0);
        let a = y.atan2(Dual::from_f64(-0.7));
        assert!((a.eps - fd(|v| v.atan2(-0.7), 0.4)).abs() < 1e-8);
        assert!((d(|v| v.odd_root(3), -0.3) - fd(|v| v.odd_root(3), -0.3)).abs() < 1e-7);
    }

    #[test]
    fn generic_runtime_functions_are_the_runtime_to_the_bit() {
        let mut seed = 1u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 20.0 - 10.0
        };
        for _ in 0..2000 {
            let (a, b, c, e) = (next(), next(), next(), next());
            let prev = (e > 0.0).then_some(e);
            assert_eq!(wrap_pi(a), labc_core::angle::wrap_pi(a));
            assert_eq!(unwrap_near(a, b), labc_core::angle::unwrap_near(a, b));
            assert_eq!(
                polar_angle(a, b, c, prev),
                labc_core::angle::polar_angle(a, b, c, prev)
            );
            assert_eq!(
                chord_angle(a, b, c, prev),
                labc_core::angle::chord_angle(a, b, c, prev)
            );
            assert_eq!(
                chord_speed(a, b, c, e / 10.0),
                labc_core::angle::chord_speed(a, b, c, e / 10.0)
            );
            assert_eq!(
                rotation_offset(a, b, c, e, prev),
                labc_core::angle::rotation_offset(a, b, c, e, prev)
            );
            assert_eq!(back_calculate(a, b), labc_core::model::back_calculate(a, b));
            assert_eq!(
                integrate_higher(a, b, c, 0.1, 5.0, 3.0),
                labc_core::model::integrate_higher(a, b, c, 0.1, 5.0, 3.0)
            );
            let mut h = History::<f64>::new();
            let mut r = labc_core::History::new();
            for v in [a, b] {
                h.push(v);
                r.push(v);
                for o in [
                    Extrapolation::Zero,
                    Extrapolation::First,
                    Extrapolation::Second,
                    Extrapolation::Quadratic,
                ] {
                    for angle in [false, true] {
                        assert_eq!(h.extrapolate(c, o, angle), r.extrapolate(c, o, angle));
                    }
                }
            }
        }
    }

    #[test]
    fn gaussian_elimination_solves_and_differentiates() {
        // M(t) x = r(t) with M = [[2+t, 1], [1, 3]], r = [1, t]: x'(0) against the closed form.
        let t = Dual::new(0.0, 1.0);
        let one = Dual::from_f64(1.0);
        let mut m = [Dual::from_f64(2.0) + t, one, one, Dual::from_f64(3.0)];
        let mut r = [one, t];
        assert!(solve_square(&mut m, &mut r, 2));
        let x = |t: f64| {
            let det = (2.0 + t) * 3.0 - 1.0;
            [(3.0 - t) / det, ((2.0 + t) * t - 1.0) / det]
        };
        for (i, r) in r.iter().enumerate() {
            assert!((r.re - x(0.0)[i]).abs() < 1e-15);
            assert!((r.eps - (x(1e-6)[i] - x(-1e-6)[i]) / 2e-6).abs() < 1e-8);
        }
    }
}

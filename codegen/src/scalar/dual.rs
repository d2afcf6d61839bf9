//! The forward-mode dual number the stability analysis linearises a closed loop with.

use core::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};
use std::cmp::Ordering;

use super::Scalar;
use labc_core::Real;

/// A dual number `re + eps·ε` with `ε² = 0`: evaluating a function on `x + ε·dx` gives
/// `f(x) + ε·f'(x)·dx`, the directional derivative exactly (no step size, no truncation).
#[derive(Clone, Copy, Debug, Default)]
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

impl AddAssign for Dual {
    fn add_assign(&mut self, o: Dual) {
        *self = *self + o;
    }
}

impl SubAssign for Dual {
    fn sub_assign(&mut self, o: Dual) {
        *self = *self - o;
    }
}

impl MulAssign for Dual {
    fn mul_assign(&mut self, o: Dual) {
        *self = *self * o;
    }
}

impl DivAssign for Dual {
    fn div_assign(&mut self, o: Dual) {
        *self = *self / o;
    }
}

/// Equal when the values are: a comparison is a decision, taken on the value part.
impl PartialEq for Dual {
    fn eq(&self, o: &Dual) -> bool {
        self.re == o.re
    }
}

/// Ordered by the values (a decision, taken on the value part).
impl PartialOrd for Dual {
    fn partial_cmp(&self, o: &Dual) -> Option<Ordering> {
        self.re.partial_cmp(&o.re)
    }
}

/// A constant of the value `v` (derivative zero).
const fn constant(v: f64) -> Dual {
    Dual { re: v, eps: 0.0 }
}

impl Real for Dual {
    const ZERO: Dual = constant(0.0);
    const ONE: Dual = constant(1.0);
    const PI: Dual = constant(core::f64::consts::PI);
    const TAU: Dual = constant(core::f64::consts::TAU);
    const FRAC_PI_2: Dual = constant(core::f64::consts::FRAC_PI_2);
    const EPSILON: Dual = constant(f64::EPSILON);
    const MIN_POSITIVE: Dual = constant(f64::MIN_POSITIVE);
    const MIN: Dual = constant(f64::MIN);
    const MAX: Dual = constant(f64::MAX);
    const PIVOT_TOLERANCE: Dual = constant(f64::PIVOT_TOLERANCE);
    const KKT_TOLERANCE: Dual = constant(f64::KKT_TOLERANCE);
    const BOUND_SLACK: Dual = constant(f64::BOUND_SLACK);
    const LEAST_SQUARES_RANK_TOLERANCE: Dual = constant(f64::LEAST_SQUARES_RANK_TOLERANCE);
    const SOLVE_TOLERANCE: Dual = constant(f64::SOLVE_TOLERANCE);

    fn lit(v: f64) -> Self {
        constant(v)
    }
    fn to_f64(self) -> f64 {
        self.re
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
    fn atan2(self, x: Self) -> Self {
        let r2 = self.re * self.re + x.re * x.re;
        Dual::new(
            self.re.atan2(x.re),
            (x.re * self.eps - self.re * x.eps) / r2,
        )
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
    fn sinh(self) -> Self {
        self.chain(self.re.sinh(), self.re.cosh())
    }
    fn cosh(self) -> Self {
        self.chain(self.re.cosh(), self.re.sinh())
    }
    fn tanh(self) -> Self {
        let t = self.re.tanh();
        self.chain(t, 1.0 - t * t)
    }
    fn asinh(self) -> Self {
        self.chain(self.re.asinh(), 1.0 / (1.0 + self.re * self.re).sqrt())
    }
    fn atanh(self) -> Self {
        self.chain(self.re.atanh(), 1.0 / (1.0 - self.re * self.re))
    }
    fn floor(self) -> Self {
        constant(self.re.floor())
    }
    fn round(self) -> Self {
        constant(self.re.round())
    }
    fn powf(self, y: Self) -> Self {
        let v = self.re.powf(y.re);
        // d(xʸ) = y xʸ⁻¹ dx + xʸ ln x dy; the second term only where the exponent moves (a
        // constant exponent of a root at x = 0 has no logarithm to take).
        let mut eps = y.re * self.re.powf(y.re - 1.0) * self.eps;
        if y.eps != 0.0 {
            eps += v * self.re.ln() * y.eps;
        }
        Dual::new(v, eps)
    }
    fn powi(self, n: i32) -> Self {
        let d = if n == 0 {
            0.0
        } else {
            f64::from(n) * self.re.powi(n - 1)
        };
        self.chain(self.re.powi(n), d)
    }
    fn abs(self) -> Self {
        // The derivative of the branch taken (+1 at 0, as `signum` of +0).
        self.chain(self.re.abs(), self.re.signum())
    }
    fn signum(self) -> Self {
        constant(self.re.signum())
    }
    fn max(self, other: Self) -> Self {
        if self.re.is_nan() || other.re > self.re {
            other
        } else {
            self
        }
    }
    fn min(self, other: Self) -> Self {
        if self.re.is_nan() || other.re < self.re {
            other
        } else {
            self
        }
    }
    fn clamp(self, lo: Self, hi: Self) -> Self {
        if self.re < lo.re {
            lo
        } else if self.re > hi.re {
            hi
        } else {
            self
        }
    }
    fn is_finite(self) -> bool {
        self.re.is_finite()
    }
    fn is_nan(self) -> bool {
        self.re.is_nan()
    }
}

impl Scalar for Dual {
    const DIFFERENTIATES: bool = true;

    fn from_f64(v: f64) -> Self {
        constant(v)
    }
    fn re(self) -> f64 {
        self.re
    }
    fn with_re(self, v: f64) -> Self {
        Dual::new(v, self.eps)
    }
    fn odd_root(self, n: i32) -> Self {
        let r = labc_core::portable::odd_root(self.re, n);
        // d/dy y^(1/n) = r / (n y); at 0 the root is not differentiable (infinite slope).
        self.chain(r, r / (f64::from(n) * self.re))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scalar::solve_square;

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
            (Real::sin, f64::sin),
            (Real::cos, f64::cos),
            (Real::tan, f64::tan),
            (Real::asin, f64::asin),
            (Real::acos, f64::acos),
            (Real::atan, f64::atan),
            (Real::sqrt, f64::sqrt),
            (Real::exp, f64::exp),
            (Real::ln, f64::ln),
            (Real::abs, f64::abs),
            (Real::tanh, f64::tanh),
            (Real::sinh, f64::sinh),
            (Real::cosh, f64::cosh),
            (Real::asinh, f64::asinh),
            (Real::atanh, f64::atanh),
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

    /// A dual number takes the branches the plain value takes: the value part of every runtime
    /// function over duals is the `f64` result, to the bit.
    #[test]
    fn dual_runtime_values_are_the_f64_runtime_to_the_bit() {
        use labc_core::portable as rt;
        use labc_core::Extrapolation;
        let mut seed = 1u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 20.0 - 10.0
        };
        let c = Dual::from_f64;
        let bits = |x: Dual, y: f64| x.re.to_bits() == y.to_bits();
        for _ in 0..2000 {
            let (a, b, m, e) = (next(), next(), next(), next());
            let prev = (e > 0.0).then_some(e);
            let dprev = prev.map(c);
            assert!(bits(rt::wrap_pi(c(a)), rt::wrap_pi(a)));
            assert!(bits(rt::unwrap_near(c(a), c(b)), rt::unwrap_near(a, b)));
            assert!(bits(
                rt::polar_angle(c(a), c(b), c(m), dprev),
                rt::polar_angle(a, b, m, prev)
            ));
            assert!(bits(
                rt::chord_angle(c(a), c(b), c(m), dprev),
                rt::chord_angle(a, b, m, prev)
            ));
            let (ds, s) = (
                rt::chord_speed(c(a), c(b), c(m), c(e / 10.0)),
                rt::chord_speed(a, b, m, e / 10.0),
            );
            assert_eq!(ds.map(|v| v.re.to_bits()), s.map(f64::to_bits));
            let ((dq, dw), (q, w)) = (
                rt::rotation_offset(c(a), c(b), c(m), c(e), dprev),
                rt::rotation_offset(a, b, m, e, prev),
            );
            assert!(bits(dq, q) && bits(dw, w));
            assert!(bits(
                rt::back_calculate(c(a), c(b)),
                rt::back_calculate(a, b)
            ));
            assert!(bits(
                rt::integrate_higher(c(a), c(b), c(m), c(0.1), c(5.0), c(3.0)),
                rt::integrate_higher(a, b, m, 0.1, 5.0, 3.0)
            ));
            for h in [
                rt::Inverse::Tan,
                rt::Inverse::Sin,
                rt::Inverse::Exp,
                rt::Inverse::Tanh,
                rt::Inverse::OddPower(3),
            ] {
                let (dv, v) = (
                    rt::invert_saturating(h, c(a / 5.0), Some(c(m))),
                    rt::invert_saturating(h, a / 5.0, Some(m)),
                );
                assert_eq!(
                    dv.map(|(x, f)| (x.re.to_bits(), f)),
                    v.map(|(x, f)| (x.to_bits(), f))
                );
            }
            let mut dh = rt::History::<Dual>::new();
            let mut h = rt::History::<f64>::new();
            for v in [a, b] {
                dh.push(c(v));
                h.push(v);
                for o in [
                    Extrapolation::Zero,
                    Extrapolation::First,
                    Extrapolation::Second,
                    Extrapolation::Quadratic,
                ] {
                    for angle in [false, true] {
                        assert!(bits(
                            dh.extrapolate(c(m), o, angle),
                            h.extrapolate(m, o, angle)
                        ));
                    }
                }
            }
        }
    }

    /// The derivative a dual number carries through a runtime function is the function's
    /// (against central differences away from its branch points).
    #[test]
    fn runtime_functions_differentiate() {
        use labc_core::portable as rt;
        let fd = |f: &dyn Fn(f64) -> f64, x: f64| (f(x + 1e-6) - f(x - 1e-6)) / 2e-6;
        let (p1, p2, m) = (1.3, 0.4, 0.2);
        type Case<'a> = (&'a dyn Fn(Dual) -> Dual, &'a dyn Fn(f64) -> f64);
        let cases: [Case; 4] = [
            (
                &|t| {
                    rt::polar_angle(
                        Dual::from_f64(p1) + t,
                        Dual::from_f64(p2),
                        Dual::from_f64(m),
                        None,
                    )
                },
                &|t| rt::polar_angle(p1 + t, p2, m, None),
            ),
            (
                &|t| {
                    rt::chord_angle(
                        Dual::from_f64(p1),
                        Dual::from_f64(p2) + t,
                        Dual::from_f64(m),
                        None,
                    )
                },
                &|t| rt::chord_angle(p1, p2 + t, m, None),
            ),
            (
                &|t| {
                    rt::rotation_offset(
                        Dual::from_f64(p1),
                        Dual::from_f64(p2),
                        Dual::from_f64(0.3) + t,
                        Dual::from_f64(m),
                        None,
                    )
                    .0
                },
                &|t| rt::rotation_offset(p1, p2, 0.3 + t, m, None).0,
            ),
            (
                &|t| rt::invert(rt::Inverse::OddPower(3), Dual::from_f64(-0.7) + t, None).unwrap(),
                &|t| rt::invert(rt::Inverse::OddPower(3), -0.7 + t, None).unwrap(),
            ),
        ];
        for (i, (f, g)) in cases.iter().enumerate() {
            let d = f(Dual::new(0.0, 1.0)).eps;
            assert!(
                (d - fd(g, 0.0)).abs() < 1e-7,
                "case {i}: {d} vs {}",
                fd(g, 0.0)
            );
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

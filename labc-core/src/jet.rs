//! Second-order forward-mode differentiation: a value with its first and second derivative in
//! time, so that every reference trajectory gets exact `ż_ref` and `z̈_ref` from one formula.

use core::ops::{Add, Div, Mul, Neg, Sub};

/// `(f, f', f'')` at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jet {
    /// Value.
    pub v: f64,
    /// First derivative.
    pub d: f64,
    /// Second derivative.
    pub dd: f64,
}

impl Jet {
    /// The independent variable `t` (derivative 1).
    pub fn time(t: f64) -> Self {
        Jet {
            v: t,
            d: 1.0,
            dd: 0.0,
        }
    }

    /// A constant.
    pub fn constant(v: f64) -> Self {
        Jet { v, d: 0.0, dd: 0.0 }
    }

    /// Applies a scalar function with derivatives `(g(v), g'(v), g''(v))` by the chain rule.
    fn chain(self, g: f64, g1: f64, g2: f64) -> Self {
        Jet {
            v: g,
            d: g1 * self.d,
            dd: g2 * self.d * self.d + g1 * self.dd,
        }
    }

    /// `sin`.
    pub fn sin(self) -> Self {
        let (s, c) = self.v.sin_cos();
        self.chain(s, c, -s)
    }

    /// `cos`.
    pub fn cos(self) -> Self {
        let (s, c) = self.v.sin_cos();
        self.chain(c, -s, -c)
    }

    /// `1 / self`.
    pub fn recip(self) -> Self {
        let r = 1.0 / self.v;
        self.chain(r, -r * r, 2.0 * r * r * r)
    }
}

impl Add for Jet {
    type Output = Jet;
    fn add(self, o: Jet) -> Jet {
        Jet {
            v: self.v + o.v,
            d: self.d + o.d,
            dd: self.dd + o.dd,
        }
    }
}

impl Sub for Jet {
    type Output = Jet;
    fn sub(self, o: Jet) -> Jet {
        self + (-o)
    }
}

impl Neg for Jet {
    type Output = Jet;
    fn neg(self) -> Jet {
        Jet {
            v: -self.v,
            d: -self.d,
            dd: -self.dd,
        }
    }
}

impl Mul for Jet {
    type Output = Jet;
    fn mul(self, o: Jet) -> Jet {
        Jet {
            v: self.v * o.v,
            d: self.d * o.v + self.v * o.d,
            dd: self.dd * o.v + 2.0 * self.d * o.d + self.v * o.dd,
        }
    }
}

impl Mul<Jet> for f64 {
    type Output = Jet;
    fn mul(self, o: Jet) -> Jet {
        Jet {
            v: self * o.v,
            d: self * o.d,
            dd: self * o.dd,
        }
    }
}

impl Add<f64> for Jet {
    type Output = Jet;
    fn add(self, c: f64) -> Jet {
        Jet {
            v: self.v + c,
            ..self
        }
    }
}

impl Div for Jet {
    type Output = Jet;
    // The quotient rule, as the product with the reciprocal's jet.
    #[allow(clippy::suspicious_arithmetic_impl)]
    fn div(self, o: Jet) -> Jet {
        self * o.recip()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_closed_forms() {
        let t = 0.7;
        let j = Jet::time(t);
        let e = (2.0 * j).sin() * j / (j * j + 1.0);
        let f = |t: f64| (2.0 * t).sin() * t / (t * t + 1.0);
        let h = 1e-4;
        let d = (f(t + h) - f(t - h)) / (2.0 * h);
        let dd = (f(t + h) - 2.0 * f(t) + f(t - h)) / (h * h);
        assert!((e.v - f(t)).abs() < 1e-15);
        assert!((e.d - d).abs() < 1e-7);
        assert!((e.dd - dd).abs() < 1e-5);
    }
}

//! Extrapolation of the next sacrificed reference `z̄_ez,n+1` from its past values, paper eq. (30).

use crate::angle::wrap_pi;

/// Order of the extrapolation of eq. (30).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Extrapolation {
    /// `z̄_ez,n+1 = z̄_ez,n` (the paper's recommendation for small T).
    #[default]
    Zero,
    /// `z̄_ez,n+1 = 2 z̄_ez,n − z̄_ez,n−1`, eq. (23).
    First,
    /// `z̄_ez,n+1 = z̄_ez,n + Δ_n + (Δ_n − Δ_{n−1})/2`, the last line of (30) (a Taylor step
    /// with backward differences: it halves the first-order error but is not exact for
    /// quadratic sequences).
    Second,
    /// `z̄_ez,n+1 = 3 z̄_ez,n − 3 z̄_ez,n−1 + z̄_ez,n−2`, the exact extrapolation of a quadratic
    /// sequence (`z_n + Δ_n + (Δ_n − Δ_{n−1})`).
    Quadratic,
}

impl Extrapolation {
    /// Parses `zero`/`first`/`second` (or `0`/`1`/`2`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "zero" | "0" => Some(Extrapolation::Zero),
            "first" | "1" => Some(Extrapolation::First),
            "second" | "2" => Some(Extrapolation::Second),
            "quadratic" => Some(Extrapolation::Quadratic),
            _ => None,
        }
    }
}

/// The last two values of one sacrificed reference (`z̄_ez,n−1`, `z̄_ez,n−2`).
///
/// Until enough values are known, a lower order is used (order 0 at the first step). For angles
/// the differences are wrapped, so values on different 2π branches extrapolate correctly.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct History {
    values: [f64; 2],
    len: u8,
}

impl History {
    /// An empty history.
    pub const fn new() -> Self {
        History {
            values: [0.0; 2],
            len: 0,
        }
    }

    /// The most recent value, if any.
    #[inline]
    pub fn last(&self) -> Option<f64> {
        (self.len > 0).then_some(self.values[0])
    }

    /// Records `z̄_ez,n` once the step has succeeded.
    #[inline]
    pub fn push(&mut self, value: f64) {
        self.values[1] = self.values[0];
        self.values[0] = value;
        self.len = (self.len + 1).min(2);
    }

    /// Forgets every value.
    #[inline]
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// `z̄_ez,n+1` from `z̄_ez,n = now` and the stored past values, eq. (30).
    #[inline]
    pub fn extrapolate(&self, now: f64, order: Extrapolation, angle: bool) -> f64 {
        let diff = |a: f64, b: f64| if angle { wrap_pi(a - b) } else { a - b };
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
                    now + d1 + (d1 - d0) / 2.0
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::TAU;

    #[test]
    fn orders_match_eq_30() {
        let mut h = History::new();
        assert_eq!(h.extrapolate(1.0, Extrapolation::Second, false), 1.0);
        h.push(1.0);
        assert_eq!(h.extrapolate(2.0, Extrapolation::Second, false), 3.0);
        h.push(2.0);
        // z_{n-2} = 1, z_{n-1} = 2, z_n = 4: 4 + 2 + (4 − 2·2 + 1)/2 = 6.5
        assert_eq!(h.extrapolate(4.0, Extrapolation::Second, false), 6.5);
        assert_eq!(h.extrapolate(4.0, Extrapolation::First, false), 6.0);
        assert_eq!(h.extrapolate(4.0, Extrapolation::Zero, false), 4.0);
    }

    #[test]
    fn quadratic_extrapolation_is_exact_for_quadratics() {
        let z = |n: f64| 0.3 * n * n - 1.2 * n + 0.7;
        let mut h = History::new();
        h.push(z(0.0));
        h.push(z(1.0));
        let next = h.extrapolate(z(2.0), Extrapolation::Quadratic, false);
        assert!((next - z(3.0)).abs() < 1e-12, "{next} vs {}", z(3.0));
        // The paper's second order (30) is not exact here: its error is half the first order's
        // (the second difference 2a against a, for z = a n² + …).
        let second = h.extrapolate(z(2.0), Extrapolation::Second, false);
        let first = h.extrapolate(z(2.0), Extrapolation::First, false);
        let (e2, e1) = (z(3.0) - second, z(3.0) - first);
        assert!((e1 - 2.0 * 0.3).abs() < 1e-12, "{e1}");
        assert!((e2 - 0.5 * e1).abs() < 1e-12, "{e2} vs {e1}");
    }

    #[test]
    fn angle_differences_are_wrapped() {
        let mut h = History::new();
        h.push(0.1 + TAU);
        let next = h.extrapolate(0.2, Extrapolation::First, true);
        assert!((next - 0.3).abs() < 1e-12);
        let next = h.extrapolate(0.2, Extrapolation::First, false);
        assert!((next - (0.3 - TAU)).abs() < 1e-12);
    }
}

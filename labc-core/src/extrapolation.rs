//! Extrapolation of the next sacrificed reference `z̄_ez,n+1` from its past values, paper eq. (30).

pub use crate::portable::{Extrapolation, History};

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

//! Angles: wrapping, unwrapping to a branch, and the angle of a polar pair.

use core::f64::consts::{PI, TAU};

/// Wraps an angle into `[−π, π)`.
pub fn wrap_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

/// The representative of `angle` (mod 2π) nearest to `near`: `near + wrap(angle − near)`.
///
/// Used so that a sacrificed angle reference never jumps by 2π, however many turns the
/// measured angle has wound.
pub fn unwrap_near(angle: f64, near: f64) -> f64 {
    near + wrap_pi(angle - near)
}

/// The angle `q` of the polar pair `s cos q = p1`, `s sin q = p2` (paper eq. (27)), on the branch
/// nearest `measured`. When `(p1, p2)` is (numerically) zero the angle is undetermined
/// (`atan2(0, 0)`); the previous reference is then held, or the measured angle when there is none,
/// so that the heading does not snap to 0.
pub fn polar_angle(p1: f64, p2: f64, measured: f64, previous: Option<f64>) -> f64 {
    const TINY: f64 = 1e-12;
    if p1.hypot(p2) > TINY {
        unwrap_near(p2.atan2(p1), measured)
    } else {
        previous.map_or(measured, |p| unwrap_near(p, measured))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_and_unwrap() {
        assert!((wrap_pi(3.0 * PI) + PI).abs() < 1e-12);
        assert!((wrap_pi(0.5) - 0.5).abs() < 1e-15);
        let near = 1000.0 * PI + 0.1;
        let a = unwrap_near(0.2, near);
        assert!((a - near).abs() <= PI);
        assert!((wrap_pi(a) - 0.2).abs() < 1e-9);
    }

    #[test]
    fn polar_angle_holds_when_undetermined() {
        assert_eq!(polar_angle(0.0, 0.0, 0.3, None), 0.3);
        assert!((polar_angle(0.0, 0.0, 0.3, Some(0.5 + TAU)) - 0.5).abs() < 1e-12);
        assert!((polar_angle(0.0, 1.0, 0.0, None) - PI / 2.0).abs() < 1e-15);
        assert!((polar_angle(-1.0, -1e-3, 3.0, None) - (PI + 1e-3f64.atan2(1.0))).abs() < 1e-9);
    }
}

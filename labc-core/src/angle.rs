//! Angles: wrapping, unwrapping to a branch, and the angle of a polar pair.

use core::f64::consts::{PI, TAU};

/// Wraps an angle into `[−π, π)`. An angle already in range is returned unchanged (to the bit);
/// others are shifted by the whole number of turns `floor((a + π) / 2π)`, which is cheaper than a
/// floating-point remainder and lands on the same branch.
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    if (-PI..PI).contains(&a) {
        a
    } else {
        let w = a - TAU * ((a + PI) / TAU).floor();
        // Rounding can leave `w` a hair outside the interval; fold it back.
        if w >= PI {
            w - TAU
        } else if w < -PI {
            w + TAU
        } else {
            w
        }
    }
}

/// The representative of `angle` (mod 2π) nearest to `near`: `near + wrap(angle − near)`.
///
/// Used so that a sacrificed angle reference never jumps by 2π, however many turns the
/// measured angle has wound.
#[inline]
pub fn unwrap_near(angle: f64, near: f64) -> f64 {
    let d = angle - near;
    if (-PI..PI).contains(&d) {
        // Already the nearest branch: keep `angle` exactly rather than `near + (angle − near)`.
        angle
    } else {
        near + wrap_pi(d)
    }
}

/// The angle `q` of the polar pair `s cos q = p1`, `s sin q = p2` (paper eq. (27)), on the branch
/// nearest `measured`. When `(p1, p2)` is (numerically) zero the angle is undetermined
/// (`atan2(0, 0)`); the previous reference is then held, or the measured angle when there is none,
/// so that the heading does not snap to 0. "Numerically zero" is `|(p1, p2)| ≤ 1e-12`, tested on
/// the squared norm (no square root; the same decision as `hypot` except within rounding of the
/// threshold itself).
#[inline]
pub fn polar_angle(p1: f64, p2: f64, measured: f64, previous: Option<f64>) -> f64 {
    const TINY: f64 = 1e-12;
    if p1 * p1 + p2 * p2 > TINY * TINY {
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
    fn wrapping_agrees_with_the_remainder_definition() {
        // The old definition, (a + π) mod 2π − π, on many turns and on the interval's edges.
        let reference = |a: f64| (a + PI).rem_euclid(TAU) - PI;
        let mut a = -1000.0;
        while a < 1000.0 {
            let (w, r) = (wrap_pi(a), reference(a));
            assert!((-PI..PI).contains(&w), "{a} -> {w}");
            // Same branch: equal up to rounding (or both at the ±π seam).
            assert!(
                (w - r).abs() < 1e-9 || (w - r).abs() > TAU - 1e-9,
                "{a}: {w} vs {r}"
            );
            a += 0.0137;
        }
        for edge in [PI, -PI, 3.0 * PI, -3.0 * PI, TAU, 0.0, -0.0] {
            assert!((-PI..PI).contains(&wrap_pi(edge)), "{edge}");
        }
        assert_eq!(wrap_pi(1.25), 1.25);
        assert_eq!(unwrap_near(1.25, 1.0), 1.25);
        assert!((unwrap_near(0.1, 10.0 * TAU) - (10.0 * TAU + 0.1)).abs() < 1e-9);
        assert!((unwrap_near(PI - 0.01, -PI + 0.01) - (-PI - 0.01)).abs() < 1e-12);
    }

    #[test]
    fn polar_angle_holds_when_undetermined() {
        assert_eq!(polar_angle(0.0, 0.0, 0.3, None), 0.3);
        assert!((polar_angle(0.0, 0.0, 0.3, Some(0.5 + TAU)) - 0.5).abs() < 1e-12);
        assert!((polar_angle(0.0, 1.0, 0.0, None) - PI / 2.0).abs() < 1e-15);
        assert!((polar_angle(-1.0, -1e-3, 3.0, None) - (PI + 1e-3f64.atan2(1.0))).abs() < 1e-9);
    }
}

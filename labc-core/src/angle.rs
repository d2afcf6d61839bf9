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

/// The angle `q` and the magnitude `s ≥ 0` of a rotation with a known offset:
/// `R(q)·[s; w] = p`, i.e. `s cos q − w sin q = p1`, `s sin q + w cos q = p2` (the vessel's
/// position rows with the sway velocity `w` known). `s = √(|p|² − w²)` and
/// `q = atan2(p2, p1) − atan2(w, s)`, on the branch nearest `measured`. When `|p| < |w|` there is
/// no exact solution: the least-squares best `s = 0` (the rotation that points `w` along `p`) is
/// returned. When `p` and `w` are both numerically zero the angle is undetermined and the previous
/// reference (else the measured angle) is held, as in [`polar_angle`].
#[inline]
pub fn rotation_offset(
    p1: f64,
    p2: f64,
    w: f64,
    measured: f64,
    previous: Option<f64>,
) -> (f64, f64) {
    const TINY: f64 = 1e-12;
    let r2 = p1 * p1 + p2 * p2;
    let w2 = w * w;
    if r2 <= TINY * TINY && w2 <= TINY * TINY {
        let q = previous.map_or(measured, |p| unwrap_near(p, measured));
        return (q, 0.0);
    }
    let s = if r2 > w2 { (r2 - w2).sqrt() } else { 0.0 };
    let q = p2.atan2(p1) - w.atan2(s);
    (unwrap_near(q, measured), s)
}

/// A function whose inverse a generated controller applies (`a·h(s) + d = b`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Inverse {
    /// `tan`: `atan`, shifted by a multiple of π to the branch nearest the measured value.
    Tan,
    /// `atan`: `tan` on (−π/2, π/2).
    Atan,
    /// `sin`: `asin` on [−1, 1] (principal branch).
    Sin,
    /// `asin`: `sin` on [−π/2, π/2].
    Asin,
    /// `exp`: `ln` on (0, ∞).
    Exp,
    /// `ln`: `exp`.
    Ln,
    /// `sinh`: `asinh`.
    Sinh,
    /// `tanh`: `atanh` on (−1, 1).
    Tanh,
    /// `s^n`, `n` odd: the real `n`-th root.
    OddPower(i32),
}

/// `h⁻¹(y)`, or `None` when `y` is outside the range of `h` (or the result is not finite).
/// `measured` (when the unknown is a measured state) picks the branch of `tan`'s inverse.
pub fn invert(h: Inverse, y: f64, measured: Option<f64>) -> Option<f64> {
    use core::f64::consts::FRAC_PI_2;
    let v = match h {
        Inverse::Tan => {
            let a = y.atan();
            match measured {
                Some(m) => a + PI * ((m - a) / PI).round(),
                None => a,
            }
        }
        Inverse::Atan if y.abs() < FRAC_PI_2 => y.tan(),
        Inverse::Sin if y.abs() <= 1.0 => y.asin(),
        Inverse::Asin if y.abs() <= FRAC_PI_2 => y.sin(),
        Inverse::Exp if y > 0.0 => y.ln(),
        Inverse::Ln => y.exp(),
        Inverse::Sinh => y.asinh(),
        Inverse::Tanh if y.abs() < 1.0 => y.atanh(),
        Inverse::OddPower(n) => y.signum() * y.abs().powf(1.0 / f64::from(n)),
        _ => return None,
    };
    v.is_finite().then_some(v)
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
    fn rotation_offset_solves_the_vessel_rows() {
        let (s, w, q): (f64, f64, f64) = (1.3, -0.4, 0.7);
        let p1 = s * q.cos() - w * q.sin();
        let p2 = s * q.sin() + w * q.cos();
        let (qq, ss) = rotation_offset(p1, p2, w, 0.5 + TAU, None);
        assert!(
            (ss - s).abs() < 1e-12 && (qq - (q + TAU)).abs() < 1e-12,
            "{qq} {ss}"
        );
        // |p| < |w|: the least-squares best points w along p.
        let (qq, ss) = rotation_offset(0.1, 0.0, 1.0, 0.0, None);
        assert_eq!(ss, 0.0);
        assert!((qq + PI / 2.0).abs() < 1e-12);
        assert_eq!(rotation_offset(0.0, 0.0, 0.0, 0.3, Some(0.2)), (0.2, 0.0));
    }

    #[test]
    fn inverses_check_their_domains() {
        assert!(
            (invert(Inverse::Tan, 1.0, Some(PI + 0.1)).unwrap() - (PI / 4.0 + PI)).abs() < 1e-12
        );
        assert_eq!(invert(Inverse::Sin, 1.5, None), None);
        assert_eq!(invert(Inverse::Tanh, -1.0, None), None);
        assert_eq!(invert(Inverse::Exp, 0.0, None), None);
        assert!((invert(Inverse::OddPower(3), -8.0, None).unwrap() + 2.0).abs() < 1e-12);
        assert_eq!(invert(Inverse::Ln, 1e6, None), None);
    }

    #[test]
    fn polar_angle_holds_when_undetermined() {
        assert_eq!(polar_angle(0.0, 0.0, 0.3, None), 0.3);
        assert!((polar_angle(0.0, 0.0, 0.3, Some(0.5 + TAU)) - 0.5).abs() < 1e-12);
        assert!((polar_angle(0.0, 1.0, 0.0, None) - PI / 2.0).abs() < 1e-15);
        assert!((polar_angle(-1.0, -1e-3, 3.0, None) - (PI + 1e-3f64.atan2(1.0))).abs() < 1e-9);
    }
}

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

/// The heading at the end of the arc from the robot to a target point (the chord of an arc,
/// paper eqs. (41), (43)): with a constant speed and turn rate over the sample, a unicycle
/// starting at heading `measured` moves along a circular arc whose chord `p` makes the angle `α`
/// with the starting heading, and the arc turns by `2α`. The result is `measured + 2α`, with `α`
/// taken in `(−π/2, π/2]` (the target ahead is reached driving forward, one behind driving
/// backward), so the heading never jumps by 2π. When the chord `p = (p1, p2)` is numerically zero
/// (`|p| ≤ 1e-12`) every heading is consistent with standing still: the previous decision is held
/// (the measured heading when there is none), as in [`polar_angle`].
#[inline]
pub fn chord_angle(p1: f64, p2: f64, measured: f64, previous: Option<f64>) -> f64 {
    use core::f64::consts::FRAC_PI_2;
    const TINY: f64 = 1e-12;
    if p1 * p1 + p2 * p2 <= TINY * TINY {
        return previous.map_or(measured, |p| unwrap_near(p, measured));
    }
    let mut alpha = wrap_pi(p2.atan2(p1) - measured);
    if alpha > FRAC_PI_2 {
        alpha -= PI;
    } else if alpha <= -FRAC_PI_2 {
        alpha += PI;
    }
    measured + 2.0 * alpha
}

/// Below this `|sin α|` (the sine of the angle between the heading and the chord, about 0.57°)
/// [`chord_speed`] uses the arc-consistent form instead of paper eq. (44).
pub const CHORD_SIN_MIN: f64 = 1e-2;

/// The speed `s` that carries a unicycle along the chord `p = (p1, p2)` (the desired displacement
/// divided by `T`, in the pair's frame) while it turns by `2φ` in the sample, starting at heading
/// `theta`; `None` when the turn makes the chord unreachable (`sin φ ≈ 0` with `φ ≠ 0`: a half
/// turn or more per sample).
///
/// Where the chord is well off the heading (`|sin α| ≥` [`CHORD_SIN_MIN`], `α` the angle between
/// them) this is the paper's eq. (44), `s = φ |p|² / (p2 cos θ − p1 sin θ)` (with `φ = W T / 2`:
/// `V = W |Δ|² / (2 (Δy cos θ − Δx sin θ))`). Its denominator `|p| sin α` vanishes on straight
/// lines, where (44) is `0/0` or, when the turn `2φ` differs from the arc's `2α` (a damped heading
/// gain), unbounded. There the arc-consistent form is used instead: the least-squares speed along
/// the arc of turn `2φ`, `s = (p1 cos(θ + φ) + p2 sin(θ + φ)) · φ / sin φ` (a series near `φ = 0`),
/// which is `|p| φ / sin φ` when the chord lies along the arc and equals (44) whenever `φ = α`.
#[inline]
pub fn chord_speed(p1: f64, p2: f64, theta: f64, phi: f64) -> Option<f64> {
    let (sin_t, cos_t) = theta.sin_cos();
    let den = p2 * cos_t - p1 * sin_t;
    let n2 = p1 * p1 + p2 * p2;
    if den * den >= CHORD_SIN_MIN * CHORD_SIN_MIN * n2 && den != 0.0 {
        return Some(phi * n2 / den);
    }
    // φ / sin φ: a series below 1e-4 (error below 1e-17), else the ratio.
    let ratio = if phi.abs() < 1e-4 {
        let p2 = phi * phi;
        1.0 + p2 / 6.0 + 7.0 * p2 * p2 / 360.0
    } else {
        let s = phi.sin();
        if s.abs() < 1e-9 {
            return None;
        }
        phi / s
    };
    let (sin_a, cos_a) = (theta + phi).sin_cos();
    Some((p1 * cos_a + p2 * sin_a) * ratio)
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
    /// The exact displacement of a unicycle over `t` at constant speed `s` and turn rate `w`.
    /// (`(s/w)(sin(θ + wT) − sin θ, cos θ − cos(θ + wT))`, written without its cancellation.)
    fn arc(theta: f64, s: f64, w: f64, t: f64) -> [f64; 2] {
        let half = w * t / 2.0;
        let len = if w == 0.0 {
            s * t
        } else {
            2.0 * s * half.sin() / w
        };
        [len * (theta + half).cos(), len * (theta + half).sin()]
    }

    #[test]
    fn chord_of_an_arc_inverts_the_exact_unicycle_map() {
        let t = 0.1;
        for &(theta, s, w) in &[
            (0.3, 0.5, 1.2),
            (-2.0, 0.2, -3.0),
            (1.0 + 4.0 * TAU, 0.7, 0.4),
            (0.4, -0.3, 0.9), // backwards
            (2.5, 0.4, 1e-7), // nearly straight: the arc-consistent form
            (2.5, 0.4, 0.0),  // straight
            (0.1, 1.0, 25.0), // a sharp turn, 2φ = 2.5 rad
        ] {
            let d = arc(theta, s, w, t);
            let (p1, p2) = (d[0] / t, d[1] / t);
            let q = chord_angle(p1, p2, theta, None);
            assert!((q - (theta + w * t)).abs() < 1e-12, "{theta} {s} {w}: {q}");
            let v = chord_speed(p1, p2, theta, w * t / 2.0).unwrap();
            assert!((v - s).abs() < 1e-10, "{theta} {s} {w}: {v}");
        }
        // Standing still: the heading is held.
        assert_eq!(chord_angle(0.0, 0.0, 0.3, Some(0.5)), 0.5);
        assert_eq!(chord_speed(0.0, 0.0, 0.3, 0.2), Some(0.0));
        // A half turn per sample leaves no chord to follow.
        assert_eq!(chord_speed(1e-3, 0.0, 0.0, PI), None);
    }

    #[test]
    fn chord_speed_is_eq_44_off_the_heading_and_the_arc_form_on_it() {
        // Off the heading, eq. (44) with Δ = T p and W = 2 φ / T, whatever the turn.
        let (t, theta, p1, p2, phi) = (0.1f64, 0.2f64, 0.3f64, 0.4f64, 0.05f64);
        let (dx, dy, w) = (t * p1, t * p2, 2.0 * phi / t);
        let eq44 = (dx * dx + dy * dy) / (2.0 * (dy * theta.cos() - dx * theta.sin())) * w;
        assert!((chord_speed(p1, p2, theta, phi).unwrap() - eq44).abs() < 1e-12);
        // Along the heading with a turn that (44) would divide by zero for.
        let v = chord_speed(0.5, 0.0, 0.0, 0.01).unwrap();
        assert!(
            (v - 0.5 * 0.01f64.cos() * 0.01 / 0.01f64.sin()).abs() < 1e-15,
            "{v}"
        );
    }
}

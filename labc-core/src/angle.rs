//! Angles: wrapping, unwrapping to a branch, and the angle of a polar pair.

pub use crate::portable::{
    chord_angle, chord_speed, invert, invert_saturating, polar_angle, rotation_offset, unwrap_near,
    wrap_pi, Inverse, CHORD_SIN_MIN,
};

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::{PI, TAU};

    #[test]
    fn wrap_and_unwrap() {
        assert!((wrap_pi(3.0 * PI) + PI).abs() < 1e-12);
        assert!((wrap_pi(0.5f64) - 0.5).abs() < 1e-15);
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
        assert!((invert(Inverse::OddPower(3), -8.0f64, None).unwrap() + 2.0).abs() < 1e-12);
        assert_eq!(invert(Inverse::Ln, 1e6, None), None);
    }

    #[test]
    fn saturating_inverses_take_the_nearest_value_in_range() {
        use core::f64::consts::FRAC_PI_2;
        let sat = |h, y| invert_saturating(h, y, None).unwrap();
        // Inside the range: the exact inverse, not flagged.
        assert_eq!(sat(Inverse::Sin, 0.5), (0.5f64.asin(), false));
        assert_eq!(sat(Inverse::Exp, 2.0), (2.0f64.ln(), false));
        // Outside: the inverse at the nearest edge, flagged; the residual |h(s) − y| is the
        // least possible.
        assert_eq!(sat(Inverse::Sin, 1.5), (FRAC_PI_2, true));
        assert_eq!(sat(Inverse::Sin, -7.0), (-FRAC_PI_2, true));
        assert_eq!(sat(Inverse::Asin, 2.0), (1.0, true));
        for (h, y) in [
            (Inverse::Tanh, 1.0),
            (Inverse::Tanh, -3.0),
            (Inverse::Exp, 0.0),
            (Inverse::Exp, -1.0),
            (Inverse::Atan, 2.0),
            (Inverse::Atan, -FRAC_PI_2),
            (Inverse::Ln, 1e6),
        ] {
            let (s, moved) = sat(h, y);
            assert!(moved && s.is_finite(), "{h:?} {y}: {s}");
        }
        let (s, _) = sat(Inverse::Tanh, 1.0);
        assert!(s > 18.0 && s.tanh() < 1.0);
        assert!(sat(Inverse::Atan, 2.0).0 > 1e15);
        assert!(sat(Inverse::Atan, -2.0).0 < -1e15);
        assert_eq!(invert_saturating(Inverse::Sin, f64::NAN, None), None);
        assert_eq!(invert_saturating(Inverse::Sin, f64::INFINITY, None), None);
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

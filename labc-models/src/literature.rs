//! The literature controllers C6 and C7 of the paper's comparison (Table 1), beside C8
//! ([`crate::Kanayama`]), for the unicycle `ẋ = v cos ψ, ẏ = v sin ψ, ψ̇ = w`.
//!
//! - **C6, point-ahead with saturated gains** (Resende et al.; Martins et al. 2008): the point
//!   `h = (x + a cos ψ, y + a sin ψ)` a distance `a` ahead of the axle has `ḣ = C [v; w]` with
//!   `C = [cos ψ, −a sin ψ; sin ψ, a cos ψ]`, invertible for `a > 0`, so
//!   `[v; w] = C⁻¹ (ż_ref + [l_x tanh(k_x e_x / l_x); l_y tanh(k_y e_y / l_y)])`, `e = z_ref − h`.
//!   The cited paper schedules its gains with fuzzy rules that are not public; here `k` and `l`
//!   are constants (one per axis pair, the same for x and y), tuned like every other controller.
//! - **C7, VFO-type** (Michałek & Kozłowski): a convergence vector field
//!   `h = k_p e + ż_ref` (`e = z_ref − z` of the axle point), the heading it points to
//!   `ψ_a = atan2(h_y, h_x)`, `v = h_x cos ψ + h_y sin ψ` and `w = k_ψ (ψ_a − ψ) + ψ̇_a`, with
//!   `ψ̇_a = (h_x ḣ_y − h_y ḣ_x) / |h|²` and `ḣ = k_p (ż_ref − ż) + z̈_ref`, `ż` from this step's
//!   `v` (the model's velocity). Public code uses `k_p = 1`, `k_ψ = 2 k_p`.
//!
//! Both read the reference's rate (and C7 its acceleration) from the harness, as C8 does.

use labc_core::angle::wrap_pi;
use labc_core::{DesignError, StepError};

fn check_positive(name: &'static str, value: f64) -> Result<f64, DesignError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(DesignError::InvalidGain { name, value })
    }
}

/// Every input of a step finite, or the error naming the first that is not.
fn check_finite(values: &[(&'static str, &'static str, f64)]) -> Result<(), StepError> {
    for &(what, name, value) in values {
        if !value.is_finite() {
            return Err(StepError::NonFinite { what, name, value });
        }
    }
    Ok(())
}

/// Gains of [`PointAhead`] (C6).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointAheadGains {
    /// `k` of `l tanh(k e / l)` (1/s), both axes.
    pub k: f64,
    /// `l`, the largest corrective speed (m/s), both axes.
    pub l: f64,
    /// The point-ahead distance `a` (m).
    pub a: f64,
}

impl Default for PointAheadGains {
    /// `k = 1`, `l = 0.5`, `a = 0.2`: untuned starting values (scenario files hold the tuned
    /// ones).
    fn default() -> Self {
        PointAheadGains {
            k: 1.0,
            l: 0.5,
            a: 0.2,
        }
    }
}

/// C6: the point-ahead controller with saturated (`tanh`) gains.
#[derive(Clone, Debug)]
pub struct PointAhead {
    gains: PointAheadGains,
    period: f64,
}

impl PointAhead {
    /// Builds the controller.
    ///
    /// # Errors
    /// When a gain, the distance or the period is not finite and positive.
    pub fn new(gains: PointAheadGains, period: f64) -> Result<Self, DesignError> {
        check_positive("k", gains.k)?;
        check_positive("l", gains.l)?;
        check_positive("a", gains.a)?;
        labc_core::model::check_period(period)?;
        Ok(PointAhead { gains, period })
    }

    /// The command `[v, w]` for the pose `(x, y, ψ)`, the reference position and rate.
    ///
    /// # Errors
    /// [`StepError::NonFinite`] when an input is not finite.
    pub fn command(
        &self,
        pose: [f64; 3],
        r: [f64; 2],
        r_dot: [f64; 2],
    ) -> Result<[f64; 2], StepError> {
        check_finite(&[
            ("state", "x", pose[0]),
            ("state", "y", pose[1]),
            ("state", "theta", pose[2]),
            ("reference", "x", r[0]),
            ("reference", "y", r[1]),
            ("reference rate", "x", r_dot[0]),
            ("reference rate", "y", r_dot[1]),
        ])?;
        let PointAheadGains { k, l, a } = self.gains;
        let (s, c) = pose[2].sin_cos();
        let e = [r[0] - (pose[0] + a * c), r[1] - (pose[1] + a * s)];
        let q = [
            r_dot[0] + l * (k * e[0] / l).tanh(),
            r_dot[1] + l * (k * e[1] / l).tanh(),
        ];
        // C⁻¹ = [cos ψ, sin ψ; −sin ψ / a, cos ψ / a].
        Ok([c * q[0] + s * q[1], (-s * q[0] + c * q[1]) / a])
    }
}

/// Gains of [`Vfo`] (C7).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VfoGains {
    /// `k_p` (1/s).
    pub kp: f64,
    /// `k_ψ` (1/s).
    pub kpsi: f64,
}

impl Default for VfoGains {
    /// `k_p = 1`, `k_ψ = 2`: the values of the public implementation.
    fn default() -> Self {
        VfoGains { kp: 1.0, kpsi: 2.0 }
    }
}

/// C7: the VFO-type tracking controller.
#[derive(Clone, Debug)]
pub struct Vfo {
    gains: VfoGains,
    period: f64,
    /// The last auxiliary heading, held while `h` vanishes.
    last_heading: Option<f64>,
}

impl Vfo {
    /// Builds the controller.
    ///
    /// # Errors
    /// When a gain or the period is not finite and positive.
    pub fn new(gains: VfoGains, period: f64) -> Result<Self, DesignError> {
        check_positive("kp", gains.kp)?;
        check_positive("kpsi", gains.kpsi)?;
        labc_core::model::check_period(period)?;
        Ok(Vfo {
            gains,
            period,
            last_heading: None,
        })
    }

    /// The command `[v, w]` for the pose, the reference position, rate and acceleration.
    /// Where `h` vanishes (on the reference, with the reference at rest) the auxiliary heading is
    /// held (the last one, else the robot's) and its rate is 0.
    ///
    /// # Errors
    /// [`StepError::NonFinite`] when an input is not finite.
    pub fn command(
        &mut self,
        pose: [f64; 3],
        r: [f64; 2],
        r_dot: [f64; 2],
        r_ddot: [f64; 2],
    ) -> Result<[f64; 2], StepError> {
        check_finite(&[
            ("state", "x", pose[0]),
            ("state", "y", pose[1]),
            ("state", "theta", pose[2]),
            ("reference", "x", r[0]),
            ("reference", "y", r[1]),
            ("reference rate", "x", r_dot[0]),
            ("reference rate", "y", r_dot[1]),
            ("reference acceleration", "x", r_ddot[0]),
            ("reference acceleration", "y", r_ddot[1]),
        ])?;
        let VfoGains { kp, kpsi } = self.gains;
        let psi = pose[2];
        let (s, c) = psi.sin_cos();
        let e = [r[0] - pose[0], r[1] - pose[1]];
        let h = [kp * e[0] + r_dot[0], kp * e[1] + r_dot[1]];
        let v = h[0] * c + h[1] * s;
        let h2 = h[0] * h[0] + h[1] * h[1];
        let (psi_a, psi_a_dot) = if h2 > 1e-18 {
            let z_dot = [v * c, v * s];
            let h_dot = [
                kp * (r_dot[0] - z_dot[0]) + r_ddot[0],
                kp * (r_dot[1] - z_dot[1]) + r_ddot[1],
            ];
            (h[1].atan2(h[0]), (h[0] * h_dot[1] - h[1] * h_dot[0]) / h2)
        } else {
            (self.last_heading.unwrap_or(psi), 0.0)
        };
        self.last_heading = Some(psi_a);
        let w = kpsi * wrap_pi(psi_a - psi) + psi_a_dot;
        Ok([v, w])
    }
}

unicycle_controller!(
    PointAhead,
    |c, s, r| c.command(s, [r.now[0], r.now[1]], [r.rate[0], r.rate[1]]),
    |_| {}
);
unicycle_controller!(
    Vfo,
    |c, s, r| c.command(
        s,
        [r.now[0], r.now[1]],
        [r.rate[0], r.rate[1]],
        [r.accel[0], r.accel[1]]
    ),
    |c| c.last_heading = None
);

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn point_ahead_inverts_the_point_kinematics() {
        // ḣ = C [v; w]: the command makes the point ahead move at ż_ref + the saturated
        // correction.
        let g = PointAheadGains {
            k: 0.8,
            l: 0.3,
            a: 0.2,
        };
        let c = PointAhead::new(g, 0.1).unwrap();
        let (pose, r, rd) = ([0.3, -0.2, 0.7], [1.0, 0.5], [0.2, -0.1]);
        let u = c.command(pose, r, rd).unwrap();
        let (s, co) = pose[2].sin_cos();
        let h_dot = [u[0] * co - g.a * u[1] * s, u[0] * s + g.a * u[1] * co];
        let e = [r[0] - pose[0] - g.a * co, r[1] - pose[1] - g.a * s];
        for i in 0..2 {
            let want = rd[i] + g.l * (g.k * e[i] / g.l).tanh();
            assert!((h_dot[i] - want).abs() < 1e-12, "{h_dot:?}");
        }
        // Far away, the correction saturates at l.
        let u = c
            .command([0.0, 0.0, 0.0], [100.0, 0.0], [0.0, 0.0])
            .unwrap();
        assert!((u[0] - g.l).abs() < 1e-9 && u[1].abs() < 1e-9);
    }

    #[test]
    fn vfo_follows_its_field_and_holds_a_vanishing_heading() {
        let mut c = Vfo::new(VfoGains::default(), 0.1).unwrap();
        // On a straight reference, on it and aligned: v = the reference speed, w = 0.
        let u = c
            .command([1.0, 2.0, 0.0], [1.0, 2.0], [0.5, 0.0], [0.0, 0.0])
            .unwrap();
        assert!((u[0] - 0.5).abs() < 1e-15 && u[1].abs() < 1e-15);
        // A reference to the left: h points up, w turns toward it at k_ψ·π/2.
        let u = c
            .command([0.0, 0.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0])
            .unwrap();
        assert!(u[0].abs() < 1e-12);
        assert!((u[1] - 2.0 * FRAC_PI_2).abs() < 1e-12, "{u:?}");
        // At rest on the reference: h = 0, the last heading (π/2) is held, no feed-forward.
        let u = c
            .command([0.0, 1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0])
            .unwrap();
        assert!(u[0].abs() < 1e-15 && (u[1] - 2.0 * FRAC_PI_2).abs() < 1e-12);
        assert!(Vfo::new(VfoGains { kp: 0.0, kpsi: 1.0 }, 0.1).is_err());
        assert!(c
            .command([f64::NAN, 0.0, 0.0], [0.0; 2], [0.0; 2], [0.0; 2])
            .is_err());
    }
}

//! The literature controller C8: Kanayama, Kimura, Miyazaki and Noguchi (1990), paper Table 1.
//!
//! With body-frame errors `x_e = cos θ (x_r − x) + sin θ (y_r − y)`,
//! `y_e = −sin θ (x_r − x) + cos θ (y_r − y)`, `e_θ = θ_r − θ` (wrapped to `[−π, π)`),
//! `v = v_r cos e_θ + k_x x_e`, `w = w_r + v_r (k_y y_e + k_θ sin e_θ)`,
//! where the reference velocity `v_r`, heading `θ_r` and turn rate `w_r` come from the reference's
//! first and second derivatives.

use labc_core::angle::wrap_pi;
use labc_core::{DesignError, StepError};

/// Gains of [`Kanayama`] (`k_x` in 1/s, `k_y` in 1/m², `k_θ` in 1/m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KanayamaGains {
    /// Along-track gain.
    pub kx: f64,
    /// Cross-track gain.
    pub ky: f64,
    /// Heading gain.
    pub ktheta: f64,
}

impl Default for KanayamaGains {
    /// `k_x = 3, k_y = 9, k_θ = 6` (critically damped heading/cross-track pair, `k_θ = 2√k_y`),
    /// chosen for T = 0.1 s; not tuned by the fair-comparison procedure yet.
    fn default() -> Self {
        KanayamaGains {
            kx: 3.0,
            ky: 9.0,
            ktheta: 6.0,
        }
    }
}

/// The Kanayama et al. (1990) tracking controller for the unicycle (C8).
#[derive(Clone, Debug)]
pub struct Kanayama {
    gains: KanayamaGains,
    period: f64,
}

impl Kanayama {
    /// Builds the controller.
    ///
    /// # Errors
    /// When a gain is not finite and positive, or the period is not finite and positive.
    pub fn new(gains: KanayamaGains, period: f64) -> Result<Self, DesignError> {
        for (name, value) in [("kx", gains.kx), ("ky", gains.ky), ("ktheta", gains.ktheta)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(DesignError::InvalidGain { name, value });
            }
        }
        labc_core::model::check_period(period)?;
        Ok(Kanayama { gains, period })
    }

    /// The command `[v, w]` for measured pose `(x, y, θ)` and reference position, velocity and
    /// acceleration.
    ///
    /// # Errors
    /// [`StepError::NonFinite`] when an input is not finite.
    pub fn command(
        &self,
        pose: [f64; 3],
        r: [f64; 2],
        r_dot: [f64; 2],
        r_ddot: [f64; 2],
    ) -> Result<[f64; 2], StepError> {
        let checks = [
            ("state", "x", pose[0]),
            ("state", "y", pose[1]),
            ("state", "theta", pose[2]),
            ("reference", "x", r[0]),
            ("reference", "y", r[1]),
            ("reference rate", "x", r_dot[0]),
            ("reference rate", "y", r_dot[1]),
            ("reference acceleration", "x", r_ddot[0]),
            ("reference acceleration", "y", r_ddot[1]),
        ];
        for (what, name, value) in checks {
            if !value.is_finite() {
                return Err(StepError::NonFinite { what, name, value });
            }
        }
        let [x, y, theta] = pose;
        let speed2 = r_dot[0] * r_dot[0] + r_dot[1] * r_dot[1];
        let v_r = speed2.sqrt();
        // A stopped reference has no heading: hold the robot's and do not turn.
        let (theta_r, w_r) = if v_r > 1e-9 {
            (
                r_dot[1].atan2(r_dot[0]),
                (r_dot[0] * r_ddot[1] - r_dot[1] * r_ddot[0]) / speed2,
            )
        } else {
            (theta, 0.0)
        };
        let (s, c) = theta.sin_cos();
        let (dx, dy) = (r[0] - x, r[1] - y);
        let x_e = c * dx + s * dy;
        let y_e = -s * dx + c * dy;
        let e_theta = wrap_pi(theta_r - theta);
        let g = self.gains;
        let v = v_r * e_theta.cos() + g.kx * x_e;
        let w = w_r + v_r * (g.ky * y_e + g.ktheta * e_theta.sin());
        Ok([v, w])
    }
}

unicycle_controller!(
    Kanayama,
    |c, s, r| c.command(
        s,
        [r.now[0], r.now[1]],
        [r.rate[0], r.rate[1]],
        [r.accel[0], r.accel[1]]
    ),
    |_| {}
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_a_straight_reference_with_zero_error_commands_the_reference_velocity() {
        let k = Kanayama::new(KanayamaGains::default(), 0.1).unwrap();
        let u = k
            .command([1.0, 2.0, 0.0], [1.0, 2.0], [0.5, 0.0], [0.0, 0.0])
            .unwrap();
        assert!((u[0] - 0.5).abs() < 1e-15 && u[1].abs() < 1e-15);
        // Body-frame lateral error to the left turns left.
        let u = k
            .command([0.0, 0.0, 0.0], [0.0, 0.1], [0.5, 0.0], [0.0, 0.0])
            .unwrap();
        assert!((u[1] - 0.5 * 9.0 * 0.1).abs() < 1e-12);
        // On a circle of radius 2 at 0.5 m/s, w_r = 0.25 rad/s.
        let u = k
            .command(
                [2.0, 0.0, std::f64::consts::FRAC_PI_2],
                [2.0, 0.0],
                [0.0, 0.5],
                [-0.125, 0.0],
            )
            .unwrap();
        assert!((u[1] - 0.25).abs() < 1e-12 && (u[0] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_gains_and_inputs() {
        assert!(Kanayama::new(
            KanayamaGains {
                kx: -1.0,
                ..Default::default()
            },
            0.1
        )
        .is_err());
        assert!(Kanayama::new(
            KanayamaGains {
                ky: f64::NAN,
                ..Default::default()
            },
            0.1
        )
        .is_err());
        let k = Kanayama::new(KanayamaGains::default(), 0.1).unwrap();
        assert!(k
            .command([f64::NAN, 0.0, 0.0], [0.0; 2], [0.0; 2], [0.0; 2])
            .is_err());
    }
}

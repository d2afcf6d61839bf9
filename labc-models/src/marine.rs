//! A standard marine tracking controller for the [`crate::Vessel`], the comparison for its LABC
//! controller: line-of-sight (LOS) guidance with PID surge and heading control (Fossen,
//! *Handbook of Marine Craft Hydrodynamics and Motion Control*, ch. 10 and 12).
//!
//! - **Guidance.** With the path angle `γ = atan2(ẏ_ref, ẋ_ref)` at the reference point, the
//!   along- and cross-track errors `s = cos γ Δx + sin γ Δy`, `e = −sin γ Δx + cos γ Δy`
//!   (`Δ = z_ref − z`), the desired heading is `ψ_d = γ + atan(e / Δ_L)` (look-ahead distance
//!   `Δ_L`) and the desired surge speed `u_d = |ż_ref| + k_s s`, within `[0, u_max]`.
//! - **Surge PID with feed-forward.** `τ_u = d11 u_d + m11 (k_pu ẽ_u + k_iu ∫ẽ_u)`, `ẽ_u = u_d − u`.
//! - **Heading PID.** `τ_r = m33 (k_pψ ẽ_ψ + k_iψ ∫ẽ_ψ − k_dψ r)`, `ẽ_ψ = wrap(ψ_d − ψ)`.
//!
//! The model constants `m11, d11, m33` are the design model's (nominal) values; the integrals
//! are clamped (anti-windup) so that each alone asks at most its actuator limit.

use crate::vessel::{Vessel, VESSEL_LIMITS};
use labc_core::angle::wrap_pi;
use labc_core::{ControlError, Controller, DesignError, StepError, StepInput};

const STATES: [&str; 6] = ["x", "y", "psi", "u", "v", "r"];
const INPUTS: [&str; 2] = ["tau_u", "tau_r"];
const TRACKED: [&str; 2] = ["x", "y"];

/// Gains of [`LosPid`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LosPidGains {
    /// Look-ahead distance `Δ_L` (m).
    pub lookahead: f64,
    /// Along-track gain `k_s` (1/s).
    pub ks: f64,
    /// Surge proportional gain `k_pu` (1/s).
    pub kpu: f64,
    /// Surge integral gain `k_iu` (1/s²).
    pub kiu: f64,
    /// Heading proportional gain `k_pψ` (1/s²).
    pub kppsi: f64,
    /// Heading integral gain `k_iψ` (1/s³).
    pub kipsi: f64,
    /// Heading derivative (yaw-rate) gain `k_dψ` (1/s).
    pub kdpsi: f64,
}

impl Default for LosPidGains {
    /// A starting point for the model ship: heading loop `ψ̈ = k_pψ ẽ − k_dψ r`
    /// (`ω_n ≈ 1.4 rad/s`, `ζ ≈ 1.1`, stiff enough against its destabilising Munk moment
    /// `(m11 − m22) u v`; with `k_pψ = 0.5` it spins), surge loop 1/s, look-ahead 5 m; untuned.
    fn default() -> Self {
        LosPidGains {
            lookahead: 5.0,
            ks: 0.1,
            kpu: 1.0,
            kiu: 0.1,
            kppsi: 2.0,
            kipsi: 0.02,
            kdpsi: 3.0,
        }
    }
}

/// Line-of-sight guidance with PID surge and heading control.
#[derive(Clone, Debug)]
pub struct LosPid {
    model: Vessel,
    gains: LosPidGains,
    period: f64,
    /// The largest desired surge speed (m/s).
    u_max: f64,
    int_u: f64,
    int_psi: f64,
}

impl LosPid {
    /// Builds the controller for the design model `model`.
    ///
    /// # Errors
    /// When a gain or the period is not finite and positive (the integral gains may be 0).
    pub fn new(model: Vessel, gains: LosPidGains, period: f64) -> Result<Self, DesignError> {
        let g = gains;
        for (name, value, zero) in [
            ("lookahead", g.lookahead, false),
            ("ks", g.ks, true),
            ("kpu", g.kpu, false),
            ("kiu", g.kiu, true),
            ("kppsi", g.kppsi, false),
            ("kipsi", g.kipsi, true),
            ("kdpsi", g.kdpsi, true),
        ] {
            if !(value.is_finite() && (value > 0.0 || (zero && value == 0.0))) {
                return Err(DesignError::InvalidGain { name, value });
            }
        }
        labc_core::model::check_period(period)?;
        Ok(LosPid {
            model,
            gains,
            period,
            u_max: 3.0,
            int_u: 0.0,
            int_psi: 0.0,
        })
    }

    /// The command `[τ_u, τ_r]` for the state `(x, y, ψ, u, v, r)` and the reference position
    /// and rate; the integrals advance by one period.
    ///
    /// # Errors
    /// [`StepError::NonFinite`] when an input is not finite (the integrals are then unchanged).
    pub fn command(
        &mut self,
        x: &[f64],
        r: [f64; 2],
        r_dot: [f64; 2],
    ) -> Result<[f64; 2], StepError> {
        for (i, &value) in x.iter().enumerate().take(6) {
            if !value.is_finite() {
                return Err(StepError::NonFinite {
                    what: "state",
                    name: STATES[i],
                    value,
                });
            }
        }
        for (name, value) in [
            ("x", r[0]),
            ("y", r[1]),
            ("x rate", r_dot[0]),
            ("y rate", r_dot[1]),
        ] {
            if !value.is_finite() {
                return Err(StepError::NonFinite {
                    what: "reference",
                    name,
                    value,
                });
            }
        }
        let g = self.gains;
        let m = self.model;
        let (psi, u, yaw_rate) = (x[2], x[3], x[5]);
        let speed = r_dot[0].hypot(r_dot[1]);
        let gamma = if speed > 1e-9 {
            r_dot[1].atan2(r_dot[0])
        } else {
            psi
        };
        let (sg, cg) = gamma.sin_cos();
        let (dx, dy) = (r[0] - x[0], r[1] - x[1]);
        let along = cg * dx + sg * dy;
        let cross = -sg * dx + cg * dy;
        let psi_d = gamma + (cross / g.lookahead).atan();
        let u_d = (speed + g.ks * along).clamp(0.0, self.u_max);
        let e_u = u_d - u;
        let e_psi = wrap_pi(psi_d - psi);
        // Anti-windup: each integral term alone within its actuator's limit.
        let lim_u = VESSEL_LIMITS[0] / m.m11 / g.kiu.max(1e-12);
        let lim_psi = VESSEL_LIMITS[1] / m.m33 / g.kipsi.max(1e-12);
        self.int_u = (self.int_u + self.period * e_u).clamp(-lim_u, lim_u);
        self.int_psi = (self.int_psi + self.period * e_psi).clamp(-lim_psi, lim_psi);
        let tau_u = m.d11 * u_d + m.m11 * (g.kpu * e_u + g.kiu * self.int_u);
        let tau_r = m.m33 * (g.kppsi * e_psi + g.kipsi * self.int_psi - g.kdpsi * yaw_rate);
        Ok([tau_u, tau_r])
    }
}

impl Controller for LosPid {
    fn state_names(&self) -> &'static [&'static str] {
        &STATES
    }
    fn input_names(&self) -> &'static [&'static str] {
        &INPUTS
    }
    fn tracked_names(&self) -> &'static [&'static str] {
        &TRACKED
    }
    fn period(&self) -> f64 {
        self.period
    }
    fn reset(&mut self) {
        self.int_u = 0.0;
        self.int_psi = 0.0;
    }
    fn step(&mut self, input: &StepInput<'_>, command: &mut [f64]) -> Result<(), ControlError> {
        let r = input.reference;
        let u = self.command(input.state, [r.now[0], r.now[1]], [r.rate[0], r.rate[1]])?;
        command.copy_from_slice(&u);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_the_path_at_speed_it_asks_for_the_drag_and_no_turn() {
        let mut c = LosPid::new(Vessel::NOMINAL, LosPidGains::default(), 0.1).unwrap();
        // On a straight path along x at 1 m/s, at the reference, aligned, at speed.
        let u = c
            .command(&[3.0, 0.0, 0.0, 1.0, 0.0, 0.0], [3.0, 0.0], [1.0, 0.0])
            .unwrap();
        assert!((u[0] - Vessel::NOMINAL.d11).abs() < 1e-12, "{u:?}");
        assert!(u[1].abs() < 1e-12);
        // 2 m to the left of it: LOS heading atan(2 / 5) to the left, a positive yaw moment.
        c.reset();
        let u = c
            .command(&[3.0, -2.0, 0.0, 1.0, 0.0, 0.0], [3.0, 0.0], [1.0, 0.0])
            .unwrap();
        let want = Vessel::NOMINAL.m33
            * (2.0 * (2.0f64 / 5.0).atan() + 0.02 * 0.1 * (2.0f64 / 5.0).atan());
        assert!((u[1] - want).abs() < 1e-9, "{u:?} vs {want}");
        assert!(LosPid::new(
            Vessel::NOMINAL,
            LosPidGains {
                lookahead: 0.0,
                ..Default::default()
            },
            0.1
        )
        .is_err());
    }
}

//! A 3-DOF surface vessel (underactuated: no sway force), with its Euler LABC controller.

use labc_macros::labc_model;

labc_model! {
    /// Surface vessel, body-frame velocities `u` (surge), `v` (sway), `r` (yaw rate), heading `ψ`:
    /// `ẋ = u cos ψ − v sin ψ`, `ẏ = u sin ψ + v cos ψ`, `ψ̇ = r`,
    /// `u̇ = (m22 v r − d11 u + τu)/m11`, `v̇ = (−m11 u r − d22 v)/m22`,
    /// `ṙ = ((m11 − m22) u v − d33 r + τr)/m33`. [`Vessel::NOMINAL`] holds a typical model ship.
    ///
    /// Its controller [`VesselController`] tracks x, y. Level 1: the x, y rows hold no input and,
    /// with the measured sway `v` as a known offset, decide `ψ_ez` and `u_ez` (rotation with a
    /// known offset: `u_ez = √(|b|² − v²)`, `ψ_ez = atan2(b_y, b_x) − atan2(v, u_ez)`; when
    /// `|b| < |v|` no exact solution exists and the least-squares best `u_ez = 0` is used).
    /// Level 2: the ψ row decides `r_ez`, the u row decides `τu`. Level 3: the r row decides `τr`.
    /// The sway `v` is internal dynamics: no input reaches it except through states already used.
    ///
    /// Stability (`labc check`, on this Euler model with [`Vessel::NOMINAL`], linearised about a
    /// line at 0.3 m/s, T = 0.1 s, first-order extrapolation): only uniform gains of at least
    /// 0.95 are stable (smallest ρ 0.979 at 0.97); three levels and the sway's internal dynamics
    /// leave little room. About the vessel scenario's line at 1.1 m/s no gain up to 0.95 brings
    /// ρ to 0.97 with first-order extrapolation (gains tuned for the cost alone give 1.035, and
    /// the yaw moment chatters between its limits); with zero-order extrapolation a fast
    /// heading gain over a slow yaw-rate gain does, and `scenarios/vessel.toml` uses that.
    pub struct Vessel;
    params { m11, m22, m33, d11, d22, d33 }
    states { x, y, psi, u, v, r }
    inputs { tau_u, tau_r }
    dynamics {
        der(x) = u * cos(psi) - v * sin(psi);
        der(y) = u * sin(psi) + v * cos(psi);
        der(psi) = r;
        der(u) = (m22 * v * r - d11 * u + tau_u) / m11;
        der(v) = (-m11 * u * r - d22 * v) / m22;
        der(r) = ((m11 - m22) * u * v - d33 * r + tau_r) / m33;
    }
    tracked { x, y }
    sacrificed { psi, u, r }
    internal { v }
    discretization = euler;
    extrapolation = zero;
    crate = ::labc_core;
}

labc_model! {
    /// The surface vessel of [`Vessel`] with the predictive (lead-shifted) Euler design of the
    /// same three levels: its controller [`VesselPredictiveController`] aims the x, y rows at
    /// `n + 3` from the model's prediction of the position at `n + 2` (the first sample at which
    /// this step's moment can still turn the heading), the ψ and u rows at `n + 2` and `n + 1`,
    /// the r row at `n + 1`, and keeps its past decisions instead of extrapolating them. The
    /// sway two samples ahead depends on this step's own decisions (a circular prediction): it
    /// is solved by passes over the step with a Newton step between them, the first from the
    /// previous command. It reads the references up to `z_ref,n+3` (`PREVIEW = 3`).
    ///
    /// Stability (`labc check`, on this Euler model with [`Vessel::NOMINAL`], linearised about a
    /// line): ρ is the larger of the gains and the floor of the sway's own decay,
    /// `1 − T d22 / (m22 − m11) = 0.8` at T = 0.1 s, which no design of this kind moves; the
    /// per-step design [`Vessel`] is stable only from uniform gains of about 0.95.
    pub struct VesselPredictive;
    params { m11, m22, m33, d11, d22, d33 }
    states { x, y, psi, u, v, r }
    inputs { tau_u, tau_r }
    dynamics {
        der(x) = u * cos(psi) - v * sin(psi);
        der(y) = u * sin(psi) + v * cos(psi);
        der(psi) = r;
        der(u) = (m22 * v * r - d11 * u + tau_u) / m11;
        der(v) = (-m11 * u * r - d22 * v) / m22;
        der(r) = ((m11 - m22) * u * v - d33 * r + tau_r) / m33;
    }
    tracked { x, y }
    sacrificed { psi, u, r }
    internal { v }
    discretization = euler;
    cascade = predictive;
    crate = ::labc_core;
}

impl Vessel {
    /// The same parameters for the predictive design [`VesselPredictive`].
    pub fn predictive(self) -> VesselPredictive {
        let Vessel {
            m11,
            m22,
            m33,
            d11,
            d22,
            d33,
        } = self;
        VesselPredictive {
            m11,
            m22,
            m33,
            d11,
            d22,
            d33,
        }
    }

    /// A model ship: m11 = 200 kg, m22 = 250 kg, m33 = 80 kg·m², d11 = 70 kg/s, d22 = 100 kg/s,
    /// d33 = 50 kg·m²/s.
    pub const NOMINAL: Vessel = Vessel {
        m11: 200.0,
        m22: 250.0,
        m33: 80.0,
        d11: 70.0,
        d22: 100.0,
        d33: 50.0,
    };
}

/// Actuator limits `(|τu| ≤ 400 N, |τr| ≤ 200 N·m)`: an assumption for a ship of
/// [`Vessel::NOMINAL`]'s size, not an identified value.
pub const VESSEL_LIMITS: [f64; 2] = [400.0, 200.0];

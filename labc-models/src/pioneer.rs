//! The Pioneer mobile robot: kinematic model (7) with the Euler LABC controller C2
//! (eqs. (24)–(28)), and the dynamic model (14) with its identified parameter sets and its own
//! Euler LABC controller.

use labc_macros::labc_model;

labc_model! {
    /// Pioneer kinematic unicycle, paper eq. (7): `ẋ = V cos θ, ẏ = V sin θ, θ̇ = W`.
    ///
    /// Its controller [`PioneerKinematicController`] is the paper's C2: Euler discretisation (24),
    /// `θ_ez` from the exact-solution condition (27), `V, W` by least squares (28).
    ///
    /// Gains (measured, `labc paper`'s gain map: 20 × 20 gains in [0, 0.95], from 2.2 m off a
    /// straight line at 0.2 m/s for 30 s, zero-order extrapolation): on its own perfect model,
    /// the Euler map the design assumes, every run with the heading gain at or below the
    /// tracked gain converges, except deadbeat on both (0, 0); once the heading gain exceeds
    /// the tracked one by about 0.05 to 0.1 the loop diverges (tracked 0 with heading 0.3
    /// reaches an error of 1e26 in 300 steps). On the realistic plant (the dynamic robot,
    /// limited) about half of the runs inside the region are within 5 cm after 30 s.
    /// `labc tune` searches inside heading gain ≤ tracked gain.
    ///
    /// Stability (`labc check`: the loop on this Euler model linearised about a straight line at
    /// 0.3 m/s, T = 0.1 s): with uniform gains `k` it is stable for every `k` in (0, 1) with
    /// zero-order extrapolation (ρ = 1 at `k = 0`: marginal; smallest ρ 0.866 at 0.5) and for
    /// `k ≥ 0.34` with first-order extrapolation (smallest ρ 0.755 at 0.57). With first-order
    /// extrapolation and a slow heading gain the tracked gain must exceed about 0.38; tracked 0
    /// with heading 0.3 has ρ = 1.256 (unstable), zero-order extrapolation puts that case on the
    /// unit circle.
    pub struct PioneerKinematic;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
    }
    tracked { x, y }
    sacrificed { theta }
    limits { v = 0.75, w = 1.745 }
    discretization = euler;
    integral = 0;
    extrapolation = zero;
    crate = ::labc_core;
}

labc_model! {
    /// C2 with integral action on x and y (paper eq. (37)): the same derivation as
    /// [`PioneerKinematic`], each tracked row aiming at `z_ref,n+1 − k (z_ref,n − z_n) + K_I U_n+1`.
    /// Integral action is off until [`PioneerKinematicIntegralController::set_integral`].
    ///
    /// Stability (`labc check`, as [`PioneerKinematic`]): with `K_I = 0.1` on both axes, uniform
    /// gains in [0.02, 0.89] are stable (smallest ρ 0.944 at 0.79); the integrators slow the
    /// loop, and fast gains near 1 destabilise it.
    pub struct PioneerKinematicIntegral;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
    }
    tracked { x, y }
    sacrificed { theta }
    discretization = euler;
    integral = 1;
    crate = ::labc_core;
}

labc_model! {
    /// The Pioneer kinematic unicycle (7) designed in continuous time: its controller
    /// [`PioneerContinuousController`] is the paper's C1, eqs. (9)–(13): `θ_ez` from (12), `V` by
    /// least squares at the measured heading (13), `W = θ̇_ez + k_θ (θ_ez − θ)` with `θ̇_ez` by
    /// backward difference (Remark 1). Its gains are any `k > 0`; its `step` takes the references'
    /// rates `ż_ref` as the third argument.
    ///
    /// Stability (`labc check`: sampled at T = 0.1 s on the model's flow, linearised about a line
    /// at 0.3 m/s): uniform gains in [0.2, 11.2] 1/s are stable (smallest ρ 0.689 at 6.4);
    /// faster gains overshoot within a period.
    pub struct PioneerContinuous;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
    }
    tracked { x, y }
    sacrificed { theta }
    discretization = continuous;
    least_squares = measured;
    crate = ::labc_core;
}

labc_model! {
    /// The Pioneer kinematic unicycle (7) designed by the trapezoidal rule (31): its controller
    /// [`PioneerTrapezoidalController`] is the paper's C3, eqs. (33)–(35). The present velocities
    /// `V_n, W_n` are the measured ones where the plant measures them (the dynamic robot's `v, w`,
    /// as the paper's "knowing … its current velocities"), else the previous command.
    ///
    /// Stability (`labc check`: on this model's flow with the command held over each period,
    /// linearised about a line at 0.3 m/s, T = 0.1 s): unstable at every uniform gain (ρ ≥ 3.0,
    /// a mode that alternates in sign and lives in the remembered command). The rule averages
    /// the present and the next velocity, so on a plant that holds the command it asks for
    /// `u_n+1 = 2 ū − u_n`, which rings; on the dynamic robot the measured velocities lag the
    /// commands and damp it.
    pub struct PioneerTrapezoidal;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
    }
    tracked { x, y }
    sacrificed { theta }
    discretization = trapezoidal;
    present_input = measured;
    crate = ::labc_core;
}

labc_model! {
    /// The Pioneer kinematic unicycle (7) designed on its exact zero-order-hold map (38), with
    /// integral action on x and y: its controller [`PioneerExactController`] is the paper's C5,
    /// eqs. (40)–(44). The x, y rows are the chord of an arc: the heading the arc ends at,
    /// `θ_ez,n+1 = θ_n + 2α` (41), (43), then `W = Δθ/T` from the θ row and `V` along the chord
    /// (44), by the arc-consistent form where (44)'s denominator vanishes (straight lines).
    /// Integral action is off until [`PioneerExactController::set_integral`].
    ///
    /// Stability (`labc check`, on the exact flow, linearised about a line at 0.3 m/s, T = 0.1
    /// s): never asymptotically stable. The chord heading `θ_n + 2α` reflects a heading error
    /// about the chord, a mode at exactly −1 in `θ` and its references, whatever the gains; with
    /// `K_I = 0.1` no uniform gain brings ρ below 1.
    pub struct PioneerExact;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
    }
    tracked { x, y }
    sacrificed { theta }
    discretization = exact;
    integral = 1;
    crate = ::labc_core;
}

labc_model! {
    /// Pioneer dynamic model, paper eq. (14) (De La Cruz & Carelli 2008; Martins et al. 2008).
    ///
    /// The inputs `vc, wc` are the velocity *commands* sent to the robot's internal speed loop and
    /// `v, w` its actual velocities, so this is the realistic true plant for every kinematic
    /// controller. Identified parameter sets are in [`DynamicPreset`].
    ///
    /// As a design model its controller [`PioneerDynamicController`] is the Euler form of the
    /// paper's dynamic-model design ((15)–(18) are its continuous-time version, C4), derived in
    /// three levels: the x, y rows hold no input and decide `θ_ez` and `V_ez` (polar pair, (17));
    /// then the θ row decides `W_ez` and the v row, with the measured `W`, decides `vc`; then the w
    /// row decides `wc` (18).
    ///
    /// Stability (`labc check`, on this Euler model with the P3-DX preset, linearised about a
    /// line at 0.3 m/s, T = 0.1 s): three levels lag the tracked states by 0, 1 and 2 samples,
    /// so uniform gains must be slow: with first-order extrapolation `k ≥ 0.72` is stable
    /// (smallest ρ 0.869 at 0.8), with zero-order no uniform gain is. Gains tuned for the cost
    /// alone (`labc tune --objective paper`: `θ, v, w` at 0 under `x = y = 0.53`) give ρ = 1.53:
    /// on the robot the limits hold that loop, at the price of 70 % saturated commands. The
    /// scenario files' gains are tuned under the constraint ρ ≤ 0.97 (on this model and its
    /// flow), with slower inner levels.
    pub struct PioneerDynamic;
    params { a1, a2, a3, a4, a5, a6 }
    states { x, y, theta, v, w }
    inputs { vc, wc }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
        der(v) = a3 / a1 * w^2 - a4 / a1 * v + vc / a1;
        der(w) = -a5 / a2 * v * w - a6 / a2 * w + wc / a2;
    }
    tracked { x, y }
    sacrificed { theta, v, w }
    discretization = euler;
    extrapolation = zero;
    crate = ::labc_core;
}

labc_model! {
    /// The Pioneer dynamic model (14) with the predictive (lead-shifted) Euler design of the same
    /// three levels as [`PioneerDynamic`]: its controller [`PioneerDynamicPredictiveController`]
    /// aims the x, y rows at `n + 3` from the model's prediction of the position at `n + 2` (the
    /// first sample at which this step's command can still move the heading and the speed), the
    /// θ row at `n + 2`, the v and w rows at `n + 1`, and keeps its past decisions of `θ_ez`,
    /// `V_ez` and `W_ez` instead of extrapolating them. It reads the references up to `z_ref,n+3`
    /// (`PREVIEW = 3`; the harness supplies them, else they are extrapolated quadratically).
    ///
    /// On the perfect Euler model the tracked error shrinks by exactly the tracked gain per
    /// sample (`e_{n+3} = k e_{n+2}`) once the memory is filled, and the inner gains do not
    /// matter; on the real robot (model mismatch, limits) they do again.
    ///
    /// Stability (`labc check --cascades`, the P3-DX preset, a line at 0.3 m/s, T = 0.1 s): on
    /// its Euler model ρ = 0.300, 0.500, 0.700 at uniform gains 0.3, 0.5, 0.7, where the
    /// per-step design's ρ is 1.221, 1.118, 1.044; on the model's flow (`--flow`) uniform 0.5
    /// gives 0.926.
    pub struct PioneerDynamicPredictive;
    params { a1, a2, a3, a4, a5, a6 }
    states { x, y, theta, v, w }
    inputs { vc, wc }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
        der(v) = a3 / a1 * w^2 - a4 / a1 * v + vc / a1;
        der(w) = -a5 / a2 * v * w - a6 / a2 * w + wc / a2;
    }
    tracked { x, y }
    sacrificed { theta, v, w }
    discretization = euler;
    cascade = predictive;
    crate = ::labc_core;
}

labc_model! {
    /// The Pioneer dynamic model (14) designed in continuous time: its controller
    /// [`PioneerDynamicContinuousController`] is the paper's C4, eqs. (15)–(18). The x, y rows hold
    /// no input and decide `θ_ez` and `V_ez` as a polar pair (17); the θ row decides
    /// `W_ez = θ̇_ez + k_θ (θ_ez − θ)`; the v and w rows give the commands (18) with the measured
    /// `V, W`. The rates `θ̇_ez, V̇_ez, Ẇ_ez` come by backward difference (Remark 1). Its gains are
    /// any `k > 0`; its `step` takes the references' rates `ż_ref` as the third argument.
    ///
    /// Stability (`labc check`: sampled at T = 0.1 s on the model's flow, linearised about a line
    /// at 0.3 m/s): uniform gains in [0.2, 5.2] 1/s are stable (smallest ρ 0.788 at 3.4); gains
    /// tuned for the cost alone (4.66 and 10.45) give ρ = 1.22, the scenario files' constrained
    /// ones at most 0.97.
    pub struct PioneerDynamicContinuous;
    params { a1, a2, a3, a4, a5, a6 }
    states { x, y, theta, v, w }
    inputs { vc, wc }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
        der(v) = a3 / a1 * w^2 - a4 / a1 * v + vc / a1;
        der(w) = -a5 / a2 * v * w - a6 / a2 * w + wc / a2;
    }
    tracked { x, y }
    sacrificed { theta, v, w }
    discretization = continuous;
    crate = ::labc_core;
}

impl From<PioneerDynamic> for PioneerDynamicContinuous {
    /// The same parameters `(a1 … a6)` for the continuous-time design (C4).
    fn from(p: PioneerDynamic) -> Self {
        let PioneerDynamic {
            a1,
            a2,
            a3,
            a4,
            a5,
            a6,
        } = p;
        PioneerDynamicContinuous {
            a1,
            a2,
            a3,
            a4,
            a5,
            a6,
        }
    }
}

/// The Pioneer's command limits `(|V| ≤ 0.75 m/s, |W| ≤ 1.745 rad/s)`, as declared on
/// [`PioneerKinematic`].
pub const COMMAND_LIMITS: [f64; 2] = PioneerKinematic::INPUT_LIMITS;

/// Identified parameter sets `(a1 … a6)` of the dynamic model (14).
///
/// No identified set of the Pioneer 3-AT (the robot of the paper's experiments) is public; the
/// 3-DX-with-laser set is the default.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum DynamicPreset {
    /// Pioneer 3-DX with laser (default).
    #[default]
    P3dxLaser,
    /// Pioneer 3-DX without laser.
    P3dx,
    /// Pioneer 2 with onboard PC.
    Pioneer2Pc,
}

impl DynamicPreset {
    /// Every preset.
    pub const ALL: [DynamicPreset; 3] = [
        DynamicPreset::P3dxLaser,
        DynamicPreset::P3dx,
        DynamicPreset::Pioneer2Pc,
    ];

    /// The name used in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            DynamicPreset::P3dxLaser => "p3dx-laser",
            DynamicPreset::P3dx => "p3dx",
            DynamicPreset::Pioneer2Pc => "pioneer2-pc",
        }
    }

    /// Looks a preset up by name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The identified parameters.
    pub fn model(self) -> PioneerDynamic {
        let [a1, a2, a3, a4, a5, a6] = match self {
            DynamicPreset::P3dxLaser => [0.2604, 0.2509, -0.000499, 0.9965, 0.00263, 1.0768],
            DynamicPreset::P3dx => [0.5338, 0.2168, -0.0134, 0.9560, -0.0843, 1.0590],
            DynamicPreset::Pioneer2Pc => [0.3037, 0.2768, -0.0004018, 0.9835, 0.003818, 1.0725],
        };
        PioneerDynamic {
            a1,
            a2,
            a3,
            a4,
            a5,
            a6,
        }
    }
    /// The identified parameters, for the predictive design [`PioneerDynamicPredictive`].
    pub fn predictive_model(self) -> PioneerDynamicPredictive {
        let PioneerDynamic {
            a1,
            a2,
            a3,
            a4,
            a5,
            a6,
        } = self.model();
        PioneerDynamicPredictive {
            a1,
            a2,
            a3,
            a4,
            a5,
            a6,
        }
    }
}

//! The paper's plants and controllers: the Pioneer kinematic model with its Euler LABC
//! controller C2, the Pioneer dynamic model (14) used as the realistic true plant and as a design
//! model, a surface vessel, the literature controllers C6 (point-ahead), C7 (VFO-type) and C8
//! (Kanayama et al. 1990), and a line-of-sight PID controller for the vessel.

#![forbid(unsafe_code)]

/// `labc_core::Controller` for a unicycle tracking controller (states `x, y, theta`, commands
/// `v, w`, tracking `x, y`) from the expression of its command (`|c, s, r|`: the controller,
/// the pose, the references) and its reset.
macro_rules! unicycle_controller {
    ($ty:ty, |$c:ident, $s:ident, $r:ident| $body:expr, $reset:expr) => {
        impl labc_core::Controller for $ty {
            fn state_names(&self) -> &'static [&'static str] {
                &["x", "y", "theta"]
            }
            fn input_names(&self) -> &'static [&'static str] {
                &["v", "w"]
            }
            fn tracked_names(&self) -> &'static [&'static str] {
                &["x", "y"]
            }
            fn period(&self) -> f64 {
                self.period
            }
            fn reset(&mut self) {
                let reset: fn(&mut Self) = $reset;
                reset(self);
            }
            fn step(
                &mut self,
                input: &labc_core::StepInput<'_>,
                command: &mut [f64],
            ) -> Result<(), labc_core::ControlError> {
                let $c = self;
                let $s = [input.state[0], input.state[1], input.state[2]];
                let $r = input.reference;
                let u = $body?;
                command.copy_from_slice(&u);
                Ok(())
            }
        }
    };
}

pub mod kanayama;
pub mod literature;
pub mod marine;
pub mod pioneer;
pub mod vessel;

pub use kanayama::{Kanayama, KanayamaGains};
pub use literature::{PointAhead, PointAheadGains, Vfo, VfoGains};
pub use marine::{LosPid, LosPidGains};
pub use pioneer::{
    DynamicPreset, PioneerContinuous, PioneerContinuousController, PioneerContinuousGains,
    PioneerDynamic, PioneerDynamicContinuous, PioneerDynamicContinuousController,
    PioneerDynamicContinuousGains, PioneerDynamicController, PioneerDynamicGains,
    PioneerDynamicPredictive, PioneerDynamicPredictiveController, PioneerDynamicPredictiveGains,
    PioneerExact, PioneerExactController, PioneerExactGains, PioneerExactIntegralGains,
    PioneerKinematic, PioneerKinematicController, PioneerKinematicGains, PioneerKinematicIntegral,
    PioneerKinematicIntegralController, PioneerKinematicIntegralGains,
    PioneerKinematicIntegralIntegralGains, PioneerTrapezoidal, PioneerTrapezoidalController,
    PioneerTrapezoidalGains, COMMAND_LIMITS,
};
pub use vessel::{
    Vessel, VesselController, VesselGains, VesselPredictive, VesselPredictiveController,
    VesselPredictiveGains, VESSEL_LIMITS,
};

/// Every model this crate declares with `labc_model!`, by name, with its declaration
/// (`LABC_DECLARATION`): for tools that read models at run time (the interpreter, the Python
/// module's `Model.builtin`).
pub const DECLARATIONS: [(&str, &str); 10] = [
    ("PioneerKinematic", PioneerKinematic::LABC_DECLARATION),
    (
        "PioneerKinematicIntegral",
        PioneerKinematicIntegral::LABC_DECLARATION,
    ),
    ("PioneerContinuous", PioneerContinuous::LABC_DECLARATION),
    ("PioneerTrapezoidal", PioneerTrapezoidal::LABC_DECLARATION),
    ("PioneerExact", PioneerExact::LABC_DECLARATION),
    ("PioneerDynamic", PioneerDynamic::LABC_DECLARATION),
    (
        "PioneerDynamicPredictive",
        PioneerDynamicPredictive::LABC_DECLARATION,
    ),
    (
        "PioneerDynamicContinuous",
        PioneerDynamicContinuous::LABC_DECLARATION,
    ),
    ("Vessel", Vessel::LABC_DECLARATION),
    ("VesselPredictive", VesselPredictive::LABC_DECLARATION),
];

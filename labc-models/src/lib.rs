//! The paper's plants and controllers: the Pioneer kinematic model with its Euler LABC
//! controller C2, the Pioneer dynamic model (14) used as the realistic true plant and as a design
//! model, a surface vessel, and the literature controller C8 (Kanayama et al. 1990).

#![forbid(unsafe_code)]

pub mod kanayama;
pub mod pioneer;
pub mod vessel;

pub use kanayama::{Kanayama, KanayamaGains};
pub use pioneer::{
    DynamicPreset, PioneerContinuous, PioneerContinuousController, PioneerContinuousGains,
    PioneerDynamic, PioneerDynamicContinuous, PioneerDynamicContinuousController,
    PioneerDynamicContinuousGains, PioneerDynamicController, PioneerDynamicGains, PioneerExact,
    PioneerExactController, PioneerExactGains, PioneerExactIntegralGains, PioneerKinematic,
    PioneerKinematicController, PioneerKinematicGains, PioneerKinematicIntegral,
    PioneerKinematicIntegralController, PioneerKinematicIntegralGains,
    PioneerKinematicIntegralIntegralGains, PioneerTrapezoidal, PioneerTrapezoidalController,
    PioneerTrapezoidalGains, COMMAND_LIMITS,
};
pub use vessel::{Vessel, VesselController, VesselGains, VESSEL_LIMITS};

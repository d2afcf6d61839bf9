//! The paper's plants and controllers: the Pioneer kinematic model with its Euler LABC
//! controller C2, the Pioneer dynamic model (14) used as the realistic true plant and as a design
//! model, a surface vessel, the literature controllers C6 (point-ahead), C7 (VFO-type) and C8
//! (Kanayama et al. 1990), and a line-of-sight PID controller for the vessel.

#![forbid(unsafe_code)]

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
    PioneerDynamicContinuousGains, PioneerDynamicController, PioneerDynamicGains, PioneerExact,
    PioneerExactController, PioneerExactGains, PioneerExactIntegralGains, PioneerKinematic,
    PioneerKinematicController, PioneerKinematicGains, PioneerKinematicIntegral,
    PioneerKinematicIntegralController, PioneerKinematicIntegralGains,
    PioneerKinematicIntegralIntegralGains, PioneerTrapezoidal, PioneerTrapezoidalController,
    PioneerTrapezoidalGains, COMMAND_LIMITS,
};
pub use vessel::{Vessel, VesselController, VesselGains, VESSEL_LIMITS};

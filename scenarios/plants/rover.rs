// A rover declared for `labc run` without any Rust glue: `scenarios/rover.toml` uses this model
// both as the simulated plant and as the design of its controller, read at run time. Change the
// dynamics here and run the scenario again; nothing is compiled.

labc::labc_model! {
    /// A unicycle whose speed follows its command through a first-order lag of time constant
    /// `tau` (a motor), steered by its turn rate: a two-level cascade (the heading and the speed
    /// are sacrificed to the position).
    pub struct LagRover;
    params { tau }
    states { x, y, theta, v }
    inputs { vc, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
        der(v) = (vc - v) / tau;
    }
    tracked { x, y }
    sacrificed { theta, v }
    discretization = euler;
    limits { vc = 1.0, w = 2.0 }
}

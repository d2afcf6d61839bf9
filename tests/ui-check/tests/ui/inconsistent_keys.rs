// extrapolation only applies to euler, present_input only to trapezoidal
labc::labc_model! {
    pub struct Robot;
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
    extrapolation = first;
    present_input = command;
}

labc::labc_model! {
    pub struct Continuous;
    params { }
    states { x }
    inputs { u }
    dynamics {
        der(x) = u;
    }
    tracked { x }
    sacrificed { }
    discretization = continuous;
    extrapolation = second;
}

fn main() {}

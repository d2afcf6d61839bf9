// a state in two roles, and internal without a design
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
    internal { theta, y }
}

labc::labc_model! {
    pub struct Plant;
    states { x }
    inputs { u }
    dynamics { der(x) = u; }
    internal { x }
}

fn main() {}

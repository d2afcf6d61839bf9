// a tracked name that is an input, and one that is undeclared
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
    tracked { x, v, z }
    sacrificed { theta }
}

fn main() {}

// a state without its der equation
labc::labc_model! {
    pub struct Robot;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
    }
    tracked { x, y }
    sacrificed { theta }
}

fn main() {}

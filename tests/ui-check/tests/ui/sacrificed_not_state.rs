// a sacrificed name that is not a state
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
    sacrificed { theta, heading }
}

fn main() {}

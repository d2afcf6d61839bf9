// a der equation for a non-state, and one given twice
labc::labc_model! {
    pub struct Robot;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
        der(theta) = 2.0 * w;
        der(v) = w;
    }
    tracked { x, y }
    sacrificed { theta }
}

fn main() {}

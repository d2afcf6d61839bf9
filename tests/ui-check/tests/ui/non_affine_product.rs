// v * w is bilinear in the inputs
labc::labc_model! {
    pub struct Robot;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = v * w;
    }
    tracked { x, y }
    sacrificed { theta }
}

fn main() {}

// integral action of order 2 is not derived yet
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
    integral = 2;
}

fn main() {}

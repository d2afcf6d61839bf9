// limits name inputs, once each, with positive values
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
    limits { v = 0.5, speed = 1.0, w = 0, v = 0.7 }
}

fn main() {}

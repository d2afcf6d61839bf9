// sin(v) is not affine in the input v
labc::labc_model! {
    pub struct Robot;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = sin(v) * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
    }
    tracked { x, y }
    sacrificed { theta }
}

fn main() {}

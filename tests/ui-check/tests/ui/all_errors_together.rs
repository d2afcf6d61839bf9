// several problems are reported together, each on its span
labc::labc_model! {
    pub struct Robot;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * w;
        der(y) = q * sin(theta);
    }
    tracked { x, y }
    sacrificed { theta, phi }
}

fn main() {}

// more inputs than rows in a level (an over-actuated level needs the minimum-norm solution)
labc::labc_model! {
    pub struct Robot;
    params { }
    states { x, y, theta }
    inputs { v, w, s }
    dynamics {
        der(x) = v * cos(theta) + s;
        der(y) = v * sin(theta) + w;
        der(theta) = w + s;
    }
    tracked { x, y }
    sacrificed { theta }
}

fn main() {}

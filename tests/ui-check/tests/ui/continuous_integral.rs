// integral action is not derived for continuous-time designs yet
labc::labc_model! {
    pub struct Robot;
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
    }
    tracked { x, y }
    sacrificed { theta }
    discretization = continuous;
    integral = 1;
}

fn main() {}

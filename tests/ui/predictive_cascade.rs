// `cascade = predictive` is not derived yet: the error says so and gives the design's timing;
// an unknown cascade is an error too.
labc::labc_model! {
    pub struct LagRover;
    params { tau }
    states { x, y, theta, v, w }
    inputs { vc, wc }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
        der(v) = (vc - v) / tau;
        der(w) = (wc - w) / tau;
    }
    tracked { x, y }
    sacrificed { theta, v, w }
    cascade = predictive;
}

labc::labc_model! {
    pub struct Other;
    states { a }
    inputs { u }
    dynamics {
        der(a) = u;
    }
    tracked { a }
    sacrificed { }
    cascade = sometimes;
}

fn main() {}

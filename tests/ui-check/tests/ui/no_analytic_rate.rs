// the chain rule cannot differentiate a numerically solved reference; a discrete-time design has
// no reference rates at all
labc::labc_model! {
    pub struct Kinked;
    params { c }
    states { a, s, q }
    inputs { u }
    dynamics {
        der(a) = s + c * sin(s);
        der(s) = q;
        der(q) = u;
    }
    tracked { a }
    sacrificed { s, q }
    discretization = continuous;
    reference_rates = analytic;
}

labc::labc_model! {
    pub struct Robot;
    params { }
    states { x }
    inputs { u }
    dynamics {
        der(x) = u;
    }
    tracked { x }
    sacrificed { }
    reference_rates = analytic;
}

fn main() {}

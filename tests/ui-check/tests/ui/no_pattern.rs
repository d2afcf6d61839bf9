// the sacrificed unknown has no effect on its row (sin² + cos² = 1): nothing can solve for it
labc::labc_model! {
    pub struct Robot;
    params { }
    states { a, s }
    inputs { u }
    dynamics {
        der(a) = sin(s)^2 + cos(s)^2;
        der(s) = u;
    }
    tracked { a }
    sacrificed { s }
}

fn main() {}

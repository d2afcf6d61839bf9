// a square level whose rows cannot each decide their own unknown
labc::labc_model! {
    pub struct Triple;
    params { }
    states { x, y, z }
    inputs { u1, u2, u3 }
    dynamics {
        der(x) = u1;
        der(y) = 2.0 * u1;
        der(z) = u1 + u2 + u3;
    }
    tracked { x, y, z }
    sacrificed { }
}

fn main() {}

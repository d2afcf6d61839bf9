// more inputs than rows, beyond the least-squares solve's size (at most 6 unknowns)
labc::labc_model! {
    pub struct Wide;
    params { }
    states { x }
    inputs { u1, u2, u3, u4, u5, u6, u7 }
    dynamics {
        der(x) = u1 + u2 + u3 + u4 + u5 + u6 + u7;
    }
    tracked { x }
    sacrificed { }
}

fn main() {}

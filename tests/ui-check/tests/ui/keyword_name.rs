use labc::labc_model;

labc_model! {
    pub struct Keywords;
    params { crate, self, r#gen }
    states { x, y, type }
    inputs { fn, match }
    dynamics {
        der(x) = fn * cos(type);
        der(y) = fn * sin(type);
        der(type) = match;
    }
    tracked { x, y }
    sacrificed { type }
}

fn main() {}

// a row with state-dependent drift has no exact zero-order-hold map the derivation knows
labc::labc_model! {
    pub struct Leaky;
    params { a }
    states { x }
    inputs { u }
    dynamics {
        der(x) = -a * x + u;
    }
    tracked { x }
    sacrificed { }
    discretization = exact;
}

fn main() {}

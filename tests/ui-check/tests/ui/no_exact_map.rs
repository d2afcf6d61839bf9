// the dynamic robot has no exact zero-order-hold map the derivation knows: its speed is a state
labc::labc_model! {
    pub struct Dynamic;
    params { a1, a2, a3, a4, a5, a6 }
    states { x, y, theta, v, w }
    inputs { vc, wc }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
        der(v) = a3 / a1 * w^2 - a4 / a1 * v + vc / a1;
        der(w) = -a5 / a2 * v * w - a6 / a2 * w + wc / a2;
    }
    tracked { x, y }
    sacrificed { theta, v, w }
    discretization = exact;
}

fn main() {}

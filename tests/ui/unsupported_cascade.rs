// the dynamic robot needs cascaded levels, not supported yet
labc::labc_model! {
    pub struct Dynamic;
    params { a1, a2 }
    states { x, y, theta, v, w }
    inputs { vc, wc }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
        der(v) = (vc - v) / a1;
        der(w) = (wc - w) / a2;
    }
    tracked { x, y }
    sacrificed { theta, v, w }
}

fn main() {}

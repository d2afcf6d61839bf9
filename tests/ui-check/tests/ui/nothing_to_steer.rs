// the heading's row holds only the input the tracked rows already decided: its reference cannot be
// honoured; and an input no row reaches
labc::labc_model! {
    pub struct Robot;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = v;
    }
    tracked { x, y }
    sacrificed { theta }
}

labc::labc_model! {
    pub struct Unreached;
    params { }
    states { a, b }
    inputs { u1, u2 }
    dynamics {
        der(a) = u1;
        der(b) = u2;
    }
    tracked { a }
    internal { b }
}

labc::labc_model! {
    pub struct Steady;
    params { }
    states { a, b }
    inputs { u }
    dynamics {
        der(a) = 1.0 + 0.0 * b;
        der(b) = u;
    }
    tracked { a }
    sacrificed { b }
}

labc::labc_model! {
    pub struct BadSolve;
    params { }
    states { a }
    inputs { u }
    dynamics {
        der(a) = u;
    }
    tracked { a }
    solve = symbolic;
}

fn main() {}

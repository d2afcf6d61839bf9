// `passes` (the fixed-point passes of a predictive design with a circular prediction, here a
// ship's sway) must be a whole number from 1 to 50, and only with `cascade = predictive`; an
// unknown cascade is an error too.
labc::labc_model! {
    pub struct Ship;
    params { m11, m22, m33, d11, d22, d33 }
    states { x, y, psi, u, v, r }
    inputs { tau_u, tau_r }
    dynamics {
        der(x) = u * cos(psi) - v * sin(psi);
        der(y) = u * sin(psi) + v * cos(psi);
        der(psi) = r;
        der(u) = (m22 * v * r - d11 * u + tau_u) / m11;
        der(v) = (-m11 * u * r - d22 * v) / m22;
        der(r) = ((m11 - m22) * u * v - d33 * r + tau_r) / m33;
    }
    tracked { x, y }
    sacrificed { psi, u, r }
    internal { v }
    cascade = predictive;
    passes = 0;
}

labc::labc_model! {
    pub struct PerStep;
    states { a, b }
    inputs { u }
    dynamics {
        der(a) = b;
        der(b) = u;
    }
    tracked { a }
    sacrificed { b }
    passes = 3;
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

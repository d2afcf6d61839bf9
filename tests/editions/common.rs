// Shared by the edition crates: a user crate that only declares a model. The generated code
// must compile on the including crate's edition and compute the paper's C2 law (eqs. (26)–(28)).

labc::labc_model! {
    /// The kinematic unicycle.
    pub struct Unicycle;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
    }
    tracked { x, y }
    sacrificed { theta }
}

#[cfg(test)]
mod tests {
    use super::*;
    use labc::Controller;

    #[test]
    fn the_generated_controller_is_c2() {
        let (t, k) = (0.1, 0.5);
        let mut c = UnicycleController::new(
            Unicycle {},
            UnicycleGains::uniform(k),
            t,
            labc::Extrapolation::Zero,
        )
        .unwrap();
        let (x, r, rn) = ([0.5, -0.25, 0.3], [1.0, 0.5], [1.1, 0.6]);
        let u = c.step(&x, &r, &rn).unwrap();
        // (26): b = (z_ref,n+1 − k (z_ref,n − z_n) − z_n) / T; (27): θ_ez = atan2(b_y, b_x);
        // (28): V = b_x cos θ_ez + b_y sin θ_ez; then W from θ's own row with θ_ez,n+1 = θ_ez,n.
        let bx = (rn[0] - k * (r[0] - x[0]) - x[0]) / t;
        let by = (rn[1] - k * (r[1] - x[1]) - x[1]) / t;
        let q = by.atan2(bx);
        let v = bx * q.cos() + by * q.sin();
        let w = (q - k * (q - x[2]) - x[2]) / t;
        assert!(
            (u[0] - v).abs() < 1e-12 && (u[1] - w).abs() < 1e-12,
            "{:?}",
            u
        );
        assert_eq!(c.tracked_names(), ["x", "y"]);
    }
}

//! The generated C2 equals a hand-written implementation of the paper's eqs. (26)–(28).

use labc::models::{PioneerKinematic, PioneerKinematicController, PioneerKinematicGains};
use labc::Extrapolation;
use proptest::prelude::*;
use std::f64::consts::PI;

/// Hand-written C2, straight from the paper: eq. (26) right-hand side, (27) for θ_ez,n on the
/// branch nearest θ_n, θ_ez,n+1 by (30) of the given order, and (28) for V, W.
struct PaperC2 {
    k: [f64; 3],
    t: f64,
    order: usize,
    past: Vec<f64>,
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

impl PaperC2 {
    fn step(&mut self, s: [f64; 3], r: [f64; 2], rn: [f64; 2]) -> [f64; 2] {
        let [x, y, th] = s;
        let [kx, ky, kth] = self.k;
        let dx = rn[0] - kx * (r[0] - x) - x; // Δx_ref,n of (26)
        let dy = rn[1] - ky * (r[1] - y) - y;
        let th_ez = th + wrap(dy.atan2(dx) - th); // (27)
        let d = |a: f64, b: f64| wrap(a - b);
        let th_next = match (self.order, self.past.len()) {
            (0, _) | (_, 0) => th_ez,
            (1, _) | (2, 1) => th_ez + d(th_ez, self.past[0]),
            _ => {
                let d1 = d(th_ez, self.past[0]);
                let d0 = d(self.past[0], self.past[1]);
                th_ez + d1 + (d1 - d0) / 2.0
            }
        };
        self.past.insert(0, th_ez);
        self.past.truncate(2);
        let dth = th_next - kth * (th_ez - th) - th;
        let t = self.t;
        [dx / t * th_ez.cos() + dy / t * th_ez.sin(), dth / t] // (28)
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    #[test]
    fn generated_c2_equals_eqs_26_to_28(
        order in 0usize..3,
        kx in 0.0f64..0.99, ky in 0.0f64..0.99, kth in 0.0f64..0.99,
        t in 0.01f64..0.5,
        steps in proptest::collection::vec(
            (-5.0f64..5.0, -5.0f64..5.0, -20.0f64..20.0, -5.0f64..5.0, -5.0f64..5.0, -0.5f64..0.5, -0.5f64..0.5),
            1..6),
    ) {
        let ext = [Extrapolation::Zero, Extrapolation::First, Extrapolation::Second][order];
        let gains = PioneerKinematicGains { x: kx, y: ky, theta: kth };
        let mut gen = PioneerKinematicController::new(PioneerKinematic {}, gains, t, ext).unwrap();
        let mut paper = PaperC2 { k: [kx, ky, kth], t, order, past: vec![] };
        for (x, y, th, rx, ry, ddx, ddy) in steps {
            let (s, r, rn) = ([x, y, th], [rx, ry], [rx + ddx, ry + ddy]);
            let a = gen.step(&s, &r, &rn).unwrap();
            let b = paper.step(s, r, rn);
            for i in 0..2 {
                prop_assert!((a[i] - b[i]).abs() <= 1e-12 * (1.0 + b[i].abs()), "{a:?} vs {b:?}");
            }
        }
    }
}

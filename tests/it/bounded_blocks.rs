//! Reference bounds on a block of several coupled sacrificed references: the decided references
//! are the bounded least-squares optimum of the block, not the clamp of each, checked against a
//! brute-force optimum over every face of the box, with the interpreter giving the same bits.

use labc::codegen::interpret::Interpreter;
use labc::codegen::{derive, find_models, Derived};
use labc::prelude::*;

labc::labc_model! {
    /// Two sacrificed velocities that both move both tracked positions: level 1 is a square
    /// linear system with coupled columns `[1, c; c, 1]`.
    pub struct Skewed;
    params { c }
    states { x, y, a, b }
    inputs { ua, ub }
    dynamics {
        der(x) = a + c * b;
        der(y) = c * a + b;
        der(a) = ua;
        der(b) = ub;
    }
    tracked { x, y }
    sacrificed { a, b }
    extrapolation = first;
}

labc::labc_model! {
    /// Like `Skewed` with each velocity's effect bent by a sine: level 1 has no closed form
    /// and is solved numerically, its bounds on the problem linearised at the solution.
    pub struct Wavy;
    params { c }
    states { x, y, a, b }
    inputs { ua, ub }
    dynamics {
        der(x) = a + c * sin(b);
        der(y) = c * sin(a) + b;
        der(a) = ua;
        der(b) = ub;
    }
    tracked { x, y }
    sacrificed { a, b }
}

fn derived(name: &str) -> Derived {
    find_models(include_str!("bounded_blocks.rs"))
        .unwrap()
        .into_iter()
        .map(|b| derive(b).unwrap())
        .find(|d| d.model.name == name)
        .unwrap()
}

struct Lcg(u64);
impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// `‖A (z − z*)‖²` for `A` by rows.
fn misfit(a: &[[f64; 2]], z: [f64; 2], star: [f64; 2]) -> f64 {
    a.iter()
        .map(|r| {
            let e = r[0] * (z[0] - star[0]) + r[1] * (z[1] - star[1]);
            e * e
        })
        .sum()
}

/// The minimiser of `‖A (z − z*)‖²` over the box `|z_i| ≤ hi_i`, by brute force: the
/// unconstrained point if inside, else the best over the four edges (each a clamped 1-D
/// minimisation) and the four corners.
fn brute_force(a: &[[f64; 2]], star: [f64; 2], hi: [f64; 2]) -> [f64; 2] {
    if star[0].abs() <= hi[0] && star[1].abs() <= hi[1] {
        return star;
    }
    let mut cands = Vec::new();
    for fixed in 0..2 {
        let free = 1 - fixed;
        for side in [-1.0, 1.0] {
            let v = side * hi[fixed];
            // d/dz_free of Σ (a_f (z_f − s_f) + a_x (v − s_x))² = 0.
            let (mut num, mut den) = (0.0, 0.0);
            for r in a {
                num -= r[free] * r[fixed] * (v - star[fixed]);
                den += r[free] * r[free];
            }
            let zf = (star[free] + num / den).clamp(-hi[free], hi[free]);
            let mut z = [0.0; 2];
            z[fixed] = v;
            z[free] = zf;
            cands.push(z);
        }
    }
    cands
        .into_iter()
        .min_by(|p, q| misfit(a, *p, star).total_cmp(&misfit(a, *q, star)))
        .unwrap()
}

#[test]
fn a_coupled_block_is_the_bounded_optimum_not_the_clamp() {
    let c = 0.6;
    let hi = [0.4, 0.25];
    let make = || {
        SkewedController::new(
            Skewed { c },
            SkewedGains::uniform(0.7),
            0.1,
            Extrapolation::First,
        )
        .unwrap()
    };
    let (mut free, mut bounded) = (make(), make());
    bounded
        .set_reference_bounds([-hi[0], -hi[1]], [hi[0], hi[1]])
        .unwrap();
    let d = derived("Skewed");
    let program = &d.controller.as_ref().unwrap().program;
    let mut interp = Interpreter::new(
        &d.model,
        program,
        &[c],
        &[0.7; 4],
        0.1,
        Some(Extrapolation::First),
    )
    .unwrap();
    interp
        .set_reference_bounds(&[-hi[0], -hi[1]], &[hi[0], hi[1]])
        .unwrap();
    let a = [[1.0, c], [c, 1.0]];
    let mut r = Lcg(11);
    let (mut better, mut outside) = (0, 0);
    for n in 0..2000 {
        let x = [r.unit(), r.unit(), 0.5 * r.unit(), 0.5 * r.unit()];
        let now = [x[0] + 0.2 * r.unit(), x[1] + 0.2 * r.unit()];
        let next = [now[0] + 0.05 * r.unit(), now[1] + 0.05 * r.unit()];
        free.step(&x, &now, &next).unwrap();
        let u = bounded.step(&x, &now, &next).unwrap();
        let ui = interp.step(&x, &now, &next).unwrap();
        assert_eq!(
            u.map(f64::to_bits).to_vec(),
            ui.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            "step {n}: the interpreter"
        );
        let star = free.sacrificed_reference();
        let z = bounded.sacrificed_reference();
        assert_eq!(
            z.map(f64::to_bits).to_vec(),
            interp
                .sacrificed_reference()
                .iter()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>()
        );
        let oracle = brute_force(&a, star, hi);
        for i in 0..2 {
            assert!(z[i].abs() <= hi[i], "step {n}: {z:?} outside");
            assert!(
                (z[i] - oracle[i]).abs() < 1e-9,
                "step {n}: {z:?} vs the brute-force optimum {oracle:?} (z* = {star:?})"
            );
        }
        let clamp = [star[0].clamp(-hi[0], hi[0]), star[1].clamp(-hi[1], hi[1])];
        outside += usize::from(clamp != star);
        let (fit, clamped) = (misfit(&a, z, star), misfit(&a, clamp, star));
        assert!(fit <= clamped + 1e-12, "step {n}: {fit} > {clamped}");
        better += usize::from(fit < clamped - 1e-9);
    }
    // The coupling matters on many of the steps that leave the box.
    assert!(outside > 500, "{outside}");
    assert!(better > outside / 4, "{better} of {outside}");
}

#[test]
fn a_numeric_block_is_bounded_on_its_linearisation_and_wide_bounds_change_nothing() {
    let (c, hi) = (0.5, [0.3, 0.3]);
    let make = || {
        WavyController::new(
            Wavy { c },
            WavyGains::uniform(0.5),
            0.1,
            Extrapolation::Zero,
        )
    };
    let (mut free, mut bounded, mut wide) = (make().unwrap(), make().unwrap(), make().unwrap());
    bounded
        .set_reference_bounds([-hi[0], -hi[1]], [hi[0], hi[1]])
        .unwrap();
    // Bounds no step reaches change nothing, bit for bit.
    wide.set_reference_bounds([-1e9; 2], [1e9; 2]).unwrap();
    let mut r = Lcg(5);
    let mut better = 0;
    for n in 0..1000 {
        let x = [r.unit(), r.unit(), 0.5 * r.unit(), 0.5 * r.unit()];
        let now = [x[0] + 0.3 * r.unit(), x[1] + 0.3 * r.unit()];
        let next = now.map(|v| v + 0.02 * r.unit());
        let u = free.step(&x, &now, &next).unwrap();
        bounded.step(&x, &now, &next).unwrap();
        let w = wide.step(&x, &now, &next).unwrap();
        assert_eq!(u.map(f64::to_bits), w.map(f64::to_bits), "step {n}");
        let (star, z) = (free.sacrificed_reference(), bounded.sacrificed_reference());
        // The Jacobian of (a + c sin b, c sin a + b) at the unbounded solution.
        let a = [[1.0, c * star[1].cos()], [c * star[0].cos(), 1.0]];
        let oracle = brute_force(&a, star, hi);
        for i in 0..2 {
            assert!(z[i].abs() <= hi[i], "step {n}: {z:?} outside");
            assert!(
                (z[i] - oracle[i]).abs() < 1e-9,
                "step {n}: {z:?} vs {oracle:?}"
            );
        }
        let clamp = star.map(|v| v.clamp(-0.3, 0.3));
        better += usize::from(misfit(&a, z, star) < misfit(&a, clamp, star) - 1e-9);
    }
    assert!(better > 100, "{better}");
}

#[test]
fn the_derivation_names_the_bounded_block() {
    let d = derived("Skewed");
    let c = d.controller.as_ref().unwrap();
    let text = labc::codegen::explain::explain(&d.model, &c.plan, &c.program);
    assert!(
        text.contains("argmin ‖A z − b‖²"),
        "the bounded block is explained:\n{text}"
    );
}

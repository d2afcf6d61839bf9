//! The emitted C step (`labc emit --lang c`, double, -O2) against the emitted Rust step of the
//! same controller (the golden file, std f64), each called the same way: a loop in its own
//! language over the same 256 states and references, `step(ctl, x, z_n, z_n+1, u)`, the first
//! command summed. Prints the table (ns per step, best of 30 rounds) and the ratio C / Rust.
//!
//! `cargo bench -p labc-emitted-check --bench c_step`

use labc_emitted_check::emitted::{
    golden_pioneer_dynamic, golden_pioneer_exact, golden_pioneer_kinematic, golden_vessel,
};
use labc_emitted_check::{c_double, nominal_params, Lcg};
use std::hint::black_box;
use std::time::Instant;

const SAMPLES: usize = 256;
const REPEAT: usize = 40;

/// States in [-1, 1] (speeds positive) and references near them, flat for the C loop.
fn samples(nx: usize, nt: usize, seed: u64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut r = Lcg(seed);
    let (mut x, mut now, mut next) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..SAMPLES {
        let s: Vec<f64> = (0..nx)
            .map(|i| {
                if i >= 3 {
                    0.3 + 0.2 * r.unit()
                } else {
                    r.unit()
                }
            })
            .collect();
        for &si in &s[..nt] {
            let z = si + 0.2 * r.unit();
            now.push(z);
            next.push(z + 0.03 + 0.01 * r.unit());
        }
        x.extend(s);
    }
    (x, now, next)
}

/// Best of 30 rounds of `f` (which runs `SAMPLES * REPEAT` steps), in ns per step.
fn best(mut f: impl FnMut() -> f64) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..30 {
        let t0 = Instant::now();
        black_box(f());
        best = best.min(t0.elapsed().as_secs_f64() * 1e9 / (SAMPLES * REPEAT) as f64);
    }
    best
}

macro_rules! rust_loop {
    ($c:expr, $x:expr, $now:expr, $next:expr, $nx:literal, $nt:literal) => {{
        let xs: Vec<[f64; $nx]> = $x.chunks($nx).map(|c| c.try_into().unwrap()).collect();
        let nows: Vec<[f64; $nt]> = $now.chunks($nt).map(|c| c.try_into().unwrap()).collect();
        let nexts: Vec<[f64; $nt]> = $next.chunks($nt).map(|c| c.try_into().unwrap()).collect();
        let mut c = $c;
        move || {
            let mut sum = 0.0;
            for _ in 0..REPEAT {
                // Summed as the C loop sums: per pass, then the passes.
                let mut pass = 0.0;
                for i in 0..SAMPLES {
                    if let Ok(u) = c.step(black_box(&xs[i]), &nows[i], &nexts[i]) {
                        pass += u[0];
                    }
                }
                sum += pass;
            }
            sum
        }
    }};
}

fn c_loop(
    model: &str,
    p: &[f64],
    x: Vec<f64>,
    now: Vec<f64>,
    next: Vec<f64>,
) -> impl FnMut() -> f64 {
    let c = c_double(model, p, &[0.6], 0.1, 0.0).expect("a labc-models controller");
    let bench = c.fns().bench.expect("a plain step");
    move || {
        let mut sum = 0.0;
        for _ in 0..REPEAT {
            // SAFETY: a live controller and SAMPLES states and references.
            sum += unsafe {
                bench(
                    c.handle(),
                    SAMPLES as i32,
                    black_box(x.as_ptr()),
                    now.as_ptr(),
                    next.as_ptr(),
                )
            };
        }
        sum
    }
}

fn main() {
    let pd = nominal_params("PioneerDynamic");
    let pv = nominal_params("Vessel");
    println!("| controller | Rust (ns/step) | C (ns/step) | C / Rust |");
    println!("|---|---:|---:|---:|");
    let row = |name: &str, rust: &mut dyn FnMut() -> f64, c: &mut dyn FnMut() -> f64| {
        // The two loops give the same sum: the same commands.
        let (a, b) = (rust(), c());
        assert_eq!(a.to_bits(), b.to_bits(), "{name}: {a} vs {b}");
        let (mut tr, mut tc) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..3 {
            tr = tr.min(best(&mut *rust));
            tc = tc.min(best(&mut *c));
        }
        println!("| {name} | {tr:.1} | {tc:.1} | {:.3} |", tc / tr);
    };
    macro_rules! model {
        ($name:literal, $m:ident, $model:expr, $ctrl:ident, $gains:ident, $p:expr, $nx:literal, $nt:literal, $seed:literal) => {{
            let (x, now, next) = samples($nx, $nt, $seed);
            let r = $m::$ctrl::new(
                $model,
                $m::$gains::uniform(0.6),
                0.1,
                $m::$ctrl::DEFAULT_EXTRAPOLATION,
            )
            .unwrap();
            let mut rust = rust_loop!(r, x, now, next, $nx, $nt);
            let mut c = c_loop($name, $p, x, now, next);
            row($name, &mut rust, &mut c);
        }};
    }
    model!(
        "PioneerKinematic",
        golden_pioneer_kinematic,
        golden_pioneer_kinematic::PioneerKinematic {},
        PioneerKinematicController,
        PioneerKinematicGains,
        &[],
        3,
        2,
        1
    );
    model!(
        "PioneerExact",
        golden_pioneer_exact,
        golden_pioneer_exact::PioneerExact {},
        PioneerExactController,
        PioneerExactGains,
        &[],
        3,
        2,
        2
    );
    model!(
        "PioneerDynamic",
        golden_pioneer_dynamic,
        golden_pioneer_dynamic::PioneerDynamic {
            a1: pd[0],
            a2: pd[1],
            a3: pd[2],
            a4: pd[3],
            a5: pd[4],
            a6: pd[5]
        },
        PioneerDynamicController,
        PioneerDynamicGains,
        &pd,
        5,
        2,
        3
    );
    model!(
        "Vessel",
        golden_vessel,
        golden_vessel::Vessel {
            m11: pv[0],
            m22: pv[1],
            m33: pv[2],
            d11: pv[3],
            d22: pv[4],
            d33: pv[5]
        },
        VesselController,
        VesselGains,
        &pv,
        6,
        2,
        4
    );
}

//! The source rendering of a model (`labc_codegen::generate_source`) is the same controller as the
//! macro's expansion: every model in labc-models, the root tests and the examples is compiled both
//! ways (see `build.rs`), and each test steps the two on the same random inputs and requires
//! identical results, to the bit.

#![allow(missing_docs, dead_code, clippy::all, rustdoc::broken_intra_doc_links)]

use labc::core::{Reference, StepInput};
use labc::{Controller, Model};

include!(concat!(env!("OUT_DIR"), "/models.rs"));

/// The runtime path that `tests/it/hygiene.rs` gives its `Elsewhere` model (`crate = path;`).
pub mod reexport {
    /// The labc facade under another name.
    pub mod runtime {
        pub use labc::*;
    }
}

/// A deterministic pseudo-random sequence.
pub struct Lcg(pub u64);

impl Lcg {
    /// The next value in [-1, 1).
    pub fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// The two models' derivatives agree to the bit on random states and inputs.
pub fn same_model(a: &dyn Model, b: &dyn Model, nx: usize, nu: usize, rng: &mut Lcg) {
    assert_eq!(a.state_names(), b.state_names());
    assert_eq!(a.input_names(), b.input_names());
    for _ in 0..50 {
        let x: Vec<f64> = (0..nx).map(|_| 2.0 * rng.unit()).collect();
        let u: Vec<f64> = (0..nu).map(|_| 2.0 * rng.unit()).collect();
        let (mut da, mut db) = (vec![0.0; nx], vec![0.0; nx]);
        a.derivative(&x, &u, &mut da);
        b.derivative(&x, &u, &mut db);
        assert_eq!(bits(&da), bits(&db), "derivative at x = {x:?}, u = {u:?}");
    }
}

/// The two controllers give identical commands (or identical errors) over 300 random steps,
/// including non-finite measurements now and then (at least a third must succeed).
pub fn same_controller(
    a: &mut dyn Controller,
    b: &mut dyn Controller,
    nx: usize,
    nt: usize,
    nu: usize,
    rng: &mut Lcg,
) {
    assert_eq!(a.tracked_names(), b.tracked_names());
    let zeros = vec![0.0; nt];
    let mut ok = 0;
    for n in 0..300 {
        let mut state: Vec<f64> = (0..nx).map(|_| 2.0 * rng.unit()).collect();
        if n % 37 == 5 {
            state[n % nx] = f64::NAN;
        }
        let now: Vec<f64> = (0..nt).map(|_| 2.0 * rng.unit()).collect();
        let next: Vec<f64> = now.iter().map(|r| r + 0.1 * rng.unit()).collect();
        let input = StepInput {
            time: n as f64 * 0.1,
            state: &state,
            measured_inputs: &[],
            reference: Reference {
                now: &now,
                next: &next,
                rate: &zeros,
                accel: &zeros,
                preview: &[],
            },
        };
        let (mut ua, mut ub) = (vec![0.0; nu], vec![0.0; nu]);
        let (ra, rb) = (a.step(&input, &mut ua), b.step(&input, &mut ub));
        // Errors compare by their text: a NaN they carry is not equal to itself.
        assert_eq!(format!("{ra:?}"), format!("{rb:?}"), "step {n}");
        assert_eq!(bits(&ua), bits(&ub), "step {n}: {ua:?} vs {ub:?}");
        ok += usize::from(ra.is_ok());
    }
    // Not vacuous: most models command at nearly every random state, a few (a block with no
    // solution for some targets) at fewer.
    assert!(ok >= 100, "only {ok} of 300 steps succeeded");
}

/// A value for the robustness run: ordinary, extreme, subnormal, zero, and now and then NaN or
/// infinite.
fn wild(rng: &mut Lcg) -> f64 {
    let u = rng.unit();
    match (rng.unit().abs() * 20.0) as u32 {
        0 => f64::NAN,
        1 => f64::INFINITY * u.signum(),
        2 => 1e300 * u,
        3 => 1e-310 * u,
        4 => 0.0,
        5 => 1e8 * u,
        _ => 3.0 * u,
    }
}

/// The number of wild steps per controller: `LABC_WILD_STEPS`, 250,000 when unset (about a
/// quarter of a second per controller; `LABC_WILD_STEPS=10000000 cargo test -p
/// labc-rendered-check` runs a longer search).
fn wild_steps() -> usize {
    match std::env::var("LABC_WILD_STEPS") {
        Ok(s) => s
            .parse()
            .unwrap_or_else(|_| panic!("LABC_WILD_STEPS={s:?}: a number of steps")),
        Err(_) => 250_000,
    }
}

/// Steps of wild inputs ([`wild_steps`]): every `Ok` command is finite, non-finite inputs are
/// `Err`, and nothing panics.
pub fn robust(c: &mut dyn Controller, nx: usize, nt: usize, nu: usize, rng: &mut Lcg) {
    let zeros = vec![0.0; nt];
    let (mut state, mut now, mut next) = (vec![0.0; nx], vec![0.0; nt], vec![0.0; nt]);
    let mut u = vec![0.0; nu];
    for n in 0..wild_steps() {
        state.iter_mut().for_each(|v| *v = wild(rng));
        now.iter_mut().for_each(|v| *v = wild(rng));
        next.iter_mut().for_each(|v| *v = wild(rng));
        let input = StepInput {
            time: 0.0,
            state: &state,
            measured_inputs: &[],
            // The same wild values as the next references and as their rates, so that
            // continuous-time controllers (which read the rates) see them too.
            reference: Reference {
                now: &now,
                next: &next,
                rate: &next,
                accel: &zeros,
                preview: &[],
            },
        };
        let finite = state.iter().chain(&now).chain(&next).all(|v| v.is_finite());
        match c.step(&input, &mut u) {
            Ok(()) => {
                assert!(finite, "step {n}: a command from non-finite inputs");
                assert!(u.iter().all(|v| v.is_finite()), "step {n}: {u:?}");
            }
            Err(_) => {}
        }
        if n % 1000 == 0 {
            c.reset();
        }
    }
}

#[cfg(test)]
mod checks {
    include!(concat!(env!("OUT_DIR"), "/checks.rs"));
}

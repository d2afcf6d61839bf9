//! One controller step of C2 (the kinematic unicycle's Euler LABC law, paper eqs. (26)–(28)):
//!
//! - `generated`: the controller `labc_model!` generates (`PioneerKinematicController::step`);
//! - `hand_written`: the same equations written by hand with the same semantics (finite checks on
//!   every input and on the command, the angle on the branch nearest the measured heading, the
//!   previous reference held when the angle is undetermined, first-order extrapolation with wrapped
//!   differences, the history updated only on success);
//! - `floor`: the arithmetic alone (two targets, one atan2, one sin_cos, one extrapolation), no
//!   checks and no branch logic.
//!
//! Each iteration steps through 1024 states sampled along a noisy run on the eight. After divan's
//! table, the same three are timed interleaved and printed as ratios to `hand_written`.
//!
//! A second table times the generated step of C2, the dynamic Pioneer, the vessel and a plant
//! only the numeric fallback solves against the runtime-sized generic LABC path
//! (`labc::core::generic`, `u = A⁺ b` assembled from the `Model` trait and solved by an SVD:
//! nalgebra's, or faer's with `--features faer`) on the same plant and the same inputs. Two more time the generated C3 (trapezoidal) and C1
//! (continuous time), C4 (the dynamic robot in continuous time) and C5 (the exact map with
//! integral action) against their hand-written forms. The last times C2 unconstrained, with box
//! bounds (the exact small-box solver) and with wheel limits (clarabel), through the
//! `Controller` trait. The last compares the controllers `labc emit` writes (the golden std f64
//! files, and the `no_std` builds in f64 and f32 with `libm`'s maths) with the macro's, and C2's
//! with the hand-written C2. The very last times the interpreter of the controller program (a
//! model read from its declaration at run time) against the compiled step, C2 and the dynamic
//! Pioneer.

labc::labc_model! {
    /// A block with no closed form: `der(a) = s + 0.3 sin s`.
    pub struct Kinked;
    params { c }
    states { a, s }
    inputs { u }
    dynamics {
        der(a) = s + c * sin(s);
        der(s) = u;
    }
    tracked { a }
    sacrificed { s }
}

labc::labc_model! {
    /// The kinematic unicycle of C2 with the constrained table's limits declared.
    pub struct TightUnicycle;
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
    }
    tracked { x, y }
    sacrificed { theta }
    limits { v = 0.3, w = 0.8 }
}

use labc::core::generic::GenericLabc;
use labc::models::{
    DynamicPreset, PioneerContinuous, PioneerContinuousController, PioneerContinuousGains,
    PioneerDynamic, PioneerDynamicContinuous, PioneerDynamicContinuousController,
    PioneerDynamicContinuousGains, PioneerDynamicController, PioneerDynamicGains, PioneerExact,
    PioneerExactController, PioneerExactGains, PioneerExactIntegralGains, PioneerKinematic,
    PioneerKinematicController, PioneerKinematicGains, PioneerTrapezoidal,
    PioneerTrapezoidalController, PioneerTrapezoidalGains, Vessel, VesselController, VesselGains,
};
use labc::{Extrapolation, StepError};

// Generated (`labc emit`): compared as written, not reformatted.
#[rustfmt::skip]
#[path = "../tests/golden/pioneer_kinematic.rs"]
mod emitted_c2;
// Generated (`labc emit`): compared as written, not reformatted.
#[rustfmt::skip]
#[path = "../tests/golden/pioneer_dynamic.rs"]
mod emitted_dynamic;
// Generated (`labc emit`): compared as written, not reformatted.
#[rustfmt::skip]
#[path = "../tests/golden/vessel.rs"]
mod emitted_vessel;
use labc_emitted_nostd::{double, single};
use std::f64::consts::{PI, TAU};
use std::hint::black_box;
use std::time::Instant;

const T: f64 = 0.1;
const K: f64 = 0.9;
const N: usize = 1024;

struct Sample {
    state: [f64; 3],
    now: [f64; 2],
    next: [f64; 2],
}

fn eight(t: f64) -> [f64; 2] {
    let w = TAU / 60.0;
    [1.0 + 2.0 * (w * t).sin(), -1.0 + (2.0 * w * t).sin()]
}

/// States along the eight with a slowly wound heading (several turns, so that branch
/// unwrapping matters) and a little deterministic noise.
fn samples() -> Vec<Sample> {
    let mut seed = 0x2545_f491_4f6c_dd1d_u64;
    let mut noise = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    (0..N)
        .map(|n| {
            let t = n as f64 * T;
            let p = eight(t);
            let q = eight(t + T);
            let heading = (q[1] - p[1]).atan2(q[0] - p[0]) + 4.0 * TAU * (n as f64 / N as f64);
            Sample {
                state: [
                    p[0] + 0.05 * noise(),
                    p[1] + 0.05 * noise(),
                    heading + 0.1 * noise(),
                ],
                now: p,
                next: q,
            }
        })
        .collect()
}

/// C2 by hand, with the generated controller's semantics.
struct HandC2 {
    k: [f64; 3],
    last: [f64; 2],
    len: u8,
}

const NAMES: [&str; 3] = ["x", "y", "theta"];
const TRACKED: [&str; 2] = ["x", "y"];

/// The generated controllers' input checks, by hand: every state and reference finite.
#[inline(always)]
fn check_inputs(x: &[f64; 3], r: &[f64; 2], second: &[f64; 2]) -> Result<(), StepError> {
    for i in 0..3 {
        if !x[i].is_finite() {
            return Err(StepError::NonFinite {
                what: "state",
                name: NAMES[i],
                value: x[i],
            });
        }
    }
    for i in 0..2 {
        if !r[i].is_finite() {
            return Err(StepError::NonFinite {
                what: "reference",
                name: TRACKED[i],
                value: r[i],
            });
        }
        if !second[i].is_finite() {
            return Err(StepError::NonFinite {
                what: "reference (next)",
                name: TRACKED[i],
                value: second[i],
            });
        }
    }
    Ok(())
}

impl HandC2 {
    fn new() -> Self {
        HandC2 {
            k: [K; 3],
            last: [0.0; 2],
            len: 0,
        }
    }

    #[inline(never)]
    fn step(&mut self, x: &[f64; 3], r: &[f64; 2], rn: &[f64; 2]) -> Result<[f64; 2], StepError> {
        check_inputs(x, r, rn)?;
        let bx = (rn[0] - self.k[0] * (r[0] - x[0]) - x[0]) / T;
        let by = (rn[1] - self.k[1] * (r[1] - x[1]) - x[1]) / T;
        let near = |a: f64, m: f64| {
            let d = a - m;
            if d.abs() < PI {
                a
            } else {
                m + (d - TAU * (d / TAU).round())
            }
        };
        let q = if bx * bx + by * by > 1e-24 {
            near(by.atan2(bx), x[2])
        } else if self.len > 0 {
            near(self.last[0], x[2])
        } else {
            x[2]
        };
        let (s, c) = q.sin_cos();
        let v = bx * c + by * s;
        let q_next = if self.len > 0 {
            let d = q - self.last[0];
            q + (d - TAU * (d / TAU).round())
        } else {
            q
        };
        let w = (q_next - self.k[2] * (q - x[2]) - x[2]) / T;
        if !v.is_finite() {
            return Err(StepError::NonFiniteCommand { input: "v" });
        }
        if !w.is_finite() {
            return Err(StepError::NonFiniteCommand { input: "w" });
        }
        self.last = [q, self.last[0]];
        self.len = (self.len + 1).min(2);
        Ok([v, w])
    }
}

/// The arithmetic of C2 alone.
#[inline(never)]
fn floor(x: &[f64; 3], r: &[f64; 2], rn: &[f64; 2], last: f64) -> [f64; 2] {
    let bx = (rn[0] - K * (r[0] - x[0]) - x[0]) / T;
    let by = (rn[1] - K * (r[1] - x[1]) - x[1]) / T;
    let q = by.atan2(bx);
    let (s, c) = q.sin_cos();
    let q_next = 2.0 * q - last;
    [bx * c + by * s, (q_next - K * (q - x[2]) - x[2]) / T]
}

fn generated() -> PioneerKinematicController {
    PioneerKinematicController::new(
        PioneerKinematic {},
        PioneerKinematicGains::uniform(K),
        T,
        Extrapolation::First,
    )
    .expect("valid design")
}

/// Steps through the samples with `step`, summing the commands so that nothing is optimised away.
fn run(s: &[Sample], mut step: impl FnMut(&Sample) -> [f64; 2]) -> f64 {
    s.iter()
        .map(|x| {
            let u = step(x);
            u[0] + u[1]
        })
        .sum()
}

fn run_generated(c: &mut PioneerKinematicController, s: &[Sample]) -> f64 {
    run(s, |x| {
        c.step(black_box(&x.state), &x.now, &x.next)
            .unwrap_or([0.0; 2])
    })
}

fn run_hand(c: &mut HandC2, s: &[Sample]) -> f64 {
    run(s, |x| {
        c.step(black_box(&x.state), &x.now, &x.next)
            .unwrap_or([0.0; 2])
    })
}

fn run_floor(s: &[Sample]) -> f64 {
    let mut last = 0.0;
    run(s, |x| {
        let u = floor(black_box(&x.state), &x.now, &x.next, last);
        last = u[1];
        u
    })
}

#[divan::bench(name = "c2_generated_1024_steps")]
fn bench_generated(b: divan::Bencher) {
    let s = samples();
    let mut c = generated();
    b.bench_local(|| run_generated(&mut c, &s));
}

#[divan::bench(name = "c2_hand_written_1024_steps")]
fn bench_hand(b: divan::Bencher) {
    let s = samples();
    let mut c = HandC2::new();
    b.bench_local(|| run_hand(&mut c, &s));
}

#[divan::bench(name = "c2_floor_1024_steps")]
fn bench_floor(b: divan::Bencher) {
    let s = samples();
    b.bench_local(|| run_floor(&s));
}

/// Best-of-`rounds` time of `f`, in ns per step.
fn best(rounds: usize, mut f: impl FnMut() -> f64) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..rounds {
        let t0 = Instant::now();
        black_box(f());
        best = best.min(t0.elapsed().as_secs_f64() * 1e9 / N as f64);
    }
    best
}

fn main() {
    // The two forms agree before they are timed.
    let s = samples();
    // `LABC_BENCH_TABLE=interpreted cargo bench --bench step`: that table alone.
    if std::env::var("LABC_BENCH_TABLE").as_deref() == Ok("interpreted") {
        interpreted_table(&s);
        return;
    }
    // `LABC_BENCH_TABLE=predictive cargo bench --bench step`: the predictive cascades alone.
    if std::env::var("LABC_BENCH_TABLE").as_deref() == Ok("predictive") {
        predictive_table(&s);
        return;
    }
    let (mut g, mut h) = (generated(), HandC2::new());
    for x in &s {
        let a = g.step(&x.state, &x.now, &x.next).unwrap();
        let b = h.step(&x.state, &x.now, &x.next).unwrap();
        assert!(
            (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9,
            "{a:?} vs {b:?}"
        );
    }
    divan::main();
    // Interleaved rounds, so that clock drift and frequency scaling hit all three alike.
    let (mut tg, mut th, mut tf) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    for _ in 0..50 {
        tg = tg.min(best(20, || run_generated(&mut g, &s)));
        th = th.min(best(20, || run_hand(&mut h, &s)));
        tf = tf.min(best(20, || run_floor(&s)));
    }
    println!("\nC2 step, best of 1000 rounds of 1024 steps (ns per step, ratio to hand-written):");
    println!("| form | ns/step | ratio |");
    println!("|---|---:|---:|");
    for (name, t) in [("generated", tg), ("hand-written", th), ("floor", tf)] {
        println!("| {name} | {t:.2} | {:.3} |", t / th);
    }
    generic_table();
    c3_table(&s);
    c1_table(&s);
    c4_table(&s);
    c5_table(&s);
    constrained_table(&s);
    emitted_table(&s);
    interpreted_table(&s);
    predictive_table(&s);
}

labc::labc_model! {
    /// A unicycle with a first-order lag on both velocities, the paper's per-step design.
    pub struct BenchLagRover;
    params { tau }
    states { x, y, theta, v, w }
    inputs { vc, wc }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
        der(v) = (vc - v) / tau;
        der(w) = (wc - w) / tau;
    }
    tracked { x, y }
    sacrificed { theta, v, w }
    extrapolation = first;
}

labc::labc_model! {
    /// The same rover, predictive cascade.
    pub struct BenchLagRoverPredictive;
    params { tau }
    states { x, y, theta, v, w }
    inputs { vc, wc }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
        der(v) = (vc - v) / tau;
        der(w) = (wc - w) / tau;
    }
    tracked { x, y }
    sacrificed { theta, v, w }
    cascade = predictive;
}

/// The predictive (lead-shifted) step against the per-step one of the same plant, for the lag
/// rover, the dynamic Pioneer and the vessel (whose circular prediction takes three passes with a
/// Newton step between them), on the same states and references (the predictive step's `z_ref,n+2 …` extrapolated
/// along the line through `z_ref,n` and `z_ref,n+1`).
fn predictive_table(s: &[Sample]) {
    use labc_models::{PioneerDynamicPredictiveController, PioneerDynamicPredictiveGains};
    let rover = BenchLagRover { tau: 0.3 };
    let mut rp = BenchLagRoverController::new(
        rover,
        BenchLagRoverGains::uniform(0.6),
        T,
        Extrapolation::First,
    )
    .expect("valid");
    let mut rq = BenchLagRoverPredictiveController::new(
        BenchLagRoverPredictive { tau: 0.3 },
        BenchLagRoverPredictiveGains::uniform(0.6),
        T,
        Extrapolation::First,
    )
    .expect("valid");
    let p = DynamicPreset::default().model();
    let mut dp = PioneerDynamicController::new(
        p,
        PioneerDynamicGains::uniform(0.6),
        T,
        Extrapolation::First,
    )
    .expect("valid");
    let mut dq = PioneerDynamicPredictiveController::new(
        DynamicPreset::default().predictive_model(),
        PioneerDynamicPredictiveGains::uniform(0.6),
        T,
        Extrapolation::First,
    )
    .expect("valid");
    let state5 = |x: &Sample| {
        [
            x.state[0],
            x.state[1],
            x.state[2],
            0.3 + 0.1 * x.now[0].sin(),
            0.1 * x.now[1].cos(),
        ]
    };
    let v = Vessel::NOMINAL;
    let mut vp = VesselController::new(v, VesselGains::uniform(0.8), T, Extrapolation::First)
        .expect("valid");
    let mut vq = labc_models::VesselPredictiveController::new(
        v.predictive(),
        labc_models::VesselPredictiveGains::uniform(0.8),
        T,
        Extrapolation::First,
    )
    .expect("valid");
    let state6 = |x: &Sample| {
        [
            x.state[0],
            x.state[1],
            x.state[2],
            1.0 + 0.1 * x.now[0].sin(),
            0.05 * x.now[1].cos(),
            0.02 * x.now[0].cos(),
        ]
    };
    let ahead = |x: &Sample| {
        let d = [x.next[0] - x.now[0], x.next[1] - x.now[1]];
        [
            [x.now[0] + 2.0 * d[0], x.now[1] + 2.0 * d[1]],
            [x.now[0] + 3.0 * d[0], x.now[1] + 3.0 * d[1]],
        ]
    };
    let (mut trp, mut trq, mut tdp, mut tdq) =
        (f64::INFINITY, f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let (mut tvp, mut tvq) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..20 {
        tvp = tvp.min(best(10, || {
            run(s, |x| {
                vp.step(black_box(&state6(x)), &x.now, &x.next)
                    .unwrap_or([0.0; 2])
            })
        }));
        tvq = tvq.min(best(10, || {
            run(s, |x| {
                vq.step(black_box(&state6(x)), &x.now, &x.next, &ahead(x))
                    .unwrap_or([0.0; 2])
            })
        }));
        trp = trp.min(best(10, || {
            run(s, |x| {
                rp.step(black_box(&state5(x)), &x.now, &x.next)
                    .unwrap_or([0.0; 2])
            })
        }));
        trq = trq.min(best(10, || {
            run(s, |x| {
                rq.step(black_box(&state5(x)), &x.now, &x.next, &ahead(x))
                    .unwrap_or([0.0; 2])
            })
        }));
        tdp = tdp.min(best(10, || {
            run(s, |x| {
                dp.step(black_box(&state5(x)), &x.now, &x.next)
                    .unwrap_or([0.0; 2])
            })
        }));
        tdq = tdq.min(best(10, || {
            run(s, |x| {
                dq.step(black_box(&state5(x)), &x.now, &x.next, &ahead(x))
                    .unwrap_or([0.0; 2])
            })
        }));
    }
    println!("\nPredictive cascade against the per-step design of the same plant (ns per step):");
    println!("| plant | per-step | predictive | predictive / per-step |");
    println!("|---|---:|---:|---:|");
    println!("| lag rover | {trp:.2} | {trq:.2} | {:.2} |", trq / trp);
    println!(
        "| dynamic Pioneer | {tdp:.2} | {tdq:.2} | {:.2} |",
        tdq / tdp
    );
    println!(
        "| vessel (3 passes, Newton) | {tvp:.2} | {tvq:.2} | {:.2} |",
        tvq / tvp
    );
}

/// The interpreted step (the controller program run from its declaration, `labc run` with
/// `kind = "labc"`) against the compiled one, for C2 and the dynamic Pioneer, on the same inputs.
fn interpreted_table(s: &[Sample]) {
    use labc::interpreted::SourceModel;
    let pioneer = include_str!("../labc-models/src/pioneer.rs");
    let load = |name| SourceModel::parse(pioneer, "pioneer.rs", Some(name)).expect("declared");
    let c2 = load("PioneerKinematic");
    let mut ic2 = c2
        .controller(&[], &[K; 3], T, Some(Extrapolation::First))
        .expect("valid");
    let mut g = generated();
    let p = DynamicPreset::default().model();
    let dynm = load("PioneerDynamic");
    let params = p.param_values();
    let mut idyn = dynm
        .controller(&params, &[0.5; 5], T, Some(Extrapolation::First))
        .expect("valid");
    let mut gdyn = PioneerDynamicController::new(
        p,
        PioneerDynamicGains::uniform(0.5),
        T,
        Extrapolation::First,
    )
    .expect("valid");
    let state5 = |x: &Sample| {
        [
            x.state[0],
            x.state[1],
            x.state[2],
            0.3 + 0.1 * x.now[0].sin(),
            0.1 * x.now[1].cos(),
        ]
    };
    let (i2, id) = (ic2.interpreter(), idyn.interpreter());
    let mut u = [0.0; 2];
    for x in s {
        let a = g.step(&x.state, &x.now, &x.next).unwrap();
        i2.step_into(&x.state, &x.now, &x.next, &[], &[], &mut u)
            .unwrap();
        assert_eq!(a, u, "interpreted C2");
    }
    let (mut tc, mut ti, mut tdc, mut tdi) =
        (f64::INFINITY, f64::INFINITY, f64::INFINITY, f64::INFINITY);
    for _ in 0..20 {
        tc = tc.min(best(10, || {
            run(s, |x| {
                g.step(black_box(&x.state), &x.now, &x.next)
                    .unwrap_or([0.0; 2])
            })
        }));
        ti = ti.min(best(10, || {
            run(s, |x| {
                let mut u = [0.0; 2];
                let _ = i2.step_into(black_box(&x.state), &x.now, &x.next, &[], &[], &mut u);
                u
            })
        }));
        tdc = tdc.min(best(10, || {
            run(s, |x| {
                gdyn.step(black_box(&state5(x)), &x.now, &x.next)
                    .unwrap_or([0.0; 2])
            })
        }));
        tdi = tdi.min(best(10, || {
            run(s, |x| {
                let mut u = [0.0; 2];
                let _ = id.step_into(black_box(&state5(x)), &x.now, &x.next, &[], &[], &mut u);
                u
            })
        }));
    }
    println!("\nInterpreted controller program against the compiled step (ns per step):");
    println!("| controller | compiled | interpreted | interpreted / compiled |");
    println!("|---|---:|---:|---:|");
    println!("| C2 | {tc:.2} | {ti:.2} | {:.2} |", ti / tc);
    println!(
        "| dynamic Pioneer (Euler) | {tdc:.2} | {tdi:.2} | {:.2} |",
        tdi / tdc
    );
}

/// Best time per step over the data (ns), of `f` summed over it.
fn per_step<T>(data: &[T], mut f: impl FnMut(&T) -> f64) -> f64 {
    let total = best(10, || data.iter().map(&mut f).sum());
    total * N as f64 / data.len() as f64
}

/// The data of `inputs` as fixed-size arrays, in f64 and in f32.
#[allow(clippy::type_complexity)]
fn arrays<const NX: usize, const NT: usize>(
    scale: f64,
) -> (
    Vec<([f64; NX], [f64; NT], [f64; NT])>,
    Vec<([f32; NX], [f32; NT], [f32; NT])>,
) {
    let data = inputs(256, NX, NT, scale);
    let double: Vec<_> = data
        .iter()
        .map(|(x, r, rn)| {
            (
                <[f64; NX]>::try_from(x.as_slice()).unwrap(),
                <[f64; NT]>::try_from(r.as_slice()).unwrap(),
                <[f64; NT]>::try_from(rn.as_slice()).unwrap(),
            )
        })
        .collect();
    let single = double
        .iter()
        .map(|(x, r, rn)| {
            (
                x.map(|v| v as f32),
                r.map(|v| v as f32),
                rn.map(|v| v as f32),
            )
        })
        .collect();
    (double, single)
}

fn emitted_table(s: &[Sample]) {
    println!(
        "\nEmitted controllers (`labc emit`) against the macro's, and C2 against the hand-written C2 (ns per step):"
    );
    println!("| controller | macro | emitted std f64 | emitted no_std f64 | emitted no_std f32 | std f64 / macro | no_std f32 / macro | std f64 / hand C2 |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    // C2 on the bench's samples.
    let mut by_macro = generated();
    let mut hand = HandC2::new();
    let new64 = || {
        emitted_c2::PioneerKinematicController::new(
            emitted_c2::PioneerKinematic {},
            emitted_c2::PioneerKinematicGains::uniform(K),
            T,
            emitted_c2::labc_rt::Extrapolation::First,
        )
        .unwrap()
    };
    let mut std64 = new64();
    let mut nostd64 = double::pioneer_kinematic::PioneerKinematicController::new(
        double::pioneer_kinematic::PioneerKinematic {},
        double::pioneer_kinematic::PioneerKinematicGains::uniform(K),
        T,
        double::pioneer_kinematic::labc_rt::Extrapolation::First,
    )
    .unwrap();
    let mut nostd32 = single::pioneer_kinematic::PioneerKinematicController::new(
        single::pioneer_kinematic::PioneerKinematic {},
        single::pioneer_kinematic::PioneerKinematicGains::uniform(K as f32),
        T as f32,
        single::pioneer_kinematic::labc_rt::Extrapolation::First,
    )
    .unwrap();
    let s32: Vec<([f32; 3], [f32; 2], [f32; 2])> = s
        .iter()
        .map(|x| {
            (
                x.state.map(|v| v as f32),
                x.now.map(|v| v as f32),
                x.next.map(|v| v as f32),
            )
        })
        .collect();
    let (mut tm, mut th, mut t64, mut tn64, mut tn32) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::INFINITY,
        f64::INFINITY,
        f64::INFINITY,
    );
    for _ in 0..30 {
        tm = tm.min(per_step(s, |x| {
            by_macro
                .step(black_box(&x.state), &x.now, &x.next)
                .map_or(0.0, |u| u[0])
        }));
        th = th.min(per_step(s, |x| {
            hand.step(black_box(&x.state), &x.now, &x.next)
                .map_or(0.0, |u| u[0])
        }));
        t64 = t64.min(per_step(s, |x| {
            std64
                .step(black_box(&x.state), &x.now, &x.next)
                .map_or(0.0, |u| u[0])
        }));
        tn64 = tn64.min(per_step(s, |x| {
            nostd64
                .step(black_box(&x.state), &x.now, &x.next)
                .map_or(0.0, |u| u[0])
        }));
        tn32 = tn32.min(per_step(&s32, |x| {
            nostd32
                .step(black_box(&x.0), &x.1, &x.2)
                .map_or(0.0, |u| f64::from(u[0]))
        }));
    }
    println!(
        "| C2 | {tm:.1} | {t64:.1} | {tn64:.1} | {tn32:.1} | {:.3} | {:.3} | {:.3} |",
        t64 / tm,
        tn32 / tm,
        t64 / th
    );

    // The dynamic Pioneer and the vessel on random states (the generic table's inputs).
    macro_rules! row {
        ($label:expr, $nx:literal, $scale:expr, $macro_ctrl:expr, $golden:ident, $module:ident, $ty:ident, $gains:ident, $model64:expr, $modeln64:expr, $model32:expr, $k:expr) => {{
            let (d64, d32) = arrays::<$nx, 2>($scale);
            let mut m = $macro_ctrl;
            let mut a = $golden::$ty::new(
                $model64,
                $golden::$gains::uniform($k),
                T,
                $golden::labc_rt::Extrapolation::First,
            )
            .unwrap();
            let mut b = double::$module::$ty::new(
                $modeln64,
                double::$module::$gains::uniform($k),
                T,
                double::$module::labc_rt::Extrapolation::First,
            )
            .unwrap();
            let mut c = single::$module::$ty::new(
                $model32,
                single::$module::$gains::uniform($k as f32),
                T as f32,
                single::$module::labc_rt::Extrapolation::First,
            )
            .unwrap();
            let (mut tm, mut t64, mut tn64, mut tn32) =
                (f64::INFINITY, f64::INFINITY, f64::INFINITY, f64::INFINITY);
            for _ in 0..30 {
                tm = tm.min(per_step(&d64, |x| {
                    m.step(black_box(&x.0), &x.1, &x.2).map_or(0.0, |u| u[0])
                }));
                t64 = t64.min(per_step(&d64, |x| {
                    a.step(black_box(&x.0), &x.1, &x.2).map_or(0.0, |u| u[0])
                }));
                tn64 = tn64.min(per_step(&d64, |x| {
                    b.step(black_box(&x.0), &x.1, &x.2).map_or(0.0, |u| u[0])
                }));
                tn32 = tn32.min(per_step(&d32, |x| {
                    c.step(black_box(&x.0), &x.1, &x.2)
                        .map_or(0.0, |u| f64::from(u[0]))
                }));
            }
            println!(
                "| {} | {tm:.1} | {t64:.1} | {tn64:.1} | {tn32:.1} | {:.3} | {:.3} | – |",
                $label,
                t64 / tm,
                tn32 / tm
            );
        }};
    }
    let p = DynamicPreset::P3dxLaser.model();
    row!(
        "dynamic Pioneer",
        5,
        1.0,
        PioneerDynamicController::new(
            p,
            PioneerDynamicGains::uniform(0.5),
            T,
            Extrapolation::First
        )
        .unwrap(),
        emitted_dynamic,
        pioneer_dynamic,
        PioneerDynamicController,
        PioneerDynamicGains,
        emitted_dynamic::PioneerDynamic {
            a1: p.a1,
            a2: p.a2,
            a3: p.a3,
            a4: p.a4,
            a5: p.a5,
            a6: p.a6
        },
        double::pioneer_dynamic::PioneerDynamic {
            a1: p.a1,
            a2: p.a2,
            a3: p.a3,
            a4: p.a4,
            a5: p.a5,
            a6: p.a6
        },
        single::pioneer_dynamic::PioneerDynamic {
            a1: p.a1 as f32,
            a2: p.a2 as f32,
            a3: p.a3 as f32,
            a4: p.a4 as f32,
            a5: p.a5 as f32,
            a6: p.a6 as f32
        },
        0.5
    );
    let v = Vessel::NOMINAL;
    row!(
        "surface vessel",
        6,
        1.0,
        VesselController::new(v, VesselGains::uniform(0.95), T, Extrapolation::First).unwrap(),
        emitted_vessel,
        vessel,
        VesselController,
        VesselGains,
        emitted_vessel::Vessel {
            m11: v.m11,
            m22: v.m22,
            m33: v.m33,
            d11: v.d11,
            d22: v.d22,
            d33: v.d33
        },
        double::vessel::Vessel {
            m11: v.m11,
            m22: v.m22,
            m33: v.m33,
            d11: v.d11,
            d22: v.d22,
            d33: v.d33
        },
        single::vessel::Vessel {
            m11: v.m11 as f32,
            m22: v.m22 as f32,
            m33: v.m33 as f32,
            d11: v.d11 as f32,
            d22: v.d22 as f32,
            d33: v.d33 as f32
        },
        0.95
    );
}

/// C1 (continuous time, eqs. (12)–(13)) by hand, with the generated controller's semantics.
struct HandC1 {
    prev: Option<f64>,
}

impl HandC1 {
    #[inline(never)]
    fn step(&mut self, x: &[f64; 3], r: &[f64; 2], rate: &[f64; 2]) -> Result<[f64; 2], StepError> {
        check_inputs(x, r, rate)?;
        let k = 3.0;
        let dx = rate[0] + k * (r[0] - x[0]);
        let dy = rate[1] + k * (r[1] - x[1]);
        let near = |a: f64, m: f64| {
            let d = a - m;
            if d.abs() < PI {
                a
            } else {
                m + (d - TAU * (d / TAU).round())
            }
        };
        let q = if dx * dx + dy * dy > 1e-24 {
            near(dy.atan2(dx), x[2])
        } else {
            self.prev.map_or(x[2], |p| near(p, x[2]))
        };
        let (s, c) = x[2].sin_cos();
        let v = dx * c + dy * s;
        let q_rate = self.prev.map_or(0.0, |p| {
            let d = q - p;
            let d = if d.abs() < PI {
                d
            } else {
                d - TAU * (d / TAU).round()
            };
            d / T
        });
        let w = q_rate + k * (q - x[2]);
        if !(v.is_finite() && w.is_finite()) {
            return Err(StepError::NonFiniteCommand { input: "v" });
        }
        self.prev = Some(q);
        Ok([v, w])
    }
}

fn c1_table(s: &[Sample]) {
    let mut g = PioneerContinuousController::new(
        PioneerContinuous {},
        PioneerContinuousGains::uniform(3.0),
        T,
        Extrapolation::Zero,
    )
    .expect("valid design");
    let mut h = HandC1 { prev: None };
    let rate = |x: &Sample| [(x.next[0] - x.now[0]) / T, (x.next[1] - x.now[1]) / T];
    for x in s {
        let a = g.step(&x.state, &x.now, &rate(x)).unwrap();
        let b = h.step(&x.state, &x.now, &rate(x)).unwrap();
        assert!(
            (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9,
            "{a:?} vs {b:?}"
        );
    }
    let (mut tg, mut th) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..50 {
        tg = tg.min(best(20, || {
            run(s, |x| {
                g.step(black_box(&x.state), &x.now, &rate(x))
                    .unwrap_or([0.0; 2])
            })
        }));
        th = th.min(best(20, || {
            run(s, |x| {
                h.step(black_box(&x.state), &x.now, &rate(x))
                    .unwrap_or([0.0; 2])
            })
        }));
    }
    println!("\nC1 (continuous time) step against its hand-written form (ns per step):");
    println!("| form | ns/step | ratio |");
    println!("|---|---:|---:|");
    println!("| generated C1 | {tg:.2} | {:.3} |", tg / th);
    println!("| hand-written C1 | {th:.2} | 1.000 |");
}

/// C3 (trapezoidal, eqs. (33)–(35)) by hand, with the generated controller's semantics: finite
/// checks, the measured velocities where given, the nearest-branch heading held when undetermined,
/// the previous decision as `θ_ez,n`, the history updated only on success.
struct HandC3 {
    prev: Option<f64>,
    command: [f64; 2],
}

impl HandC3 {
    #[inline(never)]
    fn step(
        &mut self,
        x: &[f64; 3],
        r: &[f64; 2],
        rn: &[f64; 2],
        measured: &[Option<f64>; 2],
    ) -> Result<[f64; 2], StepError> {
        check_inputs(x, r, rn)?;
        let mut un = [0.0; 2];
        for j in 0..2 {
            un[j] = match measured[j] {
                Some(v) if v.is_finite() => v,
                Some(v) => {
                    return Err(StepError::NonFinite {
                        what: "measured input",
                        name: "v",
                        value: v,
                    })
                }
                None => self.command[j],
            };
        }
        let bx = 2.0 / T * (rn[0] - K * (r[0] - x[0]) - x[0]) - un[0] * x[2].cos();
        let by = 2.0 / T * (rn[1] - K * (r[1] - x[1]) - x[1]) - un[0] * x[2].sin();
        let near = |a: f64, m: f64| {
            let d = a - m;
            if d.abs() < PI {
                a
            } else {
                m + (d - TAU * (d / TAU).round())
            }
        };
        let q = if bx * bx + by * by > 1e-24 {
            near(by.atan2(bx), x[2])
        } else {
            self.prev.map_or(x[2], |p| near(p, x[2]))
        };
        let (s, c) = q.sin_cos();
        let v = bx * c + by * s;
        let q_prev = self.prev.map_or(x[2], |p| near(p, x[2]));
        let w = 2.0 / T * (q - K * (q_prev - x[2]) - x[2]) - un[1];
        if !(v.is_finite() && w.is_finite()) {
            return Err(StepError::NonFiniteCommand { input: "v" });
        }
        self.prev = Some(q);
        self.command = [v, w];
        Ok([v, w])
    }
}

fn c3_table(s: &[Sample]) {
    let mut g = PioneerTrapezoidalController::new(
        PioneerTrapezoidal {},
        PioneerTrapezoidalGains::uniform(K),
        T,
        Extrapolation::Zero,
    )
    .expect("valid design");
    let mut h = HandC3 {
        prev: None,
        command: [0.0; 2],
    };
    let measured = |x: &Sample| [Some(0.3 + 0.1 * x.now[0].sin()), Some(0.1 * x.now[1].cos())];
    for x in s {
        let a = g
            .step_measured(&x.state, &x.now, &x.next, &measured(x))
            .unwrap();
        let b = h.step(&x.state, &x.now, &x.next, &measured(x)).unwrap();
        assert!(
            (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9,
            "{a:?} vs {b:?}"
        );
    }
    let (mut tg, mut th) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..50 {
        tg = tg.min(best(20, || {
            run(s, |x| {
                g.step_measured(black_box(&x.state), &x.now, &x.next, &measured(x))
                    .unwrap_or([0.0; 2])
            })
        }));
        th = th.min(best(20, || {
            run(s, |x| {
                h.step(black_box(&x.state), &x.now, &x.next, &measured(x))
                    .unwrap_or([0.0; 2])
            })
        }));
    }
    println!("\nC3 (trapezoidal) step against its hand-written form (ns per step):");
    println!("| form | ns/step | ratio |");
    println!("|---|---:|---:|");
    println!("| generated C3 | {tg:.2} | {:.3} |", tg / th);
    println!("| hand-written C3 | {th:.2} | 1.000 |");
}

/// `n` pseudo-random `(state, now, next)` triples of the given sizes around `scale`.
fn inputs(n: usize, nx: usize, nt: usize, scale: f64) -> Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let mut seed = 0x1234_5678_9abc_def1_u64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    (0..n)
        .map(|_| {
            let x: Vec<f64> = (0..nx).map(|_| scale * rnd()).collect();
            let r: Vec<f64> = (0..nt).map(|_| x[0] + scale * 0.1 * rnd()).collect();
            let rn: Vec<f64> = r.iter().map(|v| v + 0.05 * rnd()).collect();
            (x, r, rn)
        })
        .collect()
}

/// ns per step of the generated controller (through its array API) and of the generic path.
fn versus<const NX: usize, const NT: usize, const NU: usize>(
    mut step: impl FnMut(&[f64; NX], &[f64; NT], &[f64; NT]) -> Result<[f64; NU], StepError>,
    generic: &mut GenericLabc<'_>,
    scale: f64,
) -> (f64, f64) {
    let data = inputs(256, NX, NT, scale);
    let arrays: Vec<([f64; NX], [f64; NT], [f64; NT])> = data
        .iter()
        .map(|(x, r, rn)| {
            (
                x.as_slice().try_into().unwrap(),
                r.as_slice().try_into().unwrap(),
                rn.as_slice().try_into().unwrap(),
            )
        })
        .collect();
    let per = |total: f64| total / data.len() as f64 * N as f64;
    let (mut tg, mut tn) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..30 {
        tg = tg.min(per(best(10, || {
            arrays
                .iter()
                .map(|(x, r, rn)| step(black_box(x), r, rn).map_or(0.0, |u| u[0]))
                .sum()
        })));
        tn = tn.min(per(best(3, || {
            data.iter()
                .map(|(x, r, rn)| generic.step(black_box(x), r, rn).map_or(0.0, |u| u[0]))
                .sum()
        })));
    }
    (tg, tn)
}

fn generic_table() {
    println!("\nGenerated step against the generic runtime path on the same plant (ns per step):");
    println!("| plant | generated | generic | generic / generated |");
    println!("|---|---:|---:|---:|");
    let row =
        |name: &str, (g, n): (f64, f64)| println!("| {name} | {g:.1} | {n:.1} | {:.1}× |", n / g);

    let kin = PioneerKinematic {};
    let mut c = generated();
    let mut g = GenericLabc::new(&kin, &[0, 1], &[K, K], T).unwrap();
    row(
        "C2 (kinematic unicycle)",
        versus(|x, r, rn| c.step(x, r, rn), &mut g, 2.0),
    );

    let dynm: PioneerDynamic = DynamicPreset::P3dxLaser.model();
    let mut c = PioneerDynamicController::new(
        dynm,
        PioneerDynamicGains::uniform(0.5),
        T,
        Extrapolation::First,
    )
    .unwrap();
    let mut g = GenericLabc::new(&dynm, &[0, 1], &[0.5, 0.5], T).unwrap();
    row(
        "dynamic Pioneer (14)",
        versus(|x, r, rn| c.step(x, r, rn), &mut g, 1.0),
    );

    let v = Vessel::NOMINAL;
    let mut c =
        VesselController::new(v, VesselGains::uniform(0.95), T, Extrapolation::First).unwrap();
    let mut g = GenericLabc::new(&v, &[0, 1], &[0.95, 0.95], T).unwrap();
    row(
        "surface vessel",
        versus(|x, r, rn| c.step(x, r, rn), &mut g, 1.0),
    );

    let kk = Kinked { c: 0.3 };
    let mut c =
        KinkedController::new(kk, KinkedGains::uniform(0.6), T, Extrapolation::Zero).unwrap();
    let mut g = GenericLabc::new(&kk, &[0], &[0.6], T).unwrap();
    row(
        "numeric fallback (s + 0.3 sin s)",
        versus(|x, r, rn| c.step(x, r, rn), &mut g, 1.0),
    );
}

/// The branch of `a` (mod 2π) nearest `m`.
#[inline(always)]
fn near(a: f64, m: f64) -> f64 {
    let d = a - m;
    if d.abs() < PI {
        a
    } else {
        m + (d - TAU * (d / TAU).round())
    }
}

/// C4 (the dynamic robot in continuous time, eqs. (17)–(18)) by hand, with the generated
/// controller's semantics: finite checks, the nearest-branch heading held when undetermined,
/// backward-difference rates of `θ_ez, V_ez, W_ez` (0 at the first step), the history updated
/// only on success.
struct HandC4 {
    p: PioneerDynamicContinuous,
    k: [f64; 5],
    prev: Option<[f64; 3]>,
}

impl HandC4 {
    #[inline(never)]
    fn step(&mut self, x: &[f64; 5], r: &[f64; 2], rate: &[f64; 2]) -> Result<[f64; 2], StepError> {
        for v in x {
            if !v.is_finite() {
                return Err(StepError::NonFinite {
                    what: "state",
                    name: "x",
                    value: *v,
                });
            }
        }
        check_inputs(&[x[0], x[1], x[2]], r, rate)?;
        let (p, k) = (&self.p, &self.k);
        let bx = rate[0] + k[0] * (r[0] - x[0]);
        let by = rate[1] + k[1] * (r[1] - x[1]);
        let q = if bx * bx + by * by > 1e-24 {
            near(by.atan2(bx), x[2])
        } else {
            self.prev.map_or(x[2], |m| near(m[0], x[2]))
        };
        let (s, c) = q.sin_cos();
        let v_ez = bx * c + by * s;
        let d = |now: f64, i: usize, angle: bool| {
            self.prev.map_or(0.0, |m| {
                let diff = now - m[i];
                let diff = if angle && diff.abs() >= PI {
                    diff - TAU * (diff / TAU).round()
                } else {
                    diff
                };
                diff / T
            })
        };
        let w_ez = d(q, 0, true) + k[2] * (q - x[2]);
        let vc =
            p.a1 * (d(v_ez, 1, false) + k[3] * (v_ez - x[3])) - p.a3 * x[4] * x[4] + p.a4 * x[3];
        let wc =
            p.a2 * (d(w_ez, 2, false) + k[4] * (w_ez - x[4])) + p.a5 * x[3] * x[4] + p.a6 * x[4];
        if !(vc.is_finite() && wc.is_finite()) {
            return Err(StepError::NonFiniteCommand { input: "vc" });
        }
        self.prev = Some([q, v_ez, w_ez]);
        Ok([vc, wc])
    }
}

fn c4_table(s: &[Sample]) {
    let p: PioneerDynamicContinuous = DynamicPreset::default().model().into();
    let k = [3.0, 3.0, 6.0, 10.0, 10.0];
    let mut g = PioneerDynamicContinuousController::new(
        p,
        PioneerDynamicContinuousGains::from_array(k),
        T,
        Extrapolation::Zero,
    )
    .expect("valid design");
    let mut h = HandC4 { p, k, prev: None };
    let state = |x: &Sample| {
        [
            x.state[0],
            x.state[1],
            x.state[2],
            0.3 + 0.1 * x.now[0].sin(),
            0.1 * x.now[1].cos(),
        ]
    };
    let rate = |x: &Sample| [(x.next[0] - x.now[0]) / T, (x.next[1] - x.now[1]) / T];
    for x in s {
        let a = g.step(&state(x), &x.now, &rate(x)).unwrap();
        let b = h.step(&state(x), &x.now, &rate(x)).unwrap();
        assert!(
            (a[0] - b[0]).abs() < 1e-9 * (1.0 + a[0].abs())
                && (a[1] - b[1]).abs() < 1e-9 * (1.0 + a[1].abs()),
            "{a:?} vs {b:?}"
        );
    }
    let (mut tg, mut th) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..50 {
        tg = tg.min(best(20, || {
            run(s, |x| {
                g.step(black_box(&state(x)), &x.now, &rate(x))
                    .unwrap_or([0.0; 2])
            })
        }));
        th = th.min(best(20, || {
            run(s, |x| {
                h.step(black_box(&state(x)), &x.now, &rate(x))
                    .unwrap_or([0.0; 2])
            })
        }));
    }
    println!(
        "\nC4 (dynamic robot, continuous time) step against its hand-written form (ns per step):"
    );
    println!("| form | ns/step | ratio |");
    println!("|---|---:|---:|");
    println!("| generated C4 | {tg:.2} | {:.3} |", tg / th);
    println!("| hand-written C4 | {th:.2} | 1.000 |");
}

/// C5 (the exact map with integral action, eqs. (40)–(44)) by hand, with the generated
/// controller's semantics: finite checks, the integrals with their window and clamp, the heading
/// at the end of the arc (held when the chord vanishes), `W` from the θ row, `V` by (44) or the
/// arc-consistent form, the memory updated only on success.
struct HandC5 {
    k: f64,
    ki: f64,
    window: f64,
    limit: f64,
    integral: [f64; 2],
    prev: Option<f64>,
}

impl HandC5 {
    #[inline(never)]
    fn step(&mut self, x: &[f64; 3], r: &[f64; 2], rn: &[f64; 2]) -> Result<[f64; 2], StepError> {
        check_inputs(x, r, rn)?;
        let mut u = self.integral;
        for i in 0..2 {
            let e = r[i] - x[i];
            if e.abs() <= self.window {
                u[i] += T * e;
            }
            u[i] = u[i].clamp(-self.limit, self.limit);
        }
        let k = self.k;
        let px = (rn[0] + self.ki * u[0] - k * (r[0] - x[0]) - x[0]) / T;
        let py = (rn[1] + self.ki * u[1] - k * (r[1] - x[1]) - x[1]) / T;
        let q = if px * px + py * py > 1e-24 {
            let mut alpha = (py.atan2(px) - x[2]) % TAU;
            if alpha >= PI {
                alpha -= TAU;
            } else if alpha < -PI {
                alpha += TAU;
            }
            if alpha > PI / 2.0 {
                alpha -= PI;
            } else if alpha <= -PI / 2.0 {
                alpha += PI;
            }
            x[2] + 2.0 * alpha
        } else {
            self.prev.map_or(x[2], |p| near(p, x[2]))
        };
        let q_prev = self.prev.map_or(x[2], |p| near(p, x[2]));
        let w = (q - k * (q_prev - x[2]) - x[2]) / T;
        let phi = 0.5 * (T * w);
        let (st, ct) = x[2].sin_cos();
        let den = py * ct - px * st;
        let n2 = px * px + py * py;
        let v = if den * den >= 1e-4 * n2 && den != 0.0 {
            phi * n2 / den
        } else {
            let ratio = if phi.abs() < 1e-4 {
                1.0 + phi * phi / 6.0 + 7.0 * phi.powi(4) / 360.0
            } else {
                phi / phi.sin()
            };
            let (sa, ca) = (x[2] + phi).sin_cos();
            (px * ca + py * sa) * ratio
        };
        if !(v.is_finite() && w.is_finite()) {
            return Err(StepError::NonFiniteCommand { input: "v" });
        }
        self.prev = Some(q);
        self.integral = u;
        Ok([v, w])
    }
}

fn c5_table(s: &[Sample]) {
    let (k, ki, window, limit) = (0.5, 0.2, 0.1, 0.05);
    let mut g = PioneerExactController::new(
        PioneerExact {},
        PioneerExactGains::uniform(k),
        T,
        Extrapolation::Zero,
    )
    .expect("valid design");
    g.set_integral(PioneerExactIntegralGains {
        ki: [ki; 2],
        window,
        limit,
        back_calculation: 1.0,
    })
    .expect("valid integral gains");
    let mut h = HandC5 {
        k,
        ki,
        window,
        limit,
        integral: [0.0; 2],
        prev: None,
    };
    for x in s {
        let a = g.step(&x.state, &x.now, &x.next).unwrap();
        let b = h.step(&x.state, &x.now, &x.next).unwrap();
        assert!(
            (a[0] - b[0]).abs() < 1e-9 * (1.0 + a[0].abs()) && (a[1] - b[1]).abs() < 1e-9,
            "{a:?} vs {b:?}"
        );
    }
    let (mut tg, mut th) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..50 {
        tg = tg.min(best(20, || {
            run(s, |x| {
                g.step(black_box(&x.state), &x.now, &x.next)
                    .unwrap_or([0.0; 2])
            })
        }));
        th = th.min(best(20, || {
            run(s, |x| {
                h.step(black_box(&x.state), &x.now, &x.next)
                    .unwrap_or([0.0; 2])
            })
        }));
    }
    println!("\nC5 (exact map, integral action) step against its hand-written form (ns per step):");
    println!("| form | ns/step | ratio |");
    println!("|---|---:|---:|");
    println!("| generated C5 | {tg:.2} | {:.3} |", tg / th);
    println!("| hand-written C5 | {th:.2} | 1.000 |");
}

fn constrained_table(s: &[Sample]) {
    use labc::core::constrain::{Constrained, Fallback, InputConstraints};
    use labc::{Controller, Reference, StepInput};
    let limits = [0.3, 0.8];
    let mut plain = generated();
    let mut boxed = Constrained::new(
        generated(),
        InputConstraints::symmetric(&limits),
        Fallback::HoldLast,
    )
    .expect("valid constraints");
    let mut wheels = Constrained::new(
        generated(),
        InputConstraints::symmetric(&limits).wheel_limits(0.33, 0.32),
        Fallback::HoldLast,
    )
    .expect("valid constraints");
    let zeros = [0.0; 2];
    let time = |c: &mut dyn Controller| {
        best(20, || {
            run(s, |x| {
                let input = StepInput {
                    time: 0.0,
                    state: black_box(&x.state),
                    measured_inputs: &[],
                    reference: Reference {
                        now: &x.now,
                        next: &x.next,
                        rate: &zeros,
                        accel: &zeros,
                        preview: &[],
                    },
                };
                let mut u = [0.0; 2];
                let _ = c.step(&input, &mut u);
                u
            })
        })
    };
    let (mut tp, mut tb, mut tw) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    for _ in 0..10 {
        tp = tp.min(time(&mut plain));
        tb = tb.min(time(&mut boxed));
        tw = tw.min(time(&mut wheels));
    }
    println!("\nC2 step with constraints (|V| ≤ 0.3, |W| ≤ 0.8; wheel limits 0.32 m/s), through the Controller trait (ns per step):");
    println!("| form | ns/step | ratio to unconstrained |");
    println!("|---|---:|---:|");
    println!("| unconstrained | {tp:.1} | 1.00 |");
    println!("| small-box solver | {tb:.1} | {:.2} |", tb / tp);
    println!("| clarabel (wheel limits) | {tw:.1} | {:.2} |", tw / tp);

    // The same box declared in the model: the generated `step_within_limits`, no trait, no
    // slices, against the generated unconstrained step.
    let tight = || {
        TightUnicycleController::new(
            TightUnicycle {},
            TightUnicycleGains::uniform(K),
            T,
            Extrapolation::First,
        )
        .unwrap()
    };
    let (mut free, mut within) = (tight(), tight());
    let saturated = s
        .iter()
        .filter(|x| {
            let u = free.step(&x.state, &x.now, &x.next).unwrap_or([0.0; 2]);
            u[0].abs() > 0.3 || u[1].abs() > 0.8
        })
        .count();
    free.reset();
    let (mut tf, mut tl) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..30 {
        tf = tf.min(per_step(s, |x| {
            free.step(black_box(&x.state), &x.now, &x.next)
                .map_or(0.0, |u| u[0])
        }));
        tl = tl.min(per_step(s, |x| {
            within
                .step_within_limits(black_box(&x.state), &x.now, &x.next)
                .map_or(0.0, |u| u[0])
        }));
    }
    println!(
        "\nThe same box declared in the model (`limits {{ v = 0.3, w = 0.8 }}`; {:.0} % of the samples' commands outside it), generated inherent steps (ns per step):",
        100.0 * saturated as f64 / s.len() as f64
    );
    println!("| form | ns/step | ratio to unconstrained |");
    println!("|---|---:|---:|");
    println!("| unconstrained `step` | {tf:.1} | 1.00 |");
    println!(
        "| `step_within_limits` (small-box solver) | {tl:.1} | {:.2} |",
        tl / tf
    );
}

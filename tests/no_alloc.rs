//! A generated controller step allocates nothing (counted by a global allocator, per thread): C2,
//! the dynamic Pioneer, the vessel (rotation with an offset), a numeric-fallback block, and C2
//! with box bounds and rate limits solved by the exact small-box solver.
#![allow(unsafe_code)] // the counting allocator

use labc::models::{
    DynamicPreset, PioneerDynamicController, PioneerDynamicGains, PioneerKinematic,
    PioneerKinematicController, PioneerKinematicGains, Vessel, VesselController, VesselGains,
};
use labc::Extrapolation;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::Ordering;

struct Counting;

thread_local! {
    /// Only allocations of the test's own thread count (the test harness's threads, and the
    /// other tests, allocate on their own schedule).
    static COUNTED: Cell<bool> = const { Cell::new(false) };
    /// This thread's counted allocations.
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

/// The counted allocations of this thread so far.
struct Allocations;

impl Allocations {
    fn load(&self, _: Ordering) -> usize {
        COUNT.with(Cell::get)
    }
}

static ALLOCATIONS: Allocations = Allocations;

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // `try_with`: the thread-locals may already be gone while a thread shuts down.
        if COUNTED.try_with(Cell::get).unwrap_or(false) {
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        }
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn step_does_not_allocate() {
    COUNTED.with(|c| c.set(true));
    let mut c = PioneerKinematicController::new(
        PioneerKinematic {},
        PioneerKinematicGains::uniform(0.9),
        0.1,
        Extrapolation::Second,
    )
    .unwrap();
    let mut s = [0.0, 0.0, 0.0];
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let mut sum = 0.0;
    for n in 0..1000 {
        let t = n as f64 * 0.1;
        let u = c
            .step(&s, &[t.sin(), t.cos()], &[(t + 0.1).sin(), (t + 0.1).cos()])
            .unwrap();
        // Error paths allocate nothing either.
        let _ = c.step(&[f64::NAN, 0.0, 0.0], &[0.0, 0.0], &[0.0, 0.0]);
        s = [
            s[0] + 0.1 * u[0] * s[2].cos(),
            s[1] + 0.1 * u[0] * s[2].sin(),
            s[2] + 0.1 * u[1],
        ];
        sum += u[0];
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert!(sum.is_finite());
    assert_eq!(after - before, 0, "the controller step allocated");
    every_kind_of_generated_step_does_not_allocate();
}

labc::labc_model! {
    /// A block only the numeric fallback solves.
    pub struct Kinked;
    params { }
    states { a, s }
    inputs { u }
    dynamics {
        der(a) = s + 0.3 * sin(s);
        der(s) = u;
    }
    tracked { a }
    sacrificed { s }
}

/// Steps with states and references that vary, and once with a NaN, counting allocations.
fn allocations<const NX: usize, const NT: usize, const NU: usize>(
    mut step: impl FnMut(&[f64; NX], &[f64; NT], &[f64; NT]) -> Result<[f64; NU], labc::StepError>,
) -> usize {
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let mut ok = 0;
    for n in 0..500 {
        let t = n as f64 * 0.1;
        let x: [f64; NX] = std::array::from_fn(|i| (t + i as f64).sin());
        let r: [f64; NT] = std::array::from_fn(|i| (0.5 * t + i as f64).cos());
        let rn: [f64; NT] = std::array::from_fn(|i| r[i] + 0.01);
        ok += usize::from(step(&x, &r, &rn).is_ok());
        let mut bad = x;
        bad[0] = f64::NAN;
        assert!(step(&bad, &r, &rn).is_err());
    }
    assert!(ok > 400, "{ok}");
    ALLOCATIONS.load(Ordering::SeqCst) - before
}

/// Part of [`step_does_not_allocate`] (on the same counted thread).
fn every_kind_of_generated_step_does_not_allocate() {
    let p = DynamicPreset::P3dxLaser.model();
    let mut d = PioneerDynamicController::new(
        p,
        PioneerDynamicGains::uniform(0.5),
        0.1,
        Extrapolation::First,
    )
    .unwrap();
    assert_eq!(
        allocations(|x, r, rn| d.step(x, r, rn)),
        0,
        "dynamic Pioneer"
    );
    let mut v = VesselController::new(
        Vessel::NOMINAL,
        VesselGains::uniform(0.9),
        0.1,
        Extrapolation::Second,
    )
    .unwrap();
    assert_eq!(allocations(|x, r, rn| v.step(x, r, rn)), 0, "vessel");
    // The predictive design, with its preview and memory of past decisions.
    let mut q = labc::models::PioneerDynamicPredictiveController::new(
        DynamicPreset::P3dxLaser.predictive_model(),
        labc::models::PioneerDynamicPredictiveGains::uniform(0.5),
        0.1,
        Extrapolation::First,
    )
    .unwrap();
    assert_eq!(
        allocations(|x, r, rn| q.step(
            x,
            r,
            rn,
            &[[r[0] + 0.02, r[1] + 0.02], [r[0] + 0.03, r[1] + 0.03]]
        )),
        0,
        "predictive dynamic Pioneer"
    );
    let mut k = KinkedController::new(
        Kinked {},
        KinkedGains::uniform(0.6),
        0.1,
        Extrapolation::Zero,
    )
    .unwrap();
    assert_eq!(
        allocations(|x, r, rn| k.step(x, r, rn)),
        0,
        "numeric fallback"
    );
    interpreted_steps_do_not_allocate();
}

/// The interpreter's step (`step_into`) allocates nothing after construction: C2, the dynamic
/// Pioneer and the numeric-fallback block, read from their declarations.
fn interpreted_steps_do_not_allocate() {
    use labc::interpreted::SourceModel;
    fn interpreted<const NX: usize, const NT: usize, const NU: usize>(
        m: &SourceModel,
        params: &[f64],
        gain: f64,
    ) -> usize {
        let n = m.gain_names().unwrap().len();
        let mut c = m
            .controller(params, &vec![gain; n], 0.1, Some(Extrapolation::First))
            .unwrap();
        let i = c.interpreter();
        let mut ahead = vec![0.0; i.code().program().ahead() * NT];
        allocations(|x: &[f64; NX], r: &[f64; NT], rn: &[f64; NT]| {
            let mut u = [0.0; NU];
            for (k, a) in ahead.iter_mut().enumerate() {
                *a = r[k % NT] + 0.01 * (2 + k / NT) as f64;
            }
            i.step_ahead_into(x, r, rn, &[], &ahead, &[], &mut u)
                .map(|()| u)
        })
    }
    let pioneer = std::fs::read_to_string("labc-models/src/pioneer.rs").unwrap();
    let load = |name| SourceModel::parse(&pioneer, "pioneer.rs", Some(name)).unwrap();
    let c2 = load("PioneerKinematic");
    assert_eq!(interpreted::<3, 2, 2>(&c2, &[], 0.9), 0, "interpreted C2");
    let p = DynamicPreset::P3dxLaser.model();
    let d = load("PioneerDynamic");
    let params = p.param_values();
    assert_eq!(
        interpreted::<5, 2, 2>(&d, &params, 0.5),
        0,
        "interpreted dynamic Pioneer"
    );
    let d = load("PioneerDynamicPredictive");
    assert_eq!(
        interpreted::<5, 2, 2>(&d, &params, 0.5),
        0,
        "interpreted predictive dynamic Pioneer"
    );
    let kinked = SourceModel::parse(
        "labc::labc_model! { pub struct Kinked; params { } states { a, s } inputs { u }
         dynamics { der(a) = s + 0.3 * sin(s); der(s) = u; } tracked { a } sacrificed { s } }",
        "kinked.rs",
        None,
    )
    .unwrap();
    assert_eq!(
        interpreted::<2, 1, 1>(&kinked, &[], 0.6),
        0,
        "interpreted numeric fallback"
    );
}

#[test]
fn a_box_constrained_step_does_not_allocate() {
    use labc::core::constrain::{Constrained, ConstrainedStatus, Fallback, InputConstraints};
    use labc::{Controller, Reference, StepInput};
    COUNTED.with(|c| c.set(true));
    let inner = PioneerKinematicController::new(
        PioneerKinematic {},
        PioneerKinematicGains::uniform(0.9),
        0.1,
        Extrapolation::Zero,
    )
    .unwrap();
    let mut spec = InputConstraints::symmetric(&[0.3, 0.8]);
    spec.rate = vec![0.1, 0.5];
    let mut c = Constrained::new(inner, spec, Fallback::HoldLast).unwrap();
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let mut constrained = 0;
    for n in 0..1000 {
        let t = n as f64 * 0.1;
        let (now, next) = (
            [2.0 + t.sin(), t.cos()],
            [2.0 + (t + 0.1).sin(), (t + 0.1).cos()],
        );
        let input = StepInput {
            time: t,
            state: &[0.0, 0.0, 0.3],
            measured_inputs: &[],
            reference: Reference {
                now: &now,
                next: &next,
                rate: &[0.0, 0.0],
                accel: &[0.0, 0.0],
                preview: &[],
            },
        };
        let mut u = [0.0; 2];
        c.step(&input, &mut u).unwrap();
        constrained += usize::from(c.status() == ConstrainedStatus::Constrained);
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    COUNTED.with(|c| c.set(false));
    assert!(constrained > 500, "{constrained}");
    assert_eq!(after - before, 0, "the box-constrained step allocated");
}

//! A generated controller step allocates nothing (counted by a global allocator).
#![allow(unsafe_code)] // the counting allocator

use labc::models::{PioneerKinematic, PioneerKinematicController, PioneerKinematicGains};
use labc::Extrapolation;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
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
}

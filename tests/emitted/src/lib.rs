//! Every controller `labc emit` writes is compiled here and run against the macro's controller of
//! the same declaration (see `build.rs`): the golden files of labc-models (std, f64), their f32
//! and `no_std` builds, and every plant declared in the root tests and the examples.

#![deny(warnings)]
#![allow(missing_docs, clippy::all, rustdoc::broken_intra_doc_links)]

include!(concat!(env!("OUT_DIR"), "/generated.rs"));

/// The runtime path that `tests/it/hygiene.rs` gives its `Elsewhere` model (`crate = path;`).
pub mod reexport {
    /// The labc facade under another name.
    pub mod runtime {
        pub use labc::*;
    }
}

/// An emitted controller seen through `labc::Controller` (its inputs and outputs converted to
/// and from its float type).
pub struct Adapter<C>(pub C);

/// An emitted controller's error as a labc one (only whether a step failed is compared).
pub fn step_error(_message: &str) -> labc::StepError {
    labc::StepError::Singular { row: "(emitted)" }
}

/// One emitted controller and its macro twin.
pub struct Entry {
    /// The declaring file.
    pub source: &'static str,
    /// The model's name.
    pub model: &'static str,
    /// How it was emitted.
    pub variant: &'static str,
    /// Emitted in f32.
    pub single: bool,
    /// Declared in labc-models.
    pub from_models: bool,
    /// States, tracked states, inputs.
    pub dims: (usize, usize, usize),
    /// A continuous-time design (gains are rates).
    pub continuous: bool,
    /// The model as a plant, from its parameters.
    pub plant: fn(&[f64]) -> Box<dyn labc::Model>,
    /// The macro's controller from parameters, gains (one: the same for every state; else in
    /// the gains' order), period and integral gain.
    pub by_macro: fn(&[f64], &[f64], f64, f64) -> Box<dyn labc::Controller>,
    /// The emitted controller, the same way.
    pub emitted: fn(&[f64], &[f64], f64, f64) -> Box<dyn labc::Controller>,
    /// C entries whose design decides references: the macro's controller and the C one, from
    /// parameters, gains, period and the decided references' lower and upper bounds.
    pub bounded: Option<(Bounded, Bounded)>,
    /// C entries of models that declare limits: the macro's controller constrained to them
    /// (`constrained(Fallback::HoldLast)`) and the C one's `step_within_limits`, from
    /// parameters, gains and period.
    pub within: Option<(Within, Within)>,
    /// The number of decided references.
    pub decided: usize,
}

/// A controller with bounds on its decided references.
pub type Bounded = fn(&[f64], &[f64], f64, &[f64], &[f64]) -> Box<dyn labc::Controller>;

/// A controller kept within its actuator limits.
pub type Within = fn(&[f64], &[f64], f64) -> Box<dyn labc::Controller>;

/// The entry points of one C controller's test shim (doubles in and out; see `build_c.rs`).
pub struct CFns {
    /// Init (and the integral action): parameters, gains (one per gain), period, integral gain,
    /// status out; NULL on failure.
    pub new:
        unsafe extern "C" fn(*const f64, *const f64, f64, f64, *mut i32) -> *mut core::ffi::c_void,
    /// One step: state, z_ref,n, z_ref,n+1 (or the rates), accelerations or the samples ahead,
    /// measured inputs and which are measured, command out; the status.
    pub step: unsafe extern "C" fn(
        *mut core::ffi::c_void,
        *const f64,
        *const f64,
        *const f64,
        *const f64,
        *const f64,
        *const u8,
        *mut f64,
    ) -> i32,
    /// Forget the memory.
    pub reset: unsafe extern "C" fn(*mut core::ffi::c_void),
    /// The command applied.
    pub applied: unsafe extern "C" fn(*mut core::ffi::c_void, *const f64),
    /// Free the controller.
    pub free: unsafe extern "C" fn(*mut core::ffi::c_void),
    /// A status code's name.
    pub status_name: unsafe extern "C" fn(i32) -> *const core::ffi::c_char,
    /// Double, plain step form: `n` steps over `n` states, `z_ref,n` and `z_ref,n+1` (or rates)
    /// in a C loop, the sum of the first commands.
    pub bench: Option<
        unsafe extern "C" fn(
            *mut core::ffi::c_void,
            i32,
            *const f64,
            *const f64,
            *const f64,
        ) -> f64,
    >,
    /// `step_within_limits`, called as `step` (the measured inputs ignored), where the model
    /// declares limits.
    pub within: Option<
        unsafe extern "C" fn(
            *mut core::ffi::c_void,
            *const f64,
            *const f64,
            *const f64,
            *const f64,
            *const f64,
            *const u8,
            *mut f64,
        ) -> i32,
    >,
    /// `set_reference_bounds`, where the design decides references.
    pub set_bounds:
        Option<unsafe extern "C" fn(*mut core::ffi::c_void, *const f64, *const f64) -> i32>,
}

/// What the Rust side knows of a C controller.
pub struct CMeta {
    pub states: &'static [&'static str],
    pub inputs: &'static [&'static str],
    pub tracked: &'static [&'static str],
    /// Number of gains.
    pub gains: usize,
    pub preview: usize,
    /// Samples beyond z_ref,n+1 the step reads (predictive designs).
    pub ahead: usize,
    /// The step reads the references' accelerations.
    pub accel: bool,
    /// A continuous-time design (it reads the references' rates, not z_ref,n+1).
    pub continuous: bool,
    /// Emitted in float: its period is the float nearest the one given (the sample time the
    /// harness runs it at, and that of the samples ahead, as with the Rust float adapter).
    pub single: bool,
}

/// An emitted C controller seen through `labc::Controller`.
pub struct CController {
    fns: &'static CFns,
    meta: CMeta,
    handle: *mut core::ffi::c_void,
    period: f64,
    within: bool,
}

impl CController {
    /// Builds the C controller as the Rust twins are built (one gain: the same for every
    /// state); panics when the C init refuses the settings.
    pub fn new(
        fns: &'static CFns,
        meta: CMeta,
        p: &[f64],
        k: &[f64],
        period: f64,
        ki: f64,
    ) -> Self {
        let gains: Vec<f64> = if k.len() == 1 {
            vec![k[0]; meta.gains]
        } else {
            k.to_vec()
        };
        assert_eq!(gains.len(), meta.gains, "gains");
        let params: Vec<f64> = if p.is_empty() { vec![0.0] } else { p.to_vec() };
        let mut status = -1;
        // SAFETY: the shim reads as many parameters and gains as the model has (`p` holds at
        // least as many: the callers pass a model's parameters or 12 values) and writes status.
        let handle = unsafe { (fns.new)(params.as_ptr(), gains.as_ptr(), period, ki, &mut status) };
        assert!(
            !handle.is_null(),
            "C init failed: {}",
            Self::name(fns, status)
        );
        let period = if meta.single {
            f64::from(period as f32)
        } else {
            period
        };
        CController {
            fns,
            meta,
            handle,
            period,
            within: false,
        }
    }

    /// Steps by `step_within_limits` from now on; panics where the model declares no limits.
    pub fn within_limits(mut self) -> Self {
        assert!(self.fns.within.is_some(), "no step_within_limits");
        self.within = true;
        self
    }

    /// `set_reference_bounds`; panics where the C controller refuses them.
    pub fn set_reference_bounds(&mut self, lower: &[f64], upper: &[f64]) {
        let f = self.fns.set_bounds.expect("no decided references");
        // SAFETY: a live handle and ND values each (the callers pass as many).
        let status = unsafe { f(self.handle, lower.as_ptr(), upper.as_ptr()) };
        assert_eq!(status, 0, "{}", Self::name(self.fns, status));
    }

    /// Its shim's entry points.
    pub fn fns(&self) -> &'static CFns {
        self.fns
    }

    /// The C controller (for the bench's loop).
    pub fn handle(&self) -> *mut core::ffi::c_void {
        self.handle
    }

    /// A status code's name.
    pub fn name(fns: &CFns, status: i32) -> String {
        // SAFETY: the shim returns a static NUL-terminated string for every code.
        unsafe { core::ffi::CStr::from_ptr((fns.status_name)(status)) }
            .to_string_lossy()
            .into_owned()
    }
}

impl Drop for CController {
    fn drop(&mut self) {
        // SAFETY: the handle came from `new` and is freed once.
        unsafe { (self.fns.free)(self.handle) }
    }
}

impl labc::Controller for CController {
    fn state_names(&self) -> &'static [&'static str] {
        self.meta.states
    }
    fn input_names(&self) -> &'static [&'static str] {
        self.meta.inputs
    }
    fn tracked_names(&self) -> &'static [&'static str] {
        self.meta.tracked
    }
    fn period(&self) -> f64 {
        self.period
    }
    fn reset(&mut self) {
        // SAFETY: a live handle.
        unsafe { (self.fns.reset)(self.handle) }
    }
    fn preview(&self) -> usize {
        self.meta.preview
    }
    fn applied(&mut self, applied: &[f64]) {
        assert_eq!(applied.len(), self.meta.inputs.len());
        // SAFETY: a live handle and NU values.
        unsafe { (self.fns.applied)(self.handle, applied.as_ptr()) }
    }
    fn step(
        &mut self,
        input: &labc::StepInput<'_>,
        command: &mut [f64],
    ) -> Result<(), labc::ControlError> {
        let (nx, nt, nu) = (
            self.meta.states.len(),
            self.meta.tracked.len(),
            self.meta.inputs.len(),
        );
        assert!(input.state.len() == nx && input.reference.now.len() == nt && command.len() == nu);
        let extra: Vec<f64> = if self.meta.ahead > 0 {
            let mut out = vec![0.0; self.meta.ahead * nt];
            labc::core::model::fill_reference_ahead(&input.reference, self.period, &mut out);
            out
        } else if self.meta.accel {
            input.reference.accel.to_vec()
        } else {
            vec![0.0]
        };
        let mut measured = vec![0.0; nu];
        let mut has = vec![0u8; nu];
        for j in 0..nu {
            if let Some(Some(v)) = input.measured_inputs.get(j) {
                measured[j] = *v;
                has[j] = 1;
            }
        }
        let mut u = vec![0.0; nu];
        // SAFETY: a live handle; every array has the length the shim reads.
        let step = if self.within {
            self.fns.within.expect("checked in within_limits")
        } else {
            self.fns.step
        };
        let status = unsafe {
            (step)(
                self.handle,
                input.state.as_ptr(),
                input.reference.now.as_ptr(),
                if self.meta.continuous {
                    input.reference.rate.as_ptr()
                } else {
                    input.reference.next.as_ptr()
                },
                extra.as_ptr(),
                measured.as_ptr(),
                has.as_ptr(),
                u.as_mut_ptr(),
            )
        };
        if status == 0 {
            command.copy_from_slice(&u);
            Ok(())
        } else {
            Err(step_error(&Self::name(self.fns, status)).into())
        }
    }
}

/// The C runtime's functions in double behind exported wrappers (`build_c.rs`), for
/// `tests/c_runtime.rs`.
pub mod runtime_c {
    extern "C" {
        pub fn rc_wrap_pi(a: f64) -> f64;
        pub fn rc_unwrap_near(a: f64, near: f64) -> f64;
        pub fn rc_polar_angle(p1: f64, p2: f64, m: f64, has: i32, prev: f64) -> f64;
        pub fn rc_rotation_offset(
            p1: f64,
            p2: f64,
            w: f64,
            m: f64,
            has: i32,
            prev: f64,
            mag: *mut f64,
        ) -> f64;
        pub fn rc_chord_angle(p1: f64, p2: f64, m: f64, has: i32, prev: f64) -> f64;
        pub fn rc_chord_speed(p1: f64, p2: f64, theta: f64, phi: f64, out: *mut f64) -> i32;
        pub fn rc_invert(h: i32, n: i32, y: f64, has: i32, m: f64, out: *mut f64) -> i32;
        pub fn rc_invert_saturating(
            h: i32,
            n: i32,
            y: f64,
            has: i32,
            m: f64,
            out: *mut f64,
            moved: *mut i32,
        ) -> i32;
        pub fn rc_extrapolate(
            count: i32,
            pushed: *const f64,
            now: f64,
            order: i32,
            angle: i32,
        ) -> f64;
        pub fn rc_backward_rate(now: f64, has: i32, prev: f64, period: f64, angle: i32) -> f64;
        pub fn rc_integrate_higher(
            previous: f64,
            lower: f64,
            error: f64,
            period: f64,
            window: f64,
            limit: f64,
        ) -> f64;
        pub fn rc_back_calculate(u: f64, c: f64) -> f64;
        pub fn rc_schur_stable(c: *const f64, len: i32) -> i32;
        pub fn rc_least_squares(
            rows: i32,
            cols: i32,
            a: *const f64,
            b: *const f64,
            z: *mut f64,
        ) -> i32;
        pub fn rc_bounded_block(
            rows: i32,
            cols: i32,
            a: *const f64,
            b: *const f64,
            z: *const f64,
            lower: *const f64,
            upper: *const f64,
            out: *mut f64,
        );
        pub fn rc_levenberg_marquardt(
            problem: i32,
            p: *const f64,
            z: *mut f64,
            converged: *mut i32,
        ) -> i32;
    }
}

/// The root tests' shared helpers (their random sequence, `Lcg`).
#[path = "../../common/mod.rs"]
pub mod common;
pub use common::Lcg;

/// The nominal parameters of a labc-models model, in declaration order (the P3-DX preset for
/// the dynamic robot, the nominal ship for the vessels, none for the kinematic robot).
pub fn nominal_params(model: &str) -> Vec<f64> {
    if model.starts_with("PioneerDynamic") {
        let p = labc::models::DynamicPreset::P3dxLaser.model();
        vec![p.a1, p.a2, p.a3, p.a4, p.a5, p.a6]
    } else if model.starts_with("Vessel") {
        let v = labc::models::Vessel::NOMINAL;
        vec![v.m11, v.m22, v.m33, v.d11, v.d22, v.d33]
    } else {
        Vec::new()
    }
}

//! The C side of the check: every controller emitted as C99 (double and float), a test shim
//! per controller that gives the Rust side one calling convention (doubles in and out, the
//! settings the Rust twins use), all compiled with warnings as errors into one static library,
//! and the Rust declarations of the shims.

use labc_codegen::c::render_c;
use labc_codegen::{Derived, Float};
use std::fmt::Write;
use std::path::Path;

/// One controller rendered as C and its shim, or why the C renderer refused it.
pub struct CModel {
    /// The prefix of every C name (unique across the check).
    pub prefix: String,
    pub float: Float,
    /// Rendered, or the refusal.
    pub rendered: Result<(), String>,
    /// The shim has a bench loop.
    pub bench: bool,
    /// The controller has `step_within_limits`.
    pub within: bool,
    /// The controller has `set_reference_bounds`.
    pub bounds: bool,
}

/// -O2 where the profile optimises (the bench times the C step at -O2), -O0 in the tests'
/// default profile (half the compile time of -O2).
fn opt_level() -> u32 {
    if std::env::var("OPT_LEVEL").as_deref() == Ok("0") {
        0
    } else {
        2
    }
}

/// The compiler flags every emitted file must compile clean with.
pub fn strict_flags(float: Float) -> Vec<&'static str> {
    let mut flags = vec![
        "-std=c99",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-pedantic",
        "-Wshadow",
    ];
    if float == Float::F32 {
        flags.push("-Wdouble-promotion");
    }
    flags
}

/// Renders `d` as C into `dir` (`<prefix>.c`, `<prefix>.h`, `<prefix>_shim.c`).
pub fn render(d: &Derived, float: Float, prefix: &str, dir: &Path) -> CModel {
    let header_name = format!("{prefix}.h");
    let mut bench = false;
    let (mut within, mut bounds) = (false, false);
    let rendered = match render_c(d, float, &header_name, Some(prefix)) {
        Ok(files) => {
            std::fs::write(dir.join(&header_name), &files.header).unwrap();
            std::fs::write(dir.join(format!("{prefix}.c")), &files.source).unwrap();
            within = files
                .header
                .contains(&format!("{prefix}_step_within_limits("));
            bounds = files
                .header
                .contains(&format!("{prefix}_set_reference_bounds("));
            let mut text = shim(d, prefix, &files.header);
            if bench_loop(d, float, &files.header, prefix) {
                text.push_str(&bench_shim(prefix));
                bench = true;
            }
            std::fs::write(dir.join(format!("{prefix}_shim.c")), text).unwrap();
            Ok(())
        }
        Err(e) => Err(e.to_string()),
    };
    CModel {
        prefix: prefix.to_string(),
        float,
        rendered,
        bench,
        within,
        bounds,
    }
}

/// The shim: `new` (init, and the integral action the Rust twins get), `step` from doubles,
/// `reset`, `applied`, `free`.
fn shim(d: &Derived, pre: &str, header: &str) -> String {
    let up = pre.to_ascii_uppercase();
    let p = &d.controller.as_ref().unwrap().program;
    let np = d.model.params.len();
    let measures = header.contains(&format!("{pre}_step_measured("));
    let applied = header.contains(&format!("void {pre}_applied("));
    let mut s = String::new();
    let _ = writeln!(
        s,
        "/* Test shim of the lockstep check (allocates: never in a robot). */\n#include <math.h>\n#include <stdlib.h>\n#include <string.h>\n#include \"{pre}.h\"\n\ntypedef {pre}_real R;\n#define AT_LEAST_1(n) ((n) > 0 ? (n) : 1)\n"
    );
    let _ = writeln!(
        s,
        "void *{pre}_shim_new(const double *p, const double *k, double period, double ki, int *status) {{\n    {pre}_controller *c = malloc(sizeof *c);\n    {pre}_gains gains;\n    R *g = (R *)&gains;\n    int i;\n    for (i = 0; i < {up}_NG; i++) {{\n        g[i] = (R)k[i];\n    }}"
    );
    if np > 0 {
        let _ = writeln!(
            s,
            "    {pre}_params params;\n    R *q = (R *)&params;\n    for (i = 0; i < {up}_NP; i++) {{\n        q[i] = (R)p[i];\n    }}\n    *status = (int){pre}_init(c, &params, &gains, (R)period, {up}_DEFAULT_EXTRAPOLATION);"
        );
    } else {
        let _ = writeln!(
            s,
            "    (void)p;\n    *status = (int){pre}_init(c, &gains, (R)period, {up}_DEFAULT_EXTRAPOLATION);"
        );
    }
    if p.integrators.is_empty() {
        s.push_str("    (void)ki;\n");
    } else {
        let _ = writeln!(
            s,
            "    if (*status == 0 && ki != 0.0) {{\n        {pre}_integral integral;\n        memset(&integral, 0, sizeof integral);\n        for (i = 0; i < {up}_NT; i++) {{\n            integral.ki[i] = (R)ki;\n        }}\n        integral.window = (R)0.5;\n        integral.limit = (R)INFINITY;\n        integral.back_calculation = (R)1.0;\n        *status = (int){pre}_set_integral(c, &integral);\n    }}"
        );
    }
    let _ = writeln!(
        s,
        "    if (*status != 0) {{\n        free(c);\n        return NULL;\n    }}\n    return c;\n}}\n"
    );
    let second = if p.continuous() {
        "ref_rate"
    } else {
        "ref_next"
    };
    let (extra_len, extra_arg) = if p.ahead() > 0 {
        (format!("{up}_AHEAD * {up}_NT"), "extra_r, ")
    } else if p.reads_accelerations() {
        (format!("{up}_NT"), "extra_r, ")
    } else {
        ("0".to_string(), "")
    };
    let _ = writeln!(
        s,
        "int {pre}_shim_step(void *ctl, const double *x, const double *now, const double *{second}, const double *extra,\n    const double *measured, const unsigned char *has_measured, double *u) {{\n    {pre}_controller *c = ctl;\n    R x_r[{up}_NX], now_r[{up}_NT], second_r[{up}_NT], u_r[{up}_NU];\n    R extra_r[AT_LEAST_1({extra_len})];\n    R measured_r[{up}_NU];\n    int i, n = 0, status;\n    for (i = 0; i < {up}_NX; i++) {{\n        x_r[i] = (R)x[i];\n    }}\n    for (i = 0; i < {up}_NT; i++) {{\n        now_r[i] = (R)now[i];\n        second_r[i] = (R){second}[i];\n    }}\n    for (i = 0; i < {extra_len}; i++) {{\n        extra_r[i] = (R)extra[i];\n    }}\n    for (i = 0; i < {up}_NU; i++) {{\n        measured_r[i] = has_measured[i] ? (R)measured[i] : (R)0.0;\n        n += has_measured[i] ? 1 : 0;\n    }}\n    (void)extra_r;\n    (void)measured_r;\n    (void)n;"
    );
    if measures {
        // A plant that measures some inputs only: the others are the last command applied.
        let _ = writeln!(
            s,
            "    for (i = 0; i < {up}_NU; i++) {{\n        if (!has_measured[i]) {{\n            measured_r[i] = c->prev_command[i];\n        }}\n    }}\n    status = (int){pre}_step_measured(c, x_r, now_r, second_r, {extra_arg}n > 0 ? measured_r : NULL, u_r);"
        );
    } else {
        let _ = writeln!(
            s,
            "    status = (int){pre}_step(c, x_r, now_r, second_r, {extra_arg}u_r);"
        );
    }
    let _ = writeln!(
        s,
        "    if (status == 0) {{\n        for (i = 0; i < {up}_NU; i++) {{\n            u[i] = (double)u_r[i];\n        }}\n    }}\n    return status;\n}}\n"
    );
    let _ = writeln!(
        s,
        "void {pre}_shim_reset(void *ctl) {{\n    {pre}_reset(ctl);\n}}\n\nvoid {pre}_shim_free(void *ctl) {{\n    free(ctl);\n}}\n"
    );
    let _ = writeln!(
        s,
        "void {pre}_shim_applied(void *ctl, const double *applied) {{\n    R a[{up}_NU];\n    int i;\n    for (i = 0; i < {up}_NU; i++) {{\n        a[i] = (R)applied[i];\n    }}"
    );
    if applied {
        let _ = writeln!(s, "    {pre}_applied(ctl, a);");
    } else {
        s.push_str("    (void)ctl;\n    (void)a;\n");
    }
    s.push_str("}\n\n");
    let _ = writeln!(
        s,
        "const char *{pre}_shim_status_name(int status) {{\n    return {pre}_status_name(({pre}_status)status);\n}}"
    );
    if header.contains(&format!("{pre}_step_within_limits(")) {
        let _ = writeln!(
            s,
            "\nint {pre}_shim_within(void *ctl, const double *x, const double *now, const double *second, const double *extra,\n    const double *measured, const unsigned char *has_measured, double *u) {{\n    R x_r[{up}_NX], now_r[{up}_NT], second_r[{up}_NT], u_r[{up}_NU];\n    R extra_r[AT_LEAST_1({extra_len})];\n    int i, status;\n    (void)measured;\n    (void)has_measured;\n    for (i = 0; i < {up}_NX; i++) {{\n        x_r[i] = (R)x[i];\n    }}\n    for (i = 0; i < {up}_NT; i++) {{\n        now_r[i] = (R)now[i];\n        second_r[i] = (R)second[i];\n    }}\n    for (i = 0; i < {extra_len}; i++) {{\n        extra_r[i] = (R)extra[i];\n    }}\n    (void)extra_r;\n    status = (int){pre}_step_within_limits(ctl, x_r, now_r, second_r, {extra_arg}u_r);\n    if (status == 0) {{\n        for (i = 0; i < {up}_NU; i++) {{\n            u[i] = (double)u_r[i];\n        }}\n    }}\n    return status;\n}}"
        );
    }
    if header.contains(&format!("{pre}_set_reference_bounds(")) {
        let _ = writeln!(
            s,
            "\nint {pre}_shim_set_bounds(void *ctl, const double *lower, const double *upper) {{\n    R lo[{up}_ND], hi[{up}_ND];\n    int i;\n    for (i = 0; i < {up}_ND; i++) {{\n        lo[i] = (R)lower[i];\n        hi[i] = (R)upper[i];\n    }}\n    return (int){pre}_set_reference_bounds(ctl, lo, hi);\n}}"
        );
    }
    s
}

/// Whether the shim has a bench loop: double, and a step of the plain form (state, `z_ref,n`,
/// `z_ref,n+1` or the rates).
fn bench_loop(d: &Derived, float: Float, header: &str, pre: &str) -> bool {
    let p = &d.controller.as_ref().unwrap().program;
    float == Float::F64
        && p.ahead() == 0
        && !p.reads_accelerations()
        && !header.contains(&format!("{pre}_step_measured("))
}

/// `bench`: `n` steps over sample arrays, called in C as a C user calls the step; returns the
/// sum of the first command (so that nothing is optimised away).
fn bench_shim(pre: &str) -> String {
    let up = pre.to_ascii_uppercase();
    format!(
        "\ndouble {pre}_shim_bench(void *ctl, int n, const double *x, const double *now, const double *second) {{\n    {pre}_controller *c = ctl;\n    double u[{up}_NU];\n    double sum = 0.0;\n    int i;\n    for (i = 0; i < n; i++) {{\n        if ({pre}_step(c, x + i * {up}_NX, now + i * {up}_NT, second + i * {up}_NT, u) == {up}_OK) {{\n            sum += u[0];\n        }}\n    }}\n    return sum;\n}}\n"
    )
}

/// Compiles every rendered controller (warnings as errors) and the shims into `liblabc_c.a`.
pub fn compile(models: &[CModel], dir: &Path) {
    let rendered: Vec<&CModel> = models.iter().filter(|m| m.rendered.is_ok()).collect();
    for float in [Float::F64, Float::F32] {
        let mut b = cc::Build::new();
        b.warnings(false)
            .cargo_warnings(false)
            .opt_level(opt_level());
        for f in strict_flags(float) {
            b.flag(f);
        }
        let mut any = false;
        for m in rendered.iter().filter(|m| m.float == float) {
            b.file(dir.join(format!("{}.c", m.prefix)));
            any = true;
        }
        if any {
            b.compile(match float {
                Float::F64 => "labc_c_double",
                Float::F32 => "labc_c_single",
            });
        }
    }
    let mut b = cc::Build::new();
    b.warnings(false)
        .cargo_warnings(false)
        .opt_level(opt_level())
        .flag("-std=c99");
    for m in &rendered {
        b.file(dir.join(format!("{}_shim.c", m.prefix)));
    }
    b.compile("labc_c_shims");
}

/// The Rust declarations of one controller's shim and its `CFns`.
pub fn declarations(m: &CModel) -> String {
    let pre = &m.prefix;
    let (within_decl, within) = if m.within {
        (
            format!("    fn {pre}_shim_within(c: *mut core::ffi::c_void, x: *const f64, now: *const f64, second: *const f64, extra: *const f64, measured: *const f64, has_measured: *const u8, u: *mut f64) -> i32;\n"),
            format!("Some({pre}_shim_within)"),
        )
    } else {
        (String::new(), "None".to_string())
    };
    let (bounds_decl, bounds) = if m.bounds {
        (
            format!("    fn {pre}_shim_set_bounds(c: *mut core::ffi::c_void, lower: *const f64, upper: *const f64) -> i32;\n"),
            format!("Some({pre}_shim_set_bounds)"),
        )
    } else {
        (String::new(), "None".to_string())
    };
    let (bench_decl, bench) = if m.bench {
        (
            format!("    fn {pre}_shim_bench(c: *mut core::ffi::c_void, n: i32, x: *const f64, now: *const f64, second: *const f64) -> f64;\n"),
            format!("Some({pre}_shim_bench)"),
        )
    } else {
        (String::new(), "None".to_string())
    };
    format!(
        "extern \"C\" {{
    fn {pre}_shim_new(p: *const f64, k: *const f64, period: f64, ki: f64, status: *mut i32) -> *mut core::ffi::c_void;
    fn {pre}_shim_step(c: *mut core::ffi::c_void, x: *const f64, now: *const f64, second: *const f64, extra: *const f64, measured: *const f64, has_measured: *const u8, u: *mut f64) -> i32;
    fn {pre}_shim_reset(c: *mut core::ffi::c_void);
    fn {pre}_shim_applied(c: *mut core::ffi::c_void, applied: *const f64);
    fn {pre}_shim_free(c: *mut core::ffi::c_void);
    fn {pre}_shim_status_name(status: i32) -> *const core::ffi::c_char;
{bench_decl}{within_decl}{bounds_decl}}}
pub static {up}: crate::CFns = crate::CFns {{
    new: {pre}_shim_new,
    step: {pre}_shim_step,
    reset: {pre}_shim_reset,
    applied: {pre}_shim_applied,
    free: {pre}_shim_free,
    status_name: {pre}_shim_status_name,
    bench: {bench},
    within: {within},
    set_bounds: {bounds},
}};
",
        up = pre.to_ascii_uppercase()
    )
}

/// The C runtime in double behind exported wrappers (`rc_*`), for the check that each of its
/// functions computes what the Rust runtime's does (`tests/c_runtime.rs`).
pub fn runtime_check(dir: &Path) {
    let mut s = String::from(
        "/* The C runtime of `labc emit --lang c` behind exported wrappers (a test). */\n#include <math.h>\n#include <stdbool.h>\n#include <string.h>\n\ntypedef double labc_real;\ntypedef struct {\n    labc_real values[2];\n    unsigned char known;\n} labc_history;\n\n",
    );
    s.push_str(&labc_codegen::c::runtime_source(Float::F64));
    s.push_str(RUNTIME_WRAPPERS);
    let file = dir.join("runtime_check.c");
    std::fs::write(&file, s).unwrap();
    let mut b = cc::Build::new();
    b.warnings(false)
        .cargo_warnings(false)
        .opt_level(opt_level());
    for f in strict_flags(Float::F64) {
        b.flag(f);
    }
    b.file(file).compile("labc_c_runtime_check");
}

const RUNTIME_WRAPPERS: &str = r#"
static labc_history rc_history(int has, double prev) {
    labc_history h;
    h.values[0] = prev;
    h.values[1] = 0.0;
    h.known = has ? 1u : 0u;
    return h;
}

double rc_wrap_pi(double a);
double rc_wrap_pi(double a) { return labc_wrap_pi(a); }
double rc_unwrap_near(double a, double near);
double rc_unwrap_near(double a, double near) { return labc_unwrap_near(a, near); }
double rc_polar_angle(double p1, double p2, double m, int has, double prev);
double rc_polar_angle(double p1, double p2, double m, int has, double prev) {
    const labc_history h = rc_history(has, prev);
    return labc_polar_angle(p1, p2, m, &h);
}
double rc_rotation_offset(double p1, double p2, double w, double m, int has, double prev, double *mag);
double rc_rotation_offset(double p1, double p2, double w, double m, int has, double prev, double *mag) {
    const labc_history h = rc_history(has, prev);
    return labc_rotation_offset(p1, p2, w, m, &h, mag);
}
double rc_chord_angle(double p1, double p2, double m, int has, double prev);
double rc_chord_angle(double p1, double p2, double m, int has, double prev) {
    const labc_history h = rc_history(has, prev);
    return labc_chord_angle(p1, p2, m, &h);
}
int rc_chord_speed(double p1, double p2, double theta, double phi, double *out);
int rc_chord_speed(double p1, double p2, double theta, double phi, double *out) {
    return labc_chord_speed(p1, p2, theta, phi, out) ? 1 : 0;
}
int rc_invert(int h, int n, double y, int has, double m, double *out);
int rc_invert(int h, int n, double y, int has, double m, double *out) {
    return labc_invert((enum labc_inverse)h, n, y, has != 0, m, out) ? 1 : 0;
}
int rc_invert_saturating(int h, int n, double y, int has, double m, double *out, int *moved);
int rc_invert_saturating(int h, int n, double y, int has, double m, double *out, int *moved) {
    bool mv = false;
    const bool ok = labc_invert_saturating((enum labc_inverse)h, n, y, has != 0, m, out, &mv);
    *moved = mv ? 1 : 0;
    return ok ? 1 : 0;
}
double rc_extrapolate(int count, const double *pushed, double now, int order, int angle);
double rc_extrapolate(int count, const double *pushed, double now, int order, int angle) {
    labc_history h;
    int i;
    h.values[0] = 0.0;
    h.values[1] = 0.0;
    h.known = 0u;
    for (i = 0; i < count; i++) {
        labc_history_push(&h, pushed[i]);
    }
    return labc_history_extrapolate(&h, now, order, angle != 0);
}
double rc_backward_rate(double now, int has, double prev, double period, int angle);
double rc_backward_rate(double now, int has, double prev, double period, int angle) {
    const labc_history h = rc_history(has, prev);
    return labc_backward_rate(now, &h, period, angle != 0);
}
double rc_integrate_higher(double previous, double lower, double error, double period, double window, double limit);
double rc_integrate_higher(double previous, double lower, double error, double period, double window, double limit) {
    return labc_integrate_higher(previous, lower, error, period, window, limit);
}
double rc_back_calculate(double u, double c);
double rc_back_calculate(double u, double c) { return labc_back_calculate(u, c); }
int rc_schur_stable(const double *c, int len);
int rc_schur_stable(const double *c, int len) { return labc_schur_stable(c, len) ? 1 : 0; }
int rc_least_squares(int rows, int cols, const double *a, const double *b, double *z);
int rc_least_squares(int rows, int cols, const double *a, const double *b, double *z) {
    double w[LABC_MAX_BLOCK * LABC_MAX_BLOCK], v[LABC_MAX_BLOCK * LABC_MAX_BLOCK], s2[LABC_MAX_BLOCK];
    memcpy(w, a, sizeof(double) * (size_t)(rows * cols));
    return labc_least_squares(rows, cols, w, b, v, s2, z) ? 1 : 0;
}
void rc_bounded_block(int rows, int cols, const double *a, const double *b, const double *z,
    const double *lower, const double *upper, double *out);
void rc_bounded_block(int rows, int cols, const double *a, const double *b, const double *z,
    const double *lower, const double *upper, double *out) {
    labc_bounded_block(rows, cols, a, b, z, lower, upper, out);
}

/* The test problems of Levenberg-Marquardt: r_i(z) and J (see tests/c_runtime.rs). */
static void rc_problem_kink(const double *p, const double *z, double *r, double *j) {
    r[0] = z[0] + p[0] * sin(z[0]) - p[1];
    j[0] = 1.0 + p[0] * cos(z[0]);
}
static void rc_problem_pair(const double *p, const double *z, double *r, double *j) {
    r[0] = z[0] + p[0] * sin(z[1]) - p[1];
    r[1] = z[1] * z[1] * z[1] + z[0] - p[2];
    j[0] = 1.0;
    j[1] = p[0] * cos(z[1]);
    j[2] = 1.0;
    j[3] = 3.0 * (z[1] * z[1]);
}
static void rc_problem_none(const double *p, const double *z, double *r, double *j) {
    r[0] = z[0] * z[0] + p[0];
    r[1] = z[1] * z[1] + z[0] * z[2] + p[1];
    r[2] = z[2] - p[2] * z[1];
    j[0] = 2.0 * z[0];
    j[1] = 0.0;
    j[2] = 0.0;
    j[3] = z[2];
    j[4] = 2.0 * z[1];
    j[5] = z[0];
    j[6] = 0.0;
    j[7] = -p[2];
    j[8] = 1.0;
}
int rc_levenberg_marquardt(int problem, const double *p, double *z, int *converged);
int rc_levenberg_marquardt(int problem, const double *p, double *z, int *converged) {
    bool c = false;
    bool ok;
    if (problem == 0) {
        ok = labc_levenberg_marquardt(1, rc_problem_kink, p, z, &c);
    } else if (problem == 1) {
        ok = labc_levenberg_marquardt(2, rc_problem_pair, p, z, &c);
    } else {
        ok = labc_levenberg_marquardt(3, rc_problem_none, p, z, &c);
    }
    *converged = c ? 1 : 0;
    return ok ? 1 : 0;
}
"#;

//! Plants that derive and then could not command at their first sample.
//!
//! - Closed forms whose exact solution can leave their domain take their least-squares best: a
//!   trailer whose level 2 inverts with `asin` commands from 0.5 m off (where the yaw rate it
//!   needs is beyond what its articulation can give, `|h| > 1`) instead of stopping, flags those
//!   steps, and converges on its own Euler model; the first command is the hand-written one with
//!   the `asin` at its edge; the interpreter computes the same commands and flags to the bit.
//! - A design whose pivot vanishes at rest is reported before any run; its step there takes the
//!   row's least-squares best, flagged, instead of stopping.
//! - Inputs that reach the tracked rows only in combination (wheel speeds, scaled copies, three
//!   inputs of rank 2) are derived in combined input coordinates, the sacrificed heading supplying
//!   the missing rank; each tracks a line and a circle on its Euler model to 1e-6 from rest and
//!   from 0.5 m off, the interpreter to the bit. Without a sacrificed state to supply it, a block
//!   matched row for row whose Jacobian is singular at every generic point is refused at
//!   derivation, with the rank.

use labc::codegen::interpret::Interpreter;
use labc::codegen::{derive, find_models};
use labc::Extrapolation;

/// This file: its one top-level `labc_model!`, the trailer below, read by the interpreter.
const SOURCE: &str = include_str!("first_sample.rs");

labc::labc_model! {
    /// A trailer of drawbar length `d`, pulled at speed `v` by a tractor turning at `w`; the
    /// trailer's axle (px, py) is tracked, its heading `tt` and the articulation angle `ph`
    /// (the tractor's heading minus the trailer's) are sacrificed.
    pub struct Trailer;
    params { d }
    states { px, py, tt, ph }
    inputs { v, w }
    dynamics {
        der(px) = v * cos(tt);
        der(py) = v * sin(tt);
        der(tt) = v / d * sin(ph);
        der(ph) = w - v / d * sin(ph);
    }
    tracked { px, py }
    sacrificed { tt, ph }
    discretization = euler;
}

const T: f64 = 0.1;
const D: f64 = 1.0;

/// The trailer's Euler map (its own design model).
fn euler(x: [f64; 4], u: [f64; 2]) -> [f64; 4] {
    let [px, py, tt, ph] = x;
    let [v, w] = u;
    [
        px + T * v * tt.cos(),
        py + T * v * tt.sin(),
        tt + T * v / D * ph.sin(),
        ph + T * (w - v / D * ph.sin()),
    ]
}

fn controller() -> TrailerController {
    TrailerController::new(
        Trailer { d: D },
        TrailerGains::uniform(0.9),
        T,
        Extrapolation::First,
    )
    .unwrap()
}

/// A reference: its position at time `t`.
type Path = fn(f64) -> [f64; 2];

/// Runs the controller in closed loop on its Euler model from `x0` for `seconds`, the
/// interpreter stepped beside it on the same states; returns the largest position error after
/// 30 s and the number of clamped steps. Every command and flag of the two must be the same.
fn closed_loop(x0: [f64; 4], path: Path, seconds: f64) -> (f64, usize) {
    let d = find_models(SOURCE)
        .unwrap()
        .into_iter()
        .map(|b| derive(b).unwrap())
        .next()
        .unwrap();
    let program = &d.controller.as_ref().unwrap().program;
    assert!(program.saturates());
    let mut interp = Interpreter::new(
        &d.model,
        program,
        &[D],
        &[0.9; 4],
        T,
        Some(Extrapolation::First),
    )
    .unwrap();
    let mut c = controller();
    let mut x = x0;
    let (mut worst, mut clamped) = (0.0f64, 0);
    let steps = (seconds / T).round() as usize;
    for n in 0..steps {
        let t = n as f64 * T;
        let (now, next) = (path(t), path(t + T));
        let u = c
            .step(&x, &now, &next)
            .unwrap_or_else(|e| panic!("t = {t}: {e}"));
        let mut v = [0.0; 2];
        interp
            .step_into(&x, &now, &next, &[], &[None, None], &mut v)
            .unwrap();
        assert_eq!(u.map(f64::to_bits), v.map(f64::to_bits), "t = {t}");
        assert_eq!(c.clamped(), interp.clamped(), "t = {t}");
        assert!(u.iter().all(|u| u.is_finite()));
        clamped += usize::from(c.clamped());
        x = euler(x, u);
        if t >= 30.0 {
            let z = path(t + T);
            worst = worst.max((z[0] - x[0]).hypot(z[1] - x[1]));
        }
    }
    (worst, clamped)
}

fn line(t: f64) -> [f64; 2] {
    [0.5 * t, 0.0]
}

fn circle(t: f64) -> [f64; 2] {
    let w = 0.5 / 3.0;
    [3.0 * (w * t).sin(), 3.0 - 3.0 * (w * t).cos()]
}

#[test]
fn the_first_step_from_half_a_metre_off_takes_the_asin_at_its_edge() {
    let mut c = controller();
    let x = [0.0, -0.5, 0.0, 0.0];
    let u = c.step(&x, &line(0.0), &line(T)).unwrap();
    // Level 1 (polar pair): b = ((0.05 − 0 − 0)/T, (0 − 0.9 (0 + 0.5) + 0.5)/T) = (0.5, 0.5),
    // so tt_ez = π/4 and v = |b| = √2/2.
    let v = 0.5f64.hypot(0.5);
    // Level 2: b_tt = (π/4 − 0.9 π/4)/T = π/4 and h = b_tt d / v = 1.11 > 1: no articulation
    // turns the trailer that fast; its least-squares best is ph_ez = asin(1) = π/2.
    let h = std::f64::consts::FRAC_PI_4 * D / v;
    assert!(h > 1.0);
    let ph_ez = std::f64::consts::FRAC_PI_2;
    // Level 3: w = (ph_ez − 0.9 (ph_ez − 0))/T + v/d sin(0).
    let w = (ph_ez - 0.9 * ph_ez) / T;
    assert!((u[0] - v).abs() < 1e-12, "{u:?}");
    assert!((u[1] - w).abs() < 1e-12, "{u:?}");
    assert!(c.clamped());
    // On the line, at rest relative to it, nothing is clamped.
    let mut c = controller();
    c.step(&[0.0, 0.0, 0.0, 0.0], &line(0.0), &line(T)).unwrap();
    assert!(!c.clamped());
}

#[test]
fn the_trailer_converges_from_half_a_metre_off_and_from_on_the_path() {
    for (x0, what) in [
        ([0.0, -0.5, 0.0, 0.0], "0.5 m off a line"),
        ([0.0, 0.0, 0.0, 0.0], "on the line"),
    ] {
        let (worst, clamped) = closed_loop(x0, line, 60.0);
        assert!(worst < 1e-6, "{what}: {worst}");
        if x0[1] != 0.0 {
            assert!(clamped > 0, "{what}: nothing clamped");
        }
    }
    for (x0, what) in [
        ([0.0, -0.5, 0.0, 0.0], "0.5 m off a circle"),
        ([0.0, 0.0, 0.0, 0.0], "on the circle"),
    ] {
        let (worst, _) = closed_loop(x0, circle, 60.0);
        assert!(worst < 1e-6, "{what}: {worst}");
    }
}

/// A ship whose sway is declared `decided` decides it through the yaw rate with the pivot
/// `−m11 u / m22`, which vanishes at rest: `labc derive`'s text and the rest check say so before
/// any run. The step from rest takes that row's least-squares best (the sway reference held
/// where the sway is), flagged; declared `no_solution = error`, it fails on exactly that row. Declared `internal`, the same ship
/// and the trailer above have no such warning.
#[test]
fn a_pivot_that_vanishes_at_rest_is_reported_before_a_run() {
    let ship = |sway: &str| {
        format!(
            r#"
labc::labc_model! {{
    pub struct Ship;
    params {{ m11, m22, m33, d11, d22, d33 }}
    states {{ x, y, psi, u, v, r }}
    inputs {{ tau_u, tau_r }}
    dynamics {{
        der(x) = u * cos(psi) - v * sin(psi);
        der(y) = u * sin(psi) + v * cos(psi);
        der(psi) = r;
        der(u) = (m22 * v * r - d11 * u + tau_u) / m11;
        der(v) = (-m11 * u * r - d22 * v) / m22;
        der(r) = ((m11 - m22) * u * v - d33 * r + tau_r) / m33;
    }}
    tracked {{ x, y }}
    {sway}
    discretization = euler;
}}
"#
        )
    };
    let derived = |src: &str| {
        let body = find_models(src).unwrap().remove(0);
        derive(body).unwrap()
    };
    let params = [200.0, 250.0, 80.0, 70.0, 100.0, 50.0];
    // Kept decided (`decided { v }`: the structure choice would make it internal, see below).
    let sacrificed = ship("sacrificed { psi, u, r }\n    decided { v }");
    let d = derived(&sacrificed);
    let w = labc::codegen::rest::rest_warnings(&d, Some(&params));
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].contains("row `der(v)` vanishes from rest"), "{}", w[0]);
    let text = &labc::codegen::explain_source(&sacrificed).unwrap()[0].text;
    assert!(
        text.contains("warning: the pivot of row `der(v)` vanishes"),
        "{text}"
    );
    assert!(
        w[0].contains("there the row's unknown takes its least-squares best"),
        "{}",
        w[0]
    );
    // The step it warns of: from rest, that row's pivot is zero. Every sway reference is then a
    // least-squares best of the row: it is held where the sway is measured, the step flagged.
    let c = d.controller.as_ref().unwrap();
    let mut interp = Interpreter::new(&d.model, &c.program, &params, &[0.5; 5], T, None).unwrap();
    let mut u = [0.0; 2];
    interp
        .step_into(
            &[0.0; 6],
            &[0.0, 0.0],
            &[0.1, 0.05],
            &[],
            &[None, None],
            &mut u,
        )
        .unwrap();
    assert!(u.iter().all(|v| v.is_finite()), "{u:?}");
    assert!(interp.clamped());
    let s = SwayShip {
        m11: params[0],
        m22: params[1],
        m33: params[2],
        d11: params[3],
        d22: params[4],
        d33: params[5],
    };
    // From rest onto a line at 0.3 m/s along x: only that first step is flagged; then the surge
    // is no longer zero, the pivot is usable and the line is tracked exactly.
    let mut interp = Interpreter::new(&d.model, &c.program, &params, &[0.5; 5], T, None).unwrap();
    let mut x = [0.0; 6];
    let (mut flagged, mut last_flagged) = (0, 0);
    let mut worst = 0.0f64;
    for n in 0..3000 {
        let t = n as f64 * T;
        let (z, zn) = ([0.3 * t, 0.0], [0.3 * (t + T), 0.0]);
        interp
            .step_into(&x, &z, &zn, &[], &[None, None], &mut u)
            .unwrap_or_else(|e| panic!("t = {t}: {e}"));
        if interp.clamped() {
            flagged += 1;
            last_flagged = n;
        }
        x = ship_euler(&s, x, u);
        if t >= 200.0 {
            worst = worst.max((zn[0] - x[0]).hypot(zn[1] - x[1]));
        }
    }
    assert_eq!((flagged, last_flagged), (1, 0));
    assert!(worst < 1e-9, "{worst}");
    // Declared `no_solution = error`, the same step fails on that row instead.
    let strict = derived(&ship(
        "sacrificed { psi, u, r }\n    decided { v }\n    no_solution = error;",
    ));
    let c = strict.controller.as_ref().unwrap();
    let mut interp =
        Interpreter::new(&strict.model, &c.program, &params, &[0.5; 5], T, None).unwrap();
    let e = interp
        .step_into(
            &[0.0; 6],
            &[0.0, 0.0],
            &[0.1, 0.05],
            &[],
            &[None, None],
            &mut u,
        )
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "row `der(v)` is singular at this state (its pivot is zero)"
    );
    // Declared internal, no warning; nor for the trailer.
    let internal = derived(&ship("sacrificed { psi, u, r }\n    internal { v }"));
    assert!(labc::codegen::rest::rest_warnings(&internal, Some(&params)).is_empty());
    let trailer = find_models(SOURCE).unwrap().remove(0);
    assert!(labc::codegen::rest::rest_warnings(&derive(trailer).unwrap(), Some(&[D])).is_empty());
}

/// The error of deriving `src`'s first model.
fn derive_error(src: &str) -> String {
    let body = find_models(src).unwrap().remove(0);
    match derive(body) {
        Ok(_) => panic!("derived:\n{src}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn inputs_that_reach_tracked_rows_only_in_combination_without_a_sacrificed_state_are_refused() {
    // With no sacrificed state to supply the missing rank, no change of input coordinates helps:
    // the derivation is refused with the rank.
    // Scaled copies: the second input's column is k times the first's.
    let scaled = r#"
labc::labc_model! {
    pub struct Scaled;
    params { k }
    states { x, y }
    inputs { u1, u2 }
    dynamics {
        der(x) = x * y + u1 + k * u2;
        der(y) = sin(x) * (u1 + k * u2);
    }
    tracked { x, y }
    discretization = euler;
}
"#;
    let e = derive_error(scaled);
    assert!(e.contains("rank 1 of 2"), "{e}");
    // Three inputs whose input matrix has rank 2.
    let three = r#"
labc::labc_model! {
    pub struct ThreeInputs;
    params { a }
    states { x, y, z }
    inputs { u1, u2, u3 }
    dynamics {
        der(x) = cos(z) * (u1 + u2) + a * u3;
        der(y) = sin(z) * (u1 + u2) + u3;
        der(z) = (u1 + u2) * x + (a + y) * u3;
    }
    tracked { x, y, z }
    discretization = euler;
}
"#;
    let e = derive_error(three);
    assert!(e.contains("rank 2 of 3"), "{e}");
    // With the combinations declared as inputs, the wheel drive below derives (a polar pair,
    // then the heading) and has no warning from rest.
    let start = SOURCE
        .find("labc::labc_model! {\n    /// A drive commanded by its wheel speeds")
        .unwrap();
    let drive = &SOURCE[start..start + SOURCE[start..].find("\n}\n").unwrap() + 3];
    let combined = drive
        .replace("inputs { wl, wr }", "inputs { s, d }")
        .replace("r * (wl + wr) / 2", "s")
        .replace("r * (wr - wl) / b", "d");
    let body = find_models(&combined).unwrap().remove(0);
    let d = derive(body).unwrap();
    assert!(labc::codegen::rest::rest_warnings(&d, None).is_empty());
}

labc::labc_model! {
    /// A model ship with its sway declared sacrificed: deciding the sway needs the pivot
    /// `−m11 u / m22` of row `der(v)`, zero at rest, so the structure choice makes it internal.
    pub struct SwayShip;
    params { m11, m22, m33, d11, d22, d33 }
    states { x, y, psi, u, v, r }
    inputs { tau_u, tau_r }
    dynamics {
        der(x) = u * cos(psi) - v * sin(psi);
        der(y) = u * sin(psi) + v * cos(psi);
        der(psi) = r;
        der(u) = (m22 * v * r - d11 * u + tau_u) / m11;
        der(v) = (-m11 * u * r - d22 * v) / m22;
        der(r) = ((m11 - m22) * u * v - d33 * r + tau_r) / m33;
    }
    tracked { x, y }
    sacrificed { psi, u, v, r }
    discretization = euler;
    extrapolation = zero;
}

/// The ship's Euler map.
fn ship_euler(s: &SwayShip, x: [f64; 6], tau: [f64; 2]) -> [f64; 6] {
    let [px, py, psi, u, v, r] = x;
    [
        px + T * (u * psi.cos() - v * psi.sin()),
        py + T * (u * psi.sin() + v * psi.cos()),
        psi + T * r,
        u + T * (s.m22 * v * r - s.d11 * u + tau[0]) / s.m11,
        v + T * (-s.m11 * u * r - s.d22 * v) / s.m22,
        r + T * ((s.m11 - s.m22) * u * v - s.d33 * r + tau[1]) / s.m33,
    ]
}

#[test]
fn a_sacrificed_sway_decided_through_a_pivot_zero_at_rest_becomes_internal() {
    // The compiled design is the structure chosen: the sway is measured, not decided.
    assert_eq!(SwayShipController::SACRIFICED_NAMES, ["psi", "u", "r"]);
    let d = derive(find_models(SOURCE).unwrap().remove(1)).unwrap();
    let text = labc::codegen::explain::explain(
        &d.model,
        &d.controller.as_ref().unwrap().plan,
        &d.controller.as_ref().unwrap().program,
    );
    assert!(text.contains("internal dynamics (measured): v"), "{text}");
    assert!(
        text.contains("structure: v: internal (deciding it needs the pivot of row der(v), which vanishes at rest"),
        "{text}"
    );
    // Both structures considered, each screened, the chosen one marked.
    for line in [
        "structure: considered the declared structure: from the zero state it stops: the pivot of row der(v) vanishes; from rest away from the origin it stops: the pivot of row der(v) vanishes; it commands at 20 of 20 random states\n",
        "structure: considered with v internal: from the zero state it commands; from rest away from the origin it commands; it commands at 20 of 20 random states (chosen)\n",
    ] {
        assert!(text.contains(line), "missing {line:?} in\n{text}");
    }
    assert!(labc::codegen::rest::rest_warnings(&d, None).is_empty());
    // From rest, on a line at 1 m/s and on a circle of 30 m at 1 m/s, started on them and 0.5 m
    // off: the ship commands from its first sample and converges on its Euler model (the gains
    // the vessel scenario's per-step design has, ρ ≈ 0.97 on its own model).
    let ship = SwayShip {
        m11: 200.0,
        m22: 250.0,
        m33: 80.0,
        d11: 70.0,
        d22: 100.0,
        d33: 50.0,
    };
    let gains = SwayShipGains {
        x: 0.938,
        y: 0.938,
        psi: 0.3455,
        u: 0.6362,
        r: 0.04946,
    };
    let paths: [(&str, Path); 2] = [
        ("line", |t| [t, 0.0]),
        ("circle", |t| {
            let w = 1.0 / 30.0;
            [30.0 * (w * t).sin(), 30.0 - 30.0 * (w * t).cos()]
        }),
    ];
    for (what, path) in paths {
        for y0 in [0.0, -0.5] {
            let mut c = SwayShipController::new(ship, gains, T, Extrapolation::Zero).unwrap();
            let mut x = [0.0, y0, 0.0, 0.0, 0.0, 0.0];
            let mut worst = 0.0f64;
            for n in 0..3000 {
                let t = n as f64 * T;
                let tau = c
                    .step(&x, &path(t), &path(t + T))
                    .unwrap_or_else(|e| panic!("{what} from y {y0}, t = {t}: {e}"));
                x = ship_euler(&ship, x, tau);
                if t >= 200.0 {
                    let z = path(t + T);
                    worst = worst.max((z[0] - x[0]).hypot(z[1] - x[1]));
                }
            }
            // Zero-order extrapolation holds each decided reference for a sample: exact on the
            // line, a steady lag of millimetres on the circle, whose references keep turning.
            let bound = if what == "line" { 1e-6 } else { 1e-2 };
            assert!(worst < bound, "{what} from y {y0}: {worst}");
        }
    }
}

/// `labc run`'s warnings name a scenario's LABC controller whose pivot vanishes at rest, before
/// the run stops at its first sample.
#[test]
fn a_scenario_warns_of_a_controller_whose_pivot_vanishes_at_rest() {
    let dir = std::env::temp_dir().join(format!("labc-first-sample-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ship = SOURCE[SOURCE
        .rfind("labc::labc_model! {\n    /// A model ship")
        .unwrap()..]
        .split("\n}\n")
        .next()
        .unwrap()
        .to_string()
        + "\n}\n";
    let ship = ship.replace(
        "sacrificed { psi, u, v, r }",
        "sacrificed { psi, u, r }\n    decided { v }",
    );
    std::fs::write(dir.join("ship.rs"), ship).unwrap();
    let params = "{ m11 = 200.0, m22 = 250.0, m33 = 80.0, d11 = 70.0, d22 = 100.0, d33 = 50.0 }";
    let scenario = format!(
        r#"name = "ship"
period = 0.1
duration = 5.0

[plant]
model = {{ file = "ship.rs", name = "SwayShip", params = {params} }}

[reference]
kind = "line"
start = [0.0, 0.0]
velocity = [1.0, 0.0]

[[controller]]
name = "LABC-ship"
kind = "labc"
model = {{ file = "ship.rs", name = "SwayShip", params = {params} }}
gain = 0.9
"#
    );
    let path = dir.join("ship.toml");
    std::fs::write(&path, &scenario).unwrap();
    let s = labc::scenario::Scenario::load(&path).unwrap();
    let w = s.rest_warnings();
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].starts_with("controller `LABC-ship`: the pivot of row `der(v)` vanishes from rest"),
        "{}",
        w[0]
    );
    assert!(s.stability_warnings().contains(&w[0]));
    // Started 0.5 m off (not at rest), the run's own start is checked too: the surge is still
    // zero there, so the same pivot vanishes.
    let off = scenario.replacen(
        "\n\n[reference]",
        "\ninitial = { y = -0.5 }\n\n[reference]",
        1,
    );
    std::fs::write(&path, &off).unwrap();
    let s = labc::scenario::Scenario::load(&path).unwrap();
    let w = s.rest_warnings();
    assert_eq!(w.len(), 2, "{w:?}\n{off}");
    assert!(
        w[1].starts_with(
            "controller `LABC-ship`: the pivot of row `der(v)` vanishes at the initial state"
        ),
        "{}",
        w[1]
    );
    // The structure the choice makes (sway internal) has no such pivot, at rest or there.
    let internal = SOURCE[SOURCE
        .rfind("labc::labc_model! {\n    /// A model ship")
        .unwrap()..]
        .split("\n}\n")
        .next()
        .unwrap()
        .to_string()
        + "\n}\n";
    std::fs::write(dir.join("ship.rs"), internal).unwrap();
    let s = labc::scenario::Scenario::load(&path).unwrap();
    assert!(s.rest_warnings().is_empty(), "{:?}", s.rest_warnings());
    std::fs::remove_dir_all(&dir).unwrap();
}

labc::labc_model! {
    /// A drive commanded by its wheel speeds: both columns of the tracked rows are
    /// `r/2 (cos yaw, sin yaw)`, so the design is derived in their sum and difference.
    pub struct WheelDrive;
    params { r, b }
    states { px, py, yaw }
    inputs { wl, wr }
    dynamics {
        der(px) = r * (wl + wr) / 2 * cos(yaw);
        der(py) = r * (wl + wr) / 2 * sin(yaw);
        der(yaw) = r * (wr - wl) / b;
    }
    tracked { px, py }
    sacrificed { yaw }
    discretization = euler;
}

labc::labc_model! {
    /// A unicycle whose inputs enter its speed as scaled copies, `u1 + k u2`: the multiple is a
    /// parameter.
    pub struct ScaledCopies;
    params { k }
    states { px, py, th }
    inputs { u1, u2 }
    dynamics {
        der(px) = (u1 + k * u2) * cos(th);
        der(py) = (u1 + k * u2) * sin(th);
        der(th) = u1 - u2;
    }
    tracked { px, py }
    sacrificed { th }
    discretization = euler;
}

labc::labc_model! {
    /// Three inputs whose input matrix has rank 2: `u1` and `u2` act only through their sum.
    pub struct ThreeInputs;
    params { a }
    states { px, py, th }
    inputs { u1, u2, u3 }
    dynamics {
        der(px) = (u1 + u2) * cos(th);
        der(py) = (u1 + u2) * sin(th);
        der(th) = u3 + a * (u1 + u2);
    }
    tracked { px, py }
    sacrificed { th }
    discretization = euler;
}

/// The explanation of the model of this file named `name`.
fn explanation(name: &str) -> String {
    labc::codegen::explain_source(SOURCE)
        .unwrap()
        .into_iter()
        .find(|e| e.name == name)
        .unwrap()
        .text
}

/// Runs a three-state design with its heading `x[2]` sacrificed on its own Euler map
/// `x + T f(x, u)` from `x0` for 60 s, the interpreter of the model named `name` (with `params`)
/// stepped beside the compiled `step` to the bit; returns the largest position error after 30 s.
fn combined_loop(
    name: &str,
    params: &[f64],
    mut step: impl FnMut(&[f64; 3], &[f64; 2], &[f64; 2]) -> Vec<f64>,
    rate: impl Fn(&[f64; 3], &[f64]) -> [f64; 3],
    x0: [f64; 3],
    path: Path,
) -> f64 {
    let d = find_models(SOURCE)
        .unwrap()
        .into_iter()
        .map(|b| derive(b).unwrap())
        .find(|d| d.model.name == name)
        .unwrap();
    let program = &d.controller.as_ref().unwrap().program;
    let mut interp = Interpreter::new(
        &d.model,
        program,
        params,
        &[0.9; 3],
        T,
        Some(Extrapolation::First),
    )
    .unwrap();
    let mut x = x0;
    let mut worst = 0.0f64;
    for n in 0..600 {
        let t = n as f64 * T;
        let (now, next) = (path(t), path(t + T));
        let u = step(&x, &now, &next);
        let mut v = vec![0.0; u.len()];
        let none = vec![None; u.len()];
        interp
            .step_into(&x, &now, &next, &[], &none, &mut v)
            .unwrap_or_else(|e| panic!("{name}, t = {t}: {e}"));
        assert_eq!(
            u.iter().map(|u| u.to_bits()).collect::<Vec<_>>(),
            v.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            "{name}, t = {t}"
        );
        assert!(u.iter().all(|u| u.is_finite()));
        let f = rate(&x, &u);
        x = [x[0] + T * f[0], x[1] + T * f[1], x[2] + T * f[2]];
        if t >= 30.0 {
            let z = path(t + T);
            worst = worst.max((z[0] - x[0]).hypot(z[1] - x[1]));
        }
    }
    worst
}

/// From rest on the path and 0.5 m off it, on the line and on the circle.
const STARTS: [[f64; 3]; 2] = [[0.0, 0.0, 0.0], [0.0, -0.5, 0.0]];

#[test]
fn a_wheel_speed_drive_derives_in_the_sum_and_difference_of_its_wheels() {
    let text = explanation("WheelDrive");
    for line in [
        "structure: the declared structure: from the zero state it commands; from rest away from the origin it commands; it commands at 20 of 20 random states; no other was considered",
        "change of input coordinates: the tracked rows `der(px)`, `der(py)` have rank 1 in the inputs `wl`, `wr`: the column of `wr` equals that of `wl`",
        "  sum_wl_wr = wl + wr (reaches the tracked rows)",
        "  diff_wr_wl = wr - wl (does not reach them)",
        "  wl = 0.5 * sum_wl_wr - 0.5 * diff_wr_wl (the command)",
        "  wr = 0.5 * sum_wl_wr + 0.5 * diff_wr_wl (the command)",
        "    der(px) = r / 2 * cos(yaw) * sum_wl_wr",
        "    der(yaw) = r / b * diff_wr_wl",
        "  block 1: rows [der(px), der(py)], unknowns [sum_wl_wr, yaw_ez]: polar pair",
        "  block 1: rows [der(yaw)], unknowns [diff_wr_wl]: linear in one unknown",
    ] {
        assert!(text.contains(line), "missing {line:?} in\n{text}");
    }
    let (r, b) = (0.1, 0.5);
    let rate = |x: &[f64; 3], u: &[f64]| {
        let s = r * (u[0] + u[1]) / 2.0;
        [s * x[2].cos(), s * x[2].sin(), r * (u[1] - u[0]) / b]
    };
    for (what, path, bound) in [("line", line as Path, 1e-6), ("circle", circle, 1e-6)] {
        for x0 in STARTS {
            let mut c = WheelDriveController::new(
                WheelDrive { r, b },
                WheelDriveGains::uniform(0.9),
                T,
                Extrapolation::First,
            )
            .unwrap();
            let step = |x: &[f64; 3], now: &[f64; 2], next: &[f64; 2]| {
                c.step(x, now, next).unwrap().to_vec()
            };
            let worst = combined_loop("WheelDrive", &[r, b], step, rate, x0, path);
            assert!(worst < bound, "{what} from {x0:?}: {worst}");
        }
    }
}

#[test]
fn inputs_entering_as_scaled_copies_derive_in_their_combination() {
    let text = explanation("ScaledCopies");
    for line in [
        "the column of `u2` is k times that of `u1`",
        "  comb_u1_u2 = u1 + k * u2 (reaches the tracked rows)",
        "  diff_u2_u1 = u2 - k * u1 (does not reach them)",
        "unknowns [comb_u1_u2, th_ez]: polar pair",
        "unknowns [diff_u2_u1]: linear in one unknown",
    ] {
        assert!(text.contains(line), "missing {line:?} in\n{text}");
    }
    let k = 2.0;
    let rate = |x: &[f64; 3], u: &[f64]| {
        let s = u[0] + k * u[1];
        [s * x[2].cos(), s * x[2].sin(), u[0] - u[1]]
    };
    for (what, path) in [("line", line as Path), ("circle", circle)] {
        for x0 in STARTS {
            let mut c = ScaledCopiesController::new(
                ScaledCopies { k },
                ScaledCopiesGains::uniform(0.9),
                T,
                Extrapolation::First,
            )
            .unwrap();
            let step = |x: &[f64; 3], now: &[f64; 2], next: &[f64; 2]| {
                c.step(x, now, next).unwrap().to_vec()
            };
            let worst = combined_loop("ScaledCopies", &[k], step, rate, x0, path);
            assert!(worst < 1e-6, "{what} from {x0:?}: {worst}");
        }
    }
}

#[test]
fn three_inputs_of_rank_two_set_the_combination_that_reaches_no_row_to_zero() {
    let text = explanation("ThreeInputs");
    for line in [
        "  sum_u1_u2 = u1 + u2 (reaches the tracked rows)",
        "  diff_u2_u1 = 0 (reaches no row: the minimum-norm choice)",
        "  u1 = 0.5 * sum_u1_u2 (the command)",
        "  u2 = 0.5 * sum_u1_u2 (the command)",
        "unknowns [sum_u1_u2, th_ez]: polar pair",
        "unknowns [u3]: linear in one unknown",
    ] {
        assert!(text.contains(line), "missing {line:?} in\n{text}");
    }
    let a = 0.3;
    let rate = |x: &[f64; 3], u: &[f64]| {
        let s = u[0] + u[1];
        [s * x[2].cos(), s * x[2].sin(), u[2] + a * s]
    };
    for (what, path) in [("line", line as Path), ("circle", circle)] {
        for x0 in STARTS {
            let mut c = ThreeInputsController::new(
                ThreeInputs { a },
                ThreeInputsGains::uniform(0.9),
                T,
                Extrapolation::First,
            )
            .unwrap();
            let step = |x: &[f64; 3], now: &[f64; 2], next: &[f64; 2]| {
                let u = c.step(x, now, next).unwrap();
                // The minimum-norm command: the two inputs that act through their sum share it.
                assert_eq!(u[0], u[1]);
                u.to_vec()
            };
            let worst = combined_loop("ThreeInputs", &[a], step, rate, x0, path);
            assert!(worst < 1e-6, "{what} from {x0:?}: {worst}");
        }
    }
}

/// A double integrator and a triple integrator whose inputs enter through a constant rotation:
/// the declared structure is singular (level 2 has both inputs in one row and none in the
/// other), and the design derives in the rotation's directions.
const ROTATED: &str = r#"
labc::labc_model! {
    pub struct Rotated;
    params { }
    states { x, vx, y, vy, wy }
    inputs { a, b }
    dynamics {
        der(x) = vx;
        der(vx) = 0.8 * a - 0.6 * b;
        der(y) = vy;
        der(vy) = wy;
        der(wy) = 0.6 * a + 0.8 * b;
    }
    tracked { x, y }
    sacrificed { vx, vy, wy }
    discretization = euler;
}
"#;

#[test]
fn inputs_entering_through_a_constant_rotation_derive_in_its_directions() {
    let rotated = derive(find_models(ROTATED).unwrap().remove(0)).unwrap();
    let text = labc::codegen::explain::explain(
        &rotated.model,
        &rotated.controller.as_ref().unwrap().plan,
        &rotated.controller.as_ref().unwrap().program,
    );
    for line in [
        "every row reaches the inputs through one fixed combination (`der(vx)` through 0.8 * a - 0.6 * b; `der(wy)` through 0.6 * a + 0.8 * b), and the declared inputs mix them",
        "  w_vx = 0.8 * a - 0.6 * b (reaches `der(vx)`)",
        "  w_wy = 0.6 * a + 0.8 * b (reaches `der(wy)`)",
        "  a = 0.8 * w_vx + 0.6 * w_wy (the command)",
        "  b = -0.6 * w_vx + 0.8 * w_wy (the command)",
    ] {
        assert!(text.contains(line), "missing {line:?} in\n{text}");
    }
    // The same plant declared in the rotated inputs p = 0.8 a − 0.6 b, q = 0.6 a + 0.8 b.
    let plain_src = ROTATED
        .replace("inputs { a, b }", "inputs { p, q }")
        .replace("0.8 * a - 0.6 * b", "p")
        .replace("0.6 * a + 0.8 * b", "q");
    let plain = derive(find_models(&plain_src).unwrap().remove(0)).unwrap();
    let gains = [0.9, 0.9, 0.6, 0.7, 0.5];
    let interp = |d: &labc::codegen::Derived| {
        let p = &d.controller.as_ref().unwrap().program;
        Interpreter::new(&d.model, p, &[], &gains, T, Some(Extrapolation::First)).unwrap()
    };
    let (mut ir, mut ip) = (interp(&rotated), interp(&plain));
    let mut rng = labc_rng(7);
    for n in 0..200 {
        let x: Vec<f64> = (0..5).map(|_| rng() * 2.0).collect();
        let (now, next) = ([rng(), rng()], [rng(), rng()]);
        let (mut ab, mut pq) = ([0.0; 2], [0.0; 2]);
        ir.step_into(&x, &now, &next, &[], &[None, None], &mut ab)
            .unwrap();
        ip.step_into(&x, &now, &next, &[], &[None, None], &mut pq)
            .unwrap();
        let p = 0.8 * ab[0] - 0.6 * ab[1];
        let q = 0.6 * ab[0] + 0.8 * ab[1];
        assert!(
            (p - pq[0]).abs() <= 1e-12 * (1.0 + pq[0].abs())
                && (q - pq[1]).abs() <= 1e-12 * (1.0 + pq[1].abs()),
            "step {n}: ({p}, {q}) vs {pq:?}"
        );
    }
}

/// A uniform draw in [−1, 1) (a 64-bit LCG).
fn labc_rng(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        2.0 * ((s >> 11) as f64 / (1u64 << 53) as f64) - 1.0
    }
}

//! The C runtime that `labc emit --lang c` puts in every source file computes what the Rust
//! runtime (`labc::core::portable`) computes, function by function, to the bit, on random and
//! special arguments: the angle helpers, the inverses (saturating or not), the extrapolation
//! and the rates, the integrators' helpers, the Schur test, the least-squares and bounded
//! solves and Levenberg–Marquardt on three problems (a root, a coupled root, none). The C
//! runtime is hand-written beside the Rust one (its thresholds come from the Rust constants);
//! this check is what keeps the two from drifting apart.

use labc::core::portable::{self as rt, Extrapolation, History, Inverse, SolveOptions};

use labc_emitted_check::runtime_c::*;
use labc_emitted_check::Lcg;

/// Mostly in [-s, s]; now and then a special value (0, ±1e-300, ±1e300, ±∞, NaN).
fn value(r: &mut Lcg, s: f64) -> f64 {
    let pick = r.unit();
    if pick > 0.96 {
        let specials = [
            0.0,
            -0.0,
            1e-300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            1.0,
        ];
        specials[((r.unit().abs() * 8.0) as usize).min(7)]
    } else {
        s * r.unit()
    }
}

/// Equal to the bit (NaN equal to NaN).
fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

fn prev(has: bool, v: f64) -> Option<f64> {
    has.then_some(v)
}

const N: usize = 20_000;

#[test]
fn angles_match_the_rust_runtime() {
    let mut r = Lcg(5);
    for _ in 0..N {
        let (a, b, c, w) = (
            value(&mut r, 20.0),
            value(&mut r, 20.0),
            value(&mut r, 20.0),
            value(&mut r, 3.0),
        );
        let (has, p) = (r.unit() > 0.0, value(&mut r, 10.0));
        // SAFETY: plain values and one out-pointer each.
        unsafe {
            assert!(same(rc_wrap_pi(a), rt::wrap_pi(a)), "wrap_pi({a})");
            assert!(
                same(rc_unwrap_near(a, b), rt::unwrap_near(a, b)),
                "unwrap_near({a}, {b})"
            );
            let h = i32::from(has);
            assert!(
                same(
                    rc_polar_angle(a, b, c, h, p),
                    rt::polar_angle(a, b, c, prev(has, p))
                ),
                "polar_angle({a}, {b}, {c}, {has} {p})"
            );
            assert!(
                same(
                    rc_chord_angle(a, b, c, h, p),
                    rt::chord_angle(a, b, c, prev(has, p))
                ),
                "chord_angle({a}, {b}, {c}, {has} {p})"
            );
            let mut mag = 0.0;
            let angle = rc_rotation_offset(a, b, w, c, h, p, &mut mag);
            let (ra, rm) = rt::rotation_offset(a, b, w, c, prev(has, p));
            assert!(
                same(angle, ra) && same(mag, rm),
                "rotation_offset({a}, {b}, {w}, {c}, {has} {p})"
            );
            let mut speed = 0.0;
            let ok = rc_chord_speed(a, b, c, w, &mut speed) == 1;
            let rs = rt::chord_speed(a, b, c, w);
            assert_eq!(ok, rs.is_some(), "chord_speed({a}, {b}, {c}, {w})");
            if let Some(s) = rs {
                assert!(same(speed, s), "chord_speed({a}, {b}, {c}, {w})");
            }
        }
    }
}

#[test]
fn inverses_match_the_rust_runtime() {
    let mut r = Lcg(7);
    let kinds: [(Inverse, i32, i32); 11] = [
        (Inverse::Tan, 0, 0),
        (Inverse::Atan, 1, 0),
        (Inverse::Sin, 2, 0),
        (Inverse::Asin, 3, 0),
        (Inverse::Exp, 4, 0),
        (Inverse::Ln, 5, 0),
        (Inverse::Sinh, 6, 0),
        (Inverse::Tanh, 7, 0),
        (Inverse::OddPower(3), 8, 3),
        (Inverse::OddPower(5), 8, 5),
        (Inverse::OddPower(1), 8, 1),
    ];
    for _ in 0..N {
        let (h, code, n) = kinds[((r.unit().abs() * 11.0) as usize).min(10)];
        let scale = if r.unit() > 0.0 { 1.2 } else { 30.0 };
        let (y, has, m) = (value(&mut r, scale), r.unit() > 0.0, value(&mut r, 10.0));
        let (mut out, mut moved) = (0.0, 0);
        // SAFETY: plain values and out-pointers.
        let (ok, ok_s, out_s) = unsafe {
            let ok = rc_invert(code, n, y, i32::from(has), m, &mut out);
            let v = out;
            let ok_s = rc_invert_saturating(code, n, y, i32::from(has), m, &mut out, &mut moved);
            ((ok == 1).then_some(v), ok_s == 1, out)
        };
        let what = format!("{h:?} of {y} (measured {has} {m})");
        let rust = rt::invert(h, y, prev(has, m));
        assert_eq!(ok.is_some(), rust.is_some(), "invert: {what}");
        if let (Some(a), Some(b)) = (ok, rust) {
            assert!(same(a, b), "invert: {what}: {a} vs {b}");
        }
        let rust = rt::invert_saturating(h, y, prev(has, m));
        assert_eq!(ok_s, rust.is_some(), "invert_saturating: {what}");
        if let Some((v, mv)) = rust {
            assert!(
                same(out_s, v) && (moved == 1) == mv,
                "invert_saturating: {what}: {out_s} {moved} vs {v} {mv}"
            );
        }
    }
}

#[test]
fn memory_and_integrators_match_the_rust_runtime() {
    let mut r = Lcg(11);
    let orders = [
        Extrapolation::Zero,
        Extrapolation::First,
        Extrapolation::Second,
        Extrapolation::Quadratic,
    ];
    for _ in 0..N {
        let count = ((r.unit().abs() * 4.0) as usize).min(3);
        let pushed: Vec<f64> = (0..count).map(|_| value(&mut r, 10.0)).collect();
        let (now, k, angle) = (
            value(&mut r, 10.0),
            ((r.unit().abs() * 4.0) as usize).min(3),
            r.unit() > 0.0,
        );
        let mut h = History::new();
        for &v in &pushed {
            h.push(v);
        }
        let (has, p, period) = (r.unit() > 0.0, value(&mut r, 10.0), 0.01 + r.unit().abs());
        let (a, b, c, d) = (
            value(&mut r, 5.0),
            value(&mut r, 5.0),
            value(&mut r, 5.0),
            value(&mut r, 2.0),
        );
        let (window, limit) = (r.unit().abs() * 3.0, r.unit().abs() * 3.0);
        // SAFETY: plain values and `count` pushed values.
        unsafe {
            let c_value = rc_extrapolate(
                count as i32,
                pushed.as_ptr(),
                now,
                k as i32,
                i32::from(angle),
            );
            assert!(
                same(c_value, h.extrapolate(now, orders[k], angle)),
                "extrapolate {pushed:?} {now} {k} {angle}"
            );
            assert!(same(
                rc_backward_rate(now, i32::from(has), p, period, i32::from(angle)),
                rt::backward_rate(now, prev(has, p), period, angle)
            ));
            assert!(same(
                rc_integrate_higher(a, b, c, period, window, limit),
                rt::integrate_higher(a, b, c, period, window, limit)
            ));
            assert!(same(rc_back_calculate(a, d), rt::back_calculate(a, d)));
            let len = 1 + ((r.unit().abs() * 6.0) as usize).min(5);
            let poly: Vec<f64> = (0..len)
                .map(|i| if i == 0 { 1.0 } else { 0.8 * r.unit() })
                .collect();
            assert_eq!(
                rc_schur_stable(poly.as_ptr(), len as i32) == 1,
                rt::schur_stable(&poly),
                "{poly:?}"
            );
        }
    }
}

/// `least_squares` and `bounded_block` of one size.
fn solves<const R: usize, const C: usize>(r: &mut Lcg, scale: f64) {
    for _ in 0..N / 8 {
        let mut a = [[0.0; C]; R];
        for row in a.iter_mut() {
            for v in row.iter_mut() {
                *v = if r.unit() > 0.7 { 0.0 } else { value(r, scale) };
            }
        }
        // Now and then a rank-deficient matrix: a repeated column.
        if C > 1 && r.unit() > 0.6 {
            for row in a.iter_mut() {
                row[1] = row[0];
            }
        }
        let b: [f64; R] = std::array::from_fn(|_| value(r, scale));
        let flat: Vec<f64> = a.iter().flatten().copied().collect();
        let mut z = [0.0; C];
        // SAFETY: R×C, R and C values.
        let ok = unsafe {
            rc_least_squares(
                R as i32,
                C as i32,
                flat.as_ptr(),
                b.as_ptr(),
                z.as_mut_ptr(),
            )
        } == 1;
        let rust = rt::least_squares::<f64, R, C>(a, b);
        assert_eq!(ok, rust.is_some(), "least_squares {a:?} {b:?}");
        if let Some(zr) = rust {
            assert!(
                z.iter().zip(&zr).all(|(x, y)| same(*x, *y)),
                "least_squares {a:?} {b:?}: {z:?} vs {zr:?}"
            );
        }
        let guess: [f64; C] = std::array::from_fn(|_| value(r, 2.0));
        let lower: [f64; C] = std::array::from_fn(|_| {
            if r.unit() > 0.8 {
                f64::NEG_INFINITY
            } else {
                -r.unit().abs()
            }
        });
        let upper: [f64; C] = std::array::from_fn(|_| {
            if r.unit() > 0.8 {
                f64::INFINITY
            } else {
                r.unit().abs()
            }
        });
        let mut out = [0.0; C];
        // SAFETY: as above.
        unsafe {
            rc_bounded_block(
                R as i32,
                C as i32,
                flat.as_ptr(),
                b.as_ptr(),
                guess.as_ptr(),
                lower.as_ptr(),
                upper.as_ptr(),
                out.as_mut_ptr(),
            );
        }
        let rust = rt::bounded_block::<f64, R, C>(&a, &b, guess, &lower, &upper);
        assert!(
            out.iter().zip(&rust).all(|(x, y)| same(*x, *y)),
            "bounded_block {a:?} {b:?} {guess:?} {lower:?} {upper:?}: {out:?} vs {rust:?}"
        );
    }
}

#[test]
fn solves_match_the_rust_runtime() {
    let mut r = Lcg(13);
    solves::<1, 1>(&mut r, 3.0);
    solves::<2, 2>(&mut r, 3.0);
    solves::<3, 2>(&mut r, 3.0);
    solves::<2, 3>(&mut r, 3.0);
    solves::<4, 4>(&mut r, 3.0);
    solves::<6, 5>(&mut r, 1e3);
    solves::<3, 6>(&mut r, 1.0);
}

#[test]
fn levenberg_marquardt_matches_the_rust_runtime() {
    let mut r = Lcg(17);
    let (mut converged, mut best) = (0, 0);
    for n in 0..3000 {
        let problem = n % 3;
        let p = [value(&mut r, 2.0), value(&mut r, 4.0), value(&mut r, 4.0)];
        let z0 = [value(&mut r, 3.0), value(&mut r, 3.0), value(&mut r, 3.0)];
        let mut z = z0;
        let mut conv = 0;
        // SAFETY: three parameters and three unknowns (the problems read at most three).
        let ok =
            unsafe { rc_levenberg_marquardt(problem, p.as_ptr(), z.as_mut_ptr(), &mut conv) } == 1;
        let opts = SolveOptions::DEFAULT;
        let what = format!("problem {problem}, p {p:?}, z0 {z0:?}");
        let (rust_ok, rust_z, rust_conv): (bool, Vec<f64>, bool) = match problem {
            0 => match rt::levenberg_marquardt_best::<f64, 1>(
                [z0[0]],
                |z| {
                    (
                        [z[0] + p[0] * z[0].sin() - p[1]],
                        [[1.0 + p[0] * z[0].cos()]],
                    )
                },
                opts,
            ) {
                Ok(s) => (true, s.z.to_vec(), s.converged),
                Err(_) => (false, vec![], false),
            },
            1 => match rt::levenberg_marquardt_best::<f64, 2>(
                [z0[0], z0[1]],
                |z| {
                    (
                        [
                            z[0] + p[0] * z[1].sin() - p[1],
                            z[1] * z[1] * z[1] + z[0] - p[2],
                        ],
                        [[1.0, p[0] * z[1].cos()], [1.0, 3.0 * (z[1] * z[1])]],
                    )
                },
                opts,
            ) {
                Ok(s) => (true, s.z.to_vec(), s.converged),
                Err(_) => (false, vec![], false),
            },
            _ => match rt::levenberg_marquardt_best::<f64, 3>(
                z0,
                |z| {
                    (
                        [
                            z[0] * z[0] + p[0],
                            z[1] * z[1] + z[0] * z[2] + p[1],
                            z[2] - p[2] * z[1],
                        ],
                        [
                            [2.0 * z[0], 0.0, 0.0],
                            [z[2], 2.0 * z[1], z[0]],
                            [0.0, -p[2], 1.0],
                        ],
                    )
                },
                opts,
            ) {
                Ok(s) => (true, s.z.to_vec(), s.converged),
                Err(_) => (false, vec![], false),
            },
        };
        assert_eq!(ok, rust_ok, "{what}");
        if ok {
            let k = rust_z.len();
            assert!(
                z[..k].iter().zip(&rust_z).all(|(x, y)| same(*x, *y)),
                "{what}: {:?} vs {rust_z:?}",
                &z[..k]
            );
            assert_eq!(conv == 1, rust_conv, "{what}");
            converged += usize::from(rust_conv);
            best += usize::from(!rust_conv);
        }
    }
    // Both outcomes were compared.
    assert!(
        converged > 500 && best > 100,
        "{converged} converged, {best} least-squares best"
    );
}

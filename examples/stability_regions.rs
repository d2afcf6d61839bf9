//! The stable gains of the paper's designs on their own models: for each, the uniform gains
//! `k` (every state the same) whose linearised closed loop about a straight line at 0.3 m/s is
//! stable, and the time `labc check` takes on the dynamic Pioneer and for a 50 × 50 map.
//!
//! `cargo run --release --example stability_regions`

use labc::models::{
    DynamicPreset, PioneerContinuous, PioneerDynamic, PioneerDynamicContinuous, PioneerExact,
    PioneerKinematic, PioneerKinematicIntegral, PioneerTrapezoidal, Vessel,
};
use labc::stability::{ClosedLoop, Nominal, Settings};
use labc::Extrapolation;
use std::time::Instant;

/// A design: its name, declaration, parameters, extrapolation, whether it is in continuous time,
/// and its integral gain.
type Design = (
    &'static str,
    &'static str,
    Vec<f64>,
    Option<Extrapolation>,
    bool,
    Option<f64>,
);

/// The intervals of `ks` where `stable` holds, as text.
fn intervals(ks: &[f64], stable: &[bool]) -> String {
    let mut out = Vec::new();
    let mut start = None;
    for (i, &s) in stable.iter().enumerate() {
        match (s, start) {
            (true, None) => start = Some(i),
            (false, Some(a)) => {
                out.push(format!("[{:.2}, {:.2}]", ks[a], ks[i - 1]));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(a) = start {
        out.push(format!("[{:.2}, {:.2}]", ks[a], ks[ks.len() - 1]));
    }
    if out.is_empty() {
        "none".into()
    } else {
        out.join(" ∪ ")
    }
}

fn main() {
    let p = DynamicPreset::default().model();
    let dynamic = p.param_values().to_vec();
    let v = Vessel::NOMINAL;
    let vessel = v.param_values().to_vec();
    let rover = include_str!("../scenarios/plants/rover.rs");
    #[rustfmt::skip]
    let designs: Vec<Design> = vec![
        ("C1 (continuous)", PioneerContinuous::LABC_DECLARATION, vec![], None, true, None),
        ("C2, zero extrapolation", PioneerKinematic::LABC_DECLARATION, vec![], Some(Extrapolation::Zero), false, None),
        ("C2, first-order extrapolation", PioneerKinematic::LABC_DECLARATION, vec![], Some(Extrapolation::First), false, None),
        ("C2 with integral action (K_I = 0.1)", PioneerKinematicIntegral::LABC_DECLARATION, vec![], None, false, Some(0.1)),
        ("C3 (trapezoidal)", PioneerTrapezoidal::LABC_DECLARATION, vec![], None, false, None),
        ("C4 (dynamic, continuous)", PioneerDynamicContinuous::LABC_DECLARATION, dynamic.clone(), None, true, None),
        ("C5 (exact map, K_I = 0.1)", PioneerExact::LABC_DECLARATION, vec![], None, false, Some(0.1)),
        ("dynamic Pioneer (Euler), zero", PioneerDynamic::LABC_DECLARATION, dynamic.clone(), Some(Extrapolation::Zero), false, None),
        ("dynamic Pioneer (Euler), first", PioneerDynamic::LABC_DECLARATION, dynamic.clone(), Some(Extrapolation::First), false, None),
        ("vessel (Euler), first", Vessel::LABC_DECLARATION, vessel, Some(Extrapolation::First), false, None),
        ("lag rover (Euler), first", rover, vec![0.3], Some(Extrapolation::First), false, None),
    ];
    let nominal = Nominal::Line {
        speed: 0.3,
        heading: 0.0,
    };
    println!(
        "| design | uniform gains k with ρ < 1 (T = 0.1 s, line at 0.3 m/s) | smallest ρ (at k) |"
    );
    println!("|---|---|---|");
    for (name, decl, params, extrapolation, continuous, ki) in designs {
        let d = labc::codegen::derive_source(decl, None).expect("the declaration derives");
        let program = &d.controller.as_ref().expect("a design").program;
        let ng = program.gain_states.len();
        let ni = program.integrators.len();
        let ks: Vec<f64> = if continuous {
            (1..=100).map(|i| 0.2 * i as f64).collect()
        } else {
            (0..=99).map(|i| 0.01 * i as f64).collect()
        };
        let settings = |k: f64| Settings {
            params: params.clone(),
            gains: vec![k; ng],
            period: 0.1,
            extrapolation,
            integral: ki.map(|ki| (vec![ki; ni], f64::INFINITY, f64::INFINITY)),
            on_flow: false,
        };
        let mut best = (f64::INFINITY, 0.0);
        let stable: Vec<bool> = ks
            .iter()
            .map(|&k| {
                let rho = ClosedLoop::new(&d, &settings(k))
                    .and_then(|mut cl| cl.spectral_radius(&nominal))
                    .unwrap_or(f64::INFINITY);
                if rho < best.0 {
                    best = (rho, k);
                }
                labc::stability::Verdict::of(rho) == labc::stability::Verdict::Stable
            })
            .collect();
        println!(
            "| {name} | {} | {:.3} ({:.2}) |",
            intervals(&ks, &stable),
            best.0,
            best.1
        );
    }
    // Timing: one check of the dynamic Pioneer, and a 50 × 50 map of C2 and of it.
    let d = labc::codegen::derive_source(PioneerDynamic::LABC_DECLARATION, None).unwrap();
    let settings = Settings {
        params: dynamic.clone(),
        gains: vec![0.8; 5],
        period: 0.1,
        extrapolation: Some(Extrapolation::First),
        integral: None,
        on_flow: false,
    };
    let t0 = Instant::now();
    let mut cl = ClosedLoop::new(&d, &settings).unwrap();
    let r = cl.report("PioneerDynamic", &nominal).unwrap();
    let check = t0.elapsed();
    let grid: Vec<f64> = (0..50).map(|i| 0.98 * i as f64 / 49.0).collect();
    let t1 = Instant::now();
    let map = cl
        .gain_map(
            &nominal,
            &settings.gains,
            (&[0, 1], &[2, 3, 4]),
            &grid,
            &grid,
        )
        .unwrap();
    let map_time = t1.elapsed();
    let stable = map
        .iter()
        .flatten()
        .filter(|c| c.is_some_and(|r| r < 1.0))
        .count();
    println!(
        "\ndynamic Pioneer: check {:.2} ms (ρ = {:.4} at uniform 0.8); 50 × 50 map {:.0} ms ({stable} of 2500 cells stable)",
        check.as_secs_f64() * 1e3,
        r.spectral_radius,
        map_time.as_secs_f64() * 1e3
    );
    let c2 = labc::codegen::derive_source(PioneerKinematic::LABC_DECLARATION, None).unwrap();
    let s2 = Settings {
        params: vec![],
        gains: vec![0.7; 3],
        period: 0.1,
        extrapolation: Some(Extrapolation::First),
        integral: None,
        on_flow: false,
    };
    let mut cl = ClosedLoop::new(&c2, &s2).unwrap();
    let t2 = Instant::now();
    let map = cl
        .gain_map(&nominal, &s2.gains, (&[0, 1], &[2]), &grid, &grid)
        .unwrap();
    let stable = map
        .iter()
        .flatten()
        .filter(|c| c.is_some_and(|r| r < 1.0))
        .count();
    println!(
        "C2: 50 × 50 map {:.0} ms ({stable} of 2500 cells stable)",
        t2.elapsed().as_secs_f64() * 1e3
    );
}

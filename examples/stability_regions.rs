//! The stable gains of the shipped designs on their own models (the table `labc paper` writes
//! into its results: for each design, the uniform gains `k` whose linearised closed loop about a
//! straight line at 0.3 m/s is stable), and the time `labc check` takes on the dynamic Pioneer
//! and for a 50 × 50 map.
//!
//! `cargo run --release --example stability_regions`

use labc::models::{DynamicPreset, PioneerDynamic, PioneerKinematic};
use labc::stability::{ClosedLoop, Nominal, Settings};
use labc::Extrapolation;
use std::time::Instant;

fn main() {
    let t = Instant::now();
    let regions = labc::paper::stable_gain_regions().expect("the shipped designs derive");
    print!("{}", labc::paper::regions_table(&regions));
    println!(
        "({} designs × 100 gains in {:.1} s)",
        regions.len(),
        t.elapsed().as_secs_f64()
    );
    let dynamic = DynamicPreset::default().model().param_values().to_vec();
    let nominal = Nominal::Line {
        speed: 0.3,
        heading: 0.0,
    };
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

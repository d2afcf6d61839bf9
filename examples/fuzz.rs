//! The robustness fuzzer for as long as asked: random model sources (expressions up to 400
//! deep, random tokens) through the derivation and the interpreter, and random edits of the
//! shipped scenarios through the scenario reader. Every case must end in a clear error or a
//! controller with finite commands; a panic, a non-finite command or a stack overflow is a
//! failure (the seed is printed, and `tests/it/robustness.rs` runs the same cases).
//!
//! ```text
//! cargo run --release --example fuzz -- 600     # ten minutes
//! ```

#[path = "../tests/common/fuzz.rs"]
mod fuzz;

use std::time::{Duration, Instant};

fn main() {
    let seconds: u64 = std::env::args()
        .nth(1)
        .map(|s| s.parse().expect("the number of seconds to run"))
        .unwrap_or(60);
    let scenarios: Vec<_> = ["eight", "eight-limits", "rover", "sine-disturbed", "vessel"]
        .iter()
        .map(|n| {
            let path = std::path::PathBuf::from(format!("scenarios/{n}.toml"));
            let text = std::fs::read_to_string(&path).expect("run from the repository's root");
            (path, text)
        })
        .collect();
    std::panic::set_hook(Box::new(|_| {}));
    let end = Instant::now() + Duration::from_secs(seconds);
    let mut seeds = fuzz::Draw(0xf022);
    let (mut cases, mut failures) = (0u64, 0u64);
    while Instant::now() < end {
        let seed = seeds.bits();
        let depth = (seed % 400) as usize + 1;
        let outcome = std::panic::catch_unwind(|| {
            fuzz::with_compiler_stack(move || fuzz::derivation_case(seed, depth))
        });
        match outcome {
            Ok(Ok(())) => {}
            Ok(Err(why)) => {
                failures += 1;
                println!("seed {seed}, depth {depth}: {why}");
            }
            Err(_) => {
                failures += 1;
                println!("seed {seed}, depth {depth}: the derivation panicked");
            }
        }
        for (path, text) in &scenarios {
            if std::panic::catch_unwind(|| fuzz::scenario_case(seed, text, path)).is_err() {
                failures += 1;
                println!(
                    "seed {seed}: reading an edit of {} panicked",
                    path.display()
                );
            }
        }
        cases += 1;
    }
    println!("{cases} cases, {failures} failures");
    if failures > 0 {
        std::process::exit(1);
    }
}

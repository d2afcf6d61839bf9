//! Emit a controller as standalone Rust source: the plant is declared in a source file (here a
//! string standing in for one), and `labc::codegen::emit` writes the model, its controller and
//! the runtime it calls as one file with no labc dependency. From the command line the same is
//! `labc emit plants/rover.rs --model Rover --float f32 --no-std --out src/rover.rs`; from a
//! build script, `labc_codegen::emit_file` (it rewrites the file only when it changes).
//!
//! Run with `cargo run --example emit_controller [--] [out.rs]`.

use labc::codegen::{emit, EmitOptions, Float};

const PLANT: &str = r#"
labc_model! {
    /// A rover whose wheels' speed follows its command with a lag `tau`.
    pub struct Rover;
    params { tau }
    states { x, y, theta, v }
    inputs { vc, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
        der(v) = (vc - v) / tau;
    }
    tracked { x, y }
    sacrificed { theta, v }
    limits { vc = 1.0, w = 2.0 }
    extrapolation = first;
}
"#;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let firmware = EmitOptions {
        float: Float::F32,
        no_std: true,
    };
    let emitted = emit(PLANT, Some("Rover"), firmware)?;
    match std::env::args().nth(1) {
        Some(path) => {
            let wrote = labc::codegen::write_if_changed(path.as_ref(), &emitted.source)?;
            println!(
                "{} {path}: {} lines",
                if wrote { "wrote" } else { "unchanged" },
                emitted.source.lines().count()
            );
        }
        None => {
            // The head of the file: the header, the model type and the start of its controller.
            for line in emitted.source.lines().take(40) {
                println!("{line}");
            }
            println!("… ({} lines in all)", emitted.source.lines().count());
        }
    }
    // A model with an error is reported with its line and column, as a compiler would.
    let broken = PLANT.replace("(vc - v) / tau", "(vc - v) / tau + q");
    if let Err(e) = emit(&broken, None, EmitOptions::default()) {
        println!(
            "\nan error, as `labc emit` reports it:\n{}",
            e.in_file("plants/rover.rs")
        );
    }
    Ok(())
}

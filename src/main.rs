//! The `labc` command-line tool.

use clap::{Parser, Subcommand};
use labc::scenario::Scenario;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "labc",
    version,
    about = "Linear-algebra-based trajectory-tracking controllers"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario file: simulate every controller it lists and write CSV traces and a summary.
    Run {
        /// The scenario file (TOML; see README.md, "Scenario files").
        scenario: PathBuf,
        /// Output folder (default: `out/<scenario name>`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run { scenario, out } => {
            let result = Scenario::load(&scenario).and_then(|s| {
                let out = out.unwrap_or_else(|| PathBuf::from("out").join(&s.name));
                let results = s.run_and_write(&out)?;
                Ok((out, results))
            });
            match result {
                Ok((out, results)) => {
                    for r in &results {
                        println!(
                            "{:<12} cost (45) = {:>10.4}   after settling = {:>8.4}   max error = {:.4} m",
                            r.name, r.metrics.cost, r.metrics.cost_after_settle, r.metrics.max_error
                        );
                    }
                    println!("wrote {}", out.display());
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
    }
}

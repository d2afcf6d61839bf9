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

/// `labc paper`'s options.
#[derive(clap::Args)]
struct PaperArgs {
    /// The report folder.
    #[arg(long, default_value = "target/paper")]
    out: PathBuf,
    /// Shorten every scenario to this many seconds (quick checks).
    #[arg(long)]
    duration: Option<f64>,
    /// Gains per axis of the gain-stability map.
    #[arg(long, default_value_t = 20)]
    map_size: usize,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Perturbed runs of each scenario: the medians and 5–95 % ranges of the tables and the
    /// claims come from them.
    #[arg(long, default_value_t = 32)]
    runs: usize,
    /// Half-width of the perturbations (plant parameters ×[1 ± spread], initial position
    /// ± spread m and heading ± spread rad, disturbance size and phase).
    #[arg(long, default_value_t = 0.05)]
    spread: f64,
    /// The perturbations' seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Also write the results (`results.md`, the summary without its figures) to this file:
    /// the repository's `docs/results.md`.
    #[arg(long)]
    results: Option<PathBuf>,
}

/// `labc tune`'s options.
#[derive(clap::Args)]
struct TuneArgs {
    /// The scenario file (its plant, limits, disturbances and timing are used).
    scenario: PathBuf,
    /// The `[[controller]]` to tune, by name.
    #[arg(long)]
    controller: String,
    /// At most this many candidate gains, at least 1 (each is one training run, plus its
    /// `--robust` perturbed copies under the constrained objective).
    #[arg(long, default_value_t = 150)]
    budget: usize,
    /// Write the file with the tuned gains here (default: the scenario file itself).
    #[arg(long)]
    write: Option<PathBuf>,
    /// What to minimise: `constrained` (cost (45) over the gains that keep a LABC design's
    /// ρ on its own model ≤ 0.97 and every controller's saturation ≤ 5 % and chatter index
    /// ≤ 0.05 after settling) or `paper` (cost (45) alone).
    #[arg(long, value_enum, default_value_t = labc::tune::Objective::Constrained)]
    objective: labc::tune::Objective,
    /// The seed of the draws tried when the file's gains do not meet the constraints.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Perturbed copies of the training run each candidate also runs on (plant parameters,
    /// start, disturbances ±5 %): the cost is their mean with the nominal run's, and the
    /// saturation and chatter constraints hold on each.
    #[arg(long, default_value_t = labc::tune::DEFAULT_ROBUST)]
    robust: usize,
    /// Half-width of the perturbed copies' draws: plant parameters ×[1 ± spread], the start
    /// ± spread m and rad, disturbance size and phase.
    #[arg(long, default_value_t = labc::tune::ROBUST_SPREAD)]
    robust_spread: f64,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario file: simulate every controller it lists and write CSV traces and a summary.
    Run {
        /// The scenario file (TOML; see docs/scenarios.md).
        scenario: PathBuf,
        /// Output folder (default: `out/<scenario name>`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Explain the derivation of every `labc_model!` in a Rust source file, step by step.
    Derive {
        /// A Rust source file containing `labc_model! { … }` items.
        file: PathBuf,
        /// Only the model of this name.
        #[arg(long)]
        model: Option<String>,
    },
    /// Reproduce the paper's experiments on the realistic plants into a report folder.
    Paper(PaperArgs),
    /// Tune one controller of a scenario file on a training circle, and write its gains back.
    Tune(TuneArgs),
    /// Monte Carlo over plant parameters, initial pose and disturbance size, every controller.
    Sweep {
        /// The scenario file.
        scenario: PathBuf,
        /// Number of draws, in [1, 10⁸] (memory does not grow with it).
        #[arg(long, default_value_t = 100)]
        runs: usize,
        /// Half-width of every uniform draw (parameters and disturbances ×[1 ± spread], the
        /// initial position ± spread m, the heading ± spread rad).
        #[arg(long, default_value_t = 0.2)]
        spread: f64,
        /// The seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output folder for `sweep.md`, `sweep.csv` and the box plot (default:
        /// `target/sweep/<scenario>`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Will these gains work? The closed loop of a design on its own model, linearised about a
    /// straight line: its spectral radius, slowest modes and levels. Exit status 0 when stable,
    /// 1 when not, 2 for an error.
    Check(labc::check::CheckOptions),
    /// Emit one model's controller as a standalone Rust file, or as C99 (`--lang c`: a `.c` and a
    /// `.h` file), with no labc dependency.
    Emit {
        /// A Rust source file containing `labc_model! { … }` items.
        file: PathBuf,
        /// The model to emit (needed when the file declares several).
        #[arg(long)]
        model: Option<String>,
        /// Write the file here (default: standard output; `--lang c` needs it: `PATH.c`, with
        /// the header beside it as `PATH.h`). Written whole or not at all, and left untouched
        /// when its content would not change.
        #[arg(long)]
        out: Option<PathBuf>,
        /// The language: rust (a module) or c (C99: a header and a source file).
        #[arg(long, default_value = "rust")]
        lang: Lang,
        /// The floating-point type of every computation: f64 or f32.
        #[arg(long, default_value = "f64")]
        float: labc::codegen::Float,
        /// Use `core` and the `libm` crate only (for firmware).
        #[arg(long)]
        no_std: bool,
        /// `--lang c`: the prefix of every name the C files declare (default: the model's name
        /// in snake case), to keep two models with one name apart.
        #[arg(long)]
        prefix: Option<String>,
        /// Overwrite `--out` even when it is not a file labc emitted (one without the
        /// `@generated` header).
        #[arg(long)]
        force: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Check(opts) => check(&opts),
        Command::Derive { file, model } => match derive(&file, model.as_deref()) {
            Ok(text) => print_out(&text),
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        },
        Command::Paper(args) => paper(args),
        Command::Tune(args) => tune(args),
        Command::Sweep {
            scenario,
            runs,
            spread,
            seed,
            out,
        } => sweep(scenario, runs, spread, seed, out),
        Command::Emit {
            file,
            model,
            out,
            lang,
            float,
            no_std,
            prefix,
            force,
        } => {
            let opts = labc::codegen::EmitOptions { float, no_std };
            let result = match lang {
                Lang::Rust if prefix.is_some() => {
                    Err("--prefix names C output: it needs --lang c".to_string())
                }
                Lang::Rust => emit(&file, model.as_deref(), out.as_deref(), opts, force),
                Lang::C => {
                    let c = CTarget {
                        out: out.as_deref(),
                        prefix: prefix.as_deref(),
                        force,
                    };
                    emit_c(&file, model.as_deref(), &c, opts)
                }
            };
            match result {
                Ok(Some(text)) => print_out(&text),
                Ok(None) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("error: {}", e.replace('\n', "\nerror: "));
                    ExitCode::FAILURE
                }
            }
        }
        Command::Run { scenario, out } => run(scenario, out),
    }
}

/// The closed-loop check of a design (`labc check`): exit 1 when unstable, 2 on an error.
fn check(opts: &labc::check::CheckOptions) -> ExitCode {
    match labc::check::check(opts) {
        Ok(r) => {
            let code = print_out(&r.text());
            if code != ExitCode::SUCCESS {
                return ExitCode::from(2);
            }
            if r.report.stable() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// The paper's experiments into the report folder (`labc paper`).
fn paper(args: PaperArgs) -> ExitCode {
    let PaperArgs {
        out,
        duration,
        map_size,
        quiet,
        runs,
        spread,
        seed,
        results,
    } = args;
    let started = std::time::Instant::now();
    let opts = labc::paper::PaperOptions {
        out: out.clone(),
        duration,
        map_size,
        progress: !quiet,
        runs,
        spread,
        seed,
        results,
    };
    match labc::paper::run(&opts) {
        Ok(report) => print_out(&format!(
            "{}wrote {} ({:.1} s)\n",
            report.table,
            out.join("summary.md").display(),
            started.elapsed().as_secs_f64()
        )),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// One controller tuned and its gains written back (`labc tune`).
fn tune(args: TuneArgs) -> ExitCode {
    let TuneArgs {
        scenario,
        controller,
        budget,
        write,
        objective,
        seed,
        robust,
        robust_spread,
    } = args;
    let bar = indicatif::ProgressBar::new(budget as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} training runs")
    {
        bar.set_style(style);
    }
    let opts = labc::tune::TuneOptions {
        budget,
        objective,
        seed,
        robust,
        robust_spread,
        write: write.as_deref(),
    };
    let result = labc::tune::tune_with(&scenario, &controller, &opts, &|| bar.inc(1));
    bar.finish_and_clear();
    match result {
        Ok(t) if t.infeasible.is_some() => {
            print_out(&format!(
                "{} ({}): not tuned after {} runs: no gain in its range meets the constraints: {}; its gains are unchanged; wrote the note into {}\n",
                t.controller,
                t.kind,
                t.evaluations,
                t.infeasible.as_deref().unwrap_or_default(),
                write.as_deref().unwrap_or(&scenario).display()
            ));
            ExitCode::from(1)
        }
        Ok(t) => {
            let mut values: Vec<String> =
                t.values.iter().map(|(k, v)| format!("{k} = {v}")).collect();
            if values.is_empty() {
                values.push("its gains as the file has them".into());
            }
            print_out(&format!(
                "{} ({}): {} after {} runs; training cost (45) {:.4} -> {:.4}; {}{}; wrote {}\n",
                t.controller,
                t.kind,
                values.join(", "),
                t.evaluations,
                t.cost.0,
                t.cost.1,
                t.after.describe(),
                labc::tune::scenario_runs(t.validation.as_ref()),
                write.as_deref().unwrap_or(&scenario).display()
            ))
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The Monte Carlo sweep of a scenario (`labc sweep`).
fn sweep(scenario: PathBuf, runs: usize, spread: f64, seed: u64, out: Option<PathBuf>) -> ExitCode {
    let opts = labc::sweep::SweepOptions {
        runs,
        spread,
        seed,
        duration: None,
    };
    let started = std::time::Instant::now();
    let bar = indicatif::ProgressBar::new(runs as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} draws") {
        bar.set_style(style);
    }
    let result = labc::sweep::sweep(&scenario, &opts, &|| bar.inc(1));
    bar.finish_and_clear();
    let stem = scenario
        .file_stem()
        .map_or("scenario".into(), |s| s.to_string_lossy().into_owned());
    let out = out.unwrap_or_else(|| PathBuf::from("target/sweep").join(&stem));
    match result.and_then(|r| labc::sweep::write(&r, &opts, &out, &stem).map(|t| (t, r))) {
        Ok((table, _)) => print_out(&format!(
            "{table}\nwrote {} ({:.1} s)\n",
            out.display(),
            started.elapsed().as_secs_f64()
        )),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// A scenario file run and written (`labc run`).
fn run(scenario: PathBuf, out: Option<PathBuf>) -> ExitCode {
    let result = Scenario::load(&scenario).and_then(|mut s| {
        for w in s.warnings() {
            eprintln!("warning: {w}");
        }
        let out = out.unwrap_or_else(|| PathBuf::from("out").join(&s.name));
        let results = s.run_and_write(&out)?;
        Ok((out, results))
    });
    match result {
        Ok((out, results)) => {
            let mut text = String::new();
            for r in &results {
                text.push_str(&format!(
                    "{:<12} cost (45) = {:>10.4}   after settling = {:>8.4}   max error = {:.4} m\n",
                    r.name, r.metrics.cost, r.metrics.cost_after_settle, r.metrics.max_error
                ));
                if r.metrics.clamped_fraction > 0.0 {
                    text.push_str(&format!(
                        "{:<12} took a closed form's least-squares best (an inverse's argument outside its range) on {:.1} % of the samples\n",
                        "",
                        100.0 * r.metrics.clamped_fraction
                    ));
                }
            }
            text.push_str(&format!("wrote {}\n", out.display()));
            print_out(&text)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn derive(file: &std::path::Path, only: Option<&str>) -> Result<String, String> {
    let source = std::fs::read_to_string(file).map_err(|e| format!("{}: {e}", file.display()))?;
    let models = labc::codegen::explain_source(&source)
        .map_err(|e| e.in_file(&file.display().to_string()).to_string())?;
    let picked: Vec<_> = models
        .iter()
        .filter(|m| only.is_none_or(|n| m.name == n))
        .collect();
    if picked.is_empty() {
        let names: Vec<&str> = models.iter().map(|m| m.name.as_str()).collect();
        return Err(match only {
            Some(n) => format!(
                "{}: no model `{n}`; found: {}",
                file.display(),
                names.join(", ")
            ),
            None => format!("{}: no `labc_model!` found", file.display()),
        });
    }
    Ok(picked
        .iter()
        .map(|m| m.text.as_str())
        .collect::<Vec<_>>()
        .join("\n"))
}

/// The language `labc emit` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Lang {
    /// A standalone Rust module.
    Rust,
    /// C99: a header and a source file.
    C,
}

/// Where and how `labc emit --lang c` writes.
struct CTarget<'a> {
    out: Option<&'a std::path::Path>,
    prefix: Option<&'a str>,
    force: bool,
}

/// `labc emit --lang c`: the `.c` file at `out` and its header beside it (`.h`), each written
/// whole or not at all, each kept when it exists and labc did not emit it (unless `force`).
fn emit_c(
    file: &std::path::Path,
    model: Option<&str>,
    target: &CTarget<'_>,
    opts: labc::codegen::EmitOptions,
) -> Result<Option<String>, String> {
    let (out, force) = (target.out, target.force);
    if opts.no_std {
        return Err("--no-std is for Rust output; C output only uses <math.h>, <stdint.h>, <stdbool.h> and <stddef.h> already".into());
    }
    let Some(out) = out else {
        return Err("--lang c writes two files, a source and a header: give --out PATH.c".into());
    };
    if out.extension().and_then(|e| e.to_str()) != Some("c") {
        return Err(format!(
            "{}: the C source's name must end in .c (its header is written beside it as .h)",
            out.display()
        ));
    }
    let header = out.with_extension("h");
    let header_name = header
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| format!("{}: not a file name", header.display()))?
        .to_string();
    let shown = file.display().to_string();
    let source = std::fs::read_to_string(file).map_err(|e| format!("{shown}: cannot read: {e}"))?;
    let files = labc::codegen::c::emit_c(&source, model, opts.float, &header_name, target.prefix)
        .map_err(|e| e.in_file(&shown).to_string())?;
    for path in [out, header.as_path()] {
        refuse_foreign(path, force)?;
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("{}: cannot create the folder: {e}", dir.display()))?;
    }
    for (path, text) in [(header.as_path(), &files.header), (out, &files.source)] {
        let wrote = labc::codegen::write_if_changed(path, text).map_err(|e| e.to_string())?;
        eprintln!(
            "{} {} ({} controller)",
            if wrote { "wrote" } else { "unchanged:" },
            path.display(),
            files.model
        );
    }
    Ok(None)
}

/// An error when `path` exists and labc did not emit it (no `@generated by labc` in its first
/// lines), unless `force`.
fn refuse_foreign(path: &std::path::Path, force: bool) -> Result<(), String> {
    if path.is_dir() {
        return Err(format!(
            "{}: is a folder; give the file to write",
            path.display()
        ));
    }
    if !force && path.exists() {
        let head = std::fs::read(path).unwrap_or_default();
        let head = String::from_utf8_lossy(&head[..head.len().min(4096)]).into_owned();
        if !head
            .lines()
            .take(5)
            .any(|l| l.contains("@generated by labc"))
        {
            return Err(format!(
                "{}: exists and was not emitted by labc (no `@generated by labc` header); it is left as it is (give --force to overwrite it)",
                path.display()
            ));
        }
    }
    Ok(())
}

/// `labc emit`: the emitted file's text when there is no `--out` (else it is written there,
/// its folder created; a file there that labc did not emit is kept unless `force`).
fn emit(
    file: &std::path::Path,
    model: Option<&str>,
    out: Option<&std::path::Path>,
    opts: labc::codegen::EmitOptions,
    force: bool,
) -> Result<Option<String>, String> {
    let shown = file.display().to_string();
    let source = std::fs::read_to_string(file).map_err(|e| format!("{shown}: cannot read: {e}"))?;
    let emitted =
        labc::codegen::emit(&source, model, opts).map_err(|e| e.in_file(&shown).to_string())?;
    match out {
        None => Ok(Some(emitted.source)),
        Some(path) => {
            refuse_foreign(path, force)?;
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .map_err(|e| format!("{}: cannot create the folder: {e}", dir.display()))?;
            }
            let wrote = labc::codegen::write_if_changed(path, &emitted.source)
                .map_err(|e| e.to_string())?;
            eprintln!(
                "{} {} ({} controller)",
                if wrote { "wrote" } else { "unchanged:" },
                path.display(),
                emitted.model
            );
            Ok(None)
        }
    }
}

/// Prints to stdout; a closed pipe (`labc … | head`) is not an error.
fn print_out(text: &str) -> ExitCode {
    use std::io::Write;
    match std::io::stdout().write_all(text.as_bytes()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: writing to stdout: {e}");
            ExitCode::FAILURE
        }
    }
}

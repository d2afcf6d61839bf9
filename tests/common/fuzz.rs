//! Hostile inputs for the parser, the derivation and the scenario reader, shared by the time-bounded
//! test (`tests/robustness.rs`) and `examples/fuzz.rs`, which runs them for as long as asked.
//!
//! Each case is built from one seed. The property is the same everywhere: no panic, no hang and
//! no stack overflow; a clear error, or a controller whose commands are finite or an error.

use std::path::Path;

/// SplitMix64.
pub struct Draw(pub u64);

impl Draw {
    /// The next 64 random bits.
    pub fn bits(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in `0..n` (`n ≥ 1`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.bits() % n as u64) as usize
    }
    /// One of `items`.
    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// A random expression in `theta`, `w` and `k` with a tree up to about `depth` deep, built
/// without recursion: nested parentheses, calls and signs, long sums and products, and any
/// operator between them.
pub fn expression(d: &mut Draw, depth: usize) -> String {
    let mut e = d
        .pick(&["theta", "w", "k", "1.5", "0.0", "-2e3", "1e308"])
        .to_string();
    let steps = d.below(depth.max(1)) + 1;
    for _ in 0..steps {
        e = match d.below(10) {
            0 => format!("({e})"),
            1 => format!(
                "{}({e})",
                d.pick(&["sin", "cos", "tanh", "sqrt", "ln", "exp", "abs", "atan", "asin"])
            ),
            2 => format!("-{e}"),
            3 => format!("({e})^{}", d.pick(&["2", "3", "-1", "(-3)", "0"])),
            4 => format!("atan2({e}, {})", d.pick(&["theta", "w", "1.0"])),
            5 => format!(
                "{e} / {}",
                d.pick(&["theta", "k", "(theta - theta)", "2.0"])
            ),
            6 => format!("{e} * {}", d.pick(&["theta", "w", "k", "cos(theta)"])),
            _ => format!(
                "{e} {} {}",
                d.pick(&["+", "-"]),
                d.pick(&["theta", "w * k", "1.0", "theta^2"])
            ),
        };
    }
    e
}

/// Random tokens, balanced or not.
pub fn tokens(d: &mut Draw, count: usize) -> String {
    const VOCABULARY: &[&str] = &[
        "theta", "w", "k", "x", "der", "(", ")", "(", ")", "+", "-", "*", "/", "^", ",", ";", "=",
        "{", "}", "1.0", "2", "1e999", "sin", "atan2", "_", "#", "@", "'", "\"a\"", "..", "f64",
        "::", "<", ">", "!", "&&",
    ];
    (0..count)
        .map(|_| *d.pick(VOCABULARY))
        .collect::<Vec<_>>()
        .join(" ")
}

/// A unicycle model whose heading row adds `extra`; `k` is a parameter.
pub fn model(extra: &str) -> String {
    format!(
        "labc::labc_model! {{\n    pub struct Fuzz;\n    params {{ k }}\n    states {{ x, y, theta }}\n    inputs {{ v, w }}\n    dynamics {{\n        der(x) = v * cos(theta);\n        der(y) = v * sin(theta);\n        der(theta) = w + {extra};\n    }}\n    tracked {{ x, y }}\n    sacrificed {{ theta }}\n}}\n"
    )
}

/// One case of the derivation: a random expression (or, one time in four, random tokens) in a
/// model, derived; a controller that derives is stepped at a few random states and must give
/// finite commands or an error. `Err` describes a broken property.
pub fn derivation_case(seed: u64, depth: usize) -> Result<(), String> {
    let mut d = Draw(seed);
    let extra = if d.below(4) == 0 {
        tokens(&mut d, 40)
    } else {
        expression(&mut d, depth)
    };
    let src = model(&extra);
    let Ok(derived) = labc::codegen::derive_source(&src, None) else {
        return Ok(());
    };
    let Some(c) = derived.controller.as_ref() else {
        return Ok(());
    };
    let mut ctl = match labc::codegen::interpret::Interpreter::<f64>::new(
        &derived.model,
        &c.program,
        &[1.3],
        &vec![0.8; c.program.gain_states.len()],
        0.1,
        None,
    ) {
        Ok(c) => c,
        Err(_) => return Ok(()),
    };
    for _ in 0..8 {
        let mut r = || (d.bits() >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0;
        let x = [r(), r(), r()];
        let now = [r(), r()];
        let next = [now[0] + 0.1 * r(), now[1] + 0.1 * r()];
        if let Ok(u) = ctl.step(&x, &now, &next) {
            if u.iter().any(|v| !v.is_finite()) {
                return Err(format!("a non-finite command {u:?} at {x:?} from:\n{src}"));
            }
        }
    }
    Ok(())
}

/// One case of the scenario reader: a shipped scenario (`name`, `text`, read as if at `path`)
/// with a few random edits (a line dropped, doubled or cut short, a number replaced by an
/// extreme one, a key renamed) must parse or give an error; it is not run.
pub fn scenario_case(seed: u64, text: &str, path: &Path) {
    let mut d = Draw(seed);
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for _ in 0..d.below(4) + 1 {
        if lines.is_empty() {
            break;
        }
        let i = d.below(lines.len());
        match d.below(6) {
            0 => {
                lines.remove(i);
            }
            1 => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            2 => {
                let cut = d.below(lines[i].len() + 1);
                let cut = (0..=cut)
                    .rev()
                    .find(|&c| lines[i].is_char_boundary(c))
                    .unwrap_or(0);
                lines[i].truncate(cut);
            }
            3 | 4 => {
                if let Some(eq) = lines[i].find('=') {
                    let v = d.pick(&[
                        "nan",
                        "inf",
                        "-inf",
                        "-1.0",
                        "0",
                        "0.0",
                        "1e300",
                        "-1e300",
                        "1e-300",
                        "\"\"",
                        "[]",
                        "{}",
                        "18446744073709551615",
                        "\"../../x\"",
                    ]);
                    lines[i] = format!("{} {v}", &lines[i][..=eq]);
                }
            }
            _ => {
                if let Some(eq) = lines[i].find('=') {
                    lines[i] = format!("zz{}", &lines[i][eq..]);
                }
            }
        }
    }
    let _ = labc::scenario::Scenario::parse(&lines.join("\n"), path);
}

/// Runs `f` on a thread with the stack a compiler's main thread has (8 MiB), so that the
/// derivation's depth limits are tried against what `labc_model!` and the `labc` tool get.
pub fn with_compiler_stack<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
    std::thread::Builder::new()
        .stack_size(8 << 20)
        .spawn(f)
        .expect("a thread")
        .join()
        .unwrap_or_else(|e| std::panic::resume_unwind(e))
}

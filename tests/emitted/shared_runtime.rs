//! One compiled copy of each distinct runtime text, for the build scripts of the crates that
//! compile emitted files by the hundred.
//!
//! Every file `labc emit` writes ends with the same `pub mod labc_rt { … }` for its platform, so
//! compiling it once per file only repeats the same work (it was four fifths of these crates'
//! compile time). [`Runtimes::split`] writes a file's own part (the model and its controller)
//! with `pub use crate::<shared>::labc_rt;` in place of its runtime, and keeps each distinct
//! runtime text, with the file's inner attributes, once: [`Runtimes::declarations`] declares
//! them. The part written is the file's text up to its runtime, unchanged, and the runtime it is
//! compiled against is byte for byte the one the file carries, so each file still compiles as it
//! was emitted.

use std::fmt::Write;
use std::path::Path;

/// The distinct runtimes seen so far: (the file's inner attributes, the runtime's text).
#[derive(Default)]
pub struct Runtimes {
    seen: Vec<(String, String)>,
}

impl Runtimes {
    /// Writes `source` (an emitted file) to `file` with its runtime replaced by a `pub use` of
    /// the shared copy of the same text, named under `root` (the crate path of the module
    /// [`declarations`](Self::declarations) is included in, e.g. `crate`).
    ///
    /// # Panics
    /// When `source` has no `pub mod labc_rt {` at the start of a line: not an emitted file.
    pub fn split(&mut self, source: &str, file: &Path, root: &str) {
        let lines: Vec<&str> = source.split_inclusive('\n').collect();
        let Some(mut start) = lines
            .iter()
            .position(|l| l.starts_with("pub mod labc_rt {"))
        else {
            panic!(
                "{}: no `pub mod labc_rt` in the emitted file",
                file.display()
            );
        };
        // The runtime's own doc comments and attributes come with it.
        while start > 0
            && (lines[start - 1].starts_with("///") || lines[start - 1].starts_with("#["))
        {
            start -= 1;
        }
        let head: String = lines[..start].concat();
        let tail: String = lines[start..].concat();
        let inner: String = lines[..start]
            .iter()
            .filter(|l| l.starts_with("#!["))
            .copied()
            .collect();
        let key = (inner, tail);
        let k = match self.seen.iter().position(|s| *s == key) {
            Some(k) => k,
            None => {
                self.seen.push(key);
                self.seen.len() - 1
            }
        };
        let text = format!("{head}/// This file's runtime, compiled once for every file that carries the same text.\npub use {root}::shared_runtime_{k}::labc_rt;\n");
        std::fs::write(file, text).unwrap();
    }

    /// Writes each distinct runtime into `out` and returns the module declarations to include
    /// where `root` of [`split`](Self::split) points.
    pub fn declarations(&self, out: &Path) -> String {
        let mut decls = String::new();
        for (k, (inner, tail)) in self.seen.iter().enumerate() {
            let file = out.join(format!("shared_runtime_{k}.rs"));
            std::fs::write(&file, format!("{inner}\n{tail}")).unwrap();
            writeln!(
                decls,
                "/// A runtime text the emitted files share.\n#[path = {:?}]\npub mod shared_runtime_{k};",
                file.display().to_string()
            )
            .unwrap();
        }
        decls
    }
}

//! What a scenario writes: its staged output folder, `summary.csv` and the descriptions of
//! designs and motions in its reports.

use super::*;

/// One spectral radius of a design ([`Scenario::design_radii`]).
#[derive(Clone, Debug, PartialEq)]
pub struct DesignRadius {
    /// The steady motion.
    pub motion: labc_codegen::stability::Nominal,
    /// On the model's flow (an Euler design), rather than the design model.
    pub on_flow: bool,
    /// ρ.
    pub spectral_radius: f64,
    /// Where the slowest mode lives ([`labc_codegen::stability::StabilityReport::slowest_in`]).
    pub slowest_in: String,
}

/// `a line at 0.3 m/s` or `a circle of radius 1 at 0.15 m/s`.
pub fn describe_motion(m: &labc_codegen::stability::Nominal) -> String {
    match *m {
        labc_codegen::stability::Nominal::Line { speed, .. } => {
            format!("a line at {}", round_sig(speed))
        }
        labc_codegen::stability::Nominal::Circle { radius, speed } => {
            format!(
                "a circle of radius {} at {}",
                round_sig(radius),
                round_sig(speed)
            )
        }
    }
}

/// `v` rounded to four significant digits, as text.
pub(super) fn round_sig(v: f64) -> String {
    format!("{}", round4(v))
}

/// `v` rounded to four significant digits (0 and non-finite values as they are).
pub(crate) fn round4(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let scale = 10f64.powi(3 - v.abs().log10().floor() as i32);
    (v * scale).round() / scale
}

/// A LABC controller's stability report, or why it could not be analysed.
pub type DesignReport = Result<labc_codegen::stability::StabilityReport, String>;

/// Which table of a file that is valid TOML but not a valid scenario is wrong, and why: a
/// `[[controller]]` (by index and name), a `[[disturbance]]` or the `[reference]`, each read on
/// its own (the whole file's error, with its line, is kept for the rest). The whole file's error cannot say: a table whose `kind` chooses its fields
/// is read as a whole, and its error points at the first one of its kind.
pub(super) fn locate_error(text: &str) -> Option<String> {
    let doc: toml::Table = toml::from_str(text).ok()?;
    let clean = |e: toml::de::Error| e.message().trim_end().to_string();
    if let Some(list) = doc.get("controller").and_then(toml::Value::as_array) {
        for (n, c) in list.iter().enumerate() {
            if let Err(e) = c.clone().try_into::<ControllerSpec>() {
                let name = c
                    .get("name")
                    .and_then(toml::Value::as_str)
                    .map(|s| format!(" ({s})"))
                    .unwrap_or_default();
                return Some(format!("`controller[{n}]`{name}: {}", clean(e)));
            }
        }
    }
    if let Some(list) = doc.get("disturbance").and_then(toml::Value::as_array) {
        for (n, d) in list.iter().enumerate() {
            if let Err(e) = d.clone().try_into::<DisturbanceSpec>() {
                return Some(format!("`disturbance[{n}]`: {}", clean(e)));
            }
        }
    }
    if let Some(r) = doc.get("reference") {
        if let Err(e) = r.clone().try_into::<ReferenceSpec>() {
            return Some(format!("`reference`: {}", clean(e)));
        }
    }
    None
}

/// One file of [`write_folder`]: its name, and what writes its content (a trace is streamed,
/// not copied into memory).
pub type FileWriter<'a> = (
    String,
    Box<dyn Fn(&mut dyn std::io::Write) -> std::io::Result<()> + 'a>,
);

/// Writes `files` (name, what writes the content) into the folder `out`, all or nothing
/// ([`Staging`]).
///
/// # Errors
/// [`WriteError`]: `out` exists and is not a folder, or an I/O error.
pub fn write_folder(out: &Path, files: &[FileWriter<'_>]) -> Result<(), WriteError> {
    let mut stage = Staging::new(out)?;
    for (name, write) in files {
        stage.add(name, |w| write(w))?;
    }
    stage.commit()
}

/// Files on their way into the folder `out`, all or nothing: they are written into a staging
/// folder beside `out`, then moved into place by [`Staging::commit`] (the staging folder becomes
/// `out` when there is none); dropped without a commit, nothing of them is left. An error names
/// `out` or the file, never the staging folder.
pub struct Staging {
    out: PathBuf,
    stage: PathBuf,
    names: Vec<String>,
}

impl Staging {
    /// An empty staging folder for `out`.
    ///
    /// # Errors
    /// [`WriteError`]: `out` exists and is not a folder, or an I/O error.
    pub fn new(out: &Path) -> Result<Self, WriteError> {
        if out.exists() && !out.is_dir() {
            return Err(WriteError::new(out, "exists and is not a folder"));
        }
        let parent = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent)
            .map_err(|e| WriteError::new(&parent, format!("cannot create the folder: {e}")))?;
        let leaf = out
            .file_name()
            .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
        let stage = parent.join(format!(".{leaf}.labc-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&stage);
        std::fs::create_dir(&stage)
            .map_err(|e| WriteError::new(out, format!("cannot write: {e}")))?;
        Ok(Staging {
            out: out.to_path_buf(),
            stage,
            names: Vec::new(),
        })
    }

    /// Writes file `name` of the folder through `write`.
    ///
    /// # Errors
    /// [`WriteError`] for an I/O error, naming the file in `out`.
    pub fn add(
        &mut self,
        name: &str,
        write: impl FnOnce(&mut dyn std::io::Write) -> std::io::Result<()>,
    ) -> Result<(), WriteError> {
        let fail =
            |e: std::io::Error| WriteError::new(&self.out.join(name), format!("cannot write: {e}"));
        let mut file = std::fs::File::create(self.stage.join(name)).map_err(fail)?;
        write(&mut file).map_err(fail)?;
        self.names.push(name.to_string());
        Ok(())
    }

    /// Moves every file into `out`: checked first that each can go there, so that a blocked
    /// path replaces nothing.
    ///
    /// # Errors
    /// [`WriteError`]: a target that is a folder, or an I/O error.
    pub fn commit(self) -> Result<(), WriteError> {
        let out = &self.out;
        if !out.exists() && std::fs::rename(&self.stage, out).is_ok() {
            return Ok(());
        }
        std::fs::create_dir_all(out)
            .map_err(|e| WriteError::new(out, format!("cannot create: {e}")))?;
        for name in &self.names {
            let target = out.join(name);
            if target.is_dir() {
                return Err(WriteError::new(
                    &target,
                    "is a folder, where a file is to be written",
                ));
            }
        }
        for name in &self.names {
            std::fs::rename(self.stage.join(name), out.join(name))
                .map_err(|e| WriteError::new(&out.join(name), format!("cannot write: {e}")))?;
        }
        Ok(())
    }
}

/// A file or folder of a report could not be written: its path (never the staging folder's) and
/// what went wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WriteError {
    /// The file or folder.
    pub path: PathBuf,
    /// What went wrong.
    pub message: String,
}

impl WriteError {
    pub(crate) fn new(path: &Path, message: impl Into<String>) -> Self {
        WriteError {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// Writes `bytes` to `path` through a temporary file renamed over it
/// ([`labc_core::csv_io::write_atomic`]), failing with a [`WriteError`] on that path.
pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    labc_core::csv_io::write_atomic(path, bytes).map_err(|e| {
        // The runtime's message starts with the path: the write error names it once.
        let shown = format!("{}: ", path.display());
        WriteError::new(path, e.0.strip_prefix(&shown).unwrap_or(&e.0))
    })
}

impl std::fmt::Display for WriteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.message)
    }
}

impl std::error::Error for WriteError {}

impl Drop for Staging {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.stage);
    }
}

/// `summary.csv`: one row per controller.
pub fn summary_csv(results: &[RunResult]) -> String {
    let mut header = vec![
        "controller".to_string(),
        "cost".into(),
        "cost_after_settle".into(),
    ];
    if let Some(r) = results.first() {
        for n in &r.trace.tracked_names {
            header.push(format!("iae_{n}"));
        }
        for n in &r.trace.tracked_names {
            header.push(format!("ise_{n}"));
        }
    }
    header.extend(
        [
            "max_error",
            "effort",
            "saturated_fraction",
            "saturated_after_settle",
            "chatter",
            "clamped_fraction",
            "max_violation",
            "mean_step_us",
        ]
        .map(String::from),
    );
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(&header).expect("memory");
    for r in results {
        let m = &r.metrics;
        let mut row = vec![
            r.name.clone(),
            format!("{:?}", m.cost),
            format!("{:?}", m.cost_after_settle),
        ];
        row.extend(m.iae.iter().chain(&m.ise).map(|v| format!("{v:?}")));
        row.extend(
            [
                m.max_error,
                m.effort,
                m.saturated_fraction,
                m.saturated_after_settle,
                m.chatter,
                m.clamped_fraction,
                r.max_violation,
                m.mean_step_seconds * 1e6,
            ]
            .map(|v| format!("{v:?}")),
        );
        w.write_record(&row).expect("memory");
    }
    String::from_utf8(w.into_inner().expect("memory")).expect("utf-8")
}

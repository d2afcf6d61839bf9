//! CSV tables: a header of column names and rows of numbers, written atomically. Reading and
//! writing CSV needs the `csv` feature; the table itself does not.

use std::fmt;
use std::path::Path;

/// A numeric table with named columns.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// Column names.
    pub columns: Vec<String>,
    /// Rows, each as long as `columns`.
    pub rows: Vec<Vec<f64>>,
}

/// A table could not be read or written.
#[derive(Debug)]
pub struct CsvError(pub String);

impl fmt::Display for CsvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CsvError {}

#[cfg(feature = "csv")]
impl Table {
    /// The CSV text (shortest round-trip representation of each number).
    pub fn to_csv_string(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(&self.columns).expect("writing to memory");
        for row in &self.rows {
            w.write_record(row.iter().map(|v| format!("{v:?}")))
                .expect("writing to memory");
        }
        String::from_utf8(w.into_inner().expect("writing to memory")).expect("CSV is UTF-8")
    }

    /// Parses CSV text with a header row.
    ///
    /// # Errors
    /// A cell that is not a number, or a row of the wrong width; the message names row and column.
    pub fn from_csv_str(text: &str) -> Result<Self, CsvError> {
        let mut r = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let columns: Vec<String> = r
            .headers()
            .map_err(|e| CsvError(e.to_string()))?
            .iter()
            .map(str::to_string)
            .collect();
        let mut rows = Vec::new();
        for (i, rec) in r.records().enumerate() {
            let rec = rec.map_err(|e| CsvError(e.to_string()))?;
            let row: Result<Vec<f64>, CsvError> = rec
                .iter()
                .enumerate()
                .map(|(j, cell)| {
                    cell.parse().map_err(|_| {
                        CsvError(format!(
                            "row {}, column `{}`: `{cell}` is not a number",
                            i + 2,
                            columns[j]
                        ))
                    })
                })
                .collect();
            rows.push(row?);
        }
        Ok(Table { columns, rows })
    }

    /// Writes the table to `path` through a temporary file in the same folder, so that a
    /// failure never leaves a half-written file.
    ///
    /// # Errors
    /// Any I/O error, with the path.
    pub fn write(&self, path: &Path) -> Result<(), CsvError> {
        write_atomic(path, self.to_csv_string().as_bytes())
    }
}

/// The temporary file beside `path` that [`write_atomic`] and [`rewrite`] write first.
fn temp_sibling(path: &Path) -> Result<std::path::PathBuf, CsvError> {
    let name = path
        .file_name()
        .ok_or_else(|| CsvError(format!("{}: not a file path", path.display())))?;
    Ok(path.with_file_name(format!(
        ".{}.{}.tmp-labc",
        name.to_string_lossy(),
        std::process::id()
    )))
}

/// Writes bytes to `path` via a temporary sibling file and a rename: a reader sees the old file
/// or the new one, never a part.
///
/// # Errors
/// Any I/O error, with `path` (not the temporary file's).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CsvError> {
    let shown = path.display();
    let tmp = temp_sibling(path)?;
    std::fs::write(&tmp, bytes).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        CsvError(format!("{shown}: cannot write: {e}"))
    })?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        CsvError(format!("{shown}: cannot write: {e}"))
    })
}

/// Replaces the content of an existing file the user owns, keeping what makes it that file: a
/// symbolic link is written through (the link stays a link), a file with several hard links is
/// rewritten in place (the links stay one file), and otherwise a temporary sibling takes the
/// file's permissions (and, where allowed, its owner) before it is renamed over it. A read-only
/// file is refused, not replaced.
///
/// # Errors
/// A file that does not exist or is read-only, or any I/O error, with `path`.
pub fn rewrite(path: &Path, bytes: &[u8]) -> Result<(), CsvError> {
    let shown = path.display();
    let target = std::fs::canonicalize(path)
        .map_err(|e| CsvError(format!("{shown}: cannot rewrite: {e}")))?;
    let meta = std::fs::metadata(&target)
        .map_err(|e| CsvError(format!("{shown}: cannot rewrite: {e}")))?;
    if !meta.is_file() {
        return Err(CsvError(format!("{shown}: not a regular file")));
    }
    if meta.permissions().readonly() {
        return Err(CsvError(format!(
            "{shown}: the file is read-only; it is left as it is (write the result elsewhere, or make it writable)"
        )));
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if meta.nlink() > 1 {
            // Renaming would split the links: write into the file itself.
            return std::fs::write(&target, bytes)
                .map_err(|e| CsvError(format!("{shown}: cannot write: {e}")));
        }
    }
    let tmp = temp_sibling(&target)?;
    let fail = |e: std::io::Error| {
        let _ = std::fs::remove_file(&tmp);
        CsvError(format!("{shown}: cannot write: {e}"))
    };
    std::fs::write(&tmp, bytes).map_err(fail)?;
    std::fs::set_permissions(&tmp, meta.permissions()).map_err(fail)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        // Only root may give a file away; an ordinary user's file is theirs already.
        let _ = std::os::unix::fs::chown(&tmp, Some(meta.uid()), Some(meta.gid()));
    }
    std::fs::rename(&tmp, &target).map_err(fail)
}

#[cfg(all(test, feature = "csv"))]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_exact() {
        let t = Table {
            columns: vec!["t".into(), "x".into(), "x_ref".into()],
            rows: vec![
                vec![0.0, 0.1 + 0.2, -1e-300],
                vec![0.1, std::f64::consts::PI, 12345.678901234567],
            ],
        };
        let back = Table::from_csv_str(&t.to_csv_string()).unwrap();
        assert_eq!(back, t);
        let dir = std::env::temp_dir().join(format!("labc-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.csv");
        t.write(&p).unwrap();
        assert_eq!(
            Table::from_csv_str(&std::fs::read_to_string(&p).unwrap()).unwrap(),
            t
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_cells_are_reported() {
        let e = Table::from_csv_str("t,x\n0,1\n0.1,abc\n").unwrap_err();
        assert!(e.0.contains("row 3") && e.0.contains("`x`"), "{e}");
    }
}

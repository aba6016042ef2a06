//! The JSON run summary.

use super::OutputError;
use serde::Serialize;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Writes `value` as pretty-printed JSON (with a final newline) to `path`, creating the parent
/// directory if needed.
///
/// Non-finite floats are written as `null` (serde_json's behaviour).
pub fn write_summary_json(path: &Path, value: &impl Serialize) -> Result<(), OutputError> {
    let io_err = |source| OutputError::Io { path: path.to_path_buf(), source };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| OutputError::Io { path: dir.to_path_buf(), source })?;
    }
    let mut w = BufWriter::new(super::writer::create_replacing(path).map_err(io_err)?);
    serde_json::to_writer_pretty(&mut w, value)
        .map_err(|source| OutputError::Json { path: path.to_path_buf(), source })?;
    w.write_all(b"\n").map_err(io_err)?;
    w.flush().map_err(io_err)
}

/// The end of the run that wrote `solution`, from the `summary.json` beside it (when that
/// summary lists the solution's file name), as (time, what).
pub fn run_end_beside(solution: &Path) -> Option<(f64, String)> {
    let summary = solution.with_file_name(super::SUMMARY_FILE_NAME);
    let name = solution.file_name()?.to_str()?;
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary).ok()?).ok()?;
    let lists_it = v.get("output_files")?.as_array()?.iter().any(|f| f.as_str() == Some(name));
    let end = v.get("time_span_s")?.get(1)?.as_f64()?;
    lists_it.then(|| (crate::evaluation::sow(end), format!("the run ({})", summary.display())))
}

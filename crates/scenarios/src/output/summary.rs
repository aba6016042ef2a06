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

//! Numeric tables between files and Python: a run's `solution.csv` read into columns (the
//! numbers exactly as written: `str::parse::<f64>` is correctly rounded, so the columns equal
//! the file's text to the last digit), and in-memory arrays written as whitespace-separated
//! text for the readers (Rust's shortest round-trip formatting: every `f64` reads back
//! bit-identical).

use std::fmt::Write as _;
use std::path::Path;

/// A table of named `f64` columns (an empty CSV cell is NaN).
pub struct Columns {
    /// Column names, from the header.
    pub names: Vec<String>,
    /// One vector per column, all of the same length.
    pub values: Vec<Vec<f64>>,
}

/// Reads a CSV file with a header line into columns. A cell that is not a number is an error
/// naming the file, the line and the column.
pub fn read_csv(path: &Path) -> Result<Columns, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let mut lines = text.lines();
    let header = lines.next().ok_or_else(|| format!("{}: empty file (no header)", path.display()))?;
    let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
    let rows_hint = text.len() / header.len().max(1);
    let mut values: Vec<Vec<f64>> = names.iter().map(|_| Vec::with_capacity(rows_hint)).collect();
    for (i, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let mut cells = line.split(',');
        for (k, col) in values.iter_mut().enumerate() {
            let cell = cells.next().ok_or_else(|| {
                format!(
                    "{}:{}: {}: missing value ({} columns in the header)",
                    path.display(),
                    i + 2,
                    names[k],
                    names.len()
                )
            })?;
            let cell = cell.trim();
            let v = if cell.is_empty() {
                f64::NAN
            } else {
                cell.parse::<f64>().map_err(|_| {
                    format!("{}:{}: {}: {cell:?} is not a number", path.display(), i + 2, names[k])
                })?
            };
            col.push(v);
        }
    }
    Ok(Columns { names, values })
}

/// Writes a row-major `rows × cols` table as text, one row a line, values separated by one
/// space, each in Rust's shortest round-trip form.
pub fn write_text(path: &Path, data: &[f64], cols: usize) -> Result<(), String> {
    if cols == 0 || !data.len().is_multiple_of(cols) {
        return Err(format!("{}: {} values do not make rows of {cols} columns", path.display(), data.len()));
    }
    let mut out = String::with_capacity(data.len() * 14);
    for row in data.chunks_exact(cols) {
        for (k, v) in row.iter().enumerate() {
            if k > 0 {
                out.push(' ');
            }
            // Writing into a String cannot fail.
            let _ = write!(out, "{v}");
        }
        out.push('\n');
    }
    std::fs::write(path, out).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// The bytes of an `f64` slice in native order (what `numpy.frombuffer` reads).
pub fn as_bytes(v: &[f64]) -> &[u8] {
    // SAFETY: f64 has no padding and every byte pattern is a valid u8; the length is exact.
    unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<u8>(), std::mem::size_of_val(v)) }
}

/// `f64` values from native-order bytes (what `ndarray.tobytes()` gives for float64).
pub fn from_bytes(b: &[u8]) -> Result<Vec<f64>, String> {
    if !b.len().is_multiple_of(8) {
        return Err(format!("{} bytes is not a whole number of float64 values", b.len()));
    }
    Ok(b.chunks_exact(8)
        .map(|c| f64::from_ne_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
        .collect())
}

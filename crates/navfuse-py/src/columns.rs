//! Numeric tables between files, memory and Python: a run's `solution.csv` read into columns
//! ([`scenarios::output::SolutionTable`]: the numbers exactly as written, `str::parse::<f64>`
//! being correctly rounded), a text file of numbers read as the pipeline's readers read it,
//! and float64 bytes to and from numpy.

use nav_formats::readers::text::LineReader;
use nav_formats::readers::TextOptions;
use scenarios::output::SolutionTable;
use std::path::Path;

/// Reads a text file of numbers (white space or commas, `#` comments and blank lines skipped)
/// with the pipeline's tokenizer and number parser ([`LineReader`]: correctly rounded, NaN and
/// infinities rejected) into its values row after row and its number of columns (0 for a file
/// without data). A line with another number of columns than the first, or a value that is not
/// a number, is an error naming the file, the line and the column.
pub fn read_text_table(path: &Path) -> Result<(Vec<f64>, usize), String> {
    let mut r = LineReader::open(path, TextOptions::default()).map_err(|e| e.to_string())?;
    let mut values = Vec::new();
    let mut names: Vec<String> = Vec::new();
    while r.next_record().map_err(|e| e.to_string())? {
        if names.is_empty() {
            names = (0..r.len()).map(|i| format!("column {i}")).collect();
        }
        if r.len() != names.len() {
            return Err(r
                .error(format!("{} columns, the first data line has {}", r.len(), names.len()))
                .to_string());
        }
        for (i, name) in names.iter().enumerate() {
            values.push(r.f64(i, name).map_err(|e| e.to_string())?);
        }
    }
    Ok((values, names.len()))
}

/// Reads a CSV file with a header line into columns. A cell that is not a number is an error
/// naming the file, the line and the column.
pub fn read_csv(path: &Path) -> Result<SolutionTable, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    SolutionTable::from_csv(&path.display().to_string(), &text)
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

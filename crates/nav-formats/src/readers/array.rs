//! In-memory tables read as data files (the Python package's `run_arrays`): a row-major `f64`
//! table holding the rows and columns its file would hold, handed to the readers as text, one
//! row a line, formatted lazily (a block of rows at a time) in Rust's shortest round-trip form.
//! `str::parse::<f64>` reads that form back bit-identical, so a table gives exactly the
//! records of a file holding the same numbers, through the same checks (finite values, time
//! order, column count, units) and the same messages — naming the table and its 0-based row
//! instead of a file and line: `imu array row 11: column 'gyro_x': not a finite number: "NaN"`.
//!
//! ```
//! use nav_formats::readers::array::ArrayTable;
//! use std::io::Read;
//! let t = ArrayTable::new("imu", vec![0.0, 0.5, 1.0, 1.5], 2).unwrap();
//! let mut text = String::new();
//! t.text(0).read_to_string(&mut text).unwrap();
//! assert_eq!(text, "0 0.5\n1 1.5\n");
//! assert_eq!(t.reader_name().display().to_string(), "<imu array>");
//! ```

use std::fmt::Write as _;
use std::io::{BufRead, Read};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Rows formatted per refill of [`ArrayText`]'s buffer.
const ROWS_PER_BLOCK: usize = 512;

/// A named row-major table of `f64` (`rows × cols`), shared cheaply (`Arc`).
#[derive(Debug, Clone)]
pub struct ArrayTable {
    name: String,
    cols: usize,
    data: Arc<[f64]>,
}

impl ArrayTable {
    /// The table `name` (`imu`, `gnss`, …) of `data`, `cols` values a row.
    pub fn new(name: &str, data: impl Into<Arc<[f64]>>, cols: usize) -> Result<Self, String> {
        let data = data.into();
        if cols == 0 || !data.len().is_multiple_of(cols) {
            return Err(format!("{name} array: {} values do not make rows of {cols} columns", data.len()));
        }
        Ok(Self { name: name.to_string(), cols, data })
    }

    /// The table's name (`imu`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Rows.
    pub fn rows(&self) -> usize {
        self.data.len() / self.cols
    }

    /// Values a row.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The name the readers give the table in their messages (`<imu array>`, printed as
    /// `imu array row N`, see [`array_of`]).
    pub fn reader_name(&self) -> PathBuf {
        PathBuf::from(format!("<{} array>", self.name))
    }

    /// The rows from `first_row` as text for a reader (`LineReader::from_reader`).
    pub fn text(&self, first_row: usize) -> ArrayText {
        ArrayText { table: self.clone(), next_row: first_row.min(self.rows()), buf: String::new(), pos: 0 }
    }
}

/// The table an in-memory reader name stands for (`<imu array>` → `imu`), `None` for a file.
pub fn array_of(file: &Path) -> Option<&str> {
    file.to_str()?.strip_prefix('<')?.strip_suffix(" array>")
}

/// The rows of an [`ArrayTable`] as text, one line a row, values separated by one space.
#[derive(Debug)]
pub struct ArrayText {
    table: ArrayTable,
    next_row: usize,
    buf: String,
    pos: usize,
}

impl ArrayText {
    /// Formats the next block of rows into the (empty) buffer.
    fn refill(&mut self) {
        self.buf.clear();
        self.pos = 0;
        let end = (self.next_row + ROWS_PER_BLOCK).min(self.table.rows());
        let cols = self.table.cols;
        for row in self.table.data[self.next_row * cols..end * cols].chunks_exact(cols) {
            for (k, v) in row.iter().enumerate() {
                if k > 0 {
                    self.buf.push(' ');
                }
                // Writing into a String cannot fail.
                let _ = write!(self.buf, "{v}");
            }
            self.buf.push('\n');
        }
        self.next_row = end;
    }
}

impl Read for ArrayText {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        let n = {
            let avail = self.fill_buf()?;
            let n = avail.len().min(out.len());
            out[..n].copy_from_slice(&avail[..n]);
            n
        };
        self.consume(n);
        Ok(n)
    }
}

impl BufRead for ArrayText {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        if self.pos >= self.buf.len() && self.next_row < self.table.rows() {
            self.refill();
        }
        Ok(&self.buf.as_bytes()[self.pos.min(self.buf.len())..])
    }

    fn consume(&mut self, amt: usize) {
        self.pos += amt;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_text_reads_back_bit_identical_across_blocks() {
        let cols = 3;
        let data: Vec<f64> = (0..(ROWS_PER_BLOCK * 2 + 7) * cols)
            .map(|i| (i as f64).sqrt() * 1e-3 + f64::from(u8::try_from(i % 200).unwrap_or(0)) * 1e7)
            .collect();
        let t = ArrayTable::new("gnss", data.clone(), cols).unwrap();
        let mut text = String::new();
        t.text(0).read_to_string(&mut text).unwrap();
        let back: Vec<f64> = text.split_ascii_whitespace().map(|s| s.parse().unwrap()).collect();
        assert_eq!(back.len(), data.len());
        assert!(back.iter().zip(&data).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert_eq!(text.lines().count(), t.rows());
        // From a later row.
        let mut tail = String::new();
        t.text(t.rows() - 2).read_to_string(&mut tail).unwrap();
        assert_eq!(tail.lines().count(), 2);
        assert!(ArrayTable::new("imu", vec![1.0; 5], 2).unwrap_err().contains("imu array"));
        assert_eq!(array_of(&t.reader_name()), Some("gnss"));
        assert_eq!(array_of(Path::new("data/imu.txt")), None);
    }
}

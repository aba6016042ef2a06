//! Errors and warnings of the data readers.
//!
//! Both carry the file, the 1-based line and the column name when they are known, so that a
//! message points at the exact place in the data:
//! `data/imu.txt:1234: column 'gyro_x': not a number: "abc"`.

use std::fmt;
use std::path::{Path, PathBuf};

/// Writes `file[:line][: column 'field']: message` (`name array[ row N]` for an in-memory table,
/// [`super::array`]).
fn write_located(
    f: &mut fmt::Formatter<'_>,
    file: &Path,
    line: Option<usize>,
    field: Option<&str>,
    message: &str,
) -> fmt::Result {
    match super::array::array_of(file) {
        // An in-memory table: its 0-based row (its text has one line a row, no header).
        Some(array) => {
            write!(f, "{array} array")?;
            if let Some(line) = line {
                write!(f, " row {}", line.saturating_sub(1))?;
            }
        }
        None => {
            write!(f, "{}", file.display())?;
            if let Some(line) = line {
                write!(f, ":{line}")?;
            }
        }
    }
    if let Some(field) = field {
        write!(f, ": column '{field}'")?;
    }
    write!(f, ": {message}")
}

/// `Display` (`file:line: column 'field': message`) and the `file`, `line` and `field`
/// constructors shared by [`ReadError`] and [`ReadWarning`].
macro_rules! located {
    ($t:ident, $what:literal) => {
        impl fmt::Display for $t {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write_located(f, &self.file, self.line, self.field.as_deref(), &self.message)
            }
        }

        impl $t {
            #[doc = concat!($what, " about the whole file.")]
            pub fn file(file: &Path, message: impl Into<String>) -> Self {
                Self { file: file.to_path_buf(), line: None, field: None, message: message.into() }
            }

            #[doc = concat!($what, " about one line (the first concerned).")]
            pub fn line(file: &Path, line: usize, message: impl Into<String>) -> Self {
                Self { file: file.to_path_buf(), line: Some(line), field: None, message: message.into() }
            }

            #[doc = concat!($what, " about one value (line and column).")]
            pub fn field(file: &Path, line: usize, field: &str, message: impl Into<String>) -> Self {
                Self {
                    file: file.to_path_buf(),
                    line: Some(line),
                    field: Some(field.to_string()),
                    message: message.into(),
                }
            }
        }
    };
}

/// A data file could not be read: I/O failure, malformed line, bad value, bad time order.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ReadError {
    /// The file being read (as given by the caller).
    pub file: PathBuf,
    /// 1-based line number, when the error belongs to a line.
    pub line: Option<usize>,
    /// Column name, when the error belongs to one value.
    pub field: Option<String>,
    /// What is wrong.
    pub message: String,
}

located!(ReadError, "An error");

impl ReadError {
    /// An I/O error, with the line where it happened if known.
    pub fn io(file: &Path, line: Option<usize>, err: &std::io::Error) -> Self {
        Self { file: file.to_path_buf(), line, field: None, message: format!("I/O error: {err}") }
    }
}

/// Something suspicious but recoverable that a loader did about a file (e.g. zero standard
/// deviations replaced by the floor). Loaders report one warning per kind and file, with a
/// count and the first line concerned, never one per line.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadWarning {
    /// The file concerned.
    pub file: PathBuf,
    /// First line concerned (1-based), if any.
    pub line: Option<usize>,
    /// Column name, if any.
    pub field: Option<String>,
    /// What happened (with the count of lines concerned).
    pub message: String,
}

located!(ReadWarning, "A warning");

/// Counts occurrences of one kind of problem and turns them into a single [`ReadWarning`].
#[derive(Debug, Clone, Default)]
pub(crate) struct WarningCounter {
    count: usize,
    first_line: Option<usize>,
}

impl WarningCounter {
    /// Record one occurrence at `line`.
    pub(crate) fn hit(&mut self, line: usize) {
        if self.count == 0 {
            self.first_line = Some(line);
        }
        self.count += 1;
    }

    /// Push a warning `"{count} {what} (first at line N)"` if there was any occurrence.
    pub(crate) fn flush(&self, file: &Path, field: Option<&str>, what: &str, out: &mut Vec<ReadWarning>) {
        if self.count == 0 {
            return;
        }
        let message = format!("{} {what}", self.count);
        out.push(ReadWarning {
            file: file.to_path_buf(),
            line: self.first_line,
            field: field.map(str::to_string),
            message,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readers_error_display() {
        let e = ReadError::field(Path::new("data/imu.txt"), 1234, "gyro_x", "not a number: \"abc\"");
        assert_eq!(e.to_string(), "data/imu.txt:1234: column 'gyro_x': not a number: \"abc\"");
        let e = ReadError::line(Path::new("a.txt"), 3, "too few columns");
        assert_eq!(e.to_string(), "a.txt:3: too few columns");
        let e = ReadError::file(Path::new("a.txt"), "empty");
        assert_eq!(e.to_string(), "a.txt: empty");
    }

    #[test]
    fn readers_warning_counter() {
        let mut c = WarningCounter::default();
        let mut out = Vec::new();
        c.flush(Path::new("x"), None, "things", &mut out);
        assert!(out.is_empty());
        c.hit(7);
        c.hit(9);
        c.flush(Path::new("x"), Some("sdn"), "zero values replaced", &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].line, Some(7));
        assert_eq!(out[0].to_string(), "x:7: column 'sdn': 2 zero values replaced");
    }
}

//! Shared line tokenizer and number parsing for the text readers.
//!
//! [`LineReader`] reads a text file line by line into one reused buffer and splits each data
//! line into token spans (also reused), so that streaming a file of millions of lines does not
//! allocate per line. It skips the first `header_lines` physical lines, blank lines and
//! comment lines (after leading white space, starting with the comment prefix), tolerates CRLF
//! line endings, and splits on white space or on commas. With [`Delimiter::Auto`] the choice is
//! made once per file from the first data line: comma if it contains one, white space
//! otherwise.
//!
//! Numbers are parsed by a fast path for plain decimals (Clinger's: exact integer, one
//! division by an exact power of ten, the same bits as `str::parse`) and by
//! `str::parse::<f64>` otherwise; NaN and infinities are rejected.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::error::ReadError;

/// Column separator of a text file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Delimiter {
    /// Runs of spaces and tabs.
    Whitespace,
    /// Commas (white space around the fields is trimmed).
    Comma,
    /// Comma if the first data line has one, white space otherwise.
    #[default]
    Auto,
}

/// How to split a text file into records.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TextOptions {
    /// Column separator.
    pub delimiter: Delimiter,
    /// Lines starting with this (after leading white space) are skipped; empty: no comments.
    pub comment_prefix: String,
    /// Number of physical lines skipped at the top of the file.
    pub header_lines: usize,
}

impl Default for TextOptions {
    fn default() -> Self {
        Self { delimiter: Delimiter::Auto, comment_prefix: "#".to_string(), header_lines: 0 }
    }
}

/// Streaming tokenizer over a text source; see the module documentation.
pub struct LineReader {
    reader: Box<dyn BufRead>,
    file: PathBuf,
    opts: TextOptions,
    /// Resolved delimiter (`Auto` until the first data line is seen).
    delim: Delimiter,
    line_no: usize,
    buf: String,
    spans: Vec<(usize, usize)>,
    eof: bool,
}

impl std::fmt::Debug for LineReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LineReader").field("file", &self.file).field("line", &self.line_no).finish()
    }
}

impl LineReader {
    /// Open `path` for reading.
    pub fn open(path: &Path, opts: TextOptions) -> Result<Self, ReadError> {
        let f = File::open(path).map_err(|e| ReadError::file(path, format!("cannot open: {e}")))?;
        Ok(Self::from_reader(path, Box::new(BufReader::with_capacity(1 << 16, f)), opts))
    }

    /// Read from any buffered source; `name` is used in messages.
    pub fn from_reader(name: &Path, reader: Box<dyn BufRead>, opts: TextOptions) -> Self {
        let delim = opts.delimiter;
        Self {
            reader,
            file: name.to_path_buf(),
            opts,
            delim,
            line_no: 0,
            buf: String::with_capacity(256),
            spans: Vec::with_capacity(32),
            eof: false,
        }
    }

    /// The file name used in messages.
    pub fn file(&self) -> &Path {
        &self.file
    }

    /// 1-based number of the current line (0 before the first one).
    pub fn line(&self) -> usize {
        self.line_no
    }

    /// Text of the current line, without the line ending.
    pub fn text(&self) -> &str {
        self.buf.trim_end_matches(['\r', '\n'])
    }

    /// Read one physical line into the buffer; `false` at end of file.
    fn read_physical(&mut self) -> Result<bool, ReadError> {
        if self.eof {
            return Ok(false);
        }
        self.buf.clear();
        match self.reader.read_line(&mut self.buf) {
            Ok(0) => {
                self.eof = true;
                Ok(false)
            }
            Ok(_) => {
                self.line_no += 1;
                Ok(true)
            }
            Err(e) => {
                let line = self.line_no + 1;
                if e.kind() == std::io::ErrorKind::InvalidData {
                    Err(ReadError::line(&self.file, line, "not valid UTF-8 text"))
                } else {
                    Err(ReadError::io(&self.file, Some(line), &e))
                }
            }
        }
    }

    /// Read the next physical line without tokenizing or skipping anything (used for format
    /// headers such as RTKLIB's `%` lines). `false` at end of file.
    pub fn next_raw_line(&mut self) -> Result<bool, ReadError> {
        self.spans.clear();
        self.read_physical()
    }

    /// Advance to the next data line and split it; `false` at end of file.
    pub fn next_record(&mut self) -> Result<bool, ReadError> {
        loop {
            self.spans.clear();
            if !self.read_physical()? {
                return Ok(false);
            }
            if self.line_no <= self.opts.header_lines {
                continue;
            }
            let trimmed = self.buf.trim();
            if trimmed.is_empty() {
                continue;
            }
            if !self.opts.comment_prefix.is_empty() && trimmed.starts_with(self.opts.comment_prefix.as_str())
            {
                continue;
            }
            self.tokenize_current();
            return Ok(true);
        }
    }

    /// Split the current buffer into token spans (resolving `Auto` on first use).
    pub fn tokenize_current(&mut self) {
        self.spans.clear();
        let end = self.buf.trim_end_matches(['\r', '\n']).len();
        let line = &self.buf[..end];
        if self.delim == Delimiter::Auto {
            self.delim = if line.contains(',') { Delimiter::Comma } else { Delimiter::Whitespace };
        }
        let base = line.as_ptr() as usize;
        match self.delim {
            Delimiter::Comma => {
                for field in line.split(',') {
                    let t = field.trim();
                    let start = t.as_ptr() as usize - base;
                    self.spans.push((start, start + t.len()));
                }
                // A trailing comma leaves one empty last field: drop it.
                if let Some(&(s, e)) = self.spans.last() {
                    if s == e && self.spans.len() > 1 {
                        self.spans.pop();
                    }
                }
            }
            Delimiter::Whitespace | Delimiter::Auto => {
                for t in line.split_ascii_whitespace() {
                    let start = t.as_ptr() as usize - base;
                    self.spans.push((start, start + t.len()));
                }
            }
        }
    }

    /// Number of tokens on the current line.
    pub fn len(&self) -> usize {
        self.spans.len()
    }

    /// True when the current line has no token.
    pub fn is_empty(&self) -> bool {
        self.spans.is_empty()
    }

    /// Token `i` of the current line (empty string if absent).
    pub fn token(&self, i: usize) -> &str {
        match self.spans.get(i) {
            Some(&(s, e)) => &self.buf[s..e],
            None => "",
        }
    }

    /// Error unless the current line has at least `n` tokens.
    pub fn require_columns(&self, n: usize) -> Result<(), ReadError> {
        if self.spans.len() < n {
            return Err(
                self.error(format!("too few columns: expected at least {n}, found {}", self.spans.len()))
            );
        }
        Ok(())
    }

    /// Parse token `i` as a finite `f64`; `name` is the column name used in errors.
    pub fn f64(&self, i: usize, name: &str) -> Result<f64, ReadError> {
        let Some(&(s, e)) = self.spans.get(i) else {
            return Err(self.field_error(
                name,
                format!("missing (column {i}, 0-based; the line has {} columns)", self.spans.len()),
            ));
        };
        parse_f64(&self.buf[s..e]).map_err(|m| self.field_error(name, m))
    }

    /// An error about the current line.
    pub fn error(&self, message: impl Into<String>) -> ReadError {
        ReadError::line(&self.file, self.line_no, message)
    }

    /// An error about a value of the current line.
    pub fn field_error(&self, field: &str, message: impl Into<String>) -> ReadError {
        ReadError::field(&self.file, self.line_no, field, message)
    }
}

/// Powers of ten that are exact in an f64 (10⁰ … 10²²).
const EXACT_POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18,
    1e19, 1e20, 1e21, 1e22,
];

/// Clinger's fast path for the decimals of sensor logs (`[+-]digits[.digits][e[+-]digits]`,
/// at most 19 significant-or-not digits): with the digits read as an integer m ≤ 2⁵³ and the
/// value m·10^k, |k| ≤ 22, both m and 10^|k| are exact f64s and one IEEE multiplication or
/// division gives the correctly rounded value — the same bits as `str::parse`. Anything else
/// (more digits, larger exponents, other text) returns `None` and goes through `str::parse`.
#[inline]
fn parse_plain_decimal(token: &[u8]) -> Option<f64> {
    let (neg, rest) = match token.split_first() {
        Some((b'-', rest)) => (true, rest),
        Some((b'+', rest)) => (false, rest),
        _ => (false, token),
    };
    let (mut m, mut n_digits, mut decimals, mut point) = (0u64, 0usize, 0i32, false);
    let mut i = 0;
    while let Some(&c) = rest.get(i) {
        if c.is_ascii_digit() {
            if n_digits == 19 {
                return None;
            }
            m = m * 10 + u64::from(c - b'0');
            n_digits += 1;
            decimals += i32::from(point);
        } else if c == b'.' && !point {
            point = true;
        } else {
            break;
        }
        i += 1;
    }
    let mut exp = 0i32;
    if let Some(&c) = rest.get(i) {
        if c != b'e' && c != b'E' {
            return None;
        }
        let e = &rest[i + 1..];
        let (e_neg, e_digits) = match e.split_first() {
            Some((b'-', r)) => (true, r),
            Some((b'+', r)) => (false, r),
            _ => (false, e),
        };
        if e_digits.is_empty() || e_digits.len() > 3 || !e_digits.iter().all(u8::is_ascii_digit) {
            return None;
        }
        exp = e_digits.iter().fold(0, |acc, &d| acc * 10 + i32::from(d - b'0'));
        if e_neg {
            exp = -exp;
        }
    }
    if n_digits == 0 || m > 1 << 53 {
        return None;
    }
    let k = exp - decimals;
    let p = EXACT_POW10.get(k.unsigned_abs() as usize)?;
    // m ≤ 2⁵³: the conversion is exact.
    let v = if k >= 0 { m as f64 * p } else { m as f64 / p };
    Some(if neg { -v } else { v })
}

/// Parse a finite number; the error message quotes the token.
pub fn parse_f64(token: &str) -> Result<f64, String> {
    if token.is_empty() {
        return Err("empty field".to_string());
    }
    if let Some(v) = parse_plain_decimal(token.as_bytes()) {
        return Ok(v);
    }
    match token.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(format!("not a finite number: \"{token}\"")),
        Err(_) => Err(format!("not a number: \"{token}\"")),
    }
}

/// Checks the time order of successive records. `strict`: equal times are an error too
/// (duplicates); the message names both lines and both times.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct TimeOrder {
    prev: Option<(f64, usize)>,
}

impl TimeOrder {
    /// Check `t` (from `line`) against the previous time and remember it.
    pub(crate) fn check(&mut self, file: &Path, line: usize, t: f64) -> Result<(), ReadError> {
        if let Some((tp, lp)) = self.prev {
            if t == tp {
                return Err(ReadError::line(
                    file,
                    line,
                    format!("duplicate time {t} s (same as line {lp}); times must be strictly increasing"),
                ));
            }
            if t < tp {
                return Err(ReadError::line(
                    file,
                    line,
                    format!("time goes backwards: {t} s after {tp} s at line {lp}; times must be strictly increasing"),
                ));
            }
        }
        self.prev = Some((t, line));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reader(text: &str, opts: TextOptions) -> LineReader {
        LineReader::from_reader(Path::new("mem.txt"), Box::new(std::io::Cursor::new(text.to_string())), opts)
    }

    #[test]
    fn readers_text_whitespace_comments_crlf() {
        let mut r = reader("# c\r\n\r\n  1 2\t3\r\n% x\r\n4  5 6", TextOptions::default());
        assert!(r.next_record().unwrap_or(false));
        assert_eq!(r.line(), 3);
        assert_eq!(r.len(), 3);
        assert_eq!(r.token(2), "3");
        assert!(r.next_record().unwrap_or(false));
        assert_eq!(r.line(), 4);
        assert_eq!(r.token(0), "%");
        assert!(r.next_record().unwrap_or(false));
        assert_eq!(r.f64(1, "b").ok(), Some(5.0));
        assert!(!r.next_record().unwrap_or(true));
    }

    #[test]
    fn readers_text_comma_auto_and_header_lines() {
        let opts = TextOptions { header_lines: 1, ..TextOptions::default() };
        let mut r = reader("t,a,b\n1.5, 2 ,3,\n", opts);
        assert!(r.next_record().unwrap_or(false));
        assert_eq!(r.len(), 3);
        assert_eq!(r.token(1), "2");
        assert_eq!(r.f64(0, "t").ok(), Some(1.5));
    }

    #[test]
    fn readers_text_number_errors() {
        let mut r = reader("1 abc nan inf\n", TextOptions::default());
        assert!(r.next_record().unwrap_or(false));
        let e = r.f64(1, "gyro_x").err().map(|e| e.to_string());
        assert_eq!(e.as_deref(), Some("mem.txt:1: column 'gyro_x': not a number: \"abc\""));
        assert!(r.f64(2, "x").is_err());
        assert!(r.f64(3, "x").is_err());
        let e = r.f64(7, "acc_z").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("missing"), "{e}");
        let e = r.require_columns(7).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("expected at least 7, found 4"), "{e}");
    }

    /// The fast path gives the same bits as `str::parse` (and defers to it for anything else).
    #[test]
    fn readers_text_fast_decimals_match_core_parsing() {
        let mut seed = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let fixed = [
            "0",
            "-0",
            "-0.0",
            "+1.5",
            "1.",
            ".5",
            "-.25",
            "9007199254740993",
            "0.1",
            "123456789012345678.9",
            "1e5",
            "12.34.5",
            "-",
            ".",
            "1_0",
            " 1",
            "0x10",
            "inf",
            "1e",
            "1e+",
            "e5",
            ".e1",
            "1.5E-3",
            "-2.849568117745e-6",
            "1e-22",
            "1e22",
            "1e23",
            "5e-324",
            "1e0400",
            "1.0e+2x",
            "4.876565544596e-2",
            "9.9e308",
            "1e-400",
        ];
        let mut tokens: Vec<String> = fixed.iter().map(|s| s.to_string()).collect();
        for _ in 0..100_000 {
            let int = next() % 10u64.pow((next() % 12) as u32 + 1);
            let d = (next() % 20) as usize;
            let frac = next() % 10u64.pow(d.min(19) as u32).max(1);
            let sign = if next() % 2 == 0 { "-" } else { "" };
            let e = match next() % 3 {
                0 => String::new(),
                1 => format!("e{}", (next() % 60) as i64 - 30),
                _ => format!("E+{}", next() % 25),
            };
            tokens.push(if d == 0 {
                format!("{sign}{int}{e}")
            } else {
                format!("{sign}{int}.{frac:0d$}{e}")
            });
        }
        for t in &tokens {
            let core = t.parse::<f64>().ok().filter(|v| v.is_finite());
            let ours = parse_f64(t).ok();
            assert_eq!(ours.map(f64::to_bits), core.map(f64::to_bits), "{t:?}");
        }
    }

    #[test]
    fn readers_text_time_order() {
        let p = Path::new("f");
        let mut o = TimeOrder::default();
        assert!(o.check(p, 1, 1.0).is_ok());
        assert!(o.check(p, 2, 2.0).is_ok());
        let e = o.check(p, 3, 2.0).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("duplicate") && e.contains("line 2"), "{e}");
        let e = o.check(p, 3, 1.5).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("backwards") && e.contains("1.5") && e.contains("line 2"), "{e}");
    }
}

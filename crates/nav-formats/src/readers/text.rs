//! Shared line tokenizer and number parsing for the text readers.
//!
//! [`LineReader`] reads a text file in large blocks into one reused byte buffer and takes each
//! line from there in place (no copy per line), and splits each data line into token spans
//! (also reused), so that streaming a file of millions of lines does not allocate per line.
//! It skips the first `header_lines` physical lines, blank lines and comment lines (after
//! leading white space, starting with the comment prefix), tolerates CRLF line endings and a
//! leading UTF-8 byte-order mark, and splits on white space or on commas. With
//! [`Delimiter::Auto`] the choice is made once per file from the first data line: comma if it
//! contains one, white space otherwise.
//!
//! Each line is checked to be UTF-8 as it is found: the search for its end (eight bytes at a
//! time) also tells whether it is all ASCII, which is valid UTF-8; only a line with other
//! bytes goes through `str::from_utf8`.
//!
//! Numbers are parsed by a fast path for plain decimals (Clinger's: exact integer, one
//! multiplication or division by an exact power of ten, the same bits as `str::parse`; digits
//! read eight at a time) and by `str::parse::<f64>` otherwise; NaN and infinities are
//! rejected. With white space as the delimiter, the fast path runs while the line is split
//! (one pass over its bytes), and [`LineReader::f64`] returns the value it found; there, the
//! common shapes (at most 14 digits, at most 3 exponent digits) are read from a fixed-size
//! window at the token's start with no end bound (`fast_decimal`: the line always ends at a
//! byte that stops a number), the others with the bounded reader.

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

/// Bytes read from the source at a time (the buffer grows for a longer line).
const BLOCK_BYTES: usize = 1 << 16;
/// Initialised bytes kept beyond the buffer's content, so that an 8-byte load, or a
/// [`TOKEN_WINDOW`] taken at any byte of the content, stays in bounds.
const SLACK: usize = 64;
/// Bytes from a token's start that [`fast_decimal`] looks at (as one fixed-size array: no
/// bounds check per load).
const TOKEN_WINDOW: usize = 32;
/// The UTF-8 byte-order mark, skipped at the start of a file.
const UTF8_BOM: &[u8] = b"\xEF\xBB\xBF";
/// One in every byte.
const ONES: u64 = 0x0101_0101_0101_0101;
/// The high bit of every byte.
const HIGHS: u64 = 0x8080_8080_8080_8080;

/// Little-endian load of the 8 bytes `buf[i..i + 8]`.
#[inline(always)]
fn load8(buf: &[u8], i: usize) -> u64 {
    u64::from_le_bytes(buf[i..i + 8].try_into().unwrap())
}

/// The high bit of the first `'\n'` byte of `w`, and possibly of later bytes (a zero-byte
/// test on `w` xor `'\n'`: its lowest set bit is exact, the borrows only go upwards); 0 if
/// there is none.
#[inline(always)]
fn newline_flags(w: u64) -> u64 {
    let x = w ^ (ONES * u64::from(b'\n'));
    x.wrapping_sub(ONES) & !x & HIGHS
}

/// For the 16 bytes of `c`, one bit per byte (bit k for `c[k]`): the bytes that are `'\n'`,
/// and the bytes with their high bit set (not ASCII). SSE2 (part of every x86-64): two
/// byte-wise compares and masks.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn chunk_flags(c: &[u8; 16]) -> (u32, u32) {
    use std::arch::x86_64::{_mm_cmpeq_epi8, _mm_movemask_epi8, _mm_set1_epi8, _mm_set_epi64x};
    let lo = u64::from_le_bytes(c[..8].try_into().unwrap()) as i64;
    let hi = u64::from_le_bytes(c[8..].try_into().unwrap()) as i64;
    // SAFETY: these intrinsics only need SSE2, which every x86-64 target has (they touch no
    // memory).
    unsafe {
        let v = _mm_set_epi64x(hi, lo);
        let nl = _mm_movemask_epi8(_mm_cmpeq_epi8(v, _mm_set1_epi8(b'\n' as i8))) as u32;
        (nl, _mm_movemask_epi8(v) as u32)
    }
}

/// The bytes of `c` that are not ASCII digits, one bit per byte (bit k for `c[k]`), and bit
/// 16 set (so that the trailing zeros count at most 16). SSE2: the bytes minus `'0'` are
/// digits where their unsigned minimum with 9 is themselves.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn non_digit_mask(c: &[u8; 16]) -> u32 {
    use std::arch::x86_64::{
        _mm_cmpeq_epi8, _mm_min_epu8, _mm_movemask_epi8, _mm_set1_epi8, _mm_set_epi64x, _mm_sub_epi8,
    };
    let lo = u64::from_le_bytes(c[..8].try_into().unwrap()) as i64;
    let hi = u64::from_le_bytes(c[8..].try_into().unwrap()) as i64;
    // SAFETY: these intrinsics only need SSE2, which every x86-64 target has (they touch no
    // memory).
    let digits = unsafe {
        let d = _mm_sub_epi8(_mm_set_epi64x(hi, lo), _mm_set1_epi8(b'0' as i8));
        _mm_movemask_epi8(_mm_cmpeq_epi8(_mm_min_epu8(d, _mm_set1_epi8(9)), d)) as u32
    };
    (!digits & 0xFFFF) | 0x1_0000
}

/// [`non_digit_mask`] without SIMD, byte by byte (other targets; tests).
#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
#[inline(always)]
fn non_digit_mask_portable(c: &[u8; 16]) -> u32 {
    let mut m = 0x1_0000u32;
    for (k, &b) in c.iter().enumerate() {
        m |= u32::from(!b.is_ascii_digit()) << k;
    }
    m
}

#[cfg(not(target_arch = "x86_64"))]
use non_digit_mask_portable as non_digit_mask;

/// [`chunk_flags`] without SIMD, byte by byte (other targets; tests).
#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
#[inline(always)]
fn chunk_flags_portable(c: &[u8; 16]) -> (u32, u32) {
    let (mut nl, mut hi) = (0u32, 0u32);
    for (k, &b) in c.iter().enumerate() {
        nl |= u32::from(b == b'\n') << k;
        hi |= u32::from(b >> 7) << k;
    }
    (nl, hi)
}

#[cfg(not(target_arch = "x86_64"))]
use chunk_flags_portable as chunk_flags;

/// White space as `str::split_ascii_whitespace` splits on (`u8::is_ascii_whitespace`).
#[inline(always)]
fn is_split_space(c: u8) -> bool {
    matches!(c, b' ' | b'\t' | b'\n' | b'\x0C' | b'\r')
}

/// The ASCII characters that `str::trim` removes (Unicode `White_Space`): `\t` to `\r`, space.
#[inline(always)]
fn is_trim_space(c: u8) -> bool {
    matches!(c, b'\t'..=b'\r' | b' ')
}

/// Streaming tokenizer over a text source; see the module documentation.
pub struct LineReader {
    reader: Box<dyn BufRead + Send>,
    file: PathBuf,
    opts: TextOptions,
    /// Resolved delimiter (`Auto` until the first data line is seen).
    delim: Delimiter,
    line_no: usize,
    /// Bytes read: `data[pos..filled]` not taken yet, then at least [`SLACK`] bytes.
    data: Vec<u8>,
    pos: usize,
    filled: usize,
    /// The current line is `data[line_start..line_end]` without its line ending (the `'\r'`
    /// and `'\n'` at its end).
    line_start: usize,
    line_end: usize,
    /// The current line is all ASCII.
    ascii: bool,
    /// The source has no more bytes.
    source_done: bool,
    /// Tokens of the current line: span (absolute indices into `data`) and value as found by
    /// the fast path while splitting (NaN if not parsed there).
    spans: Vec<(usize, usize, f64)>,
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
        // Reads of a block or more bypass the BufReader's own buffer.
        Ok(Self::from_reader(path, Box::new(BufReader::with_capacity(1 << 12, f)), opts))
    }

    /// Read from any buffered source; `name` is used in messages.
    pub fn from_reader(name: &Path, reader: Box<dyn BufRead + Send>, opts: TextOptions) -> Self {
        let delim = opts.delimiter;
        Self {
            reader,
            file: name.to_path_buf(),
            opts,
            delim,
            line_no: 0,
            data: vec![0; BLOCK_BYTES + SLACK],
            pos: 0,
            filled: 0,
            line_start: 0,
            line_end: 0,
            ascii: true,
            source_done: false,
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

    /// Bytes of the current line, without the line ending.
    #[inline]
    fn line_bytes(&self) -> &[u8] {
        &self.data[self.line_start..self.line_end]
    }

    /// Text of the current line, without the line ending.
    pub fn text(&self) -> &str {
        // Checked when the line was read.
        std::str::from_utf8(self.line_bytes()).expect("lines are checked to be UTF-8")
    }

    /// Read one physical line (in place in the buffer); `false` at end of file.
    ///
    /// The end of the line is searched for sixteen bytes at a time ([`chunk_flags`]: a mask
    /// of the `'\n'` bytes and one of the non-ASCII bytes), then, near the end of the
    /// content, one word ([`newline_flags`]) and byte by byte; the bytes up to it are checked
    /// on the way to know if the line is ASCII.
    fn read_physical(&mut self) -> Result<bool, ReadError> {
        if self.eof {
            return Ok(false);
        }
        let mut scan = self.pos;
        let mut high = 0u64;
        let mut non_ascii = 0u32;
        let nl_end = loop {
            let data = &self.data[..];
            'words: {
                let mut chunks = data[scan..self.filled].chunks_exact(16);
                for c in chunks.by_ref() {
                    let (nl, hi) = chunk_flags(c.try_into().unwrap());
                    if nl != 0 {
                        let k = nl.trailing_zeros();
                        // Bit k is the first '\n': the bits below it are the line's bytes.
                        non_ascii |= hi & ((1u32 << k) - 1);
                        scan += k as usize;
                        break 'words;
                    }
                    non_ascii |= hi;
                    scan += 16;
                }
                // Fewer than 16 bytes left: at most one word.
                let rest = chunks.remainder();
                if rest.len() >= 8 {
                    let w = load8(rest, 0);
                    let hit = newline_flags(w);
                    if hit != 0 {
                        let bit = hit.trailing_zeros() & !7;
                        high |= w & ((1u64 << bit) - 1);
                        scan += (bit / 8) as usize;
                        break 'words;
                    }
                    high |= w;
                    scan += 8;
                }
            }
            while scan < self.filled && data[scan] != b'\n' {
                high |= u64::from(data[scan]);
                scan += 1;
            }
            if scan < self.filled {
                break scan + 1;
            }
            if self.source_done {
                if self.pos == self.filled {
                    self.eof = true;
                    return Ok(false);
                }
                break self.filled;
            }
            self.refill(&mut scan)?;
        };
        let mut start = self.pos;
        self.pos = nl_end;
        // A UTF-8 byte-order mark (editors on Windows write one) is not part of the text.
        if self.line_no == 0 && self.data[start..nl_end].starts_with(UTF8_BOM) {
            start += UTF8_BOM.len();
        }
        self.ascii = high & HIGHS == 0 && non_ascii == 0;
        if !self.ascii && std::str::from_utf8(&self.data[start..nl_end]).is_err() {
            return Err(ReadError::line(&self.file, self.line_no + 1, "not valid UTF-8 text"));
        }
        let mut end = nl_end;
        while end > start && matches!(self.data[end - 1], b'\r' | b'\n') {
            end -= 1;
        }
        self.line_start = start;
        self.line_end = end;
        self.line_no += 1;
        Ok(true)
    }

    /// Moves the bytes not taken yet to the front of the buffer (`scan` with them), grows the
    /// buffer if they fill it, and reads more; at the end of the source, `source_done`.
    #[cold]
    #[inline(never)]
    fn refill(&mut self, scan: &mut usize) -> Result<(), ReadError> {
        self.data.copy_within(self.pos..self.filled, 0);
        *scan -= self.pos;
        self.filled -= self.pos;
        self.pos = 0;
        if self.data.len() - SLACK - self.filled < BLOCK_BYTES / 2 {
            self.data.resize(2 * self.data.len(), 0);
        }
        let room = self.data.len() - SLACK;
        loop {
            match self.reader.read(&mut self.data[self.filled..room]) {
                Ok(0) => {
                    self.source_done = true;
                    // A last line without a line ending ends at a byte that is not part of a
                    // number (what [`fast_decimal`] relies on), not at a stale byte.
                    self.data[self.filled] = b'\n';
                    return Ok(());
                }
                Ok(n) => {
                    self.filled += n;
                    return Ok(());
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(ReadError::io(&self.file, Some(self.line_no + 1), &e)),
            }
        }
    }

    /// Read the next physical line without tokenizing or skipping anything (used for format
    /// headers such as RTKLIB's `%` lines). `false` at end of file.
    pub fn next_raw_line(&mut self) -> Result<bool, ReadError> {
        self.spans.clear();
        self.read_physical()
    }

    /// True if the current line is blank or a comment (after `str::trim`).
    fn is_blank_or_comment(&self) -> bool {
        let prefix = self.opts.comment_prefix.as_bytes();
        let line = self.line_bytes();
        let trimmed = if self.ascii {
            let s = line.iter().position(|&c| !is_trim_space(c)).unwrap_or(line.len());
            let e = line.iter().rposition(|&c| !is_trim_space(c)).map_or(s, |e| e + 1);
            &line[s..e]
        } else {
            self.text().trim().as_bytes()
        };
        trimmed.is_empty() || (!prefix.is_empty() && trimmed.starts_with(prefix))
    }

    /// Advance to the next data line and split it; `false` at end of file.
    pub fn next_record(&mut self) -> Result<bool, ReadError> {
        loop {
            self.spans.clear();
            if !self.read_physical()? {
                return Ok(false);
            }
            if self.line_no <= self.opts.header_lines || self.is_blank_or_comment() {
                continue;
            }
            self.tokenize_current();
            return Ok(true);
        }
    }

    /// Split the current line into token spans (resolving `Auto` on first use). With white
    /// space as the delimiter, each token is also given to the fast number parser as it is
    /// found (its value kept for [`f64`](Self::f64)).
    pub fn tokenize_current(&mut self) {
        self.spans.clear();
        let (start, end) = (self.line_start, self.line_end);
        if self.delim == Delimiter::Auto {
            self.delim =
                if self.line_bytes().contains(&b',') { Delimiter::Comma } else { Delimiter::Whitespace };
        }
        match self.delim {
            Delimiter::Comma => {
                let line = &self.data[start..end];
                let mut s = 0;
                for field in line.split(|&c| c == b',') {
                    // `str::trim` on the field: white space by Unicode's definition.
                    let (ts, te) = if self.ascii {
                        let a = field.iter().position(|&c| !is_trim_space(c)).unwrap_or(field.len());
                        let b = field.iter().rposition(|&c| !is_trim_space(c)).map_or(a, |b| b + 1);
                        (a, b)
                    } else {
                        let f = std::str::from_utf8(field).expect("lines are checked to be UTF-8");
                        let t = f.trim_start();
                        let a = f.len() - t.len();
                        (a, a + t.trim_end().len())
                    };
                    self.spans.push((start + s + ts, start + s + te, f64::NAN));
                    s += field.len() + 1;
                }
                // A trailing comma leaves one empty last field: drop it.
                if let Some(&(s, e, _)) = self.spans.last() {
                    if s == e && self.spans.len() > 1 {
                        self.spans.pop();
                    }
                }
            }
            Delimiter::Whitespace | Delimiter::Auto => {
                // Filled in a local vector (its length kept in a register), put back after.
                let mut spans = std::mem::take(&mut self.spans);
                let data = &self.data[..];
                // Bounded by the line: `line.get(i)` is also the test `i < end`.
                let line = &data[..end];
                let space_at = |i: usize| line.get(i).is_some_and(|&c| is_split_space(c));
                let mut i = start;
                while space_at(i) {
                    i += 1;
                }
                while i < end {
                    let t = i;
                    let mut value = f64::NAN;
                    // `t < end ≤ filled`: the window is within the content and its slack.
                    let w: &[u8; TOKEN_WINDOW] = data[t..t + TOKEN_WINDOW].try_into().unwrap();
                    match fast_decimal(w) {
                        // The byte at `end` is a line ending (`'\r'` or `'\n'`), so a number
                        // read by `fast_decimal` stops at or before it, and white space there
                        // also covers the line's end; the number's length is below the window.
                        Some((v, n)) if is_split_space(w[n % TOKEN_WINDOW]) => {
                            spans.push((t, t + n, v));
                            // The byte after the number is white space (or the line's end).
                            i = t + n + 1;
                            while space_at(i) {
                                i += 1;
                            }
                            continue;
                        }
                        _ => match plain_decimal_prefix(data, t, end) {
                            Some((v, stop)) if stop == end || is_split_space(data[stop]) => {
                                value = v;
                                i = stop;
                            }
                            _ => {
                                while i < end && !is_split_space(data[i]) {
                                    i += 1;
                                }
                            }
                        },
                    }
                    spans.push((t, i, value));
                    while space_at(i) {
                        i += 1;
                    }
                }
                self.spans = spans;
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
            // Tokens end at ASCII bytes of a line checked to be UTF-8.
            Some(&(s, e, _)) => std::str::from_utf8(&self.data[s..e]).expect("lines are checked to be UTF-8"),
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
    #[inline]
    pub fn f64(&self, i: usize, name: &str) -> Result<f64, ReadError> {
        match self.spans.get(i) {
            Some(&(_, _, v)) if !v.is_nan() => Ok(v),
            _ => self.f64_slow(i, name),
        }
    }

    /// [`f64`](Self::f64) for a token the fast path did not parse while splitting.
    #[cold]
    #[inline(never)]
    fn f64_slow(&self, i: usize, name: &str) -> Result<f64, ReadError> {
        if i >= self.spans.len() {
            return Err(self.field_error(
                name,
                format!("missing (column {i}, 0-based; the line has {} columns)", self.spans.len()),
            ));
        }
        parse_f64(self.token(i)).map_err(|m| self.field_error(name, m))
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

/// 10⁰ … 10⁸ as integers.
const POW10_U64: [u64; 9] = [1, 10, 100, 1_000, 10_000, 100_000, 1_000_000, 10_000_000, 100_000_000];

/// The 8 bytes from `buf[i]` on xor `'0'` (digits become their values 0 to 9, any other byte
/// more than 9): a little-endian load, or a copy padded with spaces where fewer than 8 bytes
/// are left.
#[inline(always)]
fn digit_word(buf: &[u8], i: usize) -> u64 {
    let w = if i + 8 <= buf.len() {
        load8(buf, i)
    } else {
        let mut b = [b' '; 8];
        b[..buf.len() - i].copy_from_slice(&buf[i..]);
        u64::from_le_bytes(b)
    };
    w ^ (ONES * u64::from(b'0'))
}

/// Number of leading digits (0 to 8) of a [`digit_word`]: a byte above 9 has its high bit set
/// or its low 7 bits plus `0x76` reach the high bit (no carry out of a byte); the lowest such
/// flag ends the digits.
#[inline(always)]
fn leading_digits(x: u64) -> usize {
    let non_digit = (((x & !HIGHS) + ONES * 0x76) | x) & HIGHS;
    (non_digit.trailing_zeros() / 8) as usize
}

/// Value of the first `n` (≤ 8) digits of a [`digit_word`]: the digits are shifted to the top
/// of the word (leading zeros below; nothing kept for `n = 0`) and combined by three
/// multiplications (pairs, then groups of four, then eight: fast_float's
/// `parse_eight_digits_unrolled`). No branch: the shift by `8·(8 − n)` is made of two
/// shifts by half of it (each below 64, so that `n = 0` shifts everything out).
#[inline(always)]
fn digits_value(x: u64, n: usize) -> u64 {
    let half = 4 * (8 - n as u32);
    let mut v = (x << half) << half;
    v = v.wrapping_mul(10).wrapping_add(v >> 8);
    (((v & 0x0000_00FF_0000_00FF).wrapping_mul(0x000F_4240_0000_0064))
        .wrapping_add(((v >> 16) & 0x0000_00FF_0000_00FF).wrapping_mul(0x0000_2710_0000_0001)))
        >> 32
}

/// Reads a run of digits from `i` (before `end`) into `m`, eight at a time (at most 19 digits
/// in all, counted by `n_digits`); returns the position after them, `None` beyond 19 digits.
#[inline(always)]
fn digit_run(buf: &[u8], mut i: usize, end: usize, m: &mut u64, n_digits: &mut usize) -> Option<usize> {
    loop {
        if i >= end {
            return Some(i);
        }
        let x = digit_word(buf, i);
        let n = leading_digits(x).min(end - i);
        if *n_digits + n > 19 {
            return None;
        }
        // m < 10^(19 − n) before: no overflow.
        *m = *m * POW10_U64[n] + digits_value(x, n);
        *n_digits += n;
        i += n;
        if n < 8 {
            return Some(i);
        }
    }
}

/// Clinger's fast path for the decimals of sensor logs (`[+-]digits[.digits][e[+-]digits]`,
/// at most 19 significant-or-not digits and 3 exponent digits) at the start of
/// `buf[i..end]`: with the digits read as an integer m ≤ 2⁵³ and the value m·10^k, |k| ≤ 22,
/// both m and 10^|k| are exact f64s and one IEEE multiplication or division gives the
/// correctly rounded value — the same bits as `str::parse`. Returns the value and the
/// position after the number, which the caller checks is the end of its token; `None` for
/// anything else (more digits, larger exponents, no digit), left to `str::parse`.
///
/// Digits are read eight at a time ([`digit_word`]); when the first word has a point after
/// its leading digits, the point is squeezed out (the bytes after it taken from the word one
/// byte further on), so that a short integer part and the first decimals are one word.
#[inline(always)]
fn plain_decimal_prefix(buf: &[u8], mut i: usize, end: usize) -> Option<(f64, usize)> {
    let neg = buf[i] == b'-';
    if neg || buf[i] == b'+' {
        i += 1;
    }
    let (mut m, mut n_digits, mut decimals) = (0u64, 0usize, 0usize);
    if i < end {
        let x = digit_word(buf, i);
        let p = leading_digits(x).min(end - i);
        if p < end - i && p < 8 && (x >> (8 * p)) as u8 == b'.' ^ b'0' {
            // Digits before the point, then the bytes after it.
            let below = (1u64 << (8 * p)) - 1;
            let xs = (x & below) | (digit_word(buf, i + 1) & !below);
            // At least the p digits before the point; the bytes after it end at `end`.
            let n = leading_digits(xs).min(end - i - 1);
            m = digits_value(xs, n);
            n_digits = n;
            i += n + 1;
            if n == 8 {
                i = digit_run(buf, i, end, &mut m, &mut n_digits)?;
            }
            decimals = n_digits - p;
        } else {
            m = digits_value(x, p);
            n_digits = p;
            i += p;
            if p == 8 {
                i = digit_run(buf, i, end, &mut m, &mut n_digits)?;
            }
            if i < end && buf[i] == b'.' {
                let int_digits = n_digits;
                i = digit_run(buf, i + 1, end, &mut m, &mut n_digits)?;
                decimals = n_digits - int_digits;
            }
        }
    }
    if n_digits == 0 || m > 1 << 53 {
        return None;
    }
    let mut exp = 0i32;
    if i < end && (buf[i] | 0x20) == b'e' {
        i += 1;
        let e_neg = i < end && buf[i] == b'-';
        if e_neg || (i < end && buf[i] == b'+') {
            i += 1;
        }
        let e_start = i;
        while i < end && buf[i].is_ascii_digit() {
            if i - e_start == 3 {
                return None;
            }
            exp = exp * 10 + i32::from(buf[i] - b'0');
            i += 1;
        }
        if i == e_start {
            return None;
        }
        if e_neg {
            exp = -exp;
        }
    }
    // decimals ≤ 19.
    let k = exp - decimals as i32;
    let p = EXACT_POW10.get(k.unsigned_abs() as usize)?;
    // m ≤ 2⁵³: the conversion (signed: one instruction) is exact.
    let v = if k >= 0 { m as i64 as f64 * p } else { m as i64 as f64 / p };
    Some((with_sign(v, neg), i))
}

/// `-v` if `neg`, else `v`, for `v` ≥ +0 (a quotient or product of non-negative numbers):
/// the sign bit set without a branch.
#[inline(always)]
fn with_sign(v: f64, neg: bool) -> f64 {
    f64::from_bits(v.to_bits() | (u64::from(neg) << 63))
}

/// Little-endian load of the 8 bytes from `w[i]` on, xor `'0'` in every byte (a
/// [`digit_word`] within a token window).
#[inline(always)]
fn window_digits(w: &[u8; TOKEN_WINDOW], i: usize) -> u64 {
    u64::from_le_bytes(w[i..i + 8].try_into().unwrap()) ^ (ONES * u64::from(b'0'))
}

/// [`plain_decimal_prefix`] for the common shapes of sensor logs, on the [`TOKEN_WINDOW`]
/// bytes from a token's start, with no end bound: a token of the current line always ends
/// at a byte that is not part of a number (white space, the line ending, or the `'\n'` put
/// after a last line without one), so the digit runs stop there by themselves.
///
/// Shapes: `[+-]` then at most 7 digits, a point and more digits (at most 14 digits in all,
/// the next non-digit within 16 bytes after the sign), or at most 7 digits and no point; then
/// optionally `e`/`E`, `[+-]` and 1 to 3 digits. The digits are located by one mask of the
/// 16 bytes after the sign ([`non_digit_mask`]), their value read in at most two 8-byte steps
/// (the point squeezed out of the first word as in [`plain_decimal_prefix`]), the exponent
/// byte by byte. Returns the value (the same bits as
/// `str::parse`, by the same Clinger conditions) and the token's length so far (the caller
/// checks that white space or the line's end follows); `None` for anything else, left to
/// [`plain_decimal_prefix`].
#[inline(always)]
fn fast_decimal(w: &[u8; TOKEN_WINDOW]) -> Option<(f64, usize)> {
    let c = w[0];
    let neg = c == b'-';
    let s = usize::from(neg | (c == b'+'));
    let x = window_digits(w, s);
    // Bit k: byte `s + k` is not a digit (bit 16 always set).
    let nd_mask = non_digit_mask(w[s..s + 16].try_into().unwrap());
    let p = nd_mask.trailing_zeros() as usize;
    let (mut m, n_digits, decimals, mut i);
    if p < 8 && w[s + p] == b'.' {
        // Digits after the point: up to the next non-digit, which must be within the 16
        // bytes (else left to the bounded reader).
        let d = (nd_mask >> (p + 1)).trailing_zeros() as usize;
        if p + 1 + d >= 16 {
            return None;
        }
        let nd = p + d;
        // Digits before the point, then the bytes after it.
        let below = (1u64 << (8 * p)) - 1;
        let xs = (x & below) | (window_digits(w, s + 1) & !below);
        m = digits_value(xs, nd.min(8));
        if nd > 8 {
            // The 9th digit is at `s + 9` (8 digits and the point before it); nd ≤ 14, so
            // m < 10⁸ and fewer than 8 more digits: no overflow.
            let n2 = nd - 8;
            m = m * POW10_U64[n2] + digits_value(window_digits(w, s + 9), n2);
        }
        i = s + p + 1 + d;
        n_digits = nd;
        decimals = d;
    } else {
        if p >= 8 {
            return None;
        }
        m = digits_value(x, p);
        n_digits = p;
        decimals = 0;
        i = s + p;
    }
    if n_digits == 0 || m > 1 << 53 {
        return None;
    }
    let mut exp = 0i32;
    if (w[i] | 0x20) == b'e' {
        let c = w[i + 1];
        let e_neg = c == b'-';
        let es = i + 1 + usize::from(e_neg | (c == b'+'));
        // Byte by byte (exponents are short): a digit's value, anything else above 9.
        // `es + 3` < 23 < TOKEN_WINDOW: the `%` only spares bounds checks.
        let digit = |j: usize| u32::from(w[j % TOKEN_WINDOW].wrapping_sub(b'0'));
        let mut e = digit(es);
        if e > 9 {
            return None;
        }
        let mut k = 1;
        let d1 = digit(es + 1);
        if d1 <= 9 {
            e = 10 * e + d1;
            k = 2;
            let d2 = digit(es + 2);
            if d2 <= 9 {
                if digit(es + 3) <= 9 {
                    return None;
                }
                e = 10 * e + d2;
                k = 3;
            }
        }
        // At most 3 digits: below 1000.
        let e = e as i32;
        exp = if e_neg { -e } else { e };
        i = es + k;
    }
    // decimals ≤ 15.
    let k = exp - decimals as i32;
    let p10 = *EXACT_POW10.get(k.unsigned_abs() as usize)?;
    // m ≤ 2⁵³: the conversion (signed: one instruction) is exact.
    let v = if k >= 0 { m as i64 as f64 * p10 } else { m as i64 as f64 / p10 };
    Some((with_sign(v, neg), i))
}

/// Parse a finite number; the error message quotes the token.
pub fn parse_f64(token: &str) -> Result<f64, String> {
    if token.is_empty() {
        return Err("empty field".to_string());
    }
    let b = token.as_bytes();
    if let Some((v, stop)) = plain_decimal_prefix(b, 0, b.len()) {
        if stop == b.len() {
            return Ok(v);
        }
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
    fn readers_text_leading_bom_is_skipped() {
        let mut r = reader("\u{feff}300000.010000 1 2\n\u{feff}4 5 6\n", TextOptions::default());
        assert!(r.next_record().unwrap_or(false));
        assert_eq!(r.token(0), "300000.010000");
        assert_eq!(r.f64(0, "time").ok(), Some(300000.01));
        // Only at the start of the file: elsewhere it is text (and not a number).
        assert!(r.next_record().unwrap_or(false));
        let e = r.f64(0, "gyro_x").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.starts_with("mem.txt:2:"), "{e}");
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

    /// The values found while splitting a line (fast path on the line buffer, tokens ending at
    /// white space) are those of `str::parse` on each token, for tokens at any position of the
    /// line, of the buffer and of the file (lines crossing blocks, a last line without a line
    /// ending).
    #[test]
    fn readers_text_split_and_parse_in_one_pass_match_core_parsing() {
        let mut seed = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let odd = [
            "-0",
            "+0.0",
            "-0.000",
            "+1.5",
            "1.",
            ".5",
            "-.25",
            "9.9999995",
            "9007199254740993",
            "9007199254740992",
            "1234567890123456789",
            "12345678901234567890",
            "0.00000000000000000001",
            "1e22",
            "1e23",
            "1e-22",
            "1E-23",
            "1e0400",
            "1e+",
            "1.5x",
            "abc",
            "nan",
            "inf",
            "-inf",
            "1_0",
            "12.34.5",
            "-",
            "+",
            ".",
            "e5",
            "1e5e5",
            "0x10",
            "1.0e+2x",
            "12345678",
            "123456789",
            "1234567.8",
            "12345678.90123456",
            "-2.849568117745e-6",
            "345600.005000",
            "4.9e-324",
        ];
        let mut text = String::new();
        let mut expected: Vec<Vec<String>> = Vec::new();
        for l in 0..20_000 {
            let n = 1 + (next() % 9) as usize;
            let mut toks = Vec::new();
            for _ in 0..n {
                let t = if next() % 4 == 0 {
                    odd[(next() % odd.len() as u64) as usize].to_string()
                } else {
                    let int = next() % 10u64.pow((next() % 12) as u32 + 1);
                    let d = (next() % 20) as usize;
                    let frac = next() % 10u64.pow(d.min(19) as u32).max(1);
                    let sign = ["", "-", "+"][(next() % 3) as usize];
                    let e = match next() % 4 {
                        0 | 1 => String::new(),
                        2 => format!("e{}", (next() % 60) as i64 - 30),
                        _ => format!("E+{}", next() % 25),
                    };
                    if d == 0 {
                        format!("{sign}{int}{e}")
                    } else {
                        format!("{sign}{int}.{frac:0d$}{e}")
                    }
                };
                toks.push(t);
            }
            let seps = [" ", "  ", "\t", " \t ", "\x0C", "\r"];
            if next() % 5 == 0 {
                text.push_str(seps[(next() % seps.len() as u64) as usize]);
            }
            for (k, t) in toks.iter().enumerate() {
                if k > 0 {
                    text.push_str(seps[(next() % seps.len() as u64) as usize]);
                }
                text.push_str(t);
            }
            if next() % 7 == 0 {
                text.push(' ');
            }
            if l % 3 == 0 {
                text.push('\r');
            }
            text.push('\n');
            expected.push(toks);
        }
        // The last line without a line ending.
        text.push_str("7 -0 1.25e-3");
        expected.push(vec!["7".into(), "-0".into(), "1.25e-3".into()]);
        let opts = TextOptions { delimiter: Delimiter::Whitespace, ..TextOptions::default() };
        let mut r = reader(&text, opts);
        for toks in &expected {
            assert!(r.next_record().unwrap_or(false));
            assert_eq!(r.len(), toks.len(), "line {}: {:?}", r.line(), r.text());
            for (i, t) in toks.iter().enumerate() {
                assert_eq!(r.token(i), t);
                let core = t.parse::<f64>().ok().filter(|v| v.is_finite());
                let ours = r.f64(i, "x").ok();
                assert_eq!(ours.map(f64::to_bits), core.map(f64::to_bits), "{t:?}");
            }
        }
        assert!(!r.next_record().unwrap_or(true));
    }

    /// Edge cases of the fast path, by value and by sign.
    #[test]
    fn readers_text_fast_path_edge_cases() {
        let bits = |t: &str| parse_f64(t).ok().map(f64::to_bits);
        assert_eq!(bits("-0"), Some((-0.0f64).to_bits()));
        assert_eq!(bits("-0.0e5"), Some((-0.0f64).to_bits()));
        assert_eq!(bits("+0"), Some(0.0f64.to_bits()));
        assert_eq!(bits("+12345678.5"), Some(12_345_678.5f64.to_bits()));
        assert_eq!(parse_f64("9.9999995").ok(), Some(9.9999995));
        assert_eq!(parse_f64("1234567890123456789").ok(), Some(1_234_567_890_123_456_789.0));
        assert_eq!(parse_f64("123456789012345678901234").ok(), Some(123_456_789_012_345_678_901_234.0));
        assert_eq!(parse_f64("0.000000000000000000000000001").ok(), Some(1e-27));
        assert_eq!(parse_f64("1e-3").ok(), Some(0.001));
        assert_eq!(parse_f64("1E+022").ok(), Some(1e22));
        assert!(parse_f64("1e0400").is_err());
        assert!(parse_f64("1.5 ").is_err());
        assert!(parse_f64("+").is_err());
        assert!(parse_f64("").is_err());
        assert!(parse_f64("-inf").is_err());
    }

    /// Lines longer than a block, blocks that end inside a line, non-ASCII text (valid UTF-8
    /// is read, anything else is an error at its line), comment and blank lines.
    #[test]
    fn readers_text_long_lines_utf8_and_comments() {
        let long: Vec<String> = (0..30_000).map(|i| format!("{i}.5")).collect();
        let text = format!("# é comment\n\u{3000}\n{}\n  \t\n1 é 2\n3,4\n", long.join(" "));
        let mut r = reader(&text, TextOptions { delimiter: Delimiter::Whitespace, ..TextOptions::default() });
        assert!(r.next_record().unwrap_or(false));
        assert_eq!(r.line(), 3);
        assert_eq!(r.len(), 30_000);
        assert_eq!(r.f64(29_999, "x").ok(), Some(29_999.5));
        assert!(r.next_record().unwrap_or(false));
        assert_eq!((r.line(), r.token(1), r.f64(2, "x").ok()), (5, "é", Some(2.0)));
        assert!(r.f64(1, "x").is_err());
        assert!(r.next_record().unwrap_or(false));
        assert_eq!((r.len(), r.token(0)), (1, "3,4"));
        assert!(!r.next_record().unwrap_or(true));

        let bytes = b"1 2\n3 \xFF 4\n".to_vec();
        let mut r = LineReader::from_reader(
            Path::new("b.txt"),
            Box::new(std::io::Cursor::new(bytes)),
            TextOptions::default(),
        );
        assert!(r.next_record().unwrap_or(false));
        let e = r.next_record().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("b.txt:2") && e.contains("not valid UTF-8"), "{e}");

        // Comma fields are trimmed as `str::trim` does, also of non-ASCII white space.
        let mut r = reader("a ,\u{3000}b\u{3000}, 1.5 ,\n", TextOptions::default());
        assert!(r.next_record().unwrap_or(false));
        assert_eq!((r.len(), r.token(0), r.token(1), r.f64(2, "x").ok()), (3, "a", "b", Some(1.5)));
    }

    /// The SIMD masks of a 16-byte chunk are those of the portable byte loops.
    #[test]
    fn readers_text_chunk_flags() {
        let mut seed = 0x1234_5678_9ABC_DEF1u64;
        for _ in 0..10_000 {
            let mut c = [0u8; 16];
            for b in &mut c {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                *b = [
                    b'\n', b'1', b' ', 0xC3, 0x80, b'\r', 0xFF, b'e', b'0', b'9', b'/', b':', b'.', 0xB9,
                    0xB0, b'5',
                ][(seed % 16) as usize];
            }
            assert_eq!(chunk_flags(&c), chunk_flags_portable(&c), "{c:?}");
            assert_eq!(non_digit_mask(&c), non_digit_mask_portable(&c), "{c:?}");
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

//! Allocation-free number formatting into reused byte buffers (the writers' hot path).
//!
//! Fixed-point output is produced from integer arithmetic: `|x|` is scaled by `10^decimals`,
//! rounded to the nearest integer `m` and printed as digits. The rounding is that of the exact
//! product (ties, which the product's rounding error could hide, are resolved with a fused
//! multiply-add; exact ties go to even), so the output is the correctly rounded decimal, the
//! same text as `format!("{:.*}", decimals, x)` (except that a value printed as zero has no
//! minus sign). Non-finite values print as `nan`, `inf`, `-inf`; values whose scaled magnitude
//! is 2⁵² or more fall back to `core`'s formatter (exact too, and it works on the stack).
//!
//! Digits are produced eight at a time in a `u64` (SWAR: `bcd8`) and written with 8-byte
//! stores at their final place, each store overwriting the bytes the previous one left beyond
//! its part: no digit count is computed beforehand (leading zeros are counted on the digit
//! word), there is no loop over digits, and nothing is read back (no store-to-load forwarding
//! stall).
//!
//! Interfaces:
//! - [`Line`] (from [`OutputBuffer::line`]) appends to an [`OutputBuffer`] with the number of
//!   decimals and the separator as compile-time constants ([`Line::fixed`], [`Line::u64`]), or
//!   a run of values with one scale through a [`RunFormatter`] chosen once per run of columns
//!   ([`run_formatter`], [`Line::fixed_run`]); the write position is a local of the line (a
//!   register along a run), the buffer's capacity is checked once per run (once per value
//!   for single values) and never filled per value. The writers use these.
//! - [`Line::fixed_memo`] and [`Line::fixed_run_memo`] (through a [`MemoRunFormatter`] from
//!   [`memo_run_formatter`]) do the same, reusing the text kept in a [`MemoText`] when the value
//!   is the one (same bits) it was last printed for: for a value printed in several files, or
//!   columns that stay the same from line to line.
//! - [`push_fixed`] / [`push_u64`] append to a `Vec<u8>`, the number of decimals chosen at run
//!   time.

use std::io::Write;

/// Largest number of decimals the formatters accept ([`push_fixed`] and [`run_formatter`]
/// clamp larger counts, [`Line::fixed`] rejects them at compile time).
pub const MAX_DECIMALS: usize = 15;

const POW10: [f64; MAX_DECIMALS + 1] =
    [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15];

/// 2⁵²: below it, adding 2⁵² rounds a non-negative f64 to an integer (the spacing of
/// [2⁵², 2⁵³) is 1) and half-integers are representable.
const TWO_POW_52: f64 = 4_503_599_627_370_496.0;

/// 10⁸: the range of one 8-digit chunk.
const E8: u64 = 100_000_000;

/// `'0'` in every byte: turns the digit values of [`bcd8`] into ASCII (no carry: each byte
/// is at most 9).
const ASCII_ZEROS: u64 = 0x3030_3030_3030_3030;

/// Bytes a formatter may touch from the write position on for one number. A fixed-point
/// number is at most 19 bytes (a separator, a sign, then `m ≤ 2⁵² < 10¹⁶` has at most 16
/// digits, of which `D` after a point), a `u64` 21 (a separator and 20 digits); every 8-byte
/// store starts on a kept byte, so at most 7 bytes beyond are touched: 28, rounded up.
const WINDOW: usize = 32;

/// The 8 decimal digits of `v < 10⁸` (leading zeros included) as one byte per digit, the
/// most significant in the lowest byte, so that `to_le_bytes` gives them in reading order.
///
/// SWAR, exact for every `v < 10⁸`: `v` is split into two 4-digit halves (32-bit lanes), each
/// half `h < 10⁴` into `h / 100` and `h % 100` (16-bit lanes), each of those `y < 100` into
/// `y / 10` and `y % 10` (bytes). The quotients are multiplications and shifts that are exact
/// on these ranges — `⌊h·10486 / 2²⁰⌋ = ⌊h / 100⌋` for `h < 10⁴` (the error `h·0.24 / 2²⁰` is
/// below 0.01), `⌊y·103 / 2¹⁰⌋ = ⌊y / 10⌋` for `y < 100` (error `y·0.6 / 1024` below 0.1) —
/// and no lane overflows into the next one (`h·10486 < 2²⁷`, `y·103 < 2¹⁴`); the masks drop
/// the bits a shift brings in from the lane above. Each split `q | ((x − q·k) << s)` (the two
/// parts in disjoint bits, so `|` is `+`) is computed as `(x << s) − q·(k·2^s − 1)`: a shift,
/// a multiplication and a subtraction, no negative intermediate (the result is the sum of two
/// non-negative parts) and no overflow (`x << s < 2⁶³`). About 20 instructions, no branch.
#[inline(always)]
fn bcd8(v: u32) -> u64 {
    debug_assert!(u64::from(v) < E8);
    let halves = u64::from(v / 10_000) | (u64::from(v % 10_000) << 32);
    let hundreds = ((halves * 10_486) >> 20) & 0x0000_007F_0000_007F;
    // hundreds | ((halves − hundreds·100) << 16)
    let pairs = (halves << 16) - hundreds * ((100 << 16) - 1);
    let tens = ((pairs * 103) >> 10) & 0x000F_000F_000F_000F;
    // tens | ((pairs − tens·10) << 8)
    (pairs << 8) - tens * ((10 << 8) - 1)
}

/// [`bcd8`] in ASCII.
#[inline(always)]
fn ascii8(v: u32) -> u64 {
    bcd8(v) + ASCII_ZEROS
}

/// `8 ×` the number of leading zero digits of a [`bcd8`] word (its low zero bytes), at most
/// `8·max` (`max ≤ 7`, a constant after inlining): the bit count to shift them out by.
///
/// The lowest bit of digit `max` is forced on, which caps the count without a comparison (and
/// `tzcnt` never sees 0); rounding the trailing zero bits down to whole bytes is a mask.
#[inline(always)]
fn leading_zero_bits(bcd: u64, max: usize) -> u32 {
    debug_assert!(max <= 7);
    (bcd | (1u64 << (8 * max))).trailing_zeros() & 56
}

/// Stores the 8 bytes of `word` (little endian) at `out[at..at + 8]`.
#[inline(always)]
fn store8(out: &mut [u8; WINDOW], at: usize, word: u64) {
    out[at..at + 8].copy_from_slice(&word.to_le_bytes());
}

/// Writes the digits of `v < 10⁸` without leading zeros (`"0"` for 0) from `out[at]` on and
/// returns their count (1 to 8). The 8-byte store also covers up to 7 bytes beyond the last
/// digit, which the caller overwrites or leaves outside the content.
#[inline(always)]
fn put_up_to_8(out: &mut [u8; WINDOW], at: usize, v: u32) -> usize {
    let bcd = bcd8(v);
    let lead = leading_zero_bits(bcd, 7);
    store8(out, at, (bcd + ASCII_ZEROS) >> lead);
    8 - (lead / 8) as usize
}

/// Writes the digits of `v < 10¹⁶` without leading zeros from `out[at]` on and returns their
/// count; [`put_up_to_8`] does all the work when `v < 10⁸`.
#[inline(always)]
fn put_up_to_16(out: &mut [u8; WINDOW], at: usize, v: u64) -> usize {
    debug_assert!(v < E8 * E8);
    if v < E8 {
        // `v < 10⁸` fits a u32.
        put_up_to_8(out, at, v as u32)
    } else {
        put_16_digits_cold(out, at, v)
    }
}

/// The `10⁸ ≤ v < 10¹⁶` case of [`put_up_to_16`]: the high chunk without leading zeros, then
/// the low one in full (both `< 10⁸`, so the casts cannot truncate).
#[cold]
#[inline(never)]
fn put_16_digits_cold(out: &mut [u8; WINDOW], at: usize, v: u64) -> usize {
    let n = put_up_to_8(out, at, (v / E8) as u32);
    store8(out, at + n, ascii8((v % E8) as u32));
    n + 8
}

/// Writes `m / 10^D`, a point (if `D > 0`) and the `D` digits of `m % 10^D` from `out[at]` on,
/// and returns the position after them (`m < 10¹⁶`).
///
/// The digits of `m` come as 8-byte words, the point is put in by storing the word that holds
/// it twice, the second time shifted by the digits before the point, one byte further on:
/// - `D < 8` and `m < 10⁸`: one word `w` of the 8 digits of `m`, the integer part being its
///   first `8 − D` digits (leading zeros dropped, one kept), the fraction the last `D`;
/// - `D ≤ 8` otherwise: the integer part is the digits of `m / 10⁸` (leading zeros dropped;
///   `"0"` if `m < 10⁸`, which happens only with `D = 8`) then the first `8 − D` digits of the
///   word of `m % 10⁸`, whose last `D` are the fraction;
/// - `D > 8`: the word of `m / 10⁸ < 10⁸` holds the integer part (its first `16 − D` digits)
///   and the first `D − 8` decimals, the word of `m % 10⁸` the other 8.
#[inline(always)]
fn put_scaled<const D: usize>(out: &mut [u8; WINDOW], at: usize, m: u64) -> usize {
    debug_assert!(m < E8 * E8);
    if D == 0 {
        at + put_up_to_16(out, at, m)
    } else if D < 8 && m < E8 {
        // `m < 10⁸` fits a u32.
        let bcd = bcd8(m as u32);
        let lead = leading_zero_bits(bcd, const { 7usize.saturating_sub(D) });
        let w = bcd + ASCII_ZEROS;
        store8(out, at, w >> lead);
        let point = at + const { 8usize.saturating_sub(D) } - (lead / 8) as usize;
        out[point] = b'.';
        store8(out, point + 1, w >> const { 8 * 8usize.saturating_sub(D) });
        point + 1 + D
    } else if D <= 8 {
        // Both parts are `< 10⁸` (m < 10¹⁶): the casts cannot truncate.
        let n = put_up_to_8(out, at, (m / E8) as u32);
        let w = ascii8((m % E8) as u32);
        store8(out, at + n, w);
        let point = at + n + const { 8usize.saturating_sub(D) };
        out[point] = b'.';
        store8(out, point + 1, w >> const { 8 * 8usize.saturating_sub(D) });
        point + 1 + D
    } else {
        let int_digits = const { 16 - if D > 8 { D } else { 9 } };
        let high_decimals = const { D.saturating_sub(8) };
        // Both parts are `< 10⁸` (m < 10¹⁶): the casts cannot truncate.
        let bcd = bcd8((m / E8) as u32);
        let lead = leading_zero_bits(bcd, int_digits - 1);
        let w = bcd + ASCII_ZEROS;
        store8(out, at, w >> lead);
        let point = at + int_digits - (lead / 8) as usize;
        out[point] = b'.';
        store8(out, point + 1, w >> (8 * int_digits));
        store8(out, point + 1 + high_decimals, ascii8((m % E8) as u32));
        point + 1 + D
    }
}

/// `ax·p10` (`ax ≥ 0`, `p10 = 10^d` exact, `prod` = the rounded product, `prod < 2⁵²`) rounded
/// to the nearest integer: the rounding of the exact product, ties to even. At most 2⁵².
///
/// `prod + 2⁵²` lies in [2⁵², 2⁵³], where f64 are the integers (spacing 1, 2⁵³ included), so
/// the addition rounds `prod` to an integer (to nearest, ties to even) and its bit pattern is
/// that of 2⁵² plus the integer (also across 2⁵³, whose pattern is 2⁵²'s plus 2⁵²). Rounding
/// `prod` instead of the exact product can only differ when `prod` is a half-integer (an
/// apparent tie: rounding is monotone and half-integers are representable below 2⁵²), which
/// `prod − r` (`r` the rounded value; exact, |·| ≤ ½, Sterbenz) detects; there, the fused
/// multiply-add gives the product's rounding error exactly (`10^d ≤ 10¹⁵` is exact) and its
/// sign decides, an exact tie keeping the even result of the addition, as core's formatter
/// does.
#[inline(always)]
fn round_scaled(ax: f64, p10: f64, prod: f64) -> u64 {
    let t = prod + TWO_POW_52;
    let m = t.to_bits() - TWO_POW_52.to_bits();
    let d = prod - (t - TWO_POW_52);
    if d.abs() != 0.5 {
        m
    } else {
        resolve_tie(ax, p10, prod, m, d)
    }
}

/// The apparent-tie case of [`round_scaled`]: `prod = m + d` with `d = ±½`, `m` the even
/// neighbour; the exact product decides between `⌊prod⌋` and `⌊prod⌋ + 1`.
#[cold]
#[inline(never)]
fn resolve_tie(ax: f64, p10: f64, prod: f64, m: u64, d: f64) -> u64 {
    let err = ax.mul_add(p10, -prod);
    // The integer below `prod`.
    let below = if d > 0.0 { m } else { m - 1 };
    if err > 0.0 {
        below + 1
    } else if err < 0.0 {
        below
    } else {
        m
    }
}

/// Writes into `out` the separator `SEP` (none if `SEP == 0`), then `x` in fixed-point
/// notation with exactly `D` digits after the point, and returns the length; `None` (nothing
/// meaningful written) for a non-finite `x` or `|x|·10^D ≥ 2⁵²`, left to [`fixed_cold`].
///
/// `|x|·10^D` is rounded by [`round_scaled`] to `m ≤ 2⁵²` and written by [`put_scaled`]; a
/// minus sign is stored unconditionally and kept (by advancing past it) only for a negative
/// value with `m ≠ 0`, so a value that rounds to zero prints without one.
// `!(prod < 2⁵²)` is meant: it is also true for nan, in one comparison.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
#[inline(always)]
fn fixed_into<const D: usize, const SEP: u8>(out: &mut [u8; WINDOW], x: f64) -> Option<usize> {
    const { assert!(D <= MAX_DECIMALS) };
    let p10 = const { POW10[D] };
    let ax = x.abs();
    let prod = ax * p10;
    // Also taken by ±inf (≥ 2⁵²) and nan (unordered: not below): one comparison.
    if !(prod < TWO_POW_52) {
        return None;
    }
    let m = round_scaled(ax, p10, prod);
    let mut at = 0;
    if SEP != 0 {
        out[0] = SEP;
        at = 1;
    }
    out[at] = b'-';
    // The sign bit of `x` if `m ≠ 0` (`0 < m ≤ 2⁵²` has the top bit of `−m` set; `x` is not
    // nan here, and `−0` rounds to `m = 0`): one `and` and a shift, no comparison.
    at += ((m.wrapping_neg() & x.to_bits()) >> 63) as usize;
    Some(put_scaled::<D>(out, at, m))
}

/// The cases [`fixed_into`] leaves (non-finite `x`, `|x|·10^decimals ≥ 2⁵²`), appended to `w`
/// after the separator `sep` (none if 0): `nan`/`inf`/`-inf`, else core's formatter (exact,
/// and it works on the stack: no heap allocation besides the buffer's own growth).
#[cold]
#[inline(never)]
fn fixed_cold(w: &mut impl Write, sep: u8, x: f64, decimals: usize) {
    // Writing into a Vec<u8> or an OutputBuffer cannot fail.
    let _ = if sep != 0 { w.write_all(&[sep]) } else { Ok(()) };
    let _ = if x.is_nan() {
        w.write_all(b"nan")
    } else if x.is_infinite() {
        w.write_all(if x > 0.0 { b"inf" } else { b"-inf" })
    } else {
        write!(w, "{:.*}", decimals, x)
    };
}

/// Writes into `out` the separator `SEP` (none if `SEP == 0`) and the decimal digits of `v`,
/// and returns the length: up to three 8-digit chunks ([`put_up_to_16`] for the first two),
/// `v < 1.9·10¹⁹` having at most 20 digits.
#[inline(always)]
fn u64_into<const SEP: u8>(out: &mut [u8; WINDOW], v: u64) -> usize {
    let mut at = 0;
    if SEP != 0 {
        out[0] = SEP;
        at = 1;
    }
    if v < E8 * E8 {
        at += put_up_to_16(out, at, v);
    } else {
        // v / 10¹⁶ < 1845 and the other chunks are < 10⁸: the casts cannot truncate.
        at += put_up_to_8(out, at, (v / (E8 * E8)) as u32);
        store8(out, at, ascii8((v / E8 % E8) as u32));
        store8(out, at + 8, ascii8((v % E8) as u32));
        at += 16;
    }
    at
}

/// A growable byte buffer that numbers are written into through fixed-size windows.
///
/// The bytes beyond the content are kept initialised (the vector is filled once, when it is
/// created or grown), so a formatter can take the next 32 bytes as a fixed-size array (one
/// capacity check, no fill), write a number there with wide stores, and advance by its length.
/// Written to through [`Line`]s.
#[derive(Debug, Clone)]
pub struct OutputBuffer {
    /// Content `bytes[..len]`, then initialised scratch.
    bytes: Vec<u8>,
    len: usize,
}

impl Default for OutputBuffer {
    fn default() -> Self {
        Self::with_capacity(0)
    }
}

impl OutputBuffer {
    /// An empty buffer that holds `capacity` bytes before it grows.
    pub fn with_capacity(capacity: usize) -> Self {
        Self { bytes: vec![0; capacity + WINDOW], len: 0 }
    }

    /// Bytes written since the last [`clear`](Self::clear).
    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }

    /// True if nothing was written since the last [`clear`](Self::clear).
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The content.
    #[inline]
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }

    /// Empties the buffer (keeping its memory).
    #[inline]
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Appends `s`.
    pub fn extend_from_slice(&mut self, s: &[u8]) {
        let at = self.len;
        self.reserve_at(at, s.len());
        self.bytes[at..at + s.len()].copy_from_slice(s);
        self.len = at + s.len();
    }

    /// A writer appending to the content (committed as it goes out of scope).
    #[inline]
    pub fn line(&mut self) -> Line<'_> {
        let pos = self.len;
        Line { buf: self, pos }
    }

    /// Makes room for `additional` bytes from `at` (≤ the vector's length) on.
    #[inline(always)]
    fn reserve_at(&mut self, at: usize, additional: usize) {
        if self.bytes.len() - at < additional {
            self.grow(at + additional);
        }
    }

    #[cold]
    #[inline(never)]
    fn grow(&mut self, need: usize) {
        self.bytes.resize(need.max(2 * self.bytes.len()), 0);
    }
}

/// Appending to an [`OutputBuffer`] never fails.
impl Write for OutputBuffer {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        self.extend_from_slice(bytes);
        Ok(bytes.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Appends to an [`OutputBuffer`], keeping the write position in a local (a register along a
/// run of values, where the buffer's own length would go through memory at every value); the
/// position is committed to the buffer when the `Line` is dropped.
#[derive(Debug)]
pub struct Line<'a> {
    buf: &'a mut OutputBuffer,
    pos: usize,
}

impl Drop for Line<'_> {
    #[inline]
    fn drop(&mut self) {
        self.buf.len = self.pos;
    }
}

impl Line<'_> {
    /// The [`WINDOW`] bytes from the write position on (made room for if needed).
    #[inline(always)]
    fn window(&mut self) -> &mut [u8; WINDOW] {
        let at = self.pos;
        self.buf.reserve_at(at, WINDOW);
        // `reserve_at` made `bytes.len() ≥ at + WINDOW`; the slice has exactly WINDOW bytes.
        (&mut self.buf.bytes[at..at + WINDOW]).try_into().unwrap()
    }

    /// Appends one byte.
    #[inline]
    pub fn push(&mut self, b: u8) {
        self.window()[0] = b;
        self.pos += 1;
    }

    /// Appends the separator `SEP` (none if `SEP == 0`), then `x` in fixed-point notation with
    /// exactly `D` digits after the point, correctly rounded (`nan`, `inf`, `-inf` for
    /// non-finite values); a value that rounds to zero prints without a minus sign. Same text
    /// as `format!("{:.*}", D, x)` otherwise (`fixed_into`, `fixed_cold`).
    #[inline(always)]
    pub fn fixed<const D: usize, const SEP: u8>(&mut self, x: f64) {
        match fixed_into::<D, SEP>(self.window(), x) {
            Some(n) => self.pos += n,
            None => self.fixed_cold(SEP, x, D),
        }
    }

    /// The values [`fixed_into`] leaves, appended by [`fixed_cold`] through the buffer (which
    /// grows as needed).
    #[cold]
    #[inline(never)]
    fn fixed_cold(&mut self, sep: u8, x: f64, decimals: usize) {
        self.buf.len = self.pos;
        fixed_cold(self.buf, sep, x, decimals);
        self.pos = self.buf.len;
    }

    /// [`fixed`](Self::fixed)`::<D, SEP>(v·scale)` for every `v` of `values`, in order.
    ///
    /// Room for every value (32 bytes each) is made once, and the values are written into that
    /// slice with a local position (registers only: the buffer's fields are not reloaded after
    /// each store); a value left to the fallback (non-finite, or core's formatter) ends the
    /// slice, and the rest continues after it.
    ///
    /// Not inlined: each instance (about 1.3 KiB of code) is shared by all the runs of its
    /// decimals and separator, which keeps the per-epoch code footprint small (the writers run
    /// once per epoch, between other work that evicts their code from the caches).
    #[inline(never)]
    pub fn fixed_run<const D: usize, const SEP: u8>(&mut self, values: &[f64], scale: f64) {
        self.fixed_run_body::<D, SEP>(values, scale);
    }

    /// The body of [`fixed_run`](Self::fixed_run), inlined there and in
    /// [`fixed_runs`](Self::fixed_runs).
    #[inline(always)]
    fn fixed_run_body<const D: usize, const SEP: u8>(&mut self, values: &[f64], scale: f64) {
        let mut rest = values;
        while !rest.is_empty() {
            let room = rest.len() * WINDOW;
            let start = self.pos;
            self.buf.reserve_at(start, room);
            let spare = &mut self.buf.bytes[start..start + room];
            let base = spare.as_mut_ptr();
            // The write position as an offset from `base`; the values through a plain slice
            // iterator (one pointer), the index of a value left to the fallback recovered from
            // what is left of it.
            let mut at = 0usize;
            let mut it = rest.iter();
            let mut cold = None;
            while let Some(&v) = it.next() {
                // SAFETY: before the `i`-th value (from 0) `at ≤ 19·i` (a number takes at most
                // 19 bytes, `fixed_into`), and `i < rest.len()`, so
                // `at + WINDOW ≤ 19·i + 32 ≤ 32·rest.len() = room`: the window lies within
                // `spare`, which is borrowed mutably here and not otherwise accessed while
                // `out` lives.
                let out = unsafe { &mut *base.add(at).cast::<[u8; WINDOW]>() };
                match fixed_into::<D, SEP>(out, v * scale) {
                    Some(n) => at += n,
                    None => {
                        cold = Some(rest.len() - it.len() - 1);
                        break;
                    }
                }
            }
            self.pos = start + at;
            let Some(i) = cold else { break };
            self.fixed_cold(SEP, rest[i] * scale, D);
            rest = &rest[i + 1..];
        }
    }

    /// [`fixed`](Self::fixed)`::<D, SEP>(x)`, taken from `memo` when it holds the text of the
    /// same `x` (same bits); otherwise formatted and kept there (values left to the fallback
    /// are not kept). For a value printed in several places, or one that stays the same from
    /// line to line.
    #[inline(always)]
    pub fn fixed_memo<const D: usize, const SEP: u8>(&mut self, x: f64, memo: &mut MemoText) {
        let out = self.window();
        if memo.holds(x) {
            memo.put(out);
            self.pos += usize::from(memo.len);
        } else {
            self.fixed_memo_miss::<D, SEP>(x, memo);
        }
    }

    /// [`fixed_memo`](Self::fixed_memo) when `memo` does not hold `x`.
    #[inline(never)]
    fn fixed_memo_miss<const D: usize, const SEP: u8>(&mut self, x: f64, memo: &mut MemoText) {
        match fixed_into::<D, SEP>(self.window(), x) {
            Some(n) => {
                memo.keep(x, self.window(), n);
                self.pos += n;
            }
            None => self.fixed_cold(SEP, x, D),
        }
    }

    /// [`fixed_run`](Self::fixed_run)`::<D, SEP>(values, scale)`, each value `v·scale` taken
    /// from its entry of `memo` (one per value) when that holds the text of the same value
    /// (same bits), otherwise formatted and kept there (values left to the fallback are not
    /// kept). For columns whose values stay the same from line to line (the nominal values of
    /// bias and scale-factor states change at measurement updates only): a value printed
    /// again costs a compare and a fixed-size copy.
    ///
    /// # Panics
    /// If `memo` and `values` differ in length.
    #[inline(never)]
    pub fn fixed_run_memo<const D: usize, const SEP: u8>(
        &mut self,
        values: &[f64],
        scale: f64,
        memo: &mut [MemoText],
    ) {
        self.fixed_run_memo_body::<D, SEP>(values, scale, memo);
    }

    /// [`fixed_run`](Self::fixed_run)`::<D, SEP>(&all[r.start..r.start + r.len], r.scale)`
    /// with `D = r.decimals` for every run `r` of `runs`, in order: the runs of a whole line
    /// in one call (one prologue, the constants loaded once), the loops of the usual decimals
    /// (3, 4, 6, 10) inlined here, the others through their [`fixed_run`](Self::fixed_run).
    ///
    /// # Panics
    /// If a run is not within `all`.
    #[inline(never)]
    pub fn fixed_runs<const SEP: u8>(&mut self, all: &[f64], runs: &[RunSpec]) {
        for r in runs {
            let v = &all[r.start..r.start + r.len];
            match r.decimals {
                3 => self.fixed_run_body::<3, SEP>(v, r.scale),
                4 => self.fixed_run_body::<4, SEP>(v, r.scale),
                6 => self.fixed_run_body::<6, SEP>(v, r.scale),
                10 => self.fixed_run_body::<10, SEP>(v, r.scale),
                d => fixed_run_dyn::<SEP>(self, d, v, r.scale),
            }
        }
    }

    /// [`fixed_run_memo`](Self::fixed_run_memo) for every run `r` of `runs` (values
    /// `all[r.start..r.start + r.len]`, memo entries `memo[r.start..r.start + r.len]`), in
    /// order, in one call as [`fixed_runs`](Self::fixed_runs) does.
    ///
    /// # Panics
    /// If a run is not within `all` or `memo`.
    #[inline(never)]
    pub fn fixed_runs_memo<const SEP: u8>(&mut self, all: &[f64], runs: &[RunSpec], memo: &mut [MemoText]) {
        for r in runs {
            let v = &all[r.start..r.start + r.len];
            let m = &mut memo[r.start..r.start + r.len];
            match r.decimals {
                3 => self.fixed_run_memo_body::<3, SEP>(v, r.scale, m),
                4 => self.fixed_run_memo_body::<4, SEP>(v, r.scale, m),
                6 => self.fixed_run_memo_body::<6, SEP>(v, r.scale, m),
                d => fixed_run_memo_dyn::<SEP>(self, d, v, r.scale, m),
            }
        }
    }

    /// The body of [`fixed_run_memo`](Self::fixed_run_memo), inlined there and in
    /// [`fixed_runs_memo`](Self::fixed_runs_memo).
    #[inline(always)]
    fn fixed_run_memo_body<const D: usize, const SEP: u8>(
        &mut self,
        values: &[f64],
        scale: f64,
        memo: &mut [MemoText],
    ) {
        assert_eq!(values.len(), memo.len(), "one memo entry per value");
        let (mut rest, mut memo) = (values, memo);
        while !rest.is_empty() {
            let room = rest.len() * WINDOW;
            let start = self.pos;
            self.buf.reserve_at(start, room);
            let spare = &mut self.buf.bytes[start..start + room];
            let mut at = 0;
            let mut cold = None;
            for (i, (&v, m)) in rest.iter().zip(memo.iter_mut()).enumerate() {
                let x = v * scale;
                // `at` ≤ 19·i, as in `fixed_run`.
                let out: &mut [u8; WINDOW] = (&mut spare[at..at + WINDOW]).try_into().unwrap();
                if m.holds(x) {
                    m.put(out);
                    at += usize::from(m.len);
                    continue;
                }
                match fixed_into::<D, SEP>(out, x) {
                    Some(n) => {
                        m.keep(x, out, n);
                        at += n;
                    }
                    None => {
                        cold = Some(i);
                        break;
                    }
                }
            }
            self.pos = start + at;
            let Some(i) = cold else { break };
            self.fixed_cold(SEP, rest[i] * scale, D);
            rest = &rest[i + 1..];
            memo = &mut memo[i + 1..];
        }
    }

    /// Appends the separator `SEP` (none if `SEP == 0`) and the decimal digits of `v` (no
    /// leading zeros; `u64_into`).
    #[inline]
    pub fn u64<const SEP: u8>(&mut self, v: u64) {
        let n = u64_into::<SEP>(self.window(), v);
        self.pos += n;
    }
}

/// Bytes of text a [`MemoText`] keeps: a number of the fast path with its separator is at most
/// 19 bytes.
const MEMO_BYTES: usize = 24;

/// The text of a value as last printed through it by [`Line::fixed_memo`] or
/// [`Line::fixed_run_memo`] (with one number of decimals and separator), keyed by the bits of
/// the value. [`Default`]: holds nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct MemoText {
    bits: u64,
    /// Length of the text; 0: holds nothing (a printed number has at least one byte).
    len: u8,
    text: [u8; MEMO_BYTES],
}

impl MemoText {
    /// True if this holds the text of `x`.
    #[inline(always)]
    fn holds(&self, x: f64) -> bool {
        (self.bits == x.to_bits()) & (self.len != 0)
    }

    /// Stores the text at the start of `out` (a fixed-size copy: the bytes beyond the text
    /// are scratch, overwritten or left outside the content).
    #[inline(always)]
    fn put(&self, out: &mut [u8; WINDOW]) {
        out[..MEMO_BYTES].copy_from_slice(&self.text);
    }

    /// Keeps the text of `x`, the first `n` (≤ 19) bytes of `out`.
    #[inline(always)]
    fn keep(&mut self, x: f64, out: &[u8; WINDOW], n: usize) {
        debug_assert!(n <= 19);
        self.bits = x.to_bits();
        self.len = n as u8;
        self.text.copy_from_slice(&out[..MEMO_BYTES]);
    }
}

/// A memoised run formatter: [`Line::fixed_run_memo`] for one number of decimals and
/// separator, chosen once by [`memo_run_formatter`].
pub type MemoRunFormatter = fn(&mut Line<'_>, &[f64], f64, &mut [MemoText]);

/// The instance of [`Line::fixed_run_memo`] for `decimals` (clamped to [`MAX_DECIMALS`], as
/// [`push_fixed`] does) and `sep`.
pub fn memo_run_formatter(decimals: usize, sep: Separator) -> MemoRunFormatter {
    macro_rules! pick {
        ($sep:expr; $($d:literal)*) => {
            match decimals.min(MAX_DECIMALS) {
                $($d => |l: &mut Line<'_>, v: &[f64], s: f64, m: &mut [MemoText]| {
                    l.fixed_run_memo::<$d, $sep>(v, s, m)
                },)*
                _ => unreachable!("decimals are clamped to MAX_DECIMALS"),
            }
        };
    }
    match sep {
        Separator::None => pick!(0; 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15),
        Separator::Space => pick!(b' '; 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15),
        Separator::Comma => pick!(b','; 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15),
    }
}

/// One run of values of a line for [`Line::fixed_runs`] / [`Line::fixed_runs_memo`]: the
/// values `all[start..start + len]`, multiplied by `scale`, printed with `decimals` decimals
/// (clamped to [`MAX_DECIMALS`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSpec {
    /// Index of the first value.
    pub start: usize,
    /// Number of values.
    pub len: usize,
    /// Factor applied to each value before printing.
    pub scale: f64,
    /// Decimals printed.
    pub decimals: usize,
}

/// [`Line::fixed_run`] with the decimals chosen at run time (clamped to [`MAX_DECIMALS`]).
fn fixed_run_dyn<const SEP: u8>(l: &mut Line<'_>, decimals: usize, v: &[f64], s: f64) {
    macro_rules! pick {
        ($($d:literal)*) => {
            match decimals.min(MAX_DECIMALS) {
                $($d => l.fixed_run::<$d, SEP>(v, s),)*
                _ => unreachable!("decimals are clamped to MAX_DECIMALS"),
            }
        };
    }
    pick!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15)
}

/// [`Line::fixed_run_memo`] with the decimals chosen at run time (clamped to
/// [`MAX_DECIMALS`]).
fn fixed_run_memo_dyn<const SEP: u8>(
    l: &mut Line<'_>,
    decimals: usize,
    v: &[f64],
    s: f64,
    m: &mut [MemoText],
) {
    macro_rules! pick {
        ($($d:literal)*) => {
            match decimals.min(MAX_DECIMALS) {
                $($d => l.fixed_run_memo::<$d, SEP>(v, s, m),)*
                _ => unreachable!("decimals are clamped to MAX_DECIMALS"),
            }
        };
    }
    pick!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15)
}

/// A run formatter: [`Line::fixed_run`] for one number of decimals and separator, chosen once
/// (per run of output columns) by [`run_formatter`], so that the per-value work has
/// compile-time constants.
pub type RunFormatter = fn(&mut Line<'_>, &[f64], f64);

/// What a [`RunFormatter`] writes before each number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Separator {
    /// Nothing.
    None,
    /// `' '`.
    Space,
    /// `','`.
    Comma,
}

/// The instance of [`Line::fixed_run`] for `decimals` (clamped to [`MAX_DECIMALS`], as
/// [`push_fixed`] does) and `sep`.
pub fn run_formatter(decimals: usize, sep: Separator) -> RunFormatter {
    macro_rules! pick {
        ($sep:expr; $($d:literal)*) => {
            match decimals.min(MAX_DECIMALS) {
                $($d => |l: &mut Line<'_>, v: &[f64], s: f64| l.fixed_run::<$d, $sep>(v, s),)*
                _ => unreachable!("decimals are clamped to MAX_DECIMALS"),
            }
        };
    }
    match sep {
        Separator::None => pick!(0; 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15),
        Separator::Space => pick!(b' '; 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15),
        Separator::Comma => pick!(b','; 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15),
    }
}

/// Grows `buf` by [`WINDOW`] zero bytes (one fixed-size fill) and returns where they start
/// and them: a number is written there in place, then `buf` truncated to its end.
#[inline(always)]
fn vec_window(buf: &mut Vec<u8>) -> (usize, &mut [u8; WINDOW]) {
    let start = buf.len();
    buf.resize(start + WINDOW, 0);
    // The slice has exactly WINDOW bytes.
    (start, (&mut buf[start..]).try_into().unwrap())
}

/// Appends the decimal digits of `v` to a `Vec<u8>` (same text as [`Line::u64`]).
pub fn push_u64(buf: &mut Vec<u8>, v: u64) {
    let (start, out) = vec_window(buf);
    let n = u64_into::<0>(out, v);
    buf.truncate(start + n);
}

/// Appends `x` to a `Vec<u8>` in fixed-point notation with exactly `decimals` digits after the
/// point (clamped to [`MAX_DECIMALS`]), correctly rounded (`nan`, `inf`, `-inf` for non-finite
/// values); a value that rounds to zero prints without a minus sign. Same text as
/// [`Line::fixed`] with `D = decimals`, the number of decimals being chosen at run time here.
pub fn push_fixed(buf: &mut Vec<u8>, x: f64, decimals: usize) {
    let (start, out) = vec_window(buf);
    macro_rules! pick {
        ($($d:literal)*) => {
            match decimals.min(MAX_DECIMALS) {
                $($d => fixed_into::<$d, 0>(out, x),)*
                _ => unreachable!("decimals are clamped to MAX_DECIMALS"),
            }
        };
    }
    let n = pick!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15);
    match n {
        Some(n) => buf.truncate(start + n),
        None => {
            buf.truncate(start);
            fixed_cold(buf, 0, x, decimals.min(MAX_DECIMALS));
        }
    }
}

/// The number [`push_fixed`]`(x, decimals)` prints, as `str::parse::<f64>` reads it back, without
/// the text: the value of a CSV cell for a table kept in memory
/// ([`crate::output::SolutionWriter::in_memory`]).
///
/// On the fast path of the formatters (`|x|·10^d < 2⁵²`, `d = decimals` clamped to
/// [`MAX_DECIMALS`]) the text is the decimal `±m / 10^d` with `m` from `round_scaled` (the
/// same rounding). `m ≤ 2⁵²` and `10^d ≤ 10¹⁵` are exact f64, so the division `m / 10^d`,
/// correctly rounded, is the f64 nearest to that decimal — the value a correctly rounded parser
/// gives (Clinger's fast path). A value printed as zero has no minus sign and reads as `+0`.
/// The other values (non-finite, `|x|·10^d ≥ 2⁵²`) are printed by `fixed_cold` and parsed.
///
/// ```
/// use scenarios::output::format::{fixed_value, push_fixed};
/// for (x, d) in [(30.527_984_123_456_7, 10), (-0.000_04, 4), (0.125, 2), (f64::NAN, 3)] {
///     let mut text = Vec::new();
///     push_fixed(&mut text, x, d);
///     let parsed: f64 = std::str::from_utf8(&text).unwrap().parse().unwrap();
///     assert_eq!(fixed_value(x, d).to_bits(), parsed.to_bits());
/// }
/// ```
#[allow(clippy::neg_cmp_op_on_partial_ord)]
#[inline]
pub fn fixed_value(x: f64, decimals: usize) -> f64 {
    let d = decimals.min(MAX_DECIMALS);
    let p10 = POW10[d];
    let ax = x.abs();
    let prod = ax * p10;
    // `!(prod < 2⁵²)`: also true for nan, as in `fixed_into`.
    if !(prod < TWO_POW_52) {
        return fixed_value_cold(x, d);
    }
    let m = round_scaled(ax, p10, prod);
    if m == 0 {
        return 0.0;
    }
    // `m ≤ 2⁵²`: exact as f64.
    let v = m as f64 / p10;
    if x.is_sign_negative() {
        -v
    } else {
        v
    }
}

/// The values [`fixed_value`] leaves to the text: printed by [`fixed_cold`], then parsed.
#[cold]
#[inline(never)]
fn fixed_value_cold(x: f64, decimals: usize) -> f64 {
    let mut text = Vec::new();
    fixed_cold(&mut text, 0, x, decimals);
    // `fixed_cold` prints `nan`, `inf`, `-inf` or core's decimal text, which all parse.
    std::str::from_utf8(&text).ok().and_then(|t| t.parse().ok()).unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic pseudo-random 64-bit values (xorshift64, Marsaglia 2003) from the seed `s`.
    fn xorshift(mut s: u64) -> impl FnMut() -> u64 {
        move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        }
    }

    fn fixed(x: f64, d: usize) -> String {
        let mut b = Vec::new();
        push_fixed(&mut b, x, d);
        String::from_utf8(b).unwrap()
    }

    /// Core's text for `x` with `d` decimals, without a minus sign on a value printed as zero.
    fn core_unsigned_zero(x: f64, d: usize) -> String {
        let std = format!("{:.*}", d, x);
        match std.strip_prefix('-') {
            Some(rest) if rest.bytes().all(|b| b == b'0' || b == b'.') => rest.to_string(),
            _ => std,
        }
    }

    #[test]
    fn output_format_simple_values() {
        assert_eq!(fixed(0.0, 3), "0.000");
        assert_eq!(fixed(-0.0, 3), "0.000");
        assert_eq!(fixed(-0.00001, 3), "0.000");
        assert_eq!(fixed(1.0, 0), "1");
        assert_eq!(fixed(-2.5, 1), "-2.5");
        assert_eq!(fixed(123.456789, 4), "123.4568");
        assert_eq!(fixed(-76.4664920059, 10), "-76.4664920059");
        assert_eq!(fixed(0.001, 4), "0.0010");
        assert_eq!(fixed(0.0001, 4), "0.0001");
        assert_eq!(fixed(9.99996, 4), "10.0000");
        // Exact ties go to even (as core does); near ties follow the exact value.
        assert_eq!(fixed(0.5, 0), "0");
        assert_eq!(fixed(1.5, 0), "2");
        assert_eq!(fixed(2.5, 0), "2");
        assert_eq!(fixed(0.125, 2), "0.12");
        assert_eq!(fixed(0.375, 2), "0.38");
        assert_eq!(fixed(-57593.65032534185, 10), "-57593.6503253418");
        assert_eq!(fixed(1.0005, 3), format!("{:.3}", 1.0005));
        assert_eq!(fixed(f64::NAN, 3), "nan");
        assert_eq!(fixed(f64::INFINITY, 3), "inf");
        assert_eq!(fixed(f64::NEG_INFINITY, 3), "-inf");
        assert_eq!(fixed(1e300, 2), format!("{:.2}", 1e300));
        assert_eq!(fixed(-1e300, 15), format!("{:.15}", -1e300));
        assert_eq!(fixed(1.25, 40), "1.250000000000000");
        let mut b = Vec::new();
        push_u64(&mut b, 0);
        b.push(b' ');
        push_u64(&mut b, u64::MAX);
        assert_eq!(String::from_utf8(b).unwrap(), format!("0 {}", u64::MAX));
    }

    #[test]
    fn output_format_swar_digits_are_exact() {
        // The two quotient lemmas of `bcd8`, on their whole ranges.
        for h in 0..10_000u64 {
            assert_eq!((h * 10_486) >> 20, h / 100, "{h}");
        }
        for y in 0..100u64 {
            assert_eq!((y * 103) >> 10, y / 10, "{y}");
        }
        // Every digit position at its every value, and chunks without leading zeros.
        let mut w = [0u8; WINDOW];
        for v in (0..E8 as u32).step_by(9_973).chain([0, 1, 9, 10, 99_999_999, 10_000_000, 9_999_999]) {
            assert_eq!((bcd8(v) + ASCII_ZEROS).to_le_bytes(), *format!("{v:08}").as_bytes(), "{v}");
            let n = put_up_to_8(&mut w, 3, v);
            assert_eq!(&w[3..3 + n], v.to_string().as_bytes(), "{v}");
        }
    }

    #[test]
    fn output_format_integers_at_every_power_of_ten() {
        let mut b = Vec::new();
        let mut check = |v: u64| {
            b.clear();
            push_u64(&mut b, v);
            assert_eq!(b, v.to_string().as_bytes());
        };
        check(0);
        for p in (0..20).map(|i| 10u64.pow(i)) {
            check(p);
            check(p - 1);
            check(p + 1);
        }
        check(u64::MAX);
        check(12_345);
        let mut ob = OutputBuffer::default();
        let mut l = ob.line();
        l.u64::<0>(7);
        l.u64::<b','>(1485);
        l.u64::<b' '>(10_000_000_000_000_000_000);
        drop(l);
        assert_eq!(ob.as_bytes(), b"7,1485 10000000000000000000");
    }

    #[test]
    fn output_format_matches_core_formatting() {
        // Deterministic pseudo-random values over many magnitudes (xorshift).
        let mut next = xorshift(0x9E37_79B9_7F4A_7C15);
        for _ in 0..50_000 {
            let mant = (next() >> 11) as f64 / (1u64 << 53) as f64;
            let exp = (next() % 16) as i32 - 8;
            let sign = if next().is_multiple_of(2) { 1.0 } else { -1.0 };
            // Every fourth value is a dyadic rational with few bits: many exact ties.
            let x = if next().is_multiple_of(4) {
                sign * (next() % 100_000) as f64 / f64::from(1u32 << (next() % 12))
            } else {
                sign * mant * 10f64.powi(exp)
            };
            let d = (next() % 16) as usize;
            let ours = fixed(x, d);
            let std = format!("{:.*}", d, x);
            let parsed: f64 = ours.parse().unwrap();
            let tol = 0.5 * 10f64.powi(-(d as i32)) * (1.0 + 1e-9) + x.abs() * 4.0 * f64::EPSILON;
            assert!((parsed - x).abs() <= tol, "{x} with {d}: {ours} (std {std})");
            // Same text as core's formatter, except no minus sign on a value printed as zero.
            assert_eq!(ours, core_unsigned_zero(x, d), "{x} with {d}");
            assert_eq!(ours.split('.').nth(1).map_or(0, str::len), d, "{ours}");
        }
    }

    #[test]
    fn output_format_run_formatters_match_core_at_every_width() {
        // Every decimals count and separator, on values that cross the chunk boundaries of the
        // integer part (10⁸) and of the scaled value (2⁵², 2⁵³), rounding carries into a new
        // digit, exact ties and near ties, written back to back into one (small) buffer that
        // has to grow, with a scale.
        let mut next = xorshift(0x2545_F491_4F6C_DD1D);
        let mut values = vec![
            0.0,
            -0.0,
            9.5,
            0.05,
            0.5,
            -0.5,
            1.5,
            99_999_999.999_999_99,
            100_000_000.0,
            -123_456_789.123,
            4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            9_007_199_254_740_991.0,
            9_007_199_254_740_992.0,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for _ in 0..4_000 {
            let mant = (next() >> 11) as f64 / (1u64 << 53) as f64;
            let exp = (next() % 24) as i32 - 8;
            let sign = if next().is_multiple_of(2) { 1.0 } else { -1.0 };
            values.push(sign * mant * 10f64.powi(exp));
            // Dyadic rationals (exact ties at some widths), and just below and above a rounding
            // boundary of some width.
            values.push(sign * (next() % 1_000_000) as f64 / f64::from(1u32 << (next() % 16)));
            let k = (next() % 1_000_000) as f64 + 0.5;
            let d = next() % 12;
            values.push(sign * k / 10f64.powi(d as i32) * (1.0 - f64::EPSILON));
            values.push(sign * k / 10f64.powi(d as i32) * (1.0 + f64::EPSILON));
        }
        let mut buf = OutputBuffer::with_capacity(16);
        for d in 0..=MAX_DECIMALS + 1 {
            for (sep, sep_str) in [(Separator::None, ""), (Separator::Space, " "), (Separator::Comma, ",")] {
                let f = run_formatter(d, sep);
                for scale in [1.0, 0.1] {
                    buf.clear();
                    let mut line = buf.line();
                    line.push(b'<');
                    f(&mut line, &values, scale);
                    line.push(b'>');
                    drop(line);
                    let mut expected = String::from("<");
                    for &v in &values {
                        let x = v * scale;
                        expected.push_str(sep_str);
                        let dd = d.min(MAX_DECIMALS);
                        expected.push_str(&if x.is_nan() {
                            "nan".to_string()
                        } else if x.is_infinite() {
                            if x > 0.0 { "inf" } else { "-inf" }.to_string()
                        } else {
                            core_unsigned_zero(x, dd)
                        });
                    }
                    expected.push('>');
                    let got = std::str::from_utf8(buf.as_bytes()).unwrap();
                    assert_eq!(got, expected, "{d} decimals");
                }
            }
        }
    }

    #[test]
    fn output_format_memoised_runs_match_plain_runs() {
        // Values repeated (same bits), changed, ±0, fallbacks (not kept) at every position,
        // with a scale; the memo is reused over many lines, as the writer does.
        let pool = [0.0, -0.0, 1.5, -2.25e-5, 99_999_999.999_999_99, 1e300, f64::NAN, f64::INFINITY, 7.0e-3];
        let mut next = xorshift(0x2545_F491_4F6C_DD1D);
        for d in [0, 3, 4, 6, 10, 15] {
            let f = run_formatter(d, Separator::Space);
            let g = memo_run_formatter(d, Separator::Space);
            let mut memo = vec![MemoText::default(); 5];
            let mut single = MemoText::default();
            let mut values = [0.0; 5];
            for _ in 0..2_000 {
                for v in values.iter_mut() {
                    if next().is_multiple_of(3) {
                        *v = pool[(next() % pool.len() as u64) as usize];
                    }
                }
                let mut plain = OutputBuffer::default();
                let mut line = plain.line();
                f(&mut line, &values, 0.1);
                f(&mut line, &values[..1], 1.0);
                drop(line);
                let mut memoised = OutputBuffer::default();
                let mut line = memoised.line();
                g(&mut line, &values, 0.1, &mut memo);
                line.push(b' ');
                match d {
                    0 => line.fixed_memo::<0, 0>(values[0], &mut single),
                    3 => line.fixed_memo::<3, 0>(values[0], &mut single),
                    4 => line.fixed_memo::<4, 0>(values[0], &mut single),
                    6 => line.fixed_memo::<6, 0>(values[0], &mut single),
                    10 => line.fixed_memo::<10, 0>(values[0], &mut single),
                    _ => line.fixed_memo::<15, 0>(values[0], &mut single),
                }
                drop(line);
                assert_eq!(
                    std::str::from_utf8(memoised.as_bytes()).unwrap(),
                    std::str::from_utf8(plain.as_bytes()).unwrap(),
                    "{d} decimals, {values:?}"
                );
            }
        }
    }

    #[test]
    fn output_format_fixed_value_is_the_parsed_text() {
        // Every decimals count, on values over many magnitudes, exact ties and values just
        // beside a rounding boundary, zeros of both signs, the fallbacks: the number kept in
        // memory has the bits of the printed text read back.
        let mut next = xorshift(0x6A09_E667_F3BC_C908);
        let mut values = vec![
            0.0,
            -0.0,
            -0.000_04,
            0.5,
            -2.5,
            0.125,
            9.999_96,
            4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            1e300,
            -1e300,
            f64::MIN_POSITIVE,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for _ in 0..20_000 {
            let mant = (next() >> 11) as f64 / (1u64 << 53) as f64;
            let exp = (next() % 24) as i32 - 10;
            let sign = if next().is_multiple_of(2) { 1.0 } else { -1.0 };
            values.push(sign * mant * 10f64.powi(exp));
            values.push(sign * (next() % 1_000_000) as f64 / f64::from(1u32 << (next() % 16)));
            let k = (next() % 1_000_000) as f64 + 0.5;
            let d = next() % 12;
            values.push(sign * k / 10f64.powi(d as i32) * (1.0 - f64::EPSILON));
            values.push(sign * k / 10f64.powi(d as i32) * (1.0 + f64::EPSILON));
        }
        let mut text = Vec::new();
        for d in 0..=MAX_DECIMALS + 1 {
            for &x in &values {
                text.clear();
                push_fixed(&mut text, x, d);
                let t = std::str::from_utf8(&text).unwrap();
                let parsed: f64 = t.parse().unwrap();
                let got = fixed_value(x, d);
                assert!(
                    got.to_bits() == parsed.to_bits() || (got.is_nan() && parsed.is_nan()),
                    "{x:e} with {d} decimals: {t} reads {parsed:e}, fixed_value {got:e}"
                );
            }
        }
    }

    #[test]
    fn output_format_line_fixed_matches_push_fixed() {
        // The compile-time formatters of the writers' `.nav` columns, next to each other.
        let values =
            [345_600.005, 30.527_984_123_456, -114.355_671_234_567, 28.123_45, -0.000_04, 179.999_999_5];
        let mut buf = OutputBuffer::default();
        let mut line = buf.line();
        for &x in &values {
            line.fixed::<6, b' '>(x);
            line.fixed::<10, b','>(x);
            line.fixed::<4, 0>(x);
            line.fixed::<0, b' '>(x);
        }
        drop(line);
        let mut expected = Vec::new();
        for &x in &values {
            for (d, sep) in [(6, " "), (10, ","), (4, ""), (0, " ")] {
                expected.extend_from_slice(sep.as_bytes());
                push_fixed(&mut expected, x, d);
            }
        }
        assert_eq!(buf.as_bytes(), expected.as_slice());
    }
}

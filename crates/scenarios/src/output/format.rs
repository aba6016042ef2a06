//! Allocation-free number formatting into a reused byte buffer (the writers' hot path).
//!
//! Fixed-point output is produced from integer arithmetic: `x` is scaled by `10^decimals`,
//! rounded to the nearest integer and printed as digits. The rounding is that of the exact
//! product (ties, which the product's rounding error could hide, are resolved with a fused
//! multiply-add; exact ties go to even), so the output is the correctly rounded decimal, the
//! same text as `format!("{:.*}", decimals, x)`. Values whose scaled magnitude does not fit an
//! exact integer (≥ 2⁵³) fall back to `core`'s formatter, which also works on the stack.

use std::io::Write as _;

/// Largest number of decimals [`push_fixed`] accepts (more are clamped).
pub const MAX_DECIMALS: usize = 15;

const POW10: [f64; MAX_DECIMALS + 1] =
    [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15];

/// `(m / 10^d, m % 10^d)` with a constant divisor per `d`, so that the compiler replaces the
/// 64-bit division by a multiplication.
#[inline]
fn split_pow10(m: u64, d: usize) -> (u64, u64) {
    #[inline(always)]
    fn qr<const P: u64>(m: u64) -> (u64, u64) {
        (m / P, m % P)
    }
    match d {
        0 => (m, 0),
        1 => qr::<10>(m),
        2 => qr::<100>(m),
        3 => qr::<1_000>(m),
        4 => qr::<10_000>(m),
        5 => qr::<100_000>(m),
        6 => qr::<1_000_000>(m),
        7 => qr::<10_000_000>(m),
        8 => qr::<100_000_000>(m),
        9 => qr::<1_000_000_000>(m),
        10 => qr::<10_000_000_000>(m),
        11 => qr::<100_000_000_000>(m),
        12 => qr::<1_000_000_000_000>(m),
        13 => qr::<10_000_000_000_000>(m),
        14 => qr::<100_000_000_000_000>(m),
        _ => qr::<1_000_000_000_000_000>(m),
    }
}

/// 2⁵³: every integer below it is exactly representable in an f64.
const EXACT_INT_LIMIT: f64 = 9_007_199_254_740_992.0;

/// "00" to "99".
const DIGIT_PAIRS: &[u8; 200] = b"\
0001020304050607080910111213141516171819\
2021222324252627282930313233343536373839\
4041424344454647484950515253545556575859\
6061626364656667686970717273747576777879\
8081828384858687888990919293949596979899";

/// 10⁰ … 10¹⁹ (every power of ten that fits a `u64`).
const POW10_U64: [u64; 20] = {
    let mut t = [1u64; 20];
    let mut i = 1;
    while i < 20 {
        t[i] = t[i - 1] * 10;
        i += 1;
    }
    t
};

/// Number of decimal digits of `v` (1 for 0): ⌊log₁₀ v⌋ + 1 from the bit length
/// (log₁₀ 2 ≈ 1233 / 4096) and one comparison.
#[inline]
fn decimal_len(v: u64) -> usize {
    let bits = (64 - (v | 1).leading_zeros()) as usize;
    let t = (bits * 1233) >> 12;
    t + 1 - usize::from((v | 1) < POW10_U64[t])
}

/// Bytes reserved for one formatted number (sign, 20 integer digits, point, 15 decimals, room).
const SCRATCH: usize = 48;

/// Writes the digits of `v` so that the last one is at `end − 1`, going left; digits to the
/// left of the most significant one are left as they are.
#[inline]
fn digits_backward(out: &mut [u8], end: usize, mut v: u64) {
    let mut i = end;
    while v >= 100 {
        // `v % 100` < 100: the index is in range and the cast cannot truncate.
        let pair = (v % 100) as usize * 2;
        v /= 100;
        i -= 2;
        out[i..i + 2].copy_from_slice(&DIGIT_PAIRS[pair..pair + 2]);
    }
    if v >= 10 {
        let pair = v as usize * 2;
        i -= 2;
        out[i..i + 2].copy_from_slice(&DIGIT_PAIRS[pair..pair + 2]);
    } else {
        out[i - 1] = b'0' + v as u8;
    }
}

/// Grows `buf` by [`SCRATCH`] bytes of `'0'` (one fixed-size fill, no `memcpy` call for a
/// few bytes) and returns where they start. The number is then written in place, byte by
/// byte, and the buffer truncated to its end: nothing is read back, so there is no
/// store-to-load forwarding stall as with a scratch array copied after its byte stores.
#[inline(always)]
fn open_scratch(buf: &mut Vec<u8>) -> usize {
    let l = buf.len();
    buf.resize(l + SCRATCH, b'0');
    l
}

/// Appends the decimal digits of `v`.
#[inline]
pub fn push_u64(buf: &mut Vec<u8>, v: u64) {
    let start = open_scratch(buf);
    let n = decimal_len(v);
    digits_backward(&mut buf[start..], n, v);
    buf.truncate(start + n);
}

/// Appends `x` in fixed-point notation with exactly `decimals` digits after the point
/// (`nan`, `inf`, `-inf` for non-finite values). A value that rounds to zero prints without a
/// minus sign.
#[inline]
pub fn push_fixed(buf: &mut Vec<u8>, x: f64, decimals: usize) {
    if !x.is_finite() {
        let s: &[u8] = if x.is_nan() {
            b"nan"
        } else if x > 0.0 {
            b"inf"
        } else {
            b"-inf"
        };
        buf.extend_from_slice(s);
        return;
    }
    let decimals = decimals.min(MAX_DECIMALS);
    let ax = x.abs();
    let p10 = POW10[decimals];
    let prod = ax * p10;
    if prod >= EXACT_INT_LIMIT {
        // Writing into a Vec<u8> cannot fail; core's float formatting does not allocate.
        let _ = write!(buf, "{:.*}", decimals, x);
        return;
    }
    // Round the exact product ax·10^d (not the rounded `prod`) to the nearest integer. Below
    // 2⁵³, the floor and `prod − floor` are exact, and the rounding of the product is monotone,
    // so only an apparent tie (`frac == 0.5`) can hide which side the exact product is on; the
    // fused multiply-add gives the product's rounding error exactly (10^d ≤ 10¹⁵ is exact).
    // Truncation is the floor here (0 ≤ prod < 2⁵³) and one instruction, unlike `floor`
    // without SSE4.1.
    // Through i64 (0 ≤ prod < 2⁵³ fits): one conversion instruction each way on x86-64,
    // where the u64 ones are sequences with a branch.
    let int_i = prod as i64;
    let fl = int_i as f64;
    let int = int_i as u64;
    let frac = prod - fl;
    let up = if frac != 0.5 {
        frac > 0.5
    } else {
        let err = ax.mul_add(p10, -prod);
        // An exact tie rounds half to even, as core's formatter does.
        err > 0.0 || (err == 0.0 && int % 2 == 1)
    };
    let m = int + u64::from(up);
    // The number is laid out in a zero-filled scratch at the end of `buf`: [-]whole[.fraction],
    // the fraction's leading zeros being the scratch's own (m < 2⁵³: at most 1 + 16 + 1 + 15
    // bytes).
    let start = open_scratch(buf);
    let out = &mut buf[start..];
    let mut len = 0;
    if m != 0 && x < 0.0 {
        out[0] = b'-';
        len = 1;
    }
    let (whole, fraction) = split_pow10(m, decimals);
    len += decimal_len(whole);
    digits_backward(out, len, whole);
    if decimals > 0 {
        out[len] = b'.';
        len += 1 + decimals;
        digits_backward(out, len, fraction);
    }
    buf.truncate(start + len);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixed(x: f64, d: usize) -> String {
        let mut b = Vec::new();
        push_fixed(&mut b, x, d);
        String::from_utf8(b).unwrap()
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
        let mut b = Vec::new();
        push_u64(&mut b, 0);
        b.push(b' ');
        push_u64(&mut b, u64::MAX);
        assert_eq!(String::from_utf8(b).unwrap(), format!("0 {}", u64::MAX));
    }

    #[test]
    fn output_format_decimal_len_at_every_power_of_ten() {
        assert_eq!(decimal_len(0), 1);
        for (i, &p) in POW10_U64.iter().enumerate() {
            assert_eq!(decimal_len(p), i + 1, "10^{i}");
            if p > 1 {
                assert_eq!(decimal_len(p - 1), i, "10^{i} - 1");
            }
        }
        assert_eq!(decimal_len(u64::MAX), 20);
        let mut b = Vec::new();
        for v in [0, 9, 10, 99, 100, 12_345, 10_000_000_000_000_000_000, u64::MAX] {
            b.clear();
            push_u64(&mut b, v);
            assert_eq!(b, v.to_string().as_bytes());
        }
    }

    #[test]
    fn output_format_matches_core_formatting() {
        // Deterministic pseudo-random values over many magnitudes (xorshift).
        let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for _ in 0..50_000 {
            let mant = (next() >> 11) as f64 / (1u64 << 53) as f64;
            let exp = (next() % 16) as i32 - 8;
            let sign = if next() % 2 == 0 { 1.0 } else { -1.0 };
            // Every fourth value is a dyadic rational with few bits: many exact ties.
            let x = if next() % 4 == 0 {
                sign * (next() % 100_000) as f64 / f64::from(1u32 << (next() % 12))
            } else {
                sign * mant * 10f64.powi(exp)
            };
            let d = (next() % 13) as usize;
            let ours = fixed(x, d);
            let std = format!("{:.*}", d, x);
            let parsed: f64 = ours.parse().unwrap();
            let tol = 0.5 * 10f64.powi(-(d as i32)) * (1.0 + 1e-9) + x.abs() * 4.0 * f64::EPSILON;
            assert!((parsed - x).abs() <= tol, "{x} with {d}: {ours} (std {std})");
            // Same text as core's formatter, except no minus sign on a value printed as zero.
            let std_unsigned_zero = match std.strip_prefix('-') {
                Some(rest) if rest.bytes().all(|b| b == b'0' || b == b'.') => rest.to_string(),
                _ => std.clone(),
            };
            assert_eq!(ours, std_unsigned_zero, "{x} with {d}");
            assert_eq!(ours.split('.').nth(1).map_or(0, str::len), d, "{ours}");
        }
    }
}

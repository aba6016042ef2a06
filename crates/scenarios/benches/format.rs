//! Number formatting of the per-epoch solution files (criterion): the previous formatter
//! (`old_push_fixed`, copied below as the baseline) against the current ones, on the 46 values
//! per epoch of the KF-GINS 21-state job (`solution.nav`, `solution_std.txt`,
//! `solution_imu_err.txt`), with the columns' real decimals (see `output/columns.rs` and
//! `output/writer.rs`).
//!
//! - `format/*`: the three lines of each epoch, each into a reused line buffer:
//!   `old_push_fixed` (one call per value, decimals at run time, `Vec<u8>`, separators pushed
//!   apart), the current `push_fixed` (same interface), and the writer's formatters
//!   (`Line::fixed_run` with compile-time decimals and separator for the `.nav` columns, one
//!   `run_formatter` per run of columns of the other lines, into `OutputBuffer`s). Throughput
//!   is values per second: ns/value = time / (512 epochs × 46 values = 23 552).
//! - `run/*`: one column type at a time, 1024 values per call, current against old.
//! - `lines/*`: the same lines as the writers append them to their files: before, into a line
//!   `Vec<u8>` then copied into the file buffer (standing for `BufWriter::write_all`); now,
//!   directly into the file's `OutputBuffer`.
//!
//! Every variant is checked to produce the same bytes before timing.
//!
//! Run: `cargo bench -p scenarios --bench format --features bench` (add `-- --quick` for a
//! short run; the feature brings criterion, which `cargo test` does not compile).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use scenarios::output::format::{
    memo_run_formatter, push_fixed, run_formatter, MemoRunFormatter, MemoText, OutputBuffer, RunFormatter,
    Separator,
};
use std::hint::black_box;

// ---------------------------------------------------------------------------------------------
// The previous implementation (baseline), verbatim apart from names.

mod old {
    use std::io::Write as _;

    pub const MAX_DECIMALS: usize = 15;

    const POW10: [f64; MAX_DECIMALS + 1] =
        [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15];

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

    const EXACT_INT_LIMIT: f64 = 9_007_199_254_740_992.0;

    const DIGIT_PAIRS: &[u8; 200] = b"\
0001020304050607080910111213141516171819\
2021222324252627282930313233343536373839\
4041424344454647484950515253545556575859\
6061626364656667686970717273747576777879\
8081828384858687888990919293949596979899";

    const POW10_U64: [u64; 20] = {
        let mut t = [1u64; 20];
        let mut i = 1;
        while i < 20 {
            t[i] = t[i - 1] * 10;
            i += 1;
        }
        t
    };

    #[inline]
    fn decimal_len(v: u64) -> usize {
        let bits = (64 - (v | 1).leading_zeros()) as usize;
        let t = (bits * 1233) >> 12;
        t + 1 - usize::from((v | 1) < POW10_U64[t])
    }

    const SCRATCH: usize = 48;

    #[inline]
    fn digits_backward(out: &mut [u8], end: usize, mut v: u64) {
        let mut i = end;
        while v >= 100 {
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

    #[inline(always)]
    fn open_scratch(buf: &mut Vec<u8>) -> usize {
        let l = buf.len();
        buf.resize(l + SCRATCH, b'0');
        l
    }

    #[inline]
    pub fn push_u64(buf: &mut Vec<u8>, v: u64) {
        let start = open_scratch(buf);
        let n = decimal_len(v);
        digits_backward(&mut buf[start..], n, v);
        buf.truncate(start + n);
    }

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
            let _ = write!(buf, "{:.*}", decimals, x);
            return;
        }
        let int_i = prod as i64;
        let fl = int_i as f64;
        let int = int_i as u64;
        let frac = prod - fl;
        let up = if frac != 0.5 {
            frac > 0.5
        } else {
            let err = ax.mul_add(p10, -prod);
            err > 0.0 || (err == 0.0 && int % 2 == 1)
        };
        let m = int + u64::from(up);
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
}

// ---------------------------------------------------------------------------------------------
// Realistic epochs.

/// Decimals of the columns of one epoch (`solution.nav` after the week, `solution_std.txt`,
/// `solution_imu_err.txt`), as the writer prints the KF-GINS 21-state layout.
const NAV_DECIMALS: [usize; 10] = [6, 10, 10, 4, 4, 4, 4, 6, 6, 6];
const STD_DECIMALS: [usize; 22] = [6, 4, 4, 4, 4, 4, 4, 6, 6, 6, 4, 4, 4, 3, 3, 3, 3, 3, 3, 3, 3, 3];
const IMU_DECIMALS: [usize; 13] = [6, 4, 4, 4, 3, 3, 3, 3, 3, 3, 3, 3, 3];
/// Values per epoch: the week and the three lines.
const VALUES_PER_EPOCH: usize = 1 + NAV_DECIMALS.len() + STD_DECIMALS.len() + IMU_DECIMALS.len();
const EPOCHS: usize = 512;

struct Epoch {
    week: u64,
    nav: [f64; 10],
    std: [f64; 22],
    imu: [f64; 13],
}

fn epochs() -> Vec<Epoch> {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut u = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..EPOCHS)
        .map(|i| {
            let sow = 345_600.005 + 0.005 * i as f64;
            let mut sym = |a: f64| a * (2.0 * u() - 1.0);
            let nav = [
                sow,
                30.527_984_123_456 + sym(0.05),
                114.355_671_234_567 + sym(0.05),
                28.1234 + sym(20.0),
                sym(12.3456),
                sym(12.3456),
                sym(0.5),
                sym(2.0),
                sym(2.0),
                sym(179.123_456),
            ];
            let mut pos = |a: f64| a * (0.05 + u());
            let std = [
                sow,
                pos(0.2),
                pos(0.2),
                pos(0.3),
                pos(0.05),
                pos(0.05),
                pos(0.03),
                pos(0.06),
                pos(0.06),
                pos(1.2),
                pos(20.0),
                pos(20.0),
                pos(55.0),
                pos(600.0),
                pos(600.0),
                pos(700.0),
                pos(1000.0),
                pos(1000.0),
                pos(1000.0),
                pos(1000.0),
                pos(1000.0),
                pos(800.0),
            ];
            let mut sym = |a: f64| a * (2.0 * u() - 1.0);
            let imu = [
                sow,
                sym(25.0),
                sym(25.0),
                sym(123.456),
                sym(400.0),
                sym(400.0),
                sym(400.0),
                sym(200.0),
                sym(200.0),
                sym(250.0),
                sym(1234.5),
                sym(100.0),
                sym(500.0),
            ];
            Epoch { week: 2_300, nav, std, imu }
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// The variants.

/// The column runs of the `_std` and `_imu_err` lines after the time: (first, count,
/// decimals); the writer prints each run through one run formatter with the unit's scale,
/// a run being a block or consecutive blocks with the same scale and decimals (`pos` and
/// `vel`; the gyro and accel scale factors, both ppm).
const STD_BLOCKS: [(usize, usize, usize); 5] = [(1, 6, 4), (7, 3, 6), (10, 3, 4), (13, 3, 3), (16, 6, 3)];
const IMU_BLOCKS: [(usize, usize, usize); 3] = [(1, 3, 4), (4, 3, 3), (7, 6, 3)];
/// Scale of the blocks (the writer multiplies every σ and nominal value by its unit's scale;
/// the values here are already in output units).
const SCALE: f64 = 1.0;

/// The previous writer's way: per-value calls with run-time decimals (and the scale product
/// for the block columns) into a line `Vec<u8>`; each line goes to `sink`. Generic over the
/// functions (passed as function items), so that they are inlined as in the writer.
fn lines_vec(
    ep: &Epoch,
    line: &mut Vec<u8>,
    sink: &mut impl FnMut(&[u8]),
    push_u64: impl Fn(&mut Vec<u8>, u64),
    push_fixed: impl Fn(&mut Vec<u8>, f64, usize),
) {
    line.clear();
    push_u64(line, ep.week);
    for (&x, &d) in ep.nav.iter().zip(&NAV_DECIMALS) {
        line.push(b' ');
        push_fixed(line, x, d);
    }
    line.push(b'\n');
    sink(line);
    for (values, decimals) in [(&ep.std[..], &STD_DECIMALS[..]), (&ep.imu[..], &IMU_DECIMALS[..])] {
        line.clear();
        push_fixed(line, values[0], decimals[0]);
        for (&x, &d) in values[1..].iter().zip(&decimals[1..]) {
            line.push(b' ');
            push_fixed(line, x * SCALE, d);
        }
        line.push(b'\n');
        sink(line);
    }
}

/// The run formatters of the blocks of the `_std` and `_imu_err` lines.
struct Blocks {
    std: Vec<(usize, usize, RunFormatter)>,
    imu: Vec<(usize, usize, RunFormatter)>,
}

fn blocks() -> Blocks {
    let line = |b: &[(usize, usize, usize)]| {
        b.iter().map(|&(first, n, d)| (first, n, run_formatter(d, Separator::Space))).collect()
    };
    Blocks { std: line(&STD_BLOCKS), imu: line(&IMU_BLOCKS) }
}

/// The current writer's way, into `nav`, `std`, `imu`: the `.nav` line as runs with
/// compile-time decimals (the time, lat/lon, h and velocity, angles), the others with the time
/// then one run formatter per run of columns.
fn lines_writer(
    ep: &Epoch,
    b: &Blocks,
    nav: &mut OutputBuffer,
    std: &mut OutputBuffer,
    imu: &mut OutputBuffer,
) {
    let n = &ep.nav;
    let mut l = nav.line();
    l.u64::<0>(ep.week);
    l.fixed_run::<6, b' '>(&[n[0]], 1.0);
    l.fixed_run::<10, b' '>(&[n[1], n[2]], 1.0);
    l.fixed_run::<4, b' '>(&[n[3], n[4], n[5], n[6]], 1.0);
    l.fixed_run::<6, b' '>(&n[7..10], 1.0);
    l.push(b'\n');
    drop(l);
    for (buf, values, blocks) in [(std, &ep.std[..], &b.std), (imu, &ep.imu[..], &b.imu)] {
        let mut l = buf.line();
        l.fixed_run::<6, 0>(&[values[0]], 1.0);
        for &(first, n, f) in blocks {
            f(&mut l, &values[first..first + n], SCALE);
        }
        l.push(b'\n');
    }
}

/// [`lines_writer`] as the writer does it now: the time formatted once (memoised) for the three
/// lines, the `_imu_err` values memoised per column (here they change at every epoch: the cost
/// of the misses).
fn lines_writer_memo(
    ep: &Epoch,
    b: &MemoBlocks,
    memo: &mut Memo,
    nav: &mut OutputBuffer,
    std: &mut OutputBuffer,
    imu: &mut OutputBuffer,
) {
    let n = &ep.nav;
    let mut l = nav.line();
    l.u64::<0>(ep.week);
    l.push(b' ');
    l.fixed_memo::<6, 0>(n[0], &mut memo.time);
    l.fixed_run::<10, b' '>(&[n[1], n[2]], 1.0);
    l.fixed_run::<4, b' '>(&[n[3], n[4], n[5], n[6]], 1.0);
    l.fixed_run::<6, b' '>(&n[7..10], 1.0);
    l.push(b'\n');
    drop(l);
    // The three lines of an epoch have the same time.
    let mut l = std.line();
    l.fixed_memo::<6, 0>(ep.std[0], &mut memo.time);
    for &(first, n, f) in &b.std {
        f(&mut l, &ep.std[first..first + n], SCALE);
    }
    l.push(b'\n');
    drop(l);
    let mut l = imu.line();
    l.fixed_memo::<6, 0>(ep.imu[0], &mut memo.time);
    for &(first, n, f) in &b.imu {
        f(&mut l, &ep.imu[first..first + n], SCALE, &mut memo.imu[first..first + n]);
    }
    l.push(b'\n');
}

/// The runs of [`Blocks`], the `_imu_err` ones memoised.
struct MemoBlocks {
    std: Vec<(usize, usize, RunFormatter)>,
    imu: Vec<(usize, usize, MemoRunFormatter)>,
}

fn memo_blocks() -> MemoBlocks {
    MemoBlocks {
        std: STD_BLOCKS.iter().map(|&(first, n, d)| (first, n, run_formatter(d, Separator::Space))).collect(),
        imu: IMU_BLOCKS
            .iter()
            .map(|&(first, n, d)| (first, n, memo_run_formatter(d, Separator::Space)))
            .collect(),
    }
}

/// The writer's memoised texts.
struct Memo {
    time: MemoText,
    imu: [MemoText; 13],
}

/// Stands for the files' write buffers: emptied when full.
const FILE_BYTES: usize = 1 << 18;

fn bench(c: &mut Criterion) {
    let eps = epochs();
    let b = blocks();

    // Same bytes from every variant.
    let mut reference = [Vec::new(), Vec::new(), Vec::new()];
    let mut line = Vec::new();
    for ep in &eps {
        let mut k = 0;
        let mut sink = |l: &[u8]| {
            reference[k].extend_from_slice(l);
            k += 1;
        };
        lines_vec(ep, &mut line, &mut sink, old::push_u64, old::push_fixed);
    }
    let mut got = [Vec::new(), Vec::new(), Vec::new()];
    for ep in &eps {
        let mut k = 0;
        let mut sink = |l: &[u8]| {
            got[k].extend_from_slice(l);
            k += 1;
        };
        lines_vec(ep, &mut line, &mut sink, scenarios::output::format::push_u64, push_fixed);
    }
    assert!(got == reference, "push_fixed differs from the old formatter");
    let mut files = [(); 3].map(|_| OutputBuffer::with_capacity(FILE_BYTES + 4096));
    for ep in &eps {
        let [nav, std, imu] = &mut files;
        lines_writer(ep, &b, nav, std, imu);
    }
    for (new, old) in files.iter().zip(&reference) {
        assert!(new.as_bytes() == old.as_slice(), "the writer's formatters differ from the old formatter");
    }
    let mb = memo_blocks();
    let mut memo = Memo { time: MemoText::default(), imu: [MemoText::default(); 13] };
    let mut files = [(); 3].map(|_| OutputBuffer::with_capacity(FILE_BYTES + 4096));
    for ep in &eps {
        let [nav, std, imu] = &mut files;
        lines_writer_memo(ep, &mb, &mut memo, nav, std, imu);
    }
    for (new, old) in files.iter().zip(&reference) {
        assert!(new.as_bytes() == old.as_slice(), "the memoised formatters differ from the old formatter");
    }

    let mut g = c.benchmark_group("format");
    g.throughput(Throughput::Elements((EPOCHS * VALUES_PER_EPOCH) as u64));
    g.bench_function("old_push_fixed", |bch| {
        let mut line = Vec::with_capacity(1024);
        bch.iter(|| {
            for ep in &eps {
                lines_vec(ep, &mut line, &mut |l| _ = black_box(l), old::push_u64, old::push_fixed);
            }
        })
    });
    g.bench_function("push_fixed", |bch| {
        let mut line = Vec::with_capacity(1024);
        bch.iter(|| {
            for ep in &eps {
                lines_vec(
                    ep,
                    &mut line,
                    &mut |l| _ = black_box(l),
                    scenarios::output::format::push_u64,
                    push_fixed,
                );
            }
        })
    });
    g.bench_function("writer_formatters", |bch| {
        let mut lines = [(); 3].map(|_| OutputBuffer::with_capacity(1024));
        bch.iter(|| {
            for ep in &eps {
                for l in &mut lines {
                    l.clear();
                }
                let [nav, std, imu] = &mut lines;
                lines_writer(ep, &b, nav, std, imu);
                black_box(&lines);
            }
        })
    });
    g.bench_function("writer_formatters_memo", |bch| {
        let mut lines = [(); 3].map(|_| OutputBuffer::with_capacity(1024));
        let mut memo = Memo { time: MemoText::default(), imu: [MemoText::default(); 13] };
        bch.iter(|| {
            for ep in &eps {
                for l in &mut lines {
                    l.clear();
                }
                let [nav, std, imu] = &mut lines;
                lines_writer_memo(ep, &mb, &mut memo, nav, std, imu);
                black_box(&lines);
            }
        })
    });
    g.finish();

    let mut g = c.benchmark_group("lines");
    g.throughput(Throughput::Elements((EPOCHS * VALUES_PER_EPOCH) as u64));
    g.bench_function("old_line_then_copy", |bch| {
        let mut line = Vec::with_capacity(1024);
        let mut files = [(); 3].map(|_| Vec::<u8>::with_capacity(FILE_BYTES + 4096));
        bch.iter(|| {
            for ep in &eps {
                let mut k = 0;
                let mut sink = |l: &[u8]| {
                    let file = &mut files[k];
                    if file.len() + l.len() > FILE_BYTES {
                        black_box(&file[..]);
                        file.clear();
                    }
                    file.extend_from_slice(l);
                    k += 1;
                };
                lines_vec(ep, &mut line, &mut sink, old::push_u64, old::push_fixed);
            }
        })
    });
    g.bench_function("writer_direct", |bch| {
        let mut files = [(); 3].map(|_| OutputBuffer::with_capacity(FILE_BYTES + 4096));
        bch.iter(|| {
            for ep in &eps {
                let [nav, std, imu] = &mut files;
                lines_writer(ep, &b, nav, std, imu);
                for file in &mut files {
                    if file.len() >= FILE_BYTES {
                        black_box(file.as_bytes());
                        file.clear();
                    }
                }
            }
        })
    });
    g.finish();
}

/// One column type at a time: 1024 values of a typical magnitude through one run formatter
/// (`run/d{decimals}_{magnitude}`), and through `old_push_fixed` for comparison.
fn bench_columns(c: &mut Criterion) {
    let mut s: u64 = 0x2545_F491_4F6C_DD1D;
    let mut u = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let cases: [(&str, usize, f64, f64); 6] = [
        ("d3_ppm", 3, 0.0, 1000.0),
        ("d4_velocity", 4, 0.0, 12.0),
        ("d6_angle", 6, 0.0, 90.0),
        ("d6_yaw", 6, 0.0, 180.0),
        ("d6_time", 6, 345_600.0, 3600.0),
        ("d10_lon", 10, 114.355, 0.05),
    ];
    let mut g = c.benchmark_group("run");
    g.throughput(Throughput::Elements(1024));
    for (name, d, center, spread) in cases {
        let values: Vec<f64> = (0..1024).map(|_| center + spread * (2.0 * u() - 1.0)).collect();
        let f = run_formatter(d, Separator::Space);
        let mut buf = OutputBuffer::with_capacity(64 << 10);
        g.bench_function(name, |bch| {
            bch.iter(|| {
                buf.clear();
                f(&mut buf.line(), &values, SCALE);
                black_box(buf.as_bytes());
            })
        });
        let mut line = Vec::with_capacity(64 << 10);
        g.bench_function(format!("{name}_old"), |bch| {
            bch.iter(|| {
                line.clear();
                for &x in &values {
                    line.push(b' ');
                    old::push_fixed(&mut line, x * SCALE, d);
                }
                black_box(&line);
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench, bench_columns);
criterion_main!(benches);

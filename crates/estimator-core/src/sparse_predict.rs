//! The covariance prediction P ← Φ M Φᵀ + ½Q, M = P + ½Q (paper eq. 6–7, trapezoid noise)
//! over the nonzero entries of Φ only, for states of at most [`MAX_SPARSE_DIM`] components.
//!
//! The nonzero pattern of Φ is compared with the previous one at every call and the plan of
//! the product (which rows are coupled, where their nonzeros are) is rebuilt only when it
//! changes. Rows with a nonzero off the diagonal are *coupled* (c); the others are *diagonal*
//! (u, Φ_uu = d_u and nothing else: the bias and scale-factor states of an INS,
//! d = 1 − dt/τ). Then Φ M Φᵀ has three kinds of entries:
//!
//! - (Φ M Φᵀ)_uv = d_u M_uv d_v;
//! - (Φ M Φᵀ)_{u c_a} = d_u (M Φ_cᵀ)_{u a};
//! - (Φ M Φᵀ)_{c_a c_b} = (Φ_c M Φ_cᵀ)_ab,
//!
//! and only the coupled block needs products. For the 21-state INS (9 coupled rows with 83 of
//! Φ's 95 nonzeros) that is 83 × 24 + 83 × 12 multiply-adds instead of 2 × 21³ for the dense
//! product.
//!
//! Two instances of the same code: one with separate multiplications and additions (any
//! x86-64 or other target) and one compiled for AVX2 + FMA with fused multiply-adds, chosen at
//! run time. They differ by rounding only (the fused one rounds once per multiply-add), so a
//! run on a CPU without FMA can differ from one with FMA in the last bits; on one machine the
//! results are the same whatever the thread count.

/// Largest state dimension of the sparse product (larger ones use the dense products).
pub(crate) const MAX_SPARSE_DIM: usize = 32;

/// [`PhiPattern::slot`] of a row whose only nonzero entry, if any, is on the diagonal.
const DIAGONAL_ROW: u8 = u8::MAX;

/// The nonzero pattern of an n × n matrix Φ (one flag per entry, column-major), the plan of
/// the sparse product built from it, and the product's work buffers, whose columns are padded
/// to a multiple of 4 rows (LD).
#[derive(Debug, Clone, Default)]
pub(crate) struct PhiPattern {
    n: usize,
    /// All ones for a nonzero entry, 0 for a zero (64-bit flags: the lanes of a vector
    /// comparison, compared with them by one exclusive or, without packing).
    nonzero: Vec<u64>,
    nnz: usize,
    /// The coupled rows, ascending.
    coupled: Vec<u8>,
    /// For every row, its index in `coupled`, or [`DIAGONAL_ROW`].
    slot: Vec<u8>,
    /// For every column j, the index in `coupled` of the first coupled row ≥ j (`coupled.len()`
    /// if none): the coupled rows of the lower triangle of column j.
    first_below: Vec<u8>,
    /// The nonzeros of the coupled rows, row after row (`start[a]..start[a + 1]` for row
    /// `coupled[a]`): the index of the entry in Φ (column-major) and the offset j·LD of its
    /// column j in the work buffers M and W (columns of LD entries).
    entries: Vec<(u32, u32)>,
    start: Vec<usize>,
    /// Work buffers, columns of LD: M = P + ½Q (n columns); Wᵀ = M Φ_cᵀ (column a for coupled
    /// row a; LD columns, the last ones padding for the 4 × 4 tiles of step 3); W = Φ_c M
    /// (column j holds the r entries of column j; LD columns); Z = W Φ_cᵀ (r × r; n columns).
    m: Vec<f64>,
    wt: Vec<f64>,
    w: Vec<f64>,
    z: Vec<f64>,
}

/// The flag of [`PhiPattern::nonzero`] for an entry v: all ones if v ≠ 0 (the lane of a vector
/// comparison), else 0.
#[inline(always)]
fn nonzero_flag(v: f64) -> u64 {
    if v != 0.0 {
        u64::MAX
    } else {
        0
    }
}

/// Multiply-add of the kernel: `madd(a, b, c) = a·b + c`, separate or fused; and the 4 × 4
/// tile transpose of steps 3 and 5 (shuffles in the AVX2 instance).
trait MulAdd {
    fn madd(a: f64, b: f64, c: f64) -> f64;

    /// Writes the transpose of the 4 × 4 tile whose column t is `src[t * ss..t * ss + 4]` into
    /// `dst[s * ds..s * ds + 4]` for the `cols` ≤ 4 first columns s of the transpose.
    ///
    /// # Safety
    ///
    /// `src + t * ss + 0..4` (t < 4) readable and `dst + s * ds + 0..4` (s < `cols`) writable
    /// (all 16 entries are read before the first one is written).
    #[inline(always)]
    unsafe fn transpose4(src: *const f64, ss: usize, dst: *mut f64, ds: usize, cols: usize) {
        let mut t = [[0.0; 4]; 4];
        for (c, tc) in t.iter_mut().enumerate() {
            for (i, v) in tc.iter_mut().enumerate() {
                // SAFETY: readable by the contract.
                *v = unsafe { *src.add(c * ss + i) };
            }
        }
        for s in 0..cols.min(4) {
            for (c, tc) in t.iter().enumerate() {
                // SAFETY: writable by the contract.
                unsafe { *dst.add(s * ds + c) = tc[s] };
            }
        }
    }
}

/// Two roundings (every target).
struct Separate;

impl MulAdd for Separate {
    #[inline(always)]
    fn madd(a: f64, b: f64, c: f64) -> f64 {
        a * b + c
    }
}

/// One rounding; only used inside functions compiled with the `fma` target feature, where
/// `mul_add` is one instruction (elsewhere it would be a slow library call).
#[cfg(target_arch = "x86_64")]
struct Fused;

#[cfg(target_arch = "x86_64")]
impl MulAdd for Fused {
    #[inline(always)]
    fn madd(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }

    /// Four unaligned loads, four in-lane unpacks, four lane permutes, `cols` stores (AVX is
    /// enabled in the only caller, `predict_avx2_fma`).
    #[inline(always)]
    unsafe fn transpose4(src: *const f64, ss: usize, dst: *mut f64, ds: usize, cols: usize) {
        use std::arch::x86_64::*;
        // SAFETY: the pointers are valid by the contract; AVX is available (the only caller
        // is compiled for, and chosen on, AVX2 + FMA).
        unsafe {
            let r0 = _mm256_loadu_pd(src);
            let r1 = _mm256_loadu_pd(src.add(ss));
            let r2 = _mm256_loadu_pd(src.add(2 * ss));
            let r3 = _mm256_loadu_pd(src.add(3 * ss));
            let t0 = _mm256_unpacklo_pd(r0, r1);
            let t1 = _mm256_unpackhi_pd(r0, r1);
            let t2 = _mm256_unpacklo_pd(r2, r3);
            let t3 = _mm256_unpackhi_pd(r2, r3);
            _mm256_storeu_pd(dst, _mm256_permute2f128_pd(t0, t2, 0x20));
            if cols > 1 {
                _mm256_storeu_pd(dst.add(ds), _mm256_permute2f128_pd(t1, t3, 0x20));
            }
            if cols > 2 {
                _mm256_storeu_pd(dst.add(2 * ds), _mm256_permute2f128_pd(t0, t2, 0x31));
            }
            if cols > 3 {
                _mm256_storeu_pd(dst.add(3 * ds), _mm256_permute2f128_pd(t1, t3, 0x31));
            }
        }
    }
}

impl PhiPattern {
    /// Buffers for an n × n Φ (none when n is above [`MAX_SPARSE_DIM`]).
    pub(crate) fn with_dim(n: usize) -> Self {
        let ld = if n <= MAX_SPARSE_DIM { n.div_ceil(4) * 4 } else { 0 };
        Self {
            n,
            // Flags that no matrix has (2): the first call builds the plan.
            nonzero: vec![2; n * n],
            nnz: 0,
            coupled: Vec::with_capacity(n),
            slot: vec![DIAGONAL_ROW; n],
            first_below: vec![0; n],
            entries: Vec::with_capacity(n * n),
            start: vec![0; n + 1],
            m: vec![0.0; ld * n],
            wt: vec![0.0; ld * ld],
            w: vec![0.0; ld * ld],
            z: vec![0.0; ld * n],
        }
    }

    /// Compares the pattern of the column-major n × n matrix `phi` with the stored one (n²
    /// comparisons, vectorised) and rebuilds the plan if it changed; returns the number of
    /// nonzero entries.
    #[inline(always)]
    fn refresh(&mut self, phi: &[f64]) -> usize {
        let n = self.n;
        let mut diff = 0u64;
        for (&v, &z) in phi.iter().zip(&self.nonzero) {
            diff |= nonzero_flag(v) ^ z;
        }
        if diff != 0 {
            self.rebuild(phi, n);
        }
        self.nnz
    }

    #[cold]
    fn rebuild(&mut self, phi: &[f64], n: usize) {
        for (z, &v) in self.nonzero.iter_mut().zip(phi) {
            *z = nonzero_flag(v);
        }
        self.nnz = self.nonzero.iter().filter(|&&z| z != 0).count();
        self.coupled.clear();
        self.entries.clear();
        self.start[0] = 0;
        if n > MAX_SPARSE_DIM {
            return;
        }
        for r in 0..n {
            let off_diagonal = (0..n).any(|c| c != r && self.nonzero[c * n + r] != 0);
            if !off_diagonal {
                self.slot[r] = DIAGONAL_ROW;
                continue;
            }
            // n ≤ 32: every index fits (u8 rows, u32 entries).
            self.slot[r] = self.coupled.len() as u8;
            self.coupled.push(r as u8);
            let ld = n.div_ceil(4) * 4;
            self.entries.extend(
                (0..n)
                    .filter(|&c| self.nonzero[c * n + r] != 0)
                    .map(|c| ((c * n + r) as u32, (c * ld) as u32)),
            );
            self.start[self.coupled.len()] = self.entries.len();
        }
        for j in 0..n {
            self.first_below[j] = self.coupled.iter().take_while(|&&c| (c as usize) < j).count() as u8;
        }
    }

    /// P ← Φ (P + ½Q) Φᵀ + ½Q over the nonzeros of Φ (column-major n × n slices), P exactly
    /// symmetric on return. Returns `false`, leaving P untouched, when the sparse product does
    /// not pay (more than half of Φ nonzero, or n above [`MAX_SPARSE_DIM`]): the caller then
    /// uses the dense products.
    pub(crate) fn predict(&mut self, phi: &[f64], q: &[f64], p: &mut [f64]) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU supports AVX2 and FMA (checked just above).
                return unsafe { self.predict_avx2_fma(phi, q, p) };
            }
        }
        self.predict_with::<Separate>(phi, q, p)
    }

    /// [`Self::predict_with`] compiled for AVX2 and FMA, with fused multiply-adds.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn predict_avx2_fma(&mut self, phi: &[f64], q: &[f64], p: &mut [f64]) -> bool {
        self.predict_with::<Fused>(phi, q, p)
    }

    #[inline(always)]
    fn predict_with<A: MulAdd>(&mut self, phi: &[f64], q: &[f64], p: &mut [f64]) -> bool {
        let n = self.n;
        assert!(phi.len() == n * n && q.len() == n * n && p.len() == n * n);
        let nnz = self.refresh(phi);
        // The sparse product costs about 2·nnz·n multiply-adds, the dense one 2n³ (faster per
        // operation): the sparse one pays off below roughly half the entries.
        if 2 * nnz > n * n {
            return false;
        }
        // One instance per dimension, with constant loop bounds (no bounds checks in the
        // loops, full vectorisation).
        macro_rules! dims {
            ($($n:literal => $ld:literal),*) => {
                match n {
                    $($n => self.kernel::<$n, $ld, A>(phi, q, p),)*
                    _ => return false,
                }
            };
        }
        dims!(1 => 4, 2 => 4, 3 => 4, 4 => 4, 5 => 8, 6 => 8, 7 => 8, 8 => 8, 9 => 12, 10 => 12,
            11 => 12, 12 => 12, 13 => 16, 14 => 16, 15 => 16, 16 => 16, 17 => 20, 18 => 20,
            19 => 20, 20 => 20, 21 => 24, 22 => 24, 23 => 24, 24 => 24, 25 => 28, 26 => 28,
            27 => 28, 28 => 28, 29 => 32, 30 => 32, 31 => 32, 32 => 32);
        true
    }

    /// The product for n = N (LD = N rounded up to a multiple of 4):
    ///
    /// 1. M = P + ½Q into the padded columns of `m`;
    /// 2. Wᵀ = M Φ_cᵀ column by column, Wᵀ[:, a] = Σ_j Φ_{c_a j} M[:, j] (M is symmetric — P
    ///    is kept exactly symmetric, Q is symmetric to rounding — so Wᵀ is the transpose of
    ///    W = Φ_c M), accumulated in registers;
    /// 3. W = (Wᵀ)ᵀ, r × n, by 4 × 4 tile transposes;
    /// 4. Z = W Φ_cᵀ, r × r, column by column, Z[:, b] = Σ_j Φ_{c_b j} W[:, j], in 4-row
    ///    chunks accumulated in registers;
    /// 5. the columns of P from the three kinds of entries plus ½Q (the coupled rows only from
    ///    the 4-row chunk of the diagonal down); then the lower triangle mirrored into the
    ///    upper one, by 4 × 4 tile transposes below the diagonal tiles and entry by entry in
    ///    them (P exactly symmetric).
    ///
    /// The plan's indices are used unchecked: `rebuild` made them for this n (< N², < N·LD).
    #[inline(always)]
    fn kernel<const N: usize, const LD: usize, A: MulAdd>(&mut self, phi: &[f64], q: &[f64], p: &mut [f64]) {
        let Self { coupled, slot, first_below, entries, start, m, wt, w, z, .. } = self;
        let r = coupled.len();
        let (phi, q) = (&phi[..N * N], &q[..N * N]);
        let p = &mut p[..N * N];
        let (m, _) = m.as_chunks_mut::<LD>();
        let (wt, _) = wt.as_chunks_mut::<LD>();
        let (w, _) = w.as_chunks_mut::<LD>();
        let (z, _) = z.as_chunks_mut::<LD>();
        assert!(m.len() == N && wt.len() == LD && w.len() == LD && z.len() == N);
        assert!(r <= N && start.len() > r && slot.len() == N && first_below.len() == N);
        // 1. M = P + ½Q.
        for j in 0..N {
            let (mj, pj, qj) = (&mut m[j], &p[j * N..(j + 1) * N], &q[j * N..(j + 1) * N]);
            by_fours::<N>(mj, |i| A::madd(0.5, qj[i], pj[i]));
        }
        // 2. Wᵀ = M Φ_cᵀ.
        for a in 0..r {
            let mut acc = [0.0; LD];
            let m0 = m.as_ptr().cast::<f64>();
            for &(k, o) in &entries[start[a]..start[a + 1]] {
                debug_assert!(
                    (k as usize) < N * N && (o as usize) < N * LD && (o as usize).is_multiple_of(LD)
                );
                // SAFETY: the plan was built for n = N (`rebuild`): k = c·N + row < N² and the
                // column offset o = c·LD with c < N, and `phi` has N² entries, `m` N columns of
                // LD (asserted above).
                let (v, mj) =
                    unsafe { (*phi.get_unchecked(k as usize), &*m0.add(o as usize).cast::<[f64; LD]>()) };
                for i in 0..LD {
                    acc[i] = A::madd(v, mj[i], acc[i]);
                }
            }
            wt[a] = acc;
        }
        // 3. W = (Wᵀ)ᵀ: column j of W holds row j of Wᵀ (r entries), by 4 × 4 tiles; the
        // lanes r..4⌈r/4⌉ of W (from padding columns of Wᵀ) only reach the padding of Z.
        {
            let (src, dst) = (wt.as_ptr().cast::<f64>(), w.as_mut_ptr().cast::<f64>());
            for a0 in (0..r).step_by(4) {
                for j0 in (0..N).step_by(4) {
                    // SAFETY: a0 + 4 ≤ LD and j0 + 4 ≤ LD (r ≤ N ≤ LD, LD a multiple of 4): the
                    // tile reads columns a0..a0 + 4 of Wᵀ (LD of them), rows j0..j0 + 4, and
                    // writes columns j0..j0 + 4 of W (LD of them), rows a0..a0 + 4; separate
                    // buffers.
                    unsafe { A::transpose4(src.add(a0 * LD + j0), LD, dst.add(j0 * LD + a0), LD, 4) };
                }
            }
        }
        // 4. Z = W Φ_cᵀ.
        match r.div_ceil(4) {
            0 => {}
            1 => z_columns::<1, LD, A>(phi, entries, start, r, w, z),
            2 => z_columns::<2, LD, A>(phi, entries, start, r, w, z),
            3 => z_columns::<3, LD, A>(phi, entries, start, r, w, z),
            4 => z_columns::<4, LD, A>(phi, entries, start, r, w, z),
            5 => z_columns::<5, LD, A>(phi, entries, start, r, w, z),
            6 => z_columns::<6, LD, A>(phi, entries, start, r, w, z),
            7 => z_columns::<7, LD, A>(phi, entries, start, r, w, z),
            _ => z_columns::<8, LD, A>(phi, entries, start, r, w, z),
        }
        // 5. Column j of Φ M Φᵀ, rows j.. at once (vectorised) as if every row were diagonal,
        // then its coupled rows from W or Z; plus ½Q; mirrored into row j.
        let mut d = [0.0; LD];
        for i in 0..N {
            d[i] = phi[i * N + i];
        }
        // Column j whole (constant trip count, vectorised), its coupled rows from the 4-row chunk
        // holding the diagonal down: the entries above that chunk, and above the diagonal in
        // it, are overwritten by the mirror below.
        // Coupled rows c0..c0 + r (the INS: position, velocity, attitude) are overwritten as one
        // run.
        // (Plain branches: a closure here was left out of line, with a call spilling every
        // vector register.)
        let contiguous = if r > 0 && coupled[r - 1] as usize == coupled[0] as usize + r - 1 {
            Some(coupled[0] as usize)
        } else {
            None
        };
        assert!(contiguous.is_none_or(|c0| c0 + r <= N));
        for j in 0..N {
            let (dj, sj) = (d[j], slot[j]);
            let i0 = j & !3;
            // The coupled rows ≥ i0: a0..r.
            let a0 = first_below[i0] as usize;
            let qj = &q[j * N..(j + 1) * N];
            let pj = &mut p[j * N..(j + 1) * N];
            // The coupled rows are overwritten after the vector loop, in P itself: a scalar
            // store into an array read back as vectors would stall the store-to-load
            // forwarding.
            if sj == DIAGONAL_ROW {
                let mj = &m[j];
                by_fours::<N>(pj, |i| A::madd(0.5, qj[i], d[i] * mj[i] * dj));
                let wj = &w[j];
                if let Some(c0) = contiguous {
                    overwrite_run::<A>(&mut pj[c0 + a0..c0 + r], &qj[c0 + a0..c0 + r], &wj[a0..r], dj);
                } else {
                    for a in a0..r {
                        let ca = coupled[a] as usize;
                        pj[ca] = A::madd(0.5, qj[ca], dj * wj[a]);
                    }
                }
            } else {
                let (wb, zb) = (&wt[sj as usize], &z[sj as usize]);
                by_fours::<N>(pj, |i| A::madd(0.5, qj[i], d[i] * wb[i]));
                if let Some(c0) = contiguous {
                    overwrite_run::<A>(&mut pj[c0 + a0..c0 + r], &qj[c0 + a0..c0 + r], &zb[a0..r], 1.0);
                } else {
                    for a in a0..r {
                        let ca = coupled[a] as usize;
                        pj[ca] = A::madd(0.5, qj[ca], zb[a]);
                    }
                }
            }
        }
        // The lower triangle mirrored into the upper one (P exactly symmetric): the 4 × 4 tiles
        // below the diagonal tiles transposed, then the diagonal tiles entry by entry.
        let pp = p.as_mut_ptr();
        for i0 in (4..N).step_by(4) {
            for j0 in (0..i0).step_by(4) {
                // SAFETY: reads rows i0..i0 + 4 of columns j0..j0 + 4 ≤ i0 ≤ N − 1: at most index
                // (i0 − 1)·N + i0 + 3 ≤ N² − N + 2 < N² (N ≥ 5); rows beyond N − 1 spill into
                // the next column and are never stored. Writes rows j0..j0 + 4 ≤ i0 of the
                // columns i0..min(i0 + 4, N).
                unsafe { A::transpose4(pp.add(j0 * N + i0), N, pp.add(i0 * N + j0), N, N - i0) };
            }
        }
        for t0 in (0..N).step_by(4) {
            let t1 = (t0 + 4).min(N);
            for j in t0..t1 {
                for i in j + 1..t1 {
                    p[i * N + j] = p[j * N + i];
                }
            }
        }
    }
}

/// `out[i] = f(i)` for i < N, four entries at a time (one vector operation each) and the
/// N mod 4 last ones one by one: explicit, as the loop vectoriser does not always take these
/// loops in the large inlined kernel.
#[inline(always)]
fn by_fours<const N: usize>(out: &mut [f64], f: impl Fn(usize) -> f64) {
    let out = &mut out[..N];
    let (o4, ot) = out.as_chunks_mut::<4>();
    for (k, o) in o4.iter_mut().enumerate() {
        *o = std::array::from_fn(|t| f(4 * k + t));
    }
    let base = N - ot.len();
    for (t, o) in ot.iter_mut().enumerate() {
        *o = f(base + t);
    }
}

/// The run of coupled rows of a column in step 5 of [`PhiPattern::kernel`]:
/// `p[i] = ½q[i] + s·v[i]` (s = d_j, or 1 exactly), four rows at a time.
#[inline(always)]
fn overwrite_run<A: MulAdd>(p: &mut [f64], q: &[f64], v: &[f64], s: f64) {
    let (p4, pt) = p.as_chunks_mut::<4>();
    let (q4, qt) = q.as_chunks::<4>();
    let (v4, vt) = v.as_chunks::<4>();
    for ((p, q), v) in p4.iter_mut().zip(q4).zip(v4) {
        // Both operands loaded before the store (one vector operation).
        let (q, v) = (*q, *v);
        *p = std::array::from_fn(|t| A::madd(0.5, q[t], s * v[t]));
    }
    for ((p, q), v) in pt.iter_mut().zip(qt).zip(vt) {
        *p = A::madd(0.5, *q, s * v);
    }
}

/// Step 4 of [`PhiPattern::kernel`]: Z[:, b] = Σ_j Φ_{c_b j} W[:, j] for every coupled row c_b,
/// with the r ≤ 4C rows of each column in C independent 4-lane accumulators.
#[inline(always)]
fn z_columns<const C: usize, const LD: usize, A: MulAdd>(
    phi: &[f64],
    entries: &[(u32, u32)],
    start: &[usize],
    r: usize,
    w: &[[f64; LD]],
    z: &mut [[f64; LD]],
) {
    assert!(4 * C <= LD && z.len() >= r && start.len() > r);
    for b in 0..r {
        let mut acc = [[0.0; 4]; C];
        let w0 = w.as_ptr().cast::<f64>();
        for &(k, o) in &entries[start[b]..start[b + 1]] {
            debug_assert!(
                (k as usize) < phi.len() && (o as usize) < w.len() * LD && (o as usize).is_multiple_of(LD)
            );
            // SAFETY: the plan was built for n = N (`rebuild`): k < N² = `phi.len()` and the
            // column offset o = c·LD with c < N ≤ LD = `w.len()` (asserted by the caller,
            // `kernel`).
            let (v, wj) =
                unsafe { (*phi.get_unchecked(k as usize), &*w0.add(o as usize).cast::<[f64; LD]>()) };
            for (c, a) in acc.iter_mut().enumerate() {
                for t in 0..4 {
                    a[t] = A::madd(v, wj[4 * c + t], a[t]);
                }
            }
        }
        for (c, a) in acc.iter().enumerate() {
            z[b][4 * c..4 * c + 4].copy_from_slice(a);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 21-state INS-like Φ (9 coupled rows over every block, 12 diagonal rows) and Q.
    fn ins_like(seed: &mut u64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut rnd = || {
            *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((*seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let n = 21;
        let mut phi = vec![0.0; n * n];
        for i in 0..n {
            phi[i * n + i] = 1.0 + 1e-3 * rnd();
        }
        for r in 0..9 {
            for c in 0..n {
                if c != r && rnd() < 0.0 {
                    phi[c * n + r] = 1e-2 * rnd();
                }
            }
        }
        let g: Vec<f64> = (0..n * n).map(|_| rnd()).collect();
        let (mut q, mut p) = (vec![0.0; n * n], vec![0.0; n * n]);
        for i in 0..n {
            for j in 0..n {
                let s: f64 = (0..n).map(|k| g[k * n + i] * g[k * n + j]).sum();
                q[j * n + i] = 1e-4 * s;
                p[j * n + i] = s + if i == j { 1.0 } else { 0.0 };
            }
        }
        (phi, q, p)
    }

    /// The instance without FMA (the one CPUs without AVX2 + FMA run, never chosen on this
    /// machine otherwise) and the runtime-chosen one give the same P to rounding, and both an
    /// exactly symmetric P.
    #[test]
    fn separate_and_fused_instances_agree() {
        let mut seed = 11;
        for _ in 0..5 {
            let (phi, q, p0) = ins_like(&mut seed);
            let (mut a, mut b) = (PhiPattern::with_dim(21), PhiPattern::with_dim(21));
            let (mut pa, mut pb) = (p0.clone(), p0);
            assert!(a.predict_with::<Separate>(&phi, &q, &mut pa));
            assert!(b.predict(&phi, &q, &mut pb));
            let scale = pa.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let diff = pa.iter().zip(&pb).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            assert!(diff <= 1e-14 * scale, "relative difference {:e}", diff / scale);
            for i in 0..21 {
                for j in 0..21 {
                    assert_eq!(pa[j * 21 + i], pa[i * 21 + j]);
                    assert_eq!(pb[j * 21 + i], pb[i * 21 + j]);
                }
            }
        }
    }

    /// Both instances against the dense formula Φ (P + ½Q) Φᵀ + ½Q, with P exactly symmetric,
    /// for every dimension 1..=32 (n mod 4 = 0..3) and coupled rows that are one run at the
    /// start, one run in the middle, or scattered (r mod 4 = 0..3), the plan rebuilt between
    /// the patterns.
    #[test]
    fn instances_match_dense_formula_for_runs_and_scattered_rows() {
        let mut seed = 5u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for n in 1..=MAX_SPARSE_DIM {
            let (mut fused, mut separate) = (PhiPattern::with_dim(n), PhiPattern::with_dim(n));
            for kind in 0..4 {
                // The coupled rows: a run from 0, a run from n/3, every third row, or rows
                // 1, 2 and the last one.
                let r = (n / 3 + kind).clamp(1, n);
                let coupled: Vec<usize> = match kind {
                    0 => (0..r).collect(),
                    1 => (n / 3..(n / 3 + r).min(n)).collect(),
                    2 => (0..n).step_by(3).collect(),
                    _ => [1, 2, n - 1].into_iter().filter(|&c| c < n).collect(),
                };
                let mut phi = vec![0.0; n * n];
                for i in 0..n {
                    phi[i * n + i] = 1.0 + 0.1 * rnd();
                }
                for &c in &coupled {
                    for j in 0..n {
                        if j != c && rnd() < 0.1 {
                            phi[j * n + c] = rnd();
                        }
                    }
                    // At least one entry off the diagonal.
                    phi[((c + 1) % n) * n + c] = if n > 1 { 0.5 } else { 0.0 };
                }
                let g: Vec<f64> = (0..n * n).map(|_| rnd()).collect();
                let h: Vec<f64> = (0..n * n).map(|_| rnd()).collect();
                let (mut q, mut p0) = (vec![0.0; n * n], vec![0.0; n * n]);
                for i in 0..n {
                    for j in 0..n {
                        let s: f64 = (0..n).map(|k| g[k * n + i] * g[k * n + j]).sum();
                        let t: f64 = (0..n).map(|k| h[k * n + i] * h[k * n + j]).sum();
                        q[j * n + i] = 1e-3 * t;
                        p0[j * n + i] = s + if i == j { 1.0 } else { 0.0 };
                    }
                }
                // The reference: Φ M Φᵀ + ½Q, M = P + ½Q, dense.
                let m: Vec<f64> = p0.iter().zip(&q).map(|(p, q)| p + 0.5 * q).collect();
                let mut pm = vec![0.0; n * n];
                for i in 0..n {
                    for j in 0..n {
                        pm[j * n + i] = (0..n).map(|k| phi[k * n + i] * m[j * n + k]).sum();
                    }
                }
                let mut expect = vec![0.0; n * n];
                for i in 0..n {
                    for j in 0..n {
                        let s: f64 = (0..n).map(|k| pm[k * n + i] * phi[k * n + j]).sum();
                        expect[j * n + i] = s + 0.5 * q[j * n + i];
                    }
                }
                let scale = expect.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let (mut pa, mut pb) = (p0.clone(), p0);
                if !separate.predict_with::<Separate>(&phi, &q, &mut pa) {
                    // Too dense for the sparse product (small n): nothing to compare.
                    assert!(!fused.predict(&phi, &q, &mut pb));
                    continue;
                }
                assert!(fused.predict(&phi, &q, &mut pb));
                for (name, got) in [("separate", &pa), ("fused", &pb)] {
                    let diff = got.iter().zip(&expect).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
                    assert!(diff <= 1e-13 * scale, "{name}, n = {n}, kind {kind}: {:e}", diff / scale);
                    for i in 0..n {
                        for j in 0..n {
                            assert_eq!(got[j * n + i], got[i * n + j], "{name}, n = {n}, kind {kind}");
                        }
                    }
                }
            }
        }
    }

    /// Above half of Φ nonzero, or above the largest sparse dimension, the product declines
    /// and leaves P untouched (the caller uses the dense products).
    #[test]
    fn declines_dense_or_large_matrices() {
        let n = 4;
        let phi = vec![1.0; n * n];
        let q = vec![0.0; n * n];
        let mut p = vec![2.0; n * n];
        assert!(!PhiPattern::with_dim(n).predict(&phi, &q, &mut p));
        assert!(p.iter().all(|&v| v == 2.0));
        let n = MAX_SPARSE_DIM + 1;
        let mut phi = vec![0.0; n * n];
        for i in 0..n {
            phi[i * n + i] = 1.0;
        }
        let (q, mut p) = (vec![0.0; n * n], vec![2.0; n * n]);
        assert!(!PhiPattern::with_dim(n).predict(&phi, &q, &mut p));
        assert!(p.iter().all(|&v| v == 2.0));
    }

    /// Φ (P + ½Q) Φᵀ + ½Q, dense (column-major n × n slices).
    fn dense_reference(phi: &[f64], q: &[f64], p0: &[f64], n: usize) -> Vec<f64> {
        let m: Vec<f64> = p0.iter().zip(q).map(|(p, q)| p + 0.5 * q).collect();
        let mut pm = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                pm[j * n + i] = (0..n).map(|k| phi[k * n + i] * m[j * n + k]).sum();
            }
        }
        let mut out = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                let s: f64 = (0..n).map(|k| pm[k * n + i] * phi[k * n + j]).sum();
                out[j * n + i] = s + 0.5 * q[j * n + i];
            }
        }
        out
    }

    /// A symmetric positive definite P (identity + G Gᵀ) and a small symmetric Q.
    fn p_and_q(n: usize, rnd: &mut impl FnMut() -> f64) -> (Vec<f64>, Vec<f64>) {
        let g: Vec<f64> = (0..n * n).map(|_| rnd()).collect();
        let (mut q, mut p) = (vec![0.0; n * n], vec![0.0; n * n]);
        for i in 0..n {
            for j in 0..n {
                let s: f64 = (0..n).map(|k| g[k * n + i] * g[k * n + j]).sum();
                p[j * n + i] = s + if i == j { 1.0 } else { 0.0 };
                q[j * n + i] = 1e-3 * s;
            }
        }
        (p, q)
    }

    /// Runs both instances (separate and runtime-chosen) on fresh plans and checks them
    /// against the dense formula (the sparse product must take Φ).
    fn check_both(phi: &[f64], q: &[f64], p0: &[f64], n: usize, plans: &mut [PhiPattern; 2], what: &str) {
        let expect = dense_reference(phi, q, p0, n);
        let scale = expect.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let (mut pa, mut pb) = (p0.to_vec(), p0.to_vec());
        assert!(plans[0].predict_with::<Separate>(phi, q, &mut pa), "{what}: declined");
        assert!(plans[1].predict(phi, q, &mut pb), "{what}: declined");
        for (name, got) in [("separate", &pa), ("chosen", &pb)] {
            let diff = got.iter().zip(&expect).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            assert!(diff <= 1e-13 * scale, "{name}, {what}: {:e}", diff / scale);
            for i in 0..n {
                for j in 0..n {
                    assert_eq!(got[j * n + i], got[i * n + j], "{name}, {what}: not symmetric");
                }
            }
        }
    }

    fn lcg(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        }
    }

    /// A diagonal Φ (no coupled row: r = 0) and a Φ whose every row is coupled (r = n, so
    /// that every width of the Z step, r/4 rounded up = 1..8, is taken), for every dimension.
    #[test]
    fn diagonal_and_fully_coupled_transitions() {
        let mut rnd = lcg(3);
        for n in 1..=MAX_SPARSE_DIM {
            let (p0, q) = p_and_q(n, &mut rnd);
            let mut plans = [PhiPattern::with_dim(n), PhiPattern::with_dim(n)];
            let mut phi = vec![0.0; n * n];
            for i in 0..n {
                phi[i * n + i] = 1.0 + 0.1 * rnd();
            }
            if n >= 2 {
                check_both(&phi, &q, &p0, n, &mut plans, &format!("diagonal, n = {n}"));
            }
            if n >= 4 {
                // Row i also depends on component i + 1 (mod n): 2n nonzeros ≤ n²/2.
                for i in 0..n {
                    phi[((i + 1) % n) * n + i] = rnd();
                }
                check_both(&phi, &q, &p0, n, &mut plans, &format!("coupled, n = {n}"));
            }
        }
    }

    /// The plan follows the pattern even when the new pattern shares no nonzero entry with
    /// the previous one (a test that compares only the entries that stay nonzero would keep
    /// the old plan).
    #[test]
    fn a_disjoint_pattern_rebuilds_the_plan() {
        let mut rnd = lcg(9);
        let n = 8;
        let (p0, q) = p_and_q(n, &mut rnd);
        let mut plans = [PhiPattern::with_dim(n), PhiPattern::with_dim(n)];
        let mut diagonal = vec![0.0; n * n];
        for i in 0..n {
            diagonal[i * n + i] = 1.0 + 0.1 * rnd();
        }
        check_both(&diagonal, &q, &p0, n, &mut plans, "diagonal first");
        // A cyclic shift: every nonzero where the diagonal one had a zero.
        let mut shift = vec![0.0; n * n];
        for i in 0..n {
            shift[((i + 1) % n) * n + i] = 0.5 + rnd();
        }
        check_both(&shift, &q, &p0, n, &mut plans, "shift after the diagonal");
        check_both(&diagonal, &q, &p0, n, &mut plans, "diagonal after the shift");
    }

    /// The sparse product takes a Φ with exactly half of its entries nonzero and declines one
    /// more (leaving P untouched).
    #[test]
    fn half_nonzero_is_taken_and_one_more_is_declined() {
        let mut rnd = lcg(21);
        let n = 4;
        let (p0, q) = p_and_q(n, &mut rnd);
        let mut phi = vec![0.0; n * n];
        for i in 0..n {
            phi[i * n + i] = 1.0;
            phi[((i + 1) % n) * n + i] = 0.25;
        }
        assert_eq!(phi.iter().filter(|v| **v != 0.0).count(), 8);
        let mut plans = [PhiPattern::with_dim(n), PhiPattern::with_dim(n)];
        check_both(&phi, &q, &p0, n, &mut plans, "8 of 16");
        phi[2 * n] = 0.125; // entry (0, 2): 9 of 16
        let mut p = p0.clone();
        assert!(!plans[1].predict(&phi, &q, &mut p));
        assert!(!plans[0].predict_with::<Separate>(&phi, &q, &mut p));
        assert_eq!(p, p0);
    }

    /// Coupled rows 3 and 5 of n = 8 are not one run, yet c₀·r − 1 = c₀ + r/1 = 5 = c_last: a
    /// run test that took them for rows 3..5 would overwrite row 4 (a diagonal row) with the
    /// coupled product and leave row 5 diagonal.
    #[test]
    fn rows_with_a_gap_are_not_taken_for_a_run() {
        let mut rnd = lcg(17);
        let n = 8;
        let (p0, q) = p_and_q(n, &mut rnd);
        let mut phi = vec![0.0; n * n];
        for i in 0..n {
            phi[i * n + i] = 1.0 + 0.1 * rnd();
        }
        phi[6 * n + 3] = 0.5; // (3, 6)
        phi[n + 5] = -0.25; // (5, 1)
        let mut plans = [PhiPattern::with_dim(n), PhiPattern::with_dim(n)];
        check_both(&phi, &q, &p0, n, &mut plans, "rows 3 and 5");
        assert_eq!(plans[1].coupled, [3, 5]);
    }

    /// The plan couples exactly the rows with a nonzero off the diagonal (the others take the
    /// diagonal shortcut of step 5), in ascending order, with their entries and the coupled
    /// rows below each column.
    #[test]
    fn the_plan_couples_only_rows_with_off_diagonal_entries() {
        let n = 6;
        let mut phi = vec![0.0; n * n];
        for i in 0..n {
            phi[i * n + i] = 1.0;
        }
        phi[3 * n + 1] = 0.5; // (1, 3)
        phi[4] = -0.2; // (4, 0)
        let (mut p, q) = p_and_q(n, &mut lcg(5));
        let mut plan = PhiPattern::with_dim(n);
        assert!(plan.predict(&phi, &q, &mut p));
        assert_eq!(plan.nnz, 8);
        assert_eq!(plan.coupled, [1, 4]);
        let d = DIAGONAL_ROW;
        assert_eq!(plan.slot, [d, 0, d, d, 1, d]);
        assert_eq!(&plan.start[..3], &[0, 2, 4]);
        // Row 1: (1, 1), (1, 3); row 4: (4, 0), (4, 4); column offsets j·LD with LD = 8.
        assert_eq!(plan.entries, [(7, 8), (19, 24), (4, 0), (28, 32)]);
        assert_eq!(plan.first_below, [0, 0, 1, 1, 1, 2]);
    }
}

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
    /// 1 for a nonzero entry, 0 for a zero (64-bit flags: compared four at a time with the
    /// 64-bit lanes of a vector comparison, without packing).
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
    /// `coupled[a]`): the index of the entry in Φ (column-major) and its column.
    entries: Vec<(u32, u32)>,
    start: Vec<usize>,
    /// Work buffers, n columns of LD: M = P + ½Q; Wᵀ = M Φ_cᵀ (column a for coupled row a);
    /// W = Φ_c M (column j holds the r entries of column j); Z = W Φ_cᵀ (r × r).
    m: Vec<f64>,
    wt: Vec<f64>,
    w: Vec<f64>,
    z: Vec<f64>,
}

/// Multiply-add of the kernel: `madd(a, b, c) = a·b + c`, separate or fused.
trait MulAdd {
    fn madd(a: f64, b: f64, c: f64) -> f64;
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
            wt: vec![0.0; ld * n],
            w: vec![0.0; ld * n],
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
            diff |= u64::from(v != 0.0) ^ z;
        }
        if diff != 0 {
            self.rebuild(phi, n);
        }
        self.nnz
    }

    #[cold]
    fn rebuild(&mut self, phi: &[f64], n: usize) {
        for (z, &v) in self.nonzero.iter_mut().zip(phi) {
            *z = u64::from(v != 0.0);
        }
        self.nnz = self.nonzero.iter().filter(|&&z| z == 1).count();
        self.coupled.clear();
        self.entries.clear();
        self.start[0] = 0;
        if n > MAX_SPARSE_DIM {
            return;
        }
        for r in 0..n {
            let off_diagonal = (0..n).any(|c| c != r && self.nonzero[c * n + r] == 1);
            if !off_diagonal {
                self.slot[r] = DIAGONAL_ROW;
                continue;
            }
            // n ≤ 32: every index fits (u8 rows, u32 entries).
            self.slot[r] = self.coupled.len() as u8;
            self.coupled.push(r as u8);
            self.entries.extend(
                (0..n).filter(|&c| self.nonzero[c * n + r] == 1).map(|c| ((c * n + r) as u32, c as u32)),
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
    /// 3. W = (Wᵀ)ᵀ, r × n;
    /// 4. Z = W Φ_cᵀ, r × r, column by column, Z[:, b] = Σ_j Φ_{c_b j} W[:, j], in 4-row
    ///    chunks accumulated in registers;
    /// 5. the columns of P, right to left, from the three kinds of entries plus ½Q; the lower
    ///    triangle of each mirrored into the upper triangle (P exactly symmetric).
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
        assert!(m.len() == N && wt.len() == N && w.len() == N && z.len() == N);
        assert!(r <= N && start.len() > r && slot.len() == N && first_below.len() == N);
        // 1. M = P + ½Q.
        for j in 0..N {
            let (mj, pj, qj) = (&mut m[j], &p[j * N..(j + 1) * N], &q[j * N..(j + 1) * N]);
            for i in 0..N {
                mj[i] = A::madd(0.5, qj[i], pj[i]);
            }
        }
        // 2. Wᵀ = M Φ_cᵀ.
        for a in 0..r {
            let mut acc = [0.0; LD];
            for &(k, j) in &entries[start[a]..start[a + 1]] {
                let v = phi[k as usize];
                let mj = &m[j as usize];
                for i in 0..LD {
                    acc[i] = A::madd(v, mj[i], acc[i]);
                }
            }
            wt[a] = acc;
        }
        // 3. W = (Wᵀ)ᵀ: column j of W holds row j of Wᵀ (r entries; the padding is never read).
        for a in 0..r {
            let wta = &wt[a];
            for j in 0..N {
                w[j][a] = wta[j];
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
        // Right to left, whole columns (constant trip counts): the rows above the diagonal of
        // column j are overwritten later by the mirror of the columns left of it.
        // Coupled rows c0..c0 + r (the INS: position, velocity, attitude) are overwritten as one
        // run.
        let contiguous =
            coupled.first().map(|&c| c as usize).filter(|&c0| r > 0 && coupled[r - 1] as usize == c0 + r - 1);
        assert!(contiguous.is_none_or(|c0| c0 + r <= N));
        for j in (0..N).rev() {
            let dj = d[j];
            let sj = slot[j];
            let qj = &q[j * N..(j + 1) * N];
            let pj = &mut p[j * N..(j + 1) * N];
            // The coupled rows are overwritten after the vector loop, in P itself: a scalar
            // store into an array read back as vectors would stall the store-to-load
            // forwarding.
            if sj == DIAGONAL_ROW {
                let mj = &m[j];
                for i in 0..N {
                    pj[i] = A::madd(0.5, qj[i], d[i] * mj[i] * dj);
                }
                let wj = &w[j];
                if let Some(c0) = contiguous {
                    for a in 0..r {
                        pj[c0 + a] = A::madd(0.5, qj[c0 + a], dj * wj[a]);
                    }
                } else {
                    for a in 0..r {
                        let ca = coupled[a] as usize;
                        pj[ca] = A::madd(0.5, qj[ca], dj * wj[a]);
                    }
                }
            } else {
                let (wb, zb) = (&wt[sj as usize], &z[sj as usize]);
                for i in 0..N {
                    pj[i] = A::madd(0.5, qj[i], d[i] * wb[i]);
                }
                if let Some(c0) = contiguous {
                    for a in 0..r {
                        pj[c0 + a] = A::madd(0.5, qj[c0 + a], zb[a]);
                    }
                } else {
                    for a in 0..r {
                        let ca = coupled[a] as usize;
                        pj[ca] = A::madd(0.5, qj[ca], zb[a]);
                    }
                }
            }
            for i in j + 1..N {
                p[i * N + j] = p[j * N + i];
            }
        }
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
        for &(k, j) in &entries[start[b]..start[b + 1]] {
            let v = phi[k as usize];
            let wj = &w[j as usize];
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
}

//! The error-state EKF arithmetic on a preallocated covariance: prediction, the update with a
//! Cholesky solve and the Joseph form, symmetrisation and health checks. No heap allocation
//! after construction.

use crate::linalg::{backward_substitute, cholesky_in_place, forward_substitute};
use crate::{chi2, BlockId, FilterError, Gate, Linearization, StateLayout, Transition};
use nalgebra::{DMatrix, DVector};

/// Largest measurement dimension the update buffers are sized for.
pub const MAX_MEASUREMENT_DIM: usize = 12;

/// Covariance P of the error state with the work buffers of the predict and update steps.
#[derive(Debug, Clone)]
pub struct Covariance {
    p: DMatrix<f64>,
    tmp: DMatrix<f64>,
    phi_t: DMatrix<f64>,
    // Update buffers, sized n × MAX_M or MAX_M × MAX_M.
    pht: DMatrix<f64>,
    k: DMatrix<f64>,
    s: DMatrix<f64>,
    cols: Vec<usize>,
    dx: DVector<f64>,
    w: Vec<f64>,
    // Nonzero pattern of Φ, checked at every prediction and rebuilt when it changes.
    phi_pattern: PhiPattern,
}

/// The nonzero pattern of an n × n matrix Φ (one flag per entry, column-major), split into
/// its *coupled* rows (with a nonzero off the diagonal) and its *diagonal* rows (at most the
/// diagonal entry: the bias and scale-factor states of an INS, Φ_ii = 1 − dt/τ), with the
/// column indices of the nonzero entries of each coupled row (CSR without values: they are read
/// from Φ) and the work buffers of the sparse product (n ≤ 32 only), whose columns are padded
/// to a multiple of 4 rows.
#[derive(Debug, Clone, Default)]
struct PhiPattern {
    /// 1 for a nonzero entry, 0 for a zero (64-bit flags: compared four at a time with the
    /// 64-bit lanes of a vector comparison, without packing).
    nonzero: Vec<u64>,
    nnz: usize,
    /// The coupled rows, ascending.
    coupled: Vec<usize>,
    /// For every row, its index in `coupled`, or [`DIAGONAL_ROW`].
    slot: Vec<usize>,
    start: Vec<usize>,
    col: Vec<usize>,
    /// Work buffers: M = P + ½Q, then Wᵀ = M Φ_cᵀ and W = Φ_c M, then Z = W Φ_cᵀ.
    m: Vec<f64>,
    wt: Vec<f64>,
    w: Vec<f64>,
    z: Vec<f64>,
}

/// [`PhiPattern::slot`] of a row whose only nonzero entry, if any, is on the diagonal.
const DIAGONAL_ROW: usize = usize::MAX;

impl PhiPattern {
    fn with_dim(n: usize) -> Self {
        // Larger states go through the dense products and need no work buffers.
        let ld = if n <= 32 { n.div_ceil(4) * 4 } else { 0 };
        Self {
            // Flags that no matrix has (2): the first call builds the rows.
            nonzero: vec![2; n * n],
            nnz: 0,
            coupled: Vec::with_capacity(n),
            slot: vec![DIAGONAL_ROW; n],
            start: vec![0; n + 1],
            col: Vec::with_capacity(n * n),
            m: vec![0.0; ld * n],
            wt: vec![0.0; ld * n],
            w: vec![0.0; ld * n],
            z: vec![0.0; ld * n],
        }
    }

    /// Compares the pattern of the column-major n × n matrix `phi` with the stored one (n²
    /// comparisons, vectorised) and rebuilds the rows if it changed; returns the number of
    /// nonzero entries.
    #[inline(always)]
    fn refresh(&mut self, phi: &[f64], n: usize) -> usize {
        let mut diff = 0u64;
        for (&v, &z) in phi.iter().zip(&self.nonzero) {
            diff |= u64::from(v != 0.0) ^ z;
        }
        if diff != 0 {
            for (z, &v) in self.nonzero.iter_mut().zip(phi) {
                *z = u64::from(v != 0.0);
            }
            self.nnz = self.nonzero.iter().filter(|&&z| z == 1).count();
            self.coupled.clear();
            self.col.clear();
            self.start[0] = 0;
            for r in 0..n {
                let off_diagonal = (0..n).any(|c| c != r && self.nonzero[c * n + r] == 1);
                if !off_diagonal {
                    self.slot[r] = DIAGONAL_ROW;
                    continue;
                }
                self.slot[r] = self.coupled.len();
                self.coupled.push(r);
                self.col.extend((0..n).filter(|&c| self.nonzero[c * n + r] == 1));
                self.start[self.coupled.len()] = self.col.len();
            }
        }
        self.nnz
    }
}

/// Result of [`Covariance::update`] before injection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateResult {
    /// Normalised innovation squared.
    pub nis: f64,
    /// Whether the gate accepted the update (the covariance is unchanged when it did not).
    pub accepted: bool,
}

impl Covariance {
    /// A covariance from an initial P0 (n × n, symmetric positive definite).
    pub fn new(p0: DMatrix<f64>) -> Result<Self, FilterError> {
        let n = p0.nrows();
        if p0.ncols() != n || n == 0 {
            return Err(FilterError::Dimension(format!(
                "P0 must be square and non-empty, got {}×{}",
                n,
                p0.ncols()
            )));
        }
        let m = MAX_MEASUREMENT_DIM;
        Ok(Self {
            p: p0,
            tmp: DMatrix::zeros(n, n),
            phi_t: DMatrix::zeros(n, n),
            pht: DMatrix::zeros(n, m),
            k: DMatrix::zeros(n, m),
            s: DMatrix::zeros(m, m),
            cols: Vec::with_capacity(n),
            dx: DVector::zeros(n),
            w: vec![0.0; m],
            phi_pattern: PhiPattern::with_dim(n),
        })
    }

    /// The covariance matrix.
    pub fn matrix(&self) -> &DMatrix<f64> {
        &self.p
    }

    /// Mutable access (for initialisation; the filter keeps it symmetric).
    pub fn matrix_mut(&mut self) -> &mut DMatrix<f64> {
        &mut self.p
    }

    /// Dimension n.
    pub fn dim(&self) -> usize {
        self.p.nrows()
    }

    /// The last injected correction δx.
    pub fn last_correction(&self) -> &DVector<f64> {
        &self.dx
    }

    /// Prediction with the trapezoid process noise (paper eq. 6–7):
    /// P ← Φ (P + ½Q) Φᵀ + ½Q ( = Φ P Φᵀ + ½(Φ Q Φᵀ + Q) ).
    ///
    /// The nonzero pattern of Φ is read at every call (n² comparisons; the rows are rebuilt
    /// only when it changes). A sparse Φ (the INS one has about a fifth of its entries
    /// nonzero) goes through a product that skips its zero entries ([`sparse_predict`]), a
    /// dense one through two dense products; both give the same P to rounding, exactly
    /// symmetric.
    pub fn predict(&mut self, tr: &Transition) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked just above).
                unsafe { self.predict_avx2(tr) };
                return;
            }
        }
        self.predict_impl(tr);
    }

    /// [`Self::predict_impl`] compiled for AVX2 (same operations in the same order, four
    /// lanes: the same bits as without AVX2).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn predict_avx2(&mut self, tr: &Transition) {
        self.predict_impl(tr)
    }

    #[inline(always)]
    fn predict_impl(&mut self, tr: &Transition) {
        let n = self.dim();
        let nnz = self.phi_pattern.refresh(tr.phi.as_slice(), n);
        // The sparse product costs about 2·nnz·n multiply-adds, the dense one 2n³ (faster per
        // operation): the sparse one pays off below roughly half the entries.
        if 2 * nnz > n * n {
            self.predict_dense(tr);
            return;
        }
        let mut s = SparsePredict {
            n,
            phi: tr.phi.as_slice(),
            q: tr.q.as_slice(),
            p: self.p.as_mut_slice(),
            pat: &mut self.phi_pattern,
        };
        // One instance per dimension up to 32, with constant loop bounds (no bounds checks in
        // the loops, full vectorisation); larger states go through the dense products.
        macro_rules! dims {
            ($($n:literal => $ld:literal),*) => {
                match n {
                    $($n => sparse_predict::<$n, $ld>(&mut s),)*
                    _ => self.predict_dense(tr),
                }
            };
        }
        dims!(1 => 4, 2 => 4, 3 => 4, 4 => 4, 5 => 8, 6 => 8, 7 => 8, 8 => 8, 9 => 12, 10 => 12,
            11 => 12, 12 => 12, 13 => 16, 14 => 16, 15 => 16, 16 => 16, 17 => 20, 18 => 20,
            19 => 20, 20 => 20, 21 => 24, 22 => 24, 23 => 24, 24 => 24, 25 => 28, 26 => 28,
            27 => 28, 28 => 28, 29 => 32, 30 => 32, 31 => 32, 32 => 32)
    }

    /// P ← Φ M Φᵀ + ½Q with M = P + ½Q, by two dense products.
    fn predict_dense(&mut self, tr: &Transition) {
        add_scaled(self.p.as_mut_slice(), tr.q.as_slice(), 0.5);
        tr.phi.transpose_to(&mut self.phi_t);
        self.tmp.gemm(1.0, &tr.phi, &self.p, 0.0);
        self.p.gemm(1.0, &self.tmp, &self.phi_t, 0.0);
        add_scaled(self.p.as_mut_slice(), tr.q.as_slice(), 0.5);
        self.symmetrise();
    }

    /// One measurement update over the touched blocks only (OpenVINS-style sparse H):
    ///
    /// - PHᵀ = P[:, c] Hᵀ and S = H P[c, c] Hᵀ + R over the touched columns c;
    /// - S = L Lᵀ by Cholesky (never an explicit inverse); NIS = |L⁻¹ y|²;
    /// - gate: reject when NIS > `threshold` (the state and P are left unchanged);
    /// - K = PHᵀ S⁻¹ by two triangular solves per row; δx = K y;
    /// - Joseph form, expanded so that it costs O(n² m):
    ///   P ← (I − KH) P (I − KH)ᵀ + K R Kᵀ = P − K(HP) − (HP)ᵀKᵀ + K S Kᵀ,
    ///   which holds for any gain K (Bucy & Joseph 1968), then symmetrise.
    ///
    /// On acceptance the correction δx is left in [`last_correction`](Self::last_correction)
    /// for the caller to inject.
    pub fn update(
        &mut self,
        layout: &StateLayout,
        blocks: &[BlockId],
        lin: &Linearization,
        threshold: f64,
        epoch_s: f64,
        name: &str,
    ) -> Result<UpdateResult, FilterError> {
        let n = self.dim();
        let m = lin.residual.len();
        if m > MAX_MEASUREMENT_DIM {
            return Err(FilterError::Dimension(format!(
                "measurement '{name}' has dimension {m} > {MAX_MEASUREMENT_DIM}"
            )));
        }
        self.cols.clear();
        for b in blocks {
            self.cols.extend(layout.block(*b).range());
        }
        let k_dim = self.cols.len();
        if lin.h.nrows() != m || lin.h.ncols() != k_dim || lin.r.nrows() != m || lin.r.ncols() != m {
            return Err(FilterError::Dimension(format!(
                "measurement '{name}': H is {}×{} and R {}×{}, expected {m}×{k_dim} and {m}×{m}",
                lin.h.nrows(),
                lin.h.ncols(),
                lin.r.nrows(),
                lin.r.ncols()
            )));
        }
        // PHᵀ (n × m).
        for i in 0..m {
            for r in 0..n {
                let mut acc = 0.0;
                for (j, &c) in self.cols.iter().enumerate() {
                    acc += self.p[(r, c)] * lin.h[(i, j)];
                }
                self.pht[(r, i)] = acc;
            }
        }
        // S = H (PHᵀ)[c, :] + R (m × m).
        for i in 0..m {
            for l in 0..m {
                let mut acc = lin.r[(i, l)];
                for (j, &c) in self.cols.iter().enumerate() {
                    acc += lin.h[(i, j)] * self.pht[(c, l)];
                }
                self.s[(i, l)] = acc;
            }
        }
        // Symmetrise S before factorising; keep a copy of S in the upper triangle for the
        // Joseph term (the factor overwrites the lower triangle and the diagonal).
        for i in 0..m {
            for l in 0..i {
                let v = 0.5 * (self.s[(i, l)] + self.s[(l, i)]);
                self.s[(i, l)] = v;
                self.s[(l, i)] = v;
            }
        }
        let mut s_diag = [0.0; MAX_MEASUREMENT_DIM];
        for (i, d) in s_diag.iter_mut().enumerate().take(m) {
            *d = self.s[(i, i)];
        }
        if !cholesky_in_place(&mut self.s, m) {
            return Err(FilterError::InnovationCovariance { epoch_s, measurement: name.to_string() });
        }
        // NIS = |L⁻¹ y|².
        let w = &mut self.w[..m];
        w.copy_from_slice(lin.residual.as_slice());
        forward_substitute(&self.s, w);
        let nis: f64 = w.iter().map(|v| v * v).sum();
        if nis > threshold {
            return Ok(UpdateResult { nis, accepted: false });
        }
        // K = PHᵀ S⁻¹: for each row r, solve S k_rᵀ = (PHᵀ)_rᵀ.
        for r in 0..n {
            for i in 0..m {
                w[i] = self.pht[(r, i)];
            }
            forward_substitute(&self.s, w);
            backward_substitute(&self.s, w);
            for i in 0..m {
                self.k[(r, i)] = w[i];
            }
        }
        // δx = K y.
        for r in 0..n {
            let mut acc = 0.0;
            for i in 0..m {
                acc += self.k[(r, i)] * lin.residual[i];
            }
            self.dx[r] = acc;
        }
        // Restore S (upper triangle kept the off-diagonal entries, s_diag the diagonal).
        for i in 0..m {
            self.s[(i, i)] = s_diag[i];
            for l in 0..i {
                self.s[(i, l)] = self.s[(l, i)];
            }
        }
        // Joseph form, expanded: P ← P − K PHᵀᵀ − PHᵀ Kᵀ + K S Kᵀ (only the lower triangle is
        // computed, then mirrored).
        for c in 0..n {
            // ks_c = (K S)[c, :] for the K S Kᵀ term.
            let mut ks = [0.0; MAX_MEASUREMENT_DIM];
            for (l, ksl) in ks.iter_mut().enumerate().take(m) {
                let mut acc = 0.0;
                for i in 0..m {
                    acc += self.k[(c, i)] * self.s[(i, l)];
                }
                *ksl = acc;
            }
            for r in c..n {
                let mut acc = 0.0;
                for i in 0..m {
                    acc += -self.k[(r, i)] * self.pht[(c, i)] - self.pht[(r, i)] * self.k[(c, i)]
                        + self.k[(r, i)] * ks[i];
                }
                self.p[(r, c)] += acc;
            }
        }
        for c in 0..n {
            for r in c + 1..n {
                self.p[(c, r)] = self.p[(r, c)];
            }
        }
        Ok(UpdateResult { nis, accepted: true })
    }

    /// P ← ½(P + Pᵀ).
    pub fn symmetrise(&mut self) {
        let n = self.dim();
        for c in 0..n {
            for r in c + 1..n {
                let v = 0.5 * (self.p[(r, c)] + self.p[(c, r)]);
                self.p[(r, c)] = v;
                self.p[(c, r)] = v;
            }
        }
    }

    /// Checks that every diagonal entry is finite and positive; names the block otherwise.
    pub fn check_health(&self, layout: &StateLayout, epoch_s: f64) -> Result<(), FilterError> {
        for i in 0..self.dim() {
            let v = self.p[(i, i)];
            if !(v.is_finite() && v > 0.0) {
                let (block, component) = layout
                    .locate(i)
                    .map(|(b, c)| (b.name.clone(), c))
                    .unwrap_or_else(|| ("?".to_string(), i));
                return Err(FilterError::Covariance { epoch_s, block, component, value: v });
            }
        }
        Ok(())
    }

    /// 1σ of every error-state component, written into `out` (length n).
    pub fn sigmas_into(&self, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate().take(self.dim()) {
            *o = self.p[(i, i)].max(0.0).sqrt();
        }
    }
}

/// a ← a + k·b (same length).
fn add_scaled(a: &mut [f64], b: &[f64], k: f64) {
    for (x, y) in a.iter_mut().zip(b) {
        *x += k * y;
    }
}

/// The operands of [`sparse_predict`]: Φ, Q and P column-major n × n, the pattern of Φ and
/// its work buffers (n columns padded to LD rows).
struct SparsePredict<'a> {
    n: usize,
    phi: &'a [f64],
    q: &'a [f64],
    p: &'a mut [f64],
    pat: &'a mut PhiPattern,
}

/// P ← Φ M Φᵀ + ½Q with M = P + ½Q, over the nonzero entries of Φ only (n = N ≤ LD).
///
/// With the rows split into the coupled ones c (a nonzero off the diagonal) and the diagonal
/// ones u (Φ_uu = d_u, nothing else), Φ M Φᵀ has three kinds of entries:
/// - (Φ M Φᵀ)_uv = d_u M_uv d_v;
/// - (Φ M Φᵀ)_{u c_a} = d_u (M Φ_cᵀ)_{u a};
/// - (Φ M Φᵀ)_{c_a c_b} = (Φ_c M Φ_cᵀ)_ab.
///
/// Steps:
/// 1. M = P + ½Q into the padded buffer `m`;
/// 2. Wᵀ = M Φ_cᵀ column by column, Wᵀ[:, a] = Σ_j Φ_{c_a j} M[:, j] (M is symmetric — P is
///    kept exactly symmetric, Q is symmetric to rounding — so Wᵀ is the transpose of Φ_c M);
/// 3. W = (Wᵀ)ᵀ, r × n (r = number of coupled rows);
/// 4. Z = W Φ_cᵀ, r × r, column by column, Z[:, b] = Σ_j Φ_{c_b j} W[:, j];
/// 5. the lower triangle of P from the three kinds of entries plus ½Q (its lower triangle:
///    Q is symmetric), mirrored into the upper triangle (P exactly symmetric).
///
/// For the 21-state INS (9 coupled rows, 83 of Φ's 95 nonzeros in them) this is about 2/3 of
/// the multiply-adds of Φ M Φᵀ over all the nonzeros, and without its full transpose. The
/// columns of steps 2 and 4 are accumulated in registers (LD-long arrays, 4-lane chunks);
/// multiplications and additions stay separate (no fused multiply-add), so that every build
/// gives the same bits.
#[inline(always)]
fn sparse_predict<const N: usize, const LD: usize>(s: &mut SparsePredict<'_>) {
    let n = N;
    let (phi, q) = (&s.phi[..N * N], &s.q[..N * N]);
    let pat = &mut *s.pat;
    assert!(s.n == N && s.p.len() == N * N && pat.m.len() == N * LD && pat.wt.len() == N * LD);
    assert!(pat.w.len() == N * LD && pat.z.len() == N * LD && pat.slot.len() == N);
    let r = pat.coupled.len();
    assert!(r <= N && pat.start.len() > r);
    // 1. M = P + ½Q.
    for ((mc, pc), qc) in pat.m.chunks_exact_mut(LD).zip(s.p.chunks_exact(n)).zip(q.chunks_exact(n)) {
        for ((x, &pv), &qv) in mc.iter_mut().zip(pc).zip(qc) {
            *x = pv + 0.5 * qv;
        }
    }
    // 2. Wᵀ = M Φ_cᵀ.
    for (a, &ca) in pat.coupled.iter().enumerate() {
        let mut acc = [0.0; LD];
        for &j in &pat.col[pat.start[a]..pat.start[a + 1]] {
            let v = phi[j * n + ca];
            let mut mj = [0.0; LD];
            mj.copy_from_slice(&pat.m[j * LD..(j + 1) * LD]);
            for k in 0..LD {
                acc[k] += v * mj[k];
            }
        }
        pat.wt[a * LD..(a + 1) * LD].copy_from_slice(&acc);
    }
    // 3. W = (Wᵀ)ᵀ: column j of W holds row j of Wᵀ (r entries, the rest of the padding is
    // never read).
    for a in 0..r {
        for j in 0..n {
            pat.w[j * LD + a] = pat.wt[a * LD + j];
        }
    }
    // 4. Z = W Φ_cᵀ, the r rows in 4-row chunks accumulated in registers.
    let zc = ZColumns { n, ld: LD, phi, coupled: &pat.coupled, start: &pat.start, col: &pat.col };
    match r.div_ceil(4) {
        0 => {}
        1 => zc.run::<1>(&pat.w, &mut pat.z),
        2 => zc.run::<2>(&pat.w, &mut pat.z),
        3 => zc.run::<3>(&pat.w, &mut pat.z),
        4 => zc.run::<4>(&pat.w, &mut pat.z),
        5 => zc.run::<5>(&pat.w, &mut pat.z),
        6 => zc.run::<6>(&pat.w, &mut pat.z),
        7 => zc.run::<7>(&pat.w, &mut pat.z),
        _ => zc.run::<8>(&pat.w, &mut pat.z),
    }
    // 5. Column j of Φ M Φᵀ, all rows at once (vectorised) from the entries of the diagonal
    // rows, then its coupled rows from Wᵀ or Z; plus ½Q; its lower part into P, mirrored.
    let mut d = [0.0; LD];
    for (i, di) in d.iter_mut().enumerate().take(n) {
        *di = phi[i * n + i];
    }
    for j in 0..n {
        let dj = d[j];
        let sj = pat.slot[j];
        let qj = &q[j * n..(j + 1) * n];
        let pj = &mut s.p[j * n..(j + 1) * n];
        // The coupled rows are overwritten after the vector loop, in P itself: a scalar store
        // into an array read back as vectors would stall the store-to-load forwarding.
        if sj == DIAGONAL_ROW {
            let mj = &pat.m[j * LD..j * LD + n];
            for i in j..n {
                pj[i] = d[i] * mj[i] * dj + 0.5 * qj[i];
            }
            for (a, &ca) in pat.coupled.iter().enumerate() {
                if ca >= j {
                    pj[ca] = dj * pat.wt[a * LD + j] + 0.5 * qj[ca];
                }
            }
        } else {
            let wb = &pat.wt[sj * LD..sj * LD + n];
            for i in j..n {
                pj[i] = d[i] * wb[i] + 0.5 * qj[i];
            }
            for (a, &ca) in pat.coupled.iter().enumerate() {
                if ca >= j {
                    pj[ca] = pat.z[sj * LD + a] + 0.5 * qj[ca];
                }
            }
        }
        for i in j + 1..n {
            s.p[i * n + j] = s.p[j * n + i];
        }
    }
}

/// Step 4 of [`sparse_predict`]: Z[:, b] = Σ_j Φ_{c_b j} W[:, j] for every coupled row c_b,
/// with the r ≤ 4C rows of each column in C independent 4-lane accumulators.
struct ZColumns<'a> {
    n: usize,
    ld: usize,
    phi: &'a [f64],
    coupled: &'a [usize],
    start: &'a [usize],
    col: &'a [usize],
}

impl ZColumns<'_> {
    #[inline(always)]
    fn run<const C: usize>(&self, w: &[f64], z: &mut [f64]) {
        let ld = self.ld;
        assert!(4 * C <= ld);
        for (b, &cb) in self.coupled.iter().enumerate() {
            let mut acc = [[0.0; 4]; C];
            for &j in &self.col[self.start[b]..self.start[b + 1]] {
                let v = self.phi[j * self.n + cb];
                let wj = &w[j * ld..j * ld + 4 * C];
                for (a, wc) in acc.iter_mut().zip(wj.chunks_exact(4)) {
                    for t in 0..4 {
                        a[t] += v * wc[t];
                    }
                }
            }
            for (zc, a) in z[b * ld..b * ld + 4 * C].chunks_exact_mut(4).zip(&acc) {
                zc.copy_from_slice(a);
            }
        }
    }
}

/// The NIS threshold of a gate for a measurement of dimension `dof`.
pub fn gate_threshold(gate: Gate, dof: usize) -> f64 {
    match gate {
        Gate::None => f64::INFINITY,
        Gate::ChiSquare { probability, .. } => chi2::quantile(probability, dof),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout2() -> (StateLayout, BlockId, BlockId) {
        let mut l = StateLayout::new();
        let a = l.add("a", 2).unwrap();
        let b = l.add("b", 1).unwrap();
        (l, a, b)
    }

    /// Reference: the textbook dense update with an explicit inverse.
    fn dense_update(
        p: &DMatrix<f64>,
        h: &DMatrix<f64>,
        r: &DMatrix<f64>,
        y: &DVector<f64>,
    ) -> (DMatrix<f64>, DVector<f64>) {
        let s = h * p * h.transpose() + r;
        let k = p * h.transpose() * s.try_inverse().unwrap();
        let i_kh = DMatrix::identity(p.nrows(), p.nrows()) - &k * h;
        (&i_kh * p * i_kh.transpose() + &k * r * k.transpose(), k * y)
    }

    #[test]
    fn sparse_update_matches_dense_joseph() {
        let (layout, _a, b) = layout2();
        let p0 = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, 0.1, 0.3, 1.5, -0.2, 0.1, -0.2, 0.8]);
        let mut cov = Covariance::new(p0.clone()).unwrap();
        // Measurement touching only block b (the third component).
        let mut lin = Linearization::new(1, 1);
        lin.h[(0, 0)] = 2.0;
        lin.r[(0, 0)] = 0.25;
        lin.residual[0] = 0.7;
        let res = cov.update(&layout, &[b], &lin, f64::INFINITY, 0.0, "t").unwrap();
        assert!(res.accepted);
        let h_full = DMatrix::from_row_slice(1, 3, &[0.0, 0.0, 2.0]);
        let (p_ref, dx_ref) = dense_update(&p0, &h_full, &lin.r, &lin.residual);
        assert!((cov.matrix() - p_ref).amax() < 1e-12);
        assert!((cov.last_correction() - dx_ref).amax() < 1e-12);
        let s = 4.0 * 0.8 + 0.25;
        assert!((res.nis - 0.49 / s).abs() < 1e-12);
    }

    #[test]
    fn two_dimensional_update_over_two_blocks() {
        let (layout, a, b) = layout2();
        let p0 = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, 0.1, 0.3, 1.5, -0.2, 0.1, -0.2, 0.8]);
        let mut cov = Covariance::new(p0.clone()).unwrap();
        let mut lin = Linearization::new(2, 3);
        lin.h.copy_from_slice(&[1.0, 0.5, 0.0, 1.0, 0.2, -1.0]); // column-major 2×3
        lin.r = DMatrix::from_row_slice(2, 2, &[0.3, 0.05, 0.05, 0.2]);
        lin.residual = DVector::from_column_slice(&[0.4, -0.3]);
        // Blocks given in the order b, a: H columns refer to [b0, a0, a1].
        let res = cov.update(&layout, &[b, a], &lin, f64::INFINITY, 0.0, "t").unwrap();
        let mut h_full = DMatrix::zeros(2, 3);
        for i in 0..2 {
            h_full[(i, 2)] = lin.h[(i, 0)];
            h_full[(i, 0)] = lin.h[(i, 1)];
            h_full[(i, 1)] = lin.h[(i, 2)];
        }
        let (p_ref, dx_ref) = dense_update(&p0, &h_full, &lin.r, &lin.residual);
        assert!(res.accepted);
        assert!((cov.matrix() - p_ref).amax() < 1e-12);
        assert!((cov.last_correction() - dx_ref).amax() < 1e-12);
    }

    #[test]
    fn gate_rejects_and_leaves_p_unchanged() {
        let (layout, a, _) = layout2();
        let p0 = DMatrix::identity(3, 3);
        let mut cov = Covariance::new(p0.clone()).unwrap();
        let mut lin = Linearization::new(1, 2);
        lin.h[(0, 0)] = 1.0;
        lin.r[(0, 0)] = 1.0;
        lin.residual[0] = 10.0; // NIS = 100 / 2 = 50
        let thr = gate_threshold(Gate::ChiSquare { probability: 0.999, reacquire_after: 0 }, 1);
        let res = cov.update(&layout, &[a], &lin, thr, 1.0, "t").unwrap();
        assert!(!res.accepted);
        assert!((res.nis - 50.0).abs() < 1e-12);
        assert_eq!(cov.matrix(), &p0);
    }

    #[test]
    fn predict_applies_trapezoid_noise() {
        let mut cov = Covariance::new(DMatrix::identity(2, 2)).unwrap();
        let mut tr = Transition::new(2);
        tr.phi[(0, 1)] = 0.1;
        tr.q[(1, 1)] = 0.04;
        cov.predict(&tr);
        let phi = tr.phi.clone();
        let q = tr.q.clone();
        let expect = &phi * DMatrix::<f64>::identity(2, 2) * phi.transpose()
            + (&phi * &q * phi.transpose() + &q) * 0.5;
        assert!((cov.matrix() - expect).amax() < 1e-15);
    }

    /// The sparse prediction (and the dense fallback) against the textbook formula, for
    /// patterns that change between calls, a dense Φ and several dimensions.
    #[test]
    fn predict_matches_dense_formula_for_any_pattern() {
        let mut seed = 7u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for &n in &[1usize, 3, 9, 15, 21, 24, 33] {
            let a = DMatrix::from_fn(n, n, |_, _| rnd());
            let p0 = &a * a.transpose() + DMatrix::identity(n, n);
            let mut cov = Covariance::new(p0.clone()).unwrap();
            let mut p_ref = p0;
            for (k, density) in [0.1, 0.1, 0.3, 0.9, 0.2, 0.4].into_iter().enumerate() {
                let mut tr = Transition::new(n);
                for j in 0..n {
                    for i in 0..n {
                        if i == j || rnd() + 0.5 < density {
                            tr.phi[(i, j)] = if i == j { 1.0 } else { 0.0 } + 0.1 * rnd();
                        }
                    }
                }
                // A zero on the diagonal too, after the first call.
                if k > 0 && n > 1 {
                    tr.phi[(1, 1)] = 0.0;
                }
                // INS-like calls: the last rows diagonal only (bias states), one of them with a
                // zero diagonal, the coupled rows depending on them.
                if k % 2 == 1 {
                    for i in n / 2..n {
                        for j in 0..n {
                            if j != i {
                                tr.phi[(i, j)] = 0.0;
                            }
                        }
                        tr.phi[(i / 3, i)] = rnd();
                    }
                    tr.phi[(n - 1, n - 1)] = 0.0;
                }
                let g = DMatrix::from_fn(n, n, |_, _| rnd());
                tr.q = &g * g.transpose() * 1e-3;
                cov.predict(&tr);
                let m = &p_ref + &tr.q * 0.5;
                p_ref = &tr.phi * m * tr.phi.transpose() + &tr.q * 0.5;
                let d = (cov.matrix() - &p_ref).amax() / p_ref.amax();
                assert!(d < 1e-12, "n = {n}, call {k}: relative difference {d:e}");
                assert_eq!(cov.matrix(), &cov.matrix().transpose(), "not symmetric");
            }
        }
    }

    #[test]
    fn health_check_names_the_block() {
        let (layout, _, _) = layout2();
        let mut p = DMatrix::identity(3, 3);
        p[(2, 2)] = -1e-3;
        let cov = Covariance::new(p).unwrap();
        let err = cov.check_health(&layout, 12.5).unwrap_err();
        assert!(err.to_string().contains("'b'") && err.to_string().contains("12.500"), "{err}");
    }
}

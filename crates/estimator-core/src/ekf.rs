//! The error-state EKF arithmetic on a preallocated covariance: prediction, the update with a
//! Cholesky solve and the Joseph form, symmetrisation and health checks. No heap allocation
//! after construction.

use crate::linalg::{cholesky_in_place, forward_substitute, solve_rows};
use crate::sparse_predict::PhiPattern;
use crate::{chi2, BlockId, Discretisation, FilterError, Gate, Linearization, StateLayout, Transition};
use nalgebra::{DMatrix, DMatrixView, DVector};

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
    // A zero n × n matrix for the discrete-Q prediction (allocated at its first use).
    zero_q: Option<DMatrix<f64>>,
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
            zero_q: None,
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

    /// Adds `dp` (k × k, PSD) to P over the components of `blocks` in order (k = their total
    /// dimension), keeping P symmetric.
    pub fn add_over_blocks(&mut self, layout: &StateLayout, blocks: &[BlockId], dp: &DMatrix<f64>) {
        self.cols.clear();
        for b in blocks {
            self.cols.extend(layout.block(*b).range());
        }
        if dp.nrows() != self.cols.len() || dp.ncols() != self.cols.len() {
            return;
        }
        for (a, &i) in self.cols.iter().enumerate() {
            for (b, &j) in self.cols.iter().enumerate() {
                self.p[(i, j)] += 0.5 * (dp[(a, b)] + dp[(b, a)]);
            }
        }
    }

    /// Dimension n.
    pub fn dim(&self) -> usize {
        self.p.nrows()
    }

    /// The last injected correction δx.
    pub fn last_correction(&self) -> &DVector<f64> {
        &self.dx
    }

    /// S = H P⁻ Hᵀ + R of the last [`update`](Self::update) (m × m, symmetrised), whether it
    /// was accepted or rejected.
    pub fn innovation_covariance(&self, m: usize) -> DMatrixView<'_, f64> {
        self.s.view((0, 0), (m, m))
    }

    /// The state index of each column of H in the last [`update`](Self::update) (or
    /// [`add_over_blocks`](Self::add_over_blocks)).
    pub fn touched_columns(&self) -> &[usize] {
        &self.cols
    }

    /// Prediction as the transition's [`Discretisation`] says:
    ///
    /// - [`Discretisation::ContinuousAccumulated`], the trapezoid process noise (paper eq.
    ///   6–7): P ← Φ (P + ½Q) Φᵀ + ½Q ( = Φ P Φᵀ + ½(Φ Q Φᵀ + Q) );
    /// - [`Discretisation::Discrete`]: P ← Φ P Φᵀ + Q_d (the same products with a zero Q, then
    ///   Q_d added, symmetrised).
    ///
    /// The nonzero pattern of Φ is read at every call (n² comparisons; the rows are rebuilt
    /// only when it changes). A sparse Φ (the INS one has about a fifth of its entries
    /// nonzero) goes through a product that skips its zero entries (module `sparse_predict`), a
    /// dense one through two dense products; both give the same P to rounding, exactly
    /// symmetric.
    pub fn predict(&mut self, tr: &Transition) {
        match tr.discretisation {
            Discretisation::ContinuousAccumulated => {
                if !self.phi_pattern.predict(tr.phi.as_slice(), tr.q.as_slice(), self.p.as_mut_slice()) {
                    self.predict_dense(&tr.phi, &tr.q);
                }
            }
            Discretisation::Discrete => {
                let n = self.dim();
                let zero = self.zero_q.take().unwrap_or_else(|| DMatrix::zeros(n, n));
                if !self.phi_pattern.predict(tr.phi.as_slice(), zero.as_slice(), self.p.as_mut_slice()) {
                    self.predict_dense(&tr.phi, &zero);
                }
                self.zero_q = Some(zero);
                add_scaled(self.p.as_mut_slice(), tr.q.as_slice(), 1.0);
                self.symmetrise();
            }
        }
    }

    /// P ← Φ M Φᵀ + ½Q with M = P + ½Q, by two dense products.
    fn predict_dense(&mut self, phi: &DMatrix<f64>, q: &DMatrix<f64>) {
        add_scaled(self.p.as_mut_slice(), q.as_slice(), 0.5);
        phi.transpose_to(&mut self.phi_t);
        self.tmp.gemm(1.0, phi, &self.p, 0.0);
        self.p.gemm(1.0, &self.tmp, &self.phi_t, 0.0);
        add_scaled(self.p.as_mut_slice(), q.as_slice(), 0.5);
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
            self.restore_s(m, &s_diag);
            return Ok(UpdateResult { nis, accepted: false });
        }
        // K = PHᵀ S⁻¹: for each row r, solve S k_rᵀ = (PHᵀ)_rᵀ.
        solve_rows(&self.s, &self.pht, &mut self.k, w, n);
        // δx = K y.
        for r in 0..n {
            let mut acc = 0.0;
            for i in 0..m {
                acc += self.k[(r, i)] * lin.residual[i];
            }
            self.dx[r] = acc;
        }
        self.restore_s(m, &s_diag);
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

    /// Rescales the covariance of what `h` observes, component by component, and leaves the
    /// rest of the state's distribution given it unchanged. With y = H δx and A = H P Hᵀ, P is
    /// the conditional covariance of δx given y, C = P − G A Gᵀ, plus the part carried by y,
    /// G A Gᵀ, with the regression G = P Hᵀ A⁻¹. With F = diag(`factors`) the part carried by
    /// y becomes G F^½ A F^½ Gᵀ:
    ///
    ///   P ← C + G F^½ A F^½ Gᵀ = P + G (F^½ A F^½ − A) Gᵀ,   H P Hᵀ ← F^½ A F^½
    ///
    /// (H C Hᵀ = A − A A⁻¹ A = 0). For any fᵢ > 0 the result is positive semi-definite (a sum
    /// of C ⪰ 0 and a congruence of A ≻ 0) and exactly symmetric; with every fᵢ = f,
    /// H P Hᵀ ← f A and the cross-covariances with y scale by f. Returns false, with P
    /// unchanged, when A is not positive definite, a factor is not finite and > 0, every factor
    /// is 1, or the dimensions disagree. H is over the components of `blocks` in order (as in
    /// [`update`](Self::update)). No allocation.
    pub fn rescale_observed(
        &mut self,
        layout: &StateLayout,
        blocks: &[BlockId],
        h: &DMatrix<f64>,
        factors: &[f64],
    ) -> bool {
        let n = self.dim();
        let m = h.nrows();
        if factors.len() != m
            || factors.iter().any(|f| !(f.is_finite() && *f > 0.0))
            || factors.iter().all(|f| *f == 1.0)
            || m == 0
            || m > MAX_MEASUREMENT_DIM
        {
            return false;
        }
        self.cols.clear();
        for b in blocks {
            self.cols.extend(layout.block(*b).range());
        }
        if h.ncols() != self.cols.len() {
            return false;
        }
        // PHᵀ (n × m) and A = H PHᵀ[c, :] (m × m, symmetrised; a copy kept for M).
        for i in 0..m {
            for r in 0..n {
                let mut acc = 0.0;
                for (j, &c) in self.cols.iter().enumerate() {
                    acc += self.p[(r, c)] * h[(i, j)];
                }
                self.pht[(r, i)] = acc;
            }
        }
        let mut a = [[0.0; MAX_MEASUREMENT_DIM]; MAX_MEASUREMENT_DIM];
        for i in 0..m {
            for l in 0..=i {
                let mut acc = 0.0;
                for (j, &c) in self.cols.iter().enumerate() {
                    acc += 0.5 * (h[(i, j)] * self.pht[(c, l)] + h[(l, j)] * self.pht[(c, i)]);
                }
                a[i][l] = acc;
                a[l][i] = acc;
                self.s[(i, l)] = acc;
                self.s[(l, i)] = acc;
            }
        }
        if !cholesky_in_place(&mut self.s, m) {
            return false;
        }
        // G = PHᵀ A⁻¹, row by row (A g_rᵀ = (PHᵀ)_rᵀ), in K's buffer.
        solve_rows(&self.s, &self.pht, &mut self.k, &mut self.w[..m], n);
        // GM with M = F^½ A F^½ − A, in PHᵀ's buffer.
        for r in 0..n {
            for l in 0..m {
                let mut acc = 0.0;
                for i in 0..m {
                    acc += self.k[(r, i)] * a[i][l] * ((factors[i] * factors[l]).sqrt() - 1.0);
                }
                self.pht[(r, l)] = acc;
            }
        }
        for c in 0..n {
            for r in c..n {
                let mut acc = 0.0;
                for i in 0..m {
                    acc += 0.5 * (self.pht[(r, i)] * self.k[(c, i)] + self.k[(r, i)] * self.pht[(c, i)]);
                }
                self.p[(r, c)] += acc;
                self.p[(c, r)] = self.p[(r, c)];
            }
        }
        true
    }

    /// Restores S over its lower triangle after the Cholesky factorisation (the upper
    /// triangle kept the off-diagonal entries, `s_diag` the diagonal).
    fn restore_s(&mut self, m: usize, s_diag: &[f64; MAX_MEASUREMENT_DIM]) {
        for i in 0..m {
            self.s[(i, i)] = s_diag[i];
            for l in 0..i {
                self.s[(i, l)] = self.s[(l, i)];
            }
        }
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
        // Fast path, one branch: the smallest diagonal entry is positive and their sum finite
        // (a NaN or an infinity makes the sum non-finite; a sum that overflows only sends a
        // healthy P through the exact check below).
        let n = self.dim();
        let p = self.p.as_slice();
        let (mut lo, mut sum) = (f64::INFINITY, 0.0);
        for i in 0..n {
            let v = p[i * (n + 1)];
            lo = if v < lo { v } else { lo };
            sum += v;
        }
        if lo > 0.0 && sum.is_finite() {
            return Ok(());
        }
        for i in 0..n {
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

    /// 1σ of every error-state component, σ_i = √max(P_ii, 0), written into `out` (its first
    /// min(n, `out.len()`) entries).
    ///
    /// P_ii is entry i(n + 1) of the column-major storage; the diagonal is read two entries at
    /// a time, so that the two square roots are one packed `sqrtpd` (the same correctly
    /// rounded square root as the scalar one).
    pub fn sigmas_into(&self, out: &mut [f64]) {
        let n = self.dim();
        let m = out.len().min(n);
        let p = self.p.as_slice();
        assert_eq!(p.len(), n * n);
        let step = n + 1;
        let sigma = |d: f64| d.max(0.0).sqrt();
        // In both loops below the entry read is k = i(n + 1) for the component i < m ≤ n being
        // written, and i(n + 1) ≤ (n − 1)(n + 1) = n² − 1 < n² = p.len() (asserted above).
        let mut pairs = out[..m].chunks_exact_mut(2);
        let mut k = 0;
        for pair in &mut pairs {
            // SAFETY: k and k + n + 1 are the entries of components i and i + 1 < m (see above).
            let (a, b) = unsafe { (*p.get_unchecked(k), *p.get_unchecked(k + step)) };
            pair[0] = sigma(a);
            pair[1] = sigma(b);
            k += 2 * step;
        }
        for o in pairs.into_remainder() {
            // SAFETY: k is the entry of the last component m − 1 (see above).
            *o = sigma(unsafe { *p.get_unchecked(k) });
        }
    }
}

/// a ← a + k·b (same length).
fn add_scaled(a: &mut [f64], b: &[f64], k: f64) {
    for (x, y) in a.iter_mut().zip(b) {
        *x += k * y;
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

    /// The rescale of what H observes: H P Hᵀ becomes F^½ A F^½, the conditional covariance of
    /// δx given y = H δx is unchanged, P stays symmetric positive definite (also for factors
    /// below 1).
    #[test]
    fn rescale_observed_scales_the_observed_marginal_only() {
        let (layout, a, b) = layout2();
        let p0 = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, 0.1, 0.3, 1.5, -0.2, 0.1, -0.2, 0.8]);
        // H over [b0, a0, a1] (2 × 3), as in the two-block update.
        let h = DMatrix::from_row_slice(2, 3, &[1.0, 0.5, 0.0, 1.0, 0.2, -1.0]);
        let mut h_full = DMatrix::zeros(2, 3);
        for i in 0..2 {
            h_full[(i, 2)] = h[(i, 0)];
            h_full[(i, 0)] = h[(i, 1)];
            h_full[(i, 1)] = h[(i, 2)];
        }
        let conditional = |p: &DMatrix<f64>| {
            let a = &h_full * p * h_full.transpose();
            p - p * h_full.transpose() * a.try_inverse().unwrap() * &h_full * p
        };
        for factors in [[4.0, 4.0], [9.0, 1.0], [0.25, 2.0]] {
            let mut cov = Covariance::new(p0.clone()).unwrap();
            assert!(cov.rescale_observed(&layout, &[b, a], &h, &factors));
            let p = cov.matrix();
            let a0 = &h_full * &p0 * h_full.transpose();
            let a1 = &h_full * p * h_full.transpose();
            for i in 0..2 {
                for j in 0..2 {
                    let want = a0[(i, j)] * (factors[i] * factors[j]).sqrt();
                    assert!((a1[(i, j)] - want).abs() < 1e-12, "{factors:?}: A {a1} vs {a0}");
                }
            }
            assert!((conditional(p) - conditional(&p0)).abs().max() < 1e-12);
            assert_eq!(p, &p.transpose());
            assert!(p.clone().cholesky().is_some());
        }
        // Nothing to do, or a bad factor: P unchanged.
        let mut cov = Covariance::new(p0.clone()).unwrap();
        assert!(!cov.rescale_observed(&layout, &[b, a], &h, &[1.0, 1.0]));
        assert!(!cov.rescale_observed(&layout, &[b, a], &h, &[2.0, f64::NAN]));
        assert!(!cov.rescale_observed(&layout, &[b, a], &h, &[2.0, -1.0]));
        assert_eq!(cov.matrix(), &p0);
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

    /// A discrete Q_d is added once, not through the trapezoid, for a sparse and a dense Φ.
    #[test]
    fn predict_applies_discrete_noise() {
        for dense in [false, true] {
            let p0 = DMatrix::from_row_slice(2, 2, &[2.0, 0.3, 0.3, 1.0]);
            let mut cov = Covariance::new(p0.clone()).unwrap();
            let mut tr = Transition::new(2);
            tr.discretisation = Discretisation::Discrete;
            tr.phi[(0, 1)] = 0.5;
            if dense {
                tr.phi[(1, 0)] = -0.2;
            }
            tr.q = DMatrix::from_row_slice(2, 2, &[0.01, 0.02, 0.02, 0.04]);
            cov.predict(&tr);
            let expect = &tr.phi * &p0 * tr.phi.transpose() + &tr.q;
            assert!((cov.matrix() - &expect).amax() < 1e-15, "dense {dense}: {} vs {expect}", cov.matrix());
            // The trapezoid differs by ½(ΦQΦᵀ − Q) ≠ 0 here: the declaration matters.
            let mut trap = Covariance::new(p0.clone()).unwrap();
            tr.discretisation = Discretisation::ContinuousAccumulated;
            trap.predict(&tr);
            assert!((trap.matrix() - &expect).amax() > 1e-3);
        }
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

    /// σ_i = √max(P_ii, 0) for the first min(n, len) components, read from the diagonal of a
    /// full P (distinct off-diagonal entries, so that a wrong stride reads a wrong value), for
    /// an odd n (the pairs and the remainder), a shorter and a longer output.
    #[test]
    fn sigmas_are_the_square_roots_of_the_diagonal() {
        let n = 5;
        let diag = [4.0, 9.0, -1.0, 0.25, 16.0];
        let p = DMatrix::from_fn(n, n, |i, j| if i == j { diag[i] } else { 100.0 + (i + j) as f64 });
        let cov = Covariance::new(p).unwrap();
        let mut out = [-7.0; 7];
        cov.sigmas_into(&mut out);
        assert_eq!(out, [2.0, 3.0, 0.0, 0.5, 4.0, -7.0, -7.0]);
        let mut out = [-7.0; 3];
        cov.sigmas_into(&mut out);
        assert_eq!(out, [2.0, 3.0, 0.0]);
        let mut out = [-7.0; 4];
        cov.sigmas_into(&mut out);
        assert_eq!(out, [2.0, 3.0, 0.0, 0.5]);
    }

    /// P ← P + ½(dp + dpᵀ) over the blocks in the order given; a dp of the wrong size changes
    /// nothing.
    #[test]
    fn add_over_blocks_adds_the_symmetric_part_in_block_order() {
        let (layout, a, b) = layout2();
        let p0 = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, 0.1, 0.3, 1.5, -0.2, 0.1, -0.2, 0.8]);
        let mut cov = Covariance::new(p0.clone()).unwrap();
        // Rows and columns of dp: [b0, a0, a1] = state components [2, 0, 1].
        let dp = DMatrix::from_row_slice(3, 3, &[1.0, 0.2, 0.4, 0.6, 2.0, 0.1, 0.0, 0.3, 3.0]);
        cov.add_over_blocks(&layout, &[b, a], &dp);
        assert_eq!(cov.touched_columns(), &[2, 0, 1]);
        let idx = [2, 0, 1];
        let mut expect = p0.clone();
        for (x, &i) in idx.iter().enumerate() {
            for (y, &j) in idx.iter().enumerate() {
                expect[(i, j)] += 0.5 * (dp[(x, y)] + dp[(y, x)]);
            }
        }
        assert!((cov.matrix() - &expect).amax() < 1e-15, "{} vs {expect}", cov.matrix());
        assert_eq!(expect[(2, 0)], 0.1 + 0.4, "the reference itself");
        // A dp that is 3 × 2 or 2 × 3 for three components is ignored.
        let before = cov.matrix().clone();
        cov.add_over_blocks(&layout, &[b, a], &DMatrix::from_element(3, 2, 1.0));
        cov.add_over_blocks(&layout, &[b, a], &DMatrix::from_element(2, 3, 1.0));
        assert_eq!(cov.matrix(), &before);
    }

    /// S = H P⁻ Hᵀ + R and the touched columns stay readable after an accepted and after a
    /// rejected update.
    #[test]
    fn innovation_covariance_and_columns_of_the_last_update() {
        let (layout, a, b) = layout2();
        let p0 = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, 0.1, 0.3, 1.5, -0.2, 0.1, -0.2, 0.8]);
        let mut lin = Linearization::new(2, 3);
        lin.h.copy_from_slice(&[1.0, 0.5, 0.0, 1.0, 0.2, -1.0]); // column-major 2×3
        lin.r = DMatrix::from_row_slice(2, 2, &[0.3, 0.05, 0.05, 0.2]);
        lin.residual = DVector::from_column_slice(&[0.4, -0.3]);
        let mut h_full = DMatrix::zeros(2, 3);
        for i in 0..2 {
            h_full[(i, 2)] = lin.h[(i, 0)];
            h_full[(i, 0)] = lin.h[(i, 1)];
            h_full[(i, 1)] = lin.h[(i, 2)];
        }
        let s_ref = &h_full * &p0 * h_full.transpose() + &lin.r;
        for threshold in [f64::INFINITY, 0.0] {
            let mut cov = Covariance::new(p0.clone()).unwrap();
            let res = cov.update(&layout, &[b, a], &lin, threshold, 0.0, "t").unwrap();
            assert_eq!(res.accepted, threshold > 0.0);
            assert!((cov.innovation_covariance(2) - &s_ref).amax() < 1e-14, "threshold {threshold}");
            assert_eq!(cov.innovation_covariance(1).shape(), (1, 1));
            assert_eq!(cov.touched_columns(), &[2, 0, 1]);
        }
    }

    /// Gate boundary: a NIS equal to the threshold is accepted (reject only when above).
    #[test]
    fn a_nis_at_the_threshold_is_accepted() {
        let (layout, _, b) = layout2();
        let mut p0 = DMatrix::identity(3, 3);
        p0[(2, 2)] = 0.5;
        let mut lin = Linearization::new(1, 1);
        lin.h[(0, 0)] = 1.0;
        lin.r[(0, 0)] = 0.5;
        lin.residual[0] = 2.0; // S = 1, NIS = 4 exactly
        let mut cov = Covariance::new(p0.clone()).unwrap();
        let res = cov.update(&layout, &[b], &lin, 4.0, 0.0, "t").unwrap();
        assert_eq!(res, UpdateResult { nis: 4.0, accepted: true });
        let res = Covariance::new(p0).unwrap().update(&layout, &[b], &lin, 3.999, 0.0, "t").unwrap();
        assert!(!res.accepted);
    }

    /// The largest measurement dimension is accepted, one more is an error; an H or R of the
    /// wrong size in any one of its four dimensions is an error naming the measurement.
    #[test]
    fn measurement_dimensions_are_checked() {
        let mut layout = StateLayout::new();
        let big = layout.add("big", MAX_MEASUREMENT_DIM + 1).unwrap();
        let n = MAX_MEASUREMENT_DIM + 1;
        let mut cov = Covariance::new(DMatrix::identity(n, n)).unwrap();
        let m = MAX_MEASUREMENT_DIM;
        let mut lin = Linearization::new(m, n);
        for i in 0..m {
            lin.h[(i, i)] = 1.0;
            lin.r[(i, i)] = 1.0;
            lin.residual[i] = 0.1;
        }
        let res = cov.update(&layout, &[big], &lin, f64::INFINITY, 0.0, "twelve").unwrap();
        assert!(res.accepted && (res.nis - 12.0 * 0.01 / 2.0).abs() < 1e-12, "{res:?}");
        let lin13 = Linearization::new(m + 1, n);
        let err = cov.update(&layout, &[big], &lin13, f64::INFINITY, 0.0, "thirteen").unwrap_err();
        assert!(matches!(err, FilterError::Dimension(_)) && err.to_string().contains("thirteen"), "{err}");
        let (layout, a, _) = layout2();
        let mut cov = Covariance::new(DMatrix::identity(3, 3)).unwrap();
        let mut good = Linearization::new(2, 2);
        good.r = DMatrix::identity(2, 2);
        assert!(cov.update(&layout, &[a], &good, f64::INFINITY, 0.0, "ok").is_ok());
        let wrong = [
            (DMatrix::zeros(1, 2), DMatrix::zeros(2, 2)),
            (DMatrix::zeros(2, 3), DMatrix::zeros(2, 2)),
            (DMatrix::zeros(2, 2), DMatrix::zeros(1, 2)),
            (DMatrix::zeros(2, 2), DMatrix::zeros(2, 1)),
        ];
        for (k, (h, r)) in wrong.into_iter().enumerate() {
            let mut lin = Linearization::new(2, 2);
            lin.h = h;
            lin.r = r;
            let err = cov.update(&layout, &[a], &lin, f64::INFINITY, 0.0, "bad").unwrap_err();
            assert!(matches!(err, FilterError::Dimension(_)), "case {k}: {err}");
        }
    }

    /// The fast path of the health check (smallest diagonal entry positive, sum finite) is
    /// taken only by a healthy P: a negative, zero, infinite or NaN diagonal entry is named,
    /// whatever the off-diagonal entries (all positive here, so that a wrong stride in the
    /// fast path would see a healthy diagonal).
    #[test]
    fn health_check_rejects_every_unhealthy_diagonal() {
        let (layout, _, _) = layout2();
        let full = |d: [f64; 3]| DMatrix::from_fn(3, 3, |i, j| if i == j { d[i] } else { 0.5 });
        assert!(Covariance::new(full([1.0, 2.0, 3.0])).unwrap().check_health(&layout, 0.0).is_ok());
        let cases = [
            ([1.0, 1.0, -1e-3], "'b'"),
            ([1.0, 1.0, 0.0], "'b'"),
            ([f64::INFINITY, 1.0, 1.0], "'a'"),
            ([1.0, f64::NAN, 1.0], "'a'"),
            ([1.0, 1.0, f64::NEG_INFINITY], "'b'"),
        ];
        for (d, block) in cases {
            let err = Covariance::new(full(d)).unwrap().check_health(&layout, 3.0).unwrap_err();
            assert!(err.to_string().contains(block), "{d:?}: {err}");
            match err {
                FilterError::Covariance { value, .. } => {
                    let bad = d.iter().copied().find(|v| !(v.is_finite() && *v > 0.0)).unwrap();
                    assert!(value == bad || (value.is_nan() && bad.is_nan()), "{d:?}: value {value}");
                }
                other => panic!("{d:?}: {other}"),
            }
        }
    }

    /// No gate: an infinite threshold; a χ² gate: the quantile at its probability.
    #[test]
    fn gate_thresholds() {
        assert_eq!(gate_threshold(Gate::None, 3), f64::INFINITY);
        let t = gate_threshold(Gate::ChiSquare { probability: 0.95, reacquire_after: 0 }, 1);
        assert!((t - 3.841_458_820_694_124).abs() < 1e-9, "{t}");
    }
}

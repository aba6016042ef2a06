//! The Rauch–Tung–Striebel backward pass on the error-state filter with resets, and the
//! full-rate smoothed outputs.
//!
//! ## Derivation
//!
//! Let k = 0 … N−1 be the update epochs ([`crate::recorder`]), x⁻_k, P⁻_k the forward
//! filter's nominal state and covariance before the updates of epoch k and x⁺_k, P⁺_k after
//! them, and Φ_{k+1,k} the transition of the error state from k (after its updates) to k+1
//! (before them). The forward filter works with the error δx of a nominal state that it
//! corrects and resets at every update; at each epoch the *distribution* it holds is
//! x ~ x⁺_k ⊕ N(0, P⁺_k), and its one-step prediction is x ~ x⁻_{k+1} ⊕ N(0, P⁻_{k+1}) with
//! P⁻_{k+1} = Φ P⁺_k Φᵀ + Q_{k+1,k}, the errors of the two linked by δx⁻_{k+1} = Φ δx⁺_k + w.
//! The RTS smoother (Rauch, Tung & Striebel 1965; Groves 2013, §3.4.2; Särkkä 2013, ch. 8,
//! Theorem 8.2) conditions each epoch on the smoothed successor. Written in each epoch's own
//! error coordinates — the smoothed state expressed as an error about the forward nominal
//! state — it reads
//!
//! > e⁻_{k+1} = x_s(k+1) ⊖ x⁻_{k+1}   (the smoothed state as an error about the *predicted*
//! >   nominal state, through the inverse retraction: the attitude by the rotation log)
//! > C_k = P⁺_k Φᵀ (P⁻_{k+1})⁻¹
//! > x_s(k) = x⁺_k ⊕ C_k e⁻_{k+1}
//! > P_s(k) = P⁺_k + C_k (P_s(k+1) − P⁻_{k+1}) C_kᵀ,
//!
//! starting from x_s(N−1) = x⁺_{N−1}, P_s(N−1) = P⁺_{N−1}. The textbook mean update
//! x̂⁺_k + C_k (x̂_s,k+1 − x̂⁻_{k+1}) is the special case of a vector state, where ⊕/⊖ are + and
//! −. Because the backward pass differences the nominal states the filter really had, the
//! forward filter's injections and resets (x⁺ = x⁻ ⊕ δx, δx ← 0, reset Jacobian I) need no
//! modelling: they are in x⁻ and x⁺. The first-order terms left out are those of the
//! retraction's curvature (the attitude: the difference between exp(a)·exp(b) and exp(a + b),
//! O(|φ|²) with |φ| the smoothed attitude correction, micro-radians to milliradians here).
//!
//! Numerics:
//! - C_k is never formed through an inverse: C_kᵀ = (P⁻_{k+1})⁻¹ Φ P⁺_k solves one Cholesky
//!   factorisation of P⁻_{k+1} for n right-hand sides. When P⁻_{k+1} is not positive definite
//!   the gain is set to 0: x_s(k) = x⁺_k,
//!   P_s(k) = P⁺_k (a *gain fallback*, counted).
//! - P_s(k) is symmetrised and checked positive semi-definite by a Cholesky factorisation of
//!   P_s + ε·diag(P⁺) (ε = 1e-12); if it fails, P_s(k) = P⁺_k, the forward covariance, which is
//!   always a valid (conservative) bound (a *covariance fallback*, counted).
//! - Disagreement: under the model the smoothed correction e⁺_k = x_s(k) ⊖ x⁺_k has covariance
//!   P⁺_k − P_s(k) ≤ P⁺_k, so a component |e⁺_k,i| > `disagreement_sigma`·√P⁺_k,ii means the
//!   models broke (a wrong update, an unseen reset). That epoch falls back to the forward
//!   solution (x_s = x⁺, P_s = P⁺; counted), and the pass continues from it.
//!
//! ## Full-rate outputs
//!
//! Between two update epochs k and k+1 the forward solution x_f(t) is propagated without
//! correction. The smoothed solution there is x_s(t) = x_f(t) ⊕ e(t) with the correction
//! interpolated linearly in time between its two ends, e(t) = (1−w) e⁺_k + w e⁻_{k+1},
//! w = (t − t_k)/(t_{k+1} − t_k): e⁺_k = x_s(k) ⊖ x⁺_k just after epoch k and
//! e⁻_{k+1} = x_s(k+1) ⊖ x⁻_{k+1} just before epoch k+1, so the output is continuous and exact
//! at the epochs. The exact RTS value between epochs is e(t) = P(t) Φ(k+1,t)ᵀ (P⁻_{k+1})⁻¹ e⁻_{k+1};
//! its error against the linear interpolation is the curvature of the forward error growth over
//! one update interval: zero with constraint updates at every IMU epoch, O(½ a δt²) of position
//! over a GNSS interval δt for an error acceleration a (millimetres at 1 Hz), and large only
//! over a long stretch *without any update* (then the smoothed epochs at both ends are exact
//! and the interior is a chord). The σ is interpolated the same way as a variance ratio:
//! σ_s,i(t) = σ_f,i(t) · √((1−w) r⁺_k,i + w r⁻_{k+1,i}), r⁺ = P_s/P⁺ and r⁻ = P_s/P⁻ of the
//! diagonal, so that it too is exact at both ends.

use crate::recorder::RtsRecorder;
use crate::store::RecordStore;
use crate::{unpack, ErrorState, SmootherError};
use nalgebra::{DMatrix, DVector};

/// Counts of the backward pass, for a run summary.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SmootherReport {
    /// The method (`rts` or `two_filter`).
    pub method: String,
    /// Update epochs smoothed (the initial epoch included).
    pub epochs: usize,
    /// Full-rate forward samples recorded.
    pub samples: usize,
    /// Epochs that fell back to the forward solution: smoothed and forward disagreed by more
    /// than `disagreement_sigma` forward σ on a component.
    pub disagreement_fallbacks: usize,
    /// Epochs whose smoothed covariance failed the PSD check (P_s = P⁺ used).
    pub covariance_fallbacks: usize,
    /// Epochs whose P⁻ of the next epoch was not positive definite (gain 0).
    pub gain_fallbacks: usize,
    /// Re-acquisition inflations after an earlier update of the same epoch (not in P⁻).
    pub unmodelled_inflations: u64,
    /// Re-anchorings of state components seen by the recorder (each a transition J in Φ).
    pub resets: u64,
    /// The disagreement threshold (forward σ).
    pub disagreement_sigma: f64,
    /// Bytes spilled to the temporary files.
    pub spilled_bytes: u64,
    /// Anchor states kept in memory.
    pub anchors: usize,
    /// `two_filter`: forward epochs without a backward estimate at their time (the forward
    /// solution kept, counted among the gain fallbacks too); 0 for `rts`.
    pub unmatched_epochs: usize,
}

/// One smoothed update epoch, as the backward pass visits it (from the last to the first).
pub struct SmoothedEpoch<'a, S> {
    /// Index of the epoch (0: the initial epoch).
    pub index: usize,
    /// Epoch (s).
    pub t_s: f64,
    /// The smoothed state x_s(k).
    pub state: &'a S,
    /// The smoothed covariance P_s(k).
    pub covariance: &'a DMatrix<f64>,
    /// The forward state after the epoch's updates, x⁺_k.
    pub forward: &'a S,
    /// The forward covariance P⁺_k.
    pub forward_covariance: &'a DMatrix<f64>,
    /// Whether this epoch fell back to the forward solution.
    pub fallback: bool,
}

/// One full-rate smoothed output sample ([`SmoothedRun::for_each_output`]).
pub struct OutputSample<'a, S> {
    /// Time (s).
    pub t_s: f64,
    /// The smoothed state.
    pub state: &'a S,
    /// The smoothed σ of every error-state component.
    pub sigma: &'a [f64],
    /// The forward state.
    pub forward: &'a S,
    /// The forward σ.
    pub forward_sigma: &'a [f64],
}

/// The result of the backward pass: per-epoch corrections, ready for the full-rate outputs.
pub struct SmoothedRun<S> {
    pub(crate) recorder: RtsRecorder<S>,
    /// Per epoch (forward index k at record N−1−k): t, e⁺ (n), e⁻ (n), r⁺ (n), r⁻ (n).
    pub(crate) results: RecordStore,
    /// What the backward pass did.
    pub report: SmootherReport,
}

/// Forward and backward records of the pass.
pub(crate) struct Epoch {
    pub(crate) t_s: f64,
    pub(crate) anchor: usize,
    pub(crate) dminus: Vec<f64>,
    pub(crate) dplus: Vec<f64>,
    pub(crate) phi: DMatrix<f64>,
    pub(crate) pminus: DMatrix<f64>,
    pub(crate) pplus: DMatrix<f64>,
}

impl Epoch {
    /// An empty epoch record of dimension `n`.
    pub(crate) fn zeros(n: usize) -> Self {
        Self {
            t_s: 0.0,
            anchor: 0,
            dminus: vec![0.0; n],
            dplus: vec![0.0; n],
            phi: DMatrix::zeros(n, n),
            pminus: DMatrix::zeros(n, n),
            pplus: DMatrix::zeros(n, n),
        }
    }
}

impl<S: ErrorState + Clone + 'static> RtsRecorder<S> {
    pub(crate) fn read_epoch(
        &mut self,
        k: usize,
        buf: &mut [f64],
        e: &mut Epoch,
    ) -> Result<(), SmootherError> {
        self.epochs.read(k, buf)?;
        let el = self.el;
        e.t_s = buf[0];
        e.anchor = buf[1] as usize;
        e.dminus.copy_from_slice(&buf[el.dminus()]);
        e.dplus.copy_from_slice(&buf[el.dplus()]);
        if el.transition {
            e.phi.as_mut_slice().copy_from_slice(&buf[el.phi()]);
        }
        unpack(&buf[el.pminus()], &mut e.pminus);
        unpack(&buf[el.pplus()], &mut e.pplus);
        Ok(())
    }

    pub(crate) fn restore(&self, anchor: usize, d: &[f64]) -> Result<S, SmootherError> {
        let a = self
            .anchors
            .get(anchor)
            .ok_or_else(|| SmootherError::Recording(format!("anchor {anchor} missing")))?;
        let mut x = a.clone();
        x.inject(&self.layout, d);
        Ok(x)
    }

    /// Runs the backward pass, calling `visit` at every update epoch from the last to the
    /// first (module docs), and returns the corrections for [`SmoothedRun::for_each_output`].
    pub fn smooth(
        mut self,
        mut visit: impl FnMut(&SmoothedEpoch<'_, S>),
    ) -> Result<SmoothedRun<S>, SmootherError> {
        if !self.el.transition {
            return Err(SmootherError::Recording(
                "RTS needs the transitions between the epochs: recorded without them (SmootherOptions::transition)"
                    .into(),
            ));
        }
        self.finish_recording()?;
        let n = self.el.n;
        let count = self.epochs.len();
        if count == 0 {
            return Err(SmootherError::Recording("no epoch recorded".into()));
        }
        let mut report = SmootherReport {
            method: "rts".into(),
            epochs: count,
            samples: self.full.len(),
            unmodelled_inflations: self.unmodelled_inflations,
            resets: self.resets,
            disagreement_sigma: self.options.disagreement_sigma,
            anchors: self.anchors.len(),
            ..Default::default()
        };
        let mut results = RecordStore::new(1 + 4 * n, self.options.memory_bytes);
        let mut buf = vec![0.0; self.el.len()];
        let new_epoch = || Epoch::zeros(n);
        let (mut next, mut cur) = (new_epoch(), new_epoch());
        let mut row = vec![0.0; 1 + 4 * n];
        let mut e_minus = vec![0.0; n];
        let mut e_plus = vec![0.0; n];

        // The last epoch: x_s = x⁺, P_s = P⁺.
        self.read_epoch(count - 1, &mut buf, &mut next)?;
        let mut xs_next = self.restore(next.anchor, &next.dplus)?;
        let mut ps_next = next.pplus.clone();
        {
            let fwd = xs_next.clone();
            visit(&SmoothedEpoch {
                index: count - 1,
                t_s: next.t_s,
                state: &xs_next,
                covariance: &ps_next,
                forward: &fwd,
                forward_covariance: &next.pplus,
                fallback: false,
            });
        }
        let xminus_next = self.restore(next.anchor, &next.dminus)?;
        xs_next.difference(&self.layout, &xminus_next, &mut e_minus);
        write_row(
            &mut row,
            next.t_s,
            &vec![0.0; n],
            &e_minus,
            &ratio(&ps_next, &next.pplus),
            &ratio(&ps_next, &next.pminus),
        );
        results.push(&row)?;

        let mut rhs = DMatrix::zeros(n, n);
        for k in (0..count - 1).rev() {
            self.read_epoch(k, &mut buf, &mut cur)?;
            let xplus = self.restore(cur.anchor, &cur.dplus)?;
            // C_kᵀ = (P⁻_{k+1})⁻¹ Φ_{k+1,k} P⁺_k by Cholesky.
            rhs.gemm(1.0, &next.phi, &cur.pplus, 0.0);
            let gain_t = nalgebra::Cholesky::new(next.pminus.clone()).map(|ch| ch.solve(&rhs));
            let mut fallback = false;
            let (xs, ps) = match gain_t {
                Some(ct) => {
                    let c = ct.transpose();
                    let g = DVector::from_column_slice(&e_minus);
                    let corr = &c * g;
                    let far = (0..n).any(|i| {
                        let s = cur.pplus[(i, i)].max(0.0).sqrt();
                        !corr[i].is_finite() || corr[i].abs() > self.options.disagreement_sigma * s
                    });
                    if far {
                        report.disagreement_fallbacks += 1;
                        fallback = true;
                        (xplus.clone(), cur.pplus.clone())
                    } else {
                        let mut x = xplus.clone();
                        x.inject(&self.layout, corr.as_slice());
                        let d = &ps_next - &next.pminus;
                        let mut p = &cur.pplus + &c * d * c.transpose();
                        symmetrise(&mut p);
                        if psd(&p, &cur.pplus) {
                            (x, p)
                        } else {
                            report.covariance_fallbacks += 1;
                            (x, cur.pplus.clone())
                        }
                    }
                }
                None => {
                    report.gain_fallbacks += 1;
                    fallback = true;
                    (xplus.clone(), cur.pplus.clone())
                }
            };
            visit(&SmoothedEpoch {
                index: k,
                t_s: cur.t_s,
                state: &xs,
                covariance: &ps,
                forward: &xplus,
                forward_covariance: &cur.pplus,
                fallback,
            });
            xs.difference(&self.layout, &xplus, &mut e_plus);
            let xminus = self.restore(cur.anchor, &cur.dminus)?;
            xs.difference(&self.layout, &xminus, &mut e_minus);
            write_row(
                &mut row,
                cur.t_s,
                &e_plus,
                &e_minus,
                &ratio(&ps, &cur.pplus),
                &ratio(&ps, &cur.pminus),
            );
            results.push(&row)?;
            std::mem::swap(&mut cur, &mut next);
            xs_next = xs;
            ps_next = ps;
        }
        drop(xs_next);
        results.flush()?;
        report.spilled_bytes = [&self.epochs, &self.full, &results]
            .iter()
            .map(|s| (s.len().saturating_sub(s.memory_records()) * s.record_len() * 8) as u64)
            .sum();
        Ok(SmoothedRun { recorder: self, results, report })
    }
}

pub(crate) fn write_row(
    row: &mut [f64],
    t: f64,
    e_plus: &[f64],
    e_minus: &[f64],
    r_plus: &[f64],
    r_minus: &[f64],
) {
    let n = e_plus.len();
    row[0] = t;
    row[1..1 + n].copy_from_slice(e_plus);
    row[1 + n..1 + 2 * n].copy_from_slice(e_minus);
    row[1 + 2 * n..1 + 3 * n].copy_from_slice(r_plus);
    row[1 + 3 * n..1 + 4 * n].copy_from_slice(r_minus);
}

/// diag(P_s) / diag(P_f), 1 where P_f has no variance.
pub(crate) fn ratio(ps: &DMatrix<f64>, pf: &DMatrix<f64>) -> Vec<f64> {
    (0..ps.nrows())
        .map(|i| {
            let f = pf[(i, i)];
            if f > 0.0 {
                (ps[(i, i)] / f).max(0.0)
            } else {
                1.0
            }
        })
        .collect()
}

pub(crate) fn symmetrise(p: &mut DMatrix<f64>) {
    let n = p.nrows();
    for i in 0..n {
        for j in i + 1..n {
            let v = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = v;
            p[(j, i)] = v;
        }
    }
}

/// Positive semi-definite test: finite, non-negative diagonal, and a Cholesky factorisation
/// of P + 1e-12·diag(P_ref) (the jitter admits the exactly singular directions of unobserved
/// or constant states).
pub(crate) fn psd(p: &DMatrix<f64>, p_ref: &DMatrix<f64>) -> bool {
    let n = p.nrows();
    if p.iter().any(|v| !v.is_finite()) || (0..n).any(|i| p[(i, i)] < 0.0) {
        return false;
    }
    let mut q = p.clone();
    for i in 0..n {
        q[(i, i)] += 1e-12 * p_ref[(i, i)].max(f64::MIN_POSITIVE);
    }
    nalgebra::Cholesky::new(q).is_some()
}

impl<S: ErrorState + Clone + 'static> SmoothedRun<S> {
    /// The state layout.
    pub fn layout(&self) -> &estimator_core::StateLayout {
        &self.recorder.layout
    }

    /// Calls `f` on every full-rate sample in time order with the smoothed state and σ
    /// (module docs: the correction interpolated between the update epochs).
    pub fn for_each_output<E: std::fmt::Display>(
        &mut self,
        mut f: impl FnMut(&OutputSample<'_, S>) -> Result<(), E>,
    ) -> Result<(), SmootherError> {
        let n = self.recorder.el.n;
        let count = self.results.len();
        let mut rec = vec![0.0; self.recorder.el.full_len()];
        // results record of epoch k is at count − 1 − k.
        let mut row_k = vec![0.0; 1 + 4 * n];
        let mut row_k1 = vec![0.0; 1 + 4 * n];
        let mut loaded: Option<usize> = None;
        let mut e = vec![0.0; n];
        let mut sigma = vec![0.0; n];
        for i in 0..self.recorder.full.len() {
            self.recorder.full.read(i, &mut rec)?;
            let t = rec[0];
            let anchor = rec[1] as usize;
            let k = rec[2] as usize;
            let at_epoch = rec[3] != 0.0;
            if loaded != Some(k) {
                self.results.read(count - 1 - k, &mut row_k)?;
                if k + 1 < count {
                    self.results.read(count - 2 - k, &mut row_k1)?;
                }
                loaded = Some(k);
            }
            let (w, has_next) = if at_epoch || k + 1 >= count {
                (0.0, false)
            } else {
                let (t0, t1) = (row_k[0], row_k1[0]);
                (if t1 > t0 { ((t - t0) / (t1 - t0)).clamp(0.0, 1.0) } else { 0.0 }, true)
            };
            for j in 0..n {
                let (ep, rp) = (row_k[1 + j], row_k[1 + 2 * n + j]);
                let (em, rm) = if has_next { (row_k1[1 + n + j], row_k1[1 + 3 * n + j]) } else { (ep, rp) };
                e[j] = (1.0 - w) * ep + w * em;
                let r = (1.0 - w) * rp + w * rm;
                sigma[j] = rec[4 + n + j] * r.max(0.0).sqrt();
            }
            let forward = self.recorder.restore(anchor, &rec[4..4 + n])?;
            let mut xs = forward.clone();
            xs.inject(&self.recorder.layout, &e);
            f(&OutputSample {
                t_s: t,
                state: &xs,
                sigma: &sigma,
                forward: &forward,
                forward_sigma: &rec[4 + n..4 + 2 * n],
            })
            .map_err(|err| SmootherError::Output(err.to_string()))?;
        }
        Ok(())
    }
}

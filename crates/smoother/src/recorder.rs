//! [`RtsRecorder`]: the forward pass's observer. It keeps what the backward pass of
//! [`crate::rts`] needs, at the filter's *update epochs* only (the epochs where at least one
//! measurement update was applied), and the forward full-rate solution for the smoothed outputs
//! between them.
//!
//! ## What happens between two update epochs, as the observer sees it
//!
//! Within one [`Filter::step`](estimator_core::Filter::step) the filter propagates over one or
//! more intervals (`on_propagate`: Φ_i, x⁻ and P⁻ after the interval) and, at an interval's end,
//! runs the updates of every measurement there (`on_update`: x⁺, P⁺ after each). Several
//! updates at one epoch (GNSS position and velocity, NHC, odometer …) form one update epoch:
//! x⁻/P⁻ are those before its first applied update, x⁺/P⁺ those after its last. The epoch is
//! closed by the next propagation or inflation. Between two epochs k and k+1:
//!
//! - Φ_{k+1,k} = Φ_m ⋯ Φ_1, the product of the intervals' Φ (the true linearised transition of
//!   δx, not the first-order sum the filter uses for P with `covariance_every` > 1);
//! - P⁻_{k+1} is the last covariance the filter reported before the first update of k+1: after
//!   the last propagation, after a deferred prediction, or after an inflation
//!   (`on_inflation`, e.g. the variance of an IMU dropout). An inflation or a re-acquisition's
//!   ΔP is extra process noise: it is in P⁻_{k+1} and so in the gain C_k. The process noise Q
//!   itself is never needed: RTS uses only P⁺_k, Φ and P⁻_{k+1} = Φ P⁺_k Φᵀ + Q_{k+1,k}.
//! - The injection x⁺ = x⁻ ⊕ δx and the reset δx ← 0 after each update (reset Jacobian taken as
//!   identity by the filter) need no modelling here: the backward pass differences nominal
//!   states (x_s ⊖ x⁻), see [`crate::rts`].
//! - A re-anchoring ([`Filter::reset_components`](estimator_core::Filter::reset_components),
//!   after an IMU dropout; `on_reset`) closes the open epoch like an inflation and is a
//!   transition of its own: P ← J P Jᵀ + V with J the identity whose reset diagonal entries
//!   are zeroed, so δx ← J δx + w, w ~ N(0, V). The recorder multiplies the Φ product by J
//!   (Φ_{k+1,k} = Φ_m ⋯ J ⋯ Φ_1) and takes P after the reset as the last covariance. Then
//!   C_k = P⁺_k Φᵀ (P⁻_{k+1})⁻¹ has zero columns for the reset components (their P⁻ rows are
//!   decoupled) and nothing of the re-anchored components flows back across the reset: the
//!   exact RTS of the model with the reset, not a stale cross-covariance.
//!
//! ## Storage
//!
//! A nominal state `S` is not stored in the records: the recorder keeps an *anchor* state
//! (a clone of x⁻, renewed every [`SmootherOptions::anchor_every`] epochs, at a propagation)
//! and stores each state as its difference from the current anchor, d = x ⊖ a, an n-vector;
//! a ⊕ d restores it (exactly, up to rounding, where the retraction is invertible, e.g. an
//! attitude difference below π). One epoch record is then
//! `[t, anchor, x⁻ ⊖ a, x⁺ ⊖ a, Φ_{k,k−1}, P⁻_k packed, P⁺_k packed]`, 2 + 2n + n² + n(n+1) values
//! (9.8 KB for n = 24; without [`SmootherOptions::transition`], for the two-filter
//! combination, the Φ block is left out and never accumulated), and one full-rate record `[t, anchor, k, at_epoch, x ⊖ a, σ]`. Both go
//! to [`RecordStore`]s that keep [`SmootherOptions::memory_bytes`] in memory and spill the
//! rest to a temporary file, so memory stays bounded whatever the drive's length.

use crate::store::{RecordStore, DEFAULT_MEMORY_BYTES};
use crate::{copy_matrix, pack, packed_len, ErrorState, SmootherError};
use estimator_core::observer::{DeferredPrediction, Inflation, Propagation, Reset, StepEnd, Update};
use estimator_core::{FilterObserver, StateLayout};
use nalgebra::DMatrix;

/// Options of the smoother.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmootherOptions {
    /// Record the forward solution at every step end, for full-rate smoothed outputs.
    pub full_rate: bool,
    /// Accumulate and record the transition Φ_{k+1,k} between the epochs (the RTS gain needs
    /// it). The two-filter combination ([`crate::two_filter`]) uses only the forward states
    /// and covariances at the epochs: without it the recorder skips the interval Φ product
    /// (the bulk of its cost) and its epoch records are n² values shorter, and
    /// [`RtsRecorder::smooth`] refuses the recording.
    pub transition: bool,
    /// Memory kept by each record store before it spills to a temporary file (bytes).
    pub memory_bytes: usize,
    /// A new anchor state every this many update epochs.
    pub anchor_every: usize,
    /// An epoch whose smoothed correction exceeds this many forward σ on any component falls
    /// back to the forward solution ([`crate::rts`]).
    pub disagreement_sigma: f64,
    /// Longest stretch without an epoch record (s): a step end this long after the last
    /// update epoch is recorded as an epoch without update (x⁺ = x⁻, P⁺ = P⁻), an exact RTS
    /// step, so that the full-rate outputs interpolate the correction over at most this span
    /// (a GNSS outage has no update for a minute; the chord over it would be far off).
    pub max_epoch_interval_s: f64,
}

impl Default for SmootherOptions {
    fn default() -> Self {
        Self {
            full_rate: true,
            transition: true,
            memory_bytes: DEFAULT_MEMORY_BYTES,
            anchor_every: 64,
            disagreement_sigma: 8.0,
            max_epoch_interval_s: 1.0,
        }
    }
}

/// Offsets in one epoch record.
#[derive(Debug, Clone, Copy)]
pub(crate) struct EpochLayout {
    pub n: usize,
    /// Whether the record holds Φ ([`SmootherOptions::transition`]).
    pub transition: bool,
}

impl EpochLayout {
    /// Length of the Φ block: n², or 0 without [`SmootherOptions::transition`].
    fn phi_len(self) -> usize {
        if self.transition {
            self.n * self.n
        } else {
            0
        }
    }
    pub fn len(self) -> usize {
        2 + 2 * self.n + self.phi_len() + 2 * packed_len(self.n)
    }
    pub fn dminus(self) -> std::ops::Range<usize> {
        2..2 + self.n
    }
    pub fn dplus(self) -> std::ops::Range<usize> {
        2 + self.n..2 + 2 * self.n
    }
    /// The Φ block (empty without [`SmootherOptions::transition`]).
    pub fn phi(self) -> std::ops::Range<usize> {
        let s = 2 + 2 * self.n;
        s..s + self.phi_len()
    }
    pub fn pminus(self) -> std::ops::Range<usize> {
        let s = 2 + 2 * self.n + self.phi_len();
        s..s + packed_len(self.n)
    }
    pub fn pplus(self) -> std::ops::Range<usize> {
        let s = 2 + 2 * self.n + self.phi_len() + packed_len(self.n);
        s..s + packed_len(self.n)
    }
    /// Full-rate record length: t, anchor, k, at_epoch, d (n), σ (n).
    pub fn full_len(self) -> usize {
        4 + 2 * self.n
    }
}

/// All ones for v ≠ 0 (NaN included), else 0: the lane of a vector comparison, so that the
/// pattern test of [`PhiProduct::accumulate`] is one exclusive or per entry.
#[inline(always)]
fn nonzero_flag(v: f64) -> u64 {
    if v != 0.0 {
        u64::MAX
    } else {
        0
    }
}

/// The running product Φ_acc = Φ_m ⋯ Φ_1 of the intervals' transitions since the last
/// closed epoch, n × n **row-major** (`acc[i * n + j]` = Φ_acc[i, j]), with for every row the
/// span of columns [lo, hi) outside which its entries are exactly +0.
struct PhiProduct {
    n: usize,
    acc: Vec<f64>,
    tmp: Vec<f64>,
    spans: Vec<(usize, usize)>,
    spans_tmp: Vec<(usize, usize)>,
    /// The identity, column-major.
    eye: Vec<f64>,
    /// The non-zero pattern of Φ − I of the last interval (column-major, [`nonzero_flag`]),
    /// and its entries (i, k, index in Φ's column-major slice) in that order.
    pattern: Vec<u64>,
    nonzeros: Vec<(usize, usize, usize)>,
}

impl PhiProduct {
    fn identity(n: usize) -> Self {
        let mut p = Self {
            n,
            acc: vec![0.0; n * n],
            tmp: vec![0.0; n * n],
            spans: vec![(0, 0); n],
            spans_tmp: vec![(0, 0); n],
            eye: DMatrix::<f64>::identity(n, n).as_slice().to_vec(),
            pattern: vec![0; n * n],
            nonzeros: Vec::with_capacity(n * n),
        };
        p.set_identity();
        p
    }

    fn set_identity(&mut self) {
        let n = self.n;
        self.acc.fill(0.0);
        for i in 0..n {
            self.acc[i * n + i] = 1.0;
            self.spans[i] = (i, i + 1);
        }
    }

    /// Row i ← 0 (a re-anchoring's J).
    fn zero_row(&mut self, i: usize) {
        let n = self.n;
        self.acc[i * n..(i + 1) * n].fill(0.0);
        self.spans[i] = (n, 0);
    }

    /// Writes Φ_acc column-major into `out` (the records' layout of Φ).
    fn write_column_major(&self, out: &mut [f64]) {
        let n = self.n;
        for (j, col) in out.chunks_exact_mut(n).enumerate() {
            for (i, o) in col.iter_mut().enumerate() {
                *o = self.acc[i * n + j];
            }
        }
    }

    /// Φ_acc ← Φ Φ_acc through the sparsity of Φ − I (an INS transition is the identity plus
    /// a few blocks): Φ Φ_acc = Φ_acc + (Φ − I) Φ_acc, row i of the second term
    /// Σ_k (Φ − I)_ik Φ_acc[k, :] over the non-zero (Φ − I)_ik only, each a contiguous axpy
    /// row i += v · row k over the span of row k only (a bias row of Φ_acc has one non-zero
    /// entry, a navigation row all n): n² + Σ_nz |span k| multiply-adds instead of n³.
    ///
    /// Bit-identical to the dense column-by-column product over the same non-zeros: every
    /// element Φ_acc[i, j] receives its terms v · Φ_acc[k, j] one by one in ascending k, each a
    /// multiplication then an addition, from the old Φ_acc[i, j]. The terms skipped outside
    /// a span are v · (+0) = ±0 with v finite, and adding ±0 leaves any value but −0 unchanged;
    /// no entry of Φ_acc is ever −0 (it starts at +0 or 1 and changes only by additions, and
    /// a sum is −0 only when both terms are). A step whose Φ has a non-finite entry skips
    /// nothing (v · 0 would be NaN there).
    fn accumulate(&mut self, phi: &DMatrix<f64>) {
        let n = self.n;
        let phi = phi.as_slice();
        // The non-zero pattern of Φ − I is that of the last interval nearly always: compared
        // with it in one branch-free pass, the list rebuilt only when it changed.
        let nn = n * n;
        let (phi, eye, pattern) = (&phi[..nn], &self.eye[..nn], &self.pattern[..nn]);
        let mut changed = 0u64;
        for idx in 0..nn {
            changed |= nonzero_flag(phi[idx] - eye[idx]) ^ pattern[idx];
        }
        if changed != 0 {
            self.nonzeros.clear();
            // Column-major Φ: column k, then row i within it (ascending k, then i).
            for idx in 0..nn {
                let flag = nonzero_flag(phi[idx] - eye[idx]);
                self.pattern[idx] = flag;
                if flag != 0 {
                    self.nonzeros.push((idx % n, idx / n, idx));
                }
            }
        }
        if !self.nonzeros.iter().all(|&(_, _, idx)| phi[idx].is_finite()) {
            self.spans.fill((0, n));
        }
        self.tmp.copy_from_slice(&self.acc);
        self.spans_tmp.copy_from_slice(&self.spans);
        for &(i, k, idx) in &self.nonzeros {
            let v = phi[idx] - eye[idx];
            let (lo, hi) = self.spans[k];
            if hi == lo + 1 {
                // A bias row of Φ_acc: its one entry.
                self.tmp[i * n + lo] += v * self.acc[k * n + lo];
            } else if lo < hi {
                let src = &self.acc[k * n + lo..k * n + hi];
                let dst = &mut self.tmp[i * n + lo..i * n + hi];
                for (d, s) in dst.iter_mut().zip(src) {
                    *d += v * s;
                }
            } else {
                continue;
            }
            let span = &mut self.spans_tmp[i];
            *span = (span.0.min(lo), span.1.max(hi));
        }
        std::mem::swap(&mut self.tmp, &mut self.acc);
        std::mem::swap(&mut self.spans_tmp, &mut self.spans);
    }
}

/// The forward pass's observer (module docs).
pub struct RtsRecorder<S> {
    pub(crate) layout: StateLayout,
    pub(crate) el: EpochLayout,
    pub(crate) options: SmootherOptions,
    pub(crate) anchors: Vec<S>,
    pub(crate) epochs: RecordStore,
    pub(crate) full: RecordStore,
    /// Φ product since the last closed epoch.
    phi: PhiProduct,
    /// The last covariance reported by the filter.
    last_cov: DMatrix<f64>,
    /// x⁻ ⊖ anchor after the last propagation.
    dminus_last: Vec<f64>,
    /// The epoch being built (open between its first applied update and the next propagation).
    open: bool,
    record: Vec<f64>,
    full_record: Vec<f64>,
    epochs_since_anchor: usize,
    last_epoch_t_s: f64,
    pub(crate) error: Option<SmootherError>,
    /// Updates applied that the recorder could not represent exactly (a re-acquisition's ΔP
    /// after an earlier update of the same epoch).
    pub(crate) unmodelled_inflations: u64,
    /// Re-anchorings seen (`on_reset`), each a transition J of the Φ product.
    pub(crate) resets: u64,
}

impl<S: ErrorState + Clone + 'static> RtsRecorder<S> {
    /// A recorder for a filter over `layout` starting at `t0_s` with state `x0` and covariance
    /// `p0` (the initial epoch is the first smoothed epoch).
    pub fn new(layout: &StateLayout, x0: &S, p0: &DMatrix<f64>, t0_s: f64, options: SmootherOptions) -> Self {
        let n = layout.dim();
        let el = EpochLayout { n, transition: options.transition };
        let mut r = Self {
            layout: layout.clone(),
            el,
            options,
            anchors: vec![x0.clone()],
            epochs: RecordStore::new(el.len(), options.memory_bytes),
            full: RecordStore::new(el.full_len(), options.memory_bytes),
            phi: PhiProduct::identity(n),
            last_cov: p0.clone(),
            dminus_last: vec![0.0; n],
            open: false,
            record: vec![0.0; el.len()],
            full_record: vec![0.0; el.full_len()],
            epochs_since_anchor: 0,
            last_epoch_t_s: t0_s,
            error: None,
            unmodelled_inflations: 0,
            resets: 0,
        };
        // The initial epoch: x⁻ = x⁺ = x0, P⁻ = P⁺ = P0, Φ = I.
        r.open_epoch(t0_s);
        r.close_epoch();
        r
    }

    /// Update epochs recorded so far (the initial epoch included).
    pub fn epochs(&self) -> usize {
        self.epochs.len() + usize::from(self.open)
    }

    /// Full-rate samples recorded so far.
    pub fn samples(&self) -> usize {
        self.full.len()
    }

    fn anchor_index(&self) -> f64 {
        (self.anchors.len() - 1) as f64
    }

    /// Starts the epoch record at `t_s` from the state before its first update.
    fn open_epoch(&mut self, t_s: f64) {
        let el = self.el;
        self.record[0] = t_s;
        self.record[1] = self.anchor_index();
        self.record[el.dminus()].copy_from_slice(&self.dminus_last);
        self.record[el.dplus()].copy_from_slice(&self.dminus_last);
        if el.transition {
            self.phi.write_column_major(&mut self.record[el.phi()]);
        }
        pack(&self.last_cov, &mut self.record[el.pminus()]);
        self.open = true;
        self.last_epoch_t_s = t_s;
    }

    /// Completes the open epoch with P⁺ (the last covariance) and stores it.
    fn close_epoch(&mut self) {
        if !self.open {
            return;
        }
        let el = self.el;
        pack(&self.last_cov, &mut self.record[el.pplus()]);
        if let Err(e) = self.epochs.push(&self.record) {
            self.error.get_or_insert(e);
        }
        self.open = false;
        if el.transition {
            self.phi.set_identity();
        }
        self.epochs_since_anchor += 1;
    }
}

impl<S: ErrorState + Clone + 'static> FilterObserver<S> for RtsRecorder<S> {
    fn on_propagate(&mut self, p: &Propagation<'_, S>) {
        self.close_epoch();
        if self.epochs_since_anchor >= self.options.anchor_every {
            self.anchors.push(p.state.clone());
            self.epochs_since_anchor = 0;
        }
        if self.el.transition {
            self.phi.accumulate(&p.transition.phi);
        }
        if let Some(c) = p.covariance {
            copy_matrix(&mut self.last_cov, c);
        }
        if let Some(a) = self.anchors.last() {
            p.state.difference(&self.layout, a, &mut self.dminus_last);
        }
    }

    fn on_deferred_prediction(&mut self, d: &DeferredPrediction<'_>) {
        copy_matrix(&mut self.last_cov, d.covariance);
    }

    fn on_update(&mut self, u: &Update<'_, S>) {
        if !u.gate.accepted {
            return;
        }
        if !self.open {
            self.open_epoch(u.t_s);
            if let Some(dp) = u.inflation {
                // The re-acquisition's ΔP is part of P⁻ (extra process noise).
                let mut pm = self.last_cov.clone();
                for (a, &ia) in u.columns.iter().enumerate() {
                    for (b, &ib) in u.columns.iter().enumerate() {
                        pm[(ia, ib)] += dp[(a, b)];
                    }
                }
                let el = self.el;
                pack(&pm, &mut self.record[el.pminus()]);
            }
        } else if u.inflation.is_some() {
            self.unmodelled_inflations += 1;
        }
        copy_matrix(&mut self.last_cov, u.covariance);
        let el = self.el;
        if let Some(a) = self.anchors.last() {
            u.state.difference(&self.layout, a, &mut self.record[el.dplus()]);
        }
    }

    fn on_inflation(&mut self, i: &Inflation<'_>) {
        self.close_epoch();
        copy_matrix(&mut self.last_cov, i.covariance);
    }

    fn on_reset(&mut self, r: &Reset<'_>) {
        self.close_epoch();
        // Φ ← J Φ: the reset components' rows zeroed.
        let n = self.el.n;
        for &(i, _) in r.components {
            if i < n && self.el.transition {
                self.phi.zero_row(i);
            }
        }
        copy_matrix(&mut self.last_cov, r.covariance);
        self.resets += 1;
    }

    fn on_step_end(&mut self, e: &StepEnd<'_, S>) {
        if !self.open
            && !e.covariance_pending
            && e.t_s - self.last_epoch_t_s >= self.options.max_epoch_interval_s - 1e-9
        {
            // An epoch without update (closed by the next propagation, P⁺ = P⁻).
            copy_matrix(&mut self.last_cov, e.covariance);
            self.open_epoch(e.t_s);
        }
        if !self.options.full_rate {
            return;
        }
        let n = self.el.n;
        let f = &mut self.full_record;
        f[0] = e.t_s;
        f[1] = (self.anchors.len() - 1) as f64;
        // The epoch at or before this sample: the open one (its index is the next record's).
        f[2] = if self.open { self.epochs.len() as f64 } else { (self.epochs.len() - 1) as f64 };
        f[3] = if self.open { 1.0 } else { 0.0 };
        if let Some(a) = self.anchors.last() {
            e.state.difference(&self.layout, a, &mut f[4..4 + n]);
        }
        for i in 0..n {
            f[4 + n + i] = e.covariance[(i, i)].max(0.0).sqrt();
        }
        if let Err(err) = self.full.push(&self.full_record) {
            self.error.get_or_insert(err);
        }
    }
}

/// Observers as a filter holds them.
pub type Observers<S> = Vec<Box<dyn FilterObserver<S>>>;

/// Takes the first [`RtsRecorder<S>`] out of `observers` (as the filter's
/// `take_observers` gives them back) and returns it with the others.
pub fn take_recorder<S: ErrorState + Clone + 'static>(
    observers: Observers<S>,
) -> (Option<RtsRecorder<S>>, Observers<S>) {
    let mut found = None;
    let mut rest = Vec::with_capacity(observers.len());
    for o in observers {
        let is_recorder = {
            let any: &dyn std::any::Any = o.as_ref();
            any.is::<RtsRecorder<S>>()
        };
        if is_recorder && found.is_none() {
            let any: Box<dyn std::any::Any> = o;
            if let Ok(r) = any.downcast::<RtsRecorder<S>>() {
                found = Some(*r);
            }
        } else {
            rest.push(o);
        }
    }
    (found, rest)
}

impl<S> RtsRecorder<S> {
    /// The times of the recorded epochs in time order (s), after closing the last open epoch:
    /// the instants at which [`crate::two_filter`] needs the backward filter's estimate.
    pub fn epoch_times(&mut self) -> Result<Vec<f64>, SmootherError> {
        self.finish_recording()?;
        let mut buf = vec![0.0; self.el.len()];
        let mut t = Vec::with_capacity(self.epochs.len());
        for k in 0..self.epochs.len() {
            self.epochs.read(k, &mut buf)?;
            t.push(buf[0]);
        }
        Ok(t)
    }

    /// Closes the last open epoch and flushes the stores (called by [`crate::rts`]).
    pub(crate) fn finish_recording(&mut self) -> Result<(), SmootherError> {
        if self.open {
            let el = self.el;
            pack(&self.last_cov, &mut self.record[el.pplus()]);
            self.epochs.push(&self.record)?;
            self.open = false;
        }
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.epochs.flush()?;
        self.full.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::PhiProduct;
    use nalgebra::DMatrix;

    /// The column-by-column product over the non-zeros of Φ − I that [`PhiProduct`] replaced.
    fn reference(phi: &DMatrix<f64>, acc: &DMatrix<f64>) -> DMatrix<f64> {
        let n = acc.nrows();
        let mut nonzeros = Vec::new();
        for k in 0..n {
            for i in 0..n {
                let v = if i == k { phi[(i, k)] - 1.0 } else { phi[(i, k)] };
                if v != 0.0 {
                    nonzeros.push((i, k, v));
                }
            }
        }
        let mut out = acc.clone();
        for j in 0..n {
            for &(i, k, v) in &nonzeros {
                out[(i, j)] += v * acc[(k, j)];
            }
        }
        out
    }

    #[test]
    fn the_sparse_row_major_product_is_bit_identical_to_the_dense_one() {
        // An INS-like Φ: 9 coupled rows (dense blocks, some entries exactly 0: a pattern that
        // changes every 10 intervals), 12 diagonal bias rows (1 − dt/τ), 200 intervals, a
        // reset of two rows halfway.
        let n = 21;
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        let mut u = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut prod = PhiProduct::identity(n);
        let mut acc = DMatrix::<f64>::identity(n, n);
        for step in 0..200 {
            let mut phi = DMatrix::<f64>::identity(n, n);
            for i in 0..9 {
                for j in 0..n {
                    if (j < 9 || j % 3 == i % 3) && (i * 7 + j * 3 + step / 10) % 5 != 0 {
                        phi[(i, j)] += 0.01 * u();
                    }
                }
            }
            for i in 9..n {
                phi[(i, i)] = 1.0 - 0.005 * (1.0 + u());
            }
            acc = reference(&phi, &acc);
            prod.accumulate(&phi);
            if step == 100 {
                for i in [4, 15] {
                    acc.row_mut(i).fill(0.0);
                    prod.zero_row(i);
                }
            }
            let mut out = vec![0.0; n * n];
            prod.write_column_major(&mut out);
            for (a, b) in out.iter().zip(acc.as_slice()) {
                assert_eq!(a.to_bits(), b.to_bits(), "step {step}");
            }
        }
    }
}

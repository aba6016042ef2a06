//! The two-filter (forward/backward) smoother: a second, *backward* filter run on the
//! time-reversed inputs with its own mechanization and error-state EKF, combined with the
//! forward filter by their covariances (Fraser & Potter 1969; Groves 2013, §3.4.2; Inertial
//! Explorer's "combined" solution).
//!
//! ## The backward filter
//!
//! The caller runs it (the `scenarios` crate does, on the run's own inputs): time τ = S − t
//! with S = t_first + t_last, the IMU increments in reverse order with Δθ ↦ −Δθ (Δv
//! unchanged), the Earth rate negated, the velocity and the gyro bias of its state in the
//! reversed convention (`ins_models::state::InsState::reversed_time` derives it), the same
//! measurements at the mirrored times. It is an ordinary forward filter of the reversed
//! signal: it linearises about its own trajectory, which is what distinguishes this smoother
//! from RTS (one linearisation, the forward one).
//!
//! [`BackwardRecorder`] is that filter's observer. It is given the forward epochs' times
//! (mirrored: [`RtsRecorder::epoch_times`]) and keeps, at each, the backward filter's
//! *posterior*: its state and covariance after every update at that instant (and before the
//! propagation away from it), one record per epoch — `[τ, valid, anchor, x_b ⊖ a, P_b packed]`
//! in a [`RecordStore`] (memory bounded as for RTS; the states as differences to an anchor
//! renewed every 64 epochs). An epoch whose instant the backward filter never reached with a
//! current covariance (a deferred covariance, a time it skipped) is recorded as missing.
//!
//! ## The combination
//!
//! At forward epoch k the forward filter's *prior* x⁻_f, P⁻_f (before the updates at t_k)
//! holds the information of the measurements before t_k and the backward *posterior* x_b, P_b
//! that of the measurements at and after t_k: every measurement is counted once, in one of
//! the two (the standard fix of the two-filter smoother; forward posterior with backward prior
//! would do as well). The backward prior at its start is not independent of the forward
//! filter — it is the forward filter's last state, the only linearisation point available —
//! but its covariance is the forward final covariance's diagonal × [`PRIOR_INFLATION`]
//! (σ × 10): it carries 1 % of the forward information at the last epoch, and its weight
//! against the backward measurements decays from there (the double count is that 1 %, at the
//! end of the drive only).
//!
//! With x_b mapped back to the forward convention (velocity and gyro bias negated:
//! P_b ← D P_b D, D = diag(±1)), the difference in the forward prior's error coordinates,
//! d = x_b ⊖ x⁻_f (the inverse retraction of [`ErrorState`]: the attitude by the rotation
//! log), is a direct observation of the error with covariance P_b, and
//!
//! > x_s = x⁻_f ⊕ P_s P_b⁻¹ d,   P_s = (P_f⁻¹ + P_b⁻¹)⁻¹
//!
//! is computed in the equivalent gain form, which needs neither P_f nor P_b invertible
//! (constant or unobservable states have singular covariances):
//!
//! > K = P_f (P_f + P_b)⁻¹   (one Cholesky factorisation of P_f + P_b, n right-hand sides)
//! > δ = K d,  x_s = x⁻_f ⊕ δ
//! > P_s = (I − K) P_f (I − K)ᵀ + K P_b Kᵀ   (Joseph form: PSD for any K, symmetrised),
//!
//! since P_s P_b⁻¹ = (P_f⁻¹ + P_b⁻¹)⁻¹ P_b⁻¹ = P_f (P_f + P_b)⁻¹ and
//! (I − K) P_f = P_f − P_f (P_f + P_b)⁻¹ P_f = (P_f⁻¹ + P_b⁻¹)⁻¹.
//!
//! Fallbacks, counted in the [`SmootherReport`] as for RTS: P_f + P_b not positive definite
//! (gain fallback), or the two disagreeing, |d_i| > `disagreement_sigma`·√(P_f + P_b)_ii on a
//! component (under the model d ~ N(0, P_f + P_b)): the epoch keeps the forward solution
//! (x⁺_f, P⁺_f); P_s failing the PSD check keeps P⁺_f (covariance fallback); a missing
//! backward record keeps the forward solution (`unmatched_epochs`, also a gain fallback).
//! The results have the layout of the RTS pass, so the full-rate outputs
//! ([`SmoothedRun::for_each_output`]) interpolate the correction between the epochs the same
//! way.
//!
//! The disagreement test is the natural one of the combination (the two estimates are
//! independent: d ~ N(0, P_f + P_b)), not RTS's test of the correction against √P⁺_f; the two
//! differ where a filter is overconfident. Tried on both drives: RTS's test kept 323 Kingston
//! epochs (60 s outages every 300 s) at the forward solution and scored 2.53 / 5.96 m of mean
//! / max outage drift, this one 288 epochs and 2.52 / 5.80 m. On the rtklibexplorer drive
//! they flag 11.9 % and 17.7 % of the epochs (position differences of 0.3–0.8 m while both
//! filters claim σ ≈ 2 cm with RTK: the forward filter also re-acquires the RTK 21 times,
//! it is overconfident on this drive): that run's smoothed solution is reported untrusted.
//!
//! ```ignore
//! // After the forward pass (its RtsRecorder `rec`), run the backward filter with:
//! let times = rec.epoch_times()?;                       // forward epochs, ascending t
//! let targets = times.iter().rev().map(|t| s - t).collect();
//! back_filter.add_observer(Box::new(BackwardRecorder::new(&layout, &xb0, &pb0, s - t_last, targets, opts)));
//! /* … back_filter.step(…) over the reversed inputs … */
//! let back = take_backward::<S>(back_filter.take_observers()).unwrap();
//! let mut run = combine(rec, back, |xb| to_forward(xb), &signs)?;
//! run.for_each_output(|s| { /* full-rate smoothed state and σ */ Ok(()) })?;
//! ```

use crate::recorder::RtsRecorder;
use crate::rts::{psd, ratio, symmetrise, write_row, Epoch};
use crate::store::RecordStore;
use crate::{copy_matrix, pack, packed_len, unpack, ErrorState, SmootherError, SmootherReport};
use crate::{SmoothedRun, SmootherOptions};
use estimator_core::observer::{DeferredPrediction, Inflation, Propagation, Reset, StepEnd, Update};
use estimator_core::{FilterObserver, StateLayout};
use nalgebra::{DMatrix, DVector};

/// The backward filter's prior covariance is the forward final covariance's diagonal times
/// this (σ × 10; module docs).
pub const PRIOR_INFLATION: f64 = 100.0;

/// Two instants closer than this are the same epoch (s): the forward epochs' mirrored times
/// are computed as the backward filter's inputs are, so they agree to rounding.
const MATCH_TOLERANCE_S: f64 = 1e-6;

/// The backward filter's observer (module docs).
pub struct BackwardRecorder<S> {
    layout: StateLayout,
    n: usize,
    targets: Vec<f64>,
    next: usize,
    anchors: Vec<S>,
    since_anchor: usize,
    anchor_every: usize,
    store: RecordStore,
    last_t_s: f64,
    last_anchor: usize,
    last_d: Vec<f64>,
    last_cov: DMatrix<f64>,
    cov_valid: bool,
    /// The last state kept is at a target's instant ([`Self::keep_state`]).
    armed: bool,
    record: Vec<f64>,
    captured: usize,
    error: Option<SmootherError>,
}

impl<S: ErrorState + Clone + 'static> BackwardRecorder<S> {
    /// A recorder for the backward filter over `layout`, starting at `t0_s` with `x0`, `p0`,
    /// keeping its posterior at each of `targets_s` (the backward filter's times, ascending).
    pub fn new(
        layout: &StateLayout,
        x0: &S,
        p0: &DMatrix<f64>,
        t0_s: f64,
        targets_s: Vec<f64>,
        options: SmootherOptions,
    ) -> Self {
        let n = layout.dim();
        let len = 3 + n + packed_len(n);
        Self {
            layout: layout.clone(),
            n,
            targets: targets_s,
            next: 0,
            anchors: vec![x0.clone()],
            since_anchor: 0,
            anchor_every: options.anchor_every.max(1),
            store: RecordStore::new(len, options.memory_bytes),
            last_t_s: t0_s,
            last_anchor: 0,
            last_d: vec![0.0; n],
            last_cov: p0.clone(),
            cov_valid: true,
            armed: false,
            record: vec![0.0; len],
            captured: 0,
            error: None,
        }
    }

    /// Epochs captured with a current covariance so far.
    pub fn captured(&self) -> usize {
        self.captured
    }

    /// Records every target up to `t_s` (+ tolerance): the last state when it is at the
    /// target's instant with a current covariance, else a missing record.
    fn flush_until(&mut self, t_s: f64) {
        while self.next < self.targets.len() && self.targets[self.next] <= t_s + MATCH_TOLERANCE_S {
            let target = self.targets[self.next];
            let valid = self.cov_valid && (target - self.last_t_s).abs() <= MATCH_TOLERANCE_S;
            let n = self.n;
            self.record[0] = target;
            self.record[1] = if valid { 1.0 } else { 0.0 };
            self.record[2] = self.last_anchor as f64;
            self.record[3..3 + n].copy_from_slice(&self.last_d);
            pack(&self.last_cov, &mut self.record[3 + n..]);
            if let Err(e) = self.store.push(&self.record) {
                self.error.get_or_insert(e);
            }
            self.captured += usize::from(valid);
            self.since_anchor += 1;
            self.next += 1;
        }
    }

    /// Whether `t_s` is the instant of a target not yet recorded: only then can the state
    /// and covariance kept at `t_s` end up in a valid record ([`Self::flush_until`] marks a
    /// target valid only at the instant of the last state kept).
    fn at_target(&self, t_s: f64) -> bool {
        self.targets[self.next.min(self.targets.len())..]
            .iter()
            .take_while(|&&target| target <= t_s + MATCH_TOLERANCE_S)
            .any(|&target| (target - t_s).abs() <= MATCH_TOLERANCE_S)
    }

    /// Keeps the filter's state at `t_s`, as its difference from the current anchor, when
    /// `t_s` is a target's instant ([`Self::at_target`]; the covariance callbacks copy under
    /// the same condition, `armed`): between the targets, at nearly every IMU interval, the
    /// state and covariance would be overwritten before any valid record reads them. A target
    /// recorded invalid (missing) carries whatever was kept last; it is never read.
    fn keep_state(&mut self, x: &S, t_s: f64) {
        self.armed = self.at_target(t_s);
        if self.armed {
            if let Some(a) = self.anchors.last() {
                x.difference(&self.layout, a, &mut self.last_d);
            }
        }
        self.last_anchor = self.anchors.len() - 1;
        self.last_t_s = t_s;
    }

    /// Copies the filter's covariance when the last state kept is at a target's instant.
    fn keep_covariance(&mut self, c: &DMatrix<f64>) {
        if self.armed {
            copy_matrix(&mut self.last_cov, c);
        }
    }

    /// Records the targets left (the last ones at the backward filter's last state) and
    /// flushes the store.
    fn finish(&mut self) -> Result<(), SmootherError> {
        self.flush_until(f64::INFINITY);
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.store.flush()
    }
}

impl<S: ErrorState + Clone + 'static> FilterObserver<S> for BackwardRecorder<S> {
    fn on_propagate(&mut self, p: &Propagation<'_, S>) {
        self.flush_until(p.t0_s);
        if self.since_anchor >= self.anchor_every {
            self.anchors.push(p.state.clone());
            self.since_anchor = 0;
        }
        self.keep_state(p.state, p.t1_s);
        match p.covariance {
            Some(c) => {
                self.keep_covariance(c);
                self.cov_valid = true;
            }
            None => self.cov_valid = false,
        }
    }

    fn on_deferred_prediction(&mut self, d: &DeferredPrediction<'_>) {
        self.keep_covariance(d.covariance);
        self.cov_valid = true;
    }

    fn on_update(&mut self, u: &Update<'_, S>) {
        if !u.gate.accepted {
            return;
        }
        self.keep_state(u.state, u.t_s);
        self.keep_covariance(u.covariance);
        self.cov_valid = true;
    }

    fn on_inflation(&mut self, i: &Inflation<'_>) {
        self.keep_covariance(i.covariance);
    }

    fn on_reset(&mut self, r: &Reset<'_>) {
        self.keep_covariance(r.covariance);
    }

    fn on_step_end(&mut self, e: &StepEnd<'_, S>) {
        self.keep_state(e.state, e.t_s);
        if e.covariance_pending {
            self.cov_valid = false;
        } else {
            self.keep_covariance(e.covariance);
            self.cov_valid = true;
        }
    }
}

/// Takes the first [`BackwardRecorder<S>`] out of `observers`.
pub fn take_backward<S: ErrorState + Clone + 'static>(
    observers: crate::recorder::Observers<S>,
) -> Option<BackwardRecorder<S>> {
    observers.into_iter().find_map(|o| {
        let any: Box<dyn std::any::Any> = o;
        any.downcast::<BackwardRecorder<S>>().ok().map(|b| *b)
    })
}

/// The backward filter's prior covariance from the forward filter's last covariance `p_f`
/// (module docs): diag(p_f) × [`PRIOR_INFLATION`], the correlations dropped.
///
/// ```
/// let p_f = nalgebra::DMatrix::from_row_slice(2, 2, &[4.0, 1.0, 1.0, 9.0]);
/// let p_b = smoother::backward_prior(&p_f);
/// assert_eq!(p_b, nalgebra::DMatrix::from_row_slice(2, 2, &[400.0, 0.0, 0.0, 900.0]));
/// ```
pub fn backward_prior(p_f: &DMatrix<f64>) -> DMatrix<f64> {
    DMatrix::from_diagonal(&DVector::from_iterator(
        p_f.nrows(),
        (0..p_f.nrows()).map(|i| p_f[(i, i)].max(0.0) * PRIOR_INFLATION),
    ))
}

/// Combines the forward recording with the backward filter's (module docs): `to_forward`
/// maps a backward state to the forward convention and `signs` is D, the sign of each
/// error-state component under that map. Returns the smoothed run for
/// [`SmoothedRun::for_each_output`].
pub fn combine<S: ErrorState + Clone + 'static>(
    mut forward: RtsRecorder<S>,
    mut backward: BackwardRecorder<S>,
    to_forward: impl Fn(&S) -> S,
    signs: &[f64],
) -> Result<SmoothedRun<S>, SmootherError> {
    forward.finish_recording()?;
    backward.finish()?;
    let n = forward.el.n;
    let count = forward.epochs.len();
    if count == 0 {
        return Err(SmootherError::Recording("no epoch recorded".into()));
    }
    if backward.n != n || signs.len() != n {
        return Err(SmootherError::Recording(format!(
            "backward filter has {} error-state components, the forward one {n}",
            backward.n
        )));
    }
    if backward.store.len() != count {
        return Err(SmootherError::Recording(format!(
            "backward filter recorded {} epochs, the forward one {count}",
            backward.store.len()
        )));
    }
    let options = forward.options;
    let mut report = SmootherReport {
        method: "two_filter".into(),
        epochs: count,
        samples: forward.full.len(),
        unmodelled_inflations: forward.unmodelled_inflations,
        resets: forward.resets,
        disagreement_sigma: options.disagreement_sigma,
        anchors: forward.anchors.len() + backward.anchors.len(),
        ..Default::default()
    };
    let mut results = RecordStore::new(1 + 4 * n, options.memory_bytes);
    let mut buf = vec![0.0; forward.el.len()];
    let mut bbuf = vec![0.0; backward.store.record_len()];
    let mut cur = Epoch::zeros(n);
    let mut pb = DMatrix::zeros(n, n);
    let mut row = vec![0.0; 1 + 4 * n];
    let mut d = vec![0.0; n];
    let mut e_plus = vec![0.0; n];
    let mut e_minus = vec![0.0; n];
    // Backward record j is forward epoch count − 1 − j: the results in the RTS order.
    for j in 0..count {
        let k = count - 1 - j;
        forward.read_epoch(k, &mut buf, &mut cur)?;
        backward.store.read(j, &mut bbuf)?;
        let xminus = forward.restore(cur.anchor, &cur.dminus)?;
        let xplus = forward.restore(cur.anchor, &cur.dplus)?;
        let combined = if bbuf[1] != 0.0 {
            let anchor = bbuf[2] as usize;
            let a = backward
                .anchors
                .get(anchor)
                .ok_or_else(|| SmootherError::Recording(format!("backward anchor {anchor} missing")))?;
            let mut xb = a.clone();
            xb.inject(&backward.layout, &bbuf[3..3 + n]);
            let xb = to_forward(&xb);
            unpack(&bbuf[3 + n..], &mut pb);
            for r in 0..n {
                for c in 0..n {
                    pb[(r, c)] *= signs[r] * signs[c];
                }
            }
            xb.difference(&forward.layout, &xminus, &mut d);
            combine_epoch(&cur.pminus, &pb, &d, options.disagreement_sigma, &mut report)
        } else {
            report.unmatched_epochs += 1;
            report.gain_fallbacks += 1;
            None
        };
        let (xs, ps) = match combined {
            Some((delta, p)) => {
                let mut x = xminus.clone();
                x.inject(&forward.layout, delta.as_slice());
                (x, p)
            }
            None => (xplus.clone(), cur.pplus.clone()),
        };
        xs.difference(&forward.layout, &xplus, &mut e_plus);
        xs.difference(&forward.layout, &xminus, &mut e_minus);
        write_row(&mut row, cur.t_s, &e_plus, &e_minus, &ratio(&ps, &cur.pplus), &ratio(&ps, &cur.pminus));
        results.push(&row)?;
    }
    results.flush()?;
    report.spilled_bytes = [&forward.epochs, &forward.full, &backward.store, &results]
        .iter()
        .map(|s| (s.len().saturating_sub(s.memory_records()) * s.record_len() * 8) as u64)
        .sum();
    Ok(SmoothedRun { recorder: forward, results, report })
}

/// One combination (module docs): the correction δ about the forward prior and P_s, or `None`
/// when the epoch falls back to the forward solution (counted in `report`).
fn combine_epoch(
    pf: &DMatrix<f64>,
    pb: &DMatrix<f64>,
    d: &[f64],
    disagreement_sigma: f64,
    report: &mut SmootherReport,
) -> Option<(DVector<f64>, DMatrix<f64>)> {
    let n = pf.nrows();
    let mut s = pf + pb;
    symmetrise(&mut s);
    // States with no variance in either filter (constants) get a vanishing jitter.
    for i in 0..n {
        if s[(i, i)] <= 0.0 {
            s[(i, i)] = f64::MIN_POSITIVE.sqrt();
        }
    }
    let far = (0..n).any(|i| !d[i].is_finite() || d[i].abs() > disagreement_sigma * s[(i, i)].sqrt());
    if far {
        report.disagreement_fallbacks += 1;
        return None;
    }
    let Some(chol) = nalgebra::Cholesky::new(s) else {
        report.gain_fallbacks += 1;
        return None;
    };
    // Kᵀ = (P_f + P_b)⁻¹ P_f.
    let k = chol.solve(pf).transpose();
    let delta = &k * DVector::from_column_slice(d);
    let i_k = DMatrix::identity(n, n) - &k;
    let mut ps = &i_k * pf * i_k.transpose() + &k * pb * k.transpose();
    symmetrise(&mut ps);
    if !psd(&ps, pf) {
        report.covariance_fallbacks += 1;
        let mut p = pf.clone();
        symmetrise(&mut p);
        return Some((delta, p));
    }
    Some((delta, ps))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn combination_is_the_information_weighted_mean() {
        // Scalar pairs: x_f = 0 (P_f = 4), x_b = 3 (P_b = 1) → x_s = 0.6·… = 2.4, P_s = 0.8.
        let pf = DMatrix::from_row_slice(2, 2, &[4.0, 0.0, 0.0, 1.0]);
        let pb = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
        let mut r = SmootherReport::default();
        let (delta, ps) = combine_epoch(&pf, &pb, &[3.0, 0.5], 8.0, &mut r).unwrap();
        assert!((delta[0] - 2.4).abs() < 1e-12);
        assert!((ps[(0, 0)] - 0.8).abs() < 1e-12);
        // A perfectly known backward component wins outright.
        assert!((delta[1] - 0.5).abs() < 1e-12);
        assert!(ps[(1, 1)].abs() < 1e-12);
        // Far beyond their joint σ: the forward solution is kept.
        assert!(combine_epoch(&pf, &pb, &[100.0, 0.0], 8.0, &mut r).is_none());
        assert_eq!(r.disagreement_fallbacks, 1);
    }
}

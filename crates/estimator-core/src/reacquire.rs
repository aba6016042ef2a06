//! Re-acquisition of a gated measurement: who is wrong, the filter or the data?
//!
//! A χ² gate rejects an innovation y when yᵀS⁻¹y exceeds a quantile. When the filter itself
//! is wrong (a covariance too small for its real error, e.g. after an IMU dropout), every
//! later datum is rejected and the aiding is locked out for good. [`RejectionTrack`] keeps the
//! residuals of the current streak of rejections and decides, after `reacquire_after` of them
//! ([`RejectionTrack::assess`]):
//!
//! - **the data disagree among themselves** (isolated spikes, noise larger than declared):
//!   the residuals do not lie on a straight line in time within the declared noise — keep
//!   rejecting;
//! - **the data jumped** (a block of fixes offset from the truth): the first rejected residual
//!   is far from the last accepted one, while the rejected residuals agree among themselves —
//!   the filter cannot move discontinuously (between two epochs the IMU propagation is
//!   continuous), so the data moved: keep rejecting, but only for
//!   [`JUMP_HOLD_FACTOR`] × `reacquire_after` rejections, after which the data are believed
//!   (no permanent lock-out);
//! - **the filter is wrong**: the residuals agree among themselves (a quadratic in time: a
//!   constant offset, a velocity error or a constant acceleration error of the filter) and
//!   connect continuously to the last accepted residual. The
//!   covariance of what the measurement observes is then inflated by
//!   ΔP = H⁺ D H⁺ᵀ, H⁺ = Hᵀ(HHᵀ)⁻¹ (the minimum-norm state change that produces a given
//!   change of the predicted measurement, Moore–Penrose), D = diag(y²) + R, so that
//!   H ΔP Hᵀ = D: the innovation covariance then covers the offset seen, and the update is
//!   applied ([`inflation`]).
//!
//! "Agree among themselves": a least-squares quadratic per component through the (t_i, y_i) of
//! the last `reacquire_after` rejections (a line below four) leaves residuals e_i with
//! e_iᵀ R_i⁻¹ e_i below the gate's threshold for every i. "Jumped": d = y_first − y_accepted has dᵀ(2R)⁻¹d above the gate
//! threshold and |d| more than three times the largest step between consecutive rejected
//! residuals.

use crate::ekf::MAX_MEASUREMENT_DIM;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// A jumped but self-consistent block of data is believed after this many times
/// `reacquire_after` consecutive rejections.
pub const JUMP_HOLD_FACTOR: u32 = 10;

/// What the rejected residuals say (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Not enough rejections yet, or they disagree among themselves: keep rejecting.
    KeepRejecting,
    /// Self-consistent, but jumped away from the last accepted residual: keep rejecting.
    DataJumped,
    /// Self-consistent and continuous (or a jump held long enough): the filter is wrong.
    FilterWrong,
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    t_s: f64,
    y: [f64; MAX_MEASUREMENT_DIM],
    sigma: [f64; MAX_MEASUREMENT_DIM],
}

impl Entry {
    const EMPTY: Self = Self { t_s: 0.0, y: [0.0; MAX_MEASUREMENT_DIM], sigma: [0.0; MAX_MEASUREMENT_DIM] };

    fn from(t_s: f64, y: &DVector<f64>, r: &DMatrix<f64>) -> Self {
        let mut e = Self::EMPTY;
        e.t_s = t_s;
        for i in 0..y.len().min(MAX_MEASUREMENT_DIM) {
            e.y[i] = y[i];
            e.sigma[i] = r[(i, i)].max(0.0).sqrt();
        }
        e
    }
}

/// The residuals of the current streak of rejections of one measurement (a ring of the last
/// `reacquire_after`, the first of the streak and the last accepted one). No allocation after
/// construction.
#[derive(Debug, Clone)]
pub struct RejectionTrack {
    dim: usize,
    ring: Vec<Entry>,
    head: usize,
    streak: u32,
    first: Entry,
    last_accepted: Option<Entry>,
}

impl RejectionTrack {
    /// A track for a measurement of dimension `dim` that re-acquires after `reacquire_after`
    /// consecutive rejections (0: never).
    pub fn new(dim: usize, reacquire_after: u32) -> Self {
        Self {
            dim: dim.min(MAX_MEASUREMENT_DIM),
            ring: vec![Entry::EMPTY; reacquire_after as usize],
            head: 0,
            streak: 0,
            first: Entry::EMPTY,
            last_accepted: None,
        }
    }

    /// Consecutive rejections so far.
    pub fn streak(&self) -> u32 {
        self.streak
    }

    /// Records an accepted update's residual (before the update); ends the streak.
    pub fn accepted(&mut self, t_s: f64, y: &DVector<f64>, r: &DMatrix<f64>) {
        if self.ring.is_empty() {
            return;
        }
        self.last_accepted = Some(Entry::from(t_s, y, r));
        self.streak = 0;
    }

    /// Records a rejected residual.
    pub fn rejected(&mut self, t_s: f64, y: &DVector<f64>, r: &DMatrix<f64>) {
        if self.ring.is_empty() {
            return;
        }
        let e = Entry::from(t_s, y, r);
        if self.streak == 0 {
            self.first = e;
        }
        self.ring[self.head] = e;
        self.head = (self.head + 1) % self.ring.len();
        self.streak = self.streak.saturating_add(1);
    }

    /// Forgets the streak (after a reset).
    pub fn clear(&mut self) {
        self.streak = 0;
    }

    /// The verdict on the current streak with the gate `threshold` (a χ² quantile for the
    /// measurement's dimension).
    pub fn assess(&self, threshold: f64) -> Verdict {
        let n = self.ring.len();
        if n == 0 || (self.streak as usize) < n {
            return Verdict::KeepRejecting;
        }
        let m = self.dim;
        let entries = || (0..n).map(|k| &self.ring[(self.head + k) % n]);
        // Least-squares quadratic (a line below four points) per component through (t_i, y_i).
        let t_mean = entries().map(|e| e.t_s).sum::<f64>() / n as f64;
        let order = if n >= 4 { 3 } else { 2 };
        let basis = |t: f64| {
            let d = t - t_mean;
            [1.0, d, d * d]
        };
        let mut ata = Matrix3::<f64>::zeros();
        for e in entries() {
            let b = basis(e.t_s);
            for r in 0..order {
                for c in 0..order {
                    ata[(r, c)] += b[r] * b[c];
                }
            }
        }
        for k in order..3 {
            ata[(k, k)] = 1.0;
        }
        let Some(inv) = ata.try_inverse() else { return Verdict::KeepRejecting };
        let mut coef = [[0.0; 3]; MAX_MEASUREMENT_DIM];
        for (j, cj) in coef.iter_mut().enumerate().take(m) {
            let mut aty = Vector3::<f64>::zeros();
            for e in entries() {
                let b = basis(e.t_s);
                for r in 0..order {
                    aty[r] += b[r] * e.y[j];
                }
            }
            let c = inv * aty;
            *cj = [c[0], c[1], c[2]];
        }
        for e in entries() {
            let b = basis(e.t_s);
            let d2: f64 = (0..m)
                .map(|j| {
                    let fit = coef[j][0] * b[0] + coef[j][1] * b[1] + coef[j][2] * b[2];
                    ((e.y[j] - fit) / e.sigma[j].max(1e-12)).powi(2)
                })
                .sum();
            if d2 > threshold {
                return Verdict::KeepRejecting;
            }
        }
        // Continuity with the last accepted residual.
        let Some(acc) = self.last_accepted else { return Verdict::FilterWrong };
        let mut jump2 = 0.0;
        let mut jump_norm2 = 0.0;
        for j in 0..m {
            let d = self.first.y[j] - acc.y[j];
            let s2 = self.first.sigma[j].powi(2) + acc.sigma[j].powi(2);
            jump2 += d * d / s2.max(1e-24);
            jump_norm2 += d * d;
        }
        let mut max_step2: f64 = 0.0;
        let mut prev: Option<&Entry> = None;
        for e in entries() {
            if let Some(p) = prev {
                let s2: f64 = (0..m).map(|j| (e.y[j] - p.y[j]).powi(2)).sum();
                max_step2 = max_step2.max(s2);
            }
            prev = Some(e);
        }
        let jumped = jump2 > threshold && jump_norm2.sqrt() > 3.0 * max_step2.sqrt();
        if !jumped {
            return Verdict::FilterWrong;
        }
        if self.streak >= (n as u32).saturating_mul(JUMP_HOLD_FACTOR) {
            Verdict::FilterWrong
        } else {
            Verdict::DataJumped
        }
    }
}

/// The covariance inflation ΔP = H⁺ D H⁺ᵀ over the touched state components, with
/// H⁺ = Hᵀ(HHᵀ)⁻¹ and D = diag(y²) + R (see the module documentation); `None` when HHᵀ is
/// singular. Allocates (it runs only at a re-acquisition).
pub fn inflation(h: &DMatrix<f64>, y: &DVector<f64>, r: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let hht = h * h.transpose();
    let inv = hht.try_inverse()?;
    let h_pinv = h.transpose() * inv;
    let mut d = r.clone();
    for i in 0..y.len() {
        d[(i, i)] += y[i] * y[i];
    }
    let dp = &h_pinv * d * h_pinv.transpose();
    dp.iter().all(|v| v.is_finite()).then_some(dp)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(ys: &[(f64, f64)], accepted: Option<(f64, f64)>) -> RejectionTrack {
        let mut t = RejectionTrack::new(1, 5);
        let r = DMatrix::from_element(1, 1, 0.25);
        if let Some((ta, ya)) = accepted {
            t.accepted(ta, &DVector::from_element(1, ya), &r);
        }
        for &(ti, yi) in ys {
            t.rejected(ti, &DVector::from_element(1, yi), &r);
        }
        t
    }

    const THR: f64 = 15.137; // χ²(0.9999, 1)

    #[test]
    fn a_steady_drift_means_the_filter_is_wrong() {
        // A constant acceleration error of 0.6 m/s² since t = 0.
        let ys: Vec<(f64, f64)> = (1..=5).map(|k| (k as f64, 1.5 + 0.3 * (k * k) as f64)).collect();
        assert_eq!(track(&ys, Some((0.0, 1.5))).assess(THR), Verdict::FilterWrong);
        // Four rejections are not enough.
        assert_eq!(track(&ys[..4], Some((0.0, 1.5))).assess(THR), Verdict::KeepRejecting);
    }

    #[test]
    fn spikes_and_noisy_data_keep_being_rejected() {
        let ys = [(1.0, 50.0), (2.0, -40.0), (3.0, 45.0), (4.0, 0.3), (5.0, 60.0)];
        assert_eq!(track(&ys, Some((0.0, 0.1))).assess(THR), Verdict::KeepRejecting);
    }

    #[test]
    fn a_jumped_block_is_held_then_believed() {
        let ys: Vec<(f64, f64)> = (1..=5).map(|k| (k as f64, 700.0 + 0.1 * k as f64)).collect();
        let mut t = track(&ys, Some((0.0, 0.2)));
        assert_eq!(t.assess(THR), Verdict::DataJumped);
        let r = DMatrix::from_element(1, 1, 0.25);
        for k in 6..50 {
            t.rejected(k as f64, &DVector::from_element(1, 700.0), &r);
        }
        assert_eq!(t.assess(THR), Verdict::DataJumped);
        t.rejected(50.0, &DVector::from_element(1, 700.0), &r);
        assert_eq!(t.assess(THR), Verdict::FilterWrong);
    }

    #[test]
    fn inflation_makes_h_dp_ht_equal_to_d() {
        let h = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.5, 0.0, 1.0, -0.2]);
        let y = DVector::from_row_slice(&[3.0, -4.0]);
        let r = DMatrix::from_diagonal(&DVector::from_row_slice(&[0.25, 0.25]));
        let dp = inflation(&h, &y, &r).unwrap_or_else(|| panic!("singular"));
        let hdh = &h * &dp * h.transpose();
        assert!((hdh[(0, 0)] - 9.25).abs() < 1e-9 && (hdh[(1, 1)] - 16.25).abs() < 1e-9, "{hdh}");
        assert!(hdh[(0, 1)].abs() < 1e-9);
    }
}

//! IMU gaps: propagation across missing samples, dropouts, and their record.
//!
//! The IMU reader gives every sample after a gap (an interval longer than 1.5× the nominal
//! one) its nominal interval `(t − dt_nom, t]`: a rate sample is not held over the gap and an
//! increment is not spread over it. The time left between the filter and that sample's start
//! is a gap, bridged here ([`GapBridge::bridge`]) before the sample is processed:
//!
//! - the gap is cut into n = ⌈gap / dt_nom⌉ equal sub-steps, each propagated by the filter with
//!   the process noise of its real length (so the noise of the whole elapsed time is applied,
//!   and measurements inside the gap are applied at their epochs);
//! - the angular rate and specific force of each sub-step of a short gap are interpolated
//!   linearly between the mean rates of the last sample before the gap (Δθ/Δt, Δv/Δt) and of
//!   the first one after it (both measured; at the sub-step's midpoint);
//! - the motion inside any gap is unmeasured, so the covariance is inflated for it at every
//!   sub-step (see [`UnmeasuredMotion`]; small for a short gap: +0.1 m/s over 0.1 s);
//! - a gap longer than `time.max_imu_gap_s` (default [`DEFAULT_MAX_GAP_FACTOR`] × the nominal
//!   interval) is a **dropout**: the same coasting, and in addition the static detector is
//!   not fed and its flag is cleared (no ZUPT/ZARU on a guess), the rates are not interpolated
//!   between two single samples but predicted from the motion before the dropout
//!   ([`prediction`]), and, when the heading is no longer trusted (or the first fixes are
//!   rejected), position, velocity and heading are re-anchored on the next GNSS fixes
//!   ([`reanchor`], `time.reanchor_after_dropout`); the first GNSS position update applied
//!   after the gap start is recorded either way.
//!
//! Every gap is returned as an [`ImuGapRecord`] (summary.json `imu_gaps`) and a warning. No
//! solution epoch is written inside a gap.

pub mod prediction;
pub mod reanchor;

use estimator_core::{BlockId, Filter, FilterError};
use ins_models::process::InsProcess;
use ins_models::state::InsState;
use ins_models::types::ImuIncrement;
use ins_models::units::DEG;
use nalgebra::Vector3;
use serde::Serialize;

/// A gap longer than this many nominal intervals is a dropout (when `time.max_imu_gap_s` is
/// not set).
pub const DEFAULT_MAX_GAP_FACTOR: f64 = 5.0;

/// Speed above which the heading can be re-anchored on the course over ground after a
/// dropout (m/s).
pub const COURSE_MIN_SPEED_MPS: f64 = 3.0;

/// The heading is re-anchored on the course only when the velocity gives it to better than
/// this (rad, 3°: σ_v,horizontal / speed).
pub const MAX_COURSE_STD_RAD: f64 = 3.0 * DEG;

/// The vehicle motion a dropout leaves unmeasured: the deviation of the true acceleration and
/// angular rate from the interpolated ones, each a first-order Gauss–Markov process per
/// navigation axis (N, E, D) with standard deviation σ and correlation time τ.
///
/// The velocity (attitude) error it causes after a time t of coasting is the integral of the
/// process, of variance (Brown & Hwang, *Introduction to Random Signals and Applied Kalman
/// Filtering*, 4th ed., 2012, §2.9, the variance of the integrated Gauss–Markov process)
///
/// V(t) = 2σ²τ [t − τ(1 − e^(−t/τ))],
///
/// ≈ σ²t² for t ≪ τ (a constant unknown acceleration) and ≈ 2σ²τ·t for t ≫ τ (a random walk of
/// density 2σ²τ). Each sub-step k of a dropout adds V(t_k) − V(t_(k−1)) to the velocity
/// (attitude) variance; the filter's transition carries it into position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnmeasuredMotion {
    /// σ of the unmeasured acceleration, N, E, D (m/s²).
    pub accel_std_ned_mps2: [f64; 3],
    /// σ of the unmeasured angular rate about N, E, D (rad/s).
    pub rate_std_ned_radps: [f64; 3],
    /// Correlation time τ of both (s).
    pub corr_time_s: f64,
}

impl UnmeasuredMotion {
    /// A road vehicle: 1 m/s² horizontally, 0.3 m/s² vertically; 0.3 deg/s of roll and pitch
    /// rate, 5 deg/s of yaw rate; τ = 5 s (a manoeuvre).
    pub const ROAD_VEHICLE: Self = Self {
        accel_std_ned_mps2: [1.0, 1.0, 0.3],
        rate_std_ned_radps: [0.3 * DEG, 0.3 * DEG, 5.0 * DEG],
        corr_time_s: 5.0,
    };

    /// V(t) of the module documentation for a process of standard deviation `std`.
    pub fn integrated_variance(&self, std: f64, t_s: f64) -> f64 {
        let tau = self.corr_time_s;
        2.0 * std * std * tau * (t_s - tau * (1.0 - (-t_s / tau).exp()))
    }
}

/// What was done over a gap.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GapAction {
    /// Propagated over sub-steps on the interpolated rates.
    Bridged,
    /// A dropout: coasted over sub-steps on the predicted motion, the covariance inflated for
    /// the unmeasured motion; the GNSS updates brought it back.
    Dropout,
    /// A dropout after which position, velocity (and heading, when the speed allowed it) were
    /// re-initialised from the GNSS fixes ([`reanchor`]; details in `reanchor`).
    Reanchored,
}

/// One IMU gap, as written to summary.json.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImuGapRecord {
    /// Start of the gap: the last sample before it (s).
    pub start_s: f64,
    /// Length of the time without measurement (s).
    pub length_s: f64,
    /// Bridged or dropout.
    pub action: GapAction,
    /// Sub-steps propagated.
    pub sub_steps: usize,
    /// Velocity σ added for the unmeasured motion, N, E, D (m/s).
    pub added_vel_std_mps: [f64; 3],
    /// Attitude σ added for the unmeasured motion, about N, E, D (deg).
    pub added_att_std_deg: [f64; 3],
    /// Heading change applied by the (first) re-anchoring on the course over ground (deg).
    pub heading_reanchor_deg: Option<f64>,
    /// Time of the first GNSS position update applied after the gap start (dropouts).
    pub reanchored_at_s: Option<f64>,
    /// The re-anchoring on the GNSS, when one was done ([`GapAction::Reanchored`]).
    pub reanchor: Option<reanchor::Reanchoring>,
}

impl ImuGapRecord {
    /// The warning printed for it.
    pub fn warning(&self, max_gap_s: f64) -> String {
        match self.action {
            GapAction::Bridged => format!(
                "IMU gap at t={:.3} s: {:.3} s without samples; bridged over {} sub-steps on the interpolated rates",
                self.start_s, self.length_s, self.sub_steps
            ),
            GapAction::Dropout | GapAction::Reanchored => format!(
                "IMU dropout at t={:.3} s: {:.3} s without samples (> time.max_imu_gap_s {max_gap_s} s); coasted over {} sub-steps on the predicted motion, covariance inflated for the unmeasured motion (+{:.2} m/s, +{:.1} deg of heading); {}{}",
                self.start_s,
                self.length_s,
                self.sub_steps,
                self.added_vel_std_mps[0],
                self.added_att_std_deg[2],
                match self.reanchored_at_s {
                    Some(t) => format!("first GNSS position update applied at t={t:.3} s"),
                    None => "no GNSS position fix applied since".to_string(),
                },
                match &self.reanchor {
                    Some(r) => format!("; {}", r.describe()),
                    None => String::new(),
                }
            ),
        }
    }
}

/// The warning printed for a re-acquisition of a gated measurement.
pub fn reset_warning(r: &estimator_core::GateReset) -> String {
    format!(
        "{} re-acquired at t={:.3} s: {} consecutive fixes agreed with each other but not with the filter ({}residual {:.3}); the covariance of what they observe was inflated",
        r.measurement,
        r.t_s,
        r.rejections,
        if r.after_jump { "held as a jump first; " } else { "" },
        r.residual_norm
    )
}

/// The warnings of a run's re-acquisitions: each one when a measurement has at most three,
/// otherwise one line per measurement with the count and the span (every event is in
/// `summary.json` `gate_resets` either way).
pub fn reset_warnings(resets: &[estimator_core::GateReset]) -> Vec<String> {
    let mut names: Vec<&str> = Vec::new();
    for r in resets {
        if !names.contains(&r.measurement.as_str()) {
            names.push(&r.measurement);
        }
    }
    let mut out = Vec::new();
    for name in names {
        let mine: Vec<&estimator_core::GateReset> = resets.iter().filter(|r| r.measurement == name).collect();
        match mine.as_slice() {
            [first, .., last] if mine.len() > 3 => out.push(format!(
                "{name} re-acquired {} times between t={:.3} s and t={:.3} s: runs of consecutive rejected updates agreed with each other but not with the filter, and the covariance of what they observe was inflated each time (listed in summary.json gate_resets); the filter is overconfident for this data: consider larger IMU noise or measurement std",
                mine.len(),
                first.t_s,
                last.t_s
            )),
            _ => out.extend(mine.iter().map(|r| reset_warning(r))),
        }
    }
    out
}

/// Bridges the gaps of one run (see the module documentation).
pub struct GapBridge {
    nominal_dt_s: f64,
    max_gap_s: f64,
    tolerance_s: f64,
    motion: UnmeasuredMotion,
    vel: BlockId,
    att: BlockId,
    offsets: reanchor::Offsets,
    /// Index of the `gnss_position` measurement in the filter, if any.
    gnss_position: Option<usize>,
    prev: Option<ImuIncrement>,
    recent: prediction::RecentRates,
    /// None: re-anchoring disabled, or no GNSS.
    reanchor: Option<reanchor::Reanchor>,
    /// A dropout waiting for its re-anchoring: record index, accepted count at its start.
    pending: Option<(usize, u64)>,
    records: Vec<ImuGapRecord>,
}

impl GapBridge {
    /// A bridge for samples of nominal interval `nominal_dt_s`; gaps above `max_gap_s` (None:
    /// [`DEFAULT_MAX_GAP_FACTOR`] × nominal) are dropouts; `tolerance_s` is the filter's time
    /// tolerance; dropouts re-anchor on `gnss` (antenna lever arm `lever_arm_b_m`) when
    /// `reanchor` (see [`reanchor`]).
    pub fn new(
        filter: &Filter<InsState, InsProcess>,
        nominal_dt_s: f64,
        max_gap_s: Option<f64>,
        tolerance_s: f64,
        gnss: &measurements::Series<ins_models::GnssFix>,
        lever_arm_b_m: Vector3<f64>,
        reanchor: bool,
    ) -> Self {
        let b = &filter.state().blocks;
        let gnss_position = filter.stats_iter().position(|s| s.name == "gnss_position");
        let l = filter.layout();
        let offsets = reanchor::Offsets { pos: l.offset(b.pos), vel: l.offset(b.vel), att: l.offset(b.att) };
        Self {
            nominal_dt_s,
            max_gap_s: max_gap_s.unwrap_or(DEFAULT_MAX_GAP_FACTOR * nominal_dt_s),
            tolerance_s,
            motion: UnmeasuredMotion::ROAD_VEHICLE,
            vel: b.vel,
            att: b.att,
            offsets,
            gnss_position,
            prev: None,
            recent: prediction::RecentRates::new(nominal_dt_s),
            reanchor: (reanchor && !gnss.is_empty()).then(|| reanchor::Reanchor::new(gnss, lever_arm_b_m)),
            pending: None,
            records: Vec::new(),
        }
    }

    /// The dropout threshold in use (s).
    pub fn max_gap_s(&self) -> f64 {
        self.max_gap_s
    }

    /// Propagates the filter over the gap between its time and the start of `next`, if there
    /// is one, then remembers `next` as the last sample (call before `filter.step(next)`).
    pub fn bridge(
        &mut self,
        filter: &mut Filter<InsState, InsProcess>,
        next: &ImuIncrement,
    ) -> Result<(), FilterError> {
        let t_a = filter.time_s();
        let t_b = next.t_s - next.dt_s;
        let gap = t_b - t_a;
        if gap > self.tolerance_s && self.nominal_dt_s > 0.0 {
            self.fill(filter, next, t_a, gap)?;
        }
        self.prev = Some(*next);
        self.recent.push(next);
        Ok(())
    }

    fn fill(
        &mut self,
        filter: &mut Filter<InsState, InsProcess>,
        next: &ImuIncrement,
        t_a: f64,
        gap: f64,
    ) -> Result<(), FilterError> {
        let rates = |s: &ImuIncrement| (s.dtheta_rad / s.dt_s, s.dvel_mps / s.dt_s);
        let (w_b, f_b) = rates(next);
        let (w_a, f_a) = self.prev.as_ref().map_or((w_b, f_b), rates);
        let n = (gap / self.nominal_dt_s).ceil().max(1.0) as usize;
        let h = gap / n as f64;
        let dropout = gap > self.max_gap_s;
        let m = self.motion;
        let mut added_vel = [0.0; 3];
        let mut added_att = [0.0; 3];
        let idx = self.records.len();
        self.records.push(ImuGapRecord {
            start_s: t_a,
            length_s: gap,
            action: if dropout { GapAction::Dropout } else { GapAction::Bridged },
            sub_steps: n,
            added_vel_std_mps: [0.0; 3],
            added_att_std_deg: [0.0; 3],
            heading_reanchor_deg: None,
            reanchored_at_s: None,
            reanchor: None,
        });
        let mut predicted = None;
        if dropout {
            if filter.state().aux.is_static.is_some() {
                filter.state_mut().aux.is_static = Some(false);
            }
            let accepted = self.gnss_accepted(filter);
            self.pending = accepted.map(|a| (idx, a));
            predicted =
                Some(prediction::DropoutPrediction::new(self.recent.mean(), next, filter.state(), &m));
            self.recent.clear();
            let rejected = self.gnss_rejected(filter);
            if let Some(r) = self.reanchor.as_mut() {
                r.start(idx, t_a, t_a + gap, rejected);
            }
        }
        for k in 0..n {
            let lambda = (k as f64 + 0.5) / n as f64;
            let t1 = if k + 1 == n { t_a + gap } else { t_a + (k + 1) as f64 * h };
            let t0 = t_a + k as f64 * h;
            let (w, f): (Vector3<f64>, Vector3<f64>) = match &predicted {
                Some(p) => p.rates_at(filter.state(), 0.5 * (t0 + t1) - t_a),
                None => (w_a + (w_b - w_a) * lambda, f_a + (f_b - f_a) * lambda),
            };
            let inc =
                ImuIncrement { t_s: t1, dt_s: t1 - t0, dtheta_rad: w * (t1 - t0), dvel_mps: f * (t1 - t0) };
            filter.step(&inc)?;
            {
                let (e0, e1) = (t0 - t_a, t1 - t_a);
                let dv = |s: f64| m.integrated_variance(s, e1) - m.integrated_variance(s, e0);
                let v = m.accel_std_ned_mps2.map(dv);
                let a = m.rate_std_ned_radps.map(dv);
                filter.inflate_diagonal(self.vel, &v);
                filter.inflate_diagonal(self.att, &a);
                for i in 0..3 {
                    added_vel[i] += v[i];
                    added_att[i] += a[i];
                }
            }
            self.after_step(filter);
        }
        if let Some(r) = self.records.get_mut(idx) {
            r.added_vel_std_mps = added_vel.map(f64::sqrt);
            r.added_att_std_deg = added_att.map(|v| v.sqrt().to_degrees());
        }
        Ok(())
    }

    fn gnss_accepted(&self, filter: &Filter<InsState, InsProcess>) -> Option<u64> {
        self.gnss_position.and_then(|i| filter.stats_of(i)).map(|s| s.accepted)
    }

    fn gnss_rejected(&self, filter: &Filter<InsState, InsProcess>) -> u64 {
        self.gnss_position.and_then(|i| filter.stats_of(i)).map_or(0, |s| s.rejected)
    }

    /// Records the first GNSS position update of a pending dropout and re-anchors it when
    /// needed ([`reanchor`]); call after every filter step.
    pub fn after_step(&mut self, filter: &mut Filter<InsState, InsProcess>) {
        if let Some((idx, before)) = self.pending {
            if self.gnss_accepted(filter).is_some_and(|a| a > before) {
                self.pending = None;
                if let Some(r) = self.records.get_mut(idx) {
                    r.reanchored_at_s = Some(filter.time_s());
                }
            }
        }
        if self.reanchor.as_ref().and_then(reanchor::Reanchor::record).is_none() {
            return;
        }
        let rejected = self.gnss_rejected(filter);
        let Some(ra) = self.reanchor.as_mut() else { return };
        let Some(idx) = ra.record() else { return };
        if let Some(rec) = self.records.get_mut(idx) {
            if ra.after_step(filter, self.offsets, rejected, &mut rec.reanchor).is_some() {
                rec.action = GapAction::Reanchored;
                rec.heading_reanchor_deg = rec.reanchor.as_ref().and_then(|r| r.heading_change_deg);
            }
        }
    }

    /// The gaps of the run and their warnings.
    pub fn finish(self) -> (Vec<ImuGapRecord>, Vec<String>) {
        let warnings = self.records.iter().map(|r| r.warning(self.max_gap_s)).collect();
        (self.records, warnings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrated_gauss_markov_variance_has_both_limits() {
        let m = UnmeasuredMotion::ROAD_VEHICLE;
        let s = 1.0;
        // t ≪ τ: σ²t².
        let v = m.integrated_variance(s, 0.05);
        assert!((v / (0.05 * 0.05) - 1.0).abs() < 0.01, "{v}");
        // t ≫ τ: 2σ²τ(t − τ).
        let v = m.integrated_variance(s, 500.0);
        assert!((v - 2.0 * 5.0 * (500.0 - 5.0)).abs() < 1e-6, "{v}");
        assert_eq!(m.integrated_variance(s, 0.0), 0.0);
    }
}

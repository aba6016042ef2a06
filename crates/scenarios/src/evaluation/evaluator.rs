//! [`Evaluator`]: scores a solution streamed epoch by epoch against a reference trajectory,
//! and [`evaluate_gnss`]: scores GNSS fixes alone.

use super::metrics::{Accumulator, Metrics};
use super::reference::reference_at;
use ins_models::earth::ned_difference;
use ins_models::rotation::wrap_pi;
use ins_models::types::{Geodetic, GnssFix, ReferencePoint};
use nalgebra::Vector3;
use std::borrow::Cow;
use std::sync::Arc;

/// Default largest time between two consecutive solution epochs across which the solution is
/// interpolated (s); reference epochs inside longer solution gaps are not scored.
pub const DEFAULT_MAX_SOLUTION_GAP_S: f64 = 2.0;

/// Largest reference gap across which the reference is interpolated to a GNSS epoch (s).
pub const MAX_REFERENCE_GAP_S: f64 = 2.0;

/// One pushed solution epoch (the last one is kept for the interpolation).
#[derive(Debug, Clone, Copy)]
struct SolEpoch {
    t_s: f64,
    pos: Geodetic,
    vel_n: Vector3<f64>,
    rpy_rad: Vector3<f64>,
    /// σ of position (m), velocity (m/s), attitude (rad), if known.
    sigma: Option<[Vector3<f64>; 3]>,
}

/// Scores a solution against a reference trajectory while the solution streams in.
///
/// The solution is pushed in time order (every IMU epoch, or every output epoch); it is not
/// stored: only the previous epoch is kept. Each reference epoch that falls between two
/// consecutive pushed epochs (ends included) is scored by linear interpolation of the solution
/// to the reference time — position through the NED differences to the reference point,
/// velocity, the Euler angles with wrap-around, and the σ. Reference epochs before the first
/// or after the last pushed epoch, or inside a solution gap longer than the maximum gap
/// ([`DEFAULT_MAX_SOLUTION_GAP_S`]), are not scored. Reference epochs without velocity or
/// attitude are scored for position only.
///
/// Pushed epochs with a non-finite time, position, velocity or attitude break the solution:
/// the reference epochs up to the next good epoch are not scored. Epochs older than the
/// previous one are ignored; an epoch at the same time replaces the previous one (e.g. the
/// state after a measurement update).
#[derive(Debug, Clone)]
pub struct Evaluator {
    /// Shared with the caller ([`Evaluator::reference`]) so that a run holds it once.
    reference: Arc<[ReferencePoint]>,
    next: usize,
    prev: Option<SolEpoch>,
    max_gap_s: f64,
    acc: Accumulator,
}

impl Evaluator {
    /// An evaluator for this reference (sorted by time here; epochs with a non-finite time or
    /// position are dropped).
    pub fn new(mut reference: Vec<ReferencePoint>) -> Self {
        reference.retain(|r| r.t_s.is_finite() && r.pos.is_finite());
        if !reference.is_sorted_by(|a, b| a.t_s <= b.t_s) {
            reference.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        }
        Self {
            reference: Arc::from(reference),
            next: 0,
            prev: None,
            max_gap_s: DEFAULT_MAX_SOLUTION_GAP_S,
            acc: Accumulator::default(),
        }
    }

    /// The reference the evaluator scores against (time-sorted, finite epochs only), shared.
    pub fn reference(&self) -> Arc<[ReferencePoint]> {
        Arc::clone(&self.reference)
    }

    /// Sets the largest solution gap interpolated across (s; `f64::INFINITY` for no limit).
    pub fn with_max_gap_s(mut self, max_gap_s: f64) -> Self {
        self.max_gap_s = max_gap_s;
        self
    }

    /// Number of reference epochs scored so far.
    pub fn scored(&self) -> usize {
        self.acc.pos.count()
    }

    /// Feeds one solution epoch with its 1σ (position N/E/D m, velocity N/E/D m/s, attitude
    /// error φ rad).
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        t_s: f64,
        pos: &Geodetic,
        vel_n: &Vector3<f64>,
        rpy_rad: &Vector3<f64>,
        sigma_pos_ned_m: &Vector3<f64>,
        sigma_vel_ned_mps: &Vector3<f64>,
        sigma_att_rad: &Vector3<f64>,
    ) {
        self.push_epoch(SolEpoch {
            t_s,
            pos: *pos,
            vel_n: *vel_n,
            rpy_rad: *rpy_rad,
            sigma: Some([*sigma_pos_ned_m, *sigma_vel_ned_mps, *sigma_att_rad]),
        });
    }

    /// Feeds one solution epoch whose covariance is unknown (no 3σ statistics from it).
    pub fn push_without_sigma(
        &mut self,
        t_s: f64,
        pos: &Geodetic,
        vel_n: &Vector3<f64>,
        rpy_rad: &Vector3<f64>,
    ) {
        self.push_epoch(SolEpoch { t_s, pos: *pos, vel_n: *vel_n, rpy_rad: *rpy_rad, sigma: None });
    }

    fn push_epoch(&mut self, cur: SolEpoch) {
        let finite = cur.t_s.is_finite()
            && cur.pos.is_finite()
            && cur.vel_n.iter().all(|v| v.is_finite())
            && cur.rpy_rad.iter().all(|v| v.is_finite());
        if !finite {
            self.prev = None;
            return;
        }
        let n = self.reference.len();
        match self.prev {
            None => {
                while self.next < n && self.reference[self.next].t_s < cur.t_s {
                    self.next += 1;
                }
                while self.next < n && self.reference[self.next].t_s == cur.t_s {
                    let r = self.reference[self.next];
                    self.score(&r, &cur, &cur, 0.0);
                    self.next += 1;
                }
            }
            Some(prev) => {
                if cur.t_s < prev.t_s {
                    return;
                }
                let dt = cur.t_s - prev.t_s;
                if dt > 0.0 {
                    let bridge = dt <= self.max_gap_s;
                    // All reference epochs up to prev.t_s were consumed by the previous push.
                    while self.next < n && self.reference[self.next].t_s <= cur.t_s {
                        let r = self.reference[self.next];
                        if bridge {
                            self.score(&r, &prev, &cur, (r.t_s - prev.t_s) / dt);
                        }
                        self.next += 1;
                    }
                }
            }
        }
        self.prev = Some(cur);
    }

    /// Scores reference `r` against the solution interpolated at fraction `lambda` from `a`
    /// to `b`.
    fn score(&mut self, r: &ReferencePoint, a: &SolEpoch, b: &SolEpoch, lambda: f64) {
        let mu = 1.0 - lambda;
        // ned_difference(r, ·) is linear in the geodetic difference: interpolating the two NED
        // errors is interpolating the position (longitude wrap handled there).
        let err_pos = ned_difference(&r.pos, &a.pos) * mu + ned_difference(&r.pos, &b.pos) * lambda;
        let sigma = match (a.sigma, b.sigma) {
            (Some(sa), Some(sb)) => Some([0, 1, 2].map(|k| sa[k] * mu + sb[k] * lambda)),
            _ => None,
        };
        self.acc.add_pos(r.t_s, &err_pos, sigma.as_ref().map(|s| &s[0]));
        if let Some(rv) = r.vel_n {
            let v = a.vel_n * mu + b.vel_n * lambda;
            self.acc.vel.add(&(v - rv), sigma.as_ref().map(|s| &s[1]));
        }
        if let Some(ra) = r.rpy_rad {
            let err = Vector3::from_fn(|k, _| {
                let ang = a.rpy_rad[k] + lambda * wrap_pi(b.rpy_rad[k] - a.rpy_rad[k]);
                wrap_pi(ang - ra[k])
            });
            self.acc.att.add(&err, sigma.as_ref().map(|s| &s[2]));
        }
    }

    /// The metrics over all scored reference epochs.
    pub fn finish(self) -> Metrics {
        self.acc.finish()
    }
}

/// Scores GNSS fixes alone against a reference: the reference is interpolated linearly to
/// each GNSS epoch ([`reference_at`]); fixes outside the reference span, inside a reference gap longer than
/// [`MAX_REFERENCE_GAP_S`], or with a non-finite time or position are skipped. Position errors
/// always; velocity errors when the fix and the reference both have velocity. The 3σ shares
/// use the fix's own std. No attitude.
pub fn evaluate_gnss(fixes: &[GnssFix], reference: &[ReferencePoint]) -> Metrics {
    let clean = |r: &ReferencePoint| r.t_s.is_finite() && r.pos.is_finite();
    let reference: Cow<'_, [ReferencePoint]> =
        if reference.iter().all(clean) && reference.is_sorted_by(|a, b| a.t_s <= b.t_s) {
            Cow::Borrowed(reference)
        } else {
            let mut v: Vec<ReferencePoint> = reference.iter().copied().filter(clean).collect();
            v.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
            Cow::Owned(v)
        };
    let mut acc = Accumulator::default();
    for fix in fixes {
        if !fix.t_s.is_finite() || !fix.pos.is_finite() {
            continue;
        }
        let Some(r) = reference_at(&reference, fix.t_s) else { continue };
        let err = ned_difference(&r.pos, &fix.pos);
        acc.add_pos(fix.t_s, &err, Some(&fix.pos_std_m));
        if let (Some(fv), Some(rv)) = (fix.vel_n, r.vel_n) {
            acc.vel.add(&(fv - rv), fix.vel_std_mps.as_ref());
        }
    }
    acc.finish()
}

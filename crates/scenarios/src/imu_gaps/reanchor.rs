//! Re-anchoring after a dropout: position, velocity and heading from the GNSS.
//!
//! An error-state filter linearises the attitude error (small angles): after a dropout long
//! enough for the heading to be unknown (σ_ψ above [`REANCHOR_YAW_STD_RAD`]) the GNSS updates
//! cannot bring a heading error of tens of degrees back, and the filter diverges. Then the
//! physically right action is to re-initialise what the GNSS measures directly. At the first
//! GNSS fix at or after the dropout's start (fixes older than [`MAX_FIX_AGE_S`] are skipped):
//!
//! - **position** of the IMU: `r = r_ant − C_b^n l^b` moved to the filter time with the
//!   velocity (Groves 2013 eq. 14.36), σ² = σ_fix² + (|l|·σ_att)² per axis;
//! - **velocity**: the fix's, `v = v_ant − C_b^n (ω^b × l^b)` (eq. 14.38 without the Earth
//!   rate), σ the fix's or [`DEFAULT_VEL_STD_MPS`]; without a GNSS velocity, the difference of
//!   two consecutive fixes (σ² = (σ₁² + σ₂²)/Δt²), so at the second fix;
//! - **heading**, when the horizontal speed fixes the course to better than
//!   [`MAX_COURSE_STD_RAD`]: the course over ground and its σ
//!   ([`ins_models::in_motion_alignment::heading_from_course`], the formula of the in-motion
//!   alignment), applied as C_b^n ← R_z(Δψ) C_b^n (R_z about the navigation down axis changes
//!   only the yaw of the ZYX angles); otherwise the heading keeps its inflated σ and is
//!   re-anchored at a later fix, once the vehicle moves fast enough;
//! - roll and pitch are kept (a land vehicle's tilt changes little; their σ was inflated for
//!   the unmeasured motion), and so are the IMU bias and scale estimates;
//! - the rows and columns of the re-anchored components are reset in the covariance
//!   ([`estimator_core::Filter::reset_components`]): no cross-covariance survives, their
//!   variances are the ones above.
//!
//! The re-anchoring also happens when the first fixes after a dropout were rejected by the χ²
//! gate although σ_ψ is small (the filter is wrong, whatever its covariance says): the
//! re-anchoring then bypasses the gate explicitly, and says so ([`Reanchoring::gate_bypassed`]).
//! Position and velocity are re-anchored once per dropout (and again if a later fix is still
//! rejected); the heading at every fix while σ_ψ stays above the threshold (inside a long
//! dropout it keeps growing). The dropout is settled once it has ended and the heading is
//! trusted again.

use crate::imu_gaps::{COURSE_MIN_SPEED_MPS, MAX_COURSE_STD_RAD};
use estimator_core::Filter;
use ins_models::earth::{ned_difference, offset_ned};
use ins_models::in_motion_alignment::heading_from_course;
use ins_models::process::InsProcess;
use ins_models::rotation::{quaternion_to_euler, wrap_pi};
use ins_models::state::InsState;
use ins_models::GnssFix;
use measurements::{Series, SeriesCursor};
use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

/// Heading σ above which the heading is not trusted after a dropout (rad, 5°).
pub const REANCHOR_YAW_STD_RAD: f64 = 5.0 * ins_models::units::DEG;

/// Velocity σ of a re-anchoring on a GNSS velocity that has none (m/s).
pub const DEFAULT_VEL_STD_MPS: f64 = 0.3;

/// A fix older than this at the filter epoch is not used to re-anchor (s).
pub const MAX_FIX_AGE_S: f64 = 0.5;

/// What a re-anchoring did (summary.json `imu_gaps[].reanchor`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Reanchoring {
    /// Time of the fix the position and velocity were re-anchored on (s).
    pub t_s: f64,
    /// The heading σ at that fix, before the re-anchoring (deg): above
    /// [`REANCHOR_YAW_STD_RAD`] is why it was done, unless the gate was bypassed.
    pub heading_std_before_deg: f64,
    /// The χ² gate had rejected a fix since the dropout: the re-anchoring overrode it.
    pub gate_bypassed: bool,
    /// Horizontal position change (m).
    pub position_shift_m: f64,
    /// Velocity change (m/s).
    pub velocity_shift_mps: f64,
    /// The velocity came from the fix's own velocity (else from two consecutive fixes).
    pub velocity_from_fix: bool,
    /// Position and velocity re-anchorings in this dropout.
    pub count: u32,
    /// Time of the last heading re-anchoring on the course over ground (s).
    pub heading_at_s: Option<f64>,
    /// Its σ (deg).
    pub heading_std_deg: Option<f64>,
    /// Heading re-anchorings in this dropout.
    pub heading_count: u32,
    /// Heading change of the first heading re-anchoring (deg).
    pub heading_change_deg: Option<f64>,
}

impl Reanchoring {
    /// The log line.
    pub fn describe(&self) -> String {
        format!(
            "re-anchored position and velocity on the GNSS fix at t={:.3} s ({:.1} m, {:.2} m/s; heading σ was {:.1} deg{}{}){}",
            self.t_s,
            self.position_shift_m,
            self.velocity_shift_mps,
            self.heading_std_before_deg,
            if self.gate_bypassed { "; the χ² gate had rejected the fixes: bypassed" } else { "" },
            if self.count > 1 { format!("; {} times", self.count) } else { String::new() },
            match (self.heading_at_s, self.heading_std_deg) {
                (Some(t), Some(s)) => format!(
                    ", heading on the course over ground at t={t:.3} s (σ {s:.1} deg{})",
                    if self.heading_count > 1 { format!(", {} times", self.heading_count) } else { String::new() }
                ),
                _ => ", heading not re-anchored (never fast enough)".to_string(),
            }
        )
    }
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    record: usize,
    gap_end_s: f64,
    rejected_seen: u64,
    posvel_done: bool,
}

/// The re-anchoring of a run's dropouts (module documentation).
pub struct Reanchor {
    series: Series<GnssFix>,
    /// The GNSS fixes, opened at the first dropout (a stream cursor; not `Debug`, hence
    /// neither is this).
    gnss: Option<SeriesCursor<GnssFix>>,
    lever_arm_b_m: Vector3<f64>,
    pending: Option<Pending>,
    prev_fix: Option<GnssFix>,
}

/// Offsets (in the covariance) of the blocks it resets.
#[derive(Debug, Clone, Copy)]
pub struct Offsets {
    /// Position block.
    pub pos: usize,
    /// Velocity block.
    pub vel: usize,
    /// Attitude block.
    pub att: usize,
}

impl Reanchor {
    /// Over the GNSS stream `gnss` (the fixes left after the outages), antenna lever arm
    /// `lever_arm_b_m` (body FRD).
    pub fn new(gnss: &Series<GnssFix>, lever_arm_b_m: Vector3<f64>) -> Self {
        Self { series: gnss.clone(), gnss: None, lever_arm_b_m, pending: None, prev_fix: None }
    }

    /// A dropout started (record `record`) ending at `gap_end_s`; `rejected` is the
    /// `gnss_position` rejected count now. Skips the fixes before the filter time `t_s`.
    pub fn start(&mut self, record: usize, t_s: f64, gap_end_s: f64, rejected: u64) {
        let gnss = self.gnss.get_or_insert_with(|| SeriesCursor::open(&self.series));
        while gnss.next_time().is_some_and(|t| t < t_s - MAX_FIX_AGE_S) {
            self.prev_fix = gnss.pop();
        }
        let posvel_done = false;
        self.pending = Some(Pending { record, gap_end_s, rejected_seen: rejected, posvel_done });
    }

    /// The record of the dropout waiting for its re-anchoring, if any.
    pub fn record(&self) -> Option<usize> {
        self.pending.map(|p| p.record)
    }

    /// After a filter step: at each new fix, re-anchors what needs it, recording it in `into`
    /// (the dropout's entry). Returns the dropout's record index when something was done.
    pub fn after_step(
        &mut self,
        filter: &mut Filter<InsState, InsProcess>,
        o: Offsets,
        rejected: u64,
        into: &mut Option<Reanchoring>,
    ) -> Option<usize> {
        let mut p = self.pending?;
        let t = filter.time_s();
        let mut touched = None;
        let gnss = self.gnss.as_mut()?;
        while let Some(tf) = gnss.next_time() {
            if tf > t + 1e-9 {
                break;
            }
            let Some(fix) = gnss.pop() else { break };
            let prev = self.prev_fix.replace(fix);
            if t - fix.t_s > MAX_FIX_AGE_S {
                continue;
            }
            let yaw_std = yaw_sigma(filter, o);
            let bypass = rejected > p.rejected_seen;
            p.rejected_seen = rejected;
            let need_posvel = (!p.posvel_done && yaw_std > REANCHOR_YAW_STD_RAD) || bypass;
            let vel = fix_velocity(&fix, prev.as_ref());
            if need_posvel {
                if let Some((v_ant, v_std, from_fix)) = vel {
                    let (dr, dv) = posvel(filter, o, &fix, v_ant, v_std, self.lever_arm_b_m);
                    p.posvel_done = true;
                    let r = into.get_or_insert(Reanchoring {
                        t_s: fix.t_s,
                        heading_std_before_deg: yaw_std.to_degrees(),
                        gate_bypassed: false,
                        position_shift_m: dr,
                        velocity_shift_mps: dv,
                        velocity_from_fix: from_fix,
                        count: 0,
                        heading_at_s: None,
                        heading_std_deg: None,
                        heading_count: 0,
                        heading_change_deg: None,
                    });
                    r.count += 1;
                    r.gate_bypassed |= bypass;
                    touched = Some(p.record);
                }
            }
            // The heading, whenever it is untrusted and the course is known well enough.
            if p.posvel_done && yaw_sigma(filter, o) > REANCHOR_YAW_STD_RAD {
                if let Some((v_ant, v_std, _)) = vel {
                    let speed = v_ant.x.hypot(v_ant.y);
                    let (yaw, yaw_std_new) = heading_from_course(&v_ant, &v_std);
                    if speed >= COURSE_MIN_SPEED_MPS && yaw_std_new <= MAX_COURSE_STD_RAD {
                        let x = filter.state_mut();
                        let d = wrap_pi(yaw - quaternion_to_euler(&x.pva.q_bn).z);
                        x.pva.q_bn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), d) * x.pva.q_bn;
                        filter.reset_components(&[(o.att + 2, yaw_std_new * yaw_std_new)]);
                        if let Some(r) = into.as_mut() {
                            r.heading_at_s = Some(fix.t_s);
                            r.heading_std_deg = Some(yaw_std_new.to_degrees());
                            r.heading_count += 1;
                            r.heading_change_deg.get_or_insert(d.to_degrees());
                        }
                        touched = Some(p.record);
                    }
                }
            }
            if t >= p.gap_end_s && !bypass && yaw_sigma(filter, o) <= REANCHOR_YAW_STD_RAD {
                self.pending = None;
                return touched;
            }
        }
        self.pending = Some(p);
        touched
    }
}

/// Re-sets position and velocity on `fix` (antenna lever arm `l`, body); returns the horizontal position and the
/// velocity changes.
fn posvel(
    filter: &mut Filter<InsState, InsProcess>,
    o: Offsets,
    fix: &GnssFix,
    v_ant: Vector3<f64>,
    v_std: Vector3<f64>,
    l: Vector3<f64>,
) -> (f64, f64) {
    let t = filter.time_s();
    let att_std = {
        let p = filter.covariance().matrix();
        (0..3).map(|i| p[(o.att + i, o.att + i)]).fold(0.0, f64::max).max(0.0).sqrt()
    };
    let x = filter.state_mut();
    let c_bn = x.c_bn();
    let w = x.omega_ib_b();
    let v = v_ant - c_bn * w.cross(&l);
    let r_imu = offset_ned(&fix.pos, &(-(c_bn * l) + v * (t - fix.t_s)));
    let dr = ned_difference(&x.pva.pos, &r_imu);
    let dv = (v - x.pva.vel_n).norm();
    x.pva.pos = r_imu;
    x.pva.vel_n = v;
    let lever = l.norm() * att_std.min(1.0);
    let comps: [(usize, f64); 6] = std::array::from_fn(|k| {
        if k < 3 {
            (o.pos + k, fix.pos_std_m[k].powi(2) + lever * lever)
        } else {
            (o.vel + k - 3, v_std[k - 3].powi(2) + (w.norm() * lever).powi(2))
        }
    });
    filter.reset_components(&comps);
    (dr.x.hypot(dr.y), dv)
}

/// σ of the heading (the down component of the attitude error, rad).
fn yaw_sigma(filter: &Filter<InsState, InsProcess>, o: Offsets) -> f64 {
    filter.covariance().matrix()[(o.att + 2, o.att + 2)].max(0.0).sqrt()
}

/// The antenna velocity at `fix`, its σ and whether it is the fix's own: the fix's velocity,
/// else the difference with the previous fix (at most 2 s before).
fn fix_velocity(fix: &GnssFix, prev: Option<&GnssFix>) -> Option<(Vector3<f64>, Vector3<f64>, bool)> {
    if let Some(v) = fix.vel_n {
        let s = fix.vel_std_mps.unwrap_or(Vector3::repeat(DEFAULT_VEL_STD_MPS));
        return Some((v, s, true));
    }
    let p = prev?;
    let dt = fix.t_s - p.t_s;
    if !(dt > 0.0 && dt <= 2.0) {
        return None;
    }
    let (v, s) = fix.velocity_since(p);
    Some((v, s, false))
}

//! The GNSS alone scored at the IMU point: the antenna lever arm removed from each fix
//! before [`super::evaluate_gnss`] compares it with the reference (which, like the solution,
//! is at the IMU).
//!
//! With the lever arm l^b (body FRD, m) and the attitude C_b^n at the fix time, the plug-ins'
//! measurement models (`gnss_position`: r_ant = r ⊕ C_b^n l^b; `gnss_velocity`:
//! v_ant = v + C_b^n (ω_nb^b × l^b)) are inverted:
//!
//! - r_imu = r_ant ⊕ (−C_b^n l^b), through the same retraction D_R⁻¹ ([`offset_ned`]);
//! - v_imu = v_ant − d(C_b^n l^b)/dt, since d(C_b^n l^b)/dt = C_b^n (ω_nb^b × l^b) for a
//!   constant l^b; the derivative is the central difference of the attitude over ±0.5 s.
//!
//! The attitude is the reference's when every reference epoch has one, otherwise the
//! solution's ([`AttitudeTrack`] recorded during the run). A fix with no attitude within
//! [`MAX_REFERENCE_GAP_S`] is not scored; a velocity without the attitude on both sides is
//! dropped.

use ins_models::earth::offset_ned;
use ins_models::rotation::euler_to_quaternion;
use ins_models::types::{GnssFix, ReferencePoint};
use nalgebra::{UnitQuaternion, Vector3};

use super::evaluator::{evaluate_gnss, MAX_REFERENCE_GAP_S};
use super::metrics::Metrics;

/// Half the interval of the central difference of the lever-arm vector (s).
const RATE_HALF_INTERVAL_S: f64 = 0.5;

/// The antenna lever arms of the GNSS plug-ins of a run (body FRD, m).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GnssLeverArms {
    /// Of the position fixes.
    pub position_m: Vector3<f64>,
    /// Of the velocity fixes.
    pub velocity_m: Vector3<f64>,
}

impl GnssLeverArms {
    /// True when both are zero (nothing to remove).
    pub fn is_zero(&self) -> bool {
        self.position_m == Vector3::zeros() && self.velocity_m == Vector3::zeros()
    }
}

/// The lever arms of a run's `gnss_position` and `gnss_velocity` plug-ins (the velocity's
/// taken from the position's when the run has no velocity plug-in).
pub fn lever_arms_of(plugins: &[Box<dyn measurements::InsMeasurement>]) -> GnssLeverArms {
    let of = |name: &str| {
        plugins.iter().find(|m| m.name() == name).and_then(|m| m.gnss_lever_arm_m()).map(Vector3::from)
    };
    let position_m = of("gnss_position").unwrap_or_default();
    GnssLeverArms { position_m, velocity_m: of("gnss_velocity").unwrap_or(position_m) }
}

/// A time series of attitudes C_b^n, interpolated by slerp.
#[derive(Debug, Clone, Default)]
pub struct AttitudeTrack {
    t_s: Vec<f64>,
    q_bn: Vec<UnitQuaternion<f64>>,
    min_interval_s: f64,
}

impl AttitudeTrack {
    /// An empty track keeping at most one attitude per `min_interval_s` (for recording the
    /// solution).
    pub fn recorder(min_interval_s: f64) -> Self {
        Self { min_interval_s, ..Self::default() }
    }

    /// The attitudes of `reference`, `None` unless every epoch has one.
    pub fn from_reference(reference: &[ReferencePoint]) -> Option<Self> {
        let mut track = Self::default();
        for r in reference {
            track.push(r.t_s, euler_to_quaternion(&r.rpy_rad?));
        }
        (!track.t_s.is_empty()).then_some(track)
    }

    /// Appends the attitude at `t_s` (later than the last; ignored if closer to it than the
    /// minimum interval).
    pub fn push(&mut self, t_s: f64, q_bn: UnitQuaternion<f64>) {
        if self.t_s.last().is_none_or(|last| t_s >= last + self.min_interval_s && t_s > *last) {
            self.t_s.push(t_s);
            self.q_bn.push(q_bn);
        }
    }

    /// The attitude at `t_s`, `None` outside the track or inside a gap longer than
    /// [`MAX_REFERENCE_GAP_S`].
    pub fn at(&self, t_s: f64) -> Option<UnitQuaternion<f64>> {
        let i = self.t_s.partition_point(|t| *t < t_s);
        let (t1, q1) = (*self.t_s.get(i)?, self.q_bn.get(i)?);
        if t1 == t_s {
            return Some(*q1);
        }
        let j = i.checked_sub(1)?;
        let (t0, q0) = (self.t_s[j], self.q_bn[j]);
        let dt = t1 - t0;
        if dt > MAX_REFERENCE_GAP_S {
            return None;
        }
        Some(q0.slerp(q1, (t_s - t0) / dt))
    }
}

/// The fixes moved from the antenna to the IMU point (see the module documentation).
pub fn fixes_at_imu(fixes: &[GnssFix], arms: &GnssLeverArms, attitude: &AttitudeTrack) -> Vec<GnssFix> {
    fixes
        .iter()
        .filter_map(|f| {
            let q = attitude.at(f.t_s)?;
            let mut out = *f;
            out.pos = offset_ned(&f.pos, &-(q * arms.position_m));
            out.vel_n = f.vel_n.and_then(|v| {
                let h = RATE_HALF_INTERVAL_S;
                let (a, b) = (attitude.at(f.t_s - h)?, attitude.at(f.t_s + h)?);
                Some(v - (b * arms.velocity_m - a * arms.velocity_m) / (2.0 * h))
            });
            if out.vel_n.is_none() {
                out.vel_std_mps = None;
            }
            Some(out)
        })
        .collect()
}

/// Scores the GNSS alone at the IMU point: the lever arms removed with the reference's
/// attitude, or with `solution`'s when the reference has none (no removal when the arms are
/// zero or there is no attitude at all).
pub fn evaluate_gnss_at_imu(
    fixes: &[GnssFix],
    reference: &[ReferencePoint],
    arms: &GnssLeverArms,
    solution: Option<&AttitudeTrack>,
) -> Metrics {
    if arms.is_zero() {
        return evaluate_gnss(fixes, reference);
    }
    let from_reference = AttitudeTrack::from_reference(reference);
    match from_reference.as_ref().or(solution) {
        Some(track) => evaluate_gnss(&fixes_at_imu(fixes, arms, track), reference),
        None => evaluate_gnss(fixes, reference),
    }
}

/// Whether a run must record its attitude for [`evaluate_gnss_at_imu`]: a reference without
/// attitude and a lever arm to remove.
pub fn needs_solution_attitude(reference: &[ReferencePoint], arms: &GnssLeverArms) -> bool {
    !reference.is_empty() && !arms.is_zero() && reference.iter().any(|r| r.rpy_rad.is_none())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ins_models::types::Geodetic;

    /// A vehicle turning at 0.2 rad/s about the vertical at a fixed point (the IMU), with an
    /// antenna 1.2 m ahead and 0.5 m up: the antenna moves on a circle at 0.24 m/s.
    #[test]
    fn gnss_alone_lever_arm_removed_in_position_and_velocity() {
        let imu = Geodetic::from_deg(44.0, -76.0, 80.0);
        let l = Vector3::new(1.2, 0.0, -0.5);
        let rate = 0.2;
        let mut reference = Vec::new();
        let mut fixes = Vec::new();
        for k in 0..60 {
            let t = 100.0 + f64::from(k) * 0.5;
            let yaw = rate * (t - 100.0);
            let q = euler_to_quaternion(&Vector3::new(0.0, 0.0, yaw));
            reference.push(ReferencePoint {
                t_s: t,
                pos: imu,
                vel_n: Some(Vector3::zeros()),
                rpy_rad: Some(Vector3::new(0.0, 0.0, yaw)),
            });
            // ω_nb^n × (C_b^n l): the antenna's velocity.
            let v_ant = Vector3::new(0.0, 0.0, rate).cross(&(q * l));
            if k % 2 == 0 {
                fixes.push(GnssFix {
                    t_s: t,
                    pos: offset_ned(&imu, &(q * l)),
                    pos_std_m: Vector3::repeat(0.02),
                    vel_n: Some(v_ant),
                    vel_std_mps: Some(Vector3::repeat(0.02)),
                    quality: None,
                });
            }
        }
        let arms = GnssLeverArms { position_m: l, velocity_m: l };
        let raw = evaluate_gnss(&fixes, &reference);
        let m = evaluate_gnss_at_imu(&fixes, &reference, &arms, None);
        assert!(raw.horizontal_rmse_m > 1.1, "antenna 1.2 m ahead: {}", raw.horizontal_rmse_m);
        assert!(m.horizontal_rmse_m < 1e-6 && m.vertical_rmse_m < 1e-6, "{m:?}");
        let v = m.vel_rmse_3d_mps.unwrap_or(f64::NAN);
        // Central difference over ±0.5 s of a 0.24 m/s rotation: error 0.24·(0.1)²/6 m/s.
        assert!(v < 1e-3, "velocity RMSE {v} m/s (raw {:?})", raw.vel_rmse_3d_mps);
        assert!(raw.vel_rmse_3d_mps.unwrap_or(0.0) > 0.2);
        assert_eq!(m.epochs, raw.epochs);

        // The solution's attitude when the reference has none.
        let no_att: Vec<ReferencePoint> =
            reference.iter().map(|r| ReferencePoint { rpy_rad: None, ..*r }).collect();
        assert!(needs_solution_attitude(&no_att, &arms));
        assert!(!needs_solution_attitude(&reference, &arms));
        let mut track = AttitudeTrack::recorder(0.05);
        for r in &reference {
            track.push(r.t_s, euler_to_quaternion(&r.rpy_rad.unwrap_or_default()));
            track.push(r.t_s + 0.01, UnitQuaternion::identity()); // too close: ignored
        }
        let s = evaluate_gnss_at_imu(&fixes, &no_att, &arms, Some(&track));
        assert!(s.horizontal_rmse_m < 1e-6, "{s:?}");
        let none = evaluate_gnss_at_imu(&fixes, &no_att, &arms, None);
        assert_eq!(none.horizontal_rmse_m, raw.horizontal_rmse_m);
    }
}

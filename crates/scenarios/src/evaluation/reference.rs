//! The one interpolator of a reference trajectory ([`reference_at`]), used by the GNSS-alone
//! scores, the outage scores and the initialisation from the reference.

use super::evaluator::MAX_REFERENCE_GAP_S;
use ins_models::rotation::wrap_pi;
use ins_models::types::{Geodetic, ReferencePoint};
use nalgebra::Vector3;

/// Two reference times closer than this (s) are the same epoch.
const SAME_EPOCH_S: f64 = 1e-9;

/// The reference at `t_s`, linearly interpolated between its two neighbours
/// x(t) = x₀ + λ (x₁ − x₀), λ = (t − t₀)/(t₁ − t₀): latitude and height as they are, the
/// longitude and the Euler angles on the shortest way round (the difference wrapped to
/// (−π, π], the result wrapped again), so that a trajectory crossing ±180° of longitude or a
/// yaw crossing ±180° interpolates between its neighbours, not the long way round. Velocity
/// and attitude only when both neighbours have them. `None` outside the reference, or
/// between two epochs more than [`MAX_REFERENCE_GAP_S`] apart (or not increasing).
pub fn reference_at(reference: &[ReferencePoint], t_s: f64) -> Option<ReferencePoint> {
    let i = reference.partition_point(|r| r.t_s < t_s);
    if let Some(r) = reference.get(i).filter(|r| (r.t_s - t_s).abs() < SAME_EPOCH_S) {
        return Some(*r);
    }
    let (a, b) = (reference.get(i.checked_sub(1)?)?, reference.get(i)?);
    let dt = b.t_s - a.t_s;
    if !(dt > 0.0 && dt <= MAX_REFERENCE_GAP_S) {
        return None;
    }
    let w = (t_s - a.t_s) / dt;
    let lerp = |x: f64, y: f64| x + w * (y - x);
    let ang = |x: f64, y: f64| wrap_pi(x + w * wrap_pi(y - x));
    Some(ReferencePoint {
        t_s,
        pos: Geodetic::new(
            lerp(a.pos.lat_rad, b.pos.lat_rad),
            ang(a.pos.lon_rad, b.pos.lon_rad),
            lerp(a.pos.h_m, b.pos.h_m),
        ),
        vel_n: a.vel_n.zip(b.vel_n).map(|(u, v)| u + (v - u) * w),
        rpy_rad: a
            .rpy_rad
            .zip(b.rpy_rad)
            .map(|(u, v)| Vector3::new(ang(u.x, v.x), ang(u.y, v.y), ang(u.z, v.z))),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ins_models::earth::ned_difference;

    fn point(t_s: f64, lon_deg: f64, yaw_deg: f64) -> ReferencePoint {
        ReferencePoint {
            t_s,
            pos: Geodetic::new(0.1, lon_deg.to_radians(), 10.0),
            vel_n: Some(Vector3::new(1.0, 0.0, 0.0)),
            rpy_rad: Some(Vector3::new(0.0, 0.0, yaw_deg.to_radians())),
        }
    }

    #[test]
    fn reference_interpolation_across_the_antimeridian_and_yaw_wrap() {
        // 0.002° of longitude (≈ 222 m) across +180°/−180°, yaw across ±180°.
        let r = [point(10.0, 179.999, 179.0), point(11.0, -179.999, -179.0)];
        let mid = reference_at(&r, 10.5).unwrap_or_else(|| panic!("inside the reference"));
        // Half-way: on the antimeridian, within a millimetre of both neighbours' midpoint.
        let d0 = ned_difference(&r[0].pos, &mid.pos).norm();
        let d1 = ned_difference(&r[1].pos, &mid.pos).norm();
        assert!((d0 - d1).abs() < 1e-3 && d0 < 120.0, "{d0} m, {d1} m");
        assert!((mid.pos.lon_rad.abs() - std::f64::consts::PI).abs() < 1e-9, "{}", mid.pos.lon_rad);
        let yaw = mid.rpy_rad.map(|a| a.z.to_degrees()).unwrap_or(0.0);
        assert!((yaw.abs() - 180.0).abs() < 1e-9, "{yaw}");
        // A quarter of the way: still within 0.25 of the step of the first point.
        let q = reference_at(&r, 10.25).unwrap_or_else(|| panic!("inside the reference"));
        let dq = ned_difference(&r[0].pos, &q.pos).norm();
        assert!((dq - 0.25 * (d0 + d1)).abs() < 1e-3, "{dq}");
        let yq = q.rpy_rad.map(|a| a.z.to_degrees()).unwrap_or(0.0);
        assert!((yq - 179.5).abs() < 1e-9, "{yq}");
        // Exact epochs, outside, gaps.
        assert_eq!(reference_at(&r, 11.0).map(|p| p.pos.lon_rad), Some(r[1].pos.lon_rad));
        assert!(reference_at(&r, 9.0).is_none() && reference_at(&r, 11.5).is_none());
        let gap = [point(10.0, 1.0, 0.0), point(12.5, 1.0, 0.0)];
        assert!(reference_at(&gap, 11.0).is_none());
    }
}

//! Exact IMU signals from an analytic trajectory on the rotating WGS84 Earth.
//!
//! Given position, velocity (NED) and attitude as smooth functions of time, this module
//! computes what an ideal strapdown IMU measures — the angular rate ω_ib^b and the specific
//! force f^b in the instantaneous body frame — and their integrals over an interval, the
//! increments (Δθ, Δv) that [`crate::mechanization::mechanize`] consumes. It serves the
//! mechanization tests and the trajectory simulator.
//!
//! Physics (Groves 2013 §2.5 and eq. 5.19–5.21; Savage 2007 ch. 4):
//! - Attitude: C_b^e(t) = C_n^e(φ, λ) C_b^n(t) and C_b^i(t) = C_e^i(t) C_b^e(t), with
//!   C_e^i(t) = R_z(ω_ie t). Hence ω_ib^b = C_e^b ω_ie^e + ω_eb^b, where ω_eb^b is obtained
//!   from the relative rotation C_{b(t+h)}^{b(t−h)} = C_e^b(t−h) C_b^e(t+h), by its rotation
//!   vector divided by 2h (a central difference, O(h²) accurate).
//! - Specific force: f^b = C_i^b (r̈^i − G^i). Resolving r̈^i in e,
//!   C_i^e r̈^i = r̈^e + 2 ω_ie^e × ṙ^e + ω_ie^e × (ω_ie^e × r^e) (Groves eq. 2.149 / 5.25), and
//!   choosing the gravitation G = g + ω_ie × (ω_ie × r) so that the gravity g (gravitation plus
//!   centrifugal) is exactly the normal gravity [0, 0, γ(φ, h)]^n used by the mechanization,
//!   the centrifugal terms cancel: f^b = C_e^b (r̈^e + 2 ω_ie^e × ṙ^e − g^e). A stationary
//!   trajectory therefore senses exactly −C_n^b g^n and C_n^b ω_ie^n.
//! - ṙ^e = C_n^e v^n comes from the trajectory's velocity (which must be the time derivative
//!   of its position), r̈^e from a central difference of ṙ^e. Differencing velocities (≈ 10 m/s)
//!   rather than ECEF positions (≈ 6.4e6 m) keeps the rounding error near 1e-11 m/s².
//!
//! The increments are Δθ = ∫ω_ib^b dt and Δv = ∫f^b dt over (t₀, t₁], the raw integrals an
//! ideal integrating IMU outputs (not rotation- or sculling-compensated), computed by
//! three-point Gauss–Legendre quadrature (exact for polynomials of degree 5) on each sub-step.

use crate::earth::{c_ne, ecef_to_geodetic, geodetic_to_ecef, gravity_n, WGS84_OMEGA_IE_RADPS};
use crate::rotation::{dcm_to_quaternion, euler_to_dcm, euler_to_quaternion, quaternion_to_rotvec};
use crate::types::{Geodetic, ImuIncrement, Pva};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Step h (s) of the central differences of the trajectory functions. With smooth vehicle
/// motion (rates ≲ 1 rad/s) the truncation error O(h²) and the rounding error O(ε/h) are both
/// around 1e-11 (rad/s, m/s²).
pub const FINITE_DIFFERENCE_STEP_S: f64 = 1e-4;

/// A trajectory known analytically: position, velocity NED and attitude as functions of time.
///
/// The functions must be smooth (at least three times differentiable) around every time they
/// are evaluated at, including ±[`FINITE_DIFFERENCE_STEP_S`] beyond the interval of interest,
/// and `vel_n` must be the time derivative of `pos` (v_N = (R_M + h) φ̇,
/// v_E = (R_N + h) cos φ λ̇, v_D = −ḣ; Groves 2013 eq. 2.111).
pub trait Trajectory {
    /// Position, velocity NED and attitude q_b^n at time `t_s` (s).
    fn pva(&self, t_s: f64) -> Pva;
}

/// What an ideal IMU senses at one instant, in the body frame (FRD).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuRates {
    /// Angular rate of the body relative to inertial space, ω_ib^b (rad/s).
    pub omega_ib_b_radps: Vector3<f64>,
    /// Specific force f^b = C_i^b (r̈^i − G^i) (m/s²).
    pub f_b_mps2: Vector3<f64>,
}

/// C_b^e = C_n^e C_b^n of a trajectory sample (Groves 2013 eq. 2.15).
fn c_be(p: &Pva) -> Matrix3<f64> {
    c_ne(p.pos.lat_rad, p.pos.lon_rad) * p.q_bn.to_rotation_matrix().into_inner()
}

/// Angular rate ω_ib^b and specific force f^b of `traj` at `t_s` (see the module
/// documentation for the equations; Groves 2013 eq. 2.56, 5.25):
/// ω_ib^b = C_e^b ω_ie^e + rotvec(C_e^b(t−h) C_b^e(t+h)) / (2h),
/// f^b = C_e^b (d/dt(C_n^e v^n) + 2 ω_ie^e × C_n^e v^n − C_n^e g^n).
///
/// ```
/// use nalgebra::Vector3;
/// use ins_models::kinematics::{rates, Stationary};
/// use ins_models::{earth, Geodetic};
/// let traj = Stationary { pos: Geodetic::from_deg(45.0, 7.0, 100.0), rpy_rad: Vector3::zeros() };
/// let r = rates(&traj, 0.0);
/// let g = earth::gravity(traj.pos.lat_rad, traj.pos.h_m);
/// assert!((r.f_b_mps2 - Vector3::new(0.0, 0.0, -g)).norm() < 1e-12);
/// assert!((r.omega_ib_b_radps - earth::omega_ie_n(traj.pos.lat_rad)).norm() < 1e-17);
/// ```
pub fn rates<T: Trajectory + ?Sized>(traj: &T, t_s: f64) -> ImuRates {
    let h = FINITE_DIFFERENCE_STEP_S;
    let (before, now, after) = (traj.pva(t_s - h), traj.pva(t_s), traj.pva(t_s + h));
    let c_be_now = c_be(&now);
    let c_eb_now = c_be_now.transpose();
    let omega_ie_e = Vector3::new(0.0, 0.0, WGS84_OMEGA_IE_RADPS);

    // ω_eb^b from the rotation b(t−h) → b(t+h) relative to the Earth.
    let relative = c_be(&before).transpose() * c_be(&after);
    let omega_eb_b = quaternion_to_rotvec(&dcm_to_quaternion(&relative)) / (2.0 * h);
    let omega_ib_b = c_eb_now * omega_ie_e + omega_eb_b;

    // Kinematic acceleration relative to the Earth, resolved in e.
    let v_e = |p: &Pva| c_ne(p.pos.lat_rad, p.pos.lon_rad) * p.vel_n;
    let v_e_now = v_e(&now);
    let a_e = (v_e(&after) - v_e(&before)) / (2.0 * h);
    let g_e = c_ne(now.pos.lat_rad, now.pos.lon_rad) * gravity_n(&now.pos);
    let f_b = c_eb_now * (a_e + 2.0 * omega_ie_e.cross(&v_e_now) - g_e);
    ImuRates { omega_ib_b_radps: omega_ib_b, f_b_mps2: f_b }
}

/// The true increments over (t0, t1]: Δθ = ∫ω_ib^b dt and Δv = ∫f^b dt (the raw integrals an
/// ideal IMU outputs, in the instantaneous body frame), by integrating [`rates`] with
/// `substeps` sub-steps (at least one), each by three-point Gauss–Legendre quadrature
/// (nodes ±√(3/5), 0 and weights 5/9, 8/9, 5/9 on [−1, 1]; Abramowitz & Stegun 25.4.29).
/// The result has `t_s = t1_s` and `dt_s = t1_s − t0_s`.
///
/// ```
/// use nalgebra::Vector3;
/// use ins_models::kinematics::{exact_increment, Stationary};
/// use ins_models::{earth, Geodetic};
/// let traj = Stationary { pos: Geodetic::from_deg(-70.0, 0.0, 0.0), rpy_rad: Vector3::zeros() };
/// let inc = exact_increment(&traj, 0.0, 0.005, 1);
/// let w = earth::omega_ie_n(traj.pos.lat_rad) * 0.005;
/// assert!((inc.dtheta_rad - w).norm() < 1e-18);
/// assert!((inc.dvel_mps + earth::gravity_n(&traj.pos) * 0.005).norm() < 1e-14);
/// ```
pub fn exact_increment<T: Trajectory + ?Sized>(
    traj: &T,
    t0_s: f64,
    t1_s: f64,
    substeps: usize,
) -> ImuIncrement {
    const NODE: f64 = 0.774_596_669_241_483_4; // √(3/5)
    const WEIGHTS: [f64; 3] = [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0];
    let n = substeps.max(1);
    let step = (t1_s - t0_s) / n as f64;
    let mut dtheta = Vector3::zeros();
    let mut dvel = Vector3::zeros();
    for i in 0..n {
        let mid = t0_s + (i as f64 + 0.5) * step;
        let half = 0.5 * step;
        for (node, weight) in [-NODE, 0.0, NODE].iter().zip(WEIGHTS.iter()) {
            let r = rates(traj, mid + node * half);
            dtheta += r.omega_ib_b_radps * (weight * half);
            dvel += r.f_b_mps2 * (weight * half);
        }
    }
    ImuIncrement { t_s: t1_s, dt_s: t1_s - t0_s, dtheta_rad: dtheta, dvel_mps: dvel }
}

/// A vehicle at rest on the Earth (rotating with it) with a fixed attitude.
///
/// Its IMU senses exactly ω_ib^b = C_n^b ω_ie^n and f^b = −C_n^b g^n (paper eq. 12, the
/// basis of the static coarse alignment).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stationary {
    /// Position.
    pub pos: Geodetic,
    /// Attitude `[roll, pitch, yaw]` (rad), ZYX.
    pub rpy_rad: Vector3<f64>,
}

impl Trajectory for Stationary {
    fn pva(&self, _t_s: f64) -> Pva {
        Pva { pos: self.pos, vel_n: Vector3::zeros(), q_bn: euler_to_quaternion(&self.rpy_rad) }
    }
}

/// A constant-speed turn on a circle (a straight line when the yaw rate is zero), on the
/// horizontal tangent plane at `start`.
///
/// With τ = t − `t0_s`, heading ψ(τ) = `initial_yaw_rad` + `yaw_rate_radps`·τ and speed V,
/// the motion is a rigid planar motion in the Earth-fixed local tangent frame n₀ (NED at
/// `start`, fixed to the Earth):
/// - velocity v^{n₀} = V [cos ψ, sin ψ, 0];
/// - position p^{n₀} = ∫v = V τ sinc(ψ̇τ/2) [cos(ψ₀ + ψ̇τ/2), sin(ψ₀ + ψ̇τ/2), 0]
///   (= (V/ψ̇)[sin ψ − sin ψ₀, cos ψ₀ − cos ψ, 0]; radius V/|ψ̇|), mapped to geodetic
///   exactly via r^e = r^e(start) + C_{n₀}^e p^{n₀};
/// - attitude C_b^{n₀} = R_z(ψ) R_y(`pitch_rad`) R_x(`roll_rad`), i.e. the body keeps a
///   constant roll and pitch relative to the turning vehicle (zero for a level vehicle; a
///   non-zero value models a tilted IMU mount and spreads the yaw rate over all gyro axes).
///
/// Position, velocity and attitude are then resolved in the local NED frame n(t):
/// v^n = C_e^n C_{n₀}^e v^{n₀}, C_b^n = C_e^n C_{n₀}^e C_b^{n₀}. The tangent plane departs
/// from the ellipsoid by d²/(2R) (≈ 3 mm at d = 200 m), and n differs from n₀ by ≈ d/R, so
/// "level" and "heading" hold in n₀ exactly and in n to ≈ 3e-5 rad at 200 m.
///
/// ```
/// use ins_models::kinematics::{ConstantTurn, Trajectory};
/// use ins_models::{earth, Geodetic};
/// // 10 m/s at 0.1 rad/s: a circle of radius 100 m, back at the start after 2π/0.1 s.
/// let turn = ConstantTurn::level(Geodetic::from_deg(44.2, -76.5, 80.0), 10.0, 0.1, 0.0);
/// let back = turn.pva(2.0 * std::f64::consts::PI / 0.1);
/// assert!(earth::ned_difference(&turn.start, &back.pos).norm() < 1e-6);
/// assert!((back.vel_n.norm() - 10.0).abs() < 1e-9);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstantTurn {
    /// Position at τ = 0.
    pub start: Geodetic,
    /// Time (s) at which the vehicle is at `start` with heading `initial_yaw_rad`.
    pub t0_s: f64,
    /// Ground speed V (m/s), along the heading.
    pub speed_mps: f64,
    /// Turn rate ψ̇ (rad/s), positive clockwise seen from above (towards the right).
    pub yaw_rate_radps: f64,
    /// Heading ψ₀ at τ = 0 (rad), from north towards east.
    pub initial_yaw_rad: f64,
    /// Constant roll of the body relative to the level turning frame (rad).
    pub roll_rad: f64,
    /// Constant pitch of the body relative to the level turning frame (rad).
    pub pitch_rad: f64,
}

impl ConstantTurn {
    /// A level turn (zero roll and pitch) starting at `t0_s = 0`.
    pub fn level(start: Geodetic, speed_mps: f64, yaw_rate_radps: f64, initial_yaw_rad: f64) -> Self {
        Self { start, t0_s: 0.0, speed_mps, yaw_rate_radps, initial_yaw_rad, roll_rad: 0.0, pitch_rad: 0.0 }
    }

    /// Heading ψ(t) in the tangent frame n₀ (rad, not wrapped).
    pub fn yaw_rad(&self, t_s: f64) -> f64 {
        self.initial_yaw_rad + self.yaw_rate_radps * (t_s - self.t0_s)
    }

    /// Position in the tangent frame n₀, NED metres from `start`.
    pub fn position_tangent_m(&self, t_s: f64) -> Vector3<f64> {
        let tau = t_s - self.t0_s;
        let half = 0.5 * self.yaw_rate_radps * tau;
        let chord = self.speed_mps * tau * sinc(half);
        let course = self.initial_yaw_rad + half;
        Vector3::new(chord * course.cos(), chord * course.sin(), 0.0)
    }
}

/// sin(x)/x, with its Taylor series near zero.
fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        let x2 = x * x;
        1.0 - x2 / 6.0 + x2 * x2 / 120.0
    } else {
        x.sin() / x
    }
}

impl Trajectory for ConstantTurn {
    fn pva(&self, t_s: f64) -> Pva {
        let yaw = self.yaw_rad(t_s);
        let c_n0e = c_ne(self.start.lat_rad, self.start.lon_rad);
        let r_e = geodetic_to_ecef(&self.start) + c_n0e * self.position_tangent_m(t_s);
        let pos = ecef_to_geodetic(&r_e);
        let c_en = c_ne(pos.lat_rad, pos.lon_rad).transpose();
        let c_n0n = c_en * c_n0e;
        let v_n0 = Vector3::new(yaw.cos(), yaw.sin(), 0.0) * self.speed_mps;
        let c_bn0 = euler_to_dcm(&Vector3::new(self.roll_rad, self.pitch_rad, yaw));
        let q_bn: UnitQuaternion<f64> = dcm_to_quaternion(&(c_n0n * c_bn0));
        Pva { pos, vel_n: c_n0n * v_n0, q_bn }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::earth::{gravity, ned_difference, offset_ned, omega_ie_n, radii};
    use crate::rotation::quaternion_to_euler;
    use approx::assert_relative_eq;

    #[test]
    fn stationary_rates_are_gravity_and_earth_rate() {
        for &(lat, rpy) in &[
            (44.0, Vector3::new(0.0, 0.0, 0.0)),
            (0.0, Vector3::new(0.3, -0.4, 2.0)),
            (-70.0, Vector3::new(-2.5, 1.2, -0.7)),
        ] {
            let traj = Stationary { pos: Geodetic::from_deg(lat, 12.0, 250.0), rpy_rad: rpy };
            let c_nb = euler_to_dcm(&rpy).transpose();
            let r = rates(&traj, 3.0);
            assert_relative_eq!(r.omega_ib_b_radps, c_nb * omega_ie_n(traj.pos.lat_rad), epsilon = 1e-18);
            assert_relative_eq!(r.f_b_mps2, -c_nb * gravity_n(&traj.pos), epsilon = 1e-14);
            let inc = exact_increment(&traj, 1.0, 1.005, 2);
            assert_relative_eq!(inc.dt_s, 0.005, epsilon = 1e-15);
            assert_relative_eq!(inc.dtheta_rad, c_nb * omega_ie_n(traj.pos.lat_rad) * 0.005, epsilon = 1e-19);
            assert_relative_eq!(inc.dvel_mps, -c_nb * gravity_n(&traj.pos) * 0.005, epsilon = 1e-14);
        }
    }

    #[test]
    fn constant_turn_is_consistent() {
        let traj = ConstantTurn {
            start: Geodetic::from_deg(44.0, -76.0, 80.0),
            t0_s: 10.0,
            speed_mps: 10.0,
            yaw_rate_radps: 0.1,
            initial_yaw_rad: 0.5,
            roll_rad: 0.0,
            pitch_rad: 0.0,
        };
        // Starts at `start`, with the initial heading and speed.
        let p = traj.pva(10.0);
        assert_relative_eq!(ned_difference(&traj.start, &p.pos), Vector3::zeros(), epsilon = 1e-8);
        assert_relative_eq!(
            p.vel_n,
            Vector3::new(10.0 * 0.5f64.cos(), 10.0 * 0.5f64.sin(), 0.0),
            epsilon = 1e-12
        );
        assert_relative_eq!(quaternion_to_euler(&p.q_bn), Vector3::new(0.0, 0.0, 0.5), epsilon = 1e-12);
        // The geodetic position maps back exactly onto the tangent plane.
        let c_en0 = c_ne(traj.start.lat_rad, traj.start.lon_rad).transpose();
        let tangent = |t: f64| c_en0 * (geodetic_to_ecef(&traj.pva(t).pos) - geodetic_to_ecef(&traj.start));
        for &t in &[10.0, 17.5, 50.0, 200.0] {
            assert_relative_eq!(tangent(t), traj.position_tangent_m(t), epsilon = 1e-6);
        }
        // Half a turn later (π/0.1 s): on the opposite side of the circle, 2 R = 200 m away,
        // perpendicular to the initial heading (to the right), heading reversed.
        let t_half = 10.0 + std::f64::consts::PI / 0.1;
        let right = Vector3::new(-(0.5f64.sin()), 0.5f64.cos(), 0.0);
        assert_relative_eq!(tangent(t_half), 200.0 * right, epsilon = 1e-6);
        // The tangent plane lies above the ellipsoid by ≈ d²/(2R) ≈ 3.1 mm at 200 m.
        let p = traj.pva(t_half);
        let (rm, rn) = radii(traj.start.lat_rad);
        let bump = 200.0f64.powi(2) / (2.0 * (rm * rn).sqrt());
        assert_relative_eq!(p.pos.h_m - traj.start.h_m, bump, epsilon = 0.1e-3);
        let yaw = quaternion_to_euler(&p.q_bn).z;
        assert_relative_eq!(crate::rotation::wrap_pi(yaw - 0.5 - std::f64::consts::PI), 0.0, epsilon = 1e-4);
        // Velocity is the derivative of position.
        for &t in &[10.0, 23.0, 71.3] {
            let h = 1e-3;
            let before = traj.pva(t - h).pos;
            let after = traj.pva(t + h).pos;
            let v = ned_difference(&before, &after) / (2.0 * h);
            assert_relative_eq!(v, traj.pva(t).vel_n, epsilon = 1e-6);
        }
        // The first-order retraction offset_ned agrees over 5 m to its error ≈ d²/R ≈ 4 µm.
        let p = traj.pva(10.5);
        let approx = offset_ned(&traj.start, &traj.position_tangent_m(10.5));
        assert_relative_eq!(ned_difference(&approx, &p.pos), Vector3::zeros(), epsilon = 1e-5);
    }

    #[test]
    fn constant_turn_rates_match_closed_form() {
        let traj = ConstantTurn::level(Geodetic::from_deg(30.0, 100.0, 0.0), 10.0, 0.1, 0.0);
        // A level turn: the body turns at ψ̇ about its z axis relative to the Earth-fixed frame
        // n₀, so ω_ib^b = [0, 0, ψ̇] + C_n^b ω_ie^n (ω_eb = ω_{n₀b}: no transport-rate term);
        // the accelerometers sense the centripetal V ψ̇ to the right, Coriolis and −g:
        // f^b = C_e^b r̈^e + C_n^b (2 ω_ie^n × v^n − g^n) (Groves eq. 5.25).
        for &t in &[0.0, 5.0, 40.0] {
            let p = traj.pva(t);
            let c_nb = p.q_bn.to_rotation_matrix().into_inner().transpose();
            let w_expected = Vector3::new(0.0, 0.0, 0.1) + c_nb * omega_ie_n(p.pos.lat_rad);
            let r = rates(&traj, t);
            assert_relative_eq!(r.omega_ib_b_radps, w_expected, epsilon = 1e-10);
            let a_b = Vector3::new(0.0, 10.0 * 0.1, 0.0);
            let cor = c_nb * (2.0 * omega_ie_n(p.pos.lat_rad)).cross(&p.vel_n);
            let g = Vector3::new(0.0, 0.0, gravity(p.pos.lat_rad, p.pos.h_m));
            let f_expected = a_b + cor - c_nb * g;
            assert_relative_eq!(r.f_b_mps2, f_expected, epsilon = 1e-8);
        }
        // Increments integrate the rates: over 5 ms the gyro z increment is ≈ 0.1·dt + Earth.
        let inc = exact_increment(&traj, 2.0, 2.005, 1);
        let inc4 = exact_increment(&traj, 2.0, 2.005, 4);
        assert_relative_eq!(inc.dtheta_rad, inc4.dtheta_rad, epsilon = 1e-14);
        assert_relative_eq!(inc.dvel_mps, inc4.dvel_mps, epsilon = 1e-12);
        assert_relative_eq!(inc.dtheta_rad.z, 0.1 * 0.005, epsilon = 1e-6);
    }
}

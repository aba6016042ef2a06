//! In-motion alignment of a land vehicle: the attitude from the GNSS velocity and the
//! accelerometers while driving (no static period needed).
//!
//! Body axes FRD, navigation frame NED, Euler angles ZYX (roll φ, pitch θ, yaw ψ) as in
//! [`crate::rotation::euler_to_dcm`]. A land vehicle moves along its body x axis (no side slip,
//! no vertical body velocity: the non-holonomic constraints), so that its velocity is
//! `v^n = C_b^n (V, 0, 0)`:
//!
//! - heading = course over ground, `ψ = atan2(v_E, v_N)` (Groves 2013 §5.6.3, "heading from
//!   the trajectory");
//! - pitch = flight-path angle, `γ = atan2(−v_D, √(v_N² + v_E²))`;
//! - pitch again from the along-track specific force, levelling with the motion term removed:
//!   `f_x = V̇ + g sin θ` (the x row of `f^b = a^b − C_n^b g^n`, `a^b = (V̇, V ψ̇, 0)` for a
//!   vehicle that moves along its x axis; Groves 2013 eq. 5.101 is the static case `a = 0`), so
//!   `θ_f = asin((f_x − V̇)/g)`, with `V̇` the rate of the GNSS speed;
//!   the two pitches are fused by their inverse variances, the σ widened by their disagreement
//!   when they disagree beyond it;
//! - roll from levelling with the centripetal term: the y row, `f_y = V ψ̇ − g sin φ cos θ`,
//!   with `ψ̇ ≈ ω_z / cos θ` from the gyro, so `φ = asin((V ψ̇ − f_y)/(g cos θ))`.
//!
//! The σ are first-order propagations of the input σ (GNSS velocity and speed-rate σ, the
//! accelerometer and gyro bias σ, the standard error of the mean specific force) plus the
//! model terms below, which stand for what the land-vehicle model leaves out (side slip and the
//! IMU-to-vehicle mounting in heading and pitch, the body's roll on its suspension in turns).
//! The Coriolis and transport-rate terms of `a^n` (< 5e-3 m/s² below 30 m/s, < 0.03°) are
//! neglected.
//!
//! References: Groves, P. D. (2013). *Principles of GNSS, Inertial, and Multisensor Integrated
//! Navigation Systems*, 2nd ed., §5.6 (alignment; levelling eq. 5.101; heading from the
//! trajectory §5.6.3); Shin, E.-H. (2005), PhD thesis, University of Calgary, §4.1.

use crate::units::DEG;
use nalgebra::Vector3;

/// Difference between the course over ground and the vehicle's heading (side slip, yaw
/// mounting) assumed by the heading's σ (rad): 0.5°.
pub const COURSE_HEADING_STD_RAD: f64 = 0.5 * DEG;

/// Difference between the flight-path angle and the IMU's pitch (pitch mounting, suspension
/// pitch) assumed by the σ of the velocity pitch (rad): 0.5°.
pub const PATH_PITCH_STD_RAD: f64 = 0.5 * DEG;

/// Floor of the roll σ (rad): 0.2° of unmodelled body roll even when driving straight.
pub const ROLL_FLOOR_STD_RAD: f64 = 0.2 * DEG;

/// Body roll on the suspension per g of lateral acceleration assumed by the roll σ (rad/g): 5°.
pub const SUSPENSION_ROLL_RAD_PER_G: f64 = 5.0 * DEG;

/// What [`align_in_motion`] needs, at one epoch of steady driving.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InMotionInput {
    /// Velocity of the IMU, NED (m/s).
    pub vel_n_mps: Vector3<f64>,
    /// Its 1σ per axis (m/s).
    pub vel_std_mps: Vector3<f64>,
    /// Rate of the speed |v| over the window of the specific force (m/s²).
    pub speed_rate_mps2: f64,
    /// Its 1σ (m/s²).
    pub speed_rate_std_mps2: f64,
    /// Mean specific force over the window, body FRD (m/s²).
    pub mean_f_b_mps2: Vector3<f64>,
    /// Mean angular rate over the window, body FRD (rad/s).
    pub mean_w_b_radps: Vector3<f64>,
    /// Standard error of the mean specific force per axis (m/s²).
    pub mean_f_std_mps2: f64,
    /// Gravity magnitude (m/s²).
    pub gravity_mps2: f64,
    /// Accelerometer bias σ (m/s²).
    pub accel_bias_std_mps2: f64,
    /// Gyro bias σ (rad/s).
    pub gyro_bias_std_radps: f64,
}

/// Result of [`align_in_motion`]: the attitude and its 1σ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InMotionAlignment {
    /// Roll φ (rad).
    pub roll_rad: f64,
    /// Pitch θ (rad), the fusion of the two below.
    pub pitch_rad: f64,
    /// Yaw ψ (rad, (−π, π]).
    pub yaw_rad: f64,
    /// 1σ of roll, pitch, yaw (rad).
    pub std_rpy_rad: Vector3<f64>,
    /// The flight-path angle γ (rad).
    pub pitch_from_velocity_rad: f64,
    /// The pitch from the along-track specific force θ_f (rad).
    pub pitch_from_accel_rad: f64,
}

/// The heading of a land vehicle from its velocity `v` (NED, m/s, 1σ `s` per axis): the course
/// over ground ψ = atan2(v_E, v_N) (Groves 2013 §5.6.3) and its 1σ, first order,
/// σ_ψ² = ((σ_N sin ψ)² + (σ_E cos ψ)²)/V² + [`COURSE_HEADING_STD_RAD`]² (∂ψ/∂v_N = −v_E/V²,
/// ∂ψ/∂v_E = v_N/V², V the horizontal speed; infinite at V = 0).
pub fn heading_from_course(v: &Vector3<f64>, s: &Vector3<f64>) -> (f64, f64) {
    let vh = v.x.hypot(v.y);
    let yaw = v.y.atan2(v.x);
    let (sy, cy) = yaw.sin_cos();
    let var = ((s.x * sy).powi(2) + (s.y * cy).powi(2)) / (vh * vh) + COURSE_HEADING_STD_RAD.powi(2);
    (yaw, if vh > 0.0 { var.sqrt() } else { f64::INFINITY })
}

/// In-motion alignment of a land vehicle (module documentation for the equations).
///
/// Errors: a non-finite input, a horizontal speed below `min_speed_mps`, or a specific force
/// that no attitude explains (|(f_x − V̇)/g| > 1).
///
/// ```
/// use ins_models::in_motion_alignment::{align_in_motion, InMotionInput};
/// use nalgebra::Vector3;
/// let g = 9.79;
/// // Driving north-east at 10 m/s, level, accelerating at 0.5 m/s², straight.
/// let yaw = 45f64.to_radians();
/// let a = align_in_motion(&InMotionInput {
///     vel_n_mps: Vector3::new(10.0 * yaw.cos(), 10.0 * yaw.sin(), 0.0),
///     vel_std_mps: Vector3::repeat(0.1),
///     speed_rate_mps2: 0.5,
///     speed_rate_std_mps2: 0.05,
///     mean_f_b_mps2: Vector3::new(0.5, 0.0, -g),
///     mean_w_b_radps: Vector3::zeros(),
///     mean_f_std_mps2: 0.001,
///     gravity_mps2: g,
///     accel_bias_std_mps2: 0.01,
///     gyro_bias_std_radps: 1e-4,
/// }, 2.0).unwrap();
/// assert!((a.yaw_rad - yaw).abs() < 1e-12 && a.roll_rad.abs() < 1e-12 && a.pitch_rad.abs() < 1e-12);
/// assert!(a.std_rpy_rad.z > 0.5f64.to_radians() && a.std_rpy_rad.z < 1.0f64.to_radians());
/// ```
pub fn align_in_motion(i: &InMotionInput, min_speed_mps: f64) -> Result<InMotionAlignment, String> {
    let finite = i.vel_n_mps.iter().chain(i.vel_std_mps.iter()).all(|v| v.is_finite())
        && i.mean_f_b_mps2.iter().chain(i.mean_w_b_radps.iter()).all(|v| v.is_finite())
        && [
            i.speed_rate_mps2,
            i.speed_rate_std_mps2,
            i.mean_f_std_mps2,
            i.gravity_mps2,
            i.accel_bias_std_mps2,
            i.gyro_bias_std_radps,
            min_speed_mps,
        ]
        .iter()
        .all(|v| v.is_finite());
    if !finite {
        return Err("in-motion alignment: an input is not finite".into());
    }
    let v = &i.vel_n_mps;
    let vh = v.x.hypot(v.y);
    if vh < min_speed_mps || vh == 0.0 {
        return Err(format!("in-motion alignment: horizontal speed {vh:.3} m/s below {min_speed_mps} m/s"));
    }
    let g = i.gravity_mps2;
    let s = &i.vel_std_mps;
    let (yaw, std_yaw) = heading_from_course(v, s);
    let var_yaw = std_yaw * std_yaw;
    let (sy, cy) = yaw.sin_cos();
    // Flight-path angle: ∂γ/∂v_D = −V_h/|v|², ∂γ/∂V_h = v_D/|v|² (|v|² = V_h² + v_D²).
    let gamma = (-v.z).atan2(vh);
    let v2 = vh * vh + v.z * v.z;
    let s_vh2 = (s.x * cy).powi(2) + (s.y * sy).powi(2);
    let var_gamma = (vh * vh * s.z * s.z + v.z * v.z * s_vh2) / (v2 * v2) + PATH_PITCH_STD_RAD.powi(2);
    // Pitch from the along-track specific force.
    let sin_tf = (i.mean_f_b_mps2.x - i.speed_rate_mps2) / g;
    if sin_tf.abs() > 1.0 {
        return Err(format!(
            "in-motion alignment: f_x − V̇ = {:.3} m/s² exceeds g (not a land vehicle moving along its x axis?)",
            i.mean_f_b_mps2.x - i.speed_rate_mps2
        ));
    }
    let theta_f = sin_tf.asin();
    let var_theta_f =
        (i.speed_rate_std_mps2.powi(2) + i.accel_bias_std_mps2.powi(2) + i.mean_f_std_mps2.powi(2))
            / (g * theta_f.cos()).powi(2);
    let w = 1.0 / var_gamma + 1.0 / var_theta_f;
    let pitch = (gamma / var_gamma + theta_f / var_theta_f) / w;
    // Widen by the disagreement of the two (Birge ratio, one degree of freedom).
    let birge = ((gamma - theta_f).powi(2) / (var_gamma + var_theta_f)).max(1.0);
    let var_pitch = birge / w;
    // Roll: levelling with the centripetal term.
    let cp = pitch.cos();
    let speed = v2.sqrt();
    let yaw_rate = i.mean_w_b_radps.z / cp;
    let a_lat = speed * yaw_rate;
    let sin_roll = ((a_lat - i.mean_f_b_mps2.y) / (g * cp)).clamp(-1.0, 1.0);
    let roll = sin_roll.asin();
    let s_speed = s.norm() / 3f64.sqrt();
    let var_roll = (i.accel_bias_std_mps2.powi(2)
        + (speed * i.gyro_bias_std_radps / cp).powi(2)
        + (yaw_rate * s_speed).powi(2)
        + i.mean_f_std_mps2.powi(2))
        / (g * cp * roll.cos()).powi(2)
        + ROLL_FLOOR_STD_RAD.powi(2)
        + (SUSPENSION_ROLL_RAD_PER_G * a_lat / g).powi(2);
    Ok(InMotionAlignment {
        roll_rad: roll,
        pitch_rad: pitch,
        yaw_rad: yaw,
        std_rpy_rad: Vector3::new(var_roll.sqrt(), var_pitch.sqrt(), var_yaw.sqrt()),
        pitch_from_velocity_rad: gamma,
        pitch_from_accel_rad: theta_f,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::euler_to_dcm;

    fn input(rpy: Vector3<f64>, speed: f64, speed_rate: f64, yaw_rate: f64) -> InMotionInput {
        let g = 9.79;
        // Body velocity (V, 0, 0), a^b = (V̇, V ψ̇, 0); f^b = a^b − C_n^b g^n.
        let c_bn = euler_to_dcm(&rpy);
        let vel = c_bn * Vector3::new(speed, 0.0, 0.0);
        let f =
            Vector3::new(speed_rate, speed * yaw_rate, 0.0) - c_bn.transpose() * Vector3::new(0.0, 0.0, g);
        // ψ̇ = ω_z cos φ / cos θ + …: at ω_x = ω_y = 0, ω_z = ψ̇ cos θ / cos φ.
        let w = Vector3::new(0.0, 0.0, yaw_rate * rpy.y.cos() / rpy.x.cos());
        InMotionInput {
            vel_n_mps: vel,
            vel_std_mps: Vector3::repeat(0.05),
            speed_rate_mps2: speed_rate,
            speed_rate_std_mps2: 0.05,
            mean_f_b_mps2: f,
            mean_w_b_radps: w,
            mean_f_std_mps2: 1e-3,
            gravity_mps2: g,
            accel_bias_std_mps2: 0.01,
            gyro_bias_std_radps: 1e-4,
        }
    }

    #[test]
    fn exact_inputs_recover_the_attitude() {
        for (rpy_deg, speed, rate, yaw_rate) in [
            ([0.0, 0.0, 30.0], 5.0, 0.0, 0.0),
            ([0.0, 3.0, -120.0], 15.0, 1.0, 0.0),
            ([0.0, -4.0, 170.0], 30.0, -2.0, 0.0),
            ([0.0, 2.0, 60.0], 10.0, 0.3, 0.05),
        ] {
            let rpy = Vector3::from(rpy_deg).map(f64::to_radians);
            let a = align_in_motion(&input(rpy, speed, rate, yaw_rate), 1.0).unwrap();
            assert!((a.yaw_rad - rpy.z).abs() < 1e-9, "{rpy_deg:?} yaw {}", a.yaw_rad);
            assert!((a.pitch_rad - rpy.y).abs() < 1e-9, "{rpy_deg:?} pitch {}", a.pitch_rad);
            assert!((a.pitch_from_accel_rad - rpy.y).abs() < 1e-9);
            assert!(a.roll_rad.abs() < 1e-9, "{rpy_deg:?} roll {}", a.roll_rad);
        }
    }

    #[test]
    fn roll_with_the_centripetal_term() {
        // A banked turn: 2° of roll, 15 m/s, 0.1 rad/s (1.5 m/s² of centripetal acceleration).
        let rpy = Vector3::new(2f64.to_radians(), 1f64.to_radians(), 0.3);
        let a = align_in_motion(&input(rpy, 15.0, 0.0, 0.1), 1.0).unwrap();
        assert!((a.roll_rad - rpy.x).abs() < 1e-4, "roll {}", a.roll_rad.to_degrees());
        // The suspension term: 5°/g × 1.5/9.79 ≈ 0.77°, above the floor.
        assert!(a.std_rpy_rad.x > 0.7f64.to_radians() && a.std_rpy_rad.x < 1.0f64.to_radians());
        // Ignoring the centripetal term would be ≈ 8.7° wrong.
        let mut i = input(rpy, 15.0, 0.0, 0.1);
        i.mean_w_b_radps = Vector3::zeros();
        let b = align_in_motion(&i, 1.0).unwrap();
        assert!((b.roll_rad - rpy.x).abs() > 8f64.to_radians());
    }

    #[test]
    fn the_sigma_covers_noisy_inputs() {
        let mut rng = crate::rng::Rng::new(7, 0);
        let (mut z2, mut n) = (Vector3::zeros(), 0.0);
        for k in 0..400 {
            let rpy = Vector3::new(0.0, 0.02 * ((k % 5) as f64 - 2.0), -3.0 + 0.015 * k as f64);
            let speed = 3.0 + (k % 7) as f64 * 4.0;
            let mut i = input(rpy, speed, 0.2, 0.0);
            i.vel_std_mps = Vector3::new(0.2, 0.2, 0.4);
            i.vel_n_mps += rng.normal3(&i.vel_std_mps);
            i.speed_rate_mps2 += 0.05 * rng.normal();
            i.mean_f_b_mps2 += rng.vec3(0.01);
            let a = align_in_motion(&i, 1.0).unwrap();
            let e = Vector3::new(
                a.roll_rad - rpy.x,
                a.pitch_rad - rpy.y,
                crate::rotation::wrap_pi(a.yaw_rad - rpy.z),
            );
            z2 += e.component_div(&a.std_rpy_rad).map(|x| x * x);
            n += 1.0;
        }
        let rms = (z2 / n).map(f64::sqrt);
        // Consistent or conservative (the model terms are not drawn here), never optimistic.
        assert!(rms.iter().all(|r| *r < 1.1 && *r > 0.2), "normalised RMS {rms:?}");
    }

    #[test]
    fn refuses_slow_or_bad_input() {
        let i = input(Vector3::zeros(), 1.0, 0.0, 0.0);
        assert!(align_in_motion(&i, 2.0).unwrap_err().contains("below"));
        let mut j = input(Vector3::zeros(), 10.0, 0.0, 0.0);
        j.mean_f_b_mps2.x = 30.0;
        assert!(align_in_motion(&j, 2.0).unwrap_err().contains("exceeds g"));
        j.mean_f_b_mps2.x = f64::NAN;
        assert!(align_in_motion(&j, 2.0).unwrap_err().contains("not finite"));
    }
}

//! Initial alignment (SPEC §5): static coarse alignment by levelling and gyrocompassing, and
//! heading from the GNSS velocity once moving.
//!
//! Body axes are FRD, the navigation frame NED, Euler angles ZYX (roll φ, pitch θ, yaw ψ) as in
//! [`crate::rotation::euler_to_dcm`].
//!
//! At rest the accelerometers measure `f^b = −C_n^b g^n = g (sin θ, −sin φ cos θ, −cos φ cos θ)`
//! and the gyros `ω^b = C_n^b ω_ie^n`, with `ω_ie^n = Ω (cos L, 0, −sin L)`. Levelling solves
//! the first for roll and pitch; gyrocompassing rotates the second into the local level
//! ("heading-free") frame and reads the heading from its horizontal part
//! (Shin 2005 §4.1, eq. 4.3–4.7; Groves 2013 §5.6.2, eq. 5.101–5.103; paper eq. 12).
//!
//! Accuracy (Groves 2013 §5.6.2; Titterton & Weston 2004 §10.2): a horizontal accelerometer
//! bias `b_a` tilts the solution by `≈ b_a/g`; a horizontal gyro bias `b_g` turns the heading by
//! `≈ b_g/(Ω cos L)`. Gyrocompassing therefore needs `Ω cos L ≫ σ_bg`: with a tactical gyro
//! (≈ 1 deg/h = 4.8e-6 rad/s) at 45° latitude, `Ω cos L = 5.2e-5 rad/s`, i.e. ≈ 5° of heading
//! accuracy; a MEMS gyro (≳ 10 deg/h) cannot gyrocompass at all and the heading has to come
//! from the GNSS velocity ([`heading_from_velocity`]).
//!
//! References:
//! - Shin, E.-H. (2005). *Estimation techniques for low-cost inertial navigation*, PhD thesis,
//!   University of Calgary, §4.1 (coarse alignment).
//! - Groves, P. D. (2013). *Principles of GNSS, Inertial, and Multisensor Integrated Navigation
//!   Systems*, 2nd ed., §5.6.2 (self-alignment: levelling and gyrocompassing).

use crate::earth::{gravity, WGS84_OMEGA_IE_RADPS};
use crate::rotation::euler_to_dcm;
use crate::types::ImuIncrement;
use nalgebra::Vector3;

/// Gyrocompassing needs the horizontal Earth rate `Ω cos L` to exceed this many gyro bias
/// standard deviations (a ratio of 10 means a heading accuracy of ≈ 1/10 rad ≈ 5.7°).
pub const GYROCOMPASS_MIN_RATIO: f64 = 10.0;

/// Below this `cos L` (within ≈ 0.06° of a pole) gyrocompassing is refused even for a perfect
/// gyro: the horizontal Earth rate vanishes there and the heading is undefined.
const MIN_COS_LAT: f64 = 1e-3;

/// Levelling: roll and pitch (rad) from the mean specific force in body FRD over a static
/// window (Groves 2013 eq. 5.101; Shin 2005 eq. 4.4):
/// `roll = atan2(−f_y, −f_z)`, `pitch = atan2(f_x, √(f_y² + f_z²))`.
///
/// ```
/// use ins_models::alignment::level;
/// use nalgebra::Vector3;
/// // Nose up by 0.1 rad, no roll: f = g (sin θ, 0, −cos θ).
/// let (roll, pitch) = level(&Vector3::new(9.8 * 0.1f64.sin(), 0.0, -9.8 * 0.1f64.cos()));
/// assert!(roll.abs() < 1e-15 && (pitch - 0.1).abs() < 1e-15);
/// ```
pub fn level(mean_f_b: &Vector3<f64>) -> (f64, f64) {
    let roll = (-mean_f_b.y).atan2(-mean_f_b.z);
    let pitch = mean_f_b.x.atan2(mean_f_b.y.hypot(mean_f_b.z));
    (roll, pitch)
}

/// Gyrocompassing: yaw (rad, in (−π, π]) from the mean body angular rate over a static window,
/// given roll and pitch (Groves 2013 eq. 5.103; Shin 2005 eq. 4.6).
///
/// The rate is rotated to the local level frame, `ω^h = C_b^h ω^b` with
/// `C_b^h = R_y(θ) R_x(φ)` (the ZYX DCM with zero yaw); there `ω^h = Ω cos L (cos ψ, −sin ψ, ·)`,
/// so `yaw = atan2(−ω^h_y, ω^h_x)`.
///
/// Returns `None` (heading not observable) when any input is not finite, when
/// `gyro_bias_std_radps` is negative, or when the horizontal Earth rate is too weak against
/// the gyro bias: the test is `Ω cos L ≥ GYROCOMPASS_MIN_RATIO · σ_bg`
/// ([`GYROCOMPASS_MIN_RATIO`] = 10), which keeps the bias-induced heading error
/// `≈ σ_bg/(Ω cos L)` below ≈ 0.1 rad; and always within ≈ 0.06° of a pole
/// (`cos L < 1e-3`). It also refuses when the measured horizontal rate is
/// zero (nothing to read a direction from).
///
/// ```
/// use ins_models::alignment::gyrocompass;
/// use nalgebra::Vector3;
/// let lat = 45f64.to_radians();
/// let we = ins_models::earth::WGS84_OMEGA_IE_RADPS;
/// // Level, heading east (ψ = 90°): ω^b = C_n^b ω_ie^n = Ω (0, −cos L, −sin L).
/// let w = Vector3::new(0.0, -we * lat.cos(), -we * lat.sin());
/// let yaw = gyrocompass(&w, 0.0, 0.0, lat, 1e-6).unwrap();
/// assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
/// // A MEMS gyro (10 deg/h bias std) cannot gyrocompass.
/// assert!(gyrocompass(&w, 0.0, 0.0, lat, 10f64.to_radians() / 3600.0).is_none());
/// ```
pub fn gyrocompass(
    mean_w_b: &Vector3<f64>,
    roll: f64,
    pitch: f64,
    lat_rad: f64,
    gyro_bias_std_radps: f64,
) -> Option<f64> {
    let finite = mean_w_b.iter().all(|v| v.is_finite())
        && roll.is_finite()
        && pitch.is_finite()
        && lat_rad.is_finite()
        && gyro_bias_std_radps.is_finite();
    if !finite || gyro_bias_std_radps < 0.0 {
        return None;
    }
    let cos_lat = lat_rad.cos().abs();
    let horizontal = WGS84_OMEGA_IE_RADPS * cos_lat;
    if horizontal < GYROCOMPASS_MIN_RATIO * gyro_bias_std_radps || cos_lat < MIN_COS_LAT {
        return None;
    }
    let c_bh = euler_to_dcm(&Vector3::new(roll, pitch, 0.0));
    let w_h = c_bh * mean_w_b;
    if w_h.x == 0.0 && w_h.y == 0.0 {
        return None;
    }
    Some((-w_h.y).atan2(w_h.x))
}

/// Result and diagnostics of [`coarse_align`].
///
/// ```
/// use ins_models::alignment::coarse_align;
/// use ins_models::earth::{gravity, omega_ie_n};
/// use ins_models::rotation::euler_to_dcm;
/// use ins_models::ImuIncrement;
/// use nalgebra::Vector3;
///
/// let lat = 44.23f64.to_radians();
/// let rpy = Vector3::new(0.02, -0.01, 2.0);
/// let c_nb = euler_to_dcm(&rpy).transpose();
/// let g_n = Vector3::new(0.0, 0.0, gravity(lat, 0.0));
/// let dt = 0.1;
/// let samples: Vec<ImuIncrement> = (1..=100)
///     .map(|k| ImuIncrement {
///         t_s: k as f64 * dt,
///         dt_s: dt,
///         dtheta_rad: c_nb * omega_ie_n(lat) * dt,
///         dvel_mps: -(c_nb * g_n) * dt,
///     })
///     .collect();
/// let a = coarse_align(&samples, lat, 1e-6, 1e-3).unwrap();
/// assert!((a.roll_rad - 0.02).abs() < 1e-9 && (a.pitch_rad + 0.01).abs() < 1e-9);
/// assert!((a.yaw_rad.unwrap() - 2.0).abs() < 1e-9);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoarseAlignment {
    /// Roll φ (rad).
    pub roll_rad: f64,
    /// Pitch θ (rad).
    pub pitch_rad: f64,
    /// Yaw ψ (rad, (−π, π]) from gyrocompassing; `None` when the gyro is not good enough (see
    /// [`gyrocompass`]).
    pub yaw_rad: Option<f64>,
    /// Mean specific force over the window, body FRD (m/s²) = ΣΔv / ΣΔt.
    pub mean_f_b: Vector3<f64>,
    /// Mean angular rate over the window, body FRD (rad/s) = ΣΔθ / ΣΔt.
    pub mean_w_b: Vector3<f64>,
    /// `|mean f| − g` with the normal gravity at the latitude and zero height (m/s²); a
    /// static-window / accelerometer scale check (a 1 km height lowers g by ≈ 3e-3 m/s²).
    pub f_norm_error_mps2: f64,
    /// Number of samples used.
    pub samples: usize,
    /// Expected 1σ heading error (rad) when the heading is available:
    /// `√((σ_bg² + σ_ω̄²)/(Ω cos L)² + tan²L · σ_tilt²)`, with `σ_ω̄` the standard error of the
    /// mean horizontal rate from the sample scatter; the last term is the vertical Earth rate
    /// leaking into the horizontal through the tilt error.
    pub yaw_std_rad: Option<f64>,
    /// Expected 1σ roll/pitch error (rad): `√(σ_ba² + σ_f̄²)/g`, with `σ_f̄` the standard error of
    /// the mean horizontal specific force from the sample scatter.
    pub tilt_std_rad: f64,
}

/// Static coarse alignment over a window of raw increments (body FRD): time-weighted means of
/// `f` and `ω`, [`level`], then [`gyrocompass`]; with accuracy estimates from the given bias
/// standard deviations and the scatter of the samples (Shin 2005 §4.1; Groves 2013 §5.6.2).
///
/// The standard errors of the means assume white sample noise (`std/√N`); for filtered or
/// resampled data (correlated samples) they are optimistic, and the bias terms then dominate.
///
/// Errors: empty window; a sample with non-finite values or `dt ≤ 0`; non-finite or negative
/// bias std or latitude; a mean specific force more than 10 % of g away from g (not static,
/// or wrong units or axes).
pub fn coarse_align(
    samples: &[ImuIncrement],
    lat_rad: f64,
    gyro_bias_std_radps: f64,
    accel_bias_std_mps2: f64,
) -> Result<CoarseAlignment, String> {
    if samples.is_empty() {
        return Err("coarse alignment: no samples".into());
    }
    if !lat_rad.is_finite() {
        return Err(format!("coarse alignment: latitude {lat_rad} is not finite"));
    }
    for (name, v) in
        [("gyro_bias_std_radps", gyro_bias_std_radps), ("accel_bias_std_mps2", accel_bias_std_mps2)]
    {
        if !v.is_finite() || v < 0.0 {
            return Err(format!("coarse alignment: `{name}` must be finite and ≥ 0, got {v}"));
        }
    }
    let mut sum_dt = 0.0;
    let mut sum_dv = Vector3::zeros();
    let mut sum_dth = Vector3::zeros();
    for (i, s) in samples.iter().enumerate() {
        let ok = s.dt_s.is_finite()
            && s.dt_s > 0.0
            && s.dvel_mps.iter().all(|v| v.is_finite())
            && s.dtheta_rad.iter().all(|v| v.is_finite());
        if !ok {
            return Err(format!(
                "coarse alignment: sample {i} (t = {}) is invalid (dt ≤ 0 or non-finite)",
                s.t_s
            ));
        }
        sum_dt += s.dt_s;
        sum_dv += s.dvel_mps;
        sum_dth += s.dtheta_rad;
    }
    let mean_f_b = sum_dv / sum_dt;
    let mean_w_b = sum_dth / sum_dt;
    let g = gravity(lat_rad, 0.0);
    let f_norm_error_mps2 = mean_f_b.norm() - g;
    if f_norm_error_mps2.abs() > 0.1 * g {
        return Err(format!(
            "coarse alignment: |mean f| = {:.4} m/s² is not close to g = {g:.4} m/s² (not static, or wrong units/axes)",
            mean_f_b.norm()
        ));
    }
    let (roll, pitch) = level(&mean_f_b);
    let yaw = gyrocompass(&mean_w_b, roll, pitch, lat_rad, gyro_bias_std_radps);

    // Scatter of the samples in the level frame → standard errors of the means.
    let n = samples.len();
    let c_bh = euler_to_dcm(&Vector3::new(roll, pitch, 0.0));
    let (mut var_f_h, mut var_w_h) = (0.0, 0.0);
    for s in samples {
        let df = c_bh * (s.dvel_mps / s.dt_s - mean_f_b);
        let dw = c_bh * (s.dtheta_rad / s.dt_s - mean_w_b);
        // Mean of the two horizontal axes.
        var_f_h += 0.5 * (df.x * df.x + df.y * df.y);
        var_w_h += 0.5 * (dw.x * dw.x + dw.y * dw.y);
    }
    let dof = if n > 1 { (n - 1) as f64 } else { 1.0 };
    let se_f2 = if n > 1 { var_f_h / dof / n as f64 } else { 0.0 };
    let se_w2 = if n > 1 { var_w_h / dof / n as f64 } else { 0.0 };
    let tilt_std_rad = (accel_bias_std_mps2 * accel_bias_std_mps2 + se_f2).sqrt() / g;
    let horizontal = WGS84_OMEGA_IE_RADPS * lat_rad.cos().abs();
    let yaw_std_rad = yaw.map(|_| {
        let t = lat_rad.tan();
        ((gyro_bias_std_radps * gyro_bias_std_radps + se_w2) / (horizontal * horizontal)
            + t * t * tilt_std_rad * tilt_std_rad)
            .sqrt()
    });
    Ok(CoarseAlignment {
        roll_rad: roll,
        pitch_rad: pitch,
        yaw_rad: yaw,
        mean_f_b,
        mean_w_b,
        f_norm_error_mps2,
        samples: n,
        yaw_std_rad,
        tilt_std_rad,
    })
}

/// Heading (yaw, rad in (−π, π]) from the GNSS velocity in NED once moving:
/// `yaw = atan2(v_E, v_N)` (Groves 2013 §5.6.3, "heading from the trajectory"); `None` when
/// the horizontal speed is below `min_speed_mps` or a value is not finite. It is the course
/// over ground: equal to the vehicle heading only without side slip and when driving forward.
///
/// ```
/// use ins_models::alignment::heading_from_velocity;
/// use nalgebra::Vector3;
/// let yaw = heading_from_velocity(&Vector3::new(-5.0, 0.0, 0.1), 1.0).unwrap();
/// assert!((yaw - std::f64::consts::PI).abs() < 1e-15);
/// assert!(heading_from_velocity(&Vector3::new(0.3, 0.3, 0.0), 1.0).is_none());
/// ```
pub fn heading_from_velocity(vel_n: &Vector3<f64>, min_speed_mps: f64) -> Option<f64> {
    if !vel_n.x.is_finite() || !vel_n.y.is_finite() || !min_speed_mps.is_finite() {
        return None;
    }
    let speed = vel_n.x.hypot(vel_n.y);
    if speed < min_speed_mps || speed == 0.0 {
        return None;
    }
    Some(vel_n.y.atan2(vel_n.x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::earth::omega_ie_n;
    use crate::rotation::wrap_pi;

    use crate::rng::Rng;

    /// Exact static increments at attitude `rpy` and latitude `lat`, plus optional white noise.
    fn synth(
        rpy: Vector3<f64>,
        lat: f64,
        n: usize,
        dt: f64,
        noise: Option<(&mut Rng, f64, f64)>,
    ) -> Vec<ImuIncrement> {
        let c_nb = euler_to_dcm(&rpy).transpose();
        let w_b = c_nb * omega_ie_n(lat);
        let f_b = -(c_nb * Vector3::new(0.0, 0.0, gravity(lat, 0.0)));
        let mut out = Vec::with_capacity(n);
        let mut noise = noise;
        for k in 1..=n {
            let (ew, ef) = match noise.as_mut() {
                Some((rng, sw, sf)) => (rng.vec3(*sw), rng.vec3(*sf)),
                None => (Vector3::zeros(), Vector3::zeros()),
            };
            out.push(ImuIncrement {
                t_s: k as f64 * dt,
                dt_s: dt,
                dtheta_rad: (w_b + ew) * dt,
                dvel_mps: (f_b + ef) * dt,
            });
        }
        out
    }

    #[test]
    fn exact_static_data_recovers_the_attitude() {
        let deg = crate::units::DEG;
        for lat_deg in [-60.0, -30.0, 0.0, 20.0, 44.23, 70.0] {
            for rpy_deg in [
                [0.0, 0.0, 0.0],
                [1.5, -2.0, 45.0],
                [-10.0, 5.0, 179.0],
                [30.0, -40.0, -120.0],
                [-0.2, -0.3, -160.28],
                [170.0, 20.0, 10.0],
            ] {
                let rpy = Vector3::new(rpy_deg[0] * deg, rpy_deg[1] * deg, rpy_deg[2] * deg);
                let lat = lat_deg * deg;
                let a = coarse_align(&synth(rpy, lat, 50, 0.01, None), lat, 1e-7, 1e-4).expect("align");
                assert!((a.roll_rad - rpy.x).abs() < 1e-9, "{lat_deg} {rpy_deg:?} roll {}", a.roll_rad);
                assert!((a.pitch_rad - rpy.y).abs() < 1e-9, "{lat_deg} {rpy_deg:?} pitch {}", a.pitch_rad);
                let yaw = a.yaw_rad.expect("heading");
                assert!(wrap_pi(yaw - rpy.z).abs() < 1e-9, "{lat_deg} {rpy_deg:?} yaw {yaw}");
                assert!(a.f_norm_error_mps2.abs() < 1e-12);
                assert_eq!(a.samples, 50);
            }
        }
    }

    #[test]
    fn noisy_data_errors_match_the_returned_std() {
        let lat = 44.0f64.to_radians();
        let mut rng = Rng::new(0x1234_5678, 0);
        let (mut z_tilt, mut z_yaw, mut count) = (0.0, 0.0, 0.0);
        for trial in 0..200 {
            let rpy = Vector3::new(0.03, -0.02, -3.0 + 0.03 * trial as f64);
            // 2000 samples with 2e-4 rad/s and 5e-3 m/s² white noise, no bias.
            let samples = synth(rpy, lat, 2000, 0.01, Some((&mut rng, 2e-4, 5e-3)));
            let a = coarse_align(&samples, lat, 0.0, 0.0).expect("align");
            let ys = a.yaw_std_rad.expect("yaw std");
            let yaw = a.yaw_rad.expect("yaw");
            z_yaw += (wrap_pi(yaw - rpy.z) / ys).powi(2);
            z_tilt += ((a.roll_rad - rpy.x) / a.tilt_std_rad).powi(2)
                + ((a.pitch_rad - rpy.y) / a.tilt_std_rad).powi(2);
            count += 1.0;
        }
        let (rms_yaw, rms_tilt) = ((z_yaw / count).sqrt(), (z_tilt / (2.0 * count)).sqrt());
        println!("normalised RMS errors: yaw {rms_yaw:.3}, tilt {rms_tilt:.3}");
        assert!((0.8..1.25).contains(&rms_yaw), "yaw {rms_yaw}");
        assert!((0.8..1.25).contains(&rms_tilt), "tilt {rms_tilt}");
    }

    #[test]
    fn bias_std_enters_the_accuracy() {
        let lat = 45.0f64.to_radians();
        let s = synth(Vector3::new(0.0, 0.0, 1.0), lat, 10, 0.1, None);
        let sbg = 1.0f64.to_radians() / 3600.0; // 1 deg/h
        let a = coarse_align(&s, lat, sbg, 1e-3).expect("align");
        let expect_yaw = sbg / (WGS84_OMEGA_IE_RADPS * lat.cos());
        let ys = a.yaw_std_rad.expect("yaw std");
        // Bias term plus tan(L)·σ_tilt (1e-3/g ≈ 1e-4 rad).
        assert!((ys - expect_yaw).abs() < 2e-4 && ys >= expect_yaw, "{ys} {expect_yaw}");
        assert!((a.tilt_std_rad - 1e-3 / gravity(lat, 0.0)).abs() < 1e-12);
    }

    #[test]
    fn gyrocompass_refuses_near_the_pole_and_with_mems_gyros() {
        let tactical = 1.0f64.to_radians() / 3600.0; // 1 deg/h
        let mems = 10.0f64.to_radians() / 3600.0; // 10 deg/h
        for (lat_deg, bias, ok) in [
            (45.0, tactical, true),
            (0.0, tactical, true),
            (-44.0, tactical, true),
            (80.0, tactical, false),
            (89.9, tactical, false),
            (90.0, 0.0, false),
            (45.0, mems, false),
            (0.0, mems, false),
        ] {
            let lat = f64::to_radians(lat_deg);
            let s = synth(Vector3::new(0.01, 0.02, 0.5), lat, 20, 0.1, None);
            let a = coarse_align(&s, lat, bias, 1e-3).expect("align");
            assert_eq!(a.yaw_rad.is_some(), ok, "lat {lat_deg} bias {bias}");
            assert_eq!(a.yaw_std_rad.is_some(), ok);
        }
        let w = Vector3::new(1e-5, 2e-5, -3e-5);
        assert!(gyrocompass(&w, 0.0, 0.0, 0.7, -1.0).is_none());
        assert!(gyrocompass(&w, f64::NAN, 0.0, 0.7, 1e-7).is_none());
        assert!(gyrocompass(&Vector3::new(0.0, 0.0, -1e-5), 0.0, 0.0, 0.7, 1e-7).is_none());
    }

    #[test]
    fn coarse_align_rejects_bad_windows() {
        assert!(coarse_align(&[], 0.5, 1e-6, 1e-3).unwrap_err().contains("no samples"));
        let mut s = synth(Vector3::zeros(), 0.5, 10, 0.1, None);
        assert!(coarse_align(&s, 0.5, f64::NAN, 1e-3).unwrap_err().contains("gyro_bias_std_radps"));
        assert!(coarse_align(&s, 0.5, 1e-6, -1.0).unwrap_err().contains("accel_bias_std_mps2"));
        assert!(coarse_align(&s, f64::INFINITY, 1e-6, 1e-3).is_err());
        s[3].dt_s = 0.0;
        assert!(coarse_align(&s, 0.5, 1e-6, 1e-3).unwrap_err().contains("sample 3"));
        s[3].dt_s = 0.1;
        s[4].dvel_mps.x = f64::NAN;
        assert!(coarse_align(&s, 0.5, 1e-6, 1e-3).is_err());
        // Specific force in g-units instead of m/s².
        let g_units: Vec<_> = synth(Vector3::zeros(), 0.5, 10, 0.1, None)
            .iter()
            .map(|x| ImuIncrement { dvel_mps: x.dvel_mps / 9.8, ..*x })
            .collect();
        assert!(coarse_align(&g_units, 0.5, 1e-6, 1e-3).unwrap_err().contains("not close to g"));
    }

    #[test]
    fn heading_from_velocity_cases() {
        let pi = std::f64::consts::PI;
        for (v, yaw) in [
            (Vector3::new(3.0, 0.0, 0.0), 0.0),
            (Vector3::new(0.0, 3.0, 5.0), pi / 2.0),
            (Vector3::new(0.0, -3.0, 0.0), -pi / 2.0),
            (Vector3::new(-2.0, -2.0, 0.0), -0.75 * pi),
        ] {
            let y = heading_from_velocity(&v, 1.0).expect("moving");
            assert!((y - yaw).abs() < 1e-15, "{v:?}");
        }
        assert!(heading_from_velocity(&Vector3::new(0.5, 0.5, 3.0), 1.0).is_none());
        assert!(heading_from_velocity(&Vector3::zeros(), 0.0).is_none());
        assert!(heading_from_velocity(&Vector3::new(f64::NAN, 3.0, 0.0), 1.0).is_none());
    }

    /// Whitespace-separated floats per line, `#` comments skipped.
    fn read_table(path: &str) -> Vec<Vec<f64>> {
        let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        text.lines()
            .map(|l| l.split('#').next().unwrap_or("").trim())
            .filter(|l| !l.is_empty())
            .map(|l| l.split_whitespace().map(|v| v.parse::<f64>().expect("float")).collect())
            .collect()
    }

    #[test]
    fn kingston_static_start_alignment() {
        let Some(drive) = data_location::drive_for_test("kingston2008-navinst") else { return };
        let rows = read_table(&drive.join("imu_10hz.txt").display().to_string());
        let t0 = rows[0][0];
        // RFU → FRD: (x, y, z)_FRD = (y, x, −z)_RFU for both f and ω.
        let rfu_to_frd = |v: Vector3<f64>| Vector3::new(v.y, v.x, -v.z);
        // Source-script biases (SOURCE.md), RFU, subtracted in the second run.
        let b_w = Vector3::new(-40.84e-7, 12.3e-7, 2.06e-6);
        let b_f = Vector3::new(-70.88e-4, 40.80e-4, 61.00e-4);
        let lat = 44.23249074f64.to_radians();
        let (ref_roll, ref_pitch, ref_az) = (-0.2260f64, -0.3205f64, 199.7182f64);
        let mut results = Vec::new();
        for (label, sign) in [("raw", 0.0), ("bias-corrected", 1.0)] {
            let mut prev = t0 - 0.1;
            let samples: Vec<ImuIncrement> = rows
                .iter()
                .take_while(|r| r[0] < t0 + 500.0)
                .map(|r| {
                    let dt = r[0] - prev;
                    prev = r[0];
                    let w = rfu_to_frd(Vector3::new(r[1], r[2], r[3]) - sign * b_w);
                    let f = rfu_to_frd(Vector3::new(r[4], r[5], r[6]) - sign * b_f);
                    ImuIncrement { t_s: r[0], dt_s: dt, dtheta_rad: w * dt, dvel_mps: f * dt }
                })
                .collect();
            // HG1700-class: gyro bias ≈ 1 deg/h, accelerometer bias ≈ 1 mg.
            let a = coarse_align(
                &samples,
                lat,
                1.0f64.to_radians() / 3600.0,
                1e-3 * crate::units::STANDARD_GRAVITY_MPS2,
            )
            .expect("align");
            let yaw_deg = a.yaw_rad.expect("tactical gyro gyrocompasses").to_degrees();
            let d_yaw = wrap_pi((yaw_deg - ref_az).to_radians()).to_degrees();
            println!(
                "kingston {label}: n={} roll {:.4}° (ref {ref_roll}) pitch {:.4}° (ref {ref_pitch}) yaw {:.3}° \
                 (ref {ref_az}, err {d_yaw:.3}°, 1σ {:.2}°), tilt 1σ {:.4}°, |f|−g {:.4} m/s²",
                a.samples,
                a.roll_rad.to_degrees(),
                a.pitch_rad.to_degrees(),
                yaw_deg.rem_euclid(360.0),
                a.yaw_std_rad.unwrap_or(f64::NAN).to_degrees(),
                a.tilt_std_rad.to_degrees(),
                a.f_norm_error_mps2
            );
            results.push((a.roll_rad.to_degrees() - ref_roll, a.pitch_rad.to_degrees() - ref_pitch, d_yaw));
        }
        let (dr, dp, dy) = results[0];
        assert!(dr.abs() < 0.1 && dp.abs() < 0.1, "raw roll/pitch errors {dr} {dp}");
        assert!(dy.abs() < 5.0, "raw heading error {dy}");
    }
}

//! Rotation utilities: skew-symmetric matrices, Euler angles, direction cosine matrices (DCM),
//! quaternions, rotation vectors and named sensor-axis permutations.
//!
//! Conventions (SPEC §1): body frame b is forward-right-down (FRD), navigation frame n is
//! north-east-down (NED). Euler angles are `[roll, pitch, yaw]` (rad) in the aerospace ZYX
//! sequence, C_b^n = R_z(yaw) · R_y(pitch) · R_x(roll) (Groves 2013 eq. 2.22; Shin 2005
//! eq. 2.21). A quaternion `q_b^n` rotates body coordinates into navigation coordinates,
//! v^n = q_b^n ⊗ v^b ⊗ (q_b^n)*, and composes like the DCMs: q_a^c = q_b^c ⊗ q_a^b.
//!
//! A rotation vector φ describes a rotation by the angle |φ| about the axis φ/|φ|; its
//! quaternion is q = [cos(|φ|/2), sin(|φ|/2) φ/|φ|] (Savage 1998 eq. 7.1-8; Shin 2005 eq. 2.33).

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use std::f64::consts::PI;

/// Below this rotation angle (rad) the rotation-vector ↔ quaternion conversions use their
/// Taylor series instead of the closed forms (which would divide by a vanishing angle).
const SMALL_ANGLE_RAD: f64 = 1e-4;

/// Below this value of cos(pitch) the Euler extraction treats the attitude as gimbal-locked
/// (pitch = ±90°): roll is set to zero and the combined roll/yaw angle goes into yaw.
const GIMBAL_LOCK_COS: f64 = 1e-12;

/// Skew-symmetric (cross-product) matrix of `v`, (v×), such that `skew(a) * b = a × b`
/// (Groves 2013 eq. 2.50):
///
/// ```text
///        ⎡  0   −v_z   v_y ⎤
/// (v×) = ⎢ v_z    0   −v_x ⎥
///        ⎣−v_y   v_x    0  ⎦
/// ```
///
/// ```
/// use nalgebra::Vector3;
/// use ins_models::rotation::skew;
/// let (a, b) = (Vector3::new(1.0, 2.0, 3.0), Vector3::new(-4.0, 0.5, 2.0));
/// assert!((skew(&a) * b - a.cross(&b)).norm() < 1e-15);
/// ```
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Direction cosine matrix C_b^n from Euler angles `[roll φ, pitch θ, yaw ψ]` (rad), ZYX:
/// C_b^n = R_z(ψ) R_y(θ) R_x(φ) (Groves 2013 eq. 2.22 transposed; Shin 2005 eq. 2.21):
///
/// ```text
///        ⎡ cθcψ   −cφsψ + sφsθcψ    sφsψ + cφsθcψ ⎤
/// C_b^n = ⎢ cθsψ    cφcψ + sφsθsψ   −sφcψ + cφsθsψ ⎥
///        ⎣ −sθ         sφcθ              cφcθ     ⎦
/// ```
///
/// ```
/// use nalgebra::Vector3;
/// use ins_models::rotation::euler_to_dcm;
/// // Yaw 90°: the body forward axis points east.
/// let c = euler_to_dcm(&Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
/// let fwd_in_n = c * Vector3::x();
/// assert!((fwd_in_n - Vector3::y()).norm() < 1e-15);
/// ```
pub fn euler_to_dcm(rpy: &Vector3<f64>) -> Matrix3<f64> {
    let (sr, cr) = rpy.x.sin_cos();
    let (sp, cp) = rpy.y.sin_cos();
    let (sy, cy) = rpy.z.sin_cos();
    Matrix3::new(
        cp * cy,
        -cr * sy + sr * sp * cy,
        sr * sy + cr * sp * cy,
        cp * sy,
        cr * cy + sr * sp * sy,
        -sr * cy + cr * sp * sy,
        -sp,
        sr * cp,
        cr * cp,
    )
}

/// Quaternion q_b^n from Euler angles `[roll, pitch, yaw]` (rad), ZYX:
/// q = q_z(ψ) ⊗ q_y(θ) ⊗ q_x(φ), in closed form with half angles (Groves 2013 eq. 2.39;
/// Shin 2005 eq. 2.36):
///
/// ```text
/// q_w = cφ cθ cψ + sφ sθ sψ      q_x = sφ cθ cψ − cφ sθ sψ
/// q_y = cφ sθ cψ + sφ cθ sψ      q_z = cφ cθ sψ − sφ sθ cψ      (c, s of the half angles)
/// ```
///
/// ```
/// use nalgebra::Vector3;
/// use ins_models::rotation::{euler_to_dcm, euler_to_quaternion};
/// let rpy = Vector3::new(0.1, -0.2, 2.5);
/// let q = euler_to_quaternion(&rpy);
/// assert!((q.to_rotation_matrix().matrix() - euler_to_dcm(&rpy)).norm() < 1e-15);
/// ```
pub fn euler_to_quaternion(rpy: &Vector3<f64>) -> UnitQuaternion<f64> {
    let (sr, cr) = (0.5 * rpy.x).sin_cos();
    let (sp, cp) = (0.5 * rpy.y).sin_cos();
    let (sy, cy) = (0.5 * rpy.z).sin_cos();
    UnitQuaternion::new_normalize(Quaternion::new(
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ))
}

/// Euler angles `[roll, pitch, yaw]` (rad) from a DCM C_b^n (Groves 2013 eq. 2.23; Shin 2005
/// eq. 2.22):
/// roll = atan2(c₃₂, c₃₃), pitch = atan2(−c₃₁, √(c₃₂² + c₃₃²)) (the same as asin(−c₃₁), but
/// well conditioned near ±90° and never NaN, even when rounding makes |c₃₁| > 1), and yaw from
/// the first column of C_b^n · (R_y(pitch) R_x(roll))ᵀ = R_z(yaw):
/// yaw = atan2(c₂₁cθ + (c₂₂sφ + c₂₃cφ)sθ, c₁₁cθ + (c₁₂sφ + c₁₃cφ)sθ), wrapped to (−π, π].
/// Away from ±90° pitch this equals atan2(c₂₁, c₁₁); near ±90° it stays consistent with the
/// (then ill-conditioned) roll, so that the angles reproduce the DCM to rounding error.
/// The sines and cosines of pitch and roll there are the ratios the two atan2 were taken of,
/// sθ = −c₃₁/ρ, cθ = c/ρ with c = √(c₃₂² + c₃₃²), ρ = √(c₃₁² + c₃₂² + c₃₃²), and
/// sφ = c₃₂/c, cφ = c₃₃/c (sin atan2(y, x) = y/√(x² + y²), cos atan2(y, x) = x/√(x² + y²));
/// atan2 depends only on the ratio of its arguments, so both are multiplied by ρc > 0:
/// yaw = atan2(c₂₁c² − (c₂₂c₃₂ + c₂₃c₃₃)c₃₁, c₁₁c² − (c₁₂c₃₂ + c₁₃c₃₃)c₃₁), with c² = c₃₂² + c₃₃²
/// taken before its square root. No further trigonometry, no division and no ρ.
///
/// At gimbal lock (cos pitch < 1e-12) only roll ∓ yaw is defined; then roll = 0 and the
/// combination goes into yaw.
///
/// ```
/// use nalgebra::Vector3;
/// use ins_models::rotation::{dcm_to_euler, euler_to_dcm};
/// let rpy = Vector3::new(0.3, -1.2, -3.0);
/// assert!((dcm_to_euler(&euler_to_dcm(&rpy)) - rpy).norm() < 1e-12);
/// ```
pub fn dcm_to_euler(c: &Matrix3<f64>) -> Vector3<f64> {
    let (c31, c32, c33) = (c[(2, 0)], c[(2, 1)], c[(2, 2)]);
    let cos_pitch2 = c32 * c32 + c33 * c33;
    let cos_pitch = cos_pitch2.sqrt();
    let pitch = (-c31).atan2(cos_pitch);
    if cos_pitch < GIMBAL_LOCK_COS {
        // Roll = 0: sφ = 0, cφ = 1, and sθ, cθ as above (ρ = 0 only for a zero third row).
        let rho = (c31 * c31 + cos_pitch2).sqrt();
        let (sp, cp) = if rho > 0.0 { (-c31 / rho, cos_pitch / rho) } else { (0.0, 1.0) };
        let sin_yaw = c[(1, 0)] * cp + c[(1, 2)] * sp;
        let cos_yaw = c[(0, 0)] * cp + c[(0, 2)] * sp;
        return Vector3::new(0.0, pitch, wrap_pi(sin_yaw.atan2(cos_yaw)));
    }
    let roll = c32.atan2(c33);
    // ρc · (sin ψ, cos ψ) (see above).
    let sin_yaw = c[(1, 0)] * cos_pitch2 - (c[(1, 1)] * c32 + c[(1, 2)] * c33) * c31;
    let cos_yaw = c[(0, 0)] * cos_pitch2 - (c[(0, 1)] * c32 + c[(0, 2)] * c33) * c31;
    Vector3::new(roll, pitch, wrap_pi(sin_yaw.atan2(cos_yaw)))
}

/// Euler angles `[roll, pitch, yaw]` (rad) from a quaternion q_b^n, through its DCM
/// (see [`dcm_to_euler`]; Groves 2013 eq. 2.34 and 2.23). Yaw in (−π, π].
///
/// ```
/// use nalgebra::Vector3;
/// use ins_models::rotation::{euler_to_quaternion, quaternion_to_euler};
/// let rpy = Vector3::new(-0.5, 0.25, 3.0);
/// assert!((quaternion_to_euler(&euler_to_quaternion(&rpy)) - rpy).norm() < 1e-12);
/// ```
pub fn quaternion_to_euler(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    dcm_to_euler(q.to_rotation_matrix().matrix())
}

/// Quaternion from a DCM (rotation matrix) by Shepperd's method: the largest of
/// 4q_w², 4q_x², 4q_y², 4q_z² is taken from the trace and the diagonal, the other components
/// from the off-diagonal sums and differences (Shepperd 1978; Savage 1998 eq. 7.1.2-8;
/// Groves 2013 eq. 2.35). The result is normalised.
///
/// ```
/// use nalgebra::Vector3;
/// use ins_models::rotation::{dcm_to_quaternion, euler_to_dcm, euler_to_quaternion};
/// let rpy = Vector3::new(3.1, 0.2, -1.0);
/// let q = dcm_to_quaternion(&euler_to_dcm(&rpy));
/// assert!(q.angle_to(&euler_to_quaternion(&rpy)) < 1e-14);
/// ```
pub fn dcm_to_quaternion(c: &Matrix3<f64>) -> UnitQuaternion<f64> {
    let tr = c[(0, 0)] + c[(1, 1)] + c[(2, 2)];
    let q = if tr >= c[(0, 0)] && tr >= c[(1, 1)] && tr >= c[(2, 2)] {
        let s = 2.0 * (1.0 + tr).max(0.0).sqrt(); // 4 q_w
        Quaternion::new(
            0.25 * s,
            (c[(2, 1)] - c[(1, 2)]) / s,
            (c[(0, 2)] - c[(2, 0)]) / s,
            (c[(1, 0)] - c[(0, 1)]) / s,
        )
    } else if c[(0, 0)] >= c[(1, 1)] && c[(0, 0)] >= c[(2, 2)] {
        let s = 2.0 * (1.0 + 2.0 * c[(0, 0)] - tr).max(0.0).sqrt(); // 4 q_x
        Quaternion::new(
            (c[(2, 1)] - c[(1, 2)]) / s,
            0.25 * s,
            (c[(0, 1)] + c[(1, 0)]) / s,
            (c[(0, 2)] + c[(2, 0)]) / s,
        )
    } else if c[(1, 1)] >= c[(2, 2)] {
        let s = 2.0 * (1.0 + 2.0 * c[(1, 1)] - tr).max(0.0).sqrt(); // 4 q_y
        Quaternion::new(
            (c[(0, 2)] - c[(2, 0)]) / s,
            (c[(0, 1)] + c[(1, 0)]) / s,
            0.25 * s,
            (c[(1, 2)] + c[(2, 1)]) / s,
        )
    } else {
        let s = 2.0 * (1.0 + 2.0 * c[(2, 2)] - tr).max(0.0).sqrt(); // 4 q_z
        Quaternion::new(
            (c[(1, 0)] - c[(0, 1)]) / s,
            (c[(0, 2)] + c[(2, 0)]) / s,
            (c[(1, 2)] + c[(2, 1)]) / s,
            0.25 * s,
        )
    };
    UnitQuaternion::new_normalize(q)
}

/// Quaternion of the rotation vector φ (Savage 1998 eq. 7.1-8; Shin 2005 eq. 2.33; paper
/// eq. 23's q_{b(k)}^{b(k−1)}):
/// q = [cos(|φ|/2), (sin(|φ|/2)/|φ|) φ]. For |φ| < 1e-4 rad the Taylor series
/// cos(x) ≈ 1 − x²/2 + x⁴/24 and sin(x)/(2x) ≈ ½(1 − x²/6 + x⁴/120), x = |φ|/2, are used
/// (truncation error < 1e-26).
///
/// ```
/// use nalgebra::Vector3;
/// use ins_models::rotation::rotvec_to_quaternion;
/// let q = rotvec_to_quaternion(&Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
/// let h = std::f64::consts::FRAC_1_SQRT_2;
/// assert!((q.w - h).abs() < 1e-15 && (q.k - h).abs() < 1e-15);
/// ```
pub fn rotvec_to_quaternion(phi: &Vector3<f64>) -> UnitQuaternion<f64> {
    let theta2 = phi.norm_squared();
    let theta = theta2.sqrt();
    let (w, k) = if theta < SMALL_ANGLE_RAD {
        let x2 = 0.25 * theta2;
        // (Products with the reciprocals rather than divisions: the terms are < 1e-8 of the
        // sums they enter, so their last-bit difference does not reach the sums' rounding.)
        let x4 = x2 * x2;
        (1.0 - 0.5 * x2 + x4 * (1.0 / 24.0), 0.5 * (1.0 - x2 * (1.0 / 6.0) + x4 * (1.0 / 120.0)))
    } else {
        let (s, c) = (0.5 * theta).sin_cos();
        (c, s / theta)
    };
    UnitQuaternion::new_normalize(Quaternion::new(w, k * phi.x, k * phi.y, k * phi.z))
}

/// Rotation vector of a quaternion, the inverse of [`rotvec_to_quaternion`] (Savage 1998
/// eq. 7.1-13; Shin 2005 eq. 2.38): with q chosen so that q_w ≥ 0 (the shorter of the two
/// equivalent rotations), φ = 2 atan2(|q_v|, q_w) q_v/|q_v|, angle in [0, π]. For tiny |q_v|
/// the series φ ≈ (2/q_w)(1 − |q_v|²/(3 q_w²)) q_v is used.
///
/// ```
/// use nalgebra::Vector3;
/// use ins_models::rotation::{quaternion_to_rotvec, rotvec_to_quaternion};
/// let phi = Vector3::new(0.3, -1.1, 0.7);
/// assert!((quaternion_to_rotvec(&rotvec_to_quaternion(&phi)) - phi).norm() < 1e-14);
/// ```
pub fn quaternion_to_rotvec(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (w, v) = if q.w < 0.0 { (-q.w, -q.imag()) } else { (q.w, q.imag()) };
    let n = v.norm();
    if n < 0.5 * SMALL_ANGLE_RAD {
        // Here q_w ≈ 1 (unit quaternion, tiny vector part).
        let r2 = (n / w) * (n / w);
        v * (2.0 / w * (1.0 - r2 / 3.0))
    } else {
        v * (2.0 * n.atan2(w) / n)
    }
}

/// Wraps an angle (rad) to (−π, π] (π stays π, −π becomes π). Non-finite input gives NaN.
///
/// ```
/// use ins_models::rotation::wrap_pi;
/// use std::f64::consts::PI;
/// assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
/// assert_eq!(wrap_pi(-PI), PI);
/// ```
pub fn wrap_pi(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    // (π − a) mod 2π ∈ [0, 2π)  ⇒  π − that ∈ (−π, π].
    PI - (PI - a).rem_euclid(2.0 * PI)
}

/// Why a named sensor-axis permutation was rejected by [`axis_permutation`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AxisError {
    /// The name does not have exactly three letters.
    #[error("axis permutation {name:?} must have exactly 3 letters from f, b, r, l, d, u (e.g. \"rfu\")")]
    WrongLength {
        /// The rejected name.
        name: String,
    },
    /// A letter is not one of f, b, r, l, d, u.
    #[error(
        "axis permutation {name:?}: letter {letter:?} is not one of f (forward), b (back), \
         r (right), l (left), d (down), u (up)"
    )]
    InvalidLetter {
        /// The rejected name.
        name: String,
        /// The offending letter.
        letter: char,
    },
    /// Two sensor axes point along the same body axis (e.g. "ffd" or "fbd").
    #[error("axis permutation {name:?} uses the same body axis twice")]
    RepeatedAxis {
        /// The rejected name.
        name: String,
    },
    /// The three sensor axes form a left-handed frame (not a rotation).
    #[error("axis permutation {name:?} is left-handed (determinant −1); sensor axes must form a right-handed frame")]
    LeftHanded {
        /// The rejected name.
        name: String,
    },
}

/// The rotation C from sensor axes to body FRD for a named axis permutation, so that
/// v^b_FRD = C · v^sensor (Groves 2013 §2.2.1, a DCM whose columns are the sensor axes
/// resolved in the body frame).
///
/// The name has three letters (case-insensitive) telling where the sensor x, y and z axes
/// point in the vehicle body: f = forward, b = back, r = right, l = left, d = down, u = up.
/// "frd" is the identity; "rfu" (sensor x → right, y → forward, z → up, the usual
/// right-forward-up mount) gives
///
/// ```text
///     ⎡ 0  1  0 ⎤
/// C = ⎢ 1  0  0 ⎥
///     ⎣ 0  0 −1 ⎦
/// ```
///
/// Names with other letters, with a repeated body axis, or describing a left-handed frame
/// (det C = −1, e.g. "fru") are rejected with an [`AxisError`].
///
/// ```
/// use nalgebra::{Matrix3, Vector3};
/// use ins_models::rotation::axis_permutation;
/// let c = axis_permutation("rfu").unwrap();
/// // A sensor reading +1 on its z axis (up) is −1 on body down.
/// assert_eq!(c * Vector3::z(), -Vector3::z());
/// assert_eq!(axis_permutation("frd").unwrap(), Matrix3::identity());
/// assert!(axis_permutation("fru").is_err());
/// ```
pub fn axis_permutation(name: &str) -> Result<Matrix3<f64>, AxisError> {
    let mut columns = [Vector3::<f64>::zeros(); 3];
    let mut count = 0;
    for ch in name.chars() {
        if count == 3 {
            return Err(AxisError::WrongLength { name: name.to_string() });
        }
        columns[count] = match ch.to_ascii_lowercase() {
            'f' => Vector3::new(1.0, 0.0, 0.0),
            'b' => Vector3::new(-1.0, 0.0, 0.0),
            'r' => Vector3::new(0.0, 1.0, 0.0),
            'l' => Vector3::new(0.0, -1.0, 0.0),
            'd' => Vector3::new(0.0, 0.0, 1.0),
            'u' => Vector3::new(0.0, 0.0, -1.0),
            letter => return Err(AxisError::InvalidLetter { name: name.to_string(), letter }),
        };
        count += 1;
    }
    if count != 3 {
        return Err(AxisError::WrongLength { name: name.to_string() });
    }
    let c = Matrix3::from_columns(&columns);
    let det = c.determinant();
    if det.abs() < 0.5 {
        return Err(AxisError::RepeatedAxis { name: name.to_string() });
    }
    if det < 0.0 {
        return Err(AxisError::LeftHanded { name: name.to_string() });
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn skew_is_cross_product_and_antisymmetric() {
        let a = Vector3::new(0.3, -2.0, 5.0);
        let b = Vector3::new(1.5, 0.25, -0.75);
        assert_relative_eq!(skew(&a) * b, a.cross(&b), epsilon = 1e-15);
        assert_relative_eq!(skew(&a).transpose(), -skew(&a), epsilon = 0.0);
    }

    #[test]
    fn euler_to_dcm_hand_computed_entries() {
        // roll 30°, pitch 45°, yaw 60°: sφ = 1/2, cφ = √3/2, sθ = cθ = √2/2, sψ = √3/2, cψ = 1/2.
        let rpy = Vector3::new(30f64.to_radians(), 45f64.to_radians(), 60f64.to_radians());
        let c = euler_to_dcm(&rpy);
        let (s2, s3) = (2f64.sqrt(), 3f64.sqrt());
        let expected = Matrix3::new(
            s2 / 4.0,
            -3.0 / 4.0 + s2 / 8.0,
            s3 / 4.0 + s2 * s3 / 8.0,
            s2 * s3 / 4.0,
            s3 / 4.0 + s2 * s3 / 8.0,
            -1.0 / 4.0 + 3.0 * s2 / 8.0,
            -s2 / 2.0,
            s2 / 4.0,
            s2 * s3 / 4.0,
        );
        assert_relative_eq!(c, expected, epsilon = 1e-15);
        // Numerically: c11 = 0.353553, c12 = −0.573223, c13 = 0.739199.
        assert_relative_eq!(c[(0, 1)], -0.573_223_304_703_363, epsilon = 1e-14);
        assert_relative_eq!(c[(0, 2)], 0.739_198_919_740_117, epsilon = 1e-14);
        // Orthonormal, det +1.
        assert_relative_eq!(c * c.transpose(), Matrix3::identity(), epsilon = 1e-15);
        assert_relative_eq!(c.determinant(), 1.0, epsilon = 1e-15);
        // Elementary rotations: pitch +90° (nose up) makes the body forward axis point up.
        let c = euler_to_dcm(&Vector3::new(0.0, FRAC_PI_2, 0.0));
        assert_relative_eq!(c * Vector3::x(), -Vector3::z(), epsilon = 1e-15);
        // Roll 90°: the body right axis points down.
        let c = euler_to_dcm(&Vector3::new(FRAC_PI_2, 0.0, 0.0));
        assert_relative_eq!(c * Vector3::y(), Vector3::z(), epsilon = 1e-15);
    }

    #[test]
    fn euler_quaternion_matches_dcm_and_nalgebra() {
        for &(r, p, y) in &[(0.1, 0.2, 0.3), (-2.0, 1.2, -3.0), (3.0, -1.5, 1.0), (0.0, 0.0, PI)] {
            let rpy = Vector3::new(r, p, y);
            let q = euler_to_quaternion(&rpy);
            assert_relative_eq!(*q.to_rotation_matrix().matrix(), euler_to_dcm(&rpy), epsilon = 1e-15);
            // nalgebra's from_euler_angles is the same ZYX (roll about x first) convention.
            let qn = UnitQuaternion::from_euler_angles(r, p, y);
            assert!(q.angle_to(&qn) < 1e-14);
            assert!(dcm_to_quaternion(&euler_to_dcm(&rpy)).angle_to(&q) < 1e-14);
        }
        // Half turns, exact entries: each of Shepperd's pivots (the trace's is then −1, and a
        // pivot that is not the largest divides by 4q = 0).
        for axis in [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()] {
            let c = Matrix3::from_diagonal(&(axis.into_inner() * 2.0 - Vector3::repeat(1.0)));
            let q = dcm_to_quaternion(&c);
            assert!(q.coords.iter().all(|v| v.is_finite()), "{c}: {q:?}");
            assert!(q.angle_to(&UnitQuaternion::from_axis_angle(&axis, PI)) < 1e-15, "{c}: {q:?}");
        }
        assert_eq!(dcm_to_quaternion(&Matrix3::identity()), UnitQuaternion::identity());
    }

    #[test]
    fn euler_round_trips_including_near_gimbal_lock() {
        let cases = [
            (0.1, 0.2, 0.3),
            (-3.0, -1.0, 3.1),
            (2.0, 1.5, -2.5),
            (0.4, FRAC_PI_2 - 1e-6, 1.0),
            (0.4, -FRAC_PI_2 + 1e-6, -2.0),
            (0.0, 0.3, PI),
        ];
        for &(r, p, y) in &cases {
            let rpy = Vector3::new(r, p, y);
            let c = euler_to_dcm(&rpy);
            let back = dcm_to_euler(&c);
            // Near gimbal lock the angles are ill-conditioned (error ~ ε / cos θ); the DCM is not.
            let tol = 1e-14 / p.cos().abs().max(1e-3);
            assert_relative_eq!(back, rpy, epsilon = tol.max(1e-13));
            let back_q = quaternion_to_euler(&euler_to_quaternion(&rpy));
            assert_relative_eq!(euler_to_dcm(&back_q), c, epsilon = 1e-13);
        }
        // Exactly ±90°: finite angles that reproduce the DCM.
        for &p in &[FRAC_PI_2, -FRAC_PI_2] {
            let rpy = Vector3::new(0.7, p, -0.4);
            let c = euler_to_dcm(&rpy);
            let back = dcm_to_euler(&c);
            assert!(back.iter().all(|a| a.is_finite()));
            assert_relative_eq!(back.y, p, epsilon = 1e-7);
            assert_relative_eq!(euler_to_dcm(&back), c, epsilon = 1e-7);
            let back_q = quaternion_to_euler(&euler_to_quaternion(&rpy));
            assert!(back_q.iter().all(|a| a.is_finite()));
            assert_relative_eq!(euler_to_dcm(&back_q), c, epsilon = 1e-7);
        }
        // Exactly at gimbal lock, entries exact (c32 = c33 = 0, so cos pitch = 0): roll = 0
        // (as documented) and the combination goes into yaw.
        for &(p, psi) in &[(FRAC_PI_2, 0.7), (FRAC_PI_2, -2.9), (-FRAC_PI_2, 1.2), (-FRAC_PI_2, -0.3)] {
            let c = euler_to_dcm(&Vector3::new(0.0, p, psi)).map(|x| if x.abs() < 1e-15 { 0.0 } else { x });
            assert_eq!((c[(2, 1)], c[(2, 2)]), (0.0, 0.0));
            let back = dcm_to_euler(&c);
            assert_eq!(back.x, 0.0, "roll at lock: {back}");
            assert_relative_eq!(back.y, p, epsilon = 1e-15);
            assert_relative_eq!(back.z, psi, epsilon = 1e-15);
        }
        // A matrix with a zero third row (not a rotation: ρ = 0 in the gimbal-lock branch)
        // gives finite angles too.
        let mut c = Matrix3::identity();
        c.row_mut(2).fill(0.0);
        assert!(dcm_to_euler(&c).iter().all(|a| a.is_finite()), "{}", dcm_to_euler(&c));
        // Rounding pushing |c31| above 1 must not give NaN.
        let mut c = euler_to_dcm(&Vector3::new(0.0, FRAC_PI_2, 0.0));
        c[(2, 0)] = -1.0 - 1e-15;
        assert!(dcm_to_euler(&c).iter().all(|a| a.is_finite()));
        // Yaw in (−π, π]: yaw = −π comes back as +π.
        let back = dcm_to_euler(&euler_to_dcm(&Vector3::new(0.0, 0.0, -PI)));
        assert_relative_eq!(back.z.abs(), PI, epsilon = 1e-15);
        assert!(back.z > -PI);
    }

    #[test]
    fn rotvec_of_90_deg_about_z() {
        let q = rotvec_to_quaternion(&Vector3::new(0.0, 0.0, FRAC_PI_2));
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert_relative_eq!(q.into_inner(), Quaternion::new(h, 0.0, 0.0, h), epsilon = 1e-15);
        // It turns x into y.
        assert_relative_eq!(q * Vector3::x(), Vector3::y(), epsilon = 1e-15);
        assert_relative_eq!(quaternion_to_rotvec(&q), Vector3::new(0.0, 0.0, FRAC_PI_2), epsilon = 1e-15);
        // A half turn (q_w = 0, already ≥ 0) keeps its vector part's sign: +π about +z.
        let half = UnitQuaternion::new_unchecked(Quaternion::new(0.0, 0.0, 0.0, 1.0));
        assert_relative_eq!(quaternion_to_rotvec(&half), Vector3::new(0.0, 0.0, PI), epsilon = 1e-15);
    }

    #[test]
    fn rotvec_round_trips_and_small_angles() {
        for phi in [
            Vector3::new(0.3, -1.1, 0.7),
            Vector3::new(1e-5, -2e-5, 3e-6),
            Vector3::new(1e-12, 0.0, -1e-12),
            Vector3::new(0.0, 3.1, 0.0),
            Vector3::new(9.9e-5, 0.0, 0.0),
            Vector3::new(1.01e-4, 0.0, 0.0),
        ] {
            let q = rotvec_to_quaternion(&phi);
            assert_relative_eq!(q.scaled_axis(), phi, epsilon = 1e-15, max_relative = 1e-13);
            assert_relative_eq!(quaternion_to_rotvec(&q), phi, epsilon = 1e-15, max_relative = 1e-13);
        }
        // Series and closed form agree across the switch.
        let phi = Vector3::new(6e-5, -7e-5, 2e-5);
        let n: f64 = phi.norm();
        assert_relative_eq!(rotvec_to_quaternion(&phi).w, (0.5 * n).cos(), epsilon = 1e-17);
        let k = (0.5 * n).sin() / n;
        assert_relative_eq!(rotvec_to_quaternion(&phi).imag(), phi * k, epsilon = 1e-19);
        assert_eq!(quaternion_to_rotvec(&UnitQuaternion::identity()), Vector3::zeros());
        // q and −q give the same (short) rotation vector.
        let q = rotvec_to_quaternion(&Vector3::new(0.2, 0.1, -0.3));
        let neg = UnitQuaternion::new_unchecked(-q.into_inner());
        assert_relative_eq!(quaternion_to_rotvec(&neg), quaternion_to_rotvec(&q), epsilon = 1e-15);
    }

    #[test]
    fn wrap_pi_range() {
        assert_eq!(wrap_pi(PI), PI);
        assert_eq!(wrap_pi(-PI), PI);
        assert_eq!(wrap_pi(0.5), 0.5);
        assert_relative_eq!(wrap_pi(3.0 * PI), PI, epsilon = 1e-15);
        assert_relative_eq!(wrap_pi(-3.0 * PI / 2.0), PI / 2.0, epsilon = 1e-15);
        assert_relative_eq!(wrap_pi(7.0), 7.0 - 2.0 * PI, epsilon = 1e-15);
        assert_relative_eq!(wrap_pi(-100.0), -100.0 + 32.0 * PI, epsilon = 1e-13);
        for i in -100..100 {
            let w = wrap_pi(i as f64 * 0.37);
            assert!(w > -PI && w <= PI);
        }
        assert!(wrap_pi(f64::NAN).is_nan());
    }

    #[test]
    fn axis_permutation_rfu_and_frd() {
        let c = axis_permutation("rfu").unwrap();
        assert_eq!(c, Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0));
        // Sensor x (right) reading 2 → body right 2; sensor y (forward) 3 → body forward 3.
        assert_eq!(c * Vector3::new(2.0, 3.0, 4.0), Vector3::new(3.0, 2.0, -4.0));
        assert_eq!(axis_permutation("frd").unwrap(), Matrix3::identity());
        assert_eq!(axis_permutation("FRD").unwrap(), Matrix3::identity());
        // flu: x forward, y left, z up (ROS body convention) = roll 180°.
        let c = axis_permutation("flu").unwrap();
        assert_relative_eq!(c, euler_to_dcm(&Vector3::new(PI, 0.0, 0.0)), epsilon = 1e-15);
        // bld: x back, y left, z down = yaw 180°; brd is left-handed.
        assert_eq!(axis_permutation("bld").unwrap(), Matrix3::from_diagonal(&Vector3::new(-1.0, -1.0, 1.0)));
        assert!(matches!(axis_permutation("brd"), Err(AxisError::LeftHanded { .. })));
        // Every valid name is a proper rotation; exactly 24 names are accepted.
        let letters = ['f', 'b', 'r', 'l', 'd', 'u'];
        let mut accepted = 0;
        for a in letters {
            for b in letters {
                for d in letters {
                    let name: String = [a, b, d].iter().collect();
                    if let Ok(c) = axis_permutation(&name) {
                        accepted += 1;
                        assert_relative_eq!(c * c.transpose(), Matrix3::identity(), epsilon = 0.0);
                        assert_relative_eq!(c.determinant(), 1.0, epsilon = 0.0);
                    }
                }
            }
        }
        assert_eq!(accepted, 24);
    }

    #[test]
    fn axis_permutation_rejections() {
        assert!(matches!(axis_permutation("fr"), Err(AxisError::WrongLength { .. })));
        assert!(matches!(axis_permutation("frdu"), Err(AxisError::WrongLength { .. })));
        assert!(matches!(axis_permutation(""), Err(AxisError::WrongLength { .. })));
        assert!(matches!(axis_permutation("fxd"), Err(AxisError::InvalidLetter { letter: 'x', .. })));
        assert!(matches!(axis_permutation("ffd"), Err(AxisError::RepeatedAxis { .. })));
        assert!(matches!(axis_permutation("fbd"), Err(AxisError::RepeatedAxis { .. })));
        assert!(matches!(axis_permutation("fru"), Err(AxisError::LeftHanded { .. })));
        assert!(matches!(axis_permutation("rfd"), Err(AxisError::LeftHanded { .. })));
        let msg = axis_permutation("fru").unwrap_err().to_string();
        assert!(msg.contains("left-handed") && msg.contains("fru"), "{msg}");
        let msg = axis_permutation("fxd").unwrap_err().to_string();
        assert!(msg.contains("'x'"), "{msg}");
    }
}

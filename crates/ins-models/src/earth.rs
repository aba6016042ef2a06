//! WGS84 Earth model: radii of curvature, Earth rate, transport rate, normal gravity and the
//! conversions between geodetic, ECEF and local NED coordinates.
//!
//! References: NIMA TR8350.2 (WGS84 constants, Somigliana normal gravity); Groves (2013)
//! §2.4 (radii, eq. 2.105–2.106), §2.4.7 (normal gravity with height); paper eq. (2), (19).

use crate::types::{Geodetic, GnssFix};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Semi-major axis a (m).
pub const WGS84_A_M: f64 = 6_378_137.0;
/// Flattening f.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// First eccentricity squared e² = f (2 − f).
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);
/// Semi-minor axis b = a (1 − f) (m).
pub const WGS84_B_M: f64 = WGS84_A_M * (1.0 - WGS84_F);
/// Earth rotation rate ω_ie (rad/s).
pub const WGS84_OMEGA_IE_RADPS: f64 = 7.292_115_146_7e-5;
/// Geocentric gravitational constant GM (m³/s²).
pub const WGS84_GM_M3PS2: f64 = 3.986_004_418e14;
/// Normal gravity at the equator γ_e (m/s²).
pub const WGS84_GAMMA_E_MPS2: f64 = 9.780_325_335_9;
/// Normal gravity at the poles γ_p (m/s²).
pub const WGS84_GAMMA_P_MPS2: f64 = 9.832_184_937_8;

/// Meridian radius R_M and prime-vertical radius R_N at latitude `lat_rad` (paper eq. 2):
/// R_M = a(1−e²)/(1−e² sin²φ)^{3/2}, R_N = a/(1−e² sin²φ)^{1/2}.
///
/// ```
/// let (rm, rn) = ins_models::earth::radii(0.0);
/// assert!((rn - 6_378_137.0).abs() < 1e-6);
/// assert!((rm - 6_335_439.327).abs() < 1e-3);
/// ```
#[inline]
pub fn radii(lat_rad: f64) -> (f64, f64) {
    radii_sin(lat_rad.sin())
}

/// [`radii`] from sin φ (paper eq. 2), for callers that already hold the latitude's sine.
#[inline]
pub fn radii_sin(sin_lat: f64) -> (f64, f64) {
    let s = sin_lat;
    let w2 = 1.0 - WGS84_E2 * s * s;
    let w = w2.sqrt();
    (WGS84_A_M * (1.0 - WGS84_E2) / (w2 * w), WGS84_A_M / w)
}

/// Below this latitude offset (rad) [`LatTrig::near`] uses the angle-sum identities with the
/// Taylor series of sin δ and cos δ instead of evaluating sin and cos afresh.
const NEAR_LAT_RAD: f64 = 1e-4;

/// Sine and cosine of a latitude φ, evaluated once and shared by the radii, the Earth rate,
/// the transport rate and gravity of one epoch (tan φ = sin φ / cos φ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatTrig {
    /// The latitude φ (rad).
    pub lat_rad: f64,
    /// sin φ.
    pub sin: f64,
    /// cos φ.
    pub cos: f64,
}

impl LatTrig {
    /// sin φ and cos φ of `lat_rad`.
    #[inline]
    pub fn new(lat_rad: f64) -> Self {
        let (sin, cos) = lat_rad.sin_cos();
        Self { lat_rad, sin, cos }
    }

    /// tan φ = sin φ / cos φ (within about 1.5 ulp of a correctly rounded tan φ).
    #[inline]
    pub fn tan(&self) -> f64 {
        self.sin / self.cos
    }

    /// The sine and cosine of a nearby latitude `lat_rad` = φ + δ from those of φ, by the
    /// angle-sum identities sin(φ + δ) = sin φ cos δ + cos φ sin δ and
    /// cos(φ + δ) = cos φ cos δ − sin φ sin δ, with cos δ = 1 − δ²/2 and sin δ = δ − δ³/6 for
    /// |δ| < 1e-4 rad. The series' truncation errors (δ⁴/24 < 5e-18 and δ⁵/120 < 1e-22) are
    /// below half an ulp of the terms they belong to, and δ = `lat_rad` − φ is exact when the
    /// two latitudes are within a factor of two (Sterbenz), so the results are within a few ulp
    /// of sin and cos of `lat_rad` (one epoch moves a vehicle by ~1e-8 rad). Larger offsets
    /// (and non-finite ones) evaluate sin and cos afresh.
    #[inline]
    pub fn near(&self, lat_rad: f64) -> Self {
        let d = lat_rad - self.lat_rad;
        if d.abs() < NEAR_LAT_RAD {
            let d2 = d * d;
            let cd = 1.0 - 0.5 * d2;
            let sd = d - d * d2 * (1.0 / 6.0);
            Self { lat_rad, sin: self.sin * cd + self.cos * sd, cos: self.cos * cd - self.sin * sd }
        } else {
            Self::new(lat_rad)
        }
    }
}

/// Earth rate in the navigation frame ω_ie^n = ω_ie [cos φ, 0, −sin φ]ᵀ (paper eq. 19).
#[inline]
pub fn omega_ie_n(lat_rad: f64) -> Vector3<f64> {
    omega_ie_n_trig(&LatTrig::new(lat_rad))
}

/// [`omega_ie_n`] from the latitude's sine and cosine (paper eq. 19).
#[inline]
pub fn omega_ie_n_trig(t: &LatTrig) -> Vector3<f64> {
    omega_ie_n_rate(t, WGS84_OMEGA_IE_RADPS)
}

/// ω_ie^n = ω [cos φ, 0, −sin φ]ᵀ (paper eq. 19) for an Earth rate `we_radps`: the WGS-84
/// rate, or its negative for a mechanization run in reverse time
/// ([`crate::state::InsState::earth_rate_radps`]).
#[inline]
pub fn omega_ie_n_rate(t: &LatTrig, we_radps: f64) -> Vector3<f64> {
    Vector3::new(we_radps * t.cos, 0.0, -we_radps * t.sin)
}

/// Transport rate ω_en^n = [v_E/(R_N+h), −v_N/(R_M+h), −v_E tan φ/(R_N+h)]ᵀ (paper eq. 19).
#[inline]
pub fn omega_en_n(pos: &Geodetic, vel_n: &Vector3<f64>) -> Vector3<f64> {
    let (rm, rn) = radii(pos.lat_rad);
    omega_en_n_with_radii(pos, vel_n, rm, rn)
}

/// [`omega_en_n`] with radii already computed.
#[inline]
pub fn omega_en_n_with_radii(pos: &Geodetic, vel_n: &Vector3<f64>, rm: f64, rn: f64) -> Vector3<f64> {
    omega_en_n_tan(pos.h_m, pos.lat_rad.tan(), vel_n, rm, rn)
}

/// [`omega_en_n`] from the height `h_m`, tan φ and the radii (paper eq. 19).
#[inline]
pub fn omega_en_n_tan(h_m: f64, tan_lat: f64, vel_n: &Vector3<f64>, rm: f64, rn: f64) -> Vector3<f64> {
    let rnh = rn + h_m;
    Vector3::new(vel_n.y / rnh, -vel_n.x / (rm + h_m), -vel_n.y * tan_lat / rnh)
}

/// ∂ω_in^n/∂δr: the change of ω_in^n = ω_ie^n + ω_en^n for a position change δr in N, E, D
/// metres (δφ = δr_N/(R_M+h), δh = −δr_D; the change of R_M, R_N with latitude is neglected,
/// Shin 2005 eq. 2.49).
pub fn d_omega_in_d_pos(pos: &Geodetic, vel_n: &Vector3<f64>) -> Matrix3<f64> {
    let (rm, rn) = radii(pos.lat_rad);
    let (rmh, rnh) = (rm + pos.h_m, rn + pos.h_m);
    let (sl, cl) = pos.lat_rad.sin_cos();
    let tl = sl / cl;
    let we = WGS84_OMEGA_IE_RADPS;
    let (vn, ve) = (vel_n.x, vel_n.y);
    Matrix3::new(
        -we * sl / rmh,
        0.0,
        ve / (rnh * rnh),
        0.0,
        0.0,
        -vn / (rmh * rmh),
        -we * cl / rmh - ve / (rmh * rnh * cl * cl),
        0.0,
        -ve * tl / (rnh * rnh),
    )
}

/// ∂ω_in^n/∂δv^n = ∂ω_en^n/∂v^n (Shin 2005 eq. 2.49).
pub fn d_omega_in_d_vel(pos: &Geodetic) -> Matrix3<f64> {
    let (rm, rn) = radii(pos.lat_rad);
    let (rmh, rnh) = (rm + pos.h_m, rn + pos.h_m);
    let tl = pos.lat_rad.tan();
    Matrix3::new(0.0, 1.0 / rnh, 0.0, -1.0 / rmh, 0.0, 0.0, 0.0, -tl / rnh, 0.0)
}

/// Normal gravity magnitude (m/s²) at latitude and ellipsoidal height: Somigliana's closed
/// formula on the ellipsoid, γ₀ = (a γ_e cos²φ + b γ_p sin²φ)/√(a² cos²φ + b² sin²φ), with the
/// second-order free-air height correction
/// γ(h) = γ₀ [1 − 2(1 + f + m − 2f sin²φ) h/a + 3 h²/a²], m = ω²a²b/GM (NIMA TR8350.2 eq. 4-1, 4-3).
///
/// ```
/// let g = ins_models::earth::gravity(0.0, 0.0);
/// assert!((g - 9.7803253359).abs() < 1e-9);
/// ```
#[inline]
pub fn gravity(lat_rad: f64, h_m: f64) -> f64 {
    gravity_trig(&LatTrig::new(lat_rad), h_m)
}

/// [`gravity`] from the latitude's sine and cosine (NIMA TR8350.2 eq. 4-1, 4-3).
#[inline]
pub fn gravity_trig(t: &LatTrig, h_m: f64) -> f64 {
    let (g0, c) = somigliana_terms(t);
    let a = WGS84_A_M;
    g0 * (1.0 - 2.0 * c * h_m / a + 3.0 * h_m * h_m / (a * a))
}

/// γ₀ and the free-air coefficient 1 + f + m − 2f sin²φ of [`gravity`].
#[inline]
fn somigliana_terms(t: &LatTrig) -> (f64, f64) {
    let (s, c) = (t.sin, t.cos);
    let (s2, c2) = (s * s, c * c);
    let a = WGS84_A_M;
    let b = WGS84_B_M;
    let g0 = (a * WGS84_GAMMA_E_MPS2 * c2 + b * WGS84_GAMMA_P_MPS2 * s2) / (a * a * c2 + b * b * s2).sqrt();
    let m = WGS84_OMEGA_IE_RADPS * WGS84_OMEGA_IE_RADPS * a * a * b / WGS84_GM_M3PS2;
    (g0, 1.0 + WGS84_F + m - 2.0 * WGS84_F * s2)
}

/// ∂γ/∂h of [`gravity`] (s⁻²): γ₀ [−2(1 + f + m − 2f sin²φ)/a + 6h/a²], ≈ −3.1·10⁻⁶ s⁻².
///
/// ```
/// let (g, d) = (ins_models::earth::gravity, ins_models::earth::gravity_height_derivative);
/// let numerical = (g(0.7, 101.0) - g(0.7, 99.0)) / 2.0;
/// assert!((d(0.7, 100.0) - numerical).abs() < 1e-12);
/// ```
pub fn gravity_height_derivative(lat_rad: f64, h_m: f64) -> f64 {
    let (g0, c) = somigliana_terms(&LatTrig::new(lat_rad));
    let a = WGS84_A_M;
    g0 * (-2.0 * c / a + 6.0 * h_m / (a * a))
}

/// Gravity vector in NED, g^n = [0, 0, γ]ᵀ (the deflection of the vertical is neglected).
#[inline]
pub fn gravity_n(pos: &Geodetic) -> Vector3<f64> {
    Vector3::new(0.0, 0.0, gravity(pos.lat_rad, pos.h_m))
}

/// D_R = diag(R_M + h, (R_N + h) cos φ, −1): maps a geodetic difference (δφ, δλ, δh) to
/// north/east/down metres (paper eq. 8).
#[inline]
pub fn dr(pos: &Geodetic) -> Matrix3<f64> {
    let (rm, rn) = radii(pos.lat_rad);
    Matrix3::from_diagonal(&Vector3::new(rm + pos.h_m, (rn + pos.h_m) * pos.lat_rad.cos(), -1.0))
}

/// D_R⁻¹ = diag(1/(R_M + h), 1/((R_N + h) cos φ), −1): NED metres to (δφ, δλ, δh).
#[inline]
pub fn dr_inv(pos: &Geodetic) -> Matrix3<f64> {
    let (rm, rn) = radii(pos.lat_rad);
    Matrix3::from_diagonal(&Vector3::new(
        1.0 / (rm + pos.h_m),
        1.0 / ((rn + pos.h_m) * pos.lat_rad.cos()),
        -1.0,
    ))
}

/// Moves `pos` by a small NED offset (m) using the local radii: the position retraction
/// r ⊕ δr = r + D_R⁻¹ δr.
#[inline]
pub fn offset_ned(pos: &Geodetic, d_ned_m: &Vector3<f64>) -> Geodetic {
    let (rm, rn) = radii(pos.lat_rad);
    offset_ned_with(pos, d_ned_m, rm, rn, pos.lat_rad.cos())
}

/// [`offset_ned`] with the radii R_M, R_N and cos φ of `pos` already computed.
#[inline]
pub fn offset_ned_with(pos: &Geodetic, d_ned_m: &Vector3<f64>, rm: f64, rn: f64, cos_lat: f64) -> Geodetic {
    Geodetic {
        lat_rad: pos.lat_rad + d_ned_m.x / (rm + pos.h_m),
        lon_rad: pos.lon_rad + d_ned_m.y / ((rn + pos.h_m) * cos_lat),
        h_m: pos.h_m - d_ned_m.z,
    }
}

/// NED difference `to − from` in metres at `from`, by D_R (first order; exact enough for the
/// metre-level differences of evaluation and innovations, < 1 mm error for 100 m offsets).
#[inline]
pub fn ned_difference(from: &Geodetic, to: &Geodetic) -> Vector3<f64> {
    let (rm, rn) = radii(from.lat_rad);
    let mut dlon = to.lon_rad - from.lon_rad;
    if dlon > std::f64::consts::PI {
        dlon -= 2.0 * std::f64::consts::PI;
    } else if dlon < -std::f64::consts::PI {
        dlon += 2.0 * std::f64::consts::PI;
    }
    Vector3::new(
        (to.lat_rad - from.lat_rad) * (rm + from.h_m),
        dlon * (rn + from.h_m) * from.lat_rad.cos(),
        -(to.h_m - from.h_m),
    )
}

/// Geodetic → ECEF (m), Groves eq. 2.112.
pub fn geodetic_to_ecef(pos: &Geodetic) -> Vector3<f64> {
    let (_, rn) = radii(pos.lat_rad);
    let (sl, cl) = pos.lat_rad.sin_cos();
    let (so, co) = pos.lon_rad.sin_cos();
    Vector3::new((rn + pos.h_m) * cl * co, (rn + pos.h_m) * cl * so, ((1.0 - WGS84_E2) * rn + pos.h_m) * sl)
}

/// ECEF → geodetic by Bowring's method followed by Newton refinement (sub-millimetre
/// everywhere outside the Earth's core).
pub fn ecef_to_geodetic(r: &Vector3<f64>) -> Geodetic {
    let p = (r.x * r.x + r.y * r.y).sqrt();
    let lon = r.y.atan2(r.x);
    let ep2 = WGS84_E2 / (1.0 - WGS84_E2);
    let theta = (r.z * WGS84_A_M).atan2(p * WGS84_B_M);
    let (st, ct) = theta.sin_cos();
    let mut lat = (r.z + ep2 * WGS84_B_M * st * st * st).atan2(p - WGS84_E2 * WGS84_A_M * ct * ct * ct);
    let mut h = 0.0;
    for _ in 0..3 {
        let (_, rn) = radii(lat);
        let (sl, cl) = lat.sin_cos();
        h = if cl.abs() > 1e-10 { p / cl - rn } else { r.z.abs() / sl.abs() - rn * (1.0 - WGS84_E2) };
        lat = r.z.atan2(p * (1.0 - WGS84_E2 * rn / (rn + h)));
    }
    Geodetic::new(lat, lon, h)
}

/// Rotation from the navigation frame (NED) to ECEF, C_n^e (Groves eq. 2.150 transposed).
pub fn c_ne(lat_rad: f64, lon_rad: f64) -> Matrix3<f64> {
    let (sl, cl) = lat_rad.sin_cos();
    let (so, co) = lon_rad.sin_cos();
    Matrix3::new(-sl * co, -so, -cl * co, -sl * so, co, -cl * so, cl, 0.0, -sl)
}

/// The n→e rotation as a quaternion q_n^e (used by the quaternion position update).
pub fn q_ne(lat_rad: f64, lon_rad: f64) -> UnitQuaternion<f64> {
    // C_n^e = R_z(λ) · R_y(−φ − π/2).
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), lon_rad)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -lat_rad - std::f64::consts::FRAC_PI_2)
}

/// Latitude and longitude (rad) from q_n^e (inverse of [`q_ne`]).
pub fn lat_lon_from_q_ne(q: &UnitQuaternion<f64>) -> (f64, f64) {
    let c = q.to_rotation_matrix();
    let m = c.matrix();
    // Third column of C_n^e is the "down" axis in e: [−cφ cλ, −cφ sλ, −sφ].
    let lat = (-m[(2, 2)]).atan2((m[(0, 2)] * m[(0, 2)] + m[(1, 2)] * m[(1, 2)]).sqrt());
    // Second column is "east": [−sλ, cλ, 0].
    let lon = (-m[(0, 1)]).atan2(m[(1, 1)]);
    (lat, lon)
}

/// GNSS fixes differenced on the ellipsoid (kept here, beside [`ned_difference`]).
impl GnssFix {
    /// The mean antenna velocity from `earlier` to this fix, NED (m/s), and its 1σ per axis
    /// √(σ_a² + σ_b²)/Δt from the two position σ (errors taken as independent). Δt = t − t_earlier
    /// must be > 0; the caller bounds it.
    pub fn velocity_since(&self, earlier: &GnssFix) -> (Vector3<f64>, Vector3<f64>) {
        let dt = self.t_s - earlier.t_s;
        let var = earlier.pos_std_m.component_mul(&earlier.pos_std_m)
            + self.pos_std_m.component_mul(&self.pos_std_m);
        (ned_difference(&earlier.pos, &self.pos) / dt, var.map(f64::sqrt) / dt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// ∂ω_in^n/∂δr against central differences of ω_ie^n + ω_en^n: the height column
    /// (δr_D = −δh) to 1e-6 relative, the north column (δφ = δr_N/(R_M + h)) to 1 % (the
    /// change of R_M and R_N with latitude, relative e² sin φ cos φ ≈ 3e-3, is neglected by
    /// design), the east column zero. The entries are ~1e-12 rad/s/m, far below what the process
    /// Jacobian check resolves in Φ, so they are checked here one by one.
    #[test]
    fn d_omega_in_d_pos_matches_central_differences() {
        let vel = Vector3::new(15.0, -12.0, 0.3);
        for (lat, h) in [(0.6, 3000.0), (-1.1, -50.0), (0.05, 800.0)] {
            let pos = Geodetic { lat_rad: lat, lon_rad: 0.3, h_m: h };
            let w = |p: &Geodetic| omega_ie_n(p.lat_rad) + omega_en_n(p, &vel);
            let j = d_omega_in_d_pos(&pos, &vel);
            let (rm, _) = radii(lat);
            let step_m = 10.0;
            let dphi = step_m / (rm + h);
            let north = (w(&Geodetic { lat_rad: lat + dphi, ..pos })
                - w(&Geodetic { lat_rad: lat - dphi, ..pos }))
                / (2.0 * step_m);
            // δr_D = +step is δh = −step.
            let down = (w(&Geodetic { h_m: h - step_m, ..pos }) - w(&Geodetic { h_m: h + step_m, ..pos }))
                / (2.0 * step_m);
            // The neglected radius change gives the north column an absolute error of up to
            // 1 % of its largest entry (∂ω_E/∂r_N, −v_N ∂(1/(R_M + h))/∂φ, is 0 in the model).
            let north_tol = 1e-2 * north.amax();
            for i in 0..3 {
                let close = |a: f64, b: f64, rel: f64| (a - b).abs() <= rel * b.abs().max(1e-300);
                assert!(
                    (j[(i, 0)] - north[i]).abs() <= north_tol,
                    "({lat}, {h}): ∂ω_{i}/∂r_N {} vs {}",
                    j[(i, 0)],
                    north[i]
                );
                assert!(
                    close(j[(i, 2)], down[i], 1e-6),
                    "({lat}, {h}): ∂ω_{i}/∂r_D {} vs {}",
                    j[(i, 2)],
                    down[i]
                );
                assert_eq!(j[(i, 1)], 0.0);
            }
        }
    }

    /// ∂ω_in^n/∂δv^n against differences of ω_en^n, which is linear in v (so the differences
    /// are exact up to rounding): 1e-9 relative, entry by entry.
    #[test]
    fn d_omega_in_d_vel_matches_differences() {
        for (lat, h) in [(0.6, 3000.0), (-1.1, -50.0), (0.05, 800.0)] {
            let pos = Geodetic { lat_rad: lat, lon_rad: -2.0, h_m: h };
            let vel = Vector3::new(15.0, -12.0, 0.3);
            let j = d_omega_in_d_vel(&pos);
            for k in 0..3 {
                let step = Vector3::ith(k, 1.0);
                let col = (omega_en_n(&pos, &(vel + step)) - omega_en_n(&pos, &(vel - step))) / 2.0;
                for i in 0..3 {
                    let (a, b) = (j[(i, k)], col[i]);
                    assert!(
                        (a - b).abs() <= 1e-9 * b.abs() + 1e-25,
                        "({lat}, {h}): ∂ω_{i}/∂v_{k} {a} vs {b}"
                    );
                }
            }
        }
    }

    /// Two fixes 2 s apart, the second 10 m north and 4 m up of the first: 5 m/s north and
    /// −2 m/s down, and σ = √(σ_a² + σ_b²)/Δt per axis.
    #[test]
    fn velocity_since_has_its_known_answer() {
        let a = GnssFix {
            t_s: 100.0,
            pos: Geodetic { lat_rad: 0.5, lon_rad: 1.0, h_m: 20.0 },
            pos_std_m: Vector3::new(0.3, 0.4, 1.0),
            vel_n: None,
            vel_std_mps: None,
            quality: None,
        };
        let b = GnssFix {
            t_s: 102.0,
            pos: offset_ned(&a.pos, &Vector3::new(10.0, 0.0, -4.0)),
            pos_std_m: Vector3::new(0.4, 0.3, 2.0),
            ..a
        };
        let (v, s) = b.velocity_since(&a);
        assert!((v - Vector3::new(5.0, 0.0, -2.0)).norm() < 1e-6, "{v}");
        assert!((s - Vector3::new(0.25, 0.25, 5f64.sqrt() / 2.0)).norm() < 1e-12, "{s}");
    }

    /// Normal gravity at 3000 m on the equator against NIMA TR8350.2's published constants
    /// (γ_e = 9.7803253359 m/s², m = 0.00344978650684, f = 1/298.257223563): γ_e [1 −
    /// 2(1 + f + m) h/a + 3h²/a²]. Its second-order term (≈ 6.5e-6 m/s² here) and m (≈ 3e-5
    /// m/s² through the first-order term) are far above the tolerance.
    #[test]
    fn gravity_at_altitude_matches_the_published_constants() {
        let (a, f, m, h) = (6_378_137.0, 1.0 / 298.257_223_563, 0.003_449_786_506_84, 3000.0);
        let expected = 9.780_325_335_9 * (1.0 - 2.0 * (1.0 + f + m) * h / a + 3.0 * h * h / (a * a));
        assert!((gravity(0.0, h) - expected).abs() < 1e-9, "{} vs {expected}", gravity(0.0, h));
    }

    /// ∂γ/∂h against central differences of `gravity` (the doctest's check, which mutation
    /// runs do not execute), at three latitudes and heights: 1e-12 s⁻² of ≈ 3.1e-6.
    #[test]
    fn gravity_height_derivative_matches_central_differences() {
        for (lat, h) in [(0.7, 100.0), (0.0, 3000.0), (-1.3, -50.0)] {
            let numerical = (gravity(lat, h + 1.0) - gravity(lat, h - 1.0)) / 2.0;
            let d = gravity_height_derivative(lat, h);
            assert!((d - numerical).abs() < 1e-12, "({lat}, {h}): {d} vs {numerical}");
            assert!((-3.2e-6..-3.0e-6).contains(&d), "{d}");
        }
    }

    /// On the polar axis (p = 0, the branch for cos φ ≈ 0) the height is |z| − b and the
    /// latitude ±90°, for points above and below the ellipsoid.
    #[test]
    fn ecef_to_geodetic_on_the_polar_axis() {
        for (sign, h) in [(1.0, 0.0), (1.0, 1234.5), (-1.0, 250.0), (-1.0, -80.0)] {
            let r = Vector3::new(0.0, 0.0, sign * (WGS84_B_M + h));
            let g = ecef_to_geodetic(&r);
            assert!((g.lat_rad - sign * std::f64::consts::FRAC_PI_2).abs() < 1e-15, "{g:?}");
            assert!((g.h_m - h).abs() < 1e-6, "{sign}, {h}: {}", g.h_m);
            // And back.
            assert!((geodetic_to_ecef(&g) - r).norm() < 1e-6);
        }
    }

    /// `LatTrig::near` agrees with sin and cos evaluated afresh to a few ulp, on the series
    /// path (|δ| < 1e-4 rad, up to its edge, where the truncated terms are largest) and on the
    /// fresh path (large offsets), across the equator and from a latitude close to it.
    #[test]
    fn lat_trig_near_matches_fresh_sin_and_cos() {
        let mut cases = Vec::new();
        for phi in [0.7, -1.2, 1.5, 0.0, 5e-5, -3e-5] {
            for d in [9.9e-5, -9.9e-5, 3e-5, 1e-7, -1e-9, 0.0, 0.3, -1.0] {
                cases.push((phi, phi + d));
            }
        }
        // From 5e-5 rad to 1e-9 rad: δ ≈ −5e-5 is on the series path (a ratio of the two
        // latitudes, 2e-5, would be too).
        cases.push((5e-5, 1e-9));
        for (phi, lat) in cases {
            let near = LatTrig::new(phi).near(lat);
            let fresh = LatTrig::new(lat);
            assert_eq!(near.lat_rad, lat);
            assert!(
                (near.sin - fresh.sin).abs() < 1e-15 && (near.cos - fresh.cos).abs() < 1e-15,
                "{phi} → {lat}: sin {} vs {}, cos {} vs {}",
                near.sin,
                fresh.sin,
                near.cos,
                fresh.cos
            );
        }
    }

    #[test]
    fn radii_at_equator_and_pole() {
        let (rm, rn) = radii(0.0);
        assert_relative_eq!(rn, 6_378_137.0, epsilon = 1e-6);
        assert_relative_eq!(rm, 6_335_439.327_083, epsilon = 1e-3);
        let (rm, rn) = radii(std::f64::consts::FRAC_PI_2);
        // At the pole both equal a²/b = 6 399 593.6259 m.
        assert_relative_eq!(rm, 6_399_593.625_8, epsilon = 1e-3);
        assert_relative_eq!(rn, 6_399_593.625_8, epsilon = 1e-3);
    }

    #[test]
    fn somigliana_gravity_published_values() {
        // NIMA TR8350.2: γ_e = 9.7803253359, γ_p = 9.8321849378 m/s².
        assert_relative_eq!(gravity(0.0, 0.0), 9.780_325_335_9, epsilon = 1e-9);
        assert_relative_eq!(gravity(std::f64::consts::FRAC_PI_2, 0.0), 9.832_184_937_8, epsilon = 1e-9);
        // TR8350.2 eq. 4-1 in its other published form, γ = γ_e (1 + k sin²φ)/√(1 − e² sin²φ)
        // with k = 0.00193185265241: 9.806 197 7 m/s² at 45°.
        let s2 = 0.5f64;
        let reference =
            9.780_325_335_9 * (1.0 + 0.001_931_852_652_41 * s2) / (1.0 - 0.006_694_379_990_14 * s2).sqrt();
        assert_relative_eq!(gravity(45f64.to_radians(), 0.0), reference, epsilon = 1e-9);
        assert_relative_eq!(gravity(45f64.to_radians(), 0.0), 9.806_197_7, epsilon = 1e-7);
        // Free-air gradient ≈ −3.086e-6 s⁻² near the surface.
        let grad = (gravity(0.5, 100.0) - gravity(0.5, 0.0)) / 100.0;
        assert_relative_eq!(grad, -3.086e-6, epsilon = 0.01e-6);
    }

    #[test]
    fn ecef_round_trip() {
        for &(lat, lon, h) in
            &[(0.0, 0.0, 0.0), (44.23, -76.47, 40.0), (89.9, 170.0, 5000.0), (-33.9, 151.2, -20.0)]
        {
            let p = Geodetic::from_deg(lat, lon, h);
            let q = ecef_to_geodetic(&geodetic_to_ecef(&p));
            assert_relative_eq!(p.lat_rad, q.lat_rad, epsilon = 1e-11);
            assert_relative_eq!(p.lon_rad, q.lon_rad, epsilon = 1e-11);
            assert_relative_eq!(p.h_m, q.h_m, epsilon = 1e-5);
        }
        // Published: the equator/Greenwich point is at (a, 0, 0).
        let e = geodetic_to_ecef(&Geodetic::new(0.0, 0.0, 0.0));
        assert_relative_eq!(e.x, WGS84_A_M, epsilon = 1e-6);
    }

    #[test]
    fn q_ne_matches_c_ne_and_inverts() {
        let (lat, lon) = (0.7, -1.3);
        let q = q_ne(lat, lon);
        let c = c_ne(lat, lon);
        assert_relative_eq!(*q.to_rotation_matrix().matrix(), c, epsilon = 1e-12);
        let (la, lo) = lat_lon_from_q_ne(&q);
        assert_relative_eq!(la, lat, epsilon = 1e-12);
        assert_relative_eq!(lo, lon, epsilon = 1e-12);
    }

    #[test]
    fn ned_difference_inverts_offset() {
        let p = Geodetic::from_deg(44.2, -76.5, 40.0);
        let d = Vector3::new(12.0, -7.5, 1.25);
        let q = offset_ned(&p, &d);
        assert_relative_eq!(ned_difference(&p, &q), d, epsilon = 1e-9);
    }

    /// The NED metres of a small geodetic step exactly: C_e^n (r_e(p + δ) − r_e(p)), to
    /// second order in δ (≈ 10⁻⁷ m for the steps below).
    fn exact_ned(p: &Geodetic, dlat: f64, dlon: f64, dh: f64) -> Vector3<f64> {
        let q = Geodetic::new(p.lat_rad + dlat, p.lon_rad + dlon, p.h_m + dh);
        c_ne(p.lat_rad, p.lon_rad).transpose() * (geodetic_to_ecef(&q) - geodetic_to_ecef(p))
    }

    /// D_R maps (δφ, δλ, δh) to the NED metres of the ECEF step, column by column, and D_R⁻¹
    /// is its inverse (D_R D_R⁻¹ = I to rounding); at points off the equator, below and above
    /// the ellipsoid.
    #[test]
    fn dr_and_dr_inv_map_geodetic_steps_to_ned_metres() {
        for (lat, lon, h) in [(0.6, 0.3, 3000.0), (-1.1, -2.0, -50.0), (0.05, 3.0, 800.0)] {
            let p = Geodetic::new(lat, lon, h);
            let (d, di) = (dr(&p), dr_inv(&p));
            for (k, step) in
                [Vector3::new(1e-7, 0.0, 0.0), Vector3::new(0.0, 1e-7, 0.0), Vector3::new(0.0, 0.0, 0.5)]
                    .iter()
                    .enumerate()
            {
                let exact = exact_ned(&p, step.x, step.y, step.z);
                let mapped = d * step;
                assert!((mapped - exact).norm() < 1e-6, "{p:?}, column {k}: {mapped} vs {exact}");
            }
            assert_relative_eq!(d * di, Matrix3::identity(), epsilon = 1e-15);
        }
    }

    /// offset_ned moves by the NED metres it is given (against the ECEF step), and
    /// offset_ned_with with the same radii is the same function.
    #[test]
    fn offset_ned_moves_by_its_ned_metres() {
        for (lat, lon, h) in [(0.6, 0.3, 3000.0), (-1.1, -2.0, -50.0)] {
            let p = Geodetic::new(lat, lon, h);
            let d = Vector3::new(0.7, -0.4, 0.25);
            let q = offset_ned(&p, &d);
            let exact = exact_ned(&p, q.lat_rad - p.lat_rad, q.lon_rad - p.lon_rad, q.h_m - p.h_m);
            assert!((exact - d).norm() < 1e-6, "{p:?}: {exact} vs {d}");
            let (rm, rn) = radii(lat);
            assert_eq!(offset_ned_with(&p, &d, rm, rn, lat.cos()), q);
        }
    }

    /// ned_difference takes the short way across the antimeridian, in both directions, and
    /// gives the ECEF step's NED metres.
    #[test]
    fn ned_difference_wraps_the_longitude() {
        use std::f64::consts::PI;
        let dl = 2e-7;
        for (from_lon, to_lon) in [(PI - 1e-7, -PI + 1e-7), (-PI + 1e-7, PI - 1e-7), (0.3, 0.3 + dl)] {
            let from = Geodetic::new(0.6, from_lon, 100.0);
            let to = Geodetic::new(0.6 + 1e-7, to_lon, 101.0);
            let step = (to_lon - from_lon + 3.0 * PI).rem_euclid(2.0 * PI) - PI;
            assert!(step.abs() < 1e-6);
            let exact = exact_ned(&from, 1e-7, step, 1.0);
            let d = ned_difference(&from, &to);
            assert!((d - exact).norm() < 1e-6, "{from_lon} → {to_lon}: {d} vs {exact}");
        }
    }

    /// Gravity points down with the magnitude of [`gravity`].
    #[test]
    fn gravity_n_points_down() {
        let p = Geodetic::new(0.6, 0.3, 250.0);
        assert_eq!(gravity_n(&p), Vector3::new(0.0, 0.0, gravity(0.6, 250.0)));
    }

    /// Geodetic → ECEF at points whose coordinates are known in closed form: the poles at
    /// ±(b + h) on the axis, the equator at 90° east at (0, a + h, 0), and a point at 45° N,
    /// 45° E, h = 0: x = y = R_N / 2, z = (1 − e²) R_N / √2, R_N = a/√(1 − e²/2).
    #[test]
    fn geodetic_to_ecef_known_points() {
        use std::f64::consts::FRAC_PI_2;
        let north = geodetic_to_ecef(&Geodetic::new(FRAC_PI_2, 0.4, 10.0));
        assert!(north.x.abs() < 1e-9 && north.y.abs() < 1e-9, "{north}");
        assert_relative_eq!(north.z, WGS84_B_M + 10.0, epsilon = 1e-8);
        let south = geodetic_to_ecef(&Geodetic::new(-FRAC_PI_2, 0.0, 0.0));
        assert_relative_eq!(south.z, -WGS84_B_M, epsilon = 1e-8);
        let east = geodetic_to_ecef(&Geodetic::new(0.0, FRAC_PI_2, 100.0));
        assert!(east.x.abs() < 1e-8 && east.z.abs() < 1e-9, "{east}");
        assert_relative_eq!(east.y, WGS84_A_M + 100.0, epsilon = 1e-8);
        let q = std::f64::consts::FRAC_PI_4;
        let rn = WGS84_A_M / (1.0 - WGS84_E2 / 2.0).sqrt();
        let mid = geodetic_to_ecef(&Geodetic::new(q, q, 0.0));
        assert_relative_eq!(
            mid,
            Vector3::new(rn / 2.0, rn / 2.0, (1.0 - WGS84_E2) * rn / 2f64.sqrt()),
            epsilon = 1e-7
        );
    }
}

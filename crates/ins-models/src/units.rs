//! Units: factors from the units of configuration files and data sheets to SI (rad, s, m/s²),
//! the one definition used by every crate (`x_deg * DEG` is radians, `x_rad / DEG` degrees),
//! with the other shared constants of units (standard gravity, the GPS week). The WGS84 Earth
//! constants (Earth rate, radii) are in [`crate::earth`].

/// Degrees → radians (π/180).
pub const DEG: f64 = std::f64::consts::PI / 180.0;
/// Radians → degrees (180/π).
pub const DEG_PER_RAD: f64 = 180.0 / std::f64::consts::PI;
/// deg/√h → rad/√s (angle random walk): π/180 / √3600.
pub const DEG_PER_SQRT_H: f64 = DEG / 60.0;
/// m/s/√h → m/s/√s (velocity random walk): 1/√3600.
pub const MPS_PER_SQRT_H: f64 = 1.0 / 60.0;
/// deg/h → rad/s (gyro bias).
pub const DEG_PER_H: f64 = DEG / 3600.0;
/// mGal → m/s² (accelerometer bias).
pub const MGAL: f64 = 1e-5;
/// ppm → 1 (scale factors).
pub const PPM: f64 = 1e-6;
/// Standard gravity g₀ (m/s², CGPM 1901): the `g` unit of accelerometer data and the gravity
/// assumed where no position is known.
pub const STANDARD_GRAVITY_MPS2: f64 = 9.80665;
/// Seconds in a GPS week (7 × 86 400 s): GPS week and second-of-week time stamps.
pub const SECONDS_PER_WEEK: f64 = 604_800.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_factors_convert_to_si() {
        assert!((180.0 * DEG - std::f64::consts::PI).abs() < 1e-15);
        assert!((3600.0 * DEG_PER_H - DEG).abs() < 1e-18);
        assert!((60.0 * DEG_PER_SQRT_H - DEG).abs() < 1e-17);
        assert!((1.0f64.to_radians() - DEG).abs() < 1e-18);
        assert!((DEG * DEG_PER_RAD - 1.0).abs() < 1e-15);
    }
}

//! Navigation data types shared by the models, the measurements and the readers.
//!
//! Units are SI inside: radians, metres, seconds, m/s. Angles in degrees only appear at the
//! edges (readers, writers) and are converted there.

use estimator_core::Timed;
use nalgebra::{UnitQuaternion, Vector3};

/// Geodetic position on the WGS84 ellipsoid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    /// Geodetic latitude (rad).
    pub lat_rad: f64,
    /// Longitude (rad).
    pub lon_rad: f64,
    /// Height above the WGS84 ellipsoid (m).
    pub h_m: f64,
}

impl Geodetic {
    /// A position from latitude and longitude in radians and ellipsoidal height in metres.
    pub const fn new(lat_rad: f64, lon_rad: f64, h_m: f64) -> Self {
        Self { lat_rad, lon_rad, h_m }
    }

    /// A position from latitude and longitude in degrees and ellipsoidal height in metres.
    pub fn from_deg(lat_deg: f64, lon_deg: f64, h_m: f64) -> Self {
        Self::new(lat_deg.to_radians(), lon_deg.to_radians(), h_m)
    }

    /// `[lat, lon, h]` as a vector (rad, rad, m).
    pub fn to_vector(&self) -> Vector3<f64> {
        Vector3::new(self.lat_rad, self.lon_rad, self.h_m)
    }

    /// True when all three coordinates are finite.
    pub fn is_finite(&self) -> bool {
        self.lat_rad.is_finite() && self.lon_rad.is_finite() && self.h_m.is_finite()
    }
}

/// Position, velocity and attitude of the IMU centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pva {
    /// Geodetic position of the IMU centre.
    pub pos: Geodetic,
    /// Velocity relative to the Earth in the navigation frame, north-east-down (m/s).
    pub vel_n: Vector3<f64>,
    /// Attitude: rotation from body (FRD) to navigation (NED), `q_b^n`.
    pub q_bn: UnitQuaternion<f64>,
}

/// One IMU sample as increments over `(t - dt, t]`, body axes FRD, already compensated or raw
/// depending on context (the type does not say; the field that holds it does).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuIncrement {
    /// End of the interval, GPS seconds (monotonic f64).
    pub t_s: f64,
    /// Length of the interval (s), > 0.
    pub dt_s: f64,
    /// Angular increment Δθ (rad), body FRD.
    pub dtheta_rad: Vector3<f64>,
    /// Velocity increment Δv (m/s), body FRD.
    pub dvel_mps: Vector3<f64>,
}

impl ImuIncrement {
    /// A zero-motion sample (used as the "previous" sample before the first one).
    pub fn zero(t_s: f64, dt_s: f64) -> Self {
        Self { t_s, dt_s, dtheta_rad: Vector3::zeros(), dvel_mps: Vector3::zeros() }
    }

    /// Split this interval at time `t_split_s` (strictly inside `(t_s - dt_s, t_s)`), assuming
    /// constant rates over the interval: the first part gets the fraction
    /// `λ = (t_split - t_start) / dt` of the increments, the second part the rest.
    pub fn split_at(&self, t_split_s: f64) -> (ImuIncrement, ImuIncrement) {
        let t_start = self.t_s - self.dt_s;
        let lambda = ((t_split_s - t_start) / self.dt_s).clamp(0.0, 1.0);
        let first = ImuIncrement {
            t_s: t_split_s,
            dt_s: t_split_s - t_start,
            dtheta_rad: self.dtheta_rad * lambda,
            dvel_mps: self.dvel_mps * lambda,
        };
        let second = ImuIncrement {
            t_s: self.t_s,
            dt_s: self.t_s - t_split_s,
            dtheta_rad: self.dtheta_rad - first.dtheta_rad,
            dvel_mps: self.dvel_mps - first.dvel_mps,
        };
        (first, second)
    }

    /// Angular rate ω = Δθ/dt (rad/s).
    pub fn omega_radps(&self) -> Vector3<f64> {
        self.dtheta_rad / self.dt_s
    }

    /// Specific force f = Δv/dt (m/s²).
    pub fn specific_force_mps2(&self) -> Vector3<f64> {
        self.dvel_mps / self.dt_s
    }
}

/// One GNSS position (and optionally velocity) solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssFix {
    /// GPS time (s).
    pub t_s: f64,
    /// Antenna position, ellipsoidal height (undulation already applied by the reader).
    pub pos: Geodetic,
    /// 1σ of the position, north/east/down (m), > 0 (floored by the reader).
    pub pos_std_m: Vector3<f64>,
    /// Antenna velocity NED (m/s), when the source has it.
    pub vel_n: Option<Vector3<f64>>,
    /// 1σ of the velocity NED (m/s), when the source has it.
    pub vel_std_mps: Option<Vector3<f64>>,
    /// Solution quality flag of the source (RTKLIB Q: 1 fix, 2 float, 5 single, …), if any.
    pub quality: Option<u8>,
}

impl Timed for GnssFix {
    fn t_s(&self) -> f64 {
        self.t_s
    }
}

/// One epoch of a reference trajectory (truth), IMU centre unless the source says otherwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferencePoint {
    /// GPS time (s).
    pub t_s: f64,
    /// Position.
    pub pos: Geodetic,
    /// Velocity NED (m/s), if the reference has it.
    pub vel_n: Option<Vector3<f64>>,
    /// Roll, pitch, yaw ZYX (rad), if the reference has attitude.
    pub rpy_rad: Option<Vector3<f64>>,
}

/// Vehicle speed from an odometer / OBD-II (m/s), forward positive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedSample {
    /// GPS time (s).
    pub t_s: f64,
    /// Forward speed (m/s).
    pub speed_mps: f64,
}

impl Timed for SpeedSample {
    fn t_s(&self) -> f64 {
        self.t_s
    }
}

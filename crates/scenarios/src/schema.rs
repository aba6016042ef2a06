//! The navfuse scenario file: what a YAML scenario holds, with units in every key name.
//!
//! ```yaml
//! name: kingston-parity
//! gps_week: 1485
//! data:
//!   imu: { format: kfgins, path: imu.txt, rate_hz: 200 }
//!   gnss: { format: kfgins, path: gnss.txt }
//!   reference: { format: kfgins_nav, path: truth.nav }
//! time: { start_s: 456300.0 }
//! imu_model:
//!   arw_deg_per_sqrt_h: [0.003, 0.003, 0.003]
//!   vrw_m_per_s_per_sqrt_h: [0.03, 0.03, 0.03]
//!   gyro_bias_std_deg_per_h: [0.027, 0.027, 0.027]
//!   accel_bias_std_mgal: [15, 15, 15]
//!   gyro_scale_std_ppm: [300, 300, 300]
//!   accel_scale_std_ppm: [300, 300, 300]
//!   corr_time_h: 4.0
//! initial:
//!   position_lat_lon_deg_h_m: [30.4447873701, 114.4718632047, 20.899]
//!   velocity_ned_mps: [0, 0, 0]
//!   attitude_rpy_deg: [0.854, -2.0345, 185.696]
//!   std:
//!     position_ned_m: [0.1, 0.1, 0.2]
//!     velocity_ned_mps: [0.05, 0.05, 0.05]
//!     attitude_rpy_deg: [0.5, 0.5, 1.0]
//! measurements:
//!   - gnss_position: { lever_arm_m: [0.136, -0.301, -0.184] }
//! output: { every_n_epochs: 1 }
//! ```
//!
//! Unknown keys are rejected everywhere; relative paths are relative to the scenario file.

use crate::readers::{GnssSource, ImuSource, ReferenceSource, SpeedSource};
use ins_models::mechanization::PositionMethod;
use measurements::InsMeasurement;
use serde::{Deserialize, Serialize};

/// A complete scenario.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (used in tables and default output directories).
    #[serde(default)]
    pub name: Option<String>,
    /// Free text.
    #[serde(default)]
    pub description: Option<String>,
    /// GPS week written in `solution.nav` (KF-GINS writes 0 when it does not know it).
    #[serde(default)]
    pub gps_week: u32,
    /// Data sources.
    pub data: DataSources,
    /// Processing interval and time alignment.
    #[serde(default)]
    pub time: TimeConfig,
    /// IMU error model and mechanization options.
    pub imu_model: ImuModelConfig,
    /// Initial state and its uncertainty.
    pub initial: InitialConfig,
    /// Measurement plug-ins, by registered name.
    #[serde(default)]
    pub measurements: Vec<Box<dyn InsMeasurement>>,
    /// Simulated GNSS outages (the command line's `--gnss-outages` wins).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gnss_outages: Option<crate::outages::OutageSchedule>,
    /// Outputs.
    #[serde(default)]
    pub output: OutputConfig,
}

/// The data sources of a scenario.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataSources {
    /// The IMU (required).
    pub imu: ImuSource,
    /// GNSS solutions.
    #[serde(default)]
    pub gnss: Option<GnssSource>,
    /// Reference trajectory for evaluation.
    #[serde(default)]
    pub reference: Option<ReferenceSource>,
    /// Vehicle speed (odometer / OBD-II).
    #[serde(default)]
    pub speed: Option<SpeedSource>,
}

/// Processing interval and time alignment.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeConfig {
    /// First IMU epoch to process (s, GPS seconds of week); default: the first in the file.
    #[serde(default)]
    pub start_s: Option<f64>,
    /// Last IMU epoch to process (s); default: to the end of the file.
    #[serde(default)]
    pub end_s: Option<f64>,
    /// Two epochs closer than this are the same (s).
    #[serde(default = "default_tolerance")]
    pub tolerance_s: f64,
}

fn default_tolerance() -> f64 {
    1e-3
}

impl Default for TimeConfig {
    fn default() -> Self {
        Self { start_s: None, end_s: None, tolerance_s: default_tolerance() }
    }
}

fn default_true() -> bool {
    true
}

/// IMU error model, in the units of the key names (converted once on load).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuModelConfig {
    /// Position update method of the mechanization.
    #[serde(default)]
    pub position_method: PositionMethod,
    /// Estimate gyro and accelerometer biases (6 states).
    #[serde(default = "default_true")]
    pub estimate_biases: bool,
    /// Estimate gyro and accelerometer scale factors (6 states).
    #[serde(default = "default_true")]
    pub estimate_scale_factors: bool,
    /// Angular random walk (deg/√h) per axis.
    pub arw_deg_per_sqrt_h: [f64; 3],
    /// Velocity random walk (m/s/√h) per axis.
    pub vrw_m_per_s_per_sqrt_h: [f64; 3],
    /// Gyro bias Gauss–Markov std (deg/h).
    pub gyro_bias_std_deg_per_h: [f64; 3],
    /// Accelerometer bias Gauss–Markov std (mGal; 1 mGal = 1e-5 m/s²).
    pub accel_bias_std_mgal: [f64; 3],
    /// Gyro scale-factor std (ppm).
    #[serde(default)]
    pub gyro_scale_std_ppm: [f64; 3],
    /// Accelerometer scale-factor std (ppm).
    #[serde(default)]
    pub accel_scale_std_ppm: [f64; 3],
    /// Correlation time of all Gauss–Markov processes (h).
    pub corr_time_h: f64,
}

/// How the initial state is set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialMode {
    /// Position, velocity and attitude given in the scenario.
    #[default]
    Given,
    /// Position, velocity and attitude from the reference trajectory at the start epoch.
    Reference,
}

/// The initial state.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialConfig {
    /// How the initial PVA is obtained.
    #[serde(default)]
    pub mode: InitialMode,
    /// Latitude (deg), longitude (deg), ellipsoidal height (m) of the IMU centre.
    #[serde(default)]
    pub position_lat_lon_deg_h_m: Option<[f64; 3]>,
    /// Velocity north, east, down (m/s).
    #[serde(default)]
    pub velocity_ned_mps: Option<[f64; 3]>,
    /// Roll, pitch, yaw (deg, ZYX).
    #[serde(default)]
    pub attitude_rpy_deg: Option<[f64; 3]>,
    /// Initial gyro bias (deg/h).
    #[serde(default)]
    pub gyro_bias_deg_per_h: [f64; 3],
    /// Initial accelerometer bias (mGal).
    #[serde(default)]
    pub accel_bias_mgal: [f64; 3],
    /// Initial gyro scale factor (ppm).
    #[serde(default)]
    pub gyro_scale_ppm: [f64; 3],
    /// Initial accelerometer scale factor (ppm).
    #[serde(default)]
    pub accel_scale_ppm: [f64; 3],
    /// Initial standard deviations.
    pub std: InitialStd,
}

/// Initial standard deviations (the IMU error ones default to the IMU model's).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialStd {
    /// Position N, E, D (m).
    pub position_ned_m: [f64; 3],
    /// Velocity N, E, D (m/s).
    pub velocity_ned_mps: [f64; 3],
    /// Attitude roll, pitch, yaw (deg) — the std of the attitude error φ.
    pub attitude_rpy_deg: [f64; 3],
    /// Gyro bias (deg/h); default: `imu_model.gyro_bias_std_deg_per_h`.
    #[serde(default)]
    pub gyro_bias_deg_per_h: Option<[f64; 3]>,
    /// Accelerometer bias (mGal); default: `imu_model.accel_bias_std_mgal`.
    #[serde(default)]
    pub accel_bias_mgal: Option<[f64; 3]>,
    /// Gyro scale factor (ppm); default: `imu_model.gyro_scale_std_ppm`.
    #[serde(default)]
    pub gyro_scale_ppm: Option<[f64; 3]>,
    /// Accelerometer scale factor (ppm); default: `imu_model.accel_scale_std_ppm`.
    #[serde(default)]
    pub accel_scale_ppm: Option<[f64; 3]>,
}

/// Outputs.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// Output directory (relative to the scenario file); the command line's `--out` wins.
    #[serde(default)]
    pub dir: Option<String>,
    /// Write one record every N IMU epochs (1 = every epoch, like KF-GINS).
    #[serde(default = "default_every")]
    pub every_n_epochs: u32,
}

fn default_every() -> u32 {
    1
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self { dir: None, every_n_epochs: 1 }
    }
}

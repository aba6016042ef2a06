//! Small simulated drives for tests, examples and benchmarks: the configuration they share
//! (start point and time, a 1 Hz GNSS, the IMU grade and rate, the truth rate) in one place,
//! so that a test states only what it changes.
//!
//! ```
//! use simulator::simulate::test_drives::{builtin_cut, TestDrive};
//! use simulator::simulate::trajectory::Segment::*;
//! let cfg = TestDrive::new("example", 7, vec![Static { duration_s: 20.0 }, Cruise { duration_s: 10.0 }])
//!     .heading_deg(120.0)
//!     .build();
//! assert_eq!(cfg.trajectory.segments.len(), 2);
//! // The built-in 1800 s drive cut after its first three segments, then a stop.
//! let cut = builtin_cut(3, &[Stop { duration_s: 8.0, brake_s: Some(6.0) }]);
//! assert_eq!(cut.trajectory.segments.len(), 4);
//! ```

use super::gnss_model::{GnssConfig, OdometerConfig};
use super::imu_model::{ImuConfig, ImuGrade};
use super::trajectory::{Segment, TrajectoryConfig};
use super::{InitialStdConfig, SimulationConfig};

/// Start of the test drives (Wuhan, as the built-in drive): latitude, longitude (deg), height (m).
pub const START_LAT_LON_DEG_H_M: [f64; 3] = [30.527_984, 114.355_671, 28.0];

/// GPS week of the test drives.
pub const GPS_WEEK: u32 = 2300;

/// First epoch of the test drives (s of the GPS week).
pub const START_SOW_S: f64 = 345_600.0;

/// A 1 Hz GNSS with white noise 0.3/0.3/0.6 m (N/E/D, also the reported std), no outage, no
/// outlier, no latency, the antenna at `lever_arm_m` (forward, right, down) from the IMU.
pub fn gnss_1hz(lever_arm_m: [f64; 3]) -> GnssConfig {
    GnssConfig {
        rate_hz: 1.0,
        pos_std_ned_m: [0.3, 0.3, 0.6],
        lever_arm_m,
        outages_start_duration_s: Vec::new(),
        outliers: None,
        latency_s: 0.0,
        correlated_error: None,
    }
}

/// The built-in drive ([`SimulationConfig::icm20602_drive_1800s`]) cut after its first `keep`
/// segments (the first is its 60 s static alignment; the tenth a stop), then `then`.
pub fn builtin_cut(keep: usize, then: &[Segment]) -> SimulationConfig {
    let mut cfg = SimulationConfig::icm20602_drive_1800s();
    cfg.trajectory.segments.truncate(keep);
    cfg.trajectory.segments.extend_from_slice(then);
    cfg
}

/// A simulation configuration built from `segments` and the shared defaults: ICM20602 at
/// 100 Hz, [`gnss_1hz`] with the antenna 0.5 m forward and 1.2 m up, no odometer, no
/// vibration, truth at 10 Hz, start at [`START_LAT_LON_DEG_H_M`], [`GPS_WEEK`] and
/// [`START_SOW_S`], heading 30°, from rest, a 1 s ramp, the default initial std.
#[derive(Debug, Clone)]
pub struct TestDrive(SimulationConfig);

impl TestDrive {
    /// The defaults with `name`, `seed` and `segments`.
    pub fn new(name: impl Into<String>, seed: u64, segments: Vec<Segment>) -> Self {
        Self(SimulationConfig {
            name: Some(name.into()),
            seed,
            gps_week: GPS_WEEK,
            start_sow_s: START_SOW_S,
            trajectory: TrajectoryConfig {
                imu_from_rear_axle_m: [0.0; 3],
                start_lat_lon_deg_h_m: START_LAT_LON_DEG_H_M,
                initial_heading_deg: 30.0,
                initial_speed_mps: 0.0,
                ramp_s: 1.0,
                segments,
            },
            imu: ImuConfig { rate_hz: 100.0, grade: Some(ImuGrade::Icm20602), params: None },
            gnss: Some(gnss_1hz([0.5, 0.0, -1.2])),
            odometer: None,
            vibration: None,
            baro: None,
            truth_rate_hz: 10.0,
            initial_std: InitialStdConfig::default(),
        })
    }

    /// IMU grade and rate (Hz).
    pub fn imu(mut self, grade: ImuGrade, rate_hz: f64) -> Self {
        self.0.imu = ImuConfig { rate_hz, grade: Some(grade), params: None };
        self
    }

    /// Initial heading (deg from north).
    pub fn heading_deg(mut self, heading_deg: f64) -> Self {
        self.0.trajectory.initial_heading_deg = heading_deg;
        self
    }

    /// Speed at the start (m/s).
    pub fn initial_speed_mps(mut self, speed_mps: f64) -> Self {
        self.0.trajectory.initial_speed_mps = speed_mps;
        self
    }

    /// Start point (deg, deg, m) and first epoch (s of the week).
    pub fn start(mut self, lat_lon_deg_h_m: [f64; 3], start_sow_s: f64) -> Self {
        self.0.trajectory.start_lat_lon_deg_h_m = lat_lon_deg_h_m;
        self.0.start_sow_s = start_sow_s;
        self
    }

    /// GNSS antenna lever arm (forward, right, down, m).
    pub fn lever_arm_m(mut self, lever_arm_m: [f64; 3]) -> Self {
        if let Some(g) = self.0.gnss.as_mut() {
            g.lever_arm_m = lever_arm_m;
        }
        self
    }

    /// An odometer at `rate_hz` with white speed noise `speed_std_mps`.
    pub fn odometer(mut self, rate_hz: f64, speed_std_mps: f64) -> Self {
        self.0.odometer =
            Some(OdometerConfig { rate_hz, speed_std_mps, latency_s: 0.0, time_jitter_std_s: 0.0 });
        self
    }

    /// Initial-state std of the written scenario.
    pub fn initial_std(mut self, std: InitialStdConfig) -> Self {
        self.0.initial_std = std;
        self
    }

    /// The configuration.
    pub fn build(self) -> SimulationConfig {
        self.0
    }
}

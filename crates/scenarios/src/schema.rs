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
    /// Measurement plug-ins, by registered name, each optionally with `robust:` and
    /// `adaptive:` beside its name (`measurements::decorators`).
    #[serde(default, deserialize_with = "measurements::decorators::deserialize_list")]
    pub measurements: Vec<Box<dyn InsMeasurement>>,
    /// Static detector driving ZUPT/ZARU (its decisions go to the outputs and the summary).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub static_detector: Option<StaticDetectorSpec>,
    /// Simulated GNSS outages (the command line's `--gnss-outages` wins).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gnss_outages: Option<crate::outages::OutageSchedule>,
    /// Outputs.
    #[serde(default)]
    pub output: OutputConfig,
    /// Post-processing by a smoother (`smoother: { method: rts }` or `{ method: two_filter }`;
    /// `navfuse run --smooth`),
    /// see [`crate::smoothing`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smoother: Option<SmootherConfig>,
}

/// The smoother of a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SmootherConfig {
    /// The method.
    pub method: SmootherMethod,
    /// An update epoch whose smoothed correction exceeds this many forward σ on a component
    /// falls back to the forward solution (default 8; `smoother::SmootherOptions`). Too many
    /// fallbacks make the smoothed solution untrusted
    /// ([`crate::pipeline::smoothing::MAX_FALLBACK_SHARE`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disagreement_sigma: Option<f64>,
}

/// Smoothing methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SmootherMethod {
    /// Rauch–Tung–Striebel on the error-state filter (the `smoother` crate).
    Rts,
    /// Forward/backward combination: a second filter run in reverse time
    /// ([`crate::pipeline::backward`]), combined with the forward one by their covariances
    /// (`smoother::two_filter`).
    TwoFilter,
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
    /// Named sources read by registered formats (`measurements::sources`), which measurement
    /// plug-ins ask for by name (see [`crate::named_sources`]).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub sources: std::collections::BTreeMap<String, NamedSource>,
}

/// One named data source: a file and the registered format that reads it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedSource {
    /// The registered format (e.g. `timed_scalar`; `navfuse measurements` lists them).
    pub format: String,
    /// The file (relative to the scenario file; `${NAVFUSE_DATA}` is expanded).
    pub path: std::path::PathBuf,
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
    /// Propagate the covariance once every N IMU epochs (first-order accumulation of Φ and Q
    /// in between, always flushed before an update); 1 = every epoch (exact, the default).
    #[serde(default = "default_cov_every")]
    pub covariance_every_n_epochs: u32,
    /// An IMU gap (time without samples) longer than this is a dropout: the run coasts,
    /// inflates the covariance for the unmeasured motion and re-anchors on the GNSS (s);
    /// shorter gaps are bridged on the interpolated rates. Default: 5 × the nominal IMU
    /// interval (see `imu_gaps`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_imu_gap_s: Option<f64>,
    /// After a dropout that leaves the heading untrustworthy (or whose first GNSS fix is
    /// rejected), re-initialise position, velocity and heading from the next GNSS fixes
    /// (`imu_gaps::reanchor`). Default true; false only to study the coasting alone.
    #[serde(default = "default_true")]
    pub reanchor_after_dropout: bool,
}

fn default_cov_every() -> u32 {
    1
}

fn default_tolerance() -> f64 {
    1e-3
}

impl Default for TimeConfig {
    fn default() -> Self {
        Self {
            start_s: None,
            end_s: None,
            tolerance_s: default_tolerance(),
            covariance_every_n_epochs: 1,
            max_imu_gap_s: None,
            reanchor_after_dropout: true,
        }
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
    /// Adaptive process noise: bounded scales of Q's noise blocks
    /// (`ins_models::adaptive_q`; `{ method: sage_husa | iae, window, forgetting, bounds,
    /// blocks: [velocity, attitude, gyro_bias, accel_bias, gyro_scale, accel_scale] }`). Never
    /// beside an `adaptive:` measurement (the Q/R guard).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adaptive_q: Option<ins_models::adaptive_q::AdaptiveQSpec>,
}

/// How the initial state is set (SPEC §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialMode {
    /// The default: `given` when the scenario gives the position, the velocity and the
    /// attitude; otherwise static coarse alignment (as `coarse_alignment`, the static window
    /// ended before the vehicle moves) when the GNSS shows the vehicle at rest at the start, and
    /// in-motion alignment (`ins_models::in_motion_alignment`: heading from the GNSS course,
    /// pitch from the flight path and the along-track specific force, roll from levelling with
    /// the centripetal term, position and velocity from the GNSS with the lever arm) when it
    /// moves. The initial σ are at least the alignment's own.
    #[default]
    Auto,
    /// Position, velocity and attitude given in the scenario.
    Given,
    /// Position, velocity and attitude from the reference trajectory at the start epoch.
    Reference,
    /// (a) attitude zero; position given or from the first GNSS fix, velocity given or zero.
    ZeroAttitude,
    /// (b) static coarse alignment: roll/pitch by levelling, heading by gyrocompassing when the
    /// gyro allows it, else from the GNSS velocity once moving (`alignment.heading`).
    CoarseAlignment,
    /// Levelling on the first static samples (if any), heading from the GNSS velocity once
    /// moving (MEMS IMUs, where gyrocompassing is impossible).
    GnssHeading,
}

/// How the heading is found by a coarse alignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadingSource {
    /// Gyrocompassing when feasible, else the GNSS velocity once moving.
    #[default]
    Auto,
    /// Gyrocompassing only (an error when the gyro cannot sense the Earth rate).
    Gyrocompass,
    /// The GNSS velocity once moving.
    GnssVelocity,
}

/// Options of the alignment modes.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlignmentConfig {
    /// Length of static data used for levelling and gyrocompassing (s).
    #[serde(default = "default_static_window")]
    pub static_window_s: f64,
    /// Wait for the static detector's decision before collecting the window (needs
    /// `static_detector`); otherwise the first `static_window_s` of data are used.
    #[serde(default)]
    pub wait_for_static: bool,
    /// Heading source of `coarse_alignment`.
    #[serde(default)]
    pub heading: HeadingSource,
    /// GNSS speed above which the GNSS heading is taken (m/s).
    #[serde(default = "default_gnss_speed")]
    pub gnss_min_speed_mps: f64,
    /// Give up waiting after this long (s).
    #[serde(default = "default_max_wait")]
    pub max_wait_s: f64,
}

fn default_static_window() -> f64 {
    60.0
}
fn default_gnss_speed() -> f64 {
    3.0
}
fn default_max_wait() -> f64 {
    1800.0
}

impl Default for AlignmentConfig {
    fn default() -> Self {
        Self {
            static_window_s: default_static_window(),
            wait_for_static: false,
            heading: HeadingSource::Auto,
            gnss_min_speed_mps: default_gnss_speed(),
            max_wait_s: default_max_wait(),
        }
    }
}

/// Named static-detector presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DetectorPreset {
    /// Tactical-grade IMU at 10 Hz (calibrated on the Kingston drive).
    KingstonTactical,
    /// Vibrating MEMS IMU at 100 Hz (calibrated on the rtklibexplorer drive).
    Mems100hz,
}

/// The static detector of a scenario. Without a preset it configures itself from the
/// scenario's `imu_model` and the data's quiet stretches
/// ([`ins_models::static_detector::self_configuring`]); any threshold given overrides the
/// derived one. With a preset (or `window_s` and every threshold given) the thresholds are
/// fixed, as calibrated on that data set.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StaticDetectorSpec {
    /// Fixed thresholds calibrated on a data set (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<DetectorPreset>,
    /// Sliding window (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_s: Option<f64>,
    /// Tolerance on |mean |f| − g| (m/s²).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_norm_tol_mps2: Option<f64>,
    /// Maximum mean |ω| (deg/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gyro_norm_max_deg_per_s: Option<f64>,
    /// Maximum std of f in any direction (m/s²).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_std_max_mps2: Option<f64>,
    /// Maximum inter-axis covariance spread of f ((m/s²)²).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_cov_max_mps2_sq: Option<f64>,
    /// Continuous static time before a static decision (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_duration_s: Option<f64>,
    /// Sigma multiple of the self-configured tests (default 5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_sigma: Option<f64>,
    /// A static decision is taken at once when the filter's own speed is below this (m/s) or
    /// inside 3σ of its uncertainty: an IMU alone cannot tell a smooth cruise (or a smooth
    /// start from rest) from rest. Default 0.3 m/s, the highest speed a stop may be declared at
    /// (issue 13); a faster filter speed is a disagreement (see `scenarios::static_gate`).
    #[serde(default = "default_max_ins_speed")]
    pub max_ins_speed_mps: f64,
    /// When the detector has been static this long (s) and the filter still disagrees, ZUPT
    /// is applied with the std raised to |v|/3 (see `scenarios::static_gate`).
    #[serde(default = "default_resolve_after")]
    pub resolve_after_s: f64,
}

fn default_max_ins_speed() -> f64 {
    0.3
}

pub(crate) fn default_resolve_after() -> f64 {
    3.0
}

impl Default for StaticDetectorSpec {
    /// The self-configuring detector with the default gate.
    fn default() -> Self {
        Self {
            preset: None,
            window_s: None,
            accel_norm_tol_mps2: None,
            gyro_norm_max_deg_per_s: None,
            accel_std_max_mps2: None,
            accel_cov_max_mps2_sq: None,
            min_duration_s: None,
            k_sigma: None,
            max_ins_speed_mps: default_max_ins_speed(),
            resolve_after_s: default_resolve_after(),
        }
    }
}

/// A resolved detector configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DetectorChoice {
    /// Fixed thresholds.
    Fixed(ins_models::static_detector::StaticDetectorConfig),
    /// Self-configuring, with the given options.
    SelfConfiguring(ins_models::static_detector::self_configuring::SelfConfiguringOptions),
}

impl StaticDetectorSpec {
    /// The detector configuration: a preset or a full set of thresholds gives fixed thresholds
    /// (preset, then overrides); otherwise the detector configures itself, with the given
    /// thresholds as overrides.
    pub fn resolve(&self) -> Result<DetectorChoice, String> {
        use ins_models::static_detector::self_configuring::{SelfConfiguringOptions, ThresholdOverrides};
        use ins_models::static_detector::StaticDetectorConfig as C;
        for (key, v) in
            [("max_ins_speed_mps", self.max_ins_speed_mps), ("resolve_after_s", self.resolve_after_s)]
        {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("'{key}' must be > 0, got {v}"));
            }
        }
        let base = match self.preset {
            Some(DetectorPreset::KingstonTactical) => Some(C::kingston_tactical()),
            Some(DetectorPreset::Mems100hz) => Some(C::mems_100hz()),
            None => None,
        };
        let full = self.window_s.is_some()
            && self.accel_norm_tol_mps2.is_some()
            && self.gyro_norm_max_deg_per_s.is_some()
            && self.accel_std_max_mps2.is_some()
            && self.accel_cov_max_mps2_sq.is_some()
            && self.min_duration_s.is_some();
        if base.is_none() && !full {
            let d = SelfConfiguringOptions::default();
            let opts = SelfConfiguringOptions {
                window_s: self.window_s,
                min_duration_s: self.min_duration_s.unwrap_or(d.min_duration_s),
                k_sigma: self.k_sigma.unwrap_or(d.k_sigma),
                overrides: ThresholdOverrides {
                    accel_norm_tol_mps2: self.accel_norm_tol_mps2,
                    gyro_norm_max_deg_per_s: self.gyro_norm_max_deg_per_s,
                    accel_std_max_mps2: self.accel_std_max_mps2,
                    accel_cov_max_mps2_sq: self.accel_cov_max_mps2_sq,
                },
                ..d
            };
            opts.validate()?;
            return Ok(DetectorChoice::SelfConfiguring(opts));
        }
        let pick = |v: Option<f64>, b: Option<f64>| v.or(b).unwrap_or(f64::NAN);
        let cfg = C {
            window_s: pick(self.window_s, base.map(|b| b.window_s)),
            accel_norm_tol_mps2: pick(self.accel_norm_tol_mps2, base.map(|b| b.accel_norm_tol_mps2)),
            gyro_norm_max_deg_per_s: pick(
                self.gyro_norm_max_deg_per_s,
                base.map(|b| b.gyro_norm_max_deg_per_s),
            ),
            accel_std_max_mps2: pick(self.accel_std_max_mps2, base.map(|b| b.accel_std_max_mps2)),
            accel_cov_max_mps2_sq: pick(self.accel_cov_max_mps2_sq, base.map(|b| b.accel_cov_max_mps2_sq)),
            min_duration_s: pick(self.min_duration_s, base.map(|b| b.min_duration_s)),
        };
        cfg.validate()?;
        Ok(DetectorChoice::Fixed(cfg))
    }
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
    /// Options of the alignment modes.
    #[serde(default)]
    pub alignment: AlignmentConfig,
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
    /// Write `solution.csv` (every value and σ with a header).
    #[serde(default = "default_true")]
    pub csv: bool,
    /// Write `solution_imu_err.txt` (KF-GINS `IMU_ERR` layout).
    #[serde(default = "default_true")]
    pub imu_errors: bool,
}

fn default_every() -> u32 {
    1
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self { dir: None, every_n_epochs: 1, csv: true, imu_errors: true }
    }
}

/// The mode that is run: `auto` with the position, the velocity and the attitude all given is
/// `given` (what a scenario without `initial.mode` meant before `auto` existed).
pub fn effective_mode(i: &InitialConfig) -> InitialMode {
    let full =
        i.position_lat_lon_deg_h_m.is_some() && i.velocity_ned_mps.is_some() && i.attitude_rpy_deg.is_some();
    match i.mode {
        InitialMode::Auto if full => InitialMode::Given,
        m => m,
    }
}

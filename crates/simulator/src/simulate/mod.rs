//! Trajectory simulator for verification: a land-vehicle drive made of manoeuvre segments,
//! exact IMU increments on the rotating WGS84 Earth with a graded error model, GNSS position
//! fixes with noise, lever arm, outages and outliers, an odometer, and the files to process
//! them — KF-GINS text formats, a KF-GINS configuration and a navfuse scenario.
//!
//! - [`trajectory`]: the segments and the smooth [`trajectory::SegmentTrajectory`];
//! - [`imu_model`]: IMU grades, parameters and the error process;
//! - [`gnss_model`]: GNSS and odometer models;
//! - [`vibration`]: the vehicle's body vibration (what NHC and ZUPT neglect);
//! - [`writer`]: the output files;
//! - [`rng`]: the seeded generator (xoshiro256** + Box–Muller, no external crate).
//!
//! Everything is deterministic from [`SimulationConfig::seed`]; the IMU, GNSS and odometer
//! noises use separate random streams. Nothing is held per sample: the IMU is generated and
//! written sample by sample through a `BufWriter`.
//!
//! Times: the trajectory starts at t₀ = `start_sow_s` (GPS seconds of week `gps_week`); IMU
//! samples are the increments over (t_{k−1}, t_k] with t_k = t₀ + k/rate, k ≥ 1; the
//! filter starts at the first IMU epoch t₁, whose true state is the initial state written
//! into the configurations.
//!
//! ```no_run
//! use simulator::simulate::{simulate, SimulationConfig};
//! let cfg = SimulationConfig::icm20602_drive_1800s();
//! let out = simulate(&cfg, std::path::Path::new("sim-out")).unwrap();
//! println!("{} IMU samples, {} GNSS fixes", out.imu_samples, out.gnss_epochs);
//! ```

pub mod baro;
pub mod gnss_model;
pub mod imu_model;
/// The seeded noise generator (shared with the tests of `ins_models`).
pub use ins_models::rng;
pub mod stops_drive;
pub mod test_drives;
pub mod trajectory;
pub mod vibration;
pub mod writer;

#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};

use ins_models::kinematics::{exact_increment, Trajectory};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use gnss_model::{GnssConfig, OdometerConfig, OutlierConfig};
use imu_model::{ImuConfig, ImuErrorModel, ImuGrade};
use trajectory::{Segment, TrajectoryConfig};
use vibration::VibrationConfig;

use ins_models::units::SECONDS_PER_WEEK;

/// An error of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration value is not valid.
    #[error("simulation configuration: key '{key}': {message}")]
    Invalid {
        /// Dotted key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A value of a configuration file is not valid: the file, the key's line and the key.
    #[error("{}{}: key '{key}': {message}", file.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    InvalidIn {
        /// The configuration file.
        file: PathBuf,
        /// 1-based line of the key, when found.
        line: Option<usize>,
        /// Dotted key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A file could not be written or read.
    #[error("{}: {message}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// The configuration file could not be parsed.
    #[error(transparent)]
    Parse(#[from] scenarios::error::ScenarioError),
}

fn default_truth_rate() -> f64 {
    10.0
}

/// Initial standard deviations written into the generated configurations (the initial state
/// itself is the truth).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialStdConfig {
    /// Position N, E, D (m).
    pub position_ned_m: [f64; 3],
    /// Velocity N, E, D (m/s).
    pub velocity_ned_mps: [f64; 3],
    /// Roll, pitch, yaw (deg).
    pub attitude_rpy_deg: [f64; 3],
}

impl Default for InitialStdConfig {
    fn default() -> Self {
        Self {
            position_ned_m: [0.1, 0.1, 0.2],
            velocity_ned_mps: [0.05; 3],
            attitude_rpy_deg: [0.1, 0.1, 0.5],
        }
    }
}

/// A complete simulation: trajectory, sensors, seed and time base (YAML, units in the key
/// names; read with [`SimulationConfig::from_yaml_str`]).
///
/// ```
/// use simulator::simulate::SimulationConfig;
/// let yaml = r#"
/// seed: 7
/// gps_week: 2200
/// start_sow_s: 300000
/// trajectory:
///   start_lat_lon_deg_h_m: [30.5, 114.3, 25.0]
///   initial_heading_deg: 45
///   segments:
///     - static: { duration_s: 20 }
///     - accelerate: { duration_s: 10, accel_mps2: 1.0 }
///     - turn: { duration_s: 30, yaw_rate_deg_per_s: 3 }
///     - climb: { duration_s: 20, grade: 0.05 }
///     - stop: { duration_s: 15 }
/// imu: { rate_hz: 100, grade: icm20602 }
/// gnss: { rate_hz: 1, pos_std_ned_m: [0.3, 0.3, 0.6], outages_start_duration_s: [[40, 10]] }
/// odometer: { rate_hz: 10, speed_std_mps: 0.05 }
/// vibration: { moving_lateral_vertical_rms_mps: [0.05, 0.03], rest_rms_mps: 0.002 }
/// baro: { rate_hz: 10, noise_std_m: 0.3, initial_bias_m: 3.0, bias_random_walk_m_per_sqrt_s: 0.01 }
/// "#;
/// let cfg = SimulationConfig::from_yaml_str(std::path::Path::new("sim.yaml"), yaml).unwrap();
/// assert_eq!(cfg.duration_s().unwrap(), 95.0);
/// assert_eq!(cfg.baro.unwrap().noise_std_m, 0.3);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationConfig {
    /// Name (used in the generated scenario).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Seed of every random draw.
    pub seed: u64,
    /// GPS week of the start.
    #[serde(default)]
    pub gps_week: u32,
    /// Start time t₀ (GPS seconds of week); the whole run must stay inside the week.
    pub start_sow_s: f64,
    /// The vehicle's motion.
    pub trajectory: TrajectoryConfig,
    /// The IMU.
    pub imu: ImuConfig,
    /// The GNSS receiver (none: no `gnss.txt`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gnss: Option<GnssConfig>,
    /// The odometer (none: no `odo.txt`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub odometer: Option<OdometerConfig>,
    /// The vehicle's body vibration (none: NHC and ZUPT hold exactly).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vibration: Option<VibrationConfig>,
    /// A barometric altimeter (`baro.txt`, see [`baro`]); none when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baro: Option<baro::BaroConfig>,
    /// Rate of `truth.nav` (Hz); default 10.
    #[serde(default = "default_truth_rate")]
    pub truth_rate_hz: f64,
    /// Initial std written into the configurations.
    #[serde(default)]
    pub initial_std: InitialStdConfig,
}

impl SimulationConfig {
    /// Parses a YAML configuration (through [`scenarios::load::from_yaml_str`]) and validates it;
    /// an invalid value is reported with `path`, the key's line and the key.
    pub fn from_yaml_str(path: &Path, text: &str) -> Result<Self, SimError> {
        let cfg: SimulationConfig = scenarios::load::from_yaml_str(path, text)?;
        cfg.validate().map_err(|e| match e {
            SimError::Invalid { key, message } => SimError::InvalidIn {
                file: path.to_path_buf(),
                line: scenarios::load::locate_path(text, &key),
                key,
                message,
            },
            other => other,
        })?;
        Ok(cfg)
    }

    /// Reads and parses a YAML configuration file.
    pub fn from_file(path: &Path) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SimError::Io { path: path.to_path_buf(), message: format!("cannot read: {e}") })?;
        Self::from_yaml_str(path, &text)
    }

    /// Duration of the trajectory (s), after validating it.
    pub fn duration_s(&self) -> Result<f64, SimError> {
        Ok(self.trajectory.build()?.duration_s())
    }

    /// The trajectory with its vibration, if any (random stream 7 of the seed).
    pub fn build_trajectory(&self) -> Result<trajectory::SegmentTrajectory, SimError> {
        let traj = self.trajectory.build()?;
        Ok(match &self.vibration {
            Some(v) => traj.with_vibration(vibration::Vibration::new(v, &mut rng::Rng::new(self.seed, 7))),
            None => traj,
        })
    }

    /// Checks every value (trajectory, sensors, time base).
    pub fn validate(&self) -> Result<(), SimError> {
        let traj = self.trajectory.build()?;
        self.imu.error_params()?;
        if let Some(g) = &self.gnss {
            g.validate()?;
        }
        if let Some(o) = &self.odometer {
            o.validate()?;
        }
        if let Some(v) = &self.vibration {
            v.validate()?;
        }
        if let Some(b) = &self.baro {
            b.validate()?;
        }
        if !(self.truth_rate_hz.is_finite() && self.truth_rate_hz > 0.0 && self.truth_rate_hz <= 1000.0) {
            return Err(SimError::Invalid {
                key: "truth_rate_hz".into(),
                message: format!("must be in (0, 1000] Hz (got {})", self.truth_rate_hz),
            });
        }
        let end = self.start_sow_s + traj.duration_s();
        if !(self.start_sow_s.is_finite() && self.start_sow_s >= 0.0 && end < SECONDS_PER_WEEK) {
            return Err(SimError::Invalid {
                key: "start_sow_s".into(),
                message: format!(
                    "the run [{}, {end}] s must lie inside one GPS week [0, {SECONDS_PER_WEEK})",
                    self.start_sow_s
                ),
            });
        }
        let s = &self.initial_std;
        for (k, v) in [
            ("position_ned_m", s.position_ned_m),
            ("velocity_ned_mps", s.velocity_ned_mps),
            ("attitude_rpy_deg", s.attitude_rpy_deg),
        ] {
            if !v.iter().all(|x| x.is_finite() && *x > 0.0) {
                return Err(SimError::Invalid {
                    key: format!("initial_std.{k}"),
                    message: format!("must be > 0 (got {v:?})"),
                });
            }
        }
        Ok(())
    }

    /// The built-in 1800 s land drive: 200 Hz ICM-20602 IMU, GNSS at 1 Hz with
    /// 0.3/0.3/0.6 m noise and the antenna at the IMU (no lever arm), odometer at 10 Hz (0.05 m/s),
    /// a 60 s static start, then accelerations, left and right turns, two hills and four
    /// static stops of 10–20 s, cruising at 10–15 m/s (Wuhan, seed 2024, week 2300).
    pub fn icm20602_drive_1800s() -> Self {
        use Segment::*;
        let acc = |d: f64, a: f64| Accelerate { duration_s: d, accel_mps2: a };
        let turn = |d: f64, r: f64| Turn { duration_s: d, yaw_rate_deg_per_s: r };
        let cruise = |d: f64| Cruise { duration_s: d };
        let stop = |d: f64| Stop { duration_s: d, brake_s: Some(6.0) };
        let segments = vec![
            Static { duration_s: 60.0 },
            acc(12.0, 1.0), // 12 m/s
            cruise(60.0),
            turn(30.0, 3.0), // 90° right
            cruise(90.0),
            acc(6.0, 0.5), // 15 m/s
            cruise(45.0),
            Climb { duration_s: 40.0, grade: 0.04 },
            cruise(30.0),
            stop(21.0),       // 15 s at rest
            acc(10.0, 1.0),   // 10 m/s
            turn(45.0, -2.0), // 90° left
            cruise(120.0),
            turn(20.0, 4.5), // 90° right
            acc(4.0, 0.5),   // 12 m/s
            cruise(100.0),
            stop(16.0),     // 10 s at rest
            acc(13.0, 1.0), // 13 m/s
            cruise(70.0),
            turn(60.0, -3.0), // 180° left
            cruise(80.0),
            Climb { duration_s: 50.0, grade: -0.05 },
            cruise(40.0),
            stop(26.0),     // 20 s at rest
            acc(12.0, 1.0), // 12 m/s
            cruise(60.0),
            turn(30.0, 3.0),
            cruise(90.0),
            acc(6.0, 0.5), // 15 m/s
            turn(40.0, -2.25),
            cruise(85.0),
            stop(18.0),     // 12 s at rest
            acc(11.0, 1.0), // 11 m/s
            turn(30.0, 3.0),
            cruise(100.0),
            turn(30.0, -3.0),
            cruise(150.0),
            acc(4.0, 0.5), // 13 m/s
            cruise(62.0),
            stop(14.0), // 8 s at rest, then 10 s more
            Static { duration_s: 10.0 },
        ];
        Self {
            name: Some("sim-icm20602-drive-1800s".into()),
            seed: 2024,
            gps_week: 2300,
            start_sow_s: 345_600.0,
            trajectory: TrajectoryConfig {
                imu_from_rear_axle_m: [0.0; 3],
                start_lat_lon_deg_h_m: [30.527_984, 114.355_671, 28.0],
                initial_heading_deg: 30.0,
                initial_speed_mps: 0.0,
                ramp_s: 1.0,
                segments,
            },
            imu: ImuConfig { rate_hz: 200.0, grade: Some(ImuGrade::Icm20602), params: None },
            gnss: Some(GnssConfig {
                rate_hz: 1.0,
                pos_std_ned_m: [0.3, 0.3, 0.6],
                lever_arm_m: [0.0, 0.0, 0.0],
                outages_start_duration_s: Vec::new(),
                outliers: None::<OutlierConfig>,
                latency_s: 0.0,
                correlated_error: None,
            }),
            odometer: Some(OdometerConfig {
                rate_hz: 10.0,
                speed_std_mps: 0.05,
                latency_s: 0.0,
                time_jitter_std_s: 0.0,
            }),
            vibration: None,
            baro: None,
            truth_rate_hz: 10.0,
            initial_std: InitialStdConfig::default(),
        }
    }
}

/// What [`simulate`] wrote and drew.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulationOutput {
    /// Output directory.
    pub dir: PathBuf,
    /// `imu.txt`.
    pub imu_path: PathBuf,
    /// `gnss.txt`, if a GNSS is configured.
    pub gnss_path: Option<PathBuf>,
    /// `truth.nav`.
    pub truth_path: PathBuf,
    /// `odo.txt`, if an odometer is configured.
    pub odometer_path: Option<PathBuf>,
    /// The barometer file, when the configuration has a `baro:`.
    pub baro_path: Option<PathBuf>,
    /// `imu_errors.txt` (true IMU errors about every second).
    pub imu_errors_path: PathBuf,
    /// `kf-gins.yaml`.
    pub kfgins_config_path: PathBuf,
    /// `scenario.yaml`.
    pub scenario_path: PathBuf,
    /// Duration of the trajectory (s).
    pub duration_s: f64,
    /// IMU samples written.
    pub imu_samples: u64,
    /// GNSS fixes written.
    pub gnss_epochs: u64,
    /// GNSS epochs dropped by outages.
    pub gnss_outage_epochs: u64,
    /// GNSS fixes that are outliers.
    pub gnss_outliers: u64,
    /// Odometer samples written.
    pub odometer_samples: u64,
    /// Truth epochs written.
    pub truth_epochs: u64,
    /// Time of the first IMU epoch, where processing starts (GPS s of week).
    pub first_imu_sow_s: f64,
    /// Drawn initial gyro bias (deg/h).
    pub initial_gyro_bias_deg_per_h: [f64; 3],
    /// Drawn initial accelerometer bias (mGal).
    pub initial_accel_bias_mgal: [f64; 3],
    /// Drawn gyro scale factors (ppm).
    pub gyro_scale_ppm: [f64; 3],
    /// Drawn accelerometer scale factors (ppm).
    pub accel_scale_ppm: [f64; 3],
}

fn arr(v: &Vector3<f64>, k: f64) -> [f64; 3] {
    [v.x * k, v.y * k, v.z * k]
}

/// The files [`simulate`] writes into `out_dir` for `cfg`, in the order it writes them.
pub fn output_files(cfg: &SimulationConfig, out_dir: &Path) -> Vec<PathBuf> {
    let mut names = vec![writer::IMU_FILE, writer::IMU_ERRORS_FILE, writer::TRUTH_FILE];
    if cfg.gnss.is_some() {
        names.push(writer::GNSS_FILE);
    }
    if cfg.odometer.is_some() {
        names.push(writer::ODO_FILE);
    }
    if cfg.baro.is_some() {
        names.push(baro::BARO_FILE);
    }
    names.extend([writer::KFGINS_CONFIG_FILE, writer::SCENARIO_FILE]);
    names.into_iter().map(|n| out_dir.join(n)).collect()
}

/// Refuses (naming the first one and the flag `--force`) when any file [`simulate`] would
/// write into `out_dir` already exists (a symbolic link counts, dangling or not).
pub fn refuse_overwrite(cfg: &SimulationConfig, out_dir: &Path) -> Result<(), SimError> {
    match output_files(cfg, out_dir).into_iter().find(|p| std::fs::symlink_metadata(p).is_ok()) {
        Some(path) => Err(SimError::Io {
            path,
            message: "already exists: navfuse simulate does not overwrite files; give --force to replace \
                      them, or choose another --out"
                .into(),
        }),
        None => Ok(()),
    }
}

/// Runs the simulation of `cfg` and writes into `out_dir` (created if needed): `imu.txt`,
/// `gnss.txt`, `truth.nav`, `odo.txt`, `imu_errors.txt`, `kf-gins.yaml` and `scenario.yaml`
/// (see [`writer`] for the formats).
pub fn simulate(cfg: &SimulationConfig, out_dir: &Path) -> Result<SimulationOutput, SimError> {
    cfg.validate()?;
    let traj = cfg.build_trajectory()?;
    let params = cfg.imu.error_params()?;
    std::fs::create_dir_all(out_dir).map_err(|e| SimError::Io {
        path: out_dir.to_path_buf(),
        message: format!("cannot create the output directory: {e}"),
    })?;
    let duration = traj.duration_s();
    let t0 = cfg.start_sow_s;
    let rate = cfg.imu.rate_hz;
    let dt = 1.0 / rate;
    let n_imu = (duration * rate + 1e-6).floor() as u64;
    if n_imu < 2 {
        return Err(SimError::Invalid {
            key: "trajectory.segments".into(),
            message: format!("the trajectory ({duration} s) is shorter than two IMU samples"),
        });
    }

    // IMU, streamed.
    let mut model = ImuErrorModel::new(&params, cfg.seed);
    let initial_errors = model.clone();
    let imu_path = out_dir.join(writer::IMU_FILE);
    let errors_path = out_dir.join(writer::IMU_ERRORS_FILE);
    let mut imu_w = writer::TextWriter::create(&imu_path)?;
    let mut err_w = writer::TextWriter::create(&errors_path)?;
    err_w.line(writer::IMU_ERRORS_HEADER)?;
    let every = (rate.round() as u64).max(1);
    for k in 1..=n_imu {
        let (ta, tb) = ((k - 1) as f64 * dt, k as f64 * dt);
        if k % every == 1 || every == 1 {
            writer::write_imu_errors(&mut err_w, t0 + ta, &model)?;
        }
        let mut inc = exact_increment(&traj, ta, tb, 1);
        inc.t_s = t0 + tb;
        let meas = model.apply(&inc);
        writer::write_imu(&mut imu_w, &meas)?;
    }
    imu_w.finish()?;
    err_w.finish()?;

    // Truth.
    let truth_path = out_dir.join(writer::TRUTH_FILE);
    let mut truth_w = writer::TextWriter::create(&truth_path)?;
    let n_truth = (duration * cfg.truth_rate_hz + 1e-6).floor() as u64;
    for j in 0..=n_truth {
        let t = j as f64 / cfg.truth_rate_hz;
        writer::write_truth(&mut truth_w, cfg.gps_week, t0 + t, &traj.pva(t))?;
    }
    truth_w.finish()?;

    // GNSS.
    let (mut gnss_epochs, mut gnss_outage_epochs, mut gnss_outliers) = (0, 0, 0);
    let gnss_path = match &cfg.gnss {
        Some(g) => {
            let path = out_dir.join(writer::GNSS_FILE);
            let mut w = writer::TextWriter::create(&path)?;
            let mut rng = rng::Rng::new(cfg.seed, 2);
            // The correlated error has a stream of its own: without it the fixes are those of before.
            let mut correlated = g
                .correlated_error
                .map(|c| gnss_model::CorrelatedErrorProcess::new(c, rng::Rng::new(cfg.seed, 9)));
            let n = (duration * g.rate_hz + 1e-6).floor() as u64;
            for j in 1..=n {
                let t = j as f64 / g.rate_hz;
                // Draw for every epoch so that outages do not shift the noise of the others.
                let e = correlated.as_mut().map_or_else(Vector3::zeros, |c| c.at(t));
                let (pos, outlier) =
                    gnss_model::noisy_fix(g, &traj.pva((t - g.latency_s).max(0.0)), &e, &mut rng);
                if g.in_outage(t) {
                    gnss_outage_epochs += 1;
                    continue;
                }
                gnss_epochs += 1;
                gnss_outliers += u64::from(outlier);
                writer::write_gnss(&mut w, t0 + t, &pos, &g.pos_std_ned_m)?;
            }
            w.finish()?;
            Some(path)
        }
        None => None,
    };

    // Odometer.
    let mut odometer_samples = 0;
    let odometer_path = match &cfg.odometer {
        Some(o) => {
            let path = out_dir.join(writer::ODO_FILE);
            let mut w = writer::TextWriter::create(&path)?;
            let mut rng = rng::Rng::new(cfg.seed, 3);
            // The jitter has a stream of its own: without it the speeds are those of before.
            let mut jitter = rng::Rng::new(cfg.seed, 8);
            let n = (duration * o.rate_hz + 1e-6).floor() as u64;
            for j in 1..=n {
                let t = j as f64 / o.rate_hz;
                let dt = if o.time_jitter_std_s > 0.0 { o.time_jitter_std_s * jitter.normal() } else { 0.0 };
                let at = (t - o.latency_s + dt).max(0.0);
                let v = traj.forward_speed_mps(at) + o.speed_std_mps * rng.normal();
                writer::write_odo(&mut w, t0 + t, v)?;
                odometer_samples += 1;
            }
            w.finish()?;
            Some(path)
        }
        None => None,
    };

    let baro_path = match &cfg.baro {
        Some(b) => {
            let path = out_dir.join(baro::BARO_FILE);
            baro::write_baro(b, cfg.seed, t0, duration, |t| traj.pva(t).pos.h_m, &path)?;
            Some(path)
        }
        None => None,
    };

    // Configurations, initialised with the truth at the first IMU epoch.
    let first = writer::FirstEpoch { sow_s: t0 + dt, pva: traj.pva(dt) };
    let kfgins_config_path = writer::write_kfgins_config(cfg, &params, &first, out_dir)?;
    let scenario_path = writer::write_scenario(cfg, &params, &first, out_dir)?;

    use ins_models::units::DEG_PER_H;
    Ok(SimulationOutput {
        dir: out_dir.to_path_buf(),
        imu_path,
        gnss_path,
        truth_path,
        odometer_path,
        baro_path,
        imu_errors_path: errors_path,
        kfgins_config_path,
        scenario_path,
        duration_s: duration,
        imu_samples: n_imu,
        gnss_epochs,
        gnss_outage_epochs,
        gnss_outliers,
        odometer_samples,
        truth_epochs: n_truth + 1,
        first_imu_sow_s: first.sow_s,
        initial_gyro_bias_deg_per_h: arr(&initial_errors.gyro_bias_radps, 1.0 / DEG_PER_H),
        initial_accel_bias_mgal: arr(&initial_errors.accel_bias_mps2, 1e5),
        gyro_scale_ppm: arr(&initial_errors.gyro_scale, 1e6),
        accel_scale_ppm: arr(&initial_errors.accel_scale, 1e6),
    })
}

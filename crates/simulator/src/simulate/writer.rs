//! The output files of the simulator.
//!
//! - `imu.txt` (KF-GINS IMU): `t dθx dθy dθz dvx dvy dvz` — GPS s of week, rad, m/s, body
//!   FRD increments over (t − dt, t], 13 significant digits;
//! - `gnss.txt` (KF-GINS GNSS, 7 columns): `t lat lon h σN σE σD` — deg, m ellipsoidal, m;
//! - `truth.nav` (KF-GINS `.nav`, 11 columns): `week sow lat lon h vN vE vD roll pitch yaw`
//!   — the IMU centre, deg, m, m/s, deg (yaw in (−180, 180]);
//! - `odo.txt`: `t speed` (s, m/s);
//! - `imu_errors.txt`: the true IMU errors about once a second (header line with the units);
//! - `kf-gins.yaml`: a KF-GINS configuration for the files above (paths relative to it);
//! - `scenario.yaml`: the equivalent navfuse scenario, with the truth as reference.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use ins_models::rotation::quaternion_to_euler;
use ins_models::types::{Geodetic, ImuIncrement, Pva};

use super::imu_model::{ImuErrorModel, ImuErrorParams};
use super::{SimError, SimulationConfig};
use scenarios::kfgins_config::{KfginsConfig, KfginsImuNoise};

/// IMU file name.
pub const IMU_FILE: &str = "imu.txt";
/// GNSS file name.
pub const GNSS_FILE: &str = "gnss.txt";
/// Truth file name.
pub const TRUTH_FILE: &str = "truth.nav";
/// Odometer file name.
pub const ODO_FILE: &str = "odo.txt";
/// IMU error file name.
pub const IMU_ERRORS_FILE: &str = "imu_errors.txt";
/// KF-GINS configuration file name.
pub const KFGINS_CONFIG_FILE: &str = "kf-gins.yaml";
/// Scenario file name.
pub const SCENARIO_FILE: &str = "scenario.yaml";
/// Output folder named in `kf-gins.yaml` (created empty).
pub const KFGINS_OUTPUT_DIR: &str = "kf-gins-output";
/// Output folder named in `scenario.yaml`.
pub const NAVFUSE_OUTPUT_DIR: &str = "navfuse-output";
/// Header of `imu_errors.txt`.
pub const IMU_ERRORS_HEADER: &str =
    "# t_sow bg_x bg_y bg_z [deg/h] ba_x ba_y ba_z [mGal] sg_x sg_y sg_z [ppm] sa_x sa_y sa_z [ppm]";

use ins_models::units::DEG_PER_H;

/// A buffered text file with a reused line buffer and errors naming the file.
#[derive(Debug)]
pub struct TextWriter {
    path: PathBuf,
    out: BufWriter<File>,
    buf: String,
}

impl TextWriter {
    /// Creates the file (an existing file or symbolic link is replaced, never written through).
    pub fn create(path: &Path) -> Result<Self, SimError> {
        let f = scenarios::output::writer::create_replacing(path)
            .map_err(|e| SimError::Io { path: path.to_path_buf(), message: format!("cannot create: {e}") })?;
        Ok(Self {
            path: path.to_path_buf(),
            out: BufWriter::with_capacity(1 << 16, f),
            buf: String::with_capacity(256),
        })
    }

    fn io(&self, e: std::io::Error) -> SimError {
        SimError::Io { path: self.path.clone(), message: format!("write failed: {e}") }
    }

    fn flush_line(&mut self) -> Result<(), SimError> {
        self.buf.push('\n');
        let r = self.out.write_all(self.buf.as_bytes());
        self.buf.clear();
        r.map_err(|e| self.io(e))
    }

    /// Writes one line (a newline is appended).
    pub fn line(&mut self, text: &str) -> Result<(), SimError> {
        self.buf.clear();
        self.buf.push_str(text);
        self.flush_line()
    }

    /// Formats one line into the reused buffer and writes it.
    pub fn fmt_line(&mut self, args: std::fmt::Arguments<'_>) -> Result<(), SimError> {
        self.buf.clear();
        // Writing into a String cannot fail.
        let _ = self.buf.write_fmt(args);
        self.flush_line()
    }

    /// Flushes the file.
    pub fn finish(mut self) -> Result<(), SimError> {
        self.out.flush().map_err(|e| self.io(e))
    }
}

/// One `imu.txt` line.
pub fn write_imu(w: &mut TextWriter, m: &ImuIncrement) -> Result<(), SimError> {
    let (a, v) = (&m.dtheta_rad, &m.dvel_mps);
    w.fmt_line(format_args!(
        "{:.6} {:.12e} {:.12e} {:.12e} {:.12e} {:.12e} {:.12e}",
        m.t_s, a.x, a.y, a.z, v.x, v.y, v.z
    ))
}

/// One `imu_errors.txt` line.
pub fn write_imu_errors(w: &mut TextWriter, sow_s: f64, m: &ImuErrorModel) -> Result<(), SimError> {
    let (g, a) = (m.gyro_bias_radps / DEG_PER_H, m.accel_bias_mps2 * 1e5);
    let (sg, sa) = (m.gyro_scale * 1e6, m.accel_scale * 1e6);
    w.fmt_line(format_args!(
        "{sow_s:.6} {:.6} {:.6} {:.6} {:.4} {:.4} {:.4} {:.3} {:.3} {:.3} {:.3} {:.3} {:.3}",
        g.x, g.y, g.z, a.x, a.y, a.z, sg.x, sg.y, sg.z, sa.x, sa.y, sa.z
    ))
}

/// One `truth.nav` line.
pub fn write_truth(w: &mut TextWriter, week: u32, sow_s: f64, p: &Pva) -> Result<(), SimError> {
    let rpy = quaternion_to_euler(&p.q_bn).map(f64::to_degrees);
    w.fmt_line(format_args!(
        "{week} {sow_s:.6} {:.11} {:.11} {:.5} {:.6} {:.6} {:.6} {:.8} {:.8} {:.8}",
        p.pos.lat_rad.to_degrees(),
        p.pos.lon_rad.to_degrees(),
        p.pos.h_m,
        p.vel_n.x,
        p.vel_n.y,
        p.vel_n.z,
        rpy.x,
        rpy.y,
        rpy.z
    ))
}

/// One `gnss.txt` line.
pub fn write_gnss(w: &mut TextWriter, sow_s: f64, pos: &Geodetic, std: &[f64; 3]) -> Result<(), SimError> {
    w.fmt_line(format_args!(
        "{sow_s:.6} {:.11} {:.11} {:.4} {:.4} {:.4} {:.4}",
        pos.lat_rad.to_degrees(),
        pos.lon_rad.to_degrees(),
        pos.h_m,
        std[0],
        std[1],
        std[2]
    ))
}

/// One `odo.txt` line.
pub fn write_odo(w: &mut TextWriter, sow_s: f64, speed: f64) -> Result<(), SimError> {
    w.fmt_line(format_args!("{sow_s:.6} {speed:.5}"))
}

/// The true state where processing starts (the first IMU epoch).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstEpoch {
    /// GPS seconds of week.
    pub sow_s: f64,
    /// The true state.
    pub pva: Pva,
}

impl FirstEpoch {
    fn pos_deg(&self) -> [f64; 3] {
        [self.pva.pos.lat_rad.to_degrees(), self.pva.pos.lon_rad.to_degrees(), self.pva.pos.h_m]
    }
    fn vel(&self) -> [f64; 3] {
        [self.pva.vel_n.x, self.pva.vel_n.y, self.pva.vel_n.z]
    }
    fn rpy_deg(&self) -> [f64; 3] {
        let r = quaternion_to_euler(&self.pva.q_bn).map(f64::to_degrees);
        [r.x, r.y, r.z]
    }
}

fn write_text(path: &Path, text: &str) -> Result<(), SimError> {
    scenarios::output::writer::create_replacing(path)
        .and_then(|mut f| f.write_all(text.as_bytes()))
        .map_err(|e| SimError::Io { path: path.to_path_buf(), message: format!("cannot write: {e}") })
}

/// Writes `kf-gins.yaml` (and creates its empty output folder so that the relative
/// `outputpath` resolves next to it); returns its path.
pub fn write_kfgins_config(
    cfg: &SimulationConfig,
    p: &ImuErrorParams,
    first: &FirstEpoch,
    dir: &Path,
) -> Result<PathBuf, SimError> {
    let out = dir.join(KFGINS_OUTPUT_DIR);
    std::fs::create_dir_all(&out)
        .map_err(|e| SimError::Io { path: out.clone(), message: format!("cannot create: {e}") })?;
    let k = KfginsConfig {
        imupath: IMU_FILE.into(),
        gnsspath: GNSS_FILE.into(),
        outputpath: KFGINS_OUTPUT_DIR.into(),
        imudatalen: 7,
        imudatarate: cfg.imu.rate_hz,
        starttime: first.sow_s,
        endtime: -1.0,
        initpos: first.pos_deg(),
        initvel: first.vel(),
        initatt: first.rpy_deg(),
        initgyrbias: [0.0; 3],
        initaccbias: [0.0; 3],
        initgyrscale: [0.0; 3],
        initaccscale: [0.0; 3],
        initposstd: cfg.initial_std.position_ned_m,
        initvelstd: cfg.initial_std.velocity_ned_mps,
        initattstd: cfg.initial_std.attitude_rpy_deg,
        initbgstd: None,
        initbastd: None,
        initsgstd: None,
        initsastd: None,
        imunoise: KfginsImuNoise {
            arw: p.arw_deg_per_sqrt_h,
            vrw: p.vrw_m_per_s_per_sqrt_h,
            gbstd: p.gyro_bias_std_deg_per_h,
            abstd: p.accel_bias_std_mgal,
            gsstd: p.gyro_scale_std_ppm,
            asstd: p.accel_scale_std_ppm,
            corrtime: p.corr_time_h,
        },
        antlever: cfg.gnss.as_ref().map(|g| g.lever_arm_m).unwrap_or([0.0; 3]),
    };
    let yaml = scenarios::load::to_yaml_string(&k)?;
    let text = format!(
        "# KF-GINS configuration written by the navfuse trajectory simulator (seed {}).\n\
         # Initial state: the truth at the first IMU epoch; imunoise: the simulated IMU.\n{yaml}",
        cfg.seed
    );
    let path = dir.join(KFGINS_CONFIG_FILE);
    write_text(&path, &text)?;
    Ok(path)
}

/// A YAML flow sequence of three numbers (Rust's shortest round-trip form, always with a
/// decimal point or an exponent, so YAML reads floats).
fn seq(v: [f64; 3]) -> String {
    format!("[{:?}, {:?}, {:?}]", v[0], v[1], v[2])
}

/// Values of a block that must be > 0 when estimated: zero entries raised to a tiny floor.
fn floored(v: [f64; 3], floor: f64) -> [f64; 3] {
    v.map(|x| x.max(floor))
}

/// Writes `scenario.yaml`; returns its path.
pub fn write_scenario(
    cfg: &SimulationConfig,
    p: &ImuErrorParams,
    first: &FirstEpoch,
    dir: &Path,
) -> Result<PathBuf, SimError> {
    let name = cfg.name.clone().unwrap_or_else(|| format!("sim-seed-{}", cfg.seed));
    let q = |s: &str| serde_json::to_string(s).unwrap_or_else(|_| "\"\"".to_string());
    let estimate_biases = p.gyro_bias_std_deg_per_h.iter().chain(&p.accel_bias_std_mgal).any(|x| *x > 0.0);
    let estimate_scales = p.gyro_scale_std_ppm.iter().chain(&p.accel_scale_std_ppm).any(|x| *x > 0.0);
    let mut t = String::new();
    let mut l = |s: String| {
        t.push_str(&s);
        t.push('\n');
    };
    l(format!("# navfuse scenario written by the trajectory simulator (seed {}).", cfg.seed));
    l(format!("name: {}", q(&name)));
    l(format!("description: {}", q(&format!("simulated drive, seed {}, initial state = truth", cfg.seed))));
    l(format!("gps_week: {}", cfg.gps_week));
    l("data:".into());
    l(format!("  imu: {{ format: kfgins, path: {IMU_FILE}, rate_hz: {:?} }}", cfg.imu.rate_hz));
    if cfg.gnss.is_some() {
        l(format!("  gnss: {{ format: kfgins, path: {GNSS_FILE} }}"));
    }
    l(format!("  reference: {{ format: kfgins_nav, path: {TRUTH_FILE} }}"));
    if cfg.odometer.is_some() {
        l(format!("  speed: {{ format: text, path: {ODO_FILE} }}"));
    }
    l(format!("time: {{ start_s: {:?} }}", first.sow_s));
    l("imu_model:".into());
    l(format!("  estimate_biases: {estimate_biases}"));
    l(format!("  estimate_scale_factors: {estimate_scales}"));
    l(format!("  arw_deg_per_sqrt_h: {}", seq(floored(p.arw_deg_per_sqrt_h, 1e-4))));
    l(format!("  vrw_m_per_s_per_sqrt_h: {}", seq(floored(p.vrw_m_per_s_per_sqrt_h, 1e-4))));
    l(format!("  gyro_bias_std_deg_per_h: {}", seq(floored(p.gyro_bias_std_deg_per_h, 1e-4))));
    l(format!("  accel_bias_std_mgal: {}", seq(floored(p.accel_bias_std_mgal, 1e-3))));
    l(format!("  gyro_scale_std_ppm: {}", seq(floored(p.gyro_scale_std_ppm, 1e-3))));
    l(format!("  accel_scale_std_ppm: {}", seq(floored(p.accel_scale_std_ppm, 1e-3))));
    l(format!("  corr_time_h: {:?}", p.corr_time_h));
    l("initial:".into());
    l("  mode: given".into());
    l(format!("  position_lat_lon_deg_h_m: {}", seq(first.pos_deg())));
    l(format!("  velocity_ned_mps: {}", seq(first.vel())));
    l(format!("  attitude_rpy_deg: {}", seq(first.rpy_deg())));
    l("  std:".into());
    l(format!("    position_ned_m: {}", seq(cfg.initial_std.position_ned_m)));
    l(format!("    velocity_ned_mps: {}", seq(cfg.initial_std.velocity_ned_mps)));
    l(format!("    attitude_rpy_deg: {}", seq(cfg.initial_std.attitude_rpy_deg)));
    l("measurements:".into());
    if let Some(g) = &cfg.gnss {
        // Outliers are only rejected with an innovation gate.
        let gate =
            if g.outliers.is_some_and(|o| o.probability > 0.0) { ", gate_probability: 0.9999" } else { "" };
        l(format!("  - gnss_position: {{ lever_arm_m: {}{gate} }}", seq(g.lever_arm_m)));
    }
    l(format!("output: {{ dir: {NAVFUSE_OUTPUT_DIR}, every_n_epochs: 1 }}"));
    if cfg.gnss.is_none() {
        // An empty list must be written as such.
        t = t.replace("measurements:\n", "measurements: []\n");
    }
    let path = dir.join(SCENARIO_FILE);
    write_text(&path, &t)?;
    Ok(path)
}

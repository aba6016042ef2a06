//! What a run reports and the shared pieces of its stages: [`RunOptions`], [`RunSummary`] and
//! its parts, the observers handed in and back ([`RunObservers`]), the IMU noise of the
//! scenario's model and the state columns of the outputs. Below the stages
//! ([`super::build`], [`super::forward`], [`super::finish`]) and re-exported by
//! [`crate::run`](mod@crate::run), so that no module of the crate imports round in a circle.

use crate::evaluation::Metrics;
use crate::initialisation::InitialisationReport;
use crate::integrity::IntegrityReport;
use crate::outages::{OutageReport, OutageSchedule};
use crate::output::{BlockColumns, InputRecord, OutputUnit, StateColumns};
use crate::schema::ImuModelConfig;
use estimator_core::{FilterObserver, MeasurementStats, StateLayout};
use ins_models::process::ImuNoise;
use ins_models::state::{names, InsState};
use nalgebra::Vector3;
use serde::Serialize;
use std::path::PathBuf;

/// The unit factors (degrees, deg/√h, m/s/√h, deg/h, mGal, ppm → SI), defined once in
/// [`ins_models::units`].
pub use ins_models::units::{DEG, DEG_PER_H, DEG_PER_SQRT_H, MGAL, MPS_PER_SQRT_H, PPM};

/// Options of one run.
#[derive(Default)]
pub struct RunOptions {
    /// Output directory (overrides the scenario's `output.dir`); `None` and no scenario
    /// directory: nothing is written.
    pub out_dir: Option<PathBuf>,
    /// Called now and then with the fraction done (0–1), for a progress bar.
    pub progress: Option<Box<dyn FnMut(f64)>>,
    /// GNSS outages overriding the scenario's `gnss_outages`.
    pub gnss_outages: Option<OutageSchedule>,
}

/// What a run did, written to `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// Scenario name.
    pub name: String,
    /// Scenario file.
    pub scenario: String,
    /// First and last processed IMU epoch (s).
    pub time_span_s: (f64, f64),
    /// IMU epochs processed.
    pub imu_epochs: u64,
    /// Error-state layout, e.g. "21 states: pos[0..3] …".
    pub layout: String,
    /// Counts and NIS statistics per measurement.
    pub measurements: Vec<MeasurementStats>,
    /// GNSS fixes read.
    pub gnss_fixes: usize,
    /// How the state was initialised.
    pub initialisation: InitialisationReport,
    /// Static detector decisions and their score against the reference speed.
    pub static_detection: Option<StaticDetection>,
    /// Accuracy of the solution against the reference, if one is given.
    pub navfuse: Option<Metrics>,
    /// Accuracy of the GNSS alone against the reference, if both are given.
    pub gnss_alone: Option<Metrics>,
    /// GNSS outages applied and the drift inside each (when a reference is given).
    pub outages: Option<OutageReport>,
    /// GNSS fixes removed by the outages.
    pub gnss_fixes_removed: usize,
    /// IMU gaps and what was done over each (see [`crate::imu_gaps`]).
    pub imu_gaps: Vec<crate::imu_gaps::ImuGapRecord>,
    /// Re-acquisitions of gated measurements (the filter was wrong, see
    /// [`estimator_core::reacquire`]).
    pub gate_resets: Vec<estimator_core::GateReset>,
    /// Warnings from the readers and the run.
    pub warnings: Vec<String>,
    /// The integrity monitor's verdict: rejected shares, NIS, solution–GNSS disagreement,
    /// covariance health, degraded stretches ([`crate::integrity`]).
    pub integrity: IntegrityReport,
    /// Wall-clock time of the run (s).
    pub wall_time_s: f64,
    /// Output directory, if outputs were written.
    pub output_dir: Option<String>,
    /// Names of the files written in it.
    pub output_files: Vec<String>,
    /// Every input file: path, size and content hash.
    pub inputs: Vec<InputRecord>,
    /// Final estimated IMU errors (deg/h, mGal, ppm, ppm).
    pub final_imu_errors: FinalImuErrors,
    /// What the measurement plug-ins report at the end of the run
    /// ([`estimator_core::Measurement::report`]), in the order of `measurements` (absent from
    /// `summary.json` when no plug-in reports anything).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub plugin_reports: Vec<PluginReport>,
    /// The smoothed solution's scores, when smoothing is on ([`crate::smoothing`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub smoothed: Option<crate::pipeline::smoothing::SmoothedSummary>,
    /// The solution's columns (those of `solution.csv`, to the last digit) when the run kept
    /// them in memory ([`crate::run::run_in_memory`]); not part of `summary.json`.
    #[serde(skip)]
    pub solution: Option<crate::output::SolutionTable>,
}

impl crate::output::staging::StagedSummary for RunSummary {
    fn output_files(&self) -> &[String] {
        &self.output_files
    }
    fn set_inputs(&mut self, inputs: Vec<InputRecord>) {
        self.inputs = inputs;
    }
}

/// One plug-in's end-of-run report.
#[derive(Debug, Clone, Serialize)]
pub struct PluginReport {
    /// Measurement name.
    pub measurement: String,
    /// What it reported.
    pub report: serde_json::Value,
}

/// Observers attached to a run's filter ([`crate::run_observed`]).
pub type RunObservers = Vec<Box<dyn FilterObserver<InsState>>>;

/// File name of the run summary written in the output directory (defined with the other output
/// file names in [`crate::output`]).
pub use crate::output::SUMMARY_FILE_NAME;

/// Reference speed below which an epoch counts as static when scoring the detector (m/s).
pub const STATIC_SPEED_MPS: f64 = 0.05;

/// The static detector's decisions over a run.
#[derive(Debug, Clone, Serialize)]
pub struct StaticDetection {
    /// Share of IMU epochs decided static.
    pub static_share: f64,
    /// Number of static segments.
    pub segments: usize,
    /// IMU epochs decided static.
    pub static_epochs: u64,
    /// Precision against the reference (speed < 0.05 m/s = static): the share of static
    /// decisions that are static in the reference.
    pub precision_vs_reference: Option<f64>,
    /// Recall against the reference: the share of reference-static epochs found.
    pub recall_vs_reference: Option<f64>,
    /// Reference epochs scored.
    pub reference_epochs_scored: usize,
}

/// Final IMU error estimates in the usual units.
#[derive(Debug, Clone, Serialize)]
pub struct FinalImuErrors {
    /// Gyro bias (deg/h).
    pub gyro_bias_deg_per_h: [f64; 3],
    /// Accelerometer bias (mGal).
    pub accel_bias_mgal: [f64; 3],
    /// Gyro scale factor (ppm).
    pub gyro_scale_ppm: [f64; 3],
    /// Accelerometer scale factor (ppm).
    pub accel_scale_ppm: [f64; 3],
}

/// The IMU noise of the scenario in SI units.
pub fn imu_noise(m: &ImuModelConfig) -> ImuNoise {
    let v = |a: [f64; 3], k: f64| Vector3::from(a) * k;
    let tau = m.corr_time_h * 3600.0;
    ImuNoise {
        arw_rad_per_sqrt_s: v(m.arw_deg_per_sqrt_h, DEG_PER_SQRT_H),
        vrw_mps_per_sqrt_s: v(m.vrw_m_per_s_per_sqrt_h, MPS_PER_SQRT_H),
        gyro_bias_std_radps: v(m.gyro_bias_std_deg_per_h, DEG_PER_H),
        accel_bias_std_mps2: v(m.accel_bias_std_mgal, MGAL),
        gyro_scale_std: v(m.gyro_scale_std_ppm, PPM),
        accel_scale_std: v(m.accel_scale_std_ppm, PPM),
        gyro_bias_corr_time_s: tau,
        accel_bias_corr_time_s: tau,
        gyro_scale_corr_time_s: tau,
        accel_scale_corr_time_s: tau,
    }
}

/// Output units of the known blocks.
pub fn state_columns(layout: &StateLayout) -> StateColumns {
    StateColumns::new(
        layout
            .blocks()
            .iter()
            .map(|b| {
                let unit = match b.name.as_str() {
                    names::POS => OutputUnit::Metre,
                    names::VEL => OutputUnit::MetrePerSecond,
                    names::ATT => OutputUnit::RadianAsDeg,
                    names::GYRO_BIAS => OutputUnit::RadPerSecAsDegPerHour,
                    names::ACCEL_BIAS => OutputUnit::MPerS2AsMilliGal,
                    names::GYRO_SCALE | names::ACCEL_SCALE => OutputUnit::UnitlessAsPpm,
                    measurements::nhc::MOUNT_BLOCK => OutputUnit::RadianAsDeg,
                    measurements::gnss_position::TIME_OFFSET_BLOCK => OutputUnit::Second,
                    measurements::odometer::TIME_OFFSET_BLOCK => OutputUnit::Second,
                    measurements::gnss_position::LEVER_ARM_BLOCK => OutputUnit::Metre,
                    _ => OutputUnit::Unitless,
                };
                BlockColumns::new(b.name.clone(), b.dim, unit)
            })
            .collect(),
    )
}

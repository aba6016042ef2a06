//! Conversion of a KF-GINS configuration into the equivalent navfuse scenario, so that KF-GINS
//! users run their files unchanged (`navfuse run kf-gins.yaml`) and can see the scenario that
//! does the same (`navfuse import-kfgins kf-gins.yaml`).
//!
//! The scenario reproduces KF-GINS's method: 21 states, GNSS position with the antenna lever
//! arm, no gating, the IMU error std defaulting to the noise parameters, output at every IMU
//! epoch, the first IMU epoch at or after `starttime`.

use crate::error::ScenarioError;
use crate::kfgins_config::KfginsConfig;
use crate::load::LoadedScenario;
use crate::readers::{GnssFormat, GnssSource, ImuFormat, ImuSource};
use crate::schema::{
    DataSources, ImuModelConfig, InitialConfig, InitialMode, InitialStd, OutputConfig, Scenario, TimeConfig,
};
use ins_models::mechanization::PositionMethod;
use measurements::GnssPosition;
use std::path::{Path, PathBuf};

/// A source configuration from its serde form (the same path a scenario file takes).
fn source<T: serde::de::DeserializeOwned>(v: serde_json::Value) -> T {
    match serde_json::from_value(v) {
        Ok(s) => s,
        // The JSON above is fixed and matches the schema; a failure is a programming error.
        Err(e) => unreachable!("built-in source configuration does not match the schema: {e}"),
    }
}

/// The navfuse scenario equivalent to a KF-GINS configuration read from `config_path`.
/// Paths are resolved as KF-GINS users expect ([`KfginsConfig::resolve`]).
pub fn scenario_from_kfgins(cfg: &KfginsConfig, config_path: &Path) -> Scenario {
    // Absolute, so that the scenario's own relative-path rule (relative to its file) does not
    // apply a second time.
    let abs = |p: PathBuf| std::path::absolute(&p).map(|a| crate::load::normalize(&a)).unwrap_or(p);
    let imu_path = abs(cfg.resolve(config_path, &cfg.imupath));
    let gnss_path = abs(cfg.resolve(config_path, &cfg.gnsspath));
    let out = abs(cfg.resolve(config_path, &cfg.outputpath));
    let n = &cfg.imunoise;
    let imu: ImuSource = source(serde_json::json!({
        "format": "kfgins", "path": imu_path, "rate_hz": cfg.imudatarate,
    }));
    let gnss: GnssSource = source(serde_json::json!({ "format": "kfgins", "path": gnss_path }));
    debug_assert!(imu.format == ImuFormat::Kfgins && gnss.format == GnssFormat::Kfgins);
    Scenario {
        name: config_path.file_stem().map(|s| s.to_string_lossy().into_owned()),
        description: Some(format!("imported from the KF-GINS configuration {}", config_path.display())),
        gps_week: 0,
        data: DataSources {
            imu,
            gnss: Some(gnss),
            reference: None,
            speed: None,
            sources: Default::default(),
        },
        time: TimeConfig { start_s: Some(cfg.starttime), end_s: cfg.end_time_s(), ..TimeConfig::default() },
        imu_model: ImuModelConfig {
            position_method: PositionMethod::Quaternion,
            estimate_biases: true,
            estimate_scale_factors: true,
            arw_deg_per_sqrt_h: n.arw,
            vrw_m_per_s_per_sqrt_h: n.vrw,
            gyro_bias_std_deg_per_h: n.gbstd,
            accel_bias_std_mgal: n.abstd,
            gyro_scale_std_ppm: n.gsstd,
            accel_scale_std_ppm: n.asstd,
            corr_time_h: n.corrtime,
            adaptive_q: None,
        },
        initial: InitialConfig {
            mode: InitialMode::Given,
            position_lat_lon_deg_h_m: Some(cfg.initpos),
            velocity_ned_mps: Some(cfg.initvel),
            attitude_rpy_deg: Some(cfg.initatt),
            gyro_bias_deg_per_h: cfg.initgyrbias,
            accel_bias_mgal: cfg.initaccbias,
            gyro_scale_ppm: cfg.initgyrscale,
            accel_scale_ppm: cfg.initaccscale,
            std: InitialStd {
                position_ned_m: cfg.initposstd,
                velocity_ned_mps: cfg.initvelstd,
                attitude_rpy_deg: cfg.initattstd,
                gyro_bias_deg_per_h: Some(cfg.initbgstd.unwrap_or(n.gbstd)),
                accel_bias_mgal: Some(cfg.initbastd.unwrap_or(n.abstd)),
                gyro_scale_ppm: Some(cfg.initsgstd.unwrap_or(n.gsstd)),
                accel_scale_ppm: Some(cfg.initsastd.unwrap_or(n.asstd)),
            },
            alignment: Default::default(),
        },
        measurements: vec![Box::new(GnssPosition::new(cfg.antlever, Vec::new().into()))],
        gnss_outages: None,
        static_detector: None,
        // The files KF-GINS writes (navigation, IMU errors, std) at every IMU epoch; the CSV
        // repeats them and is left out.
        output: OutputConfig {
            dir: Some(out.display().to_string()),
            every_n_epochs: 1,
            csv: false,
            imu_errors: true,
        },
        smoother: None,
    }
}

/// Loads a KF-GINS configuration file as a navfuse scenario; also returns the loader's
/// warnings (unknown keys).
pub fn load_kfgins(path: &Path) -> Result<(LoadedScenario, Vec<String>), ScenarioError> {
    let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
        file: path.to_path_buf(),
        message: format!("cannot read configuration: {e}"),
    })?;
    parse_kfgins(path, text)
}

/// [`load_kfgins`] on the text of a configuration already read; `path` names it in messages
/// and anchors its relative paths.
pub fn parse_kfgins(path: &Path, text: String) -> Result<(LoadedScenario, Vec<String>), ScenarioError> {
    let (cfg, warnings) = KfginsConfig::from_str_named(&text, path)?;
    let scenario = scenario_from_kfgins(&cfg, path);
    let loaded = LoadedScenario { scenario, path: path.to_path_buf(), text };
    // A relative input path that names two different files (KF-GINS's rule takes the one
    // relative to the current directory first) is refused rather than guessed.
    for (key, p) in [("imupath", &cfg.imupath), ("gnsspath", &cfg.gnsspath)] {
        let c = cfg.candidates(path, p);
        if c.len() > 1 {
            let list: Vec<String> = c.iter().map(|c| abs_display(c)).collect();
            return Err(loaded.invalid(
                key,
                format!(
                    "the relative path \"{p}\" names {} different files: {} (the first, relative to the current directory, is what KF-GINS would read); give an absolute path or run from the folder meant",
                    c.len(),
                    list.join(" and ")
                ),
            ));
        }
    }
    crate::load::validate(&loaded)?;
    Ok((loaded, warnings))
}

fn abs_display(p: &Path) -> String {
    std::path::absolute(p)
        .map(|a| crate::load::normalize(&a))
        .unwrap_or_else(|_| p.to_path_buf())
        .display()
        .to_string()
}

/// One line per path of a KF-GINS configuration: the value written and the file it resolved
/// to (`imupath "./imu.txt" → /data/run1/imu.txt`), for the user to see which file was read.
pub fn kfgins_path_notes(loaded: &LoadedScenario) -> Vec<String> {
    let Ok((cfg, _)) = KfginsConfig::from_str_named(&loaded.text, &loaded.path) else { return Vec::new() };
    let sc = &loaded.scenario;
    let out = sc.output.dir.clone().unwrap_or_default();
    [
        ("imupath", &cfg.imupath, sc.data.imu.path.display().to_string()),
        (
            "gnsspath",
            &cfg.gnsspath,
            sc.data.gnss.as_ref().map(|g| g.path.display().to_string()).unwrap_or_default(),
        ),
        ("outputpath", &cfg.outputpath, out),
    ]
    .into_iter()
    .map(|(k, written, resolved)| format!("{}: {k} \"{written}\" → {resolved}", loaded.path.display()))
    .collect()
}

/// True when the file at `path` is a KF-GINS configuration rather than a navfuse scenario.
pub fn is_kfgins_file(path: &Path) -> Result<bool, ScenarioError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| ScenarioError::Io { file: path.to_path_buf(), message: format!("cannot read: {e}") })?;
    Ok(crate::kfgins_config::is_kfgins_config(&text))
}

/// The output directory KF-GINS would write into.
pub fn kfgins_output_dir(loaded: &LoadedScenario) -> Option<PathBuf> {
    loaded.scenario.output.dir.as_ref().map(PathBuf::from)
}

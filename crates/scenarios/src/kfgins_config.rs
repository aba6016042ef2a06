//! KF-GINS YAML configuration files, read "as they are".
//!
//! The keys, their meaning and their units follow i2Nav-WHU/KF-GINS (`dataset/kf-gins.yaml`
//! and `loadConfig` in `src/kf_gins.cpp`). [`KfginsConfig`] keeps the KF-GINS units; the
//! `*_si()`-style methods convert with the same factors as KF-GINS:
//! arw·(π/180)/60 → rad/√s, vrw/60 → m/s/√s, deg/h·π/180/3600 → rad/s, mGal·1e-5 → m/s²,
//! ppm·1e-6, h·3600 → s.
//!
//! Differences from KF-GINS, on purpose: vectors must have exactly 3 elements (KF-GINS
//! silently reads the first 3), `imudatarate` may be fractional, and keys that KF-GINS does
//! not know are accepted but reported as warnings (forks add their own keys).

use std::path::{Path, PathBuf};

use ins_models::types::Geodetic;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use ins_models::units::{DEG, DEG_PER_H, DEG_PER_SQRT_H};

/// IMU noise block `imunoise` (KF-GINS units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KfginsImuNoise {
    /// Angular random walk per axis (deg/√h).
    pub arw: [f64; 3],
    /// Velocity random walk per axis (m/s/√h).
    pub vrw: [f64; 3],
    /// Gyro bias std (Gauss–Markov) (deg/h).
    pub gbstd: [f64; 3],
    /// Accelerometer bias std (Gauss–Markov) (mGal).
    pub abstd: [f64; 3],
    /// Gyro scale-factor std (ppm).
    pub gsstd: [f64; 3],
    /// Accelerometer scale-factor std (ppm).
    pub asstd: [f64; 3],
    /// Gauss–Markov correlation time (h).
    pub corrtime: f64,
}

/// A KF-GINS configuration (KF-GINS units, documented per field).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KfginsConfig {
    /// IMU file (KF-GINS increments), as written; see [`KfginsConfig::resolve`].
    pub imupath: String,
    /// GNSS file (7 or 13 columns), as written.
    pub gnsspath: String,
    /// Output folder, as written.
    pub outputpath: String,
    /// Number of columns of the IMU file (only the first 7 are used).
    pub imudatalen: u32,
    /// IMU data rate (Hz). Written as an integer when it is one: KF-GINS reads this key with
    /// `as<int>()` and rejects `200.0`.
    #[serde(serialize_with = "integer_when_integral")]
    pub imudatarate: f64,
    /// Start of processing (GPS seconds of week).
    pub starttime: f64,
    /// End of processing (GPS seconds of week); −1 (any negative value): to the end of the IMU file.
    pub endtime: f64,
    /// Initial position: latitude (deg), longitude (deg), ellipsoidal height (m).
    pub initpos: [f64; 3],
    /// Initial velocity north, east, down (m/s).
    pub initvel: [f64; 3],
    /// Initial attitude roll, pitch, yaw, ZYX Euler (deg).
    pub initatt: [f64; 3],
    /// Initial gyro bias, body FRD (deg/h).
    pub initgyrbias: [f64; 3],
    /// Initial accelerometer bias, body FRD (mGal).
    pub initaccbias: [f64; 3],
    /// Initial gyro scale factor (ppm).
    pub initgyrscale: [f64; 3],
    /// Initial accelerometer scale factor (ppm).
    pub initaccscale: [f64; 3],
    /// Initial position std north, east, down (m).
    pub initposstd: [f64; 3],
    /// Initial velocity std north, east, down (m/s).
    pub initvelstd: [f64; 3],
    /// Initial attitude std roll, pitch, yaw (deg).
    pub initattstd: [f64; 3],
    /// Initial gyro bias std (deg/h); default `imunoise.gbstd`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initbgstd: Option<[f64; 3]>,
    /// Initial accelerometer bias std (mGal); default `imunoise.abstd`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initbastd: Option<[f64; 3]>,
    /// Initial gyro scale std (ppm); default `imunoise.gsstd`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initsgstd: Option<[f64; 3]>,
    /// Initial accelerometer scale std (ppm); default `imunoise.asstd`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initsastd: Option<[f64; 3]>,
    /// IMU noise model.
    pub imunoise: KfginsImuNoise,
    /// GNSS antenna lever arm in the IMU frame, forward, right, down (m).
    pub antlever: [f64; 3],
}

/// Top-level keys KF-GINS reads.
const KNOWN_KEYS: [&str; 23] = [
    "imupath",
    "gnsspath",
    "outputpath",
    "imudatalen",
    "imudatarate",
    "starttime",
    "endtime",
    "initpos",
    "initvel",
    "initatt",
    "initgyrbias",
    "initaccbias",
    "initgyrscale",
    "initaccscale",
    "initposstd",
    "initvelstd",
    "initattstd",
    "initbgstd",
    "initbastd",
    "initsgstd",
    "initsastd",
    "imunoise",
    "antlever",
];
const NOISE_KEYS: [&str; 7] = ["arw", "vrw", "gbstd", "abstd", "gsstd", "asstd", "corrtime"];

/// A KF-GINS configuration could not be loaded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ConfigError {
    /// The configuration file.
    pub file: PathBuf,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// The key concerned (`imunoise.arw`), when known.
    pub key: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if let Some(k) = &self.key {
            write!(f, ": key '{k}'")?;
        }
        write!(f, ": {}", self.message)
    }
}

/// Split a YAML error message into (key path, message).
fn split_yaml_message(e: &crate::yaml::YamlError) -> (Option<String>, String) {
    let msg = e.message.clone();
    // "missing field `initpos`" → key initpos (possibly prefixed by a path "imunoise: ").
    let (path, rest) = match msg.split_once(": ") {
        Some((p, r)) if !p.contains(' ') && !p.is_empty() => (Some(p.to_string()), r.to_string()),
        _ => (None, msg.clone()),
    };
    let missing = rest.strip_prefix("missing field `").and_then(|r| r.split('`').next()).map(str::to_string);
    let key = match (path, missing) {
        (Some(p), Some(m)) => Some(format!("{p}.{m}")),
        (None, Some(m)) => Some(m),
        (Some(p), None) => Some(p),
        (None, None) => None,
    };
    (key, rest)
}

impl KfginsConfig {
    /// Parse the text of a configuration; `file` is used in messages. Returns the warnings
    /// (unknown keys).
    pub fn from_str_named(text: &str, file: &Path) -> Result<(Self, Vec<String>), ConfigError> {
        let err = |e: crate::yaml::YamlError| {
            let (key, message) = split_yaml_message(&e);
            ConfigError { file: file.to_path_buf(), line: e.line, key, message }
        };
        let value: crate::yaml::Value = crate::yaml::from_str(text).map_err(err)?;
        let Some(map) = value.as_mapping() else {
            return Err(ConfigError {
                file: file.to_path_buf(),
                line: None,
                key: None,
                message: "a KF-GINS configuration is a YAML mapping of keys".to_string(),
            });
        };
        let mut warnings = Vec::new();
        for k in map.keys() {
            let name = k.as_str().unwrap_or("<non-string key>");
            if !KNOWN_KEYS.contains(&name) {
                warnings.push(format!(
                    "{}: unknown key '{name}' ignored (KF-GINS does not read it)",
                    file.display()
                ));
            }
        }
        if let Some(noise) = map.get("imunoise").and_then(|v| v.as_mapping()) {
            for k in noise.keys() {
                let name = k.as_str().unwrap_or("<non-string key>");
                if !NOISE_KEYS.contains(&name) {
                    warnings.push(format!("{}: unknown key 'imunoise.{name}' ignored", file.display()));
                }
            }
        }
        let cfg: KfginsConfig = crate::yaml::from_str(text).map_err(err)?;
        cfg.validate().map_err(|(key, message)| ConfigError {
            file: file.to_path_buf(),
            line: line_of_key(text, key.split('.').next_back().unwrap_or(&key)),
            key: Some(key),
            message,
        })?;
        Ok((cfg, warnings))
    }

    /// Check values KF-GINS would silently misuse. Error: (key, message).
    pub fn validate(&self) -> Result<(), (String, String)> {
        let finite3 = |k: &str, v: &[f64; 3]| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err((k.to_string(), "values must be finite".to_string()))
            }
        };
        let nonneg3 = |k: &str, v: &[f64; 3]| {
            if v.iter().all(|x| x.is_finite() && *x >= 0.0) {
                Ok(())
            } else {
                Err((k.to_string(), "standard deviations must be finite and ≥ 0".to_string()))
            }
        };
        if !(self.imudatarate.is_finite() && self.imudatarate > 0.0) {
            return Err(("imudatarate".into(), format!("must be > 0 Hz (got {})", self.imudatarate)));
        }
        if self.imudatalen < 7 {
            return Err((
                "imudatalen".into(),
                format!("an IMU line has at least 7 columns (got {})", self.imudatalen),
            ));
        }
        if !self.starttime.is_finite() || !self.endtime.is_finite() {
            return Err(("starttime".into(), "starttime and endtime must be finite".into()));
        }
        if self.endtime >= 0.0 && self.endtime < self.starttime {
            return Err((
                "endtime".into(),
                format!("endtime {} is before starttime {}", self.endtime, self.starttime),
            ));
        }
        if !(-90.0..=90.0).contains(&self.initpos[0]) {
            return Err(("initpos".into(), format!("latitude {} deg out of [−90, 90]", self.initpos[0])));
        }
        for (k, v) in [
            ("initpos", &self.initpos),
            ("initvel", &self.initvel),
            ("initatt", &self.initatt),
            ("initgyrbias", &self.initgyrbias),
            ("initaccbias", &self.initaccbias),
            ("initgyrscale", &self.initgyrscale),
            ("initaccscale", &self.initaccscale),
            ("antlever", &self.antlever),
        ] {
            finite3(k, v)?;
        }
        for (k, v) in [
            ("initposstd", &self.initposstd),
            ("initvelstd", &self.initvelstd),
            ("initattstd", &self.initattstd),
        ] {
            nonneg3(k, v)?;
        }
        for (k, v) in [
            ("initbgstd", &self.initbgstd),
            ("initbastd", &self.initbastd),
            ("initsgstd", &self.initsgstd),
            ("initsastd", &self.initsastd),
        ] {
            if let Some(v) = v {
                nonneg3(k, v)?;
            }
        }
        let n = &self.imunoise;
        for (k, v) in [
            ("imunoise.arw", &n.arw),
            ("imunoise.vrw", &n.vrw),
            ("imunoise.gbstd", &n.gbstd),
            ("imunoise.abstd", &n.abstd),
            ("imunoise.gsstd", &n.gsstd),
            ("imunoise.asstd", &n.asstd),
        ] {
            nonneg3(k, v)?;
        }
        if !(n.corrtime.is_finite() && n.corrtime > 0.0) {
            return Err(("imunoise.corrtime".into(), format!("must be > 0 h (got {})", n.corrtime)));
        }
        Ok(())
    }

    /// End time, `None` for "to the end of the IMU file" (negative `endtime`).
    pub fn end_time_s(&self) -> Option<f64> {
        (self.endtime >= 0.0).then_some(self.endtime)
    }

    /// Nominal IMU interval (s).
    pub fn imu_dt_s(&self) -> f64 {
        1.0 / self.imudatarate
    }

    /// Initial position (rad, rad, m).
    pub fn init_pos(&self) -> Geodetic {
        Geodetic::from_deg(self.initpos[0], self.initpos[1], self.initpos[2])
    }

    /// Initial velocity NED (m/s).
    pub fn init_vel_mps(&self) -> Vector3<f64> {
        Vector3::from(self.initvel)
    }

    /// Initial roll, pitch, yaw (rad).
    pub fn init_rpy_rad(&self) -> Vector3<f64> {
        Vector3::from(self.initatt) * DEG
    }

    /// Initial gyro bias (rad/s).
    pub fn init_gyr_bias_radps(&self) -> Vector3<f64> {
        Vector3::from(self.initgyrbias) * deg_per_h_to_radps()
    }

    /// Initial accelerometer bias (m/s²).
    pub fn init_acc_bias_mps2(&self) -> Vector3<f64> {
        Vector3::from(self.initaccbias) * 1e-5
    }

    /// Initial gyro scale factor (unitless).
    pub fn init_gyr_scale(&self) -> Vector3<f64> {
        Vector3::from(self.initgyrscale) * 1e-6
    }

    /// Initial accelerometer scale factor (unitless).
    pub fn init_acc_scale(&self) -> Vector3<f64> {
        Vector3::from(self.initaccscale) * 1e-6
    }

    /// Initial position std N, E, D (m).
    pub fn init_pos_std_m(&self) -> Vector3<f64> {
        Vector3::from(self.initposstd)
    }

    /// Initial velocity std N, E, D (m/s).
    pub fn init_vel_std_mps(&self) -> Vector3<f64> {
        Vector3::from(self.initvelstd)
    }

    /// Initial attitude std (rad).
    pub fn init_att_std_rad(&self) -> Vector3<f64> {
        Vector3::from(self.initattstd) * DEG
    }

    /// Initial gyro bias std (rad/s): `initbgstd`, else `imunoise.gbstd` (as KF-GINS).
    pub fn init_gyr_bias_std_radps(&self) -> Vector3<f64> {
        Vector3::from(self.initbgstd.unwrap_or(self.imunoise.gbstd)) * deg_per_h_to_radps()
    }

    /// Initial accelerometer bias std (m/s²): `initbastd`, else `imunoise.abstd`.
    pub fn init_acc_bias_std_mps2(&self) -> Vector3<f64> {
        Vector3::from(self.initbastd.unwrap_or(self.imunoise.abstd)) * 1e-5
    }

    /// Initial gyro scale std (unitless): `initsgstd`, else `imunoise.gsstd`.
    pub fn init_gyr_scale_std(&self) -> Vector3<f64> {
        Vector3::from(self.initsgstd.unwrap_or(self.imunoise.gsstd)) * 1e-6
    }

    /// Initial accelerometer scale std (unitless): `initsastd`, else `imunoise.asstd`.
    pub fn init_acc_scale_std(&self) -> Vector3<f64> {
        Vector3::from(self.initsastd.unwrap_or(self.imunoise.asstd)) * 1e-6
    }

    /// Angular random walk (rad/√s): arw·(π/180)/60.
    pub fn arw_rad_per_sqrt_s(&self) -> Vector3<f64> {
        Vector3::from(self.imunoise.arw) * DEG_PER_SQRT_H
    }

    /// Velocity random walk (m/s/√s): vrw/60.
    pub fn vrw_mps_per_sqrt_s(&self) -> Vector3<f64> {
        Vector3::from(self.imunoise.vrw) / 60.0
    }

    /// Gyro bias Gauss–Markov std (rad/s).
    pub fn gyr_bias_std_radps(&self) -> Vector3<f64> {
        Vector3::from(self.imunoise.gbstd) * deg_per_h_to_radps()
    }

    /// Accelerometer bias Gauss–Markov std (m/s²).
    pub fn acc_bias_std_mps2(&self) -> Vector3<f64> {
        Vector3::from(self.imunoise.abstd) * 1e-5
    }

    /// Gyro scale Gauss–Markov std (unitless).
    pub fn gyr_scale_std(&self) -> Vector3<f64> {
        Vector3::from(self.imunoise.gsstd) * 1e-6
    }

    /// Accelerometer scale Gauss–Markov std (unitless).
    pub fn acc_scale_std(&self) -> Vector3<f64> {
        Vector3::from(self.imunoise.asstd) * 1e-6
    }

    /// Gauss–Markov correlation time (s).
    pub fn corr_time_s(&self) -> f64 {
        self.imunoise.corrtime * 3600.0
    }

    /// Antenna lever arm, body FRD (m).
    pub fn antlever_m(&self) -> Vector3<f64> {
        Vector3::from(self.antlever)
    }

    /// Resolve a path written in the configuration (`imupath`, `gnsspath`, `outputpath`).
    ///
    /// KF-GINS opens paths relative to the directory it is run from, and its example config
    /// (`dataset/kf-gins.yaml`) writes `./dataset/Leador-A15.txt`, i.e. relative to the
    /// repository root, the parent of the config's folder. So, for a relative `p`, the first
    /// of these that exists is returned: `p` relative to the current directory, then the config
    /// file's directory joined with `p`, then that directory's parent joined with `p`. If none
    /// exists, `p` relative to the current directory is returned (as KF-GINS would use it).
    /// Absolute paths are returned unchanged.
    pub fn resolve(&self, config_path: &Path, p: &str) -> PathBuf {
        self.candidates(config_path, p).into_iter().next().unwrap_or_else(|| PathBuf::from(p))
    }

    /// The existing files a path of the configuration can mean, in the order of
    /// [`Self::resolve`] (empty when none exists); more than one distinct file means the
    /// path is ambiguous.
    pub fn candidates(&self, config_path: &Path, p: &str) -> Vec<PathBuf> {
        let p = Path::new(p);
        if p.is_absolute() {
            return vec![p.to_path_buf()];
        }
        let dir = config_path.parent().unwrap_or(Path::new(""));
        let mut out: Vec<PathBuf> = Vec::new();
        let mut seen: Vec<PathBuf> = Vec::new();
        for c in
            [Some(p.to_path_buf()), Some(dir.join(p)), dir.parent().map(|d| d.join(p))].into_iter().flatten()
        {
            if let Ok(canon) = std::fs::canonicalize(&c) {
                if !seen.contains(&canon) {
                    seen.push(canon);
                    out.push(c);
                }
            }
        }
        out
    }
}

fn deg_per_h_to_radps() -> f64 {
    DEG_PER_H
}

/// 1-based line of the first top-level or nested `key:` in `text` (best effort).
fn line_of_key(text: &str, key: &str) -> Option<usize> {
    text.lines()
        .position(|l| l.trim_start().strip_prefix(key).is_some_and(|r| r.trim_start().starts_with(':')))
        .map(|i| i + 1)
}

/// True when `text` looks like a KF-GINS configuration: a YAML mapping with one of the keys
/// KF-GINS reads and without navfuse's `data` (the two sets of top-level keys do not meet),
/// so that a configuration missing a key (`imupath`) is reported as KF-GINS's missing key,
/// not as a scenario's unknown one.
pub fn is_kfgins_config(text: &str) -> bool {
    match crate::yaml::from_str::<crate::yaml::Value>(text) {
        Ok(v) => v
            .as_mapping()
            .is_some_and(|m| !m.contains_key("data") && KNOWN_KEYS.iter().any(|k| m.contains_key(*k))),
        Err(_) => false,
    }
}

/// Load a KF-GINS configuration file. Returns the configuration and warnings (unknown keys).
pub fn load(path: &Path) -> Result<(KfginsConfig, Vec<String>), ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
        file: path.to_path_buf(),
        line: None,
        key: None,
        message: format!("cannot read: {e}"),
    })?;
    KfginsConfig::from_str_named(&text, path)
}

/// Serialises a float as an integer when it has no fractional part (and fits an i64).
fn integer_when_integral<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.fract() == 0.0 && v.abs() < 9.0e15 {
        // |v| < 2⁵³ and integral: the conversion is exact.
        s.serialize_i64(*v as i64)
    } else {
        s.serialize_f64(*v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// i2Nav-WHU/KF-GINS `dataset/kf-gins.yaml` (comments shortened).
    const EXAMPLE: &str = r#"# KF-GINS configuration file
# imudata and gnssdata filepath
imupath: "./dataset/Leador-A15.txt"
gnsspath: "./dataset/GNSS-RTK.txt"

# output folder path
outputpath: "./dataset"

# IMU data columns, only use the first seven columns
imudatalen: 7
# IMU datarate [Hz]
imudatarate: 200

# processing interval[s]
# process until the imufile end if set endtime to -1
starttime: 456300
endtime: -1

# initial position, latitude, longitude, altitude. [deg, deg, m]
initpos: [ 30.4447873701, 114.4718632047, 20.899 ]
# initial velocity, speed in the directions of north, east and down. [m/s, m/s, m/s]
initvel: [ 0.0, 0.0, 0.0 ]
# initial attitude, euler angle(ZYX rotation), roll, pitch, yaw [deg, deg, deg]
initatt: [ 0.85421502, -2.03480295, 185.70235133 ]

# initial IMU bias and scale error, three axes of the imu (forward, right and down)
initgyrbias: [ 0, 0, 0 ]    # [deg/h]
initaccbias: [ 0, 0, 0 ]    # [mGal]
initgyrscale: [ 0, 0, 0 ]   # [ppm]
initaccscale: [ 0, 0, 0 ]   # [ppm]

# initial position std, north, east and down in n-frame. [m, m, m]
initposstd: [ 0.005, 0.004, 0.008 ]
# initial velocity std, north, east and down speed in n-frame. [m/s, m/s, m/s]
initvelstd: [ 0.003, 0.004, 0.004 ]
# initial attitude std, roll, pitch and yaw std. [deg, deg, deg]
initattstd: [ 0.003, 0.003, 0.023 ]

# default to the noise parameters of IMU bias and scale error.
#initbgstd: [ 1, 1, 1 ]          # [deg/h]
#initbastd: [ 50, 50, 50 ]       # [mGal]
#initsgstd: [ 300, 300, 300 ]    # [ppm]
#initsastd: [ 300, 300, 300 ]    # [ppm]

# IMU noise parameters
imunoise:
  arw: [0.003, 0.003, 0.003]          # [deg/sqrt(hr)]
  vrw: [0.03, 0.03, 0.03]          # [m/s/sqrt(hr)]
  gbstd: [0.027, 0.027, 0.027]        # [deg/hr]
  abstd: [15.0, 15.0, 15.0]     # [mGal]
  gsstd: [300.0, 300.0, 300.0]  # [ppm]
  asstd: [300.0, 300.0, 300.0]  # [ppm]
  corrtime: 4.0                    # [hr]

# antenna lever, forward, right and down in the imu frame. [m]
antlever:  [ 0.136, -0.301, -0.184 ]
"#;

    fn parse(text: &str) -> Result<(KfginsConfig, Vec<String>), ConfigError> {
        KfginsConfig::from_str_named(text, Path::new("kf-gins.yaml"))
    }

    #[test]
    fn kfgins_config_example() {
        assert!(is_kfgins_config(EXAMPLE));
        assert!(!is_kfgins_config("imu:\n  format: kfgins\n"));
        assert!(!is_kfgins_config(": : :"));
        assert!(!is_kfgins_config("data:\n  imu: {}\ninitpos: [1, 2, 3]\n"));
        let (c, w) = parse(EXAMPLE).unwrap_or_else(|e| panic!("{e}"));
        assert!(w.is_empty(), "{w:?}");
        assert_eq!(c.imupath, "./dataset/Leador-A15.txt");
        assert_eq!(c.imudatalen, 7);
        assert_eq!(c.imudatarate, 200.0);
        assert_eq!(c.starttime, 456_300.0);
        assert_eq!(c.end_time_s(), None);
        assert_eq!(c.initatt, [0.85421502, -2.03480295, 185.70235133]);
        assert_eq!(c.antlever, [0.136, -0.301, -0.184]);
        assert!(c.initbgstd.is_none());
        let eps = 1e-15;
        assert!((c.arw_rad_per_sqrt_s().x - 0.003 * DEG_PER_SQRT_H).abs() < eps);
        assert!((c.vrw_mps_per_sqrt_s().y - 0.0005).abs() < eps);
        assert!((c.gyr_bias_std_radps().z - 0.027 * DEG_PER_H).abs() < eps);
        assert!((c.acc_bias_std_mps2().x - 15.0e-5).abs() < eps);
        assert!((c.gyr_scale_std().x - 300e-6).abs() < eps);
        assert_eq!(c.corr_time_s(), 4.0 * 3600.0);
        // Defaults of the initial IMU-error std, as KF-GINS.
        assert_eq!(c.init_gyr_bias_std_radps(), c.gyr_bias_std_radps());
        assert_eq!(c.init_acc_scale_std(), c.acc_scale_std());
        assert!((c.init_pos().lat_rad - 30.4447873701 * DEG).abs() < eps);
        assert!((c.init_rpy_rad().z - 185.70235133 * DEG).abs() < 1e-12);
        assert!((c.imu_dt_s() - 0.005).abs() < eps);

        let with = EXAMPLE.replace("#initbgstd: [ 1, 1, 1 ]", "initbgstd: [ 1, 2, 3 ]");
        let (c, _) = parse(&with).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.initbgstd, Some([1.0, 2.0, 3.0]));
        assert!((c.init_gyr_bias_std_radps().y - 2.0 * DEG_PER_H).abs() < eps);
    }

    /// KF-GINS reads `imudatarate` as an integer: a written configuration must say `200`, not
    /// `200.0` (KF-GINS stops with "Failed when loading configuration" otherwise).
    #[test]
    fn kfgins_config_writes_an_integral_rate_as_an_integer() {
        let (mut c, _) = parse(EXAMPLE).unwrap_or_else(|e| panic!("{e}"));
        let text = crate::load::to_yaml_string(&c).unwrap_or_else(|e| panic!("{e}"));
        assert!(text.contains("\nimudatarate: 200\n"), "{text}");
        let (back, _) = parse(&text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back, c);
        c.imudatarate = 99.5;
        let text = crate::load::to_yaml_string(&c).unwrap_or_else(|e| panic!("{e}"));
        assert!(text.contains("\nimudatarate: 99.5\n"), "{text}");
    }

    #[test]
    fn kfgins_config_unknown_keys_warn() {
        let text = format!("{EXAMPLE}odouse: true\nmyextra: 1\n")
            .replace("  corrtime: 4.0", "  corrtime: 4.0\n  foo: 1");
        let (_, w) = parse(&text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(w.len(), 3, "{w:?}");
        assert!(w.iter().any(|s| s.contains("'myextra'")));
        assert!(w.iter().any(|s| s.contains("'imunoise.foo'")));
    }

    #[test]
    fn kfgins_config_errors_name_key_and_line() {
        // Missing key.
        let text = EXAMPLE.replace("antlever:  [ 0.136, -0.301, -0.184 ]", "");
        let e = parse(&text).err().unwrap_or_else(|| panic!("should fail"));
        assert_eq!(e.key.as_deref(), Some("antlever"), "{e}");
        assert!(e.to_string().starts_with("kf-gins.yaml"), "{e}");
        // Missing nested key.
        let text = EXAMPLE.replace("  corrtime: 4.0                    # [hr]\n", "");
        let e = parse(&text).err().unwrap_or_else(|| panic!("should fail"));
        assert_eq!(e.key.as_deref(), Some("imunoise.corrtime"), "{e}");
        // Not a number.
        let text = EXAMPLE.replace("imudatarate: 200", "imudatarate: fast");
        let e = parse(&text).err().unwrap_or_else(|| panic!("should fail"));
        assert_eq!(e.key.as_deref(), Some("imudatarate"), "{e}");
        assert_eq!(e.line, Some(12), "{e}");
        let text = EXAMPLE.replace("arw: [0.003, 0.003, 0.003]", "arw: [0.003, abc, 0.003]");
        let e = parse(&text).err().unwrap_or_else(|| panic!("should fail"));
        assert!(e.key.as_deref().is_some_and(|k| k.starts_with("imunoise.arw")), "{e}");
        assert!(e.line.is_some(), "{e}");
        // Wrong vector length.
        let text = EXAMPLE.replace("initvel: [ 0.0, 0.0, 0.0 ]", "initvel: [ 0.0, 0.0 ]");
        let e = parse(&text).err().unwrap_or_else(|| panic!("should fail"));
        assert_eq!(e.key.as_deref(), Some("initvel"), "{e}");
        // Semantic check.
        let text = EXAMPLE.replace("corrtime: 4.0", "corrtime: 0");
        let e = parse(&text).err().unwrap_or_else(|| panic!("should fail"));
        assert_eq!(e.key.as_deref(), Some("imunoise.corrtime"), "{e}");
        assert!(e.line.is_some());
        // Not a mapping / not YAML.
        assert!(parse("- 1\n- 2\n").is_err());
        let e = parse("imupath: [\n").err().unwrap_or_else(|| panic!("should fail"));
        assert!(e.line.is_some(), "{e}");
    }

    #[test]
    fn kfgins_config_missing_imupath_is_reported_as_missing() {
        let text = EXAMPLE.replace("imupath: \"./dataset/Leador-A15.txt\"", "");
        assert!(!text.contains("imupath"), "the example's imupath line changed");
        assert!(is_kfgins_config(&text), "still a KF-GINS configuration without imupath");
        let e = parse(&text).err().unwrap_or_else(|| panic!("should fail"));
        assert_eq!(e.key.as_deref(), Some("imupath"), "{e}");
        assert!(e.message.contains("missing"), "{e}");
        assert!(!e.to_string().contains("gnsspath"), "{e}");
    }

    #[test]
    fn kfgins_config_load_and_resolve() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let ds = dir.path().join("dataset");
        std::fs::create_dir_all(&ds).unwrap_or_else(|e| panic!("{e}"));
        let cfg_path = ds.join("kf-gins.yaml");
        std::fs::write(&cfg_path, EXAMPLE).unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(ds.join("Leador-A15.txt"), "").unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(ds.join("GNSS-RTK.txt"), "").unwrap_or_else(|e| panic!("{e}"));
        let (c, _) = load(&cfg_path).unwrap_or_else(|e| panic!("{e}"));
        // "./dataset/Leador-A15.txt" is relative to the config's parent (the repo root).
        let imu = c.resolve(&cfg_path, &c.imupath);
        assert_eq!(imu, dir.path().join("./dataset/Leador-A15.txt"));
        assert!(imu.exists());
        // A bare file name next to the config.
        assert_eq!(c.resolve(&cfg_path, "GNSS-RTK.txt"), ds.join("GNSS-RTK.txt"));
        // Nothing exists: as written.
        assert_eq!(c.resolve(&cfg_path, "nope.txt"), PathBuf::from("nope.txt"));
        let e = load(&dir.path().join("missing.yaml")).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("missing.yaml: cannot read"), "{e}");
    }
}

//! Data-source descriptions, as written in the YAML scenario files.
//!
//! Flat structs with a `format` field (no tagged enums, so that the YAML errors keep their
//! line numbers), unknown keys rejected, units in the key names. Column indices are 0-based.
//! Every struct has a `validate()` whose messages name the offending key.
//!
//! Vector columns are always listed by *component*, whatever the frame:
//! `pos_std_columns` = [north, east, down]; `vel_columns` / `vel_std_columns` =
//! [north, east, vertical], where `vel_frame` says whether the vertical column is down (`ned`)
//! or up (`enu`; the vertical is negated on read). So a file with the columns `vn ve vu`
//! (Kingston, RTKLIB) is read with `vel_columns: [4, 5, 6]` and `vel_frame: enu`.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::text::{Delimiter, TextOptions};
use super::time_base::TimeBase;

fn default_comment() -> String {
    "#".to_string()
}
fn default_pos_floor() -> f64 {
    0.01
}
fn default_vel_floor() -> f64 {
    0.01
}
fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

/// IMU file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImuFormat {
    /// KF-GINS text: `t dθx dθy dθz dvx dvy dvz [...]` (s, rad, m/s, FRD increments).
    Kfgins,
    /// Generic text with a column map.
    Text,
}

/// Unit of the gyro columns of a generic IMU file. Rate units mean the columns hold rates
/// (converted to increments with the real dt of each sample); angle units mean increments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GyroUnit {
    /// Rate, rad/s.
    RadPerS,
    /// Rate, deg/s.
    DegPerS,
    /// Increment, rad.
    Rad,
    /// Increment, deg.
    Deg,
}

impl GyroUnit {
    /// Multiplier to rad (or rad/s).
    pub fn to_si(self) -> f64 {
        match self {
            Self::RadPerS | Self::Rad => 1.0,
            Self::DegPerS | Self::Deg => ins_models::units::DEG,
        }
    }
    /// True for rate units.
    pub fn is_rate(self) -> bool {
        matches!(self, Self::RadPerS | Self::DegPerS)
    }
}

/// Standard gravity used by the `g` unit (m/s²; the one definition: `ins_models::units`).
pub use ins_models::units::STANDARD_GRAVITY_MPS2;

/// Unit of the accelerometer columns of a generic IMU file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AccelUnit {
    /// Specific force, m/s².
    MPerS2,
    /// Specific force in standard gravities (9.80665 m/s²).
    G,
    /// Velocity increment, m/s.
    MPerS,
}

impl AccelUnit {
    /// Multiplier to m/s² (or m/s).
    pub fn to_si(self) -> f64 {
        match self {
            Self::MPerS2 | Self::MPerS => 1.0,
            Self::G => STANDARD_GRAVITY_MPS2,
        }
    }
    /// True for specific-force units.
    pub fn is_rate(self) -> bool {
        matches!(self, Self::MPerS2 | Self::G)
    }
}

/// Where an IMU comes from and how to read it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuSource {
    /// File format.
    pub format: ImuFormat,
    /// Path of the file (resolved by the caller).
    pub path: PathBuf,
    /// Nominal rate (Hz): dt of the first sample and reference for gap warnings. If absent,
    /// the first interval of the file (t₁ − t₀) is used instead (KF-GINS itself defaults to
    /// 200 Hz; give `rate_hz: 200` to reproduce that exactly).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// Added to every time of the file (s).
    #[serde(default, skip_serializing_if = "is_default")]
    pub time_offset_s: f64,
    /// How the time column reads (default `gps_sow`; `gps_week_sow` when only `week_column`
    /// is given): `gps_sow`, `gps_week_sow`, `gps_seconds`, `unix_s`/`utc_s`,
    /// `unix_ms`/`utc_ms`, `unix_us`, `unix_ns` — see [`super::time_base`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_base: Option<TimeBase>,
    /// The scenario's `gps_week`, filled at load; the week the run's seconds of week count
    /// in (`None`: unknown). Library callers building a source in code set it themselves.
    #[serde(skip)]
    pub gps_week: Option<u32>,
    /// Text only: column separator.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delimiter: Option<Delimiter>,
    /// Text only: comment prefix (default `#`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub comment_prefix: Option<String>,
    /// Text only: physical lines skipped at the top (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub header_lines: Option<usize>,
    /// Text only: time column, default 0 (read in `time_base`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_column: Option<usize>,
    /// Text only: GPS week column, for `time_base: gps_week_sow`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub week_column: Option<usize>,
    /// Text only: gyro x, y, z columns (sensor axes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gyro_columns: Option<[usize; 3]>,
    /// Text only: accelerometer x, y, z columns (sensor axes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_columns: Option<[usize; 3]>,
    /// Text only (required there): unit of the gyro columns.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gyro_unit: Option<GyroUnit>,
    /// Text only (required there): unit of the accelerometer columns.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_unit: Option<AccelUnit>,
    /// Named axis permutation of the sensor (e.g. `rfu`: x right, y forward, z up), mapped to
    /// body FRD. Exclusive with `sensor_to_body`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axes: Option<String>,
    /// Rotation matrix, rows, such that body = C · sensor. Exclusive with `axes`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_to_body: Option<[[f64; 3]; 3]>,
}

/// GNSS file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GnssFormat {
    /// KF-GINS text, 7 columns `t lat lon h σN σE σD` or 13 columns
    /// `t lat lon h σN σE σD vN vE vD σvN σvE σvD` (see `readers::kfgins`).
    Kfgins,
    /// RTKLIB `.pos` solution.
    RtklibPos,
    /// Generic text with a column map.
    Text,
}

/// Height datum of a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeightDatum {
    /// Above the WGS84 ellipsoid.
    #[default]
    Ellipsoidal,
    /// Above mean sea level: h_ellipsoid = h_msl + `undulation_m`.
    Msl,
}

/// Unit of latitude/longitude columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AngleUnit {
    /// Degrees.
    #[default]
    Deg,
    /// Radians.
    Rad,
}

impl AngleUnit {
    /// Multiplier to radians.
    pub fn to_rad(self) -> f64 {
        match self {
            Self::Deg => ins_models::units::DEG,
            Self::Rad => 1.0,
        }
    }
}

/// Frame of velocity columns (listed north, east, vertical; see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VelFrame {
    /// Vertical column is down.
    #[default]
    Ned,
    /// Vertical column is up (negated on read). Alias `neu`.
    #[serde(alias = "neu")]
    Enu,
}

/// Where GNSS fixes come from and how to read them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssSource {
    /// File format.
    pub format: GnssFormat,
    /// Path of the file.
    pub path: PathBuf,
    /// Height datum (KF-GINS files: ellipsoidal).
    #[serde(default, skip_serializing_if = "is_default")]
    pub height: HeightDatum,
    /// Geoid undulation N (m), required with `height: msl`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub undulation_m: Option<f64>,
    /// Position std below this (zero or missing included) is raised to it (m).
    #[serde(default = "default_pos_floor")]
    pub pos_std_floor_m: f64,
    /// Velocity std below this is raised to it (m/s).
    #[serde(default = "default_vel_floor")]
    pub vel_std_floor_mps: f64,
    /// Added to every time of the file (s).
    #[serde(default, skip_serializing_if = "is_default")]
    pub time_offset_s: f64,
    /// How the time column reads (default `gps_sow`; `gps_week_sow` when only `week_column`
    /// is given): `gps_sow`, `gps_week_sow`, `gps_seconds`, `unix_s`/`utc_s`,
    /// `unix_ms`/`utc_ms`, `unix_us`, `unix_ns` — see [`super::time_base`]. Not with `rtklib_pos`, whose
    /// header names its time system.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_base: Option<TimeBase>,
    /// The scenario's `gps_week`, filled at load; the week the run's seconds of week count
    /// in (`None`: unknown). Library callers building a source in code set it themselves.
    #[serde(skip)]
    pub gps_week: Option<u32>,
    /// Keep only epochs with quality flag ≤ this (RTKLIB Q: 1 fix, 2 float, 5 single, …).
    /// Needs a quality flag (rtklib_pos, or text with `quality_column`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_quality: Option<u8>,
    /// Text only: column separator.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delimiter: Option<Delimiter>,
    /// Text only: comment prefix (default `#`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub comment_prefix: Option<String>,
    /// Text only: physical lines skipped at the top.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub header_lines: Option<usize>,
    /// Text only: GPS week column, for `time_base: gps_week_sow` (implied by this key):
    /// t = sow + (week − gps_week)·604800, or (week − first week of the file) without a
    /// scenario week.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub week_column: Option<usize>,
    /// Text only (required): time column (read in `time_base`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_column: Option<usize>,
    /// Text only (required): latitude column.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lat_column: Option<usize>,
    /// Text only (required): longitude column.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lon_column: Option<usize>,
    /// Text only (required): height column (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_column: Option<usize>,
    /// Text only: unit of latitude/longitude (default deg).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_unit: Option<AngleUnit>,
    /// Text only: position std columns [north, east, down] (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pos_std_columns: Option<[usize; 3]>,
    /// Text only: velocity columns [north, east, vertical] (m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vel_columns: Option<[usize; 3]>,
    /// Text only: frame of the velocity columns (default ned).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vel_frame: Option<VelFrame>,
    /// Text only: velocity std columns [north, east, vertical] (m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vel_std_columns: Option<[usize; 3]>,
    /// Text only: quality-flag column (integer), used by `max_quality`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quality_column: Option<usize>,
}

/// Reference (truth) file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceFormat {
    /// KF-GINS `.nav`: `week sow lat lon h vN vE vD roll pitch yaw` (deg, m, m/s, deg).
    KfginsNav,
    /// RTKLIB `.pos` solution (position and, if present, velocity; no attitude).
    RtklibPos,
    /// Generic text with a column map.
    Text,
}

/// Yaw column convention of a generic reference. Both are clockwise from north; the value
/// is wrapped to (−180°, 180°].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum YawConvention {
    /// Yaw in (−180°, 180°].
    #[default]
    Yaw,
    /// Azimuth in [0°, 360°).
    #[serde(rename = "azimuth_0_360")]
    Azimuth0To360,
}

/// Where a reference trajectory comes from and how to read it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSource {
    /// File format.
    pub format: ReferenceFormat,
    /// Path of the file.
    pub path: PathBuf,
    /// Height datum.
    #[serde(default, skip_serializing_if = "is_default")]
    pub height: HeightDatum,
    /// Geoid undulation N (m), required with `height: msl`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub undulation_m: Option<f64>,
    /// Added to every time of the file (s).
    #[serde(default, skip_serializing_if = "is_default")]
    pub time_offset_s: f64,
    /// How the time column reads (default `gps_sow`; `gps_week_sow` when only `week_column`
    /// is given): `gps_sow`, `gps_week_sow`, `gps_seconds`, `unix_s`/`utc_s`,
    /// `unix_ms`/`utc_ms`, `unix_us`, `unix_ns` — see [`super::time_base`]. Text only (`kfgins_nav` has its
    /// week and second columns, `rtklib_pos` its header).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_base: Option<TimeBase>,
    /// The scenario's `gps_week`, filled at load; the week the run's seconds of week count
    /// in (`None`: unknown). Library callers building a source in code set it themselves.
    #[serde(skip)]
    pub gps_week: Option<u32>,
    /// Text only: column separator.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delimiter: Option<Delimiter>,
    /// Text only: comment prefix (default `#`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub comment_prefix: Option<String>,
    /// Text only: physical lines skipped at the top.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub header_lines: Option<usize>,
    /// Text only: GPS week column, for `time_base: gps_week_sow` (implied by this key):
    /// t = sow + (week − gps_week)·604800, or (week − first week of the file) without a
    /// scenario week.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub week_column: Option<usize>,
    /// Text only (required): time column.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_column: Option<usize>,
    /// Text only (required): latitude column.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lat_column: Option<usize>,
    /// Text only (required): longitude column.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lon_column: Option<usize>,
    /// Text only (required): height column (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_column: Option<usize>,
    /// Text only: unit of latitude/longitude (default deg).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_unit: Option<AngleUnit>,
    /// Text only: velocity columns [north, east, vertical] (m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vel_columns: Option<[usize; 3]>,
    /// Text only: frame of the velocity columns (default ned).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vel_frame: Option<VelFrame>,
    /// Text only: roll, pitch, yaw columns (deg, ZYX Euler of body FRD to NED).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rpy_columns: Option<[usize; 3]>,
    /// Text only: convention of the yaw column (default yaw).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_convention: Option<YawConvention>,
}

/// Speed file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpeedFormat {
    /// Generic text with a column map.
    Text,
}

/// Where vehicle speed (odometer, OBD-II) comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedSource {
    /// File format.
    pub format: SpeedFormat,
    /// Path of the file.
    pub path: PathBuf,
    /// Time column, default 0 (read in `time_base`).
    #[serde(default)]
    pub time_column: usize,
    /// GPS week column, for `time_base: gps_week_sow`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub week_column: Option<usize>,
    /// Speed column (m/s), default 1.
    #[serde(default = "one")]
    pub speed_column: usize,
    /// Added to every time of the file (s).
    #[serde(default, skip_serializing_if = "is_default")]
    pub time_offset_s: f64,
    /// How the time column reads (default `gps_sow`; `gps_week_sow` when only `week_column`
    /// is given): `gps_sow`, `gps_week_sow`, `gps_seconds`, `unix_s`/`utc_s`,
    /// `unix_ms`/`utc_ms`, `unix_us`, `unix_ns` — see [`super::time_base`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_base: Option<TimeBase>,
    /// The scenario's `gps_week`, filled at load; the week the run's seconds of week count
    /// in (`None`: unknown). Library callers building a source in code set it themselves.
    #[serde(skip)]
    pub gps_week: Option<u32>,
    /// Column separator.
    #[serde(default)]
    pub delimiter: Delimiter,
    /// Comment prefix.
    #[serde(default = "default_comment")]
    pub comment_prefix: String,
    /// Physical lines skipped at the top.
    #[serde(default)]
    pub header_lines: usize,
}

fn one() -> usize {
    1
}

/// Text-only keys that are present on a source, for the "only with format: text" check.
fn present(keys: &[(&'static str, bool)]) -> Vec<&'static str> {
    keys.iter().filter(|(_, p)| *p).map(|(k, _)| *k).collect()
}

fn check_distinct(cols: &[(&str, usize)]) -> Result<(), String> {
    for (i, (ka, a)) in cols.iter().enumerate() {
        for (kb, b) in cols.iter().skip(i + 1) {
            if a == b {
                return Err(format!("column {a} is used twice (by '{ka}' and '{kb}')"));
            }
        }
    }
    Ok(())
}

fn check_offset(key: &str, v: f64) -> Result<(), String> {
    if !v.is_finite() {
        return Err(format!("'{key}' must be a finite number"));
    }
    Ok(())
}

fn check_height(height: HeightDatum, undulation: Option<f64>) -> Result<(), String> {
    match (height, undulation) {
        (HeightDatum::Msl, None) => Err("'undulation_m' is required with 'height: msl'".to_string()),
        (HeightDatum::Msl, Some(n)) if !n.is_finite() || n.abs() > 150.0 => {
            Err(format!("'undulation_m' = {n} is not a plausible geoid undulation (|N| ≤ 150 m)"))
        }
        (HeightDatum::Ellipsoidal, Some(_)) => {
            Err("'undulation_m' is only used with 'height: msl' (the heights are ellipsoidal)".to_string())
        }
        _ => Ok(()),
    }
}

fn text_options(
    delimiter: Option<Delimiter>,
    comment: Option<&String>,
    header: Option<usize>,
) -> TextOptions {
    TextOptions {
        delimiter: delimiter.unwrap_or_default(),
        comment_prefix: comment.cloned().unwrap_or_else(default_comment),
        header_lines: header.unwrap_or(0),
    }
}

impl ImuSource {
    /// Check the description; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        if let Some(r) = self.rate_hz {
            if !r.is_finite() || r <= 0.0 {
                return Err(format!("'rate_hz' must be > 0 (got {r})"));
            }
        }
        check_offset("time_offset_s", self.time_offset_s)?;
        TimeBase::resolve(self.time_base, self.week_column)?;
        if self.axes.is_some() && self.sensor_to_body.is_some() {
            return Err("give either 'axes' or 'sensor_to_body', not both".to_string());
        }
        if let Some(name) = &self.axes {
            super::axes::axis_permutation(name).map_err(|e| format!("'axes': {e}"))?;
        }
        if let Some(m) = &self.sensor_to_body {
            super::axes::check_rotation(m).map_err(|e| format!("'sensor_to_body': {e}"))?;
        }
        let text_keys = present(&[
            ("delimiter", self.delimiter.is_some()),
            ("comment_prefix", self.comment_prefix.is_some()),
            ("header_lines", self.header_lines.is_some()),
            ("time_column", self.time_column.is_some()),
            ("week_column", self.week_column.is_some()),
            ("gyro_columns", self.gyro_columns.is_some()),
            ("accel_columns", self.accel_columns.is_some()),
            ("gyro_unit", self.gyro_unit.is_some()),
            ("accel_unit", self.accel_unit.is_some()),
        ]);
        match self.format {
            ImuFormat::Kfgins => {
                if let Some(k) = text_keys.first() {
                    return Err(format!(
                        "'{k}' only applies to 'format: text' (KF-GINS files have a fixed layout)"
                    ));
                }
            }
            ImuFormat::Text => {
                let g = self.gyro_columns.ok_or("'gyro_columns' is required with 'format: text'")?;
                let a = self.accel_columns.ok_or("'accel_columns' is required with 'format: text'")?;
                self.gyro_unit.ok_or(
                    "'gyro_unit' is required with 'format: text' (rad_per_s, deg_per_s, rad or deg)",
                )?;
                self.accel_unit
                    .ok_or("'accel_unit' is required with 'format: text' (m_per_s2, g or m_per_s)")?;
                let t = self.time_column.unwrap_or(0);
                let mut cols = vec![
                    ("time_column", t),
                    ("gyro_columns[0]", g[0]),
                    ("gyro_columns[1]", g[1]),
                    ("gyro_columns[2]", g[2]),
                    ("accel_columns[0]", a[0]),
                    ("accel_columns[1]", a[1]),
                    ("accel_columns[2]", a[2]),
                ];
                cols.extend(self.week_column.map(|w| ("week_column", w)));
                check_distinct(&cols)?;
            }
        }
        Ok(())
    }

    /// Tokenizer options (text format; KF-GINS files use the defaults).
    pub fn text_options(&self) -> TextOptions {
        text_options(self.delimiter, self.comment_prefix.as_ref(), self.header_lines)
    }

    /// The time base of the time column (validated: `gps_sow` if the keys conflict).
    pub fn resolved_time_base(&self) -> TimeBase {
        TimeBase::resolve(self.time_base, self.week_column).unwrap_or_default()
    }
}

impl GnssSource {
    /// Check the description; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        check_offset("time_offset_s", self.time_offset_s)?;
        TimeBase::resolve(self.time_base, self.week_column)?;
        if self.format == GnssFormat::RtklibPos && self.time_base.is_some() {
            return Err(
                "'time_base' does not apply to 'format: rtklib_pos' (its header names the time system)"
                    .to_string(),
            );
        }
        check_height(self.height, self.undulation_m)?;
        if !self.pos_std_floor_m.is_finite() || self.pos_std_floor_m <= 0.0 {
            return Err(format!("'pos_std_floor_m' must be > 0 (got {})", self.pos_std_floor_m));
        }
        if !self.vel_std_floor_mps.is_finite() || self.vel_std_floor_mps <= 0.0 {
            return Err(format!("'vel_std_floor_mps' must be > 0 (got {})", self.vel_std_floor_mps));
        }
        let text_keys = present(&[
            ("delimiter", self.delimiter.is_some()),
            ("comment_prefix", self.comment_prefix.is_some()),
            ("header_lines", self.header_lines.is_some()),
            ("week_column", self.week_column.is_some()),
            ("time_column", self.time_column.is_some()),
            ("lat_column", self.lat_column.is_some()),
            ("lon_column", self.lon_column.is_some()),
            ("height_column", self.height_column.is_some()),
            ("angle_unit", self.angle_unit.is_some()),
            ("pos_std_columns", self.pos_std_columns.is_some()),
            ("vel_columns", self.vel_columns.is_some()),
            ("vel_frame", self.vel_frame.is_some()),
            ("vel_std_columns", self.vel_std_columns.is_some()),
            ("quality_column", self.quality_column.is_some()),
        ]);
        match self.format {
            GnssFormat::Kfgins | GnssFormat::RtklibPos => {
                if let Some(k) = text_keys.first() {
                    return Err(format!("'{k}' only applies to 'format: text'"));
                }
                if self.format == GnssFormat::Kfgins && self.max_quality.is_some() {
                    return Err("'max_quality' needs a quality flag, which KF-GINS GNSS files do not have"
                        .to_string());
                }
            }
            GnssFormat::Text => {
                let mut cols = vec![
                    ("time_column", self.time_column.ok_or("'time_column' is required with 'format: text'")?),
                    ("lat_column", self.lat_column.ok_or("'lat_column' is required with 'format: text'")?),
                    ("lon_column", self.lon_column.ok_or("'lon_column' is required with 'format: text'")?),
                    (
                        "height_column",
                        self.height_column.ok_or("'height_column' is required with 'format: text'")?,
                    ),
                ];
                if let Some(w) = self.week_column {
                    cols.push(("week_column", w));
                }
                if let Some(q) = self.quality_column {
                    cols.push(("quality_column", q));
                }
                let names_std = ["pos_std_columns[0]", "pos_std_columns[1]", "pos_std_columns[2]"];
                let names_vel = ["vel_columns[0]", "vel_columns[1]", "vel_columns[2]"];
                let names_vstd = ["vel_std_columns[0]", "vel_std_columns[1]", "vel_std_columns[2]"];
                for (names, c) in [
                    (names_std, self.pos_std_columns),
                    (names_vel, self.vel_columns),
                    (names_vstd, self.vel_std_columns),
                ] {
                    if let Some(c) = c {
                        cols.extend(names.iter().copied().zip(c));
                    }
                }
                check_distinct(&cols)?;
                if self.vel_columns.is_none() {
                    if self.vel_std_columns.is_some() {
                        return Err("'vel_std_columns' needs 'vel_columns'".to_string());
                    }
                    if self.vel_frame.is_some() {
                        return Err("'vel_frame' needs 'vel_columns'".to_string());
                    }
                }
                if self.max_quality.is_some() && self.quality_column.is_none() {
                    return Err("'max_quality' needs 'quality_column' with 'format: text'".to_string());
                }
            }
        }
        Ok(())
    }

    /// Tokenizer options (text format).
    pub fn text_options(&self) -> TextOptions {
        text_options(self.delimiter, self.comment_prefix.as_ref(), self.header_lines)
    }

    /// The time base of the time column (validated: `gps_sow` if the keys conflict).
    pub fn resolved_time_base(&self) -> TimeBase {
        TimeBase::resolve(self.time_base, self.week_column).unwrap_or_default()
    }

    /// Add to a height of the file to get the ellipsoidal height.
    pub fn height_correction_m(&self) -> f64 {
        match self.height {
            HeightDatum::Ellipsoidal => 0.0,
            HeightDatum::Msl => self.undulation_m.unwrap_or(0.0),
        }
    }
}

impl ReferenceSource {
    /// Check the description; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        check_offset("time_offset_s", self.time_offset_s)?;
        TimeBase::resolve(self.time_base, self.week_column)?;
        check_height(self.height, self.undulation_m)?;
        let text_keys = present(&[
            ("delimiter", self.delimiter.is_some()),
            ("comment_prefix", self.comment_prefix.is_some()),
            ("header_lines", self.header_lines.is_some()),
            ("week_column", self.week_column.is_some()),
            ("time_base", self.time_base.is_some()),
            ("time_column", self.time_column.is_some()),
            ("lat_column", self.lat_column.is_some()),
            ("lon_column", self.lon_column.is_some()),
            ("height_column", self.height_column.is_some()),
            ("angle_unit", self.angle_unit.is_some()),
            ("vel_columns", self.vel_columns.is_some()),
            ("vel_frame", self.vel_frame.is_some()),
            ("rpy_columns", self.rpy_columns.is_some()),
            ("yaw_convention", self.yaw_convention.is_some()),
        ]);
        match self.format {
            ReferenceFormat::KfginsNav | ReferenceFormat::RtklibPos => {
                if let Some(k) = text_keys.first() {
                    return Err(format!("'{k}' only applies to 'format: text'"));
                }
            }
            ReferenceFormat::Text => {
                let mut cols = vec![
                    ("time_column", self.time_column.ok_or("'time_column' is required with 'format: text'")?),
                    ("lat_column", self.lat_column.ok_or("'lat_column' is required with 'format: text'")?),
                    ("lon_column", self.lon_column.ok_or("'lon_column' is required with 'format: text'")?),
                    (
                        "height_column",
                        self.height_column.ok_or("'height_column' is required with 'format: text'")?,
                    ),
                ];
                if let Some(w) = self.week_column {
                    cols.push(("week_column", w));
                }
                if let Some(c) = self.vel_columns {
                    cols.extend(["vel_columns[0]", "vel_columns[1]", "vel_columns[2]"].into_iter().zip(c));
                } else if self.vel_frame.is_some() {
                    return Err("'vel_frame' needs 'vel_columns'".to_string());
                }
                if let Some(c) = self.rpy_columns {
                    cols.extend(["rpy_columns[0]", "rpy_columns[1]", "rpy_columns[2]"].into_iter().zip(c));
                } else if self.yaw_convention.is_some() {
                    return Err("'yaw_convention' needs 'rpy_columns'".to_string());
                }
                check_distinct(&cols)?;
            }
        }
        Ok(())
    }

    /// Tokenizer options (text format).
    pub fn text_options(&self) -> TextOptions {
        text_options(self.delimiter, self.comment_prefix.as_ref(), self.header_lines)
    }

    /// The time base of the time column (validated: `gps_sow` if the keys conflict).
    pub fn resolved_time_base(&self) -> TimeBase {
        TimeBase::resolve(self.time_base, self.week_column).unwrap_or_default()
    }

    /// Add to a height of the file to get the ellipsoidal height.
    pub fn height_correction_m(&self) -> f64 {
        match self.height {
            HeightDatum::Ellipsoidal => 0.0,
            HeightDatum::Msl => self.undulation_m.unwrap_or(0.0),
        }
    }
}

impl SpeedSource {
    /// Check the description; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        check_offset("time_offset_s", self.time_offset_s)?;
        TimeBase::resolve(self.time_base, self.week_column)?;
        let mut cols = vec![("time_column", self.time_column), ("speed_column", self.speed_column)];
        cols.extend(self.week_column.map(|w| ("week_column", w)));
        check_distinct(&cols)
    }

    /// The time base of the time column (validated: `gps_sow` if the keys conflict).
    pub fn resolved_time_base(&self) -> TimeBase {
        TimeBase::resolve(self.time_base, self.week_column).unwrap_or_default()
    }

    /// Tokenizer options.
    pub fn text_options(&self) -> TextOptions {
        TextOptions {
            delimiter: self.delimiter,
            comment_prefix: self.comment_prefix.clone(),
            header_lines: self.header_lines,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readers_sources_yaml_and_validate() {
        let y =
            "format: text\npath: imu.txt\nrate_hz: 10\ngyro_columns: [1, 2, 3]\naccel_columns: [4, 5, 6]\n\
                 gyro_unit: rad_per_s\naccel_unit: m_per_s2\naxes: rfu\n";
        let s: ImuSource = crate::yaml::from_str(y).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.validate(), Ok(()));
        assert_eq!(s.gyro_unit, Some(GyroUnit::RadPerS));

        // Unknown key: rejected, with a line number.
        let e = crate::yaml::from_str::<ImuSource>("format: kfgins\npath: a\nrate: 3\n")
            .err()
            .map(|e| e.to_string());
        let e = e.unwrap_or_default();
        assert!(e.contains("rate") && e.contains("line 3"), "{e}");

        let mut bad = s.clone();
        bad.gyro_columns = Some([1, 2, 4]);
        assert!(bad.validate().err().unwrap_or_default().contains("used twice"));
        let mut bad = s.clone();
        bad.sensor_to_body = Some([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        assert!(bad.validate().err().unwrap_or_default().contains("not both"));
        let mut bad = s.clone();
        bad.axes = Some("xyz".into());
        assert!(bad.validate().err().unwrap_or_default().contains("'axes'"));
        let mut bad = s.clone();
        bad.gyro_unit = None;
        assert!(bad.validate().err().unwrap_or_default().contains("'gyro_unit'"));
        let mut bad = s;
        bad.format = ImuFormat::Kfgins;
        assert!(bad.validate().err().unwrap_or_default().contains("only applies"));
    }

    #[test]
    fn readers_sources_gnss_validate() {
        let y = "format: text\npath: g.txt\nheight: msl\nundulation_m: -34.1\ntime_column: 0\nlat_column: 1\n\
                 lon_column: 2\nheight_column: 3\npos_std_columns: [4, 5, 6]\nvel_columns: [7, 8, 9]\nvel_frame: enu\n";
        let s: GnssSource = crate::yaml::from_str(y).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.validate(), Ok(()));
        assert_eq!(s.pos_std_floor_m, 0.01);
        assert!((s.height_correction_m() + 34.1).abs() < 1e-12);
        let mut bad = s.clone();
        bad.undulation_m = None;
        assert!(bad.validate().err().unwrap_or_default().contains("'undulation_m'"));
        let mut bad = s.clone();
        bad.vel_columns = Some([7, 8, 3]);
        assert!(bad.validate().err().unwrap_or_default().contains("height_column"));
        let mut bad = s;
        bad.max_quality = Some(1);
        assert!(bad.validate().err().unwrap_or_default().contains("quality_column"));
        let r: GnssSource = crate::yaml::from_str("format: rtklib_pos\npath: a.pos\nmax_quality: 2\n")
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.validate(), Ok(()));
        let mut bad = r;
        bad.time_base = Some(TimeBase::UnixMs);
        assert!(bad.validate().err().unwrap_or_default().contains("header names the time system"));
    }

    #[test]
    fn readers_sources_time_base_keys() {
        let imu = |extra: &str| {
            crate::yaml::from_str::<ImuSource>(&format!(
                "format: text\npath: i.txt\ngyro_columns: [1, 2, 3]\naccel_columns: [4, 5, 6]\n\
                 gyro_unit: rad_per_s\naccel_unit: m_per_s2\n{extra}"
            ))
            .map_err(|e| e.to_string())
            .and_then(|s| s.validate().map(|()| s.resolved_time_base()))
        };
        assert_eq!(imu(""), Ok(TimeBase::GpsSow));
        assert_eq!(imu("time_base: unix_ms\n"), Ok(TimeBase::UnixMs));
        assert_eq!(imu("week_column: 7\n"), Ok(TimeBase::GpsWeekSow));
        assert!(imu("week_column: 6\n").err().unwrap_or_default().contains("used twice"));
        assert!(imu("time_base: gps_week_sow\n").err().unwrap_or_default().contains("needs 'week_column'"));
        assert!(imu("time_base: unix_s\nweek_column: 7\n")
            .err()
            .unwrap_or_default()
            .contains("only applies"));
        assert!(imu("time_base: sow\n").err().unwrap_or_default().contains("time_base"));
        let r: ReferenceSource =
            crate::yaml::from_str("format: kfgins_nav\npath: t.nav\ntime_base: unix_s\n")
                .unwrap_or_else(|e| panic!("{e}"));
        assert!(r.validate().err().unwrap_or_default().contains("'time_base' only applies"));
    }

    #[test]
    fn readers_sources_reference_and_speed() {
        let y = "format: text\npath: t.txt\ntime_column: 0\nlat_column: 1\nlon_column: 2\nheight_column: 3\n\
                 vel_columns: [4, 5, 6]\nvel_frame: neu\nrpy_columns: [7, 8, 9]\nyaw_convention: azimuth_0_360\n";
        let s: ReferenceSource = crate::yaml::from_str(y).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.validate(), Ok(()));
        assert_eq!(s.vel_frame, Some(VelFrame::Enu));
        assert_eq!(s.yaw_convention, Some(YawConvention::Azimuth0To360));
        let sp: SpeedSource =
            crate::yaml::from_str("format: text\npath: o.txt\n").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(sp.validate(), Ok(()));
        assert_eq!((sp.time_column, sp.speed_column), (0, 1));
    }
}

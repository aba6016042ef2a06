//! Generic text files with a column map declared in the scenario (GNSS, reference, speed).
//!
//! Columns are 0-based. Vector columns are listed by component (north, east, vertical); see
//! [`super::sources`]. Times: the time column (and the week column) read in the source's
//! `time_base` ([`super::time_base`]). Lines with fewer columns than the largest index used
//! are errors.

use ins_models::types::{Geodetic, ReferencePoint, SpeedSample};
use nalgebra::Vector3;

use super::error::ReadError;
use super::kfgins::{check_lat_lon, check_std, wrap_deg};
use super::sources::{AngleUnit, GnssSource, ReferenceSource, SpeedSource, VelFrame, YawConvention};
use super::text::{LineReader, TimeOrder};
use super::time_base::TimeColumns;
use super::RawFix;

/// Shared position/time part of a column map.
#[derive(Debug)]
struct PosMap {
    time: TimeColumns,
    lat: usize,
    lon: usize,
    h: usize,
    angle_to_deg: f64,
}

fn angle_to_deg(u: Option<AngleUnit>) -> f64 {
    match u.unwrap_or_default() {
        AngleUnit::Deg => 1.0,
        AngleUnit::Rad => ins_models::units::DEG_PER_RAD,
    }
}

fn missing(file: &std::path::Path, key: &str) -> ReadError {
    ReadError::file(file, format!("'{key}' is required with 'format: text'"))
}

impl PosMap {
    /// Run time and position (deg → rad) of the current line.
    fn read(&mut self, l: &LineReader) -> Result<(f64, Geodetic), ReadError> {
        let t = self.time.read(l)?;
        let lat = l.f64(self.lat, "lat")? * self.angle_to_deg;
        let lon = l.f64(self.lon, "lon")? * self.angle_to_deg;
        check_lat_lon(l, lat, lon)?;
        let h = l.f64(self.h, "height")?;
        Ok((t, Geodetic::from_deg(lat, lon, h)))
    }

    fn max_col(&self) -> usize {
        [self.time.max_col(), self.lat, self.lon, self.h].into_iter().max().unwrap_or(0)
    }
}

fn vec3(l: &LineReader, cols: [usize; 3], names: [&str; 3]) -> Result<Vector3<f64>, ReadError> {
    Ok(Vector3::new(l.f64(cols[0], names[0])?, l.f64(cols[1], names[1])?, l.f64(cols[2], names[2])?))
}

fn to_ned(v: Vector3<f64>, frame: VelFrame) -> Vector3<f64> {
    match frame {
        VelFrame::Ned => v,
        VelFrame::Enu => Vector3::new(v.x, v.y, -v.z),
    }
}

fn max3(c: Option<[usize; 3]>) -> usize {
    c.map_or(0, |c| c.into_iter().max().unwrap_or(0))
}

/// Parses the data lines of a generic GNSS text file one at a time (heights as in the file,
/// std `None` when not mapped).
#[derive(Debug)]
pub(crate) struct GnssParser {
    map: PosMap,
    frame: VelFrame,
    min_cols: usize,
    pos_std: Option<[usize; 3]>,
    vel: Option<[usize; 3]>,
    vel_std: Option<[usize; 3]>,
    quality: Option<usize>,
    order: TimeOrder,
}

impl GnssParser {
    /// The parser of the column map of `src` (errors name `file`).
    pub(crate) fn new(src: &GnssSource, file: &std::path::Path) -> Result<Self, ReadError> {
        let map = PosMap {
            time: TimeColumns::new(
                src.resolved_time_base(),
                src.time_column.ok_or_else(|| missing(file, "time_column"))?,
                src.week_column,
                src.gps_week,
            ),
            lat: src.lat_column.ok_or_else(|| missing(file, "lat_column"))?,
            lon: src.lon_column.ok_or_else(|| missing(file, "lon_column"))?,
            h: src.height_column.ok_or_else(|| missing(file, "height_column"))?,
            angle_to_deg: angle_to_deg(src.angle_unit),
        };
        let min_cols = 1 + [
            map.max_col(),
            max3(src.pos_std_columns),
            max3(src.vel_columns),
            max3(src.vel_std_columns),
            src.quality_column.unwrap_or(0),
        ]
        .into_iter()
        .max()
        .unwrap_or(0);
        Ok(Self {
            map,
            frame: src.vel_frame.unwrap_or_default(),
            min_cols,
            pos_std: src.pos_std_columns,
            vel: src.vel_columns,
            vel_std: src.vel_std_columns,
            quality: src.quality_column,
            order: TimeOrder::default(),
        })
    }

    /// The next fix of `l`, `None` at the end of the file.
    pub(crate) fn next(&mut self, l: &mut LineReader) -> Result<Option<RawFix>, ReadError> {
        if !l.next_record()? {
            return Ok(None);
        }
        l.require_columns(self.min_cols)?;
        let (t, pos) = self.map.read(l)?;
        self.order.check(l.file(), l.line(), t)?;
        let std = match self.pos_std {
            Some(c) => {
                let s = vec3(l, c, ["std_n", "std_e", "std_d"])?;
                check_std(l, &s, &["std_n", "std_e", "std_d"])?;
                Some(s)
            }
            None => None,
        };
        let vel = match self.vel {
            Some(c) => Some(to_ned(vec3(l, c, ["vel_n", "vel_e", "vel_vertical"])?, self.frame)),
            None => None,
        };
        let vel_std = match self.vel_std {
            Some(c) => {
                let s = vec3(l, c, ["std_vn", "std_ve", "std_vvertical"])?;
                check_std(l, &s, &["std_vn", "std_ve", "std_vvertical"])?;
                Some(s)
            }
            None => None,
        };
        let quality = match self.quality {
            Some(c) => {
                let q = l.f64(c, "quality")?;
                if !(0.0..=255.0).contains(&q) || q.fract() != 0.0 {
                    return Err(l.field_error("quality", format!("not a quality flag: \"{}\"", l.token(c))));
                }
                Some(q as u8)
            }
            None => None,
        };
        Ok(Some(RawFix { t, pos, std, vel, vel_std, quality, line: l.line() }))
    }
}

/// Read a generic reference text file (heights as in the file, no offset applied).
pub(crate) fn read_reference(
    src: &ReferenceSource,
    l: &mut LineReader,
) -> Result<Vec<ReferencePoint>, ReadError> {
    let file = l.file().to_path_buf();
    let mut map = PosMap {
        time: TimeColumns::new(
            src.resolved_time_base(),
            src.time_column.ok_or_else(|| missing(&file, "time_column"))?,
            src.week_column,
            src.gps_week,
        ),
        lat: src.lat_column.ok_or_else(|| missing(&file, "lat_column"))?,
        lon: src.lon_column.ok_or_else(|| missing(&file, "lon_column"))?,
        h: src.height_column.ok_or_else(|| missing(&file, "height_column"))?,
        angle_to_deg: angle_to_deg(src.angle_unit),
    };
    let frame = src.vel_frame.unwrap_or_default();
    let yaw_conv = src.yaw_convention.unwrap_or_default();
    let min_cols =
        1 + [map.max_col(), max3(src.vel_columns), max3(src.rpy_columns)].into_iter().max().unwrap_or(0);
    let mut out = Vec::new();
    let mut order = TimeOrder::default();
    while l.next_record()? {
        l.require_columns(min_cols)?;
        let (t, pos) = map.read(l)?;
        order.check(&file, l.line(), t)?;
        let vel_n = match src.vel_columns {
            Some(c) => Some(to_ned(vec3(l, c, ["vel_n", "vel_e", "vel_vertical"])?, frame)),
            None => None,
        };
        let rpy_rad = match src.rpy_columns {
            Some(c) => {
                let a = vec3(l, c, ["roll", "pitch", "yaw"])?;
                if yaw_conv == YawConvention::Azimuth0To360 && !(-1e-9..=360.0 + 1e-9).contains(&a.z) {
                    return Err(l.field_error("yaw", format!("azimuth {} deg outside [0, 360]", a.z)));
                }
                if a.y.abs() > 90.0 {
                    return Err(l.field_error("pitch", format!("pitch {} deg outside [−90, 90]", a.y)));
                }
                Some(Vector3::new(wrap_deg(a.x).to_radians(), a.y.to_radians(), wrap_deg(a.z).to_radians()))
            }
            None => None,
        };
        out.push(ReferencePoint { t_s: t, pos, vel_n, rpy_rad });
    }
    Ok(out)
}

/// Parses the data lines of a speed text file one at a time (time offset applied).
#[derive(Debug)]
pub(crate) struct SpeedParser {
    time: TimeColumns,
    speed: usize,
    offset_s: f64,
    min_cols: usize,
    order: TimeOrder,
}

impl SpeedParser {
    /// The parser of the column map of `src`.
    pub(crate) fn new(src: &SpeedSource) -> Self {
        Self {
            time: TimeColumns::new(src.resolved_time_base(), src.time_column, src.week_column, src.gps_week),
            speed: src.speed_column,
            offset_s: src.time_offset_s,
            min_cols: 1 + src.time_column.max(src.speed_column).max(src.week_column.unwrap_or(0)),
            order: TimeOrder::default(),
        }
    }

    /// The next sample of `l`, `None` at the end of the file.
    pub(crate) fn next(&mut self, l: &mut LineReader) -> Result<Option<SpeedSample>, ReadError> {
        if !l.next_record()? {
            return Ok(None);
        }
        l.require_columns(self.min_cols)?;
        let t = self.time.read(l)?;
        self.order.check(l.file(), l.line(), t)?;
        let speed_mps = l.f64(self.speed, "speed")?;
        Ok(Some(SpeedSample { t_s: t + self.offset_s, speed_mps }))
    }
}

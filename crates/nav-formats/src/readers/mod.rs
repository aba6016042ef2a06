//! Data readers: IMU, GNSS, reference trajectories and vehicle speed.
//!
//! The scenario describes each input with a source struct ([`ImuSource`], [`GnssSource`],
//! [`ReferenceSource`], [`SpeedSource`]; see [`sources`]), and the caller resolves its path.
//! Formats: KF-GINS text ([`kfgins`]), RTKLIB `.pos` ([`rtklib`]) and generic whitespace/CSV
//! text with a column map ([`generic`], tokenizer in [`text`]).
//!
//! What the readers guarantee about their output:
//! - SI units, radians, body FRD (IMU), NED (velocities), ellipsoidal heights
//!   (`h = h_msl + undulation_m` with `height: msl`).
//! - Times are GPS seconds of the scenario's week (continued across a week rollover),
//!   converted from the source's `time_base` ([`time_base`]: GPS seconds of week, week and
//!   seconds, GPS seconds, Unix s/ms/µs/ns with the leap seconds), plus the source's
//!   `time_offset_s`, strictly increasing (duplicates and backward steps are errors naming
//!   both lines and times).
//! - Every value is finite; bad input returns a [`ReadError`] naming the file, the line and the
//!   column; nothing panics.
//! - GNSS position std below `pos_std_floor_m` (zero or missing included) is raised to the
//!   floor, velocity std likewise with `vel_std_floor_mps`; zero/missing values and dropped
//!   epochs are reported once per file as a [`ReadWarning`] with a count and the first line.
//!
//! The IMU, GNSS and speed readers stream ([`ImuReader`], [`GnssReader`], [`SpeedReader`]: one
//! line at a time into reused buffers); [`load_gnss`] and [`load_speed`] collect them. The
//! reference trajectory is loaded whole ([`load_reference`]: it is only there for evaluation).

pub mod array;
pub mod axes;
pub mod error;
pub mod generic;
pub mod imu;
pub mod kfgins;
pub mod rtklib;
pub mod sources;
pub mod text;
pub mod time_base;

#[cfg(test)]
mod real_data_tests;

use std::path::Path;

use ins_models::types::{Geodetic, GnssFix, ReferencePoint, SpeedSample};
use nalgebra::Vector3;

pub use error::{ReadError, ReadWarning};
pub use imu::{load_imu, ImuReader};
pub use rtklib::{read_rtklib_pos, RtkEpoch, RtkPosFile};
pub use sources::{
    AccelUnit, AngleUnit, GnssFormat, GnssSource, GyroUnit, HeightDatum, ImuFormat, ImuSource,
    ReferenceFormat, ReferenceSource, SpeedFormat, SpeedSource, VelFrame, YawConvention,
};
pub use text::{Delimiter, TextOptions};
pub use time_base::TimeBase;

use error::WarningCounter;
use text::{LineReader, TextOptions as Opts};

/// A GNSS epoch as parsed, before datum, offset, quality filter and floors.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RawFix {
    /// File time (s).
    pub t: f64,
    /// Position, height as in the file.
    pub pos: Geodetic,
    /// Position std N, E, D (m), `None` when the file has none.
    pub std: Option<Vector3<f64>>,
    /// Velocity NED (m/s).
    pub vel: Option<Vector3<f64>>,
    /// Velocity std NED (m/s).
    pub vel_std: Option<Vector3<f64>>,
    /// Quality flag.
    pub quality: Option<u8>,
    /// Line (1-based).
    pub line: usize,
}

fn invalid(path: &Path, what: &str, m: String) -> ReadError {
    ReadError::file(path, format!("invalid {what} source: {m}"))
}

/// The parser of one GNSS format.
#[derive(Debug)]
enum GnssParser {
    Kfgins(kfgins::GnssParser),
    Text(generic::GnssParser),
    Rtklib(Box<rtklib::RtkParser>),
}

/// Which standard deviations of a GNSS file the measurements take (the GNSS warnings about
/// missing or floored std are given only for what is used).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GnssStdUse {
    /// A position measurement uses the file's position std (no fixed `std_m`), so the floor
    /// `pos_std_floor_m` matters.
    pub position: bool,
    /// A velocity measurement uses the file's velocity std (no fixed `std_mps`).
    pub velocity: bool,
}

impl Default for GnssStdUse {
    /// Not known: every warning.
    fn default() -> Self {
        Self { position: true, velocity: true }
    }
}

/// Datum, offset, quality filter and floors of the fixes of one file, one fix at a time, and
/// the counts behind its warnings.
#[derive(Debug)]
struct GnssFinisher {
    dh: f64,
    offset_s: f64,
    pos_floor_m: f64,
    vel_floor_mps: f64,
    max_quality: Option<u8>,
    /// Epochs parsed, and what the first one had (position std; velocity, velocity std).
    parsed: usize,
    first: Option<(bool, bool, bool)>,
    kept: usize,
    dropped_q: WarningCounter,
    zero_pos: WarningCounter,
    zero_vel: WarningCounter,
    std_use: GnssStdUse,
}

impl GnssFinisher {
    fn new(src: &GnssSource) -> Self {
        Self {
            dh: src.height_correction_m(),
            offset_s: src.time_offset_s,
            pos_floor_m: src.pos_std_floor_m,
            vel_floor_mps: src.vel_std_floor_mps,
            max_quality: src.max_quality,
            parsed: 0,
            first: None,
            kept: 0,
            dropped_q: WarningCounter::default(),
            zero_pos: WarningCounter::default(),
            zero_vel: WarningCounter::default(),
            std_use: GnssStdUse::default(),
        }
    }

    /// The fix of `r`, `None` if the quality filter drops it.
    fn finish(&mut self, r: &RawFix) -> Option<GnssFix> {
        self.parsed += 1;
        self.first.get_or_insert((r.std.is_some(), r.vel.is_some(), r.vel_std.is_some()));
        if let (Some(max), Some(q)) = (self.max_quality, r.quality) {
            if q > max {
                self.dropped_q.hit(r.line);
                return None;
            }
        }
        let pos_std_m = match r.std {
            Some(s) => {
                if s.iter().any(|v| *v == 0.0) {
                    self.zero_pos.hit(r.line);
                }
                s.map(|v| v.max(self.pos_floor_m))
            }
            None => Vector3::repeat(self.pos_floor_m),
        };
        let vel_std_mps = r.vel_std.map(|s| {
            if s.iter().any(|v| *v == 0.0) {
                self.zero_vel.hit(r.line);
            }
            s.map(|v| v.max(self.vel_floor_mps))
        });
        self.kept += 1;
        Some(GnssFix {
            t_s: r.t + self.offset_s,
            pos: Geodetic::new(r.pos.lat_rad, r.pos.lon_rad, r.pos.h_m + self.dh),
            pos_std_m,
            vel_n: r.vel,
            vel_std_mps,
            quality: r.quality,
        })
    }

    /// The warnings, once per kind, about the fixes finished so far.
    fn warnings(&self, path: &Path) -> Vec<ReadWarning> {
        let mut warnings = Vec::new();
        let GnssStdUse { position, velocity } = self.std_use;
        if position && self.first.is_some_and(|(std, _, _)| !std) {
            warnings.push(ReadWarning::file(
                path,
                format!(
                    "no position standard deviation in the file: all {} epochs use pos_std_floor_m = {} m",
                    self.parsed, self.pos_floor_m
                ),
            ));
        }
        if velocity && self.first.is_some_and(|(_, vel, vel_std)| vel && !vel_std) {
            warnings.push(ReadWarning::file(
                path,
                format!(
                    "velocity without standard deviation: gnss_velocity uses {} m/s (set its std_mps)",
                    measurements::gnss_velocity::DEFAULT_STD_MPS
                ),
            ));
        }
        if position {
            self.zero_pos.flush(
                path,
                None,
                &format!(
                    "epoch(s) with a zero position std, raised to pos_std_floor_m = {} m",
                    self.pos_floor_m
                ),
                &mut warnings,
            );
        }
        if !velocity {
            return self.last_warnings(path, warnings);
        }
        self.zero_vel.flush(
            path,
            None,
            &format!(
                "epoch(s) with a zero velocity std, raised to vel_std_floor_mps = {} m/s",
                self.vel_floor_mps
            ),
            &mut warnings,
        );
        self.last_warnings(path, warnings)
    }

    /// `warnings` and those about the epochs dropped or kept.
    fn last_warnings(&self, path: &Path, mut warnings: Vec<ReadWarning>) -> Vec<ReadWarning> {
        if let Some(max) = self.max_quality {
            self.dropped_q.flush(
                path,
                Some("Q"),
                &format!("epoch(s) dropped with quality flag > max_quality = {max}"),
                &mut warnings,
            );
        }
        if self.kept == 0 {
            warnings.push(ReadWarning::file(path, "no GNSS epoch kept"));
        }
        warnings
    }
}

/// The text options of the GNSS file described by `src`.
fn gnss_text_options(src: &GnssSource) -> Opts {
    match src.format {
        GnssFormat::Kfgins => Opts::default(),
        GnssFormat::Text => src.text_options(),
        GnssFormat::RtklibPos => rtklib::text_options(),
    }
}

/// A streaming reader of a GNSS file: an iterator over its fixes in time order (datum,
/// offset, quality filter and floors applied), reading one line at a time into a reused
/// buffer. After an error it yields nothing more. [`load_gnss`] collects it.
#[derive(Debug)]
pub struct GnssReader {
    lines: LineReader,
    parser: GnssParser,
    finisher: GnssFinisher,
    done: bool,
}

impl GnssReader {
    /// Open the GNSS file described by `src` at `path` (already resolved).
    pub fn open(src: &GnssSource, path: &Path) -> Result<Self, ReadError> {
        src.validate().map_err(|m| invalid(path, "GNSS", m))?;
        Self::with_lines(src, LineReader::open(path, gnss_text_options(src))?)
    }

    /// Read from any buffered source; `name` is used in messages (tests, fuzzing).
    pub fn from_reader(
        src: &GnssSource,
        name: &Path,
        reader: Box<dyn std::io::BufRead + Send>,
    ) -> Result<Self, ReadError> {
        src.validate().map_err(|m| invalid(name, "GNSS", m))?;
        Self::with_lines(src, LineReader::from_reader(name, reader, gnss_text_options(src)))
    }

    fn with_lines(src: &GnssSource, lines: LineReader) -> Result<Self, ReadError> {
        let parser = match src.format {
            GnssFormat::Kfgins => GnssParser::Kfgins(kfgins::GnssParser::new(src)),
            GnssFormat::Text => GnssParser::Text(generic::GnssParser::new(src, lines.file())?),
            GnssFormat::RtklibPos => GnssParser::Rtklib(Box::default()),
        };
        Ok(Self { lines, parser, finisher: GnssFinisher::new(src), done: false })
    }

    /// Say which std the measurements take from the file (the warnings concern only those).
    pub fn with_std_use(mut self, std_use: GnssStdUse) -> Self {
        self.finisher.std_use = std_use;
        self
    }

    /// The file read.
    pub fn file(&self) -> &Path {
        self.lines.file()
    }

    /// The warnings about the fixes read so far (complete once the iterator has ended), once
    /// per kind.
    pub fn warnings(&self) -> Vec<ReadWarning> {
        self.finisher.warnings(self.lines.file())
    }

    fn next_raw(&mut self) -> Result<Option<RawFix>, ReadError> {
        let l = &mut self.lines;
        Ok(match &mut self.parser {
            GnssParser::Kfgins(p) => p.next(l)?,
            GnssParser::Text(p) => p.next(l)?,
            GnssParser::Rtklib(p) => p.next(l)?.map(|e| RawFix {
                t: e.t_s,
                pos: e.pos,
                std: Some(e.pos_std_m),
                vel: e.vel_n,
                vel_std: e.vel_std_mps,
                quality: Some(e.quality),
                line: e.line,
            }),
        })
    }
}

impl Iterator for GnssReader {
    type Item = Result<GnssFix, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.done {
            match self.next_raw() {
                Ok(Some(r)) => {
                    if let Some(f) = self.finisher.finish(&r) {
                        return Some(Ok(f));
                    }
                }
                Ok(None) => self.done = true,
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
        None
    }
}

/// Load a GNSS file described by `src` from `path` (already resolved): [`GnssReader`]
/// collected.
pub fn load_gnss(src: &GnssSource, path: &Path) -> Result<(Vec<GnssFix>, Vec<ReadWarning>), ReadError> {
    let mut r = GnssReader::open(src, path)?;
    let fixes = r.by_ref().collect::<Result<Vec<_>, _>>()?;
    Ok((fixes, r.warnings()))
}

/// Load a reference trajectory described by `src` from `path` (already resolved).
pub fn load_reference(
    src: &ReferenceSource,
    path: &Path,
) -> Result<(Vec<ReferencePoint>, Vec<ReadWarning>), ReadError> {
    src.validate().map_err(|m| invalid(path, "reference", m))?;
    reference_from_lines(src, LineReader::open(path, reference_text_options(src))?)
}

/// [`load_reference`] from any buffered source; `name` is used in messages (tests, fuzzing).
pub fn load_reference_from(
    src: &ReferenceSource,
    name: &Path,
    reader: Box<dyn std::io::BufRead + Send>,
) -> Result<(Vec<ReferencePoint>, Vec<ReadWarning>), ReadError> {
    src.validate().map_err(|m| invalid(name, "reference", m))?;
    reference_from_lines(src, LineReader::from_reader(name, reader, reference_text_options(src)))
}

/// The text options of the reference file described by `src`.
fn reference_text_options(src: &ReferenceSource) -> Opts {
    match src.format {
        ReferenceFormat::KfginsNav => Opts::default(),
        ReferenceFormat::Text => src.text_options(),
        ReferenceFormat::RtklibPos => rtklib::text_options(),
    }
}

fn reference_from_lines(
    src: &ReferenceSource,
    mut lines: LineReader,
) -> Result<(Vec<ReferencePoint>, Vec<ReadWarning>), ReadError> {
    let file = lines.file().to_path_buf();
    let mut points = match src.format {
        ReferenceFormat::KfginsNav => kfgins::read_nav(&mut lines)?,
        ReferenceFormat::Text => generic::read_reference(src, &mut lines)?,
        ReferenceFormat::RtklibPos => rtklib::read_rtklib_pos_from(lines)?
            .epochs
            .iter()
            .map(|e| ReferencePoint { t_s: e.t_s, pos: e.pos, vel_n: e.vel_n, rpy_rad: None })
            .collect(),
    };
    let dh = src.height_correction_m();
    for p in &mut points {
        p.t_s += src.time_offset_s;
        p.pos.h_m += dh;
    }
    let mut warnings = Vec::new();
    if points.is_empty() {
        warnings.push(ReadWarning::file(&file, "no reference epoch in the file"));
    }
    Ok((points, warnings))
}

/// A streaming reader of a vehicle-speed file: an iterator over its samples in time order
/// (time offset applied), one line at a time. After an error it yields nothing more.
#[derive(Debug)]
pub struct SpeedReader {
    lines: LineReader,
    parser: generic::SpeedParser,
    done: bool,
}

impl SpeedReader {
    /// Open the speed file described by `src` at `path` (already resolved).
    pub fn open(src: &SpeedSource, path: &Path) -> Result<Self, ReadError> {
        src.validate().map_err(|m| invalid(path, "speed", m))?;
        let lines = LineReader::open(path, src.text_options())?;
        Ok(Self { lines, parser: generic::SpeedParser::new(src), done: false })
    }

    /// Read from any buffered source; `name` is used in messages (tests, fuzzing).
    pub fn from_reader(
        src: &SpeedSource,
        name: &Path,
        reader: Box<dyn std::io::BufRead + Send>,
    ) -> Result<Self, ReadError> {
        src.validate().map_err(|m| invalid(name, "speed", m))?;
        let lines = LineReader::from_reader(name, reader, src.text_options());
        Ok(Self { lines, parser: generic::SpeedParser::new(src), done: false })
    }

    /// The file read.
    pub fn file(&self) -> &Path {
        self.lines.file()
    }
}

impl Iterator for SpeedReader {
    type Item = Result<SpeedSample, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let r = self.parser.next(&mut self.lines).transpose();
        if !matches!(r, Some(Ok(_))) {
            self.done = true;
        }
        r
    }
}

/// Load a vehicle-speed file described by `src` from `path` (already resolved):
/// [`SpeedReader`] collected.
pub fn load_speed(src: &SpeedSource, path: &Path) -> Result<Vec<SpeedSample>, ReadError> {
    SpeedReader::open(src, path)?.collect()
}

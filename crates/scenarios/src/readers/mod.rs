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
//! - Times are GPS seconds (of week, continued across a week rollover), plus the source's
//!   `time_offset_s`, strictly increasing (duplicates and backward steps are errors naming
//!   both lines and times).
//! - Every value is finite; bad input returns a [`ReadError`] naming the file, the line and the
//!   column; nothing panics.
//! - GNSS position std below `pos_std_floor_m` (zero or missing included) is raised to the
//!   floor, velocity std likewise with `vel_std_floor_mps`; zero/missing values and dropped
//!   epochs are reported once per file as a [`ReadWarning`] with a count and the first line.
//!
//! The IMU reader streams ([`ImuReader`]); the others load the whole file (GNSS, reference and
//! speed files are small).

pub mod axes;
pub mod error;
pub mod generic;
pub mod imu;
pub mod kfgins;
pub mod rtklib;
pub mod sources;
pub mod text;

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

/// Load a GNSS file described by `src` from `path` (already resolved).
pub fn load_gnss(src: &GnssSource, path: &Path) -> Result<(Vec<GnssFix>, Vec<ReadWarning>), ReadError> {
    src.validate().map_err(|m| invalid(path, "GNSS", m))?;
    let raw = match src.format {
        GnssFormat::Kfgins => kfgins::read_gnss(&mut LineReader::open(path, Opts::default())?)?,
        GnssFormat::Text => generic::read_gnss(src, &mut LineReader::open(path, src.text_options())?)?,
        GnssFormat::RtklibPos => read_rtklib_pos(path)?
            .epochs
            .iter()
            .map(|e| RawFix {
                t: e.t_s,
                pos: e.pos,
                std: Some(e.pos_std_m),
                vel: e.vel_n,
                vel_std: e.vel_std_mps,
                quality: Some(e.quality),
                line: e.line,
            })
            .collect(),
    };
    finish_gnss(src, path, raw)
}

/// Datum, offset, quality filter and floors; warnings once per kind.
fn finish_gnss(
    src: &GnssSource,
    path: &Path,
    raw: Vec<RawFix>,
) -> Result<(Vec<GnssFix>, Vec<ReadWarning>), ReadError> {
    let dh = src.height_correction_m();
    let mut warnings = Vec::new();
    let mut dropped_q = WarningCounter::default();
    let mut zero_pos = WarningCounter::default();
    let mut zero_vel = WarningCounter::default();
    let mut out = Vec::with_capacity(raw.len());
    for r in &raw {
        if let (Some(max), Some(q)) = (src.max_quality, r.quality) {
            if q > max {
                dropped_q.hit(r.line);
                continue;
            }
        }
        let pos_std_m = match r.std {
            Some(s) => {
                if s.iter().any(|v| *v == 0.0) {
                    zero_pos.hit(r.line);
                }
                s.map(|v| v.max(src.pos_std_floor_m))
            }
            None => Vector3::repeat(src.pos_std_floor_m),
        };
        let vel_std_mps = r.vel_std.map(|s| {
            if s.iter().any(|v| *v == 0.0) {
                zero_vel.hit(r.line);
            }
            s.map(|v| v.max(src.vel_std_floor_mps))
        });
        out.push(GnssFix {
            t_s: r.t + src.time_offset_s,
            pos: Geodetic::new(r.pos.lat_rad, r.pos.lon_rad, r.pos.h_m + dh),
            pos_std_m,
            vel_n: r.vel,
            vel_std_mps,
            quality: r.quality,
        });
    }
    if raw.first().is_some_and(|r| r.std.is_none()) {
        warnings.push(ReadWarning::file(
            path,
            format!(
                "no position standard deviation in the file: all {} epochs use pos_std_floor_m = {} m",
                raw.len(),
                src.pos_std_floor_m
            ),
        ));
    }
    if raw.first().is_some_and(|r| r.vel.is_some() && r.vel_std.is_none()) {
        warnings.push(ReadWarning::file(path, "velocity without standard deviation: vel_std_mps left unset"));
    }
    zero_pos.flush(
        path,
        None,
        &format!("epoch(s) with a zero position std, raised to pos_std_floor_m = {} m", src.pos_std_floor_m),
        &mut warnings,
    );
    zero_vel.flush(
        path,
        None,
        &format!(
            "epoch(s) with a zero velocity std, raised to vel_std_floor_mps = {} m/s",
            src.vel_std_floor_mps
        ),
        &mut warnings,
    );
    if let Some(max) = src.max_quality {
        dropped_q.flush(
            path,
            Some("Q"),
            &format!("epoch(s) dropped with quality flag > max_quality = {max}"),
            &mut warnings,
        );
    }
    if out.is_empty() {
        warnings.push(ReadWarning::file(path, "no GNSS epoch kept"));
    }
    Ok((out, warnings))
}

/// Load a reference trajectory described by `src` from `path` (already resolved).
pub fn load_reference(
    src: &ReferenceSource,
    path: &Path,
) -> Result<(Vec<ReferencePoint>, Vec<ReadWarning>), ReadError> {
    src.validate().map_err(|m| invalid(path, "reference", m))?;
    let mut points = match src.format {
        ReferenceFormat::KfginsNav => kfgins::read_nav(&mut LineReader::open(path, Opts::default())?)?,
        ReferenceFormat::Text => {
            generic::read_reference(src, &mut LineReader::open(path, src.text_options())?)?
        }
        ReferenceFormat::RtklibPos => read_rtklib_pos(path)?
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
        warnings.push(ReadWarning::file(path, "no reference epoch in the file"));
    }
    Ok((points, warnings))
}

/// Load a vehicle-speed file described by `src` from `path` (already resolved).
pub fn load_speed(src: &SpeedSource, path: &Path) -> Result<Vec<SpeedSample>, ReadError> {
    src.validate().map_err(|m| invalid(path, "speed", m))?;
    generic::read_speed(src, &mut LineReader::open(path, src.text_options())?)
}

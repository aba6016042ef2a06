//! Streaming IMU reader (KF-GINS increments and generic text).
//!
//! [`ImuReader`] is an iterator of `Result<ImuIncrement, ReadError>` over a buffered file: one
//! line buffer is reused, nothing is allocated per line (except for errors), so hours-long
//! files stream in constant memory. Each sample is
//! 1. parsed (time, three gyro and three accelerometer values, sensor axes),
//! 2. converted to increments over `(t_prev, t]`: rates are multiplied by the real
//!    `dt = t − t_prev` of that sample, increments are kept as they are,
//! 3. rotated to body FRD with the configured sensor→body matrix (`axes` or `sensor_to_body`).
//!
//! The first sample's dt is `1 / rate_hz`; without `rate_hz` it is the first interval of the
//! file (t₁ − t₀, read ahead). Times must be strictly increasing. An interval longer than 1.5×
//! the nominal dt is a gap: the sample after it gets the nominal interval `(t − dt_nom, t]`
//! (a rate is multiplied by dt_nom, an increment is kept: a rate sample is never held over a
//! gap, an increment never spread over it), and the time before it is left to the run to
//! bridge (`scenarios::imu_gaps`); the gaps are reported by one summary [`ReadWarning`].
//! Shorter irregular intervals keep their real dt. [`ImuReader::warnings`] is complete once the
//! iterator has returned `None`. After an error the iterator ends.
//!
//! KF-GINS layout (`format: kfgins`): `t dθx dθy dθz dvx dvy dvz [more columns ignored]`, in
//! s, rad and m/s, body FRD. (KF-GINS itself uses the nominal dt for intervals ≥ 0.1 s and
//! integrates nothing over the missing time; here the missing time is bridged and reported.)

use std::path::Path;

use ins_models::types::ImuIncrement;
use nalgebra::{Matrix3, Vector3};

use super::axes;
use super::error::{ReadError, ReadWarning, WarningCounter};
use super::sources::{AccelUnit, GyroUnit, ImuFormat, ImuSource};
use super::text::LineReader;
use super::time_base::TimeColumns;

const GYRO_NAMES: [&str; 3] = ["gyro_x", "gyro_y", "gyro_z"];
const ACCEL_NAMES: [&str; 3] = ["accel_x", "accel_y", "accel_z"];
const KFGINS_GYRO_NAMES: [&str; 3] = ["dtheta_x", "dtheta_y", "dtheta_z"];
const KFGINS_ACCEL_NAMES: [&str; 3] = ["dvel_x", "dvel_y", "dvel_z"];

/// One parsed line, sensor axes, file units.
#[derive(Debug, Clone, Copy)]
struct Raw {
    t: f64,
    line: usize,
    gyro: Vector3<f64>,
    accel: Vector3<f64>,
}

/// Streaming IMU reader; see the module documentation.
#[derive(Debug)]
pub struct ImuReader {
    lines: LineReader,
    time: TimeColumns,
    gyro_cols: [usize; 3],
    accel_cols: [usize; 3],
    gyro_names: [&'static str; 3],
    accel_names: [&'static str; 3],
    min_cols: usize,
    gyro_scale: f64,
    gyro_is_rate: bool,
    accel_scale: f64,
    accel_is_rate: bool,
    /// Sensor → body, `None` for identity.
    c_sb: Option<Matrix3<f64>>,
    time_offset_s: f64,
    nominal_dt: Option<f64>,
    prev: Option<(f64, usize)>,
    pending: Option<Raw>,
    gaps: WarningCounter,
    max_gap_s: f64,
    count: usize,
    warnings: Vec<ReadWarning>,
    done: bool,
}

impl ImuReader {
    /// Open the file at `path` (already resolved by the caller) described by `src`.
    pub fn open(src: &ImuSource, path: &Path) -> Result<Self, ReadError> {
        let lines = LineReader::open(path, src.text_options())?;
        Self::with_lines(src, lines)
    }

    /// Read from any buffered source; `name` is used in messages (tests, in-memory data).
    pub fn from_reader(
        src: &ImuSource,
        name: &Path,
        reader: Box<dyn std::io::BufRead + Send>,
    ) -> Result<Self, ReadError> {
        Self::with_lines(src, LineReader::from_reader(name, reader, src.text_options()))
    }

    fn with_lines(src: &ImuSource, lines: LineReader) -> Result<Self, ReadError> {
        let file = lines.file().to_path_buf();
        src.validate().map_err(|m| ReadError::file(&file, format!("invalid IMU source: {m}")))?;
        let c_sb = match (&src.axes, &src.sensor_to_body) {
            (Some(name), _) => Some(axes::axis_permutation(name).map_err(|m| ReadError::file(&file, m))?),
            (None, Some(rows)) => Some(axes::check_rotation(rows).map_err(|m| ReadError::file(&file, m))?),
            (None, None) => None,
        }
        .filter(|c| *c != Matrix3::identity());
        let (time_col, gyro_cols, accel_cols, gyro_unit, accel_unit, gyro_names, accel_names) =
            match src.format {
                ImuFormat::Kfgins => (
                    0,
                    [1, 2, 3],
                    [4, 5, 6],
                    GyroUnit::Rad,
                    AccelUnit::MPerS,
                    KFGINS_GYRO_NAMES,
                    KFGINS_ACCEL_NAMES,
                ),
                ImuFormat::Text => (
                    src.time_column.unwrap_or(0),
                    src.gyro_columns.unwrap_or([1, 2, 3]),
                    src.accel_columns.unwrap_or([4, 5, 6]),
                    src.gyro_unit.unwrap_or(GyroUnit::RadPerS),
                    src.accel_unit.unwrap_or(AccelUnit::MPerS2),
                    GYRO_NAMES,
                    ACCEL_NAMES,
                ),
            };
        let time = TimeColumns::new(src.resolved_time_base(), time_col, src.week_column, src.gps_week);
        let min_cols =
            1 + gyro_cols.iter().chain(accel_cols.iter()).copied().fold(time.max_col(), usize::max);
        Ok(Self {
            lines,
            time,
            gyro_cols,
            accel_cols,
            gyro_names,
            accel_names,
            min_cols,
            gyro_scale: gyro_unit.to_si(),
            gyro_is_rate: gyro_unit.is_rate(),
            accel_scale: accel_unit.to_si(),
            accel_is_rate: accel_unit.is_rate(),
            c_sb,
            time_offset_s: src.time_offset_s,
            nominal_dt: src.rate_hz.map(|r| 1.0 / r),
            prev: None,
            pending: None,
            gaps: WarningCounter::default(),
            max_gap_s: 0.0,
            count: 0,
            warnings: Vec::new(),
            done: false,
        })
    }

    /// Warnings so far (complete once the iterator has returned `None`).
    pub fn warnings(&self) -> &[ReadWarning] {
        &self.warnings
    }

    /// Number of samples returned so far.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Nominal sample interval (s), once known.
    pub fn nominal_dt_s(&self) -> Option<f64> {
        self.nominal_dt
    }

    /// Parse the next data line, `None` at end of file.
    fn parse_next(&mut self) -> Result<Option<Raw>, ReadError> {
        if !self.lines.next_record()? {
            return Ok(None);
        }
        let l = &self.lines;
        if l.len() < self.min_cols {
            return Err(l.error(format!(
                "too few columns: expected at least {} (time, 3 gyro, 3 accel), found {}",
                self.min_cols,
                l.len()
            )));
        }
        let t = self.time.read(l)? + self.time_offset_s;
        let mut gyro = Vector3::zeros();
        let mut accel = Vector3::zeros();
        for i in 0..3 {
            gyro[i] = l.f64(self.gyro_cols[i], self.gyro_names[i])?;
            accel[i] = l.f64(self.accel_cols[i], self.accel_names[i])?;
        }
        Ok(Some(Raw { t, line: l.line(), gyro, accel }))
    }

    fn next_inner(&mut self) -> Result<Option<ImuIncrement>, ReadError> {
        let raw = match self.pending.take() {
            Some(r) => r,
            None => match self.parse_next()? {
                Some(r) => r,
                None => return Ok(None),
            },
        };
        let dt = match self.prev {
            Some((tp, lp)) => {
                let dt = raw.t - tp;
                if dt <= 0.0 {
                    let what = if dt == 0.0 { "duplicate time" } else { "time goes backwards" };
                    return Err(ReadError::line(
                        self.lines.file(),
                        raw.line,
                        format!(
                            "{what}: {} s after {tp} s at line {lp}; IMU times must be strictly increasing",
                            raw.t
                        ),
                    ));
                }
                match self.nominal_dt {
                    Some(nom) if dt > 1.5 * nom => {
                        self.gaps.hit(raw.line);
                        self.max_gap_s = self.max_gap_s.max(dt);
                        nom
                    }
                    _ => dt,
                }
            }
            None => match self.nominal_dt {
                Some(d) => d,
                None => {
                    // Read one sample ahead to learn the interval.
                    let next = self.parse_next()?;
                    let d = match next {
                        Some(n) if n.t > raw.t => n.t - raw.t,
                        Some(n) => {
                            return Err(ReadError::line(
                                self.lines.file(),
                                n.line,
                                format!(
                                    "time {} s is not after {} s at line {}; IMU times must be strictly increasing",
                                    n.t, raw.t, raw.line
                                ),
                            ))
                        }
                        None => {
                            return Err(ReadError::file(
                                self.lines.file(),
                                "a single IMU sample and no 'rate_hz': cannot know its interval",
                            ))
                        }
                    };
                    self.pending = next;
                    self.nominal_dt = Some(d);
                    d
                }
            },
        };
        self.prev = Some((raw.t, raw.line));
        let mut dtheta = raw.gyro * self.gyro_scale;
        if self.gyro_is_rate {
            dtheta *= dt;
        }
        let mut dvel = raw.accel * self.accel_scale;
        if self.accel_is_rate {
            dvel *= dt;
        }
        if let Some(c) = &self.c_sb {
            dtheta = c * dtheta;
            dvel = c * dvel;
        }
        self.count += 1;
        Ok(Some(ImuIncrement { t_s: raw.t, dt_s: dt, dtheta_rad: dtheta, dvel_mps: dvel }))
    }

    fn finish(&mut self) {
        if self.done {
            return;
        }
        self.done = true;
        if self.count == 0 {
            self.warnings.push(ReadWarning::file(self.lines.file(), "no IMU sample in the file"));
        }
        let nom = self.nominal_dt.unwrap_or(0.0);
        let what = format!(
            "IMU interval(s) longer than 1.5× the nominal {nom} s (largest {:.6} s): gaps, bridged by the run (summary.json imu_gaps)",
            self.max_gap_s
        );
        self.gaps.flush(self.lines.file(), None, &what, &mut self.warnings);
    }
}

impl Iterator for ImuReader {
    type Item = Result<ImuIncrement, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        match self.next_inner() {
            Ok(Some(s)) => Some(Ok(s)),
            Ok(None) => {
                self.finish();
                None
            }
            Err(e) => {
                self.done = true;
                Some(Err(e))
            }
        }
    }
}

/// Read a whole IMU file into memory (convenience for short files and tests).
pub fn load_imu(src: &ImuSource, path: &Path) -> Result<(Vec<ImuIncrement>, Vec<ReadWarning>), ReadError> {
    let mut reader = ImuReader::open(src, path)?;
    let mut out = Vec::new();
    for s in reader.by_ref() {
        out.push(s?);
    }
    Ok((out, reader.warnings().to_vec()))
}

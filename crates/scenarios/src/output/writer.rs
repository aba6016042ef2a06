//! [`SolutionWriter`]: the per-epoch solution files of a run (`.nav`, `_std`, `.csv`).

use super::columns::{BlockColumns, StateColumns, PVA_BLOCK_NAMES};
use super::format::{push_fixed, push_u64};
use super::OutputError;
use ins_models::rotation::wrap_pi;
use ins_models::types::Pva;
use nalgebra::Vector3;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// File name of the KF-GINS-layout navigation solution.
pub const NAV_FILE_NAME: &str = "solution.nav";
/// File name of the KF-GINS-layout σ file.
pub const STD_FILE_NAME: &str = "solution_std.txt";
/// File name of the CSV with every column.
pub const CSV_FILE_NAME: &str = "solution.csv";
/// File name of the KF-GINS-layout IMU error file.
pub const IMU_ERR_FILE_NAME: &str = "solution_imu_err.txt";

/// Which files a [`SolutionWriter`] writes besides `solution.nav` and `solution_std.txt`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriterOptions {
    /// `solution.csv` (every value and σ, with a header).
    pub csv: bool,
    /// `solution_imu_err.txt` (KF-GINS `IMU_ERR` layout: sow, then the nominal values of the
    /// non-PVA blocks — gyro bias deg/h, accel bias mGal, scale factors ppm, …).
    pub imu_errors: bool,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self { csv: true, imu_errors: true }
    }
}

/// Size of each file's write buffer.
const BUFFER_BYTES: usize = 1 << 20;

/// Seconds in a GPS week.
const SECONDS_PER_WEEK: f64 = 604_800.0;

/// Decimals of the time columns (µs: enough for 200 Hz epochs and GNSS splits).
const TIME_DECIMALS: usize = 6;
/// Decimals of latitude and longitude in degrees (1e-10 deg ≈ 11 µm).
const LATLON_DECIMALS: usize = 10;
/// Decimals of the height (m) and velocities (m/s).
const METRE_DECIMALS: usize = 4;
/// Decimals of the Euler angles (deg).
const ANGLE_DECIMALS: usize = 6;

/// One epoch of the solution, as the writer receives it.
#[derive(Debug, Clone, Copy)]
pub struct SolutionRecord<'a> {
    /// Time (s): GPS seconds of week, or any monotonic GPS time; the `.nav` and `_std` files
    /// print it modulo one week (seconds of week), the CSV prints it as is.
    pub t_s: f64,
    /// GPS week printed in the first column of the `.nav` file.
    pub gps_week: u32,
    /// The nominal navigation state.
    pub pva: &'a Pva,
    /// Roll, pitch, yaw (rad), computed once by the caller from `pva.q_bn`.
    pub rpy_rad: Vector3<f64>,
    /// Nominal values of the non-PVA blocks, layout order, SI (e.g. gyro bias rad/s).
    pub extra_values: &'a [f64],
    /// 1σ of every error state, layout order, SI (pos N/E/D m, vel m/s, att rad, the rest).
    pub sigma: &'a [f64],
    /// Static detector decision, if one runs.
    pub is_static: Option<bool>,
}

/// The paths written by a [`SolutionWriter`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OutputPaths {
    /// KF-GINS `.nav` layout.
    pub nav: PathBuf,
    /// KF-GINS `_STD` layout.
    pub std: PathBuf,
    /// CSV with a header, if written.
    pub csv: Option<PathBuf>,
    /// KF-GINS `IMU_ERR` layout, if written.
    pub imu_err: Option<PathBuf>,
    /// Records written to each file.
    pub records: u64,
}

/// Where one printed column takes its value from.
#[derive(Debug, Clone, Copy)]
struct Column {
    /// Index into `sigma` or `extra_values`.
    index: usize,
    /// SI → printed unit.
    scale: f64,
    decimals: usize,
}

/// A buffered output file that names itself in its errors.
struct Sink {
    path: PathBuf,
    w: BufWriter<File>,
}

impl Sink {
    fn create(path: PathBuf) -> Result<Self, OutputError> {
        match File::create(&path) {
            Ok(f) => Ok(Self { w: BufWriter::with_capacity(BUFFER_BYTES, f), path }),
            Err(source) => Err(OutputError::Io { path, source }),
        }
    }

    #[inline]
    fn write(&mut self, bytes: &[u8]) -> Result<(), OutputError> {
        self.w.write_all(bytes).map_err(|source| OutputError::Io { path: self.path.clone(), source })
    }

    fn finish(mut self) -> Result<PathBuf, OutputError> {
        match self.w.flush() {
            Ok(()) => Ok(self.path),
            Err(source) => Err(OutputError::Io { path: self.path, source }),
        }
    }
}

/// Writes `solution.nav`, `solution_std.txt` and `solution.csv` in a run directory, one line
/// per [`SolutionRecord`]; buffered, with no heap allocation per record.
///
/// - `solution.nav` (KF-GINS): `week sow lat lon h vN vE vD roll pitch yaw` (deg, deg, m,
///   m/s, deg; angles in (−180°, 180°]).
/// - `solution_std.txt` (KF-GINS `_STD`): `sow σpN σpE σpD σvN σvE σvD σroll σpitch σyaw`
///   (m, m/s, deg; the σ of the attitude error φ) then the σ of the other blocks in layout
///   order and in their output units.
/// - `solution.csv`: a header naming every column with its unit, then time, PVA, the nominal
///   values of the other blocks, every σ (same order as the `_std` file) and the static flag
///   (`1`, `0` or empty).
pub struct SolutionWriter {
    nav: Sink,
    std: Sink,
    csv: Option<Sink>,
    imu_err: Option<Sink>,
    columns: StateColumns,
    total_dim: usize,
    extra_dim: usize,
    /// σ columns in print order (PVA blocks first).
    sigma_cols: Vec<Column>,
    /// Nominal-value columns of the non-PVA blocks, layout order.
    extra_cols: Vec<Column>,
    line: Vec<u8>,
    records: u64,
}

impl SolutionWriter {
    /// Creates `out_dir` if needed and opens every file in it (truncating old ones).
    pub fn create(out_dir: &Path, columns: StateColumns) -> Result<Self, OutputError> {
        Self::create_with(out_dir, columns, WriterOptions::default())
    }

    /// Like [`create`](Self::create), writing only the files `opts` asks for besides the
    /// `.nav` and `_std` files.
    pub fn create_with(
        out_dir: &Path,
        columns: StateColumns,
        opts: WriterOptions,
    ) -> Result<Self, OutputError> {
        std::fs::create_dir_all(out_dir)
            .map_err(|source| OutputError::Io { path: out_dir.to_path_buf(), source })?;

        let (sigma_order, sigma_cols, extra_cols) = plan(&columns);
        let csv = if opts.csv {
            let mut csv = Sink::create(out_dir.join(CSV_FILE_NAME))?;
            csv.write(csv_header(&columns, &sigma_order).as_bytes())?;
            Some(csv)
        } else {
            None
        };
        let imu_err =
            if opts.imu_errors { Some(Sink::create(out_dir.join(IMU_ERR_FILE_NAME))?) } else { None };
        let nav = Sink::create(out_dir.join(NAV_FILE_NAME))?;
        let std = Sink::create(out_dir.join(STD_FILE_NAME))?;
        Ok(Self {
            nav,
            std,
            csv,
            imu_err,
            total_dim: columns.total_dim(),
            extra_dim: columns.extra_dim(),
            columns,
            sigma_cols,
            extra_cols,
            line: Vec::with_capacity(1024),
            records: 0,
        })
    }

    /// The state description the writer was created with.
    pub fn columns(&self) -> &StateColumns {
        &self.columns
    }

    /// Number of records written so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Appends one epoch to the three files.
    pub fn write(&mut self, rec: &SolutionRecord) -> Result<(), OutputError> {
        if rec.sigma.len() != self.total_dim {
            return Err(OutputError::Layout {
                what: "sigma",
                expected: self.total_dim,
                got: rec.sigma.len(),
            });
        }
        if rec.extra_values.len() != self.extra_dim {
            return Err(OutputError::Layout {
                what: "extra_values",
                expected: self.extra_dim,
                got: rec.extra_values.len(),
            });
        }
        let sow = rec.t_s.rem_euclid(SECONDS_PER_WEEK);
        let rpy_deg = rec.rpy_rad.map(|a| wrap_pi(a).to_degrees());
        let pos = &rec.pva.pos;
        let vel = &rec.pva.vel_n;

        // .nav
        let line = &mut self.line;
        line.clear();
        push_u64(line, u64::from(rec.gps_week));
        line.push(b' ');
        push_fixed(line, sow, TIME_DECIMALS);
        push_pva(line, b' ', pos.lat_rad, pos.lon_rad, pos.h_m, vel, &rpy_deg);
        line.push(b'\n');
        self.nav.write(line)?;

        // _std
        line.clear();
        push_fixed(line, sow, TIME_DECIMALS);
        for c in &self.sigma_cols {
            line.push(b' ');
            push_fixed(line, rec.sigma[c.index] * c.scale, c.decimals);
        }
        line.push(b'\n');
        self.std.write(line)?;

        // _imu_err
        if let Some(sink) = self.imu_err.as_mut() {
            line.clear();
            push_fixed(line, sow, TIME_DECIMALS);
            for c in &self.extra_cols {
                line.push(b' ');
                push_fixed(line, rec.extra_values[c.index] * c.scale, c.decimals);
            }
            line.push(b'\n');
            sink.write(line)?;
        }

        // .csv
        let Some(csv) = self.csv.as_mut() else {
            self.records += 1;
            return Ok(());
        };
        line.clear();
        push_fixed(line, rec.t_s, TIME_DECIMALS);
        line.push(b',');
        push_u64(line, u64::from(rec.gps_week));
        push_pva(line, b',', pos.lat_rad, pos.lon_rad, pos.h_m, vel, &rpy_deg);
        for c in &self.extra_cols {
            line.push(b',');
            push_fixed(line, rec.extra_values[c.index] * c.scale, c.decimals);
        }
        for c in &self.sigma_cols {
            line.push(b',');
            push_fixed(line, rec.sigma[c.index] * c.scale, c.decimals);
        }
        line.push(b',');
        match rec.is_static {
            Some(true) => line.push(b'1'),
            Some(false) => line.push(b'0'),
            None => {}
        }
        line.push(b'\n');
        csv.write(line)?;

        self.records += 1;
        Ok(())
    }

    /// Flushes the files and reports their paths.
    pub fn finish(self) -> Result<OutputPaths, OutputError> {
        let records = self.records;
        let nav = self.nav.finish()?;
        let std = self.std.finish()?;
        let csv = self.csv.map(Sink::finish).transpose()?;
        let imu_err = self.imu_err.map(Sink::finish).transpose()?;
        Ok(OutputPaths { nav, std, csv, imu_err, records })
    }
}

/// `lat lon h vN vE vD roll pitch yaw` (the first separator is written too).
#[inline]
fn push_pva(
    line: &mut Vec<u8>,
    sep: u8,
    lat_rad: f64,
    lon_rad: f64,
    h_m: f64,
    vel: &Vector3<f64>,
    rpy_deg: &Vector3<f64>,
) {
    line.push(sep);
    push_fixed(line, lat_rad.to_degrees(), LATLON_DECIMALS);
    line.push(sep);
    push_fixed(line, lon_rad.to_degrees(), LATLON_DECIMALS);
    line.push(sep);
    push_fixed(line, h_m, METRE_DECIMALS);
    for v in vel.iter() {
        line.push(sep);
        push_fixed(line, *v, METRE_DECIMALS);
    }
    for a in rpy_deg.iter() {
        line.push(sep);
        push_fixed(line, *a, ANGLE_DECIMALS);
    }
}

/// The block print order (PVA blocks first, in pos, vel, att order, then the others in layout
/// order), the σ columns in that order and the nominal-value columns of the non-PVA blocks.
fn plan(columns: &StateColumns) -> (Vec<usize>, Vec<Column>, Vec<Column>) {
    let mut offsets = Vec::with_capacity(columns.blocks.len());
    let mut extra_offsets = Vec::with_capacity(columns.blocks.len());
    let (mut off, mut extra_off) = (0, 0);
    for b in &columns.blocks {
        offsets.push(off);
        extra_offsets.push(extra_off);
        off += b.dim;
        if !b.is_pva() {
            extra_off += b.dim;
        }
    }
    let mut order: Vec<usize> = Vec::with_capacity(columns.blocks.len());
    for name in PVA_BLOCK_NAMES {
        order.extend(columns.blocks.iter().enumerate().filter(|(_, b)| b.name == name).map(|(i, _)| i));
    }
    order.extend(columns.blocks.iter().enumerate().filter(|(_, b)| !b.is_pva()).map(|(i, _)| i));

    fn block_cols(b: &BlockColumns, start: usize) -> impl Iterator<Item = Column> + '_ {
        (0..b.dim).map(move |k| Column {
            index: start + k,
            scale: b.unit.scale(),
            decimals: b.unit.decimals(),
        })
    }
    let sigma_cols = order.iter().flat_map(|&i| block_cols(&columns.blocks[i], offsets[i])).collect();
    let extra_cols = columns
        .blocks
        .iter()
        .zip(&extra_offsets)
        .filter(|(b, _)| !b.is_pva())
        .flat_map(|(b, &o)| block_cols(b, o))
        .collect();
    (order, sigma_cols, extra_cols)
}

/// The CSV header line (with its newline).
fn csv_header(columns: &StateColumns, sigma_order: &[usize]) -> String {
    let mut names: Vec<String> = [
        "t_s",
        "gps_week",
        "lat_deg",
        "lon_deg",
        "h_m",
        "vn_mps",
        "ve_mps",
        "vd_mps",
        "roll_deg",
        "pitch_deg",
        "yaw_deg",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for b in columns.blocks.iter().filter(|b| !b.is_pva()) {
        names.extend((0..b.dim).map(|k| b.column_name("", k)));
    }
    for &i in sigma_order {
        let b = &columns.blocks[i];
        names.extend((0..b.dim).map(|k| b.column_name("sigma_", k)));
    }
    names.push("static".to_string());
    let mut s = names.join(",");
    s.push('\n');
    s
}

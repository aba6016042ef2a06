//! [`SolutionWriter`]: the per-epoch solution files of a run (`.nav`, `_std`, `.csv`).

use super::columns::{BlockColumns, StateColumns, PVA_BLOCK_NAMES};
use super::format::{
    fixed_value, run_formatter, Line, MemoText, OutputBuffer, RunFormatter, RunSpec, Separator,
};
use super::table::SolutionTable;
use super::OutputError;
use ins_models::rotation::wrap_pi;
use ins_models::types::Pva;
use nalgebra::Vector3;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// File name of the KF-GINS-layout navigation solution.
pub const NAV_FILE_NAME: &str = "solution.nav";
/// File name of the KF-GINS-layout σ file.
pub const STD_FILE_NAME: &str = "solution_std.txt";
/// File name of the CSV with every column.
pub const CSV_FILE_NAME: &str = "solution.csv";
/// File name of the KF-GINS-layout IMU error file.
pub const IMU_ERR_FILE_NAME: &str = "solution_imu_err.txt";
/// File name of the run summary written in the output directory.
pub const SUMMARY_FILE_NAME: &str = "summary.json";
/// File name of the smoothed solution (KF-GINS `.nav` layout; [`crate::smoothing`]).
pub const SMOOTHED_NAV_FILE_NAME: &str = "solution_smoothed.nav";
/// File name of the smoothed σ (KF-GINS `_STD` layout).
pub const SMOOTHED_STD_FILE_NAME: &str = "solution_smoothed_std.txt";

/// Which files a [`SolutionWriter`] writes besides `solution.nav` and `solution_std.txt`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriterOptions {
    /// `solution.csv` (every value and σ, with a header).
    pub csv: bool,
    /// `solution_imu_err.txt` (KF-GINS `IMU_ERR` layout: sow, then the nominal values of the
    /// non-PVA blocks — gyro bias deg/h, accel bias mGal, scale factors ppm, …).
    pub imu_errors: bool,
    /// The CSV has the smoothed columns after the forward ones (`smoothed_lat_deg` …
    /// `smoothed_yaw_deg`, then `smoothed_sigma_*` in the order of the `sigma_*` columns),
    /// filled by [`SolutionWriter::write_smoothed`].
    pub smoothed_csv: bool,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self { csv: true, imu_errors: true, smoothed_csv: false }
    }
}

/// Size of each file's write buffer (it is written out when a line ends beyond this). 256 KiB:
/// the four buffers of a run (1 MiB) stay in a core's L2 cache between the formatting and the
/// `write(2)` that copies them out. With 1 MiB buffers, two runs writing at the same time (a
/// batch on 2 threads) spent 0.52–0.68 s each in the kernel instead of 0.13–0.15 s on the 1 h
/// job; 64 KiB buffers cost a single run more system time (BENCHMARKS.md §5).
const BUFFER_BYTES: usize = 1 << 18;
/// Room in each write buffer beyond [`BUFFER_BYTES`] for the line that crosses it (a longer
/// line makes the buffer grow).
const LINE_SLACK: usize = 16 << 10;

use ins_models::units::SECONDS_PER_WEEK;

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

/// Where a run of printed columns takes its values from, and how they are printed: one state
/// block, or consecutive blocks with the same unit scale and decimals whose values are
/// contiguous (e.g. `pos` then `vel` σ), so that one formatter call prints them all.
#[derive(Debug, Clone, Copy)]
struct Columns {
    /// Index of the first value into `sigma` or `extra_values`.
    start: usize,
    /// Number of values.
    len: usize,
    /// SI → printed unit.
    scale: f64,
    /// Decimals printed.
    decimals: usize,
    /// `','` then each value with the unit's decimals (CSV).
    comma: RunFormatter,
}

impl Columns {
    /// The values of the run in `all` (`sigma` or `extra_values`, whose lengths the writer
    /// checked against the layout).
    #[inline]
    fn of<'a>(&self, all: &'a [f64]) -> &'a [f64] {
        &all[self.start..self.start + self.len]
    }

    /// The run for [`Line::fixed_runs`] and [`Line::fixed_runs_memo`].
    fn spec(&self) -> RunSpec {
        RunSpec { start: self.start, len: self.len, scale: self.scale, decimals: self.decimals }
    }
}

/// A buffered output file that names itself in its errors. Lines are formatted directly into
/// its buffer (no intermediate line copy), which is written out when a line ends beyond
/// [`BUFFER_BYTES`], at [`finish`](Self::finish), or when the sink is dropped (like a
/// `BufWriter`, ignoring errors then).
struct Sink {
    path: PathBuf,
    file: File,
    buf: OutputBuffer,
}

/// Creates `path` for writing as a new file: an existing regular file or symbolic link is
/// removed first rather than truncated or written through (the target of a link is never
/// touched; anything else is opened as `File::create` does).
///
/// Why remove a file rather than truncate it: ext4 (default `auto_da_alloc`) flushes a file
/// that was truncated to zero and rewritten when it is closed, so re-running into an output
/// directory waited for the disk at every close — 0.3–0.5 s per batch of eight 15 min runs
/// here, which did not shrink with more threads (batch speed-up on 2 cores 1.66–1.91×
/// overwriting, 1.97–2.02× into fresh files; BENCHMARKS.md §5). A reader that still has the
/// old file open keeps the old contents.
pub fn create_replacing(path: &Path) -> std::io::Result<File> {
    if std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_file() || m.file_type().is_symlink()) {
        match std::fs::remove_file(path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            // Not removable (a read-only directory, …): a link is an error (never written
            // through), a regular file is truncated as `File::create` does.
            Err(e) if std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink()) => {
                return Err(e)
            }
            Err(_) => return File::create(path),
        }
    }
    File::create(path)
}

impl Sink {
    fn create(path: PathBuf) -> Result<Self, OutputError> {
        match create_replacing(&path) {
            Ok(file) => Ok(Self { file, path, buf: OutputBuffer::with_capacity(BUFFER_BYTES + LINE_SLACK) }),
            Err(source) => Err(OutputError::Io { path, source }),
        }
    }

    /// Appends one line: what `fill` writes, then `'\n'`; then [`end_line`](Self::end_line).
    #[inline]
    fn line(&mut self, fill: impl FnOnce(&mut Line<'_>)) -> Result<(), OutputError> {
        let mut line = self.buf.line();
        fill(&mut line);
        line.push(b'\n');
        drop(line);
        self.end_line()
    }

    /// Writes the buffer out if it holds [`BUFFER_BYTES`] or more (called after each line).
    #[inline]
    fn end_line(&mut self) -> Result<(), OutputError> {
        if self.buf.len() >= BUFFER_BYTES {
            self.write_out()?;
        }
        Ok(())
    }

    /// Writes the buffer to the file and empties it (also on error: the bytes are lost with the
    /// error reported).
    fn write_out(&mut self) -> Result<(), OutputError> {
        let r = self.file.write_all(self.buf.as_bytes());
        self.buf.clear();
        r.map_err(|source| OutputError::Io { path: self.path.clone(), source })
    }

    fn finish(mut self) -> Result<PathBuf, OutputError> {
        self.write_out()?;
        Ok(std::mem::take(&mut self.path))
    }
}

impl Drop for Sink {
    fn drop(&mut self) {
        if !self.buf.is_empty() {
            let _ = self.write_out();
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
    /// `None`: an in-memory writer ([`SolutionWriter::in_memory`]), no file.
    nav: Option<Sink>,
    std: Option<Sink>,
    csv: Option<Sink>,
    imu_err: Option<Sink>,
    /// The CSV's columns of an in-memory writer.
    table: Option<SolutionTable>,
    columns: StateColumns,
    total_dim: usize,
    extra_dim: usize,
    /// The CSV has the smoothed columns ([`WriterOptions::smoothed_csv`]).
    smoothed_csv: bool,
    /// σ column runs in print order (PVA blocks first).
    sigma_cols: Vec<Columns>,
    /// Nominal-value column runs of the non-PVA blocks, layout order.
    extra_cols: Vec<Columns>,
    /// [`sigma_cols`](Self::sigma_cols) as runs of one [`Line::fixed_runs`] call (`_std`).
    sigma_specs: Vec<RunSpec>,
    /// [`extra_cols`](Self::extra_cols) as runs of one [`Line::fixed_runs_memo`] call
    /// (`_imu_err`).
    extra_specs: Vec<RunSpec>,
    /// The time column of the `.nav`, `_std` and `_imu_err` files: formatted once per record.
    sow_memo: MemoText,
    /// The `_imu_err` text of each nominal value of the non-PVA blocks (layout order), reused
    /// while the value stays the same.
    extra_memo: Vec<MemoText>,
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

        let (sigma_order, _, _) = plan(&columns);
        let csv = if opts.csv {
            let mut csv = Sink::create(out_dir.join(CSV_FILE_NAME))?;
            csv.buf.extend_from_slice(csv_header(&columns, &sigma_order, opts.smoothed_csv).as_bytes());
            Some(csv)
        } else {
            None
        };
        let imu_err =
            if opts.imu_errors { Some(Sink::create(out_dir.join(IMU_ERR_FILE_NAME))?) } else { None };
        let nav = Sink::create(out_dir.join(NAV_FILE_NAME))?;
        let std = Sink::create(out_dir.join(STD_FILE_NAME))?;
        Ok(Self::with_sinks(columns, [Some(nav), Some(std), csv, imu_err], None, opts.smoothed_csv))
    }

    /// A writer that writes no file: the CSV's columns are kept in a [`SolutionTable`]
    /// ([`finish_table`](Self::finish_table)), each value the number its `solution.csv` cell
    /// reads as (rounded to the column's decimals by [`fixed_value`]: no text is formatted or
    /// parsed); the `.nav`, `_std` and `_imu_err` lines are not formatted.
    ///
    /// ```
    /// use scenarios::output::{SolutionWriter, StateColumns};
    /// let w = SolutionWriter::in_memory(StateColumns::pva());
    /// let t = w.finish_table().unwrap();
    /// assert_eq!(t.names[0], "t_s");
    /// assert_eq!(t.rows(), 0);
    /// ```
    pub fn in_memory(columns: StateColumns) -> Self {
        let (sigma_order, _, _) = plan(&columns);
        let table = SolutionTable::new(csv_names(&columns, &sigma_order, false));
        Self::with_sinks(columns, [None, None, None, None], Some(table), false)
    }

    /// The writer of `columns` into `[nav, std, csv, imu_err]` (and the in-memory `table`),
    /// the CSV with the smoothed columns when `smoothed_csv`.
    fn with_sinks(
        columns: StateColumns,
        [nav, std, csv, imu_err]: [Option<Sink>; 4],
        table: Option<SolutionTable>,
        smoothed_csv: bool,
    ) -> Self {
        let (_, sigma_cols, extra_cols) = plan(&columns);
        let columns_extra_dim = columns.extra_dim();
        Self {
            nav,
            std,
            csv,
            imu_err,
            table,
            total_dim: columns.total_dim(),
            extra_dim: columns.extra_dim(),
            smoothed_csv,
            columns,
            sigma_specs: sigma_cols.iter().map(Columns::spec).collect(),
            extra_specs: extra_cols.iter().map(Columns::spec).collect(),
            sigma_cols,
            extra_cols,
            sow_memo: MemoText::default(),
            extra_memo: vec![MemoText::default(); columns_extra_dim],
            records: 0,
        }
    }

    /// Whether the writer keeps its lines in memory ([`in_memory`](Self::in_memory)).
    pub fn is_in_memory(&self) -> bool {
        self.nav.is_none()
    }

    /// Whether a record also goes to the CSV file or the in-memory table (the only outputs
    /// that read the forward record of [`write_smoothed`](Self::write_smoothed)).
    pub fn has_csv(&self) -> bool {
        self.csv.is_some() || self.table.is_some()
    }

    /// The state description the writer was created with.
    pub fn columns(&self) -> &StateColumns {
        &self.columns
    }

    /// Number of records written so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Appends one epoch to the files.
    pub fn write(&mut self, rec: &SolutionRecord) -> Result<(), OutputError> {
        self.write_kf_gins(rec)?;
        self.write_csv(rec, None)?;
        self.records += 1;
        Ok(())
    }

    /// Appends one smoothed epoch: the `.nav`, `_std` and `_imu_err` lines of `smoothed`, and
    /// the CSV line of `forward` (the forward solution of the same epoch) followed by the
    /// smoothed columns of `smoothed` (with [`WriterOptions::smoothed_csv`]; without it the
    /// CSV line is that of `forward` alone).
    pub fn write_smoothed(
        &mut self,
        smoothed: &SolutionRecord,
        forward: &SolutionRecord,
    ) -> Result<(), OutputError> {
        self.check(forward)?;
        self.write_kf_gins(smoothed)?;
        self.write_csv(forward, Some(smoothed))?;
        self.records += 1;
        Ok(())
    }

    /// The record's lengths against the layout.
    fn check(&self, rec: &SolutionRecord) -> Result<(), OutputError> {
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
        Ok(())
    }

    /// The `.nav`, `_std` and `_imu_err` lines of `rec`.
    fn write_kf_gins(&mut self, rec: &SolutionRecord) -> Result<(), OutputError> {
        self.check(rec)?;
        let sow = rec.t_s.rem_euclid(SECONDS_PER_WEEK);
        let rpy_deg = rec.rpy_rad.map(|a| wrap_pi(a).to_degrees());
        let pos = &rec.pva.pos;
        let vel = &rec.pva.vel_n;

        // .nav (the time is formatted here and reused by the `_std` and `_imu_err` lines)
        let sow_memo = &mut self.sow_memo;
        if let Some(nav) = self.nav.as_mut() {
            nav.line(|line| {
                line.u64::<0>(u64::from(rec.gps_week));
                line.push(b' ');
                line.fixed_memo::<TIME_DECIMALS, 0>(sow, sow_memo);
                push_pva::<b' '>(line, pos.lat_rad, pos.lon_rad, pos.h_m, vel, &rpy_deg);
            })?;
        }

        // _std
        let sigma_specs = &self.sigma_specs;
        if let Some(std) = self.std.as_mut() {
            std.line(|line| {
                line.fixed_memo::<TIME_DECIMALS, 0>(sow, sow_memo);
                line.fixed_runs::<b' '>(rec.sigma, sigma_specs);
            })?;
        }

        // _imu_err
        let extra_specs = &self.extra_specs;
        let extra_memo = &mut self.extra_memo;
        if let Some(sink) = self.imu_err.as_mut() {
            sink.line(|line| {
                line.fixed_memo::<TIME_DECIMALS, 0>(sow, sow_memo);
                line.fixed_runs_memo::<b' '>(rec.extra_values, extra_specs, extra_memo);
            })?;
        }

        Ok(())
    }

    /// The CSV line of `rec`, then the smoothed columns of `smoothed` when the writer has them
    /// (empty fields without a smoothed record).
    fn write_csv(
        &mut self,
        rec: &SolutionRecord,
        smoothed: Option<&SolutionRecord>,
    ) -> Result<(), OutputError> {
        let sigma_cols = &self.sigma_cols;
        let extra_cols = &self.extra_cols;
        let with_smoothed = self.smoothed_csv;
        let total_dim = self.total_dim;
        let pos = &rec.pva.pos;
        let vel = &rec.pva.vel_n;
        if let Some(table) = self.table.as_mut() {
            push_table_row(table, rec, extra_cols, sigma_cols);
        }
        if let Some(csv) = self.csv.as_mut() {
            let rpy_deg = rec.rpy_rad.map(|a| wrap_pi(a).to_degrees());
            csv.line(|line| {
                line.fixed_run::<TIME_DECIMALS, 0>(&[rec.t_s], 1.0);
                line.u64::<b','>(u64::from(rec.gps_week));
                push_pva::<b','>(line, pos.lat_rad, pos.lon_rad, pos.h_m, vel, &rpy_deg);
                for c in extra_cols {
                    (c.comma)(line, c.of(rec.extra_values), c.scale);
                }
                for c in sigma_cols {
                    (c.comma)(line, c.of(rec.sigma), c.scale);
                }
                line.push(b',');
                match rec.is_static {
                    Some(true) => line.push(b'1'),
                    Some(false) => line.push(b'0'),
                    None => {}
                }
                if with_smoothed {
                    match smoothed {
                        Some(s) => {
                            let rpy_s = s.rpy_rad.map(|a| wrap_pi(a).to_degrees());
                            let p = &s.pva.pos;
                            push_pva::<b','>(line, p.lat_rad, p.lon_rad, p.h_m, &s.pva.vel_n, &rpy_s);
                            for c in sigma_cols {
                                (c.comma)(line, c.of(s.sigma), c.scale);
                            }
                        }
                        None => (0..9 + total_dim).for_each(|_| line.push(b',')),
                    }
                }
            })?;
        }
        Ok(())
    }

    /// Flushes the files and reports their paths (empty paths for an in-memory writer: see
    /// [`finish_table`](Self::finish_table)).
    pub fn finish(self) -> Result<OutputPaths, OutputError> {
        let records = self.records;
        let nav = self.nav.map(Sink::finish).transpose()?.unwrap_or_default();
        let std = self.std.map(Sink::finish).transpose()?.unwrap_or_default();
        let csv = self.csv.map(Sink::finish).transpose()?;
        let imu_err = self.imu_err.map(Sink::finish).transpose()?;
        Ok(OutputPaths { nav, std, csv, imu_err, records })
    }

    /// The solution's columns of an in-memory writer (those of `solution.csv`; a file writer's
    /// files are flushed and its table is empty).
    pub fn finish_table(self) -> Result<SolutionTable, OutputError> {
        for s in [self.nav, self.std, self.csv, self.imu_err].into_iter().flatten() {
            s.finish()?;
        }
        Ok(self.table.unwrap_or_default())
    }
}

/// The runs of [`push_pva`]'s values: lat, lon; h, vN, vE, vD; roll, pitch, yaw (the scale 1
/// is exact).
const PVA_RUNS: [RunSpec; 3] = [
    RunSpec { start: 0, len: 2, scale: 1.0, decimals: LATLON_DECIMALS },
    RunSpec { start: 2, len: 4, scale: 1.0, decimals: METRE_DECIMALS },
    RunSpec { start: 6, len: 3, scale: 1.0, decimals: ANGLE_DECIMALS },
];

/// `lat lon h vN vE vD roll pitch yaw`, each value preceded by the separator `SEP`: one
/// [`Line::fixed_runs`] call for the three runs ([`PVA_RUNS`]).
#[inline]
fn push_pva<const SEP: u8>(
    line: &mut Line<'_>,
    lat_rad: f64,
    lon_rad: f64,
    h_m: f64,
    vel: &Vector3<f64>,
    rpy_deg: &Vector3<f64>,
) {
    line.fixed_runs::<SEP>(&pva_values(lat_rad, lon_rad, h_m, vel, rpy_deg), &PVA_RUNS);
}

/// The printed PVA values before rounding (deg, m, m/s, deg), in the order of [`PVA_RUNS`].
#[inline(always)]
fn pva_values(lat_rad: f64, lon_rad: f64, h_m: f64, vel: &Vector3<f64>, rpy_deg: &Vector3<f64>) -> [f64; 9] {
    [lat_rad.to_degrees(), lon_rad.to_degrees(), h_m, vel.x, vel.y, vel.z, rpy_deg.x, rpy_deg.y, rpy_deg.z]
}

/// Appends `rec` to the in-memory `table` as one row of `solution.csv` read back: the CSV's
/// columns in its order, each value rounded as its cell is printed ([`fixed_value`] of the
/// same scaled value and decimals), the week as an integer, the static flag 1, 0 or NaN (an
/// empty cell).
fn push_table_row(
    table: &mut SolutionTable,
    rec: &SolutionRecord,
    extra_cols: &[Columns],
    sigma_cols: &[Columns],
) {
    let rpy_deg = rec.rpy_rad.map(|a| wrap_pi(a).to_degrees());
    let p = &rec.pva;
    let pva = pva_values(p.pos.lat_rad, p.pos.lon_rad, p.pos.h_m, &p.vel_n, &rpy_deg);
    let mut cols = table.values.iter_mut();
    let mut put = |x: f64| {
        if let Some(c) = cols.next() {
            c.push(x);
        }
    };
    put(fixed_value(rec.t_s, TIME_DECIMALS));
    put(f64::from(rec.gps_week));
    for r in &PVA_RUNS {
        pva[r.start..r.start + r.len].iter().for_each(|&v| put(fixed_value(v * r.scale, r.decimals)));
    }
    for (c, all) in
        extra_cols.iter().map(|c| (c, rec.extra_values)).chain(sigma_cols.iter().map(|c| (c, rec.sigma)))
    {
        c.of(all).iter().for_each(|&v| put(fixed_value(v * c.scale, c.decimals)));
    }
    put(match rec.is_static {
        Some(true) => 1.0,
        Some(false) => 0.0,
        None => f64::NAN,
    });
}

/// The block print order (PVA blocks first, in pos, vel, att order, then the others in layout
/// order), the σ column runs in that order and the nominal-value column runs of the non-PVA
/// blocks (layout order).
fn plan(columns: &StateColumns) -> (Vec<usize>, Vec<Columns>, Vec<Columns>) {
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

    fn block_cols(b: &BlockColumns, start: usize) -> Columns {
        Columns {
            start,
            len: b.dim,
            scale: b.unit.scale(),
            decimals: b.unit.decimals(),
            comma: run_formatter(b.unit.decimals(), Separator::Comma),
        }
    }
    /// Appends `c`, merged into the last run if it continues it (same values as printing the
    /// two apart, with one formatter call less per line).
    fn push_merged(runs: &mut Vec<Columns>, c: Columns) {
        match runs.last_mut() {
            Some(last)
                if last.start + last.len == c.start
                    && last.decimals == c.decimals
                    && last.scale.to_bits() == c.scale.to_bits() =>
            {
                last.len += c.len;
            }
            _ => runs.push(c),
        }
    }
    let mut sigma_cols = Vec::with_capacity(order.len());
    for &i in &order {
        push_merged(&mut sigma_cols, block_cols(&columns.blocks[i], offsets[i]));
    }
    let mut extra_cols = Vec::with_capacity(columns.blocks.len());
    for (b, &o) in columns.blocks.iter().zip(&extra_offsets).filter(|(b, _)| !b.is_pva()) {
        push_merged(&mut extra_cols, block_cols(b, o));
    }
    (order, sigma_cols, extra_cols)
}

/// The CSV header line (with its newline).
fn csv_header(columns: &StateColumns, sigma_order: &[usize], smoothed: bool) -> String {
    let mut s = csv_names(columns, sigma_order, smoothed).join(",");
    s.push('\n');
    s
}

/// The CSV's column names.
fn csv_names(columns: &StateColumns, sigma_order: &[usize], smoothed: bool) -> Vec<String> {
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
    if smoothed {
        let pva = names[2..11].iter().map(|n| format!("smoothed_{n}")).collect::<Vec<_>>();
        names.extend(pva);
        for &i in sigma_order {
            let b = &columns.blocks[i];
            names.extend((0..b.dim).map(|k| b.column_name("smoothed_sigma_", k)));
        }
    }
    names
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::columns::OutputUnit;
    use crate::output::format::{push_fixed, push_u64};
    use ins_models::types::Geodetic;
    use nalgebra::UnitQuaternion;

    /// The lines as the writer printed them before it wrote runs into its files' buffers: one
    /// `push_fixed` per value, each after its separator (`.nav`, `_std`, `_imu_err`, `.csv`).
    fn reference_lines(columns: &StateColumns, rec: &SolutionRecord) -> [Vec<u8>; 4] {
        let (order, _, _) = plan(columns);
        let mut offsets = Vec::new();
        let (mut off, mut extra_off) = (0, 0);
        for b in &columns.blocks {
            offsets.push((off, extra_off));
            off += b.dim;
            if !b.is_pva() {
                extra_off += b.dim;
            }
        }
        let offsets = &offsets;
        let sigma: Vec<(f64, usize)> = order
            .iter()
            .flat_map(|&i| {
                let b = &columns.blocks[i];
                (0..b.dim).map(move |k| (rec.sigma[offsets[i].0 + k] * b.unit.scale(), b.unit.decimals()))
            })
            .collect();
        let extra: Vec<(f64, usize)> = columns
            .blocks
            .iter()
            .enumerate()
            .filter(|(_, b)| !b.is_pva())
            .flat_map(|(i, b)| {
                (0..b.dim)
                    .map(move |k| (rec.extra_values[offsets[i].1 + k] * b.unit.scale(), b.unit.decimals()))
            })
            .collect();
        let sow = rec.t_s.rem_euclid(SECONDS_PER_WEEK);
        let rpy: Vec<f64> = rec.rpy_rad.iter().map(|&a| wrap_pi(a).to_degrees()).collect();
        let p = &rec.pva;
        let pva = [
            (p.pos.lat_rad.to_degrees(), LATLON_DECIMALS),
            (p.pos.lon_rad.to_degrees(), LATLON_DECIMALS),
            (p.pos.h_m, METRE_DECIMALS),
            (p.vel_n.x, METRE_DECIMALS),
            (p.vel_n.y, METRE_DECIMALS),
            (p.vel_n.z, METRE_DECIMALS),
            (rpy[0], ANGLE_DECIMALS),
            (rpy[1], ANGLE_DECIMALS),
            (rpy[2], ANGLE_DECIMALS),
        ];
        let values = |line: &mut Vec<u8>, sep: u8, vs: &[(f64, usize)]| {
            for &(x, d) in vs {
                line.push(sep);
                push_fixed(line, x, d);
            }
        };
        let mut nav = Vec::new();
        push_u64(&mut nav, u64::from(rec.gps_week));
        values(&mut nav, b' ', &[(sow, TIME_DECIMALS)]);
        values(&mut nav, b' ', &pva);
        nav.push(b'\n');
        let mut std = Vec::new();
        push_fixed(&mut std, sow, TIME_DECIMALS);
        values(&mut std, b' ', &sigma);
        std.push(b'\n');
        let mut imu = Vec::new();
        push_fixed(&mut imu, sow, TIME_DECIMALS);
        values(&mut imu, b' ', &extra);
        imu.push(b'\n');
        let mut csv = Vec::new();
        push_fixed(&mut csv, rec.t_s, TIME_DECIMALS);
        csv.push(b',');
        push_u64(&mut csv, u64::from(rec.gps_week));
        values(&mut csv, b',', &pva);
        values(&mut csv, b',', &extra);
        values(&mut csv, b',', &sigma);
        csv.extend_from_slice(match rec.is_static {
            Some(true) => b",1\n",
            Some(false) => b",0\n",
            None => b",\n",
        });
        [nav, std, imu, csv]
    }

    #[test]
    fn output_writer_lines_match_per_value_formatting() {
        // The KF-GINS layout (runs merged: pos + vel, the two scale-factor blocks) and one
        // where no block continues the previous one in print order.
        let odd = StateColumns::new(vec![
            BlockColumns::new("att", 3, OutputUnit::RadianAsDeg),
            BlockColumns::new("odo_scale", 1, OutputUnit::UnitlessAsPpm),
            BlockColumns::new("lever", 3, OutputUnit::Metre),
            BlockColumns::new("vel", 3, OutputUnit::MetrePerSecond),
            BlockColumns::new("pos", 3, OutputUnit::Metre),
            BlockColumns::new("misc", 2, OutputUnit::Unitless),
        ]);
        let (_, sigma_runs, extra_runs) = plan(&StateColumns::kf_gins_21());
        assert_eq!(sigma_runs.iter().map(|c| c.len).collect::<Vec<_>>(), [6, 3, 3, 3, 6]);
        assert_eq!(extra_runs.iter().map(|c| c.len).collect::<Vec<_>>(), [3, 3, 6]);
        let (_, sigma_runs, _) = plan(&odd);
        assert_eq!(sigma_runs.len(), 6);
        for columns in [StateColumns::kf_gins_21(), StateColumns::pva(), odd] {
            let dir = tempfile::tempdir().unwrap();
            let mut w = SolutionWriter::create(dir.path(), columns.clone()).unwrap();
            let mut memory = SolutionWriter::in_memory(columns.clone());
            let mut expected: [Vec<u8>; 4] = Default::default();
            let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
            let mut u = move || {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            };
            let mut extra_prev: Vec<f64> = Vec::new();
            for i in 0..200 {
                let pva = Pva {
                    pos: Geodetic::from_deg(30.5 + u(), 114.35 + 300.0 * u(), 28.0 + 100.0 * u()),
                    vel_n: Vector3::new(20.0 * u(), 20.0 * u(), 0.1 * u()),
                    q_bn: UnitQuaternion::identity(),
                };
                let mut sigma: Vec<f64> = (0..columns.total_dim()).map(|_| 1e-3 * (u() + 0.5)).collect();
                // The nominal values change at some records only (as at measurement updates),
                // and then some of them only: the memoised `_imu_err` text is reused.
                let mut extra: Vec<f64> = (0..columns.extra_dim()).map(|_| 1e-4 * u()).collect();
                if i % 4 != 0 && extra_prev.len() == extra.len() {
                    for (k, (e, p)) in extra.iter_mut().zip(&extra_prev).enumerate() {
                        if (k + i) % 3 != 0 {
                            *e = *p;
                        }
                    }
                }
                // Values for the fallbacks (non-finite, too large for the integer path), zeros.
                match i {
                    3 => sigma[0] = f64::NAN,
                    4 => sigma[5] = 1e300,
                    5 if !extra.is_empty() => extra[0] = f64::NEG_INFINITY,
                    6 => sigma.iter_mut().for_each(|v| *v = 0.0),
                    _ => {}
                }
                extra_prev.clone_from(&extra);
                let t_s = SECONDS_PER_WEEK * 2300.0 + 345_600.0 + 0.005 * i as f64;
                let rec = SolutionRecord {
                    // A time left to the fallback (twice: it is not memoised).
                    t_s: if i == 8 || i == 9 { f64::NAN } else { t_s },
                    gps_week: 2300,
                    pva: &pva,
                    rpy_rad: Vector3::new(u(), u(), 7.0 * u()),
                    extra_values: &extra,
                    sigma: &sigma,
                    is_static: [Some(true), Some(false), None][i % 3],
                };
                w.write(&rec).unwrap();
                memory.write(&rec).unwrap();
                for (e, line) in expected.iter_mut().zip(reference_lines(&columns, &rec)) {
                    e.extend_from_slice(&line);
                }
            }
            let paths = w.finish().unwrap();
            let files = [Some(paths.nav), Some(paths.std), paths.imu_err, paths.csv];
            for (path, e) in files.iter().zip(&expected) {
                let got = std::fs::read(path.as_ref().unwrap()).unwrap();
                let got = if path.as_ref().unwrap().ends_with(CSV_FILE_NAME) {
                    got.splitn(2, |&b| b == b'\n').nth(1).unwrap().to_vec()
                } else {
                    got
                };
                assert!(got == *e, "{}", path.as_ref().unwrap().display());
            }
            // The in-memory writer's columns are those of the CSV file read back, bit for bit
            // (NaN cells as NaN).
            let csv = std::fs::read_to_string(files[3].as_ref().unwrap()).unwrap();
            let file = SolutionTable::from_csv("solution.csv", &csv).unwrap();
            let table = memory.finish_table().unwrap();
            assert_eq!(table.names, file.names);
            assert_eq!(table.rows(), 200);
            for ((name, got), want) in table.names.iter().zip(&table.values).zip(&file.values) {
                let bits = |v: &[f64]| {
                    v.iter().map(|x| if x.is_nan() { u64::MAX } else { x.to_bits() }).collect::<Vec<_>>()
                };
                assert!(bits(got) == bits(want), "column {name}");
            }
        }
    }

    #[test]
    fn output_writer_dropped_without_finish_keeps_its_lines() {
        let dir = tempfile::tempdir().unwrap();
        let pva = Pva {
            pos: Geodetic::from_deg(30.0, 114.0, 20.0),
            vel_n: Vector3::zeros(),
            q_bn: UnitQuaternion::identity(),
        };
        let mut w = SolutionWriter::create(dir.path(), StateColumns::pva()).unwrap();
        let rec = SolutionRecord {
            t_s: 10.0,
            gps_week: 1,
            pva: &pva,
            rpy_rad: Vector3::zeros(),
            extra_values: &[],
            sigma: &[0.1; 9],
            is_static: None,
        };
        w.write(&rec).unwrap();
        drop(w);
        let nav = std::fs::read_to_string(dir.path().join(NAV_FILE_NAME)).unwrap();
        assert_eq!(
            nav,
            "1 10.000000 30.0000000000 114.0000000000 20.0000 0.0000 0.0000 0.0000 0.000000 0.000000 0.000000\n"
        );
    }
}

#[cfg(test)]
mod replacing_tests {
    use super::create_replacing;
    use std::io::Write;

    #[test]
    fn replaces_a_regular_file_and_a_link_without_writing_through_it() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        std::fs::write(&p, "old contents, longer than the new ones\n").unwrap();
        create_replacing(&p).unwrap().write_all(b"new\n").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new\n");
        #[cfg(unix)]
        {
            let target = dir.path().join("target.txt");
            std::fs::write(&target, "old\n").unwrap();
            let link = dir.path().join("link.txt");
            std::os::unix::fs::symlink(&target, &link).unwrap();
            create_replacing(&link).unwrap().write_all(b"new file\n").unwrap();
            assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_file());
            assert_eq!(std::fs::read_to_string(&link).unwrap(), "new file\n");
            assert_eq!(std::fs::read_to_string(&target).unwrap(), "old\n");
        }
        // A file that does not exist yet is created.
        create_replacing(&dir.path().join("new.txt")).unwrap();
        assert!(dir.path().join("new.txt").exists());
    }
}

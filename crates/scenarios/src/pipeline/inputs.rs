//! The GNSS and speed files of a run, read once: a file up to [`stream_above_bytes`] (64 MiB
//! unless changed) is read and validated by one reader into shared memory, and the
//! initialisation, the outage count, the plug-ins and the GNSS-alone scorer all use that one
//! copy; a larger file is streamed as [`crate::streams`] describes (validated by a first pass,
//! then re-read lazily by each user, O(1) memory).
//!
//! Any of the IMU, GNSS, reference and speed files can be replaced by an in-memory table
//! ([`MemoryInputs`], the Python package's `run_arrays`): the same rows and columns, read by the
//! same reader through [`crate::readers::array`] (so the same records, checks and messages,
//! naming the table and its row), with no file opened or written.

use crate::outages::in_outage;
use crate::readers::array::ArrayTable;
use crate::readers::{
    load_reference, load_reference_from, Delimiter, GnssFormat, GnssReader, GnssSource, GnssStdUse,
    ImuReader, ImuSource, ReadError, ReadWarning, ReferenceFormat, ReferenceSource, SpeedReader, SpeedSource,
};
use crate::streams::{
    count_outages, count_outages_in, gnss_series, scan_gnss, scan_gnss_reader, scan_speed, speed_series,
    GnssScan, OutageCount,
};
use ins_models::{GnssFix, ReferencePoint, SpeedSample};
use measurements::Series;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Files larger than this are streamed by default (bytes).
pub const DEFAULT_STREAM_ABOVE_BYTES: u64 = 64 << 20;

static STREAM_ABOVE_BYTES: AtomicU64 = AtomicU64::new(DEFAULT_STREAM_ABOVE_BYTES);

/// Files larger than this are streamed instead of read into memory (bytes).
pub fn stream_above_bytes() -> u64 {
    STREAM_ABOVE_BYTES.load(Ordering::Relaxed)
}

/// Sets [`stream_above_bytes`] for the whole process and returns the previous value (0 streams
/// every file: for tests of the streaming path).
pub fn set_stream_above_bytes(bytes: u64) -> u64 {
    STREAM_ABOVE_BYTES.swap(bytes, Ordering::Relaxed)
}

/// Whether `path` is small enough to be read into memory (a file whose size cannot be read is
/// streamed, and its reader reports the error).
fn in_memory(path: &Path) -> bool {
    std::fs::metadata(path).is_ok_and(|m| m.len() <= stream_above_bytes())
}

/// A run's GNSS file: its fixes in memory, or the way to stream them.
pub struct GnssInput {
    src: GnssSource,
    path: PathBuf,
    /// The fixes, when the file is in memory.
    memory: Option<Arc<[GnssFix]>>,
    /// The validation pass: count, last time, warnings (its `all` is left empty).
    pub scan: GnssScan,
}

impl GnssInput {
    /// Reads and validates the file (its warnings about the std in `std_use`); `keep_all`: all
    /// the fixes are needed (to score the GNSS alone), so the file is in memory whatever its size.
    pub fn load(
        src: &GnssSource,
        path: PathBuf,
        std_use: GnssStdUse,
        keep_all: bool,
    ) -> Result<Self, ReadError> {
        let memory = keep_all || in_memory(&path);
        let mut scan = scan_gnss(src, &path, memory, std_use)?;
        let memory = memory.then(|| Arc::from(scan.all.take().unwrap_or_default()));
        Ok(Self { src: src.clone(), path, memory, scan })
    }

    /// Reads and validates an in-memory table of the file's rows ([`MemoryInputs`]); its fixes
    /// are kept in memory.
    pub fn load_table(src: &GnssSource, table: &ArrayTable, std_use: GnssStdUse) -> Result<Self, ReadError> {
        let path = table.reader_name();
        if src.format == GnssFormat::RtklibPos {
            return Err(ReadError::file(
                &path,
                "format rtklib_pos cannot come from an array (kfgins or text)",
            ));
        }
        let mut src = src.clone();
        (src.delimiter, src.comment_prefix, src.header_lines) = (None, None, None);
        let reader = GnssReader::from_reader(&src, &path, Box::new(table.text(0)))?;
        let mut scan = scan_gnss_reader(reader, true, std_use)?;
        let memory = Some(Arc::from(scan.all.take().unwrap_or_default()));
        Ok(Self { src, path, memory, scan })
    }

    /// The file (or the name of the in-memory table, `<gnss array>`).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Every fix, when the file is in memory.
    pub fn all(&self) -> Option<Arc<[GnssFix]>> {
        self.memory.clone()
    }

    /// A stream of the fixes from the first one.
    pub fn stream(&self) -> Result<Box<dyn Iterator<Item = Result<GnssFix, ReadError>>>, ReadError> {
        Ok(match &self.memory {
            Some(m) => {
                let m = Arc::clone(m);
                Box::new((0..m.len()).map(move |k| Ok(m[k])))
            }
            None => Box::new(GnssReader::open(&self.src, &self.path)?),
        })
    }

    /// The fixes inside the outage `windows`, counted.
    pub fn count_outages(&self, windows: &[(f64, f64)]) -> Result<OutageCount, ReadError> {
        match &self.memory {
            Some(m) => count_outages_in(m.iter().map(|f| Ok(*f)), windows),
            None => count_outages(&self.src, &self.path, windows),
        }
    }

    /// The series the plug-ins read: the fixes outside the outage `windows` (`kept` of them).
    pub fn series(&self, windows: Vec<(f64, f64)>, kept: usize) -> Series<GnssFix> {
        match &self.memory {
            Some(m) if windows.is_empty() => Series::from(Arc::clone(m)),
            Some(m) => {
                Series::from(m.iter().filter(|f| !in_outage(&windows, f.t_s)).copied().collect::<Vec<_>>())
            }
            None => gnss_series(self.src.clone(), self.path.clone(), windows, kept),
        }
    }
}

/// The speed series of a run: read once into memory, or streamed when the file is large.
pub fn load_speed(src: &SpeedSource, path: PathBuf) -> Result<Series<SpeedSample>, ReadError> {
    if in_memory(&path) {
        let samples = SpeedReader::open(src, &path)?.collect::<Result<Vec<_>, _>>()?;
        return Ok(Series::from(samples));
    }
    let n = scan_speed(src, &path)?;
    Ok(speed_series(src.clone(), path, n))
}

/// In-memory tables in place of a run's data files (the Python package's `run_arrays`): each
/// holds the rows and columns of the file of its `data` source, in the source's units (rates
/// or increments as `gyro_unit` says, …); `None` keeps the file. The source's `delimiter`,
/// `comment_prefix` and `header_lines` do not apply to a table.
#[derive(Debug, Clone, Default)]
pub struct MemoryInputs {
    /// Replaces `data.imu`.
    pub imu: Option<ArrayTable>,
    /// Replaces `data.gnss`.
    pub gnss: Option<ArrayTable>,
    /// Replaces `data.reference`.
    pub reference: Option<ArrayTable>,
    /// Replaces `data.speed`.
    pub speed: Option<ArrayTable>,
}

impl MemoryInputs {
    /// The input roles (`data.imu`, …) given as tables: not files, so not hashed into
    /// `summary.json`'s inputs.
    pub fn roles(&self) -> Vec<&'static str> {
        [
            ("data.imu", self.imu.is_some()),
            ("data.gnss", self.gnss.is_some()),
            ("data.reference", self.reference.is_some()),
            ("data.speed", self.speed.is_some()),
        ]
        .into_iter()
        .filter_map(|(r, given)| given.then_some(r))
        .collect()
    }
}

/// A run in memory ([`crate::run::run_in_memory`]): the tables in place of files, and whether
/// the solution is kept in memory ([`crate::RunSummary::solution`]).
#[derive(Debug, Clone, Default)]
pub struct MemoryRun {
    /// The tables.
    pub inputs: MemoryInputs,
    /// Keep the solution (the columns of `solution.csv`) in the summary when nothing is written.
    pub keep_solution: bool,
}

/// The IMU of a run: its file or an in-memory table.
#[derive(Debug, Clone)]
pub enum ImuInput {
    /// The file (resolved).
    File(PathBuf),
    /// The table.
    Memory(ArrayTable),
}

impl ImuInput {
    /// The IMU of `src` at `path`, or `table` when given.
    pub fn new(path: PathBuf, table: Option<&ArrayTable>) -> Self {
        table.map_or(Self::File(path), |t| Self::Memory(t.clone()))
    }

    /// The file, or the table's name in messages (`<imu array>`).
    pub fn path(&self) -> PathBuf {
        match self {
            Self::File(p) => p.clone(),
            Self::Memory(t) => t.reader_name(),
        }
    }

    /// A reader of the samples from the first.
    pub fn open(&self, src: &ImuSource) -> Result<ImuReader, ReadError> {
        self.open_from(src, 0)
    }

    /// A reader of a table's samples from `first_row` (a file: from the first).
    fn open_from(&self, src: &ImuSource, first_row: usize) -> Result<ImuReader, ReadError> {
        match self {
            Self::File(p) => ImuReader::open(src, p),
            Self::Memory(t) => {
                let mut src = src.clone();
                (src.delimiter, src.comment_prefix, src.header_lines) = (None, None, None);
                ImuReader::from_reader(&src, &t.reader_name(), Box::new(t.text(first_row)))
            }
        }
    }

    /// The time of the last sample of a table (`None` for a file, whose tail the caller reads,
    /// or when the last rows do not read).
    pub fn table_last_time(&self, src: &ImuSource) -> Option<f64> {
        let Self::Memory(t) = self else { return None };
        let reader = self.open_from(src, t.rows().saturating_sub(64)).ok()?;
        reader.map_while(Result::ok).map(|s| s.t_s).last()
    }
}

/// The reference of a run: its file, or `table` when given.
pub fn load_reference_input(
    src: &ReferenceSource,
    path: &Path,
    table: Option<&ArrayTable>,
) -> Result<(Vec<ReferencePoint>, Vec<ReadWarning>), ReadError> {
    let Some(t) = table else { return load_reference(src, path) };
    let name = t.reader_name();
    if src.format == ReferenceFormat::RtklibPos {
        return Err(ReadError::file(
            &name,
            "format rtklib_pos cannot come from an array (kfgins_nav or text)",
        ));
    }
    let mut src = src.clone();
    (src.delimiter, src.comment_prefix, src.header_lines) = (None, None, None);
    load_reference_from(&src, &name, Box::new(t.text(0)))
}

/// The speed series of a run: [`load_speed`] of its file, or `table` read into memory.
pub fn load_speed_input(
    src: &SpeedSource,
    path: PathBuf,
    table: Option<&ArrayTable>,
) -> Result<Series<SpeedSample>, ReadError> {
    let Some(t) = table else { return load_speed(src, path) };
    let mut src = src.clone();
    (src.delimiter, src.comment_prefix, src.header_lines) = (Delimiter::Whitespace, "#".to_string(), 0);
    let samples = SpeedReader::from_reader(&src, &t.reader_name(), Box::new(t.text(0)))?
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Series::from(samples))
}

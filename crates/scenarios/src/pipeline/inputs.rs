//! The GNSS and speed files of a run, read once: a file up to [`stream_above_bytes`] (64 MiB
//! unless changed) is read and validated by one reader into shared memory, and the
//! initialisation, the outage count, the plug-ins and the GNSS-alone scorer all use that one
//! copy; a larger file is streamed as [`crate::streams`] describes (validated by a first pass,
//! then re-read lazily by each user, O(1) memory).

use crate::outages::in_outage;
use crate::readers::{GnssReader, GnssSource, GnssStdUse, ReadError, SpeedReader, SpeedSource};
use crate::streams::{
    count_outages, count_outages_in, gnss_series, scan_gnss, scan_speed, speed_series, GnssScan, OutageCount,
};
use ins_models::{GnssFix, SpeedSample};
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

    /// The file.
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

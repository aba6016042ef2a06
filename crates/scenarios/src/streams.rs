//! The GNSS and speed data of a run, streamed from their files: for files larger than
//! [`crate::pipeline::inputs::stream_above_bytes`] (64 MiB); smaller ones are read once into
//! shared memory ([`crate::pipeline::inputs`]).
//!
//! A run reads each GNSS or speed file once at load ([`scan_gnss`], [`scan_speed`]): a
//! streaming pass that validates every line (so that malformed lines, NaN, non-monotonic times
//! and negative standard deviations are reported, with file, line and field, before the run
//! starts, and the reader's warnings with them) and counts the samples. The measurement
//! plug-ins then get a [`Series`] backed by a factory that re-opens the file
//! ([`gnss_series`], [`speed_series`]): each plug-in reads it lazily, in step with the filter,
//! holding one sample of look-ahead. GNSS outage windows are applied as a filter on that
//! stream. So a run holds O(1) GNSS and speed data whatever its duration; a read error during
//! the run (the file changed under it) stops the run with an error naming the file and line,
//! and so does a file that ends before the number of samples the load pass counted.

use crate::outages::in_outage;
use crate::readers::{GnssReader, GnssSource, GnssStdUse, ReadError, ReadWarning, SpeedReader, SpeedSource};
use ins_models::{GnssFix, SpeedSample};
use measurements::{InsMeasurement, SampleStream, Series, SeriesError};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What the validation pass over a GNSS file found.
#[derive(Debug, Clone, Default)]
pub struct GnssScan {
    /// Fixes kept by the reader (after its quality filter).
    pub fixes: usize,
    /// Time of the last fix (s).
    pub last_t_s: Option<f64>,
    /// The reader's warnings.
    pub warnings: Vec<ReadWarning>,
    /// All the fixes, when asked for (to score the GNSS alone against a reference).
    pub all: Option<Vec<GnssFix>>,
}

/// Which GNSS std the `measurements` take from the file: the position std when a
/// `gnss_position` has no fixed `std_m`, the velocity std when a `gnss_velocity` has no fixed
/// `std_mps` (read from their configuration, the form a scenario file gives them).
pub fn gnss_std_use(measurements: &[Box<dyn InsMeasurement>]) -> GnssStdUse {
    let mut u = GnssStdUse { position: false, velocity: false };
    for m in measurements {
        let Ok(v) = serde_json::to_value(measurements::undecorated(m.as_ref())) else {
            return GnssStdUse::default();
        };
        let unset =
            |kind: &str, key: &str| v.get(kind).is_some_and(|c| c.get(key).is_none_or(|s| s.is_null()));
        u.position |= unset("gnss_position", "std_m");
        u.velocity |= unset("gnss_velocity", "std_mps");
    }
    u
}

/// Reads the GNSS file `path` described by `src` once, streaming: validates it, counts its
/// fixes and collects its warnings (about the std in `std_use`, [`gnss_std_use`]); keeps the
/// fixes only if `keep` is true.
pub fn scan_gnss(
    src: &GnssSource,
    path: &Path,
    keep: bool,
    std_use: GnssStdUse,
) -> Result<GnssScan, ReadError> {
    scan_gnss_reader(GnssReader::open(src, path)?, keep, std_use)
}

/// [`scan_gnss`] of an opened reader (a file or an in-memory table).
pub fn scan_gnss_reader(reader: GnssReader, keep: bool, std_use: GnssStdUse) -> Result<GnssScan, ReadError> {
    let mut reader = reader.with_std_use(std_use);
    let mut scan = GnssScan { all: keep.then(Vec::new), ..GnssScan::default() };
    for fix in reader.by_ref() {
        let fix = fix?;
        scan.fixes += 1;
        scan.last_t_s = Some(fix.t_s);
        if let Some(all) = scan.all.as_mut() {
            all.push(fix);
        }
    }
    scan.warnings = reader.warnings();
    Ok(scan)
}

/// The fixes of an outage pass: how many fall in the windows, and the time of the last one
/// kept.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OutageCount {
    /// Fixes inside the windows.
    pub removed: usize,
    /// Fixes outside them.
    pub kept: usize,
    /// Time of the last fix kept (s).
    pub last_kept_t_s: Option<f64>,
}

/// Counts, in one streaming pass over the GNSS file, the fixes inside the outage `windows`.
pub fn count_outages(
    src: &GnssSource,
    path: &Path,
    windows: &[(f64, f64)],
) -> Result<OutageCount, ReadError> {
    count_outages_in(GnssReader::open(src, path)?, windows)
}

/// Counts the `fixes` inside the outage `windows` (the first error ends the count).
pub fn count_outages_in(
    fixes: impl IntoIterator<Item = Result<GnssFix, ReadError>>,
    windows: &[(f64, f64)],
) -> Result<OutageCount, ReadError> {
    let mut c = OutageCount::default();
    for fix in fixes {
        let fix = fix?;
        if in_outage(windows, fix.t_s) {
            c.removed += 1;
        } else {
            c.kept += 1;
            c.last_kept_t_s = Some(fix.t_s);
        }
    }
    Ok(c)
}

/// The GNSS fixes of `path` outside the outage `windows`, streamed: every cursor re-opens the
/// file. `kept` is the number of fixes outside the windows (see [`count_outages`]).
pub fn gnss_series(src: GnssSource, path: PathBuf, windows: Vec<(f64, f64)>, kept: usize) -> Series<GnssFix> {
    let windows: Arc<[(f64, f64)]> = windows.into();
    Series::streamed(kept, move || {
        let reader = GnssReader::open(&src, &path).map_err(SeriesError::from_display)?;
        let windows = Arc::clone(&windows);
        let stream = reader
            .filter(move |f| !f.as_ref().is_ok_and(|f| in_outage(&windows, f.t_s)))
            .map(|f| f.map_err(SeriesError::from_display));
        Ok(Box::new(CountChecked::new(stream, kept, &path)) as SampleStream<GnssFix>)
    })
}

/// Ends a stream with an error when it delivered fewer samples than the load pass counted:
/// the file was cut short or replaced during the run, and the plug-ins would otherwise just
/// see the data end. (A cursor that stops before the end — the run ended first — never
/// reaches the check.)
struct CountChecked<I> {
    inner: I,
    seen: usize,
    expected: usize,
    path: PathBuf,
    done: bool,
}

impl<I> CountChecked<I> {
    fn new(inner: I, expected: usize, path: &Path) -> Self {
        Self { inner, seen: 0, expected, path: path.to_path_buf(), done: false }
    }
}

impl<T, I: Iterator<Item = Result<T, SeriesError>>> Iterator for CountChecked<I> {
    type Item = Result<T, SeriesError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        match self.inner.next() {
            Some(Ok(x)) => {
                self.seen += 1;
                Some(Ok(x))
            }
            Some(Err(e)) => {
                self.done = true;
                Some(Err(e))
            }
            None => {
                self.done = true;
                (self.seen < self.expected).then(|| {
                    Err(SeriesError(format!(
                        "{}: the file ended after {} samples, {} were read at load (it changed during the run)",
                        self.path.display(),
                        self.seen,
                        self.expected
                    )))
                })
            }
        }
    }
}

/// Reads the speed file `path` described by `src` once, streaming: validates it and counts its
/// samples.
pub fn scan_speed(src: &SpeedSource, path: &Path) -> Result<usize, ReadError> {
    let mut n = 0;
    for s in SpeedReader::open(src, path)? {
        s?;
        n += 1;
    }
    Ok(n)
}

/// The `len` samples of the speed file `path`, streamed: every cursor re-opens the file.
pub fn speed_series(src: SpeedSource, path: PathBuf, len: usize) -> Series<SpeedSample> {
    Series::streamed(len, move || {
        let reader = SpeedReader::open(&src, &path).map_err(SeriesError::from_display)?;
        let stream = reader.map(|s| s.map_err(SeriesError::from_display));
        Ok(Box::new(CountChecked::new(stream, len, &path)) as SampleStream<SpeedSample>)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::readers::load_gnss;
    use measurements::SeriesCursor;

    fn kfgins_src() -> GnssSource {
        crate::yaml::from_str("format: kfgins\npath: g.txt\n").unwrap_or_else(|e| panic!("{e}"))
    }

    /// 1 Hz KF-GINS fixes at t = 100 … 100 + n − 1, every third with a zero std.
    fn write_fixes(dir: &Path, n: usize) -> PathBuf {
        let text: String = (0..n)
            .map(|k| {
                let s = if k % 3 == 0 { 0.0 } else { 0.5 };
                format!("{} 30.{k:04} 114.1 20.{k} {s} 0.4 0.8\n", 100 + k)
            })
            .collect();
        let p = dir.join("g.txt");
        std::fs::write(&p, text).unwrap_or_else(|e| panic!("{e}"));
        p
    }

    fn drain(series: &Series<GnssFix>) -> Result<Vec<GnssFix>, SeriesError> {
        let mut c = SeriesCursor::open(series);
        let fixes: Vec<GnssFix> = std::iter::from_fn(|| c.pop()).collect();
        c.error().map_or(Ok(fixes), |e| Err(e.clone()))
    }

    #[test]
    fn streamed_gnss_gives_the_loaded_fixes_and_warnings() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let p = write_fixes(dir.path(), 50);
        let src = kfgins_src();
        let (loaded, warnings) = load_gnss(&src, &p).unwrap_or_else(|e| panic!("{e}"));
        let scan = scan_gnss(&src, &p, false, GnssStdUse::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((scan.fixes, scan.last_t_s), (50, Some(149.0)));
        assert_eq!(scan.warnings, warnings);
        assert!(
            scan.warnings[0].to_string().contains("17 epoch(s) with a zero position std"),
            "{warnings:?}"
        );
        let streamed = gnss_series(src, p, Vec::new(), scan.fixes);
        assert_eq!(streamed.len(), 50);
        let memory: Series<GnssFix> = loaded.clone().into();
        let s = drain(&streamed).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s, loaded);
        assert_eq!(s, drain(&memory).unwrap_or_else(|e| panic!("{e}")));
        // A second cursor reads the file again from its start.
        assert_eq!(drain(&streamed).unwrap_or_else(|e| panic!("{e}")).len(), 50);
    }

    #[test]
    fn outage_filter_on_the_stream_removes_exactly_the_windows_fixes() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let p = write_fixes(dir.path(), 100);
        let src = kfgins_src();
        let windows = vec![(110.0, 120.0), (150.5, 160.0), (195.0, 400.0)];
        let c = count_outages(&src, &p, &windows).unwrap_or_else(|e| panic!("{e}"));
        // [110, 120): 10 fixes; [150.5, 160): 151…159, 9 fixes; [195, 400): 195…199, 5 fixes.
        assert_eq!(c, OutageCount { removed: 24, kept: 76, last_kept_t_s: Some(194.0) });
        let (mut all, _) = load_gnss(&src, &p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(crate::outages::remove_fixes(&mut all, &windows), 24);
        let streamed = drain(&gnss_series(src, p, windows.clone(), c.kept)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(streamed, all);
        assert!(streamed.iter().all(|f| !in_outage(&windows, f.t_s)));
        assert!(streamed.iter().any(|f| f.t_s == 150.0) && streamed.iter().any(|f| f.t_s == 120.0));
    }

    #[test]
    fn a_file_cut_short_during_the_run_is_an_error() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let p = write_fixes(dir.path(), 10);
        let series = gnss_series(kfgins_src(), p.clone(), Vec::new(), 10);
        let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{e}"));
        let cut: String = text.lines().take(6).map(|l| format!("{l}\n")).collect();
        std::fs::write(&p, cut).unwrap_or_else(|e| panic!("{e}"));
        let e = drain(&series).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("g.txt") && e.contains("ended after 6 samples, 10 were read at load"), "{e}");
        // The whole file: no error.
        std::fs::write(&p, text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(drain(&series).map(|f| f.len()), Ok(10));
    }

    #[test]
    fn malformed_line_reported_at_load_and_read_error_during_the_run() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let p = write_fixes(dir.path(), 10);
        let src = kfgins_src();
        let series = gnss_series(src.clone(), p.clone(), Vec::new(), 10);
        // The file changes under the run: a NaN on line 4.
        let mut text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{e}"));
        text = text.replacen("103 30.0003 114.1 20.3 0 0.4 0.8", "103 30.0003 114.1 20.3 0 nan 0.8", 1);
        std::fs::write(&p, &text).unwrap_or_else(|e| panic!("{e}"));
        let e = scan_gnss(&src, &p, false, GnssStdUse::default())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("g.txt:4") && e.contains("std_e"), "{e}");
        let mut c = SeriesCursor::open(&series);
        assert_eq!(c.take(100.0, 1e-3).map(|f| f.t_s), Some(100.0));
        assert_eq!(c.take(102.0, 1e-3).map(|f| f.t_s), Some(102.0));
        assert_eq!(c.take(103.0, 1e-3), None);
        let e = c.error().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("g.txt:4") && e.contains("std_e"), "{e}");
        // Speeds likewise.
        let sp: SpeedSource =
            crate::yaml::from_str("format: text\npath: o.txt\n").unwrap_or_else(|e| panic!("{e}"));
        let o = dir.path().join("o.txt");
        std::fs::write(&o, "1 2.0\n2 2.5\n2 3.0\n").unwrap_or_else(|e| panic!("{e}"));
        let e = scan_speed(&sp, &o).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("o.txt:3") && e.contains("duplicate"), "{e}");
        std::fs::write(&o, "1 2.0\n2 2.5\n3 3.0\n").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(scan_speed(&sp, &o).ok(), Some(3));
        let mut c = SeriesCursor::open(&speed_series(sp, o, 3));
        assert_eq!(c.take(2.0, 1e-3).map(|s| s.speed_mps), Some(2.5));
    }

    fn measurements(yaml: &str) -> Vec<Box<dyn InsMeasurement>> {
        crate::yaml::from_str(yaml).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn gnss_std_warnings_only_for_the_std_in_use() {
        // The default run: the position std comes from the file, the velocity std is fixed.
        let default: crate::Scenario =
            crate::yaml::from_str(include_str!("../../../scenarios/kingston/default.yaml"))
                .unwrap_or_else(|e| panic!("{e}"));
        let u = gnss_std_use(&default.measurements);
        assert_eq!(u, GnssStdUse { position: true, velocity: false });
        // A file with velocities and neither position nor velocity std.
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let p = dir.path().join("g.txt");
        let text: String = (0..5).map(|k| format!("{} 30.0 114.0 20 0.1 0.2 0.0\n", 100 + k)).collect();
        std::fs::write(&p, text).unwrap_or_else(|e| panic!("{e}"));
        let src: GnssSource = crate::yaml::from_str(
            "format: text\npath: g.txt\ntime_column: 0\nlat_column: 1\nlon_column: 2\nheight_column: 3\nvel_columns: [4, 5, 6]\n",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let warn = |m: &str| -> Vec<String> {
            let scan =
                scan_gnss(&src, &p, false, gnss_std_use(&measurements(m))).unwrap_or_else(|e| panic!("{e}"));
            scan.warnings.iter().map(|w| w.to_string()).collect()
        };
        let from_file = warn("- gnss_position: {}\n- gnss_velocity: {}\n");
        assert_eq!(from_file.len(), 2, "{from_file:?}");
        assert!(from_file[0].contains("pos_std_floor_m"), "{from_file:?}");
        assert!(from_file[1].contains("gnss_velocity uses 0.1 m/s"), "{from_file:?}");
        let fixed =
            warn("- gnss_position: {std_m: [1, 1, 2]}\n- gnss_velocity: {std_mps: [0.3, 0.3, 0.3]}\n");
        assert!(fixed.is_empty(), "{fixed:?}");
        let velocity_fixed = warn("- gnss_position: {}\n- gnss_velocity: {std_mps: [0.3, 0.3, 0.3]}\n");
        assert_eq!(velocity_fixed.len(), 1, "{velocity_fixed:?}");
        assert!(velocity_fixed[0].contains("pos_std_floor_m"), "{velocity_fixed:?}");
        assert!(warn("[]").is_empty());
    }
}

//! Named data sources: a scenario's `data.sources` map names files read by registered source
//! formats, and a plug-in asks for a source by name and type in its `attach`
//! ([`NamedSources::get`]), so a data-driven plug-in of a user crate needs no file reader of
//! its own.
//!
//! ```yaml
//! data:
//!   imu: { ... }
//!   sources:
//!     baro: { format: timed_scalar, path: baro.txt }   # relative to the scenario file
//! measurements:
//!   - baro_altitude: { source: baro }
//! ```
//!
//! A format registers itself with [`inventory::submit!`] of a [`SourceFormat`]; the built-in
//! [`TIMED_SCALAR`] reads `t_s value` lines into a [`Series`] of [`TimedScalar`].

use estimator_core::series::{Series, Timed};
use estimator_core::MeasurementError;
use std::any::Any;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// The data of one source as read by its format (a `Series<T>` for some sample type `T`).
pub type SourceData = Arc<dyn Any + Send + Sync>;

/// A registered source format: its name in `data.sources.<name>.format` and its reader.
#[derive(Debug)]
pub struct SourceFormat {
    /// The format's name.
    pub name: &'static str,
    /// What the reader produces, for `navfuse measurements` and error messages
    /// (e.g. `Series<TimedScalar>`).
    pub produces: &'static str,
    /// Reads and validates a file; an error names the file, the line and the field.
    pub read: fn(&Path) -> Result<SourceData, String>,
}

inventory::collect!(SourceFormat);

/// The registered source format `name`, if one is linked.
pub fn find_format(name: &str) -> Option<&'static SourceFormat> {
    inventory::iter::<SourceFormat>.into_iter().find(|f| f.name == name)
}

/// The names of the registered source formats, sorted.
pub fn format_names() -> Vec<&'static str> {
    let mut v: Vec<&'static str> = inventory::iter::<SourceFormat>.into_iter().map(|f| f.name).collect();
    v.sort_unstable();
    v
}

/// Reads `path` with the registered format `format`.
pub fn read_source(format: &str, path: &Path) -> Result<SourceData, String> {
    let f = find_format(format).ok_or_else(|| {
        format!("unknown source format '{format}' (registered: {})", format_names().join(", "))
    })?;
    (f.read)(path)
}

/// The named sources of a scenario, read at load time (cheap to clone: the data are shared).
#[derive(Clone, Default)]
pub struct NamedSources {
    sources: BTreeMap<String, (&'static str, SourceData)>,
}

impl std::fmt::Debug for NamedSources {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_map().entries(self.sources.iter().map(|(k, (fmt, _))| (k, fmt))).finish()
    }
}

impl NamedSources {
    /// Adds a source read by the format `format` (its `produces` is used in messages).
    pub fn insert(&mut self, name: &str, produces: &'static str, data: SourceData) {
        self.sources.insert(name.to_string(), (produces, data));
    }

    /// Whether there is no source.
    pub fn is_empty(&self) -> bool {
        self.sources.is_empty()
    }

    /// The source `name` as a `T` (e.g. `Series<TimedScalar>`); the error names the source and
    /// says what is there instead.
    pub fn get<T: Any>(&self, name: &str) -> Result<&T, MeasurementError> {
        let (produces, data) = self.sources.get(name).ok_or_else(|| {
            let known: Vec<&str> = self.sources.keys().map(String::as_str).collect();
            MeasurementError::Config(format!(
                "no data source '{name}' in data.sources (the scenario has: {})",
                if known.is_empty() { "none".to_string() } else { known.join(", ") }
            ))
        })?;
        data.downcast_ref::<T>().ok_or_else(|| {
            MeasurementError::Config(format!(
                "data source '{name}' holds {produces}, not the {} this measurement reads",
                std::any::type_name::<T>()
            ))
        })
    }
}

/// One sample of a scalar time series (`timed_scalar` format).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedScalar {
    /// Time (s, the data's time scale: GPS seconds of week for KF-GINS-style files).
    pub t_s: f64,
    /// The value (in the unit the measurement documents).
    pub value: f64,
}

impl Timed for TimedScalar {
    fn t_s(&self) -> f64 {
        self.t_s
    }
}

/// Parses `timed_scalar` text: one `t_s value` sample per line (whitespace or comma
/// separated; blank lines and `#` comments skipped), times strictly increasing, values finite.
pub fn parse_timed_scalar(file: &Path, text: &str) -> Result<Vec<TimedScalar>, String> {
    let mut out: Vec<TimedScalar> = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let at = |field: &str, msg: String| format!("{}:{}: {field}: {msg}", file.display(), k + 1);
        let cols: Vec<&str> =
            line.split(|c: char| c == ',' || c.is_whitespace()).filter(|s| !s.is_empty()).collect();
        if cols.len() != 2 {
            return Err(at("line", format!("expected 2 columns (t_s value), found {}", cols.len())));
        }
        let num = |field: &str, s: &str| -> Result<f64, String> {
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(at(field, format!("not a finite number: {s:?}"))),
            }
        };
        let (t_s, value) = (num("t_s", cols[0])?, num("value", cols[1])?);
        if let Some(prev) = out.last() {
            if t_s <= prev.t_s {
                return Err(at("t_s", format!("{t_s} does not follow {} (times must increase)", prev.t_s)));
            }
        }
        out.push(TimedScalar { t_s, value });
    }
    if out.is_empty() {
        return Err(format!("{}: no samples", file.display()));
    }
    Ok(out)
}

fn read_timed_scalar(path: &Path) -> Result<SourceData, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let series: Series<TimedScalar> = parse_timed_scalar(path, &text)?.into();
    Ok(Arc::new(series))
}

/// The built-in `timed_scalar` format: `t_s value` lines into a `Series<TimedScalar>`.
pub const TIMED_SCALAR: SourceFormat =
    SourceFormat { name: "timed_scalar", produces: "Series<TimedScalar>", read: read_timed_scalar };

inventory::submit! { TIMED_SCALAR }

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timed_scalar_reads_and_names_file_line_and_field() {
        let f = Path::new("baro.txt");
        let v = parse_timed_scalar(f, "# t h\n1.0 10.5\n\n2.0, 11.0\n").unwrap();
        assert_eq!(v, [TimedScalar { t_s: 1.0, value: 10.5 }, TimedScalar { t_s: 2.0, value: 11.0 }]);
        assert_eq!(
            parse_timed_scalar(f, "1 2\n1 3\n").unwrap_err(),
            "baro.txt:2: t_s: 1 does not follow 1 (times must increase)"
        );
        assert_eq!(
            parse_timed_scalar(f, "1 2\n2 x\n").unwrap_err(),
            "baro.txt:2: value: not a finite number: \"x\""
        );
        assert!(parse_timed_scalar(f, "1 2 3\n")
            .unwrap_err()
            .starts_with("baro.txt:1: line: expected 2 columns"));
    }

    #[test]
    fn sources_are_asked_for_by_name_and_type() {
        let mut s = NamedSources::default();
        let series: Series<TimedScalar> = vec![TimedScalar { t_s: 0.0, value: 1.0 }].into();
        s.insert("baro", TIMED_SCALAR.produces, Arc::new(series));
        assert_eq!(s.get::<Series<TimedScalar>>("baro").unwrap().len(), 1);
        let e = s.get::<Series<f64>>("baro").unwrap_err().to_string();
        assert!(e.contains("holds Series<TimedScalar>, not the"), "{e}");
        let e = s.get::<Series<TimedScalar>>("altimeter").unwrap_err().to_string();
        assert!(e.contains("no data source 'altimeter'") && e.contains("baro"), "{e}");
        assert_eq!(format_names(), ["timed_scalar"]);
    }

    #[test]
    fn a_source_file_is_read_by_its_registered_format() {
        assert_eq!(find_format("timed_scalar").map(|f| f.name), Some("timed_scalar"));
        assert!(find_format("no_such_format").is_none());
        let path = std::env::temp_dir().join(format!("navfuse-sources-test-{}.txt", std::process::id()));
        std::fs::write(&path, "10.0 1.5\n10.5 1.25\n").unwrap();
        let data = read_source("timed_scalar", &path);
        let e = read_source("baro_csv", &path).unwrap_err();
        std::fs::remove_file(&path).unwrap();
        let series = data.unwrap();
        let series = series.downcast_ref::<Series<TimedScalar>>().unwrap();
        let samples = series.as_slice().unwrap();
        let times: Vec<f64> = samples.iter().map(Timed::t_s).collect();
        assert_eq!(times, [10.0, 10.5]);
        assert_eq!(samples[1].value, 1.25);
        assert_eq!(e, "unknown source format 'baro_csv' (registered: timed_scalar)");
        let mut s = NamedSources::default();
        assert!(s.is_empty());
        s.insert("baro", TIMED_SCALAR.produces, Arc::new(0u8));
        assert!(!s.is_empty());
        assert_eq!(format!("{s:?}"), "{\"baro\": \"Series<TimedScalar>\"}");
        assert!(parse_timed_scalar(Path::new("b.txt"), "1 inf\n")
            .unwrap_err()
            .contains("value: not a finite"));
    }
}

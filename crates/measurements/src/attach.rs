//! What a plug-in sees when it is attached to a run ([`crate::InsMeasurement::attach_in`]):
//! the scenario's data, path resolution against the scenario file's directory, the run's time
//! base, and a warnings sink whose warnings reach the run's printed output and `summary.json`
//! (`RunSummary::warnings`).

use crate::SensorData;
use std::path::{Path, PathBuf};

/// The run's time base: every reader converts its time column to the filter's time (GPS
/// seconds of week for the bundled formats), in which these bounds are given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeBase {
    /// First epoch of the filter (s).
    pub start_s: f64,
    /// Last epoch of the run when it is known before the run (`time.end_s`), else `None`.
    pub end_s: Option<f64>,
}

/// The context of [`crate::InsMeasurement::attach_in`].
#[derive(Debug)]
pub struct AttachContext<'a> {
    /// The scenario's data: GNSS, speed and the named sources.
    pub data: &'a SensorData,
    base_dir: PathBuf,
    time: TimeBase,
    warnings: Vec<String>,
}

impl<'a> AttachContext<'a> {
    /// A context over `data` for a scenario in `base_dir` with the time base `time`.
    pub fn new(data: &'a SensorData, base_dir: impl Into<PathBuf>, time: TimeBase) -> Self {
        Self { data, base_dir: base_dir.into(), time, warnings: Vec::new() }
    }

    /// A path of the plug-in's configuration resolved as the scenario's own paths are: an
    /// absolute path as it is, a relative one against the scenario file's directory.
    pub fn resolve(&self, path: impl AsRef<Path>) -> PathBuf {
        let p = path.as_ref();
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base_dir.join(p)
        }
    }

    /// The scenario file's directory.
    pub fn base_dir(&self) -> &Path {
        &self.base_dir
    }

    /// The run's time base.
    pub fn time(&self) -> TimeBase {
        self.time
    }

    /// Adds a warning of plug-in `plugin` (printed by the run and written to `summary.json`
    /// as `"<plugin>: <message>"`).
    pub fn warn(&mut self, plugin: &str, message: impl std::fmt::Display) {
        self.warnings.push(format!("{plugin}: {message}"));
    }

    /// The warnings given so far.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The warnings, for the run's summary.
    pub fn into_warnings(self) -> Vec<String> {
        self.warnings
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolves_against_the_scenario_and_collects_warnings() {
        let data = SensorData::default();
        let mut c = AttachContext::new(&data, "/data/run1", TimeBase { start_s: 10.0, end_s: None });
        assert_eq!(c.resolve("baro.txt"), Path::new("/data/run1/baro.txt"));
        assert_eq!(c.resolve("/abs/baro.txt"), Path::new("/abs/baro.txt"));
        assert_eq!(c.time().start_s, 10.0);
        assert_eq!(c.base_dir(), Path::new("/data/run1"));
        assert_eq!(c.time(), TimeBase { start_s: 10.0, end_s: None });
        assert!(c.warnings().is_empty());
        c.warn("baro_altitude", "source 'baro' starts 3.0 s late");
        assert_eq!(c.warnings(), ["baro_altitude: source 'baro' starts 3.0 s late".to_string()]);
        assert_eq!(c.into_warnings(), vec!["baro_altitude: source 'baro' starts 3.0 s late".to_string()]);
    }
}

//! The study file: which scenarios to compare, under which GNSS outage schedule.
//!
//! ```yaml
//! name: kingston-initialisation
//! solutions:
//!   - { label: "(a) attitude zero", scenario: a-zero.yaml }
//!   - { label: "(b) coarse alignment", scenario: b-coarse.yaml }
//! outages: { start_s: 300, period_s: 300, duration_s: 60 }
//! detail_solution: "(b) coarse alignment"
//! smoother: { method: rts }   # optional (rts or two_filter): every run also smoothed (tables and figures)
//! ```
//!
//! Scenario paths are relative to the study file.

use scenarios::error::ScenarioError;
use scenarios::load::{from_yaml_str, locate_key, locate_list_item};
use scenarios::outages::OutageSchedule;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A study: several solutions (scenarios) run with full GNSS and with GNSS outages, compared
/// against their reference (SPEC §6, the paper's Figures 4–7).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyConfig {
    /// Name of the study (title of the report).
    pub name: String,
    /// The solutions compared, in the order of the tables and figures.
    pub solutions: Vec<StudySolution>,
    /// The outage variant of every solution (e.g. 60 s every 300 s).
    pub outages: OutageSchedule,
    /// Label of the solution whose error curves and trajectory are plotted (default: the last).
    #[serde(default)]
    pub detail_solution: Option<String>,
    /// Smooth every run (`smoother: { method: rts }`, unless the scenario has its own
    /// `smoother`): the smoothed solutions get rows of their own in the tables, bars in the
    /// RMSE figure and series in the outage-drift figure.
    #[serde(default)]
    pub smoother: Option<scenarios::schema::SmootherConfig>,
}

/// One solution of a study.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudySolution {
    /// Label in the tables and figures, e.g. "(b) coarse alignment".
    pub label: String,
    /// Scenario file, relative to the study file.
    pub scenario: PathBuf,
}

/// A study file read from disk.
#[derive(Debug, Clone)]
pub struct LoadedStudy {
    /// The study.
    pub config: StudyConfig,
    /// The file it was read from.
    pub path: PathBuf,
    /// One output sub-directory name per solution (unique, derived from the labels).
    pub slugs: Vec<String>,
}

impl LoadedStudy {
    /// The scenario file of solution `i`, resolved against the study file's directory.
    pub fn scenario_path(&self, i: usize) -> Option<PathBuf> {
        let s = self.config.solutions.get(i)?;
        Some(if s.scenario.is_absolute() {
            s.scenario.clone()
        } else {
            self.path.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from(".")).join(&s.scenario)
        })
    }

    /// Index of the detail solution (the named one, else the last).
    pub fn detail_index(&self) -> usize {
        let n = self.config.solutions.len();
        self.config
            .detail_solution
            .as_ref()
            .and_then(|d| self.config.solutions.iter().position(|s| &s.label == d))
            .unwrap_or(n.saturating_sub(1))
    }
}

/// Reads and validates a study file.
pub fn load_study(path: &Path) -> Result<LoadedStudy, ScenarioError> {
    let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
        file: path.to_path_buf(),
        message: format!("cannot read study: {e}"),
    })?;
    parse_study(path, &text)
}

/// Parses and validates study text; `path` names it in messages and anchors relative paths.
pub fn parse_study(path: &Path, text: &str) -> Result<LoadedStudy, ScenarioError> {
    let config: StudyConfig = from_yaml_str(path, text)?;
    let invalid = |key: &str, line: Option<usize>, message: String| ScenarioError::Invalid {
        file: path.to_path_buf(),
        line,
        key: key.to_string(),
        message,
    };
    if config.solutions.is_empty() {
        return Err(invalid(
            "solutions",
            locate_key(text, "solutions"),
            "at least one solution is needed".into(),
        ));
    }
    for (k, s) in config.solutions.iter().enumerate() {
        let line = locate_list_item(text, "solutions", k);
        if s.label.trim().is_empty() {
            return Err(invalid(&format!("solutions[{k}].label"), line, "must not be empty".into()));
        }
        if config.solutions[..k].iter().any(|o| o.label == s.label) {
            return Err(invalid(
                &format!("solutions[{k}].label"),
                line,
                format!("'{}' is used by another solution", s.label),
            ));
        }
        if s.scenario.as_os_str().is_empty() {
            return Err(invalid(
                &format!("solutions[{k}].scenario"),
                line,
                "must name a scenario file".into(),
            ));
        }
    }
    config.outages.validate().map_err(|e| invalid("outages", locate_key(text, "outages"), e))?;
    if let Some(d) = &config.detail_solution {
        if !config.solutions.iter().any(|s| &s.label == d) {
            let labels: Vec<&str> = config.solutions.iter().map(|s| s.label.as_str()).collect();
            return Err(invalid(
                "detail_solution",
                locate_key(text, "detail_solution"),
                format!("'{d}' is not the label of a solution (labels: {labels:?})"),
            ));
        }
    }
    let slugs = unique_slugs(config.solutions.iter().map(|s| s.label.as_str()));
    Ok(LoadedStudy { config, path: path.to_path_buf(), slugs })
}

/// A file-name-safe form of a label: lower-case ASCII letters and digits, other runs of
/// characters replaced by one `-`, e.g. "(b) coarse alignment" → "b-coarse-alignment".
pub fn slug(label: &str) -> String {
    let mut s = String::with_capacity(label.len());
    for c in label.chars() {
        if c.is_ascii_alphanumeric() {
            s.push(c.to_ascii_lowercase());
        } else if !s.ends_with('-') && !s.is_empty() {
            s.push('-');
        }
    }
    while s.ends_with('-') {
        s.pop();
    }
    s
}

/// Slugs of the labels, made unique (`-2`, `-3` …) and never empty (`solution-N`).
pub fn unique_slugs<'a>(labels: impl Iterator<Item = &'a str>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for (k, label) in labels.enumerate() {
        let mut base = slug(label);
        if base.is_empty() {
            base = format!("solution-{}", k + 1);
        }
        let mut candidate = base.clone();
        let mut n = 2;
        while out.contains(&candidate) {
            candidate = format!("{base}-{n}");
            n += 1;
        }
        out.push(candidate);
    }
    out
}

//! Errors of loading and running scenarios: each names the file and, where known, the line and
//! the key, or the epoch and the state block.

use std::path::PathBuf;

/// An error of the scenario layer.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// A file could not be read or written.
    #[error("{}: {message}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// What failed.
        message: String,
    },
    /// Malformed YAML or a schema violation found while parsing (unknown key, wrong type).
    #[error("{}{}: {message}", file.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    Yaml {
        /// The file.
        file: PathBuf,
        /// 1-based line, when the parser knows it.
        line: Option<usize>,
        /// The parser's message.
        message: String,
    },
    /// A value that parses but is not valid (zero std, wrong range, missing source …).
    #[error("{}{}: key '{key}': {message}", file.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    Invalid {
        /// The file.
        file: PathBuf,
        /// 1-based line of the key, when found.
        line: Option<usize>,
        /// Dotted path of the key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A data file is malformed.
    #[error(transparent)]
    Read(#[from] crate::readers::ReadError),
    /// The filter failed (numerical trouble, bad input at an epoch).
    #[error("filter: {0}")]
    Filter(#[from] estimator_core::FilterError),
    /// Writing outputs failed.
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    /// A KF-GINS configuration is malformed.
    #[error(transparent)]
    Kfgins(#[from] crate::kfgins_config::ConfigError),
    /// Anything else, with context.
    #[error("{0}")]
    Other(String),
}

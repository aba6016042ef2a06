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
    Output(#[from] OutputError),
    /// A KF-GINS configuration is malformed.
    #[error(transparent)]
    Kfgins(#[from] crate::kfgins_config::ConfigError),
    /// Anything else, with context.
    #[error("{0}")]
    Other(String),
}

/// Errors of the output writers; each names the file (or directory) concerned.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Creating, writing or flushing a file or directory failed.
    #[error("cannot write {}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Serialising the JSON summary failed.
    #[error("cannot serialise the JSON summary {}: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: serde_json::Error,
    },
    /// Another run holds the lock of the output folder.
    #[error(
        "output folder {} is in use by another navfuse run (it holds {}); wait for that run to end or choose another output folder",
        dir.display(),
        lock.display()
    )]
    InUse {
        /// The output folder.
        dir: PathBuf,
        /// Its lock file.
        lock: PathBuf,
    },
    /// An output file would replace an input of the run.
    #[error(
        "output {} is the run's input {} ({role}): navfuse never writes over an input; choose another output folder or move the input",
        output.display(),
        input.display()
    )]
    OverwritesInput {
        /// The output path (in the output folder).
        output: PathBuf,
        /// The input as the scenario names it.
        input: PathBuf,
        /// Its role (`data.reference`, …).
        role: String,
    },
    /// The run failed after its output folder was prepared; nothing in the folder was changed.
    #[error("{source}; {}", if *had_outputs {
        format!("the previous outputs in {} were left untouched", dir.display())
    } else {
        format!("nothing was written to {}", dir.display())
    })]
    RunFailed {
        /// The output folder.
        dir: PathBuf,
        /// Whether it held outputs of an earlier run.
        had_outputs: bool,
        /// Why the run failed.
        source: Box<ScenarioError>,
    },
    /// A record does not match the state layout the writer was created with.
    #[error("solution record: {what} has {got} values, the state layout needs {expected}")]
    Layout {
        /// `"sigma"` or `"extra_values"`.
        what: &'static str,
        /// Length the layout needs.
        expected: usize,
        /// Length received.
        got: usize,
    },
}

//! Outputs of a run: the per-epoch solution files and the JSON summary.
//!
//! A run writes into a directory:
//! - `solution.nav` — KF-GINS navigation-result layout, `week sow lat lon h vN vE vD roll pitch
//!   yaw` (deg, deg, m, m/s, deg), space separated, no header;
//! - `solution_std.txt` — KF-GINS `_STD` layout, `sow` then the 1σ of every error state (PVA
//!   first: m, m/s, deg; then the other blocks in their output units, e.g. deg/h, mGal, ppm);
//! - `solution.csv` — a header naming every column with its unit, then everything above plus
//!   the nominal values of the non-PVA blocks and the static-detector flag;
//! - a JSON summary ([`write_summary_json`]).
//!
//! [`SolutionWriter::write`] is called at every IMU epoch: each record is formatted straight
//! into its file's buffer (256 KiB, written out when full, at `finish` and on drop) by an
//! integer-based fixed-point formatter ([`mod@format`]: eight digits at a time, one formatter
//! per run of columns chosen when the writer is created), so there is no heap allocation per
//! record and memory stays flat whatever the run length.

pub mod columns;
pub mod format;
pub mod inputs;
pub mod staging;
pub mod summary;
pub mod writer;

#[cfg(test)]
mod tests;

pub use columns::{BlockColumns, OutputUnit, StateColumns, PVA_BLOCK_NAMES};
pub use inputs::{InputHashing, InputRecord};
pub use staging::{InputFile, OutputStage, LOCK_FILE_NAME, RUN_OUTPUT_NAMES};
pub use summary::write_summary_json;
pub use writer::{
    OutputPaths, SolutionRecord, SolutionWriter, WriterOptions, CSV_FILE_NAME, IMU_ERR_FILE_NAME,
    NAV_FILE_NAME, STD_FILE_NAME,
};

use std::path::PathBuf;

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
        source: Box<crate::error::ScenarioError>,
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

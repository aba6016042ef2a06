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
//! A run that writes nothing can keep its solution in memory instead ([`SolutionWriter::in_memory`]:
//! the CSV's columns as a [`SolutionTable`], the other files not formatted).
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
pub mod table;
pub mod writer;

#[cfg(test)]
mod tests;

/// Errors of the output writers (defined in [`crate::error`] beside the [`ScenarioError`](crate::ScenarioError)
/// that one of them wraps).
pub use crate::error::OutputError;
pub use columns::{BlockColumns, OutputUnit, StateColumns, PVA_BLOCK_NAMES};
pub use inputs::{InputHashing, InputRecord};
pub use staging::{InputFile, OutputStage, LOCK_FILE_NAME, RUN_OUTPUT_NAMES};
pub use summary::{run_end_beside, write_summary_json};
pub use table::SolutionTable;
pub use writer::{
    OutputPaths, SolutionRecord, SolutionWriter, WriterOptions, CSV_FILE_NAME, IMU_ERR_FILE_NAME,
    NAV_FILE_NAME, STD_FILE_NAME, SUMMARY_FILE_NAME,
};

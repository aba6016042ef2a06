//! # nav-formats
//!
//! The data file formats navfuse reads, without the scenario pipeline:
//!
//! - [`readers`]: IMU, GNSS, speed and reference readers for the KF-GINS, RTKLIB and generic
//!   text layouts, their source descriptions (`format:`, columns, units, axes), the time bases
//!   ([`readers::time_base`]) and the line reader with `file:line:field` errors;
//! - [`yaml`]: the one module that touches the YAML crate.
//!
//! `scenarios` re-exports both (`scenarios::readers`, `scenarios::yaml`).

pub mod readers;
pub mod yaml;

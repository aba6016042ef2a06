//! # study
//!
//! The paper's study ([`run_study`]): every solution of a study file with full GNSS and with
//! outages, the report (`study.md`) and the SVG figures (plotters). Library users who only run a
//! filter do not compile plotters: `scenarios` does not depend on this crate (the `navfuse` CLI
//! does).

pub mod study;

pub use study::*;

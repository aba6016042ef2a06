//! # scenarios
//!
//! Scenario files, the run pipeline, outputs and evaluation for navfuse:
//!
//! - [`schema`]: what a YAML scenario holds; [`load`]: parsing and validation;
//! - [`readers`] and [`yaml`] (re-exported from the `nav-formats` crate): KF-GINS, RTKLIB and
//!   generic text readers, time bases, YAML access; [`kfgins_config`]: KF-GINS YAML
//!   configurations as they are, and [`import`] to convert them into scenarios;
//! - [`run`](mod@run): the pipeline from the readers through the filter to the outputs; [`streams`]:
//!   the GNSS and speed files streamed to the measurement plug-ins;
//! - [`output`]: solution files and the summary; [`evaluation`]: accuracy against a reference.
//!
//! The simulator (crate `simulator`) and the study with its plots (crate `study`) build on this
//! crate; it depends on neither, so running a filter compiles neither plotters nor the simulator.

pub mod adaptive_bounds;
pub mod adaptive_noise;
pub mod batch;
pub mod error;
pub mod evaluation;
pub mod gnss_scatter;
pub mod import;
pub mod imu_gaps;
pub mod initialisation;
pub mod integrity;
pub mod job_array;
pub mod kfgins_config;
pub mod load;
pub mod named_sources;
pub mod outages;
pub mod output;
pub mod pipeline;
pub mod run;
pub use pipeline::{plausibility, smoothing};
pub mod schema;
pub mod static_gate;
pub mod streams;

pub use nav_formats::{readers, yaml};

pub use error::ScenarioError;
pub use load::{load_scenario, parse_scenario, LoadedScenario};
pub use run::{run, run_observed, RunObservers, RunOptions, RunSummary};
pub use schema::Scenario;

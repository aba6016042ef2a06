//! # navfuse
//!
//! A GNSS/INS estimation framework: a generic error-state Kalman filter core with pluggable
//! measurement models, used to build a loosely coupled GNSS/INS filter for land vehicles.
//! This facade re-exports the workspace crates:
//!
//! - [`core`] (`estimator-core`): state layout, process/measurement traits, the filter;
//! - [`ins`] (`ins-models`): WGS84, rotations, mechanization, the INS process model;
//! - [`measurements`]: GNSS position/velocity and the constraint plug-ins;
//! - [`scenarios`]: scenario files, readers, the run pipeline, outputs, evaluation.
//!
//! ```no_run
//! let loaded = navfuse::scenarios::load_scenario(std::path::Path::new("scenarios/kingston/default.yaml")).unwrap();
//! let summary = navfuse::scenarios::run(&loaded, Default::default()).unwrap();
//! println!("{:?}", summary.navfuse.map(|m| m.horizontal_rmse_m));
//! ```

extern crate self as navfuse;

pub mod cli;

pub use estimator_core as core;
pub use ins_models as ins;
pub use measurements;
pub use scenarios;

/// Names of the measurement plug-ins built into navfuse. Referencing this from a binary also
/// makes sure the `measurements` crate — and with it every typetag registration — is linked.
pub fn builtin_measurements() -> &'static [&'static str] {
    measurements::BUILTIN
}

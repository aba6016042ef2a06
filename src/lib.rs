//! # navfuse
//!
//! A GNSS/INS estimation framework: a generic error-state Kalman filter core with pluggable
//! measurement models, used to build a loosely coupled GNSS/INS filter for land vehicles.
//! This facade re-exports the workspace crates:
//!
//! - [`core`] (`estimator-core`): state layout, process/measurement traits, the filter;
//! - [`ins`] (`ins-models`): WGS84, rotations, mechanization, the INS process model;
//! - [`measurements`]: GNSS position/velocity and the constraint plug-ins;
//! - [`scenarios`]: scenario files, the run pipeline, outputs, evaluation (with the readers of
//!   `nav-formats` re-exported as `scenarios::readers`);
//! - [`simulator`]: simulated drives with truth; [`study`]: the paper's study with its figures.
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
pub use simulator;
pub use study;

pub use measurements::register_measurement;
pub use measurements::testing;

/// The measurement plug-ins linked into this program, sorted by name: the built-ins and those
/// of every user crate the binary links (`use my_plugins as _;`), each with its example YAML.
pub fn registered_measurements() -> Vec<&'static measurements::registry::Registration> {
    measurements::registry::registered()
}

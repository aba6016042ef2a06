//! Sensor data shared by the measurement plug-ins.
//!
//! The time-ordered series and its cursor are the core's ([`estimator_core::series`]),
//! re-exported here so that plug-in code keeps naming them `measurements::Series` …; the
//! [`Timed`] impls of the INS sample types live with those types (`ins_models::types`).

use ins_models::{GnssFix, SpeedSample};

pub use estimator_core::series::{SampleStream, Series, SeriesCursor, SeriesError, Timed};

/// The data of a scenario that measurements attach to.
#[derive(Debug, Clone, Default)]
pub struct SensorData {
    /// GNSS fixes in time order (outages already removed).
    pub gnss: Series<GnssFix>,
    /// Vehicle speeds in time order.
    pub speed: Series<SpeedSample>,
    /// The scenario's named sources (`data.sources`), asked for by name and type.
    pub sources: crate::sources::NamedSources,
}

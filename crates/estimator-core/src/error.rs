//! Errors of the filter, each naming the epoch and, where it applies, the state block or the
//! measurement.

use crate::{MeasurementError, ProcessError};

/// An error raised while filtering.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// A covariance diagonal entry is non-finite or not positive.
    #[error("covariance of state block '{block}' (component {component}) is {value:e} at t = {epoch_s:.3} s: the covariance is not positive definite")]
    Covariance {
        /// Epoch (s).
        epoch_s: f64,
        /// Name of the state block.
        block: String,
        /// Component inside the block.
        component: usize,
        /// The offending diagonal value.
        value: f64,
    },
    /// A non-finite value in the nominal state.
    #[error("state block '{block}' is not finite at t = {epoch_s:.3} s")]
    NonFiniteState {
        /// Epoch (s).
        epoch_s: f64,
        /// Name of the state block.
        block: String,
    },
    /// The innovation covariance of a measurement is not positive definite.
    #[error(
        "innovation covariance of measurement '{measurement}' is not positive definite at t = {epoch_s:.3} s"
    )]
    InnovationCovariance {
        /// Epoch (s).
        epoch_s: f64,
        /// Measurement name.
        measurement: String,
    },
    /// A non-finite residual, Jacobian or noise from a measurement.
    #[error("measurement '{measurement}' produced a non-finite {what} at t = {epoch_s:.3} s")]
    NonFiniteMeasurement {
        /// Epoch (s).
        epoch_s: f64,
        /// Measurement name.
        measurement: String,
        /// "residual", "Jacobian" or "noise".
        what: &'static str,
    },
    /// A measurement model failed.
    #[error("measurement '{measurement}' at t = {epoch_s:.3} s: {source}")]
    Measurement {
        /// Epoch (s).
        epoch_s: f64,
        /// Measurement name.
        measurement: String,
        /// The cause.
        source: MeasurementError,
    },
    /// The process model failed.
    #[error("propagation at t = {epoch_s:.3} s: {source}")]
    Process {
        /// Epoch (s).
        epoch_s: f64,
        /// The cause.
        source: ProcessError,
    },
    /// Time went backwards or did not advance.
    #[error("input at t = {input_s:.6} s does not follow the filter time {filter_s:.6} s")]
    NonMonotonicTime {
        /// Filter time (s).
        filter_s: f64,
        /// Input end time (s).
        input_s: f64,
    },
    /// A block could not be added or removed at run time (the filter is unchanged).
    #[error("state block '{block}' at t = {epoch_s:.3} s: {reason}")]
    StateBlock {
        /// Epoch (s).
        epoch_s: f64,
        /// Name of the block (or the stale handle).
        block: String,
        /// Why.
        reason: String,
    },
    /// Wrong matrix sizes at construction.
    #[error("{0}")]
    Dimension(String),
}

//! # estimator-core
//!
//! A generic error-state Kalman filter that knows nothing about navigation:
//!
//! - [`StateLayout`]: named error-state blocks with their offsets, built at run time;
//! - [`ErrorState`]: the nominal state and its retraction x ⊕ δx (the one convention of the
//!   framework, see [`state`]);
//! - [`ProcessModel`]: propagation of the nominal state, Φ and Q per interval; [`TimeSpan`],
//!   the ready input of a model driven by time alone;
//! - [`Measurement`]: a measurement plug-in (touched blocks, residual, sparse H, R, gating);
//! - [`FilterObserver`]: read-only views of every propagation (Φ, Q, x⁻, P⁻), update (ν, S,
//!   H, R, gate, δx, P⁺) and step, for smoothers, adaptive noise and tests ([`observer`]);
//! - dynamic state blocks: [`Filter::add_block`] (independent, a stochastic clone, or a given
//!   cross-covariance) and [`Filter::remove_block`] (marginalisation) during a run, with stable
//!   handles and a declared [`BlockProcess`];
//! - [`Filter`]: the driver (interval splitting at measurement epochs, predict, update with a
//!   Cholesky solve and the Joseph form, χ² gating, injection and reset, health checks);
//! - [`Series`] and [`SeriesCursor`]: time-ordered data (in memory or streamed) and the cursor
//!   that walks it in step with the filter ([`series`]);
//! - [`testing`]: numerical Jacobian checks usable on any measurement.
//!
//! ```
//! use estimator_core::{chi2, StateLayout};
//! let mut layout = StateLayout::new();
//! layout.add("pos", 3).unwrap();
//! assert_eq!(layout.dim(), 3);
//! assert!((chi2::quantile(0.95, 3) - 7.8147).abs() < 1e-4);
//! ```

// Dense kernels index several matrices with the same loop variable; iterators would hide the
// equations.
#![allow(clippy::needless_range_loop)]

pub mod chi2;
pub mod ekf;
mod error;
pub mod filter;
pub mod layout;
pub mod linalg;
pub mod measurement;
pub mod observer;
pub mod process;
pub mod reacquire;
pub mod series;
mod sparse_predict;
pub mod state;
pub mod testing;
pub mod time_span;

pub use ekf::Covariance;
pub use error::FilterError;
pub use filter::{
    BlockCovariance, Filter, FilterOptions, GateReset, MeasurementStats, NewBlock, RunTimeBlock, UpdateRecord,
};
pub use layout::{Block, BlockId, LayoutError, StateLayout};
pub use measurement::{Gate, Innovation, Linearization, Measurement, MeasurementError, UpdateOutcome};
pub use observer::{FilterObserver, LayoutChange, LayoutChangeKind};
pub use process::{BlockProcess, Discretisation, IntervalInput, ProcessError, ProcessModel, Transition};
pub use series::{SampleStream, Series, SeriesCursor, SeriesError, Timed};
pub use state::{BlockValue, ErrorState};
pub use time_span::TimeSpan;

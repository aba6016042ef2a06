//! Evaluation against a reference trajectory (SPEC §6).
//!
//! - [`Evaluator`]: the solution streams in epoch by epoch (it is never stored); every
//!   reference epoch inside the solution span is scored by interpolating the solution to it.
//! - [`evaluate_gnss`]: GNSS alone, the reference interpolated to each GNSS epoch
//!   ([`reference_at`], the one reference interpolator, also used by the outage scores and
//!   the initialisation from the reference); [`evaluate_gnss_at_imu`] first removes the
//!   antenna lever arm ([`gnss_alone`]).
//! - [`Metrics`]: RMSE per axis N/E/D, horizontal, vertical and 3-D, maxima, velocity and
//!   attitude RMSE, share of the epochs inside ±3σ; errors are solution − reference in NED
//!   metres at the reference point.
//! - [`comparison_table`]: a text table of several named [`Metrics`].
//! - [`read_nav_solution`], [`read_nav_std`], [`evaluate_nav`]: `navfuse eval` on files in the
//!   KF-GINS `.nav` / `_STD` layouts; [`check_coverage`]: the solution must not be empty, must
//!   overlap the reference and must not stop early (else `eval` fails).

pub mod coverage;
mod evaluator;
pub mod gnss_alone;
mod metrics;
mod nav_file;
mod reference;
mod table;

#[cfg(test)]
mod tests;

pub(crate) use coverage::sow;
pub use coverage::{check_coverage, check_scored, CoverageError};
pub use evaluator::{evaluate_gnss, Evaluator, DEFAULT_MAX_SOLUTION_GAP_S, MAX_REFERENCE_GAP_S};
pub use gnss_alone::{evaluate_gnss_at_imu, AttitudeTrack, GnssLeverArms};
pub use metrics::{Metrics, Ned, Rpy, Within3Sigma};
pub use nav_file::{evaluate_nav, read_nav_solution, read_nav_std, NavEpoch, NavFileError, NavStdEpoch};
pub use reference::reference_at;
pub use table::comparison_table;

//! # ins-models
//!
//! Navigation models for the navfuse framework: the WGS84 Earth model ([`earth`]), rotation
//! utilities ([`rotation`]), the strapdown mechanization ([`mechanization`]) and the shared
//! navigation data types ([`types`]), the unit factors ([`units`]).

pub mod adaptive_q;
pub mod alignment;
pub mod earth;
pub mod in_motion_alignment;
pub mod kinematics;
pub mod mechanization;
pub mod process;
pub mod rng;
pub mod rotation;
pub mod state;
pub mod static_detector;
pub mod types;
pub mod units;

pub use types::{Geodetic, GnssFix, ImuIncrement, Pva, ReferencePoint, SpeedSample};

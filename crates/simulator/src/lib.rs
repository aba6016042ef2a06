//! # simulator
//!
//! Simulated drives with truth for navfuse ([`simulate()`]): a trajectory of segments, IMU and
//! GNSS error models, vibration, the files in the KF-GINS layouts, the truth and a ready
//! scenario (and a KF-GINS configuration). Library users who only run a filter do not compile
//! it: `scenarios` does not depend on this crate (the `navfuse` CLI does).

pub mod simulate;

pub use simulate::*;

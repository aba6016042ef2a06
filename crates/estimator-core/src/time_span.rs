//! [`TimeSpan`]: the ready-made [`IntervalInput`] of a process model driven by time alone (a
//! constant-velocity target, a random walk, a clock model), which has no sensor sample to
//! integrate between epochs.

use crate::process::IntervalInput;

/// The time interval t0 → t1 (s) of one propagation; it splits at any instant inside.
///
/// ```
/// use estimator_core::{IntervalInput, TimeSpan};
/// let span = TimeSpan::new(0.0, 1.0);
/// let (a, b) = span.split_at(0.25);
/// assert_eq!((a.start_time(), a.end_time()), (0.0, 0.25));
/// assert_eq!((b.start_time(), b.end_time()), (0.25, 1.0));
/// assert_eq!(b.dt_s(), 0.75);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeSpan {
    /// Start of the interval (s).
    pub t0_s: f64,
    /// End of the interval (s).
    pub t1_s: f64,
}

impl TimeSpan {
    /// The interval `t0_s` → `t1_s` (s).
    pub fn new(t0_s: f64, t1_s: f64) -> Self {
        Self { t0_s, t1_s }
    }

    /// Its length t1 − t0 (s); a process model refuses a non-positive one.
    pub fn dt_s(&self) -> f64 {
        self.t1_s - self.t0_s
    }
}

impl IntervalInput for TimeSpan {
    fn end_time(&self) -> f64 {
        self.t1_s
    }
    fn start_time(&self) -> f64 {
        self.t0_s
    }
    fn split_at(&self, t_s: f64) -> (Self, Self) {
        (Self::new(self.t0_s, t_s), Self::new(t_s, self.t1_s))
    }
}

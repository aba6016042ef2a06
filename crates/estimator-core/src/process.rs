//! The [`ProcessModel`] trait: propagation of the nominal state and of the error covariance.

use nalgebra::DMatrix;

/// The linearised transition of one propagation interval, written by the process model into
/// buffers allocated once.
#[derive(Debug, Clone)]
pub struct Transition {
    /// State transition matrix Φ ≈ I + F·dt (paper eq. 6), n × n.
    pub phi: DMatrix<f64>,
    /// Process noise accumulated over the interval, Q = G Q_c Gᵀ dt, n × n. The filter applies
    /// the trapezoid rule (paper eq. 7), Q_d = ½(Φ Q Φᵀ + Q), as
    /// P ← Φ (P + ½Q) Φᵀ + ½Q, which is algebraically the same and costs one product.
    pub q: DMatrix<f64>,
    /// Interval length (s).
    pub dt_s: f64,
}

impl Transition {
    /// Buffers for an n-dimensional error state (Φ = I, Q = 0).
    pub fn new(n: usize) -> Self {
        Self { phi: DMatrix::identity(n, n), q: DMatrix::zeros(n, n), dt_s: 0.0 }
    }
}

/// Error raised by a process model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProcessError {
    /// Invalid input (non-positive interval, non-finite sample, …).
    #[error("{0}")]
    Input(String),
}

/// An input that covers a time interval and can be split inside it (an IMU increment).
pub trait IntervalInput: Copy {
    /// End of the interval (s).
    fn end_time(&self) -> f64;
    /// Start of the interval (s).
    fn start_time(&self) -> f64;
    /// Splits the interval at `t_s` (start < t_s < end) into two consecutive parts.
    fn split_at(&self, t_s: f64) -> (Self, Self);
}

/// A process model over the nominal state `S`.
pub trait ProcessModel<S> {
    /// The input of one propagation interval (an IMU increment).
    type Input: IntervalInput;

    /// Propagates the nominal state over the input's interval and writes Φ and Q of the error
    /// state for that interval into `out` (which the filter allocated for the layout).
    fn propagate(&mut self, x: &mut S, input: &Self::Input, out: &mut Transition)
        -> Result<(), ProcessError>;
}

//! The [`ProcessModel`] trait: propagation of the nominal state and of the error covariance.

use nalgebra::DMatrix;

/// The linearised transition of one propagation interval, written by the process model into
/// buffers allocated once.
#[derive(Debug, Clone)]
pub struct Transition {
    /// State transition matrix Φ ≈ I + F·dt (paper eq. 6), n × n.
    pub phi: DMatrix<f64>,
    /// Process noise of the interval, n × n, read as [`Self::discretisation`] says.
    pub q: DMatrix<f64>,
    /// Interval length (s).
    pub dt_s: f64,
    /// What `q` is, and so how the filter propagates P with it.
    pub discretisation: Discretisation,
}

/// How the process noise of a [`Transition`] is discretised, declared by the process model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Discretisation {
    /// `q` is the continuous-time noise accumulated over the interval, Q = G Q_c Gᵀ dt; the
    /// filter applies the trapezoid rule (paper eq. 7), Q_d = ½(Φ Q Φᵀ + Q), as
    /// P ← Φ (P + ½Q) Φᵀ + ½Q, which is algebraically the same and costs one product.
    #[default]
    ContinuousAccumulated,
    /// `q` is already the discrete-time noise Q_d of the interval (e.g. the textbook
    /// Q_d = ∫ Φ(τ) G Q_c Gᵀ Φ(τ)ᵀ dτ of a constant-velocity model, Bar-Shalom et al. 2001
    /// §6.2); the filter applies P ← Φ P Φᵀ + Q_d.
    Discrete,
}

impl Transition {
    /// Buffers for an n-dimensional error state (Φ = I, Q = 0, continuous-time Q).
    pub fn new(n: usize) -> Self {
        Self {
            phi: DMatrix::identity(n, n),
            q: DMatrix::zeros(n, n),
            dt_s: 0.0,
            discretisation: Discretisation::ContinuousAccumulated,
        }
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
    /// state for that interval into `out` (which the filter allocated for the layout), and
    /// `out.discretisation` if its Q is not the default continuous-time accumulated one.
    fn propagate(&mut self, x: &mut S, input: &Self::Input, out: &mut Transition)
        -> Result<(), ProcessError>;
}

/// How a state block evolves between epochs when its process is not the process model's own
/// business: a block added at run time ([`crate::Filter::add_block`]), or a plug-in owned
/// block of a process model that delegates it (the INS `ExtraProcess` is this type). The block
/// is uncoupled from the other blocks in Φ and Q; per component k over an interval dt:
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum BlockProcess {
    /// Constant (a stochastic clone, a calibration constant): Φ_kk = 1, Q_kk = 0.
    RandomConstant,
    /// Random walk with the given noise density (block units per √s): Φ_kk = 1,
    /// Q_kk = density² · dt.
    RandomWalk {
        /// Noise density (units/√s).
        density_per_sqrt_s: f64,
    },
    /// First-order Gauss–Markov with steady-state std σ and correlation time τ, to first order:
    /// Φ_kk = 1 − dt/τ, Q_kk = 2σ²/τ · dt; the nominal value decays by the same factor
    /// ([`BlockProcess::mean_factor`]), which the process model that owns the block applies.
    GaussMarkov {
        /// Steady-state 1σ (block units).
        std: f64,
        /// Correlation time (s).
        corr_time_s: f64,
    },
}

impl BlockProcess {
    /// Checks the parameters (finite, non-negative densities and σ, positive τ).
    pub fn validate(&self) -> Result<(), String> {
        match *self {
            BlockProcess::RandomConstant => Ok(()),
            BlockProcess::RandomWalk { density_per_sqrt_s }
                if density_per_sqrt_s.is_finite() && density_per_sqrt_s >= 0.0 =>
            {
                Ok(())
            }
            BlockProcess::GaussMarkov { std, corr_time_s }
                if std.is_finite() && std >= 0.0 && corr_time_s.is_finite() && corr_time_s > 0.0 =>
            {
                Ok(())
            }
            other => Err(format!("invalid process {other:?}")),
        }
    }

    /// The factor by which the expected value of each component changes over an interval of
    /// `dt_s`, E[x(t + dt) | x(t)] = f · x(t): 1 for a random constant and a random walk,
    /// 1 − dt/τ for a Gauss–Markov process (to first order, as its Φ_kk). The nominal value of
    /// a Gauss–Markov block must be propagated by it, x̂ ← f x̂, or the error x − x̂ gains the
    /// unmodelled mean (f − 1) x̂ at every interval (large when τ is short).
    ///
    /// ```
    /// use estimator_core::BlockProcess;
    /// assert_eq!(BlockProcess::RandomConstant.mean_factor(0.1), 1.0);
    /// let gm = BlockProcess::GaussMarkov { std: 1.0, corr_time_s: 10.0 };
    /// assert!((gm.mean_factor(0.1) - 0.99).abs() < 1e-15);
    /// ```
    #[inline]
    pub fn mean_factor(&self, dt_s: f64) -> f64 {
        match *self {
            BlockProcess::RandomConstant | BlockProcess::RandomWalk { .. } => 1.0,
            BlockProcess::GaussMarkov { corr_time_s, .. } => 1.0 - dt_s / corr_time_s,
        }
    }

    /// Writes Φ_kk and Q_kk of the components `range` for an interval of `dt_s` (the entries
    /// the process leaves alone — Φ_kk = 1, Q_kk = 0 of a random constant — are not written:
    /// the buffers hold them from [`Transition::new`]).
    #[inline]
    pub fn write(
        &self,
        phi: &mut DMatrix<f64>,
        q: &mut DMatrix<f64>,
        range: std::ops::Range<usize>,
        dt_s: f64,
    ) {
        for k in range {
            match *self {
                BlockProcess::RandomConstant => {}
                BlockProcess::RandomWalk { density_per_sqrt_s } => {
                    q[(k, k)] = density_per_sqrt_s * density_per_sqrt_s * dt_s
                }
                BlockProcess::GaussMarkov { std, corr_time_s } => {
                    phi[(k, k)] = self.mean_factor(dt_s);
                    q[(k, k)] = 2.0 * std * std / corr_time_s * dt_s;
                }
            }
        }
    }
}

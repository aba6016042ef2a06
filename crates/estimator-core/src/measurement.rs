//! The [`Measurement`] trait: one plug-in per measurement model.
//!
//! A measurement knows which state blocks it touches, predicts its value from the nominal state
//! and gives the innovation z − h(x̂), the Jacobian over the touched blocks only, its noise R
//! and its gating policy. The filter ([`crate::Filter`]) owns the update; adding a measurement
//! type never edits the filter.

use crate::{BlockId, StateLayout};
use nalgebra::{DMatrix, DMatrixView, DVector};

/// Innovation gating policy.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Gate {
    /// Every update is applied.
    #[default]
    None,
    /// Reject when the NIS exceeds the χ² quantile of this probability (e.g. 0.999) with the
    /// measurement's dimension as degrees of freedom.
    ChiSquare {
        /// Probability of the χ² quantile used as the threshold.
        probability: f64,
        /// After this many consecutive rejections that agree among themselves but not with
        /// the filter, the filter is taken to be wrong: the covariance of what the
        /// measurement observes is inflated and the update applied (a filter whose covariance
        /// became too small would otherwise lock its aiding out for good); see
        /// [`crate::reacquire`]. 0 = never.
        reacquire_after: u32,
    },
}

/// Buffers a measurement writes its linearisation into (allocated once, reused every epoch).
#[derive(Debug, Clone)]
pub struct Linearization {
    /// Residual (innovation) y = z − h(x̂), length m.
    pub residual: DVector<f64>,
    /// Jacobian ∂h/∂δx over the touched blocks, m × k (k = sum of the touched blocks' dims,
    /// columns in the order of [`Measurement::blocks`]).
    pub h: DMatrix<f64>,
    /// Measurement noise covariance R, m × m.
    pub r: DMatrix<f64>,
}

impl Linearization {
    /// Zeroed buffers for a measurement of dimension `m` over `k` state components.
    pub fn new(m: usize, k: usize) -> Self {
        Self { residual: DVector::zeros(m), h: DMatrix::zeros(m, k), r: DMatrix::zeros(m, m) }
    }

    /// Sets R = diag(σ²) from standard deviations.
    pub fn set_r_diagonal(&mut self, sigma: &[f64]) {
        self.r.fill(0.0);
        for (i, s) in sigma.iter().enumerate() {
            self.r[(i, i)] = s * s;
        }
    }
}

/// Error raised by a measurement model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeasurementError {
    /// The measurement needs a state block that the layout does not have.
    #[error(transparent)]
    Layout(#[from] crate::LayoutError),
    /// Invalid configuration (a message naming the parameter).
    #[error("{0}")]
    Config(String),
    /// Invalid input data at some epoch.
    #[error("{0}")]
    Data(String),
}

/// Outcome of one measurement update, reported back to the measurement and to the statistics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateOutcome {
    /// Epoch of the update (s).
    pub t_s: f64,
    /// Normalised innovation squared yᵀ S⁻¹ y.
    pub nis: f64,
    /// Degrees of freedom (measurement dimension).
    pub dof: usize,
    /// False when the gate rejected the update.
    pub accepted: bool,
}

/// The detail of one tested update, given to the measurement itself
/// ([`Measurement::innovation`]) before [`Measurement::finish`]: what an adaptive noise
/// estimate or a robust weight needs (H P⁻ Hᵀ = S − R).
#[derive(Debug, Clone, Copy)]
pub struct Innovation<'a> {
    /// The outcome (epoch, NIS, dof, accepted).
    pub outcome: UpdateOutcome,
    /// Innovation ν = z − h(x̂⁻).
    pub residual: &'a DVector<f64>,
    /// S = H P⁻ Hᵀ + R (m × m) of the update tested (after the inflation of a re-acquisition).
    pub s: DMatrixView<'a, f64>,
    /// H over the touched blocks (m × k).
    pub h: &'a DMatrix<f64>,
    /// R (m × m).
    pub r: &'a DMatrix<f64>,
    /// The state index of each column of H.
    pub columns: &'a [usize],
}

/// A measurement model plug-in over the nominal state type `S`.
///
/// Life cycle: [`bind`](Self::bind) to resolve block handles (again after a layout change); then, at every filter epoch
/// (each IMU epoch and each split time), [`prepare`](Self::prepare) decides whether there is
/// something to apply and stages it, [`linearize`](Self::linearize) (a pure function of the
/// staged datum and the state) fills the residual, H and R, and [`finish`](Self::finish) is told
/// the outcome. Data-driven measurements report [`next_time`](Self::next_time) so that the
/// filter splits the IMU interval at their epochs.
pub trait Measurement<S>: Send {
    /// Name used in statistics and messages (e.g. `"gnss_position"`).
    fn name(&self) -> &str;

    /// Measurement dimension m.
    fn dim(&self) -> usize;

    /// Resolves the state blocks this measurement touches in `layout`. Called when the
    /// measurement is added and again after every run-time change of the layout
    /// ([`crate::Filter::add_block`], [`crate::Filter::remove_block`]), so it must be
    /// idempotent; a measurement may then start or stop using a block that appeared or
    /// vanished (the filter resizes its buffers when [`blocks`](Self::blocks) changes size).
    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError>;

    /// The touched blocks, in the column order of H. Valid after [`bind`](Self::bind).
    fn blocks(&self) -> &[BlockId];

    /// Gating policy. Read again before every update: a measurement may change it between
    /// updates (the threshold is recomputed only when it changed).
    fn gate(&self) -> Gate {
        Gate::None
    }

    /// Absolute bound on every residual component (the measurement's units): an update with a
    /// larger one is rejected whatever the χ² gate says (a gate scaled by a large covariance
    /// lets a 25 m spike through). None: no bound. Read again before every update.
    fn max_residual(&self) -> Option<f64> {
        None
    }

    /// Time of the next datum this measurement will use, if it is data-driven.
    fn next_time(&self) -> Option<f64> {
        None
    }

    /// Decides whether there is something to apply at `t_s` and stages it (data older than
    /// `t_s − tol_s` is dropped; a datum within `tol_s` of `t_s` is applied at `t_s`).
    fn prepare(&mut self, t_s: f64, tol_s: f64, x: &S) -> bool;

    /// Linearises the staged measurement at `x`: residual z − h(x), H over
    /// [`blocks`](Self::blocks), R.
    fn linearize(&self, x: &S, lin: &mut Linearization) -> Result<(), MeasurementError>;

    /// True when the measurement rewrites its R after the gate and before the update
    /// ([`reweight`](Self::reweight)). Read again before every update; false (the default)
    /// costs nothing.
    fn reweights(&self) -> bool {
        false
    }

    /// Called only when [`reweights`](Self::reweights) is true and the gate (and the residual
    /// bound) accepted the update, before it is applied: `residual` is ν, `s` the S = H P⁻ Hᵀ + R
    /// the gate tested, `r` the R it was tested with, which the measurement may rewrite (a robust
    /// down-weighting, an adaptive R of this epoch); the update then applies the rewritten R
    /// without a second gate. The rewritten R must stay symmetric positive definite. Reject
    /// first, then reweight: a datum the gate refused never comes here.
    fn reweight(&mut self, _residual: &DVector<f64>, _s: DMatrixView<'_, f64>, _r: &mut DMatrix<f64>) {}

    /// Called only when [`reweights`](Self::reweights) is true, after
    /// [`linearize`](Self::linearize) and before the gate: factors fᵢ > 0, one per component,
    /// by which the filter rescales the covariance of what this measurement observes,
    /// H P Hᵀ ← F^½ H P Hᵀ F^½ (F = diag(fᵢ)), keeping the rest of the state's distribution
    /// given it (see [`Covariance::rescale_observed`](crate::ekf::Covariance::rescale_observed):
    /// P stays positive semi-definite). For a measurement whose R was found to have been
    /// mis-scaled at the updates that built P (an adaptive R): their information in P was
    /// mis-scaled by as much. None (the default): nothing. Observers see it as an
    /// [`on_inflation`](crate::FilterObserver::on_inflation).
    fn observed_covariance_scale(&mut self) -> Option<Vec<f64>> {
        None
    }

    /// Called after each tested update, before [`finish`](Self::finish), with the innovation,
    /// S, H and R (e.g. for an adaptive R or a robust weight).
    fn innovation(&mut self, _detail: &Innovation<'_>) {}

    /// Called after the update with its outcome.
    fn finish(&mut self, _outcome: &UpdateOutcome) {}

    /// What the plug-in has to say at the end of a run (e.g. the adapted noise scale, counts of
    /// its own decisions), collected into the run summary under its name. None: nothing.
    fn report(&self) -> Option<serde_json::Value> {
        None
    }
}

/// Sum of the dimensions of the touched blocks.
pub fn touched_dim(layout: &StateLayout, blocks: &[BlockId]) -> usize {
    blocks.iter().map(|b| layout.block(*b).dim).sum()
}

//! The observer seam: read-only views of every propagation, update and step of a
//! [`Filter`](crate::Filter), for smoothers, adaptive noise, consistency tests, loggers and
//! writers that must not edit the filter.
//!
//! A [`FilterObserver`] is attached with [`Filter::add_observer`](crate::Filter::add_observer)
//! and is called, in this order within a step:
//!
//! 1. [`on_propagate`](FilterObserver::on_propagate) after each propagation interval t0 → t1
//!    (an input is split at the epochs of data-driven measurements): the interval's Φ and Q and
//!    how Q is discretised ([`Transition`]), the propagated nominal state x⁻ and, when the
//!    covariance was propagated in this interval, P⁻;
//! 2. [`on_deferred_prediction`](FilterObserver::on_deferred_prediction) when an accumulated
//!    covariance propagation is applied (only with `FilterOptions::covariance_every` > 1);
//! 3. [`on_update`](FilterObserver::on_update) after each tested measurement update: the
//!    innovation ν = z − h(x̂), S = H P⁻ Hᵀ + R, H over the touched blocks with the state index
//!    of each column, R, the gate decision, the correction δx and P⁺;
//! 4. [`on_inflation`](FilterObserver::on_inflation) when something outside the process model
//!    adds variance to P ([`Filter::inflate_diagonal`](crate::Filter::inflate_diagonal));
//! 5. [`on_step_end`](FilterObserver::on_step_end) at the end of each
//!    [`Filter::step`](crate::Filter::step).
//!
//! Between steps, [`on_reset`](FilterObserver::on_reset) reports components re-anchored by
//! [`Filter::reset_components`](crate::Filter::reset_components) (their rows and columns of P
//! zeroed, a new variance set): for a smoother this is a transition δx ← J δx + w with J the
//! identity with those diagonal entries zeroed and w of the new variances.
//!
//! Between steps, [`on_layout_change`](FilterObserver::on_layout_change) reports a block added
//! or removed at run time ([`Filter::add_block`](crate::Filter::add_block),
//! [`Filter::remove_block`](crate::Filter::remove_block)): the views of later calls are over
//! the new layout.
//!
//! Every method has a no-op default. The views borrow the filter's buffers, which are
//! rewritten at the next call: an observer copies what it keeps. Without an observer the filter
//! builds none of these views (one emptiness test per interval and per update), so its
//! arithmetic and its cost are those of a filter without the seam.
//!
//! For a Rauch–Tung–Striebel smoother: the products of the Φ of the intervals between two
//! measurement epochs and the Q accumulated over them follow from the `on_propagate` views; P⁻
//! and P⁺ at the epochs from `on_propagate` and `on_update`; the nominal states from the same
//! views, differenced with [`ErrorState::difference`](crate::ErrorState::difference).

use crate::{Block, BlockId, StateLayout, Transition};
use nalgebra::{DMatrix, DMatrixView, DVector};
use std::any::Any;

/// One propagation interval t0 → t1 ([`FilterObserver::on_propagate`]).
#[derive(Debug, Clone, Copy)]
pub struct Propagation<'a, S> {
    /// The state layout.
    pub layout: &'a StateLayout,
    /// Start of the interval (s).
    pub t0_s: f64,
    /// End of the interval (s).
    pub t1_s: f64,
    /// Φ, Q, the interval length and the discretisation of Q of this interval, as the process
    /// model wrote them (the filter applies them to P by [`crate::Covariance::predict`]).
    pub transition: &'a Transition,
    /// The nominal state x⁻ propagated to t1.
    pub state: &'a S,
    /// P⁻ at t1 (after this interval's prediction), or `None` when the covariance propagation
    /// of the interval is deferred (`FilterOptions::covariance_every` > 1; it is applied later
    /// and reported by [`FilterObserver::on_deferred_prediction`]).
    pub covariance: Option<&'a DMatrix<f64>>,
}

/// A deferred covariance propagation being applied ([`FilterObserver::on_deferred_prediction`]).
#[derive(Debug, Clone, Copy)]
pub struct DeferredPrediction<'a> {
    /// Time of the filter when it is applied (s).
    pub t_s: f64,
    /// The accumulated transition applied: Φ_acc = I + Σ(Φ_k − I), Q_acc = Σ Q_k.
    pub transition: &'a Transition,
    /// Number of intervals accumulated.
    pub intervals: u32,
    /// P after the prediction.
    pub covariance: &'a DMatrix<f64>,
}

/// The gate's decision on one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateDecision {
    /// NIS νᵀ S⁻¹ ν of the S reported with it.
    pub nis: f64,
    /// The NIS threshold of the gate at this update (∞: no gate; −∞: the residual exceeded the
    /// measurement's absolute bound).
    pub threshold: f64,
    /// Whether a residual component exceeded [`crate::Measurement::max_residual`].
    pub over_bound: bool,
    /// Whether the update was applied by a re-acquisition (see [`crate::reacquire`]) after the
    /// gate had rejected it; P⁻ was then inflated first ([`Update::inflation`]) and S, NIS and
    /// δx are those of the update applied with the inflated P⁻.
    pub reacquired: bool,
    /// Whether the update was applied.
    pub accepted: bool,
}

/// One tested measurement update ([`FilterObserver::on_update`]).
#[derive(Debug, Clone, Copy)]
pub struct Update<'a, S> {
    /// The state layout.
    pub layout: &'a StateLayout,
    /// Epoch (s).
    pub t_s: f64,
    /// Index of the measurement in the filter (the order of `add_measurement`).
    pub index: usize,
    /// Measurement name.
    pub name: &'a str,
    /// The touched blocks, in the column order of H.
    pub blocks: &'a [BlockId],
    /// The state index of each column of H (the touched blocks' offsets expanded).
    pub columns: &'a [usize],
    /// Innovation ν = z − h(x̂⁻), length m.
    pub innovation: &'a DVector<f64>,
    /// Innovation covariance S = H P⁻ Hᵀ + R (m × m, symmetrised).
    pub s: DMatrixView<'a, f64>,
    /// H = ∂h/∂δx over the touched blocks (m × k).
    pub h: &'a DMatrix<f64>,
    /// Measurement noise R (m × m).
    pub r: &'a DMatrix<f64>,
    /// The gate's decision.
    pub gate: GateDecision,
    /// ΔP added over `columns` before a re-acquisition update (k × k), if any.
    pub inflation: Option<&'a DMatrix<f64>>,
    /// The correction δx injected (x⁺ = x⁻ ⊕ δx), when the update was applied.
    pub correction: Option<&'a DVector<f64>>,
    /// P⁺ (P⁻, unchanged, when the update was rejected).
    pub covariance: &'a DMatrix<f64>,
    /// The nominal state after the update (x⁺).
    pub state: &'a S,
}

/// Variance added to the diagonal of P from outside the process model
/// ([`FilterObserver::on_inflation`]).
#[derive(Debug, Clone, Copy)]
pub struct Inflation<'a> {
    /// Epoch (s).
    pub t_s: f64,
    /// The block inflated.
    pub block: BlockId,
    /// Offset of the block in the error state.
    pub offset: usize,
    /// Variance added to each component of the block (non-finite or non-positive entries were
    /// skipped). For the rescale of what a measurement observes
    /// ([`crate::Measurement::observed_covariance_scale`]): the change of the diagonal over the
    /// measurement's first block, negative where it shrank (the full change is in
    /// `covariance`).
    pub variance: &'a [f64],
    /// P after the inflation.
    pub covariance: &'a DMatrix<f64>,
}

/// Components re-anchored ([`FilterObserver::on_reset`]): P ← J P Jᵀ + V, with J the identity
/// with the components' diagonal entries zeroed and V their new variances on the diagonal.
#[derive(Debug, Clone, Copy)]
pub struct Reset<'a> {
    /// Filter time (s).
    pub t_s: f64,
    /// The components reset: (state index, new variance); only those applied (index inside
    /// the layout, finite non-negative variance).
    pub components: &'a [(usize, f64)],
    /// P after the reset.
    pub covariance: &'a DMatrix<f64>,
}

/// The end of one [`Filter::step`](crate::Filter::step) ([`FilterObserver::on_step_end`]).
#[derive(Debug, Clone, Copy)]
pub struct StepEnd<'a, S> {
    /// The state layout.
    pub layout: &'a StateLayout,
    /// End of the input interval (s).
    pub t_s: f64,
    /// The nominal state.
    pub state: &'a S,
    /// P (lagging by the pending intervals when `covariance_pending`).
    pub covariance: &'a DMatrix<f64>,
    /// Whether a deferred covariance propagation is still pending (`covariance_every` > 1).
    pub covariance_pending: bool,
}

/// What a [`LayoutChange`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LayoutChangeKind {
    /// The block was added (at the end of the layout).
    Added,
    /// The block was removed (marginalised: its rows and columns of P deleted).
    Removed,
}

/// A block added or removed at run time ([`FilterObserver::on_layout_change`]).
#[derive(Debug, Clone, Copy)]
pub struct LayoutChange<'a, S> {
    /// Filter time (s).
    pub t_s: f64,
    /// Added or removed.
    pub kind: LayoutChangeKind,
    /// The block's handle (stale after a removal).
    pub id: BlockId,
    /// The block, with its offset in the layout that held it (the new layout for an addition,
    /// the old one for a removal).
    pub block: &'a Block,
    /// The layout after the change.
    pub layout: &'a StateLayout,
    /// P after the change (over `layout`).
    pub covariance: &'a DMatrix<f64>,
    /// The nominal state after the change.
    pub state: &'a S,
}

/// Sees what the filter does, without changing it. Every method defaults to a no-op.
///
/// The `Any` supertrait lets the owner get the concrete observer back from the filter
/// ([`Filter::observer`](crate::Filter::observer)).
pub trait FilterObserver<S>: Any {
    /// After each propagation interval.
    fn on_propagate(&mut self, _p: &Propagation<'_, S>) {}
    /// When a deferred (accumulated) covariance propagation is applied.
    fn on_deferred_prediction(&mut self, _d: &DeferredPrediction<'_>) {}
    /// After each tested measurement update, accepted or not.
    fn on_update(&mut self, _u: &Update<'_, S>) {}
    /// When variance is added to P from outside the process model.
    fn on_inflation(&mut self, _i: &Inflation<'_>) {}
    /// At the end of each step.
    fn on_step_end(&mut self, _e: &StepEnd<'_, S>) {}
    /// When state components are re-anchored (their cross-covariances cleared).
    fn on_reset(&mut self, _r: &Reset<'_>) {}
    /// When a block is added or removed at run time.
    fn on_layout_change(&mut self, _c: &LayoutChange<'_, S>) {}
}

/// Calls `f` on every observer (nothing when there is none).
#[inline]
pub(crate) fn notify<S: 'static>(
    observers: &mut [Box<dyn FilterObserver<S>>],
    mut f: impl FnMut(&mut dyn FilterObserver<S>),
) {
    for o in observers.iter_mut() {
        f(o.as_mut());
    }
}

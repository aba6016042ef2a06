//! The error-state convention owned by the core.
//!
//! The filter estimates an error state δx over the [`StateLayout`] such
//! that the true state is the nominal state *retracted* by δx:
//!
//! > x_true = x̂ ⊕ δx
//!
//! Each block defines its own ⊕ (for a navigation state: NED metres added to the geodetic
//! position through D_R⁻¹, velocity added, the attitude error φ applied on the left of the
//! attitude as C_b^n ← exp(φ×) C_b^n, biases added, …). Measurement Jacobians are
//! H = ∂h(x̂ ⊕ δx)/∂δx at δx = 0 and the process model's Φ propagates the same δx; the generic
//! Jacobian checks ([`crate::testing`]) differentiate through [`ErrorState::inject`] and so
//! enforce that one convention everywhere. Its inverse, x ⊖ y ([`ErrorState::difference`]),
//! is the δx with y ⊕ δx = x: the process-model check differences propagated states with it,
//! and a smoother differences smoothed and predicted nominal states with it. After each update the estimated δx is injected and
//! the error state is reset to zero (the reset Jacobian is taken as identity, which is exact to
//! first order).

use crate::{BlockId, StateLayout};

/// The nominal value of a block added at run time ([`ErrorState::add_block`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BlockValue<'a> {
    /// The given values, one per component (an additive block).
    Values(&'a [f64]),
    /// A copy of the nominal value of an existing block of the same dimension (a stochastic
    /// clone), whose retraction the new block then shares.
    CloneOf(BlockId),
}

/// A nominal state that the filter corrects with an error-state vector.
pub trait ErrorState {
    /// Applies x ← x ⊕ δx, with `dx` over the whole layout (length `layout.dim()`).
    fn inject(&mut self, layout: &StateLayout, dx: &[f64]);

    /// The inverse retraction: writes δx = `self` ⊖ `other` over the whole layout into `out`
    /// (length `layout.dim()`), such that `other` ⊕ δx = `self` (exactly where the retraction is
    /// invertible, e.g. an attitude error below π through the rotation log).
    fn difference(&self, layout: &StateLayout, other: &Self, out: &mut [f64]);

    /// Checks that every part of the nominal state is finite; on failure returns the name of
    /// the first offending block.
    fn check_finite(&self) -> Result<(), String>;

    /// Adds the nominal value of block `id`, just added to `layout` (the layout after the
    /// addition), for [`crate::Filter::add_block`]. On an error the filter adds nothing. The
    /// default refuses: a state supports run-time blocks only if it says how to hold them.
    fn add_block(&mut self, layout: &StateLayout, id: BlockId, value: BlockValue<'_>) -> Result<(), String> {
        let _ = value;
        Err(format!("this state cannot hold run-time blocks (adding '{}')", layout.block(id).name))
    }

    /// Drops the nominal value of block `id` (still in `layout`, the layout before the
    /// removal), for [`crate::Filter::remove_block`]. On an error the filter removes nothing.
    fn remove_block(&mut self, layout: &StateLayout, id: BlockId) -> Result<(), String> {
        Err(format!("this state cannot hold run-time blocks (removing '{}')", layout.block(id).name))
    }
}

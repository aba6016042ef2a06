//! State blocks added and removed during a run (OpenVINS-style augmentation and
//! marginalisation), for stochastic clones of delayed measurements, per-segment states and the
//! like.
//!
//! - **Addition** of a block c of dimension d to a state x with covariance P:
//!   P ← [[P, P_xc], [P_cx, P_cc]] with P_cc and P_cx given by [`BlockCovariance`]: independent
//!   (P_cc = diag σ², P_cx = 0), a stochastic clone of block b (P_cc = P_bb, P_cx = P_bx for
//!   every block x, so P_cb = P_bb; Mourikis & Roumeliotis 2007, eq. 15 with J = [0 … I … 0]),
//!   or given. The nominal value comes from the state ([`ErrorState::add_block`]).
//! - **Removal** marginalises the block: for a Gaussian, the marginal of the other components
//!   is their sub-vector and sub-matrix, so its rows and columns of P are deleted.
//! - **Process.** The process model keeps the transition of the blocks it was built for (the
//!   layout at [`Filter::new`], the *base* blocks, which stay first and cannot be removed). A
//!   run-time block declares its own [`BlockProcess`] (uncoupled: its rows and columns of Φ are
//!   those of the identity, except its own diagonal): a random constant or a random walk, whose
//!   nominal value stays put between epochs. A Gauss–Markov block is refused: its nominal value
//!   would have to decay ([`BlockProcess::mean_factor`]), and it lives in the state, which only
//!   the process model propagates. While run-time blocks exist, the filter
//!   composes the full transition Φ = blockdiag(Φ_base, Φ_run), Q = blockdiag(Q_base, Q_run)
//!   into buffers sized at the change; without them the process model's buffers are used as
//!   they are, so a fixed layout costs one emptiness test per interval.
//! - **Measurements** are bound again ([`Measurement::bind`]) after every change, so that they
//!   see the new layout (and may start or stop using a block); a block that a measurement
//!   uses cannot be removed (remove the measurement first, [`Filter::remove_measurement`]).
//! - **Handles** of the blocks that remain stay valid ([`crate::layout`]); the removed block's
//!   handle is stale and is refused with an error by every method that takes a handle here.
//!
//! All allocation happens at the change, none in the steps between two changes.

use super::{zero_transition, Filter, MeasurementStats};
use crate::observer::{notify, LayoutChange, LayoutChangeKind};
use crate::state::BlockValue;
use crate::{
    BlockId, BlockProcess, Covariance, ErrorState, FilterError, Linearization, Measurement, ProcessModel,
    StateLayout, Transition,
};
use nalgebra::DMatrix;

/// The initial covariance of a block added at run time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BlockCovariance<'a> {
    /// Uncorrelated with the rest: P_cc = diag(σ²), P_cx = 0 (σ > 0, one per component).
    Std(&'a [f64]),
    /// A stochastic clone of block b (same dimension): P_cc = P_bb, P_cx = P_bx for every x.
    CloneOf(BlockId),
    /// Given: P_cc (d × d, symmetric, positive diagonal) and P_cx (d × n over the layout before
    /// the addition). Checked: finite, symmetric P_cc, and every correlation |P_cx,ij| ≤
    /// √(P_cc,ii P_xx,jj) (a necessary condition of positive semi-definiteness).
    Given {
        /// P_cc, d × d.
        p_cc: &'a DMatrix<f64>,
        /// P_cx, d × n.
        p_cx: &'a DMatrix<f64>,
    },
}

/// A block to add at run time ([`Filter::add_block`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewBlock<'a> {
    /// Unique name.
    pub name: &'a str,
    /// Its nominal value (its dimension is that of the values or of the cloned block).
    pub value: BlockValue<'a>,
    /// Its initial covariance with itself and the other blocks.
    pub covariance: BlockCovariance<'a>,
    /// How it evolves.
    pub process: BlockProcess,
}

impl<'a> NewBlock<'a> {
    /// A stochastic clone of `source` (nominal value copied, P_cc = P_bb, P_cx = P_bx), constant
    /// in time.
    pub fn clone_of(name: &'a str, source: BlockId) -> Self {
        Self {
            name,
            value: BlockValue::CloneOf(source),
            covariance: BlockCovariance::CloneOf(source),
            process: BlockProcess::RandomConstant,
        }
    }

    /// An additive block with nominal `values`, uncorrelated initial 1σ `std` and `process`.
    pub fn independent(name: &'a str, values: &'a [f64], std: &'a [f64], process: BlockProcess) -> Self {
        Self { name, value: BlockValue::Values(values), covariance: BlockCovariance::Std(std), process }
    }
}

/// A block added at run time and its process.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunTimeBlock {
    /// Its handle.
    pub id: BlockId,
    /// How it evolves.
    pub process: BlockProcess,
}

/// P grown by a block of dimension `d`: [[P, P_cxᵀ], [P_cx, P_cc]].
fn grown(p: &DMatrix<f64>, p_cc: &DMatrix<f64>, p_cx: &DMatrix<f64>) -> DMatrix<f64> {
    let (n, d) = (p.nrows(), p_cc.nrows());
    let mut out = DMatrix::zeros(n + d, n + d);
    out.view_mut((0, 0), (n, n)).copy_from(p);
    out.view_mut((n, n), (d, d)).copy_from(p_cc);
    out.view_mut((n, 0), (d, n)).copy_from(p_cx);
    out.view_mut((0, n), (n, d)).copy_from(&p_cx.transpose());
    out
}

/// P without the rows and columns of `range` (the marginal of the other components).
fn marginalised(p: &DMatrix<f64>, range: std::ops::Range<usize>) -> DMatrix<f64> {
    let keep: Vec<usize> = (0..p.nrows()).filter(|i| !range.contains(i)).collect();
    DMatrix::from_fn(keep.len(), keep.len(), |r, c| p[(keep[r], keep[c])])
}

/// Copies the base transition (n0 × n0) into the top-left corner of `full` and writes the
/// run-time blocks' Φ and Q for the interval (the other entries of `full` never change from
/// the identity and zero they were created with).
pub(super) fn compose(
    full: &mut Transition,
    base: &Transition,
    layout: &StateLayout,
    blocks: &[RunTimeBlock],
) {
    let (n, n0) = (full.phi.nrows(), base.phi.nrows());
    for (dst, src) in [(&mut full.phi, &base.phi), (&mut full.q, &base.q)] {
        let (d, s) = (dst.as_mut_slice(), src.as_slice());
        for j in 0..n0 {
            d[j * n..j * n + n0].copy_from_slice(&s[j * n0..(j + 1) * n0]);
        }
    }
    full.dt_s = base.dt_s;
    full.discretisation = base.discretisation;
    for b in blocks {
        b.process.write(&mut full.phi, &mut full.q, layout.block(b.id).range(), base.dt_s);
    }
}

impl<S: ErrorState + 'static, P: ProcessModel<S>> Filter<S, P> {
    fn block_error(&self, block: &str, reason: impl Into<String>) -> FilterError {
        FilterError::StateBlock { epoch_s: self.time_s, block: block.to_string(), reason: reason.into() }
    }

    /// The blocks added at run time, in layout order.
    pub fn run_time_blocks(&self) -> &[RunTimeBlock] {
        &self.dynamic
    }

    /// Adds a block at run time (see the `filter::dynamic` module): the pending covariance propagation is
    /// applied first, the block is appended to the layout with its nominal value
    /// ([`ErrorState::add_block`]), its covariance and cross-covariances, and its process;
    /// every measurement is bound again and the observers are told. On an error nothing
    /// changes.
    pub fn add_block(&mut self, spec: NewBlock<'_>) -> Result<BlockId, FilterError> {
        self.flush_covariance();
        spec.process.validate().map_err(|e| self.block_error(spec.name, e))?;
        if matches!(spec.process, BlockProcess::GaussMarkov { .. }) {
            // Its nominal value would have to decay, x̂ ← (1 − dt/τ) x̂ (`BlockProcess::mean_factor`),
            // and the nominal lives in the state, which the filter does not propagate.
            return Err(self.block_error(
                spec.name,
                "a Gauss–Markov run-time block is not supported (its nominal value must decay with \
                 the process, which only the process model can do): declare it as a process-model \
                 block, or use a random walk",
            ));
        }
        let source_dim = |id: BlockId, what: &str| {
            self.layout
                .get(id)
                .map(|b| b.dim)
                .map_err(|e| self.block_error(spec.name, format!("{what}: {e}")))
        };
        let d = match spec.value {
            BlockValue::Values(v) => v.len(),
            BlockValue::CloneOf(id) => source_dim(id, "the block to clone")?,
        };
        let p = self.cov.matrix();
        let n = p.nrows();
        let (p_cc, p_cx) = match spec.covariance {
            BlockCovariance::Std(std) => {
                if std.len() != d || !std.iter().all(|s| s.is_finite() && *s > 0.0) {
                    return Err(self.block_error(
                        spec.name,
                        format!("needs {d} finite positive initial σ, got {std:?}"),
                    ));
                }
                (
                    DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(d, std.iter().map(|s| s * s))),
                    DMatrix::zeros(d, n),
                )
            }
            BlockCovariance::CloneOf(id) => {
                let r = self
                    .layout
                    .get(id)
                    .map_err(|e| self.block_error(spec.name, format!("the block to clone: {e}")))?
                    .range();
                if r.len() != d {
                    return Err(self.block_error(
                        spec.name,
                        format!("its value has {d} components, the cloned block {}", r.len()),
                    ));
                }
                (p.view((r.start, r.start), (d, d)).into_owned(), p.view((r.start, 0), (d, n)).into_owned())
            }
            BlockCovariance::Given { p_cc, p_cx } => {
                check_given(p, p_cc, p_cx, d).map_err(|e| self.block_error(spec.name, e))?;
                (p_cc.clone(), p_cx.clone())
            }
        };
        let p_new = grown(p, &p_cc, &p_cx);
        let mut layout = self.layout.clone();
        let id = layout.add(spec.name, d).map_err(|e| self.block_error(spec.name, e.to_string()))?;
        self.rebind(&layout)?;
        if let Err(e) = self.state.add_block(&layout, id, spec.value) {
            self.restore_bindings();
            return Err(self.block_error(spec.name, e));
        }
        self.dynamic.push(RunTimeBlock { id, process: spec.process });
        self.commit(layout, p_new)?;
        self.notify_layout(LayoutChangeKind::Added, id, self.layout.block(id).clone());
        Ok(id)
    }

    /// Removes a block added at run time by marginalising it (its rows and columns of P
    /// deleted, its nominal value dropped by [`ErrorState::remove_block`]); the blocks after
    /// it move down, their handles stay valid, `id` becomes stale. Refused (nothing changes)
    /// for a stale handle, a base block (of the process model) and a block that a measurement
    /// uses.
    pub fn remove_block(&mut self, id: BlockId) -> Result<(), FilterError> {
        self.flush_covariance();
        let block = match self.layout.get(id) {
            Ok(b) => b.clone(),
            Err(e) => return Err(self.block_error(&format!("#{}", id.index()), e.to_string())),
        };
        if !self.dynamic.iter().any(|b| b.id == id) {
            return Err(self.block_error(
                &block.name,
                "only blocks added at run time can be removed (this one belongs to the process model)",
            ));
        }
        if let Some(s) = self.slots.iter().find(|s| s.model.blocks().contains(&id)) {
            return Err(self.block_error(
                &block.name,
                format!("measurement '{}' uses it (remove the measurement first)", s.stats.name),
            ));
        }
        let mut layout = self.layout.clone();
        let removed = layout.remove(id).map_err(|e| self.block_error(&block.name, e.to_string()))?;
        let p_new = marginalised(self.cov.matrix(), removed.range());
        self.rebind(&layout)?;
        if let Err(e) = self.state.remove_block(&self.layout, id) {
            self.restore_bindings();
            return Err(self.block_error(&block.name, e));
        }
        self.dynamic.retain(|b| b.id != id);
        self.commit(layout, p_new)?;
        self.notify_layout(LayoutChangeKind::Removed, id, removed);
        Ok(())
    }

    /// Removes the first measurement named `name` and returns it with its statistics (the
    /// indices of the measurements after it, e.g. in [`super::UpdateRecord`], move down by one).
    pub fn remove_measurement(&mut self, name: &str) -> Option<(Box<dyn Measurement<S>>, MeasurementStats)> {
        let i = self.slots.iter().position(|s| s.stats.name == name)?;
        let slot = self.slots.remove(i);
        Some((slot.model, slot.stats))
    }

    /// Binds every measurement to `layout` and resizes its buffers; on a failure binds them
    /// all to the current layout again ([`Self::restore_bindings`]) and returns the error.
    fn rebind(&mut self, layout: &StateLayout) -> Result<(), FilterError> {
        for i in 0..self.slots.len() {
            let s = &mut self.slots[i];
            if let Err(source) = bind_slot(s, layout) {
                let e = FilterError::Measurement {
                    epoch_s: self.time_s,
                    measurement: s.stats.name.clone(),
                    source,
                };
                self.restore_bindings();
                return Err(e);
            }
        }
        Ok(())
    }

    /// Binds every measurement to the current layout again (each was bound to it before, so
    /// this succeeds).
    fn restore_bindings(&mut self) {
        let layout = self.layout.clone();
        for s in &mut self.slots {
            let _ = bind_slot(s, &layout);
        }
    }

    /// Installs the new layout and covariance and resizes the transition buffers.
    fn commit(&mut self, layout: StateLayout, p: DMatrix<f64>) -> Result<(), FilterError> {
        let n = layout.dim();
        self.layout = layout;
        self.cov = Covariance::new(p)?;
        self.full = (!self.dynamic.is_empty()).then(|| Transition::new(n));
        self.accumulated = zero_transition(n);
        self.accumulated_count = 0;
        self.cov.check_health(&self.layout, self.time_s)
    }

    fn notify_layout(&mut self, kind: LayoutChangeKind, id: BlockId, block: crate::Block) {
        if !self.observers.is_empty() {
            let c = LayoutChange {
                t_s: self.time_s,
                kind,
                id,
                block: &block,
                layout: &self.layout,
                covariance: self.cov.matrix(),
                state: &self.state,
            };
            notify(&mut self.observers, |o| o.on_layout_change(&c));
        }
    }
}

/// Binds one measurement to `layout` and resizes its linearisation buffers if its touched
/// dimension changed.
fn bind_slot<S>(s: &mut super::Slot<S>, layout: &StateLayout) -> Result<(), crate::MeasurementError> {
    s.model.bind(layout)?;
    let k = crate::measurement::touched_dim(layout, s.model.blocks());
    if s.lin.h.ncols() != k {
        s.lin = Linearization::new(s.lin.residual.len(), k);
    }
    Ok(())
}

/// Checks a given initial covariance of a new block of dimension `d` against P.
fn check_given(p: &DMatrix<f64>, p_cc: &DMatrix<f64>, p_cx: &DMatrix<f64>, d: usize) -> Result<(), String> {
    let n = p.nrows();
    if p_cc.shape() != (d, d) || p_cx.shape() != (d, n) {
        return Err(format!(
            "P_cc is {}×{} and P_cx {}×{}, expected {d}×{d} and {d}×{n}",
            p_cc.nrows(),
            p_cc.ncols(),
            p_cx.nrows(),
            p_cx.ncols()
        ));
    }
    if !p_cc.iter().chain(p_cx.iter()).all(|v| v.is_finite()) {
        return Err("P_cc or P_cx is not finite".into());
    }
    for i in 0..d {
        if p_cc[(i, i)] <= 0.0 {
            return Err(format!("P_cc[{i},{i}] = {} is not positive", p_cc[(i, i)]));
        }
        for j in 0..d {
            if (p_cc[(i, j)] - p_cc[(j, i)]).abs() > 1e-12 * (p_cc[(i, i)] * p_cc[(j, j)]).sqrt() {
                return Err(format!("P_cc is not symmetric at [{i},{j}]"));
            }
        }
        for j in 0..n {
            let bound = (p_cc[(i, i)] * p[(j, j)]).sqrt() * (1.0 + 1e-12);
            if p_cx[(i, j)].abs() > bound {
                return Err(format!("P_cx[{i},{j}] = {} exceeds √(P_cc,ii P_jj) = {bound}", p_cx[(i, j)]));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grown_then_marginalised_is_the_original() {
        let p = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, 0.1, 0.3, 1.5, -0.2, 0.1, -0.2, 0.8]);
        let p_cc = DMatrix::from_row_slice(2, 2, &[1.5, 0.2, 0.2, 0.9]);
        let p_cx = DMatrix::from_row_slice(2, 3, &[0.1, 0.2, 0.0, -0.1, 0.0, 0.3]);
        let g = grown(&p, &p_cc, &p_cx);
        assert_eq!(g.shape(), (5, 5));
        assert_eq!(g, g.transpose());
        assert_eq!((g[(3, 1)], g[(1, 3)], g[(4, 4)]), (0.2, 0.2, 0.9));
        assert_eq!(marginalised(&g, 3..5), p);
        // Removing a middle component keeps the others in order.
        let m = marginalised(&g, 1..2);
        assert_eq!((m[(0, 1)], m[(1, 2)], m[(3, 0)]), (0.1, p_cx[(0, 2)], p_cx[(1, 0)]));
        assert!(check_given(&p, &p_cc, &p_cx, 2).is_ok());
        let mut bad = p_cx.clone();
        bad[(0, 0)] = 10.0;
        assert!(check_given(&p, &p_cc, &bad, 2).unwrap_err().contains("P_cx[0,0]"));
    }
}

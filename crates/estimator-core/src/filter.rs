//! The filter driver: propagates through each input interval, splits it at the epochs of
//! data-driven measurements, runs every measurement's update and injects the corrections.

use crate::ekf::{gate_threshold, Covariance};
use crate::measurement::{touched_dim, Innovation};
use crate::observer::{
    notify, DeferredPrediction, GateDecision, Inflation, Propagation, Reset, StepEnd, Update,
};
use crate::reacquire::{inflation, RejectionTrack, Verdict};
use crate::{
    ErrorState, FilterError, FilterObserver, Gate, IntervalInput, Linearization, Measurement, ProcessModel,
    StateLayout, Transition, UpdateOutcome,
};
use nalgebra::DMatrix;

mod dynamic;
pub use dynamic::{BlockCovariance, NewBlock, RunTimeBlock};

/// The attached observers.
type Observers<S> = Vec<Box<dyn FilterObserver<S>>>;

/// Predicts with the accumulated transition Φ = I + Σ(Φ_k − I) (= Σ Φ_k − (count − 1)·I),
/// Q = Σ Q_k and resets the accumulator (nothing when `count` is 0).
fn apply_accumulated<S: 'static>(
    cov: &mut Covariance,
    acc: &mut Transition,
    count: &mut u32,
    t_s: f64,
    observers: &mut Observers<S>,
) {
    if *count == 0 {
        return;
    }
    // acc.phi holds Σ Φ_k = count·I + Σ(Φ_k − I).
    let k = f64::from(*count);
    for i in 0..acc.phi.nrows() {
        acc.phi[(i, i)] -= k - 1.0;
    }
    cov.predict(acc);
    if !observers.is_empty() {
        let d = DeferredPrediction { t_s, transition: acc, intervals: *count, covariance: cov.matrix() };
        notify(observers, |o| o.on_deferred_prediction(&d));
    }
    acc.phi.fill(0.0);
    acc.q.fill(0.0);
    acc.dt_s = 0.0;
    *count = 0;
}

/// A transition whose Φ and Q are both zero (the accumulator of Σ Φ, Σ Q).
fn zero_transition(n: usize) -> Transition {
    let mut t = Transition::new(n);
    t.phi.fill(0.0);
    t
}

/// Update counts and NIS statistics of one measurement.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct MeasurementStats {
    /// Measurement name.
    pub name: String,
    /// Measurement dimension.
    pub dim: usize,
    /// Updates applied.
    pub accepted: u64,
    /// Updates rejected by the gate.
    pub rejected: u64,
    /// Re-acquisitions: updates applied although the gate rejected them, after
    /// `reacquire_after` consecutive rejections that agreed among themselves (the filter was
    /// wrong, its covariance was inflated; counted in `accepted` too). See
    /// [`crate::reacquire`].
    pub reacquired: u64,
    /// Updates rejected because a residual exceeded the measurement's absolute bound
    /// ([`Measurement::max_residual`]; counted in `rejected` too).
    pub rejected_by_bound: u64,
    /// Sum of the NIS of the accepted updates.
    pub nis_sum_accepted: f64,
    /// Sum of the NIS of all tested updates (accepted and rejected).
    pub nis_sum_all: f64,
}

impl MeasurementStats {
    /// Mean NIS of the accepted updates (≈ dim for a consistent filter).
    pub fn mean_nis_accepted(&self) -> Option<f64> {
        (self.accepted > 0).then(|| self.nis_sum_accepted / self.accepted as f64)
    }
}

/// One tested update, for logs and consistency checks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateRecord {
    /// Index of the measurement in the filter.
    pub measurement: usize,
    /// The outcome.
    pub outcome: UpdateOutcome,
}

/// A re-acquisition: consecutive rejected data agreed among themselves but not with the
/// filter, so the covariance of what they observe was inflated and the update applied.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GateReset {
    /// Epoch (s).
    pub t_s: f64,
    /// Measurement name.
    pub measurement: String,
    /// Consecutive rejections before it.
    pub rejections: u32,
    /// Norm of the residual applied (the measurement's units, e.g. m).
    pub residual_norm: f64,
    /// True when the rejected data had jumped away from the filter and were believed only
    /// after being held (see [`crate::reacquire::JUMP_HOLD_FACTOR`]).
    pub after_jump: bool,
}

struct Slot<S> {
    model: Box<dyn Measurement<S>>,
    lin: Linearization,
    /// The gate the threshold and the track were set for (re-read at every update).
    gate: Gate,
    threshold: f64,
    max_residual: Option<f64>,
    track: RejectionTrack,
    jumped: bool,
    stats: MeasurementStats,
}

/// Options of the filter driver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterOptions {
    /// Two epochs closer than this are the same epoch (s). KF-GINS uses 1 ms.
    pub time_tolerance_s: f64,
    /// Keep an [`UpdateRecord`] of every tested update.
    pub record_updates: bool,
    /// Propagate the covariance once every this many intervals (1 = every interval, exact).
    /// Between two propagations the transitions are accumulated to first order,
    /// Φ_acc = I + Σ(Φ_k − I), Q_acc = Σ Q_k (error O((F·Δt)²) over the accumulated span Δt);
    /// the accumulated propagation is always applied before a measurement update, so the
    /// updates see a propagated covariance, but the covariance read between two propagations
    /// (e.g. for the output σ) lags by up to this many intervals.
    pub covariance_every: u32,
}

impl Default for FilterOptions {
    fn default() -> Self {
        Self { time_tolerance_s: 1e-3, record_updates: false, covariance_every: 1 }
    }
}

/// An error-state Kalman filter over the nominal state `S` with the process model `P` and any
/// number of measurement plug-ins.
pub struct Filter<S, P: ProcessModel<S>> {
    layout: StateLayout,
    state: S,
    process: P,
    cov: Covariance,
    transition: Transition,
    /// Σ Φ_k and Σ Q_k since the last covariance propagation (`covariance_every` > 1).
    accumulated: Transition,
    accumulated_count: u32,
    slots: Vec<Slot<S>>,
    time_s: f64,
    options: FilterOptions,
    records: Vec<UpdateRecord>,
    resets: Vec<GateReset>,
    observers: Observers<S>,
    /// The blocks added at run time (after the process model's blocks), see [`dynamic`].
    dynamic: Vec<RunTimeBlock>,
    /// The full transition (process model's blocks and run-time blocks) while run-time blocks
    /// exist; `None` with the layout of [`Filter::new`].
    full: Option<Transition>,
}

impl<S: ErrorState + 'static, P: ProcessModel<S>> Filter<S, P> {
    /// A filter at time `t0_s` with the nominal state `state` and the initial covariance `p0`
    /// over `layout`.
    pub fn new(
        layout: StateLayout,
        state: S,
        process: P,
        p0: DMatrix<f64>,
        t0_s: f64,
        options: FilterOptions,
    ) -> Result<Self, FilterError> {
        if p0.nrows() != layout.dim() {
            return Err(FilterError::Dimension(format!(
                "P0 is {}×{} but the layout has {} states ({layout})",
                p0.nrows(),
                p0.ncols(),
                layout.dim()
            )));
        }
        let cov = Covariance::new(p0)?;
        cov.check_health(&layout, t0_s)?;
        let n = layout.dim();
        Ok(Self {
            layout,
            state,
            process,
            cov,
            transition: Transition::new(n),
            accumulated: zero_transition(n),
            accumulated_count: 0,
            slots: Vec::new(),
            time_s: t0_s,
            options,
            records: Vec::new(),
            resets: Vec::new(),
            observers: Vec::new(),
            dynamic: Vec::new(),
            full: None,
        })
    }

    /// Adds a measurement plug-in: binds it to the layout and sizes its buffers.
    pub fn add_measurement(&mut self, mut model: Box<dyn Measurement<S>>) -> Result<(), FilterError> {
        let name = model.name().to_string();
        model.bind(&self.layout).map_err(|source| FilterError::Measurement {
            epoch_s: self.time_s,
            measurement: name.clone(),
            source,
        })?;
        let m = model.dim();
        let k = touched_dim(&self.layout, model.blocks());
        let gate = model.gate();
        self.slots.push(Slot {
            lin: Linearization::new(m, k),
            gate,
            threshold: gate_threshold(gate, m),
            max_residual: model.max_residual(),
            track: RejectionTrack::new(m, reacquire_after(gate)),
            jumped: false,
            stats: MeasurementStats { name, dim: m, ..Default::default() },
            model,
        });
        Ok(())
    }

    /// Attaches an observer (see [`crate::observer`]); observers are called in the order they
    /// were added.
    pub fn add_observer(&mut self, observer: Box<dyn FilterObserver<S>>) {
        self.observers.push(observer);
    }

    /// The attached observers.
    pub fn observers(&self) -> &[Box<dyn FilterObserver<S>>] {
        &self.observers
    }

    /// The first attached observer of type `T`.
    pub fn observer<T: FilterObserver<S>>(&self) -> Option<&T> {
        self.observers.iter().find_map(|o| {
            let any: &dyn std::any::Any = o.as_ref();
            any.downcast_ref::<T>()
        })
    }

    /// Detaches and returns every observer.
    pub fn take_observers(&mut self) -> Vec<Box<dyn FilterObserver<S>>> {
        std::mem::take(&mut self.observers)
    }

    /// The measurement plug-ins, in the order they were added.
    pub fn measurements(&self) -> impl ExactSizeIterator<Item = &dyn Measurement<S>> {
        self.slots.iter().map(|s| s.model.as_ref())
    }

    /// The [`Measurement::report`] of every plug-in that gives one: (name, report), in the
    /// order they were added.
    pub fn reports(&self) -> Vec<(String, serde_json::Value)> {
        self.slots.iter().filter_map(|s| s.model.report().map(|r| (s.stats.name.clone(), r))).collect()
    }

    /// The state layout.
    pub fn layout(&self) -> &StateLayout {
        &self.layout
    }

    /// The nominal state.
    pub fn state(&self) -> &S {
        &self.state
    }

    /// Mutable nominal state (for aiding logic outside the filter, e.g. a static detector flag).
    pub fn state_mut(&mut self) -> &mut S {
        &mut self.state
    }

    /// The process model.
    pub fn process(&self) -> &P {
        &self.process
    }

    /// The covariance.
    pub fn covariance(&self) -> &Covariance {
        &self.cov
    }

    /// Current filter time (s).
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Statistics of every measurement, in the order they were added.
    pub fn stats(&self) -> Vec<MeasurementStats> {
        self.slots.iter().map(|s| s.stats.clone()).collect()
    }

    /// Statistics of every measurement, in the order they were added, without a copy (for
    /// monitors that look at them every epoch).
    pub fn stats_iter(&self) -> impl ExactSizeIterator<Item = &MeasurementStats> {
        self.slots.iter().map(|s| &s.stats)
    }

    /// Statistics of the measurement added `index`-th (no copy, unlike [`Self::stats`]).
    pub fn stats_of(&self, index: usize) -> Option<&MeasurementStats> {
        self.slots.get(index).map(|s| &s.stats)
    }

    /// The re-acquisitions so far, in time order.
    pub fn resets(&self) -> &[GateReset] {
        &self.resets
    }

    /// Adds `variance` to the diagonal of the covariance over `block` (e.g. the motion left
    /// unmeasured by an input dropout). The pending accumulated propagation is applied first.
    pub fn inflate_diagonal(&mut self, block: crate::BlockId, variance: &[f64]) {
        self.flush_covariance();
        let range = self.layout.block(block).range();
        let offset = range.start;
        let p = self.cov.matrix_mut();
        for (i, v) in range.zip(variance) {
            if v.is_finite() && *v > 0.0 {
                p[(i, i)] += v;
            }
        }
        if !self.observers.is_empty() {
            let e = Inflation { t_s: self.time_s, block, offset, variance, covariance: self.cov.matrix() };
            notify(&mut self.observers, |o| o.on_inflation(&e));
        }
    }

    /// Re-anchors state components: for each `(index, variance)` the row and column `index` of
    /// the covariance are zeroed (the component no longer correlates with anything) and its
    /// variance set to `variance` (e.g. a position re-initialised from a GNSS fix after an input
    /// dropout). The pending accumulated propagation is applied first; a non-finite or negative
    /// variance leaves the component untouched. Observers see the reset
    /// ([`FilterObserver::on_reset`]).
    pub fn reset_components(&mut self, components: &[(usize, f64)]) {
        self.flush_covariance();
        let n = self.layout.dim();
        let p = self.cov.matrix_mut();
        for &(i, v) in components {
            if i >= n || !v.is_finite() || v < 0.0 {
                continue;
            }
            for j in 0..n {
                p[(i, j)] = 0.0;
                p[(j, i)] = 0.0;
            }
            p[(i, i)] = v;
        }
        if !self.observers.is_empty() {
            let applied: Vec<(usize, f64)> =
                components.iter().copied().filter(|&(i, v)| i < n && v.is_finite() && v >= 0.0).collect();
            let e = Reset { t_s: self.time_s, components: &applied, covariance: self.cov.matrix() };
            notify(&mut self.observers, |o| o.on_reset(&e));
        }
    }

    /// The recorded updates (empty unless [`FilterOptions::record_updates`]).
    pub fn records(&self) -> &[UpdateRecord] {
        &self.records
    }

    /// Processes one input interval ending after the current time: splits it at the epochs of
    /// data-driven measurements strictly inside it, propagating and updating at each, then
    /// propagates to its end and runs the updates there.
    pub fn step(&mut self, input: &P::Input) -> Result<(), FilterError> {
        let tol = self.options.time_tolerance_s;
        let t_end = input.end_time();
        if t_end.is_nan() || t_end <= self.time_s {
            return Err(FilterError::NonMonotonicTime { filter_s: self.time_s, input_s: t_end });
        }
        let mut rest = *input;
        loop {
            let t0 = rest.start_time();
            let split = self
                .slots
                .iter()
                .filter_map(|s| s.model.next_time())
                .filter(|&t| t > t0 + tol && t < t_end - tol)
                .fold(None, |acc: Option<f64>, t| Some(acc.map_or(t, |a| a.min(t))));
            match split {
                Some(ts) => {
                    let (first, second) = rest.split_at(ts);
                    self.propagate(&first)?;
                    self.update_all()?;
                    rest = second;
                }
                None => {
                    self.propagate(&rest)?;
                    self.update_all()?;
                    if !self.observers.is_empty() {
                        let e = StepEnd {
                            layout: &self.layout,
                            t_s: self.time_s,
                            state: &self.state,
                            covariance: self.cov.matrix(),
                            covariance_pending: self.accumulated_count > 0,
                        };
                        notify(&mut self.observers, |o| o.on_step_end(&e));
                    }
                    return Ok(());
                }
            }
        }
    }

    fn propagate(&mut self, input: &P::Input) -> Result<(), FilterError> {
        let epoch_s = input.end_time();
        let t0_s = input.start_time();
        self.process
            .propagate(&mut self.state, input, &mut self.transition)
            .map_err(|source| FilterError::Process { epoch_s, source })?;
        self.time_s = epoch_s;
        // The process model's transition, or the full one with the run-time blocks.
        let tr: &Transition = match self.full.as_mut() {
            None => &self.transition,
            Some(full) => {
                dynamic::compose(full, &self.transition, &self.layout, &self.dynamic);
                full
            }
        };
        let mut propagated = true;
        if self.options.covariance_every <= 1 {
            self.cov.predict(tr);
        } else {
            let acc = &mut self.accumulated;
            // Σ Φ_k over the slices (vectorised), the identities are taken out at the flush.
            for (a, p) in acc.phi.as_mut_slice().iter_mut().zip(tr.phi.as_slice()) {
                *a += p;
            }
            for (a, q) in acc.q.as_mut_slice().iter_mut().zip(tr.q.as_slice()) {
                *a += q;
            }
            acc.dt_s += tr.dt_s;
            acc.discretisation = tr.discretisation;
            self.accumulated_count += 1;
            propagated = false;
            if self.accumulated_count >= self.options.covariance_every {
                apply_accumulated(
                    &mut self.cov,
                    &mut self.accumulated,
                    &mut self.accumulated_count,
                    self.time_s,
                    &mut self.observers,
                );
            }
        }
        if !self.observers.is_empty() {
            let e = Propagation {
                layout: &self.layout,
                t0_s,
                t1_s: epoch_s,
                transition: tr,
                state: &self.state,
                covariance: propagated.then(|| self.cov.matrix()),
            };
            notify(&mut self.observers, |o| o.on_propagate(&e));
        }
        self.check(epoch_s)
    }

    /// Applies the accumulated covariance propagation now (a no-op when nothing is pending,
    /// always the case with `covariance_every` = 1).
    pub fn flush_covariance(&mut self) {
        apply_accumulated(
            &mut self.cov,
            &mut self.accumulated,
            &mut self.accumulated_count,
            self.time_s,
            &mut self.observers,
        );
    }

    /// Runs every measurement's update at the current time.
    pub fn update_all(&mut self) -> Result<(), FilterError> {
        let t = self.time_s;
        let tol = self.options.time_tolerance_s;
        for idx in 0..self.slots.len() {
            let slot = &mut self.slots[idx];
            if !slot.model.prepare(t, tol, &self.state) {
                continue;
            }
            // The update needs the propagated covariance (the slot borrow is still alive, hence
            // the free function over the disjoint fields).
            apply_accumulated(
                &mut self.cov,
                &mut self.accumulated,
                &mut self.accumulated_count,
                t,
                &mut self.observers,
            );
            slot.model.linearize(&self.state, &mut slot.lin).map_err(|source| FilterError::Measurement {
                epoch_s: t,
                measurement: slot.stats.name.clone(),
                source,
            })?;
            for (what, ok) in [
                ("residual", slot.lin.residual.iter().all(|v| v.is_finite())),
                ("Jacobian", slot.lin.h.iter().all(|v| v.is_finite())),
                ("noise", slot.lin.r.iter().all(|v| v.is_finite())),
            ] {
                if !ok {
                    return Err(FilterError::NonFiniteMeasurement {
                        epoch_s: t,
                        measurement: slot.stats.name.clone(),
                        what,
                    });
                }
            }
            // The gate and the bound may change between updates (a measurement that adapts them).
            let gate = slot.model.gate();
            if gate != slot.gate {
                let m = slot.lin.residual.len();
                slot.threshold = gate_threshold(gate, m);
                if reacquire_after(gate) != reacquire_after(slot.gate) {
                    slot.track = RejectionTrack::new(m, reacquire_after(gate));
                }
                slot.gate = gate;
            }
            slot.max_residual = slot.model.max_residual();
            // An absolute bound on the residual rejects whatever the χ² gate says.
            let over_bound = slot.max_residual.is_some_and(|b| slot.lin.residual.iter().any(|v| v.abs() > b));
            let threshold = if over_bound { f64::NEG_INFINITY } else { slot.threshold };
            // A measurement that rewrites R after the gate (robust weights, adaptive R): the
            // gate is tested alone first (P untouched), then the update applies the new R.
            let mut apply_threshold = threshold;
            if slot.model.reweights() {
                // An adaptive R whose scale changed: the information its earlier updates put in
                // P was mis-scaled; rescale what it observes before the gate tests it.
                if let (Some(f), Some(&block)) =
                    (slot.model.observed_covariance_scale(), slot.model.blocks().first())
                {
                    let range = self.layout.block(block).range();
                    let before: Vec<f64> = if self.observers.is_empty() {
                        Vec::new()
                    } else {
                        range.clone().map(|i| self.cov.matrix()[(i, i)]).collect()
                    };
                    if self.cov.rescale_observed(&self.layout, slot.model.blocks(), &slot.lin.h, &f)
                        && !self.observers.is_empty()
                    {
                        let p = self.cov.matrix();
                        // What the rescale changed on the diagonal over the first touched block
                        // (negative where it shrank; ΔP is full: `covariance` has it).
                        let variance: Vec<f64> =
                            range.clone().zip(&before).map(|(i, b)| p[(i, i)] - b).collect();
                        let e = Inflation {
                            t_s: t,
                            block,
                            offset: range.start,
                            variance: &variance,
                            covariance: p,
                        };
                        notify(&mut self.observers, |o| o.on_inflation(&e));
                    }
                }
            }
            if !over_bound && slot.model.reweights() {
                let test = self.cov.update(
                    &self.layout,
                    slot.model.blocks(),
                    &slot.lin,
                    f64::NEG_INFINITY,
                    t,
                    &slot.stats.name,
                )?;
                if test.nis <= threshold {
                    let s = self.cov.innovation_covariance(slot.lin.residual.len());
                    slot.model.reweight(&slot.lin.residual, s, &mut slot.lin.r);
                    apply_threshold = f64::INFINITY;
                }
            }
            let blocks = slot.model.blocks();
            let mut res =
                self.cov.update(&self.layout, blocks, &slot.lin, apply_threshold, t, &slot.stats.name)?;
            let mut inflated: Option<DMatrix<f64>> = None;
            let mut reacquired = false;
            if res.accepted {
                slot.track.accepted(t, &slot.lin.residual, &slot.lin.r);
                slot.jumped = false;
            } else {
                slot.stats.rejected_by_bound += u64::from(over_bound);
                slot.track.rejected(t, &slot.lin.residual, &slot.lin.r);
                match slot.track.assess(slot.threshold) {
                    Verdict::KeepRejecting => {}
                    Verdict::DataJumped => slot.jumped = true,
                    Verdict::FilterWrong => {
                        // The filter is wrong: inflate what the data observe, apply the update.
                        if let Some(dp) = inflation(&slot.lin.h, &slot.lin.residual, &slot.lin.r) {
                            self.cov.add_over_blocks(&self.layout, blocks, &dp);
                            inflated = Some(dp);
                        }
                        reacquired = true;
                        res = self.cov.update(
                            &self.layout,
                            blocks,
                            &slot.lin,
                            f64::INFINITY,
                            t,
                            &slot.stats.name,
                        )?;
                        slot.stats.reacquired += 1;
                        self.resets.push(GateReset {
                            t_s: t,
                            measurement: slot.stats.name.clone(),
                            rejections: slot.track.streak(),
                            residual_norm: slot.lin.residual.norm(),
                            after_jump: slot.jumped,
                        });
                        slot.track.clear();
                        slot.jumped = false;
                    }
                }
            }
            let outcome =
                UpdateOutcome { t_s: t, nis: res.nis, dof: slot.lin.residual.len(), accepted: res.accepted };
            slot.stats.nis_sum_all += res.nis;
            if res.accepted {
                slot.stats.accepted += 1;
                slot.stats.nis_sum_accepted += res.nis;
                self.state.inject(&self.layout, self.cov.last_correction().as_slice());
            } else {
                slot.stats.rejected += 1;
            }
            slot.model.innovation(&Innovation {
                outcome,
                residual: &slot.lin.residual,
                s: self.cov.innovation_covariance(outcome.dof),
                h: &slot.lin.h,
                r: &slot.lin.r,
                columns: self.cov.touched_columns(),
            });
            slot.model.finish(&outcome);
            if self.options.record_updates {
                self.records.push(UpdateRecord { measurement: idx, outcome });
            }
            if !self.observers.is_empty() {
                let e = Update {
                    layout: &self.layout,
                    t_s: t,
                    index: idx,
                    name: &slot.stats.name,
                    blocks: slot.model.blocks(),
                    columns: self.cov.touched_columns(),
                    innovation: &slot.lin.residual,
                    s: self.cov.innovation_covariance(outcome.dof),
                    h: &slot.lin.h,
                    r: &slot.lin.r,
                    gate: GateDecision {
                        nis: res.nis,
                        threshold,
                        over_bound,
                        reacquired,
                        accepted: res.accepted,
                    },
                    inflation: inflated.as_ref(),
                    correction: res.accepted.then(|| self.cov.last_correction()),
                    covariance: self.cov.matrix(),
                    state: &self.state,
                };
                notify(&mut self.observers, |o| o.on_update(&e));
            }
            if res.accepted {
                self.check(t)?;
            }
        }
        Ok(())
    }

    fn check(&self, epoch_s: f64) -> Result<(), FilterError> {
        self.cov.check_health(&self.layout, epoch_s)?;
        self.state.check_finite().map_err(|block| FilterError::NonFiniteState { epoch_s, block })
    }

    /// Consumes the filter, returning its state, process model and covariance matrix.
    pub fn into_parts(self) -> (S, P, DMatrix<f64>) {
        let p = self.cov.matrix().clone();
        (self.state, self.process, p)
    }
}

/// The re-acquisition count of a gate (0: never).
fn reacquire_after(gate: Gate) -> u32 {
    match gate {
        Gate::ChiSquare { reacquire_after, .. } => reacquire_after,
        Gate::None => 0,
    }
}

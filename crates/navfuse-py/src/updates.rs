//! Per-update statistics of a run: a [`FilterObserver`] that records, for every measurement
//! update the filter attempts, its time, measurement, dimension, NIS, gate threshold and
//! decision (the rows of `navfuse.Result.updates`).

use estimator_core::observer::{FilterObserver, Update};
use ins_models::state::InsState;

/// The recorded updates, column by column.
#[derive(Default)]
pub struct UpdateRecorder {
    /// Measurement names, indexed by `measurement`.
    pub names: Vec<String>,
    /// Time of the update (s).
    pub t_s: Vec<f64>,
    /// Index into `names`.
    pub measurement: Vec<u32>,
    /// Dimension of the measurement.
    pub dim: Vec<u32>,
    /// Normalised innovation squared νᵀS⁻¹ν.
    pub nis: Vec<f64>,
    /// The gate's χ² threshold (∞ without a gate).
    pub threshold: Vec<f64>,
    /// Accepted (applied) or not.
    pub accepted: Vec<bool>,
    /// Accepted by a re-acquisition.
    pub reacquired: Vec<bool>,
    /// Rejected by the residual bound.
    pub over_bound: Vec<bool>,
}

impl FilterObserver<InsState> for UpdateRecorder {
    fn on_update(&mut self, u: &Update<'_, InsState>) {
        let k = match self.names.iter().position(|n| n == u.name) {
            Some(k) => k,
            None => {
                self.names.push(u.name.to_string());
                self.names.len() - 1
            }
        };
        self.t_s.push(u.t_s);
        self.measurement.push(k as u32);
        self.dim.push(u.innovation.len() as u32);
        self.nis.push(u.gate.nis);
        self.threshold.push(u.gate.threshold);
        self.accepted.push(u.gate.accepted);
        self.reacquired.push(u.gate.reacquired);
        self.over_bound.push(u.gate.over_bound);
    }
}

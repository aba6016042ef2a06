//! The progress bar as an epoch observer: the fraction of the expected time span done.

use super::{Epoch, EpochObserver, Findings, PassEnd};
use crate::error::ScenarioError;

/// Calls back with the fraction done (0–1) every 0.5 % of the expected span.
pub struct ProgressObserver {
    callback: Box<dyn FnMut(f64)>,
    t0_s: f64,
    /// End of the expected span: the scenario's end time, else the last GNSS or reference
    /// epoch (NaN: unknown, no call).
    t_end_s: f64,
    next: f64,
}

impl ProgressObserver {
    /// The callback and the expected span `t0_s` → `t_end_s`.
    pub fn new(callback: Box<dyn FnMut(f64)>, t0_s: f64, t_end_s: f64) -> Self {
        Self { callback, t0_s, t_end_s, next: 0.0 }
    }
}

impl EpochObserver for ProgressObserver {
    fn on_epoch(&mut self, e: &Epoch<'_>) -> Result<(), ScenarioError> {
        if self.t_end_s.is_finite() {
            let f = ((e.t_s - self.t0_s) / (self.t_end_s - self.t0_s)).clamp(0.0, 1.0);
            if f >= self.next {
                (self.callback)(f);
                self.next = f + 0.005;
            }
        }
        Ok(())
    }

    fn finish(self: Box<Self>, _end: &PassEnd<'_>, _findings: &mut Findings) -> Result<(), ScenarioError> {
        Ok(())
    }
}

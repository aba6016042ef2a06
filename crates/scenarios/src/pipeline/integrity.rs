//! The integrity monitor as an epoch observer ([`crate::integrity::IntegrityMonitor`]: rejected
//! shares, NIS, solution–GNSS disagreement, covariance health).

use super::{Epoch, EpochObserver, Findings, PassEnd};
use crate::error::ScenarioError;
use crate::integrity::IntegrityMonitor;

/// Feeds every epoch's measurement statistics, solution and covariance to the monitor.
pub struct IntegrityObserver(pub IntegrityMonitor);

impl EpochObserver for IntegrityObserver {
    fn on_epoch(&mut self, e: &Epoch<'_>) -> Result<(), ScenarioError> {
        if let Some(f) = e.filter {
            self.0.observe(e.t_s, f.stats_iter(), &f.state().pva, f.covariance());
        }
        Ok(())
    }

    fn finish(self: Box<Self>, end: &PassEnd<'_>, findings: &mut Findings) -> Result<(), ScenarioError> {
        findings.integrity = Some(self.0.finish(end.t_last_s, end.filter.covariance()));
        Ok(())
    }
}

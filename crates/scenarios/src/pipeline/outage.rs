//! The outage scorer as an epoch observer: the drift of the solution from the reference
//! inside each GNSS outage window ([`crate::outages::OutageEvaluator`]).

use super::{Epoch, EpochObserver, Findings, PassEnd};
use crate::error::ScenarioError;
use crate::outages::OutageEvaluator;
use ins_models::ReferencePoint;
use std::sync::Arc;

/// Scores the position inside the outage windows against the reference.
pub struct OutageObserver {
    evaluator: OutageEvaluator,
    reference: Arc<[ReferencePoint]>,
}

impl OutageObserver {
    /// The outage windows (s) and the reference.
    pub fn new(windows: Vec<(f64, f64)>, reference: Arc<[ReferencePoint]>) -> Self {
        Self { evaluator: OutageEvaluator::new(windows), reference }
    }
}

impl EpochObserver for OutageObserver {
    fn on_epoch(&mut self, e: &Epoch<'_>) -> Result<(), ScenarioError> {
        self.evaluator.push(e.t_s, &e.state.pva.pos, &self.reference);
        Ok(())
    }

    fn finish(self: Box<Self>, _end: &PassEnd<'_>, findings: &mut Findings) -> Result<(), ScenarioError> {
        findings.outages = Some(self.evaluator.finish());
        Ok(())
    }
}

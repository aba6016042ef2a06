//! The accuracy of the solution against the reference, as an epoch observer
//! ([`crate::evaluation::Evaluator`]: errors and their σ at every IMU epoch).

use super::{Epoch, EpochObserver, Findings, PassEnd};
use crate::error::ScenarioError;
use crate::evaluation::Evaluator;
use nalgebra::Vector3;

/// Feeds every epoch's position, velocity, attitude and their σ to the evaluator.
pub struct AccuracyObserver {
    evaluator: Evaluator,
    /// Offsets of the position, velocity and attitude blocks in the error state.
    offsets: [usize; 3],
}

impl AccuracyObserver {
    /// The evaluator and the offsets of the `pos`, `vel`, `att` blocks.
    pub fn new(evaluator: Evaluator, offsets: [usize; 3]) -> Self {
        Self { evaluator, offsets }
    }
}

impl EpochObserver for AccuracyObserver {
    fn on_epoch(&mut self, e: &Epoch<'_>) -> Result<(), ScenarioError> {
        let x = e.state;
        let s3 = |o: usize| Vector3::new(e.sigma[o], e.sigma[o + 1], e.sigma[o + 2]);
        let [p, v, a] = self.offsets;
        self.evaluator.push(e.t_s, &x.pva.pos, &x.pva.vel_n, e.rpy_rad, &s3(p), &s3(v), &s3(a));
        Ok(())
    }

    fn finish(self: Box<Self>, _end: &PassEnd<'_>, findings: &mut Findings) -> Result<(), ScenarioError> {
        findings.navfuse = Some(self.evaluator.finish());
        Ok(())
    }
}

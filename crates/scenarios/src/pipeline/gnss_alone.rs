//! The GNSS alone scored against the reference, as an epoch observer: it records the
//! solution's attitude when the reference has none and a lever arm must be removed
//! ([`crate::evaluation::gnss_alone`]), and scores the fixes of the run's span at the end.

use super::{Epoch, EpochObserver, Findings, PassEnd};
use crate::error::ScenarioError;
use crate::evaluation::gnss_alone::{self, AttitudeTrack, GnssLeverArms};
use ins_models::{GnssFix, ReferencePoint};
use std::sync::Arc;

/// Scores every GNSS fix (outages are a test of the filter, not of the GNSS) inside the
/// processed span.
pub struct GnssAloneObserver {
    fixes: Arc<[GnssFix]>,
    reference: Arc<[ReferencePoint]>,
    lever_arms: GnssLeverArms,
    /// The solution's attitude, to remove the lever arm without a reference attitude.
    attitude: Option<AttitudeTrack>,
}

impl GnssAloneObserver {
    /// All the GNSS fixes, the reference and the GNSS lever arms of the plug-ins.
    pub fn new(fixes: Arc<[GnssFix]>, reference: Arc<[ReferencePoint]>, lever_arms: GnssLeverArms) -> Self {
        let attitude = gnss_alone::needs_solution_attitude(&reference, &lever_arms)
            .then(|| AttitudeTrack::recorder(0.05));
        Self { fixes, reference, lever_arms, attitude }
    }
}

impl EpochObserver for GnssAloneObserver {
    fn on_epoch(&mut self, e: &Epoch<'_>) -> Result<(), ScenarioError> {
        if let Some(a) = self.attitude.as_mut() {
            a.push(e.t_s, e.state.pva.q_bn);
        }
        Ok(())
    }

    fn finish(self: Box<Self>, end: &PassEnd<'_>, findings: &mut Findings) -> Result<(), ScenarioError> {
        let in_span: Vec<GnssFix> =
            self.fixes.iter().filter(|g| g.t_s >= end.t0_s && g.t_s <= end.t_last_s).copied().collect();
        findings.gnss_alone = Some(gnss_alone::evaluate_gnss_at_imu(
            &in_span,
            &self.reference,
            &self.lever_arms,
            self.attitude.as_ref(),
        ));
        Ok(())
    }
}

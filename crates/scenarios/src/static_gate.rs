//! The static gate: the static detector's decision checked against the filter's own speed.
//!
//! An IMU alone cannot tell a smooth cruise from rest, so a static decision while the filter
//! says the vehicle moves fast is suspect; but the filter's speed can be wrong too (a false
//! stop inside a GNSS outage can flip the velocity estimate). A fixed speed gate then locks
//! ZUPT/ZARU out for the whole stop. The gate resolves the disagreement from the evidence:
//!
//! 1. **Agreement**: the detector says static and the filter's speed |v| is below
//!    `max_ins_speed_mps` (default 0.3 m/s, the highest speed a stop may be declared at) or
//!    inside 3σ of its own velocity uncertainty (σ_v = √λ of the largest diagonal entry of
//!    P_vv) → static, normal ZUPT.
//! 2. **Disagreement, short**: the detector has said static for less than `resolve_after_s` →
//!    not static (a brief false detection during a smooth cruise must not reach the filter).
//! 3. **Disagreement, long, without GNSS**: the detector has said static for `resolve_after_s`
//!    without a break and no GNSS update has been accepted for as long (with GNSS the filter's
//!    speed is measured, and a smooth cruise that an IMU cannot tell from rest must not be
//!    stopped) → static with the ZUPT std raised to |v|/3 (`aux.zupt_min_std_mps`), so that the
//!    innovation is at most ≈ 3σ per axis. The Kalman gain σ_v²/(σ_v² + R) then decides: a
//!    filter sure of its speed (GNSS available, σ_v ≪ |v|/3) barely moves; a drifting filter
//!    (σ_v large) is pulled back to rest, and the bound shrinks with |v| at every update.
//!    Each such stop is logged (time, filter speed, σ_v) in the run's warnings.

use crate::schema::{DetectorChoice, StaticDetectorSpec};
use ins_models::process::ImuNoise;
use ins_models::static_detector::self_configuring::{SelfConfiguringDetector, ZeroVelocityDetector};
use ins_models::static_detector::StaticDetector;

/// The detector of a run and its gate: the scenario's `static_detector`, or the
/// self-configuring default when the scenario has none but a plug-in needs one (`zupt`, `zaru`).
pub fn build(
    spec: Option<&StaticDetectorSpec>,
    needed: bool,
    noise: &ImuNoise,
) -> Result<Option<(ZeroVelocityDetector, StaticGate)>, String> {
    let default = StaticDetectorSpec::default();
    let Some(spec) = spec.or(needed.then_some(&default)) else { return Ok(None) };
    let detector = match spec.resolve()? {
        DetectorChoice::Fixed(cfg) => ZeroVelocityDetector::Fixed(StaticDetector::new(cfg)?),
        DetectorChoice::SelfConfiguring(opts) => {
            ZeroVelocityDetector::SelfConfiguring(SelfConfiguringDetector::new(noise, opts)?)
        }
    };
    Ok(Some((detector, StaticGate::new(spec.max_ins_speed_mps, spec.resolve_after_s))))
}

/// What the gate decided for one epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateDecision {
    /// The static flag given to the plug-ins.
    pub is_static: bool,
    /// The ZUPT std lower bound while resolving a disagreement (m/s).
    pub zupt_min_std_mps: Option<f64>,
}

/// The state of the gate (see the module documentation).
#[derive(Debug, Clone)]
pub struct StaticGate {
    max_speed_mps: f64,
    resolve_after_s: f64,
    static_since_s: Option<f64>,
    resolving: bool,
    /// Disagreements resolved in favour of the detector: (time, filter speed, σ_v).
    pub resolved: Vec<(f64, f64, f64)>,
}

impl StaticGate {
    /// A gate with the speed bound (m/s) and the resolution delay (s).
    pub fn new(max_speed_mps: f64, resolve_after_s: f64) -> Self {
        Self { max_speed_mps, resolve_after_s, static_since_s: None, resolving: false, resolved: Vec::new() }
    }

    /// The decision at time `t_s` from the detector's decision, the filter's speed and its 1σ,
    /// and the time of the last accepted GNSS update.
    pub fn decide(
        &mut self,
        t_s: f64,
        imu_static: bool,
        speed_mps: f64,
        speed_std_mps: f64,
        last_gnss_s: Option<f64>,
    ) -> GateDecision {
        if !imu_static {
            self.static_since_s = None;
            self.resolving = false;
            return GateDecision { is_static: false, zupt_min_std_mps: None };
        }
        let since = *self.static_since_s.get_or_insert(t_s);
        let agree = speed_mps < self.max_speed_mps || speed_mps <= 3.0 * speed_std_mps;
        if agree && !self.resolving {
            return GateDecision { is_static: true, zupt_min_std_mps: None };
        }
        let gnss_recent = last_gnss_s.is_some_and(|g| t_s - g < self.resolve_after_s);
        if t_s - since + 1e-9 < self.resolve_after_s || (gnss_recent && !self.resolving) {
            return GateDecision { is_static: false, zupt_min_std_mps: None };
        }
        if !self.resolving {
            self.resolving = true;
            self.resolved.push((t_s, speed_mps, speed_std_mps));
        }
        GateDecision { is_static: true, zupt_min_std_mps: Some(speed_mps / 3.0) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agreement_disagreement_and_resolution() {
        let mut g = StaticGate::new(1.0, 2.0);
        assert!(!g.decide(0.0, false, 0.0, 0.1, None).is_static);
        // Agreement: slow, or within 3σ.
        assert_eq!(
            g.decide(0.1, true, 0.5, 0.01, None),
            GateDecision { is_static: true, zupt_min_std_mps: None }
        );
        assert!(g.decide(0.2, true, 2.0, 0.7, None).is_static);
        // Disagreement: filter fast and sure; not static before 2 s of detector static time.
        let mut g = StaticGate::new(1.0, 2.0);
        assert!(!g.decide(10.0, true, 5.0, 0.05, None).is_static);
        assert!(!g.decide(11.9, true, 5.0, 0.05, None).is_static);
        // With a recent GNSS update the filter's speed wins.
        let mut with_gnss = g.clone();
        assert!(!with_gnss.decide(12.0, true, 4.5, 0.05, Some(11.5)).is_static);
        let d = g.decide(12.0, true, 4.5, 0.05, Some(8.0));
        assert!(d.is_static);
        assert!((d.zupt_min_std_mps.unwrap() - 1.5).abs() < 1e-12);
        // Stays in resolution (with the bound following the speed) until the detector ends.
        let d = g.decide(12.1, true, 0.3, 0.05, None);
        assert!(d.is_static && (d.zupt_min_std_mps.unwrap() - 0.1).abs() < 1e-12);
        assert_eq!(g.resolved.len(), 1);
        assert!(!g.decide(12.2, false, 0.3, 0.05, None).is_static);
        assert!(g.decide(12.3, true, 0.3, 0.05, None).zupt_min_std_mps.is_none());
    }
}

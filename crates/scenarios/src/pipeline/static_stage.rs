//! The static detector before each filter step: every IMU sample is pushed to the detector, its
//! decision checked by the static gate against the filter's speed ([`crate::static_gate`]) and
//! given to the plug-ins (`aux.is_static`); the decisions are scored against the reference speed
//! at the end.

use super::InsFilter;
use crate::pipeline::summary::{StaticDetection, STATIC_SPEED_MPS};
use crate::static_gate::StaticGate;
use ins_models::earth::gravity;
use ins_models::static_detector::self_configuring::ZeroVelocityDetector;
use ins_models::static_detector::{precision_recall, StaticStatsBuilder};
use ins_models::ImuIncrement;
use ins_models::ReferencePoint;
use std::sync::Arc;

/// The detector, its gate and the scoring of its decisions.
pub struct StaticStage {
    detector: ZeroVelocityDetector,
    gate: StaticGate,
    /// Offset of the velocity block in the error state.
    vel_offset: usize,
    /// Whether the run has GNSS, and its outage windows (s).
    has_gnss: bool,
    windows: Vec<(f64, f64)>,
    /// `static_detector.resolve_after_s` (s), for the warnings.
    resolve_after_s: f64,
    reference: Arc<[ReferencePoint]>,
    ref_cursor: usize,
    stats: StaticStatsBuilder,
    truth: Vec<(f64, bool)>,
    decisions: Vec<(f64, bool)>,
}

impl StaticStage {
    /// The stage of a run starting at `t0_s`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        detector: ZeroVelocityDetector,
        gate: StaticGate,
        vel_offset: usize,
        has_gnss: bool,
        windows: Vec<(f64, f64)>,
        resolve_after_s: f64,
        reference: Arc<[ReferencePoint]>,
        t0_s: f64,
    ) -> Self {
        let ref_cursor = reference.partition_point(|r| r.t_s < t0_s);
        Self {
            detector,
            gate,
            vel_offset,
            has_gnss,
            windows,
            resolve_after_s,
            reference,
            ref_cursor,
            stats: StaticStatsBuilder::default(),
            truth: Vec::new(),
            decisions: Vec::new(),
        }
    }

    /// The detector (configured by the samples seen so far; the two-filter smoother's
    /// backward filter starts from a clone, [`crate::pipeline::backward`]).
    pub fn detector(&self) -> &ZeroVelocityDetector {
        &self.detector
    }

    /// Decides whether `sample` is static and sets the filter's `aux` flags for its step.
    pub fn before_step(&mut self, filter: &mut InsFilter, sample: &ImuIncrement) {
        let pos = filter.state().pva.pos;
        let imu_static = self.detector.push(sample, gravity(pos.lat_rad, pos.h_m));
        let speed = filter.state().pva.vel_n.norm();
        let p = filter.covariance().matrix();
        let o = self.vel_offset;
        let speed_std = (o..o + 3).map(|i| p[(i, i)]).fold(0.0, f64::max).sqrt();
        // GNSS is there except in the outage windows (then last seen at the window's start).
        let last_gnss = self.has_gnss.then(|| {
            self.windows.iter().find(|w| (w.0..w.1).contains(&sample.t_s)).map_or(sample.t_s, |w| w.0)
        });
        let gate = self.gate.decide(sample.t_s, imu_static, speed, speed_std, last_gnss);
        let aux = &mut filter.state_mut().aux;
        aux.is_static = Some(gate.is_static);
        aux.zupt_min_std_mps = gate.zupt_min_std_mps;
        self.stats.push(sample.t_s, gate.is_static);
        // The decision at the first IMU epoch after each reference epoch, for scoring.
        let reference = &self.reference;
        while self.ref_cursor < reference.len() && reference[self.ref_cursor].t_s <= sample.t_s {
            let r = &reference[self.ref_cursor];
            if sample.t_s - r.t_s < 0.5 {
                if let Some(v) = r.vel_n {
                    self.truth.push((r.t_s, v.norm() < STATIC_SPEED_MPS));
                    self.decisions.push((r.t_s, gate.is_static));
                }
            }
            self.ref_cursor += 1;
        }
    }

    /// The static decisions scored, and the warnings of the stops the gate resolved.
    pub fn finish(self) -> (StaticDetection, Vec<String>) {
        let warnings = self
            .gate
            .resolved
            .iter()
            .map(|(t, v, sv)| {
                format!(
                    "static detector: static for {:.1} s while the filter's speed was {v:.2} m/s (σ {sv:.2} m/s) at t = {t:.2} s: ZUPT applied with its std raised to |v|/3",
                    self.resolve_after_s
                )
            })
            .collect();
        let st = self.stats.finish();
        let (precision, recall) = if self.truth.is_empty() {
            (None, None)
        } else {
            let (p, r) = precision_recall(&self.decisions, &self.truth);
            (Some(p), Some(r))
        };
        let detection = StaticDetection {
            static_share: st.static_fraction(),
            segments: st.segments.len(),
            static_epochs: st.static_epochs,
            precision_vs_reference: precision,
            recall_vs_reference: recall,
            reference_epochs_scored: self.truth.len(),
        };
        (detection, warnings)
    }
}

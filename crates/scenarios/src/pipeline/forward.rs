//! Stage 2 of a run: the forward pass over the IMU epochs ([`super`]).

use super::build::Built;
use super::Epoch;
use crate::error::ScenarioError;
use ins_models::rotation::quaternion_to_euler;

/// What the forward pass leaves for [`super::finish`].
pub struct Pass {
    /// IMU epochs processed.
    pub epochs: u64,
    /// Last processed IMU epoch (s).
    pub t_last_s: f64,
}

/// Every IMU epoch (the initialisation's replayed samples first, up to the end time) through
/// the static stage, the IMU gap bridge, the filter step and the epoch observers; kept for the
/// two-filter smoother's backward filter when it runs (`Built::smoothing.imu`).
pub fn forward(b: &mut Built) -> Result<Pass, ScenarioError> {
    let n = b.filter.layout().dim();
    let mut sigma = vec![0.0; n];
    let mut pass = Pass { epochs: 0, t_last_s: b.t0_s };
    let replay = std::mem::take(&mut b.replay);
    for sample in replay.into_iter().map(Ok).chain(b.imu.by_ref()) {
        let sample = sample?;
        if sample.t_s > b.end_s {
            break;
        }
        if let Some(kept) = b.smoothing.imu.as_mut() {
            kept.push(&sample)?;
        }
        if let Some(s) = b.static_stage.as_mut() {
            s.before_step(&mut b.filter, &sample);
        }
        b.gaps.bridge(&mut b.filter, &sample)?;
        b.filter.step(&sample)?;
        b.gaps.after_step(&mut b.filter);
        pass.epochs += 1;
        pass.t_last_s = sample.t_s;
        b.filter.covariance().sigmas_into(&mut sigma);
        let rpy_rad = quaternion_to_euler(&b.filter.state().pva.q_bn);
        let e = Epoch {
            filter: Some(&b.filter),
            state: b.filter.state(),
            count: pass.epochs,
            t_s: sample.t_s,
            sigma: &sigma,
            rpy_rad: &rpy_rad,
            forward: None,
        };
        for o in b.observers.iter_mut() {
            o.on_epoch(&e)?;
        }
    }
    Ok(pass)
}

//! Zero-velocity update (ZUPT): while the vehicle is stopped its velocity is zero (SPEC §4;
//! paper eq. 9; Groves 2013 §16.3.2; Shin 2005 §5.2).
//!
//! # Model
//!
//! z = 0₃ and h(x) = v^n (the IMU centre's Earth-relative velocity, NED), so y = −v̂^n.
//! With the velocity retraction v ← v + δv, H = ∂h/∂δv = I₃ over the `vel` block and nothing
//! else (a stopped vehicle does not rotate, so the lever arm to any point of the car adds
//! nothing).
//!
//! # Conditions
//!
//! Applied only while the static detector says static (`aux.is_static == Some(true)`; no
//! detector, no ZUPT), at most once per `interval_s`. While the detector and the filter's speed
//! disagree (`aux.zupt_min_std_mps`, set by the run's static gate after the detector has been
//! static long enough), the std is raised to that bound: the update then weighs the evidence —
//! strong when the filter's own velocity σ is large (a drifting solution in a GNSS outage), weak
//! when the filter is sure of its speed.

use crate::nhc::{validate_non_negative, Throttle};
use crate::{gate_from, validate_gate, validate_positive};
use estimator_core::{BlockId, Gate, Linearization, Measurement, MeasurementError, StateLayout};
use ins_models::state::{names, InsState};
use serde::{Deserialize, Serialize};

fn default_std() -> f64 {
    0.02
}

fn default_interval() -> f64 {
    0.1
}

/// Zero-velocity update while static (YAML name `zupt`).
///
/// ```
/// use measurements::Zupt;
/// let m: Zupt = yaml_serde::from_str("std_mps: 0.01").unwrap();
/// assert_eq!((m.std_mps, m.interval_s), (0.01, 0.1));
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Zupt {
    /// 1σ of each velocity component while static (m/s).
    #[serde(default = "default_std")]
    pub std_mps: f64,
    /// Minimum time between two updates (s).
    #[serde(default = "default_interval")]
    pub interval_s: f64,
    /// χ² gate probability; no gating when absent.
    #[serde(default)]
    pub gate_probability: Option<f64>,
    #[serde(skip)]
    rt: Runtime,
}

#[derive(Debug, Clone, Default)]
struct Runtime {
    blocks: Vec<BlockId>,
    throttle: Throttle,
}

impl Default for Zupt {
    fn default() -> Self {
        Self {
            std_mps: default_std(),
            interval_s: default_interval(),
            gate_probability: None,
            rt: Runtime::default(),
        }
    }
}

impl Measurement<InsState> for Zupt {
    fn name(&self) -> &str {
        "zupt"
    }

    fn dim(&self) -> usize {
        3
    }

    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        self.rt.blocks = vec![layout.require(names::VEL)?];
        Ok(())
    }

    fn blocks(&self) -> &[BlockId] {
        &self.rt.blocks
    }

    fn gate(&self) -> Gate {
        gate_from(self.gate_probability, None)
    }

    fn prepare(&mut self, t_s: f64, tol_s: f64, x: &InsState) -> bool {
        x.aux.is_static == Some(true) && self.rt.throttle.fire(t_s, self.interval_s, tol_s)
    }

    fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
        for i in 0..3 {
            lin.residual[i] = -x.pva.vel_n[i];
            for j in 0..3 {
                lin.h[(i, j)] = if i == j { 1.0 } else { 0.0 };
            }
        }
        let std = x.aux.zupt_min_std_mps.map_or(self.std_mps, |m| self.std_mps.max(m));
        lin.set_r_diagonal(&[std; 3]);
        Ok(())
    }
}

crate::register_measurement! {
    name: "zupt",
    example: "zupt: { std_mps: 0.02 }",
    impl InsMeasurement for Zupt {
        fn validate(&self) -> Result<(), String> {
            validate_positive("std_mps", self.std_mps)?;
            validate_non_negative("interval_s", self.interval_s)?;
            validate_gate("gate_probability", self.gate_probability)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nhc::tests::level_state;
    use nalgebra::Vector3;

    #[test]
    fn residual_is_minus_velocity() {
        let (layout, x) = level_state(Vector3::new(0.01, -0.02, 0.005), 30.0, Vector3::zeros());
        let mut m = Zupt::default();
        m.bind(&layout).unwrap();
        let mut lin = Linearization::new(3, 3);
        m.linearize(&x, &mut lin).unwrap();
        assert_eq!(lin.residual.as_slice(), &[-0.01, 0.02, -0.005]);
        assert_eq!(lin.h, nalgebra::DMatrix::identity(3, 3));
        assert!((lin.r[(2, 2)] - 4e-4).abs() < 1e-15);
        let mut x = x;
        x.aux.zupt_min_std_mps = Some(0.5);
        m.linearize(&x, &mut lin).unwrap();
        assert!((lin.r[(1, 1)] - 0.25).abs() < 1e-15, "inflated R while the gate resolves a disagreement");
    }

    #[test]
    fn only_while_static_and_rate_limited() {
        let (layout, mut x) = level_state(Vector3::zeros(), 0.0, Vector3::zeros());
        let mut m = Zupt::default();
        m.bind(&layout).unwrap();
        assert!(!m.prepare(1.0, 1e-3, &x), "no detector");
        x.aux.is_static = Some(false);
        assert!(!m.prepare(1.0, 1e-3, &x), "moving");
        x.aux.is_static = Some(true);
        assert!(m.prepare(1.0, 1e-3, &x));
        assert!(!m.prepare(1.05, 1e-3, &x), "interval");
        assert!(m.prepare(1.0995, 1e-3, &x), "within the tolerance");
    }
}

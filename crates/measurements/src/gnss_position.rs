//! GNSS position measurement with the antenna lever arm (SPEC §4, paper eq. 8).
//!
//! r_antenna = r_imu + D_R⁻¹ C_b^n l^b; the residual in N, E, D metres, with D_R taken at the
//! IMU position as in KF-GINS, is y = D_R (r_gnss − r̂_imu) − C_b^n l^b, and with x_true = x̂ ⊕ δx (C_true = exp(φ×) Ĉ):
//! h(x̂ ⊕ δx) ≈ h(x̂) + δr − (Ĉ l^b)× φ, so H = [I₃ (pos), −(C_b^n l^b)× (att)].
//! R = diag(σ_N², σ_E², σ_D²) from the receiver's std (floored by the reader), scaled by
//! `std_scale`, or fixed by `std_m`.

use crate::{
    gate_from, validate_gate, validate_positive, validate_vec3, InsMeasurement, SensorData, Series,
    SeriesCursor,
};
use estimator_core::{BlockId, Gate, Linearization, Measurement, MeasurementError, StateLayout};
use ins_models::earth::ned_difference;
use ins_models::rotation::skew;
use ins_models::state::{names, InsState};
use ins_models::GnssFix;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

fn default_scale() -> f64 {
    1.0
}

/// GNSS antenna position update.
///
/// ```
/// use measurements::GnssPosition;
/// let m: GnssPosition = yaml_serde::from_str("lever_arm_m: [0.1, 0.0, -1.2]\ngate_probability: 0.9999").unwrap();
/// assert_eq!(m.lever_arm_m, [0.1, 0.0, -1.2]);
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssPosition {
    /// Antenna position in the body frame, forward-right-down (m).
    #[serde(default)]
    pub lever_arm_m: [f64; 3],
    /// Factor applied to the receiver's standard deviations.
    #[serde(default = "default_scale")]
    pub std_scale: f64,
    /// Fixed N, E, D standard deviations (m) replacing the receiver's.
    #[serde(default)]
    pub std_m: Option<[f64; 3]>,
    /// χ² gate probability (e.g. 0.9999); no gating when absent.
    #[serde(default)]
    pub gate_probability: Option<f64>,
    /// Re-acquire after this many consecutive gate rejections that agree among themselves
    /// but not with the filter (the filter is then taken to be wrong: the covariance of what
    /// the fixes observe is inflated and the update applied); default
    /// [`crate::DEFAULT_REACQUIRE_AFTER`], 0 = never.
    #[serde(default)]
    pub gate_reacquire_after: Option<u32>,
    /// Absolute bound on each N, E, D residual (m): a fix farther from the prediction is
    /// rejected whatever the χ² gate says (with a large covariance the gate lets a 25 m
    /// spike through); no bound when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_residual_m: Option<f64>,
    #[serde(skip)]
    rt: Runtime,
}

#[derive(Debug, Clone, Default)]
struct Runtime {
    cursor: SeriesCursor<GnssFix>,
    staged: Option<GnssFix>,
    blocks: Vec<BlockId>,
}

impl GnssPosition {
    /// A GNSS position measurement over `fixes` with the given lever arm and no gating.
    pub fn new(lever_arm_m: [f64; 3], fixes: Series<GnssFix>) -> Self {
        let mut m = Self {
            lever_arm_m,
            std_scale: 1.0,
            std_m: None,
            gate_probability: None,
            gate_reacquire_after: None,
            max_residual_m: None,
            rt: Runtime::default(),
        };
        m.rt.cursor = SeriesCursor::open(&fixes);
        m
    }

    /// Stages one fix directly (for tests and interactive use).
    pub fn stage(&mut self, fix: GnssFix) {
        self.rt.staged = Some(fix);
    }

    fn lever(&self) -> Vector3<f64> {
        Vector3::from(self.lever_arm_m)
    }
}

impl Measurement<InsState> for GnssPosition {
    fn name(&self) -> &str {
        "gnss_position"
    }

    fn dim(&self) -> usize {
        3
    }

    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        self.rt.blocks = vec![layout.require(names::POS)?, layout.require(names::ATT)?];
        Ok(())
    }

    fn blocks(&self) -> &[BlockId] {
        &self.rt.blocks
    }

    fn gate(&self) -> Gate {
        gate_from(self.gate_probability, self.gate_reacquire_after)
    }

    fn max_residual(&self) -> Option<f64> {
        self.max_residual_m
    }

    fn next_time(&self) -> Option<f64> {
        self.rt.cursor.next_time()
    }

    fn prepare(&mut self, t_s: f64, tol_s: f64, _x: &InsState) -> bool {
        let rt = &mut self.rt;
        rt.staged = rt.cursor.take(t_s, tol_s);
        // A read error is reported by `linearize`.
        rt.staged.is_some() || rt.cursor.error().is_some()
    }

    fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
        self.rt.cursor.check()?;
        let fix = self.rt.staged.ok_or_else(|| MeasurementError::Data("no GNSS fix staged".into()))?;
        let lever_n = x.c_bn() * self.lever();
        let y = ned_difference(&x.pva.pos, &fix.pos) - lever_n;
        let h_att = -skew(&lever_n);
        for i in 0..3 {
            lin.residual[i] = y[i];
            for j in 0..3 {
                lin.h[(i, j)] = if i == j { 1.0 } else { 0.0 };
                lin.h[(i, 3 + j)] = h_att[(i, j)];
            }
        }
        let sigma = match self.std_m {
            Some(s) => s,
            None => (fix.pos_std_m * self.std_scale).into(),
        };
        lin.set_r_diagonal(&sigma);
        Ok(())
    }
}

#[typetag::serde(name = "gnss_position")]
impl InsMeasurement for GnssPosition {
    fn validate(&self) -> Result<(), String> {
        validate_vec3("lever_arm_m", &self.lever_arm_m)?;
        validate_positive("std_scale", self.std_scale)?;
        if let Some(s) = self.std_m {
            for v in s {
                validate_positive("std_m", v)?;
            }
        }
        validate_gate("gate_probability", self.gate_probability)?;
        crate::validate_bound("max_residual_m", self.max_residual_m)
    }

    fn attach(&mut self, data: &SensorData) -> Result<(), MeasurementError> {
        if data.gnss.is_empty() {
            return Err(MeasurementError::Config(
                "gnss_position needs a 'gnss' data source with at least one fix".into(),
            ));
        }
        self.rt.cursor = SeriesCursor::open(&data.gnss);
        self.rt.cursor.check()
    }
}

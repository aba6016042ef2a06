//! GNSS velocity measurement with the antenna lever arm (SPEC §4).
//!
//! v_antenna = v^n + C_b^n (ω_ib^b × l^b) − ω_in^n × (C_b^n l^b); residual y = v_gnss − v̂_antenna.
//! With x_true = x̂ ⊕ δx and ω_ib^b = (ω̃ − b_g)/(1 + s_g):
//!
//! - H_vel = I₃ + (Cl)× ∂ω_in/∂v, H_pos = (Cl)× ∂ω_in/∂r (both ≈ |l|/R, kept for exactness);
//! - H_att = −(C(ω×l))× + (ω_in×)(Cl)×  (from C_true = exp(φ×)Ĉ);
//! - H_bg = C (l×) diag(1/(1+s_g)), H_sg = C (l×) diag(ω_i/(1+s_{g,i}))  (∂ω/∂b = −diag(1/(1+s)));

use crate::{gate_from, validate_gate, validate_positive, validate_vec3, SensorData, SeriesCursor};
use estimator_core::{BlockId, Gate, Linearization, Measurement, MeasurementError, StateLayout};
use ins_models::earth::{d_omega_in_d_pos, d_omega_in_d_vel, omega_en_n};
use ins_models::rotation::skew;
use ins_models::state::{names, InsState};
use ins_models::GnssFix;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Velocity std (m/s, each axis) used for a fix whose file gives none, when `std_mps` is not
/// set.
pub const DEFAULT_STD_MPS: f64 = 0.1;

fn default_scale() -> f64 {
    1.0
}

/// GNSS antenna velocity update (uses the fixes that carry a velocity).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssVelocity {
    /// Antenna position in the body frame, forward-right-down (m).
    #[serde(default)]
    pub lever_arm_m: [f64; 3],
    /// Factor applied to the receiver's velocity standard deviations.
    #[serde(default = "default_scale")]
    pub std_scale: f64,
    /// Fixed N, E, D standard deviations (m/s) replacing the receiver's.
    #[serde(default)]
    pub std_mps: Option<[f64; 3]>,
    /// χ² gate probability; no gating when absent.
    #[serde(default)]
    pub gate_probability: Option<f64>,
    /// Re-acquire after this many consecutive gate rejections that agree among themselves
    /// but not with the filter (the filter is then taken to be wrong: the covariance of what
    /// the fixes observe is inflated and the update applied); default
    /// [`crate::DEFAULT_REACQUIRE_AFTER`], 0 = never.
    #[serde(default)]
    pub gate_reacquire_after: Option<u32>,
    /// Absolute bound on each N, E, D residual (m/s): a fix farther from the prediction is
    /// rejected whatever the χ² gate says (with a large covariance the gate lets a 25 m
    /// spike through); no bound when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_residual_mps: Option<f64>,
    #[serde(skip)]
    rt: Runtime,
}

#[derive(Debug, Clone, Default)]
struct Runtime {
    /// Over the fixes that carry a velocity.
    cursor: SeriesCursor<GnssFix>,
    staged: Option<(Vector3<f64>, Vector3<f64>)>,
    blocks: Vec<BlockId>,
    has_bg: bool,
    has_sg: bool,
}

impl GnssVelocity {
    /// A GNSS velocity measurement with the given lever arm (data attached later).
    pub fn new(lever_arm_m: [f64; 3]) -> Self {
        Self {
            lever_arm_m,
            std_scale: 1.0,
            std_mps: None,
            gate_probability: None,
            gate_reacquire_after: None,
            max_residual_mps: None,
            rt: Runtime::default(),
        }
    }

    /// Stages a velocity and its std directly (tests, interactive use).
    pub fn stage(&mut self, vel_n: Vector3<f64>, std_mps: Vector3<f64>) {
        self.rt.staged = Some((vel_n, std_mps));
    }
}

impl Measurement<InsState> for GnssVelocity {
    fn name(&self) -> &str {
        "gnss_velocity"
    }

    fn dim(&self) -> usize {
        3
    }

    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        let mut blocks =
            vec![layout.require(names::VEL)?, layout.require(names::ATT)?, layout.require(names::POS)?];
        self.rt.has_bg = false;
        self.rt.has_sg = false;
        if let Some(b) = layout.find(names::GYRO_BIAS) {
            blocks.push(b);
            self.rt.has_bg = true;
        }
        if let Some(b) = layout.find(names::GYRO_SCALE) {
            blocks.push(b);
            self.rt.has_sg = true;
        }
        self.rt.blocks = blocks;
        Ok(())
    }

    fn blocks(&self) -> &[BlockId] {
        &self.rt.blocks
    }

    fn gate(&self) -> Gate {
        gate_from(self.gate_probability, self.gate_reacquire_after)
    }

    fn max_residual(&self) -> Option<f64> {
        self.max_residual_mps
    }

    fn next_time(&self) -> Option<f64> {
        self.rt.cursor.next_time()
    }

    fn prepare(&mut self, t_s: f64, tol_s: f64, _x: &InsState) -> bool {
        let rt = &mut self.rt;
        rt.staged = rt
            .cursor
            .take(t_s, tol_s)
            .and_then(|f| Some((f.vel_n?, f.vel_std_mps.unwrap_or(Vector3::repeat(DEFAULT_STD_MPS)))));
        // A read error is reported by `linearize`.
        rt.staged.is_some() || rt.cursor.error().is_some()
    }

    fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
        self.rt.cursor.check()?;
        let (z, std) =
            self.rt.staged.ok_or_else(|| MeasurementError::Data("no GNSS velocity staged".into()))?;
        let c = x.c_bn();
        let l = Vector3::from(self.lever_arm_m);
        let w_ib = x.omega_ib_b();
        let w_in = x.omega_ie_n() + omega_en_n(&x.pva.pos, &x.pva.vel_n);
        let cl = c * l;
        let c_wl = c * w_ib.cross(&l);
        let v_ant = x.pva.vel_n + c_wl - w_in.cross(&cl);
        let y = z - v_ant;
        let h_att = -skew(&c_wl) + skew(&w_in) * skew(&cl);
        let c_lx = c * skew(&l);
        let s = x.imu_errors.gyro_scale;
        let h_bg = c_lx
            * Matrix3::from_diagonal(&Vector3::new(1.0 / (1.0 + s.x), 1.0 / (1.0 + s.y), 1.0 / (1.0 + s.z)));
        let h_sg = c_lx * Matrix3::from_diagonal(&w_ib.component_div(&(Vector3::repeat(1.0) + s)));
        let h_vel = Matrix3::identity() + skew(&cl) * d_omega_in_d_vel(&x.pva.pos);
        let h_pos = skew(&cl) * d_omega_in_d_pos(&x.pva.pos, &x.pva.vel_n);
        for i in 0..3 {
            lin.residual[i] = y[i];
            for j in 0..3 {
                lin.h[(i, j)] = h_vel[(i, j)];
                lin.h[(i, 3 + j)] = h_att[(i, j)];
                lin.h[(i, 6 + j)] = h_pos[(i, j)];
            }
            let mut col = 9;
            if self.rt.has_bg {
                for j in 0..3 {
                    lin.h[(i, col + j)] = h_bg[(i, j)];
                }
                col += 3;
            }
            if self.rt.has_sg {
                for j in 0..3 {
                    lin.h[(i, col + j)] = h_sg[(i, j)];
                }
            }
        }
        let sigma = match self.std_mps {
            Some(s) => s,
            None => (std * self.std_scale).into(),
        };
        lin.set_r_diagonal(&sigma);
        Ok(())
    }
}

crate::register_measurement! {
    name: "gnss_velocity",
    example: "gnss_velocity: { lever_arm_m: [0.1, -0.2, -0.8], gate_probability: 0.9999 }",
    impl InsMeasurement for GnssVelocity {
        fn validate(&self) -> Result<(), String> {
            validate_vec3("lever_arm_m", &self.lever_arm_m)?;
            validate_positive("std_scale", self.std_scale)?;
            if let Some(s) = self.std_mps {
                for v in s {
                    validate_positive("std_mps", v)?;
                }
            }
            validate_gate("gate_probability", self.gate_probability)?;
            crate::validate_bound("max_residual_mps", self.max_residual_mps)
        }

        fn gnss_lever_arm_m(&self) -> Option<[f64; 3]> {
            Some(self.lever_arm_m)
        }

        fn attach(&mut self, data: &SensorData) -> Result<(), MeasurementError> {
            self.rt.cursor = SeriesCursor::open_where(&data.gnss, |f: &GnssFix| f.vel_n.is_some());
            self.rt.cursor.check()?;
            if self.rt.cursor.next_time().is_none() {
                return Err(MeasurementError::Config(
                    "gnss_velocity needs a 'gnss' data source with velocities (none of its fixes has one)".into(),
                ));
            }
            Ok(())
        }
    }
}

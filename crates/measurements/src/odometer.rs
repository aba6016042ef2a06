//! Odometer / OBD-II forward speed, optionally with an estimated scale-factor error (SPEC §3
//! extra blocks, §4; Groves 2013 §16.3; Niu et al.; Shin 2005).
//!
//! # Model
//!
//! With v^v the vehicle-frame velocity of the odometer's reference point, exactly as in the
//! NHC (`crate::nhc`: v^v = C_b^v (C_n^b v^n + ω_nb^b × l), own `lever_arm_m` and
//! `mount_rpy_deg`, C_b^v = euler_to_dcm(mount)ᵀ) and k the odometer scale-factor error:
//!
//! > h(x) = (1 + k) v^v_x,   y = z − h(x̂).
//!
//! k is the nominal value of the extra block `odo_scale` (dim 1, added through
//! [`extra_blocks`](crate::InsMeasurement::extra_blocks), additive retraction, random walk) when
//! `estimate_scale: true`, and 0 otherwise.
//!
//! # Jacobian
//!
//! H = (1 + k) · row x of [∂v^v/∂δv, ∂v^v/∂φ, ∂v^v/∂δb_g, ∂v^v/∂δs_g] (the NHC partials, see
//! `crate::nhc`) and ∂h/∂δk = v^v_x.
//!
//! # Time offset (latency) state (optional)
//!
//! `estimate_time_offset: true` adds the block `odo_time_offset` (dim 1, 1σ
//! `time_offset_std_s`; a random constant, or a random walk of density
//! `time_offset_random_walk_s_per_sqrt_s` when that is > 0), the analogue of the GNSS
//! `gnss_time_offset` (`crate::gnss_position`). Same sign convention: the speed tagged t was
//! measured at t − τ (τ > 0: the tags are late, the speed lags; τ < 0: it leads; the
//! simulator's `odometer.latency_s` is this τ). To first order in τ,
//!
//! > z(t) = v^v_x(t − τ) ≈ v^v_x(t) − τ a^v_x(t),  h(x, τ) = (1 + k)(v^v_x − τ a^v_x),
//!
//! with a^v = C_b^v a^b and a^b = d(C_n^b v^n)/dt from the compensated specific force, gravity
//! and the nominal state (`crate::body_acceleration`, from the mechanization's velocity
//! equation, SPEC §2); the lever-arm term d(ω_nb × l)/dt = ω̇_nb × l is neglected (it needs a
//! differentiated gyro; 0.05 m/s at τ = 0.5 s, l = 1 m, ω̇ = 0.1 rad/s²). Then
//! ∂h/∂τ = −(1 + k) a^v_x, ∂h/∂δk = v^v_x − τ a^v_x, and every other block gets
//! (1 + k)(∂v^v_x − τ ∂a^v_x), the acceleration's partials adding the accelerometer bias and
//! scale blocks and the position (gravity's height dependence; `crate::body_acceleration`). The offset is observable only while the
//! speed changes (H_τ = 0 at a constant speed), so its σ stays at the prior on a steady drive.
//! The first-order model holds while |τ| is small against the time scale of the speed changes
//! (≈ 1 s for a car): keep |τ| ≲ 0.5 s.
//!
//! # Time-tag noise
//!
//! A speed whose time tag errs by δt, independent from sample to sample (a logger that samples
//! somewhere inside each output interval, 1σ `time_tag_std_s`), differs from the model by
//! δz ≈ −a^v_x δt, with a^v_x the forward acceleration (`crate::body_acceleration`): it enters
//! the noise,
//!
//! > σ² = std_mps² + (a^v_x σ_t)²,
//!
//! so a speed read while braking at 3 m/s² with σ_t = 0.3 s weighs as 0.92 m/s instead of
//! 0.2 m/s. A latency common to all samples is the time-offset state's (above); the two can be
//! combined. For samples known only to fall somewhere in an interval Δt, σ_t = Δt/√12.
//!
//! # Data
//!
//! The speeds (`SensorData.speed`) are time-stamped; [`next_time`](Measurement::next_time)
//! makes the filter split the IMU interval at their epochs. OBD speeds are unsigned and
//! quantised: samples below `min_speed_mps` (or not finite) are skipped, and the measured speed
//! takes the sign of the predicted forward speed when the vehicle is clearly reversing
//! (predicted v^v_x < −`min_speed_mps`); otherwise it counts as forward.

use crate::body_acceleration::BodyAcceleration;
use crate::nhc::{mount_dcm, put_row, validate_non_negative, GyroBlocks, VehicleVelocity};
use crate::{gate_from, validate_gate, validate_positive, validate_vec3, SensorData, SeriesCursor};
use estimator_core::{BlockId, Gate, Linearization, Measurement, MeasurementError, StateLayout};
use ins_models::state::{names, ExtraBlockSpec, ExtraProcess, InsState};
use ins_models::SpeedSample;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Name of the odometer scale-factor block.
pub const ODO_SCALE: &str = "odo_scale";

/// Name of the odometer time-offset block (`estimate_time_offset`).
pub const TIME_OFFSET_BLOCK: &str = "odo_time_offset";

fn default_offset_std() -> f64 {
    0.5
}

fn default_std() -> f64 {
    0.1
}

fn default_min_speed() -> f64 {
    0.3
}

fn default_scale_std() -> f64 {
    0.01
}

fn default_scale_rw() -> f64 {
    1e-5
}

/// Forward-speed update from an odometer (YAML name `odometer`).
///
/// ```
/// use measurements::Odometer;
/// use measurements::InsMeasurement;
/// let m: Odometer = yaml_serde::from_str("estimate_scale: true\nscale_std: 0.02").unwrap();
/// let spec = &m.extra_blocks()[0];
/// assert_eq!((spec.name.as_str(), spec.initial_std[0]), ("odo_scale", 0.02));
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Odometer {
    /// 1σ of the speed (m/s).
    #[serde(default = "default_std")]
    pub std_mps: f64,
    /// Speeds below this are skipped (m/s).
    #[serde(default = "default_min_speed")]
    pub min_speed_mps: f64,
    /// Lever arm from the IMU centre to the odometer's reference point, body FRD (m).
    #[serde(default)]
    pub lever_arm_m: [f64; 3],
    /// ZYX Euler angles of the vehicle frame relative to the IMU body frame (deg).
    #[serde(default)]
    pub mount_rpy_deg: [f64; 3],
    /// Estimate the scale-factor error in an extra `odo_scale` block.
    #[serde(default)]
    pub estimate_scale: bool,
    /// Initial 1σ of the scale-factor error (-).
    #[serde(default = "default_scale_std")]
    pub scale_std: f64,
    /// Random-walk density of the scale-factor error (1/√s).
    #[serde(default = "default_scale_rw")]
    pub scale_random_walk_per_sqrt_s: f64,
    /// Estimate the offset of the speed time tags in the block `odo_time_offset` (module docs).
    #[serde(default)]
    pub estimate_time_offset: bool,
    /// Initial 1σ of the time offset (s).
    #[serde(default = "default_offset_std")]
    pub time_offset_std_s: f64,
    /// Random-walk density of the time offset (s/√s); 0 (the default): a random constant.
    #[serde(default)]
    pub time_offset_random_walk_s_per_sqrt_s: f64,
    /// 1σ of the time tags' own error, independent from sample to sample (s); 0 (the
    /// default): exact tags. The speed's σ then grows with the acceleration (module docs,
    /// "Time-tag noise").
    #[serde(default)]
    pub time_tag_std_s: f64,
    /// χ² gate probability; no gating when absent.
    #[serde(default)]
    pub gate_probability: Option<f64>,
    /// Re-acquire after this many consecutive gate rejections that agree among themselves
    /// but not with the filter; default [`crate::DEFAULT_REACQUIRE_AFTER`], 0 = never.
    #[serde(default)]
    pub gate_reacquire_after: Option<u32>,
    #[serde(skip)]
    rt: Runtime,
}

#[derive(Debug, Clone, Default)]
struct Runtime {
    cursor: SeriesCursor<SpeedSample>,
    /// The signed speed to apply (m/s).
    staged: Option<f64>,
    blocks: Vec<BlockId>,
    gyro: GyroBlocks,
    scale: Option<BlockId>,
    /// The time-offset block with the accelerometer error blocks its H needs.
    offset: Option<OffsetBlocks>,
}

/// The blocks of the time-offset state's columns: accelerometer bias and scale (when the
/// layout has them), the position (gravity's height dependence) and the offset itself, in that
/// order after the others.
#[derive(Debug, Clone, Copy)]
struct OffsetBlocks {
    id: BlockId,
    accel_bias: bool,
    accel_scale: bool,
}

impl Default for Odometer {
    fn default() -> Self {
        Self {
            std_mps: default_std(),
            min_speed_mps: default_min_speed(),
            lever_arm_m: [0.0; 3],
            mount_rpy_deg: [0.0; 3],
            estimate_scale: false,
            scale_std: default_scale_std(),
            scale_random_walk_per_sqrt_s: default_scale_rw(),
            estimate_time_offset: false,
            time_offset_std_s: default_offset_std(),
            time_offset_random_walk_s_per_sqrt_s: 0.0,
            time_tag_std_s: 0.0,
            gate_probability: None,
            gate_reacquire_after: None,
            rt: Runtime::default(),
        }
    }
}

impl Odometer {
    /// An odometer with the given lever arm (m) and mount angles (deg), estimating its scale
    /// factor or not; other keys at their defaults.
    pub fn new(lever_arm_m: [f64; 3], mount_rpy_deg: [f64; 3], estimate_scale: bool) -> Self {
        Self { lever_arm_m, mount_rpy_deg, estimate_scale, ..Self::default() }
    }

    /// The same with the time-offset state switched on or off.
    pub fn with_time_offset(mut self, estimate: bool) -> Self {
        self.estimate_time_offset = estimate;
        self
    }

    /// Stages a signed forward speed directly (tests, interactive use).
    pub fn stage(&mut self, speed_mps: f64) {
        self.rt.staged = Some(speed_mps);
    }

    /// σ of the speed with the time-tag noise: √(std_mps² + (a^v_x σ_t)²) (module docs).
    fn speed_std_mps(&self, x: &InsState) -> f64 {
        if self.time_tag_std_s > 0.0 {
            self.speed_std_mps_at(BodyAcceleration::at(x, &mount_dcm(&self.mount_rpy_deg)).a.x)
        } else {
            self.std_mps
        }
    }

    /// The same for a known forward acceleration a^v_x (m/s²).
    fn speed_std_mps_at(&self, accel_mps2: f64) -> f64 {
        self.std_mps.hypot(accel_mps2 * self.time_tag_std_s)
    }

    fn vehicle_velocity(&self, x: &InsState) -> VehicleVelocity {
        VehicleVelocity::at(x, &mount_dcm(&self.mount_rpy_deg), &Vector3::from(self.lever_arm_m))
    }

    fn scale(&self, x: &InsState) -> Result<f64, MeasurementError> {
        match self.rt.scale {
            None => Ok(0.0),
            Some(id) => Self::scalar(x, id, ODO_SCALE),
        }
    }

    /// The nominal value of a one-dimensional extra block.
    fn scalar(x: &InsState, id: BlockId, name: &str) -> Result<f64, MeasurementError> {
        x.extra
            .value(id)
            .and_then(|v| v.first().copied())
            .ok_or_else(|| MeasurementError::Data(format!("the state has no '{name}' value")))
    }
}

impl Measurement<InsState> for Odometer {
    fn name(&self) -> &str {
        "odometer"
    }

    fn dim(&self) -> usize {
        1
    }

    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        let mut blocks = vec![layout.require(names::VEL)?, layout.require(names::ATT)?];
        self.rt.gyro = GyroBlocks::bind(layout, &mut blocks);
        let scalar = |name: &str| {
            let id = layout.require(name)?;
            if layout.block(id).dim != 1 {
                return Err(MeasurementError::Config(format!("block '{name}' must have dimension 1")));
            }
            Ok(id)
        };
        self.rt.scale = None;
        if self.estimate_scale {
            let id = scalar(ODO_SCALE)?;
            blocks.push(id);
            self.rt.scale = Some(id);
        }
        self.rt.offset = None;
        if self.estimate_time_offset {
            let mut push = |name: &str| layout.find(name).map(|b| blocks.push(b)).is_some();
            let (accel_bias, accel_scale) = (push(names::ACCEL_BIAS), push(names::ACCEL_SCALE));
            blocks.push(layout.require(names::POS)?);
            let id = scalar(TIME_OFFSET_BLOCK)?;
            blocks.push(id);
            self.rt.offset = Some(OffsetBlocks { id, accel_bias, accel_scale });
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

    fn next_time(&self) -> Option<f64> {
        self.rt.cursor.next_time()
    }

    fn prepare(&mut self, t_s: f64, tol_s: f64, x: &InsState) -> bool {
        let rt = &mut self.rt;
        let speed = rt.cursor.take(t_s, tol_s).map(|s| s.speed_mps);
        self.rt.staged = match speed {
            Some(s) if s.is_finite() && s.abs() >= self.min_speed_mps => {
                let reversing = self.vehicle_velocity(x).v.x < -self.min_speed_mps;
                Some(if reversing { -s.abs() } else { s.abs() })
            }
            _ => None,
        };
        // A read error is reported by `linearize`.
        self.rt.staged.is_some() || self.rt.cursor.error().is_some()
    }

    fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
        self.rt.cursor.check()?;
        let z = self.rt.staged.ok_or_else(|| MeasurementError::Data("no speed staged".into()))?;
        let k = self.scale(x)?;
        let vv = self.vehicle_velocity(x);
        let Some(off) = self.rt.offset else {
            lin.residual[0] = z - (1.0 + k) * vv.v.x;
            vv.write_row(&self.rt.gyro, 0, 1.0 + k, &mut lin.h, 0);
            if self.rt.scale.is_some() {
                lin.h[(0, 6 + self.rt.gyro.cols())] = vv.v.x;
            }
            lin.set_r_diagonal(&[self.speed_std_mps(x)]);
            return Ok(());
        };
        // h = (1 + k)(v^v_x − τ a^v_x) (module docs).
        let tau = Self::scalar(x, off.id, TIME_OFFSET_BLOCK)?;
        let acc = BodyAcceleration::at(x, &mount_dcm(&self.mount_rpy_deg));
        let speed = vv.v.x - tau * acc.a.x;
        lin.residual[0] = z - (1.0 + k) * speed;
        let s = 1.0 + k;
        put_row(&mut lin.h, 0, 0, &((vv.d_vel.row(0) - acc.d_vel.row(0) * tau) * s));
        put_row(&mut lin.h, 0, 3, &((vv.d_att.row(0) - acc.d_att.row(0) * tau) * s));
        let mut col = 6;
        for (on, d_v, d_a) in
            [(self.rt.gyro.bias, &vv.d_bg, &acc.d_bg), (self.rt.gyro.scale, &vv.d_sg, &acc.d_sg)]
        {
            if on {
                put_row(&mut lin.h, 0, col, &((d_v.row(0) - d_a.row(0) * tau) * s));
                col += 3;
            }
        }
        if self.rt.scale.is_some() {
            lin.h[(0, col)] = speed;
            col += 1;
        }
        for (on, d_a) in [(off.accel_bias, &acc.d_ba), (off.accel_scale, &acc.d_sa)] {
            if on {
                put_row(&mut lin.h, 0, col, &(d_a.row(0) * (-tau * s)));
                col += 3;
            }
        }
        put_row(&mut lin.h, 0, col, &(acc.d_pos.row(0) * (-tau * s)));
        lin.h[(0, col + 3)] = -s * acc.a.x;
        lin.set_r_diagonal(&[self.speed_std_mps_at(acc.a.x)]);
        Ok(())
    }
}

crate::register_measurement! {
    name: "odometer",
    example: "odometer: { std_mps: 0.1, estimate_scale: true, estimate_time_offset: true, time_offset_std_s: 0.3, time_tag_std_s: 0.3 }",
    impl InsMeasurement for Odometer {
        fn validate(&self) -> Result<(), String> {
            validate_positive("std_mps", self.std_mps)?;
            validate_non_negative("min_speed_mps", self.min_speed_mps)?;
            validate_vec3("lever_arm_m", &self.lever_arm_m)?;
            validate_vec3("mount_rpy_deg", &self.mount_rpy_deg)?;
            validate_positive("scale_std", self.scale_std)?;
            validate_non_negative("scale_random_walk_per_sqrt_s", self.scale_random_walk_per_sqrt_s)?;
            validate_positive("time_offset_std_s", self.time_offset_std_s)?;
            validate_non_negative(
                "time_offset_random_walk_s_per_sqrt_s",
                self.time_offset_random_walk_s_per_sqrt_s,
            )?;
            validate_non_negative("time_tag_std_s", self.time_tag_std_s)?;
            validate_gate("gate_probability", self.gate_probability)
        }

        fn attach(&mut self, data: &SensorData) -> Result<(), MeasurementError> {
            if data.speed.is_empty() {
                return Err(MeasurementError::Config(
                    "odometer needs a 'speed' data source with at least one sample".into(),
                ));
            }
            self.rt.cursor = SeriesCursor::open(&data.speed);
            self.rt.cursor.check()?;
            Ok(())
        }

        fn extra_blocks(&self) -> Vec<ExtraBlockSpec> {
            let mut specs = Vec::new();
            if self.estimate_scale {
                specs.push(ExtraBlockSpec {
                    name: ODO_SCALE.to_string(),
                    initial: vec![0.0],
                    initial_std: vec![self.scale_std],
                    process: ExtraProcess::RandomWalk { density_per_sqrt_s: self.scale_random_walk_per_sqrt_s },
                });
            }
            if self.estimate_time_offset {
                let rw = self.time_offset_random_walk_s_per_sqrt_s;
                specs.push(ExtraBlockSpec {
                    name: TIME_OFFSET_BLOCK.to_string(),
                    initial: vec![0.0],
                    initial_std: vec![self.time_offset_std_s],
                    process: if rw > 0.0 {
                        ExtraProcess::RandomWalk { density_per_sqrt_s: rw }
                    } else {
                        ExtraProcess::RandomConstant
                    },
                });
            }
            specs
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nhc::tests::level_state;
    use crate::InsMeasurement;
    use ins_models::state::ExtraStates;

    #[test]
    fn residual_with_scale_factor_and_lever_arm() {
        // Heading east at 10 m/s, yawing right at 0.2 rad/s; odometer point 0.5 m to the right
        // of the IMU: ω × l = (0, 0, 0.2) × (0, 0.5, 0) = (−0.1, 0, 0), forward speed 9.9.
        let (mut layout, mut x) =
            level_state(Vector3::new(0.0, 10.0, 0.0), 90.0, Vector3::new(0.0, 0.0, 0.2));
        let m0 = Odometer::new([0.0, 0.5, 0.0], [0.0; 3], true);
        x.extra = ExtraStates::add_to(&mut layout, m0.extra_blocks()).unwrap();
        x.extra.values[0][0] = 0.02;
        let mut m = m0;
        m.bind(&layout).unwrap();
        m.stage(10.0);
        let mut lin = Linearization::new(1, 13);
        m.linearize(&x, &mut lin).unwrap();
        let expected = 10.0 - 1.02 * 9.9;
        assert!((lin.residual[0] - expected).abs() < 1e-4, "{} vs {expected}", lin.residual[0]);
        assert!((lin.h[(0, 12)] - 9.9).abs() < 1e-4, "∂h/∂k = v_x");
        assert!((lin.r[(0, 0)] - 0.01).abs() < 1e-15);
    }

    #[test]
    fn time_offset_predicts_the_speed_tau_earlier() {
        // Level, north at 10 m/s, accelerating at 1.2 m/s² forward; speed tags early by 0.5 s
        // (τ = −0.5): the sample tagged t reads v(t + 0.5) = 10.6 m/s, h = 10 − τ·1.2.
        let (mut layout, mut x) = level_state(Vector3::new(10.0, 0.0, 0.0), 0.0, Vector3::zeros());
        let g = ins_models::earth::gravity(x.pva.pos.lat_rad, x.pva.pos.h_m);
        x.imu_raw.dvel_mps = Vector3::new(1.2, 0.0, -g) * x.imu_raw.dt_s;
        let m0 = Odometer::default().with_time_offset(true);
        x.extra = ExtraStates::add_to(&mut layout, m0.extra_blocks()).unwrap();
        x.extra.values[0][0] = -0.5;
        let mut m = m0;
        m.bind(&layout).unwrap();
        m.stage(10.6);
        let n = layout.dim();
        let mut lin = Linearization::new(1, n);
        m.linearize(&x, &mut lin).unwrap();
        // Coriolis and transport rate: ≈ 10⁻³ m/s² at 10 m/s.
        assert!(lin.residual[0].abs() < 2e-3, "{}", lin.residual[0]);
        let cols: usize = m.blocks().iter().map(|b| layout.block(*b).dim).sum();
        assert!((lin.h[(0, cols - 1)] + 1.2).abs() < 2e-3, "∂h/∂τ = −a_x: {}", lin.h[(0, cols - 1)]);
        // The offset alone changes nothing at a constant speed.
        x.imu_raw.dvel_mps = Vector3::new(0.0, 0.0, -g) * x.imu_raw.dt_s;
        m.stage(10.0);
        m.linearize(&x, &mut lin).unwrap();
        assert!(lin.residual[0].abs() < 2e-3 && lin.h[(0, cols - 1)].abs() < 2e-3);
    }

    #[test]
    fn time_tag_noise_grows_the_sigma_with_the_acceleration() {
        // Level, north at 10 m/s, braking at 3 m/s²: σ² = 0.2² + (3 · 0.3)² with or without the
        // offset state; at a constant speed, or with exact tags, σ stays 0.2.
        let (layout, mut x) = level_state(Vector3::new(10.0, 0.0, 0.0), 0.0, Vector3::zeros());
        let g = ins_models::earth::gravity(x.pva.pos.lat_rad, x.pva.pos.h_m);
        let braking = Vector3::new(-3.0, 0.0, -g) * x.imu_raw.dt_s;
        let constant = Vector3::new(0.0, 0.0, -g) * x.imu_raw.dt_s;
        let expected = 0.2f64.powi(2) + (3.0f64 * 0.3).powi(2);
        for offset in [false, true] {
            let m0: Odometer = yaml_serde::from_str("std_mps: 0.2\ntime_tag_std_s: 0.3").unwrap();
            let m0 = m0.with_time_offset(offset);
            let mut lay = layout.clone();
            x.extra = ExtraStates::add_to(&mut lay, m0.extra_blocks()).unwrap();
            let mut m = m0;
            m.bind(&lay).unwrap();
            let mut lin = Linearization::new(1, lay.dim());
            for (dv, r) in [(braking, expected), (constant, 0.04)] {
                x.imu_raw.dvel_mps = dv;
                m.stage(10.0);
                m.linearize(&x, &mut lin).unwrap();
                // Coriolis and transport rate: ≈ 10⁻³ m/s² at 10 m/s.
                assert!((lin.r[(0, 0)] - r).abs() < 5e-3, "offset {offset}: R {} vs {r}", lin.r[(0, 0)]);
            }
            let mut exact = m.clone();
            exact.time_tag_std_s = 0.0;
            x.imu_raw.dvel_mps = braking;
            exact.linearize(&x, &mut lin).unwrap();
            assert_eq!(lin.r[(0, 0)], 0.2 * 0.2, "exact tags: R is std_mps²");
        }
        let bad: Odometer = yaml_serde::from_str("time_tag_std_s: -0.1").unwrap();
        assert!(bad.validate().unwrap_err().contains("time_tag_std_s"));
    }

    #[test]
    fn time_offset_block_is_a_random_constant_or_a_random_walk() {
        let m: Odometer = yaml_serde::from_str("estimate_time_offset: true").unwrap();
        let spec = &m.extra_blocks()[0];
        assert_eq!((spec.name.as_str(), spec.initial_std.as_slice()), (TIME_OFFSET_BLOCK, &[0.5][..]));
        assert_eq!(spec.process, ExtraProcess::RandomConstant);
        let m: Odometer = yaml_serde::from_str(
            "estimate_scale: true\nestimate_time_offset: true\ntime_offset_std_s: 0.2\n\
             time_offset_random_walk_s_per_sqrt_s: 0.002",
        )
        .unwrap();
        let specs = m.extra_blocks();
        assert_eq!(specs.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(), [ODO_SCALE, TIME_OFFSET_BLOCK]);
        assert_eq!(specs[1].initial_std, [0.2]);
        assert_eq!(specs[1].process, ExtraProcess::RandomWalk { density_per_sqrt_s: 0.002 });
        for bad in ["time_offset_std_s: 0.0", "time_offset_random_walk_s_per_sqrt_s: -1.0"] {
            let m: Odometer = yaml_serde::from_str(bad).unwrap();
            let key = bad.split(':').next().unwrap_or_default();
            assert!(m.validate().unwrap_err().contains(key), "{bad}");
        }
        let (layout, _) = level_state(Vector3::zeros(), 0.0, Vector3::zeros());
        let mut m = Odometer::default().with_time_offset(true);
        assert!(m.bind(&layout).is_err(), "no odo_time_offset block in the layout");
    }

    #[test]
    fn data_driven_skips_slow_and_signs_reversing() {
        let (layout, mut x) = level_state(Vector3::new(5.0, 0.0, 0.0), 0.0, Vector3::zeros());
        let mut m = Odometer::default();
        m.bind(&layout).unwrap();
        assert!(m.extra_blocks().is_empty());
        let speed: Vec<SpeedSample> = [(1.0, 5.0), (2.0, 0.2), (3.0, f64::NAN), (4.0, 4.0)]
            .iter()
            .map(|&(t_s, speed_mps)| SpeedSample { t_s, speed_mps })
            .collect();
        m.attach(&SensorData { speed: speed.into(), ..Default::default() }).unwrap();
        assert_eq!(m.next_time(), Some(1.0));
        assert!(!m.prepare(0.5, 1e-3, &x));
        assert!(m.prepare(1.0005, 1e-3, &x));
        assert_eq!(m.rt.staged, Some(5.0));
        assert_eq!(m.next_time(), Some(2.0));
        assert!(!m.prepare(2.0, 1e-3, &x), "below min_speed_mps");
        assert!(!m.prepare(3.0, 1e-3, &x), "not finite");
        x.pva.vel_n = Vector3::new(-4.0, 0.0, 0.0);
        assert!(m.prepare(4.0, 1e-3, &x));
        assert_eq!(m.rt.staged, Some(-4.0), "reversing");
        assert_eq!(m.next_time(), None);
    }

    #[test]
    fn default_scale_block_and_min_speed() {
        let spec = &Odometer::new([0.0; 3], [0.0; 3], true).extra_blocks()[0];
        assert_eq!((spec.initial.as_slice(), spec.initial_std.as_slice()), (&[0.0][..], &[0.01][..]));
        assert_eq!(spec.process, ExtraProcess::RandomWalk { density_per_sqrt_s: 1e-5 });
        // 0.5 m/s is above the default 0.3 m/s floor; the sign follows the predicted forward
        // speed only below −0.3 m/s (standing: forward; exactly −0.3: forward; −0.31: reversing).
        let (layout, mut x) = level_state(Vector3::zeros(), 0.0, Vector3::zeros());
        let mut m = Odometer::default();
        m.bind(&layout).unwrap();
        let speed: Vec<SpeedSample> =
            (1..=3).map(|t| SpeedSample { t_s: f64::from(t), speed_mps: 0.5 }).collect();
        m.attach(&SensorData { speed: speed.into(), ..Default::default() }).unwrap();
        for (t, v_n, want) in [(1.0, 0.0, 0.5), (2.0, -0.3, 0.5), (3.0, -0.31, -0.5)] {
            x.pva.vel_n = Vector3::new(v_n, 0.0, 0.0);
            assert!(m.prepare(t, 1e-3, &x), "{t}");
            assert_eq!(m.rt.staged, Some(want), "predicted forward speed {v_n}");
        }
    }

    #[test]
    fn a_speed_at_the_floor_counts_and_an_infinite_one_does_not() {
        let (layout, x) = level_state(Vector3::new(0.3, 0.0, 0.0), 0.0, Vector3::zeros());
        let mut m = Odometer::default();
        m.bind(&layout).unwrap();
        let speed: Vec<SpeedSample> = [(1.0, 0.3), (2.0, f64::INFINITY), (3.0, -0.3)]
            .iter()
            .map(|&(t_s, speed_mps)| SpeedSample { t_s, speed_mps })
            .collect();
        m.attach(&SensorData { speed: speed.into(), ..Default::default() }).unwrap();
        assert!(m.prepare(1.0, 1e-3, &x), "exactly min_speed_mps counts");
        assert_eq!(m.rt.staged, Some(0.3));
        assert!(!m.prepare(2.0, 1e-3, &x), "an infinite speed is skipped");
        assert_eq!(m.rt.staged, None);
        assert!(m.prepare(3.0, 1e-3, &x), "|−0.3| counts, unsigned");
        assert_eq!(m.rt.staged, Some(0.3), "takes the sign of the forward prediction");
    }

    #[test]
    fn needs_speed_data_scale_block_and_valid_keys() {
        let (layout, _) = level_state(Vector3::zeros(), 0.0, Vector3::zeros());
        let mut m = Odometer::new([0.0; 3], [0.0; 3], true);
        assert!(m.bind(&layout).is_err(), "no odo_scale block in the layout");
        assert!(m.attach(&SensorData::default()).is_err());
        assert!(yaml_serde::from_str::<Odometer>("scale: 0.01").is_err());
        let bad: Odometer = yaml_serde::from_str("scale_std: 0.0").unwrap();
        assert!(bad.validate().unwrap_err().contains("scale_std"));
    }
}

//! IMU error models: grades as presets, explicit parameters, and the error process that turns
//! true increments into measured ones.
//!
//! Per axis, over one interval of length dt (SPEC §2 step 1, the inverse of the filter's
//! compensation Δθ = (Δθ̃ − b_g dt)/(1 + s_g)):
//!
//! Δθ̃ = (1 + s_g) Δθ + b_g dt + n_θ,   n_θ ~ N(0, (ARW)² dt),
//! Δṽ = (1 + s_a) Δv + b_a dt + n_v,   n_v ~ N(0, (VRW)² dt),
//!
//! with the biases first-order Gauss–Markov processes (initial value drawn from the steady
//! state std σ, then b_{k+1} = e^{−dt/τ} b_k + σ √(1 − e^{−2dt/τ}) w_k, exact discretisation;
//! the bias is held over each interval) and the scale factors constant, drawn once.

use ins_models::types::ImuIncrement;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::rng::Rng;
use super::SimError;

use ins_models::units::{DEG_PER_H, DEG_PER_SQRT_H, MGAL, MPS_PER_SQRT_H};

/// IMU error parameters, in the units of the key names (those of the scenario `imu_model`
/// and of KF-GINS `imunoise`).
///
/// ```
/// use simulator::simulate::imu_model::{ImuErrorParams, ImuGrade};
/// let p = ImuGrade::Icm20602.params();
/// assert_eq!(p.arw_deg_per_sqrt_h, [0.2; 3]);
/// assert_eq!(p.corr_time_h, 1.0);
/// assert!(p.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuErrorParams {
    /// Angular random walk (deg/√h) per axis.
    pub arw_deg_per_sqrt_h: [f64; 3],
    /// Velocity random walk (m/s/√h) per axis.
    pub vrw_m_per_s_per_sqrt_h: [f64; 3],
    /// Gyro bias Gauss–Markov steady-state std (deg/h).
    pub gyro_bias_std_deg_per_h: [f64; 3],
    /// Accelerometer bias Gauss–Markov std (mGal; 1 mGal = 1e-5 m/s²).
    pub accel_bias_std_mgal: [f64; 3],
    /// Gyro scale-factor std (ppm), constant over the run.
    pub gyro_scale_std_ppm: [f64; 3],
    /// Accelerometer scale-factor std (ppm), constant over the run.
    pub accel_scale_std_ppm: [f64; 3],
    /// Correlation time of the bias Gauss–Markov processes (h).
    pub corr_time_h: f64,
}

impl ImuErrorParams {
    /// All values finite and ≥ 0, the correlation time > 0; the message names the key.
    pub fn validate(&self) -> Result<(), SimError> {
        let vecs = [
            ("arw_deg_per_sqrt_h", self.arw_deg_per_sqrt_h),
            ("vrw_m_per_s_per_sqrt_h", self.vrw_m_per_s_per_sqrt_h),
            ("gyro_bias_std_deg_per_h", self.gyro_bias_std_deg_per_h),
            ("accel_bias_std_mgal", self.accel_bias_std_mgal),
            ("gyro_scale_std_ppm", self.gyro_scale_std_ppm),
            ("accel_scale_std_ppm", self.accel_scale_std_ppm),
        ];
        for (k, v) in vecs {
            if !v.iter().all(|x| x.is_finite() && *x >= 0.0) {
                return Err(SimError::Invalid {
                    key: format!("imu.params.{k}"),
                    message: format!("must be finite and ≥ 0 (got {v:?})"),
                });
            }
        }
        if !(self.corr_time_h.is_finite() && self.corr_time_h > 0.0) {
            return Err(SimError::Invalid {
                key: "imu.params.corr_time_h".into(),
                message: format!("must be > 0 (got {})", self.corr_time_h),
            });
        }
        Ok(())
    }
}

/// IMU grades with typical error parameters ([`ImuGrade::params`] documents each one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImuGrade {
    /// No errors at all (the exact increments).
    Ideal,
    /// Navigation grade: the KF-GINS sample configuration (`dataset/kf-gins.yaml`, the
    /// navigation-grade IMU of its dataset): ARW 0.003 deg/√h, VRW 0.03 m/s/√h, gyro bias
    /// 0.027 deg/h, accelerometer bias 15 mGal, scale factors 300 ppm, τ = 4 h.
    Navigation,
    /// Tactical grade: the tuned Kingston baseline of SPEC §7 (tactical IMU, within Groves
    /// 2013 Table 4.1's tactical range of 1–100 deg/h and 1–10 mg): ARW 0.15 deg/√h, VRW
    /// 0.12 m/s/√h, gyro bias 1 deg/h, accelerometer bias 1000 mGal, scale factors 300 ppm,
    /// τ = 1 h.
    Tactical,
    /// Industrial MEMS (ADIS1647x class: datasheet ARW 0.34 deg/√h, VRW 0.037 m/s/√h, in-run
    /// bias stability 8 deg/h, 13 µg): ARW 0.34 deg/√h, VRW 0.04 m/s/√h; the bias std are
    /// chosen a little above the in-run stability to cover turn-on residuals, 10 deg/h and
    /// 500 mGal (0.5 mg); scale factors 500 ppm; τ = 1 h. Typical values, not one datasheet.
    Mems,
    /// The consumer MEMS of the paper's Table 1 (TDK InvenSense ICM-20602): ARW 0.2 deg/√h,
    /// VRW 0.2 m/s/√h, gyro bias 200 deg/h, accelerometer bias 1000 mGal, τ = 1 h; scale
    /// factors 1000 ppm (not in the table; the datasheet's ±1 % sensitivity tolerance after a
    /// rough calibration).
    Icm20602,
}

impl ImuGrade {
    /// The error parameters of the grade.
    pub fn params(self) -> ImuErrorParams {
        let p = |arw: f64, vrw: f64, gb: f64, ab: f64, gs: f64, asf: f64, tau: f64| ImuErrorParams {
            arw_deg_per_sqrt_h: [arw; 3],
            vrw_m_per_s_per_sqrt_h: [vrw; 3],
            gyro_bias_std_deg_per_h: [gb; 3],
            accel_bias_std_mgal: [ab; 3],
            gyro_scale_std_ppm: [gs; 3],
            accel_scale_std_ppm: [asf; 3],
            corr_time_h: tau,
        };
        match self {
            ImuGrade::Ideal => p(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
            ImuGrade::Navigation => p(0.003, 0.03, 0.027, 15.0, 300.0, 300.0, 4.0),
            ImuGrade::Tactical => p(0.15, 0.12, 1.0, 1000.0, 300.0, 300.0, 1.0),
            ImuGrade::Mems => p(0.34, 0.04, 10.0, 500.0, 500.0, 500.0, 1.0),
            ImuGrade::Icm20602 => p(0.2, 0.2, 200.0, 1000.0, 1000.0, 1000.0, 1.0),
        }
    }
}

fn default_imu_rate() -> f64 {
    200.0
}

/// The simulated IMU: rate and error model (a grade or explicit parameters).
///
/// YAML: `imu: { rate_hz: 200, grade: icm20602 }` or `imu: { rate_hz: 100, params: { … } }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuConfig {
    /// Output rate (Hz); default 200.
    #[serde(default = "default_imu_rate")]
    pub rate_hz: f64,
    /// A preset grade (exclusive with `params`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grade: Option<ImuGrade>,
    /// Explicit parameters (exclusive with `grade`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params: Option<ImuErrorParams>,
}

impl ImuConfig {
    /// The error parameters (validated), from the grade or the explicit parameters.
    pub fn error_params(&self) -> Result<ImuErrorParams, SimError> {
        let p = match (self.grade, self.params) {
            (Some(g), None) => g.params(),
            (None, Some(p)) => p,
            (Some(_), Some(_)) => {
                return Err(SimError::Invalid {
                    key: "imu".into(),
                    message: "give 'grade' or 'params', not both".into(),
                })
            }
            (None, None) => {
                return Err(SimError::Invalid {
                    key: "imu".into(),
                    message: "give 'grade' or 'params'".into(),
                })
            }
        };
        p.validate()?;
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 10_000.0) {
            return Err(SimError::Invalid {
                key: "imu.rate_hz".into(),
                message: format!("must be in (0, 10000] Hz (got {})", self.rate_hz),
            });
        }
        Ok(p)
    }
}

/// The IMU error parameters in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Si {
    arw: Vector3<f64>,
    vrw: Vector3<f64>,
    gb: Vector3<f64>,
    ab: Vector3<f64>,
    tau_s: f64,
}

/// The state of the simulated IMU errors: the bias processes and the drawn scale factors.
///
/// ```
/// use simulator::simulate::imu_model::{ImuErrorModel, ImuGrade};
/// use ins_models::ImuIncrement;
/// use nalgebra::Vector3;
/// let mut m = ImuErrorModel::new(&ImuGrade::Ideal.params(), 1);
/// let t = ImuIncrement { t_s: 0.005, dt_s: 0.005, dtheta_rad: Vector3::x(), dvel_mps: Vector3::z() };
/// assert_eq!(m.apply(&t), t);
/// ```
#[derive(Debug, Clone)]
pub struct ImuErrorModel {
    si: Si,
    rng: Rng,
    /// Current gyro bias (rad/s).
    pub gyro_bias_radps: Vector3<f64>,
    /// Current accelerometer bias (m/s²).
    pub accel_bias_mps2: Vector3<f64>,
    /// Gyro scale-factor errors (-).
    pub gyro_scale: Vector3<f64>,
    /// Accelerometer scale-factor errors (-).
    pub accel_scale: Vector3<f64>,
}

impl ImuErrorModel {
    /// Draws the initial biases and the scale factors from `seed` (stream 1).
    pub fn new(p: &ImuErrorParams, seed: u64) -> Self {
        let v = |a: [f64; 3], k: f64| Vector3::from(a) * k;
        let si = Si {
            arw: v(p.arw_deg_per_sqrt_h, DEG_PER_SQRT_H),
            vrw: v(p.vrw_m_per_s_per_sqrt_h, MPS_PER_SQRT_H),
            gb: v(p.gyro_bias_std_deg_per_h, DEG_PER_H),
            ab: v(p.accel_bias_std_mgal, MGAL),
            tau_s: p.corr_time_h * 3600.0,
        };
        let mut rng = Rng::new(seed, 1);
        let gyro_bias_radps = rng.normal3(&si.gb);
        let accel_bias_mps2 = rng.normal3(&si.ab);
        let gyro_scale = rng.normal3(&(v(p.gyro_scale_std_ppm, 1e-6)));
        let accel_scale = rng.normal3(&(v(p.accel_scale_std_ppm, 1e-6)));
        Self { si, rng, gyro_bias_radps, accel_bias_mps2, gyro_scale, accel_scale }
    }

    /// The measured increment for the true one `inc`, then the bias step over `inc.dt_s`.
    pub fn apply(&mut self, inc: &ImuIncrement) -> ImuIncrement {
        let dt = inc.dt_s;
        let sq = dt.max(0.0).sqrt();
        let n_theta = self.rng.normal3(&(self.si.arw * sq));
        let n_vel = self.rng.normal3(&(self.si.vrw * sq));
        let one = Vector3::repeat(1.0);
        let out = ImuIncrement {
            t_s: inc.t_s,
            dt_s: dt,
            dtheta_rad: (one + self.gyro_scale).component_mul(&inc.dtheta_rad)
                + self.gyro_bias_radps * dt
                + n_theta,
            dvel_mps: (one + self.accel_scale).component_mul(&inc.dvel_mps)
                + self.accel_bias_mps2 * dt
                + n_vel,
        };
        let phi = (-dt / self.si.tau_s).exp();
        let drive = (1.0 - phi * phi).max(0.0).sqrt();
        let wg = self.rng.normal3(&(self.si.gb * drive));
        let wa = self.rng.normal3(&(self.si.ab * drive));
        self.gyro_bias_radps = self.gyro_bias_radps * phi + wg;
        self.accel_bias_mps2 = self.accel_bias_mps2 * phi + wa;
        out
    }
}

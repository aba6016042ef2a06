//! Zero angular-rate updates (SPEC §4; paper eq. 9; Groves 2013 §16.3.2; Shin 2005 §5.2):
//!
//! - [`Zaru`] (YAML `zaru`, 3-D): while static the body does not rotate with respect to the
//!   Earth, so the compensated gyro rate equals the Earth rate seen in the body frame; this
//!   makes the three gyro biases observable.
//! - [`HeadingZaru`] (YAML `heading_zaru`, 1-D): during straight-line motion the vehicle does
//!   not turn, so the body-z component of ω_nb^b is zero; the paper applies ZARU this way to
//!   the heading axis while driving straight, which bounds the heading drift (z gyro bias).
//!
//! The filter needs a fixed dimension per measurement, hence two registrations rather than
//! one model whose rows change.
//!
//! # Models and Jacobians (x_true = x̂ ⊕ δx, C_true = exp(φ×) Ĉ, Ĉ = Ĉ_b^n)
//!
//! The compensated rate is ω = (ω̃ − b_g) ⊘ (1 + s_g) ([`InsState::omega_ib_b`]), so
//! ∂ω/∂b_g = −diag(1/(1+s_g)), ∂ω/∂s_g = −diag(ω_i/(1+s_g,i)); and C_n^b,true a ≈ Ĉᵀa + Ĉᵀ(a×)φ
//! for any n-frame vector a.
//!
//! `zaru`: h(x) = ω − Ĉᵀ ω_ie^n, z = 0, y = −h(x̂);
//! H_att = −Ĉᵀ(ω_ie^n×), H_bg = −diag(1/(1+s_g)), H_sg = −diag(ω_i/(1+s_g,i)).
//!
//! `heading_zaru`: h(x) = e_zᵀ(ω̄ − Ĉᵀ ω_in^n), ω_in^n = ω_ie^n + ω_en^n(v), z = 0, where ω̄ is
//! the compensated rate *averaged over the N straight-line samples since the last update*
//! (ω̄_z = (ΣΔθ̃_z/Σdt − b_g,z)/(1 + s_g,z)), so that R = σ²/N + σ_jitter²: the update uses every
//! sample's information at the update rate. (One sample per update wasted 19 of 20 samples at
//! 200 Hz and 10 Hz updates; and updating at every sample instead makes the sample's noise,
//! already integrated into the attitude by the mechanization, correlated with the state — the
//! filter assumes it is not — which measurably degraded the solution: ICM-20602 drive
//! 0.213 m at 10 Hz, 0.235 m at 50 Hz, 0.46 m at 200 Hz.)
//! H_vel = −e_zᵀ Ĉᵀ ∂ω_en/∂v (≈ tan φ / R, kept: it matters at high latitude),
//! H_att = −e_zᵀ Ĉᵀ(ω_in^n×), H_bg = −e_zᵀ/(1+s_g,z), H_sg = −e_zᵀ ω_z/(1+s_g,z).
//!
//! Both neglect the latitude dependence of ω_ie^n (∂/∂δr_N ≈ ω_ie/R ≈ 10⁻¹¹ s⁻¹ m⁻¹), as the
//! generic numerical check tolerates.
//!
//! # Straight-line detection (`heading_zaru`)
//!
//! [`prepare`](Measurement::prepare) sees every filter epoch. It accumulates |h(x̂)| (the yaw
//! rate relative to the navigation frame) and the horizontal speed into a fixed ring of 16 bins
//! of width `window_s`/16 (no allocation after construction): each bin keeps the mean yaw rate
//! and the minimum speed of its epochs. The motion is straight when the ring is full (it then
//! spans ≈ `window_s`, or 16 epochs if the epochs are coarser than the bins), every bin's mean
//! yaw rate is ≤ `max_yaw_rate_deg_per_s`, every bin's minimum speed is ≥ `min_speed_mps`, and
//! the static detector does not say static. A time gap longer than half the window restarts
//! the ring.

use crate::nhc::{gyro_partials, horizontal_speed, put_row, validate_non_negative, GyroBlocks, Throttle};
use crate::{gate_from, validate_gate, validate_positive};
use estimator_core::{BlockId, Gate, Linearization, Measurement, MeasurementError, StateLayout};
use ins_models::earth::{d_omega_in_d_vel, omega_en_n};
use ins_models::rotation::skew;
use ins_models::state::{names, InsState};
use nalgebra::{Matrix3, RowVector3};
use serde::{Deserialize, Serialize};

fn default_std() -> f64 {
    0.01
}

fn default_interval() -> f64 {
    0.1
}

/// Zero angular-rate update while static (YAML name `zaru`).
///
/// ```
/// use measurements::Zaru;
/// let m: Zaru = yaml_serde::from_str("std_deg_per_s: 0.005").unwrap();
/// assert_eq!((m.std_deg_per_s, m.interval_s), (0.005, 0.1));
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Zaru {
    /// 1σ of each angular-rate component while static (deg/s).
    #[serde(default = "default_std")]
    pub std_deg_per_s: f64,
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
    gyro: GyroBlocks,
    throttle: Throttle,
}

impl Default for Zaru {
    fn default() -> Self {
        Self {
            std_deg_per_s: default_std(),
            interval_s: default_interval(),
            gate_probability: None,
            rt: Runtime::default(),
        }
    }
}

impl Measurement<InsState> for Zaru {
    fn name(&self) -> &str {
        "zaru"
    }

    fn dim(&self) -> usize {
        3
    }

    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        let mut blocks = vec![layout.require(names::ATT)?];
        self.rt.gyro = GyroBlocks::bind(layout, &mut blocks);
        self.rt.blocks = blocks;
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
        let c_nb = x.c_bn().transpose();
        let w_ie = x.omega_ie_n();
        let h = x.omega_ib_b() - c_nb * w_ie;
        let h_att = -c_nb * skew(&w_ie);
        let (db, ds) = gyro_partials(x);
        let (h_bg, h_sg) = (Matrix3::from_diagonal(&db), Matrix3::from_diagonal(&ds));
        for i in 0..3 {
            lin.residual[i] = -h[i];
            put_row(&mut lin.h, i, 0, &h_att.row(i).into_owned());
            let mut col = 3;
            if self.rt.gyro.bias {
                put_row(&mut lin.h, i, col, &h_bg.row(i).into_owned());
                col += 3;
            }
            if self.rt.gyro.scale {
                put_row(&mut lin.h, i, col, &h_sg.row(i).into_owned());
            }
        }
        lin.set_r_diagonal(&[self.std_deg_per_s.to_radians(); 3]);
        Ok(())
    }
}

crate::register_measurement! {
    name: "zaru",
    example: "zaru: { std_deg_per_s: 0.01 }",
    impl InsMeasurement for Zaru {
        fn validate(&self) -> Result<(), String> {
            validate_positive("std_deg_per_s", self.std_deg_per_s)?;
            validate_non_negative("interval_s", self.interval_s)?;
            validate_gate("gate_probability", self.gate_probability)
        }
    }
}

fn default_heading_std() -> f64 {
    0.1
}

fn default_yaw_jitter() -> f64 {
    0.1
}

fn default_max_yaw_rate() -> f64 {
    0.5
}

fn default_heading_min_speed() -> f64 {
    3.0
}

fn default_window() -> f64 {
    2.0
}

fn default_heading_interval() -> f64 {
    1.0
}

/// Heading-axis zero angular-rate update during straight-line motion (YAML name
/// `heading_zaru`).
///
/// ```
/// use measurements::HeadingZaru;
/// let m: HeadingZaru = yaml_serde::from_str("max_yaw_rate_deg_per_s: 0.3\nwindow_s: 3.0").unwrap();
/// assert_eq!((m.max_yaw_rate_deg_per_s, m.window_s, m.min_speed_mps), (0.3, 3.0, 3.0));
/// assert_eq!(m.yaw_jitter_std_deg_per_s, 0.1);
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadingZaru {
    /// 1σ of one sample's body-z angular rate relative to the navigation frame (deg/s): the
    /// gyro's per-sample noise (ARW/60·√rate). The residual is the mean rate over the N samples
    /// since the last update, whose white part has this std / √N.
    #[serde(default = "default_heading_std")]
    pub std_deg_per_s: f64,
    /// 1σ of the vehicle's own yaw rate on a straight road (steering corrections, lane
    /// keeping), which does not average out over an update interval (deg/s); added to R as a
    /// variance. Default 0.1 deg/s, for a real car; 0 for a simulated one that does not turn.
    #[serde(default = "default_yaw_jitter")]
    pub yaw_jitter_std_deg_per_s: f64,
    /// Straight line: every bin of the window has a mean |yaw rate| below this (deg/s).
    #[serde(default = "default_max_yaw_rate")]
    pub max_yaw_rate_deg_per_s: f64,
    /// Straight line: the horizontal speed stays above this over the window (m/s).
    #[serde(default = "default_heading_min_speed")]
    pub min_speed_mps: f64,
    /// Length of the straight-line detection window (s).
    #[serde(default = "default_window")]
    pub window_s: f64,
    /// Minimum time between two updates (s).
    #[serde(default = "default_heading_interval")]
    pub interval_s: f64,
    /// χ² gate probability; no gating when absent.
    #[serde(default)]
    pub gate_probability: Option<f64>,
    #[serde(skip)]
    rt: HeadingRuntime,
}

const BINS: usize = 16;

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Bin {
    t0_s: f64,
    sum_rate: f64,
    n: u32,
    min_speed: f64,
}

/// Fixed-size ring of time bins over the detection window.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct StraightLine {
    bins: [Bin; BINS],
    head: usize,
    len: usize,
    last_s: Option<f64>,
}

impl StraightLine {
    fn push(&mut self, t_s: f64, rate: f64, speed: f64, window_s: f64) {
        let bin_w = window_s / BINS as f64;
        if let Some(last) = self.last_s {
            if t_s < last || t_s - last > 0.5 * window_s {
                self.len = 0;
            }
        }
        self.last_s = Some(t_s);
        if self.len == 0 || t_s - self.bins[self.head].t0_s >= bin_w {
            self.head = (self.head + 1) % BINS;
            self.bins[self.head] = Bin { t0_s: t_s, sum_rate: 0.0, n: 0, min_speed: f64::INFINITY };
            self.len = (self.len + 1).min(BINS);
        }
        let b = &mut self.bins[self.head];
        b.sum_rate += rate;
        b.n += 1;
        b.min_speed = b.min_speed.min(speed);
    }

    fn straight(&self, max_rate: f64, min_speed: f64) -> bool {
        self.len == BINS
            && self
                .bins
                .iter()
                .all(|b| b.n > 0 && b.sum_rate / f64::from(b.n) <= max_rate && b.min_speed >= min_speed)
    }
}

/// The raw body-z rotation and time summed over the straight-line samples since the last update.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct RateSum {
    dtheta_z_rad: f64,
    dt_s: f64,
    n: u32,
    /// An update used the sum: start a new one at the next epoch.
    used: bool,
}

#[derive(Debug, Clone, Default)]
struct HeadingRuntime {
    blocks: Vec<BlockId>,
    gyro: GyroBlocks,
    throttle: Throttle,
    ring: StraightLine,
    sum: RateSum,
}

impl Default for HeadingZaru {
    fn default() -> Self {
        Self {
            std_deg_per_s: default_heading_std(),
            yaw_jitter_std_deg_per_s: default_yaw_jitter(),
            max_yaw_rate_deg_per_s: default_max_yaw_rate(),
            min_speed_mps: default_heading_min_speed(),
            window_s: default_window(),
            interval_s: default_heading_interval(),
            gate_probability: None,
            rt: HeadingRuntime::default(),
        }
    }
}

impl HeadingZaru {
    /// Stages the raw mean body-z rate ΣΔθ̃_z/Σdt of `samples` straight-line samples directly,
    /// as [`prepare`](Measurement::prepare) sums them during a run (tests, interactive use).
    pub fn stage(&mut self, mean_raw_rate_z_radps: f64, samples: u32) {
        let dt = f64::from(samples.max(1));
        self.rt.sum =
            RateSum { dtheta_z_rad: mean_raw_rate_z_radps * dt, dt_s: dt, n: samples.max(1), used: true };
    }
}

/// The heading-ZARU prediction e_zᵀ(ω − Ĉᵀω_in^n) for a compensated body-z rate `omega_z`,
/// and its rows over vel and att.
fn heading_model(x: &InsState, omega_z: f64) -> (f64, RowVector3<f64>, RowVector3<f64>) {
    let c_nb = x.c_bn().transpose();
    let w_in = x.omega_ie_n() + omega_en_n(&x.pva.pos, &x.pva.vel_n);
    let h = omega_z - (c_nb * w_in).z;
    let h_vel = -(c_nb * d_omega_in_d_vel(&x.pva.pos)).row(2).into_owned();
    let h_att = -(c_nb * skew(&w_in)).row(2).into_owned();
    (h, h_vel, h_att)
}

impl Measurement<InsState> for HeadingZaru {
    fn name(&self) -> &str {
        "heading_zaru"
    }

    fn dim(&self) -> usize {
        1
    }

    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        let mut blocks = vec![layout.require(names::VEL)?, layout.require(names::ATT)?];
        self.rt.gyro = GyroBlocks::bind(layout, &mut blocks);
        self.rt.blocks = blocks;
        Ok(())
    }

    fn blocks(&self) -> &[BlockId] {
        &self.rt.blocks
    }

    fn gate(&self) -> Gate {
        gate_from(self.gate_probability, None)
    }

    fn prepare(&mut self, t_s: f64, tol_s: f64, x: &InsState) -> bool {
        let (rate, _, _) = heading_model(x, x.omega_ib_b().z);
        self.rt.ring.push(t_s, rate.abs(), horizontal_speed(x), self.window_s);
        let straight = x.aux.is_static != Some(true)
            && self.rt.ring.straight(self.max_yaw_rate_deg_per_s.to_radians(), self.min_speed_mps);
        let sum = &mut self.rt.sum;
        if !straight || sum.used {
            *sum = RateSum::default();
        }
        if !straight {
            return false;
        }
        sum.dtheta_z_rad += x.imu_raw.dtheta_rad.z;
        sum.dt_s += x.imu_raw.dt_s;
        sum.n += 1;
        let fire = self.rt.throttle.fire(t_s, self.interval_s, tol_s);
        sum.used = fire;
        fire
    }

    /// Residual −h(x̂) with the *mean* compensated body-z rate over the samples summed since
    /// the last update, ω̄_z = (ΣΔθ̃_z/Σdt − b̂_z)/(1 + ŝ_z), and R = σ²/N + σ_jitter² (the
    /// white sample noise averages over N samples; the vehicle's yaw jitter does not). One
    /// sample (the current one) when nothing was summed (a direct call outside a run).
    fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
        let sum = &self.rt.sum;
        let (omega_z, n) = if sum.n > 0 && sum.dt_s > 0.0 {
            let e = &x.imu_errors;
            ((sum.dtheta_z_rad / sum.dt_s - e.gyro_bias_radps.z) / (1.0 + e.gyro_scale.z), sum.n)
        } else {
            (x.omega_ib_b().z, 1)
        };
        let (h, h_vel, h_att) = heading_model(x, omega_z);
        lin.residual[0] = -h;
        put_row(&mut lin.h, 0, 0, &h_vel);
        put_row(&mut lin.h, 0, 3, &h_att);
        let (db, ds) = gyro_partials(x);
        let mut col = 6;
        if self.rt.gyro.bias {
            put_row(&mut lin.h, 0, col, &RowVector3::new(0.0, 0.0, db.z));
            col += 3;
        }
        if self.rt.gyro.scale {
            // ∂ω̄_z/∂s_z = −ω̄_z/(1 + s_z) (the one-sample form of `gyro_partials` uses ω_z).
            let d = if sum.n > 0 { -omega_z / (1.0 + x.imu_errors.gyro_scale.z) } else { ds.z };
            put_row(&mut lin.h, 0, col, &RowVector3::new(0.0, 0.0, d));
        }
        let (sd, jit) = (self.std_deg_per_s.to_radians(), self.yaw_jitter_std_deg_per_s.to_radians());
        lin.set_r_diagonal(&[(sd * sd / f64::from(n) + jit * jit).sqrt()]);
        Ok(())
    }
}

crate::register_measurement! {
    name: "heading_zaru",
    example: "heading_zaru: {}",
    impl InsMeasurement for HeadingZaru {
        fn validate(&self) -> Result<(), String> {
            validate_positive("std_deg_per_s", self.std_deg_per_s)?;
            validate_non_negative("yaw_jitter_std_deg_per_s", self.yaw_jitter_std_deg_per_s)?;
            validate_positive("max_yaw_rate_deg_per_s", self.max_yaw_rate_deg_per_s)?;
            validate_non_negative("min_speed_mps", self.min_speed_mps)?;
            validate_positive("window_s", self.window_s)?;
            validate_non_negative("interval_s", self.interval_s)?;
            validate_gate("gate_probability", self.gate_probability)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nhc::tests::level_state;
    use crate::InsMeasurement;
    use nalgebra::Vector3;

    /// The Earth rate in the body frame, Ĉᵀ ω_ie^n.
    fn earth_rate_b(x: &InsState) -> Vector3<f64> {
        x.c_bn().transpose() * x.omega_ie_n()
    }

    #[test]
    fn zaru_residual_is_earth_rate_minus_compensated_rate() {
        // A gyro reading the Earth rate plus a bias of 0.01 rad/s on x, with that bias
        // estimated: the residual is zero. Without the estimate it is −bias.
        let (layout, x0) = level_state(Vector3::zeros(), 30.0, Vector3::zeros());
        let bias = Vector3::new(0.01, 0.0, 0.0);
        let w_true = earth_rate_b(&x0);
        let (_, mut x) = level_state(Vector3::zeros(), 30.0, w_true + bias);
        let mut m = Zaru::default();
        m.bind(&layout).unwrap();
        let mut lin = Linearization::new(3, 9);
        m.linearize(&x, &mut lin).unwrap();
        assert!((&lin.residual - nalgebra::DVector::from_column_slice(&[-0.01, 0.0, 0.0])).norm() < 1e-12);
        x.imu_errors.gyro_bias_radps = bias;
        m.linearize(&x, &mut lin).unwrap();
        assert!(lin.residual.norm() < 1e-12, "{}", lin.residual);
        assert!((lin.r[(0, 0)] - 0.01f64.to_radians().powi(2)).abs() < 1e-20);
    }

    #[test]
    fn zaru_only_while_static() {
        let (layout, mut x) = level_state(Vector3::zeros(), 0.0, Vector3::zeros());
        let mut m = Zaru::default();
        m.bind(&layout).unwrap();
        assert!(!m.prepare(1.0, 1e-3, &x));
        x.aux.is_static = Some(true);
        assert!(m.prepare(1.0, 1e-3, &x));
        assert!(!m.prepare(1.01, 1e-3, &x));
        assert!(m.prepare(1.2, 1e-3, &x));
    }

    #[test]
    fn heading_zaru_residual_is_minus_yaw_rate_over_n() {
        let (layout, x) = level_state(Vector3::new(10.0, 0.0, 0.0), 0.0, Vector3::new(0.0, 0.0, 0.002));
        let mut m = HeadingZaru::default();
        m.bind(&layout).unwrap();
        let mut lin = Linearization::new(1, 12);
        m.linearize(&x, &mut lin).unwrap();
        // Level, heading north: e_zᵀ Ĉᵀ ω_in^n = ω_in,D = −ω_ie sin φ − v_E tan φ /(R_N+h).
        let w_d = -ins_models::earth::WGS84_OMEGA_IE_RADPS * 45f64.to_radians().sin();
        assert!((lin.residual[0] - (-0.002 + w_d)).abs() < 1e-12, "{}", lin.residual[0]);
    }

    #[test]
    fn heading_zaru_without_samples_or_time_uses_the_current_sample() {
        // A sum with no sample, or with samples but no time (`prepare` adds both together;
        // a direct call may not), is not a mean rate: the current sample's rate is used,
        // as with nothing summed.
        let (layout, x) = level_state(Vector3::new(10.0, 0.0, 0.0), 0.0, Vector3::new(0.0, 0.0, 0.002));
        let mut m = HeadingZaru::default();
        m.bind(&layout).unwrap();
        let mut lin = Linearization::new(1, 12);
        m.linearize(&x, &mut lin).unwrap();
        let (current, r) = (lin.residual[0], lin.r[(0, 0)]);
        for (n, dt_s) in [(3, 0.0), (0, 2.0)] {
            m.rt.sum = RateSum { dtheta_z_rad: 1.0, dt_s, n, used: false };
            m.linearize(&x, &mut lin).unwrap();
            assert_eq!((lin.residual[0], lin.r[(0, 0)]), (current, r), "n {n}, dt {dt_s}");
        }
    }

    /// Drives `m` through `secs` of 100 Hz epochs with yaw rate `w_z` and speed `v`.
    fn drive(m: &mut HeadingZaru, x: &mut InsState, t0: f64, secs: f64, w_z: f64, v: f64) -> usize {
        x.pva.vel_n = Vector3::new(v, 0.0, 0.0);
        x.imu_raw.dtheta_rad = Vector3::new(0.0, 0.0, w_z * x.imu_raw.dt_s);
        let n = (secs * 100.0).round() as usize;
        (0..n).filter(|k| m.prepare(t0 + *k as f64 * 0.01, 1e-3, x)).count()
    }

    #[test]
    fn heading_zaru_needs_a_full_straight_fast_window() {
        let (layout, mut x) = level_state(Vector3::zeros(), 0.0, Vector3::zeros());
        let mut m = HeadingZaru::default();
        m.bind(&layout).unwrap();
        // Straight at 10 m/s: nothing until the 16th bin opens (1.875 s), then one update per
        // second: 1.875, 2.875, 3.875, 4.875 s.
        assert_eq!(drive(&mut m, &mut x, 0.0, 1.8, 0.0, 10.0), 0);
        assert_eq!(drive(&mut m, &mut x, 1.8, 3.2, 0.0, 10.0), 4);
        // Turning at 2 deg/s: none, and none in the window after the turn.
        assert_eq!(drive(&mut m, &mut x, 5.0, 3.0, 2f64.to_radians(), 10.0), 0);
        assert_eq!(drive(&mut m, &mut x, 8.0, 1.8, 0.0, 10.0), 0);
        assert!(drive(&mut m, &mut x, 9.8, 2.0, 0.0, 10.0) > 0);
        // Too slow, or flagged static: none.
        assert_eq!(drive(&mut m, &mut x, 12.0, 5.0, 0.0, 1.0), 0);
        x.aux.is_static = Some(true);
        assert_eq!(drive(&mut m, &mut x, 17.0, 5.0, 0.0, 10.0), 0);
        x.aux.is_static = None;
        // A gap in time restarts the window.
        assert!(drive(&mut m, &mut x, 22.0, 3.0, 0.0, 10.0) > 0);
        assert_eq!(drive(&mut m, &mut x, 40.0, 1.5, 0.0, 10.0), 0);
    }

    #[test]
    fn heading_zaru_averages_the_samples_since_the_last_update() {
        let (layout, mut x) = level_state(Vector3::zeros(), 0.0, Vector3::zeros());
        let mut m = HeadingZaru { interval_s: 0.1, yaw_jitter_std_deg_per_s: 0.0, ..HeadingZaru::default() };
        m.bind(&layout).unwrap();
        x.pva.vel_n = Vector3::new(10.0, 0.0, 0.0);
        let w_d = -ins_models::earth::WGS84_OMEGA_IE_RADPS * 45f64.to_radians().sin();
        // Straight, the raw rate alternating ±1e-3 rad/s about the navigation-frame rate plus 2e-4.
        let (mut t, mut fired) = (0.0, Vec::new());
        for k in 0..400 {
            let w = w_d + 2e-4 + if k % 2 == 0 { 1e-3 } else { -1e-3 };
            x.imu_raw.dtheta_rad = Vector3::new(0.0, 0.0, w * x.imu_raw.dt_s);
            if m.prepare(t, 1e-4, &x) {
                let mut lin = Linearization::new(1, 12);
                m.linearize(&x, &mut lin).unwrap();
                fired.push((m.rt.sum.n, lin.residual[0], lin.r[(0, 0)]));
            }
            t += 0.01;
        }
        // After the first update (the window just filled) every update averages the 10 samples
        // since the previous one: the alternation cancels, the residual is −2e-4 and R = σ²/10.
        assert!(fired.len() >= 10, "{fired:?}");
        for &(n, r, rr) in &fired[1..] {
            assert_eq!(n, 10);
            assert!((r + 2e-4).abs() < 1e-10, "{r}");
            assert!((rr - m.std_deg_per_s.to_radians().powi(2) / 10.0).abs() < 1e-18);
        }
        // With a yaw jitter the variance adds to R.
        m.yaw_jitter_std_deg_per_s = 0.05;
        let mut lin = Linearization::new(1, 12);
        m.stage(w_d, 100);
        m.linearize(&x, &mut lin).unwrap();
        let want = m.std_deg_per_s.to_radians().powi(2) / 100.0 + 0.05f64.to_radians().powi(2);
        assert!((lin.r[(0, 0)] - want).abs() < 1e-18 && lin.residual[0].abs() < 1e-12);
    }

    #[test]
    fn straight_line_window_restarts_after_a_gap_or_a_replay_only() {
        // A 2 s window of 16 bins of 0.125 s; one sample per bin (t = k/8, exact in binary),
        // straight and fast: the window is full at the 16th bin and stays full.
        let (window_s, max_rate, min_speed) = (2.0, 0.01, 3.0);
        let mut s = StraightLine::default();
        let push = |s: &mut StraightLine, t: f64| s.push(t, 0.0, 10.0, window_s);
        for k in 0..16 {
            push(&mut s, f64::from(k) / 8.0);
            assert_eq!(s.straight(max_rate, min_speed), k == 15, "bin {k}");
        }
        for k in 16..40 {
            push(&mut s, f64::from(k) / 8.0);
            assert!(s.straight(max_rate, min_speed), "bin {k}: the full window stays full");
        }
        // The same epoch again (a repeated call) adds to the current bin.
        push(&mut s, 39.0 / 8.0);
        assert!(s.straight(max_rate, min_speed), "a repeated epoch restarted the window");
        // A gap of exactly half the window keeps it; one of more than half restarts it.
        push(&mut s, 39.0 / 8.0 + 1.0);
        assert!(s.straight(max_rate, min_speed), "a gap of half the window restarted it");
        push(&mut s, 39.0 / 8.0 + 2.5);
        assert!(!s.straight(max_rate, min_speed), "a gap of 1.5 s kept the window");
        // Refilled, then time goes back (a replay): restarted.
        let t0 = 39.0 / 8.0 + 2.5;
        for k in 1..16 {
            push(&mut s, t0 + f64::from(k) / 8.0);
        }
        assert!(s.straight(max_rate, min_speed), "refilled");
        push(&mut s, t0);
        assert!(!s.straight(max_rate, min_speed), "time going back kept the window");
    }

    #[test]
    fn heading_zaru_keys_left_out_take_their_documented_defaults() {
        // std 0.1 deg/s per sample, jitter 0.1 deg/s, straight below 0.5 deg/s over a 2 s
        // window above 3 m/s, at most one update a second.
        let m: HeadingZaru = yaml_serde::from_str("{}").unwrap();
        assert_eq!((m.std_deg_per_s, m.yaw_jitter_std_deg_per_s, m.max_yaw_rate_deg_per_s), (0.1, 0.1, 0.5));
        assert_eq!((m.min_speed_mps, m.window_s, m.interval_s, m.gate_probability), (3.0, 2.0, 1.0, None));
        let d = HeadingZaru::default();
        assert_eq!((d.std_deg_per_s, d.yaw_jitter_std_deg_per_s, d.max_yaw_rate_deg_per_s), (0.1, 0.1, 0.5));
        assert_eq!((d.min_speed_mps, d.window_s, d.interval_s), (3.0, 2.0, 1.0));
    }

    #[test]
    fn yaml_keys_are_checked() {
        assert!(yaml_serde::from_str::<HeadingZaru>("max_yaw_rate: 1.0").is_err());
        let bad: HeadingZaru = yaml_serde::from_str("window_s: 0.0").unwrap();
        assert!(bad.validate().unwrap_err().contains("window_s"));
        let bad: Zaru = yaml_serde::from_str("std_deg_per_s: -1.0").unwrap();
        assert!(bad.validate().unwrap_err().contains("std_deg_per_s"));
    }
}

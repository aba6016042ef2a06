//! The motion predicted over a dropout, from the samples before it.
//!
//! Bridging a dropout on the rates of the one sample before it and the one after it holds a
//! single noisy sample over the whole dropout: on a vibrating vehicle (±3 deg/s per sample at
//! 10 Hz) that is 12° of pitch after 5 s and 80° after 30 s. Instead, the motion over a
//! dropout is predicted as the vehicle's own motion model says ([`UnmeasuredMotion`]: each
//! component of the body's angular rate relative to the local level frame and of its
//! acceleration is a first-order Gauss–Markov process of standard deviation σ and
//! correlation time τ):
//!
//! - the motion at the start is the mean over the last [`RATE_WINDOW_S`] of samples, with the
//!   Earth rate, gravity and the estimated biases taken out, `m̄ = ω̄ − b_g − C_n^b ω_ie^n`,
//!   `ā = f̄ − b_a + C_n^b g^n` (body axes);
//! - each component is shrunk towards zero by its signal-to-noise ratio, the linear minimum
//!   mean-square estimate of the motion from a noisy mean (Brown & Hwang 2012, §4.1 — the
//!   scalar Kalman update): `m̂_i = m̄_i σ_i² / (σ_i² + s_i²/N)` with `s_i²` the sample variance
//!   over the window of N samples and σ_i the motion σ of the axis (body x, y, z taken as N,
//!   E, D: a land vehicle's z axis is within a few degrees of the vertical, and the two
//!   horizontal σ are equal) — a vibration mean of roll rate is mostly discarded, a yaw rate
//!   in a turn is kept;
//! - the conditional mean of a Gauss–Markov process then decays as `e^(−t/τ)`, so at a time t
//!   into the dropout the body rate and specific force fed to the mechanization are
//!   `ω = m̂ e^(−t/τ) + C_n^b ω_ie^n + b_g`, `f = â e^(−t/τ) − C_n^b g^n + b_a`, with the
//!   attitude C_n^b of that sub-step (the acceleration rotates with the body: a turn stays a
//!   turn).
//!
//! The covariance inflation of [`UnmeasuredMotion`] covers the deviation of the true motion
//! from this prediction.

use super::UnmeasuredMotion;
use ins_models::earth::{gravity_n, omega_ie_n};
use ins_models::state::InsState;
use ins_models::types::ImuIncrement;
use nalgebra::Vector3;

/// Length of the window of samples whose mean starts the prediction (s).
pub const RATE_WINDOW_S: f64 = 1.0;

/// The last samples' rates (a preallocated ring; no allocation per sample).
#[derive(Debug, Clone)]
pub struct RecentRates {
    ring: Vec<(Vector3<f64>, Vector3<f64>)>,
    head: usize,
    len: usize,
}

/// Mean and variance of the mean of the recent rates, per body axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateMean {
    /// Mean angular rate (rad/s) and its variance of the mean ((rad/s)²).
    pub w_radps: (Vector3<f64>, Vector3<f64>),
    /// Mean specific force (m/s²) and its variance of the mean ((m/s²)²).
    pub f_mps2: (Vector3<f64>, Vector3<f64>),
}

impl RecentRates {
    /// A ring holding [`RATE_WINDOW_S`] of samples of nominal interval `nominal_dt_s`.
    pub fn new(nominal_dt_s: f64) -> Self {
        let n = if nominal_dt_s > 0.0 { (RATE_WINDOW_S / nominal_dt_s).round() } else { 1.0 };
        let n = n.clamp(1.0, 1000.0) as usize;
        Self { ring: vec![(Vector3::zeros(), Vector3::zeros()); n], head: 0, len: 0 }
    }

    /// Adds the mean rates of one sample (Δθ/Δt, Δv/Δt).
    pub fn push(&mut self, s: &ImuIncrement) {
        if s.dt_s <= 0.0 || self.ring.is_empty() {
            return;
        }
        self.ring[self.head] = (s.dtheta_rad / s.dt_s, s.dvel_mps / s.dt_s);
        self.head = (self.head + 1) % self.ring.len();
        self.len = (self.len + 1).min(self.ring.len());
    }

    /// Forgets the samples (after a dropout: they are not recent any more).
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// The mean of the samples held and the variance of that mean (sample variance / N; 0 for
    /// a single sample, which then counts as exact: see [`DropoutPrediction::new`]).
    pub fn mean(&self) -> Option<RateMean> {
        if self.len == 0 {
            return None;
        }
        let n = self.len as f64;
        let items =
            || (0..self.len).map(|k| &self.ring[(self.head + self.ring.len() - 1 - k) % self.ring.len()]);
        let (mut mw, mut mf) = (Vector3::zeros(), Vector3::zeros());
        for (w, f) in items() {
            mw += w;
            mf += f;
        }
        mw /= n;
        mf /= n;
        let (mut vw, mut vf) = (Vector3::<f64>::zeros(), Vector3::<f64>::zeros());
        for (w, f) in items() {
            vw += (w - mw).component_mul(&(w - mw));
            vf += (f - mf).component_mul(&(f - mf));
        }
        let k = if self.len > 1 { 1.0 / ((n - 1.0) * n) } else { 0.0 };
        Some(RateMean { w_radps: (mw, vw * k), f_mps2: (mf, vf * k) })
    }
}

/// The predicted motion of one dropout (module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DropoutPrediction {
    rate_b: Vector3<f64>,
    accel_b: Vector3<f64>,
    corr_time_s: f64,
}

impl DropoutPrediction {
    /// The prediction from the recent samples `mean` (None: `fallback`, the first sample after
    /// the dropout, counts as the mean) at the filter's state at the dropout start.
    pub fn new(
        mean: Option<RateMean>,
        fallback: &ImuIncrement,
        x: &InsState,
        motion: &UnmeasuredMotion,
    ) -> Self {
        let mean = mean.unwrap_or_else(|| {
            let dt = fallback.dt_s.max(f64::MIN_POSITIVE);
            RateMean {
                w_radps: (fallback.dtheta_rad / dt, Vector3::zeros()),
                f_mps2: (fallback.dvel_mps / dt, Vector3::zeros()),
            }
        });
        let c_nb = x.c_bn().transpose();
        let e = &x.imu_errors;
        let m_w = mean.w_radps.0 - e.gyro_bias_radps - c_nb * omega_ie_n(x.pva.pos.lat_rad);
        let m_a = mean.f_mps2.0 - e.accel_bias_mps2 + c_nb * gravity_n(&x.pva.pos);
        let shrink = |m: Vector3<f64>, var: Vector3<f64>, s: [f64; 3]| {
            Vector3::from_fn(|i, _| {
                let s2 = s[i] * s[i];
                if s2 + var[i] > 0.0 {
                    m[i] * s2 / (s2 + var[i])
                } else {
                    0.0
                }
            })
        };
        Self {
            rate_b: shrink(m_w, mean.w_radps.1, motion.rate_std_ned_radps),
            accel_b: shrink(m_a, mean.f_mps2.1, motion.accel_std_ned_mps2),
            corr_time_s: motion.corr_time_s,
        }
    }

    /// The raw angular rate and specific force (body, with the estimated biases) predicted
    /// `elapsed_s` into the dropout at the state `x` of that sub-step.
    pub fn rates_at(&self, x: &InsState, elapsed_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let decay = if self.corr_time_s > 0.0 { (-elapsed_s / self.corr_time_s).exp() } else { 0.0 };
        let c_nb = x.c_bn().transpose();
        let e = &x.imu_errors;
        let w = self.rate_b * decay + c_nb * omega_ie_n(x.pva.pos.lat_rad) + e.gyro_bias_radps;
        let f = self.accel_b * decay - c_nb * gravity_n(&x.pva.pos) + e.accel_bias_mps2;
        (w, f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vibration_is_discarded_a_turn_is_kept() {
        let dt = 0.1;
        let mut r = RecentRates::new(dt);
        // ±3 deg/s of roll-rate vibration with a small mean, a steady 10 deg/s yaw rate.
        for k in 0..10 {
            let vib = if k % 2 == 0 { 3.0 } else { -2.0 };
            let w = Vector3::new(vib, 0.0, 10.0).map(f64::to_radians);
            r.push(&ImuIncrement {
                t_s: k as f64 * dt,
                dt_s: dt,
                dtheta_rad: w * dt,
                dvel_mps: Vector3::zeros(),
            });
        }
        let m = r.mean().unwrap_or_else(|| panic!("no mean"));
        assert!((m.w_radps.0.x.to_degrees() - 0.5).abs() < 1e-9);
        let mo = UnmeasuredMotion::ROAD_VEHICLE;
        let shrink = |i: usize| {
            let s2 = mo.rate_std_ned_radps[i].powi(2);
            s2 / (s2 + m.w_radps.1[i])
        };
        // Roll: 0.3 deg/s of motion σ against 2.5/√10 deg/s of noise of the mean: mostly discarded.
        assert!(shrink(0) < 0.2, "{}", shrink(0));
        // Yaw: no spread, kept whole.
        assert!((shrink(2) - 1.0).abs() < 1e-12, "{}", shrink(2));
    }
}

//! Body vibration of the simulated vehicle: the small velocities that break the motion
//! constraints of a real car — lateral and vertical body velocity while driving (what the
//! non-holonomic constraint neglects) and a residual motion at rest (what ZUPT neglects).
//!
//! Without it the simulated vehicle satisfies NHC and ZUPT *exactly*, so their innovations
//! contain no measurement noise at all and their NIS cannot be checked (it stays far below
//! its χ² bounds whatever R is).
//!
//! # Model
//! Each channel c is a unit-RMS band-limited random velocity, a sum of K sinusoids with
//! stratified random frequencies f_k in the band [f_lo, f_hi] and random phases θ_k:
//!
//! u_c(t) = √(2/K) Σ_k sin(2π f_k t + θ_k),  its displacement d_c(t) = −√(2/K) Σ_k cos(2π f_k t + θ_k)/(2π f_k),
//!
//! so that ḋ_c = u_c exactly and the position stays bounded (zero-mean displacement, a few
//! millimetres). Its autocorrelation is (1/K) Σ cos(2π f_k τ) ≈ sinc-like; with the default
//! band [2, 12] Hz (10 Hz wide) it vanishes at every multiple of 0.1 s, so constraint updates
//! every ≥ 0.1 s see practically independent noise — the white measurement noise the filter
//! assumes.
//!
//! The body displacement (FRD) blends a moving and a resting set of channels by smooth
//! weights of the horizontal speed V: m(V) = V²/(V² + V_m²) (V_m = 0.1 m/s: full above the speeds where NHC applies) and
//! r(V) = V_r²/(V² + V_r²) (V_r = 0.1 m/s):
//!
//! D^b(t) = [r σ_r d_x, m σ_y d_y + r σ_r d_y', m σ_z d_z + r σ_r d_z'].
//!
//! The trajectory's NED position is shifted by C_b^n D^b and its velocity by the exact time
//! derivative d/dt(C_b^n D^b) = Ċ_b^n D^b + C_b^n Ḋ^b (Ċ and the weights' rates by central
//! differences of the smooth nominal motion), so velocity and position stay consistent and
//! the IMU increments, which the simulator derives from the trajectory, sense the vibration.
//! The attitude is not vibrated (no angular vibration). The odometer measures the nominal
//! wheel speed (the wheels do not turn at rest).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::rng::Rng;
use super::SimError;

/// Sinusoids per channel.
const COMPONENTS: usize = 32;
/// Speed scale of the moving weight m(V) (m/s).
const MOVING_SPEED_MPS: f64 = 0.1;
/// Speed scale of the resting weight r(V) (m/s).
const REST_SPEED_MPS: f64 = 0.1;

fn default_band() -> [f64; 2] {
    [2.0, 12.0]
}

/// The vibration of the simulated vehicle (YAML `vibration:`; none by default).
///
/// ```
/// use simulator::simulate::vibration::VibrationConfig;
/// let v: VibrationConfig =
///     scenarios::yaml::from_str("moving_lateral_vertical_rms_mps: [0.05, 0.03]\nrest_rms_mps: 0.002").unwrap();
/// assert_eq!(v.band_hz, [2.0, 12.0]);
/// assert!(v.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VibrationConfig {
    /// RMS of the body-y (lateral) and body-z (vertical) velocity while driving (m/s).
    pub moving_lateral_vertical_rms_mps: [f64; 2],
    /// RMS of each body-axis velocity at rest (m/s).
    pub rest_rms_mps: f64,
    /// Frequency band of the vibration (Hz); default [2, 12].
    #[serde(default = "default_band")]
    pub band_hz: [f64; 2],
}

impl VibrationConfig {
    /// Checks the values (non-negative RMS, 0 < f_lo < f_hi ≤ 50 Hz).
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |key: &str, message: String| SimError::Invalid { key: format!("vibration.{key}"), message };
        let [y, z] = self.moving_lateral_vertical_rms_mps;
        for (key, v) in [
            ("moving_lateral_vertical_rms_mps", y),
            ("moving_lateral_vertical_rms_mps", z),
            ("rest_rms_mps", self.rest_rms_mps),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(key, format!("must be ≥ 0 m/s (got {v})")));
            }
        }
        let [lo, hi] = self.band_hz;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo < hi && hi <= 50.0) {
            return Err(bad("band_hz", format!("must satisfy 0 < low < high ≤ 50 Hz (got [{lo}, {hi}])")));
        }
        Ok(())
    }
}

/// One unit-RMS channel: frequencies ω_k (rad/s) and phases θ_k.
#[derive(Debug, Clone, PartialEq)]
struct Channel {
    omega: [f64; COMPONENTS],
    phase: [f64; COMPONENTS],
}

impl Channel {
    fn draw(rng: &mut Rng, band: [f64; 2]) -> Self {
        let tau = std::f64::consts::TAU;
        let mut omega = [0.0; COMPONENTS];
        let mut phase = [0.0; COMPONENTS];
        for k in 0..COMPONENTS {
            let f = band[0] + (band[1] - band[0]) * (k as f64 + rng.uniform()) / COMPONENTS as f64;
            omega[k] = tau * f;
            phase[k] = tau * rng.uniform();
        }
        Self { omega, phase }
    }

    /// (displacement d(t) (s · unit), velocity u(t) = ḋ(t) (unit)).
    fn eval(&self, t: f64) -> (f64, f64) {
        let a = (2.0 / COMPONENTS as f64).sqrt();
        let (mut d, mut u) = (0.0, 0.0);
        for (w, p) in self.omega.iter().zip(&self.phase) {
            let (s, c) = (w * t + p).sin_cos();
            d -= c / w;
            u += s;
        }
        (a * d, a * u)
    }
}

/// The drawn vibration of one simulation (deterministic from the seed).
#[derive(Debug, Clone, PartialEq)]
pub struct Vibration {
    cfg: VibrationConfig,
    /// Moving: body y, body z.
    moving: [Channel; 2],
    /// Resting: body x, y, z.
    rest: [Channel; 3],
}

/// Blend weights m(V), r(V) of the horizontal speed V and their derivatives dm/dV, dr/dV.
fn weights(speed: f64) -> (f64, f64, f64, f64) {
    let v2 = speed * speed;
    let (m2, r2) = (MOVING_SPEED_MPS * MOVING_SPEED_MPS, REST_SPEED_MPS * REST_SPEED_MPS);
    let (dm, dr) = (v2 + m2, v2 + r2);
    (v2 / dm, r2 / dr, 2.0 * speed * m2 / (dm * dm), -2.0 * speed * r2 / (dr * dr))
}

impl Vibration {
    /// Draws the channels from `rng` (a stream of its own).
    pub fn new(cfg: &VibrationConfig, rng: &mut Rng) -> Self {
        let b = cfg.band_hz;
        Self {
            cfg: *cfg,
            moving: [Channel::draw(rng, b), Channel::draw(rng, b)],
            rest: [Channel::draw(rng, b), Channel::draw(rng, b), Channel::draw(rng, b)],
        }
    }

    /// Body displacement D^b and its rate Ḋ^b at `t`, given the horizontal speed V and its
    /// rate V̇ (the weights' rates are dm/dV·V̇ and dr/dV·V̇).
    pub fn body(&self, t: f64, speed: f64, speed_rate: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (m, r, dm_dv, dr_dv) = weights(speed);
        let (dm, dr) = (dm_dv * speed_rate, dr_dv * speed_rate);
        let [sy, sz] = self.cfg.moving_lateral_vertical_rms_mps;
        let sr = self.cfg.rest_rms_mps;
        let (my, mz) = (self.moving[0].eval(t), self.moving[1].eval(t));
        let (rx, ry, rz) = (self.rest[0].eval(t), self.rest[1].eval(t), self.rest[2].eval(t));
        let d = Vector3::new(r * sr * rx.0, m * sy * my.0 + r * sr * ry.0, m * sz * mz.0 + r * sr * rz.0);
        let dd = Vector3::new(
            sr * (dr * rx.0 + r * rx.1),
            sy * (dm * my.0 + m * my.1) + sr * (dr * ry.0 + r * ry.1),
            sz * (dm * mz.0 + m * mz.1) + sr * (dr * rz.0 + r * rz.1),
        );
        (d, dd)
    }

    /// NED displacement C D^b and velocity Ċ D^b + C Ḋ^b, given C_b^n and Ċ_b^n.
    pub fn ned(
        &self,
        t: f64,
        speed: f64,
        speed_rate: f64,
        c_bn: &Matrix3<f64>,
        c_bn_rate: &Matrix3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let (d, dd) = self.body(t, speed, speed_rate);
        (c_bn * d, c_bn_rate * d + c_bn * dd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> VibrationConfig {
        VibrationConfig {
            moving_lateral_vertical_rms_mps: [0.05, 0.03],
            rest_rms_mps: 0.002,
            band_hz: [2.0, 12.0],
        }
    }

    #[test]
    fn channel_velocity_is_the_derivative_of_its_displacement_and_has_unit_rms() {
        let c = Channel::draw(&mut Rng::new(3, 7), [2.0, 12.0]);
        let h = 1e-5;
        let (mut sum2, n) = (0.0, 200_000);
        for i in 0..n {
            let t = i as f64 * 0.001;
            let (_, u) = c.eval(t);
            sum2 += u * u;
            if i % 997 == 0 {
                let num = (c.eval(t + h).0 - c.eval(t - h).0) / (2.0 * h);
                assert!((num - u).abs() < 1e-6, "t {t}: {num} vs {u}");
            }
        }
        let rms = (sum2 / n as f64).sqrt();
        assert!((rms - 1.0).abs() < 0.1, "rms {rms}");
    }

    #[test]
    fn uncorrelated_at_multiples_of_a_tenth_of_a_second() {
        let c = Channel::draw(&mut Rng::new(5, 7), [2.0, 12.0]);
        for lag in [0.1, 0.2, 0.5] {
            let (mut num, mut den) = (0.0, 0.0);
            for i in 0..400_000 {
                let t = i as f64 * 0.001;
                let (a, b) = (c.eval(t).1, c.eval(t + lag).1);
                num += a * b;
                den += a * a;
            }
            assert!((num / den).abs() < 0.1, "lag {lag}: correlation {}", num / den);
        }
    }

    #[test]
    fn weights_select_moving_or_resting_channels() {
        let v = Vibration::new(&cfg(), &mut Rng::new(1, 7));
        // At rest only the resting set moves (all three axes, small).
        let (d, dd) = v.body(3.0, 0.0, 0.0);
        assert!(d.x != 0.0 && dd.x.abs() < 0.02 && dd.norm() > 0.0);
        // Fast: the forward axis is still, y/z carry the moving vibration.
        let (_, dd) = v.body(3.0, 12.0, 0.0);
        assert!(dd.x.abs() < 1e-6 && dd.y.abs() > 0.0);
        // The weights' rates make Ḋ the derivative of D along a speed ramp V = t.
        let h = 1e-6;
        for t in [0.05, 0.5, 2.0] {
            let num = (v.body(t + h, t + h, 1.0).0 - v.body(t - h, t - h, 1.0).0) / (2.0 * h);
            assert!((num - v.body(t, t, 1.0).1).norm() < 1e-6);
        }
    }

    #[test]
    fn rejects_bad_values() {
        let mut c = cfg();
        c.rest_rms_mps = -1.0;
        assert!(c.validate().unwrap_err().to_string().contains("vibration.rest_rms_mps"));
        let mut c = cfg();
        c.band_hz = [5.0, 2.0];
        assert!(c.validate().unwrap_err().to_string().contains("vibration.band_hz"));
        let mut c = cfg();
        c.moving_lateral_vertical_rms_mps = [f64::NAN, 0.0];
        assert!(c.validate().is_err());
    }
}

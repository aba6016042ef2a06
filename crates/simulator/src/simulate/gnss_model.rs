//! GNSS position and odometer models.
//!
//! GNSS: at every epoch t₀ + j/rate (j ≥ 1) outside the outages, the antenna position
//! r_ant^e = r_imu^e + C_n^e C_b^n l^b (exact, through ECEF) plus white noise N(0, σ²) in
//! north, east and down, moved by D_R⁻¹; with probability `outliers.probability` an extra
//! error of `outliers.magnitude_m` in a uniformly random 3-D direction is added; with
//! `correlated_error` a time-correlated error e(t) is added too, a first-order Gauss–Markov
//! process per N, E, D component of steady-state σ and correlation time τ, drawn exactly at
//! the epochs: e(t₀) ~ N(0, σ²), e(t + Δ) = a e(t) + √(1 − a²) σ w, a = e^(−Δ/τ), w ~ N(0, 1)
//! (its own random stream: without it every other error is unchanged). The file reports the
//! configured white σ (what a receiver would claim; outliers are not flagged, the correlated
//! part is not in the std, as with a real receiver's code-based std).
//!
//! Odometer: the speed along the body's forward axis at t − `latency_s` plus white noise, at its
//! own rate.

use ins_models::earth::{c_ne, ecef_to_geodetic, geodetic_to_ecef, offset_ned};
use ins_models::types::{Geodetic, Pva};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::rng::Rng;
use super::SimError;

/// Rare large GNSS errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutlierConfig {
    /// Probability that an epoch is an outlier (0–1).
    pub probability: f64,
    /// Size of the outlier error (m), in a random direction.
    pub magnitude_m: f64,
}

/// A time-correlated GNSS position error (multipath, atmosphere, orbit and clock errors of a
/// code-based solution): a first-order Gauss–Markov process per N, E, D component (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CorrelatedGnssError {
    /// Steady-state 1σ north, east, down (m).
    pub std_ned_m: [f64; 3],
    /// Correlation time τ (s).
    pub corr_time_s: f64,
}

/// The correlated error along the GNSS epochs, drawn from its own random stream.
#[derive(Debug, Clone)]
pub struct CorrelatedErrorProcess {
    cfg: CorrelatedGnssError,
    rng: Rng,
    /// The last epoch (s since the start) and its error.
    last: Option<(f64, Vector3<f64>)>,
}

impl CorrelatedErrorProcess {
    /// The process of `cfg`, drawn from `rng`.
    pub fn new(cfg: CorrelatedGnssError, rng: Rng) -> Self {
        Self { cfg, rng, last: None }
    }

    /// The error at `t_s` (non-decreasing from call to call): stationary at the first call,
    /// then the exact transition from the last epoch (module docs).
    pub fn at(&mut self, t_s: f64) -> Vector3<f64> {
        let sigma = Vector3::from(self.cfg.std_ned_m);
        let e = match self.last {
            None => self.rng.normal3(&sigma),
            Some((t0, e0)) => {
                let a = (-(t_s - t0).max(0.0) / self.cfg.corr_time_s).exp();
                e0 * a + self.rng.normal3(&(sigma * (1.0 - a * a).sqrt()))
            }
        };
        self.last = Some((t_s, e));
        e
    }
}

/// The simulated GNSS receiver (position solutions).
///
/// ```
/// use simulator::simulate::gnss_model::GnssConfig;
/// let g = GnssConfig { rate_hz: 1.0, pos_std_ned_m: [0.3, 0.3, 0.6], lever_arm_m: [0.0; 3],
///     outages_start_duration_s: vec![[100.0, 30.0]], outliers: None, latency_s: 0.0,
///     correlated_error: None };
/// assert!(g.validate().is_ok());
/// assert!(g.in_outage(110.0) && !g.in_outage(130.0));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssConfig {
    /// Solution rate (Hz).
    pub rate_hz: f64,
    /// White position noise std north, east, down (m), also written as the reported std.
    pub pos_std_ned_m: [f64; 3],
    /// Antenna position in the body frame, forward, right, down (m).
    #[serde(default)]
    pub lever_arm_m: [f64; 3],
    /// Outages as `[start_s, duration_s]`, relative to the start of the simulation; epochs
    /// with start ≤ t − t₀ < start + duration are dropped.
    #[serde(default)]
    pub outages_start_duration_s: Vec<[f64; 2]>,
    /// Outliers (none by default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outliers: Option<OutlierConfig>,
    /// Latency of the time tags (s): the fix tagged t is the antenna at t − latency_s
    /// (> 0: tags late, < 0: early), as a receiver whose tags are off.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub latency_s: f64,
    /// A time-correlated error added to the white noise (none by default; module docs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub correlated_error: Option<CorrelatedGnssError>,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl GnssConfig {
    /// Checks the values; the message names the key.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |key: &str, message: String| Err(SimError::Invalid { key: format!("gnss.{key}"), message });
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 100.0) {
            return bad("rate_hz", format!("must be in (0, 100] Hz (got {})", self.rate_hz));
        }
        if !self.pos_std_ned_m.iter().all(|s| s.is_finite() && *s > 0.0) {
            return bad("pos_std_ned_m", format!("must be > 0 (got {:?})", self.pos_std_ned_m));
        }
        if !(self.latency_s.is_finite() && self.latency_s.abs() <= 1.0) {
            return bad("latency_s", format!("must be within ±1 s (got {})", self.latency_s));
        }
        if !self.lever_arm_m.iter().all(|s| s.is_finite()) {
            return bad("lever_arm_m", "must be finite".into());
        }
        for (k, [s, d]) in self.outages_start_duration_s.iter().enumerate() {
            if !(s.is_finite() && d.is_finite() && *d >= 0.0) {
                return bad(
                    &format!("outages_start_duration_s[{k}]"),
                    format!("needs a finite start and a duration ≥ 0 (got [{s}, {d}])"),
                );
            }
        }
        if let Some(c) = &self.correlated_error {
            if !c.std_ned_m.iter().all(|s| s.is_finite() && *s >= 0.0) {
                return bad("correlated_error.std_ned_m", format!("must be ≥ 0 (got {:?})", c.std_ned_m));
            }
            if !(c.corr_time_s.is_finite() && c.corr_time_s > 0.0) {
                return bad("correlated_error.corr_time_s", format!("must be > 0 s (got {})", c.corr_time_s));
            }
        }
        if let Some(o) = &self.outliers {
            if !(o.probability.is_finite() && (0.0..=1.0).contains(&o.probability)) {
                return bad("outliers.probability", format!("must be in [0, 1] (got {})", o.probability));
            }
            if !(o.magnitude_m.is_finite() && o.magnitude_m >= 0.0) {
                return bad("outliers.magnitude_m", format!("must be ≥ 0 (got {})", o.magnitude_m));
            }
        }
        Ok(())
    }

    /// True when `t_rel_s` (seconds since the start) falls in an outage.
    pub fn in_outage(&self, t_rel_s: f64) -> bool {
        self.outages_start_duration_s.iter().any(|[s, d]| t_rel_s >= *s && t_rel_s < s + d)
    }
}

/// The odometer (forward speed).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdometerConfig {
    /// Output rate (Hz).
    pub rate_hz: f64,
    /// White noise std of the speed (m/s).
    pub speed_std_mps: f64,
    /// Latency of the time tags (s): the speed tagged t is the vehicle's at t − latency_s
    /// (> 0: late, the speed lags; < 0: early, it leads; the odometer's `odo_time_offset`
    /// estimates this). Default 0.
    #[serde(default)]
    pub latency_s: f64,
    /// 1σ of each sample's own time error (s): the speed tagged t is the vehicle's at
    /// t − latency_s + δt, δt ~ N(0, σ²) independent from sample to sample (a logger that
    /// samples somewhere inside its interval; the odometer's `time_tag_std_s` models it).
    /// Default 0.
    #[serde(default)]
    pub time_jitter_std_s: f64,
}

impl OdometerConfig {
    /// Checks the values; the message names the key.
    pub fn validate(&self) -> Result<(), SimError> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 1000.0) {
            return Err(SimError::Invalid {
                key: "odometer.rate_hz".into(),
                message: format!("must be in (0, 1000] Hz (got {})", self.rate_hz),
            });
        }
        if !(self.speed_std_mps.is_finite() && self.speed_std_mps >= 0.0) {
            return Err(SimError::Invalid {
                key: "odometer.speed_std_mps".into(),
                message: format!("must be ≥ 0 (got {})", self.speed_std_mps),
            });
        }
        if !(self.latency_s.is_finite() && self.latency_s.abs() <= 1.0) {
            return Err(SimError::Invalid {
                key: "odometer.latency_s".into(),
                message: format!("must be within ±1 s (got {})", self.latency_s),
            });
        }
        if !(self.time_jitter_std_s.is_finite() && (0.0..=1.0).contains(&self.time_jitter_std_s)) {
            return Err(SimError::Invalid {
                key: "odometer.time_jitter_std_s".into(),
                message: format!("must be in [0, 1] s (got {})", self.time_jitter_std_s),
            });
        }
        Ok(())
    }
}

/// The true antenna position for the IMU state `pva` and the lever arm `l^b` (FRD, m).
pub fn antenna_position(pva: &Pva, lever_arm_m: &Vector3<f64>) -> Geodetic {
    if lever_arm_m.iter().all(|x| *x == 0.0) {
        return pva.pos;
    }
    let c_n_e = c_ne(pva.pos.lat_rad, pva.pos.lon_rad);
    let r = geodetic_to_ecef(&pva.pos) + c_n_e * (pva.q_bn * lever_arm_m);
    ecef_to_geodetic(&r)
}

/// One noisy GNSS fix at the antenna, with `correlated_ned_m` (the time-correlated error of
/// the epoch, N, E, D m) added: (position, was it an outlier).
pub fn noisy_fix(
    cfg: &GnssConfig,
    pva: &Pva,
    correlated_ned_m: &Vector3<f64>,
    rng: &mut Rng,
) -> (Geodetic, bool) {
    let truth = antenna_position(pva, &Vector3::from(cfg.lever_arm_m));
    let mut err = rng.normal3(&Vector3::from(cfg.pos_std_ned_m)) + correlated_ned_m;
    let mut outlier = false;
    if let Some(o) = &cfg.outliers {
        // Draw both numbers every epoch so the noise stream does not depend on the outcome.
        let u = rng.uniform();
        let dir = Vector3::new(rng.normal(), rng.normal(), rng.normal());
        if u < o.probability && dir.norm() > 0.0 {
            err += dir.normalize() * o.magnitude_m;
            outlier = true;
        }
    }
    (offset_ned(&truth, &err), outlier)
}

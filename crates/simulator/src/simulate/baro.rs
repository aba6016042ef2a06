//! The simulated barometer: pressure altitude with white noise and a drifting bias
//! (`baro:` in the simulation configuration), written as `baro.txt` (`t_s altitude_m` lines,
//! GPS seconds of week, the `timed_scalar` source format of `data.sources`).
//!
//! Model, at each epoch t_j = j / rate_hz:
//!
//! > z_j = h(t_j) + b_j + n_j,  n_j ~ N(0, σ_n²),  b_j = b_{j−1} + q √(t_j − t_{j−1}) w_j,
//! > b_0 = `initial_bias_m`, w_j ~ N(0, 1)
//!
//! with h the true ellipsoidal height of the IMU centre, σ_n = `noise_std_m` and q =
//! `bias_random_walk_m_per_sqrt_s` (a random walk: the slow drift of the weather and of the
//! sensor; the datum offset between pressure altitude and ellipsoidal height is part of b_0).
//! Its own random stream (stream 5 of the seed), so adding a barometer changes no other file.

use super::{rng, writer, SimError};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The barometer file name.
pub const BARO_FILE: &str = "baro.txt";

/// A barometric altimeter (YAML `baro:` of a simulation).
///
/// ```yaml
/// baro: { rate_hz: 10, noise_std_m: 0.3, initial_bias_m: 3.0, bias_random_walk_m_per_sqrt_s: 0.01 }
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaroConfig {
    /// Output rate (Hz).
    pub rate_hz: f64,
    /// White noise 1σ of one reading (m).
    pub noise_std_m: f64,
    /// Bias at the start (m).
    #[serde(default)]
    pub initial_bias_m: f64,
    /// Random walk of the bias (m/√s).
    #[serde(default)]
    pub bias_random_walk_m_per_sqrt_s: f64,
}

impl BaroConfig {
    /// Checks the values; the message names the key.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |key: &str, message: String| SimError::Invalid { key: format!("baro.{key}"), message };
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 1000.0) {
            return Err(bad("rate_hz", format!("must be in (0, 1000] Hz (got {})", self.rate_hz)));
        }
        for (key, v) in [
            ("noise_std_m", self.noise_std_m),
            ("bias_random_walk_m_per_sqrt_s", self.bias_random_walk_m_per_sqrt_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(key, format!("must be ≥ 0 (got {v})")));
            }
        }
        if !self.initial_bias_m.is_finite() {
            return Err(bad("initial_bias_m", format!("must be finite (got {})", self.initial_bias_m)));
        }
        Ok(())
    }
}

/// Writes the barometer file for a run of `duration_s` starting at `t0_sow_s`, from the true
/// height `height_m(t)` (t from the start, s); returns the number of readings.
pub fn write_baro(
    cfg: &BaroConfig,
    seed: u64,
    t0_sow_s: f64,
    duration_s: f64,
    height_m: impl Fn(f64) -> f64,
    path: &Path,
) -> Result<u64, SimError> {
    let mut w = writer::TextWriter::create(path)?;
    let mut rng = rng::Rng::new(seed, 5);
    let n = (duration_s * cfg.rate_hz + 1e-6).floor() as u64;
    let (mut bias, mut last_t) = (cfg.initial_bias_m, 0.0);
    for j in 1..=n {
        let t = j as f64 / cfg.rate_hz;
        bias += cfg.bias_random_walk_m_per_sqrt_s * (t - last_t).sqrt() * rng.normal();
        last_t = t;
        let z = height_m(t) + bias + cfg.noise_std_m * rng.normal();
        w.fmt_line(format_args!("{:.4} {z:.4}", t0_sow_s + t))?;
    }
    w.finish()?;
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The file's readings minus the height are the bias plus noise: their mean is the initial
    /// bias within its sampling error, their spread that of the noise and the drift.
    #[test]
    fn readings_are_height_plus_bias_plus_noise() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(BARO_FILE);
        let cfg = BaroConfig {
            rate_hz: 10.0,
            noise_std_m: 0.3,
            initial_bias_m: 3.0,
            bias_random_walk_m_per_sqrt_s: 0.0,
        };
        let n = write_baro(&cfg, 7, 1000.0, 100.0, |t| 20.0 + 0.5 * t, &path).unwrap();
        assert_eq!(n, 1000);
        let text = std::fs::read_to_string(&path).unwrap();
        let r: Vec<f64> = text
            .lines()
            .map(|l| {
                let c: Vec<f64> = l.split_whitespace().map(|v| v.parse().unwrap()).collect();
                c[1] - (20.0 + 0.5 * (c[0] - 1000.0))
            })
            .collect();
        let mean = r.iter().sum::<f64>() / r.len() as f64;
        let std = (r.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (r.len() - 1) as f64).sqrt();
        assert!((mean - 3.0).abs() < 4.0 * 0.3 / (1000f64).sqrt(), "mean {mean}");
        assert!((std - 0.3).abs() < 0.03, "std {std}");
        // With a random walk (the same seed, so the same draws) the readings differ by the
        // bias path alone, whose increments have the 1σ q √dt.
        let drift = BaroConfig { bias_random_walk_m_per_sqrt_s: 0.5, ..cfg };
        write_baro(&drift, 7, 1000.0, 100.0, |t| 20.0 + 0.5 * t, &path).unwrap();
        let values = |text: &str| -> Vec<f64> {
            text.lines().map(|l| l.split_whitespace().nth(1).unwrap().parse::<f64>().unwrap()).collect()
        };
        let (a, b) = (values(&text), values(&std::fs::read_to_string(&path).unwrap()));
        let path_m: Vec<f64> = a.iter().zip(&b).map(|(x, y)| y - x).collect();
        let inc: Vec<f64> = path_m.windows(2).map(|w| w[1] - w[0]).collect();
        let inc_std = (inc.iter().map(|v| v * v).sum::<f64>() / inc.len() as f64).sqrt();
        let expect = 0.5 * 0.1f64.sqrt();
        assert!((inc_std - expect).abs() < 0.1 * expect, "bias increments {inc_std} vs {expect}");
        assert!(BaroConfig { noise_std_m: -1.0, ..cfg }
            .validate()
            .unwrap_err()
            .to_string()
            .contains("baro.noise_std_m"));
    }
}

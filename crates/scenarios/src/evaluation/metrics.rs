//! Error statistics (RMSE, maxima, share inside 3σ) and their streaming accumulator.

use nalgebra::Vector3;
use serde::{Deserialize, Deserializer, Serialize};

/// Deserialises an f64 that may have been written as `null` (serde_json writes non-finite
/// numbers as `null`) — `null` becomes NaN.
fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn pair_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<(f64, f64), D::Error> {
    let (a, b) = <(Option<f64>, Option<f64>)>::deserialize(d)?;
    Ok((a.unwrap_or(f64::NAN), b.unwrap_or(f64::NAN)))
}

/// A north/east/down triple.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Ned {
    /// North.
    #[serde(deserialize_with = "f64_or_nan")]
    pub n: f64,
    /// East.
    #[serde(deserialize_with = "f64_or_nan")]
    pub e: f64,
    /// Down.
    #[serde(deserialize_with = "f64_or_nan")]
    pub d: f64,
}

/// A roll/pitch/yaw triple.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Rpy {
    /// Roll.
    #[serde(deserialize_with = "f64_or_nan")]
    pub roll: f64,
    /// Pitch.
    #[serde(deserialize_with = "f64_or_nan")]
    pub pitch: f64,
    /// Yaw.
    #[serde(deserialize_with = "f64_or_nan")]
    pub yaw: f64,
}

impl Ned {
    fn from_array(a: [f64; 3]) -> Self {
        Self { n: a[0], e: a[1], d: a[2] }
    }

    /// Mean of the three components.
    pub fn mean(&self) -> f64 {
        (self.n + self.e + self.d) / 3.0
    }
}

impl Rpy {
    fn from_array(a: [f64; 3]) -> Self {
        Self { roll: a[0], pitch: a[1], yaw: a[2] }
    }

    /// Mean of the three components.
    pub fn mean(&self) -> f64 {
        (self.roll + self.pitch + self.yaw) / 3.0
    }
}

/// Share (%) of the scored epochs whose error lies inside ±3σ of the solution's covariance,
/// per axis. Each part is `None` when no scored epoch had that σ.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Within3Sigma {
    /// Position N, E, D.
    pub pos: Option<Ned>,
    /// Velocity N, E, D.
    pub vel: Option<Ned>,
    /// Attitude roll, pitch, yaw (the σ of the attitude error φ).
    pub att: Option<Rpy>,
}

/// Accuracy of a solution against a reference trajectory (SPEC §6). Errors are
/// solution − reference, in NED metres at the reference point.
///
/// With no scored epoch (`epochs == 0`) the position fields are NaN (written as `null` in
/// JSON, read back as NaN).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Metrics {
    /// Scored epochs (reference epochs for [`super::Evaluator`], GNSS epochs for
    /// [`super::evaluate_gnss`]).
    pub epochs: usize,
    /// Position RMSE per axis (m).
    pub pos_rmse_m: Ned,
    /// √(RMSE_N² + RMSE_E²) (m).
    #[serde(deserialize_with = "f64_or_nan")]
    pub horizontal_rmse_m: f64,
    /// RMSE of the down error (m).
    #[serde(deserialize_with = "f64_or_nan")]
    pub vertical_rmse_m: f64,
    /// √(RMSE_N² + RMSE_E² + RMSE_D²) (m).
    #[serde(deserialize_with = "f64_or_nan")]
    pub rmse_3d_m: f64,
    /// Largest horizontal error (m).
    #[serde(deserialize_with = "f64_or_nan")]
    pub horizontal_max_m: f64,
    /// Largest |down error| (m).
    #[serde(deserialize_with = "f64_or_nan")]
    pub vertical_max_m: f64,
    /// Velocity RMSE per axis (m/s), over the epochs whose reference has velocity.
    pub vel_rmse_mps: Option<Ned>,
    /// 3-D velocity RMSE (m/s).
    pub vel_rmse_3d_mps: Option<f64>,
    /// Attitude RMSE (deg), over the epochs whose reference has attitude; angle differences
    /// wrapped to ±180°.
    pub att_rmse_deg: Option<Rpy>,
    /// Share of the epochs inside ±3σ, per axis (%).
    pub within_3sigma_pct: Option<Within3Sigma>,
    /// Epochs scored for velocity.
    #[serde(default)]
    pub vel_epochs: usize,
    /// Epochs scored for attitude.
    #[serde(default)]
    pub att_epochs: usize,
    /// Time of the first and the last scored epoch (s).
    #[serde(deserialize_with = "pair_or_nan")]
    pub time_span_s: (f64, f64),
}

impl Metrics {
    /// Mean over the position axes of the share inside ±3σ (%), if known.
    pub fn pos_within_3sigma_mean_pct(&self) -> Option<f64> {
        self.within_3sigma_pct.as_ref().and_then(|w| w.pos).map(|p| p.mean())
    }
}

/// Sums for the RMSE and the 3σ share of one 3-axis quantity.
#[derive(Debug, Clone, Default)]
pub(crate) struct AxisStats {
    sum_sq: [f64; 3],
    n: usize,
    n_sigma: usize,
    inside: [usize; 3],
}

impl AxisStats {
    /// Adds an error and, when known, its 1σ.
    #[inline]
    pub(crate) fn add(&mut self, err: &Vector3<f64>, sigma: Option<&Vector3<f64>>) {
        for k in 0..3 {
            self.sum_sq[k] += err[k] * err[k];
        }
        self.n += 1;
        if let Some(s) = sigma {
            self.n_sigma += 1;
            for k in 0..3 {
                // NaN σ counts as outside.
                if err[k].abs() <= 3.0 * s[k] {
                    self.inside[k] += 1;
                }
            }
        }
    }

    pub(crate) fn count(&self) -> usize {
        self.n
    }

    fn rmse(&self) -> Option<[f64; 3]> {
        (self.n > 0).then(|| self.sum_sq.map(|s| (s / self.n as f64).sqrt()))
    }

    fn pct(&self) -> Option<[f64; 3]> {
        (self.n_sigma > 0).then(|| self.inside.map(|c| 100.0 * c as f64 / self.n_sigma as f64))
    }
}

/// Streaming accumulator of all metrics (constant memory).
#[derive(Debug, Clone)]
pub(crate) struct Accumulator {
    pub(crate) pos: AxisStats,
    pub(crate) vel: AxisStats,
    /// Attitude errors in radians.
    pub(crate) att: AxisStats,
    h_max: f64,
    v_max: f64,
    t_first: f64,
    t_last: f64,
}

impl Default for Accumulator {
    fn default() -> Self {
        Self {
            pos: AxisStats::default(),
            vel: AxisStats::default(),
            att: AxisStats::default(),
            h_max: 0.0,
            v_max: 0.0,
            t_first: f64::NAN,
            t_last: f64::NAN,
        }
    }
}

impl Accumulator {
    /// Adds a position error at time `t_s`.
    #[inline]
    pub(crate) fn add_pos(&mut self, t_s: f64, err: &Vector3<f64>, sigma: Option<&Vector3<f64>>) {
        self.pos.add(err, sigma);
        self.h_max = self.h_max.max(err.x.hypot(err.y));
        self.v_max = self.v_max.max(err.z.abs());
        if self.t_first.is_nan() {
            self.t_first = t_s;
        }
        self.t_last = t_s;
    }

    pub(crate) fn finish(&self) -> Metrics {
        let epochs = self.pos.count();
        let pos = self.pos.rmse().unwrap_or([f64::NAN; 3]);
        let (h_max, v_max) = if epochs > 0 { (self.h_max, self.v_max) } else { (f64::NAN, f64::NAN) };
        let vel = self.vel.rmse();
        let within = Within3Sigma {
            pos: self.pos.pct().map(Ned::from_array),
            vel: self.vel.pct().map(Ned::from_array),
            att: self.att.pct().map(Rpy::from_array),
        };
        let any_within = within.pos.is_some() || within.vel.is_some() || within.att.is_some();
        Metrics {
            epochs,
            pos_rmse_m: Ned::from_array(pos),
            horizontal_rmse_m: pos[0].hypot(pos[1]),
            vertical_rmse_m: pos[2],
            rmse_3d_m: (pos[0] * pos[0] + pos[1] * pos[1] + pos[2] * pos[2]).sqrt(),
            horizontal_max_m: h_max,
            vertical_max_m: v_max,
            vel_rmse_mps: vel.map(Ned::from_array),
            vel_rmse_3d_mps: vel.map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()),
            att_rmse_deg: self.att.rmse().map(|a| Rpy::from_array(a.map(f64::to_degrees))),
            within_3sigma_pct: any_within.then_some(within),
            vel_epochs: self.vel.count(),
            att_epochs: self.att.count(),
            time_span_s: (self.t_first, self.t_last),
        }
    }
}

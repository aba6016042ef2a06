//! Static (zero-velocity) detection from raw IMU data over a sliding window, for ZUPT/ZARU
//! (SPEC §4, "Static detection").
//!
//! The detector follows the multi-test idea of Rågmark (2021): a window is declared static
//! only when **all** of the following tests pass over the last `window_s` seconds:
//!
//! 1. **Specific-force magnitude**: `| mean_k |f_k| − g | ≤ accel_norm_tol_mps2`
//!    (the "acceleration-magnitude" test of Skog et al. 2010, eq. 8).
//! 2. **Angular-rate magnitude**: `mean_k |ω_k| ≤ gyro_norm_max_deg_per_s` (the
//!    "angular-rate energy" test of Skog et al. 2010, here with the mean norm instead of the
//!    mean squared norm, so that the threshold has the unit of a rate).
//! 3. **Specific-force spread**: `√λ_max(Σ_f) ≤ accel_std_max_mps2`, where `Σ_f` is the 3×3
//!    sample covariance of `f` in the window and `λ_max` its largest eigenvalue, i.e. the
//!    largest standard deviation of `f` along **any** direction (≥ the largest per-axis std;
//!    equal to it in the principal axes). This is the rotation-invariant form of "max over
//!    axes of the std of f" (Skog et al. 2010, acceleration-moving-variance test).
//! 4. **Inter-axis covariance** (Rågmark 2021: motion makes the accelerations of the axes
//!    co-vary, engine vibration much less): `(λ_max − λ_min)/2 ≤ accel_cov_max_mps2_sq`.
//!    `(λ_max − λ_min)/2` is the largest off-diagonal entry `|Σ_ij|` that `Σ_f` can have in
//!    **any** orientation of the sensor axes (for a symmetric matrix the largest off-diagonal
//!    element over all rotations is half the spread of its eigenvalues), so it bounds the
//!    off-diagonal entries in the sensor axes and, unlike them, does not depend on how the
//!    IMU is mounted. It is zero for isotropic noise, however large.
//!
//! All four statistics are invariant under a rotation of the sensor axes, so the detector
//! can be fed in sensor axes, body axes or any fixed rotation of them.
//!
//! A single static window is not yet a decision: the static condition must have held
//! **continuously for `min_duration_s`** before [`StaticDetector::push`] returns `true`
//! (a hysteresis against false ZUPTs, which are worse for the filter than missed ones). The
//! decision drops at the first epoch whose window fails a test.
//!
//! References:
//! - Rågmark, C. (2021). *Zero-velocity detection for land vehicles using IMU data* (multi-test
//!   detector: magnitude, rate and inter-axis covariance of the accelerations).
//! - Skog, I., Händel, P., Nilsson, J.-O., Rantakokko, J. (2010). *Zero-velocity detection — an
//!   algorithm evaluation*, IEEE Trans. Biomed. Eng. 57(11) (SHOE, moving-variance and
//!   magnitude tests).
//! - Groves, P. D. (2013). *Principles of GNSS, Inertial, and Multisensor Integrated Navigation
//!   Systems*, 2nd ed., §15.3 (ZUPT, ZARU, motion detection).
//!
//! # Calibration of the presets
//! See [`StaticDetectorConfig::kingston_tactical`] and [`StaticDetectorConfig::mems_100hz`]:
//! the values were chosen from the distributions of the four statistics on the two recorded
//! drives of this project against the reference "speed < 0.05 m/s" flag.

mod exit_scale;
pub mod self_configuring;

use crate::types::ImuIncrement;
use nalgebra::{Matrix3, Vector3};

/// Thresholds and window of the [`StaticDetector`] (scenario keys; SPEC §4).
///
/// ```
/// use ins_models::static_detector::StaticDetectorConfig;
/// let cfg = StaticDetectorConfig::kingston_tactical();
/// assert!(cfg.validate().is_ok());
/// let mut bad = cfg;
/// bad.window_s = 0.0;
/// assert!(bad.validate().unwrap_err().contains("window_s"));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StaticDetectorConfig {
    /// Sliding window length (s), e.g. 1.0. The window holds `round(window_s / dt)` samples
    /// (at least 2), with `dt` the interval of the first sample.
    pub window_s: f64,
    /// Tolerance of the specific-force magnitude test, `| mean |f| − g | ≤` this (m/s²).
    pub accel_norm_tol_mps2: f64,
    /// Largest mean angular-rate norm over the window (deg/s).
    pub gyro_norm_max_deg_per_s: f64,
    /// Largest standard deviation of `f` along any direction, `√λ_max(Σ_f)` (m/s²).
    pub accel_std_max_mps2: f64,
    /// Largest inter-axis covariance of `f` over all axis orientations,
    /// `(λ_max − λ_min)/2` of `Σ_f` ((m/s²)²).
    pub accel_cov_max_mps2_sq: f64,
    /// The static condition must hold this long without a break before a static decision is
    /// returned (s), e.g. 0.5.
    pub min_duration_s: f64,
}

impl StaticDetectorConfig {
    /// Preset for the Kingston 2008 tactical-grade (HG1700-class, wavelet-denoised, 10 Hz)
    /// IMU of the Kingston drive (`kingston2008-navinst` in the shared data folder): 2 s window, `|mean|f| − g| ≤ 0.05 m/s²`,
    /// `mean|ω| ≤ 0.07 deg/s`, `√λ_max ≤ 0.02 m/s²`, `(λ_max − λ_min)/2 ≤ 2e-4 (m/s²)²`,
    /// 1 s minimum duration.
    ///
    /// Chosen from the distributions of the 1 s statistics against the INSPVA
    /// "speed < 0.05 m/s" flag, then a grid search over window, rate, std, covariance and
    /// duration maximising the recall at a precision ≥ 0.99. Static percentiles (5/50/90 %):
    /// mean |ω| 0.010/0.020/0.052 deg/s, √λ_max 0.005/0.008/0.020 m/s²; moving 5th percentile:
    /// 0.24 deg/s and 0.07 m/s². The remaining false decisions are in slow creeping traffic
    /// (0.05–0.35 m/s at nearly constant speed, which no IMU-only test can tell from rest) and
    /// at the 1 Hz edges of the stops. On the whole drive: precision 0.996, recall 0.85 (see
    /// the tests). The 2 s window and the 1 s run length are what buy the precision (a 1 s
    /// window with 0.5 s gives ≈ 0.98/0.90). With this data the covariance test is not
    /// binding (its threshold is `accel_std_max²/2`, the largest spread the std test lets
    /// through): the denoised tactical noise is nearly isotropic and motion raises the spread
    /// and the std together; it is kept as a backstop for other mounts.
    pub const fn kingston_tactical() -> Self {
        Self {
            window_s: 2.0,
            accel_norm_tol_mps2: 0.05,
            gyro_norm_max_deg_per_s: 0.07,
            accel_std_max_mps2: 0.02,
            accel_cov_max_mps2_sq: 2.0e-4,
            min_duration_s: 1.0,
        }
    }

    /// Preset for a roof-mounted consumer MEMS IMU at 100 Hz with heavy engine vibration while
    /// parked (the rtklibexplorer drive, `rtklibexplorer-drive0708` in the shared data folder: static gyro std
    /// ≈ 0.68/2.6/0.06 deg/s, unfiltered): 1 s window, `|mean|f| − g| ≤ 0.25 m/s²`,
    /// `mean|ω| ≤ 3 deg/s`, `√λ_max ≤ 0.4 m/s²`, `(λ_max − λ_min)/2 ≤ 0.015 (m/s²)²`, 1 s
    /// minimum duration.
    ///
    /// The vibration makes the static statistics overlap the moving ones for the rate and
    /// std tests (static 90 % percentile: mean |ω| 2.5 deg/s, √λ_max 0.20 m/s²; moving 5 %:
    /// 2.4 deg/s, 0.32 m/s²), and the accelerometer reads |f| ≈ 1.013 g at rest, so the
    /// magnitude test has to accept ≈ 0.14 m/s² of error and is nearly useless. Those three
    /// thresholds are only loose backstops. The discriminating test on this drive is the
    /// inter-axis covariance (Rågmark 2021): the engine vibration is a narrow, axis-stable
    /// pattern whose eigenvalue spread stays ≲ 0.016 (m/s²)² (90 %), while driving gives
    /// ≥ 0.026 (95 %). Measured on the drive against "RTK speed < 0.05 m/s": precision 0.985,
    /// recall 0.77. **These values were tuned on that single drive (in-sample)**; another
    /// vehicle, mount or engine speed will need re-tuning, and low-pass filtering the IMU
    /// first (as the source does) is the better route for MEMS data.
    pub const fn mems_100hz() -> Self {
        Self {
            window_s: 1.0,
            accel_norm_tol_mps2: 0.25,
            gyro_norm_max_deg_per_s: 3.0,
            accel_std_max_mps2: 0.4,
            accel_cov_max_mps2_sq: 0.015,
            min_duration_s: 1.0,
        }
    }

    /// Check every key: finite and strictly positive. The error message names the key.
    pub fn validate(&self) -> Result<(), String> {
        let keys = [
            ("window_s", self.window_s),
            ("accel_norm_tol_mps2", self.accel_norm_tol_mps2),
            ("gyro_norm_max_deg_per_s", self.gyro_norm_max_deg_per_s),
            ("accel_std_max_mps2", self.accel_std_max_mps2),
            ("accel_cov_max_mps2_sq", self.accel_cov_max_mps2_sq),
            ("min_duration_s", self.min_duration_s),
        ];
        for (name, v) in keys {
            if !v.is_finite() || v <= 0.0 {
                return Err(format!("static detector: `{name}` must be finite and > 0, got {v}"));
            }
        }
        Ok(())
    }
}

/// The four window statistics of the detector (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowStatistics {
    /// `mean |f| − g` (m/s²).
    pub accel_norm_error_mps2: f64,
    /// `mean |ω|` (rad/s).
    pub gyro_norm_mean_radps: f64,
    /// `√λ_max(Σ_f)`: the largest std of `f` along any direction (m/s²).
    pub accel_std_max_mps2: f64,
    /// `(λ_max − λ_min)/2` of `Σ_f`: the largest inter-axis covariance over all axis
    /// orientations ((m/s²)²).
    pub accel_cov_spread_mps2_sq: f64,
}

/// One stored sample of the ring buffer.
#[derive(Debug, Clone, Copy, Default)]
struct Sample {
    /// Specific force minus the reference `f0` (reduces cancellation in the sums).
    f: Vector3<f64>,
    f_norm: f64,
    w_norm: f64,
}

/// Running sums over the samples in the buffer.
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    f: Vector3<f64>,
    ff: Matrix3<f64>,
    f_norm: f64,
    w_norm: f64,
}

impl Sums {
    fn add(&mut self, s: &Sample) {
        self.f += s.f;
        self.ff += s.f * s.f.transpose();
        self.f_norm += s.f_norm;
        self.w_norm += s.w_norm;
    }

    fn sub(&mut self, s: &Sample) {
        self.f -= s.f;
        self.ff -= s.f * s.f.transpose();
        self.f_norm -= s.f_norm;
        self.w_norm -= s.w_norm;
    }
}

/// Sliding-window multi-test static detector (Rågmark 2021; Skog et al. 2010).
///
/// A ring buffer of the last `N` samples with running sums; `N = round(window_s / dt)` from
/// the first sample's `dt`. The buffer is allocated once, on the first sample; afterwards
/// [`push`](Self::push) does not allocate. The running sums are recomputed from the buffer
/// every time the ring wraps (O(1) amortised), so rounding errors cannot accumulate over a
/// long drive. A time gap of more than 5 nominal intervals, a non-positive `dt` or a
/// non-finite value clears the window (the decision is then `false` until the window is
/// full and static again for `min_duration_s`).
///
/// ```
/// use ins_models::static_detector::{StaticDetector, StaticDetectorConfig};
/// use ins_models::ImuIncrement;
/// use nalgebra::Vector3;
///
/// let mut det = StaticDetector::new(StaticDetectorConfig::kingston_tactical()).unwrap();
/// let g = 9.80;
/// let mut decisions = Vec::new();
/// for k in 1..=40 {
///     // A level IMU at rest (FRD: f = (0, 0, −g)), 10 Hz.
///     let s = ImuIncrement {
///         t_s: k as f64 * 0.1,
///         dt_s: 0.1,
///         dtheta_rad: Vector3::zeros(),
///         dvel_mps: Vector3::new(0.0, 0.0, -g * 0.1),
///     };
///     decisions.push(det.push(&s, g));
/// }
/// // The 2 s window fills after 20 samples, then 1 s of continuous "static" windows is needed.
/// assert!(!decisions[19] && !decisions[28]);
/// assert!(decisions[29] && decisions[39] && det.is_static());
/// ```
#[derive(Debug, Clone)]
pub struct StaticDetector {
    cfg: StaticDetectorConfig,
    gyro_max_radps: f64,
    buf: Vec<Sample>,
    capacity: usize,
    head: usize,
    len: usize,
    sums: Sums,
    f0: Option<Vector3<f64>>,
    nominal_dt: Option<f64>,
    last_t: Option<f64>,
    run_start_t: Option<f64>,
    decision: bool,
    last_stats: Option<WindowStatistics>,
}

impl StaticDetector {
    /// A detector with the given configuration (validated, see
    /// [`StaticDetectorConfig::validate`]).
    pub fn new(cfg: StaticDetectorConfig) -> Result<Self, String> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            gyro_max_radps: cfg.gyro_norm_max_deg_per_s.to_radians(),
            buf: Vec::new(),
            capacity: 0,
            head: 0,
            len: 0,
            sums: Sums::default(),
            f0: None,
            nominal_dt: None,
            last_t: None,
            run_start_t: None,
            decision: false,
            last_stats: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &StaticDetectorConfig {
        &self.cfg
    }

    /// Feed one raw IMU increment (rates = increment / dt) and the local gravity magnitude
    /// (m/s², e.g. [`crate::earth::gravity`]). Returns the decision for this epoch: `true` when
    /// every window ending in the last `min_duration_s` has passed all four tests.
    pub fn push(&mut self, s: &ImuIncrement, gravity_mps2: f64) -> bool {
        let valid = s.dt_s.is_finite()
            && s.dt_s > 0.0
            && s.t_s.is_finite()
            && s.dtheta_rad.iter().all(|v| v.is_finite())
            && s.dvel_mps.iter().all(|v| v.is_finite())
            && gravity_mps2.is_finite();
        if !valid {
            self.reset();
            return false;
        }
        // Time gap or time going backwards: start over.
        if let (Some(t_prev), Some(dt_nom)) = (self.last_t, self.nominal_dt) {
            let step = s.t_s - t_prev;
            if step <= 0.0 || step > 5.0 * dt_nom {
                self.reset();
            }
        }
        self.last_t = Some(s.t_s);

        let f = s.dvel_mps / s.dt_s;
        let w = s.dtheta_rad / s.dt_s;
        if self.capacity == 0 {
            let n = (self.cfg.window_s / s.dt_s).round();
            // Bounded: at least 2 samples, at most 1e6 (a 1 s window at 1 MHz).
            let n = if n.is_finite() { n.clamp(2.0, 1.0e6) as usize } else { 2 };
            self.capacity = n;
            self.buf = vec![Sample::default(); n];
        }
        if self.nominal_dt.is_none() {
            self.nominal_dt = Some(s.dt_s);
        }
        let f0 = *self.f0.get_or_insert(f);
        let sample = Sample { f: f - f0, f_norm: f.norm(), w_norm: w.norm() };

        if self.len == self.capacity {
            let old = self.buf[self.head];
            self.sums.sub(&old);
        } else {
            self.len += 1;
        }
        self.buf[self.head] = sample;
        self.sums.add(&sample);
        self.head += 1;
        if self.head == self.capacity {
            self.head = 0;
            self.recompute_sums();
        }

        if self.len < self.capacity {
            self.last_stats = None;
            self.run_start_t = None;
            self.decision = false;
            return false;
        }
        let stats = self.window_statistics(gravity_mps2);
        self.last_stats = Some(stats);
        let window_static = stats.accel_norm_error_mps2.abs() <= self.cfg.accel_norm_tol_mps2
            && stats.gyro_norm_mean_radps <= self.gyro_max_radps
            && stats.accel_std_max_mps2 <= self.cfg.accel_std_max_mps2
            && stats.accel_cov_spread_mps2_sq <= self.cfg.accel_cov_max_mps2_sq;
        if window_static {
            let start = *self.run_start_t.get_or_insert(s.t_s);
            // Half a sample of tolerance on the duration (times are sums of dt's).
            let tol = 0.5 * self.nominal_dt.unwrap_or(s.dt_s);
            self.decision = s.t_s - start + tol >= self.cfg.min_duration_s;
        } else {
            self.run_start_t = None;
            self.decision = false;
        }
        self.decision
    }

    /// The decision of the last [`push`](Self::push).
    pub fn is_static(&self) -> bool {
        self.decision
    }

    /// The window statistics of the last [`push`](Self::push), `None` while the window is not
    /// full (diagnostics, threshold tuning).
    pub fn last_statistics(&self) -> Option<WindowStatistics> {
        self.last_stats
    }

    /// Clear the window and the decision (keeps the configuration and the buffer memory).
    pub fn reset(&mut self) {
        self.head = 0;
        self.len = 0;
        self.sums = Sums::default();
        self.f0 = None;
        self.last_t = None;
        self.run_start_t = None;
        self.decision = false;
        self.last_stats = None;
    }

    fn recompute_sums(&mut self) {
        let mut sums = Sums::default();
        for s in self.buf.iter().take(self.len) {
            sums.add(s);
        }
        self.sums = sums;
    }

    /// The statistics of the full window: the sample covariance `Σ_f = S_ff/n − m mᵀ`
    /// (population normalisation; the offset `f0` cancels) and its eigenvalues.
    fn window_statistics(&self, g: f64) -> WindowStatistics {
        let n = self.len.max(1) as f64;
        let m = self.sums.f / n;
        let mut cov = self.sums.ff / n - m * m.transpose();
        // Symmetrise against rounding.
        cov = 0.5 * (cov + cov.transpose());
        let eig = cov.symmetric_eigenvalues();
        let lmax = eig.max().max(0.0);
        let lmin = eig.min().max(0.0);
        WindowStatistics {
            accel_norm_error_mps2: self.sums.f_norm / n - g,
            gyro_norm_mean_radps: self.sums.w_norm / n,
            accel_std_max_mps2: lmax.sqrt(),
            accel_cov_spread_mps2_sq: 0.5 * (lmax - lmin),
        }
    }
}

/// Summary of a series of static decisions.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StaticStats {
    /// Number of epochs seen.
    pub epochs: u64,
    /// Number of static decisions.
    pub static_epochs: u64,
    /// Runs of consecutive static decisions, `(time of the first, time of the last)` (s).
    pub segments: Vec<(f64, f64)>,
}

impl StaticStats {
    /// Fraction of epochs decided static (0 when there are no epochs).
    pub fn static_fraction(&self) -> f64 {
        if self.epochs == 0 {
            0.0
        } else {
            self.static_epochs as f64 / self.epochs as f64
        }
    }
}

/// Streaming builder of [`StaticStats`].
///
/// ```
/// use ins_models::static_detector::StaticStatsBuilder;
/// let mut b = StaticStatsBuilder::default();
/// for (t, d) in [(0.0, false), (1.0, true), (2.0, true), (3.0, false), (4.0, true)] {
///     b.push(t, d);
/// }
/// let s = b.finish();
/// assert_eq!((s.epochs, s.static_epochs), (5, 3));
/// assert_eq!(s.segments, vec![(1.0, 2.0), (4.0, 4.0)]);
/// ```
#[derive(Debug, Clone, Default)]
pub struct StaticStatsBuilder {
    stats: StaticStats,
    open: Option<(f64, f64)>,
}

impl StaticStatsBuilder {
    /// Add the decision at time `t_s`.
    pub fn push(&mut self, t_s: f64, decision: bool) {
        self.stats.epochs += 1;
        if decision {
            self.stats.static_epochs += 1;
            self.open = Some(match self.open {
                Some((start, _)) => (start, t_s),
                None => (t_s, t_s),
            });
        } else if let Some(seg) = self.open.take() {
            self.stats.segments.push(seg);
        }
    }

    /// The summary so far (an open segment is closed at its last static epoch).
    pub fn finish(mut self) -> StaticStats {
        if let Some(seg) = self.open.take() {
            self.stats.segments.push(seg);
        }
        self.stats
    }
}

/// Precision and recall of static `decisions` against a reference static flag series `truth`
/// (both `(t, static)`). Each decision is matched to the truth epoch nearest in time; decisions
/// farther than 0.6 s from every truth epoch (a 1 Hz truth leaves at most 0.5 s) are skipped.
/// `truth` must be sorted by time.
///
/// precision = TP/(TP + FP) (the share of static decisions that are truly static — a false
/// ZUPT is the costly error), recall = TP/(TP + FN). By convention each is 1 when its
/// denominator is zero (no static decision: no false ZUPT; nothing static: nothing missed).
///
/// ```
/// use ins_models::static_detector::precision_recall;
/// let truth = [(0.0, true), (1.0, true), (2.0, false)];
/// let dec = [(0.1, true), (0.9, false), (2.1, true), (5.0, true)];
/// let (p, r) = precision_recall(&dec, &truth);
/// assert!((p - 0.5).abs() < 1e-12 && (r - 0.5).abs() < 1e-12);
/// ```
pub fn precision_recall(decisions: &[(f64, bool)], truth: &[(f64, bool)]) -> (f64, f64) {
    const MAX_DT_S: f64 = 0.6;
    let (mut tp, mut fp, mut fneg) = (0u64, 0u64, 0u64);
    for &(t, d) in decisions {
        let i = truth.partition_point(|&(tt, _)| tt < t);
        let mut best: Option<(f64, bool)> = None;
        for j in [i.wrapping_sub(1), i] {
            if let Some(&(tt, flag)) = truth.get(j) {
                let dist = (tt - t).abs();
                if dist <= MAX_DT_S && best.is_none_or(|(bd, _)| dist < bd) {
                    best = Some((dist, flag));
                }
            }
        }
        let Some((_, truly_static)) = best else { continue };
        match (d, truly_static) {
            (true, true) => tp += 1,
            (true, false) => fp += 1,
            (false, true) => fneg += 1,
            (false, false) => {}
        }
    }
    let precision = if tp + fp == 0 { 1.0 } else { tp as f64 / (tp + fp) as f64 };
    let recall = if tp + fneg == 0 { 1.0 } else { tp as f64 / (tp + fneg) as f64 };
    (precision, recall)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whitespace-separated floats per line, `#` comments skipped.
    fn read_table(path: &str) -> Vec<Vec<f64>> {
        let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        text.lines()
            .map(|l| l.split('#').next().unwrap_or("").trim())
            .filter(|l| !l.is_empty())
            .map(|l| l.split_whitespace().map(|v| v.parse::<f64>().expect("float")).collect())
            .collect()
    }

    /// A file of a recorded drive in the shared data folder, or `None` (the test is skipped,
    /// and says so) when the drive is not there.
    fn drive_file(drive: &str, file: &str) -> Option<String> {
        data_location::drive_for_test(drive).map(|d| d.join(file).display().to_string())
    }

    /// Rates (rad/s) and specific force (m/s²) rows to increments with dt from the time steps.
    fn to_increments(rows: &[(f64, Vector3<f64>, Vector3<f64>)], first_dt: f64) -> Vec<ImuIncrement> {
        let mut out = Vec::with_capacity(rows.len());
        let mut prev_t: Option<f64> = None;
        for &(t, w, f) in rows {
            let dt = prev_t.map_or(first_dt, |p| t - p);
            prev_t = Some(t);
            out.push(ImuIncrement { t_s: t, dt_s: dt, dtheta_rad: w * dt, dvel_mps: f * dt });
        }
        out
    }

    /// IMU increments and the reference's static flags (time, speed < 0.05 m/s).
    type DriveSamples = (Vec<ImuIncrement>, Vec<(f64, bool)>);

    fn kingston() -> Option<DriveSamples> {
        let imu_file = drive_file("kingston2008-navinst", "imu_10hz.txt")?;
        let truth_file = drive_file("kingston2008-navinst", "truth_inspva_1hz.txt")?;
        // RFU sensor axes fed as they are: the detector is rotation-invariant.
        let rows: Vec<_> = read_table(&imu_file)
            .iter()
            .map(|r| (r[0], Vector3::new(r[1], r[2], r[3]), Vector3::new(r[4], r[5], r[6])))
            .collect();
        let truth = read_table(&truth_file)
            .iter()
            .map(|r| (r[0], Vector3::new(r[4], r[5], r[6]).norm() < 0.05))
            .collect();
        Some((to_increments(&rows, 0.1), truth))
    }

    fn rtklib() -> Option<DriveSamples> {
        let imu_file = drive_file("rtklibexplorer-drive0708", "imu_gpst_100hz.txt")?;
        let gnss_file = drive_file("rtklibexplorer-drive0708", "gnss_rtk_4hz.txt")?;
        // IMU time offset −0.075 s (SOURCE.md: best agreement of GNSS course rate and gz).
        let rows: Vec<_> = read_table(&imu_file)
            .iter()
            .map(|r| (r[0] - 0.075, Vector3::new(r[4], r[5], r[6]), Vector3::new(r[1], r[2], r[3])))
            .collect();
        let truth = read_table(&gnss_file)
            .iter()
            .map(|r| (r[1], Vector3::new(r[10], r[11], r[12]).norm() < 0.05))
            .collect();
        Some((to_increments(&rows, 0.01), truth))
    }

    fn run(cfg: StaticDetectorConfig, imu: &[ImuIncrement], g: f64) -> (Vec<(f64, bool)>, StaticStats) {
        let mut det = StaticDetector::new(cfg).expect("config");
        let mut b = StaticStatsBuilder::default();
        let dec: Vec<(f64, bool)> = imu
            .iter()
            .map(|s| {
                let d = det.push(s, g);
                b.push(s.t_s, d);
                (s.t_s, d)
            })
            .collect();
        (dec, b.finish())
    }

    fn percentiles(mut v: Vec<f64>) -> String {
        v.sort_by(|a, b| a.total_cmp(b));
        if v.is_empty() {
            return "-".into();
        }
        [0.05, 0.5, 0.9, 0.99]
            .iter()
            .map(|p| format!("{:.3e}", v[((v.len() - 1) as f64 * p) as usize]))
            .collect::<Vec<_>>()
            .join(" ")
    }

    fn print_statistics(
        name: &str,
        cfg: StaticDetectorConfig,
        imu: &[ImuIncrement],
        truth: &[(f64, bool)],
        g: f64,
    ) {
        let mut det = StaticDetector::new(cfg).expect("config");
        let mut cols: [[Vec<f64>; 4]; 2] = Default::default();
        for s in imu {
            det.push(s, g);
            let Some(st) = det.last_statistics() else { continue };
            let i = truth.partition_point(|&(t, _)| t < s.t_s);
            let Some(&(tt, flag)) = truth.get(i) else { continue };
            if (tt - s.t_s).abs() > 0.13 {
                continue;
            }
            let c = &mut cols[usize::from(flag)];
            c[0].push(st.accel_norm_error_mps2.abs());
            c[1].push(st.gyro_norm_mean_radps.to_degrees());
            c[2].push(st.accel_std_max_mps2);
            c[3].push(st.accel_cov_spread_mps2_sq);
        }
        for (flag, c) in cols.iter().enumerate() {
            println!("{name} truth static={} (n={}) percentiles 5/50/90/99:", flag == 1, c[0].len());
            for (k, label) in
                ["|mean|f|-g|", "mean|w| deg/s", "sqrt(lmax)", "(lmax-lmin)/2"].iter().enumerate()
            {
                println!("  {label:>14}: {}", percentiles(c[k].clone()));
            }
        }
    }

    #[test]
    fn kingston_precision_recall() {
        let Some((imu, truth)) = kingston() else { return };
        let g = crate::earth::gravity(44.2325f64.to_radians(), 40.0);
        let cfg = StaticDetectorConfig::kingston_tactical();
        // The statistics are printed with a 1 s window for the calibration notes.
        let cfg1 = StaticDetectorConfig { window_s: 1.0, ..cfg };
        print_statistics("kingston", cfg1, &imu, &truth, g);
        let (dec, stats) = run(cfg, &imu, g);
        let (p, r) = precision_recall(&dec, &truth);
        let truth_frac = truth.iter().filter(|x| x.1).count() as f64 / truth.len() as f64;
        println!(
            "kingston: precision {p:.4} recall {r:.4}; static decided {:.1} % (truth {:.1} %), {} segments",
            100.0 * stats.static_fraction(),
            100.0 * truth_frac,
            stats.segments.len()
        );
        // Measured: precision 0.996, recall 0.848.
        assert!(p >= 0.98, "precision {p}");
        assert!(r >= 0.75, "recall {r}");
    }

    #[test]
    fn rtklib_mems_statistics() {
        let Some((imu, truth)) = rtklib() else { return };
        let g = crate::earth::gravity(40.0966f64.to_radians(), 1600.0);
        let cfg = StaticDetectorConfig::mems_100hz();
        print_statistics("rtklib", cfg, &imu, &truth, g);
        let (dec, stats) = run(cfg, &imu, g);
        let (p, r) = precision_recall(&dec, &truth);
        println!(
            "rtklib: precision {p:.4} recall {r:.4}; static decided {:.1} %, segments {:?}",
            100.0 * stats.static_fraction(),
            stats.segments
        );
        // Measured (in-sample tuning): precision 0.985, recall 0.773. The initial ~36 s stop is
        // found, but broken into a few segments by vibration bursts (≈ 26 s of it detected).
        assert!(p >= 0.95, "precision {p}");
        assert!(r >= 0.6, "recall {r}");
        let t0 = imu.first().map_or(0.0, |s| s.t_s);
        let initial: f64 = stats.segments.iter().filter(|s| s.0 < t0 + 40.0).map(|s| s.1 - s.0).sum();
        println!("rtklib: static time detected in the first 40 s: {initial:.1} s");
        assert!(initial > 20.0, "initial static time {initial}");
    }

    use crate::rng::Rng;

    fn static_sample(t: f64, dt: f64, f: Vector3<f64>, w: Vector3<f64>) -> ImuIncrement {
        ImuIncrement { t_s: t, dt_s: dt, dtheta_rad: w * dt, dvel_mps: f * dt }
    }

    #[test]
    fn config_validation_names_the_key() {
        let good = StaticDetectorConfig::mems_100hz();
        assert!(StaticDetector::new(good).is_ok());
        type Edit = fn(&mut StaticDetectorConfig);
        let cases: [(&str, Edit); 6] = [
            ("window_s", |c| c.window_s = -1.0),
            ("accel_norm_tol_mps2", |c| c.accel_norm_tol_mps2 = f64::NAN),
            ("gyro_norm_max_deg_per_s", |c| c.gyro_norm_max_deg_per_s = 0.0),
            ("accel_std_max_mps2", |c| c.accel_std_max_mps2 = f64::INFINITY),
            ("accel_cov_max_mps2_sq", |c| c.accel_cov_max_mps2_sq = -1e-3),
            ("min_duration_s", |c| c.min_duration_s = 0.0),
        ];
        for (key, edit) in cases {
            let mut c = good;
            edit(&mut c);
            let err = StaticDetector::new(c).expect_err(key);
            assert!(err.contains(key), "{err}");
        }
    }

    #[test]
    fn statistics_are_rotation_invariant() {
        let rot = crate::rotation::euler_to_dcm(&Vector3::new(0.7, -0.4, 2.2));
        let cfg = StaticDetectorConfig::kingston_tactical();
        let (mut a, mut b) = (StaticDetector::new(cfg).expect("cfg"), StaticDetector::new(cfg).expect("cfg"));
        let mut rng = Rng::new(7, 0);
        for k in 1..=100 {
            // Anisotropic, correlated noise so that the off-diagonal entries are not zero.
            let e = rng.vec3(0.01);
            let f = Vector3::new(0.1, 0.2, -9.8) + Vector3::new(e.x, e.x + 0.3 * e.y, 0.2 * e.z);
            let w = rng.vec3(1e-4);
            a.push(&static_sample(k as f64 * 0.1, 0.1, f, w), 9.8);
            b.push(&static_sample(k as f64 * 0.1, 0.1, rot * f, rot * w), 9.8);
        }
        let (sa, sb) = (a.last_statistics().expect("full"), b.last_statistics().expect("full"));
        assert!((sa.accel_norm_error_mps2 - sb.accel_norm_error_mps2).abs() < 1e-12);
        assert!((sa.gyro_norm_mean_radps - sb.gyro_norm_mean_radps).abs() < 1e-15);
        assert!((sa.accel_std_max_mps2 - sb.accel_std_max_mps2).abs() < 1e-9);
        assert!((sa.accel_cov_spread_mps2_sq - sb.accel_cov_spread_mps2_sq).abs() < 1e-10);
        assert!(sa.accel_cov_spread_mps2_sq > 1e-5);
    }

    #[test]
    fn running_sums_match_a_direct_computation() {
        let cfg = StaticDetectorConfig { window_s: 1.0, ..StaticDetectorConfig::kingston_tactical() };
        let mut det = StaticDetector::new(cfg).expect("cfg");
        let mut rng = Rng::new(11, 0);
        let mut hist = Vec::new();
        for k in 1..=10_037 {
            let f = Vector3::new(0.3, -0.2, -9.8) + rng.vec3(0.05);
            let w = rng.vec3(1e-3);
            hist.push((f, w));
            det.push(&static_sample(k as f64 * 0.1, 0.1, f, w), 9.8);
        }
        let last = &hist[hist.len() - 10..];
        let n = last.len() as f64;
        let m: Vector3<f64> = last.iter().map(|x| x.0).sum::<Vector3<f64>>() / n;
        let cov: Matrix3<f64> =
            last.iter().map(|x| (x.0 - m) * (x.0 - m).transpose()).sum::<Matrix3<f64>>() / n;
        let eig = cov.symmetric_eigenvalues();
        let st = det.last_statistics().expect("full");
        assert!((st.accel_std_max_mps2 - eig.max().sqrt()).abs() < 1e-12);
        assert!((st.accel_cov_spread_mps2_sq - 0.5 * (eig.max() - eig.min())).abs() < 1e-12);
        let wn = last.iter().map(|x| x.1.norm()).sum::<f64>() / n;
        assert!((st.gyro_norm_mean_radps - wn).abs() < 1e-15);
        let fnorm = last.iter().map(|x| x.0.norm()).sum::<f64>() / n;
        assert!((st.accel_norm_error_mps2 - (fnorm - 9.8)).abs() < 1e-12);
    }

    #[test]
    fn motion_gaps_and_bad_samples_end_the_static_decision() {
        let cfg = StaticDetectorConfig::kingston_tactical();
        let mut det = StaticDetector::new(cfg).expect("cfg");
        let f = Vector3::new(0.0, 0.0, -9.8);
        let mut t = 0.0;
        let feed = |det: &mut StaticDetector, n: usize, f: Vector3<f64>, w: Vector3<f64>, t: &mut f64| {
            let mut d = false;
            for _ in 0..n {
                *t += 0.1;
                d = det.push(&static_sample(*t, 0.1, f, w), 9.8);
            }
            d
        };
        assert!(feed(&mut det, 40, f, Vector3::zeros(), &mut t));
        // A turn at 1 deg/s: the rate test fails at once.
        assert!(!feed(&mut det, 1, f, Vector3::new(0.0, 0.0, 1f64.to_radians() * 10.0), &mut t));
        assert!(!feed(&mut det, 10, f, Vector3::zeros(), &mut t), "the turn is still in the window");
        assert!(feed(&mut det, 30, f, Vector3::zeros(), &mut t));
        // Acceleration along x: the norm/std tests fail.
        assert!(!feed(&mut det, 3, Vector3::new(0.5, 0.0, -9.8), Vector3::zeros(), &mut t));
        assert!(feed(&mut det, 40, f, Vector3::zeros(), &mut t));
        // A non-finite sample clears the window.
        let bad = ImuIncrement {
            t_s: t + 0.1,
            dt_s: 0.1,
            dtheta_rad: Vector3::new(f64::NAN, 0.0, 0.0),
            dvel_mps: f,
        };
        t += 0.1;
        assert!(!det.push(&bad, 9.8) && !det.is_static());
        assert!(det.last_statistics().is_none());
        assert!(!feed(&mut det, 29, f, Vector3::zeros(), &mut t));
        assert!(feed(&mut det, 1, f, Vector3::zeros(), &mut t));
        // A 10 s time gap clears the window too.
        t += 10.0;
        assert!(!feed(&mut det, 1, f, Vector3::zeros(), &mut t));
        assert!(det.last_statistics().is_none());
        // Wrong gravity (e.g. g given in g-units): the magnitude test fails.
        let mut det2 = StaticDetector::new(cfg).expect("cfg");
        for k in 1..=50 {
            assert!(!det2.push(&static_sample(k as f64 * 0.1, 0.1, f, Vector3::zeros()), 1.0));
        }
    }

    #[test]
    fn precision_recall_conventions() {
        assert_eq!(precision_recall(&[], &[]), (1.0, 1.0));
        let truth = [(0.0, false), (1.0, false)];
        assert_eq!(precision_recall(&[(0.2, false)], &truth), (1.0, 1.0));
        assert_eq!(precision_recall(&[(0.2, true), (0.7, true)], &truth), (0.0, 1.0));
        // Nearest-time matching, and a decision 0.7 s away from any truth epoch is skipped.
        let truth = [(0.0, true), (1.0, false), (3.0, true)];
        let dec = [(0.4, true), (0.6, true), (1.7, true), (2.5, false)];
        let (p, r) = precision_recall(&dec, &truth);
        assert!((p - 0.5).abs() < 1e-12 && (r - 0.5).abs() < 1e-12, "{p} {r}");
    }
}

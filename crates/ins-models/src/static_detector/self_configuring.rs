//! A static detector that configures itself from the IMU noise model of the scenario and from
//! the data's own quiet stretches (issue 13, item 1).
//!
//! It evaluates the same four rotation-invariant window statistics as the fixed
//! [`StaticDetector`] (see the parent module), but each threshold is derived instead of given.
//!
//! # Thresholds under pure sensor noise (the model part)
//!
//! Per axis i, the white noise of one sample of the rate and of the specific force over the
//! interval dt has the standard deviation (Groves 2013 eq. 4.20; the ARW/VRW definitions of
//! IEEE Std 952-1997)
//!
//! σ_ω,i = ARW_i / √dt,   σ_f,i = VRW_i / √dt.
//!
//! With N samples in the window, k = [`SelfConfiguringOptions::k_sigma`] and σ̄ = max_i σ:
//!
//! - **Spread** √λ_max(Σ_f): for Gaussian noise the largest eigenvalue of the 3×3 sample
//!   covariance concentrates below σ̄²(1 + √(3/N))² (the Marchenko–Pastur edge; Johnstone 2001,
//!   *Ann. Statist.* 29(2), for its fluctuations), and a sample variance has the relative
//!   standard deviation √(2/N) (so its square root √(1/(2N))): T_std = σ̄ (1 + √(3/N) + k/√(2N)).
//! - **Inter-axis spread** (λ_max − λ_min)/2 ≤ (T_std² − λ_min,low)/2 with the lowest eigenvalue
//!   bounded below by σ_min²(1 − √(3/N) − k/√(2N))₊²: the largest spread the noise allows.
//! - **Rate** mean|ω|: with a constant offset ω₀ (Earth rate and gyro bias),
//!   E|ω₀ + n| ≤ √(|ω₀|² + Σσ_ω,i²) (Jensen) and std|ω₀ + n| ≤ σ̄_ω, so
//!   T_ω = √(|ω₀|² + Σσ_ω,i²) + k σ̄_ω / √N. Before any quiet stretch is seen, |ω₀| is bounded by
//!   the Earth rate plus 3× the norm of the gyro-bias σ of the model.
//! - **Magnitude** mean|f| − g: its noise is σ̄_f/√N (the radial component of the noise); it is
//!   centred on the rest value c of the data (below) when known, else on 0 with the allowance of
//!   3× the accelerometer bias and scale-factor σ of the model; the tolerance is
//!   k σ̄_f/√N + |σ_ba| (bias drift between stops) + 2 mm/s² (gravity model, height).
//!
//! # The data's own quiet stretches (the adaptive part)
//!
//! Every full window of non-overlapping blocks (one per window length) is a candidate; the
//! four blocks of lowest spread seen so far are kept, and the rest levels are the medians of
//! their statistics. A real vehicle at rest vibrates (engine, people), which the white-noise
//! model does not know: each threshold becomes the larger of the model's and the same formula
//! applied to the measured rest level, the latter capped at [`SelfConfiguringOptions::cap`]
//! times the model's (so that a drive without stops cannot teach the detector that a smooth
//! cruise is rest). The magnitude test is centred on the quiet blocks' median of mean|f| − g,
//! clamped to the model's allowance.
//!
//! The quietest blocks are a biased sample of rest (they are selected for a low spread, and a
//! vibrating car's spread comes and goes). Once the detector has declared rest, every block
//! wholly inside a static decision is an unbiased sample of it: the mean μ and the standard
//! deviation s of each statistic over those blocks (exponentially forgotten over 64 blocks)
//! give a second data threshold μ + k s (|x − μ| ≤ k s for the magnitude test), under the same
//! cap; the larger of the data thresholds is used.
//!
//! # Ending a stop quickly (the exit test)
//!
//! A window of N samples reacts slowly to the start of motion. While static, the mean of the
//! last M = round(`exit_window_s`/dt) samples of f and ω is compared with the mean of the N − M
//! samples before them: ZUPT ends as soon as |f̄_M − f̄_{N−M}| > T_exit,f (or the same for ω).
//! At rest the shift d = f̄_M − f̄_{N−M} has, for white noise, the variance
//! σ_i²(1/M + 1/(N − M)) on axis i. Real IMUs are often not white (filtered, denoised or
//! resampled data, vibration) and their axes differ, so the per-axis variance of d is also
//! measured on the data (the quiet blocks' RMS of d_i, and the mean of d_i² over the samples
//! of the static decisions, see `exit_scale`): the scale s_i is the larger of the white-noise
//! and the measured σ (the latter capped at `cap` times the former), and the test fires when
//! z = √Σ(d_i/s_i)² > k_exit λ with k_exit = k + 0.5 (z is χ₃ at rest for Gaussian noise:
//! P(z > 5.5) ≈ 1.5 · 10⁻⁶) and λ ≥ 1 the stretch of that tail measured at rest (heavy tails:
//! a car rocked by its occupants, a brake released).
//!
//! The mean-shift test is applied to every window, not only while static: a shift inside the
//! window is motion. When it ends a static decision (a motion onset), no window holding
//! samples from before the onset is rest again (the next decision needs a full window after
//! it): on a vibrating IMU the window statistics of the smooth acceleration that follows a
//! start look like rest, and the stop would otherwise come back `min_duration_s` later, at a
//! growing speed.
//!
//! A decision needs `min_duration_s` of passing windows, like the fixed detector.

use super::exit_scale::{normalised_norm, AxisVariance, TailScale};
use super::{StaticDetector, StaticDetectorConfig, WindowStatistics};
use crate::process::ImuNoise;
use crate::types::ImuIncrement;
use nalgebra::Vector3;

/// Number of quiet blocks kept.
const QUIET_BLOCKS: usize = 4;
/// Rise of the tail stretch λ per exceedance (`exit_scale::TailScale`): from 1 to 1.3 in about
/// 1000 samples at rest when the tail is four times the Gaussian one.
const TAIL_STEP: f64 = 0.01;
/// Gravity model and height allowance of the magnitude test (m/s²).
const GRAVITY_ALLOWANCE_MPS2: f64 = 0.002;

/// Thresholds given explicitly (a preset or the scenario's keys); `None`: self-configured.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ThresholdOverrides {
    /// `| mean |f| − g |` tolerance (m/s²).
    pub accel_norm_tol_mps2: Option<f64>,
    /// Largest mean |ω| (deg/s).
    pub gyro_norm_max_deg_per_s: Option<f64>,
    /// Largest √λ_max(Σ_f) (m/s²).
    pub accel_std_max_mps2: Option<f64>,
    /// Largest (λ_max − λ_min)/2 ((m/s²)²).
    pub accel_cov_max_mps2_sq: Option<f64>,
}

/// Options of the [`SelfConfiguringDetector`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelfConfiguringOptions {
    /// Window (s); `None`: max(0.5 s, 20 samples).
    pub window_s: Option<f64>,
    /// Continuous static time before a static decision (s).
    pub min_duration_s: f64,
    /// Sigma multiple k of every test.
    pub k_sigma: f64,
    /// Window of the exit test (s); at least one sample.
    pub exit_window_s: f64,
    /// Largest ratio of a data-derived threshold to the model's.
    pub cap: f64,
    /// Thresholds fixed by the scenario.
    pub overrides: ThresholdOverrides,
}

impl Default for SelfConfiguringOptions {
    fn default() -> Self {
        Self {
            window_s: None,
            min_duration_s: 0.3,
            k_sigma: 5.0,
            exit_window_s: 0.15,
            cap: 10.0,
            overrides: ThresholdOverrides::default(),
        }
    }
}

impl SelfConfiguringOptions {
    /// Finite, positive values; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        let o = &self.overrides;
        let keys = [
            ("window_s", self.window_s),
            ("min_duration_s", Some(self.min_duration_s)),
            ("k_sigma", Some(self.k_sigma)),
            ("exit_window_s", Some(self.exit_window_s)),
            ("cap", Some(self.cap)),
            ("accel_norm_tol_mps2", o.accel_norm_tol_mps2),
            ("gyro_norm_max_deg_per_s", o.gyro_norm_max_deg_per_s),
            ("accel_std_max_mps2", o.accel_std_max_mps2),
            ("accel_cov_max_mps2_sq", o.accel_cov_max_mps2_sq),
        ];
        for (name, v) in keys {
            if let Some(v) = v {
                if !v.is_finite() || v <= 0.0 {
                    return Err(format!("static detector: `{name}` must be finite and > 0, got {v}"));
                }
            }
        }
        Ok(())
    }
}

/// The thresholds in use (diagnostics; [`SelfConfiguringDetector::thresholds`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// Centre of the magnitude test (m/s²).
    pub accel_norm_centre_mps2: f64,
    /// Tolerance of the magnitude test (m/s²).
    pub accel_norm_tol_mps2: f64,
    /// Largest mean |ω| (rad/s).
    pub gyro_norm_max_radps: f64,
    /// Largest √λ_max (m/s²).
    pub accel_std_max_mps2: f64,
    /// Largest (λ_max − λ_min)/2 ((m/s²)²).
    pub accel_cov_max_mps2_sq: f64,
    /// Scale s_i of the exit test's mean shift of f per axis (m/s²): the larger of the
    /// white-noise σ and the one measured at rest.
    pub exit_accel_std_mps2: Vector3<f64>,
    /// The same for ω (rad/s).
    pub exit_gyro_std_radps: Vector3<f64>,
    /// The exit test on f fires when √Σ(d_i/s_i)² exceeds this: (k + 0.5) λ_f, with λ_f ≥ 1
    /// the stretch of the χ₃ tail measured at rest.
    pub exit_k_accel: f64,
    /// The same for ω.
    pub exit_k_gyro: f64,
}

/// One quiet block: its statistics and the RMS exit deviations.
#[derive(Debug, Clone, Copy)]
struct Block {
    stats: WindowStatistics,
    exit_f_rms: Vector3<f64>,
    exit_w_rms: Vector3<f64>,
}

/// Exponentially forgotten mean and variance of a statistic over the blocks at rest.
#[derive(Debug, Clone, Copy, Default)]
struct RestStat {
    n: f64,
    mean: f64,
    var: f64,
}

impl RestStat {
    /// Blocks remembered (the forgetting weight is 1/min(n, MEMORY)).
    const MEMORY: f64 = 64.0;

    fn push(&mut self, x: f64) {
        self.n += 1.0;
        let a = 1.0 / self.n.min(Self::MEMORY);
        let d = x - self.mean;
        self.mean += a * d;
        self.var = (1.0 - a) * (self.var + a * d * d);
    }

    /// μ + k s once 8 blocks are in.
    fn upper(&self, k: f64) -> Option<f64> {
        (self.n >= 8.0).then(|| self.mean + k * self.var.sqrt())
    }
}

/// The rest statistics of the blocks inside static decisions (the four window statistics)
/// and of the samples inside them (the exit test's mean shifts, per axis).
#[derive(Debug, Clone, Copy)]
struct RestStats {
    std: RestStat,
    cov: RestStat,
    gyro: RestStat,
    norm: RestStat,
    exit_f: AxisVariance,
    exit_w: AxisVariance,
    tail_f: TailScale,
    tail_w: TailScale,
}

impl Default for RestStats {
    fn default() -> Self {
        // Memory and minimum in windows of the default length at the rate (set at the first
        // sample, see `init_model`).
        Self::with_window(20.0)
    }
}

impl RestStats {
    fn with_window(n: f64) -> Self {
        let v = AxisVariance::new(RestStat::MEMORY * n, 8.0 * n);
        Self {
            std: RestStat::default(),
            cov: RestStat::default(),
            gyro: RestStat::default(),
            norm: RestStat::default(),
            exit_f: v,
            exit_w: v,
            tail_f: TailScale::new(TAIL_STEP),
            tail_w: TailScale::new(TAIL_STEP),
        }
    }
}

/// The noise model at the data rate (set on the first sample).
#[derive(Debug, Clone, Copy)]
struct Model {
    n: f64,
    m: usize,
    sig_f: Vector3<f64>,
    sig_w: Vector3<f64>,
    sig_f_max: f64,
    sig_f_min: f64,
    sig_w_max: f64,
    sig_w_sum_sq: f64,
    gyro_offset_max_radps: f64,
    accel_allowance_mps2: f64,
    accel_bias_drift_mps2: f64,
}

/// The self-configuring multi-test static detector (see the module documentation).
#[derive(Debug, Clone)]
pub struct SelfConfiguringDetector {
    opts: SelfConfiguringOptions,
    noise: ImuNoise,
    inner: StaticDetector,
    model: Option<Model>,
    ring: Vec<(Vector3<f64>, Vector3<f64>)>,
    head: usize,
    len: usize,
    sum_n: (Vector3<f64>, Vector3<f64>),
    sum_m: (Vector3<f64>, Vector3<f64>),
    block_count: usize,
    block_exit: (Vector3<f64>, Vector3<f64>, usize),
    block_static: bool,
    rest: RestStats,
    quiet: Vec<Block>,
    thresholds: Option<Thresholds>,
    run_start_t: Option<f64>,
    /// Time of the last motion onset (the exit test ending a static decision).
    onset_t: Option<f64>,
    decision: bool,
    last_t: Option<f64>,
    nominal_dt: Option<f64>,
    last_exit: Option<(f64, f64)>,
}

impl SelfConfiguringDetector {
    /// A detector for an IMU with the given noise model (the scenario's `imu_model`).
    pub fn new(noise: &ImuNoise, opts: SelfConfiguringOptions) -> Result<Self, String> {
        opts.validate()?;
        // The inner detector only computes the statistics: every test passes.
        let inner = StaticDetector::new(StaticDetectorConfig {
            window_s: opts.window_s.unwrap_or(0.5),
            accel_norm_tol_mps2: f64::MAX,
            gyro_norm_max_deg_per_s: f64::MAX,
            accel_std_max_mps2: f64::MAX,
            accel_cov_max_mps2_sq: f64::MAX,
            min_duration_s: opts.min_duration_s,
        })?;
        Ok(Self {
            opts,
            noise: *noise,
            inner,
            model: None,
            ring: Vec::new(),
            head: 0,
            len: 0,
            sum_n: Default::default(),
            sum_m: Default::default(),
            block_count: 0,
            block_exit: (Vector3::zeros(), Vector3::zeros(), 0),
            block_static: true,
            rest: RestStats::default(),
            quiet: Vec::with_capacity(QUIET_BLOCKS + 1),
            thresholds: None,
            run_start_t: None,
            onset_t: None,
            decision: false,
            last_t: None,
            nominal_dt: None,
            last_exit: None,
        })
    }

    /// The decision of the last [`push`](Self::push).
    pub fn is_static(&self) -> bool {
        self.decision
    }

    /// The thresholds used at the last full window.
    pub fn thresholds(&self) -> Option<Thresholds> {
        self.thresholds
    }

    /// The window statistics of the last push (`None` while the window fills).
    pub fn last_statistics(&self) -> Option<WindowStatistics> {
        self.inner.last_statistics()
    }

    /// The exit-test statistics of the last push, the normalised mean shifts
    /// z = √Σ(d_i/s_i)² of f and of ω (compared with [`Thresholds::exit_k_accel`] and [`Thresholds::exit_k_gyro`]); `None` while the
    /// window fills.
    pub fn last_exit_statistics(&self) -> Option<(f64, f64)> {
        self.inner.last_statistics().and(self.last_exit)
    }

    fn init_model(&mut self, dt: f64) {
        let window_s = self.opts.window_s.unwrap_or((20.0 * dt).max(0.5));
        let n = (window_s / dt).round().clamp(2.0, 1.0e6);
        let cfg = StaticDetectorConfig { window_s: n * dt, ..*self.inner.config() };
        if let Ok(d) = StaticDetector::new(cfg) {
            self.inner = d;
        }
        let m = ((self.opts.exit_window_s / dt).round() as usize).clamp(1, (n as usize / 2).max(1));
        let sf = self.noise.vrw_mps_per_sqrt_s / dt.sqrt();
        let sw = self.noise.arw_rad_per_sqrt_s / dt.sqrt();
        let g = 9.81;
        self.rest = RestStats::with_window(n);
        self.model = Some(Model {
            n,
            m,
            sig_f: sf,
            sig_w: sw,
            sig_f_max: sf.max(),
            sig_f_min: sf.min(),
            sig_w_max: sw.max(),
            sig_w_sum_sq: sw.norm_squared(),
            gyro_offset_max_radps: crate::earth::WGS84_OMEGA_IE_RADPS
                + 3.0 * self.noise.gyro_bias_std_radps.norm(),
            accel_allowance_mps2: 3.0
                * (self.noise.accel_bias_std_mps2.norm() + g * self.noise.accel_scale_std.norm()),
            accel_bias_drift_mps2: self.noise.accel_bias_std_mps2.norm(),
        });
        self.ring = vec![(Vector3::zeros(), Vector3::zeros()); n as usize];
    }

    fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
        self.sum_n = Default::default();
        self.sum_m = Default::default();
        self.block_exit = (Vector3::zeros(), Vector3::zeros(), 0);
        self.block_static = true;
        self.block_count = 0;
        self.run_start_t = None;
        self.onset_t = None;
        self.decision = false;
        self.last_t = None;
    }

    /// Feed one raw IMU increment and the local gravity (m/s²); returns the decision.
    pub fn push(&mut self, s: &ImuIncrement, gravity_mps2: f64) -> bool {
        let valid = s.dt_s.is_finite()
            && s.dt_s > 0.0
            && s.t_s.is_finite()
            && s.dtheta_rad.iter().all(|v| v.is_finite())
            && s.dvel_mps.iter().all(|v| v.is_finite());
        if !valid {
            self.inner.push(s, gravity_mps2);
            self.clear();
            return false;
        }
        if self.model.is_none() {
            self.init_model(s.dt_s);
            self.nominal_dt = Some(s.dt_s);
        }
        let Some(model) = self.model else { return false };
        if let (Some(tp), Some(dt)) = (self.last_t, self.nominal_dt) {
            let step = s.t_s - tp;
            if step <= 0.0 || step > 5.0 * dt {
                self.clear();
            }
        }
        self.last_t = Some(s.t_s);
        self.inner.push(s, gravity_mps2);
        let f = s.dvel_mps / s.dt_s;
        let w = s.dtheta_rad / s.dt_s;
        self.push_ring(f, w, model.m);
        let Some(stats) = self.inner.last_statistics() else {
            self.run_start_t = None;
            self.decision = false;
            return false;
        };
        let n = self.len as f64;
        let mm = model.m.min(self.len) as f64;
        // The last M samples against the N − M before them.
        let old = (n - mm).max(1.0);
        let d_f = self.sum_m.0 / mm - (self.sum_n.0 - self.sum_m.0) / old;
        let d_w = self.sum_m.1 / mm - (self.sum_n.1 - self.sum_m.1) / old;
        self.block_exit.0 += d_f.component_mul(&d_f);
        self.block_exit.1 += d_w.component_mul(&d_w);
        self.block_exit.2 += 1;
        self.block_static &= self.decision;
        self.block_count += 1;
        if self.block_count >= self.len {
            let c = self.block_exit.2.max(1) as f64;
            self.add_quiet(Block {
                stats,
                exit_f_rms: (self.block_exit.0 / c).map(f64::sqrt),
                exit_w_rms: (self.block_exit.1 / c).map(f64::sqrt),
            });
            if self.block_static && self.decision {
                let r = &mut self.rest;
                r.std.push(stats.accel_std_max_mps2);
                r.cov.push(stats.accel_cov_spread_mps2_sq);
                r.gyro.push(stats.gyro_norm_mean_radps);
                r.norm.push(stats.accel_norm_error_mps2);
            }
            self.block_count = 0;
            self.block_exit = (Vector3::zeros(), Vector3::zeros(), 0);
            self.block_static = true;
        }
        let th = self.compute_thresholds(&model);
        self.thresholds = Some(th);
        let window_static = (stats.accel_norm_error_mps2 - th.accel_norm_centre_mps2).abs()
            <= th.accel_norm_tol_mps2
            && stats.gyro_norm_mean_radps <= th.gyro_norm_max_radps
            && stats.accel_std_max_mps2 <= th.accel_std_max_mps2
            && stats.accel_cov_spread_mps2_sq <= th.accel_cov_max_mps2_sq;
        // The mean-shift test is applied to every window: a change of f or ω inside the window
        // is motion. Once it has ended a static decision (a motion onset), no window holding
        // samples from before the onset can be rest again.
        let z_f = normalised_norm(&d_f, &th.exit_accel_std_mps2);
        let z_w = normalised_norm(&d_w, &th.exit_gyro_std_radps);
        self.last_exit = Some((z_f, z_w));
        let exit = z_f > th.exit_k_accel || z_w > th.exit_k_gyro;
        if self.decision {
            // A sample of rest: its tail, and its variance when its shift did not end the
            // decision.
            self.rest.tail_f.push(z_f);
            self.rest.tail_w.push(z_w);
            if !exit {
                self.rest.exit_f.push(&d_f);
                self.rest.exit_w.push(&d_w);
            }
        }
        if exit && self.decision {
            self.onset_t = Some(s.t_s);
        }
        let window_s = model.n * self.nominal_dt.unwrap_or(s.dt_s);
        let after_onset = self.onset_t.is_none_or(|t| s.t_s - t >= window_s - 1e-9);
        if window_static && !exit && after_onset {
            let start = *self.run_start_t.get_or_insert(s.t_s);
            let tol = 0.5 * self.nominal_dt.unwrap_or(s.dt_s);
            self.decision = s.t_s - start + tol >= self.opts.min_duration_s;
        } else {
            self.run_start_t = None;
            self.decision = false;
        }
        self.decision
    }

    fn push_ring(&mut self, f: Vector3<f64>, w: Vector3<f64>, m: usize) {
        let cap = self.ring.len();
        if self.len == cap {
            let old = self.ring[self.head];
            self.sum_n.0 -= old.0;
            self.sum_n.1 -= old.1;
        } else {
            self.len += 1;
        }
        self.ring[self.head] = (f, w);
        self.sum_n.0 += f;
        self.sum_n.1 += w;
        self.head = (self.head + 1) % cap;
        if self.head == 0 {
            // Recompute against accumulated rounding.
            let (mut a, mut b) = (Vector3::zeros(), Vector3::zeros());
            for x in self.ring.iter().take(self.len) {
                a += x.0;
                b += x.1;
            }
            self.sum_n = (a, b);
        }
        // The sum of the last min(m, len) samples.
        let k = m.min(self.len);
        let (mut a, mut b) = (Vector3::zeros(), Vector3::zeros());
        for j in 1..=k {
            let x = self.ring[(self.head + cap - j) % cap];
            a += x.0;
            b += x.1;
        }
        self.sum_m = (a, b);
    }

    fn add_quiet(&mut self, b: Block) {
        let pos = self.quiet.partition_point(|q| q.stats.accel_std_max_mps2 <= b.stats.accel_std_max_mps2);
        if pos < QUIET_BLOCKS {
            self.quiet.insert(pos, b);
            self.quiet.truncate(QUIET_BLOCKS);
        }
    }

    /// Median of a statistic over the quiet blocks (`None` until all are seen).
    fn quiet_median(&self, f: impl Fn(&Block) -> f64) -> Option<f64> {
        if self.quiet.len() < QUIET_BLOCKS {
            return None;
        }
        let mut v: Vec<f64> = self.quiet.iter().map(f).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        let h = v.len() / 2;
        Some(0.5 * (v[h - 1] + v[h]))
    }

    /// Per-axis median of a vector over the quiet blocks (`None` until all are seen).
    fn quiet_median_axes(&self, f: impl Fn(&Block) -> Vector3<f64>) -> Option<Vector3<f64>> {
        let axis = |i: usize| self.quiet_median(|b| f(b)[i]);
        Some(Vector3::new(axis(0)?, axis(1)?, axis(2)?))
    }

    fn compute_thresholds(&self, md: &Model) -> Thresholds {
        let k = self.opts.k_sigma;
        let cap = self.opts.cap;
        let n = md.n;
        let spread = 1.0 + (3.0 / n).sqrt() + k / (2.0 * n).sqrt();
        let low = (1.0 - (3.0 / n).sqrt() - k / (2.0 * n).sqrt()).max(0.0);
        // Spread.
        let std_model = md.sig_f_max * spread;
        let r_std = self.quiet_median(|b| b.stats.accel_std_max_mps2);
        let rest = &self.rest;
        let data = |quiet: Option<f64>, at_rest: Option<f64>, upper: f64| -> Option<f64> {
            quiet.into_iter().chain(at_rest).reduce(f64::max).map(|v| v.min(upper))
        };
        let std_t =
            std_model.max(data(r_std.map(|r| r * spread), rest.std.upper(k), cap * std_model).unwrap_or(0.0));
        // Inter-axis spread.
        let cov_model = 0.5 * (std_model.powi(2) - (md.sig_f_min * low).powi(2));
        let cov_quiet = match (r_std, self.quiet_median(|b| b.stats.accel_cov_spread_mps2_sq)) {
            (Some(rs), Some(rc)) => Some(rc + 0.5 * (std_t.powi(2) - rs.powi(2)).max(0.0)),
            _ => None,
        };
        let cov_t = cov_model.max(data(cov_quiet, rest.cov.upper(k), cap * cap * cov_model).unwrap_or(0.0));
        // Rate.
        let noise_mean = md.sig_w_sum_sq.sqrt();
        let gyro_spread = k * md.sig_w_max / n.sqrt();
        let gyro_upper = (md.gyro_offset_max_radps.powi(2) + md.sig_w_sum_sq).sqrt() + gyro_spread;
        // The spread of |ω| is at most σ̄_ω, or 0.42 of its mean (a χ₃ variable) when the rest
        // level is vibration rather than a constant offset.
        let gyro_quiet = self
            .quiet_median(|b| b.stats.gyro_norm_mean_radps)
            .map(|r| r + k * md.sig_w_max.max(0.42 * r) / n.sqrt());
        let gyro_t = match data(gyro_quiet, rest.gyro.upper(k), cap * gyro_upper) {
            Some(v) => (noise_mean + gyro_spread).max(v),
            None => gyro_upper,
        };
        // Magnitude.
        let sig_f_eff = md.sig_f_max.max(r_std.unwrap_or(0.0).min(cap * md.sig_f_max));
        let base_tol = k * sig_f_eff / n.sqrt() + GRAVITY_ALLOWANCE_MPS2;
        let (centre, tol) = match (rest.norm.upper(0.0), self.quiet_median(|b| b.stats.accel_norm_error_mps2))
        {
            (Some(c), _) => {
                let tol = (base_tol + md.accel_bias_drift_mps2).max(k * rest.norm.var.sqrt());
                (c.clamp(-md.accel_allowance_mps2, md.accel_allowance_mps2), tol)
            }
            (None, Some(c)) => (
                c.clamp(-md.accel_allowance_mps2, md.accel_allowance_mps2),
                base_tol + md.accel_bias_drift_mps2,
            ),
            (None, None) => (0.0, base_tol + md.accel_allowance_mps2),
        };
        // Exit test (`exit_scale`): per axis, the larger of the white-noise σ of the mean
        // shift and the one measured at rest (quiet blocks, samples of static decisions), the
        // latter capped at `cap` times the former.
        let m = md.m as f64;
        let dev = (1.0 / m + 1.0 / (n - m).max(1.0)).sqrt();
        let scale = |model: Vector3<f64>, quiet: Option<Vector3<f64>>, at_rest: Option<Vector3<f64>>| {
            Vector3::from_fn(|i, _| {
                let white = model[i] * dev;
                white.max(data(quiet.map(|q| q[i]), at_rest.map(|r| r[i]), cap * white).unwrap_or(0.0))
            })
        };
        let exit_f = scale(md.sig_f, self.quiet_median_axes(|b| b.exit_f_rms), rest.exit_f.rms());
        let exit_w = scale(md.sig_w, self.quiet_median_axes(|b| b.exit_w_rms), rest.exit_w.rms());
        let o = &self.opts.overrides;
        Thresholds {
            accel_norm_centre_mps2: if o.accel_norm_tol_mps2.is_some() { 0.0 } else { centre },
            accel_norm_tol_mps2: o.accel_norm_tol_mps2.unwrap_or(tol),
            gyro_norm_max_radps: o.gyro_norm_max_deg_per_s.map_or(gyro_t, f64::to_radians),
            accel_std_max_mps2: o.accel_std_max_mps2.unwrap_or(std_t),
            accel_cov_max_mps2_sq: o.accel_cov_max_mps2_sq.unwrap_or(cov_t),
            exit_accel_std_mps2: exit_f,
            exit_gyro_std_radps: exit_w,
            exit_k_accel: (k + 0.5) * rest.tail_f.lambda(),
            exit_k_gyro: (k + 0.5) * rest.tail_w.lambda(),
        }
    }
}

/// The detector of a run (one per run, so the size difference of the variants is of no
/// concern): fixed thresholds (a preset, or every threshold given) or
/// self-configuring.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)]
pub enum ZeroVelocityDetector {
    /// Fixed thresholds.
    Fixed(StaticDetector),
    /// Self-configuring.
    SelfConfiguring(SelfConfiguringDetector),
}

impl ZeroVelocityDetector {
    /// Feed one raw IMU increment and the local gravity (m/s²); returns the decision.
    pub fn push(&mut self, s: &ImuIncrement, gravity_mps2: f64) -> bool {
        match self {
            Self::Fixed(d) => d.push(s, gravity_mps2),
            Self::SelfConfiguring(d) => d.push(s, gravity_mps2),
        }
    }

    /// The decision of the last push.
    pub fn is_static(&self) -> bool {
        match self {
            Self::Fixed(d) => d.is_static(),
            Self::SelfConfiguring(d) => d.is_static(),
        }
    }

    /// Time (s) after the first sample before a decision can be "static": a full window plus
    /// the minimum duration. The self-configuring detector without a configured window uses
    /// max(0.5 s, 20 samples) at the rate seen so far (2 s before the second sample).
    pub fn warmup_s(&self) -> f64 {
        match self {
            Self::Fixed(d) => d.config().window_s + d.config().min_duration_s,
            Self::SelfConfiguring(d) => {
                let window_s =
                    d.opts.window_s.unwrap_or_else(|| d.nominal_dt.map_or(2.0, |dt| (20.0 * dt).max(0.5)));
                window_s + d.opts.min_duration_s
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn noise(arw_deg_sqrt_h: f64, vrw: f64) -> ImuNoise {
        let k = crate::units::DEG_PER_SQRT_H;
        ImuNoise {
            arw_rad_per_sqrt_s: Vector3::repeat(arw_deg_sqrt_h * k),
            vrw_mps_per_sqrt_s: Vector3::repeat(vrw / 60.0),
            gyro_bias_std_radps: Vector3::repeat(10.0 * crate::units::DEG_PER_H),
            accel_bias_std_mps2: Vector3::repeat(5e-3),
            gyro_scale_std: Vector3::repeat(5e-4),
            accel_scale_std: Vector3::repeat(5e-4),
            gyro_bias_corr_time_s: 3600.0,
            accel_bias_corr_time_s: 3600.0,
            gyro_scale_corr_time_s: 3600.0,
            accel_scale_corr_time_s: 3600.0,
        }
    }

    /// At rest with the model's own noise the detector is static after window + min duration;
    /// an acceleration of 0.2 m/s² ends the decision within the exit window.
    #[test]
    fn rest_is_found_and_a_start_ends_it_quickly() {
        let nz = noise(0.34, 0.04);
        let mut det = SelfConfiguringDetector::new(&nz, SelfConfiguringOptions::default()).unwrap();
        let mut rng = Rng::new(3, 0);
        let dt: f64 = 0.01;
        let sf = nz.vrw_mps_per_sqrt_s.x / dt.sqrt();
        let sw = nz.arw_rad_per_sqrt_s.x / dt.sqrt();
        let mut first_static = None;
        let mut t = 0.0;
        let mut false_exits = 0;
        for k in 1..=6000 {
            t = k as f64 * dt;
            let f = Vector3::new(0.0, 0.0, -9.8) + rng.vec3(sf);
            let w = rng.vec3(sw);
            let d = det.push(&ImuIncrement { t_s: t, dt_s: dt, dtheta_rad: w * dt, dvel_mps: f * dt }, 9.8);
            if d && first_static.is_none() {
                first_static = Some(t);
            }
            if first_static.is_some() && !d {
                false_exits += 1;
            }
        }
        let t0 = first_static.expect("static found");
        assert!(t0 <= 1.05, "static after {t0} s");
        assert!(false_exits <= 10, "{false_exits} epochs lost at rest");
        let mut end = None;
        for k in 1..=100 {
            let tt = t + k as f64 * dt;
            let f = Vector3::new(0.2, 0.0, -9.8) + rng.vec3(sf);
            let w = rng.vec3(sw);
            if !det.push(&ImuIncrement { t_s: tt, dt_s: dt, dtheta_rad: w * dt, dvel_mps: f * dt }, 9.8) {
                end = Some(k as f64 * dt);
                break;
            }
        }
        let end = end.expect("the decision ends");
        assert!(end <= 0.1 + 1e-9, "ended after {end} s");
    }

    /// A start from rest on a vibrating IMU (noise 0.33 m/s² per sample): a 1 m/s² step ends
    /// the stop through the mean-shift test, but with that noise the window statistics of the
    /// constant acceleration that follows look like rest; no window that still holds samples
    /// from before the onset may be rest again (without that rule the stop came back
    /// `min_duration_s` after the onset).
    #[test]
    fn no_stop_again_within_a_window_of_a_motion_onset() {
        let nz = noise(0.34, 2.0);
        let mut det = SelfConfiguringDetector::new(&nz, SelfConfiguringOptions::default()).unwrap();
        let mut rng = Rng::new(5, 0);
        let dt: f64 = 0.01;
        let sf = nz.vrw_mps_per_sqrt_s.x / dt.sqrt();
        let sw = nz.arw_rad_per_sqrt_s.x / dt.sqrt();
        let mut push = |det: &mut SelfConfiguringDetector, t: f64, a: f64| {
            let f = Vector3::new(a, 0.0, -9.8) + rng.vec3(sf);
            let w = rng.vec3(sw);
            det.push(&ImuIncrement { t_s: t, dt_s: dt, dtheta_rad: w * dt, dvel_mps: f * dt }, 9.8)
        };
        for k in 1..=3000 {
            push(&mut det, k as f64 * dt, 0.0);
        }
        assert!(det.is_static());
        let window_s = 0.5; // max(0.5 s, 20 samples) at 100 Hz
        let mut exit = None;
        for k in 1..=300 {
            let t = 30.0 + k as f64 * dt;
            let d = push(&mut det, t, 1.0);
            match (exit, d) {
                (None, false) => exit = Some(t),
                (Some(t_exit), true) => {
                    assert!(t - t_exit >= window_s, "static again {:.2} s after the onset", t - t_exit)
                }
                _ => {}
            }
        }
        assert!(exit.is_some_and(|t| t <= 30.3 + 1e-9), "the start ends the stop within 0.3 s: {exit:?}");
    }

    /// A parked car at 10 Hz whose rest is heavy-tailed and anisotropic (the roll rate 3× its
    /// model noise, and one sample in 5 rocked to 2× that on the roll axis and on one
    /// accelerometer axis, as occupants do): the exit test measures the spread of its mean
    /// shift per axis and the stretch of its tail, so the stop is rarely broken by the rocking
    /// (measured: 2 breaks in 500 s, 3 with the tail stretch held at 1, many more with the
    /// white-noise scale), and a start at 0.5 m/s² still ends it within 0.3 s.
    #[test]
    fn heavy_tailed_rest_keeps_the_stop_and_a_start_still_ends_it() {
        let nz = noise(0.15, 0.12);
        let mut det = SelfConfiguringDetector::new(&nz, SelfConfiguringOptions::default()).unwrap();
        let mut rng = Rng::new(21, 0);
        let dt: f64 = 0.1;
        let sf = nz.vrw_mps_per_sqrt_s.x / dt.sqrt();
        let sw = nz.arw_rad_per_sqrt_s.x / dt.sqrt();
        let sample = |k: u64, a: f64, rng: &mut Rng| {
            let rock = if k % 5 == 2 { 2.0 } else { 1.0 };
            let mut f = Vector3::new(a, 0.0, -9.8) + rng.vec3(sf);
            f.x += rock * 2.0 * sf * rng.vec3(1.0).x;
            let mut w = rng.vec3(sw);
            w.y += rock * 3.0 * sw * rng.vec3(1.0).y;
            ImuIncrement { t_s: k as f64 * dt, dt_s: dt, dtheta_rad: w * dt, dvel_mps: f * dt }
        };
        let (mut breaks, mut was) = (0, false);
        let n_rest = 6000;
        for k in 1..=n_rest {
            let d = det.push(&sample(k, 0.0, &mut rng), 9.8);
            if k > 1000 && was && !d {
                breaks += 1;
            }
            was = d;
        }
        let th = det.thresholds().unwrap();
        println!(
            "heavy-tailed rest: {breaks} breaks of the stop in 500 s; exit k {:.2} / {:.2}",
            th.exit_k_accel, th.exit_k_gyro
        );
        assert!(det.is_static(), "at rest at the end");
        assert!(breaks <= 2, "{breaks} breaks of the stop at rest");
        assert!(th.exit_k_gyro > 5.6, "the tail stretch is measured: {}", th.exit_k_gyro);
        let end = (1..=10).find(|j| !det.push(&sample(n_rest + j, 0.5, &mut rng), 9.8));
        assert!(end.is_some_and(|j| j as f64 * dt <= 0.3 + 1e-9), "a start ends the stop: {end:?}");
    }

    /// Overrides replace the derived thresholds, the rest stays derived.
    #[test]
    fn overrides_win() {
        let nz = noise(0.34, 0.04);
        let opts = SelfConfiguringOptions {
            overrides: ThresholdOverrides { accel_std_max_mps2: Some(0.123), ..Default::default() },
            ..Default::default()
        };
        let mut det = SelfConfiguringDetector::new(&nz, opts).unwrap();
        for k in 1..=100 {
            let s = ImuIncrement {
                t_s: k as f64 * 0.01,
                dt_s: 0.01,
                dtheta_rad: Vector3::zeros(),
                dvel_mps: Vector3::new(0.0, 0.0, -0.098),
            };
            det.push(&s, 9.8);
        }
        let th = det.thresholds().unwrap();
        assert_eq!(th.accel_std_max_mps2, 0.123);
        assert!(th.gyro_norm_max_radps > 0.0 && th.gyro_norm_max_radps < 1e-2);
        let bad = SelfConfiguringOptions { k_sigma: -1.0, ..Default::default() };
        assert!(SelfConfiguringDetector::new(&nz, bad).unwrap_err().contains("k_sigma"));
    }
}

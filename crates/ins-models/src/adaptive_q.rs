//! Adaptive process noise (the `imu_model.adaptive_q` key): a bounded scale s_b of each noise
//! block b of the INS process model's Q (velocity random walk, angular random walk, the
//! Gauss–Markov drivers of the biases and scale factors), Q = Σ_b s_b Q_b with every s_b
//! clamped into `bounds` ⊂ (0, ∞) — a positive scaling of the nominal blocks, so Q stays
//! positive semi-definite whatever the innovations (a raw Sage–Husa Q̂ would not: its sample
//! has the indefinite term P⁺ − Φ P⁺ Φᵀ).
//!
//! The estimate is learned on the core's observer seam ([`AdaptiveQ`] is a
//! [`FilterObserver`]) and applied by [`crate::process::InsProcess`] through a shared
//! [`QScale`]. Between two samples (the ends of the steps in which at least one update was
//! applied) it accumulates, per block b (traces over the block's 3 states):
//! the nominal process noise Q_b,acc = Σ tr_b(Q)/s_b of the intervals, and the discrepancy
//! Δ_b = Σ_updates tr_b(δx δxᵀ + P⁺ − P⁻). Sage–Husa's Q sample (Sage & Husa 1969; PSINS) is
//! Q̂ = K ν νᵀ Kᵀ + P⁺ − Φ P⁺₋ Φᵀ = Q_used + δx δxᵀ + P⁺ − P⁻ (P⁻ = Φ P⁺₋ Φᵀ + Q_used), so the
//! sample of the scale is
//!
//! q_b = s_b + Δ_b / Q_b,acc,
//!
//! unbiased (E\[δx δxᵀ\] = K S Kᵀ = P⁻ − P⁺ for a consistent filter, and then E\[q_b\] = s_b).
//! Each sample carries an information weight w_b = min(1, (s_b Q_b,acc / c_b)²), c_b =
//! Σ_updates tr_b(P⁻ − P⁺) (`information_weight`): where the updates correct far more of a block
//! than one interval's noise adds (the slow bias and scale-factor blocks), the raw sample's
//! spread is c_b/Q_b,acc ≫ s_b.
//! `sage_husa`: s_b ← clamp((1 − d) s_b + d q_b), d = w_b / W_b, W_b ← b^{w_b} W_b + w_b, with
//! the nominal scale counted as [`PRIOR_SAMPLES`] samples of weight 1 (with w ≡ 1 this is the
//! classical d = (1 − b)/(1 − bᵏ⁺¹)); `iae` (Mohamed & Schwarz 1999 eq. 37, windowed):
//! s_b = clamp((f + Σ w q)/(f + Σ w)) over the last N samples, where f = max(0, P − Σ w),
//! P = [`PRIOR_SAMPLES`]: the nominal scale fills the window up to P samples' worth of
//! information (with full weights and N ≥ P, the classical mean of the window).
//!
//! **Fading in information time.** Both estimators forget by information, not by epochs: a
//! sample of weight w fades the older evidence by b^w, and IAE's nominal fill stands in for
//! what its window lacks. With the classical per-sample fading b, W settles at w/(1 − b) when
//! every sample is weak, so d → 1 − b whatever w is: the weight then orders the samples but no
//! longer limits how far they move the scale. The velocity and attitude blocks are that case
//! with 1 Hz GNSS position (w ≈ 10⁻⁴–10⁻⁸: an update corrects 50–1000 × the interval's noise
//! of those blocks, through the attitude–velocity coupling), and their scales walked between
//! the bounds on a consistent simulated drive (true scale 1; stop 26, 2 h, every block
//! adapted: mean 9.8 and 7.5, range 0.01–100). Fading by b^w keeps a memory of 1/(1 − b) full
//! samples' worth of information: on the same drive those scales now stay in 0.91–1.18
//! (stop 27).
//!
//! **The Q/R guard.** Q and R are not separately identifiable from one innovation sequence,
//! and [`check_guard`] refuses an adaptive Q beside any measurement with an adaptive R, whatever
//! the blocks:
//! - the velocity and attitude noise drive position, velocity and attitude within one
//!   interval, and every INS measurement's innovation sees those states: Q and R would explain
//!   the same innovation scale twice (the pair drifts to one bound each);
//! - the bias and scale-factor blocks act on slower time scales, and were allowed beside an
//!   adaptive R until stop 26, when the 24 h simulated drive showed them failing too: an R
//!   estimated from the innovations fluctuates (±40 % here), the corrections δx = K ν of an
//!   update with R too small are larger than K S Kᵀ predicts and those with R too large are
//!   smaller, but K is larger in the first case, so the Q samples are biased upward. The bias
//!   and scale-factor scales climbed to their bound 100 over hours (the simulated IMU has
//!   exactly the filter's model) and the horizontal RMSE was 0.71 m against 0.26 m with either
//!   adaptation alone.

use crate::state::InsBlocks;
use estimator_core::observer::{DeferredPrediction, Inflation, LayoutChange, Propagation, StepEnd, Update};
use estimator_core::{FilterObserver, StateLayout};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// One noise block of the INS process model's Q.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QBlock {
    /// Velocity random walk (the velocity block).
    Velocity,
    /// Angular random walk (the attitude block).
    Attitude,
    /// Gyro bias Gauss–Markov driver.
    GyroBias,
    /// Accelerometer bias Gauss–Markov driver.
    AccelBias,
    /// Gyro scale-factor Gauss–Markov driver.
    GyroScale,
    /// Accelerometer scale-factor Gauss–Markov driver.
    AccelScale,
}

impl QBlock {
    /// Every block, in the order of [`QScale`].
    pub const ALL: [QBlock; 6] = [
        QBlock::Velocity,
        QBlock::Attitude,
        QBlock::GyroBias,
        QBlock::AccelBias,
        QBlock::GyroScale,
        QBlock::AccelScale,
    ];

    /// The index in [`QBlock::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The YAML name.
    pub fn name(self) -> &'static str {
        ["velocity", "attitude", "gyro_bias", "accel_bias", "gyro_scale", "accel_scale"][self.index()]
    }
}

/// The estimator of the Q scales.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdaptiveQMethod {
    /// Sage–Husa with a fading factor (see the module documentation).
    SageHusa,
    /// Innovation-based adaptive estimation over a window of samples.
    Iae,
}

/// The weight of the prior scale, in samples: Sage–Husa's [`prior_weight`] and IAE's fill
/// ([`filled_window_mean`]).
pub const PRIOR_SAMPLES: u64 = 10;

/// Default IAE window (samples).
pub const DEFAULT_WINDOW: usize = 60;

/// Default fading factor of Sage–Husa (a memory of ≈ 1/(1 − b) = 50 samples).
pub const DEFAULT_FORGETTING: f64 = 0.98;

/// Default bounds of each scale (PSINS bounds its Sage–Husa Q to 0.01–100 × nominal).
pub const DEFAULT_BOUNDS: [f64; 2] = [0.01, 100.0];

/// The `imu_model.adaptive_q` configuration.
///
/// ```
/// use ins_models::adaptive_q::{AdaptiveQMethod, AdaptiveQSpec, QBlock};
/// let s: AdaptiveQSpec =
///     serde_json::from_str(r#"{"method": "sage_husa", "blocks": ["gyro_bias", "accel_bias"]}"#).unwrap();
/// assert_eq!(s.method, AdaptiveQMethod::SageHusa);
/// assert_eq!(s.blocks(), vec![QBlock::GyroBias, QBlock::AccelBias]);
/// assert!(s.validate().is_ok());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveQSpec {
    /// The estimator.
    pub method: AdaptiveQMethod,
    /// IAE: the number of samples averaged (default [`DEFAULT_WINDOW`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<usize>,
    /// Sage–Husa: the fading factor in (0, 1) (default [`DEFAULT_FORGETTING`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub forgetting: Option<f64>,
    /// Lower and upper bound of every scale (default [`DEFAULT_BOUNDS`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bounds: Option<[f64; 2]>,
    /// The blocks adapted (default: all six; a block the model does not estimate is skipped).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blocks: Option<Vec<QBlock>>,
}

impl AdaptiveQSpec {
    /// The bounds with their default.
    pub fn bounds(&self) -> [f64; 2] {
        self.bounds.unwrap_or(DEFAULT_BOUNDS)
    }

    /// The adapted blocks with their default.
    pub fn blocks(&self) -> Vec<QBlock> {
        self.blocks.clone().unwrap_or_else(|| QBlock::ALL.to_vec())
    }

    /// Checks the keys (the message names the key, relative to `imu_model.adaptive_q`).
    pub fn validate(&self) -> Result<(), String> {
        let [lo, hi] = self.bounds();
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= 1.0 && hi >= 1.0) {
            return Err(format!("adaptive_q.bounds must be [lo, hi] with 0 < lo ≤ 1 ≤ hi, got [{lo}, {hi}]"));
        }
        match self.method {
            AdaptiveQMethod::Iae => {
                if self.forgetting.is_some() {
                    return Err("adaptive_q.forgetting is not used by method iae (it has a window)".into());
                }
                if let Some(w) = self.window.filter(|w| *w < 2) {
                    return Err(format!("adaptive_q.window must be ≥ 2, got {w}"));
                }
            }
            AdaptiveQMethod::SageHusa => {
                if self.window.is_some() {
                    return Err("adaptive_q.window is used by method iae only (use forgetting)".into());
                }
                if let Some(b) = self.forgetting.filter(|b| !(*b > 0.0 && *b < 1.0)) {
                    return Err(format!("adaptive_q.forgetting must be in (0, 1), got {b}"));
                }
            }
        }
        if let Some(b) = &self.blocks {
            if b.is_empty() {
                return Err("adaptive_q.blocks is empty (omit it to adapt every block)".into());
            }
            for (i, x) in b.iter().enumerate() {
                if b[..i].contains(x) {
                    return Err(format!("adaptive_q.blocks names '{}' twice", x.name()));
                }
            }
        }
        Ok(())
    }
}

/// The Q/R guard (see the module documentation): an error naming both keys, since `spec`
/// adapts Q while the measurement `measurement` (a key such as
/// `measurements[0].gnss_position`) has an adaptive R. The scenario loader calls it for every
/// measurement that adapts R (`measurements::InsMeasurement::adapts_r`).
///
/// ```
/// use ins_models::adaptive_q::{check_guard, AdaptiveQSpec};
/// let q: AdaptiveQSpec = serde_json::from_str(r#"{"method": "sage_husa"}"#).unwrap();
/// let e = check_guard(&q, "measurements[0].gnss_position").unwrap_err();
/// assert!(e.contains("imu_model.adaptive_q") && e.contains("measurements[0].gnss_position.adaptive"));
/// assert!(e.contains("[velocity, attitude, gyro_bias, accel_bias, gyro_scale, accel_scale]"));
/// let q: AdaptiveQSpec = serde_json::from_str(r#"{"method": "iae", "blocks": ["accel_bias"]}"#).unwrap();
/// assert!(check_guard(&q, "measurements[0].gnss_position").unwrap_err().contains("[accel_bias]"));
/// ```
pub fn check_guard(spec: &AdaptiveQSpec, measurement: &str) -> Result<(), String> {
    let blocks: Vec<&str> = spec.blocks().into_iter().map(QBlock::name).collect();
    Err(format!(
        "imu_model.adaptive_q adapts Q of [{}] and {measurement}.adaptive adapts R: Q and R are not \
         free together (from the same innovations the pair drifts, the bias Q too: see \
         ins_models::adaptive_q); keep one of imu_model.adaptive_q and {measurement}.adaptive",
        blocks.join(", ")
    ))
}

/// The Q scales shared by the estimator ([`AdaptiveQ`]) and the process model that applies
/// them ([`crate::process::InsProcess::with_q_scale`]); lock-free, every scale 1 at first.
#[derive(Debug, Clone)]
pub struct QScale(Arc<[AtomicU64; 6]>);

impl Default for QScale {
    fn default() -> Self {
        Self(Arc::new(std::array::from_fn(|_| AtomicU64::new(1f64.to_bits()))))
    }
}

impl QScale {
    /// The scale of `b`.
    #[inline]
    pub fn get(&self, b: QBlock) -> f64 {
        f64::from_bits(self.0[b.index()].load(Ordering::Relaxed))
    }

    /// Sets the scale of `b`.
    pub fn set(&self, b: QBlock, s: f64) {
        self.0[b.index()].store(s.to_bits(), Ordering::Relaxed);
    }

    /// Every scale, in the order of [`QBlock::ALL`].
    pub fn all(&self) -> [f64; 6] {
        QBlock::ALL.map(|b| self.get(b))
    }
}

/// One sample of the adapted Q scales (telemetry).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QSample {
    /// Epoch (s).
    pub t_s: f64,
    /// The scale of each block after the sample, in the order of [`QBlock::ALL`] (1 for a
    /// block not adapted).
    pub scale: [f64; 6],
}

/// One adapted block: its state offset and its running estimator.
#[derive(Debug, Clone)]
struct Adapted {
    block: QBlock,
    offset: usize,
    q_nom_acc: f64,
    discrepancy: f64,
    /// Σ_updates tr_b(P⁻ − P⁺) since the last sample (what the updates learnt of the block).
    reduction: f64,
    count: u64,
    /// Sage–Husa: the faded sum of the sample weights (the prior counted in).
    faded_weight: f64,
    window: VecDeque<(f64, f64)>,
    min: f64,
    max: f64,
    sum: f64,
    /// Samples that ended at the lower and at the upper bound.
    at_lower: u64,
    at_upper: u64,
}

/// The process-noise estimator (a [`FilterObserver`]; see the module documentation).
#[derive(Debug, Clone)]
pub struct AdaptiveQ {
    spec: AdaptiveQSpec,
    scale: QScale,
    adapted: Vec<Adapted>,
    /// tr_b(P) of each adapted block before the next update.
    p_trace: Vec<f64>,
    updates: u32,
    samples: u64,
    history: Vec<QSample>,
}

fn block_trace(p: &DMatrix<f64>, o: usize) -> f64 {
    (o..o + 3).map(|i| p[(i, i)]).sum()
}

impl AdaptiveQ {
    /// The estimator for the INS blocks of `layout`, writing into `scale` (give the same handle
    /// to [`crate::process::InsProcess::with_q_scale`]). Blocks of `spec` the layout does not
    /// hold (biases or scale factors not estimated) are skipped.
    pub fn new(spec: AdaptiveQSpec, scale: QScale, layout: &StateLayout) -> Result<Self, String> {
        spec.validate()?;
        let b = InsBlocks::find(layout).map_err(|e| e.to_string())?;
        let adapted: Vec<Adapted> = spec
            .blocks()
            .into_iter()
            .filter_map(|block| {
                let id = match block {
                    QBlock::Velocity => Some(b.vel),
                    QBlock::Attitude => Some(b.att),
                    QBlock::GyroBias => b.gyro_bias,
                    QBlock::AccelBias => b.accel_bias,
                    QBlock::GyroScale => b.gyro_scale,
                    QBlock::AccelScale => b.accel_scale,
                }?;
                Some(Adapted {
                    block,
                    offset: layout.offset(id),
                    q_nom_acc: 0.0,
                    discrepancy: 0.0,
                    reduction: 0.0,
                    count: 0,
                    faded_weight: prior_weight(spec.forgetting.unwrap_or(DEFAULT_FORGETTING)),
                    window: VecDeque::new(),
                    min: 1.0,
                    max: 1.0,
                    sum: 0.0,
                    at_lower: 0,
                    at_upper: 0,
                })
            })
            .collect();
        let n = adapted.len();
        Ok(Self { spec, scale, adapted, p_trace: vec![0.0; n], updates: 0, samples: 0, history: Vec::new() })
    }

    /// The shared scales.
    pub fn scale(&self) -> &QScale {
        &self.scale
    }

    /// The blocks adapted (those of the spec the layout holds).
    pub fn blocks(&self) -> Vec<QBlock> {
        self.adapted.iter().map(|a| a.block).collect()
    }

    /// Every sample so far (one per step with an applied update).
    pub fn history(&self) -> &[QSample] {
        &self.history
    }

    /// `{ method, bounds, samples, blocks: { <name>: { final_scale, mean_scale, min_scale,
    /// max_scale, samples, share_at_lower_bound, share_at_upper_bound } } }` (the shares: of
    /// the block's samples, those that ended at that bound).
    pub fn report(&self) -> serde_json::Value {
        let n = self.samples.max(1) as f64;
        let blocks: serde_json::Map<String, serde_json::Value> = self
            .adapted
            .iter()
            .map(|a| {
                (
                    a.block.name().to_string(),
                    serde_json::json!({
                        "final_scale": self.scale.get(a.block),
                        "mean_scale": if self.samples == 0 { 1.0 } else { a.sum / n },
                        "min_scale": a.min,
                        "max_scale": a.max,
                        "samples": a.count,
                        "share_at_lower_bound": a.at_lower as f64 / a.count.max(1) as f64,
                        "share_at_upper_bound": a.at_upper as f64 / a.count.max(1) as f64,
                    }),
                )
            })
            .collect();
        serde_json::json!({
            "method": self.spec.method,
            "bounds": self.spec.bounds(),
            "samples": self.samples,
            "blocks": blocks,
        })
    }

    fn refresh(&mut self, p: &DMatrix<f64>) {
        for (t, a) in self.p_trace.iter_mut().zip(&self.adapted) {
            *t = block_trace(p, a.offset);
        }
    }

    fn clamp(&self, s: f64) -> f64 {
        let [lo, hi] = self.spec.bounds();
        if s.is_nan() {
            return 1.0;
        }
        s.clamp(lo, hi)
    }

    /// One sample of every adapted block from what was accumulated since the last one.
    fn sample(&mut self, t_s: f64) {
        let b = self.spec.forgetting.unwrap_or(DEFAULT_FORGETTING);
        let window = self.spec.window.unwrap_or(DEFAULT_WINDOW);
        for i in 0..self.adapted.len() {
            let a = &self.adapted[i];
            if !(a.q_nom_acc > 0.0 && a.q_nom_acc.is_finite() && a.discrepancy.is_finite()) {
                continue;
            }
            let s = self.scale.get(a.block);
            let q = s + a.discrepancy / a.q_nom_acc;
            let w = information_weight(s * a.q_nom_acc, a.reduction);
            let new = match self.spec.method {
                AdaptiveQMethod::SageHusa => {
                    let a = &mut self.adapted[i];
                    // Fading in information time: a sample of weight w fades the older
                    // evidence (and the prior) by b^w (b for a full sample).
                    let big_w = b.powf(w) * a.faded_weight + w;
                    a.faded_weight = big_w;
                    if big_w > 0.0 {
                        let d = w / big_w;
                        self.clamp((1.0 - d) * s + d * q)
                    } else {
                        s
                    }
                }
                AdaptiveQMethod::Iae => {
                    let win = &mut self.adapted[i].window;
                    win.push_back((q, w));
                    if win.len() > window {
                        win.pop_front();
                    }
                    let sum_w: f64 = win.iter().map(|(_, w)| w).sum();
                    if win.len() >= (window / 4).max(3) {
                        // The nominal scale 1 fills the window up to PRIOR_SAMPLES of
                        // information.
                        let sum_wq = win.iter().map(|(q, w)| w * q).sum::<f64>();
                        self.clamp(filled_window_mean(1.0, sum_wq, sum_w))
                    } else {
                        s
                    }
                }
            };
            self.scale.set(self.adapted[i].block, new);
            let [lo, hi] = self.spec.bounds();
            let a = &mut self.adapted[i];
            a.count = a.count.saturating_add(1);
            a.min = a.min.min(new);
            a.max = a.max.max(new);
            a.sum += new;
            a.at_lower += u64::from(new <= lo);
            a.at_upper += u64::from(new >= hi);
        }
        for a in &mut self.adapted {
            a.q_nom_acc = 0.0;
            a.discrepancy = 0.0;
            a.reduction = 0.0;
        }
        self.samples += 1;
        self.history.push(QSample { t_s, scale: self.scale.all() });
    }
}

/// Sage–Husa's prior weight W₀ = Σⱼ₌₀^{P−1} bʲ = (1 − bᴾ)/(1 − b), P = [`PRIOR_SAMPLES`]: the
/// nominal scale counts as P samples of weight 1, the last of them one epoch old. The one copy
/// of the formula, used by this module's Q scales and by the adaptive R of
/// `measurements::decorators::adaptive`.
///
/// ```
/// use ins_models::adaptive_q::prior_weight;
/// // b = 0.98: 1 + 0.98 + … + 0.98⁹ = (1 − 0.98¹⁰)/0.02.
/// assert!((prior_weight(0.98) - 9.14636).abs() < 1e-5);
/// ```
pub fn prior_weight(b: f64) -> f64 {
    (1.0 - b.powi(PRIOR_SAMPLES as i32)) / (1.0 - b)
}

/// IAE's window mean with its prior: (f s₀ + Σ wq)/(f + Σ w), f = max(0, P − Σ w),
/// P = [`PRIOR_SAMPLES`]: the prior scale s₀ fills the window up to P samples' worth of
/// information, so a window of weak samples (or an empty one) stays near s₀ and a window of
/// ≥ P full samples is their classical mean. The one copy of the formula, used by this
/// module's Q scales (s₀ = 1) and by the adaptive R of `measurements::decorators::adaptive`
/// (s₀ = the scale its window restarted from).
///
/// ```
/// use ins_models::adaptive_q::filled_window_mean;
/// // Three full samples of 10 and the prior 1 filling the other 7 of the 10: (7 + 30)/10.
/// assert!((filled_window_mean(1.0, 30.0, 3.0) - 3.7).abs() < 1e-12);
/// // An empty window is the prior; twelve full samples of 2 are their mean.
/// assert_eq!(filled_window_mean(4.0, 0.0, 0.0), 4.0);
/// assert_eq!(filled_window_mean(4.0, 24.0, 12.0), 2.0);
/// ```
pub fn filled_window_mean(prior_scale: f64, sum_wq: f64, sum_w: f64) -> f64 {
    let fill = (PRIOR_SAMPLES as f64 - sum_w).max(0.0);
    (fill * prior_scale + sum_wq) / (fill + sum_w)
}

/// The information weight of one sample q_b = s_b + Δ_b/Q_b,acc, from the noise the block was
/// given since the last sample, `q_applied` = s_b Q_b,acc, and what the updates learnt of it,
/// `reduction` = c_b = Σ tr_b(P⁻ − P⁺): w = min(1, (s_b Q_b,acc / c_b)²).
///
/// The corrections δx of the block have the covariance P⁻ − P⁺ in a consistent filter, so the
/// discrepancy Δ_b = tr_b(δx δxᵀ) − c_b has a standard deviation of order c_b, and q_b one of
/// order c_b / Q_b,acc; a sample that sees the injected noise directly (c_b ≈ s_b Q_b,acc) has
/// one of order s_b. The weight is that precision ratio, capped at 1. It matters where the
/// updates correct far more uncertainty than one interval adds: the slow bias and
/// scale-factor blocks (c_b/(s_b Q_b,acc) of 10–100 after the start or an outage), whose raw
/// samples, of standard deviation 10–100 s_b, walked the scale between its bounds (stop 26: the
/// gyro-bias scale averaged 66 on a consistent simulated drive whose true scale is 1).
fn information_weight(q_applied: f64, reduction: f64) -> f64 {
    let c = reduction.max(0.0);
    if c <= q_applied {
        return 1.0;
    }
    let w = q_applied / c;
    if w.is_finite() {
        w * w
    } else {
        0.0
    }
}

impl<S: 'static> FilterObserver<S> for AdaptiveQ {
    fn on_propagate(&mut self, p: &Propagation<'_, S>) {
        let q = &p.transition.q;
        for a in &mut self.adapted {
            let s = self.scale.get(a.block);
            a.q_nom_acc += block_trace(q, a.offset) / s;
        }
        if let Some(c) = p.covariance {
            self.refresh(c);
        }
    }

    fn on_deferred_prediction(&mut self, d: &DeferredPrediction<'_>) {
        self.refresh(d.covariance);
    }

    fn on_update(&mut self, u: &Update<'_, S>) {
        if let (true, Some(dx), None) = (u.gate.accepted, u.correction, u.inflation) {
            if dx.len() == u.covariance.nrows() {
                for (t, a) in self.p_trace.iter().zip(&mut self.adapted) {
                    let dx2: f64 = (a.offset..a.offset + 3).map(|i| dx[i] * dx[i]).sum();
                    let p_post = block_trace(u.covariance, a.offset);
                    a.discrepancy += dx2 + p_post - t;
                    a.reduction += t - p_post;
                }
                self.updates += 1;
            }
        }
        self.refresh(u.covariance);
    }

    fn on_inflation(&mut self, i: &Inflation<'_>) {
        self.refresh(i.covariance);
    }

    fn on_layout_change(&mut self, c: &LayoutChange<'_, S>) {
        // Run-time blocks are appended after the INS blocks: the offsets stay.
        self.refresh(c.covariance);
    }

    fn on_step_end(&mut self, e: &StepEnd<'_, S>) {
        if self.updates > 0 && !e.covariance_pending {
            self.sample(e.t_s);
            self.updates = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(text: &str) -> AdaptiveQSpec {
        serde_json::from_str(text).unwrap()
    }

    #[test]
    fn validation_names_the_key() {
        let e = spec(r#"{"method": "iae", "forgetting": 0.9}"#).validate().unwrap_err();
        assert!(e.contains("adaptive_q.forgetting"), "{e}");
        let e = spec(r#"{"method": "sage_husa", "bounds": [0.5, 0.9]}"#).validate().unwrap_err();
        assert!(e.contains("adaptive_q.bounds"), "{e}");
        let e =
            spec(r#"{"method": "sage_husa", "blocks": ["velocity", "velocity"]}"#).validate().unwrap_err();
        assert!(e.contains("twice"), "{e}");
        let e = spec(r#"{"method": "sage_husa", "blocks": []}"#).validate().unwrap_err();
        assert!(e.contains("empty"), "{e}");
        assert!(serde_json::from_str::<AdaptiveQSpec>(r#"{"method": "sage_husa", "blocks": ["position"]}"#)
            .is_err());
    }

    #[test]
    fn the_guard_refuses_every_block_beside_an_adaptive_r() {
        let e = check_guard(&spec(r#"{"method": "sage_husa", "blocks": ["attitude", "gyro_bias"]}"#), "m")
            .unwrap_err();
        assert!(e.contains("[attitude, gyro_bias]") && e.contains("m.adaptive"), "{e}");
        let e = check_guard(&spec(r#"{"method": "iae", "blocks": ["gyro_scale"]}"#), "m").unwrap_err();
        assert!(e.contains("[gyro_scale]"), "{e}");
    }

    #[test]
    fn the_shared_scale_round_trips() {
        let s = QScale::default();
        assert_eq!(s.all(), [1.0; 6]);
        s.set(QBlock::AccelBias, 3.5);
        assert_eq!(s.clone().get(QBlock::AccelBias), 3.5);
    }

    #[test]
    fn information_weight_is_the_capped_precision_ratio() {
        assert_eq!(information_weight(2.0, 1.0), 1.0, "less learnt than added: a full sample");
        assert_eq!(information_weight(2.0, 2.0), 1.0);
        assert_eq!(information_weight(1.0, 4.0), 1.0 / 16.0);
        assert!((information_weight(3.0, 30.0) - 0.01).abs() < 1e-15);
        assert_eq!(information_weight(1.0, -5.0), 1.0, "a negative reduction (rounding) counts as none");
        assert_eq!(information_weight(0.0, 1.0), 0.0);
    }

    /// An estimator of `text` (JSON of an [`AdaptiveQSpec`]) over a layout of the INS blocks
    /// and the biases, nothing else.
    fn bias_only(text: &str) -> AdaptiveQ {
        let mut layout = StateLayout::new();
        crate::state::InsBlocks::add_to(
            &mut layout,
            crate::state::ImuErrorBlocks { biases: true, scale_factors: false },
        )
        .unwrap();
        AdaptiveQ::new(spec(text), QScale::default(), &layout).unwrap()
    }

    /// An estimator of the gyro-bias block with its accumulators set by hand (what the observer
    /// hooks would have summed): the nominal noise 1, the discrepancy `discrepancy`, the
    /// reduction `reduction`; returns the scale after one sample.
    fn one_sample(method: &str, discrepancy: f64, reduction: f64) -> f64 {
        let text = format!(r#"{{"method": "{method}", "blocks": ["gyro_bias"], "window": 4}}"#);
        let text = if method == "iae" { text } else { text.replace(r#", "window": 4"#, "") };
        let mut q = bias_only(&text);
        for _ in 0..if method == "iae" { 3 } else { 1 } {
            q.adapted[0].q_nom_acc = 1.0;
            q.adapted[0].discrepancy = discrepancy;
            q.adapted[0].reduction = reduction;
            q.sample(0.0);
        }
        q.scale.get(QBlock::GyroBias)
    }

    /// A sample q = s + Δ/Q_acc = 1 + 9 = 10 moves Sage–Husa's scale by d = w/W (W = b^w W₀ +
    /// w, W₀ the prior's 10 samples) and sets IAE's to the weighted mean of its window with the
    /// nominal fill; with the reduction 100 × the noise added (w = 10⁻⁴) it barely moves either.
    #[test]
    fn a_sample_moves_the_scale_by_its_information_weight() {
        let b = DEFAULT_FORGETTING;
        let w0 = prior_weight(b);
        let full = one_sample("sage_husa", 9.0, 0.5);
        let d = 1.0 / (b * w0 + 1.0);
        assert!((full - (1.0 + 9.0 * d)).abs() < 1e-12, "{full} vs {}", 1.0 + 9.0 * d);
        let weak = one_sample("sage_husa", 9.0, 100.0);
        let d = 1e-4 / (b.powf(1e-4) * w0 + 1e-4);
        assert!((weak - (1.0 + 9.0 * d)).abs() < 1e-12, "{weak}");
        assert!(weak < 1.001, "{weak}");
        // IAE: three full samples of 10 (the scale after the first two is still 1: the
        // window needs 3), then their mean with the nominal filling the other 7 of the
        // PRIOR_SAMPLES: (7 · 1 + 3 · 10)/10…
        assert!((one_sample("iae", 9.0, 0.5) - 3.7).abs() < 1e-12);
        // …with weight 10⁻⁴ each, (9.9997 + 3 · 10⁻³)/10…
        assert!((one_sample("iae", 9.0, 100.0) - (10.0 - 3e-4 + 3e-3) / 10.0).abs() < 1e-12);
        // …and with no weight at all, the scale stays.
        let mut q = bias_only(r#"{"method": "iae", "blocks": ["gyro_bias"], "window": 4}"#);
        for _ in 0..3 {
            q.adapted[0].q_nom_acc = 1.0;
            q.adapted[0].discrepancy = 9.0;
            q.adapted[0].reduction = f64::INFINITY;
            q.sample(0.0);
        }
        assert_eq!(q.scale.get(QBlock::GyroBias), 1.0);
    }

    /// The report counts, per block, the samples that ended at each bound: Sage–Husa with
    /// bounds [0.5, 2] driven up by large discrepancies, then down by negative ones.
    #[test]
    fn the_report_counts_the_samples_at_each_bound() {
        let mut q = bias_only(r#"{"method": "sage_husa", "blocks": ["gyro_bias"], "bounds": [0.5, 2.0]}"#);
        let mut push = |discrepancy: f64| {
            q.adapted[0].q_nom_acc = 1.0;
            q.adapted[0].discrepancy = discrepancy;
            q.adapted[0].reduction = 0.5;
            q.sample(0.0);
            q.scale.get(QBlock::GyroBias)
        };
        let scales: Vec<f64> =
            [100.0, 100.0, 100.0, -100.0, -100.0, -100.0, -100.0, 0.0].map(&mut push).to_vec();
        let (lower, upper) =
            (scales.iter().filter(|s| **s == 0.5).count(), scales.iter().filter(|s| **s == 2.0).count());
        assert!(lower > 0 && upper > 0, "{scales:?}");
        let r = q.report();
        let b = &r["blocks"]["gyro_bias"];
        assert_eq!(b["samples"].as_u64(), Some(8), "{r}");
        assert!(
            (b["share_at_lower_bound"].as_f64().unwrap() - lower as f64 / 8.0).abs() < 1e-12,
            "{r} {scales:?}"
        );
        assert!(
            (b["share_at_upper_bound"].as_f64().unwrap() - upper as f64 / 8.0).abs() < 1e-12,
            "{r} {scales:?}"
        );
    }

    /// IAE's prior fill with a prior scale other than 1 (the adaptive R's restart): the window
    /// short of PRIOR_SAMPLES of information is filled by the prior, a full one is its own mean.
    #[test]
    fn the_window_is_filled_by_its_prior_scale() {
        assert_eq!(filled_window_mean(4.0, 0.0, 0.0), 4.0);
        // Two full samples of 1 and eight of the prior 4: (32 + 2)/10.
        assert!((filled_window_mean(4.0, 2.0, 2.0) - 3.4).abs() < 1e-12);
        // Weak samples: Σw = 0.5, Σwq = 5 (q = 10), (9.5 · 0.2 + 5)/10.
        assert!((filled_window_mean(0.2, 5.0, 0.5) - 0.69).abs() < 1e-12);
        assert_eq!(filled_window_mean(0.2, 36.0, 12.0), 3.0);
    }

    /// Weak samples fade the prior by their information, not by their number: 1000 samples of
    /// weight 10⁻³ (one full sample's worth) move Sage–Husa's scale about as far as one full
    /// sample, where a per-sample fading would have forgotten the prior and moved it nearly to
    /// the samples' value 10. IAE with a window of 1000 such samples: (9 · 1 + 1 · 10)/10.
    #[test]
    fn weak_samples_fade_the_prior_by_their_information() {
        let full = one_sample("sage_husa", 9.0, 0.5) - 1.0;
        for (text, lo, hi) in [
            (r#"{"method": "sage_husa", "blocks": ["gyro_bias"]}"#, 0.5 * full, 2.0 * full),
            (r#"{"method": "iae", "blocks": ["gyro_bias"], "window": 1000}"#, 0.9 - 1e-9, 0.9 + 1e-9),
        ] {
            let mut q = bias_only(text);
            for _ in 0..1000 {
                q.adapted[0].q_nom_acc = 1.0;
                // w = (s Q_acc / c)² = 10⁻³: c = s/√10⁻³; Δ = 10 − s keeps q = s + Δ = 10.
                let s = q.scale.get(QBlock::GyroBias);
                q.adapted[0].discrepancy = 10.0 - s;
                q.adapted[0].reduction = s / 1e-3_f64.sqrt();
                q.sample(0.0);
            }
            let moved = q.scale.get(QBlock::GyroBias) - 1.0;
            assert!(moved > lo && moved < hi, "{text}: moved {moved}, one full sample {full}");
        }
    }

    /// Sage–Husa with full weights is the classical recursion d_k = (1 − b)/(1 − b^{k+1}),
    /// k counted from the prior's PRIOR_SAMPLES.
    #[test]
    fn full_weights_give_the_classical_sage_husa_weights() {
        let b = DEFAULT_FORGETTING;
        let mut w = prior_weight(b);
        for k in 0..20u64 {
            w = b * w + 1.0;
            let classical = (1.0 - b) / (1.0 - b.powi((k + PRIOR_SAMPLES + 1) as i32));
            assert!((1.0 / w - classical).abs() < 1e-12, "k {k}: {} vs {classical}", 1.0 / w);
        }
    }
}

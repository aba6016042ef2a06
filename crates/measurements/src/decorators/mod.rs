//! Decorators of any measurement plug-in, built-in or a user's: robust weights and an adaptive
//! R, named in a scenario beside the measurement they decorate, with no edit to it:
//!
//! ```yaml
//! measurements:
//!   - gnss_position: { gate_probability: 0.9999 }
//!     robust: { method: igg3, k0: 2.0, k1: 6.0 }
//!     adaptive: { method: sage_husa, forgetting: 0.98, bounds: [0.01, 100] }
//! ```
//!
//! An entry with `robust:` or `adaptive:` becomes a [`Decorated`] holding the inner plug-in and
//! implementing the same traits (its name, blocks, gate, data and Jacobian are the inner
//! one's). Order of one update ([`estimator_core::Measurement::reweight`], the core's seam):
//! the inner plug-in's R₀ scaled by the adapted scale s (R = D R₀ D, D = diag(√s)) → the χ²
//! gate and the residual bound on that R (a rejected datum stops here: reject first) → robust
//! weights wᵢ from the standardised residual |νᵢ|/√Sᵢᵢ of the gated S → the adaptation learns
//! from ν and H P⁻ Hᵀ = S − R, skipping components of weight 0 (and, from the second of
//! consecutive rejections on, from the rejected ν censored at the gate's edge) → the update applies
//! R = W D R₀ D W (W = diag(1/√wᵢ)). Without decorators nothing changes (the entry is the
//! plug-in itself). The adapted scale over time is written to `adaptive_noise.csv` (see
//! [`NoiseLog`]) and summarised in the run summary's `plugin_reports`.
//!
//! ## The first fixes
//!
//! An adaptive R starts with no evidence on its scale, which may be anywhere in the bounds
//! [lo, hi] (a receiver's std understated 10×: the true scale is 100). Applied at the
//! nominal scale 1, the first fixes collapse H P Hᵀ to the understated R; the next ones are
//! then refused by a gate testing them against that S, the scale grows only through censored
//! rejections and the lock-out guard, and P stays overconfident meanwhile (Sage–Husa 97.8 %
//! inside 3σ over the drive, VB and IAE locked out for 126–152 s). A P too large is corrected
//! by the next updates, a P too small only by more data than the gate lets through; so the
//! start-up applies the *upper* bound of what the evidence allows, cᵢ, and lets it fall as
//! evidence comes (`Bootstrap`, then the chosen estimator):
//!
//! - the first update is applied at cᵢ = hi;
//! - each accepted update gives zᵢ² = νᵢ²/Sᵢᵢ with the information weight wᵢ = (Rᵢᵢ/Sᵢᵢ)²
//!   (the share of S that is R, squared; ≈ 0 at a first fix whose P⁻ is large). While the
//!   position was fixed by this measurement's own updates at cᵢ, S ∝ cᵢ and E[cᵢ zᵢ²] = tᵢ, the
//!   true scale, whatever cᵢ (and where S is mostly P⁻, cᵢ zᵢ² ≥ tᵢ·(its share): conservative);
//!   the estimate is t̂ᵢ = Σ wᵢ cᵢ zᵢ² / Σ wᵢ with νᵢ = Σ wᵢ degrees of freedom, the sums over
//!   the evidence left after a forward search for outliers (`trimmed_scale_estimate`): with R
//!   at the upper bound an outlier among the first fixes passes the gate and the robust weights
//!   as an inlier, and its z² (≈ 400 for 20σ against ≈ 1) would dominate a plain mean (simulator
//!   seed 10, outliers at the first two fixes: hand-over at 38–352 for a true scale of 1);
//! - the next scale is its upper 90 % bound, cᵢ ← clamp(t̂ᵢ · νᵢ / χ²_νᵢ(10 %)) (Wilson–Hilferty
//!   for the quantile; no bound, hence hi, below νᵢ ≈ 1);
//! - once Σ wᵢ ≥ [`BOOTSTRAP_WEIGHT`] on every component, the estimator starts from t̂ᵢ
//!   ([`ScaleEstimator::set_scale`]).
//!
//! When cᵢ rises (new evidence that the scale is larger than the bound thought), the updates
//! already applied at the smaller scale overstated their information, and P is corrected
//! before the next gate ([`Measurement::observed_covariance_scale`],
//! [`estimator_core::Covariance::rescale_observed`]): with y = H δx and A = H P Hᵀ, P is the
//! conditional covariance of δx given y, P − P Hᵀ A⁻¹ H P, plus the part carried by y; with
//! F = diag(fᵢ), fᵢ = max(1, cᵢ′/cᵢ), the latter becomes P Hᵀ A⁻¹ F^½ A F^½ A⁻¹ H P:
//!
//!   P ← P + G (F^½ A F^½ − A) Gᵀ,   G = P Hᵀ A⁻¹,   H P Hᵀ ← F^½ A F^½,
//!
//! positive semi-definite for any F ≻ 0, exact where A was built by these updates and
//! conservative otherwise. A fall of cᵢ is left to the updates (the Kalman update at the smaller
//! R shrinks P by itself; shrinking A explicitly would be wrong where A is the prior's, e.g. a
//! receiver's std overstated 10× beside an initial position known to 0.1 m).
//!
//! Measured (simulator seed 3, 290 s, GNSS std in the file ×0.1 and ×10; true std 0.298 m,
//! 99.3 %): every method 0.296–0.300 m; ×0.1 inside 3σ 99.0–99.3 % except IAE with the
//! innovation sample (98.7 %, its steady state: 98.4 % with the true std too); ×10 99.3–99.6 %.
//! The start-up on an already-right nominal R costs a few fixes at a larger R, whose state is
//! the same running mean of the fixes while P⁻ ≫ R (0.296 m adaptive at ×1).

pub mod adaptive;
mod entry;
pub mod robust;

pub use adaptive::{AdaptiveMethod, AdaptiveSpec, SampleKind, ScaleEstimator, StartKind};
pub use entry::deserialize_list;
pub use robust::{RobustMethod, RobustSpec};

use crate::{InsMeasurement, SensorData};
use estimator_core::{
    BlockId, Gate, Innovation, Linearization, Measurement, MeasurementError, StateLayout, UpdateOutcome,
};
use ins_models::state::{ExtraBlockSpec, InsState};
use nalgebra::{DMatrix, DMatrixView, DVector};
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Mutex};

/// One tested update of a decorated measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseRow {
    /// Epoch (s).
    pub t_s: f64,
    /// True when the update was applied.
    pub accepted: bool,
    /// NIS of the update (with the R applied).
    pub nis: f64,
    /// The R scale of each component applied at this epoch.
    pub scale: Vec<f64>,
    /// The robust weight of each component (1 without `robust:` or when rejected).
    pub weight: Vec<f64>,
}

/// What a decorated measurement recorded: its name, dimension and one row per tested update.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NoiseLogData {
    /// The measurement's name.
    pub measurement: String,
    /// Its dimension.
    pub dim: usize,
    /// The rows, in time order.
    pub rows: Vec<NoiseRow>,
}

/// A shared handle on the record of a decorated measurement (see
/// [`InsMeasurement::noise_log`]): nothing is recorded until someone asks for the handle.
#[derive(Debug, Clone, Default)]
pub struct NoiseLog {
    data: Arc<Mutex<NoiseLogData>>,
    enabled: Arc<std::sync::atomic::AtomicBool>,
}

impl NoiseLog {
    /// A copy of what was recorded so far.
    pub fn snapshot(&self) -> NoiseLogData {
        self.data.lock().map(|d| d.clone()).unwrap_or_default()
    }

    fn enabled(&self) -> bool {
        self.enabled.load(std::sync::atomic::Ordering::Relaxed)
    }

    fn push(&self, name: &str, row: NoiseRow) {
        if let Ok(mut d) = self.data.lock() {
            if d.measurement.is_empty() {
                d.measurement = name.to_string();
                d.dim = row.scale.len();
            }
            d.rows.push(row);
        }
    }
}

/// Consecutive gate rejections after which every further rejection inflates the adapted R
/// scale by [`LOCK_GROWTH`] (the lock-out guard, [`ScaleEstimator::inflate`]): three in a row
/// happen by chance once in 10⁹ updates at a 0.999 9 gate, and only once in 8 000 epochs for
/// 5 % of isolated outliers.
pub const LOCK_STREAK: u32 = 3;

/// The factor of the lock-out guard per rejection (×100 in 7, ×1000, the default upper bound,
/// in 10).
pub const LOCK_GROWTH: f64 = 2.0;

/// Consecutive gate rejections from which each further rejected innovation is shown to the
/// adaptation censored at the gate's edge (`Decorated::observe_censored`): an isolated
/// rejection is taken for an outlier (5 % of isolated outliers give two in a row once in 400
/// epochs), a run of them for an R that is too small.
pub const CENSOR_STREAK: u32 = 2;

/// A rise of the start-up scale by less than this fraction leaves P alone (rounding, not
/// evidence).
pub const RESCALE_TOLERANCE: f64 = 1e-9;

/// The weight of evidence (Σ of the information weights (Rᵢᵢ/Sᵢᵢ)², per component, ≈ the
/// number of fixes after the first) after which the start-up estimate of the scale is made.
pub const BOOTSTRAP_WEIGHT: f64 = 8.0;

/// The start-up estimate of the R scale (see the module documentation, "The first fixes").
#[derive(Debug, Clone, Default)]
struct Bootstrap {
    /// The evidence of each component, one per accepted fix.
    samples: Vec<Vec<Evidence>>,
    /// The scale applied now, cᵢ (the upper bound at the first fix).
    current: Vec<f64>,
}

/// One fix's start-up evidence on the scale of one component: cᵢ zᵢ² (zᵢ² = νᵢ²/Sᵢᵢ, cᵢ the
/// scale applied), its information weight wᵢ = (Rᵢᵢ/Sᵢᵢ)², and their product.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Evidence {
    value: f64,
    weight: f64,
    weighted: f64,
}

impl Evidence {
    #[cfg(test)]
    fn new(value: f64, weight: f64) -> Self {
        Self { value, weight, weighted: weight * value }
    }
}

/// The outlier threshold of the start-up evidence: z² = 16 (a 4σ innovation; an honest one
/// exceeds it once in 16 000), against the scale's upper 99 % bound (see
/// `trimmed_scale_estimate`).
pub const BOOTSTRAP_TRIM: f64 = 16.0;

/// The confidence of the scale an outlier of the start-up evidence is tested against: its
/// upper 99 % bound (z = −2.3263, the standard normal 1 % quantile).
pub const TRIM_Z: f64 = -2.326_347_874_040_841;

/// The robust estimate of a scale from weighted evidence (value vⱼ, weight wⱼ), and the weight
/// it keeps; None without weight. A forward search: in increasing order, each value is tested
/// against the weighted mean t_L of those below it (ν_L = their weight) and is an outlier, with
/// every value above it, when vⱼ > [`BOOTSTRAP_TRIM`] × t_L × `upper_bound_factor_at`(ν_L,
/// [`TRIM_Z`]) — 4σ at the upper 99 % bound of the scale those below bear out. The bound is
/// infinite below ν_L ≈ 1.65, so that two fixes, however spread, trim nothing, and a lower set
/// that is small by chance trims only what is improbable even against its bound (×685 at
/// ν = 2, ×40 at 3, ×5.9 at 7, ×2.4 at 20, → 1).
///
/// With R at the upper bound, an outlier among the first fixes passes the gate and the robust
/// weights as an inlier, and its evidence (z² ≈ 400 for 20σ, against ≈ 1) would dominate a
/// plain mean; searching from below, several outliers do not mask each other (each is tested
/// against what is below it only). What passes (≈ 9.7σ at seven honest fixes, 6.2σ at twenty)
/// is the estimator's robust weights' to handle.
fn trimmed_scale_estimate(samples: &[Evidence]) -> Option<(f64, f64)> {
    // (A weight is a square, ≥ 0; one of 0 changes neither the search nor the means.)
    let mut sorted: Vec<(f64, f64)> = samples.iter().map(|e| (e.value, e.weight)).collect();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = sorted.iter().map(|(_, w)| w).sum();
    // The smallest outlier, if any.
    let (mut sum_wv, mut sum_w) = (0.0_f64, 0.0_f64);
    let mut first_outlier = f64::INFINITY;
    for (v, w) in sorted {
        // Nothing below yet: the mean is NaN and the bound infinite, and nothing is tested.
        let below = sum_wv / sum_w;
        if below > 0.0 && v > BOOTSTRAP_TRIM * below * upper_bound_factor_at(sum_w, TRIM_Z) {
            first_outlier = v;
            break;
        }
        sum_wv += w * v;
        sum_w += w;
    }
    // Only outliers that are a clear minority of evidence that is not too little are left out.
    if !(sum_w >= TRIM_MIN_WEIGHT && sum_w >= TRIM_MIN_SHARE * total) {
        first_outlier = f64::INFINITY;
    }
    // The mean of the rest, summed in the order of the evidence (what a plain mean gave,
    // to the last bit, where nothing is left out).
    let (sum_wv, sum_w) = samples
        .iter()
        .filter(|e| e.value < first_outlier)
        .fold((0.0, 0.0), |(a, b), e| (a + e.weighted, b + e.weight));
    (sum_w > 0.0).then(|| (sum_wv / sum_w, sum_w))
}

/// The least weight of start-up evidence kept when outliers are left out (four fixes).
pub const TRIM_MIN_WEIGHT: f64 = 4.0;

/// The least share of the start-up evidence's weight kept when outliers are left out: they
/// must be a clear minority (a third at most). Below either, a cluster of near-zero evidence
/// (fixes held by the receiver) would make the honest values outliers: the plain mean is the
/// safe side (an outlier only keeps the scale larger).
pub const TRIM_MIN_SHARE: f64 = 2.0 / 3.0;

/// The one-sided confidence of the start-up scale: cᵢ is the upper 90 % bound of the scale
/// given the evidence so far (z = −1.2816, the standard normal 10 % quantile).
pub const BOOTSTRAP_Z: f64 = -1.281_551_565_545;

/// ν / χ²_ν(10 %) (Wilson–Hilferty: χ²_ν(p) ≈ ν (1 − 2/(9ν) + z_p √(2/(9ν)))³), the factor from
/// an estimate of a variance with ν degrees of freedom to its upper 90 % bound; infinite below
/// ν ≈ 1 (no bound).
fn upper_bound_factor(nu: f64) -> f64 {
    upper_bound_factor_at(nu, BOOTSTRAP_Z)
}

/// ν / χ²_ν(p) for the standard normal quantile z = z_p (Wilson–Hilferty, as
/// `upper_bound_factor`), infinite where the approximation has no bound.
fn upper_bound_factor_at(nu: f64, z: f64) -> f64 {
    let base = 1.0 - 2.0 / (9.0 * nu) + z * (2.0 / (9.0 * nu)).sqrt();
    if nu > 0.0 && base > 0.0 {
        1.0 / base.powi(3)
    } else {
        f64::INFINITY
    }
}

/// Counts and running statistics of a decorated measurement.
#[derive(Debug, Clone, Default)]
struct Runtime {
    estimator: Option<ScaleEstimator>,
    /// The robust weights of the current update.
    weights: Vec<f64>,
    /// The scale applied at the current update.
    applied_scale: Vec<f64>,
    t_s: f64,
    updates: u64,
    downweighted: u64,
    rejected_components: u64,
    scale_sum: Vec<f64>,
    scale_min: Vec<f64>,
    scale_max: Vec<f64>,
    at_bound: u64,
    /// Updates after the start-up (the estimator's own), and those of them with a component
    /// at the lower and at the upper bound.
    adapted: u64,
    at_lower: u64,
    at_upper: u64,
    reject_streak: u32,
    lock_inflations: u64,
    censored: u64,
    /// The start-up estimate of the scale, while it runs (see [`Bootstrap`]).
    bootstrap: Option<Bootstrap>,
    /// Factors of a rescale of the observed covariance decided at an update, applied before
    /// the next gate.
    pending_rescale: Option<Vec<f64>>,
    /// Rescales of the observed covariance.
    rescales: u64,
    /// The start-up estimate of the scale, once made.
    bootstrap_scale: Option<Vec<f64>>,
    log: NoiseLog,
}

/// A measurement plug-in with robust weights and/or an adaptive R (see the module
/// documentation). In YAML either the flat form of an entry (`- gnss_position: {…}` with
/// `robust:`/`adaptive:` beside it) or `- decorated: { inner: { gnss_position: {…} }, … }`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Decorated {
    /// The decorated plug-in.
    pub inner: Box<dyn InsMeasurement>,
    /// Robust weights of the innovation components.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robust: Option<RobustSpec>,
    /// Adaptive R.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adaptive: Option<AdaptiveSpec>,
    #[serde(skip)]
    rt: Runtime,
}

impl Decorated {
    /// `inner` with the given decorators.
    pub fn new(
        inner: Box<dyn InsMeasurement>,
        robust: Option<RobustSpec>,
        adaptive: Option<AdaptiveSpec>,
    ) -> Self {
        Self { inner, robust, adaptive, rt: Runtime::default() }
    }

    /// The R scale of each component now (1 without `adaptive:`).
    pub fn scale(&self) -> Vec<f64> {
        match (&self.rt.estimator, &self.rt.bootstrap, self.adaptive) {
            (Some(_), Some(b), Some(_)) => b.current.clone(),
            (Some(e), _, _) => e.scale().to_vec(),
            _ => vec![1.0; self.inner.dim()],
        }
    }

    /// One accepted update of the start-up phase (see the module documentation, "The first
    /// fixes"): accumulates the evidence, moves the applied scale to the upper 90 % bound of
    /// the estimate and schedules the rescale of P by the change; once there is
    /// [`BOOTSTRAP_WEIGHT`] of evidence on every component, hands the estimate to the
    /// estimator.
    fn bootstrap_step(
        &mut self,
        residual: &DVector<f64>,
        s: DMatrixView<'_, f64>,
        r: &DMatrix<f64>,
        use_component: &[bool],
    ) {
        let Some(a) = self.adaptive else { return };
        let [lo, hi] = a.bounds();
        let Some(b) = self.rt.bootstrap.as_mut() else { return };
        let m = residual.len();
        for i in (0..m).filter(|&i| use_component[i]) {
            let s_ii = s[(i, i)];
            if !(s_ii > 0.0 && s_ii.is_finite()) {
                continue;
            }
            let w = (r[(i, i)] / s_ii).powi(2);
            // wᵢ cᵢ zᵢ² in that order of operations (the sums of the plain mean, to the last bit).
            let weighted = w * b.current[i] * residual[i] * residual[i] / s_ii;
            b.samples[i].push(Evidence {
                value: b.current[i] * residual[i] * residual[i] / s_ii,
                weight: w,
                weighted,
            });
        }
        // (t̂ᵢ, νᵢ): the estimate left after the outliers and the weight of evidence it keeps.
        let estimates: Vec<Option<(f64, f64)>> =
            b.samples.iter().map(|v| trimmed_scale_estimate(v)).collect();
        let done = estimates.iter().all(|e| e.is_some_and(|(_, nu)| nu >= BOOTSTRAP_WEIGHT));
        let next: Vec<f64> = (0..m)
            .map(|i| match estimates[i] {
                None => b.current[i],
                Some((t, _)) if done => t.clamp(lo, hi),
                Some((t, nu)) => (t.clamp(lo, hi) * upper_bound_factor(nu)).clamp(lo, hi),
            })
            .collect();
        // Only a rise is followed (a fall is the updates' to make, see the module documentation).
        let factors: Vec<f64> = next.iter().zip(&b.current).map(|(n, c)| (n / c).max(1.0)).collect();
        if factors.iter().any(|f| *f > 1.0 + RESCALE_TOLERANCE) {
            self.rt.pending_rescale = Some(factors);
        }
        b.current.clone_from(&next);
        if done {
            if let Some(e) = self.rt.estimator.as_mut() {
                e.set_scale(&next);
            }
            self.rt.bootstrap_scale = Some(next);
            self.rt.bootstrap = None;
        }
    }

    /// Shows a rejected innovation to the adaptation, censored at the gate: with the NIS
    /// d² = νᵀ S⁻¹ ν above the threshold γ of the χ² gate, ν_c = ν √(γ / d²) (the scale the
    /// gate would still accept, so one datum moves R at most as far as an accepted one could).
    /// Without it the adaptation sees only the accepted innovations — a sample truncated at the
    /// gate, biased low — and an understated R cannot grow (a GNSS std understated 10× rejects
    /// about half the fixes in no long run: the lock-out guard alone never fires).
    fn observe_censored(&mut self, detail: &Innovation<'_>) {
        if self.rt.bootstrap.is_some() {
            return;
        }
        let Gate::ChiSquare { probability, .. } = self.inner.gate() else { return };
        let Some(e) = self.rt.estimator.as_mut() else { return };
        let m = detail.residual.len();
        let d2 = detail.outcome.nis;
        let gamma = estimator_core::chi2::quantile(probability, detail.outcome.dof.max(1));
        if !(d2.is_finite() && gamma.is_finite() && d2 > gamma && gamma > 0.0) || detail.r.nrows() != m {
            return;
        }
        let nu = detail.residual * (gamma / d2).sqrt();
        let scale = e.scale().to_vec();
        let mut r0 = detail.r.clone();
        for i in 0..m {
            for j in 0..m {
                r0[(i, j)] /= (scale[i] * scale[j]).sqrt();
            }
        }
        let p_y = adaptive::predicted_covariance(detail.s, detail.r);
        e.observe(&nu, &p_y, &r0, &vec![true; m]);
        self.rt.censored += 1;
    }

    fn reset_runtime(&mut self) {
        let m = self.inner.dim();
        let log = std::mem::take(&mut self.rt.log);
        self.rt = Runtime {
            estimator: self.adaptive.map(|a| ScaleEstimator::new(a, m)),
            bootstrap: self
                .adaptive
                .filter(|a| a.start.unwrap_or_default() == StartKind::UpperBound)
                .map(|a| Bootstrap { samples: vec![Vec::new(); m], current: vec![a.bounds()[1]; m] }),
            weights: vec![1.0; m],
            applied_scale: vec![1.0; m],
            scale_sum: vec![0.0; m],
            scale_min: vec![f64::INFINITY; m],
            scale_max: vec![0.0; m],
            log,
            ..Runtime::default()
        };
    }
}

/// Two requests to rescale the observed covariance, factor by factor (either alone as it is).
fn combined_rescale(a: Option<Vec<f64>>, b: Option<Vec<f64>>) -> Option<Vec<f64>> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.iter().zip(&b).map(|(a, b)| a * b).collect()),
        (a, b) => a.or(b),
    }
}

impl Measurement<InsState> for Decorated {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn dim(&self) -> usize {
        self.inner.dim()
    }

    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        self.inner.bind(layout)?;
        self.reset_runtime();
        Ok(())
    }

    fn blocks(&self) -> &[BlockId] {
        self.inner.blocks()
    }

    fn gate(&self) -> Gate {
        self.inner.gate()
    }

    fn max_residual(&self) -> Option<f64> {
        self.inner.max_residual()
    }

    fn next_time(&self) -> Option<f64> {
        self.inner.next_time()
    }

    fn prepare(&mut self, t_s: f64, tol_s: f64, x: &InsState) -> bool {
        self.rt.t_s = t_s;
        self.inner.prepare(t_s, tol_s, x)
    }

    /// The inner linearisation with R = D R₀ D (the current adapted scale).
    fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
        self.inner.linearize(x, lin)?;
        if self.rt.estimator.is_some() {
            let s = self.scale();
            let m = lin.r.nrows().min(s.len());
            for i in 0..m {
                for j in 0..m {
                    lin.r[(i, j)] *= (s[i] * s[j]).sqrt();
                }
            }
        }
        Ok(())
    }

    fn reweights(&self) -> bool {
        true
    }

    /// The rise of the start-up scale decided at the last update (see the module
    /// documentation, "The first fixes"): P's observed covariance follows it before the gate.
    /// The inner plug-in's own factors (it may rescale P too) times the decorator's.
    fn observed_covariance_scale(&mut self) -> Option<Vec<f64>> {
        let inner = self.inner.observed_covariance_scale();
        let own = self.rt.pending_rescale.take();
        self.rt.rescales += u64::from(own.is_some());
        combined_rescale(inner, own)
    }

    /// An inner plug-in that rewrites its own R ([`Measurement::reweights`]) does so first, on
    /// the gated R; `robust:` weights its result (`adaptive:` over such a plug-in is refused
    /// by `validate`).
    fn reweight(&mut self, residual: &DVector<f64>, s: DMatrixView<'_, f64>, r: &mut DMatrix<f64>) {
        let m = residual.len();
        let scale_gated = self.scale();
        let p_y = adaptive::predicted_covariance(s, r);
        if self.inner.reweights() {
            self.inner.reweight(residual, s, r);
        }
        // R₀ from the gated R (= D R₀ D).
        let mut r0 = r.clone();
        for i in 0..m {
            for j in 0..m {
                r0[(i, j)] /= (scale_gated[i] * scale_gated[j]).sqrt();
            }
        }
        let mut weights = vec![1.0; m];
        if let Some(spec) = &self.robust {
            for (i, w) in weights.iter_mut().enumerate() {
                let v = residual[i].abs() / s[(i, i)].max(f64::MIN_POSITIVE).sqrt();
                *w = spec.weight(v);
            }
        }
        let use_component: Vec<bool> = weights.iter().map(|w| *w > 0.0).collect();
        self.rt.downweighted += u64::from(weights.iter().any(|w| *w < 1.0));
        self.rt.rejected_components += use_component.iter().filter(|u| !**u).count() as u64;
        let mut applied = scale_gated;
        if self.rt.bootstrap.is_some() {
            self.bootstrap_step(residual, s, r, &use_component);
        } else if let Some(e) = self.rt.estimator.as_mut() {
            e.observe(residual, &p_y, &r0, &use_component);
            if self.adaptive.is_some_and(|a| a.method == AdaptiveMethod::Vb) {
                // VB sets the scale of this very epoch.
                applied = e.scale().to_vec();
            }
        }
        adaptive::scaled_r_into(&r0, &applied, &weights, r);
        self.rt.weights = weights;
        self.rt.applied_scale = applied;
    }

    fn innovation(&mut self, detail: &Innovation<'_>) {
        if detail.outcome.accepted {
            self.rt.reject_streak = 0;
        } else {
            self.rt.reject_streak += 1;
            if self.rt.reject_streak >= CENSOR_STREAK {
                self.observe_censored(detail);
            }
            if self.rt.reject_streak >= LOCK_STREAK && self.rt.bootstrap.is_none() {
                if let Some(e) = self.rt.estimator.as_mut() {
                    e.inflate(LOCK_GROWTH);
                    self.rt.lock_inflations += 1;
                }
            }
        }
        self.inner.innovation(detail);
    }

    fn finish(&mut self, outcome: &UpdateOutcome) {
        let m = self.inner.dim();
        if !outcome.accepted {
            // The gate refused it: nothing was reweighted; the scale it was gated with.
            self.rt.weights = vec![1.0; m];
            self.rt.applied_scale = self.scale();
        }
        self.rt.updates += 1;
        let bounds = self.adaptive.map(|a| a.bounds());
        for i in 0..m.min(self.rt.applied_scale.len()) {
            let s = self.rt.applied_scale[i];
            self.rt.scale_sum[i] += s;
            self.rt.scale_min[i] = self.rt.scale_min[i].min(s);
            self.rt.scale_max[i] = self.rt.scale_max[i].max(s);
        }
        if let Some([lo, hi]) = bounds {
            let applied = &self.rt.applied_scale;
            self.rt.at_bound += u64::from(applied.iter().any(|s| *s <= lo || *s >= hi));
            if self.rt.bootstrap.is_none() {
                self.rt.adapted += 1;
                self.rt.at_lower += u64::from(applied.iter().any(|s| *s <= lo));
                self.rt.at_upper += u64::from(applied.iter().any(|s| *s >= hi));
            }
        }
        if self.rt.log.enabled() {
            let row = NoiseRow {
                t_s: outcome.t_s,
                accepted: outcome.accepted,
                nis: outcome.nis,
                scale: self.rt.applied_scale.clone(),
                weight: self.rt.weights.clone(),
            };
            self.rt.log.push(self.inner.name(), row);
        }
        self.rt.weights.iter_mut().for_each(|w| *w = 1.0);
        self.inner.finish(outcome);
    }

    /// `{ inner: <the inner report>, robust: { method, k0, k1, downweighted_updates,
    /// rejected_components }, adaptive: { method, bounds, final_scale, mean_scale, min_scale,
    /// max_scale, share_at_bound, updates_after_start_up, share_at_lower_bound,
    /// share_at_upper_bound, … } }` (the last two: the share of the updates after the start-up
    /// with a component at that bound).
    fn report(&self) -> Option<serde_json::Value> {
        let rt = &self.rt;
        let n = rt.updates.max(1) as f64;
        let mut out = serde_json::Map::new();
        if let Some(inner) = self.inner.report() {
            out.insert("inner".into(), inner);
        }
        if let Some(r) = &self.robust {
            out.insert(
                "robust".into(),
                serde_json::json!({
                    "method": r.method,
                    "k0": r.k0(),
                    "k1": matches!(r.method, RobustMethod::Igg3).then(|| r.k1()),
                    "downweighted_updates": rt.downweighted,
                    "rejected_components": rt.rejected_components,
                }),
            );
        }
        if let Some(a) = &self.adaptive {
            let finite =
                |v: &[f64]| v.iter().map(|x| if x.is_finite() { *x } else { 1.0 }).collect::<Vec<_>>();
            out.insert(
                "adaptive".into(),
                serde_json::json!({
                    "method": a.method,
                    "bounds": a.bounds(),
                    "updates": rt.updates,
                    "final_scale": self.scale(),
                    "mean_scale": rt.scale_sum.iter().map(|s| s / n).collect::<Vec<_>>(),
                    "min_scale": finite(&rt.scale_min),
                    "max_scale": rt.scale_max,
                    "share_at_bound": rt.at_bound as f64 / n,
                    "updates_after_start_up": rt.adapted,
                    "share_at_lower_bound": rt.at_lower as f64 / rt.adapted.max(1) as f64,
                    "share_at_upper_bound": rt.at_upper as f64 / rt.adapted.max(1) as f64,
                    "lock_inflations": rt.lock_inflations,
                    "censored_rejections": rt.censored,
                    "covariance_rescales": rt.rescales,
                    "start_scale": rt.bootstrap_scale,
                }),
            );
        }
        Some(serde_json::Value::Object(out))
    }
}

#[typetag::serde(name = "decorated")]
impl InsMeasurement for Decorated {
    fn validate(&self) -> Result<(), String> {
        self.inner.validate()?;
        if self.adaptive.is_some() && self.inner.reweights() {
            return Err(format!(
                "'{}' rewrites its own R after the gate: an `adaptive:` R over it would learn from a moving target (use `robust:`, which weights the plug-in's R, or adapt inside the plug-in)",
                self.inner.name()
            ));
        }
        if let Some(r) = &self.robust {
            r.validate()?;
        }
        if let Some(a) = &self.adaptive {
            a.validate()?;
        }
        Ok(())
    }

    fn attach(&mut self, data: &SensorData) -> Result<(), MeasurementError> {
        self.inner.attach(data)
    }

    fn attach_in(&mut self, ctx: &mut crate::AttachContext<'_>) -> Result<(), MeasurementError> {
        self.inner.attach_in(ctx)
    }

    fn extra_blocks(&self) -> Vec<ExtraBlockSpec> {
        self.inner.extra_blocks()
    }

    fn gnss_lever_arm_m(&self) -> Option<[f64; 3]> {
        self.inner.gnss_lever_arm_m()
    }

    fn gnss_fix_std(&self) -> Option<crate::FixStd> {
        self.inner.gnss_fix_std()
    }

    fn noise_log(&self) -> Option<NoiseLog> {
        self.rt.log.enabled.store(true, std::sync::atomic::Ordering::Relaxed);
        Some(self.rt.log.clone())
    }

    fn adapts_r(&self) -> bool {
        self.adaptive.is_some()
    }

    fn decorated_inner(&self) -> Option<&dyn InsMeasurement> {
        Some(self.inner.as_ref())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use adaptive::DEFAULT_BOUNDS;
    use proptest::prelude::*;

    /// `- <entry>` with both decorators, in the flat form and in the `decorated:` form.
    const DECORATORS: &str =
        "robust: { method: igg3, k0: 2.0, k1: 6.0 }, adaptive: { method: vb, forgetting: 0.95 }";

    #[derive(serde::Deserialize)]
    struct List {
        #[serde(deserialize_with = "deserialize_list")]
        measurements: Vec<Box<dyn InsMeasurement>>,
    }

    #[test]
    fn the_flat_entry_decorates_and_a_plain_entry_stays_the_plugin() {
        let text = "measurements:\n  - gnss_position: { gate_probability: 0.999 }\n    robust: { method: huber }\n  - nhc: { std_mps: [0.1, 0.1] }\n";
        let l: List = yaml_serde::from_str(text).unwrap();
        assert!(l.measurements[0].decorated_inner().is_some());
        assert_eq!(l.measurements[0].name(), "gnss_position");
        assert!(l.measurements[1].decorated_inner().is_none());
        // The serialised form round-trips (the pipeline clones plug-ins through JSON).
        let v = serde_json::to_value(&l.measurements[0]).unwrap();
        let back: Box<dyn InsMeasurement> = serde_json::from_value(v).unwrap();
        assert_eq!(back.name(), "gnss_position");
        assert!(back.decorated_inner().is_some());
    }

    #[test]
    fn a_bad_decorator_key_is_an_error_at_its_line() {
        let text = "measurements:\n  - gnss_position: { gate_probability: 0.999 }\n    robust: { method: igg3, k2: 1 }\n";
        let e = yaml_serde::from_str::<List>(text).err().unwrap();
        assert!(e.to_string().contains("k2"), "{e}");
        assert_eq!(e.location().map(|l| l.line()), Some(3), "{e}");
        let text = "measurements:\n  - gnss_position: { gate_probability: 0.999 }\n    nhc: {}\n";
        let e = yaml_serde::from_str::<List>(text).err().unwrap();
        assert!(e.to_string().contains("one measurement"), "{e}");
        // An error inside the plug-in's own value keeps its line in the message (the outer
        // location is the entry's).
        let text = "measurements:\n  - gnss_position:\n      gate_probability: 0.999\n      bogus: 1\n    robust: { method: igg3 }\n";
        let e = yaml_serde::from_str::<List>(text).err().unwrap();
        assert!(e.to_string().contains("bogus") && e.to_string().contains("line 4"), "{e}");
    }

    /// The Jacobian check of every registered plug-in, decorated: unchanged, under every
    /// decoration of [`crate::testing::DECORATIONS`] (the decorators leave H and the residual
    /// alone and scale R by the adapted scale), and through the YAML `decorated:` form.
    #[test]
    fn every_registered_plugin_keeps_its_jacobian_check_when_decorated() {
        for r in crate::registry::registered() {
            let n = crate::testing::check_decorated_plugin_yaml(r.example_yaml)
                .unwrap_or_else(|e| panic!("{}: {e}", r.name));
            assert!(n >= crate::testing::DECORATIONS.len() as u32, "{}: {n} checks", r.name);
            let yaml = format!("decorated: {{ inner: {{ {} }}, {DECORATORS} }}", r.example_yaml);
            crate::testing::check_plugin_yaml_with(&yaml, 4, 3).unwrap_or_else(|e| panic!("{}: {e}", r.name));
        }
    }

    /// A user plug-in that rewrites its own R (×4 on every update) and asks for its own
    /// rescale of P (×2): a ZUPT inside.
    #[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
    struct SelfWeighting {
        inner: crate::Zupt,
        #[serde(skip)]
        rescale_pending: bool,
    }

    impl Measurement<InsState> for SelfWeighting {
        fn name(&self) -> &str {
            "self_weighting"
        }
        fn dim(&self) -> usize {
            3
        }
        fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
            self.inner.bind(layout)
        }
        fn blocks(&self) -> &[BlockId] {
            self.inner.blocks()
        }
        fn prepare(&mut self, t_s: f64, tol_s: f64, x: &InsState) -> bool {
            self.inner.prepare(t_s, tol_s, x)
        }
        fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
            self.inner.linearize(x, lin)
        }
        fn reweights(&self) -> bool {
            true
        }
        fn reweight(&mut self, _residual: &DVector<f64>, _s: DMatrixView<'_, f64>, r: &mut DMatrix<f64>) {
            *r *= 4.0;
            self.rescale_pending = true;
        }
        fn observed_covariance_scale(&mut self) -> Option<Vec<f64>> {
            std::mem::take(&mut self.rescale_pending).then(|| vec![2.0; 3])
        }
    }

    #[typetag::serde(name = "test_self_weighting")]
    impl InsMeasurement for SelfWeighting {}

    /// `robust:` chains after a plug-in's own reweighting and rescale: with a residual inside
    /// k0 (weight 1), the applied R is the plug-in's own 4 R, and its rescale of P reaches the
    /// filter. `adaptive:` over such a plug-in is refused.
    #[test]
    fn a_plugin_that_reweights_its_own_r_is_chained_not_ignored() {
        let r = DMatrix::from_diagonal_element(3, 3, 1e-4);
        let s = DMatrix::from_diagonal_element(3, 3, 2e-4);
        let nu = DVector::from_element(3, 1e-3);
        let mut d = Decorated::new(
            Box::new(SelfWeighting::default()),
            Some(RobustSpec { method: RobustMethod::Igg3, k0: None, k1: None }),
            None,
        );
        d.reset_runtime();
        let mut applied = r.clone();
        d.reweight(&nu, s.as_view(), &mut applied);
        assert_eq!(applied, &r * 4.0);
        assert_eq!(d.observed_covariance_scale(), Some(vec![2.0; 3]));
        assert_eq!(d.observed_covariance_scale(), None);

        // An adaptive R over it would learn from an R that the plug-in rewrites after the gate:
        // refused when the entry is validated, naming both.
        let d = Decorated::new(Box::new(SelfWeighting::default()), None, Some(sage_husa(None)));
        let e = d.validate().unwrap_err();
        assert!(e.contains("self_weighting") && e.contains("adaptive"), "{e}");
    }

    #[test]
    fn rescale_requests_multiply_factor_by_factor() {
        assert_eq!(combined_rescale(Some(vec![2.0, 3.0]), Some(vec![5.0, 0.5])), Some(vec![10.0, 1.5]));
        assert_eq!(combined_rescale(Some(vec![2.0]), None), Some(vec![2.0]));
        assert_eq!(combined_rescale(None, Some(vec![3.0])), Some(vec![3.0]));
        assert_eq!(combined_rescale(None, None), None);
    }

    /// A Sage–Husa `adaptive:` with its defaults and the given start.
    fn sage_husa(start: Option<StartKind>) -> AdaptiveSpec {
        AdaptiveSpec {
            method: AdaptiveMethod::SageHusa,
            window: None,
            forgetting: None,
            bounds: None,
            sample: None,
            start,
        }
    }

    fn decorated(method: AdaptiveMethod, m: usize) -> Decorated {
        let mut d = Decorated::new(
            Box::new(crate::Zupt::default()),
            Some(RobustSpec { method: RobustMethod::Igg3, k0: None, k1: None }),
            Some(AdaptiveSpec {
                method,
                window: Some(8).filter(|_| method == AdaptiveMethod::Iae),
                forgetting: None,
                bounds: None,
                sample: None,
                start: None,
            }),
        );
        d.reset_runtime();
        assert_eq!(d.dim(), m);
        d
    }

    proptest! {
        /// Whatever the innovations, R stays symmetric positive definite and every scale in
        /// its bounds (Sage–Husa, IAE and VB, with IGG-III weights), over a long sequence.
        #[test]
        fn reweighted_r_stays_positive_definite(
            seed in 0u64..1000,
            method in prop::sample::select(vec![AdaptiveMethod::SageHusa, AdaptiveMethod::Iae, AdaptiveMethod::Vb]),
        ) {
            let mut d = decorated(method, 3);
            let mut rng = ins_models::rng::Rng::new(seed, 1);
            for k in 0..400 {
                // A random SPD R₀ (with correlations), a random SPD H P Hᵀ, a heavy-tailed ν.
                let a = DMatrix::from_fn(3, 3, |_, _| rng.normal());
                let r0 = &a * a.transpose() * 10f64.powf(3.0 * rng.uniform() - 2.0) + DMatrix::identity(3, 3) * 1e-6;
                let b = DMatrix::from_fn(3, 3, |_, _| rng.normal());
                let p_y = &b * b.transpose() * 10f64.powf(4.0 * rng.uniform() - 3.0);
                let scale = d.scale();
                let mut r = r0.clone();
                for i in 0..3 { for j in 0..3 { r[(i, j)] *= (scale[i] * scale[j]).sqrt(); } }
                let s = &p_y + &r;
                let tail = if rng.uniform() < 0.1 { 30.0 } else { 1.0 };
                let nu = DVector::from_fn(3, |_, _| tail * rng.normal() * s[(0, 0)].sqrt());
                d.reweight(&nu, s.view((0, 0), (3, 3)), &mut r);
                d.finish(&UpdateOutcome { t_s: k as f64, nis: 0.0, dof: 3, accepted: true });
                prop_assert!((&r - r.transpose()).abs().max() <= 1e-9 * r.abs().max());
                prop_assert!(r.clone().cholesky().is_some(), "R not positive definite at {}: {}", k, r);
                prop_assert!(d.scale().iter().all(|s| (DEFAULT_BOUNDS[0]..=DEFAULT_BOUNDS[1]).contains(s)));
            }
        }
    }

    /// ν/χ²_ν(10 %) by Wilson–Hilferty against the exact quantile within 1 % from ν = 8
    /// (2.29 at 8, 1.46 at 30); > 1 and falling with ν; infinite where the approximation has no
    /// bound (ν ≤ 0, or its base ≤ 0 as at ν = 0.5).
    #[test]
    fn upper_bound_factor_is_nu_over_the_lower_10_percent_chi2_quantile() {
        let mut last = f64::INFINITY;
        for nu in [2usize, 4, 8, 16, 30, 100] {
            let f = upper_bound_factor(nu as f64);
            let exact = nu as f64 / estimator_core::chi2::quantile(0.10, nu);
            let tol = if nu >= 8 { 0.01 } else { 0.15 };
            assert!((f / exact - 1.0).abs() < tol, "ν {nu}: {f} vs {exact}");
            assert!(f > 1.0 && f < last, "ν {nu}: {f} after {last}");
            last = f;
        }
        assert!((upper_bound_factor(8.0) - 2.2899).abs() < 1e-3, "{}", upper_bound_factor(8.0));
        for nu in [0.5, 0.0, -1.0] {
            assert_eq!(upper_bound_factor(nu), f64::INFINITY, "ν {nu}");
        }
    }

    /// The scale a decorated measurement applies: the start-up scale (the upper bound) until the
    /// start-up ends, then the estimator's; 1 without `adaptive:`.
    #[test]
    fn the_scale_is_the_start_up_one_then_the_estimators() {
        let mut d = decorated(AdaptiveMethod::SageHusa, 3);
        assert_eq!(d.scale(), vec![DEFAULT_BOUNDS[1]; 3], "the start-up begins at the upper bound");
        d.rt.bootstrap = None;
        if let Some(e) = d.rt.estimator.as_mut() {
            e.set_scale(&[3.0, 4.0, 5.0]);
        }
        assert_eq!(d.scale(), vec![3.0, 4.0, 5.0]);
        let mut plain = Decorated::new(Box::new(crate::Zupt::default()), None, None);
        plain.reset_runtime();
        assert_eq!(plain.scale(), vec![1.0; 3]);
    }

    /// One accepted update of a 3-component decorated measurement with a perfect prediction
    /// (S = R = the scale applied, R₀ = I) and ν² = `nu2` on every component: its evidence is
    /// `nu2` with weight 1.
    fn start_up_step(d: &mut Decorated, nu2: f64) {
        let mut r = DMatrix::from_diagonal(&DVector::from_vec(d.scale()));
        let s = r.clone();
        d.reweight(&DVector::from_element(3, nu2.sqrt()), s.view((0, 0), (3, 3)), &mut r);
        d.finish(&UpdateOutcome { t_s: 0.0, nis: 0.0, dof: 3, accepted: true });
    }

    /// The start-up on fixes whose innovations say the scale is 4 (ν² = 4 r₀ with a perfect
    /// prediction, so every fix weighs 1): the applied scale is the upper 90 % bound of the
    /// evidence, 4 × `upper_bound_factor(k)` clamped to the upper bound, falling fix by fix with no rescale
    /// of P (a fall is the updates' to make); after `BOOTSTRAP_WEIGHT` fixes it is 4 and the
    /// estimator takes over from it. A fix that raises the estimate schedules a rescale.
    #[test]
    fn the_start_up_follows_the_evidence_and_hands_over_its_estimate() {
        let mut d = Decorated::new(Box::new(crate::Zupt::default()), None, Some(sage_husa(None)));
        d.reset_runtime();
        let step = start_up_step;
        for k in 1..=8usize {
            step(&mut d, 4.0);
            let expected =
                if k < 8 { (4.0 * upper_bound_factor(k as f64)).min(DEFAULT_BOUNDS[1]) } else { 4.0 };
            for c in d.scale() {
                assert!((c - expected).abs() < 1e-9 * expected, "fix {k}: {c} vs {expected}");
            }
            assert!(d.rt.pending_rescale.is_none(), "fix {k}: a fall rescales nothing");
            assert_eq!(d.rt.bootstrap.is_none(), k == 8, "fix {k}");
        }
        assert_eq!(d.rt.bootstrap_scale, Some(vec![4.0; 3]));
        assert_eq!(d.report().unwrap()["adaptive"]["start_scale"], serde_json::json!([4.0, 4.0, 4.0]));
        // Another decorated measurement, three fixes at scale 4, then one at 400: a rise.
        let mut d2 = Decorated::new(Box::new(crate::Zupt::default()), None, d.adaptive);
        d2.reset_runtime();
        for _ in 0..3 {
            step(&mut d2, 4.0);
        }
        let before = d2.scale()[0];
        step(&mut d2, 400.0);
        assert!(d2.scale()[0] > before, "{} after {before}", d2.scale()[0]);
        let f = d2.rt.pending_rescale.clone().expect("a rise is followed");
        assert!(f.iter().all(|f| *f > 1.0), "{f:?}");
        assert_eq!(d2.observed_covariance_scale(), Some(f));
        assert!(d2.observed_covariance_scale().is_none(), "taken once");
        // A component whose S is not positive and finite brings no evidence.
        let mut d3 = Decorated::new(Box::new(crate::Zupt::default()), None, d.adaptive);
        d3.reset_runtime();
        let mut r = DMatrix::from_diagonal(&DVector::from_vec(d3.scale()));
        // S₀₀ = R₀₀ (the start-up scale, the upper bound): weight 1, evidence 1 × ν²/S × scale = 4.
        let s = DMatrix::from_diagonal(&DVector::from_vec(vec![DEFAULT_BOUNDS[1], 0.0, f64::INFINITY]));
        d3.reweight(&DVector::from_element(3, 2.0), s.view((0, 0), (3, 3)), &mut r);
        let b = d3.rt.bootstrap.as_ref().expect("still starting up");
        assert_eq!(b.samples, vec![vec![Evidence::new(4.0, 1.0)], vec![], vec![]]);
    }

    /// The robust start-up estimate, by hand: a forward search, each value against
    /// `BOOTSTRAP_TRIM` × the mean of those below × `upper_bound_factor_at`(their weight, `TRIM_Z`).
    #[test]
    fn the_start_up_estimate_leaves_out_what_is_improbable_against_the_values_below() {
        let est = |v: &[(f64, f64)]| {
            trimmed_scale_estimate(&v.iter().map(|(v, w)| Evidence::new(*v, *w)).collect::<Vec<_>>())
        };
        let honest = [0.2, 0.5, 0.9, 1.1, 1.5, 2.0, 0.7, 0.4];
        let mean = honest.iter().sum::<f64>() / 8.0;
        let with = |extra: &[(f64, f64)]| {
            let mut v: Vec<(f64, f64)> = honest.iter().map(|x| (*x, 1.0)).collect();
            v.extend_from_slice(extra);
            est(&v).unwrap()
        };
        // Two outliers of 20σ do not mask each other: both out (the cut above the eight is
        // 16 × 0.9125 × 5.01 = 73).
        let cut = BOOTSTRAP_TRIM * mean * upper_bound_factor_at(8.0, TRIM_Z);
        assert!((cut - 73.1).abs() < 0.1, "{cut}");
        assert_eq!(with(&[(400.0, 1.0), (400.0, 1.0)]), (mean, 8.0));
        // At the cut: a value just below stays, one just above goes, with all above it.
        let kept = with(&[(0.999 * cut, 1.0)]);
        assert!((kept.0 - (8.0 * mean + 0.999 * cut) / 9.0).abs() < 1e-12 && kept.1 == 9.0, "{kept:?}");
        assert_eq!(with(&[(1.001 * cut, 1.0), (2000.0, 1.0)]), (mean, 8.0));
        // An honest 3σ (z² = 9) stays, and so does what is not improbable against it and those
        // below; the search stops at the first outlier.
        let (t, w) = with(&[(9.0, 1.0), (60.0, 1.0), (1e4, 1.0)]);
        assert!((t - (8.0 * mean + 69.0) / 10.0).abs() < 1e-12 && w == 10.0, "{t} {w}");
        // The weights count in the means and the degrees of freedom; a weight of 0 not at all.
        let (t, w) = est(&[(1.0, 3.0), (2.0, 1.0), (1e9, 0.0)]).unwrap();
        assert!((t - 1.25).abs() < 1e-12 && w == 4.0, "{t} {w}");
        // Weight 4 below: ×16.09; 1.0 × 16 × 16.09 = 257 lets 250 in and keeps 260 out.
        let four = |v: f64| est(&[(1.0, 4.0), (v, 1.0)]).unwrap();
        assert_eq!(four(250.0), ((4.0 + 250.0) / 5.0, 5.0));
        assert_eq!(four(260.0), (1.0, 4.0));
        // Two fixes trim nothing, however spread (one value below has no upper bound), and three
        // only what is beyond ×685 × 16 of the two below.
        assert_eq!(est(&[(0.001, 1.0), (500.0, 1.0)]), Some((250.0005, 2.0)));
        let three = est(&[(0.001, 1.0), (0.002, 1.0), (3.0, 1.0), (5.0, 1.0)]).unwrap();
        assert_eq!(three.1, 4.0, "{three:?}");
        // Outliers are left out only from at least TRIM_MIN_WEIGHT (4) of evidence kept and a
        // kept share of at least TRIM_MIN_SHARE (2/3): two below or four of seven keep all.
        assert_eq!(est(&[(1.0, 1.0), (1.0, 1.0), (1e5, 1.0)]), Some(((2.0 + 1e5) / 3.0, 3.0)));
        assert_eq!(est(&[(1.0, 2.0), (1.0, 2.0), (1e5, 1.0)]), Some((1.0, 4.0)));
        let seven = [(1.0, 1.0), (1.0, 1.0), (1.0, 1.0), (1.0, 1.0), (1e5, 1.0), (1e5, 1.0), (1e5, 1.0)];
        assert_eq!(est(&seven).unwrap().1, 7.0);
        assert_eq!(est(&seven[1..]).unwrap().1, 6.0, "three of six: not a clear minority");
        assert_eq!(est(&[(1.0, 4.0), (1e5, 2.0)]), Some((1.0, 4.0)), "a third: left out");
        // Three near-zero values (a receiver holding its fix, as on Kingston's first fixes) do
        // not make the honest values above them outliers: 0.03 is improbable against them
        // (16 × 10⁻⁵ × 40 = 0.0064), but three are less than TRIM_MIN_WEIGHT to keep.
        let held = [1e-5, 1e-5, 1e-5, 0.03, 0.05, 0.2, 0.08, 0.12, 0.04];
        let v: Vec<(f64, f64)> = held.iter().map(|x| (*x, 1.0)).collect();
        let (t, w) = est(&v).unwrap();
        assert!(w == 9.0 && (t - held.iter().sum::<f64>() / 9.0).abs() < 1e-15, "{t} {w}");
        assert!(BOOTSTRAP_TRIM * 1e-5 * upper_bound_factor_at(3.0, TRIM_Z) < 0.03);
        // Zeros below test nothing (no positive scale to test against).
        let zeros = [(0.0, 1.0), (0.0, 1.0), (0.0, 1.0), (0.0, 1.0), (6.0, 1.0)];
        assert_eq!(est(&zeros), Some((1.2, 5.0)));
        // A value exactly at the cut stays (the mean of eight 1s is exactly 1).
        let at = BOOTSTRAP_TRIM * 1.0 * upper_bound_factor_at(8.0, TRIM_Z);
        let mut v = vec![(1.0, 1.0); 8];
        v.push((at, 1.0));
        assert_eq!(est(&v).unwrap().1, 9.0);
        v[8].0 = at * (1.0 + 1e-15);
        assert_eq!(est(&v), Some((1.0, 8.0)));
        // No weight, no estimate.
        assert_eq!(est(&[]), None);
        assert_eq!(est(&[(1.0, 0.0)]), None);
    }

    /// The start-up on two outlier fixes (ν² = 1600 r₀, 20σ at the scale 4) and then fixes at the
    /// scale 4: the outliers are left out once the honest fixes outnumber them enough, and the
    /// hand-over after eight honest fixes is at 4 exactly (a plain mean: (2 × 1600 + 8 × 4)/10 =
    /// 323). While the outliers are in, the applied scale stays at the upper bound.
    #[test]
    fn outliers_among_the_first_fixes_do_not_reach_the_start_up_estimate() {
        let mut d = Decorated::new(Box::new(crate::Zupt::default()), None, Some(sage_husa(None)));
        d.reset_runtime();
        let step = start_up_step;
        step(&mut d, 1600.0);
        step(&mut d, 1600.0);
        assert_eq!(d.scale(), vec![DEFAULT_BOUNDS[1]; 3]);
        for k in 1..=8 {
            assert!(d.rt.bootstrap.is_some(), "honest fix {k}: still starting up");
            step(&mut d, 4.0);
        }
        assert!(d.rt.bootstrap.is_none());
        assert_eq!(d.rt.bootstrap_scale, Some(vec![4.0; 3]));
        assert_eq!(d.scale(), vec![4.0; 3]);
    }

    /// Nothing is recorded until the noise log is asked for; then every finished update adds a
    /// row with its scale and weights, under the measurement's name and dimension.
    #[test]
    fn the_noise_log_records_once_asked() {
        let mut d = decorated(AdaptiveMethod::SageHusa, 3);
        let outcome = |t_s: f64| UpdateOutcome { t_s, nis: 2.5, dof: 3, accepted: false };
        d.finish(&outcome(1.0));
        let log = d.noise_log().expect("a decorated measurement has a log");
        assert!(log.snapshot().rows.is_empty(), "nothing before the log was asked for");
        d.finish(&outcome(2.0));
        d.finish(&outcome(3.0));
        let data = log.snapshot();
        assert_eq!((data.measurement.as_str(), data.dim, data.rows.len()), ("zupt", 3, 2));
        let row = &data.rows[1];
        assert_eq!((row.t_s, row.accepted, row.nis), (3.0, false, 2.5));
        assert_eq!(row.scale, vec![DEFAULT_BOUNDS[1]; 3]);
        assert_eq!(row.weight, vec![1.0; 3]);
        // A fresh log is off and records what it is given.
        let fresh = NoiseLog::default();
        assert!(!fresh.enabled());
        fresh.push("nhc", row.clone());
        assert_eq!(fresh.snapshot().rows.len(), 1);
        assert_eq!((fresh.snapshot().measurement.as_str(), fresh.snapshot().dim), ("nhc", 3));
    }

    /// Rejected innovations: the first of a run is ignored; from the second
    /// (`CENSOR_STREAK`) each is shown to the estimator scaled to the gate's edge,
    /// ν_c = ν √(γ/d²) with R₀ = R / scale and H P Hᵀ = S − R, exactly as a reference
    /// estimator fed those values by hand; from the third (`LOCK_STREAK`) the scale is also
    /// inflated by `LOCK_GROWTH`. An accepted update ends the run; a rejection whose NIS is
    /// not above γ, or a measurement without a χ² gate, shows nothing.
    #[test]
    fn a_run_of_rejections_is_shown_censored_at_the_gate_then_inflates() {
        let spec = sage_husa(Some(StartKind::Nominal));
        let mut gated = crate::Zupt::default();
        gated.gate_probability = Some(0.999);
        let mut d = Decorated::new(Box::new(gated), None, Some(spec));
        d.reset_runtime();
        let r = DMatrix::identity(3, 3) * 0.01;
        let s = DMatrix::identity(3, 3) * 0.03;
        let nu = DVector::from_vec(vec![0.5, -0.4, 0.6]);
        let h = DMatrix::zeros(3, 3);
        let d2 = (nu.transpose() * &s.clone().try_inverse().unwrap() * &nu)[0];
        let gamma = estimator_core::chi2::quantile(0.999, 3);
        assert!(d2 > gamma, "{d2} vs {gamma}");
        let reject = |d: &mut Decorated, nis: f64, accepted: bool| {
            let detail = Innovation {
                outcome: UpdateOutcome { t_s: 0.0, nis, dof: 3, accepted },
                residual: &nu,
                s: s.view((0, 0), (3, 3)),
                h: &h,
                r: &r,
                columns: &[0, 1, 2],
            };
            d.innovation(&detail);
        };
        let mut reference = ScaleEstimator::new(spec, 3);
        let censored = &nu * (gamma / d2).sqrt();
        let p_y = &s - &r;
        reject(&mut d, d2, false);
        assert_eq!((d.rt.censored, d.scale()), (0, vec![1.0; 3]), "an isolated rejection shows nothing");
        reject(&mut d, d2, false);
        reference.observe(&censored, &p_y, &r, &[true; 3]);
        assert_eq!(d.rt.censored, 1);
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(a, b)| (a - b).abs() < 1e-12 * b.abs());
        assert!(close(&d.scale(), reference.scale()), "{:?} vs {:?}", d.scale(), reference.scale());
        assert!(d.scale().iter().all(|s| *s > 1.0), "{:?}", d.scale());
        reject(&mut d, d2, false);
        let r_now =
            DMatrix::from_fn(3, 3, |i, j| r[(i, j)] * (reference.scale()[i] * reference.scale()[j]).sqrt());
        let _ = r_now; // the test feeds the same R; the decorator divides it by its scale
        let scale_before = reference.scale().to_vec();
        let r0 = DMatrix::from_fn(3, 3, |i, j| r[(i, j)] / (scale_before[i] * scale_before[j]).sqrt());
        reference.observe(&censored, &p_y, &r0, &[true; 3]);
        reference.inflate(LOCK_GROWTH);
        assert_eq!((d.rt.censored, d.rt.lock_inflations), (2, 1));
        assert!(close(&d.scale(), reference.scale()), "{:?} vs {:?}", d.scale(), reference.scale());
        // An accepted update ends the run; then a rejection at or below γ shows nothing.
        reject(&mut d, 1.0, true);
        reject(&mut d, gamma, false);
        reject(&mut d, gamma, false);
        assert_eq!(d.rt.censored, 2);
        // No χ² gate: nothing to censor at.
        let mut ungated = Decorated::new(Box::new(crate::Zupt::default()), None, Some(spec));
        ungated.reset_runtime();
        reject(&mut ungated, d2, false);
        reject(&mut ungated, d2, false);
        assert_eq!((ungated.rt.censored, ungated.scale()), (0, vec![1.0; 3]));
    }

    /// `linearize` of a decorated NHC at a random synthetic state: the residual and H of the
    /// plug-in, and R = D R₀ D (D = diag √sᵢ, every entry R₀ᵢⱼ √(sᵢ sⱼ)) with the scales the
    /// estimator holds; undecorated scales (no `adaptive:`) leave R₀.
    #[test]
    fn linearize_scales_r_by_the_adapted_scales() {
        let spec = sage_husa(Some(StartKind::Nominal));
        let mut rng = ins_models::rng::Rng::new(5, 0x7e57);
        let case = crate::synthetic::SyntheticCase::random(&mut rng);
        let data = crate::testing::synthetic_sensor_data(&case);
        for adaptive in [Some(spec), None] {
            let mut d = Decorated::new(Box::new(crate::Nhc::default()), None, adaptive);
            let mut ctx =
                crate::AttachContext::new(&data, ".", crate::TimeBase { start_s: 0.0, end_s: Some(5.0) });
            d.attach_in(&mut ctx).unwrap();
            let (layout, mut x) = case.state(&d).unwrap();
            d.bind(&layout).unwrap();
            let scale = [4.0, 9.0];
            if let Some(e) = d.rt.estimator.as_mut() {
                e.set_scale(&scale);
            }
            let k: usize = d.blocks().iter().map(|b| layout.block(*b).dim).sum();
            let fired = (0..50).map(|i| f64::from(i) * 0.1).find(|&t| {
                x.t_s = t;
                x.imu_raw = case.imu_at(t);
                d.prepare(t, 1e-3, &x)
            });
            assert!(fired.is_some(), "NHC never fired");
            let (mut outer, mut inner) = (Linearization::new(2, k), Linearization::new(2, k));
            d.linearize(&x, &mut outer).unwrap();
            d.inner.linearize(&x, &mut inner).unwrap();
            assert_eq!((&outer.residual, &outer.h), (&inner.residual, &inner.h));
            for i in 0..2 {
                for j in 0..2 {
                    let f = if adaptive.is_some() { (scale[i] * scale[j]).sqrt() } else { 1.0 };
                    let expected = inner.r[(i, j)] * f;
                    assert!((outer.r[(i, j)] - expected).abs() <= 1e-15 * expected.abs(), "R[{i},{j}]");
                }
            }
            assert!(inner.r[(0, 0)] > 0.0 && inner.r[(1, 1)] > 0.0);
        }
    }

    /// The noise log handed out before a run keeps recording after the runtime is reset (the
    /// pipeline asks for it once; a reset must not drop the handle's target).
    #[test]
    fn the_noise_log_survives_a_reset() {
        let mut d = decorated(AdaptiveMethod::Vb, 3);
        let log = d.noise_log().unwrap();
        d.reset_runtime();
        d.finish(&UpdateOutcome { t_s: 1.0, nis: 1.0, dof: 3, accepted: false });
        assert_eq!(log.snapshot().rows.len(), 1);
    }

    /// The report of a decorated measurement against its own noise log over a few updates: an
    /// inlier; one with a component between k0 and k1 (down-weighted) and one beyond k1
    /// (rejected); a rejected update; the scale statistics (final, mean, min, max, share at a
    /// bound) equal those of the logged rows, and the counters count.
    #[test]
    fn the_report_matches_the_logged_updates() {
        let spec = AdaptiveSpec {
            method: AdaptiveMethod::SageHusa,
            window: None,
            forgetting: Some(0.5),
            bounds: Some([0.5, 2.0]),
            sample: None,
            start: Some(StartKind::Nominal),
        };
        let robust = RobustSpec { method: RobustMethod::Igg3, k0: None, k1: None };
        let mut d = Decorated::new(Box::new(crate::Zupt::default()), Some(robust), Some(spec));
        d.reset_runtime();
        let log = d.noise_log().unwrap();
        let s = DMatrix::identity(3, 3) * 2.0;
        let update = |d: &mut Decorated, z: [f64; 3], t_s: f64| {
            let c = d.scale();
            let mut r = DMatrix::from_fn(3, 3, |i, j| if i == j { c[i] } else { 0.0 });
            let nu = DVector::from_iterator(3, z.iter().map(|z| z * 2f64.sqrt()));
            d.reweight(&nu, s.view((0, 0), (3, 3)), &mut r);
            d.finish(&UpdateOutcome { t_s, nis: 1.0, dof: 3, accepted: true });
        };
        update(&mut d, [0.5, -0.3, 0.2], 1.0);
        update(&mut d, [4.0, 10.0, 0.1], 2.0);
        update(&mut d, [3.0, 0.4, -0.5], 3.0);
        d.finish(&UpdateOutcome { t_s: 4.0, nis: 30.0, dof: 3, accepted: false });
        let rows = log.snapshot().rows;
        assert_eq!(rows.len(), 4);
        assert_eq!(rows[1].weight[1], 0.0, "beyond k1: rejected");
        assert!(rows[1].weight[0] > 0.0 && rows[1].weight[0] < 1.0, "{:?}", rows[1].weight);
        assert_eq!(rows[3].weight, vec![1.0; 3], "a rejected update reweights nothing");
        let rep = d.report().unwrap();
        let (rb, ad) = (&rep["robust"], &rep["adaptive"]);
        assert_eq!(
            (rb["downweighted_updates"].as_u64(), rb["rejected_components"].as_u64()),
            (Some(2), Some(1))
        );
        assert_eq!((rb["k0"].as_f64(), rb["k1"].as_f64()), (Some(2.0), Some(6.0)));
        assert_eq!(ad["updates"].as_u64(), Some(4));
        let col =
            |k: &str| -> Vec<f64> { ad[k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect() };
        for i in 0..3 {
            let v: Vec<f64> = rows.iter().map(|r| r.scale[i]).collect();
            let mean = v.iter().sum::<f64>() / 4.0;
            let (lo, hi) =
                (v.iter().copied().fold(f64::INFINITY, f64::min), v.iter().copied().fold(0.0, f64::max));
            assert!((col("mean_scale")[i] - mean).abs() < 1e-12, "mean {i}");
            assert_eq!((col("min_scale")[i], col("max_scale")[i]), (lo, hi), "component {i}");
            assert_eq!(col("final_scale")[i], d.scale()[i]);
        }
        let at_bound = rows.iter().filter(|r| r.scale.iter().any(|s| *s <= 0.5 || *s >= 2.0)).count();
        assert!(at_bound > 0, "the test should reach a bound: {rows:?}");
        assert!((ad["share_at_bound"].as_f64().unwrap() - at_bound as f64 / 4.0).abs() < 1e-12);
        assert_eq!(ad["bounds"], serde_json::json!([0.5, 2.0]));
        // The nominal start has no start-up: every update is the estimator's.
        assert_eq!(ad["updates_after_start_up"].as_u64(), Some(4));
        for (key, at) in [("share_at_lower_bound", 0.5), ("share_at_upper_bound", 2.0)] {
            let n = rows.iter().filter(|r| r.scale.contains(&at)).count();
            assert!((ad[key].as_f64().unwrap() - n as f64 / 4.0).abs() < 1e-12, "{key}: {n} of {rows:?}");
        }
        assert!(ad["share_at_upper_bound"].as_f64().unwrap() > 0.0, "{rows:?}");
    }

    /// The start-up's updates (applied at or near the upper bound on purpose) are not counted
    /// as the estimator's time at a bound.
    #[test]
    fn the_start_up_is_not_counted_at_the_bound() {
        let mut d = decorated(AdaptiveMethod::SageHusa, 3);
        let c = d.scale();
        assert_eq!(c, vec![DEFAULT_BOUNDS[1]; 3]);
        let mut r = DMatrix::from_diagonal(&DVector::from_vec(c));
        let s = &r * 1.01;
        d.reweight(&DVector::from_element(3, 0.1), s.as_view(), &mut r);
        d.finish(&UpdateOutcome { t_s: 1.0, nis: 1.0, dof: 3, accepted: true });
        let rep = d.report().unwrap();
        assert_eq!(rep["adaptive"]["share_at_bound"].as_f64(), Some(1.0), "{rep}");
        assert_eq!(rep["adaptive"]["updates_after_start_up"].as_u64(), Some(0), "{rep}");
        assert_eq!(rep["adaptive"]["share_at_upper_bound"].as_f64(), Some(0.0), "{rep}");
    }

    /// What a decorated plug-in does not decide itself comes from its inner plug-in: validation
    /// (then its own keys), data attachment, extra state blocks, the GNSS lever arm; `adapts_r`
    /// is its own.
    #[test]
    fn a_decorated_plugin_delegates_to_its_inner() {
        let plugin = |yaml: &str| crate::testing::plugin_from_yaml(yaml).unwrap();
        let gnss = "gnss_position: { lever_arm_m: [0.5, 0.0, -1.2], correlated_error: { horizontal_std_m: 1.0, vertical_std_m: 2.0, corr_time_s: 60.0 } }";
        let adaptive = AdaptiveSpec {
            method: AdaptiveMethod::Iae,
            window: None,
            forgetting: None,
            bounds: None,
            sample: None,
            start: None,
        };
        let d = Decorated::new(plugin(gnss), None, Some(adaptive));
        assert_eq!(d.validate(), Ok(()));
        assert_eq!(d.gnss_lever_arm_m(), Some([0.5, 0.0, -1.2]));
        assert_eq!(d.gnss_fix_std(), Some(crate::FixStd::Scaled(1.0)));
        let scaled = Decorated::new(plugin("gnss_position: { std_scale: 3.0 }"), None, Some(adaptive));
        assert_eq!(scaled.gnss_fix_std(), Some(crate::FixStd::Scaled(3.0)));
        assert_eq!(Decorated::new(plugin("zupt: {}"), None, Some(adaptive)).gnss_fix_std(), None);
        let names = |v: Vec<ExtraBlockSpec>| v.into_iter().map(|b| b.name).collect::<Vec<_>>();
        assert_eq!(names(d.extra_blocks()), names(plugin(gnss).extra_blocks()));
        assert!(!d.extra_blocks().is_empty());
        assert!(d.adapts_r());
        let plain = Decorated::new(
            plugin("zupt: {}"),
            Some(RobustSpec { method: RobustMethod::Huber, k0: None, k1: None }),
            None,
        );
        assert!(!plain.adapts_r());
        assert_eq!(plain.gnss_lever_arm_m(), None);
        // Validation: the inner's, then each decorator's.
        let mut bad_inner = crate::Zupt::default();
        bad_inner.gate_probability = Some(1.5);
        assert!(Decorated::new(Box::new(bad_inner), None, None).validate().is_err());
        let bad_robust = RobustSpec { method: RobustMethod::Igg3, k0: Some(-1.0), k1: None };
        assert!(Decorated::new(plugin("zupt: {}"), Some(bad_robust), None).validate().is_err());
        let bad_adaptive = AdaptiveSpec { bounds: Some([2.0, 1.0]), ..adaptive };
        assert!(Decorated::new(plugin("zupt: {}"), None, Some(bad_adaptive)).validate().is_err());
        // Attachment: an odometer without speed data fails decorated as it fails alone.
        let data = SensorData::default();
        let mut odo = Decorated::new(plugin("odometer: {}"), None, Some(adaptive));
        let alone = plugin("odometer: {}").attach(&data).unwrap_err().to_string();
        assert_eq!(odo.attach(&data).unwrap_err().to_string(), alone);
        assert!(Decorated::new(plugin("zupt: {}"), None, None).attach(&data).is_ok());
    }

    /// The filter-facing side of a decorated GNSS position: its gate, residual bound and next
    /// epoch are the plug-in's (after attaching to synthetic fixes), it asks to reweight, and a
    /// rescale of P handed to the filter is counted in the report.
    #[test]
    fn the_filter_sees_the_inner_gate_bound_and_epochs() {
        let yaml = "gnss_position: { gate_probability: 0.999, max_residual_m: 25.0 }";
        let inner = crate::testing::plugin_from_yaml(yaml).unwrap();
        let mut d = Decorated::new(crate::testing::plugin_from_yaml(yaml).unwrap(), None, None);
        assert_eq!(d.gate(), inner.gate());
        assert!(matches!(d.gate(), Gate::ChiSquare { probability, .. } if probability == 0.999));
        assert_eq!(d.max_residual(), Some(25.0));
        assert!(d.reweights());
        let mut rng = ins_models::rng::Rng::new(3, 0x7e57);
        let case = crate::synthetic::SyntheticCase::random(&mut rng);
        let data = crate::testing::synthetic_sensor_data(&case);
        let mut alone = crate::testing::plugin_from_yaml(yaml).unwrap();
        let time = crate::TimeBase { start_s: 0.0, end_s: Some(5.0) };
        alone.attach_in(&mut crate::AttachContext::new(&data, ".", time)).unwrap();
        d.attach_in(&mut crate::AttachContext::new(&data, ".", time)).unwrap();
        // The fixes are at 0, 1, 2, … s: past three of them the next is at 3 s.
        let (_, x) = case.state(alone.as_ref()).unwrap();
        for t in [0.0, 1.0, 2.0] {
            assert!(alone.prepare(t, 1e-3, &x) && d.prepare(t, 1e-3, &x));
        }
        assert_eq!(alone.next_time(), Some(3.0));
        assert_eq!(d.next_time(), Some(3.0));
        // A pending rescale is handed over once and counted.
        d.rt.pending_rescale = Some(vec![2.0; 3]);
        assert_eq!(d.observed_covariance_scale(), Some(vec![2.0; 3]));
        d.rt.pending_rescale = Some(vec![3.0; 3]);
        assert!(d.observed_covariance_scale().is_some());
        assert_eq!(d.rt.rescales, 2);
    }

    /// `reweight` shows the estimator the nominal R₀ = R / √(sᵢ sⱼ), not the scaled R it was
    /// gated with: with the scale at 4 the estimator moves exactly as a reference one fed R₀.
    #[test]
    fn reweight_shows_the_estimator_the_nominal_r() {
        let spec = sage_husa(Some(StartKind::Nominal));
        let mut d = Decorated::new(Box::new(crate::Zupt::default()), None, Some(spec));
        d.reset_runtime();
        let scale = [4.0, 4.0, 4.0];
        if let Some(e) = d.rt.estimator.as_mut() {
            e.set_scale(&scale);
        }
        let r0 = DMatrix::from_row_slice(3, 3, &[0.02, 0.005, 0.0, 0.005, 0.03, 0.0, 0.0, 0.0, 0.01]);
        let mut r = &r0 * 4.0;
        let p_y = DMatrix::identity(3, 3) * 0.01;
        let s = &p_y + &r;
        let nu = DVector::from_vec(vec![0.35, -0.2, 0.25]);
        let mut reference = ScaleEstimator::new(spec, 3);
        reference.set_scale(&scale);
        reference.observe(&nu, &p_y, &r0, &[true; 3]);
        d.reweight(&nu, s.view((0, 0), (3, 3)), &mut r);
        let got = d.scale();
        for (g, e) in got.iter().zip(reference.scale()) {
            assert!((g - e).abs() < 1e-12 * e, "{got:?} vs {:?}", reference.scale());
        }
        assert!(got.iter().all(|g| (g - 4.0).abs() > 1e-6), "the scale moved: {got:?}");
        // Sage–Husa changes the scale for the next epoch: this one is updated with the R it
        // was gated with (VB alone applies its new scale at once).
        assert!((&r - &r0 * 4.0).abs().max() < 1e-15, "{r}");
    }
}

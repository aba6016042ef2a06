//! Adaptive measurement noise (the `adaptive:` key of a measurement entry): a bounded scale
//! sᵢ of each diagonal entry of the measurement's own R₀, applied as R = D R₀ D with
//! D = diag(√sᵢ) (so that R₀'s correlations are kept and R stays symmetric positive definite
//! whatever the estimate: every sᵢ is clamped into `bounds` ⊂ (0, ∞)).
//!
//! Every estimator is fed with innovations the χ² gate accepted (reject first, then adapt),
//! never with a component a robust weight rejected, and, from the second of consecutive
//! rejections on, with the rejected innovation censored at the gate's edge
//! (`Decorated::observe_censored`: otherwise the sample is truncated by the gate and an
//! understated R cannot grow). With the innovation ν, the
//! predicted covariance of the measured quantity P_y = H P⁻ Hᵀ = S − R and the nominal
//! variance r₀ᵢ = (R₀)ᵢᵢ, one epoch gives the unbiased sample of the scale
//! qᵢ = (νᵢ² − (P_y)ᵢᵢ) / r₀ᵢ (E\[ννᵀ\] = H P⁻ Hᵀ + R for a consistent filter).
//!
//! `sample: residual` ([`SampleKind::Residual`]) takes the residual-based sample instead
//! (Mohamed & Schwarz 1999, residual-based adaptive estimation; Akhlaghi, Zhou & Huang 2017):
//! with the gain K = P⁻Hᵀ S⁻¹ and S = P_y + R (R the one this update applies), the post-fit
//! residual is r⁺ = z − h(x̂⁺) ≈ ν − H K ν = (I − P_y S⁻¹) ν = R S⁻¹ ν, and
//! H P⁺ Hᵀ = P_y − P_y S⁻¹ P_y = R − R S⁻¹ R (P_y = S − R). For a consistent filter
//! E\[r⁺r⁺ᵀ\] = R S⁻¹ E\[ννᵀ\] S⁻¹ R = R S⁻¹ R, hence the unbiased sample
//! R̂ = r⁺r⁺ᵀ + H P⁺ Hᵀ and qᵢ = ((r⁺ᵢ)² + (H P⁺ Hᵀ)ᵢᵢ) / r₀ᵢ, which is ≥ 0 by construction
//! (a square plus the diagonal of a PSD matrix), so the lower clamp never has to turn a negative
//! sample into a bias. It is a fixed-point iteration, not an independent measurement of R: for
//! a scalar with the true variance t and the applied r, E\[R̂\]/r = 1 + r (t − r)/(P_y + r)², so
//! it converges fast when P_y ≲ r and slowly when P_y ≫ r (the start, an outage's end).

use nalgebra::{DMatrix, DMatrixView, DVector};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// The estimator of the R scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdaptiveMethod {
    /// Innovation-based adaptive estimation, Mohamed & Schwarz (1999) eq. 30–31 with the
    /// windowed innovation covariance Ĉ_ν = (1/N) Σⱼ νⱼνⱼᵀ and R̂ = Ĉ_ν − H P⁻ Hᵀ: here
    /// sᵢ = clamp((f s₀ᵢ + Σⱼ wᵢ,ⱼ qᵢ,ⱼ) / (f + Σⱼ wᵢ,ⱼ)) over the last N = `window` accepted
    /// epochs, w the information weight of each innovation sample (`information_weight`; 1 for
    /// the residual sample) taken at sᵢ itself (the fixed point, `window_scale`: weights taken at
    /// the scale applied drove IAE to the lower bound after an overstated R, whose P⁻ biases the
    /// samples low), and s₀ᵢ the scale the window restarted from (1 at the start, the
    /// start-up's estimate at its hand-over, the lock-out guard's inflated scale), which fills
    /// the window up to f = max(0, `PRIOR_SAMPLES` − Σ w) of information
    /// (`ins_models::adaptive_q::filled_window_mean`, the Q side's formula), used from the first
    /// sample after a restart. Without the fill, the first estimate after a restart was the
    /// mean of a quarter window (15 samples, spread ≈ ±0.5 of the scale): on the simulator,
    /// seed 9, it fell from the hand-over's 1.23 to the lower bound 0.01 in one update, the gate
    /// then took some fixes at an R 100× too small, and the run diverged to 11 km (caught by the
    /// integrity check; the one seed of 24 that diverged, at ×1 and at ×0.1). With the fill,
    /// waiting for that quarter window only held the scale of a lock-out inflation for 15
    /// epochs: through a 60 s multipath episode (GNSS noise 10× its std), 98.4 % inside 3σ
    /// over 12 seeds against 99.5 % without the wait.
    Iae,
    /// Sage–Husa (1969) with the fading factor b: R̂ₖ = (1 − dₖ) R̂ₖ₋₁ + dₖ (νₖνₖᵀ − H P⁻ Hᵀ),
    /// dₖ = (1 − b)/(1 − bᵏ⁺¹); here sᵢ,ₖ = clamp((1 − dₖ) sᵢ,ₖ₋₁ + dₖ qᵢ,ₖ) — the clamp is what
    /// keeps R positive definite (the unbounded recursion goes indefinite), b = `forgetting` —
    /// with dₖ = wₖ / Wₖ, Wₖ = b Wₖ₋₁ + wₖ, w the information weight of the innovation sample
    /// (`information_weight`; 1 for the residual sample, where this is the classical dₖ).
    SageHusa,
    /// Variational Bayes, Särkkä & Nummenmaa (2009) (VB-AKF), one inverse-gamma IG(αᵢ, βᵢ)
    /// per scale: prediction αᵢ ← ρ αᵢ, βᵢ ← ρ βᵢ (ρ = `forgetting`, eq. 20), then the fixed
    /// point of this epoch (eq. 26–29) iterated [`VB_ITERATIONS`] times in measurement space:
    /// R = D R₀ D with sᵢ = βᵢ/αᵢ, S = P_y + R, posterior residual e = R S⁻¹ ν, posterior
    /// H P⁺ Hᵀ = P_y − P_y S⁻¹ P_y, αᵢ = αᵢ⁻ + ½, βᵢ = βᵢ⁻ + ½ (eᵢ² + (H P⁺ Hᵀ)ᵢᵢ)/r₀ᵢ. The
    /// update of this epoch uses the R of the fixed point.
    Vb,
}

/// Which one-epoch sample of the scale IAE and Sage–Husa average (see the module
/// documentation); VB always uses the residual-based statistic (it is its own E-step).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleKind {
    /// qᵢ = (νᵢ² − (H P⁻ Hᵀ)ᵢᵢ)/r₀ᵢ (the default).
    #[default]
    Innovation,
    /// qᵢ = ((r⁺ᵢ)² + (H P⁺ Hᵀ)ᵢᵢ)/r₀ᵢ with r⁺ = R S⁻¹ ν.
    Residual,
}

/// Where the scale starts (see the `decorators` module documentation, "The first fixes").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartKind {
    /// At the upper bound, falling to the upper 90 % bound of the evidence until
    /// `BOOTSTRAP_WEIGHT` of it, then the estimator (the default).
    #[default]
    UpperBound,
    /// At the nominal scale 1, the estimator from the first fix (before stop 24).
    Nominal,
}

/// The weight of the prior scale in samples: Sage–Husa's recursion starts at k = 10
/// (d = (1 − b)/(1 − b¹¹) ≈ 0.10 for b = 0.98, instead of d₀ = 1), and IAE's prior fills its
/// window up to 10 samples of information; the same prior as the adaptive Q's.
pub use ins_models::adaptive_q::PRIOR_SAMPLES;
use ins_models::adaptive_q::{filled_window_mean, prior_weight};

/// Fixed-point iterations of the VB update per epoch (Särkkä & Nummenmaa use 2–5).
pub const VB_ITERATIONS: usize = 5;

/// Default IAE window (accepted epochs).
pub const DEFAULT_WINDOW: usize = 60;

/// Default fading / forgetting factor of Sage–Husa and VB (a memory of ≈ 1/(1 − b) = 50
/// epochs).
pub const DEFAULT_FORGETTING: f64 = 0.98;

/// Default bounds of the scale: [0.01, 1000] × nominal, a std stated up to 10× too large or
/// ≈ 32× too small.
///
/// PSINS bounds its Sage–Husa R and Q to 0.01–100. The upper bound is wider here because an
/// estimate whose truth sits at a bound is biased towards the inside, and the two sides do not
/// fail alike:
/// - At the lower bound (a std overstated 10×), R comes out a little large: a conservative σ.
/// - At the upper bound (a std understated 10×, the true scale 100, a receiver's std in
///   multipath), R comes out too small: an overconfident σ.
///
/// Measured on the simulator (`adaptive_r_recovers_a_10x_understated_gnss_std`, 8-seed means,
/// std ×0.1), the share inside 3σ with the upper bound 100 → 1000:
/// - Sage–Husa 98.86 → 99.28 % (the true-std filter: 99.32 %);
/// - IAE 98.90 → 99.10 % (with IAE's prior fill; 99.11 % with the bound alone).
///
/// The RMSE stays within 0.3 % of the true-std run, and ×10 is unchanged (99.61 %, 99.65 %).
pub const DEFAULT_BOUNDS: [f64; 2] = [0.01, 1000.0];

/// The `adaptive:` configuration of a measurement entry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveSpec {
    /// The estimator.
    pub method: AdaptiveMethod,
    /// IAE: the number of accepted epochs averaged (default [`DEFAULT_WINDOW`]).
    #[serde(default)]
    pub window: Option<usize>,
    /// Sage–Husa and VB: the fading factor in (0, 1) (default [`DEFAULT_FORGETTING`]).
    #[serde(default)]
    pub forgetting: Option<f64>,
    /// Lower and upper bound of the scale of each R entry (default [`DEFAULT_BOUNDS`]).
    #[serde(default)]
    pub bounds: Option<[f64; 2]>,
    /// IAE and Sage–Husa: the one-epoch sample averaged (default
    /// [`SampleKind::Innovation`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sample: Option<SampleKind>,
    /// Where the scale starts (default [`StartKind::UpperBound`], or [`StartKind::Nominal`]
    /// when `imu_model.adaptive_q` adapts Q).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<StartKind>,
}

impl AdaptiveSpec {
    /// The bounds with their default.
    pub fn bounds(&self) -> [f64; 2] {
        self.bounds.unwrap_or(DEFAULT_BOUNDS)
    }

    /// Checks the keys (the message names the key).
    pub fn validate(&self) -> Result<(), String> {
        let [lo, hi] = self.bounds();
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= 1.0 && hi >= 1.0) {
            return Err(format!("adaptive.bounds must be [lo, hi] with 0 < lo ≤ 1 ≤ hi, got [{lo}, {hi}]"));
        }
        match self.method {
            AdaptiveMethod::Iae => {
                if self.forgetting.is_some() {
                    return Err("adaptive.forgetting is not used by method iae (it has a window)".into());
                }
                if let Some(w) = self.window {
                    if w < 2 {
                        return Err(format!("adaptive.window must be ≥ 2, got {w}"));
                    }
                }
            }
            AdaptiveMethod::SageHusa | AdaptiveMethod::Vb => {
                if self.method == AdaptiveMethod::Vb && self.sample.is_some() {
                    return Err(
                        "adaptive.sample is not used by method vb (its statistic is the residual-based one)"
                            .into(),
                    );
                }
                if self.window.is_some() {
                    return Err("adaptive.window is used by method iae only (use forgetting)".into());
                }
                if let Some(b) = self.forgetting {
                    if !(b > 0.0 && b < 1.0) {
                        return Err(format!("adaptive.forgetting must be in (0, 1), got {b}"));
                    }
                }
            }
        }
        Ok(())
    }
}

/// The running estimate of the R scale of one measurement (one scale per component).
#[derive(Debug, Clone)]
pub struct ScaleEstimator {
    spec: AdaptiveSpec,
    scale: Vec<f64>,
    /// IAE: the last (sample qⱼ, predicted variance ratio ρⱼ = (H P⁻ Hᵀ)ᵢᵢ / r₀ᵢ) pairs of
    /// each component (ρⱼ = 0 for the residual sample, whose weight is 1).
    window: Vec<VecDeque<(f64, f64)>>,
    /// IAE: the scale the window restarted from (1, or the one `set_scale`/`inflate` gave),
    /// which fills it up to `PRIOR_SAMPLES` of information.
    prior: Vec<f64>,
    /// Sage–Husa: the faded sum of the information weights, W (the prior's included).
    faded_weight: Vec<f64>,
    /// VB: the inverse-gamma parameters.
    alpha: Vec<f64>,
    beta: Vec<f64>,
}

impl ScaleEstimator {
    /// An estimator for a measurement of dimension `m`, every scale at 1.
    pub fn new(spec: AdaptiveSpec, m: usize) -> Self {
        Self {
            spec,
            scale: vec![1.0; m],
            window: vec![VecDeque::new(); m],
            prior: vec![1.0; m],
            faded_weight: vec![prior_weight(spec.forgetting.unwrap_or(DEFAULT_FORGETTING)); m],
            // A weak prior at the nominal R (one pseudo-observation).
            alpha: vec![1.0; m],
            beta: vec![1.0; m],
        }
    }

    /// The scales applied to R₀'s diagonal now.
    pub fn scale(&self) -> &[f64] {
        &self.scale
    }

    /// Sets every scale (clamped into the bounds), as if the estimator had converged there:
    /// VB's β = s α (its mean), IAE's window restarts, Sage–Husa's weight is kept.
    pub fn set_scale(&mut self, scale: &[f64]) {
        for (i, s) in scale.iter().enumerate().take(self.scale.len()) {
            self.restart_at(i, *s);
        }
    }

    /// Component `i` restarts at the scale `s` (clamped): VB's β = s α, IAE's window empty with
    /// `s` as its prior; Sage–Husa's weight is kept.
    fn restart_at(&mut self, i: usize, s: f64) {
        self.scale[i] = self.clamp(s);
        self.beta[i] = self.scale[i] * self.alpha[i];
        self.prior[i] = self.scale[i];
        self.window[i].clear();
    }

    fn clamp(&self, s: f64) -> f64 {
        let [lo, hi] = self.spec.bounds();
        if s.is_nan() {
            return 1.0;
        }
        s.clamp(lo, hi)
    }

    /// The lock-out guard: multiplies every scale by `factor` (bounded), after a run of
    /// consecutive gate rejections (an R understated so much that the gate refuses every datum
    /// would otherwise never be corrected: rejected data never feed [`observe`](Self::observe)).
    /// The IAE window restarts (its old samples are what made R too small).
    pub fn inflate(&mut self, factor: f64) {
        for i in 0..self.scale.len() {
            self.restart_at(i, self.scale[i] * factor);
        }
    }

    /// Learns from one accepted epoch. `nu`: the innovation; `p_y`: H P⁻ Hᵀ; `r0`: the nominal
    /// R₀ (not scaled); `use_component[i]`: false for a component a robust weight rejected.
    /// IAE and Sage–Husa change the scale for the next epoch; VB sets the scale of this one.
    pub fn observe(
        &mut self,
        nu: &DVector<f64>,
        p_y: &DMatrix<f64>,
        r0: &DMatrix<f64>,
        use_component: &[bool],
    ) {
        let m = self.scale.len();
        let post = match self.spec.sample.unwrap_or_default() {
            SampleKind::Innovation => None,
            SampleKind::Residual => residual_statistics(nu, p_y, r0, &self.scale),
        };
        let sample = |i: usize| match &post {
            Some((e, p_post)) => (e[i] * e[i] + p_post[(i, i)].max(0.0)) / r0[(i, i)],
            None => (nu[i] * nu[i] - p_y[(i, i)]) / r0[(i, i)],
        };
        // The information weight of the sample (see `information_weight`); the residual sample
        // is a fixed-point step, which does not move where it carries no information.
        let weight = |i: usize, s: f64| match &post {
            Some(_) => 1.0,
            None => information_weight(p_y[(i, i)], s * r0[(i, i)]),
        };
        match self.spec.method {
            AdaptiveMethod::Iae => {
                let n = self.spec.window.unwrap_or(DEFAULT_WINDOW);
                for i in (0..m).filter(|&i| use_component[i]) {
                    let q = sample(i);
                    // ρ = 0 gives the residual sample its weight 1 at every scale.
                    let rho = if post.is_some() { 0.0 } else { p_y[(i, i)].max(0.0) / r0[(i, i)] };
                    let w = &mut self.window[i];
                    w.push_back((q, rho));
                    if w.len() > n {
                        w.pop_front();
                    }
                    // From the first sample on (the prior fill keeps an early estimate near
                    // the scale the window restarted from).
                    let [lo, hi] = self.spec.bounds();
                    self.scale[i] = window_scale(w, self.prior[i], lo, hi);
                }
            }
            AdaptiveMethod::SageHusa => {
                let b = self.spec.forgetting.unwrap_or(DEFAULT_FORGETTING);
                for i in (0..m).filter(|&i| use_component[i]) {
                    let q = sample(i);
                    let wq = weight(i, self.scale[i]);
                    // W ← b W + w, d = w / W: the faded weighted mean of the samples, the
                    // nominal scale 1 worth PRIOR_SAMPLES samples of weight 1 (with w ≡ 1,
                    // dₖ = (1 − b)/(1 − bᵏ⁺¹) with k counted from PRIOR_SAMPLES).
                    let big_w = b * self.faded_weight[i] + wq;
                    self.faded_weight[i] = big_w;
                    if big_w > 0.0 {
                        let d = wq / big_w;
                        self.scale[i] = self.clamp((1.0 - d) * self.scale[i] + d * q);
                    }
                }
            }
            AdaptiveMethod::Vb => self.vb_update(nu, p_y, r0, use_component),
        }
    }

    /// The VB-AKF update of this epoch (see [`AdaptiveMethod::Vb`]).
    fn vb_update(
        &mut self,
        nu: &DVector<f64>,
        p_y: &DMatrix<f64>,
        r0: &DMatrix<f64>,
        use_component: &[bool],
    ) {
        let rho = self.spec.forgetting.unwrap_or(DEFAULT_FORGETTING);
        let m = self.scale.len();
        let alpha_prior: Vec<f64> = self.alpha.iter().map(|a| rho * a).collect();
        let beta_prior: Vec<f64> = self.beta.iter().map(|b| rho * b).collect();
        let mut alpha = alpha_prior.clone();
        let mut beta = beta_prior.clone();
        for i in 0..m {
            if use_component[i] {
                alpha[i] += 0.5;
            }
        }
        let mut s = self.scale.clone();
        for _ in 0..VB_ITERATIONS {
            let Some((e, p_post)) = residual_statistics(nu, p_y, r0, &s) else { return };
            for i in 0..m {
                if !use_component[i] {
                    continue;
                }
                beta[i] = beta_prior[i] + 0.5 * (e[i] * e[i] + p_post[(i, i)].max(0.0)) / r0[(i, i)];
                s[i] = self.clamp(beta[i] / alpha[i]);
                beta[i] = s[i] * alpha[i];
            }
        }
        self.alpha = alpha;
        self.beta = beta;
        self.scale = s;
    }
}

/// IAE's estimate from its window: the scale s in [lo, hi] at which the window's samples, each
/// weighed by its information at s itself, w(ρⱼ, s) = (s / (ρⱼ + s))² (`information_weight` with
/// p_y = ρⱼ r₀, r = s r₀), and the prior scale s₀ filling the window up to `PRIOR_SAMPLES`, average
/// to s:
///
///   s = (f(s) s₀ + Σⱼ w(ρⱼ, s) qⱼ) / (f(s) + Σⱼ w(ρⱼ, s)),   f(s) = max(0, `PRIOR_SAMPLES` − Σⱼ w(ρⱼ, s)),
///
/// the score equation of the scale's likelihood over the window (ν ~ N(0, p_y + s r₀): the score
/// Σⱼ (νⱼ² − p_yⱼ − s r₀) r₀ / (p_yⱼ + s r₀)² = 0 is Σⱼ w(ρⱼ, s) (qⱼ − s) = 0) with the prior's
/// pseudo-samples, found by bisection on log s (`ins_models::adaptive_q::filled_window_mean`
/// evaluates it at a given s). With every ρⱼ ≪ s (a prediction better than a datum) the weights
/// are 1 and this is the window's weighted mean; it differs where P⁻ is large against the scale
/// the data bear out. There, weights taken at the scale applied *now* are wrong: after R was
/// overstated (the start-up's scale, a lock-out inflation), P is overstated as well, so the
/// samples qⱼ = (νⱼ² − ρⱼ r₀)/r₀ are biased low by the excess of ρⱼ, and weighed at the large
/// scale (w ≈ 1) they drove the mean to the lower bound in a few updates. The gate then refused
/// the fixes at an R 100× too small (simulator seed 10, 5 % of fixes 10σ off, two of them among
/// the first: 8.3 m horizontal RMSE, the run trusted). Weighed at the scale they imply, the
/// samples whose ρⱼ dwarfs it count for little, and the estimate falls as fast as P does.
fn window_scale(window: &VecDeque<(f64, f64)>, prior: f64, lo: f64, hi: f64) -> f64 {
    // h(s) = estimate(s) − s, positive at lo and negative at hi unless the root is at a bound.
    let estimate = |s: f64| {
        let (sum_wq, sum_w) = window.iter().fold((0.0, 0.0), |(a, b), (q, rho)| {
            let w = information_weight(*rho, s);
            (a + w * q, b + w)
        });
        filled_window_mean(prior, sum_wq, sum_w)
    };
    let (at_lo, at_hi) = (estimate(lo), estimate(hi));
    // (A NaN sample makes both NaN.)
    if at_lo == at_hi || at_lo.is_nan() {
        // Weights that do not depend on s (every ρⱼ = 0, or no information at all): the
        // weighted mean itself; the prior for a NaN sample.
        return if at_lo.is_nan() { prior.clamp(lo, hi) } else { at_lo.clamp(lo, hi) };
    }
    if at_lo <= lo {
        return lo;
    }
    if at_hi >= hi {
        return hi;
    }
    let h = |s: f64| estimate(s) - s;
    let (mut a, mut b) = (lo.ln(), hi.ln());
    for _ in 0..WINDOW_BISECTIONS {
        let mid = 0.5 * (a + b);
        if h(mid.exp()) > 0.0 {
            a = mid;
        } else {
            b = mid;
        }
    }
    (0.5 * (a + b)).exp()
}

/// Bisections of IAE's fixed point on log s (`window_scale`): [0.01, 1000] to a relative 10⁻¹².
const WINDOW_BISECTIONS: usize = 48;

/// The information weight of the innovation sample q = (ν² − p_y)/r₀ of a component with the
/// predicted variance `p_y` = (H P⁻ Hᵀ)ᵢᵢ and the variance `r` = sᵢ r₀ᵢ applied now:
/// w = (r / (p_y + r))² ∈ (0, 1].
///
/// For ν ~ N(0, p_y + t r₀) the sample is unbiased for the true scale t, with the variance
/// Var q = 2 (p_y + t r₀)² / r₀², so its precision relative to a sample with a perfect prediction
/// (p_y = 0) is (t r₀ / (p_y + t r₀))², evaluated at the current estimate s ≈ t. The precision-
/// weighted mean Σ wⱼ qⱼ / Σ wⱼ is the Fisher-scoring step of the maximum-likelihood scale
/// (score Σ (ν² − p_y − s r₀) r₀ / (p_y + s r₀)² = 0) and stays unbiased (w does not depend on
/// ν). It matters where p_y ≫ r: at the first fix, whose P⁻ is the initial one (p_y/r₀ ~ 10⁴:
/// w ~ 10⁻⁸, where an unweighted sample of standard deviation ~ 10⁴ moved the scale to a bound),
/// and after an outage.
fn information_weight(p_y: f64, r: f64) -> f64 {
    let (p_y, r) = (p_y.max(0.0), r.max(f64::MIN_POSITIVE));
    let w = r / (p_y + r);
    if w.is_finite() {
        w * w
    } else {
        0.0
    }
}

/// The post-fit residual r⁺ = R S⁻¹ ν and H P⁺ Hᵀ = P_y − P_y S⁻¹ P_y of an update with
/// R = D R₀ D (D = diag(√`scale`ᵢ)) and S = P_y + R (see the module documentation); None when
/// S is singular.
fn residual_statistics(
    nu: &DVector<f64>,
    p_y: &DMatrix<f64>,
    r0: &DMatrix<f64>,
    scale: &[f64],
) -> Option<(DVector<f64>, DMatrix<f64>)> {
    let m = nu.len();
    let mut r = DMatrix::zeros(m, m);
    scaled_r_into(r0, scale, &[], &mut r);
    let s_inv = (p_y + &r).try_inverse()?;
    let e = &r * (&s_inv * nu);
    let p_post = p_y - p_y * &s_inv * p_y;
    Some((e, p_post))
}

/// R = W D R₀ D W with D = diag(√sᵢ) and W = diag(1/√wᵢ) (robust weights, none when `weights`
/// is empty): every entry (i, j) of R₀ multiplied by √(sᵢ sⱼ / (wᵢ wⱼ)), which keeps R₀'s
/// symmetry and positive definiteness (a congruence by a positive diagonal matrix).
pub fn scaled_r_into(r0: &DMatrix<f64>, scale: &[f64], weights: &[f64], r: &mut DMatrix<f64>) {
    let m = r0.nrows();
    let f = |i: usize| {
        let w = weights.get(i).copied().unwrap_or(1.0).max(super::robust::MIN_WEIGHT);
        (scale[i] / w).sqrt()
    };
    for i in 0..m {
        for j in 0..m {
            r[(i, j)] = r0[(i, j)] * f(i) * f(j);
        }
    }
}

/// P_y = S − R (the predicted covariance of the measured quantity, H P⁻ Hᵀ), symmetrised.
pub fn predicted_covariance(s: DMatrixView<'_, f64>, r: &DMatrix<f64>) -> DMatrix<f64> {
    let d = s - r;
    (&d + d.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(method: AdaptiveMethod) -> AdaptiveSpec {
        AdaptiveSpec { method, window: None, forgetting: None, bounds: None, sample: None, start: None }
    }

    /// Feeds N(0, true_var) innovations with P_y = 0 and R₀ = 1: every estimator converges to
    /// the true variance ratio.
    fn converges(method: AdaptiveMethod, true_var: f64) -> f64 {
        converges_with(spec(method), true_var)
    }

    fn converges_with(spec: AdaptiveSpec, true_var: f64) -> f64 {
        let method = spec.method;
        let mut e = ScaleEstimator::new(spec, 1);
        let mut rng = ins_models::rng::Rng::new(7, 0);
        let p_y = DMatrix::zeros(1, 1);
        let r0 = DMatrix::identity(1, 1);
        let mut acc = 0.0;
        for k in 0..4000 {
            let nu = DVector::from_element(1, true_var.sqrt() * rng.normal());
            e.observe(&nu, &p_y, &r0, &[true]);
            assert!(
                (DEFAULT_BOUNDS[0]..=DEFAULT_BOUNDS[1]).contains(&e.scale()[0]),
                "{method:?}: scale {} out of bounds",
                e.scale()[0]
            );
            if k >= 2000 {
                acc += e.scale()[0];
            }
        }
        acc / 2000.0
    }

    #[test]
    fn every_estimator_finds_the_variance_ratio() {
        for method in [AdaptiveMethod::Iae, AdaptiveMethod::SageHusa, AdaptiveMethod::Vb] {
            for v in [0.04, 1.0, 25.0] {
                let s = converges(method, v);
                assert!((s / v - 1.0).abs() < 0.15, "{method:?}: scale {s} for a variance ratio {v}");
            }
        }
    }

    /// The residual-based sample with P_y = 0.1 R₀ (a filter whose prediction is better than a
    /// datum, as between GNSS fixes): IAE and Sage–Husa find the variance ratio from far below
    /// and far above (it is a fixed-point iteration: far slower when P_y ≫ R, see the module
    /// documentation).
    #[test]
    fn the_residual_sample_finds_the_variance_ratio() {
        for method in [AdaptiveMethod::Iae, AdaptiveMethod::SageHusa] {
            for v in [0.25_f64, 1.0, 25.0] {
                let mut e = ScaleEstimator::new(
                    AdaptiveSpec { sample: Some(SampleKind::Residual), ..spec(method) },
                    1,
                );
                let mut rng = ins_models::rng::Rng::new(7, 0);
                let r0 = DMatrix::identity(1, 1);
                let p_y = DMatrix::from_element(1, 1, 0.1);
                let mut acc = 0.0;
                for k in 0..4000 {
                    // ν ~ N(0, P_y + true R).
                    let nu = DVector::from_element(1, (0.1 + v).sqrt() * rng.normal());
                    e.observe(&nu, &p_y, &r0, &[true]);
                    if k >= 2000 {
                        acc += e.scale()[0];
                    }
                }
                let s = acc / 2000.0;
                assert!((s / v - 1.0).abs() < 0.15, "{method:?}: scale {s} for a variance ratio {v}");
            }
        }
        let (e, p_post) = residual_statistics(
            &DVector::from_element(1, 3.0),
            &DMatrix::from_element(1, 1, 4.0),
            &DMatrix::identity(1, 1),
            &[1.0],
        )
        .unwrap();
        // r⁺ = R S⁻¹ ν = 3/5, H P⁺ Hᵀ = 4 − 16/5 = 4/5 (= R − R S⁻¹ R = 1 − 1/5).
        assert!((e[0] - 0.6).abs() < 1e-12 && (p_post[(0, 0)] - 0.8).abs() < 1e-12);
    }

    #[test]
    fn the_scale_stays_inside_the_bounds() {
        for method in [AdaptiveMethod::Iae, AdaptiveMethod::SageHusa, AdaptiveMethod::Vb] {
            let hi = converges(method, 1e6);
            assert!(hi > 0.9 * DEFAULT_BOUNDS[1], "{method:?}: {hi}");
            let lo = converges(method, 1e-6);
            assert!(lo < 0.011, "{method:?}: {lo}");
        }
    }

    #[test]
    fn validation_names_the_key() {
        let mut s = spec(AdaptiveMethod::Iae);
        s.forgetting = Some(0.9);
        assert!(s.validate().unwrap_err().contains("adaptive.forgetting"));
        let mut s = spec(AdaptiveMethod::Vb);
        s.bounds = Some([2.0, 100.0]);
        assert!(s.validate().unwrap_err().contains("adaptive.bounds"));
        // The forgetting factor's edges: 0 < b < 1.
        for (b, ok) in [(0.0, false), (1e-9, true), (0.98, true), (1.0, false), (-0.5, false)] {
            for method in [AdaptiveMethod::SageHusa, AdaptiveMethod::Vb] {
                let mut s = spec(method);
                s.forgetting = Some(b);
                let r = s.validate();
                assert_eq!(r.is_ok(), ok, "{method:?}, forgetting {b}: {r:?}");
                if !ok {
                    assert!(r.unwrap_err().contains("adaptive.forgetting"));
                }
            }
        }
        let mut s = spec(AdaptiveMethod::Vb);
        s.sample = Some(SampleKind::Residual);
        assert!(s.validate().unwrap_err().contains("adaptive.sample"));
        // The bounds' edges: lo > 0, lo ≤ 1 ≤ hi.
        for (bounds, ok) in
            [([0.0, 100.0], false), ([1e-9, 100.0], true), ([1.0, 1.0], true), ([1.0, 0.99], false)]
        {
            let mut s = spec(AdaptiveMethod::SageHusa);
            s.bounds = Some(bounds);
            assert_eq!(s.validate().is_ok(), ok, "{bounds:?}");
        }
        // IAE's window: at least 2.
        for (window, ok) in [(0, false), (1, false), (2, true), (60, true)] {
            let mut s = spec(AdaptiveMethod::Iae);
            s.window = Some(window);
            let r = s.validate();
            assert_eq!(r.is_ok(), ok, "window {window}: {r:?}");
            if !ok {
                assert!(r.unwrap_err().contains("adaptive.window"));
            }
        }
    }

    /// A 1-component innovation ν = ±√(p_y + s r₀), exactly the predicted standard deviation
    /// at the scale s: its innovation sample (ν² − p_y)/r₀ and its residual statistic
    /// ((r⁺)² + H P⁺ Hᵀ)/r₀ (r⁺ = R S⁻¹ ν, S = p_y + s r₀) both equal s, so s is a fixed point of
    /// every estimator.
    fn fixed_point_innovation(p_y: f64, r0: f64, s: f64) -> DVector<f64> {
        DVector::from_element(1, (p_y + s * r0).sqrt())
    }

    /// Every estimator at every sample kind keeps a scale fed its own fixed point, also with
    /// P_y ≠ 0 and R₀ ≠ 1 (which the convergence tests, at P_y = 0 and R₀ = 1, do not see), and
    /// after `set_scale` and `inflate` moved it: both must leave the estimator's whole state
    /// (VB's β = s α, IAE's window) at the new scale.
    #[test]
    fn a_scale_at_its_fixed_point_stays_there_after_set_scale_and_inflate() {
        let (p_y, r0) = (0.7_f64, 2.5_f64);
        let (py, r0m) = (DMatrix::from_element(1, 1, p_y), DMatrix::from_element(1, 1, r0));
        let cases = [
            spec(AdaptiveMethod::Iae),
            spec(AdaptiveMethod::SageHusa),
            spec(AdaptiveMethod::Vb),
            AdaptiveSpec { sample: Some(SampleKind::Residual), ..spec(AdaptiveMethod::Iae) },
            AdaptiveSpec { sample: Some(SampleKind::Residual), ..spec(AdaptiveMethod::SageHusa) },
        ];
        for sp in cases {
            let mut e = ScaleEstimator::new(sp, 1);
            // Some history first, so that VB's α is no longer 1 (β = s α and β = s/α differ).
            let mut rng = ins_models::rng::Rng::new(3, 0);
            for _ in 0..20 {
                let nu = DVector::from_element(1, (p_y + 1.3 * r0).sqrt() * rng.normal());
                e.observe(&nu, &py, &r0m, &[true]);
            }
            e.set_scale(&[4.0]);
            assert_eq!(e.scale(), &[4.0]);
            for _ in 0..10 {
                e.observe(&fixed_point_innovation(p_y, r0, 4.0), &py, &r0m, &[true]);
                assert!(
                    (e.scale()[0] / 4.0 - 1.0).abs() < 1e-9,
                    "{sp:?}: {} after set_scale(4)",
                    e.scale()[0]
                );
            }
            e.inflate(2.5);
            assert!((e.scale()[0] - 10.0).abs() < 1e-9, "{sp:?}: inflate(2.5) gave {}", e.scale()[0]);
            for _ in 0..10 {
                e.observe(&fixed_point_innovation(p_y, r0, 10.0), &py, &r0m, &[true]);
                assert!((e.scale()[0] / 10.0 - 1.0).abs() < 1e-9, "{sp:?}: {} after inflate", e.scale()[0]);
            }
            // Both stay inside the bounds.
            e.inflate(1e6);
            assert_eq!(e.scale(), &[DEFAULT_BOUNDS[1]]);
            e.set_scale(&[1e-9]);
            assert_eq!(e.scale(), &[0.01]);
        }
    }

    /// One Sage–Husa step by hand: from the nominal scale 1 with b = 0.98, the prior weight
    /// W₀ = (1 − 0.98¹⁰)/0.02 and one innovation sample of information weight
    /// w = (r/(p_y + r))² = (2/(2 + 2))² = 0.25 (p_y = 2, r = s r₀ = 2): W = b W₀ + w,
    /// d = w/W, s = (1 − d) + d q with q = (ν² − p_y)/r₀ = (11 − 2)/2 = 4.5.
    #[test]
    fn one_sage_husa_step_has_its_known_answer() {
        let mut e = ScaleEstimator::new(spec(AdaptiveMethod::SageHusa), 1);
        let w0 = (1.0 - 0.98_f64.powi(10)) / 0.02;
        let d = 0.25 / (0.98 * w0 + 0.25);
        let expected = (1.0 - d) + d * 4.5;
        e.observe(
            &DVector::from_element(1, 11.0_f64.sqrt()),
            &DMatrix::from_element(1, 1, 2.0),
            &DMatrix::from_element(1, 1, 2.0),
            &[true],
        );
        assert!((e.scale()[0] - expected).abs() < 1e-12, "{} against {expected}", e.scale()[0]);
        // A component a robust weight rejected is not learnt from.
        let before = e.scale()[0];
        e.observe(
            &DVector::from_element(1, 30.0),
            &DMatrix::from_element(1, 1, 2.0),
            &DMatrix::from_element(1, 1, 2.0),
            &[false],
        );
        assert_eq!(e.scale()[0], before);
    }

    /// IAE averages exactly the last `window` samples with its prior: with P_y = 0 (every
    /// information weight is 1) and R₀ = 1, the scale the window restarted from, s₀, fills it up
    /// to PRIOR_SAMPLES (10) of information, (f s₀ + Σ q)/(f + n), f = max(0, 10 − n), from the
    /// first sample on.
    #[test]
    fn iae_averages_exactly_its_window() {
        let mut e = ScaleEstimator::new(AdaptiveSpec { window: Some(4), ..spec(AdaptiveMethod::Iae) }, 1);
        let (py, r0) = (DMatrix::zeros(1, 1), DMatrix::identity(1, 1));
        let obs = |e: &mut ScaleEstimator, q: f64| {
            e.observe(&DVector::from_element(1, q.sqrt()), &py, &r0, &[true])
        };
        // (9 · 1 + 3)/10, (8 · 1 + 6)/10, (7 · 1 + 9)/10.
        for expected in [1.2, 1.4, 1.6] {
            obs(&mut e, 3.0);
            assert!((e.scale()[0] - expected).abs() < 1e-12, "{} against {expected}", e.scale()[0]);
        }
        // Restarted at 2: samples 1, 1, 1, 1, 5 leave 1, 1, 1, 5 in a window of 4,
        // (6 · 2 + 8)/10 = 2 (a window of 3 would give (7 · 2 + 7)/10 = 2.1).
        e.set_scale(&[2.0]);
        obs(&mut e, 1.0);
        // The first sample after the restart: (9 · 2 + 1)/10.
        assert!((e.scale()[0] - 1.9).abs() < 1e-12, "{}", e.scale()[0]);
        for _ in 0..3 {
            obs(&mut e, 1.0);
        }
        obs(&mut e, 5.0);
        assert!((e.scale()[0] - 2.0).abs() < 1e-12, "{}", e.scale()[0]);
        // Two more: the window holds 1, 5, 5, 5 → (12 + 16)/10.
        obs(&mut e, 5.0);
        obs(&mut e, 5.0);
        assert!((e.scale()[0] - 2.8).abs() < 1e-12, "{}", e.scale()[0]);
        // A window of 12 full samples is their classical mean: twelve 2s, then a 14 that
        // pushes the first 2 out, (11 · 2 + 14)/12.
        let mut e = ScaleEstimator::new(AdaptiveSpec { window: Some(12), ..spec(AdaptiveMethod::Iae) }, 1);
        for _ in 0..12 {
            obs(&mut e, 2.0);
        }
        assert!((e.scale()[0] - 2.0).abs() < 1e-12, "{}", e.scale()[0]);
        obs(&mut e, 14.0);
        assert!((e.scale()[0] - 3.0).abs() < 1e-12, "{}", e.scale()[0]);
    }

    /// IAE's window estimate is the fixed point of its information-weighted mean, the weights
    /// taken at the estimate itself: the returned s satisfies
    /// s = (f s₀ + Σ w(ρⱼ, s) qⱼ)/(f + Σ w(ρⱼ, s)). After an overstated R (prior s₀ = 88, P⁻
    /// built by its updates: ρ = 5, the samples biased low to q ≈ −3), the weights at the scale
    /// applied (w(5, 88) ≈ 0.89) gave the window's mean −3, the lower bound; at the fixed point
    /// they count for what they bear at the scale they imply, and the estimate stays between.
    #[test]
    fn iae_weighs_its_window_at_its_own_estimate() {
        let (lo, hi) = (DEFAULT_BOUNDS[0], DEFAULT_BOUNDS[1]);
        let window: VecDeque<(f64, f64)> = (0..16).map(|k| (-3.0 + 0.1 * f64::from(k % 3), 5.0)).collect();
        let s = window_scale(&window, 88.0, lo, hi);
        let (sum_wq, sum_w) = window.iter().fold((0.0, 0.0), |(a, b), (q, rho)| {
            (a + information_weight(*rho, s) * q, b + information_weight(*rho, s))
        });
        let fixed = filled_window_mean(88.0, sum_wq, sum_w);
        assert!((fixed / s - 1.0).abs() < 1e-9, "{s} against {fixed}");
        assert!(s > 5.0 && s < 30.0, "{s}");
        // The weights at the scale applied: the old estimate, the mean of the samples.
        let (a, b) = window.iter().fold((0.0, 0.0), |(a, b), (q, rho)| {
            (a + information_weight(*rho, 88.0) * q, b + information_weight(*rho, 88.0))
        });
        assert!(filled_window_mean(88.0, a, b) < 0.0);
        // Samples with a perfect prediction (ρ = 0): the plain mean; beyond the bounds, the bound.
        let plain: VecDeque<(f64, f64)> = [(2.0, 0.0), (4.0, 0.0)].into_iter().collect();
        assert_eq!(window_scale(&plain, 3.0, lo, hi), (8.0 * 3.0 + 6.0) / 10.0);
        let huge: VecDeque<(f64, f64)> = (0..20).map(|_| (1e7, 0.5)).collect();
        assert_eq!(window_scale(&huge, 1.0, lo, hi), hi);
        let negative: VecDeque<(f64, f64)> = (0..20).map(|_| (-5.0, 0.0)).collect();
        assert_eq!(window_scale(&negative, 1.0, lo, hi), lo);
        // A NaN sample leaves the prior (clamped).
        let nan: VecDeque<(f64, f64)> = [(f64::NAN, 0.5), (1.0, 0.5)].into_iter().collect();
        assert_eq!(window_scale(&nan, 7.0, lo, hi), 7.0);
        assert_eq!(window_scale(&nan, 1e9, lo, hi), hi);
        // Through `observe`: P_y = 2 and R₀ = 4 give ρ = 0.5 and q = (ν² − 2)/4 per sample.
        let mut e = ScaleEstimator::new(spec(AdaptiveMethod::Iae), 1);
        let (py, r0) = (DMatrix::from_element(1, 1, 2.0), DMatrix::from_element(1, 1, 4.0));
        let mut expected = VecDeque::new();
        for nu2 in [30.0_f64, 3.0, 12.0] {
            e.observe(&DVector::from_element(1, nu2.sqrt()), &py, &r0, &[true]);
            expected.push_back(((nu2 - 2.0) / 4.0, 0.5));
            let want = window_scale(&expected, 1.0, lo, hi);
            assert!((e.scale()[0] - want).abs() < 1e-12 * want, "{} against {want}", e.scale()[0]);
        }
        // With large ρ but honest samples (q ≈ the true scale 2 on average), the estimate is 2.
        let honest: VecDeque<(f64, f64)> =
            (0..40).map(|k| (if k % 2 == 0 { 1.0 } else { 3.0 }, 0.3)).collect();
        let s = window_scale(&honest, 2.0, lo, hi);
        assert!((s - 2.0).abs() < 1e-9, "{s}");
    }

    /// Samples that carry no information (P_y ≫ R: every information weight underflows to 0)
    /// never move a scale: IAE's weighted mean has nothing to divide by, and Sage–Husa's faded
    /// weight W may underflow to 0 as well (b = 10⁻⁹), where d = w/W would be 0/0.
    #[test]
    fn samples_without_information_leave_the_scale() {
        let (py, r0) = (DMatrix::from_element(1, 1, 1e300), DMatrix::from_element(1, 1, 2.5));
        let nu = DVector::from_element(1, 1.0);
        for sp in [
            spec(AdaptiveMethod::Iae),
            AdaptiveSpec { forgetting: Some(1e-9), ..spec(AdaptiveMethod::SageHusa) },
        ] {
            let mut e = ScaleEstimator::new(sp, 1);
            e.set_scale(&[5.0]);
            for k in 0..60 {
                e.observe(&nu, &py, &r0, &[true]);
                assert_eq!(e.scale(), &[5.0], "{sp:?}, sample {k}");
            }
        }
    }

    /// R = W D R₀ D W: entry (i, j) of R₀ times √(sᵢ sⱼ / (wᵢ wⱼ)); no weights means wᵢ = 1,
    /// and a weight below `MIN_WEIGHT` counts as `MIN_WEIGHT`.
    #[test]
    fn scaled_r_has_its_known_entries() {
        let r0 = DMatrix::from_row_slice(2, 2, &[4.0, 1.0, 1.0, 9.0]);
        let mut r = DMatrix::zeros(2, 2);
        scaled_r_into(&r0, &[4.0, 9.0], &[], &mut r);
        assert_eq!(r, DMatrix::from_row_slice(2, 2, &[16.0, 6.0, 6.0, 81.0]));
        scaled_r_into(&r0, &[4.0, 9.0], &[0.25, 1.0], &mut r);
        // √(4/0.25) = 4, √9 = 3.
        assert_eq!(r, DMatrix::from_row_slice(2, 2, &[64.0, 12.0, 12.0, 81.0]));
        let tiny = super::super::robust::MIN_WEIGHT;
        scaled_r_into(&r0, &[1.0, 1.0], &[0.0, 1.0], &mut r);
        assert!((r[(0, 0)] - 4.0 / tiny).abs() <= 1e-9 * r[(0, 0)], "{r}");
    }
}

//! The scale of the exit test's mean shift at rest, per axis, measured on the data.
//!
//! The exit test of the [`SelfConfiguringDetector`](super::self_configuring::SelfConfiguringDetector)
//! compares d = x̄_M − x̄_{N−M} (the mean of the last M samples minus the mean of the N − M
//! before them) with its spread at rest. For white noise of σ_i per sample on axis i,
//! Var(d_i) = σ_i² (1/M + 1/(N − M)). Real data break both assumptions:
//!
//! - **Correlated samples** (an IMU that is low-pass filtered, wavelet-denoised or resampled
//!   before it is written, engine vibration): with the autocorrelation ρ_k of the samples,
//!   Var(x̄_L) = σ²/L · (1 + 2 Σ_{k<L} (1 − k/L) ρ_k) (the effective number of independent
//!   samples L_eff = L / (1 + 2 Σ …); Bartlett 1946, Bayley & Hammersley 1946), and
//!   Var(d_i) follows from the covariances of the two means, which no white-noise formula gives.
//! - **Axes that differ** (a roll axis rocked by the occupants, a gyro noisier than its
//!   datasheet): the norm of d is dominated by one axis, and a threshold on |d| sized for
//!   three equal axes is only ≈ 3.9σ of that axis.
//!
//! So the variance of d_i is not derived but measured: the mean of d_i² over the samples of
//! the static decisions (exponentially forgotten; the samples whose shift ended a decision are
//! left out, a truncation at ≥ 5σ that biases the variance by < 10⁻⁵ for Gaussian noise), which
//! is Var(d_i) whatever the correlation of the samples. The test is then on the normalised
//! norm z = √Σ_i (d_i / s_i)², with s_i the larger of the white-noise σ of d_i and the
//! measured one: at rest z is a χ₃ variable (for Gaussian d), P(z > 5.5) ≈ 1.5 · 10⁻⁶.
//!
//! **Heavy tails.** A parked car is rocked by its occupants, the brake is released, a door
//! shuts: at rest d is a mixture, not one Gaussian, and z exceeds 5.5 far more often than
//! 10⁻⁶ (on the Kingston drive's 528 s initial stop: 5.4 % of the samples above 3.5 against
//! 1.3 % for two χ₃ variables). The variance cannot see this, the quantiles can: [`TailScale`]
//! tracks the factor λ ≥ 1 by which the χ₃ quantile of probability 1 − p₀ (p₀ = 1 %,
//! z₀ = 3.37) must be stretched to match the data, with the stochastic-approximation quantile
//! estimator of Robbins & Monro (1951): λ ← λ + δ (1{z > z₀ λ} − p₀)/(1 − p₀), which is stationary
//! where P(z > z₀ λ) = p₀. The test fires at z > k_exit λ: the χ₃ tail stretched as the data's
//! own, so that the false-exit rate stays near its Gaussian design value whatever the
//! kurtosis; on Gaussian data λ stays at 1 and nothing changes.

use nalgebra::Vector3;

/// Exponentially forgotten mean of d_i² per axis over the samples at rest.
#[derive(Debug, Clone, Copy)]
pub(crate) struct AxisVariance {
    n: f64,
    mean_sq: Vector3<f64>,
    memory: f64,
    min_samples: f64,
}

impl AxisVariance {
    /// Forgetting weight 1/min(n, `memory`) per sample; a value once `min_samples` are in.
    pub(crate) fn new(memory: f64, min_samples: f64) -> Self {
        Self { n: 0.0, mean_sq: Vector3::zeros(), memory: memory.max(1.0), min_samples }
    }

    /// Adds one sample of d.
    pub(crate) fn push(&mut self, d: &Vector3<f64>) {
        self.n += 1.0;
        let a = 1.0 / self.n.min(self.memory);
        self.mean_sq += (d.component_mul(d) - self.mean_sq) * a;
    }

    /// √E[d_i²] per axis, once enough samples are in.
    pub(crate) fn rms(&self) -> Option<Vector3<f64>> {
        (self.n >= self.min_samples).then(|| self.mean_sq.map(f64::sqrt))
    }
}

/// χ₃ quantile of probability 0.99 (√χ²₃(0.99) = √11.345).
const Z0: f64 = 3.368;
/// Exceedance probability of [`Z0`].
const P0: f64 = 0.01;

/// The stretch λ ≥ 1 of the χ₃ tail of z at rest (module documentation).
#[derive(Debug, Clone, Copy)]
pub(crate) struct TailScale {
    lambda: f64,
    step: f64,
}

impl TailScale {
    /// λ = 1; each exceedance raises it by `step`.
    pub(crate) fn new(step: f64) -> Self {
        Self { lambda: 1.0, step }
    }

    /// One sample of z at rest (including one whose shift ended the decision).
    pub(crate) fn push(&mut self, z: f64) {
        let hit = if z > Z0 * self.lambda { 1.0 } else { 0.0 };
        self.lambda = (self.lambda + self.step * (hit - P0) / (1.0 - P0)).max(1.0);
    }

    /// The current stretch λ.
    pub(crate) fn lambda(&self) -> f64 {
        self.lambda
    }
}

/// z = √Σ_i (d_i / s_i)² (a zero or negative scale counts as the smallest positive one).
pub(crate) fn normalised_norm(d: &Vector3<f64>, s: &Vector3<f64>) -> f64 {
    d.zip_map(s, |x, si| (x / si.max(f64::MIN_POSITIVE)).powi(2)).sum().sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// On low-pass-filtered noise (an AR(1) with ρ = 0.9) the white-noise formula
    /// σ √(1/M + 1/(N − M)) underestimates the spread of the mean shift (the N − M samples
    /// are worth fewer independent ones); with the measured scale z exceeds 5.5 as rarely as
    /// for white noise, with the white-noise scale many times more often.
    #[test]
    fn measured_scale_covers_correlated_noise() {
        let (n, m) = (20usize, 2usize);
        let mut rng = Rng::new(9, 0);
        let rho: f64 = 0.9;
        let sigma = 1.0;
        let mut x = Vector3::zeros();
        let mut ring: Vec<Vector3<f64>> = Vec::new();
        let mut var = AxisVariance::new(1e9, 100.0);
        let mut ds = Vec::new();
        for _ in 0..200_000 {
            x = x * rho + rng.vec3(sigma * (1.0 - rho * rho).sqrt());
            ring.push(x);
            if ring.len() > n {
                ring.remove(0);
            }
            if ring.len() == n {
                let a: Vector3<f64> = ring[n - m..].iter().sum::<Vector3<f64>>() / m as f64;
                let b: Vector3<f64> = ring[..n - m].iter().sum::<Vector3<f64>>() / (n - m) as f64;
                let d = a - b;
                var.push(&d);
                ds.push(d);
            }
        }
        let s = var.rms().unwrap();
        let white = sigma * (1.0 / m as f64 + 1.0 / (n - m) as f64).sqrt();
        assert!(s.x > 1.1 * white, "measured {} white {white}", s.x);
        let exceed = ds.iter().filter(|d| normalised_norm(d, &s) > 5.5).count();
        assert!(exceed <= 5, "{exceed} of {} beyond 5.5", ds.len());
        let exceed_white = ds.iter().filter(|d| normalised_norm(d, &Vector3::repeat(white)) > 5.5).count();
        assert!(exceed_white >= 3 * exceed + 5, "white scale: {exceed_white} beyond 5.5, measured: {exceed}");
        // The heavy-tail stretch: λ stays near 1 on Gaussian z, grows on a Student-t-like
        // mixture (one sample in 20 with 3× the spread).
        let mut gauss = TailScale::new(0.02);
        let mut mixed = TailScale::new(0.02);
        let mut zs = Vec::new();
        for k in 0..100_000 {
            let v = rng.vec3(1.0);
            gauss.push(v.norm());
            let z = if k % 20 == 0 { 3.0 * v.norm() } else { v.norm() };
            mixed.push(z);
            zs.push(z);
        }
        assert!(gauss.lambda() < 1.1, "Gaussian λ {}", gauss.lambda());
        let above = zs.iter().filter(|z| **z > Z0 * mixed.lambda()).count() as f64 / zs.len() as f64;
        assert!(mixed.lambda() > 1.5 && (above - P0).abs() < 0.004, "λ {} share {above}", mixed.lambda());
        println!(
            "measured σ_d {:.3} vs white {white:.3}; z > 5.5: {exceed} (white scale: {exceed_white})",
            s.x
        );
    }
}

//! Robust weights of the innovation components (the `robust:` key of a measurement entry).
//!
//! Each component i of the innovation ν is standardised by its predicted standard deviation,
//! ṽᵢ = |νᵢ| / √Sᵢᵢ (S = H P⁻ Hᵀ + R, the S the χ² gate tested: the gate is applied first), and
//! given a weight wᵢ ∈ [0, 1]; the update then uses the equivalent variance Rᵢᵢ / wᵢ (the
//! row and column i of R scaled by 1/√wᵢ, so that R stays symmetric positive definite).

use serde::{Deserialize, Serialize};

/// The smallest weight applied: a component with weight 0 (rejected) gets its variance
/// multiplied by 1/`MIN_WEIGHT` = 10¹² instead of an infinite one (its gain is then
/// negligible, ≤ 10⁻⁶ of a standard deviation per standard deviation of residual).
pub const MIN_WEIGHT: f64 = 1e-12;

/// The robust weight function.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobustMethod {
    /// IGG-III (Yang 2001; Yang, Song & Xu 2002, "Robustness of Kalman filtering for dynamic
    /// navigation"): w = 1 for ṽ ≤ k0, w = (k0/ṽ)·((k1 − ṽ)/(k1 − k0))² for k0 < ṽ ≤ k1,
    /// w = 0 above k1 (PSINS: k0 = 2, k1 = 6; usual ranges k0 = 1.0–2.5, k1 = 3.0–8.0).
    Igg3,
    /// Huber (1964): w = 1 for ṽ ≤ k0, w = k0/ṽ above (k0 = 1.345 gives 95 % efficiency at the
    /// normal distribution); never rejects (k1 unused).
    Huber,
}

/// The `robust:` configuration of a measurement entry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobustSpec {
    /// The weight function.
    pub method: RobustMethod,
    /// Threshold of the standardised residual below which the weight is 1 (IGG-III default
    /// 2.0, Huber default 1.345).
    #[serde(default)]
    pub k0: Option<f64>,
    /// IGG-III: the standardised residual above which a component is rejected (default 6.0).
    #[serde(default)]
    pub k1: Option<f64>,
}

impl RobustSpec {
    /// k0 with its default.
    pub fn k0(&self) -> f64 {
        self.k0.unwrap_or(match self.method {
            RobustMethod::Igg3 => 2.0,
            RobustMethod::Huber => 1.345,
        })
    }

    /// k1 with its default (IGG-III).
    pub fn k1(&self) -> f64 {
        self.k1.unwrap_or(6.0)
    }

    /// Checks the keys (the message names the key).
    pub fn validate(&self) -> Result<(), String> {
        let k0 = self.k0();
        if !(k0.is_finite() && k0 > 0.0) {
            return Err(format!("robust.k0 must be > 0, got {k0}"));
        }
        match self.method {
            RobustMethod::Igg3 => {
                let k1 = self.k1();
                if !(k1.is_finite() && k1 > k0) {
                    return Err(format!("robust.k1 must be > robust.k0 = {k0}, got {k1}"));
                }
            }
            RobustMethod::Huber => {
                if self.k1.is_some() {
                    return Err("robust.k1 is not used by method huber (only k0)".into());
                }
            }
        }
        Ok(())
    }

    /// The weight of a component of standardised residual `v` (= |ν| / √S, ≥ 0).
    pub fn weight(&self, v: f64) -> f64 {
        let k0 = self.k0();
        match self.method {
            RobustMethod::Igg3 => igg3_weight(v, k0, self.k1()),
            RobustMethod::Huber => huber_weight(v, k0),
        }
    }
}

/// IGG-III weight (Yang 2001): 1 up to `k0`, (k0/v)·((k1 − v)/(k1 − k0))² up to `k1`, 0 above.
pub fn igg3_weight(v: f64, k0: f64, k1: f64) -> f64 {
    if v.is_nan() || v <= k0 {
        1.0
    } else if v <= k1 {
        let t = (k1 - v) / (k1 - k0);
        k0 / v * t * t
    } else {
        0.0
    }
}

/// Huber weight: 1 up to `k`, k/v above.
pub fn huber_weight(v: f64, k: f64) -> f64 {
    if v.is_nan() || v <= k {
        1.0
    } else {
        k / v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn igg3_is_one_then_decreasing_then_zero() {
        assert_eq!(igg3_weight(1.9, 2.0, 6.0), 1.0);
        assert_eq!(igg3_weight(2.0, 2.0, 6.0), 1.0);
        // v = 4: (2/4)·(2/4)² = 0.125.
        assert!((igg3_weight(4.0, 2.0, 6.0) - 0.125).abs() < 1e-15);
        assert_eq!(igg3_weight(6.5, 2.0, 6.0), 0.0);
        let mut last = 1.0;
        for i in 0..100 {
            let w = igg3_weight(2.0 + 0.04 * i as f64, 2.0, 6.0);
            assert!(w <= last + 1e-15);
            last = w;
        }
    }

    #[test]
    fn huber_is_k_over_v() {
        assert_eq!(huber_weight(1.0, 1.345), 1.0);
        assert!((huber_weight(2.69, 1.345) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn validation_names_the_key() {
        let s = RobustSpec { method: RobustMethod::Igg3, k0: Some(3.0), k1: Some(2.0) };
        assert!(s.validate().unwrap_err().contains("robust.k1"));
        let s = RobustSpec { method: RobustMethod::Huber, k0: Some(1.0), k1: Some(2.0) };
        assert!(s.validate().unwrap_err().contains("robust.k1"));
        let s = RobustSpec { method: RobustMethod::Igg3, k0: None, k1: None };
        assert!(s.validate().is_ok());
        // k0 must be finite and > 0: 0, a negative, an infinite and a NaN k0 are refused.
        for k0 in [0.0, -1.0, f64::INFINITY, f64::NAN] {
            let s = RobustSpec { method: RobustMethod::Huber, k0: Some(k0), k1: None };
            assert!(s.validate().unwrap_err().contains("robust.k0"), "k0 = {k0}");
        }
        // IGG-III needs k1 > k0: k1 = k0 is refused.
        let s = RobustSpec { method: RobustMethod::Igg3, k0: Some(2.0), k1: Some(2.0) };
        assert!(s.validate().unwrap_err().contains("robust.k1"));
    }

    #[test]
    fn weight_follows_the_method_and_its_constants() {
        let igg3 = RobustSpec { method: RobustMethod::Igg3, k0: Some(2.0), k1: Some(6.0) };
        assert_eq!(igg3.weight(1.0), 1.0);
        assert!((igg3.weight(4.0) - 0.125).abs() < 1e-15);
        assert_eq!(igg3.weight(7.0), 0.0);
        let huber = RobustSpec { method: RobustMethod::Huber, k0: Some(1.345), k1: None };
        assert!((huber.weight(2.69) - 0.5).abs() < 1e-12);
        // The defaults (k0 = 2, k1 = 6 for IGG-III).
        let default = RobustSpec { method: RobustMethod::Igg3, k0: None, k1: None };
        assert!((default.weight(4.0) - 0.125).abs() < 1e-15);
    }
}

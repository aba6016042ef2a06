//! χ² distribution: CDF and quantile, for innovation gating and consistency bounds.
//!
//! The CDF is the regularised lower incomplete gamma function P(k/2, x/2), evaluated by its
//! series for x < a + 1 and by Lentz's continued fraction otherwise (Numerical Recipes §6.2);
//! the quantile inverts it by bisection (monotone, 200 iterations at most, relative 1e-12).

/// ln Γ(x) for x > 0 (Lanczos approximation, g = 7, n = 9; |error| < 1e-14).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection formula.
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised lower incomplete gamma P(a, x).
fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        let mut ap = a;
        let mut sum = 1.0 / a;
        let mut del = sum;
        for _ in 0..1000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum.ln() - x + a * x.ln() - gln).exp()
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        1.0 - (-x + a * x.ln() - gln).exp() * h
    }
}

/// CDF of the χ² distribution with `dof` degrees of freedom at `x`.
///
/// ```
/// let p = estimator_core::chi2::cdf(3.841_458_820_694_124, 1);
/// assert!((p - 0.95).abs() < 1e-9);
/// ```
pub fn cdf(x: f64, dof: usize) -> f64 {
    gamma_p(dof as f64 / 2.0, x / 2.0)
}

/// Quantile (inverse CDF) of the χ² distribution: the x with `cdf(x, dof) = p`, p in (0, 1).
/// Returns `f64::INFINITY` for p ≥ 1 and 0 for p ≤ 0.
///
/// ```
/// let q = estimator_core::chi2::quantile(0.99, 3);
/// assert!((q - 11.344_866_730_144_373).abs() < 1e-8);
/// ```
pub fn quantile(p: f64, dof: usize) -> f64 {
    if p <= 0.0 || dof == 0 {
        return 0.0;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    let k = dof as f64;
    let mut lo = 0.0;
    let mut hi = k + 10.0 * (2.0 * k).sqrt() + 50.0;
    while cdf(hi, dof) < p {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if cdf(mid, dof) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-12 * hi.max(1.0) {
            break;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn published_quantiles() {
        // Standard χ² table values.
        let table = [
            (0.95, 1, 3.841_458_820_694_124),
            (0.95, 2, 5.991_464_547_107_979),
            (0.95, 3, 7.814_727_903_251_178),
            (0.999, 3, 16.266_236_196_238_13),
            (0.025, 3, 0.215_795_282_846_771_5),
            (0.975, 3, 9.348_403_604_496_145),
            (0.99, 6, 16.811_893_829_770_93),
            (0.025, 300, 253.912_2),
            (0.975, 300, 349.874_5),
        ];
        for (p, k, x) in table {
            let q = quantile(p, k);
            assert!(
                (q - x).abs() < 1e-6 * x.max(1.0) + 1e-3 * (k > 100) as u8 as f64,
                "p={p} k={k}: {q} vs {x}"
            );
        }
    }

    #[test]
    fn ln_gamma_at_known_values() {
        // ln Γ(x): Γ(1) = Γ(2) = 1, Γ(5) = 24, Γ(1/2) = √π; Γ(1/4), Γ(0.1) (reflection branch),
        // Γ(10.5) and Γ(100.5) from the published values (Python math.lgamma).
        let table = [
            (1.0, 0.0),
            (2.0, 0.0),
            (5.0, 24f64.ln()),
            (0.5, 0.5 * std::f64::consts::PI.ln()),
            (0.25, 1.288_022_524_698_077_2),
            (0.1, 2.252_712_651_734_205_5),
            (10.5, 13.940_625_219_403_763),
            (100.5, 361.435_540_467_777_6),
        ];
        for (x, want) in table {
            let got = ln_gamma(x);
            assert!((got - want).abs() < 1e-13 * want.abs().max(1.0), "ln Γ({x}) = {got}, expected {want}");
        }
    }

    #[test]
    fn cdf_with_two_dof_is_one_minus_exp_and_keeps_its_tails() {
        // χ²₂: F(x) = 1 − e^(−x/2), exact. Small x (series branch) to 1e-12 relative (a
        // computation as 1 − Q would lose it), large x (continued fraction) to 1e-14.
        for x in [1e-9, 1e-6, 1e-3, 0.5, 1.9, 2.1, 3.0, 10.0, 40.0] {
            let want = -(-x / 2.0f64).exp_m1();
            let got = cdf(x, 2);
            assert!((got - want).abs() < 1e-12 * want, "F({x}) = {got:e}, expected {want:e}");
        }
        // χ²₄: F(x) = 1 − e^(−x/2)(1 + x/2).
        for x in [0.7, 3.0, 8.0, 25.0] {
            let want = 1.0 - (-x / 2.0f64).exp() * (1.0 + x / 2.0);
            assert!((cdf(x, 4) - want).abs() < 1e-14, "χ²₄ F({x})");
        }
        // Far in the upper tail the CDF is 1 (the series alone would overflow there).
        assert_eq!(cdf(2000.0, 1), 1.0);
        assert_eq!(cdf(1e4, 7), 1.0);
        assert_eq!((cdf(0.0, 3), cdf(-1.0, 3)), (0.0, 0.0));
    }

    #[test]
    fn quantile_edges_and_a_bracket_that_must_grow() {
        assert_eq!(quantile(0.0, 3), 0.0);
        assert_eq!(quantile(-0.5, 3), 0.0);
        assert_eq!(quantile(0.5, 0), 0.0);
        assert_eq!(quantile(1.0, 3), f64::INFINITY);
        // 1 − ε lies beyond the initial bracket k + 10√(2k) + 50 = 65.1 for one dof (the tail
        // probability there is 6e-16): the bracket has to be doubled. The exact quantile is
        // 67.4; the CDF resolves 1 − ε only to a few ulps (66.96 here).
        let q = quantile(1.0 - f64::EPSILON, 1);
        assert!(q > 66.5 && q < 68.0, "quantile(1 − ε, 1) = {q}");
        // The median of χ²₅₀ (49.335), where k − 10√(2k) + 50 would be no bracket at all.
        let q = quantile(0.5, 50);
        assert!((cdf(q, 50) - 0.5).abs() < 1e-12 && (q - 49.335).abs() < 1e-3, "median {q}");
    }

    #[test]
    fn cdf_is_monotone_and_bounded() {
        let mut prev = 0.0;
        for i in 0..200 {
            let c = cdf(i as f64 * 0.25, 4);
            assert!((0.0..=1.0).contains(&c) && c >= prev);
            prev = c;
        }
    }
}

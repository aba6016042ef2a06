//! How much the GNSS fixes scatter against the std they state, seen from the solution: the
//! third difference of the horizontal residual d = r_fix − r̂ (north and east, the solution
//! carried to the fix time) over four consecutive, equally spaced fixes,
//!
//!   e = d₃ − 3 d₂ + 3 d₁ − d₀,   Var e = σ₃² + 9 σ₂² + 9 σ₁² + σ₀²
//!
//! for white fix noise of the stated σᵢ. The solution between fixes is smooth (an INS drifts
//! as a low-order polynomial over a few seconds, whatever its error: a constant acceleration
//! error cancels in a third difference), so e is the fixes' own noise, and
//! z² = e_N²/Var e_N + e_E²/Var e_E (2 degrees of freedom) has the mean 2 × (true σ / stated σ)².
//! [`ScatterTrack::push`] returns z² for each new quadruple.
//!
//! Where a fix was applied the residual is the post-fit one, smaller than the fix's noise, so
//! the ratio is, if anything, underestimated where the filter trusts the fixes. Quadruples in
//! which the solution is more than `max_distance_m` from a fix are left out: a solution far
//! from the fixes (an IMU with wrong units or axes) is not smooth enough for the difference
//! to see the fixes alone.

/// A fix's time (s), its horizontal residual (north, east; m) and stated σ (north, east; m).
#[derive(Debug, Clone, Copy)]
struct Sample {
    t_s: f64,
    d: [f64; 2],
    sigma: [f64; 2],
}

/// The last four fixes of one stream (see the module documentation).
#[derive(Debug, Clone)]
pub struct ScatterTrack {
    last: Vec<Sample>,
    max_distance_m: f64,
}

/// The relative tolerance on equal spacing of the four fixes.
pub const SPACING_TOLERANCE: f64 = 0.01;

impl ScatterTrack {
    /// A track that leaves out quadruples with a residual above `max_distance_m`.
    pub fn new(max_distance_m: f64) -> Self {
        Self { last: Vec::with_capacity(4), max_distance_m }
    }

    /// One fix (time, horizontal residual north/east, stated σ north/east): z² of the third
    /// difference of the last four when they are equally spaced and near the solution.
    ///
    /// ```
    /// use scenarios::gnss_scatter::ScatterTrack;
    /// let mut t = ScatterTrack::new(30.0);
    /// // A residual growing quadratically (a smooth drift) has a zero third difference.
    /// let z2: Vec<Option<f64>> =
    ///     (0..5).map(|k| t.push(k as f64, [0.1 * (k * k) as f64, 0.0], [0.3, 0.3])).collect();
    /// assert_eq!(&z2[..3], &[None, None, None]);
    /// assert!(z2[3].unwrap() < 1e-20 && z2[4].unwrap() < 1e-20);
    /// ```
    pub fn push(&mut self, t_s: f64, d: [f64; 2], sigma: [f64; 2]) -> Option<f64> {
        if self.last.len() == 4 {
            self.last.remove(0);
        }
        self.last.push(Sample { t_s, d, sigma });
        let [s0, s1, s2, s3] = self.last[..] else { return None };
        let step = s1.t_s - s0.t_s;
        let even = |a: &Sample, b: &Sample| ((b.t_s - a.t_s) - step).abs() <= SPACING_TOLERANCE * step;
        if !(step > 0.0 && even(&s1, &s2) && even(&s2, &s3)) {
            return None;
        }
        let near = |s: &Sample| s.d[0].hypot(s.d[1]) <= self.max_distance_m;
        if !self.last.iter().all(near) {
            return None;
        }
        let mut z2 = 0.0;
        for j in 0..2 {
            let e = s3.d[j] - 3.0 * s2.d[j] + 3.0 * s1.d[j] - s0.d[j];
            let var = s3.sigma[j].powi(2)
                + 9.0 * s2.sigma[j].powi(2)
                + 9.0 * s1.sigma[j].powi(2)
                + s0.sigma[j].powi(2);
            // (A σ of 0 or NaN gives an infinite or NaN z², refused below.)
            z2 += e * e / var;
        }
        z2.is_finite().then_some(z2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ins_models::rng::Rng;

    /// White noise of σ_true about a smooth drift, stated as σ: the mean z² is
    /// 2 (σ_true/σ)² (here ×1 and ×10 of the stated 0.3 m, over 4000 fixes).
    #[test]
    fn the_mean_is_twice_the_variance_ratio() {
        for factor in [1.0, 10.0] {
            let mut t = ScatterTrack::new(1e9);
            let mut rng = Rng::new(5, 0);
            let (mut sum, mut n) = (0.0, 0);
            for k in 0..4000 {
                let x = k as f64;
                let drift = [0.01 * x * x, 0.002 * x * x - 0.5 * x];
                let d = [drift[0] + factor * 0.3 * rng.normal(), drift[1] + factor * 0.3 * rng.normal()];
                if let Some(z2) = t.push(x, d, [0.3, 0.3]) {
                    sum += z2;
                    n += 1;
                }
            }
            assert_eq!(n, 3997);
            let ratio = sum / (2.0 * n as f64);
            assert!((ratio / (factor * factor) - 1.0).abs() < 0.1, "×{factor}: ratio {ratio}");
        }
    }

    /// Uneven spacing, a residual beyond the distance, or no σ: no quadruple.
    #[test]
    fn only_even_near_quadruples_count() {
        let mut t = ScatterTrack::new(30.0);
        for (k, time) in [0.0, 1.0, 2.0, 3.5].iter().enumerate() {
            assert_eq!(t.push(*time, [k as f64, 0.0], [0.3, 0.3]), None, "fix {k}");
        }
        // Within the 1 % tolerance: 1.0, 1.005, 0.995 s steps.
        let mut t = ScatterTrack::new(30.0);
        let mut out = None;
        for time in [0.0, 1.0, 2.005, 3.0] {
            out = t.push(time, [1.0, 0.0], [0.3, 0.3]);
        }
        assert!(out.is_some());
        let mut t = ScatterTrack::new(30.0);
        for (k, d) in [1.0, 1.0, 31.0, 1.0, 1.0, 1.0, 1.0].iter().enumerate() {
            let z = t.push(k as f64, [*d, 0.0], [0.3, 0.3]);
            // The quadruples ending at fixes 3–5 hold the far residual; the one ending at 6 not.
            assert_eq!(z.is_some(), k == 6, "fix {k}: {z:?}");
        }
        let mut t = ScatterTrack::new(30.0);
        for k in 0..4 {
            assert_eq!(t.push(k as f64, [0.0, 0.0], [0.0, 0.3]), None);
        }
        // The tolerance is relative: at 4 Hz, a step of 0.26 s after 0.25 s is uneven; four
        // fixes at one time are no quadruple at all.
        let mut t = ScatterTrack::new(30.0);
        let mut out = Some(0.0);
        for time in [0.0, 0.25, 0.5, 0.76] {
            out = t.push(time, [1.0, 0.0], [0.3, 0.3]);
        }
        assert_eq!(out, None);
        let mut t = ScatterTrack::new(30.0);
        for _ in 0..4 {
            out = t.push(5.0, [1.0, 0.0], [0.3, 0.3]);
        }
        assert_eq!(out, None);
        // A known value: one spike of 1 m north at the last fix, σ = 0.5 m: e = 1,
        // Var = 20 × 0.25 = 5, z² = 0.2.
        let mut t = ScatterTrack::new(30.0);
        let mut z = None;
        for (k, d) in [0.0, 0.0, 0.0, 1.0].iter().enumerate() {
            z = t.push(k as f64, [*d, 0.0], [0.5, 0.5]);
        }
        assert!((z.unwrap() - 0.2).abs() < 1e-12, "{z:?}");
    }
}

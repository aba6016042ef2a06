//! Warnings for an adaptive R held at one of its bounds (`adaptive: { bounds: [lo, hi] }`,
//! `measurements::decorators`), and for an adaptive Q block (`imu_model.adaptive_q`) likewise.
//!
//! The bounds keep the adaptation from running away, but a scale that sits on a bound is no
//! longer estimated: the noise is outside what the bounds allow. At the upper bound the data's
//! std understate the noise by more than √hi in std, R may still be too small and the filter
//! overconfident; at the lower bound they overstate it by more than 1/√lo, R is larger than the
//! noise (the σ is conservative, the updates weaker than the data allow). Either way a user
//! should know and widen the bounds (or fix the std), so a run in which a decorated measurement
//! spent [`BOUND_SHARE_WARN`] or more of its updates after the start-up with a component at a
//! bound says so in its warnings (printed and in `summary.json`). The start-up, which applies
//! the upper bound on purpose until it has evidence, is not counted.

/// The share of a decorated measurement's updates after the start-up, with a component at a
/// bound, from which the run warns.
pub const BOUND_SHARE_WARN: f64 = 0.2;

/// Updates after the start-up below which no warning is given (too few to say).
pub const MIN_UPDATES: u64 = 20;

/// One warning per adapted scale and bound that it sat at for at least [`BOUND_SHARE_WARN`]
/// of its updates (module documentation), read from the (name, report) pairs of the run's
/// `plugin_reports`: a decorator's R (`adaptive.bounds`, `updates_after_start_up`,
/// `share_at_lower_bound`, `share_at_upper_bound`) and each block of `imu_model.adaptive_q`
/// (`bounds`, and per block `samples` and the two shares). Other reports are passed over.
///
/// ```
/// let report = serde_json::json!({ "adaptive": { "bounds": [0.01, 100.0], "updates_after_start_up": 500,
///     "share_at_lower_bound": 0.0, "share_at_upper_bound": 0.47 } });
/// let w = scenarios::adaptive_bounds::bound_warnings([("gnss_position", &report)]);
/// assert_eq!(w.len(), 1);
/// assert!(w[0].starts_with("gnss_position: its adaptive R scale sat at its upper bound 100 at 47 %"), "{}", w[0]);
/// ```
pub fn bound_warnings<'a>(
    reports: impl IntoIterator<Item = (&'a str, &'a serde_json::Value)>,
) -> Vec<String> {
    let mut out = Vec::new();
    for (name, report) in reports {
        let a = &report["adaptive"];
        if let Some(bounds) = bounds_of(&a["bounds"]) {
            let n = a["updates_after_start_up"].as_u64();
            scale_warnings(&mut out, &format!("{name}: its adaptive R scale"), Noise::R, bounds, n, a);
        }
        if let (Some(bounds), Some(blocks)) = (bounds_of(&report["bounds"]), report["blocks"].as_object()) {
            for (block, b) in blocks {
                let who = format!("{name}: its {block} Q scale");
                scale_warnings(&mut out, &who, Noise::Q, bounds, b["samples"].as_u64(), b);
            }
        }
    }
    out
}

/// The noise a scale multiplies: the words of its warnings.
#[derive(Clone, Copy)]
enum Noise {
    /// A measurement's R (`adaptive:`), counted over its updates after the start-up.
    R,
    /// A block of the IMU's Q (`imu_model.adaptive_q`), counted over its samples.
    Q,
}

fn bounds_of(v: &serde_json::Value) -> Option<[f64; 2]> {
    Some([v[0].as_f64()?, v[1].as_f64()?])
}

/// The warnings of one scale with `n` updates (or samples) and its shares at the bounds in `v`.
fn scale_warnings(
    out: &mut Vec<String>,
    who: &str,
    noise: Noise,
    [lo, hi]: [f64; 2],
    n: Option<u64>,
    v: &serde_json::Value,
) {
    let Some(n) = n.filter(|n| *n >= MIN_UPDATES) else {
        return;
    };
    let (over, stated, key, what) = match noise {
        Noise::R => (format!("{n} updates after the start-up"), "the data's std", "adaptive.bounds", "R"),
        Noise::Q => (format!("{n} samples"), "the IMU noise figures", "imu_model.adaptive_q.bounds", "Q"),
    };
    let share = |key: &str| v[key].as_f64().filter(|s| *s >= BOUND_SHARE_WARN);
    if let Some(s) = share("share_at_upper_bound") {
        out.push(format!(
            "{who} sat at its upper bound {hi} at {:.0} % of its {over}: the noise exceeds {stated} by more than the bound allows ({:.1}× in std), so {what} may still be too small and the filter overconfident; widen `{key}` or check {stated}",
            100.0 * s,
            hi.sqrt()
        ));
    }
    if let Some(s) = share("share_at_lower_bound") {
        out.push(format!(
            "{who} sat at its lower bound {lo} at {:.0} % of its {over}: {stated} overstate the noise by more than the bound allows ({:.1}× in std), so {what} is larger than the noise (a conservative σ); widen `{key}` if the filter stays consistent",
            100.0 * s,
            1.0 / lo.sqrt()
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(n: u64, lower: f64, upper: f64) -> serde_json::Value {
        serde_json::json!({ "adaptive": { "bounds": [0.1, 100.0], "updates_after_start_up": n,
            "share_at_lower_bound": lower, "share_at_upper_bound": upper } })
    }

    /// A warning per bound at or above the share, none below it, none on too few updates, none
    /// for a report without an adaptive R (a robust-only decorator, the adaptive Q).
    #[test]
    fn warns_per_bound_from_the_share_and_enough_updates() {
        let w = bound_warnings([("a", &report(100, 0.2, 0.19)), ("b", &report(100, 0.19, 0.5))]);
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(
            w[0].starts_with("a: its adaptive R scale sat at its lower bound 0.1 at 20 % of its 100 updates"),
            "{}",
            w[0]
        );
        assert!(w[0].contains("(3.2× in std)"), "{}", w[0]);
        assert!(w[1].starts_with("b: its adaptive R scale sat at its upper bound 100 at 50 %"), "{}", w[1]);
        assert!(w[1].contains("(10.0× in std)") && w[1].contains("overconfident"), "{}", w[1]);
        let both = bound_warnings([("c", &report(MIN_UPDATES, 0.3, 0.3))]);
        assert_eq!(both.len(), 2, "{both:?}");
        assert!(bound_warnings([("d", &report(MIN_UPDATES - 1, 0.9, 0.9))]).is_empty());
        let robust = serde_json::json!({ "robust": { "method": "igg3" } });
        let q = serde_json::json!({ "blocks": {} });
        assert!(bound_warnings([("e", &robust), ("q", &q)]).is_empty());
        // The adaptive Q, per block over its samples.
        let q = serde_json::json!({ "method": "sage_husa", "bounds": [0.01, 100.0], "samples": 300, "blocks": {
            "velocity": { "samples": 300, "share_at_lower_bound": 0.0, "share_at_upper_bound": 0.6 },
            "gyro_bias": { "samples": 300, "share_at_lower_bound": 0.25, "share_at_upper_bound": 0.0 },
            "attitude": { "samples": 10, "share_at_lower_bound": 1.0, "share_at_upper_bound": 0.0 } } });
        let w = bound_warnings([("imu_model.adaptive_q", &q)]);
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(w[0].starts_with("imu_model.adaptive_q: its gyro_bias Q scale sat at its lower bound 0.01 at 25 % of its 300 samples: the IMU noise figures overstate"), "{}", w[0]);
        assert!(w[1].starts_with("imu_model.adaptive_q: its velocity Q scale sat at its upper bound 100 at 60 % of its 300 samples"), "{}", w[1]);
        assert!(
            w[1].contains("Q may still be too small") && w[1].contains("`imu_model.adaptive_q.bounds`"),
            "{}",
            w[1]
        );
    }
}

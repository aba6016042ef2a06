//! Warnings for an adaptive R held at one of its bounds (`adaptive: { bounds: [lo, hi] }`,
//! `measurements::decorators`).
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

/// One warning per decorated measurement and bound that its scale sat at for at least
/// [`BOUND_SHARE_WARN`] of its updates after the start-up (module documentation), read from
/// the (measurement name, report) pairs of the run's `plugin_reports` (the decorators'
/// `adaptive.bounds`, `updates_after_start_up`, `share_at_lower_bound`,
/// `share_at_upper_bound`; other reports are passed over).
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
    for (measurement, report) in reports {
        let a = &report["adaptive"];
        let (Some(lo), Some(hi), Some(n)) =
            (a["bounds"][0].as_f64(), a["bounds"][1].as_f64(), a["updates_after_start_up"].as_u64())
        else {
            continue;
        };
        if n < MIN_UPDATES {
            continue;
        }
        let share = |key: &str| a[key].as_f64().filter(|s| *s >= BOUND_SHARE_WARN);
        if let Some(s) = share("share_at_upper_bound") {
            out.push(format!(
                "{}: its adaptive R scale sat at its upper bound {hi} at {:.0} % of its {n} updates after the start-up: the noise exceeds the data's std by more than the bound allows ({:.1}× in std), so R may still be too small and the filter overconfident; widen `adaptive.bounds` or check the std",
                measurement,
                100.0 * s,
                hi.sqrt()
            ));
        }
        if let Some(s) = share("share_at_lower_bound") {
            out.push(format!(
                "{}: its adaptive R scale sat at its lower bound {lo} at {:.0} % of its {n} updates after the start-up: the data's std overstate the noise by more than the bound allows ({:.1}× in std), so R is larger than the noise (a conservative σ, weaker updates than the data allow); widen `adaptive.bounds` if the filter stays consistent",
                measurement,
                100.0 * s,
                1.0 / lo.sqrt()
            ));
        }
    }
    out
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
    }
}

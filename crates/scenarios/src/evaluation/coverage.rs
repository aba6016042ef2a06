//! Whether a solution covers what `navfuse eval` scores it against: a solution that is empty,
//! that does not overlap the reference, or that stops early is an error, not a score.
//!
//! The rule for "stops early": the solution's last epoch lies more than
//! [`EARLY_END_INTERVALS`] epoch intervals before the end it should reach, where
//! - the interval is the larger of the median reference interval and the median solution
//!   interval (a solution written every n epochs ends up to one of its intervals early);
//! - the end it should reach is the end of the reference or, when earlier, the end of the run
//!   that made the solution: the `time_span_s` of the `summary.json` beside the solution (when
//!   that summary lists the solution's file name among its `output_files`) and the scenario's
//!   `time.end_s` (`--scenario`).

use super::NavEpoch;
use ins_models::ReferencePoint;
use std::path::{Path, PathBuf};

/// How many epoch intervals a solution may end before the end it should reach.
pub const EARLY_END_INTERVALS: f64 = 5.0;

/// Seconds in a GPS week (the `.nav` layout prints seconds of week).
use ins_models::units::SECONDS_PER_WEEK;

/// Why a solution cannot be scored.
#[derive(Debug, thiserror::Error)]
pub enum CoverageError {
    /// The solution file has no epoch.
    #[error("{}: the solution is empty (no epoch): nothing to score", path.display())]
    Empty {
        /// The solution file.
        path: PathBuf,
    },
    /// The solution and the reference have no epoch in common.
    #[error(
        "{}: the solution (t = {sol_start_s:.3}–{sol_end_s:.3} s) and the reference (t = {ref_start_s:.3}–{ref_end_s:.3} s) do not overlap: 0 epochs scored; check the time scale (seconds of week) and the files",
        path.display()
    )]
    NoOverlap {
        /// The solution file.
        path: PathBuf,
        /// First solution epoch (s).
        sol_start_s: f64,
        /// Last solution epoch (s).
        sol_end_s: f64,
        /// First reference epoch (s).
        ref_start_s: f64,
        /// Last reference epoch (s).
        ref_end_s: f64,
    },
    /// The solution ends well before the end it should reach (module docs).
    #[error(
        "{}: the solution stops early: last epoch t = {sol_end_s:.3} s, {:.1} s before the end of {what} (t = {expected_end_s:.3} s; more than {EARLY_END_INTERVALS} intervals of {interval_s:.3} s): a partial solution (--allow-partial scores it anyway)",
        path.display(),
        expected_end_s - sol_end_s
    )]
    StopsEarly {
        /// The solution file.
        path: PathBuf,
        /// Last solution epoch (s).
        sol_end_s: f64,
        /// The end it should reach (s).
        expected_end_s: f64,
        /// What sets that end ("the reference", "the run (…summary.json)", …).
        what: String,
        /// The epoch interval of the rule (s).
        interval_s: f64,
    },
}

/// A time as seconds of week (the `.nav` time column).
pub(crate) fn sow(t_s: f64) -> f64 {
    if t_s >= SECONDS_PER_WEEK {
        t_s.rem_euclid(SECONDS_PER_WEEK)
    } else {
        t_s
    }
}

/// Median of the positive intervals of `times` (0 with fewer than two).
fn median_interval_s(times: impl Iterator<Item = f64>) -> f64 {
    let t: Vec<f64> = times.collect();
    let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).collect();
    if d.is_empty() {
        return 0.0;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

/// Checks that `solution` (read from `path`) is not empty, overlaps `reference`, and does not
/// stop early (module docs); `run_ends` are the ends of the run that made it, if known (time,
/// what: e.g. [`crate::output::run_end_beside`], the scenario's `time.end_s`). `allow_partial` skips the
/// early-stop rule.
pub fn check_coverage(
    path: &Path,
    solution: &[NavEpoch],
    reference: &[ReferencePoint],
    run_ends: &[(f64, String)],
    allow_partial: bool,
) -> Result<(), CoverageError> {
    let path = path.to_path_buf();
    let (Some(first), Some(last)) = (solution.first(), solution.last()) else {
        return Err(CoverageError::Empty { path });
    };
    let (sol_start_s, sol_end_s) = (first.t_s, last.t_s);
    let (Some(r0), Some(r1)) = (reference.first(), reference.last()) else {
        return Ok(());
    };
    let (ref_start_s, ref_end_s) = (r0.t_s, r1.t_s);
    if sol_end_s < ref_start_s || sol_start_s > ref_end_s {
        return Err(CoverageError::NoOverlap { path, sol_start_s, sol_end_s, ref_start_s, ref_end_s });
    }
    if allow_partial {
        return Ok(());
    }
    let (mut expected_end_s, mut what) = (ref_end_s, "the reference".to_string());
    for (t, w) in run_ends {
        if t.is_finite() && sow(*t) <= expected_end_s {
            (expected_end_s, what) = (sow(*t), w.clone());
        }
    }
    let interval_s = median_interval_s(reference.iter().map(|r| r.t_s))
        .max(median_interval_s(solution.iter().map(|e| e.t_s)));
    if sol_end_s < expected_end_s - EARLY_END_INTERVALS * interval_s {
        return Err(CoverageError::StopsEarly { path, sol_end_s, expected_end_s, what, interval_s });
    }
    Ok(())
}

/// First and last epoch of a reference (s).
pub fn time_span_s(reference: &[ReferencePoint]) -> Option<(f64, f64)> {
    Some((reference.first()?.t_s, reference.last()?.t_s))
}

/// The overlap check once the solution is scored: no reference epoch scored is an error too
/// (e.g. a solution whose epochs are too far apart to be interpolated). `reference_span_s`:
/// [`time_span_s`] of the reference.
pub fn check_scored(
    path: &Path,
    solution: &[NavEpoch],
    reference_span_s: Option<(f64, f64)>,
    epochs_scored: usize,
) -> Result<(), CoverageError> {
    match (epochs_scored, solution.first(), solution.last(), reference_span_s) {
        (0, Some(a), Some(b), Some((ref_start_s, ref_end_s))) => Err(CoverageError::NoOverlap {
            path: path.to_path_buf(),
            sol_start_s: a.t_s,
            sol_end_s: b.t_s,
            ref_start_s,
            ref_end_s,
        }),
        (0, None, ..) => Err(CoverageError::Empty { path: path.to_path_buf() }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ins_models::Geodetic;
    use nalgebra::Vector3;

    fn sol(t: impl Iterator<Item = f64>) -> Vec<NavEpoch> {
        t.map(|t_s| NavEpoch {
            gps_week: 1485,
            t_s,
            pos: Geodetic::from_deg(44.2, -76.4, 80.0),
            vel_n: Vector3::zeros(),
            rpy_rad: Vector3::zeros(),
        })
        .collect()
    }

    fn reference(t: impl Iterator<Item = f64>) -> Vec<ReferencePoint> {
        t.map(|t_s| ReferencePoint {
            t_s,
            pos: Geodetic::from_deg(44.2, -76.4, 80.0),
            vel_n: None,
            rpy_rad: None,
        })
        .collect()
    }

    #[test]
    fn empty_disjoint_and_early_solutions_are_refused() {
        let p = Path::new("solution.nav");
        // Reference at 1 Hz over 1000–1100 s; solution at 10 Hz.
        let r = reference((1000..=1100).map(f64::from));
        let s = |a: u32, b: u32| sol((a * 10..=b * 10).map(|k| f64::from(k) / 10.0));
        assert!(matches!(check_coverage(p, &[], &r, &[], false), Err(CoverageError::Empty { .. })));
        assert!(matches!(
            check_coverage(p, &s(2000, 2100), &r, &[], false),
            Err(CoverageError::NoOverlap { .. })
        ));
        // Ends 6 s (6 intervals of 1 s) before the reference: early; 4 s: complete.
        let e = check_coverage(p, &s(1000, 1094), &r, &[], false).unwrap_err();
        assert!(matches!(e, CoverageError::StopsEarly { .. }), "{e}");
        assert!(e.to_string().contains("1094.000") && e.to_string().contains("6.0 s"), "{e}");
        check_coverage(p, &s(1000, 1096), &r, &[], false).unwrap();
        check_coverage(p, &s(1000, 1094), &r, &[], true).unwrap();
        // A run that ended at 1094 s (time.end_s) is complete at 1094 s, partial at 1080 s.
        let end = [(1094.0, "time.end_s".to_string())];
        check_coverage(p, &s(1000, 1094), &r, &end, false).unwrap();
        assert!(check_coverage(p, &s(1000, 1080), &r, &end, false).is_err());
        // A solution written every 10 s may end up to 50 s early.
        let sparse = sol((100..=109).map(|k| f64::from(k) * 10.0));
        check_coverage(p, &sparse, &r, &[], false).unwrap();
        assert!(check_scored(p, &sparse, time_span_s(&r), 0).is_err());
        check_scored(p, &sparse, time_span_s(&r), 10).unwrap();
    }
}

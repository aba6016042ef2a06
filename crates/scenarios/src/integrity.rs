//! Integrity monitor of a run: is the solution still the one the inputs allow?
//!
//! Fed once per IMU epoch from the run loop ([`IntegrityMonitor::observe`]), it watches, in
//! buckets of [`BUCKET_S`] and over sliding windows of [`WINDOW_BUCKETS`] buckets:
//!
//! - per measurement, the share of the gated updates that the χ² gate rejected and their mean
//!   NIS (the counters of [`estimator_core::MeasurementStats`], compared with the previous
//!   epoch: no copy, no allocation);
//! - the solution–GNSS disagreement: the horizontal distance between each GNSS fix and the
//!   solution carried back to the fix time, `d = ‖(r_fix − r̂)_NE + v̂_NE·(t − t_fix)‖`
//!   (the antenna lever arm is not applied: the bound is tens of metres), against
//!   `max(DISAGREE_MIN_M, DISAGREE_SIGMAS·σ_h(fix))`, from its own cursor over the GNSS
//!   stream (the fixes left after the outage windows);
//! - the covariance health: the horizontal position σ, `√(P_NN + P_EE)`, read once a bucket;
//! - the scatter of the GNSS fixes against their stated std, from the third differences of the
//!   same residuals ([`crate::gnss_scatter`]): it names the likely cause when the run is not
//!   trusted (a receiver whose std understates its noise, as in multipath, rather than the
//!   IMU's units or axes). The stated std is the one the GNSS position measurement applies
//!   (the file's × `std_scale`, or `std_m`: [`IntegrityMonitor::with_fix_std`]), so a
//!   configuration that understates the noise is named too.
//!
//! A window is degraded when more than [`DEGRADED_SHARE`] of its tested updates (at least
//! [`MIN_TESTED`]) were rejected, or of its compared fixes disagree; consecutive degraded
//! windows form a degraded stretch. The run cannot be trusted ([`IntegrityReport::cause`])
//! when a stretch lasts [`UNTRUSTED_STRETCH_S`] or more, when a measurement had at least
//! [`MIN_TESTED_RUN`] tests and most of them were rejected, or when GNSS fixes were given
//! but none could be compared with the solution.

use crate::gnss_scatter::ScatterTrack;
use estimator_core::{Covariance, MeasurementStats};
use ins_models::earth::ned_difference;
use ins_models::{GnssFix, Pva};
use measurements::{FixStd, Series, SeriesCursor};
use serde::Serialize;

/// Length of a counting bucket (s).
pub const BUCKET_S: f64 = 10.0;
/// Buckets in a sliding window (the window is `WINDOW_BUCKETS · BUCKET_S` long).
pub const WINDOW_BUCKETS: usize = 3;
/// A window is degraded when more than this share of its tests failed.
pub const DEGRADED_SHARE: f64 = 0.5;
/// Tests a window needs before it can be called degraded.
pub const MIN_TESTED: u64 = 5;
/// Tests a measurement needs over the run before its overall rejected share is judged.
pub const MIN_TESTED_RUN: u64 = 20;
/// Smallest solution–GNSS disagreement counted as such (m).
pub const DISAGREE_MIN_M: f64 = 30.0;
/// Disagreement bound in horizontal σ of the fix.
pub const DISAGREE_SIGMAS: f64 = 6.0;
/// A degraded stretch at least this long makes the run untrusted (s).
pub const UNTRUSTED_STRETCH_S: f64 = 60.0;
/// Horizontal position σ above which the covariance is reported as unhealthy (m).
pub const SIGMA_H_LARGE_M: f64 = 100.0;
/// GNSS fixes scattering this many times their stated std or more (the square root of the
/// mean third-difference z² over 2) are named as the likely cause of an untrusted run.
pub const SCATTER_STD_RATIO_BAD: f64 = 2.0;
/// Quadruples of fixes a window needs before its scatter is judged.
pub const MIN_SCATTER_QUADS: u64 = 5;

/// Counts of one bucket or window.
#[derive(Debug, Clone, Copy, Default)]
struct Counts {
    tested: u64,
    failed: u64,
    nis_sum: f64,
    first_fail_t_s: Option<f64>,
}

impl Counts {
    fn add(&mut self, o: &Counts) {
        self.tested += o.tested;
        self.failed += o.failed;
        self.nis_sum += o.nis_sum;
        self.first_fail_t_s = match (self.first_fail_t_s, o.first_fail_t_s) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
    }

    fn share(&self) -> f64 {
        if self.tested == 0 {
            0.0
        } else {
            self.failed as f64 / self.tested as f64
        }
    }
}

/// One watched quantity (a measurement's gate, the GNSS disagreement, the covariance).
#[derive(Debug, Clone)]
struct Channel {
    what: String,
    dim: usize,
    bucket: Counts,
    ring: [Counts; WINDOW_BUCKETS],
    total: Counts,
    worst_share: f64,
    worst_mean_nis: Option<f64>,
    open: Option<(f64, f64, Counts)>,
    stretches: Vec<DegradedStretch>,
}

impl Channel {
    fn new(what: String, dim: usize) -> Self {
        Self {
            what,
            dim,
            bucket: Counts::default(),
            ring: [Counts::default(); WINDOW_BUCKETS],
            total: Counts::default(),
            worst_share: 0.0,
            worst_mean_nis: None,
            open: None,
            stretches: Vec::new(),
        }
    }

    fn push(&mut self, t_s: f64, tested: u64, failed: u64, nis: f64) {
        self.bucket.tested += tested;
        self.bucket.failed += failed;
        self.bucket.nis_sum += nis;
        if failed > 0 && self.bucket.first_fail_t_s.is_none() {
            self.bucket.first_fail_t_s = Some(t_s);
        }
    }

    /// Closes the bucket ending at `t_end_s` and judges the window that ends with it.
    fn close_bucket(&mut self, t_end_s: f64) {
        let b = std::mem::take(&mut self.bucket);
        self.total.add(&b);
        self.ring.rotate_left(1);
        self.ring[WINDOW_BUCKETS - 1] = b;
        let mut w = Counts::default();
        for c in &self.ring {
            w.add(c);
        }
        let degraded = w.tested >= MIN_TESTED && w.share() > DEGRADED_SHARE;
        if w.tested >= MIN_TESTED {
            self.worst_share = self.worst_share.max(w.share());
            if self.dim > 0 {
                let m = w.nis_sum / w.tested as f64;
                self.worst_mean_nis = Some(self.worst_mean_nis.map_or(m, |x: f64| x.max(m)));
            }
        }
        match (&mut self.open, degraded) {
            (None, true) => {
                let start = w.first_fail_t_s.unwrap_or(t_end_s - BUCKET_S);
                self.open = Some((start, t_end_s, w));
            }
            (Some((_, end, c)), true) => {
                *end = t_end_s;
                c.add(&b);
            }
            (Some(_), false) => self.close_stretch(false),
            (None, false) => {}
        }
    }

    fn close_stretch(&mut self, open_at_end: bool) {
        if let Some((start, end, c)) = self.open.take() {
            self.stretches.push(DegradedStretch {
                what: self.what.clone(),
                start_s: start,
                end_s: end,
                failed_share: c.share(),
                tested: c.tested,
                open_at_end,
            });
        }
    }
}

/// A stretch of consecutive degraded windows of one watched quantity.
#[derive(Debug, Clone, Serialize)]
pub struct DegradedStretch {
    /// What degraded: `<measurement> rejected`, `GNSS disagreement`, `position sigma`.
    pub what: String,
    /// First failed test of the first degraded window (s).
    pub start_s: f64,
    /// End of the last degraded window (s).
    pub end_s: f64,
    /// Share of the tests in the stretch that failed.
    pub failed_share: f64,
    /// Tests in the stretch.
    pub tested: u64,
    /// The stretch lasted until the end of the run.
    pub open_at_end: bool,
}

impl DegradedStretch {
    /// Duration (s).
    pub fn duration_s(&self) -> f64 {
        self.end_s - self.start_s
    }
}

/// One measurement over the run.
#[derive(Debug, Clone, Serialize)]
pub struct MeasurementIntegrity {
    /// Measurement name.
    pub name: String,
    /// Updates tested by the gate (accepted and rejected).
    pub tested: u64,
    /// Updates rejected.
    pub rejected: u64,
    /// `rejected / tested`.
    pub rejected_share: f64,
    /// Largest rejected share of a window (of at least `MIN_TESTED` tests).
    pub worst_window_rejected_share: f64,
    /// Largest mean NIS of a window, all tests (≈ dim when consistent).
    pub worst_window_mean_nis: Option<f64>,
}

/// The solution–GNSS disagreement over the run.
#[derive(Debug, Clone, Serialize)]
pub struct GnssDisagreement {
    /// Fixes compared with the solution.
    pub compared: u64,
    /// Fixes farther than the bound.
    pub over_bound: u64,
    /// RMS horizontal distance (m).
    pub rms_horizontal_m: Option<f64>,
    /// Largest horizontal distance (m).
    pub max_horizontal_m: Option<f64>,
    /// Largest share of disagreeing fixes in a window.
    pub worst_window_share: f64,
}

/// The `integrity` section of `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct IntegrityReport {
    /// False when the solution cannot be trusted ([`Self::cause`] says why).
    pub trusted: bool,
    /// One-line cause when not trusted.
    pub cause: Option<String>,
    /// Length of the sliding windows (s).
    pub window_s: f64,
    /// Per measurement.
    pub measurements: Vec<MeasurementIntegrity>,
    /// Solution against the GNSS fixes.
    pub gnss_disagreement: GnssDisagreement,
    /// Largest horizontal position σ seen at the bucket ends (m).
    pub max_horizontal_sigma_m: Option<f64>,
    /// Every degraded stretch, by start time.
    pub degraded: Vec<DegradedStretch>,
    /// The GNSS fixes' scatter against their stated std.
    pub gnss_scatter: GnssScatter,
}

/// The scatter of the GNSS fixes against their stated std (as the GNSS position measurement
/// applies it, [`crate::gnss_scatter`]): √(mean z² / 2), ≈ 1 for fixes as noisy as they say
/// (less where the filter follows them).
#[derive(Debug, Clone, Serialize)]
pub struct GnssScatter {
    /// Quadruples of consecutive, evenly spaced fixes near the solution.
    pub quadruples: u64,
    /// Over the run.
    pub std_ratio: Option<f64>,
    /// The largest over a window (of at least `MIN_SCATTER_QUADS` quadruples).
    pub worst_window_std_ratio: Option<f64>,
    /// End of that window (s).
    pub worst_window_end_s: Option<f64>,
}

impl IntegrityReport {
    /// Lines for the printed table: the verdict and the degraded stretches.
    pub fn table_lines(&self) -> String {
        let mut s = String::new();
        match &self.cause {
            None if self.degraded.is_empty() => s.push_str("  integrity: trusted, no degraded stretch\n"),
            None => s.push_str("  integrity: trusted; degraded stretches:\n"),
            Some(c) => s.push_str(&format!("  integrity: NOT TRUSTED: {c}\n")),
        }
        for d in &self.degraded {
            s.push_str(&format!(
                "    degraded t = {:.1}–{:.1} s ({:.0} s{}): {} {:.0} % of {} tests\n",
                d.start_s,
                d.end_s,
                d.duration_s(),
                if d.open_at_end { ", to the end" } else { "" },
                d.what,
                100.0 * d.failed_share,
                d.tested
            ));
        }
        s
    }
}

/// The monitor (see the module documentation).
pub struct IntegrityMonitor {
    gates: Vec<Channel>,
    last: Vec<(u64, u64, f64)>,
    disagreement: Channel,
    sigma: Channel,
    gnss: SeriesCursor<GnssFix>,
    gnss_given: bool,
    bucket_end_s: f64,
    pos_offset: usize,
    sigmas: Vec<f64>,
    d2_sum: f64,
    d_max: f64,
    max_sigma_h: f64,
    scatter: ScatterTrack,
    /// Σ z² and quadruples of the current bucket, then of each closed one (with its end, s).
    scatter_bucket: (f64, u64),
    scatter_buckets: Vec<(f64, f64, u64)>,
    /// How the GNSS position measurement sets a fix's σ from its file std: the scatter is
    /// compared with the σ the filter applies.
    fix_std: FixStd,
}

impl IntegrityMonitor {
    /// A monitor from `t0_s`, over the filter's measurements (their statistics now), the GNSS
    /// stream and the offset of the position block in the covariance (of dimension `n`).
    pub fn new<'a>(
        t0_s: f64,
        stats: impl Iterator<Item = &'a MeasurementStats>,
        gnss: &Series<GnssFix>,
        pos_offset: usize,
        n: usize,
    ) -> Self {
        let mut gates = Vec::new();
        let mut last = Vec::new();
        for s in stats {
            gates.push(Channel::new(format!("{} rejected", s.name), s.dim));
            last.push((s.accepted + s.rejected, s.rejected, s.nis_sum_all));
        }
        Self {
            gates,
            last,
            disagreement: Channel::new("GNSS disagreement".into(), 0),
            sigma: Channel::new(format!("position sigma above {SIGMA_H_LARGE_M} m"), 0),
            gnss: SeriesCursor::open(gnss),
            gnss_given: !gnss.is_empty(),
            bucket_end_s: t0_s + BUCKET_S,
            pos_offset,
            sigmas: vec![0.0; n],
            d2_sum: 0.0,
            d_max: 0.0,
            max_sigma_h: 0.0,
            scatter: ScatterTrack::new(DISAGREE_MIN_M),
            scatter_bucket: (0.0, 0),
            scatter_buckets: Vec::new(),
            fix_std: FixStd::default(),
        }
    }

    /// The monitor comparing the fixes' scatter with the σ the GNSS position measurement
    /// applies (`std_scale`, `std_m`: [`measurements::InsMeasurement::gnss_fix_std`]) rather
    /// than with the file's std.
    pub fn with_fix_std(mut self, fix_std: FixStd) -> Self {
        self.fix_std = fix_std;
        self
    }

    /// One epoch: the filter time, its measurement statistics, its solution and covariance.
    pub fn observe<'a>(
        &mut self,
        t_s: f64,
        stats: impl Iterator<Item = &'a MeasurementStats>,
        pva: &Pva,
        cov: &Covariance,
    ) {
        while t_s >= self.bucket_end_s {
            self.close_buckets(cov);
        }
        for ((s, last), ch) in stats.zip(self.last.iter_mut()).zip(self.gates.iter_mut()) {
            let tested = s.accepted + s.rejected;
            if tested != last.0 {
                let d_rej = s.rejected - last.1;
                ch.push(t_s, tested - last.0, d_rej, s.nis_sum_all - last.2);
                *last = (tested, s.rejected, s.nis_sum_all);
            }
        }
        while let Some(tf) = self.gnss.next_time() {
            if tf > t_s + 1e-9 {
                break;
            }
            let Some(f) = self.gnss.pop() else { break };
            let dt = t_s - tf;
            if dt > 1.0 {
                continue;
            }
            self.score_fix(&f, dt, pva);
        }
    }

    /// The horizontal distance between the solution, carried back by `dt_s` along its velocity,
    /// and a GNSS fix of `dt_s` before it; pushed to the disagreement channel.
    ///
    /// Not inlined on purpose: inlined into [`Self::observe`]'s loop, the compiler hoisted the
    /// sine and cosine of the solution's latitude (the radii of `ned_difference`) out of it and
    /// evaluated them at every IMU epoch instead of at the GNSS epochs only (≈ 110 instructions
    /// per epoch).
    #[inline(never)]
    fn score_fix(&mut self, f: &GnssFix, dt_s: f64, pva: &Pva) {
        let d = ned_difference(&pva.pos, &f.pos);
        let d_n = d.x + pva.vel_n.x * dt_s;
        let d_e = d.y + pva.vel_n.y * dt_s;
        let dist = d_n.hypot(d_e);
        let bound = DISAGREE_MIN_M.max(DISAGREE_SIGMAS * f.pos_std_m.x.hypot(f.pos_std_m.y));
        let bad = dist.is_nan() || dist > bound;
        self.disagreement.push(f.t_s, 1, bad as u64, 0.0);
        if dist.is_finite() {
            self.d2_sum += dist * dist;
            self.d_max = self.d_max.max(dist);
        }
        let [std_n, std_e, _] = self.fix_std.apply(f.pos_std_m);
        if let Some(z2) = self.scatter.push(f.t_s, [d_n, d_e], [std_n, std_e]) {
            self.scatter_bucket.0 += z2;
            self.scatter_bucket.1 += 1;
        }
    }

    /// √(Σ z² / 2n) over the closed buckets whose end is in (from_s, to_s], with n; None below
    /// `MIN_SCATTER_QUADS`.
    fn scatter_ratio(&self, from_s: f64, to_s: f64) -> Option<(f64, u64)> {
        let (sum, n) = self
            .scatter_buckets
            .iter()
            .filter(|(end, _, _)| *end > from_s && *end <= to_s)
            .fold((0.0, 0), |(s, n), (_, bs, bn)| (s + bs, n + bn));
        scatter_std_ratio(sum, n).map(|r| (r, n))
    }

    fn close_buckets(&mut self, cov: &Covariance) {
        let end = self.bucket_end_s;
        cov.sigmas_into(&mut self.sigmas);
        let o = self.pos_offset;
        let sigma_h = self.sigmas.get(o).zip(self.sigmas.get(o + 1)).map(|(a, b)| a.hypot(*b));
        if let Some(s) = sigma_h {
            self.max_sigma_h = self.max_sigma_h.max(if s.is_finite() { s } else { f64::INFINITY });
            self.sigma.push(end, 1, u64::from(s.is_nan() || s > SIGMA_H_LARGE_M), 0.0);
        }
        for ch in self.gates.iter_mut().chain([&mut self.disagreement, &mut self.sigma]) {
            ch.close_bucket(end);
        }
        let (sum, n) = std::mem::take(&mut self.scatter_bucket);
        self.scatter_buckets.push((end, sum, n));
        self.bucket_end_s += BUCKET_S;
    }

    /// The report at the end of the run (last epoch `t_end_s`).
    pub fn finish(mut self, t_end_s: f64, cov: &Covariance) -> IntegrityReport {
        if t_end_s > self.bucket_end_s - BUCKET_S {
            self.close_buckets(cov);
        }
        let mut degraded = Vec::new();
        let mut measurements = Vec::new();
        let mut cause: Option<(f64, String)> = None;
        for ch in self.gates.iter_mut().chain([&mut self.disagreement, &mut self.sigma]) {
            ch.close_stretch(true);
            degraded.extend(ch.stretches.iter().cloned());
        }
        for ch in &self.gates {
            let name = ch.what.trim_end_matches(" rejected").to_string();
            measurements.push(MeasurementIntegrity {
                name: name.clone(),
                tested: ch.total.tested,
                rejected: ch.total.failed,
                rejected_share: ch.total.share(),
                worst_window_rejected_share: ch.worst_share,
                worst_window_mean_nis: ch.worst_mean_nis,
            });
        }
        for d in &degraded {
            if d.what.starts_with("position sigma") || d.duration_s() < UNTRUSTED_STRETCH_S {
                continue;
            }
            let what = if d.what == "GNSS disagreement" {
                format!(
                    "{:.0} % of the fixes farther than {DISAGREE_MIN_M} m from the solution",
                    100.0 * d.failed_share
                )
            } else {
                format!("{:.0} % of the {} updates", 100.0 * d.failed_share, d.what.replace(" rejected", ""))
                    + " rejected"
            };
            blame(
                &mut cause,
                d.start_s,
                format!(
                    "diverged from GNSS at t={:.1} s: {what} since, until {} ({:.0} s); {}",
                    d.start_s,
                    if d.open_at_end { "the end".to_string() } else { format!("t={:.1} s", d.end_s) },
                    d.duration_s(),
                    self.likely_cause(d.start_s)
                ),
            );
        }
        // A rejected share over the whole run, when no stretch explains it.
        for ch in &self.gates {
            if cause.is_some() {
                break;
            }
            let name = ch.what.trim_end_matches(" rejected");
            if ch.total.tested >= MIN_TESTED_RUN && ch.total.share() > DEGRADED_SHARE {
                blame(
                    &mut cause,
                    ch.total.first_fail_t_s.unwrap_or(t_end_s),
                    format!(
                        "{:.0} % of the {} {name} updates were rejected over the run; {}",
                        100.0 * ch.total.share(),
                        ch.total.tested,
                        self.likely_cause(ch.total.first_fail_t_s.unwrap_or(t_end_s))
                    ),
                );
            }
        }
        if self.gnss_given && self.disagreement.total.tested == 0 {
            blame(
                &mut cause,
                t_end_s,
                "no GNSS fix fell inside the run: the solution is unaided".to_string(),
            );
        }
        degraded.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
        let dis = &self.disagreement;
        let n = dis.total.tested;
        IntegrityReport {
            trusted: cause.is_none(),
            cause: cause.map(|(_, c)| c),
            window_s: BUCKET_S * WINDOW_BUCKETS as f64,
            measurements,
            gnss_disagreement: GnssDisagreement {
                compared: n,
                over_bound: dis.total.failed,
                rms_horizontal_m: (n > 0).then(|| (self.d2_sum / n as f64).sqrt()),
                max_horizontal_m: (n > 0).then_some(self.d_max),
                worst_window_share: dis.worst_share,
            },
            max_horizontal_sigma_m: (self.max_sigma_h > 0.0).then_some(self.max_sigma_h),
            degraded,
            gnss_scatter: self.scatter_report(),
        }
    }

    /// What to check for a failure that began at `t_s`: the GNSS std when the fixes about it
    /// (from a window before to two windows after) scatter [`SCATTER_STD_RATIO_BAD`]× their
    /// stated std or more, else the IMU and the geometry.
    fn likely_cause(&self, t_s: f64) -> String {
        let window_s = BUCKET_S * WINDOW_BUCKETS as f64;
        match self.scatter_ratio(t_s - window_s, t_s + 2.0 * window_s) {
            Some((ratio, n)) if ratio >= SCATTER_STD_RATIO_BAD => format!(
                "the GNSS fixes about it scatter {ratio:.1}× their stated std ({n} third differences against the solution): their std understates their noise (multipath?); use `adaptive:` on the GNSS measurements, with an upper bound of at least {:.0} (the ratio squared), or a larger std",
                ratio * ratio
            ),
            _ => "check the IMU units and axes, the lever arms and the time tags".to_string(),
        }
    }

    fn scatter_report(&self) -> GnssScatter {
        let n: u64 = self.scatter_buckets.iter().map(|b| b.2).sum();
        let run = self.scatter_ratio(f64::NEG_INFINITY, f64::INFINITY).map(|(r, _)| r);
        // Windows of WINDOW_BUCKETS consecutive buckets.
        let worst = self
            .scatter_buckets
            .windows(WINDOW_BUCKETS)
            .filter_map(|w| {
                let (sum, n) = w.iter().fold((0.0, 0), |(s, n), b| (s + b.1, n + b.2));
                let end = w[WINDOW_BUCKETS - 1].0;
                scatter_std_ratio(sum, n).map(|r| (r, end))
            })
            .max_by(|a, b| a.0.total_cmp(&b.0));
        GnssScatter {
            quadruples: n,
            std_ratio: run,
            worst_window_std_ratio: worst.map(|w| w.0),
            worst_window_end_s: worst.map(|w| w.1),
        }
    }
}

/// √(Σ z² / 2n), the fixes' scatter over their stated std from n third-difference z² (2
/// degrees of freedom each, `gnss_scatter`); None below `MIN_SCATTER_QUADS`.
fn scatter_std_ratio(sum_z2: f64, n: u64) -> Option<f64> {
    (n >= MIN_SCATTER_QUADS).then(|| (sum_z2 / (2.0 * n as f64)).sqrt())
}

/// Keeps the earliest cause.
fn blame(cause: &mut Option<(f64, String)>, t: f64, why: String) {
    if cause.as_ref().is_none_or(|(t0, _)| t < *t0) {
        *cause = Some((t, why));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The likely cause of a failure at t: the GNSS std when the fixes from a window before to
    /// two windows after scatter `SCATTER_STD_RATIO_BAD`× their std or more (over at least
    /// `MIN_SCATTER_QUADS` quadruples), else the IMU; the report's run and worst-window ratios.
    #[test]
    fn the_likely_cause_follows_the_fixes_scatter() {
        let empty: Series<ins_models::GnssFix> = Series::from(Vec::new());
        let mut m = IntegrityMonitor::new(0.0, std::iter::empty(), &empty, 0, 9);
        let imu = "check the IMU units and axes";
        assert!(m.likely_cause(100.0).starts_with(imu));
        // Buckets ending at 10, 20, …, 200 s, 10 quadruples each at z² = 2 (ratio 1), but those
        // ending at 110–130 s at z² = 2 × 4 (ratio 2, the threshold).
        m.scatter_buckets = (1..=20)
            .map(|k| {
                let end = 10.0 * k as f64;
                let z2 = if (110.0..=130.0).contains(&end) { 8.0 } else { 2.0 };
                (end, 10.0 * z2, 10)
            })
            .collect();
        // At 100 s: buckets ending in (70, 160]: 3 of 9 at ratio² 4, the rest 1: √2 < 2.
        assert!(m.likely_cause(100.0).starts_with(imu), "{}", m.likely_cause(100.0));
        // Over the bad buckets alone: exactly the threshold.
        let (r, n) = m.scatter_ratio(100.0, 130.0).unwrap();
        assert!((r - 2.0).abs() < 1e-12 && n == 30, "{r} {n}");
        m.scatter_buckets.retain(|b| (100.0..=140.0).contains(&b.0));
        // Now (70, 160] holds 110–130 (ratio 2) and 100, 140 (ratio 1): √((3·4 + 2)/5) < 2.
        assert!(m.likely_cause(100.0).starts_with(imu));
        m.scatter_buckets.retain(|b| b.0 != 100.0 && b.0 != 140.0);
        let hint = m.likely_cause(100.0);
        assert!(
            hint.contains("scatter 2.0× their stated std (30 third differences")
                && hint.contains("`adaptive:` on the GNSS measurements, with an upper bound of at least 4 (the ratio squared)"),
            "{hint}"
        );
        // Too few quadruples to judge: the IMU.
        m.scatter_buckets = vec![(110.0, 4.0 * 8.0, 4)];
        assert!(m.likely_cause(100.0).starts_with(imu));
        m.scatter_buckets[0] = (110.0, 5.0 * 8.0, 5);
        assert!(m.likely_cause(100.0).contains("scatter"), "five quadruples are enough");
        // The edges: the buckets that end in (t − 30 s, t + 60 s] count, no other.
        let only = |end: f64| vec![(end, 10.0 * 8.0, 10)];
        for (bad_end, t, counts) in [
            (60.0, 100.0, false),
            (60.0, 80.0, true),
            (170.0, 100.0, false),
            (170.0, 110.0, true),
            (150.0, 100.0, true),
        ] {
            m.scatter_buckets = only(bad_end);
            let hint = m.likely_cause(t);
            assert_eq!(
                hint.contains("scatter"),
                counts,
                "a bad bucket ending at {bad_end} s, failure at {t} s: {hint}"
            );
        }
        // The report: the run's ratio and the worst window of three consecutive buckets.
        m.scatter_buckets = vec![(10.0, 20.0, 10), (20.0, 20.0, 10), (30.0, 80.0, 10), (40.0, 10.0, 10)];
        let rep = m.scatter_report();
        assert_eq!(rep.quadruples, 40);
        assert!((rep.std_ratio.unwrap() - (130.0_f64 / 80.0).sqrt()).abs() < 1e-12);
        assert!((rep.worst_window_std_ratio.unwrap() - 2.0_f64.sqrt()).abs() < 1e-12);
        assert_eq!(rep.worst_window_end_s, Some(30.0));
    }

    #[test]
    fn a_long_rejected_stretch_is_degraded_and_blamed_a_short_one_only_reported() {
        let mut ch = Channel::new("gnss_position rejected".into(), 3);
        // 1 Hz tests over 300 s: rejected from 100 s to 120 s (20 s) and from 200 s on.
        for k in 0..300 {
            let t = k as f64;
            let bad = (100..120).contains(&k) || k >= 200;
            ch.push(t, 1, bad as u64, if bad { 50.0 } else { 3.0 });
            if (k + 1) % 10 == 0 {
                ch.close_bucket(t + 1.0);
            }
        }
        ch.close_stretch(true);
        assert_eq!(ch.stretches.len(), 2, "{:?}", ch.stretches);
        let (a, b) = (&ch.stretches[0], &ch.stretches[1]);
        assert!(a.start_s == 100.0 && a.duration_s() < UNTRUSTED_STRETCH_S, "{a:?}");
        assert!(b.start_s == 200.0 && b.end_s == 300.0 && b.open_at_end, "{b:?}");
        assert!(b.failed_share > 0.9, "{b:?}");
        assert!((ch.total.share() - 120.0 / 300.0).abs() < 1e-12);
    }
}

//! Simulated GNSS outages (SPEC §6): a schedule in the scenario or on the command line, the
//! removal of the fixes inside the windows, and the drift of the solution against the
//! reference inside each window (maximum and end-of-outage horizontal and vertical error, and
//! their mean, RMS and maximum over the outages).

use crate::evaluation::reference_at;
use ins_models::earth::ned_difference;
use ins_models::{Geodetic, GnssFix, ReferencePoint};
use serde::{Deserialize, Serialize};

/// A GNSS outage schedule, times relative to the first processed IMU epoch: either periodic
/// (`start_s`, `period_s`, `duration_s`) or an explicit `list` of `[start_s, duration_s]`.
///
/// ```
/// use scenarios::outages::OutageSchedule;
/// let s = OutageSchedule::periodic(300.0, 300.0, 60.0);
/// let w = s.windows(1000.0, 2000.0);
/// assert_eq!(w, vec![(1300.0, 1360.0), (1600.0, 1660.0), (1900.0, 1960.0)]);
/// ```
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutageSchedule {
    /// Start of the first outage after the first IMU epoch (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_s: Option<f64>,
    /// Time between outage starts (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period_s: Option<f64>,
    /// Length of each outage (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    /// Explicit outages `[start_s, duration_s]`, relative to the first IMU epoch.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub list: Option<Vec<[f64; 2]>>,
}

impl OutageSchedule {
    /// A periodic schedule.
    pub fn periodic(start_s: f64, period_s: f64, duration_s: f64) -> Self {
        Self { start_s: Some(start_s), period_s: Some(period_s), duration_s: Some(duration_s), list: None }
    }

    /// Parses the command-line form `FIRST,PERIOD,DURATION` (seconds).
    pub fn parse_cli(text: &str) -> Result<Self, String> {
        let parts: Vec<&str> = text.split(',').map(str::trim).collect();
        if parts.len() != 3 {
            return Err(format!("--gnss-outages expects FIRST,PERIOD,DURATION in seconds, got '{text}'"));
        }
        let mut v = [0.0; 3];
        for (i, p) in parts.iter().enumerate() {
            v[i] =
                p.parse::<f64>().map_err(|_| format!("--gnss-outages: '{p}' is not a number of seconds"))?;
        }
        let s = Self::periodic(v[0], v[1], v[2]);
        s.validate()?;
        Ok(s)
    }

    /// Checks the schedule; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |k: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("'{k}' must be > 0 s, got {v}"))
            }
        };
        match (&self.list, self.start_s, self.period_s, self.duration_s) {
            (Some(list), None, None, None) => {
                for [s, d] in list {
                    if !(s.is_finite() && *s >= 0.0) {
                        return Err(format!("'list': outage start must be ≥ 0 s, got {s}"));
                    }
                    pos("list (duration)", *d)?;
                }
                Ok(())
            }
            (None, Some(s), Some(p), Some(d)) => {
                if !(s.is_finite() && s >= 0.0) {
                    return Err(format!("'start_s' must be ≥ 0 s, got {s}"));
                }
                pos("period_s", p)?;
                pos("duration_s", d)?;
                if d >= p {
                    return Err(format!("'duration_s' ({d} s) must be shorter than 'period_s' ({p} s)"));
                }
                Ok(())
            }
            _ => {
                Err("give either start_s, period_s and duration_s, or a list of [start_s, duration_s]".into())
            }
        }
    }

    /// The absolute outage windows `[start, end)` for data starting at `t0_s` and ending at
    /// `t_end_s`.
    pub fn windows(&self, t0_s: f64, t_end_s: f64) -> Vec<(f64, f64)> {
        let mut w = Vec::new();
        if let Some(list) = &self.list {
            for [s, d] in list {
                if t0_s + s < t_end_s {
                    w.push((t0_s + s, t0_s + s + d));
                }
            }
        } else if let (Some(s), Some(p), Some(d)) = (self.start_s, self.period_s, self.duration_s) {
            let mut a = t0_s + s;
            while a < t_end_s && p > 0.0 {
                w.push((a, a + d));
                a += p;
            }
        }
        w.sort_by(|a, b| a.0.total_cmp(&b.0));
        w
    }
}

/// True when `t_s` falls inside one of the windows `[start, end)`.
pub fn in_outage(windows: &[(f64, f64)], t_s: f64) -> bool {
    windows.iter().any(|&(a, b)| t_s >= a && t_s < b)
}

/// Removes the fixes that fall inside any window; returns how many were removed.
pub fn remove_fixes(fixes: &mut Vec<GnssFix>, windows: &[(f64, f64)]) -> usize {
    let before = fixes.len();
    fixes.retain(|f| !in_outage(windows, f.t_s));
    before - fixes.len()
}

/// The drift inside one outage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OutageDrift {
    /// Start of the outage (s).
    pub start_s: f64,
    /// End of the outage (s).
    pub end_s: f64,
    /// Largest horizontal error inside the outage (m).
    pub max_horizontal_m: f64,
    /// Horizontal error at the last epoch of the outage (m).
    pub end_horizontal_m: f64,
    /// Largest vertical error inside the outage (m).
    pub max_vertical_m: f64,
    /// Vertical error at the last epoch of the outage (m).
    pub end_vertical_m: f64,
    /// Solution epochs scored inside the outage.
    pub epochs: u64,
}

/// Mean, RMS and maximum of a per-outage figure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Mean over outages.
    pub mean: f64,
    /// RMS over outages.
    pub rms: f64,
    /// Maximum over outages.
    pub max: f64,
}

impl Spread {
    fn of(v: impl Iterator<Item = f64> + Clone) -> Option<Self> {
        let n = v.clone().count();
        if n == 0 {
            return None;
        }
        let mean = v.clone().sum::<f64>() / n as f64;
        let rms = (v.clone().map(|x| x * x).sum::<f64>() / n as f64).sqrt();
        let max = v.fold(f64::NEG_INFINITY, f64::max);
        Some(Self { mean, rms, max })
    }
}

/// Outage drift results of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OutageReport {
    /// Each outage.
    pub outages: Vec<OutageDrift>,
    /// Spread of the per-outage maximum horizontal drift.
    pub max_horizontal_m: Option<Spread>,
    /// Spread of the end-of-outage horizontal drift.
    pub end_horizontal_m: Option<Spread>,
    /// Spread of the per-outage maximum vertical drift.
    pub max_vertical_m: Option<Spread>,
    /// Spread of the end-of-outage vertical drift.
    pub end_vertical_m: Option<Spread>,
}

/// Streams the solution and scores it inside the outage windows against the reference
/// (interpolated to each solution epoch).
#[derive(Debug, Clone)]
pub struct OutageEvaluator {
    windows: Vec<(f64, f64)>,
    drifts: Vec<OutageDrift>,
    next: usize,
}

impl OutageEvaluator {
    /// An evaluator over the given windows.
    pub fn new(windows: Vec<(f64, f64)>) -> Self {
        let drifts = windows
            .iter()
            .map(|&(a, b)| OutageDrift {
                start_s: a,
                end_s: b,
                max_horizontal_m: 0.0,
                end_horizontal_m: f64::NAN,
                max_vertical_m: 0.0,
                end_vertical_m: f64::NAN,
                epochs: 0,
            })
            .collect();
        Self { windows, drifts, next: 0 }
    }

    /// Feeds one solution epoch.
    pub fn push(&mut self, t_s: f64, pos: &Geodetic, reference: &[ReferencePoint]) {
        while self.next < self.windows.len() && t_s >= self.windows[self.next].1 {
            self.next += 1;
        }
        let Some(&(a, _)) = self.windows.get(self.next) else { return };
        if t_s < a {
            return;
        }
        let Some(r) = reference_at(reference, t_s) else { return };
        let e = ned_difference(&r.pos, pos);
        let (hor, ver) = ((e.x * e.x + e.y * e.y).sqrt(), e.z.abs());
        let d = &mut self.drifts[self.next];
        d.max_horizontal_m = d.max_horizontal_m.max(hor);
        d.max_vertical_m = d.max_vertical_m.max(ver);
        d.end_horizontal_m = hor;
        d.end_vertical_m = ver;
        d.epochs += 1;
    }

    /// The results (outages with no scored epoch are left out).
    pub fn finish(self) -> OutageReport {
        let outages: Vec<OutageDrift> = self.drifts.into_iter().filter(|d| d.epochs > 0).collect();
        OutageReport {
            max_horizontal_m: Spread::of(outages.iter().map(|d| d.max_horizontal_m)),
            end_horizontal_m: Spread::of(outages.iter().map(|d| d.end_horizontal_m)),
            max_vertical_m: Spread::of(outages.iter().map(|d| d.max_vertical_m)),
            end_vertical_m: Spread::of(outages.iter().map(|d| d.end_vertical_m)),
            outages,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn schedule_parsing_and_validation() {
        assert_eq!(
            OutageSchedule::parse_cli("300, 300,60").unwrap(),
            OutageSchedule::periodic(300.0, 300.0, 60.0)
        );
        assert!(OutageSchedule::parse_cli("300,60").is_err());
        assert!(OutageSchedule::parse_cli("300,x,60").unwrap_err().contains("'x'"));
        assert!(OutageSchedule::periodic(0.0, 60.0, 60.0).validate().unwrap_err().contains("duration_s"));
        let l = OutageSchedule { list: Some(vec![[10.0, 5.0], [2.0, 1.0]]), ..Default::default() };
        assert_eq!(l.windows(100.0, 1000.0), vec![(102.0, 103.0), (110.0, 115.0)]);
    }

    #[test]
    fn drift_is_scored_inside_windows_only() {
        let p0 = Geodetic::from_deg(44.0, -76.0, 50.0);
        let reference: Vec<ReferencePoint> = (0..100)
            .map(|i| ReferencePoint { t_s: i as f64, pos: p0, vel_n: Some(Vector3::zeros()), rpy_rad: None })
            .collect();
        let mut ev = OutageEvaluator::new(vec![(10.0, 20.0), (50.0, 60.0)]);
        for k in 0..900 {
            let t = k as f64 * 0.1;
            // The solution drifts north by (t − 10) m inside the first outage, 1 m down in the second.
            let d = if (10.0..20.0).contains(&t) {
                Vector3::new(t - 10.0, 0.0, 0.0)
            } else if (50.0..60.0).contains(&t) {
                Vector3::new(0.0, 0.0, 1.0)
            } else {
                Vector3::new(100.0, 0.0, 0.0)
            };
            let pos = ins_models::earth::offset_ned(&p0, &d);
            ev.push(t, &pos, &reference);
        }
        let r = ev.finish();
        assert_eq!(r.outages.len(), 2);
        assert!((r.outages[0].max_horizontal_m - 9.9).abs() < 1e-6, "{:?}", r.outages[0]);
        assert!((r.outages[1].max_vertical_m - 1.0).abs() < 1e-6);
        assert!((r.max_horizontal_m.unwrap().max - 9.9).abs() < 1e-6);
        let mut fixes: Vec<GnssFix> = (0..100)
            .map(|i| GnssFix {
                t_s: i as f64,
                pos: p0,
                pos_std_m: Vector3::repeat(1.0),
                vel_n: None,
                vel_std_mps: None,
                quality: None,
            })
            .collect();
        assert_eq!(remove_fixes(&mut fixes, &[(10.0, 20.0), (50.0, 60.0)]), 20);
    }
}

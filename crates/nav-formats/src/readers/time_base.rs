//! Time bases of the time columns, and their conversion to the run's time scale.
//!
//! A run works in GPS seconds of the scenario's week (`gps_week`), continued past the end of
//! that week (a drive that crosses the Saturday/Sunday rollover goes on above 604 800 s). Each
//! source says how its time column reads with `time_base`:
//!
//! | `time_base` | the time column holds | converted with |
//! |---|---|---|
//! | `gps_sow` (default) | GPS seconds of week | as it is |
//! | `gps_week_sow` | GPS seconds of week, with the week in `week_column` | `sow + (week − W)·604800` |
//! | `gps_seconds` | GPS seconds since the GPS epoch 1980-01-06T00:00:00 | `t − W·604800` |
//! | `unix_s` (alias `utc_s`) | POSIX seconds since 1970-01-01T00:00:00 UTC | see below |
//! | `unix_ms` (alias `utc_ms`), `unix_us`, `unix_ns` | the same in ms, µs, ns | see below |
//!
//! where W is the scenario's `gps_week`. A POSIX time u counts UTC seconds without the leap
//! seconds, so GPS time is `g = u − 315 964 800 + (GPS − UTC)(u)` (IS-GPS-200 §3.3.4: GPS time
//! is not adjusted for leap seconds; 315 964 800 s is 1980-01-06T00:00:00 UTC in POSIX time,
//! when GPS − UTC was 0) and the run time is `g − W·604800`. GPS − UTC comes from
//! [`gps_minus_utc_at_unix_s`], a table of the 18 leap seconds since 1980 (IERS Bulletin C;
//! 18 s since 2017-01-01, none announced since), trusted to the end of 2035. A time inside a
//! leap second (23:59:60, which POSIX time cannot name) is read as the second after it.
//!
//! The absolute bases (every one but `gps_sow`, and `gps_week_sow` without a scenario week)
//! need W: a time that falls before the scenario's week or more than one week after its start
//! is an error naming the line, the week the time falls in and the key to change. Without a
//! scenario week `gps_week_sow` keeps the older rule: weeks count from the file's first week.
//!
//! The subtraction is done in the unit of the column (ms for `unix_ms`), where integer times
//! and the constant are exact, then divided once: a fix at 1 214 244 930 000 ms (week 1485) reads
//! as exactly the 152 144 s of week that `gps_sow` would give.

use serde::{Deserialize, Serialize};

use super::error::ReadError;
use super::text::LineReader;

/// Seconds in a GPS week (the one definition: `ins_models::units`).
pub use ins_models::units::SECONDS_PER_WEEK;

/// The GPS epoch, 1980-01-06T00:00:00 UTC, in POSIX seconds.
pub const GPS_EPOCH_UNIX_S: i64 = 315_964_800;

/// POSIX time of the end of the leap-second table's trust (2036-01-01T00:00:00 UTC): a leap
/// second may be inserted after this without the table knowing it.
pub const LEAP_TABLE_END_UNIX_S: i64 = 2_082_758_400;

/// GPS − UTC (s) from each UTC instant on (POSIX seconds of the first second with the new
/// value; IERS Bulletin C, TAI − UTC − 19 s). GPS − UTC was 0 at the GPS epoch.
const LEAP_TABLE: [(i64, i32); 18] = [
    (362_793_600, 1),    // 1981-07-01
    (394_329_600, 2),    // 1982-07-01
    (425_865_600, 3),    // 1983-07-01
    (489_024_000, 4),    // 1985-07-01
    (567_993_600, 5),    // 1988-01-01
    (631_152_000, 6),    // 1990-01-01
    (662_688_000, 7),    // 1991-01-01
    (709_948_800, 8),    // 1992-07-01
    (741_484_800, 9),    // 1993-07-01
    (773_020_800, 10),   // 1994-07-01
    (820_454_400, 11),   // 1996-01-01
    (867_715_200, 12),   // 1997-07-01
    (915_148_800, 13),   // 1999-01-01
    (1_136_073_600, 14), // 2006-01-01
    (1_230_768_000, 15), // 2009-01-01
    (1_341_100_800, 16), // 2012-07-01
    (1_435_708_800, 17), // 2015-07-01
    (1_483_228_800, 18), // 2017-01-01
];

/// GPS − UTC (s) at the POSIX time `unix_s`, from 1980-01-06 to the end of 2035.
pub fn gps_minus_utc_at_unix_s(unix_s: f64) -> Result<f64, String> {
    if !(unix_s >= GPS_EPOCH_UNIX_S as f64 && unix_s < LEAP_TABLE_END_UNIX_S as f64) {
        return Err(format!(
            "POSIX time {unix_s} s is outside the leap-second table (1980-01-06 to 2035-12-31 UTC)"
        ));
    }
    Ok(LEAP_TABLE.iter().rev().find(|(start, _)| unix_s >= *start as f64).map_or(0.0, |(_, n)| f64::from(*n)))
}

/// How a source's time column reads; see the module documentation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeBase {
    /// GPS seconds of week (s).
    #[default]
    GpsSow,
    /// GPS seconds of week (s) with the GPS week in `week_column`.
    GpsWeekSow,
    /// GPS seconds since 1980-01-06T00:00:00 (s).
    GpsSeconds,
    /// POSIX (Unix) seconds, UTC without leap seconds (s).
    #[serde(alias = "utc_s")]
    UnixS,
    /// POSIX milliseconds.
    #[serde(alias = "utc_ms")]
    UnixMs,
    /// POSIX microseconds.
    UnixUs,
    /// POSIX nanoseconds.
    UnixNs,
}

impl TimeBase {
    /// The key's spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::GpsSow => "gps_sow",
            Self::GpsWeekSow => "gps_week_sow",
            Self::GpsSeconds => "gps_seconds",
            Self::UnixS => "unix_s",
            Self::UnixMs => "unix_ms",
            Self::UnixUs => "unix_us",
            Self::UnixNs => "unix_ns",
        }
    }

    /// Units of the column per second.
    fn units_per_s(self) -> f64 {
        match self {
            Self::UnixMs => 1e3,
            Self::UnixUs => 1e6,
            Self::UnixNs => 1e9,
            _ => 1.0,
        }
    }

    /// True for the POSIX bases (leap seconds applied).
    fn is_posix(self) -> bool {
        matches!(self, Self::UnixS | Self::UnixMs | Self::UnixUs | Self::UnixNs)
    }

    /// True when the conversion needs the scenario's GPS week.
    pub fn needs_gps_week(self) -> bool {
        !matches!(self, Self::GpsSow | Self::GpsWeekSow)
    }

    /// The base of a source from its `time_base` and `week_column` keys (`gps_week_sow` when
    /// only a week column is given, as before the key existed), or the message naming the
    /// key at fault.
    pub fn resolve(base: Option<TimeBase>, week_column: Option<usize>) -> Result<TimeBase, String> {
        match (base, week_column) {
            (None, None) => Ok(Self::GpsSow),
            (None, Some(_)) | (Some(Self::GpsWeekSow), Some(_)) => Ok(Self::GpsWeekSow),
            (Some(Self::GpsWeekSow), None) => {
                Err("'time_base: gps_week_sow' needs 'week_column'".to_string())
            }
            (Some(b), Some(_)) => Err(format!(
                "'week_column' only applies to 'time_base: gps_week_sow' (time_base is {})",
                b.name()
            )),
            (Some(b), None) => Ok(b),
        }
    }
}

/// The run time (s of the scenario week `gps_week`, or of the file's first week `week0` when
/// the scenario has none and the base is `gps_week_sow`) of a time-column value `t` and, for
/// `gps_week_sow`, its week column value. The message says what is wrong with the value.
pub fn to_run_time(
    base: TimeBase,
    t: f64,
    week: Option<f64>,
    gps_week: Option<u32>,
    week0: &mut Option<f64>,
) -> Result<f64, String> {
    let w = gps_week.map(f64::from);
    let run = match base {
        TimeBase::GpsSow => return Ok(t),
        TimeBase::GpsWeekSow => {
            let wk = week.unwrap_or(0.0);
            if !(0.0..=SECONDS_PER_WEEK).contains(&t) {
                return Err(format!("{t} is not a GPS second of week (0 to 604800)"));
            }
            match w {
                Some(w) => t + (wk - w) * SECONDS_PER_WEEK,
                None => t + (wk - *week0.get_or_insert(wk)) * SECONDS_PER_WEEK,
            }
        }
        TimeBase::GpsSeconds => {
            let Some(w) = w else { return Err(no_week(base)) };
            if t < 0.0 {
                return Err(format!("{t} s is before the GPS epoch"));
            }
            t - w * SECONDS_PER_WEEK
        }
        _ => {
            let Some(w) = w else { return Err(no_week(base)) };
            let k = base.units_per_s();
            let leap_s = gps_minus_utc_at_unix_s(t / k)?;
            // u − (epoch + W·604800 − leap) in the column's unit, exact for integer times.
            let origin_s = GPS_EPOCH_UNIX_S as f64 + w * SECONDS_PER_WEEK - leap_s;
            (t - origin_s * k) / k
        }
    };
    if let Some(w) = w {
        if !(0.0..2.0 * SECONDS_PER_WEEK).contains(&run) {
            let weeks = (run / SECONDS_PER_WEEK).floor();
            return Err(format!(
                "time {t} ({}) is in GPS week {}, second {:.3}, not in the scenario's gps_week {w} or \
                 the week after it: set 'gps_week' to the week of the drive's start",
                base.name(),
                w + weeks,
                run - weeks * SECONDS_PER_WEEK,
            ));
        }
    }
    debug_assert!(!base.is_posix() || w.is_some());
    Ok(run)
}

fn no_week(base: TimeBase) -> String {
    format!(
        "'time_base: {}' needs the scenario's 'gps_week' (the week the run counts seconds in)",
        base.name()
    )
}

/// Reads the time column(s) of one source and converts them to the run time.
#[derive(Debug, Clone)]
pub(crate) struct TimeColumns {
    base: TimeBase,
    time: usize,
    week: Option<usize>,
    gps_week: Option<u32>,
    week0: Option<f64>,
}

impl TimeColumns {
    /// The columns `time` (and `week`, for `gps_week_sow`) read in `base`; `gps_week` is the
    /// scenario's week (`None` when unknown).
    pub(crate) fn new(base: TimeBase, time: usize, week: Option<usize>, gps_week: Option<u32>) -> Self {
        Self { base, time, week, gps_week, week0: None }
    }

    /// The largest column index read.
    pub(crate) fn max_col(&self) -> usize {
        self.time.max(self.week.unwrap_or(0))
    }

    /// The run time (s) of the current line of `l` (no source offset applied).
    pub(crate) fn read(&mut self, l: &LineReader) -> Result<f64, ReadError> {
        let t = l.f64(self.time, "time")?;
        if self.base == TimeBase::GpsSow {
            return Ok(t);
        }
        let week = match self.week {
            Some(c) => {
                let wk = l.f64(c, "week")?;
                if wk < 0.0 || wk.fract() != 0.0 {
                    return Err(l.field_error("week", format!("not a GPS week number: \"{}\"", l.token(c))));
                }
                Some(wk)
            }
            None => None,
        };
        to_run_time(self.base, t, week, self.gps_week, &mut self.week0).map_err(|m| l.field_error("time", m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// POSIX time of a UTC date at midnight, from `date -u -d … +%s` (GNU coreutils).
    const UTC_2017_01_01: f64 = 1_483_228_800.0;
    const UTC_2015_07_01: f64 = 1_435_708_800.0;

    #[test]
    fn time_base_leap_seconds_against_published_values() {
        // IERS Bulletin C / USNO: GPS − UTC = 18 s since 2017-01-01, 17 s from 2015-07-01,
        // 16 s from 2012-07-01, 15 s from 2009-01-01, 14 s from 2006-01-01, 13 s from
        // 1999-01-01, 0 s at the GPS epoch, 1 s from 1981-07-01.
        let at = |u: f64| gps_minus_utc_at_unix_s(u).unwrap_or(f64::NAN);
        assert_eq!(at(UTC_2017_01_01), 18.0);
        assert_eq!(at(UTC_2017_01_01 - 1.0), 17.0);
        assert_eq!(at(UTC_2015_07_01), 17.0);
        assert_eq!(at(UTC_2015_07_01 - 1.0), 16.0);
        assert_eq!(at(1_341_100_800.0 - 1.0), 15.0); // 2012-06-30T23:59:59
        assert_eq!(at(1_230_768_000.0), 15.0); // 2009-01-01
        assert_eq!(at(1_214_092_800.0), 14.0); // 2008-06-22 (the Kingston drive)
        assert_eq!(at(1_136_073_600.0 - 1.0), 13.0); // 2005-12-31T23:59:59
        assert_eq!(at(315_964_800.0), 0.0);
        assert_eq!(at(362_793_600.0), 1.0);
        assert_eq!(at(1.9e9), 18.0);
        assert!(gps_minus_utc_at_unix_s(315_964_799.0).is_err());
        assert!(gps_minus_utc_at_unix_s(2.1e9).is_err());
        // The table agrees with the RTKLIB reader's, which is keyed by date.
        assert_eq!(super::super::rtklib::gps_minus_utc_s(2016, 12, 31).ok(), Some(17.0));
    }

    #[test]
    fn time_base_conversions_match_published_instants() {
        let mut w0 = None;
        // GPS week 2048 began at 2019-04-07T00:00:00 GPS = 2019-04-06T23:59:42 UTC
        // (the second week-number rollover, GPS − UTC = 18 s), POSIX 1 554 595 182.
        let t = to_run_time(TimeBase::UnixS, 1_554_595_182.5, None, Some(2048), &mut w0);
        assert_eq!(t, Ok(0.5));
        let t = to_run_time(TimeBase::UnixMs, 1_554_595_182_500.0, None, Some(2047), &mut w0);
        assert_eq!(t, Ok(604_800.5));
        let t = to_run_time(TimeBase::UnixNs, 1_554_595_182_500_000_000.0, None, Some(2048), &mut w0);
        assert!(t.as_ref().is_ok_and(|t| (t - 0.5).abs() < 1e-6), "{t:?}");
        let t = to_run_time(TimeBase::UnixUs, 1_554_595_182_500_000.0, None, Some(2048), &mut w0);
        assert_eq!(t, Ok(0.5));
        // GPS week 1485 began at 2008-06-22T00:00:00 GPS = 2008-06-21T23:59:46 UTC (14 s).
        let t = to_run_time(TimeBase::UnixMs, 1_214_244_930_000.0, None, Some(1485), &mut w0);
        assert_eq!(t, Ok(152_144.0));
        let t = to_run_time(TimeBase::GpsSeconds, 1485.0 * 604_800.0 + 152_144.25, None, Some(1485), &mut w0);
        assert_eq!(t, Ok(152_144.25));
        let t = to_run_time(TimeBase::GpsWeekSow, 10.0, Some(1486.0), Some(1485), &mut w0);
        assert_eq!(t, Ok(604_810.0));
        assert_eq!(to_run_time(TimeBase::GpsSow, 42.0, None, None, &mut w0), Ok(42.0));
        // Without a scenario week, gps_week_sow counts from the first week of the file.
        let mut w0 = None;
        assert_eq!(to_run_time(TimeBase::GpsWeekSow, 5.0, Some(2000.0), None, &mut w0), Ok(5.0));
        assert_eq!(to_run_time(TimeBase::GpsWeekSow, 5.0, Some(2001.0), None, &mut w0), Ok(604_805.0));
    }

    #[test]
    fn time_base_errors_name_the_week_and_the_key() {
        let mut w0 = None;
        let e = to_run_time(TimeBase::UnixMs, 1_554_595_182_500.0, None, Some(2000), &mut w0);
        let e = e.err().unwrap_or_default();
        assert!(e.contains("GPS week 2048") && e.contains("gps_week 2000") && e.contains("unix_ms"), "{e}");
        let e = to_run_time(TimeBase::UnixS, 1.5e9, None, None, &mut w0).err().unwrap_or_default();
        assert!(e.contains("needs the scenario's 'gps_week'"), "{e}");
        let e = to_run_time(TimeBase::GpsWeekSow, 700_000.0, Some(1.0), Some(1), &mut w0);
        assert!(e.err().unwrap_or_default().contains("not a GPS second of week"));
        assert!(to_run_time(TimeBase::UnixS, 1.0e8, None, Some(1), &mut w0).is_err());
        assert_eq!(TimeBase::resolve(None, Some(0)), Ok(TimeBase::GpsWeekSow));
        assert!(TimeBase::resolve(Some(TimeBase::GpsWeekSow), None)
            .err()
            .unwrap_or_default()
            .contains("week_column"));
        assert!(TimeBase::resolve(Some(TimeBase::UnixMs), Some(0)).is_err());
        let b: TimeBase = crate::yaml::from_str("utc_ms").unwrap_or_default();
        assert_eq!(b, TimeBase::UnixMs);
    }
}

//! RTKLIB `.pos` solution files.
//!
//! - Header lines start with `%`; the last one before the data names the columns, its first
//!   name being the time system (`GPST`, `UTC` or `JST`).
//! - Time is either `YYYY/MM/DD HH:MM:SS.sss` or `week sow`. Dates are converted to GPS week
//!   and seconds of week; UTC (and JST = UTC + 9 h) add the GPS−UTC leap seconds from the
//!   table in [`gps_minus_utc_s`] (1980 to 2035; 18 s since 2017-01-01).
//! - Columns are found by name: geodetic `latitude(deg) longitude(deg) height(m) Q ns sdn sde
//!   sdu sdne sdeu sdun age ratio [vn ve vu sdvn sdve sdvu sdvne sdveu sdvun]`, velocities ENU
//!   (converted to NED here), or ECEF `x-ecef(m) y-ecef(m) z-ecef(m) Q ns sdx sdy sdz sdxy sdyz
//!   sdzx …` (converted to geodetic, the covariance rotated to NED; ECEF velocities `vx vy vz`
//!   are rotated to NED). Latitude/longitude in d°m′s″ and ENU baselines are not supported.
//! - [`RtkEpoch::t_s`] is the seconds of week of the file's first week, continued across a
//!   week rollover (`sow + (week − first week)·604800`), so it stays monotonic.

use std::path::Path;

use ins_models::earth::{c_ne, ecef_to_geodetic};
use ins_models::types::Geodetic;
use nalgebra::{Matrix3, Vector3};

use super::error::ReadError;
use super::text::{LineReader, TextOptions, TimeOrder};

use super::time_base::gps_minus_utc_at_unix_s;
pub use super::time_base::SECONDS_PER_WEEK;

/// Time system of a `.pos` file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RtkTimeSystem {
    /// GPS time.
    Gpst,
    /// UTC (leap seconds added on read).
    Utc,
    /// Japan standard time, UTC + 9 h.
    Jst,
}

/// Position representation of a `.pos` file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RtkCoordinates {
    /// Latitude, longitude (deg), height (m).
    Geodetic,
    /// ECEF x, y, z (m).
    Ecef,
}

/// One solution epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RtkEpoch {
    /// GPS week.
    pub week: u32,
    /// GPS seconds of week.
    pub sow: f64,
    /// Seconds of the file's first week (continued across rollovers).
    pub t_s: f64,
    /// Position, height as in the file.
    pub pos: Geodetic,
    /// Quality flag Q (1 fix, 2 float, 3 SBAS, 4 DGPS, 5 single, 6 PPP).
    pub quality: u8,
    /// Number of satellites.
    pub ns: u32,
    /// Position 1σ north, east, down (m), as in the file (not floored).
    pub pos_std_m: Vector3<f64>,
    /// Velocity NED (m/s), if the file has velocity columns.
    pub vel_n: Option<Vector3<f64>>,
    /// Velocity 1σ NED (m/s), if present.
    pub vel_std_mps: Option<Vector3<f64>>,
    /// Line of the file (1-based).
    pub line: usize,
}

/// A parsed `.pos` file.
#[derive(Debug, Clone, PartialEq)]
pub struct RtkPosFile {
    /// Time system of the header.
    pub time_system: RtkTimeSystem,
    /// Position representation.
    pub coordinates: RtkCoordinates,
    /// GPS week of the first epoch (0 for an empty file).
    pub first_week: u32,
    /// The epochs, strictly increasing in time.
    pub epochs: Vec<RtkEpoch>,
}

/// GPS − UTC (s) at a UTC date, 1980-01-06 to 2035-12-31 (the table of
/// [`super::time_base::gps_minus_utc_at_unix_s`]).
pub fn gps_minus_utc_s(year: i32, month: u32, day: u32) -> Result<f64, String> {
    let unix_s = days_from_civil(year, month, day) as f64 * 86_400.0;
    gps_minus_utc_at_unix_s(unix_s).map_err(|_| {
        format!("UTC date {year:04}-{month:02}-{day:02} is outside the leap-second table (1980 to 2035)")
    })
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm).
fn days_from_civil(y: i32, m: u32, d: u32) -> i64 {
    let y = i64::from(y) - i64::from(m <= 2);
    let era = if y >= 0 { y } else { y - 399 } / 400;
    let yoe = y - era * 400;
    let m = i64::from(m);
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + i64::from(d) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// GPS week and seconds of week of a calendar date and time expressed in GPS time.
pub fn gps_week_sow(year: i32, month: u32, day: u32, hour: u32, minute: u32, second: f64) -> (i64, f64) {
    // GPS epoch 1980-01-06 is day 3657 after 1970-01-01.
    let days = days_from_civil(year, month, day) - 3657;
    let secs_of_day = f64::from(hour) * 3600.0 + f64::from(minute) * 60.0 + second;
    let mut week = days.div_euclid(7);
    let mut sow = (days.rem_euclid(7) as f64) * 86_400.0 + secs_of_day;
    if sow >= SECONDS_PER_WEEK {
        sow -= SECONDS_PER_WEEK;
        week += 1;
    } else if sow < 0.0 {
        sow += SECONDS_PER_WEEK;
        week -= 1;
    }
    (week, sow)
}

/// Parse `YYYY/MM/DD` and `HH:MM:SS.sss` (also accepts `-` in the date).
fn parse_date_time(date: &str, time: &str) -> Result<(i32, u32, u32, u32, u32, f64), String> {
    let bad = || format!("not a date and time: \"{date} {time}\" (expected YYYY/MM/DD HH:MM:SS.sss)");
    let mut d = date.split(['/', '-']);
    let y: i32 = d.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
    let mo: u32 = d.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
    let da: u32 = d.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
    let mut t = time.split(':');
    let h: u32 = t.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
    let mi: u32 = t.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
    let s: f64 = t.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
    if d.next().is_some()
        || t.next().is_some()
        || !(1..=12).contains(&mo)
        || !(1..=31).contains(&da)
        || h > 24
        || mi > 59
        || !(0.0..61.0).contains(&s)
    {
        return Err(bad());
    }
    Ok((y, mo, da, h, mi, s))
}

/// Column indices (data-token indices) found in the header.
#[derive(Debug, Default)]
struct Columns {
    coordinates: Option<RtkCoordinates>,
    p: [Option<usize>; 3],
    q: Option<usize>,
    ns: Option<usize>,
    sd: [Option<usize>; 6],
    v: [Option<usize>; 3],
    sdv: [Option<usize>; 6],
}

impl Columns {
    fn min_len(&self) -> usize {
        let all = self.p.iter().chain(self.sd.iter()).chain(self.v.iter()).chain(self.sdv.iter());
        all.chain([&self.q, &self.ns]).flatten().copied().max().map_or(0, |m| m + 1)
    }
}

/// Parse the column-name header line (without the leading `%`).
fn parse_header(names: &str) -> Result<(RtkTimeSystem, Columns), String> {
    let toks: Vec<&str> = names.split_ascii_whitespace().collect();
    let ts = match toks.first().map(|s| s.to_ascii_uppercase()) {
        Some(s) if s == "GPST" => RtkTimeSystem::Gpst,
        Some(s) if s == "UTC" => RtkTimeSystem::Utc,
        Some(s) if s == "JST" => RtkTimeSystem::Jst,
        other => {
            return Err(format!(
                "unsupported time system {:?} in the column header (expected GPST, UTC or JST)",
                other.unwrap_or_default()
            ))
        }
    };
    let mut c = Columns::default();
    // Header name k (k ≥ 1) is data token k + 1: the time takes two tokens.
    for (k, name) in toks.iter().enumerate().skip(1) {
        let key = name.split('(').next().unwrap_or("").to_ascii_lowercase();
        let idx = k + 1;
        match key.as_str() {
            "latitude" | "longitude" if name.contains('\'') || name.contains("d'") => {
                return Err(format!("unsupported position format {name} (d°m′s″); write degrees"))
            }
            "e-baseline" | "n-baseline" | "u-baseline" => {
                return Err(format!(
                    "unsupported position format {name} (ENU baseline); write geodetic or ECEF"
                ))
            }
            "latitude" => {
                c.coordinates = Some(RtkCoordinates::Geodetic);
                c.p[0] = Some(idx);
            }
            "longitude" => c.p[1] = Some(idx),
            "height" => c.p[2] = Some(idx),
            "x-ecef" => {
                c.coordinates = Some(RtkCoordinates::Ecef);
                c.p[0] = Some(idx);
            }
            "y-ecef" => c.p[1] = Some(idx),
            "z-ecef" => c.p[2] = Some(idx),
            "q" => c.q = Some(idx),
            "ns" => c.ns = Some(idx),
            "sdn" | "sdx" => c.sd[0] = Some(idx),
            "sde" | "sdy" => c.sd[1] = Some(idx),
            "sdu" | "sdz" => c.sd[2] = Some(idx),
            "sdne" | "sdxy" => c.sd[3] = Some(idx),
            "sdeu" | "sdyz" => c.sd[4] = Some(idx),
            "sdun" | "sdzx" => c.sd[5] = Some(idx),
            "vn" | "vx" | "vx-ecef" => c.v[0] = Some(idx),
            "ve" | "vy" | "vy-ecef" => c.v[1] = Some(idx),
            "vu" | "vz" | "vz-ecef" => c.v[2] = Some(idx),
            "sdvn" | "sdvx" => c.sdv[0] = Some(idx),
            "sdve" | "sdvy" => c.sdv[1] = Some(idx),
            "sdvu" | "sdvz" => c.sdv[2] = Some(idx),
            "sdvne" | "sdvxy" => c.sdv[3] = Some(idx),
            "sdveu" | "sdvyz" => c.sdv[4] = Some(idx),
            "sdvun" | "sdvzx" => c.sdv[5] = Some(idx),
            _ => {}
        }
    }
    if c.coordinates.is_none() || c.p.iter().any(Option::is_none) {
        return Err("the column header has no 'latitude(deg) longitude(deg) height(m)' nor \
                    'x-ecef(m) y-ecef(m) z-ecef(m)' columns"
            .to_string());
    }
    if c.q.is_none() || c.sd[..3].iter().any(Option::is_none) {
        return Err("the column header lacks the 'Q' or the standard-deviation columns".to_string());
    }
    if c.v.iter().any(Option::is_some) && c.v.iter().any(Option::is_none) {
        return Err("the column header has only some of the velocity columns".to_string());
    }
    Ok((ts, c))
}

/// RTKLIB "signed square root" of a covariance back to the covariance.
fn signed_sq(x: f64) -> f64 {
    if x < 0.0 {
        -x * x
    } else {
        x * x
    }
}

/// Covariance from RTKLIB's (sdx, sdy, sdz, sdxy, sdyz, sdzx).
fn covariance(sd: &[f64; 6]) -> Matrix3<f64> {
    let (xx, yy, zz) = (sd[0] * sd[0], sd[1] * sd[1], sd[2] * sd[2]);
    let (xy, yz, zx) = (signed_sq(sd[3]), signed_sq(sd[4]), signed_sq(sd[5]));
    Matrix3::new(xx, xy, zx, xy, yy, yz, zx, yz, zz)
}

/// The text options of an RTKLIB `.pos` file (no comment prefix: `%` lines are headers).
pub(crate) fn text_options() -> TextOptions {
    TextOptions { comment_prefix: String::new(), ..TextOptions::default() }
}

/// Read an RTKLIB `.pos` file.
pub fn read_rtklib_pos(path: &Path) -> Result<RtkPosFile, ReadError> {
    read_rtklib_pos_from(LineReader::open(path, text_options())?)
}

/// Parses the epochs of an RTKLIB `.pos` file one at a time (the `%` header lines on the
/// way; any text options).
#[derive(Debug, Default)]
pub(crate) struct RtkParser {
    header: Option<(RtkTimeSystem, Columns)>,
    header_err: Option<(usize, String)>,
    order: TimeOrder,
    first_week: Option<u32>,
    sd: [f64; 6],
    sdv: [f64; 6],
}

impl RtkParser {
    /// The next epoch of `l`, `None` at the end of the file (an error there if the file has
    /// no valid column header).
    pub(crate) fn next(&mut self, l: &mut LineReader) -> Result<Option<RtkEpoch>, ReadError> {
        loop {
            if !l.next_raw_line()? {
                return self.check_end(l.file()).map(|_| None);
            }
            let text = l.text().trim();
            if text.is_empty() {
                continue;
            }
            if let Some(rest) = text.strip_prefix('%') {
                // Candidate column header: a '%' line whose first word is a time system and that
                // names position columns. Other '%' lines (program, options) are ignored.
                let first = rest.split_ascii_whitespace().next().unwrap_or("");
                let looks_like_columns =
                    rest.contains("latitude") || rest.contains("ecef") || rest.contains("baseline");
                if looks_like_columns {
                    match parse_header(rest) {
                        Ok(h) => {
                            self.header = Some(h);
                            self.header_err = None;
                        }
                        Err(m) => self.header_err = Some((l.line(), m)),
                    }
                } else if first.eq_ignore_ascii_case("gpst") || first.eq_ignore_ascii_case("utc") {
                    self.header_err = Some((l.line(), "the column header names no position columns".into()));
                }
                continue;
            }
            if let Some((line, m)) = self.header_err.take() {
                return Err(ReadError::line(l.file(), line, m));
            }
            let Some((ts, cols)) = self.header.as_ref() else {
                return Err(l.error(
                    "data before any RTKLIB column header ('%  GPST  latitude(deg) longitude(deg) height(m) Q ns …')",
                ));
            };
            l.tokenize_current();
            l.require_columns(cols.min_len().max(2))?;
            // Time.
            let (week, sow) = if l.token(0).contains('/')
                || (l.token(0).contains('-') && l.token(1).contains(':'))
            {
                let (y, mo, d, h, mi, s) =
                    parse_date_time(l.token(0), l.token(1)).map_err(|m| l.field_error("time", m))?;
                let (shift, leap) = match ts {
                    RtkTimeSystem::Gpst => (0.0, 0.0),
                    RtkTimeSystem::Utc => {
                        (0.0, gps_minus_utc_s(y, mo, d).map_err(|m| l.field_error("time", m))?)
                    }
                    RtkTimeSystem::Jst => {
                        (-9.0 * 3600.0, gps_minus_utc_s(y, mo, d).map_err(|m| l.field_error("time", m))?)
                    }
                };
                let (w, s0) = gps_week_sow(y, mo, d, h, mi, s + shift + leap);
                let w = u32::try_from(w)
                    .map_err(|_| l.field_error("time", "date before the GPS epoch (1980-01-06)"))?;
                (w, s0)
            } else {
                let w = l.f64(0, "week")?;
                let s = l.f64(1, "sow")?;
                if w < 0.0 || w.fract() != 0.0 || w > 1.0e5 {
                    return Err(l.field_error("week", format!("not a GPS week number: \"{}\"", l.token(0))));
                }
                if !(0.0..SECONDS_PER_WEEK + 1.0).contains(&s) {
                    return Err(l.field_error("sow", format!("seconds of week out of range: {s}")));
                }
                if *ts != RtkTimeSystem::Gpst {
                    return Err(l.field_error("time", "week/seconds-of-week time is only supported in GPST"));
                }
                (w as u32, s)
            };
            let w0 = *self.first_week.get_or_insert(week);
            let t_s = sow + (f64::from(week) - f64::from(w0)) * SECONDS_PER_WEEK;
            self.order.check(l.file(), l.line(), t_s)?;

            let get = |i: Option<usize>, name: &str| -> Result<f64, ReadError> {
                match i {
                    Some(i) => l.f64(i, name),
                    None => Ok(0.0),
                }
            };
            let p = [get(cols.p[0], "p0")?, get(cols.p[1], "p1")?, get(cols.p[2], "p2")?];
            let qf = get(cols.q, "Q")?;
            if !(0.0..=255.0).contains(&qf) || qf.fract() != 0.0 {
                return Err(
                    l.field_error("Q", format!("not a quality flag: \"{}\"", l.token(cols.q.unwrap_or(0))))
                );
            }
            let ns = get(cols.ns, "ns")?;
            let names_sd = ["sd0", "sd1", "sd2", "sd3", "sd4", "sd5"];
            let sd = &mut self.sd;
            for ((slot, col), name) in sd.iter_mut().zip(cols.sd).zip(names_sd) {
                *slot = get(col, name)?;
            }
            for (k, v) in sd.iter().take(3).enumerate() {
                if *v < 0.0 {
                    return Err(l.field_error(names_sd[k], format!("negative standard deviation {v}")));
                }
            }
            let has_vel = cols.v[0].is_some();
            let v = if has_vel {
                Some(Vector3::new(get(cols.v[0], "vel0")?, get(cols.v[1], "vel1")?, get(cols.v[2], "vel2")?))
            } else {
                None
            };
            let has_sdv = cols.sdv[..3].iter().all(Option::is_some);
            if has_sdv {
                for (slot, col) in self.sdv.iter_mut().zip(cols.sdv) {
                    *slot = get(col, "sdv")?;
                }
            }
            let (pos, pos_std, vel_n, vel_std) = match cols.coordinates {
                Some(RtkCoordinates::Ecef) => {
                    let r = Vector3::new(p[0], p[1], p[2]);
                    if r.norm() < 1.0e6 {
                        return Err(l.error(format!("ECEF position {r:?} is not near the Earth's surface")));
                    }
                    let pos = ecef_to_geodetic(&r);
                    let c_en = c_ne(pos.lat_rad, pos.lon_rad).transpose();
                    let pn = c_en * covariance(sd) * c_en.transpose();
                    let std = Vector3::new(
                        pn[(0, 0)].max(0.0).sqrt(),
                        pn[(1, 1)].max(0.0).sqrt(),
                        pn[(2, 2)].max(0.0).sqrt(),
                    );
                    let vel = v.map(|v| c_en * v);
                    let vstd = has_sdv.then(|| {
                        let vn = c_en * covariance(&self.sdv) * c_en.transpose();
                        Vector3::new(
                            vn[(0, 0)].max(0.0).sqrt(),
                            vn[(1, 1)].max(0.0).sqrt(),
                            vn[(2, 2)].max(0.0).sqrt(),
                        )
                    });
                    (pos, std, vel, vstd)
                }
                _ => {
                    if !(-90.0..=90.0).contains(&p[0]) || !(-360.0..=360.0).contains(&p[1]) {
                        return Err(l.error(format!("latitude/longitude out of range: {} {}", p[0], p[1])));
                    }
                    let pos = Geodetic::from_deg(p[0], p[1], p[2]);
                    let std = Vector3::new(sd[0], sd[1], sd[2]);
                    // RTKLIB velocities are ENU-named (vn, ve, vu): up → down.
                    let vel = v.map(|v| Vector3::new(v[0], v[1], -v[2]));
                    let vstd = has_sdv
                        .then(|| Vector3::new(self.sdv[0].abs(), self.sdv[1].abs(), self.sdv[2].abs()));
                    (pos, std, vel, vstd)
                }
            };
            return Ok(Some(RtkEpoch {
                week,
                sow,
                t_s,
                pos,
                quality: qf as u8,
                ns: if ns >= 0.0 { ns as u32 } else { 0 },
                pos_std_m: pos_std,
                vel_n,
                vel_std_mps: vel_std,
                line: l.line(),
            }));
        }
    }

    /// At the end of the file: the time system and the columns of the header, or the error
    /// of a missing or invalid one.
    fn check_end(&self, file: &Path) -> Result<(RtkTimeSystem, &Columns), ReadError> {
        if let Some((line, m)) = &self.header_err {
            return Err(ReadError::line(file, *line, m.clone()));
        }
        match &self.header {
            Some((ts, cols)) => Ok((*ts, cols)),
            None => {
                Err(ReadError::file(file, "no RTKLIB column header line ('%  GPST  latitude(deg) …') found"))
            }
        }
    }
}

/// Read an RTKLIB `.pos` solution from an open [`LineReader`] (any text options; `%` lines
/// are handled here).
pub fn read_rtklib_pos_from(mut l: LineReader) -> Result<RtkPosFile, ReadError> {
    let mut p = RtkParser::default();
    let epochs = std::iter::from_fn(|| p.next(&mut l).transpose()).collect::<Result<Vec<_>, _>>()?;
    let (time_system, cols) = p.check_end(l.file())?;
    Ok(RtkPosFile {
        time_system,
        coordinates: cols.coordinates.unwrap_or(RtkCoordinates::Geodetic),
        first_week: p.first_week.unwrap_or(0),
        epochs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mem(text: &str) -> LineReader {
        LineReader::from_reader(
            Path::new("mem.pos"),
            Box::new(std::io::Cursor::new(text.to_string())),
            TextOptions { comment_prefix: String::new(), ..TextOptions::default() },
        )
    }

    #[test]
    fn readers_rtklib_gps_time() {
        // 2025-07-08 (a Tuesday) 19:34:18.499 GPST = week 2374, sow 243258.499.
        let (w, s) = gps_week_sow(2025, 7, 8, 19, 34, 18.499);
        assert_eq!(w, 2374);
        assert!((s - 243_258.499).abs() < 1e-6);
        assert_eq!(gps_week_sow(1980, 1, 6, 0, 0, 0.0), (0, 0.0));
        // Kingston 2008-06-23 = week 1485.
        assert_eq!(gps_week_sow(2008, 6, 23, 18, 15, 43.0).0, 1485);
        assert_eq!(gps_minus_utc_s(2016, 12, 31).ok(), Some(17.0));
        assert_eq!(gps_minus_utc_s(2017, 1, 1).ok(), Some(18.0));
        assert_eq!(gps_minus_utc_s(2006, 1, 1).ok(), Some(14.0));
        assert_eq!(gps_minus_utc_s(2005, 12, 31).ok(), Some(13.0));
        assert_eq!(gps_minus_utc_s(2030, 6, 1).ok(), Some(18.0));
        assert_eq!(gps_minus_utc_s(1990, 1, 1).ok(), Some(6.0));
        assert!(gps_minus_utc_s(1979, 1, 1).is_err());
    }

    const HDR: &str = "% program   : RTKPOST\n\
        %  UTC                   latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   sde(m)   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio\n";

    #[test]
    fn readers_rtklib_utc_and_errors() {
        let text = format!(
            "{HDR}2025/07/08 19:33:60.499   40.0966268 -105.1474483 1601.474 1 21 0.0 0.01 0.02 0 0 0 0 0\n\
             2025/07/08 19:34:00.749   40.0966268 -105.1474483 1601.476 2 21 0.01 0.01 0.02 0 0 0 0 0\n"
        );
        let f = read_rtklib_pos_from(mem(&text)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(f.time_system, RtkTimeSystem::Utc);
        assert_eq!(f.epochs.len(), 2);
        // 19:34:00.499 UTC + 18 s = 19:34:18.499 GPST.
        assert!((f.epochs[0].sow - 243_258.499).abs() < 1e-6);
        assert_eq!(f.epochs[1].quality, 2);
        assert!(f.epochs[0].vel_n.is_none());

        let dup = format!(
            "{HDR}2025/07/08 19:34:00 40 -105 1 1 5 1 1 1 0 0 0 0 0\n2025/07/08 19:34:00 40 -105 1 1 5 1 1 1 0 0 0 0 0\n"
        );
        let e = read_rtklib_pos_from(mem(&dup)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("mem.pos:4") && e.contains("duplicate"), "{e}");
        let bad = format!("{HDR}2025/07/08 19:34:00 40 -105 x 1 5 1 1 1 0 0 0 0 0\n");
        let e = read_rtklib_pos_from(mem(&bad)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains(":3:") && e.contains("not a number"), "{e}");
        let short = format!("{HDR}2025/07/08 19:34:00 40 -105 1 1 5\n");
        let e = read_rtklib_pos_from(mem(&short)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("too few columns"), "{e}");
        let e = read_rtklib_pos_from(mem("2374 1.0 40 -105 1\n"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("before any RTKLIB column header"), "{e}");
        let dms = "%  GPST latitude(d'\") longitude(d'\") height(m) Q ns sdn(m) sde(m) sdu(m)\n2374 1.0 40 0 0 -105 0 0 1 1 5 1 1 1\n";
        let e = read_rtklib_pos_from(mem(dms)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("unsupported"), "{e}");
    }

    #[test]
    fn readers_rtklib_ecef_week_sow() {
        let pos = Geodetic::from_deg(40.0, -105.0, 1600.0);
        let r = ins_models::earth::geodetic_to_ecef(&pos);
        let text = format!(
            "%  GPST          x-ecef(m)      y-ecef(m)      z-ecef(m)   Q  ns   sdx(m)   sdy(m)   sdz(m)  sdxy(m)  sdyz(m)  sdzx(m) age(s)  ratio\n\
             2374 604799.750 {:.4} {:.4} {:.4} 1 20 0.01 0.02 0.03 0 0 0 0 0\n\
             2375 0.000 {:.4} {:.4} {:.4} 1 20 0.01 0.02 0.03 0 0 0 0 0\n",
            r.x, r.y, r.z, r.x, r.y, r.z
        );
        let f = read_rtklib_pos_from(mem(&text)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(f.coordinates, RtkCoordinates::Ecef);
        assert_eq!(f.first_week, 2374);
        assert!((f.epochs[1].t_s - 604_800.0).abs() < 1e-9);
        let p = f.epochs[0].pos;
        assert!((p.lat_rad.to_degrees() - 40.0).abs() < 1e-8 && (p.h_m - 1600.0).abs() < 1e-3);
        // Diagonal ECEF covariance rotated to NED keeps the total variance.
        let s = f.epochs[0].pos_std_m;
        assert!((s.norm_squared() - (1e-4 + 4e-4 + 9e-4)).abs() < 1e-9);
    }
}

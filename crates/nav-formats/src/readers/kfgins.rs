//! KF-GINS text formats (i2Nav-WHU/KF-GINS, KF-GINS-Matlab).
//!
//! - IMU: `t dθx dθy dθz dvx dvy dvz [...]` — read by [`super::imu::ImuReader`].
//! - GNSS, 7 columns: `t lat lon h σN σE σD` (s, deg, deg, m ellipsoidal, m).
//! - GNSS, 13 columns: `t lat lon h σN σE σD vN vE vD σvN σvE σvD` (velocity NED, m/s).
//!
//!   Verified against the sources: KF-GINS-Matlab `GNSSUpdate.m` takes the position std from
//!   `gnssdata(5:7)`, the velocity from `gnssdata(8:10)` and its std from `gnssdata(11:13)`
//!   (1-based), and the real 13-column file `dataset2/GNSS-POSVEL.txt` (mirrored in
//!   zhouxinyu0902/KF-GINS-Matlab `dataset2/input/GNSS-POSVEL.txt`) has columns 4–6 (0-based)
//!   steady at 0.010 0.011 0.054 m (stds) and columns 7–9 varying as velocities
//!   (e.g. −1.5 m/s while driving). The C++ KF-GINS `GnssFileLoader` reads the std from
//!   0-based columns 4–6 for a 7-column line but 7–9 otherwise, which on that file would take
//!   the velocities as stds; the C++ program never reads GNSS velocity. This reader follows the
//!   data and the Matlab version.
//! - Reference / output `.nav`: `week sow lat lon h vN vE vD roll pitch yaw` (deg, m, m/s, deg),
//!   11 columns (week is 0 in KF-GINS's own files).

use ins_models::types::{Geodetic, ReferencePoint};
use nalgebra::Vector3;

use super::error::ReadError;
use super::rtklib::SECONDS_PER_WEEK;
use super::sources::GnssSource;
use super::text::{LineReader, TimeOrder};
use super::time_base::{TimeBase, TimeColumns};
use super::RawFix;

const GNSS_NAMES: [&str; 13] = [
    "time", "lat", "lon", "height", "std_n", "std_e", "std_d", "vel_n", "vel_e", "vel_d", "std_vn", "std_ve",
    "std_vd",
];

/// Parses the data lines of a KF-GINS GNSS file one at a time (7 or 13 columns; all lines
/// must have the layout of the first); the time column is read in the source's time base.
#[derive(Debug)]
pub(crate) struct GnssParser {
    order: TimeOrder,
    layout: Option<(usize, usize)>,
    v: [f64; 13],
    time: TimeColumns,
}

impl Default for GnssParser {
    fn default() -> Self {
        Self {
            order: TimeOrder::default(),
            layout: None,
            v: [0.0; 13],
            time: TimeColumns::new(TimeBase::GpsSow, 0, None, None),
        }
    }
}

impl GnssParser {
    /// The parser of a KF-GINS GNSS file described by `src` (its time base and week).
    pub(crate) fn new(src: &GnssSource) -> Self {
        Self { time: TimeColumns::new(src.resolved_time_base(), 0, None, src.gps_week), ..Self::default() }
    }

    /// The next fix of `l`, `None` at the end of the file.
    pub(crate) fn next(&mut self, l: &mut LineReader) -> Result<Option<RawFix>, ReadError> {
        if !l.next_record()? {
            return Ok(None);
        }
        let v = &mut self.v;
        let n = l.len();
        if n != 7 && n != 13 {
            return Err(l.error(format!(
                "a KF-GINS GNSS line has 7 columns (t lat lon h σN σE σD) or 13 (… vN vE vD σvN σvE σvD); found {n}"
            )));
        }
        let (n0, line0) = *self.layout.get_or_insert((n, l.line()));
        if n != n0 {
            return Err(l.error(format!("{n} columns, but the first data line ({line0}) has {n0}")));
        }
        for (k, slot) in v.iter_mut().take(n).enumerate().skip(1) {
            *slot = l.f64(k, GNSS_NAMES[k])?;
        }
        v[0] = self.time.read(l)?;
        self.order.check(l.file(), l.line(), v[0])?;
        check_lat_lon(l, v[1], v[2])?;
        let std = Vector3::new(v[4], v[5], v[6]);
        check_std(l, &std, &GNSS_NAMES[4..7])?;
        let (vel, vel_std) = if n == 13 {
            let s = Vector3::new(v[10], v[11], v[12]);
            check_std(l, &s, &GNSS_NAMES[10..13])?;
            (Some(Vector3::new(v[7], v[8], v[9])), Some(s))
        } else {
            (None, None)
        };
        Ok(Some(RawFix {
            t: v[0],
            pos: Geodetic::from_deg(v[1], v[2], v[3]),
            std: Some(std),
            vel,
            vel_std,
            quality: None,
            line: l.line(),
        }))
    }
}

/// Read a KF-GINS GNSS file (see [`GnssParser`]).
#[cfg(test)]
pub(crate) fn read_gnss(l: &mut LineReader) -> Result<Vec<RawFix>, ReadError> {
    let mut p = GnssParser::default();
    std::iter::from_fn(|| p.next(l).transpose()).collect()
}

pub(crate) fn check_lat_lon(l: &LineReader, lat_deg: f64, lon_deg: f64) -> Result<(), ReadError> {
    if !(-90.0..=90.0).contains(&lat_deg) {
        return Err(l.field_error("lat", format!("latitude {lat_deg} deg out of [−90, 90]")));
    }
    if !(-360.0..=360.0).contains(&lon_deg) {
        return Err(l.field_error("lon", format!("longitude {lon_deg} deg out of [−360, 360]")));
    }
    Ok(())
}

pub(crate) fn check_std(l: &LineReader, s: &Vector3<f64>, names: &[&str]) -> Result<(), ReadError> {
    for k in 0..3 {
        if s[k] < 0.0 {
            return Err(l.field_error(
                names.get(k).copied().unwrap_or("std"),
                format!("negative standard deviation {}", s[k]),
            ));
        }
    }
    Ok(())
}

const NAV_NAMES: [&str; 11] =
    ["week", "sow", "lat", "lon", "height", "vel_n", "vel_e", "vel_d", "roll", "pitch", "yaw"];

/// Read a KF-GINS `.nav` file. `t_s = sow + (week − first week)·604800`; heights as in the
/// file (the caller applies datum and offset).
pub(crate) fn read_nav(l: &mut LineReader) -> Result<Vec<ReferencePoint>, ReadError> {
    let mut out = Vec::new();
    let mut order = TimeOrder::default();
    let mut week0: Option<f64> = None;
    let mut v = [0.0; 11];
    while l.next_record()? {
        if l.len() < 11 {
            return Err(l.error(format!(
                "too few columns: a KF-GINS .nav line has 11 (week sow lat lon h vN vE vD roll pitch yaw), found {}",
                l.len()
            )));
        }
        for (k, slot) in v.iter_mut().enumerate() {
            *slot = l.f64(k, NAV_NAMES[k])?;
        }
        let w0 = *week0.get_or_insert(v[0]);
        let t = v[1] + (v[0] - w0) * SECONDS_PER_WEEK;
        order.check(l.file(), l.line(), t)?;
        check_lat_lon(l, v[2], v[3])?;
        out.push(ReferencePoint {
            t_s: t,
            pos: Geodetic::from_deg(v[2], v[3], v[4]),
            vel_n: Some(Vector3::new(v[5], v[6], v[7])),
            rpy_rad: Some(Vector3::new(v[8].to_radians(), v[9].to_radians(), wrap_deg(v[10]).to_radians())),
        });
    }
    Ok(out)
}

/// Wrap an angle in degrees to (−180, 180].
pub(crate) fn wrap_deg(a: f64) -> f64 {
    let w = (a + 180.0).rem_euclid(360.0) - 180.0;
    if w == -180.0 {
        180.0
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::readers::text::TextOptions;
    use std::path::Path;

    fn mem(text: &str) -> LineReader {
        LineReader::from_reader(
            Path::new("gnss.txt"),
            Box::new(std::io::Cursor::new(text.to_string())),
            TextOptions::default(),
        )
    }

    #[test]
    fn readers_kfgins_gnss_7_and_13() {
        let mut l = mem("456300.0 30.4447873701 114.4718632047 20.899 0.005 0.004 0.008\n456301 30.44 114.47 21 0 0.1 0.2\n");
        let f = read_gnss(&mut l).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(f.len(), 2);
        assert!((f[0].pos.lat_rad.to_degrees() - 30.4447873701).abs() < 1e-12);
        assert_eq!(f[0].std, Some(Vector3::new(0.005, 0.004, 0.008)));
        assert!(f[0].vel.is_none());
        // First lines of KF-GINS-Matlab dataset2/GNSS-POSVEL.txt.
        let mut l = mem(
            "116450.000000   30.5284656653  114.3557363642 20.65300000 0.01000000 0.01100000 0.05400000 0.01200000 0.03600000 0.12800000 0.03500000 0.04800000 0.16100000\n\
             116465.000000   30.5284626689  114.3557364046 20.63800000 0.01000000 0.01100000 0.05600000 -0.47400000 -0.04100000 -0.04200000 0.03400000 0.04700000 0.15600000\n",
        );
        let f = read_gnss(&mut l).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(f[1].std, Some(Vector3::new(0.010, 0.011, 0.056)));
        assert_eq!(f[1].vel, Some(Vector3::new(-0.474, -0.041, -0.042)));
        assert_eq!(f[1].vel_std, Some(Vector3::new(0.034, 0.047, 0.156)));

        let e = read_gnss(&mut mem("1 30 114 20 1 1\n")).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("gnss.txt:1") && e.contains("found 6"), "{e}");
        let e = read_gnss(&mut mem("1 30 114 20 1 1 1\n1 30 114 20 1 1 1\n")).err().map(|e| e.to_string());
        assert!(e.unwrap_or_default().contains("duplicate"));
        let e = read_gnss(&mut mem("1 30 114 20 1 -1 1\n")).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("std_e") && e.contains("negative"), "{e}");
        let e = read_gnss(&mut mem("1 30 114 20 1 1 nan\n")).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("column 'std_d'"), "{e}");
    }

    #[test]
    fn readers_kfgins_gnss_time_base() {
        let mut src: GnssSource =
            crate::yaml::from_str("format: kfgins\npath: g.txt\ntime_base: gps_seconds\n")
                .unwrap_or_else(|e| panic!("{e}"));
        src.gps_week = Some(2000);
        let mut p = GnssParser::new(&src);
        // 2000 · 604800 + 456300.5 GPS seconds.
        let mut l = mem("1210056300.5 30.44 114.47 20.9 0.005 0.004 0.008\n");
        let f = p.next(&mut l).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(f.map(|f| f.t), Some(456_300.5));
        src.gps_week = None;
        let e = GnssParser::new(&src).next(&mut mem("1210056300.5 30.44 114.47 20.9 0.005 0.004 0.008\n"));
        let e = e.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("gnss.txt:1") && e.contains("needs the scenario's 'gps_week'"), "{e}");
    }

    #[test]
    fn readers_kfgins_nav() {
        let mut l = mem(
            "0    116454.000000 30.5284623915   114.3557363038  21.0190  0.0000   0.0000   -0.0001  -0.22993   0.23987    179.50004 \n\
             0    116454.092896 30.5284623974   114.3557365025  21.0064  -0.0017  -0.0007  0.0036   -0.24944   0.22663    359.47989 \n",
        );
        let r = read_nav(&mut l).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].t_s, 116_454.0);
        let rpy = r[1].rpy_rad.unwrap_or_default();
        assert!((rpy[2].to_degrees() + 0.52011).abs() < 1e-9);
        assert_eq!(r[1].vel_n, Some(Vector3::new(-0.0017, -0.0007, 0.0036)));
        assert!(read_nav(&mut mem("0 1 30 114 20 0 0 0 0 0\n")).is_err());
    }

    #[test]
    fn readers_kfgins_wrap() {
        assert!((wrap_deg(199.7) + 160.3).abs() < 1e-9);
        assert_eq!(wrap_deg(180.0), 180.0);
        assert_eq!(wrap_deg(-180.0), 180.0);
        assert_eq!(wrap_deg(10.0), 10.0);
        assert_eq!(wrap_deg(360.0), 0.0);
    }
}

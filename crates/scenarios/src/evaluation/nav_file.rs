//! Reading back a KF-GINS-layout `.nav` solution (ours or KF-GINS's `KF_GINS_Navresult.nav`,
//! or a KF-GINS truth `.nav`) and the matching `_std` file, for `navfuse eval`.

use super::evaluator::Evaluator;
use super::metrics::Metrics;
use ins_models::types::{Geodetic, ReferencePoint};
use nalgebra::Vector3;
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

/// Errors reading a solution file, naming the file and the line.
#[derive(Debug, thiserror::Error)]
pub enum NavFileError {
    /// The file could not be opened or read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A line does not have the expected layout.
    #[error("{}:{line}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// One epoch of a `.nav` file: `week sow lat lon h vN vE vD roll pitch yaw` (deg, m, m/s,
/// deg in the file; SI here).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavEpoch {
    /// GPS week (first column).
    pub gps_week: u32,
    /// Seconds of week (second column).
    pub t_s: f64,
    /// Position.
    pub pos: Geodetic,
    /// Velocity NED (m/s).
    pub vel_n: Vector3<f64>,
    /// Roll, pitch, yaw (rad).
    pub rpy_rad: Vector3<f64>,
}

impl From<&NavEpoch> for ReferencePoint {
    /// A `.nav` epoch used as a reference (e.g. a KF-GINS truth file).
    fn from(e: &NavEpoch) -> Self {
        ReferencePoint { t_s: e.t_s, pos: e.pos, vel_n: Some(e.vel_n), rpy_rad: Some(e.rpy_rad) }
    }
}

/// One epoch of a `_std` file: `sow σpN σpE σpD σvN σvE σvD σroll σpitch σyaw …` (m, m/s,
/// deg in the file; SI here). Columns after the tenth (the IMU error blocks) are ignored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavStdEpoch {
    /// Seconds of week.
    pub t_s: f64,
    /// Position σ N, E, D (m).
    pub sigma_pos_ned_m: Vector3<f64>,
    /// Velocity σ N, E, D (m/s).
    pub sigma_vel_ned_mps: Vector3<f64>,
    /// Attitude-error σ (rad).
    pub sigma_att_rad: Vector3<f64>,
}

/// Calls `f(line_number, fields)` for every data line of a whitespace-separated text file with
/// at least `min_cols` columns (blank lines and lines starting with `#` or `%` are skipped).
fn for_each_row(
    path: &Path,
    min_cols: usize,
    mut f: impl FnMut(&[f64]) -> Result<(), String>,
) -> Result<(), NavFileError> {
    let io_err = |source| NavFileError::Io { path: path.to_path_buf(), source };
    let mut reader = BufReader::new(File::open(path).map_err(io_err)?);
    let mut line = String::new();
    let mut values: Vec<f64> = Vec::with_capacity(32);
    let mut number = 0;
    loop {
        line.clear();
        if reader.read_line(&mut line).map_err(io_err)? == 0 {
            return Ok(());
        }
        number += 1;
        let text = line.trim();
        if text.is_empty() || text.starts_with('#') || text.starts_with('%') {
            continue;
        }
        let parse_err =
            |message: String| NavFileError::Parse { path: path.to_path_buf(), line: number, message };
        values.clear();
        for field in text.split(|c: char| c.is_whitespace() || c == ',').filter(|s| !s.is_empty()) {
            let v: f64 = field.parse().map_err(|_| parse_err(format!("not a number: {field:?}")))?;
            values.push(v);
        }
        if values.len() < min_cols {
            return Err(parse_err(format!("{} columns, expected at least {min_cols}", values.len())));
        }
        f(&values).map_err(parse_err)?;
    }
}

/// Reads a KF-GINS-layout `.nav` file (11 columns `week sow lat lon h vN vE vD roll pitch yaw`,
/// deg/m/m/s/deg; extra columns ignored), e.g. `solution.nav` or `KF_GINS_Navresult.nav`.
pub fn read_nav_solution(path: &Path) -> Result<Vec<NavEpoch>, NavFileError> {
    let mut out = Vec::new();
    for_each_row(path, 11, |v| {
        if !(v[0].is_finite() && v[0] >= 0.0 && v[0] <= f64::from(u32::MAX) && v[0].fract() == 0.0) {
            return Err(format!("GPS week {} is not a week number", v[0]));
        }
        if !v[1].is_finite() {
            return Err("time is not finite".to_string());
        }
        out.push(NavEpoch {
            // Checked above: a whole number inside the u32 range.
            gps_week: v[0] as u32,
            t_s: v[1],
            pos: Geodetic::from_deg(v[2], v[3], v[4]),
            vel_n: Vector3::new(v[5], v[6], v[7]),
            rpy_rad: Vector3::new(v[8].to_radians(), v[9].to_radians(), v[10].to_radians()),
        });
        Ok(())
    })?;
    Ok(out)
}

/// Reads a KF-GINS-layout `_std` file (at least 10 columns `sow σp×3 σv×3 σatt×3 (deg)`).
pub fn read_nav_std(path: &Path) -> Result<Vec<NavStdEpoch>, NavFileError> {
    let mut out = Vec::new();
    for_each_row(path, 10, |v| {
        out.push(NavStdEpoch {
            t_s: v[0],
            sigma_pos_ned_m: Vector3::new(v[1], v[2], v[3]),
            sigma_vel_ned_mps: Vector3::new(v[4], v[5], v[6]),
            sigma_att_rad: Vector3::new(v[7].to_radians(), v[8].to_radians(), v[9].to_radians()),
        });
        Ok(())
    })?;
    Ok(out)
}

/// Scores a solution read from files against a reference with an [`Evaluator`]. The σ, when
/// given, are matched to the solution epochs by time (within 1 µs); epochs without a match are
/// scored without σ.
pub fn evaluate_nav(
    solution: &[NavEpoch],
    std: Option<&[NavStdEpoch]>,
    reference: Vec<ReferencePoint>,
) -> Metrics {
    const MATCH_S: f64 = 1e-6;
    let mut ev = Evaluator::new(reference);
    let std = std.unwrap_or(&[]);
    let mut j = 0;
    for e in solution {
        while j < std.len() && std[j].t_s < e.t_s - MATCH_S {
            j += 1;
        }
        match std.get(j) {
            Some(s) if (s.t_s - e.t_s).abs() <= MATCH_S => ev.push(
                e.t_s,
                &e.pos,
                &e.vel_n,
                &e.rpy_rad,
                &s.sigma_pos_ned_m,
                &s.sigma_vel_ned_mps,
                &s.sigma_att_rad,
            ),
            _ => ev.push_without_sigma(e.t_s, &e.pos, &e.vel_n, &e.rpy_rad),
        }
    }
    ev.finish()
}

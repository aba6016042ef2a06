//! Error series of a solution against its reference, for the error figures: the solution (read
//! back from `solution.nav` and `solution_std.txt`) interpolated to each reference epoch.

use ins_models::earth::ned_difference;
use ins_models::rotation::wrap_pi;
use ins_models::types::{Geodetic, ReferencePoint};
use scenarios::evaluation::{NavEpoch, NavStdEpoch, DEFAULT_MAX_SOLUTION_GAP_S};

/// Errors (solution − reference) and their 1σ at the reference epochs inside the solution
/// span. Missing values (no reference velocity or attitude, no σ) are NaN.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ErrorSeries {
    /// Reference epochs (s).
    pub t_s: Vec<f64>,
    /// Position error N, E, D (m).
    pub pos_m: [Vec<f64>; 3],
    /// Position 1σ N, E, D (m).
    pub pos_sigma_m: [Vec<f64>; 3],
    /// Velocity error N, E, D (m/s).
    pub vel_mps: [Vec<f64>; 3],
    /// Velocity 1σ N, E, D (m/s).
    pub vel_sigma_mps: [Vec<f64>; 3],
    /// Attitude error roll, pitch, yaw (deg, wrapped to ±180°).
    pub att_deg: [Vec<f64>; 3],
    /// Attitude-error 1σ roll, pitch, yaw (deg).
    pub att_sigma_deg: [Vec<f64>; 3],
}

impl ErrorSeries {
    /// Number of epochs.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// No epoch.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// Some epoch has a velocity error.
    pub fn has_velocity(&self) -> bool {
        self.vel_mps[0].iter().any(|v| v.is_finite())
    }

    /// Some epoch has an attitude error.
    pub fn has_attitude(&self) -> bool {
        self.att_deg[0].iter().any(|v| v.is_finite())
    }

    fn push(&mut self, t_s: f64, values: [[f64; 3]; 6]) {
        self.t_s.push(t_s);
        let targets = [
            &mut self.pos_m,
            &mut self.pos_sigma_m,
            &mut self.vel_mps,
            &mut self.vel_sigma_mps,
            &mut self.att_deg,
            &mut self.att_sigma_deg,
        ];
        for (target, v) in targets.into_iter().zip(values) {
            for k in 0..3 {
                target[k].push(v[k]);
            }
        }
    }
}

/// The two epochs of `times` (sorted) around `t` and the interpolation fraction, if `t` is
/// inside the span and the gap between them is at most `max_gap_s`.
pub(crate) fn bracket(times: &[f64], t: f64, max_gap_s: f64) -> Option<(usize, usize, f64)> {
    let i = times.partition_point(|&x| x < t);
    let b = *times.get(i)?;
    if b == t {
        return Some((i, i, 0.0));
    }
    let a = *times.get(i.checked_sub(1)?)?;
    let dt = b - a;
    if !(dt > 0.0 && dt <= max_gap_s) {
        return None;
    }
    Some((i - 1, i, (t - a) / dt))
}

const NAN3: [f64; 3] = [f64::NAN; 3];

/// The error series of `solution` (sorted by time) against `reference`, with the σ of `std`
/// (interpolated by time; NaN where no σ brackets the epoch). Reference epochs outside the
/// solution span, or inside a solution gap longer than [`DEFAULT_MAX_SOLUTION_GAP_S`], are
/// left out. Non-finite reference epochs are skipped.
pub fn error_series(solution: &[NavEpoch], std: &[NavStdEpoch], reference: &[ReferencePoint]) -> ErrorSeries {
    let sol_t: Vec<f64> = solution.iter().map(|e| e.t_s).collect();
    let std_t: Vec<f64> = std.iter().map(|e| e.t_s).collect();
    let mut out = ErrorSeries::default();
    let lerp3 = |a: [f64; 3], b: [f64; 3], w: f64| [0, 1, 2].map(|k| a[k] + w * (b[k] - a[k]));
    for r in reference {
        if !(r.t_s.is_finite() && r.pos.is_finite()) {
            continue;
        }
        let Some((i, j, w)) = bracket(&sol_t, r.t_s, DEFAULT_MAX_SOLUTION_GAP_S) else { continue };
        let (Some(a), Some(b)) = (solution.get(i), solution.get(j)) else { continue };
        let mu = 1.0 - w;
        let ep = ned_difference(&r.pos, &a.pos) * mu + ned_difference(&r.pos, &b.pos) * w;
        let pos = [ep.x, ep.y, ep.z];
        let vel = match r.vel_n {
            Some(rv) => {
                let v = a.vel_n * mu + b.vel_n * w - rv;
                [v.x, v.y, v.z]
            }
            None => NAN3,
        };
        let att = match r.rpy_rad {
            Some(ra) => [0, 1, 2].map(|k| {
                let ang = a.rpy_rad[k] + w * wrap_pi(b.rpy_rad[k] - a.rpy_rad[k]);
                wrap_pi(ang - ra[k]).to_degrees()
            }),
            None => NAN3,
        };
        let (sp, sv, sa) = match bracket(&std_t, r.t_s, DEFAULT_MAX_SOLUTION_GAP_S)
            .and_then(|(i, j, w)| Some((std.get(i)?, std.get(j)?, w)))
        {
            Some((sa, sb, w)) => {
                let arr = |v: &nalgebra::Vector3<f64>| [v.x, v.y, v.z];
                let deg = |v: &nalgebra::Vector3<f64>| [v.x, v.y, v.z].map(f64::to_degrees);
                (
                    lerp3(arr(&sa.sigma_pos_ned_m), arr(&sb.sigma_pos_ned_m), w),
                    lerp3(arr(&sa.sigma_vel_ned_mps), arr(&sb.sigma_vel_ned_mps), w),
                    lerp3(deg(&sa.sigma_att_rad), deg(&sb.sigma_att_rad), w),
                )
            }
            None => (NAN3, NAN3, NAN3),
        };
        let has_vel = r.vel_n.is_some();
        let has_att = r.rpy_rad.is_some();
        out.push(
            r.t_s,
            [pos, sp, vel, if has_vel { sv } else { NAN3 }, att, if has_att { sa } else { NAN3 }],
        );
    }
    out
}

/// Local east/north (m) of `p` around `origin`.
pub fn local_en(origin: &Geodetic, p: &Geodetic) -> (f64, f64) {
    let d = ned_difference(origin, p);
    (d.y, d.x)
}

/// Every k-th element so that at most `max` remain (the last one kept).
pub fn decimate<T: Copy>(v: &[T], max: usize) -> Vec<T> {
    if v.len() <= max || max < 2 {
        return v.to_vec();
    }
    let step = v.len().div_ceil(max - 1);
    let mut out: Vec<T> = v.iter().step_by(step).copied().collect();
    if !(v.len() - 1).is_multiple_of(step) {
        if let Some(last) = v.last() {
            out.push(*last);
        }
    }
    out
}

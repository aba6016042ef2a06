//! In-motion alignment from the data (`initial.mode: auto` on a drive that starts moving): the
//! GNSS fixes and the IMU samples around one epoch of steady motion, turned into the input of
//! [`ins_models::in_motion_alignment::align_in_motion`] (the equations are there), then the
//! position and velocity moved from the antenna to the IMU with the lever arm.
//!
//! The epoch is a fix k whose neighbours k − 2 … k + 2 are at most 2 s apart, with the
//! velocities at k − 1, k and k + 1 all above `initial.alignment.gnss_min_speed_mps`: a drive that
//! stops (or slows down) before such five fixes are seen just moves the epoch on.
//!
//! - velocity at fix j: the fix's own, else the central difference
//!   `v_j = (r_{j+1} − r_{j−1})/(t_{j+1} − t_{j−1})` (error `v⃛ Δ²/6`, the jerk bounded by the
//!   change of the mean specific force between the two halves of the window);
//! - speed rate over [t_{k−1}, t_{k+1}]: `V̇ = (|v_{k+1}| − |v_{k−1}|)/(t_{k+1} − t_{k−1})`, the same
//!   interval over which the specific force and the angular rate are averaged (the uniform
//!   mean of the acceleration over an interval is the velocity change over it);
//! - antenna → IMU: `v_imu = v_ant − C_b^n (ω^b × l^b)`, `r_imu = r_ant − C_b^n l^b`
//!   (Groves 2013 eq. 14.36, 14.38 without the Earth-rate term);
//! - σ: position the fix's, with `|l|·σ_att`; velocity the difference's; attitude the
//!   alignment's (roll and pitch σ both taken for the N and E tilt, as the heading mixes them).

use std::collections::VecDeque;

use super::{gnss_lever_arm, AlignmentStd, GnssPrefix, Initialisation, InitialisationReport, Samples};
use crate::error::ScenarioError;
use crate::load::LoadedScenario;
use ins_models::alignment::heading_from_velocity;
use ins_models::earth::{gravity, offset_ned};
use ins_models::in_motion_alignment::{align_in_motion, InMotionInput, COURSE_HEADING_STD_RAD};
use ins_models::rotation::{euler_to_dcm, euler_to_quaternion};
use ins_models::units::DEG;
use ins_models::{GnssFix, ImuIncrement, Pva};
use nalgebra::Vector3;

/// A fix moves faster than this (m/s, horizontal), and than 4σ of its speed, when the vehicle
/// is not at rest.
pub(super) const REST_SPEED_MPS: f64 = 1.0;

/// The drive "starts moving" when the first moving fix is within this of the first IMU sample
/// (s); a static window ends this long before the first moving fix.
pub(super) const REST_MARGIN_S: f64 = 2.0;

/// Largest spacing of the fixes used for a velocity difference (s).
const MAX_GAP_S: f64 = 2.0;

/// The IMU position under an antenna at `antenna` with the attitude `rpy_rad` and the lever
/// arm `lever_m` (body FRD): `r_imu = r_ant − C_b^n l^b` (Groves 2013 eq. 14.36).
pub(super) fn antenna_to_imu(
    antenna: &ins_models::Geodetic,
    rpy_rad: &Vector3<f64>,
    lever_m: &Vector3<f64>,
) -> ins_models::Geodetic {
    offset_ned(antenna, &(-(euler_to_dcm(rpy_rad) * lever_m)))
}

/// Velocity of fix `j` and its 1σ per axis: its own, else the central difference of its
/// neighbours (`None` at the ends or over a gap).
fn central_velocity(f: &[GnssFix], j: usize) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let fix = f.get(j)?;
    if let Some(v) = fix.vel_n {
        return Some((v, fix.vel_std_mps.unwrap_or(Vector3::repeat(0.1))));
    }
    let (a, b) = (f.get(j.checked_sub(1)?)?, f.get(j + 1)?);
    let dt = b.t_s - a.t_s;
    if !(dt > 0.0 && b.t_s - fix.t_s <= MAX_GAP_S && fix.t_s - a.t_s <= MAX_GAP_S) {
        return None;
    }
    Some(b.velocity_since(a))
}

/// Is the vehicle moving at fix `j`: horizontal speed above [`REST_SPEED_MPS`] and 4σ?
fn moving(f: &[GnssFix], j: usize) -> bool {
    central_velocity(f, j).is_some_and(|(v, s)| {
        let vh = v.x.hypot(v.y);
        vh > REST_SPEED_MPS && vh > 4.0 * s.x.hypot(s.y) / std::f64::consts::SQRT_2
    })
}

/// Time of the first fix at or after `t0_s − 1 s` (and within `max_wait_s`) where the GNSS shows
/// the vehicle moving; `None` when it never does (or there is no GNSS).
pub(super) fn motion_start(
    gnss: &mut GnssPrefix,
    t0_s: f64,
    max_wait_s: f64,
) -> Result<Option<f64>, ScenarioError> {
    let mut j = gnss.through(t0_s)?.partition_point(|f| f.t_s < t0_s - 1.0);
    while let Some(fix) = gnss.get(j)? {
        if fix.t_s - t0_s > max_wait_s {
            return Ok(None);
        }
        gnss.get(j + 1)?;
        if moving(&gnss.fixes, j) {
            return Ok(Some(fix.t_s));
        }
        j += 1;
    }
    Ok(None)
}

/// 1σ of the course over ground `atan2(v_E, v_N)` of fix `k` with the velocity `v` found by
/// `fix_velocity` (its own, or the backward difference), with [`COURSE_HEADING_STD_RAD`].
pub(super) fn course_std(f: &[GnssFix], k: usize, v: &Vector3<f64>) -> f64 {
    let s = match (f[k].vel_n, f[k].vel_std_mps) {
        (Some(_), Some(s)) => s,
        (Some(_), None) => Vector3::repeat(0.1),
        _ => match k.checked_sub(1).and_then(|i| f.get(i)) {
            Some(p) if f[k].t_s > p.t_s => {
                (p.pos_std_m.component_mul(&p.pos_std_m) + f[k].pos_std_m.component_mul(&f[k].pos_std_m))
                    .map(f64::sqrt)
                    / (f[k].t_s - p.t_s)
            }
            _ => Vector3::repeat(f64::INFINITY),
        },
    };
    let vh = v.x.hypot(v.y).max(1e-9);
    let yaw = v.y.atan2(v.x);
    ((s.x * yaw.sin()).powi(2) + (s.y * yaw.cos()).powi(2)).sqrt().hypot(COURSE_HEADING_STD_RAD * vh) / vh
}

/// Means of the specific force and the angular rate over the samples in (t_lo, t_hi], body
/// FRD, the standard error of the mean specific force (largest axis), and the specific-force
/// change between the halves (t_lo, t_mid] and (t_mid, t_hi].
struct WindowMeans {
    f: Vector3<f64>,
    w: Vector3<f64>,
    f_se: f64,
    f_change: f64,
    n: usize,
}

fn window_means(buf: &VecDeque<ImuIncrement>, t_lo: f64, t_mid: f64, t_hi: f64) -> Option<WindowMeans> {
    let (mut dt, mut dv, mut dth) = (0.0, Vector3::zeros(), Vector3::zeros());
    let mut halves = [(0.0, Vector3::zeros()); 2];
    let mut n = 0;
    for s in buf.iter().filter(|s| s.t_s > t_lo + 1e-9 && s.t_s <= t_hi + 1e-9) {
        dt += s.dt_s;
        dv += s.dvel_mps;
        dth += s.dtheta_rad;
        let h = &mut halves[usize::from(s.t_s > t_mid + 1e-9)];
        h.0 += s.dt_s;
        h.1 += s.dvel_mps;
        n += 1;
    }
    if n < 2 || dt <= 0.0 || halves[0].0 <= 0.0 || halves[1].0 <= 0.0 {
        return None;
    }
    let f = dv / dt;
    let mut var: Vector3<f64> = Vector3::zeros();
    for s in buf.iter().filter(|s| s.t_s > t_lo + 1e-9 && s.t_s <= t_hi + 1e-9) {
        let d = s.dvel_mps / s.dt_s - f;
        var += d.component_mul(&d);
    }
    let f_se = (var.max() / ((n - 1) as f64) / n as f64).sqrt();
    let f_change = (halves[1].1 / halves[1].0 - halves[0].1 / halves[0].0).norm();
    Some(WindowMeans { f, w: dth / dt, f_se, f_change, n })
}

/// The in-motion alignment (module documentation), reading the IMU from `first` on.
pub(super) fn align(
    l: &LoadedScenario,
    src: &mut Samples<'_>,
    first: ImuIncrement,
    gnss: &mut GnssPrefix,
    gyro_bias_std_radps: f64,
    accel_bias_std_mps2: f64,
) -> Result<Initialisation, ScenarioError> {
    let a = &l.scenario.initial.alignment;
    let lever = gnss_lever_arm(l);
    let mut buf: VecDeque<ImuIncrement> = VecDeque::from([first]);
    let mut k = gnss.through(first.t_s)?.partition_point(|f| f.t_s < first.t_s - 1e-9) + 1;
    k = k.max(2);
    loop {
        if gnss.get(k + 2)?.is_none() {
            return Err(l.invalid(
                "initial.alignment.gnss_min_speed_mps",
                "the GNSS never shows five fixes of steady motion above this speed for the in-motion alignment",
            ));
        }
        let f: [GnssFix; 5] = std::array::from_fn(|i| gnss.fixes[k - 2 + i]);
        if f[2].t_s - first.t_s > a.max_wait_s {
            return Err(l.invalid(
                "initial.alignment.max_wait_s",
                format!(
                    "no steady motion for the in-motion alignment within {} s of the start",
                    a.max_wait_s
                ),
            ));
        }
        let gaps_ok = f.windows(2).all(|p| p[1].t_s > p[0].t_s && p[1].t_s - p[0].t_s <= MAX_GAP_S);
        let vels: Vec<_> = (1..4).filter_map(|i| central_velocity(&f, i)).collect();
        let fast = vels.len() == 3
            && vels
                .iter()
                .all(|(v, _)| heading_from_velocity(v, a.gnss_min_speed_mps.max(REST_SPEED_MPS)).is_some());
        let (t_lo, t_a, t_hi) = (f[1].t_s, f[2].t_s, f[3].t_s);
        if !(gaps_ok && fast && t_lo >= first.t_s - 1e-9) {
            k += 1;
            continue;
        }
        // The IMU through t_hi; samples before t_lo are never needed again.
        while buf.back().is_some_and(|s| s.t_s < t_hi - 1e-9) {
            match src.next()? {
                Some(s) => buf.push_back(s),
                None => {
                    return Err(ScenarioError::Other(format!(
                        "{}: the IMU ends before the in-motion alignment",
                        l.resolve(&l.scenario.data.imu.path).display()
                    )))
                }
            }
        }
        while buf.len() > 1 && buf.front().is_some_and(|s| s.t_s < t_lo - 1e-9) {
            buf.pop_front();
        }
        let Some(m) = window_means(&buf, t_lo, t_a, t_hi) else {
            k += 1;
            continue;
        };
        let ((vm, _), (v0, s0), (vp, _)) = (vels[0], vels[1], vels[2]);
        // Central-difference error v⃛Δ²/6, the jerk from the specific-force change.
        let half = 0.5 * (t_hi - t_lo);
        let jerk_term = m.f_change / half * half * half / 6.0;
        let vel_std = s0.map(|x| x.hypot(jerk_term));
        let span = t_hi - t_lo;
        let u = v0 / v0.norm();
        let along = |s: &Vector3<f64>| u.component_mul(s).norm();
        let speed_rate_std = match (f[1].vel_n, f[3].vel_n) {
            (Some(_), Some(_)) => along(&vels[0].1).hypot(along(&vels[2].1)) / span,
            _ => {
                // V̇ = (u·(r₄ − r₂)/d₁ − u·(r₂ − r₀)/d₂)/T over the fixes r₀ … r₄.
                let (d1, d2) = (f[4].t_s - f[2].t_s, f[2].t_s - f[0].t_s);
                let c = [1.0 / (d2 * span), -(1.0 / d1 + 1.0 / d2) / span, 1.0 / (d1 * span)];
                let s = [along(&f[0].pos_std_m), along(&f[2].pos_std_m), along(&f[4].pos_std_m)];
                c.iter().zip(s).map(|(c, s)| (c * s).powi(2)).sum::<f64>().sqrt()
            }
        }
        .hypot(std::f64::consts::SQRT_2 * jerk_term / span);
        let g = gravity(f[2].pos.lat_rad, f[2].pos.h_m);
        let mut input = InMotionInput {
            vel_n_mps: v0,
            vel_std_mps: vel_std,
            speed_rate_mps2: (vp.norm() - vm.norm()) / span,
            speed_rate_std_mps2: speed_rate_std,
            mean_f_b_mps2: m.f,
            mean_w_b_radps: m.w,
            mean_f_std_mps2: m.f_se,
            gravity_mps2: g,
            accel_bias_std_mps2,
            gyro_bias_std_radps,
        };
        let bad =
            |e: String| l.invalid("initial.mode", format!("in-motion alignment at t = {t_a:.3} s: {e}"));
        // Antenna → IMU velocity with the attitude of a first pass.
        let first_pass = align_in_motion(&input, a.gnss_min_speed_mps).map_err(bad)?;
        let c_bn = euler_to_dcm(&Vector3::new(first_pass.roll_rad, first_pass.pitch_rad, first_pass.yaw_rad));
        input.vel_n_mps = v0 - c_bn * m.w.cross(&lever);
        let al = align_in_motion(&input, a.gnss_min_speed_mps).map_err(bad)?;
        let rpy = Vector3::new(al.roll_rad, al.pitch_rad, al.yaw_rad);
        // The filter starts at the sample nearest t_a; position and velocity moved to it.
        let (i0, start) = buf
            .iter()
            .enumerate()
            .min_by(|x, y| (x.1.t_s - t_a).abs().total_cmp(&(y.1.t_s - t_a).abs()))
            .map(|(i, s)| (i, *s))
            .unwrap_or((0, first));
        let dt = start.t_s - t_a;
        let vel = input.vel_n_mps + u * (input.speed_rate_mps2 * dt);
        let pos = offset_ned(&antenna_to_imu(&f[2].pos, &rpy, &lever), &(vel * dt));
        let att_h = al.std_rpy_rad.x.max(al.std_rpy_rad.y);
        let arm = lever.norm();
        let att_max = att_h.max(al.std_rpy_rad.z);
        let std = AlignmentStd {
            position_ned_m: f[2].pos_std_m.map(|s| s.hypot(arm * att_max)).into(),
            velocity_ned_mps: Some(
                vel_std
                    .map(|s| s.hypot(m.w.norm() * arm * att_max).hypot(input.speed_rate_std_mps2 * dt))
                    .into(),
            ),
            attitude_ned_rad: [att_h, att_h, al.std_rpy_rad.z],
        };
        let replay: Vec<ImuIncrement> = buf.iter().skip(i0 + 1).copied().collect();
        let report = InitialisationReport {
            mode: "auto: in_motion".into(),
            t0_s: start.t_s,
            first_imu_t_s: first.t_s,
            samples_before_start: src.read.saturating_sub(1 + replay.len() as u64),
            attitude_rpy_deg: [rpy.x / DEG, rpy.y / DEG, rpy.z / DEG],
            heading_from: "gnss_course".into(),
            alignment_samples: m.n,
            alignment_yaw_std_deg: Some(al.std_rpy_rad.z / DEG),
            heading_carried_back_deg: None,
        };
        return Ok(Initialisation {
            first: start,
            pva: Pva { pos, vel_n: vel, q_bn: euler_to_quaternion(&rpy) },
            report,
            replay,
            gyro_bias_radps: None,
            std: Some(std),
        });
    }
}

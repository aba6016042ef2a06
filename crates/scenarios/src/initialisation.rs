//! Initialisation of the nominal state (SPEC §5): given, from the reference, attitude zero,
//! static coarse alignment (levelling + gyrocompassing, Shin 2005 §4) with the heading from the
//! GNSS velocity when the gyro cannot sense the Earth rate, or levelling + GNSS heading. The IMU
//! samples used for the alignment are read here; the filter starts at the returned sample.
//! `auto` (the default) picks between them and the in-motion alignment of `in_motion`.

mod in_motion;

use crate::error::ScenarioError;
use crate::evaluation::reference_at;
use crate::load::LoadedScenario;
use crate::readers::ImuReader;
use crate::schema::{HeadingSource, InitialMode};
use ins_models::units::{DEG, STANDARD_GRAVITY_MPS2};

/// The mode an `initial:` block resolves to (defined beside the schema, used by the loader).
pub use crate::schema::effective_mode;
use ins_models::alignment::{coarse_align, heading_from_velocity, CoarseAlignment};
use ins_models::earth::{gravity, ned_difference};
use ins_models::rotation::euler_to_quaternion;
use ins_models::static_detector::self_configuring::ZeroVelocityDetector;
use ins_models::{Geodetic, GnssFix, ImuIncrement, Pva, ReferencePoint};
use nalgebra::Vector3;
use serde::Serialize;

/// How the state was initialised, for the summary.
#[derive(Debug, Clone, Serialize)]
pub struct InitialisationReport {
    /// The mode.
    pub mode: String,
    /// Time of the first filter epoch (s).
    pub t0_s: f64,
    /// Time of the first IMU sample at or after the start time (s): the origin of outage
    /// schedules.
    pub first_imu_t_s: f64,
    /// IMU samples read before the filter started (alignment, waiting).
    pub samples_before_start: u64,
    /// Roll, pitch, yaw of the initial attitude (deg).
    pub attitude_rpy_deg: [f64; 3],
    /// Where the heading came from.
    pub heading_from: String,
    /// Static samples used by the alignment.
    pub alignment_samples: usize,
    /// Alignment's own accuracy estimate of the heading (deg), when gyrocompassing.
    pub alignment_yaw_std_deg: Option<f64>,
    /// Heading change integrated from the end of the static window to the GNSS heading (deg).
    pub heading_carried_back_deg: Option<f64>,
}

/// The initial state and the sample it belongs to.
pub struct Initialisation {
    /// The IMU sample at the initial epoch (kept as the previous sample, not propagated).
    pub first: ImuIncrement,
    /// Initial position, velocity and attitude.
    pub pva: Pva,
    /// What was done.
    pub report: InitialisationReport,
    /// IMU samples read during the initialisation that the filter must process (in order)
    /// before reading on.
    pub replay: Vec<ImuIncrement>,
    /// Gyro bias seen during a static window when the gyro cannot sense the Earth rate (rad/s);
    /// the filter starts from it.
    pub gyro_bias_radps: Option<Vector3<f64>>,
    /// The alignment's own 1σ of the initial state (`auto` mode): the initial covariance takes,
    /// per axis, the larger of it and the scenario's `initial.std`.
    pub std: Option<AlignmentStd>,
}

/// 1σ of an aligned initial state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AlignmentStd {
    /// Position N, E, D (m).
    pub position_ned_m: [f64; 3],
    /// Velocity N, E, D (m/s); `None`: the scenario's.
    pub velocity_ned_mps: Option<[f64; 3]>,
    /// Attitude error φ about N, E, D (rad).
    pub attitude_ned_rad: [f64; 3],
}

/// Raises the position, velocity and attitude variances of `p` (blocks at the given offsets)
/// to the alignment's own, where larger.
pub fn widen_covariance(
    p: &mut nalgebra::DMatrix<f64>,
    std: Option<&AlignmentStd>,
    pos_offset: usize,
    vel_offset: usize,
    att_offset: usize,
) {
    let Some(s) = std else { return };
    let mut raise = |o: usize, v: [f64; 3]| {
        for (j, x) in v.iter().enumerate() {
            let var = x * x;
            if var > p[(o + j, o + j)] {
                p[(o + j, o + j)] = var;
            }
        }
    };
    raise(pos_offset, s.position_ned_m);
    if let Some(v) = s.velocity_ned_mps {
        raise(vel_offset, v);
    }
    raise(att_offset, s.attitude_ned_rad);
}

/// The lever arm of the scenario's `gnss_position` measurement (antenna in body FRD, m), zero
/// without one.
pub(crate) fn gnss_lever_arm(l: &LoadedScenario) -> Vector3<f64> {
    l.scenario
        .measurements
        .iter()
        .filter_map(|m| serde_json::to_value(m).ok())
        .find_map(|v| {
            let arm = v.get("gnss_position")?.get("lever_arm_m")?.as_array()?;
            let x: Vec<f64> = arm.iter().filter_map(|a| a.as_f64()).collect();
            (x.len() == 3).then(|| Vector3::new(x[0], x[1], x[2]))
        })
        .unwrap_or_else(Vector3::zeros)
}

/// Reads IMU samples, feeding the static detector; `None` at the end of the file.
struct Samples<'a> {
    imu: &'a mut ImuReader,
    detector: Option<&'a mut ZeroVelocityDetector>,
    read: u64,
    g: f64,
}

impl Samples<'_> {
    fn next(&mut self) -> Result<Option<ImuIncrement>, ScenarioError> {
        match self.imu.next() {
            Some(Ok(s)) => {
                self.read += 1;
                if let Some(d) = self.detector.as_deref_mut() {
                    d.push(&s, self.g);
                }
                Ok(Some(s))
            }
            Some(Err(e)) => Err(e.into()),
            None => Ok(None),
        }
    }

    fn is_static(&self) -> bool {
        self.detector.as_deref().is_some_and(ZeroVelocityDetector::is_static)
    }
}

/// A stream of GNSS fixes in time order.
pub type FixStream = Box<dyn Iterator<Item = Result<GnssFix, ScenarioError>>>;

/// Fixes older than the start time by more than this are not kept by a [`GnssPrefix`] (s): the
/// initialisation looks at fixes from 1 s before the start on (`fix_near`), and at the one
/// before a fix when they are at most 2 s apart (`fix_velocity`).
const PREFIX_MARGIN_S: f64 = 3.5;

/// The GNSS fixes the initialisation looks at, read on demand from a stream: a bounded prefix
/// of the file (fixes more than `PREFIX_MARGIN_S` before the start time are dropped as they
/// are read, and reading stops at the first fix after the last time asked for, at most the
/// alignment's `max_wait_s` after the start plus a few seconds).
pub struct GnssPrefix {
    stream: FixStream,
    min_t_s: f64,
    fixes: Vec<GnssFix>,
    done: bool,
}

impl GnssPrefix {
    /// The prefix of `stream` from about `start_s` on (`f64::NEG_INFINITY`: from the first fix).
    pub fn new(stream: FixStream, start_s: f64) -> Self {
        Self { stream, min_t_s: start_s - PREFIX_MARGIN_S, fixes: Vec::new(), done: false }
    }

    /// A prefix of no fix.
    pub fn empty() -> Self {
        Self::new(Box::new(std::iter::empty()), f64::NEG_INFINITY)
    }

    /// Reads one more kept fix; false at the end of the stream.
    fn read_one(&mut self) -> Result<bool, ScenarioError> {
        while !self.done {
            match self.stream.next() {
                Some(f) => {
                    let f = f?;
                    if f.t_s >= self.min_t_s {
                        self.fixes.push(f);
                        return Ok(true);
                    }
                }
                None => self.done = true,
            }
        }
        Ok(false)
    }

    /// The fixes held once one later than `t_s` is (or the stream has ended).
    fn through(&mut self, t_s: f64) -> Result<&[GnssFix], ScenarioError> {
        while self.fixes.last().is_none_or(|f| f.t_s <= t_s) && self.read_one()? {}
        Ok(&self.fixes)
    }

    /// Fix `k` of the prefix, reading up to it.
    fn get(&mut self, k: usize) -> Result<Option<GnssFix>, ScenarioError> {
        while self.fixes.len() <= k && self.read_one()? {}
        Ok(self.fixes.get(k).copied())
    }
}

/// The first GNSS fix at or after `t_s − 1 s`.
fn fix_near(gnss: &[GnssFix], t_s: f64) -> Option<&GnssFix> {
    let i = gnss.partition_point(|f| f.t_s < t_s - 1.0);
    gnss.get(i).filter(|f| f.t_s <= t_s + 5.0)
}

/// The velocity of fix `i`: its own, or the difference with the previous fix.
fn fix_velocity(gnss: &[GnssFix], i: usize) -> Option<Vector3<f64>> {
    if let Some(v) = gnss[i].vel_n {
        return Some(v);
    }
    let prev = gnss.get(i.checked_sub(1)?)?;
    let dt = gnss[i].t_s - prev.t_s;
    (dt > 0.0 && dt <= 2.0).then(|| ned_difference(&prev.pos, &gnss[i].pos) / dt)
}

/// GNSS speed above which a fix counts as moving (m/s).
const MOVING_SPEED_MPS: f64 = 0.5;
/// GNSS displacement over an alignment window above which the vehicle moved (m), at least.
const MOVING_DISPLACEMENT_M: f64 = 2.0;
/// Largest share of moving fixes (or of the detector's non-static decisions) in an alignment
/// window.
const MOVING_SHARE_MAX: f64 = 0.3;

/// Refuses an alignment window `[t0_s, t1_s]` in which the vehicle moved: its GNSS fixes
/// displaced by more than `max(MOVING_DISPLACEMENT_M, 6σ)`, more than [`MOVING_SHARE_MAX`] of
/// the fixes' own velocities above `max(MOVING_SPEED_MPS, 3σ)`, or more than that share of the
/// static detector's decisions (`votes`: static, all) non-static. Levelling and gyrocompassing assume
/// that the accelerometers sense gravity only and the gyros the Earth rate only (Shin 2005 §4).
fn check_static_window(
    l: &LoadedScenario,
    gnss: &mut GnssPrefix,
    t0_s: f64,
    t1_s: f64,
    votes: Option<(usize, usize)>,
) -> Result<(), ScenarioError> {
    let fixes = gnss.through(t1_s)?;
    let window: Vec<&GnssFix> = fixes.iter().filter(|f| f.t_s >= t0_s && f.t_s <= t1_s).collect();
    // The fixes' own velocities, against max(MOVING_SPEED_MPS, 3σ).
    let (mut n, mut moving, mut max_speed) = (0usize, 0usize, 0.0_f64);
    for f in &window {
        if let Some(v) = f.vel_n {
            let sigma = f.vel_std_mps.map_or(0.0, |s| s.xy().norm());
            let speed = v.xy().norm();
            n += 1;
            moving += usize::from(speed > MOVING_SPEED_MPS.max(3.0 * sigma));
            max_speed = max_speed.max(speed);
        }
    }
    // The displacement from the first fix of the window to the last, against
    // max(MOVING_DISPLACEMENT_M, 6σ) of the difference.
    let displacement = window.first().zip(window.last()).and_then(|(a, b)| {
        let d = ned_difference(&a.pos, &b.pos).xy().norm();
        let sigma = (a.pos_std_m.xy().norm_squared() + b.pos_std_m.xy().norm_squared()).sqrt();
        (d > MOVING_DISPLACEMENT_M.max(6.0 * sigma)).then_some((d, b.t_s - a.t_s))
    });
    let advice = "shorten initial.alignment.static_window_s to a stretch at rest, set initial.alignment.wait_for_static with a static_detector, or give the initial attitude";
    if let Some((d, dt)) = displacement {
        return Err(l.invalid(
            "initial.alignment.static_window_s",
            format!(
                "the alignment window t = {t0_s:.1}–{t1_s:.1} s is not static: the GNSS moved {d:.1} m in {dt:.1} s; {advice}"
            ),
        ));
    }
    if n > 0 && moving as f64 > MOVING_SHARE_MAX * n as f64 {
        return Err(l.invalid(
            "initial.alignment.static_window_s",
            format!(
                "the alignment window t = {t0_s:.1}–{t1_s:.1} s is not static: {moving} of its {n} GNSS fixes move (up to {max_speed:.1} m/s); {advice}"
            ),
        ));
    }
    if let Some((st, all)) = votes {
        if all >= 10 && ((all - st) as f64) > MOVING_SHARE_MAX * all as f64 {
            return Err(l.invalid(
                "initial.alignment.static_window_s",
                format!(
                    "the alignment window t = {t0_s:.1}–{t1_s:.1} s is not static: the static detector says moving on {} of its {all} samples; {advice}",
                    all - st
                ),
            ));
        }
    }
    Ok(())
}

/// Initialises the state for the scenario `l`, reading the IMU from its start.
#[allow(clippy::too_many_arguments)]
pub fn initialise(
    l: &LoadedScenario,
    imu: &mut ImuReader,
    start_s: f64,
    gnss: &mut GnssPrefix,
    reference: &[ReferencePoint],
    detector: Option<&mut ZeroVelocityDetector>,
    gyro_bias_std_radps: f64,
    accel_bias_std_mps2: f64,
) -> Result<Initialisation, ScenarioError> {
    let i = &l.scenario.initial;
    let given_pos = i.position_lat_lon_deg_h_m.map(|p| Geodetic::from_deg(p[0], p[1], p[2]));
    let mut src = Samples {
        imu,
        detector,
        read: 0,
        g: given_pos.map(|p| gravity(p.lat_rad, p.h_m)).unwrap_or(STANDARD_GRAVITY_MPS2),
    };
    let imu_name = || l.resolve(&l.scenario.data.imu.path).display().to_string();
    let first = loop {
        match src.next()? {
            Some(s) if s.t_s >= start_s - 1e-9 => break s,
            Some(_) => continue,
            None => {
                return Err(ScenarioError::Other(format!(
                    "{}: no IMU sample at or after the start time {start_s} s",
                    imu_name()
                )))
            }
        }
    };
    let position_at = |gnss: &mut GnssPrefix, t: f64| -> Result<Geodetic, ScenarioError> {
        if let Some(p) = given_pos {
            return Ok(p);
        }
        fix_near(gnss.through(t + 5.0)?, t).map(|f| f.pos).ok_or_else(|| {
            l.invalid(
                "initial.position_lat_lon_deg_h_m",
                format!("no GNSS fix near t = {t:.3} s to take the initial position from"),
            )
        })
    };
    let report =
        |mode: &str, t0: f64, read: u64, rpy: Vector3<f64>, heading: &str, a: Option<&CoarseAlignment>| {
            InitialisationReport {
                mode: mode.to_string(),
                t0_s: t0,
                first_imu_t_s: first.t_s,
                samples_before_start: read.saturating_sub(1),
                attitude_rpy_deg: [rpy.x / DEG, rpy.y / DEG, rpy.z / DEG],
                heading_from: heading.to_string(),
                alignment_samples: a.map_or(0, |a| a.samples),
                alignment_yaw_std_deg: a.and_then(|a| a.yaw_std_rad).map(|s| s / DEG),
                heading_carried_back_deg: None,
            }
        };
    let pva_of = |pos: Geodetic, vel: Vector3<f64>, rpy: &Vector3<f64>| Pva {
        pos,
        vel_n: vel,
        q_bn: euler_to_quaternion(rpy),
    };
    let mode = effective_mode(i);
    let auto = mode == InitialMode::Auto;
    // At rest or moving at the start (`auto`): the GNSS speed decides (an IMU alone cannot tell
    // a smooth cruise from rest).
    let mut motion_start_s = f64::INFINITY;
    if auto {
        match in_motion::motion_start(gnss, first.t_s, i.alignment.max_wait_s)? {
            Some(t) if t <= first.t_s + in_motion::REST_MARGIN_S => {
                return in_motion::align(l, &mut src, first, gnss, gyro_bias_std_radps, accel_bias_std_mps2)
            }
            Some(t) => motion_start_s = t,
            None => {}
        }
    }
    match mode {
        InitialMode::Given => {
            let pos = position_at(gnss, first.t_s)?;
            let vel = Vector3::from(i.velocity_ned_mps.unwrap_or_default());
            let rpy = Vector3::from(i.attitude_rpy_deg.unwrap_or_default()) * DEG;
            Ok(Initialisation {
                first,
                pva: pva_of(pos, vel, &rpy),
                report: report("given", first.t_s, src.read, rpy, "given", None),
                replay: Vec::new(),
                gyro_bias_radps: None,
                std: None,
            })
        }
        InitialMode::Reference => {
            let r = reference_at(reference, first.t_s).ok_or_else(|| {
                l.invalid(
                    "initial.mode",
                    format!("the reference does not cover the first IMU epoch {:.3} s", first.t_s),
                )
            })?;
            let rpy = r.rpy_rad.ok_or_else(|| l.invalid("initial.mode", "the reference has no attitude"))?;
            let pva = pva_of(r.pos, r.vel_n.unwrap_or_else(Vector3::zeros), &rpy);
            Ok(Initialisation {
                first,
                pva,
                report: report("reference", first.t_s, src.read, rpy, "reference", None),
                replay: Vec::new(),
                gyro_bias_radps: None,
                std: None,
            })
        }
        InitialMode::ZeroAttitude => {
            let pos = position_at(gnss, first.t_s)?;
            let vel = Vector3::from(i.velocity_ned_mps.unwrap_or_default());
            let rpy = Vector3::zeros();
            Ok(Initialisation {
                first,
                pva: pva_of(pos, vel, &rpy),
                report: report("zero_attitude", first.t_s, src.read, rpy, "zero", None),
                replay: Vec::new(),
                gyro_bias_radps: None,
                std: None,
            })
        }
        InitialMode::CoarseAlignment | InitialMode::GnssHeading | InitialMode::Auto => {
            let a = &i.alignment;
            let coarse = mode != InitialMode::GnssHeading;
            let window_s = if coarse { a.static_window_s } else { a.static_window_s.min(5.0) };
            // Collect the static window.
            let mut samples: Vec<ImuIncrement> = Vec::new();
            let mut cur = first;
            if coarse && a.wait_for_static {
                while !src.is_static() {
                    cur = src.next()?.ok_or_else(|| {
                        ScenarioError::Other(format!(
                            "{}: no static period found for the alignment",
                            imu_name()
                        ))
                    })?;
                    if cur.t_s - first.t_s > a.max_wait_s {
                        return Err(l.invalid(
                            "initial.alignment.max_wait_s",
                            format!("no static period within {} s of the start", a.max_wait_s),
                        ));
                    }
                }
            }
            samples.push(cur);
            // The detector's decisions inside the window, once it has warmed up (static, all).
            let warmup_s = src.detector.as_deref().map(|d| d.warmup_s() + 0.5);
            let mut votes = (0usize, 0usize);
            while cur.t_s - samples[0].t_s < window_s {
                // `auto`: the window ends before the GNSS shows the vehicle moving.
                if cur.t_s >= motion_start_s - in_motion::REST_MARGIN_S && samples.len() > 1 {
                    break;
                }
                match src.next()? {
                    Some(s) => {
                        if coarse && a.wait_for_static && !src.is_static() {
                            break;
                        }
                        if warmup_s.is_some_and(|w| s.t_s - first.t_s > w) {
                            votes = (votes.0 + usize::from(src.is_static()), votes.1 + 1);
                        }
                        cur = s;
                        samples.push(s);
                    }
                    None => break,
                }
            }
            check_static_window(l, gnss, samples[0].t_s, cur.t_s, coarse.then_some(votes))?;
            let lat = position_at(gnss, cur.t_s)?.lat_rad;
            let al = coarse_align(&samples, lat, gyro_bias_std_radps, accel_bias_std_mps2).map_err(|e| {
                l.invalid(
                    "initial.mode",
                    format!("coarse alignment over {} samples failed: {e}", samples.len()),
                )
            })?;
            let gyro_heading = if coarse { al.yaw_rad } else { None };
            let want_gnss = match (mode, a.heading) {
                (InitialMode::GnssHeading, _) | (_, HeadingSource::GnssVelocity) => true,
                (_, HeadingSource::Gyrocompass) => {
                    if gyro_heading.is_none() {
                        return Err(l.invalid(
                            "initial.alignment.heading",
                            "gyrocompassing is not possible with this gyro at this latitude (its bias std exceeds a tenth of the horizontal Earth rate)",
                        ));
                    }
                    false
                }
                (_, HeadingSource::Auto) => gyro_heading.is_none(),
            };
            if !want_gnss {
                let rpy = Vector3::new(al.roll_rad, al.pitch_rad, gyro_heading.unwrap_or(0.0));
                let mut pos = position_at(gnss, cur.t_s)?;
                if auto && given_pos.is_none() {
                    pos = in_motion::antenna_to_imu(&pos, &rpy, &gnss_lever_arm(l));
                }
                let pva = pva_of(pos, Vector3::zeros(), &rpy);
                let mode_name = if auto { "auto: coarse_alignment" } else { "coarse_alignment" };
                let rep = report(mode_name, cur.t_s, src.read, rpy, "gyrocompassing", Some(&al));
                let std = auto.then(|| {
                    let t = al.tilt_std_rad;
                    AlignmentStd {
                        position_ned_m: fix_near(&gnss.fixes, cur.t_s)
                            .map_or([0.0; 3], |f| f.pos_std_m.into()),
                        velocity_ned_mps: None,
                        attitude_ned_rad: [t, t, al.yaw_std_rad.unwrap_or(0.0)],
                    }
                });
                return Ok(Initialisation {
                    first: cur,
                    pva,
                    report: rep,
                    replay: Vec::new(),
                    gyro_bias_radps: None,
                    std,
                });
            }
            // Heading from the GNSS velocity once moving: wait for a fast enough fix.
            let mut k = gnss.through(cur.t_s)?.partition_point(|f| f.t_s < cur.t_s);
            loop {
                let Some(fix) = gnss.get(k)? else {
                    return Err(l.invalid(
                        "initial.alignment.gnss_min_speed_mps",
                        "the GNSS never reaches the speed needed for its heading",
                    ));
                };
                if fix.t_s - first.t_s > a.max_wait_s {
                    return Err(l.invalid(
                        "initial.alignment.max_wait_s",
                        format!("no GNSS heading within {} s of the start", a.max_wait_s),
                    ));
                }
                if let Some(v) = fix_velocity(&gnss.fixes, k) {
                    if let Some(yaw_gnss) = heading_from_velocity(&v, a.gnss_min_speed_mps) {
                        let yaw_gnss_std = in_motion::course_std(&gnss.fixes, k, &v);
                        // The filter starts at the end of the static window; the heading found
                        // when the vehicle moves is carried back to that epoch by integrating
                        // the yaw rate (Euler kinematics, ψ̇ = (ω_y sin φ + ω_z cos φ)/cos θ) of
                        // the samples in between, corrected by the gyro bias seen at rest
                        // (the Earth rate is below a MEMS gyro's bias and is neglected there).
                        let bias = al.mean_w_b;
                        let (sr, cr) = al.roll_rad.sin_cos();
                        let cp = al.pitch_rad.cos();
                        let mut replay = Vec::new();
                        let mut dpsi = 0.0;
                        let static_end = cur;
                        while cur.t_s < fix.t_s {
                            cur = src.next()?.ok_or_else(|| {
                                ScenarioError::Other(format!(
                                    "{}: the IMU ends before the GNSS heading is available",
                                    imu_name()
                                ))
                            })?;
                            let w = cur.dtheta_rad - bias * cur.dt_s;
                            dpsi += (w.y * sr + w.z * cr) / cp;
                            replay.push(cur);
                        }
                        let yaw0 = ins_models::rotation::wrap_pi(yaw_gnss - dpsi);
                        let rpy = Vector3::new(al.roll_rad, al.pitch_rad, yaw0);
                        let pos = match given_pos {
                            Some(p) => p,
                            None => {
                                let p = fix_near(gnss.through(static_end.t_s + 5.0)?, static_end.t_s)
                                    .map_or(fix.pos, |f| f.pos);
                                if auto {
                                    in_motion::antenna_to_imu(&p, &rpy, &gnss_lever_arm(l))
                                } else {
                                    p
                                }
                            }
                        };
                        let pva = pva_of(pos, Vector3::zeros(), &rpy);
                        let mode_name = match (auto, coarse) {
                            (true, _) => "auto: coarse_alignment",
                            (false, true) => "coarse_alignment",
                            (false, false) => "gnss_heading",
                        };
                        let mut rep =
                            report(mode_name, static_end.t_s, src.read, rpy, "gnss_velocity", Some(&al));
                        rep.samples_before_start =
                            rep.samples_before_start.saturating_sub(replay.len() as u64);
                        rep.heading_carried_back_deg = Some(dpsi / DEG);
                        // σ of the carried-back heading: the course's, plus the gyro bias σ over
                        // the carrying time.
                        let carry_s = fix.t_s - static_end.t_s;
                        let yaw_std = yaw_gnss_std.hypot(gyro_bias_std_radps * carry_s);
                        let std = auto.then(|| AlignmentStd {
                            position_ned_m: fix_near(&gnss.fixes, static_end.t_s)
                                .map_or(fix.pos_std_m, |f| f.pos_std_m)
                                .into(),
                            velocity_ned_mps: None,
                            attitude_ned_rad: [al.tilt_std_rad, al.tilt_std_rad, yaw_std],
                        });
                        return Ok(Initialisation {
                            first: static_end,
                            pva,
                            report: rep,
                            replay,
                            gyro_bias_radps: Some(bias),
                            std,
                        });
                    }
                }
                k += 1;
            }
        }
    }
}

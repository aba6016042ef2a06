//! Initialisation of the nominal state (SPEC §5): given, from the reference, attitude zero,
//! static coarse alignment (levelling + gyrocompassing, Shin 2005 §4) with the heading from the
//! GNSS velocity when the gyro cannot sense the Earth rate, or levelling + GNSS heading. The IMU
//! samples used for the alignment are read here; the filter starts at the returned sample.

use crate::error::ScenarioError;
use crate::load::LoadedScenario;
use crate::readers::ImuReader;
use crate::run::{reference_at, DEG};
use crate::schema::{HeadingSource, InitialMode};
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
/// of the file (fixes more than [`PREFIX_MARGIN_S`] before the start time are dropped as they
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
        g: given_pos.map(|p| gravity(p.lat_rad, p.h_m)).unwrap_or(9.80665),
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
    match i.mode {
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
            })
        }
        InitialMode::CoarseAlignment | InitialMode::GnssHeading => {
            let a = &i.alignment;
            let coarse = i.mode == InitialMode::CoarseAlignment;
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
            while cur.t_s - samples[0].t_s < window_s {
                match src.next()? {
                    Some(s) => {
                        if coarse && a.wait_for_static && !src.is_static() {
                            break;
                        }
                        cur = s;
                        samples.push(s);
                    }
                    None => break,
                }
            }
            let lat = position_at(gnss, cur.t_s)?.lat_rad;
            let al = coarse_align(&samples, lat, gyro_bias_std_radps, accel_bias_std_mps2).map_err(|e| {
                l.invalid(
                    "initial.mode",
                    format!("coarse alignment over {} samples failed: {e}", samples.len()),
                )
            })?;
            let gyro_heading = if coarse { al.yaw_rad } else { None };
            let want_gnss = match (i.mode, a.heading) {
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
                let pos = position_at(gnss, cur.t_s)?;
                let pva = pva_of(pos, Vector3::zeros(), &rpy);
                let rep = report("coarse_alignment", cur.t_s, src.read, rpy, "gyrocompassing", Some(&al));
                return Ok(Initialisation {
                    first: cur,
                    pva,
                    report: rep,
                    replay: Vec::new(),
                    gyro_bias_radps: None,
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
                            None => fix_near(gnss.through(static_end.t_s + 5.0)?, static_end.t_s)
                                .map_or(fix.pos, |f| f.pos),
                        };
                        let pva = pva_of(pos, Vector3::zeros(), &rpy);
                        let mode = if coarse { "coarse_alignment" } else { "gnss_heading" };
                        let mut rep = report(mode, static_end.t_s, src.read, rpy, "gnss_velocity", Some(&al));
                        rep.samples_before_start =
                            rep.samples_before_start.saturating_sub(replay.len() as u64);
                        rep.heading_carried_back_deg = Some(dpsi / DEG);
                        return Ok(Initialisation {
                            first: static_end,
                            pva,
                            report: rep,
                            replay,
                            gyro_bias_radps: Some(bias),
                        });
                    }
                }
                k += 1;
            }
        }
    }
}

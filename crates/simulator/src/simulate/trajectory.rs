//! The simulated land-vehicle trajectory: a list of manoeuvre segments turned into a smooth
//! [`Trajectory`] on the rotating WGS84 Earth.
//!
//! # Motion model
//! The vehicle moves with a horizontal speed V(t) ≥ 0 along its heading ψ(t) and climbs at
//! ḣ = V·γ(t) (γ the road grade), so that v^n = V [cos ψ, sin ψ, −γ]. The body frame (FRD)
//! points along the velocity: roll 0, pitch θ = atan γ, yaw ψ (a level-riding body, no
//! suspension roll in turns). Latitude, longitude and height follow from the geodetic
//! rates φ̇ = v_N/(R_M + h), λ̇ = v_E/((R_N + h) cos φ), ḣ = −v_D (Groves 2013 eq. 2.111),
//! integrated by classical Runge–Kutta on knots every [`KNOT_STEP_S`] and by one more
//! Runge–Kutta step from the knot before any other time, so the position is a smooth
//! function of time whose derivative is the velocity to ≈ 1e-12 relative.
//!
//! # Smooth segments
//! Every manoeuvre shapes its command (longitudinal acceleration, yaw rate, grade) with a
//! window w(u) that rises from 0 to 1 by a raised cosine over `ramp_s`, holds, and falls back
//! to 0 by a raised cosine over the last `ramp_s` of the segment (the ramp is shortened to
//! half the segment when the segment is short). The acceleration, the yaw rate and the pitch
//! rate are therefore continuous (and zero) at every segment boundary, which the exact IMU
//! increments and the two-sample mechanization need for millimetre accuracy. The amplitude
//! is scaled so that the *nominal* totals hold exactly:
//! - `accelerate`: speed change = `accel_mps2 · duration_s` (peak acceleration
//!   `accel_mps2 · T/(T − ramp)`); a negative value brakes, the speed must stay ≥ 0;
//! - `turn`: heading change = `yaw_rate_deg_per_s · duration_s` (positive: to the right);
//! - `climb`: the grade rises from 0 to `grade` and back to 0 within the segment, at constant
//!   speed; height change = V · grade · (T − ramp);
//! - `stop`: brakes from the current speed to rest over `brake_s` (default 5 s, at most the
//!   segment) and stands still for the rest of `duration_s`;
//! - `static`: stands still (the vehicle must be at rest: brake with `stop` first);
//! - `cruise`: constant speed and heading.
//!
//! Before the first segment the vehicle keeps its initial state (so increments before t = 0
//! exist); after the last one it keeps its final speed and heading.
//!
//! # Vibration
//! [`SegmentTrajectory::with_vibration`] adds the small body velocities of a real car (lateral
//! and vertical while driving, all axes at rest; [`super::vibration`]) to the position and
//! velocity; without it the vehicle satisfies NHC and ZUPT exactly.

use ins_models::earth::radii;
use ins_models::kinematics::Trajectory;
use ins_models::rotation::euler_to_quaternion;
use ins_models::types::{Geodetic, Pva};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::vibration::Vibration;
use super::SimError;

/// Spacing of the position knots (s).
pub const KNOT_STEP_S: f64 = 0.05;

/// Step of the central differences of the nominal motion used by the vibration (s).
const VIBRATION_DIFFERENCE_STEP_S: f64 = 1e-3;

fn default_ramp() -> f64 {
    1.0
}

/// One manoeuvre of the trajectory. In YAML a segment is a map with exactly one key, the
/// segment's name: `- turn: { duration_s: 30, yaw_rate_deg_per_s: 3 }` (unknown keys are
/// rejected).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SegmentItem", into = "SegmentItem")]
pub enum Segment {
    /// Standing still (the vehicle must already be at rest).
    Static {
        /// Duration (s).
        duration_s: f64,
    },
    /// Speed change along the heading: Δv = `accel_mps2 · duration_s` (negative brakes).
    Accelerate {
        /// Duration (s).
        duration_s: f64,
        /// Mean acceleration (m/s²).
        accel_mps2: f64,
    },
    /// Constant speed and heading.
    Cruise {
        /// Duration (s).
        duration_s: f64,
    },
    /// Constant-speed turn: heading change `yaw_rate_deg_per_s · duration_s`.
    Turn {
        /// Duration (s).
        duration_s: f64,
        /// Mean heading rate (deg/s), positive to the right (clockwise from above).
        yaw_rate_deg_per_s: f64,
    },
    /// Constant-speed hill: the grade rises smoothly to `grade` and back to 0.
    Climb {
        /// Duration (s).
        duration_s: f64,
        /// Peak grade (rise over horizontal run; negative descends), |grade| < 1.
        grade: f64,
    },
    /// Brake to rest over `brake_s`, then stand still until `duration_s`.
    Stop {
        /// Total duration, braking included (s).
        duration_s: f64,
        /// Braking time (s); default 5 s, at most `duration_s`.
        brake_s: Option<f64>,
    },
}

/// Parameters of a segment that only has a duration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DurationOnly {
    duration_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct AccelerateItem {
    duration_s: f64,
    accel_mps2: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TurnItem {
    duration_s: f64,
    yaw_rate_deg_per_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ClimbItem {
    duration_s: f64,
    grade: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StopItem {
    duration_s: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    brake_s: Option<f64>,
}

/// The serde form of a [`Segment`]: a map with one key per kind (exactly one present). It
/// does not depend on how a data format represents enums.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SegmentItem {
    #[serde(rename = "static", default, skip_serializing_if = "Option::is_none")]
    stand: Option<DurationOnly>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    accelerate: Option<AccelerateItem>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cruise: Option<DurationOnly>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    turn: Option<TurnItem>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    climb: Option<ClimbItem>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    stop: Option<StopItem>,
}

impl TryFrom<SegmentItem> for Segment {
    type Error = String;

    fn try_from(i: SegmentItem) -> Result<Self, String> {
        let mut found = Vec::with_capacity(1);
        if let Some(p) = i.stand {
            found.push(Segment::Static { duration_s: p.duration_s });
        }
        if let Some(p) = i.accelerate {
            found.push(Segment::Accelerate { duration_s: p.duration_s, accel_mps2: p.accel_mps2 });
        }
        if let Some(p) = i.cruise {
            found.push(Segment::Cruise { duration_s: p.duration_s });
        }
        if let Some(p) = i.turn {
            found.push(Segment::Turn { duration_s: p.duration_s, yaw_rate_deg_per_s: p.yaw_rate_deg_per_s });
        }
        if let Some(p) = i.climb {
            found.push(Segment::Climb { duration_s: p.duration_s, grade: p.grade });
        }
        if let Some(p) = i.stop {
            found.push(Segment::Stop { duration_s: p.duration_s, brake_s: p.brake_s });
        }
        match (found.pop(), found.is_empty()) {
            (Some(s), true) => Ok(s),
            _ => Err("a segment is a map with exactly one of the keys static, accelerate, cruise, turn, climb, stop"
                .to_string()),
        }
    }
}

impl From<Segment> for SegmentItem {
    fn from(s: Segment) -> Self {
        let mut i = SegmentItem::default();
        match s {
            Segment::Static { duration_s } => i.stand = Some(DurationOnly { duration_s }),
            Segment::Accelerate { duration_s, accel_mps2 } => {
                i.accelerate = Some(AccelerateItem { duration_s, accel_mps2 })
            }
            Segment::Cruise { duration_s } => i.cruise = Some(DurationOnly { duration_s }),
            Segment::Turn { duration_s, yaw_rate_deg_per_s } => {
                i.turn = Some(TurnItem { duration_s, yaw_rate_deg_per_s })
            }
            Segment::Climb { duration_s, grade } => i.climb = Some(ClimbItem { duration_s, grade }),
            Segment::Stop { duration_s, brake_s } => i.stop = Some(StopItem { duration_s, brake_s }),
        }
        i
    }
}

impl Segment {
    /// Duration of the segment (s).
    pub fn duration_s(&self) -> f64 {
        match self {
            Segment::Static { duration_s }
            | Segment::Accelerate { duration_s, .. }
            | Segment::Cruise { duration_s }
            | Segment::Turn { duration_s, .. }
            | Segment::Climb { duration_s, .. }
            | Segment::Stop { duration_s, .. } => *duration_s,
        }
    }
}

/// The trajectory: start, initial heading and speed, and the segments.
///
/// ```
/// use simulator::simulate::trajectory::{Segment, TrajectoryConfig};
/// let cfg = TrajectoryConfig {
///     start_lat_lon_deg_h_m: [30.5, 114.3, 20.0],
///     initial_heading_deg: 90.0,
///     initial_speed_mps: 0.0,
///     ramp_s: 1.0,
///     segments: vec![
///         Segment::Static { duration_s: 10.0 },
///         Segment::Accelerate { duration_s: 10.0, accel_mps2: 1.0 },
///         Segment::Turn { duration_s: 30.0, yaw_rate_deg_per_s: 3.0 },
///     ],
///     imu_from_rear_axle_m: [0.0; 3],
/// };
/// let traj = cfg.build().unwrap();
/// assert_eq!(traj.duration_s(), 50.0);
/// assert!((traj.speed_mps(50.0) - 10.0).abs() < 1e-9);
/// assert!((traj.heading_rad(50.0).to_degrees() - 180.0).abs() < 1e-9);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// Start position: latitude (deg), longitude (deg), ellipsoidal height (m).
    pub start_lat_lon_deg_h_m: [f64; 3],
    /// Initial heading (deg, clockwise from north).
    pub initial_heading_deg: f64,
    /// Initial speed (m/s); default 0 (at rest).
    #[serde(default)]
    pub initial_speed_mps: f64,
    /// Length of the raised-cosine transitions at both ends of each segment (s); default 1.
    #[serde(default = "default_ramp")]
    pub ramp_s: f64,
    /// The manoeuvres, in order.
    pub segments: Vec<Segment>,
    /// Where the IMU sits relative to the vehicle's non-holonomic point (the middle of the rear
    /// axle), body FRD (m); default zero. The segments move that point (it never slips
    /// sideways nor leaves the road); the IMU, the truth and the GNSS lever arm are at the IMU,
    /// which in a turn moves sideways at ω_nb × l. The odometer reads the point's speed.
    #[serde(default, skip_serializing_if = "is_zero3")]
    pub imu_from_rear_axle_m: [f64; 3],
}

fn is_zero3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| *x == 0.0)
}

/// What a precomputed segment does.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// Speed V0 + a·W(u) over the whole segment.
    Speed { amplitude: f64 },
    /// Heading ψ0 + r·W(u).
    Yaw { amplitude: f64 },
    /// Grade γ·w(u).
    Grade { amplitude: f64 },
    /// Constant speed (cruise, static).
    Hold,
    /// Braking over [0, brake] with amplitude a (< 0), then at rest.
    Brake { amplitude: f64, brake_s: f64, ramp_s: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Seg {
    t0: f64,
    duration: f64,
    ramp: f64,
    v0: f64,
    yaw0: f64,
    kind: Kind,
}

/// Raised-cosine window over [0, t] with ramps τ: returns (w(u), W(u) = ∫₀ᵘ w).
fn window(u: f64, t: f64, tau: f64) -> (f64, f64) {
    let pi = std::f64::consts::PI;
    let rise =
        |s: f64| (0.5 * (1.0 - (pi * s / tau).cos()), 0.5 * s - tau / (2.0 * pi) * (pi * s / tau).sin());
    let u = u.clamp(0.0, t);
    if tau <= 0.0 {
        return (1.0, u);
    }
    if u < tau {
        rise(u)
    } else if u <= t - tau {
        (1.0, 0.5 * tau + (u - tau))
    } else {
        let (w, tail) = rise(t - u);
        (w, (t - tau) - tail)
    }
}

/// Speed, heading and grade at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Motion {
    speed: f64,
    yaw: f64,
    grade: f64,
}

impl Seg {
    fn motion(&self, t: f64) -> Motion {
        let u = t - self.t0;
        let (w, big_w) = window(u, self.duration, self.ramp);
        let mut m = Motion { speed: self.v0, yaw: self.yaw0, grade: 0.0 };
        match self.kind {
            Kind::Speed { amplitude } => m.speed = self.v0 + amplitude * big_w,
            Kind::Yaw { amplitude } => m.yaw = self.yaw0 + amplitude * big_w,
            Kind::Grade { amplitude } => m.grade = amplitude * w,
            Kind::Hold => {}
            Kind::Brake { amplitude, brake_s, ramp_s } => {
                m.speed = if u >= brake_s {
                    0.0
                } else {
                    let (_, wb) = window(u, brake_s, ramp_s);
                    (self.v0 + amplitude * wb).max(0.0)
                };
            }
        }
        m
    }

    fn end(&self) -> Motion {
        match self.kind {
            Kind::Brake { .. } => Motion { speed: 0.0, yaw: self.yaw0, grade: 0.0 },
            _ => self.motion(self.t0 + self.duration),
        }
    }
}

/// A [`TrajectoryConfig`] prepared for evaluation: implements [`Trajectory`] (time in
/// seconds since the start of the trajectory).
#[derive(Debug, Clone)]
pub struct SegmentTrajectory {
    start: Geodetic,
    initial: Motion,
    segs: Vec<Seg>,
    duration: f64,
    /// (lat, lon unwrapped, h) every [`KNOT_STEP_S`] from t = 0.
    knots: Vec<Vector3<f64>>,
    /// Optional body vibration added to the position and velocity.
    vibration: Option<Vibration>,
    /// The IMU's place relative to the rear-axle point, body FRD (m).
    imu_offset_m: Vector3<f64>,
}

fn invalid(key: String, message: String) -> SimError {
    SimError::Invalid { key, message }
}

impl TrajectoryConfig {
    /// Validates the configuration and precomputes the segments and the position knots.
    pub fn build(&self) -> Result<SegmentTrajectory, SimError> {
        let [lat, lon, h] = self.start_lat_lon_deg_h_m;
        if !(lat.is_finite() && lon.is_finite() && h.is_finite()) || lat.abs() > 89.0 {
            return Err(invalid(
                "trajectory.start_lat_lon_deg_h_m".into(),
                format!("must be finite with |latitude| ≤ 89° (got {:?})", self.start_lat_lon_deg_h_m),
            ));
        }
        if !self.initial_heading_deg.is_finite() {
            return Err(invalid("trajectory.initial_heading_deg".into(), "must be finite".into()));
        }
        if !(self.initial_speed_mps.is_finite() && self.initial_speed_mps >= 0.0) {
            return Err(invalid("trajectory.initial_speed_mps".into(), "must be finite and ≥ 0".into()));
        }
        if !(self.ramp_s.is_finite() && self.ramp_s >= 0.0) {
            return Err(invalid("trajectory.ramp_s".into(), "must be finite and ≥ 0".into()));
        }
        if self.segments.is_empty() {
            return Err(invalid("trajectory.segments".into(), "at least one segment is needed".into()));
        }
        if !self.imu_from_rear_axle_m.iter().all(|x| x.is_finite() && x.abs() <= 20.0) {
            return Err(invalid(
                "trajectory.imu_from_rear_axle_m".into(),
                format!("must be finite, each |component| ≤ 20 m (got {:?})", self.imu_from_rear_axle_m),
            ));
        }
        let initial =
            Motion { speed: self.initial_speed_mps, yaw: self.initial_heading_deg.to_radians(), grade: 0.0 };
        let mut segs = Vec::with_capacity(self.segments.len());
        let (mut t0, mut state) = (0.0, initial);
        for (k, s) in self.segments.iter().enumerate() {
            let key = |f: &str| format!("trajectory.segments[{k}].{f}");
            let duration = s.duration_s();
            if !(duration.is_finite() && duration > 0.0) {
                return Err(invalid(key("duration_s"), format!("must be > 0 (got {duration})")));
            }
            let ramp = self.ramp_s.min(0.5 * duration);
            let held = duration - ramp;
            let kind = match *s {
                Segment::Static { .. } => {
                    if state.speed > 1e-9 {
                        return Err(invalid(
                            key("static"),
                            format!(
                                "the vehicle moves at {:.3} m/s here; brake with 'stop' first",
                                state.speed
                            ),
                        ));
                    }
                    state.speed = 0.0;
                    Kind::Hold
                }
                Segment::Cruise { .. } => Kind::Hold,
                Segment::Accelerate { accel_mps2, .. } => {
                    if !accel_mps2.is_finite() {
                        return Err(invalid(key("accel_mps2"), "must be finite".into()));
                    }
                    let end = state.speed + accel_mps2 * duration;
                    if end < -1e-9 {
                        return Err(invalid(
                            key("accel_mps2"),
                            format!("the speed would become negative ({end:.3} m/s); use 'stop' to halt"),
                        ));
                    }
                    Kind::Speed { amplitude: accel_mps2 * duration / held }
                }
                Segment::Turn { yaw_rate_deg_per_s, .. } => {
                    if !(yaw_rate_deg_per_s.is_finite() && yaw_rate_deg_per_s.abs() <= 90.0) {
                        return Err(invalid(
                            key("yaw_rate_deg_per_s"),
                            "must be finite, |rate| ≤ 90 deg/s".into(),
                        ));
                    }
                    Kind::Yaw { amplitude: yaw_rate_deg_per_s.to_radians() * duration / held }
                }
                Segment::Climb { grade, .. } => {
                    if !(grade.is_finite() && grade.abs() < 1.0) {
                        return Err(invalid(
                            key("grade"),
                            format!("must be finite with |grade| < 1 (got {grade})"),
                        ));
                    }
                    Kind::Grade { amplitude: grade }
                }
                Segment::Stop { brake_s, .. } => {
                    let brake = brake_s.unwrap_or(5.0).min(duration);
                    if !(brake.is_finite() && brake > 0.0) {
                        return Err(invalid(key("brake_s"), format!("must be > 0 (got {brake})")));
                    }
                    let ramp_b = self.ramp_s.min(0.5 * brake);
                    Kind::Brake { amplitude: -state.speed / (brake - ramp_b), brake_s: brake, ramp_s: ramp_b }
                }
            };
            let seg = Seg { t0, duration, ramp, v0: state.speed, yaw0: state.yaw, kind };
            state = seg.end();
            state.speed = state.speed.max(0.0);
            segs.push(seg);
            t0 += duration;
        }
        let mut traj = SegmentTrajectory {
            start: Geodetic::from_deg(lat, lon, h),
            initial,
            segs,
            duration: t0,
            knots: Vec::new(),
            vibration: None,
            imu_offset_m: Vector3::from(self.imu_from_rear_axle_m),
        };
        traj.compute_knots();
        Ok(traj)
    }
}

impl SegmentTrajectory {
    /// The same trajectory with a body vibration added to its position and velocity (see
    /// [`super::vibration`]; the speed, heading, grade and static flags stay the nominal ones).
    pub fn with_vibration(mut self, vibration: Vibration) -> Self {
        self.vibration = Some(vibration);
        self
    }

    /// Total duration of the segments (s).
    pub fn duration_s(&self) -> f64 {
        self.duration
    }

    /// Start position.
    pub fn start(&self) -> Geodetic {
        self.start
    }

    fn motion(&self, t: f64) -> Motion {
        if t <= 0.0 {
            return self.initial;
        }
        let i = self.segs.partition_point(|s| s.t0 <= t);
        match self.segs.get(i.saturating_sub(1)) {
            Some(s) if t <= s.t0 + s.duration => s.motion(t),
            Some(s) => s.end(),
            None => self.initial,
        }
    }

    /// Horizontal speed V (m/s) at `t_s`.
    pub fn speed_mps(&self, t_s: f64) -> f64 {
        self.motion(t_s).speed
    }

    /// Heading ψ (rad, not wrapped) at `t_s`.
    pub fn heading_rad(&self, t_s: f64) -> f64 {
        self.motion(t_s).yaw
    }

    /// Road grade γ at `t_s`.
    pub fn grade(&self, t_s: f64) -> f64 {
        self.motion(t_s).grade
    }

    /// Speed along the body's forward axis, V·√(1 + γ²) (what an odometer measures).
    pub fn forward_speed_mps(&self, t_s: f64) -> f64 {
        let m = self.motion(t_s);
        m.speed * (1.0 + m.grade * m.grade).sqrt()
    }

    /// Is the vehicle at rest at `t_s`?
    pub fn is_static(&self, t_s: f64) -> bool {
        self.motion(t_s).speed == 0.0
    }

    fn vel_n(m: &Motion) -> Vector3<f64> {
        Vector3::new(m.speed * m.yaw.cos(), m.speed * m.yaw.sin(), -m.speed * m.grade)
    }

    /// d(lat, lon, h)/dt at time t and position y.
    fn rhs(&self, t: f64, y: &Vector3<f64>) -> Vector3<f64> {
        let v = Self::vel_n(&self.motion(t));
        let (rm, rn) = radii(y.x);
        Vector3::new(v.x / (rm + y.z), v.y / ((rn + y.z) * y.x.cos()), -v.z)
    }

    fn rk4(&self, t: f64, y: &Vector3<f64>, h: f64) -> Vector3<f64> {
        let k1 = self.rhs(t, y);
        let k2 = self.rhs(t + 0.5 * h, &(y + k1 * (0.5 * h)));
        let k3 = self.rhs(t + 0.5 * h, &(y + k2 * (0.5 * h)));
        let k4 = self.rhs(t + h, &(y + k3 * h));
        y + (k1 + 2.0 * k2 + 2.0 * k3 + k4) * (h / 6.0)
    }

    fn compute_knots(&mut self) {
        let n = (self.duration / KNOT_STEP_S).ceil() as usize + 2;
        let mut knots = Vec::with_capacity(n + 1);
        let mut y = self.start.to_vector();
        knots.push(y);
        for k in 0..n {
            y = self.rk4(k as f64 * KNOT_STEP_S, &y, KNOT_STEP_S);
            knots.push(y);
        }
        self.knots = knots;
    }

    /// Geodetic position (lat, lon unwrapped, h) at `t`: from the knot at or before `t` by
    /// Runge–Kutta steps of at most [`KNOT_STEP_S`].
    fn position(&self, t: f64) -> Vector3<f64> {
        let last = self.knots.len().saturating_sub(1);
        let k = if t <= 0.0 { 0 } else { ((t / KNOT_STEP_S).floor() as usize).min(last) };
        let (tk, mut y) = match self.knots.get(k) {
            Some(y) => (k as f64 * KNOT_STEP_S, *y),
            None => (0.0, self.start.to_vector()),
        };
        let span = t - tk;
        let steps = ((span.abs() / KNOT_STEP_S).ceil() as usize).max(1);
        let h = span / steps as f64;
        for i in 0..steps {
            y = self.rk4(tk + i as f64 * h, &y, h);
        }
        y
    }
}

impl Trajectory for SegmentTrajectory {
    fn pva(&self, t_s: f64) -> Pva {
        let m = self.motion(t_s);
        let mut y = self.position(t_s);
        let q_bn = euler_to_quaternion(&Vector3::new(0.0, m.grade.atan(), m.yaw));
        let mut vel_n = Self::vel_n(&m);
        let offset = self.imu_offset_m != Vector3::zeros();
        if self.vibration.is_some() || offset {
            // Rates of the smooth nominal motion by central differences (the vibration itself
            // is differentiated analytically).
            let h = VIBRATION_DIFFERENCE_STEP_S;
            let (after, before) = (self.motion(t_s + h), self.motion(t_s - h));
            let c = |m: &Motion| {
                euler_to_quaternion(&Vector3::new(0.0, m.grade.atan(), m.yaw))
                    .to_rotation_matrix()
                    .into_inner()
            };
            let c_rate = (c(&after) - c(&before)) / (2.0 * h);
            let c_bn = q_bn.to_rotation_matrix().into_inner();
            // The body displacement of the vibration and of the IMU's place (NED, m) and its rate:
            // r_imu = r_point + C_b^n l, v_imu = v_point + Ċ_b^n l (= C_b^n (ω_nb × l)).
            let (mut dn, mut dv) = (c_bn * self.imu_offset_m, c_rate * self.imu_offset_m);
            if let Some(vib) = &self.vibration {
                let speed_rate = (after.speed - before.speed) / (2.0 * h);
                let (vn, vv) = vib.ned(t_s, m.speed, speed_rate, &c_bn, &c_rate);
                dn += vn;
                dv += vv;
            }
            let (rm, rn) = radii(y.x);
            y += Vector3::new(dn.x / (rm + y.z), dn.y / ((rn + y.z) * y.x.cos()), -dn.z);
            vel_n += dv;
        }
        let pos = Geodetic::new(y.x, ins_models::rotation::wrap_pi(y.y), y.z);
        Pva { pos, vel_n, q_bn }
    }
}

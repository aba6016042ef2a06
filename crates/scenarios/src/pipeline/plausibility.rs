//! Plausibility of the declared inputs, checked at load from the data themselves, before the
//! run: a wrong unit, axis convention, time base, initial position or lever arm gives a one-line
//! error naming the key (and its file:line), instead of a run that exits 0 kilometres off.
//!
//! What is read: the IMU samples of the first [`IMU_PREFIX_S`] from the start, the last lines of
//! the IMU file (its last time), the GNSS fixes up to the start. Checks:
//!
//! - On the quietest [`WINDOW_S`] window of the IMU prefix (least spread of the specific force):
//!   `|f̄| / g(φ, h)` within [`ACCEL_RATIO_MIN`, `ACCEL_RATIO_MAX`] (catches `accel_unit: g` for
//!   m/s² data, ×9.81, and the reverse), and the gravity direction: at rest or cruising a land
//!   vehicle's body is near level, so in FRD the specific force points up, `−f̄_z/|f̄| ≥ cos 60°`
//!   (catches `axes: frd` for `rfu` data: gravity on +z).
//! - On the longest static stretch (every window's specific-force std below
//!   [`STATIC_ACCEL_STD_MPS2`]) of at least [`GYRO_STATIC_MIN_S`], when the gyro's declared bias
//!   std is below a third of the Earth rate: `|ω̄|` within `[Ω_ie/4, 4 Ω_ie + 3√3 σ_b]` (a static
//!   gyro senses the whole Earth rate whatever its orientation; catches `gyro_unit: deg_per_s`
//!   for rad/s data, ÷57, and the reverse).
//! - On every sample of the prefix: `|ω| ≤` [`MAX_RATE_RADPS`] (a land vehicle's rates are
//!   bounded).
//! - GNSS/IMU time overlap: an error when no fix falls inside the IMU span, a warning when the
//!   fixes cover only part of it; both spans are printed.
//! - The initial position given against the first fixes: an error beyond
//!   [`INIT_POS_ERROR_M`], a warning beyond `max(`[`INIT_POS_WARN_M`]`, 10 σ)`.
//! - Every `lever_arm_m` of the measurements (KF-GINS: `antlever`): a warning beyond
//!   [`LEVER_WARN_M`], an error beyond [`LEVER_ERROR_M`].

use super::inputs::{GnssInput, ImuInput};
use crate::error::ScenarioError;
use crate::load::LoadedScenario;
use crate::readers::{ImuReader, ImuSource};
use crate::schema::InitialMode;
use ins_models::earth::{geodetic_to_ecef, gravity, ned_difference, WGS84_OMEGA_IE_RADPS};
use ins_models::units::{DEG_PER_H, STANDARD_GRAVITY_MPS2};
use ins_models::{Geodetic, GnssFix};
use nalgebra::Vector3;
use std::path::Path;

/// IMU data read from the start for the checks (s).
pub const IMU_PREFIX_S: f64 = 120.0;
/// Window of the specific-force statistics (s).
pub const WINDOW_S: f64 = 2.0;
/// Smallest plausible `|f̄| / g` on the quietest window.
pub const ACCEL_RATIO_MIN: f64 = 0.8;
/// Largest plausible `|f̄| / g` on the quietest window.
pub const ACCEL_RATIO_MAX: f64 = 1.25;
/// Per-axis std of the specific force below which a window counts as static (m/s²).
pub const STATIC_ACCEL_STD_MPS2: f64 = 0.03;
/// Shortest static stretch on which the gyro magnitude is checked (s).
pub const GYRO_STATIC_MIN_S: f64 = 20.0;
/// Largest angular rate of a land vehicle (rad/s), with a wide margin (≈ 290 deg/s).
pub const MAX_RATE_RADPS: f64 = 5.0;
/// Initial position farther than this from the first fix: error (m).
pub const INIT_POS_ERROR_M: f64 = 1000.0;
/// Initial position farther than this (and 10 σ) from the first fix: warning (m).
pub const INIT_POS_WARN_M: f64 = 50.0;
/// Lever arm longer than this: warning (m).
pub const LEVER_WARN_M: f64 = 5.0;
/// Lever arm longer than this: error (m).
pub const LEVER_ERROR_M: f64 = 20.0;

/// Statistics of one window of IMU samples.
#[derive(Debug, Clone, Copy)]
struct Window {
    t0_s: f64,
    t1_s: f64,
    n: usize,
    f_mean: Vector3<f64>,
    f_std_max: f64,
    f_var_sum: f64,
    w_mean: Vector3<f64>,
}

/// Accumulates a window.
#[derive(Default)]
struct Acc {
    t0_s: f64,
    n: usize,
    f: Vector3<f64>,
    ff: Vector3<f64>,
    w: Vector3<f64>,
}

impl Acc {
    fn close(&self, t1_s: f64) -> Option<Window> {
        if self.n < 3 {
            return None;
        }
        let n = self.n as f64;
        let mean = self.f / n;
        let var = (self.ff / n - mean.component_mul(&mean)).map(|v| v.max(0.0));
        Some(Window {
            t0_s: self.t0_s,
            t1_s,
            n: self.n,
            f_mean: mean,
            f_std_max: var.max().sqrt(),
            f_var_sum: var.sum(),
            w_mean: self.w / n,
        })
    }
}

/// Which key a finding is about: the scenario's key and the KF-GINS configuration's.
struct Keys<'a> {
    l: &'a LoadedScenario,
    kfgins: bool,
}

impl Keys<'_> {
    fn error(&self, scenario_key: &str, kfgins_key: &str, message: String) -> ScenarioError {
        self.l.invalid(if self.kfgins { kfgins_key } else { scenario_key }, message)
    }

    fn name<'k>(&self, scenario_key: &'k str, kfgins_key: &'k str) -> &'k str {
        if self.kfgins {
            kfgins_key
        } else {
            scenario_key
        }
    }
}

/// Checks the scenario's inputs against the data; returns the warnings, or the first error.
/// `gnss_last_t_s` is the last fix time of the load scan.
pub fn check_inputs(
    l: &LoadedScenario,
    imu: &ImuInput,
    gnss: Option<&GnssInput>,
    gnss_last_t_s: Option<f64>,
) -> Result<Vec<String>, ScenarioError> {
    let sc = &l.scenario;
    let keys = Keys { l, kfgins: crate::kfgins_config::is_kfgins_config(&l.text) };
    let mut warnings = Vec::new();
    check_lever_arms(&keys, &mut warnings)?;
    let start = sc.time.start_s.unwrap_or(f64::NEG_INFINITY);
    let end = sc.time.end_s.unwrap_or(f64::INFINITY);

    // The IMU prefix, in windows.
    let mut windows: Vec<Window> = Vec::new();
    let mut acc = Acc::default();
    let mut imu_first: Option<f64> = None;
    let mut max_rate = (0.0_f64, 0.0_f64);
    for s in imu.open(&sc.data.imu)? {
        let s = s?;
        if s.t_s < start - 1e-9 || s.dt_s.is_nan() || s.dt_s <= 0.0 {
            continue;
        }
        let t_first = *imu_first.get_or_insert(s.t_s);
        if s.t_s - t_first > IMU_PREFIX_S || s.t_s > end {
            break;
        }
        let f = s.dvel_mps / s.dt_s;
        let w = s.dtheta_rad / s.dt_s;
        if w.norm() > max_rate.0 {
            max_rate = (w.norm(), s.t_s);
        }
        if acc.n == 0 {
            acc.t0_s = s.t_s;
        } else if s.t_s - acc.t0_s >= WINDOW_S {
            windows.extend(acc.close(s.t_s));
            acc = Acc { t0_s: s.t_s, ..Acc::default() };
        }
        acc.n += 1;
        acc.f += f;
        acc.ff += f.component_mul(&f);
        acc.w += w;
    }
    windows.extend(acc.close(acc.t0_s + WINDOW_S));
    let Some(imu_first) = imu_first else { return Ok(warnings) };

    // The first fixes (up to the first one after the IMU start).
    let gnss_src = sc.data.gnss.as_ref();
    let (gnss_first, fix_at_start) = match (gnss_src, gnss) {
        (Some(_), Some(g)) => first_fixes(g, imu_first)?,
        _ => (None, None),
    };

    // Gravity where the drive starts.
    let given = sc.initial.position_lat_lon_deg_h_m.map(|p| Geodetic::from_deg(p[0], p[1], p[2]));
    let here = fix_at_start.map(|f| f.pos).or(given);
    let g = here.map_or(STANDARD_GRAVITY_MPS2, |p| gravity(p.lat_rad, p.h_m));

    if let Some(q) = windows.iter().min_by(|a, b| a.f_var_sum.total_cmp(&b.f_var_sum)) {
        let norm = q.f_mean.norm();
        let ratio = norm / g;
        if !(ACCEL_RATIO_MIN..=ACCEL_RATIO_MAX).contains(&ratio) {
            let hint = if (7.0..=13.0).contains(&ratio) {
                ": the data look like m/s² declared as g"
            } else if (0.075..=0.14).contains(&ratio) {
                ": the data look like g declared as m/s²"
            } else {
                ": check the accelerometer unit and columns"
            };
            return Err(keys.error(
                "data.imu.accel_unit",
                "imupath",
                format!(
                    "on the quietest stretch of the IMU (t = {:.1}–{:.1} s) the specific force reads |f| = {norm:.3} m/s², local gravity is {g:.3} m/s² (ratio {ratio:.3}){hint}",
                    q.t0_s, q.t1_s
                ),
            ));
        }
        let up = -q.f_mean.z / norm;
        if up < 0.5 {
            let key = if sc.data.imu.sensor_to_body.is_some() {
                "data.imu.sensor_to_body"
            } else {
                "data.imu.axes"
            };
            let declared = sc.data.imu.axes.as_deref().unwrap_or("none: the data are taken as FRD");
            return Err(keys.error(
                key,
                "imupath",
                format!(
                    "on the quietest stretch of the IMU (t = {:.1}–{:.1} s) the specific force in body FRD is ({:.2}, {:.2}, {:.2}) m/s², tilted {:.0}° from up (−z); a land vehicle's body is near level, so the declared axes ({declared}) do not match the data",
                    q.t0_s,
                    q.t1_s,
                    q.f_mean.x,
                    q.f_mean.y,
                    q.f_mean.z,
                    up.clamp(-1.0, 1.0).acos().to_degrees()
                ),
            ));
        }
    }
    if max_rate.0 > MAX_RATE_RADPS {
        return Err(keys.error(
            "data.imu.gyro_unit",
            "imupath",
            format!(
                "the angular rate reaches {:.1} rad/s ({:.0} deg/s) at t = {:.3} s, more than a land vehicle turns ({MAX_RATE_RADPS} rad/s): check the gyro unit (deg/s read as rad/s?) and columns",
                max_rate.0,
                max_rate.0.to_degrees(),
                max_rate.1
            ),
        ));
    }
    check_static_gyro(&keys, &windows)?;

    // Time overlap of the GNSS with the IMU span.
    if let (Some(g0), Some(g1)) = (gnss_first.map(|f| f.t_s), gnss_last_t_s) {
        let imu_last = match imu {
            ImuInput::File(p) => imu_last_time(&sc.data.imu, p),
            ImuInput::Memory(_) => imu.table_last_time(&sc.data.imu),
        }
        .unwrap_or(f64::INFINITY);
        let (r0, r1) = (imu_first, imu_last.min(end));
        let spans = format!(
            "GNSS {g0:.3}–{g1:.3} s, IMU {imu_first:.3}–{} s",
            if imu_last.is_finite() { format!("{imu_last:.3}") } else { "?".into() }
        );
        let key = keys.name("data.gnss.time_offset_s", "gnsspath");
        if g1 < r0 || g0 > r1 {
            return Err(keys.error(
                "data.gnss.time_offset_s",
                "gnsspath",
                format!("no GNSS fix inside the IMU span ({spans}): a wrong GPS week or time offset?"),
            ));
        }
        if r1.is_finite() {
            let covered = g1.min(r1) - g0.max(r0);
            let uncovered = (r1 - r0) - covered;
            if uncovered > 10.0_f64.max(0.05 * (r1 - r0)) {
                warnings.push(format!(
                    "the GNSS covers only {covered:.0} s of the {:.0} s IMU span ({spans}); the rest is unaided (check {key} and the time bases)",
                    r1 - r0
                ));
            }
        }
    }

    // The initial position against the first fix.
    if let (Some(p), Some(f)) = (given, fix_at_start) {
        if sc.initial.mode != InitialMode::Reference && (f.t_s - imu_first).abs() <= 10.0 {
            let d = (geodetic_to_ecef(&p) - geodetic_to_ecef(&f.pos)).norm();
            let d_h = if d < 1e5 { ned_difference(&p, &f.pos).xy().norm() } else { d };
            let pos = sc.initial.position_lat_lon_deg_h_m.unwrap_or_default();
            let key = ("initial.position_lat_lon_deg_h_m", "initpos");
            if d_h > INIT_POS_ERROR_M {
                let radians = Geodetic::from_deg(pos[0].to_degrees(), pos[1].to_degrees(), pos[2]);
                let hint = if pos[0].abs() <= std::f64::consts::FRAC_PI_2
                    && pos[1].abs() <= std::f64::consts::PI
                    && (geodetic_to_ecef(&radians) - geodetic_to_ecef(&f.pos)).norm() < 10_000.0
                {
                    " (the values look like radians; give degrees)"
                } else {
                    ""
                };
                return Err(keys.error(
                    key.0,
                    key.1,
                    format!(
                        "the initial position ({:.7}°, {:.7}°, {:.1} m) is {:.1} km from the first GNSS fix ({:.7}°, {:.7}°) at t = {:.3} s{hint}",
                        pos[0],
                        pos[1],
                        pos[2],
                        d_h / 1000.0,
                        f.pos.lat_rad.to_degrees(),
                        f.pos.lon_rad.to_degrees(),
                        f.t_s
                    ),
                ));
            }
            let sd = sc.initial.std.position_ned_m;
            if d_h > INIT_POS_WARN_M.max(10.0 * sd[0].hypot(sd[1])) {
                warnings.push(format!(
                    "{}: the initial position is {d_h:.0} m from the first GNSS fix at t = {:.3} s",
                    keys.name(key.0, key.1),
                    f.t_s
                ));
            }
        }
    }
    Ok(warnings)
}

/// The gyro magnitude on the longest static stretch against the Earth rate, when the gyro's
/// bias is small enough to see it.
fn check_static_gyro(keys: &Keys, windows: &[Window]) -> Result<(), ScenarioError> {
    let m = &keys.l.scenario.imu_model;
    let bias_std = m.gyro_bias_std_deg_per_h.iter().fold(0.0_f64, |a, b| a.max(*b)) * DEG_PER_H;
    let omega = WGS84_OMEGA_IE_RADPS;
    if bias_std.is_nan() || bias_std >= omega / 3.0 {
        return Ok(());
    }
    // The longest run of consecutive static windows.
    let mut best = (0usize, 0usize);
    let mut cur: Option<usize> = None;
    for k in 0..=windows.len() {
        let quiet = windows.get(k).is_some_and(|w| w.f_std_max <= STATIC_ACCEL_STD_MPS2);
        match (quiet, cur) {
            (true, None) => cur = Some(k),
            (false, Some(s)) => {
                if k - s > best.1 - best.0 {
                    best = (s, k);
                }
                cur = None;
            }
            _ => {}
        }
    }
    let run = &windows[best.0..best.1];
    let (Some(a), Some(b)) = (run.first(), run.last()) else { return Ok(()) };
    if b.t1_s - a.t0_s < GYRO_STATIC_MIN_S {
        return Ok(());
    }
    let n: usize = run.iter().map(|w| w.n).sum();
    let w_mean = run.iter().map(|w| w.w_mean * w.n as f64).sum::<Vector3<f64>>() / n as f64;
    let lo = omega / 4.0;
    let hi = 4.0 * omega + 3.0 * 3.0_f64.sqrt() * bias_std;
    let r = w_mean.norm();
    if !(lo..=hi).contains(&r) {
        let hint = if r < lo { "rad/s read as deg/s?" } else { "deg/s read as rad/s?" };
        return Err(keys.error(
            "data.imu.gyro_unit",
            "imupath",
            format!(
                "at rest (t = {:.1}–{:.1} s) the gyro reads |ω| = {:.2} deg/h; a static gyro senses the Earth rate, {:.2} deg/h (± its bias): check the gyro unit ({hint})",
                a.t0_s,
                b.t1_s,
                r / DEG_PER_H,
                omega / DEG_PER_H
            ),
        ));
    }
    Ok(())
}

/// The first fix of the GNSS file and the first one at or after `t_s − 1 s`.
fn first_fixes(gnss: &GnssInput, t_s: f64) -> Result<(Option<GnssFix>, Option<GnssFix>), ScenarioError> {
    let mut first = None;
    for f in gnss.stream()? {
        let f = f?;
        first.get_or_insert(f);
        if f.t_s >= t_s - 1.0 {
            return Ok((first, Some(f)));
        }
    }
    Ok((first, None))
}

/// The time of the last sample of the IMU file, read from its last 16 KiB.
fn imu_last_time(src: &ImuSource, path: &Path) -> Option<f64> {
    use std::io::{Read, Seek, SeekFrom};
    let mut file = std::fs::File::open(path).ok()?;
    let len = file.metadata().ok()?.len();
    let from = len.saturating_sub(16 * 1024);
    file.seek(SeekFrom::Start(from)).ok()?;
    let mut buf = Vec::new();
    file.read_to_end(&mut buf).ok()?;
    let skip = if from > 0 { buf.iter().position(|&b| b == b'\n')? + 1 } else { 0 };
    let tail = buf.split_off(skip);
    let mut tail_src = src.clone();
    if from > 0 {
        tail_src.header_lines = None;
    }
    let reader = ImuReader::from_reader(&tail_src, path, Box::new(std::io::Cursor::new(tail))).ok()?;
    reader.map_while(Result::ok).map(|s| s.t_s).last()
}

/// Every `lever_arm_m` of the measurements against the size of a vehicle.
fn check_lever_arms(keys: &Keys, warnings: &mut Vec<String>) -> Result<(), ScenarioError> {
    let l = keys.l;
    for (k, m) in l.scenario.measurements.iter().enumerate() {
        let Ok(v) = serde_json::to_value(m) else { continue };
        let Some(inner) = v.as_object().and_then(|o| o.values().next()) else { continue };
        let Some(arm) = inner.get("lever_arm_m").and_then(|a| a.as_array()) else { continue };
        let arm: Vec<f64> = arm.iter().filter_map(|x| x.as_f64()).collect();
        let len = arm.iter().map(|x| x * x).sum::<f64>().sqrt();
        let key = format!("measurements[{k}].{}.lever_arm_m", m.name());
        let name = if keys.kfgins { "antlever".to_string() } else { key.clone() };
        if len > LEVER_ERROR_M {
            let message = format!(
                "lever arm {arm:?} is {len:.1} m long, more than a vehicle ({LEVER_ERROR_M} m): metres expected (centimetres given?)"
            );
            return Err(if keys.kfgins {
                l.invalid("antlever", message)
            } else {
                ScenarioError::Invalid {
                    file: l.path.clone(),
                    line: crate::load::locate_list_item(&l.text, "measurements", k).map(|item| {
                        // The key's own line inside the item (block or flow style).
                        l.text
                            .lines()
                            .enumerate()
                            .skip(item - 1)
                            .take_while(|(i, t)| *i + 1 == item || !t.trim_start().starts_with("- "))
                            .find(|(_, t)| t.contains("lever_arm_m"))
                            .map_or(item, |(i, _)| i + 1)
                    }),
                    key,
                    message,
                }
            });
        }
        if len > LEVER_WARN_M {
            warnings.push(format!("{name}: lever arm {arm:?} is {len:.1} m long; is it in metres?"));
        }
    }
    Ok(())
}

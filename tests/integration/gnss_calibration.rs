//! The GNSS calibration states of `gnss_position` (issue 13, item 3) on the project's
//! simulator:
//!
//! - `estimate_time_offset`: GNSS tags late by 0.10 s and early by 0.15 s
//!   (`gnss.latency_s`): after 120 s of driving with speed changes the estimated offset is
//!   within 10 ms of the truth, at every later epoch; the horizontal RMSE of the whole run is
//!   within 10 % of the no-delay run (without the state); the estimate is inside ±3σ at every
//!   epoch; without the state the same tags cost more than twice the RMSE.
//! - `estimate_lever_arm`: a lever arm set 0.5 m wrong (forward) is recovered within 5 cm
//!   horizontally after the turns; every axis is inside ±3σ at every epoch, and the vertical
//!   component, seen only through pitch/roll changes that a land vehicle barely makes, keeps a
//!   σ above 10 cm that covers its error (it is not recovered to 5 cm, and the σ says so).
//!
//! Each on two cases (an ICM-20602 and a tactical IMU, different seeds), so that the bounds
//! are not a fit to one noise realisation.
//!
//! The drive (257 s at 100 Hz): 30 s at rest, then accelerations and braking between 0 and
//! 18 m/s (one stop), turns of 90° left, 180° right and 180° left, a climb and a descent;
//! odometer at 10 Hz with NHC, as a land vehicle is run. GNSS with white noise:
//! 0.3/0.3/0.6 m at 5 Hz (a u-blox-like receiver) for the time offset; 2/2/4 cm at 1 Hz (RTK,
//! as a lever arm is calibrated) for the lever arm. At 1 Hz with 0.3 m noise and no
//! constraints the offset's σ after 120 s of driving is ~15 ms (ICM-20602): the offset is then
//! not determined to 10 ms, which the σ reports (see the report of the branch).

use navfuse::scenarios::{self, RunOptions};
use navfuse::simulator::gnss_model::{GnssConfig, OdometerConfig};
use navfuse::simulator::imu_model::{ImuConfig, ImuGrade};
use navfuse::simulator::trajectory::{Segment, TrajectoryConfig};
use navfuse::simulator::{simulate, InitialStdConfig, SimulationConfig};
use std::collections::HashMap;

/// Seconds at rest before the drive starts.
pub(crate) const STATIC_S: f64 = 30.0;
/// The true lever arm of the simulated antenna (FRD, m).
pub(crate) const LEVER_M: [f64; 3] = [1.0, 0.3, -1.2];

/// The drive with turns, hills and speed changes; GNSS at `rate_hz` with `std_m` white noise,
/// tags late by `latency_s`.
pub(crate) fn drive(
    grade: ImuGrade,
    seed: u64,
    rate_hz: f64,
    std_m: [f64; 3],
    latency_s: f64,
) -> SimulationConfig {
    use Segment::*;
    SimulationConfig {
        name: Some(format!("gnss-calibration-{grade:?}-{seed}")),
        seed,
        gps_week: 2300,
        start_sow_s: 100_000.0,
        trajectory: TrajectoryConfig {
            imu_from_rear_axle_m: [0.0; 3],
            start_lat_lon_deg_h_m: [30.5, 114.3, 20.0],
            initial_heading_deg: -30.0,
            initial_speed_mps: 0.0,
            ramp_s: 1.0,
            segments: vec![
                Static { duration_s: STATIC_S },
                Accelerate { duration_s: 8.0, accel_mps2: 1.5 },
                Cruise { duration_s: 10.0 },
                Accelerate { duration_s: 6.0, accel_mps2: -1.0 },
                Turn { duration_s: 20.0, yaw_rate_deg_per_s: 4.5 },
                Accelerate { duration_s: 8.0, accel_mps2: 1.5 },
                Climb { duration_s: 20.0, grade: 0.05 },
                Accelerate { duration_s: 10.0, accel_mps2: -1.2 },
                Turn { duration_s: 30.0, yaw_rate_deg_per_s: -6.0 },
                Accelerate { duration_s: 10.0, accel_mps2: 1.0 },
                Cruise { duration_s: 10.0 },
                Stop { duration_s: 10.0, brake_s: Some(6.0) },
                Accelerate { duration_s: 10.0, accel_mps2: 1.2 },
                Turn { duration_s: 20.0, yaw_rate_deg_per_s: 9.0 },
                Climb { duration_s: 20.0, grade: -0.04 },
                Accelerate { duration_s: 5.0, accel_mps2: -0.8 },
                Cruise { duration_s: 30.0 },
            ],
        },
        imu: ImuConfig { rate_hz: 100.0, grade: Some(grade), params: None },
        gnss: Some(GnssConfig {
            rate_hz,
            pos_std_ned_m: std_m,
            lever_arm_m: LEVER_M,
            outages_start_duration_s: Vec::new(),
            outliers: None,
            latency_s,
            correlated_error: None,
        }),
        odometer: Some(OdometerConfig {
            rate_hz: 10.0,
            speed_std_mps: 0.05,
            latency_s: 0.0,
            time_jitter_std_s: 0.0,
        }),
        vibration: None,
        baro: None,
        truth_rate_hz: 10.0,
        initial_std: InitialStdConfig::default(),
    }
}

/// A run: horizontal RMSE and the rows of `solution.csv` by column name.
struct Run {
    rmse_m: f64,
    rows: Vec<HashMap<String, f64>>,
}

impl Run {
    fn col(&self, row: &HashMap<String, f64>, name: &str) -> f64 {
        row.get(name).copied().unwrap_or_else(|| panic!("no column {name}"))
    }
}

/// Simulates `cfg`, writes `gnss_position: { <options>lever_arm_m: <lever> }` with NHC and the
/// odometer, runs it.
fn run(cfg: &SimulationConfig, options: &str, lever_m: [f64; 3]) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(cfg, dir.path()).unwrap();
    let text = std::fs::read_to_string(&sim.scenario_path).unwrap();
    let line = format!("  - gnss_position: {{ lever_arm_m: {:?} }}", LEVER_M);
    assert!(text.contains(&line), "{text}");
    let text = text.replace(
        &line,
        &format!(
            "  - gnss_position: {{ {options}lever_arm_m: {lever_m:?} }}\n  - nhc: {{ std_mps: [0.05, 0.05] }}\n  \
             - odometer: {{ std_mps: 0.05 }}"
        ),
    );
    let loaded = scenarios::parse_scenario(&sim.scenario_path, &text).unwrap();
    let out = dir.path().join("out");
    let summary =
        scenarios::run(&loaded, RunOptions { out_dir: Some(out.clone()), ..Default::default() }).unwrap();
    let csv = std::fs::read_to_string(out.join("solution.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(str::to_string).collect();
    let rows = lines
        .map(|l| header.iter().cloned().zip(l.split(',').map(|v| v.parse().unwrap_or(f64::NAN))).collect())
        .collect();
    Run { rmse_m: summary.navfuse.unwrap().horizontal_rmse_m, rows }
}

const OFFSET: &str = "estimate_time_offset: true, time_offset_std_s: 0.3, ";

fn time_offset_case(grade: ImuGrade, seed: u64) {
    let (rate, std) = (5.0, [0.3, 0.3, 0.6]);
    let rmse0 = run(&drive(grade, seed, rate, std, 0.0), "", LEVER_M).rmse_m;
    for latency in [0.10, -0.15] {
        let cfg = drive(grade, seed, rate, std, latency);
        let ignored = run(&cfg, "", LEVER_M).rmse_m;
        let r = run(&cfg, OFFSET, LEVER_M);
        let t0 = r.col(&r.rows[0], "t_s");
        let (mut worst_after, mut worst_sigmas, mut worst_at, mut at_120) = (0.0f64, 0.0f64, 0.0, f64::NAN);
        for row in &r.rows {
            let t = r.col(row, "t_s") - t0;
            let err = r.col(row, "gnss_time_offset_s") - latency;
            let ratio = err.abs() / r.col(row, "sigma_gnss_time_offset_s");
            if ratio > worst_sigmas {
                (worst_sigmas, worst_at) = (ratio, t);
            }
            if t >= STATIC_S + 120.0 {
                if at_120.is_nan() {
                    at_120 = err;
                }
                worst_after = worst_after.max(err.abs());
            }
        }
        let last = r.rows.last().unwrap();
        println!(
            "{grade:?} seed {seed}, tags {latency:+.2} s: offset error {:+.1} ms after 120 s of driving, \
             worst {:.1} ms after, {:+.1} ± {:.1} ms at the end, worst |error|/σ {worst_sigmas:.2} at {worst_at:.1} s; \
             RMSE {:.3} m (no delay {rmse0:.3} m, {:+.1} %; offset not estimated {ignored:.3} m)",
            at_120 * 1e3,
            worst_after * 1e3,
            (r.col(last, "gnss_time_offset_s") - latency) * 1e3,
            r.col(last, "sigma_gnss_time_offset_s") * 1e3,
            r.rmse_m,
            (r.rmse_m / rmse0 - 1.0) * 100.0,
        );
        assert!(worst_after < 0.010, "offset error {worst_after} s after 120 s of driving");
        assert!(worst_sigmas < 3.0, "offset error outside 3σ ({worst_sigmas:.2}σ)");
        assert!(r.rmse_m <= 1.10 * rmse0, "RMSE {} vs {rmse0} without delay", r.rmse_m);
        assert!(ignored > 2.0 * rmse0, "the delay must matter: {ignored} vs {rmse0}");
    }
}

/// ICM-20602, seed 11: tags late by 0.10 s and early by 0.15 s.
#[test]
fn gnss_time_offset_icm20602() {
    time_offset_case(ImuGrade::Icm20602, 11);
}

/// Tactical grade, seed 12: the same.
#[test]
fn gnss_time_offset_tactical() {
    time_offset_case(ImuGrade::Tactical, 12);
}

/// First principles: with a navigation-grade IMU and 1 cm GNSS noise (1 Hz) the estimator has
/// no bias of its own — the offset within 2 ms after the first acceleration, for tags on time
/// and late by 0.10 s; the lever arm within 1 cm horizontally. (On noisy drives the errors
/// follow the σ, zero-mean over the seeds.)
#[test]
fn gnss_calibration_noise_free_is_unbiased() {
    for latency in [0.0, 0.10] {
        let cfg = drive(ImuGrade::Navigation, 21, 1.0, [0.01, 0.01, 0.02], latency);
        let r = run(&cfg, OFFSET, LEVER_M);
        let t0 = r.col(&r.rows[0], "t_s");
        let worst = r
            .rows
            .iter()
            .filter(|row| r.col(row, "t_s") - t0 >= STATIC_S + 30.0)
            .map(|row| (r.col(row, "gnss_time_offset_s") - latency).abs())
            .fold(0.0f64, f64::max);
        println!(
            "noise-free, tags {latency:+.2} s: worst offset error {:.2} ms after 30 s of driving",
            worst * 1e3
        );
        assert!(worst < 0.002, "{worst}");
    }
    let cfg = drive(ImuGrade::Navigation, 21, 1.0, [0.01, 0.01, 0.02], 0.0);
    let set = [LEVER_M[0] + 0.5, LEVER_M[1], LEVER_M[2]];
    let r = run(&cfg, "estimate_lever_arm: true, lever_arm_std_m: 1.0, ", set);
    let last = r.rows.last().unwrap();
    let e: Vec<f64> = (0..3)
        .map(|i| set[i] + r.col(last, &format!("gnss_lever_arm_{}_m", ["x", "y", "z"][i])) - LEVER_M[i])
        .collect();
    let sz = r.col(last, "sigma_gnss_lever_arm_z_m");
    println!("noise-free lever arm error {e:+.4?} m, vertical σ {sz:.3} m");
    assert!(e[0].hypot(e[1]) < 0.01 && e[2].abs() < 3.0 * sz, "{e:?}, σz {sz}");
}

/// The end of the last turn (s since the start of the drive).
const TURNS_END_S: f64 = 202.0;

fn lever_arm_case(grade: ImuGrade, seed: u64) {
    let cfg = drive(grade, seed, 1.0, [0.02, 0.02, 0.04], 0.0);
    let set = [LEVER_M[0] + 0.5, LEVER_M[1], LEVER_M[2]];
    let r = run(&cfg, "estimate_lever_arm: true, lever_arm_std_m: 1.0, ", set);
    let axes = ["x", "y", "z"];
    let est =
        |row: &HashMap<String, f64>, i: usize| set[i] + r.col(row, &format!("gnss_lever_arm_{}_m", axes[i]));
    let sigma =
        |row: &HashMap<String, f64>, i: usize| r.col(row, &format!("sigma_gnss_lever_arm_{}_m", axes[i]));
    let t0 = r.col(&r.rows[0], "t_s");
    let mut worst_sigmas = [0.0f64; 3];
    let mut worst_horizontal_after = 0.0f64;
    for row in &r.rows {
        for i in 0..3 {
            worst_sigmas[i] = worst_sigmas[i].max((est(row, i) - LEVER_M[i]).abs() / sigma(row, i));
        }
        if r.col(row, "t_s") - t0 >= TURNS_END_S {
            let h = (est(row, 0) - LEVER_M[0]).hypot(est(row, 1) - LEVER_M[1]);
            worst_horizontal_after = worst_horizontal_after.max(h);
        }
    }
    let last = r.rows.last().unwrap();
    let e: Vec<f64> = (0..3).map(|i| est(last, i) - LEVER_M[i]).collect();
    let s: Vec<f64> = (0..3).map(|i| sigma(last, i)).collect();
    println!(
        "{grade:?} seed {seed}: lever arm set {set:?}, truth {LEVER_M:?}; error at the end \
         [{:+.3}, {:+.3}, {:+.3}] m, σ [{:.3}, {:.3}, {:.3}] m; worst horizontal error after the turns \
         {worst_horizontal_after:.3} m; worst |error|/σ {worst_sigmas:.2?}; RMSE {:.3} m",
        e[0], e[1], e[2], s[0], s[1], s[2], r.rmse_m
    );
    assert!(
        worst_horizontal_after < 0.05,
        "horizontal lever-arm error {worst_horizontal_after} m after the turns"
    );
    for (i, w) in worst_sigmas.iter().enumerate() {
        assert!(*w < 3.0, "axis {}: error outside 3σ ({w:.2}σ)", axes[i]);
    }
    // The vertical component: not determined by this drive, and its σ says so.
    assert!(s[2] > 0.1 && s[2] > 2.0 * s[0].max(s[1]), "vertical σ {} vs horizontal {s:?}", s[2]);
}

/// ICM-20602, seed 12: a lever arm 0.5 m too long forward.
#[test]
fn gnss_lever_arm_icm20602() {
    lever_arm_case(ImuGrade::Icm20602, 12);
}

/// Tactical grade, seed 13: the same.
#[test]
fn gnss_lever_arm_tactical() {
    lever_arm_case(ImuGrade::Tactical, 13);
}

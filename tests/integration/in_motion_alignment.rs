//! `initial.mode: auto` on simulated drives that start at rest or while moving (issue 13,
//! item 2): for the MEMS, ICM-20602 and tactical grades and starts at 0, 5, 15 and 30 m/s, the
//! run with no initial state and no reference is compared with the same drive initialised from
//! the truth (`initial.mode: given`, as the simulator writes it):
//!
//! - horizontal RMSE after the first 60 s within 10 % of the truth-initialised run's;
//! - ≥ 99 % of the epochs after the first 60 s inside ±3σ, per axis of position and velocity;
//! - at the first epoch, the NEES of position, velocity and attitude (diagonal σ, 3 dof each)
//!   below χ²_{0.999}(3) = 16.3 in every run, and its mean over the runs below the 99 % upper
//!   bound χ²_{0.99}(3N)/N: the initial σ covers the real initial error.
//!
//! A drive that starts at 5 m/s, stops within 3 s and drives off again checks that the
//! alignment waits for steady motion.
//!
//! The drives: 300 s at 100 Hz, GNSS at 1 Hz (0.3/0.3/0.6 m) with the antenna 0.5 m ahead and
//! 1.2 m above the IMU, turns of both signs, speed changes and a hill.

use nalgebra::Vector3;
use navfuse::core::chi2;
use navfuse::ins::earth::ned_difference;
use navfuse::ins::rotation::{euler_to_quaternion, quaternion_to_rotvec};
use navfuse::scenarios::evaluation::{read_nav_solution, read_nav_std, NavEpoch, NavStdEpoch};
use navfuse::scenarios::{self, RunOptions};
use navfuse::simulator::imu_model::ImuGrade;
use navfuse::simulator::test_drives::TestDrive;
use navfuse::simulator::trajectory::Segment;
use navfuse::simulator::{simulate, SimulationConfig};
use std::collections::BTreeMap;
use std::path::Path;

/// The drive: `v0_mps` at the start; from rest it stands 20 s and accelerates to 10 m/s first.
/// `stop_and_go`: brake to rest within 3 s, stand 5 s, drive off (before any steady motion).
fn drive(grade: ImuGrade, v0_mps: f64, stop_and_go: bool, seed: u64) -> SimulationConfig {
    use Segment::*;
    let mut segments = Vec::new();
    if v0_mps == 0.0 {
        segments.push(Static { duration_s: 20.0 });
        segments.push(Accelerate { duration_s: 10.0, accel_mps2: 1.0 });
    } else if stop_and_go {
        segments.push(Stop { duration_s: 8.0, brake_s: Some(3.0) });
        segments.push(Accelerate { duration_s: 10.0, accel_mps2: 1.0 });
    }
    segments.extend([
        Cruise { duration_s: 15.0 },
        Turn { duration_s: 20.0, yaw_rate_deg_per_s: 3.0 },
        Accelerate { duration_s: 10.0, accel_mps2: 0.5 },
        Cruise { duration_s: 30.0 },
        Turn { duration_s: 30.0, yaw_rate_deg_per_s: -3.0 },
        Climb { duration_s: 30.0, grade: 0.03 },
        Cruise { duration_s: 40.0 },
        Turn { duration_s: 20.0, yaw_rate_deg_per_s: 4.5 },
        Cruise { duration_s: 40.0 },
        Accelerate { duration_s: 10.0, accel_mps2: -0.3 },
        Cruise { duration_s: 45.0 },
    ]);
    TestDrive::new(format!("in-motion-{grade:?}-{v0_mps}"), seed, segments)
        .imu(grade, 100.0)
        .heading_deg(120.0)
        .initial_speed_mps(v0_mps)
        .build()
}

/// The simulator's scenario with `initial.mode: auto`, no initial state and no reference.
fn auto_text(given: &str) -> String {
    given
        .lines()
        .filter(|l| {
            let t = l.trim_start();
            !(t.starts_with("position_lat_lon_deg_h_m:")
                || t.starts_with("velocity_ned_mps:") && l.starts_with("  velocity")
                || t.starts_with("attitude_rpy_deg:") && l.starts_with("  attitude")
                || t.starts_with("reference:"))
        })
        .map(|l| if l.trim() == "mode: given" { "  mode: auto" } else { l })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Per matched truth epoch: time since the first solution epoch, errors and σ of position,
/// velocity and attitude.
struct Epoch {
    t_rel_s: f64,
    e: [Vector3<f64>; 3],
    s: [Vector3<f64>; 3],
}

struct Run {
    epochs: Vec<Epoch>,
    mode: String,
}

fn run(sim_dir: &Path, text: &str, out: &Path) -> Run {
    let scenario = sim_dir.join("scenario.yaml");
    let loaded = scenarios::parse_scenario(&scenario, text).unwrap();
    let summary = scenarios::run(
        &loaded,
        RunOptions { out_dir: Some(out.to_path_buf()), progress: None, gnss_outages: None },
    )
    .unwrap();
    let truth = read_nav_solution(&sim_dir.join("truth.nav")).unwrap();
    let sol = read_nav_solution(&out.join("solution.nav")).unwrap();
    let std = read_nav_std(&out.join("solution_std.txt")).unwrap();
    let key = |t: f64| (t * 1000.0).round() as i64;
    let truth: BTreeMap<i64, &NavEpoch> = truth.iter().map(|e| (key(e.t_s), e)).collect();
    let t0 = sol[0].t_s;
    let epochs = sol
        .iter()
        .zip(&std)
        .filter_map(|(s, sd): (&NavEpoch, &NavStdEpoch)| {
            let t = truth.get(&key(s.t_s)).filter(|t| (t.t_s - s.t_s).abs() < 1e-4)?;
            let phi = quaternion_to_rotvec(
                &(euler_to_quaternion(&t.rpy_rad) * euler_to_quaternion(&s.rpy_rad).inverse()),
            );
            Some(Epoch {
                t_rel_s: s.t_s - t0,
                e: [ned_difference(&t.pos, &s.pos), s.vel_n - t.vel_n, phi],
                s: [sd.sigma_pos_ned_m, sd.sigma_vel_ned_mps, sd.sigma_att_rad],
            })
        })
        .collect();
    Run { epochs, mode: summary.initialisation.mode }
}

/// Horizontal RMSE (m) and the share of position and velocity axis errors inside ±3σ, after
/// the first 60 s.
fn after_60s(r: &Run) -> (f64, f64) {
    let late: Vec<&Epoch> = r.epochs.iter().filter(|e| e.t_rel_s >= 60.0).collect();
    assert!(late.len() > 1000, "{} epochs after 60 s", late.len());
    let rmse =
        (late.iter().map(|e| e.e[0].x.powi(2) + e.e[0].y.powi(2)).sum::<f64>() / late.len() as f64).sqrt();
    let inside = late
        .iter()
        .flat_map(|e| (0..2).flat_map(move |b| (0..3).map(move |i| e.e[b][i].abs() <= 3.0 * e.s[b][i])))
        .filter(|x| *x)
        .count();
    (rmse, inside as f64 / (late.len() * 6) as f64)
}

/// NEES (diagonal) of position, velocity and attitude at the first epoch.
fn first_nees(r: &Run) -> [f64; 3] {
    let e = &r.epochs[0];
    assert!(e.t_rel_s < 0.2, "first matched epoch at {} s", e.t_rel_s);
    std::array::from_fn(|b| e.e[b].component_div(&e.s[b]).norm_squared())
}

struct Case {
    label: String,
    truth_rmse: f64,
    auto_rmse: f64,
    inside3: f64,
    nees0: [f64; 3],
}

fn case(grade: ImuGrade, v0: f64, stop_and_go: bool, seed: u64) -> Case {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(&drive(grade, v0, stop_and_go, seed), &dir.path().join("sim")).unwrap();
    let given = std::fs::read_to_string(&sim.scenario_path).unwrap();
    assert!(given.contains("  mode: given"), "the simulator writes mode: given");
    let truth = run(&sim.dir, &given, &dir.path().join("truth"));
    let auto = run(&sim.dir, &auto_text(&given), &dir.path().join("auto"));
    assert!(auto.mode.starts_with("auto"), "{}", auto.mode);
    if v0 > 0.0 {
        assert_eq!(auto.mode, "auto: in_motion");
    } else {
        assert_eq!(auto.mode, "auto: coarse_alignment");
    }
    let (truth_rmse, _) = after_60s(&truth);
    let (auto_rmse, inside3) = after_60s(&auto);
    let c = Case {
        label: format!("{grade:?} {v0} m/s{}", if stop_and_go { " stop-and-go" } else { "" }),
        truth_rmse,
        auto_rmse,
        inside3,
        nees0: first_nees(&auto),
    };
    println!(
        "{:<28} mode {:<24} RMSE truth-init {:.3} m auto {:.3} m ({:+.1} %), inside 3σ {:.2} %, first NEES pos/vel/att {:.2} {:.2} {:.2}",
        c.label,
        auto.mode,
        c.truth_rmse,
        c.auto_rmse,
        100.0 * (c.auto_rmse / c.truth_rmse - 1.0),
        100.0 * c.inside3,
        c.nees0[0],
        c.nees0[1],
        c.nees0[2]
    );
    c
}

fn check(cases: &[Case]) {
    for c in cases {
        assert!(c.auto_rmse <= 1.10 * c.truth_rmse, "{}: RMSE {} vs {}", c.label, c.auto_rmse, c.truth_rmse);
        assert!(c.inside3 >= 0.99, "{}: {} inside 3σ", c.label, c.inside3);
        let limit = chi2::quantile(0.999, 3);
        assert!(c.nees0.iter().all(|n| *n < limit), "{}: first NEES {:?} ≥ {limit}", c.label, c.nees0);
    }
    let n = cases.len();
    let upper = chi2::quantile(0.99, 3 * n) / n as f64;
    for b in 0..3 {
        let mean = cases.iter().map(|c| c.nees0[b]).sum::<f64>() / n as f64;
        println!("mean first-epoch NEES block {b}: {mean:.2} (99 % upper bound {upper:.2})");
        assert!(mean < upper, "block {b}: mean first NEES {mean} ≥ {upper}");
    }
}

/// [`case`] for every `(grade, v0_mps, stop_and_go, seed)`, each in its own thread (the drives
/// are independent); the cases in the given order (a panic in a thread fails the test).
fn cases_in_parallel(specs: &[(ImuGrade, f64, bool, u64)]) -> Vec<Case> {
    std::thread::scope(|s| {
        let handles: Vec<_> =
            specs.iter().map(|&(g, v0, sg, seed)| s.spawn(move || case(g, v0, sg, seed))).collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))).collect()
    })
}

#[test]
fn auto_alignment_matches_truth_initialisation_on_every_grade_and_start_speed() {
    let mut specs = Vec::new();
    for (g, grade) in [ImuGrade::Mems, ImuGrade::Icm20602, ImuGrade::Tactical].into_iter().enumerate() {
        for (s, v0) in [0.0, 5.0, 15.0, 30.0].into_iter().enumerate() {
            specs.push((grade, v0, false, 500 + 10 * g as u64 + s as u64));
        }
    }
    let cases = cases_in_parallel(&specs);
    assert_eq!(cases.len(), 12);
    check(&cases);
}

#[test]
fn auto_alignment_waits_for_steady_motion_after_a_stop() {
    let cases = cases_in_parallel(&[(ImuGrade::Mems, 5.0, true, 777), (ImuGrade::Icm20602, 5.0, true, 777)]);
    check(&cases);
}

/// The bundled Kingston `constraints.yaml` with `initial.mode: auto` (the drive starts at rest:
/// static coarse alignment) and no detector preset (the self-configuring detector), full GNSS
/// and with 60 s outages every 300 s from 300 s: (horizontal RMSE, mean and max per-outage
/// drift).
/// Run once and shared by the two Kingston tests.
fn kingston_auto_without_preset() -> Option<(f64, f64, f64)> {
    static FIGURES: std::sync::OnceLock<Option<(f64, f64, f64)>> = std::sync::OnceLock::new();
    *FIGURES.get_or_init(kingston_auto_without_preset_run)
}

fn kingston_auto_without_preset_run() -> Option<(f64, f64, f64)> {
    use navfuse::scenarios::outages::OutageSchedule;
    data_location::drive_for_test("kingston2008-navinst")?;
    let path = Path::new("scenarios/kingston/constraints.yaml");
    let text = std::fs::read_to_string(path).unwrap().replace("mode: coarse_alignment", "mode: auto");
    assert!(text.contains("mode: auto") && !text.lines().any(|l| l.trim_start().starts_with("preset:")));
    let loaded = scenarios::parse_scenario(path, &text).unwrap();
    let out = tempfile::tempdir().unwrap();
    let go = |outages: Option<OutageSchedule>| {
        let o = RunOptions { out_dir: Some(out.path().to_path_buf()), progress: None, gnss_outages: outages };
        scenarios::run(&loaded, o).unwrap()
    };
    let full = go(None);
    assert_eq!(full.initialisation.mode, "auto: coarse_alignment");
    let h = full.navfuse.as_ref().unwrap().horizontal_rmse_m;
    let o = go(Some(OutageSchedule::periodic(300.0, 300.0, 60.0)));
    let d = o.outages.as_ref().unwrap().max_horizontal_m.unwrap();
    println!(
        "Kingston constraints, auto, no preset: horizontal RMSE {h:.3} m, outage drift mean {:.3} m max {:.3} m",
        d.mean, d.max
    );
    Some((h, d.mean, d.max))
}

/// Issue 13 acceptance on Kingston: horizontal RMSE ≤ 1.34 m and mean per-outage drift
/// ≤ 3.3 m (measured 1.167 m and 2.614 m).
#[test]
fn kingston_constraints_with_auto_alignment() {
    let Some((h, mean, _)) = kingston_auto_without_preset() else { return };
    assert!(h <= 1.34, "horizontal RMSE {h}");
    assert!(mean <= 3.3, "mean per-outage drift {mean}");
}

/// Issue 13 acceptance on Kingston, the largest per-outage drift ≤ 5.6 m: measured 4.856 m
/// (stop 24). It was missed at 5.687 m until the scenario said what it does not know. The worst
/// outage (from 152743 s) ends in a braking to a creep (152786–152794 s), then a 73° left turn
/// from rest at ≈ 20°/s. Both steps came from constraints applied as exact:
/// - the OBD-II speed, whose 1 Hz samples lead the reference by ≈ 0.5 s there, read 0.8–1.1 m/s
///   low while braking at ≈ 1.5 m/s² and 0.5 m/s high while accelerating, and 55 s into the
///   outage the position–velocity correlation turned each such innovation into metres of
///   along-track correction (−5.7 m at the stop);
/// - the NHC at an assumed zero lever arm to the rear axle, which is not given for this car:
///   ω × l of an unknown l is lateral velocity in a turn (0.35 m/s per metre at 20°/s), and the
///   turn added a 4.4 m cross-track step.
///
/// The scenario now gives each its honest σ: `odometer.time_tag_std_s: 0.3` (a sample somewhere
/// in its 1 s interval, 1/√12) and `nhc.lever_arm_std_m: [1.0, 0.3, 0.3]` (placement unknown
/// within a metre along the car); each enters R (odometer and NHC module docs). Measured with
/// this scenario, coarse or auto alike: RMSE 1.167 m, drift mean 2.61 m, max 4.86 m. Either σ
/// alone makes this outage worse (7.32 m with the time-tag σ alone, 7.68 m with the lever-arm σ
/// alone: each error had partly cancelled the other), both together lower every schedule tried
/// (CHANGELOG, stop 24). The speed-latency state (stop 23) stays off: the logger's clock drifts
/// (−0.46 s at 300 s to +0.04 s at the end) and with it this outage reached 7.09 m.
#[test]
fn kingston_constraints_with_auto_alignment_largest_outage_drift() {
    let Some((_, _, max)) = kingston_auto_without_preset() else { return };
    assert!(max <= 5.6, "largest per-outage drift {max}");
}

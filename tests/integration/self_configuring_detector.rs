//! Acceptance of issue 13 item 1 on the project's simulator: the self-configuring static
//! detector, with no preset and no threshold given, on stop-and-go drives
//! (`simulate::stops_drive::stop_and_go_drive`: a 60 s static start, eight stops after braking of
//! 1–5 m/s², 12–40 s at rest, starts of 0.6–1.5 m/s², vibration while driving and at rest; ≈ 870
//! s) for the MEMS (100 Hz), ICM-20602 (200 Hz) and tactical (100 Hz) grades, each grade in its
//! own thread.
//!
//! - Stop decisions against the truth (speed < 0.05 m/s, 10 Hz): precision ≥ 0.99, recall
//!   ≥ 0.95; no static decision while the true speed is above 0.3 m/s; every static decision
//!   ends within 0.3 s of the start of the acceleration that ends a stop.
//! - With 60 s GNSS outages every 180 s, the mean per-outage maximum horizontal drift with
//!   ZUPT + ZARU (driven by the detector, through the run pipeline and its static gate) is not
//!   worse than without them, on the same stops with a 10 s turn and a 10 s cruise between them
//!   (≈ 550 s, three outages; the two runs of a grade in parallel).

use nalgebra::Vector3;
use navfuse::ins::kinematics::{exact_increment, Trajectory};
use navfuse::ins::process::ImuNoise;
use navfuse::ins::static_detector::precision_recall;
use navfuse::ins::static_detector::self_configuring::{SelfConfiguringDetector, SelfConfiguringOptions};
use navfuse::ins::Geodetic;
use navfuse::scenarios::outages::OutageSchedule;
use navfuse::scenarios::{self, RunOptions};
use navfuse::simulator::imu_model::{ImuErrorModel, ImuGrade};
use navfuse::simulator::stops_drive::{
    motion_starts_s, stop_and_go_drive, stop_and_go_drive_with_legs, StopAndGoLegs,
};
use navfuse::simulator::{simulate, SimulationConfig};

const GRADES: [(ImuGrade, f64); 3] =
    [(ImuGrade::Mems, 100.0), (ImuGrade::Icm20602, 200.0), (ImuGrade::Tactical, 100.0)];

/// The drive of the outage test for one grade: every stop of the stop-and-go drive, shorter
/// legs between them (the long cruises add run time, not events). The detector test keeps the
/// full drive: on this one the ICM-20602's ZUPT ends 0.320 s after a start (0.293 s on the full
/// drive), the 0.3 s bound has little margin.
fn short_drive(grade: ImuGrade, rate_hz: f64) -> SimulationConfig {
    stop_and_go_drive_with_legs(grade, rate_hz, 13, StopAndGoLegs { turn_s: 10.0, cruise_s: 10.0 })
}

/// `f` for every grade of [`GRADES`], each in its own thread; the results in the order of
/// [`GRADES`] (a panic in a thread fails the test with its message).
fn per_grade<T: Send>(f: impl Fn(ImuGrade, f64) -> T + Sync) -> Vec<T> {
    std::thread::scope(|s| {
        let f = &f;
        let handles: Vec<_> = GRADES.iter().map(|&(g, r)| s.spawn(move || f(g, r))).collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))).collect()
    })
}

/// The noise model the scenario written by the simulator gives the filter (its `imu_model`).
fn noise_of(cfg: &SimulationConfig) -> ImuNoise {
    let p = cfg.imu.error_params().unwrap();
    let deg = navfuse::ins::units::DEG;
    let v = |a: [f64; 3], k: f64| Vector3::from(a) * k;
    let tau = p.corr_time_h * 3600.0;
    ImuNoise {
        arw_rad_per_sqrt_s: v(p.arw_deg_per_sqrt_h, deg / 60.0),
        vrw_mps_per_sqrt_s: v(p.vrw_m_per_s_per_sqrt_h, 1.0 / 60.0),
        gyro_bias_std_radps: v(p.gyro_bias_std_deg_per_h, deg / 3600.0),
        accel_bias_std_mps2: v(p.accel_bias_std_mgal, 1e-5),
        gyro_scale_std: v(p.gyro_scale_std_ppm, 1e-6),
        accel_scale_std: v(p.accel_scale_std_ppm, 1e-6),
        gyro_bias_corr_time_s: tau,
        accel_bias_corr_time_s: tau,
        gyro_scale_corr_time_s: tau,
        accel_scale_corr_time_s: tau,
    }
}

fn gravity_at(p: &Geodetic) -> f64 {
    navfuse::ins::earth::gravity(p.lat_rad, p.h_m)
}

#[test]
fn self_configuring_detector_on_stop_and_go_drives() {
    per_grade(|grade, rate| {
        let cfg = stop_and_go_drive(grade, rate, 13);
        let traj = cfg.build_trajectory().unwrap();
        let params = cfg.imu.error_params().unwrap();
        let mut model = ImuErrorModel::new(&params, cfg.seed);
        let mut det =
            SelfConfiguringDetector::new(&noise_of(&cfg), SelfConfiguringOptions::default()).unwrap();
        let g = gravity_at(&traj.pva(0.0).pos);
        let dt = 1.0 / rate;
        let n = (traj.duration_s() * rate).floor() as u64;
        let mut decisions = Vec::with_capacity(n as usize);
        let mut max_static_speed: f64 = 0.0;
        for k in 1..=n {
            let (ta, tb) = ((k - 1) as f64 * dt, k as f64 * dt);
            let mut inc = exact_increment(&traj, ta, tb, 1);
            inc.t_s = tb;
            let d = det.push(&model.apply(&inc), g);
            if std::env::var("DETECTOR_DEBUG").is_ok() && traj.pva(tb).vel_n.norm() < 0.01 && k % 10 == 0 {
                if let (Some(st), Some(th)) = (det.last_statistics(), det.thresholds()) {
                    let f = [
                        ((st.accel_norm_error_mps2 - th.accel_norm_centre_mps2).abs()
                            > th.accel_norm_tol_mps2),
                        st.gyro_norm_mean_radps > th.gyro_norm_max_radps,
                        st.accel_std_max_mps2 > th.accel_std_max_mps2,
                        st.accel_cov_spread_mps2_sq > th.accel_cov_max_mps2_sq,
                        !d,
                    ];
                    if !d {
                        eprintln!("t {tb:.1} fails {f:?} st {st:?}");
                    }
                }
            }
            if d {
                max_static_speed = max_static_speed.max(traj.pva(tb).vel_n.norm());
            }
            decisions.push((tb, d));
        }
        let truth: Vec<(f64, bool)> = (0..=(traj.duration_s() * 10.0) as u64)
            .map(|j| {
                let t = j as f64 / 10.0;
                (t, traj.pva(t).vel_n.norm() < 0.05)
            })
            .collect();
        let (p, r) = precision_recall(&decisions, &truth);
        // Delay from each start of motion to the end of the static decision.
        let mut worst_delay: f64 = 0.0;
        for t0 in motion_starts_s(&cfg.trajectory.segments) {
            let i = decisions.partition_point(|x| x.0 < t0);
            let end = decisions[i..].iter().find(|x| !x.1).map_or(f64::INFINITY, |x| x.0);
            worst_delay = worst_delay.max(end - t0);
            if std::env::var("DETECTOR_DEBUG").is_ok() {
                eprintln!("{grade:?}: start at {t0:.2} s, ZUPT ends after {:.3} s", end - t0);
            }
        }
        let th = det.thresholds().unwrap();
        eprintln!(
            "{grade:?} {rate} Hz: precision {p:.4} recall {r:.4}; highest true speed while static {max_static_speed:.3} m/s; \
             ZUPT ends ≤ {worst_delay:.3} s after a start; thresholds {th:?}"
        );
        assert!(p >= 0.99, "{grade:?}: precision {p}");
        assert!(r >= 0.95, "{grade:?}: recall {r}");
        assert!(max_static_speed <= 0.3, "{grade:?}: static at {max_static_speed} m/s");
        assert!(worst_delay <= 0.3, "{grade:?}: ZUPT still on {worst_delay} s after a start");
    });
}

/// Runs the simulator's scenario with the given measurements appended after `gnss_position`
/// and 60 s outages every 180 s; returns the mean per-outage maximum horizontal drift.
fn outage_drift(base: &str, path: &std::path::Path, extra: &str) -> (f64, Vec<String>) {
    let mut text = String::new();
    for line in base.lines() {
        text.push_str(line);
        text.push('\n');
        if line.trim_start().starts_with("- gnss_position:") {
            text.push_str(extra);
        }
    }
    let mut loaded = scenarios::parse_scenario(path, &text).unwrap();
    loaded.scenario.output.dir = None;
    let opts = RunOptions {
        gnss_outages: Some(OutageSchedule {
            start_s: Some(100.0),
            period_s: Some(180.0),
            duration_s: Some(60.0),
            list: None,
        }),
        ..RunOptions::default()
    };
    let s = scenarios::run(&loaded, opts).unwrap();
    let o = s.outages.unwrap();
    (o.max_horizontal_m.unwrap().mean, s.warnings)
}

#[test]
fn zupt_from_the_self_configuring_detector_never_worsens_outage_drift() {
    per_grade(|grade, rate| {
        let cfg = short_drive(grade, rate);
        let dir = tempfile::tempdir().unwrap();
        let sim = simulate(&cfg, dir.path()).unwrap();
        let base = std::fs::read_to_string(&sim.scenario_path).unwrap();
        // The two runs in parallel.
        let ((free, _), (zupt, warnings)) = std::thread::scope(|s| {
            let free = s.spawn(|| outage_drift(&base, &sim.scenario_path, ""));
            let zupt = outage_drift(
                &base,
                &sim.scenario_path,
                "  - zupt: { std_mps: 0.02 }\n  - zaru: { std_deg_per_s: 0.1 }\n",
            );
            (free.join().unwrap_or_else(|e| std::panic::resume_unwind(e)), zupt)
        });
        eprintln!("{grade:?}: mean per-outage drift {free:.3} m unconstrained, {zupt:.3} m with ZUPT + ZARU; {warnings:?}");
        assert!(zupt <= free, "{grade:?}: {zupt} m with ZUPT/ZARU > {free} m without");
    });
}

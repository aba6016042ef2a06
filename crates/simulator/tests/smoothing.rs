//! The RTS smoother end to end on the project's simulator: the built-in ICM-20602 drive, cut
//! to its first 600 s and resampled at 25 Hz (a short test; the full 1800 s / 200 Hz figures
//! are in the smoother's report), GNSS position only, 60 s outages every 180 s. Asserts the
//! issue's acceptance on it (smoothed mean per-outage drift ≤ 35 % of the forward one, ≥ 99 %
//! of epochs inside the smoothed 3σ on every position and velocity axis, smoothed RMSE below
//! the forward one) and that smoothing leaves the forward outputs byte-identical.

use scenarios::outages::OutageSchedule;
use scenarios::{load_scenario, RunOptions};
use simulator::{simulate, SimulationConfig};

#[test]
fn smoothed_outage_drift_and_consistency_on_the_simulator() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = SimulationConfig::icm20602_drive_1800s();
    cfg.imu.rate_hz = 25.0;
    let out = simulate(&cfg, &dir.path().join("sim")).unwrap();
    let mut loaded = load_scenario(&out.scenario_path).unwrap();
    loaded.scenario.time.end_s = Some(cfg.start_sow_s + 600.0);
    let outages = || Some(OutageSchedule::periodic(120.0, 180.0, 60.0));
    let forward_dir = dir.path().join("forward");
    let forward = scenarios::run(
        &loaded,
        RunOptions { out_dir: Some(forward_dir.clone()), gnss_outages: outages(), ..Default::default() },
    )
    .unwrap();
    assert!(forward.smoothed.is_none());
    let text = std::fs::read_to_string(forward_dir.join("summary.json")).unwrap();
    assert!(!text.contains("\"smoothed\""), "no smoothed key without smoothing");
    assert!(!forward_dir.join("solution_smoothed.nav").exists());

    loaded.scenario.smoother = Some(scenarios::schema::SmootherConfig {
        method: scenarios::schema::SmootherMethod::Rts,
        disagreement_sigma: None,
    });
    let smoothed_dir = dir.path().join("smoothed");
    let s = scenarios::run(
        &loaded,
        RunOptions { out_dir: Some(smoothed_dir.clone()), gnss_outages: outages(), ..Default::default() },
    )
    .unwrap();
    // The forward outputs are those of the run without smoothing.
    for f in ["solution.nav", "solution_std.txt"] {
        assert_eq!(
            std::fs::read(forward_dir.join(f)).unwrap(),
            std::fs::read(smoothed_dir.join(f)).unwrap(),
            "{f} changed by smoothing"
        );
    }
    let lines = |f: &str| std::fs::read_to_string(smoothed_dir.join(f)).unwrap().lines().count();
    assert_eq!(lines("solution_smoothed.nav"), lines("solution.nav"));
    assert_eq!(lines("solution_smoothed_std.txt"), lines("solution_std.txt"));

    let sm = s.smoothed.as_ref().unwrap();
    assert_eq!(sm.smoother.disagreement_fallbacks + sm.smoother.covariance_fallbacks, 0);
    let drift_f = s.outages.as_ref().unwrap().max_horizontal_m.unwrap().mean;
    let drift_s = sm.outages.as_ref().unwrap().max_horizontal_m.unwrap().mean;
    let (rmse_f, rmse_s) =
        (s.navfuse.as_ref().unwrap().horizontal_rmse_m, sm.navfuse.as_ref().unwrap().horizontal_rmse_m);
    println!("mean per-outage drift: forward {drift_f:.3} m, smoothed {drift_s:.3} m; hor. RMSE {rmse_f:.3} → {rmse_s:.3} m");
    assert!(drift_s <= 0.35 * drift_f, "smoothed drift {drift_s:.3} m vs forward {drift_f:.3} m");
    assert!(rmse_s < rmse_f);
    let w = sm.navfuse.as_ref().unwrap().within_3sigma_pct.as_ref().unwrap();
    for (what, ned) in [("pos", w.pos.unwrap()), ("vel", w.vel.unwrap())] {
        for (axis, v) in [("n", ned.n), ("e", ned.e), ("d", ned.d)] {
            println!("{what} {axis}: {v:.2} % inside the smoothed 3σ");
            assert!(v >= 99.0, "{what} {axis}: {v:.2} % inside 3σ");
        }
    }
}

/// The two-filter smoother (`method: two_filter`: a backward filter in reverse time combined
/// with the forward one) on the same drive: the acceptance (smoothed mean per-outage
/// drift ≤ 35 % of the forward one, ≥ 99 % of epochs inside the smoothed 3σ on every position
/// and velocity axis), its full-rate outputs beside the forward ones, no fallback.
#[test]
fn two_filter_outage_drift_and_consistency_on_the_simulator() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = SimulationConfig::icm20602_drive_1800s();
    cfg.imu.rate_hz = 25.0;
    let out = simulate(&cfg, &dir.path().join("sim")).unwrap();
    let mut loaded = load_scenario(&out.scenario_path).unwrap();
    loaded.scenario.time.end_s = Some(cfg.start_sow_s + 600.0);
    loaded.scenario.smoother = Some(scenarios::schema::SmootherConfig {
        method: scenarios::schema::SmootherMethod::TwoFilter,
        disagreement_sigma: None,
    });
    let smoothed_dir = dir.path().join("two_filter");
    let s = scenarios::run(
        &loaded,
        RunOptions {
            out_dir: Some(smoothed_dir.clone()),
            gnss_outages: Some(OutageSchedule::periodic(120.0, 180.0, 60.0)),
            ..Default::default()
        },
    )
    .unwrap();
    let lines = |f: &str| std::fs::read_to_string(smoothed_dir.join(f)).unwrap().lines().count();
    assert_eq!(lines("solution_smoothed.nav"), lines("solution.nav"));
    assert_eq!(lines("solution_smoothed_std.txt"), lines("solution_std.txt"));
    let sm = s.smoothed.as_ref().unwrap();
    let r = &sm.smoother;
    println!(
        "two_filter: {} epochs, fallbacks {} disagreement, {} covariance, {} gain ({} unmatched)",
        r.epochs, r.disagreement_fallbacks, r.covariance_fallbacks, r.gain_fallbacks, r.unmatched_epochs
    );
    assert_eq!(r.method, "two_filter");
    assert!(sm.trusted, "{:?}", sm.cause);
    assert!(r.unmatched_epochs <= r.epochs / 1000, "{} of {} epochs unmatched", r.unmatched_epochs, r.epochs);
    let drift_f = s.outages.as_ref().unwrap().max_horizontal_m.unwrap().mean;
    let drift_s = sm.outages.as_ref().unwrap().max_horizontal_m.unwrap().mean;
    let (rmse_f, rmse_s) =
        (s.navfuse.as_ref().unwrap().horizontal_rmse_m, sm.navfuse.as_ref().unwrap().horizontal_rmse_m);
    println!("two_filter mean per-outage drift: forward {drift_f:.3} m, smoothed {drift_s:.3} m; hor. RMSE {rmse_f:.3} → {rmse_s:.3} m");
    assert!(drift_s <= 0.35 * drift_f, "smoothed drift {drift_s:.3} m vs forward {drift_f:.3} m");
    assert!(rmse_s < rmse_f);
    let w = sm.navfuse.as_ref().unwrap().within_3sigma_pct.as_ref().unwrap();
    for (what, ned) in [("pos", w.pos.unwrap()), ("vel", w.vel.unwrap())] {
        for (axis, v) in [("n", ned.n), ("e", ned.e), ("d", ned.d)] {
            println!("two_filter {what} {axis}: {v:.2} % inside the smoothed 3σ");
            assert!(v >= 99.0, "{what} {axis}: {v:.2} % inside 3σ");
        }
    }
}

/// Kingston's measurements (`scenarios/kingston/constraints.yaml` less the GNSS velocity,
/// which the simulator does not write, and the height hold, which full GNSS never uses).
const KINGSTON_MEASUREMENTS: &str = "  - gnss_position: { lever_arm_m: [0.0, 0.0, 0.0] }
  - nhc:
      std_mps: [0.1, 0.3]
      estimate_mount: true
      mount_std_deg: 2.0
      lever_arm_std_m: [1.0, 0.3, 0.3]
      interval_s: 0.1
      min_speed_mps: 0.5
  - zupt:
      std_mps: 0.02
  - zaru:
      std_deg_per_s: 0.03
  - odometer:
      std_mps: 0.2
      time_tag_std_s: 0.3
      estimate_scale: true
      gate_probability: 0.9999
";

/// Issue 16's full-GNSS figure on Kingston (smoothed horizontal RMSE above the forward one,
/// scored against the vehicle's real-time INSPVA) taken apart on a Kingston-like drive
/// (tactical IMU at 10 Hz, 1 Hz GNSS with 3/2/6 m white noise, a 1 Hz odometer, ≈ 600 s with
/// turns and stops) run with Kingston's measurements and full GNSS:
/// - against the truth both smoothers are well below the forward filter;
/// - against a *causal* reference — the forward solution of a GNSS-only run on the same
///   fixes, as the real-time INSPVA is a forward filter of the same receiver — the forward
///   solution scores better than the smoothed one: the reference shares the forward filter's
///   errors (both are driven by the fixes before t), not the smoothed one's.
#[test]
fn full_gnss_smoothed_beats_forward_against_truth_but_not_against_a_causal_reference() {
    use scenarios::schema::{SmootherConfig, SmootherMethod};
    use simulator::simulate::imu_model::ImuGrade;
    use simulator::simulate::test_drives::TestDrive;
    use simulator::simulate::trajectory::Segment::*;
    let stop = |d: f64| Stop { duration_s: d, brake_s: Some(6.0) };
    let segments = vec![
        Static { duration_s: 30.0 },
        Accelerate { duration_s: 12.0, accel_mps2: 1.0 },
        Cruise { duration_s: 60.0 },
        Turn { duration_s: 30.0, yaw_rate_deg_per_s: 3.0 },
        Cruise { duration_s: 90.0 },
        stop(40.0),
        Accelerate { duration_s: 10.0, accel_mps2: 1.0 },
        Turn { duration_s: 45.0, yaw_rate_deg_per_s: -2.0 },
        Cruise { duration_s: 120.0 },
        Turn { duration_s: 20.0, yaw_rate_deg_per_s: 4.5 },
        Cruise { duration_s: 100.0 },
        stop(30.0),
    ];
    let mut cfg = TestDrive::new("kingston-like", 7, segments)
        .imu(ImuGrade::Tactical, 10.0)
        .lever_arm_m([0.0; 3])
        .odometer(1.0, 0.1)
        .build();
    if let Some(g) = cfg.gnss.as_mut() {
        g.pos_std_ned_m = [3.0, 2.0, 6.0];
    }
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(&cfg, &dir.path().join("sim")).unwrap();
    let text = std::fs::read_to_string(&sim.scenario_path).unwrap();
    let gnss_line = "  - gnss_position: { lever_arm_m: [0.0, 0.0, 0.0] }\n";
    let truth_line = "reference: { format: kfgins_nav, path: truth.nav }";
    assert!(text.contains(gnss_line) && text.contains(truth_line), "{text}");
    let scenario = |name: &str, body: String| {
        let path = sim.scenario_path.with_file_name(format!("{name}.yaml"));
        std::fs::write(&path, body).unwrap();
        load_scenario(&path).unwrap()
    };
    let hor = |m: &Option<scenarios::evaluation::Metrics>| m.as_ref().unwrap().horizontal_rmse_m;
    let run = |mut l: scenarios::LoadedScenario, method: Option<SmootherMethod>, out: &str| {
        l.scenario.smoother = method.map(|method| SmootherConfig { method, disagreement_sigma: None });
        let out_dir = Some(dir.path().join(out));
        scenarios::run(&l, RunOptions { out_dir, ..Default::default() }).unwrap()
    };
    // The causal reference: the forward solution of GNSS position alone.
    let gnss_only = run(scenario("gnss-only", text.clone()), None, "gnss-only");
    let constrained = text.replace(gnss_line, KINGSTON_MEASUREMENTS);
    for method in [SmootherMethod::Rts, SmootherMethod::TwoFilter] {
        let s = run(scenario("constrained", constrained.clone()), Some(method), "constrained");
        let sm = s.smoothed.as_ref().unwrap();
        let (f, m) = (hor(&s.navfuse), hor(&sm.navfuse));
        println!(
            "{method:?} against the truth: forward {f:.3} m, smoothed {m:.3} m (GNSS-only forward {:.3} m)",
            hor(&gnss_only.navfuse)
        );
        assert!(sm.trusted, "{:?}", sm.cause);
        assert!(m < 0.7 * f, "{method:?}: smoothed {m:.3} m against forward {f:.3} m");
    }
    let causal = constrained.replace(
        truth_line,
        &format!(
            "reference: {{ format: kfgins_nav, path: {:?} }}",
            dir.path().join("gnss-only/solution.nav")
        ),
    );
    let s = run(scenario("causal-reference", causal), Some(SmootherMethod::Rts), "causal-reference");
    let (f, m) = (hor(&s.navfuse), hor(&s.smoothed.as_ref().unwrap().navfuse));
    println!("against the causal reference: forward {f:.3} m, smoothed {m:.3} m");
    assert!(f < m, "forward {f:.3} m, smoothed {m:.3} m against the causal reference");
}

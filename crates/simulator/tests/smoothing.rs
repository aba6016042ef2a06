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

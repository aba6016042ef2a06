//! IMU gaps (issue 12, point 1): samples deleted from copies of the Kingston drive (1 s, 5 s
//! and 30 s, static and moving) with `default.yaml` and `constraints.yaml`, and a 5 s gap in a
//! simulated KF-GINS increment file, and a 30 s dropout in a turn of a simulated drive. A gap is
//! bridged on the interpolated rates with the process noise of its real length; a dropout
//! (> `time.max_imu_gap_s`) coasts on the motion predicted from the last second, with the
//! covariance inflated for the unmeasured motion, and re-anchors position, velocity and heading
//! on the GNSS when the heading is no longer trusted.

use crate::fault_injection;

use fault_injection::{clean, map_lines, run_on_copy, FaultRun, T0_S};
use navfuse::scenarios::{self, imu_gaps::GapAction, RunOptions};

/// Deletes the IMU samples in (t0, t0 + length].
fn gap_at(t0: f64, length: f64) -> impl Fn(&str, String) -> String {
    move |f, text| {
        if f != "imu_10hz.txt" {
            return text;
        }
        map_lines(&text, |t, l| (!(t > t0 + 1e-6 && t <= t0 + length + 1e-6)).then(|| l.to_string()))
    }
}

/// Places in the drive (s after its start) and whether the vehicle moves there.
const PLACES: [(f64, bool); 4] = [(400.0, false), (800.0, true), (1500.0, true), (2900.0, true)];

/// Gaps of each length in `lengths` at each place in `places`.
fn check(scenario: &str, places: &[(f64, bool)], lengths: &[f64]) {
    let dir = tempfile::tempdir().unwrap();
    let Some(base) = run_on_copy(dir.path(), scenario, &clean, "") else { return };
    assert!(base.summary.imu_gaps.is_empty(), "{:?}", base.summary.imu_gaps);
    let base_rmse = base.rmse(|_| true);
    for &(offset, moving) in places {
        let t_gap = T0_S + offset;
        assert_eq!(base.speed_at(t_gap) > 1.0, moving, "speed at {offset} s: {}", base.speed_at(t_gap));
        for &length in lengths {
            let dir = tempfile::tempdir().unwrap();
            let run: FaultRun = run_on_copy(dir.path(), scenario, &gap_at(t_gap, length), "").unwrap();
            let gaps = &run.summary.imu_gaps;
            assert_eq!(gaps.len(), 1, "{gaps:?}");
            let g = &gaps[0];
            assert!((g.start_s - t_gap).abs() < 1e-3 && (g.length_s - length).abs() < 1e-3, "{g:?}");
            // 0.5 s by default: all of these are dropouts. Re-anchored on the GNSS when the
            // heading σ passed 5° at a fix (5 deg/s of unmeasured yaw rate; the NHC and the
            // fixes inside the gap may keep it below): always after 30 s.
            assert!(matches!(g.action, GapAction::Dropout | GapAction::Reanchored), "{g:?}");
            if let Some(r) = &g.reanchor {
                assert_eq!(g.action, GapAction::Reanchored, "{g:?}");
                assert!(r.t_s >= t_gap && r.t_s <= t_gap + length + 2.0, "{r:?}");
            }
            if length >= 30.0 {
                assert_eq!(g.action, GapAction::Reanchored, "{g:?}");
                let r = g.reanchor.as_ref().unwrap();
                if moving {
                    assert!(r.heading_at_s.is_some() && r.heading_std_deg.unwrap() < 3.0, "{r:?}");
                }
            }
            let re = g.reanchored_at_s.unwrap_or(f64::INFINITY);
            assert!(re <= t_gap + 1.5, "{g:?}");
            assert!(
                run.summary.warnings.iter().any(|w| w.contains("IMU dropout at t=")),
                "{:?}",
                run.summary.warnings
            );
            let rmse = run.rmse(|_| true);
            let (max, t_max) = run.max(|_| true);
            eprintln!(
                "{scenario} gap {length} s at +{offset} s ({}): RMSE {rmse:.3} m (clean {base_rmse:.3}), max {max:.2} m at +{:.0} s; {:?}",
                if moving { "moving" } else { "static" },
                t_max - T0_S,
                g.action
            );
            if length < 30.0 {
                assert!(
                    rmse <= 1.3 * base_rmse,
                    "gap {length} s at +{offset} s: RMSE {rmse} vs clean {base_rmse}"
                );
            } else {
                let outside = |t: f64| t < t_gap - 60.0 || t > t_gap + length + 60.0;
                let (r, b) = (run.rmse(outside), base.rmse(outside));
                assert!(r <= 1.3 * b, "gap 30 s at +{offset} s: RMSE outside ±60 s {r} vs clean {b}");
            }
        }
    }
}

#[test]
fn kingston_default_survives_imu_gaps() {
    check("scenarios/kingston/default.yaml", &PLACES, &[1.0, 5.0, 30.0]);
}

#[test]
fn kingston_constraints_survives_imu_gaps() {
    check("scenarios/kingston/constraints.yaml", &PLACES, &[1.0, 5.0, 30.0]);
}

#[test]
fn the_issue_repro_lines_8001_to_8010_deleted() {
    // Issue 12: deleting lines 8001–8010 of imu_10hz.txt (a 1.1 s gap) gave 165 km.
    let dir = tempfile::tempdir().unwrap();
    let Some(base) = run_on_copy(dir.path(), "scenarios/kingston/default.yaml", &clean, "") else { return };
    let cut = |f: &str, text: String| -> String {
        if f != "imu_10hz.txt" {
            return text;
        }
        text.lines()
            .enumerate()
            .filter(|(i, _)| !(8000..8010).contains(i))
            .map(|(_, l)| format!("{l}\n"))
            .collect()
    };
    let dir = tempfile::tempdir().unwrap();
    let run = run_on_copy(dir.path(), "scenarios/kingston/default.yaml", &cut, "").unwrap();
    let (r, b) = (run.rmse(|_| true), base.rmse(|_| true));
    eprintln!("lines 8001–8010 deleted: RMSE {r:.3} m (clean {b:.3}); {:?}", run.summary.imu_gaps);
    assert!(r <= 1.3 * b, "{r} vs {b}");
    let gnss = &run.summary.measurements[0];
    assert!(gnss.rejected < 100, "{gnss:?}");
    // With a larger dropout threshold the same gap is bridged, and still fine.
    let dir = tempfile::tempdir().unwrap();
    let run =
        run_on_copy(dir.path(), "scenarios/kingston/default.yaml", &cut, "  max_imu_gap_s: 2.0").unwrap();
    assert_eq!(run.summary.imu_gaps.len(), 1);
    assert_eq!(run.summary.imu_gaps[0].action, GapAction::Bridged);
    assert!(run.summary.imu_gaps[0].added_vel_std_mps[0] > 0.5, "{:?}", run.summary.imu_gaps);
    let r = run.rmse(|_| true);
    assert!(r <= 1.3 * b, "bridged: {r} vs {b}");
}

#[test]
fn a_5s_gap_in_kfgins_increments_is_bridged() {
    use navfuse::simulator::{simulate, test_drives::builtin_cut};
    let dir = tempfile::tempdir().unwrap();
    let cfg = builtin_cut(9, &[]);
    let sim = simulate(&cfg, dir.path()).unwrap();
    let run = |gap: Option<(f64, f64)>| {
        if let Some((t0, len)) = gap {
            let text = std::fs::read_to_string(&sim.imu_path).unwrap();
            let cut =
                map_lines(&text, |t, l| (!(t > t0 + 1e-6 && t <= t0 + len + 1e-6)).then(|| l.to_string()));
            std::fs::write(&sim.imu_path, cut).unwrap();
        }
        let mut loaded = scenarios::load_scenario(&sim.scenario_path).unwrap();
        loaded.scenario.output.dir = None;
        scenarios::run(&loaded, RunOptions::default()).unwrap()
    };
    let base = run(None);
    // In the first cruise at 12 m/s (60 s static, 12 s accelerating).
    let t_gap = cfg.start_sow_s + 100.0;
    let cut = run(Some((t_gap, 5.0)));
    let (b, c) = (base.navfuse.unwrap(), cut.navfuse.unwrap());
    eprintln!(
        "KF-GINS increments, 5 s gap: hor {:.3} m (clean {:.3}), vert {:.3} m (clean {:.3}), max vert {:.2} m; {:?}",
        c.horizontal_rmse_m, b.horizontal_rmse_m, c.vertical_rmse_m, b.vertical_rmse_m, c.vertical_max_m, cut.imu_gaps
    );
    assert_eq!(cut.imu_gaps.len(), 1);
    assert!((cut.imu_gaps[0].length_s - 5.0).abs() < 1e-3, "{:?}", cut.imu_gaps);
    assert!(
        c.horizontal_rmse_m <= 1.3 * b.horizontal_rmse_m,
        "{} vs {}",
        c.horizontal_rmse_m,
        b.horizontal_rmse_m
    );
    assert!(c.vertical_rmse_m <= 1.3 * b.vertical_rmse_m, "{} vs {}", c.vertical_rmse_m, b.vertical_rmse_m);
    // Issue 12: 140 m of height error before.
    assert!(c.vertical_max_m < 5.0, "{}", c.vertical_max_m);
}

/// Horizontal errors of `solution.nav` in `out` against the simulator's `truth.nav`, at the
/// truth epochs.
fn sim_errors(out: &std::path::Path, truth: &std::path::Path) -> Vec<(f64, f64)> {
    use navfuse::ins::earth::ned_difference;
    let sol = scenarios::evaluation::read_nav_solution(&out.join("solution.nav")).unwrap();
    let truth = scenarios::evaluation::read_nav_solution(truth).unwrap();
    let mut e = Vec::new();
    for r in &truth {
        let i = sol.partition_point(|s| s.t_s < r.t_s - 1e-4);
        if let Some(s) = sol.get(i).filter(|s| (s.t_s - r.t_s).abs() < 1e-4) {
            let d = ned_difference(&r.pos, &s.pos);
            e.push((r.t_s, d.x.hypot(d.y)));
        }
    }
    e
}

fn rms(e: &[(f64, f64)], keep: impl Fn(f64) -> bool) -> f64 {
    let v: Vec<f64> = e.iter().filter(|x| keep(x.0)).map(|x| x.1 * x.1).collect();
    (v.iter().sum::<f64>() / v.len().max(1) as f64).sqrt()
}

/// A 30 s IMU dropout over the whole of a 90° turn of a simulated drive (200 Hz increments,
/// GNSS positions only, no GNSS velocity), with the GNSS also out over the dropout: the
/// heading turns by 90° unseen. The run re-anchors position and velocity (from two fixes) and
/// the heading (course over ground) after it, and the error outside the dropout ± 60 s stays
/// within 1.3× the clean run's; not Kingston-specific.
#[test]
fn a_30s_dropout_in_a_simulated_turn_is_reanchored() {
    use navfuse::simulator::{simulate, SimulationConfig};
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = SimulationConfig::icm20602_drive_1800s();
    cfg.trajectory.segments.truncate(9);
    let sim = simulate(&cfg, dir.path()).unwrap();
    // Static 60 s, 12 s accelerating, 60 s cruising, then the 30 s turn at 3 deg/s.
    let t_gap = cfg.start_sow_s + 132.0;
    let len = 30.0;
    let cut = |path: &std::path::Path, a: f64, b: f64| {
        let text = std::fs::read_to_string(path).unwrap();
        let out = map_lines(&text, |t, l| (!(t > a + 1e-6 && t <= b + 1e-6)).then(|| l.to_string()));
        std::fs::write(path, out).unwrap();
    };
    // `reanchor`: the `time.reanchor_after_dropout` key (the simulator writes `time: { … }`).
    let run = |name: &str, reanchor: bool| {
        let text = std::fs::read_to_string(&sim.scenario_path).unwrap();
        assert!(text.contains("time: {"), "{text}");
        let text = text.replacen("time: {", &format!("time: {{ reanchor_after_dropout: {reanchor},"), 1);
        let sc = dir.path().join(format!("{name}.yaml"));
        std::fs::write(&sc, text).unwrap();
        let mut loaded = scenarios::load_scenario(&sc).unwrap();
        loaded.scenario.output.dir = None;
        let out = dir.path().join(name);
        let summary =
            scenarios::run(&loaded, RunOptions { out_dir: Some(out.clone()), ..RunOptions::default() })
                .unwrap();
        (summary, sim_errors(&out, &sim.truth_path))
    };
    let (_, clean) = run("clean", true);
    cut(&sim.imu_path, t_gap, t_gap + len);
    cut(sim.gnss_path.as_ref().unwrap(), t_gap, t_gap + len);
    let (s, e) = run("dropout", true);
    let outside = |t: f64| t < t_gap - 60.0 || t > t_gap + len + 60.0;
    let (r, b) = (rms(&e, outside), rms(&clean, outside));
    let g = &s.imu_gaps;
    eprintln!("simulated 30 s dropout in a turn: RMSE outside ±60 s {r:.3} m (clean {b:.3}), overall {:.3} m (clean {:.3}); {g:?}", rms(&e, |_| true), rms(&clean, |_| true));
    assert_eq!(g.len(), 1, "{g:?}");
    assert_eq!(g[0].action, GapAction::Reanchored, "{g:?}");
    let re = g[0].reanchor.as_ref().unwrap();
    assert!(!re.velocity_from_fix && re.heading_at_s.is_some(), "{re:?}");
    // The turn is 90° and was not seen: the heading change applied is most of it.
    assert!(g[0].heading_reanchor_deg.unwrap().abs() > 20.0, "{g:?}");
    assert!(r <= 1.3 * b, "outside ±60 s: {r} vs clean {b}");
    assert!(s.integrity.trusted, "{:?}", s.integrity);
    // Without the re-anchoring the same run is worse (0.87 m against 0.32 m outside ±60 s: the
    // filter has to pull a 90° heading error in through its small-angle linearisation).
    let (s2, e2) = run("no-reanchor", false);
    eprintln!(
        "without re-anchoring: RMSE outside ±60 s {:.3} m, overall {:.3} m, trusted {}",
        rms(&e2, outside),
        rms(&e2, |_| true),
        s2.integrity.trusted
    );
    assert_eq!(s2.imu_gaps[0].action, GapAction::Dropout);
    assert!(rms(&e2, outside) > r, "{} vs {r}", rms(&e2, outside));
}

/// The same 30 s dropout in a turn, re-anchored, smoothed (issue 16): the smoother sees the
/// re-anchoring (`FilterObserver::on_reset`, a transition J that zeroes the reset components'
/// rows of Φ), so it does not carry the position, velocity and heading corrections back across
/// the reset with the cross-covariances the reset cleared. The smoothed solution stays
/// consistent (no fallback, trusted, ≥ 99 % of epochs inside its 3σ on every position axis)
/// and beats the forward one.
#[test]
fn a_smoothed_run_across_a_reanchored_dropout_stays_consistent() {
    use navfuse::simulator::{simulate, SimulationConfig};
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = SimulationConfig::icm20602_drive_1800s();
    cfg.trajectory.segments.truncate(9);
    cfg.imu.rate_hz = 50.0;
    let sim = simulate(&cfg, dir.path()).unwrap();
    let t_gap = cfg.start_sow_s + 132.0;
    for path in [sim.imu_path.clone(), sim.gnss_path.clone().unwrap()] {
        let text = std::fs::read_to_string(&path).unwrap();
        let out =
            map_lines(&text, |t, l| (!(t > t_gap + 1e-6 && t <= t_gap + 30.0 + 1e-6)).then(|| l.to_string()));
        std::fs::write(&path, out).unwrap();
    }
    let mut loaded = scenarios::load_scenario(&sim.scenario_path).unwrap();
    loaded.scenario.output.dir = None;
    loaded.scenario.time.reanchor_after_dropout = true;
    loaded.scenario.smoother = Some(scenarios::schema::SmootherConfig {
        method: scenarios::schema::SmootherMethod::Rts,
        disagreement_sigma: None,
    });
    let s = scenarios::run(&loaded, RunOptions::default()).unwrap();
    assert_eq!(s.imu_gaps.len(), 1, "{:?}", s.imu_gaps);
    assert_eq!(s.imu_gaps[0].action, GapAction::Reanchored, "{:?}", s.imu_gaps);
    let sm = s.smoothed.as_ref().unwrap();
    let r = &sm.smoother;
    let (f, m) = (s.navfuse.as_ref().unwrap(), sm.navfuse.as_ref().unwrap());
    let w = m.within_3sigma_pct.as_ref().unwrap().pos.unwrap();
    eprintln!(
        "smoothed across a re-anchored dropout: {} resets, fallbacks {}/{}/{} of {} epochs; hor. RMSE {:.3} → {:.3} m; inside 3σ pos {:.2}/{:.2}/{:.2} %",
        r.resets, r.disagreement_fallbacks, r.gain_fallbacks, r.covariance_fallbacks, r.epochs,
        f.horizontal_rmse_m, m.horizontal_rmse_m, w.n, w.e, w.d
    );
    assert!(r.resets >= 1, "{r:?}");
    assert_eq!(r.disagreement_fallbacks + r.gain_fallbacks + r.covariance_fallbacks, 0, "{r:?}");
    assert!(sm.trusted && s.integrity.trusted, "{:?} {:?}", sm.cause, s.integrity.cause);
    assert!(m.horizontal_rmse_m < f.horizontal_rmse_m);
    for v in [w.n, w.e, w.d] {
        assert!(v >= 99.0, "{v:.2} % inside the smoothed 3σ");
    }
}

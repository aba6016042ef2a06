//! The motion-constraint scenarios on the bundled drives, against the acceptance figures of the
//! constraints issue (KF-GINS on the same data, GNSS position only: 2.20 m horizontal RMSE on
//! Kingston with the reference's initial state; 7.34 m mean / 13.7 m max outage drift).

use navfuse::scenarios::outages::OutageSchedule;
use navfuse::scenarios::{self, RunOptions, RunSummary};
use std::path::Path;

fn run(path: &str, outages: Option<OutageSchedule>) -> RunSummary {
    let loaded = scenarios::load_scenario(Path::new(path)).unwrap();
    scenarios::run(&loaded, RunOptions { out_dir: None, progress: None, gnss_outages: outages }).unwrap()
}

#[test]
fn kingston_constraints_full_gnss_and_outages() {
    let Some(_) = data_location::drive_for_test("kingston2008-navinst") else { return };
    let full = run("scenarios/kingston/constraints.yaml", None);
    // No use of the reference: the state comes from the coarse alignment.
    assert_eq!(full.initialisation.mode, "coarse_alignment");
    assert_eq!(full.initialisation.heading_from, "gyrocompassing");
    let m = full.navfuse.as_ref().unwrap();
    eprintln!(
        "Kingston constraints: horizontal {:.3} m, vertical {:.3} m",
        m.horizontal_rmse_m, m.vertical_rmse_m
    );
    assert!(m.horizontal_rmse_m <= 1.6, "horizontal RMSE {}", m.horizontal_rmse_m);
    // The interpolated stretches of the GNSS (up to 79 m wrong) are gated out.
    assert!(m.horizontal_max_m < 10.0, "max horizontal error {}", m.horizontal_max_m);
    let gnss = full.measurements.iter().find(|s| s.name == "gnss_position").unwrap();
    assert!(gnss.rejected > 0);
    // The static detector: precision ≥ 95 % against the reference speed (< 0.05 m/s).
    let st = full.static_detection.as_ref().unwrap();
    eprintln!(
        "static detector: precision {:?}, recall {:?}",
        st.precision_vs_reference, st.recall_vs_reference
    );
    assert!(st.precision_vs_reference.unwrap() >= 0.95);
    assert!(st.recall_vs_reference.unwrap() >= 0.5);

    let out = run("scenarios/kingston/constraints.yaml", Some(OutageSchedule::periodic(300.0, 300.0, 60.0)));
    let o = out.outages.as_ref().unwrap();
    let h = o.max_horizontal_m.unwrap();
    eprintln!(
        "Kingston outages: {} outages, max drift mean {:.3} m, max {:.3} m",
        o.outages.len(),
        h.mean,
        h.max
    );
    assert_eq!(o.outages.len(), 11);
    // Issue 13: with the self-configuring detector (no preset) no worse than the figures with
    // the `kingston_tactical` preset (1.336 m, 3.120 m, 5.565 m): ≤ 1.34 m RMSE and ≤ 3.3/5.6 m
    // mean/max drift; measured 1.167 m, 2.613 m, 4.856 m (stop 24: the NHC's lever-arm σ and
    // the odometer's time-tag σ; 1.323 m, 3.083 m, 5.576 m without them).
    assert!(m.horizontal_rmse_m <= 1.34, "horizontal RMSE {}", m.horizontal_rmse_m);
    assert!(h.mean <= 3.3, "mean per-outage max drift {}", h.mean);
    assert!(h.max <= 5.6, "largest outage drift {}", h.max);
}

#[test]
fn kingston_parity_outage_drift_matches_kfgins() {
    let Some(_) = data_location::drive_for_test("kingston2008-navinst") else { return };
    let out =
        run("scenarios/kingston/kfgins-parity.yaml", Some(OutageSchedule::periodic(300.0, 300.0, 60.0)));
    let h = out.outages.as_ref().unwrap().max_horizontal_m.unwrap();
    // KF-GINS: 7.34 m mean, 13.7 m max.
    assert!((h.mean - 7.34).abs() < 0.2 && (h.max - 13.7).abs() < 0.5, "{h:?}");
}

#[test]
fn rtklib_constraints_halve_the_outage_drift() {
    let Some(_) = data_location::drive_for_test("rtklibexplorer-drive0708") else { return };
    let sched = || Some(OutageSchedule::periodic(126.5, 90.0, 30.0));
    let plain = run("scenarios/rtklib-drive0708/gnss-only.yaml", sched());
    let cons = run("scenarios/rtklib-drive0708/constraints.yaml", sched());
    let p = plain.outages.as_ref().unwrap().max_horizontal_m.unwrap();
    let c = cons.outages.as_ref().unwrap().max_horizontal_m.unwrap();
    eprintln!("rtklib outages: GNSS only mean {:.2} m, constraints mean {:.2} m", p.mean, c.mean);
    assert_eq!(cons.outages.as_ref().unwrap().outages.len(), 5);
    assert!(c.mean <= 0.5 * p.mean, "constraints {} vs GNSS only {}", c.mean, p.mean);
    // KF-GINS, GNSS position only: 43.4 m. Issue 13: with `initial.mode: auto` and the
    // self-configuring detector (no preset) no worse than 6.6 m (6.12 m with the `mems100hz`
    // preset and `gnss_heading`); measured 6.12 m.
    assert!(c.mean <= 6.6, "constraints: mean per-outage max drift {}", c.mean);
    assert_eq!(cons.initialisation.mode, "auto: coarse_alignment");
    assert_eq!(cons.initialisation.heading_from, "gnss_velocity");
    // The stops against the RTK speed (< 0.05 m/s): precision 0.977 measured.
    let st = cons.static_detection.as_ref().unwrap();
    assert!(st.precision_vs_reference.unwrap() >= 0.95, "{st:?}");
}

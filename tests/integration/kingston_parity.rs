//! The Kingston KF-GINS parity scenario end to end: the solution written to `solution.nav`,
//! scored against the SPAN reference at its 1 Hz epochs, is as accurate as KF-GINS on the same
//! inputs (2.20 m horizontal, 1.62 m vertical). The bounds are two-sided bands around the
//! measured anchors (horizontal 2.196 ± 0.02 m, vertical [`VERT_ANCHOR_M`] ± 0.02 m): a change
//! that moves the result by more than that, better or worse, must explain itself (removing the
//! attitude random walk from Q, for one, gives 1.994 m, "better" for the wrong reason).

use navfuse::scenarios::{self, evaluation, RunOptions};
use std::path::Path;

/// Horizontal RMSE anchor (m) and the band around it.
const HOR_ANCHOR_M: f64 = 2.196;
/// Vertical RMSE anchor (m).
const VERT_ANCHOR_M: f64 = 1.620;
/// Half-width of the bands (m).
const BAND_M: f64 = 0.02;

fn assert_in_band(what: &str, got: f64, anchor: f64) {
    assert!((got - anchor).abs() <= BAND_M, "{what} RMSE {got:.4} m outside {anchor} ± {BAND_M} m");
}

#[test]
fn kfgins_parity_scenario_matches_kfgins_accuracy() {
    let Some(_) = data_location::drive_for_test("kingston2008-navinst") else { return };
    let dir = tempfile::tempdir().unwrap();
    let loaded = scenarios::load_scenario(Path::new("scenarios/kingston/kfgins-parity.yaml")).unwrap();
    let summary = scenarios::run(
        &loaded,
        RunOptions { out_dir: Some(dir.path().to_path_buf()), progress: None, gnss_outages: None },
    )
    .unwrap();
    let m = summary.navfuse.as_ref().unwrap();
    let g = summary.gnss_alone.as_ref().unwrap();
    eprintln!(
        "navfuse: hor {:.3} vert {:.3}; GNSS: hor {:.3}",
        m.horizontal_rmse_m, m.vertical_rmse_m, g.horizontal_rmse_m
    );
    assert_in_band("horizontal", m.horizontal_rmse_m, HOR_ANCHOR_M);
    assert_in_band("vertical", m.vertical_rmse_m, VERT_ANCHOR_M);
    assert!((g.horizontal_rmse_m - 4.85).abs() < 0.05, "GNSS alone {}", g.horizontal_rmse_m);
    assert_eq!(summary.measurements[0].accepted, 3530);
    assert_eq!(summary.imu_epochs, 35304);

    // The written files: one line per IMU epoch, and the file-based evaluation agrees.
    let sol = evaluation::read_nav_solution(&dir.path().join("solution.nav")).unwrap();
    assert_eq!(sol.len(), 35304);
    let std = evaluation::read_nav_std(&dir.path().join("solution_std.txt")).unwrap();
    let src = loaded.scenario.data.reference.clone().unwrap();
    let (reference, _) = scenarios::readers::load_reference(&src, &loaded.resolve(&src.path)).unwrap();
    let from_file = evaluation::evaluate_nav(&sol, Some(&std), reference);
    assert!((from_file.horizontal_rmse_m - m.horizontal_rmse_m).abs() < 1e-3);
    assert_in_band("horizontal (from the files)", from_file.horizontal_rmse_m, HOR_ANCHOR_M);
    assert_in_band("vertical (from the files)", from_file.vertical_rmse_m, VERT_ANCHOR_M);
    let summary_json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary_json["measurements"][0]["accepted"], 3530);
    // The summary names exactly the files written (the parity scenario turns the CSV off or on:
    // whichever it is, each listed file exists and every solution file is listed).
    let listed: Vec<String> = serde_json::from_value(summary_json["output_files"].clone()).unwrap();
    for name in &listed {
        assert!(dir.path().join(name).is_file(), "{name} listed but not written");
    }
    for name in ["solution.nav", "solution_std.txt", "solution.csv", "solution_imu_err.txt", "summary.json"] {
        assert_eq!(listed.iter().any(|l| l == name), dir.path().join(name).is_file(), "{name}: {listed:?}");
    }
}

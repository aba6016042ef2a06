//! Bad input gives a non-zero exit and a one-line cause naming the file, the line and the
//! field — never a panic.

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The Kingston drive's folder, or `None` (the test says it is skipped; a failure under CI=true).
fn kingston() -> Option<PathBuf> {
    data_location::drive_for_test("kingston2008-navinst")
}

/// The parity scenario copied into `dir` (data paths through the shared data location), with
/// `edit` applied to its text.
fn scenario_in(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("scenarios/kingston/kfgins-parity.yaml")).unwrap();
    let text = text.replace("../../out/kingston-parity", "out");
    let path = dir.join("scenario.yaml");
    std::fs::write(&path, edit(text)).unwrap();
    path
}

fn run(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_navfuse")).args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "navfuse panicked: {stderr}");
    (out.status.success(), stderr)
}

/// A copy of the first `n` lines of the Kingston IMU with line `bad_line` (1-based) replaced.
fn imu_copy(dir: &Path, n: usize, bad_line: usize, replacement: &str) -> Option<PathBuf> {
    let text = std::fs::read_to_string(kingston()?.join("imu_10hz.txt")).unwrap();
    let lines: Vec<String> = text
        .lines()
        .take(n)
        .enumerate()
        .map(|(i, l)| if i + 1 == bad_line { replacement.to_string() } else { l.to_string() })
        .collect();
    let path = dir.join("imu_bad.txt");
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    Some(path)
}

#[test]
fn corrupted_imu_line_names_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let Some(imu) = imu_copy(dir.path(), 3000, 1234, "152266.39 0.0001 abc 0.0002 0.01 0.02 9.8") else {
        return;
    };
    let sc = scenario_in(dir.path(), |t| {
        t.replace("${NAVFUSE_DATA}/kingston2008-navinst/imu_10hz.txt", imu.to_str().unwrap())
    });
    let (ok, err) = run(&["run", sc.to_str().unwrap(), "--out", dir.path().join("o").to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("imu_bad.txt:1234") && err.contains("abc"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one-line cause expected: {err}");
}

#[test]
fn nan_and_non_monotonic_time_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let Some(imu) = imu_copy(dir.path(), 500, 77, "152150.69 NaN 0 0 0 0 9.8") else { return };
    let sc = scenario_in(dir.path(), |t| {
        t.replace("${NAVFUSE_DATA}/kingston2008-navinst/imu_10hz.txt", imu.to_str().unwrap())
    });
    let (ok, err) = run(&["run", sc.to_str().unwrap(), "--out", dir.path().join("o").to_str().unwrap()]);
    assert!(!ok && err.contains("imu_bad.txt:77"), "{err}");

    let imu = imu_copy(dir.path(), 500, 80, "152140.00 0 0 0 0 0 9.8");
    assert!(imu.is_some());
    let (ok, err) = run(&["run", sc.to_str().unwrap(), "--out", dir.path().join("o").to_str().unwrap()]);
    assert!(!ok && err.contains("imu_bad.txt:80"), "{err}");
    let _ = imu;
}

#[test]
fn unknown_yaml_key_names_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario_in(dir.path(), |t| {
        t.replace("  corr_time_h: 1.0", "  corr_time_h: 1.0\n  corr_time_hours: 2.0")
    });
    let (ok, err) = run(&["run", sc.to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("scenario.yaml:") && err.contains("corr_time_hours"), "{err}");
}

#[test]
fn zero_std_names_the_key_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario_in(dir.path(), |t| {
        t.replace("position_ned_m: [1.0, 1.0, 2.0]", "position_ned_m: [1.0, 0.0, 2.0]")
    });
    let (ok, err) = run(&["run", sc.to_str().unwrap()]);
    assert!(!ok);
    let line =
        std::fs::read_to_string(&sc).unwrap().lines().position(|l| l.contains("position_ned_m")).unwrap() + 1;
    assert!(
        err.contains(&format!("scenario.yaml:{line}")) && err.contains("initial.std.position_ned_m"),
        "{err}"
    );
}

#[test]
fn wrong_unit_name_is_rejected_with_the_choices() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario_in(dir.path(), |t| t.replace("gyro_unit: rad_per_s", "gyro_unit: rad_per_h"));
    let (ok, err) = run(&["run", sc.to_str().unwrap()]);
    assert!(!ok && err.contains("rad_per_h") && err.contains("rad_per_s"), "{err}");
}

#[test]
fn negative_measurement_std_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario_in(dir.path(), |t| {
        t.replace(
            "      lever_arm_m: [0.0, 0.0, 0.0]",
            "      lever_arm_m: [0.0, 0.0, 0.0]\n      std_m: [1.0, -1.0, 1.0]",
        )
    });
    let (ok, err) = run(&["run", sc.to_str().unwrap()]);
    assert!(!ok && err.contains("std_m") && err.contains("measurements[0]"), "{err}");
}

#[test]
fn bad_outage_argument_is_an_error() {
    let (ok, err) = run(&["run", "scenarios/kingston/kfgins-parity.yaml", "--gnss-outages", "300,60"]);
    assert!(!ok && err.contains("FIRST,PERIOD,DURATION"), "{err}");
}

#[test]
fn missing_file_is_an_error() {
    let (ok, err) = run(&["run", "does/not/exist.yaml"]);
    assert!(!ok && err.contains("does/not/exist.yaml"), "{err}");
}

//! The time bases of the readers (`time_base`) on the Kingston drive: the same data with its
//! time columns rewritten in another base runs to the same solution.
//!
//! The rewritten times are computed here with the published constants, not with the library:
//! GPS week 1485 began at 2008-06-22T00:00:00 GPS time, POSIX 1 214 092 800 − 14 s (GPS − UTC
//! was 14 s from 2006-01-01 to 2008-12-31, IERS Bulletin C), and at 1485 · 604 800 =
//! 898 128 000 GPS seconds since the GPS epoch.

use std::path::{Path, PathBuf};

use scenarios::load::parse_scenario;
use scenarios::run::{run, RunOptions, RunSummary};

/// POSIX seconds at the start of GPS week 1485 (2008-06-21T23:59:46 UTC).
const WEEK_1485_START_UNIX_S: i64 = 1_214_092_800 - 14;
/// GPS seconds since the GPS epoch at the start of week 1485.
const WEEK_1485_START_GPS_S: i64 = 1485 * 604_800;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A copy of `src` in `dst` with every data line rewritten by `edit` (comments kept).
fn rewrite(src: &Path, dst: &Path, edit: impl Fn(&str) -> String) -> PathBuf {
    let text = std::fs::read_to_string(src).unwrap_or_else(|e| panic!("{}: {e}", src.display()));
    let out: Vec<String> = text
        .lines()
        .map(|l| if l.starts_with('#') || l.trim().is_empty() { l.to_string() } else { edit(l) })
        .collect();
    std::fs::write(dst, out.join("\n") + "\n").unwrap_or_else(|e| panic!("{e}"));
    dst.to_path_buf()
}

/// The line with its first token (a GPS second of week) replaced by `f(sow)`.
fn map_time(line: &str, f: impl Fn(f64) -> String) -> String {
    let (t, rest) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
    let sow: f64 = t.parse().unwrap_or_else(|e| panic!("{t}: {e}"));
    format!("{} {rest}", f(sow))
}

/// Milliseconds, exact for the millisecond-resolution times of the Kingston files.
fn unix_ms(sow: f64) -> String {
    format!("{}", WEEK_1485_START_UNIX_S * 1000 + (sow * 1000.0).round() as i64)
}

/// Runs the scenario text `text` (data paths already pointed at `dir`) into `out`.
fn run_text(dir: &Path, name: &str, text: &str) -> (RunSummary, String) {
    let path = dir.join(format!("{name}.yaml"));
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("{e}"));
    let loaded = parse_scenario(&path, text).unwrap_or_else(|e| panic!("{name}: {e}"));
    let out = dir.join(name);
    let summary = run(&loaded, RunOptions { out_dir: Some(out.clone()), ..RunOptions::default() })
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    let nav = std::fs::read_to_string(out.join("solution.nav")).unwrap_or_else(|e| panic!("{e}"));
    (summary, nav)
}

/// The scenario `file` of the repository with its data paths in `data`.
fn scenario_text(file: &str, data: &Path) -> String {
    let text = std::fs::read_to_string(repo().join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
    text.replace("${NAVFUSE_DATA}/kingston2008-navinst", data.to_str().unwrap_or_default())
}

fn assert_same_solution(a: &(RunSummary, String), b: &(RunSummary, String)) {
    let (sa, na) = a;
    let (sb, nb) = b;
    assert!(na.lines().count() > 30_000, "a full run expected, {} lines", na.lines().count());
    if let Some((k, (x, y))) = na.lines().zip(nb.lines()).enumerate().find(|(_, (x, y))| x != y) {
        panic!("solution.nav differs at line {}:\n  {x}\n  {y}", k + 1);
    }
    assert_eq!(na.lines().count(), nb.lines().count());
    let (ha, hb) = (
        sa.navfuse.as_ref().map_or(f64::NAN, |m| m.horizontal_rmse_m),
        sb.navfuse.as_ref().map_or(f64::NAN, |m| m.horizontal_rmse_m),
    );
    assert!(ha.is_finite() && ha == hb, "horizontal RMSE {ha} vs {hb}");
    assert_eq!(sa.gnss_fixes, sb.gnss_fixes);
}

#[test]
fn gnss_in_unix_ms_runs_to_the_same_solution_as_gps_seconds_of_week() {
    let Some(data) = data_location::drive_for_test("kingston2008-navinst") else { return };
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let gnss = rewrite(&data.join("gnss_bestgps_1hz.txt"), &dir.path().join("gnss_unix_ms.txt"), |l| {
        map_time(l, unix_ms)
    });
    let base = scenario_text("scenarios/kingston/default.yaml", &data);
    let sow = run_text(dir.path(), "sow", &base);

    let gnss_line = format!("    path: {}/gnss_bestgps_1hz.txt\n", data.display());
    assert!(base.contains(&gnss_line));
    let ms_text =
        base.replace(&gnss_line, &format!("    path: {}\n    time_base: unix_ms\n", gnss.display()));
    let ms = run_text(dir.path(), "unix_ms", &ms_text);
    assert_same_solution(&sow, &ms);
    let rmse = ms.0.navfuse.as_ref().map_or(f64::NAN, |m| m.horizontal_rmse_m);
    assert!(rmse < 1.2, "horizontal RMSE {rmse} m");

    // The same file against the wrong week: one line naming the week the times are in.
    let wrong = ms_text.replace("gps_week: 1485", "gps_week: 1486");
    let path = dir.path().join("wrong.yaml");
    let loaded = parse_scenario(&path, &wrong).unwrap_or_else(|e| panic!("{e}"));
    let e = run(&loaded, RunOptions::default()).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(
        e.contains("gnss_unix_ms.txt:3") && e.contains("GPS week 1485") && e.contains("gps_week 1486"),
        "{e}"
    );
    // Without a scenario week: refused at load, naming the key.
    let e = parse_scenario(&path, &ms_text.replace("gps_week: 1485\n", "")).err().map(|e| e.to_string());
    let e = e.unwrap_or_default();
    assert!(e.contains("data.gnss.time_base") && e.contains("gps_week"), "{e}");
}

#[test]
fn imu_week_and_seconds_reference_unix_s_speed_gps_seconds_give_the_same_solution() {
    let Some(data) = data_location::drive_for_test("kingston2008-navinst") else { return };
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let d = dir.path();
    // IMU: the week appended as an eighth column.
    let imu = rewrite(&data.join("imu_10hz.txt"), &d.join("imu_week.txt"), |l| format!("{l} 1485"));
    let truth = rewrite(&data.join("truth_inspva_1hz.txt"), &d.join("truth_unix_s.txt"), |l| {
        map_time(l, |s| format!("{:.3}", WEEK_1485_START_UNIX_S as f64 + s))
    });
    let odo = rewrite(&data.join("odo_obd2_1hz.txt"), &d.join("odo_gps_s.txt"), |l| {
        map_time(l, |s| format!("{:.3}", WEEK_1485_START_GPS_S as f64 + s))
    });
    let base = scenario_text("scenarios/kingston/constraints.yaml", &data);
    let sow = run_text(d, "sow", &base);
    let p = |f: &str| format!("    path: {}/{f}\n", data.display());
    for f in ["imu_10hz.txt", "truth_inspva_1hz.txt", "odo_obd2_1hz.txt"] {
        assert!(base.contains(&p(f)), "{f}");
    }
    let text = base
        .replace(
            &p("imu_10hz.txt"),
            &format!("    path: {}\n    time_base: gps_week_sow\n    week_column: 7\n", imu.display()),
        )
        .replace(
            &p("truth_inspva_1hz.txt"),
            &format!("    path: {}\n    time_base: utc_s\n", truth.display()),
        )
        .replace(
            &p("odo_obd2_1hz.txt"),
            &format!("    path: {}\n    time_base: gps_seconds\n", odo.display()),
        );
    let other = run_text(d, "other", &text);
    assert_same_solution(&sow, &other);
}

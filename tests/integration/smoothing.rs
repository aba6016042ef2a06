//! The smoothers through the CLI (issue 16) on a short simulated drive (ICM-20602 at
//! 25 Hz, the first six segments, GNSS position only, 60 s outages): the exit code follows the
//! smoothed solution's trust policy (`scenarios::pipeline::smoothing::MAX_FALLBACK_SHARE`), and
//! `solution.csv` carries the smoothed columns beside the forward ones.

use navfuse::simulator::{simulate, SimulationConfig};
use std::path::{Path, PathBuf};
use std::process::Command;

fn navfuse(cwd: &Path, args: &[&str]) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_navfuse")).current_dir(cwd).args(args).output().unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The simulated drive's scenario with `extra` appended (top-level YAML keys).
fn scenario(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let mut cfg = SimulationConfig::icm20602_drive_1800s();
    cfg.imu.rate_hz = 25.0;
    cfg.trajectory.segments.truncate(6);
    let sim_dir = dir.join("sim");
    if !sim_dir.join("truth.nav").exists() {
        simulate(&cfg, &sim_dir).unwrap();
    }
    let text = std::fs::read_to_string(sim_dir.join("scenario.yaml")).unwrap();
    let sc = sim_dir.join(format!("{name}.yaml"));
    std::fs::write(
        &sc,
        format!("{text}\ngnss_outages: {{ start_s: 100.0, period_s: 150.0, duration_s: 60.0 }}\n{extra}\n"),
    )
    .unwrap();
    sc
}

fn csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(str::to_string).collect();
    (header, lines.map(|l| l.split(',').map(str::to_string).collect()).collect())
}

#[test]
fn exit_code_follows_the_smoothed_trust_and_csv_has_the_smoothed_columns() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Forward only.
    let sc = scenario(d, "forward", "");
    let (ok, _, err) = navfuse(d, &["run", sc.to_str().unwrap(), "--out", "forward"]);
    assert!(ok, "{err}");
    // Smoothed, clean: exit 0, trusted.
    let (ok, out, err) = navfuse(d, &["run", sc.to_str().unwrap(), "--out", "smoothed", "--smooth"]);
    assert!(ok, "{err}");
    assert!(out.contains("RTS smoother:"), "{out}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("smoothed/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["smoothed"]["trusted"], serde_json::Value::Bool(true), "{}", summary["smoothed"]);
    assert_eq!(summary["integrity"]["trusted"], serde_json::Value::Bool(true));

    // solution.csv: the forward columns as the forward run wrote them (the static column, which
    // the smoother's records do not keep, empty), then the smoothed ones.
    let (hf, rf) = csv(&d.join("forward/solution.csv"));
    let (hs, rs) = csv(&d.join("smoothed/solution.csv"));
    assert_eq!(hs[..hf.len()], hf[..]);
    assert_eq!(hs[hf.len()], "smoothed_lat_deg");
    assert!(hs.iter().any(|h| h == "smoothed_sigma_pos_n_m"), "{hs:?}");
    assert_eq!(hs.len(), hf.len() + 9 + (hf.len() - 3) / 2, "{hs:?}");
    assert_eq!(rf.len(), rs.len());
    let nav_lines =
        std::fs::read_to_string(d.join("smoothed/solution_smoothed.nav")).unwrap().lines().count();
    assert_eq!(nav_lines, rs.len());
    let static_col = hf.len() - 1;
    let mut differ = 0;
    for (a, b) in rf.iter().zip(&rs) {
        assert_eq!(b.len(), hs.len());
        assert_eq!(b[static_col], "");
        // The forward values restored from the smoother's records: equal to the last printed
        // digit but for rounding.
        for c in 0..static_col {
            if a[c] != b[c] {
                let (x, y): (f64, f64) = (a[c].parse().unwrap(), b[c].parse().unwrap());
                assert!((x - y).abs() <= 1e-9 * (1.0 + x.abs()) + 2e-6, "column {}: {x} vs {y}", hf[c]);
                differ += 1;
            }
        }
    }
    eprintln!("{differ} forward values differ in their last digit of {}", rf.len() * static_col);
    // The smoothed columns are those of solution_smoothed.nav (lat at column 2 there).
    let nav = std::fs::read_to_string(d.join("smoothed/solution_smoothed.nav")).unwrap();
    for (line, row) in nav.lines().zip(&rs).step_by(97) {
        let lat: f64 = line.split_whitespace().nth(2).unwrap().parse().unwrap();
        let lat_csv: f64 = row[hf.len()].parse().unwrap();
        assert!((lat - lat_csv).abs() < 1e-9, "{lat} vs {lat_csv}");
    }

    // Forced bad: every correction beyond 1e-6 σ falls back; more than 1 % of the epochs
    // do, so the smoothed solution is untrusted and the run exits non-zero with one line.
    let bad = scenario(d, "bad", "smoother: { method: rts, disagreement_sigma: 1.0e-6 }");
    let (ok, out, err) = navfuse(d, &["run", bad.to_str().unwrap(), "--out", "bad"]);
    assert!(!ok, "forced-bad smoothing exited 0\n{out}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("navfuse: error:")).collect();
    eprintln!("{lines:?}");
    assert_eq!(lines.len(), 1, "{err}");
    assert!(
        lines[0].contains("smoothed solution untrusted") && lines[0].contains("fell back"),
        "{}",
        lines[0]
    );
    assert!(out.contains("integrity: NOT TRUSTED"), "{out}");
    let (ok, _, err) = navfuse(d, &["run", bad.to_str().unwrap(), "--out", "bad", "--allow-degraded"]);
    assert!(ok, "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("bad/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["smoothed"]["trusted"], serde_json::Value::Bool(false));
    assert_eq!(summary["integrity"]["trusted"], serde_json::Value::Bool(false));
}

/// `navfuse study` with `smoother: { method: rts }`: every run smoothed, the smoothed
/// solutions in the report's tables and in the RMSE and outage-drift figures.
#[test]
fn a_study_asking_for_smoothing_reports_the_smoothed_solutions() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sc = scenario(d, "study-solution", "");
    let study = d.join("study.yaml");
    std::fs::write(
        &study,
        format!(
            "name: smoothed-study\nsolutions:\n  - {{ label: sim, scenario: {} }}\noutages: {{ start_s: 100, period_s: 150, duration_s: 60 }}\nsmoother: {{ method: rts }}\n",
            sc.display()
        ),
    )
    .unwrap();
    let (ok, out, err) = navfuse(d, &["study", study.to_str().unwrap(), "--out", "study"]);
    assert!(ok, "{out}\n{err}");
    let md = std::fs::read_to_string(d.join("study/study.md")).unwrap();
    // One smoothed row in the accuracy table and one in the outage table.
    assert_eq!(md.matches("| sim (smoothed) |").count(), 2, "{md}");
    for fig in ["rmse_bars.svg", "outage_drift.svg"] {
        let svg = std::fs::read_to_string(d.join("study").join(fig)).unwrap();
        assert!(svg.contains("sim (smoothed)"), "{fig} has no smoothed series");
    }
    assert!(d.join("study/sim/full/solution_smoothed.nav").exists());
}

/// `smoother: { method: two_filter }` from the scenario (with `--smooth`), from the command
/// line (`--smooth-method two_filter`, an unknown method refused in one line) and from a study:
/// the backward filter in reverse time combined with the forward one, the same outputs as RTS.
#[test]
fn two_filter_from_the_scenario_the_command_line_and_a_study() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sc = scenario(d, "two-filter", "smoother: { method: two_filter }");
    let (ok, out, err) = navfuse(d, &["run", sc.to_str().unwrap(), "--out", "tf", "--smooth"]);
    assert!(ok, "{err}");
    assert!(out.contains("Two-filter smoother:"), "{out}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("tf/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["smoothed"]["smoother"]["method"], "two_filter", "{}", summary["smoothed"]);
    assert_eq!(summary["smoothed"]["trusted"], serde_json::Value::Bool(true));
    assert!(d.join("tf/solution_smoothed.nav").exists() && d.join("tf/solution_smoothed_std.txt").exists());
    let (header, _) = csv(&d.join("tf/solution.csv"));
    assert!(header.iter().any(|h| h.starts_with("smoothed_")), "{header:?}");

    let plain = scenario(d, "plain", "");
    let (ok, out, err) =
        navfuse(d, &["run", plain.to_str().unwrap(), "--out", "tf-cli", "--smooth-method", "two_filter"]);
    assert!(ok, "{err}");
    assert!(out.contains("Two-filter smoother:"), "{out}");
    let (ok, _, err) =
        navfuse(d, &["run", plain.to_str().unwrap(), "--out", "x", "--smooth-method", "kalman"]);
    assert!(!ok);
    assert!(err.contains("--smooth-method: unknown method 'kalman'"), "{err}");

    let study = d.join("study.yaml");
    std::fs::write(
        &study,
        format!(
            "name: tf-study\nsolutions:\n  - {{ label: sim, scenario: {} }}\noutages: {{ start_s: 100, period_s: 150, duration_s: 60 }}\nsmoother: {{ method: two_filter }}\n",
            plain.display()
        ),
    )
    .unwrap();
    let (ok, out, err) = navfuse(d, &["study", study.to_str().unwrap(), "--out", "study"]);
    assert!(ok, "{out}\n{err}");
    let md = std::fs::read_to_string(d.join("study/study.md")).unwrap();
    assert_eq!(md.matches("| sim (smoothed) |").count(), 2, "{md}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("study/sim/full/summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["smoothed"]["smoother"]["method"], "two_filter");
}

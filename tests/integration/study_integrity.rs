//! `navfuse study` follows the integrity exit policy of `navfuse run` and `navfuse batch`
//! (issue 12, point 3): a study with a run the monitor cannot trust exits non-zero with a
//! one-line cause naming the solution, and 0 with `--allow-degraded`; its table and `study.md`
//! say which runs are degraded either way.
//!
//! On a short simulated drive: solution (a) is its clean scenario, (b) the same scenario with a
//! copy of the GNSS file whose fixes alternate ±1 km north from +100 s (gated, so rejected).

use navfuse::simulator::simulate;
use navfuse::simulator::test_drives::builtin_cut;
use navfuse::simulator::trajectory::Segment;
use std::path::Path;
use std::process::Command;

/// Metres north → degrees of latitude (R_M ≈ 6 335 km at 30.5°, the simulator's start).
const DEG_PER_M_NORTH: f64 = navfuse::ins::units::DEG_PER_RAD / 6_335_000.0;

/// The study in `dir`: the drive, the clean and the faulty scenario, `study.yaml`.
fn write_study(dir: &Path) -> std::path::PathBuf {
    // 60 s static, 12 s accelerating, 60 s cruise, 30 s turn, 90 s cruise, a stop: 260 s.
    let cfg = builtin_cut(5, &[Segment::Stop { duration_s: 8.0, brake_s: Some(6.0) }]);
    let sim = simulate(&cfg, dir).unwrap_or_else(|e| panic!("{e}"));
    let t0 = cfg.start_sow_s;
    let gnss = std::fs::read_to_string(dir.join("gnss.txt")).unwrap_or_else(|e| panic!("{e}"));
    let mut k = 0;
    let bad: String = gnss
        .lines()
        .map(|l| {
            let mut c: Vec<String> = l.split_ascii_whitespace().map(str::to_string).collect();
            let t: f64 = c.first().and_then(|t| t.parse().ok()).unwrap_or(f64::NAN);
            if t > t0 + 100.0 {
                k += 1;
                let lat: f64 = c[1].parse().unwrap_or_else(|e| panic!("{e}"));
                let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
                c[1] = format!("{:.10}", lat + sign * 1000.0 * DEG_PER_M_NORTH);
            }
            c.join(" ") + "\n"
        })
        .collect();
    std::fs::write(dir.join("gnss_bad.txt"), bad).unwrap_or_else(|e| panic!("{e}"));
    let clean = std::fs::read_to_string(&sim.scenario_path).unwrap_or_else(|e| panic!("{e}"));
    let faulty = clean.replace("path: gnss.txt", "path: gnss_bad.txt").replacen(
        "- gnss_position: { lever_arm_m: ",
        "- gnss_position: { gate_probability: 0.9999, lever_arm_m: ",
        1,
    );
    assert!(faulty.contains("gnss_bad.txt") && faulty.contains("gate_probability"), "{faulty}");
    std::fs::write(dir.join("faulty.yaml"), faulty).unwrap_or_else(|e| panic!("{e}"));
    let study = dir.join("study.yaml");
    std::fs::write(
        &study,
        "name: integrity\n\
         solutions:\n  \
           - { label: \"(a) clean\", scenario: scenario.yaml }\n  \
           - { label: \"(b) alternating GNSS\", scenario: faulty.yaml }\n\
         outages: { start_s: 80, period_s: 100, duration_s: 20 }\n",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    study
}

fn study(study: &Path, out: &Path, more: &[&str]) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_navfuse"))
        .arg("study")
        .arg(study)
        .arg("--out")
        .arg(out)
        .args(more)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "navfuse panicked: {stderr}");
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), stderr)
}

#[test]
fn a_study_with_an_untrusted_run_fails_unless_allow_degraded() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let study_file = write_study(dir.path());

    let out = dir.path().join("out");
    let (ok, stdout, stderr) = study(&study_file, &out, &[]);
    assert!(!ok, "an untrusted run must fail the study:\n{stdout}\n{stderr}");
    let last = stderr.trim().lines().last().unwrap_or_default();
    assert!(
        last.starts_with("navfuse: error: study: ")
            && last.contains("(b) alternating GNSS (full GNSS)")
            && last.contains("rejected")
            && last.contains("--allow-degraded"),
        "one-line cause naming the run: {stderr}"
    );
    // The table says which runs are degraded, and which are not.
    let row = |label: &str| stdout.lines().find(|l| l.contains(label)).unwrap_or_default().to_string();
    assert!(row("(a) clean").ends_with("trusted") && !row("(a) clean").contains("NOT"), "{stdout}");
    assert!(row("(b) alternating GNSS").contains("NOT TRUSTED (full GNSS"), "{stdout}");
    let md = std::fs::read_to_string(out.join("study.md")).unwrap_or_default();
    assert!(md.contains("**(b) alternating GNSS (full GNSS) is not trusted**"), "{md}");
    // The outputs are written either way.
    let summaries = std::fs::read_dir(&out)
        .map(|d| d.flatten().filter(|e| e.path().join("full").join("summary.json").is_file()).count())
        .unwrap_or(0);
    assert_eq!(summaries, 2, "both solutions' outputs are written");

    let out = dir.path().join("out-degraded");
    let (ok, stdout, stderr) = study(&study_file, &out, &["--allow-degraded"]);
    assert!(ok, "--allow-degraded accepts the study:\n{stdout}\n{stderr}");
    assert!(stdout.contains("NOT TRUSTED"), "{stdout}");
    assert!(out.join("study.md").exists());
}

#[test]
fn a_study_of_trusted_runs_exits_0() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let study_file = write_study(dir.path());
    let text = std::fs::read_to_string(&study_file).unwrap_or_default();
    let only_clean: String =
        text.lines().filter(|l| !l.contains("faulty")).map(|l| format!("{l}\n")).collect();
    std::fs::write(&study_file, only_clean).unwrap_or_else(|e| panic!("{e}"));
    let (ok, stdout, stderr) = study(&study_file, &dir.path().join("out"), &[]);
    assert!(ok && !stdout.contains("NOT TRUSTED"), "{stdout}\n{stderr}");
}

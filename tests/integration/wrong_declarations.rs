//! Wrong declarations (issue 12): each case either runs correctly or exits non-zero naming the
//! key. The rule enforced: **exit 0 implies a horizontal RMSE against the reference within 3×
//! the clean run**.
//!
//! Kingston cases: `scenarios/kingston/default.yaml` with one declaration edited (and, for the
//! time shifts, a copy of the GNSS file). KF-GINS cases: a configuration written by the
//! simulator (a 250 s drive), edited.

use navfuse::scenarios;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn kingston() -> Option<PathBuf> {
    data_location::drive_for_test("kingston2008-navinst")
}

/// What a run did.
struct Outcome {
    ok: bool,
    stderr: String,
    stdout: String,
    /// Horizontal RMSE against the reference (from `summary.json`, else from `solution.nav`
    /// against `truth`).
    rmse_m: Option<f64>,
}

/// Runs `navfuse run file --out out` (from `cwd`), then scores the solution.
fn run_in(cwd: &Path, file: &str, out: &Path, truth: Option<&Path>) -> Outcome {
    run_with(cwd, file, out, truth, &[])
}

/// [`run_in`] with more arguments.
fn run_with(cwd: &Path, file: &str, out: &Path, truth: Option<&Path>, more: &[&str]) -> Outcome {
    let o = Command::new(env!("CARGO_BIN_EXE_navfuse"))
        .current_dir(cwd)
        .args(["run", file, "--out", out.to_str().unwrap_or_default()])
        .args(more)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "navfuse panicked: {stderr}");
    let from_summary = std::fs::read_to_string(out.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["navfuse"]["horizontal_rmse_m"].as_f64());
    let rmse_m = from_summary.or_else(|| {
        let truth = truth?;
        let sol = scenarios::evaluation::read_nav_solution(&out.join("solution.nav")).ok()?;
        let src: scenarios::readers::ReferenceSource =
            serde_json::from_value(serde_json::json!({ "format": "kfgins_nav", "path": truth })).ok()?;
        let (reference, _) = scenarios::readers::load_reference(&src, truth).ok()?;
        Some(scenarios::evaluation::evaluate_nav(&sol, None, reference).horizontal_rmse_m)
    });
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    Outcome { ok: o.status.success(), stderr, stdout, rmse_m }
}

/// The rule: either a non-zero exit whose one-line cause names `key`, or exit 0 with the
/// horizontal RMSE within 3× `clean_m`.
fn check(case: &str, o: &Outcome, key: &str, clean_m: f64) {
    if o.ok {
        let r = o.rmse_m.unwrap_or_else(|| panic!("{case}: exit 0 without a scored solution\n{}", o.stderr));
        assert!(
            r <= 3.0 * clean_m,
            "{case}: exit 0 with horizontal RMSE {r:.2} m > 3 × {clean_m:.3} m\n{}",
            o.stderr
        );
    } else {
        let last = o.stderr.trim().lines().last().unwrap_or_default();
        assert!(
            last.starts_with("navfuse: error:") && last.contains(key),
            "{case}: the error must name `{key}`: {}",
            o.stderr
        );
    }
}

/// `default.yaml` with the data read from the drive's folder (or `gnss` instead of its GNSS
/// file), written into `dir` after `edit`.
fn kingston_scenario(
    dir: &Path,
    drive: &Path,
    gnss: Option<&Path>,
    edit: impl Fn(String) -> String,
) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("scenarios/kingston/default.yaml")).unwrap_or_default();
    let mut text = text.replace("${NAVFUSE_DATA}/kingston2008-navinst", drive.to_str().unwrap_or_default());
    if let Some(g) = gnss {
        text = text.replace(
            drive.join("gnss_bestgps_1hz.txt").to_str().unwrap_or_default(),
            g.to_str().unwrap_or_default(),
        );
    }
    let path = dir.join("scenario.yaml");
    std::fs::write(&path, edit(text)).unwrap_or_else(|e| panic!("{e}"));
    path
}

/// The clean Kingston default run's horizontal RMSE (m), measured once.
fn kingston_clean(drive: &Path) -> f64 {
    static CLEAN: OnceLock<f64> = OnceLock::new();
    *CLEAN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let sc = kingston_scenario(dir.path(), drive, None, |t| t);
        let o = run_in(dir.path(), sc.to_str().unwrap_or_default(), &dir.path().join("out"), None);
        assert!(o.ok, "the clean run must pass: {}", o.stderr);
        assert!(
            !o.stderr.contains("warning: the GNSS covers") && !o.stderr.contains("lever arm"),
            "{}",
            o.stderr
        );
        o.rmse_m.unwrap_or(f64::NAN)
    })
}

/// A Kingston case refused with `key` at `scenario.yaml:line`.
fn kingston_case(case: &str, key: &str, line: usize, from: &str, to: &str) {
    let Some(drive) = kingston() else { return };
    let clean = kingston_clean(&drive);
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let sc = kingston_scenario(dir.path(), &drive, None, |t| {
        assert!(t.contains(from), "{from}");
        t.replacen(from, to, 1)
    });
    let o = run_in(dir.path(), sc.to_str().unwrap_or_default(), &dir.path().join("out"), None);
    check(case, &o, key, clean);
    assert!(!o.ok, "{case}: expected to be refused: {}", o.stderr);
    assert!(
        o.stderr.contains(&format!("scenario.yaml:{line}: key '")),
        "{case}: file:line expected: {}",
        o.stderr
    );
}

#[test]
fn accel_unit_g_for_m_per_s2_data_is_refused() {
    kingston_case("accel_unit g", "accel_unit", 17, "accel_unit: m_per_s2", "accel_unit: g");
}

#[test]
fn gyro_unit_deg_per_s_for_rad_per_s_data_is_refused() {
    kingston_case("gyro_unit deg_per_s", "gyro_unit", 16, "gyro_unit: rad_per_s", "gyro_unit: deg_per_s");
}

#[test]
fn axes_frd_for_rfu_data_is_refused() {
    kingston_case("axes frd", "axes", 18, "axes: rfu", "axes: frd");
}

#[test]
fn a_1_km_lever_arm_is_refused() {
    kingston_case(
        "1 km lever arm",
        "lever_arm_m",
        66,
        "lever_arm_m: [0.0, 0.0, 0.0]",
        "lever_arm_m: [1000.0, 0.0, 0.0]",
    );
}

/// A copy of the Kingston GNSS file with every time shifted by `shift_s`.
fn shifted_gnss(dir: &Path, drive: &Path, shift_s: f64) -> PathBuf {
    let text = std::fs::read_to_string(drive.join("gnss_bestgps_1hz.txt")).unwrap_or_default();
    let out: String = text
        .lines()
        .map(|l| match l.split_once(' ') {
            Some((t, rest)) if !l.starts_with('#') => {
                format!("{:.3} {rest}\n", t.parse::<f64>().unwrap_or(f64::NAN) + shift_s)
            }
            _ => format!("{l}\n"),
        })
        .collect();
    let p = dir.join("gnss_shifted.txt");
    std::fs::write(&p, out).unwrap_or_else(|e| panic!("{e}"));
    p
}

#[test]
fn gnss_times_outside_the_imu_span_are_an_error_with_both_spans() {
    let Some(drive) = kingston() else { return };
    let clean = kingston_clean(&drive);
    for shift in [604_800.0, -5000.0, 4000.0] {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let g = shifted_gnss(dir.path(), &drive, shift);
        let sc = kingston_scenario(dir.path(), &drive, Some(&g), |t| t);
        let o = run_in(dir.path(), sc.to_str().unwrap_or_default(), &dir.path().join("out"), None);
        check(&format!("GNSS shifted {shift} s"), &o, "time_offset_s", clean);
        assert!(
            !o.ok && o.stderr.contains("GNSS ") && o.stderr.contains(", IMU 152143.090–155673.490 s"),
            "{}",
            o.stderr
        );
    }
}

#[test]
fn a_300_s_gnss_shift_warns_with_both_spans_and_is_honest() {
    let Some(drive) = kingston() else { return };
    let clean = kingston_clean(&drive);
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let g = shifted_gnss(dir.path(), &drive, 300.0);
    let sc = kingston_scenario(dir.path(), &drive, Some(&g), |t| t);
    let o = run_in(dir.path(), sc.to_str().unwrap_or_default(), &dir.path().join("out"), None);
    assert!(
        o.stderr.contains("warning: the GNSS covers only 3231 s of the 3530 s IMU span (GNSS 152442.000–155973.000 s, IMU 152143.090–155673.490 s)"),
        "{}",
        o.stderr
    );
    // Either the filter copes, or the integrity monitor refuses the result.
    check("GNSS shifted 300 s", &o, "time tags", clean);
    if !o.ok {
        // `--allow-degraded` accepts it; summary.json and the table say it is not trusted.
        let out = dir.path().join("out-degraded");
        let d = run_with(dir.path(), sc.to_str().unwrap_or_default(), &out, None, &["--allow-degraded"]);
        assert!(
            d.ok && d.stdout.contains("integrity: NOT TRUSTED") && d.stdout.contains("degraded t = "),
            "{}",
            d.stdout
        );
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap_or_default())
                .unwrap_or_default();
        assert_eq!(summary["integrity"]["trusted"], serde_json::Value::Bool(false), "{summary}");
        assert!(summary["integrity"]["cause"].as_str().is_some_and(|c| c.contains("rejected")), "{summary}");
    }
}

/// A 250 s simulated drive (tactical IMU, antenna 0.9 m from the IMU) in `dir`; `static_s` of
/// rest first.
fn simulated(dir: &Path, static_s: f64) -> navfuse::simulator::SimulationOutput {
    use navfuse::simulator::imu_model::{ImuConfig, ImuGrade};
    use navfuse::simulator::trajectory::Segment;
    use navfuse::simulator::{simulate, SimulationConfig};
    let mut cfg = SimulationConfig::icm20602_drive_1800s();
    cfg.trajectory.segments = vec![
        Segment::Static { duration_s: static_s },
        Segment::Accelerate { duration_s: 12.0, accel_mps2: 1.0 },
        Segment::Turn { duration_s: 20.0, yaw_rate_deg_per_s: 4.5 },
        Segment::Cruise { duration_s: 60.0 },
        Segment::Turn { duration_s: 30.0, yaw_rate_deg_per_s: -3.0 },
        Segment::Cruise { duration_s: 120.0 - static_s },
    ];
    cfg.imu = ImuConfig { rate_hz: 100.0, grade: Some(ImuGrade::Tactical), params: None };
    if let Some(g) = cfg.gnss.as_mut() {
        g.lever_arm_m = [0.2, -0.3, -0.8];
    }
    cfg.odometer = None;
    simulate(&cfg, dir).unwrap_or_else(|e| panic!("{e}"))
}

/// Replaces the block list `key:` (`- a` lines) of a KF-GINS configuration by `[values]`.
fn set_list(text: &str, key: &str, values: [f64; 3]) -> String {
    let mut out = Vec::new();
    let mut skip = 0;
    for l in text.lines() {
        if skip > 0 && l.trim_start().starts_with("- ") {
            skip -= 1;
            continue;
        }
        skip = 0;
        if l.trim_start().starts_with(&format!("{key}:")) {
            out.push(format!("{key}: [{}, {}, {}]", values[0], values[1], values[2]));
            skip = 3;
        } else {
            out.push(l.to_string());
        }
    }
    out.join("\n") + "\n"
}

/// The clean run of the simulated drive's KF-GINS configuration: its horizontal RMSE.
fn kfgins_clean(sim: &navfuse::simulator::SimulationOutput) -> f64 {
    let out = sim.dir.join("clean-out");
    let o =
        run_in(&sim.dir, sim.kfgins_config_path.to_str().unwrap_or_default(), &out, Some(&sim.truth_path));
    assert!(o.ok, "the clean KF-GINS run must pass: {}", o.stderr);
    o.rmse_m.unwrap_or(f64::NAN)
}

#[test]
fn kfgins_initpos_in_radians_and_antlever_in_cm_are_refused() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let sim = simulated(dir.path(), 30.0);
    let clean = kfgins_clean(&sim);
    assert!(clean < 5.0, "clean {clean}");
    let text = std::fs::read_to_string(&sim.kfgins_config_path).unwrap_or_default();
    let cases: [(&str, &str, String); 3] = [
        (
            "initpos in radians",
            "initpos",
            set_list(&text, "initpos", [30.527984_f64.to_radians(), 114.355671_f64.to_radians(), 28.0]),
        ),
        ("antlever in cm", "antlever", set_list(&text, "antlever", [20.0, -30.0, -80.0])),
        ("1 km antlever", "antlever", set_list(&text, "antlever", [1000.0, 0.0, 0.0])),
    ];
    for (case, key, edited) in cases {
        assert_ne!(edited, text, "{case}: the edit must change the configuration");
        let cfg = sim.dir.join("edited.yaml");
        std::fs::write(&cfg, &edited).unwrap_or_else(|e| panic!("{e}"));
        let o = run_in(
            &sim.dir,
            cfg.to_str().unwrap_or_default(),
            &sim.dir.join("edited-out"),
            Some(&sim.truth_path),
        );
        check(case, &o, key, clean);
        assert!(!o.ok, "{case}: expected to be refused: {}", o.stderr);
        assert!(o.stderr.contains("edited.yaml:"), "{case}: file:line expected: {}", o.stderr);
    }
}

#[test]
fn coarse_alignment_over_a_moving_window_is_refused() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let sim = simulated(dir.path(), 5.0);
    let text = std::fs::read_to_string(&sim.scenario_path).unwrap_or_default();
    let clean =
        run_in(&sim.dir, sim.scenario_path.to_str().unwrap_or_default(), &sim.dir.join("clean"), None);
    assert!(clean.ok, "{}", clean.stderr);
    let clean_m = clean.rmse_m.unwrap_or(f64::NAN);
    // Coarse alignment over the first 30 s: 5 s at rest, then accelerating and turning.
    // (The simulator's scenario says `mode: given`; the edit replaces it.)
    let edited = text.replace(
        "initial:\n  mode: given\n",
        "initial:\n  mode: coarse_alignment\n  alignment: { static_window_s: 30.0 }\n",
    );
    assert_ne!(edited, text);
    let sc = sim.dir.join("moving-alignment.yaml");
    std::fs::write(&sc, edited).unwrap_or_else(|e| panic!("{e}"));
    let o = run_in(&sim.dir, sc.to_str().unwrap_or_default(), &sim.dir.join("moving"), None);
    check("coarse alignment while moving", &o, "static_window_s", clean_m);
    assert!(!o.ok && o.stderr.contains("is not static"), "{}", o.stderr);
    // Over the 5 s at rest, it aligns and runs.
    let rest = text.replace(
        "initial:\n  mode: given\n",
        "initial:\n  mode: coarse_alignment\n  alignment: { static_window_s: 4.0 }\n",
    );
    std::fs::write(&sc, rest).unwrap_or_else(|e| panic!("{e}"));
    let o = run_in(&sim.dir, sc.to_str().unwrap_or_default(), &sim.dir.join("rest"), None);
    assert!(!o.stderr.contains("is not static"), "{}", o.stderr);
}

#[test]
fn kfgins_relative_paths_print_their_files_and_an_ambiguous_one_is_refused() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let project = dir.path().join("project");
    let sim = simulated(&project, 30.0);
    let clean = kfgins_clean(&sim);
    // Run from a sibling folder: the paths resolve beside the configuration, and say so.
    let elsewhere = dir.path().join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap_or_else(|e| panic!("{e}"));
    let o = run_in(&elsewhere, "../project/kf-gins.yaml", &elsewhere.join("out"), Some(&sim.truth_path));
    check("relative paths", &o, "gnsspath", clean);
    assert!(o.ok, "{}", o.stderr);
    assert!(
        o.stderr.contains("gnsspath \"gnss.txt\" → ") && o.stderr.contains("project/gnss.txt"),
        "{}",
        o.stderr
    );
    // The same from a folder holding its own gnss.txt (offset by 111 m): refused, naming both.
    let text = std::fs::read_to_string(sim.gnss_path.clone().unwrap_or_default()).unwrap_or_default();
    let offset: String = text
        .lines()
        .map(|l| {
            let mut c: Vec<String> = l.split_whitespace().map(str::to_string).collect();
            if let Some(lat) = c.get(1).and_then(|v| v.parse::<f64>().ok()) {
                c[1] = format!("{:.9}", lat + 0.001);
            }
            c.join(" ") + "\n"
        })
        .collect();
    std::fs::write(elsewhere.join("gnss.txt"), offset).unwrap_or_else(|e| panic!("{e}"));
    let o = run_in(&elsewhere, "../project/kf-gins.yaml", &elsewhere.join("out2"), Some(&sim.truth_path));
    check("relative path shadowed by the current folder", &o, "gnsspath", clean);
    assert!(!o.ok && o.stderr.contains("2 different files"), "{}", o.stderr);
}

#[test]
fn the_clean_bundled_runs_stay_trusted_without_new_warnings() {
    let Some(_) = kingston() else { return };
    if data_location::drive_for_test("rtklibexplorer-drive0708").is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    for sc in [
        "scenarios/kingston/default.yaml",
        "scenarios/kingston/constraints.yaml",
        "scenarios/kingston/kfgins-parity.yaml",
        "scenarios/rtklib-drive0708/constraints.yaml",
        "scenarios/rtklib-drive0708/gnss-only.yaml",
    ] {
        let out = dir.path().join(sc.replace('/', "-"));
        let o = run_in(&repo(), sc, &out, None);
        assert!(o.ok, "{sc}: {}", o.stderr);
        assert!(o.stdout.contains("integrity: trusted, no degraded stretch"), "{sc}: {}", o.stdout);
        // The one warning these runs had before (the velocity std of the Kingston GNSS file),
        // and, on the rtklib drive only, the one-line count of its gate re-acquisitions: its
        // scenarios re-open the gate after 8 rejections (`gate_reacquire_after: 8`), which the
        // filter did silently before and now reports (the hand-tuned filter is overconfident
        // against the RTK fixes).
        let rtklib = sc.contains("rtklib");
        let new: Vec<&str> = o
            .stderr
            .lines()
            .filter(|l| l.contains("warning") && !l.contains("vel_std_mps left unset"))
            .filter(|l| !(rtklib && l.contains("gnss_position re-acquired") && l.contains(" times between")))
            .collect();
        assert!(new.is_empty(), "{sc}: new warnings {new:?}");
    }
}

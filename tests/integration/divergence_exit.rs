//! Issue 12, point 3: a run that really diverges exits non-zero through the CLI with a one-line
//! cause, and exits 0 with `--allow-degraded` (the outputs and `summary.json` say it is not
//! trusted either way).
//!
//! The divergence: the horizontal IMU axes declared wrong (`axes: flu` — x forward, y left — or
//! `lbu` for the Kingston data's `rfu`, x right, y forward): the up axis is right, so gravity,
//! the gyro magnitude and the static checks at load all pass, but the forward acceleration is
//! read 90° (180°) off the heading and the filter leaves the GNSS behind (1.5 km and 7.7 km of
//! horizontal RMSE).

use std::path::Path;
use std::process::Command;

struct Outcome {
    ok: bool,
    stderr: String,
    stdout: String,
}

fn navfuse(cwd: &Path, args: &[&str]) -> Outcome {
    let o = Command::new(env!("CARGO_BIN_EXE_navfuse"))
        .current_dir(cwd)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    Outcome {
        ok: o.status.success(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
    }
}

#[test]
fn wrong_horizontal_axes_diverge_and_exit_non_zero_unless_allowed() {
    let Some(drive) = data_location::drive_for_test("kingston2008-navinst") else { return };
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(repo.join("scenarios/kingston/default.yaml")).unwrap();
    assert!(text.contains("axes: rfu"));
    for axes in ["flu", "lbu"] {
        let dir = tempfile::tempdir().unwrap();
        let sc = dir.path().join("scenario.yaml");
        let t = text
            .replace("${NAVFUSE_DATA}/kingston2008-navinst", drive.to_str().unwrap())
            .replace("axes: rfu", &format!("axes: {axes}"));
        std::fs::write(&sc, t).unwrap();
        let out = dir.path().join("out");
        let (sc, out) = (sc.to_str().unwrap(), out.to_str().unwrap());
        let o = navfuse(dir.path(), &["run", sc, "--out", out]);
        assert!(!o.stderr.contains("panicked"), "{}", o.stderr);
        let error: Vec<&str> = o.stderr.lines().filter(|l| l.starts_with("navfuse: error:")).collect();
        eprintln!("axes {axes}: {error:?}");
        assert!(!o.ok, "axes {axes}: exit 0\n{}\n{}", o.stdout, o.stderr);
        // One line, naming where it diverged and what to check.
        assert_eq!(error.len(), 1, "{}", o.stderr);
        assert!(
            error[0].contains("diverged from GNSS at t=")
                && error[0].contains("check the IMU units and axes"),
            "{}",
            error[0]
        );
        assert!(o.stdout.contains("integrity: NOT TRUSTED"), "{}", o.stdout);
        // Accepted with --allow-degraded; summary.json still says it is not trusted.
        let d = navfuse(dir.path(), &["run", sc, "--out", out, "--allow-degraded"]);
        assert!(d.ok, "axes {axes} --allow-degraded: {}", d.stderr);
        assert!(d.stdout.contains("integrity: NOT TRUSTED"), "{}", d.stdout);
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("out/summary.json")).unwrap())
                .unwrap();
        assert_eq!(summary["integrity"]["trusted"], serde_json::Value::Bool(false));
        let rmse = summary["navfuse"]["horizontal_rmse_m"].as_f64().unwrap();
        assert!(rmse > 100.0, "axes {axes}: {rmse} m — not a divergence any more?");
    }
}

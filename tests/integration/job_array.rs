//! Job arrays (issue 18, point 3): 8 simulated drives run one index at a time with
//! `navfuse batch --list drives.txt --index N` (or the index from SLURM_ARRAY_TASK_ID,
//! JOB_COMPLETION_INDEX, AWS_BATCH_JOB_ARRAY_INDEX), then `navfuse batch --merge DIR`, give the
//! same table and `batch_summary.json` rows as `navfuse batch` on the 8 at once (wall times
//! aside). Short drives (140 s), so that it runs in CI without the recorded data.

use navfuse::simulator::simulate;
use navfuse::simulator::test_drives::builtin_cut;
use navfuse::simulator::trajectory::Segment;
use std::path::Path;
use std::process::Command;

const JOBS: usize = 8;
const INDEX_VARIABLES: [&str; 3] =
    ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX", "AWS_BATCH_JOB_ARRAY_INDEX"];

/// `navfuse batch ARGS` with `env` set and no other array variable; (success, stdout, stderr).
fn batch(cwd: &Path, args: &[&str], env: Option<(&str, String)>) -> (bool, String, String) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_navfuse"));
    c.current_dir(cwd).arg("batch").args(args);
    for v in INDEX_VARIABLES {
        c.env_remove(v);
    }
    if let Some((k, v)) = env {
        c.env(k, v);
    }
    let o = c.output().unwrap_or_else(|e| panic!("{e}"));
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "navfuse panicked: {stderr}");
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), stderr)
}

/// 8 short simulated drives in `dir/drive-K/` (seeds differ), and `dir/drives.txt` naming them;
/// their scenarios relative to `dir`.
fn drives(dir: &Path) -> Vec<String> {
    let mut list = String::from("# eight simulated drives\n\n");
    let mut files = Vec::new();
    for k in 0..JOBS {
        // 60 s static, 12 s accelerating, 60 s cruise, a stop (140 s).
        let mut cfg = builtin_cut(3, &[Segment::Stop { duration_s: 8.0, brake_s: Some(6.0) }]);
        cfg.seed = 100 + k as u64;
        let sub = dir.join(format!("drive-{k}"));
        let sim = simulate(&cfg, &sub).unwrap_or_else(|e| panic!("{e}"));
        assert!(sim.scenario_path.ends_with("scenario.yaml"));
        list.push_str(&format!("drive-{k}/scenario.yaml   # seed {}\n", cfg.seed));
        files.push(format!("drive-{k}/scenario.yaml"));
    }
    std::fs::write(dir.join("drives.txt"), list).unwrap_or_else(|e| panic!("{e}"));
    files
}

/// The table without its wall-time column and footer line.
fn table_without_wall(stdout: &str) -> Vec<String> {
    stdout
        .lines()
        .filter(|l| !l.contains(" runs (") && !l.starts_with("  summary:"))
        .map(|l| {
            l.trim_end().trim_end_matches(" s").rsplit_once("  ").map_or(l, |(a, _)| a).trim_end().to_string()
        })
        .collect()
}

/// The rows of `dir/out/batch_summary.json`, without wall times, with the output folders
/// relative to `out`.
fn rows(dir: &Path, out: &str) -> Vec<serde_json::Value> {
    let path = dir.join(out).join("batch_summary.json");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{e}"));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    v["rows"]
        .as_array()
        .unwrap_or_else(|| panic!("no rows: {v}"))
        .iter()
        .map(|r| {
            let mut r = r.clone();
            r["wall_time_s"] = serde_json::Value::Null;
            let d = r["output_dir"].as_str().unwrap_or_default().replacen(out, "OUT", 1);
            r["output_dir"] = d.into();
            r
        })
        .collect()
}

#[test]
fn eight_jobs_one_index_at_a_time_then_merged_equal_the_whole_batch() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let d = dir.path();
    let files = drives(d);

    let mut args: Vec<String> = files.clone();
    args.extend(["--out".into(), "all".into(), "--threads".into(), "2".into()]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (ok, whole, err) = batch(d, &args, None);
    assert!(ok, "{whole}\n{err}");

    for i in 0..JOBS {
        // The last three take their index from the array variables.
        let (args, env): (Vec<String>, _) = match i {
            5..=7 => (vec![], Some((INDEX_VARIABLES[i - 5], i.to_string()))),
            _ => (vec!["--index".into(), i.to_string()], None),
        };
        let mut a: Vec<&str> = vec!["--list", "drives.txt", "--out", "array"];
        a.extend(args.iter().map(String::as_str));
        let (ok, out, err) = batch(d, &a, env);
        assert!(ok, "job {i}: {out}\n{err}");
        assert!(out.contains(&format!("job {i} of {JOBS}")), "{out}");
        if i >= 5 {
            assert!(out.contains(INDEX_VARIABLES[i - 5]), "the index's source is named: {out}");
        }
        assert!(d.join("array").join("parts").join(format!("part-{i:05}.json")).is_file());
        // Nothing is merged before all parts are there.
        if i == 3 {
            let (ok, out, err) = batch(d, &["--merge", "array"], None);
            assert!(!ok && err.contains("4 of 8 parts missing (indices 4, 5, 6, 7)"), "{out}\n{err}");
        }
    }
    let (ok, merged, err) = batch(d, &["--merge", "array"], None);
    assert!(ok, "{merged}\n{err}");

    let (a, b) = (table_without_wall(&whole), table_without_wall(&merged));
    assert_eq!(a.len(), JOBS + 1, "{whole}");
    assert_eq!(a, b, "whole batch:\n{whole}\nmerged:\n{merged}");
    // Each row has a solution scored against the truth (not a table of failures).
    let whole_rows = rows(d, "all");
    for r in &whole_rows {
        let h = r["horizontal_rmse_m"].as_f64().unwrap_or(f64::NAN);
        assert!(r["error"].is_null() && h > 0.0 && h < 5.0, "{r}");
    }
    assert_eq!(whole_rows, rows(d, "array"));
    // Each job wrote into the folder the whole batch gives it.
    for name in ["scenario", "scenario-2", "scenario-8"] {
        assert!(d.join("array").join(name).join("solution.nav").is_file(), "{name}");
    }
}

#[test]
fn a_job_index_out_of_range_or_a_bad_variable_is_an_error() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let d = dir.path();
    std::fs::write(d.join("a.yaml"), "").unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(d.join("drives.txt"), "a.yaml\n").unwrap_or_else(|e| panic!("{e}"));
    let (ok, _, err) = batch(d, &["--list", "drives.txt", "--index", "1", "--out", "o"], None);
    assert!(!ok && err.trim().ends_with("drives.txt holds 1 jobs (0–0)"), "{err}");
    let (ok, _, err) =
        batch(d, &["--list", "drives.txt", "--out", "o"], Some(("JOB_COMPLETION_INDEX", "one".into())));
    assert!(!ok && err.contains("JOB_COMPLETION_INDEX=\"one\" is not a job index"), "{err}");
}

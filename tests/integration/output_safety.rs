//! Outputs that never destroy anything (issue 12, point 5), through the `navfuse` binary on a
//! simulated drive: an output that is an input is refused, a symbolic link is replaced and not
//! written through, a second run into a locked folder fails at once, a failed run leaves the
//! previous outputs byte-identical, `simulate` does not overwrite without `--force`, `eval`
//! refuses an empty, disjoint or truncated solution, and `summary.json` records every input.
//! Every case checks that no input changed.

use navfuse::scenarios;
use navfuse::simulator::test_drives::builtin_cut;
use navfuse::simulator::trajectory::Segment;
use navfuse::simulator::{simulate, SimulationConfig};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The input files of the simulated drive (besides `scenario.yaml`).
const DRIVE_FILES: [&str; 4] = ["imu.txt", "gnss.txt", "truth.nav", "odo.txt"];

/// The built-in drive cut after `keep` segments (the first one is the 60 s static alignment,
/// the tenth a stop), then 5 s at rest.
fn drive_config(keep: usize) -> SimulationConfig {
    builtin_cut(keep, &[Segment::Static { duration_s: 5.0 }])
}

/// A simulated drive of about 400 s at 200 Hz (≈ 80 000 IMU epochs), made once per test
/// process in the target's temporary folder; the tests read it and never write into it.
fn drive() -> &'static Path {
    static DRIVE: OnceLock<PathBuf> = OnceLock::new();
    DRIVE.get_or_init(|| {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("output_safety_drive");
        let _ = std::fs::remove_dir_all(&dir);
        simulate(&drive_config(10), &dir).unwrap();
        dir
    })
}

/// `dir/scenario.yaml`: the drive's scenario with its data files taken from `data` (a map from
/// the drive's file name to the path to use; the others from the shared drive) and the output
/// folder `out`.
fn scenario(dir: &Path, data: &[(&str, &Path)], out: &Path) -> PathBuf {
    let mut text = std::fs::read_to_string(drive().join("scenario.yaml")).unwrap();
    for name in DRIVE_FILES {
        let path = data
            .iter()
            .find(|(n, _)| *n == name)
            .map_or_else(|| drive().join(name), |(_, p)| p.to_path_buf());
        text = text.replace(&format!("path: {name}"), &format!("path: \"{}\"", path.display()));
    }
    text = text.replace("dir: navfuse-output", &format!("dir: \"{}\"", out.display()));
    let path = dir.join("scenario.yaml");
    std::fs::write(&path, text).unwrap();
    path
}

fn navfuse(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_navfuse")).args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "navfuse panicked: {stderr}");
    out
}

/// The error line of a failed command (asserting that it failed with one line).
fn failure(out: &Output) -> String {
    assert!(!out.status.success(), "expected a failure: {}", String::from_utf8_lossy(&out.stdout));
    let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
    let errors: Vec<&str> = err.lines().filter(|l| !l.starts_with("navfuse: warning")).collect();
    assert_eq!(errors.len(), 1, "one-line cause expected: {err}");
    errors[0].to_string()
}

fn run_ok(scenario: &Path) {
    let out = navfuse(&["run", scenario.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

/// The bytes of every file of a folder (sorted by name; sub-folders listed by name only).
fn contents(dir: &Path) -> Vec<(String, Option<Vec<u8>>)> {
    let mut v: Vec<(String, Option<Vec<u8>>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            let bytes = e.file_type().unwrap().is_file().then(|| std::fs::read(e.path()).unwrap());
            (e.file_name().to_string_lossy().into_owned(), bytes)
        })
        .collect();
    v.sort();
    v
}

/// The shared drive's inputs, to compare before and after a case.
fn inputs_snapshot() -> Vec<(String, Option<Vec<u8>>)> {
    contents(drive())
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// Lines of `solution.nav` and its last time.
fn nav_lines(out: &Path) -> (usize, f64) {
    let text = std::fs::read_to_string(out.join("solution.nav")).unwrap();
    let last = text.lines().last().unwrap().split_whitespace().nth(1).unwrap().parse().unwrap();
    (text.lines().count(), last)
}

#[test]
fn an_output_that_is_an_input_is_refused_and_the_input_kept() {
    let before = inputs_snapshot();
    for (input, output) in
        [("truth.nav", "solution.nav"), ("imu.txt", "solution.csv"), ("gnss.txt", "solution_std.txt")]
    {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        std::fs::create_dir(&out).unwrap();
        let copy = out.join(output);
        std::fs::copy(drive().join(input), &copy).unwrap();
        let original = std::fs::read(&copy).unwrap();
        let sc = scenario(dir.path(), &[(input, &copy)], &out);
        let err = failure(&navfuse(&["run", sc.to_str().unwrap()]));
        assert!(
            err.contains(&copy.display().to_string()) && err.contains("never writes over an input"),
            "{err}"
        );
        assert!(std::fs::read(&copy).unwrap() == original, "{input} as {output} changed");
        // Nothing else was written.
        let names: Vec<String> = contents(&out).into_iter().map(|(n, _)| n).collect();
        assert_eq!(names, [output], "{names:?}");
        // The same through `--out` given another way (a relative path with `..`).
        let other = format!("{}/../out", out.display());
        let err = failure(&navfuse(&["run", sc.to_str().unwrap(), "--out", &other]));
        assert!(err.contains(input_role(input)), "{err}");
        assert!(std::fs::read(&copy).unwrap() == original);
    }
    assert!(inputs_snapshot() == before, "an input of the shared drive changed");
}

fn input_role(file: &str) -> &'static str {
    match file {
        "truth.nav" => "data.reference",
        "imu.txt" => "data.imu",
        _ => "data.gnss",
    }
}

#[cfg(unix)]
#[test]
fn a_symbolic_link_at_an_output_name_is_replaced_not_written_through() {
    let before = inputs_snapshot();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let precious = dir.path().join("precious.nav");
    std::fs::write(&precious, "not a navfuse output\n").unwrap();
    std::os::unix::fs::symlink(&precious, out.join("solution.nav")).unwrap();
    let sc = scenario(dir.path(), &[], &out);
    run_ok(&sc);
    assert_eq!(std::fs::read_to_string(&precious).unwrap(), "not a navfuse output\n");
    let meta = std::fs::symlink_metadata(out.join("solution.nav")).unwrap();
    assert!(meta.file_type().is_file(), "the link was not replaced by the solution");
    let (lines, _) = nav_lines(&out);
    assert_eq!(lines as u64, summary(&out)["imu_epochs"].as_u64().unwrap());

    // A link to an input: refused, the input unchanged.
    std::fs::remove_file(out.join("solution.nav")).unwrap();
    std::os::unix::fs::symlink(drive().join("truth.nav"), out.join("solution.nav")).unwrap();
    let err = failure(&navfuse(&["run", sc.to_str().unwrap()]));
    assert!(err.contains("data.reference") && err.contains("solution.nav"), "{err}");
    assert!(inputs_snapshot() == before, "an input changed");
}

#[test]
fn a_second_run_into_a_locked_folder_fails_at_once() {
    let before = inputs_snapshot();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let sc = scenario(dir.path(), &[], &out);

    // Deterministic: the test itself holds the folder's lock.
    std::fs::create_dir(&out).unwrap();
    let lock = std::fs::File::create(out.join(".navfuse.lock")).unwrap();
    lock.try_lock().unwrap();
    let err = failure(&navfuse(&["run", sc.to_str().unwrap()]));
    assert!(
        err.contains("in use by another navfuse run") && err.contains(&out.display().to_string()),
        "{err}"
    );
    drop(lock);

    // Two processes: B starts while A writes (A's staging folder exists) and fails at once; A's
    // outputs are complete and from one run.
    let mut a = Command::new(env!("CARGO_BIN_EXE_navfuse"))
        .args(["run", sc.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let staging = || {
        std::fs::read_dir(&out)
            .unwrap()
            .any(|e| e.unwrap().file_name().to_string_lossy().starts_with(".navfuse-staging-"))
    };
    let t = std::time::Instant::now();
    while !staging() {
        assert!(a.try_wait().unwrap().is_none(), "run A ended before it could be raced");
        assert!(t.elapsed().as_secs() < 120, "run A never started writing");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let b = navfuse(&["run", sc.to_str().unwrap()]);
    let a_running = a.try_wait().unwrap().is_none();
    let a = a.wait_with_output().unwrap();
    assert!(a.status.success(), "run A: {}", String::from_utf8_lossy(&a.stderr));
    if a_running {
        let err = failure(&b);
        assert!(
            err.contains("in use by another navfuse run") && err.contains(&out.display().to_string()),
            "{err}"
        );
    } else {
        // A ended while B ran (a loaded machine): B may have run after it; still one run's files.
        eprintln!("note: run A ended before run B; B: {}", String::from_utf8_lossy(&b.stderr));
    }
    let s = summary(&out);
    let (lines, last_t) = nav_lines(&out);
    assert_eq!(lines as u64, s["imu_epochs"].as_u64().unwrap());
    assert!((last_t - s["time_span_s"][1].as_f64().unwrap()).abs() < 1e-6, "{last_t}");
    let std_lines = std::fs::read_to_string(out.join("solution_std.txt")).unwrap().lines().count();
    assert_eq!(std_lines, lines);
    assert!(!staging(), "a staging folder was left");
    assert!(inputs_snapshot() == before, "an input changed");
}

#[test]
fn a_failed_run_leaves_the_previous_outputs_byte_identical() {
    let before = inputs_snapshot();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let sc = scenario(dir.path(), &[], &out);
    run_ok(&sc);
    let good = contents(&out);
    assert!(
        good.iter().any(|(n, _)| n == "summary.json"),
        "{:?}",
        good.iter().map(|g| &g.0).collect::<Vec<_>>()
    );

    // The IMU with a bad line near its end: the run fails after writing most of its epochs.
    let text = std::fs::read_to_string(drive().join("imu.txt")).unwrap();
    let n = text.lines().count();
    let bad_line = n - 500;
    let bad: String = text
        .lines()
        .enumerate()
        .map(
            |(i, l)| {
                if i + 1 == bad_line {
                    "345999.0 1e-5 abc 0 0 0 0\n".to_string()
                } else {
                    format!("{l}\n")
                }
            },
        )
        .collect();
    let imu = dir.path().join("imu_bad.txt");
    std::fs::write(&imu, bad).unwrap();
    let sc_bad = dir.path().join("bad");
    std::fs::create_dir(&sc_bad).unwrap();
    let sc_bad = scenario(&sc_bad, &[("imu.txt", &imu)], &out);
    let err = failure(&navfuse(&["run", sc_bad.to_str().unwrap()]));
    assert!(err.contains(&format!("imu_bad.txt:{bad_line}")), "{err}");
    assert!(err.contains("previous outputs") && err.contains("left untouched"), "{err}");
    assert!(contents(&out) == good, "the previous outputs changed");

    // Into a fresh folder the message says that nothing was written, and nothing is there.
    let fresh = dir.path().join("fresh");
    let err = failure(&navfuse(&["run", sc_bad.to_str().unwrap(), "--out", fresh.to_str().unwrap()]));
    assert!(err.contains("nothing was written"), "{err}");
    let names: Vec<String> = contents(&fresh).into_iter().map(|(n, _)| n).collect();
    assert_eq!(names, [".navfuse.lock"]);
    assert!(inputs_snapshot() == before, "an input changed");
}

#[test]
fn summary_records_every_input_with_size_and_hash() {
    let before = inputs_snapshot();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let sc = scenario(dir.path(), &[], &out);
    run_ok(&sc);
    let s = summary(&out);
    let inputs = s["inputs"].as_array().unwrap();
    let roles: Vec<&str> = inputs.iter().map(|i| i["role"].as_str().unwrap()).collect();
    assert_eq!(roles, ["scenario", "data.imu", "data.gnss", "data.reference", "data.speed"]);
    for i in inputs {
        let path = PathBuf::from(i["path"].as_str().unwrap());
        assert_eq!(i["size_bytes"].as_u64().unwrap(), std::fs::metadata(&path).unwrap().len(), "{path:?}");
        let hash = i["hash"].as_str().unwrap();
        let hex = hash.strip_prefix("xxh3-128:").unwrap();
        assert!(hex.len() == 32 && hex.bytes().all(|b| b.is_ascii_hexdigit()), "{hash}");
    }
    // A copy of the GNSS file with one digit changed: only its hash differs.
    let gnss = dir.path().join("gnss_copy.txt");
    let mut text = std::fs::read(drive().join("gnss.txt")).unwrap();
    let k = text.iter().rposition(|b| b.is_ascii_digit() && *b != b'9').unwrap();
    text[k] += 1;
    std::fs::write(&gnss, &text).unwrap();
    let d2 = dir.path().join("changed");
    std::fs::create_dir(&d2).unwrap();
    let out2 = dir.path().join("out2");
    run_ok(&scenario(&d2, &[("gnss.txt", &gnss)], &out2));
    let s2 = summary(&out2);
    for (a, b) in inputs.iter().zip(s2["inputs"].as_array().unwrap()) {
        let same = a["hash"] == b["hash"];
        assert_eq!(same, a["role"] != "data.gnss" && a["role"] != "scenario", "{a} {b}");
        if a["role"] != "scenario" {
            assert_eq!(a["size_bytes"], b["size_bytes"], "{a} {b}");
        }
    }
    assert!(inputs_snapshot() == before, "an input changed");
}

#[test]
fn simulate_does_not_overwrite_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let cfg_path = dir.path().join("sim.yaml");
    std::fs::write(&cfg_path, scenarios::load::to_yaml_string(&drive_config(1)).unwrap()).unwrap();
    let out = dir.path().join("sim");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("gnss.txt"), "my own GNSS\n").unwrap();
    std::fs::write(out.join("notes.txt"), "notes\n").unwrap();
    let args = ["simulate", cfg_path.to_str().unwrap(), "--out", out.to_str().unwrap()];
    let err = failure(&navfuse(&args));
    assert!(err.contains(&out.join("gnss.txt").display().to_string()) && err.contains("--force"), "{err}");
    let names: Vec<String> = contents(&out).into_iter().map(|(n, _)| n).collect();
    assert_eq!(names, ["gnss.txt", "notes.txt"], "the refused simulation wrote files");
    assert_eq!(std::fs::read_to_string(out.join("gnss.txt")).unwrap(), "my own GNSS\n");

    // Each file it writes is refused in turn; the first existing one in writing order is named.
    for name in ["imu.txt", "truth.nav", "kf-gins.yaml", "scenario.yaml", "odo.txt", "imu_errors.txt"] {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join(name), "x\n").unwrap();
        let err =
            failure(&navfuse(&["simulate", cfg_path.to_str().unwrap(), "--out", d.path().to_str().unwrap()]));
        assert!(err.contains(name) && err.contains("--force"), "{name}: {err}");
        assert_eq!(std::fs::read_to_string(d.path().join(name)).unwrap(), "x\n");
    }

    let mut forced = args.to_vec();
    forced.push("--force");
    let ok = navfuse(&forced);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    let gnss = std::fs::read_to_string(out.join("gnss.txt")).unwrap();
    assert!(gnss.lines().count() > 30, "gnss.txt was not replaced");
    assert_eq!(std::fs::read_to_string(out.join("notes.txt")).unwrap(), "notes\n");
}

#[test]
fn eval_refuses_empty_disjoint_and_truncated_solutions() {
    let before = inputs_snapshot();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    run_ok(&scenario(dir.path(), &[], &out));
    let truth = drive().join("truth.nav");
    let eval = |solution: &Path| {
        navfuse(&["eval", "--solution", solution.to_str().unwrap(), "--reference", truth.to_str().unwrap()])
    };
    // The complete solution is scored.
    let ok = eval(&out.join("solution.nav"));
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));

    let nav = std::fs::read_to_string(out.join("solution.nav")).unwrap();
    let lines: Vec<&str> = nav.lines().collect();
    let case = |name: &str, text: String| {
        let d = dir.path().join(name);
        std::fs::create_dir(&d).unwrap();
        let p = d.join("solution.nav");
        std::fs::write(&p, text).unwrap();
        p
    };
    let err = failure(&eval(&case("empty", String::new())));
    assert!(err.contains("empty"), "{err}");
    // Shifted by 2000 s: no epoch in common.
    let shifted: String = lines
        .iter()
        .map(|l| {
            let mut f: Vec<String> = l.split_whitespace().map(String::from).collect();
            f[1] = format!("{:.6}", f[1].parse::<f64>().unwrap() + 2000.0);
            f.join(" ") + "\n"
        })
        .collect();
    let err = failure(&eval(&case("shifted", shifted)));
    assert!(err.contains("do not overlap") && err.contains("0 epochs"), "{err}");
    // Cut at 60 % (a run that stopped part-way); and the same cut beside the full run's
    // summary.json, which says where that run ended.
    let cut: String = lines[..lines.len() * 3 / 5].iter().map(|l| format!("{l}\n")).collect();
    let err = failure(&eval(&case("cut", cut.clone())));
    assert!(err.contains("stops early"), "{err}");
    let beside = case("cut-beside", cut);
    std::fs::copy(out.join("summary.json"), beside.with_file_name("summary.json")).unwrap();
    let err = failure(&eval(&beside));
    assert!(err.contains("stops early") && err.contains("the run"), "{err}");
    // Four epochs short of the end is complete.
    let nearly: String = lines[..lines.len() - 4].iter().map(|l| format!("{l}\n")).collect();
    let ok = eval(&case("nearly", nearly));
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert!(inputs_snapshot() == before, "an input changed");
}

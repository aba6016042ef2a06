//! The full job: a simulated 200 Hz KF-GINS-format drive through the whole pipeline
//! (`scenarios::import::load_kfgins` + `scenarios::run`, outputs at every IMU epoch).
//!
//! `cargo bench --bench full_job` (a `harness = false` bench):
//! 1. simulates, once, a 60 min and a 15 min drive with the ICM-20602 IMU at 200 Hz and GNSS
//!    at 1 Hz (`SimulationConfig::icm20602_drive_1800s` with its segments extended) into
//!    `target/full-job/{60min,15min}/` (kept between runs; delete the directory to redo it);
//! 2. runs each KF-GINS configuration in a fresh child process (so that the peak RSS of each
//!    run is its own) and prints the CPU time (user + sys from `getrusage`, around
//!    `scenarios::run` only) per IMU epoch, the wall time, the peak RSS (`VmHWM` of
//!    `/proc/self/status`, whole process) and the output volume;
//! 3. runs the 60 min configuration once more with the simulated truth as reference, to print
//!    the accuracy (RMSE) that optimisations must keep.
//!
//! 4. times the content hash of the 60 min IMU file alone (`scenarios::output::inputs::hash_file`,
//!    as `summary.json` records it; the run does it on a thread of its own), CPU time and share
//!    of the run's CPU time.
//!
//! Options after `--`: `--runs N` (repetitions of each measurement, default 3, the minimum
//! CPU time is reported), `--only 60min|15min|ref`.

use navfuse::simulator::trajectory::Segment;
use navfuse::simulator::{simulate, SimulationConfig};
use std::path::{Path, PathBuf};
use std::process::Command;

const CHILD_ENV: &str = "NAVFUSE_FULL_JOB_CHILD";

/// The built-in 1800 s drive stretched or cut to `duration_s`: the segments after the initial
/// 60 s static period are repeated as long as they fit, cut after the last stop that fits,
/// and a final static period fills up to the duration.
fn drive(duration_s: f64) -> SimulationConfig {
    let mut cfg = SimulationConfig::icm20602_drive_1800s();
    let base = cfg.trajectory.segments.clone();
    let dur = Segment::duration_s;
    let mut segs = vec![base[0].clone()];
    let mut t = dur(&base[0]);
    // (index into segs, time) after the last segment that leaves the vehicle at rest.
    let mut at_rest = (segs.len(), t);
    'outer: loop {
        for s in &base[1..] {
            if t + dur(s) > duration_s {
                break 'outer;
            }
            t += dur(s);
            segs.push(s.clone());
            if matches!(s, Segment::Stop { .. } | Segment::Static { .. }) {
                at_rest = (segs.len(), t);
            }
        }
    }
    segs.truncate(at_rest.0);
    let rest = duration_s - at_rest.1;
    if rest > 0.0 {
        segs.push(Segment::Static { duration_s: rest });
    }
    cfg.trajectory.segments = segs;
    cfg.name = Some(format!("sim-icm20602-drive-{duration_s:.0}s"));
    cfg
}

fn data_dir(label: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("target").join("full-job").join(label)
}

fn ensure_dataset(label: &str, duration_s: f64) -> PathBuf {
    let dir = data_dir(label);
    let config = dir.join("kf-gins.yaml");
    if config.exists() {
        return config;
    }
    let cfg = drive(duration_s);
    let t = std::time::Instant::now();
    let out = simulate(&cfg, &dir).expect("simulation");
    eprintln!(
        "simulated {label}: {:.0} s, {} IMU samples, {} GNSS fixes in {:.1} s → {}",
        out.duration_s,
        out.imu_samples,
        out.gnss_epochs,
        t.elapsed().as_secs_f64(),
        dir.display()
    );
    out.kfgins_config_path
}

fn cpu_time_s() -> f64 {
    // SAFETY: getrusage only writes into the struct we pass.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    assert_eq!(rc, 0, "getrusage failed");
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

fn vm_hwm_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

/// One run in this (child) process; prints one line `RESULT key=value …`.
fn child(config: &Path, out_dir: &Path, with_reference: bool) {
    let (mut loaded, _warnings) = scenarios::import::load_kfgins(config).expect("load_kfgins");
    if with_reference {
        let truth = config.parent().unwrap().join("truth.nav");
        loaded.scenario.data.reference = Some(
            serde_json::from_value(serde_json::json!({ "format": "kfgins_nav", "path": truth }))
                .expect("reference source"),
        );
    }
    let _ = std::fs::remove_dir_all(out_dir);
    let opts = scenarios::RunOptions { out_dir: Some(out_dir.to_path_buf()), ..Default::default() };
    let c0 = cpu_time_s();
    let summary = scenarios::run(&loaded, opts).expect("run");
    let cpu = cpu_time_s() - c0;
    let hwm = vm_hwm_kib();
    let mut bytes = Vec::new();
    for f in ["solution.nav", "solution_std.txt", "solution.csv", "summary.json"] {
        bytes.push(std::fs::metadata(out_dir.join(f)).map(|m| m.len()).unwrap_or(0));
    }
    let (h, v) = summary
        .navfuse
        .as_ref()
        .map(|m| (m.horizontal_rmse_m, m.vertical_rmse_m))
        .unwrap_or((f64::NAN, f64::NAN));
    println!(
        "RESULT epochs={} cpu_s={cpu:.4} wall_s={:.4} vmhwm_kib={hwm} nav_b={} std_b={} csv_b={} json_b={} h_rmse_m={h:.6} v_rmse_m={v:.6}",
        summary.imu_epochs, summary.wall_time_s, bytes[0], bytes[1], bytes[2], bytes[3]
    );
}

fn field(line: &str, key: &str) -> f64 {
    line.split_whitespace()
        .find_map(|kv| kv.strip_prefix(key).and_then(|r| r.strip_prefix('=')))
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN)
}

fn spawn(config: &Path, out_dir: &Path, with_reference: bool) -> String {
    let exe = std::env::current_exe().expect("current_exe");
    let out = Command::new(exe)
        .env(CHILD_ENV, format!("{}|{}|{}", config.display(), out_dir.display(), with_reference))
        .output()
        .expect("spawn child");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "child failed: {}", String::from_utf8_lossy(&out.stderr));
    stdout.lines().find(|l| l.starts_with("RESULT")).expect("RESULT line").to_string()
}

fn main() {
    if let Ok(spec) = std::env::var(CHILD_ENV) {
        let parts: Vec<&str> = spec.split('|').collect();
        child(Path::new(parts[0]), Path::new(parts[1]), parts[2] == "true");
        return;
    }
    let args: Vec<String> = std::env::args().collect();
    let runs: usize = args
        .iter()
        .position(|a| a == "--runs")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let only = args.iter().position(|a| a == "--only").and_then(|i| args.get(i + 1)).cloned();
    let cases = [("60min", 3600.0, false), ("15min", 900.0, false), ("ref", 3600.0, true)];
    println!(
        "{:<6} {:>8} {:>11} {:>12} {:>10} {:>14} {:>10} {:>10}",
        "run", "epochs", "CPU µs/ep", "wall µs/ep", "peak RSS", "output B/ep", "h RMSE", "v RMSE"
    );
    for (label, dur, with_ref) in cases {
        if only.as_deref().is_some_and(|o| o != label) {
            continue;
        }
        let data = if with_ref { "60min" } else { label };
        let config = ensure_dataset(data, dur);
        let out_dir = data_dir(data).join(if with_ref { "out-ref" } else { "out" });
        let mut best: Option<String> = None;
        for _ in 0..runs {
            let line = spawn(&config, &out_dir, with_ref);
            if best.as_ref().is_none_or(|b| field(&line, "cpu_s") < field(b, "cpu_s")) {
                best = Some(line);
            }
        }
        let l = best.unwrap();
        let ep = field(&l, "epochs");
        let out_b = field(&l, "nav_b") + field(&l, "std_b") + field(&l, "csv_b");
        println!(
            "{label:<6} {ep:>8} {:>11.3} {:>12.3} {:>7.1} MB {:>14.1} {:>8.4} m {:>8.4} m",
            field(&l, "cpu_s") / ep * 1e6,
            field(&l, "wall_s") / ep * 1e6,
            field(&l, "vmhwm_kib") / 1024.0,
            out_b / ep,
            field(&l, "h_rmse_m"),
            field(&l, "v_rmse_m"),
        );
        println!("       {l}");
        if label == "60min" {
            let imu = data_dir(data).join("imu.txt");
            let (mut best, mut bytes) = (f64::INFINITY, 0);
            for _ in 0..runs.max(1) {
                let c0 = cpu_time_s();
                bytes = scenarios::output::inputs::hash_file(&imu).expect("hash the IMU file").0;
                best = best.min(cpu_time_s() - c0);
            }
            println!(
                "       input hash (xxh3-128) of imu.txt: {:.1} MB in {:.1} ms CPU (min of {}) = {:.2} % of the run's CPU",
                bytes as f64 / 1e6,
                best * 1e3,
                runs.max(1),
                100.0 * best / field(&l, "cpu_s")
            );
        }
    }
}

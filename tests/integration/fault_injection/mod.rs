//! Shared by the fault-injection tests: copies of the Kingston drive with faults injected into
//! a temporary folder, runs through the library API, and per-epoch horizontal errors against
//! the reference.

#![allow(dead_code)]

use navfuse::ins::earth::ned_difference;
use navfuse::scenarios::{self, evaluation, RunOptions, RunSummary};
use std::path::{Path, PathBuf};

/// The Kingston data files a scenario names.
pub const FILES: [&str; 4] =
    ["imu_10hz.txt", "gnss_bestgps_1hz.txt", "truth_inspva_1hz.txt", "odo_obd2_1hz.txt"];

/// First IMU epoch of the Kingston drive (s of week).
pub const T0_S: f64 = 152_143.09;

/// A run of a scenario on a copy of the drive.
pub struct FaultRun {
    /// The run's summary.
    pub summary: RunSummary,
    /// (reference time, horizontal error m) at every reference epoch with a solution epoch.
    pub errors: Vec<(f64, f64)>,
    /// Reference speed per reference epoch (m/s).
    pub speeds: Vec<(f64, f64)>,
}

impl FaultRun {
    /// RMSE of the horizontal error over the epochs `keep` accepts.
    pub fn rmse(&self, keep: impl Fn(f64) -> bool) -> f64 {
        let v: Vec<f64> = self.errors.iter().filter(|e| keep(e.0)).map(|e| e.1 * e.1).collect();
        (v.iter().sum::<f64>() / v.len().max(1) as f64).sqrt()
    }

    /// Largest horizontal error over the epochs `keep` accepts, and its time.
    pub fn max(&self, keep: impl Fn(f64) -> bool) -> (f64, f64) {
        self.errors
            .iter()
            .filter(|e| keep(e.0))
            .fold((0.0, f64::NAN), |a, e| if e.1 > a.0 { (e.1, e.0) } else { a })
    }

    /// Reference speed at `t_s` (nearest reference epoch).
    pub fn speed_at(&self, t_s: f64) -> f64 {
        let i = self.speeds.partition_point(|s| s.0 < t_s).min(self.speeds.len() - 1);
        self.speeds[i].1
    }
}

/// Copies the Kingston files into `dir`, each through `edit(file name, text)`, writes the
/// scenario `scenario` (relative to the repository) with its data paths pointing there,
/// `extra_yaml` appended to its `time:` section, runs it with outputs in `dir/out` and scores
/// it. None when the drive is not available (the test is skipped).
pub fn run_on_copy(
    dir: &Path,
    scenario: &str,
    edit: &dyn Fn(&str, String) -> String,
    time_yaml: &str,
) -> Option<FaultRun> {
    let data = data_location::drive_for_test("kingston2008-navinst")?;
    for f in FILES {
        let text = std::fs::read_to_string(data.join(f)).unwrap();
        std::fs::write(dir.join(f), edit(f, text)).unwrap();
    }
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(repo.join(scenario)).unwrap();
    let mut text = text.replace("${NAVFUSE_DATA}/kingston2008-navinst", dir.to_str().unwrap());
    if !time_yaml.is_empty() {
        text = text.replacen("time:\n", &format!("time:\n{time_yaml}\n"), 1);
    }
    let sc = dir.join("scenario.yaml");
    std::fs::write(&sc, text).unwrap();
    let mut loaded = scenarios::load_scenario(&sc).unwrap();
    loaded.scenario.output.dir = None;
    let out = dir.join("out");
    let summary = scenarios::run(
        &loaded,
        RunOptions { out_dir: Some(out.clone()), progress: None, gnss_outages: None },
    )
    .unwrap();
    let sol = evaluation::read_nav_solution(&out.join("solution.nav")).unwrap();
    let src = loaded.scenario.data.reference.clone().unwrap();
    let (reference, _) = scenarios::readers::load_reference(&src, &loaded.resolve(&src.path)).unwrap();
    let mut errors = Vec::new();
    let mut speeds = Vec::new();
    for r in &reference {
        speeds.push((r.t_s, r.vel_n.map_or(0.0, |v| v.norm())));
        // The solution (at the IMU epochs) interpolated to the reference epoch, when both
        // neighbours are within one IMU interval.
        let i = sol.partition_point(|e| e.t_s < r.t_s);
        if i == 0 || i >= sol.len() || sol[i].t_s - sol[i - 1].t_s > 0.15 {
            continue;
        }
        let (a, b) = (&sol[i - 1], &sol[i]);
        let w = (r.t_s - a.t_s) / (b.t_s - a.t_s);
        let d = ned_difference(&r.pos, &a.pos) * (1.0 - w) + ned_difference(&r.pos, &b.pos) * w;
        errors.push((r.t_s, d.x.hypot(d.y)));
    }
    Some(FaultRun { summary, errors, speeds })
}

/// No change.
pub fn clean(_: &str, text: String) -> String {
    text
}

/// Maps every data line (not starting with `#`) of `text` through `f(time, line)`; a `None`
/// deletes the line.
pub fn map_lines(text: &str, mut f: impl FnMut(f64, &str) -> Option<String>) -> String {
    let mut out = String::with_capacity(text.len());
    for l in text.lines() {
        let t = l.split_ascii_whitespace().next().and_then(|c| c.parse::<f64>().ok());
        match t {
            Some(t) if !l.starts_with('#') => {
                if let Some(s) = f(t, l) {
                    out.push_str(&s);
                    out.push('\n');
                }
            }
            _ => {
                out.push_str(l);
                out.push('\n');
            }
        }
    }
    out
}

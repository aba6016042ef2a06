//! Batches: many scenarios run in parallel, each into its own output directory, with one
//! summary table and `batch_summary.json`.
//!
//! Every input is a navfuse scenario or a KF-GINS configuration, detected as `navfuse run`
//! does ([`crate::import::is_kfgins_file`]). The runs are independent (each loads its own
//! data and builds its own filter; nothing is shared but the read-only inputs) and
//! single-threaded, so the results do not depend on the number of threads; they run on a local
//! rayon [`ThreadPool`](rayon::ThreadPool) and the report keeps the order of the inputs. A
//! scenario that fails is reported in its row (`error`) and does not stop the others.
//!
//! ```no_run
//! use std::path::{Path, PathBuf};
//! let files = vec![PathBuf::from("scenarios/kingston/default.yaml")];
//! let report = scenarios::batch::run_batch(&files, Path::new("out/batch"), Some(2)).unwrap();
//! print!("{}", scenarios::batch::summary_table(&report));
//! ```

use crate::error::ScenarioError;
use crate::output::write_summary_json;
use crate::run::{run, RunOptions, RunSummary};
use crate::LoadedScenario;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// File name of the batch summary written into the batch output directory.
pub const BATCH_SUMMARY_FILE: &str = "batch_summary.json";

/// One scenario of a batch.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BatchRow {
    /// Name of the run (the scenario's name, else the file stem).
    pub name: String,
    /// Input file.
    pub input: String,
    /// Output directory of this run (`<out>/<stem>`, with `-2`, `-3`, … for repeated stems).
    pub output_dir: String,
    /// IMU epochs processed (0 if the run failed).
    pub epochs: u64,
    /// Horizontal RMSE of the solution against the reference (m).
    pub horizontal_rmse_m: Option<f64>,
    /// Vertical RMSE of the solution against the reference (m).
    pub vertical_rmse_m: Option<f64>,
    /// Horizontal RMSE of the GNSS alone against the reference (m).
    pub gnss_horizontal_rmse_m: Option<f64>,
    /// Wall time of this run, loading included (s).
    pub wall_time_s: f64,
    /// Warnings of the configuration import and of the readers.
    pub warnings: Vec<String>,
    /// Why the run failed, if it did.
    pub error: Option<String>,
}

/// What [`run_batch`] did, in the order of the inputs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BatchReport {
    /// Worker threads used.
    pub threads: usize,
    /// Wall time of the whole batch (s).
    pub wall_time_s: f64,
    /// One row per input, in input order.
    pub rows: Vec<BatchRow>,
    /// The summary file written (`<out>/batch_summary.json`).
    pub summary_path: String,
}

impl BatchReport {
    /// Number of runs that failed.
    pub fn failures(&self) -> usize {
        self.rows.iter().filter(|r| r.error.is_some()).count()
    }
}

/// Loads a navfuse scenario or a KF-GINS configuration (detected by its keys).
fn load_any(path: &Path) -> Result<(LoadedScenario, Vec<String>), ScenarioError> {
    if crate::import::is_kfgins_file(path)? {
        crate::import::load_kfgins(path)
    } else {
        Ok((crate::load_scenario(path)?, Vec::new()))
    }
}

/// Output directory names `<stem>`, made unique in input order (`name`, `name-2`, …).
pub(crate) fn output_names(files: &[PathBuf]) -> Vec<String> {
    let mut seen: HashMap<String, usize> = HashMap::new();
    files
        .iter()
        .map(|f| {
            let stem = f
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .filter(|s| !s.is_empty())
                .unwrap_or_else(|| "run".to_string());
            let k = seen.entry(stem.clone()).or_insert(0);
            *k += 1;
            if *k == 1 {
                stem
            } else {
                format!("{stem}-{k}")
            }
        })
        .collect()
}

/// Runs one input into `out`; a failure (or an untrusted run, unless `allow_degraded`) goes
/// into the row.
pub(crate) fn run_one(file: &Path, out: &Path, allow_degraded: bool) -> BatchRow {
    let started = Instant::now();
    // Absolute input paths: relative paths inside KF-GINS configurations given by a relative
    // path are otherwise resolved twice against the configuration's directory.
    let abs = std::fs::canonicalize(file).unwrap_or_else(|_| file.to_path_buf());
    let result = load_any(&abs).and_then(|(loaded, warnings)| {
        let opts = RunOptions { out_dir: Some(out.to_path_buf()), ..Default::default() };
        run(&loaded, opts).map(|s| (s, warnings))
    });
    let wall_time_s = started.elapsed().as_secs_f64();
    let stem = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let mut row = BatchRow {
        name: stem,
        input: file.display().to_string(),
        output_dir: out.display().to_string(),
        epochs: 0,
        horizontal_rmse_m: None,
        vertical_rmse_m: None,
        gnss_horizontal_rmse_m: None,
        wall_time_s,
        warnings: Vec::new(),
        error: None,
    };
    match result {
        Ok((s, mut warnings)) => {
            let RunSummary { name, imu_epochs, navfuse, gnss_alone, warnings: w, integrity, .. } = s;
            warnings.extend(w);
            if !allow_degraded {
                row.error = integrity.cause;
            }
            row.name = name;
            row.epochs = imu_epochs;
            row.horizontal_rmse_m = navfuse.as_ref().map(|m| m.horizontal_rmse_m);
            row.vertical_rmse_m = navfuse.as_ref().map(|m| m.vertical_rmse_m);
            row.gnss_horizontal_rmse_m = gnss_alone.as_ref().map(|m| m.horizontal_rmse_m);
            row.warnings = warnings;
        }
        Err(e) => row.error = Some(e.to_string()),
    }
    row
}

/// Runs every file of `files` (navfuse scenarios or KF-GINS configurations) into
/// `out_dir/<stem>/` on `threads` worker threads (default: one per core), then writes
/// `out_dir/batch_summary.json`. Errors are those of the batch itself (the output directory,
/// the thread pool, the summary); a failing scenario is reported in its row, and so is a run
/// whose solution the integrity monitor cannot trust ([`run_batch_with`] to accept those).
pub fn run_batch(
    files: &[PathBuf],
    out_dir: &Path,
    threads: Option<usize>,
) -> Result<BatchReport, ScenarioError> {
    run_batch_with(files, out_dir, threads, false)
}

/// [`run_batch`], where a run that the integrity monitor finds untrustworthy counts as failed
/// (its cause in the row's `error`) unless `allow_degraded`.
pub fn run_batch_with(
    files: &[PathBuf],
    out_dir: &Path,
    threads: Option<usize>,
    allow_degraded: bool,
) -> Result<BatchReport, ScenarioError> {
    if files.is_empty() {
        return Err(ScenarioError::Other("batch: no scenario given".into()));
    }
    std::fs::create_dir_all(out_dir).map_err(|e| ScenarioError::Io {
        file: out_dir.to_path_buf(),
        message: format!("cannot create output directory: {e}"),
    })?;
    let threads =
        threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("navfuse-batch-{i}"))
        .build()
        .map_err(|e| ScenarioError::Other(format!("batch: cannot start {threads} threads: {e}")))?;
    let outs: Vec<PathBuf> = output_names(files).into_iter().map(|n| out_dir.join(n)).collect();
    let started = Instant::now();
    // `collect` on an indexed parallel iterator keeps the input order.
    let rows: Vec<BatchRow> = pool.install(|| {
        files.par_iter().zip(outs.par_iter()).map(|(f, o)| run_one(f, o, allow_degraded)).collect()
    });
    let summary_path = out_dir.join(BATCH_SUMMARY_FILE);
    let report = BatchReport {
        threads,
        wall_time_s: started.elapsed().as_secs_f64(),
        rows,
        summary_path: summary_path.display().to_string(),
    };
    write_summary_json(&summary_path, &report)?;
    Ok(report)
}

/// The combined summary table (name, epochs, horizontal/vertical RMSE, GNSS-alone horizontal
/// RMSE, wall time), one line per run in input order, failures with their cause.
pub fn summary_table(report: &BatchReport) -> String {
    let m = |v: Option<f64>| v.map(|v| format!("{v:.3} m")).unwrap_or_else(|| "-".into());
    let width = report.rows.iter().map(|r| r.name.chars().count()).max().unwrap_or(4).max(4);
    let mut s = format!(
        "{:<width$}  {:>9}  {:>10}  {:>10}  {:>12}  {:>8}\n",
        "name", "epochs", "horiz RMSE", "vert RMSE", "GNSS horiz", "wall"
    );
    for r in &report.rows {
        match &r.error {
            None => s.push_str(&format!(
                "{:<width$}  {:>9}  {:>10}  {:>10}  {:>12}  {:>6.2} s\n",
                r.name,
                r.epochs,
                m(r.horizontal_rmse_m),
                m(r.vertical_rmse_m),
                m(r.gnss_horizontal_rmse_m),
                r.wall_time_s
            )),
            Some(e) => s.push_str(&format!("{:<width$}  FAILED: {e}\n", r.name)),
        }
    }
    s.push_str(&format!(
        "{} runs ({} failed) on {} threads in {:.2} s\n",
        report.rows.len(),
        report.failures(),
        report.threads,
        report.wall_time_s
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_names_are_unique_in_input_order() {
        let files: Vec<PathBuf> =
            ["a/x.yaml", "b/x.yaml", "c/y.yaml", "x.yml"].iter().map(PathBuf::from).collect();
        assert_eq!(output_names(&files), ["x", "x-2", "y", "x-3"]);
    }

    #[test]
    fn a_failing_scenario_is_reported_in_its_row() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("missing.yaml");
        let report = run_batch(&[missing], &dir.path().join("out"), Some(1)).unwrap();
        assert_eq!(report.rows.len(), 1);
        assert!(report.rows[0].error.is_some());
        assert!(dir.path().join("out").join(BATCH_SUMMARY_FILE).exists());
        assert!(summary_table(&report).contains("FAILED"));
    }
}

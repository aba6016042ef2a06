//! Job arrays: one job of a batch per array task (Slurm, Kubernetes indexed jobs, AWS Batch
//! arrays), then one table from the parts.
//!
//! - A **list file** names the jobs: one scenario (or KF-GINS configuration) path a line,
//!   relative to the list file; blank lines and `#` comments (whole-line or trailing) are
//!   ignored ([`read_list`]).
//! - [`run_job`] runs job `index` (0-based, in list order) into `OUT/<name>/` — the same
//!   directory [`crate::batch::run_batch`] gives it — and writes its part
//!   `OUT/parts/part-<index>.json` ([`PART_DIR`]), by a rename so that a part is never seen
//!   half-written.
//! - [`merge_parts`] reads every part of `OUT/parts/`, checks that each index of the list is
//!   there once, and writes `OUT/batch_summary.json` with the rows in list order: the report
//!   [`crate::batch::run_batch`] gives on the whole list, but for the wall times.
//!
//! The index comes from `--index`, else from the first of [`INDEX_VARIABLES`] that is set
//! ([`index_from_env`]).

use crate::batch::{output_names, run_one, BatchReport, BatchRow, BATCH_SUMMARY_FILE};
use crate::error::ScenarioError;
use crate::output::write_summary_json;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Folder of the parts inside the batch output directory.
pub const PART_DIR: &str = "parts";

/// Environment variables holding an array task's index, in the order they are tried: Slurm
/// job arrays, Kubernetes indexed jobs, AWS Batch array jobs.
pub const INDEX_VARIABLES: [&str; 3] =
    ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX", "AWS_BATCH_JOB_ARRAY_INDEX"];

/// The result of one job of a list, as written to its part file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobPart {
    /// The list file the job was taken from.
    pub list: String,
    /// Index of the job in the list (0-based).
    pub index: usize,
    /// Number of jobs in the list.
    pub jobs: usize,
    /// The job's row of the batch table.
    pub row: BatchRow,
}

fn io(file: &Path, what: &str, e: std::io::Error) -> ScenarioError {
    ScenarioError::Io { file: file.to_path_buf(), message: format!("{what}: {e}") }
}

/// The jobs of a list file: the paths it names, resolved against the list file's folder.
/// An empty list, or a named file that does not exist, is an error naming the list's line.
pub fn read_list(list: &Path) -> Result<Vec<PathBuf>, ScenarioError> {
    let text = std::fs::read_to_string(list).map_err(|e| io(list, "cannot read the job list", e))?;
    // A list in the current folder: its entries as written (`a.yaml`, not `./a.yaml`).
    let base = list.parent().unwrap_or(Path::new(""));
    let mut jobs = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let entry = line.split_once('#').map_or(line, |(a, _)| a).trim().trim_start_matches('\u{feff}');
        if entry.is_empty() {
            continue;
        }
        let p = Path::new(entry);
        let p = if p.is_absolute() { p.to_path_buf() } else { base.join(p) };
        if !p.is_file() {
            return Err(ScenarioError::Other(format!(
                "{}:{}: job {}: {} not found (paths are relative to the list file)",
                list.display(),
                i + 1,
                jobs.len(),
                p.display()
            )));
        }
        jobs.push(p);
    }
    if jobs.is_empty() {
        return Err(ScenarioError::Other(format!("{}: the job list names no scenario", list.display())));
    }
    Ok(jobs)
}

/// The array index from the environment: the first of [`INDEX_VARIABLES`] that is set, with
/// the variable's name. A set variable that is not a non-negative integer is an error.
pub fn index_from_env() -> Result<Option<(usize, &'static str)>, ScenarioError> {
    index_from(|v| std::env::var(v).ok())
}

/// [`index_from_env`] over any lookup (tests).
pub fn index_from(
    var: impl Fn(&str) -> Option<String>,
) -> Result<Option<(usize, &'static str)>, ScenarioError> {
    for name in INDEX_VARIABLES {
        if let Some(v) = var(name) {
            return v
                .trim()
                .parse::<usize>()
                .map(|i| Some((i, name)))
                .map_err(|_| ScenarioError::Other(format!("{name}={v:?} is not a job index (0, 1, 2, …)")));
        }
    }
    Ok(None)
}

/// Path of the part of job `index` in the batch output directory `out_dir`.
pub fn part_path(out_dir: &Path, index: usize) -> PathBuf {
    out_dir.join(PART_DIR).join(format!("part-{index:05}.json"))
}

/// Runs job `index` of the list `list` into `out_dir/<name>/` and writes its part
/// ([`part_path`]). A failing or untrusted run (unless `allow_degraded`) is reported in the
/// part's row, as [`crate::batch::run_batch_with`] does; errors are those of the list, the index
/// and the part file.
pub fn run_job(
    list: &Path,
    index: usize,
    out_dir: &Path,
    allow_degraded: bool,
) -> Result<JobPart, ScenarioError> {
    let jobs = read_list(list)?;
    if index >= jobs.len() {
        return Err(ScenarioError::Other(format!(
            "job index {index} out of range: {} holds {} jobs (0–{})",
            list.display(),
            jobs.len(),
            jobs.len() - 1
        )));
    }
    let names = output_names(&jobs);
    let row = run_one(&jobs[index], &out_dir.join(&names[index]), allow_degraded);
    let part = JobPart { list: list.display().to_string(), index, jobs: jobs.len(), row };
    let path = part_path(out_dir, index);
    // Written beside, then renamed: a merge never reads half a part.
    let tmp = path.with_extension(format!("json.tmp-{}", std::process::id()));
    write_summary_json(&tmp, &part)?;
    std::fs::rename(&tmp, &path).map_err(|e| io(&path, "cannot write the part", e))?;
    Ok(part)
}

/// Builds the batch report from the parts in `out_dir/parts/` and writes
/// `out_dir/batch_summary.json`. Every index of the list must have its part, all parts must
/// come from lists of the same length; otherwise an error lists what is missing. The report's
/// `threads` is the number of jobs, its wall time the sum of the jobs'.
pub fn merge_parts(out_dir: &Path) -> Result<BatchReport, ScenarioError> {
    let dir = out_dir.join(PART_DIR);
    let entries = std::fs::read_dir(&dir).map_err(|e| io(&dir, "cannot read the parts", e))?;
    let mut parts: Vec<JobPart> = Vec::new();
    for e in entries {
        let p = e.map_err(|e| io(&dir, "cannot read the parts", e))?.path();
        if p.extension().is_none_or(|x| x != "json") {
            continue;
        }
        let text = std::fs::read_to_string(&p).map_err(|e| io(&p, "cannot read the part", e))?;
        let part: JobPart = serde_json::from_str(&text)
            .map_err(|e| ScenarioError::Other(format!("{}: not a job part: {e}", p.display())))?;
        parts.push(part);
    }
    let Some(jobs) = parts.first().map(|p| p.jobs) else {
        return Err(ScenarioError::Other(format!("{}: no job part to merge", dir.display())));
    };
    if let Some(p) = parts.iter().find(|p| p.jobs != jobs) {
        return Err(ScenarioError::Other(format!(
            "{}: parts from different lists ({jobs} and {} jobs; part {} from {})",
            dir.display(),
            p.jobs,
            p.index,
            p.list
        )));
    }
    parts.sort_by_key(|p| p.index);
    parts.dedup_by_key(|p| p.index);
    let missing: Vec<String> = (0..jobs)
        .filter(|i| parts.binary_search_by_key(i, |p| p.index).is_err())
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() || parts.len() != jobs {
        return Err(ScenarioError::Other(format!(
            "{}: {} of {jobs} parts missing (indices {})",
            dir.display(),
            missing.len(),
            missing.join(", ")
        )));
    }
    let rows: Vec<BatchRow> = parts.into_iter().map(|p| p.row).collect();
    let summary_path = out_dir.join(BATCH_SUMMARY_FILE);
    let report = BatchReport {
        threads: jobs,
        wall_time_s: rows.iter().map(|r| r.wall_time_s).sum(),
        rows,
        summary_path: summary_path.display().to_string(),
    };
    write_summary_json(&summary_path, &report)?;
    Ok(report)
}

/// What `navfuse batch --list` did.
#[derive(Debug, Clone)]
pub enum ListRun {
    /// One job (an index was given, by `--index` or by the variable named).
    Job(JobPart, &'static str),
    /// The whole list, as `navfuse batch FILES…` does.
    All(BatchReport),
}

/// `navfuse batch --list LIST [--index N]`: job `index`, else the job of the array index in
/// the environment ([`index_from_env`]), else every job of the list on `threads` threads.
pub fn run_list(
    list: &Path,
    index: Option<usize>,
    out_dir: &Path,
    threads: Option<usize>,
    allow_degraded: bool,
) -> Result<ListRun, ScenarioError> {
    let index = match index {
        Some(i) => Some((i, "--index")),
        None => index_from_env()?,
    };
    match index {
        Some((i, from)) => Ok(ListRun::Job(run_job(list, i, out_dir, allow_degraded)?, from)),
        None => Ok(ListRun::All(crate::batch::run_batch_with(
            &read_list(list)?,
            out_dir,
            threads,
            allow_degraded,
        )?)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_list_skips_comments_and_resolves_against_its_folder() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("drives")).unwrap();
        for f in ["a.yaml", "b.yaml"] {
            std::fs::write(dir.path().join("drives").join(f), "").unwrap();
        }
        let list = dir.path().join("drives.txt");
        std::fs::write(&list, "# the fleet\n\ndrives/a.yaml   # first\n  drives/b.yaml\n").unwrap();
        let jobs = read_list(&list).unwrap();
        assert_eq!(jobs, [dir.path().join("drives/a.yaml"), dir.path().join("drives/b.yaml")]);
        std::fs::write(&list, "drives/a.yaml\ndrives/c.yaml\n").unwrap();
        let e = read_list(&list).unwrap_err().to_string();
        assert!(e.contains("drives.txt:2: job 1: ") && e.contains("c.yaml not found"), "{e}");
        std::fs::write(&list, "# nothing\n").unwrap();
        assert!(read_list(&list).unwrap_err().to_string().contains("names no scenario"));
    }

    #[test]
    fn the_index_comes_from_the_first_variable_set() {
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |n: &str| vars.iter().find(|v| v.0 == n).map(|v| v.1.to_string())
        };
        assert_eq!(index_from(env(&[])).unwrap(), None);
        assert_eq!(
            index_from(env(&[("JOB_COMPLETION_INDEX", "3")])).unwrap(),
            Some((3, "JOB_COMPLETION_INDEX"))
        );
        assert_eq!(
            index_from(env(&[("AWS_BATCH_JOB_ARRAY_INDEX", "7"), ("SLURM_ARRAY_TASK_ID", "2")])).unwrap(),
            Some((2, "SLURM_ARRAY_TASK_ID"))
        );
        let e = index_from(env(&[("SLURM_ARRAY_TASK_ID", "x")])).unwrap_err().to_string();
        assert!(e.contains("SLURM_ARRAY_TASK_ID=\"x\""), "{e}");
    }

    #[test]
    fn a_merge_names_the_missing_parts() {
        let dir = tempfile::tempdir().unwrap();
        // Parts written by hand: jobs 0 and 2 of 4.
        std::fs::create_dir_all(dir.path().join(PART_DIR)).unwrap();
        for i in [0, 2] {
            let row = BatchRow {
                name: format!("j{i}"),
                input: format!("j{i}.yaml"),
                output_dir: String::new(),
                epochs: 1,
                horizontal_rmse_m: None,
                vertical_rmse_m: None,
                gnss_horizontal_rmse_m: None,
                wall_time_s: 0.0,
                warnings: Vec::new(),
                error: None,
            };
            let part = JobPart { list: "l.txt".into(), index: i, jobs: 4, row };
            write_summary_json(&part_path(dir.path(), i), &part).unwrap();
        }
        let e = merge_parts(dir.path()).unwrap_err().to_string();
        assert!(e.contains("2 of 4 parts missing (indices 1, 3)"), "{e}");
    }
}

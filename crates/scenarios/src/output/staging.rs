//! Output folders that never lose a file: a run writes into a staging folder inside its output
//! folder, holds a lock on the folder while it runs, refuses to write over any of its inputs,
//! and moves its files into place only when it has completed.
//!
//! The life of an output folder `OUT` during a run ([`OutputStage`]):
//! 1. [`OutputStage::begin`] creates `OUT` if needed and refuses to start when any name the run
//!    may write there ([`RUN_OUTPUT_NAMES`], the lock file) is one of the run's inputs — compared
//!    as canonical paths (symbolic links followed) and, on Unix, as the same file (device and
//!    inode: hard links). Then it takes an exclusive lock ([`File::try_lock`]) on
//!    `OUT/.navfuse.lock`: a second run into the same folder fails at once, naming it. With the
//!    lock held it removes staging folders left by a run that was killed, and creates its own,
//!    `OUT/.navfuse-staging-<pid>-<n>/` (same file system as `OUT`, so the files move by rename).
//! 2. The run writes every file into the staging folder.
//! 3. On success, [`OutputStage::commit`] writes `summary.json` there too, then moves the files
//!    into `OUT`: it removes the old `summary.json` first and moves the new one last, so a
//!    folder with a `summary.json` always holds the solution files of that same run. A navfuse
//!    output name that this run did not write (e.g. `solution.csv` after `output.csv: false`) is
//!    removed, so nothing of an earlier run is left beside the new files. Each old file is
//!    unlinked before the new one is renamed to its name: ext4's `auto_da_alloc` treats a
//!    rename over an existing file like a truncate-and-rewrite and starts writing the new file
//!    out at once, the cost `writer::create_replacing` avoids (not measured separately here).
//! 4. On failure ([`OutputStage::fail`]), or if the stage is dropped, the staging folder is
//!    removed and `OUT` is exactly as before; the error says so.
//!
//! Symbolic links: files are created only inside the fresh staging folder and then renamed, so
//! nothing is ever written through a link. A symbolic link at an output name in `OUT` (e.g.
//! `OUT/solution.nav → elsewhere`) is **replaced** by the new file; its target is untouched
//! (unless the target is an input of the run: then the run is refused).
//!
//! The lock file `.navfuse.lock` stays in the folder (removing it would let a third run lock a
//! new file while a second still holds the old one); it is empty.

use super::inputs::InputHashing;
use super::{InputRecord, SUMMARY_FILE_NAME};
use super::{OutputError, CSV_FILE_NAME, IMU_ERR_FILE_NAME, NAV_FILE_NAME, STD_FILE_NAME};
use crate::error::ScenarioError;
use crate::load::LoadedScenario;
use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Every file name a run may write in its output folder (the summary last).
pub const RUN_OUTPUT_NAMES: [&str; 8] = [
    NAV_FILE_NAME,
    STD_FILE_NAME,
    CSV_FILE_NAME,
    IMU_ERR_FILE_NAME,
    crate::adaptive_noise::FILE_NAME,
    super::writer::SMOOTHED_NAV_FILE_NAME,
    super::writer::SMOOTHED_STD_FILE_NAME,
    SUMMARY_FILE_NAME,
];

/// Name of the lock file in an output folder.
pub const LOCK_FILE_NAME: &str = ".navfuse.lock";

/// Prefix of the staging folders (`.navfuse-staging-<pid>-<n>`).
pub const STAGING_PREFIX: &str = ".navfuse-staging-";

/// Staging folders made by this process (for unique names across threads).
static STAGES: AtomicU64 = AtomicU64::new(0);

/// One input file of a run: what it is (`"scenario"`, `"data.imu"`, …) and where.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputFile {
    /// The role, as the scenario names it (`scenario`, `data.imu`, `data.gnss`,
    /// `data.reference`, `data.speed`).
    pub role: String,
    /// The path as the run reads it.
    pub path: PathBuf,
}

/// An output folder being written by one run: locked, with its staging folder.
#[derive(Debug)]
pub struct OutputStage {
    dir: PathBuf,
    staging: PathBuf,
    /// Held for the life of the stage (the lock is released when the file is closed).
    _lock: File,
    /// Whether `dir` held navfuse outputs when the run started.
    had_outputs: bool,
    /// Set once the staging folder is gone (committed or removed).
    closed: bool,
}

fn io(path: &Path, source: std::io::Error) -> OutputError {
    OutputError::Io { path: path.to_path_buf(), source }
}

/// The identity of an existing file: its canonical path and, on Unix, (device, inode).
type Identity = (PathBuf, Option<(u64, u64)>);

/// The [`Identity`] of the file at `path`, if it exists.
fn identity(path: &Path) -> Option<Identity> {
    let canonical = std::fs::canonicalize(path).ok()?;
    #[cfg(unix)]
    let id = {
        use std::os::unix::fs::MetadataExt;
        std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
    };
    #[cfg(not(unix))]
    let id = None;
    Some((canonical, id))
}

/// Refuses when any of `names` in `dir` is (resolves to, or is a hard link of) one of `inputs`.
pub fn check_not_inputs(dir: &Path, names: &[&str], inputs: &[InputFile]) -> Result<(), OutputError> {
    let inputs: Vec<(&InputFile, Identity)> =
        inputs.iter().filter_map(|i| Some((i, identity(&i.path)?))).collect();
    for name in names {
        let out = dir.join(name);
        let Some((canonical, id)) = identity(&out) else { continue };
        if let Some((input, _)) =
            inputs.iter().find(|(_, (c, i))| *c == canonical || (id.is_some() && *i == id))
        {
            return Err(OutputError::OverwritesInput {
                output: out,
                input: input.path.clone(),
                role: input.role.clone(),
            });
        }
    }
    Ok(())
}

impl OutputStage {
    /// Prepares `dir` for a run whose inputs are `inputs`: creates it if needed, refuses an
    /// output name that is an input, locks it and creates the staging folder (module docs).
    pub fn begin(dir: &Path, inputs: &[InputFile]) -> Result<Self, OutputError> {
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        let mut names: Vec<&str> = RUN_OUTPUT_NAMES.to_vec();
        names.push(LOCK_FILE_NAME);
        check_not_inputs(dir, &names, inputs)?;

        let lock_path = dir.join(LOCK_FILE_NAME);
        if std::fs::symlink_metadata(&lock_path).is_ok_and(|m| !m.file_type().is_file()) {
            return Err(io(
                &lock_path,
                std::io::Error::other("the lock file is not a regular file (a link or a folder?); remove it"),
            ));
        }
        let lock = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&lock_path)
            .map_err(|e| io(&lock_path, e))?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(OutputError::InUse { dir: dir.to_path_buf(), lock: lock_path })
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(&lock_path, e)),
        }

        // With the lock held no other run uses a staging folder here: any is a leftover.
        if let Ok(entries) = std::fs::read_dir(dir) {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(STAGING_PREFIX)
                    && e.file_type().is_ok_and(|t| t.is_dir())
                {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
        let had_outputs = RUN_OUTPUT_NAMES.iter().any(|n| std::fs::symlink_metadata(dir.join(n)).is_ok());
        let n = STAGES.fetch_add(1, Ordering::Relaxed);
        let staging = dir.join(format!("{STAGING_PREFIX}{}-{n}", std::process::id()));
        std::fs::create_dir(&staging).map_err(|e| io(&staging, e))?;
        Ok(Self { dir: dir.to_path_buf(), staging, _lock: lock, had_outputs, closed: false })
    }

    /// The output folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The staging folder the run writes into.
    pub fn staging_dir(&self) -> &Path {
        &self.staging
    }

    /// Writes `summary.json` into the staging folder and moves the run's files (the names of
    /// `summary.output_files`) into the output folder, removing navfuse outputs of an earlier
    /// run that this one did not write (module docs, step 3).
    pub fn commit(mut self, summary: &impl StagedSummary) -> Result<(), OutputError> {
        super::write_summary_json(&self.staging.join(SUMMARY_FILE_NAME), summary)?;
        let remove_old = |name: &str| -> Result<(), OutputError> {
            let p = self.dir.join(name);
            match std::fs::symlink_metadata(&p) {
                Ok(m) if m.is_dir() => Err(io(&p, std::io::Error::other("is a folder, not a file"))),
                Ok(_) => match std::fs::remove_file(&p) {
                    Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io(&p, e)),
                    _ => Ok(()),
                },
                Err(_) => Ok(()),
            }
        };
        let move_in = |name: &str| -> Result<(), OutputError> {
            remove_old(name)?;
            let to = self.dir.join(name);
            std::fs::rename(self.staging.join(name), &to).map_err(|e| io(&to, e))
        };
        remove_old(SUMMARY_FILE_NAME)?;
        for name in RUN_OUTPUT_NAMES.iter().filter(|n| **n != SUMMARY_FILE_NAME) {
            if summary.output_files().iter().any(|f| f == name) {
                move_in(name)?;
            } else {
                remove_old(name)?;
            }
        }
        move_in(SUMMARY_FILE_NAME)?;
        self.closed = true;
        std::fs::remove_dir_all(&self.staging).map_err(|e| io(&self.staging, e))
    }

    /// Removes the staging folder and returns `error` saying that the previous outputs in the
    /// folder were left untouched (or that nothing was written, for a folder without outputs).
    pub fn fail(mut self, error: ScenarioError) -> ScenarioError {
        self.remove_staging();
        ScenarioError::Output(OutputError::RunFailed {
            dir: self.dir.clone(),
            had_outputs: self.had_outputs,
            source: Box::new(error),
        })
    }

    fn remove_staging(&mut self) {
        if !self.closed {
            self.closed = true;
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

/// What the staging needs of a run's summary (the run's `RunSummary` implements it; a trait so
/// that the output layer does not depend on the run pipeline): it is written as
/// `summary.json`, names the files the run wrote, and receives the inputs' records.
pub trait StagedSummary: serde::Serialize {
    /// Names of the files the run wrote in its (staging) folder.
    fn output_files(&self) -> &[String];
    /// Stores every input file's path, size and content hash.
    fn set_inputs(&mut self, inputs: Vec<InputRecord>);
}

impl Drop for OutputStage {
    fn drop(&mut self) {
        self.remove_staging();
    }
}

/// Runs `body` (a run writing into the folder it is given) with the output folder `out_dir`
/// staged: the inputs of `l` checked against the outputs and hashed on a thread of their own
/// (into [`RunSummary::inputs`](crate::RunSummary::inputs)), the folder locked, the files committed when `body`
/// succeeds, the staging folder removed when it fails (module docs).
pub fn staged_run<S: StagedSummary>(
    l: &LoadedScenario,
    out_dir: Option<PathBuf>,
    body: impl FnOnce(Option<PathBuf>) -> Result<S, ScenarioError>,
) -> Result<S, ScenarioError> {
    staged_run_except(l, out_dir, &[], body)
}

/// [`staged_run`] with the inputs of the roles `in_memory` (`data.imu`, …) left out: they are
/// tables in memory, not the scenario's files ([`crate::pipeline::inputs::MemoryInputs`]).
pub fn staged_run_except<S: StagedSummary>(
    l: &LoadedScenario,
    out_dir: Option<PathBuf>,
    in_memory: &[&str],
    body: impl FnOnce(Option<PathBuf>) -> Result<S, ScenarioError>,
) -> Result<S, ScenarioError> {
    let mut inputs = super::inputs::run_inputs(l);
    inputs.retain(|i| !in_memory.contains(&i.role.as_str()));
    let stage = out_dir.as_deref().map(|d| OutputStage::begin(d, &inputs)).transpose()?;
    let hashing = InputHashing::start(inputs);
    let result = body(stage.as_ref().map(|s| s.staging_dir().to_path_buf())).and_then(|mut summary| {
        summary.set_inputs(hashing.finish()?);
        Ok(summary)
    });
    match (result, stage) {
        (Ok(summary), Some(stage)) => stage.commit(&summary).map(|()| summary).map_err(Into::into),
        (Ok(summary), None) => Ok(summary),
        (Err(e), Some(stage)) => Err(stage.fail(e)),
        (Err(e), None) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(role: &str, path: PathBuf) -> InputFile {
        InputFile { role: role.into(), path }
    }

    #[test]
    fn an_input_at_an_output_name_is_refused_and_kept() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        std::fs::create_dir(&out).unwrap();
        let reference = out.join(NAV_FILE_NAME);
        std::fs::write(&reference, "reference\n").unwrap();
        let e = OutputStage::begin(&out, &[input("data.reference", reference.clone())]).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("data.reference") && msg.contains("solution.nav"), "{msg}");
        assert_eq!(std::fs::read_to_string(&reference).unwrap(), "reference\n");
        // Given through another path (`..`) it is still the same file.
        let other = dir.path().join("out/../out").join(NAV_FILE_NAME);
        assert!(OutputStage::begin(&out, &[input("data.reference", other)]).is_err());
        #[cfg(unix)]
        {
            // A hard link of an input and a symbolic link to one.
            let imu = dir.path().join("imu.txt");
            std::fs::write(&imu, "imu\n").unwrap();
            std::fs::hard_link(&imu, out.join(CSV_FILE_NAME)).unwrap();
            std::fs::remove_file(&reference).unwrap();
            assert!(OutputStage::begin(&out, &[input("data.imu", imu.clone())]).is_err());
            std::fs::remove_file(out.join(CSV_FILE_NAME)).unwrap();
            std::os::unix::fs::symlink(&imu, out.join(STD_FILE_NAME)).unwrap();
            assert!(OutputStage::begin(&out, &[input("data.imu", imu.clone())]).is_err());
            assert_eq!(std::fs::read_to_string(&imu).unwrap(), "imu\n");
        }
    }

    #[test]
    fn a_second_stage_on_a_locked_folder_fails_and_a_dropped_stage_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let a = OutputStage::begin(&out, &[]).unwrap();
        assert!(a.staging_dir().is_dir());
        let e = OutputStage::begin(&out, &[]).unwrap_err();
        assert!(matches!(e, OutputError::InUse { .. }), "{e}");
        assert!(e.to_string().contains(&out.display().to_string()), "{e}");
        let staging = a.staging_dir().to_path_buf();
        drop(a);
        assert!(!staging.exists());
        let b = OutputStage::begin(&out, &[]).unwrap();
        drop(b);
        let left: Vec<String> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(left, [LOCK_FILE_NAME]);
    }
}

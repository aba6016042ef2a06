//! Where the recorded drives are.
//!
//! The recorded drives (third-party data) are never part of the repository: they live in a
//! folder `shared/data/` beside the checkout (`../shared/data/` from the repository root), or
//! wherever the `NAVFUSE_DATA` environment variable (or the command line's `--data-dir`) points.
//! A scenario names a file of that folder with the placeholder `${NAVFUSE_DATA}`:
//!
//! ```yaml
//! imu: { format: text, path: "${NAVFUSE_DATA}/kingston2008-navinst/imu_10hz.txt", rate_hz: 10 }
//! ```
//!
//! The folder is found, in this order, from:
//! 1. [`set_data_dir`] (the command line's `--data-dir`);
//! 2. the `NAVFUSE_DATA` environment variable;
//! 3. `A/shared/data` for the nearest ancestor `A` of the given starting points (the scenario
//!    file, then the current directory) that has one;
//! 4. `../shared/data` beside the repository this crate was built from.
//!
//! ```
//! use data_location::{expand, DATA_ENV, PLACEHOLDER};
//! use std::path::Path;
//! let dir = tempfile::tempdir().unwrap();
//! std::fs::create_dir_all(dir.path().join("shared/data/drive")).unwrap();
//! std::fs::write(dir.path().join("shared/data/drive/imu.txt"), "").unwrap();
//! let scenario_dir = dir.path().join("project/scenarios");
//! std::fs::create_dir_all(&scenario_dir).unwrap();
//! # if std::env::var_os(DATA_ENV).is_none() {
//! let p = expand(Path::new(&format!("{PLACEHOLDER}/drive/imu.txt")), &[scenario_dir.as_path()]).unwrap();
//! assert_eq!(p, dir.path().join("shared/data/drive/imu.txt"));
//! # }
//! // A path without the placeholder is returned unchanged.
//! assert_eq!(expand(Path::new("imu.txt"), &[]).unwrap(), Path::new("imu.txt"));
//! ```

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::RwLock;

/// The environment variable that points to the folder of the recorded drives.
pub const DATA_ENV: &str = "NAVFUSE_DATA";
/// The placeholder a scenario path starts with to name a file of that folder.
pub const PLACEHOLDER: &str = "${NAVFUSE_DATA}";
/// Where the folder is by default, relative to the repository root.
pub const DEFAULT_RELATIVE: &str = "../shared/data";

static OVERRIDE: RwLock<Option<PathBuf>> = RwLock::new(None);

/// A recorded drive (or the folder of the drives) that is not where it was looked for.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DataLocationError {
    /// `NAVFUSE_DATA` or `--data-dir` names something that is not a folder.
    #[error("{source_name} = {}: not a folder (it must hold the recorded drives, e.g. kingston2008-navinst/)", .dir.display())]
    NotADirectory {
        /// `NAVFUSE_DATA` or `--data-dir`.
        source_name: &'static str,
        /// What it named.
        dir: PathBuf,
    },
    /// No folder of recorded drives was found at all.
    #[error("recorded drive {} not found: no {DEFAULT_RELATIVE} beside the repository; set {DATA_ENV} (or --data-dir) to the folder of the recorded drives", .wanted.display())]
    NoDataDir {
        /// The path as written, with the placeholder.
        wanted: PathBuf,
    },
    /// The folder was found but the file is not in it.
    #[error("recorded drive file {} not found (data folder from {found_by}); set {DATA_ENV} (or --data-dir) to the folder of the recorded drives", .path.display())]
    Missing {
        /// The expanded path.
        path: PathBuf,
        /// How the data folder was found.
        found_by: String,
    },
}

/// Sets the data folder for this process (the command line's `--data-dir`); it takes
/// precedence over `NAVFUSE_DATA`.
pub fn set_data_dir(dir: impl Into<PathBuf>) {
    if let Ok(mut g) = OVERRIDE.write() {
        *g = Some(dir.into());
    }
}

/// The folder of the recorded drives and how it was found, or `None` when there is none.
///
/// `near` are the starting points of the ancestor search (a scenario file or its folder, the
/// current directory); see the crate documentation for the order.
pub fn data_dir(near: &[&Path]) -> Result<Option<(PathBuf, String)>, DataLocationError> {
    let set = OVERRIDE.read().ok().and_then(|g| g.clone());
    if let Some(d) = set {
        return if d.is_dir() {
            Ok(Some((d, "--data-dir".into())))
        } else {
            Err(DataLocationError::NotADirectory { source_name: "--data-dir", dir: d })
        };
    }
    if let Some(d) = std::env::var_os(DATA_ENV).filter(|v| !v.is_empty()) {
        let d = PathBuf::from(d);
        return if d.is_dir() {
            Ok(Some((d, DATA_ENV.into())))
        } else {
            Err(DataLocationError::NotADirectory { source_name: DATA_ENV, dir: d })
        };
    }
    let cwd = std::env::current_dir().ok();
    let starts = near.iter().map(|p| p.to_path_buf()).chain(cwd);
    for start in starts {
        let start = std::fs::canonicalize(&start).unwrap_or(start);
        for a in start.ancestors() {
            let d = a.join("shared").join("data");
            if d.is_dir() {
                return Ok(Some((d, format!("the ancestor {} of {}", a.display(), start.display()))));
            }
        }
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(DEFAULT_RELATIVE);
    if built.is_dir() {
        let d = std::fs::canonicalize(&built).unwrap_or(built);
        return Ok(Some((d, "the repository navfuse was built from".into())));
    }
    Ok(None)
}

/// Expands a leading [`PLACEHOLDER`] of `path` to the data folder and checks that the file is
/// there; any other path is returned unchanged.
pub fn expand(path: &Path, near: &[&Path]) -> Result<PathBuf, DataLocationError> {
    let Some(rest) = strip_placeholder(path) else {
        return Ok(path.to_path_buf());
    };
    let Some((dir, found_by)) = data_dir(near)? else {
        return Err(DataLocationError::NoDataDir { wanted: path.to_path_buf() });
    };
    let full = dir.join(rest);
    if full.exists() {
        Ok(full)
    } else {
        Err(DataLocationError::Missing { path: full, found_by })
    }
}

/// The part after a leading `${NAVFUSE_DATA}/`, if the path starts with it.
pub fn strip_placeholder(path: &Path) -> Option<PathBuf> {
    let s = path.to_str()?;
    let rest = s.strip_prefix(PLACEHOLDER)?;
    Some(PathBuf::from(rest.trim_start_matches(['/', '\\'])))
}

/// For tests: the folder of the recorded drive `name` (e.g. `"kingston2008-navinst"`), or
/// `None` after printing (uncaptured, to the test's standard error) that the test was skipped
/// and why. Under `CI=true` a missing drive is a failure instead: CI always has the data.
///
/// # Panics
/// Under `CI=true` when the drive is missing.
pub fn drive_for_test(name: &str) -> Option<PathBuf> {
    let cwd = std::env::current_dir().unwrap_or_else(|_| PathBuf::from("."));
    let why = match data_dir(&[cwd.as_path()]) {
        Ok(Some((d, _))) if d.join(name).is_dir() => return Some(d.join(name)),
        Ok(Some((d, by))) => format!("{} not found (data folder from {by})", d.join(name).display()),
        Ok(None) => format!("no {DEFAULT_RELATIVE} beside the repository and {DATA_ENV} unset"),
        Err(e) => e.to_string(),
    };
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("recorded drive {name} is required under CI=true: {why}");
    }
    let thread = std::thread::current();
    let test = thread.name().unwrap_or("test");
    // Written to the raw standard error so that `cargo test` shows it although the test passes.
    let _ = writeln!(std::io::stderr(), "skipped {test}: recorded drive {name}: {why}");
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placeholder_is_stripped_with_either_separator() {
        assert_eq!(strip_placeholder(Path::new("${NAVFUSE_DATA}/a/b.txt")), Some(PathBuf::from("a/b.txt")));
        assert_eq!(strip_placeholder(Path::new("${NAVFUSE_DATA}\\a")), Some(PathBuf::from("a")));
        assert_eq!(strip_placeholder(Path::new("data/a")), None);
        assert_eq!(strip_placeholder(Path::new("x/${NAVFUSE_DATA}/a")), None);
    }

    #[test]
    fn missing_file_names_path_and_variable() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(dir.path().join("shared/data")).unwrap();
        let sc = dir.path().join("repo/scenarios");
        std::fs::create_dir_all(&sc).unwrap();
        if std::env::var_os(DATA_ENV).is_some() {
            return; // the environment decides the folder; the ancestor search is not reached
        }
        let e = expand(Path::new("${NAVFUSE_DATA}/nope/imu.txt"), &[sc.as_path()]).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("nope/imu.txt") && msg.contains(DATA_ENV), "{msg}");
        assert_eq!(msg.lines().count(), 1);
    }
}

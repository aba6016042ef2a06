//! The inputs of a run as `summary.json` records them: path, size and a content hash, so that a
//! result can be traced to the exact data it came from.
//!
//! The hash is XXH3-128 (`xxhash-rust`): not cryptographic (it detects a changed or different
//! file, not a forged one), and fast — 128 KiB reads into one reused buffer; the 1 h / 200 Hz
//! IMU file of the full-job bench (≈ 90 MB) costs about as much as reading it from the page
//! cache. The hashes are computed on a thread of their own while the run reads and filters
//! ([`InputHashing`]), so they add CPU time but not wall time when a core is free.

use super::staging::InputFile;
use super::OutputError;
use crate::load::LoadedScenario;
use serde::Serialize;
use std::io::Read;
use std::path::Path;
use std::thread::JoinHandle;
use xxhash_rust::xxh3::Xxh3;

/// Prefix of [`InputRecord::hash`]: the hash function.
pub const HASH_PREFIX: &str = "xxh3-128:";

/// Bytes read at a time when hashing (128 KiB: small beside the run's 1 MiB of write buffers; the
/// 700 reads of a 90 MB file cost nothing measurable).
const READ_BYTES: usize = 1 << 17;

/// One input file as recorded in `summary.json`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct InputRecord {
    /// What the file is: `scenario` (the scenario or KF-GINS configuration), `data.imu`,
    /// `data.gnss`, `data.reference`, `data.speed`.
    pub role: String,
    /// The path as the run read it.
    pub path: String,
    /// Size in bytes.
    pub size_bytes: u64,
    /// Content hash, `xxh3-128:` then 32 lowercase hex digits (XXH3 128-bit, seed 0).
    pub hash: String,
}

/// The input files of a loaded scenario, in the order scenario, IMU, GNSS, reference, speed.
/// A scenario given as text (not a file: `parse_scenario`, the Python package) is not recorded.
pub fn run_inputs(l: &LoadedScenario) -> Vec<InputFile> {
    let d = &l.scenario.data;
    let mut v = Vec::with_capacity(5);
    if l.path.is_file() {
        v.push(InputFile { role: "scenario".into(), path: l.path.clone() });
    }
    v.push(InputFile { role: "data.imu".into(), path: l.resolve(&d.imu.path) });
    let mut push = |role: &str, p: Option<&Path>| {
        if let Some(p) = p {
            v.push(InputFile { role: role.into(), path: l.resolve(p) });
        }
    };
    push("data.gnss", d.gnss.as_ref().map(|s| s.path.as_path()));
    push("data.reference", d.reference.as_ref().map(|s| s.path.as_path()));
    push("data.speed", d.speed.as_ref().map(|s| s.path.as_path()));
    v
}

/// The size and XXH3-128 of the file at `path`.
pub fn hash_file(path: &Path) -> std::io::Result<(u64, u128)> {
    let mut f = std::fs::File::open(path)?;
    let mut buf = vec![0u8; READ_BYTES];
    let mut h = Xxh3::new();
    let mut size = 0u64;
    loop {
        match f.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => {
                h.update(&buf[..n]);
                size += n as u64;
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok((size, h.digest128()))
}

/// The record of one input.
pub fn record(input: &InputFile) -> Result<InputRecord, OutputError> {
    let (size_bytes, h) =
        hash_file(&input.path).map_err(|source| OutputError::Io { path: input.path.clone(), source })?;
    Ok(InputRecord {
        role: input.role.clone(),
        path: input.path.display().to_string(),
        size_bytes,
        hash: format!("{HASH_PREFIX}{h:032x}"),
    })
}

/// The records of a run's inputs, computed on a thread of their own.
pub struct InputHashing(JoinHandle<Result<Vec<InputRecord>, OutputError>>);

impl InputHashing {
    /// Starts hashing `inputs`.
    pub fn start(inputs: Vec<InputFile>) -> Self {
        Self(std::thread::spawn(move || inputs.iter().map(record).collect()))
    }

    /// Waits for the records.
    pub fn finish(self) -> Result<Vec<InputRecord>, OutputError> {
        self.0.join().unwrap_or_else(|_| {
            Err(OutputError::Io {
                path: Default::default(),
                source: std::io::Error::other("the input hashing thread panicked"),
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn record_has_the_size_and_the_xxh3_128_of_the_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("imu.txt");
        // More than one read buffer, not a multiple of it.
        let text: Vec<u8> = (0..(READ_BYTES + 12_345)).map(|i| b"0123456789 \n"[i % 12]).collect();
        std::fs::write(&p, &text).unwrap();
        let r = record(&InputFile { role: "data.imu".into(), path: p.clone() }).unwrap();
        assert_eq!(r.size_bytes, text.len() as u64);
        assert_eq!(r.hash, format!("{HASH_PREFIX}{:032x}", xxhash_rust::xxh3::xxh3_128(&text)));
        assert_eq!(r.hash.len(), HASH_PREFIX.len() + 32);
        // The XXH3-128 of the empty input (the reference implementation's test vector).
        std::fs::write(&p, b"").unwrap();
        let e = record(&InputFile { role: "data.imu".into(), path: p }).unwrap();
        assert_eq!(e.size_bytes, 0);
        assert_eq!(e.hash, format!("{HASH_PREFIX}99aa06d3014798d86001c324468d497f"));
    }
}

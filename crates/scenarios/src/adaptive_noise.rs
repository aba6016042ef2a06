//! `adaptive_noise.csv`: the R scale and robust weight of every decorated measurement
//! (`robust:` / `adaptive:` beside a measurement, `measurements::decorators`) at each of its
//! tested updates. Written only when a scenario decorates a measurement: without decorators
//! the outputs are those of a plain run, byte for byte.
//!
//! Columns: `t_s,measurement,component,accepted,nis,r_scale,weight` (one row per component and
//! update; `r_scale` multiplies the measurement's own variance, `weight` divides it). With
//! `imu_model.adaptive_q` the file also holds, after the measurements' rows, one row per
//! adapted block and sample with `measurement` = [`Q_NAME`], `component` the block's name
//! (`velocity`, `gyro_bias`, …), `accepted` 1, `nis` empty, `r_scale` the block's Q scale and
//! `weight` 1.

use crate::error::ScenarioError;
use ins_models::adaptive_q::{QBlock, QSample};
use measurements::decorators::NoiseLog;
use measurements::InsMeasurement;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The file name.
pub const FILE_NAME: &str = "adaptive_noise.csv";

/// The `measurement` of the process-noise rows (and of its entry in `plugin_reports`).
pub const Q_NAME: &str = "imu_model.adaptive_q";

/// The records of the decorated measurements among `plugins` (asking turns them on); empty
/// when none is decorated.
pub fn logs_of(plugins: &[Box<dyn InsMeasurement>]) -> Vec<NoiseLog> {
    plugins.iter().filter_map(|m| m.noise_log()).collect()
}

/// The adapted blocks of `imu_model.adaptive_q` and their samples over time.
pub type QLog = (Vec<QBlock>, Vec<QSample>);

/// Writes `adaptive_noise.csv` into `dir` from `logs` and the process-noise log `q`
/// (nothing when both are absent); returns the file's path when it wrote one.
pub fn write(dir: &Path, logs: &[NoiseLog], q: Option<&QLog>) -> Result<Option<PathBuf>, ScenarioError> {
    if logs.is_empty() && q.is_none() {
        return Ok(None);
    }
    let path = dir.join(FILE_NAME);
    let io = |e: std::io::Error| ScenarioError::Io { file: path.clone(), message: e.to_string() };
    let mut f = std::io::BufWriter::new(std::fs::File::create(&path).map_err(io)?);
    writeln!(f, "t_s,measurement,component,accepted,nis,r_scale,weight").map_err(io)?;
    for log in logs {
        let d = log.snapshot();
        for row in &d.rows {
            for (i, (s, w)) in row.scale.iter().zip(&row.weight).enumerate() {
                writeln!(
                    f,
                    "{:.3},{},{},{},{:.4},{:.6e},{:.6e}",
                    row.t_s,
                    d.measurement,
                    i,
                    u8::from(row.accepted),
                    row.nis,
                    s,
                    w
                )
                .map_err(io)?;
            }
        }
    }
    if let Some((blocks, samples)) = q {
        for row in samples {
            for b in blocks {
                let s = row.scale[b.index()];
                writeln!(f, "{:.3},{Q_NAME},{},1,,{:.6e},1", row.t_s, b.name(), s).map_err(io)?;
            }
        }
    }
    f.flush().map_err(io)?;
    Ok(Some(path))
}

//! The solution writers as an epoch observer: every `output.every_n_epochs`-th epoch into the
//! `.nav`, `_STD`, `IMU_ERR` and CSV files ([`crate::output::SolutionWriter`]), or into the
//! solution's columns in memory ([`crate::output::SolutionWriter::in_memory`]).
//!
//! In the smoothed pass ([`super::smoothing`]) the same observer writes the smoothed epochs
//! ([`Epoch::forward`] set): the `.nav` and `_STD` lines of the smoothed solution, and the CSV
//! line of the forward solution with the smoothed columns beside it
//! ([`SolutionWriter::write_smoothed`]). The forward state of a smoothed epoch is restored
//! from the smoother's records, which do not keep the static detector's flag: the `static`
//! column of a smoothed run's CSV is empty.

use super::{Epoch, EpochObserver, Findings, PassEnd};
use crate::error::ScenarioError;
use crate::output::{SolutionRecord, SolutionWriter};
use crate::pipeline::summary::SUMMARY_FILE_NAME;
use ins_models::rotation::quaternion_to_euler;
use ins_models::state::InsState;

/// Writes the solution records.
pub struct SolutionObserver {
    writer: SolutionWriter,
    /// Write every this many epochs.
    every: u64,
    /// GPS week written in the records.
    gps_week: u32,
    /// The estimated IMU errors and extra states of the record (reused buffer).
    extra: Vec<f64>,
    /// The forward solution's, in the smoothed pass.
    extra_forward: Vec<f64>,
}

impl SolutionObserver {
    /// The writer, writing every `every`-th epoch with `gps_week`.
    pub fn new(writer: SolutionWriter, every: u64, gps_week: u32, dim: usize) -> Self {
        Self {
            writer,
            every,
            gps_week,
            extra: Vec::with_capacity(dim),
            extra_forward: Vec::with_capacity(dim),
        }
    }
}

impl EpochObserver for SolutionObserver {
    fn on_epoch(&mut self, e: &Epoch<'_>) -> Result<(), ScenarioError> {
        if !e.count.is_multiple_of(self.every) {
            return Ok(());
        }
        let x = e.state;
        extra_values_into(x, &mut self.extra);
        let rec = SolutionRecord {
            t_s: e.t_s,
            gps_week: self.gps_week,
            pva: &x.pva,
            rpy_rad: *e.rpy_rad,
            extra_values: &self.extra,
            sigma: e.sigma,
            is_static: x.aux.is_static,
        };
        match &e.forward {
            None => self.writer.write(&rec)?,
            // The forward record is read by the CSV line only: without one, the smoothed
            // epoch's `.nav` and `_STD` lines alone (the forward attitude not converted).
            Some(_) if !self.writer.has_csv() => {
                self.writer.write(&SolutionRecord { is_static: None, ..rec })?
            }
            Some(f) => {
                extra_values_into(f.state, &mut self.extra_forward);
                let forward = SolutionRecord {
                    pva: &f.state.pva,
                    rpy_rad: quaternion_to_euler(&f.state.pva.q_bn),
                    extra_values: &self.extra_forward,
                    sigma: f.sigma,
                    is_static: None,
                    ..rec
                };
                self.writer.write_smoothed(&SolutionRecord { is_static: None, ..rec }, &forward)?;
            }
        }
        Ok(())
    }

    fn finish(self: Box<Self>, _end: &PassEnd<'_>, findings: &mut Findings) -> Result<(), ScenarioError> {
        if self.writer.is_in_memory() {
            findings.solution = Some(self.writer.finish_table()?);
            return Ok(());
        }
        let paths = self.writer.finish()?;
        findings.output_files = [Some(paths.nav), Some(paths.std), paths.imu_err, paths.csv]
            .into_iter()
            .flatten()
            .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .chain(std::iter::once(SUMMARY_FILE_NAME.to_string()))
            .collect();
        Ok(())
    }
}

/// The estimated IMU errors (of the blocks present) and the extra states' values, in layout
/// order.
pub(crate) fn extra_values_into(x: &InsState, out: &mut Vec<f64>) {
    out.clear();
    let e = &x.imu_errors;
    let b = &x.blocks;
    for (present, v) in [
        (b.gyro_bias.is_some(), e.gyro_bias_radps),
        (b.accel_bias.is_some(), e.accel_bias_mps2),
        (b.gyro_scale.is_some(), e.gyro_scale),
        (b.accel_scale.is_some(), e.accel_scale),
    ] {
        if present {
            out.extend_from_slice(v.as_slice());
        }
    }
    for v in &x.extra.values {
        out.extend_from_slice(v);
    }
}

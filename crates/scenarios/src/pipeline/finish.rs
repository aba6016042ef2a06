//! Stage 3 of a run: the epoch observers' findings and the filter's statistics assembled into
//! the [`RunSummary`] ([`super`]).

use super::build::Built;
use super::forward::Pass;
use super::{Findings, PassEnd};
use crate::error::ScenarioError;
use crate::load::LoadedScenario;
use crate::pipeline::summary::{
    FinalImuErrors, PluginReport, RunObservers, RunSummary, DEG_PER_H, MGAL, PPM,
};
use ins_models::adaptive_q::AdaptiveQ;
use nalgebra::Vector3;
use std::path::PathBuf;
use std::time::Instant;

/// The summary of the run `b` after its forward pass `pass`, and the observers detached from
/// the filter; `out_dir` is the output folder named in the summary, `wall` the start of the run.
pub fn finish(
    l: &LoadedScenario,
    b: Built,
    pass: Pass,
    out_dir: Option<PathBuf>,
    wall: Instant,
    memory: &crate::pipeline::inputs::MemoryRun,
) -> Result<(RunSummary, RunObservers), ScenarioError> {
    let Built {
        mut filter,
        imu,
        imu_path,
        init_report,
        t0_s,
        static_stage,
        gaps,
        observers,
        mut warnings,
        gnss_fixes,
        gnss_fixes_removed,
        smoothing,
        noise_logs,
        ..
    } = b;
    warnings.extend(imu.warnings().iter().map(|w| w.to_string()));
    let (imu_gaps, gap_warnings) = gaps.finish();
    warnings.extend(gap_warnings);
    warnings.extend(crate::imu_gaps::reset_warnings(filter.resets()));
    // The two-filter smoother's backward filter continues with the forward detector's
    // configuration (a self-configuring detector learnt its thresholds on this drive).
    let forward_detector = static_stage.as_ref().map(|s| s.detector().clone());
    let static_detection = static_stage.map(|s| {
        let (detection, w) = s.finish();
        warnings.extend(w);
        detection
    });
    if pass.epochs == 0 {
        return Err(ScenarioError::Other(format!(
            "{}: no IMU epoch to process after the first",
            imu_path.display()
        )));
    }
    let mut found = Findings::default();
    let end = PassEnd { filter: &filter, t0_s, t_last_s: pass.t_last_s };
    for o in observers {
        o.finish(&end, &mut found)?;
    }
    let integrity = found.integrity.ok_or_else(|| ScenarioError::Other("no integrity monitor".into()))?;
    let sc = &l.scenario;
    let x = filter.state();
    let e = &x.imu_errors;
    let k = |v: Vector3<f64>, s: f64| [v.x / s, v.y / s, v.z / s];
    let mut summary = RunSummary {
        name: sc.name.clone().unwrap_or_else(|| {
            l.path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
        }),
        scenario: l.path.display().to_string(),
        time_span_s: (t0_s, pass.t_last_s),
        imu_epochs: pass.epochs,
        layout: filter.layout().to_string(),
        measurements: filter.stats(),
        gnss_fixes,
        initialisation: init_report,
        static_detection,
        outages: found.outages,
        gnss_fixes_removed,
        navfuse: found.navfuse,
        gnss_alone: found.gnss_alone,
        imu_gaps,
        gate_resets: filter.resets().to_vec(),
        warnings,
        integrity,
        wall_time_s: wall.elapsed().as_secs_f64(),
        output_dir: out_dir.as_ref().map(|d| d.display().to_string()),
        output_files: found.output_files,
        inputs: Vec::new(),
        final_imu_errors: FinalImuErrors {
            gyro_bias_deg_per_h: k(e.gyro_bias_radps, DEG_PER_H),
            accel_bias_mgal: k(e.accel_bias_mps2, MGAL),
            gyro_scale_ppm: k(e.gyro_scale, PPM),
            accel_scale_ppm: k(e.accel_scale, PPM),
        },
        plugin_reports: filter
            .reports()
            .into_iter()
            .map(|(measurement, report)| PluginReport { measurement, report })
            .collect(),
        smoothed: None,
        solution: found.solution,
    };
    // The adaptive process noise: its report beside the plug-ins' and its samples for
    // adaptive_noise.csv (the observer is the run's own, not given back).
    let q_log = filter.observer::<AdaptiveQ>().map(|a| {
        summary
            .plugin_reports
            .push(PluginReport { measurement: crate::adaptive_noise::Q_NAME.into(), report: a.report() });
        (a.blocks(), a.history().to_vec())
    });
    // An adapted R or Q held at a bound (after the adaptive Q's report is in).
    let reports = summary.plugin_reports.iter().map(|r| (r.measurement.as_str(), &r.report));
    let bound_warnings = crate::adaptive_bounds::bound_warnings(reports);
    summary.warnings.extend(bound_warnings);
    let filter_observers: RunObservers = filter
        .take_observers()
        .into_iter()
        .filter(|o| !(o.as_ref() as &dyn std::any::Any).is::<AdaptiveQ>())
        .collect();
    let smooth_ctx = crate::pipeline::smoothing::SmoothContext {
        filter: &filter,
        blocks: &smoothing.blocks,
        columns: crate::pipeline::summary::state_columns(filter.layout()),
        write_dir: smoothing.write_dir.as_deref(),
        csv: sc.output.csv,
        gps_week: sc.gps_week,
        reference: &smoothing.reference,
        windows: &smoothing.windows,
        every: sc.output.every_n_epochs as u64,
        span_s: (t0_s, pass.t_last_s),
        l,
        memory,
        detector: forward_detector,
        imu: smoothing.imu,
    };
    let (smoothed, back, smoothed_files) = crate::pipeline::smoothing::finish(filter_observers, smooth_ctx)?;
    // The smoothed solution's trust folds into the run's integrity verdict (exit code).
    if let Some(c) = smoothed.as_ref().and_then(|s| s.cause.clone()) {
        if summary.integrity.cause.is_none() {
            summary.integrity.trusted = false;
            summary.integrity.cause = Some(c);
        }
    }
    summary.smoothed = smoothed;
    if !smoothed_files.is_empty() {
        // Before the summary, which the writer lists last.
        let at = summary.output_files.len().saturating_sub(1);
        summary.output_files.splice(at..at, smoothed_files);
    }
    if let Some(d) = &smoothing.write_dir {
        if crate::adaptive_noise::write(d, &noise_logs, q_log.as_ref())?.is_some() {
            summary.output_files.push(crate::adaptive_noise::FILE_NAME.to_string());
        }
    }
    Ok((summary, back))
}

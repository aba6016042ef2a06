//! The run pipeline: readers (the IMU, GNSS and speed files streamed, see [`crate::streams`]) →
//! filter (mechanization, propagation, measurement plug-ins) → writers and evaluation. One IMU
//! epoch is processed without heap allocation: the IMU, GNSS and speed readers reuse their line
//! buffers, the filter works on preallocated matrices, the writers format into reused buffers
//! and the evaluator keeps only the previous epoch.

use crate::error::ScenarioError;
use crate::evaluation::{gnss_alone, Evaluator, Metrics};
use crate::initialisation::{initialise, GnssPrefix, InitialisationReport};
use crate::integrity::{IntegrityMonitor, IntegrityReport};
use crate::load::LoadedScenario;
use crate::outages::{OutageEvaluator, OutageReport, OutageSchedule};
use crate::output::{
    BlockColumns, InputRecord, OutputUnit, SolutionRecord, SolutionWriter, StateColumns, WriterOptions,
};
use crate::readers::{load_reference, GnssReader, ImuReader};
use crate::schema::ImuModelConfig;
use crate::streams::{
    count_outages, gnss_series, gnss_std_use, scan_gnss, scan_speed, speed_series, GnssScan, OutageCount,
};
use estimator_core::{Filter, FilterObserver, FilterOptions, MeasurementStats, StateLayout};
use ins_models::earth::gravity;
use ins_models::process::{ImuNoise, InsProcess};
use ins_models::rotation::quaternion_to_euler;
use ins_models::state::{names, ExtraBlockSpec, ExtraStates, ImuErrorBlocks, ImuErrors, InsBlocks, InsState};
use ins_models::static_detector::self_configuring::ZeroVelocityDetector;
use ins_models::static_detector::{precision_recall, StaticStatsBuilder};
use ins_models::{GnssFix, ReferencePoint};
use measurements::{SensorData, Series};
use nalgebra::{DMatrix, Vector3};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// The unit factors (degrees, deg/√h, m/s/√h, deg/h, mGal, ppm → SI), defined once in
/// [`ins_models::units`].
pub use ins_models::units::{DEG, DEG_PER_H, DEG_PER_SQRT_H, MGAL, MPS_PER_SQRT_H, PPM};

/// Options of one run.
#[derive(Default)]
pub struct RunOptions {
    /// Output directory (overrides the scenario's `output.dir`); `None` and no scenario
    /// directory: nothing is written.
    pub out_dir: Option<PathBuf>,
    /// Called now and then with the fraction done (0–1), for a progress bar.
    pub progress: Option<Box<dyn FnMut(f64)>>,
    /// GNSS outages overriding the scenario's `gnss_outages`.
    pub gnss_outages: Option<OutageSchedule>,
}

/// What a run did, written to `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// Scenario name.
    pub name: String,
    /// Scenario file.
    pub scenario: String,
    /// First and last processed IMU epoch (s).
    pub time_span_s: (f64, f64),
    /// IMU epochs processed.
    pub imu_epochs: u64,
    /// Error-state layout, e.g. "21 states: pos[0..3] …".
    pub layout: String,
    /// Counts and NIS statistics per measurement.
    pub measurements: Vec<MeasurementStats>,
    /// GNSS fixes read.
    pub gnss_fixes: usize,
    /// How the state was initialised.
    pub initialisation: InitialisationReport,
    /// Static detector decisions and their score against the reference speed.
    pub static_detection: Option<StaticDetection>,
    /// Accuracy of the solution against the reference, if one is given.
    pub navfuse: Option<Metrics>,
    /// Accuracy of the GNSS alone against the reference, if both are given.
    pub gnss_alone: Option<Metrics>,
    /// GNSS outages applied and the drift inside each (when a reference is given).
    pub outages: Option<OutageReport>,
    /// GNSS fixes removed by the outages.
    pub gnss_fixes_removed: usize,
    /// IMU gaps and what was done over each (see [`crate::imu_gaps`]).
    pub imu_gaps: Vec<crate::imu_gaps::ImuGapRecord>,
    /// Re-acquisitions of gated measurements (the filter was wrong, see
    /// [`estimator_core::reacquire`]).
    pub gate_resets: Vec<estimator_core::GateReset>,
    /// Warnings from the readers and the run.
    pub warnings: Vec<String>,
    /// The integrity monitor's verdict: rejected shares, NIS, solution–GNSS disagreement,
    /// covariance health, degraded stretches ([`crate::integrity`]).
    pub integrity: IntegrityReport,
    /// Wall-clock time of the run (s).
    pub wall_time_s: f64,
    /// Output directory, if outputs were written.
    pub output_dir: Option<String>,
    /// Names of the files written in it.
    pub output_files: Vec<String>,
    /// Every input file: path, size and content hash.
    pub inputs: Vec<InputRecord>,
    /// Final estimated IMU errors (deg/h, mGal, ppm, ppm).
    pub final_imu_errors: FinalImuErrors,
    /// What the measurement plug-ins report at the end of the run
    /// ([`estimator_core::Measurement::report`]), in the order of `measurements` (absent from
    /// `summary.json` when no plug-in reports anything).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub plugin_reports: Vec<PluginReport>,
    /// The smoothed solution's scores, when smoothing is on ([`crate::smoothing`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub smoothed: Option<crate::smoothing::SmoothedSummary>,
}

impl crate::output::staging::StagedSummary for RunSummary {
    fn output_files(&self) -> &[String] {
        &self.output_files
    }
    fn set_inputs(&mut self, inputs: Vec<InputRecord>) {
        self.inputs = inputs;
    }
}

/// One plug-in's end-of-run report.
#[derive(Debug, Clone, Serialize)]
pub struct PluginReport {
    /// Measurement name.
    pub measurement: String,
    /// What it reported.
    pub report: serde_json::Value,
}

/// Observers attached to a run's filter ([`run_observed`]).
pub type RunObservers = Vec<Box<dyn FilterObserver<InsState>>>;

/// File name of the run summary written in the output directory (defined with the other output
/// file names in [`crate::output`]).
pub use crate::output::SUMMARY_FILE_NAME;

/// Reference speed below which an epoch counts as static when scoring the detector (m/s).
pub const STATIC_SPEED_MPS: f64 = 0.05;

/// The static detector's decisions over a run.
#[derive(Debug, Clone, Serialize)]
pub struct StaticDetection {
    /// Share of IMU epochs decided static.
    pub static_share: f64,
    /// Number of static segments.
    pub segments: usize,
    /// IMU epochs decided static.
    pub static_epochs: u64,
    /// Precision against the reference (speed < 0.05 m/s = static): the share of static
    /// decisions that are static in the reference.
    pub precision_vs_reference: Option<f64>,
    /// Recall against the reference: the share of reference-static epochs found.
    pub recall_vs_reference: Option<f64>,
    /// Reference epochs scored.
    pub reference_epochs_scored: usize,
}

/// Final IMU error estimates in the usual units.
#[derive(Debug, Clone, Serialize)]
pub struct FinalImuErrors {
    /// Gyro bias (deg/h).
    pub gyro_bias_deg_per_h: [f64; 3],
    /// Accelerometer bias (mGal).
    pub accel_bias_mgal: [f64; 3],
    /// Gyro scale factor (ppm).
    pub gyro_scale_ppm: [f64; 3],
    /// Accelerometer scale factor (ppm).
    pub accel_scale_ppm: [f64; 3],
}

/// The IMU noise of the scenario in SI units.
pub fn imu_noise(m: &ImuModelConfig) -> ImuNoise {
    let v = |a: [f64; 3], k: f64| Vector3::from(a) * k;
    let tau = m.corr_time_h * 3600.0;
    ImuNoise {
        arw_rad_per_sqrt_s: v(m.arw_deg_per_sqrt_h, DEG_PER_SQRT_H),
        vrw_mps_per_sqrt_s: v(m.vrw_m_per_s_per_sqrt_h, MPS_PER_SQRT_H),
        gyro_bias_std_radps: v(m.gyro_bias_std_deg_per_h, DEG_PER_H),
        accel_bias_std_mps2: v(m.accel_bias_std_mgal, MGAL),
        gyro_scale_std: v(m.gyro_scale_std_ppm, PPM),
        accel_scale_std: v(m.accel_scale_std_ppm, PPM),
        gyro_bias_corr_time_s: tau,
        accel_bias_corr_time_s: tau,
        gyro_scale_corr_time_s: tau,
        accel_scale_corr_time_s: tau,
    }
}

/// Output units of the known blocks.
pub fn state_columns(layout: &StateLayout) -> StateColumns {
    StateColumns::new(
        layout
            .blocks()
            .iter()
            .map(|b| {
                let unit = match b.name.as_str() {
                    names::POS => OutputUnit::Metre,
                    names::VEL => OutputUnit::MetrePerSecond,
                    names::ATT => OutputUnit::RadianAsDeg,
                    names::GYRO_BIAS => OutputUnit::RadPerSecAsDegPerHour,
                    names::ACCEL_BIAS => OutputUnit::MPerS2AsMilliGal,
                    names::GYRO_SCALE | names::ACCEL_SCALE => OutputUnit::UnitlessAsPpm,
                    measurements::nhc::MOUNT_BLOCK => OutputUnit::RadianAsDeg,
                    measurements::gnss_position::TIME_OFFSET_BLOCK => OutputUnit::Second,
                    measurements::gnss_position::LEVER_ARM_BLOCK => OutputUnit::Metre,
                    _ => OutputUnit::Unitless,
                };
                BlockColumns::new(b.name.clone(), b.dim, unit)
            })
            .collect(),
    )
}

fn initial_covariance(
    l: &LoadedScenario,
    layout: &StateLayout,
    blocks: &InsBlocks,
    extra: &ExtraStates,
) -> DMatrix<f64> {
    let s = &l.scenario.initial.std;
    let m = &l.scenario.imu_model;
    let mut p = DMatrix::zeros(layout.dim(), layout.dim());
    let mut set = |id: Option<estimator_core::BlockId>, std: [f64; 3], k: f64| {
        if let Some(id) = id {
            let o = layout.offset(id);
            for (j, v) in std.iter().enumerate() {
                p[(o + j, o + j)] = (v * k) * (v * k);
            }
        }
    };
    set(Some(blocks.pos), s.position_ned_m, 1.0);
    set(Some(blocks.vel), s.velocity_ned_mps, 1.0);
    set(Some(blocks.att), s.attitude_rpy_deg, DEG);
    set(blocks.gyro_bias, s.gyro_bias_deg_per_h.unwrap_or(m.gyro_bias_std_deg_per_h), DEG_PER_H);
    set(blocks.accel_bias, s.accel_bias_mgal.unwrap_or(m.accel_bias_std_mgal), MGAL);
    set(blocks.gyro_scale, s.gyro_scale_ppm.unwrap_or(m.gyro_scale_std_ppm), PPM);
    set(blocks.accel_scale, s.accel_scale_ppm.unwrap_or(m.accel_scale_std_ppm), PPM);
    for (spec, id) in extra.specs.iter().zip(&extra.ids) {
        let o = layout.offset(*id);
        for (j, v) in spec.initial_std.iter().enumerate() {
            p[(o + j, o + j)] = v * v;
        }
    }
    p
}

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

/// Runs a loaded scenario. Its outputs are staged and moved into the output folder only when
/// the run completes; the folder is locked meanwhile, and an output that is an input is refused
/// ([`crate::output::staging`]).
pub fn run(l: &LoadedScenario, opts: RunOptions) -> Result<RunSummary, ScenarioError> {
    run_observed(l, opts, Vec::new()).map(|(summary, _)| summary)
}

/// [`run`] with `observers` attached to the filter (they see every propagation, update and
/// step, see [`estimator_core::observer`]); returns them with the summary, for
/// [`Filter::observer`]-style downcasts (`&*o as &dyn std::any::Any`).
pub fn run_observed(
    l: &LoadedScenario,
    opts: RunOptions,
    observers: RunObservers,
) -> Result<(RunSummary, RunObservers), ScenarioError> {
    let out_dir: Option<PathBuf> =
        opts.out_dir.clone().or_else(|| l.scenario.output.dir.as_ref().map(|d| l.resolve(Path::new(d))));
    let mut back = Vec::new();
    let summary = crate::output::staging::staged_run(l, out_dir.clone(), |write_dir| {
        run_into(l, opts, out_dir, write_dir, (observers, &mut back))
    })?;
    Ok((summary, back))
}

/// [`run`] with its output folder `out_dir` (for the summary) and the folder the files are
/// written into, `write_dir` (the staging folder).
fn run_into(
    l: &LoadedScenario,
    mut opts: RunOptions,
    out_dir: Option<PathBuf>,
    write_dir: Option<PathBuf>,
    (observers, observers_back): (RunObservers, &mut RunObservers),
) -> Result<RunSummary, ScenarioError> {
    let wall = Instant::now();
    let sc = &l.scenario;
    let mut warnings: Vec<String> = Vec::new();

    // Readers. The GNSS and speed files are read once here, streaming (validation: their errors
    // and warnings come before the run starts), and re-read lazily by the plug-ins
    // (`crate::streams`); only with a reference are all the fixes kept, to score the GNSS alone.
    let gnss_file = sc.data.gnss.as_ref().map(|src| (src, l.resolve(&src.path)));
    let gnss_scan = match &gnss_file {
        Some((src, path)) => {
            let scan = scan_gnss(src, path, sc.data.reference.is_some(), gnss_std_use(&sc.measurements))?;
            warnings.extend(scan.warnings.iter().map(|w| w.to_string()));
            scan
        }
        None => GnssScan::default(),
    };
    let mut reference: Vec<ReferencePoint> = match &sc.data.reference {
        Some(src) => {
            let (r, w) = load_reference(src, &l.resolve(&src.path))?;
            warnings.extend(w.iter().map(|w| w.to_string()));
            r
        }
        None => Vec::new(),
    };
    let speed = match &sc.data.speed {
        Some(src) => {
            let path = l.resolve(&src.path);
            let n = scan_speed(src, &path)?;
            speed_series(src.clone(), path, n)
        }
        None => Series::default(),
    };
    let imu_path = l.resolve(&sc.data.imu.path);
    let gnss_path = gnss_file.as_ref().map(|(_, p)| p.as_path());
    warnings.extend(crate::plausibility::check_inputs(l, &imu_path, gnss_path, gnss_scan.last_t_s)?);
    let mut imu = ImuReader::open(&sc.data.imu, &imu_path)?;

    // The static detector (fed every IMU sample, from the first one) and its gate against the
    // filter's speed.
    let noise = imu_noise(&sc.imu_model);
    let plugins: Vec<Box<dyn measurements::InsMeasurement>> = crate::load::measurements_of(l)?;
    let needs_detector = plugins.iter().any(|m| matches!(m.name(), "zupt" | "zaru"));
    let (mut detector, mut static_gate) =
        match crate::static_gate::build(sc.static_detector.as_ref(), needs_detector, &noise)
            .map_err(|e| l.invalid("static_detector", e))?
        {
            Some((d, g)) => (Some(d), Some(g)),
            None => (None, None),
        };
    // Initial state (this reads the alignment samples).
    let start = sc.time.start_s.unwrap_or(f64::NEG_INFINITY);
    let mut gnss_prefix = match &gnss_file {
        Some((src, path)) => GnssPrefix::new(
            Box::new(GnssReader::open(src, path)?.map(|f| f.map_err(ScenarioError::from))),
            start,
        ),
        None => GnssPrefix::empty(),
    };
    let mut init = initialise(
        l,
        &mut imu,
        start,
        &mut gnss_prefix,
        &reference,
        detector.as_mut(),
        noise.gyro_bias_std_radps.max(),
        noise.accel_bias_std_mps2.max(),
    )?;
    let first = init.first;
    let t0 = first.t_s;
    let end = sc.time.end_s.unwrap_or(f64::INFINITY);

    // The measurement plug-ins (fresh from the configuration above: a scenario can be run more
    // than once) and the state blocks they add.
    let extra_specs: Vec<ExtraBlockSpec> = plugins.iter().flat_map(|m| m.extra_blocks()).collect();
    let lever_arms = gnss_alone::lever_arms_of(&plugins);

    // State layout, nominal state, process model, filter.
    let mut layout = StateLayout::new();
    let blocks = InsBlocks::add_to(
        &mut layout,
        ImuErrorBlocks {
            biases: sc.imu_model.estimate_biases,
            scale_factors: sc.imu_model.estimate_scale_factors,
        },
    )
    .map_err(|e| ScenarioError::Other(e.to_string()))?;
    let extra = ExtraStates::add_to(&mut layout, extra_specs)
        .map_err(|e| l.invalid("measurements", e.to_string()))?;
    let i = &sc.initial;
    let errors = ImuErrors {
        gyro_bias_radps: init
            .gyro_bias_radps
            .unwrap_or_else(|| Vector3::from(i.gyro_bias_deg_per_h) * DEG_PER_H),
        accel_bias_mps2: Vector3::from(i.accel_bias_mgal) * MGAL,
        gyro_scale: Vector3::from(i.gyro_scale_ppm) * PPM,
        accel_scale: Vector3::from(i.accel_scale_ppm) * PPM,
    };
    let mut state = InsState::new(init.pva, errors, blocks, &first);
    state.aux.is_static = detector.as_ref().map(ZeroVelocityDetector::is_static);
    let process = InsProcess::with_extra(noise, sc.imu_model.position_method, &layout, &extra)
        .map_err(|e| l.invalid("imu_model", e))?;
    let mut p0 = initial_covariance(l, &layout, &blocks, &extra);
    let (o_pos, o_vel, o_att) =
        (layout.offset(blocks.pos), layout.offset(blocks.vel), layout.offset(blocks.att));
    crate::initialisation::widen_covariance(&mut p0, init.std.as_ref(), o_pos, o_vel, o_att);
    state.extra = extra;
    let mut filter = Filter::new(
        layout.clone(),
        state,
        process,
        p0,
        t0,
        FilterOptions {
            time_tolerance_s: sc.time.tolerance_s,
            record_updates: false,
            covariance_every: sc.time.covariance_every_n_epochs,
        },
    )?;
    observers.into_iter().for_each(|o| filter.add_observer(o));
    if crate::smoothing::wanted(sc) {
        filter.add_observer(crate::smoothing::recorder(&filter));
    }
    drop(gnss_prefix);
    // GNSS outages: the fixes inside the windows are filtered out of the stream before any
    // measurement sees them. All the fixes are kept only to score the GNSS alone against a
    // reference (memory: a run without reference holds no fix, only the plug-ins' look-ahead).
    let gnss_fixes = gnss_scan.fixes;
    let gnss_all = if reference.is_empty() { Vec::new() } else { gnss_scan.all.unwrap_or_default() };
    let schedule = opts.gnss_outages.clone().or_else(|| sc.gnss_outages.clone());
    let t_data_end = gnss_scan.last_t_s.unwrap_or(t0).max(if end.is_finite() { end } else { t0 });
    // Outage times are relative to the first IMU epoch of the data (not to the end of an
    // alignment window).
    let t_origin = init.report.first_imu_t_s;
    let windows = schedule.as_ref().map(|s| s.windows(t_origin, t_data_end)).unwrap_or_default();
    let outage_count = match &gnss_file {
        Some((src, path)) if !windows.is_empty() => count_outages(src, path, &windows)?,
        _ => OutageCount { removed: 0, kept: gnss_fixes, last_kept_t_s: gnss_scan.last_t_s },
    };
    let gnss_fixes_removed = outage_count.removed;
    let mut outage_eval =
        (!windows.is_empty() && !reference.is_empty()).then(|| OutageEvaluator::new(windows.clone()));
    let gnss_last_t_s = outage_count.last_kept_t_s;
    let has_gnss = gnss_file.is_some();
    let gnss = match gnss_file {
        Some((src, path)) => gnss_series(src.clone(), path, windows.clone(), outage_count.kept),
        None => Series::default(),
    };
    let data = SensorData { gnss, speed, sources: crate::named_sources::read_named_sources(l)? };
    let time_base = measurements::TimeBase { start_s: t0, end_s: end.is_finite().then_some(end) };
    let mut attach_ctx = measurements::AttachContext::new(&data, l.base_dir(), time_base);
    let noise_logs = crate::adaptive_noise::logs_of(&plugins);
    for (k, mut m) in plugins.into_iter().enumerate() {
        m.attach_in(&mut attach_ctx).map_err(|e| l.invalid(&format!("measurements[{k}]"), e.to_string()))?;
        filter.add_measurement(m)?;
    }
    warnings.extend(attach_ctx.into_warnings());
    let mut integrity =
        IntegrityMonitor::new(t0, filter.stats_iter(), &data.gnss, layout.offset(blocks.pos), layout.dim());

    // Outputs (into the staging folder).
    let columns = state_columns(&layout);
    let mut writer = match &write_dir {
        Some(d) => {
            std::fs::create_dir_all(d).map_err(|e| ScenarioError::Io {
                file: d.clone(),
                message: format!("cannot create output directory: {e}"),
            })?;
            Some(SolutionWriter::create_with(
                d,
                columns,
                WriterOptions { csv: sc.output.csv, imu_errors: sc.output.imu_errors },
            )?)
        }
        None => None,
    };
    // The evaluator keeps the reference (sorted, finite epochs) and shares it back: one copy.
    let mut evaluator = (!reference.is_empty()).then(|| Evaluator::new(std::mem::take(&mut reference)));
    let reference: Arc<[ReferencePoint]> =
        evaluator.as_ref().map_or_else(|| Arc::from(Vec::new()), Evaluator::reference);
    // The solution's attitude, to remove the lever arm from the GNSS alone without a reference one.
    let mut solution_attitude = gnss_alone::needs_solution_attitude(&reference, &lever_arms)
        .then(|| gnss_alone::AttitudeTrack::recorder(0.05));

    // Progress: fraction of the expected span (end time, else the last GNSS/reference epoch).
    let t_last_expected = if end.is_finite() {
        end
    } else {
        gnss_last_t_s.into_iter().chain(reference.last().map(|r| r.t_s)).fold(f64::NAN, f64::max)
    };
    let mut next_progress = 0.0;
    let mut static_stats = StaticStatsBuilder::default();
    let mut static_truth: Vec<(f64, bool)> = Vec::new();
    let mut static_decisions: Vec<(f64, bool)> = Vec::new();
    let mut ref_cursor = reference.partition_point(|r| r.t_s < t0);

    let n = layout.dim();
    let mut sigma = vec![0.0; n];
    let mut extra = Vec::with_capacity(n);
    let every = sc.output.every_n_epochs as u64;
    let mut epochs: u64 = 0;
    let mut t_last = t0;
    let mut emit = |filter: &Filter<InsState, InsProcess>,
                    epochs: u64,
                    writer: &mut Option<SolutionWriter>,
                    evaluator: &mut Option<Evaluator>|
     -> Result<(), ScenarioError> {
        let x = filter.state();
        filter.covariance().sigmas_into(&mut sigma);
        let rpy = quaternion_to_euler(&x.pva.q_bn);
        if let Some(ev) = evaluator.as_mut() {
            let s3 = |o: usize| Vector3::new(sigma[o], sigma[o + 1], sigma[o + 2]);
            ev.push(
                x.t_s,
                &x.pva.pos,
                &x.pva.vel_n,
                &rpy,
                &s3(layout.offset(blocks.pos)),
                &s3(layout.offset(blocks.vel)),
                &s3(layout.offset(blocks.att)),
            );
        }
        if let Some(w) = writer.as_mut() {
            if epochs.is_multiple_of(every) {
                extra_values_into(x, &mut extra);
                w.write(&SolutionRecord {
                    t_s: x.t_s,
                    gps_week: sc.gps_week,
                    pva: &x.pva,
                    rpy_rad: rpy,
                    extra_values: &extra,
                    sigma: &sigma,
                    is_static: x.aux.is_static,
                })?;
            }
        }
        Ok(())
    };
    let nominal_dt_s = imu.nominal_dt_s().unwrap_or(first.dt_s);
    let mut gaps = crate::imu_gaps::GapBridge::new(
        &filter,
        nominal_dt_s,
        sc.time.max_imu_gap_s,
        sc.time.tolerance_s,
        &data.gnss,
        lever_arms.position_m,
        sc.time.reanchor_after_dropout,
    );
    let replay = std::mem::take(&mut init.replay);
    for sample in replay.into_iter().map(Ok).chain(imu.by_ref()) {
        let sample = sample?;
        if sample.t_s > end {
            break;
        }
        if let Some(d) = detector.as_mut() {
            let pos = filter.state().pva.pos;
            let imu_static = d.push(&sample, gravity(pos.lat_rad, pos.h_m));
            let speed = filter.state().pva.vel_n.norm();
            let p = filter.covariance().matrix();
            let o = layout.offset(blocks.vel);
            let speed_std = (o..o + 3).map(|i| p[(i, i)]).fold(0.0, f64::max).sqrt();
            // GNSS is there except in the outage windows (then last seen at the window's start).
            let last_gnss = has_gnss.then(|| {
                windows.iter().find(|w| (w.0..w.1).contains(&sample.t_s)).map_or(sample.t_s, |w| w.0)
            });
            let gate =
                static_gate.as_mut().map(|g| g.decide(sample.t_s, imu_static, speed, speed_std, last_gnss));
            let decision = gate.is_some_and(|g| g.is_static);
            let aux = &mut filter.state_mut().aux;
            aux.is_static = Some(decision);
            aux.zupt_min_std_mps = gate.and_then(|g| g.zupt_min_std_mps);
            static_stats.push(sample.t_s, decision);
            // The decision at the first IMU epoch after each reference epoch, for scoring.
            while ref_cursor < reference.len() && reference[ref_cursor].t_s <= sample.t_s {
                if sample.t_s - reference[ref_cursor].t_s < 0.5 {
                    if let Some(v) = reference[ref_cursor].vel_n {
                        static_truth.push((reference[ref_cursor].t_s, v.norm() < STATIC_SPEED_MPS));
                        static_decisions.push((reference[ref_cursor].t_s, decision));
                    }
                }
                ref_cursor += 1;
            }
        }
        gaps.bridge(&mut filter, &sample)?;
        filter.step(&sample)?;
        gaps.after_step(&mut filter);
        integrity.observe(sample.t_s, filter.stats_iter(), &filter.state().pva, filter.covariance());
        epochs += 1;
        t_last = sample.t_s;
        emit(&filter, epochs, &mut writer, &mut evaluator)?;
        if let Some(a) = solution_attitude.as_mut() {
            a.push(sample.t_s, filter.state().pva.q_bn);
        }
        if let Some(oe) = outage_eval.as_mut() {
            oe.push(sample.t_s, &filter.state().pva.pos, &reference);
        }
        if let Some(cb) = opts.progress.as_mut() {
            if t_last_expected.is_finite() {
                let f = ((t_last - t0) / (t_last_expected - t0)).clamp(0.0, 1.0);
                if f >= next_progress {
                    cb(f);
                    next_progress = f + 0.005;
                }
            }
        }
    }
    warnings.extend(imu.warnings().iter().map(|w| w.to_string()));
    let (imu_gaps, gap_warnings) = gaps.finish();
    warnings.extend(gap_warnings);
    warnings.extend(crate::imu_gaps::reset_warnings(filter.resets()));
    if let Some(g) = &static_gate {
        warnings.extend(g.resolved.iter().map(|(t, v, sv)| {
            format!(
                "static detector: static for {:.1} s while the filter's speed was {v:.2} m/s (σ {sv:.2} m/s) at t = {t:.2} s: ZUPT applied with its std raised to |v|/3",
                sc.static_detector.as_ref().map_or(3.0, |s| s.resolve_after_s)
            )
        }));
    }
    if epochs == 0 {
        return Err(ScenarioError::Other(format!(
            "{}: no IMU epoch to process after the first",
            imu_path.display()
        )));
    }

    let navfuse = evaluator.map(Evaluator::finish);
    // GNSS alone is scored on all its fixes (outages are a test of the filter, not of the GNSS).
    let gnss_alone = (!reference.is_empty() && !gnss_all.is_empty()).then(|| {
        let in_span: Vec<GnssFix> =
            gnss_all.iter().filter(|g| g.t_s >= t0 && g.t_s <= t_last).copied().collect();
        gnss_alone::evaluate_gnss_at_imu(&in_span, &reference, &lever_arms, solution_attitude.as_ref())
    });
    let static_detection = detector.is_some().then(|| {
        let st = static_stats.finish();
        let (precision, recall) = if static_truth.is_empty() {
            (None, None)
        } else {
            let (p, r) = precision_recall(&static_decisions, &static_truth);
            (Some(p), Some(r))
        };
        StaticDetection {
            static_share: st.static_fraction(),
            segments: st.segments.len(),
            static_epochs: st.static_epochs,
            precision_vs_reference: precision,
            recall_vs_reference: recall,
            reference_epochs_scored: static_truth.len(),
        }
    });
    let x = filter.state();
    let e = &x.imu_errors;
    let k = |v: Vector3<f64>, s: f64| [v.x / s, v.y / s, v.z / s];
    let mut summary = RunSummary {
        name: sc.name.clone().unwrap_or_else(|| {
            l.path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
        }),
        scenario: l.path.display().to_string(),
        time_span_s: (t0, t_last),
        imu_epochs: epochs,
        layout: layout.to_string(),
        measurements: filter.stats(),
        gnss_fixes,
        initialisation: init.report,
        static_detection,
        outages: outage_eval.map(OutageEvaluator::finish),
        gnss_fixes_removed,
        navfuse,
        gnss_alone,
        imu_gaps,
        gate_resets: filter.resets().to_vec(),
        warnings,
        integrity: integrity.finish(t_last, filter.covariance()),
        wall_time_s: wall.elapsed().as_secs_f64(),
        output_dir: out_dir.as_ref().map(|d| d.display().to_string()),
        output_files: Vec::new(),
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
    };
    let smooth_ctx = crate::smoothing::SmoothContext {
        layout: &layout,
        blocks: &blocks,
        columns: state_columns(&layout),
        write_dir: write_dir.as_deref(),
        gps_week: sc.gps_week,
        reference: &reference,
        windows: &windows,
        every,
    };
    let (smoothed, back, smoothed_files) = crate::smoothing::finish(filter.take_observers(), smooth_ctx)?;
    (*observers_back, summary.smoothed) = (back, smoothed);
    if let Some(w) = writer {
        let paths = w.finish()?;
        summary.output_files = [Some(paths.nav), Some(paths.std), paths.imu_err, paths.csv]
            .into_iter()
            .flatten()
            .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .chain(smoothed_files)
            .chain(std::iter::once(SUMMARY_FILE_NAME.to_string()))
            .collect();
    }
    if let Some(d) = &write_dir {
        if crate::adaptive_noise::write(d, &noise_logs)?.is_some() {
            summary.output_files.push(crate::adaptive_noise::FILE_NAME.to_string());
        }
    }
    Ok(summary)
}

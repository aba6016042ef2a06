//! Stage 1 of a run: the inputs read and validated, the initial state, the filter with its
//! measurement plug-ins, and the epoch observers ([`super`]).

use super::accuracy::AccuracyObserver;
use super::gnss_alone::GnssAloneObserver;
use super::inputs::{load_reference_input, load_speed_input, GnssInput, ImuInput, MemoryRun};
use super::integrity::IntegrityObserver;
use super::outage::OutageObserver;
use super::progress::ProgressObserver;
use super::reversed_imu::ForwardImu;
use super::solution::SolutionObserver;
use super::static_stage::StaticStage;
use super::{EpochObservers, InsFilter};
use crate::error::ScenarioError;
use crate::evaluation::{gnss_alone, Evaluator};
use crate::imu_gaps::GapBridge;
use crate::initialisation::{initialise, GnssPrefix, InitialisationReport};
use crate::integrity::IntegrityMonitor;
use crate::load::LoadedScenario;
use crate::output::{SolutionWriter, WriterOptions};
use crate::pipeline::summary::{
    imu_noise, state_columns, RunObservers, RunOptions, DEG, DEG_PER_H, MGAL, PPM,
};
use crate::readers::ImuReader;
use crate::schema::SmootherMethod;
use crate::streams::{gnss_std_use, OutageCount};
use estimator_core::{Filter, FilterOptions, StateLayout};
use ins_models::adaptive_q::{AdaptiveQ, QScale};
use ins_models::process::InsProcess;
use ins_models::state::{ExtraBlockSpec, ExtraStates, ImuErrorBlocks, ImuErrors, InsBlocks, InsState};
use ins_models::static_detector::self_configuring::ZeroVelocityDetector;
use ins_models::{ImuIncrement, ReferencePoint};
use measurements::{SensorData, Series};
use nalgebra::{DMatrix, Vector3};
use std::path::PathBuf;
use std::sync::Arc;

/// A run ready for its forward pass.
pub struct Built {
    /// The filter, its plug-ins attached.
    pub filter: InsFilter,
    /// The IMU reader, positioned after the initialisation's samples.
    pub imu: ImuReader,
    /// The IMU file.
    pub imu_path: PathBuf,
    /// Samples read by the initialisation that the filter processes first.
    pub replay: Vec<ImuIncrement>,
    /// How the state was initialised.
    pub init_report: InitialisationReport,
    /// Time of the filter's first epoch (s).
    pub t0_s: f64,
    /// The scenario's end time (s; ∞ without one).
    pub end_s: f64,
    /// The static detector and its gate, when the run has one.
    pub static_stage: Option<StaticStage>,
    /// The IMU gap bridge.
    pub gaps: GapBridge,
    /// The epoch observers, in call order.
    pub observers: EpochObservers,
    /// Warnings of the readers and the initialisation so far.
    pub warnings: Vec<String>,
    /// GNSS fixes read.
    pub gnss_fixes: usize,
    /// GNSS fixes removed by the outages.
    pub gnss_fixes_removed: usize,
    /// What the smoother's backward pass needs at the end ([`crate::smoothing`]).
    pub smoothing: SmoothingInputs,
    /// The decorated measurements' noise logs ([`crate::adaptive_noise`]).
    pub noise_logs: Vec<measurements::decorators::NoiseLog>,
}

/// What [`crate::pipeline::smoothing::finish`] needs after the forward pass.
pub struct SmoothingInputs {
    /// Handles of the INS blocks.
    pub blocks: InsBlocks,
    /// The staging folder of the outputs (none: no output).
    pub write_dir: Option<PathBuf>,
    /// The reference (empty without one).
    pub reference: Arc<[ReferencePoint]>,
    /// The GNSS outage windows (s).
    pub windows: Vec<(f64, f64)>,
    /// `two_filter`: the IMU samples the forward pass processes, the first included, kept
    /// for the backward filter ([`super::reversed_imu`]; [`super::forward`] pushes them).
    pub imu: Option<ForwardImu>,
}

/// Builds a run of `l`: `write_dir` is the folder the outputs are written into (none: no
/// output, or the solution kept in memory when `memory.keep_solution`), `filter_observers` are
/// attached to the filter, `memory` gives the inputs held in memory instead of files.
pub fn build(
    l: &LoadedScenario,
    opts: RunOptions,
    write_dir: Option<PathBuf>,
    filter_observers: RunObservers,
    memory: &MemoryRun,
) -> Result<Built, ScenarioError> {
    let tables = &memory.inputs;
    let sc = &l.scenario;
    let mut warnings: Vec<String> = Vec::new();

    // Readers. The GNSS and speed files are read and validated once here (their errors and
    // warnings come before the run starts), into memory unless they are large, then re-read
    // lazily by each user (`super::inputs`, `crate::streams`).
    let gnss_file = match &sc.data.gnss {
        Some(src) => {
            let keep_all = sc.data.reference.is_some();
            let std_use = gnss_std_use(&sc.measurements);
            let input = match &tables.gnss {
                Some(t) => GnssInput::load_table(src, t, std_use)?,
                None => GnssInput::load(src, l.resolve(&src.path), std_use, keep_all)?,
            };
            warnings.extend(input.scan.warnings.iter().map(|w| w.to_string()));
            Some(input)
        }
        None => None,
    };
    let gnss_last_t_s = gnss_file.as_ref().and_then(|g| g.scan.last_t_s);
    let mut reference: Vec<ReferencePoint> = match &sc.data.reference {
        Some(src) => {
            let (r, w) = load_reference_input(src, &l.resolve(&src.path), tables.reference.as_ref())?;
            warnings.extend(w.iter().map(|w| w.to_string()));
            r
        }
        None => Vec::new(),
    };
    let speed = match &sc.data.speed {
        Some(src) => load_speed_input(src, l.resolve(&src.path), tables.speed.as_ref())?,
        None => Series::default(),
    };
    let imu_input = ImuInput::new(l.resolve(&sc.data.imu.path), tables.imu.as_ref());
    let imu_path = imu_input.path();
    warnings.extend(super::plausibility::check_inputs(l, &imu_input, gnss_file.as_ref(), gnss_last_t_s)?);
    let mut imu = imu_input.open(&sc.data.imu)?;

    // The static detector (fed every IMU sample, from the first one) and its gate against the
    // filter's speed.
    let noise = imu_noise(&sc.imu_model);
    let plugins: Vec<Box<dyn measurements::InsMeasurement>> = crate::load::measurements_of(l)?;
    let needs_detector = plugins.iter().any(|m| matches!(m.name(), "zupt" | "zaru"));
    let mut detector = crate::static_gate::build(sc.static_detector.as_ref(), needs_detector, &noise)
        .map_err(|e| l.invalid("static_detector", e))?;
    // Initial state (this reads the alignment samples).
    let start = sc.time.start_s.unwrap_or(f64::NEG_INFINITY);
    let mut gnss_prefix = match &gnss_file {
        Some(g) => GnssPrefix::new(Box::new(g.stream()?.map(|f| f.map_err(ScenarioError::from))), start),
        None => GnssPrefix::empty(),
    };
    let mut init = initialise(
        l,
        &mut imu,
        start,
        &mut gnss_prefix,
        &reference,
        detector.as_mut().map(|(d, _)| d),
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
    state.aux.is_static = detector.as_ref().map(|(d, _)| ZeroVelocityDetector::is_static(d));
    let mut process = InsProcess::with_extra(noise, sc.imu_model.position_method, &layout, &extra)
        .map_err(|e| l.invalid("imu_model", e))?;
    // Adaptive process noise: the estimator (an observer) and the process model share the
    // scales of Q's blocks.
    let adaptive_q = match &sc.imu_model.adaptive_q {
        Some(spec) => {
            let scale = QScale::default();
            process = process.with_q_scale(scale.clone());
            Some(
                AdaptiveQ::new(spec.clone(), scale, &layout)
                    .map_err(|e| l.invalid("imu_model.adaptive_q", e))?,
            )
        }
        None => None,
    };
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
    filter_observers.into_iter().for_each(|o| filter.add_observer(o));
    if let Some(a) = adaptive_q {
        filter.add_observer(Box::new(a));
    }
    if crate::pipeline::smoothing::wanted(sc) {
        let o = crate::pipeline::smoothing::options(sc);
        if !(o.disagreement_sigma.is_finite() && o.disagreement_sigma > 0.0) {
            return Err(l.invalid(
                "smoother.disagreement_sigma",
                format!("{} must be a positive number of σ", o.disagreement_sigma),
            ));
        }
        filter.add_observer(crate::pipeline::smoothing::recorder(&filter, o));
    }
    drop(gnss_prefix);
    // GNSS outages: the fixes inside the windows are filtered out of the stream before any
    // measurement sees them. All the fixes are kept only to score the GNSS alone against a
    // reference (memory: a run without reference holds no fix, only the plug-ins' look-ahead).
    let gnss_fixes = gnss_file.as_ref().map_or(0, |g| g.scan.fixes);
    let gnss_all = if reference.is_empty() { None } else { gnss_file.as_ref().and_then(GnssInput::all) };
    let schedule = opts.gnss_outages.clone().or_else(|| sc.gnss_outages.clone());
    let t_data_end = gnss_last_t_s.unwrap_or(t0).max(if end.is_finite() { end } else { t0 });
    // Outage times are relative to the first IMU epoch of the data (not to the end of an
    // alignment window).
    let t_origin = init.report.first_imu_t_s;
    let windows = schedule.as_ref().map(|s| s.windows(t_origin, t_data_end)).unwrap_or_default();
    let outage_count = match &gnss_file {
        Some(g) if !windows.is_empty() => g.count_outages(&windows)?,
        _ => OutageCount { removed: 0, kept: gnss_fixes, last_kept_t_s: gnss_last_t_s },
    };
    let has_gnss = gnss_file.is_some();
    let gnss = match &gnss_file {
        Some(g) => g.series(windows.clone(), outage_count.kept),
        None => Series::default(),
    };
    drop(gnss_file);
    let data = SensorData { gnss, speed, sources: crate::named_sources::read_named_sources(l)? };
    let time_base = measurements::TimeBase { start_s: t0, end_s: end.is_finite().then_some(end) };
    let mut attach_ctx = measurements::AttachContext::new(&data, l.base_dir(), time_base);
    let noise_logs = crate::adaptive_noise::logs_of(&plugins);
    let fix_std = plugins.iter().find_map(|m| m.gnss_fix_std()).unwrap_or_default();
    for (k, mut m) in plugins.into_iter().enumerate() {
        m.attach_in(&mut attach_ctx).map_err(|e| l.invalid(&format!("measurements[{k}]"), e.to_string()))?;
        filter.add_measurement(m)?;
    }
    warnings.extend(attach_ctx.into_warnings());

    // The epoch observers: integrity, accuracy, outputs (into the staging folder), GNSS alone,
    // outages, progress.
    let mut observers: EpochObservers = vec![Box::new(IntegrityObserver(
        IntegrityMonitor::new(t0, filter.stats_iter(), &data.gnss, o_pos, layout.dim()).with_fix_std(fix_std),
    ))];
    let has_reference = !reference.is_empty();
    // The evaluator keeps the reference (sorted, finite epochs) and shares it back: one copy.
    let evaluator = has_reference.then(|| Evaluator::new(std::mem::take(&mut reference)));
    let reference: Arc<[ReferencePoint]> =
        evaluator.as_ref().map_or_else(|| Arc::from(Vec::new()), Evaluator::reference);
    if let Some(ev) = evaluator {
        observers.push(Box::new(AccuracyObserver::new(ev, [o_pos, o_vel, o_att])));
    }
    if let Some(d) = &write_dir {
        std::fs::create_dir_all(d).map_err(|e| ScenarioError::Io {
            file: d.clone(),
            message: format!("cannot create output directory: {e}"),
        })?;
        let w = SolutionWriter::create_with(
            d,
            state_columns(&layout),
            // With smoothing, the CSV (forward and smoothed columns) is written by the smoothed
            // pass (`super::smoothing`).
            WriterOptions {
                csv: sc.output.csv && !crate::pipeline::smoothing::wanted(sc),
                imu_errors: sc.output.imu_errors,
                smoothed_csv: false,
            },
        )?;
        observers.push(Box::new(SolutionObserver::new(
            w,
            sc.output.every_n_epochs as u64,
            sc.gps_week,
            layout.dim(),
        )));
    } else if memory.keep_solution {
        let w = SolutionWriter::in_memory(state_columns(&layout));
        observers.push(Box::new(SolutionObserver::new(
            w,
            sc.output.every_n_epochs as u64,
            sc.gps_week,
            layout.dim(),
        )));
    }
    if let Some(all) = gnss_all.filter(|a| !reference.is_empty() && !a.is_empty()) {
        observers.push(Box::new(GnssAloneObserver::new(all, reference.clone(), lever_arms)));
    }
    if !windows.is_empty() && has_reference {
        observers.push(Box::new(OutageObserver::new(windows.clone(), reference.clone())));
    }
    if let Some(cb) = opts.progress {
        // Fraction of the expected span (end time, else the last GNSS/reference epoch).
        let t_last_expected = if end.is_finite() {
            end
        } else {
            outage_count
                .last_kept_t_s
                .into_iter()
                .chain(reference.last().map(|r| r.t_s))
                .fold(f64::NAN, f64::max)
        };
        observers.push(Box::new(ProgressObserver::new(cb, t0, t_last_expected)));
    }

    let imu_kept = if crate::pipeline::smoothing::method(sc) == Some(SmootherMethod::TwoFilter) {
        let options = crate::pipeline::smoothing::options(sc);
        let mut kept = ForwardImu::new(t0, sc.time.tolerance_s.max(1e-9), options.memory_bytes);
        kept.push(&first)?;
        Some(kept)
    } else {
        None
    };
    let smoothing = SmoothingInputs {
        blocks,
        write_dir: write_dir.clone(),
        reference: reference.clone(),
        windows: windows.clone(),
        imu: imu_kept,
    };
    let static_stage = detector
        .map(|(d, g)| StaticStage::new(d, g, o_vel, has_gnss, windows, resolve_after_s(sc), reference, t0));
    let nominal_dt_s = imu.nominal_dt_s().unwrap_or(first.dt_s);
    let gaps = gap_bridge(&filter, nominal_dt_s, sc, &data.gnss, lever_arms.position_m);
    Ok(Built {
        filter,
        imu,
        imu_path,
        replay: std::mem::take(&mut init.replay),
        init_report: init.report,
        t0_s: t0,
        end_s: end,
        static_stage,
        gaps,
        observers,
        warnings,
        gnss_fixes,
        gnss_fixes_removed: outage_count.removed,
        smoothing,
        noise_logs,
    })
}

/// The initial covariance P₀: the scenario's `initial.std` (the IMU model's std for the IMU
/// errors it leaves out) and the extra blocks' initial std, on the diagonal.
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

/// The static stage's `static_detector.resolve_after_s` (the schema's default without the
/// section); the forward and the backward ([`super::backward`]) passes share it.
pub(super) fn resolve_after_s(sc: &crate::schema::Scenario) -> f64 {
    sc.static_detector.as_ref().map_or_else(crate::schema::default_resolve_after, |s| s.resolve_after_s)
}

/// The IMU gap bridge of a pass over `filter` with the scenario's `time:` settings
/// ([`GapBridge::new`]); the forward and the backward ([`super::backward`]) passes share it.
pub(super) fn gap_bridge(
    filter: &InsFilter,
    nominal_dt_s: f64,
    sc: &crate::schema::Scenario,
    gnss: &Series<ins_models::GnssFix>,
    lever_arm_b_m: Vector3<f64>,
) -> GapBridge {
    let t = &sc.time;
    GapBridge::new(
        filter,
        nominal_dt_s,
        t.max_imu_gap_s,
        t.tolerance_s,
        gnss,
        lever_arm_b_m,
        t.reanchor_after_dropout,
    )
}

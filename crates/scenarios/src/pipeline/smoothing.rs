//! Post-processing of a run by a smoother of the `smoother` crate (`smoother: { method:
//! rts }` or `{ method: two_filter }` in the scenario, or `navfuse run --smooth` with the
//! scenario's method, `--smooth-method` to choose it): the recorder attached to the run's
//! filter ([`recorder`]), and after the forward pass ([`finish`]) the backward pass (RTS), or
//! the backward filter in reverse time ([`crate::pipeline::backward`]) and the combination
//! (`two_filter`), then the
//! *smoothed pass*: every full-rate smoothed epoch through the same epoch observers as the
//! forward pass (accuracy, outage drift, solution writer; one copy of each), built a second
//! time for it. They write `solution_smoothed.nav` and `solution_smoothed_std.txt` (the
//! KF-GINS layouts of `solution.nav` / `solution_std.txt`), `solution.csv` with the smoothed
//! columns beside the forward ones (the forward pass then writes no CSV), and score the
//! smoothed solution (RMSE, share inside 3σ, per-outage drift) for `summary.json`
//! (`smoothed`) and the printed table. A run without smoothing attaches nothing and writes
//! exactly what it wrote before.

use super::accuracy::AccuracyObserver;
use super::outage::OutageObserver;
use super::solution::SolutionObserver;
use super::{Epoch, EpochObservers, Findings, ForwardSolution, InsFilter, PassEnd};
use crate::error::ScenarioError;
use crate::evaluation::{Evaluator, Metrics};
use crate::outages::OutageReport;
use crate::output::{
    SolutionWriter, StateColumns, WriterOptions, CSV_FILE_NAME, NAV_FILE_NAME, STD_FILE_NAME,
};
use crate::pipeline::summary::RunObservers;
use crate::schema::{Scenario, SmootherMethod};
use estimator_core::{Filter, FilterObserver};
use ins_models::process::InsProcess;
use ins_models::rotation::quaternion_to_euler;
use ins_models::state::{InsBlocks, InsState};
use ins_models::ReferencePoint;
use serde::Serialize;
use smoother::{take_recorder, RtsRecorder, SmootherOptions, SmootherReport};
use std::path::Path;
use std::sync::Arc;

pub use crate::output::writer::{SMOOTHED_NAV_FILE_NAME, SMOOTHED_STD_FILE_NAME};

/// The trust policy of the smoothed solution: it is untrusted when more than this share of
/// its update epochs fell back to the forward solution because the gain could not be formed
/// or the smoothed correction exceeded `disagreement_sigma` forward σ (the models broke
/// there: a wrong update, an unmodelled reset), or when more than this share failed the
/// smoothed covariance's PSD check (P⁺ kept). Either makes the run's integrity verdict
/// untrusted ([`trust`]): a non-zero exit with one line naming the cause, unless
/// `--allow-degraded`. Kingston `constraints.yaml` falls back at 4 of its epochs
/// (overconfident motion starts), far below it.
pub const MAX_FALLBACK_SHARE: f64 = 0.01;

/// The trust verdict of a backward pass ([`MAX_FALLBACK_SHARE`]): `None` when trusted, else
/// the one-line cause.
pub fn trust(r: &SmootherReport) -> Option<String> {
    let epochs = r.epochs.max(1);
    let limit = MAX_FALLBACK_SHARE * epochs as f64;
    let fallbacks = r.disagreement_fallbacks + r.gain_fallbacks;
    if fallbacks as f64 > limit {
        return Some(format!(
            "smoothed solution untrusted: {fallbacks} of {epochs} update epochs ({:.1} %) fell back to the forward solution ({} beyond {} σ, {} without a gain; limit {} %)",
            100.0 * fallbacks as f64 / epochs as f64,
            r.disagreement_fallbacks,
            r.disagreement_sigma,
            r.gain_fallbacks,
            100.0 * MAX_FALLBACK_SHARE
        ));
    }
    if r.covariance_fallbacks as f64 > limit {
        return Some(format!(
            "smoothed solution untrusted: the smoothed covariance failed its PSD check at {} of {epochs} update epochs ({:.1} %; limit {} %)",
            r.covariance_fallbacks,
            100.0 * r.covariance_fallbacks as f64 / epochs as f64,
            100.0 * MAX_FALLBACK_SHARE
        ));
    }
    None
}

/// What the smoother did and how the smoothed solution scores (`summary.json` `smoothed`).
#[derive(Debug, Clone, Serialize)]
pub struct SmoothedSummary {
    /// The backward pass's counts (epochs, fallbacks, spill).
    pub smoother: SmootherReport,
    /// False when the smoothed solution cannot be trusted ([`MAX_FALLBACK_SHARE`]).
    pub trusted: bool,
    /// One-line cause when not trusted (also the run's integrity cause).
    pub cause: Option<String>,
    /// Accuracy of the smoothed solution against the reference.
    pub navfuse: Option<Metrics>,
    /// Drift of the smoothed solution inside the GNSS outages.
    pub outages: Option<OutageReport>,
    /// Wall-clock time of the backward pass and the smoothed outputs (s).
    pub wall_time_s: f64,
}

/// Whether the scenario asks for smoothing.
pub fn wanted(sc: &Scenario) -> bool {
    matches!(sc.smoother.as_ref().map(|s| s.method), Some(SmootherMethod::Rts | SmootherMethod::TwoFilter))
}

/// The scenario's smoothing method, if any.
pub fn method(sc: &Scenario) -> Option<SmootherMethod> {
    sc.smoother.as_ref().map(|s| s.method)
}

/// The smoother's options for the scenario (`smoother.disagreement_sigma`; `two_filter`
/// records no transitions, which only RTS needs; the rest default).
pub fn options(sc: &Scenario) -> SmootherOptions {
    let mut o = SmootherOptions {
        transition: method(sc) != Some(SmootherMethod::TwoFilter),
        ..SmootherOptions::default()
    };
    if let Some(k) = sc.smoother.as_ref().and_then(|s| s.disagreement_sigma) {
        o.disagreement_sigma = k;
    }
    o
}

/// The recorder to attach to `filter` (at its initial state and covariance).
pub fn recorder(
    filter: &Filter<InsState, InsProcess>,
    options: SmootherOptions,
) -> Box<dyn FilterObserver<InsState>> {
    Box::new(RtsRecorder::new(
        filter.layout(),
        filter.state(),
        filter.covariance().matrix(),
        filter.time_s(),
        options,
    ))
}

/// What [`finish`] needs from the run.
pub struct SmoothContext<'a> {
    /// The forward filter after its last epoch (for [`PassEnd`]).
    pub filter: &'a InsFilter,
    /// The INS blocks.
    pub blocks: &'a InsBlocks,
    /// The output columns of the forward solution.
    pub columns: StateColumns,
    /// Folder the run writes into (None: nothing is written).
    pub write_dir: Option<&'a Path>,
    /// Whether the run writes `solution.csv` (`output.csv`): with smoothing it is written by
    /// the smoothed pass, the smoothed columns beside the forward ones.
    pub csv: bool,
    /// GPS week of the `.nav` file.
    pub gps_week: u32,
    /// The reference (empty: no scores).
    pub reference: &'a Arc<[ReferencePoint]>,
    /// The GNSS outage windows (s).
    pub windows: &'a [(f64, f64)],
    /// Write every this many full-rate samples (the scenario's `output.every_n_epochs`).
    pub every: u64,
    /// First IMU epoch and last processed epoch of the forward pass (s).
    pub span_s: (f64, f64),
    /// The scenario (its method; `two_filter` runs its inputs again, in reverse time).
    pub l: &'a crate::load::LoadedScenario,
    /// The run's in-memory inputs (none: the files).
    pub memory: &'a crate::pipeline::inputs::MemoryRun,
    /// The forward pass's static detector after its last sample, if the run has one.
    pub detector: Option<ins_models::static_detector::self_configuring::ZeroVelocityDetector>,
    /// `two_filter`: the IMU samples the forward pass processed ([`super::reversed_imu`]).
    pub imu: Option<super::reversed_imu::ForwardImu>,
}

/// The epoch observers of the smoothed pass: the accuracy evaluator and the outage scorer
/// (with a reference), and the solution writer (with an output folder, into `sub`), the
/// same types as the forward pass's ([`super::build`]).
fn observers(ctx: &SmoothContext<'_>, sub: Option<&Path>) -> Result<EpochObservers, ScenarioError> {
    let layout = ctx.filter.layout();
    let offsets =
        [layout.offset(ctx.blocks.pos), layout.offset(ctx.blocks.vel), layout.offset(ctx.blocks.att)];
    let mut obs: EpochObservers = Vec::new();
    if !ctx.reference.is_empty() {
        obs.push(Box::new(AccuracyObserver::new(Evaluator::new(ctx.reference.to_vec()), offsets)));
        if !ctx.windows.is_empty() {
            obs.push(Box::new(OutageObserver::new(ctx.windows.to_vec(), ctx.reference.clone())));
        }
    }
    if let Some(d) = sub {
        let w = SolutionWriter::create_with(
            d,
            ctx.columns.clone(),
            WriterOptions { csv: ctx.csv, imu_errors: false, smoothed_csv: true },
        )?;
        obs.push(Box::new(SolutionObserver::new(w, ctx.every, ctx.gps_week, layout.dim())));
    }
    Ok(obs)
}

/// Takes the recorder out of `observers` (if there is one), runs the backward pass and drives
/// the smoothed pass's epoch observers (built like the forward ones) with the full-rate
/// smoothed epochs; returns the smoothed summary, the other observers and the names of the files written.
pub fn finish(
    observers: RunObservers,
    mut ctx: SmoothContext<'_>,
) -> Result<(Option<SmoothedSummary>, RunObservers, Vec<String>), ScenarioError> {
    let (rec, rest) = take_recorder::<InsState>(observers);
    let Some(rec) = rec else { return Ok((None, rest, Vec::new())) };
    let wall = std::time::Instant::now();
    let err = |e: smoother::SmootherError| ScenarioError::Other(e.to_string());
    let mut run = match method(&ctx.l.scenario) {
        Some(SmootherMethod::TwoFilter) => {
            let mut rec = rec;
            let times = rec.epoch_times().map_err(err)?;
            let bctx = crate::pipeline::backward::BackwardContext {
                l: ctx.l,
                memory: ctx.memory,
                filter: ctx.filter,
                windows: ctx.windows,
                span_s: ctx.span_s,
                options: options(&ctx.l.scenario),
                detector: ctx.detector.clone(),
            };
            let samples = ctx.imu.take().ok_or_else(|| {
                ScenarioError::Other("two_filter: the forward pass kept no IMU samples".into())
            })?;
            let back = crate::pipeline::backward::run(&bctx, &times, samples)?;
            let signs = ctx.filter.state().reversal_signs(ctx.filter.layout());
            smoother::combine(rec, back, InsState::reversed_time, &signs).map_err(err)?
        }
        _ => rec.smooth(|_| {}).map_err(err)?,
    };
    // The smoothed files are written by a SolutionWriter in a folder of their own, then renamed.
    let sub = ctx.write_dir.map(|d| d.join(".smoothed"));
    let mut obs = self::observers(&ctx, sub.as_deref())?;
    let mut count: u64 = 0;
    run.for_each_output(|s| -> Result<(), ScenarioError> {
        count += 1;
        let rpy_rad = quaternion_to_euler(&s.state.pva.q_bn);
        let e = Epoch {
            filter: None,
            state: s.state,
            count,
            t_s: s.t_s,
            sigma: s.sigma,
            rpy_rad: &rpy_rad,
            forward: Some(ForwardSolution { state: s.forward, sigma: s.forward_sigma }),
        };
        for o in obs.iter_mut() {
            o.on_epoch(&e)?;
        }
        Ok(())
    })
    .map_err(err)?;
    let mut found = Findings::default();
    let end = PassEnd { filter: ctx.filter, t0_s: ctx.span_s.0, t_last_s: ctx.span_s.1 };
    for o in obs {
        o.finish(&end, &mut found)?;
    }
    let mut files = Vec::new();
    if let (Some(sub), Some(dir)) = (&sub, ctx.write_dir) {
        let mut moves =
            vec![(NAV_FILE_NAME, SMOOTHED_NAV_FILE_NAME), (STD_FILE_NAME, SMOOTHED_STD_FILE_NAME)];
        if ctx.csv {
            moves.push((CSV_FILE_NAME, CSV_FILE_NAME));
        }
        for (from, to) in moves {
            let target = dir.join(to);
            std::fs::rename(sub.join(from), &target).map_err(|e| ScenarioError::Io {
                file: target.clone(),
                message: format!("cannot move the smoothed output: {e}"),
            })?;
            files.push(to.to_string());
        }
        let _ = std::fs::remove_dir_all(sub);
    }
    let cause = trust(&run.report);
    let summary = SmoothedSummary {
        smoother: run.report.clone(),
        trusted: cause.is_none(),
        cause,
        navfuse: found.navfuse,
        outages: found.outages,
        wall_time_s: wall.elapsed().as_secs_f64(),
    };
    Ok((Some(summary), rest, files))
}

/// The lines of the printed run table about the smoother: its counts and the smoothed drift
/// inside the GNSS outages (the smoothed accuracy is a row of the comparison table).
pub fn table_lines(s: &SmoothedSummary) -> String {
    use std::fmt::Write;
    let r = &s.smoother;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "\n  {} smoother: {} epochs, {} samples in {:.2} s; fallbacks: {} disagreement (> {} σ), {} covariance, {} gain; {:.1} MB spilled",
        if r.method == "two_filter" { "Two-filter" } else { "RTS" },
        r.epochs,
        r.samples,
        s.wall_time_s,
        r.disagreement_fallbacks,
        r.disagreement_sigma,
        r.covariance_fallbacks,
        r.gain_fallbacks,
        r.spilled_bytes as f64 / 1e6
    );
    if let Some(o) = &s.outages {
        for (name, sp) in [
            ("smoothed max horiz.", o.max_horizontal_m),
            ("smoothed end horiz.", o.end_horizontal_m),
            ("smoothed max vertical", o.max_vertical_m),
        ] {
            if let Some(sp) = sp {
                let _ = writeln!(
                    out,
                    "    {name:<22} mean {:>7.3} m  rms {:>7.3} m  max {:>7.3} m",
                    sp.mean, sp.rms, sp.max
                );
            }
        }
    }
    out
}

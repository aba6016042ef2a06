//! Post-processing of a run by the RTS smoother of the `smoother` crate (`smoother: { method:
//! rts }` in the scenario, or `navfuse run --smooth`): the recorder attached to the run's
//! filter ([`recorder`]), and after the forward pass ([`finish`]) the backward pass, the
//! smoothed outputs `solution_smoothed.nav` and `solution_smoothed_std.txt` (the KF-GINS
//! layouts of `solution.nav` / `solution_std.txt`, written by the same
//! [`SolutionWriter`]) and the smoothed scores (RMSE, share inside 3σ, per-outage drift) for
//! `summary.json` (`smoothed`) and the printed table. A run without smoothing attaches nothing
//! and writes exactly what it wrote before.

use crate::error::ScenarioError;
use crate::evaluation::{Evaluator, Metrics};
use crate::outages::{OutageEvaluator, OutageReport};
use crate::output::{
    SolutionRecord, SolutionWriter, StateColumns, WriterOptions, NAV_FILE_NAME, STD_FILE_NAME,
};
use crate::pipeline::summary::RunObservers;
use crate::schema::{Scenario, SmootherMethod};
use estimator_core::{Filter, FilterObserver, StateLayout};
use ins_models::process::InsProcess;
use ins_models::rotation::quaternion_to_euler;
use ins_models::state::{InsBlocks, InsState};
use ins_models::ReferencePoint;
use nalgebra::Vector3;
use serde::Serialize;
use smoother::{take_recorder, RtsRecorder, SmootherOptions, SmootherReport};
use std::path::Path;

pub use crate::output::writer::{SMOOTHED_NAV_FILE_NAME, SMOOTHED_STD_FILE_NAME};

/// What the smoother did and how the smoothed solution scores (`summary.json` `smoothed`).
#[derive(Debug, Clone, Serialize)]
pub struct SmoothedSummary {
    /// The backward pass's counts (epochs, fallbacks, spill).
    pub smoother: SmootherReport,
    /// Accuracy of the smoothed solution against the reference.
    pub navfuse: Option<Metrics>,
    /// Drift of the smoothed solution inside the GNSS outages.
    pub outages: Option<OutageReport>,
    /// Wall-clock time of the backward pass and the smoothed outputs (s).
    pub wall_time_s: f64,
}

/// Whether the scenario asks for smoothing.
pub fn wanted(sc: &Scenario) -> bool {
    matches!(sc.smoother.as_ref().map(|s| s.method), Some(SmootherMethod::Rts))
}

/// The recorder to attach to `filter` (at its initial state and covariance).
pub fn recorder(filter: &Filter<InsState, InsProcess>) -> Box<dyn FilterObserver<InsState>> {
    Box::new(RtsRecorder::new(
        filter.layout(),
        filter.state(),
        filter.covariance().matrix(),
        filter.time_s(),
        SmootherOptions::default(),
    ))
}

/// What [`finish`] needs from the run.
pub struct SmoothContext<'a> {
    /// The layout and the INS blocks.
    pub layout: &'a StateLayout,
    /// The INS blocks.
    pub blocks: &'a InsBlocks,
    /// The output columns of the forward solution.
    pub columns: StateColumns,
    /// Folder the run writes into (None: nothing is written).
    pub write_dir: Option<&'a Path>,
    /// GPS week of the `.nav` file.
    pub gps_week: u32,
    /// The reference (empty: no scores).
    pub reference: &'a [ReferencePoint],
    /// The GNSS outage windows (s).
    pub windows: &'a [(f64, f64)],
    /// Write every this many full-rate samples (the scenario's `output.every_n_epochs`).
    pub every: u64,
}

/// Takes the recorder out of `observers` (if there is one), runs the backward pass and the
/// smoothed outputs; returns the smoothed summary, the other observers and the names of the
/// files written.
pub fn finish(
    observers: RunObservers,
    ctx: SmoothContext<'_>,
) -> Result<(Option<SmoothedSummary>, RunObservers, Vec<String>), ScenarioError> {
    let (rec, rest) = take_recorder::<InsState>(observers);
    let Some(rec) = rec else { return Ok((None, rest, Vec::new())) };
    let wall = std::time::Instant::now();
    let err = |e: smoother::SmootherError| ScenarioError::Other(e.to_string());
    let mut run = rec.smooth(|_| {}).map_err(err)?;
    let mut evaluator = (!ctx.reference.is_empty()).then(|| Evaluator::new(ctx.reference.to_vec()));
    let mut outage_eval = (!ctx.windows.is_empty() && !ctx.reference.is_empty())
        .then(|| OutageEvaluator::new(ctx.windows.to_vec()));
    // The smoothed files are written by a SolutionWriter in a folder of their own, then renamed.
    let sub = ctx.write_dir.map(|d| d.join(".smoothed"));
    let mut writer = match &sub {
        Some(d) => Some(SolutionWriter::create_with(
            d,
            ctx.columns.clone(),
            WriterOptions { csv: false, imu_errors: false },
        )?),
        None => None,
    };
    let (po, vo, ao) = (
        ctx.layout.offset(ctx.blocks.pos),
        ctx.layout.offset(ctx.blocks.vel),
        ctx.layout.offset(ctx.blocks.att),
    );
    let mut extra = Vec::new();
    let mut i: u64 = 0;
    run.for_each_output(|s| -> Result<(), ScenarioError> {
        i += 1;
        let x = s.state;
        let rpy = quaternion_to_euler(&x.pva.q_bn);
        let s3 = |o: usize| Vector3::new(s.sigma[o], s.sigma[o + 1], s.sigma[o + 2]);
        if let Some(ev) = evaluator.as_mut() {
            ev.push(s.t_s, &x.pva.pos, &x.pva.vel_n, &rpy, &s3(po), &s3(vo), &s3(ao));
        }
        if let Some(oe) = outage_eval.as_mut() {
            oe.push(s.t_s, &x.pva.pos, ctx.reference);
        }
        if let Some(w) = writer.as_mut() {
            if i.is_multiple_of(ctx.every) {
                crate::pipeline::solution::extra_values_into(x, &mut extra);
                w.write(&SolutionRecord {
                    t_s: s.t_s,
                    gps_week: ctx.gps_week,
                    pva: &x.pva,
                    rpy_rad: rpy,
                    extra_values: &extra,
                    sigma: s.sigma,
                    is_static: x.aux.is_static,
                })?;
            }
        }
        Ok(())
    })
    .map_err(err)?;
    let mut files = Vec::new();
    if let (Some(w), Some(sub), Some(dir)) = (writer, &sub, ctx.write_dir) {
        w.finish()?;
        for (from, to) in [(NAV_FILE_NAME, SMOOTHED_NAV_FILE_NAME), (STD_FILE_NAME, SMOOTHED_STD_FILE_NAME)] {
            let target = dir.join(to);
            std::fs::rename(sub.join(from), &target).map_err(|e| ScenarioError::Io {
                file: target.clone(),
                message: format!("cannot move the smoothed output: {e}"),
            })?;
            files.push(to.to_string());
        }
        let _ = std::fs::remove_dir_all(sub);
    }
    let summary = SmoothedSummary {
        smoother: run.report.clone(),
        navfuse: evaluator.map(Evaluator::finish),
        outages: outage_eval.map(OutageEvaluator::finish),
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
        "\n  RTS smoother: {} epochs, {} samples in {:.2} s; fallbacks: {} disagreement (> {} σ), {} covariance, {} gain; {:.1} MB spilled",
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

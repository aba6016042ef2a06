//! The run pipeline: readers (the IMU file streamed, the GNSS and speed files read once, see
//! [`crate::pipeline::inputs`]) → filter (mechanization, propagation, measurement plug-ins) →
//! writers and evaluation, as build → forward pass → finish ([`crate::pipeline`]), the
//! evaluators, the writers and the progress bar as epoch observers. One IMU epoch is processed
//! without heap allocation: the IMU reader reuses its line buffer, the filter works on
//! preallocated matrices, the writers format into reused buffers and the evaluator keeps only
//! the previous epoch.

use crate::error::ScenarioError;
use crate::load::LoadedScenario;
use crate::pipeline;
use crate::pipeline::inputs::MemoryRun;
use std::path::{Path, PathBuf};
use std::time::Instant;

pub use crate::pipeline::summary::*;

/// Runs a loaded scenario. Its outputs are staged and moved into the output folder only when
/// the run completes; the folder is locked meanwhile, and an output that is an input is refused
/// ([`crate::output::staging`]).
pub fn run(l: &LoadedScenario, opts: RunOptions) -> Result<RunSummary, ScenarioError> {
    run_observed(l, opts, Vec::new()).map(|(summary, _)| summary)
}

/// [`run`] with `observers` attached to the filter (they see every propagation, update and
/// step, see [`estimator_core::observer`]); returns them with the summary, for
/// [`estimator_core::Filter::observer`]-style downcasts (`&*o as &dyn std::any::Any`).
pub fn run_observed(
    l: &LoadedScenario,
    opts: RunOptions,
    observers: RunObservers,
) -> Result<(RunSummary, RunObservers), ScenarioError> {
    let out_dir: Option<PathBuf> =
        opts.out_dir.clone().or_else(|| l.scenario.output.dir.as_ref().map(|d| l.resolve(Path::new(d))));
    let mut back = Vec::new();
    let summary = crate::output::staging::staged_run(l, out_dir.clone(), |write_dir| {
        run_into(l, opts, out_dir, write_dir, (observers, &mut back), &MemoryRun::default())
    })?;
    Ok((summary, back))
}

/// [`run_observed`] with inputs in memory ([`MemoryRun`]): the tables in place of the files
/// they replace (read by the same readers: the same solution as from files holding the same
/// numbers), and only `opts.out_dir` written — not the scenario's `output.dir`: without
/// `opts.out_dir` no file is opened for writing, and with `memory.keep_solution` the solution's
/// columns are in [`RunSummary::solution`].
///
/// ```no_run
/// use scenarios::pipeline::inputs::{MemoryInputs, MemoryRun};
/// use scenarios::readers::array::ArrayTable;
/// let l = scenarios::load_scenario(std::path::Path::new("scenarios/kingston/default.yaml")).unwrap();
/// let imu = ArrayTable::new("imu", vec![/* t dθx dθy dθz dvx dvy dvz, … */], 7).unwrap();
/// let memory = MemoryRun { inputs: MemoryInputs { imu: Some(imu), ..Default::default() }, keep_solution: true };
/// let (summary, _) = scenarios::run::run_in_memory(&l, Default::default(), Vec::new(), &memory).unwrap();
/// assert!(summary.solution.is_some());
/// ```
pub fn run_in_memory(
    l: &LoadedScenario,
    opts: RunOptions,
    observers: RunObservers,
    memory: &MemoryRun,
) -> Result<(RunSummary, RunObservers), ScenarioError> {
    let out_dir = opts.out_dir.clone();
    let mut back = Vec::new();
    let roles = memory.inputs.roles();
    let summary = crate::output::staging::staged_run_except(l, out_dir.clone(), &roles, |write_dir| {
        run_into(l, opts, out_dir, write_dir, (observers, &mut back), memory)
    })?;
    Ok((summary, back))
}

/// [`run`] with its output folder `out_dir` (for the summary) and the folder the files are
/// written into, `write_dir` (the staging folder): build → forward pass → finish
/// ([`crate::pipeline`]).
fn run_into(
    l: &LoadedScenario,
    opts: RunOptions,
    out_dir: Option<PathBuf>,
    write_dir: Option<PathBuf>,
    (observers, observers_back): (RunObservers, &mut RunObservers),
    memory: &MemoryRun,
) -> Result<RunSummary, ScenarioError> {
    let wall = Instant::now();
    let mut built = pipeline::build::build(l, opts, write_dir, observers, memory)?;
    let pass = pipeline::forward::forward(&mut built)?;
    let (summary, back) = pipeline::finish::finish(l, built, pass, out_dir, wall, memory)?;
    *observers_back = back;
    Ok(summary)
}

//! The run pipeline in three stages, wired by [`crate::run`](mod@crate::run):
//!
//! 1. **build** ([`build`]): the inputs read and validated (the GNSS and speed files once, into
//!    shared memory unless large, [`inputs`]), the initial state, the filter with its
//!    measurement plug-ins, and the epoch observers of the run;
//! 2. **forward pass** ([`forward`]): every IMU epoch through the static gate (before the step),
//!    the IMU gap bridge and the filter, then every [`EpochObserver`];
//! 3. **finish** ([`finish`]): the observers' findings and the filter's statistics assembled
//!    into the [`RunSummary`](crate::RunSummary).
//!
//! The built-in observers are the accuracy evaluator ([`accuracy`]), the GNSS-alone scorer
//! ([`gnss_alone`]), the outage scorer ([`outage`]), the integrity monitor ([`integrity`]), the
//! solution writers ([`solution`]) and the progress bar ([`progress`]).
//!
//! With smoothing ([`smoothing`]), the accuracy, outage and solution observers are built a
//! second time and driven by the smoothed full-rate epochs after the backward pass (one code
//! path scores and writes both solutions).
//!
//! An [`EpochObserver`] sees the filter at the end of each IMU epoch, after the filter step and
//! the IMU gap bridge's re-anchoring (what the solution file holds), and may fail (a writer's
//! I/O error ends the run). The filter's own seam ([`estimator_core::FilterObserver`], attached
//! with [`crate::run_observed`]) sees each propagation and update inside a step.

pub mod accuracy;
pub mod backward;
pub mod build;
pub mod finish;
pub mod forward;
pub mod gnss_alone;
pub mod inputs;
pub mod integrity;
pub mod outage;
pub mod plausibility;
pub mod progress;
pub mod reversed_imu;
pub mod smoothing;
pub mod solution;
pub mod static_stage;
pub mod summary;

use crate::error::ScenarioError;
use crate::evaluation::Metrics;
use crate::integrity::IntegrityReport;
use crate::outages::OutageReport;
use estimator_core::Filter;
use ins_models::process::InsProcess;
use ins_models::state::InsState;
use nalgebra::Vector3;

/// The run's filter.
pub type InsFilter = Filter<InsState, InsProcess>;

/// The end of one IMU epoch of the forward pass, or one full-rate epoch of the smoothed pass
/// ([`smoothing`]: the same observers see the smoothed solution).
pub struct Epoch<'a> {
    /// The filter after the step (and after the IMU gap bridge's re-anchoring); `None` in the
    /// smoothed pass (no filter statistics belong to a smoothed epoch).
    pub filter: Option<&'a InsFilter>,
    /// The solution of this epoch: the filter's state, or the smoothed state.
    pub state: &'a InsState,
    /// Epochs processed so far, this one included (1 for the first).
    pub count: u64,
    /// Time of the IMU sample (s).
    pub t_s: f64,
    /// 1σ of every error-state component of `state`, √P_ii.
    pub sigma: &'a [f64],
    /// Roll, pitch, yaw of the nominal attitude of `state` (rad).
    pub rpy_rad: &'a Vector3<f64>,
    /// In the smoothed pass, the forward solution of the same epoch (`None` in the forward
    /// pass, where `state` is the forward solution).
    pub forward: Option<ForwardSolution<'a>>,
}

/// The forward solution beside a smoothed epoch ([`Epoch::forward`]).
#[derive(Clone, Copy)]
pub struct ForwardSolution<'a> {
    /// The forward state.
    pub state: &'a InsState,
    /// Its 1σ, √P_ii.
    pub sigma: &'a [f64],
}

/// The end of a pass (forward or smoothed), for [`EpochObserver::finish`].
pub struct PassEnd<'a> {
    /// The filter after the last epoch of the forward pass.
    pub filter: &'a InsFilter,
    /// First IMU epoch of the filter (s).
    pub t0_s: f64,
    /// Last processed IMU epoch (s).
    pub t_last_s: f64,
}

/// What the epoch observers found, collected by [`EpochObserver::finish`] for the summary.
#[derive(Default)]
pub struct Findings {
    /// Accuracy of the solution against the reference.
    pub navfuse: Option<Metrics>,
    /// Accuracy of the GNSS alone against the reference.
    pub gnss_alone: Option<Metrics>,
    /// The drift inside each GNSS outage.
    pub outages: Option<OutageReport>,
    /// The integrity monitor's verdict.
    pub integrity: Option<IntegrityReport>,
    /// Names of the files written in the output folder (the summary excepted).
    pub output_files: Vec<String>,
    /// The solution's columns, when the run keeps them in memory.
    pub solution: Option<crate::output::SolutionTable>,
}

/// Sees the filter at the end of every IMU epoch of a run, then reports once.
pub trait EpochObserver {
    /// At the end of each epoch.
    fn on_epoch(&mut self, e: &Epoch<'_>) -> Result<(), ScenarioError>;
    /// After the last epoch: what was found goes into `findings`.
    fn finish(self: Box<Self>, end: &PassEnd<'_>, findings: &mut Findings) -> Result<(), ScenarioError>;
}

/// The epoch observers of a run, called in this order.
pub type EpochObservers = Vec<Box<dyn EpochObserver>>;

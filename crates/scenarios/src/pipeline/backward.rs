//! The backward filter of the two-filter smoother (`smoother: { method: two_filter }`,
//! [`smoother::two_filter`]): the run's INS and measurements processed a second time, in
//! reverse time, after the forward pass.
//!
//! ## Reverse-time mechanization
//!
//! With τ = S − t, S = t_first + t_last (the forward pass's first and last epochs, so that
//! τ spans the same interval), the vehicle's motion run backwards is a motion on an Earth
//! rotating the other way: every angular rate changes sign (ω_ib ↦ −ω_ib, ω_ie ↦ −ω_ie),
//! every velocity too (v ↦ −v: dp/dτ = −dp/dt), second derivatives and the specific force do
//! not. The navigation equations (SPEC §2)
//!
//! > dv/dt = C_b^n f − (2 ω_ie + ω_en(v)) × v + g,
//! > dC_b^n/dt = C_b^n [ω_ib ×] − [(ω_ie + ω_en(v)) ×] C_b^n
//!
//! become, with v' = −v, ω' = −ω_ib and ω_en(v) = −ω_en(v') (the transport rate is linear in
//! v),
//!
//! > dv'/dτ = C_b^n f − (2 (−ω_ie) + ω_en(v')) × v' + g,
//! > dC_b^n/dτ = C_b^n [ω' ×] − [((−ω_ie) + ω_en(v')) ×] C_b^n:
//!
//! the same equations with the Earth rate negated. So the backward INS is the ordinary
//! mechanization (`ins_models::mechanization`, its linearisation F and the measurement
//! models, which take ω_ie from the state, `InsState::earth_rate_radps`) fed with
//! - the IMU samples in reverse order ([`super::reversed_imu`]: kept by the forward pass as it
//!   processes them, in bounded memory,
//!   spilled to a temporary file, and read back from the last): the increment of (t_{k−1}, t_k] becomes the sample
//!   ending at τ = S − t_{k−1} with Δθ ↦ −Δθ and Δv unchanged (gravity is the normal gravity,
//!   whose centrifugal term is even in ω_ie);
//! - the GNSS fixes at τ = S − t with their velocity negated (positions and σ unchanged),
//!   after the forward run's outage windows took theirs out (the same fixes are used);
//! - the speeds at τ = S − t, unsigned as they are (the odometer takes the sign of the
//!   predicted forward speed, negative backwards);
//! - the initial state: the forward filter's last state through `InsState::reversed_time`
//!   (velocity and gyro bias negated, Earth rate negated) — a linearisation point — with the
//!   prior covariance `smoother::backward_prior` (the forward final variances × 100,
//!   uncorrelated: nearly uninformative, see `smoother::two_filter`).
//!
//! Every plug-in of the scenario is built afresh and attached to these series; the IMU gap
//! bridge runs as in the forward pass, and the static detector continues from the forward
//! pass's (a self-configuring detector keeps the thresholds it learnt on the drive: started
//! afresh at the drive's end it configured itself on other samples, and on the rtklibexplorer
//! drive declared 45 % more static epochs, ZUPTs while moving that made the backward filter
//! diverge). Named data sources
//! (`data.sources`) have no known time reversal and make `two_filter` refuse the scenario, as
//! does `imu_model.adaptive_q` (its scales are adapted to the forward pass).

use super::build::{gap_bridge, resolve_after_s};
use super::inputs::{load_speed_input, GnssInput, MemoryRun};
use super::reversed_imu::ForwardImu;
use super::static_stage::StaticStage;
use super::InsFilter;
use crate::error::ScenarioError;
use crate::evaluation::gnss_alone;
use crate::load::LoadedScenario;
use crate::outages::in_outage;
use crate::pipeline::summary::imu_noise;
use crate::streams::gnss_std_use;
use estimator_core::{Filter, FilterOptions};
use ins_models::process::InsProcess;
use ins_models::state::InsState;
use ins_models::static_detector::self_configuring::ZeroVelocityDetector;
use ins_models::{GnssFix, ImuIncrement, SpeedSample};
use measurements::{SensorData, Series};
use smoother::{BackwardRecorder, SmootherOptions};
use std::sync::Arc;

/// What the backward run needs from the forward one.
pub struct BackwardContext<'a> {
    /// The scenario.
    pub l: &'a LoadedScenario,
    /// The in-memory inputs of the run (none: the files).
    pub memory: &'a MemoryRun,
    /// The forward filter after its last epoch.
    pub filter: &'a InsFilter,
    /// The forward pass's GNSS outage windows (s).
    pub windows: &'a [(f64, f64)],
    /// First and last epoch of the forward pass (s).
    pub span_s: (f64, f64),
    /// The smoother's options (memory budget, anchors).
    pub options: SmootherOptions,
    /// The forward pass's static detector after its last sample: the backward filter's
    /// detector continues from it (its thresholds, self-configured on the drive; its window
    /// holds the last samples, the backward pass's first).
    pub detector: Option<ZeroVelocityDetector>,
}

/// Mirrors a time: τ = S − t.
pub(crate) fn mirror(s: f64, t: f64) -> f64 {
    s - t
}

/// Runs the backward filter over the forward pass's span and returns its recorder, holding
/// its posterior at each of the forward epochs `forward_times_s` (ascending forward times);
/// `samples` are the IMU samples the forward pass processed.
pub fn run(
    ctx: &BackwardContext<'_>,
    forward_times_s: &[f64],
    samples: ForwardImu,
) -> Result<BackwardRecorder<InsState>, ScenarioError> {
    let l = ctx.l;
    let sc = &l.scenario;
    let refuse = |why: &str| ScenarioError::Other(format!("smoother.method two_filter: {why}"));
    if !sc.data.sources.is_empty() {
        return Err(refuse(
            "named data sources (data.sources) cannot be run in reverse time; use method: rts",
        ));
    }
    if sc.imu_model.adaptive_q.is_some() {
        return Err(refuse("imu_model.adaptive_q is not supported by the backward filter; use method: rts"));
    }
    let (t_first, t_last) = ctx.span_s;
    let s = t_first + t_last;
    let tol = sc.time.tolerance_s.max(1e-9);

    // The IMU samples of the forward span, kept by the forward pass (memory bounded), read
    // back in reverse.
    let mut reversed = samples.reversed(s)?;
    let nominal_dt_s = reversed.nominal_dt_s();
    let tau0 = mirror(s, t_last);
    let first_step = match reversed.next_increment() {
        Some(r) => r?,
        None => return Err(refuse("fewer than two IMU samples in the forward span")),
    };
    // The state's IMU memory at τ0 (the start of the first reversed increment).
    let first = ImuIncrement { t_s: tau0, ..first_step };

    // GNSS: the fixes the forward pass used, mirrored.
    let gnss: Series<GnssFix> = match &sc.data.gnss {
        Some(src) => {
            let std_use = gnss_std_use(&sc.measurements);
            let input = match &ctx.memory.inputs.gnss {
                Some(t) => GnssInput::load_table(src, t, std_use)?,
                None => GnssInput::load(src, l.resolve(&src.path), std_use, false)?,
            };
            let mut fixes = Vec::new();
            for f in input.stream()? {
                let f = f?;
                if in_outage(ctx.windows, f.t_s) || f.t_s < t_first - tol || f.t_s > t_last + tol {
                    continue;
                }
                fixes.push(GnssFix { t_s: mirror(s, f.t_s), vel_n: f.vel_n.map(|v| -v), ..f });
            }
            fixes.reverse();
            Series::from(fixes)
        }
        None => Series::default(),
    };
    let speed: Series<SpeedSample> = match &sc.data.speed {
        Some(src) => {
            let fwd = load_speed_input(src, l.resolve(&src.path), ctx.memory.inputs.speed.as_ref())?;
            let mut v = Vec::new();
            for sp in fwd.open().map_err(|e| ScenarioError::Other(e.0))? {
                let sp = sp.map_err(|e| ScenarioError::Other(e.0))?;
                if sp.t_s >= t_first - tol && sp.t_s <= t_last + tol {
                    v.push(SpeedSample { t_s: mirror(s, sp.t_s), ..sp });
                }
            }
            v.reverse();
            Series::from(v)
        }
        None => Series::default(),
    };

    // The filter: the forward final state in reverse time, the nearly uninformative prior.
    let layout = ctx.filter.layout().clone();
    let xf = ctx.filter.state();
    let mut x0 = xf.reversed_time();
    let probe = InsState::new(x0.pva, x0.imu_errors, x0.blocks, &first);
    x0.t_s = probe.t_s;
    x0.imu_prev = probe.imu_prev;
    x0.imu_raw = probe.imu_raw;
    x0.aux = Default::default();
    let p0 = smoother::backward_prior(ctx.filter.covariance().matrix());
    let noise = imu_noise(&sc.imu_model);
    let process = InsProcess::with_extra(noise, sc.imu_model.position_method, &layout, &x0.extra)
        .map_err(|e| l.invalid("imu_model", e))?;
    let plugins: Vec<Box<dyn measurements::InsMeasurement>> = crate::load::measurements_of(l)?;
    let needs_detector = plugins.iter().any(|m| matches!(m.name(), "zupt" | "zaru"));
    let detector = crate::static_gate::build(sc.static_detector.as_ref(), needs_detector, &noise)
        .map_err(|e| l.invalid("static_detector", e))?
        .map(|(fresh, gate)| (ctx.detector.clone().unwrap_or(fresh), gate));
    x0.aux.is_static = detector.as_ref().map(|(d, _)| ZeroVelocityDetector::is_static(d));
    let lever_arms = gnss_alone::lever_arms_of(&plugins);
    let mut filter = Filter::new(
        layout.clone(),
        x0,
        process,
        p0.clone(),
        tau0,
        FilterOptions {
            time_tolerance_s: sc.time.tolerance_s,
            record_updates: false,
            covariance_every: sc.time.covariance_every_n_epochs,
        },
    )?;
    let targets: Vec<f64> = forward_times_s.iter().rev().map(|&t| mirror(s, t)).collect();
    filter.add_observer(Box::new(BackwardRecorder::new(
        &layout,
        filter.state(),
        &p0,
        tau0,
        targets,
        ctx.options,
    )));
    let data = SensorData { gnss, speed, sources: Default::default() };
    let time_base = measurements::TimeBase { start_s: tau0, end_s: Some(mirror(s, t_first)) };
    let mut attach_ctx = measurements::AttachContext::new(&data, l.base_dir(), time_base);
    for (k, mut m) in plugins.into_iter().enumerate() {
        m.attach_in(&mut attach_ctx).map_err(|e| l.invalid(&format!("measurements[{k}]"), e.to_string()))?;
        filter.add_measurement(m)?;
    }
    drop(attach_ctx);
    let o_vel = layout.offset(filter.state().blocks.vel);
    let windows: Vec<(f64, f64)> =
        ctx.windows.iter().map(|&(a, b)| (mirror(s, b), mirror(s, a))).rev().collect();
    let mut static_stage = detector.map(|(d, g)| {
        let has_gnss = sc.data.gnss.is_some();
        StaticStage::new(d, g, o_vel, has_gnss, windows, resolve_after_s(sc), Arc::from(Vec::new()), tau0)
    });
    let mut gaps = gap_bridge(&filter, nominal_dt_s, sc, &data.gnss, lever_arms.position_m);
    let backward_err = |e: ScenarioError| ScenarioError::Other(format!("backward filter (two_filter): {e}"));
    for sample in std::iter::once(Ok(first_step)).chain(reversed) {
        let sample = &sample?;
        if let Some(st) = static_stage.as_mut() {
            st.before_step(&mut filter, sample);
        }
        gaps.bridge(&mut filter, sample).map_err(|e| backward_err(ScenarioError::from(e)))?;
        filter.step(sample).map_err(|e| backward_err(ScenarioError::from(e)))?;
        gaps.after_step(&mut filter);
    }
    smoother::take_backward::<InsState>(filter.take_observers())
        .ok_or_else(|| ScenarioError::Other("backward filter: its recorder is missing".into()))
}

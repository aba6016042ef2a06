//! The driver on a linear 1-D constant-velocity system against a hand-written textbook Kalman
//! filter: same estimates, the interval split at measurement epochs, χ² gating.

use estimator_core::*;
use nalgebra::{DMatrix, Matrix2, Vector2};

#[derive(Clone, Debug)]
struct Cv {
    x: Vector2<f64>,
}

impl ErrorState for Cv {
    fn inject(&mut self, _l: &StateLayout, dx: &[f64]) {
        self.x += Vector2::new(dx[0], dx[1]);
    }
    fn difference(&self, _l: &StateLayout, other: &Self, out: &mut [f64]) {
        out[0] = self.x[0] - other.x[0];
        out[1] = self.x[1] - other.x[1];
    }
    fn check_finite(&self) -> Result<(), String> {
        if self.x.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err("pv".into())
        }
    }
}

struct CvProcess {
    q: f64,
}

impl ProcessModel<Cv> for CvProcess {
    type Input = TimeSpan;
    fn propagate(&mut self, x: &mut Cv, u: &TimeSpan, out: &mut Transition) -> Result<(), ProcessError> {
        let dt = u.dt_s();
        x.x[0] += x.x[1] * dt;
        out.phi = DMatrix::from_row_slice(2, 2, &[1.0, dt, 0.0, 1.0]);
        out.q = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.0, self.q * dt]);
        out.dt_s = dt;
        Ok(())
    }
}

struct PosMeas {
    data: Vec<(f64, f64)>,
    next: usize,
    staged: f64,
    blocks: Vec<BlockId>,
    gate: Gate,
}

impl Measurement<Cv> for PosMeas {
    fn name(&self) -> &str {
        "pos"
    }
    fn dim(&self) -> usize {
        1
    }
    fn bind(&mut self, l: &StateLayout) -> Result<(), MeasurementError> {
        self.blocks = vec![l.require("pv")?];
        Ok(())
    }
    fn blocks(&self) -> &[BlockId] {
        &self.blocks
    }
    fn gate(&self) -> Gate {
        self.gate
    }
    fn next_time(&self) -> Option<f64> {
        self.data.get(self.next).map(|d| d.0)
    }
    fn prepare(&mut self, t: f64, tol: f64, _x: &Cv) -> bool {
        while self.next < self.data.len() && self.data[self.next].0 < t - tol {
            self.next += 1;
        }
        match self.data.get(self.next) {
            Some(&(td, z)) if (td - t).abs() <= tol => {
                self.staged = z;
                self.next += 1;
                true
            }
            _ => false,
        }
    }
    fn linearize(&self, x: &Cv, lin: &mut Linearization) -> Result<(), MeasurementError> {
        lin.residual[0] = self.staged - x.x[0];
        lin.h[(0, 0)] = 1.0;
        lin.h[(0, 1)] = 0.0;
        lin.r[(0, 0)] = 0.25;
        Ok(())
    }
}

fn make(data: Vec<(f64, f64)>, gate: Gate) -> Filter<Cv, CvProcess> {
    let mut layout = StateLayout::new();
    layout.add("pv", 2).unwrap();
    let mut f = Filter::new(
        layout,
        Cv { x: Vector2::new(0.0, 1.0) },
        CvProcess { q: 0.01 },
        DMatrix::identity(2, 2),
        0.0,
        FilterOptions { record_updates: true, ..Default::default() },
    )
    .unwrap();
    f.add_measurement(Box::new(PosMeas { data, next: 0, staged: 0.0, blocks: vec![], gate })).unwrap();
    f
}

#[test]
fn matches_textbook_kalman_filter_with_split_intervals() {
    // Measurements at t = 0.35, 1.0, 1.65 … (not on the 0.5 s input grid, except 1.0).
    let data: Vec<(f64, f64)> =
        (0..10).map(|i| (0.35 + 0.65 * i as f64, 1.1 * (0.35 + 0.65 * i as f64))).collect();
    let mut f = make(data.clone(), Gate::None);
    for k in 1..=14 {
        f.step(&TimeSpan::new(0.5 * (k - 1) as f64, 0.5 * k as f64)).unwrap();
    }
    // Textbook filter over the same event times.
    let mut times: Vec<f64> = (1..=14).map(|k| 0.5 * k as f64).collect();
    times.extend(data.iter().map(|d| d.0).filter(|&t| t < 7.0));
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    times.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    let mut x = Vector2::new(0.0, 1.0);
    let mut p = Matrix2::identity();
    let mut t_prev = 0.0;
    for t in times {
        let dt: f64 = t - t_prev;
        let phi = Matrix2::new(1.0, dt, 0.0, 1.0);
        let q = Matrix2::new(0.0, 0.0, 0.0, 0.01 * dt);
        x = phi * x;
        p = phi * (p + q * 0.5) * phi.transpose() + q * 0.5;
        if let Some(&(_, z)) = data.iter().find(|d| (d.0 - t).abs() < 1e-9) {
            let h = nalgebra::RowVector2::new(1.0, 0.0);
            let s = (h * p * h.transpose())[(0, 0)] + 0.25;
            let k = p * h.transpose() / s;
            x += k * (z - x[0]);
            p = (Matrix2::identity() - k * h) * p;
        }
        t_prev = t;
    }
    assert!((f.state().x - x).amax() < 1e-10, "{} vs {}", f.state().x, x);
    let pf = f.covariance().matrix();
    for i in 0..2 {
        for j in 0..2 {
            assert!((pf[(i, j)] - p[(i, j)]).abs() < 1e-10);
        }
    }
    assert_eq!(f.stats()[0].accepted, data.iter().filter(|d| d.0 < 7.0).count() as u64);
}

#[test]
fn gate_rejects_an_outlier_and_counts_it() {
    let mut data: Vec<(f64, f64)> = (1..=10).map(|i| (i as f64, 1.0 * i as f64)).collect();
    data[5].1 += 50.0;
    let mut f = make(data, Gate::ChiSquare { probability: 0.999, reacquire_after: 0 });
    for k in 1..=10 {
        f.step(&TimeSpan::new((k - 1) as f64, k as f64)).unwrap();
    }
    let s = &f.stats()[0];
    assert_eq!((s.accepted, s.rejected), (9, 1));
    let rec = f.records().iter().find(|r| !r.outcome.accepted).unwrap();
    assert!((rec.outcome.t_s - 6.0).abs() < 1e-12 && rec.outcome.nis > 100.0);
}

#[test]
fn gate_reacquires_when_the_rejected_data_agree_and_the_filter_drifted() {
    // The vehicle speeds up from 1 to 5 m/s at t = 4; the filter (small process noise) keeps
    // 1 m/s: the residuals grow steadily (4, 8, 12 m), agree with a line and connect to the
    // last accepted one, so after 3 rejections the filter is taken to be wrong.
    let data: Vec<(f64, f64)> =
        (1..=20).map(|i| (i as f64, i as f64 + if i > 4 { 4.0 * (i - 4) as f64 } else { 0.0 })).collect();
    let end = data[19].1;
    let mut f = make(data, Gate::ChiSquare { probability: 0.999, reacquire_after: 3 });
    for k in 1..=20 {
        f.step(&TimeSpan::new((k - 1) as f64, k as f64)).unwrap();
    }
    let s = &f.stats()[0];
    assert!(s.rejected >= 3 && s.reacquired >= 1, "{s:?}");
    assert_eq!(f.resets().len() as u64, s.reacquired);
    assert!(f.resets().iter().all(|r| !r.after_jump && r.rejections == 3), "{:?}", f.resets());
    // Without re-acquisition the filter would have stayed near 20 m, locked out.
    assert!((f.state().x[0] - end).abs() < 15.0, "{} vs {end}", f.state().x);
    // Without it (0), locked out for good.
    let data: Vec<(f64, f64)> =
        (1..=20).map(|i| (i as f64, i as f64 + if i > 4 { 4.0 * (i - 4) as f64 } else { 0.0 })).collect();
    let mut f = make(data, Gate::ChiSquare { probability: 0.999, reacquire_after: 0 });
    for k in 1..=20 {
        f.step(&TimeSpan::new((k - 1) as f64, k as f64)).unwrap();
    }
    assert!((f.state().x[0] - end).abs() > 50.0 && f.stats()[0].reacquired == 0);
}

#[test]
fn a_jumped_block_of_data_is_held_out() {
    // A 50 m jump at t = 5 that persists: the data moved, not the filter (which cannot move
    // discontinuously): rejected for the whole block.
    let data: Vec<(f64, f64)> =
        (1..=30).map(|i| (i as f64, i as f64 + if i >= 5 { 50.0 } else { 0.0 })).collect();
    let mut f = make(data, Gate::ChiSquare { probability: 0.999, reacquire_after: 3 });
    for k in 1..=30 {
        f.step(&TimeSpan::new((k - 1) as f64, k as f64)).unwrap();
    }
    let s = &f.stats()[0];
    assert_eq!((s.accepted, s.rejected, s.reacquired), (4, 26, 0), "{s:?}");
    assert!((f.state().x[0] - 30.0).abs() < 1.0, "{}", f.state().x);
}

#[test]
fn time_going_backwards_is_an_error() {
    let mut f = make(vec![], Gate::None);
    f.step(&TimeSpan::new(0.0, 1.0)).unwrap();
    let e = f.step(&TimeSpan::new(1.0, 0.5)).unwrap_err();
    assert!(matches!(e, FilterError::NonMonotonicTime { .. }));
}

#[test]
fn low_rate_covariance_propagation_stays_close_and_flushes_before_updates() {
    let data: Vec<(f64, f64)> = (1..=20).map(|i| (i as f64, 1.05 * i as f64)).collect();
    let run = |every: u32| {
        let mut layout = StateLayout::new();
        layout.add("pv", 2).unwrap();
        let mut f = Filter::new(
            layout,
            Cv { x: Vector2::new(0.0, 1.0) },
            CvProcess { q: 0.01 },
            DMatrix::identity(2, 2),
            0.0,
            FilterOptions { covariance_every: every, ..Default::default() },
        )
        .unwrap();
        f.add_measurement(Box::new(PosMeas {
            data: data.clone(),
            next: 0,
            staged: 0.0,
            blocks: vec![],
            gate: Gate::None,
        }))
        .unwrap();
        for k in 1..=200 {
            f.step(&TimeSpan::new(0.1 * (k - 1) as f64, 0.1 * k as f64)).unwrap();
        }
        f.flush_covariance();
        (f.state().x, f.covariance().matrix().clone(), f.stats()[0].accepted)
    };
    let (x1, p1, n1) = run(1);
    let (x4, p4, n4) = run(4);
    assert_eq!(n1, n4);
    // Φ of a constant-velocity model accumulates exactly; only Q is first order.
    assert!((x1 - x4).amax() < 1e-3, "{x1} vs {x4}");
    assert!((&p1 - &p4).amax() < 0.02 * p1.amax(), "{p1} vs {p4}");
}

/// A measurement that tightens its gate after its first update: the filter re-reads the gate
/// before every update, and tells the measurement the innovation detail first.
struct Tightening {
    inner: PosMeas,
    updates: usize,
    s_seen: Vec<f64>,
}

impl Measurement<Cv> for Tightening {
    fn name(&self) -> &str {
        "tightening"
    }
    fn dim(&self) -> usize {
        1
    }
    fn bind(&mut self, l: &StateLayout) -> Result<(), MeasurementError> {
        self.inner.bind(l)
    }
    fn blocks(&self) -> &[BlockId] {
        self.inner.blocks()
    }
    fn gate(&self) -> Gate {
        if self.updates == 0 {
            Gate::None
        } else {
            // χ²(1) quantile of 0.5 ≈ 0.455.
            Gate::ChiSquare { probability: 0.5, reacquire_after: 0 }
        }
    }
    fn next_time(&self) -> Option<f64> {
        self.inner.next_time()
    }
    fn prepare(&mut self, t: f64, tol: f64, x: &Cv) -> bool {
        self.inner.prepare(t, tol, x)
    }
    fn linearize(&self, x: &Cv, lin: &mut Linearization) -> Result<(), MeasurementError> {
        self.inner.linearize(x, lin)
    }
    fn innovation(&mut self, d: &Innovation<'_>) {
        assert_eq!(d.columns, &[0, 1]);
        self.s_seen.push(d.s[(0, 0)]);
    }
    fn finish(&mut self, _o: &UpdateOutcome) {
        self.updates += 1;
    }
    fn report(&self) -> Option<serde_json::Value> {
        Some(serde_json::json!({ "updates": self.updates }))
    }
}

#[test]
fn a_measurement_may_change_its_gate_between_updates() {
    let mut layout = StateLayout::new();
    layout.add("pv", 2).unwrap();
    let mut f = Filter::new(
        layout,
        Cv { x: Vector2::new(0.0, 1.0) },
        CvProcess { q: 0.01 },
        DMatrix::identity(2, 2),
        0.0,
        FilterOptions::default(),
    )
    .unwrap();
    // The first datum passes (no gate yet), the second (7 m off) meets the tightened gate.
    let data = vec![(1.0, 4.0), (2.0, 12.0)];
    let inner = PosMeas { data, next: 0, staged: 0.0, blocks: vec![], gate: Gate::None };
    f.add_measurement(Box::new(Tightening { inner, updates: 0, s_seen: Vec::new() })).unwrap();
    for k in 1..=2 {
        f.step(&TimeSpan::new((k - 1) as f64, k as f64)).unwrap();
    }
    let s = &f.stats()[0];
    assert_eq!((s.accepted, s.rejected), (1, 1), "{s:?}");
    let reports = f.reports();
    assert_eq!(reports.len(), 1);
    assert_eq!(reports[0].1["updates"], 2);
}

// ---------------------------------------------------------------------------------------------
// The driver's bookkeeping, read back (issue 15: written against the mutants of `filter.rs`).

/// A deferred prediction as the observer saw it.
struct Deferred {
    t_s: f64,
    intervals: u32,
    dt_s: f64,
    phi: DMatrix<f64>,
    /// P after it.
    p: DMatrix<f64>,
}

/// What an observer saw, copied out of the views.
#[derive(Default)]
struct Log {
    /// (t0, t1, P⁻ given) of every propagation interval.
    intervals: Vec<(f64, f64, bool)>,
    /// Every deferred prediction.
    deferred: Vec<Deferred>,
    /// (t, covariance pending) of every step end.
    step_ends: Vec<(f64, bool)>,
    /// (offset, variance) of every inflation.
    inflations: Vec<(usize, Vec<f64>)>,
    /// The components of every reset.
    resets: Vec<Vec<(usize, f64)>>,
    /// (accepted, over bound, threshold) of every update.
    updates: Vec<(bool, bool, f64)>,
}

impl FilterObserver<Cv> for Log {
    fn on_propagate(&mut self, p: &observer::Propagation<'_, Cv>) {
        self.intervals.push((p.t0_s, p.t1_s, p.covariance.is_some()));
    }
    fn on_deferred_prediction(&mut self, d: &observer::DeferredPrediction<'_>) {
        self.deferred.push(Deferred {
            t_s: d.t_s,
            intervals: d.intervals,
            dt_s: d.transition.dt_s,
            phi: d.transition.phi.clone(),
            p: d.covariance.clone(),
        });
    }
    fn on_step_end(&mut self, e: &observer::StepEnd<'_, Cv>) {
        self.step_ends.push((e.t_s, e.covariance_pending));
    }
    fn on_inflation(&mut self, i: &observer::Inflation<'_>) {
        self.inflations.push((i.offset, i.variance.to_vec()));
    }
    fn on_reset(&mut self, r: &observer::Reset<'_>) {
        self.resets.push(r.components.to_vec());
    }
    fn on_update(&mut self, u: &observer::Update<'_, Cv>) {
        self.updates.push((u.gate.accepted, u.gate.over_bound, u.gate.threshold));
    }
}

/// A filter over "pv" with P0 = `p0`, the options given and a [`Log`] attached.
fn logged(p0: DMatrix<f64>, options: FilterOptions, velocity: f64) -> Filter<Cv, CvProcess> {
    let mut layout = StateLayout::new();
    layout.add("pv", 2).unwrap();
    let mut f =
        Filter::new(layout, Cv { x: Vector2::new(0.0, velocity) }, CvProcess { q: 0.01 }, p0, 0.0, options)
            .unwrap();
    f.add_observer(Box::<Log>::default());
    f
}

fn log(f: &Filter<Cv, CvProcess>) -> &Log {
    f.observer::<Log>().expect("the Log observer is attached")
}

/// With `covariance_every` = 3, P stays P0 for two intervals and is then propagated once with
/// Φ_acc = I + Σ(Φ_k − I) = [[1, 3·dt], [0, 1]] and Q_acc = Σ Q_k (exact for this Φ), as the
/// deferred-prediction view reports (3 intervals, 3·dt); the step ends say when P lags.
#[test]
fn covariance_every_defers_the_prediction_and_reports_it() {
    let p0 = DMatrix::from_row_slice(2, 2, &[2.0, 0.5, 0.5, 3.0]);
    let mut f = logged(p0.clone(), FilterOptions { covariance_every: 3, ..Default::default() }, 1.0);
    for k in 1..=2 {
        f.step(&TimeSpan::new(0.5 * (k - 1) as f64, 0.5 * k as f64)).unwrap();
        assert_eq!(f.covariance().matrix(), &p0, "P lags until the third interval");
    }
    f.step(&TimeSpan::new(1.0, 1.5)).unwrap();
    let phi = DMatrix::from_row_slice(2, 2, &[1.0, 1.5, 0.0, 1.0]);
    let q = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.0, 3.0 * 0.01 * 0.5]);
    let expect = &phi * (&p0 + &q * 0.5) * phi.transpose() + &q * 0.5;
    assert!((f.covariance().matrix() - &expect).amax() < 1e-12, "{} vs {expect}", f.covariance().matrix());
    let l = log(&f);
    assert_eq!(l.intervals, [(0.0, 0.5, false), (0.5, 1.0, false), (1.0, 1.5, false)]);
    assert_eq!(l.step_ends, [(0.5, true), (1.0, true), (1.5, false)]);
    assert_eq!(l.deferred.len(), 1);
    let Deferred { t_s: t, intervals: n, dt_s: dt, phi: phi_seen, p: p_seen } = &l.deferred[0];
    assert_eq!((*t, *n), (1.5, 3));
    assert!((dt - 1.5).abs() < 1e-12, "dt {dt}");
    assert!((phi_seen - &phi).amax() < 1e-12, "Φ_acc {phi_seen}");
    assert_eq!(p_seen, f.covariance().matrix());
    // One more interval is pending until `flush_covariance` applies it (one interval).
    let p3 = f.covariance().matrix().clone();
    f.step(&TimeSpan::new(1.5, 2.0)).unwrap();
    assert_eq!(f.covariance().matrix(), &p3);
    f.flush_covariance();
    let (phi1, q1) = (DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]), &q / 3.0);
    let expect = &phi1 * (&p3 + &q1 * 0.5) * phi1.transpose() + &q1 * 0.5;
    assert!((f.covariance().matrix() - &expect).amax() < 1e-12, "{} vs {expect}", f.covariance().matrix());
    assert_eq!(
        log(&f).deferred.iter().map(|d| (d.t_s, d.intervals)).collect::<Vec<_>>(),
        [(1.5, 3), (2.0, 1)]
    );
    f.flush_covariance();
    assert_eq!(log(&f).deferred.len(), 2, "nothing pending: no prediction");
    // Every interval: P⁻ given with each propagation, no deferred prediction.
    let mut g = logged(p0.clone(), FilterOptions::default(), 1.0);
    g.step(&TimeSpan::new(0.0, 0.5)).unwrap();
    assert_ne!(g.covariance().matrix(), &p0);
    assert_eq!(log(&g).intervals, [(0.0, 0.5, true)]);
    assert_eq!(log(&g).step_ends, [(0.5, false)]);
    assert!(log(&g).deferred.is_empty());
    assert_eq!(g.observers().len(), 1);
    assert_eq!(g.take_observers().len(), 1);
    assert!(g.observers().is_empty() && g.observer::<Log>().is_none());
}

/// `inflate_diagonal` adds the finite positive variances only, `reset_components` re-anchors
/// the components in range with a finite non-negative variance (row and column zeroed), and
/// the observers see both (the reset with the components applied).
#[test]
fn inflation_and_reset_edit_p_and_tell_the_observers() {
    let p0 = DMatrix::from_row_slice(2, 2, &[2.0, 0.5, 0.5, 3.0]);
    let mut f = logged(p0, FilterOptions::default(), 1.0);
    let pv = f.layout().require("pv").unwrap();
    f.inflate_diagonal(pv, &[0.25, -1.0]);
    f.inflate_diagonal(pv, &[f64::INFINITY, f64::NAN]);
    assert_eq!(f.covariance().matrix(), &DMatrix::from_row_slice(2, 2, &[2.25, 0.5, 0.5, 3.0]));
    assert_eq!(log(&f).inflations.len(), 2);
    assert_eq!(log(&f).inflations[0], (0, vec![0.25, -1.0]));
    // Index 2 = n is out of range, −1 and NaN are not variances.
    f.reset_components(&[(0, 4.0), (1, -1.0), (2, 1.0), (1, f64::NAN)]);
    assert_eq!(f.covariance().matrix(), &DMatrix::from_row_slice(2, 2, &[4.0, 0.0, 0.0, 3.0]));
    // A zero variance is one.
    f.reset_components(&[(1, 0.0)]);
    assert_eq!(f.covariance().matrix(), &DMatrix::from_row_slice(2, 2, &[4.0, 0.0, 0.0, 0.0]));
    assert_eq!(log(&f).resets, [vec![(0, 4.0)], vec![(1, 0.0)]]);
}

/// A plug-in with an absolute bound on its residual (and no χ² gate), optionally re-weighting
/// R after the gate (R·4), counting the `reweight` calls.
struct Bounded {
    inner: PosMeas,
    bound: Option<f64>,
    reweights: bool,
    reweighted: usize,
}

impl Measurement<Cv> for Bounded {
    fn name(&self) -> &str {
        "bounded"
    }
    fn dim(&self) -> usize {
        1
    }
    fn bind(&mut self, l: &StateLayout) -> Result<(), MeasurementError> {
        self.inner.bind(l)
    }
    fn blocks(&self) -> &[BlockId] {
        self.inner.blocks()
    }
    fn gate(&self) -> Gate {
        self.inner.gate()
    }
    fn max_residual(&self) -> Option<f64> {
        self.bound
    }
    fn next_time(&self) -> Option<f64> {
        self.inner.next_time()
    }
    fn prepare(&mut self, t: f64, tol: f64, x: &Cv) -> bool {
        self.inner.prepare(t, tol, x)
    }
    fn linearize(&self, x: &Cv, lin: &mut Linearization) -> Result<(), MeasurementError> {
        self.inner.linearize(x, lin)
    }
    fn reweights(&self) -> bool {
        self.reweights
    }
    fn reweight(
        &mut self,
        _residual: &nalgebra::DVector<f64>,
        _s: nalgebra::DMatrixView<'_, f64>,
        r: &mut DMatrix<f64>,
    ) {
        self.reweighted += 1;
        r[(0, 0)] *= 4.0;
    }
    fn report(&self) -> Option<serde_json::Value> {
        Some(serde_json::json!({ "reweighted": self.reweighted }))
    }
}

fn bounded(data: Vec<(f64, f64)>, gate: Gate, bound: Option<f64>, reweights: bool) -> Box<Bounded> {
    let inner = PosMeas { data, next: 0, staged: 0.0, blocks: vec![], gate };
    Box::new(Bounded { inner, bound, reweights, reweighted: 0 })
}

/// One scalar update of x = (0 + 1·1, 1) with P = Φ (I + ½Q) Φᵀ + ½Q (t = 1) by z with
/// variance `r`: the textbook Kalman filter.
fn textbook_first_update(z: f64, r: f64) -> Vector2<f64> {
    let phi = Matrix2::new(1.0, 1.0, 0.0, 1.0);
    let q = Matrix2::new(0.0, 0.0, 0.0, 0.01);
    let p = phi * (Matrix2::identity() + q * 0.5) * phi.transpose() + q * 0.5;
    let k = p.column(0) / (p[(0, 0)] + r);
    Vector2::new(1.0, 1.0) + k * (z - 1.0)
}

/// A residual of exactly the bound is applied, one beyond it is rejected (counted by bound,
/// reported with a −∞ threshold) although there is no χ² gate.
#[test]
fn a_residual_beyond_the_bound_is_rejected_whatever_the_gate() {
    let mut f = logged(DMatrix::identity(2, 2), FilterOptions::default(), 1.0);
    // At t = 1, x = 1 exactly: the residual is 5 exactly; at t = 2 it is ≈ 9.
    f.add_measurement(bounded(vec![(1.0, 6.0), (2.0, 15.0)], Gate::None, Some(5.0), false)).unwrap();
    f.step(&TimeSpan::new(0.0, 1.0)).unwrap();
    assert!((f.state().x - textbook_first_update(6.0, 0.25)).amax() < 1e-12);
    f.step(&TimeSpan::new(1.0, 2.0)).unwrap();
    let s = f.stats_of(0).unwrap();
    assert_eq!((s.accepted, s.rejected, s.rejected_by_bound), (1, 1, 1), "{s:?}");
    assert!(f.stats_of(1).is_none());
    let l = log(&f);
    assert_eq!(l.updates.len(), 2);
    assert_eq!((l.updates[0].0, l.updates[0].1), (true, false));
    assert_eq!(l.updates[1], (false, true, f64::NEG_INFINITY));
}

/// A re-weighting plug-in is gated with its own R, then applied with the R it rewrote (R·4);
/// a datum the gate refuses is not re-weighted; a plug-in that does not re-weight is never
/// asked to.
#[test]
fn a_reweighting_plugin_is_gated_first_then_applied_with_its_new_r() {
    let gate = Gate::ChiSquare { probability: 0.99, reacquire_after: 0 };
    let mut f = logged(DMatrix::identity(2, 2), FilterOptions::default(), 1.0);
    // z = 2 at t = 1: residual 1, inside the gate; z = 60 at t = 2: far outside.
    f.add_measurement(bounded(vec![(1.0, 2.0), (2.0, 60.0)], gate, None, true)).unwrap();
    f.add_measurement(bounded(vec![(1.0, 2.0), (2.0, 60.0)], gate, None, false)).unwrap();
    let mut g = logged(DMatrix::identity(2, 2), FilterOptions::default(), 1.0);
    g.add_measurement(bounded(vec![(1.0, 2.0)], gate, None, true)).unwrap();
    g.step(&TimeSpan::new(0.0, 1.0)).unwrap();
    assert!((g.state().x - textbook_first_update(2.0, 4.0 * 0.25)).amax() < 1e-12, "{}", g.state().x);
    for k in 1..=2 {
        f.step(&TimeSpan::new((k - 1) as f64, k as f64)).unwrap();
    }
    let stats = f.stats();
    assert_eq!((stats[0].accepted, stats[0].rejected), (1, 1));
    let reports = f.reports();
    assert_eq!(reports.len(), 2);
    assert_eq!(
        (reports[0].1["reweighted"].as_u64(), reports[1].1["reweighted"].as_u64()),
        (Some(1), Some(0))
    );
}

/// The statistics read back: name and dimension, the NIS sums of the accepted and of all
/// tested updates (against the records), their mean, the filter time and its parts.
#[test]
fn statistics_time_and_parts_read_back() {
    let mut data: Vec<(f64, f64)> = (1..=6).map(|i| (i as f64, 1.02 * i as f64)).collect();
    data[3].1 += 40.0;
    let mut f = make(data, Gate::ChiSquare { probability: 0.999, reacquire_after: 0 });
    for k in 1..=6 {
        f.step(&TimeSpan::new((k - 1) as f64, k as f64)).unwrap();
    }
    assert_eq!(f.time_s(), 6.0);
    let s = f.stats_of(0).unwrap().clone();
    assert_eq!(f.stats(), std::slice::from_ref(&s));
    assert_eq!((s.name.as_str(), s.dim, s.accepted, s.rejected), ("pos", 1, 5, 1));
    let nis = |accepted_only: bool| -> f64 {
        f.records().iter().filter(|r| r.outcome.accepted || !accepted_only).map(|r| r.outcome.nis).sum()
    };
    assert!(nis(true) > 0.0 && nis(false) > nis(true) + 100.0);
    assert!((s.nis_sum_accepted - nis(true)).abs() < 1e-12 * nis(false));
    assert!((s.nis_sum_all - nis(false)).abs() < 1e-12 * nis(false));
    assert_eq!(s.mean_nis_accepted(), Some(s.nis_sum_accepted / 5.0));
    let x = f.state().x;
    let p = f.covariance().matrix().clone();
    let (state, process, p_out) = f.into_parts();
    assert_eq!((state.x, process.q, p_out), (x, 0.01, p));
}

/// The mean NIS is the sum over the count, and none without an accepted update.
#[test]
fn mean_nis_of_the_accepted_updates() {
    let mut s = MeasurementStats::default();
    assert_eq!(s.mean_nis_accepted(), None);
    s.nis_sum_accepted = 3.0;
    s.accepted = 2;
    assert_eq!(s.mean_nis_accepted(), Some(1.5));
    s.accepted = 1;
    assert_eq!(s.mean_nis_accepted(), Some(3.0));
}

/// A non-finite nominal state after a propagation is an error naming the block.
#[test]
fn a_non_finite_state_is_an_error() {
    let mut f = logged(DMatrix::identity(2, 2), FilterOptions::default(), f64::NAN);
    let e = f.step(&TimeSpan::new(0.0, 1.0)).unwrap_err();
    assert!(matches!(&e, FilterError::NonFiniteState { block, .. } if block == "pv"), "{e}");
}

/// A plug-in whose gate gains re-acquisition after its first update (`reacquire_after` 0 → 3)
/// gets a rejection track that re-acquires: the drift of
/// `gate_reacquires_when_the_rejected_data_agree_and_the_filter_drifted` is followed.
#[test]
fn a_gate_that_gains_reacquisition_gets_a_new_track() {
    struct Later {
        inner: PosMeas,
        updates: usize,
    }
    impl Measurement<Cv> for Later {
        fn name(&self) -> &str {
            "later"
        }
        fn dim(&self) -> usize {
            1
        }
        fn bind(&mut self, l: &StateLayout) -> Result<(), MeasurementError> {
            self.inner.bind(l)
        }
        fn blocks(&self) -> &[BlockId] {
            self.inner.blocks()
        }
        fn gate(&self) -> Gate {
            let reacquire_after = if self.updates == 0 { 0 } else { 3 };
            Gate::ChiSquare { probability: 0.999, reacquire_after }
        }
        fn next_time(&self) -> Option<f64> {
            self.inner.next_time()
        }
        fn prepare(&mut self, t: f64, tol: f64, x: &Cv) -> bool {
            self.inner.prepare(t, tol, x)
        }
        fn linearize(&self, x: &Cv, lin: &mut Linearization) -> Result<(), MeasurementError> {
            self.inner.linearize(x, lin)
        }
        fn finish(&mut self, _o: &UpdateOutcome) {
            self.updates += 1;
        }
    }
    let data: Vec<(f64, f64)> =
        (1..=20).map(|i| (i as f64, i as f64 + if i > 4 { 4.0 * (i - 4) as f64 } else { 0.0 })).collect();
    let end = data[19].1;
    let mut f = logged(DMatrix::identity(2, 2), FilterOptions::default(), 1.0);
    let inner = PosMeas { data, next: 0, staged: 0.0, blocks: vec![], gate: Gate::None };
    f.add_measurement(Box::new(Later { inner, updates: 0 })).unwrap();
    for k in 1..=20 {
        f.step(&TimeSpan::new((k - 1) as f64, k as f64)).unwrap();
    }
    assert!(f.stats()[0].reacquired >= 1, "{:?}", f.stats()[0]);
    assert!((f.state().x[0] - end).abs() < 15.0, "{} vs {end}", f.state().x);
}

/// A datum within the time tolerance of an interval's start or end does not split it (no
/// interval shorter than the tolerance); one inside it does.
#[test]
fn data_within_the_tolerance_of_the_ends_do_not_split_an_interval() {
    let intervals = |data: Vec<(f64, f64)>| {
        let mut f = logged(DMatrix::identity(2, 2), FilterOptions::default(), 1.0);
        f.add_measurement(Box::new(PosMeas { data, next: 0, staged: 0.0, blocks: vec![], gate: Gate::None }))
            .unwrap();
        f.step(&TimeSpan::new(0.0, 1.0)).unwrap();
        f.step(&TimeSpan::new(1.0, 2.0)).unwrap();
        log(&f).intervals.iter().map(|&(t0, t1, _)| (t0, t1)).collect::<Vec<_>>()
    };
    // 1.0005 is the epoch 1 (1 ms tolerance), already updated: no split after it.
    assert_eq!(intervals(vec![(1.0, 1.0), (1.0005, 1.0)]), [(0.0, 1.0), (1.0, 2.0)]);
    // 1.5 splits [1, 2]; 1.9995 is the epoch 2.
    assert_eq!(intervals(vec![(1.5, 1.5), (1.9995, 2.0)]), [(0.0, 1.0), (1.0, 1.5), (1.5, 2.0)]);
    // Exactly one tolerance away is still the same epoch (the plug-ins match |t_d − t| ≤ tol):
    // no split at t0 + tol or at t_end − tol (the same floating-point sums as the driver's).
    assert_eq!(intervals(vec![(1.0, 1.0), (1.0 + 1e-3, 1.0)]), [(0.0, 1.0), (1.0, 2.0)]);
    assert_eq!(intervals(vec![(2.0 - 1e-3, 2.0)]), [(0.0, 1.0), (1.0, 2.0)]);
}

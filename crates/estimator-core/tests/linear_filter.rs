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

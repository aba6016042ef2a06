//! Blocks added and removed during a run (`Filter::add_block`, `Filter::remove_block`) on a
//! linear 1-D constant-velocity system with a textbook discrete Q_d, where the exact answer is
//! known: a block added and removed again leaves the covariance of the others as if it had
//! never been there; a stochastic clone of the position at t₁ updated by a delayed measurement
//! of that position at t₂ gives the exact batch posterior (Gaussian conditioning over the
//! initial state and every process-noise sample); the generic Jacobian check runs over the
//! grown layout; stale handles and forbidden removals are errors.

use estimator_core::observer::{LayoutChange, LayoutChangeKind};
use estimator_core::testing::{check_measurement_jacobian, JacobianCheck};
use estimator_core::*;
use nalgebra::{DMatrix, DVector};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// Counts the allocations of the current thread (tests run on their own threads).
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

// SAFETY: every call is forwarded to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// An additive state over any layout: one vector per block.
#[derive(Clone, Debug, Default)]
struct Vectors {
    blocks: Vec<(BlockId, Vec<f64>)>,
}

impl Vectors {
    fn get(&self, id: BlockId) -> &[f64] {
        &self.blocks.iter().find(|b| b.0 == id).expect("block").1
    }
}

impl ErrorState for Vectors {
    fn inject(&mut self, l: &StateLayout, dx: &[f64]) {
        for (id, v) in &mut self.blocks {
            let o = l.offset(*id);
            for (k, x) in v.iter_mut().enumerate() {
                *x += dx[o + k];
            }
        }
    }
    fn difference(&self, l: &StateLayout, other: &Self, out: &mut [f64]) {
        for ((id, a), (_, b)) in self.blocks.iter().zip(&other.blocks) {
            let o = l.offset(*id);
            for (k, (x, y)) in a.iter().zip(b).enumerate() {
                out[o + k] = x - y;
            }
        }
    }
    fn check_finite(&self) -> Result<(), String> {
        Ok(())
    }
    fn add_block(&mut self, l: &StateLayout, id: BlockId, value: BlockValue<'_>) -> Result<(), String> {
        let v = match value {
            BlockValue::Values(v) => v.to_vec(),
            BlockValue::CloneOf(src) => self.get(src).to_vec(),
        };
        assert_eq!(v.len(), l.block(id).dim);
        self.blocks.push((id, v));
        Ok(())
    }
    fn remove_block(&mut self, _l: &StateLayout, id: BlockId) -> Result<(), String> {
        self.blocks.retain(|b| b.0 != id);
        Ok(())
    }
}

/// Acceleration noise density (m²/s³).
const QA: f64 = 0.04;

/// Φ and the exact discrete Q_d of white-noise acceleration (Bar-Shalom 2001, eq. 6.2.2-12).
fn cv(dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    (
        DMatrix::from_row_slice(2, 2, &[1.0, dt, 0.0, 1.0]),
        DMatrix::from_row_slice(2, 2, &[dt.powi(3) / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt]) * QA,
    )
}

/// The process model of the base block `pv` only (it knows nothing of run-time blocks).
struct Cv {
    pv: BlockId,
}

impl ProcessModel<Vectors> for Cv {
    type Input = TimeSpan;
    fn propagate(&mut self, x: &mut Vectors, u: &TimeSpan, out: &mut Transition) -> Result<(), ProcessError> {
        let dt = u.dt_s();
        let pv = x.blocks.iter_mut().find(|b| b.0 == self.pv).expect("pv");
        pv.1[0] += pv.1[1] * dt;
        // In place (no allocation per step, see `no_allocation_per_step`): the entries of cv(dt).
        out.phi[(0, 1)] = dt;
        let q = [dt.powi(3) / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt];
        out.q.as_mut_slice().iter_mut().zip(q).for_each(|(o, v)| *o = v * QA);
        out.dt_s = dt;
        out.discretisation = Discretisation::Discrete;
        Ok(())
    }
}

/// A scalar measurement z = x[block][0] + v at given times.
struct Scalar {
    name: &'static str,
    block: &'static str,
    data: Vec<(f64, f64)>,
    next: usize,
    staged: f64,
    blocks: Vec<BlockId>,
    binds: usize,
}

const R: f64 = 0.09;

impl Scalar {
    fn new(name: &'static str, block: &'static str, data: Vec<(f64, f64)>) -> Self {
        Self { name, block, data, next: 0, staged: 0.0, blocks: vec![], binds: 0 }
    }
}

impl Measurement<Vectors> for Scalar {
    fn name(&self) -> &str {
        self.name
    }
    fn dim(&self) -> usize {
        1
    }
    fn bind(&mut self, l: &StateLayout) -> Result<(), MeasurementError> {
        self.blocks = vec![l.require(self.block)?];
        self.binds += 1;
        Ok(())
    }
    fn blocks(&self) -> &[BlockId] {
        &self.blocks
    }
    fn next_time(&self) -> Option<f64> {
        self.data.get(self.next).map(|d| d.0)
    }
    fn prepare(&mut self, t: f64, tol: f64, _x: &Vectors) -> bool {
        match self.data.get(self.next) {
            Some(&(td, z)) if (td - t).abs() <= tol => {
                self.staged = z;
                self.next += 1;
                true
            }
            _ => false,
        }
    }
    fn linearize(&self, x: &Vectors, lin: &mut Linearization) -> Result<(), MeasurementError> {
        let v = x.get(self.blocks[0]);
        lin.residual[0] = self.staged - v[0];
        lin.h.fill(0.0);
        lin.h[(0, 0)] = 1.0;
        lin.r[(0, 0)] = R;
        Ok(())
    }
}

/// Records the layout changes.
#[derive(Default)]
struct Changes(Vec<(LayoutChangeKind, String, usize, usize)>);

impl FilterObserver<Vectors> for Changes {
    fn on_layout_change(&mut self, c: &LayoutChange<'_, Vectors>) {
        assert_eq!(c.covariance.nrows(), c.layout.dim());
        self.0.push((c.kind, c.block.name.clone(), c.block.offset, c.layout.dim()));
    }
}

const P0: [f64; 4] = [4.0, 0.5, 0.5, 1.0];
const X0: [f64; 2] = [0.3, 1.2];

fn filter() -> (Filter<Vectors, Cv>, BlockId) {
    let mut layout = StateLayout::new();
    let pv = layout.add("pv", 2).unwrap();
    let x = Vectors { blocks: vec![(pv, X0.to_vec())] };
    let p0 = DMatrix::from_row_slice(2, 2, &P0);
    let f = Filter::new(layout, x, Cv { pv }, p0, 0.0, FilterOptions::default()).unwrap();
    (f, pv)
}

/// Position fixes every 0.5 s from a deterministic "truth".
fn fixes() -> Vec<(f64, f64)> {
    (1..=6).map(|k| 0.5 * f64::from(k)).map(|t| (t, 0.2 + 1.1 * t + 0.3 * (3.0 * t).sin())).collect()
}

const DT: f64 = 0.1;

fn tick(k: u32) -> TimeSpan {
    TimeSpan::new(DT * f64::from(k - 1), DT * f64::from(k))
}

/// A block added mid-run and removed again (a random-walk block and a clone, the first removed
/// while the second is still there, so that the clone's offset moves) leaves P and x̂ over `pv`
/// as if it had never been added, at every step.
#[test]
fn add_then_remove_leaves_the_other_blocks_unchanged() {
    let (mut a, _) = filter();
    let (mut b, pv) = filter();
    a.add_measurement(Box::new(Scalar::new("fix", "pv", fixes()))).unwrap();
    b.add_measurement(Box::new(Scalar::new("fix", "pv", fixes()))).unwrap();
    b.add_observer(Box::new(Changes::default()));
    let (mut seg, mut clone) = (None, None);
    for k in 1..=30 {
        a.step(&tick(k)).unwrap();
        b.step(&tick(k)).unwrap();
        match k {
            7 => {
                let rw = BlockProcess::RandomWalk { density_per_sqrt_s: 0.5 };
                seg = Some(
                    b.add_block(NewBlock::independent("seg", &[1.0, 2.0, 3.0], &[0.4, 0.5, 0.6], rw))
                        .unwrap(),
                );
            }
            10 => clone = Some(b.add_block(NewBlock::clone_of("clone", pv)).unwrap()),
            15 => b.remove_block(seg.unwrap()).unwrap(),
            20 => b.remove_block(clone.unwrap()).unwrap(),
            _ => {}
        }
        let n = b.layout().dim();
        assert_eq!(n, [2, 5, 7, 4, 2][[0, 7, 10, 15, 20].iter().filter(|&&s| k >= s).count() - 1]);
        let (pa, pb) = (a.covariance().matrix(), b.covariance().matrix());
        let d = (pa - pb.view((0, 0), (2, 2))).amax();
        assert!(d <= 1e-12 * pa.amax(), "step {k}: P over pv differs by {d:e}\n{pa}\n{pb}");
        let (xa, xb) = (a.state().get(pv), b.state().get(pv));
        assert!((xa[0] - xb[0]).abs() < 1e-12 && (xa[1] - xb[1]).abs() < 1e-12, "step {k}: {xa:?} vs {xb:?}");
        if (10..15).contains(&k) {
            // The random walk grew the seg variance by q·dt per step, uncoupled.
            let s = seg.unwrap();
            let o = b.layout().offset(s);
            let expect = 0.16 + 0.25 * DT * f64::from(k - 7);
            assert!((pb[(o, o)] - expect).abs() < 1e-12, "step {k}: seg variance {} vs {expect}", pb[(o, o)]);
            assert_eq!(pb.view((o, 0), (3, 2)).amax(), 0.0);
        }
        if (15..20).contains(&k) {
            // seg removed: the clone moved down to offset 2 and its handle still works.
            assert_eq!(b.layout().offset(clone.unwrap()), 2);
            assert_eq!(b.state().get(clone.unwrap()).len(), 2);
        }
    }
    let changes = &b.observer::<Changes>().unwrap().0;
    use LayoutChangeKind::*;
    let expect =
        [(Added, "seg", 2, 5), (Added, "clone", 5, 7), (Removed, "seg", 2, 4), (Removed, "clone", 2, 2)];
    let got: Vec<_> = changes.iter().map(|(k, n, o, d)| (*k, n.as_str(), *o, *d)).collect();
    assert_eq!(got, expect);
    let m = b.remove_measurement("fix").unwrap();
    assert_eq!(m.1.accepted, 6);
}

/// Batch reference: the posterior mean and covariance of [x(t_end); p(t₁)] given the fixes
/// and the delayed measurement of p(t₁), by Gaussian conditioning over ξ = [x₀, w₁ … w_N]
/// (x_k = Φ_k x_{k−1} + w_k, w_k ~ N(0, Q_d(dt_k))), with no filter involved.
fn batch(times: &[f64], fixes: &[(f64, f64)], t1: f64, delayed: (f64, f64)) -> (DVector<f64>, DMatrix<f64>) {
    let n_xi = 2 + 2 * (times.len() - 1);
    let mut mu = DVector::zeros(n_xi);
    mu[0] = X0[0];
    mu[1] = X0[1];
    let mut sigma = DMatrix::zeros(n_xi, n_xi);
    sigma.view_mut((0, 0), (2, 2)).copy_from(&DMatrix::from_row_slice(2, 2, &P0));
    // A_k: x(times[k]) = A_k ξ.
    let mut a = vec![DMatrix::zeros(2, n_xi)];
    a[0][(0, 0)] = 1.0;
    a[0][(1, 1)] = 1.0;
    for k in 1..times.len() {
        let (phi, q) = cv(times[k] - times[k - 1]);
        sigma.view_mut((2 * k, 2 * k), (2, 2)).copy_from(&q);
        let mut ak = &phi * &a[k - 1];
        ak[(0, 2 * k)] += 1.0;
        ak[(1, 2 * k + 1)] += 1.0;
        a.push(ak);
    }
    let at = |t: f64| times.iter().position(|&s| (s - t).abs() < 1e-9).expect("time on the grid");
    let mut rows: Vec<(DMatrix<f64>, f64)> =
        fixes.iter().map(|&(t, z)| (a[at(t)].rows(0, 1).into_owned(), z)).collect();
    rows.push((a[at(t1)].rows(0, 1).into_owned(), delayed.1));
    let m = rows.len();
    let mut c = DMatrix::zeros(m, n_xi);
    let mut z = DVector::zeros(m);
    for (i, (row, zi)) in rows.iter().enumerate() {
        c.row_mut(i).copy_from(&row.row(0));
        z[i] = *zi;
    }
    // The quantity of interest: [x(t_end); p(t₁)].
    let mut g = DMatrix::zeros(3, n_xi);
    g.rows_mut(0, 2).copy_from(&a[times.len() - 1]);
    g.row_mut(2).copy_from(&a[at(t1)].row(0));
    let s = &c * &sigma * c.transpose() + DMatrix::identity(m, m) * R;
    let s_inv = s.try_inverse().expect("S invertible");
    let gain = &g * &sigma * c.transpose() * &s_inv;
    let mean = &g * &mu + &gain * (z - &c * &mu);
    let cov = &g * &sigma * g.transpose() - &gain * &c * &sigma * g.transpose();
    (mean, cov)
}

/// A stochastic clone of `pv` at t₁ = 1.2 s (P_cc = P_pp, P_cx = P_px) receives at t₂ = 2.45 s
/// a measurement of the position at t₁ (between two inputs, so the interval is split), the
/// clone is then marginalised: x̂ and P of `pv` at 3 s equal the batch posterior. Applying the
/// same datum as a measurement of the current position is measurably wrong.
#[test]
fn delayed_measurement_through_a_clone_matches_the_batch_answer() {
    let (t1, delayed) = (1.2, (2.45, 1.65));
    let run = |use_clone: bool| {
        let (mut f, pv) = filter();
        f.add_measurement(Box::new(Scalar::new("fix", "pv", fixes()))).unwrap();
        let mut clone = None;
        let mut clone_p_at_t2 = None;
        for k in 1..=30 {
            f.step(&tick(k)).unwrap();
            if k == 12 {
                if use_clone {
                    let c = f.add_block(NewBlock::clone_of("pos_t1", pv)).unwrap();
                    // P_cc = P_pp, P_cp = P_pp, P_cv = P_pv at the cloning.
                    let p = f.covariance().matrix();
                    assert_eq!(
                        (p[(2, 2)], p[(2, 0)], p[(2, 1)], p[(3, 3)]),
                        (p[(0, 0)], p[(0, 0)], p[(0, 1)], p[(1, 1)])
                    );
                    f.add_measurement(Box::new(Scalar::new("delayed", "pos_t1", vec![delayed]))).unwrap();
                    clone = Some(c);
                } else {
                    f.add_measurement(Box::new(Scalar::new("delayed", "pv", vec![delayed]))).unwrap();
                }
            }
            if k == 25 {
                let stats = f.remove_measurement("delayed").unwrap().1;
                assert_eq!(stats.accepted, 1);
                if let Some(c) = clone {
                    let o = f.layout().offset(c);
                    clone_p_at_t2 = Some((f.state().get(c)[0], f.covariance().matrix()[(o, o)]));
                    f.remove_block(c).unwrap();
                }
            }
        }
        assert_eq!(f.layout().dim(), 2);
        (f.state().get(pv).to_vec(), f.covariance().matrix().clone(), clone_p_at_t2)
    };
    let mut times: Vec<f64> = (0..=30).map(|k| DT * f64::from(k)).collect();
    times.push(delayed.0);
    times.sort_by(f64::total_cmp);
    let (mean, cov) = batch(&times, &fixes(), t1, delayed);
    let (x, p, clone_at_t2) = run(true);
    let dx = (x[0] - mean[0]).abs().max((x[1] - mean[1]).abs());
    let dp = (&p - cov.view((0, 0), (2, 2))).amax();
    eprintln!("clone vs batch: |Δx| {dx:.2e}, |ΔP| {dp:.2e}");
    assert!(dx < 1e-9 && dp < 1e-9, "clone vs batch: x {x:?} vs {mean}, |ΔP| {dp:e}\n{p}\n{cov}");
    // The clone itself at its removal (t = 2.5 s) is the smoothed p(t₁) given the data to 2.5 s;
    // the batch at 3 s has one more fix, so it is only close, not equal.
    let (c_mean, c_var) = clone_at_t2.unwrap();
    assert!(
        (c_mean - mean[2]).abs() < 0.2 && c_var > cov[(2, 2)] * 0.9,
        "{c_mean} {c_var} vs {} {}",
        mean[2],
        cov[(2, 2)]
    );
    let (xw, pw, _) = run(false);
    let wrong = (xw[0] - mean[0]).abs().max((pw[(0, 0)] - cov[(0, 0)]).abs());
    eprintln!("naive update vs batch: {wrong:.3e}");
    assert!(wrong > 1e-3, "the naive update is indistinguishable from the exact one ({wrong:e})");
}

/// The generic Jacobian check differentiates through `inject` over the grown layout: a
/// measurement of a clone, with a block after it (so its columns are not the last ones).
#[test]
fn jacobian_check_over_a_grown_layout() {
    let (mut f, pv) = filter();
    f.step(&tick(1)).unwrap();
    let c = f.add_block(NewBlock::clone_of("pos_t1", pv)).unwrap();
    let rc = BlockProcess::RandomConstant;
    f.add_block(NewBlock::independent("after", &[0.0], &[1.0], rc)).unwrap();
    let mut m = Scalar::new("delayed", "pos_t1", vec![(1.0, 2.0)]);
    m.bind(f.layout()).unwrap();
    let mut x = f.state().clone();
    m.prepare(1.0, 1e-3, &x);
    x.blocks.iter_mut().find(|b| b.0 == c).unwrap().1[0] = 0.7;
    let h = check_measurement_jacobian(&m, f.layout(), &x, &JacobianCheck::default()).unwrap();
    assert_eq!(h.shape(), (1, 5));
    for (j, v) in h.row(0).iter().enumerate() {
        let expect = if j == 2 { 1.0 } else { 0.0 };
        assert!((v - expect).abs() < 1e-6, "column {j}: {v}");
    }
}

/// Stale handles, base blocks, blocks in use, bad σ and duplicate names are errors that leave
/// the filter unchanged.
#[test]
fn forbidden_changes_are_errors_and_change_nothing() {
    let (mut f, pv) = filter();
    f.step(&tick(1)).unwrap();
    let c = f.add_block(NewBlock::clone_of("pos_t1", pv)).unwrap();
    f.add_measurement(Box::new(Scalar::new("delayed", "pos_t1", vec![]))).unwrap();
    let p = f.covariance().matrix().clone();
    let err = |e: FilterError| e.to_string();
    assert!(err(f.remove_block(pv).unwrap_err()).contains("belongs to the process model"));
    assert!(err(f.remove_block(c).unwrap_err()).contains("measurement 'delayed' uses it"));
    let rc = BlockProcess::RandomConstant;
    assert!(err(f.add_block(NewBlock::independent("pos_t1", &[0.0], &[1.0], rc)).unwrap_err())
        .contains("declared twice"));
    assert!(err(f.add_block(NewBlock::independent("z", &[0.0, 1.0], &[1.0], rc)).unwrap_err())
        .contains("needs 2 finite positive"));
    // A zero or an infinite σ is not an initial uncertainty.
    for std in [0.0, f64::INFINITY] {
        assert!(err(f.add_block(NewBlock::independent("z", &[0.0], &[std], rc)).unwrap_err())
            .contains("needs 1 finite positive"));
    }
    let bad = BlockProcess::GaussMarkov { std: 1.0, corr_time_s: 0.0 };
    assert!(err(f.add_block(NewBlock::independent("z", &[0.0], &[1.0], bad)).unwrap_err())
        .contains("invalid process"));
    let gm = BlockProcess::GaussMarkov { std: 1.0, corr_time_s: 10.0 };
    assert!(err(f.add_block(NewBlock::independent("z", &[0.0], &[1.0], gm)).unwrap_err())
        .contains("Gauss–Markov run-time block is not supported"));
    assert_eq!(f.covariance().matrix(), &p);
    assert_eq!(f.layout().dim(), 4);
    assert_eq!(f.run_time_blocks(), [RunTimeBlock { id: c, process: BlockProcess::RandomConstant }]);
    f.remove_measurement("delayed").unwrap();
    f.remove_block(c).unwrap();
    let e = err(f.remove_block(c).unwrap_err());
    assert!(e.contains("stale state block handle"), "{e}");
    let e = err(f.add_block(NewBlock::clone_of("again", c)).unwrap_err());
    assert!(e.contains("stale"), "{e}");
    // A given cross-covariance above the Cauchy–Schwarz bound is refused.
    let p_cc = DMatrix::from_element(1, 1, 1.0);
    let p_cx = DMatrix::from_row_slice(1, 2, &[100.0, 0.0]);
    let given = NewBlock {
        name: "g",
        value: BlockValue::Values(&[0.0]),
        covariance: BlockCovariance::Given { p_cc: &p_cc, p_cx: &p_cx },
        process: rc,
    };
    assert!(err(f.add_block(given).unwrap_err()).contains("P_cx[0,0]"));
    // A P_cx over the wrong number of states, an asymmetric P_cc.
    let p_cx = DMatrix::from_row_slice(1, 3, &[0.0, 0.0, 0.0]);
    let given = NewBlock { covariance: BlockCovariance::Given { p_cc: &p_cc, p_cx: &p_cx }, ..given };
    assert!(err(f.add_block(given).unwrap_err()).contains("expected 1×1 and 1×2"));
    let p_cc = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.25, 1.0]);
    let p_cx = DMatrix::zeros(2, 2);
    let given = NewBlock {
        value: BlockValue::Values(&[0.0, 0.0]),
        covariance: BlockCovariance::Given { p_cc: &p_cc, p_cx: &p_cx },
        ..given
    };
    assert!(err(f.add_block(given).unwrap_err()).contains("not symmetric"));
    assert_eq!(f.layout().dim(), 2);
}

/// The steps between two layout changes allocate nothing, with the layout of `Filter::new`
/// (the process model's buffers used as they are) and with run-time blocks (the composed
/// transition sized at the change); the change itself allocates.
#[test]
fn no_allocation_per_step() {
    let (mut f, pv) = filter();
    let fixes: Vec<(f64, f64)> = (1..=60).map(|k| (0.1 * f64::from(k), 0.1 * f64::from(k))).collect();
    f.add_measurement(Box::new(Scalar::new("fix", "pv", fixes))).unwrap();
    let steps = |f: &mut Filter<Vectors, Cv>, ks: std::ops::RangeInclusive<u32>| {
        let before = allocations();
        for k in ks {
            f.step(&tick(k)).unwrap();
        }
        allocations() - before
    };
    steps(&mut f, 1..=2); // first use of the buffers
    assert_eq!(steps(&mut f, 3..=20), 0, "fixed layout");
    let before = allocations();
    let c = f.add_block(NewBlock::clone_of("clone", pv)).unwrap();
    let rw = BlockProcess::RandomWalk { density_per_sqrt_s: 0.1 };
    f.add_block(NewBlock::independent("seg", &[0.0], &[1.0], rw)).unwrap();
    assert!(allocations() > before, "a layout change allocates");
    steps(&mut f, 21..=22);
    assert_eq!(steps(&mut f, 23..=40), 0, "with run-time blocks");
    f.remove_block(c).unwrap();
    steps(&mut f, 41..=42);
    assert_eq!(steps(&mut f, 43..=60), 0, "after a removal");
    assert_eq!(f.stats()[0].accepted, 60);
}

/// A fix of the first component of `pv` that binds to every block of the layout (so its touched
/// dimension follows the layout), or refuses a layout with a block named `veto` when `vetoes`.
struct EveryBlock {
    inner: Scalar,
    vetoes: bool,
}

impl Measurement<Vectors> for EveryBlock {
    fn name(&self) -> &str {
        self.inner.name
    }
    fn dim(&self) -> usize {
        1
    }
    fn bind(&mut self, l: &StateLayout) -> Result<(), MeasurementError> {
        if self.vetoes && l.find("veto").is_some() {
            return Err(MeasurementError::Config("no veto block, please".into()));
        }
        // `pv` first: the residual reads it.
        self.inner.bind(l)?;
        let pv = self.inner.blocks[0];
        self.inner.blocks.extend(l.ids().iter().copied().filter(|&id| id != pv));
        Ok(())
    }
    fn blocks(&self) -> &[BlockId] {
        self.inner.blocks()
    }
    fn next_time(&self) -> Option<f64> {
        self.inner.next_time()
    }
    fn prepare(&mut self, t: f64, tol: f64, x: &Vectors) -> bool {
        self.inner.prepare(t, tol, x)
    }
    fn linearize(&self, x: &Vectors, lin: &mut Linearization) -> Result<(), MeasurementError> {
        self.inner.linearize(x, lin)
    }
}

/// Every measurement is bound again after a layout change (its touched dimension, and so its
/// buffers, follow); when one refuses the new layout the change is an error and the others are
/// bound to the current layout again.
#[test]
fn measurements_are_bound_again_and_restored_after_a_refusal() {
    let (mut f, _) = filter();
    let every = |name, vetoes| Box::new(EveryBlock { inner: Scalar::new(name, "pv", fixes()), vetoes });
    f.add_measurement(every("follows", false)).unwrap();
    f.add_measurement(every("vetoes", true)).unwrap();
    let blocks = |f: &Filter<Vectors, Cv>| f.measurements().map(|m| m.blocks().len()).collect::<Vec<_>>();
    for k in 1..=5 {
        f.step(&tick(k)).unwrap();
    }
    let rc = BlockProcess::RandomConstant;
    let e = f.add_block(NewBlock::independent("veto", &[0.0], &[1.0], rc)).unwrap_err().to_string();
    assert!(e.contains("vetoes") && e.contains("no veto block"), "{e}");
    assert_eq!((f.layout().dim(), blocks(&f)), (2, vec![1, 1]), "bound to the layout before the refusal");
    f.add_block(NewBlock::independent("extra", &[0.0, 0.0], &[1.0, 1.0], rc)).unwrap();
    assert_eq!((f.layout().dim(), blocks(&f)), (4, vec![2, 2]));
    // Updates over the grown touched dimension (2 + 2 columns of H).
    for k in 6..=30 {
        f.step(&tick(k)).unwrap();
    }
    assert!(f.stats().iter().all(|s| s.accepted == 6), "{:?}", f.stats());
}

/// A given cross-covariance is accepted up to a correlation of one, |P_cx,ij| = √(P_cc,ii P_jj)
/// (with a 1e-12 rounding allowance), and refused 5 % above; an asymmetry of P_cc within its
/// rounding allowance (1e-12·√(P_cc,ii P_cc,jj)) is accepted.
#[test]
fn a_given_cross_covariance_is_bounded_by_a_correlation_of_one() {
    let (mut f, _) = filter();
    let rc = BlockProcess::RandomConstant;
    let p_jj = P0[0];
    let p_cc = DMatrix::from_element(1, 1, 2.25);
    let at_one = (2.25 * p_jj).sqrt();
    let add = |f: &mut Filter<Vectors, Cv>, name, p_cc: &DMatrix<f64>, p_cx: &DMatrix<f64>| {
        let value = BlockValue::Values(if p_cc.nrows() == 1 { &[0.0] } else { &[0.0, 0.0] });
        f.add_block(NewBlock { name, value, covariance: BlockCovariance::Given { p_cc, p_cx }, process: rc })
    };
    let over = DMatrix::from_row_slice(1, 2, &[1.05 * at_one, 0.0]);
    let e = add(&mut f, "over", &p_cc, &over).unwrap_err().to_string();
    assert!(e.contains("P_cx[0,0]"), "{e}");
    add(&mut f, "at_one", &p_cc, &DMatrix::from_row_slice(1, 2, &[-at_one, 0.0])).unwrap();
    // P_cc with diagonal 4 and 9: the allowance is 6e-12, the asymmetry 5e-12.
    let p_cc = DMatrix::from_row_slice(2, 2, &[4.0, 5e-12, 0.0, 9.0]);
    add(&mut f, "nearly_symmetric", &p_cc, &DMatrix::zeros(2, 3)).unwrap();
    assert_eq!(f.layout().dim(), 5);
}

//! The smoother on a linear model through estimator-core: a 1-D constant-velocity target
//! (state [p, v], textbook discrete Q_d, Bar-Shalom et al. 2001 §6.2.2) with a position fix
//! every 10 ticks of 0.1 s and a 20 s outage. Checks (1) the update epochs against a textbook
//! dense RTS run on the same data, (2) a Monte Carlo of the smoothed NEES at the update epochs
//! inside its two-sided 95 % χ² bounds, and (3) the full-rate outputs (interpolated corrections)
//! against the truth: RMS below the forward one and ≥ 99 % inside 3σ, and (4) the update epochs
//! against the textbook with two updates per epoch (position and velocity fixes) and two
//! covariance inflations (one right after an update epoch, one between epochs); and (5) a
//! Monte Carlo of the two-filter smoother's normalised errors at the update epochs inside the
//! same χ² bounds.

#![allow(clippy::needless_range_loop)]

use estimator_core::observer::StepEnd;
use estimator_core::{
    chi2, BlockId, Discretisation, ErrorState, Filter, FilterObserver, FilterOptions, Linearization,
    Measurement, MeasurementError, ProcessError, ProcessModel, StateLayout, TimeSpan, Transition,
};
use nalgebra::{DMatrix, DVector, Matrix2, Vector2};
use smoother::{
    backward_prior, combine, take_backward, take_recorder, BackwardRecorder, RtsRecorder, SmootherOptions,
};

const DT_S: f64 = 0.1;
const Q_TILDE: f64 = 0.05;
const SIGMA_POS_M: f64 = 1.0;
const TICKS: usize = 600;
const FIX_EVERY: usize = 10;
/// No fix for ticks in this range (20 s).
const OUTAGE: std::ops::Range<usize> = 250..450;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Cv(Vector2<f64>);

impl ErrorState for Cv {
    fn inject(&mut self, _l: &StateLayout, dx: &[f64]) {
        self.0 += Vector2::from_column_slice(dx);
    }
    fn difference(&self, _l: &StateLayout, other: &Self, out: &mut [f64]) {
        out.copy_from_slice((self.0 - other.0).as_slice());
    }
    fn check_finite(&self) -> Result<(), String> {
        self.0.iter().all(|v| v.is_finite()).then_some(()).ok_or_else(|| "cv".into())
    }
}

fn phi(dt: f64) -> Matrix2<f64> {
    Matrix2::new(1.0, dt, 0.0, 1.0)
}

fn qd(dt: f64) -> Matrix2<f64> {
    Q_TILDE * Matrix2::new(dt.powi(3) / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt)
}

struct Process;

impl ProcessModel<Cv> for Process {
    type Input = TimeSpan;
    fn propagate(&mut self, x: &mut Cv, u: &TimeSpan, out: &mut Transition) -> Result<(), ProcessError> {
        let dt = u.dt_s();
        x.0 = phi(dt) * x.0;
        out.phi.copy_from(&phi(dt));
        out.q.copy_from(&qd(dt));
        out.dt_s = dt;
        out.discretisation = Discretisation::Discrete;
        Ok(())
    }
}

/// A fix of one component of the state (0: position, 1: velocity) with std `sigma`.
struct Fix {
    data: Vec<(f64, f64)>,
    next: usize,
    z: f64,
    blocks: Vec<BlockId>,
    component: usize,
    sigma: f64,
}

impl Fix {
    fn position(data: Vec<(f64, f64)>) -> Self {
        Self { data, next: 0, z: 0.0, blocks: Vec::new(), component: 0, sigma: SIGMA_POS_M }
    }
}

impl Measurement<Cv> for Fix {
    fn name(&self) -> &str {
        "fix"
    }
    fn dim(&self) -> usize {
        1
    }
    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        self.blocks = vec![layout.require("cv")?];
        Ok(())
    }
    fn blocks(&self) -> &[BlockId] {
        &self.blocks
    }
    fn next_time(&self) -> Option<f64> {
        self.data.get(self.next).map(|d| d.0)
    }
    fn prepare(&mut self, t: f64, tol: f64, _x: &Cv) -> bool {
        match self.data.get(self.next) {
            Some(&(td, z)) if (td - t).abs() <= tol => {
                self.z = z;
                self.next += 1;
                true
            }
            _ => false,
        }
    }
    fn linearize(&self, x: &Cv, lin: &mut Linearization) -> Result<(), MeasurementError> {
        lin.residual[0] = self.z - x.0[self.component];
        lin.h.fill(0.0);
        lin.h[(0, self.component)] = 1.0;
        lin.set_r_diagonal(&[self.sigma]);
        Ok(())
    }
}

/// Forward state and P at every step end (for the forward score).
#[derive(Default)]
struct Forward(Vec<(Vector2<f64>, f64)>);

impl FilterObserver<Cv> for Forward {
    fn on_step_end(&mut self, e: &StepEnd<'_, Cv>) {
        self.0.push((e.state.0, e.covariance[(0, 0)].sqrt()));
    }
}

struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

struct Drive {
    truth: Vec<Vector2<f64>>, // at tick k = 0..=TICKS
    fixes: Vec<(f64, f64)>,
    x0: Vector2<f64>,
    p0: Matrix2<f64>,
}

fn simulate(seed: u64) -> Drive {
    let mut rng = Rng(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0xabcdef);
    let l = qd(DT_S).cholesky().map(|c| c.l()).unwrap_or_else(Matrix2::zeros);
    let p0 = Matrix2::new(25.0, 0.0, 0.0, 1.0);
    let mut x = Vector2::new(0.0, 10.0);
    let x0 = x + Vector2::new(5.0 * rng.normal(), rng.normal());
    let mut truth = vec![x];
    let mut fixes = Vec::new();
    for k in 1..=TICKS {
        x = phi(DT_S) * x + l * Vector2::new(rng.normal(), rng.normal());
        truth.push(x);
        if k % FIX_EVERY == 0 && !OUTAGE.contains(&k) {
            fixes.push((k as f64 * DT_S, x[0] + SIGMA_POS_M * rng.normal()));
        }
    }
    Drive { truth, fixes, x0, p0 }
}

struct Smoothed {
    /// (tick, x_s, P_s) at the update epochs, in time order.
    epochs: Vec<(usize, Vector2<f64>, Matrix2<f64>)>,
    /// Full-rate smoothed (x, σ_p) per step end, and forward.
    full: Vec<(Vector2<f64>, f64)>,
    forward: Vec<(Vector2<f64>, f64)>,
    fallbacks: usize,
}

fn run(d: &Drive, memory_bytes: usize, max_epoch_interval_s: f64) -> Smoothed {
    let mut layout = StateLayout::new();
    layout.add("cv", 2).unwrap();
    let p0 = DMatrix::from_column_slice(2, 2, d.p0.as_slice());
    let x0 = Cv(d.x0);
    let mut f = Filter::new(layout.clone(), x0, Process, p0.clone(), 0.0, FilterOptions::default()).unwrap();
    f.add_measurement(Box::new(Fix::position(d.fixes.clone()))).unwrap();
    let opts = SmootherOptions { memory_bytes, max_epoch_interval_s, ..SmootherOptions::default() };
    f.add_observer(Box::new(RtsRecorder::new(&layout, &x0, &p0, 0.0, opts)));
    f.add_observer(Box::new(Forward::default()));
    for k in 1..=TICKS {
        f.step(&TimeSpan::new((k - 1) as f64 * DT_S, k as f64 * DT_S)).unwrap();
    }
    let forward = f.observer::<Forward>().unwrap().0.clone();
    let (rec, _) = take_recorder::<Cv>(f.take_observers());
    let mut epochs = Vec::new();
    let mut run = rec
        .unwrap()
        .smooth(|e| {
            let tick = (e.t_s / DT_S).round() as usize;
            epochs.push((tick, e.state.0, Matrix2::from_column_slice(e.covariance.as_slice())));
        })
        .unwrap();
    epochs.reverse();
    let mut full = Vec::new();
    run.for_each_output(|s| {
        full.push((s.state.0, s.sigma[0]));
        Ok::<(), String>(())
    })
    .unwrap();
    Smoothed {
        epochs,
        full,
        forward,
        fallbacks: run.report.disagreement_fallbacks + run.report.covariance_fallbacks,
    }
}

/// Textbook KF + RTS at every tick (Särkkä 2013, Theorem 8.2), dense.
fn textbook(d: &Drive) -> Vec<(Vector2<f64>, Matrix2<f64>)> {
    let (f, q) = (phi(DT_S), qd(DT_S));
    let h = nalgebra::RowVector2::new(1.0, 0.0);
    let mut x = d.x0;
    let mut p = d.p0;
    let mut pred = vec![(x, p)];
    let mut filt = vec![(x, p)];
    let mut fi = 0;
    for k in 1..=TICKS {
        x = f * x;
        p = f * p * f.transpose() + q;
        pred.push((x, p));
        if fi < d.fixes.len() && ((d.fixes[fi].0 / DT_S).round() as usize) == k {
            let s = (h * p * h.transpose())[0] + SIGMA_POS_M * SIGMA_POS_M;
            let kk = p * h.transpose() / s;
            x += kk * (d.fixes[fi].1 - (h * x)[0]);
            p = (Matrix2::identity() - kk * h) * p;
            fi += 1;
        }
        filt.push((x, p));
    }
    let mut out = vec![(Vector2::zeros(), Matrix2::zeros()); TICKS + 1];
    out[TICKS] = filt[TICKS];
    for k in (0..TICKS).rev() {
        let c = filt[k].1 * f.transpose() * pred[k + 1].1.try_inverse().unwrap();
        let xs = filt[k].0 + c * (out[k + 1].0 - pred[k + 1].0);
        let ps = filt[k].1 + c * (out[k + 1].1 - pred[k + 1].1) * c.transpose();
        out[k] = (xs, ps);
    }
    out
}

#[test]
fn update_epochs_equal_the_textbook_rts_in_memory_and_spilled() {
    let d = simulate(7);
    let tb = textbook(&d);
    // 4 KiB of memory: the epoch and full-rate records spill to the temporary file.
    // Without epochs between the updates, and with one at least every second (the default):
    // within one σ of the exact RTS inside the outage with the chord over 20 s, 0.1 σ with it.
    for (memory, max_interval, outage_bound) in [(8 << 20, f64::INFINITY, 1.5), (4096, 1.0, 0.1)] {
        let s = run(&d, memory, max_interval);
        let expected = if max_interval.is_finite() { TICKS / FIX_EVERY + 1 } else { d.fixes.len() + 1 };
        assert_eq!(s.epochs.len(), expected, "the initial epoch, one per fix (and per second)");
        assert_eq!(s.fallbacks, 0);
        for (tick, xs, ps) in &s.epochs {
            let (x, p) = &tb[*tick];
            assert!((xs - x).norm() < 1e-8 * (1.0 + x.norm()), "tick {tick}: {xs} vs {x}");
            assert!((ps - p).norm() < 1e-8 * p.norm(), "tick {tick}: {ps} vs {p}");
        }
        // Full rate: exact at the epochs; between them the interpolated correction is off the
        // exact RTS by the curvature of the error growth (module docs of `smoother::rts`):
        // small over one fix interval (1 s), up to about one σ inside the 20 s outage.
        assert_eq!(s.full.len(), TICKS);
        let (mut worst_fix, mut worst_outage): (f64, f64) = (0.0, 0.0);
        for k in 1..=TICKS {
            let (xs, _) = s.full[k - 1];
            let (x, p) = tb[k];
            let off = (xs[0] - x[0]).abs() / p[(0, 0)].sqrt();
            if k % FIX_EVERY == 0 && !OUTAGE.contains(&k) {
                assert!(off < 1e-6, "tick {k} is an epoch: {off} σ");
            }
            if (OUTAGE.start - FIX_EVERY..OUTAGE.end + FIX_EVERY).contains(&k) {
                worst_outage = worst_outage.max(off);
            } else {
                worst_fix = worst_fix.max(off);
            }
        }
        println!("interpolation off the exact RTS: {worst_fix:.3} σ between fixes, {worst_outage:.3} σ in the outage");
        assert!(worst_fix < 0.1, "between fixes: {worst_fix:.3} σ");
        assert!(worst_outage < outage_bound, "in the outage: {worst_outage:.3} σ");
    }
}

#[test]
fn monte_carlo_smoothed_nees_is_inside_its_chi2_bounds() {
    const RUNS: usize = 100;
    let mut nees_sum = 0.0;
    let mut count = 0usize;
    let (mut inside, mut total) = (0usize, 0usize);
    let (mut se_s, mut se_f) = (0.0, 0.0);
    for seed in 0..RUNS as u64 {
        let d = simulate(seed + 100);
        let s = run(&d, 8 << 20, 1.0);
        for (tick, xs, ps) in &s.epochs {
            let e = d.truth[*tick] - xs;
            let ed = DVector::from_column_slice(e.as_slice());
            let pd = DMatrix::from_column_slice(2, 2, ps.as_slice());
            let nees = pd.cholesky().map(|c| ed.dot(&c.solve(&ed))).unwrap();
            nees_sum += nees;
            count += 1;
        }
        for k in 1..=TICKS {
            let (xs, sig) = s.full[k - 1];
            let (xf, _) = s.forward[k - 1];
            let t = d.truth[k];
            inside += usize::from((xs[0] - t[0]).abs() <= 3.0 * sig);
            total += 1;
            se_s += (xs[0] - t[0]).powi(2);
            se_f += (xf[0] - t[0]).powi(2);
        }
    }
    // ANEES over `count` epochs of 2 dof: two-sided 95 % bounds of χ²_{2·count}/count.
    let anees = nees_sum / count as f64;
    let lo = chi2::quantile(0.025, 2 * count) / count as f64;
    let hi = chi2::quantile(0.975, 2 * count) / count as f64;
    println!("smoothed ANEES {anees:.3} in [{lo:.3}, {hi:.3}] over {count} epochs");
    assert!(anees > lo && anees < hi, "ANEES {anees:.3} outside [{lo:.3}, {hi:.3}]");
    let share = inside as f64 / total as f64;
    let (rms_s, rms_f) = ((se_s / total as f64).sqrt(), (se_f / total as f64).sqrt());
    println!(
        "full rate: {:.2} % inside 3σ, RMS smoothed {rms_s:.3} m vs forward {rms_f:.3} m",
        100.0 * share
    );
    assert!(share >= 0.99, "{:.2} % inside 3σ", 100.0 * share);
    assert!(rms_s < 0.7 * rms_f, "smoothed RMS {rms_s:.3} m vs forward {rms_f:.3} m");
}

/// A full-rate smoothed sample: the state and the σ of its two components.
type Sample = (Vector2<f64>, [f64; 2]);

/// The two-filter smoother of drive `d`: the forward filter with its recorder, then the
/// backward filter in reverse time τ = S − t (S = t_first + t_last = 0 + TICKS·DT_S; the
/// state [p, −v] follows the same constant-velocity model, D = diag(1, −1)) from the forward
/// final state with [`backward_prior`], the fixes at τ = S − t (the one at τ = 0, the
/// backward start, is in its prior already), combined by [`combine`]. Returns the full-rate
/// smoothed state and σ of both components per step end, and the fallbacks.
/// `transition`: whether the forward recorder also keeps the transitions (only RTS needs
/// them; the pipeline records none for `two_filter`).
fn run_two_filter(d: &Drive, transition: bool) -> (Vec<Sample>, usize) {
    let mut layout = StateLayout::new();
    layout.add("cv", 2).unwrap();
    let p0 = DMatrix::from_column_slice(2, 2, d.p0.as_slice());
    let x0 = Cv(d.x0);
    let opts = SmootherOptions { transition, ..SmootherOptions::default() };
    let mut f = Filter::new(layout.clone(), x0, Process, p0.clone(), 0.0, FilterOptions::default()).unwrap();
    f.add_measurement(Box::new(Fix::position(d.fixes.clone()))).unwrap();
    f.add_observer(Box::new(RtsRecorder::new(&layout, &x0, &p0, 0.0, opts)));
    for k in 1..=TICKS {
        f.step(&TimeSpan::new((k - 1) as f64 * DT_S, k as f64 * DT_S)).unwrap();
    }
    let s_end = TICKS as f64 * DT_S;
    let reverse = |x: &Cv| Cv(Vector2::new(x.0[0], -x.0[1]));
    let xb0 = reverse(f.state());
    let pb0 = backward_prior(f.covariance().matrix());
    let mut rec = take_recorder::<Cv>(f.take_observers()).0.unwrap();
    let targets: Vec<f64> = rec.epoch_times().unwrap().iter().rev().map(|t| s_end - t).collect();
    let mut b =
        Filter::new(layout.clone(), xb0, Process, pb0.clone(), 0.0, FilterOptions::default()).unwrap();
    let fixes: Vec<(f64, f64)> =
        d.fixes.iter().rev().map(|&(t, z)| (s_end - t, z)).filter(|&(tau, _)| tau > 1e-9).collect();
    b.add_measurement(Box::new(Fix::position(fixes))).unwrap();
    b.add_observer(Box::new(BackwardRecorder::new(&layout, &xb0, &pb0, 0.0, targets, opts)));
    for k in 1..=TICKS {
        b.step(&TimeSpan::new((k - 1) as f64 * DT_S, k as f64 * DT_S)).unwrap();
    }
    let back = take_backward::<Cv>(b.take_observers()).unwrap();
    let mut run = combine(rec, back, reverse, &[1.0, -1.0]).unwrap();
    let mut full = Vec::new();
    run.for_each_output(|s| {
        full.push((s.state.0, [s.sigma[0], s.sigma[1]]));
        Ok::<(), String>(())
    })
    .unwrap();
    let r = &run.report;
    (full, r.disagreement_fallbacks + r.covariance_fallbacks + r.gain_fallbacks)
}

/// The two-filter smoother's consistency: over 100 drives, the normalised squared errors of
/// position and velocity at the update epochs (one every second: the full-rate output there
/// is the combined estimate, σ from the diagonal of P_s; the combination's output exposes no
/// cross-covariance, so these are per-axis terms, each ~χ²₁) average inside the two-sided
/// 95 % bounds of χ²_{2·count}/count, as the RTS NEES above; and the full-rate output keeps
/// ≥ 99 % of the positions inside 3σ.
#[test]
fn monte_carlo_two_filter_normalised_errors_are_inside_their_chi2_bounds() {
    const RUNS: usize = 100;
    let (mut sum, mut count) = (0.0, 0usize);
    let (mut inside, mut total) = (0usize, 0usize);
    for seed in 0..RUNS as u64 {
        let d = simulate(seed + 100);
        let (full, fallbacks) = run_two_filter(&d, false);
        assert_eq!(fallbacks, 0, "seed {seed}");
        assert_eq!(full.len(), TICKS);
        for k in 1..=TICKS {
            let (xs, sig) = full[k - 1];
            let e = d.truth[k] - xs;
            if k % FIX_EVERY == 0 {
                sum += (e[0] / sig[0]).powi(2) + (e[1] / sig[1]).powi(2);
                count += 1;
            }
            inside += usize::from(e[0].abs() <= 3.0 * sig[0]);
            total += 1;
        }
    }
    let anees = sum / count as f64;
    let lo = chi2::quantile(0.025, 2 * count) / count as f64;
    let hi = chi2::quantile(0.975, 2 * count) / count as f64;
    let share = inside as f64 / total as f64;
    println!(
        "two_filter ANEES (per axis) {anees:.3} in [{lo:.3}, {hi:.3}] over {count} epochs; {:.2} % inside 3σ",
        100.0 * share
    );
    assert!(anees > lo && anees < hi, "ANEES {anees:.3} outside [{lo:.3}, {hi:.3}]");
    assert!(share >= 0.99, "{:.2} % inside 3σ", 100.0 * share);
}

/// Std of the velocity fixes of [`two_updates_per_epoch_and_inflations_equal_the_textbook_rts`] (m/s).
const SIGMA_VEL_MPS: f64 = 0.5;
/// Ticks after which that test inflates the covariance by [`INFLATION`]: one right after an
/// update epoch (the epoch is open), one inside the outage (between two epochs).
const INFLATE_AFTER: [usize; 2] = [150, 305];
const INFLATION: [f64; 2] = [4.0, 0.25];

/// Several updates at one epoch (a position and a velocity fix, applied one after the other:
/// P⁻ of the second is P⁺ of the first, Φ between them I) and covariance inflations outside
/// the process model (`Filter::inflate_diagonal`, extra process noise of the interval they
/// fall in): the update epochs must still equal a textbook dense KF + RTS that applies both
/// fixes at the epoch and adds the inflations to the predicted covariance.
#[test]
fn two_updates_per_epoch_and_inflations_equal_the_textbook_rts() {
    let d = simulate(11);
    let mut rng = Rng(0x5eed);
    let vel_fixes: Vec<(f64, f64)> = d
        .fixes
        .iter()
        .map(|&(t, _)| (t, d.truth[(t / DT_S).round() as usize][1] + SIGMA_VEL_MPS * rng.normal()))
        .collect();
    // The textbook: both fixes at each epoch, the inflation added after the tick's updates.
    let (fm, q) = (phi(DT_S), qd(DT_S));
    let (mut x, mut p) = (d.x0, d.p0);
    let mut pred = vec![(x, p)];
    let mut filt = vec![(x, p)];
    let mut fi = 0;
    for k in 1..=TICKS {
        x = fm * x;
        p = fm * p * fm.transpose() + q;
        pred.push((x, p));
        if fi < d.fixes.len() && ((d.fixes[fi].0 / DT_S).round() as usize) == k {
            for (c, z, sigma) in [(0, d.fixes[fi].1, SIGMA_POS_M), (1, vel_fixes[fi].1, SIGMA_VEL_MPS)] {
                let mut h = nalgebra::RowVector2::zeros();
                h[c] = 1.0;
                let s = (h * p * h.transpose())[0] + sigma * sigma;
                let kk = p * h.transpose() / s;
                x += kk * (z - x[c]);
                p = (Matrix2::identity() - kk * h) * p;
            }
            fi += 1;
        }
        filt.push((x, p));
        if INFLATE_AFTER.contains(&k) {
            // P of the tick's end (after its updates) + D: the next prediction starts from it,
            // while the smoothed epoch k keeps P⁺ = filt[k].
            p += Matrix2::from_diagonal(&Vector2::from(INFLATION));
        }
    }
    // The textbook RTS with P⁻_{k+1} = F (P⁺_k + D_k) Fᵀ + Q as the prediction above made it.
    let mut tb = vec![(Vector2::zeros(), Matrix2::zeros()); TICKS + 1];
    tb[TICKS] = filt[TICKS];
    for k in (0..TICKS).rev() {
        let c = filt[k].1 * fm.transpose() * pred[k + 1].1.try_inverse().unwrap();
        tb[k] = (
            filt[k].0 + c * (tb[k + 1].0 - pred[k + 1].0),
            filt[k].1 + c * (tb[k + 1].1 - pred[k + 1].1) * c.transpose(),
        );
    }

    let mut layout = StateLayout::new();
    let block = layout.add("cv", 2).unwrap();
    let p0 = DMatrix::from_column_slice(2, 2, d.p0.as_slice());
    let x0 = Cv(d.x0);
    let mut f = Filter::new(layout.clone(), x0, Process, p0.clone(), 0.0, FilterOptions::default()).unwrap();
    f.add_measurement(Box::new(Fix::position(d.fixes.clone()))).unwrap();
    let vel = Fix { component: 1, sigma: SIGMA_VEL_MPS, ..Fix::position(vel_fixes) };
    f.add_measurement(Box::new(vel)).unwrap();
    f.add_observer(Box::new(RtsRecorder::new(&layout, &x0, &p0, 0.0, SmootherOptions::default())));
    for k in 1..=TICKS {
        f.step(&TimeSpan::new((k - 1) as f64 * DT_S, k as f64 * DT_S)).unwrap();
        if INFLATE_AFTER.contains(&k) {
            f.inflate_diagonal(block, &INFLATION);
        }
    }
    // The forward filter itself is the textbook's.
    let (xf, pf) = filt[TICKS];
    assert!((f.state().0 - xf).norm() < 1e-8 * (1.0 + xf.norm()));
    assert!((Matrix2::from_column_slice(f.covariance().matrix().as_slice()) - pf).norm() < 1e-8 * pf.norm());
    let (rec, _) = take_recorder::<Cv>(f.take_observers());
    let mut epochs = Vec::new();
    let run = rec
        .unwrap()
        .smooth(|e| {
            let tick = (e.t_s / DT_S).round() as usize;
            epochs.push((tick, e.state.0, Matrix2::from_column_slice(e.covariance.as_slice())));
        })
        .unwrap();
    assert_eq!(
        run.report.disagreement_fallbacks + run.report.covariance_fallbacks + run.report.gain_fallbacks,
        0
    );
    // The initial epoch, one per fix tick, and one per second inside the outage.
    assert_eq!(epochs.len(), TICKS / FIX_EVERY + 1);
    for (tick, xs, ps) in &epochs {
        let (x, p) = &tb[*tick];
        assert!((xs - x).norm() < 1e-8 * (1.0 + x.norm()), "tick {tick}: {xs} vs {x}");
        assert!((ps - p).norm() < 1e-8 * p.norm(), "tick {tick}: {ps} vs {p}");
    }
}

/// Re-anchorings (`Filter::reset_components` with the nominal state set anew, as the IMU gap
/// bridge does after a dropout): after tick 150 (an update epoch, still open) the velocity is
/// set from a "fix" with variance 0.09; after tick 305 (inside the outage, between epochs) the
/// position, variance 4. The filter's covariance is then P ← J P Jᵀ + V (J: the identity with
/// the reset diagonal entries zeroed). The update epochs must equal a textbook dense KF + RTS
/// whose transition across the reset is F J, and differ from the one that ignores J (the stale
/// cross-covariance the smoother used before it saw resets).
#[test]
fn resets_are_transitions_of_the_backward_pass() {
    const RESETS: [(usize, usize, f64); 2] = [(150, 1, 0.09), (305, 0, 4.0)];
    let d = simulate(5);
    let (fm, q) = (phi(DT_S), qd(DT_S));
    let textbook_with = |model_reset: bool| {
        let (mut x, mut p) = (d.x0, d.p0);
        let mut pred = vec![(x, p)];
        let mut filt = vec![(x, p)];
        let mut trans = vec![fm; TICKS + 1];
        let mut fi = 0;
        for k in 1..=TICKS {
            x = fm * x;
            p = fm * p * fm.transpose() + q;
            pred.push((x, p));
            if fi < d.fixes.len() && ((d.fixes[fi].0 / DT_S).round() as usize) == k {
                let s = p[(0, 0)] + SIGMA_POS_M * SIGMA_POS_M;
                let kk = p.column(0) / s;
                x += kk * (d.fixes[fi].1 - x[0]);
                p -= kk * p.row(0);
                fi += 1;
            }
            filt.push((x, p));
            if let Some(&(_, i, v)) = RESETS.iter().find(|r| r.0 == k) {
                x[i] = d.truth[k][i] + 0.1;
                let mut j = Matrix2::identity();
                j[(i, i)] = 0.0;
                p = j * p * j.transpose();
                p[(i, i)] = v;
                if model_reset {
                    trans[k] = fm * j;
                }
            }
        }
        let mut tb = vec![(Vector2::zeros(), Matrix2::zeros()); TICKS + 1];
        tb[TICKS] = filt[TICKS];
        for k in (0..TICKS).rev() {
            let c = filt[k].1 * trans[k].transpose() * pred[k + 1].1.try_inverse().unwrap();
            tb[k] = (
                filt[k].0 + c * (tb[k + 1].0 - pred[k + 1].0),
                filt[k].1 + c * (tb[k + 1].1 - pred[k + 1].1) * c.transpose(),
            );
        }
        tb
    };
    let tb = textbook_with(true);
    let stale = textbook_with(false);

    let mut layout = StateLayout::new();
    layout.add("cv", 2).unwrap();
    let p0 = DMatrix::from_column_slice(2, 2, d.p0.as_slice());
    let x0 = Cv(d.x0);
    let mut f = Filter::new(layout.clone(), x0, Process, p0.clone(), 0.0, FilterOptions::default()).unwrap();
    f.add_measurement(Box::new(Fix::position(d.fixes.clone()))).unwrap();
    f.add_observer(Box::new(RtsRecorder::new(&layout, &x0, &p0, 0.0, SmootherOptions::default())));
    for k in 1..=TICKS {
        f.step(&TimeSpan::new((k - 1) as f64 * DT_S, k as f64 * DT_S)).unwrap();
        if let Some(&(_, i, v)) = RESETS.iter().find(|r| r.0 == k) {
            f.state_mut().0[i] = d.truth[k][i] + 0.1;
            f.reset_components(&[(i, v)]);
        }
    }
    let (rec, _) = take_recorder::<Cv>(f.take_observers());
    let mut epochs = Vec::new();
    let run = rec
        .unwrap()
        .smooth(|e| {
            let tick = (e.t_s / DT_S).round() as usize;
            epochs.push((tick, e.state.0, Matrix2::from_column_slice(e.covariance.as_slice())));
        })
        .unwrap();
    assert_eq!(run.report.resets, 2);
    assert_eq!(
        run.report.disagreement_fallbacks + run.report.covariance_fallbacks + run.report.gain_fallbacks,
        0
    );
    let mut stale_gap: f64 = 0.0;
    for (tick, xs, ps) in &epochs {
        let (x, p) = &tb[*tick];
        assert!((xs - x).norm() < 1e-8 * (1.0 + x.norm()), "tick {tick}: {xs} vs {x}");
        assert!((ps - p).norm() < 1e-8 * p.norm(), "tick {tick}: {ps} vs {p}");
        stale_gap = stale_gap.max((xs - stale[*tick].0).norm());
    }
    // The test can fail: the stale-cross-covariance answer is far from the smoother's.
    assert!(stale_gap > 1e-3, "the reset made no difference ({stale_gap})");
}

/// The two-filter combination reads no transition: recorded without them (as the pipeline does
/// for `two_filter`) its outputs are bit-identical to those of a recording with them; RTS,
/// which needs them, refuses such a recording.
#[test]
fn two_filter_needs_no_transitions_and_rts_refuses_a_recording_without_them() {
    let d = simulate(7);
    let (with, f_with) = run_two_filter(&d, true);
    let (without, f_without) = run_two_filter(&d, false);
    assert_eq!(f_with, f_without);
    assert_eq!(with.len(), without.len());
    for (k, (a, b)) in with.iter().zip(&without).enumerate() {
        let bits = |s: &Sample| [s.0[0], s.0[1], s.1[0], s.1[1]].map(f64::to_bits);
        assert_eq!(bits(a), bits(b), "sample {k}");
    }
    let mut layout = StateLayout::new();
    layout.add("cv", 2).unwrap();
    let p0 = DMatrix::from_column_slice(2, 2, d.p0.as_slice());
    let x0 = Cv(d.x0);
    let opts = SmootherOptions { transition: false, ..SmootherOptions::default() };
    let mut f = Filter::new(layout.clone(), x0, Process, p0.clone(), 0.0, FilterOptions::default()).unwrap();
    f.add_measurement(Box::new(Fix::position(d.fixes.clone()))).unwrap();
    f.add_observer(Box::new(RtsRecorder::new(&layout, &x0, &p0, 0.0, opts)));
    for k in 1..=TICKS {
        f.step(&TimeSpan::new((k - 1) as f64 * DT_S, k as f64 * DT_S)).unwrap();
    }
    let rec = take_recorder::<Cv>(f.take_observers()).0.unwrap();
    let e = rec.smooth(|_| {}).err().expect("refused");
    assert!(e.to_string().contains("transitions"), "{e}");
}

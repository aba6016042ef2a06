//! A non-navigation filter on estimator-core alone: a 2-D constant-velocity target tracked by
//! a range/bearing sensor at the origin, with the textbook discrete process noise of the
//! continuous white-noise acceleration model (Bar-Shalom, Li & Kirubarajan 2001, §6.2.2,
//! eq. 6.2.2-12), per axis
//!
//! > Q_d = q̃ [T³/3  T²/2; T²/2  T],   Φ = [1 T; 0 1],
//!
//! declared [`Discretisation::Discrete`] so that the filter applies P ← Φ P Φᵀ + Q_d. The truth
//! is simulated with exact draws of that Q_d. A [`FilterObserver`] computes the full-P NEES
//! ẽᵀ P⁻¹ ẽ (ẽ = truth ⊖ x̂, through [`ErrorState::difference`]) at the end of every step, and
//! a Monte Carlo over N runs compares the ANEES with its two-sided 95 % χ² bounds
//! χ²_{0.025, 4N}/N … χ²_{0.975, 4N}/N.
//!
//! `cargo run --release -p estimator-core --example cv_target` prints the ANEES with the
//! discrete declaration and with the same Q_d declared continuous-time (the trapezoid rule on
//! an already discrete Q); `cargo test --release -p estimator-core --example cv_target` asserts
//! the first inside the bounds and the second outside.

use estimator_core::observer::StepEnd;
use estimator_core::{
    chi2, BlockId, Discretisation, ErrorState, Filter, FilterObserver, FilterOptions, Linearization,
    Measurement, MeasurementError, ProcessError, ProcessModel, StateLayout, TimeSpan, Transition,
};
use nalgebra::{DMatrix, Matrix2, Vector2, Vector4};

/// Sampling interval of the process and of the sensor (s).
const T_S: f64 = 1.0;
/// Power spectral density of the acceleration noise q̃ (m²/s³).
const Q_TILDE: f64 = 0.5;
/// Range noise (m) and bearing noise (rad).
const SIGMA_RANGE_M: f64 = 5.0;
const SIGMA_BEARING_RAD: f64 = 2e-3;
/// Steps per run.
const STEPS: usize = 80;

/// The target state [x, y, vx, vy] (m, m/s): additive retraction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target(pub Vector4<f64>);

impl ErrorState for Target {
    fn inject(&mut self, _layout: &StateLayout, dx: &[f64]) {
        self.0 += Vector4::from_column_slice(dx);
    }
    fn difference(&self, _layout: &StateLayout, other: &Self, out: &mut [f64]) {
        out.copy_from_slice((self.0 - other.0).as_slice());
    }
    fn check_finite(&self) -> Result<(), String> {
        if self.0.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err("target".into())
        }
    }
}

/// The per-axis Q_d of the continuous white-noise acceleration model over `dt` (Bar-Shalom
/// eq. 6.2.2-12).
pub fn cwna_q(dt: f64, q_tilde: f64) -> Matrix2<f64> {
    q_tilde * Matrix2::new(dt.powi(3) / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt)
}

/// Constant velocity with the discrete Q_d, declared as `discretisation`.
pub struct ConstantVelocity {
    /// How the Q written is declared (the model's Q is discrete; `ContinuousAccumulated` is the
    /// misuse the example shows).
    pub discretisation: Discretisation,
}

impl ProcessModel<Target> for ConstantVelocity {
    type Input = TimeSpan;
    fn propagate(&mut self, x: &mut Target, u: &TimeSpan, out: &mut Transition) -> Result<(), ProcessError> {
        let dt = u.dt_s();
        if dt.is_nan() || dt <= 0.0 {
            return Err(ProcessError::Input(format!("non-positive interval {dt} s")));
        }
        x.0[0] += x.0[2] * dt;
        x.0[1] += x.0[3] * dt;
        out.phi.fill_with_identity();
        out.phi[(0, 2)] = dt;
        out.phi[(1, 3)] = dt;
        let q = cwna_q(dt, Q_TILDE);
        out.q.fill(0.0);
        for (p, v) in [(0, 2), (1, 3)] {
            out.q[(p, p)] = q[(0, 0)];
            out.q[(p, v)] = q[(0, 1)];
            out.q[(v, p)] = q[(1, 0)];
            out.q[(v, v)] = q[(1, 1)];
        }
        out.dt_s = dt;
        out.discretisation = self.discretisation;
        Ok(())
    }
}

/// Range and bearing of the target from a sensor at the origin.
pub struct RangeBearing {
    /// (t, range m, bearing rad), in time order.
    pub data: Vec<(f64, f64, f64)>,
    next: usize,
    staged: (f64, f64),
    blocks: Vec<BlockId>,
}

impl RangeBearing {
    /// A sensor over the given data.
    pub fn new(data: Vec<(f64, f64, f64)>) -> Self {
        Self { data, next: 0, staged: (0.0, 0.0), blocks: Vec::new() }
    }
}

impl Measurement<Target> for RangeBearing {
    fn name(&self) -> &str {
        "range_bearing"
    }
    fn dim(&self) -> usize {
        2
    }
    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        self.blocks = vec![layout.require("target")?];
        Ok(())
    }
    fn blocks(&self) -> &[BlockId] {
        &self.blocks
    }
    fn next_time(&self) -> Option<f64> {
        self.data.get(self.next).map(|d| d.0)
    }
    fn prepare(&mut self, t_s: f64, tol_s: f64, _x: &Target) -> bool {
        while self.data.get(self.next).is_some_and(|d| d.0 < t_s - tol_s) {
            self.next += 1;
        }
        match self.data.get(self.next) {
            Some(&(t, r, b)) if (t - t_s).abs() <= tol_s => {
                self.staged = (r, b);
                self.next += 1;
                true
            }
            _ => false,
        }
    }
    /// r = √(x² + y²), θ = atan2(y, x); H = [x/r y/r 0 0; −y/r² x/r² 0 0].
    fn linearize(&self, x: &Target, lin: &mut Linearization) -> Result<(), MeasurementError> {
        let (px, py) = (x.0[0], x.0[1]);
        let r2 = px * px + py * py;
        let r = r2.sqrt();
        if r < 1e-6 {
            return Err(MeasurementError::Data("target at the sensor: bearing undefined".into()));
        }
        let db = self.staged.1 - py.atan2(px);
        lin.residual[0] = self.staged.0 - r;
        lin.residual[1] = db.sin().atan2(db.cos());
        lin.h.fill(0.0);
        lin.h[(0, 0)] = px / r;
        lin.h[(0, 1)] = py / r;
        lin.h[(1, 0)] = -py / r2;
        lin.h[(1, 1)] = px / r2;
        lin.set_r_diagonal(&[SIGMA_RANGE_M, SIGMA_BEARING_RAD]);
        Ok(())
    }
}

/// The full-P NEES ẽᵀ P⁻¹ ẽ at the end of each step, ẽ = truth ⊖ x̂ (truth[k] at step k + 1).
pub struct NeesObserver {
    layout: StateLayout,
    truth: Vec<Target>,
    /// NEES per step.
    pub nees: Vec<f64>,
    /// Accepted updates seen (through `on_update`).
    pub updates: usize,
}

impl FilterObserver<Target> for NeesObserver {
    fn on_update(&mut self, u: &estimator_core::observer::Update<'_, Target>) {
        self.updates += usize::from(u.gate.accepted);
    }
    fn on_step_end(&mut self, e: &StepEnd<'_, Target>) {
        let k = self.nees.len();
        let Some(truth) = self.truth.get(k) else { return };
        let mut d = [0.0; 4];
        truth.difference(&self.layout, e.state, &mut d);
        let d = nalgebra::DVector::from_column_slice(&d);
        let nees = e.covariance.clone().cholesky().map_or(f64::NAN, |c| d.dot(&c.solve(&d)));
        self.nees.push(nees);
    }
}

/// SplitMix64 with Box–Muller normals (no dependency).
pub struct Rng(u64);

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

/// One run: simulate the truth and the measurements, filter, return the NEES per step and the
/// number of accepted updates the observer saw.
pub fn run_once(seed: u64, discretisation: Discretisation) -> (Vec<f64>, usize) {
    let mut rng = Rng(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0x1234_5678);
    let l = cwna_q(T_S, Q_TILDE).cholesky().map(|c| c.l()).unwrap_or_else(Matrix2::zeros);
    let mut truth = Vector4::new(3000.0, 1500.0, -8.0, 12.0);
    let p0 = DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(&[400.0, 400.0, 4.0, 4.0]));
    let x0 = Target(
        truth
            + Vector4::new(20.0 * rng.normal(), 20.0 * rng.normal(), 2.0 * rng.normal(), 2.0 * rng.normal()),
    );
    let mut states = Vec::with_capacity(STEPS);
    let mut data = Vec::with_capacity(STEPS);
    for k in 1..=STEPS {
        let (wx, wy) =
            (l * Vector2::new(rng.normal(), rng.normal()), l * Vector2::new(rng.normal(), rng.normal()));
        truth = Vector4::new(
            truth[0] + T_S * truth[2] + wx[0],
            truth[1] + T_S * truth[3] + wy[0],
            truth[2] + wx[1],
            truth[3] + wy[1],
        );
        states.push(Target(truth));
        let r = truth[0].hypot(truth[1]) + SIGMA_RANGE_M * rng.normal();
        let b = truth[1].atan2(truth[0]) + SIGMA_BEARING_RAD * rng.normal();
        data.push((k as f64 * T_S, r, b));
    }
    let mut layout = StateLayout::new();
    if layout.add("target", 4).is_err() {
        return (Vec::new(), 0);
    }
    let observer = NeesObserver { layout: layout.clone(), truth: states, nees: Vec::new(), updates: 0 };
    let Ok(mut filter) =
        Filter::new(layout, x0, ConstantVelocity { discretisation }, p0, 0.0, FilterOptions::default())
    else {
        return (Vec::new(), 0);
    };
    if filter.add_measurement(Box::new(RangeBearing::new(data))).is_err() {
        return (Vec::new(), 0);
    }
    filter.add_observer(Box::new(observer));
    for k in 1..=STEPS {
        if filter.step(&TimeSpan::new((k - 1) as f64 * T_S, k as f64 * T_S)).is_err() {
            break;
        }
    }
    filter.observer::<NeesObserver>().map(|o| (o.nees.clone(), o.updates)).unwrap_or_default()
}

/// Monte Carlo over `runs` seeds: (time-mean ANEES, share of steps whose ANEES is inside the
/// bounds, bounds).
pub fn monte_carlo(runs: usize, discretisation: Discretisation) -> (f64, f64, (f64, f64)) {
    let nees: Vec<Vec<f64>> = (0..runs as u64).map(|s| run_once(s, discretisation).0).collect();
    let n = runs as f64;
    let bounds = (chi2::quantile(0.025, 4 * runs) / n, chi2::quantile(0.975, 4 * runs) / n);
    let mut mean = 0.0;
    let mut inside = 0usize;
    for k in 0..STEPS {
        let a = nees.iter().map(|r| r.get(k).copied().unwrap_or(f64::NAN)).sum::<f64>() / n;
        mean += a / STEPS as f64;
        inside += usize::from(a >= bounds.0 && a <= bounds.1);
    }
    (mean, inside as f64 / STEPS as f64, bounds)
}

fn main() {
    for (label, d) in [
        ("discrete Q_d declared Discrete", Discretisation::Discrete),
        ("discrete Q_d through the trapezoid", Discretisation::ContinuousAccumulated),
    ] {
        let (mean, inside, (lo, hi)) = monte_carlo(200, d);
        println!(
            "{label}: time-mean ANEES {mean:.3} (4 expected), bounds [{lo:.3}, {hi:.3}], {:.1} % of steps inside",
            100.0 * inside
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The discrete declaration: the ANEES over 200 runs inside its 95 % χ² bounds, on average
    /// over the steps and at ≥ 85 % of them (95 % expected).
    #[test]
    fn discrete_q_gives_a_consistent_nees() {
        let (mean, inside, (lo, hi)) = monte_carlo(200, Discretisation::Discrete);
        eprintln!("discrete: time-mean ANEES {mean:.3}, bounds [{lo:.3}, {hi:.3}], inside {inside:.3}");
        assert!(mean >= lo && mean <= hi, "time-mean ANEES {mean} outside [{lo}, {hi}]");
        assert!(inside >= 0.85, "only {:.1} % of the steps inside the bounds", 100.0 * inside);
    }

    /// The same Q_d through the trapezoid rule (declared continuous-time): outside the bounds,
    /// so the test above can fail.
    #[test]
    fn discrete_q_through_the_trapezoid_is_inconsistent() {
        let (mean, _, (lo, hi)) = monte_carlo(200, Discretisation::ContinuousAccumulated);
        eprintln!("trapezoid: time-mean ANEES {mean:.3}, bounds [{lo:.3}, {hi:.3}]");
        assert!(mean < lo || mean > hi, "time-mean ANEES {mean} inside [{lo}, {hi}]");
    }

    /// The observer saw every update, and x ⊖ x = 0 for the additive retraction.
    #[test]
    fn observer_sees_every_update() {
        let (nees, updates) = run_once(7, Discretisation::Discrete);
        assert_eq!(nees.len(), STEPS);
        assert_eq!(updates, STEPS);
        assert!(nees.iter().all(|v| v.is_finite() && *v >= 0.0));
    }
}

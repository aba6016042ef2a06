//! Stochastic clones of the INS pose for delayed measurements (OpenVINS-style): a GNSS position
//! fix that refers to a past epoch t_d and arrives L seconds later is applied through a clone
//! of the position taken at t_d (Mourikis & Roumeliotis 2007: the clone keeps P_cc = P_bb and
//! P_cx = P_bx, the filter then carries the correlation of the clone with the moving state, and
//! the update at t_d + L corrects the current state through it). Applied late as if current,
//! the same fix is off by v·L along the track.
//!
//! Simulated and cheap: 60 s at 100 Hz of a level drive north at 15 m/s (the truth is the
//! mechanization of error-free increments), white IMU noise as declared to the filter, a fix
//! every second with 0.5 m noise and L = 0.3 s (a 4.5 m offset when applied late).

use estimator_core::{BlockId, ProcessModel};
use estimator_core::{
    Filter, FilterOptions, Innovation, Linearization, Measurement, MeasurementError, NewBlock, StateLayout,
    Transition,
};
use ins_models::earth::{gravity, ned_difference, offset_ned, WGS84_A_M, WGS84_OMEGA_IE_RADPS};
use ins_models::mechanization::PositionMethod;
use ins_models::process::{ImuNoise, InsProcess};
use ins_models::rotation::euler_to_quaternion;
use ins_models::state::{ImuErrorBlocks, ImuErrors, InsBlocks, InsState};
use ins_models::{Geodetic, ImuIncrement, Pva};
use nalgebra::{DMatrix, Vector3};

const DT_S: f64 = 0.01;
const STEPS: usize = 6000;
const SPEED_MPS: f64 = 15.0;
/// A fix every 100 steps (1 s), delivered 30 steps (0.3 s) late.
const FIX_EVERY: usize = 100;
const LATENCY_STEPS: usize = 30;
const FIX_STD_M: f64 = 0.5;
const ARW_RAD_PER_SQRT_S: f64 = 2e-4;
const VRW_MPS_PER_SQRT_S: f64 = 2e-3;
/// Statistics from this time on (s), after the initial transient.
const SETTLED_S: f64 = 10.0;

/// A GNSS position fix of the block named `block` (the current `pos` or a clone of it):
/// residual ν = z ⊖ r̂ in NED metres (`earth::ned_difference`), H = I, R = σ² I.
struct PositionFix {
    name: &'static str,
    block: &'static str,
    /// (time of application, fix).
    data: Vec<(f64, Geodetic)>,
    next: usize,
    staged: Option<Geodetic>,
    blocks: Vec<BlockId>,
}

impl PositionFix {
    fn new(name: &'static str, block: &'static str, data: Vec<(f64, Geodetic)>) -> Self {
        Self { name, block, data, next: 0, staged: None, blocks: Vec::new() }
    }
}

impl Measurement<InsState> for PositionFix {
    fn name(&self) -> &str {
        self.name
    }
    fn dim(&self) -> usize {
        3
    }
    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        self.blocks = vec![layout.require(self.block)?];
        Ok(())
    }
    fn blocks(&self) -> &[BlockId] {
        &self.blocks
    }
    fn next_time(&self) -> Option<f64> {
        self.data.get(self.next).map(|d| d.0)
    }
    fn prepare(&mut self, t_s: f64, tol_s: f64, _x: &InsState) -> bool {
        while self.data.get(self.next).is_some_and(|d| d.0 < t_s - tol_s) {
            self.next += 1;
        }
        self.staged = self.data.get(self.next).filter(|d| (d.0 - t_s).abs() <= tol_s).map(|d| d.1);
        if self.staged.is_some() {
            self.next += 1;
        }
        self.staged.is_some()
    }
    fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
        let z = self.staged.ok_or_else(|| MeasurementError::Data("no fix staged".into()))?;
        let id = self.blocks[0];
        let r_hat = if id == x.blocks.pos { Some(&x.pva.pos) } else { x.clones.pos(id) };
        let r_hat =
            r_hat.ok_or_else(|| MeasurementError::Data(format!("'{}' holds no position", self.block)))?;
        lin.residual.copy_from(&ned_difference(r_hat, &z));
        lin.h.fill_with_identity();
        lin.set_r_diagonal(&[FIX_STD_M; 3]);
        Ok(())
    }
    fn innovation(&mut self, _detail: &Innovation<'_>) {}
}

/// SplitMix64 with Box–Muller normals.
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
    fn v3(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal()) * sigma
    }
}

fn noise() -> ImuNoise {
    ImuNoise {
        arw_rad_per_sqrt_s: Vector3::repeat(ARW_RAD_PER_SQRT_S),
        vrw_mps_per_sqrt_s: Vector3::repeat(VRW_MPS_PER_SQRT_S),
        gyro_bias_std_radps: Vector3::zeros(),
        accel_bias_std_mps2: Vector3::zeros(),
        gyro_scale_std: Vector3::zeros(),
        accel_scale_std: Vector3::zeros(),
        gyro_bias_corr_time_s: 3600.0,
        accel_bias_corr_time_s: 3600.0,
        gyro_scale_corr_time_s: 3600.0,
        accel_scale_corr_time_s: 3600.0,
    }
}

/// The error-free increment of step k for a level vehicle heading north at `SPEED_MPS`: the
/// rotation of the navigation frame (Earth rate and transport rate, spherical radius) and the
/// specific force against gravity and the Coriolis term (the truth is its mechanization).
fn true_increment(k: usize, pos: &Geodetic) -> ImuIncrement {
    let (s, c) = pos.lat_rad.sin_cos();
    let r = WGS84_A_M + pos.h_m;
    let w_in = Vector3::new(WGS84_OMEGA_IE_RADPS * c, -SPEED_MPS / r, -WGS84_OMEGA_IE_RADPS * s);
    let v = Vector3::new(SPEED_MPS, 0.0, 0.0);
    let w_ie = Vector3::new(WGS84_OMEGA_IE_RADPS * c, 0.0, -WGS84_OMEGA_IE_RADPS * s);
    let f = Vector3::new(0.0, 0.0, -gravity(pos.lat_rad, pos.h_m)) + (2.0 * w_ie + (w_in - w_ie)).cross(&v);
    ImuIncrement { t_s: k as f64 * DT_S, dt_s: DT_S, dtheta_rad: w_in * DT_S, dvel_mps: f * DT_S }
}

/// How the delayed fixes are applied.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Mode {
    /// Through a clone of the position taken at the epoch of the fix.
    Clone,
    /// At arrival, as if the fix were of the current epoch.
    Late,
}

/// One run: mean 3-D position NEES and RMS horizontal position error after `SETTLED_S`, and
/// the number of accepted fixes.
fn run(mode: Mode, seed: u64) -> (f64, f64, u64) {
    let mut rng = Rng(seed);
    let mut layout = StateLayout::new();
    let blocks =
        InsBlocks::add_to(&mut layout, ImuErrorBlocks { biases: false, scale_factors: false }).unwrap();
    let pva = Pva {
        pos: Geodetic::from_deg(30.5, 114.3, 25.0),
        vel_n: Vector3::new(SPEED_MPS, 0.0, 0.0),
        q_bn: euler_to_quaternion(&Vector3::zeros()),
    };
    let first = ImuIncrement { t_s: 0.0, ..true_increment(0, &pva.pos) };
    let mut truth = InsState::new(pva, ImuErrors::default(), blocks, &first);
    let mut truth_process = InsProcess::new(noise(), PositionMethod::Quaternion, &layout).unwrap();
    let mut scratch = Transition::new(layout.dim());
    let p0 = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(
        [[FIX_STD_M.powi(2); 3], [1e-4; 3], [1e-8; 3]].concat(),
    ));
    let process = InsProcess::new(noise(), PositionMethod::Quaternion, &layout).unwrap();
    let mut f = Filter::new(layout, truth.clone(), process, p0, 0.0, FilterOptions::default()).unwrap();

    let (mut nees_sum, mut e2_sum, mut n) = (0.0, 0.0, 0usize);
    // The fix in flight: the step of its application and the clone it uses (if any).
    let mut pending: Option<(usize, Option<BlockId>)> = None;
    let mut accepted = 0;
    for k in 1..=STEPS {
        let inc = true_increment(k, &truth.pva.pos);
        truth_process.propagate(&mut truth, &inc, &mut scratch).unwrap();
        let noisy = ImuIncrement {
            dtheta_rad: inc.dtheta_rad + rng.v3(ARW_RAD_PER_SQRT_S * DT_S.sqrt()),
            dvel_mps: inc.dvel_mps + rng.v3(VRW_MPS_PER_SQRT_S * DT_S.sqrt()),
            ..inc
        };
        f.step(&noisy).unwrap();
        if let Some((_, clone)) = pending.filter(|p| p.0 == k) {
            // The fix was applied in this step: drop the measurement, then marginalise the clone.
            let (_, stats) = f.remove_measurement("delayed_fix").unwrap();
            accepted += stats.accepted;
            if let Some(id) = clone {
                f.remove_block(id).unwrap();
                assert!(f.layout().get(id).is_err() && f.state().clones.is_empty());
            }
            pending = None;
        }
        if k % FIX_EVERY == 0 && k + LATENCY_STEPS <= STEPS {
            let z = offset_ned(&truth.pva.pos, &rng.v3(FIX_STD_M));
            let apply_at = k + LATENCY_STEPS;
            let t_apply = apply_at as f64 * DT_S;
            let (block, clone) = match mode {
                Mode::Late => ("pos", None),
                Mode::Clone => {
                    let pos = f.state().blocks.pos;
                    let id = f.add_block(NewBlock::clone_of("pos_clone", pos)).unwrap();
                    check_clone_covariance(&f, pos, id);
                    assert_eq!(f.state().clones.pos(id), Some(&f.state().pva.pos));
                    ("pos_clone", Some(id))
                }
            };
            f.add_measurement(Box::new(PositionFix::new("delayed_fix", block, vec![(t_apply, z)]))).unwrap();
            pending = Some((apply_at, clone));
        }
        if k as f64 * DT_S >= SETTLED_S {
            let x = f.state();
            let e = ned_difference(&x.pva.pos, &truth.pva.pos);
            let o = f.layout().offset(x.blocks.pos);
            let p = f.covariance().matrix().fixed_view::<3, 3>(o, o).into_owned();
            nees_sum += p.cholesky().map_or(f64::INFINITY, |c| e.dot(&c.solve(&e)));
            e2_sum += e.x * e.x + e.y * e.y;
            n += 1;
        }
    }
    (nees_sum / n as f64, (e2_sum / n as f64).sqrt(), accepted)
}

/// P_cc = P_bb and P_cx = P_bx for every x (the clone is the block, fully correlated).
fn check_clone_covariance(f: &Filter<InsState, InsProcess>, source: BlockId, clone: BlockId) {
    let p = f.covariance().matrix();
    let (b, c) = (f.layout().offset(source), f.layout().offset(clone));
    for i in 0..3 {
        for j in 0..p.ncols() {
            let x = if j >= c && j < c + 3 { b + (j - c) } else { j };
            assert_eq!(p[(c + i, j)], p[(b + i, x)], "P[{},{}]", c + i, j);
        }
    }
}

#[test]
fn a_delayed_fix_through_a_position_clone_is_consistent_and_better_than_applied_late() {
    for seed in [1u64, 2] {
        let (nees_clone, rms_clone, n_clone) = run(Mode::Clone, seed);
        let (nees_late, rms_late, n_late) = run(Mode::Late, seed);
        // Every fix was applied (no gate: the comparison is of the same updates).
        assert_eq!((n_clone, n_late), (59, 59));
        println!(
            "seed {seed}: clone: mean pos NEES {nees_clone:.2}, RMS horizontal {rms_clone:.3} m; \
             late: mean pos NEES {nees_late:.2}, RMS horizontal {rms_late:.3} m"
        );
        // Consistent: the mean 3-D NEES is about 3 (one run's time average, correlated samples).
        assert!((1.0..6.0).contains(&nees_clone), "clone NEES {nees_clone}");
        assert!(nees_late > 3.0 * nees_clone, "late NEES {nees_late} vs clone {nees_clone}");
        assert!(rms_clone < 0.5 * rms_late, "clone RMS {rms_clone} m vs late {rms_late} m");
    }
}

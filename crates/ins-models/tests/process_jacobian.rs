//! The INS process model's F against the numerical Jacobian of the strapdown mechanization,
//! through the error-state retraction and its inverse (`estimator_core::testing::
//! check_process_jacobian`), at random states anywhere on Earth (high latitudes included), any
//! attitude, velocities up to 40 m/s, random IMU errors and motion, 15 and 21 states, both
//! position methods, with or without a plug-in block.
//!
//! x_a ⊖ x_b is `InsState`'s own `ErrorState::difference` (δr by `earth::ned_difference`, δv
//! subtracted, φ = rotvec(q_a ⊗ q_b⁻¹), IMU errors and extra blocks subtracted); the newtype
//! here only carries the gravity-gradient process model below.

use estimator_core::testing::{check_process_jacobian, ProcessCheck};
use estimator_core::{ErrorState, ProcessError, ProcessModel, StateLayout, Transition};
use ins_models::earth::{gravity, radii};
use ins_models::mechanization::PositionMethod;
use ins_models::process::{ImuNoise, InsProcess};
use ins_models::rotation::euler_to_quaternion;
use ins_models::state::{
    ExtraBlockSpec, ExtraProcess, ExtraStates, ImuErrorBlocks, ImuErrors, InsBlocks, InsState,
};
use ins_models::{Geodetic, ImuIncrement, Pva};
use nalgebra::Vector3;
use proptest::prelude::*;

/// `InsState` with the inverse retraction.
#[derive(Debug, Clone)]
struct Ins(InsState);

impl ErrorState for Ins {
    fn inject(&mut self, layout: &StateLayout, dx: &[f64]) {
        self.0.inject(layout, dx)
    }
    fn difference(&self, layout: &StateLayout, other: &Self, out: &mut [f64]) {
        self.0.difference(layout, &other.0, out)
    }
    fn check_finite(&self) -> Result<(), String> {
        self.0.check_finite()
    }
}

/// `InsProcess` over the newtype.
///
/// Two known simplifications of F's gravity gradient are replaced here by the derivatives of
/// the gravity model the mechanization uses, so that everything else is checked at full
/// precision (as in Shin 2005 and KF-GINS; both are far below the noise of any IMU here):
/// - F_vr[D, N] leaves out the latitude derivative of normal gravity,
///   (∂g/∂φ)/(R_M + h) ≤ 8e-9 m/s² per metre; without it the check fails with
///   `F[vel, pos] entry (2, 0)` away from the equator and the poles;
/// - F_vr[D, D] = 2g/(√(R_M R_N) + h) instead of −∂g/∂h of the Somigliana model with its
///   height correction (0.3 % apart: 3.074e-6 vs 3.084e-6 s⁻²); without it the check fails
///   with `F[vel, pos] entry (2, 2)`.
#[derive(Debug, Clone)]
struct Process(InsProcess);

impl ProcessModel<Ins> for Process {
    type Input = ImuIncrement;
    fn propagate(
        &mut self,
        x: &mut Ins,
        input: &ImuIncrement,
        out: &mut Transition,
    ) -> Result<(), ProcessError> {
        let pos = x.0.pva.pos;
        let blocks = x.0.blocks;
        self.0.propagate(&mut x.0, input, out)?;
        let (d, dh) = (1e-6, 1.0);
        let (lat, h) = (pos.lat_rad, pos.h_m);
        let dg_dlat = (gravity(lat + d, h) - gravity(lat - d, h)) / (2.0 * d);
        let dg_dh = (gravity(lat, h + dh) - gravity(lat, h - dh)) / (2.0 * dh);
        let (rm, rn) = radii(lat);
        let model = 2.0 * gravity(lat, h) / ((rm * rn).sqrt() + h);
        // pos and vel are the first two blocks (dim 3) of every layout built here.
        let (v, r) = (blocks.vel.index() * 3, blocks.pos.index() * 3);
        out.phi[(v + 2, r)] += dg_dlat / (rm + h) * out.dt_s;
        out.phi[(v + 2, r + 2)] += (-dg_dh - model) * out.dt_s;
        Ok(())
    }
}

fn noise() -> ImuNoise {
    let deg_h = ins_models::units::DEG_PER_H;
    ImuNoise {
        arw_rad_per_sqrt_s: Vector3::repeat(0.2 * ins_models::units::DEG_PER_SQRT_H),
        vrw_mps_per_sqrt_s: Vector3::repeat(0.2 / 60.0),
        gyro_bias_std_radps: Vector3::repeat(200.0 * deg_h),
        accel_bias_std_mps2: Vector3::repeat(1e-2),
        gyro_scale_std: Vector3::repeat(1e-3),
        accel_scale_std: Vector3::repeat(1e-3),
        gyro_bias_corr_time_s: 3600.0,
        accel_bias_corr_time_s: 3000.0,
        gyro_scale_corr_time_s: 7200.0,
        accel_scale_corr_time_s: 5000.0,
    }
}

/// The check used for the INS: steps per block, round-off resolutions (a latitude/longitude
/// in f64 resolves ≈ 2e-9 m), and the Gauss–Markov diagonals (held constant by the nominal
/// propagation of the INS biases and scale factors, as in KF-GINS) compared with −1/τ.
///
/// The relative tolerance is 1e-4 plus the largest scale-factor error: F's IMU-error columns
/// use the compensated rates, −C_b^n and −C_b^n diag(f^b), where the exact derivative of the
/// compensation (x̃ − b·dt)/(1 + s) carries another 1/(1 + s) (0.1 % at 1000 ppm).
fn check(x: &InsState) -> ProcessCheck {
    let e = &x.imu_errors;
    let s_max = e.gyro_scale.amax().max(e.accel_scale.amax());
    let mut c = ProcessCheck {
        default_step: 1e-3,
        dt_s: 1e-3,
        default_resolution: 1e-15,
        rtol: 1e-4 + 1.05 * s_max,
        atol: 1e-12,
        ..ProcessCheck::default()
    }
    .with_step("pos", 10.0)
    .with_step("vel", 0.1)
    .with_step("att", 1e-4)
    .with_step("gyro_bias", 1e-5)
    .with_step("accel_bias", 1e-3)
    .with_step("gyro_scale", 1e-4)
    .with_step("accel_scale", 1e-4)
    .with_resolution("pos", 3e-9)
    .with_resolution("vel", 2e-14)
    .with_resolution("att", 1e-15);
    let n = noise();
    for (b, tau) in [
        ("gyro_bias", n.gyro_bias_corr_time_s),
        ("accel_bias", n.accel_bias_corr_time_s),
        ("gyro_scale", n.gyro_scale_corr_time_s),
        ("accel_scale", n.accel_scale_corr_time_s),
    ] {
        c = c.with_decay(b, tau);
    }
    // A Gauss–Markov plug-in block's nominal value decays with it (`ExtraProcess::mean_factor`):
    // its diagonal is checked numerically through the propagation like every other entry
    // (with the nominal held constant it would be 0 against the analytic −1/τ).
    c
}

/// Correlation time of the Gauss–Markov plug-in block of the random cases (s).
const EXTRA_GM_TAU_S: f64 = 100.0;

fn v3() -> impl Strategy<Value = Vector3<f64>> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(|(a, b, c)| Vector3::new(a, b, c))
}

/// A zero previous (compensated) sample. The two-sample coning and sculling terms use the
/// previous sample, which the state keeps already compensated and which the error state does
/// not cover: a perturbed bias would not re-compensate it, and with an interval shorter than
/// the previous sample's their bias derivative, (1/12)·Δv_prev× per unit dt, does not vanish
/// with dt. With a zero previous sample these terms are zero (they are O(dt) in F in normal
/// operation and left out of F by design).
fn zero_prev(prev: &ImuIncrement) -> ImuIncrement {
    ImuIncrement::zero(prev.t_s, prev.dt_s)
}

#[derive(Debug, Clone)]
struct Case {
    layout: StateLayout,
    x: Ins,
    process: Process,
    input: ImuIncrement,
}

prop_compose! {
    fn case()(lat in -89.5..89.5f64, lon in -180.0..180.0f64, h in -100.0..3000.0f64,
              vel in v3(), rpy in v3(), w in v3(), a in v3(), bg in v3(), ba in v3(), sg in v3(), sa in v3(),
              scales in any::<bool>(), quaternion in any::<bool>(),
              extra in proptest::option::of((1usize..3, 0u8..3, -1.0..1.0f64)))
        -> Case {
        let mut layout = StateLayout::new();
        let blocks = InsBlocks::add_to(&mut layout, ImuErrorBlocks { biases: true, scale_factors: scales }).unwrap();
        // |v| ≤ 40 m/s.
        let vel_n = vel * (40.0 / 3f64.sqrt());
        let q_bn = euler_to_quaternion(&Vector3::new(rpy.x * 3.1, rpy.y * 1.55, rpy.z * 3.1));
        let pva = Pva { pos: Geodetic::from_deg(lat, lon, h), vel_n, q_bn };
        let errors = ImuErrors {
            gyro_bias_radps: bg * 1e-3,
            accel_bias_mps2: ba * 0.1,
            gyro_scale: sg * 1e-3,
            accel_scale: sa * 1e-3,
        };
        // Specific force: gravity reaction plus up to ±5 m/s² per axis; rates up to 1 rad/s.
        let f_b = q_bn.inverse() * Vector3::new(0.0, 0.0, -9.8) + a * 5.0;
        let dt = 0.01;
        let prev = ImuIncrement { t_s: 100.0, dt_s: dt, dtheta_rad: w * dt * 0.9, dvel_mps: f_b * dt * 1.01 };
        let input = ImuIncrement { t_s: 100.0 + dt, dt_s: dt, dtheta_rad: w * dt, dvel_mps: f_b * dt };
        let mut x = InsState::new(pva, errors, blocks, &prev);
        x.imu_prev = zero_prev(&prev);
        if let Some((dim, kind, value)) = extra {
            let process = match kind {
                0 => ExtraProcess::RandomConstant,
                1 => ExtraProcess::RandomWalk { density_per_sqrt_s: 1e-4 },
                _ => ExtraProcess::GaussMarkov { std: 0.01, corr_time_s: EXTRA_GM_TAU_S },
            };
            let spec = ExtraBlockSpec { name: "plugin".into(), initial: vec![value; dim], initial_std: vec![0.1; dim], process };
            x.extra = ExtraStates::add_to(&mut layout, vec![spec]).unwrap();
        }
        let method = if quaternion { PositionMethod::Quaternion } else { PositionMethod::Simple };
        let process = Process(InsProcess::with_extra(noise(), method, &layout, &x.extra).unwrap());
        Case { layout, x: Ins(x), process, input }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn process_jacobian_matches_the_mechanization(c in case()) {
        check_process_jacobian(&c.process, &c.layout, &c.x, &c.input, &check(&c.x.0))
            .map_err(TestCaseError::fail)?;
    }
}

/// The check has teeth: an F whose velocity–attitude block has the wrong sign fails, naming
/// the block pair and the entry.
#[test]
fn a_wrong_sign_in_f_is_caught_and_named() {
    #[derive(Debug, Clone)]
    struct Wrong(Process, usize, usize);
    impl ProcessModel<Ins> for Wrong {
        type Input = ImuIncrement;
        fn propagate(
            &mut self,
            x: &mut Ins,
            input: &ImuIncrement,
            out: &mut Transition,
        ) -> Result<(), ProcessError> {
            self.0.propagate(x, input, out)?;
            let (v, a) = (self.1, self.2);
            for i in 0..3 {
                for j in 0..3 {
                    let e = out.phi[(v + i, a + j)];
                    out.phi[(v + i, a + j)] = -e;
                }
            }
            Ok(())
        }
    }
    let mut layout = StateLayout::new();
    let blocks = InsBlocks::add_to(&mut layout, ImuErrorBlocks::default()).unwrap();
    let pva = Pva {
        pos: Geodetic::from_deg(60.0, 10.0, 100.0),
        vel_n: Vector3::new(10.0, -5.0, 0.3),
        q_bn: euler_to_quaternion(&Vector3::new(0.1, -0.05, 2.0)),
    };
    let prev = ImuIncrement {
        t_s: 1.0,
        dt_s: 0.01,
        dtheta_rad: Vector3::new(1e-3, 0.0, 2e-3),
        dvel_mps: Vector3::new(0.01, 0.0, -0.098),
    };
    let input = ImuIncrement { t_s: 1.01, ..prev };
    let mut x = Ins(InsState::new(pva, ImuErrors::default(), blocks, &prev));
    x.0.imu_prev = zero_prev(&prev);
    let good = Process(InsProcess::new(noise(), PositionMethod::Quaternion, &layout).unwrap());
    check_process_jacobian(&good, &layout, &x, &input, &check(&x.0)).unwrap();
    let wrong = Wrong(good, layout.offset(blocks.vel), layout.offset(blocks.att));
    let err = check_process_jacobian(&wrong, &layout, &x, &input, &check(&x.0)).unwrap_err();
    assert!(err.contains("F[vel, att]"), "{err}");
}

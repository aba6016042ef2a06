//! Every measurement plug-in at a known state with hand-computed residual, H and R, and a
//! "truth ⊕ δx" check (`estimator_core::testing::check_truth_perturbation`): staged with a datum
//! computed here as z = h(truth) from the geometry (not from the plug-in's formula), the residual
//! is zero at the truth and −H·δx at truth ⊕ δx. The Jacobian check alone cannot see a sign
//! that is wrong in both the residual and H (a flipped lever arm); these tests can.
//!
//! The known state: latitude 45°, heading east (yaw 90°, level), so that
//! C_b^n = [[0, −1, 0], [1, 0, 0], [0, 0, 1]] (body x → east, body y → south). The raw gyro is
//! set to C_n^b ω_in^n + ω_nb^b, so that the body rate relative to the navigation frame is
//! exactly the chosen ω_nb^b and the Earth-rate terms cancel in the hand computations.

use estimator_core::testing::{check_measurement_jacobian, check_truth_perturbation, JacobianCheck};
use estimator_core::{Gate, Linearization, Measurement, StateLayout};
use ins_models::earth::{offset_ned, omega_en_n, omega_ie_n};
use ins_models::rotation::euler_to_quaternion;
use ins_models::state::{ExtraProcess, ExtraStates, ImuErrorBlocks, ImuErrors, InsBlocks, InsState};
use ins_models::{Geodetic, GnssFix, ImuIncrement, Pva, SpeedSample};
use measurements::{
    GnssPosition, GnssVelocity, HeadingZaru, HeightConstraint, InsMeasurement, Nhc, Odometer, SensorData,
    Zaru, Zupt, DEFAULT_REACQUIRE_AFTER,
};
use nalgebra::{DMatrix, Matrix3, Vector3};

const DT_S: f64 = 0.01;

/// The known state: 45° N, 7° E, 200 m, heading east, velocity `vel_n`, body rate relative to
/// the navigation frame `w_nb` (rad/s), with gyro/accel bias blocks (zero biases).
fn known_state(vel_n: Vector3<f64>, w_nb: Vector3<f64>) -> (StateLayout, InsState) {
    let mut layout = StateLayout::new();
    let blocks = InsBlocks::add_to(&mut layout, ImuErrorBlocks::default()).unwrap();
    let pos = Geodetic::from_deg(45.0, 7.0, 200.0);
    let q_bn = euler_to_quaternion(&Vector3::new(0.0, 0.0, 90f64.to_radians()));
    let c_nb = q_bn.to_rotation_matrix().into_inner().transpose();
    let w_in = omega_ie_n(pos.lat_rad) + omega_en_n(&pos, &vel_n);
    let w_ib = c_nb * w_in + w_nb;
    let raw = ImuIncrement { t_s: 10.0, dt_s: DT_S, dtheta_rad: w_ib * DT_S, dvel_mps: Vector3::zeros() };
    let mut x = InsState::new(Pva { pos, vel_n, q_bn }, ImuErrors::default(), blocks, &raw);
    x.imu_raw = raw;
    (layout, x)
}

/// C_b^n of the known state, written out.
fn c_bn_east() -> Matrix3<f64> {
    Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
}

/// A δx over pos, vel, att and the gyro bias (other blocks zero), small enough for the
/// second-order terms to stay below 1e-3 of the first-order ones.
fn delta(layout: &StateLayout) -> Vec<f64> {
    let mut dx = vec![0.0; layout.dim()];
    let put = |dx: &mut Vec<f64>, name: &str, v: [f64; 3]| {
        let o = layout.offset(layout.find(name).unwrap());
        dx[o..o + 3].copy_from_slice(&v);
    };
    put(&mut dx, "pos", [0.3, -0.2, 0.1]);
    put(&mut dx, "vel", [0.02, -0.03, 0.01]);
    put(&mut dx, "att", [1e-4, -2e-4, 3e-4]);
    put(&mut dx, "gyro_bias", [2e-5, -1e-5, 3e-5]);
    dx
}

fn linearize(m: &dyn Measurement<InsState>, layout: &StateLayout, x: &InsState) -> Linearization {
    let k: usize = m.blocks().iter().map(|b| layout.block(*b).dim).sum();
    let mut lin = Linearization::new(m.dim(), k);
    m.linearize(x, &mut lin).unwrap();
    lin
}

fn assert_close(got: f64, want: f64, tol: f64, what: &str) {
    assert!((got - want).abs() <= tol, "{what}: {got:.9e}, expected {want:.9e} (±{tol:.0e})");
}

fn assert_block(h: &DMatrix<f64>, col: usize, want: &Matrix3<f64>, rows: usize, tol: f64, what: &str) {
    for i in 0..rows {
        for j in 0..3 {
            assert_close(h[(i, col + j)], want[(i, j)], tol, &format!("{what} ({i}, {j})"));
        }
    }
}

fn fix_at(t_s: f64, pos: Geodetic, std: Vector3<f64>, vel: Option<Vector3<f64>>) -> GnssFix {
    GnssFix {
        t_s,
        pos,
        pos_std_m: std,
        vel_n: vel,
        vel_std_mps: vel.map(|_| Vector3::new(0.1, 0.2, 0.3)),
        quality: None,
    }
}

fn chi2_gate(reacquire_after: u32) -> Gate {
    Gate::ChiSquare { probability: 0.999, reacquire_after }
}

const LEVER_M: [f64; 3] = [1.0, 0.5, -1.5];

#[test]
fn gnss_position_known_antenna_std_scale_and_h() {
    let (layout, x) = known_state(Vector3::new(0.0, 10.0, 0.0), Vector3::zeros());
    // C_b^n l = (−0.5, 1, −1.5) NED; the fix is 3 m north and 1 m up of that antenna.
    let lever_n = Vector3::new(-0.5, 1.0, -1.5);
    assert!((c_bn_east() * Vector3::from(LEVER_M) - lever_n).norm() < 1e-15);
    assert!((x.c_bn() - c_bn_east()).amax() < 1e-15);
    let antenna = offset_ned(&x.pva.pos, &lever_n);
    let mut m = GnssPosition::new(LEVER_M, vec![].into());
    m.std_scale = 2.0;
    m.bind(&layout).unwrap();
    m.stage(fix_at(
        10.0,
        offset_ned(&antenna, &Vector3::new(3.0, 0.0, -1.0)),
        Vector3::new(0.5, 0.6, 1.2),
        None,
    ));
    let lin = linearize(&m, &layout, &x);
    for (i, want) in [3.0, 0.0, -1.0].into_iter().enumerate() {
        assert_close(lin.residual[i], want, 1e-6, "residual");
    }
    assert_block(&lin.h, 0, &Matrix3::identity(), 3, 0.0, "H_pos");
    // H_att = −(C l)× with C l = (−0.5, 1, −1.5).
    let h_att = Matrix3::new(0.0, -1.5, -1.0, 1.5, 0.0, -0.5, 1.0, 0.5, 0.0);
    assert_block(&lin.h, 3, &h_att, 3, 1e-15, "H_att");
    // R = diag((2 σ)²).
    let r = Matrix3::from_diagonal(&Vector3::new(1.0, 1.44, 5.76));
    assert_block(&lin.r, 0, &r, 3, 1e-12, "R");
    let check = JacobianCheck::default().with_step("pos", 1e-3).with_expected_sigma(&[1.0, 1.2, 2.4]);
    check_measurement_jacobian(&m, &layout, &x, &check).unwrap();
    // A fixed std replaces the receiver's.
    m.std_m = Some([0.2, 0.3, 0.4]);
    let check = JacobianCheck::default().with_step("pos", 1e-3).with_expected_sigma(&[0.2, 0.3, 0.4]);
    check_measurement_jacobian(&m, &layout, &x, &check).unwrap();
}

#[test]
fn gnss_position_truth_perturbation() {
    let (layout, truth) = known_state(Vector3::new(0.0, 10.0, 0.0), Vector3::zeros());
    let mut m = GnssPosition::new(LEVER_M, vec![].into());
    m.bind(&layout).unwrap();
    let antenna = offset_ned(&truth.pva.pos, &Vector3::new(-0.5, 1.0, -1.5));
    m.stage(fix_at(10.0, antenna, Vector3::repeat(1.0), None));
    check_truth_perturbation(&m, &layout, &truth, &delta(&layout), 1e-3, 1e-7).unwrap();
}

/// The correlated-error blocks: h gains + ê (N, E, D), H_e = I₃ after the other columns, the
/// blocks start at 0 with their steady-state σ and decay as Gauss–Markov processes; a bad σ or
/// τ is refused by name.
#[test]
fn gnss_position_correlated_error_adds_e_to_h() {
    use measurements::gnss_position::{CorrelatedError, CORRELATED_D_BLOCK, CORRELATED_NE_BLOCK};
    use measurements::InsMeasurement;
    let (mut layout, mut x) = known_state(Vector3::new(0.0, 10.0, 0.0), Vector3::zeros());
    let mut m = GnssPosition::new(LEVER_M, vec![].into());
    m.correlated_error =
        Some(CorrelatedError { horizontal_std_m: 1.5, vertical_std_m: 3.0, corr_time_s: 120.0 });
    let specs = m.extra_blocks();
    assert_eq!(specs.len(), 2);
    assert_eq!((specs[0].name.as_str(), specs[1].name.as_str()), (CORRELATED_NE_BLOCK, CORRELATED_D_BLOCK));
    assert_eq!((specs[0].initial_std.clone(), specs[1].initial_std.clone()), (vec![1.5, 1.5], vec![3.0]));
    assert_eq!(specs[1].process, ExtraProcess::GaussMarkov { std: 3.0, corr_time_s: 120.0 });
    x.extra = ExtraStates::add_to(&mut layout, specs).unwrap();
    x.extra.values = vec![vec![0.7, -0.4], vec![1.1]];
    m.bind(&layout).unwrap();
    let antenna = offset_ned(&x.pva.pos, &Vector3::new(-0.5, 1.0, -1.5));
    // The fix 3 m north and 1 m up of the antenna: y = (3, 0, −1) − ê.
    m.stage(fix_at(10.0, offset_ned(&antenna, &Vector3::new(3.0, 0.0, -1.0)), Vector3::repeat(0.5), None));
    let lin = linearize(&m, &layout, &x);
    for (i, want) in [3.0 - 0.7, 0.4, -1.0 - 1.1].into_iter().enumerate() {
        assert_close(lin.residual[i], want, 1e-6, "residual");
    }
    assert_block(&lin.h, 0, &Matrix3::identity(), 3, 0.0, "H_pos");
    assert_block(&lin.h, 6, &Matrix3::identity(), 3, 0.0, "H_e");
    // R keeps the white part only.
    assert_block(&lin.r, 0, &Matrix3::from_diagonal_element(0.25), 3, 1e-15, "R");
    // The sign convention: a fix of the antenna plus ê is h(truth); a δx over the e blocks too.
    m.stage(fix_at(10.0, offset_ned(&antenna, &Vector3::new(0.7, -0.4, 1.1)), Vector3::repeat(0.5), None));
    let mut dx = delta(&layout);
    let o = layout.offset(layout.find(CORRELATED_NE_BLOCK).unwrap());
    dx[o..o + 3].copy_from_slice(&[0.2, -0.1, 0.3]);
    check_truth_perturbation(&m, &layout, &x, &dx, 1e-3, 1e-6).unwrap();
    for (bad, key) in [
        (
            CorrelatedError { horizontal_std_m: 0.0, vertical_std_m: 3.0, corr_time_s: 120.0 },
            "horizontal_std_m",
        ),
        (
            CorrelatedError { horizontal_std_m: 1.0, vertical_std_m: f64::NAN, corr_time_s: 120.0 },
            "vertical_std_m",
        ),
        (CorrelatedError { horizontal_std_m: 1.0, vertical_std_m: 3.0, corr_time_s: -1.0 }, "corr_time_s"),
    ] {
        m.correlated_error = Some(bad);
        let e = m.validate().unwrap_err();
        assert!(e.contains(&format!("correlated_error.{key}")), "{e}");
    }
}

#[test]
fn gnss_position_next_time_and_gate() {
    let (layout, x) = known_state(Vector3::zeros(), Vector3::zeros());
    let fixes: Vec<GnssFix> =
        [1.0, 2.0, 3.0].iter().map(|&t| fix_at(t, x.pva.pos, Vector3::repeat(1.0), None)).collect();
    let mut m = GnssPosition::new([0.0; 3], vec![].into());
    m.attach(&SensorData { gnss: fixes.into(), ..Default::default() }).unwrap();
    m.bind(&layout).unwrap();
    assert_eq!(m.next_time(), Some(1.0));
    assert!(!m.prepare(0.5, 1e-3, &x), "no fix before 1 s");
    assert!(m.prepare(1.0005, 1e-3, &x), "within the tolerance");
    assert_eq!(m.next_time(), Some(2.0));
    assert!(m.prepare(3.0, 1e-3, &x), "the 2 s fix is dropped, the 3 s one used");
    assert_eq!(m.next_time(), None);
    assert_eq!(m.gate(), Gate::None);
    m.gate_probability = Some(0.999);
    assert_eq!(m.gate(), chi2_gate(DEFAULT_REACQUIRE_AFTER));
    m.gate_reacquire_after = Some(0);
    assert_eq!(m.gate(), chi2_gate(0));
}

#[test]
fn gnss_velocity_yaw_rate_times_lever_arm() {
    // East at 10 m/s, yawing at 0.2 rad/s: ω_nb × l = (0, 0, 0.2) × (1, 0.5, −1.5) = (−0.1, 0.2, 0),
    // C_b^n of it = (−0.2, −0.1, 0): the antenna moves at (−0.2, 9.9, 0) m/s NED.
    let (layout, x) = known_state(Vector3::new(0.0, 10.0, 0.0), Vector3::new(0.0, 0.0, 0.2));
    let mut m = GnssVelocity::new(LEVER_M);
    m.std_scale = 1.5;
    m.bind(&layout).unwrap();
    let v_ant = Vector3::new(-0.2, 9.9, 0.0);
    m.stage(v_ant + Vector3::new(0.1, -0.2, 0.05), Vector3::new(0.1, 0.2, 0.3));
    let lin = linearize(&m, &layout, &x);
    for (i, want) in [0.1, -0.2, 0.05].into_iter().enumerate() {
        assert_close(lin.residual[i], want, 1e-12, "residual");
    }
    // H_bg = C (l×) for zero scale factors (the gyro bias columns follow vel, att, pos).
    let lx = Matrix3::new(0.0, 1.5, 0.5, -1.5, 0.0, -1.0, -0.5, 1.0, 0.0);
    assert_block(&lin.h, 9, &(c_bn_east() * lx), 3, 1e-12, "H_bg");
    let r = Matrix3::from_diagonal(&Vector3::new(0.0225, 0.09, 0.2025));
    assert_block(&lin.r, 0, &r, 3, 1e-15, "R = diag((1.5 σ)²)");
    let check = JacobianCheck::default()
        .with_step("pos", 1e-3)
        .with_step("vel", 1e-4)
        .with_step("gyro_bias", 1e-7)
        .with_expected_sigma(&[0.15, 0.3, 0.45]);
    check_measurement_jacobian(&m, &layout, &x, &check).unwrap();
}

#[test]
fn gnss_velocity_truth_perturbation() {
    let (layout, truth) = known_state(Vector3::new(0.0, 10.0, 0.0), Vector3::new(0.0, 0.0, 0.2));
    let mut m = GnssVelocity::new(LEVER_M);
    m.bind(&layout).unwrap();
    m.stage(Vector3::new(-0.2, 9.9, 0.0), Vector3::repeat(0.1));
    check_truth_perturbation(&m, &layout, &truth, &delta(&layout), 1e-3, 1e-9).unwrap();
}

#[test]
fn gnss_velocity_next_time_only_fixes_with_velocity_and_gate() {
    let (layout, x) = known_state(Vector3::zeros(), Vector3::zeros());
    let fixes = vec![
        fix_at(1.0, x.pva.pos, Vector3::repeat(1.0), None),
        fix_at(2.0, x.pva.pos, Vector3::repeat(1.0), Some(Vector3::zeros())),
    ];
    let mut m = GnssVelocity::new([0.0; 3]);
    m.attach(&SensorData { gnss: fixes.into(), ..Default::default() }).unwrap();
    m.bind(&layout).unwrap();
    assert_eq!(m.next_time(), Some(2.0), "the fix without a velocity is skipped");
    assert!(m.prepare(2.0, 1e-3, &x));
    let lin = linearize(&m, &layout, &x);
    assert_close(lin.r[(1, 1)], 0.04, 1e-15, "the receiver's velocity std");
    assert_eq!(m.next_time(), None);
    assert_eq!(m.gate(), Gate::None);
    m.gate_probability = Some(0.999);
    assert_eq!(m.gate(), chi2_gate(DEFAULT_REACQUIRE_AFTER));
}

#[test]
fn odometer_reversing_known_speed() {
    // Heading east but moving west at 5 m/s: the vehicle reverses, the unsigned sample 5 m/s
    // is applied as −5 m/s, and the residual is zero.
    let (layout, x) = known_state(Vector3::new(0.0, -5.0, 0.0), Vector3::zeros());
    let mut m = Odometer::default();
    let speed = vec![SpeedSample { t_s: 10.0, speed_mps: 5.0 }];
    m.attach(&SensorData { speed: speed.into(), ..Default::default() }).unwrap();
    m.bind(&layout).unwrap();
    assert_eq!(m.next_time(), Some(10.0));
    assert!(m.prepare(10.0, 1e-3, &x));
    let lin = linearize(&m, &layout, &x);
    assert_close(lin.residual[0], 0.0, 1e-12, "reversing residual");
    // ∂v_x/∂δv^n = row 0 of C_n^b = (0, 1, 0).
    for (j, want) in [0.0, 1.0, 0.0].into_iter().enumerate() {
        assert_close(lin.h[(0, j)], want, 1e-12, "H_vel");
    }
    assert_close(lin.r[(0, 0)], m.std_mps * m.std_mps, 0.0, "R");
    assert_eq!(m.next_time(), None);
    assert_eq!(m.gate(), Gate::None);
    m.gate_probability = Some(0.999);
    assert_eq!(m.gate(), chi2_gate(DEFAULT_REACQUIRE_AFTER));
}

#[test]
fn odometer_truth_perturbation() {
    // East at 10 m/s, yawing 0.2 rad/s, odometer point 0.5 m right: v_x = 10 − 0.1 = 9.9; with
    // a scale-factor error of 2 % the odometer reads 1.02 × 9.9.
    let (mut layout, mut truth) = known_state(Vector3::new(0.0, 10.0, 0.0), Vector3::new(0.0, 0.0, 0.2));
    let mut m = Odometer::new([0.0, 0.5, 0.0], [0.0; 3], true);
    truth.extra = ExtraStates::add_to(&mut layout, m.extra_blocks()).unwrap();
    truth.extra.values[0][0] = 0.02;
    m.bind(&layout).unwrap();
    m.stage(1.02 * 9.9);
    let mut dx = delta(&layout);
    let o = layout.offset(layout.find("odo_scale").unwrap());
    dx[o] = 1e-4;
    check_truth_perturbation(&m, &layout, &truth, &dx, 1e-3, 1e-9).unwrap();
}

#[test]
fn nhc_known_lateral_velocity_and_truth_perturbation() {
    // East at 10 m/s with 0.3 m/s to the south (body +y): lateral residual −0.3.
    let (layout, x) = known_state(Vector3::new(-0.3, 10.0, 0.0), Vector3::zeros());
    let mut m = Nhc::new([0.0, 0.0, -1.0], [0.0; 3]);
    m.std_mps = [0.1, 0.2];
    m.bind(&layout).unwrap();
    let lin = linearize(&m, &layout, &x);
    assert_close(lin.residual[0], -0.3, 1e-12, "lateral residual");
    assert_close(lin.residual[1], 0.0, 1e-12, "vertical residual");
    check_measurement_jacobian(
        &m,
        &layout,
        &x,
        &JacobianCheck::default()
            .with_step("vel", 1e-4)
            .with_step("gyro_bias", 1e-7)
            .with_expected_sigma(&[0.1, 0.2]),
    )
    .unwrap();
    // Truth: moving straight ahead while pitching at 0.1 rad/s with the point 1 m above the
    // IMU: ω × l = (0, 0.1, 0) × (0, 0, −1) = (−0.1, 0, 0), no lateral or vertical velocity.
    let (layout, truth) = known_state(Vector3::new(0.0, 10.0, 0.0), Vector3::new(0.0, 0.1, 0.0));
    check_truth_perturbation(&m, &layout, &truth, &delta(&layout), 1e-3, 1e-9).unwrap();
    assert_eq!(m.gate(), Gate::None);
    m.gate_probability = Some(0.999);
    assert_eq!(m.gate(), chi2_gate(DEFAULT_REACQUIRE_AFTER));
}

#[test]
fn zupt_truth_perturbation_and_gate() {
    let (layout, truth) = known_state(Vector3::zeros(), Vector3::zeros());
    let mut m = Zupt::default();
    m.bind(&layout).unwrap();
    check_truth_perturbation(&m, &layout, &truth, &delta(&layout), 1e-9, 1e-12).unwrap();
    assert_eq!(m.gate(), Gate::None);
    m.gate_probability = Some(0.99);
    assert_eq!(m.gate(), Gate::ChiSquare { probability: 0.99, reacquire_after: DEFAULT_REACQUIRE_AFTER });
}

#[test]
fn zaru_truth_perturbation_and_r() {
    let (layout, truth) = known_state(Vector3::zeros(), Vector3::zeros());
    let mut m = Zaru::default();
    m.std_deg_per_s = 0.05;
    m.bind(&layout).unwrap();
    check_truth_perturbation(&m, &layout, &truth, &delta(&layout), 1e-3, 1e-15).unwrap();
    let s = 0.05f64.to_radians();
    let check = JacobianCheck::default().with_step("gyro_bias", 1e-7).with_expected_sigma(&[s, s, s]);
    check_measurement_jacobian(&m, &layout, &truth, &check).unwrap();
    // A rate of 0.01 rad/s about body z (a yaw the ZARU says is not there): residual −0.01.
    let (layout, x) = known_state(Vector3::zeros(), Vector3::new(0.0, 0.0, 0.01));
    let lin = linearize(&m, &layout, &x);
    assert_close(lin.residual[2], -0.01, 1e-12, "residual z");
    assert_eq!(m.gate(), Gate::None);
}

#[test]
fn heading_zaru_truth_perturbation() {
    let (layout, truth) = known_state(Vector3::new(0.0, 10.0, 0.0), Vector3::zeros());
    let mut m = HeadingZaru::default();
    m.bind(&layout).unwrap();
    // The mean raw z rate of 100 straight-line samples equals the navigation-frame rate.
    m.stage(truth.imu_raw.dtheta_rad.z / DT_S, 100);
    check_truth_perturbation(&m, &layout, &truth, &delta(&layout), 1e-3, 1e-15).unwrap();
    // R = σ²/N + σ_jitter².
    let lin = linearize(&m, &layout, &truth);
    let (sd, jit) = (m.std_deg_per_s.to_radians(), m.yaw_jitter_std_deg_per_s.to_radians());
    assert_close(lin.r[(0, 0)], sd * sd / 100.0 + jit * jit, 1e-20, "R");
    // A mean rate 0.01 rad/s above the truth: residual −0.01.
    m.stage(truth.imu_raw.dtheta_rad.z / DT_S + 0.01, 100);
    assert_close(linearize(&m, &layout, &truth).residual[0], -0.01, 1e-12, "residual");
}

#[test]
fn height_truth_perturbation_and_r() {
    let (layout, truth) = known_state(Vector3::zeros(), Vector3::zeros());
    let mut m = HeightConstraint::default();
    m.bind(&layout).unwrap();
    m.stage(truth.pva.pos.h_m);
    check_truth_perturbation(&m, &layout, &truth, &delta(&layout), 1e-6, 1e-9).unwrap();
    // 0.1 m down (δr_D = +0.1) lowers the height: residual +0.1.
    let mut x = truth.clone();
    let mut dx = vec![0.0; layout.dim()];
    dx[2] = 0.1;
    estimator_core::ErrorState::inject(&mut x, &layout, &dx);
    let lin = linearize(&m, &layout, &x);
    assert_close(lin.residual[0], 0.1, 1e-9, "residual");
    assert_close(lin.r[(0, 0)], m.std_m * m.std_m, 0.0, "R");
    assert_eq!(m.gate(), Gate::None);
    m.gate_probability = Some(0.99);
    assert_eq!(m.gate(), Gate::ChiSquare { probability: 0.99, reacquire_after: DEFAULT_REACQUIRE_AFTER });
}

#[test]
fn gnss_position_time_offset_with_a_rotating_vehicle() {
    // East at 10 m/s, yawing right at 0.2 rad/s, antenna at LEVER_M, time offset τ = 0.1 s,
    // the fix exactly at the antenna. ω × l = (0, 0, 0.2) × (1, 0.5, −1.5) = (−0.1, 0.2, 0),
    // C_b^n (ω × l) = (−0.2, −0.1, 0): the antenna moves at v_ant = (−0.2, 9.9, 0) and the
    // residual is v_ant τ = (−0.02, 0.99, 0) (the Earth rate in the gyro adds < 2e-5 m).
    let (mut layout, mut x) = known_state(Vector3::new(0.0, 10.0, 0.0), Vector3::new(0.0, 0.0, 0.2));
    let mut m = GnssPosition::new(LEVER_M, vec![].into()).with_calibration(false, true);
    x.extra = ExtraStates::add_to(&mut layout, m.extra_blocks()).unwrap();
    x.extra.values[0][0] = 0.1;
    m.bind(&layout).unwrap();
    let antenna = offset_ned(&x.pva.pos, &Vector3::new(-0.5, 1.0, -1.5));
    m.stage(fix_at(10.0, antenna, Vector3::repeat(1.0), None));
    let lin = linearize(&m, &layout, &x);
    // Columns: pos 0..3, att 3..6, vel 6..9, τ 9.
    for (i, (y, h_tau)) in [(-0.02, 0.2), (0.99, -9.9), (0.0, 0.0)].into_iter().enumerate() {
        assert_close(lin.residual[i], y, 1e-4, "residual v_ant τ");
        assert_close(lin.h[(i, 9)], h_tau, 1e-3, "∂y/∂τ = −v_ant");
    }
    // Before the first interval (of zero length) there is no rate: v_ant = v, and no NaN.
    x.imu_prev.dt_s = 0.0;
    x.imu_prev.dtheta_rad = Vector3::zeros();
    let lin = linearize(&m, &layout, &x);
    for (i, y) in [0.0, 1.0, 0.0].into_iter().enumerate() {
        assert_close(lin.residual[i], y, 1e-6, "residual without a rate");
    }
}

#[test]
fn gnss_calibration_block_defaults_and_residual_bounds() {
    let m: GnssPosition =
        yaml_serde::from_str("estimate_time_offset: true\nestimate_lever_arm: true").unwrap();
    let specs = m.extra_blocks();
    assert_eq!((specs[0].name.as_str(), specs[0].initial_std.as_slice()), ("gnss_time_offset", &[0.2][..]));
    assert_eq!(specs[1].initial_std, [0.5; 3]);
    assert_eq!(m.max_residual(), None);
    let m: GnssPosition = yaml_serde::from_str("max_residual_m: 5.0").unwrap();
    assert_eq!(m.max_residual(), Some(5.0));
    let v: GnssVelocity = yaml_serde::from_str("max_residual_mps: 2.5").unwrap();
    assert_eq!(v.max_residual(), Some(2.5));
    let v: GnssVelocity = yaml_serde::from_str("{}").unwrap();
    assert_eq!(v.max_residual(), None);
}

/// With gyro scale-factor errors of several percent (the random states of the Jacobian tests
/// keep them near 1e-3, where 1/(1 + s) and 1 − s cannot be told apart at their tolerance), the
/// gyro-bias and gyro-scale columns of the GNSS velocity H match the numerical derivative
/// through the compensation Δθ = (Δθ̃ − b_g dt)/(1 + s_g).
#[test]
fn gnss_velocity_jacobian_with_large_gyro_scale_factors() {
    let mut layout = StateLayout::new();
    let blocks =
        InsBlocks::add_to(&mut layout, ImuErrorBlocks { biases: true, scale_factors: true }).unwrap();
    let pos = Geodetic::from_deg(45.0, 7.0, 200.0);
    let vel_n = Vector3::new(3.0, 10.0, -0.5);
    let q_bn = euler_to_quaternion(&Vector3::new(0.1, -0.05, 90f64.to_radians()));
    let w_ib = Vector3::new(0.3, -0.2, 0.5);
    let raw = ImuIncrement { t_s: 10.0, dt_s: DT_S, dtheta_rad: w_ib * DT_S, dvel_mps: Vector3::zeros() };
    let errors = ImuErrors { gyro_scale: Vector3::new(0.1, -0.2, 0.05), ..ImuErrors::default() };
    let mut x = InsState::new(Pva { pos, vel_n, q_bn }, errors, blocks, &raw);
    x.imu_raw = raw;
    let mut m = GnssVelocity::new(LEVER_M);
    m.bind(&layout).unwrap();
    m.stage(vel_n, Vector3::repeat(0.1));
    let check = JacobianCheck::default()
        .with_step("pos", 1e-3)
        .with_step("vel", 1e-4)
        .with_step("gyro_bias", 1e-7)
        .with_step("gyro_scale", 1e-6);
    check_measurement_jacobian(&m, &layout, &x, &check).unwrap();
}

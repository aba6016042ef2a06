//! Every measurement's analytic Jacobian against central differences through the error-state
//! retraction, at random states (any latitude, attitude, velocity, lever arm, mount angles,
//! IMU errors, static flag and optional extra blocks), with the generic check of
//! `estimator_core::testing`.

use estimator_core::testing::{check_measurement_jacobian, JacobianCheck};
use estimator_core::{Measurement, StateLayout};
use ins_models::rotation::euler_to_quaternion;
use ins_models::state::{ImuErrorBlocks, ImuErrors, InsBlocks, InsState};
use ins_models::{Geodetic, GnssFix, ImuIncrement, Pva};
use measurements::{
    GnssPosition, GnssVelocity, HeadingZaru, HeightConstraint, InsMeasurement, Nhc, Odometer, Zaru, Zupt,
};
use nalgebra::Vector3;
use proptest::prelude::*;

fn v3() -> impl Strategy<Value = Vector3<f64>> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(|(a, b, c)| Vector3::new(a, b, c))
}

prop_compose! {
    fn state()(lat in -89.0..89.0f64, lon in -180.0..180.0f64, h in -100.0..3000.0f64,
               vel in v3(), rpy in v3(), w in v3(), f in v3(), bg in v3(), ba in v3(), sg in v3(), sa in v3(),
               scale_blocks in any::<bool>())
        -> (StateLayout, InsState) {
        let mut layout = StateLayout::new();
        let blocks = InsBlocks::add_to(&mut layout, ImuErrorBlocks { biases: true, scale_factors: scale_blocks }).unwrap();
        let pva = Pva {
            pos: Geodetic::from_deg(lat, lon, h),
            vel_n: vel * 40.0,
            q_bn: euler_to_quaternion(&Vector3::new(rpy.x * 3.1, rpy.y * 1.5, rpy.z * 3.1)),
        };
        let errors = ImuErrors {
            gyro_bias_radps: bg * 1e-3,
            accel_bias_mps2: ba * 0.05,
            gyro_scale: sg * 1e-3,
            accel_scale: sa * 1e-3,
        };
        let raw = ImuIncrement { t_s: 100.0, dt_s: 0.005, dtheta_rad: w * 0.005 * 0.8, dvel_mps: f * 0.005 * 10.0 };
        let mut x = InsState::new(pva, errors, blocks, &raw);
        x.imu_raw = raw;
        (layout, x)
    }
}

prop_compose! {
    /// [`state`] with a random static flag, optionally without gyro/accel biases, and with an
    /// optional `odo_scale` extra block (as an `odometer` with `estimate_scale` adds it).
    fn constraint_state()((layout, x) in state(), is_static in any::<Option<bool>>(), biases in any::<bool>(),
                          odo_scale in proptest::option::of(-0.05..0.05f64))
        -> (StateLayout, InsState, bool) {
        let (mut layout, mut x) = (layout, x);
        if !biases {
            // Rebuild the layout without the bias blocks (the biases stay in the nominal state).
            let scales = layout.find("gyro_scale").is_some();
            layout = StateLayout::new();
            x.blocks = InsBlocks::add_to(&mut layout, ImuErrorBlocks { biases: false, scale_factors: scales }).unwrap();
        }
        x.aux.is_static = is_static;
        if let Some(k) = odo_scale {
            let specs = Odometer::new([0.0; 3], [0.0; 3], true).extra_blocks();
            x.extra = ins_models::state::ExtraStates::add_to(&mut layout, specs).unwrap();
            x.extra.values[0][0] = k;
        }
        (layout, x, odo_scale.is_some())
    }
}

/// Mount angles (deg) from a unit random vector: roll, yaw in ±180°, pitch in ±89°.
fn mount_deg(v: Vector3<f64>) -> [f64; 3] {
    [v.x * 180.0, v.y * 89.0, v.z * 180.0]
}

fn horizontal_speed(x: &InsState) -> f64 {
    x.pva.vel_n.x.hypot(x.pva.vel_n.y)
}

fn check() -> JacobianCheck {
    JacobianCheck {
        steps: vec![
            ("pos".into(), 1e-3),
            ("vel".into(), 1e-4),
            ("att".into(), 1e-6),
            ("gyro_bias".into(), 1e-7),
            ("accel_bias".into(), 1e-5),
            ("gyro_scale".into(), 1e-6),
            ("accel_scale".into(), 1e-6),
        ],
        default_step: 1e-6,
        rtol: 1e-4,
        atol: 1e-6,
        ..JacobianCheck::default()
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn gnss_position_jacobian((layout, x) in state(), lever in v3()) {
        let mut m = GnssPosition::new((lever * 2.0).into(), vec![].into());
        m.bind(&layout).unwrap();
        let mut fix = GnssFix { t_s: 100.0, pos: x.pva.pos, pos_std_m: Vector3::repeat(1.0), vel_n: None, vel_std_mps: None, quality: None };
        fix.pos.h_m += 3.0;
        m.stage(fix);
        check_measurement_jacobian(&m, &layout, &x, &check()).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn gnss_position_calibration_jacobian((layout, x) in state(), lever in v3(), k in v3(),
                                          tau in -0.3..0.3f64, e in v3(), which in 1..8u8) {
        let (lever_on, offset_on, correlated_on) = (which & 1 != 0, which & 2 != 0, which & 4 != 0);
        let mut m = GnssPosition::new((lever * 2.0).into(), vec![].into()).with_calibration(lever_on, offset_on);
        if correlated_on {
            m.correlated_error = Some(measurements::gnss_position::CorrelatedError {
                horizontal_std_m: 1.5,
                vertical_std_m: 3.0,
                corr_time_s: 120.0,
            });
        }
        let (mut layout, mut x) = (layout, x);
        x.extra = ins_models::state::ExtraStates::add_to(&mut layout, m.extra_blocks()).unwrap();
        let mut values = Vec::new();
        if offset_on {
            values.push(vec![tau]);
        }
        if lever_on {
            values.push(vec![k.x * 0.5, k.y * 0.5, k.z * 0.5]);
        }
        if correlated_on {
            values.push(vec![e.x * 3.0, e.y * 3.0]);
            values.push(vec![e.z * 6.0]);
        }
        x.extra.values = values;
        m.bind(&layout).unwrap();
        let mut fix = GnssFix { t_s: 100.0, pos: x.pva.pos, pos_std_m: Vector3::repeat(1.0), vel_n: None, vel_std_mps: None, quality: None };
        fix.pos.h_m += 3.0;
        m.stage(fix);
        check_measurement_jacobian(&m, &layout, &x, &check()).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn gnss_velocity_jacobian((layout, x) in state(), lever in v3()) {
        let mut m = GnssVelocity::new((lever * 2.0).into());
        m.bind(&layout).unwrap();
        m.stage(x.pva.vel_n + Vector3::new(0.1, -0.2, 0.05), Vector3::repeat(0.1));
        check_measurement_jacobian(&m, &layout, &x, &check()).map_err(TestCaseError::fail)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn nhc_jacobian((layout, x, _) in constraint_state(), lever in v3(), mount in v3()) {
        let mut m = Nhc::new((lever * 2.0).into(), mount_deg(mount));
        m.bind(&layout).unwrap();
        let fired = m.prepare(x.t_s, 1e-3, &x);
        prop_assert_eq!(fired, x.aux.is_static != Some(true) && horizontal_speed(&x) >= 0.5);
        check_measurement_jacobian(&m, &layout, &x, &check()).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn nhc_with_mount_states_jacobian((layout, x, _) in constraint_state(), lever in v3(), mount in v3(), e in v3()) {
        let mut m = Nhc::new((lever * 2.0).into(), mount_deg(mount));
        m.estimate_mount = true;
        let (mut layout, mut x) = (layout, x);
        let first = x.extra.specs.len();
        let mut extra = std::mem::take(&mut x.extra);
        let added = ins_models::state::ExtraStates::add_to(&mut layout, m.extra_blocks()).unwrap();
        extra.specs.extend(added.specs);
        extra.ids.extend(added.ids);
        extra.values.extend(added.values);
        extra.values[first] = vec![e.y * 0.03, e.z * 0.03];
        x.extra = extra;
        m.bind(&layout).unwrap();
        check_measurement_jacobian(&m, &layout, &x, &check()).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn zupt_jacobian((layout, x, _) in constraint_state()) {
        let mut m = Zupt::default();
        m.bind(&layout).unwrap();
        prop_assert_eq!(m.prepare(x.t_s, 1e-3, &x), x.aux.is_static == Some(true));
        check_measurement_jacobian(&m, &layout, &x, &check()).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn zaru_jacobian((layout, x, _) in constraint_state()) {
        let mut m = Zaru::default();
        m.bind(&layout).unwrap();
        prop_assert_eq!(m.prepare(x.t_s, 1e-3, &x), x.aux.is_static == Some(true));
        check_measurement_jacobian(&m, &layout, &x, &check()).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn heading_zaru_jacobian((layout, x, _) in constraint_state()) {
        let mut m = HeadingZaru::default();
        m.bind(&layout).unwrap();
        // One epoch never fills the straight-line window.
        prop_assert!(!m.prepare(x.t_s, 1e-3, &x));
        check_measurement_jacobian(&m, &layout, &x, &check()).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn heading_zaru_mean_rate_jacobian((layout, x, _) in constraint_state(), rate in -0.05..0.05f64,
                                       n in 1u32..400) {
        // The residual of a run: the mean raw rate of n straight-line samples.
        let mut m = HeadingZaru::default();
        m.bind(&layout).unwrap();
        m.stage(rate, n);
        check_measurement_jacobian(&m, &layout, &x, &check()).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn height_jacobian((layout, x, _) in constraint_state(), dh in -5.0..5.0f64) {
        let mut m = HeightConstraint::default();
        m.bind(&layout).unwrap();
        m.stage(x.pva.pos.h_m + dh);
        check_measurement_jacobian(&m, &layout, &x, &check()).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn odometer_jacobian((layout, x, has_scale) in constraint_state(), lever in v3(), mount in v3(),
                         speed in -30.0..30.0f64) {
        let mut m = Odometer::new((lever * 2.0).into(), mount_deg(mount), has_scale);
        m.bind(&layout).unwrap();
        prop_assert_eq!(m.blocks().len(), 2 + usize::from(layout.find("gyro_bias").is_some())
            + usize::from(layout.find("gyro_scale").is_some()) + usize::from(has_scale));
        m.stage(speed);
        check_measurement_jacobian(&m, &layout, &x, &check()).map_err(TestCaseError::fail)?;
    }

    /// The odometer's time-offset state (`odo_time_offset`, with or without `odo_scale`), at
    /// offsets of ±0.5 s: its H reaches the accelerometer blocks through the acceleration.
    #[test]
    fn odometer_time_offset_jacobian((layout, x) in state(), has_scale in any::<bool>(), tau in -0.5..0.5f64,
                                     k in -0.05..0.05f64, lever in v3(), mount in v3(), speed in -30.0..30.0f64) {
        let (mut layout, mut x) = (layout, x);
        let mut m = Odometer::new((lever * 2.0).into(), mount_deg(mount), has_scale).with_time_offset(true);
        x.extra = ins_models::state::ExtraStates::add_to(&mut layout, m.extra_blocks()).unwrap();
        let n = x.extra.values.len();
        if has_scale {
            x.extra.values[0][0] = k;
        }
        x.extra.values[n - 1][0] = tau;
        m.bind(&layout).unwrap();
        let accel = usize::from(layout.find("accel_bias").is_some()) + usize::from(layout.find("accel_scale").is_some());
        let gyro = usize::from(layout.find("gyro_bias").is_some()) + usize::from(layout.find("gyro_scale").is_some());
        prop_assert_eq!(m.blocks().len(), 4 + gyro + accel + usize::from(has_scale));
        m.stage(speed);
        check_measurement_jacobian(&m, &layout, &x, &check()).map_err(TestCaseError::fail)?;
    }
}

/// The check is not vacuous: a GNSS position model whose attitude Jacobian has the wrong sign
/// fails with a message naming the measurement, the block and the entry.
#[test]
fn a_wrong_sign_is_caught_and_named() {
    use estimator_core::{BlockId, Linearization, MeasurementError};
    struct Wrong(GnssPosition);
    impl Measurement<InsState> for Wrong {
        fn name(&self) -> &str {
            "wrong_gnss_position"
        }
        fn dim(&self) -> usize {
            3
        }
        fn bind(&mut self, l: &StateLayout) -> Result<(), MeasurementError> {
            self.0.bind(l)
        }
        fn blocks(&self) -> &[BlockId] {
            self.0.blocks()
        }
        fn prepare(&mut self, t: f64, tol: f64, x: &InsState) -> bool {
            self.0.prepare(t, tol, x)
        }
        fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
            self.0.linearize(x, lin)?;
            for i in 0..3 {
                for j in 3..6 {
                    lin.h[(i, j)] = -lin.h[(i, j)];
                }
            }
            Ok(())
        }
    }
    let mut layout = StateLayout::new();
    let blocks = InsBlocks::add_to(&mut layout, ImuErrorBlocks::default()).unwrap();
    let pva = Pva {
        pos: Geodetic::from_deg(44.0, -76.0, 50.0),
        vel_n: Vector3::new(5.0, 1.0, 0.0),
        q_bn: euler_to_quaternion(&Vector3::new(0.1, 0.2, 1.0)),
    };
    let raw = ImuIncrement::zero(1.0, 0.01);
    let x = InsState::new(pva, ImuErrors::default(), blocks, &raw);
    let mut m = Wrong(GnssPosition::new([0.5, 0.3, -1.0], vec![].into()));
    m.bind(&layout).unwrap();
    m.0.stage(GnssFix {
        t_s: 1.0,
        pos: x.pva.pos,
        pos_std_m: Vector3::repeat(1.0),
        vel_n: None,
        vel_std_mps: None,
        quality: None,
    });
    let err = check_measurement_jacobian(&m, &layout, &x, &check()).unwrap_err();
    assert!(err.contains("wrong_gnss_position") && err.contains("block 'att'"), "{err}");
}

/// A GNSS velocity model whose `linearize` post-processes its linearisation with `edit`.
struct Edited(GnssVelocity, fn(&mut estimator_core::Linearization));

impl Measurement<InsState> for Edited {
    fn name(&self) -> &str {
        "edited_gnss_velocity"
    }
    fn dim(&self) -> usize {
        3
    }
    fn bind(&mut self, l: &StateLayout) -> Result<(), estimator_core::MeasurementError> {
        self.0.bind(l)
    }
    fn blocks(&self) -> &[estimator_core::BlockId] {
        self.0.blocks()
    }
    fn prepare(&mut self, t: f64, tol: f64, x: &InsState) -> bool {
        self.0.prepare(t, tol, x)
    }
    fn linearize(
        &self,
        x: &InsState,
        lin: &mut estimator_core::Linearization,
    ) -> Result<(), estimator_core::MeasurementError> {
        self.0.linearize(x, lin)?;
        (self.1)(lin);
        Ok(())
    }
}

fn edited_check(edit: fn(&mut estimator_core::Linearization)) -> Result<(), String> {
    let mut layout = StateLayout::new();
    let blocks = InsBlocks::add_to(&mut layout, ImuErrorBlocks::default()).unwrap();
    let pva = Pva {
        pos: Geodetic::from_deg(44.0, -76.0, 50.0),
        vel_n: Vector3::new(5.0, 1.0, 0.0),
        q_bn: euler_to_quaternion(&Vector3::new(0.1, 0.2, 1.0)),
    };
    let raw = ImuIncrement {
        t_s: 1.0,
        dt_s: 0.01,
        dtheta_rad: Vector3::new(1e-3, -2e-3, 3e-3),
        dvel_mps: Vector3::zeros(),
    };
    let mut x = InsState::new(pva, ImuErrors::default(), blocks, &raw);
    x.imu_raw = raw;
    let mut m = Edited(GnssVelocity::new([0.5, 0.3, -1.0]), edit);
    m.bind(&layout).unwrap();
    m.0.stage(x.pva.vel_n + Vector3::new(0.1, -0.2, 0.05), Vector3::repeat(0.1));
    check_measurement_jacobian(&m, &layout, &x, &check()).map(|_| ())
}

/// The unedited model passes, so the failures below are the edits'.
#[test]
fn the_edited_model_passes_unedited() {
    edited_check(|_| {}).unwrap();
}

/// A `linearize` that writes nothing (an all-zero H agrees with the numerical zero of an
/// unwritten residual) is caught.
#[test]
fn a_linearize_that_writes_nothing_is_caught() {
    let err = edited_check(|lin| {
        lin.residual.fill(0.0);
        lin.h.fill(0.0);
    })
    .unwrap_err();
    assert!(err.contains("H is zero over the declared block 'vel'"), "{err}");
}

/// A NaN residual (`|a − ν| > tol` is false for NaN) is caught.
#[test]
fn a_nan_residual_is_caught() {
    let err = edited_check(|lin| lin.residual[1] = f64::NAN).unwrap_err();
    assert!(err.contains("not finite"), "{err}");
}

/// An R that is not positive definite, or not the configured σ², is caught.
#[test]
fn a_wrong_r_is_caught() {
    let err = edited_check(|lin| lin.r[(2, 2)] = -lin.r[(2, 2)]).unwrap_err();
    assert!(err.contains("not positive definite"), "{err}");
    let err = edited_check(|lin| lin.r[(0, 1)] = 1e-3).unwrap_err();
    assert!(err.contains("not symmetric"), "{err}");
}

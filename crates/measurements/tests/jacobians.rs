//! Every GNSS measurement's analytic Jacobian against central differences through the
//! error-state retraction, at random states (any latitude, attitude, velocity, lever arm and
//! IMU errors), with the generic check of `estimator_core::testing`.

use estimator_core::testing::{check_measurement_jacobian, JacobianCheck};
use estimator_core::{Measurement, StateLayout};
use ins_models::rotation::euler_to_quaternion;
use ins_models::state::{ImuErrorBlocks, ImuErrors, InsBlocks, InsState};
use ins_models::{Geodetic, GnssFix, ImuIncrement, Pva};
use measurements::{GnssPosition, GnssVelocity};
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
    fn gnss_velocity_jacobian((layout, x) in state(), lever in v3()) {
        let mut m = GnssVelocity::new((lever * 2.0).into());
        m.bind(&layout).unwrap();
        m.stage(x.pva.vel_n + Vector3::new(0.1, -0.2, 0.05), Vector3::repeat(0.1));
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

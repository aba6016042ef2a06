//! Every registered built-in (`measurements::BUILTIN`), created from its name alone as a
//! scenario file would (`{<name>: {}}` through serde), attached to synthetic sensor data,
//! given its extra blocks and bound, then walked over a minute of epochs at random states: each
//! time it fires, its Jacobian is checked with `estimator_core::testing::check_measurement_jacobian`.
//! Every name must fire: a new built-in is covered automatically, or this test fails.

use estimator_core::testing::{check_measurement_jacobian, JacobianCheck};
use estimator_core::StateLayout;
use ins_models::rotation::euler_to_quaternion;
use ins_models::state::{ExtraStates, ImuErrorBlocks, ImuErrors, InsBlocks, InsState};
use ins_models::{Geodetic, GnssFix, ImuIncrement, Pva, SpeedSample};
use measurements::{InsMeasurement, SensorData, BUILTIN};
use nalgebra::Vector3;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use std::cell::RefCell;
use std::collections::BTreeMap;

fn v3() -> impl Strategy<Value = Vector3<f64>> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(|(a, b, c)| Vector3::new(a, b, c))
}

/// A random nominal state: anywhere, any attitude, up to 40 m/s, random IMU errors, a random
/// static flag, and (when `straight`) an almost zero angular rate so that straight-line
/// constraints can fire.
#[derive(Debug, Clone)]
struct Case {
    pva: Pva,
    errors: ImuErrors,
    w: Vector3<f64>,
    f: Vector3<f64>,
    is_static: Option<bool>,
    scales: bool,
}

prop_compose! {
    fn case()(lat in -89.0..89.0f64, lon in -180.0..180.0f64, h in -100.0..3000.0f64,
              vel in v3(), speed in 0.0..40.0f64, rpy in v3(), w in v3(), f in v3(), bg in v3(), ba in v3(),
              sg in v3(), sa in v3(), is_static in any::<Option<bool>>(), scales in any::<bool>(),
              straight in any::<bool>()) -> Case {
        let dir = if vel.norm() > 1e-6 { vel.normalize() } else { Vector3::x() };
        Case {
            pva: Pva {
                pos: Geodetic::from_deg(lat, lon, h),
                vel_n: dir * speed,
                q_bn: euler_to_quaternion(&Vector3::new(rpy.x * 3.1, rpy.y * 1.5, rpy.z * 3.1)),
            },
            errors: ImuErrors { gyro_bias_radps: bg * 1e-3, accel_bias_mps2: ba * 0.05, gyro_scale: sg * 1e-3, accel_scale: sa * 1e-3 },
            w: if straight { w * 1e-5 } else { w * 0.8 },
            f: f * 10.0,
            is_static,
            scales,
        }
    }
}

/// GNSS fixes (with velocity) at 1 Hz for the first 20 s, then a GNSS loss; speeds at 10 Hz.
fn sensor_data(c: &Case) -> SensorData {
    let gnss: Vec<GnssFix> = (0..=20)
        .map(|k| GnssFix {
            t_s: f64::from(k),
            pos: Geodetic { h_m: c.pva.pos.h_m + 1.0, ..c.pva.pos },
            pos_std_m: Vector3::repeat(0.5),
            vel_n: Some(c.pva.vel_n + Vector3::new(0.1, -0.1, 0.05)),
            vel_std_mps: Some(Vector3::repeat(0.1)),
            quality: None,
        })
        .collect();
    let speed: Vec<SpeedSample> = (0..=600)
        .map(|k| SpeedSample { t_s: f64::from(k) * 0.1, speed_mps: c.pva.vel_n.norm() + 0.05 })
        .collect();
    SensorData { gnss: gnss.into(), speed: speed.into() }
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

/// Walks one built-in over 60 s of epochs (10 Hz) at the case's state; checks the Jacobian at
/// the first few epochs where it fires. Returns the number of checks.
fn exercise(name: &str, c: &Case) -> Result<u32, String> {
    let text = format!("{name}: {{}}\n");
    let mut m: Box<dyn InsMeasurement> =
        yaml_serde::from_str(&text).map_err(|e| format!("'{name}': cannot be created from {text:?}: {e}"))?;
    m.validate().map_err(|e| format!("'{name}': default configuration invalid: {e}"))?;
    m.attach(&sensor_data(c)).map_err(|e| format!("'{name}': attach failed: {e}"))?;
    let mut layout = StateLayout::new();
    let blocks = InsBlocks::add_to(&mut layout, ImuErrorBlocks { biases: true, scale_factors: c.scales })
        .map_err(|e| e.to_string())?;
    let raw0 = ImuIncrement { t_s: 0.0, dt_s: 0.01, dtheta_rad: c.w * 0.01, dvel_mps: c.f * 0.01 };
    let mut x = InsState::new(c.pva, c.errors, blocks, &raw0);
    x.extra = ExtraStates::add_to(&mut layout, m.extra_blocks()).map_err(|e| e.to_string())?;
    for v in x.extra.values.iter_mut().flatten() {
        *v += 0.01;
    }
    x.aux.is_static = c.is_static;
    m.bind(&layout).map_err(|e| format!("'{name}': bind failed: {e}"))?;
    let mut checks = 0;
    for k in 0..=600 {
        let t = f64::from(k) * 0.1;
        x.t_s = t;
        x.imu_raw = ImuIncrement { t_s: t, ..raw0 };
        if m.prepare(t, 1e-3, &x) {
            // Default configurations (zero lever arm and mount) and shrunk states (zero rates)
            // make some declared blocks' H legitimately zero here; `jacobians.rs` checks them
            // nonzero at random lever arms.
            let mut chk = check();
            chk.zero_blocks_allowed = layout.names().iter().map(|n| n.to_string()).collect();
            check_measurement_jacobian(m.as_ref(), &layout, &x, &chk)
                .map_err(|e| format!("'{name}' at t = {t} s: {e}"))?;
            checks += 1;
            if checks >= 3 {
                break;
            }
        }
    }
    Ok(checks)
}

#[test]
fn every_builtin_jacobian_through_the_registry() {
    let fired: RefCell<BTreeMap<&str, u32>> = RefCell::new(BUILTIN.iter().map(|n| (*n, 0)).collect());
    let mut runner = TestRunner::new(Config { cases: 96, failure_persistence: None, ..Config::default() });
    runner
        .run(&case(), |c| {
            for name in BUILTIN {
                let n = exercise(name, &c).map_err(TestCaseError::fail)?;
                *fired.borrow_mut().get_mut(name).unwrap() += n;
            }
            Ok(())
        })
        .unwrap();
    let fired = fired.into_inner();
    eprintln!("Jacobian checks per built-in: {fired:?}");
    for (name, n) in &fired {
        assert!(
            *n >= 5,
            "built-in '{name}' fired only {n} times over the random states: give it data in this test"
        );
    }
}

/// A name that is not registered is refused by the registry (so the loop above would fail
/// loudly on a typo in BUILTIN).
#[test]
fn unknown_names_are_rejected() {
    assert!(yaml_serde::from_str::<Box<dyn InsMeasurement>>("no_such_measurement: {}\n").is_err());
}

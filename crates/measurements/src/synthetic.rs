//! [`SyntheticCase`]: a random nominal state of the INS filter and the IMU input at it, on which
//! the registry's synthetic data and the Jacobian checks of [`crate::testing`] run.

use crate::InsMeasurement;
use estimator_core::StateLayout;
use ins_models::rng::Rng;
use ins_models::rotation::euler_to_quaternion;
use ins_models::state::{ExtraStates, ImuErrorBlocks, ImuErrors, InsBlocks, InsState};
use ins_models::{Geodetic, ImuIncrement, Pva};
use nalgebra::Vector3;

/// A random nominal state of the INS filter and the IMU input at it.
#[derive(Debug, Clone)]
pub struct SyntheticCase {
    /// Position, velocity (up to 40 m/s) and attitude (any).
    pub pva: Pva,
    /// IMU biases and scale factors.
    pub errors: ImuErrors,
    /// Angular rate (rad/s); almost zero on "straight" cases so straight-line constraints fire.
    pub w_radps: Vector3<f64>,
    /// Specific force (m/s²).
    pub f_mps2: Vector3<f64>,
    /// The static detector's flag (`None`: no detector).
    pub is_static: Option<bool>,
    /// Whether the layout has IMU scale-factor blocks.
    pub scales: bool,
}

impl SyntheticCase {
    /// A random case: anywhere on Earth (|lat| < 89°, −100…3000 m), any attitude (|pitch| < 86°),
    /// speed uniform in 0…40 m/s in a random direction, random IMU errors, a random static flag,
    /// and on half the cases an angular rate below 1e-5 rad/s.
    pub fn random(rng: &mut Rng) -> Self {
        let mut u = |a: f64, b: f64| a + (b - a) * rng.uniform();
        let lat = u(-89.0, 89.0);
        let lon = u(-180.0, 180.0);
        let h = u(-100.0, 3000.0);
        let mut v3 = |s: f64| Vector3::new(u(-1.0, 1.0), u(-1.0, 1.0), u(-1.0, 1.0)) * s;
        let dir = v3(1.0);
        let dir = if dir.norm() > 1e-6 { dir.normalize() } else { Vector3::x() };
        let speed = 40.0 * rng.uniform();
        let rpy = Vector3::new(
            3.1 * (2.0 * rng.uniform() - 1.0),
            1.5 * (2.0 * rng.uniform() - 1.0),
            3.1 * (2.0 * rng.uniform() - 1.0),
        );
        let mut v3 = |s: f64| {
            Vector3::new(2.0 * rng.uniform() - 1.0, 2.0 * rng.uniform() - 1.0, 2.0 * rng.uniform() - 1.0) * s
        };
        let (w, f) = (v3(1.0), v3(10.0));
        let errors = ImuErrors {
            gyro_bias_radps: v3(1e-3),
            accel_bias_mps2: v3(0.05),
            gyro_scale: v3(1e-3),
            accel_scale: v3(1e-3),
        };
        let straight = rng.uniform() < 0.5;
        let is_static = match (3.0 * rng.uniform()) as u32 {
            0 => None,
            1 => Some(false),
            _ => Some(true),
        };
        Self {
            pva: Pva {
                pos: Geodetic::from_deg(lat, lon, h),
                vel_n: dir * speed,
                q_bn: euler_to_quaternion(&rpy),
            },
            errors,
            w_radps: if straight { w * 1e-5 } else { w * 0.8 },
            f_mps2: f,
            is_static,
            scales: rng.uniform() < 0.5,
        }
    }

    /// The INS layout (biases, scale factors when `scales`) with the plug-in's extra blocks, and
    /// the nominal state at t = 0 (extra block values offset by 0.01 from their initial values).
    pub fn state(&self, m: &dyn InsMeasurement) -> Result<(StateLayout, InsState), String> {
        let mut layout = StateLayout::new();
        let blocks =
            InsBlocks::add_to(&mut layout, ImuErrorBlocks { biases: true, scale_factors: self.scales })
                .map_err(|e| e.to_string())?;
        let mut x = InsState::new(self.pva, self.errors, blocks, &self.imu_at(0.0));
        x.extra = ExtraStates::add_to(&mut layout, m.extra_blocks()).map_err(|e| e.to_string())?;
        for v in x.extra.values.iter_mut().flatten() {
            *v += 0.01;
        }
        x.aux.is_static = self.is_static;
        Ok((layout, x))
    }

    /// The IMU increment of the 100 Hz input at `t_s`.
    pub fn imu_at(&self, t_s: f64) -> ImuIncrement {
        ImuIncrement { t_s, dt_s: 0.01, dtheta_rad: self.w_radps * 0.01, dvel_mps: self.f_mps2 * 0.01 }
    }
}

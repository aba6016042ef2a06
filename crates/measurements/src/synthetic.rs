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

#[cfg(test)]
mod tests {
    use super::*;
    use ins_models::rotation::quaternion_to_euler;

    /// Running minimum and maximum of one drawn quantity.
    #[derive(Debug, Clone, Copy)]
    struct Span(f64, f64);

    impl Span {
        fn new() -> Self {
            Span(f64::INFINITY, f64::NEG_INFINITY)
        }
        fn add(&mut self, x: f64) {
            self.0 = self.0.min(x);
            self.1 = self.1.max(x);
        }
        /// Inside [lo, hi] and reaching within `reach` of both ends.
        fn check(&self, what: &str, lo: f64, hi: f64, reach: f64) {
            assert!(self.0 >= lo && self.1 <= hi, "{what}: [{}, {}] outside [{lo}, {hi}]", self.0, self.1);
            assert!(
                self.0 < lo + reach && self.1 > hi - reach,
                "{what}: [{}, {}] does not cover [{lo}, {hi}]",
                self.0,
                self.1
            );
        }
    }

    /// The documented ranges, drawn over 3000 cases: each quantity stays inside its range and
    /// reaches near both ends, the speed is uniform (its mean ≈ 20 m/s), the directions (each
    /// velocity component's sign) and the flags are balanced.
    #[test]
    fn random_cases_cover_their_documented_ranges() {
        let mut rng = Rng::new(11, 0);
        let n = 3000;
        let mut s: Vec<Span> = vec![Span::new(); 16];
        let (mut speed_sum, mut straight, mut scales) = (0.0, 0, 0);
        let mut positive = [0; 3];
        let mut flags = [0; 3];
        for _ in 0..n {
            let c = SyntheticCase::random(&mut rng);
            let p = c.pva.pos;
            s[0].add(p.lat_rad.to_degrees());
            s[1].add(p.lon_rad.to_degrees());
            s[2].add(p.h_m);
            let speed = c.pva.vel_n.norm();
            s[3].add(speed);
            speed_sum += speed;
            for (k, p) in positive.iter_mut().enumerate() {
                *p += usize::from(c.pva.vel_n[k] > 0.0);
            }
            let rpy = quaternion_to_euler(&c.pva.q_bn);
            s[4].add(rpy.x);
            s[5].add(rpy.y);
            s[6].add(rpy.z);
            let w_max = c.w_radps.amax();
            if w_max < 1e-4 {
                straight += 1;
                s[7].add(w_max);
            } else {
                s[8].add(c.w_radps.x);
            }
            s[9].add(c.f_mps2.x);
            s[10].add(c.f_mps2.z);
            s[11].add(c.errors.gyro_bias_radps.y);
            s[12].add(c.errors.accel_bias_mps2.z);
            s[13].add(c.errors.gyro_scale.x);
            s[14].add(c.errors.accel_scale.y);
            s[15].add(c.errors.accel_bias_mps2.x);
            flags[match c.is_static {
                None => 0,
                Some(false) => 1,
                Some(true) => 2,
            }] += 1;
            scales += usize::from(c.scales);
        }
        s[0].check("latitude (deg)", -89.0, 89.0, 2.0);
        s[1].check("longitude (deg)", -180.0, 180.0, 2.0);
        s[2].check("height (m)", -100.0, 3000.0, 20.0);
        s[3].check("speed (m/s)", 0.0, 40.0, 0.5);
        s[4].check("roll (rad)", -3.1, 3.1, 0.05);
        s[5].check("pitch (rad)", -1.5, 1.5, 0.05);
        s[6].check("yaw (rad)", -3.1, 3.1, 0.05);
        s[7].check("straight |ω| (rad/s)", 0.0, 1e-5, 1e-6);
        s[8].check("turning ω_x (rad/s)", -0.8, 0.8, 0.02);
        s[9].check("f_x (m/s²)", -10.0, 10.0, 0.2);
        s[10].check("f_z (m/s²)", -10.0, 10.0, 0.2);
        s[11].check("gyro bias (rad/s)", -1e-3, 1e-3, 2e-5);
        s[12].check("accel bias z (m/s²)", -0.05, 0.05, 1e-3);
        s[13].check("gyro scale", -1e-3, 1e-3, 2e-5);
        s[14].check("accel scale", -1e-3, 1e-3, 2e-5);
        s[15].check("accel bias x (m/s²)", -0.05, 0.05, 1e-3);
        let frac = |k: usize| k as f64 / n as f64;
        assert!((speed_sum / n as f64 - 20.0).abs() < 1.0, "mean speed {}", speed_sum / n as f64);
        for (k, p) in positive.iter().enumerate() {
            assert!(
                (frac(*p) - 0.5).abs() < 0.05,
                "share with a positive velocity component {k}: {}",
                frac(*p)
            );
        }
        assert!((frac(straight) - 0.5).abs() < 0.05, "straight share {}", frac(straight));
        assert!((frac(scales) - 0.5).abs() < 0.05, "scale-factor share {}", frac(scales));
        for (k, f) in flags.iter().enumerate() {
            assert!((frac(*f) - 1.0 / 3.0).abs() < 0.05, "static flag {k}: share {}", frac(*f));
        }
    }

    /// `state` offsets each extra block by 0.01 from its initial value (so a Jacobian check does
    /// not sit at a plug-in's special point), and `imu_at` is the 100 Hz increment of the
    /// case's rates.
    #[test]
    fn the_state_offsets_extra_blocks_and_the_imu_increment_is_100_hz() {
        let mut rng = Rng::new(2, 0);
        let c = SyntheticCase::random(&mut rng);
        let reg = crate::registry::find("odometer").unwrap();
        let m = crate::testing::plugin_from_yaml(reg.example_yaml).unwrap();
        let specs = m.extra_blocks();
        assert!(!specs.is_empty(), "the odometer example estimates its scale factor");
        let (_, x) = c.state(m.as_ref()).unwrap();
        assert_eq!(x.aux.is_static, c.is_static);
        for (spec, v) in specs.iter().zip(&x.extra.values) {
            assert_eq!(v.len(), spec.initial.len());
            for (a, b) in v.iter().zip(&spec.initial) {
                assert!((a - b - 0.01).abs() < 1e-15, "{}: {a} from {b}", spec.name);
            }
        }
        let imu = c.imu_at(1.5);
        assert_eq!((imu.t_s, imu.dt_s), (1.5, 0.01));
        assert!((imu.dtheta_rad - c.w_radps * 0.01).norm() < 1e-18);
        assert!((imu.dvel_mps - c.f_mps2 * 0.01).norm() < 1e-15);
    }
}

//! Non-holonomic constraint (NHC): a land vehicle does not slip sideways nor leave the road, so
//! the lateral and vertical velocity of its non-holonomic point (the middle of the rear axle)
//! are zero up to a noise (SPEC §4; paper eq. 10–11; Shin 2005 §5.2; Niu et al. 2007;
//! Groves 2013 §16.3).
//!
//! # Model
//!
//! With C = Ĉ_b^n the attitude, l the lever arm from the IMU centre to the rear-axle point
//! (body FRD, m) and C_b^v the rotation from the IMU body frame to the vehicle frame
//! (forward-right-down of the car):
//!
//! > u = C_n^b v^n + ω_nb^b × l,  ω_nb^b = ω_ib^b − C_n^b ω_in^n,  v^v = C_b^v u,
//!
//! ω_ib^b the compensated gyro rate of the last interval ([`InsState::omega_ib_b`]) and
//! ω_in^n = ω_ie^n + ω_en^n. The measurement is z = [0, 0] and h(x) = [v^v_y, v^v_z], so the
//! residual is y = −[v^v_y, v^v_z].
//!
//! **Mount angles.** `mount_rpy_deg` are the ZYX Euler angles (roll, pitch, yaw) of the
//! vehicle frame *relative to the IMU body frame*, used exactly like an attitude:
//! C_v^b = euler_to_dcm(mount), hence C_b^v = euler_to_dcm(mount)ᵀ. A yaw mount of +90° means
//! the vehicle's forward axis is the IMU's +y (right) axis. Zero (the default) means the IMU
//! axes are the vehicle axes.
//!
//! # Jacobian (x_true = x̂ ⊕ δx, C_true = exp(φ×) Ĉ)
//!
//! C_n^b,true = Ĉᵀ exp(−φ×) ≈ Ĉᵀ (I − φ×), so for any n-frame vector a,
//! C_n^b,true a ≈ Ĉᵀa + Ĉᵀ(a×)φ. The compensated rate is ω = (ω̃ − b_g) ⊘ (1 + s_g) per axis,
//! so ∂ω/∂b_g = −diag(1/(1+s_g)) and ∂ω/∂s_g = −diag(ω_i/(1+s_g,i)). With ω_nb × l = −(l×) ω_nb:
//!
//! - ∂u/∂δv = Ĉᵀ + (l×) Ĉᵀ ∂ω_in/∂v      (the second term, |l|/R, is kept for exactness);
//! - ∂u/∂φ  = Ĉᵀ (v^n×) + (l×) Ĉᵀ (ω_in^n×);
//! - ∂u/∂δb_g = (l×) diag(1/(1+s_g));  ∂u/∂δs_g = (l×) diag(ω_i/(1+s_g,i));
//!
//! and H = C_b^v ∂u/∂δx, rows y and z. The paper writes δv^b = C_n^b δv^n − C_n^b (v^n×) δε;
//! its opposite sign on the attitude term comes from its attitude-error convention; with the
//! core's convention (φ on the left of C_b^n) the sign above is the one the generic numerical
//! check (`tests/jacobians.rs`) confirms. The position dependence of ω_in^n (through latitude
//! and height, of order |l| ω_ie / R ≈ 10⁻¹¹ s⁻¹) is neglected, as in Shin 2005.
//!
//! # Mount misalignment states
//!
//! With `estimate_mount: true` the plug-in adds a state block `nhc_mount` (dim 2): small
//! misalignment angles e = (e_θ, e_ψ) of the vehicle frame about its y (pitch) and z (yaw)
//! axes, a random constant with 1σ `mount_std_deg`. The vehicle velocity becomes
//! v^v = (I − \[e\]×) v^v₀ (first order in e; a 2° misalignment errs by 0.06 %), so
//! ∂v^v/∂e = (v^v₀×) restricted to the e_y, e_z columns, and every other partial is
//! premultiplied by (I − \[e\]×). An unknown pitch mount biases the vertical velocity (0.5° at
//! 10 m/s is 0.09 m/s) and an unknown yaw mount the course; estimating them lets the
//! constraint stay tight.
//!
//! # Lever-arm uncertainty
//!
//! Where the rear axle is relative to the IMU is often not measured. With a lever-arm error δl
//! (body, 1σ `lever_arm_std_m` per axis, Σ_l = diag(σ²)) the model errs by
//! δv^v = C_b^v (ω_nb^b × δl) = C_b^v (ω_nb×) δl, zero-mean and independent of the state, so it
//! enters the noise instead of the state:
//!
//! > R = diag(std_mps²) + [G Σ_l Gᵀ]_{yz},  G = C_b^v (ω_nb^b×),
//!
//! rows and columns y, z (lateral, vertical). Driving straight, R is unchanged; in a turn at
//! 20°/s a 1 m σ along the car adds 0.35 m/s to the lateral σ, so the constraint does not pull
//! the solution sideways by a lever arm it does not know. H is unchanged (the Jacobian check
//! does not see R).
//!
//! # Conditions
//!
//! Not applied while the static detector says static (`aux.is_static == Some(true)`; ZUPT
//! applies there), nor below `min_speed_mps` of horizontal speed (the heading is poorly
//! defined and the constraint uninformative), and at most once per `interval_s`.

use crate::{gate_from, validate_gate, validate_positive, validate_vec3};
use estimator_core::{BlockId, Gate, Linearization, Measurement, MeasurementError, StateLayout};
use ins_models::earth::{d_omega_in_d_vel, omega_en_n};
use ins_models::rotation::{euler_to_dcm, skew};
use ins_models::state::{names, ExtraBlockSpec, ExtraProcess, InsState};
use nalgebra::{DMatrix, Matrix3, RowVector3, Vector3};
use serde::{Deserialize, Serialize};

fn default_std() -> [f64; 2] {
    [0.1, 0.1]
}

fn default_interval() -> f64 {
    0.1
}

fn default_min_speed() -> f64 {
    0.5
}

/// Non-holonomic constraint on the lateral and vertical vehicle velocity (YAML name `nhc`).
///
/// ```
/// use measurements::Nhc;
/// let m: Nhc = yaml_serde::from_str("std_mps: [0.1, 0.05]\nlever_arm_m: [-1.2, 0.0, 0.8]").unwrap();
/// assert_eq!(m.std_mps, [0.1, 0.05]);
/// assert_eq!(m.min_speed_mps, 0.5);
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Nhc {
    /// 1σ of the lateral and vertical velocity constraint (m/s).
    #[serde(default = "default_std")]
    pub std_mps: [f64; 2],
    /// ZYX Euler angles of the vehicle frame relative to the IMU body frame (deg):
    /// C_b^v = euler_to_dcm(mount)ᵀ.
    #[serde(default)]
    pub mount_rpy_deg: [f64; 3],
    /// Lever arm from the IMU centre to the non-holonomic point (rear axle), body FRD (m).
    #[serde(default)]
    pub lever_arm_m: [f64; 3],
    /// 1σ of the lever arm's error per body axis (m); zeros (the default): exact. The
    /// constraint's covariance then grows with the turn rate (module docs, "Lever-arm
    /// uncertainty").
    #[serde(default)]
    pub lever_arm_std_m: [f64; 3],
    /// Minimum time between two updates (s).
    #[serde(default = "default_interval")]
    pub interval_s: f64,
    /// No update below this horizontal speed (m/s).
    #[serde(default = "default_min_speed")]
    pub min_speed_mps: f64,
    /// χ² gate probability; no gating when absent.
    #[serde(default)]
    pub gate_probability: Option<f64>,
    /// Estimate the pitch and yaw misalignment of the vehicle frame (state block `nhc_mount`).
    #[serde(default)]
    pub estimate_mount: bool,
    /// Initial 1σ of the estimated misalignment angles (deg).
    #[serde(default = "default_mount_std")]
    pub mount_std_deg: f64,
    #[serde(skip)]
    rt: Runtime,
}

fn default_mount_std() -> f64 {
    2.0
}

/// Name of the mount misalignment block added by `estimate_mount`.
pub const MOUNT_BLOCK: &str = "nhc_mount";

#[derive(Debug, Clone, Default)]
struct Runtime {
    blocks: Vec<BlockId>,
    gyro: GyroBlocks,
    throttle: Throttle,
    mount: Option<BlockId>,
}

impl Default for Nhc {
    fn default() -> Self {
        Self {
            std_mps: default_std(),
            mount_rpy_deg: [0.0; 3],
            lever_arm_m: [0.0; 3],
            lever_arm_std_m: [0.0; 3],
            interval_s: default_interval(),
            min_speed_mps: default_min_speed(),
            gate_probability: None,
            estimate_mount: false,
            mount_std_deg: default_mount_std(),
            rt: Runtime::default(),
        }
    }
}

impl Nhc {
    /// An NHC with the given lever arm (m) and mount angles (deg), other keys at their defaults.
    pub fn new(lever_arm_m: [f64; 3], mount_rpy_deg: [f64; 3]) -> Self {
        Self { lever_arm_m, mount_rpy_deg, ..Self::default() }
    }
}

impl Measurement<InsState> for Nhc {
    fn name(&self) -> &str {
        "nhc"
    }

    fn dim(&self) -> usize {
        2
    }

    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        let mut blocks = vec![layout.require(names::VEL)?, layout.require(names::ATT)?];
        self.rt.gyro = GyroBlocks::bind(layout, &mut blocks);
        self.rt.mount = None;
        if self.estimate_mount {
            let id = layout.require(MOUNT_BLOCK)?;
            blocks.push(id);
            self.rt.mount = Some(id);
        }
        self.rt.blocks = blocks;
        Ok(())
    }

    fn blocks(&self) -> &[BlockId] {
        &self.rt.blocks
    }

    fn gate(&self) -> Gate {
        gate_from(self.gate_probability, None)
    }

    fn prepare(&mut self, t_s: f64, tol_s: f64, x: &InsState) -> bool {
        let moving = x.aux.is_static != Some(true) && horizontal_speed(x) >= self.min_speed_mps;
        moving && self.rt.throttle.fire(t_s, self.interval_s, tol_s)
    }

    fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
        let c_bv0 = mount_dcm(&self.mount_rpy_deg);
        let l = Vector3::from(self.lever_arm_m);
        // The estimated misalignment e = (0, e_θ, e_ψ): C_b^v = (I − [e]×) C_b^v₀.
        let e = match self.rt.mount {
            Some(id) => {
                let v = x
                    .extra
                    .value(id)
                    .ok_or_else(|| MeasurementError::Data(format!("no '{MOUNT_BLOCK}' value")))?;
                Vector3::new(0.0, v[0], v[1])
            }
            None => Vector3::zeros(),
        };
        let vv = VehicleVelocity::at(x, &((Matrix3::identity() - skew(&e)) * c_bv0), &l);
        let v0 = c_bv0 * VehicleVelocity::at(x, &Matrix3::identity(), &l).v;
        let d_mount = skew(&v0);
        let mount_col = 6 + 3 * usize::from(self.rt.gyro.bias) + 3 * usize::from(self.rt.gyro.scale);
        for (row, axis) in [1usize, 2].into_iter().enumerate() {
            lin.residual[row] = -vv.v[axis];
            vv.write_row(&self.rt.gyro, axis, 1.0, &mut lin.h, row);
            if self.rt.mount.is_some() {
                lin.h[(row, mount_col)] = d_mount[(axis, 1)];
                lin.h[(row, mount_col + 1)] = d_mount[(axis, 2)];
            }
        }
        lin.set_r_diagonal(&self.std_mps);
        if self.lever_arm_std_m.iter().any(|&s| s > 0.0) {
            // R += rows y, z of G Σ_l Gᵀ, G = C_b^v (ω_nb×) (module docs).
            let g = (Matrix3::identity() - skew(&e)) * c_bv0 * skew(&vv.omega_nb_b);
            let sigma = Matrix3::from_diagonal(&Vector3::from(self.lever_arm_std_m).map(|s| s * s));
            let cov = g * sigma * g.transpose();
            for (i, a) in [1usize, 2].into_iter().enumerate() {
                for (j, b) in [1usize, 2].into_iter().enumerate() {
                    lin.r[(i, j)] += cov[(a, b)];
                }
            }
        }
        Ok(())
    }
}

crate::register_measurement! {
    name: "nhc",
    example: "nhc: { std_mps: [0.1, 0.1], lever_arm_m: [1.0, 0.0, 0.5], lever_arm_std_m: [0.5, 0.2, 0.2], estimate_mount: true }",
    impl InsMeasurement for Nhc {
        fn extra_blocks(&self) -> Vec<ExtraBlockSpec> {
            if !self.estimate_mount {
                return Vec::new();
            }
            let std = self.mount_std_deg.to_radians();
            vec![ExtraBlockSpec {
                name: MOUNT_BLOCK.to_string(),
                initial: vec![0.0, 0.0],
                initial_std: vec![std, std],
                process: ExtraProcess::RandomConstant,
            }]
        }

        fn validate(&self) -> Result<(), String> {
            for s in self.std_mps {
                validate_positive("std_mps", s)?;
            }
            validate_vec3("mount_rpy_deg", &self.mount_rpy_deg)?;
            validate_vec3("lever_arm_m", &self.lever_arm_m)?;
            for s in self.lever_arm_std_m {
                validate_non_negative("lever_arm_std_m", s)?;
            }
            validate_non_negative("interval_s", self.interval_s)?;
            validate_non_negative("min_speed_mps", self.min_speed_mps)?;
            validate_gate("gate_probability", self.gate_probability)
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Helpers shared by the constraint plug-ins of this crate (nhc, zupt, zaru, height, odometer).
// ---------------------------------------------------------------------------------------------

/// Validates a finite, non-negative key.
pub(crate) fn validate_non_negative(key: &str, v: f64) -> Result<(), String> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(format!("'{key}' must be finite and >= 0, got {v}"))
    }
}

/// Horizontal speed |(v_N, v_E)| of the nominal state (m/s).
pub(crate) fn horizontal_speed(x: &InsState) -> f64 {
    x.pva.vel_n.x.hypot(x.pva.vel_n.y)
}

/// C_b^v from the mount angles (deg): the transpose of euler_to_dcm(mount) (module docs).
pub(crate) fn mount_dcm(mount_rpy_deg: &[f64; 3]) -> Matrix3<f64> {
    let rpy = Vector3::new(mount_rpy_deg[0], mount_rpy_deg[1], mount_rpy_deg[2]).map(f64::to_radians);
    euler_to_dcm(&rpy).transpose()
}

/// Rate limiter: an update fires when none fired in the last `interval − tol` seconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Throttle {
    last_s: Option<f64>,
}

impl Throttle {
    /// True (and records `t_s`) when at least `interval_s − tol_s` passed since the last firing
    /// (or time went backwards, e.g. a replay).
    pub(crate) fn fire(&mut self, t_s: f64, interval_s: f64, tol_s: f64) -> bool {
        let ready = match self.last_s {
            Some(last) => t_s - last >= interval_s - tol_s || t_s < last,
            None => true,
        };
        if ready {
            self.last_s = Some(t_s);
        }
        ready
    }
}

/// Which gyro error blocks the layout has (their columns follow the fixed blocks, in this
/// order: gyro_bias, gyro_scale).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct GyroBlocks {
    pub(crate) bias: bool,
    pub(crate) scale: bool,
}

impl GyroBlocks {
    /// Appends the gyro error blocks present in `layout` to `blocks`.
    pub(crate) fn bind(layout: &StateLayout, blocks: &mut Vec<BlockId>) -> Self {
        let mut g = Self::default();
        if let Some(b) = layout.find(names::GYRO_BIAS) {
            blocks.push(b);
            g.bias = true;
        }
        if let Some(b) = layout.find(names::GYRO_SCALE) {
            blocks.push(b);
            g.scale = true;
        }
        g
    }

    /// Number of columns they take.
    pub(crate) fn cols(&self) -> usize {
        3 * (usize::from(self.bias) + usize::from(self.scale))
    }
}

/// ∂ω_ib^b/∂δb_g and ∂ω_ib^b/∂δs_g (diagonal) for ω = (ω̃ − b_g) ⊘ (1 + s_g): −1/(1+s_g,i)
/// and −ω_i/(1+s_g,i).
pub(crate) fn gyro_partials(x: &InsState) -> (Vector3<f64>, Vector3<f64>) {
    let one_s = Vector3::repeat(1.0) + x.imu_errors.gyro_scale;
    let d_bias = -one_s.map(|v| 1.0 / v);
    let d_scale = -x.omega_ib_b().component_div(&one_s);
    (d_bias, d_scale)
}

/// Writes a 1×3 row into `h` at (`row`, `col`).
pub(crate) fn put_row(h: &mut DMatrix<f64>, row: usize, col: usize, r: &RowVector3<f64>) {
    for j in 0..3 {
        h[(row, col + j)] = r[j];
    }
}

/// The vehicle-frame velocity of the lever-arm point and its partial derivatives (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct VehicleVelocity {
    /// v^v = C_b^v (C_n^b v^n + ω_nb^b × l) (m/s).
    pub(crate) v: Vector3<f64>,
    /// ∂v^v/∂δv^n.
    pub(crate) d_vel: Matrix3<f64>,
    /// ∂v^v/∂φ.
    pub(crate) d_att: Matrix3<f64>,
    /// ∂v^v/∂δb_g.
    pub(crate) d_bg: Matrix3<f64>,
    /// ∂v^v/∂δs_g.
    pub(crate) d_sg: Matrix3<f64>,
    /// ω_nb^b, the body's rate relative to the navigation frame (rad/s).
    pub(crate) omega_nb_b: Vector3<f64>,
}

impl VehicleVelocity {
    /// Evaluates the model at `x` with the mount DCM C_b^v and the lever arm l (body, m).
    pub(crate) fn at(x: &InsState, c_bv: &Matrix3<f64>, l: &Vector3<f64>) -> Self {
        let c_nb = x.c_bn().transpose();
        let v_n = x.pva.vel_n;
        let w_in = x.omega_ie_n() + omega_en_n(&x.pva.pos, &v_n);
        let w_nb = x.omega_ib_b() - c_nb * w_in;
        let u = c_nb * v_n + w_nb.cross(l);
        let lx = skew(l);
        let d_vel = c_nb + lx * c_nb * d_omega_in_d_vel(&x.pva.pos);
        let d_att = c_nb * skew(&v_n) + lx * c_nb * skew(&w_in);
        // ∂(ω × l)/∂ω = −(l×), and ∂ω/∂b_g, ∂ω/∂s_g are diagonal.
        let (db, ds) = gyro_partials(x);
        let d_bg = -lx * Matrix3::from_diagonal(&db);
        let d_sg = -lx * Matrix3::from_diagonal(&ds);
        Self {
            v: c_bv * u,
            d_vel: c_bv * d_vel,
            d_att: c_bv * d_att,
            d_bg: c_bv * d_bg,
            d_sg: c_bv * d_sg,
            omega_nb_b: w_nb,
        }
    }

    /// Writes `scale` × row `axis` of the partials into row `row` of `h`, columns in the order
    /// vel, att, [gyro_bias], [gyro_scale].
    pub(crate) fn write_row(
        &self,
        gyro: &GyroBlocks,
        axis: usize,
        scale: f64,
        h: &mut DMatrix<f64>,
        row: usize,
    ) {
        put_row(h, row, 0, &(self.d_vel.row(axis) * scale));
        put_row(h, row, 3, &(self.d_att.row(axis) * scale));
        let mut col = 6;
        if gyro.bias {
            put_row(h, row, col, &(self.d_bg.row(axis) * scale));
            col += 3;
        }
        if gyro.scale {
            put_row(h, row, col, &(self.d_sg.row(axis) * scale));
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::InsMeasurement;
    use ins_models::rotation::euler_to_quaternion;
    use ins_models::state::{ImuErrorBlocks, ImuErrors, InsBlocks};
    use ins_models::{Geodetic, ImuIncrement, Pva};

    pub(crate) fn level_state(
        vel_n: Vector3<f64>,
        yaw_deg: f64,
        w_b: Vector3<f64>,
    ) -> (StateLayout, InsState) {
        let mut layout = StateLayout::new();
        let blocks = InsBlocks::add_to(&mut layout, ImuErrorBlocks::default()).unwrap();
        let pva = Pva {
            pos: Geodetic::from_deg(45.0, 7.0, 200.0),
            vel_n,
            q_bn: euler_to_quaternion(&Vector3::new(0.0, 0.0, yaw_deg.to_radians())),
        };
        let raw = ImuIncrement { t_s: 10.0, dt_s: 0.01, dtheta_rad: w_b * 0.01, dvel_mps: Vector3::zeros() };
        (layout, InsState::new(pva, ImuErrors::default(), blocks, &raw))
    }

    #[test]
    fn lever_arm_uncertainty_loosens_the_constraint_in_turns_only() {
        // Heading north at 10 m/s. σ_l = (1.0, 0.3, 0.5) m. Yawing at ω_z = 0.35 rad/s:
        // ω × δl = (−ω δl_y, ω δl_x, 0), lateral variance + (ω σ_x)², vertical unchanged.
        // Rolling at ω_x = 0.2 rad/s: ω × δl = (0, −ω δl_z, ω δl_y), lateral + (ω σ_z)²,
        // vertical + (ω σ_y)². Straight and level: R is diag(std²) exactly.
        let m: Nhc = yaml_serde::from_str("std_mps: [0.1, 0.2]\nlever_arm_std_m: [1.0, 0.3, 0.5]").unwrap();
        let cases = [
            (Vector3::new(0.0, 0.0, 0.35), [0.01 + 0.35f64.powi(2), 0.04]),
            (Vector3::new(0.2, 0.0, 0.0), [0.01 + (0.2f64 * 0.5).powi(2), 0.04 + (0.2f64 * 0.3).powi(2)]),
            (Vector3::zeros(), [0.01, 0.04]),
        ];
        for (w_b, [r_y, r_z]) in cases {
            let (layout, x) = level_state(Vector3::new(10.0, 0.0, 0.0), 0.0, w_b);
            let mut m = m.clone();
            m.bind(&layout).unwrap();
            let mut lin = Linearization::new(2, 12);
            m.linearize(&x, &mut lin).unwrap();
            // ω_in (≈ 5·10⁻⁵ rad/s) is inside the tolerance.
            assert!((lin.r[(0, 0)] - r_y).abs() < 1e-4, "ω {w_b:?}: R_yy {} vs {r_y}", lin.r[(0, 0)]);
            assert!((lin.r[(1, 1)] - r_z).abs() < 1e-4, "ω {w_b:?}: R_zz {} vs {r_z}", lin.r[(1, 1)]);
            assert_eq!(lin.r[(0, 1)], lin.r[(1, 0)], "R symmetric");
        }
        // Pitching and yawing together: the rows share δl_x (y: ω_z δl_x, z: −ω_y δl_x), so
        // R_yz = −ω_y ω_z σ_x².
        let (layout, x) = level_state(Vector3::new(10.0, 0.0, 0.0), 0.0, Vector3::new(0.0, 0.3, 0.35));
        let mut mm = m.clone();
        mm.bind(&layout).unwrap();
        let mut lin = Linearization::new(2, 12);
        mm.linearize(&x, &mut lin).unwrap();
        let expected = [[0.01 + 0.35f64.powi(2), -0.3 * 0.35], [-0.3 * 0.35, 0.04 + 0.3f64.powi(2)]];
        for (i, row) in expected.iter().enumerate() {
            for (j, want) in row.iter().enumerate() {
                assert!((lin.r[(i, j)] - want).abs() < 1e-4, "R[{i}][{j}] {} vs {want}", lin.r[(i, j)]);
            }
        }
        let bad: Nhc = yaml_serde::from_str("lever_arm_std_m: [1.0, -0.1, 0.0]").unwrap();
        assert!(bad.validate().unwrap_err().contains("lever_arm_std_m"));
    }

    #[test]
    fn lever_arm_noise_goes_through_the_estimated_mount() {
        // Rolling at ω_x = 0.2 and pitching at ω_y = 0.3 rad/s, σ_l = (0, 0, 1) m:
        // ω × δl = (ω_y, −ω_x, 0) δl_z. The estimated misalignment e = (0, e_θ, e_ψ) gives
        // C_b^v = I − [e]× (no fixed mount), which maps it to lateral −(ω_x + e_ψ ω_y) δl_z and
        // vertical e_θ ω_y δl_z: the lever-arm noise uses the same C_b^v as the prediction.
        let (mut layout, mut x) = level_state(Vector3::new(10.0, 0.0, 0.0), 0.0, Vector3::new(0.2, 0.3, 0.0));
        let mut m: Nhc =
            yaml_serde::from_str("estimate_mount: true\nlever_arm_std_m: [0.0, 0.0, 1.0]").unwrap();
        let (e_theta, e_psi) = (0.05, 0.1);
        let mut extra = ins_models::state::ExtraStates::add_to(&mut layout, m.extra_blocks()).unwrap();
        extra.values[0] = vec![e_theta, e_psi];
        x.extra = extra;
        m.bind(&layout).unwrap();
        let mut lin = Linearization::new(2, 6 + m.rt.gyro.cols() + 2);
        m.linearize(&x, &mut lin).unwrap();
        let lateral = -(0.2 + e_psi * 0.3);
        let vertical = e_theta * 0.3;
        let expected = [
            [0.01 + lateral * lateral, lateral * vertical],
            [lateral * vertical, 0.01 + vertical * vertical],
        ];
        // ω_in (≈ 7·10⁻⁵ rad/s) is inside the tolerance.
        for (i, row) in expected.iter().enumerate() {
            for (j, want) in row.iter().enumerate() {
                assert!((lin.r[(i, j)] - want).abs() < 1e-4, "R[{i}][{j}] {} vs {want}", lin.r[(i, j)]);
            }
        }
    }

    #[test]
    fn residual_is_minus_lateral_and_vertical_vehicle_velocity() {
        // Heading north-east (45°), moving north at 10 m/s: body velocity (7.07, −7.07, 0.3).
        let (layout, x) = level_state(Vector3::new(10.0, 0.0, 0.3), 45.0, Vector3::zeros());
        let mut m = Nhc::default();
        m.bind(&layout).unwrap();
        let mut lin = Linearization::new(2, 12);
        m.linearize(&x, &mut lin).unwrap();
        let s = 10.0 * std::f64::consts::FRAC_1_SQRT_2;
        // ω_in adds nothing measurable at this tolerance (|l| = 0).
        assert!((lin.residual[0] - s).abs() < 1e-9, "{}", lin.residual[0]);
        assert!((lin.residual[1] + 0.3).abs() < 1e-9, "{}", lin.residual[1]);
        assert!((lin.r[(0, 0)] - 0.01).abs() < 1e-15);
    }

    #[test]
    fn lever_arm_and_mount_enter_the_prediction() {
        // Driving north along the body axis, yawing at 0.5 rad/s; rear axle 1 m behind the IMU:
        // ω × l = (0, 0, 0.5) × (−1, 0, 0) = (0, −0.5, 0): the rear axle moves left.
        let (layout, x) = level_state(Vector3::new(10.0, 0.0, 0.0), 0.0, Vector3::new(0.0, 0.0, 0.5));
        let mut m = Nhc::new([-1.0, 0.0, 0.0], [0.0; 3]);
        m.bind(&layout).unwrap();
        let mut lin = Linearization::new(2, 12);
        m.linearize(&x, &mut lin).unwrap();
        assert!((lin.residual[0] - 0.5).abs() < 1e-3, "{}", lin.residual[0]);
        // Mount yaw 90°: the vehicle forward axis is the IMU's right axis, so the IMU's forward
        // velocity (10 m/s) is lateral for the vehicle frame: v^v_y = −10.
        let mut m = Nhc::new([0.0; 3], [0.0, 0.0, 90.0]);
        m.bind(&layout).unwrap();
        m.linearize(&x, &mut lin).unwrap();
        assert!((lin.residual[0] - 10.0).abs() < 1e-6, "{}", lin.residual[0]);
    }

    #[test]
    fn skipped_when_static_slow_or_too_soon() {
        let (layout, mut x) = level_state(Vector3::new(10.0, 0.0, 0.0), 0.0, Vector3::zeros());
        let mut m = Nhc::default();
        m.bind(&layout).unwrap();
        assert!(m.prepare(10.0, 1e-3, &x));
        assert!(!m.prepare(10.05, 1e-3, &x), "interval");
        assert!(m.prepare(10.1, 1e-3, &x));
        x.aux.is_static = Some(true);
        assert!(!m.prepare(10.3, 1e-3, &x), "static");
        x.aux.is_static = Some(false);
        x.pva.vel_n = Vector3::new(0.3, 0.2, 0.0);
        assert!(!m.prepare(10.4, 1e-3, &x), "slow");
        x.pva.vel_n = Vector3::new(0.3, 0.5, 0.0);
        assert!(m.prepare(10.5, 1e-3, &x));
    }

    #[test]
    fn throttle_fires_again_when_time_goes_back_but_not_twice_at_one_epoch() {
        let mut t = Throttle::default();
        assert!(t.fire(1.0, 0.1, 1e-3));
        assert!(!t.fire(1.0, 0.1, 1e-3), "the same epoch again");
        assert!(t.fire(0.5, 0.1, 1e-3), "a replay from an earlier time");
        assert!(!t.fire(0.55, 0.1, 1e-3), "rate limited from the replayed time on");
    }

    #[test]
    fn default_mount_block_and_non_negative_keys() {
        let m: Nhc = yaml_serde::from_str("estimate_mount: true").unwrap();
        let spec = &m.extra_blocks()[0];
        let s = 2f64.to_radians();
        assert_eq!((spec.name.as_str(), spec.initial_std.as_slice()), (MOUNT_BLOCK, &[s, s][..]));
        assert_eq!(spec.process, ExtraProcess::RandomConstant);
        assert!(Nhc::default().extra_blocks().is_empty());
        assert!(validate_non_negative("k", 0.0).is_ok());
        for bad in [-1e-9, f64::INFINITY, f64::NAN] {
            assert!(validate_non_negative("k", bad).unwrap_err().contains("'k'"), "{bad}");
        }
    }

    #[test]
    fn yaml_keys_are_checked() {
        assert!(yaml_serde::from_str::<Nhc>("std_m: [0.1, 0.1]").is_err());
        let bad: Nhc = yaml_serde::from_str("std_mps: [0.1, 0.0]").unwrap();
        assert!(bad.validate().unwrap_err().contains("std_mps"));
        let bad: Nhc = yaml_serde::from_str("interval_s: -1.0").unwrap();
        assert!(bad.validate().unwrap_err().contains("interval_s"));
    }
}

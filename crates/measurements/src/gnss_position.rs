//! GNSS position measurement with the antenna lever arm (SPEC §4, paper eq. 8).
//!
//! r_antenna = r_imu + D_R⁻¹ C_b^n l^b; the residual in N, E, D metres, with D_R taken at the
//! IMU position as in KF-GINS, is y = D_R (r_gnss − r̂_imu) − C_b^n l^b, and with x_true = x̂ ⊕ δx (C_true = exp(φ×) Ĉ):
//! h(x̂ ⊕ δx) ≈ h(x̂) + δr − (Ĉ l^b)× φ, so H = [I₃ (pos), −(C_b^n l^b)× (att)].
//! R = diag(σ_N², σ_E², σ_D²) from the receiver's std (floored by the reader), scaled by
//! `std_scale`, or fixed by `std_m`.
//!
//! # Calibration states (optional)
//!
//! - `estimate_lever_arm: true` adds the block `gnss_lever_arm` (dim 3, random constant,
//!   1σ `lever_arm_std_m`): a correction k to the configured lever arm, l = l₀ + k. With
//!   k_true = k̂ + δk, h gains Ĉ δk, so H_k = C_b^n. It is observable only through changes of
//!   the attitude (turns for the horizontal components, pitch/roll changes for the others):
//!   on a straight drive its σ stays near the initial one, as it should.
//! - `estimate_time_offset: true` adds the block `gnss_time_offset` (dim 1, random constant,
//!   1σ `time_offset_std_s`): the fix tagged t was taken at t − τ (τ > 0: the tags are late;
//!   the simulator's `gnss.latency_s` is this τ). To first order
//!   r_ant(t − τ) = r_ant(t) − v_ant τ with the antenna velocity
//!   v_ant = v^n + C_b^n (ω_ib^b × l) (the Earth and transport rates, ≈ 10⁻⁴ rad/s, neglected:
//!   below 10⁻⁵ m for τ = 0.15 s, l = 1 m). Writing a = ω × l:
//!   h = D_R r + Ĉ l − τ̂ (v̂ + Ĉ a), y = D_R(r_gnss − r̂) − Ĉ l + τ̂ (v̂ + Ĉ a), and with
//!   C_true a ≈ Ĉ a − (Ĉ a)× φ:
//!   H_φ = −(Ĉ l)× + τ̂ (Ĉ a)×, H_v = −τ̂ I₃, H_τ = −(v̂ + Ĉ a), and with the lever-arm block
//!   H_k = Ĉ − τ̂ Ĉ (ω×). ω is the last compensated increment's rate (`InsState::imu_prev`),
//!   held fixed through the update (its dependence on the gyro-bias estimate, a term
//!   τ̂ |l| δb_g ≈ 10⁻⁷ m, is neglected). The offset's information is the change of the
//!   speed: at rest it is unobservable (H_τ = 0), and at a constant velocity τ v is a
//!   constant position bias; it separates from one only when the velocity changes.
//! - `correlated_error: { horizontal_std_m, vertical_std_m, corr_time_s }` adds the blocks
//!   `gnss_pos_error_ne` (dim 2) and `gnss_pos_error_d` (dim 1): the slowly varying part e of
//!   the fix's error (multipath, atmosphere, orbit and clock of code-based GNSS), a first-order
//!   Gauss–Markov process per N, E, D component, ė = −e/τ + w, of steady-state σ
//!   (`horizontal_std_m` for N and E, `vertical_std_m` for D) and correlation time τ
//!   (Farrell, *Aided Navigation* 2008, §8.2; Groves, *Principles of GNSS, Inertial, and
//!   Multisensor Integrated Navigation Systems* 2013, §14.2.7). The fix is
//!   r_gnss = r_antenna + e + white noise, so h gains + ê and H_e = I₃ (the block is additive),
//!   and R keeps only the white part. Without it, the filter takes the error of consecutive
//!   fixes as independent: it follows the slow error, its innovations are small (NIS below its
//!   dof) and its σ too small for the error it has (the share inside 3σ falls). The block starts
//!   at 0 with its steady-state σ; the position and e separate only through the inertial and
//!   the other aiding measurements, as they should (e's σ stays near its steady state when
//!   nothing else observes the position).

use crate::{gate_from, validate_gate, validate_positive, validate_vec3, SensorData, Series, SeriesCursor};
use estimator_core::{BlockId, Gate, Linearization, Measurement, MeasurementError, StateLayout};
use ins_models::earth::ned_difference;
use ins_models::rotation::skew;
use ins_models::state::{names, ExtraBlockSpec, ExtraProcess, InsState};
use ins_models::GnssFix;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

fn default_scale() -> f64 {
    1.0
}

fn default_lever_std() -> f64 {
    0.5
}

fn default_offset_std() -> f64 {
    0.2
}

/// Name of the antenna lever-arm correction block (`estimate_lever_arm`).
pub const LEVER_ARM_BLOCK: &str = "gnss_lever_arm";

/// Name of the GNSS time-offset block (`estimate_time_offset`).
pub const TIME_OFFSET_BLOCK: &str = "gnss_time_offset";

/// Name of the horizontal (N, E) block of the fixes' time-correlated error (`correlated_error`).
pub const CORRELATED_NE_BLOCK: &str = "gnss_pos_error_ne";

/// Name of the vertical (D) block of the fixes' time-correlated error (`correlated_error`).
pub const CORRELATED_D_BLOCK: &str = "gnss_pos_error_d";

/// The time-correlated part of the fixes' error, a first-order Gauss–Markov process per
/// N, E, D component (module docs).
///
/// ```
/// use measurements::gnss_position::CorrelatedError;
/// let c: CorrelatedError =
///     yaml_serde::from_str("{ horizontal_std_m: 1.5, vertical_std_m: 3.0, corr_time_s: 300 }").unwrap();
/// assert_eq!((c.horizontal_std_m, c.vertical_std_m, c.corr_time_s), (1.5, 3.0, 300.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CorrelatedError {
    /// Steady-state 1σ of the north and east components (m).
    pub horizontal_std_m: f64,
    /// Steady-state 1σ of the down component (m).
    pub vertical_std_m: f64,
    /// Correlation time τ (s).
    pub corr_time_s: f64,
}

impl CorrelatedError {
    /// The two blocks, starting at 0 with their steady-state σ.
    fn block_specs(&self) -> [ExtraBlockSpec; 2] {
        let gm = |std: f64| ExtraProcess::GaussMarkov { std, corr_time_s: self.corr_time_s };
        [
            ExtraBlockSpec {
                name: CORRELATED_NE_BLOCK.to_string(),
                initial: vec![0.0; 2],
                initial_std: vec![self.horizontal_std_m; 2],
                process: gm(self.horizontal_std_m),
            },
            ExtraBlockSpec {
                name: CORRELATED_D_BLOCK.to_string(),
                initial: vec![0.0],
                initial_std: vec![self.vertical_std_m],
                process: gm(self.vertical_std_m),
            },
        ]
    }

    fn validate(&self) -> Result<(), String> {
        validate_positive("correlated_error.horizontal_std_m", self.horizontal_std_m)?;
        validate_positive("correlated_error.vertical_std_m", self.vertical_std_m)?;
        validate_positive("correlated_error.corr_time_s", self.corr_time_s)
    }
}

/// GNSS antenna position update.
///
/// ```
/// use measurements::GnssPosition;
/// let m: GnssPosition = yaml_serde::from_str("lever_arm_m: [0.1, 0.0, -1.2]\ngate_probability: 0.9999").unwrap();
/// assert_eq!(m.lever_arm_m, [0.1, 0.0, -1.2]);
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssPosition {
    /// Antenna position in the body frame, forward-right-down (m).
    #[serde(default)]
    pub lever_arm_m: [f64; 3],
    /// Factor applied to the receiver's standard deviations.
    #[serde(default = "default_scale")]
    pub std_scale: f64,
    /// Fixed N, E, D standard deviations (m) replacing the receiver's.
    #[serde(default)]
    pub std_m: Option<[f64; 3]>,
    /// χ² gate probability (e.g. 0.9999); no gating when absent.
    #[serde(default)]
    pub gate_probability: Option<f64>,
    /// Re-acquire after this many consecutive gate rejections that agree among themselves
    /// but not with the filter (the filter is then taken to be wrong: the covariance of what
    /// the fixes observe is inflated and the update applied); default
    /// [`crate::DEFAULT_REACQUIRE_AFTER`], 0 = never.
    #[serde(default)]
    pub gate_reacquire_after: Option<u32>,
    /// Estimate a correction to `lever_arm_m` in the block `gnss_lever_arm`.
    #[serde(default)]
    pub estimate_lever_arm: bool,
    /// Initial 1σ of that correction, per axis (m).
    #[serde(default = "default_lever_std")]
    pub lever_arm_std_m: f64,
    /// Estimate the offset of the GNSS time tags in the block `gnss_time_offset`.
    #[serde(default)]
    pub estimate_time_offset: bool,
    /// Initial 1σ of the time offset (s).
    #[serde(default = "default_offset_std")]
    pub time_offset_std_s: f64,
    /// Absolute bound on each N, E, D residual (m): a fix farther from the prediction is
    /// rejected whatever the χ² gate says (with a large covariance the gate lets a 25 m
    /// spike through); no bound when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_residual_m: Option<f64>,
    /// Model the time-correlated part of the fixes' error in the blocks `gnss_pos_error_ne`
    /// and `gnss_pos_error_d` (module docs); none when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub correlated_error: Option<CorrelatedError>,
    #[serde(skip)]
    rt: Runtime,
}

#[derive(Debug, Clone, Default)]
struct Runtime {
    cursor: SeriesCursor<GnssFix>,
    staged: Option<GnssFix>,
    blocks: Vec<BlockId>,
    lever: Option<BlockId>,
    offset: Option<BlockId>,
    /// The `gnss_pos_error_ne` and `gnss_pos_error_d` handles.
    correlated: Option<[BlockId; 2]>,
}

impl GnssPosition {
    /// How R's σ follows from a fix's std: `std_m` when given, else the file's × `std_scale`.
    pub fn fix_std(&self) -> crate::FixStd {
        self.std_m.map_or(crate::FixStd::Scaled(self.std_scale), crate::FixStd::Fixed)
    }

    /// A GNSS position measurement over `fixes` with the given lever arm and no gating.
    pub fn new(lever_arm_m: [f64; 3], fixes: Series<GnssFix>) -> Self {
        let mut m = Self {
            lever_arm_m,
            std_scale: 1.0,
            std_m: None,
            gate_probability: None,
            gate_reacquire_after: None,
            estimate_lever_arm: false,
            lever_arm_std_m: default_lever_std(),
            estimate_time_offset: false,
            time_offset_std_s: default_offset_std(),
            max_residual_m: None,
            correlated_error: None,
            rt: Runtime::default(),
        };
        m.rt.cursor = SeriesCursor::open(&fixes);
        m
    }

    /// The same with the lever-arm and time-offset states switched on or off.
    pub fn with_calibration(mut self, lever_arm: bool, time_offset: bool) -> Self {
        self.estimate_lever_arm = lever_arm;
        self.estimate_time_offset = time_offset;
        self
    }

    /// The nominal value of an extra block of `x`.
    fn extra<'a>(x: &'a InsState, id: BlockId, name: &str) -> Result<&'a [f64], MeasurementError> {
        x.extra.value(id).ok_or_else(|| MeasurementError::Data(format!("the state has no '{name}' value")))
    }

    /// Stages one fix directly (for tests and interactive use).
    pub fn stage(&mut self, fix: GnssFix) {
        self.rt.staged = Some(fix);
    }

    fn lever(&self) -> Vector3<f64> {
        Vector3::from(self.lever_arm_m)
    }
}

impl Measurement<InsState> for GnssPosition {
    fn name(&self) -> &str {
        "gnss_position"
    }

    fn dim(&self) -> usize {
        3
    }

    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        // Columns of H: pos, att, [vel, τ] with the offset, [k] with the lever arm.
        let mut blocks = vec![layout.require(names::POS)?, layout.require(names::ATT)?];
        let require = |name: &str, dim: usize| {
            let id = layout.require(name)?;
            if layout.block(id).dim != dim {
                return Err(MeasurementError::Config(format!("block '{name}' must have dimension {dim}")));
            }
            Ok(id)
        };
        self.rt.offset = None;
        self.rt.lever = None;
        if self.estimate_time_offset {
            blocks.push(layout.require(names::VEL)?);
            let id = require(TIME_OFFSET_BLOCK, 1)?;
            blocks.push(id);
            self.rt.offset = Some(id);
        }
        if self.estimate_lever_arm {
            let id = require(LEVER_ARM_BLOCK, 3)?;
            blocks.push(id);
            self.rt.lever = Some(id);
        }
        self.rt.correlated = None;
        if self.correlated_error.is_some() {
            let ids = [require(CORRELATED_NE_BLOCK, 2)?, require(CORRELATED_D_BLOCK, 1)?];
            blocks.extend(ids);
            self.rt.correlated = Some(ids);
        }
        self.rt.blocks = blocks;
        Ok(())
    }

    fn blocks(&self) -> &[BlockId] {
        &self.rt.blocks
    }

    fn gate(&self) -> Gate {
        gate_from(self.gate_probability, self.gate_reacquire_after)
    }

    fn max_residual(&self) -> Option<f64> {
        self.max_residual_m
    }

    fn next_time(&self) -> Option<f64> {
        self.rt.cursor.next_time()
    }

    fn prepare(&mut self, t_s: f64, tol_s: f64, _x: &InsState) -> bool {
        let rt = &mut self.rt;
        rt.staged = rt.cursor.take(t_s, tol_s);
        // A read error is reported by `linearize`.
        rt.staged.is_some() || rt.cursor.error().is_some()
    }

    fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
        self.rt.cursor.check()?;
        let fix = self.rt.staged.ok_or_else(|| MeasurementError::Data("no GNSS fix staged".into()))?;
        let mut lever_b = self.lever();
        if let Some(id) = self.rt.lever {
            let k = Self::extra(x, id, LEVER_ARM_BLOCK)?;
            lever_b += Vector3::new(k[0], k[1], k[2]);
        }
        let c_bn = x.c_bn();
        let lever_n = c_bn * lever_b;
        let mut y = ned_difference(&x.pva.pos, &fix.pos) - lever_n;
        let mut h_att = -skew(&lever_n);
        let mut h_lever = c_bn;
        let mut col = 6;
        if let Some(id) = self.rt.offset {
            let tau = Self::extra(x, id, TIME_OFFSET_BLOCK)?[0];
            // The rate of the last interval (none before the first, of zero length).
            let prev = &x.imu_prev;
            let omega_b = if prev.dt_s > 0.0 { prev.omega_radps() } else { Vector3::zeros() };
            let rot_n = c_bn * omega_b.cross(&lever_b);
            let v_ant = x.pva.vel_n + rot_n;
            y += v_ant * tau;
            h_att += skew(&rot_n) * tau;
            h_lever -= c_bn * skew(&omega_b) * tau;
            for i in 0..3 {
                for j in 0..3 {
                    lin.h[(i, col + j)] = if i == j { -tau } else { 0.0 };
                }
                lin.h[(i, col + 3)] = -v_ant[i];
            }
            col += 4;
        }
        for i in 0..3 {
            for j in 0..3 {
                lin.h[(i, j)] = if i == j { 1.0 } else { 0.0 };
                lin.h[(i, 3 + j)] = h_att[(i, j)];
            }
        }
        if self.rt.lever.is_some() {
            for i in 0..3 {
                for j in 0..3 {
                    lin.h[(i, col + j)] = h_lever[(i, j)];
                }
            }
            col += 3;
        }
        if let Some([ne, d]) = self.rt.correlated {
            // h gains + ê (N, E, D), H_e = I₃.
            let e_ne = Self::extra(x, ne, CORRELATED_NE_BLOCK)?;
            let e_d = Self::extra(x, d, CORRELATED_D_BLOCK)?;
            y -= Vector3::new(e_ne[0], e_ne[1], e_d[0]);
            for i in 0..3 {
                for j in 0..3 {
                    lin.h[(i, col + j)] = if i == j { 1.0 } else { 0.0 };
                }
            }
        }
        for i in 0..3 {
            lin.residual[i] = y[i];
        }
        lin.set_r_diagonal(&self.fix_std().apply(fix.pos_std_m));
        Ok(())
    }
}

crate::register_measurement! {
    name: "gnss_position",
    example: "gnss_position: { lever_arm_m: [0.1, -0.2, -0.8], estimate_lever_arm: true, gate_probability: 0.9999, correlated_error: { horizontal_std_m: 1.5, vertical_std_m: 3.0, corr_time_s: 300 } }",
    impl InsMeasurement for GnssPosition {
    fn validate(&self) -> Result<(), String> {
        validate_vec3("lever_arm_m", &self.lever_arm_m)?;
        validate_positive("std_scale", self.std_scale)?;
        validate_positive("lever_arm_std_m", self.lever_arm_std_m)?;
        validate_positive("time_offset_std_s", self.time_offset_std_s)?;
        if let Some(s) = self.std_m {
            for v in s {
                validate_positive("std_m", v)?;
            }
        }
        validate_gate("gate_probability", self.gate_probability)?;
        if let Some(c) = &self.correlated_error {
            c.validate()?;
        }
        crate::validate_bound("max_residual_m", self.max_residual_m)
    }

    fn gnss_lever_arm_m(&self) -> Option<[f64; 3]> {
        Some(self.lever_arm_m)
    }

    fn gnss_fix_std(&self) -> Option<crate::FixStd> {
        Some(self.fix_std())
    }

    fn extra_blocks(&self) -> Vec<ExtraBlockSpec> {
        let mut specs = Vec::new();
        if self.estimate_time_offset {
            specs.push(ExtraBlockSpec {
                name: TIME_OFFSET_BLOCK.to_string(),
                initial: vec![0.0],
                initial_std: vec![self.time_offset_std_s],
                process: ExtraProcess::RandomConstant,
            });
        }
        if self.estimate_lever_arm {
            specs.push(ExtraBlockSpec {
                name: LEVER_ARM_BLOCK.to_string(),
                initial: vec![0.0; 3],
                initial_std: vec![self.lever_arm_std_m; 3],
                process: ExtraProcess::RandomConstant,
            });
        }
        if let Some(c) = &self.correlated_error {
            specs.extend(c.block_specs());
        }
        specs
    }

    fn attach(&mut self, data: &SensorData) -> Result<(), MeasurementError> {
        if data.gnss.is_empty() {
            return Err(MeasurementError::Config(
                "gnss_position needs a 'gnss' data source with at least one fix".into(),
            ));
        }
        self.rt.cursor = SeriesCursor::open(&data.gnss);
        self.rt.cursor.check()
    }
    }
}

//! The nominal INS state and its error-state blocks.
//!
//! Error-state convention (owned by `estimator_core::state`, x_true = x̂ ⊕ δx), block by block:
//!
//! | block | dim | ⊕ |
//! |---|---|---|
//! | `pos` | 3 | δr^n in N, E, D metres: r ← r + D_R⁻¹ δr |
//! | `vel` | 3 | v^n ← v^n + δv^n |
//! | `att` | 3 | φ (n-frame): C_b^n ← exp(φ×) C_b^n, i.e. q_b^n ← q(φ) ⊗ q_b^n |
//! | `gyro_bias` | 3 | b_g ← b_g + δb_g (rad/s) |
//! | `accel_bias` | 3 | b_a ← b_a + δb_a (m/s²) |
//! | `gyro_scale` | 3 | s_g ← s_g + δs_g |
//! | `accel_scale` | 3 | s_a ← s_a + δs_a |
//!
//! Blocks added at run time ([`ErrorState::add_block`]): additive plug-in blocks and clones of
//! additive blocks in [`InsState::extra`]; stochastic clones of the pose in
//! [`InsState::clones`], which keep the retraction of the block they copy: a clone of `pos` a
//! geodetic position with the NED retraction r ← r + D_R⁻¹ δr, a clone of `att` a quaternion
//! with q ← q(φ) ⊗ q (and the same inverse retractions in [`ErrorState::difference`]).
//!
//! The IMU error blocks are optional (15 states without the scale factors, 9 with no IMU error
//! block at all). The sensor model is ω̃ = (1 + s_g) ω + b_g (per axis), so the compensation is
//! ω = (ω̃ − b_g)/(1 + s_g), the same for the accelerometers (SPEC §2 step 1).

use crate::rotation::{quaternion_to_rotvec, rotvec_to_quaternion};
use crate::types::{Geodetic, ImuIncrement, Pva};
use estimator_core::{BlockId, BlockValue, ErrorState, LayoutError, StateLayout};
use nalgebra::{UnitQuaternion, Vector3};

/// Which optional IMU error blocks the filter estimates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImuErrorBlocks {
    /// Estimate gyro and accelerometer biases.
    pub biases: bool,
    /// Estimate gyro and accelerometer scale factors.
    pub scale_factors: bool,
}

impl Default for ImuErrorBlocks {
    fn default() -> Self {
        Self { biases: true, scale_factors: true }
    }
}

/// Handles of the INS blocks in the layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InsBlocks {
    /// Position error δr^n (m, NED).
    pub pos: BlockId,
    /// Velocity error δv^n (m/s).
    pub vel: BlockId,
    /// Attitude error φ (rad, n-frame).
    pub att: BlockId,
    /// Gyro bias error (rad/s).
    pub gyro_bias: Option<BlockId>,
    /// Accelerometer bias error (m/s²).
    pub accel_bias: Option<BlockId>,
    /// Gyro scale-factor error (-).
    pub gyro_scale: Option<BlockId>,
    /// Accelerometer scale-factor error (-).
    pub accel_scale: Option<BlockId>,
}

/// Block names used in layouts, outputs and scenario files.
pub mod names {
    /// Position error.
    pub const POS: &str = "pos";
    /// Velocity error.
    pub const VEL: &str = "vel";
    /// Attitude error.
    pub const ATT: &str = "att";
    /// Gyro bias.
    pub const GYRO_BIAS: &str = "gyro_bias";
    /// Accelerometer bias.
    pub const ACCEL_BIAS: &str = "accel_bias";
    /// Gyro scale factor.
    pub const GYRO_SCALE: &str = "gyro_scale";
    /// Accelerometer scale factor.
    pub const ACCEL_SCALE: &str = "accel_scale";
}

impl InsBlocks {
    /// Adds the INS blocks to `layout` in the KF-GINS order (pos, vel, att, b_g, b_a, s_g, s_a).
    ///
    /// ```
    /// use ins_models::state::{ImuErrorBlocks, InsBlocks};
    /// let mut layout = estimator_core::StateLayout::new();
    /// InsBlocks::add_to(&mut layout, ImuErrorBlocks { biases: true, scale_factors: false }).unwrap();
    /// assert_eq!(layout.dim(), 15);
    /// ```
    pub fn add_to(layout: &mut StateLayout, opts: ImuErrorBlocks) -> Result<Self, LayoutError> {
        let pos = layout.add(names::POS, 3)?;
        let vel = layout.add(names::VEL, 3)?;
        let att = layout.add(names::ATT, 3)?;
        let (gyro_bias, accel_bias) = if opts.biases {
            (Some(layout.add(names::GYRO_BIAS, 3)?), Some(layout.add(names::ACCEL_BIAS, 3)?))
        } else {
            (None, None)
        };
        let (gyro_scale, accel_scale) = if opts.scale_factors {
            (Some(layout.add(names::GYRO_SCALE, 3)?), Some(layout.add(names::ACCEL_SCALE, 3)?))
        } else {
            (None, None)
        };
        Ok(Self { pos, vel, att, gyro_bias, accel_bias, gyro_scale, accel_scale })
    }

    /// Finds the INS blocks in an existing layout by name.
    pub fn find(layout: &StateLayout) -> Result<Self, LayoutError> {
        Ok(Self {
            pos: layout.require(names::POS)?,
            vel: layout.require(names::VEL)?,
            att: layout.require(names::ATT)?,
            gyro_bias: layout.find(names::GYRO_BIAS),
            accel_bias: layout.find(names::ACCEL_BIAS),
            gyro_scale: layout.find(names::GYRO_SCALE),
            accel_scale: layout.find(names::ACCEL_SCALE),
        })
    }
}

/// Estimated IMU errors (SI units), per sensor axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuErrors {
    /// Gyro bias b_g (rad/s).
    pub gyro_bias_radps: Vector3<f64>,
    /// Accelerometer bias b_a (m/s²).
    pub accel_bias_mps2: Vector3<f64>,
    /// Gyro scale-factor error s_g (-).
    pub gyro_scale: Vector3<f64>,
    /// Accelerometer scale-factor error s_a (-).
    pub accel_scale: Vector3<f64>,
}

impl ImuErrors {
    /// Compensates a raw increment: Δθ = (Δθ̃ − b_g dt)/(1 + s_g), Δv = (Δṽ − b_a dt)/(1 + s_a)
    /// per axis (paper eq. 14–15 without the non-orthogonality).
    #[inline]
    pub fn compensate(&self, raw: &ImuIncrement) -> ImuIncrement {
        let dt = raw.dt_s;
        ImuIncrement {
            t_s: raw.t_s,
            dt_s: dt,
            dtheta_rad: (raw.dtheta_rad - self.gyro_bias_radps * dt)
                .component_div(&(Vector3::repeat(1.0) + self.gyro_scale)),
            dvel_mps: (raw.dvel_mps - self.accel_bias_mps2 * dt)
                .component_div(&(Vector3::repeat(1.0) + self.accel_scale)),
        }
    }
}

/// How an extra (plug-in owned) state block evolves between epochs: the core's
/// [`estimator_core::BlockProcess`] (random constant, random walk, Gauss–Markov), the one copy
/// of those transitions for the INS process model and for blocks added at run time.
pub use estimator_core::BlockProcess as ExtraProcess;

/// A state block that a measurement plug-in adds to the filter (an odometer scale factor, a
/// lever arm, a mount angle, a time offset …). Its retraction is additive (x ← x + δx) and its
/// dynamics are given by [`ExtraProcess`]; the INS process model propagates it.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtraBlockSpec {
    /// Unique block name (e.g. `odo_scale`).
    pub name: String,
    /// Initial nominal value, one per component.
    pub initial: Vec<f64>,
    /// Initial 1σ, one per component (> 0).
    pub initial_std: Vec<f64>,
    /// Dynamics.
    pub process: ExtraProcess,
}

/// The nominal values of the extra blocks, with their handles.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ExtraStates {
    /// Specifications, in layout order.
    pub specs: Vec<ExtraBlockSpec>,
    /// Layout handles, parallel to `specs`.
    pub ids: Vec<BlockId>,
    /// Nominal values, parallel to `specs`.
    pub values: Vec<Vec<f64>>,
}

impl ExtraStates {
    /// Adds the blocks of `specs` to `layout` (after the INS blocks) with their initial values.
    pub fn add_to(layout: &mut StateLayout, specs: Vec<ExtraBlockSpec>) -> Result<Self, LayoutError> {
        let mut ids = Vec::with_capacity(specs.len());
        for s in &specs {
            ids.push(layout.add(&s.name, s.initial.len())?);
        }
        let values = specs.iter().map(|s| s.initial.clone()).collect();
        Ok(Self { specs, ids, values })
    }

    /// The nominal value of an extra block.
    pub fn value(&self, id: BlockId) -> Option<&[f64]> {
        self.ids.iter().position(|b| *b == id).map(|i| self.values[i].as_slice())
    }
}

/// A stochastic clone of a pose block: its handle, its name and its nominal value.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseClone<V> {
    /// Layout handle.
    pub id: BlockId,
    /// Block name (for the finiteness check's error).
    pub name: String,
    /// Nominal value: a [`Geodetic`] position or the attitude q_b^n.
    pub value: V,
}

/// Stochastic clones of the position and the attitude added at run time (OpenVINS-style
/// clones for delayed measurements): each keeps the retraction of the block it copies.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseClones {
    /// Clones of `pos`: r ← r + D_R⁻¹ δr ([`crate::earth::offset_ned`]).
    pub pos: Vec<PoseClone<Geodetic>>,
    /// Clones of `att`: q_b^n ← q(φ) ⊗ q_b^n.
    pub att: Vec<PoseClone<UnitQuaternion<f64>>>,
}

impl PoseClones {
    /// The position held by the clone `id`, if it is a position clone.
    pub fn pos(&self, id: BlockId) -> Option<&Geodetic> {
        self.pos.iter().find(|c| c.id == id).map(|c| &c.value)
    }

    /// The attitude q_b^n held by the clone `id`, if it is an attitude clone.
    pub fn att(&self, id: BlockId) -> Option<&UnitQuaternion<f64>> {
        self.att.iter().find(|c| c.id == id).map(|c| &c.value)
    }

    /// True when there is no clone.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty() && self.att.is_empty()
    }

    /// The name of the first clone with a non-finite value, if any.
    fn first_non_finite(&self) -> Option<&str> {
        let pos = self.pos.iter().find(|c| !c.value.is_finite());
        let att = self.att.iter().find(|c| !c.value.coords.iter().all(|v| v.is_finite()));
        pos.map(|c| c.name.as_str()).or_else(|| att.map(|c| c.name.as_str()))
    }

    /// Removes the clone `id`; false when it is not a clone.
    fn remove(&mut self, id: BlockId) -> bool {
        let (np, na) = (self.pos.len(), self.att.len());
        self.pos.retain(|c| c.id != id);
        self.att.retain(|c| c.id != id);
        self.pos.len() != np || self.att.len() != na
    }
}

/// Auxiliary information of the current epoch that measurement plug-ins may use.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavAux {
    /// Decision of the static detector for the current epoch, if one runs.
    pub is_static: Option<bool>,
    /// Time of the last accepted GNSS update (s).
    pub last_gnss_update_s: Option<f64>,
    /// A lower bound on the ZUPT std (m/s) while the static detector and the filter's speed
    /// disagree (`None`: the configured std). Set by the run's static gate.
    pub zupt_min_std_mps: Option<f64>,
}

/// The nominal INS state: PVA of the IMU centre, the estimated IMU errors, and the latest
/// compensated IMU sample (for the next step's coning/sculling terms and for measurements that
/// need the angular rate).
#[derive(Debug, Clone, PartialEq)]
pub struct InsState {
    /// Time of the state (s).
    pub t_s: f64,
    /// Position, velocity and attitude.
    pub pva: Pva,
    /// Estimated IMU errors.
    pub imu_errors: ImuErrors,
    /// Handles of the INS blocks.
    pub blocks: InsBlocks,
    /// The previous compensated IMU increment.
    pub imu_prev: ImuIncrement,
    /// The raw (uncompensated) IMU increment of the last interval; measurements that need the
    /// angular rate compensate it with the current IMU error estimates, so that their
    /// Jacobians with respect to the IMU error blocks are exact.
    pub imu_raw: ImuIncrement,
    /// Auxiliary per-epoch information.
    pub aux: NavAux,
    /// Plug-in owned state blocks.
    pub extra: ExtraStates,
    /// Clones of the position and the attitude added at run time.
    pub clones: PoseClones,
    /// The Earth rate ω_ie the mechanization, its linearisation and the measurement models
    /// use (rad/s): [`WGS84_OMEGA_IE_RADPS`](crate::earth::WGS84_OMEGA_IE_RADPS), or its
    /// negative for the backward filter of a two-filter smoother, which runs the INS in
    /// reverse time ([`InsState::reversed_time`]).
    pub earth_rate_radps: f64,
}

impl InsState {
    /// The state at the first IMU sample `first_raw` (which is compensated and kept as the
    /// previous sample, as KF-GINS does; it is not propagated).
    pub fn new(pva: Pva, imu_errors: ImuErrors, blocks: InsBlocks, first_raw: &ImuIncrement) -> Self {
        let imu_prev = imu_errors.compensate(first_raw);
        Self {
            t_s: first_raw.t_s,
            pva,
            imu_errors,
            blocks,
            imu_prev,
            imu_raw: *first_raw,
            aux: NavAux::default(),
            extra: ExtraStates::default(),
            clones: PoseClones::default(),
            earth_rate_radps: crate::earth::WGS84_OMEGA_IE_RADPS,
        }
    }

    /// This state in the other direction of time, for a filter run in reverse time (the
    /// backward filter of a two-filter smoother; an involution). With τ = S − t and the INS
    /// run on the time-reversed IMU signal, the mechanization equations (SPEC §2) keep their
    /// form when v ↦ −v, ω_ib ↦ −ω_ib (Δθ ↦ −Δθ, Δv unchanged) and ω_ie ↦ −ω_ie: the
    /// transport rate ω_en is linear in v and changes sign by itself. The gyro model
    /// ω̃ = (1 + s_g) ω + b_g then reads −ω̃ = (1 + s_g)(−ω) − b_g: the gyro bias changes sign,
    /// the scale factors, the accelerometer errors and the plug-in blocks (mount angles,
    /// odometer scale, lever arms) do not. The error-state components that change sign are
    /// [`InsState::reversal_signs`].
    pub fn reversed_time(&self) -> Self {
        let mut x = self.clone();
        x.pva.vel_n = -x.pva.vel_n;
        x.imu_errors.gyro_bias_radps = -x.imu_errors.gyro_bias_radps;
        x.imu_prev.dtheta_rad = -x.imu_prev.dtheta_rad;
        x.imu_raw.dtheta_rad = -x.imu_raw.dtheta_rad;
        x.earth_rate_radps = -x.earth_rate_radps;
        x
    }

    /// The sign of each error-state component of `layout` under [`InsState::reversed_time`]:
    /// −1 for the velocity and the gyro bias, +1 elsewhere (P_reversed = D P Dᵀ, D = diag).
    pub fn reversal_signs(&self, layout: &StateLayout) -> Vec<f64> {
        let mut d = vec![1.0; layout.dim()];
        for id in [Some(self.blocks.vel), self.blocks.gyro_bias].into_iter().flatten() {
            let o = layout.offset(id);
            d[o..o + 3].iter_mut().for_each(|v| *v = -1.0);
        }
        d
    }

    /// Earth rate in the navigation frame at this state's latitude, with this state's
    /// [`earth_rate_radps`](Self::earth_rate_radps) (paper eq. 19).
    #[inline]
    pub fn omega_ie_n(&self) -> Vector3<f64> {
        crate::earth::omega_ie_n_rate(
            &crate::earth::LatTrig::new(self.pva.pos.lat_rad),
            self.earth_rate_radps,
        )
    }

    /// The nominal value of an additive block (velocity, an IMU error block or a plug-in
    /// block), `None` for position, attitude and unknown handles.
    pub fn additive_value(&self, id: BlockId) -> Option<Vec<f64>> {
        let b = self.blocks;
        let e = &self.imu_errors;
        let v3 = |v: &Vector3<f64>| Some(v.as_slice().to_vec());
        if id == b.vel {
            return v3(&self.pva.vel_n);
        }
        for (bid, v) in [
            (b.gyro_bias, &e.gyro_bias_radps),
            (b.accel_bias, &e.accel_bias_mps2),
            (b.gyro_scale, &e.gyro_scale),
            (b.accel_scale, &e.accel_scale),
        ] {
            if bid == Some(id) {
                return v3(v);
            }
        }
        self.extra.value(id).map(<[f64]>::to_vec)
    }

    /// Compensated angular rate ω_ib^b of the last interval (rad/s).
    pub fn omega_ib_b(&self) -> Vector3<f64> {
        self.imu_errors.compensate(&self.imu_raw).omega_radps()
    }

    /// Compensated specific force f^b of the last interval (m/s²).
    pub fn f_ib_b(&self) -> Vector3<f64> {
        self.imu_errors.compensate(&self.imu_raw).specific_force_mps2()
    }

    /// The attitude as the DCM C_b^n.
    pub fn c_bn(&self) -> nalgebra::Matrix3<f64> {
        self.pva.q_bn.to_rotation_matrix().into_inner()
    }
}

#[inline]
fn v3(dx: &[f64], offset: usize) -> Vector3<f64> {
    Vector3::new(dx[offset], dx[offset + 1], dx[offset + 2])
}

impl ErrorState for InsState {
    fn inject(&mut self, layout: &StateLayout, dx: &[f64]) {
        let b = self.blocks;
        let dr = v3(dx, layout.offset(b.pos));
        self.pva.pos = crate::earth::offset_ned(&self.pva.pos, &dr);
        self.pva.vel_n += v3(dx, layout.offset(b.vel));
        let phi = v3(dx, layout.offset(b.att));
        self.pva.q_bn = rotvec_to_quaternion(&phi) * self.pva.q_bn;
        if let Some(id) = b.gyro_bias {
            self.imu_errors.gyro_bias_radps += v3(dx, layout.offset(id));
        }
        if let Some(id) = b.accel_bias {
            self.imu_errors.accel_bias_mps2 += v3(dx, layout.offset(id));
        }
        if let Some(id) = b.gyro_scale {
            self.imu_errors.gyro_scale += v3(dx, layout.offset(id));
        }
        if let Some(id) = b.accel_scale {
            self.imu_errors.accel_scale += v3(dx, layout.offset(id));
        }
        for (id, values) in self.extra.ids.iter().zip(self.extra.values.iter_mut()) {
            let o = layout.offset(*id);
            for (k, v) in values.iter_mut().enumerate() {
                *v += dx[o + k];
            }
        }
        for c in &mut self.clones.pos {
            c.value = crate::earth::offset_ned(&c.value, &v3(dx, layout.offset(c.id)));
        }
        for c in &mut self.clones.att {
            c.value = rotvec_to_quaternion(&v3(dx, layout.offset(c.id))) * c.value;
        }
    }

    /// x ⊖ y, the inverse of [`inject`](Self::inject): δr = `earth::ned_difference(y, x)` (the
    /// exact inverse of `earth::offset_ned`), δv = v_x − v_y, φ = log(q_x ⊗ q_y⁻¹) as a rotation
    /// vector (the inverse of q ← exp(φ) ⊗ q), the IMU errors and the plug-in blocks
    /// subtracted; the pose clones as the position and the attitude. The IMU error blocks and
    /// the clones are those of `self`'s layout (`other` holds the same ones).
    fn difference(&self, layout: &StateLayout, other: &Self, out: &mut [f64]) {
        fn put(out: &mut [f64], o: usize, v: &Vector3<f64>) {
            out[o..o + 3].copy_from_slice(v.as_slice());
        }
        let (a, b) = (self, other);
        let k = a.blocks;
        put(out, layout.offset(k.pos), &crate::earth::ned_difference(&b.pva.pos, &a.pva.pos));
        put(out, layout.offset(k.vel), &(a.pva.vel_n - b.pva.vel_n));
        put(out, layout.offset(k.att), &quaternion_to_rotvec(&(a.pva.q_bn * b.pva.q_bn.inverse())));
        let (ea, eb) = (&a.imu_errors, &b.imu_errors);
        for (id, va, vb) in [
            (k.gyro_bias, ea.gyro_bias_radps, eb.gyro_bias_radps),
            (k.accel_bias, ea.accel_bias_mps2, eb.accel_bias_mps2),
            (k.gyro_scale, ea.gyro_scale, eb.gyro_scale),
            (k.accel_scale, ea.accel_scale, eb.accel_scale),
        ] {
            if let Some(id) = id {
                put(out, layout.offset(id), &(va - vb));
            }
        }
        for ((id, va), vb) in a.extra.ids.iter().zip(&a.extra.values).zip(&b.extra.values) {
            let o = layout.offset(*id);
            for (c, (x, y)) in va.iter().zip(vb).enumerate() {
                out[o + c] = x - y;
            }
        }
        for (ca, cb) in a.clones.pos.iter().zip(&b.clones.pos) {
            put(out, layout.offset(ca.id), &crate::earth::ned_difference(&cb.value, &ca.value));
        }
        for (ca, cb) in a.clones.att.iter().zip(&b.clones.att) {
            put(out, layout.offset(ca.id), &quaternion_to_rotvec(&(ca.value * cb.value.inverse())));
        }
    }

    /// A block added at run time is an additive plug-in block (kept in [`InsState::extra`],
    /// with an empty `initial_std` and `RandomConstant` in its spec: its covariance and its
    /// process are the filter's). A clone of an additive block (velocity, an IMU error block
    /// or a plug-in block) is such a block; a clone of the position or the attitude (or of one
    /// of their clones) is a pose clone ([`InsState::clones`]) with the same retraction.
    fn add_block(&mut self, layout: &StateLayout, id: BlockId, value: BlockValue<'_>) -> Result<(), String> {
        let name = layout.get(id).map_err(|e| e.to_string())?.name.clone();
        if let BlockValue::CloneOf(src) = value {
            let pos = if src == self.blocks.pos { Some(self.pva.pos) } else { self.clones.pos(src).copied() };
            let att =
                if src == self.blocks.att { Some(self.pva.q_bn) } else { self.clones.att(src).copied() };
            if pos.is_some() || att.is_some() {
                if layout.block(id).dim != 3 {
                    return Err(format!("a pose clone has 3 components, not {}", layout.block(id).dim));
                }
                match (pos, att) {
                    (Some(value), _) => self.clones.pos.push(PoseClone { id, name, value }),
                    (None, Some(value)) => self.clones.att.push(PoseClone { id, name, value }),
                    (None, None) => {}
                }
                return Ok(());
            }
        }
        let initial = match value {
            BlockValue::Values(v) => v.to_vec(),
            BlockValue::CloneOf(src) => self.additive_value(src).ok_or_else(|| {
                let src_name = layout.get(src).map(|b| b.name.clone()).unwrap_or_else(|e| e.to_string());
                format!("block '{src_name}' is not a block of the INS state that can be cloned")
            })?,
        };
        if initial.len() != layout.block(id).dim {
            return Err(format!(
                "{} values for a block of dimension {}",
                initial.len(),
                layout.block(id).dim
            ));
        }
        self.extra.specs.push(ExtraBlockSpec {
            name,
            initial: initial.clone(),
            initial_std: Vec::new(),
            process: ExtraProcess::RandomConstant,
        });
        self.extra.ids.push(id);
        self.extra.values.push(initial);
        Ok(())
    }

    fn remove_block(&mut self, layout: &StateLayout, id: BlockId) -> Result<(), String> {
        if self.clones.remove(id) {
            return Ok(());
        }
        let i = self.extra.ids.iter().position(|b| *b == id).ok_or_else(|| {
            let name = layout.get(id).map(|b| b.name.clone()).unwrap_or_else(|e| e.to_string());
            format!("'{name}' is not a plug-in block or a clone of the INS state")
        })?;
        self.extra.specs.remove(i);
        self.extra.ids.remove(i);
        self.extra.values.remove(i);
        Ok(())
    }

    fn check_finite(&self) -> Result<(), String> {
        let e = &self.imu_errors;
        let q = self.pva.q_bn.coords;
        // Fast path: one branch-free pass over the 22 INS values; the named checks only when it
        // fails.
        let (p, v) = (&self.pva.pos, &self.pva.vel_n);
        let (bg, ba, sg, sa) = (&e.gyro_bias_radps, &e.accel_bias_mps2, &e.gyro_scale, &e.accel_scale);
        let ins: [f64; 22] = [
            p.lat_rad, p.lon_rad, p.h_m, v.x, v.y, v.z, q.x, q.y, q.z, q.w, bg.x, bg.y, bg.z, ba.x, ba.y,
            ba.z, sg.x, sg.y, sg.z, sa.x, sa.y, sa.z,
        ];
        // v·0 is ±0 for a finite v and NaN for ±∞ and NaN, so the sum of those products is
        // zero exactly when all of them are finite; summed in four lanes (packed products
        // and sums, no compare per value).
        let mut lanes = [0.0f64; 4];
        for chunk in ins.chunks(4) {
            for (l, v) in lanes.iter_mut().zip(chunk) {
                *l += v * 0.0;
            }
        }
        let ins_finite = (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]) == 0.0;
        let clones_finite = self.clones.is_empty() || self.clones.first_non_finite().is_none();
        if ins_finite
            && clones_finite
            && self.extra.values.iter().all(|values| values.iter().all(|v| v.is_finite()))
        {
            return Ok(());
        }
        let checks: [(&str, bool); 7] = [
            (names::POS, self.pva.pos.is_finite()),
            (names::VEL, self.pva.vel_n.iter().all(|v| v.is_finite())),
            (names::ATT, q.iter().all(|v| v.is_finite())),
            (names::GYRO_BIAS, e.gyro_bias_radps.iter().all(|v| v.is_finite())),
            (names::ACCEL_BIAS, e.accel_bias_mps2.iter().all(|v| v.is_finite())),
            (names::GYRO_SCALE, e.gyro_scale.iter().all(|v| v.is_finite())),
            (names::ACCEL_SCALE, e.accel_scale.iter().all(|v| v.is_finite())),
        ];
        if let Some((name, _)) = checks.iter().find(|(_, ok)| !ok) {
            return Err((*name).to_string());
        }
        for (spec, values) in self.extra.specs.iter().zip(&self.extra.values) {
            if values.iter().any(|v| !v.is_finite()) {
                return Err(spec.name.clone());
            }
        }
        if let Some(name) = self.clones.first_non_finite() {
            return Err(name.to_string());
        }
        Ok(())
    }
}

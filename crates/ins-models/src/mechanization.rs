//! Strapdown INS mechanization in the local navigation frame (NED), SPEC §2 / paper
//! eq. (16)–(23), after Shin (2005) §2.2, Savage (1998, 2007) and Niu & Chen's KF-GINS.
//!
//! One epoch k takes the state at t_{k−1} and the compensated increments (Δθ, Δv) over
//! (t_{k−2}, t_{k−1}] and (t_{k−1}, t_k], and runs, in this order:
//! 1. the velocity update (`velocity_update`, eq. 16–17), with Earth rate, transport rate
//!    and gravity evaluated at t_{k−1/2} from an extrapolated position and velocity;
//! 2. the position update, either [`PositionMethod::Simple`] (trapezoid, eq. 18) or
//!    [`PositionMethod::Quaternion`] (update of q_n^e, eq. 20–21);
//! 3. the attitude update (`attitude_update`, eq. 22–23) with second-order coning.
//!
//! The rotation + sculling and coning corrections are the two-sample forms (Δθ_{k−1}, Δθ_k)
//! of Shin (2005) eq. 2.49 and 2.58 / Savage (1998) eq. 7.2.2.2-22; they are exact for rates
//! and specific forces linear in time over the two intervals.
//!
//! The latitude's sine and cosine are evaluated once per epoch, at t_{k−1}; those of the other
//! latitudes of the step (mid-points, φ_k), which differ from it by ~1e-8 rad, follow from them
//! by the angle-sum identities ([`LatTrig::near`]), and tan φ = sin φ / cos φ.
//!
//! Everything works on fixed-size stack types; [`mechanize`] never allocates.

use crate::earth::{
    gravity_trig, lat_lon_from_q_ne, offset_ned_with, omega_en_n_tan, omega_ie_n_rate, q_ne, radii_sin,
    LatTrig, WGS84_OMEGA_IE_RADPS,
};
use crate::rotation::{rotvec_to_quaternion, skew, wrap_pi};
use crate::types::{Geodetic, ImuIncrement, Pva};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// How the position is propagated (SPEC §2 step 3). Both are second-order accurate; at 200 Hz
/// and road speeds their steps differ by ≈ 1e-15 m, below the resolution of the coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PositionMethod {
    /// Trapezoidal integration of the geodetic rates with the radii of curvature at the
    /// mid-point (paper eq. 18; Niu & Chen). Singular at the poles (1/cos φ).
    Simple,
    /// Update of the n→e quaternion by the Earth rotation and the navigation-frame rotation,
    /// then latitude and longitude from it (paper eq. 20–21; Shin 2005 eq. 2.53–2.56).
    /// Well behaved everywhere except the longitude at the pole itself.
    #[default]
    Quaternion,
}

/// One mechanization step (SPEC §2, paper eq. 16–23): `prev` is the state at t_{k−1},
/// `imu_prev` the previous (compensated) increment over (t_{k−2}, t_{k−1}], `imu_cur` the
/// current one over (t_{k−1}, t_k]. Returns the state at t_k = `imu_cur.t_s`.
///
/// The interval is `imu_cur.dt_s` (intervals may differ between epochs, e.g. after
/// [`ImuIncrement::split_at`]). Order: velocity (`velocity_update`), position
/// (`position_update_simple` or `position_update_quaternion`), attitude
/// (`attitude_update`). Before the first epoch, pass [`ImuIncrement::zero`] (or the best
/// guess) as `imu_prev`; only the second-order coning/sculling terms use it.
///
/// No heap allocation; no panics on any finite input.
///
/// ```
/// use nalgebra::{UnitQuaternion, Vector3};
/// use ins_models::mechanization::{mechanize, PositionMethod};
/// use ins_models::{earth, Geodetic, ImuIncrement, Pva};
///
/// // At rest, level and facing north at 45°: the IMU senses −g and the Earth rate.
/// let pos = Geodetic::from_deg(45.0, 7.0, 200.0);
/// let dt = 0.005;
/// let imu = ImuIncrement {
///     t_s: dt,
///     dt_s: dt,
///     dtheta_rad: earth::omega_ie_n(pos.lat_rad) * dt,
///     dvel_mps: -earth::gravity_n(&pos) * dt,
/// };
/// let mut pva = Pva { pos, vel_n: Vector3::zeros(), q_bn: UnitQuaternion::identity() };
/// for _ in 0..2000 {
///     pva = mechanize(&pva, &imu, &imu, PositionMethod::Quaternion);
/// }
/// assert!(earth::ned_difference(&pos, &pva.pos).norm() < 1e-6);
/// assert!(pva.vel_n.norm() < 1e-9);
/// ```
pub fn mechanize(prev: &Pva, imu_prev: &ImuIncrement, imu_cur: &ImuIncrement, method: PositionMethod) -> Pva {
    let c_bn = prev.q_bn.to_rotation_matrix().into_inner();
    mechanize_at(prev, &EarthAt::new(&prev.pos), &c_bn, imu_prev, imu_cur, method)
}

/// The Earth model at the state before the step (t_{k−1}): sin φ, cos φ, the radii R_M, R_N
/// (paper eq. 2) and the normal gravity γ, shared by the linearisation and the mechanization
/// of one epoch.
#[derive(Debug, Clone, Copy)]
pub(crate) struct EarthAt {
    /// sin φ and cos φ.
    pub(crate) trig: LatTrig,
    /// Meridian radius R_M (m).
    pub(crate) rm: f64,
    /// Prime-vertical radius R_N (m).
    pub(crate) rn: f64,
    /// Normal gravity γ(φ, h) (m/s²).
    pub(crate) g: f64,
    /// Earth rate ω_ie (rad/s): the WGS-84 rate, negative in reverse time
    /// ([`crate::state::InsState::earth_rate_radps`]).
    pub(crate) we: f64,
}

impl EarthAt {
    /// The Earth model at `pos`.
    #[inline]
    pub(crate) fn new(pos: &Geodetic) -> Self {
        let trig = LatTrig::new(pos.lat_rad);
        let (rm, rn) = radii_sin(trig.sin);
        Self { trig, rm, rn, g: gravity_trig(&trig, pos.h_m), we: WGS84_OMEGA_IE_RADPS }
    }

    /// This Earth model with the Earth rate `we_radps` (negative in reverse time).
    #[inline]
    pub(crate) fn with_earth_rate(mut self, we_radps: f64) -> Self {
        self.we = we_radps;
        self
    }
}

/// [`mechanize`] with the Earth model at `prev.pos` (`e0`, [`EarthAt::new`]) and C_b^n(k−1)
/// (`c_bn`, the DCM of `prev.q_bn`) already computed, as the process model has them.
pub(crate) fn mechanize_at(
    prev: &Pva,
    e0: &EarthAt,
    c_bn: &Matrix3<f64>,
    imu_prev: &ImuIncrement,
    imu_cur: &ImuIncrement,
    method: PositionMethod,
) -> Pva {
    let dt = imu_cur.dt_s;
    let at0 = Local { pos: prev.pos, trig: e0.trig, rm: e0.rm, rn: e0.rn, we: e0.we };
    let vel_n = velocity_update(prev, &at0, e0.g, c_bn, imu_prev, imu_cur);
    let pos = match method {
        PositionMethod::Simple => position_update_simple(prev, &at0, &vel_n, dt),
        PositionMethod::Quaternion => position_update_quaternion(prev, &at0, &vel_n, dt),
    };
    let q_bn = attitude_update(prev, &at0, &pos, &vel_n, imu_prev, imu_cur);
    Pva { pos, vel_n, q_bn }
}

/// A position with the sine and cosine of its latitude and its radii of curvature.
#[derive(Clone, Copy)]
struct Local {
    pos: Geodetic,
    trig: LatTrig,
    rm: f64,
    rn: f64,
    /// Earth rate (rad/s, [`EarthAt::we`]).
    we: f64,
}

impl Local {
    #[inline]
    fn new(pos: &Geodetic, trig: LatTrig, we: f64) -> Self {
        let (rm, rn) = radii_sin(trig.sin);
        Self { pos: *pos, trig, rm, rn, we }
    }

    /// `pos`, near this position: its trigonometry from this one's ([`LatTrig::near`]).
    #[inline]
    fn near(&self, pos: &Geodetic) -> Self {
        Self::new(pos, self.trig.near(pos.lat_rad), self.we)
    }

    /// r ⊕ δr = r + D_R⁻¹ δr ([`crate::earth::offset_ned`]) as a [`Local`].
    #[inline]
    fn offset(&self, d_ned_m: &Vector3<f64>) -> Self {
        self.near(&offset_ned_with(&self.pos, d_ned_m, self.rm, self.rn, self.trig.cos))
    }

    /// Earth rate plus transport rate, ω_in^n = ω_ie^n + ω_en^n (paper eq. 19), here for `vel_n`.
    #[inline]
    fn omega_in_n(&self, vel_n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        (
            omega_ie_n_rate(&self.trig, self.we),
            omega_en_n_tan(self.pos.h_m, self.trig.tan(), vel_n, self.rm, self.rn),
        )
    }

    /// Normal gravity γ(φ, h) ([`crate::earth::gravity`]).
    #[inline]
    fn gravity(&self) -> f64 {
        gravity_trig(&self.trig, self.pos.h_m)
    }
}

/// Propagates latitude and longitude through the n→e quaternion (paper eq. 20–21; Shin 2005
/// eq. 2.53–2.56):
///
/// ```text
/// q_{n(k)}^{e(k)} = q_{e(k−1)}^{e(k)} ⊗ q_{n(k−1)}^{e(k−1)} ⊗ q_{n(k)}^{n(k−1)}
///                 = q_{n(k−1)}^{e(k−1)} ⊗ q(−ω_ie^n(φ_{k−1}) Δt) ⊗ q(ζ)
/// ```
///
/// where q_{n(k)}^{n(k−1)} = q(ζ), ζ = ω_in^n Δt, is the rotation of the navigation frame
/// relative to inertial space and q_{e(k−1)}^{e(k)} = q(−ξ), ξ = [0, 0, ω_ie Δt]ᵀ, that of the
/// Earth; moving q(−ξ) to the right conjugates it into n(k−1), C_e^n ξ = ω_ie^n(φ_{k−1}) Δt.
///
/// The step δq = q(−ω_ie^n Δt) ⊗ q(ζ) = q_{n(k)}^{n(k−1)} relative to the Earth is small, and
/// (φ_k, λ_k) are read from the down axis of n(k) resolved in n(k−1),
/// u = C_{n(k)}^{n(k−1)} [0, 0, 1]ᵀ, which on the ellipsoid is exactly
/// u_N = −sin Δφ − sin φ_{k−1} cos φ_k (1 − cos Δλ), u_E = −cos φ_k sin Δλ
/// (solved by two fixed-point passes). This is eq. 21 in incremental form: it keeps the full
/// relative precision of the step, whereas reading φ, λ afresh from the absolute quaternion at
/// every epoch adds a deterministic rounding error (≈ 1e-16 rad ≈ 0.6 nm) that accumulates
/// coherently (≈ 15 µm in 2 min at 200 Hz). Within 1e-6 rad of a pole, or for steps of more
/// than 30°, φ and λ are read from the absolute q_n^e ([`lat_lon_from_q_ne`]) instead. A step
/// *across* a pole is not modelled (a land vehicle's mechanization): λ is read from n's east
/// axis, which keeps the start's meridian, where the geographic frame turns by 180°.
#[inline]
fn propagate_lat_lon(at0: &Local, zeta: &Vector3<f64>, dt: f64) -> (f64, f64) {
    let pos = &at0.pos;
    let dq = rotvec_to_quaternion(&(-omega_ie_n_rate(&at0.trig, at0.we) * dt)) * rotvec_to_quaternion(zeta);
    let (w, v) = (dq.w, dq.imag());
    // u = z + 2w (v × z) + 2 v × (v × z), north and east components.
    let u_n = 2.0 * (w * v.y + v.x * v.z);
    let u_e = 2.0 * (v.y * v.z - w * v.x);
    let (sin_lat0, cos_lat0) = (at0.trig.sin, at0.trig.cos);
    let mut cos_lat1 = cos_lat0;
    let (mut dlat, mut dlon) = (0.0, 0.0);
    let mut incremental = cos_lat0 > 1e-6;
    for _ in 0..2 {
        let sin_dlon = -u_e / cos_lat1;
        let half = 0.5 * sin_dlon.clamp(-1.0, 1.0).asin();
        let sin_dlat = -u_n - 2.0 * sin_lat0 * cos_lat1 * (half.sin() * half.sin());
        // Steps of more than 30° (impossible at vehicle speeds) or across a pole: fall back.
        if !(sin_dlon.abs() < 0.5 && sin_dlat.abs() < 0.5) {
            incremental = false;
            break;
        }
        dlon = 2.0 * half;
        dlat = sin_dlat.asin();
        cos_lat1 = at0.trig.near(pos.lat_rad + dlat).cos;
    }
    if incremental && cos_lat1 > 1e-6 {
        (pos.lat_rad + dlat, wrap_pi(pos.lon_rad + dlon))
    } else {
        lat_lon_from_q_ne(&(q_ne(pos.lat_rad, pos.lon_rad) * dq))
    }
}

/// Specific-force velocity increment resolved in n (paper eq. 16, third and fifth lines;
/// Shin 2005 eq. 2.48–2.49):
/// Δv_f^n = [I − ½(ζ×)] C_b^n(k−1) Δv_f^b, ζ = ω_in^n·dt, where `c_bn_dv` = C_b^n(k−1) Δv_f^b.
#[inline]
fn specific_force_increment(c_bn_dv: &Vector3<f64>, zeta: &Vector3<f64>) -> Vector3<f64> {
    (Matrix3::identity() - 0.5 * skew(zeta)) * c_bn_dv
}

/// Gravity/Coriolis velocity increment (paper eq. 16, second line):
/// Δv_{g/cor}^n = [g^n − (2ω_ie^n + ω_en^n) × v^n]·dt, g^n = [0, 0, `g`]ᵀ.
#[inline]
fn gravity_coriolis_increment(
    g: f64,
    vel_n: &Vector3<f64>,
    w_ie: &Vector3<f64>,
    w_en: &Vector3<f64>,
    dt: f64,
) -> Vector3<f64> {
    (Vector3::new(0.0, 0.0, g) - (2.0 * w_ie + w_en).cross(vel_n)) * dt
}

/// Velocity update (paper eq. 16–17; Shin 2005 eq. 2.45–2.52):
///
/// ```text
/// v_k = v_{k−1} + Δv_f^n + [g^n − (2ω_ie^n + ω_en^n) × v^n]_{k−1/2} Δt
/// Δv_f^n = [I − ½(ζ×)] C_b^n(k−1) Δv_f^b,        ζ = (ω_ie^n + ω_en^n)_{k−1/2} Δt
/// Δv_f^b = Δv_k + ½ Δθ_k × Δv_k + (1/12)(Δθ_{k−1} × Δv_k + Δv_{k−1} × Δθ_k)
/// ```
///
/// (rotation compensation ½Δθ×Δv and two-sample sculling compensation). The quantities at
/// t_{k−1/2} come from a first pass with the rates at t_{k−1}:
/// v_{k−1/2} = v_{k−1} + ½(Δv_f^n + Δv_{g/cor}^n)_{k−1} and r_{k−1/2} = r_{k−1} +
/// D_R⁻¹ v_{k−1} Δt/2 (eq. 17; first order: the position only enters the rates and gravity
/// evaluated there, whose sensitivity to a 1e-14 rad second-order term is nil); then ω_ie^n,
/// ω_en^n and g^n are recomputed there.
fn velocity_update(
    prev: &Pva,
    at0: &Local,
    g0: f64,
    c_bn: &Matrix3<f64>,
    imu_prev: &ImuIncrement,
    imu_cur: &ImuIncrement,
) -> Vector3<f64> {
    let dt = imu_cur.dt_s;
    let (dth, dv) = (&imu_cur.dtheta_rad, &imu_cur.dvel_mps);
    let rotation = 0.5 * dth.cross(dv);
    let sculling = (imu_prev.dtheta_rad.cross(dv) + imu_prev.dvel_mps.cross(dth)) / 12.0;
    let dv_f_b = dv + rotation + sculling;
    let c_bn_dv = c_bn * dv_f_b;

    // First pass at t_{k−1}: extrapolate velocity and position to t_{k−1/2} (eq. 17).
    let (w_ie, w_en) = at0.omega_in_n(&prev.vel_n);
    let zeta = (w_ie + w_en) * dt;
    let dv_first = specific_force_increment(&c_bn_dv, &zeta)
        + gravity_coriolis_increment(g0, &prev.vel_n, &w_ie, &w_en, dt);
    let vel_mid = prev.vel_n + 0.5 * dv_first;
    let mid = at0.offset(&(prev.vel_n * (0.5 * dt)));

    // Second pass: rates and gravity at t_{k−1/2} (eq. 16).
    let (w_ie, w_en) = mid.omega_in_n(&vel_mid);
    let zeta = (w_ie + w_en) * dt;
    prev.vel_n
        + specific_force_increment(&c_bn_dv, &zeta)
        + gravity_coriolis_increment(mid.gravity(), &vel_mid, &w_ie, &w_en, dt)
}

/// Position update, simple method (paper eq. 18; Niu & Chen), trapezoid on the velocities:
///
/// ```text
/// h_k = h_{k−1} − ½ (v_{D,k−1} + v_{D,k}) Δt
/// φ_k = φ_{k−1} + (v_{N,k−1} + v_{N,k}) Δt / (2 (R_M(φ̄) + h̄))
/// λ_k = λ_{k−1} + (v_{E,k−1} + v_{E,k}) Δt / (2 (R_N(φ̄) + h̄) cos φ̄)
/// ```
///
/// with h̄ = (h_{k−1} + h_k)/2 and φ̄ = (φ_{k−1} + φ_k)/2 the mid-point (for R_M, φ̄ is
/// predicted with R_M(φ_{k−1}) first). Longitude wrapped to (−π, π].
fn position_update_simple(prev: &Pva, at0: &Local, vel_n: &Vector3<f64>, dt: f64) -> Geodetic {
    let v_mean = 0.5 * (prev.vel_n + vel_n);
    let p = &prev.pos;
    let h = p.h_m - v_mean.z * dt;
    let h_mid = 0.5 * (p.h_m + h);
    let rm_prev = at0.rm;
    let lat_mid_pred = p.lat_rad + 0.5 * v_mean.x * dt / (rm_prev + h_mid);
    let (rm_mid, _) = radii_sin(at0.trig.near(lat_mid_pred).sin);
    let lat = p.lat_rad + v_mean.x * dt / (rm_mid + h_mid);
    let lat_mid = 0.5 * (p.lat_rad + lat);
    let trig_mid = at0.trig.near(lat_mid);
    let (_, rn_mid) = radii_sin(trig_mid.sin);
    let lon = p.lon_rad + v_mean.y * dt / ((rn_mid + h_mid) * trig_mid.cos);
    Geodetic::new(lat, wrap_pi(lon), h)
}

/// Position update, quaternion method (paper eq. 20–21; Shin 2005 eq. 2.53–2.56):
///
/// ```text
/// q_{n(k)}^{e(k)} = q_{e(k−1)}^{e(k)} ⊗ q_{n(k−1)}^{e(k−1)} ⊗ q_{n(k)}^{n(k−1)}
/// q_{n(k)}^{n(k−1)} = q(ζ),  ζ = (ω_ie^n + ω_en^n)_{k−1/2} Δt
/// q_{e(k−1)}^{e(k)} = q(−ξ), ξ = [0, 0, ω_ie Δt]ᵀ
/// h_k = h_{k−1} − v_{D,k−1/2} Δt
/// ```
///
/// with v_{k−1/2} = (v_{k−1} + v_k)/2 and the mid-point position r_{k−1} + D_R⁻¹ v_{k−1/2} Δt/2
/// for the rates; φ_k and λ_k are read from q_{n(k)}^{e(k)} ([`lat_lon_from_q_ne`]).
fn position_update_quaternion(prev: &Pva, at0: &Local, vel_n: &Vector3<f64>, dt: f64) -> Geodetic {
    let vel_mid = 0.5 * (prev.vel_n + vel_n);
    let mid = at0.offset(&(vel_mid * (0.5 * dt)));
    let (w_ie, w_en) = mid.omega_in_n(&vel_mid);
    let (lat, lon) = propagate_lat_lon(at0, &((w_ie + w_en) * dt), dt);
    Geodetic::new(lat, lon, prev.pos.h_m - vel_mid.z * dt)
}

/// Attitude update (paper eq. 22–23; Shin 2005 eq. 2.57–2.61; Savage 1998 eq. 7.1.1.1-1):
///
/// ```text
/// q_{b(k)}^{n(k)} = q_{n(k−1)}^{n(k)} ⊗ q_{b(k−1)}^{n(k−1)} ⊗ q_{b(k)}^{b(k−1)}
/// q_{b(k)}^{b(k−1)} = q(φ_k),  φ_k = Δθ_k + (1/12) Δθ_{k−1} × Δθ_k   (second-order coning)
/// q_{n(k−1)}^{n(k)} = q(−ζ),   ζ = (ω_ie^n + ω_en^n)_{k−1/2} Δt
/// ```
///
/// where the mid-point is the mean of the old and new position and velocity: mean latitude and
/// height (ω_ie^n and ω_en^n do not depend on the longitude). It differs from the point halfway along
/// the rotation between q_n^e(k−1) and q_n^e(k) by O(Δλ² sin φ) — about 1e-15 rad for one
/// 200 Hz step at 40 m/s, far below what the rates evaluated there can resolve — and costs no
/// trigonometry. The result is normalised.
fn attitude_update(
    prev: &Pva,
    at0: &Local,
    pos: &Geodetic,
    vel_n: &Vector3<f64>,
    imu_prev: &ImuIncrement,
    imu_cur: &ImuIncrement,
) -> UnitQuaternion<f64> {
    let dt = imu_cur.dt_s;
    let lat_mid = 0.5 * (prev.pos.lat_rad + pos.lat_rad);
    // The rates do not depend on λ: the mid-point keeps the start's.
    let pos_mid = Geodetic::new(lat_mid, prev.pos.lon_rad, 0.5 * (prev.pos.h_m + pos.h_m));
    let vel_mid = 0.5 * (prev.vel_n + vel_n);
    let (w_ie, w_en) = at0.near(&pos_mid).omega_in_n(&vel_mid);
    let q_nn = rotvec_to_quaternion(&(-(w_ie + w_en) * dt));

    let coning = imu_prev.dtheta_rad.cross(&imu_cur.dtheta_rad) / 12.0;
    let q_bb = rotvec_to_quaternion(&(imu_cur.dtheta_rad + coning));

    let mut q = q_nn * prev.q_bn * q_bb;
    q.renormalize();
    q
}

#[cfg(test)]
mod alloc_counter {
    //! A global allocator that counts the allocations of the current thread, to prove that
    //! [`super::mechanize`] does not touch the heap (test builds of this crate only).
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    thread_local! {
        static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
    }

    struct Counting;

    // SAFETY: forwards to the system allocator; the counter is a const-initialised
    // thread-local without destructor, so touching it never allocates.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
            // SAFETY: same contract as the caller's.
            unsafe { System.alloc(layout) }
        }

        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            // SAFETY: same contract as the caller's.
            unsafe { System.dealloc(ptr, layout) }
        }
    }

    #[global_allocator]
    static GLOBAL: Counting = Counting;

    /// Allocations made so far by the calling thread.
    pub fn allocations() -> usize {
        ALLOCATIONS.with(|c| c.get())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::earth::{gravity_n, ned_difference, omega_ie_n};
    use crate::kinematics::{exact_increment, ConstantTurn, Stationary, Trajectory};
    use crate::rotation::{euler_to_quaternion, quaternion_to_euler};

    const METHODS: [PositionMethod; 2] = [PositionMethod::Simple, PositionMethod::Quaternion];

    /// Closed-form stationary increments: Δθ = C_n^b ω_ie^n dt, Δv = −C_n^b g^n dt.
    fn stationary_increment(pos: &Geodetic, q_bn: &UnitQuaternion<f64>, t_s: f64, dt: f64) -> ImuIncrement {
        let c_nb = q_bn.to_rotation_matrix().into_inner().transpose();
        ImuIncrement {
            t_s,
            dt_s: dt,
            dtheta_rad: c_nb * omega_ie_n(pos.lat_rad) * dt,
            dvel_mps: -(c_nb * gravity_n(pos)) * dt,
        }
    }

    /// Maximum position (m), velocity (m/s) and attitude (rad) errors of a run.
    #[derive(Debug, Default, Clone, Copy)]
    struct Errors {
        pos_m: f64,
        vel_mps: f64,
        att_rad: f64,
        yaw_rad: f64,
    }

    impl Errors {
        fn update(&mut self, truth: &Pva, est: &Pva) {
            self.pos_m = self.pos_m.max(ned_difference(&truth.pos, &est.pos).norm());
            self.vel_mps = self.vel_mps.max((truth.vel_n - est.vel_n).norm());
            self.att_rad = self.att_rad.max(truth.q_bn.angle_to(&est.q_bn));
            let dyaw = wrap_pi(quaternion_to_euler(&est.q_bn).z - quaternion_to_euler(&truth.q_bn).z);
            self.yaw_rad = self.yaw_rad.max(dyaw.abs());
        }
    }

    /// Mechanizes `traj` from `t0` for `n` epochs of `dt` with exact increments; returns the
    /// maximum errors against the trajectory and the final state.
    fn run_trajectory<T: Trajectory>(
        traj: &T,
        t0: f64,
        dt: f64,
        n: usize,
        substeps: usize,
        method: PositionMethod,
    ) -> (Errors, Pva) {
        let mut pva = traj.pva(t0);
        let mut imu_prev = exact_increment(traj, t0 - dt, t0, substeps);
        let mut errors = Errors::default();
        for k in 1..=n {
            let t = t0 + k as f64 * dt;
            let imu = exact_increment(traj, t - dt, t, substeps);
            pva = mechanize(&pva, &imu_prev, &imu, method);
            errors.update(&traj.pva(t), &pva);
            imu_prev = imu;
        }
        (errors, pva)
    }

    #[test]
    fn stationary_stays_put_for_ten_minutes() {
        let dt = 0.005;
        let n = 120_000; // 10 min at 200 Hz
        let attitudes = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(0.3, -0.5, 2.5)];
        for lat_deg in [44.0, 0.0, -70.0] {
            for rpy in &attitudes {
                for method in METHODS {
                    let pos0 = Geodetic::from_deg(lat_deg, -76.5, 120.0);
                    let q0 = euler_to_quaternion(rpy);
                    let imu = stationary_increment(&pos0, &q0, 0.0, dt);
                    let start = Pva { pos: pos0, vel_n: Vector3::zeros(), q_bn: q0 };
                    let mut pva = start;
                    let mut err = Errors::default();
                    for _ in 0..n {
                        pva = mechanize(&pva, &imu, &imu, method);
                        err.update(&start, &pva);
                    }
                    println!(
                        "stationary lat {lat_deg:>5}° rpy {:?} {method:?}: max pos drift {:.3e} m, \
                         vel {:.3e} m/s, att {:.3e} rad",
                        rpy.as_slice(),
                        err.pos_m,
                        err.vel_mps,
                        err.att_rad
                    );
                    assert!(err.pos_m < 1e-3, "{err:?}");
                    assert!(err.vel_mps < 1e-5, "{err:?}");
                    assert!(err.att_rad < 1e-9, "{err:?}");
                }
            }
        }
    }

    #[test]
    fn stationary_with_exact_increments_from_kinematics() {
        // The same through the analytic trajectory (1 min, 200 Hz).
        let traj = Stationary {
            pos: Geodetic::from_deg(-70.0, 150.0, -30.0),
            rpy_rad: Vector3::new(-1.0, 0.7, -2.9),
        };
        for method in METHODS {
            let (err, _) = run_trajectory(&traj, 100.0, 0.005, 12_000, 1, method);
            println!("stationary (kinematics) {method:?}: {err:?}");
            assert!(err.pos_m < 1e-5 && err.vel_mps < 1e-7 && err.att_rad < 1e-10, "{err:?}");
        }
    }

    fn turn() -> ConstantTurn {
        ConstantTurn::level(Geodetic::from_deg(44.2, -76.5, 80.0), 10.0, 0.1, 0.3)
    }

    /// Predicted error of the two-sample velocity algorithm on a constant turn. For a constant
    /// body rate ω and a constant body specific force f (a level turn), the exact specific-force
    /// increment in b(k−1) is f dt + ½ ω×f dt² + (1/6) ω×(ω×f) dt³ + …, while eq. 16 stops at
    /// the second-order term: each step leaves (1/6) ω² f_h dt³ (f_h = V ω, the centripetal
    /// part), pointing to the centre and rotating with the vehicle. Summed, the velocity error
    /// is a circle of radius A = ω f_h dt²/6 through zero, so it peaks at 2A and has a mean of
    /// A (whose direction is set by the initial phase), and the position error grows as A·T.
    /// Returns (position bound over `duration`, velocity bound).
    fn turn_error_prediction(traj: &ConstantTurn, dt: f64, duration: f64) -> (f64, f64) {
        let w = traj.yaw_rate_radps.abs();
        let a = w * (traj.speed_mps * w) * dt * dt / 6.0;
        (a * duration, 2.0 * a)
    }

    #[test]
    fn constant_turn_200hz_matches_analytic() {
        // 10 m/s, 0.1 rad/s (radius 100 m), 120 s ≈ 1.9 turns, 200 Hz: predicted 5.0e-5 m and
        // 8.3e-7 m/s (see `turn_error_prediction`); asserted with a 25 % margin.
        let tilted = ConstantTurn {
            start: Geodetic::from_deg(-35.0, 149.0, 600.0),
            roll_rad: 0.2,
            pitch_rad: -0.1,
            yaw_rate_radps: -0.1,
            ..turn()
        };
        for traj in [turn(), tilted] {
            let (pos_bound, vel_bound) = turn_error_prediction(&traj, 0.005, 120.0);
            for method in METHODS {
                let (err, _) = run_trajectory(&traj, 0.0, 0.005, 24_000, 1, method);
                println!(
                    "turn 200 Hz {method:?} (roll {}): {err:?}; predicted pos {pos_bound:.3e} m, vel {vel_bound:.3e} m/s",
                    traj.roll_rad
                );
                assert!(err.pos_m < 1.25 * pos_bound, "{err:?}");
                assert!(err.vel_mps < 1.25 * vel_bound, "{err:?}");
                assert!(err.yaw_rad < 1e-8, "{err:?}");
                assert!(err.att_rad < 1e-8, "{err:?}");
            }
        }
    }

    #[test]
    fn constant_turn_10hz_matches_analytic() {
        // The same turn at 10 Hz: the residual grows as dt², predicted 2.0 cm and 3.3e-4 m/s.
        let traj = turn();
        let (pos_bound, vel_bound) = turn_error_prediction(&traj, 0.1, 120.0);
        for method in METHODS {
            let (err, _) = run_trajectory(&traj, 0.0, 0.1, 1_200, 4, method);
            println!(
                "turn 10 Hz {method:?}: {err:?}; predicted pos {pos_bound:.3e} m, vel {vel_bound:.3e} m/s"
            );
            assert!(err.pos_m < 1.25 * pos_bound, "{err:?}");
            assert!(err.vel_mps < 1.25 * vel_bound, "{err:?}");
            assert!(err.yaw_rad < 1e-7 && err.att_rad < 1e-7, "{err:?}");
        }
    }

    #[test]
    fn straight_line_is_exact() {
        // No rotation relative to the Earth-fixed tangent frame: the second-order algorithms
        // leave only Earth-rate cross terms and rounding. 30 m/s for 10 min (18 km), 200 Hz.
        let traj = ConstantTurn { speed_mps: 30.0, yaw_rate_radps: 0.0, initial_yaw_rad: 0.7, ..turn() };
        for method in METHODS {
            let (err, _) = run_trajectory(&traj, 0.0, 0.005, 120_000, 1, method);
            println!("straight line 30 m/s, 10 min, {method:?}: {err:?}");
            assert!(err.pos_m < 1e-5 && err.vel_mps < 1e-7 && err.att_rad < 1e-9, "{err:?}");
        }
    }

    #[test]
    fn simple_and_quaternion_methods_agree() {
        // 60 s of a faster, wider drive: 25 m/s, 0.05 rad/s. Near (0°, 0°) so that the
        // coordinates resolve differences far below a nanometre (at 44° one ulp of latitude is
        // 0.7 nm, and the two methods there give bit-identical results).
        let start = Geodetic::from_deg(0.0, 0.0, 50.0);
        let traj = ConstantTurn { start, speed_mps: 25.0, yaw_rate_radps: 0.05, ..turn() };
        let (_, simple) = run_trajectory(&traj, 0.0, 0.005, 12_000, 1, PositionMethod::Simple);
        let (_, quat) = run_trajectory(&traj, 0.0, 0.005, 12_000, 1, PositionMethod::Quaternion);
        let dpos = ned_difference(&simple.pos, &quat.pos).norm();
        let dvel = (simple.vel_n - quat.vel_n).norm();
        let datt = simple.q_bn.angle_to(&quat.q_bn);
        println!("simple vs quaternion after 60 s: pos {dpos:.3e} m, vel {dvel:.3e} m/s, att {datt:.3e} rad");
        assert!(dpos < 1e-9 && dvel < 1e-12 && datt < 1e-13);
    }

    #[test]
    fn split_increments_match_whole_stationary() {
        let dt = 0.005;
        let pos0 = Geodetic::from_deg(44.0, -76.5, 80.0);
        let q0 = euler_to_quaternion(&Vector3::new(0.05, -0.02, 1.2));
        let start = Pva { pos: pos0, vel_n: Vector3::zeros(), q_bn: q0 };
        for method in METHODS {
            let (mut whole, mut split) = (start, start);
            let mut split_prev = stationary_increment(&pos0, &q0, 0.0, dt);
            for k in 1..=12_000 {
                let imu = stationary_increment(&pos0, &q0, k as f64 * dt, dt);
                whole = mechanize(&whole, &imu, &imu, method);
                if k % 7 == 0 {
                    // Split at a varying fraction of the interval, as a GNSS epoch would.
                    let fraction = 0.1 + 0.8 * ((k / 7) % 10) as f64 / 10.0;
                    let (a, b) = imu.split_at(imu.t_s - (1.0 - fraction) * dt);
                    split = mechanize(&split, &split_prev, &a, method);
                    split = mechanize(&split, &a, &b, method);
                    split_prev = b;
                } else {
                    split = mechanize(&split, &split_prev, &imu, method);
                    split_prev = imu;
                }
            }
            let dpos = ned_difference(&whole.pos, &split.pos).norm();
            let dvel = (whole.vel_n - split.vel_n).norm();
            let datt = whole.q_bn.angle_to(&split.q_bn);
            println!("split vs whole {method:?} (1 min, 1714 splits): pos {dpos:.3e} m, vel {dvel:.3e} m/s, att {datt:.3e} rad");
            // Rounding only: the quaternion method re-reads φ, λ from q_n^e at every step
            // (≈ 1e-16 rad ≈ 1 nm each), and the split run has 1714 more steps.
            assert!(dpos < 1e-7 && dvel < 1e-9 && datt < 1e-12);
        }
    }

    #[test]
    fn mechanize_does_not_allocate() {
        let traj = turn();
        let prev = traj.pva(1.0);
        let a = exact_increment(&traj, 0.995, 1.0, 1);
        let b = exact_increment(&traj, 1.0, 1.005, 1);
        let before = alloc_counter::allocations();
        let mut out = prev;
        for method in METHODS {
            for _ in 0..100 {
                out = mechanize(&out, &a, &b, method);
            }
        }
        let after = alloc_counter::allocations();
        assert!(out.pos.is_finite());
        assert_eq!(after - before, 0, "mechanize allocated {} times", after - before);
    }

    #[test]
    fn position_method_serde_names() {
        assert_eq!(PositionMethod::default(), PositionMethod::Quaternion);
        // serde_json is not a dependency of this crate; check the derive through the
        // `Deserialize` of a string via serde's value deserializer.
        use serde::de::value::{Error, StrDeserializer};
        use serde::de::IntoDeserializer;
        use serde::Deserialize;
        let d: StrDeserializer<Error> = "simple".into_deserializer();
        assert_eq!(PositionMethod::deserialize(d), Ok(PositionMethod::Simple));
        let d: StrDeserializer<Error> = "quaternion".into_deserializer();
        assert_eq!(PositionMethod::deserialize(d), Ok(PositionMethod::Quaternion));
    }

    /// A [`Local`] at (`lat`, `lon`) rad, 100 m up, with the WGS-84 Earth rate.
    fn local_at(lat: f64, lon: f64) -> Local {
        Local::new(&Geodetic::new(lat, lon, 100.0), LatTrig::new(lat), WGS84_OMEGA_IE_RADPS)
    }

    /// Known answers of [`propagate_lat_lon`] on every path, with dt = 0 (no Earth rotation:
    /// δq = q(ζ)). A rotation of n by Δλ about the Earth's axis, ζ = Δλ [cos φ, 0, −sin φ]ᵀ,
    /// keeps φ and adds Δλ; one by Δφ about n's east axis, ζ = [0, −Δφ, 0]ᵀ, adds Δφ at λ. Cases: small steps (incremental),
    /// a step of 100° of longitude at 80° and one of 40° of latitude (both fall back: more than
    /// 30°), and steps within 1e-6 rad of the pole (fall back; not across it, see the function's
    /// documentation). Then with the Earth rate:
    /// ζ = ω_ie^n dt, the n frame turning with the Earth, stays put.
    #[test]
    fn lat_lon_steps_have_known_answers_on_every_path() {
        let deg = std::f64::consts::PI / 180.0;
        let half_pi = std::f64::consts::FRAC_PI_2;
        let east = |lat: f64, dlon: f64| Vector3::new(dlon * lat.cos(), 0.0, -dlon * lat.sin());
        let north = |dlat: f64| Vector3::new(0.0, -dlat, 0.0);
        let cases = [
            // (lat, lon, ζ, expected lat, expected lon), rad
            (30.0 * deg, 114.0 * deg, east(30.0 * deg, 1e-4), 30.0 * deg, 114.0 * deg + 1e-4),
            (30.0 * deg, 114.0 * deg, north(-2e-4), 30.0 * deg - 2e-4, 114.0 * deg),
            (80.0 * deg, 10.0 * deg, east(80.0 * deg, 100.0 * deg), 80.0 * deg, 110.0 * deg),
            (20.0 * deg, 10.0 * deg, north(40.0 * deg), 60.0 * deg, 10.0 * deg),
            (half_pi - 1e-7, 0.3, east(half_pi - 1e-7, 0.5), half_pi - 1e-7, 0.8),
            (half_pi - 1e-7, 0.3, north(-2e-3), half_pi - 1e-7 - 2e-3, 0.3),
        ];
        for (lat, lon, zeta, lat1, lon1) in cases {
            let (got_lat, got_lon) = propagate_lat_lon(&local_at(lat, lon), &zeta, 0.0);
            assert!(
                (got_lat - lat1).abs() < 1e-12 && wrap_pi(got_lon - lon1).abs() < 1e-9,
                "from ({lat}, {lon}) by ζ {zeta:?}: ({got_lat}, {got_lon}), expected ({lat1}, {lon1})"
            );
        }
        for lat in [30.0 * deg, half_pi - 1e-7] {
            let dt = 10.0;
            let zeta = omega_ie_n_rate(&LatTrig::new(lat), WGS84_OMEGA_IE_RADPS) * dt;
            let (got_lat, got_lon) = propagate_lat_lon(&local_at(lat, 1.0), &zeta, dt);
            assert!(
                (got_lat - lat).abs() < 1e-12 && (got_lon - 1.0).abs() < 1e-9,
                "{lat}: ({got_lat}, {got_lon})"
            );
        }
    }

    /// [`velocity_update`] at rest (v = 0, C_b^n = I) against its terms computed by hand:
    /// v = Δv + ½ Δθ × Δv + (Δθ_prev × Δv + Δv_prev × Δθ)/12 + g dt, the Earth-rate and
    /// Coriolis terms below 1e-5 m/s for dt = 0.01 s. Each compensation is 4–25 mm/s here, so a
    /// wrong sign or a missing term is seen.
    #[test]
    fn velocity_update_has_its_rotation_and_sculling_terms() {
        let pos = Geodetic::new(0.5, 2.0, 100.0);
        let at0 = Local::new(&pos, LatTrig::new(pos.lat_rad), WGS84_OMEGA_IE_RADPS);
        let g0 = at0.gravity();
        let prev = Pva { pos, vel_n: Vector3::zeros(), q_bn: UnitQuaternion::identity() };
        let dt = 0.01;
        let imu_prev = ImuIncrement {
            t_s: 0.0,
            dt_s: dt,
            dtheta_rad: Vector3::new(0.1, 0.0, 0.0),
            dvel_mps: Vector3::new(0.0, 0.0, 0.3),
        };
        let imu_cur = ImuIncrement {
            t_s: dt,
            dt_s: dt,
            dtheta_rad: Vector3::new(0.0, 0.0, 0.05),
            dvel_mps: Vector3::new(0.0, 1.0, 0.0),
        };
        let (dth, dv) = (imu_cur.dtheta_rad, imu_cur.dvel_mps);
        let rotation = 0.5 * dth.cross(&dv); // (−0.025, 0, 0)
        let sculling = (imu_prev.dtheta_rad.cross(&dv) + imu_prev.dvel_mps.cross(&dth)) / 12.0; // (0, 0, 1/120)
        let expected = dv + rotation + sculling + Vector3::new(0.0, 0.0, g0 * dt);
        let got = velocity_update(&prev, &at0, g0, &Matrix3::identity(), &imu_prev, &imu_cur);
        assert!((got - expected).norm() < 1e-5, "{got:?} vs {expected:?}");
    }

    /// [`position_update_simple`] over a 10 km step due north at 45° (100 m/s for 100 s, 100 m
    /// up) against the meridian arc: φ₁ with ∫_{φ₀}^{φ₁} (R_M(φ) + h) dφ = 10 km, R_M from the
    /// WGS-84 constants, integrated by Simpson's rule. The method's mid-point radius (R_M at the
    /// predicted mid-latitude) is within 1 mm here; R_M taken at the start instead moves φ₁ by
    /// 7.9 cm, at the wrong side of the start by 15.8 cm.
    #[test]
    fn the_simple_position_update_follows_the_meridian_arc() {
        use crate::earth::{WGS84_A_M, WGS84_E2};
        let r_m = |lat: f64| WGS84_A_M * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * lat.sin().powi(2)).powf(1.5);
        let (lat0, h, dist) = (45f64.to_radians(), 100.0, 10_000.0);
        let arc = |lat1: f64| {
            let n = 200;
            let step = (lat1 - lat0) / n as f64;
            let f = |i: usize| r_m(lat0 + step * i as f64) + h;
            let inner: f64 = (1..n).map(|i| if i % 2 == 1 { 4.0 * f(i) } else { 2.0 * f(i) }).sum();
            (f(0) + inner + f(n)) * step / 3.0
        };
        // Newton on the arc length (d arc / d φ₁ = R_M(φ₁) + h).
        let mut lat1 = lat0 + dist / (r_m(lat0) + h);
        for _ in 0..5 {
            lat1 -= (arc(lat1) - dist) / (r_m(lat1) + h);
        }
        let pos = Geodetic::new(lat0, 0.3, h);
        let vel = Vector3::new(100.0, 0.0, 0.0);
        let prev = Pva { pos, vel_n: vel, q_bn: UnitQuaternion::identity() };
        let at0 = Local::new(&pos, LatTrig::new(lat0), WGS84_OMEGA_IE_RADPS);
        let got = position_update_simple(&prev, &at0, &vel, 100.0);
        let err_m = (got.lat_rad - lat1) * (r_m(lat1) + h);
        assert!(err_m.abs() < 1e-3, "{err_m} m along the meridian");
        assert_eq!((got.lon_rad, got.h_m), (0.3, h));
    }
}

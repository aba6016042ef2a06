//! The time derivative of the body-frame velocity, a^b = d(C_n^b v^n)/dt, from the IMU's
//! compensated specific force and the nominal state, with its partial derivatives in the
//! error-state convention of the core (x_true = x̂ ⊕ δx, C_true = exp(φ×) Ĉ). Used by the
//! odometer's time-offset state (`crate::odometer`), which predicts the speed a time τ away.
//!
//! # Model
//!
//! With Ċ_n^b = −(ω_nb^b×) C_n^b and the velocity equation of the mechanization (SPEC §2,
//! paper eq. 18; Shin 2005 eq. 2.48) v̇^n = C_b^n f^b + g^n − (2ω_ie^n + ω_en^n) × v^n:
//!
//! > a^b = v̇^b = f^b + C_n^b (g^n − ω_c^n × v^n) − ω_nb^b × v^b,
//! > v^b = C_n^b v^n, ω_c^n = 2ω_ie^n + ω_en^n, ω_nb^b = ω_ib^b − C_n^b ω_in^n,
//!
//! f^b = (f̃ − b_a) ⊘ (1 + s_a) and ω_ib^b = (ω̃ − b_g) ⊘ (1 + s_g) the last interval's
//! compensated increments ([`InsState::f_ib_b`], [`InsState::omega_ib_b`]).
//!
//! # Jacobian
//!
//! For an n-frame vector a, C_n^b,true a ≈ Ĉᵀ a + Ĉᵀ (a×) φ; write w = g^n − ω_c × v^n,
//! D = ∂ω_en^n/∂v^n ([`d_omega_in_d_vel`]), and use −ω_nb × v^b = v^b × ω_nb:
//!
//! - ∂a/∂δv = −Ĉᵀ ((ω_c×) − (v^n×) D) − (ω_nb×) Ĉᵀ − (v^b×) Ĉᵀ D;
//! - ∂a/∂φ = Ĉᵀ (w×) − (v^b×) Ĉᵀ (ω_in×) − (ω_nb×) Ĉᵀ (v^n×);
//! - ∂a/∂δb_g = (v^b×) diag(−1/(1+s_g)), ∂a/∂δs_g = (v^b×) diag(−ω_i/(1+s_g,i));
//! - ∂a/∂δb_a = diag(−1/(1+s_a)), ∂a/∂δs_a = diag(−f_i/(1+s_a,i));
//! - ∂a/∂δr = −(∂γ/∂h) Ĉᵀ e_D e_Dᵀ (δr_D is down, g^n = γ(h) e_D;
//!   [`gravity_height_derivative`], ≈ −3.1·10⁻⁶ s⁻²).
//!
//! The latitude dependence of γ, ω_ie and ω_en (≤ 10⁻⁸ s⁻² per metre) is neglected.

use crate::nhc::gyro_partials;
use ins_models::earth::{d_omega_in_d_vel, gravity_height_derivative, gravity_n, omega_en_n, omega_ie_n};
use ins_models::rotation::skew;
use ins_models::state::InsState;
use nalgebra::{Matrix3, Vector3};

/// a^b and its partials (module docs), each premultiplied by a fixed rotation C (the mount
/// C_b^v for the odometer: a^v = C_b^v a^b).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct BodyAcceleration {
    /// C a^b (m/s²).
    pub(crate) a: Vector3<f64>,
    /// C ∂a^b/∂δv^n.
    pub(crate) d_vel: Matrix3<f64>,
    /// C ∂a^b/∂φ.
    pub(crate) d_att: Matrix3<f64>,
    /// C ∂a^b/∂δb_g.
    pub(crate) d_bg: Matrix3<f64>,
    /// C ∂a^b/∂δs_g.
    pub(crate) d_sg: Matrix3<f64>,
    /// C ∂a^b/∂δb_a.
    pub(crate) d_ba: Matrix3<f64>,
    /// C ∂a^b/∂δs_a.
    pub(crate) d_sa: Matrix3<f64>,
    /// C ∂a^b/∂δr (only its D column is nonzero).
    pub(crate) d_pos: Matrix3<f64>,
}

impl BodyAcceleration {
    /// Evaluates a^b at `x`, rotated by `c` (module docs).
    pub(crate) fn at(x: &InsState, c: &Matrix3<f64>) -> Self {
        let c_nb = x.c_bn().transpose();
        let v_n = x.pva.vel_n;
        let w_ie = omega_ie_n(x.pva.pos.lat_rad);
        let w_en = omega_en_n(&x.pva.pos, &v_n);
        let w_in = w_ie + w_en;
        let w_c = 2.0 * w_ie + w_en;
        let w = gravity_n(&x.pva.pos) - w_c.cross(&v_n);
        let v_b = c_nb * v_n;
        let w_nb = x.omega_ib_b() - c_nb * w_in;
        let f_b = x.f_ib_b();
        let a = f_b + c_nb * w - w_nb.cross(&v_b);
        let d = d_omega_in_d_vel(&x.pva.pos);
        let (vbx, wnbx) = (skew(&v_b), skew(&w_nb));
        let d_vel = -c_nb * (skew(&w_c) - skew(&v_n) * d) - wnbx * c_nb - vbx * c_nb * d;
        let d_att = c_nb * skew(&w) - vbx * c_nb * skew(&w_in) - wnbx * c_nb * skew(&v_n);
        let (db, ds) = gyro_partials(x);
        let d_bg = vbx * Matrix3::from_diagonal(&db);
        let d_sg = vbx * Matrix3::from_diagonal(&ds);
        let one_sa = Vector3::repeat(1.0) + x.imu_errors.accel_scale;
        let d_ba = Matrix3::from_diagonal(&(-one_sa.map(|s| 1.0 / s)));
        let d_sa = Matrix3::from_diagonal(&(-f_b.component_div(&one_sa)));
        let mut d_pos = Matrix3::zeros();
        d_pos.set_column(2, &(c_nb.column(2) * -gravity_height_derivative(x.pva.pos.lat_rad, x.pva.pos.h_m)));
        Self {
            a: c * a,
            d_vel: c * d_vel,
            d_att: c * d_att,
            d_bg: c * d_bg,
            d_sg: c * d_sg,
            d_ba: c * d_ba,
            d_sa: c * d_sa,
            d_pos: c * d_pos,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nhc::tests::level_state;

    #[test]
    fn level_and_straight_it_is_the_forward_specific_force() {
        // Level, heading north at 10 m/s, no rotation, 1.2 m/s² forward: a^b ≈ (1.2, 0, 0) up
        // to the Coriolis and transport-rate terms (≈ 10⁻³ m/s²) and gravity against the
        // (zero) vertical specific force.
        let (_, mut x) = level_state(Vector3::new(10.0, 0.0, 0.0), 0.0, Vector3::zeros());
        x.imu_raw.dvel_mps =
            Vector3::new(1.2, 0.0, -ins_models::earth::gravity(x.pva.pos.lat_rad, x.pva.pos.h_m))
                * x.imu_raw.dt_s;
        let a = BodyAcceleration::at(&x, &Matrix3::identity()).a;
        assert!((a.x - 1.2).abs() < 2e-3 && a.y.abs() < 2e-3 && a.z.abs() < 2e-3, "{a}");
    }
}

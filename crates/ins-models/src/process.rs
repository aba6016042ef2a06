//! The INS error-state process model (SPEC §3, paper eq. 1, 5–7): the nominal state is
//! propagated by the strapdown mechanization, the error state by Φ ≈ I + F·dt with F the
//! linearised mechanization in the phi-angle form (Shin 2005 §2.2; Groves 2013 §14.2), and the
//! noise by Q = G Q_c Gᵀ dt (the filter applies the trapezoid rule).
//!
//! With the framework's convention x_true = x̂ ⊕ δx (δr = D_R(r_true − r̂), δv = v_true − v̂,
//! C_true = exp(φ×) Ĉ, δb = b_true − b̂), the blocks of F are, with f^n = C_b^n f^b,
//! ω_in^n = ω_ie^n + ω_en^n, R_M, R_N, φ the latitude, h the height:
//!
//! - F_rr, F_rv = I, F_vr, F_vv: position/velocity coupling through the Earth model (below);
//! - F_vφ = −(f^n ×), F_v,ba = −C_b^n, F_v,sa = −C_b^n diag(f^b);
//! - F_φr, F_φv: the derivative of ω_in^n with respect to position and velocity, negated
//!   (the attitude error grows as −δω_in^n … with δω_in^n computed minus true);
//! - F_φφ = −(ω_in^n ×), F_φ,bg = −C_b^n, F_φ,sg = −C_b^n diag(ω_ib^b);
//! - Gauss–Markov blocks: −I/τ.

use crate::adaptive_q::{QBlock, QScale};
use crate::mechanization::{mechanize_at, EarthAt, PositionMethod};
use crate::rotation::skew;
use crate::state::{ExtraProcess, ExtraStates, InsState};
use crate::types::ImuIncrement;
use estimator_core::{BlockId, IntervalInput, ProcessError, ProcessModel, StateLayout, Transition};
use nalgebra::{DMatrix, Matrix3, Vector3};

impl IntervalInput for ImuIncrement {
    fn end_time(&self) -> f64 {
        self.t_s
    }
    fn start_time(&self) -> f64 {
        self.t_s - self.dt_s
    }
    fn split_at(&self, t_s: f64) -> (Self, Self) {
        ImuIncrement::split_at(self, t_s)
    }
}

/// IMU noise model in SI units, per axis (x, y, z of the body frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuNoise {
    /// Angular random walk (rad/√s).
    pub arw_rad_per_sqrt_s: Vector3<f64>,
    /// Velocity random walk (m/s/√s).
    pub vrw_mps_per_sqrt_s: Vector3<f64>,
    /// Steady-state 1σ of the gyro bias Gauss–Markov process (rad/s).
    pub gyro_bias_std_radps: Vector3<f64>,
    /// Steady-state 1σ of the accelerometer bias (m/s²).
    pub accel_bias_std_mps2: Vector3<f64>,
    /// Steady-state 1σ of the gyro scale factor (-).
    pub gyro_scale_std: Vector3<f64>,
    /// Steady-state 1σ of the accelerometer scale factor (-).
    pub accel_scale_std: Vector3<f64>,
    /// Correlation time of the gyro bias (s).
    pub gyro_bias_corr_time_s: f64,
    /// Correlation time of the accelerometer bias (s).
    pub accel_bias_corr_time_s: f64,
    /// Correlation time of the gyro scale factor (s).
    pub gyro_scale_corr_time_s: f64,
    /// Correlation time of the accelerometer scale factor (s).
    pub accel_scale_corr_time_s: f64,
}

impl ImuNoise {
    /// Checks that every parameter is finite, non-negative, and the correlation times positive.
    pub fn validate(&self) -> Result<(), String> {
        let vecs = [
            ("arw", self.arw_rad_per_sqrt_s),
            ("vrw", self.vrw_mps_per_sqrt_s),
            ("gyro_bias_std", self.gyro_bias_std_radps),
            ("accel_bias_std", self.accel_bias_std_mps2),
            ("gyro_scale_std", self.gyro_scale_std),
            ("accel_scale_std", self.accel_scale_std),
        ];
        for (name, v) in vecs {
            if v.iter().any(|x| !x.is_finite() || *x < 0.0) {
                return Err(format!("IMU noise '{name}' must be finite and ≥ 0, got {v:?}"));
            }
        }
        for (name, t) in [
            ("gyro_bias_corr_time", self.gyro_bias_corr_time_s),
            ("accel_bias_corr_time", self.accel_bias_corr_time_s),
            ("gyro_scale_corr_time", self.gyro_scale_corr_time_s),
            ("accel_scale_corr_time", self.accel_scale_corr_time_s),
        ] {
            if !(t.is_finite() && t > 0.0) {
                return Err(format!("IMU noise '{name}' must be > 0 s, got {t}"));
            }
        }
        Ok(())
    }
}

/// The INS process model: mechanization + error-state linearisation.
#[derive(Debug, Clone)]
pub struct InsProcess {
    /// IMU noise.
    pub noise: ImuNoise,
    /// Position update method of the mechanization.
    pub method: PositionMethod,
    offsets: Offsets,
    extra: Vec<(usize, usize, ExtraProcess)>,
    /// The Gauss–Markov extra blocks, whose nominal values decay between epochs
    /// ([`ExtraProcess::mean_factor`]).
    decaying: Vec<(BlockId, ExtraProcess)>,
    /// Adapted scales of Q's noise blocks (`imu_model.adaptive_q`), None: Q as `noise` gives it.
    q_scale: Option<QScale>,
}

#[derive(Debug, Clone, Copy)]
struct Offsets {
    pos: usize,
    vel: usize,
    att: usize,
    bg: Option<usize>,
    ba: Option<usize>,
    sg: Option<usize>,
    sa: Option<usize>,
}

impl InsProcess {
    /// A process model for the INS blocks of `layout` (found by name) and the extra blocks of
    /// `extra` (plug-in owned blocks, propagated by their [`ExtraProcess`]).
    pub fn with_extra(
        noise: ImuNoise,
        method: PositionMethod,
        layout: &StateLayout,
        extra: &ExtraStates,
    ) -> Result<Self, String> {
        let mut p = Self::new(noise, method, layout)?;
        for (spec, id) in extra.specs.iter().zip(&extra.ids) {
            spec.process.validate().map_err(|e| format!("state block '{}': {e}", spec.name))?;
            p.extra.push((layout.offset(*id), layout.block(*id).dim, spec.process));
            if matches!(spec.process, ExtraProcess::GaussMarkov { .. }) {
                p.decaying.push((*id, spec.process));
            }
        }
        Ok(p)
    }

    /// A process model for the INS blocks of `layout` (found by name).
    pub fn new(noise: ImuNoise, method: PositionMethod, layout: &StateLayout) -> Result<Self, String> {
        noise.validate()?;
        let b = crate::state::InsBlocks::find(layout).map_err(|e| e.to_string())?;
        let off = |id: BlockId| layout.offset(id);
        Ok(Self {
            noise,
            method,
            offsets: Offsets {
                pos: off(b.pos),
                vel: off(b.vel),
                att: off(b.att),
                bg: b.gyro_bias.map(off),
                ba: b.accel_bias.map(off),
                sg: b.gyro_scale.map(off),
                sa: b.accel_scale.map(off),
            },
            extra: Vec::new(),
            decaying: Vec::new(),
            q_scale: None,
        })
    }

    /// The model with each noise block of Q multiplied by its scale in `scale`, read at every
    /// propagation (written by [`crate::adaptive_q::AdaptiveQ`]): Q = Σ_b s_b Q_b, the
    /// variance of each white or Gauss–Markov driver times s_b (σ_b → √s_b σ_b). With
    /// positive scales Q stays positive semi-definite.
    ///
    /// ```
    /// # use ins_models::{adaptive_q::{QBlock, QScale}, mechanization::PositionMethod, process::InsProcess};
    /// # use ins_models::state::{ImuErrorBlocks, InsBlocks};
    /// # let mut layout = estimator_core::StateLayout::new();
    /// # InsBlocks::add_to(&mut layout, ImuErrorBlocks { biases: true, scale_factors: false }).unwrap();
    /// # use nalgebra::Vector3;
    /// # let v = Vector3::repeat(1e-3);
    /// # let noise = ins_models::process::ImuNoise {
    /// #     arw_rad_per_sqrt_s: v, vrw_mps_per_sqrt_s: v, gyro_bias_std_radps: v, accel_bias_std_mps2: v,
    /// #     gyro_scale_std: v, accel_scale_std: v, gyro_bias_corr_time_s: 3600.0,
    /// #     accel_bias_corr_time_s: 3600.0, gyro_scale_corr_time_s: 3600.0, accel_scale_corr_time_s: 3600.0,
    /// # };
    /// let scale = QScale::default();
    /// let p = InsProcess::new(noise, PositionMethod::Quaternion, &layout).unwrap().with_q_scale(scale.clone());
    /// scale.set(QBlock::GyroBias, 4.0);
    /// assert_eq!(p.scaled_noise().gyro_bias_std_radps, noise.gyro_bias_std_radps * 2.0);
    /// ```
    pub fn with_q_scale(mut self, scale: QScale) -> Self {
        self.q_scale = Some(scale);
        self
    }

    /// The noise the next propagation uses: `noise` with the adapted Q scales applied.
    pub fn scaled_noise(&self) -> ImuNoise {
        let Some(s) = &self.q_scale else { return self.noise };
        let f = |b: QBlock| s.get(b).sqrt();
        let n = self.noise;
        ImuNoise {
            arw_rad_per_sqrt_s: n.arw_rad_per_sqrt_s * f(QBlock::Attitude),
            vrw_mps_per_sqrt_s: n.vrw_mps_per_sqrt_s * f(QBlock::Velocity),
            gyro_bias_std_radps: n.gyro_bias_std_radps * f(QBlock::GyroBias),
            accel_bias_std_mps2: n.accel_bias_std_mps2 * f(QBlock::AccelBias),
            gyro_scale_std: n.gyro_scale_std * f(QBlock::GyroScale),
            accel_scale_std: n.accel_scale_std * f(QBlock::AccelScale),
            ..n
        }
    }

    /// Writes the continuous-time F (without the identity) scaled by dt into Φ = I + F dt, and
    /// Q = G Q_c Gᵀ dt, evaluated at the state before the step (as KF-GINS does) with the
    /// compensated rates of the current interval. `e0` is the Earth model at the state's
    /// position and `c_bn` its C_b^n (both shared with the mechanization of the same epoch).
    #[allow(clippy::too_many_arguments)]
    fn linearize(
        &self,
        x: &InsState,
        e0: &EarthAt,
        c_bn: &Matrix3<f64>,
        omega_b: &Vector3<f64>,
        f_b: &Vector3<f64>,
        dt: f64,
        out: &mut Transition,
    ) {
        let o = self.offsets;
        let pos = &x.pva.pos;
        let v = &x.pva.vel_n;
        let c_bn = *c_bn;
        let (rm, rn) = (e0.rm, e0.rn);
        let (rmh, rnh) = (rm + pos.h_m, rn + pos.h_m);
        let (sl, cl) = (e0.trig.sin, e0.trig.cos);
        let tl = sl / cl;
        let we = e0.we;
        let g = e0.g;
        let (vn, ve, vd) = (v.x, v.y, v.z);
        // The reciprocals of R_M + h, R_N + h and cos²φ, once (F only enters the covariance;
        // x·(1/y) differs from x/y by rounding).
        let (irm, irn) = (1.0 / rmh, 1.0 / rnh);
        let k = irm * irn / (cl * cl); // 1/((R_M + h)(R_N + h) cos²φ)
        let ve_tl_irn = ve * tl * irn;
        let w_in = Vector3::new(we * cl + ve * irn, -vn * irm, -we * sl - ve_tl_irn);

        // F_rr: d(δr)/dt from the position error (Shin 2005 eq. 2.44 in NED metres).
        let f_rr =
            Matrix3::new(-vd * irm, 0.0, vn * irm, ve_tl_irn, -(vd + vn * tl) * irn, ve * irn, 0.0, 0.0, 0.0);
        // F_vr: velocity error from the position error (Coriolis, transport, gravity gradient).
        let f_vr = Matrix3::new(
            -2.0 * ve * we * cl * irm - ve * ve * k,
            0.0,
            vn * vd * irm * irm - ve * ve * tl * irn * irn,
            2.0 * we * (vn * cl - vd * sl) * irm + vn * ve * k,
            0.0,
            (ve * vd + vn * ve * tl) * irn * irn,
            2.0 * we * ve * sl * irm,
            0.0,
            -ve * ve * irn * irn - vn * vn * irm * irm + 2.0 * g / ((rm * rn).sqrt() + pos.h_m),
        );
        // F_vv: −(2ω_ie + ω_en)× and the derivative of ω_en with respect to v.
        let f_vv = Matrix3::new(
            vd * irm,
            -2.0 * (we * sl + ve_tl_irn),
            vn * irm,
            2.0 * we * sl + ve_tl_irn,
            (vd + vn * tl) * irn,
            2.0 * we * cl + ve * irn,
            -2.0 * vn * irm,
            -2.0 * (we * cl + ve * irn),
            0.0,
        );
        // ∂ω_in^n/∂δr and ∂ω_in^n/∂δv (earth::d_omega_in_d_pos and d_omega_in_d_vel, Shin 2005
        // eq. 2.49, here from the shared trigonometry); the attitude error sees −these, since
        // δω_in is computed − true while δr, δv are true − computed.
        let d_win_dr = Matrix3::new(
            -we * sl * irm,
            0.0,
            ve * irn * irn,
            0.0,
            0.0,
            -vn * irm * irm,
            -we * cl * irm - ve * k,
            0.0,
            -ve * tl * irn * irn,
        );
        let d_win_dv = Matrix3::new(0.0, irn, 0.0, -irm, 0.0, 0.0, 0.0, -tl * irn, 0.0);
        let f_n = c_bn * f_b;

        let jac = Jacobian {
            f_rr,
            f_vr,
            f_vv,
            f_n,
            d_win_dr,
            d_win_dv,
            w_in,
            c_bn,
            omega_b: *omega_b,
            f_b: *f_b,
            dt,
        };
        // One call site of `write_blocks` (it is inlined): the adapted noise only when asked.
        let scaled;
        let noise = match &self.q_scale {
            None => &self.noise,
            Some(_) => {
                scaled = self.scaled_noise();
                &scaled
            }
        };
        write_blocks(o, noise, &jac, out);
        for &(o, dim, process) in &self.extra {
            process.write(&mut out.phi, &mut out.q, o..o + dim, dt);
        }
        out.dt_s = dt;
    }

    /// Continuous-time F of the error state at `x` for the compensated rates (for tests and
    /// analysis; allocates).
    pub fn f_matrix(
        &self,
        x: &InsState,
        omega_b: &Vector3<f64>,
        f_b: &Vector3<f64>,
        n: usize,
    ) -> DMatrix<f64> {
        let mut tr = Transition::new(n);
        let c_bn = x.pva.q_bn.to_rotation_matrix().into_inner();
        self.linearize(
            x,
            &EarthAt::new(&x.pva.pos).with_earth_rate(x.earth_rate_radps),
            &c_bn,
            omega_b,
            f_b,
            1.0,
            &mut tr,
        );
        tr.phi - DMatrix::identity(n, n)
    }
}

/// The blocks of F at one epoch and the inputs of Q (see [`InsProcess::linearize`]).
struct Jacobian {
    f_rr: Matrix3<f64>,
    f_vr: Matrix3<f64>,
    f_vv: Matrix3<f64>,
    /// f^n = C_b^n f^b.
    f_n: Vector3<f64>,
    /// ∂ω_in^n/∂δr and ∂ω_in^n/∂δv.
    d_win_dr: Matrix3<f64>,
    d_win_dv: Matrix3<f64>,
    /// ω_in^n.
    w_in: Vector3<f64>,
    c_bn: Matrix3<f64>,
    omega_b: Vector3<f64>,
    f_b: Vector3<f64>,
    dt: f64,
}

/// Writes Φ = I + F dt and Q = G Q_c Gᵀ dt of `j` into `out` for the blocks at `o`.
#[inline(always)]
fn write_blocks(o: Offsets, n: &ImuNoise, j: &Jacobian, out: &mut Transition) {
    let Jacobian { f_rr, f_vr, f_vv, f_n, d_win_dr, d_win_dv, w_in, c_bn, dt, .. } = *j;
    let (omega_b, f_b) = (&j.omega_b, &j.f_b);
    // Every entry written below is written exactly once per call, and the others never
    // change from the identity (Φ) or zero (Q) they were created with: each block's
    // entries that can be nonzero are set to I·[r = c] + F dt, and its structural zeros
    // (entries of F that are the literal 0, e.g. F_rr's third row, the diagonals of the
    // skew blocks) are not written at all, their 1 + 0·dt or 0 + 0·dt being what Φ
    // already holds. (Precondition: `out` was created by `Transition::new` for this
    // layout and only this model writes it — the filter guarantees both.)
    const ALL: [(usize, usize); 9] = [(0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (2, 1), (0, 2), (1, 2), (2, 2)];
    const DIAG: [(usize, usize); 3] = [(0, 0), (1, 1), (2, 2)];
    const OFF_DIAG: [(usize, usize); 6] = [(1, 0), (2, 0), (0, 1), (2, 1), (0, 2), (1, 2)];
    let mut phi = Blocks::new(&mut out.phi);
    phi.put(o.pos, o.pos, &f_rr, dt, [(0, 0), (1, 0), (1, 1), (0, 2), (1, 2)]);
    phi.put(o.pos, o.vel, &Matrix3::identity(), dt, DIAG);
    phi.put(o.vel, o.pos, &f_vr, dt, [(0, 0), (1, 0), (2, 0), (0, 2), (1, 2), (2, 2)]);
    phi.put(o.vel, o.vel, &f_vv, dt, [(0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (2, 1), (0, 2), (1, 2)]);
    phi.put(o.vel, o.att, &(-skew(&f_n)), dt, OFF_DIAG);
    phi.put(o.att, o.pos, &(-d_win_dr), dt, [(0, 0), (2, 0), (0, 2), (1, 2), (2, 2)]);
    phi.put(o.att, o.vel, &(-d_win_dv), dt, [(1, 0), (0, 1), (2, 1)]);
    phi.put(o.att, o.att, &(-skew(&w_in)), dt, OFF_DIAG);
    // Gauss–Markov blocks −I/τ: Φ = I − I dt/τ.
    let put_gm =
        |phi: &mut Blocks, b: usize, tau: f64| phi.put_diag(b, &Vector3::repeat(1.0 + (-1.0 / tau) * dt));
    if let Some(bg) = o.bg {
        phi.put(o.att, bg, &(-c_bn), dt, ALL);
        put_gm(&mut phi, bg, n.gyro_bias_corr_time_s);
    }
    if let Some(ba) = o.ba {
        phi.put(o.vel, ba, &(-c_bn), dt, ALL);
        put_gm(&mut phi, ba, n.accel_bias_corr_time_s);
    }
    if let Some(sg) = o.sg {
        phi.put(o.att, sg, &neg_scale_columns(&c_bn, omega_b), dt, ALL);
        put_gm(&mut phi, sg, n.gyro_scale_corr_time_s);
    }
    if let Some(sa) = o.sa {
        phi.put(o.vel, sa, &neg_scale_columns(&c_bn, f_b), dt, ALL);
        put_gm(&mut phi, sa, n.accel_scale_corr_time_s);
    }

    // Q = G Q_c Gᵀ dt: white noise on v and φ through C_b^n, Gauss–Markov drivers 2σ²/τ.
    let mut q = Blocks::new(&mut out.q);
    let rot = |d: &Vector3<f64>| rotate_diagonal(&c_bn, &d.component_mul(d));
    q.put_q(o.vel, &rot(&n.vrw_mps_per_sqrt_s), dt);
    q.put_q(o.att, &rot(&n.arw_rad_per_sqrt_s), dt);
    let gm = |s: &Vector3<f64>, tau: f64| s.component_mul(s) * (2.0 / tau) * dt;
    if let Some(bg) = o.bg {
        q.put_diag(bg, &gm(&n.gyro_bias_std_radps, n.gyro_bias_corr_time_s));
    }
    if let Some(ba) = o.ba {
        q.put_diag(ba, &gm(&n.accel_bias_std_mps2, n.accel_bias_corr_time_s));
    }
    if let Some(sg) = o.sg {
        q.put_diag(sg, &gm(&n.gyro_scale_std, n.gyro_scale_corr_time_s));
    }
    if let Some(sa) = o.sa {
        q.put_diag(sa, &gm(&n.accel_scale_std, n.accel_scale_corr_time_s));
    }
}

/// −C diag(d) (column j of C scaled by −d_j).
#[inline(always)]
fn neg_scale_columns(c: &Matrix3<f64>, d: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| -c[(i, j)] * d[j])
}

/// C diag(d) Cᵀ, entry (i, j) = Σ_k (c_ik d_k) c_jk summed in the order k = 0, 1, 2 (the
/// rounding of the product of the three matrices, without the products with zero).
#[inline(always)]
fn rotate_diagonal(c: &Matrix3<f64>, d: &Vector3<f64>) -> Matrix3<f64> {
    let cd = Matrix3::from_fn(|i, k| c[(i, k)] * d[k]);
    Matrix3::from_fn(|i, j| cd[(i, 0)] * c[(j, 0)] + cd[(i, 1)] * c[(j, 1)] + cd[(i, 2)] * c[(j, 2)])
}

/// A square column-major matrix (Φ or Q) for writing 3×3 blocks: the size is checked once
/// when it is made, each block by two comparisons, and the nine entries are then written
/// without further bounds checks.
struct Blocks<'a> {
    s: &'a mut [f64],
    n: usize,
}

impl<'a> Blocks<'a> {
    /// The n×n matrix `m`.
    #[inline(always)]
    fn new(m: &'a mut DMatrix<f64>) -> Self {
        let n = m.nrows();
        assert_eq!(m.ncols(), n, "Φ and Q are square");
        let s = m.as_mut_slice();
        assert_eq!(s.len(), n * n);
        Self { s, n }
    }

    /// Sets the entries `at` = [(i, j), …] of the 3×3 block at rows `r..r + 3`, columns
    /// `c..c + 3` to `f(i, j)`, leaving the block's other entries as they are.
    #[inline(always)]
    fn set<const K: usize>(
        &mut self,
        r: usize,
        c: usize,
        at: [(usize, usize); K],
        f: impl Fn(usize, usize) -> f64,
    ) {
        let n = self.n;
        assert!(n >= 3 && r <= n - 3 && c <= n - 3, "3×3 block at ({r}, {c}) outside the {n}×{n} matrix");
        for (i, j) in at {
            // (Constant after inlining: the entries are literals.)
            assert!(i < 3 && j < 3);
            let k = (c + j) * n + r + i;
            // SAFETY: r + i < n and c + j < n (r, c ≤ n − 3 and i, j < 3 asserted above), so
            // k < (c + j + 1) n ≤ n² = self.s.len() (checked in `new`).
            unsafe { *self.s.get_unchecked_mut(k) = f(i, j) };
        }
    }

    /// Sets the entries `at` of the block at (`r`, `c`) of Φ to I·[r = c] + `m`·dt. (`0.0 + x`
    /// rather than `x` keeps the zeros positive, as the identity's zeros were.)
    #[inline(always)]
    fn put<const K: usize>(
        &mut self,
        r: usize,
        c: usize,
        m: &Matrix3<f64>,
        dt: f64,
        at: [(usize, usize); K],
    ) {
        let diag = if r == c { 1.0 } else { 0.0 };
        self.set(r, c, at, |i, j| (if i == j { diag } else { 0.0 }) + m[(i, j)] * dt);
    }

    /// Sets the diagonal of the block at (`b`, `b`) to `d` (its off-diagonal entries stay
    /// the zeros they are).
    #[inline(always)]
    fn put_diag(&mut self, b: usize, d: &Vector3<f64>) {
        self.set(b, b, [(0, 0), (1, 1), (2, 2)], |i, _| d[i]);
    }

    /// Sets the diagonal block at (`b`, `b`) of Q to `m`·dt.
    #[inline(always)]
    fn put_q(&mut self, b: usize, m: &Matrix3<f64>, dt: f64) {
        self.set(b, b, [(0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (2, 1), (0, 2), (1, 2), (2, 2)], |i, j| {
            m[(i, j)] * dt
        });
    }
}

impl ProcessModel<InsState> for InsProcess {
    type Input = ImuIncrement;

    fn propagate(
        &mut self,
        x: &mut InsState,
        raw: &ImuIncrement,
        out: &mut Transition,
    ) -> Result<(), ProcessError> {
        let dt = raw.dt_s;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ProcessError::Input(format!(
                "IMU interval ending at {:.6} s has dt = {dt} s",
                raw.t_s
            )));
        }
        if !(raw.dtheta_rad.iter().chain(raw.dvel_mps.iter()).all(|v| v.is_finite())) {
            return Err(ProcessError::Input(format!("IMU sample at {:.6} s is not finite", raw.t_s)));
        }
        let cur = x.imu_errors.compensate(raw);
        let omega_b = cur.omega_radps();
        let f_b = cur.specific_force_mps2();
        // The Earth model (sin φ, cos φ, R_M, R_N, γ) and C_b^n once for both (the same state
        // at t_{k−1}).
        let e0 = EarthAt::new(&x.pva.pos).with_earth_rate(x.earth_rate_radps);
        let c_bn = x.pva.q_bn.to_rotation_matrix().into_inner();
        self.linearize(x, &e0, &c_bn, &omega_b, &f_b, dt, out);
        x.pva = mechanize_at(&x.pva, &e0, &c_bn, &x.imu_prev, &cur, self.method);
        x.imu_prev = cur;
        x.imu_raw = *raw;
        x.t_s = raw.t_s;
        for &(id, process) in &self.decaying {
            let f = process.mean_factor(dt);
            if let Some(i) = x.extra.ids.iter().position(|b| *b == id) {
                x.extra.values[i].iter_mut().for_each(|v| *v *= f);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::euler_to_dcm;

    /// The INS run in reverse time (`InsState::reversed_time`, the increments reversed with
    /// Δθ ↦ −Δθ) retraces a one-minute turning drive from its end back to its start; with the
    /// Earth rate left positive it does not (the negative control).
    #[test]
    fn reverse_time_mechanization_retraces_the_drive() {
        use crate::earth::ned_difference;
        use crate::kinematics::{exact_increment, ConstantTurn, Trajectory};
        use crate::state::{ImuErrorBlocks, ImuErrors, InsBlocks, InsState};
        use crate::types::Geodetic;
        use estimator_core::ProcessModel;
        let traj = ConstantTurn::level(Geodetic::from_deg(44.2, -76.5, 90.0), 15.0, 0.05, 0.3);
        let (dt, steps) = (0.01, 6000);
        let inc: Vec<_> = (1..=steps)
            .map(|k| exact_increment(&traj, f64::from(k - 1) * dt, f64::from(k) * dt, 2))
            .collect();
        let mut layout = estimator_core::StateLayout::new();
        let blocks =
            InsBlocks::add_to(&mut layout, ImuErrorBlocks { biases: true, scale_factors: false }).unwrap();
        let v = Vector3::repeat(1e-3);
        let noise = ImuNoise {
            arw_rad_per_sqrt_s: v,
            vrw_mps_per_sqrt_s: v,
            gyro_bias_std_radps: v,
            accel_bias_std_mps2: v,
            gyro_scale_std: v,
            accel_scale_std: v,
            gyro_bias_corr_time_s: 3600.0,
            accel_bias_corr_time_s: 3600.0,
            gyro_scale_corr_time_s: 3600.0,
            accel_scale_corr_time_s: 3600.0,
        };
        let mut process = InsProcess::new(noise, PositionMethod::Quaternion, &layout).unwrap();
        let mut tr = Transition::new(layout.dim());
        let t_end = f64::from(steps) * dt;
        // τ = T − t: sample k of (t_{k−1}, t_k] ends at τ = T − t_{k−1}, Δθ negated.
        let reversed: Vec<ImuIncrement> = inc
            .iter()
            .rev()
            .map(|i| ImuIncrement { t_s: t_end - (i.t_s - i.dt_s), dtheta_rad: -i.dtheta_rad, ..*i })
            .collect();
        let back = |earth_rate_negated: bool, process: &mut InsProcess, tr: &mut Transition| {
            let first = ImuIncrement { t_s: 0.0, ..reversed[0] };
            let mut x = InsState::new(traj.pva(t_end), ImuErrors::default(), blocks, &first).reversed_time();
            x.imu_prev = first;
            if !earth_rate_negated {
                x.earth_rate_radps = -x.earth_rate_radps;
            }
            for r in &reversed {
                process.propagate(&mut x, r, tr).unwrap();
            }
            let start = traj.pva(0.0);
            (ned_difference(&start.pos, &x.pva.pos).norm(), (start.vel_n + x.pva.vel_n).norm())
        };
        let (dp, dv) = back(true, &mut process, &mut tr);
        let (dp_wrong, dv_wrong) = back(false, &mut process, &mut tr);
        println!("reverse time: {dp:.2e} m, {dv:.2e} m/s; Earth rate not negated: {dp_wrong:.2e} m, {dv_wrong:.2e} m/s");
        assert!(dp < 0.01 && dv < 1e-3, "{dp} m, {dv} m/s");
        assert!(dp_wrong > 100.0 * dp.max(1e-4), "{dp_wrong} m");
    }

    #[test]
    fn block_products_match_the_matrix_products_bit_for_bit() {
        let c = euler_to_dcm(&Vector3::new(0.3, -0.7, 2.9));
        for d in [Vector3::new(1.3e-3, 2.0e-4, 7.7e-5), Vector3::new(-0.5, 9.81, 0.25)] {
            assert_eq!(neg_scale_columns(&c, &d), -c * Matrix3::from_diagonal(&d));
            assert_eq!(rotate_diagonal(&c, &d), c * Matrix3::from_diagonal(&d) * c.transpose());
        }
    }
}

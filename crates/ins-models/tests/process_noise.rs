//! The INS process noise checked directly, not only through the filter's results:
//!
//! - Q against G Q_c Gᵀ dt written out here (white noise on δv and φ through C_b^n, the
//!   Gauss–Markov drivers 2σ²/τ on the IMU-error blocks, zero elsewhere);
//! - the Gauss–Markov diagonals of Φ against the exact discrete decay e^(−dt/τ), to first order;
//! - a Monte Carlo of the unaided error processes: a stationary IMU whose samples carry white
//!   angle and velocity noise (ARW, VRW) and Gauss–Markov biases is mechanized over many
//!   independent runs, and the sample covariance of the error against the noise-free
//!   mechanization is compared with the covariance P that the filter's prediction
//!   (`estimator_core::Covariance::predict` with this model's Φ and Q) gives, within the
//!   χ² band of a sample variance.

use estimator_core::{Covariance, ProcessModel, StateLayout, Transition};
use ins_models::earth::{gravity, ned_difference, omega_ie_n};
use ins_models::mechanization::PositionMethod;
use ins_models::process::{ImuNoise, InsProcess};
use ins_models::rng::Rng;
use ins_models::rotation::{euler_to_quaternion, quaternion_to_rotvec};
use ins_models::state::{ImuErrorBlocks, ImuErrors, InsBlocks, InsState};
use ins_models::{Geodetic, ImuIncrement, Pva};
use nalgebra::{DMatrix, Matrix3, Vector3};

fn noise() -> ImuNoise {
    ImuNoise {
        arw_rad_per_sqrt_s: Vector3::new(1e-3, 1.5e-3, 2e-3),
        vrw_mps_per_sqrt_s: Vector3::new(0.02, 0.03, 0.04),
        gyro_bias_std_radps: Vector3::new(1e-4, 2e-4, 1.5e-4),
        accel_bias_std_mps2: Vector3::new(0.01, 0.02, 0.03),
        gyro_scale_std: Vector3::new(1e-3, 2e-3, 3e-3),
        accel_scale_std: Vector3::new(4e-3, 5e-3, 6e-3),
        gyro_bias_corr_time_s: 5.0,
        accel_bias_corr_time_s: 8.0,
        gyro_scale_corr_time_s: 300.0,
        accel_scale_corr_time_s: 400.0,
    }
}

/// A stationary state at 45° N heading 30°, slightly tilted, with its exact (noise-free) IMU
/// sample: ω_ib^b = C_n^b ω_ie^n, f^b = −C_n^b g^n.
fn stationary(scales: bool, dt: f64) -> (StateLayout, InsState, ImuIncrement) {
    let mut layout = StateLayout::new();
    let blocks =
        InsBlocks::add_to(&mut layout, ImuErrorBlocks { biases: true, scale_factors: scales }).unwrap();
    let pos = Geodetic::from_deg(45.0, 7.0, 200.0);
    let q_bn = euler_to_quaternion(&Vector3::new(0.02, -0.01, 30f64.to_radians()));
    let c_nb = q_bn.to_rotation_matrix().into_inner().transpose();
    let w = c_nb * omega_ie_n(pos.lat_rad);
    let f = c_nb * Vector3::new(0.0, 0.0, -gravity(pos.lat_rad, pos.h_m));
    let raw = ImuIncrement { t_s: 0.0, dt_s: dt, dtheta_rad: w * dt, dvel_mps: f * dt };
    let x = InsState::new(Pva { pos, vel_n: Vector3::zeros(), q_bn }, ImuErrors::default(), blocks, &raw);
    (layout, x, raw)
}

#[test]
fn q_is_g_qc_gt_dt() {
    let dt = 0.01;
    for scales in [false, true] {
        let (layout, mut x, raw) = stationary(scales, dt);
        let c = x.c_bn();
        let n = noise();
        let mut p = InsProcess::new(n, PositionMethod::Quaternion, &layout).unwrap();
        let mut tr = Transition::new(layout.dim());
        p.propagate(&mut x, &ImuIncrement { t_s: dt, ..raw }, &mut tr).unwrap();
        let mut want = DMatrix::zeros(layout.dim(), layout.dim());
        let mut put = |name: &str, m: Matrix3<f64>| {
            let o = layout.offset(layout.find(name).unwrap());
            want.view_mut((o, o), (3, 3)).copy_from(&m);
        };
        let sq = |v: Vector3<f64>| Matrix3::from_diagonal(&v.component_mul(&v));
        put("vel", c * sq(n.vrw_mps_per_sqrt_s) * c.transpose() * dt);
        put("att", c * sq(n.arw_rad_per_sqrt_s) * c.transpose() * dt);
        put("gyro_bias", sq(n.gyro_bias_std_radps) * (2.0 / n.gyro_bias_corr_time_s * dt));
        put("accel_bias", sq(n.accel_bias_std_mps2) * (2.0 / n.accel_bias_corr_time_s * dt));
        if scales {
            put("gyro_scale", sq(n.gyro_scale_std) * (2.0 / n.gyro_scale_corr_time_s * dt));
            put("accel_scale", sq(n.accel_scale_std) * (2.0 / n.accel_scale_corr_time_s * dt));
        }
        for i in 0..layout.dim() {
            for j in 0..layout.dim() {
                let (a, b) = (tr.q[(i, j)], want[(i, j)]);
                assert!(
                    (a - b).abs() <= 1e-12 * b.abs() + 1e-300,
                    "Q[({i}, {j})] = {a:e}, G Q_c Gᵀ dt = {b:e} (scale blocks: {scales})"
                );
            }
        }
        assert_eq!(tr.dt_s, dt);
    }
}

#[test]
fn gauss_markov_diagonals_decay_as_exp_minus_dt_over_tau() {
    for dt in [0.005, 0.01, 0.1] {
        let (layout, mut x, raw) = stationary(true, dt);
        let n = noise();
        let mut p = InsProcess::new(n, PositionMethod::Quaternion, &layout).unwrap();
        let mut tr = Transition::new(layout.dim());
        p.propagate(&mut x, &ImuIncrement { t_s: dt, ..raw }, &mut tr).unwrap();
        for (name, tau) in [
            ("gyro_bias", n.gyro_bias_corr_time_s),
            ("accel_bias", n.accel_bias_corr_time_s),
            ("gyro_scale", n.gyro_scale_corr_time_s),
            ("accel_scale", n.accel_scale_corr_time_s),
        ] {
            let o = layout.offset(layout.find(name).unwrap());
            let exact = (-dt / tau).exp();
            for k in 0..3 {
                let phi = tr.phi[(o + k, o + k)];
                // First order: the error is (dt/τ)²/2 and below; a wrong sign or factor is
                // O(dt/τ).
                let tol = 0.6 * (dt / tau).powi(2) + 1e-15;
                assert!(
                    (phi - exact).abs() <= tol,
                    "Φ[{name}] {k}: {phi:.12}, e^(−dt/τ) = {exact:.12} (dt = {dt})"
                );
                for j in 0..layout.dim() {
                    if j != o + k {
                        assert_eq!(tr.phi[(o + k, j)], 0.0, "Φ row of {name} {k} couples to state {j}");
                    }
                }
            }
        }
    }
}

/// Sample second moments of the error (runs × states), zero mean by construction.
struct Moments {
    sum_sq: Vec<f64>,
    runs: usize,
}

/// Mechanizes `runs` noisy copies of the stationary IMU for `steps` samples and returns the
/// sample variances of the error against the noise-free mechanization, and P of the filter
/// (P₀: the steady-state bias variances, zero elsewhere).
fn monte_carlo(runs: usize, steps: usize, dt: f64, seed: u64) -> (Moments, DMatrix<f64>, StateLayout) {
    let (layout, x0, raw) = stationary(false, dt);
    let n = noise();
    let dim = layout.dim();
    let bg = layout.offset(layout.find("gyro_bias").unwrap());
    let ba = layout.offset(layout.find("accel_bias").unwrap());
    let mut p0 = DMatrix::zeros(dim, dim);
    for k in 0..3 {
        p0[(bg + k, bg + k)] = n.gyro_bias_std_radps[k].powi(2);
        p0[(ba + k, ba + k)] = n.accel_bias_std_mps2[k].powi(2);
    }
    // The reference: the noise-free mechanization, and P propagated along it.
    let mut cov = Covariance::new(p0).unwrap();
    let mut process = InsProcess::new(n, PositionMethod::Quaternion, &layout).unwrap();
    let mut tr = Transition::new(dim);
    let mut reference = x0.clone();
    for k in 1..=steps {
        let s = ImuIncrement { t_s: k as f64 * dt, ..raw };
        process.propagate(&mut reference, &s, &mut tr).unwrap();
        cov.predict(&tr);
    }
    let (decay_g, decay_a) = ((-dt / n.gyro_bias_corr_time_s).exp(), (-dt / n.accel_bias_corr_time_s).exp());
    let drive_g = n.gyro_bias_std_radps * (1.0 - decay_g * decay_g).sqrt();
    let drive_a = n.accel_bias_std_mps2 * (1.0 - decay_a * decay_a).sqrt();
    let mut m = Moments { sum_sq: vec![0.0; dim], runs };
    let mut rng = Rng::new(seed, 7);
    let mut err = vec![0.0; dim];
    for _ in 0..runs {
        // True biases: stationary Gauss–Markov (exact discretisation); the filter's nominal
        // biases stay zero, so the bias error is the true bias.
        let mut b_g = rng.normal3(&n.gyro_bias_std_radps);
        let mut b_a = rng.normal3(&n.accel_bias_std_mps2);
        let mut x = x0.clone();
        for k in 1..=steps {
            b_g = b_g * decay_g + rng.normal3(&drive_g);
            b_a = b_a * decay_a + rng.normal3(&drive_a);
            let s = ImuIncrement {
                t_s: k as f64 * dt,
                dt_s: dt,
                dtheta_rad: raw.dtheta_rad + b_g * dt + rng.normal3(&(n.arw_rad_per_sqrt_s * dt.sqrt())),
                dvel_mps: raw.dvel_mps + b_a * dt + rng.normal3(&(n.vrw_mps_per_sqrt_s * dt.sqrt())),
            };
            process.propagate(&mut x, &s, &mut tr).unwrap();
        }
        // x_true = x̂ ⊕ δx with the true trajectory the reference: δx = reference ⊖ x.
        let put = |err: &mut Vec<f64>, name: &str, v: Vector3<f64>| {
            let o = layout.offset(layout.find(name).unwrap());
            err[o..o + 3].copy_from_slice(v.as_slice());
        };
        put(&mut err, "pos", ned_difference(&x.pva.pos, &reference.pva.pos));
        put(&mut err, "vel", reference.pva.vel_n - x.pva.vel_n);
        put(&mut err, "att", quaternion_to_rotvec(&(reference.pva.q_bn * x.pva.q_bn.inverse())));
        put(&mut err, "gyro_bias", b_g);
        put(&mut err, "accel_bias", b_a);
        for (s, e) in m.sum_sq.iter_mut().zip(&err) {
            *s += e * e;
        }
    }
    (m, cov.matrix().clone(), layout)
}

/// 400 runs of 20 s at 100 Hz: each sample variance of a zero-mean Gaussian error is
/// P·χ²₄₀₀/400, relative standard deviation √(2/400) = 7 %; the band is ±4.5 of those
/// (a false failure below 1e-5 per entry). Removing ARW from Q (the attitude and horizontal
/// velocity variances drop by more than half), flipping the sign of the bias decay
/// (P of the biases grows as e^(2t/τ) over four correlation times) or dropping VRW (the
/// vertical velocity) fails it.
#[test]
fn unaided_error_covariance_matches_a_monte_carlo() {
    let (runs, steps, dt) = (400, 2000, 0.01);
    let (m, p, layout) = monte_carlo(runs, steps, dt, 20261216);
    let band = 4.5 * (2.0 / runs as f64).sqrt();
    let mut report = String::new();
    let mut worst: f64 = 0.0;
    for name in ["pos", "vel", "att", "gyro_bias", "accel_bias"] {
        let o = layout.offset(layout.find(name).unwrap());
        for k in 0..3 {
            let sample = m.sum_sq[o + k] / m.runs as f64;
            let ratio = sample / p[(o + k, o + k)];
            report += &format!("{name}[{k}]: sample/P = {ratio:.3}\n");
            worst = worst.max((ratio - 1.0).abs());
        }
    }
    eprintln!("{report}");
    assert!(worst <= band, "a sample variance is outside 1 ± {band:.3} of P:\n{report}");
}

/// The adapted Q scales multiply each noise density (ARW, VRW, and the bias and scale-factor
/// drivers' σ) by their square root (Q is quadratic in them), each scale its own block; the
/// correlation times stay; without scales the noise is the configured one.
#[test]
fn q_scales_multiply_each_density_by_their_square_root() {
    use ins_models::adaptive_q::{QBlock, QScale};
    let (layout, _, _) = stationary(true, 0.01);
    let n = noise();
    let plain = InsProcess::new(n, PositionMethod::Quaternion, &layout).unwrap();
    assert_eq!(plain.scaled_noise(), n);
    let scale = QScale::default();
    let p = InsProcess::new(n, PositionMethod::Quaternion, &layout).unwrap().with_q_scale(scale.clone());
    assert_eq!(p.scaled_noise(), n, "unit scales");
    // Scales 4, 9, 16, 25, 36, 49: square roots 2 … 7, one per block.
    let root = |b: QBlock| 2.0 + QBlock::ALL.iter().position(|&a| a == b).unwrap() as f64;
    for b in QBlock::ALL {
        scale.set(b, root(b) * root(b));
    }
    let s = p.scaled_noise();
    assert_eq!(s.arw_rad_per_sqrt_s, n.arw_rad_per_sqrt_s * root(QBlock::Attitude));
    assert_eq!(s.vrw_mps_per_sqrt_s, n.vrw_mps_per_sqrt_s * root(QBlock::Velocity));
    assert_eq!(s.gyro_bias_std_radps, n.gyro_bias_std_radps * root(QBlock::GyroBias));
    assert_eq!(s.accel_bias_std_mps2, n.accel_bias_std_mps2 * root(QBlock::AccelBias));
    assert_eq!(s.gyro_scale_std, n.gyro_scale_std * root(QBlock::GyroScale));
    assert_eq!(s.accel_scale_std, n.accel_scale_std * root(QBlock::AccelScale));
    let times = |m: &ImuNoise| {
        [
            m.gyro_bias_corr_time_s,
            m.accel_bias_corr_time_s,
            m.gyro_scale_corr_time_s,
            m.accel_scale_corr_time_s,
        ]
    };
    assert_eq!(times(&s), times(&n));
}

/// `f_matrix` is the continuous-time F of the propagation's Φ = I + F·dt (same state, same
/// compensated rates): (Φ − I)/dt, with its structural zeros (F_rr's third row) and the
/// Gauss–Markov diagonals −1/τ.
#[test]
fn f_matrix_is_phi_minus_identity_over_dt() {
    let dt = 0.01;
    let (layout, mut x, raw) = stationary(true, dt);
    let n = layout.dim();
    let mut p = InsProcess::new(noise(), PositionMethod::Quaternion, &layout).unwrap();
    let x0 = x.clone();
    let mut tr = Transition::new(n);
    p.propagate(&mut x, &raw, &mut tr).unwrap();
    let f = p.f_matrix(&x0, &(raw.dtheta_rad / dt), &(raw.dvel_mps / dt), n);
    let from_phi = (&tr.phi - DMatrix::<f64>::identity(n, n)) / dt;
    let scale = f.amax();
    assert!((&f - &from_phi).amax() <= 1e-9 * scale, "F differs by {:e}", (&f - &from_phi).amax());
    assert_eq!(f[(2, 2)], 0.0, "F_rr's third row is a structural zero");
    let bg = 9;
    assert!((f[(bg, bg)] + 1.0 / noise().gyro_bias_corr_time_s).abs() < 1e-12, "{}", f[(bg, bg)]);
}

/// `ImuNoise::validate` accepts a finite, non-negative noise with positive correlation times
/// and names the first bad parameter otherwise: a negative, infinite or NaN density in any
/// of the six vectors, a zero, negative, infinite or NaN correlation time.
#[test]
fn imu_noise_validation_names_the_bad_parameter() {
    assert_eq!(noise().validate(), Ok(()));
    let mut zero = noise();
    zero.arw_rad_per_sqrt_s = Vector3::zeros();
    assert_eq!(zero.validate(), Ok(()), "a zero density is allowed");
    type Field = fn(&mut ImuNoise) -> &mut Vector3<f64>;
    let fields: [(&str, Field); 6] = [
        ("arw", |n| &mut n.arw_rad_per_sqrt_s),
        ("vrw", |n| &mut n.vrw_mps_per_sqrt_s),
        ("gyro_bias_std", |n| &mut n.gyro_bias_std_radps),
        ("accel_bias_std", |n| &mut n.accel_bias_std_mps2),
        ("gyro_scale_std", |n| &mut n.gyro_scale_std),
        ("accel_scale_std", |n| &mut n.accel_scale_std),
    ];
    for (name, field) in fields {
        for bad in [-1e-6, f64::INFINITY, f64::NAN] {
            let mut n = noise();
            field(&mut n).y = bad;
            let e = n.validate().unwrap_err();
            assert!(e.contains(&format!("'{name}'")) && e.contains("finite and ≥ 0"), "{name} = {bad}: {e}");
        }
    }
    type Time = fn(&mut ImuNoise) -> &mut f64;
    let times: [(&str, Time); 4] = [
        ("gyro_bias_corr_time", |n| &mut n.gyro_bias_corr_time_s),
        ("accel_bias_corr_time", |n| &mut n.accel_bias_corr_time_s),
        ("gyro_scale_corr_time", |n| &mut n.gyro_scale_corr_time_s),
        ("accel_scale_corr_time", |n| &mut n.accel_scale_corr_time_s),
    ];
    for (name, field) in times {
        for bad in [0.0, -5.0, f64::INFINITY, f64::NAN] {
            let mut n = noise();
            *field(&mut n) = bad;
            let e = n.validate().unwrap_err();
            assert!(e.contains(&format!("'{name}'")) && e.contains("> 0 s"), "{name} = {bad}: {e}");
        }
    }
}

/// `propagate` refuses an interval that is not positive and finite, and a sample that is not
/// finite, with an input error that names the epoch, and leaves the state as it was.
#[test]
fn propagate_refuses_a_bad_interval_or_sample() {
    let (layout, x0, raw) = stationary(true, 0.01);
    let mut p = InsProcess::new(noise(), PositionMethod::Quaternion, &layout).unwrap();
    let mut tr = Transition::new(layout.dim());
    let mut bad: Vec<(ImuIncrement, &str)> = [0.0, -0.01, f64::INFINITY, f64::NAN]
        .into_iter()
        .map(|dt_s| (ImuIncrement { t_s: 12.5, dt_s, ..raw }, "dt ="))
        .collect();
    let mut nan_rate = raw;
    nan_rate.dtheta_rad.y = f64::NAN;
    let mut inf_force = raw;
    inf_force.dvel_mps.z = f64::INFINITY;
    bad.push((ImuIncrement { t_s: 12.5, ..nan_rate }, "not finite"));
    bad.push((ImuIncrement { t_s: 12.5, ..inf_force }, "not finite"));
    for (sample, what) in bad {
        let mut x = x0.clone();
        let e = p.propagate(&mut x, &sample, &mut tr).unwrap_err().to_string();
        assert!(e.contains("12.500000") && e.contains(what), "{sample:?}: {e}");
        assert_eq!(x.pva.pos, x0.pva.pos);
    }
    let mut x = x0.clone();
    assert!(p.propagate(&mut x, &ImuIncrement { t_s: 0.01, ..raw }, &mut tr).is_ok());
}

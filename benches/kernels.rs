//! Kernel benchmarks of one IMU epoch (criterion):
//!
//! - the 21 × 21 covariance propagation P ← Φ(P + ½Q)Φᵀ + ½Q by (a) the previous nalgebra
//!   `DMatrix::gemm` path, (b) nalgebra static `SMatrix<f64, 21, 21>`, (c) faer `matmul` into
//!   preallocated buffers, (d) `Covariance::predict` (the sparse product over the nonzero
//!   pattern of Φ, checked at every call), with an exactness check of (b)–(d) against (a);
//! - the INS mechanization step, `InsProcess::propagate` (mechanization + F, Φ, Q fill) and one
//!   GNSS position update (`Covariance::update`, m = 3 over the position and attitude blocks).
//!
//! Φ and Q are those of the INS process model with 21 states at 200 Hz on a moving vehicle.
//! Every iteration of a covariance kernel starts from the same P (a copy of 441 values, in
//! every variant, measured alone as `epoch/copy_p_only`), so that repeated propagation does
//! not drift.
//!
//! Run: `cargo bench --bench kernels --features bench` (add `-- --quick` for a short run; the
//! feature brings criterion and faer, which `cargo test` does not compile).

use criterion::{criterion_group, criterion_main, Criterion};
use estimator_core::{Covariance, Linearization, ProcessModel, StateLayout, Transition};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use ins_models::mechanization::{mechanize, PositionMethod};
use ins_models::process::{ImuNoise, InsProcess};
use ins_models::state::{ImuErrorBlocks, ImuErrors, InsBlocks, InsState};
use ins_models::types::{ImuIncrement, Pva};
use ins_models::Geodetic;
use nalgebra::{DMatrix, SMatrix, UnitQuaternion, Vector3};
use std::hint::black_box;

const N: usize = 21;
type M21 = SMatrix<f64, N, N>;

struct Setup {
    layout: StateLayout,
    blocks: InsBlocks,
    state: InsState,
    process: InsProcess,
    tr: Transition,
    p0: DMatrix<f64>,
    inc: ImuIncrement,
}

fn setup() -> Setup {
    let mut layout = StateLayout::new();
    let blocks =
        InsBlocks::add_to(&mut layout, ImuErrorBlocks { biases: true, scale_factors: true }).unwrap();
    let noise = ImuNoise {
        arw_rad_per_sqrt_s: Vector3::repeat(0.2 * ins_models::units::DEG_PER_SQRT_H),
        vrw_mps_per_sqrt_s: Vector3::repeat(0.2 / 60.0),
        gyro_bias_std_radps: Vector3::repeat(50.0 * std::f64::consts::PI / 180.0 / 3600.0),
        accel_bias_std_mps2: Vector3::repeat(5e-3),
        gyro_scale_std: Vector3::repeat(1e-3),
        accel_scale_std: Vector3::repeat(1e-3),
        gyro_bias_corr_time_s: 3600.0,
        accel_bias_corr_time_s: 3600.0,
        gyro_scale_corr_time_s: 3600.0,
        accel_scale_corr_time_s: 3600.0,
    };
    let process = InsProcess::new(noise, PositionMethod::Quaternion, &layout).unwrap();
    let dt = 0.005;
    let inc = ImuIncrement {
        t_s: 1000.0 + dt,
        dt_s: dt,
        dtheta_rad: Vector3::new(1e-4, -2e-4, 3e-3) * dt * 20.0,
        dvel_mps: Vector3::new(0.3, -0.1, -9.79) * dt,
    };
    let first = ImuIncrement { t_s: 1000.0, ..inc };
    let pva = Pva {
        pos: Geodetic::new(30.5f64.to_radians(), 114.3f64.to_radians(), 25.0),
        vel_n: Vector3::new(8.0, 9.0, -0.1),
        q_bn: UnitQuaternion::from_euler_angles(0.01, -0.02, 0.8),
    };
    let errors = ImuErrors {
        gyro_bias_radps: Vector3::new(1e-5, -2e-5, 3e-5),
        accel_bias_mps2: Vector3::new(1e-3, 2e-3, -1e-3),
        gyro_scale: Vector3::new(1e-4, -1e-4, 2e-4),
        accel_scale: Vector3::new(-1e-4, 1e-4, 3e-4),
    };
    let mut state = InsState::new(pva, errors, blocks, &first);
    let mut process_m = process.clone();
    let mut tr = Transition::new(N);
    process_m.propagate(&mut state, &inc, &mut tr).unwrap();
    // A well-conditioned, fully populated P0 (correlations everywhere, as after a few updates).
    let mut p0 = DMatrix::<f64>::zeros(N, N);
    for i in 0..N {
        for j in 0..N {
            let x = ((i * 7 + j * 13) % 17) as f64 / 17.0 - 0.5;
            p0[(i, j)] = 1e-3 * x;
        }
    }
    p0 = &p0 * p0.transpose();
    for i in 0..N {
        p0[(i, i)] += 1e-2 * (1.0 + i as f64);
    }
    Setup { layout, blocks, state, process, tr, p0, inc }
}

/// (a) The previous implementation of `Covariance::predict`: two `DMatrix::gemm`.
struct DenseGemm {
    p: DMatrix<f64>,
    tmp: DMatrix<f64>,
    phi_t: DMatrix<f64>,
}

impl DenseGemm {
    fn new(p0: &DMatrix<f64>) -> Self {
        let n = p0.nrows();
        Self { p: p0.clone(), tmp: DMatrix::zeros(n, n), phi_t: DMatrix::zeros(n, n) }
    }
    fn predict(&mut self, tr: &Transition) {
        let n = self.p.nrows();
        for j in 0..n {
            for i in 0..n {
                self.p[(i, j)] += 0.5 * tr.q[(i, j)];
            }
        }
        tr.phi.transpose_to(&mut self.phi_t);
        self.tmp.gemm(1.0, &tr.phi, &self.p, 0.0);
        self.p.gemm(1.0, &self.tmp, &self.phi_t, 0.0);
        for j in 0..n {
            for i in 0..n {
                self.p[(i, j)] += 0.5 * tr.q[(i, j)];
            }
        }
        for c in 0..n {
            for r in c + 1..n {
                let v = 0.5 * (self.p[(r, c)] + self.p[(c, r)]);
                self.p[(r, c)] = v;
                self.p[(c, r)] = v;
            }
        }
    }
}

/// (b) nalgebra static matrices.
fn predict_static(p: &mut M21, phi: &M21, q: &M21) {
    let m = *p + q * 0.5;
    let r = phi * m * phi.transpose() + q * 0.5;
    *p = (r + r.transpose()) * 0.5;
}

/// (c) faer into preallocated buffers.
struct Faer {
    p: Mat<f64>,
    tmp: Mat<f64>,
    phi: Mat<f64>,
    q: Mat<f64>,
}

impl Faer {
    fn new(p0: &DMatrix<f64>) -> Self {
        let n = p0.nrows();
        Self {
            p: Mat::from_fn(n, n, |i, j| p0[(i, j)]),
            tmp: Mat::zeros(n, n),
            phi: Mat::zeros(n, n),
            q: Mat::zeros(n, n),
        }
    }
    fn load(&mut self, tr: &Transition) {
        let n = tr.phi.nrows();
        for j in 0..n {
            for i in 0..n {
                self.phi[(i, j)] = tr.phi[(i, j)];
                self.q[(i, j)] = tr.q[(i, j)];
            }
        }
    }
    fn predict(&mut self) {
        let n = self.p.nrows();
        for j in 0..n {
            for i in 0..n {
                self.p[(i, j)] += 0.5 * self.q[(i, j)];
            }
        }
        matmul(self.tmp.as_mut(), Accum::Replace, self.phi.as_ref(), self.p.as_ref(), 1.0, Par::Seq);
        matmul(
            self.p.as_mut(),
            Accum::Replace,
            self.tmp.as_ref(),
            self.phi.as_ref().transpose(),
            1.0,
            Par::Seq,
        );
        for j in 0..n {
            for i in 0..n {
                self.p[(i, j)] += 0.5 * self.q[(i, j)];
            }
        }
        for c in 0..n {
            for r in c + 1..n {
                let v = 0.5 * (self.p[(r, c)] + self.p[(c, r)]);
                self.p[(r, c)] = v;
                self.p[(c, r)] = v;
            }
        }
    }
}

fn max_rel_diff(a: &DMatrix<f64>, b: impl Fn(usize, usize) -> f64) -> f64 {
    let scale = a.amax();
    let mut d: f64 = 0.0;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            d = d.max((a[(i, j)] - b(i, j)).abs());
        }
    }
    d / scale
}

fn check_exactness(s: &Setup) {
    let mut a = DenseGemm::new(&s.p0);
    a.predict(&s.tr);
    let mut pb = M21::from_fn(|i, j| s.p0[(i, j)]);
    predict_static(&mut pb, &M21::from_fn(|i, j| s.tr.phi[(i, j)]), &M21::from_fn(|i, j| s.tr.q[(i, j)]));
    let mut c = Faer::new(&s.p0);
    c.load(&s.tr);
    c.predict();
    let mut d = Covariance::new(s.p0.clone()).unwrap();
    d.predict(&s.tr);
    let nnz = s.tr.phi.iter().filter(|v| **v != 0.0).count();
    println!("Φ: {nnz} nonzero entries of {}", N * N);
    let rb = max_rel_diff(&a.p, |i, j| pb[(i, j)]);
    let rc = max_rel_diff(&a.p, |i, j| c.p[(i, j)]);
    let rd = max_rel_diff(&a.p, |i, j| d.matrix()[(i, j)]);
    println!("max |ΔP| / max |P| against (a): (b) SMatrix {rb:.2e}, (c) faer {rc:.2e}, (d) sparse {rd:.2e}");
    assert!(rb < 1e-12 && rc < 1e-12 && rd < 1e-12, "a kernel is not exact");
}

fn covariance_kernels(cr: &mut Criterion) {
    let s = setup();
    check_exactness(&s);
    let mut g = cr.benchmark_group("predict_21x21");
    let p0 = s.p0.clone();
    {
        let mut a = DenseGemm::new(&p0);
        g.bench_function("a_dmatrix_gemm", |b| {
            b.iter(|| {
                a.p.copy_from(&p0);
                a.predict(black_box(&s.tr));
            })
        });
    }
    {
        let phi = M21::from_fn(|i, j| s.tr.phi[(i, j)]);
        let q = M21::from_fn(|i, j| s.tr.q[(i, j)]);
        let p0s = M21::from_fn(|i, j| p0[(i, j)]);
        let mut p = p0s;
        g.bench_function("b_smatrix", |b| {
            b.iter(|| {
                p = p0s;
                predict_static(&mut p, black_box(&phi), black_box(&q));
            })
        });
        black_box(p);
    }
    {
        let mut c = Faer::new(&p0);
        c.load(&s.tr);
        let p0f = c.p.clone();
        g.bench_function("c_faer_matmul", |b| {
            b.iter(|| {
                c.p.copy_from(&p0f);
                c.predict();
            })
        });
    }
    {
        let mut d = Covariance::new(p0.clone()).unwrap();
        g.bench_function("d_sparse_covariance_predict", |b| {
            b.iter(|| {
                d.matrix_mut().copy_from(&p0);
                d.predict(black_box(&s.tr));
            })
        });
    }
    g.finish();
}

fn epoch_kernels(cr: &mut Criterion) {
    let s = setup();
    let mut g = cr.benchmark_group("epoch");
    let cur = s.state.imu_errors.compensate(&s.inc);
    g.bench_function("mechanize", |b| {
        b.iter(|| {
            black_box(mechanize(
                black_box(&s.state.pva),
                black_box(&s.state.imu_prev),
                black_box(&cur),
                PositionMethod::Quaternion,
            ))
        })
    });
    {
        let mut process = s.process.clone();
        let mut tr = Transition::new(N);
        let mut x = s.state.clone();
        let mut inc = s.inc;
        g.bench_function("ins_process_propagate", |b| {
            b.iter(|| {
                // The nominal state moves on; the time must too.
                inc.t_s += inc.dt_s;
                process.propagate(&mut x, black_box(&inc), &mut tr).unwrap();
            })
        });
        black_box(&tr);
    }
    {
        // GNSS position: 3 rows over pos (I) and att (lever-arm skew), 3 × 6.
        let mut cov = Covariance::new(s.p0.clone()).unwrap();
        let mut lin = Linearization::new(3, 6);
        for i in 0..3 {
            lin.h[(i, i)] = 1.0;
            lin.r[(i, i)] = 0.09 * (1.0 + i as f64);
            lin.residual[i] = 0.1 * (i as f64 - 1.0);
        }
        let lever = Vector3::new(0.5, 0.0, -1.2);
        let sk = ins_models::rotation::skew(&lever);
        for i in 0..3 {
            for j in 0..3 {
                lin.h[(i, 3 + j)] = sk[(i, j)];
            }
        }
        let blocks = [s.blocks.pos, s.blocks.att];
        let layout = &s.layout;
        g.bench_function("gnss_position_update_m3", |b| {
            b.iter(|| {
                cov.matrix_mut().copy_from(&s.p0);
                black_box(cov.update(layout, &blocks, black_box(&lin), f64::INFINITY, 0.0, "gnss").unwrap())
            })
        });
        g.bench_function("copy_p_only", |b| {
            b.iter(|| {
                cov.matrix_mut().copy_from(black_box(&s.p0));
                black_box(cov.matrix()[(0, 0)])
            })
        });
    }
    g.finish();
}

criterion_group!(benches, covariance_kernels, epoch_kernels);
criterion_main!(benches);

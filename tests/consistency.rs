//! Filter consistency by Monte Carlo on the simulator (SPEC §6, the verification issue).
//!
//! N runs of a ~3 min simulated drive (ICM-20602 grade at 100 Hz, GNSS 1 Hz with 0.3/0.3/0.6 m
//! noise, turns and two stops), each with its own noise seed and an initial state perturbed by
//! a draw of the initial std (the simulator writes the exact truth as the initial state, which
//! would make the first epochs' NEES meaningless), through `scenarios::run` with the outputs in
//! a temporary directory. A filter observer (`NeesObserver`, attached with
//! `scenarios::run_observed`) compares the filter's own state and covariance with the
//! simulator's `truth.nav` at the end of every step that falls on a truth epoch (10 Hz):
//!
//! - NEES of position, velocity and attitude (3 dof each) with the full 3 × 3 blocks of P:
//!   ẽᵀ P_bb⁻¹ ẽ, ẽ = x_true ⊖ x̂ (`ErrorState::difference`, the framework's one inverse
//!   retraction), correlations between the axes included (the σ files, which hold only the
//!   diagonal, are no longer read).
//! - ANEES: the NEES averaged over the N runs, against the two-sided 95 % bounds
//!   χ²_{0.025, 3N}/N, χ²_{0.975, 3N}/N; the share of epochs inside them and its mean.
//! - Mean NIS per measurement type over all updates of all runs, against the two-sided 95 %
//!   bounds of χ²(d·M)/M.
//! - Share of epochs inside ±3σ per axis.
//!
//! Variants: (a) full GNSS, (b) GNSS outages (30 s every 70 s), (c) NHC alone, (d) NHC, ZUPT,
//! ZARU and the straight-line heading ZARU with a static detector set from the simulated IMU's
//! noise; (c) and (d) on a vehicle with a body vibration (lateral/vertical velocity while
//! driving, idle motion at rest) so that the constraints have a real noise whose NIS can be
//! tested. The NIS of a gated measurement is over its accepted updates, so its bounds are those
//! of the truncated χ² (a 0.999 gate lowers the mean of χ²(1) by 1.2 %, of χ²(3) by 0.5 %). The attitude error is φ with
//! C_true = exp(φ×) Ĉ (the framework's convention), compared with the σ of the `att` block.

use nalgebra::{Matrix3, Vector3};
use navfuse::core::observer::StepEnd;
use navfuse::core::{chi2, ErrorState, FilterObserver};
use navfuse::ins::rotation::euler_to_quaternion;
use navfuse::ins::state::InsState;
use navfuse::scenarios::evaluation::{read_nav_solution, NavEpoch};
use navfuse::scenarios::outages::OutageSchedule;
use navfuse::scenarios::simulate::gnss_model::GnssConfig;
use navfuse::scenarios::simulate::imu_model::{ImuConfig, ImuGrade};
use navfuse::scenarios::simulate::rng::Rng;
use navfuse::scenarios::simulate::trajectory::{Segment, TrajectoryConfig};
use navfuse::scenarios::simulate::vibration::VibrationConfig;
use navfuse::scenarios::simulate::{simulate, InitialStdConfig, SimulationConfig};
use navfuse::scenarios::{self, RunOptions, RunSummary};
use std::collections::BTreeMap;
use std::path::Path;

fn drive(seed: u64) -> SimulationConfig {
    use Segment::*;
    SimulationConfig {
        name: Some(format!("consistency-{seed}")),
        seed,
        gps_week: 2300,
        start_sow_s: 345_600.0,
        trajectory: TrajectoryConfig {
            start_lat_lon_deg_h_m: [30.527_984, 114.355_671, 28.0],
            initial_heading_deg: 30.0,
            initial_speed_mps: 0.0,
            ramp_s: 1.0,
            segments: vec![
                Static { duration_s: 20.0 },
                Accelerate { duration_s: 12.0, accel_mps2: 1.0 },
                Cruise { duration_s: 25.0 },
                Turn { duration_s: 30.0, yaw_rate_deg_per_s: 3.0 },
                Cruise { duration_s: 20.0 },
                Stop { duration_s: 20.0, brake_s: Some(6.0) },
                Accelerate { duration_s: 10.0, accel_mps2: 1.0 },
                Turn { duration_s: 30.0, yaw_rate_deg_per_s: -3.0 },
                Climb { duration_s: 20.0, grade: 0.04 },
                Stop { duration_s: 18.0, brake_s: Some(6.0) },
            ],
        },
        imu: ImuConfig { rate_hz: 100.0, grade: Some(ImuGrade::Icm20602), params: None },
        gnss: Some(GnssConfig {
            rate_hz: 1.0,
            pos_std_ned_m: [0.3, 0.3, 0.6],
            lever_arm_m: [0.5, 0.0, -1.2],
            outages_start_duration_s: Vec::new(),
            outliers: None,
            latency_s: 0.0,
        }),
        odometer: None,
        vibration: None,
        truth_rate_hz: 10.0,
        initial_std: InitialStdConfig {
            position_ned_m: [0.3, 0.3, 0.6],
            velocity_ned_mps: [0.05; 3],
            attitude_rpy_deg: [0.2, 0.2, 1.0],
        },
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Variant {
    FullGnss,
    Outages,
    Constraints,
    ConstraintsStatic,
}

/// The body vibration of the constraint variant (`simulate::vibration`): lateral/vertical
/// body velocity 0.05/0.03 m/s RMS while driving (what NHC neglects), 0.002 m/s RMS on every
/// axis at rest (idle vibration, what ZUPT neglects; its specific force is
/// 2π·7.6 Hz·0.002 m/s ≈ 0.095 m/s² RMS per axis in the 2–12 Hz band). Without it the
/// constraints hold exactly and their NIS cannot be tested.
fn vibration() -> VibrationConfig {
    VibrationConfig {
        moving_lateral_vertical_rms_mps: [0.05, 0.03],
        rest_rms_mps: 0.002,
        band_hz: [2.0, 12.0],
    }
}

/// NHC alone, its std the vibration's lateral/vertical RMS.
fn constraints_nhc() -> String {
    let [y, z] = vibration().moving_lateral_vertical_rms_mps;
    format!("  - nhc: {{ std_mps: [{y:?}, {z:?}] }}\n")
}

/// NHC + ZUPT + ZARU with a static detector, every value set from the simulation, none tuned
/// on the result:
///
/// - NHC std = the vibration's lateral/vertical RMS (0.05, 0.03 m/s); ZUPT std = its RMS at rest
///   (0.002 m/s) with a χ² gate at 0.999: the detector's one-second window still says static
///   for a few tenths of a second after the vehicle starts to creep (the raised-cosine start has
///   almost no acceleration), and a 2 mm/s ZUPT must not take those epochs;
/// - per-sample noise at 100 Hz: ARW 0.2 deg/√h → 0.2/60·√100 = 0.033 deg/s of rate, VRW
///   0.2 m/s/√h → 0.033 m/s² of specific force; the gyro bias (200 deg/h 1σ per axis,
///   0.056 deg/s) and the accelerometer bias (1000 mGal, 0.01 m/s²) shift the window means;
/// - detector window 1 s: |mean |f| − g| ≤ 0.1 m/s² (≥ 3σ of the accelerometer bias along g),
///   mean |ω| ≤ 0.5 deg/s (3σ of the bias norm ≈ 0.29 deg/s plus the noise's mean norm
///   ≈ 0.05), √λ_max(Σ_f) ≤ 0.3 m/s² (3 × the idle vibration with the noise, 0.10 per axis),
///   (λ_max − λ_min)/2 ≤ 0.01 (m/s²)² (the per-axis variance: the rest motion is isotropic),
///   0.5 s run; the `max_ins_speed_mps` gate (1 m/s) keeps ZUPT/ZARU at the stops;
/// - ZARU std = the per-sample rate noise (its residual is one sample's rate: R is that
///   sample's noise, the bias uncertainty is in HPHᵀ); the straight-line `heading_zaru` the
///   same per-sample std (it averages the samples since its last update, R = σ²/N), gated at
///   0.999 (its detector lags the start of a turn).
fn constraints_static() -> String {
    let zaru_std = 0.2 / 60.0 * 100f64.sqrt();
    let [y, z] = vibration().moving_lateral_vertical_rms_mps;
    let r = vibration().rest_rms_mps;
    format!(
        "  - nhc: {{ std_mps: [{y:?}, {z:?}] }}\n  - zupt: {{ std_mps: {r:?}, gate_probability: 0.999 }}\n\
         \x20 - zaru: {{ std_deg_per_s: {zaru_std:?} }}\n\
         \x20 - heading_zaru: {{ std_deg_per_s: {zaru_std:?}, yaw_jitter_std_deg_per_s: 0.0, interval_s: 0.1, gate_probability: 0.999 }}\n\
         static_detector: {{ window_s: 1.0, accel_norm_tol_mps2: 0.1, gyro_norm_max_deg_per_s: 0.5, \
         accel_std_max_mps2: 0.3, accel_cov_max_mps2_sq: 0.01, min_duration_s: 0.5, max_ins_speed_mps: 1.0 }}\n"
    )
}

/// The scenario text of a simulated run with the variant's measurements.
fn scenario_text(sim_dir: &Path, v: Variant) -> String {
    let text = std::fs::read_to_string(sim_dir.join("scenario.yaml")).unwrap();
    let extra = match v {
        Variant::Constraints => constraints_nhc(),
        Variant::ConstraintsStatic => constraints_static(),
        _ => return text,
    };
    let mut out = String::new();
    for line in text.lines() {
        out.push_str(line);
        out.push('\n');
        if line.trim_start().starts_with("- gnss_position:") {
            out.push_str(&extra);
        }
    }
    out
}

/// One run: simulate, perturb the initial state by the initial std, run with the observer.
struct Run {
    summary: RunSummary,
    errors: BTreeMap<i64, Errors>,
}

fn key(t: f64) -> i64 {
    (t * 1000.0).round() as i64
}

/// Per truth epoch: ẽ = x_true ⊖ x̂ and the 3 × 3 blocks of P, for pos, vel, att.
#[derive(Debug, Clone, Copy)]
struct Errors {
    e: [Vector3<f64>; 3],
    p: [Matrix3<f64>; 3],
}

/// At the end of each step on a truth epoch: the truth made a state (x̂ with the truth's
/// position, velocity and attitude), differenced with x̂ through `ErrorState::difference`, and
/// the pos/vel/att blocks of P.
struct NeesObserver {
    truth: BTreeMap<i64, NavEpoch>,
    errors: BTreeMap<i64, Errors>,
    dx: Vec<f64>,
}

impl FilterObserver<InsState> for NeesObserver {
    fn on_step_end(&mut self, e: &StepEnd<'_, InsState>) {
        let Some(t) = self.truth.get(&key(e.t_s)) else { return };
        if (t.t_s - e.t_s).abs() > 1e-4 {
            return;
        }
        let mut x_true = e.state.clone();
        x_true.pva.pos = t.pos;
        x_true.pva.vel_n = t.vel_n;
        x_true.pva.q_bn = euler_to_quaternion(&t.rpy_rad);
        self.dx.resize(e.layout.dim(), 0.0);
        x_true.difference(e.layout, e.state, &mut self.dx);
        let b = e.state.blocks;
        let offsets = [e.layout.offset(b.pos), e.layout.offset(b.vel), e.layout.offset(b.att)];
        let err = Errors {
            e: offsets.map(|o| Vector3::new(self.dx[o], self.dx[o + 1], self.dx[o + 2])),
            p: offsets.map(|o| e.covariance.fixed_view::<3, 3>(o, o).into_owned()),
        };
        self.errors.insert(key(e.t_s), err);
    }
}

fn run_one(cfg: &SimulationConfig, v: Variant, perturb: bool) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(cfg, &dir.path().join("sim")).unwrap();
    let text = scenario_text(&sim.dir, v);
    let mut loaded = scenarios::parse_scenario(&sim.scenario_path, &text).unwrap();
    if perturb {
        let i = &mut loaded.scenario.initial;
        let s = cfg.initial_std;
        let mut rng = Rng::new(cfg.seed, 99);
        let dr = rng.normal3(&Vector3::from(s.position_ned_m));
        let p = i.position_lat_lon_deg_h_m.unwrap();
        let pos = navfuse::ins::earth::offset_ned(&navfuse::ins::Geodetic::from_deg(p[0], p[1], p[2]), &dr);
        i.position_lat_lon_deg_h_m = Some([pos.lat_rad.to_degrees(), pos.lon_rad.to_degrees(), pos.h_m]);
        let dv = rng.normal3(&Vector3::from(s.velocity_ned_mps));
        let vel = i.velocity_ned_mps.unwrap();
        i.velocity_ned_mps = Some([vel[0] + dv.x, vel[1] + dv.y, vel[2] + dv.z]);
        let da = rng.normal3(&Vector3::from(s.attitude_rpy_deg));
        let a = i.attitude_rpy_deg.unwrap();
        i.attitude_rpy_deg = Some([a[0] + da.x, a[1] + da.y, a[2] + da.z]);
    }
    let outages = (v == Variant::Outages).then(|| OutageSchedule::periodic(40.0, 70.0, 30.0));
    let out = dir.path().join("out");
    let truth = read_nav_solution(&sim.truth_path).unwrap().into_iter().map(|e| (key(e.t_s), e)).collect();
    let observer = NeesObserver { truth, errors: BTreeMap::new(), dx: Vec::new() };
    let (summary, observers) = scenarios::run_observed(
        &loaded,
        RunOptions { out_dir: Some(out.clone()), progress: None, gnss_outages: outages },
        vec![Box::new(observer)],
    )
    .unwrap();
    let any: Box<dyn std::any::Any> = observers.into_iter().next().unwrap();
    let errors = any.downcast::<NeesObserver>().unwrap().errors;
    Run { summary, errors }
}

/// ẽᵀ P⁻¹ ẽ by Cholesky (NaN when P is not positive definite, which fails the bounds).
fn nees(e: &Vector3<f64>, p: &Matrix3<f64>) -> f64 {
    p.cholesky().map_or(f64::NAN, |c| e.dot(&c.solve(e)))
}

#[derive(Debug)]
struct Report {
    /// (time-mean ANEES, share of epochs inside the 95 % bounds) for pos, vel, att.
    anees: [(f64, f64); 3],
    bounds: (f64, f64),
    /// name → (mean NIS, lower, upper, updates).
    nis: BTreeMap<String, (f64, f64, f64, u64)>,
    /// Share inside ±3σ per axis: pos N E D, vel N E D, att.
    within3: [f64; 9],
}

fn monte_carlo(v: Variant, n: u64) -> Report {
    let runs: Vec<Run> = (0..n)
        .map(|k| {
            let mut cfg = drive(1000 + k);
            if matches!(v, Variant::Constraints | Variant::ConstraintsStatic) {
                cfg.vibration = Some(vibration());
            }
            run_one(&cfg, v, true)
        })
        .collect();
    let errs: Vec<&BTreeMap<i64, Errors>> = runs.iter().map(|r| &r.errors).collect();
    let nf = n as f64;
    let bounds = (chi2::quantile(0.025, 3 * n as usize) / nf, chi2::quantile(0.975, 3 * n as usize) / nf);
    let mut anees = [(0.0, 0.0); 3];
    let mut within = [0u64; 9];
    let mut total = 0u64;
    let epochs: Vec<i64> =
        errs[0].keys().copied().filter(|k| errs.iter().all(|e| e.contains_key(k))).collect();
    assert!(epochs.len() > 1000, "{} common epochs", epochs.len());
    for k in &epochs {
        let mut sums = [0.0; 3];
        for e in &errs {
            let x = e[k];
            for b in 0..3 {
                sums[b] += nees(&x.e[b], &x.p[b]);
                for i in 0..3 {
                    within[3 * b + i] += u64::from(x.e[b][i].abs() <= 3.0 * x.p[b][(i, i)].max(0.0).sqrt());
                }
            }
            total += 1;
        }
        for b in 0..3 {
            let a = sums[b] / nf;
            anees[b].0 += a / epochs.len() as f64;
            anees[b].1 += f64::from(u8::from(a >= bounds.0 && a <= bounds.1)) / epochs.len() as f64;
        }
    }
    let mut nis: BTreeMap<String, (f64, u64, usize)> = BTreeMap::new();
    for r in &runs {
        for s in &r.summary.measurements {
            let e = nis.entry(s.name.clone()).or_insert((0.0, 0, s.dim));
            e.0 += s.nis_sum_accepted;
            e.1 += s.accepted;
        }
    }
    let nis = nis
        .into_iter()
        .filter(|(_, (_, m, _))| *m > 0)
        .map(|(name, (sum, m, d))| {
            let dof = d * m as usize;
            let mf = m as f64;
            let (lo, hi) = match GATED.iter().find(|(n, _)| *n == name) {
                Some(&(_, p)) => gated_nis_bounds(d, p, mf),
                None => (chi2::quantile(0.025, dof) / mf, chi2::quantile(0.975, dof) / mf),
            };
            (name, (sum / mf, lo, hi, m))
        })
        .collect();
    Report { anees, bounds, nis, within3: within.map(|w| w as f64 / total as f64) }
}

/// The measurements with a χ² gate in the variants, and its probability: their NIS is over
/// the accepted updates only, a χ²(d) truncated at its p-quantile.
const GATED: &[(&str, f64)] = &[("zupt", 0.999), ("heading_zaru", 0.999)];

/// Two-sided 95 % bounds of the mean of M draws of χ²(d) truncated at c = χ²_p(d) (normal
/// approximation, M is in the thousands): with x f_d(x) = d f_{d+2}(x),
/// E[x | x < c] = d F_{d+2}(c)/p and E[x² | x < c] = d(d+2) F_{d+4}(c)/p.
fn gated_nis_bounds(d: usize, p: f64, m: f64) -> (f64, f64) {
    let c = chi2::quantile(p, d);
    let df = d as f64;
    let mean = df * chi2::cdf(c, d + 2) / p;
    let var = df * (df + 2.0) * chi2::cdf(c, d + 4) / p - mean * mean;
    let half = 1.959_964 * (var / m).sqrt();
    (mean - half, mean + half)
}

fn print(label: &str, r: &Report) {
    eprintln!("{label}: ANEES bounds [{:.3}, {:.3}] (3 dof)", r.bounds.0, r.bounds.1);
    for (b, name) in ["pos", "vel", "att"].iter().enumerate() {
        eprintln!(
            "  {name}: time-mean ANEES {:.3}, epochs inside the bounds {:.1} %",
            r.anees[b].0,
            100.0 * r.anees[b].1
        );
    }
    for (name, (mean, lo, hi, m)) in &r.nis {
        eprintln!("  NIS {name}: mean {mean:.3} over {m} updates, bounds [{lo:.3}, {hi:.3}]");
    }
    eprintln!(
        "  inside ±3σ (%): pos {:.2?} vel {:.2?} att {:.2?}",
        &r.within3[0..3].iter().map(|x| x * 100.0).collect::<Vec<_>>(),
        &r.within3[3..6].iter().map(|x| x * 100.0).collect::<Vec<_>>(),
        &r.within3[6..9].iter().map(|x| x * 100.0).collect::<Vec<_>>()
    );
}

fn assert_consistent(r: &Report) {
    for (b, name) in ["pos", "vel", "att"].iter().enumerate() {
        let a = r.anees[b].0;
        assert!(a >= r.bounds.0 && a <= r.bounds.1, "{name}: time-mean ANEES {a} outside {:?}", r.bounds);
    }
    for (name, (mean, lo, hi, _)) in &r.nis {
        assert!(mean >= lo && mean <= hi, "NIS {name}: mean {mean} outside [{lo}, {hi}]");
    }
    for (i, w) in r.within3[0..6].iter().enumerate() {
        assert!(*w >= 0.99, "pos/vel axis {i}: {:.2} % inside ±3σ", w * 100.0);
    }
}

#[test]
fn consistency_full_gnss() {
    let r = monte_carlo(Variant::FullGnss, 12);
    print("full GNSS", &r);
    assert_consistent(&r);
}

#[test]
fn consistency_with_outages() {
    let r = monte_carlo(Variant::Outages, 12);
    print("outages", &r);
    assert_consistent(&r);
}

#[test]
fn consistency_with_nhc() {
    let r = monte_carlo(Variant::Constraints, 12);
    print("NHC", &r);
    assert!(r.nis.contains_key("nhc"), "no 'nhc' update");
    assert_consistent(&r);
}

/// NHC + ZUPT + ZARU + heading ZARU with the static detector on the vibrating vehicle: the state (ANEES,
/// ±3σ shares) and the NIS of every measurement, the constraints included, inside the same
/// bounds as the other variants. (Before the simulator had a body vibration the NIS of `nhc`
/// and `zupt` stayed far below their bounds, 0.016 and 0.10: their residuals had no noise.)
#[test]
fn consistency_with_static_constraints() {
    let r = monte_carlo(Variant::ConstraintsStatic, 12);
    print("NHC + ZUPT + ZARU", &r);
    for name in ["gnss_position", "zaru", "nhc", "zupt", "heading_zaru"] {
        assert!(r.nis.contains_key(name), "no '{name}' update");
    }
    assert_consistent(&r);
}

/// The longer variant (`--ignored`): 48 runs of each variant, so the bounds are twice as
/// tight (ANEES [2.35, 3.73] instead of [1.78, 4.54]).
#[test]
#[ignore]
fn consistency_long() {
    for (label, v) in [
        ("full GNSS", Variant::FullGnss),
        ("outages", Variant::Outages),
        ("NHC", Variant::Constraints),
        ("NHC + ZUPT + ZARU", Variant::ConstraintsStatic),
    ] {
        let r = monte_carlo(v, 48);
        print(&format!("{label}, 48 runs"), &r);
        assert_consistent(&r);
    }
}

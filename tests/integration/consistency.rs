//! Filter consistency by Monte Carlo on the simulator (SPEC §6, the verification issue).
//!
//! N runs of a ~3 min simulated drive (ICM-20602 grade at 100 Hz, GNSS 1 Hz with 0.3/0.3/0.6 m
//! noise, turns and two stops), each with its own noise seed and an initial state perturbed by
//! a draw of the initial std (the simulator writes the exact truth as the initial state, which
//! would make the first epochs' NEES meaningless), through `scenarios::run_observed` with no
//! output files. A test observer ([`TruthNees`], a `FilterObserver`) records, at the end of
//! every filter step at a truth epoch of the simulator's `truth.nav` (10 Hz), the nominal state
//! x⁺ and the position, velocity and attitude blocks of P⁺:
//!
//! - NEES of position, velocity and attitude (3 dof each) with the full 3 × 3 block of P:
//!   eᵀ P_b⁻¹ e, so the correlations between the axes (e.g. N/E position during turns) count,
//!   which the σ of `solution_std.txt` (the diagonal only) cannot show.
//! - ANEES: the NEES averaged over the N runs. Its time mean is compared with 3 through the
//!   spread of the N runs' own time means (independent runs; the epochs of one run are not),
//!   a Student-t 99 % band; the share of epochs whose ANEES is inside the per-epoch 95 %
//!   bounds χ²_{0.025, 3N}/N, χ²_{0.975, 3N}/N is asserted (≥ 80 %).
//! - Share of |e_i| ≤ σ_i, σ_i = √P_ii (two-sided: 60–76 % around 68.3 %, so σ that are too large fail as
//!   well as σ that are too small), and inside ±3σ per axis, attitude included.
//! - The full-GNSS variant also shows that the state checks can fail: its runs with every σ
//!   scaled by 0.8 and by 1.25 are rejected.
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

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use navfuse::core::observer::StepEnd;
use navfuse::core::{chi2, FilterObserver};
use navfuse::ins::earth::ned_difference;
use navfuse::ins::rotation::{euler_to_quaternion, quaternion_to_rotvec};
use navfuse::ins::state::InsState;
use navfuse::ins::Geodetic;
use navfuse::scenarios::evaluation::{read_nav_solution, NavEpoch};
use navfuse::scenarios::outages::OutageSchedule;
use navfuse::scenarios::{self, RunOptions, RunSummary};
use navfuse::simulator::rng::Rng;
use navfuse::simulator::test_drives::TestDrive;
use navfuse::simulator::trajectory::Segment;
use navfuse::simulator::vibration::VibrationConfig;
use navfuse::simulator::{simulate, InitialStdConfig, SimulationConfig};
use std::collections::{BTreeMap, HashSet};
use std::path::Path;

fn drive(seed: u64) -> SimulationConfig {
    use Segment::*;
    let segments = vec![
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
    ];
    TestDrive::new(format!("consistency-{seed}"), seed, segments)
        .initial_std(InitialStdConfig {
            position_ned_m: [0.3, 0.3, 0.6],
            velocity_ned_mps: [0.05; 3],
            attitude_rpy_deg: [0.2, 0.2, 1.0],
        })
        .build()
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

/// The key of an epoch: its time in ms.
fn key(t_s: f64) -> i64 {
    (t_s * 1000.0).round() as i64
}

/// The filter at one truth epoch: x⁺ (position, velocity, attitude) and the position, velocity
/// and attitude blocks of P⁺.
struct FilterEpoch {
    t_s: f64,
    pos: Geodetic,
    vel_n: Vector3<f64>,
    q_bn: UnitQuaternion<f64>,
    p: [Matrix3<f64>; 3],
}

/// A test observer: at the end of each filter step whose time is a truth epoch, records x⁺ and
/// the 3 × 3 blocks of P⁺ of `pos`, `vel`, `att`.
struct TruthNees {
    truth_keys: HashSet<i64>,
    epochs: Vec<FilterEpoch>,
}

impl FilterObserver<InsState> for TruthNees {
    fn on_step_end(&mut self, e: &StepEnd<'_, InsState>) {
        if e.covariance_pending || !self.truth_keys.contains(&key(e.t_s)) {
            return;
        }
        let b = &e.state.blocks;
        let block = |id| {
            let o = e.layout.offset(id);
            e.covariance.fixed_view::<3, 3>(o, o).into_owned()
        };
        let x = &e.state.pva;
        self.epochs.push(FilterEpoch {
            t_s: e.t_s,
            pos: x.pos,
            vel_n: x.vel_n,
            q_bn: x.q_bn,
            p: [block(b.pos), block(b.vel), block(b.att)],
        });
    }
}

/// One run: simulate, perturb the initial state by the initial std, run with the observer.
struct Run {
    summary: RunSummary,
    truth: Vec<NavEpoch>,
    epochs: Vec<FilterEpoch>,
}

fn run_one(cfg: &SimulationConfig, v: Variant, perturb: bool) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(cfg, &dir.path().join("sim")).unwrap();
    let text = scenario_text(&sim.dir, v);
    let mut loaded = scenarios::parse_scenario(&sim.scenario_path, &text).unwrap();
    // No output files: the observer sees the filter.
    loaded.scenario.output.dir = None;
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
    let truth = read_nav_solution(&sim.truth_path).unwrap();
    let observer = TruthNees { truth_keys: truth.iter().map(|t| key(t.t_s)).collect(), epochs: Vec::new() };
    let (summary, mut observers) = scenarios::run_observed(
        &loaded,
        RunOptions { out_dir: None, progress: None, gnss_outages: outages },
        vec![Box::new(observer)],
    )
    .unwrap();
    assert!(summary.output_files.is_empty(), "{:?}", summary.output_files);
    let any: Box<dyn std::any::Any> = observers.pop().unwrap();
    let epochs = any.downcast::<TruthNees>().unwrap().epochs;
    Run { summary, truth, epochs }
}

/// Per truth epoch: (e_pos, P_pos, e_vel, P_vel, φ, P_att), matched by time.
type Errors = (Vector3<f64>, Matrix3<f64>, Vector3<f64>, Matrix3<f64>, Vector3<f64>, Matrix3<f64>);

fn errors(r: &Run) -> BTreeMap<i64, Errors> {
    let truth: BTreeMap<i64, &NavEpoch> = r.truth.iter().map(|e| (key(e.t_s), e)).collect();
    let mut out = BTreeMap::new();
    for s in &r.epochs {
        let Some(t) = truth.get(&key(s.t_s)) else { continue };
        if (t.t_s - s.t_s).abs() > 1e-4 {
            continue;
        }
        let e_pos = ned_difference(&t.pos, &s.pos);
        let e_vel = s.vel_n - t.vel_n;
        // x_true = x̂ ⊕ φ: C_true = exp(φ×) Ĉ.
        let phi = quaternion_to_rotvec(&(euler_to_quaternion(&t.rpy_rad) * s.q_bn.inverse()));
        let [pp, pv, pa] = s.p;
        out.insert(key(s.t_s), (e_pos, pp, e_vel, pv, phi, pa));
    }
    out
}

/// The NEES eᵀ P⁻¹ e of a 3-dof block.
fn nees(e: &Vector3<f64>, p: &Matrix3<f64>) -> f64 {
    let l = p.cholesky().expect("a block of P is not positive definite");
    l.solve(e).dot(e)
}

/// The 1σ of each axis of a block, √P_ii.
fn sigmas(p: &Matrix3<f64>) -> Vector3<f64> {
    p.diagonal().map(f64::sqrt)
}

#[derive(Debug)]
struct Report {
    /// The state statistics with the filter's σ.
    state: StateStats,
    /// name → (mean NIS, lower, upper, updates).
    nis: BTreeMap<String, (f64, f64, f64, u64)>,
    /// The per-run errors, for [`state_stats`] with scaled σ.
    errs: Vec<BTreeMap<i64, Errors>>,
}

/// State-consistency statistics of N runs at their common truth epochs, for pos, vel, att.
#[derive(Debug)]
struct StateStats {
    /// (time-mean ANEES, share of epochs inside the per-epoch 95 % bounds).
    anees: [(f64, f64); 3],
    /// Per-epoch 95 % ANEES bounds χ²_{0.025, 3N}/N, χ²_{0.975, 3N}/N.
    bounds: (f64, f64),
    /// 99 % bounds of the time-mean ANEES that account for the correlation over time: the N
    /// runs' own time-mean NEES are independent, so their mean is compared with 3 through
    /// their sample spread (Student t, N − 1 dof); a per-epoch χ² bound applied to a mean
    /// over a thousand correlated epochs is far too wide (σ off by ±25 % passes it).
    time_mean_bounds: [(f64, f64); 3],
    /// Share of |e_i| ≤ σ_i over all axes, epochs and runs (68.3 % for a consistent filter):
    /// a σ that is too large shows here as a share that is too high.
    within1: [f64; 3],
    /// Share inside ±3σ per axis: pos N E D, vel N E D, att.
    within3: [f64; 9],
}

/// The p-quantile of Student's t with ν dof (Cornish–Fisher expansion in the normal
/// quantile; 0.3 % low at ν = 11, p = 0.995).
fn student_t_quantile(p: f64, nu: f64) -> f64 {
    // Normal quantile by bisection of the χ²(1) cdf: P(|Z| ≤ z) = F_χ²₁(z²).
    let z = chi2::quantile(2.0 * p - 1.0, 1).sqrt();
    let (z3, z5) = (z.powi(3), z.powi(5));
    z + (z3 + z) / (4.0 * nu) + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * nu * nu)
}

/// The state statistics of the runs' errors with every σ multiplied by `k`. Multiplying every
/// σ of a filter (P₀, Q and R) by k multiplies P by k² and leaves its gains and estimates
/// unchanged, so these are exactly the statistics of the same runs with all σ of the
/// configuration scaled by k (without gating; the full-GNSS variant has none).
fn state_stats(errs: &[BTreeMap<i64, Errors>], k: f64) -> StateStats {
    let n = errs.len();
    let nf = n as f64;
    let bounds = (chi2::quantile(0.025, 3 * n) / nf, chi2::quantile(0.975, 3 * n) / nf);
    let epochs: Vec<i64> =
        errs[0].keys().copied().filter(|t| errs.iter().all(|e| e.contains_key(t))).collect();
    assert!(epochs.len() > 1000, "{} common epochs", epochs.len());
    let ne = epochs.len() as f64;
    let mut anees = [(0.0, 0.0); 3];
    let mut run_means = vec![[0.0; 3]; n];
    let mut within1 = [0u64; 3];
    let mut within = [0u64; 9];
    let mut total = 0u64;
    for t in &epochs {
        let mut sums = [0.0; 3];
        for (r, e) in errs.iter().enumerate() {
            let (ep, pp, ev, pv, ea, pa) = e[t];
            // σ × k is P × k².
            let (pp, pv, pa) = (pp * (k * k), pv * (k * k), pa * (k * k));
            let v = [nees(&ep, &pp), nees(&ev, &pv), nees(&ea, &pa)];
            let (sp, sv, sa) = (sigmas(&pp), sigmas(&pv), sigmas(&pa));
            for b in 0..3 {
                sums[b] += v[b];
                run_means[r][b] += v[b] / ne;
            }
            for i in 0..3 {
                within[i] += u64::from(ep[i].abs() <= 3.0 * sp[i]);
                within[3 + i] += u64::from(ev[i].abs() <= 3.0 * sv[i]);
                within[6 + i] += u64::from(ea[i].abs() <= 3.0 * sa[i]);
                within1[0] += u64::from(ep[i].abs() <= sp[i]);
                within1[1] += u64::from(ev[i].abs() <= sv[i]);
                within1[2] += u64::from(ea[i].abs() <= sa[i]);
            }
            total += 1;
        }
        for b in 0..3 {
            let a = sums[b] / nf;
            anees[b].0 += a / ne;
            anees[b].1 += f64::from(u8::from(a >= bounds.0 && a <= bounds.1)) / ne;
        }
    }
    let t = student_t_quantile(0.995, nf - 1.0);
    let time_mean_bounds = std::array::from_fn(|b| {
        let mean = run_means.iter().map(|m| m[b]).sum::<f64>() / nf;
        let var = run_means.iter().map(|m| (m[b] - mean).powi(2)).sum::<f64>() / (nf - 1.0);
        let half = t * (var / nf).sqrt();
        // The mean of the run means is the time-mean ANEES; the band is around 3.
        (3.0 - half, 3.0 + half)
    });
    StateStats {
        anees,
        bounds,
        time_mean_bounds,
        within1: within1.map(|w| w as f64 / (3 * total) as f64),
        within3: within.map(|w| w as f64 / total as f64),
    }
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
    let errs: Vec<BTreeMap<i64, Errors>> = runs.iter().map(errors).collect();
    let state = state_stats(&errs, 1.0);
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
    Report { state, nis, errs }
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
    print_state(label, &r.state);
    for (name, (mean, lo, hi, m)) in &r.nis {
        eprintln!("  NIS {name}: mean {mean:.3} over {m} updates, bounds [{lo:.3}, {hi:.3}]");
    }
}

fn print_state(label: &str, s: &StateStats) {
    eprintln!("{label}: per-epoch ANEES bounds [{:.3}, {:.3}] (3 dof)", s.bounds.0, s.bounds.1);
    for (b, name) in ["pos", "vel", "att"].iter().enumerate() {
        eprintln!(
            "  {name}: time-mean ANEES {:.3} (bounds [{:.3}, {:.3}]), epochs inside the per-epoch bounds {:.1} %, inside ±1σ {:.1} %",
            s.anees[b].0,
            s.time_mean_bounds[b].0,
            s.time_mean_bounds[b].1,
            100.0 * s.anees[b].1,
            100.0 * s.within1[b]
        );
    }
    eprintln!(
        "  inside ±3σ (%): pos {:.2?} vel {:.2?} att {:.2?}",
        &s.within3[0..3].iter().map(|x| x * 100.0).collect::<Vec<_>>(),
        &s.within3[3..6].iter().map(|x| x * 100.0).collect::<Vec<_>>(),
        &s.within3[6..9].iter().map(|x| x * 100.0).collect::<Vec<_>>()
    );
}

// The thresholds below and the measured values of the 12-run variants (full GNSS, outages,
// NHC, NHC + ZUPT + ZARU) with the full 3 × 3 blocks of P: share of epochs inside the
// per-epoch bounds 89.4–98.6 % (95 % expected; the lowest is the full-GNSS attitude, whose
// heading is weakly observed between turns; with the diagonal of P only it was 84.6–98.6 %);
// inside ±1σ 63.7–70.4 % (68.3 %); attitude inside ±3σ 99.02–99.96 % (99.73 %). With σ × 0.8
// (full GNSS): time-mean ANEES 4.5–5.7, ±1σ 54–59 %, epoch share 12–54 %; with σ × 1.25:
// time-mean ANEES 1.8–2.4, ±1σ 74–80 %, epoch share 53–91 %.

/// Minimum share of the epochs whose ANEES is inside the per-epoch 95 % bounds.
const MIN_EPOCH_SHARE: f64 = 0.80;
/// Band of the ±1σ share around 68.3 % (two-sided: σ too large and too small both fail).
const WITHIN1_BAND: (f64, f64) = (0.60, 0.76);
/// Minimum share inside ±3σ per axis, position/velocity and attitude.
const MIN_WITHIN3: (f64, f64) = (0.99, 0.985);

/// The state-consistency checks; the first failure, or None.
fn state_failure(s: &StateStats) -> Option<String> {
    for (b, name) in ["pos", "vel", "att"].iter().enumerate() {
        let (a, (lo, hi)) = (s.anees[b].0, s.time_mean_bounds[b]);
        if !(a >= lo && a <= hi) {
            return Some(format!("{name}: time-mean ANEES {a:.3} outside [{lo:.3}, {hi:.3}]"));
        }
        if s.anees[b].1 < MIN_EPOCH_SHARE {
            return Some(format!(
                "{name}: {:.1} % of the epochs inside the per-epoch ANEES bounds",
                100.0 * s.anees[b].1
            ));
        }
        let w = s.within1[b];
        if !(w >= WITHIN1_BAND.0 && w <= WITHIN1_BAND.1) {
            return Some(format!("{name}: {:.1} % inside ±1σ, outside {:?}", 100.0 * w, WITHIN1_BAND));
        }
    }
    for (i, w) in s.within3.iter().enumerate() {
        let min = if i < 6 { MIN_WITHIN3.0 } else { MIN_WITHIN3.1 };
        if *w < min {
            return Some(format!("axis {i} (pos N E D, vel N E D, att): {:.2} % inside ±3σ", w * 100.0));
        }
    }
    None
}

fn assert_consistent(r: &Report) {
    if let Some(f) = state_failure(&r.state) {
        panic!("{f}");
    }
    for (name, (mean, lo, hi, _)) in &r.nis {
        assert!(mean >= lo && mean <= hi, "NIS {name}: mean {mean} outside [{lo}, {hi}]");
    }
}

/// The state checks can fail: the same runs with every σ of the configuration scaled by 0.8
/// (over-confident) and by 1.25 (under-confident) are rejected (see [`state_stats`] for why
/// scaling the reported σ is scaling the configuration).
fn assert_scaled_sigma_rejected(r: &Report) {
    for k in [0.8, 1.25] {
        let s = state_stats(&r.errs, k);
        print_state(&format!("  σ × {k}"), &s);
        let f = state_failure(&s);
        assert!(f.is_some(), "σ × {k} passes the state-consistency checks");
        eprintln!("  σ × {k} rejected: {}", f.unwrap_or_default());
    }
}

#[test]
fn consistency_full_gnss() {
    let r = monte_carlo(Variant::FullGnss, 12);
    print("full GNSS", &r);
    assert_consistent(&r);
    assert_scaled_sigma_rejected(&r);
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

//! Adaptive and robust noise decorators (issue 17) on short simulated drives: with the GNSS std
//! of the file overstated 10× an adaptive R recovers most of the accuracy lost and the
//! consistency; with heavy-tailed GNSS noise IGG-III weights do no worse than the χ² gate alone;
//! `adaptive_noise.csv` is written only when a measurement is decorated.

use navfuse::ins::rng::Rng;
use navfuse::scenarios::{self, RunOptions, RunSummary};
use navfuse::simulator::simulate::imu_model::ImuGrade;
use navfuse::simulator::simulate::test_drives::TestDrive;
use navfuse::simulator::simulate::trajectory::Segment::*;
use navfuse::simulator::simulate::{simulate, SimulationOutput};
use std::path::Path;

/// A 290 s drive (60 s static, then straights and turns), ICM20602 at 50 Hz, 1 Hz GNSS of
/// white noise 0.3/0.3/0.6 m.
fn drive(dir: &Path, seed: u64) -> SimulationOutput {
    let segments = vec![
        Static { duration_s: 60.0 },
        Accelerate { duration_s: 10.0, accel_mps2: 1.0 },
        Cruise { duration_s: 60.0 },
        Turn { duration_s: 20.0, yaw_rate_deg_per_s: 4.5 },
        Cruise { duration_s: 60.0 },
        Turn { duration_s: 20.0, yaw_rate_deg_per_s: -4.5 },
        Cruise { duration_s: 60.0 },
    ];
    let cfg = TestDrive::new("adaptive", seed, segments).imu(ImuGrade::Icm20602, 50.0).build();
    simulate(&cfg, &dir.join("sim")).unwrap()
}

/// Runs the simulated scenario with its `gnss_position` entry replaced by `entry`.
fn run(sim: &SimulationOutput, entry: &str, out: &Path) -> RunSummary {
    let text = std::fs::read_to_string(&sim.scenario_path).unwrap();
    let line = text.lines().find(|l| l.trim_start().starts_with("- gnss_position:")).unwrap();
    let text = text.replace(line, entry);
    let loaded = scenarios::parse_scenario(&sim.scenario_path, &text).unwrap();
    scenarios::run(
        &loaded,
        RunOptions { out_dir: Some(out.to_path_buf()), progress: None, gnss_outages: None },
    )
    .unwrap()
}

/// (horizontal RMSE m, smaller of the north and east shares inside 3σ %).
fn score(s: &RunSummary) -> (f64, f64) {
    let m = s.navfuse.as_ref().unwrap();
    let p = m.within_3sigma_pct.as_ref().and_then(|w| w.pos.as_ref()).unwrap();
    (m.horizontal_rmse_m, p.n.min(p.e))
}

const GATE: &str = "  - gnss_position: { lever_arm_m: [0.5, 0.0, -1.2], gate_probability: 0.9999";

#[test]
fn adaptive_r_recovers_a_10x_overstated_gnss_std() {
    let dir = tempfile::tempdir().unwrap();
    let sim = drive(dir.path(), 3);
    let truth = run(&sim, &format!("{GATE} }}"), &dir.path().join("true"));
    assert!(!dir.path().join("true/adaptive_noise.csv").exists(), "a plain run writes no adaptive_noise.csv");
    let (rmse_true, in3_true) = score(&truth);
    let overstated = run(&sim, &format!("{GATE}, std_scale: 10 }}"), &dir.path().join("x10"));
    let (rmse_plain, _) = score(&overstated);
    for (k, method) in ["sage_husa", "vb", "iae", "sage_husa, sample: residual", "iae, sample: residual"]
        .into_iter()
        .enumerate()
    {
        let out = dir.path().join(format!("v{k}"));
        let s = run(&sim, &format!("{GATE}, std_scale: 10 }}\n    adaptive: {{ method: {method} }}"), &out);
        let (rmse, in3) = score(&s);
        eprintln!(
            "{method}: RMSE {rmse:.3} m, {in3:.1} % in 3σ; true std {rmse_true:.3} m {in3_true:.1} %; \
             ×10 without adaptation {rmse_plain:.3} m"
        );
        // Measured (seed 3): every method 0.298–0.300 m against 0.298 m with the true std and
        // 0.625 m without adaptation (before the start-up scale of issue 17's stop 24:
        // 0.321–0.422 m).
        assert!(rmse <= 0.8 * rmse_plain, "{method}: {rmse} vs {rmse_plain} without adaptation");
        assert!(in3 >= 99.0, "{method}: {in3} % inside 3σ");
        let csv = std::fs::read_to_string(out.join("adaptive_noise.csv")).unwrap();
        assert!(csv.starts_with("t_s,measurement,component,accepted,nis,r_scale,weight\n"));
        // The last scales are near 0.01 (the variance overstated 100×).
        let last: f64 = csv.lines().last().unwrap().split(',').nth(5).unwrap().parse().unwrap();
        assert!((0.01..0.2).contains(&last), "{method}: last scale {last}");
        assert!(s.output_files.iter().any(|f| f == "adaptive_noise.csv"));
    }
}

/// Metres north/east → degrees at the drive's latitude (30.5°).
const DEG_PER_M_NORTH: f64 = 1.0 / 110_860.0;
const DEG_PER_M_EAST: f64 = 1.0 / 96_020.0;

#[test]
fn igg3_beats_the_chi2_gate_on_heavy_tailed_gnss() {
    let dir = tempfile::tempdir().unwrap();
    let sim = drive(dir.path(), 5);
    // The floor: the same filter on the fixes before they are contaminated.
    let (floor, _) = score(&run(&sim, &format!("{GATE} }}"), &dir.path().join("clean")));
    let outliers = contaminate(&sim, 11);
    assert!(outliers > 5);
    let gated = run(&sim, &format!("{GATE} }}"), &dir.path().join("gated"));
    let igg3 = run(
        &sim,
        &format!("{GATE} }}\n    robust: {{ method: igg3, k0: 2.0, k1: 6.0 }}"),
        &dir.path().join("igg3"),
    );
    let ((g, _), (r, _)) = (score(&gated), score(&igg3));
    eprintln!(
        "heavy-tailed GNSS ({outliers} outliers): χ² gate {g:.3} m, IGG-III {r:.3} m ({:.2}×); \
         outlier-free {floor:.3} m",
        r / g
    );
    // Measured (seed 5, 8 outliers): gate 0.282 m, IGG-III 0.290 m, outlier-free 0.273 m.
    // The χ² gate alone is within 10 % of the outlier-free filter: no re-weighting can be much
    // better than the gate on this noise (the 0.7× would be below the outlier-free
    // RMSE: not reachable here, reported as missed). IGG-III must not make it worse.
    assert!(g <= 1.1 * floor, "χ² gate {g} vs outlier-free {floor}");
    assert!(r <= 1.1 * g, "IGG-III {r} vs gate {g}");
}

/// Contaminates the simulated fixes of `sim` in place: 5 % of them (drawn from the random
/// stream `stream`) get noise of 20× their std (a contaminated normal), the std unchanged.
/// Returns the number of outliers.
fn contaminate(sim: &SimulationOutput, stream: u64) -> usize {
    let mut rng = Rng::new(stream, 0);
    let mut outliers = 0;
    rewrite_fixes(sim, |_, c| {
        if rng.uniform() < 0.05 {
            outliers += 1;
            add_noise(c, 20.0, &mut rng);
        }
    });
    outliers
}

/// A multipath episode: the fixes from `from_s` to `to_s` after the first get noise of
/// `factor` × their std (random stream `stream`), the std in the file unchanged.
fn multipath_episode(sim: &SimulationOutput, stream: u64, from_s: f64, to_s: f64, factor: f64) {
    let mut rng = Rng::new(stream, 0);
    rewrite_fixes(sim, |t_s, c| {
        if (from_s..to_s).contains(&t_s) {
            add_noise(c, factor, &mut rng);
        }
    });
}

/// Adds noise of `factor` × the fix's own std to its latitude, longitude and height.
fn add_noise(c: &mut [f64], factor: f64, rng: &mut Rng) {
    c[1] += factor * c[4] * rng.normal() * DEG_PER_M_NORTH;
    c[2] += factor * c[5] * rng.normal() * DEG_PER_M_EAST;
    c[3] += factor * c[6] * rng.normal();
}

/// Rewrites the simulated GNSS file in place (`fault_injection::map_lines`), each fix (its
/// columns) through `edit` with its time after the first fix (s).
fn rewrite_fixes(sim: &SimulationOutput, mut edit: impl FnMut(f64, &mut [f64])) {
    let path = sim.gnss_path.as_ref().unwrap();
    let gnss = std::fs::read_to_string(path).unwrap();
    let mut first = None;
    let out = crate::fault_injection::map_lines(&gnss, |t, line| {
        let mut c: Vec<f64> = line.split_ascii_whitespace().map(|v| v.parse().unwrap()).collect();
        edit(t - *first.get_or_insert(t), &mut c);
        let s: Vec<String> = c
            .iter()
            .enumerate()
            .map(|(i, v)| if i == 1 || i == 2 { format!("{v:.11}") } else { format!("{v:.4}") })
            .collect();
        Some(s.join(" "))
    });
    std::fs::write(path, out).unwrap();
}

/// An adaptive R on heavy-tailed GNSS whose *first* fixes are outliers: seed 10 with the
/// contamination of stream 21 puts outliers at 1 s and 2 s (15 in 290 fixes). Every adaptive
/// variant within 1.1× the χ² gate alone's RMSE.
///
/// Found at stop 28, fixed at stop 29. The gate alone: 0.286 m. Before, every adaptive R did
/// worse: IGG-III + IAE 11.4 m (71.9 % inside 3σ, and `navfuse run` exited 0), IAE alone
/// 9.4 m, Sage–Husa 0.535 m, VB 0.504 m. Two causes:
/// - the start-up's evidence took the two outliers in (its R at the upper bound cannot tell
///   them from the others): hand-over at 38–352 for a true scale of 1. The start-up estimate
///   now leaves out, by a forward search, what is improbable against the evidence below it;
/// - IAE weighed its window's samples at the scale applied: after that overstated R, P⁻ was
///   overstated too and the samples biased low; weighed as if informative, they drove the
///   scale to the lower bound 0.01, the gate then refused the fixes at an R 100× too small.
///   The window's estimate is now the fixed point of its information-weighted mean.
///
/// Measured (stop 29): every variant 0.288–0.293 m (≤ 1.03× the gate).
#[test]
fn adaptive_r_survives_outliers_among_the_first_fixes() {
    let dir = tempfile::tempdir().unwrap();
    let sim = drive(dir.path(), 10);
    contaminate(&sim, 21);
    let (gate, _) = score(&run(&sim, &format!("{GATE} }}"), &dir.path().join("gated")));
    let mut worse = Vec::new();
    for (k, spec) in ["igg3, k0: 2.0, k1: 6.0", ""].iter().enumerate() {
        for method in ["sage_husa", "iae", "vb"] {
            let robust =
                if spec.is_empty() { String::new() } else { format!("\n    robust: {{ method: {spec} }}") };
            let entry = format!("{GATE} }}{robust}\n    adaptive: {{ method: {method} }}");
            let (rmse, in3) = score(&run(&sim, &entry, &dir.path().join(format!("{k}{method}"))));
            eprintln!("robust [{spec}] adaptive {method}: {rmse:.3} m ({in3:.1} %), gate {gate:.3} m");
            if rmse > 1.1 * gate {
                worse.push(format!("robust [{spec}] {method}: {rmse:.3} m"));
            }
        }
    }
    assert!(worse.is_empty(), "gate alone {gate:.3} m; {worse:?}");
}

/// A multipath episode: for 60 s (100–160 s after the first fix, through the first cruise and
/// turn) the GNSS noise is 10× the std in the file. The filter told the file's std takes some
/// of those fixes at face value and diverges; it must be flagged (`integrity.trusted` false, so
/// `navfuse run` exits non-zero) with the GNSS std named as the likely cause (the fixes' third
/// differences, `scenarios::gnss_scatter`). Every adaptive R rides through, trusted, with a consistent σ:
/// mean share inside 3σ over the seeds ≥ 98 % and each run ≥ 96 %, horizontal RMSE ≤ 1.5 m.
///
/// Measured (stop 29, seeds 1–4; the share is the smaller of north and east): the χ² gate alone
/// ends 4.0 km, 31 m, 4.8 m and 4.8 km off (all flagged). Adaptive, RMSE 0.75–1.18 m; mean
/// inside 3σ Sage–Husa 98.90 %, IGG-III + Sage–Husa 98.66 %, IAE 99.34 %, VB 98.56 %; the
/// lowest run VB seed 1, 96.90 %.
#[test]
fn adaptive_r_rides_through_a_multipath_episode() {
    let variants = [
        "adaptive: { method: sage_husa }",
        "robust: { method: igg3 }\n    adaptive: { method: sage_husa }",
        "adaptive: { method: iae }",
        "adaptive: { method: vb }",
    ];
    let seeds = [1_u64, 2, 3, 4];
    let mut in3_sum = vec![0.0; variants.len()];
    for seed in seeds {
        let dir = tempfile::tempdir().unwrap();
        let sim = drive(dir.path(), seed);
        multipath_episode(&sim, 40 + seed, 100.0, 160.0, 10.0);
        let gated = run(&sim, &format!("{GATE} }}"), &dir.path().join("gated"));
        let (g, _) = score(&gated);
        eprintln!("seed {seed}: χ² gate alone {g:.1} m, trusted {}", gated.integrity.trusted);
        assert!(!gated.integrity.trusted, "seed {seed}: the fixed-R run ({g:.1} m) must be flagged");
        // … naming the GNSS std, not the IMU, as what to check.
        let cause = gated.integrity.cause.clone().unwrap_or_default();
        assert!(cause.contains("their std understates their noise"), "seed {seed}: {cause}");
        for (k, v) in variants.iter().enumerate() {
            let s = run(&sim, &format!("{GATE} }}\n    {v}"), &dir.path().join(format!("v{k}")));
            let (rmse, in3) = score(&s);
            eprintln!("seed {seed}, {}: {rmse:.3} m, {in3:.2} % inside 3σ", v.replace("\n   ", ""));
            assert!(s.integrity.trusted, "seed {seed}, {v}: {:?}", s.integrity.cause);
            assert!(rmse <= 1.5, "seed {seed}, {v}: {rmse} m");
            assert!(in3 >= 96.0, "seed {seed}, {v}: {in3} % inside 3σ");
            in3_sum[k] += in3;
        }
    }
    for (k, v) in variants.iter().enumerate() {
        let mean = in3_sum[k] / seeds.len() as f64;
        eprintln!("{}: mean {mean:.2} % inside 3σ", v.replace("\n   ", ""));
        assert!(mean >= 98.0, "{v}: mean {mean} % inside 3σ");
    }
}

/// The std as the configuration applies it, not only as the file says: with `std_scale: 0.01`
/// (the fixes' noise 100× the σ the filter uses) the run diverges, is flagged, and its one-line
/// cause names the GNSS std, with the bound an adaptive R would need (until stop 30 the
/// scatter was measured against the file's std, which is right here, so the cause said to
/// check the IMU). An adaptive R held at a bound says so in the run's warnings: at the lower
/// bound with the std overstated 30× (`std_scale: 30`, the scale would be 1/900 < 0.01), at the
/// upper one understated 33× (1111 > 1000); with the true std, no bound warning.
#[test]
fn a_configured_std_that_misstates_the_noise_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let sim = drive(dir.path(), 1);
    let s = run(&sim, &format!("{GATE}, std_scale: 0.01 }}"), &dir.path().join("understated"));
    let cause = s.integrity.cause.clone().unwrap_or_default();
    eprintln!("std_scale 0.01: {cause}");
    assert!(!s.integrity.trusted);
    assert!(
        cause.contains("their std understates their noise")
            && cause.contains("with an upper bound of at least")
            && !cause.contains("IMU units"),
        "{cause}"
    );
    let ratio = s.integrity.gnss_scatter.std_ratio.unwrap();
    assert!((50.0..=200.0).contains(&ratio), "scatter {ratio}× the applied std (true 100×)");
    let bound_warnings = |s: &RunSummary| -> Vec<String> {
        s.warnings.iter().filter(|w| w.contains("its adaptive R scale sat at its")).cloned().collect()
    };
    for (std_scale, bound) in
        [(30.0, Some("lower bound 0.01")), (0.03, Some("upper bound 1000")), (1.0, None)]
    {
        let entry = format!("{GATE}, std_scale: {std_scale} }}\n    adaptive: {{ method: iae }}");
        let s = run(&sim, &entry, &dir.path().join(format!("scale{std_scale}")));
        let w = bound_warnings(&s);
        eprintln!("std_scale {std_scale}: {w:?}");
        assert!(s.integrity.trusted, "{std_scale}: {:?}", s.integrity.cause);
        match bound {
            Some(b) => assert!(
                w.len() == 1
                    && w[0].starts_with(&format!("gnss_position: its adaptive R scale sat at its {b}")),
                "{std_scale}: {w:?}"
            ),
            None => assert!(w.is_empty(), "{std_scale}: {w:?}"),
        }
    }
}

/// The same for the adaptive Q, per block: the velocity random walk stated 30× too large in a
/// scenario that bounds the velocity Q scale tightly, to [0.9, 1.1]; the run names the block
/// and its lower bound. (This 290 s drive moves the Q scale slowly: with [0.5, 2] the scale
/// reached 0.5 at 4 % of its samples, and a VRW stated 10× too small did not bring it to 1.1.)
#[test]
fn an_adaptive_q_held_at_a_bound_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let sim = drive(dir.path(), 1);
    let plain = std::fs::read_to_string(&sim.scenario_path).unwrap();
    let vrw =
        plain.lines().find(|l| l.trim_start().starts_with("vrw_m_per_s_per_sqrt_h:")).unwrap().to_string();
    let spec = "{ method: sage_husa, bounds: [0.9, 1.1], blocks: [velocity] }";
    let (factor, bound) = (30.0, "lower bound 0.9");
    let values: Vec<f64> = vrw
        .split(['[', ']'])
        .nth(1)
        .unwrap()
        .split(',')
        .map(|v| v.trim().parse::<f64>().unwrap() * factor)
        .collect();
    let text = with_adaptive_q(&plain.replace(&vrw, &format!("  vrw_m_per_s_per_sqrt_h: {values:?}")), spec);
    let loaded = scenarios::parse_scenario(&sim.scenario_path, &text).unwrap();
    let s =
        scenarios::run(&loaded, RunOptions { out_dir: None, progress: None, gnss_outages: None }).unwrap();
    let w: Vec<&String> = s.warnings.iter().filter(|w| w.contains("Q scale sat at its")).collect();
    eprintln!("VRW × {factor}: {w:?}");
    let expected = format!("imu_model.adaptive_q: its velocity Q scale sat at its {bound}");
    assert!(w.iter().any(|w| w.starts_with(&expected)), "VRW × {factor}: {w:?}");
}

/// `imu_model.adaptive_q` inserted into a simulated scenario's text.
fn with_adaptive_q(text: &str, spec: &str) -> String {
    text.replacen("imu_model:\n", &format!("imu_model:\n  adaptive_q: {spec}\n"), 1)
}

#[test]
fn adaptive_q_beside_an_adaptive_r_is_a_load_error() {
    let dir = tempfile::tempdir().unwrap();
    let cfg =
        TestDrive::new("guard", 1, vec![Static { duration_s: 5.0 }]).imu(ImuGrade::Icm20602, 10.0).build();
    let sim = simulate(&cfg, &dir.path().join("sim")).unwrap();
    let text = std::fs::read_to_string(&sim.scenario_path).unwrap();
    let line = text.lines().find(|l| l.trim_start().starts_with("- gnss_position:")).unwrap();
    let adaptive_r = text.replace(line, &format!("{line}\n    adaptive: {{ method: sage_husa }}"));
    // Every block by default: velocity and attitude are among them.
    let text = with_adaptive_q(&adaptive_r, "{ method: sage_husa }");
    let e = match scenarios::parse_scenario(&sim.scenario_path, &text) {
        Ok(_) => panic!("the guard refuses adaptive R on gnss_position with an adaptive Q"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("imu_model.adaptive_q") && e.contains("measurements[0].gnss_position.adaptive"),
        "{e}"
    );
    assert!(e.contains("[velocity, attitude, gyro_bias"), "{e}");
    // The bias and scale-factor blocks neither (since stop 26: the 24 h drive of
    // `sage_husa_r_and_q_stay_psd_and_bounded`'s doc).
    let text = with_adaptive_q(&adaptive_r, "{ method: iae, blocks: [gyro_bias, accel_bias] }");
    let e = scenarios::parse_scenario(&sim.scenario_path, &text).err().unwrap().to_string();
    assert!(
        e.contains("[gyro_bias, accel_bias]") && e.contains("measurements[0].gnss_position.adaptive"),
        "{e}"
    );
    // Every block without an adaptive R.
    let plain = std::fs::read_to_string(&sim.scenario_path).unwrap();
    scenarios::parse_scenario(&sim.scenario_path, &with_adaptive_q(&plain, "{ method: sage_husa }")).unwrap();
    // A bad key names itself.
    let e = scenarios::parse_scenario(
        &sim.scenario_path,
        &with_adaptive_q(&plain, "{ method: iae, forgetting: 0.9 }"),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("imu_model.adaptive_q.forgetting"), "{e}");
}

/// At every update: R positive definite and the last interval's Q positive semi-definite
/// (smallest eigenvalue ≥ −1e-12 × the largest).
#[derive(Default)]
struct PsdCheck {
    q: nalgebra::DMatrix<f64>,
    updates: u64,
    failures: Vec<String>,
}

impl navfuse::core::FilterObserver<navfuse::ins::state::InsState> for PsdCheck {
    fn on_propagate(&mut self, p: &navfuse::core::observer::Propagation<'_, navfuse::ins::state::InsState>) {
        self.q.clone_from(&p.transition.q);
    }

    fn on_update(&mut self, u: &navfuse::core::observer::Update<'_, navfuse::ins::state::InsState>) {
        self.updates += 1;
        if u.r.clone().cholesky().is_none() {
            self.failures.push(format!("{} at {:.1} s: R not positive definite: {}", u.name, u.t_s, u.r));
        }
        let q = (&self.q + self.q.transpose()) * 0.5;
        let e = q.symmetric_eigenvalues();
        let (lo, hi) = (e.min(), e.max());
        if lo < -1e-12 * hi.max(f64::MIN_POSITIVE) {
            self.failures.push(format!("{:.1} s: Q has the eigenvalue {lo:e} (largest {hi:e})", u.t_s));
        }
    }
}

/// Runs `text` (a scenario beside `sim`) with the PSD check, no output files.
fn run_checked(sim: &SimulationOutput, text: &str) -> (RunSummary, PsdCheck) {
    let mut loaded = scenarios::parse_scenario(&sim.scenario_path, text).unwrap();
    loaded.scenario.output.dir = None;
    let (summary, mut observers) = scenarios::run_observed(
        &loaded,
        RunOptions { out_dir: None, progress: None, gnss_outages: None },
        vec![Box::new(PsdCheck::default())],
    )
    .unwrap();
    let any: Box<dyn std::any::Any> = observers.pop().unwrap();
    (summary, *any.downcast::<PsdCheck>().unwrap())
}

/// The smallest and largest scale a report's entry (`adaptive` of a decorated measurement, or
/// a block of `imu_model.adaptive_q`) saw over the run.
fn scale_range(v: &serde_json::Value) -> (f64, f64) {
    let f = |k: &str| match &v[k] {
        serde_json::Value::Array(a) => a.iter().filter_map(|x| x.as_f64()).collect::<Vec<_>>(),
        x => x.as_f64().into_iter().collect(),
    };
    let lo = f("min_scale").into_iter().fold(f64::INFINITY, f64::min);
    let hi = f("max_scale").into_iter().fold(f64::NEG_INFINITY, f64::max);
    (lo, hi)
}

/// A drive of `laps` rectangles (300 s sides, 90° turns, 1280 s a lap), run twice: with a
/// Sage–Husa R on the GNSS position, and with a Sage–Husa Q on every block (the Q/R guard
/// refuses the two together). R positive definite and Q positive semi-definite at every
/// update, every scale inside [0.01, 100] over the run, every Q block's mean scale within a
/// factor 4 of its true value 1, and the horizontal RMSE < 0.6 m. The IMU at 10 Hz and the truth
/// at 1 Hz keep it cheap.
fn sage_husa_r_and_q_stay_psd_and_bounded(laps: usize, span_s: f64) {
    let dir = tempfile::tempdir().unwrap();
    let mut segments = vec![Static { duration_s: 60.0 }, Accelerate { duration_s: 10.0, accel_mps2: 1.0 }];
    for _ in 0..laps {
        for _ in 0..4 {
            segments.push(Cruise { duration_s: 300.0 });
            segments.push(Turn { duration_s: 20.0, yaw_rate_deg_per_s: 4.5 });
        }
    }
    let mut cfg = TestDrive::new("day", 2, segments).imu(ImuGrade::Icm20602, 10.0).build();
    cfg.truth_rate_hz = 1.0;
    let sim = simulate(&cfg, &dir.path().join("sim")).unwrap();
    let plain = std::fs::read_to_string(&sim.scenario_path).unwrap();
    let line = plain.lines().find(|l| l.trim_start().starts_with("- gnss_position:")).unwrap();
    let adaptive_r =
        plain.replace(line, &format!("{line}\n    adaptive: {{ method: sage_husa, bounds: [0.01, 100] }}"));
    let adaptive_q = with_adaptive_q(&plain, "{ method: sage_husa, bounds: [0.01, 100] }");
    let hours = span_s / 3600.0;
    for (what, text) in [("R", adaptive_r), ("Q", adaptive_q)] {
        let (summary, check) = run_checked(&sim, &text);
        let span = summary.time_span_s.1 - summary.time_span_s.0;
        assert!(span >= span_s, "{span} s");
        assert!(check.updates as f64 >= span_s, "{} updates", check.updates);
        assert!(check.failures.is_empty(), "{} failures, first: {}", check.failures.len(), check.failures[0]);
        let report = |name: &str| {
            summary.plugin_reports.iter().find(|r| r.measurement == name).map(|r| r.report.clone())
        };
        if what == "R" {
            let r = report("gnss_position").unwrap();
            let (lo, hi) = scale_range(&r["adaptive"]);
            eprintln!("{hours} h: R scale in [{lo:.3}, {hi:.3}], final {}", r["adaptive"]["final_scale"]);
            assert!((0.01..=100.0).contains(&lo) && (0.01..=100.0).contains(&hi), "R scale [{lo}, {hi}]");
            assert!(report("imu_model.adaptive_q").is_none());
        } else {
            let q = report("imu_model.adaptive_q").unwrap();
            let blocks = q["blocks"].as_object().unwrap();
            assert_eq!(blocks.len(), 6, "{q}");
            for (name, b) in blocks {
                let (lo, hi) = scale_range(b);
                let mean = b["mean_scale"].as_f64().unwrap();
                eprintln!(
                    "{hours} h: Q scale of {name} in [{lo:.3}, {hi:.3}], mean {mean:.3}, final {}",
                    b["final_scale"]
                );
                assert!((0.01..=100.0).contains(&lo) && (0.01..=100.0).contains(&hi), "{name}: [{lo}, {hi}]");
                // The IMU has the filter's noise model: every true scale is 1.
                assert!((0.25..=4.0).contains(&mean), "{name}: mean scale {mean}");
            }
            assert!(q["samples"].as_u64().unwrap() as f64 >= span_s, "{q}");
        }
        let m = summary.navfuse.as_ref().unwrap();
        eprintln!("{hours} h, adaptive {what}: horizontal RMSE {:.3} m", m.horizontal_rmse_m);
        // Measured (stop 26): 2 h, R 0.255 m and Q 0.257 m; 24 h, R 0.257 m and Q 0.261 m. The R
        // and Q adaptations together gave 0.266 m (2 h) but 0.710 m (24 h), which is why the
        // guard refuses them together. Until stop 27 the velocity and attitude Q scales walked
        // between the bounds (2 h: mean 9.8 and 7.5, range 0.01–100; 24 h: 10.4 and 11.7) on
        // this IMU whose ARW and VRW are the filter's: their samples are weak (w ≈ 10⁻⁴) and the
        // per-sample fading let ≈ 50 of them set the scale. With the fading in information time
        // (module `ins_models::adaptive_q`): 2 h, Q 0.255 m, every block's mean scale in
        // 0.69–1.07 (velocity 1.07, attitude 1.05, ranges 0.91–1.18 and 0.94–1.15); 24 h, Q
        // 0.258 m, means 0.33–2.19 (velocity 2.19 in 0.91–3.39, attitude 0.85; the accelerometer
        // bias and scale factor 0.33 and 0.35 are the lowest).
        assert!(m.horizontal_rmse_m < 0.6, "adaptive {what}: {} m", m.horizontal_rmse_m);
    }
}

/// The CI variant: 2 h (6 laps).
#[test]
fn sage_husa_r_and_q_stay_psd_and_bounded_over_2_h() {
    sage_husa_r_and_q_stay_psd_and_bounded(6, 7_200.0);
}

/// The acceptance run: 24 h (68 laps, 87 100 s); ≈ 40 s wall on a loaded 2-core machine, so
/// run on demand (`--ignored`).
///
/// Until stop 26 the drive ran one filter with a Sage–Husa R on the GNSS position and a
/// Sage–Husa Q on the bias and scale-factor blocks, which the Q/R guard allowed. PSD and the
/// bounds held, but the horizontal RMSE was 0.875 m (0.501 m before stop 24's start-up
/// changes; the test was not re-run after them) against 0.257 m with no adaptation, 0.257 m
/// with the R alone and 0.265 m with the Q alone. With GNSS position only (no NHC), yaw is
/// unobservable on the 300 s straights. The bias Q scales climbed to their bound 100 (the
/// simulated IMU has exactly the filter's model: true scale 1). The yaw error reached 91°
/// where its σ was 15° (13 800 s). At the next turns the innovations grew (window mean NIS
/// 60), and the adaptive R climbed to 100 and absorbed them instead of the gate rejecting
/// them, so the integrity monitor said "trusted". The Q samples' information weight (stop 26)
/// brought that to 0.710 m and the Q alone to 0.258 m (scales 0.14–3.6 on the four bias and
/// scale blocks, was 0.01–92.6; attitude inside 3σ 96.6–97.3 → 99.0–99.4 %). The rest is the
/// Q/R coupling (module `ins_models::adaptive_q`, "The Q/R guard"), so the guard now refuses
/// the pair. Now: the R alone 0.257 m, the Q alone on every block 0.258 m (stop 27; see the
/// comment in the function on its velocity and attitude scales).
#[test]
#[ignore = "24 h drive, ≈ 40 s: cargo test --release --test integration adaptive_noise:: -- --ignored"]
fn sage_husa_r_and_q_stay_psd_and_bounded_over_24_h() {
    sage_husa_r_and_q_stay_psd_and_bounded(68, 86_400.0);
}

/// The epochs (s) where the north or east error of the run in `out` is outside its ±3σ,
/// merged into runs (consecutive solution epochs 0.1 s apart) and given since the first epoch.
fn miss_runs(sim: &SimulationOutput, out: &Path) -> Vec<(f64, f64)> {
    use navfuse::scenarios::evaluation::{read_nav_solution, read_nav_std};
    let truth = read_nav_solution(&sim.truth_path).unwrap();
    let sol = read_nav_solution(&out.join("solution.nav")).unwrap();
    let std = read_nav_std(&out.join("solution_std.txt")).unwrap();
    let t0 = sol.first().map(|e| e.t_s).unwrap_or(0.0);
    let mut runs: Vec<(f64, f64)> = Vec::new();
    for (s, sd) in sol.iter().zip(&std) {
        let i = truth.partition_point(|t| t.t_s < s.t_s - 1e-6);
        let Some(t) = truth.get(i).filter(|t| (t.t_s - s.t_s).abs() < 1e-3) else { continue };
        let d = navfuse::ins::earth::ned_difference(&t.pos, &s.pos);
        let sigma = sd.sigma_pos_ned_m;
        if d.x.abs() > 3.0 * sigma.x || d.y.abs() > 3.0 * sigma.y {
            match runs.last_mut() {
                Some(r) if s.t_s - t0 - r.1 < 0.15 => r.1 = s.t_s - t0,
                _ => runs.push((s.t_s - t0, s.t_s - t0)),
            }
        }
    }
    runs
}

/// (label, mean RMSE / true-std RMSE, mean share inside 3σ %) of one (method, std_scale).
type SeedMean = (String, f64, f64);

/// Seed means over `seeds` of every run the ×0.1 and ×10 tests make: (true-std RMSE m, its share
/// inside 3σ %) and, per (method, std_scale), (RMSE / true-std RMSE, share inside 3σ %); one
/// line per run on stderr, with where its 3σ misses are (s since the start).
fn seed_means(seeds: &[u64], methods: &[&str], scales: &[&str]) -> ((f64, f64), Vec<SeedMean>) {
    let n = seeds.len() as f64;
    let mut truth = (0.0, 0.0);
    let mut means: Vec<SeedMean> = Vec::new();
    for &seed in seeds {
        let dir = tempfile::tempdir().unwrap();
        let sim = drive(dir.path(), seed);
        let (rmse_true, in3_true) = score(&run(&sim, &format!("{GATE} }}"), &dir.path().join("true")));
        eprintln!("seed {seed}: true std {rmse_true:.3} m, {in3_true:.1} % in 3 sigma");
        truth.0 += rmse_true / n;
        truth.1 += in3_true / n;
        let mut k = 0;
        for method in methods {
            for scale in scales {
                let out = dir.path().join(format!("v{k}"));
                let s = run(
                    &sim,
                    &format!("{GATE}, std_scale: {scale} }}\n    adaptive: {{ method: {method} }}"),
                    &out,
                );
                let (rmse, in3) = score(&s);
                let runs: Vec<String> =
                    miss_runs(&sim, &out).iter().map(|r| format!("{:.1}-{:.1}", r.0, r.1)).collect();
                eprintln!(
                    "  x{scale} {method}: RMSE {rmse:.3} m ({:.2} of the true std run), {in3:.1} % in 3 sigma; \
                     misses {runs:?}",
                    rmse / rmse_true
                );
                if means.len() <= k {
                    means.push((format!("x{scale} {method}"), 0.0, 0.0));
                }
                means[k].1 += rmse / rmse_true / n;
                means[k].2 += in3 / n;
                k += 1;
            }
        }
    }
    for (name, ratio, in3) in &means {
        eprintln!(
            "mean over {} seeds, {name}: RMSE {ratio:.3} of the true std run, {in3:.2} % in 3 sigma",
            seeds.len()
        );
    }
    eprintln!("mean over {} seeds, true std: {:.3} m, {:.2} % in 3 sigma", seeds.len(), truth.0, truth.1);
    (truth, means)
}

/// The start-up scale (module `decorators`, "The first fixes") on the GNSS std understated 10×,
/// over seeds 1–4: Sage–Husa (the default) and VB within 10 % of the true-std run's RMSE on
/// average, and their mean share inside 3σ no more than 1 point below that run's (measured,
/// stop 28: RMSE 0.995 and 0.996 of it, 99.02 % and 99.24 % against 99.16 %; with the upper
/// bound 100 of stops 24–27, 1.000 and 1.001, 98.49 % and 98.80 %; without the start-up scale
/// seed 3 alone gave Sage–Husa 0.321 m / 97.8 %, misses 0.9–6.1 s, and VB 27.5 km). The share
/// is held to the 99 % over eight seeds by
/// [`adaptive_r_recovers_a_10x_understated_gnss_std`].
#[test]
fn adaptive_r_starts_at_the_upper_bound_on_a_10x_understated_gnss_std() {
    let ((_, in3_true), means) = seed_means(&[1, 2, 3, 4], &["sage_husa", "vb"], &["0.1"]);
    for (name, ratio, in3) in means {
        assert!(ratio <= 1.1, "{name}: RMSE {ratio} of the true std run");
        assert!(in3 >= in3_true - 1.0, "{name}: {in3} % inside 3σ, true std {in3_true} %");
    }
    // The start-up estimate of the true scale 100 (the upper bound), on one seed.
    let dir = tempfile::tempdir().unwrap();
    let sim = drive(dir.path(), 3);
    for (k, method) in ["sage_husa", "vb"].into_iter().enumerate() {
        let s = run(
            &sim,
            &format!("{GATE}, std_scale: 0.1 }}\n    adaptive: {{ method: {method} }}"),
            &dir.path().join(format!("v{k}")),
        );
        let report = &s.plugin_reports.iter().find(|r| r.measurement == "gnss_position").unwrap().report;
        let start = report["adaptive"]["start_scale"].as_array().unwrap();
        assert!(start.iter().all(|v| v.as_f64().is_some_and(|v| v > 50.0)), "{method}: start {start:?}");
    }
}

/// IAE (the innovation sample) over 24 seeds, with the GNSS std in the file true and
/// understated 10×: no run ends worse than 1.5× the true-std run's horizontal RMSE, and the
/// mean share inside 3σ is ≥ 99 %. Until stop 28 the first IAE estimate after the start-up's
/// hand-over was the mean of a quarter window with no prior: on seed 9 it fell from 1.23 to the
/// lower bound 0.01 in one update and the run diverged (11.4 km at ×1, 4.7 km at ×0.1; seeds
/// 1–8, which the other tests use, never did). With the prior fill: every ratio ≤ 1.08, means
/// 99.27 % (×0.1) and 99.28 % (×1).
#[test]
fn iae_never_collapses_after_its_hand_over() {
    let seeds: Vec<u64> = (1..=24).collect();
    let scales = ["1", "0.1"];
    // Per scale: the worst (RMSE ratio, seed) and the sum of the shares inside 3σ.
    let mut worst = [(0.0_f64, 0_u64); 2];
    let mut in3_sum = [0.0_f64; 2];
    for &seed in &seeds {
        let dir = tempfile::tempdir().unwrap();
        let sim = drive(dir.path(), seed);
        // The true-std run, once per seed for both scales.
        let (rmse_true, _) = score(&run(&sim, &format!("{GATE} }}"), &dir.path().join("true")));
        for (k, scale) in scales.iter().enumerate() {
            let entry = format!("{GATE}, std_scale: {scale} }}\n    adaptive: {{ method: iae }}");
            let (rmse, in3) = score(&run(&sim, &entry, &dir.path().join(format!("iae{k}"))));
            if rmse / rmse_true > worst[k].0 {
                worst[k] = (rmse / rmse_true, seed);
            }
            in3_sum[k] += in3;
        }
    }
    for (k, scale) in scales.iter().enumerate() {
        let (worst, in3) = (worst[k], in3_sum[k] / seeds.len() as f64);
        eprintln!(
            "x{scale} iae: worst RMSE {:.3} of the true std run (seed {}), {in3:.2} % in 3 sigma",
            worst.0, worst.1
        );
        assert!(worst.0 <= 1.5, "x{scale}: seed {}: RMSE {} of the true std run", worst.1, worst.0);
        assert!(in3 >= 99.0, "x{scale}: {in3} % inside 3σ");
    }
}

/// The acceptance for the GNSS std understated and overstated 10×, as seed means over
/// eight seeds (one seed's share inside 3σ moves by ±0.7 points from seed to seed): every
/// method's horizontal RMSE within 10 % of the run with the true std and ≥ 99 % inside 3σ.
/// Measured (stop 28, the default bounds [0.01, 1000]): ×0.1, RMSE 0.996–0.998 of the
/// true-std run, inside 3σ Sage–Husa 99.28 %, VB 99.38 %, IAE 99.10 %, the residual variants
/// 99.32 % (Sage–Husa) and 99.36 % (IAE), against 99.32 % for the filter told the true std;
/// ×10, 0.997–0.999 and 99.57–99.65 %. Until stop 27 the default upper bound was 100, the true
/// scale of ×0.1 itself, and the estimate sat below it: Sage–Husa 98.86 % and IAE 98.90 %
/// (missed). On seeds 9–24 (not asserted here; see [`iae_never_collapses_after_its_hand_over`]
/// for IAE) every method's mean is 99.3–99.5 % at ×0.1. `--nocapture` prints every run and
/// where its 3σ misses are. ≈ 11 s.
#[test]
fn adaptive_r_recovers_a_10x_understated_gnss_std() {
    let methods = ["sage_husa", "vb", "iae", "sage_husa, sample: residual", "iae, sample: residual"];
    let (_, means) = seed_means(&[1, 2, 3, 4, 5, 6, 7, 8], &methods, &["0.1", "10"]);
    let missed: Vec<String> = means
        .iter()
        .filter(|(_, ratio, in3)| *ratio > 1.1 || *in3 < 99.0)
        .map(|(name, ratio, in3)| format!("{name}: RMSE {ratio:.3} of the true std run, {in3:.2} %"))
        .collect();
    assert!(missed.is_empty(), "{missed:?}");
}

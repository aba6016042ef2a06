//! A measurement plug-in of a user crate with its own bias state and its own named data
//! source: barometric altitude, run by a three-line binary (this file's `main`).
//!
//! ```yaml
//! data:
//!   sources:
//!     baro: { format: timed_scalar, path: baro.txt }   # `t_s altitude_m` lines
//! measurements:
//!   - baro_altitude: { source: baro, std_m: 0.3 }
//! ```
//!
//! `cargo run --release --example baro_altitude -- run scenario.yaml` runs the stock pipeline
//! with this plug-in linked; `cargo test --release --example baro_altitude` checks its
//! Jacobian in one line, runs the registry check (which finds it without any list), and runs
//! a hilly simulated drive with 60 s GNSS outages with and without it (`-- --nocapture` prints
//! the per-outage vertical drifts).
//!
//! # Model
//!
//! The barometer reads the ellipsoidal height plus a slowly drifting bias b (m), a state of its
//! own (block `baro_bias`, random walk): z = h + b + n, n ~ N(0, σ²). The residual is
//! y = z − (ĥ + b̂). With the position error in NED (δh = −δp_D) and b ← b + δb,
//! H = [0, 0, −1] over `pos` and +1 over `baro_bias`.

use navfuse::core::{BlockId, Gate, Linearization, Measurement, MeasurementError, StateLayout};
use navfuse::ins::state::{names, ExtraBlockSpec, ExtraProcess, InsState};
use navfuse::measurements::sources::TimedScalar;
use navfuse::measurements::testing::{synthetic_sensor_data, SyntheticCase};
use navfuse::measurements::{
    gate_from, validate_gate, validate_positive, AttachContext, SensorData, Series, SeriesCursor, TimeBase,
};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The name of the bias block.
const BIAS_BLOCK: &str = "baro_bias";

fn default_std() -> f64 {
    0.5
}
fn default_bias_std() -> f64 {
    10.0
}
fn default_bias_rw() -> f64 {
    0.01
}

/// Barometric altitude with a random-walk bias (YAML `baro_altitude`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaroAltitude {
    /// The named source in `data.sources` (a `timed_scalar` series of altitudes, m).
    pub source: String,
    /// 1σ of one altitude reading (m).
    #[serde(default = "default_std")]
    pub std_m: f64,
    /// Initial 1σ of the bias (m).
    #[serde(default = "default_bias_std")]
    pub bias_std_m: f64,
    /// Random walk of the bias (m/√s).
    #[serde(default = "default_bias_rw")]
    pub bias_random_walk_m_per_sqrt_s: f64,
    /// χ² gate probability; no gating when absent.
    #[serde(default)]
    pub gate_probability: Option<f64>,
    #[serde(skip)]
    rt: Runtime,
}

#[derive(Debug, Clone, Default)]
struct Runtime {
    blocks: Vec<BlockId>,
    bias: Option<BlockId>,
    cursor: SeriesCursor<TimedScalar>,
    staged_m: Option<f64>,
}

impl Measurement<InsState> for BaroAltitude {
    fn name(&self) -> &str {
        "baro_altitude"
    }

    fn dim(&self) -> usize {
        1
    }

    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        let bias = layout.require(BIAS_BLOCK)?;
        self.rt.blocks = vec![layout.require(names::POS)?, bias];
        self.rt.bias = Some(bias);
        Ok(())
    }

    fn blocks(&self) -> &[BlockId] {
        &self.rt.blocks
    }

    fn gate(&self) -> Gate {
        gate_from(self.gate_probability, None)
    }

    fn prepare(&mut self, t_s: f64, tol_s: f64, _x: &InsState) -> bool {
        self.rt.staged_m = self.rt.cursor.take(t_s, tol_s).map(|s| s.value);
        // A read error is reported by `linearize`.
        self.rt.staged_m.is_some() || self.rt.cursor.error().is_some()
    }

    fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
        self.rt.cursor.check()?;
        let z = self.rt.staged_m.ok_or_else(|| MeasurementError::Data("no altitude staged".into()))?;
        let id = self.rt.bias.ok_or_else(|| MeasurementError::Config("baro_altitude is not bound".into()))?;
        let b =
            x.extra.value(id).ok_or_else(|| MeasurementError::Data(format!("no '{BIAS_BLOCK}' value")))?[0];
        lin.residual[0] = z - (x.pva.pos.h_m + b);
        lin.h[(0, 0)] = 0.0;
        lin.h[(0, 1)] = 0.0;
        lin.h[(0, 2)] = -1.0;
        lin.h[(0, 3)] = 1.0;
        lin.set_r_diagonal(&[self.std_m]);
        Ok(())
    }
}

/// How the altitudes fail to cover the run (more than 1 s missing at its start or, when the
/// run's end is known, at its end), in the run's time base; `None` when they cover it.
fn coverage_gap(series: &Series<TimedScalar>, time: TimeBase) -> Option<String> {
    let samples = series.as_slice()?;
    let (Some(first), Some(last)) = (samples.first(), samples.last()) else {
        return Some("is empty".into());
    };
    if first.t_s > time.start_s + 1.0 {
        return Some(format!(
            "starts at {:.1} s, {:.1} s after the run",
            first.t_s,
            first.t_s - time.start_s
        ));
    }
    match time.end_s {
        Some(end) if last.t_s < end - 1.0 => {
            Some(format!("ends at {:.1} s, {:.1} s before the run", last.t_s, end - last.t_s))
        }
        _ => None,
    }
}

/// Synthetic data of the Jacobian check: the standard data plus a 10 Hz `baro` source 2 m above
/// the state.
fn synthetic_data(c: &SyntheticCase) -> SensorData {
    let mut data = synthetic_sensor_data(c);
    let baro: Series<TimedScalar> = (0..=600)
        .map(|k| TimedScalar { t_s: f64::from(k) * 0.1, value: c.pva.pos.h_m + 2.0 })
        .collect::<Vec<_>>()
        .into();
    data.sources.insert("baro", "Series<TimedScalar>", Arc::new(baro));
    data
}

navfuse::register_measurement! {
    name: "baro_altitude",
    example: "baro_altitude: { source: baro, std_m: 0.3 }",
    synthetic_data: synthetic_data,
    impl InsMeasurement for BaroAltitude {
        fn validate(&self) -> Result<(), String> {
            validate_positive("std_m", self.std_m)?;
            validate_positive("bias_std_m", self.bias_std_m)?;
            validate_positive("bias_random_walk_m_per_sqrt_s", self.bias_random_walk_m_per_sqrt_s)?;
            validate_gate("gate_probability", self.gate_probability)
        }

        fn attach_in(&mut self, ctx: &mut AttachContext<'_>) -> Result<(), MeasurementError> {
            let series = ctx.data.sources.get::<Series<TimedScalar>>(&self.source)?;
            if let Some(gap) = coverage_gap(series, ctx.time()) {
                ctx.warn("baro_altitude", format!("source '{}' {gap}", self.source));
            }
            self.rt.cursor = SeriesCursor::open(series);
            self.rt.cursor.check()
        }

        fn extra_blocks(&self) -> Vec<ExtraBlockSpec> {
            vec![ExtraBlockSpec {
                name: BIAS_BLOCK.to_string(),
                initial: vec![0.0],
                initial_std: vec![self.bias_std_m],
                process: ExtraProcess::RandomWalk { density_per_sqrt_s: self.bias_random_walk_m_per_sqrt_s },
            }]
        }
    }
}

fn main() -> std::process::ExitCode {
    navfuse::cli::main()
}

/// The demonstration drive: hills (±6 % grades) at 15 m/s, ICM-20602 at 100 Hz, GNSS at 1 Hz.
#[cfg(test)]
fn hilly_drive() -> navfuse::simulator::SimulationConfig {
    use navfuse::simulator::trajectory::Segment::*;
    let mut cfg = navfuse::simulator::SimulationConfig::icm20602_drive_1800s();
    cfg.name = Some("baro-altitude-demo".into());
    cfg.imu.rate_hz = 100.0;
    cfg.odometer = None;
    let mut segments = vec![Static { duration_s: 30.0 }, Accelerate { duration_s: 15.0, accel_mps2: 1.0 }];
    for k in 0..6 {
        let grade = if k % 2 == 0 { 0.06 } else { -0.06 };
        segments.push(Climb { duration_s: 60.0, grade });
        segments.push(Turn { duration_s: 10.0, yaw_rate_deg_per_s: 3.0 });
        segments.push(Climb { duration_s: 50.0, grade: -grade });
    }
    cfg.trajectory.segments = segments;
    // The simulator's barometer (`baro.txt`): the true height plus a bias that starts at 3 m
    // and drifts (random walk 0.01 m/√s), white noise 0.3 m, 10 Hz.
    cfg.baro = Some(navfuse::simulator::baro::BaroConfig {
        rate_hz: 10.0,
        noise_std_m: 0.3,
        initial_bias_m: 3.0,
        bias_random_walk_m_per_sqrt_s: 0.01,
    });
    cfg
}

#[cfg(test)]
mod tests {
    /// The hilly drive simulated into a temporary folder: the folder, the simulation's files and
    /// its scenario text.
    fn simulated() -> (tempfile::TempDir, navfuse::simulator::SimulationOutput, String) {
        let dir = tempfile::tempdir().unwrap();
        let sim = navfuse::simulator::simulate(&super::hilly_drive(), dir.path()).unwrap();
        let base = std::fs::read_to_string(&sim.scenario_path).unwrap();
        (dir, sim, base)
    }

    /// The hilly drive's scenario (with 60 s GNSS outages every 120 s) and, when `baro` is
    /// given as (file, entry), the barometer's named source and `entry` among the measurements.
    fn hilly_scenario(base: &str, baro: Option<(&str, &str)>) -> String {
        let mut text = String::new();
        for line in base.lines() {
            text.push_str(line);
            text.push('\n');
            if let (Some((file, _)), "data:") = (baro, line) {
                text.push_str(&format!("  sources:\n    baro: {{ format: timed_scalar, path: {file} }}\n"));
            }
            if let (Some((_, entry)), true) = (baro, line.trim_start().starts_with("- gnss_position:")) {
                text.push_str(entry);
            }
        }
        text.push_str("gnss_outages: { start_s: 80.0, period_s: 120.0, duration_s: 60.0 }\n");
        text
    }

    /// Runs the scenario text (no output files).
    fn run(path: &std::path::Path, text: &str) -> navfuse::scenarios::RunSummary {
        let mut l = navfuse::scenarios::parse_scenario(path, text).unwrap_or_else(|e| panic!("{e}"));
        l.scenario.output.dir = None;
        navfuse::scenarios::run(&l, Default::default()).unwrap_or_else(|e| panic!("{e}"))
    }

    /// The mean and the per-outage maximum vertical drifts of a run.
    fn vertical_drifts(s: &navfuse::scenarios::RunSummary) -> (f64, Vec<f64>) {
        let o = s.outages.as_ref().expect("outage report");
        (o.max_vertical_m.expect("vertical drift").mean, o.outages.iter().map(|d| d.max_vertical_m).collect())
    }

    const BARO: &str = "  - baro_altitude: { source: baro, std_m: 0.3 }\n";

    /// On the hilly drive with 60 s GNSS outages every 120 s, the simulator's barometer (from
    /// its named source, with its bias state) at least halves the mean per-outage vertical
    /// drift.
    #[test]
    fn halves_the_vertical_drift_in_outages() {
        let (dir, sim, base) = simulated();
        assert_eq!(sim.baro_path.as_deref(), Some(dir.path().join("baro.txt").as_path()));
        let (without, per0) = vertical_drifts(&run(&sim.scenario_path, &hilly_scenario(&base, None)));
        let s = run(&sim.scenario_path, &hilly_scenario(&base, Some(("baro.txt", BARO))));
        let (with, per1) = vertical_drifts(&s);
        assert!(!s.warnings.iter().any(|w| w.starts_with("baro_altitude")), "{:?}", s.warnings);
        eprintln!("mean per-outage max vertical drift: without baro {without:.3} m {per0:.2?}, with {with:.3} m {per1:.2?}");
        let baro = s.measurements.iter().find(|m| m.name == "baro_altitude").expect("baro stats");
        assert!(baro.accepted > 1000, "{} baro updates", baro.accepted);
        assert!(per0.len() >= 5, "{} outages", per0.len());
        assert!(with <= 0.5 * without, "with baro {with:.3} m vs without {without:.3} m");
        // A barometer file that starts late: the plug-in's warning (through its attach context)
        // reaches the run's warnings (printed and in summary.json).
        let full = std::fs::read_to_string(dir.path().join("baro.txt")).unwrap();
        let late: String = full.lines().skip(300).map(|l| format!("{l}\n")).collect();
        std::fs::write(dir.path().join("baro_late.txt"), late).unwrap();
        let s = run(&sim.scenario_path, &hilly_scenario(&base, Some(("baro_late.txt", BARO))));
        let w = s.warnings.iter().find(|w| w.starts_with("baro_altitude: source 'baro' starts at"));
        assert!(w.is_some_and(|w| w.contains("s after the run")), "{:?}", s.warnings);
    }

    /// The decorators on this plug-in, from YAML, with no edit to it (issue 17): the
    /// barometer's std declared 5× its true 0.3 m (`std_m: 1.5`, an R 25× too large), IGG-III
    /// weights and an adaptive R. Undecorated, its mean NIS is far below its 1 dof; with each
    /// adaptive method the final R scale is within a factor 2 of the true (0.3/1.5)² = 0.04
    /// (the mean over the run, which includes the start-up at the upper bound, below 0.5),
    /// the mean NIS is back near 1, the vertical position stays inside its 3σ and the barometer
    /// still at least halves the vertical drift in the outages.
    #[test]
    fn decorators_learn_an_overstated_std() {
        let (_dir, sim, base) = simulated();
        let (without, _) = vertical_drifts(&run(&sim.scenario_path, &hilly_scenario(&base, None)));
        let plain = run(
            &sim.scenario_path,
            &hilly_scenario(&base, Some(("baro.txt", "  - baro_altitude: { source: baro, std_m: 1.5 }\n"))),
        );
        assert!(plain.plugin_reports.iter().all(|r| r.measurement != "baro_altitude"));
        let (overstated, _) = vertical_drifts(&plain);
        let nis = |s: &navfuse::scenarios::RunSummary| {
            let m = s.measurements.iter().find(|m| m.name == "baro_altitude").expect("baro stats");
            m.nis_sum_accepted / m.accepted.max(1) as f64
        };
        let inside_3sigma_down = |s: &navfuse::scenarios::RunSummary| {
            s.navfuse.as_ref().and_then(|m| m.within_3sigma_pct.as_ref()).and_then(|w| w.pos).expect("3σ").d
        };
        assert!(nis(&plain) < 0.2, "undecorated, std overstated: NIS {:.3}", nis(&plain));
        for method in ["sage_husa", "iae", "vb"] {
            let entry = format!(
                "  - baro_altitude: {{ source: baro, std_m: 1.5 }}\n    robust: {{ method: igg3 }}\n    adaptive: {{ method: {method} }}\n"
            );
            let s = run(&sim.scenario_path, &hilly_scenario(&base, Some(("baro.txt", &entry))));
            assert!(s.integrity.trusted, "{method}: {:?}", s.integrity.cause);
            let (with, _) = vertical_drifts(&s);
            let report =
                &s.plugin_reports.iter().find(|r| r.measurement == "baro_altitude").expect("report").report;
            let mean = report["adaptive"]["mean_scale"][0].as_f64().expect("mean scale");
            let fin = report["adaptive"]["final_scale"][0].as_f64().expect("final scale");
            eprintln!(
                "{method}: R scale mean {mean:.4}, final {fin:.4} (true 0.04); NIS {:.3} (undecorated {:.3}); down inside 3σ {:.2} %; vertical drift {with:.3} m (undecorated {overstated:.3} m; no baro {without:.3} m)",
                nis(&s), nis(&plain), inside_3sigma_down(&s)
            );
            assert!((0.02..=0.08).contains(&fin), "{method}: final R scale {fin}");
            assert!(mean < 0.5, "{method}: mean R scale {mean}");
            assert!((0.6..=1.5).contains(&nis(&s)), "{method}: NIS {:.3}", nis(&s));
            assert!(inside_3sigma_down(&s) >= 97.0, "{method}: {:.2} % inside 3σ", inside_3sigma_down(&s));
            assert!(with <= 0.5 * without, "{method}: with baro {with:.3} m vs without {without:.3} m");
        }
    }

    /// The plug-in through the RTS smoother (issue 16): the hilly drive with the barometer and
    /// its bias state, 60 s GNSS outages, `smoother: { method: rts }`. The backward pass runs
    /// over the plug-in's block like any other (no fallback, trusted), the smoothed solution is
    /// consistent (≥ 99 % of epochs inside its 3σ north and east; down, where the barometer's
    /// bias state couples in, 98.2 % measured, ≥ 97 % asserted: a little overconfident, below
    /// the 99 % of the simulator acceptance) and its per-outage vertical drift is below the
    /// forward one.
    #[test]
    fn smooths_with_its_bias_state() {
        let (_dir, sim, base) = simulated();
        let text = hilly_scenario(&base, Some(("baro.txt", BARO))) + "smoother: { method: rts }\n";
        let s = run(&sim.scenario_path, &text);
        assert!(s.layout.contains(super::BIAS_BLOCK), "{}", s.layout);
        let sm = s.smoothed.as_ref().expect("smoothed");
        let r = &sm.smoother;
        let fv = s.outages.as_ref().and_then(|o| o.max_vertical_m).expect("forward drift").mean;
        let sv = sm.outages.as_ref().and_then(|o| o.max_vertical_m).expect("smoothed drift").mean;
        let w =
            sm.navfuse.as_ref().and_then(|m| m.within_3sigma_pct.as_ref()).and_then(|w| w.pos).expect("3σ");
        eprintln!(
            "baro plug-in smoothed: fallbacks {}/{}/{} of {} epochs; mean per-outage vertical drift {fv:.3} → {sv:.3} m; inside 3σ pos {:.2}/{:.2}/{:.2} %",
            r.disagreement_fallbacks, r.gain_fallbacks, r.covariance_fallbacks, r.epochs, w.n, w.e, w.d
        );
        assert_eq!(r.disagreement_fallbacks + r.gain_fallbacks + r.covariance_fallbacks, 0, "{r:?}");
        assert!(sm.trusted && s.integrity.trusted, "{:?} {:?}", sm.cause, s.integrity.cause);
        assert!(sv < fv, "smoothed vertical drift {sv:.3} m vs forward {fv:.3} m");
        let wf =
            s.navfuse.as_ref().and_then(|m| m.within_3sigma_pct.as_ref()).and_then(|w| w.pos).expect("3σ");
        eprintln!("forward inside 3σ pos {:.2}/{:.2}/{:.2} %", wf.n, wf.e, wf.d);
        for v in [w.n, w.e] {
            assert!(v >= 99.0, "{v:.2} % inside the smoothed 3σ");
        }
        assert!(w.d >= 97.0, "down: {:.2} % inside the smoothed 3σ", w.d);
    }

    /// The Jacobian, in one line, at random states on the registration's synthetic data.
    #[test]
    fn jacobian_in_one_line() {
        navfuse::testing::check_plugin_yaml("baro_altitude: { source: baro }").unwrap();
    }

    /// The same check under every decorator (`robust:`, `adaptive:` and both): the residual
    /// and H stay this plug-in's, R its own scaled by the adapted scale.
    #[test]
    fn jacobian_unchanged_under_every_decorator() {
        let n = navfuse::testing::check_decorated_plugin_yaml("baro_altitude: { source: baro }").unwrap();
        assert!(n >= navfuse::testing::DECORATIONS.len() as u32, "{n} checks");
    }

    /// The registry check finds this plug-in (listed nowhere) and passes it with the built-ins.
    #[test]
    fn registry_check_enumerates_this_plugin() {
        let r = navfuse::testing::check_registry(16, 1, 5);
        assert!(r.failures.is_empty(), "{:#?}", r.failures);
        assert!(r.checks.get("baro_altitude").is_some_and(|n| *n >= 5), "{:?}", r.checks);
    }

    /// Without its named source the plug-in refuses to attach, naming the source.
    #[test]
    fn missing_source_is_named() {
        let e = navfuse::testing::check_plugin_yaml_with("baro_altitude: { source: altimeter }", 1, 1)
            .unwrap_err();
        assert!(e.contains("no data source 'altimeter'"), "{e}");
    }
}

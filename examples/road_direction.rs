//! A measurement plug-in defined outside the workspace crates: a "road direction" constraint.
//!
//! While the vehicle drives along a road whose azimuth is known from a map, its heading is
//! that azimuth up to a noise (the car follows the lane). The configuration lists the straight
//! stretches as `[t_start_s, t_end_s, azimuth_deg]` (times in the data's time scale, GPS
//! seconds of week for KF-GINS files; azimuth clockwise from north):
//!
//! ```yaml
//! measurements:
//!   - road_direction: { segments: [[345640.0, 345700.0, 30.0]], std_deg: 0.5, interval_s: 1.0 }
//! ```
//!
//! # Model
//!
//! z = ψ_road, h(x) = ψ(x), the yaw of C_b^n (ZYX Euler angles, `quaternion_to_euler`), and
//! the residual is y = wrap_π(ψ_road − ψ(x̂)).
//!
//! # Jacobian (C_true = exp(φ×) Ĉ, Ĉ = Ĉ_b^n)
//!
//! ψ = atan2(C₂₁, C₁₁) with C₁₁ = cψ cθ, C₂₁ = sψ cθ, C₃₁ = −sθ. To first order
//! δC = (φ×) C, so δC₁₁ = −φ_z C₂₁ + φ_y C₃₁ and δC₂₁ = φ_z C₁₁ − φ_x C₃₁, and
//!
//! > δψ = (C₁₁ δC₂₁ − C₂₁ δC₁₁)/(C₁₁² + C₂₁²) = φ_z + tan θ (cos ψ φ_x + sin ψ φ_y),
//!
//! so H = ∂ψ/∂φ = [cos ψ tan θ, sin ψ tan θ, 1] over the `att` block (nothing else). The
//! signs of the tilt terms are those of the core's left-multiplied attitude error; `main`
//! confirms them numerically through the retraction before it runs anything (it is covered by
//! the generic Jacobian check with one line:
//! `navfuse::testing::check_plugin_yaml("road_direction: { segments: [[0.0, 60.0, 30.0]] }")`),
//! and so do the `#[test]`s of this file (`cargo test --release --example road_direction`, part of
//! the workspace's tests), also under every decorator
//! (`navfuse::testing::check_decorated_plugin_yaml`) and decorated from YAML in the drive.
//! Near θ = ±90° the yaw is undefined; a land vehicle never gets there.
//!
//! # The demonstration
//!
//! `cargo run --release --example road_direction` simulates a 380 s drive (ICM-20602 at
//! 100 Hz, GNSS at 1 Hz), takes the straight stretches (`cruise` and `accelerate` segments of
//! the trajectory, at the heading they keep) as the "map", removes the GNSS for 30 s in each
//! of them and runs the simulator's scenario with the NHC, with and without the road direction,
//! printing the horizontal drift inside the outages.

use estimator_core::{BlockId, Linearization, Measurement, MeasurementError, StateLayout};
use navfuse::core as estimator_core;
use navfuse::ins::rotation::{quaternion_to_euler, wrap_pi};
use navfuse::ins::state::{names, InsState};
use navfuse::scenarios::{self, RunOptions, RunSummary};
use serde::{Deserialize, Serialize};

fn default_std_deg() -> f64 {
    1.0
}

fn default_interval() -> f64 {
    1.0
}

/// Heading = the map's road azimuth on the listed straight stretches (YAML `road_direction`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadDirection {
    /// Straight stretches `[t_start_s, t_end_s, azimuth_deg]`.
    pub segments: Vec<[f64; 3]>,
    /// 1σ of the heading about the road azimuth (deg).
    #[serde(default = "default_std_deg")]
    pub std_deg: f64,
    /// Minimum time between two updates (s).
    #[serde(default = "default_interval")]
    pub interval_s: f64,
    #[serde(skip)]
    rt: Runtime,
}

#[derive(Debug, Clone, Default)]
struct Runtime {
    blocks: Vec<BlockId>,
    last_s: Option<f64>,
    /// The azimuth of the stretch staged by `prepare` (rad).
    azimuth_rad: f64,
}

impl RoadDirection {
    /// A constraint over the given stretches with the given std (deg) and interval (s).
    pub fn new(segments: Vec<[f64; 3]>, std_deg: f64, interval_s: f64) -> Self {
        Self { segments, std_deg, interval_s, rt: Runtime::default() }
    }

    /// The azimuth (deg) of the stretch containing `t_s`, if any.
    fn azimuth_at(&self, t_s: f64) -> Option<f64> {
        self.segments.iter().find(|s| t_s >= s[0] && t_s <= s[1]).map(|s| s[2])
    }
}

impl Measurement<InsState> for RoadDirection {
    fn name(&self) -> &str {
        "road_direction"
    }

    fn dim(&self) -> usize {
        1
    }

    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        self.rt.blocks = vec![layout.require(names::ATT)?];
        Ok(())
    }

    fn blocks(&self) -> &[BlockId] {
        &self.rt.blocks
    }

    fn prepare(&mut self, t_s: f64, tol_s: f64, _x: &InsState) -> bool {
        let Some(az) = self.azimuth_at(t_s) else { return false };
        let ready = match self.rt.last_s {
            Some(last) => t_s - last >= self.interval_s - tol_s || t_s < last,
            None => true,
        };
        if ready {
            self.rt.last_s = Some(t_s);
            self.rt.azimuth_rad = az.to_radians();
        }
        ready
    }

    fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
        let rpy = quaternion_to_euler(&x.pva.q_bn);
        let (pitch, yaw) = (rpy.y, rpy.z);
        lin.residual[0] = wrap_pi(self.rt.azimuth_rad - yaw);
        let t = pitch.tan();
        lin.h[(0, 0)] = yaw.cos() * t;
        lin.h[(0, 1)] = yaw.sin() * t;
        lin.h[(0, 2)] = 1.0;
        lin.set_r_diagonal(&[self.std_deg.to_radians()]);
        Ok(())
    }
}

navfuse::register_measurement! {
    name: "road_direction",
    example: "road_direction: { segments: [[0.0, 60.0, 30.0]], std_deg: 0.5, interval_s: 1.0 }",
    impl InsMeasurement for RoadDirection {
        fn validate(&self) -> Result<(), String> {
            if !(self.std_deg.is_finite() && self.std_deg > 0.0) {
                return Err(format!("'std_deg' must be > 0, got {}", self.std_deg));
            }
            if !(self.interval_s.is_finite() && self.interval_s >= 0.0) {
                return Err(format!("'interval_s' must be finite and >= 0, got {}", self.interval_s));
            }
            for (k, s) in self.segments.iter().enumerate() {
                if !(s.iter().all(|v| v.is_finite()) && s[1] > s[0]) {
                    return Err(format!("'segments[{k}]' must be finite with t_end_s > t_start_s, got {s:?}"));
                }
            }
            Ok(())
        }
    }
}

/// The numerical check of H through the retraction at random states (pitched and rolled: the
/// tilt terms vanish when level), from the plug-in's YAML, in one line.
fn check_jacobian() -> Result<(), String> {
    navfuse::testing::check_plugin_yaml("road_direction: { segments: [[0.0, 60.0, 30.0]], std_deg: 0.5 }")
        .map(|_| ())
}

/// The simulated drive: straight stretches between turns (380 s, ICM-20602 at 100 Hz).
fn drive() -> navfuse::simulator::SimulationConfig {
    use navfuse::simulator::trajectory::Segment::*;
    let mut cfg = navfuse::simulator::SimulationConfig::icm20602_drive_1800s();
    cfg.name = Some("road-direction-demo".into());
    cfg.imu.rate_hz = 100.0;
    cfg.odometer = None;
    cfg.trajectory.segments = vec![
        Static { duration_s: 30.0 },
        Accelerate { duration_s: 10.0, accel_mps2: 1.0 }, // 10 m/s
        Cruise { duration_s: 60.0 },
        Turn { duration_s: 30.0, yaw_rate_deg_per_s: 3.0 }, // 90° right
        Cruise { duration_s: 60.0 },
        Turn { duration_s: 30.0, yaw_rate_deg_per_s: -3.0 }, // 90° left
        Cruise { duration_s: 80.0 },
        Turn { duration_s: 20.0, yaw_rate_deg_per_s: 4.5 }, // 90° right
        Cruise { duration_s: 60.0 },
    ];
    cfg
}

/// The "map": `[t_start, t_end, azimuth_deg]` of the straight segments (cruise, accelerate),
/// from the trajectory configuration (turns change the heading by rate × duration exactly).
fn straight_stretches(cfg: &navfuse::simulator::SimulationConfig) -> Vec<[f64; 3]> {
    use navfuse::simulator::trajectory::Segment;
    let (mut t, mut heading) = (cfg.start_sow_s, cfg.trajectory.initial_heading_deg);
    let mut out = Vec::new();
    for s in &cfg.trajectory.segments {
        let d = s.duration_s();
        match s {
            Segment::Cruise { .. } | Segment::Accelerate { .. } => {
                out.push([t, t + d, wrap_pi(heading.to_radians()).to_degrees()])
            }
            Segment::Turn { yaw_rate_deg_per_s, .. } => heading += yaw_rate_deg_per_s * d,
            _ => {}
        }
        t += d;
    }
    out
}

/// The simulator's scenario with the extra measurement lines and the outages.
fn scenario_text(base: &str, extra: &str) -> String {
    let mut out = String::new();
    for line in base.lines() {
        out.push_str(line);
        out.push('\n');
        if line.trim_start().starts_with("- gnss_position:") {
            out.push_str(extra);
        }
    }
    // 30 s outages inside the straight stretches (times from the first IMU epoch).
    out.push_str("gnss_outages: { start_s: 60.0, period_s: 90.0, duration_s: 30.0 }\n");
    out
}

fn run(path: &std::path::Path, text: &str) -> RunSummary {
    let mut loaded = scenarios::parse_scenario(path, text).unwrap_or_else(|e| panic!("{e}"));
    loaded.scenario.output.dir = None;
    scenarios::run(&loaded, RunOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

fn main() {
    // The plug-in's Jacobian first: a wrong H stops here with the entry that differs.
    if let Err(e) = check_jacobian() {
        panic!("{e}");
    }
    println!("road_direction: analytic Jacobian matches the numerical one");

    let cfg = drive();
    let dir = tempfile::tempdir().expect("temporary directory");
    let sim = navfuse::simulator::simulate(&cfg, dir.path()).unwrap_or_else(|e| panic!("{e}"));
    let base = std::fs::read_to_string(&sim.scenario_path).expect("scenario.yaml");
    let stretches = straight_stretches(&cfg);
    let list: Vec<String> =
        stretches.iter().map(|s| format!("[{:?}, {:?}, {:?}]", s[0], s[1], s[2])).collect();
    let nhc = "  - nhc: { std_mps: [0.05, 0.05] }\n";
    let road =
        format!("  - road_direction: {{ segments: [{}], std_deg: 0.5, interval_s: 1.0 }}\n", list.join(", "));

    let without = run(&sim.scenario_path, &scenario_text(&base, nhc));
    let with = run(&sim.scenario_path, &scenario_text(&base, &format!("{nhc}{road}")));
    println!(
        "{:.0} s drive, {} straight stretches, GNSS outages of 30 s every 90 s from 60 s",
        sim.duration_s,
        stretches.len()
    );
    for (label, s) in [("GNSS + NHC", &without), ("GNSS + NHC + road direction", &with)] {
        let o = s.outages.as_ref().expect("outage report");
        let h = o.max_horizontal_m.expect("outage drift");
        let per: Vec<String> = o.outages.iter().map(|d| format!("{:.2}", d.max_horizontal_m)).collect();
        println!(
            "  {label:<28} max horizontal drift per outage [{}] m: mean {:.2} m, max {:.2} m",
            per.join(", "),
            h.mean,
            h.max
        );
    }
    if let Some(st) = with.measurements.iter().find(|m| m.name == "road_direction") {
        println!("  road_direction: {} updates accepted", st.accepted);
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn jacobian_matches_the_numerical_one() {
        super::check_jacobian().unwrap();
    }

    /// The same check under every decorator (`robust:`, `adaptive:` and both): the residual
    /// and H stay this plug-in's, R its own scaled by the adapted scale.
    #[test]
    fn jacobian_unchanged_under_every_decorator() {
        let entry = "road_direction: { segments: [[0.0, 60.0, 30.0]], std_deg: 0.5 }";
        let n = navfuse::testing::check_decorated_plugin_yaml(entry).unwrap();
        assert!(n >= navfuse::testing::DECORATIONS.len() as u32, "{n} checks");
    }

    /// The demonstration drive with the plug-in decorated from YAML (`robust:` IGG-III and an
    /// IAE `adaptive:` beside the entry, no edit to the plug-in): it is applied at the same
    /// epochs, its report carries the decorators' sections with one adapted scale per update,
    /// the scale stays inside its bounds, and the outage drift stays within 10 % of the plain
    /// plug-in's. (The simulated map's azimuths are exact, so the IAE scale ends at its lower
    /// bound: the heading error left is the filter's own.)
    #[test]
    fn runs_decorated_from_yaml() {
        let cfg = super::drive();
        let dir = tempfile::tempdir().unwrap();
        let sim = navfuse::simulator::simulate(&cfg, dir.path()).unwrap();
        let base = std::fs::read_to_string(&sim.scenario_path).unwrap();
        let list: Vec<String> = super::straight_stretches(&cfg)
            .iter()
            .map(|s| format!("[{:?}, {:?}, {:?}]", s[0], s[1], s[2]))
            .collect();
        let nhc = "  - nhc: { std_mps: [0.05, 0.05] }\n";
        let road = format!(
            "  - road_direction: {{ segments: [{}], std_deg: 0.5, interval_s: 1.0 }}\n",
            list.join(", ")
        );
        let decorators = "    robust: { method: igg3 }\n    adaptive: { method: iae, window: 30 }\n";
        let plain = super::run(&sim.scenario_path, &super::scenario_text(&base, &format!("{nhc}{road}")));
        let decorated =
            super::run(&sim.scenario_path, &super::scenario_text(&base, &format!("{nhc}{road}{decorators}")));
        let stats = |s: &navfuse::scenarios::RunSummary| {
            s.measurements.iter().find(|m| m.name == "road_direction").map(|m| m.accepted).expect("stats")
        };
        let drift = |s: &navfuse::scenarios::RunSummary| {
            s.outages.as_ref().and_then(|o| o.max_horizontal_m).expect("drift").mean
        };
        let report = &decorated
            .plugin_reports
            .iter()
            .find(|r| r.measurement == "road_direction")
            .expect("report")
            .report;
        eprintln!(
            "road_direction: {} / {} updates accepted plain / decorated; mean outage drift {:.3} / {:.3} m; {report}",
            stats(&plain),
            stats(&decorated),
            drift(&plain),
            drift(&decorated)
        );
        assert!(decorated.integrity.trusted, "{:?}", decorated.integrity.cause);
        assert!(stats(&decorated) > 200 && stats(&decorated).abs_diff(stats(&plain)) <= 5);
        assert!(report["robust"]["method"] == "igg3", "{report}");
        assert_eq!(report["adaptive"]["updates"].as_u64(), Some(stats(&decorated) as u64), "{report}");
        let [lo, hi] = [0, 1].map(|i| report["adaptive"]["bounds"][i].as_f64().unwrap());
        for key in ["min_scale", "max_scale"] {
            let v = report["adaptive"][key][0].as_f64().unwrap();
            assert!((lo..=hi).contains(&v), "{key} {v} outside [{lo}, {hi}]");
        }
        assert!(
            drift(&decorated) <= 1.1 * drift(&plain),
            "{:.3} vs {:.3} m",
            drift(&decorated),
            drift(&plain)
        );
    }

    /// The registry check finds this plug-in (registered in this file, listed nowhere) and
    /// passes it with the built-ins.
    #[test]
    fn registry_check_enumerates_this_plugin() {
        let r = navfuse::testing::check_registry(16, 1, 5);
        assert!(r.failures.is_empty(), "{:#?}", r.failures);
        assert!(r.checks.get("road_direction").is_some_and(|n| *n >= 5), "{:?}", r.checks);
    }

    #[test]
    fn stretches_follow_the_turns() {
        let s = super::straight_stretches(&super::drive());
        let az: Vec<f64> = s.iter().map(|s| s[2].round()).collect();
        assert_eq!(az, [30.0, 30.0, 120.0, 30.0, 120.0]);
    }
}

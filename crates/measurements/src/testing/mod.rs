//! The public test harness of measurement plug-ins: random nominal states, synthetic sensor
//! data, and one-call Jacobian checks of a plug-in from its YAML ([`check_plugin_yaml`]) and of
//! every registered plug-in ([`check_registry`]), and the same under every decorator
//! ([`check_decorated_plugin_yaml`]).
//!
//! Each check builds the plug-in from YAML exactly as a scenario file does, validates it,
//! attaches it to synthetic data, appends its extra state blocks and binds it over the INS
//! layout (biases, with or without scale factors), then walks a minute of 10 Hz epochs at a
//! random state; at the first epochs where it fires, its analytic H is compared with central
//! differences through the retraction ([`estimator_core::testing::check_measurement_jacobian`]).
//!
//! ```
//! let checks = measurements::testing::check_plugin_yaml("nhc: { std_mps: [0.1, 0.1] }").unwrap();
//! assert!(checks > 0);
//! ```

mod decorated;

pub use decorated::{
    check_decorated_at_case, check_decorated_plugin_yaml, check_decorated_plugin_yaml_with, decorate,
    DECORATIONS,
};

use crate::registry::{registered, Registration};
use crate::{InsMeasurement, SensorData};
use estimator_core::testing::{check_measurement_jacobian, JacobianCheck};
use ins_models::rng::Rng;
use ins_models::{Geodetic, GnssFix, SpeedSample};
use nalgebra::Vector3;
use std::collections::BTreeMap;

/// Seconds of epochs walked per random state (10 Hz).
pub const WALK_S: f64 = 60.0;

/// Jacobian checks made per random state at most (the first epochs where the plug-in fires).
pub const CHECKS_PER_STATE: u32 = 3;

/// A random nominal state (kept beside the registry, which names it; re-exported here).
pub use crate::synthetic::SyntheticCase;

/// The standard synthetic data: GNSS fixes (1 m above the state, with velocity) at 1 Hz for the
/// first 20 s, then a GNSS loss; vehicle speeds at 10 Hz over [`WALK_S`].
pub fn synthetic_sensor_data(c: &SyntheticCase) -> SensorData {
    let gnss: Vec<GnssFix> = (0..=20)
        .map(|k| GnssFix {
            t_s: f64::from(k),
            pos: Geodetic { h_m: c.pva.pos.h_m + 1.0, ..c.pva.pos },
            pos_std_m: Vector3::repeat(0.5),
            vel_n: Some(c.pva.vel_n + Vector3::new(0.1, -0.1, 0.05)),
            vel_std_mps: Some(Vector3::repeat(0.1)),
            quality: None,
        })
        .collect();
    let speed: Vec<SpeedSample> = (0..=(WALK_S * 10.0) as u32)
        .map(|k| SpeedSample { t_s: f64::from(k) * 0.1, speed_mps: c.pva.vel_n.norm() + 0.05 })
        .collect();
    SensorData { gnss: gnss.into(), speed: speed.into(), ..SensorData::default() }
}

/// The step sizes and tolerances of the INS Jacobian checks (steps per INS block in its units;
/// extra blocks use 1e-6).
pub fn ins_jacobian_check() -> JacobianCheck {
    JacobianCheck::default()
        .with_step("pos", 1e-3)
        .with_step("vel", 1e-4)
        .with_step("att", 1e-6)
        .with_step("gyro_bias", 1e-7)
        .with_step("accel_bias", 1e-5)
        .with_step("gyro_scale", 1e-6)
        .with_step("accel_scale", 1e-6)
}

/// Builds a plug-in from one YAML entry of a `measurements:` list (`name: { … }`) and validates it.
pub fn plugin_from_yaml(yaml: &str) -> Result<Box<dyn InsMeasurement>, String> {
    let m: Box<dyn InsMeasurement> =
        yaml_serde::from_str(yaml).map_err(|e| format!("cannot be created from {yaml:?}: {e}"))?;
    m.validate().map_err(|e| format!("'{}': configuration {yaml:?} invalid: {e}", m.name()))?;
    Ok(m)
}

/// A plug-in attached to `data`, with its extra blocks in the case's layout and bound over it,
/// the case's state and the check's steps: what [`check_at_case`] and the decorated check
/// ([`decorated::check_decorated_at_case`]) walk.
type Prepared =
    (Box<dyn InsMeasurement>, estimator_core::StateLayout, ins_models::state::InsState, JacobianCheck);

fn check_at_case_with(
    mut m: Box<dyn InsMeasurement>,
    case: &SyntheticCase,
    data: &SensorData,
) -> Result<Prepared, String> {
    attach_synthetic(m.as_mut(), data)?;
    let (layout, x) = case.state(m.as_ref())?;
    m.bind(&layout).map_err(|e| format!("'{}': bind failed: {e}", m.name()))?;
    // Example configurations (a zero lever arm or mount) and random states (zero rates) can
    // make some declared blocks' H legitimately zero here; `tests/jacobians.rs` checks the
    // built-ins strictly, at nonzero lever arms.
    let mut check = ins_jacobian_check();
    check.zero_blocks_allowed = layout.names().iter().map(|n| n.to_string()).collect();
    Ok((m, layout, x, check))
}

/// Attaches `m` to `data` over the walk's [`WALK_S`] from t = 0.
fn attach_synthetic(m: &mut dyn InsMeasurement, data: &SensorData) -> Result<(), String> {
    let mut ctx = crate::AttachContext::new(data, ".", crate::TimeBase { start_s: 0.0, end_s: Some(WALK_S) });
    m.attach_in(&mut ctx).map_err(|e| format!("'{}': attach failed: {e}", m.name()))
}

/// The synthetic data of the plug-in registered as `name` ([`synthetic_sensor_data`] when it
/// is not registered).
fn data_for(name: &str) -> fn(&SyntheticCase) -> SensorData {
    crate::registry::find(name)
        .map_or(synthetic_sensor_data as fn(&SyntheticCase) -> SensorData, |r| r.synthetic_data)
}

/// Walks a fresh plug-in over [`WALK_S`] of 10 Hz epochs at the case's state, attached to
/// `data`, and checks its Jacobian at the first [`CHECKS_PER_STATE`] epochs where it fires.
/// Returns the number of checks (0: it never fired).
pub fn check_at_case(
    m: Box<dyn InsMeasurement>,
    case: &SyntheticCase,
    data: &SensorData,
) -> Result<u32, String> {
    let (mut m, layout, mut x, check) = check_at_case_with(m, case, data)?;
    let name = m.name().to_string();
    let mut checks = 0;
    for k in 0..=(WALK_S * 10.0) as u32 {
        let t = f64::from(k) * 0.1;
        x.t_s = t;
        x.imu_raw = case.imu_at(t);
        if m.prepare(t, 1e-3, &x) {
            check_measurement_jacobian(m.as_ref(), &layout, &x, &check)
                .map_err(|e| format!("'{name}' at t = {t} s: {e}"))?;
            checks += 1;
            if checks >= CHECKS_PER_STATE {
                break;
            }
        }
    }
    Ok(checks)
}

/// Checks a plug-in from its YAML entry at `cases` random states (seeded by `seed`), on the
/// synthetic data of its registration (or [`synthetic_sensor_data`]). Returns the number of
/// Jacobian checks made; an error names the plug-in, the epoch and the first entry that differs,
/// or says that it never fired.
pub fn check_plugin_yaml_with(yaml: &str, cases: u32, seed: u64) -> Result<u32, String> {
    let name = plugin_from_yaml(yaml)?.name().to_string();
    let data = data_for(&name);
    let mut rng = Rng::new(seed, 0x7e57);
    let mut checks = 0;
    for _ in 0..cases {
        let case = SyntheticCase::random(&mut rng);
        checks += check_at_case(plugin_from_yaml(yaml)?, &case, &data(&case))?;
    }
    if checks == 0 {
        return Err(format!(
            "'{name}' ({yaml:?}) never fired at {cases} random states: give it synthetic data"
        ));
    }
    Ok(checks)
}

/// The one-line check of a plug-in from its YAML: [`check_plugin_yaml_with`] at 32 random states.
pub fn check_plugin_yaml(yaml: &str) -> Result<u32, String> {
    check_plugin_yaml_with(yaml, 32, 1)
}

/// The result of [`check_registry`].
#[derive(Debug, Default)]
pub struct RegistryReport {
    /// Jacobian checks made per registered name (example configuration).
    pub checks: BTreeMap<String, u32>,
    /// (name, message) of every plug-in whose example failed to load, validate, attach, bind or
    /// whose Jacobian differs, or that fired fewer than `min_checks` times.
    pub failures: Vec<(String, String)>,
}

impl RegistryReport {
    /// Whether `name` failed.
    pub fn failed(&self, name: &str) -> bool {
        self.failures.iter().any(|(n, _)| n == name)
    }
}

/// Checks every registered plug-in ([`registered`]: this crate's and every linked user
/// crate's) from its example YAML at `cases` random states; a plug-in must fire at least
/// `min_checks` times.
pub fn check_registry(cases: u32, seed: u64, min_checks: u32) -> RegistryReport {
    let mut report = RegistryReport::default();
    for r in registered() {
        check_registration(r, cases, seed, min_checks, &mut report);
    }
    report
}

fn check_registration(r: &Registration, cases: u32, seed: u64, min_checks: u32, report: &mut RegistryReport) {
    let mut rng = Rng::new(seed, 0x7e57);
    let mut checks = 0;
    for _ in 0..cases {
        let case = SyntheticCase::random(&mut rng);
        let result = plugin_from_yaml(r.example_yaml).and_then(|m| {
            if m.name() != r.name {
                return Err(format!("example {:?} builds '{}', not '{}'", r.example_yaml, m.name(), r.name));
            }
            check_at_case(m, &case, &(r.synthetic_data)(&case))
        });
        match result {
            Ok(n) => checks += n,
            Err(e) => {
                report.checks.insert(r.name.to_string(), checks);
                report.failures.push((r.name.to_string(), format!("{} ({}): {e}", r.name, r.module)));
                return;
            }
        }
    }
    report.checks.insert(r.name.to_string(), checks);
    if checks < min_checks {
        report.failures.push((
            r.name.to_string(),
            format!("{} ({}): fired only {checks} times at {cases} random states (at least {min_checks} wanted): give it synthetic data", r.name, r.module),
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The synthetic data hold what their documentation says: 21 fixes at 1 Hz from t = 0,
    /// 1 m above the state with the velocity offset (0.1, −0.1, 0.05) m/s, then speeds at 10 Hz
    /// over [`WALK_S`], 0.05 m/s above the state's speed.
    #[test]
    fn synthetic_sensor_data_hold_what_their_doc_says() {
        let mut rng = Rng::new(5, 0);
        let c = SyntheticCase::random(&mut rng);
        let d = synthetic_sensor_data(&c);
        let gnss = d.gnss.as_slice().unwrap();
        assert_eq!(gnss.len(), 21);
        for (k, f) in gnss.iter().enumerate() {
            assert_eq!(f.t_s, k as f64);
            assert_eq!((f.pos.lat_rad, f.pos.lon_rad), (c.pva.pos.lat_rad, c.pva.pos.lon_rad));
            assert!((f.pos.h_m - (c.pva.pos.h_m + 1.0)).abs() < 1e-12, "{}", f.pos.h_m);
            let dv = f.vel_n.unwrap() - c.pva.vel_n;
            assert!((dv - Vector3::new(0.1, -0.1, 0.05)).norm() < 1e-12, "{dv}");
            assert_eq!((f.pos_std_m, f.vel_std_mps), (Vector3::repeat(0.5), Some(Vector3::repeat(0.1))));
        }
        let speed = d.speed.as_slice().unwrap();
        assert_eq!(speed.len(), (WALK_S * 10.0) as usize + 1);
        for (k, s) in speed.iter().enumerate() {
            assert!((s.t_s - 0.1 * k as f64).abs() < 1e-12);
            assert!((s.speed_mps - (c.pva.vel_n.norm() + 0.05)).abs() < 1e-12);
        }
    }

    /// `check_at_case` stops after [`CHECKS_PER_STATE`] checks of a plug-in that fires at every
    /// fix, and counts none where it never fires (fixes only after the walk).
    #[test]
    fn check_at_case_counts_its_checks() {
        let reg = crate::registry::find("gnss_position").unwrap();
        let mut rng = Rng::new(9, 0);
        let c = SyntheticCase::random(&mut rng);
        let n = check_at_case(plugin_from_yaml(reg.example_yaml).unwrap(), &c, &synthetic_sensor_data(&c));
        assert_eq!(n, Ok(CHECKS_PER_STATE));
        let mut late = synthetic_sensor_data(&c);
        let fixes: Vec<GnssFix> = late
            .gnss
            .as_slice()
            .unwrap()
            .iter()
            .map(|f| GnssFix { t_s: f.t_s + 2.0 * WALK_S, ..*f })
            .collect();
        late.gnss = fixes.into();
        match check_at_case(plugin_from_yaml(reg.example_yaml).unwrap(), &c, &late) {
            Ok(n) => assert_eq!(n, 0),
            Err(e) => assert!(e.contains("gnss_position"), "{e}"),
        }
    }

    /// The counts add up over the cases: two random states of a plug-in that fires at every
    /// fix give 2 × [`CHECKS_PER_STATE`] checks, which `min_checks` then compares against.
    #[test]
    fn the_registry_check_adds_up_its_cases_and_names_what_failed() {
        let reg = crate::registry::find("gnss_position").unwrap();
        assert_eq!(check_plugin_yaml_with(reg.example_yaml, 2, 1), Ok(2 * CHECKS_PER_STATE));
        for (min_checks, fails) in [(2 * CHECKS_PER_STATE, false), (2 * CHECKS_PER_STATE + 1, true)] {
            let mut report = RegistryReport::default();
            check_registration(reg, 2, 1, min_checks, &mut report);
            assert_eq!(report.checks.get("gnss_position"), Some(&(2 * CHECKS_PER_STATE)));
            assert_eq!(
                report.failed("gnss_position"),
                fails,
                "min_checks {min_checks}: {:?}",
                report.failures
            );
            assert!(!report.failed("zupt"));
            if fails {
                assert!(
                    report.failures[0].1.contains(&format!("fired only {} times", 2 * CHECKS_PER_STATE)),
                    "{:?}",
                    report.failures
                );
            }
        }
        // An example that builds another plug-in than the name it is registered under.
        let wrong = crate::registry::Registration {
            name: "not_gnss_position",
            example_yaml: reg.example_yaml,
            synthetic_data: synthetic_sensor_data,
            module: "testing::tests",
        };
        let mut report = RegistryReport::default();
        check_registration(&wrong, 2, 1, 0, &mut report);
        assert!(report.failed("not_gnss_position"), "{:?}", report.failures);
        assert!(report.failures[0].1.contains("builds 'gnss_position'"), "{:?}", report.failures);
    }
}

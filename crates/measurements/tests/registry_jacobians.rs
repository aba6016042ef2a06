//! Every registered plug-in of this crate (the inventory of `register_measurement!`, nobody
//! lists them), created from its example YAML as a scenario file would, attached to synthetic
//! sensor data, given its extra blocks and bound, then walked over a minute of epochs at 96
//! random states: each time it fires (at most three times per state) its Jacobian is checked
//! numerically through the retraction. Every plug-in must fire at least 5 times.

use measurements::registry::registered;
use measurements::testing::{check_plugin_yaml, check_registry};
use measurements::InsMeasurement;

#[test]
fn every_registered_jacobian_through_the_registry() {
    let report = check_registry(96, 1, 5);
    eprintln!("Jacobian checks per registered plug-in: {:?}", report.checks);
    let failures: Vec<&str> = report.failures.iter().map(|(_, m)| m.as_str()).collect();
    assert!(failures.is_empty(), "registry Jacobian check failed:\n{}", failures.join("\n"));
    // The eight plug-ins of this crate register themselves (a floor, not a list to maintain).
    assert!(report.checks.len() >= 8, "only {:?} registered", report.checks.keys());
    for name in ["gnss_position", "nhc", "odometer"] {
        assert!(report.checks[name] >= 5, "'{name}' checked {} times", report.checks[name]);
    }
}

/// The defaults (`{}`) of every registered plug-in are checked too (the registry test above
/// uses the examples).
#[test]
fn every_registered_default_configuration() {
    for r in registered() {
        let n = check_plugin_yaml(&format!("{}: {{}}\n", r.name)).unwrap_or_else(|e| panic!("{e}"));
        assert!(n >= 3, "'{}' with its defaults checked only {n} times", r.name);
    }
}

/// A name that is not registered is refused by the registry.
#[test]
fn unknown_names_are_rejected() {
    assert!(yaml_serde::from_str::<Box<dyn InsMeasurement>>("no_such_measurement: {}\n").is_err());
    assert!(check_plugin_yaml("no_such_measurement: {}\n").is_err());
}

/// Each plug-in created from its example answers to its registered name (the name the
/// filter's statistics and rejection reports carry).
#[test]
fn every_registered_plugin_answers_to_its_name() {
    for r in registered() {
        let m: Box<dyn InsMeasurement> = yaml_serde::from_str(r.example_yaml).unwrap();
        assert_eq!(m.name(), r.name, "{}", r.example_yaml);
        assert_eq!(measurements::registry::find(r.name).map(|f| f.name), Some(r.name));
    }
}

/// Each plug-in gates as configured: no gate without `gate_probability`, a χ² gate at the
/// configured probability with it (a plug-in whose `gate` returned the default would let every
/// outlier through while its scenario asks for a gate).
#[test]
fn every_registered_plugin_gates_at_its_configured_probability() {
    use estimator_core::{Gate, Measurement};
    for r in registered() {
        let off: Box<dyn InsMeasurement> = yaml_serde::from_str(&format!("{}: {{}}\n", r.name)).unwrap();
        assert_eq!(Measurement::gate(&*off), Gate::None, "'{}' gates without a probability", r.name);
        let yaml = format!("{}: {{ gate_probability: 0.995 }}\n", r.name);
        let on: Box<dyn InsMeasurement> =
            yaml_serde::from_str(&yaml).unwrap_or_else(|e| panic!("{yaml}: {e}"));
        match Measurement::gate(&*on) {
            Gate::ChiSquare { probability, .. } => assert_eq!(probability, 0.995, "'{}'", r.name),
            g => panic!("'{}' with gate_probability 0.995 gates as {g:?}", r.name),
        }
    }
}

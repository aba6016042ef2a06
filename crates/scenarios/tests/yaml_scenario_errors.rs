//! YAML errors in a scenario name the file and the line (`nav_formats::yaml` finds the line,
//! `scenarios::load::from_yaml_str` adds the file). Moved here from the YAML module's own tests
//! when it moved to `nav-formats`, which does not know the scenario schema.

use scenarios::load::from_yaml_str;
use scenarios::Scenario;
use std::path::Path;

#[test]
fn yaml_deep_nesting_is_rejected_at_once_with_file_and_line() {
    // 100,000 nested `[` in 200 KB (the parser alone took 118 s to reject it).
    let text = format!("name: x\ndata: {}\n", "[ ".repeat(100_000));
    assert!(text.len() > 200_000);
    let t = std::time::Instant::now();
    let e = from_yaml_str::<Scenario>(Path::new("deep.yaml"), &text)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    let elapsed = t.elapsed().as_secs_f64();
    assert!(elapsed < 1.0, "rejected after {elapsed} s");
    assert!(e.starts_with("deep.yaml:2: nesting deeper than 128 levels"), "{e}");
}

#[test]
fn yaml_duplicate_key_in_a_scenario_is_reported_at_the_duplicate() {
    // A scenario names the file and the duplicate's line.
    let text = include_str!("../../../scenarios/kingston/default.yaml");
    let dup = text.replace("  corr_time_h: 1.0\n", "  corr_time_h: 1.0\n  arw_deg_per_sqrt_h: [1, 1, 1]\n");
    let line = dup.lines().position(|l| l == "  arw_deg_per_sqrt_h: [1, 1, 1]").map(|i| i + 1);
    let e = from_yaml_str::<Scenario>(Path::new("dup.yaml"), &dup)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(line.is_some_and(|l| e.starts_with(&format!("dup.yaml:{l}:"))), "{e} (duplicate at {line:?})");
}

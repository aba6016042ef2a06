//! A plug-in of a user crate with a deliberately wrong Jacobian
//! (`tests/broken-plugin`, `broken_vertical_velocity`), which nobody lists anywhere, is found
//! by the registry check as soon as the crate is linked, and fails it; the built-ins linked
//! beside it pass. This is the same check as `crates/measurements/tests/registry_jacobians.rs`.

use navfuse_broken_plugin as _;

#[test]
fn an_unlisted_plugin_with_a_wrong_jacobian_fails_the_registry_check() {
    let names: Vec<&str> = navfuse::registered_measurements().iter().map(|r| r.name).collect();
    assert!(names.contains(&"broken_vertical_velocity"), "not enumerated: {names:?}");
    assert!(names.contains(&"nhc"), "built-ins missing: {names:?}");

    let report = navfuse::testing::check_registry(8, 1, 5);
    let failed: Vec<&str> = report.failures.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(failed, ["broken_vertical_velocity"], "failures: {:#?}", report.failures);
    let message = &report.failures[0].1;
    assert!(
        message.contains("analytic and numerical Jacobians differ")
            && message.contains("block 'vel' component 2"),
        "{message}"
    );
    // The one-line check of the same plug-in from its YAML fails too, naming the entry.
    let e = navfuse::testing::check_plugin_yaml("broken_vertical_velocity: {}").unwrap_err();
    assert!(e.contains("analytic -1.0") && e.contains("numerical 1.0"), "{e}");
}
